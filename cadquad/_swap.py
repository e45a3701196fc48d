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

from ._kernels import get_kernels
from ._split import FLAT_ANGLE_GUARD as _GUARD

__all__ = ["swap_edges", "ideal_valence", "side_hexagon"]


def side_hexagon(q, i, r):
    """The hexagon ``[b, c, d, a, e, f]`` of two quads across the side ``a -> b`` of ``q``.

    ``q = (.., a, b, ..)`` with ``a = q[i]``; ``r`` is the quad on the other side of
    the edge, which runs it ``b -> a`` in a consistently oriented mesh (``r`` turned
    to ``b, a, e, f``). Removing the edge leaves this hexagon; an edge swap joins
    one of its two other diagonals (``hexa[s]`` to ``hexa[s + 3]``, ``s`` 1 or 2).
    None where ``r`` runs the edge the same way (a fold) or the two quads share
    more than the edge (a swap would make a degenerate quad). Lists in, a list out.
    """
    a, b = q[i], q[(i + 1) % 4]
    j = r.index(b)
    r = r[j:] + r[:j]  # b, a, e, f
    if r[1] != a:
        return None
    hexa = [b, q[(i + 2) % 4], q[(i + 3) % 4], a, r[2], r[3]]
    return hexa if len(set(hexa)) == 6 else None


def ideal_valence(P, quads, fixed):
    """Ideal number of quads at each node: 4 inside, the boundary angle over π/2 on it."""
    n = len(P)
    ideal = np.full(n, 4, dtype=np.int64)
    # boundary angle = sum of the quad corner angles at a fixed node (only those
    # corners are measured: a large face has few)
    fixed = np.asarray(fixed, dtype=bool)
    q, c = np.nonzero(fixed[quads])
    v = quads[q, c]
    x = P[v]
    e1 = P[quads[q, (c + 1) % 4]] - x
    e2 = P[quads[q, (c + 3) % 4]] - x
    ang = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0], (e1 * e2).sum(-1))
    ang = np.where(ang < 0, ang + 2 * np.pi, ang)
    theta = np.bincount(v, weights=ang, minlength=n)
    bnd = np.round(theta / (np.pi / 2)).astype(np.int64)
    ideal[fixed] = np.maximum(bnd[fixed], 1)
    return ideal


def _quad_ok(xy, fix, q, cg):
    """Positive area and no flat, reflex or cusp corner at a fixed node.

    The scalar form of ``_lookahead._Topo.quad_ok`` (and of the kernel's
    ``_g_quad_ok``), so the compiled swap pass makes the same swaps.
    """
    area = 0.0
    for i in range(4):
        j = q[(i + 1) % 4]
        area += xy[q[i], 0] * xy[j, 1] - xy[j, 0] * xy[q[i], 1]
    if area <= 0:
        return False
    for i in range(4):
        if not fix[q[i]]:
            continue
        p, n = q[(i + 3) % 4], q[(i + 1) % 4]
        x0, y0 = xy[q[i], 0], xy[q[i], 1]
        ax, ay = xy[n, 0] - x0, xy[n, 1] - y0
        bx, by = xy[p, 0] - x0, xy[p, 1] - y0
        cross = ax * by - ay * bx
        dot = ax * bx + ay * by
        norm = (ax * ax + ay * ay) ** 0.5 * (bx * bx + by * by) ** 0.5
        if norm == 0:
            return False
        if cross <= 0 or dot > cg * norm or dot < -cg * norm:
            return False
    return True


def _swap_pass(quads, xy, fix, dev, e, owner, pairs, cand, cg):
    """One pass over the candidate edges, in order; swaps in place, returns whether any."""
    touched = np.zeros(len(quads), dtype=bool)
    changed = False
    for c in cand:
        h1, h2 = pairs[c]
        q1, q2 = owner[h1], owner[h2]
        if touched[q1] or touched[q2]:
            continue
        a, b = e[h1]
        r1 = quads[q1].tolist()
        r1 = r1[r1.index(a) :] + r1[: r1.index(a)]  # a, b, c, d
        if r1[1] != b:
            continue
        r2 = quads[q2].tolist()
        r2 = r2[r2.index(b) :] + r2[: r2.index(b)]  # b, a, e, f
        if r2[1] != a:
            continue
        hexa = [b, r1[2], r1[3], a, r2[2], r2[3]]
        if len(set(hexa)) < 6:
            continue
        base = [int(dev[v]) for v in hexa]
        before = sum(x * x for x in base)
        best = None
        for s in (1, 2):  # diagonals (hexa[s], hexa[s+3])
            d = list(base)
            d[0] -= 1  # b
            d[3] -= 1  # a
            d[s] += 1
            d[s + 3] += 1
            after = sum(x * x for x in d)
            if after < before and (best is None or after < best[0]):
                u = hexa[s:] + hexa[:s]  # u0 .. u5 with the new diagonal u0-u3
                qa = (u[0], u[1], u[2], u[3])
                qb = (u[3], u[4], u[5], u[0])
                if _quad_ok(xy, fix, qa, cg) and _quad_ok(xy, fix, qb, cg):
                    best = (after, qa, qb, s)
        if best is None:
            continue
        _, qa, qb, s = best
        quads[q1] = qa
        quads[q2] = qb
        touched[q1] = touched[q2] = True
        dev[hexa[0]] -= 1
        dev[hexa[3]] -= 1
        dev[hexa[s]] += 1
        dev[hexa[s + 3]] += 1
        changed = True
    return changed


def swap_edges(
    P, quads, fixed, max_passes: int = 8, guard: float = _GUARD, near=None, compiled=False
):
    """Swap interior edges while the valence deviation drops; returns new quads.

    ``near`` (a mask of nodes), if given, limits the swaps to edges with an
    end in it. ``compiled`` runs each pass in the numba kernel
    ``_kernels_nb.swap_pass``, a transcription of ``_swap_pass``.
    """
    quads = np.array(quads, dtype=np.int64, copy=True)
    ideal = ideal_valence(P, quads, fixed)
    xy = np.ascontiguousarray(np.asarray(P, dtype=np.float64)[:, :2])
    fix = np.asarray(fixed, dtype=bool)
    cg = float(np.cos(guard))
    kernels = get_kernels() if compiled else None
    run = kernels.swap_pass if kernels is not None else _swap_pass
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
        if not run(quads, xy, fix, dev, e, owner, pairs, cand, cg):
            break
    return quads
