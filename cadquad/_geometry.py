"""Planar input: validation, curve detection and boundary discretization.

A domain is a shapely ``Polygon`` (exterior counter-clockwise, holes
clockwise after orientation). Its rings are cut at *corners* — vertices whose
turning angle exceeds the feature angle — into curves; a ring without corners
(a circle given as a 720-gon) is one closed curve. Each curve gets the integer
number of sides nearest to ``n* = ∫ ds / h`` (at least one, and at least three
on a ring), the total per domain is made even (§2.3) and the nodes are placed
by arc length with equal integrals of ``1/h`` (eq. 14, 25).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from ._boundary import (
    corner_indices,
    fix_parity,
    inverse_size_integral,
    place_by_size,
    polyline_at,
    sample_polyline,
    segment_counts,
)
from ._errors import GeometryError
from ._geom2d import signed_area

__all__ = ["parse_geometry", "Curve", "DiscretizedDomain", "discretize_domain"]


def _ring_name(k: int) -> str:
    return "exterior ring" if k == 0 else f"hole {k}"


def _clean_ring(coords: np.ndarray, part: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ring's distinct vertices (no closing repeat) and their indices in ``coords``."""
    X = np.asarray(coords, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] < 2:
        raise GeometryError(
            f"polygon {part}, {_ring_name(k)}: expected (K, 2) points, got shape {X.shape}"
        )
    X = X[:, :2]
    bad = ~np.isfinite(X).all(1)
    if bad.any():
        v = int(np.flatnonzero(bad)[0])
        raise GeometryError(
            f"polygon {part}, {_ring_name(k)}: vertex {v} has a NaN or infinite coordinate"
        )
    if len(X) > 1 and np.array_equal(X[0], X[-1]):
        X = X[:-1]
    # duplicate consecutive points are accepted and removed
    keep = np.ones(len(X), dtype=bool)
    if len(X) > 1:
        scale = max(float(np.ptp(X, axis=0).max()), 1e-300)
        d = np.hypot(*(X - np.roll(X, 1, axis=0)).T)
        keep = d > 1e-12 * scale
        if not keep.any():
            keep[0] = True
    idx = np.flatnonzero(keep)
    X = X[keep]
    if len(X) < 3:
        raise GeometryError(
            f"polygon {part}, {_ring_name(k)} is degenerate: {len(X)} distinct vertices, "
            "a ring needs at least 3"
        )
    return X, idx


def _polygon_from_rings(rings, part):
    try:
        return Polygon(rings[0], rings[1:])
    except Exception as exc:
        raise GeometryError(f"polygon {part}: {exc}") from exc


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{float(c):.6g}" for c in p) + ")"


def _first_crossing(X: np.ndarray):
    """The first pair of edges of the closed ring ``X`` that meet improperly.

    Returns ``(i, j, point)``: edge ``i`` (vertex ``i`` to ``i + 1``) meets
    edge ``j``, or ``None``. Consecutive edges meet properly at their shared
    vertex; they count only when they overlap (a spike that doubles back).
    """
    K = len(X)
    E = np.roll(X, -1, axis=0) - X
    # consecutive edges overlapping: collinear and pointing back
    En = np.roll(E, -1, axis=0)
    cross = E[:, 0] * En[:, 1] - E[:, 1] * En[:, 0]
    dot = (E * En).sum(1)
    scale = np.hypot(*E.T) * np.hypot(*En.T)
    back = np.flatnonzero((np.abs(cross) <= 1e-12 * scale) & (dot < 0))
    found = [(int(i), (int(i) + 1) % K, X[(int(i) + 1) % K]) for i in back[:1]]
    segs = shapely.linestrings(np.stack([X, X + E], axis=1))
    # bounding boxes first, then the exact test on the few non-consecutive candidates
    a, b = shapely.STRtree(segs).query(segs)
    d = (b - a) % K
    keep = (a < b) & (d != 1) & (d != K - 1)
    a, b = a[keep], b[keep]
    hit = shapely.intersects(segs[a], segs[b])
    if hit.any():
        a, b = a[hit], b[hit]
        k = int(np.lexsort((b, a))[0])
        i, j = int(a[k]), int(b[k])
        found.append((i, j, shapely.get_coordinates(shapely.intersection(segs[i], segs[j]))[0]))
    return min(found, key=lambda f: (f[0], f[1])) if found else None


def _check_ring(X: np.ndarray, idx: np.ndarray, part: int, k: int) -> None:
    """Reject a self-intersecting or zero-area ring; ``idx`` maps vertices to the input's."""
    scale = max(float(np.ptp(X, axis=0).max()), 1e-300)
    ring = shapely.LinearRing(X)
    if not ring.is_simple:
        # all vertices on one line: the distance off the principal axis vanishes
        Xc = X - X.mean(0)
        normal = np.linalg.eigh(Xc.T @ Xc)[1][:, 0]
        if np.abs(Xc @ normal).max() <= 1e-14 * scale:
            raise GeometryError(
                f"polygon {part}, {_ring_name(k)} has zero area: all its vertices are collinear"
            )
        hit = _first_crossing(X)
        if hit is None:  # pragma: no cover - GEOS and the segment test disagree
            reason = shapely.is_valid_reason(shapely.Polygon(X))
            raise GeometryError(f"polygon {part}, {_ring_name(k)} self-intersects: {reason}")
        i, j, p = hit
        K = len(X)
        vi, vj = (int(idx[i]), int(idx[(i + 1) % K])), (int(idx[j]), int(idx[(j + 1) % K]))
        raise GeometryError(
            f"polygon {part}, {_ring_name(k)} self-intersects at {_fmt_point(p)}: the edge "
            f"from vertex {vi[0]} to {vi[1]} meets the edge from vertex {vj[0]} to {vj[1]}"
        )
    if abs(shapely.Polygon(X).area) <= 1e-14 * scale**2:
        raise GeometryError(f"polygon {part}, {_ring_name(k)} has zero area")


def _touching_rings(poly: Polygon, part: int) -> Polygon:
    """``poly`` with each point where two rings touch a vertex of both.

    OGC validity allows a hole to touch the exterior ring or another hole at
    single points (rings that cross or overlap make the polygon invalid and are
    rejected before). The mesher joins two such rings at a node they share
    (``_split._Splitter._join_touching``), so a vertex of one ring within
    ``_TOUCH`` (of the extent) of another ring is made a vertex of that ring
    too, at the same point: snapped to its vertex there, or inserted into its
    side. The discretization keeps such points as corners (:func:`_shared_vertices`).
    Rings that touch along a line are rejected.
    """
    rings = [np.asarray(r.coords)[:-1, :2] for r in [poly.exterior, *poly.interiors]]
    if len(rings) < 2:
        return poly
    x0, y0, x1, y1 = poly.bounds
    tol = _TOUCH * float(np.hypot(x1 - x0, y1 - y0))
    lines = [shapely.LinearRing(X) for X in rings]
    tree = shapely.STRtree(lines)
    a, b = tree.query(lines, predicate="dwithin", distance=tol)
    keep = a < b
    if not keep.any():
        return poly
    for i, j in zip(a[keep].tolist(), b[keep].tolist()):
        rings[j] = _snapped(rings[j], rings[i], tol)
        rings[i] = _snapped(rings[i], rings[j], tol)
    out = _polygon_from_rings(rings, part)
    _check_two_at_a_point(rings, part)
    lines = [out.exterior, *out.interiors]
    for i, j in zip(a[keep].tolist(), b[keep].tolist()):
        inter = shapely.intersection(lines[i], lines[j])
        if not out.is_valid or shapely.get_type_id(inter) not in (0, 4, 7):  # points only
            p = shapely.get_coordinates(inter)[0] if not inter.is_empty else rings[j][0]
            raise GeometryError(
                f"polygon {part}: {_ring_name(j)} touches {_ring_name(i)} along a line at "
                f"{_fmt_point(p)}; rings may touch at single points only"
            )
    return out


def _check_two_at_a_point(rings: list[np.ndarray], part: int) -> None:
    """Two rings may touch at a point, not three: the splitter joins one pair there."""
    P = np.concatenate(rings)
    owner = np.repeat(np.arange(len(rings)), [len(X) for X in rings])
    pts, inv = np.unique(P, axis=0, return_inverse=True)
    pairs = np.unique(np.c_[inv.ravel(), owner], axis=0)  # (point, ring) once each
    count = np.bincount(pairs[:, 0], minlength=len(pts))
    if count.max() > 2:
        k = int(np.argmax(count))
        names = ", ".join(_ring_name(r) for r in pairs[pairs[:, 0] == k, 1].tolist())
        raise GeometryError(
            f"polygon {part}: {count[k]} rings ({names}) touch at {_fmt_point(pts[k])}; "
            "at most two rings may meet at a point"
        )


#: a vertex this close to another ring (relative to the extent) touches it (``_split._SHARED``)
_TOUCH = 1e-9


def _snapped(X: np.ndarray, Y: np.ndarray, tol: float) -> np.ndarray:
    """Ring ``X`` (open, (K, 2)) with the vertices of ring ``Y`` that touch it made its own:
    a vertex of ``X`` within ``tol`` of one of ``Y`` takes its coordinates, and one within
    ``tol`` of a side of ``X`` only is inserted into that side."""
    X = X.copy()
    for p in Y:
        d = np.hypot(*(X - p).T)
        k = int(np.argmin(d))
        if d[k] <= tol:
            X[k] = p
            continue
        sides = shapely.linestrings(np.stack([X, np.roll(X, -1, axis=0)], axis=1))
        ds = shapely.distance(sides, shapely.Point(p))
        k = int(np.argmin(ds))
        if ds[k] <= tol:
            X = np.insert(X, k + 1, p, axis=0)
    return X


def _shared_vertices(rings: list[np.ndarray]) -> list[np.ndarray]:
    """Per ring, the indices of its vertices that another ring holds too (touch points)."""
    seen: dict[tuple, set] = {}
    for k, X in enumerate(rings):
        for p in map(tuple, X.tolist()):
            seen.setdefault(p, set()).add(k)
    shared = {p for p, ks in seen.items() if len(ks) > 1}
    return [
        np.array([i for i, p in enumerate(map(tuple, X.tolist())) if p in shared], dtype=int)
        for X in rings
    ]


def _validate(poly: Polygon, part: int) -> Polygon:
    rings = [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
    cleaned = []
    for k, r in enumerate(rings):
        X, idx = _clean_ring(r, part, k)
        _check_ring(X, idx, part, k)
        cleaned.append(X)
    poly = _polygon_from_rings(cleaned, part)
    if not poly.is_valid:
        reason = shapely.is_valid_reason(poly)
        shell = shapely.Polygon(cleaned[0])
        for k, X in enumerate(cleaned[1:], start=1):
            h = shapely.Polygon(X)
            if not shell.contains(h):
                raise GeometryError(
                    f"polygon {part}, hole {k} is not inside the exterior ring ({reason})"
                )
            for m, Y in enumerate(cleaned[k + 1 :], start=k + 1):
                inter = h.intersection(shapely.Polygon(Y))
                if inter.area > 0:
                    raise GeometryError(f"polygon {part}: holes {k} and {m} overlap ({reason})")
                if inter.length > 0:
                    raise GeometryError(
                        f"polygon {part}: holes {k} and {m} touch along a line ({reason}); "
                        "rings may touch at single points only"
                    )
        if reason.startswith("Interior is disconnected"):
            raise GeometryError(
                f"polygon {part}: its holes cut the interior apart, touching one another and "
                f"the exterior ring in a closed chain ({reason})"
            )
        raise GeometryError(f"polygon {part} is invalid: {reason}")
    poly = _touching_rings(poly, part)
    return shapely.geometry.polygon.orient(poly, sign=1.0)


def _check_parts_apart(polys: list[Polygon]) -> None:
    """The parts of a MultiPolygon are meshed independently: they must not meet."""
    if len(polys) < 2:
        return
    tree = shapely.STRtree(polys)
    a, b = tree.query(polys, predicate="intersects")
    keep = a < b
    for i, j in zip(a[keep].tolist(), b[keep].tolist()):
        inter = shapely.intersection(polys[i], polys[j])
        p = shapely.get_coordinates(inter)[0]
        how = "overlap" if inter.area > 0 else "touch"
        raise GeometryError(
            f"polygons {i} and {j} {how} at {_fmt_point(p)}; the parts of a MultiPolygon are "
            "meshed independently and must be disjoint (merge them with shapely.union_all)"
        )


def parse_geometry(geometry) -> list[Polygon]:
    """Validated, oriented polygons from any accepted planar input.

    Accepts a shapely ``Polygon`` or ``MultiPolygon``, or ``(outer, [hole, ...])``
    with (K, 2) point arrays.
    """
    if isinstance(geometry, BaseGeometry):
        if geometry.is_empty:
            raise GeometryError("the geometry is empty")
        if isinstance(geometry, Polygon):
            parts = [geometry]
        elif isinstance(geometry, MultiPolygon):
            parts = list(geometry.geoms)
        else:
            raise GeometryError(f"expected a Polygon or MultiPolygon, got a {geometry.geom_type}")
    elif isinstance(geometry, tuple) and len(geometry) == 2:
        outer, holes = geometry
        if holes is None:
            holes = []
        try:
            rings = [np.asarray(outer, dtype=np.float64)] + [
                np.asarray(h, dtype=np.float64) for h in holes
            ]
        except (TypeError, ValueError) as exc:
            raise GeometryError(f"(outer, holes) must hold (K, 2) point arrays: {exc}") from exc
        for k, r in enumerate(rings):
            _clean_ring(r, 0, k)  # shape, NaN and degeneracy, before shapely sees them
        # build from the raw rings so that messages count the caller's vertices
        parts = [_polygon_from_rings([r[:, :2] for r in rings], 0)]
    else:
        raise GeometryError(
            "geometry must be a shapely Polygon/MultiPolygon, an (outer, [holes]) tuple of "
            f"(K, 2) arrays, or a CAD shape/file; got {type(geometry).__name__}"
        )
    polys = [_validate(p, k) for k, p in enumerate(parts)]
    _check_parts_apart(polys)
    return polys


@dataclass
class Curve:
    """A boundary curve between two corners (or a closed ring without corners)."""

    ring: int
    points: np.ndarray  # polyline, first and last are the corners (closed: first == last)
    nstar: float = 0.0
    n: int = 1
    samples: tuple | None = None
    node_s: np.ndarray | None = None  # arc length of each node along ``points``


@dataclass
class DiscretizedDomain:
    """Boundary nodes of one polygon: loops and their curve bookkeeping."""

    loops: list  # (K_i, 2) arrays
    curve_nodes: list  # per curve: indices into the concatenated loops, in curve order
    corner_nodes: list  # indices of corner nodes
    curves: list | None = None  # the Curve of each entry of curve_nodes


def _curves_of_ring(X: np.ndarray, ring: int, feature_angle: float, forced=()) -> list[Curve]:
    """The curves of ring ``X`` between its corners, and the ``forced`` vertices as corners."""
    corners = np.union1d(corner_indices(X, feature_angle), np.asarray(forced, dtype=int))
    if len(corners) == 0:
        return [Curve(ring, np.vstack([X, X[:1]]))]
    curves = []
    for a, b in zip(corners, np.roll(corners, -1)):
        if b > a:
            pts = X[a : b + 1]
        else:
            pts = np.vstack([X[a:], X[: b + 1]])
        curves.append(Curve(ring, pts))
    return curves


def discretize_domain(
    poly: Polygon, size, feature_angle: float, part: int = 0
) -> DiscretizedDomain:
    """Boundary nodes of ``poly`` against ``size`` (see the module docstring)."""
    rings = [np.asarray(poly.exterior.coords)[:-1]] + [
        np.asarray(r.coords)[:-1] for r in poly.interiors
    ]
    shared = _shared_vertices(rings)  # where rings touch: a node of both
    curves = []
    for k, X in enumerate(rings):
        curves.extend(_curves_of_ring(X, k, feature_angle, shared[k]))
    for c in curves:
        s, _, h = sample_polyline(c.points, size)
        c.samples = (s, h)
        c.nstar = float(inverse_size_integral(s, h)[-1])
    nstar = np.array([c.nstar for c in curves])
    closed = np.array(
        [
            len(_curves_of_ring(rings[c.ring], c.ring, feature_angle, shared[c.ring])) == 1
            and np.array_equal(c.points[0], c.points[-1])
            for c in curves
        ]
    )
    n = segment_counts(nstar, np.where(closed, 3, 1))
    ring_ids = np.array([c.ring for c in curves])
    for k in range(len(rings)):
        sel = np.flatnonzero(ring_ids == k)
        while n[sel].sum() < 3:  # a ring needs three sides; give them where h is exceeded most
            j = sel[np.argmax(nstar[sel] / n[sel])]
            n[j] += 1
    # parity may take a side away, but never from a ring left with fewer than three
    minimum = np.where(closed, 3, 1)
    for k in range(len(rings)):
        sel = ring_ids == k
        if n[sel].sum() <= 3:
            minimum = np.where(sel, n, minimum)
    n = fix_parity(n, nstar, minimum)
    # Coarse chords can cut corners off a curve: a thin triangular hole whose
    # bent side collapses onto its straight side (zero area), or a hole near
    # the outer edge whose chords cross it. The discretized polygon is the
    # domain the mesher sees, so it must be valid; where it is not, the curve
    # that strays furthest from its true shape gets more sides.
    for _ in range(_MAX_REFINE):
        loops, curve_nodes, corner_nodes = _place_nodes(curves, n, ring_ids, len(rings))
        if _loops_valid(loops):
            break
        allpts = np.concatenate(loops)
        dev = np.array([_chord_deviation(c, allpts[ids]) for c, ids in zip(curves, curve_nodes)])
        j = int(np.argmax(dev))
        n[j] += max(1, n[j] // 2)
        n = fix_parity(n, nstar, minimum=n)
    else:
        raise GeometryError(
            f"polygon {part}: the boundary cannot be discretized into a valid polygon "
            f"after {_MAX_REFINE} refinements (rings closer than the size can resolve)"
        )
    closed_rings = {curves[i].ring for i in np.flatnonzero(closed)}
    corner_nodes = [c for c, cv in zip(corner_nodes, curves) if cv.ring not in closed_rings]
    return DiscretizedDomain(loops, curve_nodes, corner_nodes, curves)


#: refinements of a discretized boundary that is not a valid polygon
_MAX_REFINE = 40


def _place_nodes(curves, n, ring_ids, n_rings):
    """Loops, per-curve node ids and corner nodes for segment counts ``n``."""
    loops, curve_nodes, corner_nodes = [], [], []
    offset = 0
    for k in range(n_rings):
        pts_ring = []
        for ci in np.flatnonzero(ring_ids == k):
            c = curves[ci]
            c.n = int(n[ci])
            s, h = c.samples
            sk = place_by_size(s, h, c.n)
            c.node_s = sk
            pts = polyline_at(c.points, sk)
            start = offset + sum(len(p) for p in pts_ring)
            ids = start + np.arange(c.n + 1)
            pts_ring.append(pts[:-1])
            corner_nodes.append(int(start))
            curve_nodes.append(ids)
        loop = np.concatenate(pts_ring)
        total = len(loop)
        for idx in range(len(curve_nodes) - len(pts_ring), len(curve_nodes)):
            ids = curve_nodes[idx]
            curve_nodes[idx] = np.where(ids >= offset + total, ids - total, ids)
        loops.append(loop)
        offset += total
    return loops, curve_nodes, corner_nodes


def _loops_valid(loops) -> bool:
    """Whether the discretized loops bound a valid, correctly oriented polygon."""
    areas = [signed_area(lp) for lp in loops]
    if areas[0] <= 0 or any(a >= 0 for a in areas[1:]):
        return False
    return bool(Polygon(loops[0], loops[1:]).is_valid)


def _chord_deviation(curve, chain_xy) -> float:
    """Largest distance from the curve's true vertices to its chain of nodes."""
    if len(chain_xy) < 2:
        return 0.0
    chain = shapely.LineString(chain_xy)
    return float(shapely.distance(shapely.points(curve.points), chain).max())
