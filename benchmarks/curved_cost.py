"""What a curved face costs beside a planar one with as many quads (issue 14, bar 3).

    python benchmarks/curved_cost.py                      # ~2k and ~10k quads, 5 repeats
    python benchmarks/curved_cost.py --targets 2000 --repeats 3 --no-profile

Bar 3 of issue 14: "curved faces cost at most 1.5x a planar face with as
many quads". Each face below is one build123d face, meshed alone with
``cadquad.mesh(face, size=h)``; ``h`` is chosen per face so that the quad
count comes near the target (``h = sqrt(area / target)``, then corrected
once by the count it gave). The faces:

- plane rectangle: 100 x 50 (the reference the bar names);
- plane with a hole: the same rectangle with a central bore of radius 15
  (a planar face that takes the general splitting path, not a mapped grid);
- cylinder: the side of a cylinder r = 10, height 50 (a seam, unrolled);
- cone: the side of a cone r = 15 to 5, height 40 (unrolled to a sector);
- torus: the fillet ring (r = 5) of a cylinder r = 20's top edge;
- B-spline: the side of a loft through a circle, an ellipse and a circle
  (a periodic B-spline surface, laid flat by arc length).

Each case is meshed once untimed (warm: numba's kernels, OCP loaded), then
``--repeats`` times; the table gives the median wall and CPU seconds, seconds
per 1000 quads and the ratio of that to the planar rectangle's at the same
target (and to the plane with a hole). Unless ``--no-profile``, the curved
cases at the largest target are then run once under cProfile together and the
top entries by cumulative and by own time are printed. Timings are printed,
never asserted; on a shared machine the CPU column is the steadier one.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time

import _common  # noqa: F401  (puts tests/ on sys.path)
from _common import machine_header, median

PLANAR = ("plane rectangle", "plane with a hole")


def faces() -> dict:
    """The faces of the benchmark, by name (build123d faces)."""
    from build123d import (
        Axis,
        Circle,
        Cone,
        Cylinder,
        Ellipse,
        GeomType,
        Location,
        Rectangle,
        fillet,
        loft,
    )

    def one(shape, kind):
        (face,) = shape.faces().filter_by(kind)
        return face

    rect = Rectangle(100, 50)
    ring = fillet(Cylinder(20, 30).edges().group_by(Axis.Z)[-1], radius=5)
    sections = [
        Circle(10),
        Ellipse(14, 8).moved(Location((2, 0, 20))),
        Circle(9).moved(Location((0, 1, 40))),
    ]
    return {
        "plane rectangle": rect.faces()[0],
        "plane with a hole": (rect - Circle(15)).faces()[0],
        "cylinder": one(Cylinder(10, 50), GeomType.CYLINDER),
        "cone": one(Cone(15, 5, 40), GeomType.CONE),
        "torus": one(ring, GeomType.TORUS),
        "B-spline": one(loft(sections), GeomType.BSPLINE),
    }


def size_for(face, target: int) -> tuple[float, object]:
    """A size giving about ``target`` quads on ``face``, and the mesh it gave."""
    import cadquad

    h = (face.area / target) ** 0.5
    mesh = cadquad.mesh(face, size=h)
    h *= (mesh.n_quads / target) ** 0.5
    return h, cadquad.mesh(face, size=h)


def measure(face, h: float, repeats: int) -> dict:
    import cadquad

    walls, cpus = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        mesh = cadquad.mesh(face, size=h)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    (fm,) = mesh.faces.values()
    return {
        "quads": mesh.n_quads,
        "wall": median(walls),
        "cpu": median(cpus),
        "flattening": fm.flattening or "-",
        "sj_min": cadquad.quality(mesh).sj_min,
    }


def profile(cases: dict, top: int = 10) -> str:
    """cProfile of meshing every case once, the top entries by cumulative and own time."""
    import cadquad

    prof = cProfile.Profile()
    prof.enable()
    for face, h in cases.values():
        cadquad.mesh(face, size=h)
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out).strip_dirs()
    stats.sort_stats("cumulative").print_stats(top)
    stats.sort_stats("tottime").print_stats(top)
    return out.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", type=int, nargs="+", default=[2000, 10000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-profile", action="store_true")
    args = ap.parse_args(argv)

    from _common import warm_up

    warm_up(gmsh=False)
    print("## Curved faces against a planar face with as many quads\n")
    print(machine_header())
    print(f"- median of {args.repeats} run(s) after one untimed run; one face per call\n")
    print(
        "| face | flattening | target | quads | SJ min | s | CPU s | CPU s / 1000 quads "
        "| ratio to rectangle | ratio to plane with a hole |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    worst = {}
    largest = {}
    for target in args.targets:
        rows = {}
        for name, face in faces().items():
            h, _ = size_for(face, target)  # also the untimed warm run
            rows[name] = measure(face, h, args.repeats)
            if target == max(args.targets) and name not in PLANAR:
                largest[name] = (face, h)
        per = {k: r["cpu"] / r["quads"] * 1000 for k, r in rows.items()}
        for name, r in rows.items():
            ratios = [per[name] / per[p] for p in PLANAR]
            if name not in PLANAR:
                worst[(target, name)] = ratios
            print(
                f"| {name} | {r['flattening']} | {target} | {r['quads']} | {r['sj_min']:.3f} "
                f"| {r['wall']:.3f} | {r['cpu']:.3f} | {per[name]:.3f} "
                f"| {ratios[0]:.2f} | {ratios[1]:.2f} |"
            )
    (t, n), r = max(worst.items(), key=lambda kv: kv[1][0])
    print(
        f"\nworst curved face against the planar rectangle (CPU per quad): {r[0]:.2f}x "
        f"({n}, {t} quads; bar: 1.5x); against the plane with a hole: "
        f"{max(v[1] for v in worst.values()):.2f}x"
    )
    if not args.no_profile:
        print(f"\n### cProfile: the curved faces at ~{max(args.targets)} quads, once each\n")
        print("```")
        print(profile(largest).rstrip())
        print("```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
