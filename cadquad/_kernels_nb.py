"""numba transcriptions of the hot loops: splitter, smoother, glide, look-ahead, anneal, beam."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import types
from numba.typed import Dict, List

from ._linesize import MAX_SAMPLES, REL_FLAT, SAMPLES_PER_H
from ._shepard_nb import shepard_charges, shepard_level, shepard_refine, shepard_sums  # noqa: F401
from ._smooth import _GROW_STEPS as GROW_STEPS
from ._smooth import _NEAR_FLAT as NEAR_FLAT

TWO_PI = 2.0 * np.pi
HALF_PI = np.pi / 2
SIXTH_PI = np.pi / 6
_INNER = np.array([80.0, 80.0, 80.0, 5.6, 4.0, 36.0, 60.0])


@nb.njit(cache=True)
def _ccw(ux, uy, vx, vy):
    a = np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)
    if a < 0:
        a = a + TWO_PI
    return a


@nb.njit(cache=True)
def _score(theta, on_initial, n_el):
    acute = theta < 2.0 * np.pi / 3.0
    if on_initial:
        return 100.0 if acute else 4.0
    if acute:
        return 80.0
    if n_el < 0:
        n_el = 0
    if n_el >= 7:
        return 80.0
    return _INNER[n_el]


@nb.njit(cache=True)
def _blocked(px, py, qx, qy, pid, qid, XA, ids):
    """Reference: ``_split._segments_blocked`` for one segment against the loop edges."""
    N = XA.shape[0]
    dx = qx - px
    dy = qy - py
    L2 = dx * dx + dy * dy
    tol = 1e-12 * L2
    stol = np.sqrt(tol) * np.sqrt(L2)
    for k in range(N):
        k1 = k + 1 if k + 1 < N else 0
        aid = ids[k]
        bid = ids[k1]
        ax = XA[k, 0] - px
        ay = XA[k, 1] - py
        bx = XA[k1, 0] - px
        by = XA[k1, 1] - py
        o1 = dx * ay - dy * ax
        o2 = dx * by - dy * bx
        a_shared = aid == pid or aid == qid
        shared = a_shared or bid == pid or bid == qid
        if not shared:
            if (o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol):
                ex = XA[k1, 0] - XA[k, 0]
                ey = XA[k1, 1] - XA[k, 1]
                o3 = ex * (py - XA[k, 1]) - ey * (px - XA[k, 0])
                o4 = ex * (qy - XA[k, 1]) - ey * (qx - XA[k, 0])
                if (o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0):
                    return True
        if not a_shared:
            ta = (ax * dx + ay * dy) / L2
            if abs(o1) <= stol and ta > 1e-9 and ta < 1 - 1e-9:
                return True
    return False


@nb.njit(cache=True)
def best_split(X, H, fixed, deg, ids, min_ang, guard, relax, w, strict):
    """Best acceptable splitting line (i, j) of one loop, or (-1, -1).

    Reference: ``_split._Splitter._scan``. ``w`` holds the five weights.
    """
    N = X.shape[0]
    nx = np.empty((N, 2))
    th = np.empty(N)
    for k in range(N):
        kn = k + 1 if k + 1 < N else 0
        kp = k - 1 if k > 0 else N - 1
        nx[k, 0] = X[kn, 0] - X[k, 0]
        nx[k, 1] = X[kn, 1] - X[k, 1]
        th[k] = _ccw(nx[k, 0], nx[k, 1], X[kp, 0] - X[k, 0], X[kp, 1] - X[k, 1])
    cbad = np.zeros(N + 1, dtype=np.int64)
    cA = np.zeros(N + 1)
    sc = np.empty(N)
    xmin, xmax, ymin, ymax = X[0, 0], X[0, 0], X[0, 1], X[0, 1]
    for k in range(N):
        kn = k + 1 if k + 1 < N else 0
        bad = fixed[k] and (th[k] > np.pi - guard or th[k] < guard)
        cbad[k + 1] = cbad[k] + (1 if bad else 0)
        cA[k + 1] = cA[k] + (X[k, 0] * X[kn, 1] - X[kn, 0] * X[k, 1])
        sc[k] = _score(th[k], fixed[k], deg[k] + 1)
        xmin = min(xmin, X[k, 0])
        xmax = max(xmax, X[k, 0])
        ymin = min(ymin, X[k, 1])
        ymax = max(ymax, X[k, 1])
    total_area = 0.5 * cA[N]
    lchar = np.hypot(xmax - xmin, ymax - ymin)
    mang = 0.0 if relax else min_ang
    flat = np.pi - guard
    # Candidates are taken in the reference's order (objective, then i, then
    # j) without storing them all: each pass keeps the K best above the last
    # key of the previous pass, and the visibility test walks them in order.
    K = 64
    last_o = -np.inf
    last_k = -1
    buf_o = np.empty(K)
    buf_k = np.empty(K, dtype=np.int64)
    while True:
        cnt = _collect(
            X,
            H,
            fixed,
            nx,
            th,
            cbad,
            cA,
            sc,
            total_area,
            lchar,
            mang,
            flat,
            relax,
            w,
            last_o,
            last_k,
            buf_o,
            buf_k,
            strict,
        )
        if cnt == 0:
            return -1, -1
        for t in range(cnt):
            i = buf_k[t] // N
            j = buf_k[t] % N
            if ids[i] == ids[j]:
                continue
            if not _blocked(X[i, 0], X[i, 1], X[j, 0], X[j, 1], ids[i], ids[j], X, ids):
                return i, j
        if cnt < K:
            return -1, -1
        last_o = buf_o[K - 1]
        last_k = buf_k[K - 1]


@nb.njit(cache=True)
def _collect(
    X,
    H,
    fixed,
    nx,
    th,
    cbad,
    cA,
    sc,
    total_area,
    lchar,
    mang,
    flat,
    relax,
    w,
    last_o,
    last_k,
    buf_o,
    buf_k,
    strict,
):
    """The ``len(buf_o)`` best candidates with key (objective, i * N + j) above the last key."""
    N = X.shape[0]
    K = buf_o.shape[0]
    cnt = 0
    for i in range(N):
        for j in range(i + 2, N):
            if i == 0 and j == N - 1:
                continue
            dx = X[j, 0] - X[i, 0]
            dy = X[j, 1] - X[i, 1]
            L = np.hypot(dx, dy)
            a1 = _ccw(nx[i, 0], nx[i, 1], dx, dy)
            a2 = th[i] - a1
            a3 = _ccw(nx[j, 0], nx[j, 1], -dx, -dy)
            a4 = th[j] - a3
            if not (a1 > mang and a2 > mang and a3 > mang and a4 > mang and L > 0):
                continue
            gap = j - i
            hi = H[i]
            hj = H[j]
            dh = hj - hi
            if abs(dh) <= 1e-9 * max(hi, hj):
                nstar = 2.0 * L / (hi + hj)
            else:
                nstar = L / dh * np.log(hj / hi)
            par = gap % 2
            n = par + 2 * np.rint((nstar - par) / 2.0)
            nmin = max(1, max(4 - gap, 4 - (N - gap)))
            nmin = nmin + ((nmin - par) % 2)
            if n < nmin:
                n = nmin
            nA = gap + n
            nB = N - gap + n
            if strict and (nA >= N or nB >= N):
                continue  # no progress (see _split._Splitter.run)
            if not relax:
                ibA = cbad[j] - cbad[i + 1]
                ibB = cbad[N] - (cbad[j + 1] - cbad[i])
                if nA == 4 and ibA > 0:
                    continue
                if nB == 4 and ibB > 0:
                    continue
                if nA == 4 and ((fixed[i] and a1 > flat) or (fixed[j] and a4 > flat)):
                    continue
                if nB == 4 and ((fixed[i] and a2 > flat) or (fixed[j] and a3 > flat)):
                    continue
            areaA = 0.5 * (cA[j] - cA[i] + X[j, 0] * X[i, 1] - X[i, 0] * X[j, 1])
            areaB = total_area - areaA
            if not (areaA > 0 and areaB > 0):
                continue
            s1 = a1 + a2
            s2 = a3 + a4
            psi = (abs(a1 - a2) + abs(a3 - a4)) / (s1 + s2)
            z1 = min(max((s1 - HALF_PI) / SIXTH_PI, 0.0), 1.0)
            z2 = min(max((s2 - HALF_PI) / SIXTH_PI, 0.0), 1.0)
            z = z1 * z2
            phi = (1.0 - z) + z * psi
            o = (
                w[0] * phi
                + w[1] * ((sc[i] + sc[j]) / 200.0)
                + w[3] * (L / lchar)
                + w[4] * (abs(areaB - areaA) / (areaB + areaA))
            )
            if w[2] != 0.0:
                o = o + w[2] * abs(nstar - n)
            key = i * N + j
            if o < last_o or (o == last_o and key <= last_k):
                continue
            if cnt == K and (o > buf_o[K - 1] or (o == buf_o[K - 1] and key > buf_k[K - 1])):
                continue
            # insert (o, key) into the sorted buffer
            pos = cnt if cnt < K else K - 1
            while pos > 0 and (
                buf_o[pos - 1] > o or (buf_o[pos - 1] == o and buf_k[pos - 1] > key)
            ):
                if pos < K:
                    buf_o[pos] = buf_o[pos - 1]
                    buf_k[pos] = buf_k[pos - 1]
                pos -= 1
            buf_o[pos] = o
            buf_k[pos] = key
            if cnt < K:
                cnt += 1
    return cnt


@nb.njit(cache=True)
def _closure_angle(a1, a2, a3, a4):
    return (
        abs(abs(a1) - HALF_PI)
        + abs(abs(a2) - HALF_PI)
        + abs(abs(a3) - HALF_PI)
        + abs(abs(a4) - HALF_PI)
    ) / TWO_PI


@nb.njit(cache=True)
def _nstar(L, hi, hj):
    dh = hj - hi
    if abs(dh) <= 1e-9 * max(hi, hj):
        return 2.0 * L / (hi + hj)
    return L / dh * np.log(hj / hi)


@nb.njit(cache=True)
def six_choice(X, H, fixed, deg, guard, cw1, cw2):
    """Reference: ``_split._six_choice``."""
    nx = np.empty((6, 2))
    th = np.empty(6)
    bad = np.zeros(6, dtype=np.bool_)
    sc = np.empty(6)
    for k in range(6):
        kn = (k + 1) % 6
        kp = (k + 5) % 6
        nx[k, 0] = X[kn, 0] - X[k, 0]
        nx[k, 1] = X[kn, 1] - X[k, 1]
        th[k] = _ccw(nx[k, 0], nx[k, 1], X[kp, 0] - X[k, 0], X[kp, 1] - X[k, 1])
        bad[k] = fixed[k] and (th[k] > np.pi - guard or th[k] < guard)
        sc[k] = _score(th[k], fixed[k], deg[k] + 1)
    flat = np.pi - guard
    best = np.inf
    best_i = -1
    for i in range(3):
        j = i + 3
        dx = X[j, 0] - X[i, 0]
        dy = X[j, 1] - X[i, 1]
        a1 = _ccw(nx[i, 0], nx[i, 1], dx, dy)
        a3 = _ccw(nx[j, 0], nx[j, 1], -dx, -dy)
        a2 = th[i] - a1
        a4 = th[j] - a3
        L = np.hypot(dx, dy)
        if min(min(a1, a2), min(a3, a4)) <= 0:
            continue
        if bad[(i + 1) % 6] or bad[(i + 2) % 6] or bad[(j + 1) % 6] or bad[(j + 2) % 6]:
            continue
        if (fixed[i] and max(a1, a2) > flat) or (fixed[j] and max(a3, a4) > flat):
            continue
        nstar = _nstar(L, H[i], H[j])
        o = (
            cw1[0] * _closure_angle(a1, a2, a3, a4)
            + cw1[1] * ((sc[i] + sc[j]) / 200.0)
            + cw1[2] * abs(nstar - 1)
        )
        if o < best:
            best = o
            best_i = i
    if best_i >= 0:
        return 1, best_i
    for i in range(6):
        j = (i + 2) % 6
        dx = X[j, 0] - X[i, 0]
        dy = X[j, 1] - X[i, 1]
        a1 = _ccw(nx[i, 0], nx[i, 1], dx, dy)
        a3 = _ccw(nx[j, 0], nx[j, 1], -dx, -dy)
        a2 = th[i] - a1
        a4 = th[j] - a3
        L = np.hypot(dx, dy)
        if min(min(a1, a2), min(a3, a4)) <= 0:
            continue
        if bad[(i + 1) % 6] or bad[(i + 3) % 6] or bad[(i + 5) % 6]:
            continue
        nstar = _nstar(L, H[i], H[j])
        o = (
            cw2[0] * _closure_angle(a1, a2, a3, a4)
            + cw2[1] * ((sc[i] + sc[j]) / 200.0)
            + cw2[2] * abs(nstar - 2)
        )
        if o < best:
            best = o
            best_i = i
    if best_i >= 0:
        return 2, best_i
    return 0, -1


@nb.njit(cache=True)
def _corner_derivs(e1x, e1y, e2x, e2y, h2, w, delta):
    """``E, E_s, E_f, E_ss, E_sf, s`` of one corner; reference ``_smooth._corner_derivs``."""
    det = e1x * e2y - e1y * e2x
    fro = (e1x * e1x + e1y * e1y) + (e2x * e2x + e2y * e2y)
    s = det / h2
    f = fro / h2
    if delta > 0:
        r = np.sqrt(s * s + 4.0 * delta * delta)
        sd = 0.5 * (s + r)
        sd1 = sd / r
        sd2 = 2.0 * delta * delta / (r * r * r)
    else:
        if not s > 0:
            return np.inf, np.nan, np.nan, np.nan, np.nan, s
        sd = s
        sd1 = 1.0
        sd2 = 0.0
    sd_2 = sd * sd
    sd_3 = sd_2 * sd
    e = f / (2.0 * sd) + w * (0.5 * (s + 1.0 / sd) - 1.0)
    e_f = 0.5 / sd
    e_sf = -0.5 * sd1 / sd_2
    e_s = f * e_sf + 0.5 * w * (1.0 - sd1 / sd_2)
    e_ss = f * (sd1 * sd1 / sd_3 - 0.5 * sd2 / sd_2) + 0.5 * w * (
        2.0 * sd1 * sd1 / sd_3 - sd2 / sd_2
    )
    if np.isnan(e):
        e = np.inf
    return e, e_s, e_f, e_ss, e_sf, s


@nb.njit(cache=True)
def _moving_corner(k, x, y, P, n, o, p):
    """Corner ``k`` (0: at x, 1: next, 2: previous) of a quad moving with its node (x, y).

    Returns ``e1, e2, ∂det/∂x, ∂fro/∂x, c``; reference ``_smooth._moving_corners``.
    """
    if k == 0:
        ax, ay = P[n, 0] - x, P[n, 1] - y
        bx, by = P[p, 0] - x, P[p, 1] - y
        return ax, ay, bx, by, ay - by, bx - ax, -2.0 * ax - 2.0 * bx, -2.0 * ay - 2.0 * by, 4.0
    if k == 1:
        cx, cy = P[o, 0] - P[n, 0], P[o, 1] - P[n, 1]
        dx, dy = x - P[n, 0], y - P[n, 1]
        return cx, cy, dx, dy, -cy, cx, 2.0 * dx, 2.0 * dy, 2.0
    gx, gy = x - P[p, 0], y - P[p, 1]
    kx, ky = P[o, 0] - P[p, 0], P[o, 1] - P[p, 1]
    return gx, gy, kx, ky, ky, -kx, 2.0 * gx, 2.0 * gy, 2.0


@nb.njit(cache=True)
def _quad_corner(quads, q, node):
    for c in range(4):
        if quads[q, c] == node:
            return c
    return -1


@nb.njit(cache=True)
def _node_energy(P, quads, hq2, ptr, inc, node, x, y, w, delta):
    """Energy of the moving corners around ``node`` at (x, y); ``_sweep_color``'s energy."""
    e = 0.0
    for t in range(ptr[node], ptr[node + 1]):
        q = inc[t]
        c = _quad_corner(quads, q, node)
        n, o, p = quads[q, (c + 1) % 4], quads[q, (c + 2) % 4], quads[q, (c + 3) % 4]
        eq = 0.0
        for k in range(3):
            e1x, e1y, e2x, e2y, _, _, _, _, _ = _moving_corner(k, x, y, P, n, o, p)
            ek = _corner_derivs(e1x, e1y, e2x, e2y, hq2[q], w, delta)[0]
            eq = ek if k == 0 else eq + ek
        e += eq
    return e


@nb.njit(cache=True)
def _node_newton(P, quads, hq2, ptr, inc, node, w, delta):
    """Energy, gradient and Hessian at ``node``; reference ``_smooth._local_newton``."""
    x = P[node, 0]
    y = P[node, 1]
    f0 = 0.0
    gx = 0.0
    gy = 0.0
    hxx = 0.0
    hxy = 0.0
    hyy = 0.0
    smin = np.inf
    for t in range(ptr[node], ptr[node + 1]):
        q = inc[t]
        h2 = hq2[q]
        h4 = h2 * h2
        c = _quad_corner(quads, q, node)
        n, o, p = quads[q, (c + 1) % 4], quads[q, (c + 2) % 4], quads[q, (c + 3) % 4]
        qe = qgx = qgy = qxx = qxy = qyy = 0.0
        for k in range(3):
            e1x, e1y, e2x, e2y, gdx, gdy, gfx, gfy, cf = _moving_corner(k, x, y, P, n, o, p)
            e, e_s, e_f, e_ss, e_sf, s = _corner_derivs(e1x, e1y, e2x, e2y, h2, w, delta)
            smin = min(smin, s)
            tgx = (e_f * gfx + e_s * gdx) / h2
            tgy = (e_f * gfy + e_s * gdy) / h2
            diag = e_f * cf / h2
            txx = (e_sf * (2.0 * gfx * gdx) + e_ss * gdx * gdx) / h4 + diag
            txy = (e_sf * (gfx * gdy + gdx * gfy) + e_ss * gdx * gdy) / h4
            tyy = (e_sf * (2.0 * gfy * gdy) + e_ss * gdy * gdy) / h4 + diag
            if k == 0:
                qe, qgx, qgy, qxx, qxy, qyy = e, tgx, tgy, txx, txy, tyy
            else:
                qe += e
                qgx += tgx
                qgy += tgy
                qxx += txx
                qxy += txy
                qyy += tyy
        f0 += qe
        gx += qgx
        gy += qgy
        hxx += qxx
        hxy += qxy
        hyy += qyy
    return f0, gx, gy, hxx, hxy, hyy, smin


@nb.njit(cache=True)
def sweep_color(P, quads, hq2, h, nodes, ptr, inc, w, delta, active, wake, tol):
    """One colour of a smoothing sweep; reference ``_smooth._sweep_color``.

    Nodes of one colour share no quad, so moving them one after another is
    the same as moving them together. Only ``active`` nodes are visited; a
    node that moves more than ``tol * h`` wakes the nodes of its quads for
    the next sweep. Returns the largest move over h.
    """
    moved = 0.0
    for t in range(nodes.shape[0]):
        v = nodes[t]
        if not active[v]:
            continue
        x0 = P[v, 0]
        y0 = P[v, 1]
        f0, gx, gy, hxx, hxy, hyy, smin = _node_newton(P, quads, hq2, ptr, inc, v, w, delta)
        det = hxx * hyy - hxy * hxy
        newton_ok = np.isfinite(det) and det > 0 and hxx > 0
        dx = 0.0
        dy = 0.0
        if newton_ok:
            dx = -(hyy * gx - hxy * gy) / det
            dy = -(-hxy * gx + hxx * gy) / det
        if (not newton_ok) or (not np.isfinite(dx)) or (not np.isfinite(dy)):
            gn = np.hypot(gx, gy)
            sc = 0.2 * h[v] / gn if gn > 0 else 0.0
            dx = -gx * sc
            dy = -gy * sc
        dn = np.hypot(dx, dy)
        if dn > 0.5 * h[v]:
            cap = 0.5 * h[v] / dn
            dx = dx * cap
            dy = dy * cap
        if not (np.isfinite(dx) and np.isfinite(dy) and np.isfinite(f0)):
            dx = 0.0
            dy = 0.0
        alpha = 1.0
        bx = x0
        by = y0
        fbest = f0
        full = False
        for it in range(8):
            tx = x0 + alpha * dx
            ty = y0 + alpha * dy
            ft = _node_energy(P, quads, hq2, ptr, inc, v, tx, ty, w, delta)
            if np.isfinite(ft) and ft < f0:
                bx = tx
                by = ty
                fbest = ft
                full = it == 0
                break
            alpha = 0.5 * alpha
        if full and smin < NEAR_FLAT:
            mult = 2.0
            dlen = np.hypot(dx, dy)
            for _ in range(GROW_STEPS):
                if not mult * dlen <= 0.5 * h[v]:
                    break
                tx = x0 + mult * dx
                ty = y0 + mult * dy
                ft = _node_energy(P, quads, hq2, ptr, inc, v, tx, ty, w, delta)
                if not (np.isfinite(ft) and ft < fbest):
                    break
                bx = tx
                by = ty
                fbest = ft
                mult = 2.0 * mult
        P[v, 0] = bx
        P[v, 1] = by
        m = np.hypot(bx - x0, by - y0) / h[v]
        if m > moved:
            moved = m
        if m > tol:
            for r in range(ptr[v], ptr[v + 1]):
                q = inc[r]
                for c in range(4):
                    wake[quads[q, c]] = True
    return moved


@nb.njit(cache=True)
def min_corner_det(P, quads, hq2):
    """Smallest normalised corner determinant det(A) / h²; reference ``_smooth._corner_terms``."""
    smin = np.inf
    for q in range(quads.shape[0]):
        for c in range(4):
            v = quads[q, c]
            vn = quads[q, (c + 1) % 4]
            vp = quads[q, (c + 3) % 4]
            e1x = P[vn, 0] - P[v, 0]
            e1y = P[vn, 1] - P[v, 1]
            e2x = P[vp, 0] - P[v, 0]
            e2y = P[vp, 1] - P[v, 1]
            s = (e1x * e2y - e1y * e2x) / hq2[q]
            if s < smin:
                smin = s
    return smin


# -- dislocation glide (reference: ``_glide``) ---------------------------------
# A move is 14 ints: k, k2, qa[4], qb[4], a, b, c, d (the swap of the edge a-b
# shared by quads k and k2 for the diagonal c-d; see ``_Topo.swaps_of``).
# A recorded move adds the two quads it replaced: 22 ints.
_MV = 14
_REC = 22


@nb.njit(cache=True)
def _hexagon(quads, k1, i1, k2, i2, a, b, hexa):
    """The hexagon of quad ``k1`` (edge a -> b at its corner ``i1``) and quad ``k2``
    (b -> a at ``i2``), as ``b, c, d, a, e, f`` into ``hexa``; whether its nodes are distinct.
    """
    hexa[0] = b
    hexa[1] = quads[k1, (i1 + 2) % 4]
    hexa[2] = quads[k1, (i1 + 3) % 4]
    hexa[3] = a
    hexa[4] = quads[k2, (i2 + 2) % 4]
    hexa[5] = quads[k2, (i2 + 3) % 4]
    for x in range(6):
        for y in range(x + 1, 6):
            if hexa[x] == hexa[y]:
                return False
    return True


@nb.njit(cache=True)
def _g_set(quads, inc, cnt, d, val, k, q0, q1, q2, q3):
    """Reference: ``_Topo._set``; a quad of -1s is empty (a quad the look-ahead collapsed).

    False when a node would exceed its incidence slots.
    """
    for i in range(4):
        v = quads[k, i]
        if v < 0:
            continue
        for s in range(cnt[v]):
            if inc[v, s] == k:
                cnt[v] -= 1
                inc[v, s] = inc[v, cnt[v]]
                break
        d[v] -= 1
        val[v] -= 1
    quads[k, 0] = q0
    quads[k, 1] = q1
    quads[k, 2] = q2
    quads[k, 3] = q3
    ok = True
    for i in range(4):
        v = quads[k, i]
        if v < 0:
            continue
        present = False
        for s in range(cnt[v]):
            if inc[v, s] == k:
                present = True
                break
        if not present:
            if cnt[v] == inc.shape[1]:
                ok = False
            else:
                inc[v, cnt[v]] = k
                cnt[v] += 1
        d[v] += 1
        val[v] += 1
    return ok


@nb.njit(cache=True)
def _g_quad_ok(xy, fix, q0, q1, q2, q3, cg):
    """Reference: ``_Topo.quad_ok``."""
    q = (q0, q1, q2, q3)
    area = 0.0
    for i in range(4):
        j = q[(i + 1) % 4]
        area += xy[q[i], 0] * xy[j, 1] - xy[j, 0] * xy[q[i], 1]
    if area <= 0:
        return False
    for i in range(4):
        if not fix[q[i]]:
            continue
        p = q[(i + 3) % 4]
        n = q[(i + 1) % 4]
        x0 = xy[q[i], 0]
        y0 = xy[q[i], 1]
        ax = xy[n, 0] - x0
        ay = xy[n, 1] - y0
        bx = xy[p, 0] - x0
        by = xy[p, 1] - y0
        cross = ax * by - ay * bx
        dot = ax * bx + ay * by
        norm = (ax * ax + ay * ay) ** 0.5 * (bx * bx + by * by) ** 0.5
        if norm == 0:
            return False
        if cross <= 0 or dot > cg * norm or dot < -cg * norm:
            return False
    return True


@nb.njit(cache=True)
def _g_swap_ok(xy, fix, mv, cg):
    return _g_quad_ok(xy, fix, mv[2], mv[3], mv[4], mv[5], cg) and _g_quad_ok(
        xy, fix, mv[6], mv[7], mv[8], mv[9], cg
    )


@nb.njit(cache=True)
def _g_diagonal(xy, mv):
    """Reference: ``_glide._diagonal``."""
    dx = xy[mv[12], 0] - xy[mv[13], 0]
    dy = xy[mv[12], 1] - xy[mv[13], 1]
    return dx * dx + dy * dy


@nb.njit(cache=True)
def _g_gain(d, mv):
    """Reference: ``_Topo.swap_gain``."""
    return 4 - 2 * (d[mv[10]] + d[mv[11]]) + 2 * (d[mv[12]] + d[mv[13]])


@nb.njit(cache=True)
def _g_swaps(quads, inc, cnt, d, nodes, nn, out, gains, gmax):
    """Reference: ``_glide._swaps_around``; fills ``out``/``gains``, returns the count."""
    m = 0
    for i in range(nn):
        m += cnt[nodes[i]]
    ks = np.empty(m, dtype=np.int64)
    m = 0
    for i in range(nn):
        v = nodes[i]
        for s in range(cnt[v]):
            ks[m] = inc[v, s]
            m += 1
    ks = np.unique(ks)
    done = np.empty((4 * len(ks), 3), dtype=np.int64)
    nd = 0
    n = 0
    hexa = np.empty(6, dtype=np.int64)
    for k in ks:
        for i in range(4):
            a = quads[k, i]
            b = quads[k, (i + 1) % 4]
            if d[a] + d[b] < -(gmax // 2):
                continue
            k2 = _edge_mate(quads, inc, cnt, k, a, b)
            if k2 < 0:
                continue
            dup = False
            for e in range(nd):
                if done[e, 0] == k2 and done[e, 1] == b and done[e, 2] == a:
                    dup = True
                    break
            if dup:
                continue
            done[nd, 0] = k
            done[nd, 1] = a
            done[nd, 2] = b
            nd += 1
            jb = 0
            while quads[k2, jb] != b:
                jb += 1
            if quads[k2, (jb + 1) % 4] != a:
                continue
            if not _hexagon(quads, k, i, k2, jb, a, b, hexa):
                continue
            base = 4 - 2 * (d[a] + d[b])
            for sdiag in (1, 2):
                g = base + 2 * (d[hexa[sdiag]] + d[hexa[sdiag + 3]])
                if g <= gmax:
                    if n == out.shape[0]:
                        return -1
                    _put_swap(out[n], k, k2, hexa, sdiag, a, b)
                    gains[n] = g
                    n += 1
    return n


@nb.njit(cache=True)
def _g_after(d, fix, mv, out):
    """Reference: ``_glide._after``; sorted defects into ``out``, returns their count."""
    n = 0
    for x in range(6):
        v = mv[2 + x] if x < 4 else mv[3 + x]  # qa, then qb[1], qb[2]
        dv = d[v]
        if v == mv[10] or v == mv[11]:
            dv -= 1
        if v == mv[12] or v == mv[13]:
            dv += 1
        if not fix[v] and dv != 0:
            out[n] = v
            n += 1
    # insertion sort (at most six)
    for i in range(1, n):
        x = out[i]
        j = i - 1
        while j >= 0 and out[j] > x:
            out[j + 1] = out[j]
            j -= 1
        out[j + 1] = x
    return n


@nb.njit(cache=True)
def _g_diag_sum(xy, rec, m):
    """Reference: the diagonal part of ``_glide._key`` for the first ``m`` rows."""
    diag = 0.0
    for r in range(m):
        diag += _g_diagonal(xy, rec[r])
    return diag


@nb.njit(cache=True)
def _g_make(quads, inc, cnt, d, val, mv, log, nlog):
    """Make swap ``mv``, logging the two quads it replaces; returns ``(nlog, ok)``."""
    k = mv[0]
    k2 = mv[1]
    for x in range(4):
        log[nlog, 1 + x] = quads[k, x]
        log[nlog + 1, 1 + x] = quads[k2, x]
    log[nlog, 0] = k
    log[nlog + 1, 0] = k2
    ok = _g_set(quads, inc, cnt, d, val, k, mv[2], mv[3], mv[4], mv[5])
    ok = _g_set(quads, inc, cnt, d, val, k2, mv[6], mv[7], mv[8], mv[9]) and ok
    return nlog + 2, ok


@nb.njit(cache=True)
def _g_record(quads, mv, rec, n):
    """Row ``n`` of ``rec``: the move and the two quads it is to replace."""
    for x in range(_MV):
        rec[n, x] = mv[x]
    for x in range(4):
        rec[n, _MV + x] = quads[mv[0], x]
        rec[n, _MV + 4 + x] = quads[mv[1], x]


@nb.njit(cache=True)
def _g_do(quads, inc, cnt, d, val, mv, log, nlog, rec, nrec, mark, stamp, vis):
    """Make swap ``mv`` (already checked): log the old quads, record it, mark its nodes.

    Returns ``(nlog, nrec, ok)``; ``ok`` is False on incidence overflow.
    """
    _g_record(quads, mv, rec, nrec)
    nlog, ok = _g_make(quads, inc, cnt, d, val, mv, log, nlog)
    for x in range(6):
        v = mv[2 + x] if x < 4 else mv[3 + x]
        if mark[v] != stamp:
            mark[v] = stamp
            vis.append(v)
    return nlog, nrec + 1, ok


@nb.njit(cache=True)
def _g_undo(quads, inc, cnt, d, val, log, nlog):
    for e in range(nlog - 1, -1, -1):
        _g_set(quads, inc, cnt, d, val, log[e, 0], log[e, 1], log[e, 2], log[e, 3], log[e, 4])


@nb.njit(cache=True)
def _g_chain(
    quads, inc, cnt, d, val, xy, fix, cg, first, sx, sy, most, mark, stamp, vis, rec, work
):
    """Reference: ``_glide._chain``. Returns ``(moves in rec or -1, ok)``; the mesh is restored."""
    log = np.empty((2 * most + 4, 5), dtype=np.int64)
    nlog = 0
    nrec = 0
    ok = True
    result = -1
    if not _g_swap_ok(xy, fix, first, cg):
        return -1, True
    cur = np.empty(6, dtype=np.int64)
    ncur = _g_after(d, fix, first, cur)
    nlog, nrec, good = _g_do(quads, inc, cnt, d, val, first, log, nlog, rec, nrec, mark, stamp, vis)
    ok = ok and good
    seen = np.empty((most + 2, 6), dtype=np.int64)
    nseen_len = np.empty(most + 2, dtype=np.int64)
    seen[0, :ncur] = cur[:ncur]
    nseen_len[0] = ncur
    nseen = 1
    reach = 0.0
    out, gains, step_c, step_d, step_g = work
    new = np.empty(6, dtype=np.int64)
    while ok and ncur > 0 and nrec < most:
        n = _g_swaps(quads, inc, cnt, d, cur, ncur, out, gains, 0)
        if n < 0:
            ok = False
            break
        ending = -1
        eg = 0
        edg = 0.0
        ns = 0
        for c in range(n):
            g = gains[c]
            if g < 0:
                dg = _g_diagonal(xy, out[c])
                better = ending < 0 or g < eg or (g == eg and dg < edg)
                if better and _g_swap_ok(xy, fix, out[c], cg):
                    ending = c
                    eg = g
                    edg = dg
            elif g == 0 and ending < 0:
                nn = _g_after(d, fix, out[c], new)
                if nn != ncur:
                    continue
                known = False
                for e in range(nseen):
                    if nseen_len[e] == nn:
                        same = True
                        for x in range(nn):
                            if seen[e, x] != new[x]:
                                same = False
                                break
                        if same:
                            known = True
                            break
                if known:
                    continue
                x = 0.0
                y = 0.0
                for i in range(nn):
                    x += xy[new[i], 0]
                    y += xy[new[i], 1]
                x = x / nn - sx
                y = y / nn - sy
                dist = (x * x + y * y) ** 0.5
                if dist > reach + 1e-12:
                    step_c[ns] = c
                    step_d[ns] = dist
                    step_g[ns] = _g_diagonal(xy, out[c])
                    ns += 1
        if ending >= 0:
            nlog, nrec, good = _g_do(
                quads, inc, cnt, d, val, out[ending], log, nlog, rec, nrec, mark, stamp, vis
            )
            ok = ok and good
            result = nrec
            break
        # the furthest step whose quads pass the guards (then the shorter diagonal)
        chosen = -1
        while True:
            bi = -1
            for i in range(ns):
                if step_c[i] < 0:
                    continue
                if (
                    bi < 0
                    or step_d[i] > step_d[bi]
                    or (step_d[i] == step_d[bi] and step_g[i] < step_g[bi])
                ):
                    bi = i
            if bi < 0:
                break
            if _g_swap_ok(xy, fix, out[step_c[bi]], cg):
                chosen = bi
                break
            step_c[bi] = -1
        if chosen < 0:
            break
        reach = step_d[chosen]
        mv = out[step_c[chosen]]
        ncur = _g_after(d, fix, mv, cur)
        seen[nseen, :ncur] = cur[:ncur]
        nseen_len[nseen] = ncur
        nseen += 1
        nlog, nrec, good = _g_do(
            quads, inc, cnt, d, val, mv, log, nlog, rec, nrec, mark, stamp, vis
        )
        ok = ok and good
    _g_undo(quads, inc, cnt, d, val, log, nlog)
    return result, ok


@nb.njit(cache=True)
def _g_replay(quads, inc, cnt, d, val, xy, fix, cg, rec):
    """Reference: ``_glide._replay``. Returns ``(made, ok)``."""
    log = np.empty((2 * len(rec) + 2, 5), dtype=np.int64)
    nlog = 0
    gain = 0
    made = True
    ok = True
    for r in range(len(rec)):
        k = rec[r, 0]
        k2 = rec[r, 1]
        same = True
        for x in range(4):
            if quads[k, x] != rec[r, _MV + x] or quads[k2, x] != rec[r, _MV + 4 + x]:
                same = False
        if not same:
            made = False
            break
        gain += _g_gain(d, rec[r])
        if not _g_swap_ok(xy, fix, rec[r], cg):
            made = False
            break
        nlog, good = _g_make(quads, inc, cnt, d, val, rec[r], log, nlog)
        ok = ok and good
    if made and gain < 0:
        return True, ok
    _g_undo(quads, inc, cnt, d, val, log, nlog)
    return False, ok


@nb.njit(cache=True)
def _g_pair(quads, inc, cnt, d, fix, v, buf):
    """Reference: ``_glide._pair``: sorted, as a new array."""
    npair = 1
    buf[0] = v
    for s in range(cnt[v]):
        k = inc[v, s]
        for i in range(4):
            w = quads[k, i]
            if not fix[w] and d[w] == -d[v]:
                dup = False
                for j in range(npair):
                    if buf[j] == w:
                        dup = True
                        break
                if not dup:
                    buf[npair] = w
                    npair += 1
    return np.sort(buf[:npair])


@nb.njit(cache=True)
def _g_best_chain(
    quads, inc, cnt, d, val, xy, fix, cg, pr, max_steps, mark, stamp, vis, rec, best, work
):
    """Reference: ``_glide._best_chain``. Returns ``(moves in best or -1, ok)``."""
    npair = len(pr)
    sx = 0.0
    sy = 0.0
    for i in range(npair):
        sx += xy[pr[i], 0]
        sy += xy[pr[i], 1]
    sx = sx / npair
    sy = sy / npair
    cap = 8 * npair * inc.shape[1]
    firsts = np.empty((cap, _MV), dtype=np.int64)
    fg = np.empty(cap, dtype=np.int64)
    n = _g_swaps(quads, inc, cnt, d, pr, npair, firsts, fg, 0)
    if n < 0:
        return -1, False
    got = -1
    best_diag = 0.0
    for c in range(n):
        if fg[c] != 0:
            continue
        most = max_steps if got < 0 else got
        m, ok = _g_chain(
            quads,
            inc,
            cnt,
            d,
            val,
            xy,
            fix,
            cg,
            firsts[c],
            sx,
            sy,
            most,
            mark,
            stamp,
            vis,
            rec,
            work,
        )
        if not ok:
            return -1, False
        if m >= 0:
            diag = _g_diag_sum(xy, rec, m)
            if got < 0 or m < got or (m == got and diag < best_diag):
                got = m
                best_diag = diag
                best[:m] = rec[:m]
    return got, True


@nb.njit(cache=True)
def _g_split_chain(quads, inc, cnt, d, val, xy, fix, cg, v, max_steps, mark, stamp, out, work):
    """Reference: ``_glide._split_chain``. Returns ``(moves in out or -1, ok)``."""
    cap = 8 * inc.shape[1]
    firsts = np.empty((cap, _MV), dtype=np.int64)
    fg = np.empty(cap, dtype=np.int64)
    one = np.empty(1, dtype=np.int64)
    one[0] = v
    n = _g_swaps(quads, inc, cnt, d, one, 1, firsts, fg, 2)
    if n < 0:
        return -1, False
    rec = np.empty((max_steps + 2, _REC), dtype=np.int64)
    chain = np.empty_like(rec)
    trial = np.empty_like(rec)
    moves = np.empty((out.shape[0], _REC), dtype=np.int64)
    log = np.empty((2 * out.shape[0] + 2, 5), dtype=np.int64)
    buf = np.empty(cap, dtype=np.int64)
    hexa = np.empty(6, dtype=np.int64)
    vis = [np.int64(0)]
    vis.pop()
    got = -1
    best_diag = 0.0
    ok = True
    for c in range(n):
        if fg[c] != 2:
            continue
        mv = firsts[c]
        if not _g_swap_ok(xy, fix, mv, cg):
            continue
        total = fg[c]
        _g_record(quads, mv, moves, 0)
        nm = 1
        nlog, good = _g_make(quads, inc, cnt, d, val, mv, log, 0)
        ok = ok and good
        for x in range(6):
            hexa[x] = mv[2 + x] if x < 4 else mv[3 + x]
        hexa.sort()
        while ok and total >= 0:
            # of the defects the split left, the one whose chain is shortest glides first
            m = -1
            mdiag = 0.0
            for x in range(6):
                w = hexa[x]
                if fix[w] or d[w] == 0 or cnt[w] != val[w]:
                    continue
                pr = _g_pair(quads, inc, cnt, d, fix, w, buf)
                mc, good = _g_best_chain(
                    quads,
                    inc,
                    cnt,
                    d,
                    val,
                    xy,
                    fix,
                    cg,
                    pr,
                    max_steps,
                    mark,
                    stamp,
                    vis,
                    rec,
                    trial,
                    work,
                )
                ok = ok and good
                if mc < 0:
                    continue
                diag = _g_diag_sum(xy, trial, mc)
                if m < 0 or mc < m or (mc == m and diag < mdiag):
                    m = mc
                    mdiag = diag
                    chain[:mc] = trial[:mc]
            if m < 0 or not ok:
                break
            if nm + m > moves.shape[0]:
                ok = False
                break
            for r in range(m):
                total += _g_gain(d, chain[r])
                nlog, good = _g_make(quads, inc, cnt, d, val, chain[r], log, nlog)
                ok = ok and good
                moves[nm] = chain[r]
                nm += 1
        _g_undo(quads, inc, cnt, d, val, log, nlog)
        if not ok:
            return -1, False
        if total < 0:
            diag = _g_diag_sum(xy, moves, nm)
            if got < 0 or nm < got or (nm == got and diag < best_diag):
                got = nm
                best_diag = diag
                out[:nm] = moves[:nm]
    return got, ok


@nb.njit(cache=True)
def _g_make_found(quads, inc, cnt, d, val, xy, fix, cg, found_v, found_n, found_rec, changed):
    """Reference: ``_glide._make_found``; marks the touched nodes in ``changed``."""
    N = xy.shape[0]
    nf = len(found_v)
    keys = np.empty(nf, dtype=np.int64)
    for i in range(nf):
        keys[i] = found_n[i] * N + found_v[i]
    made_any = False
    for i in np.argsort(keys):
        r = found_rec[i]
        made, ok = _g_replay(quads, inc, cnt, d, val, xy, fix, cg, r)
        if not ok:
            return False, False
        if made:
            made_any = True
            for m in range(len(r)):
                for x in range(6):
                    changed[r[m, 2 + x] if x < 4 else r[m, 3 + x]] = True
    return made_any, True


@nb.njit(cache=True)
def glide(quads, inpatch, xy, fix, ideal, cg, max_steps, max_passes, split_passes):
    """Reference: ``_glide.glide_cleanup`` on ``quads`` (changed in place).

    Returns False if a node outgrew its incidence slots (the caller then
    falls back to the reference; it never happens on a sane mesh).
    """
    N = xy.shape[0]
    M = quads.shape[0]
    val = np.zeros(N, dtype=np.int64)
    cnt = np.zeros(N, dtype=np.int64)
    for k in range(M):
        for i in range(4):
            val[quads[k, i]] += 1
            if inpatch[k]:
                cnt[quads[k, i]] += 1
    d = val - ideal
    inc = np.empty((N, int(cnt.max()) + 16), dtype=np.int64)
    fill = np.zeros(N, dtype=np.int64)
    for k in range(M):
        if inpatch[k]:
            for i in range(4):
                v = quads[k, i]
                inc[v, fill[v]] = k
                fill[v] += 1
    order = np.flatnonzero(cnt > 0)
    fail_off = np.full(N, -1, dtype=np.int64)
    fail_len = np.full(N, -1, dtype=np.int64)
    vis = [np.int64(0)]
    vis.pop()
    changed = np.zeros(N, dtype=np.bool_)
    mark = np.full(N, -1, dtype=np.int64)
    stamp = 0
    rec = np.empty((max_steps + 2, _REC), dtype=np.int64)
    best = np.empty_like(rec)
    pair = np.empty(64 * int(cnt.max() + 1), dtype=np.int64)
    # the work arrays of a chain step: at most 6 defects, each in at most
    # inc.shape[1] quads of 4 edges and 2 diagonals
    cap = 48 * inc.shape[1]
    work = (
        np.empty((cap, _MV), dtype=np.int64),
        np.empty(cap, dtype=np.int64),
        np.empty(cap, dtype=np.int64),
        np.empty(cap),
        np.empty(cap),
    )
    # the pairs searched in a pass, listed under each of their nodes
    head = np.full(N, -1, dtype=np.int64)
    head_pass = np.full(N, -1, dtype=np.int64)
    for p in range(max_passes):
        found_v = [np.int64(0)]
        found_v.pop()
        found_n = [np.int64(0)]
        found_n.pop()
        found_rec = [rec[:0].copy()]
        found_rec.pop()
        e_pair = [pair[:0].copy()]
        e_pair.pop()
        e_off = [np.int64(0)]
        e_off.pop()
        e_len = [np.int64(0)]
        e_len.pop()
        e_next = [np.int64(0)]
        e_next.pop()
        for v in order:
            if fix[v] or d[v] == 0 or cnt[v] != val[v]:
                continue
            if fail_len[v] >= 0:
                touched = False
                for i in range(fail_off[v], fail_off[v] + fail_len[v]):
                    if changed[vis[i]]:
                        touched = True
                        break
                if not touched:
                    continue
            pr = _g_pair(quads, inc, cnt, d, fix, v, pair)
            npair = len(pr)
            hit = -1
            if head_pass[v] == p:
                e = head[v]
                while e >= 0:
                    q = e_pair[e]
                    if len(q) == npair and (q == pr).all():
                        hit = e
                        break
                    e = e_next[e]
            if hit >= 0:
                if e_len[hit] >= 0:
                    fail_off[v] = e_off[hit]
                    fail_len[v] = e_len[hit]
                continue
            stamp += 1
            start = len(vis)
            got, ok = _g_best_chain(
                quads,
                inc,
                cnt,
                d,
                val,
                xy,
                fix,
                cg,
                pr,
                max_steps,
                mark,
                stamp,
                vis,
                rec,
                best,
                work,
            )
            if not ok:
                return False
            if got < 0:
                res_off = start
                res_len = len(vis) - start
                fail_off[v] = res_off
                fail_len[v] = res_len
            else:
                res_off = -1
                res_len = -1
                fail_len[v] = -1
                found_v.append(v)
                found_n.append(got)
                found_rec.append(best[:got].copy())
            # the entry is listed under every node of the pair
            for i in range(npair):
                w = pr[i]
                if head_pass[w] != p:
                    head_pass[w] = p
                    head[w] = -1
                e_pair.append(pr)
                e_off.append(res_off)
                e_len.append(res_len)
                e_next.append(head[w])
                head[w] = len(e_pair) - 1
        new_changed = np.zeros(N, dtype=np.bool_)
        made_any, ok = _g_make_found(
            quads, inc, cnt, d, val, xy, fix, cg, found_v, found_n, found_rec, new_changed
        )
        if not ok:
            return False
        if not made_any:
            break
        changed = new_changed
    # what the plain glide leaves: double dislocations, split by a costly swap
    split = np.empty((1 + 6 * (max_steps + 2), _REC), dtype=np.int64)
    for _ in range(split_passes):
        found_v = [np.int64(0)]
        found_v.pop()
        found_n = [np.int64(0)]
        found_n.pop()
        found_rec = [rec[:0].copy()]
        found_rec.pop()
        for v in order:
            if fix[v] or d[v] == 0 or cnt[v] != val[v]:
                continue
            if len(_g_pair(quads, inc, cnt, d, fix, v, pair)) > 1:
                continue
            stamp += 1
            got, ok = _g_split_chain(
                quads, inc, cnt, d, val, xy, fix, cg, v, max_steps, mark, stamp, split, work
            )
            if not ok:
                return False
            if got >= 0:
                found_v.append(v)
                found_n.append(got)
                found_rec.append(split[:got].copy())
        scratch = np.zeros(N, dtype=np.bool_)
        made_any, ok = _g_make_found(
            quads, inc, cnt, d, val, xy, fix, cg, found_v, found_n, found_rec, scratch
        )
        if not ok:
            return False
        if not made_any:
            break
    return True


@nb.njit(cache=True)
def _lattice_at(G, x0, y0, inv_d, x, y):
    nx, ny = G.shape
    fx = (x - x0) * inv_d
    fy = (y - y0) * inv_d
    fi = min(max(np.floor(fx), 0.0), nx - 2.0)
    fj = min(max(np.floor(fy), 0.0), ny - 2.0)
    a = min(max(fx - fi, 0.0), 1.0)
    b = min(max(fy - fj, 0.0), 1.0)
    i = int(fi)
    j = int(fj)
    return (
        ((1.0 - a) * (1.0 - b)) * G[i, j]
        + (a * (1.0 - b)) * G[i + 1, j]
        + ((1.0 - a) * b) * G[i, j + 1]
        + (a * b) * G[i + 1, j + 1]
    )


@nb.njit(cache=True)
def line_nodes(G, x0, y0, inv_d, px, py, qx, qy, hp, hq, parity, nmin):
    """Reference: ``_linesize.line_nodes`` (inner nodes of a splitting line)."""
    dx = qx - px
    dy = qy - py
    L = np.hypot(dx, dy)
    m = int(min(max(np.ceil(SAMPLES_PER_H * L / min(hp, hq)), 1.0), MAX_SAMPLES))
    s = np.empty(m + 1)
    h = np.empty(m + 1)
    h[0] = hp
    h[m] = hq
    for k in range(m + 1):
        t = k / m
        s[k] = t * L
        if 0 < k < m:
            h[k] = _lattice_at(G, x0, y0, inv_d, px + dx * t, py + dy * t)
    F = np.empty(m + 1)
    F[0] = 0.0
    for k in range(m):
        ds = s[k + 1] - s[k]
        ha = h[k]
        hb = h[k + 1]
        dh = hb - ha
        if abs(dh) <= REL_FLAT * max(ha, hb):
            piece = ds / (0.5 * (ha + hb))
        else:
            piece = ds / dh * np.log(hb / ha)
        F[k + 1] = F[k] + piece
    nstar = F[m]
    n = parity + 2 * np.rint((nstar - parity) / 2.0)
    nm = nmin + ((nmin - parity) % 2)
    if n < nm:
        n = nm
    n = int(n)
    if n <= 1:
        return np.empty((0, 2)), np.empty(0)
    xy = np.empty((n - 1, 2))
    hk = np.empty(n - 1)
    k = 0
    for c in range(1, n):
        target = nstar * c / n
        while k < m and F[k + 1] <= target:
            k += 1
        kk = min(max(k, 0), m - 1)
        sa = s[kk]
        h0 = h[kk]
        h1 = h[kk + 1]
        dsk = s[kk + 1] - sa
        dhk = h1 - h0
        dF = target - F[kk]
        if abs(dhk) <= REL_FLAT * max(h0, h1):
            sk = sa + dF * 0.5 * (h0 + h1)
        else:
            grad = dhk / (dsk if dsk > 0 else 1.0)
            sk = sa + (h0 * np.expm1(dF * grad)) / grad
        sk = min(max(sk, sa), s[kk + 1])
        frac = (sk - sa) / dsk if dsk > 0 else 0.0
        hk[c - 1] = h0 + (h1 - h0) * frac
        r = sk / L
        xy[c - 1, 0] = px + dx * r
        xy[c - 1, 1] = py + dy * r
    return xy, hk


@nb.njit(cache=True)
def swap_pass(quads, xy, fix, dev, e, owner, pairs, cand, cg):
    """Reference: ``_swap._swap_pass`` (one pass of valence edge swaps, in place)."""
    touched = np.zeros(quads.shape[0], dtype=np.bool_)
    changed = False
    hexa = np.empty(6, dtype=np.int64)
    base = np.empty(6, dtype=np.int64)
    d = np.empty(6, dtype=np.int64)
    u = np.empty(6, dtype=np.int64)
    for ci in range(cand.shape[0]):
        c = cand[ci]
        h1 = pairs[c, 0]
        h2 = pairs[c, 1]
        q1 = owner[h1]
        q2 = owner[h2]
        if touched[q1] or touched[q2]:
            continue
        a = e[h1, 0]
        b = e[h1, 1]
        i1 = 0
        while quads[q1, i1] != a:
            i1 += 1
        if quads[q1, (i1 + 1) % 4] != b:
            continue
        i2 = 0
        while quads[q2, i2] != b:
            i2 += 1
        if quads[q2, (i2 + 1) % 4] != a:
            continue
        if not _hexagon(quads, q1, i1, q2, i2, a, b, hexa):
            continue
        before = 0
        for x in range(6):
            base[x] = dev[hexa[x]]
            before += base[x] * base[x]
        best_s = -1
        best_after = 0
        for s in range(1, 3):
            for x in range(6):
                d[x] = base[x]
            d[0] -= 1
            d[3] -= 1
            d[s] += 1
            d[s + 3] += 1
            after = 0
            for x in range(6):
                after += d[x] * d[x]
            if after < before and (best_s < 0 or after < best_after):
                for x in range(6):
                    u[x] = hexa[(x + s) % 6]
                if _g_quad_ok(xy, fix, u[0], u[1], u[2], u[3], cg) and _g_quad_ok(
                    xy, fix, u[3], u[4], u[5], u[0], cg
                ):
                    best_s = s
                    best_after = after
        if best_s < 0:
            continue
        s = best_s
        for x in range(6):
            u[x] = hexa[(x + s) % 6]
        quads[q1, 0] = u[0]
        quads[q1, 1] = u[1]
        quads[q1, 2] = u[2]
        quads[q1, 3] = u[3]
        quads[q2, 0] = u[3]
        quads[q2, 1] = u[4]
        quads[q2, 2] = u[5]
        quads[q2, 3] = u[0]
        touched[q1] = True
        touched[q2] = True
        dev[hexa[0]] -= 1
        dev[hexa[3]] -= 1
        dev[hexa[s]] += 1
        dev[hexa[s + 3]] += 1
        changed = True
    return changed


@nb.njit(cache=True)
def smooth_iterations(
    P, quads, h, cnodes, cptr, ptr, inc, w, tol, free, active, it0, it1, eps_tangle, eps_flat
):
    """Sweeps ``it0 .. it1 - 1`` of the loop of ``_smooth.smooth_points``.

    Returns ``(next sweep, converged)``; ``active`` is updated in place.
    """
    M = quads.shape[0]
    hq2 = np.empty(M)
    for it in range(it0, it1):
        for q in range(M):
            m = (((0.0 + h[quads[q, 0]]) + h[quads[q, 1]]) + h[quads[q, 2]]) + h[quads[q, 3]]
            m = m / 4.0
            hq2[q] = m * m
        smin = min_corner_det(P, quads, hq2)
        delta = np.sqrt(eps_tangle * (eps_tangle - smin)) if smin < eps_flat else 0.0
        if delta > 0:
            for v in range(free.shape[0]):
                active[v] = free[v]
        moved = 0.0
        wake = np.zeros(P.shape[0], dtype=np.bool_)
        for c in range(cptr.shape[0] - 1):
            mv = sweep_color(
                P, quads, hq2, h, cnodes[cptr[c] : cptr[c + 1]], ptr, inc, w, delta, active,
                wake, tol,
            )  # fmt: skip
            moved = max(moved, mv)
        any_active = False
        for v in range(free.shape[0]):
            active[v] = wake[v] and free[v]
            any_active = any_active or active[v]
        if (moved < tol or not any_active) and delta == 0.0:
            return it + 1, True
    return it1, False


@nb.njit(cache=True)
def _grow_nodes(xy, h, fixed, degree, need):
    cap = max(2 * h.shape[0], need)
    xy2 = np.zeros((cap, 2))
    h2 = np.zeros(cap)
    f2 = np.zeros(cap, dtype=np.bool_)
    d2 = np.zeros(cap, dtype=np.int64)
    n = h.shape[0]
    xy2[:n] = xy
    h2[:n] = h
    f2[:n] = fixed
    d2[:n] = degree
    return xy2, h2, f2, d2


@nb.njit(cache=True)
def _grow_int(a, need):
    b = np.zeros(max(2 * a.shape[0], need), dtype=np.int64)
    b[: a.shape[0]] = a
    return b


@nb.njit(cache=True)
def segments_blocked(P, Q, pid, qid, A, B, aid, bid):
    """Reference: ``_split._segments_blocked``, the same tests per pair, with an early exit.

    A segment stops at the first edge that blocks it, so the many candidate
    bridges that cross other holes cost a few edges each, not all of them.
    """
    K = P.shape[0]
    E = A.shape[0]
    out = np.zeros(K, dtype=np.bool_)
    for k in range(K):
        d0 = Q[k, 0] - P[k, 0]
        d1 = Q[k, 1] - P[k, 1]
        L2 = d0 * d0 + d1 * d1
        tol = 1e-12 * L2
        rt = np.sqrt(tol) * np.sqrt(L2)
        for e in range(E):
            ax = A[e, 0] - P[k, 0]
            ay = A[e, 1] - P[k, 1]
            o1 = d0 * ay - d1 * ax
            a_shared = aid[e] == pid[k] or aid[e] == qid[k]
            if not a_shared and abs(o1) <= rt and L2 > 0:
                ta = (ax * d0 + ay * d1) / L2
                if ta > 1e-9 and ta < 1 - 1e-9:
                    out[k] = True
                    break
            if a_shared or bid[e] == pid[k] or bid[e] == qid[k]:
                continue
            bx = B[e, 0] - P[k, 0]
            by = B[e, 1] - P[k, 1]
            o2 = d0 * by - d1 * bx
            if not ((o1 > tol and o2 < -tol) or (o1 < -tol and o2 > tol)):
                continue
            e0 = B[e, 0] - A[e, 0]
            e1 = B[e, 1] - A[e, 1]
            o3 = e0 * (P[k, 1] - A[e, 1]) - e1 * (P[k, 0] - A[e, 0])
            o4 = e0 * (Q[k, 1] - A[e, 1]) - e1 * (Q[k, 0] - A[e, 0])
            if (o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0):
                out[k] = True
                break
    return out


@nb.njit(cache=True)
def _point_in_loop(px, py, X):
    """Reference: ``_geom2d.point_in_loop`` (even-odd ray test)."""
    K = X.shape[0]
    cnt = 0
    for k in range(K):
        kn = k + 1 if k + 1 < K else 0
        x, y = X[k, 0], X[k, 1]
        xn, yn = X[kn, 0], X[kn, 1]
        if (y > py) != (yn > py):
            xint = x + (py - y) * (xn - x) / (yn - y)
            if px < xint:
                cnt += 1
    return cnt % 2 == 1


@nb.njit(cache=True)
def split_run(
    xy, h, fixed, degree, nn, sbuf, soff, slen, sstall, ns, quads, nq,
    const_h, G, x0, y0, inv_d, min_ang, guard, w, cw1, cw2, stall_max, max_loops, processed,
):  # fmt: skip
    """The recursion of ``_split._Splitter.run`` over a stack of loops.

    The stack holds loop ``t`` as ``sbuf[soff[t] : soff[t] + slen[t]]`` with
    its stall count ``sstall[t]``; loops are popped from the end, parts pushed
    in the reference's order, nodes and quads appended in its order. Returns
    ``status`` (0: the stack is empty; 1: the top loop needs the reference,
    a ring closure or a closure node outside its hexagon; 2: ``max_loops``)
    with every array, which may have been reallocated.
    """
    bufA = np.empty(16, dtype=np.int64)
    bufB = np.empty(16, dtype=np.int64)
    lenA = lenB = mode = i = a = b = bi = bj = 0
    status = 0
    while ns > 0:
        t = ns - 1
        N = slen[t]
        stall = sstall[t]
        if processed + 1 > max_loops:
            status = 2
            break
        lp = sbuf[soff[t] : soff[t] + N].copy()
        X = np.empty((N, 2))
        H = np.empty(N)
        fx = np.empty(N, dtype=np.bool_)
        dg = np.empty(N, dtype=np.int64)
        for k in range(N):
            X[k, 0] = xy[lp[k], 0]
            X[k, 1] = xy[lp[k], 1]
            H[k] = h[lp[k]]
            fx[k] = fixed[lp[k]]
            dg[k] = degree[lp[k]]
        n_new = 0
        new_xy = np.empty((0, 2))
        new_h = np.empty(0)
        nparts = 0
        if N == 4:
            processed += 1
            ns -= 1
            if nq + 1 > quads.shape[0]:
                q2 = np.zeros((max(2 * quads.shape[0], nq + 1), 4), dtype=np.int64)
                q2[:nq] = quads[:nq]
                quads = q2
            for c in range(4):
                quads[nq, c] = lp[c]
            nq += 1
            continue
        if N == 6:
            mode, i = six_choice(X, H, fx, dg, guard, cw1, cw2)
            if mode == 0:
                status = 1
                break
            if mode == 2:
                cx = 0.0
                cy = 0.0
                hm = 0.0
                for k in range(6):
                    cx += X[k, 0]
                    cy += X[k, 1]
                    hm += H[k]
                cx = cx / 6.0
                cy = cy / 6.0
                hm = hm / 6.0
                if not _point_in_loop(cx, cy, X):
                    status = 1
                    break
                new_xy = np.empty((1, 2))
                new_xy[0, 0] = cx
                new_xy[0, 1] = cy
                new_h = np.empty(1)
                new_h[0] = hm
                n_new = 1
        else:
            strict = stall >= stall_max
            bi = -1
            bj = -1
            for r in range(2):
                ii, jj = best_split(X, H, fx, dg, lp, min_ang, guard, r == 1, w, strict)
                if ii >= 0:
                    bi = ii
                    bj = jj
                    break
            if bi < 0:
                status = 1
                break
            gap = bj - bi
            nmin = max(1, max(4 - gap, 4 - (N - gap)))
            a = lp[bi]
            b = lp[bj]
            px, py = xy[a, 0], xy[a, 1]
            qx, qy = xy[b, 0], xy[b, 1]
            if const_h > 0:
                L = np.hypot(qx - px, qy - py)
                nstar = L / const_h
                par = gap % 2
                n = par + 2 * np.rint((nstar - par) / 2.0)
                nm = nmin + ((nmin - par) % 2)
                if n < nm:
                    n = nm
                n = int(n)
                k_new = n - 1 if n > 1 else 0
                new_xy = np.empty((k_new, 2))
                new_h = np.full(k_new, const_h)
                for c in range(1, n):
                    tt = c / n
                    new_xy[c - 1, 0] = px + (qx - px) * tt
                    new_xy[c - 1, 1] = py + (qy - py) * tt
            else:
                new_xy, new_h = line_nodes(
                    G, x0, y0, inv_d, px, py, qx, qy, h[a], h[b], gap % 2, nmin
                )
            n_new = new_xy.shape[0]
        # the loop is consumed: pop it, add the new nodes
        processed += 1
        ns -= 1
        if nn + n_new > h.shape[0]:
            xy, h, fixed, degree = _grow_nodes(xy, h, fixed, degree, nn + n_new)
        for k in range(n_new):
            xy[nn + k, 0] = new_xy[k, 0]
            xy[nn + k, 1] = new_xy[k, 1]
            h[nn + k] = new_h[k]
            fixed[nn + k] = False
            degree[nn + k] = 2
        n0 = nn
        nn += n_new
        # the parts, in the reference's order
        if N == 6 and mode == 1:
            j = i + 3
            degree[lp[i]] += 1
            degree[lp[j]] += 1
            nparts = 2
            for c in range(4):
                bufA[c] = lp[(i + c) % 6] if c < 3 else lp[j]
                bufB[c] = lp[(j + c) % 6] if c < 3 else lp[i]
            lenA = 4
            lenB = 4
        elif N == 6:
            for k in (i, i + 2, i + 4):
                degree[lp[k % 6]] += 1
            nparts = 3
        else:
            degree[a] += 1
            degree[b] += 1
            nparts = 2
            lenA = bj - bi + 1 + n_new
            lenB = N - bj + bi + 1 + n_new
            if bufA.shape[0] < lenA:
                bufA = np.empty(2 * lenA, dtype=np.int64)
            if bufB.shape[0] < lenB:
                bufB = np.empty(2 * lenB, dtype=np.int64)
            for c in range(bj - bi + 1):
                bufA[c] = lp[bi + c]
            for c in range(n_new):
                bufA[bj - bi + 1 + c] = n0 + n_new - 1 - c
            for c in range(N - bj):
                bufB[c] = lp[bj + c]
            for c in range(bi + 1):
                bufB[N - bj + c] = lp[c]
            for c in range(n_new):
                bufB[N - bj + bi + 1 + c] = n0 + c
        top = soff[ns - 1] + slen[ns - 1] if ns > 0 else 0
        for part in range(nparts):
            if nparts == 3:
                plen = 4
            else:
                plen = lenA if part == 0 else lenB
            if ns + 1 > soff.shape[0]:
                soff = _grow_int(soff, ns + 1)
                slen = _grow_int(slen, ns + 1)
                sstall = _grow_int(sstall, ns + 1)
            if top + plen > sbuf.shape[0]:
                sbuf = _grow_int(sbuf, top + plen)
            for c in range(plen):
                if nparts == 3:
                    if c < 3:
                        sbuf[top + c] = lp[(i + 2 * part + c) % 6]
                    else:
                        sbuf[top + c] = n0
                elif part == 0:
                    sbuf[top + c] = bufA[c]
                else:
                    sbuf[top + c] = bufB[c]
            soff[ns] = top
            slen[ns] = plen
            sstall[ns] = stall + 1 if plen >= N else 0
            ns += 1
            top += plen
    return status, xy, h, fixed, degree, nn, sbuf, soff, slen, sstall, ns, quads, nq, processed


# -- two-move look-ahead (reference: ``_lookahead``) ---------------------------
# A move is 15 ints: kind (0 swap, 1 collapse), then a swap's 14 ints (as in
# the glide) or a collapse's k, a, b, c, d (quad k merged along its diagonal
# a-c, see ``_Topo.collapses_of``). The undo log holds rows of 6 ints:
# (0, k, quad) restores quad k, (1, k, ...) revives quad k, (2, v, ...) puts
# node v back at its position in the float log.
_LMV = 15


@nb.njit(cache=True)
def _l_log_quad(quads, log, nlog, k):
    log[nlog, 0] = 0
    log[nlog, 1] = k
    for x in range(4):
        log[nlog, 2 + x] = quads[k, x]
    return nlog + 1


@nb.njit(cache=True)
def _l_undo(quads, inc, cnt, d, val, alive, P, log, flog, nlog, mark):
    """Undo the log back to ``mark``; returns ``(mark, ok)``."""
    ok = True
    for e in range(nlog - 1, mark - 1, -1):
        t = log[e, 0]
        k = log[e, 1]
        if t == 0:
            ok = (
                _g_set(quads, inc, cnt, d, val, k, log[e, 2], log[e, 3], log[e, 4], log[e, 5])
                and ok
            )
        elif t == 1:
            alive[k] = True
        else:
            P[k, 0] = flog[e, 0]
            P[k, 1] = flog[e, 1]
    return mark, ok


@nb.njit(cache=True)
def _edge_mate(quads, inc, cnt, k, a, b):
    """The one other quad at edge a-b of quad ``k`` (incidence of ``a``), or -1."""
    k2 = -1
    count = 0
    for s in range(cnt[a]):
        j = inc[a, s]
        if j != k and _l_in(quads, j, b):
            k2 = j
            count += 1
    return k2 if count == 1 else -1


@nb.njit(cache=True)
def _put_swap(row, k, k2, hexa, sdiag, a, b):
    """A swap's record: its two quads, the two new quads, the old and the new diagonal."""
    row[0] = k
    row[1] = k2
    for x in range(4):
        row[2 + x] = hexa[(sdiag + x) % 6]
        row[6 + x] = hexa[(sdiag + 3 + x) % 6]
    row[10] = a
    row[11] = b
    row[12] = hexa[sdiag]
    row[13] = hexa[sdiag + 3]


@nb.njit(cache=True)
def _l_in(quads, j, v):
    return quads[j, 0] == v or quads[j, 1] == v or quads[j, 2] == v or quads[j, 3] == v


@nb.njit(cache=True)
def _l_moves(quads, inc, cnt, val, fix, alive, ks, nk, out):
    """Reference: ``_Topo.moves_of`` (swaps, then collapses, of each quad); returns the count."""
    n = 0
    hexa = np.empty(6, dtype=np.int64)
    for r in range(nk):
        k = ks[r]
        if not alive[k]:
            continue
        # swaps_of(k)
        for i in range(4):
            a = quads[k, i]
            b = quads[k, (i + 1) % 4]
            k2 = _edge_mate(quads, inc, cnt, k, a, b)
            if k2 < 0:
                continue
            jb = 0
            while quads[k2, jb] != b:
                jb += 1
            if quads[k2, (jb + 1) % 4] != a:
                continue
            if not _hexagon(quads, k, i, k2, jb, a, b, hexa):
                continue
            for sdiag in (1, 2):
                out[n, 0] = 0
                _put_swap(out[n, 1:], k, k2, hexa, sdiag, a, b)
                n += 1
        # collapses_of(k)
        for i in range(2):
            a = quads[k, i]
            b = quads[k, i + 1]
            c = quads[k, i + 2]
            dd = quads[k, (i + 3) % 4]
            if fix[a] or fix[c] or val[a] != 3 or val[c] != 3:
                continue
            if not (cnt[a] == val[a] and cnt[c] == val[c]):
                continue
            if val[b] < 4 or val[dd] < 4:
                continue
            common = 0
            for s in range(cnt[a]):
                if _l_in(quads, inc[a, s], c):
                    common += 1
            if common > 1:
                continue
            out[n, 0] = 1
            out[n, 1] = k
            out[n, 2] = a
            out[n, 3] = b
            out[n, 4] = c
            out[n, 5] = dd
            n += 1
    return n


@nb.njit(cache=True)
def _l_gain(d, mv):
    """Reference: ``_Topo.gain``."""
    if mv[0] == 0:
        return 4 - 2 * (d[mv[11]] + d[mv[12]]) + 2 * (d[mv[13]] + d[mv[14]])
    a = mv[2]
    b = mv[3]
    c = mv[4]
    dd = mv[5]
    return (d[b] - 1) ** 2 + (d[dd] - 1) ** 2 - d[a] ** 2 - d[c] ** 2 - d[b] ** 2 - d[dd] ** 2


@nb.njit(cache=True)
def _l_cost(fix, cheap, v, x):
    """Reference: ``_Topo.cost`` (the boundary trade's cost of deviation ``x``, times four)."""
    if x == 1 and cheap[v]:
        return 1
    if fix[v]:
        return 4 * x * x
    return 4 if x != 0 else 0


@nb.njit(cache=True)
def _l_tgain(d, mv, fix, cheap, trade):
    """Reference: ``_Topo.gain``, priced as the boundary trade's ``cost`` when ``trade``."""
    if not trade:
        return _l_gain(d, mv)
    if mv[0] == 0:
        g = 0
        for v in (mv[11], mv[12]):
            g += _l_cost(fix, cheap, v, d[v] - 1) - _l_cost(fix, cheap, v, d[v])
        for v in (mv[13], mv[14]):
            g += _l_cost(fix, cheap, v, d[v] + 1) - _l_cost(fix, cheap, v, d[v])
        return g
    b = mv[3]
    dd = mv[5]
    return (
        _l_cost(fix, cheap, b, d[b] - 1)
        + _l_cost(fix, cheap, dd, d[dd] - 1)
        - _l_cost(fix, cheap, b, d[b])
        - _l_cost(fix, cheap, dd, d[dd])
        - 8
    )


@nb.njit(cache=True)
def _l_nodes(quads, ks, nk, buf, n):
    """Reference: ``_nodes_of``: appends the nodes of quads ``ks`` (repeats kept)."""
    for r in range(nk):
        for x in range(4):
            v = quads[ks[r], x]
            if v >= 0:
                buf[n] = v
                n += 1
    return n


@nb.njit(cache=True)
def _l_move_nodes(quads, inc, cnt, mv, buf, n):
    """Reference: ``_nodes_of(t, _quads_of(kind, mv, t))``, appended to ``buf``."""
    if mv[0] == 0:
        for k in (mv[1], mv[2]):
            for x in range(4):
                buf[n] = quads[k, x]
                n += 1
        return n
    for v in (mv[2], mv[4]):
        n = _l_nodes(quads, inc[v], cnt[v], buf, n)
    return n


@nb.njit(cache=True)
def _l_apply(quads, inc, cnt, d, val, alive, P, fix, cg, mv, log, flog, nlog, touched):
    """Reference: ``_Topo.apply``. Returns ``(touched quads or -1, nlog, ok)``.

    The touched quads go to ``touched`` (a collapse's in ascending order);
    ``ok`` is False on incidence overflow.
    """
    if mv[0] == 0:
        if not (
            _g_quad_ok(P, fix, mv[3], mv[4], mv[5], mv[6], cg)
            and _g_quad_ok(P, fix, mv[7], mv[8], mv[9], mv[10], cg)
        ):
            return -1, nlog, True
        k = mv[1]
        k2 = mv[2]
        nlog = _l_log_quad(quads, log, nlog, k)
        nlog = _l_log_quad(quads, log, nlog, k2)
        ok = _g_set(quads, inc, cnt, d, val, k, mv[3], mv[4], mv[5], mv[6])
        ok = _g_set(quads, inc, cnt, d, val, k2, mv[7], mv[8], mv[9], mv[10]) and ok
        touched[0] = k
        touched[1] = k2
        return 2, nlog, ok
    mark = nlog
    k = mv[1]
    a = mv[2]
    c = mv[4]
    log[nlog, 0] = 2
    log[nlog, 1] = a
    flog[nlog, 0] = P[a, 0]
    flog[nlog, 1] = P[a, 1]
    nlog += 1
    P[a, 0] = 0.5 * (P[a, 0] + P[c, 0])
    P[a, 1] = 0.5 * (P[a, 1] + P[c, 1])
    ring = inc[c, : cnt[c]].copy()
    ok = True
    for j in ring:
        if j == k:
            continue
        nlog = _l_log_quad(quads, log, nlog, j)
        q = quads[j].copy()
        for x in range(4):
            if q[x] == c:
                q[x] = a
        ok = _g_set(quads, inc, cnt, d, val, j, q[0], q[1], q[2], q[3]) and ok
    nlog = _l_log_quad(quads, log, nlog, k)
    ok = _g_set(quads, inc, cnt, d, val, k, -1, -1, -1, -1) and ok
    log[nlog, 0] = 1
    log[nlog, 1] = k
    nlog += 1
    alive[k] = False
    nt = cnt[a]
    touched[:nt] = np.sort(inc[a, :nt])
    if not ok:
        return nt, nlog, False
    for r in range(nt):
        j = touched[r]
        if alive[j] and not _g_quad_ok(
            P, fix, quads[j, 0], quads[j, 1], quads[j, 2], quads[j, 3], cg
        ):
            nlog, ok = _l_undo(quads, inc, cnt, d, val, alive, P, log, flog, nlog, mark)
            return -1, nlog, ok
    return nt, nlog, True


@nb.njit(cache=True)
def _l_best_at(
    quads, inc, cnt, d, val, alive, P, fix, cg, slack, v, log, flog, bmv, bnodes, cheap, trade
):
    """Reference: ``_best_at``. Returns ``(gain, moves, nodes, ok)``; no move: ``moves == 0``.

    The best moves go to ``bmv``, the nodes of the quads they touch to
    ``bnodes``; the mesh is left as it was.
    """
    cap = inc.shape[1]
    ks = np.sort(inc[v, : cnt[v]])
    cand = np.empty((10 * len(ks), _LMV), dtype=np.int64)
    nc = _l_moves(quads, inc, cnt, val, fix, alive, ks, len(ks), cand)
    t1 = np.empty(cap, dtype=np.int64)
    t2 = np.empty(cap, dtype=np.int64)
    cand2 = np.empty((10 * cap, _LMV), dtype=np.int64)
    before = np.empty(8 * cap + 8, dtype=np.int64)
    fnodes = np.empty(20 * cap + 8, dtype=np.int64)
    cnodes = np.empty(20 * cap + 8, dtype=np.int64)
    fmv = np.empty((2, _LMV), dtype=np.int64)
    nbest = 0
    bg = 0
    bn = 0
    for r in range(nc):
        mv = cand[r]
        g1 = _l_tgain(d, mv, fix, cheap, trade)
        if g1 > slack or (nbest > 0 and g1 >= bg and g1 < 0):
            continue
        nb0 = _l_move_nodes(quads, inc, cnt, mv, before, 0)
        nt1, nlog, ok = _l_apply(quads, inc, cnt, d, val, alive, P, fix, cg, mv, log, flog, 0, t1)
        if not ok:
            return 0, 0, 0, False
        if nt1 < 0:
            continue
        nfound = 0
        fg = 0
        fn = 0
        if g1 < 0:
            nfound = 1
            fg = g1
            fmv[0] = mv
            fnodes[:nb0] = before[:nb0]
            fn = _l_nodes(quads, t1, nt1, fnodes, nb0)
        else:
            nc2 = _l_moves(quads, inc, cnt, val, fix, alive, t1, nt1, cand2)
            for r2 in range(nc2):
                mv2 = cand2[r2]
                g2 = _l_tgain(d, mv2, fix, cheap, trade)
                if g1 + g2 >= 0 or (nfound > 0 and g1 + g2 >= fg):
                    continue
                cnodes[:nb0] = before[:nb0]
                n2 = _l_move_nodes(quads, inc, cnt, mv2, cnodes, nb0)
                mark = nlog
                nt2, nlog, ok = _l_apply(
                    quads, inc, cnt, d, val, alive, P, fix, cg, mv2, log, flog, nlog, t2
                )
                if not ok:
                    return 0, 0, 0, False
                if nt2 < 0:
                    continue
                nfound = 2
                fg = g1 + g2
                fmv[0] = mv
                fmv[1] = mv2
                fn = _l_nodes(quads, t2, nt2, cnodes, n2)
                fnodes[:fn] = cnodes[:fn]
                nlog, ok = _l_undo(quads, inc, cnt, d, val, alive, P, log, flog, nlog, mark)
                if not ok:
                    return 0, 0, 0, False
        nlog, ok = _l_undo(quads, inc, cnt, d, val, alive, P, log, flog, nlog, 0)
        if not ok:
            return 0, 0, 0, False
        if nfound > 0 and (nbest == 0 or fg < bg):
            nbest = nfound
            bg = fg
            bmv[:nfound] = fmv[:nfound]
            bn = fn
            bnodes[:fn] = fnodes[:fn]
    return bg, nbest, bn, True


@nb.njit(cache=True)
def _l_grow(quads, inc, cnt, nodes, mark, stamp):
    """Reference: ``_grow``: ``nodes`` and the nodes of their quads (unsorted)."""
    out = [np.int64(0)]
    out.pop()
    for v in nodes:
        if mark[v] != stamp:
            mark[v] = stamp
            out.append(v)
    for v in nodes:
        for s in range(cnt[v]):
            k = inc[v, s]
            for x in range(4):
                w = quads[k, x]
                if mark[w] != stamp:
                    mark[w] = stamp
                    out.append(w)
    return np.array(out, dtype=np.int64)


@nb.njit(cache=True)
def lookahead(P, quads, val, ideal, fix, cg, max_passes, slack, extra, cheap, trade):
    """Reference: ``_lookahead.lookahead_cleanup`` on the patch ``quads`` (changed in place).

    With ``trade``, the passes of ``_lookahead.boundary_trade``: the moves priced
    by ``_Topo.cost`` (``cheap`` its nodes where one quad too many costs a quarter).

    ``P`` (moved by collapses) and ``val`` (global valences) are changed in
    place too. Returns ``(ok, alive)``: ``alive`` flags the quads that were
    not collapsed; ``ok`` is False if a node outgrew its ``extra`` spare
    incidence slots (the caller then falls back to the reference).
    """
    N = P.shape[0]
    M = quads.shape[0]
    cnt = np.zeros(N, dtype=np.int64)
    for k in range(M):
        for i in range(4):
            v = quads[k, i]
            first = True
            for x in range(i):
                if quads[k, x] == v:
                    first = False
            if first:
                cnt[v] += 1
    cap = int(cnt.max()) + extra
    inc = np.empty((N, cap), dtype=np.int64)
    fill = np.zeros(N, dtype=np.int64)
    for k in range(M):
        for i in range(4):
            v = quads[k, i]
            first = True
            for x in range(i):
                if quads[k, x] == v:
                    first = False
            if first:
                inc[v, fill[v]] = k
                fill[v] += 1
    d = val - ideal
    alive = np.ones(M, dtype=np.bool_)
    nl = 4 * cap + 16
    log = np.empty((nl, 6), dtype=np.int64)
    flog = np.empty((nl, 2))
    bmv = np.empty((2, _LMV), dtype=np.int64)
    bnodes = np.empty(20 * cap + 8, dtype=np.int64)
    t1 = np.empty(cap, dtype=np.int64)
    used = np.zeros(N, dtype=np.bool_)
    mark = np.full(N, -1, dtype=np.int64)
    stamp = 0
    visit = np.flatnonzero(cnt > 0)
    for _ in range(max_passes):
        f_g = [np.int64(0)]
        f_g.pop()
        f_mv = [bmv[:0].copy()]
        f_mv.pop()
        f_nodes = [bnodes[:0].copy()]
        f_nodes.pop()
        f_key = [np.int64(0)]
        f_key.pop()
        for v in visit:
            if fix[v] or d[v] == 0 or cnt[v] != val[v]:
                continue
            g, nmv, nn, ok = _l_best_at(
                quads, inc, cnt, d, val, alive, P, fix, cg, slack, v, log, flog, bmv, bnodes,
                cheap, trade,
            )  # fmt: skip
            if not ok:
                return False, alive
            if nmv > 0:
                f_g.append(g)
                f_mv.append(bmv[:nmv].copy())
                f_nodes.append(bnodes[:nn].copy())
                f_key.append(g * N + v)  # sorts as (gain, node)
        order = np.argsort(np.array(f_key, dtype=np.int64))
        used[:] = False
        used_list = [np.int64(0)]
        used_list.pop()
        made = 0
        for e in order:
            nodes = f_nodes[e]
            clash = False
            for w in nodes:
                if used[w]:
                    clash = True
                    break
            if clash:
                continue
            moves = f_mv[e]
            nlog = 0
            done = True
            for r in range(moves.shape[0]):
                nt, nlog, ok = _l_apply(
                    quads, inc, cnt, d, val, alive, P, fix, cg, moves[r], log, flog, nlog, t1
                )
                if not ok:
                    return False, alive
                if nt < 0:
                    done = False
                    break
            if done:
                for w in nodes:
                    if not used[w]:
                        used[w] = True
                        used_list.append(w)
                made += 1
            else:
                nlog, ok = _l_undo(quads, inc, cnt, d, val, alive, P, log, flog, nlog, 0)
                if not ok:
                    return False, alive
        if not made:
            break
        # a node's best pair of moves changes only if its neighbourhood did
        stamp += 1
        grown = _l_grow(quads, inc, cnt, np.array(used_list, dtype=np.int64), mark, stamp)
        stamp += 1
        visit = np.sort(_l_grow(quads, inc, cnt, grown, mark, stamp))
    return True, alive


@nb.njit(cache=True)
def shepard(qx, qy, px, py, s):
    """Reference: ``_sizes.BoundarySizes.__call__`` (inverse-distance-squared weights)."""
    out = np.empty(qx.shape[0])
    for i in range(qx.shape[0]):
        num = 0.0
        den = 0.0
        hit = 0.0
        hsum = 0.0
        for k in range(px.shape[0]):
            dx = qx[i] - px[k]
            dy = qy[i] - py[k]
            d2 = dx * dx + dy * dy
            w = 1.0 / max(d2, 1e-24)
            num += w * s[k]
            den += w
            if d2 < 1e-24:
                hit += 1.0
                hsum += s[k]
        out[i] = hsum / hit if hit > 0 else num / den
    return out


@nb.njit(cache=True)
def locate_linear(qx, qy, lo0, lo1, cell, n0, n1, start, members, p0, d1, d2, det, v, eps):
    """Reference: ``_sizes._TriangleBuckets.locate`` and the linear value of its last hit.

    NaN where no triangle holds the point (the caller takes the nearest node there).
    """
    out = np.full(qx.shape[0], np.nan)
    for i in range(qx.shape[0]):
        fi = np.floor((qx[i] - lo0) / cell)
        fj = np.floor((qy[i] - lo1) / cell)
        bi = min(max(int(fi), 0), n0 - 1) if fi == fi else 0
        bj = min(max(int(fj), 0), n1 - 1) if fj == fj else 0
        b = bi * n1 + bj
        for m in range(start[b], start[b + 1]):
            t = members[m]
            rx = qx[i] - p0[t, 0]
            ry = qy[i] - p0[t, 1]
            l1 = (rx * d2[t, 1] - ry * d2[t, 0]) / det[t]
            l2 = (d1[t, 0] * ry - d1[t, 1] * rx) / det[t]
            if l1 >= -eps and l2 >= -eps and l1 + l2 <= 1 + eps:
                l1 = min(max(l1, 0.0), 1.0)
                l2 = min(max(l2, 0.0), 1.0 - l1)
                out[i] = v[t, 0] * (1 - l1 - l2) + v[t, 1] * l1 + v[t, 2] * l2
    return out


# -- min-max smoothing (reference: ``_worst._sweep_colour`` / ``_soft_min``) ----
# One node's star at a time (the nodes of a colour share no quad, so this is the
# reference's batch node by node). The soft minimum sums its exponentials in
# numpy's pairwise order (``_pairwise_sum``); numba's exp is libm's, which can
# differ from numpy's SIMD exp in the last bit (in 5 % of random arguments), so
# a near tie between two directions could go the other way; the meshes of the
# real parts and the catalogue came out identical all the same.


@nb.njit(cache=True)
def _pairwise_sum(a, n):
    """numpy's ``pairwise_sum`` of ``a[:n]``, ``n <= 128``: the order ``ndarray.sum`` adds in."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@nb.njit(cache=True)
def _star_soft_min(P, star, pad, at, x, y, tau, sj):
    """Reference: ``_worst._soft_min`` of one star (``K`` quads) with its node at ``(x, y)``."""
    return _star_soft_min_in(P, star, pad, at, x, y, tau, sj, np.empty(4), np.empty(4))


@nb.njit(cache=True)
def _star_soft_min_in(P, star, pad, at, x, y, tau, sj, qx, qy):
    """:func:`_star_soft_min` with its corner buffers ``qx``, ``qy`` (4,) given."""
    K = star.shape[0]
    m = np.inf
    for k in range(K):
        for c in range(4):
            if at[k, c]:
                qx[c] = x
                qy[c] = y
            else:
                qx[c] = P[star[k, c], 0]
                qy[c] = P[star[k, c], 1]
        for c in range(4):
            if pad[k]:
                s = 2.0  # a filler never is the worst
            else:
                cn = (c + 1) % 4
                cp = (c + 3) % 4
                ax = qx[cn] - qx[c]
                ay = qy[cn] - qy[c]
                bx = qx[cp] - qx[c]
                by = qy[cp] - qy[c]
                cr = ax * by - ay * bx
                nn = np.sqrt((ax * ax + ay * ay) * (bx * bx + by * by))
                s = cr / nn if nn > 0 else -1.0
            sj[4 * k + c] = s
            if s < m:
                m = s
    for i in range(4 * K):
        sj[i] = np.exp(-(sj[i] - m) / tau)
    return m - tau * np.log(_pairwise_sum(sj, 4 * K))


@nb.njit(cache=True)
def minmax_sweep(P, nodes, stars, pad, at, step0, tau, dirs, halvings, tries, gain):
    """Reference: ``_worst._sweep_colour``, the pattern search of one colour; moves ``P``.

    Returns whether any node moved.
    """
    D = dirs.shape[0]
    sj = np.empty(4 * stars.shape[1])
    qx = np.empty(4)
    qy = np.empty(4)
    moved = False
    for i in range(nodes.shape[0]):
        v = nodes[i]
        star, pd, a = stars[i], pad[i], at[i]
        cur = _star_soft_min_in(P, star, pd, a, P[v, 0], P[v, 1], tau, sj, qx, qy)
        step = step0[i]
        for _ in range(halvings):
            for _ in range(tries):
                x0 = P[v, 0]
                y0 = P[v, 1]
                bx = 0.0
                by = 0.0
                best = -np.inf
                for d in range(D):
                    x = x0 + step * dirs[d, 0]
                    y = y0 + step * dirs[d, 1]
                    val = _star_soft_min_in(P, star, pd, a, x, y, tau, sj, qx, qy)
                    if d == 0 or val > best:  # np.argmax: the first of the best
                        best, bx, by = val, x, y
                if not best > cur + gain:
                    break
                P[v, 0] = bx
                P[v, 1] = by
                cur = best
                moved = True
            step *= 0.5
    return moved


@nb.njit(cache=True)
def worst_corner(P, quads):
    """Reference: ``_geom2d.corner_jacobians(P, quads).min()``, the same arithmetic."""
    m = np.inf
    for q in range(quads.shape[0]):
        for c in range(4):
            o = quads[q, c]
            n = quads[q, (c + 1) % 4]
            p = quads[q, (c + 3) % 4]
            e1x = P[n, 0] - P[o, 0]
            e1y = P[n, 1] - P[o, 1]
            e2x = P[p, 0] - P[o, 0]
            e2y = P[p, 1] - P[o, 1]
            cr = e1x * e2y - e1y * e2x
            den = math.hypot(e1x, e1y) * math.hypot(e2x, e2y)
            s = cr / den if den != 0.0 else -1.0  # numpy: inf or nan, then -1
            if not np.isfinite(s):
                s = -1.0
            if s < m:
                m = s
    return m


@nb.njit(cache=True)
def minmax_smooth(
    P, nodes, stars, pad, at, step0, col_node, col_star, col_k, rq, from_best, taus, tau_ptr,
    dirs, halvings, tries, gain, sweeps, stall, min_gain, bound, left,
):  # fmt: skip
    """Reference: the sweeps of ``_worst._minmax_smooth`` after its colouring; ``P`` is not moved.

    The colours are flattened: colour ``i`` has the nodes ``nodes[col_node[i]:col_node[i + 1]]``
    and stars of ``col_k[i]`` quads from ``col_star[i]`` (rows of ``stars``, ``pad``,
    ``at``). Each colour's sweep is :func:`minmax_sweep`, the region's worst corner
    :func:`worst_corner` (of quads ``rq``). Returns ``(points, work left)``.
    """
    best_w = worst_corner(P, rq)
    best_p = P.copy()
    cur = P.copy()
    ncol = col_k.shape[0]
    for s in range(from_best.shape[0]):
        cur[:] = best_p if from_best[s] else P
        for t in range(tau_ptr[s], tau_ptr[s + 1]):
            tau = taus[t]
            stalled = 0
            for _ in range(sweeps):
                moved = False
                for i in range(ncol):
                    if left <= 0:
                        break
                    a, b = col_node[i], col_node[i + 1]
                    c = b - a
                    k = col_k[i]
                    r0 = col_star[i]
                    left -= c
                    st = stars[r0 : r0 + c * k].reshape((c, k, 4))
                    pd = pad[r0 : r0 + c * k].reshape((c, k))
                    at_i = at[r0 : r0 + c * k].reshape((c, k, 4))
                    if minmax_sweep(
                        cur, nodes[a:b], st, pd, at_i, step0[a:b], tau, dirs, halvings, tries, gain
                    ):
                        moved = True
                w = worst_corner(cur, rq)
                stalled = 0 if w > best_w + min_gain else stalled + 1
                if w > best_w:
                    best_w = w
                    best_p[:] = cur
                if w >= bound:
                    return cur, left
                if left <= 0:
                    return best_p, left
                if not moved or stalled == stall:
                    break
    return best_p, left


@nb.njit(cache=True)
def color_rounds(quads, free, prio, rounds):
    """Reference: ``_smooth.color_nodes`` (Luby rounds); ``(nodes, ptr, done)``.

    Colour ``c`` is ``nodes[ptr[c]:ptr[c + 1]]`` (ascending); ``done`` is False
    when ``rounds`` did not colour every free node.
    """
    n = free.shape[0]
    remaining = free.copy()
    left = 0
    for v in range(n):
        if remaining[v]:
            left += 1
    nodes = np.empty(left, dtype=np.int64)
    ptr = np.zeros(rounds + 1, dtype=np.int64)
    p = np.empty(n, dtype=np.int64)
    nodemax = np.empty(n, dtype=np.int64)
    k = 0
    c = 0
    while c < rounds:
        if left == 0:
            return nodes, ptr[: c + 1], True
        for v in range(n):
            p[v] = prio[v] if remaining[v] else -1
            nodemax[v] = -1
        for q in range(quads.shape[0]):
            m = max(max(p[quads[q, 0]], p[quads[q, 1]]), max(p[quads[q, 2]], p[quads[q, 3]]))
            for i in range(4):
                if m > nodemax[quads[q, i]]:
                    nodemax[quads[q, i]] = m
        for v in range(n):
            if remaining[v] and p[v] == nodemax[v]:
                nodes[k] = v
                k += 1
                remaining[v] = False
                left -= 1
        c += 1
        ptr[c] = k
    return nodes, ptr[: c + 1], left == 0


@nb.njit(cache=True)
def _py_hypot(a, b, v312):
    """CPython's ``math.hypot(a, b)`` to the last bit (``vector_norm`` in ``mathmodule.c``).

    numba's ``math.hypot`` is C's, which differs in about one case in 200.
    ``v312``: the algorithm of CPython 3.12 and later (an exact product, two
    fractional sums); otherwise that of 3.10 and 3.11 (Veltkamp-Dekker squares,
    three fractional sums). The exact product's error term is Dekker's, which
    equals CPython's ``fma(x, y, -x * y)``.
    """
    x0 = abs(a)
    x1 = abs(b)
    mx = x1 if x1 > x0 else x0
    if np.isinf(mx):
        return mx
    if np.isnan(x0) or np.isnan(x1):
        return np.nan
    if mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    if e < -1023:  # subnormal: as CPython, by division (never met on a mesh)
        if v312:
            return 2.2250738585072014e-308 * _py_hypot(
                x0 / 2.2250738585072014e-308, x1 / 2.2250738585072014e-308, v312
            )
        csum = 1.0
        frac = 0.0
        for i in range(2):
            x = (x0 if i == 0 else x1) / mx
            x = x * x
            old = csum
            csum += x
            frac += (old - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    if v312:
        for i in range(2):
            x = (x0 if i == 0 else x1) * scale
            hi, lo = _two_product(x, x)
            s = csum + hi
            frac2 += (csum - s) + hi
            csum = s
            frac1 += lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2))
        hi, lo = _two_product(-h, h)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
        x = csum - 1.0 + (frac1 + frac2)
        h += x / (2.0 * h)
        return h / scale
    for i in range(2):
        x = (x0 if i == 0 else x1) * scale
        t = x * 134217729.0
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * 134217729.0
    hi = t - (t - h)
    lo = h - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


@nb.njit(cache=True)
def _two_product(x, y):
    """``(x * y, fma(x, y, -x * y))`` without an fma: Dekker's exact product."""
    z = x * y
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    return z, xl * yl - (((z - xh * yh) - xl * yh) - xh * yl)


@nb.njit(cache=True)
def _a_cost(fx, ch, v, x):
    """Reference: ``cost`` in ``_lookahead.count_anneal``."""
    if fx[v]:
        return 0.25 if (x == 1 and ch[v]) else float(x * x)
    return 1.0 if x != 0 else 0.0


@nb.njit(cache=True)
def _a_corners_ok(xy, fx, q0, q1, q2, q3, cg, v312):
    """Reference: ``fixed_corners_ok`` in ``_lookahead.count_anneal``."""
    q = (q0, q1, q2, q3)
    for i in range(4):
        if not fx[q[i]]:
            continue
        p = q[(i + 3) % 4]
        n = q[(i + 1) % 4]
        x0 = xy[q[i], 0]
        y0 = xy[q[i], 1]
        ax = xy[n, 0] - x0
        ay = xy[n, 1] - y0
        bx = xy[p, 0] - x0
        by = xy[p, 1] - y0
        cross = ax * by - ay * bx
        dot = ax * bx + ay * by
        norm = _py_hypot(ax, ay, v312) * _py_hypot(bx, by, v312)
        if norm == 0 or cross <= 0 or dot > cg * norm or dot < -cg * norm:
            return False
    return True


@nb.njit(cache=True)
def _a_inc_add(inc, cnt, v, k):
    """Append quad ``k`` to node ``v``'s incidence, growing the table if full."""
    if cnt[v] == inc.shape[1]:
        big = np.empty((inc.shape[0], 2 * inc.shape[1]), dtype=np.int64)
        big[:, : inc.shape[1]] = inc
        inc = big
    inc[v, cnt[v]] = k
    cnt[v] += 1
    return inc


@nb.njit(cache=True)
def _a_inc_remove(inc, cnt, v, k):
    for j in range(cnt[v]):
        if inc[v, j] == k:
            cnt[v] -= 1
            inc[v, j] = inc[v, cnt[v]]
            return


@nb.njit(cache=True)
def _a_edge(Q, inc, cnt, a, b, k):
    """(number of quads with the edge ``a b``, the one of them not ``k``): the reference's ``em``.

    An edge's quads are those at one end holding the other end next to it.
    """
    n = 0
    other = -1
    for j in range(cnt[a]):
        kk = inc[a, j]
        for i in range(4):
            if Q[kk, i] == a:
                if Q[kk, (i + 1) % 4] == b or Q[kk, (i + 3) % 4] == b:
                    n += 1
                    if kk != k:
                        other = kk
                break
    return n, other


@nb.njit(cache=True)
def count_anneal(xy, quads, fx, ch, ideal, pick, luck, cg, v312):
    """Reference: ``_lookahead.count_anneal``'s loop; returns the best quads.

    The reference's edge map (edge -> its quads) is node-to-quad incidence
    here: an edge's quads are those at one end holding the other end next to
    it, so its count and its other quad are the map's. ``pick`` and ``luck``
    are the reference's draws; the norms are Python's ``math.hypot``
    (``_py_hypot``), so the corner guards judge alike.
    """
    N = xy.shape[0]
    nq = quads.shape[0]
    Q = quads.copy()
    val = np.zeros(N, dtype=np.int64)
    for k in range(nq):
        for i in range(4):
            val[Q[k, i]] += 1
    width = 8
    for v in range(N):
        if val[v] + 8 > width:
            width = val[v] + 8
    inc = np.empty((N, width), dtype=np.int64)
    cnt = np.zeros(N, dtype=np.int64)
    for k in range(nq):
        for i in range(4):
            inc = _a_inc_add(inc, cnt, Q[k, i], k)
    cur = 0.0
    for v in range(N):
        if val[v]:
            cur += _a_cost(fx, ch, v, val[v] - ideal[v])
    down = np.empty(N)
    up = np.empty(N)
    for v in range(N):
        x = val[v] - ideal[v]
        down[v] = _a_cost(fx, ch, v, x - 1) - _a_cost(fx, ch, v, x)
        up[v] = _a_cost(fx, ch, v, x + 1) - _a_cost(fx, ch, v, x)
    best = cur
    best_q = Q.copy()
    hexa = np.empty(6, dtype=np.int64)
    u = np.empty(6, dtype=np.int64)
    r2 = np.empty(4, dtype=np.int64)
    for step in range(pick.shape[0]):
        r = pick[step]
        k = r // 8
        i = (r % 8) // 2
        s = 1 + r % 2
        a = Q[k, i]
        b = Q[k, (i + 1) % 4]
        n_on, k2 = _a_edge(Q, inc, cnt, a, b, k)
        if n_on != 2:
            continue
        j = 0
        while Q[k2, j] != b:
            j += 1
        for t in range(4):
            r2[t] = Q[k2, (j + t) % 4]  # b, a, e, f
        if r2[1] != a:
            continue
        c1 = Q[k, (i + 2) % 4]
        d1 = Q[k, (i + 3) % 4]
        e = r2[2]
        f = r2[3]
        if c1 == e or c1 == f or d1 == e or d1 == f:
            continue
        if (not fx[a] and val[a] <= 3) or (not fx[b] and val[b] <= 3):
            continue
        if val[a] <= 1 or val[b] <= 1:
            continue
        hexa[0] = b
        hexa[1] = c1
        hexa[2] = d1
        hexa[3] = a
        hexa[4] = e
        hexa[5] = f
        c = hexa[s]
        d = hexa[s + 3]
        if (not fx[c] and val[c] >= 6) or (not fx[d] and val[d] >= 6):
            continue
        delta = down[a] + down[b] + up[c] + up[d]
        if delta > 0 and delta >= luck[step]:
            continue
        for t in range(6):
            u[t] = hexa[(s + t) % 6]
        if not (
            _a_corners_ok(xy, fx, u[0], u[1], u[2], u[3], cg, v312)
            and _a_corners_ok(xy, fx, u[3], u[4], u[5], u[0], cg, v312)
        ):
            continue
        for t in range(4):
            _a_inc_remove(inc, cnt, Q[k, t], k)
            _a_inc_remove(inc, cnt, Q[k2, t], k2)
        for t in range(4):
            Q[k, t] = u[t]
            Q[k2, t] = u[(t + 3) % 6]
        for t in range(4):
            inc = _a_inc_add(inc, cnt, Q[k, t], k)
            inc = _a_inc_add(inc, cnt, Q[k2, t], k2)
        val[a] -= 1
        val[b] -= 1
        val[c] += 1
        val[d] += 1
        for w in (a, b, c, d):
            x = val[w] - ideal[w]
            down[w] = _a_cost(fx, ch, w, x - 1) - _a_cost(fx, ch, w, x)
            up[w] = _a_cost(fx, ch, w, x + 1) - _a_cost(fx, ch, w, x)
        cur += delta
        if cur < best - 1e-9:
            best = cur
            best_q[:] = Q
    return best_q


# -- beam search over swaps (reference: ``_beam.count_beam``) --------------------
# Line by line the reference's loop (``_beam._swaps`` and the beam) on arrays:
# the costs by quads (``tab``) and the start's cost come from the reference's
# ``_Rules``, so every cost is the same float, and the corner guards take
# Python's hypot (``_py_hypot``). Only the meshes' keys differ: a splitmix64
# hash of each quad's sorted nodes instead of the reference's seeded draws;
# both tell meshes apart (a mesh is the XOR of its quads' keys), so the same
# meshes are skipped as seen, barring a 62-bit collision. The kids are ranked
# by a stable sort on (cost, irregular interior nodes), as ``list.sort`` does.

_B_MASK = np.uint64((1 << 62) - 1)


@nb.njit(cache=True)
def _b_mix(x):
    """splitmix64's finaliser (on uint64, wrapping)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@nb.njit(cache=True)
def _b_key(q0, q1, q2, q3):
    """The key of a quad by its sorted nodes (a sorting network: no array)."""
    if q0 > q1:
        q0, q1 = q1, q0
    if q2 > q3:
        q2, q3 = q3, q2
    if q0 > q2:
        q0, q2 = q2, q0
    if q1 > q3:
        q1, q3 = q3, q1
    if q1 > q2:
        q1, q2 = q2, q1
    h = np.uint64(0x9E3779B97F4A7C15)
    h = _b_mix(h ^ np.uint64(q0))
    h = _b_mix(h ^ np.uint64(q1))
    h = _b_mix(h ^ np.uint64(q2))
    h = _b_mix(h ^ np.uint64(q3))
    return h & _B_MASK


@nb.njit(cache=True)
def _b_swaps(Q, val, down, up, fx, n):
    """Reference: ``_beam._swaps``; rows ``(k, k2, s, b, c1, d1, a, e, f)`` and their Δcost."""
    nq = Q.shape[0]
    bits = 4
    while (1 << bits) < 8 * nq:
        bits += 1
    slot_key = np.full(1 << bits, -1, dtype=np.int64)  # edge key -> edge id, open addressing
    slot_id = np.empty(1 << bits, dtype=np.int64)
    mask = (1 << bits) - 1
    e_cnt = np.zeros(4 * nq, dtype=np.int64)
    e_k = np.zeros(4 * nq, dtype=np.int64)
    e_i = np.zeros(4 * nq, dtype=np.int64)
    e_k2 = np.zeros(4 * nq, dtype=np.int64)
    side = np.empty((nq, 4), dtype=np.int64)
    ne = 0
    for k in range(nq):
        for i in range(4):
            a, b = Q[k, i], Q[k, (i + 1) % 4]
            key = a * n + b if a < b else b * n + a
            at = np.int64((np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(64 - bits))
            while slot_key[at] != -1 and slot_key[at] != key:
                at = (at + 1) & mask
            if slot_key[at] == key:
                eid = slot_id[at]
            else:
                eid = ne
                slot_key[at], slot_id[at] = key, eid
                ne += 1
            c = e_cnt[eid]
            if c == 0:
                e_k[eid], e_i[eid] = k, i
            elif c == 1:
                e_k2[eid] = k
            e_cnt[eid] = c + 1
            side[k, i] = eid
    bad = np.zeros(n, dtype=np.bool_)
    for v in range(n):
        bad[v] = down[v] < 0 or up[v] < 0
    listed = np.zeros(ne, dtype=np.bool_)
    order = np.empty(ne, dtype=np.int64)
    m = 0
    for k in range(nq):
        if bad[Q[k, 0]] or bad[Q[k, 1]] or bad[Q[k, 2]] or bad[Q[k, 3]]:
            for i in range(4):
                eid = side[k, i]
                if not listed[eid]:
                    listed[eid] = True
                    order[m] = eid
                    m += 1
    rows = np.empty((2 * m, 9), dtype=np.int64)
    deltas = np.empty(2 * m, dtype=np.float64)
    r = 0
    for t in range(m):
        eid = order[t]
        if e_cnt[eid] != 2:
            continue
        k, i, k2 = e_k[eid], e_i[eid], e_k2[eid]
        a, b = Q[k, i], Q[k, (i + 1) % 4]
        j = 0
        while Q[k2, j] != b:
            j += 1
        if Q[k2, (j + 1) % 4] != a:
            continue
        c1, d1 = Q[k, (i + 2) % 4], Q[k, (i + 3) % 4]
        e, f = Q[k2, (j + 2) % 4], Q[k2, (j + 3) % 4]
        if c1 == e or c1 == f or d1 == e or d1 == f:
            continue
        if (not fx[a] and val[a] <= 3) or (not fx[b] and val[b] <= 3) or min(val[a], val[b]) <= 1:
            continue
        hexa = (b, c1, d1, a, e, f)
        lose = down[a] + down[b]
        for s in (1, 2):
            c, d = hexa[s], hexa[s + 3]
            if (not fx[c] and val[c] >= 6) or (not fx[d] and val[d] >= 6):
                continue
            if min(min(down[a], down[b]), min(up[c], up[d])) > 0:
                continue
            rows[r, 0], rows[r, 1], rows[r, 2] = k, k2, s
            for u in range(6):
                rows[r, 3 + u] = hexa[u]
            deltas[r] = lose + up[c] + up[d]
            r += 1
    return rows[:r], deltas[:r]


@nb.njit(cache=True)
def count_beam(Q0, val0, tab, fx, xy, cg, c0, inner0, depth, width, climb, v312):
    """Reference: ``_beam.count_beam``'s search; returns the found meshes' costs, counts, quads."""
    n, nq = val0.shape[0], Q0.shape[0]
    h0 = np.uint64(0)
    for k in range(nq):
        h0 ^= _b_key(Q0[k, 0], Q0[k, 1], Q0[k, 2], Q0[k, 3])
    BQ = np.empty((1, nq, 4), dtype=np.int64)
    BQ[0] = Q0
    BV = np.empty((1, n), dtype=np.int64)
    BV[0] = val0
    Bc = np.array([c0])
    Bi = np.array([inner0])
    Bh = np.array([h0])
    seen = Dict.empty(types.uint64, types.boolean)
    seen[h0] = True
    f_cost = List.empty_list(types.float64)
    f_inner = List.empty_list(types.int64)
    f_Q = List.empty_list(types.int64[:, :])
    down = np.zeros(n, dtype=np.float64)
    up = np.zeros(n, dtype=np.float64)
    qa = np.empty(4, dtype=np.int64)
    qb = np.empty(4, dtype=np.int64)
    for _ in range(depth):
        k_cost = List.empty_list(types.float64)
        k_inner = List.empty_list(types.int64)
        k_at = List.empty_list(types.int64)
        k_rows = List.empty_list(types.int64[:])
        k_h = List.empty_list(types.uint64)
        for at in range(BQ.shape[0]):
            c, inner, h = Bc[at], Bi[at], Bh[at]
            Q, val = BQ[at], BV[at]
            for v in range(n):
                x = val[v]
                down[v] = tab[v, x - 1] - tab[v, x] if x > 0 else 0.0
                up[v] = tab[v, x + 1] - tab[v, x]
            rows, deltas = _b_swaps(Q, val, down, up, fx, n)
            for r in range(rows.shape[0]):
                delta = deltas[r]
                if c + delta > c0 + climb:
                    continue
                k, k2, s = rows[r, 0], rows[r, 1], rows[r, 2]
                for t in range(4):
                    qa[t] = rows[r, 3 + (s + t) % 6]
                    qb[t] = rows[r, 3 + (s + 3 + t) % 6]
                hn = (
                    h
                    ^ _b_key(Q[k, 0], Q[k, 1], Q[k, 2], Q[k, 3])
                    ^ _b_key(Q[k2, 0], Q[k2, 1], Q[k2, 2], Q[k2, 3])
                    ^ _b_key(qa[0], qa[1], qa[2], qa[3])
                    ^ _b_key(qb[0], qb[1], qb[2], qb[3])
                )
                if hn in seen or not (
                    _a_corners_ok(xy, fx, qa[0], qa[1], qa[2], qa[3], cg, v312)
                    and _a_corners_ok(xy, fx, qb[0], qb[1], qb[2], qb[3], cg, v312)
                ):
                    continue
                seen[hn] = True
                dn = 0
                a, b, cc, dd = rows[r, 6], rows[r, 3], rows[r, 3 + s], rows[r, 6 + s]
                for v, dv in ((a, -1), (b, -1), (cc, 1), (dd, 1)):
                    if not fx[v]:
                        dn += int(val[v] + dv != 4) - int(val[v] != 4)
                k_cost.append(c + delta)
                k_inner.append(inner + dn)
                k_at.append(at)
                k_rows.append(rows[r].copy())
                k_h.append(hn)
        nk = len(k_cost)
        kc = np.empty(nk, dtype=np.float64)
        ki = np.empty(nk, dtype=np.int64)
        for t in range(nk):
            kc[t], ki[t] = k_cost[t], k_inner[t]
        rank = np.argsort(ki, kind="mergesort")
        rank = rank[np.argsort(kc[rank], kind="mergesort")]
        nBQ = np.empty((min(width, nk), nq, 4), dtype=np.int64)
        nBV = np.empty((min(width, nk), n), dtype=np.int64)
        nBc = np.empty(min(width, nk), dtype=np.float64)
        nBi = np.empty(min(width, nk), dtype=np.int64)
        nBh = np.empty(min(width, nk), dtype=np.uint64)
        kept = 0
        for t in range(nk):
            o = rank[t]
            cost, inner = kc[o], ki[o]
            keep = kept < width
            gain = cost < c0 - 1e-9 or inner < inner0
            if not (keep or gain):
                continue
            row, at = k_rows[o], k_at[o]
            s = row[2]
            Q = BQ[at].copy()
            for u in range(4):
                Q[row[0], u] = row[3 + (s + u) % 6]
                Q[row[1], u] = row[3 + (s + 3 + u) % 6]
            if gain:
                f_cost.append(cost)
                f_inner.append(inner)
                f_Q.append(Q)
            if keep:
                nBQ[kept] = Q
                nBV[kept] = BV[at]
                nBV[kept, row[6]] -= 1
                nBV[kept, row[3]] -= 1
                nBV[kept, row[3 + s]] += 1
                nBV[kept, row[6 + s]] += 1
                nBc[kept], nBi[kept], nBh[kept] = cost, inner, k_h[o]
                kept += 1
        BQ, BV, Bc, Bi, Bh = nBQ[:kept], nBV[:kept], nBc[:kept], nBi[:kept], nBh[:kept]
        if kept == 0:
            break
    nf = len(f_cost)
    out_c = np.empty(nf, dtype=np.float64)
    out_i = np.empty(nf, dtype=np.int64)
    out_Q = np.empty((nf, nq, 4), dtype=np.int64)
    for t in range(nf):
        out_c[t], out_i[t], out_Q[t] = f_cost[t], f_inner[t], f_Q[t]
    return out_c, out_i, out_Q


# -- node polish (reference: ``_smooth._polish_terms``) ----------------------------
# The arithmetic of the energy and its gradient in the reference's order; the
# logs and the sums are left to numpy (``_smooth._CompiledTerms``), whose SIMD
# log can differ from numba's in the last bit.


@nb.njit(cache=True)
def polish_geometry(P, i0, i1, cn, ci, cp, floor, s0, L2, sj, gap):
    """Reference: ``_smooth._polish_terms`` up to its logs (``L2``, ``sj``, ``gap``).

    The squared edge lengths, the corners' scaled Jacobians and their barrier
    gaps; False if a corner is under ``floor``.
    """
    for j in range(i0.shape[0]):
        vx = P[i0[j], 0] - P[i1[j], 0]
        vy = P[i0[j], 1] - P[i1[j], 1]
        L2[j] = vx * vx + vy * vy
    ok = True
    for t in range(ci.shape[0]):
        o = ci[t]
        e1x, e1y = P[cn[t], 0] - P[o, 0], P[cn[t], 1] - P[o, 1]
        e2x, e2y = P[cp[t], 0] - P[o, 0], P[cp[t], 1] - P[o, 1]
        cr = e1x * e2y - e1y * e2x
        s = cr / np.sqrt((e1x * e1x + e1y * e1y) * (e2x * e2x + e2y * e2y))
        sj[t] = s
        if not s >= floor:
            ok = False
        gap[t] = s - floor if s < s0 else s0 - floor
    return ok


@nb.njit(cache=True)
def polish_squares(logL, logh, sj, c_edge, s0, dd, dcdc):
    """Reference: ``_polish_terms``'s squared edge excesses and corner shortfalls."""
    for j in range(logL.shape[0]):
        lr = 0.5 * logL[j] - logh[j]
        d = max(0.0, abs(lr) - c_edge)
        dd[j] = d * d
    for t in range(sj.shape[0]):
        dc = max(0.0, s0 - sj[t])
        dcdc[t] = dc * dc


@nb.njit(cache=True)
def polish_gradient(P, i0, i1, cn, ci, cp, logL, logh, c_edge, s0, gap, wc, barrier, G, g):
    """Reference: ``_polish_terms``'s gradient, summed node by node in ``np.bincount``'s order."""
    G[:] = 0.0
    ne = i0.shape[0]
    for j in range(ne):
        vx = P[i0[j], 0] - P[i1[j], 0]
        vy = P[i0[j], 1] - P[i1[j], 1]
        L2 = vx * vx + vy * vy
        lr = 0.5 * logL[j] - logh[j]
        d = max(0.0, abs(lr) - c_edge)
        f = 2.0 * d * np.sign(lr) / L2
        g[j, 0], g[j, 1] = f * vx, f * vy
    for j in range(ne):
        G[i0[j], 0] += g[j, 0]
        G[i0[j], 1] += g[j, 1]
    for j in range(ne):
        G[i1[j], 0] += -g[j, 0]
        G[i1[j], 1] += -g[j, 1]
    nc = ci.shape[0]
    for t in range(nc):
        o = ci[t]
        e1x, e1y = P[cn[t], 0] - P[o, 0], P[cn[t], 1] - P[o, 1]
        e2x, e2y = P[cp[t], 0] - P[o, 0], P[cp[t], 1] - P[o, 1]
        cr = e1x * e2y - e1y * e2x
        n1 = e1x * e1x + e1y * e1y
        n2 = e2x * e2x + e2y * e2y
        sj = cr / np.sqrt(n1 * n2)
        dc = max(0.0, s0 - sj)
        near = 1.0 if sj < s0 else 0.0
        f = (-2.0 * wc * dc - barrier * near / gap[t]) * sj
        g[ne + t, 0] = f * (e2y / cr - e1x / n1)
        g[ne + t, 1] = f * (-e2x / cr - e1y / n1)
        g[ne + nc + t, 0] = f * (-e1y / cr - e2x / n2)
        g[ne + nc + t, 1] = f * (e1x / cr - e2y / n2)
    for t in range(nc):
        G[cn[t], 0] += g[ne + t, 0]
        G[cn[t], 1] += g[ne + t, 1]
    for t in range(nc):
        G[cp[t], 0] += g[ne + nc + t, 0]
        G[cp[t], 1] += g[ne + nc + t, 1]
    for t in range(nc):
        G[ci[t], 0] += -(g[ne + t, 0] + g[ne + nc + t, 0])
        G[ci[t], 1] += -(g[ne + t, 1] + g[ne + nc + t, 1])
