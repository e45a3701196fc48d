"""The worst quad of each real part beside the sharpest CAD corner of its face (issue 14, bar 1).

    python benchmarks/cad_corners.py                      # the parts of real_parts_all.py
    python benchmarks/cad_corners.py --only b3d_M6_screw occt_bm2_lever --faces 4

Each part is meshed whole as in ``real_parts_all.py`` (``h = bbox diagonal / 60``,
``errors="skip"``, curved faces on). For the ``--faces`` faces with the worst
scaled Jacobian (signed by the surface normal) this prints the face's surface,
its worst SJ, and its sharpest corner in the CAD model, measured on the surface
and not on the discretized boundary: at each vertex of each wire, the angle on
the face's side between the two edges leaving it, taken along short chords of
the edges (a ten-thousandth of their parameter range, so that a tangency, a
0° cusp, is told from a 360° one), about the face's outward normal there. The
bound of issue 16, ``min(0.6, 0.9 sin θ)`` with ``θ`` that corner (at most 90°),
is what the face's corners allow any quad mesh: below 0.3 where ``θ < 19.5°``.
Also shown is the bound of the discretized loops the mesher saw
(``_worst.face_bound``; a chord of a curved edge makes a corner sharper or
blunter than the CAD one).

Nothing here asserts: the numbers are printed for people to read.
"""

from __future__ import annotations

import argparse
import math
import sys

import _common  # noqa: F401  (puts tests/ on sys.path)
import numpy as np
from _common import bbox_diagonal
from real_parts import DEFAULT_DIR, parts_in
from real_parts_all import EXTRA_DIR

_CHORD = 1e-4  # chord of an edge, as a fraction of its parameter range


def _vec(p) -> np.ndarray:
    return np.array([p.X(), p.Y(), p.Z()])


def cad_corners(face) -> list[tuple[float, np.ndarray]]:
    """``(angle in degrees, vertex point)`` at every vertex of every wire of ``face``."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface
    from OCP.BRepLProp import BRepLProp_SLProps
    from OCP.BRepTools import BRepTools_WireExplorer
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf
    from OCP.TopAbs import TopAbs_REVERSED, TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    surf = BRep_Tool.Surface_s(face)
    props = BRepAdaptor_Surface(face)

    def normal(p):
        u, v = GeomAPI_ProjectPointOnSurf(p, surf).LowerDistanceParameters()
        lp = BRepLProp_SLProps(props, u, v, 1, 1e-9)
        if not lp.IsNormalDefined():
            return None  # a pole or an apex: no corner to measure there
        n = _vec(lp.Normal())
        return -n if face.Orientation() == TopAbs_REVERSED else n

    out = []
    wires = TopExp_Explorer(face, TopAbs_WIRE)
    while wires.More():
        walk = BRepTools_WireExplorer(TopoDS.Wire_s(wires.Current()), face)
        ends = []  # per edge in wire order: start, a point just after it, end, one just before
        while walk.More():
            e = walk.Current()
            walk.Next()
            if BRep_Tool.Degenerated_s(e):
                continue
            c = BRepAdaptor_Curve(e)
            t0, t1 = c.FirstParameter(), c.LastParameter()
            d = _CHORD * (t1 - t0)
            pts = [c.Value(t) for t in (t0, t0 + d, t1, t1 - d)]
            if e.Orientation() == TopAbs_REVERSED:
                pts = [pts[2], pts[3], pts[0], pts[1]]
            ends.append(pts)
        for k, (_, _, end, before) in enumerate(ends):
            start, after, _, _ = ends[(k + 1) % len(ends)]
            p = _vec(end)
            back = _vec(before) - p
            ahead = _vec(after) - _vec(start)
            n = normal(end)
            if n is None:
                continue
            ang = math.degrees(math.atan2(np.dot(np.cross(ahead, back), n), np.dot(ahead, back)))
            out.append((ang % 360.0, p))
        wires.Next()
    return out


def report(path, div: float, n_faces: int) -> list[str]:
    from cadquad.adapters import ocp

    import cadquad
    from cadquad import _brep
    from cadquad._export._cells import cell_quality
    from cadquad._worst import face_bound

    h = bbox_diagonal(path) / div
    bounds = {}  # the discretized loops' bound of each face, at its last meshing
    job = _brep.mesh_face_job  # wrapped in this process: workers=1 below

    def job_bound(j):
        r = job(j)
        bounds[j[0]] = face_bound(j[1])
        return r

    _brep.mesh_face_job = job_bound
    try:
        mesh = cadquad.mesh(str(path), size=h, errors="skip", workers=1)
    finally:
        _brep.mesh_face_job = job
    sj = np.asarray(cell_quality(mesh)["scaled_jacobian"])
    fids = np.asarray(mesh.face_ids)
    worst = sorted((float(sj[fids == f].min()), f) for f in mesh.faces)[:n_faces]
    faces = ocp.face_ids(ocp.read_file(str(path)))
    rows = []
    for s, fid in worst:
        corners = cad_corners(faces[fid])
        theta, where = min(corners, key=lambda c: c[0]) if corners else (90.0, np.zeros(3))
        bound = min(0.6, 0.9 * math.sin(math.radians(min(theta, 90.0))))
        fm = mesh.faces[fid]
        rows.append(
            f"| {path.name} | {fid} | {fm.surface} | {len(fm.quads)} | {s:.3f} | {theta:.2f} "
            f"| ({', '.join(f'{x:.4g}' for x in where)}) | {bound:.3f} "
            f"| {bounds.get(fid, float('nan')):.3f} |"
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="file names or stems")
    ap.add_argument("--div", type=float, default=60.0)
    ap.add_argument("--faces", type=int, default=1, help="worst faces shown per part")
    args = ap.parse_args(argv)
    print(
        "| part | face | surface | quads | SJ min | sharpest CAD corner ° | at | its bound "
        "| bound of the discretized loops |"
    )
    print("|---|---:|---|---:|---:|---:|---|---:|---:|")
    for folder in (DEFAULT_DIR, EXTRA_DIR):
        for path in [
            p
            for p in parts_in(folder, None)
            if not args.only or p.name in args.only or p.stem in args.only
        ]:
            for row in report(path, args.div, args.faces):
                print(row, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
