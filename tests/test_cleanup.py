"""The topological clean-ups beyond the paper (``_lookahead``, ``_glide``) and the make-up."""

from __future__ import annotations

import numpy as np
import pytest
from domains import CATALOGUE

import cadquad
from cadquad._geometry import discretize_domain, parse_geometry
from cadquad._glide import glide_cleanup
from cadquad._lookahead import lookahead_cleanup
from cadquad._makeup import make_up
from cadquad._sizes import as_size_function
from cadquad._split import SplitOptions, split_loops
from cadquad._swap import ideal_valence


def _made_up(name, lookahead=False):
    """A catalogue domain split and made up without the glide (and the look-ahead)."""
    d = CATALOGUE[name]
    poly = parse_geometry(d.geometry)[0]
    sf = as_size_function(d.size)
    dom = discretize_domain(poly, sf, np.deg2rad(30.0))
    P, Q, h = split_loops(dom.loops, sf, SplitOptions(), compiled=False)
    fixed = np.zeros(len(P), dtype=bool)
    fixed[: sum(len(lp) for lp in dom.loops)] = True
    P, Q, h, fixed = make_up(P, Q, h, fixed, lookahead=lookahead, glide=False)
    return P, Q, fixed


def _cost(P, Q, fixed):
    val = np.bincount(Q.ravel(), minlength=len(P))
    used = val > 0
    return int((((val - ideal_valence(P, Q, fixed)) ** 2)[used]).sum())


def _areas(P, Q):
    x, y = P[Q, 0], P[Q, 1]
    return 0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1)


def _edge_uses(Q):
    e = np.sort(np.concatenate([Q[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return counts


@pytest.mark.parametrize("name", ["rail_coarse", "coastline_coarse", "rotated_squares_coarse"])
def test_lookahead_never_raises_the_valence_cost_and_keeps_a_conforming_tiling(name):
    P, Q, fixed = _made_up(name)
    P2, Q2 = lookahead_cleanup(P, Q, fixed)
    assert _cost(P2, Q2, fixed) <= _cost(P, Q, fixed)
    old = {tuple(sorted(q)) for q in Q.tolist()}
    new = np.array([tuple(sorted(q)) not in old for q in Q2.tolist()])
    assert new.any() or name == "rotated_squares_coarse"
    assert np.all(_areas(P2, Q2)[new] > 0)  # the raw split may hold inverted quads; no new ones
    assert np.isclose(_areas(P2, Q2).sum(), _areas(P, Q).sum(), rtol=1e-12)
    assert _edge_uses(Q2).max() <= 2  # no edge shared by three quads
    np.testing.assert_array_equal(P2[fixed], P[fixed])  # boundary nodes never move


def test_lookahead_finds_two_move_gains_the_greedy_swaps_miss():
    P, Q, fixed = _made_up("rail_coarse")
    P2, Q2 = lookahead_cleanup(P, Q, fixed)
    assert _cost(P2, Q2, fixed) < _cost(P, Q, fixed)


def test_lookahead_lowers_irregular_nodes_on_a_graded_domain():
    d = CATALOGUE["rail_coarse"]
    off = cadquad.quality(cadquad.mesh(d.geometry, size=d.size, lookahead=False, glide=False))
    on = cadquad.quality(cadquad.mesh(d.geometry, size=d.size, glide=False))
    assert on.irregular_fraction < off.irregular_fraction
    assert on.sj_min > 0.3


def _interior_irregular(P, Q, fixed):
    val = np.bincount(Q.ravel(), minlength=len(P))
    return int(((val != 4) & ~fixed & (val > 0)).sum())


def _boundary_edges(Q):
    e = np.sort(np.concatenate([Q[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    u, counts = np.unique(e, axis=0, return_counts=True)
    return {tuple(x) for x in u[counts == 1].tolist()}


@pytest.mark.parametrize(
    "name", ["rail_coarse", "coastline_coarse", "rotated_squares_graded_coarse", "gear_coarse"]
)
def test_glide_never_raises_the_valence_cost_and_keeps_a_conforming_tiling(name):
    P, Q, fixed = _made_up(name, lookahead=True)
    Q2 = glide_cleanup(P, Q, fixed)
    assert _cost(P, Q2, fixed) <= _cost(P, Q, fixed)
    old = {tuple(sorted(q)) for q in Q.tolist()}
    new = np.array([tuple(sorted(q)) not in old for q in Q2.tolist()])
    assert np.all(_areas(P, Q2)[new] > 0)
    assert np.isclose(_areas(P, Q2).sum(), _areas(P, Q).sum(), rtol=1e-12)
    assert _edge_uses(Q2).max() <= 2
    assert _boundary_edges(Q2) == _boundary_edges(Q)  # the same boundary, edge for edge


def test_glide_removes_pairs_the_two_move_clean_up_leaves():
    """On the rail, every pair the look-ahead could remove is gone; the glide halves the rest.

    Measured: 86 irregular interior nodes after the look-ahead, 41 after the glide.
    """
    P, Q, fixed = _made_up("rail", lookahead=True)
    Q2 = glide_cleanup(P, Q, fixed)
    before, after = _interior_irregular(P, Q, fixed), _interior_irregular(P, Q2, fixed)
    assert after < 0.7 * before, (before, after)
    # chains, not single swaps: some quads changed that touch no node irregular before
    val = np.bincount(Q.ravel(), minlength=len(P))
    irregular = (val != 4) & ~fixed
    changed = (Q2 != Q).any(1)
    assert (changed & ~irregular[Q2].any(1) & ~irregular[Q].any(1)).any()


def test_split_chains_remove_double_dislocations_the_plain_glide_leaves(monkeypatch):
    """A 3 and a 5 two elements apart: one swap (cost 2) splits them into two gliding pairs.

    Measured on the rail: 51 irregular interior nodes without the split
    chains, 41 with them.
    """
    import cadquad._glide as glide

    P, Q, fixed = _made_up("rail", lookahead=True)
    with_split = glide_cleanup(P, Q, fixed)
    monkeypatch.setattr(glide, "SPLIT_PASSES", 0)
    plain = glide_cleanup(P, Q, fixed)
    assert _interior_irregular(P, with_split, fixed) < _interior_irregular(P, plain, fixed)
    assert _cost(P, with_split, fixed) < _cost(P, plain, fixed)
    assert _edge_uses(with_split).max() <= 2
    assert _boundary_edges(with_split) == _boundary_edges(Q)


def test_glide_brings_the_rail_under_a_tenth_irregular_and_keeps_it_sound():
    """Issue 2's targets on the rail, where columns must fan out through the head's walls."""
    d = CATALOGUE["rail"]
    off = cadquad.quality(cadquad.mesh(d.geometry, size=d.size, glide=False))
    on = cadquad.quality(cadquad.mesh(d.geometry, size=d.size))
    assert on.irregular_fraction <= 0.10 < off.irregular_fraction
    assert on.sj_min >= 0.5 and on.sj_mean >= 0.9
    assert on.size_in_range >= 0.9
