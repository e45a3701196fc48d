"""The fast size-field paths give what their plain references give.

The references are the straightforward versions (every cell against every
vertex; every query point against every prescribed point; an R-tree of
triangles): slow, obviously correct, kept here to test the fast ones against.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from domains import CATALOGUE
from shapely.geometry import Point, box

import cadquad
from cadquad._estimate import estimate_elements
from cadquad._geometry import parse_geometry
from cadquad._sizes import as_size_function


def _estimate_reference(poly, size, budget=60_000):
    """The element estimate as first written: every cell against every vertex."""
    x0, y0, x1, y1 = poly.bounds
    verts = np.concatenate([np.asarray(r.coords)[:-1] for r in (poly.exterior, *poly.interiors)])
    hv = size(verts)
    s = max(x1 - x0, y1 - y0) / 48.0
    gx, gy = np.meshgrid(x0 + s * (np.arange(48) + 0.5), y0 + s * (np.arange(48) + 0.5))
    centres = np.column_stack([gx.ravel(), gy.ravel()])
    used, est = len(verts), 0.0
    for depth in range(11):
        inside = shapely.contains_xy(poly, centres[:, 0], centres[:, 1])
        near = np.abs(centres[:, None, :] - verts[None, :, :]).max(-1) <= 0.5 * (1 + 1e-9) * s
        centres = centres[inside | near.any(1)]
        if not len(centres):
            break
        h = size(centres)
        used += len(centres)
        near = np.abs(centres[:, None, :] - verts[None, :, :]).max(-1) <= 0.5 * (1 + 1e-9) * s
        hmin = np.minimum(h, np.where(near, hv[None, :], np.inf).min(1))
        refine = hmin < 0.5 * s
        if depth == 10 or used + 4 * refine.sum() > budget:
            refine[:] = False
        keep = ~refine
        inside = shapely.contains_xy(poly, centres[keep, 0], centres[keep, 1])
        est += float(np.sum(inside * s * s / h[keep] ** 2))
        if not refine.any():
            break
        c, q = centres[refine], s / 4
        centres = np.concatenate([c + [-q, -q], c + [q, -q], c + [-q, q], c + [q, q]])
        s = s / 2
    return est


FIELDS = {
    "flat": lambda p: np.full(len(p), 0.05),
    "graded": lambda p: 0.01 + 0.2 * np.abs(p[:, 1]),
    "point": lambda p: 0.002 + 0.3 * np.hypot(p[:, 0] - 0.3, p[:, 1] - 0.2),
}


@pytest.mark.parametrize("field", sorted(FIELDS))
@pytest.mark.parametrize("name", ["plate_two_holes_coarse", "gear_coarse", "dock_coarse"])
def test_estimate_matches_the_all_pairs_reference(name, field):
    poly = parse_geometry(CATALOGUE[name].geometry)[0]
    sf = as_size_function(FIELDS[field])
    assert estimate_elements([poly], sf) == _estimate_reference(poly, sf)


def test_estimate_finds_a_size_tiny_at_one_vertex_only():
    # h = 1e-4 within 1e-3 of the corner (1, 1), 0.1 elsewhere: only the cell that
    # holds that vertex sees the tiny size, and refining it finds the extra quads
    poly = box(0, 0, 1, 1)
    sf = as_size_function(lambda p: np.where(np.hypot(p[:, 0] - 1, p[:, 1] - 1) < 1e-3, 1e-4, 0.1))
    est = estimate_elements([poly], sf)
    assert est == _estimate_reference(poly, sf)
    tiny = 0.25 * np.pi * 1e-3**2 / 1e-4**2  # the quarter disc at the corner, about 79 quads
    assert 100 + 0.5 * tiny < est < 100 + 1.5 * tiny


def _background_reference(bg, q):
    """The background field through an R-tree of shapely triangles (the first version)."""
    tris = shapely.polygons(bg.points[bg.triangles])
    out = np.full(len(q), np.nan)
    qi, ti = shapely.STRtree(tris).query(shapely.points(q), predicate="intersects")
    p, v = bg.points[bg.triangles[ti]], bg.sizes[bg.triangles[ti]]
    d1, d2, r = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], q[qi] - p[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    l1 = np.clip((r[:, 0] * d2[:, 1] - r[:, 1] * d2[:, 0]) / det, 0, 1)
    l2 = np.clip((d1[:, 0] * r[:, 1] - d1[:, 1] * r[:, 0]) / det, 0, 1 - l1)
    out[qi] = v[:, 0] * (1 - l1 - l2) + v[:, 1] * l1 + v[:, 2] * l2
    miss = np.flatnonzero(np.isnan(out))
    d = np.hypot(*(q[miss, None, :] - bg.points[None, :, :]).transpose(2, 0, 1))
    out[miss] = bg.sizes[d.argmin(1)]
    return out


def test_background_buckets_match_the_rtree_reference():
    rng = np.random.default_rng(3)
    # a graded, unstructured background: a quad mesh of a plate with a hole, split
    m = cadquad.mesh(box(0, 0, 2, 1).difference(Point(0.6, 0.5).buffer(0.3)), size=0.07)
    sizes = 0.01 + rng.random(len(m.points))
    bg = cadquad.BackgroundMesh.from_mesh(m, sizes)
    q = np.concatenate(
        [
            rng.uniform([-0.3, -0.3], [2.3, 1.3], (4000, 2)),  # inside, in the hole, outside
            np.asarray(m.points)[:, :2],  # at the nodes: on every shared side
            0.5
            * (np.asarray(m.points)[m.quads[:, 0], :2] + np.asarray(m.points)[m.quads[:, 2], :2]),
        ]
    )
    np.testing.assert_allclose(bg(q), _background_reference(bg, q), rtol=1e-12, atol=0)


def _shepard_reference(pts, vals, q):
    """Shepard's value as written: every query against every prescribed point."""
    d2 = ((q[:, None, :] - pts[None, :, :]) ** 2).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):  # at a prescribed point: set below
        w = 1.0 / d2
        ref = (w @ vals) / w.sum(1)
    at = d2.min(1) == 0
    ref[at] = vals[d2[at].argmin(1)]  # at a prescribed point: its own value
    return ref


def test_boundary_sizes_blocks_match_the_all_pairs_formula():
    rng = np.random.default_rng(5)
    pts = rng.random((300, 2))
    vals = 0.01 + rng.random(300)
    bs = cadquad.BoundarySizes(pts, vals)
    q = np.concatenate([rng.uniform(-0.5, 1.5, (7000, 2)), pts[:50]])
    exact = bs._exact(np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1]), None)
    np.testing.assert_allclose(exact, _shepard_reference(pts, vals, q), rtol=1e-12, atol=0)


def _exact(bs, q):
    """Shepard's exact value (the blocks, tested against the all-pairs formula above)."""
    return bs._exact(np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1]), None)


def _plate_points(n=None):
    """The benchmark plate's 1,444 vertices, or its outline resampled at about ``n`` points."""
    g = CATALOGUE["plate_two_holes"].geometry
    if n is not None:
        g = shapely.segmentize(g, g.length / n)
    return g, np.concatenate([np.asarray(r.coords)[:-1] for r in (g.exterior, *g.interiors)])


@pytest.mark.parametrize("n", [None, 5000])
@pytest.mark.parametrize("field", ["random", "graded"])
def test_boundary_sizes_many_points_stay_close_to_exact_shepard(n, field):
    """Beyond EXACT_MAX points the multilevel sums (``_shepard``) replace the exact ones.

    Sizes spanning a factor of 10, at random per point (the worst case: the
    error scales with the spread of the sizes next to the value) or graded
    across the plate; queries at random in its box, on its outline and near
    the prescribed points.
    """
    from cadquad._shepard import EXACT_MAX

    rng = np.random.default_rng(7)
    g, pts = _plate_points(n)
    assert len(pts) > EXACT_MAX
    if field == "random":
        vals = 0.004 + 0.036 * rng.random(len(pts))
    else:
        vals = 0.004 + 0.036 * (pts[:, 0] / 2.0) ** 2
    x0, y0, x1, y1 = g.bounds
    q = np.concatenate(
        [
            rng.uniform([x0, y0], [x1, y1], (8000, 2)),
            pts[rng.integers(0, len(pts), 2000)] + rng.normal(0, 1e-3, (2000, 2)),
            pts[:20],
        ]
    )
    bs = cadquad.BoundarySizes(pts, vals)
    got, ref = bs(q), _exact(bs, q)
    rel = np.abs(got / ref - 1)
    assert rel.max() < 3e-3, rel.max()
    assert np.quantile(rel, 0.99) < 1e-3
    np.testing.assert_array_equal(got[-20:], vals[:20])  # a prescribed point keeps its size
    assert got.min() >= vals.min() and got.max() <= vals.max()  # Shepard's range
    # a constant field stays exactly constant (every weight sum gives the same mean)
    flat = cadquad.BoundarySizes(pts, np.full(len(pts), 0.0088))
    assert (flat(q) == 0.0088).all()


def test_boundary_sizes_many_points_are_continuous():
    """No step where a query crosses a lattice cell or a near radius (inside the box)."""
    rng = np.random.default_rng(8)
    g, pts = _plate_points()
    vals = 0.004 + 0.036 * rng.random(len(pts))
    t = np.linspace(0.0, 1.0, 50_001)
    # a line through the plate, across both holes and close to the outline
    q = np.column_stack([0.01 + 1.98 * t, 0.02 + 0.96 * t])
    bs = cadquad.BoundarySizes(pts, vals)
    got, ref = bs(q), _exact(bs, q)
    assert bs._levels is not None and bs._levels.inside(q[:, 0], q[:, 1]).all()
    # the steps between neighbours are those of the exact field, up to its error
    jump = np.abs(np.diff(got)) - np.abs(np.diff(ref))
    assert jump.max() < 1e-3 * vals.max() * 0.1, jump.max()


def test_boundary_sizes_outside_the_lattices_are_exact():
    rng = np.random.default_rng(9)
    _, pts = _plate_points()
    vals = 0.004 + 0.036 * rng.random(len(pts))
    bs = cadquad.BoundarySizes(pts, vals)
    q = np.concatenate([rng.uniform(-3, 5, (3000, 2)), rng.uniform(0, 1, (10, 2))])
    out = ~bs._multilevel(None).inside(q[:, 0], q[:, 1])
    assert out.sum() > 2000
    np.testing.assert_array_equal(bs(q)[out], _exact(bs, q[out]))


def test_boundary_sizes_many_points_mesh_as_the_exact_field(monkeypatch):
    """The benchmark plate graded by sizes at its 1,444 vertices: the same mesh, nearly."""
    import cadquad._sizes as sizes

    g, pts = _plate_points()
    vals = 0.012 + 0.03 * (pts[:, 0] / 2.0) ** 2
    approx = cadquad.mesh(g, size=cadquad.BoundarySizes(pts, vals))
    monkeypatch.setattr(sizes, "EXACT_MAX", 10**9)  # every prescribed point, every time
    exact = cadquad.mesh(g, size=cadquad.BoundarySizes(pts, vals))
    qa, qe = approx.quality(), exact.quality()
    assert abs(approx.n_quads - exact.n_quads) <= 0.01 * exact.n_quads
    assert qa.sj_min >= qe.sj_min - 0.05
    assert qa.irregular_fraction <= qe.irregular_fraction + 0.01
    assert abs(qa.size_in_range - qe.size_in_range) <= 0.02


def test_boundary_sizes_without_points_is_refused():
    with pytest.raises(cadquad.CadquadError, match="at least one point"):
        cadquad.BoundarySizes(np.zeros((0, 2)), [])


def test_boundary_sizes_many_points_pickle_with_their_lattices():
    """A worker process gets the field as it is (built or not) and gives the same sizes."""
    import pickle

    rng = np.random.default_rng(10)
    _, pts = _plate_points()
    bs = cadquad.BoundarySizes(pts, 0.004 + 0.036 * rng.random(len(pts)))
    q = rng.uniform([0, 0], [2, 1], (500, 2))
    fresh = pickle.loads(pickle.dumps(bs))  # not built yet: builds on its first call
    built = bs(q)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(bs))(q), built)
    np.testing.assert_array_equal(fresh(q), built)
