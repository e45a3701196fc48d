"""cadquad: all-quadrilateral meshes on planar faces (Sarrate & Huerta, 2000).

>>> import cadquad
>>> from shapely.geometry import box
>>> mesh = cadquad.mesh(box(0, 0, 1, 1), size=0.25)
>>> mesh.quads.shape
(16, 4)
"""

from ._api import mesh
from ._errors import (
    CADError,
    CadquadError,
    DependencyError,
    ExportError,
    GeometryError,
    MeshingError,
    SizeError,
    TooManyElementsError,
)
from ._quadmesh import FaceMesh, QuadMesh
from ._quality import quality
from ._shell import ShellReport, check_shell
from ._sizes import BackgroundMesh, BoundarySizes

__version__ = "0.1.0"


def write(mesh: QuadMesh, path, **options) -> None:
    """Write ``mesh`` to ``path``; the format follows the extension.

    See :mod:`cadquad._export` for formats and options.
    """
    from ._export import write as _write

    _write(mesh, path, **options)


def plot(mesh: QuadMesh, **options):
    """Draw ``mesh`` with matplotlib (headless); see :func:`cadquad._plot.plot`."""
    from ._plot import plot as _plot

    return _plot(mesh, **options)


__all__ = [
    "mesh",
    "quality",
    "check_shell",
    "ShellReport",
    "write",
    "plot",
    "QuadMesh",
    "FaceMesh",
    "BoundarySizes",
    "BackgroundMesh",
    "CadquadError",
    "GeometryError",
    "SizeError",
    "TooManyElementsError",
    "MeshingError",
    "DependencyError",
    "ExportError",
    "CADError",
    "__version__",
]
