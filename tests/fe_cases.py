"""CalculiX benchmark cases shared by tests/test_calculix.py and benchmarks/calculix_order2.py.

* NAFEMS LE1, the elliptic membrane: a quarter of the plate between the
  ellipses (x/2)^2 + y^2 = 1 and (x/3.25)^2 + (y/2.75)^2 = 1, thickness 0.1,
  E = 210 GPa, nu = 0.3, a uniform outward pressure of 10 MPa on the outer
  edge, symmetry on x = 0 and y = 0. Target: sigma_yy = 92.7 MPa at
  D = (2, 0).
* A cantilever, L / h = 10 (10 x 1, plane stress, unit thickness), clamped
  at x = 0 (u_x = 0 along the end, u_y = 0 at mid-height), a parabolic shear
  of total P = 1 on the free end. Target: Timoshenko's beam theory,
  ``P L^3 / (3 E I) + P L / (kappa G A)`` with kappa = 5/6. The thickness is
  0.1: CalculiX expands a plane-stress element into a brick whose
  in-plane displacements are the same through the thickness, so a thickness
  equal to the depth stiffens bending by 2 % (out-of-plane shear from the
  free thickness strain); scikit-fem's true 2-D plane stress on the same
  mesh is within 0.1 % of the theory.

The decks find their boundary nodes by geometry (not by cadquad's sets), so
the same function solves a mesh of any mesher (gmsh's, in the benchmark),
given as a QuadMesh; ``quadmesh_from_arrays`` builds one from plain arrays.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
from shapely.geometry import Polygon

import cadquad
from cadquad._export._cells import planar_elements_ccw
from cadquad._export._inp import format_float

CCX = shutil.which("ccx")
E, NU = 210_000.0, 0.3
MATERIAL = ["*MATERIAL, NAME=STEEL", "*ELASTIC", f"{E:.1f}, {NU}"]

LE1_TARGET = 92.7
LE1_INNER = (2.0, 1.0)
LE1_OUTER = (3.25, 2.75)


def run_ccx(workdir, deck: str, job: str = "job") -> str:
    """Run ``ccx`` on ``deck`` in ``workdir``; fail loudly on any CalculiX error."""
    (workdir / f"{job}.inp").write_text(deck)
    res = subprocess.run([CCX, "-i", job], cwd=workdir, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "*ERROR" not in res.stdout, res.stdout[-3000:]
    assert (workdir / f"{job}.frd").exists(), res.stdout[-2000:]
    return res.stdout


def read_frd(path, block: str) -> dict[int, np.ndarray]:
    """Nodal values of the last result block ``block`` (e.g. "STRESS", "DISP")."""
    lines = path.read_text().splitlines()
    starts = [k for k, line in enumerate(lines) if line.startswith(f" -4  {block}")]
    assert starts, f"no {block} block in {path.name}"
    out = {}
    for line in lines[starts[-1] + 1 :]:
        if line.startswith(" -3"):
            break
        if line.startswith(" -1"):
            # fixed columns: ' -1', node id in 10, then values of 12 characters
            vals = [float(line[13 + 12 * j : 25 + 12 * j]) for j in range((len(line) - 13) // 12)]
            out[int(line[3:13])] = np.array(vals)
    return out


def _ids(nodes) -> list[str]:
    ids = [str(int(n) + 1) for n in nodes]
    return [", ".join(ids[k : k + 16]) for k in range(0, len(ids), 16)]


def edge_faces(mesh, on_edge: np.ndarray) -> list[tuple[int, int]]:
    """(element id, face number) of the element sides whose nodes all satisfy ``on_edge``.

    Faces in CalculiX's numbering of the written (counter-clockwise) element:
    face k + 1 runs from corner k to corner k + 1.
    """
    el = planar_elements_ccw(mesh)
    out = []
    for k in range(4):
        side = [k, (k + 1) % 4] + ([4 + k] if el.shape[1] > 4 else [])
        hit = np.flatnonzero(on_edge[el[:, side]].all(1))
        out += [(int(e) + 1, k + 1) for e in hit]
    return sorted(out)


def quadmesh_from_arrays(points, elements) -> cadquad.QuadMesh:
    """A QuadMesh of 4- or 8-node quads from arrays (corners renumbered before mid-sides)."""
    points, elements = np.asarray(points, float), np.asarray(elements, np.int64)
    corners = np.unique(elements[:, :4])
    order = np.concatenate([corners, np.unique(elements[:, 4:])])
    new = np.full(len(points), -1)
    new[order] = np.arange(len(order))
    el = new[elements]
    mid = el[:, 4:8] if el.shape[1] > 4 else None
    return cadquad.QuadMesh(points[order], el[:, :4], np.zeros(len(el), int), mid_nodes=mid)


# -- NAFEMS LE1 ---------------------------------------------------------------------


def le1_domain(n: int = 4000) -> Polygon:
    """The quarter membrane, its elliptic edges as dense polylines (``n`` points each)."""
    t = np.linspace(0.0, 0.5 * np.pi, n)
    (a, b), (c, d) = LE1_INNER, LE1_OUTER
    outer = np.column_stack([c * np.cos(t), d * np.sin(t)])
    inner = np.column_stack([a * np.cos(t[::-1]), b * np.sin(t[::-1])])
    return Polygon(np.vstack([outer, inner]))


def le1_sigma_yy(mesh, workdir, etype: str = "CPS8R") -> float:
    """sigma_yy at D = (2, 0) (MPa), solved by CalculiX with ``etype`` elements."""
    cadquad.write(mesh, workdir / "le1_mesh.inp", element_type=etype)
    P = mesh.points[:, :2]
    c, d = LE1_OUTER
    scale = 3.25
    left = np.flatnonzero(np.abs(P[:, 0]) < 1e-9 * scale)
    bottom = np.flatnonzero(np.abs(P[:, 1]) < 1e-9 * scale)
    outer = np.abs((P[:, 0] / c) ** 2 + (P[:, 1] / d) ** 2 - 1) < 1e-4
    faces = edge_faces(mesh, outer)
    node_d = int(np.argmin(np.hypot(P[:, 0] - 2.0, P[:, 1])))
    assert np.hypot(P[node_d, 0] - 2.0, P[node_d, 1]) < 1e-9 and faces
    deck = [
        "** NAFEMS LE1, elliptic membrane",
        "*INCLUDE, INPUT=le1_mesh.inp",
        "*NSET, NSET=XSYM",
        *_ids(left),
        "*NSET, NSET=YSYM",
        *_ids(bottom),
        *MATERIAL,
        "*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL",
        "0.1",
        "*BOUNDARY",
        "XSYM, 1, 1",
        "YSYM, 2, 2",
        "*STEP",
        "*STATIC",
        "*DLOAD",
        *[f"{e}, P{k}, -10." for e, k in faces],  # an outward pull of 10 MPa
        "*NODE FILE",
        "U",
        "*EL FILE",
        "S",
        "*END STEP",
    ]
    run_ccx(workdir, "\n".join(deck) + "\n", "le1")
    return float(read_frd(workdir / "le1.frd", "STRESS")[node_d + 1][1])


# -- the cantilever -------------------------------------------------------------------

BEAM_L, BEAM_H, BEAM_T = 10.0, 1.0, 0.1


def timoshenko_tip(P: float = 1.0) -> float:
    """Tip deflection of Timoshenko's beam theory (kappa = 5/6, thickness BEAM_T)."""
    inertia = BEAM_T * BEAM_H**3 / 12
    shear = E / (2 * (1 + NU))
    return P * BEAM_L**3 / (3 * E * inertia) + P * BEAM_L / (5 / 6 * shear * BEAM_T * BEAM_H)


def _parabolic_shear_forces(P, y_nodes, quadratic):
    """Consistent nodal forces of tau(y) = 6 P y (h - y) / h^3 on the end, by 3-point Gauss."""
    g, w = np.polynomial.legendre.leggauss(3)
    f = np.zeros(len(y_nodes))
    step = 2 if quadratic else 1
    for k in range(0, len(y_nodes) - 1, step):
        ya, yb = y_nodes[k], y_nodes[k + step]
        y = 0.5 * (ya + yb) + 0.5 * (yb - ya) * g
        tau = 6 * P * y * (BEAM_H - y) / BEAM_H**3
        if quadratic:
            N = [0.5 * g * (g - 1), 1 - g**2, 0.5 * g * (g + 1)]
        else:
            N = [0.5 * (1 - g), 0.5 * (1 + g)]
        for j, Nj in enumerate(N):
            f[k + j] += 0.5 * (yb - ya) * np.sum(w * Nj * tau)
    return f


def cantilever_tip(mesh, workdir, etype: str = "CPS8R", P: float = 1.0) -> float:
    """Mean vertical deflection of the free end, solved by CalculiX."""
    cadquad.write(mesh, workdir / "beam_mesh.inp", element_type=etype)
    X = mesh.points[:, :2]
    fixed = np.flatnonzero(np.abs(X[:, 0]) < 1e-9)
    free = np.flatnonzero(np.abs(X[:, 0] - BEAM_L) < 1e-9)
    free = free[np.argsort(X[free, 1])]
    axis = fixed[np.argmin(np.abs(X[fixed, 1] - 0.5 * BEAM_H))]
    assert abs(X[axis, 1] - 0.5 * BEAM_H) < 1e-9, "no node at mid-height of the clamp"
    forces = _parabolic_shear_forces(P, X[free, 1], mesh.order == 2)
    assert abs(forces.sum() - P) < 1e-12
    deck = [
        "*INCLUDE, INPUT=beam_mesh.inp",
        "*NSET, NSET=CLAMP",
        *_ids(fixed),
        *MATERIAL,
        "*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL",
        f"{BEAM_T}",
        "*BOUNDARY",
        "CLAMP, 1, 1",
        f"{axis + 1}, 2, 2",
        "*STEP",
        "*STATIC",
        "*CLOAD",
        *[f"{n + 1}, 2, {format_float(f)}" for n, f in zip(free, forces)],
        "*NODE FILE",
        "U",
        "*END STEP",
    ]
    run_ccx(workdir, "\n".join(deck) + "\n", "beam")
    U = read_frd(workdir / "beam.frd", "DISP")
    return float(np.mean([U[n + 1][1] for n in free]))
