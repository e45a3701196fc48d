"""Second-order quads (issue 15): node placement on the true curves, validity, export.

Every boundary mid-side node must lie on its curve (the input polyline for
shapely input, the CAD edge for CAD input) within 1e-9 of the part size;
shared edges share their mid-side node; every curved quad has a positive
Jacobian at the 3 x 3 Gauss points and the nodes; and each format's own
reader (gmsh, meshio, scikit-fem) reads the 8- and 9-node quads back.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, box

import cadquad
from cadquad import ExportError
from cadquad._order2 import (
    GAUSS_3X3,
    NODE_COORDS,
    jacobian_dets,
    jacobian_ratio,
    quad_normals,
    shape_gradients,
)

R_HOLE = 0.15


@pytest.fixture(scope="module")
def plate():
    """A 2 x 1 plate with a hole given as a 720-gon."""
    return box(0, 0, 2, 1).difference(Point(0.6, 0.5).buffer(R_HOLE, quad_segs=180))


@pytest.fixture(scope="module")
def plate_mesh(plate):
    return cadquad.mesh(plate, size=0.1)


def dets_everywhere(mesh):
    """det J of every element at the 3 x 3 Gauss points and at its nodes."""
    E = mesh.elements
    xi = np.vstack([GAUSS_3X3, NODE_COORDS[: E.shape[1]]])
    return jacobian_dets(mesh.points[E], quad_normals(mesh), xi)


def test_shape_functions_reproduce_affine_maps():
    rng = np.random.default_rng(1)
    xi = rng.uniform(-1, 1, (7, 2))
    A = np.array([[2.0, 0.3], [-0.4, 1.5]])
    for nodes in (4, 8, 9):
        dx, dy = shape_gradients(xi, nodes)
        np.testing.assert_allclose(dx.sum(1), 0, atol=1e-14)  # partition of unity
        X = NODE_COORDS[:nodes] @ A.T
        np.testing.assert_allclose(dx @ X, np.tile(A[:, 0], (7, 1)), atol=1e-14)
        np.testing.assert_allclose(dy @ X, np.tile(A[:, 1], (7, 1)), atol=1e-14)


@pytest.mark.parametrize("serendipity", [True, False])
def test_elevated_layout_and_back(plate_mesh, serendipity):
    m = plate_mesh
    m2 = m.elevated(serendipity=serendipity)
    nodes = 8 if serendipity else 9
    assert m2.order == 2 and m2.elements.shape == (m.n_quads, nodes)
    np.testing.assert_array_equal(m2.elements[:, :4], m.quads)
    np.testing.assert_array_equal(m2.points[: m.n_points], m.points)
    # conforming: a mid-side node per unique edge; interior ones shared by two quads
    uses = np.bincount(m2.mid_nodes.ravel(), minlength=m2.n_points)[m.n_points :]
    n_edges = len({tuple(sorted(e)) for q in m.quads.tolist() for e in zip(q, q[1:] + q[:1])})
    assert len(uses) - (0 if serendipity else m.n_quads) == n_edges
    assert set(uses[:n_edges].tolist()) == {1, 2}
    # interior mid-side nodes sit at the middle of their edge
    inner = ~m2.boundary[m2.mid_nodes]
    a, b = m.quads, np.roll(m.quads, -1, axis=1)
    chord = 0.5 * (m.points[a] + m.points[b])
    np.testing.assert_allclose(m2.points[m2.mid_nodes][inner], chord[inner], atol=1e-14)
    # edge_nodes interleave corner, mid-side, corner
    for e, ids in m2.edge_nodes.items():
        np.testing.assert_array_equal(ids[::2], m.edge_nodes[e])
        assert m2.boundary[ids].all()
    back = m2.with_order(1)
    assert back.order == 1
    np.testing.assert_array_equal(back.points, m.points)
    assert all(np.array_equal(back.edge_nodes[e], m.edge_nodes[e]) for e in m.edge_nodes)
    assert (dets_everywhere(m2) > 0).all() and (jacobian_ratio(m2) > 0).all()
    assert m2.moved_mid_nodes == 0


def test_order_option_of_mesh_and_repr(plate):
    m = cadquad.mesh(plate, size=0.2, order=2)
    assert m.elements.shape[1] == 8 and "nodes per quad=8" in repr(m)
    m9 = cadquad.mesh(plate, size=0.2, order=2, serendipity=False)
    assert m9.elements.shape[1] == 9
    with pytest.raises(ValueError, match="order must be 1 or 2"):
        cadquad.mesh(plate, size=0.2, order=3)


def test_mid_side_nodes_on_the_input_polyline(plate, plate_mesh):
    m2 = plate_mesh.elevated()
    size = 2.0  # the part's extent
    rings = [plate.exterior, *plate.interiors]
    on_hole = 0
    for ids in m2.edge_nodes.values():
        mids = m2.points[np.asarray(ids)[1::2], :2]
        d = np.min([shapely.distance(shapely.points(mids), r) for r in rings], axis=0)
        assert d.max() < 1e-9 * size
        r = np.hypot(mids[:, 0] - 0.6, mids[:, 1] - 0.5)
        if np.allclose(r, R_HOLE, rtol=1e-2):
            on_hole += len(mids)
            # on the 720-gon, not on the chord: the chord's middle is well inside the circle
            c = m2.points[np.asarray(ids)[:-1:2], :2] + m2.points[np.asarray(ids)[2::2], :2]
            rc = np.hypot(0.5 * c[:, 0] - 0.6, 0.5 * c[:, 1] - 0.5)
            assert (R_HOLE - rc).min() > 1e-3 and np.abs(r - R_HOLE).max() < 1e-5
    assert on_hole >= 8


@pytest.fixture(scope="module")
def cad_mesh():
    """A 3 x 2 x 1 block with a round hole of radius 0.4, 8-node quads on its planar faces."""
    bd = pytest.importorskip("build123d")
    with pytest.warns(UserWarning, match="cannot mesh"):
        return cadquad.mesh(bd.Box(3, 2, 1) - bd.Cylinder(0.4, 2), size=0.2, order=2, curved=False)


def test_cad_mid_side_nodes_on_the_true_circle(cad_mesh):
    m = cad_mesh
    assert m.order == 2 and m.moved_mid_nodes == 0
    hole = 0
    for ids in m.edge_nodes.values():
        P = m.points[np.asarray(ids)]
        r = np.hypot(P[:, 0], P[:, 1])
        if np.allclose(r, 0.4, rtol=1e-3):
            hole += 1
            assert np.abs(r[1::2] - 0.4).max() < 1e-9 * 3.0
    assert hole == 2
    # every node of a planar CAD face lies in its plane
    for fid, face in m.faces.items():
        nodes = np.unique(m.elements[m.face_ids == fid])
        dist = (m.points[nodes] - face.origin) @ face.normal
        assert np.abs(dist).max() < 1e-9 * 3.0
    assert (dets_everywhere(m) > 0).all()
    r = cadquad.quality(m)
    assert r.order == 2 and 0 < r.jacobian_ratio_min <= r.jacobian_ratio_mean <= 1


@pytest.mark.filterwarnings("ignore:skipped 1 face")
def test_cad_mid_side_nodes_halve_the_arc_length_of_an_ellipse():
    bd = pytest.importorskip("build123d")
    a, b = 2.0, 1.0
    m = cadquad.mesh(bd.Rectangle(6, 4) - bd.Ellipse(a, b), size=0.3, order=2)

    def arc(t0, t1):  # arc length of the ellipse between parameters, by Gauss-Legendre
        g, w = np.polynomial.legendre.leggauss(40)
        t = 0.5 * (t0 + t1)[:, None] + 0.5 * (t1 - t0)[:, None] * g
        return 0.5 * (t1 - t0) * (w * np.hypot(a * np.sin(t), b * np.cos(t))).sum(1)

    found = False
    for ids in m.edge_nodes.values():
        P = m.points[np.asarray(ids)]
        if not np.allclose((P[:, 0] / a) ** 2 + (P[:, 1] / b) ** 2, 1, atol=1e-6):
            continue
        found = True
        t = np.unwrap(np.arctan2(P[:, 1] / b, P[:, 0] / a))
        first, second = arc(t[:-2:2], t[1::2]), arc(t[1::2], t[2::2])
        np.testing.assert_allclose(first, second, rtol=1e-9)
    assert found


def bulging_strip(sagitta):
    """Two quads 0.2 high on a bottom edge whose 'true curve' bulges up by ``sagitta``."""
    pts = [[0, 0], [1, 0], [2, 0], [0, 0.2], [1, 0.2], [2, 0.2]]
    quads = [[0, 1, 4, 3], [1, 2, 5, 4]]

    def bulge(eid, k):
        k = np.asarray(k)
        return np.column_stack([0.5 + k, np.full(len(k), sagitta), np.zeros(len(k))])

    return cadquad.QuadMesh(
        pts, quads, [0, 0], edge_nodes={1: np.array([0, 1, 2])}, curve_midpoints=bulge
    )


@pytest.mark.parametrize("serendipity", [True, False])
def test_tight_curve_pulls_mid_side_nodes_just_enough(caplog, serendipity):
    strip = bulging_strip(0.3)  # the curve runs through the quads: folded
    raw = strip.elevated(serendipity=serendipity, min_jacobian_ratio=-np.inf)
    assert (dets_everywhere(raw) <= 0).any()
    with caplog.at_level(logging.WARNING, logger="cadquad"):
        fixed = strip.elevated(serendipity=serendipity)
    assert fixed.moved_mid_nodes == 2 and "2 boundary mid-side node(s) moved" in caplog.text
    d = dets_everywhere(fixed)
    assert (d.min(1) >= 0.0099 * d.max(1)).all()
    # between the chord and the curve, and no nearer the chord than it must be: 1 %
    # further toward the curve breaks the quad
    mids = fixed.mid_nodes[:, 0]
    y = fixed.points[mids, 1]
    assert ((y > 0) & (y < 0.3)).all()
    further = fixed.points.copy()
    further[mids, 1] *= 1.01
    if not serendipity:  # the centres follow their edges (Coons)
        X = further[fixed.elements]
        further[fixed.centre_nodes] = 0.5 * X[:, 4:8].sum(1) - 0.25 * X[:, :4].sum(1)
    d2 = dets_everywhere(fixed.with_points(further))
    assert (d2.min(1) < 0.01 * d2.max(1)).all()
    # a gentle curve is left on the curve
    assert bulging_strip(0.02).elevated(serendipity=serendipity).moved_mid_nodes == 0


def test_edges_of_unmeshed_faces_are_dropped_and_broken_edges_named():
    strip = bulging_strip(0.02)
    # a CAD edge of failed faces only: its end nodes exist, its segment is no quad edge
    orphan = replace(strip, edge_nodes={**strip.edge_nodes, 2: np.array([0, 5])})
    assert set(orphan.elevated().edge_nodes) == {1}
    broken = replace(strip, edge_nodes={1: np.array([0, 1, 5])})
    with pytest.raises(ValueError, match="edge 1: its segment 1"):
        broken.elevated()


def test_thin_ring_on_a_coarse_circle_stays_valid():
    ring = Point(0, 0).buffer(1.3, quad_segs=180).difference(Point(0, 0).buffer(1, quad_segs=180))
    m = cadquad.mesh(ring, size=1.0, thin_features=False)
    for serendipity in (True, False):
        e = m.elevated(serendipity=serendipity)
        d = dets_everywhere(e)
        assert (d.min(1) > 0).all()
        # every element reaches 1 % of its own largest det J, or half the ratio of its
        # straight-sided (bilinear) self where that is below 2 % (the fix's floor)
        lin = dets_everywhere(e.with_order(1))
        floor = np.minimum(0.01, 0.5 * lin.min(1) / lin.max(1))
        assert (d.min(1) >= 0.99 * floor * d.max(1)).all()
        # unmoved boundary mid-side nodes are on the circles (within the 720-gon's sagitta)
        on = e.boundary[e.mid_nodes]
        r = np.hypot(*e.points[e.mid_nodes[on]][:, :2].T)
        near = np.minimum(np.abs(r - 1), np.abs(r - 1.3))
        assert np.count_nonzero(near > 1e-4) == e.moved_mid_nodes


def test_smoothed_and_plot_keep_working(plate_mesh):
    m2 = plate_mesh.elevated()
    s = m2.smoothed()
    assert s.order == 2 and s.elements.shape == m2.elements.shape
    pytest.importorskip("matplotlib")
    ax = m2.plot()
    # the curved edges are drawn through their mid-side nodes, six points per edge
    outline = ax.collections[0].get_paths()[0].vertices
    assert len(outline) >= 24
    mids = m2.points[m2.mid_nodes[0], :2]
    assert all(np.hypot(*(outline - p).T).min() < 1e-12 for p in mids)


# -- export ------------------------------------------------------------------------


@pytest.mark.parametrize("serendipity", [True, False])
@pytest.mark.parametrize("version", ["4.1", "2.2"])
def test_msh_gmsh_reads_quad8_quad9(plate_mesh, tmp_path, serendipity, version):
    gmsh = pytest.importorskip("gmsh")
    m2 = plate_mesh.elevated(serendipity=serendipity)
    path = tmp_path / "m.msh"
    m2.write(path, msh_version=version)
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        types, tags, nodes = gmsh.model.mesh.getElements()
        got = {int(t): len(g) for t, g in zip(types, tags)}
        qtype = 16 if serendipity else 10
        n_seg = sum((len(v) - 1) // 2 for v in m2.edge_nodes.values())
        assert got == {qtype: m2.n_quads, 8: n_seg}
        k = list(types).index(qtype)
        conn = np.asarray(nodes[k]).reshape(m2.n_quads, -1) - 1
        np.testing.assert_array_equal(conn, m2.elements)
        # gmsh's own Jacobian of the curved elements: positive, so the node order is its own
        det = gmsh.model.mesh.getElementQualities(list(tags[k]), "minDetJac")
        assert np.min(det) > 0
        names = {gmsh.model.getPhysicalName(d, t) for d, t in gmsh.model.getPhysicalGroups()}
        assert {f"EDGE{e}" for e in m2.edge_nodes} | {"FACE1"} <= names
    finally:
        gmsh.finalize()


@pytest.mark.parametrize("serendipity", [True, False])
def test_vtu_and_meshio_round_trip(plate_mesh, tmp_path, serendipity):
    meshio = pytest.importorskip("meshio")
    m2 = plate_mesh.elevated(serendipity=serendipity)
    kind = "quad8" if serendipity else "quad9"
    assert m2.to_meshio().cells[0].type == kind
    m2.write(tmp_path / "m.vtu")
    back = meshio.read(tmp_path / "m.vtu")
    assert [c.type for c in back.cells] == [kind]
    np.testing.assert_array_equal(back.cells[0].data, m2.elements)
    np.testing.assert_allclose(back.points, m2.points)
    assert len(back.cell_data["scaled_jacobian"][0]) == m2.n_quads


def test_skfem_meshquad2_solves_poisson_on_a_disc():
    skfem = pytest.importorskip("skfem")
    from skfem import BilinearForm, Functional, LinearForm, asm, condense, solve
    from skfem.helpers import dot, grad

    disc = Point(0, 0).buffer(1.0, quad_segs=720)

    @BilinearForm
    def laplace(u, v, w):
        return dot(grad(u), grad(v))

    @LinearForm
    def one(v, w):
        return v

    errors = {}
    for order in (1, 2):
        sk = cadquad.mesh(disc, size=0.25, order=order).to_skfem()
        assert type(sk).__name__ == ("MeshQuad2" if order == 2 else "MeshQuad1")
        elem = skfem.ElementQuad2() if order == 2 else skfem.ElementQuad1()
        basis = skfem.Basis(sk, elem, intorder=6)
        area = Functional(lambda w: 1.0 + 0 * w.x[0]).assemble(basis)
        x = solve(*condense(asm(laplace, basis), asm(one, basis), D=basis.get_dofs()))
        exact = (1 - (basis.doflocs**2).sum(0)) / 4  # -lap u = 1, u = 0 on r = 1
        errors[order] = (abs(area - np.pi), np.abs(x - exact).max())
        assert "EDGE1" in sk.boundaries
    # the curved boundary: area and solution two orders of magnitude closer
    assert errors[2][0] < 1e-4 < errors[1][0]
    assert errors[2][1] < 1e-2 * errors[1][1]


def test_inp_types_must_match_the_order(plate_mesh, tmp_path):
    m2 = plate_mesh.elevated()
    with pytest.raises(ExportError, match="second-order type"):
        m2.write(tmp_path / "a.inp", element_type="CPS4")
    with pytest.raises(ExportError, match=r"elevated\(\)"):
        plate_mesh.write(tmp_path / "a.inp", element_type="CPS8R")
    with pytest.raises(ExportError, match="no 9-node quad"):
        plate_mesh.elevated(serendipity=False).write(tmp_path / "a.inp", element_type="CPS8")
    m2.write(tmp_path / "a.inp")  # default CPS8
    text = (tmp_path / "a.inp").read_text()
    assert "TYPE=CPS8," in text
    row = next(
        line for line in text.splitlines() if line.startswith("1, ") and line.count(",") == 8
    )
    assert [int(v) - 1 for v in row.split(",")[1:]] == m2.elements[0].tolist()


def test_cad_shell_quad8_through_gmsh(cad_mesh, tmp_path):
    gmsh = pytest.importorskip("gmsh")
    m = cad_mesh
    m.write(tmp_path / "shell.msh")
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(tmp_path / "shell.msh"))
        types, tags, nodes = gmsh.model.mesh.getElements()
        got = {int(t): len(g) for t, g in zip(types, tags)}
        n_seg = sum((len(v) - 1) // 2 for v in m.edge_nodes.values())
        assert got == {16: m.n_quads, 8: n_seg}
        # every node once, on its entity: gmsh has them all
        assert len(gmsh.model.mesh.getNodes()[0]) == m.n_points
        faces = {t for d, t in gmsh.model.getEntities(2)}
        assert faces == set(m.faces)
    finally:
        gmsh.finalize()
