"""Size caps where a face's boundary loops come closer than the element size (issue 14).

A hole whose boundary passes within a fraction of ``h`` of another loop of
its face (a small bore beside a large one, as on as_ANC101's face 49) leaves a
gap that the face mesher must bridge with the nodes the two loops' edges were
given, each by its own length: a bore of radius about ``h`` gets six segments,
their chords sag into the gap, and three boundary nodes round a gap far
narrower than ``h`` can only be joined by slivers (SJ 0.23 there, against the
0.6 its corners allow). No node motion inside the face mends it, since the
boundary nodes are shared with the neighbouring faces; more nodes on the
edges at the gap do (halving the size near those bores: face 49 0.234 ->
0.48).

So before the edges are counted, every face with holes is looked at: where a
sample of one loop lies within ``reach * h`` of another loop of the same
face, the size there is capped at ``clip(d, low * h, high * h)`` (``d`` the
gap), which the discretization turns into more nodes on every edge the cap
reaches (on all faces that share them, so the mesh stays conforming). A
loop near another over nearly all its length (an annulus narrower than
``h``, the rooms of as_house_walls inside their walls) bounds a strip, not a
gap, and is left alone: capping it refined b3d_tea_cup's two annular faces,
and by the grading every face around them, from 6,380 to 10,913 quads and
its worst SJ from 0.349 to 0.141.

numpy only: the loops are plain arrays of sample points in model space.
"""

from __future__ import annotations

import numpy as np

__all__ = ["proximity_caps"]

#: a gap narrower than REACH * h is capped at clip(gap, LOW * h, HIGH * h)
REACH = 1.0
LOW = 0.25
HIGH = 0.5
_SPACING = 0.25  # the samples are thinned to about this fraction of h apart
_STRIP = 0.9  # a loop near another over this share of its samples bounds a strip: no cap


def _thinned(X: np.ndarray, h: np.ndarray):
    """Every sample of a loop that starts a new stretch of ``_SPACING * h`` (and the rest)."""
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    cell = np.floor(arc / (_SPACING * max(float(h.min()), 1e-300)))
    keep = np.concatenate([[True], cell[1:] != cell[:-1]])
    return X[keep], h[keep]


def _nearest_other(points: np.ndarray, loop_of: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Distance from each sample to the nearest sample of another loop, where under ``reach``.

    Exact for every sample whose nearest other-loop sample is nearer than
    ``reach.max()``; for the others some distance at least that, or inf. The
    samples are binned in a uniform grid of that cell, so only samples in
    neighbouring cells are compared (near-linear, where all pairs were
    quadratic); each distance is the same ``norm`` of the same difference as
    between all pairs, so the caps are the same to the bit.
    """
    out = np.full(len(points), np.inf)
    # a hair over the largest reach: a pair nearer than it is in neighbouring cells
    # even where the floor of a coordinate rounds
    cell = float(reach.max()) * (1 + 1e-9)
    if not len(points) or not cell > 0:
        return out
    key = np.floor((points - points.min(0)) / cell).astype(np.int64) + 1  # >= 1: room for -1
    dims = key.max(0) + 2
    cid = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
    order = np.argsort(cid, kind="stable")
    sorted_cid = cid[order]
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                nid = cid + (dx * dims[1] + dy) * dims[2] + dz
                lo = np.searchsorted(sorted_cid, nid, side="left")
                cnt = np.searchsorted(sorted_cid, nid, side="right") - lo
                if not cnt.any():
                    continue
                i = np.repeat(np.arange(len(points)), cnt)
                # j runs over each sample's neighbour cell: lo[i] + 0, 1, ..., cnt[i] - 1
                start = np.repeat(np.cumsum(cnt) - cnt, cnt)
                j = order[np.repeat(lo, cnt) + np.arange(len(i)) - start]
                other = loop_of[i] != loop_of[j]
                i, j = i[other], j[other]
                np.minimum.at(out, i, np.linalg.norm(points[i] - points[j], axis=1))
    return out


def proximity_caps(loops, sizes, reach: float = REACH, low: float = LOW, high: float = HIGH):
    """Cap points and values where the loops of one face come within ``reach * h``.

    Parameters
    ----------
    loops : list of (K_i, 3) arrays
        Sample points along each boundary loop of one face (model space), dense
        enough to see the gaps (the edges' arc-length samples).
    sizes : list of (K_i,) arrays
        The element size at those samples.

    Returns
    -------
    points : (M, 3) float64
        The samples of each loop (thinned to about ``h / 4`` apart) that lie
        within ``reach * h`` of another loop.
    values : (M,) float64
        The size there, ``clip(gap, low * h, high * h)``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    >>> ring = lambda r, c: np.column_stack([c + r * np.cos(t), r * np.sin(t), 0 * t])
    >>> pts, vals = proximity_caps([ring(10, 0), ring(1, 8.5)], [np.ones(64), np.ones(64)])
    >>> bool(len(pts)) and bool((vals <= 0.5).all())
    True
    """
    if len(loops) < 2:
        return np.zeros((0, 3)), np.zeros(0)
    thin = [
        _thinned(np.asarray(x, dtype=np.float64).reshape(-1, 3), np.asarray(s, float).ravel())
        for x, s in zip(loops, sizes)
    ]
    P = np.concatenate([x for x, _ in thin])
    h = np.concatenate([s for _, s in thin])
    loop_of = np.repeat(np.arange(len(thin)), [len(x) for x, _ in thin])
    d = _nearest_other(P, loop_of, reach * h)
    near = d < reach * h
    # a loop near another along (nearly) all its length bounds a strip (an annulus, a
    # wall between rooms), not a gap: capping it refines the whole strip, and its
    # neighbours by the grading, for nothing a one-row strip needs
    share = np.bincount(loop_of, weights=near, minlength=len(thin)) / np.bincount(loop_of)
    near &= share[loop_of] < _STRIP
    return P[near], np.clip(d[near], low * h[near], high * h[near])
