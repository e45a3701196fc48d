"""Structured fast paths: transfinite interpolation and submapping.

Beyond the paper. Most faces of machined and sheet parts are four-sided: one
loop with four corners whose opposite sides carry equal segment counts (a
rectangle, a trapezoid, a strip between two arcs). For such a face the
recursive splitter, the make-up and the smoother do a lot of work to arrive
at what a mapped mesh gives at once: a perfectly regular grid (every interior
node of valence 4). So these faces are meshed by discrete transfinite
interpolation (a Coons patch) of their boundary nodes, and the result is kept
only if it is valid and as good as the geometry allows (see
:func:`mapped_mesh`); otherwise the face goes to the general pipeline.

Discrete TFI with arc-length blending (Thompson, Soni & Weatherill, *Handbook
of Grid Generation*, ch. 3): with the bottom, right, top and left sides
``B_i, R_j, T_i, L_j`` (``i = 0..n``, ``j = 0..m``) and their normalised arc
lengths ``b_i, t_i`` (along bottom and top) and ``l_j, r_j`` (left, right),
the blending parameters of node ``(i, j)`` solve

    u = (1 - v) b_i + v t_i,        v = (1 - u) l_j + u r_j,

which is what makes graded sides give graded, straight-ish grid lines, and

    X_ij = (1 - v) B_i + v T_i + (1 - u) L_j + u R_j
           - [(1 - u)(1 - v) X_00 + u (1 - v) X_n0 + (1 - u) v X_0m + u v X_nm].
"""

from __future__ import annotations

import numpy as np

from ._geom2d import corner_jacobians

__all__ = ["four_corners", "mapped_mesh", "try_mapped", "submap_mesh", "try_submapped"]

#: a boundary node turning more than this (radians) is a corner of the face
CORNER_TURN = np.deg2rad(30.0)


def interior_angles(X: np.ndarray) -> np.ndarray:
    """Angle at each node of a loop, measured on its left (the face's side), in [0, 2π)."""
    nxt = np.roll(X, -1, axis=0) - X
    prv = np.roll(X, 1, axis=0) - X
    ang = np.arctan2(nxt[:, 0] * prv[:, 1] - nxt[:, 1] * prv[:, 0], (nxt * prv).sum(1))
    return np.where(ang < 0, ang + 2 * np.pi, ang)


def four_corners(X: np.ndarray) -> np.ndarray | None:
    """Indices of the four corners of a counter-clockwise loop, or ``None``.

    A corner turns by more than ``CORNER_TURN``; no node may turn the other
    way (a reflex node) by as much, since a Coons patch folds there. The
    loop qualifies when it has exactly four corners and opposite sides carry
    the same number of segments.
    """
    ang = interior_angles(X)
    if (ang > np.pi + CORNER_TURN).any():
        return None
    c = np.flatnonzero(ang < np.pi - CORNER_TURN)
    if len(c) != 4:
        return None
    K = len(X)
    n = np.diff(np.concatenate([c, [c[0] + K]]))
    if n[0] != n[2] or n[1] != n[3]:
        return None
    return c


def _arc(S: np.ndarray) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(S, axis=0).T))])
    return s / s[-1]


def mapped_mesh(X: np.ndarray, corners: np.ndarray):
    """TFI mesh of a four-sided loop; ``(points, quads)`` with ``points[:K] = X``.

    Parameters
    ----------
    X : (K, 2) counter-clockwise loop
    corners : the four corner indices from :func:`four_corners`

    Returns
    -------
    points : (N, 2) float64
        The loop's nodes first, unmoved, then the interior nodes.
    quads : (M, 4) int64
        Counter-clockwise quads.
    """
    K = len(X)
    c0, c1, c2, c3 = (int(c) for c in corners)
    n, m = c1 - c0, c2 - c1
    # node index of grid point (i, j): sides first (loop order), interior after
    ids = np.empty((n + 1, m + 1), dtype=np.int64)
    ids[:, 0] = (c0 + np.arange(n + 1)) % K  # bottom, c0 -> c1
    ids[n, :] = (c1 + np.arange(m + 1)) % K  # right, c1 -> c2
    ids[:, m] = (c3 - np.arange(n + 1)) % K  # top, c3 -> c2
    ids[0, :] = (c0 - np.arange(m + 1)) % K  # left, c0 -> c3
    ids[1:n, 1:m] = K + np.arange((n - 1) * (m - 1)).reshape(n - 1, m - 1)
    B, R, T, L = X[ids[:, 0]], X[ids[n, :]], X[ids[:, m]], X[ids[0, :]]
    b, t, l, r = _arc(B), _arc(T), _arc(L), _arc(R)
    bi, ti = b[1:n, None], t[1:n, None]
    lj, rj = l[None, 1:m], r[None, 1:m]
    # the two lines u = (1-v) b + v t and v = (1-u) l + u r meet at (u, v)
    u = (bi + lj * (ti - bi)) / (1.0 - (ti - bi) * (rj - lj))
    v = lj + u * (rj - lj)
    u3, v3 = u[..., None], v[..., None]
    inner = (
        (1 - v3) * B[1:n, None]
        + v3 * T[1:n, None]
        + (1 - u3) * L[None, 1:m]
        + u3 * R[None, 1:m]
        - (1 - u3) * (1 - v3) * X[c0]
        - u3 * (1 - v3) * X[c1]
        - u3 * v3 * X[c2]
        - (1 - u3) * v3 * X[c3]
    )
    P = np.vstack([X, inner.reshape(-1, 2)])
    quads = np.stack([ids[:-1, :-1], ids[1:, :-1], ids[1:, 1:], ids[:-1, 1:]], axis=-1).reshape(
        -1, 4
    )
    return P, quads


def corner_bound(X: np.ndarray, corners: np.ndarray) -> float:
    """What the face's own corners allow: ``min(0.6, 0.9 sin θ_min)``.

    A mapped mesh puts one quad at each corner, so its worst element is at
    best ``sin θ`` of the sharpest corner; one that is clearly worse than
    the geometry allows (a strongly skewed or curved four-sided face) is left
    to the general pipeline.
    """
    ang = interior_angles(X)[corners]
    return float(min(0.6, 0.9 * np.sin(ang).min()))


def try_mapped(X: np.ndarray):
    """``(points, quads)`` of a good mapped mesh of loop ``X``, or ``None``."""
    corners = four_corners(X)
    if corners is None:
        return None
    P, quads = mapped_mesh(X, corners)
    if corner_jacobians(P, quads).min() < corner_bound(X, corners):
        return None
    return P, quads


# --------------------------------------------------------------------------------------
# submapping: rectilinear faces (beyond the paper)
# --------------------------------------------------------------------------------------
#: a node's interior angle must be within this of a multiple of 90° to be submapped
SUBMAP_TOL = np.deg2rad(30.0)
#: Laplace solve: relative residual and iteration cap of the conjugate gradients
_CG_TOL = 1e-10
_CG_MAX = 2000


def _index_walk(X: np.ndarray):
    """Integer grid coordinates of the loop's nodes, or ``None`` if it is not rectilinear.

    Each node's interior angle is rounded to a multiple of 90° (``k``: 1 a
    convex corner, 2 a side node, 3 a reflex corner); walking the loop, the
    direction turns by ``2 - k`` quarter turns at each node and every segment
    is one step. The loop is submappable when the walk closes with one full
    turn and visits no grid point twice (Whitehouse's and Ruiz-Gironès &
    Sarrate's submapping, with the segment counts already fixed).
    """
    ang = interior_angles(X)
    k = np.rint(ang / (np.pi / 2)).astype(np.int64)
    if (np.abs(ang - k * (np.pi / 2)) > SUBMAP_TOL).any() or ((k < 1) | (k > 3)).any():
        return None
    turn = 2 - k
    if turn.sum() != 4:
        return None
    K = len(X)
    # direction of the segment leaving node i: the turns at nodes 1..i
    dirs = np.concatenate([[0], np.cumsum(turn[1:])]) % 4
    step = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)[dirs]
    ij = np.concatenate([[[0, 0]], np.cumsum(step, axis=0)[:-1]])
    if (np.cumsum(step, axis=0)[-1] != 0).any():
        return None
    if len(np.unique(ij[:, 0] * (4 * K + 1) + ij[:, 1])) != K:
        return None
    return ij - ij.min(0)


def submap_mesh(X: np.ndarray):
    """Structured mesh of a rectilinear loop: ``(points, quads)`` or ``None``.

    The cells of the loop's index polygon are the quads; interior grid
    points become nodes placed by the discrete Laplace equation (each the
    mean of its four neighbours, solved by conjugate gradients), which
    reproduces a uniform grid exactly and spreads a graded boundary smoothly.
    """
    walk = _index_walk(X)
    if walk is None:
        return None
    ij = walk
    K = len(X)
    ni, nj = ij.max(0) + 1
    grid = np.full((ni, nj), -1, dtype=np.int64)
    grid[ij[:, 0], ij[:, 1]] = np.arange(K)
    # cells inside the loop: even-odd test of the cell centres against the index polygon
    ci, cj = np.meshgrid(np.arange(ni - 1) + 0.5, np.arange(nj - 1) + 0.5, indexing="ij")
    e0, e1 = ij, np.roll(ij, -1, axis=0)
    vert = e0[:, 0] == e1[:, 0]  # vertical edges (constant i) decide a ray along +i
    ex, y0, y1 = (
        e0[vert, 0],
        np.minimum(e0[vert, 1], e1[vert, 1]),
        np.maximum(e0[vert, 1], e1[vert, 1]),
    )
    cross = (
        (ex[None, :] > ci.reshape(-1)[:, None])
        & (y0[None, :] < cj.reshape(-1)[:, None])
        & (y1[None, :] > cj.reshape(-1)[:, None])
    )
    inside = (cross.sum(1) % 2 == 1).reshape(ni - 1, nj - 1)
    if not inside.any():
        return None
    used = np.zeros((ni, nj), dtype=bool)
    for di in (0, 1):
        for dj in (0, 1):
            used[di : ni - 1 + di, dj : nj - 1 + dj] |= inside
    interior = used & (grid < 0)
    n_in = int(interior.sum())
    grid[interior] = K + np.arange(n_in)
    a, b = np.nonzero(inside)
    quads = np.stack([grid[a, b], grid[a + 1, b], grid[a + 1, b + 1], grid[a, b + 1]], axis=1)
    if (quads < 0).any():
        return None
    P = np.vstack([X, np.zeros((n_in, 2))])
    if n_in:
        ii, jj = np.nonzero(interior)
        nb = np.stack([grid[ii + 1, jj], grid[ii - 1, jj], grid[ii, jj + 1], grid[ii, jj - 1]], 1)
        if (nb < 0).any():
            return None  # an interior point without four neighbours: not a grid face
        # start from the affine map of index space that fits the boundary best:
        # exact for a uniform rectilinear grid, so the solve then has nothing to do
        A = np.column_stack([ij, np.ones(K)]).astype(np.float64)
        M = np.linalg.lstsq(A, X, rcond=None)[0]
        guess = np.column_stack([ii, jj, np.ones(n_in)]).astype(np.float64) @ M
        P[K:] = _laplace(X, nb - K, K, guess)
    return P, quads


def _laplace(X, nb, K, x0):
    """Interior positions with ``4 x_i - sum of neighbours = 0`` (fixed boundary), from ``x0``."""
    n = len(nb)
    inner = nb >= 0
    rhs = np.zeros((n, 2))
    for c in range(4):
        bnd = ~inner[:, c]
        rhs[bnd] += X[nb[bnd, c] + K]
    cols = [np.flatnonzero(inner[:, c]) for c in range(4)]
    srcs = [nb[inner[:, c], c] for c in range(4)]

    def A(x):
        out = 4.0 * x
        for c in range(4):
            out[cols[c]] -= x[srcs[c]]
        return out

    x = x0.copy()
    r = rhs - A(x)
    p = r.copy()
    rr = (r * r).sum(0)
    stop = _CG_TOL * max(float((rhs * rhs).sum()), 1e-300)
    for _ in range(_CG_MAX):
        if rr.sum() <= stop:
            break
        Ap = A(p)
        alpha = rr / np.maximum((p * Ap).sum(0), 1e-300)
        x += alpha * p
        r -= alpha * Ap
        rr_new = (r * r).sum(0)
        p = r + (rr_new / np.maximum(rr, 1e-300)) * p
        rr = rr_new
    return x


def try_submapped(X: np.ndarray):
    """``(points, quads)`` of a good submapped mesh of a rectilinear loop, or ``None``."""
    done = submap_mesh(X)
    if done is None:
        return None
    P, quads = done
    bound = corner_bound(X, np.flatnonzero(interior_angles(X) < np.pi - CORNER_TURN))
    if corner_jacobians(P, quads).min() < bound:
        return None
    return P, quads


#: a structured mesh is kept only if no edge is longer than this times the size asked there
MAX_STRETCH = 2.0


def follows_size(P: np.ndarray, quads: np.ndarray, h: np.ndarray) -> bool:
    """Whether no edge of a structured mesh is much longer than the size asked at it.

    A mapped or submapped grid takes its spacing from the boundary; a size
    field that asks for finer elements *inside* the face (a refinement at a
    point, a gradient across it) is not seen, and then the general pipeline,
    which grades the interior, is the right tool. Edges shorter than asked
    are accepted: they come from a boundary that is already finer (a short
    CAD edge, a thin strip), which the general pipeline keeps too.
    """
    a, b = quads.ravel(), np.roll(quads, -1, axis=1).ravel()
    L = np.hypot(*(P[b] - P[a]).T)
    return bool((L <= MAX_STRETCH * 0.5 * (h[a] + h[b])).all())
