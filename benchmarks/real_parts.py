"""cadquad beside gmsh on the planar faces of real STEP parts, one subprocess per tool and part.

    python benchmarks/real_parts.py                      # every *.step / *.stp of the folder
    python benchmarks/real_parts.py --div 60 --repeats 3 --out real_parts.md
    python benchmarks/real_parts.py --only as_ANC101 occt_bm2_lever
    python benchmarks/real_parts.py --cold               # no warm-up: what a one-shot user sees

The folder defaults to ``../shared/real-step/`` beside the repository root;
only files directly in it are read (not subfolders). Each part gets one size,
``h = diagonal of its bounding box / div``.

cadquad: ``cadquad.mesh(path, size=h, errors="skip", workers=N, curved=False)`` (the planar
faces, as gmsh is given them; ``real_parts_all.py`` meshes every face); the time is
the whole user call, reading the STEP file included. Failed faces are
``mesh.failed_faces``; the worst scaled Jacobian is ``cadquad.quality(mesh).sj_min``
(signed with each face's CAD normal).

gmsh: ``occ.importShapes(path)``, ``synchronize``, then only the faces that
cadquad meshes are meshed: cadquad's planar faces (``describe(path)``:
planes and planar B-spline surfaces; gmsh calls the latter "BSpline surface",
not "Plane") are kept visible with their boundary curves and points, all else
is hidden, and ``Mesh.MeshOnlyVisible = 1``. gmsh's surface tags are
cadquad's 1-based face ids (both follow ``TopExp`` order); every run checks
that the kept surfaces have the areas ``describe`` gives, and that no hidden
surface got elements. Options as in ``gmsh_peer.py``: Frontal-Delaunay for
quads (8), ``RecombineAll``, blossom full-quad (3), no subdivision,
``MeshSizeMin = MeshSizeMax = h``, one thread. The time covers importShapes,
synchronize, the selection, ``generate(2)`` and the extraction of nodes and
elements. A gmsh error (e.g. "1D mesh cannot be divided by 2", raised when a
face's boundary has an odd number of segments) is a failure of the part; its
time is still reported. A kept surface left without elements counts as a failed
face. gmsh's worst scaled Jacobian is taken over its quads with cadquad's
``element_quality``, each surface's quads signed by their mean normal.

Every run of a tool on a part is a fresh child process with a timeout (a part
that hangs or crashes does not stop the table). Unless ``--cold``, the child
first meshes untimed a small domain and a small STEP part (numba's kernels,
the OCP/STEP reader and gmsh's OCC import are then loaded): the times are
warm. ``--cold`` gives what a one-shot user sees in a fresh process (numba's
cache itself stays as it is: see ``cadquad._kernels`` for what a fresh install
does). The tools alternate per part
(cadquad then gmsh, ``--repeats`` times); the table gives the median
(``--best``: the minimum) over repeats and the ratio cadquad / gmsh (above 1:
cadquad is slower). Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on sys.path)
from _common import (
    ROOT,
    Report,
    bbox_diagonal,
    child_reply,
    fmt,
    gmsh_options,
    machine_header,
    median,
    run_script_child,
)

DEFAULT_DIR = ROOT.parent / "shared" / "real-step"
#: the small part a warm child meshes (untimed) before the timed call
WARM_PART = DEFAULT_DIR / "occt_header_part.stp"
_MARK = "REAL_PARTS_RESULT "
#: gmsh options of the measured pipeline (as in gmsh_peer.QUAD_OPTIONS)
GMSH_OPTIONS = {
    "General.Terminal": 0,
    "General.NumThreads": 1,
    "Mesh.Algorithm": 8,
    "Mesh.RecombineAll": 1,
    "Mesh.RecombinationAlgorithm": 3,
    "Mesh.SubdivisionAlgorithm": 0,
    "Mesh.MeshSizeFromCurvature": 0,
    "Mesh.MeshOnlyVisible": 1,
}


# --------------------------------------------------------------------------------------
# children: each prints one JSON line after _MARK
# --------------------------------------------------------------------------------------
def _child_info(spec: dict) -> dict:
    """Faces, cadquad's planar faces (ids and areas) and the bounding-box diagonal."""
    from cadquad.adapters import ocp

    shape = ocp.read_file(spec["path"])
    faces = ocp.describe(shape)
    return {
        "faces": len(faces),
        "planar": [f["id"] for f in faces if f["planar"]],
        "areas": [f["area"] for f in faces if f["planar"]],
        "surfaces": sorted({f["surface"] for f in faces}),
        "diagonal": bbox_diagonal(shape),
    }


def _warm_cadquad() -> None:
    from _common import warm_up

    import cadquad

    warm_up(gmsh=False)  # numba's kernels (a face with > 200 boundary nodes)
    if WARM_PART.is_file():
        cadquad.mesh(str(WARM_PART), size=0.2, errors="skip", curved=False)  # the OCP / STEP path


def _child_cadquad(spec: dict) -> dict:
    t = time.perf_counter()
    import cadquad

    t_import = time.perf_counter() - t
    if not spec["cold"]:
        _warm_cadquad()
    t, c = time.perf_counter(), time.process_time()
    try:
        mesh = cadquad.mesh(
            spec["path"], size=spec["h"], errors="skip", workers=spec["workers"], curved=False
        )
    except Exception as exc:  # a whole-part failure is a result, with its time
        wall = time.perf_counter() - t
        return {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "time": wall,
            "cpu": time.process_time() - c,
        }
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    sj = cadquad.quality(mesh).sj_min if mesh.n_quads else None
    return {
        "ok": True,
        "time": wall,
        "cpu": cpu,
        "import_time": t_import,
        "quads": mesh.n_quads,
        "failed": len(mesh.failed_faces),
        "failed_why": {str(k): v for k, v in sorted(mesh.failed_faces.items())},
        "skipped": len(mesh.skipped_faces),
        "sj_min": sj,
    }


def _gmsh_planar(gmsh, path: str, h: float, keep: list[int]) -> dict:
    """Import, keep only the surfaces ``keep`` visible, mesh them and extract the elements."""
    import numpy as np

    gmsh.model.occ.importShapes(path)
    gmsh.model.occ.synchronize()
    keep2 = set(keep)
    keep1 = {
        abs(c)
        for _, c in gmsh.model.getBoundary(
            [(2, t) for t in keep2], combined=False, oriented=False, recursive=False
        )
    }
    keep0 = {
        abs(p)
        for _, p in gmsh.model.getBoundary(
            [(1, c) for c in keep1], combined=False, oriented=False, recursive=False
        )
    }
    kept = {0: keep0, 1: keep1, 2: keep2, 3: set()}
    hide = [(d, t) for d, t in gmsh.model.getEntities() if t not in kept[d]]
    if hide:
        gmsh.model.setVisibility(hide, 0, recursive=False)
    gmsh.model.mesh.generate(2)
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    per_surface = {}
    for _, tag in gmsh.model.getEntities(2):
        types, _, nodes = gmsh.model.mesh.getElements(2, tag)
        per_surface[tag] = {
            int(et): np.asarray(en, dtype=np.int64) for et, en in zip(types, nodes) if len(en)
        }
    return {"node_tags": node_tags, "coords": coords, "per_surface": per_surface}


def _gmsh_sj_min(node_tags, coords, per_surface) -> float | None:
    """Worst scaled Jacobian of gmsh's quads, each surface signed by its quads' mean normal."""
    import numpy as np

    from cadquad._quality import element_quality

    tags = np.asarray(node_tags, dtype=np.int64)
    pts = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(tags)
    worst = None
    for elems in per_surface.values():
        if 3 not in elems:
            continue
        q = order[np.searchsorted(tags, elems[3].reshape(-1, 4), sorter=order)]
        p = pts[q]
        n = np.cross(np.roll(p, -1, axis=1) - p, np.roll(p, 1, axis=1) - p).sum(axis=(0, 1))
        normals = np.tile(n / (np.linalg.norm(n) or 1.0), (len(q), 1))
        s = float(element_quality(pts, q, normals)["scaled_jacobian"].min())
        worst = s if worst is None else min(worst, s)
    return worst


def _warm_gmsh(gmsh) -> None:
    if not WARM_PART.is_file():
        return
    gmsh.initialize(interruptible=False)
    try:
        for name, value in GMSH_OPTIONS.items():
            gmsh.option.setNumber(name, value)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.2)
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
        _gmsh_planar(gmsh, str(WARM_PART), 0.2, list(range(1, 15)))
    except Exception:  # the warm-up only loads code; its result does not matter
        pass
    finally:
        gmsh.finalize()


def _child_gmsh(spec: dict) -> dict:
    t = time.perf_counter()
    import gmsh

    t_import = time.perf_counter() - t
    if not spec["cold"]:
        _warm_gmsh(gmsh)
    h, keep = spec["h"], spec["planar"]
    gmsh.initialize(interruptible=False)
    try:
        for name, value in {**GMSH_OPTIONS, **spec.get("gmsh_opts", {})}.items():
            gmsh.option.setNumber(name, value)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.logger.start()
        t, c = time.perf_counter(), time.process_time()
        try:
            out = _gmsh_planar(gmsh, spec["path"], h, keep)
            error = None
        except Exception as exc:  # gmsh raises plain Exception: a failure of the part
            out, error = None, str(exc) or type(exc).__name__
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        log = gmsh.logger.get()
        gmsh.logger.stop()
        res = {
            "ok": error is None,
            "error": error,
            "time": wall,
            "cpu": cpu,
            "import_time": t_import,
            "log_errors": [m for m in log if m.startswith("Error")][:5],
            "n_warnings": sum(m.startswith("Warning") for m in log),
        }
        # checks, untimed: tags are cadquad's face ids; hidden surfaces stay unmeshed
        areas = dict(zip(keep, spec["areas"]))
        surfaces = {t for _, t in gmsh.model.getEntities(2)}
        res["tag_mismatch"] = sum(
            1
            for t, a in areas.items()
            if t not in surfaces
            or abs(gmsh.model.occ.getMass(2, t) - a) > 1e-6 * max(abs(a), 1e-12)
        )
        res["gmsh_planes"] = sum(gmsh.model.getType(2, t) == "Plane" for t in surfaces)
        if out is None:
            return res
        ps = out["per_surface"]
        res["quads"] = int(sum(len(e.get(3, ())) // 4 for e in ps.values()))
        res["triangles"] = int(sum(len(e.get(2, ())) // 3 for e in ps.values()))
        res["failed"] = sum(1 for t in keep if not ps.get(t))
        res["extra_meshed"] = sum(1 for t, e in ps.items() if e and t not in set(keep))
        res["sj_min"] = _gmsh_sj_min(out["node_tags"], out["coords"], ps)
        return res
    finally:
        gmsh.finalize()


def _child(kind: str, spec: dict) -> int:
    fns = {"info": _child_info, "cadquad": _child_cadquad, "gmsh": _child_gmsh}
    return child_reply(_MARK, fns, kind, spec)


# --------------------------------------------------------------------------------------
# the parent: runs the children, builds the table
# --------------------------------------------------------------------------------------
def run_child(kind: str, spec: dict, timeout: float) -> dict:
    """Run one child of this script; a timeout or a crash is returned as a result, never raised."""
    return run_script_child(Path(__file__), _MARK, kind, spec, timeout)


def _time_cell(runs: list[dict], timeout: float, stat, key="time") -> tuple[str, float]:
    if any(r.get("timeout") for r in runs):
        return f">{timeout:g}", math.nan
    times = [r[key] for r in runs if key in r]
    if not times:
        return "-", math.nan
    t = stat(times)
    return fmt(t, ".2f"), t


def _failed_cell(r: dict, n_planar: int) -> str:
    if r.get("timeout"):
        return "timeout"
    if r.get("crashed"):
        return "crashed"
    if r.get("error"):
        return "error"
    return str(r.get("failed", "-"))


def format_row(part: dict, cq: list[dict], gm: list[dict], timeout: float, stat=median):
    """One Markdown table row of a part, and its ratio (NaN when not comparable).

    ``part`` has ``name``, ``faces``, ``planar`` (list of ids), ``h``; ``cq``
    and ``gm`` are the children's results over the repeats (the last one gives
    the counts). The ratio is given in parentheses, and left out of the
    summary, when gmsh raised.
    """
    c, g = cq[-1], gm[-1]
    n_planar = len(part["planar"])
    tc, a = _time_cell(cq, timeout, stat)
    tg, b = _time_cell(gm, timeout, stat)
    _, ca = _time_cell(cq, timeout, stat, "cpu")
    _, cb = _time_cell(gm, timeout, stat, "cpu")

    def ratio_cell(x, y):
        if not (x == x and y == y and y > 0 and c.get("ok")):
            return math.nan, "-"
        if g.get("ok"):
            return x / y, fmt(x / y, ".2f")
        return math.nan, f"({x / y:.2f})"

    ratio, cell = ratio_cell(a, b)
    _, cpu_cell = ratio_cell(ca, cb)
    row = (
        f"| {part['name']} | {part['faces']} / {n_planar} | {part['h']:.3g} "
        f"| {c.get('quads', '-')} | {g.get('quads', '-')} "
        f"| {_failed_cell(c, n_planar)} | {_failed_cell(g, n_planar)} "
        f"| {g.get('triangles', '-')} "
        f"| {fmt(c.get('sj_min'))} | {fmt(g.get('sj_min'))} "
        f"| {tc} | {tg} | {cell} | {cpu_cell} |"
    )
    return row, ratio


TABLE_HEAD = (
    "| part | faces / planar | h | quads cadquad | quads gmsh | failed cadquad | failed gmsh "
    "| tris left gmsh | SJ min cadquad | SJ min gmsh | cadquad s | gmsh s "
    "| ratio cadquad/gmsh | CPU ratio |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def _notes(part: dict, cq: list[dict], gm: list[dict]) -> list[str]:
    name, notes = part["name"], []
    for r in cq:
        if r.get("error"):
            notes.append(f"{name}: cadquad {r['error']}")
            break
    c = cq[-1]
    for fid, why in list(c.get("failed_why", {}).items())[:4]:
        notes.append(f"{name}: cadquad face {fid} failed: {why}")
    if len(c.get("failed_why", {})) > 4:
        notes.append(f"{name}: cadquad ... {len(c['failed_why']) - 4} more failed faces")
    g = gm[-1]
    if g.get("error"):
        more = f" (after {g['time']:.2f} s)" if "time" in g else ""
        notes.append(f"{name}: gmsh {g['error']}{more}")
    for m in g.get("log_errors", [])[:3]:
        if not (g.get("error") and g["error"] in m):
            notes.append(f"{name}: gmsh log: {m}")
    if g.get("tag_mismatch"):
        notes.append(f"{name}: {g['tag_mismatch']} gmsh surface tag(s) differ from cadquad's ids")
    if g.get("extra_meshed"):
        notes.append(f"{name}: gmsh meshed {g['extra_meshed']} surface(s) it should have skipped")
    if "gmsh_planes" in g and g["gmsh_planes"] != len(part["planar"]):
        notes.append(
            f"{name}: gmsh's getType says 'Plane' for {g['gmsh_planes']} surface(s), cadquad "
            f"finds {len(part['planar'])} planar (surfaces: {', '.join(part['surfaces'])})"
        )
    return notes


def parts_in(folder: Path, only) -> list[Path]:
    files = sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in (".step", ".stp")
    )
    if only:
        wanted = set(only)
        files = [p for p in files if p.name in wanted or p.stem in wanted]
        missing = wanted - {p.name for p in files} - {p.stem for p in files}
        if missing:
            raise SystemExit(f"--only: no such part in {folder}: {', '.join(sorted(missing))}")
    return files


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--child"]:
        return _child(argv[1], json.loads(argv[2]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", nargs="?", type=Path, default=DEFAULT_DIR)
    ap.add_argument("--div", type=float, default=60.0, help="h = bbox diagonal / div")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per tool per part")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--best", action="store_true", help="minimum time over repeats (not median)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="file names or stems")
    ap.add_argument("--workers", type=int, default=None, help="passed to cadquad.mesh")
    ap.add_argument("--cold", action="store_true", help="no warm-up in the children")
    ap.add_argument(
        "--gmsh-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra numeric gmsh option, e.g. Mesh.MinimumLineNodes=3 (repeatable)",
    )
    ap.add_argument("--out", type=Path, help="also write the report to this Markdown file")
    args = ap.parse_args(argv)
    stat = min if args.best else median
    gmsh_opts = gmsh_options(ap, args.gmsh_option)
    say = Report()

    files = parts_in(args.folder, args.only)
    say("## Real STEP parts: cadquad vs gmsh on the same planar faces\n")
    say(machine_header())
    say(
        f"- {len(files)} part(s) from {args.folder}; h = bbox diagonal / {args.div:g}; "
        f"{args.repeats} alternating repeat(s), {'minimum' if args.best else 'median'} "
        f"wall time; timeout {args.timeout:g} s per tool per part; cadquad workers = "
        f"{args.workers}"
    )
    if gmsh_opts:
        say(f"- extra gmsh options: {', '.join(f'{k} = {v:g}' for k, v in gmsh_opts.items())}")
    say(
        "- timings are "
        + (
            "**cold** (fresh process, nothing warmed up; imports not timed)"
            if args.cold
            else f"**warm** (each child first meshes a small domain and {WARM_PART.name}, untimed)"
        )
        + "\n"
    )
    say(TABLE_HEAD)
    ratios, notes = [], []
    imports = {"cadquad": [], "gmsh": []}
    for path in files:
        info = run_child("info", {"path": str(path)}, args.timeout)
        if "faces" not in info:
            say(f"| {path.name} | {info.get('error', 'unreadable')} |" + " |" * 12)
            continue
        h = info["diagonal"] / args.div
        part = {"name": path.name, "h": h, **info}
        spec = {"path": str(path), "h": h, "cold": args.cold}
        cq, gm = [], []
        for _ in range(args.repeats):
            cq.append(run_child("cadquad", {**spec, "workers": args.workers}, args.timeout))
            gm.append(
                run_child(
                    "gmsh",
                    {**spec, "planar": info["planar"], "areas": info["areas"]}
                    | {"gmsh_opts": gmsh_opts},
                    args.timeout,
                )
            )
        for tool, runs in (("cadquad", cq), ("gmsh", gm)):
            imports[tool] += [r["import_time"] for r in runs if "import_time" in r]
        row, ratio = format_row(part, cq, gm, args.timeout, stat)
        say(row)
        if ratio == ratio:
            ratios.append((ratio, path.name))
        notes += _notes(part, cq, gm)
    say()
    if ratios:
        worst = max(ratios)
        say(
            f"ratio cadquad/gmsh over the {len(ratios)} part(s) both meshed: median "
            f"{median([r for r, _ in ratios]):.2f}, worst {worst[0]:.2f} ({worst[1]})"
        )
    else:
        say("no part was meshed by both tools: no ratio")
    say(
        "\nfaces / planar: all faces, and the planar ones (cadquad's set, also given to gmsh). "
        "SJ min: worst scaled Jacobian of the quads. failed: faces without a mesh "
        "(cadquad: `failed_faces`; gmsh: kept surfaces without elements), or the part's "
        "error. Ratios in parentheses (gmsh raised) stay out of the median and the worst. "
        "CPU ratio: the same with each child's CPU seconds (steadier on a shared machine; "
        "with --workers the pool's CPU is not counted). "
        f"Import times (untimed): cadquad {fmt(median(imports['cadquad']), '.2f')} s, "
        f"gmsh {fmt(median(imports['gmsh']), '.2f')} s (medians)."
    )
    if notes:
        say("\nNotes:\n")
        for n in notes:
            say(f"- {n}")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
