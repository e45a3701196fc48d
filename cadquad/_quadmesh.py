"""The mesh container: :class:`QuadMesh` and its per-face view :class:`FaceMesh`.

Array convention, used at every stage boundary of cadquad::

    points  (N, 3) float64   model-space coordinates (z = 0 for 2-D input)
    quads   (M, 4) int64     node indices, counter-clockwise about the face normal

Local node order of a quad (counter-clockwise seen from the side the normal
points to)::

    3 ------- 2
    |         |
    |         |
    0 ------- 1

A second-order mesh (:meth:`QuadMesh.elevated`) keeps ``quads`` as the
corner nodes and adds ``mid_nodes`` (M, 4), mid-side node ``k`` on the edge
from corner ``k`` to corner ``k + 1``, and for 9-node quads ``centre_nodes``
(M,); ``elements`` puts them together, corners first (the order of gmsh,
VTK, Abaqus/CalculiX, meshio and scikit-fem)::

    3 --- 6 --- 2
    |           |
    7     8     5
    |           |
    0 --- 4 --- 1
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

__all__ = ["QuadMesh", "FaceMesh"]


def _frozen(a, dtype, ndim_shape=None) -> np.ndarray:
    arr = np.array(a, dtype=dtype, order="C", copy=True)
    if ndim_shape is not None and arr.size == 0:
        arr = arr.reshape(ndim_shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class FaceMesh:
    """The mesh of one face, as a view into the global :class:`QuadMesh`.

    Attributes
    ----------
    face_id : int
        1-based CAD face index (0 for 2-D input).
    nodes : (n,) int64
        Global node ids of the face's nodes; local node ``k`` is ``nodes[k]``.
    quads : (m, 4) int64
        Quads in local node ids, counter-clockwise about the face normal.
    uv : (n, 2) float64
        Plane coordinates of the local nodes in the face's frame.
    edge_ids : (n,) int64
        CAD edge id each local boundary node lies on, ``-1`` for interior nodes
        (a node at a vertex carries one of the edges meeting there).
    edge_params : (n,) float64
        Curve parameter of each boundary node on ``edge_ids``; NaN inside.
    origin, x_axis, y_axis, normal : (3,) float64
        The face plane frame: ``point = origin + u * x_axis + v * y_axis``
        (zeros on a curved face).
    surface : str
        ``"plane"``, or the kind of a curved face's surface (``"cylinder"``,
        ``"cone"``, ``"sphere"``, ``"torus"``, ``"revolution"``, ``"bspline"``, ...).
        On a curved face ``uv`` holds the surface parameters ``(u, v)`` of the
        nodes; a seam's nodes appear twice in ``nodes``, once per side (with
        their two ``(u, v)``), as a kernel's triangulation of a periodic face has them.
    quad_normals : (m, 3) float64 or None
        A curved face's unit surface normal at each quad's centre, facing out
        of the face; None on a planar face (``normal`` holds).
    flattening : str
        How a curved face was laid flat to be meshed (``cadquad._surface``):
        ``"strip"``, ``"sector"`` (unrolled), ``"polar"``, ``"arc length"``.
    distortion : float
        The flattening's worst stretch ratio of a square (1: isometric or conformal).
    """

    face_id: int
    nodes: np.ndarray
    quads: np.ndarray
    uv: np.ndarray
    edge_ids: np.ndarray
    edge_params: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    x_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    y_axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    surface: str = "plane"
    quad_normals: np.ndarray | None = None
    flattening: str = ""
    distortion: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "nodes", _frozen(self.nodes, np.int64, (0,)))
        object.__setattr__(self, "quads", _frozen(self.quads, np.int64, (0, 4)))
        object.__setattr__(self, "uv", _frozen(self.uv, np.float64, (0, 2)))
        object.__setattr__(self, "edge_ids", _frozen(self.edge_ids, np.int64, (0,)))
        object.__setattr__(self, "edge_params", _frozen(self.edge_params, np.float64, (0,)))
        for name in ("origin", "x_axis", "y_axis", "normal"):
            object.__setattr__(self, name, _frozen(getattr(self, name), np.float64))
        if self.quad_normals is not None:
            object.__setattr__(self, "quad_normals", _frozen(self.quad_normals, np.float64, (0, 3)))

    def normals(self) -> np.ndarray:
        """(m, 3) unit normal each quad faces: the plane's, or the surface's at its centre."""
        if self.quad_normals is not None:
            return np.asarray(self.quad_normals)
        return np.tile(self.normal, (len(self.quads), 1))

    @property
    def boundary_nodes(self) -> np.ndarray:
        """Local ids of the nodes on the face boundary."""
        return np.flatnonzero(self.edge_ids >= 0)

    def __repr__(self) -> str:
        # the dataclass default prints every array in full (14 KB for a small face)
        # + 0.0 prints -0.0 as 0
        if self.surface != "plane":
            return (
                f"FaceMesh(face_id={self.face_id}, nodes={len(self.nodes)}, "
                f"quads={len(self.quads)}, {self.surface} laid out as {self.flattening})"
            )
        o, n = (", ".join(f"{float(c) + 0.0:.4g}" for c in v) for v in (self.origin, self.normal))
        return (
            f"FaceMesh(face_id={self.face_id}, nodes={len(self.nodes)}, quads={len(self.quads)}, "
            f"plane origin=({o}) normal=({n}))"
        )


@dataclass(frozen=True)
class QuadMesh:
    """An all-quadrilateral mesh, immutable; transforms return new meshes.

    Attributes
    ----------
    points : (N, 3) float64
        Node coordinates in model space.
    quads : (M, 4) int64
        Node indices per quad, counter-clockwise about the face normal.
    face_ids : (M,) int64
        Face each quad belongs to (0 for 2-D input, 1-based CAD face ids).
    node_sizes : (N,) float64
        Requested element size ``h`` at each node (NaN where unknown).
    boundary : (N,) bool
        True for nodes on a face boundary (they never move).
    faces : Mapping[int, FaceMesh]
        Per-face views, keyed by face id.
    edge_nodes : Mapping[int, ndarray]
        Global node ids along each boundary edge, in curve order. For 2-D input
        the edges are the boundary curves between corners, numbered from 1.
    vertex_nodes : Mapping[int, int]
        Global node id of each vertex (corner), numbered from 1.
    skipped_faces, failed_faces : Mapping[int, str]
        Faces not meshed (non-planar) or that failed with ``errors="skip"``,
        with the reason.
    mid_nodes : (M, 4) int64 or None
        Second order: the mid-side node of edge ``k`` (corner ``k`` to
        ``k + 1``) of each quad, numbered after every corner node. In a
        second-order mesh ``edge_nodes`` interleaves them: corner, mid-side,
        corner, ... (``2 n + 1`` nodes for ``n`` segments).
    centre_nodes : (M,) int64 or None
        9-node quads: the centre node of each quad.
    surface_midpoints : callable or None
        ``surface_midpoints(face_id, uv) -> (K, 3)``: the point on a curved
        face's surface midway (in its flattening) between the nodes whose
        surface parameters are ``uv`` (K, n, 2); second order puts the
        mid-side (and centre) nodes of curved faces there.
    curve_midpoints : callable or None
        ``curve_midpoints(edge_id, k) -> (len(k), 3)``: the points of the
        true curve of ``edge_id`` midway by arc length between its corner
        nodes ``k`` and ``k + 1`` (positions in the first-order
        ``edge_nodes[edge_id]``). Set by :func:`cadquad.mesh`; what
        :meth:`elevated` puts boundary mid-side nodes on.
    moved_mid_nodes : int
        Second order: boundary mid-side nodes moved from their curve toward
        the chord to keep the element valid (see :mod:`cadquad._order2`).
    """

    points: np.ndarray
    quads: np.ndarray
    face_ids: np.ndarray
    node_sizes: np.ndarray | None = None
    boundary: np.ndarray | None = None
    faces: Mapping[int, FaceMesh] = field(default_factory=dict)
    edge_nodes: Mapping[int, np.ndarray] = field(default_factory=dict)
    vertex_nodes: Mapping[int, int] = field(default_factory=dict)
    skipped_faces: Mapping[int, str] = field(default_factory=dict)
    failed_faces: Mapping[int, str] = field(default_factory=dict)
    mid_nodes: np.ndarray | None = None
    centre_nodes: np.ndarray | None = None
    curve_midpoints: Callable | None = field(default=None, compare=False, repr=False)
    moved_mid_nodes: int = 0
    surface_midpoints: Callable | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim == 2 and pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        object.__setattr__(self, "points", _frozen(pts, np.float64, (0, 3)))
        object.__setattr__(self, "quads", _frozen(self.quads, np.int64, (0, 4)))
        object.__setattr__(self, "face_ids", _frozen(self.face_ids, np.int64, (0,)))
        n = len(self.points)
        sizes = np.full(n, np.nan) if self.node_sizes is None else self.node_sizes
        object.__setattr__(self, "node_sizes", _frozen(sizes, np.float64, (0,)))
        bnd = np.zeros(n, dtype=bool) if self.boundary is None else self.boundary
        object.__setattr__(self, "boundary", _frozen(bnd, bool, (0,)))
        for name in ("faces", "edge_nodes", "vertex_nodes", "skipped_faces", "failed_faces"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))
        if self.points.shape[1] != 3:
            raise ValueError(f"points must be (N, 3), got {self.points.shape}")
        if self.quads.shape[1] != 4:
            raise ValueError(f"quads must be (M, 4), got {self.quads.shape}")
        if len(self.face_ids) != len(self.quads):
            raise ValueError(
                f"len(quads) = {len(self.quads)}, but len(face_ids) = {len(self.face_ids)}"
            )
        if self.mid_nodes is None and self.centre_nodes is not None:
            raise ValueError("centre_nodes need mid_nodes (9-node quads are second order)")
        if self.mid_nodes is not None:
            mid = _frozen(self.mid_nodes, np.int64, (0, 4))
            object.__setattr__(self, "mid_nodes", mid)
            if mid.shape != self.quads.shape:
                raise ValueError(f"mid_nodes must be {self.quads.shape}, got {mid.shape}")
            if self.centre_nodes is not None:
                centre = _frozen(self.centre_nodes, np.int64, (0,))
                object.__setattr__(self, "centre_nodes", centre)
                if centre.shape != (len(self.quads),):
                    raise ValueError(
                        f"centre_nodes must be ({len(self.quads)},), got {centre.shape}"
                    )
            if len(mid) and self.quads.max() >= mid.min():
                raise ValueError("mid-side nodes must be numbered after every corner node")

    # -- sizes -------------------------------------------------------------
    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_quads(self) -> int:
        return len(self.quads)

    @property
    def order(self) -> int:
        """1 for 4-node quads, 2 for 8- and 9-node quads."""
        return 1 if self.mid_nodes is None else 2

    @property
    def elements(self) -> np.ndarray:
        """(M, 4), (M, 8) or (M, 9) node ids: corners, mid-side nodes, centre."""
        if self.mid_nodes is None:
            return self.quads
        cols = [self.quads, self.mid_nodes]
        if self.centre_nodes is not None:
            cols.append(self.centre_nodes[:, None])
        return np.hstack(cols)

    def __repr__(self) -> str:
        kind = "" if self.order == 1 else f", nodes per quad={self.elements.shape[1]}"
        return (
            f"QuadMesh(points={self.n_points}, quads={self.n_quads}{kind}, "
            f"faces={len(self.faces)}, skipped={len(self.skipped_faces)}, "
            f"failed={len(self.failed_faces)})"
        )

    # -- transforms (past participle: return new meshes) -------------------
    def with_points(self, points: np.ndarray) -> QuadMesh:
        """A copy with new node coordinates (same topology)."""
        return replace(self, points=points)

    def smoothed(self, **options) -> QuadMesh:
        """A copy smoothed by :func:`cadquad.smooth` (boundary nodes stay put).

        A second-order mesh is smoothed at its corners and elevated again.
        """
        from ._smooth import smooth_mesh

        if self.order == 2:
            again = smooth_mesh(self.with_order(1), **options)
            return again.elevated(serendipity=self.centre_nodes is None)
        return smooth_mesh(self, **options)

    def elevated(self, *, serendipity: bool = True, **options) -> QuadMesh:
        """The second-order mesh: 8-node quads, or 9-node with ``serendipity=False``.

        Boundary mid-side nodes lie on the true curves (``curve_midpoints``),
        others at the middle of their edge; see :func:`cadquad._order2.elevate`
        (``min_jacobian_ratio=`` is its option).
        """
        from ._order2 import elevate

        return elevate(self, serendipity=serendipity, **options)

    def with_order(self, order: int, *, serendipity: bool = True, **options) -> QuadMesh:
        """This mesh at ``order`` 1 (the corner nodes only) or 2 (:meth:`elevated`)."""
        from ._order2 import elevate, linear

        if order == 1:
            return linear(self)
        if order == 2:
            return elevate(self, serendipity=serendipity, **options)
        raise ValueError(f"order must be 1 or 2, got {order!r}")

    # -- analysis and output ------------------------------------------------
    def quality(self, **options):
        """The quality report of :func:`cadquad.quality`."""
        from ._quality import quality

        return quality(self, **options)

    def write(self, path, **options) -> None:
        """Write the mesh; the format follows the extension (see :func:`cadquad.write`)."""
        from ._export import write

        write(self, path, **options)

    def to_meshio(self, **options):
        """A :class:`meshio.Mesh` with quads and ``face_id`` cell data."""
        from ._export import to_meshio

        return to_meshio(self, **options)

    def to_trimesh(self):
        """A :class:`trimesh.Trimesh`, two triangles per quad."""
        from ._export import to_trimesh

        return to_trimesh(self)

    def to_skfem(self):
        """A scikit-fem ``MeshQuad`` of a planar (2-D) mesh."""
        from ._export import to_skfem

        return to_skfem(self)

    def plot(self, **options):
        """Draw the mesh with :func:`cadquad.plot`."""
        from ._plot import plot

        return plot(self, **options)
