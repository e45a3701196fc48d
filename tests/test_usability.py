"""What a new user meets first: reprs, the error for a missing extra, where warnings point."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Point, box

import cadquad
from cadquad import FaceMesh, QuadMesh

# -- reprs ----------------------------------------------------------------------------


def test_reprs_are_one_line_summaries():
    m = cadquad.mesh(box(0, 0, 2, 1).difference(Point(0.6, 0.5).buffer(0.15)), size=0.05)
    assert m.n_quads > 500  # big enough that the dataclass default would print kilobytes
    face = m.faces[0]
    text = repr(face)
    assert "\n" not in text and len(text) < 160, text
    assert text.startswith("FaceMesh(face_id=0, ")
    assert f"nodes={len(face.nodes)}" in text and f"quads={len(face.quads)}" in text
    assert "origin=(0, 0, 0)" in text and "normal=(0, 0, 1)" in text
    assert (
        repr(m) == f"QuadMesh(points={m.n_points}, quads={m.n_quads}, faces=1, skipped=0, failed=0)"
    )
    assert str(m) == repr(m)


def test_face_repr_shows_the_plane_frame():
    face = FaceMesh(
        3,
        np.arange(4),
        [[0, 1, 2, 3]],
        np.zeros((4, 2)),
        [1, 1, 2, 2],
        [0.0, 1.0, 0.0, 1.0],
        origin=[10.0, -2.5, 1 / 3],
        normal=[0.0, -1.0, 0.0],
    )
    assert repr(face) == (
        "FaceMesh(face_id=3, nodes=4, quads=1, plane origin=(10, -2.5, 0.3333) normal=(0, -1, 0))"
    )
    m = QuadMesh(
        np.zeros((4, 3)),
        [[0, 1, 2, 3]],
        [3],
        faces={3: face},
        skipped_faces={1: "cylinder", 2: "cone"},
        failed_faces={4: "why"},
    )
    assert repr(m) == "QuadMesh(points=4, quads=1, faces=1, skipped=2, failed=1)"
