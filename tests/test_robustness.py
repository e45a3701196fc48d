"""Robustness of :func:`cadquad.mesh` on random and adversarial domains (issue 6).

Three layers:

* property-based tests over the random families of :mod:`strategies`
  (star polygons, box unions and differences, plates with close holes,
  narrow channels, slivers, tiny chamfers) with uniform and 10:1 graded
  sizes; every output goes through :func:`invariants.check_mesh`;
* targeted cases for the three promises of the issue: features thinner
  than ``h`` get elements across, edges much shorter than ``h`` do not
  spawn slivers, nearly touching holes still mesh;
* no hangs (every mesh runs under :func:`invariants.time_limit`) and no
  recursion blow-ups (a large mesh with little stack to spare).

The default run draws ``DEFAULT_EXAMPLES`` examples per family, derandomized
(the same examples every run) and with meshes of 50-200 quads. The long run
(``pytest -m slow tests/test_robustness.py``) draws ``CADQUAD_SLOW_EXAMPLES``
(default 400) random examples per family with meshes of 50-1500 quads; it
does not stop at the first failure but meshes every example and fails at the
end with a list of all the failing cases. Set ``CADQUAD_ROBUSTNESS_LOG`` to a
path to get one JSON line per example (family, quads, worst scaled Jacobian,
error, and the exact case for a reproducer). Failing examples are not
shrunk by default (each attempt is a full mesh); set ``CADQUAD_SHRINK=1``
to let hypothesis shrink them.
"""

from __future__ import annotations

import inspect
import json
import os
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, Phase, given, settings, target
from invariants import Hang, check_mesh, time_limit
from shapely.geometry import LineString, Point, Polygon, box
from strategies import FAMILIES, Case

import cadquad
from cadquad._geom2d import corner_jacobians

DEFAULT_EXAMPLES = 60
SLOW_EXAMPLES = int(os.environ.get("CADQUAD_SLOW_EXAMPLES", "400"))
#: seconds one mesh may take before it counts as a hang
MESH_LIMIT = 60.0

_PHASES = (
    [Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink]
    if os.environ.get("CADQUAD_SHRINK")
    else [Phase.explicit, Phase.generate, Phase.target]
)
_QUIET = [HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large]


def _log(record: dict) -> None:
    path = os.environ.get("CADQUAD_ROBUSTNESS_LOG")
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps(record) + "\n")


def mesh_and_check(case: Case, limit: float = MESH_LIMIT) -> dict:
    """Mesh ``case`` under a time limit and assert every invariant; return the stats."""
    t = time.perf_counter()
    with time_limit(limit, f"meshing {case.family} ({case.note})"):
        m = cadquad.mesh(case.geometry, case.size)
    stats = check_mesh(m, case.geometry)
    stats["seconds"] = time.perf_counter() - t
    return stats


# -- property-based: the default run -------------------------------------------------


def _default_test(family: str):
    @settings(
        max_examples=DEFAULT_EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        phases=_PHASES,
        suppress_health_check=_QUIET,
        print_blob=True,
    )
    @given(case=FAMILIES[family](min_quads=50, max_quads=200))
    def test(case):
        stats = mesh_and_check(case)
        # steer the search toward the worst elements it can find
        target(-stats["sj_min"], label="minus worst scaled Jacobian")
        _log({"run": "default", "family": family, "ok": True, **stats})

    test.__name__ = f"test_{family}_domains_mesh_validly"
    test.__doc__ = f"Random {family} domains: every invariant of check_mesh holds."
    return test


test_star_domains_mesh_validly = _default_test("star")
test_rectilinear_domains_mesh_validly = _default_test("rectilinear")
test_plate_domains_mesh_validly = _default_test("plate")
test_channel_domains_mesh_validly = _default_test("channel")
test_sliver_domains_mesh_validly = _default_test("sliver")
test_short_edge_domains_mesh_validly = _default_test("short_edge")


# -- property-based: the long run ----------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("family", list(FAMILIES))
def test_many_random_domains(family):
    """Thousands of random domains (all families); every failure is collected."""
    seen, failures, worst = [], [], [1.0]

    @settings(
        max_examples=SLOW_EXAMPLES,
        deadline=None,
        database=None,
        phases=[Phase.generate],
        suppress_health_check=_QUIET,
    )
    @given(case=FAMILIES[family](min_quads=50, max_quads=1500))
    def survey(case):
        try:
            stats = mesh_and_check(case, limit=2 * MESH_LIMIT)
        except (cadquad.CadquadError, AssertionError, RecursionError, ArithmeticError) as exc:
            failures.append((type(exc).__name__, str(exc)[:300], repr(case)))
            seen.append(None)
            _log(
                {
                    "run": "slow",
                    "family": family,
                    "ok": False,
                    "error": type(exc).__name__,
                    "message": str(exc)[:300],
                    "note": case.note,
                    "case": repr(case),
                }
            )
            return
        seen.append(stats)
        worst[0] = min(worst[0], stats["sj_min"])
        rec = {"run": "slow", "family": family, "ok": True, "note": case.note, **stats}
        if stats["sj_min"] < 0.05 or stats["seconds"] > 5.0:
            rec["case"] = repr(case)  # a reproducer for poor or slow meshes
        _log(rec)

    survey()
    ok = [s for s in seen if s is not None]
    summary = (
        f"{family}: {len(seen)} examples, {len(failures)} failed, worst scaled Jacobian "
        f"{worst[0]:.3g}, quads {min((s['n_quads'] for s in ok), default=0)}.."
        f"{max((s['n_quads'] for s in ok), default=0)}"
    )
    print(summary)
    assert not failures, (
        summary + "\n" + "\n".join(f"  {err}: {msg}\n    {case}" for err, msg, case in failures[:5])
    )


# -- features thinner than h -------------------------------------------------------------


def _cross_sections_covered(mesh, geometry, lines):
    """Every cut line through the feature is covered by quads along its whole length."""
    cells = shapely.union_all(shapely.polygons(np.asarray(mesh.points)[:, :2][mesh.quads]))
    for ln in lines:
        want = ln.intersection(geometry).length
        got = ln.intersection(cells).length
        assert abs(got - want) <= 1e-9 * max(want, 1.0), f"cut {ln}: {got} of {want} covered"


@pytest.mark.parametrize("ratio", [2.0, 5.0, 20.0])
def test_strip_thinner_than_h_gets_elements_across(ratio):
    h = 0.1
    t = h / ratio
    geometry = box(0, 0, 2, t)
    m = cadquad.mesh(geometry, h)
    check_mesh(m, geometry)
    _cross_sections_covered(m, geometry, [LineString([(x, -1), (x, 1)]) for x in (0.3, 1.0, 1.7)])
    # the long sides keep their resolution: about one node per h, not one per strip
    bnd = np.asarray(m.points)[m.boundary]
    assert np.sum(np.isclose(bnd[:, 1], 0.0)) >= 2.0 / h * 0.7


@pytest.mark.parametrize("width", [0.02, 0.05])
def test_slot_thinner_than_h_is_not_bridged(width):
    """A slot narrower than h must stay empty: no quad may span it."""
    h = 0.1
    geometry = box(0, 0, 1, 1).difference(box(0.2, 0.5 - width / 2, 1.0, 0.5 + width / 2))
    m = cadquad.mesh(geometry, h)
    check_mesh(m, geometry)
    cells = shapely.union_all(shapely.polygons(np.asarray(m.points)[:, :2][m.quads]))
    slot = box(0.2, 0.5 - width / 2, 1.0, 0.5 + width / 2)
    assert cells.intersection(slot).area <= 1e-12


def test_channel_thinner_than_h_with_bends():
    geometry = LineString([(0, 0), (1, 0), (1, 1), (2, 1)]).buffer(0.015, cap_style="flat")
    m = cadquad.mesh(geometry, 0.05)
    check_mesh(m, geometry)
    cuts = [LineString([(0.5, -1), (0.5, 1)]), LineString([(0, 0.5), (2, 0.5)])]
    _cross_sections_covered(m, geometry, cuts)


# -- edges much shorter than h -------------------------------------------------------------


def _chamfered_square(eps):
    return Polygon([(0, 0), (1 - eps, 0), (1, eps), (1, 1), (0, 1)])


def _notched_square(eps):
    # a step of height eps halfway along the bottom edge
    return Polygon([(0, 0), (0.5, 0), (0.5, eps), (1, eps), (1, 1), (0, 1)])


@pytest.mark.parametrize("rel", [1e-1, 1e-2, 1e-3, 1e-4])
@pytest.mark.parametrize("shape", [_chamfered_square, _notched_square], ids=["chamfer", "step"])
def test_short_edges_do_not_spawn_slivers(shape, rel):
    h = 0.1
    geometry = shape(rel * h)
    m = cadquad.mesh(geometry, h)
    stats = check_mesh(m, geometry)
    plain = cadquad.mesh(box(0, 0, 1, 1), h)
    # the short edge costs a few quads around it, not a refined region
    assert stats["n_quads"] <= plain.n_quads + 20, (stats["n_quads"], plain.n_quads)
    # and the distortion stays local: quads more than 2 h from the short edge are good
    centres = np.asarray(m.points)[:, :2][m.quads].mean(1)
    corner = np.array([1.0, 0.0]) if shape is _chamfered_square else np.array([0.5, 0.0])
    away = np.hypot(*(centres - corner).T) > 2 * h
    assert corner_jacobians(np.asarray(m.points)[:, :2], m.quads)[away].min() > 0.3


# -- nearly touching holes -----------------------------------------------------------------


@pytest.mark.parametrize("gap", [0.05, 0.02, 0.005], ids=["gap_h/2", "gap_h/5", "gap_h/20"])
def test_holes_closer_than_h_to_each_other(gap):
    h = 0.1
    r = 0.25
    geometry = (
        box(0, 0, 2, 1)
        .difference(Point(0.6, 0.5).buffer(r, quad_segs=16))
        .difference(Point(0.6 + 2 * r + gap, 0.5).buffer(r, quad_segs=16))
    )
    check_mesh(cadquad.mesh(geometry, h), geometry)


@pytest.mark.parametrize(
    "geometry",
    [
        pytest.param(
            box(0, 0, 1, 1)
            .difference(Point(0.5, 0.5).buffer(0.3))
            .difference(Point(0.5, 0.9).buffer(0.09)),
            id="gap_h/10",  # was /tmp/cq/repro/64_hole_near_hole_gap_below_h.py
        ),
        pytest.param(
            box(0, 0, 2, 1)
            .difference(Point(0.6, 0.5).buffer(0.3))
            .difference(Point(1.305, 0.5).buffer(0.4)),
            id="gap_h/20",  # was /tmp/cq/repro/65_two_holes_gap_005.py
        ),
    ],
)
def test_round_holes_closer_than_h(geometry):
    check_mesh(cadquad.mesh(geometry, 0.1), geometry)


@pytest.mark.parametrize("gap", [0.05, 0.01, 0.002], ids=["gap_h/2", "gap_h/10", "gap_h/50"])
def test_hole_closer_than_h_to_the_outer_boundary(gap):
    h = 0.1
    r = 0.3
    geometry = box(0, 0, 1, 1).difference(Point(0.5, r + gap).buffer(r, quad_segs=16))
    check_mesh(cadquad.mesh(geometry, h), geometry)


def test_square_holes_closer_than_h_in_a_row():
    h = 0.1
    holes = [box(0.1 + 0.31 * k, 0.3, 0.4 + 0.31 * k, 0.7) for k in range(4)]  # gaps of 0.01
    geometry = box(0, 0, 1.4, 1).difference(shapely.union_all(holes))
    check_mesh(cadquad.mesh(geometry, h), geometry)


def test_triangular_hole_near_the_outer_edge_refines_only_the_gap():
    """A hole vertex h/60 from the outer edge (long-run failure, 'box with 1 holes').

    Openings do not resolve such a pinch; the gap cap does, and only near it.
    """
    h = 0.14
    hole = [(0.2243, 0.2956), (0.2125, 0.0459), (0.0022, 0.1809)]
    geometry = Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], [hole])
    m = cadquad.mesh(geometry, h)
    stats = check_mesh(m, geometry)
    assert stats["n_quads"] < 4 * geometry.area / h**2 + 150  # graded, not a refined face
    bnd = np.asarray(m.points)[m.boundary, :2]
    near = np.isclose(bnd[:, 0], 0.0) & (np.abs(bnd[:, 1] - 0.1809) < 0.02)
    assert near.sum() >= 3  # the outer edge is refined opposite the vertex


def test_thin_triangular_hole_keeps_its_area():
    """A sliver hole whose bent side, at one segment, would fall onto its straight side.

    The discretized hole had zero area (GeometryError on valid input); the
    bent side now gets the segments that keep the boundary a valid polygon.
    """
    hole = [(0.77269, 0.66946), (0.79438, 0.69469), (0.75874, 0.63850)]
    geometry = Polygon([(0, 0), (2, 0), (2, 2), (0, 2)], [hole])
    check_mesh(cadquad.mesh(geometry, 0.08), geometry)


#: a mitred zigzag channel 0.052 wide from the long run ('flat/mitre', h = 1.06 widths)
_ZIGZAG = Polygon(
    [(0.24837, 0.93258), (0.01361, 0.01390), (0.06311, 0.00125), (0.25922, 0.76865),
     (0.61940, -0.12715), (0.65744, -0.11369), (0.38092, 0.78693), (0.33208, 0.77193),
     (0.39383, 0.57082)]
)  # fmt: skip


def test_failing_bends_are_refined_locally(caplog):
    """The bends fail at the requested size; the retry refines around them only.

    The retry halves the size around the invalid elements: the mesh stays
    near the asked element count (the whole-face retry gave 2.5x).
    """
    h = 0.0542
    with caplog.at_level("WARNING", logger="cadquad"):
        m = cadquad.mesh(_ZIGZAG, h)
    stats = check_mesh(m, _ZIGZAG)
    retried = [r.getMessage() for r in caplog.records if "sizes reduced" in r.getMessage()]
    assert retried and all("locally" in msg for msg in retried), retried
    no_cap = cadquad.mesh(_ZIGZAG, h / 4)  # what refining the whole face costs
    assert stats["n_quads"] < 0.5 * no_cap.n_quads, (stats["n_quads"], no_cap.n_quads)


#: a channel 0.08 wide with round joins at h = 2 widths (long run, 'square/round')
_HAIRPIN = Polygon(
    [(0.1606, 1.0079), (-0.0472, -0.0315), (0.0315, -0.0472), (0.2107, 0.8487), (0.5141, -0.0133),
     (0.534, -0.0359), (0.5627, -0.0387), (0.5691, -0.0363), (0.5862, -0.0209), (0.5911, -0.009),
     (0.719, 0.5502), (0.6408, 0.5681), (0.554, 0.1889), (0.3851, 1.0081), (0.3679, 1.0335),
     (0.3377, 1.0393), (0.3123, 1.0221), (0.3065, 0.9919), (0.3928, 0.573), (0.2379, 1.0133),
     (0.2143, 1.0375), (0.1806, 1.0351)]
)  # fmt: skip


def test_poor_elements_are_refined_locally(monkeypatch):
    """A valid mesh with a corner below SJ 0.2 gets local refinement rounds around it."""
    import cadquad._api as api

    h = 0.1626
    # the worst-element pass alone lifts this corner (0.57), so it is off here
    polished = cadquad.mesh(_HAIRPIN, h, worst_pass=False)
    stats = check_mesh(polished, _HAIRPIN)
    monkeypatch.setattr(api, "_QUALITY_ROUNDS", 0)
    raw = check_mesh(cadquad.mesh(_HAIRPIN, h, worst_pass=False), _HAIRPIN)
    assert raw["sj_min"] < 0.2 < 0.3 < stats["sj_min"], (raw["sj_min"], stats["sj_min"])
    assert stats["n_quads"] < 1.5 * raw["n_quads"]  # local, not a refined face
    # ... and with the worst-element pass as well (the default) it is better still
    monkeypatch.undo()
    assert check_mesh(cadquad.mesh(_HAIRPIN, h), _HAIRPIN)["sj_min"] > stats["sj_min"]


@pytest.mark.parametrize("degrees", [15.0, 25.0, 40.0])
def test_sharp_tip_gets_a_kite_not_a_cascade(degrees):
    """A convex corner of a few degrees: the worst element is the tip's, near sin(θ).

    Capping by width graded the size towards zero into the tip (SJ 0.002 in
    the long run's star family); near a sharp tip widths below h/4 no longer
    count.
    """
    half = 0.5 * np.deg2rad(degrees)
    L, w = 0.8, 0.8 * np.tan(half)
    geometry = Polygon([(0, -0.5), (1, -0.5), (1, -w), (1 + L, 0), (1, w), (1, 0.5), (0, 0.5)])
    h = 0.05
    m = cadquad.mesh(geometry, h)
    stats = check_mesh(m, geometry)
    assert stats["sj_min"] >= 0.5 * stats["sj_bound"], stats
    centres = np.asarray(m.points)[:, :2][m.quads].mean(1)
    at_tip = np.hypot(*(centres - [1 + L, 0.0]).T) < h / 4
    assert at_tip.sum() <= 2, at_tip.sum()  # the kite (9-21 quads before)


# -- no hangs, no recursion blow-ups ------------------------------------------------------


def test_large_mesh_needs_little_stack():
    """The splitter keeps an explicit stack: ~1500 quads with 150 frames to spare."""
    geometry = box(0, 0, 3, 1).difference(Point(1.5, 0.5).buffer(0.3))
    # warm up with the same input: loading the JIT-compiled kernels imports deeply
    first = cadquad.mesh(geometry, 0.04)
    old = sys.getrecursionlimit()
    sys.setrecursionlimit(len(inspect.stack()) + 150)
    try:
        with time_limit(MESH_LIMIT, "a 1500-quad mesh"):
            m = cadquad.mesh(geometry, 0.04)
    finally:
        sys.setrecursionlimit(old)
    stats = check_mesh(m, geometry)
    assert stats["n_quads"] > 1000
    assert np.array_equal(m.quads, first.quads)


def test_long_zigzag_channel_finishes():
    pts = [(0.1 * k, 0.5 * (k % 2)) for k in range(21)]
    geometry = LineString(pts).buffer(0.02, join_style="round", cap_style="round")
    with time_limit(MESH_LIMIT, "a long zigzag channel"):
        m = cadquad.mesh(geometry, 0.03)
    check_mesh(m, geometry)


def test_locally_absurd_size_is_rejected_fast():
    """A size tiny only near one vertex (was /tmp/cq/repro/69_local_tiny_size_passes_guard.py)."""

    def size(p):
        return np.where(np.hypot(p[:, 0], p[:, 1]) < 1e-3, 1e-7, 0.2)

    t = time.perf_counter()
    with time_limit(5.0, "the element guard"):
        with pytest.raises(cadquad.TooManyElementsError):
            cadquad.mesh(box(0, 0, 1, 1), size)
    assert time.perf_counter() - t < 1.0


def test_time_limit_guard_fires():
    t = time.perf_counter()
    with pytest.raises(Hang, match="within 0.2 s"):
        with time_limit(0.2, "a busy loop"):
            while True:
                pass
    assert time.perf_counter() - t < 2.0


# -- the judge itself: check_mesh must catch broken meshes ---------------------------------


def _fake(points, quads, boundary):
    return SimpleNamespace(
        points=np.asarray(points, dtype=np.float64),
        quads=np.asarray(quads, dtype=np.int64),
        boundary=np.asarray(boundary, dtype=bool),
    )


@pytest.fixture(scope="module")
def good():
    geometry = box(0, 0, 1, 1).difference(box(0.4, 0.4, 0.6, 0.6))
    m = cadquad.mesh(geometry, 0.2)
    check_mesh(m, geometry)
    return geometry, m


def _interior_node(m):
    return int(np.flatnonzero(~np.asarray(m.boundary))[0])


@pytest.mark.parametrize(
    "breakage, message",
    [
        ("flip", "scaled Jacobian"),
        ("drop_quad", "boundary|no quad"),
        ("duplicate_quad", "used twice"),
        ("move_interior_node_out", None),
        ("move_boundary_node_off", "off the input boundary"),
        ("duplicate_node", "duplicate node"),
        ("int32", "int64"),
        ("wrong_boundary_flags", "mesh.boundary flags"),
    ],
)
def test_check_mesh_catches(good, breakage, message):
    geometry, m = good
    P = np.array(m.points)
    Q = np.array(m.quads)
    B = np.array(m.boundary)
    if breakage == "flip":
        Q[0] = Q[0, ::-1]
    elif breakage == "drop_quad":
        Q = Q[1:]
    elif breakage == "duplicate_quad":
        Q = np.vstack([Q, Q[:1]])
    elif breakage == "move_interior_node_out":
        P[_interior_node(m), :2] = [5.0, 5.0]
    elif breakage == "move_boundary_node_off":
        k = int(
            np.flatnonzero(B & (np.abs(P[:, 1]) < 1e-12) & (P[:, 0] > 0.05) & (P[:, 0] < 0.95))[0]
        )
        P[k, 1] = -1e-6  # slightly outside the bottom edge
    elif breakage == "duplicate_node":
        k = _interior_node(m)  # used by several quads: give one of them a copy of it
        P = np.vstack([P, P[k : k + 1]])
        B = np.concatenate([B, B[k : k + 1]])
        q = int(np.flatnonzero((Q == k).any(1))[0])
        Q[q][Q[q] == k] = len(P) - 1
    elif breakage == "int32":
        fake = SimpleNamespace(points=P, quads=Q.astype(np.int32), boundary=B)
        with pytest.raises(AssertionError, match=message):
            check_mesh(fake, geometry)
        return
    elif breakage == "wrong_boundary_flags":
        B[_interior_node(m)] = True
    with pytest.raises(AssertionError, match=message):
        check_mesh(_fake(P, Q, B), geometry)
