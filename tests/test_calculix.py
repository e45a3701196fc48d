"""A real client: CalculiX (``ccx``) solves decks that ``*INCLUDE`` cadquad's ``.inp``.

The headline check: a 2 x 1 plate with a central hole of diameter 0.1 under
uniaxial tension, meshed by cadquad with refinement at the hole and written as
CPS4. The peak hoop stress at the hole over the gross nominal stress must be
within 5 % of Howland's stress concentration factor Kt = 3.03 (gross section,
d/W = 0.1 for the loaded width W = 1; Heywood's fit 2 + (1 - d/W)^3 over
(1 - d/W) gives 3.03 too).
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_cases import CCX, MATERIAL, NU, E, read_frd, run_ccx

import cadquad
from cadquad._export._inp import format_float

pytestmark = pytest.mark.skipif(CCX is None, reason="CalculiX (ccx) is not installed")


def read_frd_nodes(path) -> dict[int, np.ndarray]:
    """Node coordinates as CalculiX read them (the frd's ``2C`` block)."""
    lines = path.read_text().splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith("    2C"))
    out = {}
    for line in lines[start + 1 :]:
        if line.startswith(" -3"):
            break
        out[int(line[3:13])] = np.array([float(line[13 + 12 * j : 25 + 12 * j]) for j in range(3)])
    return out


def read_dat_stresses(path) -> np.ndarray:
    """(k, 8) rows ``element, ip, sxx, syy, szz, sxy, sxz, syz`` of *EL PRINT S."""
    rows = []
    inside = False
    for line in path.read_text().splitlines():
        if line.strip().startswith("stresses"):
            inside = True
            continue
        if inside:
            parts = line.split()
            if len(parts) == 8:
                rows.append([float(p) for p in parts])
            elif parts and rows:
                inside = False
    return np.array(rows)


def edge_where(mesh, predicate) -> int:
    hits = [e for e, ids in mesh.edge_nodes.items() if predicate(mesh.points[np.asarray(ids)])]
    assert len(hits) == 1, hits
    return hits[0]


def edge_forces(mesh, eid, axis, traction):
    """Consistent nodal forces of a uniform traction on a straight edge.

    Linear elements: half of each segment to each end; quadratic: 1/6, 2/3, 1/6.
    """
    nodes = np.asarray(mesh.edge_nodes[eid])
    s = mesh.points[nodes, axis]
    order = np.argsort(s)
    nodes, s = nodes[order], s[order]
    f = np.zeros(len(nodes))
    if mesh.order == 2:
        seg = s[2::2] - s[:-2:2]
        f[:-2:2] += seg / 6 * traction
        f[1::2] += 2 * seg / 3 * traction
        f[2::2] += seg / 6 * traction
        return nodes, f
    f[:-1] += 0.5 * np.diff(s) * traction
    f[1:] += 0.5 * np.diff(s) * traction
    return nodes, f


# -- the plate with a hole ------------------------------------------------------------

R = 0.05  # hole radius: diameter 0.1
KT_HOWLAND = 3.03


def hole_size(points):
    """Element size: 0.006 at the hole, growing with the distance from it, at most 0.08."""
    r = np.hypot(points[:, 0], points[:, 1])
    return np.minimum(0.006 + 0.2 * (r - R), 0.08)


def solve_plate(work, size, etype="CPS4", **options):
    """The plate with a hole under tension, meshed at ``size`` (and ``options``), solved."""
    from shapely.geometry import Point, box

    plate = box(-1.0, -0.5, 1.0, 0.5).difference(Point(0, 0).buffer(R, quad_segs=180))
    mesh = cadquad.mesh(plate, size=size, order=2 if "8" in etype else 1, **options)
    cadquad.write(mesh, work / "plate_mesh.inp", element_type=etype)

    P = mesh.points
    right = edge_where(mesh, lambda p: np.allclose(p[:, 0], 1.0))
    left = edge_where(mesh, lambda p: np.allclose(p[:, 0], -1.0))
    hole = edge_where(mesh, lambda p: np.allclose(np.hypot(p[:, 0], p[:, 1]), R, rtol=2e-3))
    corner = next(v for v, n in mesh.vertex_nodes.items() if np.allclose(P[n, :2], [-1, -0.5]))
    hole_nodes = np.asarray(mesh.edge_nodes[hole])
    near = np.flatnonzero(np.isin(mesh.quads, hole_nodes).any(1)) + 1
    nodes, forces = edge_forces(mesh, right, axis=1, traction=1.0)  # sigma_gross = 1

    deck = [
        "** plate 2 x 1 with a hole of diameter 0.1 under uniaxial tension",
        "*INCLUDE, INPUT=plate_mesh.inp",
        "*ELSET, ELSET=HOLEEL",
        *[", ".join(str(e) for e in near[k : k + 16]) for k in range(0, len(near), 16)],
        *MATERIAL,
        "*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL",
        "1.",
        "*BOUNDARY",
        f"EDGE{left}, 1, 1",  # the left edge slides along y (a symmetry plane)
        f"VERTEX{corner}, 2, 2",  # one node fixed in y: no rigid motion left
        "*STEP",
        "*STATIC",
        "*CLOAD",
        *[f"{n + 1}, 1, {format_float(f)}" for n, f in zip(nodes, forces)],
        "*NODE FILE",
        "U",
        "*EL FILE",
        "S",
        "*EL PRINT, ELSET=HOLEEL",
        "S",
        "*END STEP",
    ]
    run_ccx(work, "\n".join(deck) + "\n", "plate")
    stress = read_frd(work / "plate.frd", "STRESS")
    return {
        "mesh": mesh,
        "stress": stress,
        "hole_nodes": hole_nodes,
        "right_nodes": nodes,
        "ip": read_dat_stresses(work / "plate.dat"),
        "force": forces.sum(),
    }


def peak_kt(result) -> float:
    """Peak nodal hoop stress on the hole over the gross nominal stress (1)."""
    S = result["stress"]
    return float(max(S[n + 1][0] for n in result["hole_nodes"]))


@pytest.fixture(scope="module")
def plate_result(tmp_path_factory):
    return solve_plate(tmp_path_factory.mktemp("ccx_plate"), hole_size)


def test_plate_with_hole_peak_stress_matches_howland(plate_result):
    S = plate_result["stress"]
    hole = plate_result["hole_nodes"]
    sxx = np.array([S[n + 1][0] for n in hole])
    kt = sxx.max()  # gross nominal stress is 1
    top = plate_result["mesh"].points[hole[np.argmax(sxx)]]
    print(
        f"\nplate with hole: {plate_result['mesh'].n_quads} CPS4, "
        f"{len(hole)} nodes on the hole; Kt = {kt:.4f} (Howland {KT_HOWLAND}), "
        f"error {100 * (kt / KT_HOWLAND - 1):+.2f} %, at ({top[0]:.4f}, {top[1]:.4f}); "
        f"integration-point peak {plate_result['ip'][:, 2].max():.4f}"
    )
    assert plate_result["force"] == pytest.approx(1.0)
    assert abs(kt / KT_HOWLAND - 1) < 0.05
    # the peak is where the hole edge is perpendicular to the load: at (0, +-R)
    assert abs(top[0]) < 0.2 * R and abs(abs(top[1]) - R) < 0.01 * R
    # where the hole edge faces the load the hoop stress is compressive (Kirsch: -1
    # at (+-R, 0)); there the hoop direction is y
    P = plate_result["mesh"].points
    side = hole[np.argmin(np.abs(P[hole, 1]) + 10 * (P[hole, 0] < 0))]
    assert S[side + 1][1] == pytest.approx(-1.0, abs=0.25)


def graded_kirsch_size(points):
    """The graded Kirsch plate of issue 16 (benchmarks/kirsch.py) at h0 = 0.004, rate 0.1."""
    r = np.hypot(points[:, 0], points[:, 1])
    return np.minimum(0.004 + 0.1 * np.maximum(r - R, 0.0), 0.08)


def test_graded_kirsch_plate_kt_with_rings(tmp_path):
    # gmsh's mesh of this plate (1,920 quads) gives +3.05 %, cadquad's without
    # the ring of quads around the hole (1,914) +3.27 % (benchmarks/kirsch.py)
    (tmp_path / "ring").mkdir(), (tmp_path / "plain").mkdir()
    ring = solve_plate(tmp_path / "ring", graded_kirsch_size)
    plain = solve_plate(tmp_path / "plain", graded_kirsch_size, rings=False)
    err_ring = peak_kt(ring) / KT_HOWLAND - 1
    err_plain = peak_kt(plain) / KT_HOWLAND - 1
    n_ring, n_plain = ring["mesh"].n_quads, plain["mesh"].n_quads
    print(
        f"\ngraded Kirsch plate: {n_ring} quads {100 * err_ring:+.2f} % with rings, "
        f"{n_plain} quads {100 * err_plain:+.2f} % without"
    )
    assert 0 < err_ring < 0.030 and err_ring < err_plain
    assert n_ring < 1.1 * n_plain  # the ring follows the size field: about as many quads


def test_plate_with_hole_far_field_and_free_edge(plate_result):
    S = plate_result["stress"]
    mesh = plate_result["mesh"]
    # far from the hole the loaded edge carries the nominal stress
    right = np.array([S[n + 1] for n in plate_result["right_nodes"]])
    assert right[:, 0].mean() == pytest.approx(1.0, rel=0.02)
    # the hole is a free edge: at the peak the radial stress (y) is small next to
    # the hoop stress (x); nodal extrapolation of the steep radial gradient leaves some
    hole = plate_result["hole_nodes"]
    at_top = hole[np.argmax([S[n + 1][0] for n in hole])]
    assert abs(S[at_top + 1][1]) < 0.15 * S[at_top + 1][0]
    # integration points sit inside the elements, below the extrapolated nodal peak
    ip = plate_result["ip"]
    # ccx expands each CPS4 into a C3D8 brick: 8 integration points per element
    assert len(ip) == 8 * len(np.flatnonzero(np.isin(mesh.quads, hole).any(1)))
    assert 2.5 < ip[:, 2].max() < max(S[n + 1][0] for n in hole)


# -- every plane element type, and numbers that need the 20-character rule ----------


def tension_grid(x0=0.0, nasty=False):
    """A 4 x 3 grid of 2 x 1 with edges 1-4 (bottom, right, top, left)."""
    xs = np.linspace(x0, x0 + 2.0, 5)
    ys = np.linspace(0.0, 1.0, 4)
    if nasty:  # values whose repr is longer than the 20 characters CalculiX reads
        xs[0] = -1.2345678901234567e-05
        ys[0] = -3.74301426749083e-06
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(4, 5)
    q = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    )
    edges = {1: idx[0, :], 2: idx[:, -1], 3: idx[-1, ::-1], 4: idx[::-1, 0]}
    verts = {1: idx[0, 0], 2: idx[0, -1], 3: idx[-1, -1], 4: idx[-1, 0]}
    return cadquad.QuadMesh(pts, q, np.zeros(len(q), int), edge_nodes=edges, vertex_nodes=verts)


PLANE_TYPES = [
    ("CPS4", 0.0, False),
    ("CPE4", 0.0, False),
    ("CAX4", 1.0, False),
    ("CPS4", 0.0, True),
    ("CPS4R", 0.0, False),
    ("CPE4R", 0.0, False),
    ("CAX4R", 1.0, False),
    ("CPS8", 0.0, False),
    ("CPS8R", 0.0, True),
    ("CPE8", 0.0, False),
    ("CPE8R", 0.0, False),
    ("CAX8", 1.0, False),
    ("CAX8R", 1.0, False),
]


@pytest.mark.parametrize(("etype", "x0", "nasty"), PLANE_TYPES)
def test_plane_elements_under_uniform_tension(tmp_path, etype, x0, nasty):
    mesh = tension_grid(x0, nasty)
    if "8" in etype:
        mesh = mesh.elevated()
    if nasty:
        assert len(repr(mesh.points[0, 0])) > 20 and len(repr(mesh.points[0, 1])) > 20
    cadquad.write(mesh, tmp_path / "mesh.inp", element_type=etype)
    # the top row of quads: its face 3 (nodes 3-4) lies on the top edge
    top = np.flatnonzero(np.isin(mesh.quads[:, 2], mesh.edge_nodes[3])) + 1
    deck = [
        "*INCLUDE, INPUT=mesh.inp",
        *MATERIAL,
        "*SOLID SECTION, ELSET=EALL, MATERIAL=STEEL",
        *([] if etype.startswith("CAX") else ["1."]),
        "*BOUNDARY",
        "EDGE1, 2, 2",
        # plane: one node fixed in x stops the rigid slide; axisymmetric: no radial
        # rigid motion exists, and fixing a node's radius would restrain its hoop strain
        *([] if etype.startswith("CAX") else ["VERTEX1, 1, 1"]),
        "*STEP",
        "*STATIC",
        "*DLOAD",
        *[f"{e}, P3, -1." for e in top],  # a pull of 1 on the top edge
        "*NODE FILE",
        "U",
        "*EL FILE",
        "S",
        "*END STEP",
    ]
    run_ccx(tmp_path, "\n".join(deck) + "\n")
    S = read_frd(tmp_path / "job.frd", "STRESS")
    U = read_frd(tmp_path / "job.frd", "DISP")
    # CalculiX read the coordinates as written (a field cut at 20 characters would
    # turn -3.74301426749083e-06 into -3.74)
    X = read_frd_nodes(tmp_path / "job.frd")
    np.testing.assert_allclose(
        [X[k + 1][:2] for k in range(mesh.n_points)], mesh.points[:, :2], rtol=1e-5, atol=1e-9
    )
    syy = np.array([S[k + 1][1] for k in range(mesh.n_points)])
    sxx = np.array([S[k + 1][0] for k in range(mesh.n_points)])
    # the top edge rises by sigma / E' over the height of 1
    strain = {"CPS": 1 / E, "CPE": (1 - NU**2) / E, "CAX": 1 / E}[etype[:3]]
    height = 1.0 - mesh.points[0, 1]
    uy = np.array([U[n + 1][1] for n in mesh.edge_nodes[3]])
    if etype == "CAX4R":
        # ccx expands CAX4R into one-point C3D8R wedges whose hourglass modes this
        # load excites (+-7 % along the top edge): only the mean stretch is exact-ish
        assert uy.mean() == pytest.approx(strain * height, rel=0.02)
        assert syy.mean() == pytest.approx(1.0, rel=0.02)
        return
    # uniform stress; ccx's plane-element stresses carry a ~4e-5 offset of their own
    np.testing.assert_allclose(syy, 1.0, rtol=2e-4)
    np.testing.assert_allclose(sxx, 0.0, atol=1e-6)
    np.testing.assert_allclose(uy, strain * height, rtol=2e-5)  # frd keeps 6 digits


@pytest.mark.parametrize("etype", ["S4", "S4R", "S8", "S8R"])
def test_shell_elements_run(tmp_path, etype):
    mesh = tension_grid()
    if "8" in etype:
        mesh = mesh.elevated()
    cadquad.write(mesh, tmp_path / "mesh.inp", element_type=etype)
    nodes, forces = edge_forces(mesh, 2, axis=1, traction=0.1)  # thickness 0.1: sigma = 1
    deck = [
        "*INCLUDE, INPUT=mesh.inp",
        *MATERIAL,
        "*SHELL SECTION, ELSET=EALL, MATERIAL=STEEL",
        "0.1",
        "*BOUNDARY",
        "EDGE4, 1, 1",
        "VERTEX1, 2, 3",
        "NALL, 3, 3",
        "*STEP",
        "*STATIC",
        "*CLOAD",
        *[f"{n + 1}, 1, {format_float(f)}" for n, f in zip(nodes, forces)],
        "*NODE FILE, OUTPUT=2D",  # results at the shell's own nodes, not the expanded ones
        "U",
        "*END STEP",
    ]
    run_ccx(tmp_path, "\n".join(deck) + "\n")
    U = read_frd(tmp_path / "job.frd", "DISP")
    ux = np.array([U[n + 1][0] for n in mesh.edge_nodes[2]])
    np.testing.assert_allclose(ux, 2.0 / E, rtol=1e-3)  # sigma L / E with L = 2


# -- second order (issue 15): the bars ----------------------------------------------


def coarse_hole_size(points):
    """Twice ``hole_size``: about a quarter of its elements."""
    return 2.0 * hole_size(points)


def test_cps8r_plate_with_hole_beats_cps4_with_four_times_the_elements(plate_result, tmp_path):
    quad8 = solve_plate(tmp_path, coarse_hole_size, "CPS8R")
    n4, n8 = plate_result["mesh"].n_quads, quad8["mesh"].n_quads
    kt4, kt8 = peak_kt(plate_result), peak_kt(quad8)
    err4, err8 = (100 * (k / KT_HOWLAND - 1) for k in (kt4, kt8))
    print(
        f"\nplate with hole: CPS4 {n4} elements Kt = {kt4:.4f} ({err4:+.2f} %); "
        f"CPS8R {n8} elements Kt = {kt8:.4f} ({err8:+.2f} %)"
    )
    assert 4 * n8 <= n4
    assert quad8["force"] == pytest.approx(1.0)
    assert abs(kt8 - KT_HOWLAND) <= abs(kt4 - KT_HOWLAND)


def test_le1_cps8r_within_one_percent_at_few_elements(tmp_path):
    from fe_cases import LE1_TARGET, le1_domain, le1_sigma_yy

    mesh = cadquad.mesh(le1_domain(), size=0.3, order=2)
    syy = le1_sigma_yy(mesh, tmp_path, "CPS8R")
    print(f"\nNAFEMS LE1: {mesh.n_quads} CPS8R, sigma_yy(D) = {syy:.3f} MPa (target 92.7)")
    assert mesh.n_quads <= 500
    assert abs(syy / LE1_TARGET - 1) < 0.01


def test_cantilever_cps8r_within_one_percent_of_timoshenko(tmp_path):
    from fe_cases import BEAM_H, BEAM_L, cantilever_tip, timoshenko_tip
    from shapely.geometry import box

    mesh = cadquad.mesh(box(0, 0, BEAM_L, BEAM_H), size=0.5, order=2)
    assert mesh.n_quads == 40
    tip = cantilever_tip(mesh, tmp_path, "CPS8R")
    print(f"\ncantilever: 40 CPS8R, tip {tip:.6g} vs Timoshenko {timoshenko_tip():.6g}")
    assert abs(tip / timoshenko_tip() - 1) < 0.01
    # the same 40 quads as CPS4 lock in bending: far stiffer
    lin = cantilever_tip(mesh.with_order(1), tmp_path, "CPS4")
    assert lin < 0.9 * timoshenko_tip()
