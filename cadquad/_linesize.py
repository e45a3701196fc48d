"""Sizes along splitting lines, from a lattice sampled once per face (beyond the paper).

Each splitting line needs ``n* = ∫ ds / h`` along it (eq. 11-13) and nodes
placed at equal shares of that integral (eq. 14, 25). With a non-constant
size the paper samples ``h`` along the line; done literally, that is one
call of the user's size field per split (tens of thousands per face), and
the calls cost more than the whole splitting at a constant size.

So a face with a variable size samples its field *once*, on a lattice over
the face's bounding box, in one vectorised call, and the lines interpolate
it bilinearly. The lattice spacing is half the smallest size found on the
boundary and on a coarse look over the box, so a field varying on the scale
of the elements is resolved. It is capped at 16 times the square of the
number of boundary nodes, at 1024 points per expected quad (16 for a field
that is costly per point, such as the thin-feature cap: about what the lines
would have sampled) and at ``MAX_LATTICE`` points: faces whose size spans a huge range
then interpolate more coarsely where the size is smallest; ``n*`` only sets
the node *count* and spacing along one line, and the smoother still
evaluates the true field at every node. A field
that cannot be sampled over the whole box (it is undefined outside the
face, or not positive there) keeps the exact evaluation along each line.

The line's ends keep their nodes' own sizes, and the integral and the
placement are those of ``_boundary.inverse_size_integral`` and
``place_by_size`` with the segment of each placed node found once; the
numba kernel ``_kernels_nb.line_nodes`` is a line-by-line transcription of
:func:`line_nodes` (same operations in the same order: the same nodes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._sizes import sample_sizes

__all__ = ["SizeLattice", "line_nodes", "MAX_LATTICE"]

#: most lattice points per face (one size call of this many points)
MAX_LATTICE = 1 << 18
#: samples per smallest end size along a line, and their cap (as the paper's sampling)
SAMPLES_PER_H = 4.0
MAX_SAMPLES = 256
#: |h_b - h_a| below this times max(h_a, h_b) counts as a flat piece (as _boundary)
REL_FLAT = 1e-9


@dataclass(frozen=True)
class SizeLattice:
    """``h`` at ``(x0 + i d, y0 + j d)``, ``G[i, j]``; ``inv_d = 1 / d``."""

    G: np.ndarray
    x0: float
    y0: float
    inv_d: float

    @classmethod
    def build(cls, size, xy: np.ndarray, h_boundary: np.ndarray, area: float) -> SizeLattice | None:
        """The lattice of ``size`` over the box of ``xy``, or ``None`` if it cannot be sampled.

        ``area`` is the face's (net) area, for the expected number of quads.
        """
        lo, hi = xy.min(0), xy.max(0)
        span = np.maximum(hi - lo, 1e-300)
        t = np.linspace(0.0, 1.0, 33)
        gx, gy = np.meshgrid(lo[0] + span[0] * t, lo[1] + span[1] * t, indexing="ij")
        coarse = sample_sizes(size, np.column_stack([gx.ravel(), gy.ravel()]))
        if coarse is None:
            return None
        h_lo = min(float(h_boundary.min()), float(coarse.min()))
        # not many more points than the lines would have sampled (a face of
        # N boundary nodes has ~N²/16 quads, each split sampling a few
        # points), so a costly field is not paid for much more than before,
        # in one call instead of thousands
        # (and 1024 per expected quad, or what the field says it can afford: the
        # lines sample a few points per split, one split per quad, so a field
        # costly per point, like the thin-feature cap, asks for 16 and is not
        # paid for more than before)
        quads = max(area, 0.0) / float(np.mean(h_boundary)) ** 2
        per_quad = getattr(size, "lattice_per_quad", 1024)
        budget = min(MAX_LATTICE, 16 * len(xy) ** 2, max(1 << 12, int(per_quad * quads)))
        d = max(0.5 * h_lo, float(np.sqrt(span[0] * span[1] / budget)))
        d = max(d, float(span.max()) / 4096.0)
        nx = int(np.ceil(span[0] / d)) + 3
        ny = int(np.ceil(span[1] / d)) + 3
        x0, y0 = float(lo[0] - d), float(lo[1] - d)
        px, py = np.meshgrid(x0 + d * np.arange(nx), y0 + d * np.arange(ny), indexing="ij")
        G = sample_sizes(size, np.column_stack([px.ravel(), py.ravel()]))
        if G is None:
            return None
        return cls(np.ascontiguousarray(G.reshape(nx, ny)), x0, y0, 1.0 / d)

    def at(self, pts: np.ndarray) -> np.ndarray:
        """Bilinear interpolation at ``(K, 2)`` points (clamped to the lattice)."""
        nx, ny = self.G.shape
        fx = (pts[:, 0] - self.x0) * self.inv_d
        fy = (pts[:, 1] - self.y0) * self.inv_d
        i = np.minimum(np.maximum(np.floor(fx), 0.0), nx - 2.0)
        j = np.minimum(np.maximum(np.floor(fy), 0.0), ny - 2.0)
        a = np.minimum(np.maximum(fx - i, 0.0), 1.0)
        b = np.minimum(np.maximum(fy - j, 0.0), 1.0)
        i, j = i.astype(np.int64), j.astype(np.int64)
        G = self.G
        return (
            ((1.0 - a) * (1.0 - b)) * G[i, j]
            + (a * (1.0 - b)) * G[i + 1, j]
            + ((1.0 - a) * b) * G[i, j + 1]
            + (a * b) * G[i + 1, j + 1]
        )


def line_nodes(lat: SizeLattice, p, q, hp: float, hq: float, parity: int, nmin: int):
    """Inner nodes of a splitting line ``p -> q``: ``(xy (n-1, 2), h (n-1,))``.

    ``n``, the number of sides, is ``n*`` rounded to ``parity`` and at least
    ``nmin`` (``_split._parity_n_scalar``).
    """
    dx, dy = q[0] - p[0], q[1] - p[1]
    L = float(np.hypot(dx, dy))
    m = int(min(max(np.ceil(SAMPLES_PER_H * L / min(hp, hq)), 1.0), MAX_SAMPLES))
    t = np.arange(m + 1) / m
    h = np.empty(m + 1)
    h[0], h[m] = hp, hq
    if m > 1:
        inner = np.column_stack([p[0] + dx * t[1:-1], p[1] + dy * t[1:-1]])
        h[1:m] = lat.at(inner)
    s = t * L
    ds = s[1:] - s[:-1]
    ha, hb = h[:-1], h[1:]
    dh = hb - ha
    flat = np.abs(dh) <= REL_FLAT * np.maximum(ha, hb)
    piece = ds / (0.5 * (ha + hb))
    for c in np.flatnonzero(~flat):  # libm's log, as the kernel (numpy's may be SIMD)
        piece[c] = ds[c] / dh[c] * math.log(hb[c] / ha[c])
    F = np.concatenate([[0.0], np.cumsum(piece)])
    nstar = float(F[m])
    n = parity + 2 * float(np.rint((nstar - parity) / 2.0))
    n = int(max(n, nmin + ((nmin - parity) % 2)))
    if n <= 1:
        return np.empty((0, 2)), np.empty(0)
    targets = nstar * np.arange(1, n) / n
    k = np.clip(np.searchsorted(F, targets, side="right") - 1, 0, m - 1)
    sa, h0, h1 = s[k], h[k], h[k + 1]
    dsk = s[k + 1] - sa
    dhk = h1 - h0
    dF = targets - F[k]
    flat = np.abs(dhk) <= REL_FLAT * np.maximum(h0, h1)
    sk = sa + dF * 0.5 * (h0 + h1)
    for c in np.flatnonzero(~flat):
        grad = dhk[c] / (dsk[c] if dsk[c] > 0 else 1.0)
        try:
            sk[c] = sa[c] + (h0[c] * math.expm1(dF[c] * grad)) / grad
        except OverflowError:
            sk[c] = np.inf  # clamped to the segment's end below

    sk = np.minimum(np.maximum(sk, sa), s[k + 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(dsk > 0, (sk - sa) / np.where(dsk > 0, dsk, 1.0), 0.0)
    hk = h0 + (h1 - h0) * frac
    r = sk / L
    return np.column_stack([p[0] + dx * r, p[1] + dy * r]), hk
