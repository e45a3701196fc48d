"""The solver check of issue 14: a closed cylinder with flat end caps under
internal pressure, S4 shells, solved by CalculiX.

Away from the caps the membrane stresses of a thin cylinder are statically
determinate: hoop p R / t, axial p R / (2 t), whatever the material; both
within 2 %. R / t = 100; the middle half of the length is more than 10
bending lengths sqrt(R t) from either cap. The mesh is cadquad's mesh of the CAD
solid (:func:`mesh_source`); the hand-made one of ``fe_cases`` is the reference.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_cases import (
    CCX,
    CYL_L,
    CYL_P,
    CYL_R,
    CYL_T,
    NU,
    E,
    closed_cylinder_mesh,
    cylinder_stresses,
)

import cadquad

pytestmark = pytest.mark.skipif(CCX is None, reason="CalculiX (ccx) is not installed")

H = 0.1  # element size: 64 quads around, 40 along


def mesh_source(h: float) -> cadquad.QuadMesh:
    """The closed cylinder (R = CYL_R, axis z from 0 to CYL_L) as an outward quad shell:
    cadquad's mesh of the CAD solid (its side, a periodic face with a seam, and two caps)."""
    bd = pytest.importorskip("build123d")
    return cadquad.mesh(bd.extrude(bd.Circle(CYL_R), CYL_L), size=h)


def test_the_hand_made_and_the_cad_cylinder_agree_on_what_they_hold():
    """The hand-made mesh (fe_cases) is the reference the CAD mesh replaced."""
    hand, cad = closed_cylinder_mesh(H, R=CYL_R, L=CYL_L), mesh_source(H)
    for m in (hand, cad):
        r = cadquad.check_shell(m)
        assert r.closed and r.oriented and r.outward
    assert abs(cadquad.check_shell(cad).volume / cadquad.check_shell(hand).volume - 1) < 0.01
    assert {f.surface for f in cad.faces.values()} == {"plane", "cylinder"}


@pytest.fixture(scope="module", params=["S4", "S4R"])
def solved(request, tmp_path_factory):
    mesh = mesh_source(H)
    report = cadquad.check_shell(mesh)
    assert report.outward, report  # internal pressure = positive P needs outward normals
    return request.param, cylinder_stresses(mesh, tmp_path_factory.mktemp("ccx_cyl"), request.param)


def test_cylinder_hoop_and_axial_stress_within_2_percent(solved):
    etype, res = solved
    hoop_ref, axial_ref = CYL_P * CYL_R / CYL_T, CYL_P * CYL_R / (2 * CYL_T)
    hoop = res["hoop"] / hoop_ref - 1
    axial = res["axial"] / axial_ref - 1

    def pct(e):
        return f"{100 * e.mean():+.2f} % [{100 * e.min():+.2f}, {100 * e.max():+.2f}]"

    print(
        f"\nclosed cylinder, {res['n_quads']} {etype}, {len(hoop)} nodes in the middle half: "
        f"hoop error {pct(hoop)}, axial error {pct(axial)}"
    )
    assert abs(hoop.mean()) < 0.02 and abs(axial.mean()) < 0.02
    if etype == "S4":  # the bar: at every node
        assert np.abs(hoop).max() < 0.02
        assert np.abs(axial).max() < 0.02
    else:
        # S4R expands into one-point C3D8R bricks: the nodal axial stress carries an
        # hourglass pattern of about +-9 % around the right mean (measured 2026-12-15)
        assert np.abs(hoop).max() < 0.05
        assert np.abs(axial).max() < 0.15


def test_cylinder_expands_outward(solved):
    # positive *DLOAD P pushes along the element normal (outward here): the wall
    # moves out by (1 - nu / 2) p R^2 / (E t); the 3-2-1 supports may shift the
    # body rigidly a little, which the mean over a ring of nodes cancels
    _, res = solved
    ur = res["ur"]
    expected = (1 - NU / 2) * CYL_P * CYL_R**2 / (E * CYL_T)
    print(f"\nradial displacement mean {ur.mean():.5e} (thin shell {expected:.5e})")
    assert (ur > 0).all()
    assert ur.mean() == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("flip", [False, True])
def test_positive_shell_pressure_pushes_along_the_element_normal(tmp_path, flip):
    # the convention the README states: a square plate, edges held, P = 1 moves
    # along +z when its quads run counter-clockwise about +z, along -z reversed
    from fe_cases import MATERIAL, _ids, read_frd, run_ccx
    from shapely.geometry import box

    plane = cadquad.mesh(box(0, 0, 1, 1), size=0.25)
    quads = plane.quads[:, ::-1] if flip else plane.quads
    mesh = cadquad.QuadMesh(plane.points, quads, np.ones(len(quads), int))
    mesh.write(
        tmp_path / "plate_mesh.inp", element_type="S4", shell_thickness=0.01, material="STEEL"
    )
    P = mesh.points
    rim = np.flatnonzero(np.isclose(P[:, :2], 0).any(1) | np.isclose(P[:, :2], 1).any(1))
    centre = int(np.argmin(np.hypot(P[:, 0] - 0.5, P[:, 1] - 0.5)))
    deck = [
        "*INCLUDE, INPUT=plate_mesh.inp",
        "*NSET, NSET=RIM",
        *_ids(rim),
        *MATERIAL,
        "*BOUNDARY",
        "RIM, 1, 3",
        "*STEP",
        "*STATIC",
        "*DLOAD",
        "EALL, P, 1.",
        "*NODE FILE, OUTPUT=2D",
        "U",
        "*END STEP",
    ]
    run_ccx(tmp_path, "\n".join(deck) + "\n", "plate")
    uz = read_frd(tmp_path / "plate.frd", "DISP")[centre + 1][2]
    assert (uz < 0) if flip else (uz > 0), uz
