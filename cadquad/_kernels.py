"""Compiled kernels (optional: used when numba is installed).

Each kernel is a line-by-line transcription of its reference in
``_split.py``, ``_smooth.py``, ``_glide.py`` or ``_lookahead.py`` (same
formulas, same evaluation order, same candidate order), so both give the
same mesh;
``tests/test_kernels.py`` checks it. numba is imported (and the kernels
compiled, or loaded from numba's on-disk cache) on the first mesh that
wants them, never at ``import cadquad``. ``CADQUAD_NO_NUMBA=1`` forces the
reference implementation.

Two ways in:

* :func:`get_kernels` loads the kernels in this process, compiling them if
  numba's cache is cold (``compiled=True``, and the tests of equality).
* :func:`auto_kernels` is the automatic choice (``compiled=None``). The
  kernels are worth loading (about a second: numba's import and its cache)
  once a process has meshed a few hundred boundary nodes; below that the
  numpy reference is quicker. With a *cold* cache (a fresh install), compiling
  them takes 30-60 s of CPU, which would make a newcomer's first mesh wait for
  a minute in silence. So instead the kernels are compiled by a background
  process (``python -m cadquad._warmup``, detached, so it finishes even if this
  process ends first and the next run finds a warm cache), the user is told so
  once, through the ``cadquad`` logger at WARNING level, and meshing goes on
  with the bit-identical numpy reference until that process is done; the
  next face then loads the cached kernels.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys

__all__ = ["get_kernels", "require_kernels", "auto_kernels", "cache_is_warm"]

log = logging.getLogger("cadquad")

_KERNELS = None
_TRIED = False
_WARMUP: subprocess.Popen | None = None
_WORK = 0  # boundary nodes meshed by this process with compiled=None

#: what compiling the kernels cost, measured (the user is told it when it starts)
COMPILE_TIME = "58 s on one core of a 2-core Xeon"
#: boundary nodes after which loading the kernels pays for itself
_LOAD_AFTER = 200
#: the kernels whose cache index tells whether the cache is warm
_PUBLIC = (
    "split_run",
    "best_split",
    "six_choice",
    "smooth_iterations",
    "swap_pass",
    "lookahead",
    "glide",
    "segments_blocked",
    "shepard",
    "shepard_sums",
    "shepard_level",
    "shepard_refine",
    "shepard_charges",
    "locate_linear",
    "minmax_sweep",
    "minmax_smooth",
    "worst_corner",
    "color_rounds",
    "count_anneal",
    "count_beam",
    "polish_geometry",
    "polish_squares",
    "polish_gradient",
)


def _disabled() -> bool:
    return bool(os.environ.get("CADQUAD_NO_NUMBA"))


def _numba_installed() -> bool:
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def get_kernels():
    """The compiled kernels, or ``None`` when numba is missing or disabled."""
    global _KERNELS, _TRIED
    if _TRIED:
        return _KERNELS
    _TRIED = True
    if _disabled():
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


def cache_is_warm() -> bool:
    """Whether numba's on-disk cache holds every public kernel for this source.

    Reads numba's cache index of each kernel (what numba itself reads before
    compiling: an index written for another version of the source is empty).
    If numba's internals cannot be read, the cache is taken as warm, which
    falls back to compiling in this process as numba would.
    """
    from . import _kernels_nb

    try:
        return all(
            len(getattr(_kernels_nb, name)._cache._cache_file._load_index()) > 0 for name in _PUBLIC
        )
    except Exception:  # numba's private layout changed: behave like plain numba
        return True


def _lock_path() -> str:
    """One lock per kernel source (and user): a warm-up in progress for this installation."""
    import hashlib
    import tempfile

    from . import _kernels_nb

    src = os.path.abspath(_kernels_nb.__file__)
    tag = hashlib.sha1(f"{src}:{os.path.getmtime(src)}".encode()).hexdigest()[:12]
    return os.path.join(tempfile.gettempdir(), f"cadquad-warmup-{tag}.lock")


def _warmup_running(lock: str) -> bool:
    """Whether the lock names a live process (another run of cadquad is compiling)."""
    try:
        with open(lock) as f:
            pid = int(f.read().strip() or 0)
        if pid <= 0:
            return False
        os.kill(pid, 0)
    except (OSError, ValueError):
        return False
    return True


def _start_warmup() -> None:
    global _WARMUP
    lock = _lock_path()
    if _warmup_running(lock):
        _WARMUP = _Elsewhere(lock)  # another process compiles: wait for it, do not compile twice
        return
    env = dict(os.environ, CADQUAD_WARMUP="1")
    try:
        _WARMUP = subprocess.Popen(
            [sys.executable, "-m", "cadquad._warmup"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
        )
    except OSError as exc:  # no way to spawn: compile here, as plain numba would
        log.warning("cadquad: compiling its numba kernels (once, about a minute): %s", exc)
        return
    try:
        with open(lock, "w") as f:
            f.write(str(_WARMUP.pid))
    except (OSError, AttributeError):
        pass  # no lock: at worst a concurrent run compiles too
    log.warning(
        "cadquad: compiling its numba kernels once for this installation, in a background "
        "process at low priority (about a minute of CPU: %s); meanwhile meshing goes on with "
        "the numpy reference, which gives the same mesh but is 3-20x slower on large faces "
        "(a face of 5,000 quads: about 5 s more); later runs load the kernels in about a second",
        COMPILE_TIME,
    )


class _Elsewhere:
    """A warm-up started by another process, seen through its lock (``poll`` like Popen)."""

    def __init__(self, lock):
        self.lock = lock

    def poll(self):
        return None if _warmup_running(self.lock) else 0


def auto_kernels(work: int):
    """Kernels for ``compiled=None``: ``None`` while they are not worth or not ready to load.

    ``work`` is the number of boundary nodes of the face about to be meshed;
    it is added to this process's tally, and the kernels are loaded once the
    tally passes ``_LOAD_AFTER`` (numba costs about a second to load).
    """
    global _WORK, _WARMUP
    if _KERNELS is not None:
        return _KERNELS
    if _TRIED or _disabled():
        return None  # tried and numba is missing, or turned off
    _WORK += work
    if _WORK <= _LOAD_AFTER and "numba" not in sys.modules:
        return None
    if os.environ.get("CADQUAD_WARMUP"):
        return get_kernels()  # the warm-up process itself compiles in-process
    if not _numba_installed():
        return get_kernels()  # records that numba is missing: None
    if _WARMUP is not None:
        if _WARMUP.poll() is None:
            return None  # still compiling
        _WARMUP = None  # done (or died: then get_kernels compiles what is missing)
        log.info("cadquad: numba kernels compiled; the next faces use them")
        return get_kernels()
    if cache_is_warm():
        return get_kernels()
    _start_warmup()
    return None if _WARMUP is not None else get_kernels()
