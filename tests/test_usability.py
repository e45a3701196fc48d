"""What a new user meets first: reprs, the error for a missing extra, where warnings point."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from shapely.geometry import Point, box

import cadquad
from cadquad import DependencyError, FaceMesh, QuadMesh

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
        normal=[-0.0, -1.0, 0.0],  # a -0 prints as 0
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


# -- compiled=True without numba --------------------------------------------------------


@pytest.fixture
def no_numba(monkeypatch):
    """numba made unimportable, and the kernel cache of ``_kernels`` forgotten."""
    from cadquad import _kernels

    monkeypatch.delenv("CADQUAD_NO_NUMBA", raising=False)
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` raises ImportError
    monkeypatch.setattr(_kernels, "_TRIED", False)
    monkeypatch.setattr(_kernels, "_KERNELS", None)


def test_compiled_without_numba_names_the_extra(no_numba):
    plate = box(0, 0, 1, 1)
    with pytest.raises(DependencyError, match=re.escape("pip install 'cadquad[fast]'")):
        cadquad.mesh(plate, size=0.25, compiled=True)
    from cadquad._sizes import as_size_function
    from cadquad._split import split_loops

    loop = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    with pytest.raises(DependencyError, match="cadquad\\[fast\\]"):
        split_loops([loop], as_size_function(0.5), compiled=True)
    # automatic and explicit numpy still mesh, and identically
    auto = cadquad.mesh(plate, size=0.25)
    ref = cadquad.mesh(plate, size=0.25, compiled=False)
    np.testing.assert_array_equal(auto.quads, ref.quads)


def test_compiled_without_numba_is_not_a_skipped_face(no_numba):
    """errors='skip' lists failing faces; a missing extra is no face's fault and is raised."""
    from shapely.geometry import MultiPolygon

    two = MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1)])
    with pytest.raises(DependencyError, match="cadquad\\[fast\\]"):
        cadquad.mesh(two, size=0.25, compiled=True, errors="skip")
    pytest.importorskip("build123d")
    import build123d as bd

    with pytest.raises(DependencyError, match="cadquad\\[fast\\]"):
        cadquad.mesh(bd.Box(2, 1, 1), size=0.5, compiled=True, errors="skip")


def test_compiled_with_numba_disabled_says_so(no_numba, monkeypatch):
    monkeypatch.setenv("CADQUAD_NO_NUMBA", "1")
    with pytest.raises(DependencyError, match="CADQUAD_NO_NUMBA"):
        cadquad.mesh(box(0, 0, 1, 1), size=0.25, compiled=True)


# -- warnings point at the caller's line ---------------------------------------------


def _skipped_face_warning(record):
    hits = [w for w in record if "cadquad cannot mesh" in str(w.message)]
    assert len(hits) == 1, [str(w.message) for w in record]
    return hits[0]


def test_skipped_faces_warning_points_at_the_callers_line():
    cq = pytest.importorskip("cadquery")
    part = cq.Workplane().box(4, 3, 1).faces(">Z").workplane().hole(1)
    with pytest.warns(UserWarning, match="cadquad cannot mesh") as record:
        line = sys._getframe().f_lineno + 1
        mesh = cadquad.mesh(part, size=0.5, curved=False)
    w = _skipped_face_warning(record)
    assert (w.filename, w.lineno) == (__file__, line)
    assert len(mesh.skipped_faces) == 1


def test_plugin_warning_points_at_the_callers_line():
    cq = pytest.importorskip("cadquery")
    from cadquad.adapters import cadquery as cqa

    cqa.register()
    try:
        wp = cq.Workplane().box(4, 3, 1).faces(">Z").workplane().hole(1)
        with pytest.warns(UserWarning, match="cadquad cannot mesh") as record:
            line = sys._getframe().f_lineno + 1
            mesh = wp.quadmesh(0.5, curved=False)
    finally:
        cqa.unregister()
    w = _skipped_face_warning(record)
    assert (w.filename, w.lineno) == (__file__, line)
    assert mesh.n_quads > 0


def test_build123d_warning_points_at_the_callers_line():
    bd = pytest.importorskip("build123d")
    from cadquad.adapters import build123d as bda

    part = bd.Box(4, 3, 1) - bd.Cylinder(0.5, 2)
    with pytest.warns(UserWarning, match="cadquad cannot mesh") as record:
        line = sys._getframe().f_lineno + 1
        bda.mesh(part, size=0.5, curved=False)
    w = _skipped_face_warning(record)
    assert (w.filename, w.lineno) == (__file__, line)


# -- progress callback ----------------------------------------------------------------


def test_progress_callback_counts_polygons_and_cad_faces():
    from shapely.geometry import MultiPolygon

    calls = []
    cadquad.mesh(
        MultiPolygon([box(0, 0, 1, 1), box(2, 0, 3, 1), box(4, 0, 5, 1)]),
        size=0.25,
        progress=lambda d, t: calls.append((d, t)),
    )
    assert calls == [(0, 3), (1, 3), (2, 3), (3, 3)]
    bd = pytest.importorskip("build123d")
    # a plate with two slots: top and bottom are located copies of one kernel face,
    # meshed once and copied; each counts
    part = (
        bd.Box(6, 3, 1) - bd.Pos(-1.5, 0, 0) * bd.Box(1, 1, 2) - bd.Pos(1.5, 0, 0) * bd.Box(1, 1, 2)
    )
    for workers in (None, 2):
        calls = []
        mesh = cadquad.mesh(
            part, size=0.5, workers=workers, progress=lambda d, t, c=calls: c.append((d, t))
        )
        n = len(mesh.faces)
        assert calls == [(k, n) for k in range(n + 1)], (workers, calls)


def test_angle_options_are_in_degrees_like_feature_angle():
    from cadquad._api import face_options

    opt = face_options(min_line_angle=5.0, flat_angle_guard=30.0, tip_angle=12.0, retry_guards=(8,))
    assert np.isclose(opt.split.min_line_angle, np.deg2rad(5.0))
    assert np.isclose(opt.split.flat_angle_guard, np.deg2rad(30.0))
    assert np.isclose(opt.tip_angle, np.deg2rad(12.0))
    assert np.allclose(opt.retry_guards, [np.deg2rad(8.0)])
    # the defaults, written in degrees, change nothing
    a = cadquad.mesh(box(0, 0, 2, 1), size=0.2, min_line_angle=5.0, flat_angle_guard=30.0)
    b = cadquad.mesh(box(0, 0, 2, 1), size=0.2)
    assert np.array_equal(a.quads, b.quads)
