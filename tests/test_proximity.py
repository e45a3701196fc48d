"""Size caps where a face's loops come closer than h (``cadquad._proximity``, issue 14)."""

import numpy as np
import pytest

import cadquad
from cadquad._proximity import proximity_caps


def _ring(r, cx, n=256):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(t), r * np.sin(t), 0 * t])


def test_caps_only_where_another_loop_is_within_reach():
    big, small = _ring(10.0, 0.0), _ring(1.0, 11.5)  # gap 0.5 at x = 10..10.5
    pts, vals = proximity_caps([big, small], [np.ones(256), np.ones(256)])
    to_big = np.linalg.norm(pts[:, None] - big[None], axis=2).min(1)
    to_small = np.linalg.norm(pts[:, None] - small[None], axis=2).min(1)
    on_big, on_small = to_big < 1e-9, to_small < 1e-9
    # both loops are capped at the gap, each sample within h = 1 of the other loop
    assert on_big.any() and on_small.any()
    assert (to_small[on_big] < 1.0).all() and (to_big[on_small] < 1.0).all()
    assert ((vals >= 0.25) & (vals <= 0.5)).all()
    # a lone loop, or loops far apart, get no cap
    assert not len(proximity_caps([big], [np.ones(256)])[0])
    assert not len(proximity_caps([big, _ring(1.0, 30.0)], [np.ones(256)] * 2)[0])


def test_a_small_bore_beside_a_large_one_gets_the_nodes_its_gap_needs(monkeypatch):
    # as_ANC101's face 49 in small: a bore of radius h beside a large bore, 0.1 h apart;
    # with the edges' nodes each from its own length the gap is bridged by slivers
    cq = pytest.importorskip("cadquery")
    from cadquad import _edgenodes

    plate = cq.Workplane("XY").box(60, 60, 4).faces(">Z").workplane().hole(40)
    plate = plate.center(25.5, 0).hole(10)
    with_caps = cadquad.quality(cadquad.mesh(plate, size=5.0)).sj_min
    monkeypatch.setattr(_edgenodes, "proximity_caps", lambda loops, sizes: (np.zeros((0, 3)), []))
    without = cadquad.quality(cadquad.mesh(plate, size=5.0)).sj_min
    assert with_caps >= 0.5
    assert with_caps > without + 0.1


def _nearest_other_all_pairs(points, loop_of, reach):
    """The all-pairs reference of ``_nearest_other`` (what it was before the grid)."""
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    d[loop_of[:, None] == loop_of[None, :]] = np.inf
    return d.min(1)


@pytest.mark.parametrize("seed", range(6))
def test_the_grid_gives_the_caps_of_all_pairs(seed, monkeypatch):
    """Random wiggly loops, some within reach of another, graded h: the same caps, bit for bit."""
    import cadquad._proximity as prox

    rng = np.random.default_rng(seed)
    loops, sizes = [], []
    for _ in range(rng.integers(2, 6)):
        n = int(rng.integers(20, 300))
        t = np.sort(rng.random(n)) * 2 * np.pi
        r = rng.uniform(0.5, 4.0) * (1 + 0.2 * np.sin(rng.integers(1, 7) * t))
        c = rng.uniform(-3, 3, 3) * [1, 1, 0.2]
        loops.append(c + np.column_stack([r * np.cos(t), r * np.sin(t), 0.3 * np.sin(2 * t)]))
        sizes.append(rng.uniform(0.1, 1.5) * (1 + 0.5 * rng.random(n)))
    grid = proximity_caps(loops, sizes)
    monkeypatch.setattr(prox, "_nearest_other", _nearest_other_all_pairs)
    brute = proximity_caps(loops, sizes)
    assert len(brute[0]) > 0  # the loops do come near: there is something to compare
    assert np.array_equal(grid[0], brute[0]) and np.array_equal(grid[1], brute[1])
