"""Regularity of steeply graded faces (issue 16): the boundary trade and the boundary count."""

from __future__ import annotations

import math

import numpy as np
import pytest
from domains import CATALOGUE
from shapely.geometry import box

import cadquad
import cadquad._lookahead as la
from cadquad._geom2d import corner_jacobians
from cadquad._lookahead import boundary_trade, count_anneal
from cadquad._quality import unique_edges

#: the README's strips (benchmarks/quality.py --strips): (width, height, h0, rate)
STRIPS = {"strip_03": (0.3, 0.03, 0.3), "strip_04": (0.4, 0.04, 0.2)}


def _strip(name):
    height, h0, rate = STRIPS[name]
    return box(0, 0, 1, height), lambda p: h0 + rate * np.asarray(p)[:, 1]


def _boundary_irregular_reference(points, quads) -> float:
    """Loop by loop: boundary nodes whose quad count is not max(1, round(angle / 90°))."""
    edges, counts = unique_edges(quads)
    boundary = set(edges[counts == 1].ravel().tolist())
    angle = dict.fromkeys(boundary, 0.0)
    count = dict.fromkeys(boundary, 0)
    for q in quads.tolist():
        for i, v in enumerate(q):
            if v not in boundary:
                continue
            p, c, n = points[q[i - 1]], points[v], points[q[(i + 1) % 4]]
            a = math.atan2(p[1] - c[1], p[0] - c[0]) - math.atan2(n[1] - c[1], n[0] - c[0])
            angle[v] += a % (2 * math.pi)
            count[v] += 1
    bad = [v for v in boundary if count[v] != max(1, round(angle[v] / (math.pi / 2)))]
    return len(bad) / len(boundary)


#: (irregular interior share at most, measured) on the strips; before the trade
#: 29.3 % and 14.9 %, gmsh 11.3 % and 12.3 %
LIMITS = {"strip_03": 0.25, "strip_04": 0.14}


@pytest.mark.parametrize("name", sorted(STRIPS))
def test_boundary_trade_makes_the_graded_strips_more_regular(name, monkeypatch):
    """Measured 24.1 % (was 29.3 %) and 13.4 % (was 14.9 %), worst SJ 0.658 and 0.751."""
    geom, size = _strip(name)
    on = cadquad.mesh(geom, size=size, anneal=False)  # the trade alone
    monkeypatch.setattr(la, "STEEP", math.inf)  # no node steep enough: the trade is off
    off = cadquad.mesh(geom, size=size, anneal=False)
    q_on, q_off = cadquad.quality(on), cadquad.quality(off)
    assert q_on.irregular_fraction <= LIMITS[name] < q_off.irregular_fraction
    # and not by pushing the defects onto the boundary alone: all nodes counted
    n_in = sum(q_on.valence.values())
    n_b = len(np.unique(on.quads)) - n_in
    n_in_off = sum(q_off.valence.values())
    n_b_off = len(np.unique(off.quads)) - n_in_off
    all_on = q_on.irregular_fraction * n_in + q_on.irregular_boundary_fraction * n_b
    all_off = q_off.irregular_fraction * n_in_off + q_off.irregular_boundary_fraction * n_b_off
    assert all_on / (n_in + n_b) < all_off / (n_in_off + n_b_off)
    assert q_on.inverted == 0 and corner_jacobians(on.points[:, :2], on.quads).min() >= 0.6


def test_boundary_trade_leaves_a_uniform_size_alone():
    """Without a steep size at the boundary there is nothing to trade (the plate's 5s stay)."""
    d = CATALOGUE["rect_hole_coarse"]
    m = cadquad.mesh(d.geometry, size=d.size)
    P, Q = m.points[:, :2], m.quads
    edges, counts = unique_edges(Q)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[edges[counts == 1].ravel()] = True
    h = np.full(len(P), 0.1)
    P2, Q2 = boundary_trade(P, Q, fixed, h)
    assert np.array_equal(Q2, Q) and np.array_equal(P2, P)


def test_boundary_trade_moves_fives_onto_a_steep_boundary_and_keeps_it_sound():
    """On the made-up strip: fewer irregular interior nodes, boundary nodes unmoved, all valid."""
    from cadquad._geometry import discretize_domain
    from cadquad._makeup import make_up
    from cadquad._sizes import as_size_function
    from cadquad._split import SplitOptions, split_loops

    geom, size = _strip("strip_03")
    sf = as_size_function(size)
    dom = discretize_domain(geom, sf, np.deg2rad(30.0))
    P, Q, h = split_loops(dom.loops, sf, SplitOptions(), compiled=False)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[: sum(len(lp) for lp in dom.loops)] = True
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(la, "STEEP", math.inf)
        P0, Q0, h0, f0 = make_up(P, Q, h, fixed)
    P1, Q1 = boundary_trade(P0, Q0, f0, h0)
    val0 = np.bincount(Q0.ravel(), minlength=len(P0))
    val1 = np.bincount(Q1.ravel(), minlength=len(P1))
    free0, free1 = ~f0 & (val0 > 0), ~f0 & (val1 > 0)
    assert np.count_nonzero(val1[free1] != 4) < np.count_nonzero(val0[free0] != 4)
    assert np.array_equal(P1[f0], P0[f0])
    assert unique_edges(Q1)[1].max() <= 2
    x, y = P1[Q1, 0], P1[Q1, 1]
    assert (0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1) > 0).all()


@pytest.mark.parametrize("name", ["strip_03", "rail_coarse"])
def test_quality_counts_boundary_nodes_against_their_angle(name):
    """``irregular_boundary_fraction`` equals a loop-by-loop count."""
    if name in STRIPS:
        geom, size = _strip(name)
    else:
        geom, size = CATALOGUE[name].geometry, CATALOGUE[name].size
    m = cadquad.mesh(geom, size=size)
    q = cadquad.quality(m)
    ref = _boundary_irregular_reference(m.points[:, :2], m.quads)
    assert q.irregular_boundary_fraction == pytest.approx(ref)


def test_quality_of_a_grid_has_no_irregular_boundary_node():
    q = cadquad.quality(cadquad.mesh(box(0, 0, 2, 1), size=0.25))
    assert q.irregular_fraction == 0.0 and q.irregular_boundary_fraction == 0.0


#: gmsh's irregular interior share on the strips (benchmarks/quality.py --strips)
GMSH = {"strip_03": 0.113, "strip_04": 0.123}


def _counts(m):
    """(irregular interior nodes, irregular nodes counting the boundary's against their angle)."""
    q = cadquad.quality(m)
    n_in = sum(q.valence.values())
    n_b = len(np.unique(m.quads)) - n_in
    inner = round(q.irregular_fraction * n_in)
    return inner, inner + round(q.irregular_boundary_fraction * n_b)


@pytest.mark.parametrize("name", sorted(STRIPS))
def test_anneal_makes_the_graded_strips_more_regular(name):
    """Measured 24.1 → 10.3 % (6 of 58) and 13.4 → 4.5 % (3 of 67); gmsh 11.3 and 12.3 %.

    Before the polish and the beam descent (2026-12-24) the anneal alone gave
    17.2 % (10 of 58) and 9.0 % (6 of 67): the 1 × 0.3 strip missed the bar.
    """
    geom, size = _strip(name)
    on = cadquad.mesh(geom, size=size)
    off = cadquad.mesh(geom, size=size, anneal=False)
    q_on, q_off = cadquad.quality(on), cadquad.quality(off)
    (in_on, all_on), (in_off, all_off) = _counts(on), _counts(off)
    assert in_on < in_off and all_on <= all_off  # not by moving defects onto the boundary
    assert q_on.inverted == 0 and on.quads.shape[1] == 4
    assert q_on.sj_min >= min(0.6, q_off.sj_min - 0.01)
    assert q_on.size_in_range >= q_off.size_in_range - 0.025
    # issue 16's bar: at most as irregular as gmsh
    assert q_on.irregular_fraction <= GMSH[name] < q_off.irregular_fraction
    assert q_on.size_in_range >= 0.79


def _count_cost(P, Q, fixed, cheap):
    from cadquad._swap import ideal_valence

    x = np.bincount(Q.ravel(), minlength=len(P)) - ideal_valence(P, Q, fixed)
    used = np.bincount(Q.ravel(), minlength=len(P)) > 0
    c = np.where(fixed, np.where((x == 1) & cheap, 0.25, x * x), x != 0)
    return float(c[used].sum())


def test_count_anneal_keeps_a_conforming_mesh_and_never_costs_more():
    """Same quads count and boundary, every edge in one or two quads, interior valences 3-6."""
    geom, size = _strip("strip_03")
    m = cadquad.mesh(geom, size=size, anneal=False)
    P, Q = m.points[:, :2], m.quads
    edges, counts = unique_edges(Q)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[edges[counts == 1].ravel()] = True
    cheap = fixed & (P[:, 1] > 0.29)  # the coarse edge
    cost0 = _count_cost(P, Q, fixed, cheap)
    costs = []
    for seed in range(4):
        Q1 = count_anneal(P, Q, fixed, cheap, 60000, seed=seed, t0=0.45)
        assert np.array_equal(Q1, count_anneal(P, Q, fixed, cheap, 60000, seed=seed, t0=0.45))
        assert Q1.shape == Q.shape
        e1, c1 = unique_edges(Q1)
        assert c1.max() == 2
        assert {tuple(e) for e in e1[c1 == 1]} == {tuple(e) for e in edges[counts == 1]}
        val = np.bincount(Q1.ravel(), minlength=len(P))
        inner = ~fixed & (val > 0)
        assert val[inner].min() >= 3 and val[inner].max() <= 6
        costs.append(_count_cost(P, Q1, fixed, cheap))
    assert max(costs) <= cost0 and min(costs) < cost0


def test_anneal_rounds_go_on_from_the_best_mesh(monkeypatch):
    """A second round of runs from the smoothed best: the 1 × 0.3 strip 13 → 12 irregular nodes.

    Measured (2026-12-24, candidates polished, no beam descent): 10 → 9 of 58
    interior nodes, 3 boundary nodes in three quads either way, worst SJ
    0.629 → 0.641, edges in range 91.1 → 89.1 %.
    """
    import cadquad._face as face

    monkeypatch.setattr(face, "BEAM_ROUNDS", 0)  # the anneal's rounds alone
    geom, size = _strip("strip_03")
    more = cadquad.mesh(geom, size=size)
    monkeypatch.setattr(face, "ANNEAL_ROUNDS", 1)
    one = cadquad.mesh(geom, size=size)
    q_more, q_one = cadquad.quality(more), cadquad.quality(one)
    (in_more, all_more), (in_one, all_one) = _counts(more), _counts(one)
    assert in_more <= in_one and all_more < all_one
    assert q_more.inverted == 0 and q_more.sj_min >= min(0.6, q_one.sj_min - 0.01)
    assert q_more.size_in_range >= q_one.size_in_range - 0.025


def test_range_polish_puts_more_edges_in_range_and_keeps_the_worst_corner():
    """The 1 × 0.3 strip without the anneal: edges in range 80.7 → 90 % or more, boundary fixed."""
    from cadquad._sizes import as_size_function
    from cadquad._smooth import POLISH_SLACK, range_polish

    geom, size = _strip("strip_03")
    m = cadquad.mesh(geom, size=size, anneal=False)
    P, Q = m.points[:, :2], m.quads
    fixed = m.boundary
    sf = as_size_function(size)
    P1 = range_polish(P, Q, fixed, sf)
    assert np.array_equal(P1[fixed], P[fixed])
    before, after = corner_jacobians(P, Q).min(), corner_jacobians(P1, Q).min()
    assert after >= min(before, 0.7) - POLISH_SLACK - 1e-12
    q0 = cadquad.quality(m)
    q1 = cadquad.quality(m.with_points(np.column_stack([P1, m.points[:, 2]])))
    assert q0.size_in_range < 0.85 <= 0.9 <= q1.size_in_range


def test_count_beam_finds_conforming_meshes_that_cost_less():
    """Each mesh found: same boundary, edges in one or two quads, interior valences 3-6, cheaper."""
    from cadquad._beam import count_beam

    geom, size = _strip("strip_03")
    m = cadquad.mesh(geom, size=size, anneal=False)
    P, Q = m.points[:, :2], m.quads
    edges, counts = unique_edges(Q)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[edges[counts == 1].ravel()] = True
    cheap = fixed & (P[:, 1] > 0.29)  # the coarse edge
    found, (c0, inner0) = count_beam(P, Q, fixed, cheap, depth=6, width=30)
    again, _ = count_beam(P, Q, fixed, cheap, depth=6, width=30)
    assert found and len(found) == len(again)
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(found, again))  # deterministic
    assert c0 == _count_cost(P, Q, fixed, cheap)
    boundary = {tuple(e) for e in edges[counts == 1]}
    for cost, inner, Q1 in found:
        assert cost < c0 or inner < inner0
        assert cost == pytest.approx(_count_cost(P, Q1, fixed, cheap))
        e1, c1 = unique_edges(Q1)
        assert c1.max() == 2 and {tuple(e) for e in e1[c1 == 1]} == boundary
        val = np.bincount(Q1.ravel(), minlength=len(P))
        inner_nodes = ~fixed & (val > 0)
        assert val[inner_nodes].min() >= 3 and val[inner_nodes].max() <= 6
        assert np.count_nonzero(val[inner_nodes] != 4) == inner


def test_beam_descent_takes_the_strip_below_gmsh(monkeypatch):
    """The 1 × 0.3 strip: 9 → 6 irregular interior nodes of 58 by the beam descent (gmsh 11/97)."""
    import cadquad._face as face

    geom, size = _strip("strip_03")
    with_beam = cadquad.mesh(geom, size=size)
    monkeypatch.setattr(face, "BEAM_ROUNDS", 0)
    without = cadquad.mesh(geom, size=size)
    (in_beam, all_beam), (in_without, all_without) = _counts(with_beam), _counts(without)
    assert in_beam <= 6 < in_without and all_beam <= all_without
    q = cadquad.quality(with_beam)
    assert q.inverted == 0 and q.sj_min >= 0.6 and q.size_in_range >= 0.79


def test_an_annealed_small_face_asks_for_the_kernels(monkeypatch):
    """``compiled=None``: a small face that is annealed asks ``auto_kernels`` to load them.

    Its 52 boundary nodes alone would not (``_LOAD_AFTER``), and the reference's
    anneal, beam descent and polish cost it seconds more than loading numba.
    """
    import cadquad._kernels as kernels_mod

    asked = []

    def spy(work):
        asked.append(work)
        return None  # as while compiling: the reference goes on

    monkeypatch.setattr(kernels_mod, "auto_kernels", spy)
    cadquad.mesh(box(0, 0, 1, 0.4), size=lambda p: 0.04 + 0.2 * p[:, 1])
    assert asked and asked[0] <= kernels_mod._LOAD_AFTER  # the face alone: not worth it
    assert max(asked) > kernels_mod._LOAD_AFTER  # ... but its anneal is
