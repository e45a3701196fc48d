"""Size-preserving smoothing with simultaneous untangling (§4.3).

The paper smooths with Giuliani's rezoning as modified in its ref. 34: every
free node minimises a distortion of the corner triangles around it, with a
term that keeps the prescribed size. cadquad uses the robust algebraic form of
the same group's later work (Escobar et al. 2003; Ruiz-Gironès, Roca, Sarrate
et al.): for each quad corner with edge vectors ``A = [e1, e2]`` and the target
corner ``W = h I`` (a right angle with legs ``h(x)``),

    S = A W^-1,   σ = det S,   σ_δ = (σ + sqrt(σ² + 4δ²)) / 2,
    η = |S|_F² / (2 σ_δ)                         (shape: 1 for a square corner)
    τ = (σ + 1 / σ_δ) / 2 - 1                    (size: 0 when det A = h²)
    E = η + w_size τ.

The shape term alone is scale invariant, so it cannot keep a grading; the
size term measured against ``h(x)`` is what preserves it (with it, a graded
mesh keeps its small elements where ``h`` is small). With ``δ = 0`` the energy
is infinite on an inverted corner, a barrier: a step that would invert an
element is never accepted, so smoothing never inverts. When the mesh enters
tangled (some ``σ < 1e-8``, inverted or flat), ``δ² = ε(ε - σ_min)``
with ``ε = 0.05`` (Escobar et al.) makes the energy finite and smooth across
``σ = 0`` and the minimisation untangles it; δ is recomputed every sweep and
drops to 0 as soon as every corner is clearly valid.

Each sweep is a Gauss-Seidel pass done colour by colour: nodes of one colour
share no quad, so they are moved together (vectorised) and each one's local
problem is exact. A node takes a Newton step on its local energy (exact
gradient and 2×2 Hessian, ``_local_newton``) with a backtracking line search that
only accepts decrease. Boundary nodes never move.
"""

from __future__ import annotations

from functools import lru_cache, partial

import numpy as np

from ._errors import MeshingError

__all__ = ["smooth_points", "smooth_mesh", "color_nodes", "range_polish"]

_EPS_TANGLE = 0.05
_EPS_FLAT = 1e-8  # corners with det S below this (normalised) count as tangled
_NEAR_FLAT = 0.05  # a node with a corner below this is pushed off the barrier faster
_GROW_STEPS = 30


@lru_cache(maxsize=64)
def _priorities(n: int) -> np.ndarray:
    """``color_nodes``' seeded permutation of ``n`` nodes (read-only, made once per ``n``)."""
    prio = np.random.default_rng(12345).permutation(n).astype(np.int64)
    prio.flags.writeable = False
    return prio


def color_nodes(quads: np.ndarray, free: np.ndarray, kern=None) -> list[np.ndarray]:
    """Split the free nodes into sets of which no two share a quad (Luby rounds).

    Priorities come from a seeded permutation, so the colouring, and hence
    the smoothed mesh, is deterministic. ``kern``: the compiled kernels, whose
    ``color_rounds`` makes the same rounds (integers only: the same colours).
    """
    n = len(free)
    prio = _priorities(n)
    if kern is not None:
        q = np.ascontiguousarray(quads, dtype=np.int64)
        f = np.ascontiguousarray(free, dtype=np.bool_)
        nodes, ptr, done = kern.color_rounds(q, f, prio, 1000)
        if not done:
            raise MeshingError("internal: node colouring did not finish")  # pragma: no cover
        return [nodes[ptr[c] : ptr[c + 1]] for c in range(len(ptr) - 1)]
    remaining = free.copy()
    colors = []
    flat = quads.ravel()
    for _ in range(1000):
        if not remaining.any():
            return colors
        p = np.where(remaining, prio, -1)
        qmax = p[quads].max(1)
        nodemax = np.full(n, -1, dtype=np.int64)
        np.maximum.at(nodemax, flat, np.repeat(qmax, 4))
        sel = remaining & (p == nodemax)
        colors.append(np.flatnonzero(sel))
        remaining &= ~sel
    raise MeshingError("internal: node colouring did not finish")  # pragma: no cover


def _corner_terms(Q: np.ndarray, h2: np.ndarray):
    """σ and |S|² of the four corners of quads ``Q`` (K, 4, 2); ``h2`` (K,) target h²."""
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    fro = (e1 * e1).sum(-1) + (e2 * e2).sum(-1)
    return det / h2[:, None], fro / h2[:, None]


class _ColorSet:
    """Quads around the nodes of one colour, and where the moving node sits."""

    def __init__(self, nodes: np.ndarray, quads: np.ndarray, node_pos: np.ndarray):
        mark = np.full(node_pos.shape[0], -1, dtype=np.int64)
        mark[nodes] = np.arange(len(nodes))
        local = mark[quads]  # (M, 4)
        hit = local >= 0
        qidx, corner = np.nonzero(hit)
        self.nodes = nodes
        self.qidx = qidx
        self.corner = corner
        self.owner = local[qidx, corner]  # index into nodes


def smooth_points(
    points: np.ndarray,
    quads: np.ndarray,
    fixed: np.ndarray,
    sizes: np.ndarray,
    *,
    size=None,
    iterations: int = 12,
    size_weight: float = 0.5,
    tol: float = 1e-3,
    compiled: bool | None = None,
) -> np.ndarray:
    """Smooth the free nodes of a planar quad mesh (see the module docstring).

    Parameters
    ----------
    points : (N, 2)
    quads : (M, 4) counter-clockwise
    fixed : (N,) bool — nodes that never move (the boundary)
    sizes : (N,) requested size at the nodes
    size : SizeFunction, optional
        Re-evaluated at the moved nodes every sweep so that ``h(x)`` follows them.
    iterations : int
        Cap on sweeps (each sweep visits every free node once).
    size_weight : float
        ``w_size``; 0 gives pure shape smoothing (the grading is then lost).
    tol : float
        Stop when no node moved more than ``tol * h``.
    compiled : bool, optional
        Use the numba kernel (default: when numba is installed) or the numpy
        reference (``False``); both move the same nodes in the same order.
    """
    P = np.array(points, dtype=np.float64, copy=True)
    quads = np.asarray(quads, dtype=np.int64)
    free = ~np.asarray(fixed, dtype=bool)
    if not free.any() or not len(quads):
        return P
    h = np.asarray(sizes, dtype=np.float64).copy()
    kern = None
    if compiled is None or compiled:
        from ._kernels import get_kernels

        kern = get_kernels()
    colors = color_nodes(quads, free, kern)
    if kern is not None:
        # node -> incident quads (ascending), the order the reference sums in
        flat = quads.ravel()
        order = np.argsort(flat, kind="stable")
        inc = (order // 4).astype(np.int64)
        ptr = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=len(P)))])
    else:
        sets = [_ColorSet(c, quads, P) for c in colors]
    active = free.copy()
    if kern is not None:
        # the whole loop in one kernel call (per-call overhead dominated small
        # faces), cut where h(x) is re-evaluated: after sweeps 1, 2, 4, 8, ...
        cnodes = np.concatenate(colors) if colors else np.zeros(0, dtype=np.int64)
        cptr = np.concatenate([[0], np.cumsum([len(c) for c in colors])]).astype(np.int64)
        variable = size is not None and size.constant is None
        it = 0
        while it < iterations:
            stop = min(iterations, max(1, 2 * it)) if variable else iterations
            it, done = kern.smooth_iterations(
                P, quads, h, cnodes, cptr, ptr, inc, size_weight, tol, free, active,
                it, stop, _EPS_TANGLE, _EPS_FLAT,
            )  # fmt: skip
            if done or it >= iterations:
                break  # (the last sweep's h would go unused: ``h`` is not returned)
            if variable:
                h[free] = size(P[free])
        return P
    for it in range(iterations):
        hq2 = (h[quads].mean(1)) ** 2
        smin = float(_corner_terms(P[quads], hq2)[0].min())
        # regularise while some corner is inverted or nearly flat: with the
        # pure barrier a node on a flat corner sees infinite energy on one side
        # and cannot move off it
        delta = np.sqrt(_EPS_TANGLE * (_EPS_TANGLE - smin)) if smin < _EPS_FLAT else 0.0
        if delta > 0:
            active = free.copy()  # while tangled, every node takes part
        moved = 0.0
        wake = np.zeros(len(P), dtype=bool)
        for cs in sets:
            moved = max(
                moved, _sweep_color(P, quads, hq2, h, cs, size_weight, delta, active, wake, tol)
            )
        if size is not None and size.constant is None and ((it + 1) & it) == 0:
            # h(x) follows the moved nodes after sweeps 1, 2, 4, 8, ...: nodes
            # move less and less, and a size field can be costly to evaluate
            h[free] = size(P[free])
        active = wake & free
        if (moved < tol or not active.any()) and delta == 0.0:
            break
    return P


def _corner_derivs(e1, e2, h2, w, delta):
    """Energy of corners with edge vectors ``e1``, ``e2`` (K, 2), and its partials.

    Returns ``E, E_s, E_f, E_ss, E_sf, s`` (each (K,)) of ``E(s, f)`` in the module
    docstring, with ``s = det[e1, e2] / h²`` and ``f = (|e1|² + |e2|²) / h²``.
    With ``δ = 0``, ``σ_δ = σ`` (``E`` is infinite where ``σ <= 0``); otherwise
    ``σ_δ' = σ_δ / r`` and ``σ_δ'' = 2δ² / r³`` with ``r = sqrt(σ² + 4δ²)``.
    The operations are written in the order of the compiled twin
    (``_kernels_nb._corner_derivs``) so both round alike.
    """
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    fro = (e1[:, 0] * e1[:, 0] + e1[:, 1] * e1[:, 1]) + (e2[:, 0] * e2[:, 0] + e2[:, 1] * e2[:, 1])
    s = det / h2
    f = fro / h2
    with np.errstate(divide="ignore", invalid="ignore"):
        if delta > 0:
            r = np.sqrt(s * s + 4.0 * delta * delta)
            sd = 0.5 * (s + r)
            sd1 = sd / r
            sd2 = 2.0 * delta * delta / (r * r * r)
        else:
            sd = np.where(s > 0, s, np.nan)
            sd1 = np.ones_like(s)
            sd2 = np.zeros_like(s)
        sd_2 = sd * sd
        sd_3 = sd_2 * sd
        e = f / (2.0 * sd) + w * (0.5 * (s + 1.0 / sd) - 1.0)
        e_f = 0.5 / sd
        e_sf = -0.5 * sd1 / sd_2
        e_s = f * e_sf + 0.5 * w * (1.0 - sd1 / sd_2)
        e_ss = f * (sd1 * sd1 / sd_3 - 0.5 * sd2 / sd_2) + 0.5 * w * (
            2.0 * sd1 * sd1 / sd_3 - sd2 / sd_2
        )
    return np.where(np.isnan(e), np.inf, e), e_s, e_f, e_ss, e_sf, s


def _moving_corners(x, pn, po, pp):
    """The three corners of a quad that move with its node ``x`` (the fourth does not).

    ``pn``, ``po``, ``pp``: the next, opposite and previous node (K, 2). Each
    corner is ``(e1, e2, ∂det/∂x, ∂fro/∂x, c)`` with ``∂²fro/∂x² = c I``.
    """
    a, b = pn - x, pp - x  # the corner at x itself
    c, d = po - pn, x - pn  # at the next node
    g, k = x - pp, po - pp  # at the previous node
    return (
        (a, b, np.column_stack([a[:, 1] - b[:, 1], b[:, 0] - a[:, 0]]), -2.0 * a - 2.0 * b, 4.0),
        (c, d, np.column_stack([-c[:, 1], c[:, 0]]), 2.0 * d, 2.0),
        (g, k, np.column_stack([k[:, 1], -k[:, 0]]), 2.0 * g, 2.0),
    )


def _local_newton(x, pn, po, pp, h2, w, delta):
    """Energy, gradient and Hessian in ``x`` of the three moving corners of each row.

    Exact derivatives of ``E(s(x), f(x))``: ``s`` is affine in ``x`` and ``f``
    quadratic with Hessian ``c I``, so
    ``∇E = (E_f ∇F + E_s ∇D) / h²`` and
    ``∇²E = (E_sf (∇F ∇Dᵀ + ∇D ∇Fᵀ) + E_ss ∇D ∇Dᵀ) / h⁴ + E_f c / h² I``.
    (Earlier versions took them by central differences: five more energy
    evaluations per node, and probes that crossed the barrier near a flat
    corner had to be retaken with smaller steps.)
    Returns ``(E, gx, gy, hxx, hxy, hyy)`` per row, corners summed in the order
    at x, next, previous, and the smallest normalised ``det`` of those corners.
    """
    out = [0.0] * 6
    smin = np.inf
    for k, (e1, e2, gd, gf, cf) in enumerate(_moving_corners(x, pn, po, pp)):
        e, e_s, e_f, e_ss, e_sf, s = _corner_derivs(e1, e2, h2, w, delta)
        smin = np.minimum(smin, s)
        h4 = h2 * h2
        gx = (e_f * gf[:, 0] + e_s * gd[:, 0]) / h2
        gy = (e_f * gf[:, 1] + e_s * gd[:, 1]) / h2
        diag = e_f * cf / h2
        hxx = (e_sf * (2.0 * gf[:, 0] * gd[:, 0]) + e_ss * gd[:, 0] * gd[:, 0]) / h4 + diag
        hxy = (e_sf * (gf[:, 0] * gd[:, 1] + gd[:, 0] * gf[:, 1]) + e_ss * gd[:, 0] * gd[:, 1]) / h4
        hyy = (e_sf * (2.0 * gf[:, 1] * gd[:, 1]) + e_ss * gd[:, 1] * gd[:, 1]) / h4 + diag
        terms = (e, gx, gy, hxx, hxy, hyy)
        out = list(terms) if k == 0 else [o + t for o, t in zip(out, terms)]
    return out, smin


def _sweep_color(P, quads, hq2, h, cs: _ColorSet, w, delta, active, wake, tol) -> float:
    sel = active[cs.nodes]
    nodes = cs.nodes[sel]
    k = len(nodes)
    if not k:
        return 0.0
    # the quads around the selected nodes, renumbered to the selection; the
    # other nodes of those quads are of other colours and stay put
    rank = np.cumsum(sel) - 1
    keep = sel[cs.owner]
    qidx = cs.qidx[keep]
    corner = cs.corner[keep]
    owner = rank[cs.owner[keep]]
    Q = quads[qidx]
    rows = np.arange(len(qidx))
    pn = P[Q[rows, (corner + 1) % 4]]
    po = P[Q[rows, (corner + 2) % 4]]
    pp = P[Q[rows, (corner + 3) % 4]]
    h2 = hq2[qidx]

    def per_node(values):
        return np.bincount(owner, weights=values, minlength=k)

    def energy(X):
        x = X[owner]
        e = [
            _corner_derivs(e1, e2, h2, w, delta)[0] for e1, e2, *_ in _moving_corners(x, pn, po, pp)
        ]
        return per_node((e[0] + e[1]) + e[2])

    x0 = P[nodes].copy()
    terms, row_smin = _local_newton(x0[owner], pn, po, pp, h2, w, delta)
    f0, gx, gy, hxx, hxy, hyy = (per_node(t) for t in terms)
    smin = np.full(k, np.inf)
    np.minimum.at(smin, owner, row_smin)
    with np.errstate(invalid="ignore", over="ignore"):
        det = hxx * hyy - hxy * hxy
    newton_ok = np.isfinite(det) & (det > 0) & (hxx > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dx = np.where(newton_ok, -(hyy * gx - hxy * gy) / det, 0.0)
        dy = np.where(newton_ok, -(-hxy * gx + hxx * gy) / det, 0.0)
    # where the local Hessian is not positive, a gradient step scaled to h
    with np.errstate(invalid="ignore"):
        gnorm = np.hypot(gx, gy)
    fallback = ~newton_ok | ~np.isfinite(dx) | ~np.isfinite(dy)
    with np.errstate(divide="ignore", invalid="ignore"):
        sc = np.where(gnorm > 0, 0.2 * h[nodes] / gnorm, 0.0)
    with np.errstate(invalid="ignore"):
        dx = np.where(fallback, -gx * sc, dx)
        dy = np.where(fallback, -gy * sc, dy)
    # never jump more than one element size in one step
    with np.errstate(invalid="ignore"):
        dn = np.hypot(dx, dy)
    cap = np.where(dn > 0.5 * h[nodes], 0.5 * h[nodes] / np.where(dn > 0, dn, 1), 1.0)
    d = np.column_stack([dx * cap, dy * cap])
    d[~np.isfinite(d).all(1) | ~np.isfinite(f0)] = 0.0
    alpha = np.ones(k)
    accepted = np.zeros(k, dtype=bool)
    xbest = x0.copy()
    fbest = f0.copy()
    for it in range(8):
        trial = x0 + alpha[:, None] * d
        ft = energy(trial)
        good = (~accepted) & np.isfinite(ft) & (ft < f0)
        xbest[good] = trial[good]
        fbest[good] = ft[good]
        if it == 0:
            full = good.copy()
        accepted |= good
        if accepted.all():
            break
        alpha = np.where(accepted, alpha, 0.5 * alpha)
    # Next to the barrier (a corner nearly flat) Newton only moves the node
    # off it by half its distance per sweep: a full step that was accepted
    # there is doubled while the energy keeps falling, up to 0.5 h
    grow = full & (smin < _NEAR_FLAT)
    mult = 2.0
    dlen = np.hypot(d[:, 0], d[:, 1])
    for _ in range(_GROW_STEPS):
        grow &= mult * dlen <= 0.5 * h[nodes]
        if not grow.any():
            break
        trial = x0 + mult * d
        ft = energy(trial)
        better = grow & np.isfinite(ft) & (ft < fbest)
        xbest[better] = trial[better]
        fbest[better] = ft[better]
        grow = better
        mult = 2.0 * mult
    P[nodes] = xbest
    disp = np.hypot(*(xbest - x0).T) / h[nodes]
    woke = nodes[disp > tol]
    if len(woke):
        mark = np.zeros(len(P), dtype=bool)
        mark[woke] = True
        wake[quads[mark[quads].any(1)].ravel()] = True
    return float(disp.max())


#: :func:`range_polish`: corners under this scaled Jacobian are penalised ...
POLISH_JACOBIAN = 0.7
#: ... and edges whose length over ``h`` is out of [1/√2, √2] shrunk by this (in log)
POLISH_MARGIN = 0.15
#: weight of the corner term against the edge term
POLISH_CORNER_WEIGHT = 10.0
POLISH_ITERATIONS = 300
#: how much the worst corner may lose (a corner held at the floor would stop every step)
POLISH_SLACK = 0.005
#: ... and it stops when 20 steps lower its energy by less than this share
POLISH_TOL = 1e-3
_BARRIER = 1e-3


def _polish_terms(P, h, edges, corners, floor, margin, s0, wc, grad=True):
    """Energy of :func:`range_polish` (``inf`` under the corner floor) and its gradient."""
    i0, i1 = edges
    cn, ci, cp = corners
    v = P[i0] - P[i1]
    L2 = (v * v).sum(1)
    lr = 0.5 * np.log(L2) - np.log(0.5 * (h[i0] + h[i1]))
    d = np.maximum(0.0, np.abs(lr) - (0.5 * np.log(2.0) - margin))
    e1, e2 = P[cn] - P[ci], P[cp] - P[ci]
    cr = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    n1, n2 = (e1 * e1).sum(1), (e2 * e2).sum(1)
    sj = cr / np.sqrt(n1 * n2)
    if not (sj >= floor).all():
        return np.inf, None
    dc = np.maximum(0.0, s0 - sj)
    near = sj < s0  # a log barrier at the floor, so that no step stalls against it
    gap = np.where(near, sj - floor, s0 - floor)
    E = float((d * d).sum() + wc * (dc * dc).sum() - _BARRIER * np.log(gap / (s0 - floor)).sum())
    if not grad:
        return E, None
    ge = (2.0 * d * np.sign(lr) / L2)[:, None] * v
    f = ((-2.0 * wc * dc - _BARRIER * near / gap) * sj)[:, None]
    g1 = f * (np.column_stack([e2[:, 1], -e2[:, 0]]) / cr[:, None] - e1 / n1[:, None])
    g2 = f * (np.column_stack([-e1[:, 1], e1[:, 0]]) / cr[:, None] - e2 / n2[:, None])
    at, n = np.concatenate([i0, i1, cn, cp, ci]), len(P)
    w = np.concatenate([ge, -ge, g1, g2, -(g1 + g2)])
    return E, np.column_stack([np.bincount(at, w[:, 0], n), np.bincount(at, w[:, 1], n)])


class _CompiledTerms:
    """:func:`_polish_terms` through the kernels (``_kernels_nb.polish_*``): the same floats.

    The kernels do the arithmetic in the reference's order (the gradient summed
    node by node in ``np.bincount``'s order); the logs and the sums stay
    numpy's (its SIMD log can differ from numba's in the last bit, its sums
    are pairwise), and the log of each edge's ``h`` is taken once per ``h``.
    """

    def __init__(self, kernels, edges, corners, floor, margin, s0, wc):
        self.k = kernels
        self.i0, self.i1 = (np.ascontiguousarray(a, dtype=np.int64) for a in edges)
        self.cn, self.ci, self.cp = (np.ascontiguousarray(a, dtype=np.int64) for a in corners)
        self.floor, self.s0, self.wc = floor, s0, wc
        self.c_edge = 0.5 * np.log(2.0) - margin
        ne, nc = len(self.i0), len(self.ci)
        self.L2, self.dd = np.empty(ne), np.empty(ne)
        self.sj, self.gap, self.dcdc = np.empty(nc), np.empty(nc), np.empty(nc)
        self.g = np.empty((ne + 2 * nc, 2))
        self.h = self.logh = None

    def __call__(self, P, h, grad=True):
        """``(energy, gradient)`` as :func:`_polish_terms` gives them."""
        k, i0, i1, cn, ci, cp = self.k, self.i0, self.i1, self.cn, self.ci, self.cp
        if h is not self.h:
            self.h, self.logh = h, np.log(0.5 * (h[i0] + h[i1]))
        if not k.polish_geometry(
            P, i0, i1, cn, ci, cp, self.floor, self.s0, self.L2, self.sj, self.gap
        ):
            return np.inf, None
        logL = np.log(self.L2)
        k.polish_squares(logL, self.logh, self.sj, self.c_edge, self.s0, self.dd, self.dcdc)
        barrier = np.log(self.gap / (self.s0 - self.floor)).sum()
        E = float(self.dd.sum() + self.wc * self.dcdc.sum() - _BARRIER * barrier)
        if not grad:
            return E, None
        G = np.empty((len(P), 2))
        k.polish_gradient(
            P, i0, i1, cn, ci, cp, logL, self.logh, self.c_edge, self.s0, self.gap, self.wc,
            _BARRIER, G, self.g,
        )  # fmt: skip
        return E, G


def range_polish(points, quads, fixed, size, *, iterations: int = POLISH_ITERATIONS, kernels=None):
    """Move the free nodes so that more edges have a length within [h/√2, √2 h].

    Beyond the paper (issue 16). The smoother's size term asks each corner for
    the area ``h²``, not for edges of length ``h``: on a steep grading it leaves
    stretched quads of the right area, and a fifth of the edges out of range
    (the 1 × 0.3 strip: 81 % in range). This minimises, by gradient descent
    (Barzilai-Borwein steps, backtracking until the energy drops), the squared
    excess of each edge's ``|log(L / h)|`` over ``log √2 - POLISH_MARGIN``
    (``h`` the mean of its ends', re-evaluated every 20 steps) plus
    ``POLISH_CORNER_WEIGHT`` times the squared shortfall of each corner's
    scaled Jacobian under ``POLISH_JACOBIAN``. No step may take a corner under
    the smaller of the input's worst corner and ``POLISH_JACOBIAN``, so the
    worst element never gets worse (nor does a valid mesh become invalid).
    Fixed nodes never move. Returns the new points. ``kernels``: the compiled
    kernels (``_kernels.get_kernels()``), which give the same points.
    """
    from ._quality import unique_edges

    P = np.array(points, dtype=np.float64, copy=True)
    Q = np.asarray(quads, dtype=np.int64)
    free = ~np.asarray(fixed, dtype=bool)
    e, _ = unique_edges(Q)
    edges = (e[:, 0], e[:, 1])
    corners = (np.roll(Q, -1, axis=1).ravel(), Q.ravel(), np.roll(Q, 1, axis=1).ravel())
    e1, e2 = P[corners[0]] - P[corners[1]], P[corners[2]] - P[corners[1]]
    sj0 = (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) / np.hypot(*e1.T) / np.hypot(*e2.T)
    floor = min(float(sj0.min()), POLISH_JACOBIAN) - POLISH_SLACK
    if not free.any() or floor <= 0:
        return P
    if kernels is not None:  # the same energies and gradients, compiled
        terms = _CompiledTerms(
            kernels, edges, corners, floor, POLISH_MARGIN, POLISH_JACOBIAN, POLISH_CORNER_WEIGHT
        )
    else:
        terms = partial(
            _polish_terms, edges=edges, corners=corners, floor=floor, margin=POLISH_MARGIN,
            s0=POLISH_JACOBIAN, wc=POLISH_CORNER_WEIGHT,
        )  # fmt: skip
    step, last, E = 1e-4, np.inf, np.inf
    for it in range(iterations):
        if it % 20 == 0:
            if E > (1.0 - POLISH_TOL) * last:
                break  # 20 steps (at one h) gained less than POLISH_TOL of the energy
            h = np.asarray(size(P), dtype=np.float64)
            E, G = terms(P, h)
            if not np.isfinite(E):
                return P  # pragma: no cover (the floor holds at every accepted step)
            last = E
        G[~free] = 0.0
        gg = float((G * G).sum())
        if gg < 1e-18:
            break
        while True:
            Pn = P - step * G
            En, Gn = terms(Pn, h)
            if En <= E - 1e-4 * step * gg:
                break
            step *= 0.5
            if step < 1e-12:
                return P
        Gn[~free] = 0.0
        s, y = Pn - P, Gn - G
        sy = float((s * y).sum())
        P, E, G = Pn, En, Gn
        step = min(1.0, float((s * s).sum()) / sy if sy > 0 else 2.0 * step)
    return P


def smooth_mesh(mesh, **options):
    """A smoothed copy of a planar :class:`~cadquad.QuadMesh` (2-D input only)."""
    from ._quadmesh import QuadMesh

    if not isinstance(mesh, QuadMesh):
        raise TypeError(f"smooth_mesh expects a QuadMesh, got {type(mesh).__name__}")
    P = np.asarray(mesh.points)
    if np.ptp(P[:, 2]) > 0:
        raise MeshingError("smoothed() works on planar meshes in the x-y plane")
    sizes = mesh.node_sizes
    if np.isnan(sizes).any():
        from ._quality import edge_lengths_at_nodes

        sizes = np.where(np.isnan(sizes), edge_lengths_at_nodes(mesh), sizes)
    new = smooth_points(P[:, :2], mesh.quads, mesh.boundary, sizes, **options)
    return mesh.with_points(np.column_stack([new, P[:, 2]]))
