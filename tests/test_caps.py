"""The cells of a point set's reach (``_features._PointSet.distance_within``): same caps, faster."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import cadquad._features as features
import cadquad._kernels as kernels_mod
from cadquad._features import ThinFeatureCap, _nearest_brute, _PointSet, point_caps
from cadquad._kernels import get_kernels


def _cloud(seed=1):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, 50.0, 3000)
    line = np.column_stack([t, 3.0 * np.sin(t / 5.0)])
    strip = rng.uniform(0.0, 50.0, (2000, 2)) * [1.0, 0.02] + [0.0, 20.0]
    pts = np.vstack([line, strip])
    return pts, rng.uniform(0.1, 1.5, len(pts))


def _queries(n=200):
    g = np.meshgrid(np.linspace(-5.0, 55.0, n), np.linspace(-10.0, 30.0, n))
    return np.column_stack([a.ravel() for a in g])


@pytest.mark.parametrize("numba", [False, True])
def test_distance_within_is_exact_inside_the_reach(monkeypatch, numba):
    if numba and get_kernels() is None:
        pytest.skip("numba is not installed")
    if not numba:
        monkeypatch.setattr(kernels_mod, "_KERNELS", None)
        monkeypatch.setattr(features, "_CELL_PAIRS_PER_QUERY", 10**9)  # never the R-tree
    pts, _ = _cloud()
    ps = _PointSet(pts)
    q = _queries(120)
    for reach in (0.7, 2.5, 6.0):  # a wider reach rebuilds the cells
        d = ps.distance_within(q, reach)
        exact = _nearest_brute(q, pts)
        inside = exact < reach
        assert inside.any() and (~inside).any()
        # the very numbers of the brute force (the caps must not move a node)
        assert np.array_equal(d[inside], exact[inside])
        assert (d[~inside] >= reach).all()
    assert ps._cells[0] >= 6.0


@pytest.mark.parametrize("numba", [False, True])
def test_capped_field_is_unchanged_by_the_cells(monkeypatch, numba):
    if numba and get_kernels() is None:
        pytest.skip("numba is not installed")
    if not numba:
        monkeypatch.setattr(kernels_mod, "_KERNELS", None)
    pts, caps = _cloud(2)
    h = 3.0
    field = ThinFeatureCap(lambda x: np.full(len(x), h), point_caps(pts, caps, h))
    q = _queries(150)
    fast = field(q)
    monkeypatch.setattr(features, "_CULL_QUERIES", 10**12)  # the R-tree for every level
    slow = field(q)
    assert (fast < h).mean() > 0.2 and (fast == h).any()
    assert np.array_equal(fast, slow)


def test_too_many_pairs_fall_back_to_the_rtree(monkeypatch):
    monkeypatch.setattr(kernels_mod, "_KERNELS", None)
    monkeypatch.setattr(features, "_CELL_PAIRS_PER_QUERY", 0)
    monkeypatch.setattr(features, "_BRUTE_PAIRS", 0)
    pts, caps = _cloud(3)
    ps = _PointSet(pts)
    assert ps.distance_within(_queries(40), 5.0) is None
    field = ThinFeatureCap(lambda x: np.full(len(x), 3.0), point_caps(pts, caps, 3.0))
    q = _queries(60)
    out = field(q)
    assert np.array_equal(np.minimum(out, 3.0), out) and (out < 3.0).any()


def test_point_set_pickles_without_its_cells():
    pts, _ = _cloud(4)
    ps = _PointSet(pts)
    ps.distance_within(_queries(30), 1.0)
    back = pickle.loads(pickle.dumps(ps))
    assert getattr(back, "_cells", None) is None
    q = _queries(30)
    assert np.array_equal(back.distance_within(q, 1.0), ps.distance_within(q, 1.0))


def test_model_caps_bins_and_bound_keep_every_value():
    from cadquad._modelcaps import ModelCaps

    rng = np.random.default_rng(5)
    h = 2.0
    t = rng.uniform(0.0, 40.0, 3000)
    pts = np.column_stack([t, 2.0 * np.sin(t / 4.0), 0.3 * np.cos(t)])  # caps along a curve
    caps = h * 2.0 ** -rng.uniform(1.0, 5.0, len(pts))
    field = ModelCaps(h, pts, caps, h_max=h)
    g = np.meshgrid(np.linspace(-3, 43, 90), np.linspace(-6, 6, 30), [-0.5, 0.0, 1.0])
    q = np.column_stack([a.ravel() for a in g])
    fast = field(q)
    # every point against every cap, about the same centre (the same arithmetic)
    keep = np.flatnonzero(field._reaching(q.min(0), q.max(0)))
    P, C = field.points[keep], field.caps[keep]
    centre = P.mean(0)
    ref = np.full(len(q), h)
    field._capped(ref, q, slice(None), P - centre, C, ((P - centre) ** 2).sum(1), centre)
    assert (fast < h).mean() > 0.2 and (fast == h).any()
    assert np.array_equal(fast, ref)


class _Sloped:
    """A base size falling along x (picklable)."""

    def __init__(self, h):
        self.h = h

    def __call__(self, x):
        return self.h - 0.01 * x[:, 0]


def test_levels_in_one_compiled_pass_keep_every_value(monkeypatch):
    # a face's model caps (every level a point set) are evaluated by one call of
    # _features_nb.capped_levels; the level-by-level loop is its reference, to the bit,
    # whatever the cells' width (a wider query rebuilds them, a narrower one reuses them)
    if get_kernels() is None:
        pytest.skip("numba is not installed")
    pts, caps = _cloud(6)
    rng = np.random.default_rng(7)
    q = _queries(120)
    for h in (3.0, 0.9, 0.2):  # at 0.2 most levels cap nothing (their cap is above h)
        field = ThinFeatureCap(_Sloped(h), point_caps(pts, caps, 3.0))
        assert field.points_only
        for n in (len(q), 1, 17, 500):
            qq = q if n == len(q) else q[rng.integers(0, len(q), n)]
            fast = field(qq)
            assert field._pack is not None
            with monkeypatch.context() as m:
                m.setattr(features, "_levels_kernel", lambda: None)
                slow = field(qq)
            assert np.array_equal(fast, slow)
        capped = field(q) < h - 0.01 * q[:, 0]
        assert capped.any() and not capped.all()
    back = pickle.loads(pickle.dumps(field))
    assert back._pack is None and np.array_equal(back(q), field(q))
