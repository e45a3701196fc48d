"""numba transcription of ``_features._PointSet.distance_within`` (same operations)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True)
def cells_nearest(xy, width, lo0, lo1, ny, keys, first, count, sxy):
    """Distance from each of ``xy`` to the nearest point binned in its 3 x 3 cells (or inf)."""
    out = np.empty(len(xy))
    nk = len(keys)
    for q in range(len(xy)):
        x, y = xy[q, 0], xy[q, 1]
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
        out[q] = math.sqrt(best)
    return out
