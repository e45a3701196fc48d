"""Strips narrower than the size: the two sides' counts tied and their nodes matched
(``cadquad._strips``; issue 14 bar 1: as_house_walls' floor plan, the tea cup's fillets)."""

import numpy as np
import pytest

cq = pytest.importorskip("cadquery")

import cadquad  # noqa: E402

H = 1.0
WALL = 0.4  # the strips are 0.4 h wide: one quad across


def _edges_of(mesh, fid):
    """Per CAD edge of face ``fid``: its node points, first to last."""
    on = {int(e) for e in mesh.faces[fid].edge_ids if e >= 0}
    return {e: mesh.points[mesh.edge_nodes[e]] for e in on}


def _strip_faces(mesh, width):
    """The faces whose area is about their boundary length / 2 times ``width``."""
    out = []
    for fid, fm in mesh.faces.items():
        pts = mesh.points[fm.nodes]
        area = sum(
            0.5 * np.linalg.norm(np.cross(pts[q[2]] - pts[q[0]], pts[q[3]] - pts[q[1]]))
            for q in fm.quads
        )
        perimeter = sum(
            np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in _edges_of(mesh, fid).values()
        )
        if area < 0.6 * width * perimeter:
            out.append(fid)
    return out


def test_frame_walls_thinner_than_h_are_matched_rectangles():
    # a rectangular frame whose walls are 0.4 h wide, extruded 3 h: top and bottom are strips
    shape = cq.Workplane().rect(10 + 2 * WALL, 6 + 2 * WALL).rect(10, 6).extrude(3)
    mesh = cadquad.mesh(shape, size=H)
    strips = _strip_faces(mesh, WALL)
    assert len(strips) == 2
    for fid in strips:
        edges = _edges_of(mesh, fid)
        assert len(edges) == 8
        for e, pts in edges.items():
            d = pts[-1] - pts[0]
            d /= np.linalg.norm(d)
            # the parallel edge across the wall: same count, nodes across each other
            across = [
                o
                for o, q in edges.items()
                if o != e
                and abs(abs(np.dot(d, (q[-1] - q[0]) / np.linalg.norm(q[-1] - q[0]))) - 1) < 1e-9
                and abs(np.linalg.norm(np.cross(q[0] - pts[0], d)) - WALL) < 1e-6
            ]
            assert len(across) == 1, (fid, e)
            other = edges[across[0]]
            # the nodes of the shorter side lie across from the longer side's, which has
            # a segment more at each L-corner (the corner's square, 0.4 h)
            short, long_ = sorted((pts, other), key=lambda p: np.linalg.norm(p[-1] - p[0]))
            assert len(long_) - len(short) == 2, (fid, e, across[0])
            t_short = np.sort((short - pts[0]) @ d)
            t_long = np.sort((long_ - pts[0]) @ d)
            gap = np.abs(t_short[:, None] - t_long[None, :]).min(axis=1)
            assert np.median(gap) < 1e-6, (fid, e, gap)
        # staggered (counted and placed each side by its own length): 0.411
        assert cadquad.quality(mesh, face_id=fid).sj_min > 0.9


def test_thin_annulus_has_matched_circles():
    # a tube of wall 0.4 h: its ends are annuli, closed edges of 34 and 31.4 h
    shape = cq.Workplane().circle(5 + WALL).circle(5).extrude(3)
    mesh = cadquad.mesh(shape, size=H)
    strips = _strip_faces(mesh, WALL)
    assert len(strips) == 2
    for fid in strips:
        circles = list(_edges_of(mesh, fid).values())
        assert len(circles) == 2 and len(circles[0]) == len(circles[1])
        # every node of one circle at the polar angle of a node of the other (up to the
        # chords the projection runs on; staggered: up to half a segment)
        ang = [np.sort(np.arctan2(c[:-1, 1], c[:-1, 0])) for c in circles]
        assert np.abs(ang[0] - ang[1]).max() < 0.05 * 2 * np.pi / len(ang[0])
        assert cadquad.quality(mesh, face_id=fid).sj_min > 0.9


def _across_unmatched(mesh, fid, width):
    """Nodes of the face's edges along x with no node straight across the wall (on an edge
    along x the wall's width away that reaches past them), as (x, y) pairs."""
    rows = []  # (y, x_min, x_max, node xs) per edge along x
    for pts in _edges_of(mesh, fid).values():
        d = pts[-1] - pts[0]
        if abs(d[1]) < 1e-9 * np.linalg.norm(d):
            rows.append((pts[0, 1], pts[:, 0].min(), pts[:, 0].max(), pts[:, 0]))
    out = []
    for y, _, _, xs in rows:
        for x in xs:
            for y2, lo, hi, xs2 in rows:
                across = abs(abs(y2 - y) - width) < 1e-6
                if across and lo + 1e-6 < x < hi - 1e-6 and np.abs(xs2 - x).min() > 1e-6:
                    out.append((round(float(x), 3), round(float(y), 3)))
    return out


def _walls(stub: bool):
    # a frame of walls 0.4 h wide, a cross wall inside (T-junctions: the frame's inner side
    # is split where it comes in, the outer side is one edge) and, with ``stub``, a stub wall
    # outside (the outer side split too, elsewhere: staggered T-junctions)
    shape = cq.Workplane().rect(10 + 2 * WALL, 6 + 2 * WALL).rect(10, 6).extrude(3)
    shape = shape.union(cq.Workplane().center(1.3, 0).rect(WALL, 6.2).extrude(3))
    if stub:
        shape = shape.union(cq.Workplane().center(-2.0, 3 + WALL + 0.9).rect(WALL, 2).extrude(3))
    return shape


@pytest.mark.parametrize("stub", [False, True], ids=["chain", "staggered"])
def test_walls_meeting_in_t_junctions_are_matched(stub):
    mesh = cadquad.mesh(_walls(stub), size=H)
    strips = [f for f in _strip_faces(mesh, WALL) if len(_edges_of(mesh, f)) > 8]
    assert len(strips) == 2  # the plan's top and bottom
    for fid in strips:
        # every node along the long walls has one across (the cross walls' mouths too:
        # the side facing them has nodes across from their corners)
        assert _across_unmatched(mesh, fid, WALL) == [], fid
        # each side placed by its own length: SJ 0.567 (one side split), 0.441 (both)
        assert cadquad.quality(mesh, face_id=fid).sj_min > 0.9


def _sector(r, R, a0, a1, width, rise):
    # an annular sector r..R of a ring ``width`` high, revolved from a0 to a1 degrees, its
    # top rising by ``rise`` from the outer radius to the inner (a cone; 0: flat)
    prof = cq.Workplane("XZ").polyline([(r, 0), (R, 0), (R, width), (r, width + rise)]).close()
    return prof.revolve(a1 - a0, (0, 0, 0), (0, 1, 0)).rotate((0, 0, 0), (0, 0, 1), a0)


def test_strip_on_a_cylinder_facing_a_chain_is_matched():
    # a ring 0.4 h high (its outer cylinder face is a strip), flat on top up to 150 degrees
    # and a cone beyond: the strip's top side is two arcs meeting where the cone starts,
    # its bottom one arc (a chain on a curved face, as a screw's thread flank)
    R = 5.0
    shape = _sector(3.0, R, 0, 150, WALL, 0.0).union(_sector(3.0, R, 150, 200, WALL, 0.5))
    mesh = cadquad.mesh(shape, size=H)
    outer = [
        f
        for f, fm in mesh.faces.items()
        if np.allclose(np.linalg.norm(mesh.points[fm.nodes][:, :2], axis=1), R, atol=1e-6)
    ]
    assert len(outer) == 1
    fid = outer[0]
    pts = mesh.points[mesh.faces[fid].nodes]
    ang = {}
    for z in (0.0, WALL):
        on = pts[np.abs(pts[:, 2] - z) < 1e-6]
        ang[z] = np.sort(np.arctan2(on[:, 1], on[:, 0]))
    # one count on both sides (the top's two arcs summed), every node across from one
    assert len(ang[0.0]) == len(ang[WALL]) > 10
    spacing = np.diff(ang[0.0]).mean()
    assert np.abs(ang[0.0] - ang[WALL]).max() < 0.05 * spacing
    # each side counted and placed by its own length: SJ 0.636
    assert cadquad.quality(mesh, face_id=fid).sj_min > 0.9
