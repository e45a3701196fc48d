"""Flattenings: the plane a curved CAD face is meshed in (issue 14).

A curved face is meshed by the planar pipeline in a *flat* plane ``(x, y)``
made from its surface parameters ``(u, v)``; its interior nodes are then put
back on the surface through ``(u, v)``. Why not mesh ``(u, v)`` itself: on
a cylinder of radius 0.1 the parameters are an angle and a length, so a
square in ``(u, v)`` is a 10:1 sliver on the part. A flattening removes that
distortion, and the pipeline needs nothing new: lengths and angles in the
flat plane are those on the surface, up to the size scale ``scale(x, y)``
(model length per flat length), which the size field absorbs
(:class:`FlatSize`: flat size = model size / scale).

Three layouts, by what the surface allows:

- **Unrolled** (cylinder, cone): developable surfaces are unrolled
  isometrically, ``scale = 1``. A cylinder of radius ``R`` becomes the
  strip ``x = R u, y = v``; a cone becomes a sector of the plane, polar
  radius the distance from the apex along the generatrix and polar angle
  ``|sin a| u``, so its apex (a degenerated edge of the B-rep) is the
  single point at the origin. A sector wider than 1.5 pi (a shallow cone)
  would nearly touch itself across its seam; it is closed to 1.5 pi by the
  conformal power map ``w = c z^m``, which keeps angles and lets the scale
  vary as ``|z|^(1 - m) / (c m)``. A whole cone (all the way round its apex)
  is opened to 1.5 pi the same way: the seam lies on both sides of the apex,
  and one or two quads there would wrap round the axis (a corner of a full
  turn in model space).
- **Conformal** (torus, sphere, surface of revolution): with meridian
  radius ``rho(v)`` and arc length ``s(v)``, ``t(v) = integral ds / rho``
  makes ``(u, t)`` conformal: ``ds^2 = rho^2 (du^2 + dt^2)``. The flat
  strip is ``x = l0 u, y = l0 t`` with ``scale = rho / l0``: angles are
  exact, and sizes follow from the scale. A face that reaches the axis (a
  sphere's pole) has ``t -> -inf`` there; it is laid out in polar form,
  ``r = l0 exp(k (t - t0))``, angle ``k u`` (the conformal exponential
  map), which puts the pole at the origin as one node (no zero-length
  edge), with ``k`` below 1 when the face turns all the way round, so
  that its seam does not close on itself. A face on the axis at both ends (a
  whole sphere) is laid out as a conformal lens with the poles at its two
  corners (:meth:`Conformal._lens`).
- **Arc length** (B-spline, Bezier, extrusion, offset, any other): the
  separable map ``x = X(u), y = Y(v)``, with ``X`` the arc length along
  ``u`` averaged over ``v`` (and ``Y`` likewise). It is isometric where the
  parameter lines are orthogonal and ``|S_u|`` depends on ``u`` only (an
  extrusion perpendicular to its curve, most bends); elsewhere it distorts,
  and :attr:`distortion` reports the worst stretch ratio of a flat square
  on the surface (1 is conformal) so that a caller can say so.

The maps hold plain arrays (tables of the meridian or of the arc lengths),
so they are picklable and need no CAD kernel; the exact surface point of a
node is evaluated by the adapter from :meth:`SurfaceMap.uv`.
"""

from __future__ import annotations

import math

import numpy as np

from ._sizes import SizeFunction

__all__ = [
    "SurfaceMap",
    "Unrolled",
    "Conformal",
    "ArcLength",
    "PolarArcLength",
    "FlatSize",
    "cumulative",
]

# the scale is clamped at this fraction of its largest value: the polar maps
# are singular at their origin (0 / 0), which a size field must never see
_SCALE_FLOOR = 1e-3
# widest sector angle a polar layout keeps (beyond it the power map closes it)
_WIDEST = 1.5 * math.pi
_POWER_SAMPLES = 513  # table of a power-mapped cone's radius
_APEX_GRADING = 4.0  # an opened cone's scale grows at most this much toward its apex


def cumulative(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Trapezoid integral of ``f`` over ``x`` from ``x[0]`` (same length as ``x``)."""
    out = np.zeros(len(x))
    out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(x))
    return out


class SurfaceMap:
    """A face's flattening: ``flat(uv)``, its inverse ``uv(xy)``, ``scale(xy)``.

    ``point(xy)`` is the model-space point of a flat point for size
    evaluation (exact up to table interpolation); ``kind`` names the surface,
    ``layout`` the flattening, ``distortion`` the worst stretch ratio (1 for
    isometric and conformal layouts).
    """

    kind: str = ""
    layout: str = ""
    isometric: bool = False
    distortion: float = 1.0

    def flat(self, uv: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def uv(self, xy: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def scale(self, xy: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def point(self, xy: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def orientation(self) -> int:
        """+1 if the flat plane keeps the orientation of ``(u, v)``, else -1."""
        uv = self._probe
        du, dv = self._step
        p = self.flat(np.array([uv, uv + [du, 0.0], uv + [0.0, dv]]))
        a, b = p[1] - p[0], p[2] - p[0]
        return 1 if a[0] * b[1] - a[1] * b[0] > 0 else -1


def _rows(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).reshape(-1, 2)


class _Revolution(SurfaceMap):
    """Shared by the unrolled and conformal layouts: a surface of revolution.

    ``point(u, v) = origin + rho(v) (cos u x_axis + sin u y_axis) + z(v) z_axis``
    with the meridian ``rho(v), z(v)`` tabulated at increasing ``v``.
    """

    def __init__(self, kind, frame, v, rho, z, u_range):
        self.kind = kind
        self.origin, self.x_axis, self.y_axis, self.z_axis = (
            np.asarray(a, dtype=np.float64) for a in frame
        )
        self.v, self.rho, self.z = (np.asarray(a, dtype=np.float64) for a in (v, rho, z))
        self.u_mid = 0.5 * (u_range[0] + u_range[1])
        self.u_span = float(u_range[1] - u_range[0])
        self._probe = np.array([self.u_mid, 0.5 * (self.v[0] + self.v[-1])])
        self._step = (1e-4 * max(self.u_span, 1e-9), 1e-4 * max(self.v[-1] - self.v[0], 1e-9))

    def _model(self, u, v):
        rho = np.interp(v, self.v, self.rho)
        z = np.interp(v, self.v, self.z)
        c, s = np.cos(u), np.sin(u)
        return (
            self.origin
            + (rho * c)[:, None] * self.x_axis
            + (rho * s)[:, None] * self.y_axis
            + z[:, None] * self.z_axis
        )

    def point(self, xy):
        uv = self.uv(xy)
        return self._model(uv[:, 0], uv[:, 1])


class _Polar:
    """A polar layout: radius ``r(v)`` tabulated (monotone), angle ``k (u - u_mid)``."""

    def _polar_flat(self, uv):
        uv = _rows(uv)
        r = np.interp(uv[:, 1], self.v, self.r)
        a = self.k * (uv[:, 0] - self.u_mid)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])

    def _polar_uv(self, xy):
        xy = _rows(xy)
        r = np.hypot(xy[:, 0], xy[:, 1])
        a = np.arctan2(xy[:, 1], xy[:, 0])
        # r(v) is monotone; np.interp needs it increasing
        if self.r[-1] >= self.r[0]:
            v = np.interp(r, self.r, self.v)
        else:
            v = np.interp(r, self.r[::-1], self.v[::-1])
        return np.column_stack([self.u_mid + a / self.k, v])

    def _scale_at_v(self, v):
        return np.maximum(np.interp(v, self.v, self.sc), _SCALE_FLOOR * self.sc.max())


class Unrolled(_Revolution, _Polar):
    """Isometric unrolling of a cylinder (a strip) or a cone (a sector)."""

    isometric = True

    def __init__(self, kind, frame, v, rho, z, u_range):
        super().__init__(kind, frame, v, rho, z, u_range)
        ds = np.hypot(np.diff(self.rho), np.diff(self.z))
        self.s = np.concatenate([[0.0], np.cumsum(ds)])  # generatrix length
        slope = (self.rho[-1] - self.rho[0]) / max(self.s[-1], 1e-300)  # sin of the half-angle
        if abs(slope) < 1e-9:  # a cylinder: the strip (R u, s)
            self.layout = "strip"
            self.radius = float(np.mean(self.rho))
            return
        self.layout = "sector"
        sin_a = abs(slope)
        width = sin_a * self.u_span
        # a face turning all the way round its apex has the seam on both sides of the
        # apex: its quads there need corners of less than half a turn around the axis
        # in model space, so the sector is opened to 1.5 pi (three quads at the apex)
        around = self.u_span > 2 * math.pi * (1 - 1e-9)
        at_apex = float(self.rho.min()) <= 1e-7 * float(self.rho.max())
        m = min(1.0, _WIDEST / width) if width > 0 else 1.0
        if around and at_apex:
            m = _WIDEST / width
        if m != 1.0 and len(self.v) < _POWER_SAMPLES:
            # the power map's radius is not linear in v: tabulate it densely
            v_new = np.linspace(self.v[0], self.v[-1], _POWER_SAMPLES)
            self.rho, self.z, self.s = (
                np.interp(v_new, self.v, a) for a in (self.rho, self.z, self.s)
            )
            self.v = v_new
        # distance from the apex along the generatrix
        apex = self.rho / sin_a
        if m != 1.0:  # conformal power map: angles kept, the scale varies with the radius
            self.isometric = False
            self.layout = "sector (power map)"
        # w = c z^m, c keeping the farthest radius: |dw| = c m |z|^(m - 1) |dz|
        c = float(apex.max()) ** (1.0 - m)
        self.k = m * sin_a
        self.r = c * apex**m
        self.sc = np.ones_like(apex)
        if m != 1.0:
            with np.errstate(divide="ignore", invalid="ignore"):
                sc = apex ** (1.0 - m) / (c * m)
            # at the apex itself 0 or infinity: held at its value one table step away
            tip = apex <= 1e-7 * apex.max()
            if tip.any():
                sc[tip] = sc[1] if tip[0] else sc[-2]
            if m > 1.0:
                # opened, the flat plane shrinks toward the apex as |z|^(m - 1): sizes
                # that followed it all the way would grade the apex's fan down to nothing
                # (a fan of quads there is as good at any size), so the scale is held
                # at _APEX_GRADING times its value at the far end
                sc = np.minimum(sc, _APEX_GRADING * sc[np.argmax(apex)])
            self.sc = sc

    def flat(self, uv):
        uv = _rows(uv)
        if self.layout == "strip":
            return np.column_stack(
                [self.radius * (uv[:, 0] - self.u_mid), np.interp(uv[:, 1], self.v, self.s)]
            )
        return self._polar_flat(uv)

    def uv(self, xy):
        xy = _rows(xy)
        if self.layout == "strip":
            return np.column_stack(
                [self.u_mid + xy[:, 0] / self.radius, np.interp(xy[:, 1], self.s, self.v)]
            )
        return self._polar_uv(xy)

    def scale(self, xy):
        xy = _rows(xy)
        if self.isometric:
            return np.ones(len(xy))
        return self._scale_at_v(self.uv(xy)[:, 1])


class Conformal(_Revolution, _Polar):
    """Conformal flattening of a surface of revolution (torus, sphere, revolved curve)."""

    def __init__(self, kind, frame, v, rho, z, u_range, pole_tol: float = 1e-7):
        super().__init__(kind, frame, v, rho, z, u_range)
        rho = self.rho
        ds = np.hypot(np.diff(rho), np.diff(self.z))
        top = float(rho.max())
        at_pole = rho <= pole_tol * top
        self.poles = int(at_pole[0]) + int(at_pole[-1])
        self.l0 = float(np.mean(rho))
        mid = 0.5 * (rho[1:] + rho[:-1])
        dt = ds / np.maximum(mid, 1e-300)
        self.t = np.concatenate([[0.0], np.cumsum(dt)])
        if not self.poles:
            self.layout = "strip"
            return
        if self.poles == 2:
            self._lens()
            return
        self.layout = "polar"
        width = max(self.u_span, 1e-9)
        self.k = min(1.0, _WIDEST / width)
        # s runs from the pole: r = l0 exp(k (s - s_far)) is 0 at the pole itself
        s = self.t - self.t[-1] if at_pole[0] else self.t[0] - self.t
        r = self.l0 * np.exp(self.k * s)
        r[0 if at_pole[0] else -1] = 0.0
        self.r = r
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = rho / (self.k * r)
        pole = 0 if at_pole[0] else -1
        nxt = 1 if at_pole[0] else -2
        sc[pole] = sc[nxt]
        self.sc = sc

    def _lens(self):
        """Both ends on the axis (a whole sphere): the conformal lens layout.

        ``zeta = c (t + i u')`` (``c = pi / u_span``) fills the strip
        ``|Im zeta| < pi / 2``; ``s = exp(m zeta)`` opens it to the sector
        ``|arg s| < m pi / 2`` and ``z = (s - 1) / (s + 1)`` closes that to a
        lens with its corners, the two poles, at ``z = -1, +1`` and interior
        angle ``m pi`` there (the surface has ``u_span``; ``m`` is at most 1.5
        so that the seam's two sides stay apart). Tabulated as
        ``p(v) = tanh(m c t / 2)``, which is -1 and +1 exactly at the poles:
        ``z = ((1 + p) e^(i phi) - (1 - p)) / ((1 + p) e^(i phi) + (1 - p))``
        with ``phi = m c u'``. The scale is ``2 rho / (c l0 m |1 - z^2|)``.
        """
        self.layout = "lens"
        self.c = math.pi / max(self.u_span, 1e-9)
        self.m = min(self.u_span, _WIDEST) / math.pi
        t = self.t - self.t[int(np.argmax(self.rho))]
        p = np.tanh(0.5 * self.m * self.c * t)
        p[0], p[-1] = -1.0, 1.0
        self.p = p
        # the scale is 0 / 0 at the poles: below its value one table step away
        # (along u' = 0, where z = p) it is held, as the polar layout holds it
        inner = slice(1, -1)
        along = 2 * self.rho[inner] / (self.c * self.l0 * self.m * (1 - p[inner] ** 2))
        self.lens_floor = float(along.min())

    def _lens_z(self, uv):
        p = np.interp(uv[:, 1], self.v, self.p)
        e = np.exp(1j * self.m * self.c * (uv[:, 0] - self.u_mid))
        return ((1 + p) * e - (1 - p)) / ((1 + p) * e + (1 - p))

    def _lens_uv(self, xy):
        z = (xy[:, 0] + 1j * xy[:, 1]) / self.l0
        a, b = np.abs(1 + z), np.abs(1 - z)
        p = (a - b) / np.maximum(a + b, 1e-300)
        phi = np.angle(1 + z) - np.angle(1 - z)
        phi = (phi + math.pi) % (2 * math.pi) - math.pi
        return np.column_stack([self.u_mid + phi / (self.m * self.c), np.interp(p, self.p, self.v)])

    def flat(self, uv):
        uv = _rows(uv)
        if self.layout == "strip":
            return self.l0 * np.column_stack(
                [uv[:, 0] - self.u_mid, np.interp(uv[:, 1], self.v, self.t)]
            )
        if self.layout == "lens":
            z = self.l0 * self._lens_z(uv)
            return np.column_stack([z.real, z.imag])
        return self._polar_flat(uv)

    def uv(self, xy):
        xy = _rows(xy)
        if self.layout == "strip":
            return np.column_stack(
                [self.u_mid + xy[:, 0] / self.l0, np.interp(xy[:, 1] / self.l0, self.t, self.v)]
            )
        if self.layout == "lens":
            return self._lens_uv(xy)
        return self._polar_uv(xy)

    def scale(self, xy):
        xy = _rows(xy)
        uv = self.uv(xy)
        floor = _SCALE_FLOOR * self.rho.max() / self.l0
        if self.layout == "strip":
            rho = np.interp(uv[:, 1], self.v, self.rho)
            return np.maximum(rho / self.l0, floor)
        if self.layout == "lens":
            z = (xy[:, 0] + 1j * xy[:, 1]) / self.l0
            rho = np.interp(uv[:, 1], self.v, self.rho)
            with np.errstate(divide="ignore", invalid="ignore"):
                sc = 2 * rho / (self.c * self.l0 * self.m * np.abs(1 - z * z))
            floor = max(floor, self.lens_floor)
            return np.maximum(np.nan_to_num(sc, nan=floor, posinf=floor), floor)
        return self._scale_at_v(uv[:, 1])


class ArcLength(SurfaceMap):
    """Separable arc-length flattening ``x = X(u), y = Y(v)`` of any parametric surface.

    Built from a grid of surface points and first derivatives (``points``,
    ``du``, ``dv``: ``(nu, nv, 3)`` at ``u[i], v[j]``). ``X`` integrates the
    mean of ``|S_u|`` over ``v``; the scale is the square root of the area
    ratio, ``sqrt(|S_u x S_v| / (X' Y'))``, bilinear on the grid.
    """

    layout = "arc length"

    def __init__(self, kind, u, v, points, du, dv):
        self.kind = kind
        self.u, self.v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        self.points = np.asarray(points, dtype=np.float64)
        su = np.linalg.norm(du, axis=2)
        sv = np.linalg.norm(dv, axis=2)
        xp = np.maximum(su.mean(1), 1e-300)  # X'(u)
        yp = np.maximum(sv.mean(0), 1e-300)  # Y'(v)
        self.X = cumulative(self.u, xp)
        self.Y = cumulative(self.v, yp)
        area = np.linalg.norm(np.cross(du, dv), axis=2)
        sc = np.sqrt(area / (xp[:, None] * yp[None, :]))
        self.sc = np.maximum(sc, _SCALE_FLOOR * max(float(sc.max()), 1e-300))
        # the metric in flat coordinates: its eigenvalue ratio is a flat square's stretch
        a = su**2 / xp[:, None] ** 2
        c = sv**2 / yp[None, :] ** 2
        b = np.einsum("ijk,ijk->ij", du, dv) / (xp[:, None] * yp[None, :])
        tr, det = a + c, np.maximum(a * c - b * b, 0.0)
        disc = np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))
        lo, hi = 0.5 * tr - disc, 0.5 * tr + disc
        ok = lo > 1e-12 * hi
        self.distortion = float(np.sqrt(hi[ok] / lo[ok]).max()) if ok.any() else float("inf")
        self.isometric = self.distortion < 1 + 1e-6 and np.allclose(self.sc, 1.0, rtol=1e-6)
        self._probe = np.array([0.5 * (self.u[0] + self.u[-1]), 0.5 * (self.v[0] + self.v[-1])])
        self._step = (1e-4 * (self.u[-1] - self.u[0]), 1e-4 * (self.v[-1] - self.v[0]))

    def flat(self, uv):
        uv = _rows(uv)
        return np.column_stack(
            [np.interp(uv[:, 0], self.u, self.X), np.interp(uv[:, 1], self.v, self.Y)]
        )

    def uv(self, xy):
        xy = _rows(xy)
        return np.column_stack(
            [np.interp(xy[:, 0], self.X, self.u), np.interp(xy[:, 1], self.Y, self.v)]
        )

    def _bilinear(self, table, uv):
        fu = np.interp(uv[:, 0], self.u, np.arange(len(self.u)))
        fv = np.interp(uv[:, 1], self.v, np.arange(len(self.v)))
        i = np.minimum(fu.astype(np.int64), len(self.u) - 2)
        j = np.minimum(fv.astype(np.int64), len(self.v) - 2)
        a, b = fu - i, fv - j
        if table.ndim == 3:
            a, b = a[:, None], b[:, None]
        return (
            (1 - a) * (1 - b) * table[i, j]
            + a * (1 - b) * table[i + 1, j]
            + (1 - a) * b * table[i, j + 1]
            + a * b * table[i + 1, j + 1]
        )

    def scale(self, xy):
        if self.isometric:
            return np.ones(len(_rows(xy)))
        return self._bilinear(self.sc, self.uv(xy))

    def point(self, xy):
        return self._bilinear(self.points, self.uv(xy))


class PolarArcLength(ArcLength):
    """Arc-length flattening around a pole of a parametric surface (a B-spline corner).

    One side of the parameter box is a degenerated edge: ``S`` is one point
    along it (``pole`` names the side: ``"u0"``, ``"u1"``, ``"v0"``, ``"v1"``).
    With ``b`` the parameter across that side (0 at the pole) and ``a`` the one
    along it, the layout is polar: radius ``R(b)``, the arc length from the
    pole (mean over ``a``), and angle ``Phi(a)``, the surface's own angle at the
    pole between the directions leaving it (summed on the grid row next to
    it), closed to 1.5 pi like the other polar layouts. The pole is the
    origin, one node; the scale is the square root of the area ratio.
    """

    layout = "polar arc length"

    def __init__(self, kind, u, v, points, du, dv, pole: str):
        self.kind, self.pole = kind, pole
        self.u, self.v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        self.points = np.asarray(points, dtype=np.float64)
        # (a, b) grids with the pole at b index 0
        swap = pole[0] == "u"
        P, Da, Db = (points, du, dv) if not swap else (points, dv, du)
        if swap:
            P, Da, Db = (np.swapaxes(x, 0, 1) for x in (P, Da, Db))
        self.a = self.u if not swap else self.v
        self.b = self.v if not swap else self.u
        rev = pole[1] == "1"
        if rev:
            P, Da, Db = P[:, ::-1], Da[:, ::-1], Db[:, ::-1]
        self.swap, self.rev = swap, rev
        b_tab = self.b if not rev else self.b[::-1]
        sb = np.linalg.norm(Db, axis=2).mean(0)
        self.R = cumulative(np.abs(b_tab - b_tab[0]), sb)
        apex = P[:, 0].mean(0)
        ring = P[:, 1] - apex
        ring /= np.maximum(np.linalg.norm(ring, axis=1, keepdims=True), 1e-300)
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", ring[1:], ring[:-1]), -1.0, 1.0))
        phi = np.concatenate([[0.0], np.cumsum(turn)])
        total = float(phi[-1])
        if total <= 0:
            raise ValueError("the directions leaving the pole do not turn")
        self.k = min(1.0, _WIDEST / total)
        self.phi = self.k * (phi - 0.5 * total)  # centred on 0
        self._b_tab = b_tab
        # scale and distortion on the grid, in the (a, b) order of P
        rr = self.R[None, :]
        dphi = np.gradient(self.phi, self.a) if len(self.a) > 1 else np.ones(1)
        dR = np.gradient(self.R, np.abs(b_tab - b_tab[0]))
        area = np.linalg.norm(np.cross(Da, Db), axis=2)
        flat_area = np.abs(rr * dR[None, :] * dphi[:, None])
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = np.sqrt(area / flat_area)
        sc[:, 0] = sc[:, 1]
        sc = np.nan_to_num(sc, nan=1.0, posinf=1.0)
        self._sc_ab = np.maximum(sc, _SCALE_FLOOR * max(float(sc.max()), 1e-300))
        sa = np.linalg.norm(Da, axis=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            A = (sa / np.abs(rr * dphi[:, None])) ** 2
            C = (np.linalg.norm(Db, axis=2) / np.abs(dR[None, :])) ** 2
            B = np.einsum("ijk,ijk->ij", Da, Db) / np.abs(rr * dphi[:, None] * dR[None, :])
        A, B, C = (x[:, 1:] for x in (A, B, C))
        tr, det = A + C, np.maximum(A * C - B * B, 0.0)
        disc = np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))
        lo, hi = 0.5 * tr - disc, 0.5 * tr + disc
        ok = np.isfinite(hi) & (lo > 1e-12 * hi)
        self.distortion = float(np.sqrt(hi[ok] / lo[ok]).max()) if ok.any() else float("inf")
        self.isometric = False
        self._probe = np.array([0.5 * (self.u[0] + self.u[-1]), 0.5 * (self.v[0] + self.v[-1])])
        self._step = (1e-4 * (self.u[-1] - self.u[0]), 1e-4 * (self.v[-1] - self.v[0]))

    def _ab(self, uv):
        return (uv[:, 0], uv[:, 1]) if not self.swap else (uv[:, 1], uv[:, 0])

    def flat(self, uv):
        a, b = self._ab(_rows(uv))
        r = np.interp(np.abs(b - self._b_tab[0]), np.abs(self._b_tab - self._b_tab[0]), self.R)
        ang = np.interp(a, self.a, self.phi)
        return np.column_stack([r * np.cos(ang), r * np.sin(ang)])

    def uv(self, xy):
        xy = _rows(xy)
        r = np.hypot(xy[:, 0], xy[:, 1])
        ang = np.arctan2(xy[:, 1], xy[:, 0])
        a = np.interp(ang, self.phi, self.a)
        db = np.interp(r, self.R, np.abs(self._b_tab - self._b_tab[0]))
        b = self._b_tab[0] + np.sign(self._b_tab[-1] - self._b_tab[0]) * db
        return np.column_stack([a, b]) if not self.swap else np.column_stack([b, a])

    def scale(self, xy):
        uv = self.uv(xy)
        # the (u, v) grid order of the scale table
        sc = self._sc_ab[:, ::-1] if self.rev else self._sc_ab
        sc = sc if not self.swap else sc.T
        return self._bilinear(sc, uv)


class FlatSize:
    """The size field of a flat plane: the model-space size over the flattening's scale.

    Called with the flat points lifted to ``(K, 3)`` (``z = 0``), as a
    :class:`~cadquad._sizes.SizeFunction` calls any size; picklable when the
    user's size is.
    """

    def __init__(self, size, smap: SurfaceMap):
        self.size, self.smap = size, smap
        self._model = SizeFunction(size, to_model=smap.point)

    def __call__(self, xyz):
        xy = np.asarray(xyz, dtype=np.float64)[:, :2]
        return self._model(xy) / self.smap.scale(xy)

    def __getstate__(self):
        return {"size": self.size, "smap": self.smap}

    def __setstate__(self, state):
        self.__init__(state["size"], state["smap"])


def flat_size(size, smap: SurfaceMap | None):
    """The size spec to mesh a face's flat plane with (the user's where it is unchanged)."""
    if smap is None:
        return size
    if smap.isometric and isinstance(size, (int, float)) and not isinstance(size, bool):
        return size
    return FlatSize(size, smap)
