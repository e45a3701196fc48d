"""Warnings that point at the user's line, not at cadquad's.

A warning raised deep inside cadquad (the skipped faces of a CAD model, found
three or four calls below ``cadquad.mesh`` or ``Workplane.quadmesh``) is
useful only if its file and line are where the user called cadquad. A fixed
``stacklevel`` is wrong for every entry point but one, so the level is
computed: the first frame whose module is not part of the ``cadquad``
package (``cadquad.adapters`` included). Python 3.12 does this itself with
``skip_file_prefixes``; the frame walk is the fallback for 3.10-3.11.
"""

from __future__ import annotations

import os
import sys
import warnings

__all__ = ["warn"]

_PACKAGE = __name__.partition(".")[0]


def _ours(module: str) -> bool:
    return module == _PACKAGE or module.startswith(_PACKAGE + ".")


def _prefixes() -> tuple[str, ...]:
    # cadquad.adapters may live outside cadquad/ (setuptools package-dir)
    dirs = {os.path.dirname(os.path.abspath(__file__))}
    adapters = sys.modules.get(f"{_PACKAGE}.adapters")
    if adapters is not None and getattr(adapters, "__file__", None):
        dirs.add(os.path.dirname(os.path.abspath(adapters.__file__)))
    return tuple(d + os.sep for d in sorted(dirs))


def _stacklevel() -> int:
    """``stacklevel`` for a ``warnings.warn`` in :func:`warn`: the first frame outside cadquad."""
    frame = sys._getframe(2)  # the caller of warn()
    level = 2
    while frame is not None and _ours(frame.f_globals.get("__name__", "")):
        frame = frame.f_back
        level += 1
    return level


def warn(message: str, category: type[Warning] = UserWarning) -> None:
    """``warnings.warn`` attributed to the first caller outside cadquad."""
    if sys.version_info >= (3, 12):
        warnings.warn(message, category, skip_file_prefixes=_prefixes())
    else:
        warnings.warn(message, category, stacklevel=_stacklevel())
