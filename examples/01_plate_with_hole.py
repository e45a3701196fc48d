"""01 -- A plate with a hole: the first cadquad mesh.

A 2 x 1 plate with a circular hole of radius 0.15 is the "hello world" of
meshing. The geometry is plain shapely: a box minus a buffered point (shapely
draws the circle as a 64-gon; cadquad sees that its vertices turn by less than
the 30 degree feature angle, treats them as points on one curve and resamples
that curve at the requested size).

``cadquad.mesh(plate, size=0.02)`` then

1. places boundary nodes every ~0.02 along the outer rectangle and the hole,
   keeping the four corners, with an even total (an all-quad mesh needs it),
2. splits the domain recursively along the best splitting lines (Sarrate &
   Huerta 2000, section 3) until only quadrilaterals are left,
3. improves the result by make-up (section 4.2) and smoothing (section 4.3).

``cadquad.quality`` judges the result: the scaled Jacobian is the sine of the
worst corner angle of each quad (1 for a rectangle, 0 or less for a
degenerate or inverted quad). Away from the hole the mesh is a structured
grid; the few irregular nodes (valence 3 or 5) gather around the hole, where
the grid has to turn.

Run it with ``python examples/01_plate_with_hole.py``; it writes
``examples/output/01_plate_with_hole.png`` (or into ``$CADQUAD_EXAMPLES_OUT``)
and asserts that the mesh is all quads, none inverted, covering the plate's
area to 0.2 %, with every corner between 37 and 143 degrees (scaled Jacobian
above 0.6) and 99 % of the edges within a factor sqrt(2) of the size.
"""

import os
from pathlib import Path

import numpy as np
from shapely.geometry import Point, box

import cadquad

OUT = Path(os.environ.get("CADQUAD_EXAMPLES_OUT", Path(__file__).with_name("output")))
OUT.mkdir(parents=True, exist_ok=True)

# -- 1. the geometry ---------------------------------------------------------
plate = box(0, 0, 2, 1).difference(Point(0.6, 0.5).buffer(0.15))

# -- 2. the mesh -------------------------------------------------------------
mesh = cadquad.mesh(plate, size=0.02)

# -- 3. how good is it? ------------------------------------------------------
report = cadquad.quality(mesh)
print(report)

# the quads tile the plate: their total area is the plate's, up to the chords
# with which the resampled hole boundary cuts the circle
corners = mesh.points[mesh.quads][:, :, :2]
x, y = corners[..., 0], corners[..., 1]
area = 0.5 * np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
print(f"mesh area {area.sum():.5f} vs plate area {plate.area:.5f}")

# -- 4. a picture, coloured by the scaled Jacobian ---------------------------
path = OUT / "01_plate_with_hole.png"
cadquad.plot(mesh, color_by="scaled_jacobian", path=path, figsize=(9, 5))
print(f"wrote {path}")

# -- 5. what this example promises ---------------------------------------------
# Bounds with a margin, not the values of one run (the table printed above has
# those). A scaled Jacobian is the sine of a corner angle: above 0.6 means every
# corner lies between 37 and 143 degrees.
assert mesh.quads.shape[1] == 4 and len(mesh.quads) > 4000  # all quads, ~2/0.02^2
assert report.inverted == 0
assert (area > 0).all()
assert abs(area.sum() - plate.area) < 2e-3 * plate.area
assert report.sj_min > 0.6, report.sj_min  # every corner of every quad in 37-143 degrees
assert report.sj_p1 > 0.85, report.sj_p1  # 99 % of the quads: all corners in 58-122 degrees
assert report.size_in_range > 0.99, report.size_in_range  # 99 % of edges in [h/√2, √2 h]
