"""The B-rep topology stages that need no kernel (cadquad._topology)."""

import numpy as np

from cadquad._topology import (
    boundary_loops,
    faces_using,
    incidence,
    minimum_segments,
    open_wire,
)

# a cylinder's side: bottom circle (edge 1, vertex 1), seam (edge 2, 1 -> 2),
# top circle (edge 3, vertex 2) walked backwards, the seam back
ENDS = {1: (1, 1), 2: (1, 2), 3: (2, 2), 4: (1, 3), 5: (3, 1)}
SIDE = [[(1, True), (2, True), (3, False), (2, False)]]
CAP = [[(1, False)]]


def test_open_wire_names_the_gap():
    assert open_wire(SIDE, ENDS) is None
    assert open_wire(CAP, ENDS) is None
    broken = [[(1, True), (2, True), (4, True)]]
    assert open_wire(broken, ENDS) == (
        "wire 1 is open (edge 2 ends at vertex 2, the next edge 4 starts at vertex 1)"
    )


def test_minimum_segments_three_per_closed_edge_and_per_wire():
    closed = {1: True, 2: False, 4: False, 5: False}
    length = {1: 6.0, 2: 2.0, 4: 1.0, 5: 3.0}
    triangle = [[(4, True), (5, True)]]  # two open edges close a wire: 3 segments in all
    mins = minimum_segments([triangle, [[(1, True), (2, True), (2, False)]]], closed, length)
    assert mins[1] == 3 and mins[4] + mins[5] == 3
    assert mins[5] == 2  # the longer edge takes the extra segment


def test_incidence_counts_a_seam_twice_so_it_never_makes_a_face_odd():
    n_faces, use_face, use_edge = incidence({7: SIDE, 9: CAP}, {1: 0, 2: 1, 3: 2})
    assert n_faces == 2
    assert use_face == [0, 0, 0, 0, 1] and use_edge == [0, 1, 2, 1, 0]
    from cadquad._parity import face_totals

    n = np.array([8, 5, 8])  # an odd seam count
    totals = face_totals(n_faces, use_face, use_edge, n)
    assert list(totals) == [8 + 5 + 8 + 5, 8]


def test_boundary_loops_walk_each_use_and_repeat_a_seam_on_both_sides():
    nodes = {1: np.array([0, 10, 11, 0]), 2: np.array([0, 20, 1]), 3: np.array([1, 30, 31, 1])}
    params = {e: np.arange(len(v), dtype=float) for e, v in nodes.items()}
    ((ids, eids, pars),) = boundary_loops(SIDE, nodes, params)
    assert ids.tolist() == [0, 10, 11, 0, 20, 1, 31, 30, 1, 20]
    assert eids.tolist() == [1, 1, 1, 2, 2, 3, 3, 3, 2, 2]
    assert pars.tolist() == [0, 1, 2, 0, 1, 3, 2, 1, 2, 1]
    assert faces_using({7: SIDE, 9: CAP, 11: [[(4, True), (5, True)]]}, [1]) == [7, 9]
