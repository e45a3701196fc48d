"""Segment counts that a face's corners need (``Discretization.split_kites``,
``Discretization.mend_counts``).

A face whose wire has four nodes is one quad, whose corner at a node of angle
``θ`` has the scaled Jacobian ``sin θ``; past ``180° - asin 0.6`` no mesh of those
nodes reaches issue 16's bound, so an edge of the wire gets two more segments.
A larger face that its worst pass leaves under the bound gets two more segments
on an edge near its worst corner (and on the far side of a strip beyond it),
where that lifts it and lowers no face on those edges under its bound.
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


def _notched_plate():
    """as_ANC101 face 41's U: a 39.2 x 10 plate with an 18.8 x 5 notch, 5 thick."""
    outline = [(0, 0), (9.48, 0), (9.48, 5), (28.3, 5), (28.3, 0), (39.2, 0), (39.2, 10), (0, 10)]
    return cq.Workplane("XY").polyline(outline).close().extrude(5).val()


def _hairpin_groove():
    """as_nist_ctc_01's engraved S turn: a groove 4.6 wide and 2 deep, two straight
    legs joined by a 180° turn (radii 6.8 and 2.2), cut into a 50 x 30 x 10 block."""

    def region(r):
        disc = cq.Workplane("XY").circle(r).extrude(2)
        return disc.union(cq.Workplane("XY").center(-10, 0).rect(20, 2 * r).extrude(2))

    groove = region(6.8).cut(region(2.2)).translate((0, 0, 8))
    return cq.Workplane("XY").center(-5, 0).rect(50, 30).extrude(10).cut(groove).val()


def _worst_per_face(m):
    """Each face's worst SJ; and the surface closed: every edge in two quads (the
    faces on a changed edge meshed with its new nodes, the others with their own)."""
    q = np.asarray(m.quads)
    pairs = np.sort(np.stack([q, np.roll(q, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    _, uses = np.unique(pairs, axis=0, return_counts=True)
    assert (uses == 2).all()
    return {int(f): m.quality(face_id=int(f)).sj_min for f in np.unique(m.face_ids)}


def test_notched_plate_side_gets_segments():
    # at h = 8 the plate's 10-long ends, its legs' 9.5-long feet and 5-deep notch sides
    # have one segment each: the face beside the notch is 0.52 (a quad corner of 31°
    # at the foot of the end), which no free node mends; two more segments on an
    # edge by that corner lift it, and every face here has corners of 90° (bound 0.6)
    m = _mesh(_notched_plate(), 8.0)
    assert not m.failed_faces
    worst = _worst_per_face(m)
    assert min(worst.values()) >= 0.6, worst


def test_letter_turn_gets_segments():
    # at h = 10 the groove's floor is one quad across, its turn's outer arc has two
    # segments against one on the inner (0.56); two more on the outer arc need two
    # more on the far side of the wall beyond it (a strip of one quad: 0.37 else)
    m = _mesh(_hairpin_groove(), 10.0)
    assert not m.failed_faces
    worst = _worst_per_face(m)
    floor = _face_of(m, lambda p: np.ptp(p[:, 2]) < 1e-9 and abs(p[0, 2] - 8) < 1e-9)
    assert worst[floor] >= 0.6, worst
    assert min(worst.values()) >= 0.6, worst


def test_faces_at_their_bound_are_not_mended(monkeypatch):
    # every face at its bound: the mending meshes nothing again, changes nothing
    from cadquad._edgenodes import Discretization

    shape = _notched_plate()
    m = _mesh(shape, 7.0)
    assert min(_worst_per_face(m).values()) >= 0.6
    calls = []
    mend = Discretization.mend_counts

    def counted(self, worst, remesh, keep):
        def spied(fids):
            calls.append(fids)
            return remesh(fids)

        return mend(self, worst, spied, keep)

    monkeypatch.setattr(Discretization, "mend_counts", counted)
    again = _mesh(shape, 7.0)
    assert not calls
    assert np.array_equal(again.points, m.points) and np.array_equal(again.quads, m.quads)


def test_mending_meshes_no_boundary_twice(monkeypatch):
    # count mending tries an edge on the face alone, then with its neighbours, and puts
    # back the edges it does not keep: the face's mesh with the same boundary (and the
    # mesh a face had before a try) comes from the driver's memo, not from meshing it
    # again, and the result is the mesh meshing again gives
    from cadquad import _brep
    from cadquad._edgenodes import Discretization

    shape = _hairpin_groove()
    seen, again, in_mend = set(), [], [False]
    job, mend = _brep.mesh_face_job, Discretization.mend_counts

    def counted(j):
        key = (j[0], np.concatenate(j[1]).tobytes(), j[4])
        if in_mend[0] and key in seen:
            again.append(j[0])
        seen.add(key)
        return job(j)

    def flagged(self, *args):
        in_mend[0] = True
        try:
            return mend(self, *args)
        finally:
            in_mend[0] = False

    monkeypatch.setattr(_brep, "mesh_face_job", counted)
    monkeypatch.setattr(Discretization, "mend_counts", flagged)
    m = _mesh(shape, 10.0)
    assert not again, again
    assert len(seen) > 2  # the mending tried something
    monkeypatch.setattr(_brep, "_memo_key", lambda *a: object())  # never found: meshed again
    seen.clear()
    ref = _mesh(shape, 10.0)
    assert again  # without the memo, faces are meshed again with the same boundary
    assert np.array_equal(ref.points, m.points) and np.array_equal(ref.quads, m.quads)


def test_mending_reuses_meshes_of_an_earlier_round(monkeypatch):
    # a face whose tried edges were put back gets the mesh it had, even when that mesh
    # was made in another round than the mending's (another memo key: on a part with a
    # repair round every face tried in vain was meshed once more at the end); simulated
    # by marking the driver's meshes as made in a repair round, a face's tries rejected
    from cadquad import _brep
    from cadquad._edgenodes import Discretization

    shape = _hairpin_groove()
    memo, job, mend = _brep._memo, _brep.mesh_face_job, Discretization.mend_counts
    made, again, flip = {}, [], [False]

    def seeded(prepared, points, results, lifted, made_in):
        for f in made_in:
            made_in[f] ^= flip[0]
        made.update({f: np.concatenate([uv for *_, uv in prepared[f]]).tobytes() for f in results})
        return memo(prepared, points, results, lifted, made_in)

    def counted(j):
        if made.get(j[0]) == np.concatenate(j[1]).tobytes():
            again.append(j[0])
        return job(j)

    def first_rejected(self, worst, remesh, keep):
        calls = []

        def judged(fids):  # every try on the first face tried rejected
            calls.append(fids)
            got = remesh(fids)
            return None if calls[0][0] in fids else got

        return mend(self, worst, judged, keep)

    monkeypatch.setattr(_brep, "_memo", seeded)
    monkeypatch.setattr(_brep, "mesh_face_job", counted)
    monkeypatch.setattr(Discretization, "mend_counts", first_rejected)
    ref = _mesh(shape, 10.0)
    assert made and not again, again
    flip[0] = True
    made.clear()
    m = _mesh(shape, 10.0)
    assert made and not again, again
    assert np.array_equal(ref.points, m.points) and np.array_equal(ref.quads, m.quads)
