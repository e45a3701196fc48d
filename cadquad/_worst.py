"""The worst element as good as the face's corners allow (beyond the paper).

The pipeline's smoother minimises a *mean* distortion; a face can come out
of it valid and well shaped on average with one quad far below what its
boundary allows. This pass runs after it, on one face, and only where a quad
is under the face's bound ``min(0.6, 0.9 sin θ_min)`` (:func:`face_bound`, the
bound the mapped meshes of ``_mapped`` are held to); a face already at the
bound costs one look at its loops' angles. The causes it repairs, and how:

* **a boundary node with more quads than its angle wants** (a straight side
  split into 60° or 30° corners, a 77° corner held by three quads): valence
  swaps (``_swap``) on the edges at the quads under the bound;
* **an obtuse corner at a boundary node** (a coarse arc, a short segment
  against ``h`` beside a corner): no node motion can split it; the quad is
  pillowed (``_repair``), which gives the node a second quad;
* **a sharp corner held by two quads** (a pillowed sliver, a 57.5° corner
  split in two): the two quads become three around a new node, the corner's
  one quad and two beside it (``_split_doublets``);
* **a squeezed shape** (a 3-5 pair against a wall, a size jump): *min-max
  smoothing*, every free node near the bad quads moved to maximise a soft
  minimum of the scaled Jacobians of its quads (a pattern search, colour by
  colour) instead of the smoother's average;
* what is left: *angle swaps*, one edge of a bad quad at a time, each tried
  with its two quads min-max smoothed and kept if the face's worst gains;
  then, on a face still under its bound, one more min-max smoothing with a
  finer pattern search (``_FINE``), which keeps its best and cannot lose;
* last, *re-split regions*: the quads within one to three rings of the worst
  one are removed and their boundary loop meshed by the face pipeline itself
  (``_face.mesh_face_loops``; on the largest region also with its own worst
  pass), put back and min-max smoothed, kept if the worst gains (a strip
  whose sides have 6 and 4 segments, the letters of as_nist_ctc_01, the gap
  of as_ANC101's bores); with a work budget of its own (``_RESPLIT_WORK``).

Of the variants (as it is, valence-swapped, pillowed, doublets split) each
is min-max smoothed and the one with the best worst corner kept; boundary
nodes never move (faces that share a CAD edge share its nodes). The work
of a face is capped (``_WORK_BASE``, ``_WORK_PER_QUAD``, counted in node moves tried): a
face the pass cannot mend (a topological cause no swap or pillow reaches)
keeps the best mesh found when the cap is spent. The pattern search runs in
a numba kernel when the pipeline's kernels are in use (``compiled``), else in
numpy (the reference).
"""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np

from ._geom2d import corner_jacobians
from ._mapped import interior_angles
from ._repair import pillow
from ._smooth import color_nodes
from ._swap import swap_edges

__all__ = ["face_bound", "improve_worst"]

#: min-max smoothing: sweeps over the nodes near bad quads, and the pattern search's
#: directions and step halvings (first step a quarter of the node's mean edge)
_SWEEPS = 5
_STALL = 2  # sweeps in a row without a better worst corner end a temperature
_DIRS = 8
_HALVINGS = 4
_TRIES = 2  # moves per step length before it is halved
#: a node moves only for at least this gain of its star's worst corner
_GAIN = 1e-4
#: the last polish of a face still under its bound: more halvings, a smaller gain
_FINE = (_HALVINGS + 2, 1e-5)
_FINE_SCHEDULES = None
#: Jacobi sweeps of the relaxation before a doublet split's smoothing
_RELAX = 50
#: re-split regions: rings of quads around the worst one, rounds while the worst gains
_RESPLIT_RINGS = 3
_RESPLIT_ROUNDS = 1  # (a second round, from the mended mesh, gained nothing on the real parts)
_RESPLIT_WORK = 4000  # node moves of their min-max smoothing, over all rounds
_RESPLIT_INNER = 0.1  # the share of its work cap that the worst pass of a region gets
#: angle swaps: at most this many, one at a time, at the edges of this many worst quads,
#: each candidate judged after a quick min-max smoothing (one cold sweep schedule)
_SWAP_ROUNDS = 4
_SWAP_QUADS = 4
#: temperatures of the soft minimum over a star's corners: (from the best so far?, schedule);
#: cooling from the start, then again from the best (a cold-only schedule first gained
#: nothing on the catalogue's faces under their bound, at twice the time)
_COOLING = (0.2, 0.08, 0.03, 0.01)
_SCHEDULES = ((False, _COOLING), (True, _COOLING))
_QUICK = ((False, (0.03,)),)
#: work cap of a face, in node moves tried (one pattern-search step of one node is one):
#: ``_WORK_BASE + _WORK_PER_QUAD * quads``. Measured on the catalogue, the examples,
#: issue 16's cases and the 13 real parts (2026-12-15): the faces the pass brings to
#: their bound used at most 1,400 (the fine plate with a hole, 9,746 quads: 6,277); the
#: faces it cannot mend used up to 20,000 (as_ANC101: 2.8 s on a 253-quad face)
_WORK_BASE = 4000
_WORK_PER_QUAD = 0.5


class _Work:
    """What is left of a face's work cap (node moves), spent by ``_sweep_colour``.

    ``kern`` are the compiled kernels that spend it (``_kernels_nb.minmax_sweep``),
    or ``None`` for the numpy reference.
    """

    def __init__(self, left=np.inf, kern=None):
        self.left = left
        self.kern = kern

    @property
    def spent(self) -> bool:
        return self.left <= 0


def face_bound(loops) -> float:
    """``min(0.6, 0.9 sin θ_min)`` over the corners of the face's boundary loops.

    ``θ_min`` is the sharpest angle on the domain's side at any loop node;
    corners past 90° count as 90°, since a quad corner there can always be
    split into two that are not sharper.
    """
    theta = min([np.pi / 2] + [float(interior_angles(np.asarray(X, float)).min()) for X in loops])
    return float(min(0.6, 0.9 * np.sin(theta)))


def _stars(quads, n):
    """CSR of the quads around each node: ``ptr (n+1,)``, ``qid``."""
    flat = quads.ravel()
    order = np.argsort(flat, kind="stable")
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n), out=ptr[1:])
    return ptr, order // 4


_NEXT, _PREV = np.array([1, 2, 3, 0]), np.array([3, 0, 1, 2])


def _soft_min(X, pad, tau):
    """Soft worst corner of stars ``X`` (..., K, 4, 2); ``pad`` (..., K) marks filler quads."""
    x, y = X[..., 0], X[..., 1]
    ax, ay = x[..., _NEXT] - x, y[..., _NEXT] - y
    bx, by = x[..., _PREV] - x, y[..., _PREV] - y
    cr = ax * by - ay * bx
    nn = np.sqrt((ax * ax + ay * ay) * (bx * bx + by * by))
    with np.errstate(invalid="ignore", divide="ignore"):
        sj = np.where(nn > 0, cr / nn, -1.0)
    sj[np.broadcast_to(pad[..., None], sj.shape)] = 2.0  # a filler never is the worst
    sj = sj.reshape(*sj.shape[:-2], -1)
    # a soft minimum (log-sum-exp at temperature tau): smooth where two corners
    # tie for the worst, so moving one node at a time does not stall there
    m = sj.min(-1)
    return m - tau * np.log(np.exp(-(sj - m[..., None]) / tau).sum(-1))


class _Colour:
    """Nodes of one colour (no two in a quad) and their stars, padded to one width."""

    def __init__(self, nodes, quads, ptr, qid, P):
        cnt = ptr[nodes + 1] - ptr[nodes]
        k = np.arange(cnt.max())
        self.nodes = nodes
        self.pad = k[None, :] >= cnt[:, None]
        star = quads[qid[ptr[nodes][:, None] + np.minimum(k[None, :], cnt[:, None] - 1)]]
        self.stars = star.astype(np.int64, copy=False)  # the kernel's one signature
        self.at = self.stars == nodes[:, None, None]  # (c, K, 4): where the node sits
        # first step: a quarter of the mean distance to the star's other corners
        X = P[self.stars]
        d = np.linalg.norm(X - P[nodes][:, None, None, :], axis=-1)
        w = ~self.at & ~self.pad[..., None]
        self.step0 = 0.25 * (d * w).sum((1, 2)) / np.maximum(w.sum((1, 2)), 1)


_DIR = np.column_stack(
    [np.cos(2 * np.pi * np.arange(_DIRS) / _DIRS), np.sin(2 * np.pi * np.arange(_DIRS) / _DIRS)]
)


def _sweep_colour(P, col, tau, work, pattern=None):
    """Pattern search of every node of ``col`` at once (they share no quad); in place.

    With ``work.kern`` the compiled transcription (``_kernels_nb.minmax_sweep``)
    does it node by node, summing in numpy's order; only its exp (libm's) may
    differ from numpy's in the last bit, so a near tie between two directions
    could go the other way (on the real parts and the catalogue the meshes came
    out identical; see README).
    """
    halvings, gain = pattern or (_HALVINGS, _GAIN)
    work.left -= len(col.nodes)
    if work.kern is not None:
        return work.kern.minmax_sweep(
            P, col.nodes, col.stars, col.pad, col.at, col.step0, tau, _DIR,
            halvings, _TRIES, gain,
        )  # fmt: skip
    X = P[col.stars]  # (c, K, 4, 2)
    cur = _soft_min(X, col.pad, tau)
    step = col.step0.copy()
    moved = np.zeros(len(col.nodes), dtype=bool)
    at = col.at[:, None, :, :, None]
    pad = col.pad[:, None]
    for _ in range(halvings):
        for _ in range(_TRIES):
            pos = P[col.nodes][:, None, :] + step[:, None, None] * _DIR[None]  # (c, D, 2)
            trial = np.where(at, pos[:, :, None, None, :], X[:, None])  # (c, D, K, 4, 2)
            val = _soft_min(trial, pad, tau)  # (c, D)
            k = np.argmax(val, axis=1)
            best = val[np.arange(len(k)), k]
            up = best > cur + gain
            if not up.any():
                break
            g = np.flatnonzero(up)
            P[col.nodes[g]] = pos[g, k[g]]
            cur[g] = best[g]
            moved[g] = True
            X[g] = np.where(col.at[g][..., None], P[col.nodes[g]][:, None, None, :], X[g])
        step *= 0.5
    return moved.any()


def _minmax_smooth(P, quads, fixed, bad, bound, work, schedules=None, pattern=None):
    """Min-max smoothing of the free nodes of quads ``bad`` and of their neighbours.

    Gauss-Seidel sweeps, colour by colour, at the temperatures of each of
    ``_SCHEDULES``, from the given mesh or from the best so far: a warm soft
    minimum weighs all the poor corners and moves nodes jointly out of a
    stall, a cold one sharpens the worst; no one order wins everywhere. The
    sweep with the best true worst corner of the region is returned, or the
    first that reaches ``bound``, or the best when ``work`` is spent.
    """
    n = len(P)
    ptr, qid = _stars(quads, n)
    near = np.unique(quads[bad])
    ring = np.unique(np.concatenate([qid[ptr[v] : ptr[v + 1]] for v in near]))
    nodes = np.unique(quads[ring])
    nodes = nodes[~fixed[nodes]]
    if not len(nodes):
        return P
    region = np.unique(np.concatenate([qid[ptr[v] : ptr[v + 1]] for v in nodes]))
    mask = np.zeros(n, dtype=bool)
    mask[nodes] = True
    rq = quads[region]
    # the quads at the free nodes (``rq``) are all that colours them: the same colours
    colours = [_Colour(c, quads, ptr, qid, P) for c in color_nodes(rq, mask, work.kern) if len(c)]
    if work.kern is not None:
        return _minmax_compiled(P, colours, rq, bound, work, schedules or _SCHEDULES, pattern)
    best = (float(corner_jacobians(P, rq).min()), P.copy())
    start = P
    for from_best, schedule in schedules or _SCHEDULES:
        P = (best[1] if from_best else start).copy()
        for tau in schedule:
            stalled = 0
            for _ in range(_SWEEPS):
                moved = False
                for col in colours:
                    if work.spent:
                        break
                    moved |= _sweep_colour(P, col, tau, work, pattern)
                worst = float(corner_jacobians(P, rq).min())
                stalled = 0 if worst > best[0] + _GAIN else stalled + 1
                if worst > best[0]:
                    best = (worst, P.copy())
                if worst >= bound:
                    return P
                if work.spent:
                    return best[1]
                if not moved or stalled == _STALL:
                    break  # this temperature is done, or no longer helps the worst
    return best[1]


def _minmax_compiled(P, colours, rq, bound, work, schedules, pattern):
    """:func:`_minmax_smooth`'s sweeps in one call of ``_kernels_nb.minmax_smooth``.

    The same sweeps, node moves and work as the loop above (each colour's
    pattern search is ``minmax_sweep``, the worst corner computed as
    ``corner_jacobians`` does), without a Python round trip per colour and sweep.
    """
    halvings, gain = pattern or (_HALVINGS, _GAIN)
    count = np.array([len(c.nodes) for c in colours], dtype=np.int64)
    k = np.array([c.stars.shape[1] for c in colours], dtype=np.int64)
    col_node = np.concatenate([[0], np.cumsum(count)])
    col_star = np.concatenate([[0], np.cumsum(count * k)[:-1]])
    taus = np.array([t for _, sched in schedules for t in sched], dtype=np.float64)
    tau_ptr = np.concatenate([[0], np.cumsum([len(sched) for _, sched in schedules])])
    from_best = np.array([b for b, _ in schedules], dtype=np.bool_)
    out, work.left = work.kern.minmax_smooth(
        P,
        np.concatenate([c.nodes for c in colours]).astype(np.int64, copy=False),
        np.concatenate([c.stars.reshape(-1, 4) for c in colours]),
        np.concatenate([c.pad.reshape(-1) for c in colours]),
        np.concatenate([c.at.reshape(-1, 4) for c in colours]),
        np.concatenate([c.step0 for c in colours]),
        col_node.astype(np.int64), col_star.astype(np.int64), k,
        np.ascontiguousarray(rq, dtype=np.int64), from_best, taus, tau_ptr.astype(np.int64),
        _DIR, halvings, _TRIES, gain, _SWEEPS, _STALL, _GAIN, float(bound), float(work.left),
    )  # fmt: skip
    return out


def _flat_fixed_corners(P, quads, fixed, sj, bound):
    """Quads with an obtuse corner under ``bound`` at a fixed node (no motion splits it)."""
    Q = P[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    obtuse = (e1 * e2).sum(-1) < 0
    return np.flatnonzero((fixed[quads] & obtuse & (sj < bound)).any(1))


def _sharp_doublets(P, quads, fixed, bound):
    """Fixed nodes in two quads whose halves of the node's angle are under ``bound``.

    Such a node (a sharp corner that a pillow or a pipeline repair split) is
    better in one quad, if the whole angle is not blunter than 120° (``sin θ``
    then beats ``sin θ/2``). Returns ``(node, quad, quad)`` triples.
    """
    ptr, qid = _stars(quads, len(P))
    cnt = np.diff(ptr)
    out = []
    for b in np.flatnonzero(fixed & (cnt == 2)):
        q = qid[ptr[b] : ptr[b + 1]]  # its two quads, in order (as a scan of ``quads``)
        theta = 0.0
        for k in q:
            c = int(np.flatnonzero(quads[k] == b)[0])
            e1 = P[quads[k, (c + 1) % 4]] - P[b]
            e2 = P[quads[k, (c + 3) % 4]] - P[b]
            theta += np.arctan2(e1[0] * e2[1] - e1[1] * e2[0], e1 @ e2) % (2 * np.pi)
        if np.sin(theta / 2) < bound and theta < np.radians(120):
            out.append((int(b), int(q[0]), int(q[1])))
    return out


def _split_doublets(P, quads, h, fixed, which):
    """Give each node of ``which`` (``_sharp_doublets``) one quad: two quads become three.

    The two quads at the node ``B`` share its interior edge ``B-b`` and form
    the hexagon ``B z t b u w``; it is re-split into ``[w B z y]`` (the node's
    one quad), ``[y z t b]`` and ``[y b u w]`` around a new free node ``y``
    (placed at the mean of ``w``, ``z``, ``b``). The quads can start folded,
    which the min-max smoothing does not always undo (a pillowed sliver
    triangle of b3d_M6_screw stayed at -0.01), so the free nodes within two
    rings of the changed quads are first relaxed to the mean of their edge
    neighbours (``_relaxed``). Doublets that share a quad are split once.
    """
    P, quads, h, fixed = P.copy(), quads.copy(), h.copy(), fixed.copy()
    used, new_pts, new_h, extra = set(), [], [], []
    for B, q1, q2 in which:
        if q1 in used or q2 in used:
            continue
        r1 = np.roll(quads[q1], -int(np.flatnonzero(quads[q1] == B)[0]))
        r2 = np.roll(quads[q2], -int(np.flatnonzero(quads[q2] == B)[0]))
        if r1[1] == r2[3]:  # r1 = [B z t b] ends in the shared node, r2 = [B b u w]
            r1, r2 = r2, r1
        if r1[3] != r2[1]:
            continue  # not two quads sharing an edge at B
        z, t, b = r1[1], r1[2], r1[3]
        u, w = r2[2], r2[3]
        if len({int(B), int(z), int(t), int(b), int(u), int(w)}) < 6:
            continue
        y = len(P) + len(new_pts)
        new_pts.append((P[w] + P[z] + P[b]) / 3)
        new_h.append(h[b])
        quads[q1] = [w, B, z, y]
        quads[q2] = [y, z, t, b]
        extra.append([y, b, u, w])
        used |= {q1, q2}
    if not extra:
        return None
    P = np.vstack([P, np.array(new_pts)])
    h = np.concatenate([h, new_h])
    fixed = np.concatenate([fixed, np.zeros(len(new_pts), dtype=bool)])
    quads = np.vstack([quads, np.array(extra, dtype=quads.dtype)])
    changed = np.concatenate(
        [np.array(sorted(used)), len(quads) - len(extra) + np.arange(len(extra))]
    )
    return _relaxed(P, quads, fixed, changed), quads, h, fixed


def _relaxed(P, quads, fixed, changed, rings=2, sweeps=_RELAX):
    """``P``, the free nodes near quads ``changed`` moved to their edge neighbours' mean.

    The nodes of the quads within ``rings`` of them, in Jacobi sweeps; the
    nodes further out stay where they are.
    """
    ptr, qid = _stars(quads, len(P))
    region = np.asarray(changed)
    for _ in range(rings):
        nodes = np.unique(quads[region])
        region = np.unique(np.concatenate([qid[ptr[v] : ptr[v + 1]] for v in nodes]))
    move = np.unique(quads[region])
    move = move[~fixed[move]]
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    e = np.unique(np.sort(e, axis=1), axis=0)
    deg = np.bincount(e.ravel(), minlength=len(P)).astype(float)
    P = P.copy()
    for _ in range(sweeps):
        acc = np.zeros_like(P)
        np.add.at(acc, e[:, 0], P[e[:, 1]])
        np.add.at(acc, e[:, 1], P[e[:, 0]])
        P[move] = acc[move] / deg[move, None]
    return P


def _polished(P, quads, fixed, bound, work):
    """Min-max smoothing around the quads under ``bound``; returns ``P`` and the worst corner."""
    bad = np.flatnonzero(corner_jacobians(P, quads).min(1) < bound)
    if len(bad):
        P = _minmax_smooth(P, quads, fixed, bad, bound, work)
    return P, float(corner_jacobians(P, quads).min())


def _swapped(P, quads, fixed, bound, compiled=False, sj=None):
    """Valence swaps (``_swap``) on the edges at the nodes of the quads under ``bound``.

    ``compiled``: each pass in ``_kernels_nb.swap_pass`` (the same swaps);
    ``sj`` the corner scaled Jacobians if known.
    """
    bad = (corner_jacobians(P, quads) if sj is None else sj).min(1) < bound
    near = np.zeros(len(P), dtype=bool)
    near[quads[bad].ravel()] = True
    return swap_edges(P, quads, fixed, near=near, compiled=compiled)


def _swap_candidates(quads, bad):
    """Edge swaps at the edges of quads ``bad``: ``(q, r, two new quads)`` each.

    The two quads at an interior edge ``(u, v)`` form a hexagon
    ``H = [v, q2, q3, u, r2, r3]`` whose diagonal ``H0-H3`` the edge is; each
    of the other two diagonals gives two new quads, unless it is an edge
    already.
    """
    e = np.sort(np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    owner = np.tile(np.arange(len(quads)), 4)
    edges = {}
    for (u, v), q in zip(e.tolist(), owner.tolist()):
        edges.setdefault((u, v), []).append(q)
    out, seen = [], set()
    for q in bad:
        for k in range(4):
            u, v = int(quads[q, k]), int(quads[q, (k + 1) % 4])
            key = (min(u, v), max(u, v))
            pair = edges.get(key, [])
            if len(pair) != 2 or key in seen:
                continue
            seen.add(key)
            r = pair[0] if pair[1] == q else pair[1]
            qq = np.roll(quads[q], -k)  # u, v, q2, q3
            rr = np.roll(quads[r], -int(np.flatnonzero(quads[r] == v)[0]))  # v, u, r2, r3
            H = [int(qq[1]), int(qq[2]), int(qq[3]), int(qq[0]), int(rr[2]), int(rr[3])]
            if len(set(H)) < 6:
                continue
            for i in (1, 2):
                if (min(H[i], H[i + 3]), max(H[i], H[i + 3])) in edges:
                    continue
                new = np.array([[H[(j + t) % 6] for t in range(4)] for j in (i, i + 3)])
                out.append((int(q), int(r), new))
    return out


def _deficit(P, quads, bound):
    """The face's worst corner and its total shortfall under ``bound`` (over quads)."""
    q = corner_jacobians(P, quads).min(1)
    return float(q.min()), float(np.minimum(q - bound, 0.0).sum())


def _angle_swaps(P, quads, fixed, bound, work):
    """The one edge swap at the worst quads that most lowers the shortfall under ``bound``.

    Each candidate (``_swap_candidates``, at the ``_SWAP_QUADS`` worst quads)
    is made and its two quads briefly min-max smoothed; the best one, if it
    lowers the face's total shortfall under the bound without lowering its
    worst corner, is smoothed in full and returned as ``(worst, P, quads)``,
    else ``None``. Unlike ``_swap`` this counts angles, not valences, and may
    take a quad from a boundary node or give it one. Candidates whose new quads
    start folded are tried too, when none of the others gains: the smoothing may
    unfold them (as_ANC101's face 30, a 90° corner held by two quads, is mended
    by such a swap: 0.466 → 0.642).
    """
    q_min = corner_jacobians(P, quads).min(1)
    worst, deficit = float(q_min.min()), float(np.minimum(q_min - bound, 0.0).sum())
    bad = np.argsort(q_min)[:_SWAP_QUADS]
    bad = bad[q_min[bad] < bound]
    cands = _swap_candidates(quads, bad)
    folded = [corner_jacobians(P, new).min() <= 0 for _, _, new in cands]
    best = None
    for fold in (False, True):  # the candidates that start folded only if no other gains
        for (q, r, new), f in zip(cands, folded):
            if f != fold or work.spent:
                continue
            Qs = quads.copy()
            Qs[q], Qs[r] = new
            Ps = _minmax_smooth(P, Qs, fixed, np.array([q, r]), bound, work, _QUICK)
            w, d = _deficit(Ps, Qs, bound)
            if w > 0 and w >= worst - _GAIN and d > deficit + _GAIN:
                if best is None or d > best[0]:
                    best = (d, Ps, Qs)
        if best is not None:
            break
    if best is None:
        return None
    _, Ps, Qs = best
    Ps, w = _polished(Ps, Qs, fixed, bound, work)
    return w, Ps, Qs


def _region_loop(quads, region):
    """The boundary of quads ``region`` as one counter-clockwise loop of nodes, or ``None``.

    ``None`` unless the region is a disk: its boundary edges one simple cycle.
    """
    sub = quads[region]
    e = np.concatenate([sub[:, [k, (k + 1) % 4]] for k in range(4)])
    _, inv, cnt = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True, return_counts=True)
    nxt = {}
    for u, v in e[cnt[inv.ravel()] == 1].tolist():
        if u in nxt:
            return None  # the region touches itself at a node
        nxt[u] = v
    start = next(iter(nxt))
    loop, v = [start], nxt[start]
    while v != start and len(loop) <= len(nxt):
        loop.append(v)
        v = nxt.get(v, start)
    return np.array(loop) if len(loop) == len(nxt) else None  # one cycle, not two


def _rings_around(quads, seed, rings):
    """Quads ``seed`` and the ``rings`` layers of quads around them."""
    ptr, qid = _stars(quads, int(quads.max()) + 1)
    region = np.asarray(seed)
    for _ in range(rings):
        nodes = np.unique(quads[region])
        region = np.unique(np.concatenate([qid[ptr[v] : ptr[v + 1]] for v in nodes]))
    return region


def _resplit(P, quads, h, fixed, region, options):
    """Quads ``region`` replaced by the face pipeline's mesh of their boundary loop.

    The loop's nodes stay (the face's boundary nodes among them fixed, the
    others free again afterwards); the nodes inside the region are dropped and
    the new ones appended (``P[:n_fixed]`` keep their place). Returns ``P,
    quads, h, fixed`` and the indices of the new quads (the last ones), or
    ``None`` (no disk, or the pipeline failed on it).
    """
    from ._errors import CadquadError
    from ._face import mesh_face_loops
    from ._sizes import SizeFunction

    loop = _region_loop(quads, region)
    if loop is None or len(loop) < 4:
        return None
    X = P[loop]
    seg = float(np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1).mean())
    try:
        Ps, Qs, _ = mesh_face_loops([X], SizeFunction(seg), options=options)
    except CadquadError:
        return None
    k, n = len(loop), len(P)
    idx = np.concatenate([loop, n + np.arange(len(Ps) - k)])
    keep = np.ones(len(quads), dtype=bool)
    keep[region] = False
    Q2 = np.vstack([quads[keep], idx[Qs]])
    P2 = np.vstack([P, Ps[k:]])
    h2 = np.concatenate([h, np.full(len(Ps) - k, float(h[loop].mean()))])
    f2 = np.concatenate([fixed, np.zeros(len(Ps) - k, dtype=bool)])
    used = np.zeros(len(P2), dtype=bool)
    used[: len(fixed)] = fixed
    used[Q2.ravel()] = True
    new_id = np.cumsum(used) - 1
    fresh = np.arange(len(Q2) - len(Qs), len(Q2))
    return P2[used], new_id[Q2], h2[used], f2[used], fresh


#: how deep this thread is in re-splits: the pipeline's own worst pass on a region
#: does not re-split in turn (per thread: faces may be meshed by a thread pool)
_RESPLIT_DEPTH = threading.local()


def _resplit_depth() -> int:
    return getattr(_RESPLIT_DEPTH, "n", 0)


def _resplit_worst(best, bound, work, compiled):
    """Re-split regions around the worst quad (one to ``_RESPLIT_RINGS`` rings).

    Each region's loop is meshed by the face pipeline (no rings, retries or
    boundary trade; the largest region once more with its own worst pass),
    put in place and min-max smoothed with the loop's free nodes; the
    smallest region that reaches ``bound``, else the best one, is kept if the
    worst corner gains. ``best`` is ``(worst, P, quads, h, fixed)``; returns
    the same.
    """
    from ._face import FaceOptions

    # one pipeline per region (no retry variants, no boundary trade): a region is small;
    # its own worst pass (which costs more than the rest) only on the largest region
    plain = FaceOptions(
        rings=False, worst_pass=False, compiled=compiled, retry_guards=(), retry_weights=(),
        boundary_trade=False,
    )  # fmt: skip
    tries = [(r, plain) for r in range(1, _RESPLIT_RINGS + 1)]
    tries += [(r, replace(plain, worst_pass=True)) for r in range(1, _RESPLIT_RINGS + 1)][-1:]
    _RESPLIT_DEPTH.n = _resplit_depth() + 1
    try:
        for _ in range(_RESPLIT_ROUNDS):
            worst, Pc, Qc, hc, fc = best
            seed = [int(np.argmin(corner_jacobians(Pc, Qc).min(1)))]
            found = None
            for rings, opt in tries:
                if work.spent or (found is not None and found[0] >= bound):
                    break  # the smallest region that mends the face
                cand = _resplit(Pc, Qc, hc, fc, _rings_around(Qc, seed, rings), opt)
                if cand is None:
                    continue
                P2, Q2, h2, f2, fresh = cand
                # the rest of the face is as it was: only the new quads are smoothed
                P2 = _minmax_smooth(P2, Q2, f2, fresh, bound, work)
                w = float(corner_jacobians(P2, Q2).min())
                if w > worst + _GAIN and (found is None or w > found[0]):
                    found = (w, P2, Q2, h2, f2)
            if found is None:
                break
            best = found
            if best[0] >= bound:
                break
    finally:
        _RESPLIT_DEPTH.n -= 1
    return best


def improve_worst(P, quads, h, n_fixed, bound, sj=None, compiled=False):
    """Raise the quads under ``bound`` (see the module docstring); return ``P, quads, h``.

    ``P[:n_fixed]`` are the fixed boundary nodes; ``sj`` the corner scaled
    Jacobians of ``quads`` if already known. New nodes (pillows) get the size
    of the quad they come from; the caller re-evaluates the field if it moved
    nodes. Returns the inputs themselves when no quad is under the bound.
    The work is capped (``_WORK_BASE``): a face that spends it keeps the best
    mesh found until then. ``compiled``: the pattern search in numba (when
    installed) instead of the numpy reference.
    """
    if sj is None:
        sj = corner_jacobians(P, quads)
    if sj.min() >= bound:
        return P, quads, h
    fixed = np.zeros(len(P), dtype=bool)
    fixed[:n_fixed] = True
    kern = None
    if compiled:
        from ._kernels import get_kernels

        kern = get_kernels()
    cap = _WORK_BASE + _WORK_PER_QUAD * len(quads)
    work = _Work(cap * (_RESPLIT_INNER if _resplit_depth() else 1.0), kern)
    # candidates: the mesh as it is, with swaps near its bad quads, and with
    # its lone flat boundary corners pillowed (then swaps); each min-max
    # smoothed, the one with the best worst corner kept (ties: the plainer)
    cands = [(P, quads, h, fixed)]
    Q2 = _swapped(P, quads, fixed, bound, kern is not None, sj)
    if not np.array_equal(Q2, quads):
        cands.append((P, Q2, h, fixed))
    flat = _flat_fixed_corners(P, quads, fixed, sj, bound)
    if len(flat):
        P3, Q3, h3, f3 = pillow(P, quads, h, fixed, flat)
        cands.append((P3, _swapped(P3, Q3, f3, bound, kern is not None), h3, f3))
    doublets = _sharp_doublets(P, quads, fixed, bound)
    if doublets:
        split = _split_doublets(P, quads, h, fixed, doublets)
        if split is not None:
            cands.append(split)
    best = None
    for Pc, Qc, hc, fc in cands:
        Pc, worst = _polished(Pc, Qc, fc, bound, work)
        if best is None or worst > best[0] + _GAIN:
            best = (worst, Pc, Qc, hc, fc)
        if worst >= bound or work.spent:
            break
    # then angle swaps on the best, one at a time, while the shortfall drops
    for _ in range(_SWAP_ROUNDS):
        if best[0] >= bound or work.spent:
            break
        worst, Pc, Qc, hc, fc = best
        found = _angle_swaps(Pc, Qc, fc, bound, work)
        if found is None or found[0] < worst - _GAIN:
            break
        best = (*found, hc, fc)
    # last, a finer pattern search from the best (it keeps its best sweep, so it
    # cannot lose): a mesh stalled by the step floor or by the gain threshold
    if best[0] < bound and not work.spent:
        worst, Pc, Qc, hc, fc = best
        bad = np.flatnonzero(corner_jacobians(Pc, Qc).min(1) < bound)
        Pf = _minmax_smooth(Pc, Qc, fc, bad, bound, work, _FINE_SCHEDULES, _FINE)
        wf = float(corner_jacobians(Pf, Qc).min())
        if wf > worst:
            best = (wf, Pf, Qc, hc, fc)
    # last of all, the regions around the worst quad re-split by the face pipeline
    # (a budget of their own: the faces they mend have often spent the first)
    if best[0] < bound and not _resplit_depth():
        best = _resplit_worst(best, bound, _Work(_RESPLIT_WORK, kern), compiled)
    return best[1], best[2], best[3]
