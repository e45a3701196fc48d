"""Second-order quads: mid-side nodes on the true curves, and curved-element validity.

:func:`elevate` turns a first-order :class:`~cadquad.QuadMesh` into 8-node
(serendipity) or 9-node (Lagrange) quads. Node order, corners first, as gmsh
(types 16 and 10), VTK (23 and 28), Abaqus/CalculiX, meshio and scikit-fem
number them::

    3 --- 6 --- 2
    |           |
    7     8     5
    |           |
    0 --- 4 --- 1

* Every unique quad edge gets one mid-side node, so faces (and CAD faces
  sharing an edge) share them and the mesh stays conforming. New nodes are
  numbered after the corner nodes: mid-side nodes in the order of the sorted
  edges, then the centres, so ``points[:n]`` of an elevated mesh are the
  points of the first-order one.
* A mid-side node of a boundary segment lies on the true curve midway by
  arc length between its two corner nodes (``mesh.curve_midpoints``: the CAD
  edge for CAD input, the input polyline for planar input); other mid-side
  nodes lie at the middle of their straight edge. A 9-node quad's centre is
  the Coons (transfinite) point of its edges,
  ``x8 = (x4 + x5 + x6 + x7) / 2 - (x0 + x1 + x2 + x3) / 4``.
* Validity: the determinant of the Jacobian ``(dx/dxi x dx/deta) . n`` (``n``
  the face normal) is evaluated at the 3 x 3 Gauss points and at the nodes.
  A quad whose smallest value is below ``min_jacobian_ratio`` times its
  largest has its curved mid-side nodes pulled toward their chords, all by
  the same fraction of their offset, found by bisection: the largest fraction
  that makes the quad valid. At fraction 0 the quad is its straight-sided
  (bilinear) self, which is valid because the first-order mesh is. The count
  of nodes moved is ``mesh.moved_mid_nodes``, and a warning is logged.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

__all__ = [
    "elevate",
    "linear",
    "PolylineMidpoints",
    "shape_gradients",
    "jacobian_dets",
    "jacobian_ratio",
    "GAUSS_3X3",
    "NODE_COORDS",
    "MIN_JACOBIAN_RATIO",
]

log = logging.getLogger("cadquad")

#: a quad is valid when min det J >= this times max det J (Gauss points and nodes)
MIN_JACOBIAN_RATIO = 0.01

#: natural coordinates of the nine nodes, in the order of the module picture
NODE_COORDS = np.array(
    [[-1, -1], [1, -1], [1, 1], [-1, 1], [0, -1], [1, 0], [0, 1], [-1, 0], [0, 0]], dtype=float
)

_G = np.sqrt(0.6)
#: the 3 x 3 Gauss-Legendre points of the reference square
GAUSS_3X3 = np.array([[a, b] for b in (-_G, 0.0, _G) for a in (-_G, 0.0, _G)])

_BISECTIONS = 40
_PASSES = 4


def shape_gradients(xi: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """dN/dxi and dN/deta, each (P, nodes), of the 4-, 8- or 9-node quad at ``xi`` (P, 2)."""
    x, y = np.asarray(xi, dtype=float).T
    xa, ya = NODE_COORDS[:4, 0], NODE_COORDS[:4, 1]
    if nodes == 4:
        dx = 0.25 * xa[None] * (1 + ya[None] * y[:, None])
        dy = 0.25 * ya[None] * (1 + xa[None] * x[:, None])
        return dx, dy
    if nodes == 8:
        X, Y = x[:, None], y[:, None]
        # corners: N = (1 + xa x)(1 + ya y)(xa x + ya y - 1) / 4
        dxc = 0.25 * xa * (1 + ya * Y) * (2 * xa * X + ya * Y)
        dyc = 0.25 * ya * (1 + xa * X) * (xa * X + 2 * ya * Y)
        # mid-sides 4, 6 (eta = -1, +1): N = (1 - x^2)(1 + ya y) / 2; 5, 7: (1 + xa x)(1 - y^2) / 2
        dx = np.column_stack([dxc, -X * (1 - Y), 0.5 * (1 - Y**2), -X * (1 + Y), -0.5 * (1 - Y**2)])
        dy = np.column_stack([dyc, -0.5 * (1 - X**2), -Y * (1 + X), 0.5 * (1 - X**2), -Y * (1 - X)])
        return dx, dy
    if nodes == 9:
        # tensor products of the 1-D quadratic Lagrange polynomials at -1, 0, 1
        def lag(t):
            return np.column_stack([0.5 * t * (t - 1), 1 - t**2, 0.5 * t * (t + 1)])

        def dlag(t):
            return np.column_stack([t - 0.5, -2 * t, t + 0.5])

        ix = (NODE_COORDS[:, 0] + 1).astype(int)
        iy = (NODE_COORDS[:, 1] + 1).astype(int)
        return dlag(x)[:, ix] * lag(y)[:, iy], lag(x)[:, ix] * dlag(y)[:, iy]
    raise ValueError(f"a quad has 4, 8 or 9 nodes, not {nodes}")


def jacobian_dets(X: np.ndarray, normals: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """(M, P) det J of the quads with node coordinates ``X`` (M, n, 3) at ``xi`` (P, 2).

    ``det J = (dx/dxi x dx/deta) . n``: the area scale of the map, signed by
    the face normal ``n`` (M, 3), so an element folded over is negative.
    """
    dN_dx, dN_dy = shape_gradients(xi, X.shape[1])
    gx = np.einsum("pn,mnc->mpc", dN_dx, X)
    gy = np.einsum("pn,mnc->mpc", dN_dy, X)
    return np.einsum("mpc,mc->mp", np.cross(gx, gy), normals)


def _sample_points(nodes: int) -> np.ndarray:
    return np.vstack([GAUSS_3X3, NODE_COORDS[:nodes]])


def quad_normals(mesh) -> np.ndarray:
    """(M, 3) unit normal of the face of each quad (its own mean normal where unknown)."""
    P = np.asarray(mesh.points)
    Q = np.asarray(mesh.quads)
    n = np.cross(P[Q[:, 2]] - P[Q[:, 0]], P[Q[:, 3]] - P[Q[:, 1]])
    fids = np.asarray(mesh.face_ids)
    for fid, face in mesh.faces.items():
        sel = fids == fid
        n[sel] = face.normals()
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(ln > 0, ln, 1.0)


def jacobian_ratio(mesh) -> np.ndarray:
    """(M,) min over max of det J at the 3 x 3 Gauss points of each quad (1: affine).

    Uses every node of the quad (4, 8 or 9); negative for a folded element.
    """
    E = np.asarray(mesh.elements)
    if not len(E):
        return np.zeros(0)
    d = jacobian_dets(np.asarray(mesh.points)[E], quad_normals(mesh), GAUSS_3X3)
    hi = d.max(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(hi > 0, d.min(1) / np.where(hi > 0, hi, 1.0), -1.0)


class PolylineMidpoints:
    """``curve_midpoints`` of planar input: the input's polylines (a circle as a 720-gon).

    ``curves[eid] = (polyline (K, 2), s (n + 1,))``: the curve as the user
    gave it and the arc length of each of its nodes along it, so the mid-side
    node of segment ``k`` is the polyline's point at ``(s[k] + s[k+1]) / 2``,
    on the input curve rather than on the chord.
    """

    def __init__(self, curves: dict):
        self.curves = {
            int(e): (np.asarray(p, float), np.asarray(s, float)) for e, (p, s) in curves.items()
        }

    def __call__(self, eid: int, k: np.ndarray) -> np.ndarray:
        from ._boundary import polyline_at

        pts, s = self.curves[int(eid)]
        k = np.asarray(k, dtype=np.int64)
        xy = polyline_at(pts, 0.5 * (s[k] + s[k + 1]))
        return np.column_stack([xy, np.zeros(len(xy))])


def _coons_centres(X: np.ndarray) -> np.ndarray:
    return 0.5 * X[:, 4:8].sum(1) - 0.25 * X[:, :4].sum(1)


def _with_centre(X: np.ndarray, nodes: int) -> np.ndarray:
    if nodes == 9:
        return np.concatenate([X, _coons_centres(X)[:, None]], axis=1)
    return X


def _fold_fraction(X, D, normals, nodes, floor):
    """Per quad, the largest fraction of its curved mid-side offsets that keeps it valid.

    ``X`` (F, 8, 3) corners and chord midpoints, ``D`` (F, 4, 3) offsets of
    the curved mid-side nodes from their chords (zero for straight ones).
    """
    xi = _sample_points(nodes)

    def ok(t):
        Y = X.copy()
        Y[:, 4:8] += t[:, None, None] * D
        d = jacobian_dets(_with_centre(Y, nodes), normals, xi)
        return d.min(1) >= floor * d.max(1)

    lo, hi = np.zeros(len(X)), np.ones(len(X))
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        good = ok(mid)
        lo = np.where(good, mid, lo)
        hi = np.where(good, hi, mid)
    return lo


def elevate(mesh, *, serendipity: bool = True, min_jacobian_ratio: float = MIN_JACOBIAN_RATIO):
    """The second-order version of a first-order mesh (see the module docstring).

    Parameters
    ----------
    mesh : QuadMesh
        First order (a second-order mesh is returned as it is, or converted
        between 8 and 9 nodes).
    serendipity : bool
        8-node quads (default) or, with False, 9-node quads.
    min_jacobian_ratio : float
        A curved quad is valid when its smallest det J (3 x 3 Gauss points
        and nodes) is at least this times its largest.

    Returns
    -------
    QuadMesh
        ``mid_nodes`` (and ``centre_nodes`` for 9 nodes) set, ``edge_nodes``
        interleaved (corner, mid-side, corner, ...), ``moved_mid_nodes`` the
        number of boundary mid-side nodes pulled toward their chords.
    """
    if mesh.order == 2:
        if (mesh.centre_nodes is None) == serendipity:
            return mesh
        mesh = linear(mesh)
    P = np.asarray(mesh.points)
    Q = np.asarray(mesh.quads)
    N, M = len(P), len(Q)
    e = np.sort(np.stack([Q, np.roll(Q, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    keys, inv = np.unique(e[:, 0] * N + e[:, 1], return_inverse=True)
    a, b = keys // max(N, 1), keys % max(N, 1)
    chord = 0.5 * (P[a] + P[b])
    mid_xyz = chord.copy()
    curved = np.zeros(len(keys), dtype=bool)  # on a curve given by curve_midpoints
    on_edge = np.zeros(len(keys), dtype=bool)  # a segment of edge_nodes
    edge_nodes = {}
    for eid, nodes in mesh.edge_nodes.items():
        nodes = np.asarray(nodes, dtype=np.int64)
        if len(nodes) < 2:
            edge_nodes[eid] = nodes
            continue
        s = np.sort(np.column_stack([nodes[:-1], nodes[1:]]), axis=1)
        sk = s[:, 0] * N + s[:, 1]
        j = np.minimum(np.searchsorted(keys, sk), len(keys) - 1)
        found = (keys[j] == sk) & (s[:, 0] != s[:, 1])
        if not found.any():
            continue  # an edge of faces that were not meshed (errors="skip")
        if not found.all():
            k = int(np.flatnonzero(~found)[0])
            raise ValueError(
                f"edge {eid}: its segment {k} (nodes {nodes[k]}, {nodes[k + 1]}) is no quad edge"
            )
        on_edge[j] = True
        if mesh.curve_midpoints is not None:
            mid_xyz[j] = np.asarray(mesh.curve_midpoints(eid, np.arange(len(j))), dtype=float)
            curved[j] = True
        inter = np.empty(2 * len(nodes) - 1, dtype=np.int64)
        inter[0::2] = nodes
        inter[1::2] = N + j
        edge_nodes[eid] = inter
    mid_of = (N + inv).reshape(M, 4)
    if mesh.surface_midpoints is not None:
        _on_surfaces(mesh, mid_of - N, on_edge, mid_xyz, curved)

    normals = quad_normals(mesh)
    offset = np.where(curved[:, None], mid_xyz - chord, 0.0)
    frac = np.ones(len(keys))
    nodes = 8 if serendipity else 9
    xi = _sample_points(nodes)
    cand = np.flatnonzero(curved[mid_of - N].any(1))
    ids = mid_of[cand] - N
    straight = np.concatenate([P[Q[cand]], chord[ids]], axis=1)
    # the straight-sided quad is as valid as the first-order one: never ask the
    # curved one for more than half of its ratio
    ds = jacobian_dets(_with_centre(straight, nodes), normals[cand], xi)
    floor = np.minimum(min_jacobian_ratio, 0.5 * ds.min(1) / ds.max(1))
    # a node shared by two quads takes the smaller fraction of the two, which
    # may leave the other quad to do again; after _PASSES rounds a quad still
    # invalid is made straight-sided (valid by construction)
    for rnd in range(2 * _PASSES):
        X = np.concatenate([P[Q[cand]], chord[ids] + frac[ids][..., None] * offset[ids]], axis=1)
        d = jacobian_dets(_with_centre(X, nodes), normals[cand], xi)
        bad = np.flatnonzero(d.min(1) < floor * d.max(1))
        if not len(bad):
            break
        if rnd < _PASSES:
            D = frac[ids[bad]][..., None] * offset[ids[bad]]
            t = _fold_fraction(straight[bad], D, normals[cand[bad]], nodes, floor[bad])
        else:
            t = np.zeros(len(bad))
        np.minimum.at(frac, ids[bad].ravel(), (frac[ids[bad]] * t[:, None]).ravel())
    pos = chord + frac[:, None] * offset
    moved = int(np.count_nonzero(curved & (frac < 1.0)))
    if moved:
        log.warning(
            "%d boundary mid-side node(s) moved toward the chord to keep curved quads valid",
            moved,
        )

    points = [P, pos]
    centre = None
    if not serendipity:
        X = np.concatenate([P[Q], pos[mid_of - N]], axis=1)
        centre = N + len(keys) + np.arange(M)
        centres = _coons_centres(X)
        if mesh.surface_midpoints is not None:
            # a curved face's centre nodes on its surface, where its quads' mid-side
            # nodes kept their place (a quad straightened for validity keeps its Coons centre)
            fids = np.asarray(mesh.face_ids)
            for fid, fm in mesh.faces.items():
                if fm.surface == "plane":
                    continue
                sel = np.flatnonzero(fids == fid)
                keep = (frac[mid_of[sel] - N] == 1.0).all(1)
                uv = np.asarray(fm.uv)[np.asarray(fm.quads)]
                centres[sel[keep]] = mesh.surface_midpoints(fid, uv[keep])
        points.append(centres)
    h = np.asarray(mesh.node_sizes, dtype=float)
    sizes = [h, 0.5 * (h[a] + h[b])]
    bnd = np.asarray(mesh.boundary, dtype=bool)
    flags = [bnd, on_edge]
    if centre is not None:
        sizes.append(h[Q].mean(1))
        flags.append(np.zeros(M, dtype=bool))
    return replace(
        mesh,
        points=np.concatenate(points),
        node_sizes=np.concatenate(sizes),
        boundary=np.concatenate(flags),
        edge_nodes=edge_nodes,
        mid_nodes=mid_of,
        centre_nodes=centre,
        moved_mid_nodes=moved,
    )


def _on_surfaces(mesh, edge_of, on_edge, mid_xyz, curved):
    """Mid-side nodes of curved faces' inner edges on the surface (in place).

    ``edge_of`` (M, 4): each quad side's edge index. A side on a CAD edge
    keeps its curve point; the others get the surface point midway between
    their two nodes, from the face's own ``(u, v)`` of them (a seam node has
    one per side, so each quad reads the pair on its side).
    """
    fids = np.asarray(mesh.face_ids)
    for fid, fm in mesh.faces.items():
        if fm.surface == "plane":
            continue
        sel = np.flatnonzero(fids == fid)
        L = np.asarray(fm.quads)
        uv = np.asarray(fm.uv)
        pairs = np.stack([uv[L], uv[np.roll(L, -1, axis=1)]], axis=2)  # (m, 4, 2, 2)
        j = edge_of[sel].ravel()
        inner = ~on_edge[j]
        j, pairs = j[inner], pairs.reshape(-1, 2, 2)[inner]
        j, first = np.unique(j, return_index=True)
        mid_xyz[j] = mesh.surface_midpoints(fid, pairs[first])
        curved[j] = True


def linear(mesh):
    """The first-order mesh under a second-order one: its corner nodes only."""
    if mesh.order == 1:
        return mesh
    n = int(mesh.mid_nodes.min()) if mesh.n_quads else mesh.n_points
    edge_nodes = {e: np.asarray(ids)[::2] for e, ids in mesh.edge_nodes.items()}
    return replace(
        mesh,
        points=mesh.points[:n],
        node_sizes=mesh.node_sizes[:n],
        boundary=mesh.boundary[:n],
        edge_nodes=edge_nodes,
        mid_nodes=None,
        centre_nodes=None,
        moved_mid_nodes=0,
    )
