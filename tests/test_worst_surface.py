"""Curved faces under issue 16's bound ``min(0.6, 0.9 sin θ_min)`` on unseen parts.

Small faces cut out of them (benchmarks/extra-step/robust/TESTED.tsv), meshed alone at
their part's h. Before, ``mend_counts`` tried planar faces only (now a curved face is
judged on its surface, ``_brepface.surface_worst``), and a strip far narrower than h but
graded along was never matched across (``_strips._hairline``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import cadquad

pytest.importorskip("cadquad.adapters.ocp")

PARTS = Path(__file__).parents[1] / "benchmarks" / "extra-step" / "robust"


def _mesh(name, h):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(PARTS / name, size=h)
    assert list(m.faces) == [1] and m.faces[1].surface == "bspline"
    return m


def test_a_face_at_its_bound_in_its_layout_is_mended_on_the_surface():
    # as_0049_control_arm face 30: its arc-length layout stretches 1.63 : 1; its 8 quads
    # were at 0.618 flat and 0.433 on the part (SJ about the surface normal)
    m = _mesh("as_0049_control_arm_face30.step", 5.0486)
    assert cadquad.quality(m).sj_min >= 0.6


def test_a_corner_split_in_two_on_a_curved_face_gets_its_segments():
    # occt_bug27693_cornetta face 80: a 55 degree corner held by two quads, 0.434 on the
    # part (0.443 flat): two more segments on an edge near it, as on a planar face
    m = _mesh("occt_bug27693_cornetta_face80.step", 5.4724)
    assert cadquad.quality(m).sj_min >= 0.6


def test_surface_worst_measures_about_the_surface_normal():
    # one quad on a quarter cylinder of radius 1, its corners on the two straight edges:
    # its chord quad is a rectangle, SJ 1 about the normal at its centre, and cos 45°
    # about the normal at one of its edges (what a layout plane would see there)
    from cadquad._brepface import surface_worst

    t = np.array([0.0, np.pi / 2])
    points = np.array([[np.cos(a), np.sin(a), z] for z in (0.0, 1.0) for a in t])
    loops = [(np.array([0, 1, 3, 2]), None, np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]))]
    quads = np.array([[0, 1, 2, 3]])
    normal = np.array([[np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0]])
    sj, bound, at = surface_worst(loops, points, (np.zeros((0, 3)), quads, normal))
    assert bound == pytest.approx(0.6)
    assert sj == pytest.approx(1.0, abs=1e-12)  # a rectangle about the mean normal
    tilted = np.array([[1.0, 0.0, 0.0]])  # about the normal at one edge: a slanted view
    sj2, *_ = surface_worst(loops, points, (np.zeros((0, 3)), quads, tilted))
    assert sj2 == pytest.approx(np.cos(np.pi / 4), rel=1e-9)


def test_a_hairline_ring_graded_along_gets_its_nodes_matched_across():
    # occt_OCC2368 face 17, at its part's h = diagonal / 30: a ring 0.1 wide round a cone
    # (both sides closed edges, 132 long), its size graded 0.2 to 6.9 along by the part's
    # curvature. Graded strips were left unmatched and a gap of the mean segment (1.8)
    # refused the crowded projections anyway: staggered nodes across, SJ 0.114.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(PARTS / "occt_OCC2368_face17.step", size=6.8718)
    assert cadquad.quality(m).sj_min > 0.9
