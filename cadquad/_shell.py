"""Checks of a 3-D quad surface mesh as a closed shell.

``check_shell(mesh)`` returns a :class:`ShellReport`. Measures:

* **closed (watertight)**: every quad edge is shared by exactly two quads;
  an edge used once is a *free* (boundary) edge, an edge used three or more
  times is *non-manifold*;
* **consistently oriented**: the two quads of every shared edge walk it in
  opposite directions (a quad walking it the same way as its neighbour is
  flipped relative to it);
* **enclosed volume** by the divergence theorem,
  ``V = 1/3 ∮ x · n dA``, integrated exactly over each bilinear quad
  ``x(u, v)`` (the integrand ``x · (x_u × x_v)`` is of degree 2 in ``u`` and
  in ``v``, so 2 x 2 Gauss points are exact). Bilinear quads sharing an
  edge share that straight edge, so a closed mesh bounds a closed surface and
  ``V`` is its volume, also for warped quads; for planar quads it equals the
  two-triangle sum. ``V > 0`` when the quads run counter-clockwise seen
  from outside (outward normals);
* **warp angle** (degrees) of each quad, the definition of shell
  pre-processors (Altair HyperMesh's "warpage"): split the quad along a
  diagonal into two triangles and take the angle between their normals; do
  it for both diagonals and keep the larger. 0 for a planar quad;
* **scaled Jacobian in the tangent plane** at each corner,
  ``SJ = ((e1 × e2) · n) / (|e1| |e2|)`` with ``e1``, ``e2`` the edges to
  the next and previous corner and ``n`` the surface normal there: the sine
  of the corner angle, negative where the corner is inverted against the
  surface normal.

Node order of a quad, counter-clockwise seen from the side its normal points
to (outside, for an outward-oriented closed shell)::

    3 ------- 2
    |         |
    0 ------- 1
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._errors import GeometryError

__all__ = [
    "ShellReport",
    "check_shell",
    "edge_topology",
    "enclosed_volume",
    "warp_angle",
    "tangent_scaled_jacobian",
]

_GAUSS = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0)  # 2-point Gauss on [0, 1], weights 1/2


def _arrays(points, quads):
    P = np.asarray(points, dtype=np.float64)
    Q = np.asarray(quads)
    if P.ndim != 2 or P.shape[1] != 3:
        raise GeometryError(f"points must be (N, 3), got shape {P.shape}")
    if Q.ndim != 2 or Q.shape[1] != 4:
        raise GeometryError(f"quads must be (M, 4), got shape {Q.shape}")
    if not np.issubdtype(Q.dtype, np.integer):
        raise GeometryError(f"quads must hold integer node ids, got dtype {Q.dtype}")
    if len(Q) and (Q.min() < 0 or Q.max() >= len(P)):
        k = int(np.flatnonzero((Q < 0).any(1) | (Q >= len(P)).any(1))[0])
        raise GeometryError(f"quad {k} has node ids {Q[k].tolist()}, but there are {len(P)} points")
    return P, Q.astype(np.int64)


def edge_topology(quads: np.ndarray):
    """The undirected edges of ``quads`` and how they are used.

    Returns
    -------
    edges : (E, 2) int64
        Unique edges, smaller node id first.
    uses : (E,) int64
        Number of quad sides on each edge (1: free, 2: shared, > 2: non-manifold).
    forward : (E,) int64
        Number of those sides that walk the edge from ``edges[:, 0]`` to
        ``edges[:, 1]``; a consistently oriented shared edge has ``forward == 1``.
    """
    Q = np.asarray(quads, dtype=np.int64)
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    edges, inverse, uses = np.unique(
        np.column_stack([lo, hi]), axis=0, return_inverse=True, return_counts=True
    )
    forward = np.bincount(inverse.ravel(), weights=(a < b), minlength=len(edges))
    return edges, uses, forward.astype(np.int64)


def enclosed_volume(points, quads) -> float:
    """Volume bounded by the bilinear quads, ``1/3 ∮ x · n dA`` (exact, see the module doc).

    Positive for outward (counter-clockwise seen from outside) quads of a
    closed shell; meaningless for an open or inconsistently oriented one.
    """
    P, Q = _arrays(points, quads)
    X = P[Q]  # (M, 4, 3)
    vol = 0.0
    for u in _GAUSS:
        for v in _GAUSS:
            N = np.array([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v])
            Nu = np.array([-(1 - v), 1 - v, v, -v])
            Nv = np.array([-(1 - u), -u, u, 1 - u])
            x = np.einsum("k,mkc->mc", N, X)
            xu = np.einsum("k,mkc->mc", Nu, X)
            xv = np.einsum("k,mkc->mc", Nv, X)
            vol += 0.25 * np.einsum("mc,mc->", x, np.cross(xu, xv))
    return float(vol / 3.0)


def _angle(n1, n2):
    # atan2 keeps small angles accurate (arccos of a dot product near 1 does not)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(n1, n2), axis=-1), (n1 * n2).sum(-1)))


def warp_angle(points, quads) -> np.ndarray:
    """(M,) warp angle of each quad in degrees: the larger over both diagonal splits
    of the angle between the two triangles' normals (HyperMesh's warpage)."""
    P, Q = _arrays(points, quads)
    X = P[Q]
    out = np.zeros(len(Q))
    for d in (0, 1):
        a, b, c, e = (X[:, (d + k) % 4] for k in range(4))
        # triangles (a, b, c) and (a, c, e) of the split along the diagonal a-c
        out = np.maximum(out, _angle(np.cross(b - a, c - a), np.cross(c - a, e - a)))
    return out


def tangent_scaled_jacobian(points, quads, normals=None) -> np.ndarray:
    """(M, 4) scaled Jacobian of every corner, measured against the surface normal.

    Parameters
    ----------
    points : (N, 3)
    quads : (M, 4)
    normals : (M, 3) or (M, 4, 3), optional
        The surface normal per quad, or per corner (for per-node normals
        ``node_normals`` pass ``node_normals[quads]``). It need not be unit
        length. Default: each quad's own normal (the cross product of its
        diagonals), which cannot show a quad inverted as a whole.
    """
    P, Q = _arrays(points, quads)
    X = P[Q]
    e1 = np.roll(X, -1, axis=1) - X
    e2 = np.roll(X, 1, axis=1) - X
    if normals is None:
        n = np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1])
    else:
        n = np.asarray(normals, dtype=np.float64)
        if n.shape not in ((len(Q), 3), (len(Q), 4, 3)):
            raise GeometryError(f"normals must be ({len(Q)}, 3) or ({len(Q)}, 4, 3), got {n.shape}")
    if n.ndim == 2:
        n = np.repeat(n[:, None, :], 4, axis=1)
    nn = np.linalg.norm(n, axis=2, keepdims=True)
    n = np.divide(n, nn, out=np.zeros_like(n), where=nn > 0)
    denom = np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2)
    num = np.einsum("mkc,mkc->mk", np.cross(e1, e2), n)
    # a zero-length edge or a missing normal makes the corner invalid, not NaN
    return np.divide(num, denom, out=np.full_like(num, -1.0), where=(denom > 0) & (nn[..., 0] > 0))


@dataclass(frozen=True)
class ShellReport:
    """The shell checks of :func:`check_shell`; ``str()`` gives a table.

    Edge arrays hold node-id pairs ``(K, 2)``, smaller id first.
    """

    n_quads: int
    n_edges: int
    free_edges: np.ndarray
    nonmanifold_edges: np.ndarray
    misoriented_edges: np.ndarray
    volume: float
    area: float
    warp: np.ndarray
    scaled_jacobian: np.ndarray

    @property
    def closed(self) -> bool:
        """Watertight: no free and no non-manifold edge."""
        return not len(self.free_edges) and not len(self.nonmanifold_edges)

    @property
    def oriented(self) -> bool:
        """Every shared edge walked in opposite directions by its two quads."""
        return not len(self.misoriented_edges)

    @property
    def outward(self) -> bool:
        """Closed, consistently oriented, and enclosing a positive volume."""
        return self.closed and self.oriented and self.volume > 0

    @property
    def warp_max(self) -> float:
        return float(self.warp.max()) if len(self.warp) else 0.0

    @property
    def sj_min(self) -> float:
        return float(self.scaled_jacobian.min()) if self.scaled_jacobian.size else 1.0

    def __str__(self) -> str:
        rows = [
            ("quads / edges", f"{self.n_quads} / {self.n_edges}"),
            (
                "free / non-manifold edges",
                f"{len(self.free_edges)} / {len(self.nonmanifold_edges)}",
            ),
            ("misoriented edges", f"{len(self.misoriented_edges)}"),
            ("closed / oriented / outward", f"{self.closed} / {self.oriented} / {self.outward}"),
            ("enclosed volume / area", f"{self.volume:.6g} / {self.area:.6g}"),
            ("warp max (deg)", f"{self.warp_max:.3f}"),
            ("scaled Jacobian min (tangent)", f"{self.sj_min:.3f}"),
        ]
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"{a:<{w}}  {b}" for a, b in rows)


def _area(P, Q) -> float:
    X = P[Q]
    area = 0.0
    for u in _GAUSS:
        for v in _GAUSS:
            xu = (1 - v) * (X[:, 1] - X[:, 0]) + v * (X[:, 2] - X[:, 3])
            xv = (1 - u) * (X[:, 3] - X[:, 0]) + u * (X[:, 2] - X[:, 1])
            area += 0.25 * np.linalg.norm(np.cross(xu, xv), axis=1).sum()
    return float(area)


def _mesh_normals(mesh):
    # CAD faces know their normal (a plane's, a curved face's at each quad's
    # centre): use it, so an inverted quad shows up
    if not mesh.faces:
        return None
    n = np.full((mesh.n_quads, 3), np.nan)
    fids = np.asarray(mesh.face_ids)
    for fid, face in mesh.faces.items():
        n[fids == fid] = face.normals()
    return None if np.isnan(n).any() else n


def check_shell(mesh=None, *, points=None, quads=None, normals=None) -> ShellReport:
    """Check a quad surface mesh as a closed, outward-oriented shell.

    Parameters
    ----------
    mesh : QuadMesh, optional
        The mesh to check (its corner quads); or give ``points`` and ``quads``.
    points : (N, 3), optional
    quads : (M, 4), optional
    normals : (M, 3) or (M, 4, 3), optional
        Surface normals for the tangent-plane scaled Jacobian (see
        :func:`tangent_scaled_jacobian`). Default: the CAD face normal of
        each quad (a curved face's at the quad's centre, ``FaceMesh.quad_normals``)
        when every quad has a face, else each quad's own normal.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    >>> cube = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    >>> r = check_shell(points=pts, quads=cube)
    >>> r.closed, r.oriented, r.outward, round(r.volume, 12)
    (True, True, True, 1.0)
    """
    if mesh is not None:
        if points is not None or quads is not None:
            raise TypeError("give either mesh or points and quads, not both")
        points, quads = mesh.points, mesh.quads
        if normals is None:
            normals = _mesh_normals(mesh)
    elif points is None or quads is None:
        raise TypeError("check_shell needs a mesh, or points and quads")
    P, Q = _arrays(points, quads)
    edges, uses, forward = edge_topology(Q)
    shared = uses == 2
    return ShellReport(
        n_quads=len(Q),
        n_edges=len(edges),
        free_edges=edges[uses == 1],
        nonmanifold_edges=edges[uses > 2],
        misoriented_edges=edges[shared & (forward != 1)],
        volume=enclosed_volume(P, Q),
        area=_area(P, Q),
        warp=warp_angle(P, Q),
        scaled_jacobian=tangent_scaled_jacobian(P, Q, normals),
    )
