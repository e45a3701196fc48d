"""The worst-element pass (``cadquad._worst``): the bound, the cheap path, the repairs."""

import numpy as np
import pytest
import shapely
from domains import CATALOGUE

import cadquad
from cadquad._geom2d import corner_jacobians
from cadquad._quality import unique_edges
from cadquad._worst import face_bound, improve_worst


def _grid(n=4):
    """A regular n x n grid of the unit square: points (boundary first), quads, n_fixed."""
    x = np.linspace(0.0, 1.0, n + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel()])
    idx = np.arange(len(P)).reshape(n + 1, n + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    quads = np.column_stack([a, b, idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()])
    on_bnd = (np.isclose(P, 0) | np.isclose(P, 1)).any(1)
    order = np.concatenate([np.flatnonzero(on_bnd), np.flatnonzero(~on_bnd)])
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return P[order], inv[quads], int(on_bnd.sum())


def test_face_bound_is_the_sharpest_corner_capped_at_ninety_degrees():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    assert face_bound([square]) == pytest.approx(0.6)
    wedge = np.array([[0, 0], [1, 0], [np.cos(0.5), np.sin(0.5)]], dtype=float)  # 0.5 rad tip
    assert face_bound([wedge]) == pytest.approx(0.9 * np.sin(0.5))
    # a hole's corners are reflex on the domain's side: they do not lower the bound
    hole = 0.25 + 0.5 * square[::-1]
    assert face_bound([3 * square, hole]) == pytest.approx(0.6)


def test_a_mesh_at_the_bound_is_returned_as_it_is():
    P, Q, nb = _grid()
    h = np.full(len(P), 0.25)
    out = improve_worst(P, Q, h, nb, 0.6)
    assert out[0] is P and out[1] is Q and out[2] is h


def test_min_max_smoothing_lifts_a_squeezed_quad_and_keeps_the_boundary():
    P, Q, nb = _grid()
    P = P.copy()
    k = nb + int(np.argmin(np.linalg.norm(P[nb:] - [0.25, 0.25], axis=1)))
    P[k] = [0.08, 0.1]  # an interior node pushed into the corner quad
    before = corner_jacobians(P, Q).min()
    assert before < 0.6
    P2, Q2, _ = improve_worst(P, Q, np.full(len(P), 0.25), nb, 0.6)
    assert np.array_equal(Q2, Q)
    assert np.array_equal(P2[:nb], P[:nb])
    assert corner_jacobians(P2, Q2).min() >= 0.6


@pytest.mark.parametrize(
    "name", ["l_bracket_coarse", "coastline_coarse", "rail_coarse", "rect_hole_coarse"]
)
def test_catalogue_faces_under_the_bound_reach_it(name):
    """Measured before the pass: 0.456, 0.394, 0.428 and 0.263 against a bound of 0.6.

    ``rect_hole_coarse`` needs the angle swaps (0.552 without them).
    """
    d = CATALOGUE[name]
    # without the anneal too: its candidates' range polish lifts rail_coarse to 0.628 alone
    off = cadquad.mesh(d.geometry, size=d.size, worst_pass=False, anneal=False)
    on = cadquad.mesh(d.geometry, size=d.size)
    assert cadquad.quality(off).sj_min < 0.6 - 1e-3
    q = cadquad.quality(on)
    assert q.sj_min >= 0.6 - 1e-3 and q.inverted == 0
    # boundary nodes are where they were: the repairs move free nodes only
    assert np.array_equal(_boundary_xy(on), _boundary_xy(off))


def _boundary_xy(mesh):
    edges, counts = unique_edges(mesh.quads)
    ids = np.unique(edges[counts == 1])
    xy = np.round(mesh.points[ids, :2], 12)
    return xy[np.lexsort(xy.T)]


def test_graded_strip_reaches_the_bound_and_is_not_less_regular():
    """The README's 1 x 0.3 strip, h = 0.03 + 0.3 y: measured 0.392 and 40.7 % before."""
    from shapely.geometry import box

    def size(p):
        return 0.03 + 0.3 * np.asarray(p)[..., 1]

    strip = box(0, 0, 1, 0.3)
    off = cadquad.quality(cadquad.mesh(strip, size=size, worst_pass=False))
    on = cadquad.quality(cadquad.mesh(strip, size=size))
    assert off.sj_min < 0.6 <= on.sj_min
    assert on.irregular_fraction <= off.irregular_fraction


def test_the_pass_stops_at_its_work_cap_and_keeps_the_best_found(monkeypatch):
    """A face the pass cannot mend in its budget: the node moves stop at the cap."""
    import cadquad._worst as worst

    d = CATALOGUE["rect_hole_coarse"]  # 0.263 before the pass; needs ~1,200 moves to reach 0.6
    captured = {}

    def record(P, quads, h, n_fixed, bound, sj=None, compiled=False):
        captured["face"] = (P, quads, h, n_fixed, bound)
        return P, quads, h

    monkeypatch.setattr(cadquad._face, "improve_worst", record)
    cadquad.mesh(d.geometry, size=d.size)
    P, Q, h, nb, bound = captured["face"]
    moves = []
    sweep = worst._sweep_colour

    def counted(P, col, tau, work, pattern=None):
        moves.append(len(col.nodes))
        return sweep(P, col, tau, work, pattern)

    monkeypatch.setattr(worst, "_sweep_colour", counted)
    monkeypatch.setattr(worst, "_WORK_BASE", 200)
    monkeypatch.setattr(worst, "_WORK_PER_QUAD", 0.0)
    monkeypatch.setattr(worst, "_RESPLIT_RINGS", 0)  # the re-split has a budget of its own
    P2, Q2, _ = improve_worst(P, Q, h, nb, bound)
    # the last sweep may start with some budget left and overrun it by one colour
    assert 200 <= sum(moves) < 200 + max(moves)
    sj0, sj2 = corner_jacobians(P, Q).min(), corner_jacobians(P2, Q2).min()
    assert sj0 < sj2 < bound  # some gain, not the full repair of the uncapped pass
    assert np.array_equal(P2[:nb], P[:nb])


def test_a_sliver_tooth_is_the_face_s_worst_corner_and_nothing_else_is_worse():
    # occt_bm2_lever's faces 1 and 16 (issue 14): a tooth ending in a 4.7° CAD corner;
    # no quad mesh can beat the tip's own corner, and the rest of the face must not be
    # worse than it (its SJ is sin of the tip angle: the tip quad's corner)
    t = np.tan(np.radians(5.0))
    poly = shapely.Polygon([(0, 0), (10, 0), (10, 1), (4, 1), (10, 1 + 6 * t), (0, 1 + 6 * t)])
    mesh = cadquad.mesh(poly, size=0.3)
    q = cadquad.quality(mesh)
    assert q.sj_min > 0
    assert q.sj_min == pytest.approx(np.sin(np.radians(5.0)), abs=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_the_pattern_search_kernel_makes_the_reference_s_moves(seed):
    """``_kernels_nb.minmax_sweep`` against ``_sweep_colour``'s numpy on unrepaired meshes."""
    from cadquad._kernels import get_kernels
    from cadquad._smooth import color_nodes
    from cadquad._worst import _Colour, _soft_min, _stars, _sweep_colour, _Work

    kern = get_kernels()
    if kern is None:
        pytest.skip("numba is not installed")
    d = CATALOGUE[["l_bracket_coarse", "coastline_coarse", "rail_coarse", "gear_coarse"][seed]]
    mesh = cadquad.mesh(d.geometry, size=d.size, worst_pass=False)
    P, Q = np.ascontiguousarray(mesh.points[:, :2]), mesh.quads.astype(np.int64)
    ptr, qid = _stars(Q, len(P))
    free = ~np.asarray(mesh.boundary, dtype=bool)
    cols = [_Colour(c, Q, ptr, qid, P) for c in color_nodes(Q, free)]
    assert max(col.pad.sum() for col in cols) > 0  # some stars are padded
    # one soft minimum, node at its place: the same to rounding (numba's exp is libm's)
    col = cols[0]
    for i, v in enumerate(col.nodes):
        ref = _soft_min(P[col.stars[i]], col.pad[i], 0.03)
        sj = np.empty(4 * col.stars.shape[1])
        got = kern._star_soft_min(P, col.stars[i], col.pad[i], col.at[i], *P[v], 0.03, sj)
        assert got == pytest.approx(float(ref), abs=1e-14)
    # whole sweeps, colour after colour at the schedule's temperatures: the same moves
    Pr, Pk = P.copy(), P.copy()
    moved = []
    for tau in (0.2, 0.03, 0.01):
        for col in cols:
            a = _sweep_colour(Pr, col, tau, _Work())
            b = _sweep_colour(Pk, col, tau, _Work(kern=kern))
            assert a == b
            moved.append(a)
    assert any(moved)
    assert np.array_equal(Pr, Pk)


@pytest.mark.parametrize("name", ["l_bracket_coarse", "coastline_coarse", "gear_coarse"])
def test_the_min_max_smoothing_kernel_makes_the_reference_s_moves(name):
    """``_minmax_smooth`` through ``_kernels_nb.minmax_smooth`` (every sweep in one call)
    against its numpy loop: the same points and the same work spent, with a work cap that
    runs out mid-way too; and ``worst_corner`` is ``corner_jacobians(...).min()``."""
    from cadquad._geom2d import corner_jacobians
    from cadquad._kernels import get_kernels
    from cadquad._worst import _FINE, _QUICK, _minmax_smooth, _Work

    kern = get_kernels()
    if kern is None:
        pytest.skip("numba is not installed")
    d = CATALOGUE[name]
    mesh = cadquad.mesh(d.geometry, size=d.size, worst_pass=False)
    P, Q = np.ascontiguousarray(mesh.points[:, :2]), mesh.quads.astype(np.int64)
    fixed = np.asarray(mesh.boundary, dtype=bool)
    assert kern.worst_corner(P, Q) == float(corner_jacobians(P, Q).min())
    bad = np.argsort(corner_jacobians(P, Q).min(1))[:6]
    moved = 0
    for bound, cap, schedules, pattern in [
        (0.99, np.inf, None, None),  # out of reach: every schedule runs
        (0.99, 150.0, None, None),  # the cap runs out
        (0.99, np.inf, _QUICK, _FINE),
        (float(corner_jacobians(P, Q).min()) + 0.01, np.inf, None, None),  # stops at the bound
    ]:
        wr, wk = _Work(cap), _Work(cap, kern)
        Pr = _minmax_smooth(P, Q, fixed, bad, bound, wr, schedules, pattern)
        Pk = _minmax_smooth(P, Q, fixed, bad, bound, wk, schedules, pattern)
        np.testing.assert_array_equal(Pr, Pk)
        assert wr.left == wk.left
        moved += bool((Pr != P).any())
    assert moved >= 3


def test_the_pipeline_s_pass_gives_the_same_mesh_with_and_without_the_kernel(monkeypatch):
    """``rect_hole_coarse`` (under its bound before the pass): compiled and numpy alike."""
    from cadquad._kernels import get_kernels

    kern = get_kernels()
    if kern is None:
        pytest.skip("numba is not installed")
    calls = []
    smooth = kern.minmax_smooth  # the sweeps of _minmax_smooth, minmax_sweep per colour

    def counted(*args):
        calls.append(len(args[1]))
        return smooth(*args)

    monkeypatch.setattr(kern, "minmax_smooth", counted)
    d = CATALOGUE["rect_hole_coarse"]
    fast = cadquad.mesh(d.geometry, size=d.size, compiled=True)
    assert calls  # the pass ran, through the kernel
    ref = cadquad.mesh(d.geometry, size=d.size, compiled=False)
    assert np.array_equal(fast.quads, ref.quads)
    assert np.array_equal(fast.points, ref.points)


# Faces of real parts under their bound before the pass, as the pass received them
# (benchmarks/worst.py --real; coordinates rounded to 0.001): boundary nodes first.
# as_ANC101 face 30: an inverted U, 14 boundary nodes, two interior nodes; its top right
# 90° corner held by two quads (SJ 0.466)
_U_P = np.array(
    [
        [-9.483, 0.0],
        [-0.0, 0.0],
        [-0.0, 10.0],
        [-7.839, 10.0],
        [-15.679, 10.0],
        [-23.518, 10.0],
        [-31.357, 10.0],
        [-39.197, 10.0],
        [-39.197, 4.326],
        [-39.197, 0.0],
        [-28.297, 0.0],
        [-28.297, 5.0],
        [-18.89, 5.0],
        [-9.483, 5.0],
        [-10.685, 7.315],
        [-15.38, 7.428],
    ]
)
_U_Q = np.array(
    [
        [15, 12, 13, 14],
        [14, 3, 4, 15],
        [12, 15, 4, 5],
        [5, 6, 11, 12],
        [2, 3, 14, 13],
        [13, 0, 1, 2],
        [11, 6, 7, 8],
        [8, 9, 10, 11],
    ]
)
# occt_bm2_lever face 41: a 12-gon (a circle of 12 chords), 7 quads and two interior nodes
_DISK_P = np.array(
    [
        [231.0, 235.055],
        [229.499, 240.548],
        [225.452, 244.554],
        [219.945, 246.0],
        [214.452, 244.499],
        [210.446, 240.452],
        [209.0, 234.945],
        [210.501, 229.452],
        [214.548, 225.446],
        [220.055, 224.0],
        [225.548, 225.501],
        [229.554, 229.548],
        [219.222, 237.551],
        [217.338, 231.38],
    ]
)
_DISK_Q = np.array(
    [
        [11, 0, 1, 2],
        [12, 13, 10, 11],
        [2, 3, 12, 11],
        [6, 7, 8, 13],
        [13, 12, 5, 6],
        [8, 9, 10, 13],
        [12, 3, 4, 5],
    ]
)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize(
    "face, nb", [((_U_P, _U_Q), 14), ((_DISK_P, _DISK_Q), 12)], ids=["u_shape", "disk"]
)
def test_an_angle_swap_through_a_folded_pair_reaches_the_bound(face, nb, compiled):
    """The swap that mends these faces folds its two quads until min-max smoothing unfolds them.

    (Candidates whose new quads start inverted were skipped: both faces stayed at
    0.466 and 0.538.)
    """
    P, Q = face
    assert corner_jacobians(P, Q).min() < 0.6
    P2, Q2, _ = improve_worst(P, Q, np.ones(len(P)), nb, 0.6, compiled=compiled)
    assert corner_jacobians(P2, Q2).min() >= 0.6
    assert np.array_equal(P2[:nb], P[:nb])
    assert (np.bincount(Q2.ravel(), minlength=len(P2)) > 0).all()  # no node left out


def test_the_last_finer_pattern_search_takes_a_stalled_face_over_its_bound(monkeypatch):
    """The pattern search's step floor and gain stop short of a bound; a finer one does not."""
    import cadquad._worst as worst

    P, Q, nb = _grid()
    P = P.copy()
    k = nb + int(np.argmin(np.linalg.norm(P[nb:] - [0.25, 0.25], axis=1)))
    P[k] = [0.08, 0.1]  # the squeezed grid above, held to a bound near its optimum
    monkeypatch.setattr(worst, "_RESPLIT_RINGS", 0)  # (a re-split would mend it too)
    fine = improve_worst(P, Q, np.full(len(P), 0.25), nb, 0.999)
    monkeypatch.setattr(worst, "_FINE", (worst._HALVINGS, worst._GAIN))  # no finer search
    plain = improve_worst(P, Q, np.full(len(P), 0.25), nb, 0.999)
    assert np.array_equal(fine[1], Q) and np.array_equal(plain[1], Q)
    assert np.array_equal(fine[0][:nb], P[:nb])
    assert corner_jacobians(plain[0], Q).min() < 0.999 <= corner_jacobians(fine[0], Q).min()


# b3d_M6_screw face 6: a sliver triangle at the thread's run-out (corners of 120°, 15° and
# 45°, a straight node on one side), pillowed by the pipeline: the 15° corner in two quads
_SLIVER_P = np.array(
    [[-0.3508, -0.0625], [-0.2033, -0.1475], [-0.2771, -0.0738], [-0.3508, 0.0],
     [-0.3332, -0.0641], [-0.274, -0.0977], [-0.2943, -0.0692], [-0.3331, -0.0352]]
)  # fmt: skip
_SLIVER_Q = np.array([[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 6, 7]])
# as_nist_ctc_01 face 67: six boundary nodes, its 57.5° corner in two quads
_HEXAGON_P = np.array(
    [[7.854, 0.0], [7.854, 15.0], [-0.8014, 24.3423], [-7.854, 35.0], [-7.854, 22.5],
     [-7.854, 10.0], [-1.0513, 16.715]]
)  # fmt: skip
_HEXAGON_Q = np.array([[0, 1, 2, 6], [4, 5, 0, 6], [2, 3, 4, 6]])


@pytest.mark.parametrize(
    "P, Q, nb, sharp",
    [(_SLIVER_P, _SLIVER_Q, 4, 1), (_HEXAGON_P, _HEXAGON_Q, 6, 0)],
    ids=["sliver", "hexagon"],
)
def test_a_sharp_corner_split_in_two_quads_gets_one(P, Q, nb, sharp):
    """Halves of a 15° or 57.5° corner are under the bound; the doublet split mends it.

    (Before it: the sliver stayed at 0.131 against its bound 0.233, the hexagon at
    0.481 against 0.497.)
    """
    bound = face_bound([P[:nb]])
    assert corner_jacobians(P, Q).min() < bound
    P2, Q2, h2 = improve_worst(P, Q, np.ones(len(P)), nb, bound)
    assert corner_jacobians(P2, Q2).min() >= bound
    assert np.array_equal(P2[:nb], P[:nb])
    assert np.count_nonzero((Q2 == sharp).any(1)) == 1
    assert len(h2) == len(P2)
    # a conforming mesh: each interior edge in two quads, each boundary edge in one
    e = np.sort(np.concatenate([Q2[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    _, uses = np.unique(e, axis=0, return_counts=True)
    assert set(uses.tolist()) == {1, 2} and np.count_nonzero(uses == 1) == nb


# as_nist_ctc_01 face 131: a strip 16.2 x 2 with 6 segments on one long side, 4 on the other
_STRIP_P = np.array(
    [[0.0, 2.0], [0.0, 0.0], [2.7281, 0.0], [5.4857, 0.0], [8.2335, 0.0], [10.9739, 0.0],
     [13.7054, 0.0], [16.2064, 0.0], [16.2064, 2.0], [12.304, 2.0], [8.2055, 2.0],
     [4.1021, 2.0], [8.9795, 1.064], [10.8798, 1.0297]]
)  # fmt: skip
_STRIP_Q = np.array(
    [[10, 11, 2, 3], [3, 4, 12, 10], [11, 0, 1, 2], [13, 9, 10, 12], [12, 4, 5, 13],
     [9, 13, 5, 6], [6, 7, 8, 9]]
)  # fmt: skip


def test_a_region_around_the_worst_quad_is_re_split_by_the_face_pipeline(monkeypatch):
    """The strip stalls at 0.592 under swaps and smoothing; its middle re-split does not."""
    import cadquad._worst as worst

    P, Q, nb = _STRIP_P, _STRIP_Q, 12
    P2, Q2, h2 = improve_worst(P, Q, np.ones(len(P)), nb, 0.6)
    assert corner_jacobians(P2, Q2).min() >= 0.6
    assert np.array_equal(P2[:nb], P[:nb]) and len(h2) == len(P2)
    assert (np.bincount(Q2.ravel(), minlength=len(P2)) > 0).all()  # no node left out
    e = np.sort(np.concatenate([Q2[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    _, uses = np.unique(e, axis=0, return_counts=True)
    assert set(uses.tolist()) == {1, 2} and np.count_nonzero(uses == 1) == nb
    monkeypatch.setattr(worst, "_RESPLIT_RINGS", 0)  # no region re-split
    P3, Q3, _ = improve_worst(P, Q, np.ones(len(P)), nb, 0.6)
    assert corner_jacobians(P3, Q3).min() < 0.6


def test_a_region_s_loop_is_its_boundary_or_none():
    from cadquad._worst import _region_loop

    P, Q, nb = _grid(3)
    loop = _region_loop(Q, np.arange(len(Q)))
    assert loop is not None and set(loop.tolist()) == set(range(nb))
    assert len(_region_loop(Q, np.array([0]))) == 4
    ring = np.flatnonzero(~(np.abs(P[Q].mean(1) - 0.5) < 0.2).all(1))  # all but the middle
    assert _region_loop(Q, ring) is None  # an annulus: two loops
