"""Fingerprints of meshes: node and quad counts and hashes, to show a refactor changed nothing.

    python benchmarks/fingerprints.py --out before.json            # every part and domain
    python benchmarks/fingerprints.py --only b3d_tea_cup as_ANC101 --domains none
    python benchmarks/fingerprints.py --compare before.json after.json

STEP parts: every ``*.step`` / ``*.stp`` of ``../shared/real-step/`` and
``benchmarks/extra-step/``, meshed as ``real_parts_all.py`` does them
(``cadquad.mesh(path, size=diagonal / 60, errors="skip")``, all faces).
Planar domains: the fast catalogue of the tests (``tests/domains.py``,
``FAST``) at their own sizes.

Per mesh: nodes, quads, ``geometry`` (a hash of the node coordinates rounded
to 9 decimals and of the quads) and ``topology`` (a hash of the face ids of
the quads, the boundary flags, the edge and vertex nodes, and each face's
nodes, quads and uv rounded as above). The wall time of the call is printed
too, but compare timings with alternating runs, not from one table.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import _common  # noqa: F401  (puts tests/ on sys.path)
import numpy as np
from _common import HERE, bbox_diagonal
from real_parts import DEFAULT_DIR, parts_in

EXTRA_DIR = HERE / "extra-step"


def _rounded(a) -> bytes:
    # + 0.0 turns -0.0 into 0.0: the same number either way
    return (np.round(np.asarray(a, dtype=np.float64), 9) + 0.0).tobytes()


def fingerprint(mesh) -> dict:
    """Counts and hashes of a QuadMesh (see the module docstring)."""
    geo = hashlib.sha256()
    geo.update(_rounded(mesh.points))
    geo.update(np.asarray(mesh.quads, dtype=np.int64).tobytes())
    top = hashlib.sha256()
    top.update(np.asarray(mesh.face_ids, dtype=np.int64).tobytes())
    top.update(np.asarray(mesh.boundary, dtype=bool).tobytes())
    for e in sorted(mesh.edge_nodes):
        top.update(f"e{e}".encode() + np.asarray(mesh.edge_nodes[e], dtype=np.int64).tobytes())
    for v in sorted(mesh.vertex_nodes):
        top.update(f"v{v}:{int(mesh.vertex_nodes[v])}".encode())
    for f in sorted(mesh.faces):
        fm = mesh.faces[f]
        top.update(f"f{f}".encode())
        top.update(np.asarray(fm.nodes, dtype=np.int64).tobytes())
        top.update(np.asarray(fm.quads, dtype=np.int64).tobytes())
        top.update(_rounded(fm.uv))
    top.update(json.dumps(sorted(map(str, mesh.failed_faces))).encode())
    return {
        "nodes": int(len(mesh.points)),
        "quads": int(len(mesh.quads)),
        "geometry": geo.hexdigest()[:16],
        "topology": top.hexdigest()[:16],
    }


def run(only, domains: bool, div: float, folder=DEFAULT_DIR) -> dict:
    import cadquad

    out = {}
    files = parts_in(Path(folder), None) + parts_in(EXTRA_DIR, None)
    if only is not None:
        files = [p for p in files if p.name in only or p.stem in only]
    for path in files:
        h = bbox_diagonal(path) / div
        t = time.perf_counter()
        mesh = cadquad.mesh(str(path), size=h, errors="skip")
        wall = time.perf_counter() - t
        out[path.name] = fingerprint(mesh)
        print(f"{path.name:32s} {json.dumps(out[path.name])}  {wall:.2f} s", flush=True)
    if domains:
        from domains import CATALOGUE, FAST

        for name in FAST:
            d = CATALOGUE[name]
            t = time.perf_counter()
            mesh = cadquad.mesh(d.geometry, size=d.size)
            wall = time.perf_counter() - t
            out[name] = fingerprint(mesh)
            print(f"{name:32s} {json.dumps(out[name])}  {wall:.2f} s", flush=True)
    return out


def compare(a_path, b_path) -> int:
    a, b = (json.load(open(p)) for p in (a_path, b_path))
    bad = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    for k in bad:
        print(f"DIFFERS {k}: {a.get(k)} vs {b.get(k)}")
    print(f"{len(set(a) & set(b)) - len(bad)} of {len(set(a) | set(b))} meshes identical")
    return 1 if bad else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="part names (stems or names) to run")
    ap.add_argument("--domains", choices=("all", "none"), default="all")
    ap.add_argument("--folder", default=str(DEFAULT_DIR), help="the shared real parts")
    ap.add_argument("--div", type=float, default=60.0, help="h = bbox diagonal / div")
    ap.add_argument("--out", help="write the fingerprints as JSON here")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two JSON files")
    args = ap.parse_args()
    if args.compare:
        raise SystemExit(compare(*args.compare))
    res = run(args.only, args.domains == "all", args.div, args.folder)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=1, sort_keys=True)


if __name__ == "__main__":
    main()
