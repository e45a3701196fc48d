"""Wall time of cadquad beside gmsh on single faces of ~25,000 quads, and workers on a part.

    python benchmarks/speed.py               # 3 alternating repeats, medians
    python benchmarks/speed.py --repeats 5
    python benchmarks/speed.py --quick       # 4x coarser sizes, 1 repeat (smoke run)
    python benchmarks/speed.py --only sizes  # one table: faces, sizes, comb or part

Single faces: the dock basin at h = 0.02, the two-hole plate at h = 0.0088 and
the gear at h = 0.0101 (each about 25,000 quads). cadquad and gmsh run
alternately (cadquad first on even repeats, gmsh first on odd ones) so that a
slow phase of the machine hurts both alike; the table gives medians and the
ratio cadquad / gmsh (above 1: cadquad is slower).

Size fields: the dock at h = 0.02 (submapped) and the two-hole plate at
h = 0.0088 (the general pipeline) given as a constant, as a Python callable,
as ``BoundarySizes`` at the face's vertices and at its outline resampled at
about 5,000 points, and as a ``BackgroundMesh`` (each
giving h everywhere), so every row asks for the same mesh and the ratio to
the constant row is what the size field costs (on the dock the mesh is the
same; on the plate a variable size integrates h along each splitting line
from a sampled lattice, which can place a line's nodes differently).

The comb from STEP: the dock face written to a STEP file (build123d), meshed
from the file by ``cadquad.mesh(path, size=callable)`` and by gmsh
(``occ.importShapes`` of the same file, the same Python callable through
``setSizeCallback``), alternately.

Multi-face part: a build123d plate with a grid of pockets (many planar faces)
meshed by ``cadquad.mesh(part, size, workers=N)``; skipped, saying why, when
build123d or the OCP adapter is not available.

Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import sys

import _common  # noqa: F401  (puts tests/ on sys.path)
from _common import fmt, machine_header, median, timed_cpu, warm_up
from domains import CATALOGUE
from gmsh_peer import mesh_with_gmsh

#: (case name, catalogue domain, size): single faces of about 25,000 quads
CASES = (
    ("dock h=0.02", "dock", 0.02),
    ("plate_two_holes h=0.0088", "plate_two_holes", 0.0088),
    ("gear h=0.0101", "gear", 0.0101),
)


def _ratio(a, b):
    return a / b if a == a and b == b and b > 0 else float("nan")


def single_faces(repeats: int, scale: float) -> None:
    import cadquad

    print("### Single face, ~25,000 quads\n")
    print(
        "| case | cadquad quads | gmsh quads | gmsh tris left | cadquad s | gmsh s "
        "| ratio cadquad/gmsh | cadquad CPU s | gmsh CPU s | CPU ratio |"
        "\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    for label, name, h in CASES:
        d = CATALOGUE[name]
        h = h * scale
        t_cq, t_gm, c_cq, c_gm = [], [], [], []
        n_cq = n_gm = n_tri = "-"
        errors = []
        for rep in range(repeats):
            order = ("cadquad", "gmsh") if rep % 2 == 0 else ("gmsh", "cadquad")
            for tool in order:
                if tool == "cadquad":
                    try:
                        m, t, c = timed_cpu(cadquad.mesh, d.geometry, size=h)
                        t_cq.append(t)
                        c_cq.append(c)
                        n_cq = m.n_quads
                    except Exception as exc:  # a failure is a result
                        errors.append(f"cadquad: {type(exc).__name__}: {exc}")
                else:
                    r, _, c = timed_cpu(mesh_with_gmsh, d.geometry, h)
                    if r.ok:
                        t_gm.append(r.wall_time)
                        c_gm.append(c)
                        n_gm, n_tri = r.n_quads, r.n_triangles
                    else:
                        errors.append(f"gmsh: {r.error}")
        a, b = median(t_cq), median(t_gm)
        ca, cb = median(c_cq), median(c_gm)
        case = label if scale == 1 else f"{name} h={h:g}"
        print(
            f"| {case} | {n_cq} | {n_gm} | {n_tri} | {fmt(a, '.2f')} | {fmt(b, '.2f')} "
            f"| {fmt(_ratio(a, b), '.1f')} | {fmt(ca, '.2f')} | {fmt(cb, '.2f')} "
            f"| {fmt(_ratio(ca, cb), '.1f')} |",
            flush=True,
        )
        for e in sorted(set(errors)):
            print(f"  - {case}: {e}")
    print(
        f"\nmedians of {repeats} alternating run(s); gmsh time covers geometry, "
        "generate(2) and extraction; CPU s is this process's CPU time.\n"
    )


class _Flat:
    """``h`` everywhere, as a Python callable on model points (picklable)."""

    def __init__(self, h):
        self.h = h

    def __call__(self, p):
        import numpy as np

        return np.full(len(p), self.h)


#: (catalogue domain, size) of the size-field table: the submapped dock and a face
#: of the general pipeline (the two-hole plate, 1,446 boundary vertices)
SIZE_FIELD_FACES = (("dock", 0.02), ("plate_two_holes", 0.0088))


def _flat_fields(g, h):
    """The size ``h`` everywhere as five rows: constant, callable, BoundarySizes, BackgroundMesh.

    ``(label, make)`` pairs: each row's field is made afresh before each run (untimed),
    so what a field builds on its first call (``BoundarySizes``' lattices with more
    than 256 points) is in every run's time. ``BoundarySizes`` twice: at the face's
    vertices, and at its outline resampled at about 5,000 points.
    """
    import numpy as np
    import shapely

    import cadquad

    def vertices(geom):
        return np.concatenate([np.asarray(r.coords)[:-1] for r in (geom.exterior, *geom.interiors)])

    verts = vertices(g)
    dense = vertices(shapely.segmentize(g, g.length / 5000))
    x0, y0, x1, y1 = g.bounds
    gx, gy = np.meshgrid(np.linspace(x0, x1, 31), np.linspace(y0, y1, 31))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    a = (np.arange(30)[:, None] * 31 + np.arange(30)[None, :]).ravel()
    tri = np.concatenate(
        [np.column_stack([a, a + 1, a + 32]), np.column_stack([a, a + 32, a + 31])]
    )
    return [
        ("constant", lambda: h),
        ("callable", lambda: _Flat(h)),
        (
            f"BoundarySizes ({len(verts)} vertices)",
            lambda: cadquad.BoundarySizes(verts, np.full(len(verts), h)),
        ),
        (
            f"BoundarySizes ({len(dense)} outline points)",
            lambda: cadquad.BoundarySizes(dense, np.full(len(dense), h)),
        ),
        (
            "BackgroundMesh (1,800 triangles)",
            lambda: cadquad.BackgroundMesh(pts, tri, np.full(len(pts), h)),
        ),
    ]


def size_fields(repeats: int, scale: float) -> None:
    import cadquad

    print("### Size fields (h everywhere, given five ways)\n")
    print(
        "| face | size | quads | median s | CPU s | ratio to constant | CPU ratio |"
        "\n|---|---|---:|---:|---:|---:|---:|"
    )
    for name, h in SIZE_FIELD_FACES:
        g = CATALOGUE[name].geometry
        h = h * scale
        cases = _flat_fields(g, h)
        times = {label: [] for label, _ in cases}
        cpus = {label: [] for label, _ in cases}
        quads = {}
        for _ in range(repeats):
            for label, make in cases:  # interleaved, so a slow phase hurts every row
                m, t, c = timed_cpu(cadquad.mesh, g, size=make())
                times[label].append(t)
                cpus[label].append(c)
                quads[label] = m.n_quads
        base, cbase = median(times["constant"]), median(cpus["constant"])
        for label, _ in cases:
            t, c = median(times[label]), median(cpus[label])
            print(
                f"| {name} h={h:g} | {label} | {quads[label]} | {fmt(t, '.2f')} | {fmt(c, '.2f')} "
                f"| {fmt(_ratio(t, base), '.2f')} | {fmt(_ratio(c, cbase), '.2f')} |",
                flush=True,
            )
    print()


def comb_from_step(repeats: int, scale: float) -> None:
    import os
    import tempfile
    import time

    import cadquad

    try:
        import build123d as bd
    except ImportError as exc:
        print(f"### The comb from STEP\n\nskipped: {exc}\n")
        return
    g = CATALOGUE["dock"].geometry
    h = 0.02 * scale
    face = bd.Face(bd.Wire.make_polygon([(x, y, 0) for x, y in g.exterior.coords[:-1]]))
    path = os.path.join(tempfile.mkdtemp(), "comb.step")
    bd.export_step(face, path)
    size = _Flat(h)

    def gmsh_step():
        import gmsh
        from gmsh_peer import QUAD_OPTIONS, _extract, _set_size

        gmsh.initialize(interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.option.setNumber("General.NumThreads", 1)
            t0 = time.perf_counter()
            gmsh.model.occ.importShapes(path)
            gmsh.model.occ.synchronize()
            _set_size(gmsh, size)
            for name, value in QUAD_OPTIONS.items():
                gmsh.option.setNumber(name, value)
            gmsh.model.mesh.generate(2)
            _, quads, tris = _extract(gmsh)
            return len(quads), len(tris), time.perf_counter() - t0
        finally:
            gmsh.finalize()

    print(f"### The comb from STEP, callable size h = {h:g}\n")
    t_cq, t_gm = [], []
    for rep in range(repeats):
        for tool in ("cadquad", "gmsh") if rep % 2 == 0 else ("gmsh", "cadquad"):
            if tool == "cadquad":
                m, t, _ = timed_cpu(cadquad.mesh, path, size=size)
                t_cq.append(t)
                n_cq = m.n_quads
            else:
                n_gm, n_tri, t = gmsh_step()
                t_gm.append(t)
    a, b = median(t_cq), median(t_gm)
    print("| cadquad quads | gmsh quads | gmsh tris left | cadquad s | gmsh s | ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    ratio = fmt(_ratio(a, b), ".2f")
    print(f"| {n_cq} | {n_gm} | {n_tri} | {fmt(a, '.2f')} | {fmt(b, '.2f')} | {ratio} |\n")


def pocketed_plate(n: int = 4, width: float = 4.0):
    """A 4 x 4 x 0.5 plate with an n x n grid of 0.6 x 0.6 x 0.3 pockets (build123d)."""
    import build123d as bd

    plate = bd.Box(width, width, 0.5)
    pitch = width / n
    for i in range(n):
        for j in range(n):
            x = -width / 2 + pitch * (i + 0.5)
            y = -width / 2 + pitch * (j + 0.5)
            pocket = bd.Pos(x, y, 0.25 - 0.15) * bd.Box(0.6, 0.6, 0.3)
            plate = plate - pocket
    return plate


def multi_face(size: float, repeats: int) -> None:
    import os

    import cadquad

    print("### Multi-face part, workers\n")
    try:
        part = pocketed_plate()
        n_faces = len(part.faces())
        cadquad.mesh(part, size=4 * size, errors="skip")  # warm the adapter up
    except Exception as exc:  # build123d or the adapter is missing: say so, skip
        print(f"skipped: {type(exc).__name__}: {exc}\n")
        return
    print(f"pocketed plate, {n_faces} faces, h = {size:g}, {os.cpu_count()} CPUs\n")
    print("| workers | quads | faces failed | median s | speed-up |\n|---:|---:|---:|---:|---:|")
    base = None
    failures = {}
    for workers in (None, 2):
        times, n, nf = [], "-", "-"
        for _ in range(repeats):
            try:
                m, t, _ = timed_cpu(cadquad.mesh, part, size=size, workers=workers, errors="skip")
            except Exception as exc:  # a failure is a result
                print(f"| {workers or 1} | failed: {type(exc).__name__}: {exc} | | | |")
                break
            times.append(t)
            n, nf = m.n_quads, len(m.failed_faces)
            failures.update(m.failed_faces)
        t = median(times)
        base = t if base is None else base
        print(
            f"| {workers or 1} | {n} | {nf} | {fmt(t, '.2f')} | {fmt(_ratio(base, t), '.2f')} |",
            flush=True,
        )
    for fid, why in sorted(failures.items()):
        print(f"  - face {fid} failed: {why}")
    print()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="4x coarser sizes, one repeat")
    ap.add_argument("--part-size", type=float, default=0.04, help="h on the multi-face part")
    ap.add_argument("--no-part", action="store_true")
    ap.add_argument(
        "--only",
        choices=("faces", "sizes", "comb", "part"),
        help="run one table only (single faces, size fields, the comb from STEP, the part)",
    )
    args = ap.parse_args(argv)
    scale = 4.0 if args.quick else 1.0
    repeats = 1 if args.quick else args.repeats

    warm_up()  # one-time costs (imports, numba's kernels) stay out of the table
    print("## Speed: cadquad vs gmsh\n")
    print(machine_header() + "\n")
    tables = {
        "faces": lambda: single_faces(repeats, scale),
        "sizes": lambda: size_fields(repeats, scale),
        "comb": lambda: comb_from_step(repeats, scale),
        "part": lambda: multi_face(args.part_size * scale, repeats),
    }
    for name, table in tables.items():
        if (args.only or name) == name and not (name == "part" and args.no_part):
            table()
    return 0


if __name__ == "__main__":
    sys.exit(main())
