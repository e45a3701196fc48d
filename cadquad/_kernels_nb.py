"""numba transcriptions of the splitter's hot loops (see ``_kernels``)."""

from __future__ import annotations

import numba as nb
import numpy as np

from ._smooth import _PROBE_RETRIES as PROBE_RETRIES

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
def best_split(X, H, fixed, deg, ids, min_ang, guard, relax, w):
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
def _quad_energy_at(P, quads, q, node, x, y, h2, w, delta):
    """Energy of quad q with ``node`` moved to (x, y); reference ``_smooth._quad_energy``."""
    qx = np.empty(4)
    qy = np.empty(4)
    for c in range(4):
        v = quads[q, c]
        if v == node:
            qx[c] = x
            qy[c] = y
        else:
            qx[c] = P[v, 0]
            qy[c] = P[v, 1]
    e = 0.0
    for c in range(4):
        cn = (c + 1) % 4
        cp = (c + 3) % 4
        e1x = qx[cn] - qx[c]
        e1y = qy[cn] - qy[c]
        e2x = qx[cp] - qx[c]
        e2y = qy[cp] - qy[c]
        det = e1x * e2y - e1y * e2x
        fro = (e1x * e1x + e1y * e1y) + (e2x * e2x + e2y * e2y)
        s = det / h2
        f = fro / h2
        if delta > 0:
            sd = 0.5 * (s + np.sqrt(s * s + 4.0 * delta * delta))
            ec = f / (2.0 * sd) + w * (0.5 * (s + 1.0 / sd) - 1.0)
        else:
            if s <= 0:
                return np.inf
            ec = f / (2.0 * s) + w * (0.5 * (s + 1.0 / s) - 1.0)
        e += ec
    return e


@nb.njit(cache=True)
def _node_energy(P, quads, hq2, ptr, inc, node, x, y, w, delta):
    e = 0.0
    for t in range(ptr[node], ptr[node + 1]):
        q = inc[t]
        e += _quad_energy_at(P, quads, q, node, x, y, hq2[q], w, delta)
    return e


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
        st = 1e-3 * h[v]
        f0 = _node_energy(P, quads, hq2, ptr, inc, v, x0, y0, w, delta)
        for attempt in range(PROBE_RETRIES + 1):
            if attempt > 0:
                st = st / 16.0
            fxp = _node_energy(P, quads, hq2, ptr, inc, v, x0 + st, y0, w, delta)
            fxm = _node_energy(P, quads, hq2, ptr, inc, v, x0 - st, y0, w, delta)
            fyp = _node_energy(P, quads, hq2, ptr, inc, v, x0, y0 + st, w, delta)
            fym = _node_energy(P, quads, hq2, ptr, inc, v, x0, y0 - st, w, delta)
            fxy = _node_energy(P, quads, hq2, ptr, inc, v, x0 + st, y0 + st, w, delta)
            finite = np.isfinite(fxp) and np.isfinite(fxm) and np.isfinite(fyp)
            finite = finite and np.isfinite(fym) and np.isfinite(fxy)
            if finite or not np.isfinite(f0):
                break
        gx = (fxp - fxm) / (2 * st)
        gy = (fyp - fym) / (2 * st)
        hxx = (fxp - 2 * f0 + fxm) / st**2
        hyy = (fyp - 2 * f0 + fym) / st**2
        hxy = (fxy - fxp - fyp + f0) / st**2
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
        if not (np.isfinite(dx) and np.isfinite(dy)):
            dx = 0.0
            dy = 0.0
        alpha = 1.0
        bx = x0
        by = y0
        for _ in range(8):
            tx = x0 + alpha * dx
            ty = y0 + alpha * dy
            ft = _node_energy(P, quads, hq2, ptr, inc, v, tx, ty, w, delta)
            if np.isfinite(ft) and ft < f0:
                bx = tx
                by = ty
                break
            alpha = 0.5 * alpha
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
