"""The element-count guard of planar input: ``∫ dA / h²`` by adaptive cells.

:func:`cadquad.mesh` checks ``max_elements`` against this before any work.
A 48 × 48 grid of cells over each polygon is refined (up to ten times)
wherever the size at the cell centre, or at a polygon vertex inside the
cell, is below half the cell: a size that is tiny only near one corner is
found as surely as a uniformly tiny one.

Every level's cell centres lie on one lattice (``origin + s (i + ½)``), so
the cells that hold a vertex are found by the vertex's lattice index (and
its neighbours, then the exact test ``max |c - v| <= s / 2``) instead of
comparing every cell with every vertex: a polygon with a few thousand
vertices (a gear, circular holes) took 10-25 s of CPU for the estimate that
way, now milliseconds, with the same cells. A vertex counts for every cell
that holds it, ties on a cell's side included (before, the smallest size
was looked up in one cell per vertex, by ``floor``, which missed a vertex
on the box's top or right side: a size tiny only at such a corner was not
seen).
"""

from __future__ import annotations

import numpy as np
import shapely

__all__ = ["estimate_elements"]

#: cells of the first level along the longer side of the box
_GRID = 48
#: a cell holds the vertices within this times its side of its centre (a vertex on a
#: side, such as a corner of the bounding box, belongs to the cell despite rounding)
_HALF = 0.5 * (1.0 + 1e-9)


class _Cells:
    """Cell centres of one level, found by lattice index (``s`` the cell's side)."""

    def __init__(self, centres: np.ndarray, s: float):
        self.centres, self.s = centres, s
        self.origin = centres.min(0) - s / 2
        ij = np.floor((centres - self.origin) / s).astype(np.int64)
        self.width = int(ij[:, 1].max()) + 4 if len(ij) else 4
        key = (ij[:, 0] + 1) * self.width + (ij[:, 1] + 1)
        self.order = np.argsort(key, kind="stable")
        self.keys = key[self.order]

    def lookup(self, ij: np.ndarray) -> np.ndarray:
        """Index of the centre in lattice cell ``ij`` (``(K, 2)``), -1 where there is none."""
        ok = (ij[:, 0] >= -1) & (ij[:, 1] >= -1) & (ij[:, 1] < self.width - 2)
        key = (ij[:, 0] + 1) * self.width + (ij[:, 1] + 1)
        pos = np.minimum(np.searchsorted(self.keys, key, side="right") - 1, len(self.keys) - 1)
        # a repeated key (there is none on a lattice) resolves to the last centre, as a dict
        hit = ok & (pos >= 0) & (self.keys[np.maximum(pos, 0)] == key)
        return np.where(hit, self.order[np.maximum(pos, 0)], -1)

    def pairs(self, verts: np.ndarray):
        """``(cell, vertex)`` index pairs where the cell holds the vertex (|c - v| <= s / 2)."""
        cells, which = [], []
        if not len(self.centres) or not len(verts):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        base = np.floor((verts - self.origin) / self.s).astype(np.int64)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                idx = self.lookup(base + [dx, dy])
                have = np.flatnonzero(idx >= 0)
                close = np.abs(self.centres[idx[have]] - verts[have]).max(1) <= _HALF * self.s
                cells.append(idx[have[close]])
                which.append(have[close])
        return np.concatenate(cells), np.concatenate(which)


def estimate_elements(polygons, size, budget: int = 60_000) -> float:
    """∫ dA / h² over the polygons, by adaptive cells (the element-count guard).

    At most ``budget`` size evaluations per polygon (see the module docstring).
    """
    total = 0.0
    for poly in polygons:
        if size.constant is not None:
            total += poly.area / size.constant**2
            continue
        x0, y0, x1, y1 = poly.bounds
        verts = np.concatenate(
            [np.asarray(r.coords)[:-1] for r in (poly.exterior, *poly.interiors)]
        )
        hv = size(verts)
        s = max(x1 - x0, y1 - y0) / _GRID
        t = np.arange(_GRID) + 0.5
        gx, gy = np.meshgrid(x0 + s * t, y0 + s * t)
        centres = np.column_stack([gx.ravel(), gy.ravel()])
        used = len(verts)
        est = 0.0
        for depth in range(11):
            # the size is evaluated inside the domain only (a user's field may be
            # undefined in a hole); cells centred outside count for nothing
            inside = shapely.contains_xy(poly, centres[:, 0], centres[:, 1])
            held = np.zeros(len(centres), dtype=bool)
            held[_Cells(centres, s).pairs(verts)[0]] = True
            centres = centres[inside | held]
            if not len(centres):
                break
            h = size(centres)
            used += len(centres)
            # the smallest size the cell is known to contain: its centre or a vertex in it
            hmin = h.copy()
            cell, vert = _Cells(centres, s).pairs(verts)
            np.minimum.at(hmin, cell, hv[vert])
            refine = hmin < 0.5 * s
            if depth == 10 or used + 4 * refine.sum() > budget:
                refine[:] = False
            keep = ~refine
            inside = shapely.contains_xy(poly, centres[keep, 0], centres[keep, 1])
            est += float(np.sum(inside * s * s / h[keep] ** 2))
            if not refine.any():
                break
            c = centres[refine]
            q = s / 4
            centres = np.concatenate([c + [-q, -q], c + [q, -q], c + [-q, q], c + [q, q]])
            s = s / 2
        total += est
    return total
