"""The B-rep pipeline of the core, driven by a kernel of a few lines (issue 14).

``cadquad._brep`` documents what a kernel adapter provides; here a cube
written in plain numpy provides it, with no CAD kernel imported, and the
pipeline must give a closed, outward, valid all-quad shell. A second kernel
would plug in the same way, touching only its adapter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from cadquad._assemble import MeshBuilder
from cadquad._brep import mesh_brep
from cadquad._edgenodes import BrepEdge
from cadquad._errors import TooManyElementsError
from cadquad._geom2d import corner_jacobians
from cadquad._sizes import as_size_function


class _Line:
    """The curve sampler of the protocol for a straight edge (parameter = arc length)."""

    def __init__(self, edge):
        p0, p1 = edge.shape  # this kernel's edge: its two end points
        self.p0, self.length = p0, float(np.linalg.norm(p1 - p0))
        self.d = (p1 - p0) / self.length

    def samples(self, count):
        s = np.linspace(0.0, self.length, count)
        return s, s.copy(), self.p0 + s[:, None] * self.d

    def at_lengths(self, edge, s):
        params = np.asarray(s, dtype=np.float64).copy()
        params[0], params[-1] = 0.0, self.length
        return params, self.p0 + params[:, None] * self.d


@dataclass
class _Face:
    fid: int
    corners: list  # vertex ids, counter-clockwise about the outward normal
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    normal: np.ndarray
    area: float = 1.0
    smap: object = None
    flip: bool = False
    wires: list = field(default_factory=list)

    def box(self):  # pragma: no cover - curved faces only
        raise AssertionError("a planar face's size comes from its loops")

    def is_valid(self) -> bool:
        return True

    def estimate_points(self) -> np.ndarray:
        return self.origin[None, :] + 0.5 * (self.x_axis + self.y_axis)


class _Cube:
    """The model of the protocol for the cube [0, side]^3, ids as a kernel would give them."""

    def __init__(self, side=1.0):
        self.source, self.skipped, self.failed = None, {}, {}
        self.verts = {
            1 + i: side * np.array([(i >> 2) & 1, (i >> 1) & 1, i & 1], dtype=np.float64)
            for i in range(8)
        }
        vid = {tuple((p / side).astype(int)): k for k, p in self.verts.items()}
        self.faces, self.edges, self._pairs = {}, {}, {}
        eye = np.eye(3)
        for a in range(3):
            for side_ in (0, 1):
                b, c = (a + 1) % 3, (a + 2) % 3
                if side_ == 0:
                    b, c = c, b  # -e_a = e_c x e_b
                corners = []
                for x, y in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    key = [0, 0, 0]
                    key[a], key[b], key[c] = side_, x, y
                    corners.append(vid[tuple(key)])
                fid = len(self.faces) + 1
                normal = eye[a] * (1 if side_ else -1)
                origin = self.verts[corners[0]]
                self.faces[fid] = _Face(
                    fid, corners, origin, eye[b], eye[c], normal, area=side * side
                )

    def edge(self, eid):
        return self.edges[eid]

    def vertex_point(self, vid):
        return self.verts[vid]

    def read_wires(self, face):
        uses = []
        for k in range(4):
            v, w = face.corners[k], face.corners[(k + 1) % 4]
            lo, hi = min(v, w), max(v, w)
            if (lo, hi) not in self._pairs:
                eid = len(self._pairs) + 1
                self._pairs[(lo, hi)] = eid
                p0, p1 = self.verts[lo], self.verts[hi]
                length = float(np.linalg.norm(p1 - p0))
                self.edges[eid] = BrepEdge(eid, (p0, p1), lo, hi, 0.0, length)
            uses.append((self._pairs[(lo, hi)], v == lo))
        face.wires = [uses]

    def curve(self, eid):
        return _Line(self.edges[eid])

    def instances(self, fids):
        return {}

    def relative_transform(self, rep_fid, fid):  # pragma: no cover - no instances here
        raise AssertionError

    def second_order(self, fids, edge_params):
        return None, None


def test_a_kernel_of_a_few_lines_gets_a_closed_valid_shell():
    mesh = mesh_brep(_Cube(2.0), as_size_function(0.3))
    assert mesh.quads.shape[1] == 4 and len(mesh.faces) == 6
    # closed and outward: every undirected edge twice, each direction once
    e = np.stack([mesh.quads, np.roll(mesh.quads, -1, axis=1)], axis=-1).reshape(-1, 2)
    directed = {tuple(x) for x in e.tolist()}
    assert len(directed) == len(e), "an edge run twice the same way: orientation error"
    assert all((b, a) in directed for a, b in directed), "a free edge: the shell is open"
    # the shell encloses the cube's volume (divergence theorem over the quads' triangles)
    P = mesh.points
    t = mesh.quads
    vol = sum(
        np.einsum("ij,ij->i", P[t[:, 0]], np.cross(P[t[:, i]], P[t[:, i + 1]])).sum() / 6
        for i in (1, 2)
    )
    assert vol == pytest.approx(8.0, rel=1e-9)
    for fid, fm in mesh.faces.items():
        sj = corner_jacobians(fm.uv, fm.quads)
        assert sj.min() > 0.5, f"face {fid}: a poor or inverted quad"
    # every node of an edge lies on its line
    for ids in mesh.edge_nodes.values():
        d = P[ids[-1]] - P[ids[0]]
        off = np.cross(P[ids] - P[ids[0]], d)
        assert np.abs(off).max() < 1e-12


def test_the_element_guard_runs_on_the_protocol():
    with pytest.raises(TooManyElementsError, match="max_elements"):
        mesh_brep(_Cube(), as_size_function(0.01), max_elements=1000)


def test_builder_compaction_renumbers_every_record():
    b = MeshBuilder()
    ids = b.add_nodes(np.arange(12.0).reshape(6, 2), boundary=True)
    b.add_quads(ids[[0, 1, 4, 5]][None, :], face_id=3)
    m = b.build(
        node_sizes=lambda p: np.ones(len(p)),
        edge_nodes={1: ids[[0, 1]], 2: ids[[2, 3]]},
        vertex_nodes={1: 0, 2: 2, 3: 5},
        compact=True,
    )
    assert m.quads.tolist() == [[0, 1, 2, 3]]
    assert m.points[:, :2].tolist() == [[0, 1], [2, 3], [8, 9], [10, 11]]
    assert set(m.edge_nodes) == {1} and m.vertex_nodes == {1: 0, 3: 3}
    assert m.face_ids.tolist() == [3] and len(m.node_sizes) == 4
