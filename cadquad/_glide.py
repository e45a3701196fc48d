"""Dislocation glide: 3-5 pairs carried by zero-cost swaps to where they vanish.

Beyond the paper's make-up (§4.2). Where the size changes, the recursive
splitter ends columns inside the domain: each ending is a valence-3 node next
to a valence-5 node, a *dislocation* of the quad lattice. Local clean-up
(``_swap``, ``_lookahead``) removes a pair only when another defect lies one
or two moves away. On a graded face the pairs sit in rows, far from any
partner, and about one interior node in six stays irregular (the rail's
head: 38 pairs for 39 columns that end between its crown and its web).

A 3-5 pair is moved one element by an edge swap that costs nothing: the 5
and the 3 drop to 4 while two nodes next to them become the new 5 and 3. The
pair can be moved so, step by step, along its row (its glide line, as in a
crystal) until a swap *gains*: at a wall, where the column it ended now
bends out through the boundary; or next to a pair of opposite sign, with
which it annihilates. So the columns fan out through the side walls, as
they do in a hand-made graded mesh, instead of ending inside.

For each irregular free node the search tries the zero-cost first swaps
around it and its opposite neighbours (its pair), in turn, and follows the
pair greedily: at each step, among the zero-cost swaps around the current
pair, the one that takes the pair furthest (straight line) from where it
started, and only if further than before; it ends at the first step where a
swap gains (the best one is taken), or fails when the pair can go no
further or after ``max_steps``. The shortest successful chain is kept. Swaps
obey the same guards as everywhere in make-up (positive area, no flat,
reflex or cusp corner at a fixed node); the sheared quads a chain leaves are
for the smoother to even out.

What the plain glide leaves includes *double* dislocations: a 3 and a 5 two
elements apart, which no cost-free swap moves. For each defect with no
opposite neighbour, each swap around it that costs 2 is tried as a split,
then the defects it leaves glide (the one with the shortest chain first),
until the sum of all gains is negative (``_split_chain``); the shortest such
sequence is kept. On the rail this removes 10 more irregular nodes (51 to 41
before smoothing).

A pass finds the chain of every irregular node on the same mesh, then makes
them shortest first (ties by node), each only if its quads are still as
they were and the sum of its swaps' gains, taken anew, is still negative.
So the result depends on the geometry and on the node order only through
ties. A node whose search failed is searched again only if a chain made
since touched the nodes that search visited. ``_kernels_nb.glide`` is a
line-by-line numba transcription (same quads, tested).
"""

from __future__ import annotations

import numpy as np

from ._kernels import get_kernels
from ._lookahead import _patch, _Topo
from ._split import FLAT_ANGLE_GUARD as _GUARD
from ._swap import ideal_valence, side_hexagon

__all__ = ["glide_cleanup"]

#: longest chain of swaps a pair is carried along. Longer chains bend columns
#: over longer paths and stretch their quads. With the plain glide alone, on
#: the adaptive example's first cycle, 8 swaps took the irregular nodes from
#: 15.0 % to 7.5 % at corr(log edge, log h) 0.920 (0.913 without the glide),
#: 10 or more to 6.5 % at 0.906; the six benchmark faces were the same at 8 as
#: at 16 but for the gear (6.2 % against 5.8 %). With the split chains, 8 and
#: 12 give the same on that cycle (7.7 %, 0.920).
MAX_STEPS = 8
#: passes of split chains (``_split_chain``) after the plain glide
SPLIT_PASSES = 2


def _swaps_around(t: _Topo, nodes, most: int = 0):
    """``(gain, move)`` for the swaps of the quads around ``nodes`` with gain at most ``most``.

    Same moves as ``_Topo.swaps_of``, but a swap's gain is known from four
    deviations before its quads are built, and most swaps cost something.
    """
    ks = set()
    for v in nodes:
        ks |= t.inc[v]
    D, inc, quads, done = t.d, t.inc, t.quads, set()
    for k in sorted(ks):  # the glide collapses nothing: every quad is alive
        q = quads[k]
        for i in range(4):
            a, b = q[i], q[(i + 1) % 4]
            if D[a] + D[b] < -(most // 2):
                continue  # gain = 4 - 2(Da + Db) + 2(Dc + Dd) > most whenever Dc, Dd >= -1
            other = (inc[a] & inc[b]) - {k}
            if len(other) != 1:
                continue
            k2 = other.pop()
            if (k2, b, a) in done:
                continue
            done.add((k, a, b))
            hexa = side_hexagon(q, i, quads[k2])
            if hexa is None:
                continue
            base = 4 - 2 * (D[a] + D[b])
            for s in (1, 2):
                g = base + 2 * (D[hexa[s]] + D[hexa[s + 3]])
                if g <= most:
                    u = hexa[s:] + hexa[:s]
                    qa, qb = [u[0], u[1], u[2], u[3]], [u[3], u[4], u[5], u[0]]
                    yield g, (k, k2, qa, qb, (a, b), (hexa[s], hexa[s + 3]))


def _after(t: _Topo, mv) -> list:
    """The defects of a swap's hexagon once the swap is made (without making it)."""
    _, _, _, _, (a, b), (c, d) = mv
    delta = {a: -1, b: -1, c: 1, d: 1}
    return sorted(v for v in _hexagon(mv) if not t.fix[v] and t.d[v] + delta.get(v, 0) != 0)


def _hexagon(mv) -> set:
    return set(mv[2]) | set(mv[3])


def _chain(t: _Topo, first, start, most: int, visited: set):
    """Glide from ``first``; returns the moves (at most ``most``) of a gaining chain, or None.

    The mesh is left as it was. ``visited`` collects the nodes of every
    hexagon the search looked at (what a later change must touch for the
    search to turn out differently).
    """
    undos, moves = [], []

    def apply(mv):
        old = (t.quads[mv[0]], t.quads[mv[1]])
        done = t.apply("s", mv)
        if done is None:
            return False
        undos.append(done[1])
        moves.append((mv, old))
        visited.update(_hexagon(mv))
        return True

    try:
        cur = _after(t, first)
        if not apply(first):
            return None
        seen = {tuple(cur)}
        reach = 0.0
        while cur and len(moves) < most:
            ending, steps = None, []
            for g, mv in _swaps_around(t, cur):
                if g < 0:
                    key = (g, _diagonal(t, mv))
                    if (ending is None or key < ending[0]) and t.swap_ok(mv):
                        ending = (key, mv)
                elif g == 0 and ending is None:
                    new = _after(t, mv)
                    if len(new) == len(cur) and tuple(new) not in seen:
                        x = sum(t.xy[v][0] for v in new) / len(new) - start[0]
                        y = sum(t.xy[v][1] for v in new) / len(new) - start[1]
                        d = (x * x + y * y) ** 0.5
                        if d > reach + 1e-12:
                            steps.append((d, _diagonal(t, mv), mv, new))
            if ending is not None:
                apply(ending[1])
                return list(moves)
            # the furthest step whose quads pass the guards; among equals (two
            # swaps that leave the same defects) the shorter new diagonal
            steps.sort(key=lambda s: (-s[0], s[1]))
            step = next((s for s in steps if t.swap_ok(s[2])), None)
            if step is None:
                return None
            reach, _, mv, cur = step
            seen.add(tuple(cur))
            apply(mv)
        return None
    finally:
        for u in reversed(undos):
            u()


def _diagonal(t: _Topo, mv) -> float:
    """Squared length of a swap's new diagonal: the tie-break, the same for mirror images."""
    (xc, yc), (xd, yd) = t.xy[mv[5][0]], t.xy[mv[5][1]]
    return (xc - xd) * (xc - xd) + (yc - yd) * (yc - yd)


def _key(t: _Topo, moves) -> tuple:
    """How chains are ranked: fewer swaps, then shorter new diagonals (summed in order)."""
    diag = 0.0
    for m, _ in moves:
        diag += _diagonal(t, m)
    return len(moves), diag


def _pair(t: _Topo, v: int) -> tuple:
    """``v`` with the free nodes of its quads whose deviation is opposite to its own."""
    ring = {w for k in t.inc[v] for w in t.quads[k]}
    return tuple(sorted([v] + [w for w in ring if not t.fix[w] and t.d[w] == -t.d[v]]))


def _best_chain(t: _Topo, pair: tuple, limit: int, visited: set):
    """The shortest gaining chain that starts around the nodes of ``pair``, or None.

    Shortest, then the one whose new diagonals are shortest (summed squares),
    then the first found: the order of the first swaps follows the node
    numbering, which is not mirror-symmetric, so mirror-image pairs would
    otherwise glide different ways.
    """
    # summed in order (as the compiled kernel does), not by numpy's pairwise sum
    start = (
        sum(t.xy[w][0] for w in pair) / len(pair),
        sum(t.xy[w][1] for w in pair) / len(pair),
    )
    best, best_key = None, None
    for g, mv in list(_swaps_around(t, pair)):
        if g != 0:
            continue
        moves = _chain(t, mv, start, limit if best is None else len(best), visited)
        if moves is not None and (best is None or _key(t, moves) < best_key):
            best, best_key = moves, _key(t, moves)
    return best


def _split_chain(t: _Topo, v: int, limit: int):
    """A swap that costs 2 around ``v``, then chains from the defects it leaves; or None.

    For a 3 and a 5 two elements apart (a double dislocation: no swap moves
    it at no cost), the swap splits it into two 3-5 pairs, which may then
    glide out one by one. Kept if the sum of all the gains is negative; the
    shortest such sequence (then the shortest new diagonals) is returned.
    """
    best, best_key = None, None
    for g1, mv in list(_swaps_around(t, [v], most=2)):
        if g1 != 2:
            continue
        old = (t.quads[mv[0]], t.quads[mv[1]])
        done = t.apply("s", mv)
        if done is None:
            continue
        undos, moves, total = [done[1]], [(mv, old)], g1
        hexagon = sorted(_hexagon(mv))
        while total >= 0:
            # of the defects the split left, the one whose chain is shortest
            # glides first (not the lowest node: mirror images must agree)
            chain, key = None, None
            for w in hexagon:
                if t.fix[w] or t.d[w] == 0 or not t.complete(w):
                    continue
                c = _best_chain(t, _pair(t, w), limit, set())
                if c is not None and (key is None or _key(t, c) < key):
                    chain, key = c, _key(t, c)
            if chain is None:
                break
            for m, o in chain:  # found on this very mesh, so each swap is made
                total += t.swap_gain(m)
                undos.append(t.apply("s", m)[1])
                moves.append((m, o))
        for u in reversed(undos):
            u()
        if total < 0 and (best is None or _key(t, moves) < best_key):
            best, best_key = moves, _key(t, moves)
    return best


def _make_found(t: _Topo, found) -> set:
    """Make the chains found on one mesh, shortest first; returns the nodes they touched."""
    found.sort(key=lambda f: (f[0], f[1]))
    used: set = set()
    for _, _, moves in found:
        if _replay(t, moves):
            used.update(*(_hexagon(mv) for mv, _ in moves))
    return used


def _replay(t: _Topo, moves) -> bool:
    """Make a chain found earlier if its quads are as they were and it still gains.

    Another chain made since may have changed the deviations on its way (the
    sum of the swaps' gains is taken anew) or the quads themselves (then the
    chain is dropped, to be searched again).
    """
    undos, gain = [], 0
    for mv, old in moves:
        done = None
        if (t.quads[mv[0]], t.quads[mv[1]]) == old:
            gain += t.swap_gain(mv)
            done = t.apply("s", mv)
        if done is None:
            break
        undos.append(done[1])
    else:
        if gain < 0:
            return True
    for u in reversed(undos):
        u()
    return False


def glide_cleanup(
    P,
    quads,
    fixed,
    max_steps: int = MAX_STEPS,
    max_passes: int = 8,
    guard: float = _GUARD,
    compiled: bool = False,
):
    """Carry 3-5 pairs along zero-cost swaps to where a swap gains; returns new quads.

    ``P`` is not changed (swaps move no node). ``compiled`` runs the numba
    transcription (``_kernels_nb.glide``), which gives the same quads.
    """
    quads = np.asarray(quads, dtype=np.int64)
    P = np.asarray(P, dtype=np.float64)
    ideal = ideal_valence(P, quads, fixed)
    # a chain of max_steps swaps stays within max_steps + 2 rings of its start
    patch = _patch(quads, fixed, ideal, rings=max_steps + 2)
    if not len(patch):
        return quads
    kernels = get_kernels() if compiled else None
    if kernels is not None:
        inpatch = np.zeros(len(quads), dtype=bool)
        inpatch[patch] = True
        out = quads.copy()
        xy = np.ascontiguousarray(P[:, :2])
        cg = float(np.cos(guard))
        fix = np.asarray(fixed, dtype=bool)
        if kernels.glide(out, inpatch, xy, fix, ideal, cg, max_steps, max_passes, SPLIT_PASSES):
            return out
    t = _Topo(P, quads, fixed, guard, patch, ideal)
    failed: dict = {}  # node -> nodes its failed search visited
    changed: set = set()
    for _ in range(max_passes):
        found, searched = [], {}
        for v in sorted(t.inc):
            if t.fix[v] or t.d[v] == 0 or not t.complete(v):
                continue
            if v in failed and not (failed[v] & changed):
                continue
            pair = _pair(t, v)
            if pair in searched:  # the 3 and the 5 of a pair search alike
                if searched[pair] is not None:
                    failed[v] = searched[pair]
                continue
            visited: set = set()
            moves = _best_chain(t, pair, max_steps, visited)
            if moves is None:
                failed[v] = searched[pair] = visited
            else:
                searched[pair] = None
                failed.pop(v, None)
                found.append((len(moves), v, moves))
        used = _make_found(t, found)
        if not used:
            break
        changed = used
    # what the plain glide leaves: double dislocations, split by a costly swap
    for _ in range(SPLIT_PASSES):
        found = []
        for v in sorted(t.inc):
            if t.fix[v] or t.d[v] == 0 or not t.complete(v) or len(_pair(t, v)) > 1:
                continue  # a node with an opposite neighbour is in a plain pair
            moves = _split_chain(t, v, max_steps)
            if moves is not None:
                found.append((len(moves), v, moves))
        if not _make_found(t, found):
            break
    out = quads.copy()
    for k, g in enumerate(t.gid):
        out[g] = t.quads[k]
    return out
