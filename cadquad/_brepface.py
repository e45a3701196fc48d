"""A CAD face's part of the B-rep pipeline, without a kernel (issue 14; see :mod:`cadquad._brep`).

- :func:`face_loops` and :func:`orient_loops`: a face's boundary loops of global
  node ids, in its plane frame or, for a curved face, in its flattening
  through the pcurves (``face.pcurve_uv``), outer loop first and
  counter-clockwise;
- :func:`validate_loops`, :func:`crossings`, :func:`trouble`: the checks of the
  discretized loops, and where the repair should refine after a failure;
- :func:`mesh_face_job`: one face through :func:`cadquad._face.mesh_face_loops`
  (picklable, for worker processes);
- :func:`on_surface`: a curved face's flat mesh put on its surface and checked
  in its tangent planes; :func:`surface_worst`: its worst corner and bound there;
- :func:`transfer`: a representative face's mesh moved onto a located copy.
"""

from __future__ import annotations

import logging
import re

import numpy as np

from ._edgenodes import PlaneMap
from ._errors import CadquadError, GeometryError, MeshingError
from ._face import FaceOptions
from ._sizes import SizeFunction
from ._topology import boundary_loops

log = logging.getLogger("cadquad._brep")


# --------------------------------------------------------------------------------------
# faces: loops, checks, trouble spots
# --------------------------------------------------------------------------------------
def to_model(face, xy) -> np.ndarray:
    """Model-space points of a face's plane (or flat) coordinates ``(K, 2)``."""
    if face.smap is None:
        return PlaneMap(face.origin, face.x_axis, face.y_axis)(xy)
    return face.surface_points(face.smap.uv(xy))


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


def validate_loops(face, loops_uv):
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


def crossings(loops_uv) -> np.ndarray:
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


def trouble(model, face, exc, points) -> np.ndarray | None:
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
        spots = crossings(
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
def mesh_face_job(job):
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


def on_surface(face, loops, points, fid, pts2d, quads, exc):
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
    P = np.vstack([points[np.concatenate([ids for ids, *_ in loops])], inner])
    _, _, l1, l2, cr = _tangent_corners(P, quads, normals)
    tiny = 1e-12 * (1.0 + float(np.abs(P).max()))
    with np.errstate(divide="ignore", invalid="ignore"):
        sj = cr / (l1 * l2)
    bad = ~((sj > 0) & (l1 > tiny) & (l2 > tiny)).all(axis=1)
    # a coarse strip can join an interior node to both copies of a seam node (one quad
    # then spans most of a turn and passes the corner test): two quad edges of the face
    # then join the same two nodes of the shell, which four quads use. Those are folds.
    b_ids = np.concatenate([ids for ids, *_ in loops])
    glob = np.concatenate([b_ids, len(points) + np.arange(len(pts2d) - nb)])[quads]
    a, b = glob.reshape(-1), np.roll(glob, -1, axis=1).reshape(-1)
    key = np.minimum(a, b) * (len(points) + len(pts2d) + 1) + np.maximum(a, b)
    _, inv, uses = np.unique(key, return_inverse=True, return_counts=True)
    bad |= ((uses[inv] > 2) & (a != b)).reshape(-1, 4).any(axis=1)
    if bad.any():
        err = MeshingError(
            f"face {face.fid}: {int(bad.sum())} quad(s) fold over on the {smap.kind} surface "
            f"(laid out as {smap.layout}, distortion {smap.distortion:.3g})",
            where=centre[bad],
        )
        return (fid, None, None, err), None
    return (fid, pts2d, quads, None), (inner, quads, normals)


def _tangent_corners(P, quads, normals):
    """Per quad corner of model points ``P``: its two edges, their lengths and their
    cross product along the quad's surface normal, ``(e1, e2, l1, l2, cr)``."""
    C = P[quads]
    e1 = np.roll(C, -1, axis=1) - C
    e2 = np.roll(C, 1, axis=1) - C
    l1, l2 = np.linalg.norm(e1, axis=2), np.linalg.norm(e2, axis=2)
    return e1, e2, l1, l2, np.einsum("mkj,mj->mk", np.cross(e1, e2), normals)


def _surface_corners(loops, points, inner, quads, normals):
    """A lifted face's model points, and per corner its scaled Jacobian and angle
    (radians) in the tangent plane at the quad's centre (as :func:`on_surface`)."""
    P = np.vstack([points[np.concatenate([ids for ids, *_ in loops])], inner])
    e1, e2, l1, l2, cr = _tangent_corners(P, quads, normals)
    with np.errstate(divide="ignore", invalid="ignore"):
        sj = cr / (l1 * l2)
    ang = np.arctan2(cr, np.einsum("mkj,mkj->mk", e1, e2)) % (2 * np.pi)
    return P, np.where(np.isfinite(sj), sj, -1.0), ang


def surface_worst(loops, points, lifted):
    """A curved face's worst corner judged on its surface: ``(SJ, bound, model point)``.

    A layout that is not isometric (the arc-length layouts of B-splines, a
    power map) or a quad spanning a large turn of the surface can leave the
    flat mesh at its bound and the lifted one under it (as_0049_control_arm's
    8-quad B-spline faces: 0.62 flat, 0.43 on the part). The bound is issue
    16's ``min(0.6, 0.9 sin θ_min)`` with ``θ_min`` the sharpest boundary
    corner on the surface (the sum of its quads' angles at the node, at most
    90°), and no higher than the flat loops' (:func:`cadquad._worst.face_bound`),
    since a layout can also blunt a corner. ``lifted`` is what :func:`on_surface`
    returns: ``(interior points, quads, normals)``.
    """
    from ._worst import face_bound

    inner, quads, normals = lifted
    P, sj, ang = _surface_corners(loops, points, inner, quads, normals)
    nb = sum(len(ids) for ids, *_ in loops)
    theta = np.bincount(quads.ravel(), weights=ang.ravel(), minlength=len(P))[:nb]
    theta_min = min(float(theta.min()), np.pi / 2)
    bound = min(0.6, 0.9 * float(np.sin(theta_min)), face_bound([uv for *_, uv in loops]))
    q, c = np.unravel_index(int(np.argmin(sj)), sj.shape)
    return float(sj[q, c]), bound, P[quads[q, c]]


def match_points(a: np.ndarray, b: np.ndarray, tol: float):
    """Index into ``b`` of each row of ``a`` (equal within ``tol``), or None."""
    if len(a) != len(b):
        return None
    where = {tuple(k): i for i, k in enumerate(np.round(b / tol).astype(np.int64).tolist())}
    perm = [where.get(tuple(k), -1) for k in np.round(a / tol).astype(np.int64).tolist()]
    perm = np.array(perm, dtype=np.int64)
    if (perm < 0).any() or len(np.unique(perm)) != len(perm):
        return None
    return perm


def tolerance(points: np.ndarray) -> float:
    return 1e-9 * (1.0 + float(np.abs(points).max())) if len(points) else 1e-9


def transfer(model, rep_fid, fid, prepared, rep_pts2d, rep_quads, points):
    """The representative's mesh moved onto a congruent member face, or None."""
    rep, mem = model.faces[rep_fid], model.faces[fid]
    m = model.relative_transform(rep_fid, fid)
    rot, shift = m[:, :3], m[:, 3]
    rep_ids = np.concatenate([ids for ids, *_ in prepared[rep_fid]])
    mem_ids = np.concatenate([ids for ids, *_ in prepared[fid]])
    perm = match_points(points[rep_ids] @ rot.T + shift, points[mem_ids], tolerance(points))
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


def sliver_plane(model, face, points) -> bool:
    """Mesh a curved sliver face in the plane of its boundary; True if it is now planar.

    A sliver (area below ``SLIVER h^2``, found by
    :meth:`cadquad._edgenodes.Discretization.cap_short_edges`) can be far
    narrower than the gap its edges leave between them: on ``as_tie_rod``
    faces 17, 35, 46, 58 (two-edge B-spline patches 3e-4 wide) the edges'
    curves lie up to 0.01 off the surface, so in the surface's layout the two
    edges cross, and a strip lifted onto the surface folds, while in model
    space they enclose a thin lens 0.024 wide. Such a face is meshed with what
    its edges give it: flat, in the plane through its first boundary node,
    normal to the surface's outward normal at the middle of its layout, its
    interior nodes on that plane (at most about the edges' own gap from the
    surface). Kept curved if its boundary does not project to a valid loop.
    """
    smap = face.smap
    raw = face_loops(model, face)
    loops = orient_loops(model, face, raw, points)
    flat = np.concatenate([uv for *_, uv in loops])
    normal = face.surface_normals(smap.uv(flat.mean(axis=0)[None]))[0]
    normal = normal / np.linalg.norm(normal)
    xyz = points[np.concatenate([ids for ids, *_ in loops])]
    chord = xyz[np.argmax(np.linalg.norm(xyz - xyz[0], axis=1))] - xyz[0]
    x_axis = chord - (chord @ normal) * normal
    if not np.linalg.norm(x_axis) > 0:
        return False
    x_axis = x_axis / np.linalg.norm(x_axis)
    saved = (face.smap, face.origin, face.x_axis, face.y_axis, face.normal, face.flip)
    face.smap, face.origin, face.normal, face.flip = None, xyz[0].copy(), normal, False
    face.x_axis, face.y_axis = x_axis, np.cross(normal, x_axis)
    try:
        validate_loops(face, [uv for *_, uv in orient_loops(model, face, raw, points)])
    except CadquadError:
        face.smap, face.origin, face.x_axis, face.y_axis, face.normal, face.flip = saved
        return False
    log.debug("face %d: a curved sliver, meshed in the plane of its boundary", face.fid)
    return True
