"""Worst element against what the face's corners allow, face by face.

Every planar face meshed by the benchmark catalogue, the examples, the
issue-16 cases and (``--real``) the STEP parts of ``../shared/real-step/`` is
recorded as it passes through ``cadquad._face.mesh_face_loops``; for each one
this prints its worst scaled Jacobian beside the bound
``min(0.6, 0.9 sin θ_min)`` of :func:`cadquad._worst.face_bound` (θ_min the
sharpest corner of its boundary loops, corners past 90° counting as 90°, since
a quad corner there can always be split), where the worst corner is, the
domain's wall time and the part of it spent in the worst-element pass.

    python benchmarks/worst.py                 # catalogue, examples, issue cases
    python benchmarks/worst.py --real          # also the real parts (slow)
    python benchmarks/worst.py --png docs/     # a picture of each domain's worst spot
    python benchmarks/worst.py gear strip_03   # some cases only
    python benchmarks/worst.py --real --faces  # and every face under its bound, one a row
    python benchmarks/worst.py --parts /work/parts --only bolt --div 30 --png out/
                                               # STEP parts of a folder (or files), face by face

With ``--parts`` every face of each part is judged *on the part*: its corners'
scaled Jacobians signed by the surface normal at the quad's centre (as
``cadquad.quality`` does), against a bound from its corners' angles on the
part (the sum of the quads' angles at each boundary node), beside the same in
the plane the face was meshed in (its layout, where the worst pass works); a
face is under its bound if it is so on the part. Each such face is printed with its
surface kind, layout, both bounds and SJs, and a named cause at its worst
corner (:func:`cause`); ``--png`` draws it in its layout plane, coloured by the
SJ on the part.

A B-rep face meshed more than once (a repair round re-meshes the faces whose
edges changed) counts once, as the mesh it keeps (its recording whose loops are
the face's final loops; else its last). Nothing here asserts: the
numbers are printed for people to read.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import runpy
import sys
import tempfile
import time
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on sys.path)
import numpy as np
from _common import bbox_diagonal

import cadquad
import cadquad._api as _api
import cadquad._brep as _brep
import cadquad._face as _face
from cadquad._geom2d import corner_jacobians
from cadquad._worst import face_bound

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "real-step"

_faces: dict = {}  # B-rep face id (or a running number) -> its last recording
_by_loops: dict = {}  # (B-rep face id, its loops' bytes) -> its recording (see _kept)
_current = {"fid": None, "depth": 0}


def _recording(fn):
    def wrapped(loops, size, *, options=None):
        _current["depth"] += 1  # the rings mesh the rest of a face through here too
        try:
            P, Q, h = fn(loops, size, options=options)
        finally:
            _current["depth"] -= 1
        if _current["depth"] == 0:
            sj = corner_jacobians(P, Q)
            q, c = np.unravel_index(int(np.argmin(sj)), sj.shape)
            key = _current["fid"] if _current["fid"] is not None else ("face", len(_faces))
            _faces[key] = (face_bound(loops), float(sj.min()), P, Q, P[Q[q, c]], sj.min(1))
            if _current["fid"] is not None:
                _by_loops[(key, _loops_key(loops))] = _faces[key]
        return P, Q, h

    return wrapped


def _loops_key(loops) -> bytes:
    return np.concatenate([np.asarray(x, dtype=np.float64) for x in loops]).tobytes()


def _kept(fn):
    """``_brep._assembled`` recording each face as the mesh it keeps: count mending takes a
    face's mesh again from its memo, without meshing it, when the edges it tried go back."""

    def wrapped(model, disc, prepared, *args):
        for fid, loops in prepared.items():
            got = _by_loops.get((fid, _loops_key([uv for *_, uv in loops])))
            if got is not None:
                _faces[fid] = got
        _by_loops.clear()
        return fn(model, disc, prepared, *args)

    return wrapped


def _face_job(fn):
    def wrapped(job):
        _current["fid"] = job[0]
        try:
            return fn(job)
        finally:
            _current["fid"] = None

    return wrapped


_pass_time = [0.0]


def _install():
    rec = _recording(_face.mesh_face_loops)
    _face.mesh_face_loops = rec
    _api.mesh_face_loops = rec
    _brep.mesh_face_job = _face_job(_brep.mesh_face_job)
    _brep._assembled = _kept(_brep._assembled)
    improve = _face.improve_worst

    depth = [0]  # the pass re-splits regions through the face pipeline, and its pass

    def timed(*args, **kw):
        t = time.perf_counter()
        depth[0] += 1
        try:
            return improve(*args, **kw)
        finally:
            depth[0] -= 1
            if not depth[0]:
                _pass_time[0] += time.perf_counter() - t

    _face.improve_worst = timed


class StripSize:
    """``h = h0 + rate y``: the README's steeply graded strips."""

    def __init__(self, h0, rate):
        self.h0, self.rate = h0, rate

    def __call__(self, p):
        p = np.asarray(p, dtype=float)
        return self.h0 + self.rate * p[..., 1]


class HoleSize:
    """``h = min(h0 + rate (r - a), hmax)`` about a hole of radius ``a`` at the origin."""

    def __init__(self, a, h0, rate, hmax):
        self.a, self.h0, self.rate, self.hmax = a, h0, rate, hmax

    def __call__(self, p):
        p = np.asarray(p, dtype=float)
        r = np.hypot(p[..., 0], p[..., 1])
        return np.minimum(self.h0 + self.rate * np.maximum(r - self.a, 0.0), self.hmax)


def straight_gear(teeth=24, module=0.08, bore=0.3):
    """A gear with straight (trapezoidal) flanks and short root lands, as in issue 16."""
    from shapely.geometry import Point, Polygon
    from shapely.geometry.polygon import orient

    rp = module * teeth / 2
    ra, rf = rp + module, rp - 1.25 * module
    pitch = 2 * math.pi / teeth
    pts = []
    for k in range(teeth):
        phi = k * pitch
        # root land 0.15 pitch, flank, tip land 0.25 pitch, flank
        for a, r in ((-0.5, rf), (-0.35, rf), (-0.125, ra), (0.125, ra), (0.35, rf)):
            pts.append((r * math.cos(phi + a * pitch), r * math.sin(phi + a * pitch)))
    hole = Point(0, 0).buffer(bore, quad_segs=32).exterior.coords
    return orient(Polygon(pts, [hole]), 1.0)


def _issue_cases():
    from shapely.geometry import Point, box

    plate = box(-1, -1, 1, 1).difference(Point(0, 0).buffer(0.2, quad_segs=90))
    kirsch = box(-0.5, -1, 0.5, 1).difference(Point(0, 0).buffer(0.05, quad_segs=90))
    cases = {
        "gear_straight": (straight_gear(), 0.02),
        "strip_03": (box(0, 0, 1, 0.3), StripSize(0.03, 0.3)),
        "strip_04": (box(0, 0, 1, 0.4), StripSize(0.04, 0.2)),
        "plate_hole_fine": (plate, HoleSize(0.2, 0.00125, 0.12, 0.08)),
        "kirsch_graded": (kirsch, HoleSize(0.05, 0.005, 0.15, 0.08)),
    }
    try:  # example 08's bracket at the coarser cap of its docstring (2 mm): CadQuery
        cases["bracket_cap2"] = (bracket_top(), BracketSize(2.0))
    except ImportError:
        pass
    return cases


class BracketSize:
    """Example 08's size: 0.8 mm at the holes, + 0.25 per mm, capped at ``cap``."""

    def __init__(self, cap):
        self.cap = cap

    def __call__(self, p):
        p = np.asarray(p, dtype=float)
        d = np.sqrt(((p[:, None, :2] - BRACKET_HOLES[None]) ** 2).sum(-1)).min(1) - 3.25
        return np.clip(0.8 + 0.25 * d, 0.8, self.cap)


BRACKET_HOLES = np.array([(10, 50), (10, 32), (50, 10), (68, 10)], dtype=float)


def bracket_top():
    """The top face of example 08's filleted L bracket, as a CadQuery selection."""
    import cadquery as cq

    outline = [(0, 0), (80, 0), (80, 20), (20, 20), (20, 60), (0, 60)]
    part = cq.Workplane("XY").polyline(outline).close().extrude(5.0).edges("|Z").fillet(5.0)
    part = part.faces(">Z").workplane().pushPoints(BRACKET_HOLES.tolist()).hole(6.5)
    return part.faces(">Z")


def _run_example(path: Path, out: Path):
    os.environ["CADQUAD_EXAMPLES_OUT"] = str(out)
    with contextlib.redirect_stdout(io.StringIO()):
        runpy.run_path(str(path), run_name="__main__")


def _real_part(path: Path):
    """As ``real_parts.py`` does: h = bounding-box diagonal / 60, faces that fail skipped."""
    cadquad.mesh(str(path), size=bbox_diagonal(path) / 60, errors="skip")


def _part(path: Path, div: float):
    """One STEP part at ``h = diagonal / div``, faces that fail skipped; its mesh."""
    return cadquad.mesh(str(path), size=bbox_diagonal(path) / div, errors="skip")


def corner_measures(P3, Q, normals):
    """Per corner of ``Q``: scaled Jacobian and angle (radians) about ``normals``."""
    C = P3[Q]
    e1 = np.roll(C, -1, axis=1) - C
    e2 = np.roll(C, 1, axis=1) - C
    cr = np.einsum("mkc,mc->mk", np.cross(e1, e2), normals)
    dot = np.einsum("mkc,mkc->mk", e1, e2)
    with np.errstate(invalid="ignore", divide="ignore"):
        sj = cr / (np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2))
    return np.where(np.isfinite(sj), sj, -1.0), np.arctan2(cr, dot) % (2 * np.pi)


def bound_of(theta_min: float) -> float:
    """``face_bound``'s rule for a sharpest corner ``theta_min`` (radians)."""
    return min(0.6, 0.9 * math.sin(min(theta_min, math.pi / 2)))


def cause(fm, sj, ang, flat_ok: bool) -> str:
    """A name for what holds a face's worst corner under its bound (on the part).

    ``sj``, ``ang``: the face's corner SJs and angles on the part; ``flat_ok``:
    its layout-plane mesh is at its bound (then the lifting is the cause).
    """
    Q = np.asarray(fm.quads)
    q, c = np.unravel_index(int(np.argmin(sj)), sj.shape)
    b = int(Q[q, c])
    onb = np.asarray(fm.edge_ids) >= 0
    val = np.bincount(Q.ravel(), minlength=len(onb))
    theta = np.bincount(Q.ravel(), weights=ang.ravel(), minlength=len(onb))
    if flat_ok:
        return f"lifted (flat at bound; layout distortion {fm.distortion:.2f})"
    if onb[Q[q]].all():
        return "quad on boundary nodes only"
    if onb[b]:
        t = math.degrees(theta[b])
        ideal = max(1, round(t / 90))
        if val[b] > ideal:
            return f"boundary node {t:.0f}° in {val[b]} quads"
        if val[b] < ideal:
            return f"obtuse boundary corner {t:.0f}° in {val[b]} quad(s)"
        return f"boundary node {t:.0f}° in {val[b]} quad(s), corner {math.degrees(ang[q, c]):.0f}°"
    far = [int(n) for n in Q[q] if onb[n]]
    tag = f"interior node, valence {val[b]}"
    return tag + (f", quad touches boundary ({len(far)} nodes)" if far else "")


def part_faces(name: str, mesh) -> list[dict]:
    """Every face of ``mesh`` judged on the part and in its layout (see the module doc)."""
    rows = []
    P = np.asarray(mesh.points, dtype=float)
    for fid, fm in sorted(mesh.faces.items()):
        Q = np.asarray(fm.quads)
        if not len(Q):
            continue
        sj, ang = corner_measures(P[np.asarray(fm.nodes)], Q, fm.normals())
        onb = np.asarray(fm.edge_ids) >= 0
        theta = np.bincount(Q.ravel(), weights=ang.ravel(), minlength=len(onb))
        b3 = bound_of(float(theta[onb].min())) if onb.any() else 0.6
        rec = _faces.get(fid)
        fb, fsj = (rec[0], rec[1]) if rec is not None else (b3, float(sj.min()))
        s3 = float(sj.min())
        row = dict(part=name, fid=fid, kind=fm.surface, layout=fm.flattening or "plane")
        row.update(quads=len(Q), bound=b3, sj=s3, fbound=fb, fsj=fsj)
        row["under"] = s3 < b3 - 1e-9  # on the part; the layout's judgement beside it
        row["cause"] = cause(fm, sj, ang, fsj >= fb - 1e-9) if row["under"] else ""
        row["rec"] = rec
        row["sjq"] = sj.min(1)
        rows.append(row)
    return rows


def _face_picture(path, row):
    """A face's layout-plane mesh (as recorded) coloured by each quad's SJ on the part."""
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    P, Q = row["rec"][2], row["rec"][3]
    sjq = row["sjq"] if len(row["sjq"]) == len(Q) else row["rec"][5]
    fig = Figure(figsize=(11, 5.5), dpi=90)
    q = int(np.argmin(sjq))
    at = P[Q[q]].mean(0)
    span = 3 * float(np.ptp(P[Q[q]], axis=0).max())
    for k in range(2):  # the whole face, and framed on its worst quad
        ax = fig.add_subplot(1, 2, k + 1)
        pc = PolyCollection(P[Q], array=sjq, cmap="RdYlGn", clim=(0, 1))
        pc.set_edgecolor("k")
        pc.set_linewidth(0.3 + 0.5 * k)
        ax.add_collection(pc)
        ax.plot(*P[Q[q]].T, "b.", ms=6)
        ax.autoscale_view()
        if k:
            ax.set_xlim(at[0] - span, at[0] + span)
            ax.set_ylim(at[1] - span, at[1] + span)
        ax.set_aspect("equal")
    fig.suptitle(
        f"{row['part']} face {row['fid']} ({row['kind']}, {row['layout']}): "
        f"SJ {row['sj']:.3f} / bound {row['bound']:.3f}; {row['cause']}",
        fontsize=8,
    )
    fig.colorbar(pc, ax=ax, shrink=0.6)
    fig.tight_layout()
    fig.savefig(path)


def run_parts(args) -> int:
    """``--parts``: each STEP part's faces under their bound, one a row."""
    paths = []
    for p in args.parts:
        p = Path(p)
        paths += sorted(p.glob("*.st*p")) if p.is_dir() else [p]
    if args.only:
        paths = [p for p in paths if any(o in p.name for o in args.only)]
    if args.png:
        args.png.mkdir(parents=True, exist_ok=True)
    summary, under_rows = [], []
    for path in paths:
        _faces.clear()
        _pass_time[0] = 0.0
        t0 = time.process_time()
        try:
            mesh = _part(path, args.div)
        except Exception as exc:  # a failure is a result
            summary.append(f"| {path.stem} | FAILED {type(exc).__name__}: {exc} |")
            continue
        cpu = time.process_time() - t0
        rows = part_faces(path.stem, mesh)
        under = [r for r in rows if r["under"]]
        worst = min(rows, key=lambda r: r["sj"] - r["bound"])
        low = min(rows, key=lambda r: r["sj"])
        summary.append(
            f"| {path.stem} | {len(rows)} | {len(under)} | {low['sj']:.3f} ({low['fid']}, "
            f"bound {low['bound']:.3f}) | {worst['fid']} | {worst['sj']:.3f} "
            f"| {worst['bound']:.3f} | {cpu:.2f} "
            f"| {_pass_time[0]:.2f} |"
        )
        print(summary[-1], flush=True)
        for r in sorted(under, key=lambda r: r["sj"] - r["bound"]):
            under_rows.append(
                f"| {r['part']} | {r['fid']} | {r['kind']} | {r['layout']} | {r['quads']} "
                f"| {r['bound']:.3f} | {r['sj']:.3f} | {r['fbound']:.3f} | {r['fsj']:.3f} "
                f"| {r['cause']} |"
            )
            if args.png and r["rec"] is not None:
                _face_picture(args.png / f"{r['part']}_f{r['fid']}.png", r)
    print()
    print(f"h = diagonal / {args.div:g}; SJ and bound on the part (and in the layout plane)")
    print()
    print(
        "| part | faces | under bound | worst SJ (face, bound) | furthest under: face | SJ "
        "| bound | CPU s | pass s |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    print("\n".join(summary))
    print()
    print("| part | face | surface | layout | quads | bound | SJ | flat bound | flat SJ | cause |")
    print("|---|---:|---|---|---:|---:|---:|---:|---:|---|")
    print("\n".join(under_rows))
    return 0


def _picture(path, name, P, Q, at, sjq, bound):
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    # framed on the quads at the worst corner: four of their extents each way
    star = (np.abs(P[Q] - at).max(-1) < 1e-12).any(1)
    span = 4 * float(np.ptp(P[Q[star]].reshape(-1, 2), axis=0).max())
    near = (np.abs(P[Q] - at).max(-1) < 2 * span).any(1)
    fig = Figure(figsize=(4, 4), dpi=80)
    ax = fig.add_subplot()
    pc = PolyCollection(P[Q[near]], array=sjq[near], cmap="RdYlGn", clim=(0, 1))
    pc.set_edgecolor("k")
    pc.set_linewidth(0.4)
    ax.add_collection(pc)
    ax.set_xlim(at[0] - span, at[0] + span)
    ax.set_ylim(at[1] - span, at[1] + span)
    ax.set_aspect("equal")
    ax.set_title(f"{name}: SJ {sjq[near].min():.3f} (bound {bound:.3f})", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None) -> int:
    from domains import CATALOGUE

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--real", action="store_true", help="also the STEP parts of ../shared")
    ap.add_argument("--no-examples", action="store_true")
    ap.add_argument("--png", type=Path, help="a picture of each domain's worst spot here")
    ap.add_argument("--faces", action="store_true", help="then every face under its bound")
    ap.add_argument("--parts", nargs="+", help="STEP files or folders: their faces, judged")
    ap.add_argument("--only", nargs="+", help="with --parts: names containing one of these")
    ap.add_argument("--div", type=float, default=60, help="with --parts: h = diagonal / div")
    args = ap.parse_args(argv)
    _install()
    if args.parts:
        return run_parts(args)
    jobs = []
    for name, d in CATALOGUE.items():
        jobs.append((name, lambda d=d: cadquad.mesh(d.geometry, size=d.size)))
    for name, (g, s) in _issue_cases().items():
        jobs.append((name, lambda g=g, s=s: cadquad.mesh(g, size=s)))
    tmp = Path(tempfile.mkdtemp(prefix="cadquad-worst-"))
    if not args.no_examples:
        for ex in sorted((ROOT / "examples").glob("0*.py")):
            if ex.stem.startswith("07"):
                continue  # adaptive remeshing: its meshes are the catalogue's kind, and slow
            jobs.append((ex.stem, lambda ex=ex: _run_example(ex, tmp)))
    if args.real:
        for step in sorted(REAL.glob("*.st*p")):
            jobs.append((step.name, lambda step=step: _real_part(step)))
    if args.names:
        jobs = [j for j in jobs if j[0] in args.names]
    if args.png:
        args.png.mkdir(parents=True, exist_ok=True)
    print("| domain | faces | under bound | worst SJ | its bound | at | total s | pass s |")
    print("|---|---:|---:|---:|---:|---|---:|---:|")
    under_rows = []
    for name, job in jobs:
        _faces.clear()
        _pass_time[0] = 0.0
        t0 = time.perf_counter()
        try:
            job()
        except Exception as exc:  # a failure is a result
            print(f"| {name} | FAILED {type(exc).__name__}: {exc} |")
            continue
        wall = time.perf_counter() - t0
        if not _faces:
            continue
        keys = list(_faces)
        gap = [_faces[k][1] - _faces[k][0] for k in keys]
        b, sj, P, Q, at, sjq = _faces[keys[int(np.argmin(gap))]]
        under = sum(g < -1e-9 for g in gap)
        for k, g in zip(keys, gap):
            if g < -1e-9:
                fb, fsj, _, fQ, fat, _ = _faces[k]
                fid = k if isinstance(k, int) else "-"
                under_rows.append(
                    f"| {name} | {fid} | {fb:.3f} | {fsj:.4f} | {len(fQ)} "
                    f"| ({fat[0]:.4g}, {fat[1]:.4g}) |"
                )
        print(
            f"| {name} | {len(_faces)} | {under} | {sj:.3f} | {b:.3f} "
            f"| ({at[0]:.4g}, {at[1]:.4g}) | {wall:.2f} | {_pass_time[0]:.2f} |",
            flush=True,
        )
        if args.png:
            _picture(args.png / f"worst_{name}.png", name, P, Q, at, sjq, b)
    if args.faces and under_rows:
        print()
        print("| domain | face | bound | worst SJ | quads | at |")
        print("|---|---:|---:|---:|---:|---|")
        print("\n".join(under_rows))
    return 0


if __name__ == "__main__":
    import warnings

    np.seterr(all="ignore")
    warnings.simplefilter("ignore")  # the real parts' skipped curved faces
    sys.exit(main())
