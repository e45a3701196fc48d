"""Exporters: a catalogue of small hand-built meshes, written and read back.

Every format is checked by reading the file back with an independent reader
(meshio, gmsh, trimesh, or the small ``.inp`` parser below) and comparing
nodes, quads, face ids and named sets with the mesh that was written.
"""

from __future__ import annotations

import math
import os
import re
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cadquad
from cadquad import DependencyError, ExportError, FaceMesh, QuadMesh
from cadquad._export import _FORMATS, formats, register_format
from cadquad._export._cells import boundary_segments, cell_quality, triangles
from cadquad._export._inp import format_float

# -- the catalogue -------------------------------------------------------------


def grid(nx=4, ny=3, w=2.0, h=1.0, z=0.0, x0=0.0, y0=0.0, flip=False, fid=0):
    """A structured nx-by-ny grid in the plane z; edges 1-4 = bottom, right, top, left."""
    xs = np.linspace(x0, x0 + w, nx + 1)
    ys = np.linspace(y0, y0 + h, ny + 1)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
    idx = np.arange(X.size).reshape(ny + 1, nx + 1)
    q = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    )
    normal = [0.0, 0.0, 1.0]
    if flip:  # clockwise in x-y: the face normal is -z
        q = q[:, ::-1]
        normal = [0.0, 0.0, -1.0]
    edges = {1: idx[0, :], 2: idx[:, -1], 3: idx[-1, ::-1], 4: idx[::-1, 0]}
    verts = {1: idx[0, 0], 2: idx[0, -1], 3: idx[-1, -1], 4: idx[-1, 0]}
    bnd = np.zeros(len(pts), bool)
    bnd[np.concatenate(list(edges.values()))] = True
    face = FaceMesh(
        fid,
        np.arange(len(pts)),
        q,
        pts[:, :2],
        np.full(len(pts), -1),
        np.full(len(pts), np.nan),
        normal=normal,
    )
    return QuadMesh(
        pts,
        q,
        np.full(len(q), fid),
        node_sizes=np.full(len(pts), w / nx),
        boundary=bnd,
        faces={fid: face},
        edge_nodes=edges,
        vertex_nodes=verts,
    )


def fold(n=3):
    """Two unit squares at a right angle, sharing the edge x = 1, z = 0: faces 1 and 2."""
    s = np.linspace(0, 1, n + 1)
    A, B = np.meshgrid(s, s)
    a, b = A.ravel(), B.ravel()
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    )
    p1 = np.column_stack([a, b, np.zeros_like(a)])  # z = 0, normal +z
    p2 = np.column_stack([np.ones_like(a), b, a])  # x = 1, rising in z
    pts = np.vstack([p1, p2])
    off = len(p1)
    to_global = np.arange(len(p2)) + off
    to_global[idx[:, 0]] = idx[:, -1]  # face 2's first column is face 1's last
    keep = np.ones(len(pts), bool)
    keep[off + idx[:, 0]] = False
    renum = np.cumsum(keep) - 1
    g2 = renum[to_global]
    q2 = g2[q][:, ::-1]  # counter-clockwise about +x
    pts = pts[keep]
    quads = np.vstack([q, q2])
    fids = np.r_[np.ones(len(q), int), np.full(len(q2), 2)]
    edges = {
        1: idx[0, :],
        2: idx[:, -1],
        3: idx[-1, ::-1],
        4: idx[::-1, 0],
        5: g2[idx[0, :]],
        6: g2[idx[:, -1]],
        7: g2[idx[-1, ::-1]],
    }
    verts = {
        1: idx[0, 0],
        2: idx[0, -1],
        3: idx[-1, -1],
        4: idx[-1, 0],
        5: g2[idx[0, -1]],
        6: g2[idx[-1, -1]],
    }

    def fm(fid, quads_, normal):
        nodes = np.unique(quads_)
        return FaceMesh(
            fid,
            nodes,
            np.searchsorted(nodes, quads_),
            pts[nodes][:, :2],
            np.full(len(nodes), -1),
            np.full(len(nodes), np.nan),
            normal=normal,
        )

    faces = {1: fm(1, q, [0, 0, 1.0]), 2: fm(2, q2, [1.0, 0, 0])}
    return QuadMesh(
        pts,
        quads,
        fids,
        node_sizes=np.full(len(pts), 1 / n),
        edge_nodes=edges,
        vertex_nodes=verts,
        faces=faces,
    )


def annulus(nr=2, nt=12, r0=0.5, r1=1.0):
    """A polar grid: two closed curves (listed without a repeated node), no vertices."""
    r = np.linspace(r0, r1, nr + 1)
    t = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    R, T = np.meshgrid(r, t)  # (nt, nr + 1)
    pts = np.column_stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(), np.zeros(R.size)])
    idx = np.arange(R.size).reshape(nt, nr + 1)
    nxt = np.roll(idx, -1, axis=0)
    q = np.column_stack(
        [idx[:, :-1].ravel(), idx[:, 1:].ravel(), nxt[:, 1:].ravel(), nxt[:, :-1].ravel()]
    )
    edges = {1: idx[:, -1], 2: idx[::-1, 0]}  # outer ccw, inner cw
    return QuadMesh(
        pts, q, np.zeros(len(q), int), node_sizes=np.full(len(pts), 0.25), edge_nodes=edges
    )


def two_faces_plane():
    """Two CAD faces side by side in z = 0 (ids 1 and 2): planar but multi-face."""
    a = grid(2, 2, w=1.0, h=1.0)
    pts = np.vstack([a.points, a.points + [1.0, 0, 0]])
    q = np.vstack([a.quads, a.quads + len(a.points)])
    fids = np.r_[np.ones(len(a.quads), int), np.full(len(a.quads), 2)]
    edges = {1: a.edge_nodes[1], 2: a.edge_nodes[2] + len(a.points)}
    return QuadMesh(pts, q, fids, edge_nodes=edges, vertex_nodes={1: 0})


CATALOGUE = {
    "grid": lambda: grid(),
    "grid_cw": lambda: grid(3, 2, flip=True),
    "grid_z5": lambda: grid(3, 3, z=5.0),
    "fold": lambda: fold(),
    "annulus": lambda: annulus(),
    "two_faces": two_faces_plane,
}


@pytest.fixture(params=sorted(CATALOGUE))
def named_mesh(request):
    return request.param, CATALOGUE[request.param]()


def n_segments(mesh) -> int:
    return sum(len(boundary_segments(mesh, e)) for e in mesh.edge_nodes)


def labels(mesh) -> list[int]:
    return sorted({f if f > 0 else 1 for f in np.asarray(mesh.face_ids).tolist()})


# -- a small, independent .inp reader ----------------------------------------------


def read_inp(path):
    nodes, elements, elsets, nsets, etypes = {}, {}, {}, {}, set()
    mode, name, generate = None, None, False
    for raw in open(path):
        line = raw.strip()
        if not line or line.startswith("**"):
            continue
        if line.startswith("*"):
            kw = [p.strip() for p in line.split(",")]
            params = dict(p.split("=", 1) for p in kw[1:] if "=" in p)
            key = kw[0].upper()
            generate = "GENERATE" in [p.upper() for p in kw[1:]]
            if key == "*NODE":
                mode, name = "node", params.get("NSET")
                if name:
                    nsets.setdefault(name, [])
            elif key == "*ELEMENT":
                mode, name = "element", params.get("ELSET")
                etypes.add(params["TYPE"])
                elsets.setdefault(name, [])
            elif key == "*NSET":
                mode, name = "nset", params["NSET"]
                nsets.setdefault(name, [])
            elif key == "*ELSET":
                mode, name = "elset", params["ELSET"]
                elsets.setdefault(name, [])
            else:
                mode = None
            continue
        fields = [f.strip() for f in line.split(",") if f.strip()]
        assert all(len(f) <= 20 for f in fields), line
        if mode == "node":
            nodes[int(fields[0])] = [float(f) for f in fields[1:]]
            if name:
                nsets[name].append(int(fields[0]))
        elif mode == "element":
            elements[int(fields[0])] = [int(f) for f in fields[1:]]
            elsets[name].append(int(fields[0]))
        elif mode in ("nset", "elset"):
            assert len(fields) <= 16
            ids = [int(f) for f in fields]
            if generate:
                ids = list(range(ids[0], ids[1] + 1, ids[2]))
            (nsets if mode == "nset" else elsets)[name].extend(ids)
    return nodes, elements, elsets, nsets, etypes


# -- registry, dispatch, atomic writes ----------------------------------------------


def test_every_format_is_registered():
    assert set(formats()) == {"inp", "msh", "vtu", "vtk", "stl", "ply", "glb", "obj"}
    for name, exts in formats().items():
        assert exts == (f".{name}",)


def test_unknown_extension_names_the_formats(tmp_path):
    with pytest.raises(ExportError) as err:
        cadquad.write(grid(), tmp_path / "mesh.xyz")
    msg = str(err.value)
    assert ".xyz" in msg
    for ext in (".inp", ".msh", ".vtu", ".vtk", ".stl", ".ply", ".glb", ".obj"):
        assert ext in msg
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ExportError, match="known formats"):
        cadquad.write(grid(), tmp_path / "noextension")


def test_missing_directory(tmp_path):
    with pytest.raises(ExportError, match="does not exist"):
        cadquad.write(grid(), tmp_path / "no" / "such" / "m.inp")


def test_extension_is_case_insensitive_and_file_format_overrides(tmp_path):
    m = grid()
    m.write(tmp_path / "MESH.INP")
    nodes, elements, *_ = read_inp(tmp_path / "MESH.INP")
    assert len(nodes) == m.n_points and len(elements) == m.n_quads
    cadquad.write(m, tmp_path / "mesh.txt", file_format="inp")
    assert read_inp(tmp_path / "mesh.txt")[1] == elements
    with pytest.raises(ExportError, match="unknown file_format 'abaqus'"):
        cadquad.write(m, tmp_path / "x.inp", file_format="abaqus")


@pytest.fixture
def boom_format():
    """A format whose writer dies half-way through the file."""

    def writer(mesh, path, **_):
        with open(path, "w") as fh:
            fh.write("half a mesh\n")
            fh.flush()
            raise RuntimeError("disk on fire")

    register_format("boom", [".boom"], writer)
    yield
    _FORMATS.pop("boom")
    from cadquad._export import _BY_EXTENSION

    _BY_EXTENSION.pop(".boom")


def test_failed_write_leaves_no_file_and_no_temp(tmp_path, boom_format):
    with pytest.raises(RuntimeError, match="disk on fire"):
        cadquad.write(grid(), tmp_path / "m.boom")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_old_file(tmp_path, boom_format):
    target = tmp_path / "m.boom"
    target.write_text("the good old mesh\n")
    with pytest.raises(RuntimeError):
        cadquad.write(grid(), target)
    assert target.read_text() == "the good old mesh\n"
    assert [p.name for p in tmp_path.iterdir()] == ["m.boom"]


def test_real_writer_failing_midway_leaves_nothing(tmp_path):
    # a NaN in the last node: the .inp writer fails after formatting the others
    pts = np.array(grid().points)
    pts[-1, 0] = np.nan
    bad = grid().with_points(pts)
    (tmp_path / "keep.inp").write_text("old\n")
    for name in ("new.inp", "keep.inp", "new.msh"):
        with pytest.raises(ExportError, match="non-finite"):
            cadquad.write(bad, tmp_path / name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.inp"]
    assert (tmp_path / "keep.inp").read_text() == "old\n"


def test_written_file_has_ordinary_permissions(tmp_path):
    mask = os.umask(0o022)
    os.umask(mask)
    cadquad.write(grid(), tmp_path / "m.inp")
    assert (tmp_path / "m.inp").stat().st_mode & 0o777 == 0o666 & ~mask


@pytest.mark.parametrize(("module", "ext"), [("meshio", ".vtu"), ("trimesh", ".stl")])
def test_missing_dependency_names_the_extra(tmp_path, monkeypatch, module, ext):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    with pytest.raises(DependencyError, match=r"pip install 'cadquad\[export\]'"):
        cadquad.write(grid(), tmp_path / f"m{ext}")
    assert list(tmp_path.iterdir()) == []


# -- .inp ----------------------------------------------------------------------------


def test_inp_round_trip(named_mesh, tmp_path):
    name, m = named_mesh
    path = tmp_path / "m.inp"
    m.write(path, element_type="S4")
    nodes, elements, elsets, nsets, etypes = read_inp(path)
    assert etypes == {"S4"}
    assert sorted(nodes) == list(range(1, m.n_points + 1))
    # repr where it fits in 20 characters, at least 13 significant digits elsewhere
    np.testing.assert_allclose([nodes[k + 1] for k in range(m.n_points)], m.points, rtol=1e-13)
    assert sorted(elements) == list(range(1, m.n_quads + 1))
    np.testing.assert_array_equal([elements[k + 1] for k in range(m.n_quads)], m.quads + 1)
    assert sorted(elsets["EALL"]) == list(range(1, m.n_quads + 1))
    for lab in labels(m):
        fid_match = np.flatnonzero(np.where(m.face_ids > 0, m.face_ids, 1) == lab) + 1
        assert sorted(elsets[f"FACE{lab}"]) == fid_match.tolist()
    for eid, ids in m.edge_nodes.items():
        assert nsets[f"EDGE{eid}"] == list(dict.fromkeys((np.asarray(ids) + 1).tolist()))
    for vid, node in m.vertex_nodes.items():
        assert nsets[f"VERTEX{vid}"] == [node + 1]
    assert nsets["NALL"] == list(range(1, m.n_points + 1))


@pytest.mark.parametrize(
    ("maker", "expected"),
    [(grid, "CPS4"), (lambda: grid(z=3.0), "CPS4"), (fold, "S4"), (two_faces_plane, "S4")],
)
def test_inp_default_element_type(tmp_path, maker, expected):
    maker().write(tmp_path / "m.inp")
    assert read_inp(tmp_path / "m.inp")[4] == {expected}


@pytest.mark.parametrize("etype", ["CPS4", "CPE4", "CAX4", "S4", "S4R", "cps4"])
def test_inp_element_types(tmp_path, etype):
    grid(x0=0.5).write(tmp_path / "m.inp", element_type=etype)
    nodes, _, _, _, etypes = read_inp(tmp_path / "m.inp")
    assert etypes == {etype.upper()}
    assert {len(c) for c in nodes.values()} == ({2} if etype.upper()[0] == "C" else {3})


def test_inp_unknown_element_type(tmp_path):
    with pytest.raises(ExportError, match="CPS4, CPE4, CAX4, S4, S4R"):
        grid().write(tmp_path / "m.inp", element_type="C3D8")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("etype", ["CPS4", "CPE4", "CAX4"])
def test_inp_plane_elements_refuse_3d_meshes(tmp_path, etype):
    with pytest.raises(ExportError, match="z = const"):
        fold().write(tmp_path / "m.inp", element_type=etype)
    assert list(tmp_path.iterdir()) == []


def test_inp_plane_elements_are_counter_clockwise_in_xy(tmp_path):
    m = grid(3, 2, flip=True)  # quads clockwise in x-y
    m.write(tmp_path / "m.inp", element_type="CPS4")
    nodes, elements, *_ = read_inp(tmp_path / "m.inp")
    for conn in elements.values():
        xy = np.array([nodes[n] for n in conn])
        x, y = xy[:, 0], xy[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
    # a shell keeps the mesh's own orientation
    m.write(tmp_path / "s.inp", element_type="S4")
    assert read_inp(tmp_path / "s.inp")[1][1] == (m.quads[0] + 1).tolist()


def test_inp_cax4_needs_nonnegative_radius(tmp_path):
    with pytest.raises(ExportError, match="x >= 0"):
        grid(x0=-1.0).write(tmp_path / "m.inp", element_type="CAX4")
    grid(x0=0.0).write(tmp_path / "m.inp", element_type="CAX4")  # the axis itself is fine


def test_inp_plane_elements_in_offset_plane_write_xy(tmp_path):
    m = grid(3, 3, z=5.0)
    m.write(tmp_path / "m.inp", element_type="CPE4")
    nodes = read_inp(tmp_path / "m.inp")[0]
    np.testing.assert_allclose([nodes[k + 1] for k in range(m.n_points)], m.points[:, :2])


def test_inp_set_lines_hold_at_most_16_ids(tmp_path):
    m = grid(40, 2)
    m.write(tmp_path / "m.inp")
    text = (tmp_path / "m.inp").read_text()
    block = text.split("*NSET, NSET=EDGE1\n")[1].split("*")[0].strip().splitlines()
    assert [len(line.split(",")) for line in block] == [16, 16, 9]


def shell_sections(path) -> list[tuple[str, str, float]]:
    """(ELSET, MATERIAL, thickness) of every *SHELL SECTION card."""
    lines = path.read_text().splitlines()
    out = []
    for k, line in enumerate(lines):
        if line.upper().startswith("*SHELL SECTION"):
            opts = dict(p.strip().split("=") for p in line.split(",")[1:])
            out.append((opts["ELSET"], opts["MATERIAL"], float(lines[k + 1])))
    return out


def test_inp_shell_thickness_one_section_or_one_per_face(tmp_path):
    m = fold()
    m.write(tmp_path / "a.inp", element_type="S4R", shell_thickness=0.02, material="STEEL")
    assert shell_sections(tmp_path / "a.inp") == [("EALL", "STEEL", 0.02)]
    m.write(tmp_path / "b.inp", shell_thickness={2: 0.5, 1: 1e-7}, material="AL")
    assert shell_sections(tmp_path / "b.inp") == [("FACE1", "AL", 1e-7), ("FACE2", "AL", 0.5)]
    # the sections come after the sets they name, and the mesh is unchanged
    text = (tmp_path / "b.inp").read_text()
    assert text.index("*SHELL SECTION") > text.index("ELSET=FACE2")
    assert read_inp(tmp_path / "b.inp")[1] == read_inp(tmp_path / "a.inp")[1]
    m.write(tmp_path / "c.inp")
    assert shell_sections(tmp_path / "c.inp") == []


@pytest.mark.parametrize(
    ("options", "match"),
    [
        (dict(shell_thickness=0.1), "material="),
        (dict(shell_thickness=0.1, material="A,B"), "material="),
        (dict(material="STEEL"), "give both"),
        (dict(shell_thickness={1: 0.1}, material="S"), r"face\(s\) \[2\]"),
        (dict(shell_thickness=-0.1, material="S"), "positive"),
        (dict(shell_thickness={1: 0.1, 2: math.nan}, material="S"), "FACE2 must be a positive"),
        (dict(element_type="CPS4", shell_thickness=0.1, material="S"), "shell element type"),
    ],
)
def test_inp_shell_thickness_refuses_bad_options(tmp_path, options, match):
    mesh = grid() if options.get("element_type") == "CPS4" else fold()
    with pytest.raises(ExportError, match=match):
        mesh.write(tmp_path / "m.inp", **options)
    assert list(tmp_path.iterdir()) == []


NASTY = [
    -3.74301426749083e-06,  # the 21-character repr from the issue
    -1.2345678901234567e-300,
    -9.87654321098765e200,
    123456789.12345678,
    -0.00012345678901234567,
    2.2250738585072014e-308,
    5e-324,
    -1.7976931348623157e308,
    1 / 3,
    -2 / 3 * 1e-5,
    -0.0,
]


@pytest.mark.parametrize("x", NASTY)
def test_format_float_fits_calculix_fields(x):
    s = format_float(x)
    assert len(s) <= 20
    assert math.isclose(float(s), x, rel_tol=1e-12, abs_tol=1e-323)
    if len(repr(x)) <= 20:
        assert float(s) == x  # exact whenever repr fits


def test_format_float_keeps_15_digits_for_the_issue_value():
    s = format_float(-3.74301426749083e-06)
    assert len(repr(-3.74301426749083e-06)) == 21  # the reason for the rule
    assert s == "-3.74301426749083e-6"
    assert float(s) == -3.74301426749083e-06


@settings(max_examples=500, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_format_float_any_double(x):
    s = format_float(x)
    assert len(s) <= 20
    assert math.isclose(float(s), x, rel_tol=1e-12, abs_tol=1e-320)
    assert re.fullmatch(r"-?\d+(\.\d*)?(e-?\d+)?", s), s


def test_inp_nasty_coordinates_stay_within_20_characters(tmp_path):
    pts = np.array(grid(3, 3).points)
    vals = np.resize(np.array(NASTY[:5] + NASTY[8:]), pts[:, :2].size).reshape(-1, 2)
    pts[:, :2] += vals * 1e-3
    m = grid(3, 3).with_points(pts)
    m.write(tmp_path / "m.inp", element_type="S4")
    nodes = read_inp(tmp_path / "m.inp")[0]  # asserts every field <= 20 characters
    np.testing.assert_allclose(
        [nodes[k + 1] for k in range(m.n_points)], m.points, rtol=1e-12, atol=0
    )


def test_inp_refuses_non_finite_coordinates(tmp_path):
    pts = np.array(grid().points)
    pts[3, 1] = np.inf
    with pytest.raises(ExportError, match="node 3"):
        grid().with_points(pts).write(tmp_path / "m.inp")


# -- .msh ------------------------------------------------------------------------------


@pytest.mark.parametrize("version", ["4.1", "2.2"])
def test_msh_round_trip_meshio(named_mesh, tmp_path, version):
    meshio = pytest.importorskip("meshio")
    _, m = named_mesh
    m.write(tmp_path / "m.msh", msh_version=float(version))
    assert (tmp_path / "m.msh").read_text().splitlines()[1].startswith(version)
    r = meshio.read(tmp_path / "m.msh")
    assert len(r.points) == m.n_points
    # version 4.1 lists nodes per geometric entity, so meshio may reorder them:
    # compare the quads' corner coordinates, in element order
    quads = np.vstack([c.data for c in r.cells if c.type == "quad"])
    assert len(quads) == m.n_quads
    np.testing.assert_allclose(r.points[quads], m.points[m.quads], rtol=1e-15)
    n_lines = sum(len(c.data) for c in r.cells if c.type == "line")
    assert n_lines == n_segments(m)
    names = set(r.field_data)
    assert names == {f"FACE{k}" for k in labels(m)} | {f"EDGE{e}" for e in m.edge_nodes}


@pytest.fixture(scope="module")
def gmsh_api():
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize(interruptible=False)
    gmsh.option.setNumber("General.Terminal", 0)
    yield gmsh
    gmsh.finalize()


def gmsh_groups(gmsh, path):
    """{name: (dim, element count, node tags)} of every physical group gmsh finds."""
    gmsh.clear()
    gmsh.open(str(path))
    out = {}
    for dim, tag in gmsh.model.getPhysicalGroups():
        name = gmsh.model.getPhysicalName(dim, tag)
        count, nodes = 0, []
        for ent in gmsh.model.getEntitiesForPhysicalGroup(dim, tag):
            _, etags, enodes = gmsh.model.mesh.getElements(dim, int(ent))
            count += sum(len(t) for t in etags)
            nodes += [np.asarray(n) for n in enodes]
        out[name] = (dim, count, np.concatenate(nodes) if nodes else np.zeros(0))
    return out


@pytest.mark.parametrize("version", [4.1, 2.2])
def test_msh_gmsh_finds_every_quad_and_group(named_mesh, tmp_path, gmsh_api, version):
    gmsh = gmsh_api
    _, m = named_mesh
    path = tmp_path / "m.msh"
    m.write(path, msh_version=version)
    groups = gmsh_groups(gmsh, path)
    types, etags, enodes = gmsh.model.mesh.getElements(2)
    assert list(types) == [3]  # 4-node quadrangles only
    assert len(etags[0]) == m.n_quads
    conn = np.asarray(enodes[0]).reshape(-1, 4) - 1
    order = np.argsort(etags[0])
    np.testing.assert_array_equal(conn[order], m.quads)
    tags, coords, _ = gmsh.model.mesh.getNodes()
    assert len(tags) == m.n_points
    np.testing.assert_allclose(coords.reshape(-1, 3)[np.argsort(tags)], m.points)
    fl = np.where(m.face_ids > 0, m.face_ids, 1)
    for lab in labels(m):
        dim, count, _ = groups[f"FACE{lab}"]
        assert (dim, count) == (2, int(np.count_nonzero(fl == lab)))
    for eid in m.edge_nodes:
        dim, count, nodes = groups[f"EDGE{eid}"]
        assert (dim, count) == (1, len(boundary_segments(m, eid)))
        assert set((nodes - 1).tolist()) == set(np.asarray(m.edge_nodes[eid]).tolist())
    assert len(groups) == len(labels(m)) + len(m.edge_nodes)


def test_msh_closed_curve_gets_its_closing_segment():
    m = annulus(nt=12)
    assert len(boundary_segments(m, 1)) == 12  # 12 nodes on a closed circle, 12 segments
    # an open chain keeps its count: nodes - 1
    assert len(boundary_segments(grid(), 1)) == len(grid().edge_nodes[1]) - 1


def test_msh_bad_version(tmp_path):
    with pytest.raises(ExportError, match="4.1 or 2.2"):
        grid().write(tmp_path / "m.msh", msh_version=3)


# -- meshio formats ------------------------------------------------------------------


@pytest.mark.parametrize("ext", ["vtu", "vtk"])
@pytest.mark.parametrize("binary", [True, False])
def test_vtk_round_trip_with_quality(named_mesh, tmp_path, ext, binary):
    meshio = pytest.importorskip("meshio")
    _, m = named_mesh
    m.write(tmp_path / f"m.{ext}", binary=binary)
    r = meshio.read(tmp_path / f"m.{ext}")
    rtol = 1e-15 if binary else 1e-10  # meshio writes ASCII with 11 decimals
    np.testing.assert_allclose(r.points, m.points, rtol=rtol, atol=1e-15)
    assert [c.type for c in r.cells] == ["quad"]
    np.testing.assert_array_equal(r.cells[0].data, m.quads)
    np.testing.assert_array_equal(r.cell_data["face_id"][0], m.face_ids)
    q = cell_quality(m)
    assert set(q) <= set(r.cell_data)
    for key, val in q.items():
        np.testing.assert_allclose(r.cell_data[key][0], val, rtol=rtol, equal_nan=True)
    np.testing.assert_allclose(r.point_data["node_size"], m.node_sizes, equal_nan=True)


def test_cell_quality_values():
    m = grid(2, 1, w=2.0, h=1.0)  # two unit squares
    q = cell_quality(m)
    np.testing.assert_allclose(q["scaled_jacobian"], 1.0)
    np.testing.assert_allclose(q["min_angle"], 90.0)
    np.testing.assert_allclose(q["max_angle"], 90.0)
    np.testing.assert_allclose(q["aspect_ratio"], 1.0)
    np.testing.assert_allclose(q["size_ratio"], 1.0)  # edge 1 over node size 1
    # shear the top-right node: the second quad's worst corner drops to sin(45 deg)
    pts = np.array(m.points)
    pts[5, 0] += 1.0
    q = cell_quality(m.with_points(pts))
    assert q["scaled_jacobian"][0] == pytest.approx(1.0)
    assert q["scaled_jacobian"][1] == pytest.approx(math.sqrt(0.5))
    assert q["max_angle"][1] == pytest.approx(135.0)
    # a clockwise quad about its face normal is inverted
    assert (cell_quality(grid(flip=True))["scaled_jacobian"] > 0).all()
    cw_about_up = QuadMesh(grid().points, grid().quads[:, ::-1], grid().face_ids)
    assert (cell_quality(cw_about_up)["scaled_jacobian"] < 0).all()


# -- trimesh formats -----------------------------------------------------------------


@pytest.mark.parametrize("ext", ["stl", "ply", "glb", "obj"])
def test_triangle_formats_round_trip(named_mesh, tmp_path, ext):
    trimesh = pytest.importorskip("trimesh")
    _, m = named_mesh
    m.write(tmp_path / f"m.{ext}")
    r = trimesh.load(tmp_path / f"m.{ext}", force="mesh", process=False)
    assert len(r.faces) == 2 * m.n_quads
    p = m.points[m.quads]
    # planar quads: area of the two triangles = shoelace area of the quad
    quad_area = 0.5 * np.linalg.norm(np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1]), axis=1).sum()
    assert r.area == pytest.approx(quad_area, rel=1e-6)
    if ext != "stl":  # stl stores triangle corners, not shared vertices
        assert len(r.vertices) == m.n_points
        np.testing.assert_allclose(r.vertices, m.points, rtol=1e-6, atol=1e-6)


def test_triangles_keep_orientation_and_cut_the_short_diagonal():
    pts = np.array([[0, 0, 0], [3, 0, 0], [3.2, 1, 0], [0.2, 1, 0]], float)
    kite = QuadMesh(pts, [[0, 1, 2, 3]], [0])
    t = triangles(kite)
    assert t.shape == (2, 3)
    d02 = np.linalg.norm(pts[2] - pts[0])
    d13 = np.linalg.norm(pts[3] - pts[1])
    cut = {0, 2} if d02 <= d13 else {1, 3}
    assert set(t[0]) & set(t[1]) == cut
    for tri in t:  # both counter-clockwise like the quad
        a, b, c = pts[tri]
        assert np.cross(b - a, c - a)[2] > 0


# -- conversions ------------------------------------------------------------------------


def test_to_meshio_and_trimesh(named_mesh):
    _, m = named_mesh
    mm = m.to_meshio()
    np.testing.assert_array_equal(mm.cells_dict["quad"], m.quads)
    np.testing.assert_array_equal(mm.cell_data["face_id"][0], m.face_ids)
    tm = m.to_trimesh()
    assert tm.faces.shape == (2 * m.n_quads, 3)
    np.testing.assert_array_equal(tm.face_attributes["face_id"], np.repeat(m.face_ids, 2))


def test_to_skfem_area_and_named_boundaries():
    skfem = pytest.importorskip("skfem")
    m = grid(4, 3, w=2.0, h=1.0, z=7.0)
    sk = m.to_skfem()
    assert isinstance(sk, skfem.MeshQuad)
    basis = skfem.Basis(sk, skfem.ElementQuad1())
    area = skfem.Functional(lambda w: 1.0 + 0 * w.x[0]).assemble(basis)
    assert area == pytest.approx(2.0)
    assert set(sk.boundaries) == {"EDGE1", "EDGE2", "EDGE3", "EDGE4"}
    assert len(sk.boundaries["EDGE1"]) == 4 and len(sk.boundaries["EDGE2"]) == 3
    mid = sk.p[:, sk.facets[:, sk.boundaries["EDGE2"]]].mean(axis=1)
    np.testing.assert_allclose(mid[0], 2.0)  # edge 2 is the right side
    assert len(sk.subdomains["FACE1"]) == m.n_quads
    # clockwise input is turned counter-clockwise, as skfem needs
    cw = grid(3, 2, flip=True).to_skfem()
    area = skfem.Functional(lambda w: 1.0 + 0 * w.x[0]).assemble(
        skfem.Basis(cw, skfem.ElementQuad1())
    )
    assert area == pytest.approx(2.0)


def test_to_skfem_refuses_3d():
    pytest.importorskip("skfem")
    with pytest.raises(ExportError, match="z = const"):
        fold().to_skfem()


# -- end to end with the real mesher -------------------------------------------------


@pytest.fixture(scope="module")
def plate_mesh():
    from shapely.geometry import box

    try:
        return cadquad.mesh(box(0, 0, 2, 1), size=0.1)
    except NotImplementedError:  # pragma: no cover - the core is not there yet
        pytest.skip("cadquad.mesh is not implemented yet")


@pytest.mark.parametrize("ext", ["inp", "msh", "vtu", "vtk", "stl", "ply", "glb", "obj"])
def test_real_mesh_every_format(plate_mesh, tmp_path, ext):
    m = plate_mesh
    cadquad.write(m, tmp_path / f"plate.{ext}")
    assert (tmp_path / f"plate.{ext}").stat().st_size > 0
    if ext == "inp":
        nodes, elements, elsets, nsets, etypes = read_inp(tmp_path / "plate.inp")
        assert etypes == {"CPS4"}
        assert len(elements) == m.n_quads and len(elsets["FACE1"]) == m.n_quads
        assert {f"EDGE{e}" for e in m.edge_nodes} <= set(nsets)
        assert {f"VERTEX{v}" for v in m.vertex_nodes} <= set(nsets)
        assert len(m.vertex_nodes) == 4 and len(m.edge_nodes) == 4
    if ext in ("vtu", "msh"):
        r = pytest.importorskip("meshio").read(tmp_path / f"plate.{ext}")
        assert len(r.cells_dict["quad"]) == m.n_quads
    if ext == "glb":
        r = pytest.importorskip("trimesh").load(tmp_path / "plate.glb", force="mesh")
        assert r.area == pytest.approx(2.0)


def test_real_mesh_gmsh_opens_both_versions(plate_mesh, tmp_path, gmsh_api):
    for version in (4.1, 2.2):
        plate_mesh.write(tmp_path / "plate.msh", msh_version=version)
        groups = gmsh_groups(gmsh_api, tmp_path / "plate.msh")
        assert groups["FACE1"][:2] == (2, plate_mesh.n_quads)
        total_lines = sum(c for d, c, _ in groups.values() if d == 1)
        assert total_lines == n_segments(plate_mesh) > 0
        # the boundary segments enclose the plate: their lengths add up to its perimeter
        P = plate_mesh.points
        per = sum(
            np.linalg.norm(P[s[:, 1]] - P[s[:, 0]], axis=1).sum()
            for s in (boundary_segments(plate_mesh, e) for e in plate_mesh.edge_nodes)
        )
        assert per == pytest.approx(6.0)
