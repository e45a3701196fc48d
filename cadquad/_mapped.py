"""Structured fast path: transfinite interpolation on logically rectangular faces.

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

__all__ = ["four_corners", "mapped_mesh"]

#: a boundary node turning more than this (radians) is a corner of the face
CORNER_TURN = np.deg2rad(30.0)


def _interior_angles(X: np.ndarray) -> np.ndarray:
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
    ang = _interior_angles(X)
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
    ang = _interior_angles(X)[corners]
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
