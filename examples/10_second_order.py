"""10 — Second-order quads on the true geometry: the torsion constant of a round bar.

The torsion constant of a bar of circular section of radius R is
``J = pi R^4 / 2``. Prandtl's stress function gives it from a Poisson problem
on the section: ``-lap(phi) = 2`` inside, ``phi = 0`` on the boundary, and
``J = 2 * integral(phi)``. This script

1. meshes the section (a circle given as a 1440-gon, a dense polyline) with
   ``cadquad.mesh(section, size, order=2)``: 8-node quads whose boundary
   mid-side nodes lie on the input curve, not on the chords;
2. shows where those nodes are (their distance from the circle, next to that
   of the chords' midpoints) and the quads' Jacobian ratio from
   ``cadquad.quality``;
3. solves the Poisson problem with scikit-fem on ``mesh.to_skfem()`` (a
   ``MeshQuad2``, isoparametric ``ElementQuad2``) and, for comparison, on the
   corner mesh ``mesh.with_order(1)`` with bilinear quads, at two sizes;
4. writes the mesh as ``.vtu`` (VTK quadratic quads) and a picture with the
   curved edges into ``examples/output/`` (or ``$CADQUAD_EXAMPLES_OUT``, or
   the directory given), and asserts that the curved mesh is far closer.

Run headless::

    python examples/10_second_order.py [output directory]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import skfem
from shapely.geometry import Point
from skfem import BilinearForm, Functional, LinearForm, asm, condense, solve
from skfem.helpers import dot, grad

import cadquad

OUT = Path(sys.argv[1] if len(sys.argv) > 1 else os.environ.get("CADQUAD_EXAMPLES_OUT", "")) or (
    Path(__file__).resolve().parent / "output"
)
OUT.mkdir(parents=True, exist_ok=True)

R = 1.0
J_EXACT = np.pi * R**4 / 2
section = Point(0, 0).buffer(R, quad_segs=360)  # a 1440-gon

# -- 1. the mesh ----------------------------------------------------------------------
mesh = cadquad.mesh(section, size=0.25, order=2)
print(mesh)

# -- 2. where the boundary nodes are ----------------------------------------------------
rim = np.asarray(mesh.edge_nodes[1])  # corner, mid-side, corner, ... around the circle
mids = mesh.points[rim[1::2], :2]
chords = 0.5 * (mesh.points[rim[:-2:2], :2] + mesh.points[rim[2::2], :2])
off_mid = np.abs(np.hypot(*mids.T) - R).max()
off_chord = np.abs(np.hypot(*chords.T) - R).max()
report = cadquad.quality(mesh)
print(report)
print(f"mid-side nodes off the circle: {off_mid:.2e} (chord midpoints: {off_chord:.2e})")
ratio_min, ratio_mean = report.jacobian_ratio_min, report.jacobian_ratio_mean
print(f"Jacobian ratio min / mean: {ratio_min:.3f} / {ratio_mean:.3f}")


# -- 3. Prandtl's stress function -------------------------------------------------------
@BilinearForm
def laplace(u, v, w):
    return dot(grad(u), grad(v))


@LinearForm
def two(v, w):
    return 2.0 * v


def torsion_constant(m) -> float:
    sk = m.to_skfem()
    elem = skfem.ElementQuad2() if m.order == 2 else skfem.ElementQuad1()
    basis = skfem.Basis(sk, elem, intorder=6)
    phi = solve(*condense(asm(laplace, basis), asm(two, basis), D=basis.get_dofs()))
    return 2.0 * Functional(lambda w: w["phi"]).assemble(basis, phi=basis.interpolate(phi))


print(f"\n{'h':>5} {'quads':>6} {'J bilinear':>12} {'error':>9} {'J 8-node':>12} {'error':>9}")
errors = {}
for h in (0.25, 0.125):
    m2 = mesh if h == 0.25 else cadquad.mesh(section, size=h, order=2)
    j1, j2 = torsion_constant(m2.with_order(1)), torsion_constant(m2)
    errors[h] = (j1 / J_EXACT - 1, j2 / J_EXACT - 1)
    print(
        f"{h:5.3f} {m2.n_quads:6d} {j1:12.6f} {100 * errors[h][0]:+8.3f}% "
        f"{j2:12.6f} {100 * errors[h][1]:+8.4f}%"
    )

# -- 4. files -----------------------------------------------------------------------
mesh.write(OUT / "10_second_order.vtu")
path = OUT / "10_second_order.png"
mesh.plot(color_by="scaled_jacobian", path=path, title="8-node quads, curved edges drawn")
print(f"wrote {path}")

# -- 5. what this example promises --------------------------------------------------
assert mesh.elements.shape == (mesh.n_quads, 8) and mesh.moved_mid_nodes == 0
assert off_mid < 1e-4 < off_chord  # on the 1440-gon (within its sagitta), off the chords
assert report.jacobian_ratio_min > 0.3
for h, (e1, e2) in errors.items():
    assert abs(e2) < 0.02 * abs(e1), (h, e1, e2)  # the curved mesh: fifty times closer
