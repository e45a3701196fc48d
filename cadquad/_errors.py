"""The one error hierarchy of cadquad.

Every error cadquad raises on purpose derives from :class:`CadquadError` and
also from the matching built-in, so ``except ValueError`` keeps working for
callers that do not know cadquad.
"""

from __future__ import annotations

__all__ = [
    "CadquadError",
    "GeometryError",
    "SizeError",
    "TooManyElementsError",
    "MeshingError",
    "DependencyError",
    "ExportError",
    "CADError",
]


class CadquadError(Exception):
    """Base class of every error raised by cadquad."""


class GeometryError(CadquadError, ValueError):
    """The input geometry is invalid (self-intersection, zero area, NaN, ...)."""


class SizeError(CadquadError, ValueError):
    """The element size is non-positive, NaN or infinite."""


class TooManyElementsError(CadquadError, ValueError):
    """The estimated element count exceeds ``max_elements``."""


class MeshingError(CadquadError, RuntimeError):
    """A meshing stage could not produce a valid all-quad mesh.

    ``where`` holds, when known, the (K, 2) plane coordinates of the nodes of
    the elements that could not be made valid, so a caller can refine there.
    """

    def __init__(self, *args, where=None):
        super().__init__(*args)
        self.where = where


class DependencyError(CadquadError, ImportError):
    """An optional dependency is missing; the message names the pip extra."""


class ExportError(CadquadError, ValueError):
    """A mesh could not be written (unknown format, bad option)."""


class CADError(CadquadError, ValueError):
    """A CAD shape or file cannot be meshed (empty, unreadable, no planar face)."""


def require(module: str, extra: str):
    """Import an optional dependency or raise :class:`DependencyError`.

    Parameters
    ----------
    module : str
        Module to import, e.g. ``"meshio"``.
    extra : str
        The cadquad extra that installs it, e.g. ``"export"``.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise DependencyError(
            f"{module} is required for this feature: pip install 'cadquad[{extra}]'"
        ) from exc
