"""Compiled kernels (optional: used when numba is installed).

Each kernel is a line-by-line transcription of its reference in
``_split.py``, ``_smooth.py`` or ``_glide.py`` (same formulas, same
evaluation order, same candidate order), so both give the same mesh;
``tests/test_kernels.py`` checks it. numba is
imported (and the kernels compiled, or loaded from numba's on-disk cache) on
the first mesh, never at ``import cadquad``. ``CADQUAD_NO_NUMBA=1`` forces
the reference implementation.
"""

from __future__ import annotations

import os

__all__ = ["get_kernels", "require_kernels"]

_KERNELS = None
_TRIED = False


def get_kernels():
    """The compiled kernels, or ``None`` when numba is missing or disabled."""
    global _KERNELS, _TRIED
    if _TRIED:
        return _KERNELS
    _TRIED = True
    if os.environ.get("CADQUAD_NO_NUMBA"):
        return None
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    from . import _kernels_nb

    _KERNELS = _kernels_nb
    return _KERNELS


def require_kernels():
    """The compiled kernels, or :class:`~cadquad.DependencyError` saying how to get them."""
    kernels = get_kernels()
    if kernels is None:
        from ._errors import DependencyError

        if os.environ.get("CADQUAD_NO_NUMBA"):
            raise DependencyError(
                "compiled=True, but CADQUAD_NO_NUMBA is set: unset it, or use compiled=None"
            )
        raise DependencyError(
            "compiled=True needs numba: pip install 'cadquad[fast]' "
            "(or use compiled=None, which falls back to the numpy reference)"
        )
    return kernels
