"""The B-rep pipeline, without a kernel: every face of a CAD shape to one QuadMesh (issue 14).

A kernel adapter (``cadquad.adapters.ocp`` for OpenCascade) reads the shape
and hands over a *model* that implements the small protocol below; this
module does the rest:

1. topology: each face's wires (checked closed, ``cadquad._topology``);
2. edges: each CAD edge sampled once by arc length against the size field in
   model space (eq. 23 of the paper: ``h`` linear between samples), the
   fewest segments per edge, the size capped around CAD edges far shorter
   than it (:meth:`Discretization.cap_short_edges`);
3. parity: segment counts made even on every face (``cadquad._parity``), the
   nodes placed by size along each edge (eq. 25, 26; ``cadquad._boundary``);
4. faces: loops in the face's plane frame, or a curved face's flattening
   (``cadquad._surface``) through its pcurves, meshed by
   :func:`cadquad._face.mesh_face_loops` (serially or on an executor); a
   curved face's nodes put on its surface and checked in its tangent planes;
   faces that are located copies of one kernel face get the representative's
   mesh moved onto them (congruent meshes when the size is constant);
5. repair rounds: a face that fails caps the size around its trouble spots;
   the edges that reaches are re-placed for every face on them, and the faces
   whose loops changed are meshed again (:class:`Discretization`);
6. numbering and assembly: ``cadquad._assemble.MeshBuilder``, the one
   QuadMesh builder, shared with the planar path.

The protocol
------------
What a kernel adapter provides, so that a second kernel touches only its
adapter. Ids are ints (1-based in the OCP adapter); arrays are float64.

``model``
    ``faces``: dict face id -> face, the faces to mesh (the driver removes
    those that fail); ``skipped`` and ``failed``: dict face id -> reason
    (faces not meshed: a surface kind without a flattening; the kernel
    failed reading it); ``source``: the file read, or None;
    ``edges``: dict edge id -> edge, filled by ``edge(eid)``, which reads
    one edge (raising :class:`GeometryError` for an edge without end
    vertices); ``vertex_point(vid) -> (3,)``;
    ``read_wires(face)``: sets ``face.wires``, per wire its edge uses
    ``(edge id, forward?)`` in walking order, degenerated edges left out;
    ``curve(eid)``: the edge's curve sampler (below), new at each call;
    ``instances(fids) -> {member: representative}``: faces among ``fids``
    that are located copies of one kernel face, and
    ``relative_transform(rep, member) -> (3, 4)`` the matrix taking the
    representative's points onto the member's (return ``{}`` when the kernel
    has no instancing);
    ``second_order(fids, edge_params) -> (surface_midpoints, curve_midpoints)``:
    the callables of ``QuadMesh`` for curved faces ``fids`` and the edges
    (``edge id -> node parameters``).
``face``
    ``fid``, ``area``, ``wires`` (set by ``read_wires``); ``smap``: None for
    a planar face, or its :class:`cadquad._surface.SurfaceMap`; a planar
    face's frame ``origin``, ``x_axis``, ``y_axis``, ``normal`` (model
    point = origin + x * x_axis + y * y_axis, normal outward); ``flip``: a
    curved face whose flat plane's counter-clockwise is clockwise about its
    outward normal. Evaluators: ``surface_points(uv) -> (K, 3)`` and
    ``surface_normals(uv) -> (K, 3)`` (outward) at surface parameters;
    ``pcurve_uv(wire, counts, params) -> (K, 2)``, the surface ``(u, v)`` of a
    loop's nodes on the curves of the face (``counts[k]`` nodes of the wire's
    ``k``-th edge use, its last one left out; a seam's two uses lie on its two
    pcurves); ``box() -> (lo, hi)`` model-space bounds; ``is_valid()``, the
    kernel's check of the face (a face whose own wires cross cannot be
    repaired by a smaller size); ``estimate_points() -> (K, 3)``, points
    spread over the face for the element-count estimate.
``edge``
    a mutable record: the adapter sets ``eid``, ``v_first``, ``v_last``
    (vertex ids at its first and last parameter), ``u_first``, ``u_last``;
    the driver writes ``length``, the samples ``s``, ``u``, ``h``,
    ``samples``, ``nstar`` and the nodes ``n``, ``params``, ``points``,
    ``nodes``. ``closed``: ``v_first == v_last``.
``curve`` (from ``model.curve(eid)``)
    ``length``; ``samples(count) -> (s, u, points)``: ``count`` samples
    equally spaced in arc length (``s`` from 0 to ``length``; the first and
    last ``u`` the range ends); ``at_lengths(edge, s) -> (params, points)``:
    the nodes at arc lengths ``s``, after the last sampling.
Kernel failures are raised as :class:`CADError` naming the face or edge.
"""

from __future__ import annotations

import logging
import math
import re
import warnings
from concurrent.futures import Executor, ProcessPoolExecutor

import numpy as np

from ._assemble import MeshBuilder
from ._boundary import inverse_size_integral, place_by_size, segment_counts
from ._errors import CADError, CadquadError, GeometryError, MeshingError, TooManyElementsError
from ._face import FaceOptions
from ._parity import fix_global_parity
from ._quadmesh import FaceMesh, QuadMesh
from ._sizes import SizeFunction
from ._surface import flat_size
from ._topology import boundary_loops, faces_using, incidence, minimum_segments, open_wire

__all__ = ["mesh_brep", "estimate_elements", "Discretization", "PlaneMap"]

log = logging.getLogger("cadquad.adapters.ocp")

_SAMPLE_FIRST = 33  # first, size-blind sampling of a curve
_SAMPLE_PER_H = 4.0  # then samples at most h / 4 apart, as cadquad._boundary.sample_polyline
_SAMPLE_MAX = 20_000

#: rounds of local repair (size halved around the trouble) before a face is reported
REPAIR_ROUNDS = 5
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


def to_model(face, xy) -> np.ndarray:
    """Model-space points of a face's plane (or flat) coordinates ``(K, 2)``."""
    if face.smap is None:
        return PlaneMap(face.origin, face.x_axis, face.y_axis)(xy)
    return face.surface_points(face.smap.uv(xy))


# --------------------------------------------------------------------------------------
# topology and edges
# --------------------------------------------------------------------------------------
def _wires_of(faces) -> dict[int, list]:
    return {f: face.wires for f, face in faces.items()}


def _check_wires(model, face):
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


def place_edge(model, edge, curve):
    """The nodes of ``edge`` for its count ``edge.n`` (eq. 25, 26), the ends on its vertices."""
    s_nodes = place_by_size(edge.s, edge.h, edge.n)
    params, pts = curve.at_lengths(edge, s_nodes)
    # the end nodes are the vertices, shared with every other edge that meets there
    pts[0] = model.vertex_point(edge.v_first)
    pts[-1] = model.vertex_point(edge.v_last)
    edge.params, edge.points = params, pts


def _thin_spots(pts: np.ndarray, vals: np.ndarray, most: int = _MOST_SPOTS):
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
        self._array = None

    # -- the size field --------------------------------------------------------
    def add_caps(self, pts, vals) -> list[int]:
        """Cap the size at ``pts``; re-sample and return the edges it reached."""
        from ._modelcaps import ModelCaps

        pts, vals = _thin_spots(np.asarray(pts).reshape(-1, 3), np.asarray(vals), most=10**9)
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
        for fid, face in self.model.faces.items():
            h = min(float(self.model.edges[e].h.min()) for w in face.wires for e, _ in w)
            if abs(face.area) < SLIVER * h * h and face.is_valid():
                slivers.append(f"face {fid} (area {face.area:.3g}, {face.area / h**2:.2g} h^2)")
        if slivers:
            warnings.warn(
                "sliver face(s) far below the element size, meshed with the fewest quads "
                "their edges allow: " + ", ".join(slivers),
                stacklevel=4,
            )
        if pts:
            self.add_caps(np.concatenate(pts), np.concatenate(vals))

    # -- counts and nodes ------------------------------------------------------
    def _uses(self):
        return incidence(_wires_of(self.model.faces), self.col)

    def counts(self, free=None) -> np.ndarray:
        """Segment counts with even faces; after a repair only ``free`` edges change if they can."""
        from ._parity import face_totals, toggle_costs, toggle_edges

        nstar = np.array([self.model.edges[e].nstar for e in self.eids])
        minimum = np.array([self.mins[e] for e in self.eids])
        n_faces, use_face, use_edge = self._uses()
        if free is None:
            n = segment_counts(nstar, minimum)
            return fix_global_parity(use_face, use_edge, n, nstar, minimum, n_faces=n_faces)
        loose = np.zeros(len(self.eids), dtype=bool)
        loose[[self.col[e] for e in free]] = True
        n = self.n.copy()
        n[loose] = segment_counts(nstar[loose], minimum[loose])
        odd = face_totals(n_faces, use_face, use_edge, n) % 2 == 1
        if odd.any():
            cost, step = toggle_costs(n, nstar, minimum)
            cost = cost + np.where(loose, 0.0, _FIXED_COST)
            toggles = toggle_edges(n_faces, use_face, use_edge, odd, cost)
            n = n + np.where(toggles, step, 0)
        return n

    def place(self, n, eids, on_error=None):
        """Nodes of ``eids`` for the counts ``n``; ``on_error(eid, exc)``, if given, takes
        an edge the kernel could not place nodes on (``errors="skip"``), instead of raising."""
        self.n = np.asarray(n, dtype=np.int64)
        for eid in eids:
            edge = self.model.edges[eid]
            if edge.nodes is not None:
                self.orphans += len(edge.nodes) - 2
            edge.n = int(self.n[self.col[eid]])
            try:
                place_edge(self.model, edge, self.curves[eid])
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

    def point_array(self) -> np.ndarray:
        if self._array is None:
            self._array = np.concatenate(self.points)
        return self._array

    # -- the repair --------------------------------------------------------------
    def repair(self, spots) -> set[int]:
        """Halve the size around ``spots`` (model space); the edges whose nodes changed."""
        spots = [_thin_spots(p, 0.5 * model_sizes(self.sf, p)) for p in spots]
        pts = np.concatenate([p for p, _ in spots])
        reached = self.add_caps(pts, np.concatenate([v for _, v in spots]))
        if not reached:
            return set()
        old = self.n
        n = self.counts(reached)
        changed = set(reached) | {e for e in self.eids if n[self.col[e]] != old[self.col[e]]}
        self.place(n, sorted(changed))
        self.repaired |= set(faces_using(_wires_of(self.model.faces), changed))
        return changed


# --------------------------------------------------------------------------------------
# faces: loops, checks, trouble spots
# --------------------------------------------------------------------------------------
def face_loops(model, face):
    """Per wire: [global node ids, edge id per node, curve parameter per node]
    (:func:`cadquad._topology.boundary_loops` on the edges' nodes)."""
    eids = {e for w in face.wires for e, _ in w}
    return boundary_loops(
        face.wires,
        {e: model.edges[e].nodes for e in eids},
        {e: model.edges[e].params for e in eids},
    )


def _signed_area(uv):
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def orient_loops(model, face, loops, points):
    """Map loops to the face frame (a curved face: to its flat plane, through each
    node's pcurve); outer loop (largest area) first and CCW, holes CW."""
    frame_uv = []
    for w, (ids, _eids, params) in enumerate(loops):
        if face.smap is not None:
            counts = [len(model.edges[e].nodes) - 1 for e, _ in face.wires[w]]
            frame_uv.append(face.smap.flat(face.pcurve_uv(w, counts, params)))
            continue
        d = points[ids] - face.origin
        uv = np.column_stack([d @ face.x_axis, d @ face.y_axis])
        frame_uv.append(uv)
    areas = [_signed_area(uv) for uv in frame_uv]
    outer = int(np.argmax(np.abs(areas)))
    order = [outer] + [k for k in range(len(loops)) if k != outer]
    out = []
    for rank, k in enumerate(order):
        ids, eids, params = loops[k]
        uv = frame_uv[k]
        want_ccw = rank == 0
        if (areas[k] > 0) != want_ccw:
            log.debug("face %d: loop %d walked against the face orientation", face.fid, k + 1)
            # reverse, keeping the first node first
            rev = np.concatenate([[0], np.arange(len(ids) - 1, 0, -1)])
            ids, eids, params, uv = ids[rev], eids[rev], params[rev], uv[rev]
        out.append((ids, eids, params, uv))
    return out


def _validate_loops(face, loops_uv):
    import shapely

    polys = [shapely.Polygon(uv) for uv in loops_uv]
    outer = shapely.Polygon(loops_uv[0], holes=loops_uv[1:])
    if all(p.is_valid for p in polys) and outer.is_valid and outer.area > 0:
        return
    why = shapely.is_valid_reason(outer)
    for k, p in enumerate(polys):
        if not p.is_valid:
            why = f"wire {k + 1}: {shapely.is_valid_reason(p)}"
            break
    raise GeometryError(
        f"face {face.fid}: the boundary is self-intersecting or its holes overlap ({why}); "
        "if the CAD face is valid, a smaller size along its edges may help"
    )


def _crossings(loops_uv) -> np.ndarray:
    """Where discretized loops cross or touch themselves or each other, (K, 2)."""
    import shapely

    rings = [shapely.LineString(np.vstack([uv, uv[:1]])) for uv in loops_uv]
    found = []
    # noding the rings adds a vertex at every crossing that is no input node
    nodes = shapely.get_coordinates(shapely.union_all(rings))
    known = {tuple(p) for p in np.concatenate(loops_uv).tolist()}
    found += [p for p in nodes.tolist() if tuple(p) not in known]
    # touching at a node: GEOS names the place
    polys = [shapely.Polygon(uv) for uv in loops_uv]
    polys.append(shapely.Polygon(loops_uv[0], holes=loops_uv[1:]))
    for p in polys:
        m = re.search(r"\[([-+0-9.eE]+) ([-+0-9.eE]+)", shapely.is_valid_reason(p))
        if m:
            found.append([float(m.group(1)), float(m.group(2))])
    return np.array(found, dtype=np.float64).reshape(-1, 2)


def _trouble(model, face, exc, points) -> np.ndarray | None:
    """Model-space points to refine around after ``exc`` on ``face`` (K, 3), or None.

    None: refining cannot help (a CAD face whose own wire crosses itself).
    """
    where = getattr(exc, "where", None)
    if where is not None and len(where):
        return to_model(face, np.asarray(where, dtype=np.float64)[:, :2])
    ids = np.concatenate([model.edges[e].nodes for w in face.wires for e, _ in w])
    if "self-intersecting" in str(exc):
        if not face.is_valid():
            return None  # the CAD face itself crosses itself: no size can help
        spots = _crossings(
            [uv for *_, uv in orient_loops(model, face, face_loops(model, face), points)]
        )
        if len(spots):
            return to_model(face, spots)
    return points[ids]  # nothing more precise: the whole boundary of the face


def face_error(fid, exc) -> CadquadError:
    """``exc`` as a CadquadError whose message starts with the face."""
    cls = type(exc) if isinstance(exc, CadquadError) else GeometryError
    msg = str(exc)
    if not msg.startswith(f"face {fid}"):
        msg = f"face {fid}: {msg}"
    try:
        return cls(msg)
    except Exception:  # pragma: no cover - an error class with another signature
        return GeometryError(msg)


# --------------------------------------------------------------------------------------
# meshing a face, putting it on its surface, moving it onto a copy
# --------------------------------------------------------------------------------------
def _mesh_face_job(job):
    """Mesh one face (runs in a worker process when an executor is given)."""
    from ._face import mesh_face_loops

    fid, loops_uv, size, to_model, options = job
    try:
        # a curved face's size (a FlatSize) maps its flat plane to the model itself
        sf = SizeFunction(size, to_model=to_model)
        result = mesh_face_loops(loops_uv, sf, options=options)
        pts, quads = result[0], result[1]
        return fid, np.asarray(pts, dtype=np.float64), np.asarray(quads, dtype=np.int64), None
    except CadquadError as exc:
        return fid, None, None, exc


def _on_surface(face, loops, points, fid, pts2d, quads, exc):
    """A curved face's flat mesh put on its surface, checked there.

    The interior nodes go to the surface point of their ``(u, v)``; the
    quads turn to face the outward normal. Each corner's scaled Jacobian is
    measured in the tangent plane at the quad's centre (the surface normal
    there, facing out of the face): the flat mesh is valid, but a flattening
    that distorts, or a quad spanning a large turn of the surface, could
    fold it on the part. A fold is returned as a MeshingError at the bad
    quads, so that the repair refines there like for any other failure.

    Returns ``(fid, pts2d, quads, exc)`` and ``(interior points, quads, normals)``.
    """
    nb = sum(len(ids) for ids, *_ in loops)
    smap = face.smap
    inner = face.surface_points(smap.uv(pts2d[nb:]))
    if face.flip:
        quads = np.ascontiguousarray(quads[:, ::-1])
    centre = pts2d[quads].mean(axis=1)
    normals = face.surface_normals(smap.uv(centre))
    b_pts = points[np.concatenate([ids for ids, *_ in loops])]
    P = np.vstack([b_pts, inner])
    Q = P[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    l1, l2 = np.linalg.norm(e1, axis=2), np.linalg.norm(e2, axis=2)
    cr = np.einsum("mkj,mj->mk", np.cross(e1, e2), normals)
    tiny = 1e-12 * (1.0 + float(np.abs(P).max()))
    with np.errstate(divide="ignore", invalid="ignore"):
        sj = cr / (l1 * l2)
    bad = ~((sj > 0) & (l1 > tiny) & (l2 > tiny)).all(axis=1)
    if bad.any():
        err = MeshingError(
            f"face {face.fid}: {int(bad.sum())} quad(s) fold over on the {smap.kind} surface "
            f"(laid out as {smap.layout}, distortion {smap.distortion:.3g})",
            where=centre[bad],
        )
        return (fid, None, None, err), None
    return (fid, pts2d, quads, None), (inner, quads, normals)


def _match(a: np.ndarray, b: np.ndarray, tol: float):
    """Index into ``b`` of each row of ``a`` (equal within ``tol``), or None."""
    if len(a) != len(b):
        return None
    where = {tuple(k): i for i, k in enumerate(np.round(b / tol).astype(np.int64).tolist())}
    perm = [where.get(tuple(k), -1) for k in np.round(a / tol).astype(np.int64).tolist()]
    perm = np.array(perm, dtype=np.int64)
    if (perm < 0).any() or len(np.unique(perm)) != len(perm):
        return None
    return perm


def _tol(points: np.ndarray) -> float:
    return 1e-9 * (1.0 + float(np.abs(points).max())) if len(points) else 1e-9


def _transfer(model, rep_fid, fid, prepared, rep_pts2d, rep_quads, points):
    """The representative's mesh moved onto a congruent member face, or None."""
    rep, mem = model.faces[rep_fid], model.faces[fid]
    m = model.relative_transform(rep_fid, fid)
    rot, shift = m[:, :3], m[:, 3]
    rep_ids = np.concatenate([ids for ids, *_ in prepared[rep_fid]])
    mem_ids = np.concatenate([ids for ids, *_ in prepared[fid]])
    perm = _match(points[rep_ids] @ rot.T + shift, points[mem_ids], _tol(points))
    if perm is None:
        return None
    nb = len(rep_ids)
    inner = PlaneMap(rep.origin, rep.x_axis, rep.y_axis)(rep_pts2d[nb:]) @ rot.T + shift
    d = inner - mem.origin
    inner_uv = np.column_stack([d @ mem.x_axis, d @ mem.y_axis])
    local = np.concatenate([perm, nb + np.arange(len(inner))])
    quads = local[rep_quads]
    if float(np.dot(rot @ rep.normal, mem.normal)) < 0:
        quads = quads[:, ::-1]  # the copy faces the other way (a REVERSED instance)
    uv = np.vstack([np.concatenate([uv for *_, uv in prepared[fid]]), inner_uv])
    return uv, np.ascontiguousarray(quads)


def compiled_options(fopt: FaceOptions | None) -> FaceOptions:
    """``fopt`` with the compiled kernels unless the caller chose (same quads, faster)."""
    from dataclasses import replace

    fopt = fopt or FaceOptions()
    return fopt if fopt.compiled is not None else replace(fopt, compiled=True)


# --------------------------------------------------------------------------------------
# the element-count guard
# --------------------------------------------------------------------------------------
def estimate_elements(model, sf: SizeFunction, errors: str = "raise") -> float:
    """Estimated number of quads: integral of dA / h^2 over the faces.

    With ``errors="skip"`` a face the kernel cannot sample is counted at the size at its
    frame's origin (the estimate is a guard; meshing that face reports its own failure).
    """
    if sf.constant is not None:
        return sum(f.area for f in model.faces.values()) / sf.constant**2
    total = 0.0
    for face in model.faces.values():
        try:
            pts = face.estimate_points()
        except CADError:
            if errors == "raise":
                raise
            pts = face.origin[None, :]
        h = model_sizes(sf, pts)
        total += face.area * float(np.mean(1.0 / h**2))
    return total


# --------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------
def mesh_brep(
    model,
    sf: SizeFunction,
    options: FaceOptions | None = None,
    *,
    errors: str = "raise",
    executor: Executor | None = None,
    workers: int | None = None,
    max_elements: int | None = 2_000_000,
    progress=None,
) -> QuadMesh:
    """Conforming all-quad mesh of the faces of ``model`` (see the module docstring).

    ``model`` is a kernel adapter's reading of the shape, its faces classified
    (the protocol above); ``sf`` the size function in model space; ``options``
    the face options, passed whole to every face. The other arguments are
    those of :func:`cadquad.adapters.ocp.mesh_shape`.
    """
    fopt = options
    if max_elements is not None:
        est = estimate_elements(model, sf, errors)
        if est > max_elements:
            raise TooManyElementsError(
                f"about {est:.3g} quads estimated on {len(model.faces)} planar face(s), "
                f"more than max_elements = {max_elements}; use a larger size or raise max_elements"
            )

    failed: dict[int, str] = dict(model.failed)

    def fail(fid, exc):
        err = face_error(fid, exc)
        if errors == "raise":
            raise err from exc
        failed[fid] = str(err)
        model.faces.pop(fid, None)

    # 1. topology of every face (walks the wires, checks that they close)
    for fid, face in list(model.faces.items()):
        try:
            model.read_wires(face)
            if not face.wires:
                raise GeometryError(f"face {fid} has no boundary wire")
            _check_wires(model, face)
        except CadquadError as exc:
            fail(fid, exc)
    if not model.faces:
        raise CADError(f"no face could be meshed: {failed}")

    # 2. every edge of a meshed face, once, against the size field in model space
    eids = sorted({e for f in model.faces.values() for w in f.wires for e, _ in w})
    curves = {}
    for eid in eids:
        try:
            curves[eid] = sample_edge(model, model.edges[eid], sf)
        except (GeometryError, CADError) as exc:
            for fid in faces_using(_wires_of(model.faces), [eid]):
                fail(fid, exc)
    if not model.faces:
        raise CADError(f"no face could be meshed: {failed}")
    eids = sorted({e for f in model.faces.values() for w in f.wires for e, _ in w})
    mins = minimum_segments(
        [f.wires for f in model.faces.values()],
        {e: model.edges[e].closed for e in eids},
        {e: model.edges[e].length for e in eids},
    )

    # 3-4. counts, global parity and nodes; the size is first capped around CAD
    # edges far shorter than it (issue 17) and around the vertices of sliver faces
    disc = Discretization(model, eids, curves, mins, sf, user_size(sf))
    disc.cap_short_edges()

    def edge_failed(eid, exc):
        for fid in faces_using(_wires_of(model.faces), [eid]):
            fail(fid, exc)

    disc.place(disc.counts(), eids, on_error=edge_failed if errors == "skip" else None)
    if not model.faces:
        raise CADError(f"no face could be meshed: {failed}")

    # repair rounds mesh with the compiled kernels (bit-identical to the numpy
    # reference, which small faces use to spare a process loading numba): a face
    # that fails is slow to fail, and it is met again every round
    repair_opt = compiled_options(fopt)
    in_repair = False

    def job(fid):
        face = model.faces[fid]
        loops_uv = [uv for *_, uv in prepared[fid]]
        fsize = disc.face_size(face, prepared[fid])
        opt = repair_opt if in_repair else fopt
        if face.smap is not None:
            return (fid, loops_uv, flat_size(fsize, face.smap), None, opt)
        return (fid, loops_uv, fsize, PlaneMap(face.origin, face.x_axis, face.y_axis), opt)

    done = 0
    total = 0

    def tick(k=1):
        nonlocal done
        done += k
        if progress is not None:
            progress(done, total)

    def ticked(results, count):
        for r in results:
            if count:
                tick()
            yield r

    def run(fids, count=True):
        jobs = [job(fid) for fid in fids]
        if not jobs:
            return []
        if workers is not None and workers > 1:
            # faces in chunks (a few per worker): most faces of a real part cost a
            # millisecond, far less than shipping one job to a process
            chunk = max(1, len(jobs) // (4 * workers))
            with ProcessPoolExecutor(max_workers=workers) as pool:
                return list(ticked(pool.map(_mesh_face_job, jobs, chunksize=chunk), count))
        if executor is not None:
            return list(ticked(executor.map(_mesh_face_job, jobs), count))
        return list(ticked((_mesh_face_job(j) for j in jobs), count))

    # 5. per face: loops in the plane frame, then the face mesher. A face that fails
    # (invalid quads, or a discretized boundary that crosses itself) caps the size
    # around its trouble spots; the edges the cap reaches are re-placed for every
    # face that uses them and only the faces whose loops changed are meshed again.
    prepared, results, pending = {}, {}, {}
    lifted = {}  # curved faces: (interior points, quads, normals) on the surface
    ever_failed: set[int] = set()
    todo = sorted(model.faces)
    for rnd in range(REPAIR_ROUNDS + 1):
        points = disc.point_array()
        for fid in todo:
            face = model.faces[fid]
            prepared.pop(fid, None)
            results.pop(fid, None)
            pending.pop(fid, None)
            try:
                loops = orient_loops(model, face, face_loops(model, face), points)
                _validate_loops(face, [uv for *_, uv in loops])
            except CadquadError as exc:
                pending[fid] = (exc, _trouble(model, face, exc, points))
                continue
            prepared[fid] = loops
        meshable = [f for f in todo if f in prepared]
        if rnd == 0:
            # Faces that are located copies of one kernel face (the top and bottom of
            # an extrusion, patterned features) get congruent meshes when the size is
            # constant: the kernel keeps one triangulation per kernel face, so
            # attach() is then exact.
            planar = [f for f in sorted(prepared) if model.faces[f].smap is None]
            inst = model.instances(planar) if sf.constant is not None else {}
            total = len(prepared)
            tick(0)
            results.update({r[0]: r for r in run([f for f in meshable if f not in inst])})
            retry = []
            for fid, rep_fid in inst.items():
                _, rep_pts, rep_quads, rep_exc = results[rep_fid]
                moved = None
                if rep_exc is None:
                    moved = _transfer(model, rep_fid, fid, prepared, rep_pts, rep_quads, points)
                if moved is None:
                    retry.append(fid)
                else:
                    results[fid] = (fid, *moved, None)
                    tick()
            results.update({r[0]: r for r in run(retry)})
        else:  # a repair round: progress counts each face once, as it was first meshed
            results.update({r[0]: r for r in run(meshable, count=False)})
        for fid in meshable:
            if results[fid][3] is None and model.faces[fid].smap is not None:
                results[fid], lifted[fid] = _on_surface(
                    model.faces[fid], prepared[fid], points, *results[fid]
                )
            exc = results[fid][3]
            if exc is not None:
                pending[fid] = (exc, _trouble(model, model.faces[fid], exc, points))
                del results[fid]
        ever_failed |= set(pending)
        if not pending or rnd == REPAIR_ROUNDS:
            break
        in_repair = True
        log.info(
            "round %d: repairing face(s) %s locally: %s",
            rnd + 1,
            sorted(pending),
            "; ".join(
                f"{e} ({0 if w is None else len(w)} trouble points)" for e, w in pending.values()
            )[:600],
        )
        repairable = [f for f, (_, spots) in pending.items() if spots is not None]
        if not repairable:
            break
        changed = disc.repair([pending[f][1] for f in repairable])
        todo = sorted(set(faces_using(_wires_of(model.faces), changed)) | set(repairable))
    mended = sorted(f for f in ever_failed if f in results)
    if mended:
        log.warning(
            "face(s) %s meshed after %d round(s) of local size reduction (faces re-meshed "
            "because a shared edge changed: %s)",
            mended,
            rnd,
            sorted(f for f in disc.repaired if f in results and f not in ever_failed),
        )
    for fid, (exc, spots) in sorted(pending.items()):
        prepared.pop(fid, None)
        if spots is not None and rnd:
            exc = type(exc)(f"{exc} (after {rnd} round(s) of local size reduction)")
        fail(fid, exc)
    return _assembled(model, disc, prepared, lifted, results, sf, failed)


def _assembled(model, disc, prepared, lifted, results, sf, failed) -> QuadMesh:
    """6. Numbering and assembly, in face id order (serial and parallel runs agree bit
    for bit): the edges' nodes first, as the discretization numbered them, then each
    face's interior nodes."""
    build = MeshBuilder()
    build.add_nodes(disc.point_array(), boundary=True)
    for fid in sorted(results):
        _, pts2d, quads, _ = results[fid]
        face = model.faces[fid]
        loops = prepared[fid]
        b_ids = np.concatenate([ids for ids, *_ in loops])
        nb = len(b_ids)
        n_in = len(pts2d) - nb
        uv = np.vstack([np.concatenate([uv for *_, uv in loops]), pts2d[nb:]])
        curved = {}
        if face.smap is None:
            inner = PlaneMap(face.origin, face.x_axis, face.y_axis)(pts2d[nb:])
        else:
            inner, quads, normals = lifted[fid]
            uv = face.smap.uv(uv)
            curved = dict(
                surface=face.smap.kind,
                quad_normals=normals,
                flattening=face.smap.layout,
                distortion=face.smap.distortion,
            )
        local = np.concatenate([b_ids, build.add_nodes(inner)])
        build.faces[fid] = FaceMesh(
            face_id=fid,
            nodes=local,
            quads=quads,
            uv=uv,
            edge_ids=np.concatenate(
                [np.concatenate([e for _, e, _, _ in loops]), np.full(n_in, -1)]
            ),
            edge_params=np.concatenate(
                [np.concatenate([p for _, _, p, _ in loops]), np.full(n_in, np.nan)]
            ),
            origin=face.origin,
            x_axis=face.x_axis,
            y_axis=face.y_axis,
            normal=face.normal,
            **curved,
        )
        build.add_quads(local[quads], fid)

    if not build.faces:
        raise CADError(f"no face could be meshed: {failed}")
    edges = [e for e in disc.eids if model.edges[e].nodes is not None]
    surface_mid, curve_mid = model.second_order(
        [f for f in build.faces if model.faces[f].smap],
        {e: model.edges[e].params for e in edges},
    )
    return build.build(
        node_sizes=lambda p: model_sizes(sf, p),
        edge_nodes={e: model.edges[e].nodes for e in edges},
        vertex_nodes={v: disc.vertex_nodes[v] for v in disc.vids},
        # faces that failed after their edges were placed, and edges re-placed by
        # the repair, leave nodes no quad uses
        compact=bool(failed or disc.orphans),
        skipped_faces=dict(model.skipped),
        failed_faces=failed,
        surface_midpoints=surface_mid,
        curve_midpoints=curve_mid,
    )
