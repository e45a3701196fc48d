"""Holes that touch the outer loop or one another at a shared node (pure core, no CAD).

A hole tangent to the boundary meets it at a point both loops hold. Before, the
splitter never joined the loops there and stalled in ring closures (MeshingError);
now they are joined at that point (``_split._Splitter._pinch``).
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from cadquad._face import mesh_face_loops
from cadquad._geom2d import corner_jacobians, signed_area
from cadquad._sizes import SizeFunction


def _rectangle(w, h):
    """Counter-clockwise, unit segments, starting at (0, 0)."""
    xs = np.arange(w)
    ys = np.arange(h)
    return np.concatenate(
        [
            np.c_[xs, np.zeros(w)],
            np.c_[np.full(h, w), ys],
            np.c_[w - xs, np.full(w, h)],
            np.c_[np.zeros(h), h - ys],
        ]
    ).astype(float)


def _circle(c, r, n, start):
    """Clockwise, ``n`` nodes, the first at angle ``start``."""
    t = start - 2 * np.pi * np.arange(n) / n
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


def _check(loops, size=1.0):
    P, Q, _ = mesh_face_loops(loops, SizeFunction(size))
    nb = sum(len(lp) for lp in loops)
    assert np.array_equal(P[:nb], np.concatenate(loops))  # the boundary unmoved
    assert corner_jacobians(P, Q).min() > 0  # all quads, none inverted
    # the shared points are one node: merged, the mesh is conforming
    _, ids = np.unique(np.round(P, 12), axis=0, return_inverse=True)
    q = ids.ravel()[Q]
    e = np.sort(np.stack([q, np.roll(q, -1, axis=1)], axis=-1).reshape(-1, 2), axis=1)
    _, uses = np.unique(e, axis=0, return_counts=True)
    assert uses.max() == 2 and (uses == 1).sum() == nb  # every boundary segment once
    # the quads cover the polygon (one orientation, the same area)
    face = shapely.Polygon(loops[0], holes=loops[1:])
    area = np.array([signed_area(P[k]) for k in Q])
    assert (area > 0).all()
    assert area.sum() == pytest.approx(face.area, rel=1e-12)
    assert shapely.union_all([shapely.Polygon(P[k]) for k in Q]).symmetric_difference(
        face
    ).area == pytest.approx(0.0, abs=1e-9 * face.area)
    return P, Q


@pytest.mark.parametrize("n", [12, 16, 24])
def test_hole_tangent_to_the_outer_loop(n):
    outer = _rectangle(10, 6)
    hole = _circle((2.0, 3.0), 2.0, n, np.pi)  # its first node is the outer's (0, 3)
    assert shapely.Polygon(outer, holes=[hole]).is_valid  # touching rings: a valid polygon
    _check([outer, hole])


@pytest.mark.parametrize("n", [32, 40, 64])
def test_hole_tangent_with_unequal_legs_at_the_cusp(n):
    # the outer loop's unit segments beside the circle's 0.39 (n = 32) to 0.196 (64):
    # legs 2.6x to 5x apart, a kite flat or none (_PINCH_LEGS). Before: MeshingError
    # (invalid quads at the cusp); now the face is meshed again in horn mode
    # (_face._horn_fallback): kites only with a corner sine of 0.2 at b and t, and a
    # row of quads walked into each cusp (_split._Splitter._walk_tips). n = 48 still fails.
    outer = _rectangle(10, 6)
    hole = _circle((2.0, 3.0), 2.0, n, np.pi)
    _check([outer, hole])


def test_hole_tangent_to_another_hole():
    outer = _rectangle(12, 6)
    left = _circle((4.0, 3.0), 2.0, 20, 0.0)  # touches right at (6, 3)
    right = _circle((8.0, 3.0), 2.0, 20, np.pi)
    _check([outer, left, right])


def test_holes_tangent_to_the_outer_loop_and_to_each_other():
    outer = _rectangle(12, 6)
    left = _circle((2.0, 3.0), 2.0, 20, np.pi)  # touches x = 0 at (0, 3) and `right` at (4, 3)
    left = np.roll(left, -10, axis=0)  # its nodes in another order: (4, 3) first
    right = _circle((6.0, 3.0), 2.0, 20, np.pi)
    _check([outer, right, left])


# -- shapely input: rings touching at single points are meshed, not rejected ----------
SQUARE = [(0, 0), (3, 0), (3, 3), (0, 3)]


def _ccw_circle(c, r, n, start):
    t = start + 2 * np.pi * np.arange(n) / n
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


TOUCHING = {
    # name: (polygon, the touch point, exact area: straight sides only)
    "hole_vertex_on_a_shell_vertex": (
        shapely.Polygon(SQUARE + [(0, 1)], [[(0, 1), (1, 1), (1, 2)]]),
        (0, 1),
        True,
    ),
    "hole_vertex_inside_a_shell_side": (
        shapely.Polygon(SQUARE, [[(1, 0), (2, 1), (1, 1)]]),
        (1, 0),
        True,
    ),
    "holes_touch_at_a_corner": (
        shapely.Polygon(SQUARE, [[(0.5, 0.5), (1, 0.5), (1, 1)], [(1, 1), (2, 1), (2, 2)]]),
        (1, 1),
        True,
    ),
    "circle_tangent_to_a_side": (
        shapely.Polygon(
            shapely.box(0, 0, 10, 6).exterior.coords, [_ccw_circle((2, 3), 2, 64, np.pi)]
        ),
        (0, 3),
        False,
    ),
    # the second circle's first point is (6, 3 + 2.4e-16): within 1e-9 of the extent, a touch
    "circles_tangent_to_each_other": (
        shapely.Polygon(
            shapely.box(0, 0, 12, 6).exterior.coords,
            [_ccw_circle((4, 3), 2, 90, 0.0), _ccw_circle((8, 3), 2, 90, np.pi)],
        ),
        (6, 3),
        False,
    ),
}


@pytest.mark.parametrize("size", [0.15, 0.5])
@pytest.mark.parametrize("name", sorted(TOUCHING))
def test_shapely_rings_touching_at_a_point_are_meshed(name, size):
    # before: _geometry._check_rings_apart rejected every touch ("rings must be disjoint");
    # the thin-feature cap then graded the size towards zero into the cusps
    import cadquad

    poly, at, exact = TOUCHING[name]
    assert poly.is_valid
    m = cadquad.mesh(poly, size=size)
    assert cadquad.quality(m).sj_min > 0  # all quads, none inverted
    assert m.n_quads < 4 * poly.area / size**2  # no cascade of tiny quads at the cusp
    P, Q = m.points[:, :2], m.quads
    assert np.hypot(*(P - at).T).min() < 1e-12  # the touch point is a node
    area = np.array([signed_area(P[k]) for k in Q])
    assert (area > 0).all()
    assert area.sum() == pytest.approx(poly.area, rel=1e-12 if exact else 2e-2)
    if exact:
        cover = shapely.union_all([shapely.Polygon(P[k]) for k in Q])
        assert cover.symmetric_difference(poly).area == pytest.approx(0.0, abs=1e-9)
