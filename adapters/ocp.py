"""The OCP (OpenCascade) adapter: every import of the CAD kernel in cadquad is here.

The adapter reads the kernel; the B-rep pipeline itself (edge sampling
policy, parity, nodes, per-face jobs, repair rounds, instance transfer,
numbering and assembly) is kernel-free, in :mod:`cadquad._brep`, which
documents the protocol implemented here::

    CAD object / file --as_shape--> TopoDS_Shape
      --_Model--> faces, wires (oriented edge uses, degenerated edges left out, a
                 seam used twice), edges, vertices with 1-based ids (TopExp.MapShapes
                 order); a planar face's frame, a curved face's flattening
                 (cadquad._surface) from its surface
      --_Face--> the evaluators of a face: surface points and normals at (u, v), the
                 (u, v) of its boundary nodes on its pcurves, bounds, validity
      --_Curve--> an edge's curve: length, samples equally spaced in arc length,
                 points at given arc lengths
      --cadquad._brep.mesh_brep--> one conforming QuadMesh (shared edges share nodes)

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

import logging
import math
import os
import sys
import threading
import warnings
from collections.abc import Iterable, Mapping
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from cadquad._brep import TESSELLATED, check_faces, estimate_elements, mesh_brep
from cadquad._brepface import match_points, tolerance
from cadquad._edgenodes import BrepEdge, user_size
from cadquad._errors import CADError, CadquadError, DependencyError, GeometryError
from cadquad._face import FaceOptions
from cadquad._quadmesh import FaceMesh, QuadMesh
from cadquad._sizes import as_size_function
from cadquad._surface import SurfaceMap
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
    from OCP.TopExp import TopExp, TopExp_Explorer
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
#: why a face with no edge at all is skipped: nothing bounds it (a STEP face whose bound is
#: missing reads as a whole, infinite plane) and nothing on it could be shared
UNBOUNDED = "unbounded face: no boundary edges"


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
# --------------------------------------------------------------------------------------
# topology: faces, wires, edge uses
# --------------------------------------------------------------------------------------
@dataclass
class _Face:
    fid: int
    shape: object  # TopoDS_Face as found in the map (with its orientation and location)
    origin: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    normal: np.ndarray
    wires: list = field(default_factory=list)  # per wire: list of (edge id, forward?)
    area: float = 0.0
    # a curved face: its flattening (cadquad._surface) and, per wire, the edges as the
    # wire uses them (their orientation picks the pcurve: a seam has two)
    smap: SurfaceMap | None = None
    used_edges: list = field(default_factory=list)
    flip: bool = False  # its flat plane's counter-clockwise is clockwise about its normal

    # -- the evaluators of cadquad._brep's face protocol --------------------------
    def surface_points(self, uv) -> np.ndarray:
        return _surface_points(self.shape, uv)

    def surface_normals(self, uv) -> np.ndarray:
        return _surface_normals(self.shape, uv)

    def surface_derivatives(self, uv):
        """First derivatives ``(S_u, S_v)`` of the surface at ``uv``, each ``(K, 3)``
        (the surface's own parametrization; the face's orientation not applied)."""
        from OCP.gp import gp_Vec

        with _kernel_guard("evaluating its surface", f"face {self.fid}"):
            surf = BRepAdaptor_Surface(self.shape, False)
            p, a, b = gp_Pnt(), gp_Vec(), gp_Vec()
            du, dv = np.zeros((len(uv), 3)), np.zeros((len(uv), 3))
            for k, (x, y) in enumerate(np.asarray(uv, dtype=np.float64).tolist()):
                surf.D1(x, y, p, a, b)
                du[k] = a.X(), a.Y(), a.Z()
                dv[k] = b.X(), b.Y(), b.Z()
        return du, dv

    def project(self, points) -> np.ndarray:
        """Surface ``(u, v)`` of the surface points nearest to model ``points`` (K, 3)."""
        from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf

        with _kernel_guard("projecting points on its surface", f"face {self.fid}"):
            surf = BRep_Tool.Surface_s(self.shape)
            out = np.zeros((len(points), 2))
            for k, (x, y, z) in enumerate(np.asarray(points, dtype=np.float64).tolist()):
                proj = GeomAPI_ProjectPointOnSurf(gp_Pnt(x, y, z), surf)
                if proj.NbPoints() == 0:
                    raise CADError(f"face {self.fid}: no projection of ({x:.6g}, {y:.6g}, {z:.6g})")
                out[k] = proj.LowerDistanceParameters()
        return out

    def pcurve_uv(self, loop: int, counts, params) -> np.ndarray:
        """Surface ``(u, v)`` of a loop's nodes, from the pcurves of the edges as the wire
        uses them (a seam's two uses lie on its two pcurves)."""
        from OCP.BRepAdaptor import BRepAdaptor_Curve2d

        out = np.zeros((len(params), 2))
        k = 0
        for n, edge in zip(counts, self.used_edges[loop]):
            c2d = BRepAdaptor_Curve2d(edge, self.shape)
            for j in range(k, k + n):
                p = c2d.Value(float(params[j]))
                out[j] = p.X(), p.Y()
            k += n
        return out

    def box(self):
        box = Bnd_Box()
        BRepBndLib.Add_s(self.shape, box)
        return _vec(box.CornerMin()), _vec(box.CornerMax())

    def is_valid(self) -> bool:
        return _valid_cad_face(self.shape)

    def estimate_points(self) -> np.ndarray:
        return _estimate_points(self)


def _vec(p) -> np.ndarray:
    return np.array([p.X(), p.Y(), p.Z()])


def _plane_frame(face):
    """Frame of a planar face, or the reason it is not planar (or has no surface).

    A face of a mesh-only file (STEP ``TRIANGULATED_FACE``) carries a
    triangulation and no surface; every surface query would raise in OCCT.
    """
    if not BRep_Tool.IsGeometric_s(face):
        return None, TESSELLATED
    if not TopExp_Explorer(face, _EDGE).More():
        return None, UNBOUNDED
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
    # the table is the surface only if u is a rotation of one planar meridian; probed at
    # two of the table's own meridian samples, so that a curved meridian's interpolation
    # between samples (5e-5 of a 9.5 radius at 513 samples) is not taken for a wrong frame
    vk = (
        (v0 + 0.7 * (v1 - v0), 0.5 * (v0 + v1))  # a straight meridian: exact anywhere
        if straight
        else v[[int(0.7 * (len(v) - 1)), (len(v) - 1) // 2]]
    )
    probe = np.array([[u0 + 0.3 * (u1 - u0), vk[0]], [u1, vk[1]]])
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
        self.edges: dict[int, BrepEdge] = {}

    def classify(self, errors: str = "raise", curved: bool = True):
        """Faces to mesh into ``faces`` (planar ones, and curved ones with their
        flattening when ``curved``), the others into ``skipped`` with the reason."""
        for fid in range(1, self.fmap.Extent() + 1):
            face = TopoDS.Face(self.fmap.FindKey(fid))
            smap = None
            try:
                with _kernel_guard("reading its surface", f"face {fid}"):
                    frame, reason = _plane_frame(face)
                    if frame is None and reason not in (TESSELLATED, UNBOUNDED) and curved:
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
                    fid, face, zero, zero, zero, zero, area=props.Mass(), smap=smap
                )
                # quads counter-clockwise in the flat plane face the surface normal
                # if the flattening keeps (u, v)'s orientation
                self.faces[fid].flip = (smap.orientation() < 0) != (face.Orientation() == _REVERSED)
                continue
            origin, x_axis, y_axis, normal, _flip, _is_plane = frame
            self.faces[fid] = _Face(fid, face, origin, x_axis, y_axis, normal, area=props.Mass())
        check_faces(self)

    def edge(self, eid) -> BrepEdge:
        if eid not in self.edges:
            e = TopoDS.Edge(self.emap.FindKey(eid).Oriented(_FORWARD))
            v1, v2 = TopoDS_Vertex(), TopoDS_Vertex()
            with _kernel_guard("reading its vertices", f"edge {eid}"):
                TopExp.Vertices_s(e, v1, v2)
            if v1.IsNull() or v2.IsNull():
                raise GeometryError(f"edge {eid} has no end vertex (an infinite curve)")
            with _kernel_guard("reading its parameter range", f"edge {eid}"):
                u1, u2 = BRep_Tool.Range_s(e)
            self.edges[eid] = BrepEdge(
                eid, e, self.vmap.FindIndex(v1), self.vmap.FindIndex(v2), u1, u2
            )
        return self.edges[eid]

    def vertex_point(self, vid) -> np.ndarray:
        return _vec(BRep_Tool.Pnt_s(TopoDS.Vertex(self.vmap.FindKey(vid))))

    # -- the rest of cadquad._brep's model protocol ------------------------------
    def read_wires(self, face: _Face):
        face.wires, face.used_edges = _face_wires(face.shape, self.emap)

    def curve(self, eid) -> _Curve:
        return _Curve(self.edges[eid])

    def instances(self, fids) -> dict[int, int]:
        """Member face id -> representative face id, for faces sharing a kernel face."""
        from OCP.TopLoc import TopLoc_Location

        tmap = TopTools_IndexedMapOfShape()
        first: dict[int, int] = {}
        out = {}
        for fid in sorted(fids):
            key = tmap.Add(self.faces[fid].shape.Located(TopLoc_Location()))
            if key in first:
                out[fid] = first[key]
            else:
                first[key] = fid
        return out

    def relative_transform(self, rep_fid, fid) -> np.ndarray:
        return _relative_transform(self.faces[rep_fid].shape, self.faces[fid].shape)

    def second_order(self, fids, edge_params):
        """``QuadMesh.surface_midpoints`` and ``curve_midpoints`` of these faces and edges."""
        surface = _SurfaceMidpoints({f: (self.faces[f].shape, self.faces[f].smap) for f in fids})
        curve = _EdgeMidpoints({e: (self.edges[e].shape, p) for e, p in edge_params.items()})
        return surface, curve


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


class _Curve:
    """An edge's curve as the B-rep pipeline samples it (``cadquad._brep``: ``model.curve``).

    Lines, circles and one-span degree-1 B-splines in closed form; other curves
    through an arc-length table of the speed ``|C'(u)|`` (``cadquad._arclength``),
    kept from the last sampling for :meth:`at_lengths`.
    """

    def __init__(self, edge: BrepEdge):
        self.eid, self.u1, self.u2 = edge.eid, edge.u_first, edge.u_last
        with _kernel_guard("sampling its curve", f"edge {edge.eid}"):
            self.curve = BRepAdaptor_Curve(edge.shape)
            self.kind, self.scale = _curve_kind(self.curve)
            u1, u2 = self.u1, self.u2
            if self.kind == "line":
                length = u2 - u1
            elif self.kind in ("circle", "segment"):
                length = self.scale * (u2 - u1)
            else:
                length = GCPnts_AbscissaPoint.Length_s(self.curve, u1, u2, 1e-10)
        self.length = float(length)
        self.table = None  # the arc-length table of the last sampling (general curves)

    def samples(self, count):
        """``count`` samples equally spaced in arc length: ``(s, u, points)``."""
        with _kernel_guard("sampling its curve", f"edge {self.eid}"):
            s = np.linspace(0.0, self.length, count)
            if self.kind == "general":
                self.table = None
                u = self._uniform_abscissa(count, s)
                if u is None:  # pragma: no cover - fall back to the parameter (not arc length)
                    u = np.linspace(self.u1, self.u2, count)
                    steps = np.diff(_points_at(self.curve, u), axis=0)
                    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps, axis=1))])
            else:
                u = self.u1 + s / self.scale
            return s, u, _points_at(self.curve, u, self.kind)

    def _uniform_abscissa(self, count, s):
        # what GCPnts_UniformAbscissa gives, from one table of the speed |C'(u)|
        # (cadquad._arclength): OCCT inverts the length point by point, 40-90 µs
        # a point on a B-spline, a third of a second for an edge sampled h / 4 apart
        from OCP.GeomAbs import GeomAbs_Shape
        from OCP.gp import gp_Pnt, gp_Vec

        # TColStd_Array1OfReal: the module's name for OCP 7.9 and OCP 8 alike
        from cadquad._arclength import cumulative_length, gauss_params, invert_length

        curve, u1, u2 = self.curve, self.u1, self.u2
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
        k = self.length / s_nodes[-1]
        self.table = (u_nodes, s_nodes * k, start * k, end * k)
        u = invert_length(*self.table, s)
        u[0], u[-1] = u1, u2
        return u

    def at_lengths(self, edge: BrepEdge, s_nodes):
        """Parameters and points of the nodes at arc lengths ``s_nodes`` along ``edge``."""
        with _kernel_guard("placing its nodes", f"edge {self.eid}"):
            scale = self.table if self.kind == "general" else self.scale
            params = _params_at(self.curve, self.kind, scale, self.u1, edge.s, edge.u, s_nodes)
            params[0], params[-1] = self.u1, self.u2
            return params, _points_at(self.curve, params, self.kind)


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
def _trsf_matrix(trsf) -> np.ndarray:
    return np.array([[trsf.Value(r, c) for c in range(1, 5)] for r in range(1, 4)])


def _relative_transform(rep_face, member_face) -> np.ndarray:
    """3 x 4 matrix taking the representative face's points onto the member's."""
    t_rep = rep_face.Location().Transformation()
    t_mem = member_face.Location().Transformation()
    return _trsf_matrix(t_mem.Multiplied(t_rep.Inverted()))


def _valid_cad_face(face) -> bool:
    from OCP.BRepCheck import BRepCheck_Analyzer

    return bool(BRepCheck_Analyzer(face).IsValid())


# --------------------------------------------------------------------------------------
# the element-count guard
# --------------------------------------------------------------------------------------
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
    options: FaceOptions | None = None,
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
        again (up to ``cadquad._brep.REPAIR_ROUNDS`` rounds; see
        ``cadquad._edgenodes.Discretization``).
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
    options : FaceOptions, optional
        The face options, passed whole to :func:`cadquad._face.mesh_face_loops`
        for every face (what :func:`cadquad.mesh` gives).
    **face_options
        Or the flat face options (``makeup``, ``smooth``, ``smooth_iterations``,
        ``size_weight``, ``min_jacobian``, ``weights``, ...; angles in degrees;
        see :func:`cadquad.mesh`), made into one ``FaceOptions``.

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
    if options is not None and face_options:
        raise TypeError(f"give either options= or face options {sorted(face_options)}, not both")
    sf = as_size_function(user_size(size))
    if options is None and face_options:
        from cadquad._api import face_options as _flat_options

        options = _flat_options(**face_options)
    shape = as_shape(shape_or_path)
    model = _Model(shape, _source(shape_or_path))
    model.classify(errors, curved=curved)
    out = mesh_brep(
        model,
        sf,
        options,
        errors=errors,
        executor=executor,
        workers=workers,
        max_elements=max_elements,
        progress=progress,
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
                if match_points(moved, points[fm.nodes], tolerance(points)) is None:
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
    tol = 1e-6 * scale + tolerance(points)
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
    # the faces to mesh: an unbounded (skipped) face would make the box infinite
    for face in model.faces.values() or [None]:
        BRepBndLib.AddOptimal_s(shape if face is None else face.shape, box, False, False)
    # corners rather than Get(): OCP 8 returns Get() as a struct it cannot convert
    lo, hi = _vec(box.CornerMin()), _vec(box.CornerMax())
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return {
        "faces": len(model.faces),
        "skipped": len(model.skipped),
        "quads": estimate_elements(model, as_size_function(user_size(size))),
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
            if frame is None and reason not in (TESSELLATED, UNBOUNDED):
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
