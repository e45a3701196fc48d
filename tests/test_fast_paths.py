"""The fast paths: mapped four-sided faces, the size lattice, fewer variants, kernel loading."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest
from shapely.geometry import Point, Polygon, box

import cadquad
import cadquad._face as face_mod
import cadquad._kernels as kernels_mod
from cadquad._face import FaceOptions, mesh_face_loops
from cadquad._geom2d import corner_jacobians
from cadquad._linesize import SizeLattice, line_nodes
from cadquad._mapped import four_corners, mapped_mesh, try_mapped
from cadquad._sizes import as_size_function


def _rect_loop(nx, ny, w=2.0, hgt=1.0):
    bottom = np.column_stack([np.linspace(0, w, nx + 1)[:-1], np.zeros(nx)])
    right = np.column_stack([np.full(ny, w), np.linspace(0, hgt, ny + 1)[:-1]])
    top = np.column_stack([np.linspace(w, 0, nx + 1)[:-1], np.full(nx, hgt)])
    left = np.column_stack([np.zeros(ny), np.linspace(hgt, 0, ny + 1)[:-1]])
    return np.vstack([bottom, right, top, left])


def _valence(quads, n):
    return np.bincount(quads.ravel(), minlength=n)


def test_rectangle_is_mapped_to_a_regular_grid():
    X = _rect_loop(8, 5)
    P, Q = try_mapped(X)
    assert len(Q) == 8 * 5
    np.testing.assert_array_equal(P[: len(X)], X)  # boundary first, unmoved
    assert corner_jacobians(P, Q).min() > 0.999
    val = _valence(Q, len(P))
    assert (val[len(X) :] == 4).all()  # every interior node regular


def test_mapped_mesh_is_graded_like_its_sides():
    # a trapezoid whose bottom is graded: the grid lines follow the grading
    t = np.linspace(0, 1, 9) ** 1.5
    bottom = np.column_stack([2 * t[:-1], np.zeros(8)])
    right = np.column_stack([2 - 0.5 * np.linspace(0, 1, 5)[:-1], np.linspace(0, 1, 5)[:-1]])
    top = np.column_stack([1.5 - 1.2 * t[:-1], np.ones(8)])
    left = np.column_stack([0.3 - 0.3 * np.linspace(0, 1, 5)[:-1], 1 - np.linspace(0, 1, 5)[:-1]])
    X = np.vstack([bottom, right, top, left])
    c = four_corners(X)
    np.testing.assert_array_equal(c, [0, 8, 12, 20])
    P, Q = mapped_mesh(X, c)
    assert corner_jacobians(P, Q).min() > 0.3
    # the first interior column sits near the first bottom node, not at 1/8 of the width
    assert P[len(X), 0] < 0.25


def test_unequal_opposite_sides_are_not_mapped():
    X = _rect_loop(8, 5)
    X = np.delete(X, [3, 4], axis=0)  # bottom now has 6 segments, top 8
    assert four_corners(X) is None


def test_l_shape_is_submapped_to_a_regular_grid():
    L = Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)])
    m = cadquad.mesh(L, size=0.25)
    assert len(m.quads) == 64 - 16  # the 8 x 8 cells minus the cut-out 4 x 4
    q = cadquad.quality(m)
    assert q.sj_min > 0.999 and q.irregular_fraction == 0.0
    loop = m.points[:32, :2]
    assert four_corners(loop) is None  # not four-sided: submapped, not TFI


def test_submapping_needs_a_closing_index_walk():
    # an L whose arms disagree in segment counts cannot close in index space
    from cadquad._mapped import submap_mesh

    X = np.array(
        [[0, 0], [1, 0], [2, 0], [2, 1], [1.5, 1], [1, 1], [1, 2], [0, 2], [0, 1]], dtype=float
    )
    assert submap_mesh(X) is None
    X2 = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2], [0, 1]], dtype=float)
    P, Q = submap_mesh(X2)
    assert len(Q) == 3 and corner_jacobians(P, Q).min() > 0.999


def test_graded_rectilinear_face_is_submapped_smoothly():
    # a T-shaped face with a graded size: interior nodes by the Laplace solve
    T = Polygon([(0, 0), (3, 0), (3, 1), (2, 1), (2, 2), (1, 2), (1, 1), (0, 1)])
    m = cadquad.mesh(T, size=lambda p: 0.08 + 0.1 * p[:, 0])
    q = cadquad.quality(m)
    assert q.sj_min > 0.3 and q.inverted == 0


def test_hexagon_is_not_submapped():
    from cadquad._mapped import submap_mesh

    t = np.linspace(0, 2 * np.pi, 7)[:-1]
    X = np.column_stack([np.cos(t), np.sin(t)])
    assert submap_mesh(X) is None  # 120° corners are no multiple of 90°


def test_four_sided_face_falls_back_when_tfi_is_poor():
    # a square whose top nodes bunch at its right end: TFI slants every column
    bottom = np.column_stack([np.linspace(0, 4, 9)[:-1], np.zeros(8)])
    right = np.column_stack([np.full(2, 4.0), np.linspace(0, 1, 3)[:-1]])
    top = np.column_stack([4 - 0.05 * np.arange(8), np.ones(8)])
    left = np.column_stack([np.zeros(2), np.linspace(1, 0, 3)[:-1]])
    X = np.vstack([bottom, right, top, left])
    c = four_corners(X)
    assert c is not None
    P, Q = mapped_mesh(X, c)
    assert corner_jacobians(P, Q).min() < 0.4  # TFI is poor here ...
    assert try_mapped(X) is None  # ... so the face goes to the general pipeline
    P, Q, _ = mesh_face_loops([X], as_size_function(0.5))
    assert corner_jacobians(P, Q).min() > 0


def test_mapped_off_runs_the_general_pipeline():
    g = box(0, 0, 2, 1)
    a = cadquad.mesh(g, size=0.1)
    b = cadquad.mesh(g, size=0.1, mapped=False)
    assert len(a.quads) == 200
    assert cadquad.quality(a).irregular_fraction == 0.0
    assert cadquad.quality(b).sj_min > 0.5


@pytest.fixture
def pipeline_calls(monkeypatch):
    """A list that gets one entry per run of the face pipeline (one eq. (1) variant)."""
    calls = []
    real = face_mod._pipeline

    def counting(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(face_mod, "_pipeline", counting)
    return calls


def test_variants_run_only_when_the_first_mesh_is_poor(pipeline_calls):
    calls = pipeline_calls
    good = Point(0, 0).buffer(1.0, quad_segs=16)  # a disc meshes well at once
    cadquad.mesh(good, size=0.3)
    assert len(calls) == 1
    calls.clear()
    cadquad.mesh(good, size=0.3, retry_quality=1.01, retry_margin=np.inf)  # every variant
    assert len(calls) == 4


def test_no_variants_for_a_face_already_as_good_as_its_corners_allow(pipeline_calls):
    calls = pipeline_calls
    # a plate with a hole: its 90° corners bound a mesh at 0.6, and its first mesh is
    # better than that by more than the margin; below 0.75 it would retry before
    plate = box(0, 0, 2, 1).difference(Point(0.7, 0.5).buffer(0.2))
    m = cadquad.mesh(plate, size=0.07)
    assert 0.7 <= m.quality().sj_min < 0.75
    assert len(calls) == 1
    calls.clear()
    cadquad.mesh(plate, size=0.07, retry_margin=np.inf)
    assert len(calls) == 4


@pytest.mark.parametrize("seed", range(5))
def test_line_nodes_kernel_matches_reference(seed):
    kernels = pytest.importorskip("cadquad._kernels_nb")
    rng = np.random.default_rng(seed)
    sf = as_size_function(lambda p: 0.02 + 0.1 * p[:, 0] ** 2 + 0.05 * p[:, 1])
    xy = rng.random((40, 2))
    lat = SizeLattice.build(sf, xy, sf(xy), 1.0)
    for _ in range(20):
        p, q = rng.random(2), rng.random(2)
        hp, hq = sf(np.array([p, q]))
        par, nmin = int(rng.integers(2)), int(rng.integers(1, 4))
        a = line_nodes(lat, p, q, hp, hq, par, nmin)
        b = kernels.line_nodes(lat.G, lat.x0, lat.y0, lat.inv_d, *p, *q, hp, hq, par, nmin)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_lattice_is_exact_for_a_linear_size_and_nodes_follow_it():
    sf = as_size_function(lambda p: 0.05 + 0.2 * p[:, 0])
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    lat = SizeLattice.build(sf, xy, sf(xy), 1.0)
    pts = np.random.default_rng(1).random((100, 2))
    np.testing.assert_allclose(lat.at(pts), sf(pts), rtol=1e-12)
    p, q = np.array([0.0, 0.5]), np.array([1.0, 0.5])
    nodes, h = line_nodes(lat, p, q, 0.05, 0.25, 0, 1)
    gaps = np.diff(np.concatenate([[0.0], nodes[:, 0], [1.0]]))
    assert (np.diff(gaps) > 0).all()  # graded: each side longer than the last
    np.testing.assert_allclose(h, sf(nodes), rtol=1e-9)


def test_a_field_undefined_outside_the_face_keeps_exact_line_sizes():
    def inside_only(p):
        r = np.hypot(p[:, 0] - 0.5, p[:, 1] - 0.5)
        return np.where(r <= 0.6, 0.05 + 0.1 * r, -1.0)  # invalid at the box corners

    sf = as_size_function(inside_only)
    disc = Point(0.5, 0.5).buffer(0.5, quad_segs=32)
    xy = np.asarray(disc.exterior.coords)[:-1]
    assert SizeLattice.build(sf, xy, sf(xy), 0.78) is None
    m = cadquad.mesh(disc, size=inside_only)
    assert cadquad.quality(m).sj_min > 0.3


def test_callable_size_meshes_like_the_same_constant():
    g = box(0, 0, 1, 0.5).difference(Point(0.3, 0.25).buffer(0.1))
    a = cadquad.mesh(g, size=0.05)
    b = cadquad.mesh(g, size=lambda p: np.full(len(p), 0.05))
    assert abs(len(a.quads) - len(b.quads)) <= 0.02 * len(a.quads)
    assert cadquad.quality(b).sj_min > 0.5


class _FakeProcess:
    def __init__(self):
        self.done = False
        self.pid = os.getpid()

    def poll(self):
        return 0 if self.done else None


def test_cold_cache_compiles_in_the_background(monkeypatch, caplog, tmp_path):
    pytest.importorskip("numba")
    monkeypatch.setattr(kernels_mod, "_KERNELS", None)
    monkeypatch.setattr(kernels_mod, "_TRIED", False)
    monkeypatch.setattr(kernels_mod, "_WARMUP", None)
    monkeypatch.setattr(kernels_mod, "_WORK", 0)
    monkeypatch.delenv("CADQUAD_NO_NUMBA", raising=False)
    monkeypatch.delenv("CADQUAD_WARMUP", raising=False)
    monkeypatch.setattr(kernels_mod, "cache_is_warm", lambda: False)
    lock = tmp_path / "warmup.lock"
    monkeypatch.setattr(kernels_mod, "_lock_path", lambda: str(lock))
    started = []

    def fake_popen(cmd, **kw):
        started.append(cmd)
        return proc

    proc = _FakeProcess()
    monkeypatch.setattr(kernels_mod.subprocess, "Popen", fake_popen)
    with caplog.at_level(logging.WARNING, logger="cadquad"):
        assert kernels_mod.auto_kernels(100) is None  # too little work to load numba
        assert kernels_mod.auto_kernels(500) is None  # cold: compiling elsewhere
        assert kernels_mod.auto_kernels(500) is None  # still compiling
    assert len(started) == 1 and started[0][-1] == "cadquad._warmup"
    told = [r.getMessage() for r in caplog.records if "background" in r.getMessage()]
    assert len(told) == 1 and "about a minute" in told[0]  # what happens, and how long
    assert lock.read_text() == str(os.getpid())  # a second run would wait for this one
    monkeypatch.setattr(kernels_mod, "_WARMUP", None)
    kernels_mod._start_warmup()  # ... as this one does: no second compile
    assert len(started) == 1 and kernels_mod._WARMUP.poll() is None
    monkeypatch.setattr(kernels_mod, "_WARMUP", proc)
    proc.done = True
    assert kernels_mod.auto_kernels(10) is not None  # done: the cached kernels load


def test_warmup_yields_the_cpu_and_frees_its_lock(monkeypatch, tmp_path):
    from cadquad import _warmup

    lock = tmp_path / "warmup.lock"
    lock.write_text("1")
    niced, ran = [], []
    monkeypatch.setattr(_warmup.os, "nice", lambda n: niced.append(n))
    monkeypatch.setattr(_warmup, "warm_up", lambda: ran.append(niced[:]))
    monkeypatch.setattr(kernels_mod, "_lock_path", lambda: str(lock))
    _warmup.main()
    assert ran == [[_warmup.NICE]] and _warmup.NICE > 0  # lowered before compiling
    assert not lock.exists()


def test_meshing_while_compiling_gives_the_reference_mesh(monkeypatch):
    monkeypatch.setattr(kernels_mod, "auto_kernels", lambda work: None)
    g = box(0, 0, 1, 1).difference(Point(0.5, 0.5).buffer(0.2))
    a = cadquad.mesh(g, size=0.05)
    b = cadquad.mesh(g, size=0.05, compiled=False)
    np.testing.assert_array_equal(a.quads, b.quads)
    np.testing.assert_array_equal(a.points, b.points)


def test_face_options_accept_the_new_fields():
    opt = FaceOptions(mapped=False, retry_quality=0.5)
    assert not opt.mapped and opt.retry_quality == 0.5


@pytest.mark.parametrize("compiled", [False, True])
def test_a_strip_finer_than_h_on_one_side_terminates(compiled):
    """A face whose top is 10x finer than h: cuts that leave a strip as large as
    the loop went on forever (a hang); after a few, only shrinking cuts count."""
    if compiled:
        pytest.importorskip("numba")
    bottom = np.column_stack([np.linspace(0, 4, 9)[:-1], np.zeros(8)])
    right = np.column_stack([np.full(2, 4.0), np.linspace(0, 1, 3)[:-1]])
    top = np.column_stack([4 - 0.05 * np.arange(8), np.ones(8)])
    left = np.column_stack([np.zeros(2), np.linspace(1, 0, 3)[:-1]])
    X = np.vstack([bottom, right, top, left])
    opt = FaceOptions(compiled=compiled, mapped=False)
    P, Q, _ = mesh_face_loops([X], as_size_function(0.5), options=opt)
    assert 0 < len(Q) < 200
    assert corner_jacobians(P, Q).min() > 0


def test_a_field_finer_inside_than_on_the_boundary_is_not_mapped():
    # the sides of a square are coarse, the size asks for fine quads at its centre:
    # a mapped grid would ignore that, so the general pipeline grades the interior
    def size(p):
        return 0.03 + 0.4 * np.hypot(p[:, 0] - 0.5, p[:, 1] - 0.5)

    m = cadquad.mesh(box(0, 0, 1, 1), size=size)
    P, Q = m.points, m.quads
    mid = 0.5 * (P[Q[:, 0]] + P[Q[:, 2]])
    centre = np.hypot(mid[:, 0] - 0.5, mid[:, 1] - 0.5) < 0.1
    edge = np.hypot(*(P[Q[:, 1]] - P[Q[:, 0]])[:, :2].T)
    assert edge[centre].mean() < 0.5 * edge[~centre].mean()


@pytest.mark.parametrize("seed", range(6))
def test_incremental_hole_joins_equal_scoring_every_hole_every_round(seed, monkeypatch):
    """merge_holes keeps each hole's bridge between joins: the same loop as re-scoring all."""
    from shapely.ops import unary_union

    import cadquad._split as split_mod

    rng = np.random.default_rng(seed)
    if seed == 0:  # a perforated plate: ties everywhere, bridges end at bridge nodes
        centres = np.array([(x, y) for x in (0.2, 0.5, 0.8) for y in (0.2, 0.5, 0.8)])
        radii = np.full(9, 0.08)
    else:
        centres, radii = rng.uniform(0.12, 0.88, (9, 2)), rng.uniform(0.02, 0.06, 9)
    holes = unary_union([Point(*c).buffer(r, quad_segs=3) for c, r in zip(centres, radii)])
    plate = box(0, 0, 1, 1).difference(holes)
    seen = {}
    real = split_mod._Splitter.merge_holes

    def record(self, loops):
        merged = real(self, loops)
        seen.setdefault(split_mod._REFRESH_EVERY_ROUND, []).append(merged.copy())
        return merged

    monkeypatch.setattr(split_mod._Splitter, "merge_holes", record)
    a = cadquad.mesh(plate, 0.03, retry_margin=0.0)
    monkeypatch.setattr(split_mod, "_REFRESH_EVERY_ROUND", True)
    b = cadquad.mesh(plate, 0.03, retry_margin=0.0)
    assert len(seen[False]) == len(seen[True]) >= 1
    for x, y in zip(seen[False], seen[True]):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.quads, b.quads)
    assert len(plate.interiors) >= 4


def test_a_variant_with_another_s_split_reuses_its_mesh(monkeypatch):
    """Variants whose split is the same to the bit (the weights of eq. (1) often change no
    line on a small face) are made up and smoothed once; the mesh is the one made without
    the reuse."""
    from domains import CATALOGUE

    calls = {"pipeline": 0, "after": 0}
    pipeline, after = face_mod._pipeline, face_mod._after_split

    def counted_pipeline(*args, **kw):
        calls["pipeline"] += 1
        return pipeline(*args, **kw)

    def counted_after(*args, **kw):
        calls["after"] += 1
        return after(*args, **kw)

    def no_reuse(loops, nb, size, opt, compiled, lattices=None, made=None):
        return pipeline(loops, nb, size, opt, compiled, lattices)

    for name in ["rect_hole_coarse", "rail_coarse"]:
        d = CATALOGUE[name]
        monkeypatch.setattr(face_mod, "_pipeline", counted_pipeline)
        monkeypatch.setattr(face_mod, "_after_split", counted_after)
        fast = cadquad.mesh(d.geometry, size=d.size)
        monkeypatch.setattr(face_mod, "_pipeline", no_reuse)
        monkeypatch.setattr(face_mod, "_after_split", after)
        ref = cadquad.mesh(d.geometry, size=d.size)
        assert np.array_equal(fast.quads, ref.quads) and np.array_equal(fast.points, ref.points)
    assert calls["after"] < calls["pipeline"], calls  # some variant was not made again
