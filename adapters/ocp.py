"""The OCP (OpenCascade) adapter: every import of the CAD kernel in cadquad is here.

Pipeline, one way::

    CAD object / file --as_shape--> TopoDS_Shape
      --_Model--> faces, wires, edges, vertices with 1-based ids (TopExp.MapShapes order);
                 a curved face's flattening (cadquad._surface) from its surface
      --edges--> each CAD edge discretized once, by arc length against the size field
                 in model space (eq. 25, 26 of the paper via cadquad._boundary)
      --parity--> segment counts made even on every face (cadquad._parity, a T-join,
                 on the face-edge uses of cadquad._topology)
      --faces--> loops (cadquad._topology.boundary_loops) in each face's plane frame, or
                 a curved face's flat plane through its pcurves -> mesh_face_loops;
                 a curved face's nodes back on its surface, checked in its tangent planes
      --assemble--> one conforming QuadMesh (shared edges share nodes)

Conventions
-----------
* Ids: faces, edges and vertices are numbered from 1 in ``TopExp.MapShapes``
  order of the input shape; a STEP file therefore numbers the same way on
  every read.
* Plane frame of a face: ``point = origin + u * x_axis + v * y_axis`` with
  ``x_axis x y_axis = normal``, the *outward* normal (the surface normal,
  reversed for a ``TopAbs_REVERSED`` face). Quads are counter-clockwise about
  it, so the shell of a closed solid is oriented outward.
* ``mesh.edge_nodes[e]`` runs in increasing curve parameter; a closed edge (a
  full circle) lists its vertex node at both ends.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import sys
import threading
import warnings
from collections.abc import Iterable, Mapping
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from cadquad._boundary import inverse_size_integral, place_by_size, segment_counts
from cadquad._errors import (
    CADError,
    CadquadError,
    DependencyError,
    GeometryError,
    MeshingError,
    TooManyElementsError,
)
from cadquad._parity import fix_global_parity
from cadquad._proximity import proximity_caps
from cadquad._quadmesh import FaceMesh, QuadMesh
from cadquad._sizes import SizeFunction, as_size_function
from cadquad._surface import SurfaceMap, flat_size
from cadquad._topology import (
    boundary_loops,
    faces_using,
    incidence,
    minimum_segments,
    open_wire,
)
from cadquad._warn import warn


def _kernel_import_error(exc: ImportError) -> DependencyError:
    """The DependencyError for a failed kernel import, naming its real cause.

    Only a missing OCP gets the install hint: when OCP is there, the import
    failed for another reason (a name this OCP version lacks, a broken shared
    library), and ``pip install`` would change nothing.
    """
    import importlib.util

    try:
        installed = importlib.util.find_spec("OCP") is not None
    except (ImportError, ValueError):  # a half-imported OCP in sys.modules
        installed = "OCP" in sys.modules
    if not installed:
        return DependencyError(
            "CAD input needs the OCP kernel, which is not installed: "
            "pip install 'cadquad[cadquery]' or pip install 'cadquad[build123d]'"
        )
    return DependencyError(
        f"CAD input needs the OCP kernel; OCP is installed ({_ocp_version()}) but cadquad "
        f"could not load it: {exc}"
    )


def _ocp_version() -> str:
    """``OCP <version>`` of the installed kernel, without importing it when it is broken."""
    version = getattr(sys.modules.get("OCP"), "__version__", None)
    if version is None:
        from importlib import metadata

        for dist in ("cadquery-ocp", "cadquery-ocp-novtk"):
            try:
                version = metadata.version(dist)
                break
            except metadata.PackageNotFoundError:
                continue
    return f"OCP {version}" if version else "OCP of unknown version"


try:
    from OCP.Bnd import Bnd_Box
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Surface
    from OCP.BRepBndLib import BRepBndLib
    from OCP.BRepGProp import BRepGProp
    from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.GeomAbs import GeomAbs_CurveType, GeomAbs_SurfaceType
    from OCP.GeomLib import GeomLib_IsPlanarSurface
    from OCP.gp import gp_Pnt, gp_Pnt2d
    from OCP.GProp import GProp_GProps
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.Message import Message
    from OCP.Poly import Poly_PolygonOnTriangulation, Poly_Triangle, Poly_Triangulation
    from OCP.TopAbs import TopAbs_IN, TopAbs_ON, TopAbs_Orientation, TopAbs_ShapeEnum
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Iterator, TopoDS_Shape, TopoDS_Vertex

    # OCP 8 (OCCT 8.0) binds the NCollection templates once, in OCP.collections, instead
    # of each package's typedefs (TColStd_Array1OfReal, TopTools_IndexedMapOfShape, ...);
    # the old names are kept here so the code below reads the same on both versions.
    try:
        from OCP.collections import Array1_double as TColStd_Array1OfReal
        from OCP.collections import Array1_int as TColStd_Array1OfInteger
        from OCP.collections import (
            IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape,
        )
    except ModuleNotFoundError:  # OCP 7.x
        from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal
        from OCP.TopTools import TopTools_IndexedMapOfShape
    try:
        from OCP.BRepTopAdaptor import BRepTopAdaptor_FClass2d
    except ImportError:  # OCCT 8.0 dropped it for IntTools_FClass2d, the same classifier
        from OCP.IntTools import IntTools_FClass2d as BRepTopAdaptor_FClass2d
except ImportError as exc:  # depends on the environment
    raise _kernel_import_error(exc) from exc

__all__ = [
    "mesh_shape",
    "estimate",
    "attach",
    "describe",
    "as_shape",
    "read_file",
    "face_ids",
    "edge_ids",
]

log = logging.getLogger(__name__)

_FORWARD = TopAbs_Orientation.TopAbs_FORWARD
_REVERSED = TopAbs_Orientation.TopAbs_REVERSED
_FACE = TopAbs_ShapeEnum.TopAbs_FACE
_EDGE = TopAbs_ShapeEnum.TopAbs_EDGE
_VERTEX = TopAbs_ShapeEnum.TopAbs_VERTEX
_ERRORS = ("raise", "skip")
_SAMPLE_FIRST = 33  # first, size-blind sampling of a curve
_SAMPLE_PER_H = 4.0  # then samples at most h / 4 apart, as cadquad._boundary.sample_polyline
_SAMPLE_MAX = 20_000
_GUARD_GRID = 12  # grid points per direction for the element-count estimate of a face
_TESSELLATED = "tessellated face: no B-rep surface"


# --------------------------------------------------------------------------------------
# the kernel's own failures and output
# --------------------------------------------------------------------------------------
def _is_kernel_error(exc: BaseException) -> bool:
    """Was ``exc`` raised by OCCT?

    OCP binds each ``Standard_Failure`` subclass as its own Python exception,
    derived from ``Exception`` and not from the bound ``Standard_Failure``
    (``Standard_NullObject.__mro__`` is ``(Standard_NullObject, Exception, ...)``
    on OCP 7.9 and 8.0), so they are told apart by the module that binds them.
    """
    return (type(exc).__module__ or "").startswith("OCP")


@contextmanager
def _kernel_guard(doing: str, where: str = ""):
    """Turn an OCCT exception raised inside into a CADError saying what failed, and where.

    Only kernel exceptions are converted: a Python error inside is a cadquad bug and
    keeps its traceback.
    """
    try:
        yield
    except CadquadError:
        raise
    except Exception as exc:
        if not _is_kernel_error(exc):
            raise
        head = f"{where}: " if where else ""
        detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise CADError(f"{head}OCCT failed {doing} ({detail})") from exc


_QUIET_LOCK = threading.RLock()


@contextmanager
def _quiet_kernel():
    """Detach the printers of OCCT's default messenger for the duration.

    OCCT reports a broken file itself (``**** ERR StepFile : ...``, in colour,
    on stdout) before cadquad raises its own error; the printers are put back
    afterwards, so OCCT's output elsewhere in the program is unchanged.
    """
    with _QUIET_LOCK:
        messenger = Message.DefaultMessenger_s()
        printers = messenger.Printers()
        saved = [printers.Value(k) for k in range(1, printers.Length() + 1)]
        for printer in saved:
            messenger.RemovePrinter(printer)
        try:
            yield
        finally:
            for printer in saved:
                messenger.AddPrinter(printer)


@contextmanager
def _no_stdout():
    """Send file descriptor 1 to the null device for the duration.

    ``BRepTools::Read`` writes its complaints ("File was not written with this
    version of the topology") straight to ``std::cout``, past the messenger.
    Where descriptor 1 cannot be redirected, nothing is changed.
    """
    with _QUIET_LOCK:
        sys.stdout.flush()
        try:
            saved = os.dup(1)
            null = os.open(os.devnull, os.O_WRONLY)
        except OSError:
            yield
            return
        try:
            os.dup2(null, 1)
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(null)


# --------------------------------------------------------------------------------------
# input: anything -> TopoDS_Shape
# --------------------------------------------------------------------------------------
def read_file(path) -> TopoDS_Shape:
    """Read a STEP (``.step``/``.stp``), IGES (``.iges``/``.igs``) or BREP file.

    Raises
    ------
    CADError
        The file is missing, has an unknown extension, or cannot be read;
        the message names the file.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".step", ".stp", ".iges", ".igs", ".brep", ".brp"):
        raise CADError(f"{path}: unknown CAD file type {ext!r}; use .step, .stp, .iges or .brep")
    if not os.path.isfile(path):
        raise CADError(f"{path}: no such file")
    if ext in (".brep", ".brp"):
        shape = TopoDS_Shape()
        try:
            with _quiet_kernel(), _no_stdout():
                ok = BRepTools.Read_s(shape, path, BRep_Builder())
        except Exception as exc:  # OCCT raises Standard_Failure subclasses on garbage
            raise CADError(f"{path}: not a readable BREP file ({exc})") from exc
        if not ok or shape.IsNull():
            raise CADError(f"{path}: not a readable BREP file")
        return shape
    if ext in (".step", ".stp"):
        from OCP.STEPControl import STEPControl_Reader

        reader = STEPControl_Reader()
        kind = "STEP"
    else:
        from OCP.IGESControl import IGESControl_Reader

        reader = IGESControl_Reader()
        kind = "IGES"
    with _quiet_kernel(), _kernel_guard(f"reading the {kind} file", path):
        status = reader.ReadFile(path)
        if status != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise CADError(f"{path}: not a readable {kind} file (status {status.name})")
        reader.TransferRoots()
        shape = reader.OneShape()
    if shape.IsNull():
        raise CADError(f"{path}: the {kind} file holds no shape")
    return shape


def _source(obj) -> str | None:
    """The file name of a path input (errors about the whole shape name it), else None."""
    return os.fspath(obj) if isinstance(obj, (str, os.PathLike)) else None


def _unwrap_one(obj):
    if isinstance(obj, TopoDS_Shape):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return read_file(obj)
    # cadquery.Workplane: the shapes on its stack, or the solid of its chain
    if hasattr(obj, "vals") and hasattr(obj, "findSolid") and hasattr(obj, "newObject"):
        items = [
            v
            for v in obj.vals()
            if isinstance(getattr(v, "wrapped", None), TopoDS_Shape) or hasattr(v, "_faces")
        ]
        if not items:
            try:
                items = [obj.findSolid()]
            except ValueError as exc:
                raise CADError("the cadquery Workplane holds no shape") from exc
        return _compound([_unwrap_one(v) for v in items])
    # cadquery.Sketch keeps its faces in a Compound (as Workplane.toOCC does)
    if hasattr(obj, "_faces") and hasattr(obj, "locs") and not hasattr(obj, "wrapped"):
        return _unwrap_one(obj._faces)
    # build123d builders (BuildPart, BuildSketch, BuildLine)
    for attr in ("part", "sketch", "line"):
        if not hasattr(obj, "wrapped") and hasattr(type(obj), attr) and hasattr(obj, "_obj"):
            return _unwrap_one(getattr(obj, attr))
    if hasattr(obj, "wrapped"):
        inner = obj.wrapped
        if inner is None:
            raise CADError(f"empty {type(obj).__name__}: it wraps no shape")
        if not isinstance(inner, TopoDS_Shape):
            raise CADError(f"a {type(obj).__name__} wraps a {type(inner).__name__}, not a shape")
        return inner
    if isinstance(obj, Iterable) and not isinstance(obj, (Mapping, bytes)):
        items = list(obj)
        if not items:
            raise CADError(f"the {type(obj).__name__} of shapes is empty")
        return _compound([_unwrap_one(v) for v in items])
    raise CADError(
        f"cannot mesh a {type(obj).__name__}: give a CadQuery or build123d object, an OCP "
        "TopoDS_Shape or the path of a .step/.brep file"
    )


def _compound(shapes) -> TopoDS_Shape:
    if len(shapes) == 1:
        return shapes[0]
    comp = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp


def as_shape(obj) -> TopoDS_Shape:
    """The OCP ``TopoDS_Shape`` of any accepted CAD input.

    Accepts an OCP shape; anything with ``.wrapped`` (build123d and CadQuery
    shapes); a ``cadquery.Workplane`` (the shapes on its stack, else its
    solid) or ``cadquery.Sketch``; build123d builders; iterables of these
    (made into a compound); or the path of a STEP/IGES/BREP file.

    Raises
    ------
    CADError
        Empty or unsupported input, unreadable file.
    """
    shape = _unwrap_one(obj)
    if shape.IsNull():
        raise CADError("the shape is empty (null)")
    return shape


def _index_map(shape, kind) -> TopTools_IndexedMapOfShape:
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, kind, m)
    return m


def face_ids(shape) -> dict[int, TopoDS_Shape]:
    """Faces of ``shape`` by cadquad face id (1-based, ``TopExp.MapShapes`` order)."""
    m = _index_map(as_shape(shape), _FACE)
    return {k: TopoDS.Face(m.FindKey(k)) for k in range(1, m.Extent() + 1)}


def edge_ids(shape) -> dict[int, TopoDS_Shape]:
    """Edges of ``shape`` by cadquad edge id (1-based, ``TopExp.MapShapes`` order)."""
    m = _index_map(as_shape(shape), _EDGE)
    return {k: TopoDS.Edge(m.FindKey(k)) for k in range(1, m.Extent() + 1)}


# --------------------------------------------------------------------------------------
# sizes in model space
# --------------------------------------------------------------------------------------
class _PlaneMap:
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


def _model_sizes(sf: SizeFunction, points: np.ndarray) -> np.ndarray:
    """Sizes at model-space points ``(K, 3)``, validated like every other size call."""
    if sf.constant is not None:
        return np.full(len(points), sf.constant)
    if len(points) == 0:
        return np.zeros(0)
    return SizeFunction(sf.size, to_model=_Gather(points))(np.zeros((len(points), 2)))


def _user_size(size):
    """The user-level size spec (what a worker process rebuilds its SizeFunction from)."""
    return size.size if isinstance(size, SizeFunction) else size


# --------------------------------------------------------------------------------------
# topology: faces, wires, edge uses
# --------------------------------------------------------------------------------------
@dataclass
class _Edge:
    eid: int
    shape: object  # TopoDS_Edge, FORWARD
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


@dataclass
class _Face:
    fid: int
    shape: object  # TopoDS_Face as found in the map (with its orientation and location)
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    normal: np.ndarray
    reversed_v: bool  # our v is minus the surface's v (REVERSED face or left-handed frame)
    is_plane: bool  # a true Geom_Plane: plane coordinates are the surface (u, v)
    wires: list = field(default_factory=list)  # per wire: list of (edge id, forward?)
    area: float = 0.0
    # a curved face: its flattening (cadquad._surface) and, per wire, the edges as the
    # wire uses them (their orientation picks the pcurve: a seam has two)
    smap: SurfaceMap | None = None
    used_edges: list = field(default_factory=list)
    flip: bool = False  # its flat plane's counter-clockwise is clockwise about its normal

    def to_model(self, xy) -> np.ndarray:
        """Model-space points of the face's plane (or flat) coordinates ``(K, 2)``."""
        if self.smap is None:
            return _PlaneMap(self.origin, self.x_axis, self.y_axis)(xy)
        return _surface_points(self.shape, self.smap.uv(xy))


def _vec(p) -> np.ndarray:
    return np.array([p.X(), p.Y(), p.Z()])


def _plane_frame(face):
    """Frame of a planar face, or the reason it is not planar (or has no surface).

    A face of a mesh-only file (STEP ``TRIANGULATED_FACE``) carries a
    triangulation and no surface; every surface query would raise in OCCT.
    """
    if not BRep_Tool.IsGeometric_s(face):
        return None, _TESSELLATED
    surf = BRepAdaptor_Surface(face, False)
    stype = surf.GetType()
    is_plane = stype == GeomAbs_SurfaceType.GeomAbs_Plane
    if is_plane:
        pos = surf.Plane().Position()
    else:
        check = GeomLib_IsPlanarSurface(BRep_Tool.Surface_s(face), 1e-7)
        if not check.IsPlanar():
            name = str(stype.name).replace("GeomAbs_", "")
            return None, f"non-planar surface ({name})"
        pos = check.Plan().Position()
    origin = _vec(pos.Location())
    x_axis = _vec(pos.XDirection())
    y_axis = _vec(pos.YDirection())
    # the surface normal is du x dv of the surface itself (a left-handed gp_Ax3 or a
    # planar B-spline need not agree with the gp_Pln's "Direction")
    if is_plane:
        n_surf = np.cross(x_axis, y_axis)
    else:
        # the face's own parameter box: the surface's may be infinite (an extrusion)
        umin, umax, vmin, vmax = BRepTools.UVBounds_s(face)
        umid, vmid = 0.5 * (umin + umax), 0.5 * (vmin + vmax)
        from OCP.gp import gp_Vec

        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        surf.D1(umid, vmid, p, du, dv)
        n_surf = np.cross(_vec(du), _vec(dv))
        n_surf /= np.linalg.norm(n_surf)
    if face.Orientation() == _REVERSED:
        n_surf = -n_surf
    flip = float(np.dot(np.cross(x_axis, y_axis), n_surf)) < 0
    if flip:
        y_axis = -y_axis
    normal = np.cross(x_axis, y_axis)
    return (origin, x_axis, y_axis, normal, flip, is_plane), None


# curved faces: the flattening each is meshed in (cadquad._surface)
_REVOLVED = {
    GeomAbs_SurfaceType.GeomAbs_Cylinder: "cylinder",
    GeomAbs_SurfaceType.GeomAbs_Cone: "cone",
    GeomAbs_SurfaceType.GeomAbs_Sphere: "sphere",
    GeomAbs_SurfaceType.GeomAbs_Torus: "torus",
    GeomAbs_SurfaceType.GeomAbs_SurfaceOfRevolution: "revolution",
}
_MERIDIAN_SAMPLES = 513  # meridian table of a curved surface of revolution
_GRID = 17  # arc-length grid per direction of any other surface


def _surface_name(stype) -> str:
    return str(stype.name).replace("GeomAbs_", "").replace("Surface", "").lower() or "other"


def _axis_of(surf, stype):
    if stype == GeomAbs_SurfaceType.GeomAbs_Cylinder:
        return surf.Cylinder().Axis()
    if stype == GeomAbs_SurfaceType.GeomAbs_Cone:
        return surf.Cone().Axis()
    if stype == GeomAbs_SurfaceType.GeomAbs_Sphere:
        return surf.Sphere().Position().Axis()
    if stype == GeomAbs_SurfaceType.GeomAbs_Torus:
        return surf.Torus().Axis()
    return surf.AxeOfRevolution()


def _uv_box(face):
    """The face's parameter box and its u range.

    The tables of a flattening span exactly this box: widening it would take
    a cone's table past its apex (where the radius turns back). A pcurve end
    just outside it is clamped by the tables, an error of the pcurve's own
    tolerance.
    """
    umin, umax, vmin, vmax = BRepTools.UVBounds_s(face)
    return umin, umax, vmin, vmax, (umin, umax)


def _revolved_map(face, surf, stype, degenerate: bool):
    """The flattening of a surface of revolution, or None if its u is not a plain rotation."""
    from cadquad._surface import Conformal, Unrolled

    kind = _REVOLVED[stype]
    ax = _axis_of(surf, stype)
    origin, z_axis = _vec(ax.Location()), _vec(ax.Direction())
    u0, u1, v0, v1, u_face = _uv_box(face)
    straight = kind in ("cylinder", "cone")
    v = np.linspace(v0, v1, 2 if straight else _MERIDIAN_SAMPLES)
    pts = np.array([_vec(surf.Value(u0, float(t))) for t in v])
    d = pts - origin
    z = d @ z_axis
    radial = d - z[:, None] * z_axis
    rho = np.linalg.norm(radial, axis=1)
    far = int(np.argmax(rho))
    if rho[far] <= 0:
        return None
    x_ref = radial[far] / rho[far]
    q = _vec(surf.Value(u0 + 0.5 * math.pi, float(v[far]))) - origin
    q -= (q @ z_axis) * z_axis
    y_ref = q / np.linalg.norm(q)
    c, s = math.cos(u0), math.sin(u0)
    frame = (origin, c * x_ref - s * y_ref, s * x_ref + c * y_ref, z_axis)
    smap = (Unrolled if straight else Conformal)(kind, frame, v, rho, z, u_face)
    if degenerate and smap.layout == "strip":
        return None  # a degenerated edge off the axis: the strip would open it
    # the table is the surface only if u is a rotation of one planar meridian
    probe = np.array([[u0 + 0.3 * (u1 - u0), v0 + 0.7 * (v1 - v0)], [u1, 0.5 * (v0 + v1)]])
    got = np.array([_vec(surf.Value(float(a), float(b))) for a, b in probe])
    scale = 1.0 + float(rho.max()) + float(np.ptp(z))
    if np.abs(smap._model(probe[:, 0], probe[:, 1]) - got).max() > 1e-6 * scale:
        return None
    return smap


def _arclength_map(face, surf, stype, pole=None):
    from OCP.gp import gp_Vec

    from cadquad._surface import ArcLength, PolarArcLength

    u0, u1, v0, v1, _ = _uv_box(face)
    u, v = np.linspace(u0, u1, _GRID), np.linspace(v0, v1, _GRID)
    pts = np.zeros((_GRID, _GRID, 3))
    du, dv = np.zeros_like(pts), np.zeros_like(pts)
    p, a, b = gp_Pnt(), gp_Vec(), gp_Vec()
    for i, uu in enumerate(u.tolist()):
        for j, vv in enumerate(v.tolist()):
            surf.D1(uu, vv, p, a, b)
            pts[i, j], du[i, j], dv[i, j] = _vec(p), _vec(a), _vec(b)
    if pole:
        return PolarArcLength(_surface_name(stype), u, v, pts, du, dv, pole)
    return ArcLength(_surface_name(stype), u, v, pts, du, dv)


def _degenerated(face) -> list[np.ndarray]:
    """The pcurve ends ``(2, 2)`` of each degenerated edge of ``face`` (a pole or apex)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d
    from OCP.TopExp import TopExp_Explorer

    out = []
    exp = TopExp_Explorer(face, _EDGE)
    while exp.More():
        e = TopoDS.Edge(exp.Current())
        exp.Next()
        if BRep_Tool.Degenerated_s(e):
            c = BRepAdaptor_Curve2d(e, face)
            ends = [c.Value(t) for t in BRep_Tool.Range_s(e)]
            out.append(np.array([[p.X(), p.Y()] for p in ends]))
    return out


def _pole_side(face, ends: list[np.ndarray]):
    """Which side of the parameter box the degenerated edges lie on (``"u0"``, ...):
    None if none matters (their pcurves are points), False if no one side holds them."""
    umin, umax, vmin, vmax = BRepTools.UVBounds_s(face)
    tol = 1e-7 * (1.0 + max(umax - umin, vmax - vmin))
    # a pcurve spanning under 1 % of the box is a point (a pole at a corner of the box)
    span = np.array([umax - umin, vmax - vmin])
    lines = [e for e in ends if (np.abs(e[1] - e[0]) > 0.01 * span).any()]
    if not lines:
        return None
    sides = set()
    for e in lines:
        for name, col, val in (("u0", 0, umin), ("u1", 0, umax), ("v0", 1, vmin), ("v1", 1, vmax)):
            if np.abs(e[:, col] - val).max() <= tol:
                sides.add(name)
    return sides.pop() if len(sides) == 1 else False


def _surface_map(face):
    """The flattening of a curved face (cadquad._surface), or the reason there is none."""
    surf = BRepAdaptor_Surface(face, True)
    stype = surf.GetType()
    ends = _degenerated(face)
    smap = None
    if stype in _REVOLVED:
        smap = _revolved_map(face, surf, stype, bool(ends))
    if smap is None:
        pole = _pole_side(face, ends)
        if pole is False:
            return None, (
                f"{_surface_name(stype)} surface with degenerated edges (poles) on more than "
                "one side of its parameters: not supported"
            )
        try:
            smap = _arclength_map(face, surf, stype, pole)
        except ValueError as exc:
            return None, f"{_surface_name(stype)} surface: {exc}"
        if not np.isfinite(smap.distortion):
            return None, f"{_surface_name(stype)} surface singular on the face"
    return smap, None


def _surface_points(face, uv) -> np.ndarray:
    """Model-space points of a face's surface at parameters ``uv`` (K, 2)."""
    surf = BRepAdaptor_Surface(face, False)
    out = np.zeros((len(uv), 3))
    for k, (a, b) in enumerate(np.asarray(uv, dtype=np.float64).tolist()):
        p = surf.Value(a, b)
        out[k] = p.X(), p.Y(), p.Z()
    return out


def _surface_normals(face, uv) -> np.ndarray:
    """Unit normals at ``uv`` facing out of the face (its orientation applied)."""
    from OCP.gp import gp_Vec

    surf = BRepAdaptor_Surface(face, False)
    p, a, b = gp_Pnt(), gp_Vec(), gp_Vec()
    du, dv = np.zeros((len(uv), 3)), np.zeros((len(uv), 3))
    for k, (x, y) in enumerate(np.asarray(uv).tolist()):
        surf.D1(x, y, p, a, b)
        du[k] = a.X(), a.Y(), a.Z()
        dv[k] = b.X(), b.Y(), b.Z()
    out = np.cross(du, dv)
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)
    return -out if face.Orientation() == _REVERSED else out


def _face_wires(face, emap):
    """Per wire of ``face``: its edge uses (edge id, forward?) in walking order, and the
    edges as used (their orientation selects a seam's pcurve)."""
    with _kernel_guard("walking its wires"):
        return _walk_wires(face, emap)


def _walk_wires(face, emap):
    wires, used = [], []
    it = TopoDS_Iterator(face)
    while it.More():
        w = it.Value()
        it.Next()
        if w.ShapeType() != TopAbs_ShapeEnum.TopAbs_WIRE:
            continue
        uses, edges = [], []
        wexp = BRepTools_WireExplorer(TopoDS.Wire(w), face)
        while wexp.More():
            e = wexp.Current()
            # REVERSED: the wire walks the edge against its parameter. The edge's own
            # orientation, not the explorer's: on a closed edge (a circle, a seam) the
            # explorer cannot tell the direction from the vertices
            forward = e.Orientation() != _REVERSED
            wexp.Next()
            if BRep_Tool.Degenerated_s(e):
                continue
            uses.append((emap.FindIndex(e), forward))
            edges.append(e)
        if uses:
            wires.append(uses)
            used.append(edges)
    return wires, used


class _Model:
    """Ids and geometry of a shape's faces, edges and vertices (1-based, MapShapes order)."""

    def __init__(self, shape, source: str | None = None):
        self.shape = shape
        self.source = source  # the file read, to name in errors about the whole shape
        self.fmap = _index_map(shape, _FACE)
        self.emap = _index_map(shape, _EDGE)
        self.vmap = _index_map(shape, _VERTEX)
        if self.fmap.Extent() == 0:
            kind = shape.ShapeType().name.replace("TopAbs_", "").lower()
            raise CADError(f"the shape ({kind}) has no faces to mesh")
        self.faces: dict[int, _Face] = {}
        self.skipped: dict[int, str] = {}
        self.failed: dict[int, str] = {}  # OCCT failed on the face (errors="skip")
        self.edges: dict[int, _Edge] = {}

    def classify(self, errors: str = "raise", curved: bool = True):
        """Faces to mesh into ``faces`` (planar ones, and curved ones with their
        flattening when ``curved``), the others into ``skipped`` with the reason."""
        for fid in range(1, self.fmap.Extent() + 1):
            face = TopoDS.Face(self.fmap.FindKey(fid))
            smap = None
            try:
                with _kernel_guard("reading its surface", f"face {fid}"):
                    frame, reason = _plane_frame(face)
                    if frame is None and reason != _TESSELLATED and curved:
                        smap, reason = _surface_map(face)
                    if frame is not None or smap is not None:
                        props = GProp_GProps()
                        BRepGProp.SurfaceProperties_s(face, props)
            except CADError as exc:
                if errors == "raise":
                    raise
                self.failed[fid] = str(exc)
                continue
            if frame is None and smap is None:
                self.skipped[fid] = reason
                continue
            if smap is not None:
                zero = np.zeros(3)
                self.faces[fid] = _Face(
                    fid, face, zero, zero, zero, zero, False, False, area=props.Mass(), smap=smap
                )
                # quads counter-clockwise in the flat plane face the surface normal
                # if the flattening keeps (u, v)'s orientation
                self.faces[fid].flip = (smap.orientation() < 0) != (face.Orientation() == _REVERSED)
                continue
            origin, x_axis, y_axis, normal, flip, is_plane = frame
            self.faces[fid] = _Face(
                fid, face, origin, x_axis, y_axis, normal, flip, is_plane, area=props.Mass()
            )
        where = f"{self.source}: " if self.source else ""
        if (
            not self.faces
            and self.skipped
            and all(r == _TESSELLATED for r in self.skipped.values())
        ):
            raise CADError(
                f"{where}the shape holds no B-rep surfaces: its {len(self.skipped)} face(s) are "
                "triangulations only (a mesh-only export); cadquad meshes B-rep faces"
            )
        if not self.faces and self.failed:
            raise CADError(f"{where}no face could be meshed: {self.failed}")
        if self.skipped:
            listing = ", ".join(f"face {k}: {v}" for k, v in self.skipped.items())
            warn(f"skipped {len(self.skipped)} face(s) cadquad cannot mesh: {listing}")
        if not self.faces:
            raise CADError(
                f"{where}the shape has no face cadquad can mesh "
                f"({len(self.skipped)} face(s) skipped)"
            )

    def edge(self, eid) -> _Edge:
        if eid not in self.edges:
            e = TopoDS.Edge(self.emap.FindKey(eid).Oriented(_FORWARD))
            v1, v2 = TopoDS_Vertex(), TopoDS_Vertex()
            with _kernel_guard("reading its vertices", f"edge {eid}"):
                TopExp.Vertices_s(e, v1, v2)
            if v1.IsNull() or v2.IsNull():
                raise GeometryError(f"edge {eid} has no end vertex (an infinite curve)")
            with _kernel_guard("reading its parameter range", f"edge {eid}"):
                u1, u2 = BRep_Tool.Range_s(e)
            self.edges[eid] = _Edge(
                eid, e, self.vmap.FindIndex(v1), self.vmap.FindIndex(v2), u1, u2
            )
        return self.edges[eid]

    def vertex_point(self, vid) -> np.ndarray:
        return _vec(BRep_Tool.Pnt_s(TopoDS.Vertex(self.vmap.FindKey(vid))))


def _check_wires(model: _Model, face: _Face):
    """Raise GeometryError for an open wire (consecutive edges not sharing a vertex)."""
    ends = {e: (model.edge(e).v_first, model.edge(e).v_last) for w in face.wires for e, _ in w}
    why = open_wire(face.wires, ends)
    if why is not None:
        raise GeometryError(f"face {face.fid}: {why}")


def _wire_samples(model: _Model, wire) -> tuple[np.ndarray, np.ndarray]:
    """The arc-length samples of a wire's edges (model space) and the sizes there."""
    edges = [model.edges[e] for e, _ in wire]
    return np.concatenate([e.samples for e in edges]), np.concatenate([e.h for e in edges])


def _wires_of(faces: Mapping[int, _Face]) -> dict[int, list]:
    return {f: face.wires for f, face in faces.items()}


# --------------------------------------------------------------------------------------
# edges: sampling by arc length, counts, node placement
# --------------------------------------------------------------------------------------
def _curve_kind(curve):
    t = curve.GetType()
    if t == GeomAbs_CurveType.GeomAbs_Line:
        return "line", 1.0
    if t == GeomAbs_CurveType.GeomAbs_Circle:
        return "circle", curve.Circle().Radius()
    if (
        t == GeomAbs_CurveType.GeomAbs_BSplineCurve
        and curve.Degree() == 1
        and curve.NbPoles() == 2
        and not curve.IsRational()
    ):
        # a straight segment written as a B-spline (292 of the 372 edges of
        # kicad_shield_clip): constant speed, so arc length is linear in u
        a, b = curve.FirstParameter(), curve.LastParameter()
        chord = np.linalg.norm(_vec(curve.Value(b)) - _vec(curve.Value(a)))
        return "segment", float(chord) / (b - a)
    return "general", None


def _params_at(curve, kind, scale, u1, s_samples, u_samples, s_query):
    """Curve parameters at arc lengths ``s_query`` (exact for lines and circles).

    ``scale`` is what :func:`_sample_curve` returned: the speed of a line,
    circle or segment, or the arc-length table of another curve's sampling
    (:func:`cadquad._arclength.invert_length`; one ``GCPnts_AbscissaPoint``
    per node, as without a table, cost about 75 µs a node on B-splines).
    """
    if kind in ("line", "circle", "segment"):
        return u1 + s_query / scale
    if scale is not None:
        from cadquad._arclength import invert_length

        return invert_length(*scale, s_query)
    out = np.empty(len(s_query))
    for k, sq in enumerate(s_query):
        i = int(np.clip(np.searchsorted(s_samples, sq) - 1, 0, len(s_samples) - 2))
        guess = float(np.interp(sq, s_samples, u_samples))
        ap = GCPnts_AbscissaPoint(
            curve, float(sq - s_samples[i]), float(u_samples[i]), guess, 1e-12
        )
        if ap.IsDone():
            out[k] = ap.Parameter()
        else:  # pragma: no cover - OCCT failed to invert the length: interpolate
            out[k] = np.interp(sq, s_samples, u_samples)
    return out


def _points_at(curve, params, kind: str = "general") -> np.ndarray:
    """Points of ``curve`` at ``params``: lines, circles and one-span degree-1
    B-splines in closed form (OCCT's ``ElCLib`` formulas, vectorised: one ``Value``
    call per point cost more than the meshing of most small faces), other curves
    point by point."""
    params = np.asarray(params, dtype=np.float64)
    if kind == "line":
        line = curve.Line()
        return _vec(line.Location()) + params[:, None] * _vec(line.Direction())
    if kind == "circle":
        circ = curve.Circle()
        pos, r = circ.Position(), circ.Radius()
        return (
            _vec(pos.Location())
            + (r * np.cos(params))[:, None] * _vec(pos.XDirection())
            + (r * np.sin(params))[:, None] * _vec(pos.YDirection())
        )
    if kind == "segment":
        a, b = curve.FirstParameter(), curve.LastParameter()
        pa, pb = _vec(curve.Value(a)), _vec(curve.Value(b))
        return pa + ((params - a) / (b - a))[:, None] * (pb - pa)
    pts = [curve.Value(float(u)) for u in params]
    return np.array([(p.X(), p.Y(), p.Z()) for p in pts], dtype=np.float64).reshape(-1, 3)


def _sample_edge(edge: _Edge, sf: SizeFunction):
    """Arc-length samples of the true curve and the size there (eq. 23: h linear between)."""
    with _kernel_guard("sampling its curve", f"edge {edge.eid}"):
        return _sample_curve(edge, sf)


def _sample_curve(edge: _Edge, sf: SizeFunction):
    curve = BRepAdaptor_Curve(edge.shape)
    kind, scale = _curve_kind(curve)
    u1, u2 = edge.u_first, edge.u_last
    if kind == "line":
        length = u2 - u1
    elif kind in ("circle", "segment"):
        length = scale * (u2 - u1)
    else:
        length = GCPnts_AbscissaPoint.Length_s(curve, u1, u2, 1e-10)
    edge.length = float(length)
    if edge.length <= 0:
        raise GeometryError(f"edge {edge.eid} has zero length")

    def _uniform_abscissa(count, s):
        # what GCPnts_UniformAbscissa gives, from one table of the speed |C'(u)|
        # (cadquad._arclength): OCCT inverts the length point by point, 40-90 µs
        # a point on a B-spline, a third of a second for an edge sampled h / 4 apart
        from OCP.GeomAbs import GeomAbs_Shape
        from OCP.gp import gp_Pnt, gp_Vec

        # TColStd_Array1OfReal: the module's name for OCP 7.9 and OCP 8 alike
        from cadquad._arclength import cumulative_length, gauss_params, invert_length

        nb = curve.NbIntervals(GeomAbs_Shape.GeomAbs_CN)
        arr = TColStd_Array1OfReal(1, nb + 1)
        curve.Intervals(arr, GeomAbs_Shape.GeomAbs_CN)
        inner = [arr.Value(i) for i in range(1, nb + 2)]
        breaks = np.unique(np.clip([u1, *inner, u2], u1, u2))
        u_nodes, u_gauss = gauss_params(breaks, count)
        p, v = gp_Pnt(), gp_Vec()

        def speed(params):
            out = np.empty(len(params))
            for i, t in enumerate(params):
                curve.D1(float(t), p, v)
                out[i] = v.Magnitude()
            return out

        sp = speed(u_nodes)
        start, end = sp[:-1].copy(), sp[1:].copy()
        # at an inner break the speed may jump (a C0 knot): each side's own
        at = np.flatnonzero(np.isin(u_nodes[1:-1], breaks)) + 1
        if len(at):
            eps = 1e-9 * (u2 - u1)
            start[at] = speed(u_nodes[at] + eps)
            end[at - 1] = speed(u_nodes[at] - eps)
        s_nodes = cumulative_length(u_nodes, speed(u_gauss.ravel()).reshape(u_gauss.shape))
        if not (np.isfinite(s_nodes[-1]) and s_nodes[-1] > 0):
            return None
        # the length is GCPnts_AbscissaPoint's: the two agree to the quadrature's accuracy
        k = edge.length / s_nodes[-1]
        table["last"] = (u_nodes, s_nodes * k, start * k, end * k)
        u = invert_length(*table["last"], s)
        u[0], u[-1] = u1, u2
        return u

    table = {}  # the arc-length table of the last sampling, for _params_at

    def at(count):
        s = np.linspace(0.0, edge.length, count)
        if kind == "general":
            table["last"] = None
            u = _uniform_abscissa(count, s)
            if u is None:  # pragma: no cover - fall back to the parameter (not arc length)
                u = np.linspace(u1, u2, count)
                s = np.concatenate(
                    [
                        [0.0],
                        np.cumsum(np.linalg.norm(np.diff(_points_at(curve, u), axis=0), axis=1)),
                    ]
                )
        else:
            u = u1 + s / scale
        pts = _points_at(curve, u, kind)
        return s, u, pts, _model_sizes(sf, pts)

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
    return curve, kind, (table.get("last") if kind == "general" else scale)


def _place_edge(edge: _Edge, curve, kind, scale, model: _Model):
    s_nodes = place_by_size(edge.s, edge.h, edge.n)
    with _kernel_guard("placing its nodes", f"edge {edge.eid}"):
        params = _params_at(curve, kind, scale, edge.u_first, edge.s, edge.u, s_nodes)
        params[0], params[-1] = edge.u_first, edge.u_last
        pts = _points_at(curve, params, kind)
    # the end nodes are the vertices, shared with every other edge that meets there
    pts[0] = model.vertex_point(edge.v_first)
    pts[-1] = model.vertex_point(edge.v_last)
    edge.params, edge.points = params, pts


class _EdgeMidpoints:
    """``QuadMesh.curve_midpoints`` of CAD input: points on the CAD edges (second order).

    ``edges[eid] = (TopoDS_Edge, params)``, the edge and the curve parameter
    of each of its nodes. The point midway by arc length between nodes ``k``
    and ``k + 1`` is on the edge's own curve: at the mean parameter on lines
    and circles (arc length is linear in it there), found by
    ``GCPnts_AbscissaPoint`` on the others (ellipses, B-splines).
    """

    def __init__(self, edges):
        self.edges = edges

    def __call__(self, eid, k) -> np.ndarray:
        shape, params = self.edges[int(eid)]
        k = np.asarray(k, dtype=np.int64)
        ua, ub = params[k], params[k + 1]
        with _kernel_guard("placing mid-side nodes", f"edge {eid}"):
            curve = BRepAdaptor_Curve(shape)
            kind, _ = _curve_kind(curve)
            u = 0.5 * (ua + ub)
            if kind == "general":
                for i, (a, b) in enumerate(zip(ua.tolist(), ub.tolist())):
                    half = 0.5 * GCPnts_AbscissaPoint.Length_s(curve, a, b, 1e-10)
                    ap = GCPnts_AbscissaPoint(curve, half, a, u[i], 1e-12)
                    if ap.IsDone():
                        u[i] = ap.Parameter()
            return _points_at(curve, u)


class _SurfaceMidpoints:
    """``QuadMesh.surface_midpoints`` of CAD input: points on curved faces (second order).

    The mean of the nodes in the face's flattening (where lengths are the
    part's, up to its scale), back to ``(u, v)`` and onto the surface.
    """

    def __init__(self, faces):
        self.faces = faces  # face id -> (TopoDS_Face, SurfaceMap)

    def __call__(self, fid, uv) -> np.ndarray:
        shape, smap = self.faces[int(fid)]
        uv = np.asarray(uv, dtype=np.float64)
        flat = smap.flat(uv.reshape(-1, 2)).reshape(uv.shape).mean(axis=1)
        with _kernel_guard("placing mid-side nodes", f"face {fid}"):
            return _surface_points(shape, smap.uv(flat))


# --------------------------------------------------------------------------------------
# faces
# --------------------------------------------------------------------------------------
def _face_loops(model: _Model, face: _Face):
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


def _pcurve_uv(model, face: _Face, loop: int, params) -> np.ndarray:
    """Surface ``(u, v)`` of a loop's nodes, from the pcurves of the edges as the wire
    uses them (a seam's two uses lie on its two pcurves)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve2d

    out = np.zeros((len(params), 2))
    k = 0
    for (eid, _fwd), edge in zip(face.wires[loop], face.used_edges[loop]):
        n = len(model.edges[eid].nodes) - 1  # the use's nodes, its last one left out
        c2d = BRepAdaptor_Curve2d(edge, face.shape)
        for j in range(k, k + n):
            p = c2d.Value(float(params[j]))
            out[j] = p.X(), p.Y()
        k += n
    return out


def _orient_loops(face: _Face, loops, points, model=None):
    """Map loops to the face frame (a curved face: to its flat plane, through each
    node's pcurve); outer loop (largest area) first and CCW, holes CW."""
    frame_uv = []
    for w, (ids, _eids, params) in enumerate(loops):
        if face.smap is not None:
            frame_uv.append(face.smap.flat(_pcurve_uv(model, face, w, params)))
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


def _trsf_matrix(trsf) -> np.ndarray:
    return np.array([[trsf.Value(r, c) for c in range(1, 5)] for r in range(1, 4)])


def _relative_transform(rep_face, member_face) -> np.ndarray:
    """3 x 4 matrix taking the representative face's points onto the member's."""
    t_rep = rep_face.Location().Transformation()
    t_mem = member_face.Location().Transformation()
    return _trsf_matrix(t_mem.Multiplied(t_rep.Inverted()))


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


def _instances(model: _Model, prepared) -> dict[int, int]:
    """Member face id -> representative face id, for faces sharing a kernel face."""
    from OCP.TopLoc import TopLoc_Location

    tmap = TopTools_IndexedMapOfShape()
    first: dict[int, int] = {}
    out = {}
    for fid in sorted(prepared):
        key = tmap.Add(model.faces[fid].shape.Located(TopLoc_Location()))
        if key in first:
            out[fid] = first[key]
        else:
            first[key] = fid
    return out


def _tol(points: np.ndarray) -> float:
    return 1e-9 * (1.0 + float(np.abs(points).max())) if len(points) else 1e-9


def _transfer(model, rep_fid, fid, prepared, rep_pts2d, rep_quads, points):
    """The representative's mesh moved onto a congruent member face, or None."""
    rep, mem = model.faces[rep_fid], model.faces[fid]
    m = _relative_transform(rep.shape, mem.shape)
    rot, shift = m[:, :3], m[:, 3]
    rep_ids = np.concatenate([ids for ids, *_ in prepared[rep_fid]])
    mem_ids = np.concatenate([ids for ids, *_ in prepared[fid]])
    perm = _match(points[rep_ids] @ rot.T + shift, points[mem_ids], _tol(points))
    if perm is None:
        return None
    nb = len(rep_ids)
    inner = _PlaneMap(rep.origin, rep.x_axis, rep.y_axis)(rep_pts2d[nb:]) @ rot.T + shift
    d = inner - mem.origin
    inner_uv = np.column_stack([d @ mem.x_axis, d @ mem.y_axis])
    local = np.concatenate([perm, nb + np.arange(len(inner))])
    quads = local[rep_quads]
    if float(np.dot(rot @ rep.normal, mem.normal)) < 0:
        quads = quads[:, ::-1]  # the copy faces the other way (a REVERSED instance)
    uv = np.vstack([np.concatenate([uv for *_, uv in prepared[fid]]), inner_uv])
    return uv, np.ascontiguousarray(quads)


def _validate_loops(face: _Face, loops_uv):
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


def _mesh_face_job(job):
    """Mesh one face (runs in a worker process when an executor is given)."""
    from cadquad._face import mesh_face_loops

    fid, loops_uv, size, to_model, options = job
    try:
        # a curved face's size (a FlatSize) maps its flat plane to the model itself
        sf = SizeFunction(size, to_model=to_model)
        result = mesh_face_loops(loops_uv, sf, options=options)
        pts, quads = result[0], result[1]
        return fid, np.asarray(pts, dtype=np.float64), np.asarray(quads, dtype=np.int64), None
    except CadquadError as exc:
        return fid, None, None, exc


def _on_surface(face: _Face, loops, points, fid, pts2d, quads, exc):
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
    inner = _surface_points(face.shape, smap.uv(pts2d[nb:]))
    if face.flip:
        quads = np.ascontiguousarray(quads[:, ::-1])
    centre = pts2d[quads].mean(axis=1)
    normals = _surface_normals(face.shape, smap.uv(centre))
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


def _compacted(points, quads, boundary, faces, edge_nodes, vertex_nodes):
    """Drop nodes used by no quad (and edges / vertices of failed faces only); renumber."""
    used = np.zeros(len(points), dtype=bool)
    used[quads.ravel()] = True
    new = np.cumsum(used) - 1
    faces = {fid: dataclasses.replace(fm, nodes=new[fm.nodes]) for fid, fm in faces.items()}
    edge_nodes = {e: new[ids] for e, ids in edge_nodes.items() if used[ids].all()}
    vertex_nodes = {v: int(new[k]) for v, k in vertex_nodes.items() if used[k]}
    return points[used], new[quads], boundary[used], faces, edge_nodes, vertex_nodes


def _face_options(options: dict):
    """Flat keyword options -> the FaceOptions of cadquad._face (validated there)."""
    if "options" in options and len(options) == 1:  # an explicit FaceOptions
        return options["options"]
    from cadquad._api import face_options

    return face_options(**options) if options else None


def _face_error(fid, exc) -> CadquadError:
    cls = type(exc) if isinstance(exc, CadquadError) else GeometryError
    msg = str(exc)
    if not msg.startswith(f"face {fid}"):
        msg = f"face {fid}: {msg}"
    try:
        return cls(msg)
    except Exception:  # pragma: no cover - an error class with another signature
        return GeometryError(msg)


# --------------------------------------------------------------------------------------
# short edges, slivers and the local repair (issues 13 and 17)
# --------------------------------------------------------------------------------------
#: rounds of local repair (size halved around the trouble) before a face is reported
_REPAIR_ROUNDS = 5
#: a CAD edge shorter than this times the size caps the size around it at its length
#: (faces with an edge under 0.1 h failed 20x as often as those above 0.2 h; capping
#: up to 0.25 h also graded faces that never failed, at up to 2.5x the time)
_SHORT = 0.1
#: ... but never below this fraction of the size: a tiny CAD edge (a modelling
#: artefact far below h) is one segment beside segments of h / 32, not a cascade
_SHORT_FLOOR = 1.0 / 32.0
#: a planar face whose area is below this times h^2 is a sliver (reported)
_SLIVER = 1e-3
#: toggle cost added to the edges a repair round did not touch (keeps parity local)
_FIXED_COST = 1e3
#: trouble spots kept per face and round (each is a cap every size query evaluates)
_MOST_SPOTS = 64


def _compiled(fopt):
    """``fopt`` with the compiled kernels unless the caller chose (same quads, faster)."""
    from dataclasses import replace

    from cadquad._face import FaceOptions

    fopt = fopt or FaceOptions()
    return fopt if fopt.compiled is not None else replace(fopt, compiled=True)


def _crossings(loops_uv) -> np.ndarray:
    """Where discretized loops cross or touch themselves or each other, (K, 2)."""
    import re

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


def _valid_cad_face(face) -> bool:
    from OCP.BRepCheck import BRepCheck_Analyzer

    return bool(BRepCheck_Analyzer(face).IsValid())


def _trouble(model: _Model, face: _Face, exc, points) -> np.ndarray | None:
    """Model-space points to refine around after ``exc`` on ``face`` (K, 3), or None.

    None: refining cannot help (a CAD face whose own wire crosses itself).
    """
    to3d = face.to_model
    where = getattr(exc, "where", None)
    if where is not None and len(where):
        return to3d(np.asarray(where, dtype=np.float64)[:, :2])
    ids = np.concatenate([model.edges[e].nodes for w in face.wires for e, _ in w])
    if "self-intersecting" in str(exc):
        if not _valid_cad_face(face.shape):
            return None  # the CAD face itself crosses itself: no size can help
        spots = _crossings(
            [uv for *_, uv in _orient_loops(face, _face_loops(model, face), points, model)]
        )
        if len(spots):
            return to3d(spots)
    return points[ids]  # nothing more precise: the whole boundary of the face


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


class _Discretization:
    """The CAD edges' nodes, placed once for all faces and re-placed by the repair.

    Why one object: a face cannot change its boundary on its own (its edges
    are shared), so every size reduction goes through the model-space size
    field here, and every edge it reaches is re-sampled, re-counted (with the
    global parity restricted, as far as possible, to the re-sampled edges) and
    re-placed for every face that uses it. Old interior node ids of a
    re-placed edge are left unused (``orphans``) and compacted away at the end.
    """

    def __init__(self, model: _Model, eids, curves, mins, sf: SizeFunction, user_size):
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
        from cadquad._modelcaps import ModelCaps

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
            if (_model_sizes(self.sf, edge.samples) < edge.h * (1 - 1e-9)).any():
                self.curves[eid] = _sample_edge(edge, self.sf)
                self.lo[k], self.hi[k] = edge.samples.min(0), edge.samples.max(0)
                reached.append(eid)
        return reached

    def face_size(self, face: _Face, loops):
        """The size a face is meshed with: the user's, or the caps that reach it."""
        if self.field is None:
            return self.user_size
        if face.smap is not None:
            # the caps that reach the face's own box (it bulges out of its edges' box)
            box = Bnd_Box()
            BRepBndLib.Add_s(face.shape, box)
            near = self.field.near(_vec(box.CornerMin()), _vec(box.CornerMax()))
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
            if edge.length < _SHORT * h:
                take = edge.samples[[0, len(edge.samples) // 2, -1]]
                pts.append(take)
                vals.append(np.full(3, max(edge.length, _SHORT_FLOOR * h)))
        slivers = []
        for fid, face in self.model.faces.items():
            h = min(float(self.model.edges[e].h.min()) for w in face.wires for e, _ in w)
            if abs(face.area) < _SLIVER * h * h and _valid_cad_face(face.shape):
                slivers.append(f"face {fid} (area {face.area:.3g}, {face.area / h**2:.2g} h^2)")
        if slivers:
            warnings.warn(
                "sliver face(s) far below the element size, meshed with the fewest quads "
                "their edges allow: " + ", ".join(slivers),
                stacklevel=3,
            )
        if pts:
            self.add_caps(np.concatenate(pts), np.concatenate(vals))

    # -- counts and nodes ------------------------------------------------------
    def _uses(self):
        return incidence(_wires_of(self.model.faces), self.col)

    def counts(self, free=None) -> np.ndarray:
        """Segment counts with even faces; after a repair only ``free`` edges change if they can."""
        from cadquad._parity import face_totals, toggle_costs, toggle_edges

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
        an edge OCCT could not place nodes on (``errors="skip"``), instead of raising."""
        self.n = np.asarray(n, dtype=np.int64)
        for eid in eids:
            edge = self.model.edges[eid]
            if edge.nodes is not None:
                self.orphans += len(edge.nodes) - 2
            edge.n = int(self.n[self.col[eid]])
            try:
                _place_edge(edge, *self.curves[eid], self.model)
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
        spots = [_thin_spots(p, 0.5 * _model_sizes(self.sf, p)) for p in spots]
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
# the element-count guard
# --------------------------------------------------------------------------------------
def _estimate_elements(model: _Model, sf: SizeFunction, errors: str = "raise") -> float:
    """Estimated number of quads: integral of dA / h^2 over the planar faces.

    With ``errors="skip"`` a face OCCT cannot sample is counted at the size at its
    frame's origin (the estimate is a guard; meshing that face reports its own failure).
    """
    if sf.constant is not None:
        return sum(f.area for f in model.faces.values()) / sf.constant**2
    total = 0.0
    for face in model.faces.values():
        try:
            pts = _estimate_points(face)
        except CADError:
            if errors == "raise":
                raise
            pts = face.origin[None, :]
        h = _model_sizes(sf, pts)
        total += face.area * float(np.mean(1.0 / h**2))
    return total


def _estimate_points(face: _Face) -> np.ndarray:
    """Model-space points of a grid over the face's parameter box, those on the face."""
    with _kernel_guard("sampling it for the element estimate", f"face {face.fid}"):
        umin, umax, vmin, vmax = BRepTools.UVBounds_s(face.shape)
        g = (np.arange(_GUARD_GRID) + 0.5) / _GUARD_GRID
        uu, vv = np.meshgrid(umin + g * (umax - umin), vmin + g * (vmax - vmin))
        uu, vv = uu.ravel(), vv.ravel()
        classifier = BRepTopAdaptor_FClass2d(face.shape, 1e-9)
        inside = np.array(
            [
                classifier.Perform(gp_Pnt2d(float(a), float(b))) in (TopAbs_IN, TopAbs_ON)
                for a, b in zip(uu, vv)
            ]
        )
        if not inside.any():
            inside[:] = True
        surf = BRepAdaptor_Surface(face.shape)
        return np.array(
            [_vec(surf.Value(float(a), float(b))) for a, b in zip(uu[inside], vv[inside])]
        )


# --------------------------------------------------------------------------------------
# the entry point
# --------------------------------------------------------------------------------------
def mesh_shape(
    shape_or_path,
    size,
    *,
    errors: str = "raise",
    executor: Executor | None = None,
    workers: int | None = None,
    max_elements: int | None = 2_000_000,
    feature_angle: float | None = None,
    progress=None,
    order: int = 1,
    serendipity: bool = True,
    curved: bool = True,
    **face_options,
) -> QuadMesh:
    """Conforming all-quad mesh of the faces of a CAD shape.

    Planar faces are meshed in their plane; curved faces (cylinders, cones,
    spheres, tori, surfaces of revolution and extrusion, B-splines, offsets)
    in a flattening of their surface (:mod:`cadquad._surface`: unrolled,
    conformal or arc-length), their interior nodes put on the surface, and
    every quad checked in the surface's tangent plane. Edges are placed once
    for all faces, so the mesh of a closed solid is a closed shell.

    Parameters
    ----------
    shape_or_path
        A build123d or CadQuery object (anything with ``.wrapped``), a
        ``cadquery.Workplane`` or ``Sketch``, an OCP ``TopoDS_Shape``, an
        iterable of these, or the path of a ``.step``/``.stp``/``.iges``/``.brep`` file.
    size : float, callable, BackgroundMesh, BoundarySizes or SizeFunction
        Element size. A callable receives model-space points ``(K, 3)`` and
        returns ``(K,)`` sizes; BackgroundMesh and BoundarySizes use ``x, y``.
    errors : {"raise", "skip"}
        On a face that cannot be meshed: raise (naming the face), or list it
        in ``mesh.failed_faces`` with the reason and mesh the others (which
        stay conforming: edges are fixed before faces are meshed). A face
        is reported only after the local repair: a CAD face cannot refine
        itself (its edges belong to its neighbours too), so the size is
        halved in model space around the invalid quads or the crossing of
        its discretized boundary, the edges that reaches are re-placed for
        every face on them, and the faces whose loops changed are meshed
        again (up to ``_REPAIR_ROUNDS`` rounds; see ``_Discretization``).
    executor : concurrent.futures.Executor, optional
        Meshes the faces in parallel once their boundaries are fixed; the
        result is identical to the serial one. A process pool needs a
        picklable ``size`` (a number, a module-level function, a BackgroundMesh).
    workers : int, optional
        Shortcut for ``executor=ProcessPoolExecutor(workers)``.
    max_elements : int or None
        Raise :class:`~cadquad.TooManyElementsError` before any work when the
        estimated count ``integral of dA / h^2`` exceeds it (None: no limit).
    feature_angle : float, optional
        Accepted for symmetry with 2-D input and ignored: CAD vertices are
        always nodes and CAD edges are true curves, never resampled polylines.
    curved : bool
        Mesh curved faces too (default), or list them in ``skipped_faces``.
    progress : callable, optional
        ``progress(done, total)``: called with ``done = 0`` once the faces
        to mesh are known, then as each face is done (meshed, copied or
        failed), in the calling thread.
    **face_options
        Face options (``makeup``, ``smooth``, ``smooth_iterations``,
        ``size_weight``, ``min_jacobian``, ``weights``, ...; see
        :func:`cadquad.mesh`), passed to :func:`cadquad._face.mesh_face_loops`
        as a ``FaceOptions``.

    Returns
    -------
    QuadMesh
        Points in 3-D; ``face_ids``, ``faces``, ``edge_nodes``, ``vertex_nodes``
        keyed by the 1-based CAD ids; ``skipped_faces`` (with the reason: a
        surface no flattening fits, a tessellated face, or any curved face
        with ``curved=False``) and ``failed_faces`` (with ``errors="skip"``).

    Raises
    ------
    CADError
        Empty shape, no planar face, unreadable file.
    GeometryError
        A face with an open or self-intersecting wire (names the face).
    TooManyElementsError
        The estimate exceeds ``max_elements``.
    """
    if errors not in _ERRORS:
        raise ValueError(f"errors must be one of {list(_ERRORS)}, got {errors!r}")
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    if workers is not None and executor is not None:
        raise ValueError("give either executor= or workers=, not both")
    sf = as_size_function(_user_size(size))
    fopt = _face_options(face_options)
    shape = as_shape(shape_or_path)
    model = _Model(shape, _source(shape_or_path))
    model.classify(errors, curved=curved)

    if max_elements is not None:
        est = _estimate_elements(model, sf, errors)
        if est > max_elements:
            raise TooManyElementsError(
                f"about {est:.3g} quads estimated on {len(model.faces)} planar face(s), "
                f"more than max_elements = {max_elements}; use a larger size or raise max_elements"
            )

    failed: dict[int, str] = dict(model.failed)

    def fail(fid, exc):
        err = _face_error(fid, exc)
        if errors == "raise":
            raise err from exc
        failed[fid] = str(err)
        model.faces.pop(fid, None)

    # 1. topology of every planar face (walks the wires, checks that they close)
    for fid, face in list(model.faces.items()):
        try:
            face.wires, face.used_edges = _face_wires(face.shape, model.emap)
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
            curves[eid] = _sample_edge(model.edges[eid], sf)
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
    user_size = _user_size(size)

    # 3-4. counts, global parity and nodes; the size is first capped around CAD
    # edges far shorter than it (issue 17) and around the vertices of sliver faces
    disc = _Discretization(model, eids, curves, mins, sf, user_size)
    disc.cap_short_edges()
    # and where a planar face's loops come closer than h (cadquad._proximity)
    caps = [
        proximity_caps(*zip(*[_wire_samples(model, w) for w in f.wires]))
        for f in model.faces.values()
        if f.smap is None and len(f.wires) > 1
    ]
    if caps and sum(len(v) for _, v in caps):
        disc.add_caps(np.concatenate([p for p, _ in caps]), np.concatenate([v for _, v in caps]))

    def edge_failed(eid, exc):
        for fid in faces_using(_wires_of(model.faces), [eid]):
            fail(fid, exc)

    disc.place(disc.counts(), eids, on_error=edge_failed if errors == "skip" else None)
    if not model.faces:
        raise CADError(f"no face could be meshed: {failed}")

    # repair rounds mesh with the compiled kernels (bit-identical to the numpy
    # reference, which small faces use to spare a process loading numba): a face
    # that fails is slow to fail, and it is met again every round
    repair_opt = _compiled(fopt)
    in_repair = False

    def job(fid):
        face = model.faces[fid]
        loops_uv = [uv for *_, uv in prepared[fid]]
        fsize = disc.face_size(face, prepared[fid])
        opt = repair_opt if in_repair else fopt
        if face.smap is not None:
            return (fid, loops_uv, flat_size(fsize, face.smap), None, opt)
        return (fid, loops_uv, fsize, _PlaneMap(face.origin, face.x_axis, face.y_axis), opt)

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
    for rnd in range(_REPAIR_ROUNDS + 1):
        points = disc.point_array()
        for fid in todo:
            face = model.faces[fid]
            prepared.pop(fid, None)
            results.pop(fid, None)
            pending.pop(fid, None)
            try:
                loops = _orient_loops(face, _face_loops(model, face), points, model)
                _validate_loops(face, [uv for *_, uv in loops])
            except CadquadError as exc:
                pending[fid] = (exc, _trouble(model, face, exc, points))
                continue
            prepared[fid] = loops
        meshable = [f for f in todo if f in prepared]
        if rnd == 0:
            # Faces that are located copies of one kernel face (the top and bottom of
            # an extrusion, patterned features) get congruent meshes when the size is
            # constant: OCCT keeps one triangulation per kernel face, so attach() is
            # then exact.
            planar = {f: p for f, p in prepared.items() if model.faces[f].smap is None}
            inst = _instances(model, planar) if sf.constant is not None else {}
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
        if not pending or rnd == _REPAIR_ROUNDS:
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
    points = disc.point_array()
    next_id = len(points)
    n_boundary = len(points)
    vertex_nodes, vids = disc.vertex_nodes, disc.vids
    results = [results[fid] for fid in sorted(results)]

    # 6. assemble, in face id order (so serial and parallel runs agree bit for bit)
    all_quads, all_fids, extra, faces_out = [], [], [], {}
    for fid, pts2d, quads, exc in results:
        if exc is not None:
            fail(fid, exc)
            continue
        face = model.faces[fid]
        loops = prepared[fid]
        b_ids = np.concatenate([ids for ids, *_ in loops])
        b_eids = np.concatenate([e for _, e, _, _ in loops])
        b_par = np.concatenate([p for _, _, p, _ in loops])
        nb = len(b_ids)
        n_in = len(pts2d) - nb
        inner_ids = np.arange(next_id, next_id + n_in, dtype=np.int64)
        next_id += n_in
        local = np.concatenate([b_ids, inner_ids])
        uv = np.vstack([np.concatenate([uv for *_, uv in loops]), pts2d[nb:]])
        curved = {}
        if face.smap is None:
            extra.append(_PlaneMap(face.origin, face.x_axis, face.y_axis)(pts2d[nb:]))
        else:
            inner, quads, normals = lifted[fid]
            extra.append(inner)
            uv = face.smap.uv(uv)
            curved = dict(
                surface=face.smap.kind,
                quad_normals=normals,
                flattening=face.smap.layout,
                distortion=face.smap.distortion,
            )
        faces_out[fid] = FaceMesh(
            face_id=fid,
            nodes=local,
            quads=quads,
            uv=uv,
            edge_ids=np.concatenate([b_eids, np.full(n_in, -1)]),
            edge_params=np.concatenate([b_par, np.full(n_in, np.nan)]),
            origin=face.origin,
            x_axis=face.x_axis,
            y_axis=face.y_axis,
            normal=face.normal,
            **curved,
        )
        all_quads.append(local[quads])
        all_fids.append(np.full(len(quads), fid, dtype=np.int64))

    if not faces_out:
        raise CADError(f"no face could be meshed: {failed}")
    points = np.concatenate([points, *extra]) if extra else points
    boundary = np.zeros(len(points), dtype=bool)
    boundary[:n_boundary] = True
    quads = np.concatenate(all_quads)
    edge_nodes = {e: model.edges[e].nodes for e in eids if model.edges[e].nodes is not None}
    vertex_nodes = {v: vertex_nodes[v] for v in vids}
    if failed or disc.orphans:
        # faces that failed after their edges were placed, and edges re-placed by
        # the repair, leave nodes no quad uses
        points, quads, boundary, faces_out, edge_nodes, vertex_nodes = _compacted(
            points, quads, boundary, faces_out, edge_nodes, vertex_nodes
        )
    out = QuadMesh(
        points=points,
        quads=quads,
        face_ids=np.concatenate(all_fids),
        node_sizes=_model_sizes(sf, points),
        boundary=boundary,
        faces=faces_out,
        edge_nodes=edge_nodes,
        vertex_nodes=vertex_nodes,
        skipped_faces=dict(model.skipped),
        failed_faces=failed,
        surface_midpoints=_SurfaceMidpoints(
            {
                f: (model.faces[f].shape, model.faces[f].smap)
                for f in faces_out
                if model.faces[f].smap
            }
        ),
        curve_midpoints=_EdgeMidpoints(
            {e: (model.edges[e].shape, model.edges[e].params) for e in edge_nodes}
        ),
    )
    return out if order == 1 else out.elevated(serendipity=serendipity)


# --------------------------------------------------------------------------------------
# face-attached meshes
# --------------------------------------------------------------------------------------
def attach(shape, mesh: QuadMesh, *, edges: bool = True):
    """Write each face's quad mesh into the face's OCP triangulation.

    Every meshed face of ``shape`` (same ids as ``mesh``, so ``mesh`` must come
    from this shape) gets a ``Poly_Triangulation`` with two triangles per quad
    (split along the 0-2 diagonal) and the surface ``(u, v)`` of each node;
    with ``edges=True`` each of its edges also gets a
    ``Poly_PolygonOnTriangulation`` (the mesh's edge nodes with their curve
    parameters), so OCCT viewers draw our edges. The triangulation's
    deflection is 0 (exact for planar faces).

    Notes
    -----
    OCCT keeps one triangulation per *kernel* face. Faces that are located
    copies of one kernel face (the top and bottom of an extrusion) share it;
    :func:`mesh_shape` gives such faces congruent meshes when the size is a
    constant, and otherwise :func:`attach` writes the lowest face id's mesh
    and warns that the copies differ.

    What replaces the attached mesh: ``BRepTools.Clean`` and every modelling
    operation (a boolean, a fillet, CadQuery's ``clean()``; they make new
    faces). What keeps it: CadQuery's and build123d's ``tessellate`` and STL
    export, and ``BRepMesh_IncrementalMesh`` in general, re-mesh only faces
    without a triangulation at least as fine as asked, and ours (deflection 0)
    always is; so after :func:`attach` they return cadquad's triangles, and
    faces without a cadquad mesh (skipped, non-planar) get OCCT's.

    Returns
    -------
    The ``shape`` given (its kernel faces now carry the triangulations).
    """
    if isinstance(shape, (str, os.PathLike)):
        raise CADError("attach needs the shape object the mesh was made from, not a file path")
    occ = as_shape(shape)
    fmap = _index_map(occ, _FACE)
    emap = _index_map(occ, _EDGE)
    if mesh.faces and max(mesh.faces) > fmap.Extent():
        raise CADError(
            f"the mesh has face {max(mesh.faces)}, but the shape has {fmap.Extent()} faces; "
            "attach the mesh to the shape it was made from"
        )
    from OCP.TopLoc import TopLoc_Location

    builder = BRep_Builder()
    points = np.asarray(mesh.points)
    tmap = TopTools_IndexedMapOfShape()
    written: dict[int, int] = {}
    differ = []
    for fid in sorted(mesh.faces):
        with _kernel_guard("writing its triangulation", f"face {fid}"):
            fm = mesh.faces[fid]
            face = TopoDS.Face(fmap.FindKey(fid))
            key = tmap.Add(face.Located(TopLoc_Location()))
            if key in written:
                # OCCT stores one triangulation per kernel face: the copies show the first
                rep = mesh.faces[written[key]]
                m = _relative_transform(TopoDS.Face(fmap.FindKey(rep.face_id)), face)
                moved = points[rep.nodes] @ m[:, :3].T + m[:, 3]
                if _match(moved, points[fm.nodes], _tol(points)) is None:
                    differ.append((fid, rep.face_id))
                continue
            written[key] = fid
            loc = face.Location()
            trsf = loc.Transformation().Inverted() if not loc.IsIdentity() else None
            tris = np.concatenate([fm.quads[:, [0, 1, 2]], fm.quads[:, [0, 2, 3]]])
            if face.Orientation() == _REVERSED:
                # stored triangles follow the surface normal; consumers flip reversed faces
                tris = tris[:, [0, 2, 1]]
            curved = fm.surface != "plane"
            frame = None if curved else _plane_frame(face)[0]
            _check_on_face(fid, face, frame, points[fm.nodes], points, curved)
            has_uv = curved or (frame is not None and frame[5])
            tri = Poly_Triangulation(len(fm.nodes), len(tris), has_uv)
            for k, g in enumerate(fm.nodes, start=1):
                p = gp_Pnt(*map(float, points[g]))
                if trsf is not None:
                    p = p.Transformed(trsf)
                tri.SetNode(k, p)
            if curved:  # a curved face's uv are the surface parameters
                for k, (uu, vv) in enumerate(fm.uv.tolist()):
                    tri.SetUVNode(k + 1, gp_Pnt2d(uu, vv))
            elif has_uv:
                # our v is minus the surface's v on reversed / left-handed frames
                sign = -1.0 if frame[4] else 1.0
                d = points[fm.nodes] - frame[0]
                uu, vv = d @ frame[1], sign * (d @ frame[2])
                for k in range(len(fm.nodes)):
                    tri.SetUVNode(k + 1, gp_Pnt2d(float(uu[k]), float(vv[k])))
            for k, (a, b, c) in enumerate(tris.tolist(), start=1):
                tri.SetTriangle(k, Poly_Triangle(a + 1, b + 1, c + 1))
            tri.Deflection(0.0)
            builder.UpdateFace(face, tri)
            if not edges:
                continue
            local = {int(g): k + 1 for k, g in enumerate(fm.nodes)}
            # a seam's nodes are in the face twice (its two sides): OCCT would need
            # a polygon per side, so a seam keeps the kernel's own
            done = set()
            twice = np.unique(fm.nodes, return_counts=True)
            seam_nodes = set(twice[0][twice[1] > 1].tolist())
            from OCP.TopExp import TopExp_Explorer

            exp = TopExp_Explorer(face, _EDGE)
            while exp.More():
                e = TopoDS.Edge(exp.Current())
                exp.Next()
                eid = emap.FindIndex(e)
                if eid in done or eid not in mesh.edge_nodes:
                    continue
                done.add(eid)
                nodes = mesh.edge_nodes[eid]
                if not all(int(g) in local for g in nodes):
                    continue
                if len(nodes) > 2 and int(nodes[1]) in seam_nodes:
                    continue
                params = _edge_params(fm, eid, nodes, *BRep_Tool.Range_s(e))
                arr_n = TColStd_Array1OfInteger(1, len(nodes))
                arr_p = TColStd_Array1OfReal(1, len(nodes))
                for k, g in enumerate(nodes, start=1):
                    arr_n.SetValue(k, local[int(g)])
                    arr_p.SetValue(k, float(params[k - 1]))
                builder.UpdateEdge(e, Poly_PolygonOnTriangulation(arr_n, arr_p), tri, loc)
    if differ:
        pairs = ", ".join(f"face {a} shows face {b}'s mesh" for a, b in differ)
        warn(
            "faces sharing one kernel face (located copies) carry one OCCT triangulation, "
            f"and their meshes differ: {pairs}"
        )
    return shape


def _check_on_face(
    fid: int, face, frame, nodes: np.ndarray, points: np.ndarray, curved: bool = False
) -> None:
    """Raise if a face's mesh nodes are not on that face: the mesh came from another shape."""
    scale = float(np.ptp(points, axis=0).max()) if len(points) else 1.0
    tol = 1e-6 * scale + _tol(points)
    why = None
    if frame is None and not curved:
        why = "is not planar here"
    else:
        off = 0.0
        if not curved and len(nodes):
            off = float(np.abs((nodes - frame[0]) @ frame[3]).max())
        box = Bnd_Box()
        BRepBndLib.Add_s(face, box)
        lo, hi = _vec(box.CornerMin()), _vec(box.CornerMax())
        outside = ((nodes < lo - tol) | (nodes > hi + tol)).any(1)
        if off > tol:
            why = f"has the mesh's nodes up to {off:.3g} off its plane"
        elif outside.any():
            why = f"does not contain {int(outside.sum())} of the mesh's {len(nodes)} nodes"
    if why is not None:
        raise CADError(
            f"face {fid} of the shape {why}: attach the mesh to the shape it was made from"
        )


def _edge_params(fm: FaceMesh, eid: int, nodes, u_first: float, u_last: float) -> np.ndarray:
    """Curve parameters of an edge's nodes: the range ends, and the face's records inside."""
    sel = fm.edge_ids == eid
    byg = dict(zip(fm.nodes[sel].tolist(), fm.edge_params[sel].tolist()))
    out = np.array([byg.get(int(g), np.nan) for g in nodes], dtype=np.float64)
    out[0], out[-1] = u_first, u_last
    return out


def estimate(shape_or_path, size, *, curved: bool = True) -> dict:
    """What :func:`mesh_shape` would be asked to do, without meshing (``cadquad mesh`` prints it).

    Keys: ``faces`` (the faces it would mesh), ``skipped`` (the others), ``quads``
    (the estimate ``integral of dA / h^2`` that ``max_elements`` is checked
    against) and ``extent`` (the bounding-box sides, which tell a size in the
    wrong units at a glance).
    """
    shape = as_shape(shape_or_path)
    model = _Model(shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # mesh_shape warns about the skipped faces
        model.classify(curved=curved)
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    # corners rather than Get(): OCP 8 returns Get() as a struct it cannot convert
    lo, hi = _vec(box.CornerMin()), _vec(box.CornerMax())
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return {
        "faces": len(model.faces),
        "skipped": len(model.skipped),
        "quads": _estimate_elements(model, as_size_function(_user_size(size))),
        "extent": (x1 - x0, y1 - y0, z1 - z0),
    }


def describe(shape_or_path) -> list[dict]:
    """One dict per face, in ``TopExp.MapShapes`` order (what ``cadquad info`` prints).

    Keys: ``id`` (1-based), ``surface`` (the OCCT surface type, or
    ``Tessellated`` for a face that is only a triangulation), ``planar``,
    ``area`` (of the triangulation for a tessellated face), ``n_edges``
    (distinct edges of the face).

    Raises
    ------
    CADError
        OCCT failed on a face (the message names the face).
    """
    shape = as_shape(shape_or_path)
    out = []
    for fid, face in face_ids(shape).items():
        with _kernel_guard("describing it", f"face {fid}"):
            frame, reason = _plane_frame(face)
            layout = "plane" if frame is not None else None
            if frame is None and reason != _TESSELLATED:
                smap, reason = _surface_map(face)
                layout = None if smap is None else smap.layout
            if BRep_Tool.IsGeometric_s(face):
                stype = BRepAdaptor_Surface(face, False).GetType()
                surface = str(stype.name).replace("GeomAbs_", "")
            else:
                surface = "Tessellated"
            props = GProp_GProps()
            # a tessellated face has no surface to integrate: its triangles give the area
            BRepGProp.SurfaceProperties_s(face, props, False, surface == "Tessellated")
            emap = TopTools_IndexedMapOfShape()
            TopExp.MapShapes_s(face, _EDGE, emap)
        out.append(
            {
                "id": fid,
                "surface": surface,
                "planar": frame is not None,
                "flattening": layout,  # how it is meshed; None: skipped, for ``reason``
                "reason": None if layout else reason,
                "area": float(props.Mass()),
                "n_edges": int(emap.Extent()),
            }
        )
    return out
