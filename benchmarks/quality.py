"""Mesh quality of cadquad beside gmsh on the catalogue's benchmark domains.

Each domain is meshed by ``cadquad.mesh(domain.geometry, size=domain.size)``
and by gmsh's all-quad pipeline (:mod:`gmsh_peer`: Frontal-Delaunay for quads
plus blossom full-quad recombination, no subdivision). Both meshes are judged
by the same function, :func:`cadquad.quality`, with the domain's requested
size at the nodes, and printed side by side as a markdown table.

    python benchmarks/quality.py                     # the issue's six domains
    python benchmarks/quality.py --coarse            # their _coarse variants (fast)
    python benchmarks/quality.py --png out/          # also a PNG of every mesh
    python benchmarks/quality.py gear rail --gmsh-blossom
    python benchmarks/quality.py --strips            # the README's graded strips only

Columns: quads; triangles gmsh left behind; scaled Jacobian min and mean;
irregular interior nodes (valence not 4); irregular boundary nodes (valence
not ``max(1, round(θ / 90°))`` at a boundary angle θ: where a defect moved
onto the boundary shows, for both tools alike); edges whose length lies within
``[h/sqrt2, sqrt2 h]`` of the requested size; wall time in seconds. Nothing
here asserts: the numbers are printed for people to read.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on sys.path)
import numpy as np
from _common import fmt, judge, machine_header, timed, warm_up
from domains import CATALOGUE, REQUIRED
from gmsh_peer import mesh_with_gmsh

HEADER = (
    "| domain | tool | quads | tris left | SJ min | SJ mean | irregular % | boundary irregular % "
    "| edges in range % | time s |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def _row(domain, tool, n_quads, n_tris, q, seconds, note=""):
    cells = [
        domain,
        tool,
        str(n_quads),
        str(n_tris),
        fmt(q.get("sj_min")),
        fmt(q.get("sj_mean")),
        fmt(q.get("irregular"), ".1f", 100),
        fmt(q.get("irregular_boundary"), ".1f", 100),
        fmt(q.get("edges_in_range"), ".1f", 100),
        fmt(seconds, ".2f"),
    ]
    line = "| " + " | ".join(cells) + " |"
    return line + (f" {note}" if note else "")


def strips() -> dict:
    """The README's small, steeply graded strips (issue 16), as catalogue domains."""
    from domains import Domain
    from shapely.geometry import box
    from worst import StripSize

    return {
        "strip_03": Domain("strip_03", box(0, 0, 1, 0.3), StripSize(0.03, 0.3),
                           "1 x 0.3 strip, h = 0.03 + 0.3 y", 0.3),
        "strip_04": Domain("strip_04", box(0, 0, 1, 0.4), StripSize(0.04, 0.2),
                           "1 x 0.4 strip, h = 0.04 + 0.2 y", 0.4),
    }  # fmt: skip


def run_cadquad(d):
    import cadquad

    try:
        m, t = timed(cadquad.mesh, d.geometry, size=d.size)
    except Exception as exc:  # a failure is a result: print it, go on
        return None, None, f"{type(exc).__name__}: {exc}"
    return m, t, ""


def _png(out: Path, name, tool, points, quads, tris, title):
    from _metrics import scaled_jacobian
    from _plot import save_mesh_png

    sj = scaled_jacobian(points, quads) if len(quads) else None
    save_mesh_png(out / f"{name}_{tool}.png", points, quads, tris, title, sj)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", help="catalogue domains (default: the issue's six)")
    ap.add_argument("--coarse", action="store_true", help="use the _coarse variants")
    ap.add_argument("--strips", action="store_true", help="the README's graded strips")
    ap.add_argument("--png", type=Path, help="write a PNG of each mesh into this folder")
    ap.add_argument("--no-gmsh", action="store_true")
    ap.add_argument(
        "--gmsh-blossom",
        action="store_true",
        help="also run gmsh with plain blossom recombination (RecombinationAlgorithm 1)",
    )
    args = ap.parse_args(argv)
    domains = {**CATALOGUE, **strips()}
    names = args.names or (list(strips()) if args.strips else list(REQUIRED))
    if args.coarse:
        names = [n if n.endswith("_coarse") else f"{n}_coarse" for n in names]
    if args.png:
        args.png.mkdir(parents=True, exist_ok=True)

    warm_up()  # one-time costs (imports, numba's kernels) stay out of the table

    print("## Quality: cadquad vs gmsh\n")
    print(machine_header() + "\n")
    print(HEADER)
    notes = []
    for name in names:
        d = domains[name]
        m, t, err = run_cadquad(d)
        if m is None:
            print(_row(name, "cadquad", "-", "-", {}, None))
            notes.append(f"{name} cadquad FAILED: {err}")
        else:
            q = judge(m.points, m.quads, d.size_at)
            print(_row(name, "cadquad", m.n_quads, 0, q, t), flush=True)
            if args.png:
                _png(args.png, name, "cadquad", m.points, m.quads, None, f"{name}: cadquad")
        if args.no_gmsh:
            continue
        pipelines = [("gmsh", None)]
        if args.gmsh_blossom:
            pipelines.append(("gmsh-blossom", {"Mesh.RecombinationAlgorithm": 1}))
        for tool, opts in pipelines:
            r = mesh_with_gmsh(d.geometry, d.size, options=opts)
            if not r.ok:
                print(_row(name, tool, "-", "-", {}, None), flush=True)
                notes.append(f"{name} {tool} FAILED: {r.error}")
                continue
            q = judge(r.points, r.quads, d.size_at) if r.n_quads else {}
            print(_row(name, tool, r.n_quads, r.n_triangles, q, r.wall_time), flush=True)
            for w in r.warnings:
                notes.append(f"{name} {tool}: {w}")
            if args.png:
                _png(args.png, name, tool, r.points, r.quads, r.triangles, f"{name}: {tool}")
    if notes:
        print("\nFailures and gmsh warnings:\n")
        for n in notes:
            print(f"- {n}")
    print(
        "\ngmsh: Mesh.Algorithm 8, RecombineAll 1, RecombinationAlgorithm 3 (blossom "
        "full-quad), SubdivisionAlgorithm 0; same boundary polyline as cadquad (B-splines "
        "between corners). Both judged by cadquad.quality with the requested size at the nodes."
    )
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
