"""The B-rep pipeline, without a kernel: every face of a CAD shape to one QuadMesh (issue 14).

A kernel adapter (``cadquad.adapters.ocp`` for OpenCascade) reads the shape
and hands over a *model* that implements the small protocol below; this
module does the rest:

1. topology: each face's wires (checked closed, ``cadquad._topology``);
2. edges (``cadquad._edgenodes``): each CAD edge sampled once by arc length
   against the size field in model space (eq. 23 of the paper: ``h`` linear
   between samples), the fewest segments per edge, the size capped around
   CAD edges far shorter than it (``Discretization.cap_short_edges``) and
   across gaps narrower than h between a planar face's loops (``cadquad._proximity``);
3. parity: segment counts made even on every face (``cadquad._parity``), the
   nodes placed by size along each edge (eq. 25, 26; ``cadquad._boundary``);
4. faces (``cadquad._brepface``): loops in the face's plane frame, or a
   curved face's flattening (``cadquad._surface``) through its pcurves,
   meshed by :func:`cadquad._face.mesh_face_loops` (serially or on an
   executor); a curved face's nodes put on its surface and checked in its
   tangent planes; faces that are located copies of one kernel face get the
   representative's mesh moved onto them (congruent meshes when the size is
   constant);
5. repair rounds (here): a face that fails caps the size around its trouble
   spots; the edges that reaches are re-placed for every face on them, and
   the faces whose loops changed are meshed again;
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
    failed reading it; :func:`check_faces` raises or warns on these once the
    adapter has sorted them, :data:`TESSELLATED` the reason for a face that
    is a triangulation only); ``source``: the file read, or None;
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
    ``surface_derivatives(uv) -> (S_u, S_v)``, each ``(K, 3)``, and
    ``project(points) -> (K, 2)``, the ``(u, v)`` of the nearest surface
    points (the first fundamental form and the placement of interior nodes
    on the surface that issue 14's curved-face meshing asks for; the
    flattenings of ``cadquad._surface`` need neither);
    ``pcurve_uv(wire, counts, params) -> (K, 2)``, the surface ``(u, v)`` of a
    loop's nodes on the curves of the face (``counts[k]`` nodes of the wire's
    ``k``-th edge use, its last one left out; a seam's two uses lie on its two
    pcurves); ``box() -> (lo, hi)`` model-space bounds; ``is_valid()``, the
    kernel's check of the face (a face whose own wires cross cannot be
    repaired by a smaller size); ``estimate_points() -> (K, 3)``, points
    spread over the face for the element-count estimate.
``edge``
    a :class:`cadquad._edgenodes.BrepEdge`: the adapter sets ``eid``,
    ``shape`` (its own edge object), ``v_first``, ``v_last`` (vertex ids at
    its first and last parameter), ``u_first``, ``u_last``; the driver writes
    the samples and the nodes.
``curve`` (from ``model.curve(eid)``)
    ``length``; ``samples(count) -> (s, u, points)``: ``count`` samples
    equally spaced in arc length (``s`` from 0 to ``length``; the first and
    last ``u`` the range ends); ``at_lengths(edge, s) -> (params, points)``:
    the nodes at arc lengths ``s``, after the last sampling.
Kernel failures are raised as :class:`CADError` naming the face or edge.
"""

from __future__ import annotations

import logging
from concurrent.futures import Executor, ProcessPoolExecutor

import numpy as np

from ._assemble import MeshBuilder
from ._brepface import (
    compiled_options,
    face_error,
    face_loops,
    mesh_face_job,
    on_surface,
    orient_loops,
    sliver_plane,
    surface_worst,
    transfer,
    trouble,
    validate_loops,
)
from ._edgenodes import (
    Discretization,
    PlaneMap,
    check_wires,
    model_sizes,
    sample_edge,
    user_size,
    wires_of,
)
from ._errors import CADError, CadquadError, GeometryError, TooManyElementsError
from ._face import FaceOptions
from ._geom2d import corner_jacobians
from ._quadmesh import FaceMesh, QuadMesh
from ._sizes import SizeFunction
from ._surface import flat_size
from ._topology import faces_using, minimum_segments
from ._warn import warn

__all__ = ["mesh_brep", "estimate_elements", "check_faces", "TESSELLATED"]

log = logging.getLogger(__name__)

#: the reason an adapter gives for a face that is a triangulation only (no B-rep surface)
TESSELLATED = "tessellated face: no B-rep surface"

#: rounds of local repair (size halved around the trouble) before a face is reported
REPAIR_ROUNDS = 5


# --------------------------------------------------------------------------------------
# the faces an adapter classified
# --------------------------------------------------------------------------------------
def check_faces(model):
    """Raise a CADError when ``model`` has no face to mesh, saying why; warn of skipped faces.

    The adapter calls it once it has sorted the shape's faces into ``faces``,
    ``skipped`` (with the reason; :data:`TESSELLATED` for a triangulation) and
    ``failed`` (the kernel failed reading it).
    """
    where = f"{model.source}: " if model.source else ""
    if not model.faces and model.skipped and all(r == TESSELLATED for r in model.skipped.values()):
        raise CADError(
            f"{where}the shape holds no B-rep surfaces: its {len(model.skipped)} face(s) are "
            "triangulations only (a mesh-only export); cadquad meshes B-rep faces"
        )
    if not model.faces and model.failed:
        raise CADError(f"{where}no face could be meshed: {model.failed}")
    if model.skipped:
        listing = ", ".join(f"face {k}: {v}" for k, v in model.skipped.items())
        warn(f"skipped {len(model.skipped)} face(s) cadquad cannot mesh: {listing}")
    if not model.faces:
        raise CADError(
            f"{where}the shape has no face cadquad can mesh ({len(model.skipped)} face(s) skipped)"
        )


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
    if max_elements is not None:
        est = estimate_elements(model, sf, errors)
        if est > max_elements:
            raise TooManyElementsError(
                f"about {est:.3g} quads estimated on {len(model.faces)} face(s), "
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
            check_wires(model, face)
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
            for fid in faces_using(wires_of(model.faces), [eid]):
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
    # and where a planar face's loops come closer than h (cadquad._proximity); then
    # strips narrower than h get their sides' counts tied, nodes matched (cadquad._strips)
    disc.cap_gaps(model.faces.values())
    disc.match_strips(model.faces.values())

    def edge_failed(eid, exc):
        for fid in faces_using(wires_of(model.faces), [eid]):
            fail(fid, exc)

    disc.place(disc.counts(), eids, on_error=edge_failed if errors == "skip" else None)
    if not model.faces:
        raise CADError(f"no face could be meshed: {failed}")

    # repair rounds mesh with the compiled kernels (bit-identical to the numpy
    # reference, which small faces use to spare a process loading numba): a face
    # that fails is slow to fail, and it is met again every round
    repair_opt = compiled_options(options)
    in_repair = False

    def job(fid):
        face = model.faces[fid]
        loops_uv = [uv for *_, uv in prepared[fid]]
        fsize = disc.face_size(face, prepared[fid])
        opt = repair_opt if in_repair else options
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

    made_in: dict[int, bool] = {}  # face -> whether its mesh in results was made in_repair

    def run(fids, count=True):
        jobs = [job(fid) for fid in fids]
        made_in.update((fid, in_repair) for fid in fids)
        if not jobs:
            return []
        if workers is not None and workers > 1:
            # faces in chunks (a few per worker): most faces of a real part cost a
            # millisecond, far less than shipping one job to a process
            chunk = max(1, len(jobs) // (4 * workers))
            with ProcessPoolExecutor(max_workers=workers) as pool:
                return list(ticked(pool.map(mesh_face_job, jobs, chunksize=chunk), count))
        if executor is not None:
            return list(ticked(executor.map(mesh_face_job, jobs), count))
        return list(ticked((mesh_face_job(j) for j in jobs), count))

    # 5. per face: loops in the plane frame, then the face mesher. A face that fails
    # (invalid quads, or a discretized boundary that crosses itself) caps the size
    # around its trouble spots; the edges the cap reaches are re-placed for every
    # face that uses them and only the faces whose loops changed are meshed again.
    prepared, results, pending = {}, {}, {}
    lifted = {}  # curved faces: (interior points, quads, normals) on the surface
    ever_failed: set[int] = set()
    todo = sorted(model.faces)
    # a curved sliver whose edges lie off its surface: meshed flat (sliver_plane)
    flattened = {
        f
        for f in sorted(disc.slivers)
        if f in model.faces
        and model.faces[f].smap is not None
        and sliver_plane(model, model.faces[f], disc.point_array())
    }
    for rnd in range(REPAIR_ROUNDS + 1):
        points = disc.point_array()
        for fid in todo:
            face = model.faces[fid]
            prepared.pop(fid, None)
            results.pop(fid, None)
            pending.pop(fid, None)
            try:
                loops = orient_loops(model, face, face_loops(model, face), points)
                validate_loops(face, [uv for *_, uv in loops])
            except CadquadError as exc:
                pending[fid] = (exc, trouble(model, face, exc, points))
                continue
            prepared[fid] = loops
        meshable = [f for f in todo if f in prepared]
        if rnd == 0:
            # Faces that are located copies of one kernel face (the top and bottom of
            # an extrusion, patterned features) get congruent meshes when the size is
            # constant: the kernel keeps one triangulation per kernel face, so
            # attach() is then exact.
            planar = [
                f for f in sorted(prepared) if model.faces[f].smap is None and f not in flattened
            ]
            inst = model.instances(planar) if sf.constant is not None else {}
            total = len(prepared)
            tick(0)
            results.update({r[0]: r for r in run([f for f in meshable if f not in inst])})
            retry = []
            for fid, rep_fid in inst.items():
                _, rep_pts, rep_quads, rep_exc = results[rep_fid]
                moved = None
                if rep_exc is None:
                    moved = transfer(model, rep_fid, fid, prepared, rep_pts, rep_quads, points)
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
                results[fid], lifted[fid] = on_surface(
                    model.faces[fid], prepared[fid], points, *results[fid]
                )
            exc = results[fid][3]
            if exc is not None:
                pending[fid] = (exc, trouble(model, model.faces[fid], exc, points))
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
        # a sliver face (area below SLIVER h^2) is not repaired: it is meshed with what
        # its edges give it, and halving the size around it only refines and folds its
        # neighbours (as_tie_rod before sliver_plane: 5 rounds mended none of faces 17,
        # 35, 46, 58 and made 5 more fail, in 136 s against 18 s without them)
        repairable = [
            f for f, (_, spots) in pending.items() if spots is not None and f not in disc.slivers
        ]
        if not repairable:
            break
        changed = disc.repair([pending[f][1] for f in repairable])
        todo = sorted(set(faces_using(wires_of(model.faces), changed)) | set(repairable))
    # 6. a planar face its worst pass left under issue 16's bound: two more segments on
    # an edge near its worst corner, where that lifts it (Discretization.mend_counts)
    if options is None or (options.smooth and options.worst_pass):
        from ._worst import face_bound

        def worst(fid):
            if fid not in results:
                return None
            pts, quads = results[fid][1:3]
            if fid in lifted:  # a curved face: judged on its surface, its corner in 3-D
                got = surface_worst(prepared[fid], disc.point_array(), lifted[fid])
                return (*got, len(quads))
            sj = _jacobians(pts, quads)
            q, c = np.unravel_index(int(np.argmin(sj)), sj.shape)
            bound = face_bound([uv for *_, uv in prepared[fid]])
            return float(sj[q, c]), bound, pts[quads[q, c]], len(quads)

        last = {}  # the meshes of the last remesh, and their loops
        memo = _memo(prepared, disc.point_array(), results, lifted, made_in)

        def remesh(fids):
            points = disc.point_array()
            loops, out, up = {}, {}, {}
            try:
                for fid in fids:
                    face = model.faces[fid]
                    loops[fid] = orient_loops(model, face, face_loops(model, face), points)
                    validate_loops(face, [uv for *_, uv in loops[fid]])
            except CadquadError:
                return None
            keys = {f: _known_key(memo, f, loops[f], points, in_repair, made_in) for f in fids}
            saved = {f: prepared[f] for f in fids}
            prepared.update(loops)  # what job() reads
            try:
                for f in fids:
                    if keys[f] not in memo:
                        r, lift = mesh_face_job(job(f)), None
                        if r[3] is None and model.faces[f].smap is not None:
                            r, lift = on_surface(model.faces[f], loops[f], points, *r)
                        memo[keys[f]] = (r, lift)
                    out[f], up[f] = memo[keys[f]]
            finally:
                prepared.update(saved)
            if any(r[3] is not None for r in out.values()):
                return None
            up = {f: v for f, v in up.items() if v is not None}
            last.clear()
            last.update(loops=loops, out=out, up=up)
            return {
                f: surface_worst(loops[f], points, up[f])[0]
                if f in up
                else float(_jacobians(r[1], r[2]).min())
                for f, r in out.items()
            }

        def keep():
            prepared.update(last["loops"])
            results.update(last["out"])
            lifted.update(last["up"])

        disc.mend_counts(worst, remesh, keep)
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


def _memo_key(fid, loops, points, in_repair) -> tuple:
    """What a face's mesh depends on while the counts are mended: its loops (each node's
    edge, curve parameter, model point and face-frame coordinates; an edge placed again
    with the same count gets the same nodes under new ids) and the options of the round
    (the size caps no longer change then)."""
    ids = np.concatenate([i for i, *_ in loops])
    parts = [points[ids]] + [np.concatenate([loop[k] for loop in loops]) for k in (1, 2, 3)]
    return fid, *(np.ascontiguousarray(p).tobytes() for p in parts), in_repair


def _known_key(memo, fid, loops, points, in_repair, made_in) -> tuple:
    """The memo key of a face's mesh for ``loops``: the one of the options of the round,
    or, if the loops are those its driver mesh was made with in an earlier round (its
    tried edges put back), that mesh's key. Without the second, a part with a repair
    round meshed every face it had tried once more at the end of mending, with the
    round's options, for the quads it had (kicad_Hammond_1551USB1 at / 60: 23 faces,
    1.7 s of CPU)."""
    key = _memo_key(fid, loops, points, in_repair)
    if key in memo or made_in.get(fid, in_repair) == in_repair:
        return key
    first = _memo_key(fid, loops, points, made_in[fid])
    return first if first in memo else key


def _memo(prepared, points, results, lifted, made_in) -> dict:
    """The meshes count mending starts from, by :func:`_memo_key`: a face whose tried
    edges were put back gets its mesh again without meshing it (the same job gives the
    same mesh, bit for bit), and a face tried alone is not meshed again with its
    neighbours. Faces moved from a located copy (``transfer``) were not meshed: left out."""
    return {
        _memo_key(f, prepared[f], points, made_in[f]): (results[f], lifted.get(f))
        for f in results
        if f in made_in
    }


def _jacobians(pts, quads):
    """A flat face mesh's corner Jacobians, the quads turned counter-clockwise (a curved
    face's flat quads face its outward normal, :func:`cadquad._brepface.on_surface`)."""
    sj = corner_jacobians(pts, quads)
    return -sj if sj.sum() < 0 else sj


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
