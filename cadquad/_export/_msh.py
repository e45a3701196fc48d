"""Gmsh ``.msh`` (ASCII, version 4.1 by default, or 2.2).

What goes in: the quads (element type 3; second order: 16 for 8 nodes, 10
for 9 nodes, corners first as gmsh numbers them), one 2-node line element
(type 1; second order: a 3-node line, type 8, ends then middle) per segment
of every CAD edge in ``mesh.edge_nodes``, and physical groups
named ``FACE<k>`` (dimension 2, tag k) and ``EDGE<k>`` (dimension 1, tag k).
Element tags: quad ``k`` is element ``k + 1``; the lines follow. Node ``k``
is node ``k + 1``.

In version 4.1 every CAD face is a surface entity with the face's label as
its tag, every CAD edge a curve entity, every vertex a point entity, and
each node is listed once, on the entity of lowest dimension it lies on
(vertex, then edge, then the first face that uses it).
"""

from __future__ import annotations

import numpy as np

from .._errors import ExportError
from . import register_format
from ._cells import boundary_segments, face_label

__all__ = ["write_msh"]

#: gmsh element types by nodes per quad, and of the matching boundary line
QUAD_TYPES = {4: 3, 8: 16, 9: 10}
LINE_TYPES = {4: 1, 8: 8, 9: 8}  # 2-node line; 3-node line (ends, then middle)


def _g(x: float) -> str:
    return repr(float(x))


def _xyz_lines(pts: np.ndarray) -> list[str]:
    # repr: the shortest text that reads back to the same double
    return [f"{x!r} {y!r} {z!r}" for x, y, z in np.asarray(pts, dtype=np.float64).tolist()]


def _edge_lines(mesh) -> dict[int, np.ndarray]:
    cache: dict = {}
    out = {}
    if mesh.order == 2:  # corner, mid-side, corner, ...: rows (end, end, middle)
        for eid in sorted(mesh.edge_nodes):
            e = np.asarray(mesh.edge_nodes[eid], dtype=np.int64)
            if len(e) >= 3:
                out[int(eid)] = np.column_stack([e[:-2:2], e[2::2], e[1::2]])
        return out
    for eid in sorted(mesh.edge_nodes):
        seg = boundary_segments(mesh, eid, cache)
        if len(seg):
            out[int(eid)] = seg
    return out


def write_msh(mesh, path, *, msh_version: float | str = 4.1) -> None:
    """Write ``mesh`` as a Gmsh ASCII ``.msh`` file.

    Parameters
    ----------
    mesh : QuadMesh
    path : str or os.PathLike
    msh_version : {4.1, 2.2}
        File format version. 4.1 is what current gmsh writes; 2.2 is the
        older format that many solvers still read.
    """
    version = str(msh_version).strip()
    if version in ("4", "4.1"):
        writer = _write_41
    elif version in ("2", "2.2"):
        writer = _write_22
    else:
        raise ExportError(f"msh_version must be 4.1 or 2.2, got {msh_version!r}")
    pts = np.asarray(mesh.points, dtype=np.float64)
    if not np.isfinite(pts).all():
        k = int(np.flatnonzero(~np.isfinite(pts).all(1))[0])
        raise ExportError(f"node {k} has a non-finite coordinate {tuple(pts[k])}")
    text = writer(mesh, pts, _edge_lines(mesh))
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(text)


def _physical_names(face_labels, edge_ids) -> list[str]:
    out = ["$PhysicalNames", str(len(face_labels) + len(edge_ids))]
    out += [f'1 {e} "EDGE{e}"' for e in edge_ids]
    out += [f'2 {f} "FACE{f}"' for f in face_labels]
    out.append("$EndPhysicalNames")
    return out


def _write_22(mesh, pts, lines) -> str:
    quads = np.asarray(mesh.elements, dtype=np.int64) + 1
    qtype, ltype = QUAD_TYPES[quads.shape[1]], LINE_TYPES[quads.shape[1]]
    labels = [face_label(int(f)) for f in np.asarray(mesh.face_ids)]
    face_labels = sorted(set(labels))
    out = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat"]
    out += _physical_names(face_labels, sorted(lines))
    out += ["$Nodes", str(len(pts))]
    out += [f"{k} {xyz}" for k, xyz in enumerate(_xyz_lines(pts), start=1)]
    out.append("$EndNodes")
    n_lines = sum(len(s) for s in lines.values())
    out += ["$Elements", str(len(quads) + n_lines)]
    # elm-number elm-type number-of-tags physical elementary node-list
    for k, (q, lab) in enumerate(zip(quads.tolist(), labels), start=1):
        out.append(f"{k} {qtype} 2 {lab} {lab} " + " ".join(map(str, q)))
    tag = len(quads)
    for eid, seg in sorted(lines.items()):
        for row in (seg + 1).tolist():
            tag += 1
            out.append(f"{tag} {ltype} 2 {eid} {eid} " + " ".join(map(str, row)))
    out.append("$EndElements")
    return "\n".join(out) + "\n"


def _bbox(p: np.ndarray) -> str:
    lo, hi = p.min(0), p.max(0)
    return " ".join(_g(v) for v in (*lo, *hi))


def _write_41(mesh, pts, lines) -> str:
    quads = np.asarray(mesh.quads, dtype=np.int64)
    elements = np.asarray(mesh.elements, dtype=np.int64)
    qtype, ltype = QUAD_TYPES[elements.shape[1]], LINE_TYPES[elements.shape[1]]
    fids = np.asarray(mesh.face_ids, dtype=np.int64)
    labels = np.where(fids > 0, fids, 1)
    face_labels = [int(f) for f in np.unique(labels)]
    edge_ids = sorted(lines)
    vertex_ids = sorted(int(v) for v in mesh.vertex_nodes)
    vnode = {v: int(mesh.vertex_nodes[v]) for v in vertex_ids}

    # classify every node on its lowest-dimensional entity
    n = len(pts)
    dim = np.full(n, -1, dtype=np.int64)
    ent = np.zeros(n, dtype=np.int64)
    for v in vertex_ids:
        if dim[vnode[v]] == -1:
            dim[vnode[v]], ent[vnode[v]] = 0, v
    for e in edge_ids:
        nodes = np.unique(lines[e])
        free = nodes[dim[nodes] == -1]
        dim[free], ent[free] = 1, e
    for lab in face_labels:
        nodes = np.unique(elements[labels == lab])
        free = nodes[dim[nodes] == -1]
        dim[free], ent[free] = 2, lab
    orphan = dim == -1
    if orphan.any():
        # nodes no quad uses still need a home; gmsh requires every node in a block
        dim[orphan] = 2
        ent[orphan] = face_labels[0] if face_labels else 1
        if not face_labels:
            face_labels = [1]

    # bounding entities: the curves of each face, the end vertices of each curve
    node_vertex = {vnode[v]: v for v in vertex_ids}
    curve_pts = {}
    for e in edge_ids:
        seg = lines[e]
        a, b = int(seg[0, 0]), int(seg[-1, 1])
        bnd = [node_vertex[a]] if a in node_vertex else []
        if b != a and b in node_vertex:
            bnd.append(-node_vertex[b])  # gmsh signs the end point negative
        curve_pts[e] = bnd
    # a curve bounds the faces whose quads use its first segment
    qe = np.sort(np.stack([quads, np.roll(quads, -1, axis=1)], axis=2), axis=2).reshape(-1, 2)
    qkey = qe[:, 0] * max(n, 1) + qe[:, 1]
    qlab = np.repeat(labels, 4)
    face_curves: dict[int, list[int]] = {lab: [] for lab in face_labels}
    if edge_ids:
        first = np.sort(np.array([lines[e][0, :2] for e in edge_ids], dtype=np.int64), axis=1)
        ekey = first[:, 0] * max(n, 1) + first[:, 1]
        hit = np.isin(qkey, ekey)
        pairs = set(zip(qkey[hit].tolist(), qlab[hit].tolist()))
        by_key: dict[int, list[int]] = {}
        for key, lab in sorted(pairs):
            by_key.setdefault(key, []).append(lab)
        for e, key in zip(edge_ids, ekey.tolist()):
            for lab in by_key.get(key, ()):
                face_curves[lab].append(e)

    out = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat"]
    out += _physical_names(face_labels, edge_ids)
    out += ["$Entities", f"{len(vertex_ids)} {len(edge_ids)} {len(face_labels)} 0"]
    for v in vertex_ids:
        x, y, z = pts[vnode[v]]
        out.append(f"{v} {_g(x)} {_g(y)} {_g(z)} 0")
    for e in edge_ids:
        bnd = curve_pts[e]
        p = pts[np.unique(lines[e])]
        out.append(f"{e} {_bbox(p)} 1 {e} {len(bnd)} " + " ".join(str(b) for b in bnd))
    for lab in face_labels:
        sel = labels == lab
        p = pts[np.unique(quads[sel])] if sel.any() else (pts if n else np.zeros((1, 3)))
        cs = face_curves[lab]
        out.append(f"{lab} {_bbox(p)} 1 {lab} {len(cs)} " + " ".join(str(c) for c in cs))
    out.append("$EndEntities")

    # nodes, one block per entity
    blocks = []
    for d, tags in ((0, vertex_ids), (1, edge_ids), (2, face_labels)):
        for t in tags:
            sel = np.flatnonzero((dim == d) & (ent == t))
            if len(sel) or d == 2:
                blocks.append((d, t, sel))
    out += ["$Nodes", f"{len(blocks)} {n} {1 if n else 0} {n}"]
    for d, t, sel in blocks:
        out.append(f"{d} {t} 0 {len(sel)}")
        out += [str(k) for k in (sel + 1).tolist()]
        out += _xyz_lines(pts[sel])
    out.append("$EndNodes")

    # elements: quads per face, then lines per edge
    n_lines = sum(len(s) for s in lines.values())
    n_el = len(quads) + n_lines
    eblocks = [lab for lab in face_labels if (labels == lab).any()]
    out += ["$Elements", f"{len(eblocks) + len(edge_ids)} {n_el} {1 if n_el else 0} {n_el}"]
    conn = elements + 1
    for lab in eblocks:
        sel = np.flatnonzero(labels == lab)
        out.append(f"2 {lab} {qtype} {len(sel)}")
        rows = np.column_stack([sel + 1, conn[sel]]).tolist()
        out += [" ".join(map(str, r)) for r in rows]
    tag = len(quads)
    for e in edge_ids:
        seg = lines[e] + 1
        out.append(f"1 {e} {ltype} {len(seg)}")
        for row in seg.tolist():
            tag += 1
            out.append(f"{tag} " + " ".join(map(str, row)))
    out.append("$EndElements")
    return "\n".join(out) + "\n"


register_format("msh", [".msh"], write_msh)
