"""Shared helpers of the benchmark scripts: paths, the machine header, timing, the judge."""

from __future__ import annotations

import datetime
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for p in (HERE, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import numpy as np  # noqa: E402


def machine_header() -> str:
    """Date, machine and library versions, as markdown lines."""
    import gmsh
    import shapely

    try:
        import cadquad

        cq = cadquad.__version__
    except Exception as exc:  # the benchmark still says what it could not import
        cq = f"unavailable ({exc})"
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return "\n".join(
        [
            f"- date: {datetime.datetime.now().isoformat(timespec='seconds')}",
            f"- machine: {platform.platform()}, {os.cpu_count()} CPUs ({cpu})",
            f"- python {platform.python_version()}, numpy {np.__version__}, "
            f"shapely {shapely.__version__}, gmsh {gmsh.__version__}, cadquad {cq}",
        ]
    )


def warm_up(gmsh: bool = True) -> None:
    """Pay the one-time costs of this process before anything is timed.

    cadquad loads its numba kernels (about a second, once per process) on the
    first face with more than 200 boundary nodes; the rotated squares at
    h = 0.02 have about 280. :func:`scaling.first_call` reports that cost
    separately.
    """
    from domains import CATALOGUE

    import cadquad

    d = CATALOGUE["rotated_squares"]
    cadquad.mesh(d.geometry, size=0.02)
    if gmsh:
        from gmsh_peer import mesh_with_gmsh

        mesh_with_gmsh(d.geometry, 0.05)


def timed(fn, *args, **kwargs):
    """``(result, seconds)`` of one call."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t


def timed_cpu(fn, *args, **kwargs):
    """``(result, wall seconds, CPU seconds of this process)`` of one call.

    CPU time is the steadier number on a shared machine; wall time is what a
    user waits.
    """
    t, c = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t, time.process_time() - c


def gmsh_options(ap, items) -> dict[str, float]:
    """``--gmsh-option NAME=VALUE`` items as a dict (``ap.error`` on a bad one)."""
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            ap.error(f"--gmsh-option {item!r}: expected NAME=NUMBER")
    return out


class Report:
    """Lines printed as they come and kept for ``--out`` (a Markdown file)."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, s: str = "") -> None:
        print(s, flush=True)
        self.lines.append(s)

    def write(self, path) -> None:
        if path:
            Path(path).write_text("\n".join(self.lines) + "\n")


def child_reply(mark: str, fns: dict, kind: str, spec: dict) -> int:
    """In a child of :func:`run_script_child`: run ``fns[kind](spec)``, print its result line."""
    res = fns[kind](spec)
    sys.stdout.write("\n" + mark + json.dumps(res) + "\n")
    sys.stdout.flush()
    return 0


def run_script_child(script: Path, mark: str, kind: str, spec: dict, timeout: float) -> dict:
    """Run ``script --child kind spec`` in a fresh process and read its result line.

    The child prints one JSON line starting with ``mark``. A timeout (the
    child's whole process group is killed) or a crash is returned as a result,
    never raised.
    """
    cmd = [sys.executable, str(Path(script).resolve()), "--child", kind, json.dumps(spec)]
    t = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: workers die with it
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()
        return {"ok": False, "timeout": True, "error": f"timeout ({timeout:g} s)"}
    for line in reversed(out.splitlines()):
        if line.startswith(mark):
            return json.loads(line[len(mark) :])
    tail = (err.strip().splitlines() or ["no output"])[-1]
    return {
        "ok": False,
        "crashed": True,
        "error": f"crashed (exit {proc.returncode}, {time.perf_counter() - t:.1f} s): {tail}",
    }


def median(xs):
    xs = [x for x in xs if x == x]
    return statistics.median(xs) if xs else float("nan")


def judge(points, quads, size_at, boundary=None):
    """cadquad's quality report of any quad mesh (gmsh's too: one judge for both).

    Returns a dict with ``sj_min``, ``sj_mean``, ``irregular`` (interior
    nodes), ``irregular_boundary`` (boundary nodes against their angle) and
    ``edges_in_range`` (fractions).
    """
    import cadquad

    pts = np.asarray(points, dtype=np.float64)
    qm = cadquad.QuadMesh(
        points=pts,
        quads=np.asarray(quads, dtype=np.int64),
        face_ids=np.zeros(len(quads), dtype=np.int64),
        node_sizes=size_at(pts),
        boundary=boundary,
    )
    q = cadquad.quality(qm)
    return {
        "sj_min": q.sj_min,
        "sj_mean": q.sj_mean,
        "irregular": q.irregular_fraction,
        "irregular_boundary": q.irregular_boundary_fraction,
        "edges_in_range": q.size_in_range,
        "inverted": q.inverted,
    }


def fmt(x, spec=".3f", scale=1.0) -> str:
    """A table cell; '-' for a missing value."""
    if x is None or (isinstance(x, float) and x != x):
        return "-"
    return format(x * scale, spec)


def bbox_diagonal(shape) -> float:
    """The diagonal of a CAD shape's (or a file's) optimal bounding box, h = diagonal / div.

    Read through the box's corners, not ``Bnd_Box.Get()``, which OCP 8 returns as
    a struct it cannot unpack.
    """
    import math

    from cadquad.adapters import ocp
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    if isinstance(shape, (str, Path)):
        shape = ocp.read_file(str(shape))
    box = Bnd_Box()
    BRepBndLib.AddOptimal_s(shape, box, False, False)
    lo, hi = box.CornerMin(), box.CornerMax()
    return math.dist((lo.X(), lo.Y(), lo.Z()), (hi.X(), hi.Y(), hi.Z()))
