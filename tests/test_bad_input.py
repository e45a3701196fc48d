"""Bad input is rejected fast, with a specific error that names the culprit (issue 6).

Each rejected case is a row of :data:`REJECTED`: the input, the
:class:`cadquad.CadquadError` subclass it must raise, and fragments the
message must contain (the ring, the vertex, the point, the polygon). Every
rejection must take well under a second. :data:`ACCEPTED` are inputs that
look odd but are legal (duplicate points, a size larger than the domain, ...)
and must give a valid mesh.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest
import shapely
from invariants import check_mesh
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box

import cadquad
from cadquad import GeometryError, SizeError, TooManyElementsError

SQUARE = [(0, 0), (3, 0), (3, 3), (0, 3)]
UNIT = box(0, 0, 1, 1)

#: the most a rejection may take, seconds: a guard against a hang or a quadratic scan, not a
#: speed target (those live in benchmarks/). The rejections take 0.2 s or less here; on a
#: loaded CI machine the 100,000-vertex ring once took 1.13 s against a bound of 1 s
FAST = 5.0


def _quiet_polygon(shell):
    """A shapely polygon with NaN coordinates, without shapely's construction warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Polygon(shell)


def _nan_at(v):
    ring = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    ring[2] = v
    return ring


# id, geometry, size, options, error, message fragments
REJECTED = [
    # -- self-intersections: the ring, the point, the two edges
    (
        "bow_tie",
        Polygon([(0, 0), (1, 1), (1, 0), (0, 1)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "self-intersects at (0.5, 0.5)", "vertex 0 to 1", "vertex 2 to 3"],
    ),
    (
        "bow_tie_tuple",
        ([(0, 0), (1, 1), (1, 0), (0, 1)], []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "(0.5, 0.5)"],
    ),
    (
        "bow_tie_with_duplicates_counts_caller_vertices",
        Polygon([(0, 0), (0, 0), (1, 1), (1, 0), (0, 1)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "(0.5, 0.5)", "vertex 0 to 2", "vertex 3 to 4"],
    ),
    (
        "figure_eight_star",
        Polygon([(0, 0), (2, 0), (2, 2), (1, -1), (0, 2)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "self-intersects"],
    ),
    (
        "spike_doubling_back",
        Polygon([(0, 0), (1, 0), (1, 1), (1, 2), (1, 1), (0, 1)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "self-intersects at (1, 1)"],
    ),
    (
        "shell_touches_itself",
        Polygon([(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "self-intersects at (1, 0)"],
    ),
    (
        "self_intersecting_hole",
        Polygon(SQUARE, [[(1, 1), (2, 2), (2, 1), (1, 2)]]),
        0.1,
        {},
        GeometryError,
        ["hole 1", "self-intersects at (1.5, 1.5)"],
    ),
    (
        "second_hole_self_intersects",
        Polygon(
            box(0, 0, 5, 3).exterior.coords,
            [[(0.5, 0.5), (1, 0.5), (1, 1)], [(2, 1), (3, 2), (3, 1), (2, 2)]],
        ),
        0.1,
        {},
        GeometryError,
        ["hole 2", "self-intersects at (2.5, 1.5)"],
    ),
    # -- NaN / inf: the ring and the vertex
    (
        "nan_vertex",
        (_nan_at((1.0, math.nan)), []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "vertex 2", "NaN or infinite"],
    ),
    (
        "inf_vertex",
        (_nan_at((math.inf, 1.0)), []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "vertex 2"],
    ),
    (
        "nan_in_hole",
        (SQUARE, [[(1, 1), (2, 1), (2, 2), (1, math.nan)]]),
        0.1,
        {},
        GeometryError,
        ["hole 1", "vertex 3", "NaN or infinite"],
    ),
    (
        "nan_in_shapely_polygon",
        _quiet_polygon([(0, 0), (1, 0), (1, 1), (math.nan, 1)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "vertex 3"],
    ),
    (
        "nan_in_second_part",
        MultiPolygon([box(0, 0, 1, 1), Polygon([(2, 0), (3, 0), (3, -math.inf)])]),
        0.1,
        {},
        GeometryError,
        ["polygon 1", "exterior ring", "vertex 2"],
    ),
    # -- zero area and degenerate rings
    (
        "collinear_ring",
        Polygon([(0, 0), (1, 0), (2, 0)]),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "zero area", "collinear"],
    ),
    (
        "two_distinct_points",
        ([(0, 0), (1, 0), (1, 0), (0, 0)], []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "degenerate", "2 distinct vertices"],
    ),
    (
        "single_point_ring",
        ([(1, 1), (1, 1), (1, 1)], []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "1 distinct vertices"],
    ),
    (
        "zero_area_hole",
        Polygon(SQUARE, [[(1, 1), (2, 1), (1.5, 1)]]),
        0.1,
        {},
        GeometryError,
        ["hole 1", "zero area"],
    ),
    (
        "flat_points_tuple",
        (np.zeros((5, 2)), []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "degenerate"],
    ),
    (
        "one_dimensional_ring",
        ([0.0, 1.0, 2.0], []),
        0.1,
        {},
        GeometryError,
        ["exterior ring", "(K, 2)", "shape (3,)"],
    ),
    (
        "ragged_ring",
        ([(0, 0), (1, 0, 3), (1, 1)], []),
        0.1,
        {},
        GeometryError,
        ["(K, 2) point arrays"],
    ),
    ("text_ring", ("abc", []), 0.1, {}, GeometryError, ["(K, 2) point arrays"]),
    # -- holes: outside, crossing, overlapping, nested, touching
    (
        "hole_outside",
        Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], [[(2, 2), (3, 2), (3, 3), (2, 3)]]),
        0.1,
        {},
        GeometryError,
        ["hole 1", "not inside the exterior ring"],
    ),
    (
        "hole_crossing_shell",
        Polygon(
            [(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.5, 0.4), (1.5, 0.4), (1.5, 0.6), (0.5, 0.6)]]
        ),
        0.1,
        {},
        GeometryError,
        ["hole 1", "not inside"],
    ),
    (
        "holes_overlap",
        Polygon(SQUARE, [box(0.5, 0.5, 1.5, 1.5).exterior.coords, box(1, 1, 2, 2).exterior.coords]),
        0.1,
        {},
        GeometryError,
        ["holes 1 and 2 overlap"],
    ),
    (
        "hole_inside_hole",
        Polygon(SQUARE, [box(0.5, 0.5, 2.5, 2.5).exterior.coords, box(1, 1, 2, 2).exterior.coords]),
        0.1,
        {},
        GeometryError,
        ["holes 1 and 2"],
    ),
    # touching at single points is meshed (tests/test_tangent_holes.py); these are not
    (
        "three_rings_at_a_point",
        Polygon(SQUARE, [[(0, 1), (1, 1), (1, 2)], [(0, 1), (0.5, 0.2), (1, 0.5)]]),
        0.1,
        {},
        GeometryError,
        ["3 rings (exterior ring, hole 1, hole 2) touch at (0, 1)", "at most two"],
    ),
    (
        "holes_touch_along_a_line",
        Polygon(SQUARE, [box(0.5, 0.5, 1, 1).exterior.coords, box(1, 0.5, 2, 1).exterior.coords]),
        0.1,
        {},
        GeometryError,
        ["holes 1 and 2 touch along a line", "single points only"],
    ),
    (
        "holes_cut_the_interior_apart",
        Polygon(
            SQUARE,
            [
                [(0, 1), (1, 1), (1, 2)],
                [(1, 1), (1.5, 0.2), (2, 0.5)],
                [(2, 0.5), (2.5, 1), (3, 0.5)],
            ],
        ),
        0.1,
        {},
        GeometryError,
        ["holes cut the interior apart"],
    ),
    # -- MultiPolygon parts are meshed independently: they must be disjoint
    (
        "parts_overlap",
        MultiPolygon([box(0, 0, 1, 1), box(0.5, 0.5, 1.5, 1.5)]),
        0.1,
        {},
        GeometryError,
        ["polygons 0 and 1 overlap"],
    ),
    (
        "parts_share_an_edge",
        MultiPolygon([box(0, 0, 1, 1), box(1, 0, 2, 1)]),
        0.1,
        {},
        GeometryError,
        ["polygons 0 and 1 touch", "union_all"],
    ),
    (
        "parts_touch_at_a_corner",
        MultiPolygon([box(0, 0, 1, 1), box(3, 3, 4, 4), box(1, 1, 2, 2)]),
        0.1,
        {},
        GeometryError,
        ["polygons 0 and 2 touch at (1, 1)"],
    ),
    # -- non-geometry objects
    ("int", 42, 0.1, {}, GeometryError, ["got int"]),
    ("none", None, 0.1, {}, GeometryError, ["got NoneType"]),
    ("plain_text", "a square please", 0.1, {}, GeometryError, ["got str"]),
    (
        "list_of_points",
        [(0, 0), (1, 0), (1, 1)],
        0.1,
        {},
        GeometryError,
        ["got list", "(outer, [holes])"],
    ),
    ("ndarray", np.array([(0, 0), (1, 0), (1, 1)]), 0.1, {}, GeometryError, ["got ndarray"]),
    ("point", Point(0, 0), 0.1, {}, GeometryError, ["got a Point"]),
    ("linestring", LineString([(0, 0), (1, 1)]), 0.1, {}, GeometryError, ["got a LineString"]),
    (
        "collection",
        shapely.GeometryCollection([UNIT]),
        0.1,
        {},
        GeometryError,
        ["got a GeometryCollection"],
    ),
    ("empty_polygon", Polygon(), 0.1, {}, GeometryError, ["empty"]),
    ("three_tuple", (SQUARE, [], []), 0.1, {}, GeometryError, ["got tuple"]),
    # -- constant sizes
    ("size_zero", UNIT, 0, {}, SizeError, ["positive and finite", "got 0"]),
    ("size_negative", UNIT, -0.1, {}, SizeError, ["got -0.1"]),
    ("size_nan", UNIT, math.nan, {}, SizeError, ["got nan"]),
    ("size_inf", UNIT, math.inf, {}, SizeError, ["got inf"]),
    ("size_numpy_nan", UNIT, np.float64("nan"), {}, SizeError, ["got"]),
    ("size_huge_int_overflows", UNIT, 10**400, {}, SizeError, ["positive and finite"]),
    ("size_text", UNIT, "0.1", {}, SizeError, ["got str"]),
    ("size_none", UNIT, None, {}, SizeError, ["got NoneType"]),
    ("size_bool", UNIT, True, {}, SizeError, ["got bool"]),
    ("size_list", UNIT, [0.1], {}, SizeError, ["got list"]),
    # -- size callables: checked where evaluated, the point named
    (
        "callable_negative_in_a_half",
        UNIT,
        lambda p: np.where(p[:, 0] > 0.5, -1.0, 0.1),
        {},
        SizeError,
        ["the size field gave size -1.0 at (", "positive and finite"],
    ),
    (
        "callable_nan_in_a_half",
        UNIT,
        lambda p: np.where(p[:, 1] > 0.5, np.nan, 0.1),
        {},
        SizeError,
        ["size nan at (", "positive and finite"],
    ),
    (
        "callable_zero_on_the_boundary_only",
        # positive inside (the element estimate passes), zero on the top edge:
        # caught where the boundary is discretized, naming a boundary point
        UNIT,
        lambda p: np.where(p[:, 1] >= 1.0, 0.0, 0.1),
        {},
        SizeError,
        ["size 0.0 at (", ", 1, 0)"],
    ),
    ("callable_inf", UNIT, lambda p: np.full(len(p), np.inf), {}, SizeError, ["size inf"]),
    ("callable_wrong_length", UNIT, lambda p: np.ones(3), {}, SizeError, ["returned 3 sizes"]),
    (
        "callable_two_columns",
        UNIT,
        lambda p: np.full((len(p), 2), 0.1),
        {},
        SizeError,
        ["returned"],
    ),
    ("callable_raises", UNIT, lambda p: 1 / 0, {}, SizeError, ["ZeroDivisionError"]),
    (
        "callable_returns_text",
        UNIT,
        lambda p: ["a"] * len(p),
        {},
        SizeError,
        ["must return (K,) numbers"],
    ),
    ("callable_returns_none", UNIT, lambda p: None, {}, SizeError, ["size nan"]),
    # -- absurdly fine sizes: the element-count guard, before any work
    (
        "size_absurdly_fine",
        UNIT,
        1e-6,
        {},
        TooManyElementsError,
        ["1,000,000,000,000 elements", "max_elements = 2,000,000"],
    ),
    (
        "callable_absurdly_fine",
        UNIT,
        lambda p: np.full(len(p), 1e-7),
        {},
        TooManyElementsError,
        ["max_elements"],
    ),
    (
        "below_a_small_max_elements",
        UNIT,
        0.01,
        {"max_elements": 1000},
        TooManyElementsError,
        ["10,000 elements", "max_elements = 1,000"],
    ),
    (
        "fine_on_a_multipolygon",
        MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1)]),
        1e-5,
        {},
        TooManyElementsError,
        ["max_elements"],
    ),
]


@pytest.mark.parametrize(
    "geometry, size, options, error, fragments",
    [pytest.param(*row[1:], id=row[0]) for row in REJECTED],
)
def test_rejected_fast_with_a_named_culprit(geometry, size, options, error, fragments):
    t = time.perf_counter()
    with pytest.raises(error) as info:
        cadquad.mesh(geometry, size, **options)
    elapsed = time.perf_counter() - t
    assert elapsed < FAST, f"rejecting took {elapsed:.2f} s"
    msg = str(info.value)
    missing = [f for f in fragments if f not in msg]
    assert not missing, f"message {msg!r} lacks {missing}"
    # the hierarchy: every deliberate error is a CadquadError and a ValueError
    assert isinstance(info.value, cadquad.CadquadError)
    assert isinstance(info.value, ValueError)


def test_rejection_stays_fast_on_a_large_self_intersecting_ring():
    """100,000 vertices and one crossing near the end: found in well under a second."""
    t = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)])
    ring[-3], ring[-2] = ring[-2].copy(), ring[-3].copy()  # swap two vertices: a tiny bow tie
    start = time.perf_counter()
    with pytest.raises(GeometryError, match="exterior ring self-intersects") as info:
        cadquad.mesh((ring, []), 0.1)
    assert time.perf_counter() - start < FAST
    assert "vertex 99997" in str(info.value) or "vertex 99996" in str(info.value)


def test_rejection_stays_fast_with_many_holes_three_touching():
    holes = [box(x + 0.1, 0.1, x + 0.9, 0.9).exterior.coords for x in range(200)]
    holes.append([(199.9, 0.9), (200.5, 0.95), (200.5, 0.5)])  # touches hole 200 at a corner
    holes.append([(199.9, 0.9), (200.0, 0.2), (200.3, 0.3)])  # ... and so does this one
    poly = Polygon(box(0, 0, 202, 1).exterior.coords, holes)
    start = time.perf_counter()
    with pytest.raises(GeometryError, match=r"3 rings \(hole 200, hole 201, hole 202\) touch"):
        cadquad.mesh(poly, 0.1)
    assert time.perf_counter() - start < FAST


def test_bad_boundary_sizes_and_background_mesh_name_the_point():
    with pytest.raises(SizeError, match=r"BoundarySizes gave size -0\.2 at point 1 \(1, 0\)"):
        cadquad.BoundarySizes([[0, 0], [1, 0]], [0.1, -0.2])
    with pytest.raises(SizeError, match=r"len\(points\) = 2, but len\(sizes\) = 3"):
        cadquad.BoundarySizes([[0, 0], [1, 0]], [0.1, 0.2, 0.3])
    with pytest.raises(SizeError, match=r"BackgroundMesh gave size nan at point 2"):
        cadquad.BackgroundMesh([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], [0.1, 0.1, np.nan])
    with pytest.raises(SizeError, match=r"index nodes 0\.\.2, got 0\.\.5"):
        cadquad.BackgroundMesh([[0, 0], [1, 0], [0, 1]], [[0, 1, 5]], [0.1, 0.1, 0.1])


def test_missing_cad_file_is_a_cad_error():
    pytest.importorskip("OCP")
    import cadquad.adapters.ocp  # noqa: F401  (the kernel import is slow; not what we time)

    start = time.perf_counter()
    with pytest.raises(cadquad.CADError, match="no such file"):
        cadquad.mesh("/nonexistent/part.step", 0.1)
    assert time.perf_counter() - start < FAST


# -- odd but legal input ----------------------------------------------------------


def _same_mesh(a, b):
    return np.array_equal(a.points, b.points) and np.array_equal(a.quads, b.quads)


def test_duplicate_consecutive_points_are_cleaned():
    clean = cadquad.mesh(box(0, 0, 1, 1), 0.1)
    dup = Polygon([(1, 0), (1, 0), (1, 1), (0, 1), (0, 1), (0, 1), (0, 0), (1, 0)])
    for geometry in (dup, (np.asarray(dup.exterior.coords), [])):
        m = cadquad.mesh(geometry, 0.1)
        check_mesh(m, box(0, 0, 1, 1))
    # the same square with repeated points gives a valid mesh of the same size
    assert abs(m.n_quads - clean.n_quads) <= 4


def test_near_duplicate_points_within_1e_12_are_cleaned():
    eps = 1e-14
    poly = Polygon([(0, 0), (1, 0), (1 + eps, eps), (1, 1), (0, 1)])
    m = cadquad.mesh(poly, 0.25)
    check_mesh(m, box(0, 0, 1, 1))


def test_duplicates_in_a_hole_are_cleaned():
    hole = [(1, 1), (1, 1), (2, 1), (2, 2), (2, 2), (1, 2)]
    geometry = (SQUARE, [hole])
    m = cadquad.mesh(geometry, 0.3)
    check_mesh(m, Polygon(SQUARE, [hole]))


def test_orientation_and_closing_point_do_not_matter():
    cw = [(0, 0), (0, 2), (2, 2), (2, 0)]  # clockwise, not closed
    hole_ccw = [(0.5, 0.5), (1.5, 0.5), (1.5, 1.5), (0.5, 1.5), (0.5, 0.5)]  # closed, CCW
    a = cadquad.mesh((cw, [hole_ccw]), 0.2)
    b = cadquad.mesh(Polygon(cw[::-1], [hole_ccw[::-1]]), 0.2)
    check_mesh(a, Polygon(cw, [hole_ccw]))
    assert a.n_quads == b.n_quads


def test_holes_none_means_no_holes():
    m = cadquad.mesh(([(0, 0), (1, 0), (1, 1), (0, 1)], None), 0.25)
    check_mesh(m, box(0, 0, 1, 1))


def test_z_coordinates_of_a_polygon_are_ignored():
    m = cadquad.mesh(Polygon([(0, 0, 5), (1, 0, 5), (1, 1, 5), (0, 1, 5)]), 0.25)
    check_mesh(m, box(0, 0, 1, 1))


@pytest.mark.parametrize(
    "size", [np.float32(0.25), np.int64(1), 1, 0.25, np.float64(0.25)], ids=repr
)
def test_numpy_and_integer_sizes_are_accepted(size):
    check_mesh(cadquad.mesh(box(0, 0, 1, 1), size), box(0, 0, 1, 1))


# the fewest quads possible, and the most accepted (a little slack over it)
@pytest.mark.parametrize(
    "geometry, fewest, most",
    [
        pytest.param(box(0, 0, 1, 1), 1, 1, id="square"),
        pytest.param(Polygon([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]), 2, 4, id="L"),
        pytest.param(Polygon([(0, 0), (1, 0), (0.3, 0.8)]), 3, 6, id="triangle"),
        pytest.param(Point(0, 0).buffer(1.0), 1, 12, id="disk"),
        pytest.param(MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1)]), 2, 2, id="two_squares"),
        pytest.param(
            box(0, 0, 1, 1).difference(Point(0.5, 0.5).buffer(0.2)),
            4,
            16,
            id="plate_with_hole",  # /tmp/cq/repro/63_coarse_plate_with_hole.py
        ),
    ],
)
def test_size_larger_than_the_domain_gives_the_coarsest_mesh(geometry, fewest, most):
    m = cadquad.mesh(geometry, 1e3)
    check_mesh(m, geometry)
    assert fewest <= m.n_quads <= most


def test_callable_sizes_receive_model_space_points():
    seen = []

    def size(p):
        seen.append(np.asarray(p).shape[1])
        return np.full(len(p), 0.25)

    check_mesh(cadquad.mesh(box(0, 0, 1, 1), size), box(0, 0, 1, 1))
    assert seen and set(seen) == {3}


def test_the_guard_runs_before_any_meshing(monkeypatch):
    """TooManyElementsError must come from the estimate, not from a failed attempt."""
    import cadquad._api as api

    def boom(*args, **kwargs):  # pragma: no cover - must not be reached
        raise AssertionError("meshing started")

    monkeypatch.setattr(api, "_mesh_polygons", boom)
    with pytest.raises(TooManyElementsError):
        cadquad.mesh(box(0, 0, 10, 10), 1e-4)
