"""Arc length of a parametric curve from its speed, and its inverse (numpy only).

CAD edges are sampled at equal arc lengths (eq. 23 needs ``h`` along the
true curve). OCCT's ``GCPnts_UniformAbscissa`` does it point by point, each
point by its own iterative length inversion, at 40 to 90 µs per point on a
B-spline: an edge sampled ``h_min / 4`` apart took a third of a second. Here
the adapter evaluates the speed ``|C'(u)|`` once at a table of parameters
(:func:`gauss_params`), and the rest is vectorised:

- the table cuts each continuity interval of the curve (a B-spline's knot
  spans) into equal parameter steps, and integrates the speed over each
  step by 5-point Gauss-Legendre quadrature (:func:`cumulative_length`);
- the inverse, the parameter at a given arc length, is the root of the
  cubic Hermite interpolant of ``s(u)`` on its step (values and slopes, the
  speed, at both ends), by safeguarded Newton iterations
  (:func:`invert_length`). The interpolant's error is of order
  ``Δu⁴ · s⁽⁴⁾``: with about one step per requested point it is far below
  any mesh tolerance (under 3e-6 of the edge length on the B-spline edges
  of real parts at 33 points, under 1e-8 at a few hundred).
"""

from __future__ import annotations

import numpy as np

__all__ = ["gauss_params", "cumulative_length", "invert_length"]

# 5-point Gauss-Legendre mapped to [0, 1]: exact for polynomials of degree 9
_X, _W = np.polynomial.legendre.leggauss(5)
_T = 0.5 * (_X + 1.0)
_WT = 0.5 * _W


def gauss_params(breaks, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Table nodes and quadrature points over ``[breaks[0], breaks[-1]]``.

    ``breaks`` are the curve's continuity breaks (increasing, ends included);
    about ``steps`` equal parameter steps are shared among their intervals by
    parameter length, at least 2 each. Returns ``(u_nodes (M+1,), u_gauss
    (M, 5))``: evaluate the speed at both.
    """
    breaks = np.asarray(breaks, dtype=np.float64)
    span = np.diff(breaks)
    total = float(breaks[-1] - breaks[0])
    per = np.maximum(2, np.ceil(steps * span / total)).astype(np.int64)
    nodes = [breaks[:1]]
    for a, b, k in zip(breaks[:-1], breaks[1:], per):
        nodes.append(a + (b - a) * np.arange(1, k + 1) / k)
    u = np.concatenate(nodes)
    u[-1] = breaks[-1]
    du = np.diff(u)
    return u, u[:-1, None] + du[:, None] * _T[None, :]


def cumulative_length(u_nodes, speed_gauss) -> np.ndarray:
    """Arc length from ``u_nodes[0]`` to each node, from the speed at the Gauss points."""
    du = np.diff(np.asarray(u_nodes, dtype=np.float64))
    piece = du * (np.asarray(speed_gauss, dtype=np.float64) @ _WT)
    return np.concatenate([[0.0], np.cumsum(piece)])


def invert_length(u_nodes, s_nodes, speed_start, speed_end, s_query) -> np.ndarray:
    """Parameters at arc lengths ``s_query``: roots of the Hermite cubic of each step.

    ``s_nodes`` (non-decreasing) is ``s(u)`` at ``u_nodes``; ``speed_start``
    and ``speed_end`` (one per step) are ``s'(u)`` at each step's start and
    end, taken inside the step (they differ at a break where the curve is
    only C0, such as a kink of a degree-1 B-spline). Queries outside
    ``[s_nodes[0], s_nodes[-1]]`` are clamped to the ends.
    """
    u_nodes = np.asarray(u_nodes, dtype=np.float64)
    s_nodes = np.asarray(s_nodes, dtype=np.float64)
    speed_start = np.asarray(speed_start, dtype=np.float64)
    speed_end = np.asarray(speed_end, dtype=np.float64)
    sq = np.clip(np.asarray(s_query, dtype=np.float64), s_nodes[0], s_nodes[-1])
    m = len(u_nodes) - 1
    k = np.clip(np.searchsorted(s_nodes, sq, side="right") - 1, 0, m - 1)
    du = u_nodes[k + 1] - u_nodes[k]
    s0, s1 = s_nodes[k], s_nodes[k + 1]
    d0, d1 = speed_start[k] * du, speed_end[k] * du  # slopes in the step's own t in [0, 1]
    ds = s1 - s0
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(ds > 0, (sq - s0) / np.where(ds > 0, ds, 1.0), 0.0)
    for _ in range(8):
        t2 = t * t
        t3 = t2 * t
        h = (
            (2 * t3 - 3 * t2 + 1) * s0
            + (t3 - 2 * t2 + t) * d0
            + (-2 * t3 + 3 * t2) * s1
            + (t3 - t2) * d1
        )
        dh = (6 * t2 - 6 * t) * (s0 - s1) + (3 * t2 - 4 * t + 1) * d0 + (3 * t2 - 2 * t) * d1
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where(dh > 0, (h - sq) / np.where(dh > 0, dh, 1.0), 0.0)
        t = np.clip(t - step, 0.0, 1.0)
    return u_nodes[k] + t * du
