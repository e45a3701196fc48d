"""A B-rep's topology as plain data: faces, wires and oriented edge uses (issue 14).

The CAD adapter reads the kernel once and hands over, per face, its wires as
lists of edge uses ``(edge id, forward?)`` in walking order (degenerated
edges left out: a pole or an apex is one node), and per edge its end vertex
ids. Everything that follows from the topology alone lives here, without a
kernel, on those plain structures:

- :func:`open_wire`: a wire whose consecutive uses do not share a vertex;
- :func:`minimum_segments`: the fewest segments per edge (3 on a closed edge,
  at least 3 per wire);
- :func:`incidence`: the face-edge-use arrays the global parity solves on
  (``cadquad._parity``; a seam, an edge a face uses twice, counts twice, so it
  never makes a face odd);
- :func:`boundary_loops`: a face's loops of global node ids, the edge and the
  curve parameter of each node, from the edges' nodes;
- :func:`faces_using`: the faces an edge change reaches.

``Wires`` is ``list[list[tuple[int, bool]]]``; ``ends`` maps an edge id to its
``(first vertex, last vertex)`` ids.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

__all__ = [
    "open_wire",
    "minimum_segments",
    "incidence",
    "boundary_loops",
    "faces_using",
]

Wires = list[list[tuple[int, bool]]]


def _use_ends(ends: Mapping[int, tuple[int, int]], eid: int, forward: bool) -> tuple[int, int]:
    a, b = ends[eid]
    return (a, b) if forward else (b, a)


def open_wire(wires: Wires, ends: Mapping[int, tuple[int, int]]) -> str | None:
    """Why a face's wires do not close (the first gap), or None if every wire closes."""
    for w, uses in enumerate(wires, start=1):
        for k, (eid, fwd) in enumerate(uses):
            nxt_eid, nxt_fwd = uses[(k + 1) % len(uses)]
            end = _use_ends(ends, eid, fwd)[1]
            start = _use_ends(ends, nxt_eid, nxt_fwd)[0]
            if end != start:
                return (
                    f"wire {w} is open (edge {eid} ends at vertex {end}, "
                    f"the next edge {nxt_eid} starts at vertex {start})"
                )
    return None


def minimum_segments(
    faces: Iterable[Wires],
    closed: Mapping[int, bool],
    length: Mapping[int, float],
) -> dict[int, int]:
    """Smallest segment count per edge: 3 on a closed edge, and at least 3 per wire.

    A wire of too few segments gets them on its edge of longest segments
    (ties to the lower edge id), one at a time.
    """
    mins = {e: (3 if closed[e] else 1) for e in closed}
    for wires in faces:
        for uses in wires:
            loop = [e for e, _ in uses]
            while sum(mins[e] for e in loop) < 3:
                longest = max(loop, key=lambda e: (length[e] / mins[e], -e))
                mins[longest] += 1
    return mins


def incidence(faces: Mapping[int, Wires], column: Mapping[int, int]):
    """``(n_faces, use_face, use_edge)``: one entry per edge use, faces numbered in order.

    The parity of a face is the sum of its uses' segment counts, so an edge
    used twice by a face (a seam) adds twice its count: even, whatever it is.
    """
    row = {f: k for k, f in enumerate(faces)}
    use_face = [row[f] for f, wires in faces.items() for uses in wires for _ in uses]
    use_edge = [column[e] for wires in faces.values() for uses in wires for e, _ in uses]
    return len(row), use_face, use_edge


def boundary_loops(
    wires: Wires,
    nodes: Mapping[int, np.ndarray],
    params: Mapping[int, np.ndarray],
) -> list[list[np.ndarray]]:
    """Per wire, in wire order: [global node ids, edge id per node, curve parameter per node].

    Each node carries the edge use that starts at it, so a vertex node carries
    the edge that leaves it; the closing node is not repeated. A seam's nodes
    come twice, once per use (its two sides).
    """
    loops = []
    for uses in wires:
        ids, eids, pars = [], [], []
        for eid, fwd in uses:
            n, p = nodes[eid], params[eid]
            if not fwd:
                n, p = n[::-1], p[::-1]
            ids.append(n[:-1])
            pars.append(p[:-1])
            eids.append(np.full(len(n) - 1, eid))
        loops.append([np.concatenate(ids), np.concatenate(eids), np.concatenate(pars)])
    return loops


def faces_using(faces: Mapping[int, Wires], eids) -> list[int]:
    """Ids of the faces with a use of any of ``eids`` (in ``faces`` order)."""
    eids = set(eids)
    return [f for f, wires in faces.items() if any(e in eids for uses in wires for e, _ in uses)]
