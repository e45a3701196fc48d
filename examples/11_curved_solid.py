"""11 -- Every face of a solid part: a closed all-quad shell over planes, bores and fillets.

Real parts are mostly curved: bores, fillets, rounds, bosses. This example
builds a flanged bearing block in build123d -- a base plate with four bolt
holes, a boss with a bore, all vertical edges rounded -- and meshes every face
at once: the planes in their own plane, the cylinders unrolled, the fillets'
tori conformally flattened (see ``cadquad/_surface.py``). Edges are
discretized once for all faces, so the result is one closed shell:

- ``cadquad.check_shell(mesh)`` finds no free edge, every edge walked once
  each way, and an enclosed volume within the chord error of the CAD volume;
- every quad is valid in its surface's tangent plane (``quality`` measures
  each curved quad against the surface normal at its centre);
- ``mesh.faces[k].surface`` and ``.flattening`` say how each face was laid flat.

It writes ``11_curved_solid.vtu`` (for ParaView) and a picture coloured by
scaled Jacobian, and prints a table of the faces by kind.
"""

import os
from collections import Counter
from pathlib import Path

import build123d as bd

import cadquad

OUT = Path(os.environ.get("CADQUAD_EXAMPLES_OUT", Path(__file__).with_name("output")))
OUT.mkdir(parents=True, exist_ok=True)

# -- 1. the part, in build123d (mm) -----------------------------------------------------------
base = bd.Box(80, 50, 10, align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
boss = bd.Pos(0, 0, 10) * bd.Cylinder(
    16, 20, align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)
)
part = base + boss
part = bd.fillet(part.edges().filter_by(bd.Axis.Z), 4)  # round the plate's corners
ring = [
    e for e in part.edges() if e.geom_type == bd.GeomType.CIRCLE and abs(e.center().Z - 10) < 1e-6
]
part = bd.fillet(ring, 3)  # the boss meets the plate through a torus fillet
part -= bd.Cylinder(9, 80)  # the bore
for x in (-30, 30):
    for y in (-16, 16):
        part -= bd.Pos(x, y, 0) * bd.Cylinder(3.5, 40)  # bolt holes

# -- 2. every face, one conforming mesh --------------------------------------------------------
mesh = cadquad.mesh(part, size=3.0)
assert not mesh.skipped_faces and not mesh.failed_faces

kinds = Counter((f.surface, f.flattening or "plane") for f in mesh.faces.values())
quads = Counter()
for f in mesh.faces.values():
    quads[f.surface] += len(f.quads)
print(f"{len(mesh.faces)} faces, {mesh.n_quads} quads")
for (surface, layout), n in sorted(kinds.items()):
    print(f"  {n:3d} {surface:9s} faces laid out as {layout:10s} {quads[surface]:6d} quads")

# -- 3. a closed, outward shell, valid on the surfaces -----------------------------------------
shell = cadquad.check_shell(mesh)
assert shell.closed and shell.oriented and shell.outward
volume = part.volume
print(
    f"enclosed volume {shell.volume:.1f} mm^3, CAD {volume:.1f} mm^3 "
    f"({100 * (shell.volume / volume - 1):+.2f} %: the facets' chord error)"
)
assert abs(shell.volume / volume - 1) < 0.02

q = cadquad.quality(mesh)
print(f"scaled Jacobian min {q.sj_min:.3f}, mean {q.sj_mean:.3f}; inverted quads {q.inverted}")
assert q.inverted == 0 and q.sj_min > 0.3
# a quad on a cylinder between two generators is flat; on a torus it is warped a little
print(f"warp angle max {shell.warp_max:.1f} deg (what S4 shells see)")

# -- 4. files and a picture --------------------------------------------------------------------
cadquad.write(mesh, OUT / "11_curved_solid.vtu")
ax = cadquad.plot(mesh, color_by="scaled_jacobian")
ax.figure.savefig(OUT / "11_curved_solid.png", dpi=120)
print(f"wrote {OUT / '11_curved_solid.vtu'} and {OUT / '11_curved_solid.png'}")
