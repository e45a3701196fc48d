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

Walls that meet in T-junctions split one side or both into several edges:

* :func:`strip_chains` finds, per face, an edge that faces a chain of
  two or more edges (one side one edge, the other split where the cross
  walls come in); its count is the chain's counts summed, plus a segment per
  gap (a cross wall's mouth) and per L-corner square (:func:`chain_steps`),
  so it is no unknown of its own, and its nodes are the projections of the
  chain's nodes (:func:`chain_lengths`): the chain's inner vertices are nodes
  across. A chain's end edge that runs on beyond the edge it faces gets a
  node across from that edge's vertex (:func:`cornered_lengths`);
* :func:`strip_bands` takes the straight edges left over (both sides split,
  staggered, or the wall's width changing at a junction): a connected set of
  parallel facing edges is a :class:`Band`, all of whose vertices, projected
  on its axis, are break points; each span between two is one unknown of the
  parity that every edge over it shares, and an edge's count is the sum of
  its spans'.

:class:`Strips` holds every edge's count as a sum of unknowns plus a
constant. Edges are placed once for all faces, so the mesh stays conforming.
Everything is in model space, so a curved face's pairs need no flattening.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "Strips",
    "strip_pairs",
    "strip_chains",
    "overhang_steps",
    "projected_lengths",
    "chain_lengths",
]

#: a pair's edges must each lie within the size of the other along this fraction of their length
COVER = 0.6
#: ... with tangents this parallel there (|cos| of the angle between them)
PARALLEL = 0.9
#: ... and stick out beyond it by at most this times the size (an L-corner: the wall's width)
OVERHANG = 1.5
#: ... with sizes along both within this ratio (a graded strip keeps its own placement;
#: a chain's edge, the sizes across from each other: a screw's flank graded at its end)
GRADED = 1.5
#: ... unless the strip is narrower than this fraction of the size (median over the
#: samples) and graded alike on both sides (:func:`_hairline`)
HAIRLINE = 0.25
#: ... and ideal segment counts within this ratio (one count must suit both: their
#: geometric mean is within ``sqrt(COUNTS)``, 12 %, of each; staggered nodes across a
#: strip narrower than the size shear its quads far more than that)
COUNTS = 1.25
#: an edge running on beyond its partner's end by this times the size gets a segment there
CORNER = 0.25
#: a projected node closer than this fraction of the mean segment to another node or an
#: end is rejected (the edge keeps its own placement)
GAP = 0.4
#: a chain's gaps (the mouths of the cross walls at its T-junctions) are this wide, in sizes
CHAIN_GAP = (0.2, 1.5)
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


def _hairline(ta, tb) -> bool:
    """Whether a graded pair bounds a strip far narrower than its size, graded alike.

    Staggered nodes across a strip :data:`HAIRLINE` of the size wide shear its
    quads to nothing (occt_OCC2368's 0.1-wide ring on a cone, graded 0.2 to 6.9
    along: SJ 0.11 at h = diagonal / 30), so such a pair is matched even when
    graded along, if the sizes across from each other are within :data:`GRADED`
    (``ta``, ``tb``: samples and sizes, :func:`_thinned`).
    """
    dist, *_ = _feet(ta[0], tb[0])
    if float(np.median(dist / ta[1])) > HAIRLINE:
        return False
    return _graded(ta, tb) <= GRADED


def _graded(ta, tb, both=True) -> float:
    """The largest ratio of the sizes at the samples of one edge and at their feet on the
    other (``ta``, ``tb``: samples and sizes, :func:`_thinned`), both ways or, not
    ``both``, at ``ta``'s samples only (a chain's edge along the long one)."""
    worst = 1.0
    for (pa, ha), (pb, hb) in ((ta, tb), (tb, ta))[: 2 if both else 1]:
        _, j, t, _ = _feet(pa, pb)
        k = np.minimum(j + 1, len(hb) - 1)
        across = hb[j] + t * (hb[k] - hb[j])
        worst = max(worst, float(np.max(np.maximum(ha / across, across / ha))))
    return worst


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
    :data:`GRADED` of each other (a graded strip is left alone: matched
    across, the tea cup's fillets graded 32 to 1 along took 8 times as
    long to mesh); their ideal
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
                if max(pad[a], pad[b]) > GRADED * min(low[a], low[b]) and not _hairline(
                    thin[a], thin[b]
                ):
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


def graded_pairs(model, pairs) -> set[int]:
    """The edges of ``pairs`` graded along past :data:`GRADED` (paired as :func:`_hairline`
    strips only), whose projections :func:`projected_lengths` spaces by the partner's."""
    out = set()
    for a, b in pairs:
        ea, eb = model.edges[a], model.edges[b]
        if max(float(ea.h.max()), float(eb.h.max())) > GRADED * min(
            float(ea.h.min()), float(eb.h.min())
        ):
            out |= {a, b}
    return out


def projected_lengths(points: np.ndarray, edge, graded: bool = False) -> np.ndarray | None:
    """Arc lengths along ``edge`` (its nodes ``0 .. edge.n``) matching the nodes ``points`` of
    its partner (in its own order), or None when the projections are not usable.

    Open edges: the partner's nodes (its vertices too) projected onto the
    edge's samples, in increasing order, less those within :data:`GAP` of
    the mean segment of the ends and, if still too many, those nearest the
    ends; with too few and as many segments, the partner's inner nodes, those
    of its overhang spread at :data:`GAP` of the mean segment. Closed edges: all ``n``
    partner nodes projected, the one nearest the edge's vertex moved onto it.
    Projections closer than :data:`GAP` of the mean segment to each other or
    to the ends are refused; ``graded`` (an edge of :func:`graded_pairs`), of the
    partner's smallest segment if that is less.
    """
    n = edge.n
    length = float(edge.s[-1])
    _, _, s = _nearest(points, edge.samples, edge.s)
    gap = GAP * length / n
    if graded:  # a hairline strip graded along (graded_pairs: occt_OCC2368's ring on a
        # cone): its nodes crowd where the size is small, and a gap of the mean segment
        # would refuse them all; the partner's own smallest segment there instead
        gap = min(gap, GAP * float(np.linalg.norm(np.diff(points, axis=0), axis=1).min()))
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
    if np.diff(s).min() < gap * (1 - 1e-9):
        return None
    return s


def _oriented(edge, along):
    """``edge``'s samples, sizes and node order running the way of edge ``along``, and
    the arc lengths along ``along`` of its two ends (sorted)."""
    _, _, s = _nearest(edge.samples[[0, -1]], along.samples, along.s)
    flip = bool(s[1] < s[0])
    return flip, (float(min(s)), float(max(s)))


def strip_chains(model, faces, pairs) -> list[tuple[int, tuple[int, ...]]]:
    """Per face, its edges that face a chain of two or more edges across a strip narrower
    than the size (walls meeting in T-junctions: one side one edge, the other split where
    the cross walls come in), as ``(edge, chain)``, the chain in order along the edge.

    Each edge of the chain lies along the long edge as a pair's edges do (within the
    size, nearly parallel, :data:`COVER` of it and all but :data:`OVERHANG` sizes), the
    long edge along the chain (its gaps included) likewise; the chain's edges follow one
    another along it without overlap, each gap (a cross wall's mouth) either a shared
    vertex or :data:`CHAIN_GAP` sizes wide; sizes across within :data:`GRADED`; on a planar
    face, the face between them (on a curved one, each edge's tangent at its middle along
    the long edge, not its chord: a screw's thread flank, a helix along a helix). The long
    edge is in no pair and no other chain; the chain's edges head no chain and belong to
    no other.
    """
    paired = {e for p in pairs for e in p}
    heads: set[int] = set()
    members: set[int] = set()
    chains = []
    for face in faces:
        uses = [e for w in face.wires for e, _ in w]
        eids = sorted(e for e in set(uses) if uses.count(e) == 1)
        edges = {e: model.edges[e] for e in eids}
        eids = [e for e in eids if not edges[e].closed]
        if len(eids) < 3:
            continue
        thin = {e: _thinned(edges[e]) for e in eids}
        pad = {e: float(edges[e].h.max()) for e in eids}
        box = {e: (thin[e][0].min(0) - pad[e], thin[e][0].max(0) + pad[e]) for e in eids}
        poly = None
        for a in sorted(eids, key=lambda e: (-edges[e].length, e)):
            if a in paired or a in heads or a in members:
                continue
            ea = edges[a]
            if ea.nstar < 2.0:
                continue  # a chain's gap and an edge on either side: three segments or more
            near = []
            for b in eids:
                eb = edges[b]
                if b == a or b in heads or b in members:
                    continue
                if {ea.v_first, ea.v_last} & {eb.v_first, eb.v_last}:
                    continue
                if (box[a][0] > box[b][1]).any() or (box[b][0] > box[a][1]).any():
                    continue
                if _cover(*thin[b], thin[a][0], eb.length) < COVER:
                    continue
                if _graded(thin[b], thin[a], both=False) > GRADED:
                    continue
                # along the edge end to end (not a corner beside its end): on a curved
                # face, its tangent at its middle (a helix's chord runs along the axis)
                mid = len(eb.s) // 2
                if face.smap is None or len(eb.s) < 3:
                    chord = eb.samples[-1] - eb.samples[0]
                else:
                    chord = eb.samples[mid + 1] - eb.samples[mid - 1]
                _, tang, _ = _nearest(eb.samples[[mid]], ea.samples)
                if abs(float(tang[0] @ chord)) < PARALLEL * float(np.linalg.norm(chord)):
                    continue
                near.append(b)
            if len(near) < 2:
                continue
            ends = {b: _oriented(edges[b], ea) for b in near}
            near.sort(key=lambda b: sum(ends[b][1]))
            h = float(np.mean([ea.h.mean()] + [edges[b].h.mean() for b in near]))
            ok = True
            for b, c in zip(near, near[1:]):
                eb, ec = edges[b], edges[c]
                if ends[b][1][1] > ends[c][1][0] + 1e-9 * ea.length:
                    ok = False  # overlapping along the edge: not one chain
                    break
                last = eb.v_first if ends[b][0] else eb.v_last
                first = ec.v_last if ends[c][0] else ec.v_first
                if last == first:
                    continue
                gap = ends[c][1][0] - ends[b][1][1]
                if not CHAIN_GAP[0] * h <= gap <= CHAIN_GAP[1] * h:
                    ok = False
                    break
            if not ok:
                continue
            chain = np.concatenate([thin[b][0][:: -1 if ends[b][0] else 1] for b in near])
            if _cover(*thin[a], chain, ea.length) < COVER:
                continue
            if face.smap is None:
                poly = _face_polygon(model, face) if poly is None else poly
                if not all(_inside(model, face, poly, thin[b][0], thin[a][0]) for b in near):
                    continue
            chains.append((a, tuple(near), _turns(model, face, ea, edges[near[0]])))
            heads.add(a)
            members |= set(near)
    return chains


def _turns(model, face, edge, other) -> tuple[bool, bool]:
    """Whether the face's boundary, at each vertex of ``edge``, turns towards the side of
    ``other`` (an L-corner's outer side: the corner's square is beyond the other side's
    end) rather than away (a cross wall's side that meets a thicker wall: no square)."""
    foot = _feet(other.samples[[len(other.s) // 2]], edge.samples)[3][0]
    side = other.samples[len(other.s) // 2] - foot
    out = []
    for v, p in ((edge.v_first, edge.samples[0]), (edge.v_last, edge.samples[-1])):
        toward = False
        for w in face.wires:
            for e, _ in w:
                nb = model.edges[e]
                if e == edge.eid or v not in (nb.v_first, nb.v_last):
                    continue
                q = nb.samples[min(1, len(nb.s) - 1)] if nb.v_first == v else nb.samples[-2]
                toward |= float((q - p) @ side) > 0
        out.append(toward)
    return out[0], out[1]


def chain_points(edges, chain, along) -> np.ndarray:
    """The nodes of a chain's edges in order along edge ``along``, each vertex once."""
    out = []
    last = None
    for b in chain:
        e = edges[b]
        flip, _ = _oriented(e, along)
        pts, ends = (
            (e.points[::-1], (e.v_last, e.v_first)) if flip else (e.points, (e.v_first, e.v_last))
        )
        out.append(pts[1:] if ends[0] == last else pts)
        last = ends[1]
    return np.concatenate(out)


def chain_steps(edges, chain, along, turns=(True, True)) -> tuple[int, tuple[bool, bool]]:
    """How many segments ``along`` has more than its chain's edges together: one per gap
    (a cross wall's mouth) and, as :func:`overhang_steps`, one per end where it runs on
    beyond the chain and the boundary ``turns`` towards it there (an L-corner), less one
    per end where the chain runs on beyond it; and at which of its ends it runs on beyond
    the chain with no segment of its own (the chain's end is not a node of it there)."""

    class _Chain:  # the chain as one polyline, for overhang_steps
        closed = False

    parts, gaps, last = [], 0, None
    for b in chain:
        e = edges[b]
        flip, _ = _oriented(e, along)
        ends = (e.v_last, e.v_first) if flip else (e.v_first, e.v_last)
        gaps += last is not None and ends[0] != last
        last = ends[1]
        parts.append((e.samples[::-1], e.h[::-1]) if flip else (e.samples, e.h))
    c = _Chain()
    c.samples = np.concatenate([p for p, _ in parts])
    c.h = np.concatenate([h for _, h in parts])
    c.s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c.samples, axis=0), axis=1))])
    _, _, sb = _nearest(c.samples[[0, -1]], along.samples, along.s)
    _, _, sa = _nearest(along.samples[[0, -1]], c.samples, c.s)
    h = 0.5 * (float(c.h.mean()) + float(along.h.mean()))
    runs_on = np.array([sb.min(), along.s[-1] - sb.max()]) >= CORNER * h
    ends_c = np.array([sa.min(), c.s[-1] - sa.max()]) >= CORNER * h
    square = runs_on & np.asarray(turns)
    return gaps + int(square.sum()) - int(ends_c.sum()), (
        bool(runs_on[0] and not square[0]),
        bool(runs_on[1] and not square[1]),
    )


def chain_lengths(points: np.ndarray, edge, narrowest: float, skip=(False, False)):
    """Arc lengths along ``edge`` (its nodes ``0 .. edge.n``) at the projections of its
    chain's nodes (:func:`chain_points`), those off its ends; None when they are not
    ``n - 1`` or come closer than :data:`GAP` of the mean segment (or, across a gap, than
    the narrowest gap ``narrowest``) to each other or the ends; the chain's first and
    last node left out where ``skip`` says (:func:`chain_steps`)."""
    n = edge.n
    length = float(edge.s[-1])
    points = points[int(skip[0]) : len(points) - int(skip[1])]
    _, _, s = _nearest(points, edge.samples, edge.s)
    if not np.all(np.diff(s) >= 0):
        return None
    least = min(GAP * length / n, 0.9 * narrowest)
    inner = s[np.minimum(s, length - s) >= least]
    if len(inner) != n - 1:
        return None
    s = np.concatenate([[0.0], inner, [length]])
    if np.diff(s).min() < least:
        return None
    return s


def cornered_lengths(edge, along) -> np.ndarray | None:
    """Arc lengths of the nodes of ``edge``, the first or last of a chain along edge
    ``along``, placed by size but with a node across from each vertex of ``along`` that it
    runs on beyond by :data:`CORNER` of the size or more (an L-corner's square, as
    :func:`overhang_steps` counts it); None when it runs on beyond neither."""
    from ._boundary import place_by_size

    d, _, s = _nearest(along.samples[[0, -1]], edge.samples, edge.s)
    h = 0.5 * (float(edge.h.mean()) + float(along.h.mean()))
    length = float(edge.s[-1])
    # a vertex of ``along`` far from the edge (its other end, beyond the rest of the
    # chain) is across from none of its points (a helix's foot could be anywhere)
    s = s[d <= OVERHANG * h]
    lo = float(min(s[s < 0.5 * length], default=0.0))
    hi = float(max(s[s >= 0.5 * length], default=length))
    lo = lo if lo >= CORNER * h else 0.0
    hi = hi if length - hi >= CORNER * h else length
    m = edge.n - (lo > 0) - (hi < length)
    if (lo == 0.0 and hi == length) or m < 1 or max(lo, length - hi) > OVERHANG * h:
        return None
    if (hi - lo) / m < GAP * length / edge.n:
        return None
    inside = (edge.s > lo) & (edge.s < hi)
    sub = np.concatenate([[lo], edge.s[inside], [hi]])
    hs = np.interp(sub, edge.s, edge.h)
    mid = place_by_size(sub, hs, m)
    return np.concatenate([[0.0] if lo > 0 else [], mid, [length] if hi < length else []])


#: a band's edges are straight within this fraction of their length, parallel within |cos|
STRAIGHT = 1e-3
BAND_PARALLEL = 0.995
#: ... and face one another along at least this times the size
BAND_OVERLAP = 1.0
#: ... on lines (edges this times the size apart across the band are on one line)
LINE = 0.1
#: band vertices closer than this times the size along it are one break point
MERGE = 0.15


def _direction(edge):
    """The unit direction of a straight open edge, or None."""
    if edge.closed:
        return None
    d = edge.samples[-1] - edge.samples[0]
    length = float(np.linalg.norm(d))
    if length <= 0:
        return None
    d = d / length
    off = edge.samples - edge.samples[0]
    dev = off - (off @ d)[:, None] * d
    return d if np.linalg.norm(dev, axis=1).max() <= STRAIGHT * edge.length else None


class Band:
    """Straight parallel edges on the two sides of a strip narrower than the size, split
    anywhere on either side (walls meeting in T-junctions on both sides, staggered).

    All their vertices, projected on the band's axis, are its break points (those
    within :data:`MERGE` sizes merged); each span between two break points is one
    segment count, an unknown of the global parity, which every edge over it shares:
    an edge's count is the sum of its spans', and its nodes are the spans' nodes,
    placed by size along the first edge over each span and projected across.
    """

    def __init__(self, eids, c, breaks, ends, spans):
        self.eids = eids  # the band's edges
        self.c = c  # break points along the axis
        self.ends = ends  # edge -> (first break, last break, reversed)
        self.spans = spans  # per span: the edges over it (the first places its nodes)

    @classmethod
    def build(cls, edges, comp, normal):
        longest = max(comp, key=lambda e: (edges[e].length, -e))
        o = edges[longest].samples[0]
        d = _direction(edges[longest])
        across = np.cross(normal, d)
        h = min(float(edges[e].h.min()) for e in comp)
        t = {e: (edges[e].samples[[0, -1]] - o) @ d for e in comp}
        w = {e: float(((edges[e].samples[[0, -1]] - o) @ across).mean()) for e in comp}
        ws = np.sort(list(w.values()))
        cuts = 0.5 * (ws[1:] + ws[:-1])[np.diff(ws) > LINE * h]
        lines: dict[int, list[int]] = {}
        for e in comp:
            lines.setdefault(int(np.searchsorted(cuts, w[e])), []).append(e)
        for line in lines.values():
            if np.ptp([w[e] for e in line]) > LINE * h:
                return None  # not on lines
            spans = sorted((t[e].min(), t[e].max()) for e in line)
            if any(b[0] < a[1] - 1e-9 * (1 + abs(a[1])) for a, b in zip(spans, spans[1:])):
                return None  # overlapping along one side
        allt = np.sort(np.concatenate(list(t.values())))
        groups = np.concatenate([[0], np.cumsum(np.diff(allt) > MERGE * h)])
        c = np.array([allt[groups == g].mean() for g in range(groups[-1] + 1)])
        ends = {}
        for e in comp:
            ka, kb = (int(np.argmin(np.abs(c - x))) for x in t[e])
            if ka == kb:
                return None
            ends[e] = (min(ka, kb), max(ka, kb), ka > kb)
        spans = [
            [e for e in sorted(comp) if ends[e][0] <= i < ends[e][1]] for i in range(len(c) - 1)
        ]
        return cls(sorted(comp), c, None, ends, spans)

    def _s(self, e, edge, x):
        ka, kb, flip = self.ends[e]
        f = (np.asarray(x) - self.c[ka]) / (self.c[kb] - self.c[ka])
        return (1.0 - f if flip else f) * edge.length

    def ideal(self, edges) -> np.ndarray:
        """Each span's ideal count: the largest integral of ``1 / h`` over it of its edges
        (0 for a span no edge is over)."""
        from ._boundary import inverse_size_integral

        out = np.zeros(len(self.spans))
        for i, over in enumerate(self.spans):
            for e in over:
                edge = edges[e]
                F = inverse_size_integral(edge.s, edge.h)
                s = self._s(e, edge, self.c[[i, i + 1]])
                out[i] = max(out[i], abs(float(np.diff(np.interp(s, edge.s, F))[0])))
        return out

    def points(self, edges, m) -> np.ndarray:
        """Every node of the band along its axis for the span counts ``m``."""
        from ._boundary import place_by_size

        out = [self.c[:1]]
        for i, over in enumerate(self.spans):
            if not over or m[i] < 1:
                out.append(self.c[i + 1 : i + 2])
                continue
            e = over[0]
            edge = edges[e]
            lo, hi = np.sort(self._s(e, edge, self.c[[i, i + 1]]))
            inside = (edge.s > lo) & (edge.s < hi)
            sub = np.concatenate([[lo], edge.s[inside], [hi]])
            s = place_by_size(sub, np.interp(sub, edge.s, edge.h), int(m[i]))
            ka, kb, flip = self.ends[e]
            f = s / edge.length
            x = self.c[ka] + (1.0 - f if flip else f) * (self.c[kb] - self.c[ka])
            x = np.sort(x)
            out.append(x[1:])
        return np.concatenate(out)

    def lengths(self, e, edge, x) -> np.ndarray:
        """Arc lengths along edge ``e`` of the band's nodes ``x`` over it, first to last."""
        ka, kb, _ = self.ends[e]
        eps = 1e-9 * (1.0 + abs(self.c[kb] - self.c[ka]))
        on = x[(x >= self.c[ka] - eps) & (x <= self.c[kb] + eps)]
        s = np.sort(self._s(e, edge, on))
        s[0], s[-1] = 0.0, edge.length
        return s


def _root(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


def strip_bands(model, faces, taken) -> list[Band]:
    """Per planar face, the bands (:class:`Band`) of its straight edges outside ``taken``
    (the pairs' and chains' edges): two edges face each other when parallel (|cos| >
    :data:`BAND_PARALLEL`), less than the size apart, along :data:`BAND_OVERLAP` sizes
    or more, with the face between them and sizes within :data:`GRADED`; a band is a
    connected set of facing edges on two lines, each edge in one band only."""
    import shapely

    used = set(taken)
    bands = []
    for face in faces:
        if face.smap is not None:
            continue
        uses = [e for w in face.wires for e, _ in w]
        eids = sorted(e for e in set(uses) if uses.count(e) == 1 and e not in used)
        edges = {e: model.edges[e] for e in eids}
        dirs = {e: _direction(edges[e]) for e in eids}
        eids = [e for e in eids if dirs[e] is not None]
        if len(eids) < 2:
            continue
        normal = np.cross(face.x_axis, face.y_axis)
        hm = {e: float(edges[e].h.mean()) for e in eids}
        parent = {e: e for e in eids}
        poly = None
        for i, a in enumerate(eids):
            ea, da = edges[a], dirs[a]
            pa = ea.samples[0]
            across = np.cross(normal, da)
            for b in eids[i + 1 :]:
                eb = edges[b]
                if {ea.v_first, ea.v_last} & {eb.v_first, eb.v_last}:
                    continue
                if abs(float(da @ dirs[b])) < BAND_PARALLEL:
                    continue
                if max(edges[a].h.max(), eb.h.max()) > GRADED * min(ea.h.min(), eb.h.min()):
                    continue
                h = min(hm[a], hm[b])
                ends = eb.samples[[0, -1]] - pa
                w = ends @ across
                if np.abs(w).max() >= h or np.abs(w).min() < 1e-6 * h:
                    continue
                tb = ends @ da
                lo, hi = max(0.0, tb.min()), min(ea.length, tb.max())
                if hi - lo < BAND_OVERLAP * h:
                    continue
                poly = _face_polygon(model, face) if poly is None else poly
                mid = pa + 0.5 * (lo + hi) * da + 0.5 * w.mean() * across - face.origin
                if not shapely.contains_xy(poly, mid @ face.x_axis, mid @ face.y_axis):
                    continue
                parent[_root(parent, a)] = _root(parent, b)
        comps: dict[int, list[int]] = {}
        for e in eids:
            comps.setdefault(_root(parent, e), []).append(e)
        for comp in comps.values():
            if len(comp) < 3 or used & set(comp):  # two: a pair (or refused as one)
                continue
            band = Band.build(edges, comp, normal)
            if band is not None:
                bands.append(band)
                used |= set(comp)
    return bands


class Strips:
    """Tied segment counts and matched placement of paired edges, chains and bands (see the
    module docstring): every edge's count is a sum of unknowns plus a constant."""

    def __init__(self, pairs, eids, edges, chains=(), bands=()):
        col = {e: k for k, e in enumerate(eids)}
        self.col = col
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
        #: edges placed with the partner's spacing (:func:`graded_pairs`), set by the caller
        self.graded: set[int] = set()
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
        # an edge facing a chain: its count the chain's, summed, and its steps (its own
        # unknown, which no face sees: each of its uses is a use of its chain's edges)
        self.chains: dict[int, tuple[int, ...]] = {}
        self.steps: dict[int, int] = {}
        self.skip: dict[int, tuple[bool, bool]] = {}
        for a, chain, turns in chains:
            if a in col and a not in adj and all(b in col for b in chain):
                self.chains[a] = tuple(chain)
                self.steps[a], self.skip[a] = chain_steps(edges, chain, edges[a], turns)
        # a chain's first and last edge, unless placed from a partner, gets a node
        # across from the vertex of the edge it faces that it runs on beyond
        self.corner: dict[int, int] = {
            b: a
            for a, chain in self.chains.items()
            for b in {chain[0], chain[-1]}
            if b not in self.parent
        }
        # every edge's count as a sum of unknowns plus a constant (rows, cols, const):
        # its tied set's; an edge facing a chain, its chain's; a band's edge, its spans'
        self.bands = list(bands)
        self.band_of: dict[int, int] = {}
        for k, band in enumerate(self.bands):
            if all(e in col and e not in adj and e not in self.chains for e in band.eids):
                self.band_of.update({e: k for e in band.eids})
        self.span0 = []  # each band's first span unknown
        n_unknowns = self.n_groups
        for band in self.bands:
            self.span0.append(n_unknowns)
            n_unknowns += len(band.spans)
        self.n_unknowns = n_unknowns
        self._edges = edges
        self._eids = list(eids)
        rows, cols = [], []
        self.const = self.offset.copy()
        for k, e in enumerate(eids):
            if e in self.chains:
                for b in self.chains[e]:
                    rows.append(k)
                    cols.append(int(self.group[col[b]]))
                self.const[k] = self.steps[e] + sum(
                    int(self.offset[col[b]]) for b in self.chains[e]
                )
            elif e in self.band_of:
                kb = self.band_of[e]
                ka, kz, _ = self.bands[kb].ends[e]
                rows.extend([k] * (kz - ka))
                cols.extend(range(self.span0[kb] + ka, self.span0[kb] + kz))
                self.const[k] = 0
            else:
                rows.append(k)
                cols.append(int(self.group[k]))
        order = np.argsort(rows, kind="stable")
        self.rows = np.asarray(rows, dtype=np.int64)[order]
        self.cols = np.asarray(cols, dtype=np.int64)[order]
        self.starts = np.searchsorted(self.rows, np.arange(len(eids) + 1))
        self.is_span = np.zeros(n_unknowns, dtype=bool)
        self.is_span[self.n_groups :] = True
        self.last = None  # the unknowns of the last counts (edge_counts)

    def ordered(self, eids) -> list[int]:
        """``eids`` with every paired edge after the edge it is placed from, and every
        edge facing a chain after the chain's edges."""
        rank = {e: k for k, e in enumerate(self.order)}
        return sorted(eids, key=lambda e: (e in self.chains, e in rank, rank.get(e, e)))

    def followers(self, eids) -> set[int]:
        """The edges placed from ``eids``, directly or through others (a band's edges
        from any of them)."""
        out, todo = set(), set(eids)
        while todo:
            nxt = {b for b, a in self.parent.items() if a in todo and b not in out}
            out |= nxt
            todo = nxt
        seen = out | set(eids)
        out |= {a for a, chain in self.chains.items() if seen & set(chain)}
        for k in {self.band_of[e] for e in seen if e in self.band_of}:
            out |= set(self.bands[k].eids)
        return out

    def _counts(self, n) -> np.ndarray:
        return self.const + np.bincount(self.rows, n[self.cols], len(self.const)).astype(np.int64)

    def edge_counts(self, n) -> np.ndarray:
        """Each edge's count from the unknowns' ``n`` (kept for the placement: a band's
        nodes follow its spans' counts)."""
        self.last = np.asarray(n, dtype=np.int64).copy()
        return self._counts(self.last)

    def previous(self, n_edges) -> np.ndarray:
        """The unknowns of the counts ``n_edges`` last made."""
        if self.last is not None:
            return self.last.copy()
        n = np.zeros(self.n_unknowns, dtype=np.int64)
        n[self.group] = n_edges - self.offset
        return n

    def unknowns_of(self, cols) -> np.ndarray:
        """The unknowns that the edges at columns ``cols`` sum."""
        return np.unique(
            np.concatenate([self.cols[self.starts[k] : self.starts[k + 1]] for k in cols])
        )

    def uses(self, n_faces, use_face, use_edge):
        """The edge uses as uses of the unknowns (one per unknown its count sums) and
        each face's fixed part of its total (the constants)."""
        use_face = np.asarray(use_face, dtype=np.int64)
        use_edge = np.asarray(use_edge, dtype=np.int64)
        k = self.starts[use_edge + 1] - self.starts[use_edge]
        first = np.repeat(self.starts[use_edge] - np.cumsum(k) + k, k)
        at = first + np.arange(int(k.sum()))
        fixed = np.bincount(use_face, self.const[use_edge], n_faces)
        return np.repeat(use_face, k), self.cols[at], np.rint(fixed).astype(np.int64)

    def toggle_costs(self, n, nstar, minimum):
        """Cost and direction of changing an unknown by one: the growth of ``|ln(n / n*)|``
        summed over the edges whose counts sum it (as :func:`cadquad._parity.toggle_costs`)."""
        ns = np.maximum(np.asarray(nstar, dtype=np.float64), 1e-300)
        ne = self._counts(n)
        base = np.abs(np.log(np.maximum(ne, 1) / ns))
        up = np.abs(np.log((ne + 1) / ns)) - base
        down = np.where(
            ne - 1 >= np.maximum(minimum, 1),
            np.abs(np.log(np.maximum(ne - 1, 1) / ns)) - base,
            np.inf,
        )
        up = np.bincount(self.cols, up[self.rows], self.n_unknowns)
        down = np.bincount(self.cols, down[self.rows], self.n_unknowns)
        down[self.is_span & (n < 2)] = np.inf  # a span keeps a segment
        step = np.where(up <= down, 1, -1).astype(np.int64)
        return np.maximum(np.minimum(up, down), 0.0), step

    def tied(self, nstar, minimum):
        """One ideal count (the geometric mean) and one minimum (the largest) per tied set,
        less each edge's offset; per band span, its integral of ``1 / h`` and one."""
        size = np.bincount(self.group, minlength=self.n_groups)
        base = np.maximum(nstar - self.offset, 0.5)
        logs = np.bincount(self.group, np.log(base), self.n_groups)
        most = np.ones(self.n_groups, dtype=np.int64)
        np.maximum.at(most, self.group, minimum - self.offset)
        ideal = [np.exp(logs / size)] + [b.ideal(self._edges) for b in self.bands]
        low = [most] + [np.ones(len(b.spans), dtype=np.int64) for b in self.bands]
        return np.concatenate(ideal), np.concatenate(low)

    def band_lengths(self, edge) -> np.ndarray | None:
        """Arc lengths of a band edge's nodes from its spans' counts, or None."""
        k = self.band_of[edge.eid]
        band = self.bands[k]
        if self.last is None:
            return None
        m = self.last[self.span0[k] : self.span0[k] + len(band.spans)]
        s = band.lengths(edge.eid, edge, band.points(self._edges, m))
        return s if len(s) == edge.n + 1 and np.diff(s).min() > 0 else None
