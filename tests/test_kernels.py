"""The compiled kernels give the same mesh as the numpy reference, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import strategies
from domains import CATALOGUE
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cadquad import CadquadError
from cadquad._geometry import discretize_domain, parse_geometry
from cadquad._glide import glide_cleanup
from cadquad._kernels import get_kernels
from cadquad._lookahead import lookahead_cleanup
from cadquad._makeup import make_up
from cadquad._sizes import as_size_function
from cadquad._smooth import smooth_points
from cadquad._split import FLAT_ANGLE_GUARD, split_loops

pytestmark = pytest.mark.skipif(get_kernels() is None, reason="numba is not installed")

NAMES = [
    "plate_two_holes_coarse",
    "gear_coarse",
    "coastline_coarse",
    "dock_coarse",
    "rotated_squares_graded_coarse",
    "l_bracket_coarse",
    "rail_coarse",
]


def _loops(name):
    d = CATALOGUE[name]
    sf = as_size_function(d.size)
    poly = parse_geometry(d.geometry)[0]
    return discretize_domain(poly, sf, np.deg2rad(30)).loops, sf


@pytest.mark.parametrize("name", NAMES)
def test_split_kernel_matches_reference(name):
    loops, sf = _loops(name)
    P0, Q0, h0 = split_loops(loops, sf, compiled=False)
    P1, Q1, h1 = split_loops(loops, sf, compiled=True)
    np.testing.assert_array_equal(Q0, Q1)
    np.testing.assert_array_equal(P0, P1)


@pytest.mark.parametrize("name", NAMES)
def test_smooth_kernel_matches_reference(name):
    loops, sf = _loops(name)
    P, Q, h = split_loops(loops, sf)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[: sum(len(lp) for lp in loops)] = True
    P, Q, h, fixed = make_up(P, Q, h, fixed)
    a = smooth_points(P, Q, fixed, h, size=sf, compiled=False)
    b = smooth_points(P, Q, fixed, h, size=sf, compiled=True)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", NAMES + ["rail", "gear"])
def test_glide_kernel_matches_reference(name):
    """The numba glide makes the same swaps as the reference, and some swaps at all."""
    loops, sf = _loops(name)
    P, Q, h = split_loops(loops, sf)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[: sum(len(lp) for lp in loops)] = True
    P, Q, h, fixed = make_up(P, Q, h, fixed, glide=False)
    a = glide_cleanup(P, Q, fixed, compiled=False)
    b = glide_cleanup(P, Q, fixed, compiled=True)
    np.testing.assert_array_equal(a, b)
    if name in ("rail", "gear"):
        assert (a != Q).any()  # the graded faces do glide


def _grid_with_a_node_at_the_barrier():
    """A 4x4 grid of unit quads whose centre node sits 1e-6 from a flat corner.

    The centre node 12 is put just off the diagonal 7-11 of its lower-left
    quad [6, 7, 12, 11], whose corner at 12 is then a hair below 180°.
    """
    xs = np.arange(5.0)
    P = np.array([(x, y) for y in xs for x in xs])
    Q = np.array([[j * 5 + i, j * 5 + i + 1, (j + 1) * 5 + i + 1, (j + 1) * 5 + i]
                  for j in range(4) for i in range(4)])  # fmt: skip
    fixed = np.zeros(len(P), dtype=bool)
    fixed[[k for k in range(25) if k % 5 in (0, 4) or k // 5 in (0, 4)]] = True
    P[12] = [1.5 + 1e-6, 1.5 + 1e-6]
    return P, Q, fixed


@pytest.mark.parametrize("compiled", [False, True])
def test_smoothing_moves_a_node_off_the_barrier(compiled):
    P, Q, fixed = _grid_with_a_node_at_the_barrier()
    h = np.ones(len(P))
    out = smooth_points(P, Q, fixed, h, size=as_size_function(1.0), compiled=compiled)
    assert np.hypot(*(out[12] - [2.0, 2.0])) < 0.1  # it went back to the centre


def test_barrier_push_matches_between_kernel_and_reference():
    P, Q, fixed = _grid_with_a_node_at_the_barrier()
    h = np.ones(len(P))
    sf = as_size_function(1.0)
    a = smooth_points(P, Q, fixed, h, size=sf, compiled=False)
    b = smooth_points(P, Q, fixed, h, size=sf, compiled=True)
    np.testing.assert_array_equal(a, b)


def test_swap_kernel_matches_reference():
    """The numba swap pass makes the same swaps as the reference (and swaps on most domains)."""
    from cadquad._swap import swap_edges

    swapped = 0
    for name in NAMES:
        loops, sf = _loops(name)
        P, Q, h = split_loops(loops, sf)
        fixed = np.zeros(len(P), dtype=bool)
        fixed[: sum(len(lp) for lp in loops)] = True
        a = swap_edges(P, Q, fixed, compiled=False)
        b = swap_edges(P, Q, fixed, compiled=True)
        np.testing.assert_array_equal(a, b, err_msg=name)
        swapped += bool((a != Q).any())
    assert swapped >= 4


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    case=st.one_of(strategies.star_cases(), strategies.channel_cases(), strategies.sliver_cases())
)
def test_split_recursion_kernel_matches_reference_on_random_domains(case):
    """``split_run`` (the whole recursion, with its returns to the reference for
    ring closures) gives the reference's nodes and quads on random faces."""
    sf = as_size_function(case.size)
    for poly in parse_geometry(case.geometry):
        try:
            loops = discretize_domain(poly, sf, np.deg2rad(30)).loops
        except CadquadError:
            continue  # a boundary the discretization rejects: not the kernel's business
        P0, Q0, _ = split_loops(loops, sf, compiled=False)
        P1, Q1, _ = split_loops(loops, sf, compiled=True)
        np.testing.assert_array_equal(Q0, Q1)
        np.testing.assert_array_equal(P0, P1)


def _made_up_without_lookahead(loops, sf):
    P, Q, h = split_loops(loops, sf)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[: sum(len(lp) for lp in loops)] = True
    P, Q, h, fixed = make_up(P, Q, h, fixed, lookahead=False, glide=False)
    return P, Q, fixed


def _lookahead_both(P, Q, fixed):
    """The reference's and the kernel's look-ahead, checked equal; whether it changed the mesh."""
    Pa, Qa = lookahead_cleanup(P, Q, fixed, compiled=False)
    Pb, Qb = lookahead_cleanup(P, Q, fixed, compiled=True)
    np.testing.assert_array_equal(Qa, Qb)
    np.testing.assert_array_equal(Pa, Pb)
    return Qa.shape != Q.shape or bool((Qa != Q).any())


def test_lookahead_kernel_matches_reference():
    """The numba look-ahead gives the reference's nodes and quads, and makes moves on most faces."""
    names = NAMES + ["rail", "gear"]
    moved = []
    for name in names:
        loops, sf = _loops(name)
        if _lookahead_both(*_made_up_without_lookahead(loops, sf)):
            moved.append(name)
    # on the others the swaps and eliminations of make-up leave it nothing
    assert len(moved) > len(names) / 2, moved
    assert {"rail", "gear", "rail_coarse", "coastline_coarse"} <= set(moved), moved


def test_lookahead_kernel_matches_reference_with_collapses():
    """On the raw split (no make-up: 3-3 diagonals left) the look-ahead collapses quads,
    moving nodes to midpoints; the kernel does the same collapses, to the bit."""
    collapsed = []
    for name in NAMES + ["rail", "gear"]:
        loops, sf = _loops(name)
        P, Q, h = split_loops(loops, sf)
        fixed = np.zeros(len(P), dtype=bool)
        fixed[: sum(len(lp) for lp in loops)] = True
        _lookahead_both(P, Q, fixed)
        Pa, Qa = lookahead_cleanup(P, Q, fixed, compiled=False)
        if len(Qa) < len(Q):
            assert (Pa != P).any()  # a collapse moved a node to the midpoint
            collapsed.append(name)
    assert {"gear_coarse", "dock_coarse", "gear"} <= set(collapsed), collapsed


def test_lookahead_kernel_falls_back_when_a_node_outgrows_its_slots(monkeypatch):
    """With no spare incidence slots the kernel reports overflow and the reference is used."""
    import cadquad._lookahead as la
    from cadquad._swap import ideal_valence

    loops, sf = _loops("rail_coarse")
    P, Q, fixed = _made_up_without_lookahead(loops, sf)
    ideal = ideal_valence(P, Q, fixed)
    patch = la._patch(Q, fixed, ideal)
    args = (get_kernels(), P, Q, fixed, 8, FLAT_ANGLE_GUARD, ideal, patch)
    assert la._lookahead_kernel(*args) is not None
    assert la._lookahead_kernel(*args, extra=0) is None  # a swap there outgrows the slots
    Pa, Qa = lookahead_cleanup(P, Q, fixed, compiled=False)
    monkeypatch.setattr(la, "_EXTRA", 0)
    Pb, Qb = lookahead_cleanup(P, Q, fixed, compiled=True)  # through the fallback
    np.testing.assert_array_equal(Qa, Qb)
    np.testing.assert_array_equal(Pa, Pb)


_LOOKAHEAD_MOVES = []


# derandomized: the same 25 faces every run, so the count of faces the
# look-ahead changed (the next test) is reproducible
@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    case=st.one_of(strategies.star_cases(), strategies.channel_cases(), strategies.sliver_cases())
)
def test_lookahead_kernel_matches_reference_on_random_domains(case):
    """The numba look-ahead gives the reference's nodes and quads on random faces,
    made up (swaps) and raw (swaps and collapses)."""
    sf = as_size_function(case.size)
    for poly in parse_geometry(case.geometry):
        try:
            loops = discretize_domain(poly, sf, np.deg2rad(30)).loops
        except CadquadError:
            continue
        _LOOKAHEAD_MOVES.append(_lookahead_both(*_made_up_without_lookahead(loops, sf)))
        P, Q, _ = split_loops(loops, sf)  # the raw split: collapses too
        fixed = np.zeros(len(P), dtype=bool)
        fixed[: sum(len(lp) for lp in loops)] = True
        _lookahead_both(P, Q, fixed)


def test_lookahead_kernel_moved_on_most_random_domains():
    """The random faces above gave the look-ahead work to do (else they would test little)."""
    print(f"look-ahead changed {sum(_LOOKAHEAD_MOVES)} of {len(_LOOKAHEAD_MOVES)} random faces")
    if len(_LOOKAHEAD_MOVES) < 10:
        pytest.skip("the random-domain test did not run first")
    assert sum(_LOOKAHEAD_MOVES) >= len(_LOOKAHEAD_MOVES) / 3, _LOOKAHEAD_MOVES


@pytest.mark.parametrize("delta", [0.0, 0.05])
def test_smoothing_derivatives_are_those_of_the_energy(delta):
    """The Newton step's exact gradient and Hessian agree with central differences."""
    from cadquad._smooth import _local_newton

    rng = np.random.default_rng(7)
    # rows: a node x and the next, opposite, previous nodes of a convex quad around it
    x = rng.uniform(-0.1, 0.1, (20, 2))
    pn = np.array([1.0, 0.0]) + rng.uniform(-0.1, 0.1, (20, 2))
    po = np.array([1.0, 1.0]) + rng.uniform(-0.1, 0.1, (20, 2))
    pp = np.array([0.0, 1.0]) + rng.uniform(-0.1, 0.1, (20, 2))
    h2 = rng.uniform(0.5, 2.0, 20)
    (e, gx, gy, hxx, hxy, hyy), _ = _local_newton(x, pn, po, pp, h2, 0.5, delta)

    def energy(X):
        return _local_newton(X, pn, po, pp, h2, 0.5, delta)[0][0]

    st = 1e-5
    ex, ey = np.array([st, 0.0]), np.array([0.0, st])
    np.testing.assert_allclose(gx, (energy(x + ex) - energy(x - ex)) / (2 * st), rtol=1e-6)
    np.testing.assert_allclose(gy, (energy(x + ey) - energy(x - ey)) / (2 * st), rtol=1e-6)
    gxp = _local_newton(x + ey, pn, po, pp, h2, 0.5, delta)[0][1]
    gxm = _local_newton(x - ey, pn, po, pp, h2, 0.5, delta)[0][1]
    np.testing.assert_allclose(hxy, (gxp - gxm) / (2 * st), rtol=1e-5, atol=1e-8)
    for g, hh, e_ in ((1, hxx, ex), (2, hyy, ey)):
        gp = _local_newton(x + e_, pn, po, pp, h2, 0.5, delta)[0][g]
        gm = _local_newton(x - e_, pn, po, pp, h2, 0.5, delta)[0][g]
        np.testing.assert_allclose(hh, (gp - gm) / (2 * st), rtol=1e-5)
    assert (hxx > 0).all() and (hxx * hyy - hxy**2 > 0).all()  # convex near a good quad


def test_segments_blocked_kernel_matches_reference():
    from cadquad._split import _segments_blocked

    kernels = pytest.importorskip("cadquad._kernels_nb")
    rng = np.random.default_rng(11)
    pts = rng.uniform(0, 1, (60, 2))
    pts[50:] = pts[:10] * 0.5 + pts[10:20] * 0.5  # points on other segments: touching cases
    ids = np.arange(60)
    ea, eb = rng.integers(0, 60, 80), rng.integers(0, 60, 80)
    pid = rng.integers(0, 60, 300)
    qid = (pid + rng.integers(1, 60, 300)) % 60  # no zero-length candidate
    args = (pts[pid], pts[qid], pid, qid, pts[ea], pts[eb], ids[ea], ids[eb])
    a = _segments_blocked(*args)
    b = kernels.segments_blocked(*args)
    np.testing.assert_array_equal(a, b)
    assert a.any() and not a.all()


def _field_both_ways(monkeypatch, field, q):
    import cadquad._sizes as sizes

    monkeypatch.setattr(sizes, "_loaded_kernels", lambda: None)
    ref = field(q)
    monkeypatch.setattr(sizes, "_loaded_kernels", get_kernels)
    return ref, field(q)


def test_boundary_sizes_kernel_matches_reference(monkeypatch):
    import cadquad

    rng = np.random.default_rng(11)
    pts = rng.random((97, 2))
    bs = cadquad.BoundarySizes(pts, 0.01 + rng.random(97))
    q = np.concatenate([rng.uniform(-0.5, 1.5, (3000, 2)), pts[:20], pts[:3]])
    ref, fast = _field_both_ways(monkeypatch, bs, q)
    np.testing.assert_array_equal(ref, fast)


@pytest.mark.parametrize("n", [400, 3000])
def test_boundary_sizes_multilevel_kernels_match_reference(n):
    """The lattices of ``_shepard`` and the values at queries, bit for bit, both ways."""
    from cadquad import _shepard, _shepard_nb

    rng = np.random.default_rng(13)
    t = rng.random(n) * 2 * np.pi  # points on two circles and a few scattered: dense and sparse
    pts = np.column_stack([np.cos(t), np.sin(t)]) * np.where(np.arange(n) % 2, 0.3, 1.0)[:, None]
    pts[: n // 10] = rng.uniform(-1, 1, (n // 10, 2))
    vals = 0.01 + rng.random(n)
    ref = _shepard.ShepardLevels(pts, vals, None)
    fast = _shepard.ShepardLevels(pts, vals, _shepard_nb)
    assert len(ref.lattices) > 2
    for a, b in zip(ref.lattices, fast.lattices):
        np.testing.assert_array_equal(a, b)
    q = np.concatenate([rng.uniform(-1.1, 1.1, (5000, 2)), pts[:30], pts[:30] + 1e-13])
    q = q[ref.inside(q[:, 0], q[:, 1])]
    qx, qy = np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])
    np.testing.assert_array_equal(ref(qx, qy, None), ref(qx, qy, _shepard_nb))


def test_background_mesh_kernel_matches_reference(monkeypatch):
    import cadquad

    rng = np.random.default_rng(12)
    m = cadquad.mesh(CATALOGUE["plate_two_holes_coarse"].geometry, size=0.08)
    bg = cadquad.BackgroundMesh.from_mesh(m, 0.01 + rng.random(len(m.points)))
    P = np.asarray(m.points)[:, :2]
    q = np.concatenate([rng.uniform(-0.5, 2.5, (4000, 2)), P, P[m.quads].mean(1)])
    ref, fast = _field_both_ways(monkeypatch, bg, q)
    np.testing.assert_array_equal(ref, fast)


def _pre_anneal(monkeypatch, geometry, size):
    """The arguments ``_face._annealed`` passes to ``count_anneal`` (its first run) on a face."""
    import cadquad
    import cadquad._face as face

    calls = []

    def spy(P, Q, fixed, cheap, steps, seed, **kw):
        calls.append((P.copy(), Q.copy(), fixed.copy(), cheap.copy(), steps))
        return Q  # as if the run found nothing: the face goes on unannealed

    monkeypatch.setattr(face, "count_anneal", spy)
    cadquad.mesh(geometry, size=size, compiled=True)  # the kernels' mesh is the reference's
    monkeypatch.undo()
    assert calls, "the face was not annealed"
    return calls[0]


def _random_graded_face(seed):
    """A made-up mesh of a random graded box with a hole, its boundary fixed, some of it cheap."""
    from shapely.geometry import Point, box

    import cadquad

    rng = np.random.default_rng(seed)
    w, hgt = 1.0, rng.uniform(0.3, 0.6)
    geom = box(0, 0, w, hgt).difference(
        Point(rng.uniform(0.3, 0.7), hgt / 2).buffer(rng.uniform(0.05, 0.1))
    )
    h0, rate = rng.uniform(0.025, 0.04), rng.uniform(0.15, 0.3)
    m = cadquad.mesh(geom, size=lambda p: h0 + rate * np.asarray(p)[:, 1], anneal=False)
    P, Q = np.asarray(m.points)[:, :2], m.quads
    val = np.bincount(Q.ravel(), minlength=len(P))
    e = np.sort(np.concatenate([Q[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[edges[counts == 1].ravel()] = True
    cheap = fixed & (val == 2) & (rng.random(len(P)) < 0.5)
    return P, Q, fixed, cheap, 20000


@pytest.mark.parametrize("case", ["strip_03", "strip_04", "random_0", "random_1"])
def test_count_anneal_kernel_matches_reference(case, monkeypatch):
    """Same swaps taken, same best quads: the strips' pre-anneal meshes and random graded faces."""
    from shapely.geometry import box

    from cadquad._lookahead import count_anneal

    if case.startswith("strip"):
        height, h0, rate = {"strip_03": (0.3, 0.03, 0.3), "strip_04": (0.4, 0.04, 0.2)}[case]
        size = lambda p: h0 + rate * np.asarray(p)[:, 1]  # noqa: E731
        P, Q, fixed, cheap, steps = _pre_anneal(monkeypatch, box(0, 0, 1, height), size)
    else:
        P, Q, fixed, cheap, steps = _random_graded_face(int(case[-1]))
    changed = 0
    for seed in range(3):
        for t0 in (0.3, 1.0):
            ref = count_anneal(P, Q, fixed, cheap, steps, seed, t0=t0)
            fast = count_anneal(P, Q, fixed, cheap, steps, seed, t0=t0, kernels=get_kernels())
            np.testing.assert_array_equal(ref, fast)
            changed += not np.array_equal(ref, Q)
    assert changed >= 3  # most runs found a cheaper mesh: the loop was exercised


def test_py_hypot_is_pythons():
    """The kernel's corner guard takes Python's ``math.hypot`` to the bit (C's differs)."""
    import math
    import sys

    from cadquad._kernels_nb import _py_hypot

    rng = np.random.default_rng(3)
    n = 20000
    a = np.concatenate([rng.normal(size=n), np.round(rng.random(n) * 100) / 100, [0.3, 0.0]])
    b = np.concatenate([rng.normal(size=n) * rng.random(n), np.round(rng.random(n) * 100) / 100])
    b = np.concatenate([b, [0.72, 0.0]])  # hypot(0.3, 0.72): a tie, 0.78 in Python
    v312 = sys.version_info >= (3, 12)
    got = [_py_hypot(x, y, v312) for x, y in zip(a.tolist(), b.tolist())]
    assert got == [math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist())]


def test_anneal_dispatch_uses_the_kernel(monkeypatch):
    """With numba, ``mesh(compiled=True)`` anneals through ``_kernels_nb.count_anneal``."""
    from shapely.geometry import box

    import cadquad
    import cadquad._kernels_nb as knb

    calls = []
    kernel = knb.count_anneal

    def counted(*args):
        calls.append(args[1].shape)
        return kernel(*args)

    monkeypatch.setattr(knb, "count_anneal", counted)
    size = lambda p: 0.04 + 0.2 * np.asarray(p)[:, 1]  # noqa: E731
    m = cadquad.mesh(box(0, 0, 1, 0.4), size=size, compiled=True)
    seeds, rounds = cadquad._face.ANNEAL_SEEDS, cadquad._face.ANNEAL_ROUNDS
    assert calls and len(calls) % seeds == 0 and len(calls) <= seeds * rounds  # every run
    monkeypatch.undo()
    ref = cadquad.mesh(box(0, 0, 1, 0.4), size=size, compiled=False)
    np.testing.assert_array_equal(m.quads, ref.quads)
    np.testing.assert_array_equal(m.points, ref.points)


def test_boundary_trade_kernel_matches_reference():
    """``boundary_trade(compiled=True)`` (the look-ahead kernel with the trade's costs)
    gives the reference's nodes and quads on graded faces, and trades on some of them."""
    from shapely.geometry import box

    from cadquad._lookahead import boundary_trade

    faces = [(box(0, 0, 1, 0.3), lambda p: 0.03 + 0.3 * np.asarray(p)[:, 1])]
    faces += [(box(0, 0, 1, 0.4), lambda p: 0.04 + 0.2 * np.asarray(p)[:, 1])]
    faces += [
        (CATALOGUE[n].geometry, CATALOGUE[n].size)
        for n in ("rail_coarse", "l_bracket", "rotated_squares_graded_coarse")
    ]
    traded = 0
    for geom, size in faces:
        sf = as_size_function(size)
        for poly in parse_geometry(geom):
            loops = discretize_domain(poly, sf, np.deg2rad(30)).loops
            P, Q, h = split_loops(loops, sf)
            fixed = np.zeros(len(P), dtype=bool)
            fixed[: sum(len(lp) for lp in loops)] = True
            P, Q, h, fixed = make_up(P, Q, h, fixed)
            Pa, Qa = boundary_trade(P, Q, fixed, h, compiled=False)
            Pb, Qb = boundary_trade(P, Q, fixed, h, compiled=True)
            np.testing.assert_array_equal(Qa, Qb)
            np.testing.assert_array_equal(Pa, Pb)
            traded += Qa.shape != Q.shape or bool((Qa != Q).any())
    assert traded >= 2, traded  # the strips at least


def test_colouring_kernel_gives_the_reference_s_colours():
    """``color_nodes`` through ``color_rounds``: the same colours, in the same order,
    on random quads (nodes in no quad left out) and on a mesh."""
    from cadquad._smooth import color_nodes

    kern = get_kernels()
    rng = np.random.default_rng(3)
    cases = []
    for _ in range(200):
        n = int(rng.integers(4, 200))
        Q = rng.integers(0, n, size=(int(rng.integers(1, 150)), 4))
        used = np.zeros(n, dtype=bool)
        used[Q.ravel()] = True
        cases.append((Q, used & (rng.random(n) < 0.7)))
    loops, sf = _loops("gear_coarse")
    P, Q, _ = split_loops(loops, sf)
    free = np.ones(len(P), dtype=bool)
    free[: sum(len(lp) for lp in loops)] = False
    cases.append((Q, free))
    for Q, free in cases:
        a, b = color_nodes(Q, free), color_nodes(Q, free, kern)
        assert len(a) == len(b)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    assert len(color_nodes(*cases[-1])) >= 3


def _beam_starts(monkeypatch, geometry, size):
    """The arguments ``_face._beam_descent`` passes to ``count_beam`` (every round) on a face."""
    import cadquad
    import cadquad._face as face

    calls = []
    real = face.count_beam

    def spy(P, Q, fixed, cheap, **kw):
        calls.append((P.copy(), Q.copy(), fixed.copy(), cheap.copy()))
        return real(P, Q, fixed, cheap, **kw)

    monkeypatch.setattr(face, "count_beam", spy)
    cadquad.mesh(geometry, size=size, compiled=True)
    monkeypatch.undo()
    assert calls, "the face had no beam descent"
    return calls


@pytest.mark.parametrize("case", ["strip_03", "random_0", "random_1"])
def test_count_beam_kernel_matches_reference(case, monkeypatch):
    """Same meshes found, in the same order, at the same costs: the strip's rounds, random faces."""
    from shapely.geometry import box

    from cadquad._beam import count_beam
    from cadquad._face import BEAM_DEPTH, BEAM_WIDTH

    if case == "strip_03":
        starts = _beam_starts(monkeypatch, box(0, 0, 1, 0.3), lambda p: 0.03 + 0.3 * p[:, 1])
    else:
        P, Q, fixed, cheap, _ = _random_graded_face(int(case[-1]))
        starts = [(P, Q, fixed, cheap)]
    found = 0
    for P, Q, fixed, cheap in starts:
        kw = dict(depth=BEAM_DEPTH, width=BEAM_WIDTH)
        ref, start = count_beam(P, Q, fixed, cheap, **kw)
        fast, fast_start = count_beam(P, Q, fixed, cheap, kernels=get_kernels(), **kw)
        assert fast_start == start and len(fast) == len(ref)
        for (c, i, q), (fc, fi, fq) in zip(ref, fast):
            assert (c, i) == (fc, fi)
            np.testing.assert_array_equal(q, fq)
        found += len(ref)
    assert found >= 5  # the searches found meshes: the loop was exercised


@pytest.mark.parametrize("case", ["strip_03", "l_bracket_coarse"])
def test_range_polish_kernel_matches_reference(case, monkeypatch):
    """The same points, to the bit, from every polish of the beam descent's candidates."""
    from shapely.geometry import box

    import cadquad
    import cadquad._face as face
    from cadquad._smooth import range_polish

    calls = []
    real = face.range_polish

    def spy(P, Q, fixed, size, **kw):
        calls.append((P.copy(), Q.copy(), fixed.copy(), size))
        return real(P, Q, fixed, size, **kw)

    monkeypatch.setattr(face, "range_polish", spy)
    if case == "strip_03":
        cadquad.mesh(box(0, 0, 1, 0.3), size=lambda p: 0.03 + 0.3 * p[:, 1], compiled=True)
    else:
        d = CATALOGUE[case]
        cadquad.mesh(d.geometry, size=d.size, compiled=True)
    monkeypatch.undo()
    assert len(calls) >= 3, "too few polishes"
    for P, Q, fixed, size in calls:
        ref = range_polish(P, Q, fixed, size)
        fast = range_polish(P, Q, fixed, size, kernels=get_kernels())
        assert np.abs(ref - P).max() > 1e-3  # the polish moved nodes
        np.testing.assert_array_equal(ref, fast)
