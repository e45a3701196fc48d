"""numba transcriptions of ``_shepard``'s loops (same operations in the same order)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._shepard import HIT2, SIXTH


@nb.njit(cache=True)
def _kernel(d2, inv_r2):
    """Reference: ``_shepard._kernel`` (``inv_r2 == 0``: the exact ``1 / d²``)."""
    if inv_r2 > 0.0:
        u = d2 * inv_r2
        if u < 1.0:
            t = 1.0 - u
            return inv_r2 * (1.0 + t * (1.0 + t * (1.0 + t)))
        return 1.0 / d2
    return 1.0 / max(d2, HIT2)


@nb.njit(cache=True)
def shepard_sums(qx, qy, px, py, qd, qn, inv_r2):
    """Reference: ``_shepard.direct_sums``."""
    n = qx.shape[0]
    D = np.empty(n)
    N = np.empty(n)
    for i in range(n):
        d = 0.0
        m = 0.0
        for k in range(px.shape[0]):
            dx = qx[i] - px[k]
            dy = qy[i] - py[k]
            w = _kernel(dx * dx + dy * dy, inv_r2)
            d += w * qd[k]
            m += w * qn[k]
        D[i] = d
        N[i] = m
    return D, N


@nb.njit(cache=True)
def _weights(t):
    return (
        -t * (t - 1.0) * (t - 2.0) * SIXTH,
        (t + 1.0) * (t - 1.0) * (t - 2.0) * 0.5,
        -(t + 1.0) * t * (t - 2.0) * 0.5,
        (t + 1.0) * t * (t - 1.0) * SIXTH,
    )


@nb.njit(cache=True)
def _interp(x, y, x0, y0, inv, F):
    """Reference: ``_shepard.interpolated`` at one point (``inv = 1 / eta``)."""
    nx, ny = F.shape[0], F.shape[1]
    fx = (x - x0) * inv
    fy = (y - y0) * inv
    i = min(max(int(np.floor(fx)), 1), nx - 3)
    j = min(max(int(np.floor(fy)), 1), ny - 3)
    wx0, wx1, wx2, wx3 = _weights(fx - i)
    wy0, wy1, wy2, wy3 = _weights(fy - j)
    d = 0.0
    m = 0.0
    for a in range(4):
        r = F[i - 1 + a]
        rd = ((wy0 * r[j - 1, 0] + wy1 * r[j, 0]) + wy2 * r[j + 1, 0]) + wy3 * r[j + 2, 0]
        rm = ((wy0 * r[j - 1, 1] + wy1 * r[j, 1]) + wy2 * r[j + 1, 1]) + wy3 * r[j + 2, 1]
        c = wx0 if a == 0 else (wx1 if a == 1 else (wx2 if a == 2 else wx3))
        d = d + c * rd
        m = m + c * rm
    return d, m


@nb.njit(cache=True)
def shepard_charges(px, py, s, x0, y0, eta, nx, ny):
    """Reference: ``_shepard.charges``."""
    QD = np.zeros(nx * ny)
    QN = np.zeros(nx * ny)
    touched = np.zeros(nx * ny, dtype=np.bool_)
    inv = 1.0 / eta
    for k in range(px.shape[0]):
        fx = (px[k] - x0) * inv
        fy = (py[k] - y0) * inv
        i = min(max(int(np.floor(fx)), 1), nx - 3)
        j = min(max(int(np.floor(fy)), 1), ny - 3)
        wx = _weights(fx - i)
        wy = _weights(fy - j)
        for a in range(4):
            for b in range(4):
                c = wx[a] * wy[b]
                n = (i - 1 + a) * ny + (j - 1 + b)
                QD[n] += c
                QN[n] += c * s[k]
                touched[n] = True
    idx = np.flatnonzero(touched)
    cx = x0 + eta * (idx // ny)
    cy = y0 + eta * (idx % ny)
    return cx, cy, QD[idx], QN[idx]


@nb.njit(cache=True)
def shepard_refine(
    x0, y0, eta, F, fx0, fy0, feta, nx, ny, px, py, qd, qn, inv_f, inv_c, r2c, reach
):
    """Reference: ``_shepard.refined`` (the finer lattice: coarse interpolated, near part)."""
    aD = np.zeros((nx, ny))
    aN = np.zeros((nx, ny))
    finv = 1.0 / feta
    for k in range(px.shape[0]):
        ic = int(np.floor((px[k] - fx0) * finv))
        jc = int(np.floor((py[k] - fy0) * finv))
        for i in range(max(ic - reach, 0), min(ic + reach + 2, nx)):
            for j in range(max(jc - reach, 0), min(jc + reach + 2, ny)):
                dx = (fx0 + feta * i) - px[k]
                dy = (fy0 + feta * j) - py[k]
                d2 = dx * dx + dy * dy
                if d2 < r2c:
                    w = _kernel(d2, inv_f) - _kernel(d2, inv_c)
                    aD[i, j] += w * qd[k]
                    aN[i, j] += w * qn[k]
    out = np.empty((nx, ny, 2))
    inv = 1.0 / eta
    for i in range(nx):
        for j in range(ny):
            d, m = _interp(fx0 + feta * i, fy0 + feta * j, x0, y0, inv, F)
            out[i, j, 0] = d + aD[i, j]
            out[i, j, 1] = m + aN[i, j]
    return out


@nb.njit(cache=True)
def shepard_level(qx, qy, x0, y0, eta, F, cx0, cy0, cell, nc0, nc1, start, P, inv_c, r2c):
    """Reference: ``_shepard.level_sums`` (lattice interpolated plus the exact near part)."""
    n = qx.shape[0]
    D = np.empty(n)
    N = np.empty(n)
    H = np.empty(n)
    HS = np.empty(n)
    inv = 1.0 / eta
    cinv = 1.0 / cell
    for q in range(n):
        d, m = _interp(qx[q], qy[q], x0, y0, inv, F)
        ci = int(np.floor((qx[q] - cx0) * cinv))
        cj = int(np.floor((qy[q] - cy0) * cinv))
        dn = 0.0
        mn = 0.0
        hit = 0.0
        hs = 0.0
        for a in range(max(ci - 1, 0), min(ci + 2, nc0)):
            for b in range(max(cj - 1, 0), min(cj + 2, nc1)):
                cc = a * nc1 + b
                for k in range(start[cc], start[cc + 1]):
                    dx = qx[q] - P[k, 0]
                    dy = qy[q] - P[k, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < r2c:
                        w = _kernel(d2, 0.0) - _kernel(d2, inv_c)
                        dn += w
                        mn += w * P[k, 2]
                        if d2 < HIT2:
                            hit += 1.0
                            hs += P[k, 2]
        D[q] = d + dn
        N[q] = m + mn
        H[q] = hit
        HS[q] = hs
    return D, N, H, HS
