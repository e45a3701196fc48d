"""Real parts cadquad had not seen (benchmarks/extra-step/robust/; sources: its SOURCES.tsv).

One test per bug found on them: the fixed ones must stay fixed; the ones still open are
strict xfails that say where the fault is, so they turn into failures once it is mended.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import cadquad

bd = pytest.importorskip("build123d")
ocp = pytest.importorskip("cadquad.adapters.ocp")

PARTS = Path(__file__).parents[1] / "benchmarks" / "extra-step" / "robust"


def _free_edges(quads) -> int:
    q = np.asarray(quads, dtype=np.int64)
    a, b = q.reshape(-1), np.roll(q, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * (int(q.max()) + 1) + np.maximum(a, b)
    _, uses = np.unique(key, return_counts=True)
    return int((uses == 1).sum())


# -- fixed: a face with no edge at all (its STEP bound missing) -----------------------
def test_unbounded_face_in_a_step_file_is_skipped_not_estimated_as_infinite():
    # OCCT's bug33665 file: a cube whose sixth ADVANCED_FACE names a bound that is not in
    # the file, so OCCT reads it as a whole, infinite plane. Before: its area 8e100 went
    # into the element estimate and every size raised TooManyElementsError.
    path = PARTS / "occt_bug33665.step"
    with pytest.warns(UserWarning, match="unbounded face"):
        m = cadquad.mesh(path, size=2.0)
    assert set(m.skipped_faces) == {6} and "no boundary edges" in m.skipped_faces[6]
    assert sorted(m.faces) == [1, 2, 3, 4, 5]
    assert cadquad.quality(m).sj_min > 0.9  # five 20 x 20 squares
    assert _free_edges(m.quads) == 4 * 10  # the open side's four edges, 10 segments each
    est = ocp.estimate(path, 2.0)
    assert est["skipped"] == 1 and est["quads"] < 1000
    assert np.allclose(est["extent"], 20.0, rtol=1e-6)  # the box of the faces to mesh


def test_unbounded_face_in_memory_is_skipped_beside_a_solid():
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.gp import gp_Pln

    infinite = BRepBuilderAPI_MakeFace(gp_Pln()).Face()  # a plane with no wire
    shape = bd.Compound([bd.Box(1, 1, 1), bd.Face(infinite)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(shape, size=0.25)
        info = ocp.describe(shape)
    assert list(m.skipped_faces) == [7]
    assert info[6]["flattening"] is None and "unbounded" in info[6]["reason"]
    assert _free_edges(m.quads) == 0  # the box itself stays closed
    assert cadquad.quality(m).sj_min > 0.9


# -- fixed: a B-spline meridian revolved about an axis both its ends lie on ----------
def test_revolved_bspline_ball_is_meshed_as_a_lens():
    # the ABC part of OCCT's bug32596 has such a face (radius 9.5): the check that u is a
    # rotation probed the meridian table between its samples, where its interpolation of a
    # curved meridian is off by 5e-5, over the 3e-5 allowed; the face was then skipped
    # as "poles on more than one side: not supported"
    r = 10.0
    a = np.linspace(-np.pi / 2, np.pi / 2, 9)
    xz = [(r * np.cos(t), r * np.sin(t)) for t in a]
    xz[0], xz[-1] = (0.0, -r), (0.0, r)
    with bd.BuildPart() as ball:
        with bd.BuildSketch(bd.Plane.XZ):
            with bd.BuildLine():
                bd.Spline(*xz)
                bd.Line((0, r), (0, -r))
            bd.make_face()
        bd.revolve(axis=bd.Axis.Z)
    (info,) = ocp.describe(ball.part)
    assert info["surface"] == "SurfaceOfRevolution" and info["flattening"] == "lens"
    m = cadquad.mesh(ball.part, size=2.0)
    assert not m.skipped_faces and m.n_quads > 100
    assert cadquad.quality(m).sj_min > 0.1
    assert _free_edges(m.quads) == 0


# -- fixed: a coarse strip on a cylinder folded over its seam -------------------------
def _edge_uses(quads) -> np.ndarray:
    q = np.asarray(quads, dtype=np.int64)
    a, b = q.reshape(-1), np.roll(q, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * (int(q.max()) + 1) + np.maximum(a, b)
    return np.unique(key, return_counts=True)[1]


@pytest.mark.parametrize("edge_op", ["fillet", "chamfer"])
@pytest.mark.parametrize("size", [87.0, 120.0])
def test_coarse_cylinder_strip_does_not_fold_over_its_seam(edge_op, size):
    # OCCT's ec_exhaust-A at h = diagonal / 30 (a 30-radius pipe at h = 87): an interior
    # node of the cylinder's strip was joined to both sides of the seam, so one quad
    # spanned 210 degrees of the pipe; its corners passed the test at the quad's centre
    # normal and the shell had an edge used by four quads. Such a quad is now a fold,
    # which the repair refines.
    pipe = bd.Cylinder(30, 300)
    end = pipe.edges().sort_by(bd.Axis.Z)[0:1]
    part = bd.fillet(end, 5) if edge_op == "fillet" else bd.chamfer(end, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(part, size=size)
    uses = _edge_uses(m.quads)
    assert uses.max() == 2 and uses.min() == 2  # closed and manifold
    assert cadquad.quality(m).sj_min > 0.2


# -- fixed: a hole tangent to the outer boundary, sharing a vertex with it ------------
# Before: never joined at that vertex, the splitter stalled in ring closures (MeshingError
# after 5 repair rounds). Now joined there with two kite quads (_split._Splitter._pinch).
@pytest.mark.parametrize(
    "cut",
    [
        bd.Pos(-3, 0, 0) * bd.Cylinder(2, 2),  # tangent to x = -5 at the hole's seam vertex
        bd.Pos(1, 1, 0) * bd.Cylinder(2, 2),  # tangent to y = 3 away from its seam
        bd.Pos(-2, 0, 0) * bd.Cylinder(2, 2) + bd.Pos(2, 0, 0) * bd.Cylinder(2, 2),  # holes
    ],
    ids=["side", "top", "two-holes"],
)
def test_plate_with_a_hole_tangent_to_its_side(cut):
    box = bd.Box(10, 6, 1)
    plate = box - cut
    m = cadquad.mesh(plate, size=1.0)
    assert cadquad.quality(m).sj_min > 0
    assert _free_edges(m.quads) == 0
    # every face meshed; the top face's quads cover its CAD area
    assert not m.failed_faces and sorted(m.faces) == list(range(1, len(plate.faces()) + 1))
    P, Q = np.asarray(m.points), np.asarray(m.quads)
    top = Q[np.all(np.isclose(P[Q][..., 2], 0.5), axis=1)]
    X = P[top][..., :2]
    x, y = X[..., 0], X[..., 1]
    signed = 0.5 * (x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y).sum(1)
    assert (signed > 0).all() or (signed < 0).all()  # one orientation, none inverted
    want = max(plate.faces(), key=lambda f: f.center().Z).area
    assert abs(signed.sum()) == pytest.approx(want, rel=0.04)  # less the chords' sagittas


@pytest.mark.slow
def test_gehause_rohteil_every_face():  # faces 39 and 85: tangent holes (fixed)
    path = PARTS / "as_gehause_rohteil.stp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(path, size=1.4, errors="skip")
    assert not m.failed_faces, m.failed_faces


# -- fixed: two-edge B-spline slivers whose edges lie off their surface (tie rod) -------
def test_curved_slivers_whose_edges_lie_off_their_surface_mesh_flat():
    # as_tie_rod faces 17 and 35 (extracted): two-edge B-spline patches 3e-4 wide whose
    # edge curves lie up to 0.01 off the surface. Before: in the surface layout the two
    # edges crossed (face 35: self-intersecting boundary) or the strip lifted onto the
    # surface folded (face 17), and 5 repair rounds only folded their neighbours.
    path = PARTS / "as_tie_rod_slivers.step"
    with pytest.warns(UserWarning, match="sliver face"):
        m = cadquad.mesh(path, size=4.26, errors="skip")
    assert not m.failed_faces, m.failed_faces
    assert sorted(m.faces) == [1, 2]
    assert cadquad.quality(m).sj_min > 0  # every corner, about each face's outward normal
    assert all(fm.quad_normals is None for fm in m.faces.values())  # meshed flat


def test_a_sliver_that_fails_is_not_repaired(monkeypatch):
    # the same faces kept on their surface (as before sliver_plane): they fail, and the
    # repair rounds leave them alone instead of refining around them 5 times
    import cadquad._brep as brep

    monkeypatch.setattr(brep, "sliver_plane", lambda *a: False)
    path = PARTS / "as_tie_rod_slivers.step"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(cadquad.CadquadError, match="no face could be meshed") as info:
            cadquad.mesh(path, size=4.26, errors="skip")
    assert "face 1" in str(info.value) and "face 2" in str(info.value)
    assert "round(s) of local size reduction" not in str(info.value)


@pytest.mark.slow
def test_tie_rod_every_face():
    path = PARTS / "as_tie_rod.step"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(path, size=4.26, errors="skip")
    assert not m.failed_faces, m.failed_faces
    assert _free_edges(m.quads) == 0
    assert cadquad.quality(m).sj_min > 0


# -- fixed: planar slivers with a 1.4° tip, 0.04 wide under h = 2.9 (piattello) --------
def test_sliver_horns_are_meshed_in_horn_mode():
    # occt_bug27453_165-174_piattello faces 3 and 121 (extracted): curved triangles 0.7
    # long and 0.042 wide whose curved side bulges into them (181-182° at its nodes),
    # with a 1.4° tip. Before: the splitter's lines there crossed at grazing angles, the
    # make-up and smoothing pulled nodes across the sides, and 5 repair rounds failed.
    # Now the failed face is meshed again in horn mode (_face._horn_fallback): a row of
    # quads walked into the tip (_split._Splitter._walk_tips).
    path = PARTS / "occt_bug27453_slivers.step"
    m = cadquad.mesh(path, size=2.8865, errors="skip")
    assert not m.failed_faces, m.failed_faces
    assert sorted(m.faces) == [1, 2]
    assert cadquad.quality(m).sj_min > 0  # all quads, none inverted
    P, Q = np.asarray(m.points), np.asarray(m.quads)
    d1, d2 = P[Q[:, 2]] - P[Q[:, 0]], P[Q[:, 3]] - P[Q[:, 1]]
    area = 0.5 * np.linalg.norm(np.cross(d1, d2), axis=1).sum()
    # the CAD area, and the sagittas of the chords of the side that bulges into the sliver
    assert area == pytest.approx(2 * 0.0098623, rel=0.1)
    assert m.n_quads < 60


@pytest.mark.slow
def test_piattello_every_face():
    path = PARTS / "occt_bug27453_165-174_piattello.stp"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(path, size=2.8865, errors="skip")
    assert not m.failed_faces, m.failed_faces
    assert cadquad.quality(m).sj_min > 0


# -- open: a B-spline face with a spike into a 0° corner (OCCT bug32596's ABC part) ----
@pytest.mark.xfail(strict=True, reason="0° spike: layout crossing or a fold at the tip")
def test_spike_into_a_zero_degree_corner():
    # occt_bug32596_abc_0_13 face 4 (extracted; faces 5, 14, 66 are its copies): two
    # edges meet tangentially, the spike 0.05 wide 1 from its tip. At round 0 the flat
    # mesh is valid in horn mode but its thin quads fold on the surface; halving the
    # size brings nodes where the spike is narrower than the layout's error (1e-4 at
    # 0.4 from the tip), and the two edges' nodes cross there (self-intersecting).
    path = PARTS / "occt_bug32596_spike.step"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cadquad.mesh(path, size=0.99, errors="skip")
    assert not m.failed_faces
    assert cadquad.quality(m).sj_min > 0
