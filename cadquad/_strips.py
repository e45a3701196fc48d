"""Matched nodes across strips narrower than the size (issue 14: walls, thin fillets, annuli).

A face strip narrower than ``h`` (a wall 100 thick at ``h = 271``, a torus
fillet 1.15 wide at ``h = 4.1``) is one quad across. When its two sides are
counted and placed each by its own length, their nodes are staggered and
every quad across is sheared (issue 14 bar 1: SJ 0.23 on as_house_walls'
floor plan). Here:

* :func:`strip_pairs` finds, per face, pairs of its edges that run within
  ``h`` of each other (and nearly parallel) along most of *both* lengths;
* :class:`Strips` ties each connected set of paired edges to one segment
  count (one unknown of the global parity, :mod:`cadquad._parity`: a face
  that uses two tied edges sees their sum, even, so the T-join toggles the
  whole set at once, at the summed cost of its edges), plus a segment on an
  edge at each end where it runs on beyond its partner (an L-corner's square,
  :func:`overhang_steps`), and places each edge but the shortest of its set
  at the projections of the nodes of the edge it is paired with
  (:func:`projected_lengths`), so the quads across are near rectangles.

Edges are placed once for all faces, so the mesh stays conforming; only
one-to-one pairs are matched (an edge facing a chain of edges keeps its own
placement). Everything is in model space, so a curved face's pairs need no
flattening.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Strips", "strip_pairs", "overhang_steps", "projected_lengths"]

#: a pair's edges must each lie within the size of the other along this fraction of their length
COVER = 0.6
#: ... with tangents this parallel there (|cos| of the angle between them)
PARALLEL = 0.9
#: ... and stick out beyond it by at most this times the size (an L-corner: the wall's width)
OVERHANG = 1.5
#: ... with sizes along both within this ratio (a graded strip keeps its own placement)
GRADED = 1.5
#: ... and ideal segment counts within this ratio (one count must suit both)
COUNTS = 1.15
#: an edge running on beyond its partner's end by this times the size gets a segment there
CORNER = 0.25
#: a projected node closer than this fraction of the mean segment to another node or an
#: end is rejected (the edge keeps its own placement)
GAP = 0.4
_MOST = 256  # samples per edge used by the detection


def _thinned(edge):
    k = np.unique(np.linspace(0, len(edge.s) - 1, min(len(edge.s), _MOST)).astype(int))
    return edge.samples[k], edge.h[k]


def _feet(pts, poly):
    """Each point's foot on polyline ``poly``: its distance, segment ``j``, the segment's
    parameter ``t`` there, and the foot itself."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("kij,ij->ki", pts[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    dist = np.linalg.norm(pts[:, None, :] - foot, axis=2)
    j = np.argmin(dist, axis=1)
    k = np.arange(len(pts))
    return dist[k, j], j, t[k, j], foot[k, j]


def _nearest(pts, poly, s_poly=None):
    """Distance from each point to polyline ``poly``, the unit tangent there and, with
    ``s_poly`` (arc length at the polyline's vertices), the arc length of the foot."""
    dist, j, t, _ = _feet(pts, poly)
    d = poly[j + 1] - poly[j]
    tang = d / np.sqrt(np.maximum(np.einsum("ij,ij->i", d, d), 1e-300))[:, None]
    s = None if s_poly is None else s_poly[j] + t * (s_poly[j + 1] - s_poly[j])
    return dist, tang, s


def _cover(pa, ha, pb, length):
    """Fraction of ``pa``'s samples within their size of polyline ``pb``, nearly parallel;
    0 when more than :data:`OVERHANG` sizes of its length are not."""
    dist, tang, _ = _nearest(pa, pb)
    ta = np.gradient(pa, axis=0)
    ta /= np.maximum(np.linalg.norm(ta, axis=1), 1e-300)[:, None]
    ok = (dist < ha) & (np.abs(np.einsum("ij,ij->i", ta, tang)) > PARALLEL)
    cover = float(ok.mean())
    return cover if (1.0 - cover) * length <= OVERHANG * float(ha.max()) else 0.0


def _face_polygon(model, face):
    """A planar face in its plane frame, from its edges' samples (for the inside test)."""
    import shapely

    rings = []
    for wire in face.wires:
        pts = (
            np.concatenate([model.edges[e].samples[:: 1 if fwd else -1] for e, fwd in wire])
            - face.origin
        )
        rings.append(np.column_stack([pts @ face.x_axis, pts @ face.y_axis]))
    rings.sort(key=lambda r: -abs(shapely.Polygon(r).area))
    return shapely.Polygon(rings[0], rings[1:])


def _inside(model, face, poly, pa, pb) -> bool:
    """Whether the strip between samples ``pa`` and the polyline ``pb`` is on the face
    (planar faces; the stroke of an engraved letter is a strip of the hole, not the face)."""
    import shapely

    take = pa[np.linspace(0, len(pa) - 1, min(len(pa), 9)).astype(int)[1:-1]]
    if not len(take):
        return True
    mid = 0.5 * (take + _feet(take, pb)[3]) - face.origin
    inside = shapely.contains_xy(poly, mid @ face.x_axis, mid @ face.y_axis)
    return bool(inside.mean() > 0.5)


def strip_pairs(model, faces) -> list[tuple[int, int]]:
    """Per face, its pairs of edges that bound a strip narrower than the size.

    Two edges of a face (neither a seam of it, both open or both closed, no
    shared vertex) pair when each lies within the size (at its samples) of
    the other, nearly parallel, along at least :data:`COVER` of its length
    and all of it but :data:`OVERHANG` sizes; the sizes along both within
    :data:`GRADED` of each other (a graded strip is left alone); their ideal
    counts within :data:`COUNTS` (and two or more); and, on a planar face,
    the face between them. Each edge pairs with at most one edge per face
    (the best covered first).
    """
    pairs = set()
    for face in faces:
        uses = [e for w in face.wires for e, _ in w]
        eids = sorted(e for e in set(uses) if uses.count(e) == 1)
        if len(eids) < 2:
            continue
        edges = {e: model.edges[e] for e in eids}
        thin = {e: _thinned(edges[e]) for e in eids}
        pad = {e: float(edges[e].h.max()) for e in eids}
        low = {e: float(edges[e].h.min()) for e in eids}
        box = {e: (thin[e][0].min(0) - pad[e], thin[e][0].max(0) + pad[e]) for e in eids}
        found = []
        poly = None
        for i, a in enumerate(eids):
            for b in eids[i + 1 :]:
                ea, eb = edges[a], edges[b]
                if ea.closed != eb.closed:
                    continue
                if not ea.closed and {ea.v_first, ea.v_last} & {eb.v_first, eb.v_last}:
                    continue  # a corner between them: a wedge, not a strip
                if (box[a][0] > box[b][1]).any() or (box[b][0] > box[a][1]).any():
                    continue
                if max(pad[a], pad[b]) > GRADED * min(low[a], low[b]):
                    continue
                if max(ea.nstar, eb.nstar) > COUNTS * min(ea.nstar, eb.nstar):
                    continue
                if min(ea.nstar, eb.nstar) < 1.5:
                    continue  # one segment each: no inner node to match
                ca = _cover(*thin[a], thin[b][0], ea.length)
                if ca < COVER:
                    continue
                cb = _cover(*thin[b], thin[a][0], eb.length)
                if cb < COVER:
                    continue
                if face.smap is None:
                    poly = _face_polygon(model, face) if poly is None else poly
                    if not _inside(model, face, poly, thin[a][0], thin[b][0]):
                        continue
                found.append((min(ca, cb), a, b))
        taken = set()
        for _, a, b in sorted(found, reverse=True):
            if a not in taken and b not in taken:
                taken |= {a, b}
                pairs.add((a, b))
    return sorted(pairs)


def overhang_steps(a, b) -> int:
    """How many segments more edge ``b`` has than ``a``: one per end where it runs on
    beyond the other's end by :data:`CORNER` of the size or more (an L-corner's outer
    side: the corner's square is a quad of its own)."""
    if a.closed:
        return 0
    _, _, sb = _nearest(a.samples[[0, -1]], b.samples, b.s)
    _, _, sa = _nearest(b.samples[[0, -1]], a.samples, a.s)
    h = 0.5 * (float(a.h.mean()) + float(b.h.mean()))
    ends_b = np.array([sb.min(), b.s[-1] - sb.max()]) >= CORNER * h
    ends_a = np.array([sa.min(), a.s[-1] - sa.max()]) >= CORNER * h
    return int(ends_b.sum()) - int(ends_a.sum())


def projected_lengths(points: np.ndarray, edge) -> np.ndarray | None:
    """Arc lengths along ``edge`` (its nodes ``0 .. edge.n``) matching the nodes ``points`` of
    its partner (in its own order), or None when the projections are not usable.

    Open edges: the partner's nodes (its vertices too) projected onto the
    edge's samples, in increasing order, less those within :data:`GAP` of
    the mean segment of the ends and, if still too many, those nearest the
    ends; with too few and as many segments, the partner's inner nodes, those
    of its overhang spread at :data:`GAP` of the mean segment. Closed edges: all ``n``
    partner nodes projected, the one nearest the edge's vertex moved onto it.
    Projections closer than :data:`GAP` of the mean segment to each other or
    to the ends are refused.
    """
    n = edge.n
    length = float(edge.s[-1])
    _, _, s = _nearest(points, edge.samples, edge.s)
    if edge.closed:
        if len(points) - 1 != n:
            return None
        s = np.mod(s[:-1], length)
        order = np.argsort(s)
        k0 = int(np.argmin(np.minimum(s, length - s)))
        # the cyclic order of the partner's nodes must be kept (either way round)
        steps = np.diff(np.concatenate([order, order[:1]])) % n
        if not (np.all(steps == 1) or np.all(steps == n - 1)):
            return None
        s = np.roll(s[order], -int(np.nonzero(order == k0)[0][0]))
        s[0] = 0.0
        s = np.sort(np.mod(s, length))
        s = np.concatenate([s, [length]])
    else:
        if not (np.all(np.diff(s) >= 0) or np.all(np.diff(s) <= 0)):
            return None
        gap = GAP * length / n
        every = np.sort(s)
        # the partner's nodes, its vertices too (beyond an L-corner's overhang of this
        # edge, a vertex of the shorter side is a node of the longer), off the ends
        inner = every[np.minimum(every, length - every) >= gap]
        if len(inner) > n - 1:  # drop those nearest the ends
            end = np.minimum(inner, length - inner)
            inner = np.sort(inner[np.argsort(-end, kind="stable")[: n - 1]])
        if len(inner) == n - 1:
            s = np.concatenate([[0.0], inner, [length]])
        elif len(points) - 1 == n:
            # as many segments: the partner's inner nodes, those of its overhang
            # (beyond this edge's ends) spread at the smallest spacing allowed
            s = np.concatenate([[0.0], every[1:-1], [length]])
            for k in range(1, n):
                s[k] = max(s[k], s[k - 1] + gap)
            for k in range(n - 1, 0, -1):
                s[k] = min(s[k], s[k + 1] - gap)
        else:
            return None
    if np.diff(s).min() < GAP * length / n * (1 - 1e-9):
        return None
    return s


class Strips:
    """Tied segment counts and matched placement of paired edges (see the module docstring)."""

    def __init__(self, pairs, eids, edges):
        col = {e: k for k, e in enumerate(eids)}
        lengths = {e: edges[e].length for e in eids}
        self.offset = np.zeros(len(eids), dtype=np.int64)  # count - the tied set's count
        parent = list(range(len(eids)))

        def find(a):
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        adj: dict[int, list[int]] = {}
        for a, b in pairs:
            if a in col and b in col:
                parent[find(col[a])] = find(col[b])
                adj.setdefault(a, []).append(b)
                adj.setdefault(b, []).append(a)
        roots = [find(k) for k in range(len(eids))]
        _, self.group = np.unique(roots, return_inverse=True)  # edge column -> unknown
        self.n_groups = int(self.group.max()) + 1 if len(eids) else 0
        # placement order: from the shortest edge of each set (an L-corner's inner
        # side, whose vertices are nodes of the outer one), each next edge placed by
        # the projection of the edge it was reached from
        self.parent: dict[int, int] = {}
        self.order: list[int] = []
        seen = set()
        for e in sorted(adj, key=lambda e: (lengths[e], e)):
            if e in seen:
                continue
            seen.add(e)
            queue = [e]
            while queue:
                a = queue.pop(0)
                self.order.append(a)
                for b in sorted(adj[a]):
                    if b not in seen:
                        seen.add(b)
                        self.parent[b] = a
                        step = overhang_steps(edges[a], edges[b])
                        self.offset[col[b]] = self.offset[col[a]] + step
                        queue.append(b)

    def ordered(self, eids) -> list[int]:
        """``eids`` with every paired edge after the edge it is placed from."""
        rank = {e: k for k, e in enumerate(self.order)}
        return sorted(eids, key=lambda e: (e in rank, rank.get(e, e)))

    def followers(self, eids) -> set[int]:
        """The edges placed from ``eids``, directly or through others."""
        out, todo = set(), set(eids)
        while todo:
            nxt = {b for b, a in self.parent.items() if a in todo and b not in out}
            out |= nxt
            todo = nxt
        return out

    def toggle_costs(self, n, nstar, minimum):
        """Cost and direction of changing a tied set's count by one: the growth of
        ``|ln(n / n*)|`` summed over its edges (as :func:`cadquad._parity.toggle_costs`)."""
        ns = np.maximum(np.asarray(nstar, dtype=np.float64), 1e-300)
        ne = n[self.group] + self.offset
        base = np.abs(np.log(np.maximum(ne, 1) / ns))
        up = np.abs(np.log((ne + 1) / ns)) - base
        down = np.where(
            ne - 1 >= np.maximum(minimum, 1),
            np.abs(np.log(np.maximum(ne - 1, 1) / ns)) - base,
            np.inf,
        )
        up = np.bincount(self.group, up, self.n_groups)
        down = np.bincount(self.group, down, self.n_groups)
        step = np.where(up <= down, 1, -1).astype(np.int64)
        return np.maximum(np.minimum(up, down), 0.0), step

    def tied(self, nstar, minimum):
        """One ideal count (the geometric mean) and one minimum (the largest) per tied set,
        less each edge's offset."""
        size = np.bincount(self.group, minlength=self.n_groups)
        base = np.maximum(nstar - self.offset, 0.5)
        logs = np.bincount(self.group, np.log(base), self.n_groups)
        most = np.ones(self.n_groups, dtype=np.int64)
        np.maximum.at(most, self.group, minimum - self.offset)
        return np.exp(logs / size), most
