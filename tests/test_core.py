"""The core mesher: criteria against hand-computed values, stages, and invariants
on the domain catalogue."""

from __future__ import annotations

import numpy as np
import pytest
from domains import CATALOGUE
from shapely import affinity
from shapely.geometry import Point, Polygon, box

import cadquad
from cadquad._boundary import inverse_size_integral, place_by_size
from cadquad._geom2d import corner_jacobians
from cadquad._makeup import make_up
from cadquad._objective import (
    closure_angle,
    length_ratio,
    node_score,
    placement_error,
    splitting_angle,
    structuring_index,
    symmetry,
)
from cadquad._smooth import smooth_points

PI = np.pi


# -- the objective, eq. (1)-(10), by hand -----------------------------------------
def test_splitting_angle_bisecting_two_straight_nodes_is_zero():
    # a line perpendicular to two straight boundary runs bisects both angles
    assert splitting_angle(PI / 2, PI / 2, PI / 2, PI / 2) == pytest.approx(0.0)


def test_splitting_angle_acute_corners_score_one():
    # eq. (2) case 1: both angles below pi/2
    assert splitting_angle(0.3, 0.5, 0.2, 0.4) == pytest.approx(1.0)


def test_splitting_angle_psi_eq3():
    # both sums above 2pi/3: phi = psi = (|a1-a2| + |a3-a4|) / (sum of all)
    a1, a2, a3, a4 = 1.0, 1.4, 1.2, 1.8
    expect = (0.4 + 0.6) / (2.4 + 3.0)
    assert splitting_angle(a1, a2, a3, a4) == pytest.approx(expect)


def test_splitting_angle_transition_eq4():
    # first sum 7pi/12 (zeta1 = 0.5), second pi bisected unevenly (zeta2 = 1)
    a1, a2 = 7 * PI / 24, 7 * PI / 24
    a3, a4 = PI / 3, 2 * PI / 3
    psi = (0 + PI / 3) / (7 * PI / 12 + PI)
    z = 0.5
    assert splitting_angle(a1, a2, a3, a4) == pytest.approx((1 - z) + z * psi)


def test_splitting_angle_is_continuous_at_the_case_limits():
    eps = 1e-9
    for s in (PI / 2, 2 * PI / 3):
        lo = splitting_angle((s - eps) / 2, (s - eps) / 2, 1.5, 1.2)
        hi = splitting_angle((s + eps) / 2, (s + eps) / 2, 1.5, 1.2)
        assert lo == pytest.approx(hi, abs=1e-6)


def test_closure_angle_eq10():
    assert closure_angle(PI / 2, PI / 2, PI / 2, PI / 2) == pytest.approx(0.0)
    expect = (PI / 4 + PI / 4 + PI / 2) / (2 * PI)
    assert closure_angle(PI / 4, PI / 4, PI / 2, PI) == pytest.approx(expect)


def test_structuring_index_table1():
    theta = np.array([PI, PI, PI, PI, PI, PI / 3, PI / 3, PI])
    initial = np.array([False, False, False, False, False, True, False, True])
    elems = np.array([3, 4, 5, 6, 9, 4, 4, 2])
    got = node_score(theta, initial, elems)
    np.testing.assert_allclose(got, [5.6, 4.0, 36.0, 60.0, 80.0, 100.0, 80.0, 4.0])
    assert structuring_index(4.0, 5.6) == pytest.approx(9.6 / 200)


def test_placement_length_symmetry_criteria():
    assert placement_error(3.4, 4) == pytest.approx(0.6)  # eq. (6)
    assert length_ratio(0.5, 2.0) == pytest.approx(0.25)  # eq. (8)
    assert symmetry(1.0, 3.0) == pytest.approx(0.5)  # eq. (9)


# -- node placement, eq. (11)-(14), (25)-(27) ---------------------------------------
def test_nstar_closed_form_matches_quadrature():
    s = np.array([0.0, 1.0])
    h = np.array([0.1, 0.3])
    # eq. (26): L / (h1 - h0) ln(h1 / h0)
    assert inverse_size_integral(s, h)[-1] == pytest.approx(1 / 0.2 * np.log(3))
    xs = np.linspace(0, 1, 200001)
    numeric = np.trapezoid(1 / (0.1 + 0.2 * xs), xs)
    assert inverse_size_integral(s, h)[-1] == pytest.approx(numeric, rel=1e-8)


def test_place_by_size_equidistributes_inverse_size():
    s = np.array([0.0, 0.4, 1.0])
    h = np.array([0.05, 0.2, 0.1])
    sk = place_by_size(s, h, 9)
    assert sk[0] == 0.0 and sk[-1] == 1.0
    fine = np.linspace(0, 1, 400001)
    hf = np.interp(fine, s, h)
    F = np.concatenate([[0], np.cumsum(np.diff(fine) / (0.5 * (hf[1:] + hf[:-1])))])
    Fk = np.interp(sk, fine, F)
    np.testing.assert_allclose(np.diff(Fk), F[-1] / 9, rtol=1e-6)  # eq. (14)


# -- stages ---------------------------------------------------------------------------
def test_make_up_eliminates_a_valence_two_node():
    # two quads that share two edges at an interior node 4 (a "doublet")
    P = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1.2, 1.2]], dtype=float)
    Q = np.array([[4, 0, 1, 2], [4, 2, 3, 0]])
    fixed = np.array([True, True, True, True, False])
    P2, Q2, h2, f2 = make_up(P, Q, np.ones(5), fixed)
    assert len(Q2) == 1 and len(P2) == 4
    assert sorted(Q2[0].tolist()) == [0, 1, 2, 3]


def test_smoothing_untangles_and_keeps_boundary():
    # 3x3 grid with the centre nodes pushed to make inverted quads
    g = np.linspace(0, 1, 4)
    X, Y = np.meshgrid(g, g)
    P = np.column_stack([X.ravel(), Y.ravel()])
    quads = np.array(
        [
            [r * 4 + c, r * 4 + c + 1, (r + 1) * 4 + c + 1, (r + 1) * 4 + c]
            for r in range(3)
            for c in range(3)
        ]
    )
    fixed = np.ones(16, dtype=bool)
    fixed[[5, 6, 9, 10]] = False
    P[5] = [0.8, 0.8]  # tangles the mesh
    assert (corner_jacobians(P, quads) <= 0).any()
    out = smooth_points(P, quads, fixed, np.full(16, 1 / 3))
    assert (corner_jacobians(out, quads) > 0.9).all()
    np.testing.assert_array_equal(out[fixed], P[fixed])


# -- the public contract -----------------------------------------------------------------
def test_contract_shapes_dtypes_orientation():
    plate = box(0, 0, 2, 1).difference(Point(0.6, 0.5).buffer(0.15))
    mesh = cadquad.mesh(plate, size=0.05)
    assert mesh.points.dtype == np.float64 and mesh.points.shape[1] == 3
    assert mesh.quads.dtype == np.int64 and mesh.quads.shape[1] == 4
    assert mesh.face_ids.dtype == np.int64 and (mesh.face_ids == 0).all()
    assert (mesh.points[:, 2] == 0).all()
    sj = corner_jacobians(mesh.points, mesh.quads)
    assert (sj > 0).all()  # counter-clockwise seen from +z
    assert not mesh.points.flags.writeable  # immutable


def test_unit_square_is_structured():
    mesh = cadquad.mesh(box(0, 0, 1, 1), size=0.1)
    q = cadquad.quality(mesh)
    assert mesh.n_quads == 100
    assert q.sj_min > 0.999 and q.irregular_fraction == 0.0


def _check_invariants(mesh, geom):
    P = mesh.points[:, :2]
    sj = corner_jacobians(P, mesh.quads)
    assert (sj > 0).all(), f"inverted corner, min SJ {sj.min()}"
    Q = P[mesh.quads]
    x, y = Q[..., 0], Q[..., 1]
    area = 0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum()
    # no gap and no overlap: the quads' area is the area enclosed by the mesh's
    # boundary edges (each oriented as in its quad) ...
    e = np.concatenate([mesh.quads[:, [k, (k + 1) % 4]] for k in range(4)])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = e[cnt[inv] == 1]
    enclosed = 0.5 * np.sum(P[b[:, 0], 0] * P[b[:, 1], 1] - P[b[:, 1], 0] * P[b[:, 0], 1])
    assert area == pytest.approx(enclosed, rel=1e-12)
    # ... which is the domain up to the chords of resampled curves
    tol = 1e-9 if name_is_polygonal(geom) else 0.05
    assert area == pytest.approx(geom.area, rel=tol)
    bnd = geom.boundary
    import shapely

    d = shapely.distance(shapely.points(P[mesh.boundary]), bnd)
    assert d.max() < 1e-9 * max(geom.bounds[2] - geom.bounds[0], 1)
    # every edge used by one quad (boundary) or two (interior), nothing else
    e = np.sort(np.concatenate([mesh.quads[:, [k, (k + 1) % 4]] for k in range(4)]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert set(counts.tolist()) <= {1, 2}


def name_is_polygonal(geom) -> bool:
    """True when every vertex is a corner (no curve given as a dense polyline)."""
    from cadquad._boundary import corner_indices

    rings = (
        [geom.exterior, *geom.interiors]
        if geom.geom_type == "Polygon"
        else [r for p in geom.geoms for r in (p.exterior, *p.interiors)]
    )
    return all(
        len(corner_indices(np.asarray(r.coords)[:-1], np.deg2rad(30))) == len(r.coords) - 1
        for r in rings
    )


FAST = [n for n in CATALOGUE if n.endswith("_coarse")]


@pytest.mark.parametrize("name", FAST)
def test_catalogue_invariants(name):
    d = CATALOGUE[name]
    mesh = cadquad.mesh(d.geometry, d.size)
    _check_invariants(mesh, d.geometry)
    q = cadquad.quality(mesh)
    assert q.sj_min > 0.15, q
    assert q.sj_mean > 0.6, q


def _mirror_fraction(mesh, h):
    """Largest fraction of nodes with a mirror image within h/10 about a symmetry axis."""
    P = mesh.points[:, :2]
    mirrors = [np.c_[1 - P[:, 0], P[:, 1]], np.c_[P[:, 0], 1 - P[:, 1]], P[:, ::-1]]
    best = 0.0
    for M in mirrors:
        d = np.sqrt(((M[:, None, :] - P[None, :, :]) ** 2).sum(-1)).min(1)
        best = max(best, float(np.mean(d < 0.1 * h)))
    return best


@pytest.mark.parametrize(
    "options, at_least",
    [
        ({"lookahead": False, "glide": False, "retry_weights": ()}, 0.95),
        ({"glide": False}, 0.9),
        ({}, 0.8),
    ],
)
def test_rotated_squares_uniform_is_nearly_symmetric(options, at_least):
    """The paper (Fig. 8a): a symmetric domain with uniform size gives a symmetric mesh.

    cadquad's bridge to the hole and the Gauss-Seidel smoothing break exact
    symmetry; with the paper's make-up we require that nearly every node has
    a mirror image within a tenth of an element about one of the domain's
    symmetry axes. The clean-ups beyond the paper act on the small
    asymmetries the splitter leaves and make more (measured: 96.3 % of nodes
    mirrored with the paper's make-up, 93.4 % with the two-move clean-up,
    84.1 % with the glide too, which takes the irregular nodes from 4.3 % to
    3.1 %). Mirror-image pairs glide alike (``_glide``'s tie-breaks): the
    rail example's foot stays fully symmetric.
    """
    outer = box(0, 0, 1, 1)
    inner = affinity.rotate(box(0.3, 0.3, 0.7, 0.7), 45)
    h = 0.02
    mesh = cadquad.mesh(outer.difference(inner), size=h, **options)
    assert _mirror_fraction(mesh, h) > at_least


def test_graded_size_is_followed():
    outer = box(0, 0, 1, 1)
    inner = affinity.rotate(box(0.3, 0.3, 0.7, 0.7), 45)
    corner = np.array(inner.exterior.coords[0])

    def size(p):
        return np.minimum(0.008 + 0.25 * np.hypot(*(p[:, :2] - corner).T), 0.05)

    mesh = cadquad.mesh(outer.difference(inner), size=size)
    q = cadquad.quality(mesh)
    assert q.size_in_range > 0.9
    assert q.sj_min > 0.3


def test_background_mesh_interpolates_linearly_and_nearest_outside():
    bg = cadquad.BackgroundMesh([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], [1.0, 2.0, 3.0])
    got = bg(np.array([[0.25, 0.25], [5.0, 0.0]]))
    assert got[0] == pytest.approx(1.0 + 0.25 * 1 + 0.25 * 2)
    assert got[1] == pytest.approx(2.0)  # nearest node (1, 0)


def test_background_mesh_size_field_meshes():
    bg = cadquad.BackgroundMesh(
        [[0, 0], [2, 0], [2, 1], [0, 1]], [[0, 1, 2], [0, 2, 3]], [0.03, 0.12, 0.12, 0.03]
    )
    mesh = cadquad.mesh(box(0, 0, 2, 1), size=bg)
    q = cadquad.quality(mesh)
    assert q.inverted == 0 and q.size_in_range > 0.85


def test_boundary_sizes_option_i():
    poly = Polygon([(0, 0), (2, 0), (2, 1), (0, 1)])
    bs = cadquad.BoundarySizes(np.array(poly.exterior.coords)[:-1], [0.02, 0.1, 0.1, 0.02])
    mesh = cadquad.mesh(poly, size=bs)
    left = mesh.points[:, 0] < 0.1
    right = mesh.points[:, 0] > 1.9
    assert left.sum() > 3 * right.sum()  # finer where the prescribed size is small


def test_too_many_elements_is_refused_before_work():
    with pytest.raises(cadquad.TooManyElementsError, match="about"):
        cadquad.mesh(box(0, 0, 1, 1), size=1e-5)


def test_multipolygon_meshes_each_part():
    g = box(0, 0, 1, 1).union(box(2, 0, 3, 1))
    mesh = cadquad.mesh(g, size=0.25)
    assert mesh.n_quads == 32


def test_thin_rim_gets_one_element_across():
    # a 0.2-wide rim meshed with h = 0.4: the size is capped by the width
    rim = box(0, 0, 4, 3).difference(box(0.2, 0.2, 3.8, 2.8))
    mesh = cadquad.mesh(rim, size=0.4)
    q = cadquad.quality(mesh)
    assert q.inverted == 0 and q.sj_min > 0.5
    # one element across: the requested size at the nodes is capped by the width
    assert mesh.node_sizes.max() <= 0.2 * 1.001


def test_narrow_channel_is_meshed_across():
    from shapely.geometry import LineString

    channel = LineString([(0, 0), (1, 0.3), (2, 0), (3, 0.5)]).buffer(0.03)
    mesh = cadquad.mesh(channel, size=0.1)
    _check_invariants(mesh, channel)


def test_retry_weights_keep_the_better_mesh_and_the_papers_on_ties():
    """Small faces are also meshed with the structure-weighted eq. (1) weights."""
    d = CATALOGUE["rotated_squares_graded"]
    paper = cadquad.mesh(d.geometry, size=d.size, retry_weights=())
    both = cadquad.mesh(d.geometry, size=d.size)
    assert cadquad.quality(both).sj_min > cadquad.quality(paper).sj_min + 0.01  # 0.716 vs 0.666
    # the coarse uniform squares: the variant is not better by 0.01, so the paper's mesh stays
    d = CATALOGUE["rotated_squares_coarse"]
    paper = cadquad.mesh(d.geometry, size=d.size, retry_weights=())
    both = cadquad.mesh(d.geometry, size=d.size)
    np.testing.assert_array_equal(paper.quads, both.quads)
