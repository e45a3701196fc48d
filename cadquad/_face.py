"""Mesh one planar face from its discretized boundary loops.

The per-face pipeline, each stage a module with plain arrays in and out::

    loops (fixed boundary nodes) -> _split (recursive splitting, §3)
        -> _makeup (node and element elimination, §4.2)
        -> _smooth (size-preserving smoothing and untangling, §4.3)
        -> validity check (all quads, every corner's scaled Jacobian > 0)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from ._beam import count_beam
from ._errors import GeometryError, MeshingError
from ._geom2d import KITE_MIN_SINE, blended_valid, corner_jacobians, kite_node, signed_area
from ._kernels import get_kernels
from ._lookahead import STEEP, _steep, count_anneal, steep_boundary
from ._makeup import make_up
from ._mapped import follows_size, try_mapped, try_submapped
from ._objective import STRUCTURED_WEIGHTS
from ._quality import unique_edges
from ._repair import pillow
from ._rings import mesh_with_rings
from ._smooth import range_polish, smooth_points
from ._split import SplitOptions, split_loops
from ._swap import ideal_valence
from ._worst import face_bound, improve_worst

__all__ = ["FaceOptions", "mesh_face_loops"]


@dataclass(frozen=True)
class FaceOptions:
    """Options of the per-face pipeline.

    Attributes
    ----------
    split : SplitOptions
        Weights and guards of the recursive splitter.
    makeup : bool
        Apply node and element elimination (§4.2), with valence edge swaps.
    lookahead : bool
        Also apply the two-move clean-up of ``_lookahead`` (beyond the
        paper: fewer irregular nodes, at some cost in symmetry and time).
    glide : bool
        Also carry 3-5 pairs along zero-cost swaps until they vanish at a
        wall or against an opposite pair (``_glide``, beyond the paper: far
        fewer irregular nodes on graded faces).
    smooth : bool
        Apply the size-preserving smoothing (§4.3).
    smooth_iterations : int
        Cap on smoothing sweeps.
    size_weight : float
        Weight of the size term in the smoothing energy.
    min_jacobian : float
        A returned quad has scaled Jacobian above this at every corner.
    repair_rounds : int
        Rounds of pillowing and re-smoothing for quads still invalid.
    compiled : bool or None
        numba kernels (True), the numpy reference (False) or automatic
        (None: numba once this process has meshed a few hundred boundary
        nodes and the kernels are compiled; see ``_kernels.auto_kernels``).
        Both give the same mesh.
    tip_angle : float
        Boundary corners sharper than this (radians here; degrees as a keyword of
        :func:`cadquad.mesh`) get a kite quad of
        their own before splitting (0 turns it off).
    retry_guards, retry_weights, retry_below : tuple of float, tuple of Weights, int
        Faces with at most ``retry_below`` boundary nodes are also meshed
        with these ``flat_angle_guard`` values and these eq. (1) weights
        (every combination); the valid mesh with the best worst element is
        kept. Larger faces try them in turn only if meshing fails. The
        paper's algorithm alone: ``retry_guards=(), retry_weights=()``.
    retry_quality, retry_margin : float
        The variants are tried only when the first valid mesh has a corner
        whose scaled Jacobian is below ``retry_quality`` and below what the
        face's corners allow (``min(0.6, 0.9 sin θ_min)``, ``_worst.face_bound``)
        plus ``retry_margin``: on real parts most faces mesh well the first
        time, and four pipelines per face were most of the time spent on them.
        Measured on the 13 parts of ``../shared/real-step`` (183 faces through
        this pipeline, 144 of them below 0.75 first): a variant gained 0.01 or
        more on 23 faces, 17 of them below their corner bound. A margin of 0.1
        skips the variants on 57 faces (0.8 s of the 6.1 s spent on these
        faces) and loses one gain (0.734 -> 0.809, far above its bound 0.6);
        0.05 skipped 77 but lost the benchmark L-bracket's 0.734 (0.666) and
        the graded rotated squares' 0.717 (0.693).
    mapped : bool
        Mesh four-sided faces (four corners, opposite sides with equal
        segment counts) by transfinite interpolation, and other rectilinear
        faces without holes (corners near multiples of 90°, segment counts
        that close in index space) by submapping, when that mesh is valid
        and as good as the corners allow, and no edge is more than twice the
        size asked there (``_mapped``, beyond the paper: a perfectly regular
        grid, at a fraction of the cost).
    boundary_trade : bool
        Where the size falls steeply inward from a flat boundary (the coarse
        side of a grading), a small face (``retry_below`` boundary nodes at
        most) is meshed once more with the make-up's boundary trade
        (``_lookahead.boundary_trade``, beyond the paper: 5s moved onto that
        boundary), kept if it has fewer irregular nodes and its worst element
        is as good (within 0.01) as without.
    anneal : bool
        On a steeply graded face (as for ``boundary_trade``) of at most
        ``ANNEAL_QUADS`` quads, the chosen mesh's edges are also swapped by
        simulated annealing under the regularity count
        (``_lookahead.count_anneal``, beyond the paper: ``ANNEAL_SEEDS`` runs),
        and each result smoothed and repaired; the one with the fewest
        irregular interior nodes is kept if it has fewer than the mesh it came
        from, no more irregular nodes counting the boundary's, a worst element
        no worse than ``min(bound, worst - 0.01)`` and at most 2.5 points fewer
        of its edges within [h/√2, √2 h]. If one is kept, a second round of
        runs starts from it (``ANNEAL_ROUNDS``), judged the same way. On a
        face of at most ``BEAM_QUADS`` quads, each candidate's nodes are
        polished for edges in range first (``_smooth.range_polish``), and a
        beam search over swaps goes on from the kept mesh
        (``_beam.count_beam``, ``_beam_descent``).
    worst_pass : bool
        After the pipeline, repair the quads whose worst corner is under
        ``min(0.6, 0.9 sin θ_min)`` of the face's sharpest corner (``_worst``,
        beyond the paper: swaps, pillows at flat boundary corners, min-max
        smoothing; free on faces already at that bound).
    rings : bool
        Grow structured layers of quads around every smooth convex hole
        before splitting the rest (``_rings``, beyond the paper: a regular
        first layer where stress concentrates).
    """

    split: SplitOptions = field(default_factory=SplitOptions)
    makeup: bool = True
    lookahead: bool = True
    glide: bool = True
    smooth: bool = True
    smooth_iterations: int = 12
    size_weight: float = 0.5
    min_jacobian: float = 1e-6
    repair_rounds: int = 3
    compiled: bool | None = None
    retry_guards: tuple = (float(np.deg2rad(8.0)),)
    retry_weights: tuple = (STRUCTURED_WEIGHTS,)
    tip_angle: float = float(np.deg2rad(12.0))
    retry_below: int = 400
    retry_quality: float = 0.75
    retry_margin: float = 0.1
    mapped: bool = True
    worst_pass: bool = True
    rings: bool = True
    boundary_trade: bool = True
    anneal: bool = True

    def __post_init__(self):
        # asked for explicitly, a missing numba is the user's to fix (an extra to
        # install), not a meshing failure that errors="skip" would file under a face
        if self.compiled:
            from ._kernels import require_kernels

            require_kernels()


#: how much better (in worst scaled Jacobian) a retry variant must be to be kept
_REAL_GAIN = 0.01
#: the repair rounds end when a round leaves at least this many invalid quads, and no fewer
_HOPELESS = 1000


def _check_loops(loops):
    out = []
    for k, lp in enumerate(loops):
        X = np.asarray(lp, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 2 or len(X) < 3:
            raise GeometryError(f"loop {k} must be (K >= 3, 2) points, got {X.shape}")
        if not np.isfinite(X).all():
            raise GeometryError(f"loop {k} has NaN or infinite coordinates")
        a = signed_area(X)
        want = 1 if k == 0 else -1
        if a * want <= 0:
            kind = "outer loop must be counter-clockwise" if k == 0 else "holes must be clockwise"
            raise GeometryError(f"loop {k}: {kind} (signed area {a:.6g})")
        out.append(X)
    total = sum(len(x) for x in out)
    if total % 2:
        raise GeometryError(
            f"a quad mesh needs an even number of boundary nodes; the loops have {total}"
        )
    return out


def mesh_face_loops(loops, size, *, options: FaceOptions | None = None):
    """Mesh a planar face bounded by fixed, already discretized loops.

    Parameters
    ----------
    loops : list of (K_i, 2) arrays
        ``loops[0]`` outer boundary counter-clockwise, ``loops[1:]`` holes
        clockwise; no repeated closing point; an even total of nodes.
    size : SizeFunction
        Requested size in the same plane coordinates.
    options : FaceOptions, optional

    Returns
    -------
    points : (N, 2) float64
        ``points[:sum K_i]`` are the given boundary nodes, in order, unmoved.
    quads : (M, 4) int64
        Counter-clockwise quads.
    sizes : (N,) float64
        Requested size at each node.
    """
    opt = options or FaceOptions()
    loops = _check_loops(loops)
    nb = sum(len(x) for x in loops)
    if opt.rings and len(loops) > 1:  # the rest of the face inside the rings' last layers
        rest = partial(mesh_face_loops, size=size, options=replace(opt, rings=False))
        done = mesh_with_rings(loops, size, rest)
        if done is not None:
            return done
    if opt.mapped and len(loops) == 1:
        done = try_mapped(loops[0])
        if done is None:
            done = try_submapped(loops[0])
        if done is not None:
            P, quads = done
            h = np.full(len(P), size.constant) if size.constant is not None else size(P)
            if follows_size(P, quads, h):
                return P, quads, h
    compiled = opt.compiled
    if compiled is None:
        from ._kernels import auto_kernels

        compiled = auto_kernels(nb) is not None
    # The boundary trade (more regular where the size grows steeply inward)
    # remeshes the chosen variant once more with it, kept if that has fewer
    # irregular nodes (boundary nodes counted against their angle) and is as
    # good in worst element (within _REAL_GAIN): the worst-element pass cannot
    # always mend what a boundary node in three quads squeezes (rail_coarse:
    # 0.559 with the trade, 0.629 without). If that gains nothing, the other
    # variants are tried with it too, and one kept only for a real gain, a
    # tenth fewer irregular nodes: another split changes the mesh everywhere
    # (the graded Kirsch plate, h0 = 0.003, rate 0.1: 150 against 154, but its
    # first layer at the hole changed and its Kt error went +2.84 → +3.12 %)
    out = _variants(loops, nb, size, replace(opt, boundary_trade=False), compiled)
    if opt.boundary_trade and nb <= opt.retry_below and steep_boundary(loops, size):
        n_out = _irregular(out, nb)
        for single, need in ((True, n_out - 1), (False, int(0.9 * n_out))):
            again = replace(opt, split=out[4] if single else opt.split, boundary_trade=True)
            try:
                alt = _variants(loops, nb, size, again, compiled, single=single)
            except MeshingError:
                continue
            if alt[0] >= out[0] - _REAL_GAIN and _irregular(alt, nb) <= need:
                out = alt
                break
            if single and len(alt[2]) == len(out[2]) and np.array_equal(alt[2], out[2]):
                break  # nothing traded on this split: the others are not tried for it
    if opt.anneal and nb <= opt.retry_below and len(out[2]) <= ANNEAL_QUADS:
        if not _flattened(size) and steep_boundary(loops, size):
            out = _annealed(loops, nb, size, opt, compiled, out)
    return out[1:4]


#: the regularity anneal runs on steeply graded faces of at most this many quads
ANNEAL_QUADS = 200
#: its runs (seeds) and swaps sampled per run, fewer on a face of fewer than
#: ``ANNEAL_FULL`` quads (in proportion)
ANNEAL_SEEDS = 8
ANNEAL_STEPS = 60000
ANNEAL_FULL = 80
#: rounds of runs, each from the best mesh so far (smoothed: its corners judged
#: where they now are), until one finds nothing better
ANNEAL_ROUNDS = 2
#: the starting temperatures of the runs, in turn
ANNEAL_TEMPERATURES = (0.3, 0.45)
#: ... and only if at least this many, and this share, of its interior nodes are
#: irregular (the gap-capped faces of the real parts at 3-6 % gained nothing
#: and cost 0.5-0.9 s each: 12 faces of kicad_shield_clip, 3.4 -> 13 s)
ANNEAL_MIN_IRREGULAR = 4
ANNEAL_MIN_SHARE = 0.1
#: each candidate's nodes are moved to put more edges in range (``_smooth.range_polish``,
#: on faces of at most ``BEAM_QUADS`` quads) ...
ANNEAL_POLISH = True
#: ... unless its edges in range are more than this under the floor before it (on
#: the 1 × 0.3 strip's candidates the polish gained about 0.1 at most)
_POLISH_REACH = 0.12
#: how much of the edges in range a more regular annealed mesh may lose
_RANGE_SLACK = 0.025


def _annealed(loops, nb, size, opt, compiled, out):
    """``out`` or a more regular mesh from :func:`_lookahead.count_anneal` (``FaceOptions.anneal``).

    The greedy make-up ends each column of a steep grading at its own 3-5
    pair or 3 under a 6; annealing the swaps finds meshes whose rows turn
    back to the fine edge around shared 3s (the 1 × 0.4 strip: 9 → 6
    irregular interior nodes of 67, gmsh 10 of 81). If a round keeps a
    mesh, the next starts from it, smoothed: the corner guards then judge
    its boundary corners where they now are, and the runs reach meshes the
    first could not (the 1 × 0.3 strip: 13 → 12 irregular nodes counting the
    boundary's, edges in range 79.7 → 81.3 %; ``l_bracket_coarse`` 8 → 5
    irregular interior nodes of 43). Each round is judged against ``out``,
    and a later one also against the mesh it starts from: its worst element
    no worse than that one's by 0.01 and its edges in range by 2.5 points
    (on the coarse plate with a hole of ``test_calculix`` a second round
    would take 12 → 11 irregular interior nodes at a worst SJ 0.684 → 0.632).
    Then the beam descent (:func:`_beam_descent`) goes on from the best.
    ``out`` is a ``_variants`` tuple; so is the result.
    """
    worst0, P0, Q0, h0, split = out
    score0 = _regularity(P0, Q0, h0, nb)
    n_inner = int(np.count_nonzero(np.bincount(Q0.ravel(), minlength=len(P0))[nb:]))
    if score0[0] < max(ANNEAL_MIN_IRREGULAR, ANNEAL_MIN_SHARE * n_inner):
        return out  # regular enough: the runs are not worth their time
    if not compiled and opt.compiled is None:
        compiled = _annealing_kernels()
    judge = _Judge(loops, nb, size, opt, compiled, out, score0)
    best, best_score = out, score0
    seen = [Q0]
    steps = int(ANNEAL_STEPS * min(1.0, len(Q0) / ANNEAL_FULL))
    kernels = get_kernels() if compiled else None  # the same runs, compiled
    for _ in range(ANNEAL_ROUNDS):
        start, start_score = best, best_score
        Ps, Qs, fixed, cheap = _anneal_start(start, nb)
        for seed in range(ANNEAL_SEEDS):
            t0 = ANNEAL_TEMPERATURES[seed % len(ANNEAL_TEMPERATURES)]
            Q = count_anneal(Ps, Qs, fixed, cheap, steps, seed, t0=t0, kernels=kernels)
            if any(len(Q) == len(S) and np.array_equal(Q, S) for S in seen):
                continue
            seen.append(Q)
            got = judge(start, start_score, Q, best_score)
            if got is not None and got[1][:2] + (-got[0][0],) < best_score[:2] + (-best[0],):
                best, best_score = got
        if best is start:
            break  # this round found nothing better: another from the same mesh would not
    if best is not out and len(Q0) <= BEAM_QUADS:
        best = _beam_descent(judge, best, best_score)
    return best


def _annealing_kernels() -> bool:
    """Whether the kernels are loaded for an anneal (``compiled=None``), even on a small face.

    ``auto_kernels`` loads them once a process has meshed a few hundred
    boundary nodes (numba costs about a second to load), but an annealed face
    costs the reference seconds more than that (the 1 × 0.3 strip alone in a
    fresh process: 4.3 s against 0.9 s with the kernels, the same mesh).
    With a cold cache ``auto_kernels`` starts the compile in the background
    and the reference goes on.
    """
    from ._kernels import _LOAD_AFTER, auto_kernels

    return auto_kernels(_LOAD_AFTER + 1) is not None


def _anneal_start(start, nb):
    """``(points, quads, fixed, cheap)`` of a mesh the swaps start from (anneal or beam).

    ``cheap``: the flat boundary nodes where the size falls steeply inward,
    where a node in three quads costs 1/4 (``_lookahead.boundary_trade``).
    """
    _, Ps, Qs, hs, _ = start
    fixed = np.zeros(len(Ps), dtype=bool)  # the repairs of a kept mesh may add nodes
    fixed[:nb] = True
    cheap = fixed & (ideal_valence(Ps, Qs, fixed) == 2) & _steep(Ps, Qs, hs, STEEP)
    return Ps, Qs, fixed, cheap


class _Judge:
    """Smooths a candidate topology and judges it against ``out`` and the mesh it came from.

    A candidate is kept only if it has fewer irregular interior nodes than
    ``out``, no more counting the boundary's, a worst element no worse than
    ``min(bound, worst(out) - 0.01)`` and at most ``_RANGE_SLACK`` fewer edges
    in range; against the mesh it came from (when that is not ``out``), a
    worst element within 0.01 and edges in range within ``_RANGE_SLACK`` (a
    beam step: its worst element within ``BEAM_SLACK``, its edges judged
    against ``out`` only, since the polish puts many more in range than
    ``out`` had and a later step would otherwise have to keep them all).
    Each candidate is smoothed, repaired, worst-passed and (on a face of at
    most ``BEAM_QUADS`` quads) polished before it is judged.
    """

    def __init__(self, loops, nb, size, opt, compiled, out, score0):
        self.nb, self.size, self.opt, self.compiled = nb, size, opt, compiled
        self.out, self.score0 = out, score0
        self.bound = face_bound(loops)
        self.need = min(self.bound, out[0] - _REAL_GAIN)
        self.polish = ANNEAL_POLISH and len(out[2]) <= BEAM_QUADS

    def __call__(self, start, start_score, Q, best_score, beam=False):
        """``((worst, P, Q, h, split), score)`` of topology ``Q`` from ``start``, or None."""
        nb, size, opt = self.nb, self.size, self.opt
        Ps, _, hs = start[1], start[2], start[3]
        if _valence_counts(Ps, Q, nb) >= best_score[:2]:
            return None  # the repairs after smoothing add defects (pillows), seldom remove one
        fixed = np.arange(len(Ps)) < nb
        try:
            P, Q, h = _smoothed(Ps.copy(), Q, hs.copy(), fixed, size, opt, self.compiled)
        except MeshingError:
            return None
        if _valence_counts(P, Q, nb) >= best_score[:2]:
            return None  # nor does the worst pass, which costs more than the rest: not run for it
        worst = float(corner_jacobians(P, Q).min())
        if opt.worst_pass and worst < self.bound:
            P, Q, h = improve_worst(P, Q, h, nb, self.bound, compiled=self.compiled)
            if size.constant is None:
                h = size(P)
            worst = float(corner_jacobians(P, Q).min())
        floor = (self.need, self.score0[2] - _RANGE_SLACK)
        if start is not self.out and not beam:  # a later round loses nothing against its start
            floor = (
                max(floor[0], start[0] - _REAL_GAIN),
                max(floor[1], start_score[2] - _RANGE_SLACK),
            )
        elif start is not self.out:  # a beam step: its worst element as good within BEAM_SLACK
            floor = (max(floor[0], start[0] - BEAM_SLACK), floor[1])
        if self.polish:
            if _regularity(P, Q, h, nb)[2] < floor[1] - _POLISH_REACH:
                return None  # further from the floor than the polish ever takes it
            kernels = get_kernels() if self.compiled else None  # the same points, compiled
            P = range_polish(P, Q, np.arange(len(P)) < nb, size, kernels=kernels)
            if size.constant is None:
                h = size(P)
            worst = float(corner_jacobians(P, Q).min())
        score = _regularity(P, Q, h, nb)  # h: the size at P (_smoothed's, or evaluated above)
        if worst < floor[0] or score[2] < floor[1]:
            return None
        if score[0] >= self.score0[0] or score[1] > self.score0[1]:
            return None
        return (worst, P, Q, h, start[4]), score


#: the polish and the beam descent (after a kept anneal) run on faces of at most
#: this many quads (as_nist_ctc_01's two letter faces of about 180 quads: the
#: polish alone cost 1.4 s there) ...
BEAM_QUADS = 100
#: ... in rounds, each a search of this depth and width, whose first meshes are
#: smoothed and judged
BEAM_ROUNDS = 8
BEAM_DEPTH = 10
BEAM_WIDTH = 30
BEAM_CANDIDATES = 16
#: how much worse than the mesh it starts from a beam step's worst element may be
BEAM_SLACK = 0.02


def _beam_descent(judge, best, best_score):
    """``best`` or a more regular mesh from :func:`_beam.count_beam` searches, round by round.

    The anneal stops where a 5 must travel several elements to the boundary
    through meshes that each cost more; a beam search follows such paths (the
    1 × 0.3 strip: 9 → 7 irregular interior nodes of 58). Each round searches
    from the best mesh so far, smooths (and polishes) the ``BEAM_CANDIDATES``
    meshes it found with the fewest irregular nodes (interior, then counting
    the boundary's, then by cost) and keeps the best that ``judge`` accepts
    and that is more regular (interior, then all nodes) than the start; the
    rounds end when one keeps nothing.
    """
    nb = judge.nb
    kernels = get_kernels() if judge.compiled else None  # the same search, compiled
    for _ in range(BEAM_ROUNDS):
        start, start_score = best, best_score
        Ps, Qs, fixed, cheap = _anneal_start(start, nb)
        found, _ = count_beam(
            Ps, Qs, fixed, cheap, depth=BEAM_DEPTH, width=BEAM_WIDTH, kernels=kernels
        )
        ranked = sorted(found, key=lambda f: (_valence_counts(Ps, f[2], nb), f[0]))
        for _, _, Q in ranked[:BEAM_CANDIDATES]:
            got = judge(start, start_score, Q, best_score, beam=True)
            if got is not None and got[1][:2] + (-got[0][0],) < best_score[:2] + (-best[0],):
                best, best_score = got
        if best is start:
            break
    return best


def _flattened(size) -> bool:
    """Whether ``size`` is a curved face's flat plane (``_surface.FlatSize``).

    There the flat mesh's worst element is not the surface's (a cone's
    flattening: 0.51 on the surface without the anneal, 0.16 with it), so the
    anneal, judged flat, is not tried.
    """
    from ._surface import FlatSize

    return isinstance(getattr(size, "size", None), FlatSize)


def _regularity(P, quads, h, nb):
    """(irregular interior nodes, irregular nodes with the boundary's, share of edges in range).

    The counts are :func:`_valence_counts`; an edge is in range when its
    length over the mean ``h`` of its ends lies in [1/√2, √2] (as ``quality``
    counts).
    """
    e, _ = unique_edges(quads)
    r = np.hypot(*(P[e[:, 0]] - P[e[:, 1]]).T) / (0.5 * (h[e[:, 0]] + h[e[:, 1]]))
    in_range = float(np.mean((r >= 2**-0.5) & (r <= 2**0.5)))
    return (*_valence_counts(P, quads, nb), in_range)


def _valence_counts(P, quads, nb) -> tuple[int, int]:
    """(interior nodes not in four quads, nodes not in their ideal number of quads).

    Boundary nodes (the first ``nb``) are judged against ``round(θ / 90°)`` at
    their angle θ (``_swap.ideal_valence``).
    """
    fixed = np.zeros(len(P), dtype=bool)
    fixed[:nb] = True
    val = np.bincount(quads.ravel(), minlength=len(P))
    used = val > 0
    inner = int(np.count_nonzero((val != 4) & used & ~fixed))
    every = int(np.count_nonzero((val != ideal_valence(P, quads, fixed)) & used))
    return inner, every


def _irregular(variant, nb) -> int:
    """Nodes of a ``_variants`` mesh not in their ideal number of quads (boundary: by angle)."""
    _, P, quads, _, _ = variant
    return _valence_counts(P, quads, nb)[1]


#: the horn modes of a face that failed every variant (``_horn_fallback``): with the
#: make-up, then without it and the walked nodes held, then without it and free
_HORNS = ((True, False), (False, True), (False, False))


def _horned(loops) -> bool:
    """Whether a face has a horn: a corner under ``HORN_CORNER`` or two loops that touch.

    Only such faces get the horn mode (:func:`_horn_fallback`); any other face
    that fails is left to the caller's refinement, which meshes it better.
    """
    for X in loops:
        nxt, prv = np.roll(X, -1, axis=0) - X, np.roll(X, 1, axis=0) - X
        ang = np.arctan2(nxt[:, 0] * prv[:, 1] - nxt[:, 1] * prv[:, 0], (nxt * prv).sum(1))
        if (np.where(ang < 0, ang + 2 * np.pi, ang) < HORN_CORNER).any():
            return True
    if len(loops) < 2:
        return False
    pts = np.concatenate(loops)  # a shared point, as _split._Splitter._join_touching finds it
    tol = 1e-9 * max(float(np.hypot(*np.ptp(pts, axis=0))), np.finfo(float).tiny)
    return len(np.unique(np.floor((pts - pts.min(0)) / tol), axis=0)) < len(pts)


#: a corner under this (a tangency: a 0° CAD corner, a chord's angle off it) is a horn
HORN_CORNER = float(np.deg2rad(2.0))


def _horn_fallback(loops, nb, size, opt, compiled, lattices, made):
    """A face that failed every variant, meshed again in horn mode (beyond the paper).

    A thin horn (a corner of a degree or less, or a sliver narrower than the
    size: ``occt_bug32596_abc_0_13``'s 0° spikes, ``occt_bug27453_165-174_piattello``'s
    faces 3 and 121) has grazing splitting lines that no smoothing untangles, and a
    kite with unequal legs there is flat. In horn mode a kite is made only with a
    corner's sine above ``KITE_MIN_SINE`` at ``b`` and ``t``, the splitter walks a
    row of quads into the sharp corners left (``_split._Splitter._walk_tips``),
    and a repair that fails falls back to the split's nodes where the smoothing
    inverted quads (``_geom2d.blended_valid``). Tried with the make-up, then
    without it (its merges can pull the row off the horn's sides), the walked
    nodes held and then free. Only on failure, and only for a face with a horn
    (:func:`_horned`), so a face that meshes is the same. ``(worst, P, quads, h,
    split)`` or None.
    """
    if not _horned(loops):
        return None
    for makeup, hold in _HORNS:
        try:
            P, quads, h = _pipeline(
                loops, nb, size, replace(opt, makeup=makeup), compiled, lattices, made,
                horn=2 if hold else 1,
            )  # fmt: skip
        except MeshingError:
            continue
        return float(corner_jacobians(P, quads).min()), P, quads, h, opt.split
    return None


def _variants(loops, nb, size, opt, compiled, single=False):
    """``(worst SJ, points, quads, sizes, split options)`` of the best variant (worst pass done).

    ``single``: only ``opt.split``, no retry variant.
    """
    # The guard against flat fixed corners trades constraint for quality, and
    # the weights of eq. (1) angles for structure; on small faces (cheap to
    # mesh several times) the alternatives are tried too and the valid mesh
    # with the best worst element is kept (a later variant only if it is
    # better by _REAL_GAIN: variants are for real gains, not for noise that
    # would trade a symmetric mesh for a marginally better one).
    # On larger faces they are tried only if the first variant fails.
    guards = [opt.split.flat_angle_guard]
    guards += [g for g in opt.retry_guards if g != guards[0] and not single]
    weights = [opt.split.weights]
    weights += [w for w in opt.retry_weights if w != weights[0] and not single]
    best, first_error = None, None
    lattices, made = {}, {}
    bound = face_bound(loops)
    good_enough = min(opt.retry_quality, bound + opt.retry_margin)
    for w, g in ((w, g) for w in weights for g in guards):
        if best is not None and (nb > opt.retry_below or best[0] >= good_enough):
            break
        split = replace(opt.split, flat_angle_guard=g, weights=w)
        try:
            P, quads, h = _pipeline(
                loops, nb, size, replace(opt, split=split), compiled, lattices, made
            )
        except MeshingError as exc:
            first_error = first_error or exc
            continue
        worst = float(corner_jacobians(P, quads).min())
        if best is None or worst > best[0] + _REAL_GAIN:
            best = (worst, P, quads, h, split)
    if best is None:
        best = _horn_fallback(loops, nb, size, opt, compiled, lattices, made)
    if best is None:
        raise first_error
    worst, P, quads, h, split = best
    if opt.smooth and opt.worst_pass and worst < bound:
        P, quads, h = improve_worst(P, quads, h, nb, bound, compiled=compiled)
        if size.constant is None:
            h = size(P)
        worst = float(corner_jacobians(P, quads).min())
    return worst, P, quads, h, split


def _sharp_tips(loops, tip_angle, min_sine=0.0):
    """Kite quads for boundary corners sharper than ``tip_angle`` (beyond the paper).

    A corner of a few degrees leaves the splitter no acceptable line, and the
    thin wedge next to it is where untangling fails. So each such corner
    ``tip`` with neighbours ``b`` (before) and ``t`` (after) gets its own quad
    ``[b, tip, t, m]``: a kite with right angles at ``b`` and ``t`` (``m`` on
    the bisector at ``L / cos(θ/2)``, ``L`` the mean leg). The loop to split
    has ``m`` in place of ``tip``, so the node count and its parity are kept;
    ``m`` is freed afterwards.

    ``min_sine``: no kite with a corner at ``b`` or ``t`` of a smaller sine
    (:func:`_geom2d.kite_node`; horn mode, :func:`_horn_fallback`).

    Returns the loops to split and a list of ``(global tip index, b, t, m xy)``.
    """
    out, tips, offset = [], [], 0
    for X in loops:
        X = X.copy()
        K = len(X)
        if K >= 6:
            nxt = np.roll(X, -1, axis=0) - X
            prv = np.roll(X, 1, axis=0) - X
            ang = np.arctan2(nxt[:, 0] * prv[:, 1] - nxt[:, 1] * prv[:, 0], (nxt * prv).sum(1))
            ang = np.where(ang < 0, ang + 2 * np.pi, ang)
            used = np.zeros(K, dtype=bool)
            for k in np.flatnonzero(ang < tip_angle):
                kb, kt = (k - 1) % K, (k + 1) % K
                if used[[kb, k, kt]].any():
                    continue
                m = kite_node(X[k], nxt[k], prv[k], ang[k], min_sine=min_sine)
                if m is None:
                    continue  # legs too unequal for a decent kite
                tips.append((offset + k, offset + kb, offset + kt, m))
                used[[kb, k, kt]] = True
                X[k] = m
        out.append(X)
        offset += K
    return out, tips


def _pipeline(loops, nb, size, opt, compiled, lattices=None, made=None, horn=0):
    """Split, make up, smooth and repair one face (see the module docstring).

    ``horn``: 0, or the horn mode of :func:`_horn_fallback` (1; 2 with the
    walked nodes held fixed).

    ``made``: a dict for the variants of one face (``_variants``): a variant whose
    split is another's, to the bit, with the same guard, gets that variant's mesh
    (or error) without the make-up and smoothing again (they depend on nothing else).
    """
    strict = KITE_MIN_SINE if horn else 0.0
    split_input, tips = (
        _sharp_tips(loops, opt.tip_angle, strict) if opt.tip_angle > 0 else (loops, [])
    )
    walked = [] if horn else None  # horn mode: the nodes walked into sharp corners
    P, quads, h = split_loops(
        split_input, size, opt.split, compiled=compiled, lattices=lattices, walked=walked
    )
    tips = (tips, (walked if horn == 2 else []), bool(horn))
    if made is None:
        return _after_split(loops, nb, size, opt, compiled, P, quads, h, tips)
    key = (P.shape, P.tobytes(), quads.shape, quads.tobytes(), h.tobytes())
    key += (opt.split.flat_angle_guard, opt.makeup, horn)
    if key not in made:
        try:
            made[key] = _after_split(loops, nb, size, opt, compiled, P, quads, h, tips)
        except MeshingError as exc:
            made[key] = exc
    if isinstance(made[key], MeshingError):
        raise made[key]
    return made[key]


def _after_split(loops, nb, size, opt, compiled, P, quads, h, tips):
    """:func:`_pipeline` after the split: the tips back, make-up, smoothing and repair.

    ``tips``: the kites of :func:`_sharp_tips`, the walked nodes to hold fixed and
    whether in horn mode (:func:`_horn_fallback`)."""
    tips, held, horn = tips
    fixed = np.zeros(len(P), dtype=bool)
    fixed[:nb] = True
    fixed[held] = True
    if tips:
        # the tips come back: the split's node at the tip is the free node m
        P = P.copy()
        extra = []
        for k, (tip, b, t, m_xy) in enumerate(tips):
            m = len(P) + k
            quads = np.where(quads == tip, m, quads)
            extra.append(m_xy)
            P[tip] = np.concatenate(loops)[tip]
            quads = np.vstack([quads, [[b, tip, t, m]]])
        P = np.vstack([P, np.array(extra)])
        h = np.concatenate([h, h[[t[0] for t in tips]]])
        fixed = np.concatenate([fixed, np.zeros(len(tips), dtype=bool)])
    if opt.makeup:
        P, quads, h, fixed = make_up(
            P,
            quads,
            h,
            fixed,
            guard=opt.split.flat_angle_guard,
            lookahead=opt.lookahead,
            glide=opt.glide,
            compiled=compiled,
            trade=opt.boundary_trade,
        )
    return _smoothed(P, quads, h, fixed, size, opt, compiled, horn)


def _smoothed(P, quads, h, fixed, size, opt, compiled, horn=False):
    """Smooth and repair a made-up mesh (the end of :func:`_pipeline`); ``P, quads, h``.

    ``horn``: where the repair fails, the nodes of the quads the first smoothing
    inverted go back towards the split's (:func:`_geom2d.blended_valid`)."""
    smooth = partial(
        smooth_points,
        size=size,
        iterations=opt.smooth_iterations,
        size_weight=opt.size_weight,
        compiled=compiled,
    )
    split = (P, quads, h, fixed)  # what the horn mode falls back towards
    if opt.smooth:
        P = smooth(P, quads, fixed, h)
    smoothed = P
    # what smoothing could not make valid is pillowed and smoothed again; a round
    # that left more than _HOPELESS invalid quads, and no fewer than it found,
    # ends it: pillowing then only spreads the tangle, four times the nodes a
    # round (a face of 104 boundary nodes smoothed 42,451 nodes before it gave
    # up, the tea cup's worst second); small tangles keep every round, as their
    # failures' invalid nodes are where the caller refines
    before = None
    for _ in range(opt.repair_rounds):
        sj = corner_jacobians(P, quads)
        bad = np.flatnonzero((sj <= opt.min_jacobian).any(1))
        if not len(bad) or not opt.smooth:
            break
        if before is not None and len(bad) >= max(before, _HOPELESS):
            break
        before = len(bad)
        P, quads, h, fixed = pillow(P, quads, h, fixed, bad)
        P = smooth(P, quads, fixed, h)
    if horn and opt.smooth and (corner_jacobians(P, quads) <= opt.min_jacobian).any():
        P0, quads0, h0, fixed0 = split
        back = blended_valid(P0, smoothed, quads0, fixed0, opt.min_jacobian)
        if back is not None:
            P, quads, h = back, quads0, h0
    if size.constant is None:
        h = size(P)
    sj = corner_jacobians(P, quads)
    if (sj <= opt.min_jacobian).any():
        q, c = np.unravel_index(int(np.argmin(sj)), sj.shape)
        where = tuple(round(float(v), 6) for v in P[quads[q, c]])
        hint = "" if opt.smooth else " (smooth=False: the raw split is not repaired)"
        bad_nodes = np.unique(quads[(sj <= opt.min_jacobian).any(1)])
        raise MeshingError(
            f"could not make every quad valid: corner at {where} has scaled Jacobian "
            f"{sj[q, c]:.3g}{hint}",
            where=P[bad_nodes],
        )
    return P, quads, h
