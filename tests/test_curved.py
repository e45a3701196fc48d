"""Curved faces (issue 14): flattenings, closed shells, seams, poles, apexes."""

import warnings

import numpy as np
import pytest

import cadquad
from cadquad._surface import ArcLength, Conformal, FlatSize, PolarArcLength, Unrolled

FRAME = (np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))


def _jacobian(smap, xy, eps=1e-6):
    """d(model point)/d(flat point) by central differences, (K, 3, 2)."""
    cols = []
    for d in (np.array([eps, 0.0]), np.array([0.0, eps])):
        cols.append((smap._model(*smap.uv(xy + d).T) - smap._model(*smap.uv(xy - d).T)) / (2 * eps))
    return np.stack(cols, axis=2)


def _metric(smap, xy):
    J = _jacobian(smap, xy)
    return np.einsum("kia,kib->kab", J, J)


def _flat_points(smap, n=40, seed=1):
    rng = np.random.default_rng(seed)
    u0, u1 = smap.u_mid - 0.4 * smap.u_span, smap.u_mid + 0.4 * smap.u_span
    v0, v1 = smap.v[0] + 0.1 * np.ptp(smap.v), smap.v[-1] - 0.1 * np.ptp(smap.v)
    uv = np.column_stack([rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)])
    return smap.flat(uv), uv


# -- the flattenings, without a CAD kernel ----------------------------------------------
def test_cylinder_and_cone_unroll_isometrically():
    v = np.array([0.0, 2.0])
    cyl = Unrolled("cylinder", FRAME, v, np.full(2, 0.7), v, (0.0, 2 * np.pi))
    # a cone of half-angle 30 degrees: rho = 1 - v sin(30), z = v cos(30)
    # (a part of it: all the way round its apex the sector is opened, see below)
    cone = Unrolled("cone", FRAME, v, 1.0 - 0.5 * v, np.sqrt(3) / 2 * v, (0.0, 1.5 * np.pi))
    for smap in (cyl, cone):
        assert smap.isometric
        xy, uv = _flat_points(smap)
        assert np.allclose(smap.uv(xy), uv, atol=1e-12)
        G = _metric(smap, xy)
        assert np.allclose(G, np.eye(2), atol=1e-6)  # lengths and angles are the part's
        assert np.allclose(smap.scale(xy), 1.0)
    assert cyl.layout == "strip" and cone.layout == "sector"
    # the cone's apex (v = 2, rho = 0) is one point: the origin
    assert np.allclose(cone.flat(np.array([[0.3, 2.0], [4.0, 2.0]])), 0.0, atol=1e-12)


def test_a_whole_cone_is_opened_at_its_apex_and_stays_conformal():
    v = np.array([0.0, 2.0])
    cone = Unrolled("cone", FRAME, v, 1.0 - 0.5 * v, np.sqrt(3) / 2 * v, (0.0, 2 * np.pi))
    assert cone.layout == "sector (power map)" and not cone.isometric
    assert np.isclose(cone.k * 2 * np.pi, 1.5 * np.pi)  # three quads' room at the apex
    xy, _ = _flat_points(cone)
    G = _metric(cone, xy)
    s = cone.scale(xy)
    # conformal: the metric is isotropic; the scale (for sizes) follows it to the
    # tables' resolution wherever it is not held (toward the apex it is capped)
    assert np.abs(G[:, 0, 0] / G[:, 1, 1] - 1).max() < 1e-2  # (a 513-row table)
    assert np.abs(G[:, 0, 1] / G[:, 0, 0]).max() < 1e-2
    held = np.isclose(s, s.max())
    assert (~held).any()
    assert np.abs(G[~held] / s[~held, None, None] ** 2 - np.eye(2)).max() < 1e-2


def test_a_shallow_cone_is_closed_by_the_power_map_and_stays_conformal():
    v = np.array([0.0, 1.0])
    s80 = np.sin(np.radians(80))
    cone = Unrolled("cone", FRAME, v, 0.2 + s80 * v, np.cos(np.radians(80)) * v, (0.0, 2 * np.pi))
    assert not cone.isometric and cone.layout == "sector (power map)"
    assert cone.k * 2 * np.pi <= 1.5 * np.pi + 1e-12
    xy, _ = _flat_points(cone)
    G = _metric(cone, xy)
    s = cone.scale(xy)
    assert np.abs(G / s[:, None, None] ** 2 - np.eye(2)).max() < 1e-3


def test_torus_and_sphere_cap_are_conformal_with_the_scale_they_report():
    v = np.linspace(-np.pi, np.pi, 1025)
    torus = Conformal("torus", FRAME, v, 2.0 + 0.5 * np.cos(v), 0.5 * np.sin(v), (0, 2 * np.pi))
    assert torus.layout == "strip"
    vs = np.linspace(0.0, np.pi / 2, 2049)  # a hemisphere: its pole at v = pi / 2
    cap = Conformal("sphere", FRAME, vs, np.cos(vs), np.sin(vs), (0, 2 * np.pi))
    assert cap.layout == "polar" and cap.k < 1  # its seam does not close on itself
    assert np.allclose(cap.flat(np.array([[0.0, np.pi / 2], [4.0, np.pi / 2]])), 0.0)
    for smap in (torus, cap):
        xy, _ = _flat_points(smap)
        G = _metric(smap, xy)
        s = smap.scale(xy)
        # a conformal map: the metric is the scale squared times the identity
        # (up to the tables' resolution)
        assert np.abs(G / s[:, None, None] ** 2 - np.eye(2)).max() < 5e-3
    vv = np.linspace(-np.pi / 2, np.pi / 2, 4097)  # a whole sphere: both poles
    ball = Conformal("sphere", FRAME, vv, np.cos(vv), np.sin(vv), (0, 2 * np.pi))
    assert ball.layout == "lens"
    poles = ball.flat(np.array([[0.3, -np.pi / 2], [2.0, -np.pi / 2], [1.0, np.pi / 2]]))
    assert np.allclose(poles, [[-ball.l0, 0], [-ball.l0, 0], [ball.l0, 0]], atol=1e-12)
    xy, uv = _flat_points(ball)
    assert np.allclose(ball.uv(xy), uv, atol=1e-9)
    G = _metric(ball, xy)
    s = ball.scale(xy)
    assert np.abs(G / s[:, None, None] ** 2 - np.eye(2)).max() < 5e-3


def test_arc_length_flattening_of_an_extrusion_is_isometric():
    # a sine curve extruded along z: |S_u| depends on u only, S_u . S_v = 0
    u, v = np.linspace(0, 3, 17), np.linspace(0, 1, 17)
    U, V = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([U, np.sin(U), V], axis=2)
    du = np.stack([np.ones_like(U), np.cos(U), np.zeros_like(U)], axis=2)
    dv = np.stack([np.zeros_like(U), np.zeros_like(U), np.ones_like(U)], axis=2)
    smap = ArcLength("extrusion", u, v, pts, du, dv)
    assert smap.distortion < 1 + 1e-9
    # X(u) is the curve's arc length (trapezoid of |S_u| on the grid)
    exact = np.trapezoid(np.hypot(1, np.cos(np.linspace(0, 3, 4001))), np.linspace(0, 3, 4001))
    assert abs(smap.X[-1] - exact) < 5e-3 * exact
    # a skewed grid is reported as distorted
    skew = ArcLength("bspline", u, v, pts, du, dv + 0.8 * du)
    assert skew.distortion > 1.5


def test_flat_size_divides_the_model_size_by_the_scale():
    v = np.linspace(-np.pi, np.pi, 1025)
    torus = Conformal("torus", FRAME, v, 2.0 + 0.5 * np.cos(v), 0.5 * np.sin(v), (0, 2 * np.pi))
    xy, _ = _flat_points(torus, 10)
    fs = FlatSize(0.1, torus)
    got = fs(np.column_stack([xy, np.zeros(len(xy))]))
    assert np.allclose(got * torus.scale(xy), 0.1)
    import pickle

    assert np.allclose(pickle.loads(pickle.dumps(fs))(np.column_stack([xy, 0 * xy[:, 0]])), got)


# -- closed solids: closed, outward, all-quad shells ------------------------------------
def _shell(m):
    """(free edges, directed edges walked twice, enclosed volume)."""
    P, Q = np.asarray(m.points), np.asarray(m.quads)
    e = np.concatenate([Q[:, [0, 1]], Q[:, [1, 2]], Q[:, [2, 3]], Q[:, [3, 0]]])
    _, cnt = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    _, dcnt = np.unique(e, axis=0, return_counts=True)
    a, b, c, d = (P[Q[:, k]] for k in range(4))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) + np.einsum("ij,ij->i", a, np.cross(c, d))
    return int((cnt == 1).sum()), int((cnt > 2).sum()) + int((dcnt > 1).sum()), vol.sum() / 6


def _cad_volume(shape):
    from cadquad.adapters.ocp import as_shape
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    g = GProp_GProps()
    BRepGProp.VolumeProperties_s(as_shape(shape), g)
    return g.Mass()


def _solids():
    cq = pytest.importorskip("cadquery")
    return {
        "cylinder": (cq.Workplane().cylinder(2, 1), 0.2, {"cylinder"}),
        "cone with apex": (cq.Solid.makeCone(1, 0, 2), 0.2, {"cone"}),
        "hemisphere (pole)": (cq.Workplane().sphere(1).split(keepTop=True), 0.2, {"sphere"}),
        "torus": (cq.Solid.makeTorus(2, 0.5), 0.2, {"torus"}),
        "filleted box": (
            cq.Workplane().box(2, 2, 1).edges().fillet(0.3),
            0.1,
            {"cylinder", "sphere"},
        ),
        "drilled, filleted plate": (
            cq.Workplane().box(3, 2, 0.5).faces(">Z").workplane().hole(0.8).edges("|Z").fillet(0.2),
            0.12,
            {"cylinder"},
        ),
    }


@pytest.mark.parametrize(
    "name",
    [
        "cylinder",
        "cone with apex",
        "hemisphere (pole)",
        "torus",
        "filleted box",
        "drilled, filleted plate",
    ],
)
def test_a_closed_solid_gives_a_closed_outward_quad_shell(name):
    shape, h, kinds = _solids()[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing skipped, nothing repaired
        m = cadquad.mesh(shape, size=h)
    assert not m.skipped_faces and not m.failed_faces
    assert kinds <= {fm.surface for fm in m.faces.values()}
    free, twice, vol = _shell(m)
    assert free == 0 and twice == 0  # watertight, every edge walked both ways once
    cad = _cad_volume(shape)
    # inscribed facets lose at most the chord error: about (h / R)^2 / 8 per curvature
    # (inscribed facets lose volume on a convex face, add it in a bore)
    assert vol > 0 and abs(vol - cad) < 0.04 * cad
    q = cadquad.quality(m)
    assert q.inverted == 0 and q.sj_min > 0.5
    # quads face out of the solid: their corners' normal agrees with the surface's
    P = np.asarray(m.points)
    for fm in m.faces.values():
        Q = P[fm.nodes[fm.quads]]
        n = np.cross(Q[:, 2] - Q[:, 0], Q[:, 3] - Q[:, 1])
        assert (np.einsum("ij,ij->i", n, fm.normals()) > 0).all()


def test_interior_nodes_lie_on_the_surface_and_seam_nodes_are_shared():
    cq = pytest.importorskip("cadquery")
    m = cadquad.mesh(cq.Workplane().cylinder(2, 0.6), size=0.15)
    (fid,) = [f for f, fm in m.faces.items() if fm.surface == "cylinder"]
    fm = m.faces[fid]
    P = np.asarray(m.points)[fm.nodes]
    assert np.abs(np.hypot(P[:, 0], P[:, 1]) - 0.6).max() < 1e-12
    # the seam's nodes are the face's twice (both sides, two u), each one global node
    ids, counts = np.unique(fm.nodes, return_counts=True)
    seam = ids[counts == 2]
    assert len(seam) >= 2 and counts.max() == 2
    for g in seam:
        us = fm.uv[fm.nodes == g, 0]
        assert np.isclose(abs(us[0] - us[1]), 2 * np.pi)
    assert fm.flattening == "strip" and fm.distortion == 1.0


def test_cone_apex_is_one_node_without_a_zero_length_edge():
    cq = pytest.importorskip("cadquery")
    m = cadquad.mesh(cq.Solid.makeCone(1, 0, 2), size=0.25)
    P, Q = np.asarray(m.points), np.asarray(m.quads)
    apex = np.flatnonzero(np.linalg.norm(P - [0, 0, 2], axis=1) < 1e-9)
    assert len(apex) == 1
    e = np.linalg.norm(P[Q] - P[np.roll(Q, -1, axis=1)], axis=2)
    assert e.min() > 0.05
    # a fan at the apex: its corners share the cone's total angle there, 2 pi sin(a)
    assert 2 <= (Q == apex[0]).any(axis=1).sum() <= 4


def test_a_whole_sphere_is_one_closed_shell_with_a_node_at_each_pole():
    cq = pytest.importorskip("cadquery")
    ball = cq.Workplane().sphere(1)
    m = cadquad.mesh(ball, size=0.15)
    (fm,) = m.faces.values()
    assert fm.surface == "sphere" and fm.flattening == "lens"
    free, twice, vol = _shell(m)
    assert free == 0 and twice == 0 and abs(vol - 4 / 3 * np.pi) < 0.03 * 4 / 3 * np.pi
    P = np.asarray(m.points)
    for z in (-1.0, 1.0):
        assert (np.linalg.norm(P - [0, 0, z], axis=1) < 1e-9).sum() == 1
    assert cadquad.quality(m).sj_min > 0.4


def test_attach_writes_curved_faces_too():
    cq = pytest.importorskip("cadquery")
    from cadquad.adapters.ocp import attach

    part = cq.Workplane().box(3, 2, 1).faces(">Z").workplane().hole(0.8).edges("|Z").fillet(0.2)
    m = cadquad.mesh(part, size=0.15)
    attach(part, m)
    _, tris = part.val().tessellate(0.01)
    assert len(tris) == 2 * len(m.quads)


def _bd_solids():
    bd = pytest.importorskip("build123d")
    box = bd.Box(3, 2, 1) - bd.Cylinder(0.4, 2)
    return {
        "bd cylinder": (bd.Cylinder(0.8, 2), 0.2),
        "bd cone": (bd.Cone(1.0, 0.3, 1.5), 0.2),
        "bd torus": (bd.Torus(2, 0.5), 0.2),
        "bd drilled, filleted box": (bd.fillet(box.edges().filter_by(bd.Axis.Z), 0.2), 0.12),
    }


@pytest.mark.parametrize("name", ["bd cylinder", "bd cone", "bd torus", "bd drilled, filleted box"])
def test_build123d_solids_give_closed_shells(name):
    """The same through build123d (OCP 7.9 with build123d 0.12, OCP 8 with 0.13)."""
    shape, h = _bd_solids()[name]
    m = cadquad.mesh(shape, size=h)
    assert not m.skipped_faces and not m.failed_faces
    free, twice, vol = _shell(m)
    assert free == 0 and twice == 0
    cad = _cad_volume(shape)
    assert vol > 0 and abs(vol - cad) < 0.04 * cad
    assert cadquad.quality(m).sj_min > 0.4


@pytest.mark.parametrize("serendipity", [True, False])
def test_second_order_nodes_of_curved_faces_lie_on_the_surface(serendipity):
    cq = pytest.importorskip("cadquery")
    m = cadquad.mesh(cq.Workplane().cylinder(2, 0.6), size=0.2, order=2, serendipity=serendipity)
    (fid,) = [f for f, fm in m.faces.items() if fm.surface == "cylinder"]
    E = np.asarray(m.elements)[np.asarray(m.face_ids) == fid]
    assert E.shape[1] == (8 if serendipity else 9)
    P = np.asarray(m.points)[np.unique(E)]
    assert np.abs(np.hypot(P[:, 0], P[:, 1]) - 0.6).max() < 1e-12  # mid-side and centre too
    q = cadquad.quality(m)
    assert m.moved_mid_nodes == 0 and q.jacobian_ratio_min > 0.2


def test_polar_arc_length_around_a_pole_of_a_parametric_surface():
    # a sphere octant seen as any parametric surface: pole along v = v0
    u = np.linspace(0.0, np.pi / 2, 17)
    v = np.linspace(-np.pi / 2, 0.0, 17)
    U, V = np.meshgrid(u, v, indexing="ij")
    pts = np.stack([np.cos(V) * np.cos(U), np.cos(V) * np.sin(U), np.sin(V)], axis=2)
    du = np.stack([-np.cos(V) * np.sin(U), np.cos(V) * np.cos(U), 0 * U], axis=2)
    dv = np.stack([-np.sin(V) * np.cos(U), -np.sin(V) * np.sin(U), np.cos(V)], axis=2)
    smap = PolarArcLength("bspline", u, v, pts, du, dv, "v0")
    # the pole is the origin; the directions leaving it turn by the octant's 90 degrees
    assert np.allclose(smap.flat(np.array([[0.1, -np.pi / 2], [1.4, -np.pi / 2]])), 0.0)
    assert np.isclose(np.ptp(smap.phi), np.pi / 2, rtol=5e-3)  # (chords of the first ring)
    uv = np.array([[0.3, -1.0], [1.2, -0.2], [0.8, -0.6]])
    assert np.allclose(smap.uv(smap.flat(uv)), uv, atol=1e-9)
    assert smap.distortion < 1.6  # the octant's equator is pi/2 long, its radius pi/2 too


def test_a_part_with_b_spline_poles_is_meshed_closed():
    """b3d_key_cap (build123d's key cap example): four rounded corners are B-spline
    octants with a pole, two B-spline faces have a degenerated edge at a box corner."""
    from pathlib import Path

    step = Path(__file__).parents[1] / "benchmarks" / "extra-step" / "b3d_key_cap.step"
    pytest.importorskip("OCP")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a face is repaired once
        m = cadquad.mesh(step, size=0.447)
    assert not m.skipped_faces and not m.failed_faces
    assert sum(f.flattening == "polar arc length" for f in m.faces.values()) == 4
    free, twice, vol = _shell(m)
    assert free == 0 and twice == 0 and vol > 0
    assert cadquad.quality(m).sj_min > 0.4


@pytest.mark.parametrize("seed", range(3))
def test_random_primitives_give_valid_closed_shells(seed):
    """Cylinders, cones (with and without apex), tori, spheres, filleted, drilled and
    chamfered boxes of random proportions, at random sizes (8 to 40 per diagonal)."""
    bd = pytest.importorskip("build123d")
    rng = np.random.default_rng(seed)
    made = [
        bd.Cylinder(rng.uniform(0.2, 2), rng.uniform(0.1, 3)),
        bd.Cone(
            rng.uniform(0.3, 2), rng.choice([0.0, rng.uniform(0.05, 1.5)]), rng.uniform(0.2, 3)
        ),
        bd.Torus(2.0, rng.uniform(0.2, 1.5)),
        bd.Sphere(rng.uniform(0.2, 2)),
    ]
    b = bd.Box(*rng.uniform(1, 3, 3))
    small = min(b.bounding_box().size)
    made += [
        bd.fillet(b.edges(), 0.45 * small * rng.uniform(0.1, 1)),
        b - bd.Cylinder(rng.uniform(0.05, 0.45) * small, 10),
        bd.chamfer(b.edges(), 0.3 * small * rng.uniform(0.1, 1)),
    ]
    for shape in made:
        h = shape.bounding_box().diagonal / rng.uniform(8, 40)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # local repairs are logged as warnings
            m = cadquad.mesh(shape, size=h)
        assert not m.skipped_faces and not m.failed_faces
        free, twice, vol = _shell(m)
        assert free == 0 and twice == 0 and vol > 0
        assert cadquad.quality(m).inverted == 0


def test_warp_angle_is_reported_per_quad_and_in_the_quality_table():
    cq = pytest.importorskip("cadquery")
    from cadquad._export._cells import cell_quality

    flat = cadquad.mesh(cq.Workplane().box(2, 2, 1), size=0.25)
    assert cadquad.quality(flat).warp_max < 1e-9  # planar faces: flat quads
    # a free (unstructured) mesh on a sphere cap has warped quads
    m = cadquad.mesh(cq.Workplane().sphere(1).split(keepTop=True), size=0.3)
    q = cadquad.quality(m)
    warp = cell_quality(m)["warp_angle"]
    assert len(warp) == m.n_quads and np.isclose(warp.max(), q.warp_max)
    assert 0 < q.warp_max < 45
    assert "warp angle max" in str(q)
