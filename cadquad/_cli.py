"""The ``cadquad`` command line: ``cadquad mesh`` and ``cadquad info``.

Input files
-----------
``.step`` / ``.stp`` / ``.brep`` / ``.brp``
    CAD models; every face is meshed, planar and curved (``--planar-only``: the
    planar ones); needs ``cadquad[cadquery]`` or another OCP install.
``.geojson`` / ``.json``
    A GeoJSON ``Polygon`` or ``MultiPolygon`` geometry, a ``Feature`` holding
    one, a ``FeatureCollection`` or a ``GeometryCollection`` (every polygon in
    it is meshed as one part); read with :func:`shapely.geometry.shape`.
    Coordinates are taken as plane x, y.
``.wkt``
    A polygon or multipolygon in well-known text.

Size field files (``--size-field``)
-----------------------------------
``.npz``
    A background mesh: arrays ``points`` (P, 2), ``triangles`` (T, 3) integer
    node indices and ``sizes`` (P,), becoming :class:`cadquad.BackgroundMesh`
    (sizes interpolated linearly inside each triangle).
``.csv`` / ``.txt``
    Rows ``x, y, h`` (or ``x, y, z, h``), comma or white-space separated, an
    optional header line and ``#`` comments; the sizes ``h`` at those points
    become :class:`cadquad.BoundarySizes` (interpolated by inverse distance
    squared).

What ``cadquad mesh`` says on stderr (nothing with ``-q``): first the
estimate (faces, bounding box, estimated quads), before any meshing, so that
a size in the wrong units shows at once; then progress (a tqdm bar on a
terminal, otherwise a plain line every ``PROGRESS_EVERY`` seconds); then the
library's warnings and a summary. Above ``CLI_MAX_ELEMENTS`` (500,000)
estimated quads it stops before meshing unless ``--max-elements`` is given.

Exit status: 0 on success, 2 for bad usage, 1 when meshing or reading fails
(the message ``cadquad: error: ...`` on stderr; ``--debug`` adds the
traceback).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

__all__ = ["main", "read_polygons", "read_size_field"]

log = logging.getLogger("cadquad")

CAD_SUFFIXES = (".step", ".stp", ".brep", ".brp")
GEOJSON_SUFFIXES = (".geojson", ".json")


# -- reading inputs -----------------------------------------------------------


def _polygons_of(geom, where: str) -> list:
    from shapely.geometry import MultiPolygon, Polygon

    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    if hasattr(geom, "geoms"):  # GeometryCollection
        out = []
        for g in geom.geoms:
            out += _polygons_of(g, where)
        return out
    from ._errors import GeometryError

    raise GeometryError(f"{where}: expected polygons, got a {geom.geom_type}")


def read_polygons(path):
    """A shapely Polygon or MultiPolygon from a GeoJSON or WKT file.

    GeoJSON: a Polygon/MultiPolygon geometry, a Feature, a FeatureCollection
    or a GeometryCollection; every polygon found becomes one part.

    Raises
    ------
    GeometryError
        The file holds no polygon, or something that is not polygonal.
    """
    import shapely
    import shapely.geometry
    from shapely.geometry import MultiPolygon

    from ._errors import GeometryError

    path = Path(path)
    text = path.read_text(encoding="utf-8")
    name = path.name
    parts = []
    if path.suffix.lower() == ".wkt":
        try:
            parts = _polygons_of(shapely.from_wkt(text.strip()), name)
        except shapely.errors.ShapelyError as exc:
            raise GeometryError(f"{name}: not valid WKT: {exc}") from exc
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GeometryError(f"{name}: not valid JSON: {exc}") from exc
        if not isinstance(data, dict) or "type" not in data:
            raise GeometryError(f"{name}: not a GeoJSON object (no 'type')")
        if data["type"] == "FeatureCollection":
            geoms = [f.get("geometry") for f in data.get("features", [])]
        elif data["type"] == "Feature":
            geoms = [data.get("geometry")]
        else:
            geoms = [data]
        for k, g in enumerate(geoms):
            if g is None:
                continue
            where = f"{name} feature {k}" if len(geoms) > 1 else name
            try:
                shp = shapely.geometry.shape(g)
            except Exception as exc:  # shapely raises several types for bad GeoJSON
                raise GeometryError(f"{where}: not a GeoJSON geometry: {exc}") from exc
            parts += _polygons_of(shp, where)
    if not parts:
        raise GeometryError(f"{name} holds no polygon")
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def read_size_field(path):
    """A size field from ``.npz`` (background mesh) or ``.csv`` (points with sizes).

    See the module docstring for the formats.
    """
    from ._errors import SizeError
    from ._sizes import BackgroundMesh, BoundarySizes

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path) as data:
            missing = [k for k in ("points", "triangles", "sizes") if k not in data]
            if missing:
                raise SizeError(
                    f"{path.name} lacks the array(s) {', '.join(missing)}; a background mesh "
                    "needs points (P, 2), triangles (T, 3) and sizes (P,)"
                )
            return BackgroundMesh(data["points"], data["triangles"], data["sizes"])
    if suffix in (".csv", ".txt"):
        rows = []
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            fields = line.replace(",", " ").split()
            try:
                rows.append([float(f) for f in fields])
            except ValueError:
                if not rows:
                    continue  # header lines before the data
                raise SizeError(f"{path.name} line {lineno}: not numbers: {line!r}") from None
        widths = {len(r) for r in rows}
        if not rows or len(widths) != 1 or widths.pop() not in (3, 4):
            raise SizeError(
                f"{path.name}: expected rows of x, y, h (or x, y, z, h), "
                f"got {len(rows)} rows with {sorted({len(r) for r in rows})} columns"
            )
        arr = np.asarray(rows)
        return BoundarySizes(arr[:, :-1], arr[:, -1])
    raise SizeError(
        f"cannot read the size field {path.name}: use .npz (points, triangles, sizes) "
        "or .csv (x, y, h rows)"
    )


def _read_geometry(path: str):
    from ._errors import CADError

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no such file: {path}")
    suffix = p.suffix.lower()
    if suffix in CAD_SUFFIXES:
        return str(p), True
    if suffix in GEOJSON_SUFFIXES or suffix == ".wkt":
        return read_polygons(p), False
    raise CADError(
        f"cannot tell what {p.name} is from its extension; give a CAD file "
        f"({', '.join(CAD_SUFFIXES)}), GeoJSON ({', '.join(GEOJSON_SUFFIXES)}) or .wkt"
    )


# -- progress -----------------------------------------------------------------


#: seconds between the plain progress lines when stderr is not a terminal
PROGRESS_EVERY = 5.0
#: above this many estimated quads the command stops unless --max-elements is given:
#: a size typed in the wrong units (0.1 for 0.1 mm on a part drawn in mm) asks for millions
CLI_MAX_ELEMENTS = 500_000


class Progress:
    """The ``progress(done, total)`` callback of :func:`cadquad.mesh`, shown on stderr.

    With a tqdm ``bar`` (stderr is a terminal) it moves the bar. Without one
    (stderr is a pipe or a log file, where a bar would be noise) it prints a
    plain line every ``every`` seconds, from a heartbeat thread too, so that
    one large face that takes minutes still shows that the run is alive.
    """

    def __init__(self, unit: str, bar=None, every: float | None = None, stream=None):
        self.unit, self.bar = unit, bar
        self.every = PROGRESS_EVERY if every is None else every
        self.stream = stream if stream is not None else sys.stderr
        self.start = self.last = time.monotonic()
        self.done, self.total = 0, None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if bar is None:
            self._thread = threading.Thread(target=self._beat, name="cadquad-progress", daemon=True)
            self._thread.start()

    def __call__(self, done: int, total: int) -> None:
        with self._lock:
            if self.bar is not None:
                if getattr(self.bar, "total", None) != total:
                    self.bar.total = total
                self.bar.update(done - self.done)
            self.done, self.total = done, total
            if self.bar is None and time.monotonic() - self.last >= self.every:
                self._line()

    def _line(self) -> None:
        now = time.monotonic()
        what = (
            "preparing the faces"
            if self.total is None
            else f"meshed {self.done}/{self.total} {self.unit}"
        )
        print(f"cadquad: {what}, {now - self.start:.0f} s", file=self.stream, flush=True)
        self.last = now

    def _beat(self) -> None:
        while not self._stop.wait(max(self.every, 0.1)):
            with self._lock:
                if time.monotonic() - self.last >= self.every:
                    self._line()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.bar is not None:
            self.bar.close()


def _progress_bar(enabled: bool, unit: str = "faces"):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(unit=f" {unit}", desc="meshing", file=sys.stderr, leave=False)


def _extent(sides) -> str:
    return " x ".join(f"{v:.4g}" for v in sides if v > 0) or "0"


# -- commands -----------------------------------------------------------------


def _quality_table(mesh) -> str:
    from ._quality import quality

    fids = sorted(int(f) for f in np.unique(np.asarray(mesh.face_ids)))
    head = ("face", "quads", "SJ min", "SJ mean", "angle min", "angle max", "inverted", "edge/h ok")
    rows = []

    def row(label, rep):
        ok = rep.size_in_range
        return (
            label,
            str(rep.n_quads),
            f"{rep.sj_min:.3f}",
            f"{rep.sj_mean:.3f}",
            f"{rep.angle_min:.1f}",
            f"{rep.angle_max:.1f}",
            str(rep.inverted),
            "-" if not math.isfinite(ok) else f"{100 * ok:.1f} %",
        )

    if len(fids) > 1:
        for f in fids:
            rows.append(row(str(f), quality(mesh, face_id=f)))
    rows.append(row("total", quality(mesh)))
    widths = [max(len(h), *(len(r[k]) for r in rows)) for k, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    for title, faces in (("skipped", mesh.skipped_faces), ("failed", mesh.failed_faces)):
        for f, why in sorted(faces.items()):
            lines.append(f"face {f} {title}: {why}")
    return "\n".join(lines)


def _cmd_mesh(args, parser) -> int:
    import cadquad

    from ._api import estimate
    from ._errors import ExportError, TooManyElementsError
    from ._export import _format_for

    if args.output is None and args.png is None and not args.report:
        parser.error("nothing to do: give -o OUT, --png PNG or --report")
    if args.size is None and args.size_field is None:
        parser.error("give --size H or --size-field FILE")
    write_opts = {}
    for out in (args.output, args.png):
        # fail before meshing, not after
        if out is not None and not Path(out).resolve().parent.is_dir():
            raise ExportError(f"cannot write {out!r}: its directory does not exist")
    if args.output is not None:
        fmt = _format_for(Path(args.output), None)
        if args.element_type is not None:
            if fmt.name != "inp":
                parser.error("--element-type applies to .inp output only")
            write_opts["element_type"] = args.element_type
        if args.msh_version is not None:
            if fmt.name != "msh":
                parser.error("--msh-version applies to .msh output only")
            write_opts["msh_version"] = args.msh_version

    geometry, is_cad = _read_geometry(args.input)
    if is_cad:
        from .adapters import ocp

        geometry = ocp.read_file(geometry)  # once, for the estimate and the mesh
    size = read_size_field(args.size_field) if args.size_field else args.size
    limit = args.max_elements if args.max_elements is not None else CLI_MAX_ELEMENTS
    options = {"errors": args.errors, "max_elements": limit}
    if args.order == 2:
        options["order"] = 2
    if args.planar_only:
        options["curved"] = False
    if args.feature_angle is not None:
        options["feature_angle"] = args.feature_angle
    if args.workers is not None:
        options["workers"] = args.workers

    # say what is about to happen before it happens: a size in the wrong units
    # shows here as millions of quads, not as minutes of silence
    est = estimate(geometry, size, curved=not args.planar_only)
    unit = "faces" if is_cad else "polygons"
    n = est["faces"]
    at = f"size {args.size:g}" if args.size_field is None else f"the sizes of {args.size_field}"
    skipped = f" ({est['skipped']} skipped)" if est["skipped"] else ""
    if not args.quiet:
        print(
            f"cadquad: {Path(args.input).name}: {n} {unit if n != 1 else unit[:-1]}{skipped}, "
            f"{_extent(est['extent'])}; about {est['quads']:,.0f} quads at {at}",
            file=sys.stderr,
        )
    if est["quads"] > limit:
        if args.max_elements is None:
            raise TooManyElementsError(
                f"about {est['quads']:,.0f} quads estimated at {at} on a model of "
                f"{_extent(est['extent'])}, more than {CLI_MAX_ELEMENTS:,} (is the size in the "
                f"model's units?); give --max-elements {math.ceil(est['quads']):d} or more "
                "to mesh it anyway"
            )
        raise TooManyElementsError(
            f"about {est['quads']:,.0f} quads estimated at {at}, more than --max-elements "
            f"{limit:,}; use a larger size or raise --max-elements"
        )

    bar = _progress_bar(sys.stderr.isatty(), unit) if not args.quiet else None
    progress = None if args.quiet else Progress(unit, bar)
    try:
        # the library warns (skipped non-planar faces, ...); a command says it in one line
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mesh = cadquad.mesh(geometry, size, progress=progress, **options)
    finally:
        if progress is not None:
            progress.close()
    if not args.quiet:
        for w in caught:
            print(f"cadquad: warning: {w.message}", file=sys.stderr)
    log.info("%s", mesh)

    if args.output is not None:
        cadquad.write(mesh, args.output, **write_opts)
    if args.png is not None:
        cadquad.plot(mesh, color_by=args.color_by, path=args.png)
    if args.report:
        print(_quality_table(mesh))
    if not args.quiet:
        faces = len(np.unique(np.asarray(mesh.face_ids)))
        dest = f" -> {args.output}" if args.output else ""
        left = [
            f"{len(d)} {what}"
            for what, d in (("skipped", mesh.skipped_faces), ("failed", mesh.failed_faces))
            if d
        ]
        extra = f" ({', '.join(left)})" if left else ""
        print(
            f"{mesh.n_quads} quads, {mesh.n_points} nodes on {faces} face(s){extra}{dest}",
            file=sys.stderr,
        )
    return 0


def _describe_polygons(geometry) -> list[dict]:
    from shapely.geometry import MultiPolygon

    from ._boundary import corner_indices

    parts = list(geometry.geoms) if isinstance(geometry, MultiPolygon) else [geometry]
    out = []
    for k, poly in enumerate(parts, start=1):
        n_edges = 0
        for ring in [poly.exterior, *poly.interiors]:
            X = np.asarray(ring.coords)[:-1, :2]
            n_edges += max(1, len(corner_indices(X, math.radians(30.0))))
        out.append(
            {"id": k, "surface": "plane", "planar": True, "area": poly.area, "n_edges": n_edges}
        )
    return out


def _cmd_info(args, parser) -> int:
    from ._errors import DependencyError

    geometry, is_cad = _read_geometry(args.input)
    if is_cad:
        try:
            from .adapters import ocp
        except DependencyError:
            raise  # it says whether OCP is missing or which import failed, and why
        except ImportError as exc:
            raise DependencyError(
                f"reading CAD files needs OCP: pip install 'cadquad[cadquery]' ({exc})"
            ) from exc
        describe = getattr(ocp, "describe", None)
        if describe is None:
            raise DependencyError(
                "this cadquad's CAD adapter has no describe(); cadquad info cannot list CAD faces"
            )
        faces = list(describe(geometry))
    else:
        faces = _describe_polygons(geometry)

    head = ["face", "surface", "planar", "area", "edges", "meshed as"]
    if args.size is not None:
        head.append(f"quads @ h={args.size:g}")
    rows = []
    total_area = mesh_area = 0.0
    total_quads = 0.0
    for f in faces:
        planar = bool(f.get("planar"))
        layout = f.get("flattening", "plane" if planar else None)
        area = float(f.get("area", float("nan")))
        r = [
            str(f.get("id")),
            str(f.get("surface", "?")),
            "yes" if planar else "no",
            f"{area:.6g}",
            str(f.get("n_edges", "?")),
            layout or "(skipped)",
        ]
        if planar:
            total_area += area
        if layout:
            mesh_area += area
        if args.size is not None:
            est = area / args.size**2 if layout else 0.0
            total_quads += est
            r.append(f"~{est:,.0f}" if layout else "(skipped)")
        rows.append(r)
    widths = [
        max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(head)
    ]
    print("  ".join(h.rjust(w) for h, w in zip(head, widths)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)))
    n_planar = sum(1 for f in faces if f.get("planar"))
    n_mesh = sum(1 for f in faces if f.get("flattening", "plane" if f.get("planar") else None))
    summary = f"{len(faces)} face(s), {n_planar} planar, planar area {total_area:.6g}"
    if n_mesh != n_planar:
        summary += f"; {n_mesh} to mesh, area {mesh_area:.6g}"
    if args.size is not None:
        summary += f", about {total_quads:,.0f} quads at size {args.size:g}"
    print(summary)
    return 0


# -- parser -------------------------------------------------------------------


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text}")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return v


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from ._export._inp import ELEMENT_TYPES

    parser = argparse.ArgumentParser(
        prog="cadquad",
        description="All-quadrilateral meshes of CAD faces (planar and curved) and polygons.",
    )
    parser.add_argument("--version", action="version", version=f"cadquad {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug", action="store_true", help="log what happens and show tracebacks of errors"
    )

    m = sub.add_parser(
        "mesh",
        parents=[common],
        help="mesh a STEP/BREP file or a polygon file",
        description="Mesh every face of a STEP/BREP model, or the polygons of a "
        "GeoJSON/WKT file, and write the mesh (format from the extension of -o).",
    )
    m.add_argument("input", help="a .step/.stp/.brep/.brp, .geojson/.json or .wkt file")
    m.add_argument("--size", type=_positive_float, metavar="H", help="element size")
    m.add_argument(
        "--size-field",
        metavar="FILE",
        help="size field: .npz background mesh (points, triangles, sizes) or "
        ".csv of x, y, h rows; replaces --size",
    )
    m.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        help="mesh file: .inp, .msh, .vtu, .vtk, .stl, .ply, .glb, .obj",
    )
    m.add_argument("--png", metavar="PNG", help="also draw the mesh into this picture")
    m.add_argument(
        "--color-by",
        default="scaled_jacobian",
        choices=["scaled_jacobian", "size_ratio", "face", "none"],
        help="colouring of --png (default: scaled_jacobian)",
    )
    m.add_argument(
        "--element-type",
        choices=list(ELEMENT_TYPES),
        type=str.upper,
        help=".inp element type (default: CPS4 for one planar face in z = const, S4 otherwise; "
        "CPS8 and S8R with --order 2)",
    )
    m.add_argument(
        "--order",
        type=int,
        choices=[1, 2],
        default=1,
        help="2: 8-node quads, mid-side nodes on the true curves (default 1)",
    )
    m.add_argument(
        "--planar-only",
        action="store_true",
        help="CAD input: mesh the planar faces only (curved ones are listed as skipped)",
    )
    m.add_argument("--msh-version", choices=["4.1", "2.2"], help=".msh version (default 4.1)")
    m.add_argument(
        "--report", action="store_true", help="print the quality table (per face and total)"
    )
    m.add_argument(
        "--workers", type=_positive_int, metavar="N", help="mesh faces in N parallel workers"
    )
    m.add_argument(
        "--errors",
        choices=["raise", "skip"],
        default="raise",
        help="on a face that fails: stop (raise, default) or skip it",
    )
    m.add_argument(
        "--max-elements",
        type=_positive_int,
        metavar="N",
        help=f"refuse sizes asking for more quads than this (default {CLI_MAX_ELEMENTS}: "
        "a larger mesh needs it given)",
    )
    m.add_argument(
        "--feature-angle",
        type=float,
        metavar="DEG",
        help="boundary turns sharper than this are corners (default 30)",
    )
    m.add_argument(
        "-q", "--quiet", action="store_true", help="print no estimate, no progress, no summary"
    )
    m.set_defaults(func=_cmd_mesh, subparser=m)

    i = sub.add_parser(
        "info",
        parents=[common],
        help="list the faces of a model",
        description="List the faces of a STEP/BREP model (or the parts of a polygon file): "
        "surface type, planar or not, area, number of edges, how it is meshed (its "
        "flattening, or why it is skipped), and the estimated quad "
        "count for --size.",
    )
    i.add_argument("input", help="a .step/.stp/.brep/.brp, .geojson/.json or .wkt file")
    i.add_argument(
        "--size",
        type=_positive_float,
        metavar="H",
        help="estimate the quad count (area / H^2) for this size",
    )
    i.set_defaults(func=_cmd_info, subparser=i)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 error, 2 usage)."""
    from ._errors import CadquadError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (status 2)
        return int(exc.code or 0)
    if getattr(args, "color_by", None) == "none":
        args.color_by = None
    # the library only logs; the command shows cadquad's warnings (all with --debug)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("cadquad: %(levelname)s: %(message)s"))
    old_level = log.level
    log.addHandler(handler)
    log.setLevel(logging.DEBUG if args.debug else logging.WARNING)
    try:
        return args.func(args, args.subparser)
    except SystemExit as exc:  # parser.error() inside a command
        return int(exc.code or 0)
    except (CadquadError, OSError) as exc:
        if args.debug:
            traceback.print_exc()
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"cadquad: error: {msg}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cadquad: interrupted", file=sys.stderr)
        return 130
    finally:
        log.removeHandler(handler)
        log.setLevel(old_level)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
