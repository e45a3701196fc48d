"""The public entry point :func:`cadquad.mesh`."""

from __future__ import annotations

import logging
import os
from dataclasses import replace

import numpy as np

from ._assemble import MeshBuilder
from ._errors import CadquadError, MeshingError, TooManyElementsError
from ._estimate import estimate_elements
from ._face import FaceOptions, mesh_face_loops
from ._features import ThinFeatureCap, point_caps, thin_feature_cap
from ._geom2d import corner_jacobians
from ._geometry import discretize_domain, parse_geometry
from ._order2 import PolylineMidpoints
from ._quadmesh import FaceMesh, QuadMesh
from ._sizes import SizeLike, as_size_function
from ._split import SplitOptions

__all__ = ["mesh", "estimate"]

log = logging.getLogger("cadquad")

_CAD_SUFFIXES = (".step", ".stp", ".brep", ".brp", ".iges", ".igs")


def _is_cad(geometry) -> bool:
    if isinstance(geometry, (str, os.PathLike)):
        return str(geometry).lower().endswith(_CAD_SUFFIXES)
    if hasattr(geometry, "wrapped"):
        return True
    if isinstance(geometry, (list, tuple)) and geometry and all(_is_cad(g) for g in geometry):
        return True
    mod = type(geometry).__module__ or ""
    if mod.startswith(("OCP", "cadquery", "build123d")):
        return True
    return False


#: keyword options that are angles: given in degrees (as ``feature_angle``), kept in
#: radians by the option dataclasses
ANGLE_OPTIONS = ("min_line_angle", "flat_angle_guard", "tip_angle", "retry_guards")


def face_options(**kw) -> FaceOptions:
    """Build :class:`FaceOptions` from flat keyword options of :func:`mesh`.

    Angles (``ANGLE_OPTIONS``) are given in degrees, like ``feature_angle``.
    """
    from dataclasses import fields

    for key in ANGLE_OPTIONS:
        if key in kw:
            val = kw[key]
            if key == "retry_guards":
                kw[key] = tuple(float(np.deg2rad(g)) for g in val)
            else:
                kw[key] = float(np.deg2rad(val))

    split_keys = {f.name for f in fields(SplitOptions)}
    face_keys = {f.name for f in fields(FaceOptions)} - {"split"}
    unknown = set(kw) - split_keys - face_keys
    if unknown:
        raise TypeError(
            f"unknown option(s) {sorted(unknown)}; valid: {sorted(split_keys | face_keys)}"
        )
    split = SplitOptions(**{k: v for k, v in kw.items() if k in split_keys})
    return FaceOptions(split=split, **{k: v for k, v in kw.items() if k in face_keys})


def mesh(
    geometry,
    size: SizeLike,
    *,
    feature_angle: float = 30.0,
    max_elements: int = 2_000_000,
    errors: str = "raise",
    executor=None,
    workers: int | None = None,
    thin_features: bool = True,
    progress=None,
    order: int = 1,
    serendipity: bool = True,
    curved: bool = True,
    **options,
) -> QuadMesh:
    """Mesh a planar domain, or every face of a CAD shape, with quadrilaterals.

    Parameters
    ----------
    geometry
        A shapely ``Polygon``/``MultiPolygon``, ``(outer, [hole, ...])`` arrays
        of (K, 2) points, or a CAD shape (CadQuery, build123d, OCP) or a
        STEP/BREP file path.
    size : float, callable, BoundarySizes or BackgroundMesh
        Requested element size ``h``; a callable receives model-space
        ``(K, 3)`` points and returns ``(K,)`` sizes.
    feature_angle : float
        Boundary vertices turning more than this (degrees) are kept as nodes;
        the rest of the boundary is treated as curves and resampled.
    max_elements : int
        Raise :class:`TooManyElementsError` before any work when ``∫dA/h²``
        exceeds it.
    errors : {"raise", "skip"}
        For multi-face input: raise on the first face that fails, or list it
        in ``mesh.failed_faces`` and mesh the rest.
    executor, workers
        Mesh independent faces concurrently (CAD input).
    thin_features : bool
        Planar input: cap the size by the local width so that features
        thinner than ``h`` still get one element across (see ``_features``).
    progress : callable, optional
        ``progress(done, total)``, called with ``done = 0`` when meshing
        starts and then as each CAD face (or polygon of a MultiPolygon) is
        done; ``cadquad mesh`` draws its progress with it.
    order : {1, 2}
        2: second-order quads (:meth:`QuadMesh.elevated`), their boundary
        mid-side nodes on the true curves.
    serendipity : bool
        Second order: 8-node quads (default), or 9-node with False.
    curved : bool
        CAD input: mesh the curved faces too (default; each is meshed in a
        flattening of its surface, see ``cadquad._surface``), or only the
        planar ones (the others are then listed in ``mesh.skipped_faces``).
    **options
        Face options (:class:`cadquad._face.FaceOptions` and
        :class:`cadquad._split.SplitOptions` fields): ``makeup``,
        ``lookahead``, ``glide``, ``smooth``, ``smooth_iterations``, ``size_weight``,
        ``min_jacobian``, ``repair_rounds``, ``retry_guards``,
        ``retry_weights``, ``retry_below``, ``retry_quality``, ``retry_margin``, ``mapped``,
        ``tip_angle``, ``compiled``, ``weights``, ``closure_weights``,
        ``min_line_angle``, ``flat_angle_guard``, ``max_loops``. Angles in
        degrees (``min_line_angle``, ``flat_angle_guard``, ``tip_angle``,
        ``retry_guards``), as ``feature_angle``. The paper's
        algorithm alone: ``lookahead=False, glide=False, mapped=False,
        retry_weights=(), retry_guards=()``.

    Returns
    -------
    QuadMesh
    """
    if errors not in ("raise", "skip"):
        raise ValueError(f"errors must be 'raise' or 'skip', got {errors!r}")
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    # the options are checked, and their angles turned to radians, once: both paths
    # pass the FaceOptions down whole
    fopt = face_options(**options)
    if _is_cad(geometry):
        from .adapters import ocp

        return ocp.mesh_shape(
            geometry,
            size,
            feature_angle=feature_angle,
            max_elements=max_elements,
            errors=errors,
            executor=executor,
            workers=workers,
            progress=progress,
            order=order,
            serendipity=serendipity,
            curved=curved,
            options=fopt,
        )
    polygons = parse_geometry(geometry)
    sf = as_size_function(size)
    est = estimate_elements(polygons, sf)
    if est > max_elements:
        raise TooManyElementsError(
            f"the size asks for about {est:,.0f} elements, above max_elements = "
            f"{max_elements:,}; use a larger size or raise max_elements"
        )
    out = _mesh_polygons(
        polygons, sf, np.deg2rad(feature_angle), fopt, errors, thin_features, progress
    )
    return out if order == 1 else out.elevated(serendipity=serendipity)


def estimate(geometry, size, *, curved: bool = True) -> dict:
    """What :func:`mesh` would be asked to do, without meshing.

    Keys: ``faces`` (CAD faces to mesh, or polygons), ``skipped``
    (CAD faces it cannot mesh), ``quads`` (the estimate ``∫dA/h²`` that
    ``max_elements`` is checked against) and ``extent`` (the sides of the
    bounding box: a size in the wrong units shows at a glance).
    """
    if _is_cad(geometry):
        from .adapters import ocp

        return ocp.estimate(geometry, size, curved=curved)
    polygons = parse_geometry(geometry)
    bounds = np.array([p.bounds for p in polygons])
    lo, hi = bounds[:, :2].min(0), bounds[:, 2:].max(0)
    return {
        "faces": len(polygons),
        "skipped": 0,
        "quads": estimate_elements(polygons, as_size_function(size)),
        "extent": (float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.0),
    }


class _ScaledSize:
    """``min(h(x), cap) * factor``: the sizes of a retry (picklable, vectorised)."""

    def __init__(self, base, cap, factor):
        self.base, self.cap, self.factor = base, cap, factor
        self.constant = None if base.constant is None else min(base.constant, cap) * factor

    def __call__(self, xy):
        return np.minimum(self.base(xy), self.cap) * self.factor


def _mesh_polygon(poly, sf, feature_angle, fopt, thin_features, part=0):
    """Discretize and mesh one polygon; refine locally where elements fail or are poor.

    Planar input owns its boundary, so a face that cannot be made valid is
    retried, first *locally*: the size is capped at half its value around the
    nodes of the elements that stayed invalid, growing away from them at the
    thin-feature rate (so within about ``h`` of them), up to
    ``_LOCAL_ROUNDS`` times. A bad bend of a channel is then refined at the
    bend and nowhere else. Only if that fails is the whole face refined: the
    size capped at a quarter of the bounding-box diagonal (a size far larger
    than the domain) and then halved, up to three times.

    A valid mesh whose worst element is *poor* (a corner with scaled Jacobian
    below ``_POOR``) is refined the same way around its poor elements, up to
    ``_QUALITY_ROUNDS`` times, while that makes the worst of them better;
    the best mesh is kept. Corners that are a sharp input corner on their own
    (a boundary node of one quad) are left out: no refinement changes them.
    """
    x0, y0, x1, y1 = poly.bounds
    cap = 0.25 * float(np.hypot(x1 - x0, y1 - y0))
    first = None
    for k, (c, f) in enumerate([(np.inf, 1.0), (cap, 1.0), (cap, 0.5), (cap, 0.25), (cap, 0.125)]):
        psf = sf if k == 0 else _ScaledSize(sf, c, f)
        if thin_features:
            ring = np.asarray(poly.exterior.coords)
            h_max = psf.constant if psf.constant is not None else float(psf(ring).max())
            psf = thin_feature_cap(poly, psf, h_max)
        base, spots, caps, best, polish, n_bad = psf, [], [], None, 0, np.inf
        # the variants of FaceOptions.retry_weights are for the first attempt; a
        # polishing round tries them only on failure, a repair round not at all
        once = replace(fopt, retry_below=-1)
        single = replace(fopt, retry_guards=(), retry_weights=())
        for r in range(1 + (_LOCAL_ROUNDS if k == 0 else 0)):
            opt_r = fopt if r == 0 else (once if polish else single)
            try:
                dom = discretize_domain(poly, psf, feature_angle, part)
                P, Q, h = mesh_face_loops(dom.loops, psf, options=opt_r)
            except MeshingError as exc:
                first = first or exc
                log.info("retrying a polygon with smaller sizes after: %s", exc)
                if best is not None or exc.where is None or not len(exc.where):
                    break
                if len(exc.where) >= n_bad:
                    break  # the invalid region does not shrink: refine the whole face
                where, n_bad = exc.where, len(exc.where)
            else:
                worst, where = _poor_elements(P, Q, sum(len(lp) for lp in dom.loops))
                if best is not None and worst <= best[0]:
                    break  # refining made the poor elements no better
                best = (worst, dom, P, Q, h, r)
                if k or not len(where) or polish == _QUALITY_ROUNDS:
                    break
                polish += 1
            spots.append(where)
            caps.append(0.5 * psf(where))
            local = np.concatenate(caps)
            psf = ThinFeatureCap(base, point_caps(np.concatenate(spots), local, local.max()))
        if best is not None:
            _, dom, P, Q, h, r = best
            if first is not None:
                how = f"locally, {r} rounds" if not k else f"cap {c:.3g}, factor {f:g}"
                log.warning("meshed with sizes reduced (%s) after: %s", how, first)
            return dom, P, Q, h
    raise first


#: rounds of local refinement around invalid elements before the face is refined
_LOCAL_ROUNDS = 4
#: a corner with a scaled Jacobian below this is poor, and refined around
_POOR = 0.2
#: rounds of local refinement around poor elements of a valid mesh
_QUALITY_ROUNDS = 2


def _poor_elements(P, Q, nb):
    """Worst improvable corner and the nodes of the quads with a poor one.

    An acute corner at a boundary node that belongs to one quad only is a
    sharp corner of the input, whose scaled Jacobian ``sin θ`` no mesh can
    beat: it is not counted. (An obtuse one is: two quads there would do
    better.)
    """
    sj = corner_jacobians(P, Q)
    val = np.bincount(Q.ravel(), minlength=len(P))
    X = P[Q]
    dot = ((np.roll(X, -1, axis=1) - X) * (np.roll(X, 1, axis=1) - X)).sum(-1)
    sharp_input = (Q < nb) & (val[Q] == 1) & (dot > 0)
    free_sj = np.where(sharp_input, np.inf, sj)
    worst = float(free_sj.min()) if np.isfinite(free_sj).any() else 1.0
    poor = (free_sj < _POOR).any(1)
    return min(worst, 1.0), P[np.unique(Q[poor])]


def _mesh_polygons(
    polygons, sf, feature_angle, fopt, errors, thin_features=True, progress=None
) -> QuadMesh:
    """Mesh each polygon on its own and assemble them into one QuadMesh (face 0)."""
    build = MeshBuilder()
    edge_nodes, vertex_nodes, failed, curves = {}, {}, {}, {}
    if progress is not None:
        progress(0, len(polygons))
    for part, poly in enumerate(polygons):
        try:
            dom, P, Q, h = _mesh_polygon(poly, sf, feature_angle, fopt, thin_features, part)
        except CadquadError as exc:
            if errors == "raise" or len(polygons) == 1:
                msg = f"polygon {part}: {exc}" if len(polygons) > 1 else str(exc)
                raise type(exc)(msg) from exc
            failed[part] = str(exc)
            continue
        finally:
            if progress is not None:
                progress(part + 1, len(polygons))
        bnd = np.arange(len(P)) < sum(len(lp) for lp in dom.loops)
        ids = build.add_nodes(P, boundary=bnd, sizes=h)
        for nodes, curve in zip(dom.curve_nodes, dom.curves):
            edge_nodes[len(edge_nodes) + 1] = ids[nodes]
            curves[len(edge_nodes)] = (curve.points, curve.node_s)
        for c in dom.corner_nodes:
            vertex_nodes[len(vertex_nodes) + 1] = int(ids[c])
        build.add_quads(ids[Q], face_id=0)
    if not build.count:
        raise MeshingError("no polygon could be meshed: " + "; ".join(failed.values()))
    P = build.points
    # the planar input is one face: its parameter is the arc length along each curve
    edge_of = np.full(len(P), -1, dtype=np.int64)
    param = np.full(len(P), np.nan)
    for e, ids in edge_nodes.items():
        edge_of[ids] = e
        seg = np.linalg.norm(np.diff(P[ids], axis=0), axis=1)
        param[ids] = np.concatenate([[0.0], np.cumsum(seg)])
    build.faces[0] = FaceMesh(
        face_id=0,
        nodes=np.arange(len(P)),
        quads=build.quads,
        uv=P,
        edge_ids=edge_of,
        edge_params=param,
    )
    return build.build(
        edge_nodes=edge_nodes,
        vertex_nodes=vertex_nodes,
        failed_faces=failed,
        curve_midpoints=PolylineMidpoints(curves),
    )
