"""Shepard sums over many points at a cost per query independent of their number (beyond the paper).

:class:`~cadquad.BoundarySizes` interpolates its prescribed sizes ``s_k`` at
points ``p_k`` by Shepard's weights: ``h(q) = N(q) / D(q)`` with
``D = Σ w_k``, ``N = Σ w_k s_k`` and ``w_k = 1 / |q - p_k|²``. Done
directly, every evaluation costs one distance per prescribed point; a face
of 25,000 quads evaluates its size field at about 300,000 points, so 1,444
points made the face cost 2.7 times its constant-size time.

The sums are split as in multilevel summation (Skeel, Tezcan & Hardy 2002,
there for ``1 / d``): ``1 / d² = (1 / d² - g_1) + (g_1 - g_2) + ... + g_L``,
where ``g_l`` is ``1 / d²`` softened inside the radius ``R_l = RATIO η_l``
(a cubic in ``d²`` matching ``1 / d²`` and its first three derivatives at
``R_l`` and staying below it: :func:`_kernel`) and ``η_l = η_1 STEP^(l-1)``.
Lattice ``l`` (``lattices[l - 1]``; nodes at spacing ``η_l`` over the points'
box) holds ``Σ_k g_l(|x - p_k|)`` and ``Σ_k g_l s_k``:

* the coarsest, ``L``, with at most ``TOP_NODES`` nodes, directly;
* each finer one as the next coarser interpolated (cubic Lagrange on 4 x 4
  nodes) plus ``Σ (g_l - g_(l+1))``, which vanishes beyond ``R_(l+1)`` and
  is scattered from each point to the nodes within that radius;
* a query takes lattice 1 interpolated plus ``Σ (1 / d² - g_1)`` over the
  points within ``R_1`` (found in a grid of cells of size ``R_1``), exactly.

So only smooth parts are interpolated, and the near part, where the field
varies on the scale of the points' spacing, is exact. ``R_1`` is chosen so
that about ``NEAR`` points share a cell of that size (the finest lattice at
most ``MAX_NODES``). On a coarse level the points are replaced by charges
on that level's lattice nodes (:func:`charges`, the adjoint of the
interpolation) where those are fewer than the points: a smooth kernel
summed over them is the kernel interpolated in its source argument.

Error. Cubic interpolation of ``1 / d²`` at spacing ``η`` has a relative
error of at most about ``5 (η / d)⁴`` (the Lagrange remainder with
``|∂⁴ d⁻²| = 120 d⁻⁶``), so at most ``5 / RATIO⁴`` (0.8 %) of the
interpolated part per level, and the near part is exact. If the weight
sums are off by a relative ``ε``, the value ``N / D`` is off by at most
``ε / (1 - ε)`` times the spread of the sizes (``max s - min s``): the value
is a weighted mean of the sizes whatever the weights, so a constant field
is reproduced exactly and the error scales with how much the sizes vary.
The bound is loose; measured on the benchmark plate and gear (1,444 to 6,144
points, sizes spanning a factor of 10, at random per point or graded across
the face, queries at random and beside the points): largest relative
deviation from the exact sum 0.13 %, 99th percentile 0.1 %, median 0.01 %
(``tests/test_sizes_fast.py`` holds it below 0.3 %). The value is clamped
to ``[min s, max s]`` (Shepard's own range) and, at a prescribed point, is
its size exactly (as the exact sum's).

Continuity: the near differences go to zero at their radius and the
interpolation is continuous across lattice cells, so the approximate field
is continuous inside the lattices' box; outside it (the points' box widened
by ``PAD`` of its size on each side) the sum is done exactly, so there it
can step by the approximation's error.

Cost: 8-22 ms to build (1,444-5,578 points on the plate), then about
70-110 ns per query, against 3.5-13 µs for the exact sum.

The numba kernels ``_shepard_nb`` transcribe :func:`direct_sums`,
:func:`charges`, :func:`refined` and :func:`level_sums` (same operations,
same order: the same lattices and values, tested bit for bit).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ShepardLevels", "EXACT_MAX"]

#: up to this many points the sums are done directly (cheaper than building)
EXACT_MAX = 256
#: softening radius in lattice spacings (the interpolation's accuracy)
RATIO = 5.0
#: spacing ratio between successive lattices
STEP = 2.0
#: the coarsest lattice has at most this many nodes (summed directly)
TOP_NODES = 256
#: most nodes of the finest lattice
MAX_NODES = 1 << 17
#: about this many points per occupied cell of radius ``R_1`` (the near work per query)
NEAR = 32.0
#: the lattices' box: the points' box widened by this fraction of its size (each side)
PAD = 0.1
#: below this squared distance a query is at the prescribed point (as the exact sum)
HIT2 = 1e-24
SIXTH = 1.0 / 6.0


def _kernel(d2: np.ndarray, inv_r2: float) -> np.ndarray:
    """``1 / d²`` softened inside ``R`` (``inv_r2 = 1 / R²``; 0: exact, floored at HIT2).

    With ``t = 1 - d² / R²``, ``R² / d² = 1 / (1 - t) = 1 + t + t² + t³ +
    t⁴ / (1 - t)``: the first four terms match ``1 / d²`` and its first three
    derivatives in ``d²`` at ``R`` and stay below it, at most ``4 / R²``.
    """
    if inv_r2 > 0.0:
        with np.errstate(divide="ignore"):
            far = 1.0 / d2
        t = 1.0 - d2 * inv_r2
        return np.where(d2 * inv_r2 < 1.0, inv_r2 * (1.0 + t * (1.0 + t * (1.0 + t))), far)
    return 1.0 / np.maximum(d2, HIT2)


def direct_sums(qx, qy, px, py, qd, qn, inv_r2):
    """``D = Σ g(|q - p_k|) qd_k`` and ``N = Σ g qn_k`` at each query, in the sources' order."""
    D = np.empty(len(qx))
    N = np.empty(len(qx))
    step = max(1, (1 << 18) // max(len(px), 1))
    for a in range(0, len(qx), step):
        dx = qx[a : a + step, None] - px
        dy = qy[a : a + step, None] - py
        w = _kernel(dx * dx + dy * dy, inv_r2)
        D[a : a + step] = np.cumsum(w * qd, axis=1)[:, -1]  # sequential, as the kernel
        N[a : a + step] = np.cumsum(w * qn, axis=1)[:, -1]
    return D, N


def _weights(t: np.ndarray):
    """Cubic Lagrange weights of the nodes -1, 0, 1, 2 at ``t`` in [0, 1]."""
    return (
        -t * (t - 1.0) * (t - 2.0) * SIXTH,
        (t + 1.0) * (t - 1.0) * (t - 2.0) * 0.5,
        -(t + 1.0) * t * (t - 2.0) * 0.5,
        (t + 1.0) * t * (t - 1.0) * SIXTH,
    )


def interpolated(qx, qy, x0, y0, eta, F):
    """``F[..., 0]`` and ``F[..., 1]``, given at ``(x0 + i eta, y0 + j eta)``, at each query.

    Cubic Lagrange interpolation on the 4 x 4 nodes around the query.
    """
    nx, ny = F.shape[0], F.shape[1]
    inv = 1.0 / eta  # multiplications, as the kernel (a division is slower)
    fx = (qx - x0) * inv
    fy = (qy - y0) * inv
    i = np.minimum(np.maximum(np.floor(fx).astype(np.int64), 1), nx - 3)
    j = np.minimum(np.maximum(np.floor(fy).astype(np.int64), 1), ny - 3)
    wx = _weights(fx - i)
    w0, w1, w2, w3 = _weights(fy - j)
    D = np.zeros(len(qx))
    N = np.zeros(len(qx))
    cols = j[:, None] + np.arange(-1, 3)
    for a in range(4):  # each row along y first: four short sums, not one long one
        r = F[(i - 1 + a)[:, None], cols]  # (n, 4, 2): the row's four nodes
        rd = ((w0 * r[:, 0, 0] + w1 * r[:, 1, 0]) + w2 * r[:, 2, 0]) + w3 * r[:, 3, 0]
        rm = ((w0 * r[:, 0, 1] + w1 * r[:, 1, 1]) + w2 * r[:, 2, 1]) + w3 * r[:, 3, 1]
        D = D + wx[a] * rd
        N = N + wx[a] * rm
    return D, N


def charges(px, py, s, x0, y0, eta, nx, ny):
    """The points as charges on the lattice's nodes: the adjoint of :func:`interpolated`.

    Each point spreads ``1`` (for D) and ``s_k`` (for N) over its 4 x 4
    stencil with the interpolation's weights, so a smooth kernel summed over
    the charges is the kernel interpolated in its source argument (to the
    accuracy of the interpolation). Returns ``(x, y, qd, qn)`` of the nodes
    touched, in node order.
    """
    inv = 1.0 / eta
    fx = (px - x0) * inv
    fy = (py - y0) * inv
    i = np.minimum(np.maximum(np.floor(fx).astype(np.int64), 1), nx - 3)
    j = np.minimum(np.maximum(np.floor(fy).astype(np.int64), 1), ny - 3)
    wx = _weights(fx - i)
    wy = _weights(fy - j)
    c = np.stack([wx[a] * wy[b] for a in range(4) for b in range(4)], axis=1)
    n = np.stack([(i - 1 + a) * ny + (j - 1 + b) for a in range(4) for b in range(4)], axis=1)
    # bincount adds point by point, stencil in row order, as the kernel's loop
    QD = np.bincount(n.ravel(), weights=c.ravel(), minlength=nx * ny)
    QN = np.bincount(n.ravel(), weights=(c * s[:, None]).ravel(), minlength=nx * ny)
    idx = np.flatnonzero(np.bincount(n.ravel(), minlength=nx * ny))  # the nodes touched
    return x0 + eta * (idx // ny), y0 + eta * (idx % ny), QD[idx], QN[idx]


def refined(x0, y0, eta, F, fx0, fy0, feta, nx, ny, px, py, qd, qn, inv_f, inv_c, r2c, reach):
    """The finer lattice ``(fx0 + i feta, fy0 + j feta)``, ``nx`` x ``ny``, of the kernel ``inv_f``.

    The coarse lattice (kernel ``inv_c``) interpolated, plus ``Σ (g_f - g_c)``
    over the sources (points or charges, weights ``qd`` and ``qn``) within
    ``sqrt(r2c)`` of each node, scattered from each source in their order to
    the nodes of its box ``± reach``.
    """
    K = len(px)
    finv = 1.0 / feta
    ic = np.floor((px - fx0) * finv).astype(np.int64)
    jc = np.floor((py - fy0) * finv).astype(np.int64)
    off = np.arange(-reach, reach + 2)
    di = np.repeat(off, len(off))
    dj = np.tile(off, len(off))
    k = np.repeat(np.arange(K), len(di))
    i = (ic[:, None] + di).ravel()
    j = (jc[:, None] + dj).ravel()
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    k, i, j = k[ok], i[ok], j[ok]
    dx = (fx0 + feta * i) - px[k]
    dy = (fy0 + feta * j) - py[k]
    d2 = dx * dx + dy * dy
    near = d2 < r2c
    k, node, d2 = k[near], (i * ny + j)[near], d2[near]
    w = _kernel(d2, inv_f) - _kernel(d2, inv_c)
    # bincount adds in the pairs' order (point by point), as the kernel's loop
    aD = np.bincount(node, weights=w * qd[k], minlength=nx * ny)
    aN = np.bincount(node, weights=w * qn[k], minlength=nx * ny)
    gx, gy = np.meshgrid(fx0 + feta * np.arange(nx), fy0 + feta * np.arange(ny), indexing="ij")
    D, N = interpolated(gx.ravel(), gy.ravel(), x0, y0, eta, F)
    return np.stack([D + aD, N + aN], axis=1).reshape(nx, ny, 2)


def level_sums(qx, qy, x0, y0, eta, F, cx0, cy0, cell, nc0, nc1, start, P, inv_c, r2c):
    """The exact sums at each query: the finest lattice interpolated plus the near part.

    ``F`` holds the kernel ``inv_c``'s sums at ``(x0 + i eta, y0 + j eta)``;
    the near part ``Σ (1 / d² - g_c)`` runs over the points within ``sqrt(r2c)``,
    found in the 3 x 3 cells (of size ``cell``) around the query, cells in row
    order; ``P`` holds ``(x, y, s)`` of the points sorted by cell, cell ``c``'s
    from ``start[c]`` to ``start[c + 1]`` (contiguous: the kernel reads them in
    a row). Returns ``(D, N, hits, sum of sizes hit)``.
    """
    D, N = interpolated(qx, qy, x0, y0, eta, F)
    cinv = 1.0 / cell
    ci = np.floor((qx - cx0) * cinv).astype(np.int64)
    cj = np.floor((qy - cy0) * cinv).astype(np.int64)
    qs, ks = [], []
    for da in (-1, 0, 1):  # the kernel's cell order, so each query sums in its order
        for db in (-1, 0, 1):
            a, b = ci + da, cj + db
            ok = np.flatnonzero((a >= 0) & (a < nc0) & (b >= 0) & (b < nc1))
            cc = a[ok] * nc1 + b[ok]
            lo, cnt = start[cc], start[cc + 1] - start[cc]
            qs.append(np.repeat(ok, cnt))
            ks.append(np.repeat(lo - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum()))
    qi, k = np.concatenate(qs), np.concatenate(ks)
    px, py, s = P[:, 0], P[:, 1], P[:, 2]
    dx = qx[qi] - px[k]
    dy = qy[qi] - py[k]
    d2 = dx * dx + dy * dy
    near = d2 < r2c
    qi, k, d2 = qi[near], k[near], d2[near]
    w = _kernel(d2, 0.0) - _kernel(d2, inv_c)
    n = len(qx)
    hit = d2 < HIT2
    H = np.bincount(qi[hit], minlength=n).astype(np.float64)
    HS = np.bincount(qi[hit], weights=s[k[hit]], minlength=n)
    # bincount adds in the pairs' order, starting from 0, as the kernel's loop
    D = D + np.bincount(qi, weights=w, minlength=n)
    N = N + np.bincount(qi, weights=w * s[k], minlength=n)
    return D, N, H, HS


class _Cells:
    """The points in a grid of square cells over the box (CSR: ``order[start[c]:start[c+1]]``)."""

    def __init__(self, px, py, x0, y0, cell, span):
        self.x0, self.y0, self.cell = float(x0), float(y0), float(cell)
        self.n0 = int(math.ceil(span[0] / cell)) + 1
        self.n1 = int(math.ceil(span[1] / cell)) + 1
        ci = np.clip(np.floor((px - x0) / cell).astype(np.int64), 0, self.n0 - 1)
        cj = np.clip(np.floor((py - y0) / cell).astype(np.int64), 0, self.n1 - 1)
        c = ci * self.n1 + cj
        self.order = np.argsort(c, kind="stable")
        self.start = np.searchsorted(c[self.order], np.arange(self.n0 * self.n1 + 1))


class ShepardLevels:
    """The lattices of the multilevel Shepard sums of ``sizes`` at ``points`` (module doc).

    ``kernels``: the ``_shepard_nb`` kernels, or ``None`` for the numpy
    reference (the same lattices either way). Level 0 is the finest.
    """

    def __init__(self, points: np.ndarray, sizes: np.ndarray, kernels=None):
        self.px = np.ascontiguousarray(points[:, 0])
        self.py = np.ascontiguousarray(points[:, 1])
        self.s = np.ascontiguousarray(sizes)
        self.smin, self.smax = float(sizes.min()), float(sizes.max())
        lo, hi = points.min(0), points.max(0)
        width = float((hi - lo).max())
        self.lo, self.hi = lo - PAD * width, hi + PAD * width
        span = self.hi - self.lo
        # level l: spacing eta, softening radius R = RATIO eta, nodes from two spacings
        # below the box to at least four above it (the finer level's nodes reach
        # one coarse spacing below and two above, where its 4 x 4 stencil must fit)
        self.eta, self.shape = [], []
        eta = self._near_radius(points, width, span) / RATIO
        while True:
            n = np.floor(span / eta).astype(np.int64) + 7
            self.eta.append(eta)
            self.shape.append((int(n[0]), int(n[1])))
            if n[0] * n[1] <= TOP_NODES:
                break
            eta *= STEP
        self.cells = _Cells(self.px, self.py, *self.lo, RATIO * self.eta[0], span)
        self.by_cell = np.ascontiguousarray(
            np.column_stack([self.px, self.py, self.s])[self.cells.order]
        )
        k = kernels if kernels is not None else _Reference
        top = len(self.eta) - 1
        self.lattices = [None] * len(self.eta)
        R = RATIO * self.eta[top]
        gx, gy = self._nodes(top)
        D, N = k.shepard_sums(gx, gy, *self._sources(k, top), 1.0 / (R * R))
        self.lattices[top] = np.stack([D, N], axis=1).reshape(*self.shape[top], 2)
        for lev in range(top - 1, -1, -1):
            eta, (nx, ny) = self.eta[lev], self.shape[lev]
            R, Rc = RATIO * eta, RATIO * self.eta[lev + 1]
            self.lattices[lev] = k.shepard_refine(
                *self._origin(lev + 1), self.eta[lev + 1], self.lattices[lev + 1],
                *self._origin(lev), eta, nx, ny, *self._sources(k, lev),
                1.0 / (R * R), 1.0 / (Rc * Rc), Rc * Rc, int(math.ceil(Rc / eta)),
            )  # fmt: skip

    def _sources(self, k, lev):
        """What level ``lev``'s smooth kernel is summed over: the points, or their
        charges on the level's lattice where those are fewer (the coarse levels)."""
        cx, cy, qd, qn = k.shepard_charges(self.px, self.py, self.s, *self._origin(lev),
                                           self.eta[lev], *self.shape[lev])  # fmt: skip
        if len(cx) < len(self.px):
            return cx, cy, qd, qn
        return self.px, self.py, np.ones(len(self.px)), self.s

    def _near_radius(self, points, width, span):
        """``R_1``: about NEAR points per occupied cell, the finest lattice at most MAX_NODES."""
        least = math.sqrt(float(span[0] * span[1]) / MAX_NODES) * RATIO
        r = width / 8.0
        for _ in range(16):
            if r <= least:
                break
            c = np.floor((points - self.lo) / r).astype(np.int64)
            occupied = len(np.unique(c[:, 0] * (int(span[1] / r) + 2) + c[:, 1]))
            if len(points) <= NEAR * occupied:
                break
            r *= 0.5
        return max(r, least)

    def _origin(self, lev):
        eta = self.eta[lev]
        return float(self.lo[0] - 2 * eta), float(self.lo[1] - 2 * eta)

    def _nodes(self, lev):
        (x0, y0), eta, (nx, ny) = self._origin(lev), self.eta[lev], self.shape[lev]
        gx, gy = np.meshgrid(x0 + eta * np.arange(nx), y0 + eta * np.arange(ny), indexing="ij")
        return np.ascontiguousarray(gx.ravel()), np.ascontiguousarray(gy.ravel())

    def inside(self, qx, qy) -> np.ndarray:
        """Which queries lie in the lattices' box (the others are summed exactly)."""
        return (qx >= self.lo[0]) & (qx <= self.hi[0]) & (qy >= self.lo[1]) & (qy <= self.hi[1])

    def __call__(self, qx, qy, kernels=None) -> np.ndarray:
        """Shepard's value at queries inside the box (:meth:`inside`)."""
        k = kernels if kernels is not None else _Reference
        R = RATIO * self.eta[0]
        c = self.cells
        D, N, H, HS = k.shepard_level(
            qx, qy, *self._origin(0), self.eta[0], self.lattices[0],
            c.x0, c.y0, c.cell, c.n0, c.n1, c.start, self.by_cell, 1.0 / (R * R), R * R,
        )  # fmt: skip
        out = np.minimum(np.maximum(N / D, self.smin), self.smax)
        on = H > 0
        out[on] = HS[on] / H[on]  # at a prescribed point: its size (the mean of coincident ones)
        return out


class _Reference:
    """The numpy functions under the kernels' names."""

    shepard_sums = staticmethod(direct_sums)
    shepard_charges = staticmethod(charges)
    shepard_refine = staticmethod(refined)
    shepard_level = staticmethod(level_sums)
