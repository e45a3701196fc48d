"""CAD faces that used to fail: short edges, slivers, crossing boundaries, local repair.

Each test builds a small part with build123d that shows one failure mode of
issues 13 and 17, and checks the mesh that comes out: no failed face, every
quad valid, a closed shell that stays conforming (one node per shared edge
node, each mesh edge in exactly two quads).
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest

import cadquad
from cadquad import _brep as brep
from cadquad import _edgenodes as edgenodes

bd = pytest.importorskip("build123d")
ocp = pytest.importorskip("cadquad.adapters.ocp")


def _mesh(shape, size, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ocp.mesh_shape(shape, size, **options)


def _edge_uses(m):
    q = m.quads
    e = np.sort(np.stack([q, np.roll(q, -1, axis=1)], axis=-1).reshape(-1, 2), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    return count


def _check_closed_valid(m, closed=True):
    """Every quad valid, shared edges conforming, and (all-planar solid) a watertight shell."""
    assert not m.failed_faces, m.failed_faces
    assert m.quality().sj_min > 0
    if closed:
        assert not m.skipped_faces
        assert (_edge_uses(m) == 2).all(), "the shell is not watertight"
    else:
        assert (_edge_uses(m) <= 2).all()
    for fid, fm in m.faces.items():
        bnd = fm.edge_ids >= 0
        for e in np.unique(fm.edge_ids[bnd]):
            assert np.isin(m.edge_nodes[int(e)], fm.nodes).all(), f"face {fid}, edge {e}"


def _faces_on_edge(m, eid):
    return [f for f, fm in m.faces.items() if np.isin(m.edge_nodes[eid], fm.nodes).all()]


def _segments_at(m, node):
    """Lengths of the boundary segments (edge node to edge node) that end at ``node``."""
    out = []
    for ids in m.edge_nodes.values():
        for a, b in zip(ids[:-1], ids[1:]):
            if node in (a, b):
                out.append(float(np.linalg.norm(m.points[a] - m.points[b])))
    return out


# -- issue 17: an edge far shorter than the size ---------------------------------------
def test_edge_far_shorter_than_h_is_graded_into():
    # a 0.005 jog in the top of an extruded plate meshed at h = 0.7 (L = h / 140)
    e, h = 0.005, 0.7
    pts = [(0, 0), (5, 0), (5, 2), (2.5, 2), (2.5, 2 + e), (0, 2 + e)]
    m = _mesh(bd.extrude(bd.Polygon(*pts, align=None), 1.0), h)
    _check_closed_valid(m)
    short = [
        k
        for k, ids in m.edge_nodes.items()
        if len(ids) == 2 and np.linalg.norm(m.points[ids[0]] - m.points[ids[1]]) < 2 * e
    ]
    assert short, "the jog edges are meshed"
    floor = max(e, h * edgenodes.SHORT_FLOOR)
    for k in short:
        for node in m.edge_nodes[k]:
            # every segment at the short edge's ends is graded down to about its cap,
            # not h: the short edge is no needle beside segments 140 times longer
            assert max(_segments_at(m, int(node))) < 4 * floor


def test_chain_of_short_edges_keeps_corners_good():
    # a hole given as a 64-gon (edges 0.06 h), as polyline STEP exports have them
    h, r = 1.0, 0.6
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    plate = bd.Polygon(*[(0, 0), (5, 0), (5, 2), (0, 2)], align=None)
    hole = bd.Polygon(*[(2.5 + r * np.cos(a), 1 + r * np.sin(a)) for a in t], align=None)
    m = _mesh(bd.extrude(plate - hole, 1.0), h)
    _check_closed_valid(m)
    # without the grading the corners at the polygon reach scaled Jacobian ~0.03
    assert m.quality().sj_min > 0.25


# -- a sliver face --------------------------------------------------------------------
def test_sliver_face_is_reported_and_meshed_with_one_row():
    # a step of 1e-6 in a profile extruded by 2: its riser is a face 2 x 1e-6,
    # area 2.2e-5 h^2, between two faces meshed at h
    t, h = 1e-6, 0.3
    profile = [(-2, -0.5), (2, -0.5), (2, 0.5 + t), (0, 0.5 + t), (0, 0.5), (-2, 0.5)]
    part = bd.extrude(bd.Polygon(*profile, align=None), 2.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = ocp.mesh_shape(part, h)
    slivers = [w for w in caught if "sliver" in str(w.message)]
    assert len(slivers) == 1
    _check_closed_valid(m)
    tiny = [f for f in m.faces if len(m.faces[f].quads) and _area(m, f) < 1e-3 * h * h]
    assert tiny, "the sliver face is meshed"
    for f in tiny:
        assert f"face {f} " in str(slivers[0].message)
        fm = m.faces[f]
        nb = int((fm.edge_ids >= 0).sum())
        assert (fm.edge_ids >= 0).all(), "no interior node in a sliver"
        assert len(fm.quads) == (nb - 2) // 2  # the fewest quads its boundary allows
        assert m.quality(face_id=f).sj_min > 0


def _area(m, fid):
    P = m.points[m.quads[m.face_ids == fid]]
    return 0.5 * float(np.linalg.norm(np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]), axis=1).sum())


# -- a discretized boundary that crosses itself on a valid CAD face ----------------------
def _arched_plate_with_slot():
    # a plate whose top is an arc of radius 10, with a curved slot 0.02 below it:
    # at h = 2.5 the arc's chords dip 0.09 and cut through the slot
    R, c = 10.0, (0.0, -np.sqrt(75.0))

    def at(r, deg):
        a = np.deg2rad(deg)
        return (c[0] + r * np.cos(a), c[1] + r * np.sin(a))

    outer = bd.Face(
        bd.Wire([bd.Line((-5, 0), (5, 0)), bd.ThreePointArc((5, 0), at(R, 90), (-5, 0))])
    )
    r1, r0 = R - 0.02, R - 0.3
    slot = bd.Face(
        bd.Wire(
            [
                bd.ThreePointArc(at(r1, 70), at(r1, 90), at(r1, 110)),
                bd.Line(at(r1, 110), at(r0, 110)),
                bd.ThreePointArc(at(r0, 110), at(r0, 90), at(r0, 70)),
                bd.Line(at(r0, 70), at(r1, 70)),
            ]
        )
    )
    return bd.extrude(outer - slot, 1.0)


def test_crossing_boundary_gets_nodes_where_it_crosses(monkeypatch):
    part = _arched_plate_with_slot()
    monkeypatch.setattr(edgenodes, "SHORT", 0.0)  # no help from the short-edge caps
    monkeypatch.setattr(brep, "REPAIR_ROUNDS", 0)
    raw = _mesh(part, 2.5, errors="skip")
    crossed = [f for f, msg in raw.failed_faces.items() if "self-intersecting" in msg]
    assert crossed, "the part reproduces a crossing discretization"
    monkeypatch.setattr(brep, "REPAIR_ROUNDS", 5)
    m = _mesh(part, 2.5)
    _check_closed_valid(m, closed=False)  # the arcs are cylinders, skipped
    assert set(crossed) <= set(m.faces)


def test_invalid_cad_face_is_not_repaired():
    # a bow-tie wire crosses itself in the CAD model: no size can help, and the
    # error names the face without claiming a repair
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
    from OCP.gp import gp_Pnt

    poly = BRepBuilderAPI_MakePolygon()
    for p in [(0, 0, 0), (1, 1, 0), (1, 0, 0), (0, 1, 0)]:
        poly.Add(gp_Pnt(*p))
    poly.Close()
    bowtie = BRepBuilderAPI_MakeFace(poly.Wire(), True).Face()
    with pytest.raises(cadquad.GeometryError, match=r"face 1: .*self-intersecting") as info:
        _mesh(bowtie, 0.2)
    assert "round" not in str(info.value)


def _replaced(before, after, eid):
    a, b = after.points[after.edge_nodes[eid]], before.points[before.edge_nodes[eid]]
    return len(a) != len(b) or not np.allclose(a, b)


# -- issue 13: a face that fails validity, repaired across its shared edges --------------
def _plate_with_spike():
    # the top face has a 2.3 degree spike (0.1 wide, 2.45 long) whose root is a
    # reflex corner of 357.7 degrees, as in occt_bm2_lever.stp
    pts = [(0, 0), (10, 0), (10, 4.9), (4, 4.9), (6.45, 5), (0, 5)]
    return bd.extrude(bd.Polygon(*pts, align=None), 1.0)


def test_failing_face_is_repaired_locally_across_shared_edges(monkeypatch, caplog):
    part, h = _plate_with_spike(), 1.5
    monkeypatch.setattr(brep, "REPAIR_ROUNDS", 0)
    before = _mesh(part, h, errors="skip")
    bad = sorted(before.failed_faces)
    assert bad, "the part reproduces the invalid-quad failure"
    assert all("scaled Jacobian" in before.failed_faces[f] for f in bad)
    monkeypatch.undo()
    with caplog.at_level(logging.WARNING, logger="cadquad._brep"):
        after = _mesh(part, h)
    _check_closed_valid(after)
    assert set(bad) <= set(after.faces)
    assert any("local size reduction" in r.getMessage() for r in caplog.records)
    # the edges of the failing faces that were re-placed, and the side faces on them
    moved = [e for e in after.edge_nodes if _replaced(before, after, e)]
    assert any(set(_faces_on_edge(after, e)) & set(bad) for e in moved)
    neighbours = {f for e in moved for f in _faces_on_edge(after, e)} - set(bad)
    assert neighbours, "a neighbour face shares a re-placed edge"
    for f in neighbours:
        # re-meshed with the new edge nodes (conformity itself is _check_closed_valid's)
        assert len(after.faces[f].uv) != len(before.faces[f].uv) or not np.allclose(
            after.faces[f].uv, before.faces[f].uv
        )
    # faces on no re-placed edge keep their mesh exactly
    untouched = set(after.faces) - neighbours - set(bad)
    assert untouched
    for f in untouched:
        assert np.allclose(after.faces[f].uv, before.faces[f].uv)
        assert np.array_equal(after.faces[f].quads, before.faces[f].quads)


def test_repair_in_worker_processes_equals_serial():
    # the capped sizes travel to worker processes (pickled) and give the same mesh
    part = _plate_with_spike()
    serial = _mesh(part, 1.5)
    parallel = _mesh(part, 1.5, workers=2)
    assert not serial.failed_faces and not parallel.failed_faces
    assert np.array_equal(serial.points, parallel.points)
    assert np.array_equal(serial.quads, parallel.quads)
