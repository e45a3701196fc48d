"""The CAD edges' nodes, without a kernel: sampling, counts with global parity, placement,
and the size caps of the repair (issue 14; part of the pipeline of :mod:`cadquad._brep`).

Each CAD edge is sampled once by arc length against the size field in model
space (eq. 23 of the paper: ``h`` linear between samples), through the
curve sampler of the adapter (``model.curve(eid)``, see the protocol in
:mod:`cadquad._brep`); its nodes are placed by size (eq. 25, 26,
``cadquad._boundary``) for the segment counts that
:class:`Discretization` made even on every face (``cadquad._parity``).
The size is capped around CAD edges far shorter than it (issue 17) and,
in the repair rounds, around the trouble spots of faces that failed; every
edge a cap reaches is re-sampled and re-placed for every face on it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._boundary import inverse_size_integral, place_by_size, segment_counts
from ._errors import CADError, GeometryError
from ._parity import fix_global_parity
from ._proximity import proximity_caps
from ._sizes import SizeFunction
from ._topology import faces_using, incidence, open_wire

__all__ = ["BrepEdge", "Discretization", "PlaneMap", "model_sizes", "sample_edge", "user_size"]

_SAMPLE_FIRST = 33  # first, size-blind sampling of a curve
_SAMPLE_PER_H = 4.0  # then samples at most h / 4 apart, as cadquad._boundary.sample_polyline
_SAMPLE_MAX = 20_000

#: a CAD edge shorter than this times the size caps the size around it at its length
#: (faces with an edge under 0.1 h failed 20x as often as those above 0.2 h; capping
#: up to 0.25 h also graded faces that never failed, at up to 2.5x the time)
SHORT = 0.1
#: ... but never below this fraction of the size: a tiny CAD edge (a modelling
#: artefact far below h) is one segment beside segments of h / 32, not a cascade
SHORT_FLOOR = 1.0 / 32.0
#: a planar face whose area is below this times h^2 is a sliver (reported)
SLIVER = 1e-3
#: toggle cost added to the edges a repair round did not touch (keeps parity local)
_FIXED_COST = 1e3
#: trouble spots kept per face and round (each is a cap every size query evaluates)
_MOST_SPOTS = 64
#: a face under its bound after meshing tries two more segments on its edges this near
#: its worst corner (in sizes), at most this many of them (each try meshes the faces on it;
#: a face's fourth nearest edge lifted it on kicad_Hammond_1551USB1 face 200 and
#: as_nist_ctc_01 face 134, its fifth or sixth never on the unseen parts profiled, where
#: those tries cost Hammond 2.1 s of CPU at h = diagonal / 60 and 2.4 s at / 30)
_MEND_NEAR = 2.0
_MEND_MOST = 4
#: ... on a curved face of at most this many quads (the small faces its boundary holds:
#: as_0049_control_arm's 8-quad B-splines, occt_bm2_lever's 60-quad cylinder; the tea
#: cup's 59-99-quad B-splines tried their edges in vain, 3.3 s of CPU -> 5.9 s)
_MEND_CURVED = 64


@dataclass
class BrepEdge:
    """A CAD edge as the pipeline sees it: what the adapter read, then what the driver wrote.

    The adapter sets ``eid``, ``shape`` (its own edge object, which the core never
    looks into), the vertex ids at the first and last parameter and the parameter
    range; the driver writes the samples (:func:`sample_edge`) and the nodes
    (:func:`place_edge`).
    """

    eid: int
    shape: object  # the kernel's edge (OCP: a TopoDS_Edge, FORWARD)
    v_first: int  # vertex ids at the first / last parameter
    v_last: int
    u_first: float
    u_last: float
    length: float = 0.0
    s: np.ndarray | None = None  # arc-length samples
    u: np.ndarray | None = None  # their curve parameters
    h: np.ndarray | None = None  # sizes there
    nstar: float = 0.0
    n: int = 0
    params: np.ndarray | None = None  # final node parameters (n + 1)
    points: np.ndarray | None = None  # final node points (n + 1, 3)
    nodes: np.ndarray | None = None  # global node ids (n + 1)
    samples: np.ndarray | None = None  # model-space points at s (K, 3)

    @property
    def closed(self) -> bool:
        return self.v_first == self.v_last


# --------------------------------------------------------------------------------------
# sizes in model space
# --------------------------------------------------------------------------------------
class PlaneMap:
    """Plane coordinates -> model space; picklable so faces can go to worker processes."""

    def __init__(self, origin, x_axis, y_axis):
        self.origin = np.asarray(origin, dtype=np.float64)
        self.x_axis = np.asarray(x_axis, dtype=np.float64)
        self.y_axis = np.asarray(y_axis, dtype=np.float64)

    def __call__(self, uv):
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return self.origin + uv[:, :1] * self.x_axis + uv[:, 1:2] * self.y_axis


class _Gather:
    """A to_model map that returns given model points (lets SizeFunction validate 3-D calls)."""

    def __init__(self, points):
        self.points = points

    def __call__(self, _uv):
        return self.points


def model_sizes(sf: SizeFunction, points: np.ndarray) -> np.ndarray:
    """Sizes at model-space points ``(K, 3)``, validated like every other size call."""
    if sf.constant is not None:
        return np.full(len(points), sf.constant)
    if len(points) == 0:
        return np.zeros(0)
    return SizeFunction(sf.size, to_model=_Gather(points))(np.zeros((len(points), 2)))


def user_size(size):
    """The user-level size spec (what a worker process rebuilds its SizeFunction from)."""
    return size.size if isinstance(size, SizeFunction) else size


# --------------------------------------------------------------------------------------
# topology and edges
# --------------------------------------------------------------------------------------
def wires_of(faces) -> dict[int, list]:
    return {f: face.wires for f, face in faces.items()}


def check_wires(model, face):
    """Raise GeometryError for an open wire (consecutive edges not sharing a vertex)."""
    ends = {e: (model.edge(e).v_first, model.edge(e).v_last) for w in face.wires for e, _ in w}
    why = open_wire(face.wires, ends)
    if why is not None:
        raise GeometryError(f"face {face.fid}: {why}")


def sample_edge(model, edge, sf: SizeFunction):
    """Arc-length samples of the true curve and the size there (eq. 23: h linear between).

    Returns the curve sampler the nodes are placed with (:func:`place_edge`).
    """
    curve = model.curve(edge.eid)
    edge.length = float(curve.length)
    if edge.length <= 0:
        raise GeometryError(f"edge {edge.eid} has zero length")

    def at(count):
        s, u, pts = curve.samples(count)
        return s, u, pts, model_sizes(sf, pts)

    if sf.constant is not None:
        # the size is known without looking: sample once, as densely as it needs
        want = int(min(_SAMPLE_MAX, math.ceil(_SAMPLE_PER_H * edge.length / sf.constant) + 1))
        s, u, pts, h = at(max(want, _SAMPLE_FIRST))
    else:
        s, u, pts, h = at(_SAMPLE_FIRST)
        want = int(min(_SAMPLE_MAX, math.ceil(_SAMPLE_PER_H * edge.length / h.min()) + 1))
        if want > _SAMPLE_FIRST:
            s, u, pts, h = at(want)
    edge.s, edge.u, edge.h, edge.samples = s, u, h, pts
    edge.nstar = float(inverse_size_integral(s, h)[-1])
    return curve


def place_edge(model, edge, curve, s_nodes=None):
    """The nodes of ``edge`` for its count ``edge.n`` (eq. 25, 26), the ends on its vertices;
    or at the arc lengths ``s_nodes``, if given."""
    if s_nodes is None:
        s_nodes = place_by_size(edge.s, edge.h, edge.n)
    params, pts = curve.at_lengths(edge, s_nodes)
    # the end nodes are the vertices, shared with every other edge that meets there
    pts[0] = model.vertex_point(edge.v_first)
    pts[-1] = model.vertex_point(edge.v_last)
    edge.params, edge.points = params, pts


def thin_spots(pts: np.ndarray, vals: np.ndarray, most: int = _MOST_SPOTS):
    """One point per cell of half its cap (trouble spots come by the thousand).

    The cells grow until at most ``most`` points are left: the cap then
    keeps its value at the kept points, and about ``rate * cell`` more
    between them, which the next round corrects where it matters.
    """
    cell = 0.5
    while True:
        key = np.column_stack(
            [np.floor(pts / (cell * vals[:, None])), np.floor(2 * np.log2(vals))[:, None]]
        )
        _, first = np.unique(key, axis=0, return_index=True)
        if len(first) <= most:
            first = np.sort(first)
            return pts[first], vals[first]
        cell *= 1.5


class Discretization:
    """The CAD edges' nodes, placed once for all faces and re-placed by the repair.

    Why one object: a face cannot change its boundary on its own (its edges
    are shared), so every size reduction goes through the model-space size
    field here, and every edge it reaches is re-sampled, re-counted (with the
    global parity restricted, as far as possible, to the re-sampled edges) and
    re-placed for every face that uses it. Old interior node ids of a
    re-placed edge are left unused (``orphans``) and compacted away at the end.
    """

    def __init__(self, model, eids, curves, mins, sf: SizeFunction, user_size):
        self.model, self.eids, self.curves, self.mins = model, list(eids), curves, mins
        self.sf, self.user_size = sf, user_size
        self.col = {e: k for k, e in enumerate(self.eids)}
        edges = [model.edges[e] for e in self.eids]
        self.h_max = (
            sf.constant if sf.constant is not None else 2.0 * max(float(e.h.max()) for e in edges)
        )
        self.lo = np.array([e.samples.min(0) for e in edges]).reshape(-1, 3)
        self.hi = np.array([e.samples.max(0) for e in edges]).reshape(-1, 3)
        self.cap_pts, self.cap_vals = np.zeros((0, 3)), np.zeros(0)
        self.field = None  # the ModelCaps once there is a cap
        self.vids = sorted({v for e in edges for v in (e.v_first, e.v_last)})
        self.vertex_nodes = {v: k for k, v in enumerate(self.vids)}
        self.points = [np.array([model.vertex_point(v) for v in self.vids]).reshape(-1, 3)]
        self.next_id = len(self.vids)
        self.n = None
        self.orphans = 0
        self.repaired: set[int] = set()
        self.strips = None  # the tied edges of strips narrower than h (match_strips)
        self._array = None

    # -- the size field --------------------------------------------------------
    def add_caps(self, pts, vals) -> list[int]:
        """Cap the size at ``pts``; re-sample and return the edges it reached."""
        from ._modelcaps import ModelCaps

        pts, vals = thin_spots(np.asarray(pts).reshape(-1, 3), np.asarray(vals), most=10**9)
        new = ModelCaps(self.user_size, pts, vals, self.h_max)
        self.cap_pts = np.concatenate([self.cap_pts, pts])
        self.cap_vals = np.concatenate([self.cap_vals, vals])
        self.field = ModelCaps(self.user_size, self.cap_pts, self.cap_vals, self.h_max)
        self.sf = SizeFunction(self.field)
        reached = []
        for k, eid in enumerate(self.eids):
            if not len(new.near(self.lo[k], self.hi[k]).caps):
                continue
            edge = self.model.edges[eid]
            if (model_sizes(self.sf, edge.samples) < edge.h * (1 - 1e-9)).any():
                self.curves[eid] = sample_edge(self.model, edge, self.sf)
                self.lo[k], self.hi[k] = edge.samples.min(0), edge.samples.max(0)
                reached.append(eid)
        return reached

    def face_size(self, face, loops):
        """The size a face is meshed with: the user's, or the caps that reach it."""
        if self.field is None:
            return self.user_size
        if face.smap is not None:
            # the caps that reach the face's own box (it bulges out of its edges' box)
            near = self.field.near(*face.box())
            return near if len(near.caps) else self.user_size
        pts = self.point_array()[np.concatenate([ids for ids, *_ in loops])]
        near = self.field.on_plane(face.origin, face.x_axis, face.y_axis, pts.min(0), pts.max(0))
        return self.user_size if near is None else near

    #: the sliver faces (area below ``SLIVER h^2``), found by :meth:`cap_short_edges`
    slivers: frozenset = frozenset()

    def cap_short_edges(self):
        """Cap the size around CAD edges far shorter than it, and report slivers.

        A CAD edge of length ``L`` much below ``h`` gets one segment, and its
        faces a segment ``L`` beside segments ``h``: splitting lines from there
        make needle elements, which is where most planar faces failed. The
        size is capped at ``max(L, h / 32)`` at its points and graded away at
        the thin-feature rate, so the edges around it (on every face that
        shares them) are graded down towards it. A sliver face (area below
        ``1e-3 h^2``) is meshed with what its edges give it (no cap from its
        width, which would grade its neighbours down to nothing) and reported.
        """
        pts, vals = [], []
        for eid in self.eids:
            edge = self.model.edges[eid]
            h = float(edge.h.min())
            if edge.length < SHORT * h:
                take = edge.samples[[0, len(edge.samples) // 2, -1]]
                pts.append(take)
                vals.append(np.full(3, max(edge.length, SHORT_FLOOR * h)))
        slivers = []
        self.slivers = set()
        for fid, face in self.model.faces.items():
            h = min(float(self.model.edges[e].h.min()) for w in face.wires for e, _ in w)
            if abs(face.area) < SLIVER * h * h and face.is_valid():
                self.slivers.add(fid)
                slivers.append(f"face {fid} (area {face.area:.3g}, {face.area / h**2:.2g} h^2)")
        if slivers:
            warnings.warn(
                "sliver face(s) far below the element size, meshed with the fewest quads "
                "their edges allow: " + ", ".join(slivers),
                stacklevel=4,
            )
        if pts:
            self.add_caps(np.concatenate(pts), np.concatenate(vals))

    def cap_gaps(self, faces):
        """Cap the size where a planar face's loops come closer than it (``cadquad._proximity``)."""
        caps = [
            proximity_caps(*zip(*[self._wire_samples(w) for w in face.wires]))
            for face in faces
            if face.smap is None and len(face.wires) > 1
        ]
        if caps and sum(len(v) for _, v in caps):
            self.add_caps(
                np.concatenate([p for p, _ in caps]), np.concatenate([v for _, v in caps])
            )

    def _wire_samples(self, wire) -> tuple[np.ndarray, np.ndarray]:
        """The arc-length samples of a wire's edges (model space) and the sizes there."""
        edges = [self.model.edges[e] for e, _ in wire]
        return np.concatenate([e.samples for e in edges]), np.concatenate([e.h for e in edges])

    # -- counts and nodes ------------------------------------------------------
    def _uses(self):
        return incidence(wires_of(self.model.faces), self.col)

    def counts(self, free=None) -> np.ndarray:
        """Segment counts with even faces; after a repair only ``free`` edges change if they can.

        Edges tied by :meth:`match_strips` are one unknown: one count for all of them; an
        edge facing a chain, and a band's edge, count the sum of their unknowns.
        """
        from ._parity import face_totals, toggle_costs, toggle_edges

        nstar = np.array([self.model.edges[e].nstar for e in self.eids])
        minimum = np.array([self.mins[e] for e in self.eids])
        n_faces, use_face, use_edge = self._uses()
        if self.strips is None:
            if free is None:
                n = segment_counts(nstar, minimum)
                return fix_global_parity(use_face, use_edge, n, nstar, minimum, n_faces=n_faces)
            group, costs = np.arange(len(self.eids)), toggle_costs
            n_star, low, offset = nstar, minimum, np.zeros(len(nstar), dtype=np.int64)
        else:  # one unknown per tied set (or band span), toggled at the cost of its edges
            use_face, use_edge, fixed = self.strips.uses(n_faces, use_face, use_edge)
            n_star, low = self.strips.tied(nstar, minimum)

            def costs(n, _nstar, _minimum):
                return self.strips.toggle_costs(n, nstar, minimum)

        loose = np.ones(len(n_star), dtype=bool)
        n = segment_counts(n_star, low)
        if free is not None:
            loose[:] = False
            cols = [self.col[e] for e in free]
            if self.strips is None:
                loose[group[cols]] = True
                n[group] = self.n - offset
            else:
                loose[self.strips.unknowns_of(cols)] = True
                n = self.strips.previous(self.n)
            n[loose] = segment_counts(n_star[loose], low[loose])
        odd = face_totals(n_faces, use_face, use_edge, n) % 2 == 1
        if self.strips is not None:
            odd ^= fixed % 2 == 1
        if odd.any():
            cost, step = costs(n, n_star, low)
            cost = cost + np.where(loose, 0.0, _FIXED_COST)
            toggles = toggle_edges(n_faces, use_face, use_edge, odd, cost)
            n = n + np.where(toggles, step, 0)
        return n[group] + offset if self.strips is None else self.strips.edge_counts(n)

    def match_strips(self, faces):
        """Tie the counts of edge pairs across strips narrower than the size and place the
        second of each pair at its partner's projections; an edge facing a chain of edges
        at the chain's, and bands of straight edges split on both sides at their spans'
        nodes (:mod:`cadquad._strips`). Returns the pairs, chains and bands."""
        from ._strips import Strips, graded_pairs, strip_bands, strip_chains, strip_pairs

        faces = list(faces)
        pairs = strip_pairs(self.model, faces)
        chains = strip_chains(self.model, faces, pairs)
        taken = {e for p in pairs for e in p} | {e for a, c, _ in chains for e in (a, *c)}
        bands = strip_bands(self.model, faces, taken)
        if pairs or chains or bands:
            self.strips = Strips(pairs, self.eids, self.model.edges, chains, bands)
            self.strips.graded = graded_pairs(self.model, pairs)
        return pairs, chains, bands

    def place(self, n, eids, on_error=None):
        """Nodes of ``eids`` for the counts ``n``; ``on_error(eid, exc)``, if given, takes
        an edge the kernel could not place nodes on (``errors="skip"``), instead of raising.
        The first placement ends with :meth:`split_kites`."""
        first = self.n is None
        self.n = np.asarray(n, dtype=np.int64)
        if self.strips is not None:
            eids = self.strips.ordered(eids)
        for eid in eids:
            edge = self.model.edges[eid]
            if edge.nodes is not None:
                self.orphans += len(edge.nodes) - 2
            edge.n = int(self.n[self.col[eid]])
            try:
                place_edge(self.model, edge, self.curves[eid], self._matched(edge))
            except CADError as exc:
                if on_error is None:
                    raise
                on_error(eid, exc)
                edge.nodes = None
                continue
            inner = np.arange(self.next_id, self.next_id + edge.n - 1)
            self.next_id += edge.n - 1
            edge.nodes = np.concatenate(
                [[self.vertex_nodes[edge.v_first]], inner, [self.vertex_nodes[edge.v_last]]]
            ).astype(np.int64)
            self.points.append(edge.points[1:-1])
        self._array = None
        if first:
            self.split_kites(on_error)

    def split_kites(self, on_error=None) -> list[int]:
        """Two more segments on the edge that lets two quads split a corner one quad cannot hold.

        A wire of four nodes is one quad (or its pillow), whose corner at a node
        of angle ``θ`` has the scaled Jacobian ``sin θ``; past 90° the worst pass
        cannot split it (it moves no boundary node), so a corner with ``sin θ``
        under the face's bound ``min(0.6, 0.9 sin θ_min)``
        (:func:`cadquad._worst.face_bound`: past ``180° - asin 0.6 = 143.1°``) is out
        of reach with these nodes: the half cones of as_nist_ctc_01, a 154° sector
        whose arc has two segments, SJ 0.434. Two quads split the corner if the
        loop has six nodes, the corner's node and the one opposite it on both;
        each edge of the wire is tried with two more segments (which keeps every
        face's parity), judged by the worst corner of those two quads, and the
        best is kept if it beats the one quad (the cone's arc: 0.624). Edges tied
        across strips are left alone. Returns the edges re-placed.
        """
        from ._geom2d import corner_jacobians
        from ._mapped import interior_angles
        from ._worst import face_bound

        edges = self.model.edges
        tied = self._tied()
        more: set[int] = set()
        for face in self.model.faces.values():
            wire = [e for e, _ in face.wires[0]] if len(face.wires) == 1 else []
            if not wire or any(edges[e].nodes is None for e in wire):
                continue
            if sum(edges[e].n for e in wire) != 4:
                continue
            uv = self._loop_uv(face)[1]
            theta = interior_angles(uv)
            k = int(np.argmax(theta))
            if np.sin(theta[k]) >= face_bound([uv]) - 1e-9:
                continue
            best, pick = float(np.sin(theta[k])), None
            for e in sorted(set(wire) - tied - more):
                try:
                    uv6 = self._loop_uv(face, e, edges[e].n + 2)[1]
                except CADError:  # the kernel could not place them: not a candidate
                    continue
                if len(uv6) != 6:  # a seam, used twice
                    continue
                j = int(np.argmax(interior_angles(uv6)))  # the corner, or what is left of it
                quads = (j + np.array([[0, 1, 2, 3], [0, 3, 4, 5]])) % 6
                sj = float(corner_jacobians(uv6, quads).min())
                if sj > best + 1e-9:
                    best, pick = sj, e
            if pick is not None:
                more.add(pick)
        if not more:
            return []
        self._more(more, 2, on_error)
        self._hold(more)
        return sorted(more)

    def mend_counts(self, worst, remesh, keep) -> list[int]:
        """Two more segments on an edge of a face its worst pass left under issue 16's
        bound, where that lifts it (after the face is meshed: the boundary's fault).

        A small face's quads are held by its boundary nodes: one segment on a
        10-long side beside a 5-deep notch (as_ANC101 face 41, 0.585), two on a
        letter's 180° turn whose inner side has one (as_nist_ctc_01 face 134, 0.547);
        no motion of the free nodes mends them. The same holds on curved faces
        (occt_bug27693_cornetta's 8-quad B-spline faces, a 55° corner in two quads),
        and there a quad can also be at the bound in the layout and under it on the
        surface: a curved face is judged on its surface (``_brepface.surface_worst``).
        ``worst(fid)`` is a meshed face's ``(worst SJ, bound, worst corner, quads)``,
        the corner in the plane's frame on a planar face and in model space on a
        curved one (tried only up to :data:`_MEND_CURVED` quads), or None;
        ``remesh(fids)`` meshes those faces again with the nodes as they are now and
        returns ``{fid: worst SJ}`` (judged the same way), or None if one failed;
        ``keep()`` puts the last meshes in place of the faces' own. The edges of a
        face under its bound
        nearest its worst corner (within :data:`_MEND_NEAR` sizes, at most
        :data:`_MEND_MOST`, untied by the strips) are tried in turn with two more
        segments (every face's parity kept), the face alone first; the first that
        lifts it to its bound and lowers no other face on the edge under both that
        face's bound and its own worst is kept. (Holding out for a change that lowers
        no face at all cost as_nist_ctc_01 1.3 s of CPU, three more tries and a
        remesh, for the same change in the end.) A face on the edge that it would
        lower under that, a strip of four edges (a groove's wall), is tried with two
        more segments on its far side too. Returns the edges changed.
        """
        edges = self.model.edges
        tied = self._tied()
        wires = wires_of(self.model.faces)
        changed, stale = [], set()
        for fid, face in sorted(self.model.faces.items()):
            got = worst(fid)
            if got is None or got[0] >= got[1] - 1e-9:
                continue
            _, bound, at, quads = got
            if face.smap is not None and quads > _MEND_CURVED:
                continue
            wire = sorted({e for w in face.wires for e, _ in w} - tied)
            near = []
            for e in wire:
                users = faces_using(wires, [e])
                if any(worst(f) is None for f in users) or edges[e].nodes is None:
                    continue
                d = _distance(face, edges[e].points, at)
                if d <= _MEND_NEAR * float(edges[e].h.min()):
                    near.append((d, e))
            done = False
            for _, e in sorted(near)[:_MEND_MOST]:  # the face alone first
                alone, _ = self._try((e,), lambda fid=fid: (remesh([fid]), False))
                stale.add(fid)
                if alone is None or alone[fid] < bound - 1e-9:
                    continue
                todo = [(e,)]
                while todo and not done:
                    es = todo.pop()
                    users = faces_using(wires, es)
                    before = {f: worst(f) for f in users}
                    if any(b is None for b in before.values()):
                        continue

                    def judge(fid=fid, users=users, before=before, bound=bound):
                        after = remesh(users)
                        if after is None or after[fid] < bound - 1e-9:
                            return None, False
                        low = [
                            f for f in users if f != fid and after[f] < min(*before[f][:2]) - 1e-9
                        ]
                        if not low:
                            keep()
                        return low, not low

                    low, done = self._try(es, judge)
                    stale |= set(users)
                    if low and len(es) == 1:  # a strip beyond the edge: its other side too
                        across = [self._across(f, e) for f in low]
                        if None not in across and not set(across) & tied:
                            todo.append((e, *across))
                if done:
                    break
            if done:
                stale -= set(users)
                self._hold(es)
                changed += es
        if stale and remesh(sorted(stale)) is not None:
            keep()  # the meshes they keep, each meshed last (a recording sees those)
        return changed

    def _tied(self) -> set[int]:
        """The edges whose counts or nodes the strips set (left alone by the kite rules)."""
        if self.strips is None:
            return set()
        st = self.strips
        tied = {*st.order, *st.chains, *st.band_of, *st.corner}
        return tied | {e for c in st.chains.values() for e in c}

    def _across(self, fid, eid):
        """The edge of face ``fid`` opposite ``eid``, if it is a strip (one wire, four edges)."""
        wire = self.model.faces[fid].wires
        if len(wire) != 1 or len(wire[0]) != 4:
            return None
        ids = [e for e, _ in wire[0]]
        if len(set(ids)) != 4 or eid not in ids:
            return None
        return ids[(ids.index(eid) + 2) % 4]

    def _more(self, eids, k, on_error=None):
        """Edges ``eids`` placed with ``k`` more segments each (their own parity unknowns)."""
        n = self.n.copy()
        for eid in eids:
            col = self.col[eid]
            n[col] += k
            if self.strips is not None and self.strips.last is not None:
                self.strips.last[self.strips.group[col]] += k
        self.place(n, sorted(eids), on_error)

    def _hold(self, eids):
        """Edges ``eids`` keep at least their present counts in later repair rounds."""
        for e in eids:
            self.mins[e] = max(self.mins[e], int(self.n[self.col[e]]))

    def _try(self, eids, then):
        """``then()`` with edges ``eids`` placed with two more segments each; a pair
        ``(result, keep)``: kept so if ``keep``, else the edges are put back."""
        state = self._state(eids)
        self._more(eids, 2)
        out, ok = None, False
        try:
            out, ok = then()
        finally:
            if not ok:
                self._restore(state)
        return out, ok

    def _state(self, eids):
        edges = self.model.edges
        last = None if self.strips is None or self.strips.last is None else self.strips.last.copy()
        ends = [(e, edges[e].n, edges[e].nodes, edges[e].params, edges[e].points) for e in eids]
        return self.n.copy(), last, ends

    def _restore(self, state):
        """Edges put back as they were, their node ids too (so the loops of the faces on
        them stay valid; the nodes placed since are orphans)."""
        self.n, last, ends = state
        for e, *was in ends:
            edge = self.model.edges[e]
            edge.n, edge.nodes, edge.params, edge.points = was
        if last is not None:
            self.strips.last[:] = last

    def _loop_uv(self, face, eid=None, count=None):
        """The node ids and face-frame ``(x, y)`` (counter-clockwise) of a one-wire face;
        with ``eid`` given, as if that edge had ``count`` segments (ids past the nodes')."""
        from ._brepface import face_loops, orient_loops

        points = self.point_array()
        edge = None if eid is None else self.model.edges[eid]
        saved = None if edge is None else (edge.n, edge.nodes, edge.params, edge.points)
        try:
            if edge is not None:
                edge.n = count
                place_edge(self.model, edge, self.curves[eid])
                start = len(points)
                edge.nodes = np.concatenate(
                    [saved[1][:1], np.arange(start, start + count - 1), saved[1][-1:]]
                ).astype(np.int64)
                points = np.concatenate([points, edge.points[1:-1]])
            ids, _, _, uv = orient_loops(self.model, face, face_loops(self.model, face), points)[0]
        finally:
            if edge is not None:
                edge.n, edge.nodes, edge.params, edge.points = saved
        return np.asarray(ids), np.asarray(uv, dtype=np.float64)

    def _matched(self, edge):
        """Arc lengths of ``edge``'s nodes across a strip from its partner's, or None."""
        if self.strips is None:
            return None
        from ._strips import (
            CHAIN_GAP,
            chain_lengths,
            chain_points,
            cornered_lengths,
            projected_lengths,
        )

        if edge.eid in self.strips.band_of:
            return self.strips.band_lengths(edge)
        chain = self.strips.chains.get(edge.eid)
        if chain is not None:
            if any(self.model.edges[b].nodes is None for b in chain):
                return None
            pts = chain_points(self.model.edges, chain, edge)
            skip = self.strips.skip[edge.eid]
            return chain_lengths(pts, edge, CHAIN_GAP[0] * float(edge.h.min()), skip)
        if edge.eid in self.strips.corner:
            return cornered_lengths(edge, self.model.edges[self.strips.corner[edge.eid]])
        if edge.eid not in self.strips.parent:
            return None

        partner = self.model.edges[self.strips.parent[edge.eid]]
        if partner.nodes is None:
            return None
        return projected_lengths(partner.points, edge, edge.eid in self.strips.graded)

    def point_array(self) -> np.ndarray:
        if self._array is None:
            self._array = np.concatenate(self.points)
        return self._array

    # -- the repair --------------------------------------------------------------
    def repair(self, spots) -> set[int]:
        """Halve the size around ``spots`` (model space); the edges whose nodes changed."""
        spots = [thin_spots(p, 0.5 * model_sizes(self.sf, p)) for p in spots]
        pts = np.concatenate([p for p, _ in spots])
        reached = self.add_caps(pts, np.concatenate([v for _, v in spots]))
        if not reached:
            return set()
        old = self.n
        n = self.counts(reached)
        changed = set(reached) | {e for e in self.eids if n[self.col[e]] != old[self.col[e]]}
        if self.strips is not None:  # an edge placed from a changed one is placed again
            changed |= self.strips.followers(changed)
        self.place(n, sorted(changed))
        self.repaired |= set(faces_using(wires_of(self.model.faces), changed))
        return changed


def _distance(face, points, at) -> float:
    """Distance from model ``points`` to a face's worst corner ``at``: in the plane's
    frame on a planar face, in model space on a curved one (judged on its surface)."""
    if face.smap is not None:
        return float(np.linalg.norm(points - at, axis=1).min())
    p = points - face.origin
    return float(np.hypot(p @ face.x_axis - at[0], p @ face.y_axis - at[1]).min())
