"""Beam search over edge swaps under the regularity count (beyond the paper, issue 16).

The regularity anneal (``_lookahead.count_anneal``) samples swaps at random and
keeps the cheapest mesh it meets. On the 1 × 0.3 strip it stops at 9-10
irregular interior nodes of 58: what is left is a 5 that must travel several
elements to the boundary (a boundary node in three quads), through meshes that
each cost more than where it started, and a random walk seldom takes such a
path to its end. A beam search does: from the mesh, every swap is tried, the
``width`` cheapest meshes (never one seen before) are kept and each expanded
again, ``depth`` times, climbing at most ``climb`` above the start; every mesh
met that costs less than the start, or has fewer irregular interior nodes, is
returned. The cost, the swaps and their guards are ``count_anneal``'s: an
irregular interior node 1, a flat boundary node in three quads where ``cheap``
1/4, any other boundary node its squared deviation from ``round(θ / 90°)``; no
interior node in fewer than three quads or more than six, no flat, reflex or
cusp corner at a fixed node (judged on ``P``). Topology only; the caller
smooths and judges the meshes. Deterministic: the meshes are ranked by cost,
then by irregular interior nodes, ties in the order the swaps are met (quads in
order, their sides in order).

A mesh is known by the XOR of one seeded 62-bit key per quad (its sorted
nodes), updated in O(1) per swap, so a child is built only if it is kept.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ._split import FLAT_ANGLE_GUARD as _GUARD
from ._swap import ideal_valence, side_hexagon

__all__ = ["count_beam"]


class _Rules:
    """The cost and the guards of one face (``count_anneal``'s, on plain lists)."""

    def __init__(self, P, quads, fixed, cheap, guard):
        self.ideal = ideal_valence(P, quads, fixed).tolist()
        self.fx = np.asarray(fixed, dtype=bool).tolist()
        self.ch = np.asarray(cheap, dtype=bool).tolist()
        self.xy = np.asarray(P)[:, :2].tolist()
        self.cg = math.cos(guard)
        self.keys: dict = {}
        self.draw = np.random.default_rng(0)

    def cost(self, v, n):
        """The cost of node ``v`` in ``n`` quads."""
        x = n - self.ideal[v]
        if self.fx[v]:
            return 0.25 if (x == 1 and self.ch[v]) else float(x * x)
        return 1.0 if x else 0.0

    def step(self, v, n, dn):
        """The cost change of node ``v`` from ``n`` to ``n + dn`` quads."""
        return self.cost(v, n + dn) - self.cost(v, n)

    def corners_ok(self, q):
        """No flat, reflex or cusp corner of quad ``q`` at a fixed node."""
        for i in range(4):
            if not self.fx[q[i]]:
                continue
            (xp, yp), (x0, y0), (xn, yn) = self.xy[q[i - 1]], self.xy[q[i]], self.xy[q[(i + 1) % 4]]
            ax, ay, bx, by = xn - x0, yn - y0, xp - x0, yp - y0
            cross = ax * by - ay * bx
            dot = ax * bx + ay * by
            norm = math.hypot(ax, ay) * math.hypot(bx, by)
            if norm == 0 or cross <= 0 or dot > self.cg * norm or dot < -self.cg * norm:
                return False
        return True

    def key(self, q):
        """The seeded key of quad ``q`` (by its sorted nodes)."""
        s = tuple(sorted(q))
        k = self.keys.get(s)
        if k is None:
            k = self.keys[s] = int(self.draw.integers(0, 2**62))
        return k


def _swaps(r: _Rules, Q, val, down, up):
    """Every allowed swap of mesh ``Q``: ``(Δcost, k, k2, qa, qb, (a, b, c, d))``.

    The edge ``a-b`` shared by quads ``k`` and ``k2`` is turned one way or the
    other in their hexagon; ``a``, ``b`` lose a quad, ``c``, ``d`` gain one.
    ``down``, ``up``: each node's cost change for one quad less or more.
    """
    em: dict = {}
    for k, q in enumerate(Q):
        for i in range(4):
            a, b = q[i], q[(i + 1) % 4]
            em.setdefault((a, b) if a < b else (b, a), []).append((k, i))
    fx = r.fx
    # a swap some node gains by has that node in one of its two quads
    bad = {v for v, (x, y) in enumerate(zip(down, up)) if x < 0 or y < 0}
    edges = {}
    for q in Q:
        if bad.intersection(q):
            for i in range(4):
                a, b = q[i], q[(i + 1) % 4]
                edges[(a, b) if a < b else (b, a)] = None
    for e in edges:
        ks = em[e]
        if len(ks) != 2:
            continue
        (k, i), (k2, _) = ks
        q = Q[k]
        a, b = q[i], q[(i + 1) % 4]
        hexa = side_hexagon(q, i, Q[k2])
        if hexa is None:
            continue
        if (not fx[a] and val[a] <= 3) or (not fx[b] and val[b] <= 3) or min(val[a], val[b]) <= 1:
            continue
        lose = down[a] + down[b]
        for s in (1, 2):
            c, d = hexa[s], hexa[s + 3]
            if (not fx[c] and val[c] >= 6) or (not fx[d] and val[d] >= 6):
                continue
            if min(down[a], down[b], up[c], up[d]) > 0:
                continue  # no node gains: only defects made where there were none
            yield lose + up[c] + up[d], k, k2, hexa, s


def count_beam(
    P,
    quads,
    fixed,
    cheap,
    *,
    depth: int = 8,
    width: int = 50,
    climb: float = 4.0,
    guard=_GUARD,
    kernels=None,
):
    """The meshes a beam search over swaps finds cheaper, or with fewer irregular interior nodes.

    Returns a list of ``(cost, irregular interior nodes, quads)``, in the order
    met, and the start's ``(cost, irregular interior nodes)`` (module docstring).
    ``kernels``: the compiled kernels (``_kernels.get_kernels()``), whose
    ``count_beam`` searches the same meshes in the same order.
    """
    r = _Rules(P, quads, fixed, cheap, guard)
    Q0 = [list(q) for q in np.asarray(quads, dtype=np.int64).tolist()]
    val0 = np.bincount(np.asarray(quads).ravel(), minlength=len(P)).tolist()
    fx = r.fx
    c0 = sum(r.cost(v, n) for v, n in enumerate(val0) if n)
    inner0 = sum(1 for v, n in enumerate(val0) if n and not fx[v] and n != 4)
    most = max(val0) + depth + 2  # no node gains more than one quad a step
    tab = [[r.cost(v, n) for n in range(most + 1)] for v in range(len(val0))]  # cost by quads
    s = np.sort(np.asarray(quads), axis=1)
    if kernels is not None and not (s[:, 1:] == s[:, :-1]).any():  # repeated nodes: the reference
        fc, fi, fq = kernels.count_beam(
            np.ascontiguousarray(quads, dtype=np.int64), np.asarray(val0, dtype=np.int64),
            np.asarray(tab, dtype=np.float64), np.ascontiguousarray(fixed, dtype=bool),
            np.ascontiguousarray(np.asarray(P, dtype=np.float64)[:, :2]), float(r.cg),
            float(c0), int(inner0), int(depth), int(width), float(climb),
            sys.version_info >= (3, 12),  # math.hypot's algorithm, which the kernel follows
        )  # fmt: skip
        return [(float(c), int(i), q) for c, i, q in zip(fc, fi, fq)], (c0, inner0)
    h0 = 0
    for q in Q0:
        h0 ^= r.key(q)
    beam = [(c0, inner0, Q0, val0, h0)]
    seen, found = {h0}, []
    for _ in range(depth):
        kids = []
        for at, (c, inner, Q, val, h) in enumerate(beam):
            down = [t[n - 1] - t[n] for t, n in zip(tab, val)]
            up = [t[n + 1] - t[n] for t, n in zip(tab, val)]
            for delta, k, k2, hexa, s in _swaps(r, Q, val, down, up):
                if c + delta > c0 + climb:
                    continue
                u = hexa[s:] + hexa[:s]
                qa, qb = [u[0], u[1], u[2], u[3]], [u[3], u[4], u[5], u[0]]
                hn = h ^ r.key(Q[k]) ^ r.key(Q[k2]) ^ r.key(qa) ^ r.key(qb)
                if hn in seen or not (r.corners_ok(qa) and r.corners_ok(qb)):
                    continue
                seen.add(hn)
                abcd = (hexa[3], hexa[0], hexa[s], hexa[s + 3])
                dn = sum(
                    (val[v] + dv != 4) - (val[v] != 4)
                    for v, dv in zip(abcd, (-1, -1, 1, 1))
                    if not fx[v]
                )
                kids.append((c + delta, inner + dn, at, k, k2, qa, qb, hn, abcd))
        kids.sort(key=lambda t: (t[0], t[1]))
        nxt = []
        for cost, inner, at, k, k2, qa, qb, hn, (a, b, cc, dd) in kids:
            keep = len(nxt) < width
            gain = cost < c0 - 1e-9 or inner < inner0
            if not (keep or gain):
                continue
            Q = beam[at][2][:]
            Q[k], Q[k2] = qa, qb
            if gain:
                found.append((cost, inner, np.array(Q, dtype=np.int64)))
            if keep:
                val = beam[at][3][:]
                val[a] -= 1
                val[b] -= 1
                val[cc] += 1
                val[dd] += 1
                nxt.append((cost, inner, Q, val, hn))
        beam = nxt
        if not beam:
            break
    return found, (c0, inner0)
