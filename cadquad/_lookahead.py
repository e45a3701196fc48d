"""Two-move topological clean-up: swaps and collapses with one move of look-ahead.

Beyond the paper's make-up (§4.2). Greedy edge swaps (``_swap``) stop at a
local minimum of the valence deviation: a valence-3 node two steps from
another valence-3 node, or a 3-5 pair facing a 5-3 pair, needs one move that
gains nothing before one that gains. This pass tries, around every irregular
free node, each first move (an edge swap of an interior edge of its quads,
or the collapse of one of its quads along a diagonal of two free valence-3
nodes) that costs at most ``_SLACK``, and keeps it only if a second move on
the quads it changed brings the pair to a net gain. The cost is the same as
the swaps': the sum over nodes of ``(valence - ideal)²``, the ideal being 4
inside and ``round(θ / (π/2))`` at a boundary node of angle ``θ``.

Geometry guards as in the swaps: no new quad with non-positive area or with a
flat, reflex or cusp corner at a fixed node; a collapse puts the merged node
at the midpoint and requires every quad around it to keep a positive area.
Boundary nodes never move or merge. The first pass visits every irregular
node, later ones only those whose neighbourhood changed (see
:func:`lookahead_cleanup` for the order); passes repeat while they gain, at
most ``max_passes`` times.
"""

from __future__ import annotations

import collections
import math
import sys

import numpy as np

from ._kernels import get_kernels
from ._split import FLAT_ANGLE_GUARD as _GUARD
from ._swap import ideal_valence, side_hexagon

__all__ = ["lookahead_cleanup", "boundary_trade", "steep_boundary", "count_anneal"]

#: largest cost a first move may add and still be tried
_SLACK = 0
#: rings of quads around the irregular nodes that a pair of moves can reach
_RINGS = 3
#: size gradient |∇h| (the size's relative change from one element to the
#: next) from which ``boundary_trade`` counts a flat boundary node in three quads
#: at a quarter: the benchmark's graded fields grow at 0.1 to 0.3 per unit, a
#: uniform size not at all (where the trade would only spread 5s onto the
#: boundary: the plate with two holes 0.9 → 0.4 % irregular inside, but worst
#: SJ 0.784 → 0.733 and edges in range 99.9 → 99.8 %)
STEEP = 0.05
#: spare incidence slots per node in the kernel beyond the largest valence
#: (a collapse or a swap adds at most a few quads to a node)
_EXTRA = 16


class _Topo:
    """The quads of a patch with node-to-quad incidence, editable in place.

    Only ``patch`` quads are loaded; valences stay global (``d`` is valence
    minus ideal for every node), so a node on the patch's rim, whose quads
    are not all loaded, is scored right and is simply not collapsed.
    """

    def __init__(self, P, quads, fixed, guard, patch, ideal, cheap=None):
        self.P = P
        # ``cheap``: nodes where one quad too many costs a quarter (the boundary
        # trade); the costs are then kept four times over, as integers
        self.cheap = None if cheap is None else cheap.tolist()
        self.gid = patch
        self.quads = [list(map(int, q)) for q in quads[patch]]
        self.alive = [True] * len(self.quads)
        self.inc = collections.defaultdict(set)
        for k, q in enumerate(self.quads):
            for v in q:
                self.inc[v].add(k)
        val = np.bincount(quads.ravel(), minlength=len(P))
        self.d = (val - ideal).tolist()
        self.val = val.tolist()
        self.xy = P.tolist()
        self.fix = fixed.tolist()
        self.cos_guard = float(np.cos(guard))

    def complete(self, v):
        """Whether every quad of ``v`` is in the patch."""
        return len(self.inc[v]) == self.val[v]

    def _set(self, k, q):
        for v in self.quads[k]:
            self.inc[v].discard(k)
            self.d[v] -= 1
            self.val[v] -= 1
        self.quads[k] = q
        for v in q:
            self.inc[v].add(k)
            self.d[v] += 1
            self.val[v] += 1

    def quad_ok(self, q):
        """Positive area and no flat, reflex or cusp corner at a fixed node."""
        X = [self.xy[v] for v in q]
        area = 0.0
        for i in range(4):
            (x0, y0), (x1, y1) = X[i], X[(i + 1) % 4]
            area += x0 * y1 - x1 * y0
        if area <= 0:
            return False
        cg = self.cos_guard
        for i in range(4):
            if not self.fix[q[i]]:
                continue
            (xp, yp), (x0, y0), (xn, yn) = X[i - 1], X[i], X[(i + 1) % 4]
            ax, ay, bx, by = xn - x0, yn - y0, xp - x0, yp - y0
            cross = ax * by - ay * bx
            dot = ax * bx + ay * by
            norm = (ax * ax + ay * ay) ** 0.5 * (bx * bx + by * by) ** 0.5
            if norm == 0:
                return False
            # reflex (cross <= 0 means angle >= pi), cusp (cos > cos guard),
            # or flat (cos < -cos guard)
            if cross <= 0 or dot > cg * norm or dot < -cg * norm:
                return False
        return True

    # -- moves: each returns (cost change, apply, undo) or None ---------------
    def swaps_of(self, k):
        """Candidate swaps of the interior edges of quad ``k``."""
        out = []
        q = self.quads[k]
        for i in range(4):
            a, b = q[i], q[(i + 1) % 4]
            other = (self.inc[a] & self.inc[b]) - {k}
            if len(other) != 1:
                continue
            k2 = other.pop()
            hexa = side_hexagon(q, i, self.quads[k2])
            if hexa is None:
                continue
            for s in (1, 2):
                u = hexa[s:] + hexa[:s]
                qa, qb = [u[0], u[1], u[2], u[3]], [u[3], u[4], u[5], u[0]]
                out.append((k, k2, qa, qb, (a, b), (hexa[s], hexa[s + 3])))
        return out

    def cost(self, v, x):
        """The trade's cost (times four) of deviation ``x`` at node ``v``."""
        if x == 1 and self.cheap[v]:
            return 1
        return 4 * x * x if self.fix[v] else 4 * (x != 0)

    def swap_gain(self, mv):
        # distinct nodes (a hexagon's): a, b lose a quad, (x-1)² - x² = 1 - 2x;
        # c, d gain one, (x+1)² - x² = 1 + 2x
        _, _, _, _, (a, b), (c, d) = mv
        D = self.d
        if self.cheap is not None:
            f = self.cost
            return sum(f(v, D[v] - 1) - f(v, D[v]) for v in (a, b)) + sum(
                f(v, D[v] + 1) - f(v, D[v]) for v in (c, d)
            )
        return 4 - 2 * (D[a] + D[b]) + 2 * (D[c] + D[d])

    def swap_ok(self, mv):
        return self.quad_ok(mv[2]) and self.quad_ok(mv[3])

    def apply_swap(self, mv):
        k, k2, qa, qb, _, _ = mv
        old = (self.quads[k], self.quads[k2])
        self._set(k, qa)
        self._set(k2, qb)

        def undo():
            self._set(k, old[0])
            self._set(k2, old[1])

        return [k, k2], undo

    def collapses_of(self, k):
        out = []
        q = self.quads[k]
        for i in (0, 1):
            a, b, c, d = q[i:] + q[:i]
            val = self.val
            if self.fix[a] or self.fix[c] or val[a] != 3 or val[c] != 3:
                continue
            if not (self.complete(a) and self.complete(c)):
                continue  # the merged node's quads must all be here to be checked
            if val[b] < 4 or val[d] < 4 or len(self.inc[a] & self.inc[c]) > 1:
                continue
            out.append((k, a, b, c, d))
        return out

    def collapse_gain(self, mv):
        _, a, b, c, d = mv
        D = self.d
        # a and c (deviation -1 each) become one node of 3 + 3 - 2 = 4 quads
        if self.cheap is not None:  # a and c are free, b and d may be fixed
            f = self.cost
            return f(b, D[b] - 1) + f(d, D[d] - 1) - f(b, D[b]) - f(d, D[d]) - 8
        return (D[b] - 1) ** 2 + (D[d] - 1) ** 2 - D[a] ** 2 - D[c] ** 2 - D[b] ** 2 - D[d] ** 2

    def apply_collapse(self, mv):
        k, a, b, c, d = mv
        P = self.P
        old_a, old_c = P[a].copy(), P[c].copy()
        ring_c = list(self.inc[c] - {k})
        old_q = {j: self.quads[j] for j in ring_c + [k]}
        P[a] = 0.5 * (old_a + old_c)
        self.xy[a] = P[a].tolist()
        for j in ring_c:
            self._set(j, [a if v == c else v for v in self.quads[j]])
        self._set(k, [])
        self.alive[k] = False

        def undo():
            self.alive[k] = True
            for j, qj in old_q.items():
                self._set(j, qj)
            P[a], P[c] = old_a, old_c
            self.xy[a] = old_a.tolist()

        return sorted(self.inc[a]), undo  # ascending: the order of second moves

    def around_ok(self, ks):
        return all(self.quad_ok(self.quads[j]) for j in ks if self.alive[j])

    def moves_of(self, ks):
        for k in ks:
            if not self.alive[k]:
                continue
            for mv in self.swaps_of(k):
                yield "s", mv
            for mv in self.collapses_of(k):
                yield "c", mv

    def gain(self, kind, mv):
        return self.swap_gain(mv) if kind == "s" else self.collapse_gain(mv)

    def apply(self, kind, mv):
        """Apply a move if its quads are valid; return (touched quads, undo) or None."""
        if kind == "s":
            if not self.swap_ok(mv):
                return None
            return self.apply_swap(mv)
        touched, undo = self.apply_collapse(mv)
        if not self.around_ok(touched):
            undo()
            return None
        return touched, undo


def _best_at(t: _Topo, v: int):
    """The best improving move or pair of moves around node ``v``, or None.

    Returns ``(gain, moves, nodes)``; the moves are tried and undone, so the
    mesh is left as it was. ``nodes`` are the nodes of every quad they touch.
    """
    best = None
    for kind, mv in list(t.moves_of(sorted(t.inc[v]))):
        g1 = t.gain(kind, mv)
        if g1 > _SLACK or (best is not None and g1 >= best[0] and g1 < 0):
            continue
        before = _nodes_of(t, _quads_of(kind, mv, t))
        done = t.apply(kind, mv)
        if done is None:
            continue
        touched, undo = done
        if g1 < 0:
            found = (g1, [(kind, mv)], before | _nodes_of(t, touched))
        else:
            found = None
            for kind2, mv2 in list(t.moves_of(touched)):
                g2 = t.gain(kind2, mv2)
                if g1 + g2 >= 0 or (found is not None and g1 + g2 >= found[0]):
                    continue
                before2 = _nodes_of(t, _quads_of(kind2, mv2, t))
                done2 = t.apply(kind2, mv2)
                if done2 is None:
                    continue
                found = (
                    g1 + g2,
                    [(kind, mv), (kind2, mv2)],
                    before | before2 | _nodes_of(t, done2[0]),
                )
                done2[1]()
        undo()
        if found is not None and (best is None or found[0] < best[0]):
            best = found
    return best


def _quads_of(kind, mv, t):
    if kind == "s":
        return [mv[0], mv[1]]
    return list(t.inc[mv[1]] | t.inc[mv[3]])


def _nodes_of(t, ks):
    return {v for k in ks for v in t.quads[k]}


def _grow(t: _Topo, nodes: set) -> set:
    """``nodes`` and every node sharing a loaded quad with one of them."""
    out = set(nodes)
    for v in nodes:
        for k in t.inc[v]:
            out.update(t.quads[k])
    return out


def _patch(quads, fixed, ideal, rings: int = _RINGS) -> np.ndarray:
    """Quads within ``rings`` rings of the irregular free nodes (indices)."""
    val = np.bincount(quads.ravel(), minlength=len(fixed))
    mark = (val != ideal) & ~fixed & (val > 0)
    sel = np.zeros(len(quads), dtype=bool)
    for _ in range(rings):
        sel = mark[quads].any(1)
        mark = np.zeros_like(mark)
        mark[quads[sel].ravel()] = True
    return np.flatnonzero(sel)


def lookahead_cleanup(
    P, quads, fixed, max_passes: int = 8, guard: float = _GUARD, compiled: bool = False
):
    """Lower the valence deviation by single and paired moves; returns ``P, quads``.

    Each pass finds the best sequence at every irregular free node on the
    same mesh, then applies them best first, skipping any that shares a node
    with one already applied. So symmetric configurations get symmetric
    moves, and the result does not depend on the node numbering beyond
    ties. Only the quads within ``_RINGS`` rings of irregular nodes are
    loaded: a pair of moves reaches no further, and a regular region costs
    nothing. ``P`` is copied (collapses move nodes); nodes left unused are
    dropped by the caller.

    ``compiled`` runs the numba transcription (``_kernels_nb.lookahead``),
    which gives the same ``P`` and quads; should a node outgrow the kernel's
    incidence slots, the face falls back to this reference.
    """
    P = np.array(P, dtype=np.float64, copy=True)
    quads = np.asarray(quads, dtype=np.int64)
    ideal = ideal_valence(P, quads, fixed)
    patch = _patch(quads, fixed, ideal)
    if not len(patch):
        return P, quads
    kernels = get_kernels() if compiled else None
    if kernels is not None:
        got = _lookahead_kernel(kernels, P, quads, fixed, max_passes, guard, ideal, patch)
        if got is not None:
            return got
    t = _Topo(P, quads, fixed, guard, patch, ideal)
    _passes(t, max_passes)
    return P, _quads_back(t, quads)


def _passes(t: _Topo, max_passes: int) -> None:
    """The passes of :func:`lookahead_cleanup` on a loaded patch (``t`` changed in place)."""
    visit = sorted(t.inc)
    for _ in range(max_passes):
        found = []
        for v in visit:
            if t.fix[v] or t.d[v] == 0 or not t.complete(v):
                continue
            b = _best_at(t, v)
            if b is not None:
                found.append((b[0], v, b[1], b[2]))
        found.sort(key=lambda f: (f[0], f[1]))
        used: set = set()
        made = 0
        for _, _, moves, nodes in found:
            if nodes & used:
                continue
            undos = []
            for kind, mv in moves:
                done = t.apply(kind, mv)
                if done is None:
                    break
                undos.append(done[1])
            else:
                used |= nodes
                made += 1
                continue
            for u in reversed(undos):
                u()
        if not made:
            break
        # a node's best pair of moves changes only if its neighbourhood did
        visit = sorted(_grow(t, _grow(t, used)))


def _quads_back(t: _Topo, quads) -> np.ndarray:
    """The mesh's quads with the patch's edited ones in place (collapsed ones dropped)."""
    out = quads.copy()
    keep = np.ones(len(quads), dtype=bool)
    for k, g in enumerate(t.gid):
        if t.alive[k]:
            out[g] = t.quads[k]
        else:
            keep[g] = False
    return out[keep]


def _lookahead_kernel(
    kernels, P, quads, fixed, max_passes, guard, ideal, patch, extra=None, cheap=None
):
    """``lookahead_cleanup`` by the kernel, or None if a node outgrew its slots.

    ``cheap``: ``boundary_trade``'s passes instead, with its costs.
    """
    extra = _EXTRA if extra is None else extra
    trade = cheap is not None
    cheap = np.zeros(len(P), dtype=bool) if cheap is None else np.asarray(cheap, dtype=bool)
    Pk = np.ascontiguousarray(P, dtype=np.float64).copy()
    lq = np.ascontiguousarray(quads[patch])
    val = np.bincount(quads.ravel(), minlength=len(P)).astype(np.int64)
    fix = np.ascontiguousarray(fixed, dtype=bool)
    ok, alive = kernels.lookahead(
        Pk, lq, val, ideal, fix, float(np.cos(guard)), max_passes, _SLACK, extra, cheap, trade
    )
    if not ok:
        return None
    out = quads.copy()
    out[patch[alive]] = lq[alive]
    keep = np.ones(len(quads), dtype=bool)
    keep[patch[~alive]] = False
    return Pk, out[keep]


def boundary_trade(
    P, quads, fixed, h, max_passes: int = 8, guard: float = _GUARD, compiled: bool = False
):
    """The look-ahead once more, pricing defects as the regularity count does.

    On the coarse side of a steep grading (a flat boundary node with a mesh
    edge to a finer node along which ``h`` falls by ``STEEP`` of the edge's
    length or more) the splitter ends columns at 3-5 pairs a row or two
    inside, and no glide carries a pair along that edge to a wall. A pair's 5
    can sit on the edge instead, as gmsh's do: a flat boundary node in three
    quads (three 60° corners, no worse a shape than an interior 5), one
    interior node fewer out of the lattice. So this pass runs the moves of
    :func:`lookahead_cleanup` (same guards and order) with other costs: an
    irregular interior node costs 1 whatever its valence (the count
    ``quality`` reports), such a boundary node in three quads 1/4, any other
    boundary node its squared deviation, as before. A move or pair of moves
    that carries a 5 onto that boundary gains; so does one that merges two
    5s into a 6. The fine side is left alone: there the user asked for
    resolution (and on the 1 × 0.3 strip the trade there too gave the same
    count with fewer edges in range). Only the quads within ``_RINGS`` rings
    of the irregular free nodes within two rings of the boundary are loaded.
    A face without such a node is returned as it is. ``h``: the requested size
    at the nodes. ``compiled``: the passes in the look-ahead's kernel
    (``_kernels_nb.lookahead`` with these costs; the same ``P`` and quads), this
    reference if a node outgrows the kernel's slots. Returns ``P, quads``.
    """
    P = np.array(P, dtype=np.float64, copy=True)
    quads = np.asarray(quads, dtype=np.int64)
    fixed = np.asarray(fixed, dtype=bool)
    ideal = ideal_valence(P, quads, fixed)
    cheap = fixed & (ideal == 2) & _steep(P, quads, h, STEEP)
    if not cheap.any():
        return P, quads
    near = fixed.copy()
    for _ in range(2):
        near[quads[near[quads].any(1)].ravel()] = True
    val = np.bincount(quads.ravel(), minlength=len(P))
    seeds = (val != ideal) & ~fixed & near
    if not seeds.any():
        return P, quads
    # a node far from the boundary is passed as regular, so it seeds no patch
    patch = _patch(quads, fixed, np.where(seeds | fixed, ideal, val))
    kernels = get_kernels() if compiled else None
    if kernels is not None:
        got = _lookahead_kernel(
            kernels, P, quads, fixed, max_passes, guard, ideal, patch, cheap=cheap
        )
        if got is not None:
            return got
    t = _Topo(P, quads, fixed, guard, patch, ideal, cheap=cheap)
    _passes(t, max_passes)
    return P, _quads_back(t, quads)


def _steep(P, quads, h, rate) -> np.ndarray:
    """(N,) True at the nodes with an edge to a finer node along which ``Δh / length >= rate``."""
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    e = np.concatenate([e, e[:, ::-1]])  # both ways: from e[:, 0] down to a finer e[:, 1]
    L = np.hypot(*(P[e[:, 0], :2] - P[e[:, 1], :2]).T)
    g = (h[e[:, 0]] - h[e[:, 1]]) / np.where(L > 0, L, np.inf)
    out = np.zeros(len(P))
    np.maximum.at(out, e[:, 0], g)
    return out >= rate


def steep_boundary(loops, size) -> bool:
    """Whether h falls by ``STEEP`` of itself or more one element inside a flat boundary node.

    The face-level test for :func:`boundary_trade` (before any mesh): at each
    boundary node turning less than 45°, ``h`` there against ``h`` at the
    point ``h`` inward along the normal (loops run with the face on their
    left). A constant size is never steep.
    """
    if getattr(size, "constant", None) is not None:
        return False
    for X in loops:
        X = np.asarray(X, dtype=np.float64)
        a = X - np.roll(X, 1, axis=0)
        b = np.roll(X, -1, axis=0) - X
        la = np.hypot(a[:, 0], a[:, 1])[:, None]
        lb = np.hypot(b[:, 0], b[:, 1])[:, None]
        t = a / np.where(la > 0, la, 1) + b / np.where(lb > 0, lb, 1)
        lt = np.hypot(t[:, 0], t[:, 1])
        flat = (a * b).sum(1) > np.cos(np.pi / 4) * (la * lb)[:, 0]
        t = t / np.where(lt > 0, lt, 1)[:, None]
        h = np.asarray(size(X), dtype=np.float64)
        inner = X + h[:, None] * np.column_stack([-t[:, 1], t[:, 0]])
        grow = (h - np.asarray(size(inner), dtype=np.float64)) / h
        if (flat & (grow >= STEEP)).any():
            return True
    return False


def _anneal_draws(nq, steps, seed, t0, t1):
    """The draws of :func:`count_anneal`: ``(pick, luck)``, both ``(steps,)`` arrays.

    ``pick``: the quad, side and direction of each step's swap (``8 k + 2 i + s - 1``);
    ``luck``: the cost ``Δ > 0`` below which a step is taken.
    """
    draw = np.random.default_rng(seed)
    pick = draw.integers(0, 8 * nq, size=steps)  # quad, side and direction
    # a step that costs Δ > 0 is taken if u < exp(-Δ / T), u uniform in [0, 1):
    # if Δ < -T ln u, with T falling geometrically from t0 to t1
    temps = t0 * (t1 / t0) ** (np.arange(1, steps + 1) / max(steps, 1))
    luck = -temps * np.log(np.maximum(draw.random(steps), 1e-300))
    return pick.astype(np.int64), luck


def count_anneal(
    P,
    quads,
    fixed,
    cheap,
    steps: int,
    seed: int,
    t0: float = 0.3,
    t1: float = 0.02,
    guard: float = _GUARD,
    kernels=None,
):
    """Simulated annealing of the edge swaps under the regularity count; returns quads.

    The greedy passes (:func:`lookahead_cleanup`, :func:`boundary_trade`) stop
    where every short sequence of moves costs before it gains. On a small,
    steeply graded face that is most of the defects: the splitter ends its
    columns one by one, each at a 3-5 pair or a 3 under a 6, and what gmsh
    does instead (rows turning back to the fine edge as nested domes, which
    share their valence-3 nodes) is many swaps away. So the swaps are sampled
    at random, ``steps`` of them, each kept if it lowers the cost or with
    probability ``exp(-Δ / T)``, ``T`` falling geometrically from ``t0`` to
    ``t1``; the cheapest mesh met is returned (the first met of equal cost).
    The cost is the boundary trade's: an irregular interior node 1 whatever its
    valence, a flat boundary node in three quads where ``cheap`` 1/4, any other
    boundary node its squared deviation from ``round(θ / 90°)``. No move may
    leave an interior node in fewer than three quads or more than six, or put a
    flat, reflex or cusp corner at a fixed node (judged on ``P``; the smoother
    places the free nodes afterwards). Topology only: ``P`` is not changed,
    and the quads keep their number. ``seed`` seeds the moves and the draws
    (numpy's default generator), so the result is deterministic.
    ``kernels``: the compiled kernels (``_kernels.get_kernels()``), whose
    ``count_anneal`` runs the same loop on the same draws, or ``None`` for
    this reference. A quad with a repeated node is left to the reference.
    """
    quads = np.asarray(quads, dtype=np.int64)
    fixed = np.asarray(fixed, dtype=bool)
    pick, luck = _anneal_draws(len(quads), steps, seed, t0, t1)
    if kernels is not None:
        s = np.sort(quads, axis=1)
        if not (s[:, 1:] == s[:, :-1]).any():
            return kernels.count_anneal(
                np.ascontiguousarray(P[:, :2], dtype=np.float64),
                np.ascontiguousarray(quads),
                fixed,
                np.asarray(cheap, dtype=bool),
                ideal_valence(P, quads, fixed),
                pick,
                luck,
                math.cos(guard),
                sys.version_info >= (3, 12),  # math.hypot's algorithm, which the kernel follows
            )
    ideal = ideal_valence(P, quads, fixed).tolist()
    fx, ch = fixed.tolist(), np.asarray(cheap, dtype=bool).tolist()
    xy = P.tolist()
    Q = quads.tolist()
    val = np.bincount(quads.ravel(), minlength=len(P)).tolist()
    cg = math.cos(guard)
    em: dict = {}
    for k, q in enumerate(Q):
        for i in range(4):
            a, b = q[i], q[(i + 1) % 4]
            em.setdefault((a, b) if a < b else (b, a), []).append(k)

    def cost(v, x):
        if fx[v]:
            return 0.25 if (x == 1 and ch[v]) else float(x * x)
        return 1.0 if x else 0.0

    def fixed_corners_ok(q):
        for i in range(4):
            if not fx[q[i]]:
                continue
            (xp, yp), (x0, y0), (xn, yn) = xy[q[i - 1]], xy[q[i]], xy[q[(i + 1) % 4]]
            ax, ay, bx, by = xn - x0, yn - y0, xp - x0, yp - y0
            cross = ax * by - ay * bx
            dot = ax * bx + ay * by
            norm = math.hypot(ax, ay) * math.hypot(bx, by)
            if norm == 0 or cross <= 0 or dot > cg * norm or dot < -cg * norm:
                return False
        return True

    cur = sum(cost(v, val[v] - ideal[v]) for v in range(len(val)) if val[v])
    # the cost change of one quad less (down) or more (up) at each node
    down = [cost(v, val[v] - 1 - ideal[v]) - cost(v, val[v] - ideal[v]) for v in range(len(val))]
    up = [cost(v, val[v] + 1 - ideal[v]) - cost(v, val[v] - ideal[v]) for v in range(len(val))]
    best, best_q = cur, [q[:] for q in Q]
    pick, luck = pick.tolist(), luck.tolist()
    for step in range(steps):
        r = pick[step]
        k, i, s = r // 8, (r % 8) // 2, 1 + r % 2
        q = Q[k]
        a, b = q[i], q[(i + 1) % 4]
        ks = em[(a, b) if a < b else (b, a)]
        if len(ks) != 2:
            continue
        k2 = ks[0] if ks[1] == k else ks[1]
        hexa = side_hexagon(q, i, Q[k2])
        if hexa is None:
            continue
        if (not fx[a] and val[a] <= 3) or (not fx[b] and val[b] <= 3):
            continue
        if val[a] <= 1 or val[b] <= 1:
            continue
        c, d = hexa[s], hexa[s + 3]
        if (not fx[c] and val[c] >= 6) or (not fx[d] and val[d] >= 6):
            continue
        delta = down[a] + down[b] + up[c] + up[d]
        if delta > 0 and delta >= luck[step]:
            continue
        u = hexa[s:] + hexa[:s]
        qa, qb = [u[0], u[1], u[2], u[3]], [u[3], u[4], u[5], u[0]]
        if not (fixed_corners_ok(qa) and fixed_corners_ok(qb)):
            continue
        for kk in (k, k2):
            qq = Q[kk]
            for ii in range(4):
                e0, e1 = qq[ii], qq[(ii + 1) % 4]
                lst = em[(e0, e1) if e0 < e1 else (e1, e0)]
                lst.remove(kk)
        Q[k], Q[k2] = qa, qb
        for kk in (k, k2):
            qq = Q[kk]
            for ii in range(4):
                e0, e1 = qq[ii], qq[(ii + 1) % 4]
                em.setdefault((e0, e1) if e0 < e1 else (e1, e0), []).append(kk)
        val[a] -= 1
        val[b] -= 1
        val[c] += 1
        val[d] += 1
        for v in (a, b, c, d):
            x = val[v] - ideal[v]
            down[v] = cost(v, x - 1) - cost(v, x)
            up[v] = cost(v, x + 1) - cost(v, x)
        cur += delta
        if cur < best - 1e-9:
            best, best_q = cur, [qq[:] for qq in Q]
    return np.array(best_q, dtype=np.int64)
