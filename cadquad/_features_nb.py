"""numba transcription of ``_features._PointSet.distance_within`` (same operations)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _nearest_squared(x, y, width, lo0, lo1, ny, keys, first, count, sxy):
    """Squared distance from ``(x, y)`` to the nearest point binned in its 3 x 3 cells (or inf).

    Cell ``(i, j)`` (``floor(x / width) - lo0``, likewise in y) is key ``i * ny + j``;
    the points of ``keys[n]`` are ``sxy[first[n]:first[n] + count[n]]``.
    """
    nk = len(keys)
    ci = np.int64(math.floor(x / width)) - lo0
    cj = np.int64(math.floor(y / width)) - lo1
    best = np.inf
    for di in range(-1, 2):
        i = ci + di
        if i < 0:
            continue
        for dj in range(-1, 2):
            j = cj + dj
            if j < 0 or j >= ny:
                continue
            k = i * ny + j
            pos = np.searchsorted(keys, k)
            if pos >= nk or keys[pos] != k:
                continue
            for p in range(first[pos], first[pos] + count[pos]):
                dx = x - sxy[p, 0]
                dy = y - sxy[p, 1]
                d2 = dx * dx + dy * dy
                if d2 < best:
                    best = d2
    return best


@nb.njit(cache=True)
def cells_nearest(xy, width, lo0, lo1, ny, keys, first, count, sxy):
    """Distance from each of ``xy`` to the nearest point binned in its 3 x 3 cells (or inf)."""
    out = np.empty(len(xy))
    for q in range(len(xy)):
        d2 = _nearest_squared(xy[q, 0], xy[q, 1], width, lo0, lo1, ny, keys, first, count, sxy)
        out[q] = math.sqrt(d2)
    return out


@nb.njit(cache=True)
def capped_levels(xy, h, caps, boxes, rate, width, lo0, lo1, ny, kptr, keys, first, count, sxy):
    """Reference: ``_features.ThinFeatureCap.__call__`` over point-set levels (``h`` in place).

    Level ``l`` (smallest cap first) caps a point whose distance to the level's box is
    within ``(h - cap) / rate`` at ``cap + rate * d``, ``d`` the distance to its
    nearest point in the 3 x 3 cells about it (:func:`cells_nearest`; its cells are
    ``keys[kptr[l]:kptr[l + 1]]`` with ``first`` into ``sxy``).
    """
    for lev in range(caps.shape[0]):
        cap = caps[lev]
        x0, y0, x1, y1 = boxes[lev, 0], boxes[lev, 1], boxes[lev, 2], boxes[lev, 3]
        w = width[lev]
        a, b = kptr[lev], kptr[lev + 1]
        lev_keys, lev_first, lev_count = keys[a:b], first[a:b], count[a:b]
        for q in range(xy.shape[0]):
            x, y = xy[q, 0], xy[q, 1]
            dx = max(max(x0 - x, x - x1), 0.0)
            dy = max(max(y0 - y, y - y1), 0.0)
            if not rate * math.hypot(dx, dy) < h[q] - cap:
                continue
            best = _nearest_squared(
                x, y, w, lo0[lev], lo1[lev], ny[lev], lev_keys, lev_first, lev_count, sxy
            )
            v = cap + rate * math.sqrt(best)
            if v < h[q]:
                h[q] = v
