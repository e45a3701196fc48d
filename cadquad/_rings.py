"""Structured rings of quads around smooth convex holes (beyond the paper).

Stress concentrates at holes, and an FE user wants the elements there regular:
a near-uniform ring of quads whose first layer follows the hole, with no
irregular node next to the peak. The splitter (§3) meshes the whole face
from its boundary and puts 3-5 pairs wherever its lines end, one of them
often in the first layer (the graded Kirsch plate of issue 16 had one 0.01
from the peak).

So before splitting, each hole whose boundary is smooth and convex gets
layers offset from it, each with the hole's node count ``K``:

* node ``m`` of layer ``j + 1`` lies on the bisector of layer ``j``'s two
  edges at ``m`` (radial on a circle), at distance ``t_m / cos(φ_m / 2)``
  (``φ_m`` the turning angle there, so the layer stays parallel);
* the thickness ``t_m = h_m² / s_m`` follows the size field: ``s_m`` is
  the tangential spacing the layer's ``K`` nodes have at mid-layer, ``h_m``
  the size asked there, so every quad has the area ``h²`` the field asks
  for and the ring has the field's element count (``sqrt(s h)`` made the
  Kirsch plate's mesh 15 % denser than gmsh's, 2,216 quads against 1,920;
  ``t`` from the size at the layer's inner side 9 %); ``t`` is averaged
  with its neighbours along the layer, so a size that varies around the
  hole does not kink the layer;
* the layers end at the first one whose tangential edges would leave
  ``[h / growth, growth h]`` of the size asked at their midpoints (the size
  has grown faster or slower than the ring's spacing by the layer growth),
  whose quads would have a corner with scaled Jacobian under
  ``_MIN_RING_SJ``, or which would come closer than ``_CLEARANCE`` of its
  thickness to another loop (the outer loop, another hole or its rings;
  holes are grown one layer at a time in turn, so two close holes share the
  space). Also ending a ring where its quads' depth over width leaves
  ``[1 / growth, growth]`` was tried: it shortened the rings in the steeper
  fields, and on the Kirsch table lost the ring at h0 = 0.002, rate 0.1
  (+2.08 % back to +2.48 %) and 0.05 of worst SJ at h0 = 0.004 and 0.003.

A ring is kept only if it has ``_MIN_LAYERS`` layers and the size has grown
by ``growth`` across it. Rings are for sizes that grade outward: with a
uniform size they stop after a layer or two and made the benchmarks' plate
with two holes worse (worst SJ 0.784 -> 0.712, irregular 0.9 -> 1.4 %). A
single layer is a boundary layer, not a ring; it only moves the splitter's
coarsening one row out, and on the coarse plate of ``test_calculix`` (26
nodes on the hole, rate 0.4) it took the CPS8R Kt error from -1.6 to -5.4 %.

The rest of the face, bounded by the outer loop and the last layer of each
ring, is meshed by the usual pipeline; its boundary nodes are the ring's, so
the two meshes conform. The node count of every loop is unchanged, and with
it the parity of §2.3. ``FaceOptions.rings`` turns it off.
"""

from __future__ import annotations

import numpy as np
import shapely

from ._errors import MeshingError
from ._geom2d import corner_jacobians

__all__ = ["RingLayers", "grow_rings", "mesh_with_rings", "MAX_TURN", "GROWTH"]

#: a hole is smooth if no boundary node turns by more than this (radians): a
#: circle of 9 or more segments, not a polygon's corner
MAX_TURN = float(np.deg2rad(40.0))
#: tangential edges of a layer stay within [h / GROWTH, GROWTH h]; sqrt 2 is the
#: "edges in range" of the benchmarks, 1.3 leaves margin for the smoothing
GROWTH = 1.3
#: a layer keeps this distance, in its own thickness, from every other loop
_CLEARANCE = 2.0
#: every corner of a ring quad has a scaled Jacobian at least this
_MIN_RING_SJ = 0.7
#: a ring of fewer layers is not kept
_MIN_LAYERS = 2
#: most layers around one hole
_MAX_LAYERS = 64
#: fixed-point rounds for the thickness, and neighbour averages of it
_T_ROUNDS, _T_SMOOTH = 3, 2


class RingLayers:
    """The layers grown around the holes of one face.

    Attributes
    ----------
    layers : dict of int -> list of (K, 2) arrays
        Per hole loop index ``k >= 1``: layers 1, 2, ... (layer 0, the hole
        itself, is not repeated); only holes that keep a ring (``_MIN_LAYERS``
        layers or more).
    """

    def __init__(self, layers):
        self.layers = layers

    def inner_loops(self, loops):
        """The loops of the rest of the face: each ringed hole replaced by its last layer."""
        return [self.layers[k][-1] if k in self.layers else X for k, X in enumerate(loops)]

    def assemble(self, loops, P_in, Q_in, h_in, size):
        """Points, quads and sizes of the whole face from the rest's mesh.

        ``P_in[:nb]`` are the nodes of :meth:`inner_loops`. The result keeps
        the contract of ``mesh_face_loops``: its first ``nb`` points are the
        given loops' nodes, in order; then the ring layers' nodes; then the
        rest's inner nodes. (Smoothing the last layers with the rest's nodes
        near them, where the splitter coarsens, was tried: at h0 = 0.002,
        rate 0.1 it took the worst corner there from 0.603 to 0.588.)
        """
        sizes = [len(X) for X in loops]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        nb = int(starts[-1])
        pts = [np.concatenate(loops)]
        quads = []
        # global index of the inner face's boundary node at each position
        bmap = np.arange(nb)
        nxt = nb
        for k, layers in self.layers.items():
            K = sizes[k]
            prev = starts[k] + np.arange(K)
            for X in layers:
                ids = nxt + np.arange(K)
                nxt += K
                pts.append(X)
                # layer j to j + 1 is to the left of the clockwise hole: CCW quads
                quads.append(np.column_stack([prev, np.roll(prev, -1), np.roll(ids, -1), ids]))
                prev = ids
            bmap[starts[k] : starts[k + 1]] = prev
        n_in = len(P_in) - nb
        remap = np.concatenate([bmap, nxt + np.arange(n_in)])
        pts.append(P_in[nb:])
        quads.append(remap[Q_in])
        P = np.vstack(pts)
        Q = np.vstack(quads).astype(np.int64)
        if size.constant is not None:
            h = np.full(len(P), size.constant)
        else:
            h = np.empty(len(P))
            h[remap] = h_in
            ring = np.ones(len(P), dtype=bool)
            ring[remap] = False
            h[ring] = size(P[ring])
        return P, Q, h


def _turns(X):
    """Signed turning angle at each node of a closed loop (positive: left)."""
    a = X - np.roll(X, 1, axis=0)
    b = np.roll(X, -1, axis=0) - X
    return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(1))


def smooth_convex(X) -> bool:
    """Whether a clockwise hole loop is convex with every turn under ``MAX_TURN``."""
    t = _turns(X)
    # clockwise: a convex hole turns right (negative) at every node
    return len(X) >= 4 and bool((t < 1e-9).all() and (-t < MAX_TURN).all())


def _next_layer(X, size):
    """The layer offset from ``X`` (clockwise, domain to the left) by the size field.

    Returns the new layer and the thickness ``t`` at each node.
    """
    e_next = np.roll(X, -1, axis=0) - X
    e_prev = X - np.roll(X, 1, axis=0)
    left = lambda e: np.column_stack([-e[:, 1], e[:, 0]]) / np.hypot(*e.T)[:, None]  # noqa: E731
    n = left(e_next) + left(e_prev)
    n /= np.hypot(*n.T)[:, None]
    # the offset along the bisector that moves both edges by t
    stretch = 1.0 / np.cos(0.5 * _turns(X))
    t = 0.5 * (np.hypot(*e_next.T) + np.hypot(*e_prev.T))
    for _ in range(_T_ROUNDS):
        mid = X + (0.5 * t * stretch)[:, None] * n
        e = np.roll(mid, -1, axis=0) - mid
        s = 0.5 * (np.hypot(*e.T) + np.hypot(*np.roll(e, 1, axis=0).T))
        t = size(mid) ** 2 / s
        for _ in range(_T_SMOOTH):
            t = 0.25 * (np.roll(t, 1) + 2 * t + np.roll(t, -1))
    return X + (t * stretch)[:, None] * n, t


def _layer_fits(X, Y, t, size, others, boxes) -> bool:
    """Whether layer ``Y`` grown from ``X`` keeps its edges, quads and clearance."""
    e = np.roll(Y, -1, axis=0) - Y
    length = np.hypot(*e.T)
    h = size(Y + 0.5 * e)
    if (length > GROWTH * h).any() or (length < h / GROWTH).any():
        return False
    K = len(X)
    P = np.vstack([X, Y])
    a, b = np.arange(K), K + np.arange(K)
    Q = np.column_stack([a, np.roll(a, -1), np.roll(b, -1), b])
    if corner_jacobians(P, Q).min() < _MIN_RING_SJ:
        return False
    ring = shapely.LinearRing(Y)
    if not ring.is_simple:
        return False
    gap = _CLEARANCE * float(t.max())
    lo, hi = Y.min(0) - gap, Y.max(0) + gap
    # only loops whose box comes within the gap can be closer than it
    near = np.flatnonzero((boxes[:, :2] <= hi).all(1) & (boxes[:, 2:] >= lo).all(1))
    return all(shapely.distance(ring, shapely.LinearRing(others[j])) >= gap for j in near)


def grow_rings(loops, size) -> RingLayers | None:
    """Layers around every smooth convex hole of ``loops`` (see the module docstring).

    ``loops[0]`` is the outer loop (counter-clockwise), ``loops[1:]`` the
    holes (clockwise). Returns ``None`` if no hole keeps a ring.
    """
    holes = [k for k in range(1, len(loops)) if smooth_convex(loops[k])]
    while holes:
        layers = _grow(loops, size, holes)
        kept = [
            k
            for k in holes
            if len(layers[k]) >= _MIN_LAYERS and _graded(loops[k], layers[k][-1], size)
        ]
        if kept == holes:
            return RingLayers({k: layers[k] for k in kept})
        holes = kept  # grown again: the dropped rings no longer take their space
    return None


def _graded(X, Y, size) -> bool:
    """Whether the size has grown by ``GROWTH`` from hole ``X`` to the last layer ``Y``.

    A ring is for a size that grades outward: with a uniform size it ends
    after a layer or two (its spacing grows with the radius, the size does
    not), and then only moves the splitter's transition outward. On the
    plate with two holes of the benchmarks (uniform h) such rings cost
    worst SJ 0.784 -> 0.712 and irregular 0.9 -> 1.4 %.
    """
    return float(size(Y).mean()) >= GROWTH * float(size(X).mean())


def _grow(loops, size, holes):
    """Layers of the ``holes``, one layer of each in turn (until each one stops)."""
    outer = shapely.Polygon(loops[0])
    front = list(loops)
    boxes = np.array([np.concatenate([X.min(0), X.max(0)]) for X in front])
    layers = {k: [] for k in holes}
    growing = list(holes)
    while growing:
        for k in list(growing):
            Y, t = _next_layer(front[k], size)
            inside = outer.contains(shapely.Polygon(Y))
            own = np.arange(len(front)) != k
            others = [X for j, X in enumerate(front) if j != k]
            if not inside or not _layer_fits(front[k], Y, t, size, others, boxes[own]):
                growing.remove(k)
                continue
            layers[k].append(Y)
            front[k] = Y
            boxes[k] = np.concatenate([Y.min(0), Y.max(0)])
            if len(layers[k]) == _MAX_LAYERS:
                growing.remove(k)
    return layers


def mesh_with_rings(loops, size, mesh_rest):
    """Mesh a face with rings around its smooth convex holes, or ``None``.

    ``mesh_rest(loops)`` meshes the rest of the face (the pipeline without
    rings) and returns ``(points, quads, sizes)``. ``None`` when no hole gets
    a layer, or when the rest cannot be meshed: the caller then meshes the
    face without rings, so a ring never makes a face fail.
    """
    rings = grow_rings(loops, size)
    if rings is None:
        return None
    try:
        inner = mesh_rest(rings.inner_loops(loops))
    except MeshingError:
        return None
    return rings.assemble(loops, *inner, size)
