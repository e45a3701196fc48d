"""The worst element as good as the face's corners allow (beyond the paper).

The pipeline's smoother minimises a *mean* distortion; a face can come out
of it valid and well shaped on average with one quad far below what its
boundary allows. This pass runs after it, on one face, and only where a quad
is under the face's bound ``min(0.6, 0.9 sin θ_min)`` (:func:`face_bound`, the
bound the mapped meshes of ``_mapped`` are held to); a face already at the
bound costs one look at its corners. For each quad under the bound it names
the cause and repairs it locally:

* **a flat corner at a boundary node** — a fixed node held by one quad only,
  its angle so open that ``sin θ`` is under the bound (a coarse arc, a short
  segment against ``h`` beside a corner). No node motion can split the
  angle; the quad is *pillowed* (``_repair``), which gives the node a second
  quad;
* **a bad shape only** — every other case (a 3-5 pair against a wall, a size
  jump, a squeezed quad between two close boundary nodes): the free nodes
  around it move to *maximise the minimum* scaled Jacobian of their quads
  (min-max smoothing: each node a pattern search of its own star, in a
  Gauss-Seidel sweep), instead of the smoother's average.

Each repair is kept only if it raises the worst corner of the quads it
touched; boundary nodes never move (faces that share a CAD edge share its
nodes).
"""

from __future__ import annotations

import numpy as np

from ._geom2d import corner_jacobians
from ._repair import pillow
from ._swap import swap_edges

__all__ = ["face_bound", "improve_worst"]

#: min-max smoothing: sweeps over the nodes near bad quads, and the pattern search's
#: directions and step halvings (first step a quarter of the node's mean edge)
_SWEEPS = 12
_DIRS = 8
_HALVINGS = 6
#: a node moves only for at least this gain of its star's worst corner
_GAIN = 1e-4
#: temperature of the soft minimum over a star's corners
_TAU = 0.02


def face_bound(loops) -> float:
    """``min(0.6, 0.9 sin θ_min)`` over the corners of the face's boundary loops.

    ``θ_min`` is the sharpest angle on the domain's side at any loop node;
    corners past 90° count as 90°, since a quad corner there can always be
    split into two that are not sharper.
    """
    theta = np.pi / 2
    for X in loops:
        X = np.asarray(X, dtype=np.float64)
        nxt = np.roll(X, -1, axis=0) - X
        prv = np.roll(X, 1, axis=0) - X
        ang = np.arctan2(nxt[:, 0] * prv[:, 1] - nxt[:, 1] * prv[:, 0], (nxt * prv).sum(1))
        ang = np.where(ang < 0, ang + 2 * np.pi, ang)
        theta = min(theta, float(ang.min()))
    return float(min(0.6, 0.9 * np.sin(theta)))


def _stars(quads, n):
    """CSR of the quads around each node: ``ptr (n+1,)``, ``qid``."""
    flat = quads.ravel()
    order = np.argsort(flat, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n), out=ptr[1:])
    return ptr, order // 4


def _star_min(P, Q):
    """Worst corner of the quads ``Q`` (K, 4) at points ``P``, or of a (C, N, 2) stack."""
    if P.ndim == 2:
        return float(_star_min(P[None], Q)[0])
    X = P[:, Q]  # (C, K, 4, 2)
    e1 = np.roll(X, -1, axis=2) - X
    e2 = np.roll(X, 1, axis=2) - X
    cr = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    nn = np.hypot(e1[..., 0], e1[..., 1]) * np.hypot(e2[..., 0], e2[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        sj = np.where(nn > 0, cr / nn, -1.0).reshape(len(P), -1)
    # a soft minimum (log-sum-exp at temperature _TAU): smooth where two corners
    # tie for the worst, so moving one node at a time does not stall there
    m = sj.min(1)
    return m - _TAU * np.log(np.exp(-(sj - m[:, None]) / _TAU).sum(1))


def _minmax_node(P, v, star):
    """Move free node ``v`` to maximise the worst corner of its ``star`` quads (in place)."""
    nodes, inv = np.unique(star, return_inverse=True)
    Q = inv.reshape(star.shape)
    loc = P[nodes].copy()
    iv = int(np.searchsorted(nodes, v))
    best = _star_min(loc, Q)
    step = 0.25 * np.mean(np.linalg.norm(loc - loc[iv], axis=1)[np.arange(len(nodes)) != iv])
    ang = 2 * np.pi * np.arange(_DIRS) / _DIRS
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    moved = False
    for _ in range(_HALVINGS):
        while True:
            trial = np.repeat(loc[None], _DIRS, axis=0)
            trial[:, iv] = loc[iv] + step * dirs
            val = _star_min(trial, Q)
            k = int(np.argmax(val))
            if val[k] <= best + _GAIN:
                break
            best, loc[iv], moved = float(val[k]), trial[k, iv], True
        step *= 0.5
    if moved:
        P[v] = loc[iv]
    return moved


def _minmax_smooth(P, quads, fixed, bad):
    """Min-max smoothing of the free nodes of quads ``bad`` and of their neighbours."""
    n = len(P)
    ptr, qid = _stars(quads, n)
    near = np.unique(quads[bad])
    ring = np.unique(np.concatenate([qid[ptr[v] : ptr[v + 1]] for v in near]))
    nodes = np.unique(quads[ring])
    nodes = nodes[~fixed[nodes]]
    P = P.copy()
    for _ in range(_SWEEPS):
        moved = False
        for v in nodes:
            star = quads[qid[ptr[v] : ptr[v + 1]]]
            moved |= _minmax_node(P, int(v), star)
        if not moved:
            break
    return P


def _flat_fixed_corners(P, quads, fixed, sj, bound):
    """Quads with an obtuse corner under ``bound`` at a fixed node (no motion splits it)."""
    Q = P[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    obtuse = (e1 * e2).sum(-1) < 0
    return np.flatnonzero((fixed[quads] & obtuse & (sj < bound)).any(1))


def _polished(P, quads, fixed, bound):
    """Min-max smoothing around the quads under ``bound``; returns ``P`` and the worst corner."""
    bad = np.flatnonzero(corner_jacobians(P, quads).min(1) < bound)
    if len(bad):
        P = _minmax_smooth(P, quads, fixed, bad)
    return P, float(corner_jacobians(P, quads).min())


def _swapped(P, quads, fixed, bound):
    """Valence swaps (``_swap``) on the edges at the nodes of the quads under ``bound``."""
    bad = corner_jacobians(P, quads).min(1) < bound
    near = np.zeros(len(P), dtype=bool)
    near[quads[bad].ravel()] = True
    return swap_edges(P, quads, fixed, near=near)


def improve_worst(P, quads, h, n_fixed, bound, sj=None):
    """Raise the quads under ``bound`` (see the module docstring); return ``P, quads, h``.

    ``P[:n_fixed]`` are the fixed boundary nodes; ``sj`` the corner scaled
    Jacobians of ``quads`` if already known. New nodes (pillows) get the size
    of the quad they come from; the caller re-evaluates the field if it moved
    nodes. Returns the inputs themselves when no quad is under the bound.
    """
    if sj is None:
        sj = corner_jacobians(P, quads)
    if sj.min() >= bound:
        return P, quads, h
    fixed = np.zeros(len(P), dtype=bool)
    fixed[:n_fixed] = True
    # candidates: the mesh as it is, with swaps near its bad quads, and with
    # its lone flat boundary corners pillowed (then swaps); each min-max
    # smoothed, the one with the best worst corner kept (ties: the plainer)
    cands = [(P, quads, h, fixed)]
    Q2 = _swapped(P, quads, fixed, bound)
    if not np.array_equal(Q2, quads):
        cands.append((P, Q2, h, fixed))
    flat = _flat_fixed_corners(P, quads, fixed, sj, bound)
    if len(flat):
        P3, Q3, h3, f3 = pillow(P, quads, h, fixed, flat)
        cands.append((P3, _swapped(P3, Q3, f3, bound), h3, f3))
    best = None
    for Pc, Qc, hc, fc in cands:
        Pc, worst = _polished(Pc, Qc, fc, bound)
        if best is None or worst > best[0] + _GAIN:
            best = (worst, Pc, Qc, hc)
        if worst >= bound:
            break
    return best[1], best[2], best[3]
