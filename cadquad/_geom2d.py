"""Small planar geometry kernels shared by the stages (plain arrays in and out)."""

from __future__ import annotations

import numpy as np
import shapely

__all__ = ["signed_area", "point_in_loop", "interior_point", "corner_jacobians"]


def signed_area(X: np.ndarray) -> float:
    """Shoelace area of a closed loop (positive when counter-clockwise)."""
    x, y = X[:, 0], X[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def point_in_loop(p: np.ndarray, X: np.ndarray) -> bool:
    """Even-odd ray test of point ``p`` against the closed loop ``X``."""
    x, y = X[:, 0], X[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cond = (y > p[1]) != (yn > p[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x + (p[1] - y) * (xn - x) / (yn - y)
    return bool(np.count_nonzero(cond & (p[0] < xint)) % 2)


def interior_point(X: np.ndarray) -> np.ndarray:
    """A point well inside the loop: its pole of inaccessibility, else the centroid."""
    poly = shapely.Polygon(X)
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    try:
        c = shapely.polylabel(poly, tolerance=1e-3 * max(np.ptp(X, axis=0)))
    except Exception:  # a degenerate loop: fall back to the vertex mean
        return X.mean(0)
    return np.array([c.x, c.y])


def corner_jacobians(P: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Scaled Jacobian at the four corners of each quad, (M, 4), planar (x, y).

    ``sin`` of the corner angle, signed: positive for a counter-clockwise,
    non-inverted corner; ``-1``..``1``.
    """
    Q = P[quads][..., :2]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    cr = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    n1 = np.hypot(e1[..., 0], e1[..., 1])
    n2 = np.hypot(e2[..., 0], e2[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        sj = cr / (n1 * n2)
    return np.where(np.isfinite(sj), sj, -1.0)


def kite_node(
    p: np.ndarray, nxt: np.ndarray, prv: np.ndarray, angle: float, legs: float = 3.0, min_sine=0.0
):
    """The fourth node ``m`` of the kite quad ``[b, p, t, m]`` at a sharp corner ``p``.

    ``nxt = t - p`` and ``prv = b - p`` are its legs and ``angle`` the corner
    between them: ``m`` lies on the bisector at ``L / cos(angle / 2)`` (``L`` the
    mean leg), so the kite is right-angled at ``b`` and ``t``. None when a leg is
    empty or the legs differ by more than the factor ``legs`` (a sliver at the
    shorter leg's end), or when its corner at ``b`` or ``t`` has a sine under
    ``min_sine`` (unequal legs at a very sharp corner; ``KITE_MIN_SINE`` in horn
    mode, ``_face._horn_fallback``).
    """
    lt, lb = np.hypot(*nxt), np.hypot(*prv)
    if min(lt, lb) <= 0 or max(lt, lb) > legs * min(lt, lb):
        return None
    u = nxt / lt + prv / lb
    u /= np.hypot(*u)
    m = p + u * (0.5 * (lb + lt) / np.cos(0.5 * angle))
    # unequal legs tilt the right angles at b and t; at a corner of a degree or less
    # a few per cent apart make the kite flat there (m on the segment b t)
    b, t = p + prv, p + nxt
    for q, r, s in ((b, p, m), (t, m, p)):  # corner at q, from q->r to q->s
        u1, u2 = r - q, s - q
        sine = (u1[0] * u2[1] - u1[1] * u2[0]) / (np.hypot(*u1) * np.hypot(*u2))
        if sine < min_sine:
            return None
    return m


#: a kite with a corner at b or t of a smaller sine is not made (:func:`kite_node`)
KITE_MIN_SINE = 0.2


def blended_valid(P0, P1, quads, fixed, min_jacobian, rounds=30):
    """``P1`` (smoothed) with the nodes of its invalid quads moved back towards ``P0``.

    Each round halves the step from ``P0`` of the free nodes of the quads still
    invalid, so a node ends between where the split (and make-up) put it and where
    the smoothing took it. Returns the points, or None when quads stay invalid
    (``P0`` itself is invalid there). For thin regions where the smoothing pulls
    nodes across a side (a horn narrower than the size) while the split was valid.
    """
    P = P1.copy()
    for _ in range(rounds):
        bad = (corner_jacobians(P, quads) <= min_jacobian).any(1)
        if not bad.any():
            return P
        nodes = np.unique(quads[bad])
        nodes = nodes[~fixed[nodes]]
        if not len(nodes):
            return None
        P[nodes] = 0.5 * (P[nodes] + P0[nodes])
    return None
