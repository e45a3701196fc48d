"""Abaqus / CalculiX input (``.inp``): nodes, elements and named sets.

Written here rather than through meshio, which labels quads ``CAX4P``. The
file is a mesh to ``*INCLUDE`` from an analysis deck::

    *NODE, NSET=NALL                 node ids 1..N (mesh node k -> k + 1)
    *ELEMENT, TYPE=S4, ELSET=FACE3   one block per CAD face, element k -> k + 1
    *ELSET, ELSET=EALL, GENERATE     every element
    *NSET, NSET=EDGE7                nodes along CAD edge 7 (curve order)
    *NSET, NSET=VERTEX2              the node at vertex 2
    *SHELL SECTION, ELSET=FACE3, ... with shell_thickness=: shell types only

CalculiX reads at most 20 characters per number field and silently cuts
longer ones, so every coordinate is written in at most 20 characters
(:func:`format_float`), with as many significant digits as fit (the exact
shortest repr when it fits, never fewer than 13 digits).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from .._errors import ExportError
from . import register_format
from ._cells import face_label, planar_elements_ccw, plane_z, require_planar_z

__all__ = ["write_inp", "format_float", "format_floats", "ELEMENT_TYPES"]

#: element types: (plane (2-D, x-y) element?, nodes per element); R = reduced integration
ELEMENT_TYPES = {
    "CPS4": (True, 4),  # plane stress
    "CPE4": (True, 4),  # plane strain
    "CAX4": (True, 4),  # axisymmetric, x = radius, y = axis
    "S4": (False, 4),  # shell
    "S4R": (False, 4),
    "CPS4R": (True, 4),
    "CPE4R": (True, 4),
    "CAX4R": (True, 4),
    # second order (8-node serendipity quads, corners then mid-sides)
    "CPS8": (True, 8),
    "CPS8R": (True, 8),
    "CPE8": (True, 8),
    "CPE8R": (True, 8),
    "CAX8": (True, 8),
    "CAX8R": (True, 8),
    "S8": (False, 8),
    "S8R": (False, 8),
}

MAX_FIELD = 20  # CalculiX reads 20 characters per number field
PER_LINE = 16  # Abaqus: at most 16 entries on a set data line


def _compact_exponent(s: str) -> str:
    # 'e-06' -> 'e-6', 'e+16' -> 'e16': a character of precision per field
    if "e" not in s:
        return s
    mant, exp = s.split("e")
    sign = "-" if exp.startswith("-") else ""
    return f"{mant}e{sign}{exp.lstrip('+-').lstrip('0') or '0'}"


def format_float(x: float, width: int = MAX_FIELD) -> str:
    """``x`` in at most ``width`` characters, as precisely as fits.

    The shortest round-trip ``repr`` when it fits (exact), otherwise
    ``%.{p}g`` with the largest ``p`` that fits; exponents are written
    without padding (``e-6``). 20 characters hold at least 13 significant
    digits for any double: 15 when the exponent has one digit (or none),
    14 for a negative number with a two-digit exponent.

    Examples
    --------
    >>> format_float(-3.74301426749083e-06)
    '-3.74301426749083e-6'
    >>> format_float(0.1)
    '0.1'
    """
    x = float(x)
    if not math.isfinite(x):
        raise ExportError(f"cannot write the non-finite number {x!r}")
    if x == 0.0:
        return "0.0"  # also turns -0.0 into 0.0
    s = _compact_exponent(repr(x))
    if len(s) <= width:
        return s
    for p in range(17, 0, -1):
        s = _compact_exponent(f"{x:.{p}g}")
        # rounding up may overflow near the largest double: take fewer digits then
        if len(s) <= width and math.isfinite(float(s)):
            return s
    raise ExportError(f"cannot write {x!r} in {width} characters")  # pragma: no cover


def format_floats(values: np.ndarray, width: int = MAX_FIELD) -> list[str]:
    """:func:`format_float` of every value (fast path: plain ``repr`` where it fits)."""
    flat = np.asarray(values, dtype=np.float64).ravel()
    if not np.isfinite(flat).all():
        format_float(float(flat[~np.isfinite(flat)][0]))  # raises, naming the value
    out = list(map(repr, flat.tolist()))
    for k, s in enumerate(out):
        # repr is exact; only long ones, exponents (padded 'e-06') and zeros need work
        if len(s) > width or "e" in s or s in ("0.0", "-0.0"):
            out[k] = format_float(flat[k], width)
    return out


def _id_lines(ids: Iterable[int]) -> list[str]:
    ids = [str(int(i)) for i in ids]
    return [", ".join(ids[k : k + PER_LINE]) for k in range(0, len(ids), PER_LINE)]


def _unique_in_order(a: np.ndarray) -> np.ndarray:
    _, first = np.unique(a, return_index=True)
    return a[np.sort(first)]


def _shell_sections(etype, labels, thickness, material) -> list[str]:
    """``*SHELL SECTION`` cards for ``thickness`` (a number, or per face id)."""
    if thickness is None:
        if material is not None:
            raise ExportError("material= names the material of shell_thickness=; give both")
        return []
    if not etype.startswith("S"):
        raise ExportError(
            f"shell_thickness needs a shell element type (S4, S4R, S8, S8R), not {etype}"
        )
    if not material or not str(material).strip() or "," in str(material):
        raise ExportError(
            "shell_thickness needs material=<the NAME of a *MATERIAL in your deck>, "
            f"got {material!r}"
        )
    if isinstance(thickness, Mapping):
        faces = [int(k) for k in np.unique(labels)]
        given = {face_label(int(k)): v for k, v in thickness.items()}
        missing = [k for k in faces if k not in given]
        if missing:
            raise ExportError(
                f"shell_thickness has no thickness for face(s) {missing}; "
                f"the mesh has faces {faces}, the mapping names {sorted(given)}"
            )
        cards = [(f"FACE{k}", given[k]) for k in faces]
    else:
        cards = [("EALL", thickness)]
    out = []
    for elset, t in cards:
        t = float(t)
        if not (math.isfinite(t) and t > 0):
            raise ExportError(f"shell thickness of {elset} must be a positive number, got {t!r}")
        out += [f"*SHELL SECTION, ELSET={elset}, MATERIAL={material}", format_float(t)]
    return out


def default_element_type(mesh) -> str:
    """CPS4 (CPS8) for a single face in a plane z = const, S4 (S8R) otherwise."""
    single = len(np.unique(np.asarray(mesh.face_ids))) <= 1
    plane = single and plane_z(mesh) is not None
    if mesh.order == 2:
        return "CPS8" if plane else "S8R"
    return "CPS4" if plane else "S4"


def write_inp(
    mesh,
    path,
    *,
    element_type: str | None = None,
    heading: str | None = None,
    shell_thickness: float | Mapping[int, float] | None = None,
    material: str | None = None,
) -> None:
    """Write ``mesh`` as an Abaqus / CalculiX ``.inp`` mesh file.

    Parameters
    ----------
    mesh : QuadMesh
    path : str or os.PathLike
    element_type : str, optional
        First order: CPS4, CPE4, CAX4, S4, S4R, CPS4R, CPE4R, CAX4R; second
        order (8-node quads, :meth:`QuadMesh.elevated`): CPS8, CPS8R, CPE8,
        CPE8R, CAX8, CAX8R, S8, S8R. Default: ``"CPS4"`` (``"CPS8"``) for a
        single face in a plane z = const, ``"S4"`` (``"S8R"``) for anything
        else (3-D shells, several CAD faces). Plane types (CP*, CAX*) need a
        mesh in a plane z = const; they are written with x-y coordinates only
        and counter-clockwise in x-y. CAX* also needs x >= 0 (x is the
        radius). CalculiX has no 9-node quad (no S9R5): a 9-node mesh is
        refused.
    heading : str, optional
        A comment line (``** ...``) at the top.
    shell_thickness : float or mapping of face id to float, optional
        Shell types (S4, S4R, S8, S8R) only: also write ``*SHELL SECTION``
        cards, one for ``EALL`` with a number, or one per ``FACE<k>`` with a
        mapping ``{face_id: thickness}`` that names every face of the mesh.
        The section lies on the mid-surface (no offset).
    material : str, optional
        The name of the ``*MATERIAL`` the sections use (define it in your
        deck); required with ``shell_thickness``.

    Notes
    -----
    Sets: ``NALL`` (every node), ``EALL`` (every element), ``FACE<k>`` per
    CAD face (``FACE1`` for 2-D input, whose face id is 0), ``EDGE<k>`` per
    entry of ``mesh.edge_nodes`` and ``VERTEX<k>`` per entry of
    ``mesh.vertex_nodes``. Ids are 1-based: node ``k`` of the mesh is
    node ``k + 1``, quad ``k`` is element ``k + 1``.

    A shell element's normal is the quad's (its nodes run counter-clockwise
    about it). In CalculiX (checked with 2.20) a positive shell pressure,
    ``*DLOAD`` ``EALL, P, p``, pushes along that normal: for the outward
    quads of a closed shell (:func:`cadquad.check_shell` tells) an internal
    pressure ``p`` is ``EALL, P, p``.
    """
    etype = default_element_type(mesh) if element_type is None else str(element_type).upper()
    if etype not in ELEMENT_TYPES:
        raise ExportError(
            f"unknown element_type {element_type!r}; choose one of {', '.join(ELEMENT_TYPES)}"
        )
    plane, nodes = ELEMENT_TYPES[etype]
    have = mesh.elements.shape[1]
    if have != nodes:
        fix = {
            4: "mesh.elevated() gives 8-node quads (or use a first-order type)",
            8: "use a second-order type (CPS8, CPS8R, CPE8, CPE8R, CAX8, CAX8R, S8, S8R)",
            9: "CalculiX has no 9-node quad: elevate with serendipity=True (8 nodes)",
        }[have]
        raise ExportError(
            f"element type {etype} has {nodes} nodes, but the mesh has {have}-node quads; {fix}"
        )
    pts = np.asarray(mesh.points, dtype=np.float64)
    if not np.isfinite(pts).all():
        k = int(np.flatnonzero(~np.isfinite(pts).all(1))[0])
        raise ExportError(f"node {k} has a non-finite coordinate {tuple(pts[k])}")
    if plane:
        require_planar_z(mesh, f"element type {etype}")
        quads = planar_elements_ccw(mesh)
        if etype.startswith("CAX"):
            used = np.unique(quads)
            if len(used) and pts[used, 0].min() < -1e-12 * max(1.0, np.abs(pts).max()):
                k = int(used[np.argmin(pts[used, 0])])
                raise ExportError(
                    f"{etype} needs x >= 0 (x is the radius), but node {k} has x = {pts[k, 0]!r}"
                )
        coords = pts[:, :2]
    else:
        quads = np.asarray(mesh.elements, dtype=np.int64)
        coords = pts

    lines: list[str] = []
    lines.append(f"** {heading}" if heading else "** written by cadquad")
    lines.append(f"** {len(pts)} nodes, {len(quads)} {etype} elements")
    lines.append("*NODE, NSET=NALL")
    dim = coords.shape[1]
    text = format_floats(coords)
    for k in range(len(coords)):
        lines.append(f"{k + 1}, " + ", ".join(text[dim * k : dim * k + dim]))

    fids = np.asarray(mesh.face_ids, dtype=np.int64)
    labels = np.where(fids > 0, fids, 1)
    conn = quads + 1
    for lab in np.unique(labels):
        sel = np.flatnonzero(labels == lab)
        lines.append(f"*ELEMENT, TYPE={etype}, ELSET=FACE{face_label(int(lab))}")
        rows = np.column_stack([sel + 1, conn[sel]]).tolist()
        lines.extend(", ".join(map(str, r)) for r in rows)
    if len(quads):
        lines.append("*ELSET, ELSET=EALL, GENERATE")
        lines.append(f"1, {len(quads)}, 1")

    for eid in sorted(mesh.edge_nodes):
        nodes = _unique_in_order(np.asarray(mesh.edge_nodes[eid], dtype=np.int64))
        if len(nodes) == 0:
            continue
        lines.append(f"*NSET, NSET=EDGE{eid}")
        lines.extend(_id_lines(nodes + 1))
    for vid in sorted(mesh.vertex_nodes):
        lines.append(f"*NSET, NSET=VERTEX{vid}")
        lines.append(str(int(mesh.vertex_nodes[vid]) + 1))

    lines.extend(_shell_sections(etype, labels, shell_thickness, material))

    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("\n".join(lines))
        fh.write("\n")


register_format("inp", [".inp"], write_inp)
