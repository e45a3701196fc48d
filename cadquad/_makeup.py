"""Make-up: topological clean-up after splitting (§4.2).

Two operations, as in the paper (after Blacker & Stephenson, Zhu et al., Lee &
Lo), and never on a boundary node:

* **node elimination** — an interior node shared by only two quads is
  removed and the two quads become one. Such a node can never be smoothed
  into a valid position (one of its two angles is at least π), so this also
  removes a source of invalid elements;
* **element elimination** — a quad whose two opposite interior nodes are
  each shared by three quads is collapsed along that diagonal: the two nodes
  merge at their midpoint into one regular (valence-4) node. It is done only
  when the two other nodes are interior and keep at least three quads.

Passes repeat until nothing changes (at most ``max_passes``). Beyond the
paper, they alternate with valence-driven edge swaps (``_swap``) and the
two-move clean-up (``_lookahead``); once those are done, the dislocation
glide (``_glide``) runs once, and elimination and swaps run again around
the quads it changed. Last, on request, the boundary trade
(``_lookahead.boundary_trade``) moves 5s onto a steeply graded boundary.
"""

from __future__ import annotations

import numpy as np

from ._glide import glide_cleanup
from ._lookahead import boundary_trade, lookahead_cleanup
from ._repair import pillow
from ._split import FLAT_ANGLE_GUARD as _GUARD
from ._swap import swap_edges

__all__ = ["make_up"]


def _valence(quads, n):
    return np.bincount(quads.ravel(), minlength=n)


def _bad_fixed_corners(P, quads, fixed, guard=_GUARD) -> np.ndarray:
    """(M,) True where a quad has a flat or reflex corner at a fixed node.

    Only those are worth pillowing: the new edge splits the angle. A sharp
    corner (a cusp of the geometry) would only be split further.
    """
    Q = P[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    ang = np.arctan2(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0], (e1 * e2).sum(-1))
    ang = np.where(ang < 0, ang + 2 * np.pi, ang)
    return ((ang > np.pi - guard) & fixed[quads]).any(1)


def _eliminate_nodes(P, quads, fixed, n) -> tuple[np.ndarray, bool]:
    val = _valence(quads, n)
    cand = np.flatnonzero((val == 2) & ~fixed)
    if not len(cand):
        return quads, False
    alive = np.ones(len(quads), dtype=bool)
    flat = quads.ravel()
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], cand)
    changed = False
    new_quads = []
    touched = np.zeros(len(quads), dtype=bool)
    for v, st in zip(cand, starts):
        q1, q2 = order[st] // 4, order[st + 1] // 4
        if touched[q1] or touched[q2] or q1 == q2:
            continue
        a1 = quads[q1]
        a2 = quads[q2]
        r1 = np.roll(a1, -int(np.flatnonzero(a1 == v)[0]))  # v, a, b, c
        r2 = np.roll(a2, -int(np.flatnonzero(a2 == v)[0]))  # v, c, d, a
        if not (r1[3] == r2[1] and r1[1] == r2[3]):
            continue  # not the two-quads-sharing-two-edges pattern
        merged = np.array([r1[1], r1[2], r1[3], r2[2]])
        if len(set(merged.tolist())) < 4:
            continue
        touched[q1] = touched[q2] = True
        alive[q1] = alive[q2] = False
        new_quads.append(merged)
        changed = True
    if not changed:
        return quads, False
    return np.vstack([quads[alive], np.array(new_quads)]), True


def _eliminate_elements(P, quads, fixed, n) -> tuple[np.ndarray, np.ndarray, bool]:
    val = _valence(quads, n)
    Q = quads
    free3 = (val[Q] == 3) & ~fixed[Q]
    pair02 = free3[:, 0] & free3[:, 2]
    pair13 = free3[:, 1] & free3[:, 3]
    cand = np.flatnonzero(pair02 | pair13)
    if not len(cand):
        return P, quads, False
    touched_nodes = np.zeros(n, dtype=bool)
    remove = np.zeros(len(Q), dtype=bool)
    remap = np.arange(n)
    P = P.copy()
    changed = False
    for q in cand:
        a, b, c, d = Q[q] if pair02[q] else np.roll(Q[q], -1)
        if touched_nodes[[a, b, c, d]].any():
            continue
        if fixed[b] or fixed[d] or val[b] < 4 or val[d] < 4:
            continue
        P[a] = 0.5 * (P[a] + P[c])
        remap[c] = a
        remove[q] = True
        touched_nodes[[a, b, c, d]] = True
        changed = True
    if not changed:
        return P, quads, False
    Q = remap[Q[~remove]]
    # a quad may not hold the merged node twice (only the collapsed one did)
    ok = np.array([len(set(r)) == 4 for r in Q.tolist()])
    return P, Q[ok], True


def make_up(
    P,
    quads,
    h,
    fixed,
    max_passes: int = 20,
    swaps: bool = True,
    guard: float = _GUARD,
    lookahead: bool = True,
    glide: bool = True,
    compiled: bool = False,
    trade: bool = False,
):
    """Apply node and element elimination until nothing changes.

    A quad left by node elimination with a flat or reflex corner at a fixed
    node (which no smoothing can repair) is pillowed (see ``_repair``). Then,
    with ``trade``, the boundary trade of ``_lookahead.boundary_trade``.
    Returns new ``P, quads, h, fixed`` with unused nodes dropped; the fixed
    (boundary) nodes keep their indices, which come first.
    """
    P = np.asarray(P, dtype=np.float64)
    quads = np.asarray(quads, dtype=np.int64)
    h = np.asarray(h, dtype=np.float64)
    # swaps can bring two valence-3 nodes opposite in a quad, which element
    # elimination then collapses, so the three operations alternate; the
    # glide runs once they are done; then elimination and swaps run again
    # around the quads it changed (the look-ahead there finds nothing more on
    # the benchmark faces, and costs a quarter of the make-up on the gear)
    near = None
    for rnd in range(2):
        for _ in range(max_passes):
            changed = False
            for _ in range(max_passes):
                n = len(P)
                quads, c1 = _eliminate_nodes(P, quads, fixed, n)
                P, quads, c2 = _eliminate_elements(P, quads, fixed, n)
                if not (c1 or c2):
                    break
                changed = True
            if not swaps:
                break
            before = quads
            quads = swap_edges(P, quads, fixed, guard=guard, near=near, compiled=compiled)
            if lookahead and near is None:
                P, quads = lookahead_cleanup(P, quads, fixed, guard=guard, compiled=compiled)
            if not changed and np.array_equal(before, quads):
                break
        if rnd or not (swaps and glide):
            break
        before = quads
        quads = glide_cleanup(P, quads, fixed, guard=guard, compiled=compiled)
        moved = (quads != before).any(1)
        if not moved.any():
            break
        near = np.zeros(len(P), dtype=bool)
        near[quads[moved].ravel()] = True
        near[before[moved].ravel()] = True
    bad = np.flatnonzero(_bad_fixed_corners(P, quads, fixed, guard))
    if len(bad):
        P, quads, h, fixed = pillow(P, quads, h, fixed, bad)
    if trade and swaps and lookahead:
        P, quads = boundary_trade(P, quads, fixed, h, guard=guard, compiled=compiled)
    n = len(P)
    used = np.zeros(n, dtype=bool)
    used[quads.ravel()] = True
    used |= fixed
    newid = np.cumsum(used) - 1
    return P[used], newid[quads], h[used], fixed[used]
