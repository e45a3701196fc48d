"""Recursive splitting of a polygon into quadrilaterals (§2.3, §3.1-3.3).

The domain's boundary nodes are fixed. Holes are first joined to the outer
loop by *bridges*: splitting lines between two loops, chosen by the same
objective and with nodes placed by size. A bridge is walked twice, so the
merged loop is the paper's return segment (§2.3) with its twin nodes already
identified. Then the single loop is split recursively: for every loop the
acceptable lines between non-consecutive nodes are scored by eq. (1), the
best one receives nodes (eq. 11-14, 25) and the two parts are pushed on an
explicit stack (no recursion depth limit). Four-node loops are elements;
six-node loops are closed by §3.2.

Go-beyond-the-paper choices, all documented where they act:

* candidates are scored for all pairs at once (vectorised), then visibility
  is tested only for the best ones, in order, until one passes;
* a line whose four-node part would keep a flat (θ ≈ π) or cusp corner at a
  fixed boundary node is not acceptable: no later stage could repair it;
* lines within 5° of the boundary are not acceptable (they only make
  slivers); the constraint is relaxed if nothing else is left.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from ._boundary import place_by_size
from ._errors import MeshingError
from ._geom2d import KITE_MIN_SINE, kite_node, point_in_loop, signed_area
from ._linesize import SizeLattice, line_nodes
from ._objective import (
    CLOSURE_WEIGHTS_1,
    CLOSURE_WEIGHTS_2,
    GENERAL_WEIGHTS,
    Weights,
    closure_angle,
    length_ratio,
    node_score,
    placement_error,
    splitting_angle,
    structuring_index,
    symmetry,
)

__all__ = ["SplitOptions", "split_loops"]

log = logging.getLogger("cadquad")

TWO_PI = 2.0 * np.pi
#: fixed boundary nodes may not end as quad corners flatter than π minus this
FLAT_ANGLE_GUARD = float(np.deg2rad(30.0))
_BLOCK = 400_000  # candidate pairs scored per numpy pass (bounds memory)
#: a corner where a hole touches another loop sharper than this gets a kite quad
#: of its own (``_Splitter._pinch``): the tip's limit of ``_face`` (12°) is far
#: below the right angles of a kite; a coarser corner is left to the splitter
_PINCH_TIP = float(np.deg2rad(30.0))
#: ... and its two legs within this factor (as ``_face``'s tips): unequal legs
#: leave a sliver at the shorter leg's end
_PINCH_LEGS = 3.0
#: a loop corner sharper than this with no kite gets quads walked into it (``_walk_tips``)
_WALK_TIP = float(np.deg2rad(12.0))
#: ... each with no corner at b, t or m (nor left to the loop there) of a smaller sine
_WALK_MIN_SINE = 1e-3
#: ... tried at these convex combinations of b, t and their neighbours (1/12 steps)
_TIP_WEIGHTS = (
    np.array(
        [
            (i, j, k, 12 - i - j - k)
            for i in range(13)
            for j in range(13 - i)
            for k in range(13 - i - j)
        ],
        dtype=np.float64,
    )[1:-1]
    / 12.0
)
#: ... and at these ``tip + a (b - tip) + c (t - tip)``, beyond ``b t`` (1/16 steps)
_TIP_CONE = np.array(
    [(a, c) for a in np.arange(25) / 16 for c in np.arange(25) / 16 if 1 < a + c <= 2.5]
)
#: boundary nodes of two loops this close (relative to the face's extent) are one point
_SHARED = 1e-9
#: score every hole against the whole merged loop every round (the definition the
#: incremental update of ``_Splitter.merge_holes`` reproduces; for its test)
_REFRESH_EVERY_ROUND = False


@dataclass
class _Scored:
    """Eq. (1) of bridges from some merged positions (rows) to a hole's nodes."""

    obj: np.ndarray
    strict: np.ndarray
    loose: np.ndarray


@dataclass
class _BridgeState:
    """A hole's best visible bridge ``(obj, merged position, hole node)`` and its number
    of strict pairs (a lower bound after joins it did not look at: still > 0 when so)."""

    best: tuple | None
    n_strict: int


@dataclass(frozen=True)
class SplitOptions:
    """Options of the splitter.

    Attributes
    ----------
    weights : Weights
        Eq. (1) weights for general subdomains (paper: 0.52, 0.17, 0, 0.17, 0.14).
    closure_weights : tuple of Weights
        The two loops of the six-node closure (§3.2).
    min_line_angle : float
        Smallest angle between a splitting line and the boundary (radians here;
        every angle keyword of :func:`cadquad.mesh` is in degrees).
    flat_angle_guard : float
        A fixed boundary node may not end as a quad corner whose angle is
        within this of π or of 0 (30°: such a corner has scaled Jacobian at
        least 0.5, and no smoothing could improve it since the node is fixed).
    max_loops : int
        Cap on processed loops (a guard against runaway splitting).
    """

    weights: Weights = GENERAL_WEIGHTS
    closure_weights: tuple = (CLOSURE_WEIGHTS_1, CLOSURE_WEIGHTS_2)
    min_line_angle: float = np.deg2rad(5.0)
    flat_angle_guard: float = FLAT_ANGLE_GUARD
    max_loops: int = 50_000_000


@dataclass
class _Nodes:
    """Growable node store: coordinates, sizes, flags and edge degree."""

    xy: np.ndarray
    h: np.ndarray
    fixed: np.ndarray
    degree: np.ndarray
    n: int = 0
    quads: list = field(default_factory=list)

    @classmethod
    def from_boundary(cls, xy: np.ndarray, h: np.ndarray) -> _Nodes:
        cap = max(64, 4 * len(xy))
        store = cls(
            xy=np.empty((cap, 2)),
            h=np.empty(cap),
            fixed=np.zeros(cap, dtype=bool),
            degree=np.zeros(cap, dtype=np.int64),
        )
        store.add(xy, h, fixed=True)
        return store

    def add(self, xy: np.ndarray, h: np.ndarray, fixed: bool = False) -> np.ndarray:
        k = len(xy)
        if self.n + k > len(self.h):
            cap = max(2 * len(self.h), self.n + k)
            for name in ("xy", "h", "fixed", "degree"):
                old = getattr(self, name)
                new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        n0 = self.n
        self.xy[n0 : n0 + k] = xy
        self.h[n0 : n0 + k] = h
        self.fixed[n0 : n0 + k] = fixed
        self.degree[n0 : n0 + k] = 2
        self.n += k
        return np.arange(n0, n0 + k)


#: the C library's atan2, element by element: numpy's own arctan2 (SIMD) differs
#: from it in the last bit for about 7 % of arguments, and the compiled kernels
#: (numba) call the C library; near-equal candidate lines would then be ranked
#: apart differently by the two paths, which must make the same mesh
_libm_atan2 = np.frompyfunc(math.atan2, 2, 1)


def _ccw_angle(ux, uy, vx, vy):
    """Counter-clockwise angle from u to v in [0, 2π)."""
    a = _libm_atan2(ux * vy - uy * vx, ux * vx + uy * vy)
    a = np.asarray(a, dtype=np.float64)
    return np.where(a < 0, a + TWO_PI, a)


def _loop_frame(X: np.ndarray):
    """Edge vectors and interior angles of a loop whose interior is on the left."""
    nxt = np.roll(X, -1, axis=0) - X
    prv = np.roll(X, 1, axis=0) - X
    theta = _ccw_angle(nxt[:, 0], nxt[:, 1], prv[:, 0], prv[:, 1])
    # a repeated point (a bridge end walked twice) has a zero edge on neither
    # side; a zero-length edge would be a degenerate loop and is caught earlier
    return nxt, prv, theta


def _segments_blocked(P, Q, pid, qid, A, B, aid, bid) -> np.ndarray:
    """For each candidate segment P-Q, True if it crosses or touches a loop edge A-B.

    Edges that share a node id with the candidate's ends are ignored (the
    wedge test at the ends decides those). Touching a loop node in the
    segment's interior blocks it: the line would pass through a boundary node.
    """
    d = Q - P  # (K, 2)
    L2 = (d * d).sum(1)
    tol = 1e-12 * L2[:, None]
    ax = A[None, :, 0] - P[:, None, 0]
    ay = A[None, :, 1] - P[:, None, 1]
    bx = B[None, :, 0] - P[:, None, 0]
    by = B[None, :, 1] - P[:, None, 1]
    o1 = d[:, None, 0] * ay - d[:, None, 1] * ax
    o2 = d[:, None, 0] * by - d[:, None, 1] * bx
    e = B - A
    px = P[:, None, 0] - A[None, :, 0]
    py = P[:, None, 1] - A[None, :, 1]
    qx = Q[:, None, 0] - A[None, :, 0]
    qy = Q[:, None, 1] - A[None, :, 1]
    o3 = e[None, :, 0] * py - e[None, :, 1] * px
    o4 = e[None, :, 0] * qy - e[None, :, 1] * qx
    cross = ((o1 > tol) & (o2 < -tol) | (o1 < -tol) & (o2 > tol)) & (
        (o3 > 0) & (o4 < 0) | (o3 < 0) & (o4 > 0)
    )
    # an edge end lying on the open segment
    ta = (ax * d[:, None, 0] + ay * d[:, None, 1]) / L2[:, None]
    touch = (np.abs(o1) <= np.sqrt(tol) * np.sqrt(L2)[:, None]) & (ta > 1e-9) & (ta < 1 - 1e-9)
    shared = (
        (aid[None, :] == pid[:, None])
        | (aid[None, :] == qid[:, None])
        | (bid[None, :] == pid[:, None])
        | (bid[None, :] == qid[:, None])
    )
    touch_a_shared = aid[None, :] == pid[:, None]
    touch_a_shared |= aid[None, :] == qid[:, None]
    return (((cross) & ~shared) | (touch & ~touch_a_shared)).any(1)


def _nstar_endpoints(L, hi, hj):
    """Eq. (26) with the sizes at the two ends: the sides a line needs."""
    dh = hj - hi
    flat = np.abs(dh) <= 1e-9 * np.maximum(hi, hj)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(flat, 2.0 * L / (hi + hj), L / dh * np.log(hj / hi))


def _parity_n(nstar, parity, nmin):
    """Nearest integer to ``n*`` of the given parity, at least ``nmin`` (§2.3, §3.3)."""
    n = parity + 2 * np.rint((nstar - parity) / 2.0)
    nmin = nmin + ((nmin - parity) % 2)
    return np.maximum(n, nmin).astype(np.int64)


def _six_choice(X, H, fixed, deg, guard, cw1, cw2):
    """Six-node closure decision (§3.2): ``(1, i)`` diagonal i -> i+3, ``(2, i)``
    three quads around a new node joined to i, i+2, i+4, ``(0, -1)`` none.

    First loop: the three diagonals with eq. (10) and the first weights;
    second loop, if no diagonal gives two acceptable quads: the line i -> i+2
    with one new node (the second weights), closed at once by the lines from
    that node to i+4 (leaving the hexagon [i+2 .. i, m] to a later closure
    could miss m and leave it shared by two quads only, a node no smoothing
    can place). ``cw1``, ``cw2``: the two loops' weights (angle, structure,
    placement). Reference of ``_kernels_nb.six_choice``.
    """
    nx, pv, th = _loop_frame(X)
    bad = fixed & ((th > np.pi - guard) | (th < guard))
    sc = node_score(th, fixed, deg + 1)
    flat = np.pi - guard

    def angles(i, j):
        d = X[j] - X[i]
        a1 = _ccw_angle(nx[i, 0], nx[i, 1], d[0], d[1])
        a3 = _ccw_angle(nx[j, 0], nx[j, 1], -d[0], -d[1])
        return a1, th[i] - a1, a3, th[j] - a3, np.hypot(d[0], d[1])

    best, best_i = np.inf, -1
    for i in range(3):
        j = i + 3
        a1, a2, a3, a4, L = angles(i, j)
        if min(a1, a2, a3, a4) <= 0:
            continue
        if bad[(i + 1) % 6] or bad[(i + 2) % 6] or bad[(j + 1) % 6] or bad[(j + 2) % 6]:
            continue
        if (fixed[i] and max(a1, a2) > flat) or (fixed[j] and max(a3, a4) > flat):
            continue
        nstar = _nstar_endpoints(L, H[i], H[j])
        obj = (
            cw1[0] * closure_angle(a1, a2, a3, a4)
            + cw1[1] * structuring_index(sc[i], sc[j])
            + cw1[2] * placement_error(nstar, 1)
        )
        if obj < best:
            best, best_i = obj, i
    if best_i >= 0:
        return 1, best_i
    for i in range(6):
        j = (i + 2) % 6
        a1, a2, a3, a4, L = angles(i, j)
        if min(a1, a2, a3, a4) <= 0 or bad[(i + 1) % 6] or bad[(i + 3) % 6] or bad[(i + 5) % 6]:
            continue
        nstar = _nstar_endpoints(L, H[i], H[j])
        obj = (
            cw2[0] * closure_angle(a1, a2, a3, a4)
            + cw2[1] * structuring_index(sc[i], sc[j])
            + cw2[2] * placement_error(nstar, 2)
        )
        if obj < best:
            best, best_i = obj, i
    if best_i >= 0:
        return 2, best_i
    return 0, -1


def _parity_n_scalar(nstar: float, parity: int, nmin: int) -> int:
    """Scalar :func:`_parity_n`."""
    n = parity + 2 * float(np.rint((nstar - parity) / 2.0))
    nmin = nmin + ((nmin - parity) % 2)
    return int(max(n, nmin))


#: splits in a row that leave a part as large as its loop before only shrinking ones count
_STALL = 8
# past _STALL only shrinking splits are taken, so a lineage that still does not
# shrink is ring closures inside ring closures: a subdomain no line can split,
# which would otherwise shrink toward a point forever
_RINGS = 2 * _STALL


def _check_stall(nodes, lp, stall: int) -> None:
    if stall > _RINGS:
        raise MeshingError(
            f"a subdomain of {len(lp)} nodes found no acceptable splitting line through "
            f"{stall - _STALL} ring closures",
            where=nodes.xy[lp].copy(),
        )


class _Splitter:
    def __init__(self, nodes: _Nodes, size, options: SplitOptions, kernels=None, lattice=None):
        self.nodes = nodes
        self.size = size
        self.lattice = lattice
        self.walk = False  # horn mode (split_loops' ``walked``): _walk_tips and strict kites
        self.walked: list[int] = []  # nodes added by _walk_tips
        self._lchar = None  # eq. (4)'s length scale while holes are joined
        self._hole_frames: dict = {}  # per unjoined hole (by its first node): _hole_frame
        self.opt = options
        self.kernels = kernels
        w = options.weights
        self._w = np.array([w.angle, w.structure, w.placement, w.length, w.symmetry])
        c1, c2 = options.closure_weights
        self._cw1 = np.array([c1.angle, c1.structure, c1.placement])
        self._cw2 = np.array([c2.angle, c2.structure, c2.placement])

    # -- node placement on a chosen line (§3.3, appendix) --------------------
    def _line_nstar(self, p, q, hp, hq):
        L = float(np.hypot(q[0] - p[0], q[1] - p[1]))
        if self.size.constant is not None:
            return None, None, L / self.size.constant
        m = int(np.clip(np.ceil(4.0 * L / min(hp, hq)), 1, 256))
        if self.size.constant is not None or m <= 1:
            s = np.array([0.0, L])
            h = np.array([hp, hq])
        else:
            t = np.linspace(0.0, 1.0, m + 1)
            pts = p + (q - p) * t[1:-1, None]
            h = np.concatenate([[hp], self.size(pts), [hq]])
            s = t * L
        from ._boundary import inverse_size_integral

        return s, h, float(inverse_size_integral(s, h)[-1])

    def _place(self, p, q, s, h, n):
        """New node coordinates and sizes on segment p-q (n sides, n-1 nodes)."""
        if n <= 1:
            return np.empty((0, 2)), np.empty(0)
        if s is None:  # constant size: equal sides
            t = np.arange(1, n) / n
            return p + (q - p) * t[:, None], np.full(n - 1, self.size.constant)
        L = s[-1]
        sk = place_by_size(s, h, n)[1:-1]
        xy = p + (q - p) * (sk / L)[:, None]
        hk = np.interp(sk, s, h)
        return xy, hk

    # -- bridges between loops (return segments, §2.3) ------------------------
    def merge_holes(self, loops: list[np.ndarray]) -> np.ndarray:
        """Join the holes to the outer loop one at a time by their best bridge.

        Each round joins the hole whose best visible bridge (eq. 1 over node
        pairs, §2.3) is the best of all. A join changes the merged loop only
        around the bridge: the two ends' angles, the new nodes, the joined
        hole's nodes (now candidates for the others) and two more blocking
        edges. So each remaining hole keeps its best bridge and is only
        scored against the changed stretch of the loop; it is re-scored
        whole only when its bridge ended at the changed end, is crossed by
        the new bridge, or its strict/loose angle mode flips. The result is
        the one of scoring every hole afresh every round
        (``_REFRESH_EVERY_ROUND``, for the test), at a cost linear in the
        holes instead of cubic (a plate with 100 holes: 78 s before).
        """
        merged, holes = self._join_touching(loops)
        merged = self._walk_tips(merged)
        holes = [self._walk_tips(h) for h in holes]
        if not holes:
            return merged
        # eq. (4)'s length scale: the outer loop's box, which holds every other node
        self._lchar = float(np.hypot(*np.ptp(self.nodes.xy[merged], axis=0)))
        self._hole_frames = {}
        ea, eb = self._edges(merged, holes)
        frame = self._merged_frame(merged)
        states = [self._bridge_state(merged, frame, hole, (ea, eb)) for hole in holes]
        while holes:
            best = None
            for hi, st in enumerate(states):
                if st.best is not None and (best is None or st.best[0] < best[0]):
                    best = (st.best[0], hi)
            if best is None:
                raise MeshingError(
                    "could not join a hole to the outer boundary: no visible line between them"
                )
            hi = best[1]
            hole, st = holes.pop(hi), states.pop(hi)
            _, ia, ib = st.best
            # the stretch that changes: node a, the bridge (on the segment a-b) and
            # the joined hole; holes whose every pair with it scores worse than
            # their bridge need not look at it (``_far``)
            xy = self.nodes.xy
            pts = np.vstack([xy[hole], xy[merged[ia]][None, :]])
            rbox = (pts.min(0), pts.max(0))
            # node a may already be on the loop twice (a bridge node): its degree
            # grows, so every position it holds is scored anew
            stale = np.flatnonzero(merged == merged[ia])
            far = [self._far(s_, h, rbox) for s_, h in zip(states, holes)]
            old_a = [None if f else _Scored(*self._score_rows(merged, frame, stale, h))
                     for f, h in zip(far, holes)]  # fmt: skip
            merged, bridge = self._join(merged, hole, ia, ib)
            a_new = np.concatenate([[merged[ia]], bridge, [hole[ib]]])
            ea = np.concatenate([ea, a_new[:-1]])
            eb = np.concatenate([eb, a_new[1:]])
            frame = self._merged_frame(merged)
            if _REFRESH_EVERY_ROUND:
                states = [self._bridge_state(merged, frame, h, (ea, eb)) for h in holes]
                continue
            # the stretch [a, bridge, hole cycle (its first node twice), bridge back, a]
            # replaced position ia: later positions moved by `grown`
            grown = 2 + 2 * len(bridge) + len(hole)
            others = stale[stale != ia]
            moved = np.where(others > ia, others + grown, others)
            rows = np.union1d(np.arange(ia, ia + grown + 1), moved)
            seg = (a_new[:-1], a_new[1:])
            for k, h in enumerate(holes):
                states[k] = self._updated_state(
                    states[k], merged, frame, h, (ea, eb), seg, (ia, stale), grown, rows, old_a[k]
                )
        return merged

    def _join_touching(self, loops: list[np.ndarray]):
        """Join the loops that share a node with no bridge: ``(merged, holes)`` left.

        A hole tangent to the outer boundary (or to another hole) meets it at
        a node both loops hold (a CAD vertex: the same point twice in the
        input; points within ``_SHARED`` of the extent are the same). No
        bridge can go there (a line of zero length), and any other bridge
        leaves two cusps pinched at that node, which no splitting line can
        cut apart: the splitter stalled in ring closures. So such loops are
        joined *at* the shared node, a bridge of zero length (beyond the
        paper; ``_pinch``: the joined loop walks the point twice, and its two
        sharp corners there get a kite quad each). A group of holes touching
        one another but not the outer loop becomes one hole so joined,
        bridged as one. Loops without shared nodes are returned unchanged.
        """
        xy = self.nodes.xy
        owner = np.concatenate([np.full(len(lp), k) for k, lp in enumerate(loops)])
        ids = np.concatenate(loops)
        # shared: equal to _SHARED of the loops' extent (cells of that side; a pair
        # straddling a cell's side, at that distance apart, is missed)
        X = xy[ids]
        tol = _SHARED * max(float(np.hypot(*np.ptp(X, axis=0))), np.finfo(float).tiny)
        cell = np.floor((X - X.min(0)) / tol)
        _, inv, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        pairs = []  # (x, y): indices into ids of two loops' copies of one point
        for g in np.flatnonzero(counts > 1):
            at = np.flatnonzero(inv == g)
            for x in at[1:]:
                if owner[x] != owner[at[0]]:
                    pairs.append((int(at[0]), int(x)))
        if not pairs:
            return loops[0], list(loops[1:])
        host = list(range(len(loops)))  # the loop each loop was joined into
        joined = [np.asarray(lp) for lp in loops]

        def root(k):
            while host[k] != k:
                k = host[k]
            return k

        changed = True
        while changed:  # a hole may touch a hole joined in a later pass
            changed = False
            for x, y in pairs:
                kx, ky = root(owner[x]), root(owner[y])
                if kx == ky:
                    continue
                kx, ky = min(kx, ky), max(kx, ky)  # the outer loop (0) hosts its group
                u, v = (ids[x], ids[y]) if root(owner[x]) == kx else (ids[y], ids[x])
                joined[kx] = self._pinch(joined[kx], joined[ky], u, v)
                host[ky] = kx
                changed = True
        groups = [joined[k] for k in range(len(loops)) if host[k] == k]
        return groups[0], groups[1:]

    def _pinch(self, H, K, u, v):
        """Loop ``K`` joined into loop ``H`` at their shared point (node ``u`` of H, ``v`` of K).

        The joined loop walks H up to ``u``, K from after ``v`` round to
        before it, then the shared point again and the rest of H. Each of the
        two walks has one of the corners between the loops there, sharp at a
        tangency (about h / 2R). A sharp one (under ``_PINCH_TIP``, legs
        within a factor ``_PINCH_LEGS``) gets a kite quad of its own, as ``_face``'s sharp
        tips do: ``[b, tip, t, m]``, right-angled at its legs' ends ``b`` and
        ``t``, with the new node ``m`` on the bisector walked in the tip's
        place; the first walk's tip is ``u``, the second's ``v`` (each
        boundary node in one quad). With a kite at either, the joined loop
        no longer touches itself. With none it walks ``u`` twice, as a
        bridge's end, and ``v`` is in no quad (its point stays).
        """
        nodes = self.nodes
        ia = int(np.flatnonzero(H == u)[0])
        ib = int(np.flatnonzero(K == v)[0])
        Kc = np.concatenate([K[ib + 1 :], K[:ib]])
        out = np.concatenate([H[: ia + 1], Kc, [v], H[ia + 1 :]])
        at2 = ia + 1 + len(Kc)
        kites = 0
        for pos, tip in ((ia, u), (at2, v)):
            b, t = out[pos - 1], out[(pos + 1) % len(out)]
            m = self._kite(b, tip, t)
            if m is None:
                continue
            node = nodes.add(m[None, :], np.array([0.5 * (nodes.h[b] + nodes.h[t])]), fixed=True)
            nodes.quads.append(np.array([b, tip, t, node[0]]))
            out[pos] = node[0]
            kites += 1
        if kites == 0:  # a pinch: both walks through u, its fourth edge
            out[at2] = u
            nodes.degree[u] += 2
        return out

    def _kite(self, b, tip, t):
        """The kite node of the corner ``b``-``tip``-``t`` (interior on the left), or None."""
        xy = self.nodes.xy
        nxt, prv = xy[t] - xy[tip], xy[b] - xy[tip]
        ang = float(_ccw_angle(nxt[0], nxt[1], prv[0], prv[1]))
        if not 0 < ang < _PINCH_TIP:
            return None
        return kite_node(xy[tip], nxt, prv, ang, _PINCH_LEGS, KITE_MIN_SINE if self.walk else 0.0)

    def _walk_tips(self, lp):
        """Quads walked into the sharp corners of a loop, one corner at a time (beyond the paper).

        A corner sharper than ``_WALK_TIP`` that has no kite (``_face._sharp_tips``,
        :meth:`_pinch`: legs more than 3x apart, or a spike into a 0° corner whose
        kite would be flat) is a thin horn, narrower than the size along its first
        segments, and the splitter's lines there cross it at grazing angles that
        no smoothing untangles. So the corner ``tip`` between ``b`` and ``t`` gets
        the quad ``[b, tip, t, m]`` with a new fixed node ``m`` walked in its place
        (:meth:`_tip_node`), as a kite does; where ``b`` or ``t`` is then a sharp
        corner in turn, it gets the next quad, so a horn is filled from its tip by
        a row of quads. The node count, and its parity, are kept.
        """
        lp = np.asarray(lp).copy()
        N = len(lp)
        if N < 6 or not self.walk:
            return lp
        nodes = self.nodes
        tried = set()
        for _ in range(2 * N):
            _, _, th = _loop_frame(nodes.xy[lp])
            walked = False
            for k in np.argsort(th, kind="stable"):
                if th[k] >= _WALK_TIP:
                    break
                if (int(lp[k]), int(lp[k - 1]), int(lp[(k + 1) % N])) in tried:
                    continue
                tried.add((int(lp[k]), int(lp[k - 1]), int(lp[(k + 1) % N])))
                m = self._tip_node(lp, int(k))
                if m is None:
                    continue
                b, tip, t = lp[k - 1], lp[k], lp[(k + 1) % N]
                node = nodes.add(m[None, :], np.array([0.5 * (nodes.h[b] + nodes.h[t])]), True)
                nodes.quads.append(np.array([b, tip, t, node[0]]))
                lp[k] = node[0]
                self.walked.append(int(node[0]))
                walked = True
                break
            if not walked:
                break
        return lp

    def _tip_node(self, lp, k):
        """The fourth node ``m`` of the quad ``[b, tip, t, m]`` at the sharp corner ``k``.

        Tried at the points ``_TIP_WEIGHTS`` of the hull of ``b``, ``t`` and their
        own neighbours, at the points ``_TIP_CONE`` of the corner's own wedge beyond
        ``b t`` (at a reflex ``b`` next to a 0° tip only a sliver of it is left, by
        ``t``), and at the kite node when there is one: the candidate whose
        quad's corners at ``b``, ``t`` and ``m``, and the corners left to the loop at
        ``b`` and ``t``, have the best worst sine, neither line ``b m``, ``t m``
        crossing the loop, nor any loop node inside the quad. None if none is valid.
        """
        xy = self.nodes.xy
        N = len(lp)
        bp, b, tip, t, tn = (lp[(k + d) % N] for d in (-2, -1, 0, 1, 2))
        cand = list(_TIP_WEIGHTS @ xy[[b, t, bp, tn]])
        cand += list(xy[tip] + _TIP_CONE @ np.array([xy[b] - xy[tip], xy[t] - xy[tip]]))
        nxt, prv = xy[t] - xy[tip], xy[b] - xy[tip]
        ang = float(_ccw_angle(nxt[0], nxt[1], prv[0], prv[1]))
        kite = kite_node(xy[tip], nxt, prv, ang, _PINCH_LEGS) if 0 < ang < np.pi / 2 else None
        if kite is not None:
            cand.append(kite)
        M = np.array(cand)

        # the quad's corners at b, t, m and the loop's new corners at b and t (sines)
        def sines(p, q, r):  # corner at q, from q->r counter-clockwise to q->p
            u, v = r - q, p - q
            cr = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
            return cr / np.maximum(np.hypot(*u.T) * np.hypot(*v.T), 1e-300)

        Pb, Pt, Pbp, Ptn, Ptip = (np.broadcast_to(xy[i], M.shape) for i in (b, t, bp, tn, tip))
        q_b, q_t, q_m = sines(M, Pb, Ptip), sines(Ptip, Pt, M), sines(Pt, M, Pb)
        l_b = np.where(_ccw_angle(*(M - Pb).T, *(Pbp - Pb).T) < np.pi, sines(Pbp, Pb, M), 1.0)
        l_t = np.where(_ccw_angle(*(Ptn - Pt).T, *(M - Pt).T) < np.pi, sines(M, Pt, Ptn), 1.0)
        score = np.minimum.reduce([q_b, q_t, q_m, l_b, l_t])
        ea, eb = lp, np.roll(lp, -1)
        A, B = xy[ea], xy[eb]
        for c in np.argsort(-score, kind="stable"):
            if score[c] <= _WALK_MIN_SINE:
                return None
            m = M[c]
            ends = np.array([xy[b], xy[t]])
            ids = np.array([b, t])
            mid = np.array([-1, -1])
            if self._blocked(ends, np.array([m, m]), ids, mid, A, B, ea, eb).any():
                continue
            quad = np.array([xy[b], xy[tip], xy[t], m])
            lo, hi = quad.min(0), quad.max(0)
            near = np.flatnonzero(((A >= lo) & (A <= hi)).all(1))
            near = near[~np.isin(lp[near], [b, tip, t])]
            if len(near) and any(point_in_loop(A[i], quad) for i in near):
                continue
            return m
        return None

    def _blocked(self, *args):
        if self.kernels is not None:
            return self.kernels.segments_blocked(*args)
        return _segments_blocked(*args)

    def _edges(self, merged, holes):
        loops = [merged] + holes
        a = np.concatenate(loops)
        b = np.concatenate([np.roll(lp, -1) for lp in loops])
        return a, b

    def _merged_frame(self, merged):
        """Per position of the merged loop: edge vectors, angle and eq. (6) node score."""
        X = self.nodes.xy[merged]
        nx, _, th = _loop_frame(X)
        sc = node_score(th, self.nodes.fixed[merged], self.nodes.degree[merged] + 1)
        return nx, th, sc

    def _score_rows(self, merged, frame, rows, hole):
        """Eq. (1) of the bridges from merged positions ``rows`` to every node of ``hole``.

        Returns ``(obj, strict, loose)``, each (len(rows), len(hole)): the
        objective, and whether every angle of the split clears the minimum
        line angle (strict) or is merely positive (loose).
        """
        xy = self.nodes.xy
        nxa, tha, sca = frame
        Xa, Xb = xy[merged[rows]], xy[hole]
        nxb, thb, sc_b = self._hole_frame(hole)
        lchar = self._lchar
        w = self.opt.weights
        m = self.opt.min_line_angle
        na, nb = len(rows), len(hole)
        obj = np.empty(na * nb)
        strict = np.zeros(na * nb, dtype=bool)
        loose = np.zeros(na * nb, dtype=bool)
        # scored in blocks of rows: only the objective and two flags per pair are kept
        step = max(1, _BLOCK // max(nb, 1))
        jj = np.arange(nb)
        for r0 in range(0, na, step):
            ii = np.arange(r0, min(na, r0 + step))
            I = np.repeat(ii, nb)
            J = np.tile(jj, len(ii))
            R = rows[I]
            d = Xb[J] - Xa[I]
            L = np.hypot(d[:, 0], d[:, 1])
            a1 = _ccw_angle(nxa[R, 0], nxa[R, 1], d[:, 0], d[:, 1])
            a3 = _ccw_angle(nxb[J, 0], nxb[J, 1], -d[:, 0], -d[:, 1])
            a2 = tha[R] - a1
            a4 = thb[J] - a3
            sl = slice(r0 * nb, r0 * nb + len(I))
            strict[sl] = (a1 > m) & (a2 > m) & (a3 > m) & (a4 > m) & (L > 0)
            loose[sl] = (a1 > 0) & (a2 > 0) & (a3 > 0) & (a4 > 0) & (L > 0)
            obj[sl] = (
                w.angle * splitting_angle(a1, a2, a3, a4)
                + w.structure * structuring_index(sca[R], sc_b[J])
                + w.length * length_ratio(L, lchar)
            )
        return obj.reshape(na, nb), strict.reshape(na, nb), loose.reshape(na, nb)

    def _hole_frame(self, hole):
        """A hole's edge vectors, angles and node scores: fixed until it is joined."""
        key = int(hole[0])
        if key not in self._hole_frames:
            nxb, _, thb = _loop_frame(self.nodes.xy[hole])
            sc_b = node_score(thb, self.nodes.fixed[hole], self.nodes.degree[hole] + 1)
            self._hole_frames[key] = (nxb, thb, sc_b)
        return self._hole_frames[key]

    def _first_visible(self, merged, rows, hole, scored, strict_mode, edges):
        """``(obj, position, j)`` of the best pair not crossing ``edges``, or None.

        Pairs are ranked by objective, then by merged position and hole node
        (the order of a stable sort of the row-major table).
        """
        obj = np.where(scored.strict if strict_mode else scored.loose, scored.obj, np.inf).ravel()
        nb = len(hole)
        order = np.argsort(obj, kind="stable")
        xy = self.nodes.xy
        ea, eb = edges
        for start in range(0, len(order), 64):
            blk = order[start : start + 64]
            blk = blk[np.isfinite(obj[blk])]
            if not len(blk):
                return None
            pid, qid = merged[rows[blk // nb]], hole[blk % nb]
            blocked = self._blocked(xy[pid], xy[qid], pid, qid, xy[ea], xy[eb], ea, eb)
            free = np.flatnonzero(~blocked)
            if len(free):
                k = blk[free[0]]
                return float(obj[k]), int(rows[k // nb]), int(k % nb)
        return None

    def _bridge_state(self, merged, frame, hole, edges) -> _BridgeState:
        """A hole's best bridge to the whole merged loop, and its count of strict pairs."""
        rows = np.arange(len(merged))
        sc = _Scored(*self._score_rows(merged, frame, rows, hole))
        n_strict = int(sc.strict.sum())
        return _BridgeState(self._first_visible(merged, rows, hole, sc, n_strict > 0, edges),
                            n_strict)  # fmt: skip

    def _far(self, st: _BridgeState, hole, rbox) -> bool:
        """Whether no pair of ``hole`` with the box ``rbox`` can score as well as its bridge.

        Eq. (1)'s terms are non-negative and the structuring index is at least
        0.04 (Table 1's scores are at least 4), so a pair of length ``L``
        scores at least ``0.04 w_structure + w_length L / l_char``. A hole in
        strict mode with more strict pairs than two stale rows (node a's
        positions) can hold stays in it.
        """
        w = self.opt.weights
        if st.best is None or st.n_strict <= 2 * len(hole) or min(w.structure, w.length) < 0:
            return False
        X = self.nodes.xy[hole]
        gap = np.maximum(np.maximum(rbox[0] - X.max(0), X.min(0) - rbox[1]), 0.0)
        floor = 0.04 * w.structure + w.length * float(np.hypot(*gap)) / self._lchar
        return floor > st.best[0] + 1e-12

    def _updated_state(self, st, merged, frame, hole, edges, seg, at, grown, rows, old_a):
        """``st`` after a join at merged position ``ia``; ``at = (ia, stale)``.

        ``stale``: the old positions of node ``a`` (its degree changed), now
        among ``rows``, the positions to score anew. ``old_a``: the old scores
        of ``stale``, or None for a far hole (``_far``), which keeps its bridge
        and a lower bound of its strict pairs (each stale row held at most one
        per hole node).
        """
        ia, stale = at
        best = st.best
        if best is not None and best[1] in stale:
            return self._bridge_state(merged, frame, hole, edges)
        if best is not None:
            pos = best[1] + grown if best[1] > ia else best[1]
            best = (best[0], pos, best[2])
            xy = self.nodes.xy
            p, q = np.array([merged[pos]]), np.array([hole[best[2]]])
            sa, sb = seg
            if self._blocked(xy[p], xy[q], p, q, xy[sa], xy[sb], sa, sb)[0]:
                return self._bridge_state(merged, frame, hole, edges)
        if old_a is None:
            lower = st.n_strict - len(stale) * len(hole)
            if lower <= 0:  # the mode must stay known: count again
                return self._bridge_state(merged, frame, hole, edges)
            return _BridgeState(best, lower)
        new = _Scored(*self._score_rows(merged, frame, rows, hole))
        n_strict = st.n_strict - int(old_a.strict.sum()) + int(new.strict.sum())
        if (n_strict > 0) != (st.n_strict > 0):
            return self._bridge_state(merged, frame, hole, edges)
        cand = self._first_visible(merged, rows, hole, new, n_strict > 0, edges)
        if cand is not None and (best is None or cand < best):
            best = cand
        return _BridgeState(best, n_strict)

    def _join(self, merged, hole, ia, ib):
        nodes = self.nodes
        a, b = merged[ia], hole[ib]
        p, q = nodes.xy[a], nodes.xy[b]
        s, h, nstar = self._line_nstar(p, q, nodes.h[a], nodes.h[b])
        n = max(1, int(np.round(nstar)))
        xy, hk = self._place(p, q, s, h, n)
        new = nodes.add(xy, hk)
        nodes.degree[a] += 1
        nodes.degree[b] += 1
        hole_cycle = np.concatenate([hole[ib:], hole[: ib + 1]])
        merged = np.concatenate([merged[: ia + 1], new, hole_cycle, new[::-1], merged[ia:]])
        return merged, new

    # -- the recursion --------------------------------------------------------
    def run(self, loop: np.ndarray):
        """Split loops until only quads are left.

        A split need not leave smaller loops: a line with more nodes than the
        boundary between its ends makes a part with as many nodes as the
        loop. That is how a fine boundary meets a coarse interior, and fine;
        but a thin strip whose boundary is much finer than ``h`` on one side
        can then be cut one quad at a time, each cut leaving a strip of as
        many nodes, forever. So each loop carries how many splits in a row
        have not made its lineage smaller; after ``_STALL`` of them, only
        lines that leave both parts smaller than the loop are accepted.
        """
        stack = [(loop, 0)]
        if self.kernels is not None and (self.size.constant is not None or self.lattice):
            return self._run_compiled(stack)
        processed = 0
        while stack:
            processed += 1
            if processed > self.opt.max_loops:
                raise MeshingError(f"splitting exceeded max_loops = {self.opt.max_loops}")
            lp, stall = stack.pop()
            N = len(lp)
            if N == 4:
                self.nodes.quads.append(lp)
                continue
            if N == 6:
                parts = self._close_six(lp)
            elif N >= 8 and N % 2 == 0:
                _check_stall(self.nodes, lp, stall)
                parts = self._split(lp, stall >= _STALL)
            else:
                raise MeshingError(f"internal: a subdomain with {N} nodes (odd or < 4)")
            stack.extend((p, stall + 1 if len(p) >= N else 0) for p in parts)

    def _run_compiled(self, stack):
        """:meth:`run` in the kernel ``split_run``, back here for the rare loops it leaves.

        The kernel gives the same nodes and quads in the same order; a ring
        closure (:meth:`_fan`) or a six-node closure whose centre lies outside
        its hexagon needs shapely, so the kernel stops with that loop on top,
        this method makes that one step, and the kernel goes on.
        """
        nodes, o, lat = self.nodes, self.opt, self.lattice
        const = self.size.constant if self.size.constant is not None else -1.0
        G = lat.G if lat is not None else np.ones((2, 2))
        x0, y0, inv_d = (lat.x0, lat.y0, lat.inv_d) if lat is not None else (0.0, 0.0, 1.0)
        quads = np.zeros((max(16, len(nodes.quads) + 64), 4), dtype=np.int64)
        nq, processed = 0, 0
        while True:
            lens = np.array([len(lp) for lp, _ in stack], dtype=np.int64)
            sbuf = np.concatenate([lp for lp, _ in stack]).astype(np.int64)
            soff = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
            sstall = np.array([st for _, st in stack], dtype=np.int64)
            out = self.kernels.split_run(
                nodes.xy, nodes.h, nodes.fixed, nodes.degree, nodes.n, sbuf, soff, lens, sstall,
                len(stack), quads, nq, const, G, x0, y0, inv_d, o.min_line_angle,
                o.flat_angle_guard, self._w, self._cw1, self._cw2, _STALL, o.max_loops, processed,
            )  # fmt: skip
            status, nodes.xy, nodes.h, nodes.fixed, nodes.degree, nodes.n = out[:6]
            sbuf, soff, lens, sstall, ns, quads, nq, processed = out[6:]
            stack = [(sbuf[soff[t] : soff[t] + lens[t]].copy(), int(sstall[t])) for t in range(ns)]
            if status == 0:
                break
            if status == 2:
                raise MeshingError(f"splitting exceeded max_loops = {o.max_loops}")
            lp, stall = stack.pop()
            processed += 1
            N = len(lp)
            _check_stall(nodes, lp, stall)
            parts = self._close_six(lp) if N == 6 else self._split(lp, stall >= _STALL)
            stack.extend((p, stall + 1 if len(p) >= N else 0) for p in parts)
        nodes.quads.extend(quads[:nq])

    def _split(self, lp: np.ndarray, strict: bool = False):
        nodes = self.nodes
        X = nodes.xy[lp]
        H = nodes.h[lp]
        fixed = nodes.fixed[lp]
        deg = nodes.degree[lp]
        o = self.opt
        best = None
        if self.kernels is not None:
            for relax in (False, True):
                i, j = self.kernels.best_split(
                    X, H, fixed, deg, lp, o.min_line_angle, o.flat_angle_guard, relax, self._w,
                    strict,
                )  # fmt: skip
                if i >= 0:
                    best = (int(i), int(j))
                    break
        else:
            N = len(lp)
            nx, pv, th = _loop_frame(X)
            g = o.flat_angle_guard
            bad = fixed & ((th > np.pi - g) | (th < g))
            cbad = np.concatenate([[0], np.cumsum(bad)])
            cross = X[:, 0] * np.roll(X[:, 1], -1) - np.roll(X[:, 0], -1) * X[:, 1]
            cA = np.concatenate([[0.0], np.cumsum(cross)])
            lchar = float(np.hypot(*(X.max(0) - X.min(0))))
            area = 0.5 * cA[-1]
            for relax in (False, True):
                best = self._scan(
                    X, H, N, nx, th, bad, cbad, cA, area, lchar, (th, fixed, deg), lp, relax, strict
                )
                if best is not None:
                    break
        if best is None:
            return self._fan(lp)
        return self._apply_split(lp, *best)

    def _scan(
        self, X, H, N, nx, th, bad, cbad, cA, total_area, lchar, score_base, lp, relax, strict
    ):
        nodes = self.nodes
        w = self.opt.weights
        mang = 0.0 if relax else self.opt.min_line_angle
        I_all, J_all = np.triu_indices(N, 2)
        keep = ~((I_all == 0) & (J_all == N - 1))
        I_all, J_all = I_all[keep], J_all[keep]
        shortlist_obj = []
        shortlist_idx = []
        th_, fixed, deg = score_base
        sc_node = node_score(th_, fixed, deg + 1)
        for start in range(0, len(I_all), _BLOCK):
            I = I_all[start : start + _BLOCK]
            J = J_all[start : start + _BLOCK]
            d = X[J] - X[I]
            L = np.hypot(d[:, 0], d[:, 1])
            a1 = _ccw_angle(nx[I, 0], nx[I, 1], d[:, 0], d[:, 1])
            a2 = th[I] - a1
            a3 = _ccw_angle(nx[J, 0], nx[J, 1], -d[:, 0], -d[:, 1])
            a4 = th[J] - a3
            ok = (a1 > mang) & (a2 > mang) & (a3 > mang) & (a4 > mang) & (L > 0)
            gap = J - I
            nstar = _nstar_endpoints(L, H[I], H[J])
            n = _parity_n(nstar, gap % 2, np.maximum(1, np.maximum(4 - gap, 4 - (N - gap))))
            nA = gap + n
            nB = N - gap + n
            if strict:  # both parts smaller than the loop (see run)
                ok &= (nA < N) & (nB < N)
            # a four-node part keeps the corners of its inner original nodes
            inner_bad_A = cbad[J] - cbad[I + 1]
            inner_bad_B = cbad[-1] - (cbad[J + 1] - cbad[I])
            if not relax:
                ok &= ~((nA == 4) & (inner_bad_A > 0)) & ~((nB == 4) & (inner_bad_B > 0))
                # part A takes the angles a1 (at i) and a4 (at j), part B a2 and a3;
                # a quad may not keep a flat corner at a fixed endpoint either
                flat = np.pi - self.opt.flat_angle_guard
                fi, fj = fixed[I], fixed[J]
                ok &= ~((nA == 4) & ((fi & (a1 > flat)) | (fj & (a4 > flat))))
                ok &= ~((nB == 4) & ((fi & (a2 > flat)) | (fj & (a3 > flat))))
            areaA = 0.5 * (cA[J] - cA[I] + X[J, 0] * X[I, 1] - X[I, 0] * X[J, 1])
            areaB = total_area - areaA
            ok &= (areaA > 0) & (areaB > 0)
            if not ok.any():
                continue
            idx = np.flatnonzero(ok)
            I, J = I[idx], J[idx]
            obj = (
                w.angle * splitting_angle(a1[idx], a2[idx], a3[idx], a4[idx])
                + w.structure * structuring_index(sc_node[I], sc_node[J])
                + w.length * length_ratio(L[idx], lchar)
                + w.symmetry * symmetry(areaA[idx], areaB[idx])
            )
            if w.placement:
                obj = obj + w.placement * placement_error(nstar[idx], n[idx])
            shortlist_obj.append(obj)
            shortlist_idx.append(np.column_stack([I, J]))
        if not shortlist_obj:
            return None
        objs = np.concatenate(shortlist_obj)
        pairs = np.concatenate(shortlist_idx)
        # candidates are generated in (i, j) order, so a stable sort on the
        # objective breaks ties by (i, j): the order the compiled kernel uses
        pairs = pairs[np.argsort(objs, kind="stable")]
        ea = lp
        eb = np.roll(lp, -1)
        A, B = nodes.xy[ea], nodes.xy[eb]
        for start in range(0, len(pairs), 32):
            blk = pairs[start : start + 32]
            pid, qid = lp[blk[:, 0]], lp[blk[:, 1]]
            same = pid == qid
            blocked = _segments_blocked(X[blk[:, 0]], X[blk[:, 1]], pid, qid, A, B, ea, eb)
            free = np.flatnonzero(~blocked & ~same)
            if len(free):
                i, j = blk[free[0]]
                return int(i), int(j)
        return None

    def _apply_split(self, lp, i, j):
        nodes = self.nodes
        N = len(lp)
        a, b = lp[i], lp[j]
        p, q = nodes.xy[a], nodes.xy[b]
        gap = j - i
        nmin = max(1, 4 - gap, 4 - (N - gap))
        lat = self.lattice
        if lat is None:
            s, h, nstar = self._line_nstar(p, q, nodes.h[a], nodes.h[b])
            xy, hk = self._place(p, q, s, h, _parity_n_scalar(nstar, gap % 2, nmin))
        elif self.kernels is not None:
            xy, hk = self.kernels.line_nodes(
                lat.G, lat.x0, lat.y0, lat.inv_d, p[0], p[1], q[0], q[1],
                nodes.h[a], nodes.h[b], gap % 2, nmin,
            )  # fmt: skip
        else:
            xy, hk = line_nodes(lat, p, q, nodes.h[a], nodes.h[b], gap % 2, nmin)
        new = nodes.add(xy, hk)
        nodes.degree[a] += 1
        nodes.degree[b] += 1
        k = len(new)
        A = np.empty(j - i + 1 + k, dtype=np.int64)
        A[: j - i + 1] = lp[i : j + 1]
        A[j - i + 1 :] = new[::-1]
        B = np.empty(N - j + i + 1 + k, dtype=np.int64)
        B[: N - j] = lp[j:]
        B[N - j : N - j + i + 1] = lp[: i + 1]
        B[N - j + i + 1 :] = new
        return [A, B]

    # -- six-node closure (§3.2) -----------------------------------------------
    def _close_six(self, lp):
        nodes = self.nodes
        X = nodes.xy[lp]
        H = nodes.h[lp]
        fixed = nodes.fixed[lp]
        deg = nodes.degree[lp]
        w1, w2 = self.opt.closure_weights
        args = (X, H, fixed, deg, self.opt.flat_angle_guard, self._cw1, self._cw2)
        if self.kernels is not None:
            mode, i = self.kernels.six_choice(*args)
        else:
            mode, i = _six_choice(*args)
        if mode == 1:
            j = i + 3
            nodes.degree[lp[i]] += 1
            nodes.degree[lp[j]] += 1
            return [lp[[i, i + 1, i + 2, j]], lp[[j, (j + 1) % 6, (j + 2) % 6, i]]]
        if mode == 2:
            from ._geom2d import interior_point, point_in_loop

            c = X.mean(0)
            m_xy = c if point_in_loop(c, X) else interior_point(X)
            m = nodes.add(m_xy[None, :], np.array([float(H.mean())]))[0]
            for k in (i, i + 2, i + 4):
                nodes.degree[lp[k % 6]] += 1
            return [
                np.array([lp[(i + 2 * t) % 6], lp[(i + 2 * t + 1) % 6], lp[(i + 2 * t + 2) % 6], m])
                for t in range(3)
            ]
        return self._fan(lp)

    def _fan(self, lp):
        """Last resort for a loop no line can split acceptably: one layer of quads.

        Every loop node is joined to an inner copy pulled toward the loop's
        pole of inaccessibility; the ring of ``N`` quads gives every boundary
        node a new line (so no flat or reflex fixed corner is left in a quad)
        and the inner loop, made of free nodes only, is split as usual.
        Smoothing (which untangles) then places the new nodes.
        """
        from ._geom2d import interior_point

        nodes = self.nodes
        X = nodes.xy[lp]
        N = len(lp)
        c = interior_point(X)
        log.debug("ring closure of a %d-node subdomain at %s", N, c)
        inner_xy = X + 0.35 * (c - X)
        inner = nodes.add(inner_xy, nodes.h[lp].copy())
        nodes.degree[lp] += 1
        nodes.degree[inner] += 1
        out = [np.array([lp[k], lp[(k + 1) % N], inner[(k + 1) % N], inner[k]]) for k in range(N)]
        out.append(inner)
        return out


def split_loops(
    loops_xy: list[np.ndarray],
    size,
    options: SplitOptions | None = None,
    *,
    compiled=None,
    lattices: dict | None = None,
    walked: list | None = None,
):
    """Mesh a face given by its discretized boundary loops into quads.

    Parameters
    ----------
    loops_xy : list of (K_i, 2) arrays
        Boundary nodes: the outer loop counter-clockwise, holes clockwise.
    size : SizeFunction
        The size field in the same coordinates.
    compiled : bool, optional
        Use the numba kernels (default: when numba is installed) or the
        numpy reference (``False``).
    lattices : dict, optional
        Size lattices already built for these boundaries (keyed by their
        nodes), filled in here: the variants of one face sample a variable
        size once, not once per variant.
    walked : list, optional
        Horn mode (``_face._horn_fallback``): the sharp corners without a kite get
        quads walked into them (``_Splitter._walk_tips``) and the kites of touching
        loops a corner sine of at least ``KITE_MIN_SINE``; the list is filled
        with the indices of the walked nodes.

    Returns
    -------
    points : (N, 2), quads : (M, 4), sizes : (N,)
        ``points[:sum K_i]`` are the boundary nodes in the given order.
    """
    options = options or SplitOptions()
    xy = np.concatenate(loops_xy)
    nodes = _Nodes.from_boundary(xy, size(xy))
    offs = np.cumsum([0] + [len(lp) for lp in loops_xy])
    loops = [np.arange(offs[k], offs[k + 1]) for k in range(len(loops_xy))]
    if compiled is None or compiled:
        from ._kernels import get_kernels, require_kernels

        kernels = require_kernels() if compiled else get_kernels()
    else:
        kernels = None
    lattice = None
    if size.constant is None:
        key = xy.tobytes()
        if lattices is not None and key in lattices:
            lattice = lattices[key]
        else:
            area = sum(signed_area(lp) for lp in loops_xy)
            lattice = SizeLattice.build(size, xy, nodes.h[: len(xy)], area)
            if lattices is not None:
                lattices[key] = lattice
    sp = _Splitter(nodes, size, options, kernels, lattice)
    sp.walk = walked is not None
    single = sp.merge_holes(loops)
    sp.run(single)
    if walked is not None:
        walked.extend(sp.walked)
    quads = np.array(nodes.quads, dtype=np.int64).reshape(-1, 4)
    return nodes.xy[: nodes.n].copy(), quads, nodes.h[: nodes.n].copy()
