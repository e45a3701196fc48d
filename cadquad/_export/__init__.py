"""Writing meshes: a registry of formats, one module per format.

Each format module registers itself in one line at its foot::

    register_format("inp", [".inp"], write_inp)

and knows only :class:`~cadquad.QuadMesh`; :func:`write` knows only the
registry. Every write is atomic: the writer fills a temporary file in the
target directory, which is renamed over the target (:func:`os.replace`) only
once the writer returned, so a failed write never leaves a truncated file.

Formats
-------
========  ====================  ==============================================
name      extensions            through
========  ====================  ==============================================
inp       .inp                  cadquad (Abaqus / CalculiX input)
msh       .msh                  cadquad (Gmsh 4.1 ASCII, or 2.2)
vtu       .vtu                  meshio
vtk       .vtk                  meshio (legacy VTK)
stl       .stl                  trimesh (two triangles per quad)
ply       .ply                  trimesh
glb       .glb                  trimesh
obj       .obj                  trimesh
========  ====================  ==============================================
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import ExportError, require

__all__ = [
    "register_format",
    "formats",
    "write",
    "to_meshio",
    "to_trimesh",
    "to_skfem",
]


@dataclass(frozen=True)
class Format:
    """One registered output format."""

    name: str
    extensions: tuple[str, ...]
    writer: Callable[..., None]


_FORMATS: dict[str, Format] = {}
_BY_EXTENSION: dict[str, str] = {}


def register_format(name: str, extensions: Sequence[str], writer: Callable[..., None]) -> None:
    """Register ``writer(mesh, path, **options)`` for files ending in ``extensions``.

    The writer writes to exactly the path it is given (a temporary file next
    to the target; :func:`write` renames it), and raises on failure.
    Registering a name again replaces the earlier entry.

    Parameters
    ----------
    name : str
        Format name, used by ``write(..., file_format=name)``.
    extensions : sequence of str
        File name endings with their dot, e.g. ``[".inp"]``.
    writer : callable
        ``writer(mesh, path, **options) -> None``.
    """
    exts = tuple(e.lower() if e.startswith(".") else "." + e.lower() for e in extensions)
    old = _FORMATS.pop(name, None)
    if old is not None:
        for e in old.extensions:
            _BY_EXTENSION.pop(e, None)
    _FORMATS[name] = Format(name, exts, writer)
    for e in exts:
        _BY_EXTENSION[e] = name


def formats() -> dict[str, tuple[str, ...]]:
    """The registered formats: ``{name: extensions}``."""
    return {f.name: f.extensions for f in _FORMATS.values()}


def _format_list() -> str:
    return ", ".join(f"{n} ({', '.join(f.extensions)})" for n, f in sorted(_FORMATS.items()))


def _format_for(path: Path, file_format: str | None) -> Format:
    if file_format is not None:
        if file_format not in _FORMATS:
            raise ExportError(
                f"unknown file_format {file_format!r}; known formats: {_format_list()}"
            )
        return _FORMATS[file_format]
    name = path.name.lower()
    # longest match first, so a registered ".tar.gz"-like ending wins over ".gz"
    for ext in sorted(_BY_EXTENSION, key=len, reverse=True):
        if name.endswith(ext):
            return _FORMATS[_BY_EXTENSION[ext]]
    suffix = path.suffix or "(none)"
    raise ExportError(
        f"cannot tell the format of {str(path)!r} from its extension {suffix}; "
        f"known formats: {_format_list()}"
    )


def write(mesh, path, *, file_format: str | None = None, **options) -> None:
    """Write ``mesh`` to ``path``; the format follows the extension.

    Parameters
    ----------
    mesh : QuadMesh
        The mesh to write.
    path : str or os.PathLike
        Target file. Its directory must exist. An existing file is replaced
        only once the new one is complete.
    file_format : str, optional
        Format name (see :func:`formats`), overriding the extension.
    **options
        Passed to the format's writer, e.g. ``element_type="CPE4"`` for
        ``.inp``, ``msh_version=2.2`` for ``.msh``, ``binary=False`` for
        ``.vtu``/``.vtk``.

    Raises
    ------
    ExportError
        Unknown extension (the message lists the formats), a bad option, or
        a mesh the format cannot hold.
    DependencyError
        meshio or trimesh is missing for a format that needs it.

    Examples
    --------
    >>> import cadquad
    >>> from shapely.geometry import box
    >>> m = cadquad.mesh(box(0, 0, 2, 1), size=0.5)
    >>> cadquad.write(m, "plate.inp", element_type="CPS4")  # doctest: +SKIP
    """
    path = Path(os.fspath(path))
    fmt = _format_for(path, file_format)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ExportError(
            f"cannot write {str(path)!r}: the directory {str(directory)!r} does not exist"
        )
    # same directory, so os.replace is a rename on one file system; same
    # suffix, so libraries that sniff the extension see the real one
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=directory)
    os.close(fd)
    try:
        fmt.writer(mesh, tmp, **options)
        # mkstemp makes the file private (0600); give it the mode a plain
        # open() would (or keep the mode of the file it replaces)
        try:
            mode = os.stat(path).st_mode & 0o7777
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# -- conversions ------------------------------------------------------------


def to_meshio(mesh, *, quality: bool = True):
    """A :class:`meshio.Mesh` of ``mesh``.

    Cells: one ``"quad"`` block (``"quad8"`` or ``"quad9"`` for a
    second-order mesh, corners first: VTK_QUADRATIC_QUAD = 23 and
    VTK_BIQUADRATIC_QUAD = 28 in ``.vtu``). Cell data: ``face_id`` and, with
    ``quality=True``, the per-quad measures of :func:`cell_quality`
    (``scaled_jacobian``, ``min_angle``, ``max_angle``, ``aspect_ratio``,
    ``size_ratio``). Point data: ``node_size`` and ``boundary`` (0/1).
    """
    meshio = require("meshio", "export")
    from ._cells import cell_quality

    cell_data = {"face_id": [np.asarray(mesh.face_ids, dtype=np.int64)]}
    if quality:
        for key, val in cell_quality(mesh).items():
            cell_data[key] = [np.asarray(val, dtype=np.float64)]
    point_data = {
        "node_size": np.asarray(mesh.node_sizes, dtype=np.float64),
        "boundary": np.asarray(mesh.boundary, dtype=np.int8),
    }
    cell_type = {4: "quad", 8: "quad8", 9: "quad9"}[mesh.elements.shape[1]]
    return meshio.Mesh(
        np.asarray(mesh.points, dtype=np.float64),
        [(cell_type, np.asarray(mesh.elements, dtype=np.int64))],
        point_data=point_data,
        cell_data=cell_data,
    )


def to_trimesh(mesh):
    """A :class:`trimesh.Trimesh`, two triangles per quad.

    Each quad is cut along its shorter diagonal; triangle ``2k`` and
    ``2k + 1`` come from quad ``k``, and ``face_attributes["face_id"]``
    holds the CAD face of each triangle. Vertices are kept as given
    (``process=False``: no merging, no reordering).
    """
    trimesh = require("trimesh", "export")
    from ._cells import triangles

    tris = triangles(mesh)
    return trimesh.Trimesh(
        vertices=np.asarray(mesh.points, dtype=np.float64),
        faces=tris,
        face_attributes={"face_id": np.repeat(np.asarray(mesh.face_ids), 2)},
        process=False,
        validate=False,
    )


def to_skfem(mesh):
    """A scikit-fem ``MeshQuad`` of a planar mesh lying in a plane ``z = const``.

    Quads are handed over counter-clockwise in x-y (reversed where the face
    normal is ``-z``). Named boundaries ``EDGE<k>`` (from
    ``mesh.edge_nodes``) and subdomains ``FACE<k>`` are attached. A
    second-order mesh becomes a ``MeshQuad2`` (9-node, isoparametric with
    ``ElementQuad2``; an 8-node mesh gets the Coons centre of each quad),
    its mid-side nodes on the curves as in ``mesh``.

    Raises
    ------
    ExportError
        The mesh is not in a plane ``z = const``.
    DependencyError
        scikit-fem is missing.
    """
    skfem = require("skfem", "skfem")
    from .._order2 import linear
    from ._cells import boundary_segments, face_label, planar_elements_ccw, require_planar_z

    require_planar_z(mesh, "scikit-fem MeshQuad")
    quads = planar_elements_ccw(mesh)
    xy = np.asarray(mesh.points)[:, :2]
    if quads.shape[1] == 8:  # MeshQuad2 is the 9-node quad: add the centres
        X = xy[quads]
        centres = 0.5 * X[:, 4:8].sum(1) - 0.25 * X[:, :4].sum(1)
        quads = np.column_stack([quads, len(xy) + np.arange(len(quads))])
        xy = np.vstack([xy, centres])
    p = np.ascontiguousarray(xy.T)
    kind = skfem.MeshQuad if quads.shape[1] == 4 else skfem.MeshQuad2
    m = kind(p, np.ascontiguousarray(quads.T))
    # the facets of a MeshQuad2 are its corner pairs, as for the first-order mesh
    mesh = linear(mesh)
    # skfem numbers facets by sorted node pairs; look each edge segment up
    facets = np.sort(np.asarray(m.facets), axis=0)
    keys = {(int(a), int(b)): i for i, (a, b) in enumerate(facets.T)}
    boundaries = {}
    for eid in sorted(mesh.edge_nodes):
        seg = np.sort(boundary_segments(mesh, eid), axis=1)
        idx = [keys[(int(a), int(b))] for a, b in seg if (int(a), int(b)) in keys]
        if idx:
            boundaries[f"EDGE{eid}"] = np.asarray(idx, dtype=np.int64)
    subdomains = {}
    fids = np.asarray(mesh.face_ids)
    for fid in np.unique(fids):
        subdomains[f"FACE{face_label(int(fid))}"] = np.flatnonzero(fids == fid)
    if boundaries:
        m = m.with_boundaries(boundaries)
    if subdomains:
        m = m.with_subdomains(subdomains)
    return m


# the format modules register themselves on import; they need the names above
from . import _inp, _meshio_formats, _msh, _trimesh_formats  # noqa: E402, F401
