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
from shapely.geometry import Point, Polygon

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


# -- the closed cylinder under internal pressure --------------------------------------

CYL_R, CYL_L, CYL_T, CYL_P = 1.0, 4.0, 0.01, 1.0  # R / t = 100
CYL_CAP_T = 5 * CYL_T  # stiffer flat end caps; their bending decays within ~sqrt(R t) = 0.1


def closed_cylinder_mesh(h: float = 0.1, R: float = CYL_R, L: float = CYL_L) -> cadquad.QuadMesh:
    """A closed cylinder of radius R, axis z from 0 to L, as an outward all-quad shell.

    The caps are ``cadquad.mesh`` of a disk polygon (at z = 0 reversed, so
    that it faces -z); the side is a structured grid whose end rings are the
    caps' boundary nodes, so the three faces share nodes. Face ids: 1 the
    side, 2 the cap at z = 0, 3 the cap at z = L. This is the mesh source of
    :func:`cylinder_stresses`; any outward closed quad shell of the same
    cylinder (``cadquad.mesh`` of a CAD solid) can stand in for it.
    """
    n = 4 * int(np.ceil(2 * np.pi * R / h / 4))  # ring nodes, a multiple of 4
    disk = cadquad.mesh(
        # size just under the polygon's side: the polygon's vertices become the ring
        Point(0, 0).buffer(R, quad_segs=n // 4),
        size=0.999 * 2 * R * np.sin(np.pi / n),
    )
    xy = disk.points[:, :2]
    ring = np.flatnonzero(disk.boundary)
    ring = ring[np.argsort(np.arctan2(xy[ring, 1], xy[ring, 0]))]  # counter-clockwise
    m, nc = len(ring), len(xy)
    nz = 2 * max(1, int(round(L / h / 2)))
    z = np.linspace(0.0, L, nz + 1)
    # nodes: bottom cap, top cap, then the side's inner rings 1 .. nz - 1
    points = np.vstack(
        [
            np.column_stack([xy, np.zeros(nc)]),
            np.column_stack([xy, np.full(nc, L)]),
            *[np.column_stack([xy[ring], np.full(m, zk)]) for zk in z[1:-1]],
        ]
    )
    rings = [ring] + [2 * nc + m * (k - 1) + np.arange(m) for k in range(1, nz)] + [nc + ring]
    j = np.arange(m)
    side = np.vstack(
        [
            np.column_stack([a[j], a[(j + 1) % m], b[(j + 1) % m], b[j]])
            for a, b in zip(rings, rings[1:])
        ]
    )  # (theta, z) counter-clockwise: the normal is radial, outward
    quads = np.vstack([side, disk.quads[:, ::-1], disk.quads + nc])
    fids = np.repeat([1, 2, 3], [len(side), disk.n_quads, disk.n_quads])
    return cadquad.QuadMesh(points, quads, fids)


def cylinder_stresses(mesh, workdir, etype: str = "S4"):
    """Solve the closed cylinder under internal pressure CYL_P with CalculiX.

    Supports: statically determinate (3-2-1), so the self-equilibrated
    pressure leaves no reaction: the node nearest the centre of the cap at
    z = 0 fixed in x, y, z; the one at the centre of the cap at z = L in x, y
    (no tilt); the top cap's node farthest along +x in y (no spin about z).

    Returns the hoop and axial stress and the radial displacement at the
    side's nodes in the middle half of the length (away from the caps). The
    stresses are CalculiX's nodal ones in the .frd (``*EL FILE`` with
    ``*NODE FILE, OUTPUT=2D``: the shell's mid-surface, global x-y-z), turned
    into the cylinder's frame at each node: hoop = t . S t with t the
    tangent (-y, x, 0) / r, axial = S_zz. (The .dat's ``*EL PRINT`` stresses
    of S4 elements are in a local element frame, with z along the normal;
    they are not used.)
    """
    P = mesh.points
    fids = np.asarray(mesh.face_ids)
    labels = {int(k) for k in np.unique(fids)}
    side_id = int(np.bincount(fids).argmax())  # the side has the most quads
    thickness = {k: (CYL_T if k == side_id else CYL_CAP_T) for k in labels}
    cadquad.write(
        mesh,
        workdir / "cyl_mesh.inp",
        element_type=etype,
        shell_thickness=thickness,
        material="STEEL",
    )
    scale = max(CYL_R, CYL_L)
    r = np.hypot(P[:, 0], P[:, 1])
    top = np.flatnonzero(np.abs(P[:, 2] - CYL_L) < 1e-9 * scale)
    a = int(np.argmin(np.hypot(r, P[:, 2])))
    b = int(top[np.argmin(r[top])])
    c = int(top[np.argmax(P[top, 0])])
    side = np.unique(mesh.quads[fids == side_id])
    mid = side[np.abs(P[side, 2] - 0.5 * CYL_L) < 0.25 * CYL_L]
    assert len(mid), "no side nodes in the middle half"
    deck = [
        "** closed cylinder under internal pressure",
        "*INCLUDE, INPUT=cyl_mesh.inp",
        *MATERIAL,
        "*BOUNDARY",
        f"{a + 1}, 1, 3",
        f"{b + 1}, 1, 2",
        f"{c + 1}, 2, 2",
        "*STEP",
        "*STATIC",
        "*DLOAD",
        f"EALL, P, {CYL_P}",  # positive P pushes along the (outward) normal: internal pressure
        "*NODE FILE, OUTPUT=2D",
        "U",
        "*EL FILE",
        "S",
        "*END STEP",
    ]
    run_ccx(workdir, "\n".join(deck) + "\n", "cyl")
    U = read_frd(workdir / "cyl.frd", "DISP")
    stress = read_frd(workdir / "cyl.frd", "STRESS")
    S = np.array([stress[n + 1] for n in mid])
    x, y = P[mid, 0], P[mid, 1]
    tx, ty = -y / r[mid], x / r[mid]
    hoop = tx * tx * S[:, 0] + 2 * tx * ty * S[:, 3] + ty * ty * S[:, 1]
    ur = np.array([U[n + 1][:2] @ P[n, :2] / r[n] for n in mid])
    return {"z": P[mid, 2], "hoop": hoop, "axial": S[:, 2], "ur": ur, "n_quads": mesh.n_quads}
