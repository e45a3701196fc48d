"""Segment counts that a face's corners need (``Discretization.split_kites``).

A face whose wire has four nodes is one quad, whose corner at a node of angle
``θ`` has the scaled Jacobian ``sin θ``; past ``180° - asin 0.6`` no mesh of those
nodes reaches issue 16's bound, so an edge of the wire gets two more segments.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

cq = pytest.importorskip("cadquery")
ocp = pytest.importorskip("cadquad.adapters.ocp")


def _mesh(shape, size):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ocp.mesh_shape(shape, size)


def _half_cone():
    """A half cone of radius 10 and height 6 (as_nist_ctc_01's: laid flat, a 154°
    sector) on a half disc with a 180° corner at its centre."""
    profile = cq.Workplane("XZ").polyline([(0, 0), (10, 0), (0, 6)]).close()
    return profile.revolve(180, (0, 0, 0), (0, 1, 0)).val()


def _face_of(m, test):
    for f in np.unique(m.face_ids):
        if test(m.points[m.quads[m.face_ids == f]].reshape(-1, 3)):
            return int(f)
    raise AssertionError("no such face")


def test_kite_corners_get_two_quads():
    # at h = 15.5 the generators and radii have one segment each and the semicircle
    # two: the cone's loop is a kite with a 154° corner at the apex (one quad, pillowed:
    # SJ 0.43), the half disc's one with a 180° corner at the centre (0.38); two more
    # segments on the semicircle let two quads split both corners
    m = _mesh(_half_cone(), 15.5)
    assert not m.failed_faces
    cone = _face_of(m, lambda p: (np.ptp(p, axis=0) > 1e-6).all())
    disc = _face_of(m, lambda p: np.ptp(p[:, 2]) < 1e-9)
    assert m.quality(face_id=cone).sj_min > 0.58
    assert m.quality(face_id=disc).sj_min > 0.6
    assert m.quality().sj_min > 0


def test_fine_kites_keep_their_quad():
    # a box at a size above its edges: six one-quad faces, their corners 90°
    m = _mesh(cq.Workplane().box(1, 2, 3).val(), 10.0)
    assert m.n_quads == 6
    assert m.quality().sj_min > 0.999
