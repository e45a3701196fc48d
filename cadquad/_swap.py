"""Edge swaps that make the mesh more regular (beyond the paper's make-up, §4.2).

Two quads sharing an interior edge form a hexagon; the shared edge is one of
its three diagonals. Swapping it for another diagonal moves one quad from
each end of the edge to the two nodes of the new diagonal. A swap is made
when it lowers the sum of squared valence deviations of the six nodes from
their ideal valence (4 inside; ``round(θ / (π/2))``, at least 1, on the
boundary, where ``θ`` is the boundary angle), as in Kinney's quad clean-up;
it is refused when a new quad would have a flat, reflex or cusp corner at a
fixed node or a non-positive area. Boundary nodes stay where they are; only
the connectivity around them changes.
"""

from __future__ import annotations

import numpy as np

from ._split import FLAT_ANGLE_GUARD as _GUARD

__all__ = ["swap_edges", "ideal_valence"]


def ideal_valence(P, quads, fixed):
    """Ideal number of quads at each node: 4 inside, the boundary angle over π/2 on it."""
    n = len(P)
    ideal = np.full(n, 4, dtype=np.int64)
    # boundary angle = sum of the quad corner angles at a fixed node
    Q = P[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    ang = np.arctan2(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0], (e1 * e2).sum(-1))
    ang = np.where(ang < 0, ang + 2 * np.pi, ang)
    theta = np.bincount(quads.ravel(), weights=ang.ravel(), minlength=n)
    bnd = np.round(theta / (np.pi / 2)).astype(np.int64)
    ideal[fixed] = np.maximum(bnd[fixed], 1)
    return ideal


def _quad_ok(P, q, fixed, guard):
    X = P[q]
    x, y = X[:, 0], X[:, 1]
    area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    if area <= 0:
        return False
    e1 = np.roll(X, -1, axis=0) - X
    e2 = np.roll(X, 1, axis=0) - X
    ang = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0], (e1 * e2).sum(1))
    ang = np.where(ang < 0, ang + 2 * np.pi, ang)
    bad = (ang > np.pi - guard) | (ang < guard)
    return not (bad & fixed[q]).any()


def swap_edges(P, quads, fixed, max_passes: int = 8, guard: float = _GUARD, near=None):
    """Swap interior edges while the valence deviation drops; returns new quads.

    ``near`` (a mask of nodes), if given, limits the swaps to edges with an
    end in it.
    """
    quads = np.array(quads, dtype=np.int64, copy=True)
    ideal = ideal_valence(P, quads, fixed)
    for _ in range(max_passes):
        val = np.bincount(quads.ravel(), minlength=len(P))
        dev = val - ideal
        e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
        owner = np.tile(np.arange(len(quads)), 4)
        key = np.sort(e, axis=1)
        order = np.lexsort((key[:, 1], key[:, 0]))
        ks = key[order]
        same = (ks[1:] == ks[:-1]).all(1)
        first = np.flatnonzero(same)
        pairs = np.column_stack([order[first], order[first + 1]])  # two half-edges
        ea = e[pairs[:, 0]]
        # only edges with an over-full end can gain
        over = (dev[ea[:, 0]] > 0) | (dev[ea[:, 1]] > 0)
        if near is not None:
            over &= near[ea[:, 0]] | near[ea[:, 1]]
        cand = np.flatnonzero(over)
        if not len(cand):
            break
        touched = np.zeros(len(quads), dtype=bool)
        changed = False
        for c in cand:
            h1, h2 = pairs[c]
            q1, q2 = owner[h1], owner[h2]
            if touched[q1] or touched[q2]:
                continue
            a, b = e[h1]
            r1 = quads[q1]
            r1 = np.roll(r1, -int(np.flatnonzero(r1 == a)[0]))  # a, b, c, d
            if r1[1] != b:
                continue
            r2 = quads[q2]
            r2 = np.roll(r2, -int(np.flatnonzero(r2 == b)[0]))  # b, a, e, f
            if r2[1] != a:
                continue
            hexa = np.array([b, r1[2], r1[3], a, r2[2], r2[3]])
            if len(set(hexa.tolist())) < 6:
                continue
            base = dev[hexa]
            before = float((base**2).sum())
            best = None
            for s in (1, 2):  # diagonals (hexa[s], hexa[s+3])
                d = base.copy()
                d[0] -= 1  # b
                d[3] -= 1  # a
                d[s] += 1
                d[s + 3] += 1
                after = float((d**2).sum())
                if after < before - 1e-9 and (best is None or after < best[0]):
                    u = np.roll(hexa, -s)  # u0 .. u5 with the new diagonal u0-u3
                    qa = u[[0, 1, 2, 3]]
                    qb = u[[3, 4, 5, 0]]
                    if _quad_ok(P, qa, fixed, guard) and _quad_ok(P, qb, fixed, guard):
                        best = (after, qa, qb, s)
            if best is None:
                continue
            _, qa, qb, s = best
            quads[q1] = qa
            quads[q2] = qb
            touched[q1] = touched[q2] = True
            dev[[hexa[0], hexa[3]]] -= 1
            dev[[hexa[s], hexa[s + 3]]] += 1
            changed = True
        if not changed:
            break
    return quads
