"""Stress concentration at a hole, cadquad beside gmsh, solved by CalculiX.

The graded Kirsch plate of issue 16: a plate W = 1 wide and L = 2 long with a
central hole of diameter d = 0.1 under uniaxial tension (gross stress 1), the
size ``h = min(h0 + rate (r - R), 0.08)`` refined toward the hole. Both tools
mesh it at the same sizes; each mesh is written as CPS4 with the same deck
(left edge on rollers, one corner pinned, consistent nodal forces on the right
edge) and solved by ``ccx``. Kt is the largest nodal hoop stress on the hole
edge, compared with Howland's 3.03 (gross section, d/W = 0.1). cadquad is run
with its rings of quads around the hole (``cadquad._rings``, the default) and
without them (``rings=False``).

    python benchmarks/kirsch.py                  # a few h0 values
    python benchmarks/kirsch.py --h0 0.006 0.004 --rate 0.1

Nothing here asserts: the numbers are printed for people to read.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on sys.path)
import numpy as np
from _common import timed, warm_up
from gmsh_peer import mesh_with_gmsh

import cadquad

R, KT_HOWLAND = 0.05, 3.03
E, NU = 210_000.0, 0.3


class HoleSize:
    """``h = min(h0 + rate max(r - R, 0), hmax)``; also as a gmsh MathEval expression."""

    def __init__(self, h0, rate=0.2, hmax=0.08):
        self.h0, self.rate, self.hmax = h0, rate, hmax

    def __call__(self, p):
        p = np.asarray(p, dtype=float)
        r = np.hypot(p[..., 0], p[..., 1])
        return np.minimum(self.h0 + self.rate * np.maximum(r - R, 0.0), self.hmax)

    def gmsh_expression(self):
        return f"Min({self.h0} + {self.rate} * Max(Sqrt(x*x + y*y) - {R}, 0), {self.hmax})"


def plate():
    from shapely.geometry import Point, box

    return box(-1.0, -0.5, 1.0, 0.5).difference(Point(0, 0).buffer(R, quad_segs=180))


def kt_of(points, quads, work: Path) -> float:
    """Kt of a plane-stress CPS4 model of the plate (points (N, 2+), quads (M, 4) CCW)."""
    P = np.asarray(points)[:, :2]
    tol = 1e-9
    left = np.flatnonzero(np.abs(P[:, 0] + 1) < tol)
    right = np.flatnonzero(np.abs(P[:, 0] - 1) < tol)
    corner = int(np.argmin(np.hypot(P[:, 0] + 1, P[:, 1] + 0.5)))
    hole = np.flatnonzero(np.abs(np.hypot(P[:, 0], P[:, 1]) - R) < 2e-3 * R)
    # consistent nodal forces of a unit traction along the right edge
    order = right[np.argsort(P[right, 1])]
    s = P[order, 1]
    f = np.zeros(len(order))
    f[:-1] += 0.5 * np.diff(s)
    f[1:] += 0.5 * np.diff(s)
    pts = np.column_stack([P, np.zeros(len(P))])
    mesh = cadquad.QuadMesh(pts, np.asarray(quads, dtype=np.int64), np.zeros(len(quads), int))
    cadquad.write(mesh, work / "mesh.inp", element_type="CPS4")  # nodes and EALL, 1-based
    lines = ["*INCLUDE, INPUT=mesh.inp"]
    lines += ["*MATERIAL, NAME=STEEL", "*ELASTIC", f"{E:.1f}, {NU}"]
    lines += ["*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL", "1."]
    lines += ["*BOUNDARY", *[f"{n + 1}, 1, 1" for n in left], f"{corner + 1}, 2, 2"]
    lines += ["*STEP", "*STATIC", "*CLOAD"]
    lines += [f"{n + 1}, 1, {v:.15g}" for n, v in zip(order, f)]
    lines += ["*EL FILE", "S", "*END STEP"]
    (work / "k.inp").write_text("\n".join(lines) + "\n")
    res = subprocess.run(["ccx", "-i", "k"], cwd=work, capture_output=True, text=True, timeout=300)
    if res.returncode != 0 or "*ERROR" in res.stdout:
        raise RuntimeError(res.stdout[-500:])
    text = (work / "k.frd").read_text().splitlines()
    start = max(k for k, line in enumerate(text) if line.startswith(" -4  STRESS"))
    sxx = {}
    for line in text[start + 1 :]:
        if line.startswith(" -3"):
            break
        if line.startswith(" -1"):
            sxx[int(line[3:13]) - 1] = float(line[13:25])
    return max(sxx[n] for n in hole)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--h0", type=float, nargs="*", default=[0.008, 0.006, 0.004, 0.003, 0.002])
    ap.add_argument("--rate", type=float, nargs="*", default=[0.2, 0.1])
    args = ap.parse_args(argv)
    if shutil.which("ccx") is None:
        print("CalculiX (ccx) is not installed")
        return 1
    work = Path(tempfile.mkdtemp(prefix="cadquad-kirsch-"))
    g = plate()
    warm_up()
    print("| h0 | rate | tool | quads | SJ min | Kt | error vs Howland 3.03 | mesh s |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|")
    for h0, rate in ((h0, rate) for rate in args.rate for h0 in args.h0):
        size = HoleSize(h0, rate)
        rows = []
        for tool, opts in (("cadquad", {}), ("cadquad, rings off", {"rings": False})):
            m, seconds = timed(cadquad.mesh, g, size=size, **opts)
            rows.append((tool, m.points, m.quads, seconds))
        r = mesh_with_gmsh(g, size)
        if r.ok and r.n_triangles == 0:
            rows.append(("gmsh", r.points, r.quads, r.wall_time))
        for tool, P, Q, seconds in rows:
            kt = kt_of(P, Q, work)
            sj = cadquad.quality(cadquad.QuadMesh(P, Q, np.zeros(len(Q), int))).sj_min
            print(
                f"| {h0:g} | {rate:g} | {tool} | {len(Q)} | {sj:.3f} | {kt:.4f} "
                f"| {100 * (kt / KT_HOWLAND - 1):+.2f} % | {seconds:.2f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
