"""Perforated plates: one face with a grid of n x n round holes, cadquad beside gmsh.

    python benchmarks/holes.py               # 3 x 3, 6 x 6 and 10 x 10 holes, 3 repeats
    python benchmarks/holes.py --grids 10 --repeats 1

A plate of n x n unit cells, each with a hole of radius 0.2 (a 16-gon), at
h = 0.1: the time to join many holes to the outer loop (§2.3's return
segments) shows here, where a face of a machined part has few. cadquad and
gmsh alternate (cadquad first on even repeats); medians of wall and CPU time.
Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import sys

import _common  # noqa: F401  (puts tests/ on sys.path)
from _common import fmt, machine_header, median, timed_cpu, warm_up
from gmsh_peer import mesh_with_gmsh


def perforated_plate(n: int):
    """``n`` x ``n`` unit cells, a hole of radius 0.2 in each."""
    from shapely.geometry import Point, box
    from shapely.ops import unary_union

    holes = unary_union(
        [Point(0.5 + i, 0.5 + j).buffer(0.2, quad_segs=4) for i in range(n) for j in range(n)]
    )
    return box(0, 0, n, n).difference(holes)


def main(argv=None) -> int:
    import cadquad

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", type=int, nargs="+", default=[3, 6, 10])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", type=float, default=0.1)
    args = ap.parse_args(argv)
    print(machine_header())
    warm_up()
    print("\n| holes | cadquad quads | gmsh quads | cadquad s | gmsh s | ratio | CPU ratio |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n in args.grids:
        plate = perforated_plate(n)
        t_cq, t_gm, c_cq, c_gm = [], [], [], []
        n_cq = n_gm = "-"
        for rep in range(args.repeats):
            for tool in ("cadquad", "gmsh") if rep % 2 == 0 else ("gmsh", "cadquad"):
                if tool == "cadquad":
                    m, t, c = timed_cpu(cadquad.mesh, plate, size=args.size)
                    t_cq.append(t)
                    c_cq.append(c)
                    n_cq = m.n_quads
                else:
                    r, _, c = timed_cpu(mesh_with_gmsh, plate, args.size)
                    if r.ok:
                        t_gm.append(r.wall_time)
                        c_gm.append(c)
                        n_gm = r.n_quads
        a, b, ca, cb = median(t_cq), median(t_gm), median(c_cq), median(c_gm)
        print(
            f"| {n * n} | {n_cq} | {n_gm} | {fmt(a, '.2f')} | {fmt(b, '.2f')} "
            f"| {fmt(a / b if b == b and b > 0 else float('nan'), '.1f')} "
            f"| {fmt(ca / cb if cb == cb and cb > 0 else float('nan'), '.1f')} |",
            flush=True,
        )
    print(f"\nh = {args.size}; medians of {args.repeats} alternating run(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
