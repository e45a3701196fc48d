"""cadquad beside gmsh on EVERY face (curved ones included) of real STEP parts (issue 14, bar 1).

    python benchmarks/real_parts_all.py                   # the shared parts and extra-step/
    python benchmarks/real_parts_all.py --div 60 --repeats 3 --out real_parts_all.md
    python benchmarks/real_parts_all.py --only as_ANC101 b3d_tea_cup

The parts are every ``*.step`` / ``*.stp`` directly in ``../shared/real-step/``
beside the repository root, then those of ``benchmarks/extra-step/`` (build123d
example parts with fillets, bores and B-spline faces; see its ``SOURCES.tsv``).
Each part gets one size, ``h = diagonal of its bounding box / div``.

cadquad: ``cadquad.mesh(path, size=h, errors="skip")`` (curved faces on, the
default); the time is the whole user call, reading the STEP file included.
Measured after the call, untimed:

- area %: the CAD area (``describe``) of the faces that got quads, over the
  part's whole CAD area;
- SJ min: ``cadquad.quality(mesh).sj_min`` (each corner signed by the surface
  normal of its quad, ``FaceMesh.quad_normals``);
- free edges: quad edges used by one quad only (0 on a closed shell; a part
  that is an open shell, or whose faces failed, has some); orientation errors:
  edges whose two quads run them the same way (0 on an oriented shell);
- V / V CAD: the volume the quads enclose (divergence theorem over the two
  triangles of each quad) over the CAD volume (``BRepGProp.VolumeProperties_s``);
  near 1 for an outward, closed shell; shown only when the part has solids;
- curved %: the share of the quads on non-planar faces.

gmsh: ``occ.importShapes(path)``, ``synchronize``, ``generate(2)`` on all
surfaces, with the options of ``real_parts.py`` (Frontal-Delaunay for quads 8,
``RecombineAll``, blossom full-quad 3, ``MeshSizeMin = MeshSizeMax = h``, one
thread); the time covers import, meshing and the extraction of the elements.
A gmsh error (e.g. "1D mesh cannot be divided by 2", raised when a face's
boundary has an odd number of segments) fails the part; its time is still
shown, the ratio in parentheses. gmsh's SJ min is taken over its quads with
cadquad's ``element_quality``, each quad signed by the surface normal at its
centre (``gmsh.model.getParametrization`` of the centre, then
``gmsh.model.getNormal``); since that normal follows the surface's
parametrization and not the face's orientation in the solid, each surface's
normal is flipped when most of its quads face the other way.

Children, warm-up, timeouts and alternation are those of ``real_parts.py``
(``_common.run_script_child``): each tool runs on each part in a fresh
process, first warmed up (untimed) on a small domain and a small STEP part
with the same pipeline. Timings are printed, never asserted; on a shared
machine the CPU ratio is the steadier one.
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
    HERE,
    Report,
    bbox_diagonal,
    child_reply,
    fmt,
    gmsh_options,
    machine_header,
    median,
    run_script_child,
)
from real_parts import DEFAULT_DIR, GMSH_OPTIONS, WARM_PART, _time_cell, _warm_cadquad, parts_in

EXTRA_DIR = HERE / "extra-step"
_MARK = "REAL_PARTS_ALL_RESULT "


# --------------------------------------------------------------------------------------
# shell measures (local to this script: cadquad._shell will own the library's version)
# --------------------------------------------------------------------------------------
def shell_checks(points, quads) -> dict:
    """Free edges, orientation errors and enclosed volume of a quad shell.

    An undirected edge used by one quad is free; an edge that two quads of
    the shell both run in the same direction is an orientation error (the
    quads' normals disagree across it). The volume is the divergence theorem
    over the two triangles ``(0, 1, 2)``, ``(0, 2, 3)`` of each quad.
    """
    import numpy as np

    pts = np.asarray(points, dtype=np.float64)
    q = np.asarray(quads, dtype=np.int64)
    a = q.reshape(-1)
    b = np.roll(q, -1, axis=1).reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (len(pts) + 1) + hi
    forward = a < b
    uniq, inv, uses = np.unique(key, return_inverse=True, return_counts=True)
    n_forward = np.bincount(inv, weights=forward, minlength=len(uniq))
    p0, p1, p2, p3 = (pts[q[:, k]] for k in range(4))
    vol = (
        np.einsum("ij,ij->i", p0, np.cross(p1, p2)) + np.einsum("ij,ij->i", p0, np.cross(p2, p3))
    ).sum() / 6.0
    two = uses == 2
    return {
        "free_edges": int((uses == 1).sum()),
        "nonmanifold_edges": int((uses > 2).sum()),
        "orientation_errors": int((two & (n_forward != 1)).sum()),
        "volume": float(vol),
    }


# --------------------------------------------------------------------------------------
# children: each prints one JSON line after _MARK
# --------------------------------------------------------------------------------------
def _child_info(spec: dict) -> dict:
    """Faces and their kinds and areas, the CAD volume, solids, bounding-box diagonal."""
    from cadquad.adapters import ocp
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer

    shape = ocp.read_file(spec["path"])
    props = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, props)
    solids, ex = 0, TopExp_Explorer(shape, TopAbs_SOLID)
    while ex.More():
        solids += 1
        ex.Next()
    faces = ocp.describe(shape)
    return {
        "faces": len(faces),
        "curved": sum(not f["planar"] for f in faces),
        "areas": {str(f["id"]): f["area"] for f in faces},
        "kinds": sorted({f["surface"] for f in faces if not f["planar"]}),
        "volume": float(props.Mass()),
        "solids": solids,
        "diagonal": bbox_diagonal(shape),
    }


def _child_cadquad(spec: dict) -> dict:
    import numpy as np

    import cadquad

    _warm_cadquad()
    t, c = time.perf_counter(), time.process_time()
    try:
        mesh = cadquad.mesh(spec["path"], size=spec["h"], errors="skip")
    except Exception as exc:  # a whole-part failure is a result, with its time
        wall = time.perf_counter() - t
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "time": wall}
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    fids = np.asarray(mesh.face_ids)
    meshed = {int(f) for f in np.unique(fids)}
    curved = {k for k, fm in mesh.faces.items() if fm.surface != "plane"}
    res = {
        "ok": True,
        "time": wall,
        "cpu": cpu,
        "quads": mesh.n_quads,
        "meshed_faces": sorted(meshed),
        "curved_quads": int(np.isin(fids, list(curved)).sum()),
        "failed_why": {str(k): v for k, v in sorted(mesh.failed_faces.items())},
        "skipped_why": {str(k): v for k, v in sorted(mesh.skipped_faces.items())},
        "sj_min": cadquad.quality(mesh).sj_min if mesh.n_quads else None,
        "distortion_max": max((fm.distortion for fm in mesh.faces.values()), default=None),
        "flattenings": sorted({fm.flattening for fm in mesh.faces.values() if fm.flattening}),
    }
    if mesh.n_quads:
        res |= shell_checks(mesh.points, mesh.quads)
    return res


def _gmsh_all(gmsh, path: str) -> dict:
    """Import, mesh every surface and extract nodes and elements (the timed part)."""
    import numpy as np

    gmsh.model.occ.importShapes(path)
    gmsh.model.occ.synchronize()
    gmsh.model.mesh.generate(2)
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    per_surface = {}
    for _, tag in gmsh.model.getEntities(2):
        types, _, nodes = gmsh.model.mesh.getElements(2, tag)
        per_surface[tag] = {
            int(et): np.asarray(en, dtype=np.int64) for et, en in zip(types, nodes) if len(en)
        }
    return {"node_tags": node_tags, "coords": coords, "per_surface": per_surface}


def _gmsh_sj_min(gmsh, node_tags, coords, per_surface) -> tuple[float | None, int]:
    """Worst scaled Jacobian of gmsh's quads, each signed by the surface normal at its centre.

    Returns it and the number of surfaces whose normal was flipped to agree
    with most of their quads (see the module docstring).
    """
    import numpy as np

    from cadquad._quality import element_quality

    tags = np.asarray(node_tags, dtype=np.int64)
    pts = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(tags)
    worst, flipped = None, 0
    for tag, elems in per_surface.items():
        if 3 not in elems:
            continue
        q = order[np.searchsorted(tags, elems[3].reshape(-1, 4), sorter=order)]
        centres = pts[q].mean(axis=1)
        uv = gmsh.model.getParametrization(2, tag, centres.reshape(-1).tolist())
        normals = np.asarray(gmsh.model.getNormal(tag, uv), dtype=np.float64).reshape(-1, 3)
        p = pts[q]
        own = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])  # the quad's own normal
        if np.einsum("ij,ij->i", own, normals).sum() < 0:
            normals, flipped = -normals, flipped + 1
        s = float(element_quality(pts, q, normals)["scaled_jacobian"].min())
        worst = s if worst is None else min(worst, s)
    return worst, flipped


def _setup_gmsh(gmsh, h: float, extra: dict | None = None) -> None:
    for name, value in {**GMSH_OPTIONS, **(extra or {})}.items():
        gmsh.option.setNumber(name, value)
    gmsh.option.setNumber("Mesh.MeshOnlyVisible", 0)
    gmsh.option.setNumber("Mesh.MeshSizeMin", h)
    gmsh.option.setNumber("Mesh.MeshSizeMax", h)


def _warm_gmsh(gmsh) -> None:
    if not WARM_PART.is_file():
        return
    gmsh.initialize(interruptible=False)
    try:
        _setup_gmsh(gmsh, 0.2)
        out = _gmsh_all(gmsh, str(WARM_PART))
        _gmsh_sj_min(gmsh, out["node_tags"], out["coords"], out["per_surface"])
    except Exception:  # the warm-up only loads code; its result does not matter
        pass
    finally:
        gmsh.finalize()


def _child_gmsh(spec: dict) -> dict:
    import gmsh

    _warm_gmsh(gmsh)
    gmsh.initialize(interruptible=False)
    try:
        _setup_gmsh(gmsh, spec["h"], spec.get("gmsh_opts"))
        gmsh.logger.start()
        t, c = time.perf_counter(), time.process_time()
        try:
            out, error = _gmsh_all(gmsh, spec["path"]), None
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
            "log_errors": [m for m in log if m.startswith("Error")][:3],
        }
        if out is None:
            return res
        ps = out["per_surface"]
        res["quads"] = int(sum(len(e.get(3, ())) // 4 for e in ps.values()))
        res["triangles"] = int(sum(len(e.get(2, ())) // 3 for e in ps.values()))
        res["empty_surfaces"] = sum(1 for e in ps.values() if not e)
        res["sj_min"], res["flipped"] = _gmsh_sj_min(gmsh, out["node_tags"], out["coords"], ps)
        return res
    finally:
        gmsh.finalize()


def _child(kind: str, spec: dict) -> int:
    fns = {"info": _child_info, "cadquad": _child_cadquad, "gmsh": _child_gmsh}
    return child_reply(_MARK, fns, kind, spec)


def run_child(kind: str, spec: dict, timeout: float) -> dict:
    return run_script_child(Path(__file__), _MARK, kind, spec, timeout)


# --------------------------------------------------------------------------------------
# the parent: the table
# --------------------------------------------------------------------------------------
TABLE_HEAD = (
    "| part | faces / curved | h | area % | quads | curved % | SJ min | free edges "
    "| orient. errors | V / V CAD | cadquad s | gmsh | gmsh quads | gmsh tris | gmsh SJ min "
    "| gmsh s | ratio | CPU ratio |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|"
)


def _n(x) -> str:
    return "-" if x is None else str(x)


def area_share(part: dict, c: dict) -> float | None:
    """CAD area of the faces with quads over the part's CAD area."""
    total = sum(part["areas"].values())
    if not c.get("ok") or total <= 0:
        return None
    return sum(part["areas"].get(str(f), 0.0) for f in c["meshed_faces"]) / total


def format_row(part: dict, cq: list[dict], gm: list[dict], timeout: float, stat=median):
    """One Markdown row and the (wall) ratio cadquad / gmsh, NaN when gmsh failed."""
    c, g = cq[-1], gm[-1]
    tc, a = _time_cell(cq, timeout, stat)
    tg, b = _time_cell(gm, timeout, stat)
    _, ca = _time_cell(cq, timeout, stat, "cpu")
    _, cb = _time_cell(gm, timeout, stat, "cpu")

    def ratio(x, y):
        if not (x == x and y == y and y > 0 and c.get("ok")):
            return math.nan, "-"
        return (x / y, f"{x / y:.2f}") if g.get("ok") else (math.nan, f"({x / y:.2f})")

    r, cell = ratio(a, b)
    _, cpu_cell = ratio(ca, cb)
    share = area_share(part, c)
    quads = c.get("quads")
    curved = c["curved_quads"] / quads if quads else None
    vol = c.get("volume") / part["volume"] if part["solids"] and "volume" in c else None
    if g.get("timeout"):
        status = "timeout"
    elif g.get("crashed"):
        status = "crashed"
    else:
        status = "ok" if g.get("ok") else "failed"
    row = (
        f"| {part['name']} | {part['faces']} / {part['curved']} | {part['h']:.3g} "
        f"| {fmt(share, '.1f', 100)} | {_n(quads)} | {fmt(curved, '.0f', 100)} "
        f"| {fmt(c.get('sj_min'))} | {_n(c.get('free_edges'))} "
        f"| {_n(c.get('orientation_errors'))} | {fmt(vol, '.4f')} | {tc} "
        f"| {status} | {_n(g.get('quads'))} | {_n(g.get('triangles'))} "
        f"| {fmt(g.get('sj_min'))} | {tg} | {cell} | {cpu_cell} |"
    )
    if not c.get("ok"):
        row = row.replace(f"| {tc} |", f"| {tc} (error) |", 1)
    return row, r


def _notes(part: dict, cq: list[dict], gm: list[dict]) -> list[str]:
    name, notes, c, g = part["name"], [], cq[-1], gm[-1]
    if c.get("error"):
        notes.append(f"{name}: cadquad {c['error']}")
    for what in ("failed_why", "skipped_why"):
        items = list(c.get(what, {}).items())
        for fid, why in items[:3]:
            notes.append(f"{name}: cadquad face {fid} {what.split('_')[0]}: {why}")
        if len(items) > 3:
            notes.append(f"{name}: cadquad ... {len(items) - 3} more {what.split('_')[0]} faces")
    if c.get("nonmanifold_edges"):
        notes.append(f"{name}: cadquad {c['nonmanifold_edges']} edge(s) used by > 2 quads")
    if g.get("error"):
        more = f" (after {g['time']:.2f} s)" if "time" in g else ""
        notes.append(f"{name}: gmsh {g['error']}{more}")
    if g.get("empty_surfaces"):
        notes.append(f"{name}: gmsh left {g['empty_surfaces']} surface(s) without elements")
    return notes


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--child"]:
        return _child(argv[1], json.loads(argv[2]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="*", type=Path, default=[DEFAULT_DIR, EXTRA_DIR])
    ap.add_argument("--div", type=float, default=60.0, help="h = bbox diagonal / div")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per tool per part")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--only", nargs="+", metavar="NAME", help="file names or stems")
    ap.add_argument(
        "--gmsh-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra numeric gmsh option, e.g. Mesh.RecombinationAlgorithm=1 (repeatable)",
    )
    ap.add_argument("--out", type=Path, help="also write the report to this Markdown file")
    args = ap.parse_args(argv)
    gmsh_opts = gmsh_options(ap, args.gmsh_option)
    say = Report()

    files = []
    for folder in args.folders:
        files += parts_in(folder, None)
    if args.only:
        wanted = set(args.only)
        files = [p for p in files if p.name in wanted or p.stem in wanted]
    say("## Real STEP parts, every face: cadquad vs gmsh\n")
    say(machine_header())
    say(
        f"- {len(files)} part(s) from {', '.join(str(f) for f in args.folders)}; "
        f"h = bbox diagonal / {args.div:g}; {args.repeats} alternating repeat(s), median wall "
        f"time; timeout {args.timeout:g} s per tool per part; warm children"
    )
    if gmsh_opts:
        say(f"- extra gmsh options: {', '.join(f'{k} = {v:g}' for k, v in gmsh_opts.items())}")
    say()
    say(TABLE_HEAD)
    ratios, cpu_ratios, notes, sjs, shares = [], [], [], [], []
    for path in files:
        info = run_child("info", {"path": str(path)}, args.timeout)
        if "faces" not in info:
            say(f"| {path.name} | {info.get('error', 'unreadable')} |" + " |" * 16)
            continue
        h = info["diagonal"] / args.div
        part = {"name": path.name, "h": h, **info}
        spec = {"path": str(path), "h": h}
        cq, gm = [], []
        for _ in range(args.repeats):
            cq.append(run_child("cadquad", spec, args.timeout))
            gm.append(run_child("gmsh", {**spec, "gmsh_opts": gmsh_opts}, args.timeout))
        row, ratio = format_row(part, cq, gm, args.timeout)
        say(row)
        if ratio == ratio:
            ratios.append(ratio)
            cpu_ratios.append(median([c["cpu"] for c in cq]) / median([g["cpu"] for g in gm]))
        if cq[-1].get("sj_min") is not None:
            sjs.append((cq[-1]["sj_min"], path.name))
        share = area_share(part, cq[-1])
        shares.append((share if share is not None else 0.0, path.name))
        notes += _notes(part, cq, gm)
    say()
    n_gmsh = len(ratios)
    summary = [f"gmsh meshed {n_gmsh} of {len(files)} part(s)"]
    if ratios:
        summary.append(
            f"median ratio cadquad/gmsh over those {median(ratios):.2f} "
            f"(CPU {median(cpu_ratios):.2f})"
        )
    if sjs:
        worst = min(sjs)
        summary.append(
            f"cadquad worst SJ per part: min {worst[0]:.3f} ({worst[1]}), median "
            f"{median([s for s, _ in sjs]):.3f}, {sum(s >= 0.3 for s, _ in sjs)} of "
            f"{len(sjs)} part(s) >= 0.3"
        )
    if shares:
        low = min(shares)
        summary.append(
            f"area meshed: {sum(s >= 0.999995 for s, _ in shares)} of {len(shares)} part(s) "
            f"at 100 %, lowest {100 * low[0]:.2f} % ({low[1]})"
        )
    say("; ".join(summary) + ".")
    say(
        "\nfaces / curved: all faces and the non-planar ones. area %: CAD area of the faces "
        "cadquad meshed over the part's. curved %: quads on curved faces. SJ min: worst "
        "scaled Jacobian, signed by the surface normal. free edges / orient. errors: quad "
        "edges used once / run the same way by both quads. V / V CAD: volume enclosed by the "
        "quads over the CAD volume (parts with solids). gmsh: all surfaces, blossom full-quad "
        "unless an extra option says otherwise; "
        "ratio in parentheses when gmsh failed (left out of the median)."
    )
    if notes:
        say("\nNotes:\n")
        for n in notes:
            say(f"- {n}")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
