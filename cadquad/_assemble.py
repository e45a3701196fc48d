"""Numbering and the one :class:`QuadMesh` builder of every input (issue 14).

Both paths end here: the CAD path (``cadquad._brep``: the CAD edges' nodes,
numbered once for all faces, then each face's interior nodes) and the planar
path (``cadquad._api``: each polygon's boundary and interior nodes in turn).
A :class:`MeshBuilder` hands out global node ids block by block
(:meth:`~MeshBuilder.add_nodes`), collects quads with their face id
(:meth:`~MeshBuilder.add_quads`) and the per-face records
(``builder.faces[fid] = FaceMesh(...)``), and :meth:`~MeshBuilder.build`
concatenates them, in the order they came, into one frozen ``QuadMesh``;
with ``compact=True`` it first drops the nodes no quad uses (those of faces
that failed after their edges were placed, and of edges the CAD repair
re-placed) and renumbers every record that holds node ids.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from ._quadmesh import FaceMesh, QuadMesh

__all__ = ["MeshBuilder"]


class MeshBuilder:
    """Global node numbering and the assembly of one QuadMesh.

    Examples
    --------
    >>> import numpy as np
    >>> b = MeshBuilder()
    >>> ids = b.add_nodes(np.array([[0.0, 0.0], [1, 0], [1, 1], [0, 1]]), boundary=True)
    >>> b.add_quads(ids[[0, 1, 2, 3]][None, :], face_id=0)
    >>> m = b.build(node_sizes=lambda p: np.ones(len(p)))
    >>> m.points.shape, m.quads.tolist(), m.boundary.all()
    ((4, 3), [[0, 1, 2, 3]], np.True_)
    """

    def __init__(self):
        self._points: list[np.ndarray] = []
        self._boundary: list[np.ndarray] = []
        self._sizes: list[np.ndarray] = []
        self._quads: list[np.ndarray] = []
        self._fids: list[np.ndarray] = []
        self.count = 0  # node ids handed out so far
        self.faces: dict[int, FaceMesh] = {}

    def add_nodes(self, points, *, boundary=False, sizes=None) -> np.ndarray:
        """Number ``points`` (the next ``len(points)`` ids) and return their ids.

        ``boundary`` is one flag for the block or one per point; ``sizes``, if
        given (for every block or none), their element sizes.
        """
        points = np.asarray(points)
        n = len(points)
        self._points.append(points)
        self._boundary.append(np.broadcast_to(np.asarray(boundary, dtype=bool), (n,)))
        if sizes is not None:
            self._sizes.append(np.asarray(sizes, dtype=np.float64))
        ids = np.arange(self.count, self.count + n, dtype=np.int64)
        self.count += n
        return ids

    def add_quads(self, quads, face_id: int):
        """Quads in global node ids, all on face ``face_id``."""
        quads = np.asarray(quads, dtype=np.int64)
        self._quads.append(quads)
        self._fids.append(np.full(len(quads), face_id, dtype=np.int64))

    @property
    def points(self) -> np.ndarray:
        """Every node numbered so far, in id order."""
        return np.concatenate(self._points) if self._points else np.zeros((0, 3))

    @property
    def quads(self) -> np.ndarray:
        """Every quad added so far, in global node ids."""
        return np.concatenate(self._quads) if self._quads else np.zeros((0, 4), dtype=np.int64)

    def build(
        self,
        *,
        node_sizes: Callable[[np.ndarray], np.ndarray] | None = None,
        edge_nodes: Mapping[int, np.ndarray] | None = None,
        vertex_nodes: Mapping[int, int] | None = None,
        compact: bool = False,
        **fields,
    ) -> QuadMesh:
        """The QuadMesh of what was added.

        ``node_sizes(points)`` gives the sizes of the final nodes (after
        compaction) when the blocks came without sizes. ``fields`` are the
        other :class:`QuadMesh` fields (``skipped_faces``, ``failed_faces``,
        ``curve_midpoints``, ``surface_midpoints``).
        """
        points = self.points
        quads = self.quads
        boundary = np.concatenate(self._boundary)
        sizes = np.concatenate(self._sizes) if self._sizes else None
        faces = dict(self.faces)
        edge_nodes = dict(edge_nodes or {})
        vertex_nodes = dict(vertex_nodes or {})
        if compact:
            used = np.zeros(len(points), dtype=bool)
            used[quads.ravel()] = True
            new = np.cumsum(used) - 1
            faces = {fid: dataclasses.replace(fm, nodes=new[fm.nodes]) for fid, fm in faces.items()}
            edge_nodes = {e: new[ids] for e, ids in edge_nodes.items() if used[ids].all()}
            vertex_nodes = {v: int(new[k]) for v, k in vertex_nodes.items() if used[k]}
            points, quads, boundary = points[used], new[quads], boundary[used]
            sizes = None if sizes is None else sizes[used]
        if sizes is None:
            sizes = node_sizes(points)
        return QuadMesh(
            points=points,
            quads=quads,
            face_ids=np.concatenate(self._fids),
            node_sizes=sizes,
            boundary=boundary,
            faces=faces,
            edge_nodes=edge_nodes,
            vertex_nodes=vertex_nodes,
            **fields,
        )
