"""Per-quad measures and small topology helpers shared by the exporters and plots.

The per-quad quality comes from ``cadquad._quality.element_quality`` when the
core provides it, so every output agrees with :func:`cadquad.quality`; the
numpy version here is the fallback and the reference for its definitions.
"""

from __future__ import annotations

import numpy as np

from .._errors import ExportError

__all__ = [
    "cell_quality",
    "corner_quality",
    "size_ratio",
    "triangles",
    "boundary_segments",
    "face_label",
    "plane_z",
    "require_planar_z",
    "planar_quads_ccw",
    "planar_elements_ccw",
    "quad_normals",
]

QUALITY_KEYS = ("scaled_jacobian", "min_angle", "max_angle", "aspect_ratio")


def face_label(fid: int) -> int:
    """The 1-based set number of a face id (2-D input has face id 0 -> ``FACE1``)."""
    return fid if fid > 0 else 1


def quad_normals(mesh) -> np.ndarray:
    """(M, 3) unit reference normal of every quad.

    The normal of the quad's CAD face when ``mesh.faces`` knows it, so an
    inverted quad shows a negative Jacobian; otherwise the normal of the
    quad's own diagonals (which cannot reveal inversion, but only 3-D meshes
    built by hand lack face frames).
    """
    pts = np.asarray(mesh.points)
    q = np.asarray(mesh.quads)
    n = np.cross(pts[q[:, 2]] - pts[q[:, 0]], pts[q[:, 3]] - pts[q[:, 1]])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    fids = np.asarray(mesh.face_ids)
    for fid, face in mesh.faces.items():
        sel = fids == fid
        if sel.any():
            n[sel] = face.normals()
    if not mesh.faces and len(q) and plane_z(mesh) is not None:
        # 2-D input without face frames: the plane is z = const, normal +z
        n[:] = (0.0, 0.0, 1.0)
    return n


def corner_quality(points: np.ndarray, quads: np.ndarray, normals: np.ndarray):
    """Corner Jacobians and angles of every quad.

    Returns
    -------
    jac : (M, 4) float64
        ``(e_next x e_prev) . n / (|e_next| |e_prev|)`` at each corner: the
        sine of the corner angle, negative where the corner is reflex or the
        quad is inverted about ``n``.
    angle : (M, 4) float64
        Corner angles in degrees, in (0, 360): above 180 for a reflex corner.
    edges : (M, 4) float64
        Edge lengths, edge ``k`` from node ``k`` to node ``k + 1``.
    """
    p = points[quads]  # (M, 4, 3)
    nxt = np.roll(p, -1, axis=1) - p
    prv = np.roll(p, 1, axis=1) - p
    ln = np.linalg.norm(nxt, axis=2)
    lp = np.linalg.norm(prv, axis=2)
    denom = ln * lp
    cr = np.cross(nxt, prv)
    s = np.einsum("mkj,mj->mk", cr, normals)
    c = np.einsum("mkj,mkj->mk", nxt, prv)
    with np.errstate(invalid="ignore", divide="ignore"):
        jac = np.where(denom > 0, s / np.where(denom > 0, denom, 1.0), -1.0)
    angle = np.degrees(np.arctan2(s, c)) % 360.0
    return jac, angle, ln


def cell_quality(mesh) -> dict[str, np.ndarray]:
    """Per-quad quality measures, each an ``(M,)`` float64 array.

    Keys
    ----
    scaled_jacobian
        Minimum over the four corners of the corner Jacobian normalised by
        the two edge lengths (1 for a rectangle, <= 0 for a degenerate or
        inverted quad).
    min_angle, max_angle
        Smallest and largest corner angle in degrees (90 for a rectangle).
    aspect_ratio
        Longest over shortest edge (1 for a square; the core's definition
        when ``cadquad._quality.element_quality`` exists).
    size_ratio
        Mean edge length over the mean requested size ``node_sizes`` at the
        quad's nodes (NaN where the sizes are unknown); see :func:`size_ratio`.
    warp_angle
        Degrees between the normals of the two triangles of a diagonal split,
        the larger of the two splits (``cadquad._shell.warp_angle``).
    """
    pts = np.asarray(mesh.points, dtype=np.float64)
    quads = np.asarray(mesh.quads, dtype=np.int64)
    out: dict[str, np.ndarray] | None = None
    try:
        from .. import _quality

        core = getattr(_quality, "element_quality", None)
    except ImportError:  # pragma: no cover - the core module is always there
        core = None
    if core is not None and len(quads):
        try:
            got = core(pts, quads, face_normals=quad_normals(mesh))
        except TypeError:  # an element_quality without the face_normals option
            got = core(pts, quads)
        out = {k: np.asarray(got[k], dtype=np.float64) for k in QUALITY_KEYS if k in got}
        if len(out) < len(QUALITY_KEYS):
            out = {**_own_quality(mesh), **out}
    else:
        out = _own_quality(mesh)
    out["size_ratio"] = size_ratio(mesh)
    from .._shell import warp_angle

    # degrees; 0 for a flat quad (every quad of a planar face), what S4 shells are judged by
    out["warp_angle"] = warp_angle(pts, quads) if len(quads) else np.zeros(0)
    return out


def _own_quality(mesh) -> dict[str, np.ndarray]:
    pts = np.asarray(mesh.points, dtype=np.float64)
    quads = np.asarray(mesh.quads, dtype=np.int64)
    if len(quads) == 0:
        return {k: np.zeros(0) for k in QUALITY_KEYS}
    jac, angle, edges = corner_quality(pts, quads, quad_normals(mesh))
    with np.errstate(invalid="ignore", divide="ignore"):
        ar = edges.max(1) / edges.min(1)
    return {
        "scaled_jacobian": jac.min(1),
        "min_angle": angle.min(1),
        "max_angle": angle.max(1),
        "aspect_ratio": np.where(np.isfinite(ar), ar, np.inf),
    }


def size_ratio(mesh) -> np.ndarray:
    """(M,) mean edge length of each quad over the mean requested size at its nodes.

    1 where the mesh meets the size field; NaN where ``node_sizes`` is NaN.
    """
    pts = np.asarray(mesh.points, dtype=np.float64)
    quads = np.asarray(mesh.quads, dtype=np.int64)
    if len(quads) == 0:
        return np.zeros(0)
    p = pts[quads]
    edges = np.linalg.norm(np.roll(p, -1, axis=1) - p, axis=2).mean(1)
    h = np.asarray(mesh.node_sizes, dtype=np.float64)[quads].mean(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return edges / h


def triangles(mesh) -> np.ndarray:
    """(2M, 3) triangles, each quad cut along its shorter diagonal.

    Rows ``2k`` and ``2k + 1`` come from quad ``k`` and keep its orientation.
    """
    pts = np.asarray(mesh.points, dtype=np.float64)
    q = np.asarray(mesh.quads, dtype=np.int64)
    d02 = np.linalg.norm(pts[q[:, 2]] - pts[q[:, 0]], axis=1)
    d13 = np.linalg.norm(pts[q[:, 3]] - pts[q[:, 1]], axis=1)
    use02 = d02 <= d13
    t = np.empty((len(q), 2, 3), dtype=np.int64)
    t[use02, 0] = q[use02][:, [0, 1, 2]]
    t[use02, 1] = q[use02][:, [0, 2, 3]]
    t[~use02, 0] = q[~use02][:, [0, 1, 3]]
    t[~use02, 1] = q[~use02][:, [1, 2, 3]]
    return t.reshape(-1, 3)


def _boundary_edge_set(mesh) -> set[tuple[int, int]]:
    q = np.asarray(mesh.quads, dtype=np.int64)
    e = np.sort(np.stack([q, np.roll(q, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    n = max(int(q.max()) + 1, 1) if q.size else 1
    # one int64 key per edge: a 1-D unique is far faster than unique(axis=0)
    keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    once = keys[counts == 1]
    return set(zip((once // n).tolist(), (once % n).tolist()))


def boundary_segments(mesh, edge_id: int, _cache: dict | None = None) -> np.ndarray:
    """(k, 2) node pairs of the line segments along CAD edge ``edge_id``.

    Consecutive nodes of ``mesh.edge_nodes[edge_id]``; for a closed curve
    listed without its repeated start node (a full circle, say) the closing
    segment is added when it is a boundary edge of the mesh.
    """
    nodes = np.asarray(mesh.edge_nodes[edge_id], dtype=np.int64)
    if len(nodes) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    seg = np.column_stack([nodes[:-1], nodes[1:]])
    seg = seg[seg[:, 0] != seg[:, 1]]
    if len(nodes) > 2 and nodes[0] != nodes[-1]:
        bset = _cache.get("bset") if _cache is not None else None
        if bset is None:
            bset = _boundary_edge_set(mesh)
            if _cache is not None:
                _cache["bset"] = bset
        a, b = sorted((int(nodes[-1]), int(nodes[0])))
        if (a, b) in bset:
            seg = np.vstack([seg, [[nodes[-1], nodes[0]]]])
    return seg


def plane_z(mesh, rtol: float = 1e-9) -> float | None:
    """The constant z of a mesh lying in a plane ``z = const``, else None.

    The tolerance is ``rtol`` times the model's extent (at least 1e-12), so
    round-off from a CAD frame still counts as planar.
    """
    pts = np.asarray(mesh.points, dtype=np.float64)
    if len(pts) == 0:
        return 0.0
    used = pts[np.unique(np.asarray(mesh.quads))] if len(mesh.quads) else pts
    z = used[:, 2]
    extent = float(np.ptp(used, axis=0).max()) if len(used) else 0.0
    if float(np.ptp(z)) <= max(rtol * extent, 1e-12):
        return float(np.median(z))
    return None


def require_planar_z(mesh, what: str) -> float:
    """The plane's z, or :class:`ExportError` naming ``what`` needs a z = const plane."""
    z = plane_z(mesh)
    if z is None:
        pts = np.asarray(mesh.points)
        raise ExportError(
            f"{what} needs a 2-D mesh in a plane z = const, but z ranges over "
            f"[{pts[:, 2].min():.6g}, {pts[:, 2].max():.6g}]; use a shell element "
            "type (S4, S4R) or a 3-D format"
        )
    return z


def planar_quads_ccw(mesh) -> np.ndarray:
    """(M, 4) quads reordered counter-clockwise in x-y (for a planar mesh).

    A face whose normal is -z has clockwise quads in x-y; plane elements
    need a positive Jacobian, so those quads are reversed (0, 3, 2, 1).
    """
    q = np.asarray(mesh.quads, dtype=np.int64).copy()
    flip = _clockwise(mesh)
    q[flip] = q[flip][:, [0, 3, 2, 1]]
    return q


def _clockwise(mesh) -> np.ndarray:
    """(M,) bool: the corner quads that turn clockwise in x-y."""
    pts = np.asarray(mesh.points, dtype=np.float64)
    q = np.asarray(mesh.quads, dtype=np.int64)
    x = pts[q, 0]
    y = pts[q, 1]
    return (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(1) < 0


#: the node permutation that reverses a quad's orientation, keeping node 0 first:
#: corners (0, 3, 2, 1), mid-sides of edges 3-0, 2-3, 1-2, 0-1, then the centre
FLIP = np.array([0, 3, 2, 1, 7, 6, 5, 4, 8])


def planar_elements_ccw(mesh) -> np.ndarray:
    """(M, 4|8|9) ``mesh.elements`` counter-clockwise in x-y (for a planar mesh).

    As :func:`planar_quads_ccw`, for first- and second-order quads: a
    reversed quad keeps each mid-side node on its edge.
    """
    e = np.asarray(mesh.elements, dtype=np.int64).copy()
    flip = _clockwise(mesh)
    e[flip] = e[flip][:, FLIP[: e.shape[1]]]
    return e
