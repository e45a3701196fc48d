"""CAD adapters: CadQuery, build123d, OCP shapes and STEP/BREP files."""

from __future__ import annotations

import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import cadquad

bd = pytest.importorskip("build123d")
try:  # build123d 0.13 (OCP 8) installs without CadQuery, which needs OCP 7.9
    import cadquery as cq
except ImportError:
    cq = None
trimesh = pytest.importorskip("trimesh")
shapely = pytest.importorskip("shapely")
ocp = pytest.importorskip("cadquad.adapters.ocp")

needs_cq = pytest.mark.skipif(
    cq is None, reason="needs CadQuery (OCP 7.9 only: pip install 'cadquad[cadquery]')"
)


# -- helpers --------------------------------------------------------------------------
def _mesh(shape, size, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # skipped-face warnings are tested on their own
        return ocp.mesh_shape(shape, size, **options)


def _trimesh(m):
    tris = np.concatenate([m.quads[:, [0, 1, 2]], m.quads[:, [0, 2, 3]]])
    return trimesh.Trimesh(m.points, tris, process=False)  # no merging: our ids must close


def _quad_normals(m):
    P = m.points[m.quads]
    return np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])


def _check_face_invariants(m):
    """Invariants every CAD mesh must satisfy, whatever the shape."""
    assert m.quads.min() >= 0 and m.quads.max() < len(m.points)
    assert set(np.unique(m.face_ids).tolist()) == set(m.faces)
    normals = _quad_normals(m)
    for fid, fm in m.faces.items():
        sel = m.face_ids == fid
        # quads counter-clockwise about the face's (outward) normal
        assert (normals[sel] @ fm.normal > 0).all(), f"face {fid} has a clockwise quad"
        assert np.allclose(np.cross(fm.x_axis, fm.y_axis), fm.normal)
        # the plane frame maps uv to the model points of the face
        xyz = fm.origin + fm.uv[:, :1] * fm.x_axis + fm.uv[:, 1:] * fm.y_axis
        assert np.allclose(xyz, m.points[fm.nodes], atol=1e-9)
        assert (m.quads[sel] == fm.nodes[fm.quads]).all()
        bnd = fm.edge_ids >= 0
        assert m.boundary[fm.nodes[bnd]].all()
        assert not m.boundary[fm.nodes[~bnd]].any()
        assert np.isfinite(fm.edge_params[bnd]).all()
        assert len(fm.boundary_nodes) % 2 == 0  # parity
        # conformity: every face using an edge holds all of that edge's nodes
        for e in np.unique(fm.edge_ids[bnd]):
            assert np.isin(m.edge_nodes[int(e)], fm.nodes).all(), f"face {fid}, edge {e}"
    for ids in m.edge_nodes.values():
        assert len(ids) >= 2 and m.boundary[ids].all()
    assert np.isfinite(m.node_sizes).all() and (m.node_sizes > 0).all()


def _duplicates(points, tol=1e-9):
    keys = np.round(points / tol).astype(np.int64)
    return len(points) - len(np.unique(keys, axis=0))


# -- a catalogue of closed planar-faced solids -----------------------------------------
def _pockets():
    box = bd.Box(3, 2, 1)
    return box - bd.Pos(0.7, 0) * bd.Box(0.8, 0.6, 2) - bd.Pos(-0.7, 0.3) * bd.Box(0.5, 0.5, 2)


def _l_profile():
    pts = [(0, 0), (3, 0), (3, 1), (1, 1), (1, 2.5), (0, 2.5)]
    return bd.extrude(bd.Polygon(*pts, align=None), 2)


def _tray():
    box = bd.Box(4, 3, 1.5)
    return bd.offset(box, amount=-0.2, openings=box.faces().sort_by(bd.Axis.Z)[-1])


def _cq_cut():
    return cq.Workplane().box(2, 2, 1).faces(">Z").workplane().rect(0.8, 0.5).cutThruAll()


def _moved_mirrored():
    # located faces and a left-handed (mirrored) placement
    return bd.Rot(10, 20, 30) * bd.Pos(1, 2, 3) * bd.mirror(_l_profile(), bd.Plane.YZ)


def _volume(shape):
    return shape.volume if hasattr(shape, "volume") else shape.val().Volume()


SOLIDS = {
    "bd-box-through-pockets": (_pockets, 0.2),
    "bd-L-extrusion": (_l_profile, 0.3),
    "bd-shelled-tray": (_tray, 0.3),
    "cq-box-with-cut": (_cq_cut, 0.2),
    "bd-L-moved-mirrored": (_moved_mirrored, 0.3),
}


@pytest.mark.parametrize(
    "name", [pytest.param(k, marks=needs_cq if k.startswith("cq-") else ()) for k in SOLIDS]
)
def test_closed_solid_is_a_watertight_outward_shell(name):
    make, size = SOLIDS[name]
    shape = make()
    m = _mesh(shape, size)
    assert not m.skipped_faces and not m.failed_faces
    _check_face_invariants(m)
    tm = _trimesh(m)
    assert tm.is_watertight
    assert tm.is_winding_consistent
    assert tm.volume > 0  # outward orientation
    assert tm.volume == pytest.approx(_volume(shape), rel=1e-9)
    assert _duplicates(m.points) == 0
    # every CAD vertex is one node, every used edge is discretized once
    assert len(set(m.vertex_nodes.values())) == len(m.vertex_nodes)


def test_ids_follow_mapshapes_order():
    shape = _pockets()
    m = _mesh(shape, 0.3)
    faces = ocp.face_ids(shape)
    edges = ocp.edge_ids(shape)
    assert sorted(m.faces) == sorted(faces)
    assert set(m.edge_nodes) == set(edges)
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface

    for fid, fm in m.faces.items():
        plane = BRepAdaptor_Surface(faces[fid]).Plane()
        d = np.array([plane.Distance(_pnt(p)) for p in m.points[fm.nodes]])
        assert d.max() < 1e-9, f"face {fid} nodes are not on CAD face {fid}"
    for eid, ids in m.edge_nodes.items():
        curve = BRepAdaptor_Curve(edges[eid])
        a = np.array([curve.FirstParameter(), curve.LastParameter()])
        ends = np.array([_xyz(curve.Value(u)) for u in a])
        assert np.allclose(m.points[ids[[0, -1]]], ends, atol=1e-9), f"edge {eid}"


def _pnt(p):
    from OCP.gp import gp_Pnt

    return gp_Pnt(*map(float, p))


def _xyz(p):
    return np.array([p.X(), p.Y(), p.Z()])


# -- faces with arcs: build123d, STEP and shapely give the same quality ---------------
def _arc_face():
    return (bd.Rectangle(4, 2) - bd.Pos(0.8, 0) * bd.Circle(0.5)).faces()[0]


def test_face_with_arc_from_build123d_step_and_shapely(tmp_path):
    face = _arc_face()
    path = tmp_path / "face.step"
    bd.export_step(face, str(path))
    m_bd = _mesh(face, 0.2)
    m_step = _mesh(str(path), 0.2)
    poly = shapely.box(-2, -1, 2, 1).difference(shapely.Point(0.8, 0).buffer(0.5, quad_segs=64))
    m_2d = cadquad.mesh(poly, 0.2)
    q_bd, q_step, q_2d = (cadquad.quality(m) for m in (m_bd, m_step, m_2d))
    # the same face, read back from STEP: the same mesh up to numbering
    assert q_bd.n_quads == q_step.n_quads
    assert sorted(map(tuple, np.round(m_bd.points, 9))) == sorted(
        map(tuple, np.round(m_step.points, 9))
    )
    assert q_bd.sj_min == pytest.approx(q_step.sj_min, abs=1e-9)
    # and of the same quality as the 2-D path on its polygon
    assert abs(q_bd.n_quads - q_2d.n_quads) <= 0.15 * q_2d.n_quads
    assert q_bd.sj_mean == pytest.approx(q_2d.sj_mean, abs=0.05)
    assert q_bd.sj_min > 0.5 and q_2d.sj_min > 0.5
    assert q_bd.inverted == 0
    # nodes on the arc lie on the true circle, not on a tessellation
    for m in (m_bd, m_step):
        for ids in m.edge_nodes.values():
            p = m.points[ids]
            r = np.hypot(p[:, 0] - 0.8, p[:, 1])
            if abs(r.mean() - 0.5) < 0.05:
                assert np.abs(r - 0.5).max() < 1e-9
                break
        else:
            pytest.fail("no arc edge found")


def test_edge_params_evaluate_to_the_nodes():
    from OCP.BRepAdaptor import BRepAdaptor_Curve

    face = bd.Face(bd.Wire([bd.Edge.make_line((0, 0), (2, 0)),
                            bd.Edge.make_three_point_arc((2, 0), (2.6, 0.8), (2, 1.6)),
                            bd.Edge.make_spline([(2, 1.6), (1, 2.2), (0, 1.5)]),
                            bd.Edge.make_line((0, 1.5), (0, 0))]))  # fmt: skip
    m = _mesh(face, 0.15)
    edges = ocp.edge_ids(face)
    fm = m.faces[1]
    for k in fm.boundary_nodes:
        curve = BRepAdaptor_Curve(edges[int(fm.edge_ids[k])])
        on = _xyz(curve.Value(float(fm.edge_params[k])))
        assert np.allclose(on, m.points[fm.nodes[k]], atol=1e-9)
    # nodes of the B-spline edge are spread by arc length: equal steps for a constant size
    spline = next(e for e in edges if edges[e].ShapeType().name and _is_spline(edges[e]))
    p = m.points[m.edge_nodes[spline]]
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert steps.max() / steps.min() < 1.05


def _is_spline(edge):
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GeomAbs import GeomAbs_CurveType

    return BRepAdaptor_Curve(edge).GetType() == GeomAbs_CurveType.GeomAbs_BSplineCurve


# -- curved=False: non-planar faces are skipped -----------------------------------------
def test_round_hole_skips_the_cylinder():
    part = bd.Box(3, 2, 1) - bd.Cylinder(0.4, 2)
    with pytest.warns(UserWarning, match="cadquad cannot mesh"):
        m = ocp.mesh_shape(part, 0.2, curved=False)
    faces = ocp.face_ids(part)
    assert len(faces) == 7 and len(m.faces) == 6
    (cyl,) = m.skipped_faces
    assert "Cylinder" in m.skipped_faces[cyl]
    assert cyl not in m.faces
    _check_face_invariants(m)
    # the circle edges are shared by a planar face and the skipped cylinder: free for
    # parity, still discretized on the true circle
    circles = [
        ids
        for ids in m.edge_nodes.values()
        if np.allclose(np.hypot(*m.points[ids][:, :2].T), 0.4, atol=1e-9)
    ]
    assert len(circles) == 2
    tm = _trimesh(m)
    assert not tm.is_watertight and tm.is_winding_consistent


# -- parity across faces --------------------------------------------------------------
def test_faces_with_odd_natural_counts():
    """Each triangle of the prism has 3 x 3 = 9 segments: gmsh's "cannot be divided by 2"."""
    prism = bd.extrude(bd.Polygon((0, 0), (1, 0), (0.5, 3**0.5 / 2), align=None), 1)
    m = _mesh(prism, 1 / 3)
    assert len(m.faces) == 5 and not m.failed_faces
    for fm in m.faces.values():
        assert len(fm.boundary_nodes) % 2 == 0
    counts = np.array([len(ids) - 1 for ids in m.edge_nodes.values()])
    assert (counts >= 3).all()
    # the two odd triangles are paired through one side face: two edges get a 4th segment
    assert np.sum(counts != 3) == 2
    tm = _trimesh(m)
    assert tm.is_watertight and tm.volume == pytest.approx(prism.volume, rel=1e-9)


def test_single_odd_face_uses_a_free_edge():
    tri = bd.Polygon((0, 0), (1, 0), (0.5, 0.8), align=None).faces()[0]
    m = _mesh(tri, 1 / 3)
    assert len(m.faces[1].boundary_nodes) % 2 == 0
    assert len(m.quads) > 0


# -- size fields ----------------------------------------------------------------------
def test_callable_size_gets_model_space_points():
    seen = []

    def size(p):
        seen.append(np.array(p))
        return 0.08 + 0.25 * np.abs(p[:, 2])  # finer at z = 0

    part = bd.Box(2, 2, 2)
    m = _mesh(part, size)
    assert all(s.ndim == 2 and s.shape[1] == 3 for s in seen)
    allz = np.concatenate([s[:, 2] for s in seen])
    assert allz.min() < -0.9 and allz.max() > 0.9  # every face's own 3-D points
    side = next(f for f, fm in m.faces.items() if abs(fm.normal[0]) > 0.9)
    edges = np.concatenate([m.quads[m.face_ids == side][:, [k, (k + 1) % 4]] for k in range(4)])
    length = np.linalg.norm(m.points[edges[:, 0]] - m.points[edges[:, 1]], axis=1)
    zmid = np.abs(0.5 * (m.points[edges[:, 0], 2] + m.points[edges[:, 1], 2]))
    assert length[zmid < 0.3].mean() < 0.6 * length[zmid > 0.7].mean()


def test_too_many_elements_before_any_work():
    with pytest.raises(cadquad.TooManyElementsError, match="max_elements"):
        ocp.mesh_shape(bd.Box(10, 10, 10), 0.001)
    calls = []

    def size(p):
        calls.append(len(p))
        return np.full(len(p), 0.01)

    with pytest.raises(cadquad.TooManyElementsError):
        ocp.mesh_shape(bd.Box(10, 10, 10), size, max_elements=10_000)
    assert sum(calls) < 2000  # only the estimate's grid was evaluated


# -- inputs ---------------------------------------------------------------------------
def test_inputs_through_cadquad_mesh(tmp_path):
    part = bd.Box(2, 1, 1) - bd.Box(0.5, 0.5, 2)
    ref = _mesh(part, 0.25)
    step, brep = tmp_path / "part.step", tmp_path / "part.brep"
    bd.export_step(part, str(step))
    bd.export_brep(part, str(brep))
    for given in (part, part.wrapped, str(step), brep, bd.Compound(part.solids())):
        m = cadquad.mesh(given, 0.25)
        assert m.n_quads == ref.n_quads and len(m.faces) == 10
    # STEP numbering is the same on every read
    a, b = cadquad.mesh(step, 0.25), cadquad.mesh(str(step), 0.25)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.quads, b.quads)


@needs_cq
def test_cadquery_sketches_and_workplane_selections():
    sk = cq.Sketch().rect(2, 1).push([(0.4, 0)]).circle(0.2, mode="s")
    m = _mesh(sk, 0.2)
    assert len(m.faces) == 1 and len(m.faces[1].boundary_nodes) > 0
    top = cq.Workplane().box(2, 2, 1).faces(">Z")
    m = _mesh(top, 0.25)
    assert len(m.faces) == 1
    assert np.allclose(m.points[:, 2], 0.5) and np.allclose(m.faces[1].normal, [0, 0, 1])


def test_build123d_sketches_and_builders():
    m = _mesh(bd.Rectangle(2, 1) + bd.Pos(3, 0) * bd.Circle(0.5), 0.2)
    assert len(m.faces) == 2
    with bd.BuildPart() as bp:
        bd.Box(1, 1, 1)
    assert len(_mesh(bp, 0.3).faces) == 6


@needs_cq
def test_cadquery_plugin_is_opt_in():
    from cadquad.adapters import cadquery as cqa

    cqa.unregister()
    assert not hasattr(cq.Workplane, "quadmesh")
    cqa.register()
    try:
        cqa.register()  # idempotent
        wp = cq.Workplane().box(2, 1, 1)
        m = wp.quadmesh(0.25)
        assert isinstance(m, cadquad.QuadMesh) and len(m.faces) == 6
        assert m.n_quads == cadquad.mesh(wp, 0.25).n_quads == cqa.mesh(wp, 0.25).n_quads
    finally:
        cqa.unregister()
    assert not hasattr(cq.Workplane, "quadmesh")


def test_build123d_functions():
    from cadquad.adapters import build123d as bda

    part = bd.Box(2, 1, 1)
    m = bda.mesh(part, 0.25)
    assert m.n_quads == cadquad.mesh(part, 0.25).n_quads
    assert bda.attach(part, m) is part


def test_import_cadquad_does_not_import_ocp():
    code = (
        "import sys, cadquad, cadquad.adapters; "
        "bad = [m for m in ('OCP', 'cadquery', 'build123d') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


# -- bad input ------------------------------------------------------------------------
def _polygon_face(points, close=True):
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
    from OCP.Geom import Geom_Plane
    from OCP.gp import gp_Pln
    from OCP.TopoDS import TopoDS_Face

    mp = BRepBuilderAPI_MakePolygon()
    for p in points:
        mp.Add(_pnt(p))
    if close:
        mp.Close()
        return BRepBuilderAPI_MakeFace(mp.Wire(), True).Face()
    face = TopoDS_Face()
    builder = BRep_Builder()
    builder.MakeFace(face, Geom_Plane(gp_Pln()), 1e-7)
    builder.Add(face, mp.Wire())
    return face


def test_bad_input_names_the_culprit(tmp_path):
    with pytest.raises(cadquad.CADError, match="no faces"):
        ocp.mesh_shape(bd.Compound([]), 0.2)
    with pytest.raises(cadquad.CADError, match="no face cadquad can mesh"):
        _mesh(bd.Sphere(1), 0.2, curved=False)
    missing = tmp_path / "missing.step"
    with pytest.raises(cadquad.CADError, match="missing.step"):
        ocp.mesh_shape(missing, 0.2)
    garbage = tmp_path / "garbage.step"
    garbage.write_text("not a step file")
    with pytest.raises(cadquad.CADError, match="garbage.step"):
        ocp.mesh_shape(garbage, 0.2)
    bad_brep = tmp_path / "garbage.brep"
    bad_brep.write_text("not a brep file")
    with pytest.raises(cadquad.CADError, match="garbage.brep"):
        ocp.mesh_shape(bad_brep, 0.2)
    with pytest.raises(cadquad.GeometryError, match="face 1: wire 1 is open"):
        ocp.mesh_shape(_polygon_face([(0, 0, 0), (1, 0, 0), (1, 1, 0)], close=False), 0.2)
    bowtie = _polygon_face([(0, 0, 0), (1, 1, 0), (1, 0, 0), (0, 1, 0)])
    with pytest.raises(cadquad.GeometryError, match="face 1: .*self-intersecting"):
        ocp.mesh_shape(bowtie, 0.2)
    with pytest.raises(ValueError, match="errors must be one of"):
        ocp.mesh_shape(bd.Box(1, 1, 1), 0.2, errors="ignore")
    with pytest.raises(cadquad.CADError, match="cannot mesh a dict"):
        ocp.mesh_shape({}, 0.2)
    with pytest.raises(cadquad.CADError, match="list of shapes is empty"):
        ocp.mesh_shape([], 0.2)


def test_errors_skip_lists_the_face_and_meshes_the_rest():
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    good = _polygon_face([(2, 0, 0), (3, 0, 0), (3, 1, 0), (2, 1, 0)])
    bowtie = _polygon_face([(0, 0, 0), (1, 1, 0), (1, 0, 0), (0, 1, 0)])
    comp = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(comp)
    builder.Add(comp, good)
    builder.Add(comp, bowtie)
    with pytest.raises(cadquad.GeometryError, match="face 2"):
        ocp.mesh_shape(comp, 0.25)
    m = ocp.mesh_shape(comp, 0.25, errors="skip")
    assert list(m.failed_faces) == [2] and "self-intersecting" in m.failed_faces[2]
    assert list(m.faces) == [1] and m.n_quads == 16
    # the failed face leaves no stray nodes or edges behind
    assert m.n_points == 25 and len(np.unique(m.quads)) == 25
    assert len(m.edge_nodes) == 4 and len(m.vertex_nodes) == 4
    _check_face_invariants(m)


def test_errors_skip_survives_kernel_failures_in_the_estimate_and_the_nodes(monkeypatch):
    """OCCT failing on one edge's nodes, or on a face's estimate, fails only those faces."""
    part = bd.Box(3, 2, 1)  # six faces; each edge is shared by two
    real = ocp._Curve.at_lengths

    def place(curve, edge, s):
        if edge.eid == 1:
            raise cadquad.CADError("edge 1: OCCT failed placing its nodes (Standard_Failure)")
        return real(curve, edge, s)

    monkeypatch.setattr(ocp._Curve, "at_lengths", place)
    with pytest.raises(cadquad.CADError, match="edge 1"):
        ocp.mesh_shape(part, 0.25)
    m = ocp.mesh_shape(part, 0.25, errors="skip")
    assert len(m.failed_faces) == 2 and all("edge 1" in r for r in m.failed_faces.values())
    assert len(m.faces) == 4 and 1 not in m.edge_nodes
    _check_face_invariants(m)
    monkeypatch.undo()

    def no_estimate(face):
        raise cadquad.CADError(f"face {face.fid}: OCCT failed sampling it (Standard_Failure)")

    monkeypatch.setattr(ocp, "_estimate_points", no_estimate)
    with pytest.raises(cadquad.CADError, match="face 1"):
        ocp.mesh_shape(part, lambda p: np.full(len(p), 0.25))
    m = ocp.mesh_shape(part, lambda p: np.full(len(p), 0.25), errors="skip")
    assert len(m.faces) == 6 and not m.failed_faces


# -- parallel faces -------------------------------------------------------------------
def test_parallel_results_equal_serial():
    part = _pockets()
    serial = _mesh(part, 0.25)
    with ThreadPoolExecutor(2) as pool:
        threaded = _mesh(part, 0.25, executor=pool)
    processes = _mesh(part, 0.25, workers=2)
    for other in (threaded, processes):
        assert np.array_equal(serial.points, other.points)
        assert np.array_equal(serial.quads, other.quads)
        assert np.array_equal(serial.face_ids, other.face_ids)


def test_face_options_are_passed_through():
    face = _arc_face()
    short = _mesh(face, 0.25, smooth_iterations=1)
    default = _mesh(face, 0.25)
    assert not np.array_equal(short.points, default.points)
    with pytest.raises(TypeError, match="unknown option"):
        _mesh(face, 0.25, no_such_option=1)


# -- face-attached meshes -------------------------------------------------------------
def test_attach_writes_our_mesh_into_the_faces():
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepTools import BRepTools
    from OCP.TopLoc import TopLoc_Location

    # an extrusion: its top and bottom are located copies of one kernel face
    part = bd.Rot(0, 0, 30) * bd.Pos(1, 0, 0) * _l_profile()
    m = _mesh(part, 0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the copies got congruent meshes: no warning
        assert ocp.attach(part, m) is part
    assert BRepTools.Triangulation_s(part.wrapped, 1e-3)
    faces = ocp.face_ids(part)
    for fid, fm in m.faces.items():
        loc = TopLoc_Location()
        tri = BRep_Tool.Triangulation_s(faces[fid], loc)
        assert tri.NbTriangles() == 2 * len(fm.quads) and tri.HasUVNodes()
        surf = BRepAdaptor_Surface(faces[fid])
        for k in (1, tri.NbNodes()):
            uv = tri.UVNode(k)
            on_surface = _xyz(surf.Value(uv.X(), uv.Y()))
            node = _xyz(tri.Node(k).Transformed(loc.Transformation()))
            assert np.allclose(on_surface, node, atol=1e-9)
    # build123d's tessellation now returns cadquad's triangles (it keeps a fine enough one)
    verts, tris = part.tessellate(0.01)
    assert len(tris) == 2 * m.n_quads
    v = np.array([[p.X, p.Y, p.Z] for p in verts])
    tm = trimesh.Trimesh(v, np.array(tris))
    assert tm.is_watertight and tm.volume == pytest.approx(part.volume, rel=1e-9)
    # every tessellation vertex is one of our nodes, exactly
    d = np.linalg.norm(v[:, None, :] - m.points[None, :, :], axis=2).min(axis=1)
    assert d.max() < 1e-12


def test_located_copies_get_congruent_meshes():
    part = _l_profile()
    m = _mesh(part, 0.3)
    faces = ocp.face_ids(part)
    copies = [
        (a, b) for a in faces for b in faces if a < b and faces[a].TShape() == faces[b].TShape()
    ]
    assert copies, "the extrusion should share its cap face"
    for a, b in copies:
        pa, pb = m.points[m.faces[a].nodes], m.points[m.faces[b].nodes]
        shift = pb.mean(0) - pa.mean(0)
        assert sorted(map(tuple, np.round(pa + shift, 9))) == sorted(map(tuple, np.round(pb, 9)))
    # a graded size makes the copies differ: attach says which face shows which mesh
    graded = _mesh(part, lambda p: 0.2 + 0.1 * p[:, 2])
    with pytest.warns(UserWarning, match="shows face"):
        ocp.attach(_l_profile(), graded)


def test_attach_needs_the_shape_object():
    m = _mesh(bd.Box(1, 1, 1), 0.5)
    with pytest.raises(cadquad.CADError, match="not a file path"):
        ocp.attach("part.step", m)
    with pytest.raises(cadquad.CADError, match="the shape has 1 faces"):
        ocp.attach(bd.Rectangle(1, 1), m)
    # as many faces, other geometry: refused, not a triangulation off the face
    with pytest.raises(cadquad.CADError, match="face 1 of the shape .*made from"):
        ocp.attach(bd.Box(2, 2, 2), m)
    with pytest.raises(cadquad.CADError, match="off its plane|does not contain"):
        ocp.attach(bd.Box(1, 1, 1).moved(bd.Location((0.3, 0, 0))), m)
    ocp.attach(bd.Box(1, 1, 1), m)  # the same part, made again: fine


def test_planar_bspline_face_is_meshed():
    """STEP files often carry planes as B-spline surfaces; they are planar faces too."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType

    wire = bd.Wire.make_polygon([(0, 0, 0), (2, 0, 0), (2, 1, 0), (0.5, 1.5, 0)])
    face = bd.Rot(30, 40, 0) * bd.Face.make_surface(wire)
    surface = BRepAdaptor_Surface(face.wrapped).GetType()
    assert surface == GeomAbs_SurfaceType.GeomAbs_BSplineSurface
    m = _mesh(face, 0.2)
    assert not m.skipped_faces
    _check_face_invariants(m)
    n = face.normal_at()
    assert np.allclose(m.faces[1].normal, [n.X, n.Y, n.Z], atol=1e-9)
    area = 0.5 * np.linalg.norm(_quad_normals(m), axis=1).sum()
    assert area == pytest.approx(face.area, rel=1e-9)


def test_background_mesh_sizes_use_model_xy():
    bg = cadquad.BackgroundMesh(
        [[-2, -2], [2, -2], [2, 2], [-2, 2]], [[0, 1, 2], [0, 2, 3]], [0.1, 0.4, 0.4, 0.1]
    )
    m = _mesh(bd.Box(2, 2, 1), bg)
    assert np.allclose(m.node_sizes, bg(m.points[:, :2]))


# -- the kernel: import errors, its own output, its exceptions -------------------------
_BROKEN_IMPORT = """
import json, sys, types
import OCP
out = {"version": OCP.__version__}
# an OCP without one name cadquad uses, as an OCP release that renamed it would be
sys.modules["OCP.GCPnts"] = types.ModuleType("OCP.GCPnts")
try:
    import cadquad.adapters.ocp
except ImportError as exc:
    out["renamed"] = [type(exc).__name__, str(exc)]
# and no OCP at all
for name in [m for m in sys.modules if m == "OCP" or m.startswith("OCP.")]:
    del sys.modules[name]
sys.modules["OCP"] = None
try:
    import cadquad.adapters.ocp
except ImportError as exc:
    out["missing"] = [type(exc).__name__, str(exc)]
print(json.dumps(out))
"""


def test_kernel_import_error_names_its_cause():
    """Only a missing OCP gets the install hint; otherwise the real ImportError is shown."""
    import json

    run = subprocess.run(
        [sys.executable, "-c", _BROKEN_IMPORT], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    kind, msg = out["renamed"]
    assert kind == "DependencyError"
    assert "cannot import name 'GCPnts_AbscissaPoint' from 'OCP.GCPnts'" in msg
    assert f"OCP {out['version']}" in msg and "pip install" not in msg
    kind, msg = out["missing"]
    assert kind == "DependencyError"
    assert "not installed" in msg and "pip install 'cadquad[build123d]'" in msg


def test_bad_step_file_shows_only_cadquads_error(tmp_path, capfd):
    from OCP.Message import Message
    from OCP.STEPControl import STEPControl_Reader

    garbage = tmp_path / "garbage.step"
    garbage.write_text("ISO-10303-21;\nHEADER;\nthis is not STEP\n")
    # OCCT itself does print on this file (C++ stdout, seen only at the descriptor level)
    STEPControl_Reader().ReadFile(str(garbage))
    assert "StepFile" in capfd.readouterr().out
    n_printers = Message.DefaultMessenger_s().Printers().Length()
    with pytest.raises(cadquad.CADError, match="garbage.step: not a readable STEP file"):
        cadquad.mesh(garbage, 0.2)
    out, err = capfd.readouterr()
    assert "StepFile" not in out + err and "ERR" not in out + err
    # OCCT's printers are back once the read is over
    assert Message.DefaultMessenger_s().Printers().Length() == n_printers
    # BRepTools::Read writes to std::cout itself, past the messenger
    bad_brep = tmp_path / "garbage.brep"
    bad_brep.write_text("not a brep file\n")
    with pytest.raises(cadquad.CADError, match="garbage.brep: not a readable BREP file"):
        cadquad.mesh(bad_brep, 0.2)
    print("stdout still works")
    out, err = capfd.readouterr()
    assert "topology" not in out + err and out == "stdout still works\n"


# a STEP file with one TRIANGULATED_FACE (AP242 tessellated geometry) and no B-rep
_TRIANGULATED_STEP = """ISO-10303-21;
HEADER;
FILE_DESCRIPTION(('a triangulated unit square'),'2;1');
FILE_NAME('square.step','2026-01-01T00:00:00',(''),(''),'','','');
FILE_SCHEMA(('AP242_MANAGED_MODEL_BASED_3D_ENGINEERING_MIM_LF { 1 0 10303 442 1 1 4 }'));
ENDSEC;
DATA;
#1 = APPLICATION_PROTOCOL_DEFINITION('international standard',
  'ap242_managed_model_based_3d_engineering',2014,#2);
#2 = APPLICATION_CONTEXT('managed model based 3d engineering');
#3 = SHAPE_DEFINITION_REPRESENTATION(#4,#10);
#4 = PRODUCT_DEFINITION_SHAPE('','',#5);
#5 = PRODUCT_DEFINITION('design','',#6,#9);
#6 = PRODUCT_DEFINITION_FORMATION('','',#7);
#7 = PRODUCT('square','square','',(#8));
#8 = PRODUCT_CONTEXT('',#2,'mechanical');
#9 = PRODUCT_DEFINITION_CONTEXT('part definition',#2,'design');
#10 = SHAPE_REPRESENTATION('',(#11,#30),#19);
#11 = AXIS2_PLACEMENT_3D('',#12,#13,#14);
#12 = CARTESIAN_POINT('',(0.,0.,0.));
#13 = DIRECTION('',(0.,0.,1.));
#14 = DIRECTION('',(1.,0.,0.));
#19 = ( GEOMETRIC_REPRESENTATION_CONTEXT(3) GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#23))
  GLOBAL_UNIT_ASSIGNED_CONTEXT((#20,#21,#22)) REPRESENTATION_CONTEXT('','') );
#20 = ( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT(.MILLI.,.METRE.) );
#21 = ( NAMED_UNIT(*) PLANE_ANGLE_UNIT() SI_UNIT($,.RADIAN.) );
#22 = ( NAMED_UNIT(*) SI_UNIT($,.STERADIAN.) SOLID_ANGLE_UNIT() );
#23 = UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-07),#20,'distance_accuracy_value','');
#30 = TRIANGULATED_FACE('',#31,4,((0.,0.,1.),(0.,0.,1.),(0.,0.,1.),(0.,0.,1.)),$,
  (1,2,3,4),((1,2,3),(1,3,4)));
#31 = COORDINATES_LIST('',4,((0.,0.,0.),(2.,0.,0.),(2.,1.5,0.),(0.,1.5,0.)));
ENDSEC;
END-ISO-10303-21;
"""


def test_triangulated_step_file_is_listed_and_refused(tmp_path, capsys):
    """A mesh-only STEP file: its faces are listed as tessellated, meshing it says why not."""
    from cadquad._cli import main

    path = tmp_path / "square.step"
    path.write_text(_TRIANGULATED_STEP)
    (face,) = ocp.describe(path)
    assert face["surface"] == "Tessellated" and not face["planar"]
    assert face["area"] == pytest.approx(3.0) and face["n_edges"] == 0
    assert main(["info", str(path), "--size", "0.5"]) == 0
    assert "Tessellated" in capsys.readouterr().out
    with pytest.raises(cadquad.CADError, match=r"square\.step: .*no B-rep surfaces"):
        cadquad.mesh(path, 0.5)
    with pytest.raises(cadquad.CADError, match="no B-rep surfaces"):
        cadquad.mesh(path, 0.5, errors="skip")


def _tessellated_face(face):
    """A face that is only a triangulation (no surface, no edges), made from ``face``."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS_Face

    BRepMesh_IncrementalMesh(face, 0.1)
    tri = BRep_Tool.Triangulation_s(face, TopLoc_Location())
    out = TopoDS_Face()
    BRep_Builder().MakeFace(out, tri)
    return out


def test_tessellated_faces_are_skipped_beside_brep_faces():
    tessellated = bd.Face(_tessellated_face(bd.Box(1, 1, 1).faces()[0].wrapped))
    comp = bd.Compound([bd.Rectangle(2, 1).faces()[0], tessellated])
    with pytest.warns(UserWarning, match="face 2: tessellated face: no B-rep surface"):
        m = ocp.mesh_shape(comp, 0.25)
    assert m.skipped_faces == {2: "tessellated face: no B-rep surface"}
    assert list(m.faces) == [1] and m.n_quads == 32 and not m.failed_faces
    _check_face_invariants(m)
    assert [d["surface"] for d in ocp.describe(comp)] == ["Plane", "Tessellated"]


def _occt_failure():
    """Make OCCT raise a real kernel exception (Standard_NullObject: a null surface)."""
    from OCP.GeomAdaptor import GeomAdaptor_Surface

    GeomAdaptor_Surface().Load(None)


@pytest.mark.parametrize(
    "where, doing", [("_plane_frame", "reading its surface"), ("_walk_wires", "walking its wires")]
)
def test_kernel_exception_in_a_face_is_a_cad_error(monkeypatch, where, doing):
    part = bd.Box(2, 1, 1)
    bad = ocp.face_ids(part)[3]
    real = getattr(ocp, where)

    def flaky(face, *args):
        if face.IsSame(bad):
            _occt_failure()
        return real(face, *args)

    monkeypatch.setattr(ocp, where, flaky)
    with pytest.raises(cadquad.CADError, match=f"face 3: OCCT failed {doing} .Standard_NullObject"):
        ocp.mesh_shape(part, 0.25)
    m = ocp.mesh_shape(part, 0.25, errors="skip")
    assert list(m.failed_faces) == [3] and "Standard_NullObject" in m.failed_faces[3]
    assert sorted(m.faces) == [1, 2, 4, 5, 6]
    _check_face_invariants(m)
    if where == "_plane_frame":
        with pytest.raises(cadquad.CADError, match="face 3: OCCT failed describing it"):
            ocp.describe(part)


def test_kernel_exception_in_an_edge_is_a_cad_error(monkeypatch):
    part = bd.Box(2, 1, 1)
    real = ocp._curve_kind

    def flaky(curve):
        if curve.Edge().IsSame(ocp.edge_ids(part)[1]):
            _occt_failure()
        return real(curve)

    monkeypatch.setattr(ocp, "_curve_kind", flaky)
    with pytest.raises(cadquad.CADError, match="edge 1: OCCT failed sampling its curve"):
        ocp.mesh_shape(part, 0.25)
    m = ocp.mesh_shape(part, 0.25, errors="skip")
    # the two faces meeting at edge 1 fail, naming the edge; the other four are meshed
    assert len(m.failed_faces) == 2 and len(m.faces) == 4
    assert all("edge 1: OCCT failed" in why for why in m.failed_faces.values())
    assert 1 not in m.edge_nodes
    _check_face_invariants(m)


def test_python_errors_are_not_disguised_as_kernel_errors(monkeypatch):
    """A bug in cadquad keeps its own exception and traceback, even with errors="skip"."""

    def buggy(face):
        raise AttributeError("a cadquad bug")

    monkeypatch.setattr(ocp, "_plane_frame", buggy)
    with pytest.raises(AttributeError, match="a cadquad bug"):
        ocp.mesh_shape(bd.Box(1, 1, 1), 0.5, errors="skip")


@pytest.mark.parametrize(
    "make",
    [
        lambda: bd.Pos(1, 2, 3) * bd.Cylinder(2, 3),
        lambda: bd.Rot(20, 30, 0) * bd.Cone(2, 1, 3),
        lambda: bd.Torus(3, 1),
    ],
    ids=["cylinder", "cone", "torus"],
)
def test_face_evaluators_of_the_brep_protocol(make):
    """The evaluators cadquad._brep may ask of a face: points, derivatives and normals
    at (u, v), and the projection of a point back to (u, v), located shapes included."""
    from OCP.BRepTools import BRepTools

    model = ocp._Model(ocp.as_shape(make()))
    model.classify()
    curved = [f for f in model.faces.values() if f.smap is not None]
    assert curved
    for face in curved:
        u0, u1, v0, v1 = BRepTools.UVBounds_s(face.shape)
        t = np.array([[0.3, 0.6], [0.8, 0.2], [0.55, 0.45]])
        uv = np.column_stack([u0 + t[:, 0] * (u1 - u0), v0 + t[:, 1] * (v1 - v0)])
        P = face.surface_points(uv)
        np.testing.assert_allclose(face.surface_points(face.project(P)), P, atol=1e-9)
        du, dv = face.surface_derivatives(uv)
        e = 1e-6
        for d, step in ((du, [e, 0]), (dv, [0, e])):
            fd = (face.surface_points(uv + step) - face.surface_points(uv - step)) / (2 * e)
            np.testing.assert_allclose(d, fd, atol=1e-6 * (1 + np.abs(fd).max()))
        n = np.cross(du, dv)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        sign = -1 if face.shape.Orientation().name.endswith("REVERSED") else 1
        np.testing.assert_allclose(face.surface_normals(uv), sign * n, atol=1e-12)
