"""Thin features: the size is capped by the local width (beyond the paper).

A channel narrower than the requested size ``h`` would get nodes on its two
walls ``h`` apart with nothing across, and no valid quad joins them. So for
planar input the size is capped by the local width: every feature gets at
least one element across.

The width is measured by morphological openings. For a tested width ``t``
(a geometric series from the largest size down to 1/32 of it), the *thin
set* ``T_t`` is the part of the domain farther than ``t/2`` from the opening
of the domain by a disc of diameter ``t`` (the tolerance keeps convex corners
of 60° and more from counting as thin): points there lie in features
narrower than ``t``. The cap grows linearly away from each thin set, so the
size field stays continuous and graded::

    h_eff(x) = min(h(x), min_t ( t / sqrt(2) + rate * dist(x, T_t) ))

Openings stop at 1/32 of the size, and they miss the narrowest *gaps*: a
hole whose vertex comes within h/50 of the outer edge leaves a pinch that no
disc resolves. Gaps between rings are measured exactly instead: the closest
approach of two polylines is always at a vertex of one of them, so the
distance from every vertex of each ring to every other ring finds every
pinch. A vertex ``v`` closer than ``h(v)`` to another ring caps the size at
that gap ``d`` (one square element across it) and grows at the same rate;
the caps are pooled on the same geometric levels ``h_max 2^(-k/2)``, each
point on the largest level not above its gap, so that evaluating the cap
costs one distance query per level.
"""

from __future__ import annotations

import numpy as np
import shapely

__all__ = ["ThinFeatureCap", "point_caps", "thin_feature_cap"]

_LEVELS = 11  # t = h_max * 2**(-k/2), k = 0..10: down to h_max / 32
_RATE = 0.5  # growth of the cap away from a thin feature, per unit length


class ThinFeatureCap:
    """A size function capped by the local width of a polygon (see the module docstring)."""

    def __init__(self, base, thin_sets, rate=_RATE):
        self.base = base
        # (cap value, geometry of the thin set, its bounds), smallest cap first
        self.thin_sets = sorted(
            ((c, g, np.asarray(g.bounds)) for c, g in thin_sets), key=lambda s: s[0]
        )
        self.rate = rate
        self.constant = None
        # a distance query per point: sampled on a lattice no more often than the
        # splitting lines would sample it (see _linesize.SizeLattice.build)
        self.lattice_per_quad = 16
        #: every level a point set (a face's model caps): the compiled pass can take them
        self.points_only = bool(self.thin_sets) and all(
            isinstance(g, _PointSet) for _, g, _ in self.thin_sets
        )
        self._pack = None

    def _packed(self, h_top):
        """The levels as ``_features_nb.capped_levels`` takes them, their cells as wide as
        the reach of ``h_top`` (at least the size anywhere in the query): rebuilt only
        when a query reaches farther than the cells were built for. A point farther
        than a level's reach keeps its size, whatever point the cells give it, so the
        cells' width changes no value."""
        if self._pack is not None and self._pack[0] >= h_top:
            return self._pack[1]
        # a level whose cap is at least h_top caps no point: no cells (none are asked)
        cells = [
            thin._cells_for((h_top - cap) / self.rate) if cap < h_top else _NO_CELLS
            for cap, thin, _ in self.thin_sets
        ]
        keys = [c[3] for c in cells]
        offsets = np.cumsum([0] + [len(c[6]) for c in cells])[:-1]
        packed = (
            np.array([cap for cap, _, _ in self.thin_sets], dtype=np.float64),
            np.array([b for _, _, b in self.thin_sets], dtype=np.float64).reshape(-1, 4),
            float(self.rate),
            np.array([c[0] for c in cells], dtype=np.float64),
            np.array([c[1][0] for c in cells], dtype=np.int64),
            np.array([c[1][1] for c in cells], dtype=np.int64),
            np.array([c[2] for c in cells], dtype=np.int64),
            np.cumsum([0] + [len(k) for k in keys]).astype(np.int64),
            np.concatenate(keys).astype(np.int64),
            np.concatenate([c[4] + o for c, o in zip(cells, offsets)]).astype(np.int64),
            np.concatenate([c[5] for c in cells]).astype(np.int64),
            np.ascontiguousarray(np.concatenate([c[6] for c in cells])),
        )
        self._pack = (h_top, packed)
        return packed

    def __getstate__(self):  # the packed cells are rebuilt where the field is used
        state = dict(self.__dict__)
        state["_pack"] = None
        return state

    def __call__(self, xy):
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        h = np.array(self.base(xy), dtype=np.float64)
        kernel = _levels_kernel() if len(xy) and self.points_only else None
        if kernel is not None:  # every level in one compiled pass, the same values
            kernel(np.ascontiguousarray(xy), h, *self._packed(float(h.max())))
            return h
        for cap, thin, (x0, y0, x1, y1) in self.thin_sets:
            # a point farther from the set than (h - cap) / rate keeps its h, and
            # the distance to the set's box is a cheap lower bound of that distance
            dx = np.maximum(np.maximum(x0 - xy[:, 0], xy[:, 0] - x1), 0.0)
            dy = np.maximum(np.maximum(y0 - xy[:, 1], xy[:, 1] - y1), 0.0)
            sel = np.flatnonzero(self.rate * np.hypot(dx, dy) < h - cap)
            fast = len(sel) >= _CULL_QUERIES or (len(sel) and _cells_kernel() is not None)
            if fast and isinstance(thin, _PointSet):
                # many queries: the set's points binned in cells of the cap's reach
                # give each query the few points that can cap it (the rest are
                # farther than the reach: the distance found is then >= it too)
                reach = float((h[sel].max() - cap) / self.rate)
                d = thin.distance_within(xy[sel], reach)
                if d is not None:
                    h[sel] = np.minimum(h[sel], cap + self.rate * d)
                    continue
            if len(sel):
                h[sel] = np.minimum(h[sel], cap + self.rate * _distance(xy[sel], thin))
        return h


#: this many queries of one level at least are first culled by the cells of its reach
_CULL_QUERIES = 512
#: the cells are a little wider than the reach, so that a point culled is surely beyond it
_CULL_MARGIN = 1.0 + 1e-6
#: above this many (query, point) pairs per query in the cells, the R-tree is cheaper
_CELL_PAIRS_PER_QUERY = 400
_CELL_CHUNK = 4096  # queries whose pairs are formed at once

#: a point set this small is measured in numpy, every point against every one: a query
#: of the R-tree costs about 6 us a point, and making the shapely points 3 us more
_BRUTE_POINTS = 256
_BRUTE_PAIRS = 1 << 20  # query points x set points per chunk


def _distance(xy, geom):
    """Distances from points to ``geom``; a point cloud through its R-tree (GEOS scans it)."""
    if isinstance(geom, _PointSet) and len(geom._xy) <= _BRUTE_POINTS:
        return _nearest_brute(xy, geom._xy)
    pts = shapely.points(xy)
    if isinstance(geom, shapely.STRtree):
        _, d = geom.query_nearest(pts, return_distance=True, all_matches=False)
        return d
    return shapely.distance(pts, geom)


def thin_feature_cap(poly, size, h_max: float, rate: float = _RATE):
    """``size`` capped by the local width of ``poly``, or ``size`` itself if nothing is thin."""
    thin_sets = []
    area = poly.area
    tips = _sharp_tips(poly, size)
    touch = _touch_points(poly, size)
    for k in range(_LEVELS):
        t = h_max * 2.0 ** (-k / 2.0)
        with np.errstate(all="ignore"):  # GEOS on slivers that vanish under the buffer
            opened = poly.buffer(-t / 2, quad_segs=8).buffer(t / 2, quad_segs=8)
            region = opened.buffer(t / 2, quad_segs=8)
            thin = poly.difference(region)
        if thin.is_empty or thin.area <= 1e-9 * area:
            break  # every point is at least t wide: smaller t change nothing
        near = [shapely.Point(v).buffer(r * t, quad_segs=4) for v, r, hv in tips if t < hv / 4]
        near += [shapely.Point(v).buffer(hv, quad_segs=4) for v, hv in touch if t < hv / 4]
        if near:
            thin = thin.difference(shapely.union_all(near))
            if thin.is_empty:
                continue
        # a simpler outline is as good a distance target and much cheaper to query
        thin = shapely.simplify(thin, 0.05 * t)
        shapely.prepare(thin)
        thin_sets.append((t / np.sqrt(2.0), thin))
    thin_sets += _gap_sets(poly, size, h_max, touch)
    if not thin_sets:
        return size
    return ThinFeatureCap(size, thin_sets, rate)


#: sharper convex corners are slivers: graded by width all the way (see _sharp_tips)
_WEDGE_MIN = float(np.deg2rad(12.0))


def _sharp_tips(poly, size) -> list:
    """(vertex, reach per unit width, h) of the convex corners sharper than 60°.

    A wedge of angle θ is narrower than ``t`` within ``t / (2 tan(θ/2))`` of
    its tip at every ``t``: it is thin at all scales, and capping by width
    would grade the size down towards zero into the tip, a cascade of ever
    smaller, worse elements where one kite would do. So near a sharp tip the
    widths below a quarter of the local size are not counted: the tip gets
    elements of about ``h / 4`` and no smaller.

    Only corners of ``_WEDGE_MIN`` (12°) and more: a sharper wedge, a sliver,
    can be long, and one row of elements graded down its width is then the
    only way to keep one element across it (the face mesher ends that row
    with a kite quad at the tip, ``FaceOptions.tip_angle``).
    """
    out = []
    for k, ring in enumerate([poly.exterior, *poly.interiors]):
        X = np.asarray(ring.coords)[:-1, :2]
        ccw = ring.is_ccw
        a, b = np.roll(X, 1, axis=0) - X, np.roll(X, -1, axis=0) - X
        cross = b[:, 0] * a[:, 1] - b[:, 1] * a[:, 0]
        # the domain is on the left of an exterior (CCW) ring and of a hole given CW
        convex = (cross > 0) if (k == 0) == ccw else (cross < 0)
        cosang = (a * b).sum(1) / np.maximum(np.hypot(*a.T) * np.hypot(*b.T), 1e-300)
        theta = np.arccos(np.clip(cosang, -1.0, 1.0))
        sel = np.flatnonzero(convex & (theta < np.pi / 3) & (theta >= _WEDGE_MIN))
        if len(sel):
            hv = size(X[sel])
            for j, v, h in zip(sel, X[sel], hv):
                out.append((v, 1.0 / (2.0 * np.tan(0.5 * theta[j])) + 1.0, float(h)))
    return out


def _touch_points(poly, size) -> list:
    """(point, h) where two rings touch (a vertex of both, ``_geometry._touching_rings``).

    Near a hole tangent to another ring the gap closes like ``d^2 / 2R``: a
    cusp, thin at every scale, as a sharp tip is. Within ``h`` of the touch
    point, widths and gaps below ``h / 4`` are not counted (``_sharp_tips``):
    the splitter puts a kite quad in each cusp (``_split._Splitter._pinch``)
    where a cap graded by the width would refine towards zero.
    """
    rings = [np.asarray(r.coords)[:-1, :2] for r in [poly.exterior, *poly.interiors]]
    if len(rings) < 2:
        return []
    X = np.concatenate(rings)
    owner = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    _, inv = np.unique(X, axis=0, return_inverse=True)
    inv = inv.ravel()
    rings_at = np.bincount(inv, minlength=inv.max() + 1)
    firsts = np.unique(inv, return_index=True)[1]
    shared = [i for i in firsts if rings_at[inv[i]] > 1 and len(set(owner[inv == inv[i]])) > 1]
    if not shared:
        return []
    P = X[shared]
    return list(zip(P, np.asarray(size(P), dtype=np.float64).tolist()))


#: finest gap level: gaps below h_max * 2**(-_GAP_LEVELS / 2) use that level
_GAP_LEVELS = 60


def _gap_sets(poly, size, h_max: float, touch=()) -> list:
    """(cap, MultiPoint) levels for vertices closer to another ring than the size
    (none within ``h`` of a ``touch`` point: see :func:`_touch_points`)."""
    rings = [poly.exterior, *poly.interiors]
    if len(rings) < 2:
        return []
    pts, gaps = [], []
    for i, ri in enumerate(rings):
        V = np.asarray(ri.coords)[:-1, :2]
        others = shapely.MultiLineString([r for j, r in enumerate(rings) if j != i])
        d = shapely.distance(shapely.points(V), others)
        hv = size(V)
        near = d < hv
        for p, hp in touch:
            near &= (np.hypot(*(V - p).T) > hp) | (d >= hp / 4)
        pts.append(V[near])
        gaps.append(d[near])
    return point_caps(np.concatenate(pts), np.concatenate(gaps), h_max)


def point_caps(points: np.ndarray, caps: np.ndarray, h_max: float) -> list:
    """Pool point caps on the levels ``h_max 2^(-k/2)``: a list of (cap, MultiPoint).

    Level ``k`` holds the points whose cap lies in ``[t_k, t_{k-1})`` and
    caps them at ``t_k``, never above the asked value.
    """
    if not len(points):
        return []
    k = np.ceil(-2.0 * np.log2(np.maximum(caps, 1e-300) / h_max))
    k = np.clip(k, 0, _GAP_LEVELS).astype(np.int64)
    out = []
    for lev in np.unique(k):
        out.append((h_max * 2.0 ** (-lev / 2.0), _PointSet(points[k == lev])))
    return out


def _nearest_brute(xy, pts):
    """Distance from each of ``xy`` to the nearest of ``pts``, as GEOS computes it."""
    out = np.empty(len(xy))
    step = max(1, _BRUTE_PAIRS // max(1, len(pts)))
    for i in range(0, len(xy), step):
        dx = xy[i : i + step, None, 0] - pts[None, :, 0]
        dy = xy[i : i + step, None, 1] - pts[None, :, 1]
        out[i : i + step] = np.sqrt((dx * dx + dy * dy).min(axis=1))
    return out


def _cells_kernel():
    """``_features_nb.cells_nearest`` if this process runs the numba kernels, else None."""
    from . import _kernels

    if _kernels._KERNELS is None:
        return None
    from ._features_nb import cells_nearest

    return cells_nearest


#: the cells of a level no query reaches (``ThinFeatureCap._packed``)
_NO_CELLS = (
    1.0,
    np.zeros(2, dtype=np.int64),
    1,
    np.zeros(0, dtype=np.int64),
    np.zeros(0, dtype=np.int64),
    np.zeros(0, dtype=np.int64),
    np.zeros((0, 2)),
)


def _levels_kernel():
    """``_features_nb.capped_levels`` if this process runs the numba kernels, else None."""
    from . import _kernels

    if _kernels._KERNELS is None:
        return None
    from ._features_nb import capped_levels

    return capped_levels


class _PointSet(shapely.STRtree):
    """Points as a thin set: an R-tree for distances, with ``bounds`` like a geometry."""

    def __init__(self, xy):
        super().__init__(shapely.points(xy))
        self.bounds = (*xy.min(0), *xy.max(0))
        self._xy = xy

    def distance_within(self, xy, reach: float) -> np.ndarray | None:
        """Distances from ``xy`` to the set, exact below ``reach`` (at least it above).

        The set's points are binned once in square cells a little wider than
        ``reach`` (rebuilt when a wider reach is asked); each query is measured
        against the points of its cell and its 8 neighbours only, as
        :func:`_nearest_brute` measures them (the nearest point within the
        reach is among them; a query with none there gets the cell width or
        more). None when the cells hold too many points per query for this to
        beat the R-tree.
        """
        width, lo, ny, keys, first, count, sxy = self._cells_for(reach)
        kernel = _cells_kernel()
        if kernel is not None:
            return kernel(
                np.ascontiguousarray(xy), width, lo[0], lo[1], ny, keys, first, count, sxy
            )
        ij = np.floor(xy / width).astype(np.int64) - lo
        hits = []
        total = 0
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                i, j = ij[:, 0] + di, ij[:, 1] + dj
                k = np.where((i >= 0) & (j >= 0) & (j < ny), i * ny + j, -1)
                pos = np.minimum(np.searchsorted(keys, k), len(keys) - 1)
                q = np.flatnonzero(keys[pos] == k)
                c = count[pos[q]]
                hits.append((q, first[pos[q]], c))
                total += int(c.sum())
        if total > _CELL_PAIRS_PER_QUERY * len(xy) + _BRUTE_PAIRS:
            return None
        best = np.full(len(xy), np.inf)
        for q, start, c in hits:
            # pairs (query, point), grouped by query in order
            for lo_ in range(0, len(q), _CELL_CHUNK):
                cut = slice(lo_, lo_ + _CELL_CHUNK)
                qq, ss, cc = q[cut], start[cut], c[cut]
                ends = np.cumsum(cc)
                rep = np.repeat(np.arange(len(qq)), cc)
                p = np.repeat(ss - (ends - cc), cc) + np.arange(int(ends[-1]) if len(ends) else 0)
                dx = xy[qq[rep], 0] - sxy[p, 0]
                dy = xy[qq[rep], 1] - sxy[p, 1]
                d2 = dx * dx + dy * dy
                if len(d2):
                    m = np.minimum.reduceat(d2, ends - cc)
                    best[qq] = np.minimum(best[qq], m)
        return np.sqrt(best)

    def _cells_for(self, reach: float):
        """The set's points binned in square cells a little wider than ``reach`` (kept,
        and rebuilt when a wider reach is asked): ``(width, lo, ny, keys, first,
        count, points sorted by cell)``."""
        cells = getattr(self, "_cells", None)
        if cells is None or cells[0] < reach:
            width = max(reach * _CULL_MARGIN, 1e-300)
            ij = np.floor(self._xy / width).astype(np.int64)
            lo = ij.min(0) - 1
            ij -= lo
            ny = int(ij[:, 1].max()) + 2
            key = ij[:, 0] * ny + ij[:, 1]
            order = np.argsort(key, kind="stable")
            keys, first, count = np.unique(key[order], return_index=True, return_counts=True)
            sxy = np.ascontiguousarray(self._xy[order])
            self._cells = cells = (width, lo, ny, keys, first, count, sxy)
        return cells

    def __reduce__(self):  # STRtree does not pickle; worker processes rebuild it
        return (_PointSet, (self._xy,))
