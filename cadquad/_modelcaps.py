"""Point caps on a size field in model space: the local repair of CAD faces.

A CAD face shares its edges with other faces, so it cannot be refined on its
own the way a polygon is (``_api._mesh_polygon``): a smaller size along one
of its edges changes the boundary of every face on that edge. The repair of
``adapters.ocp.mesh_shape`` therefore refines the *model*: it caps the size
field around points in 3-D (a CAD edge far shorter than the size, the nodes
of quads that stayed invalid, the place where a discretized boundary crosses
itself), re-discretizes the edges the cap reaches, once, for every face, and
re-meshes the faces whose boundaries changed. The cap grows away from each
point at the rate of the thin-feature cap (:mod:`cadquad._features`), so the
field stays graded and a cap reaches about ``2 h`` at most::

    h_eff(x) = min(h(x), min_i (c_i + rate * |x - p_i|))

Edges are evaluated against the caps in 3-D (few points per call). A face
is meshed against :meth:`ModelCaps.on_plane`: the caps that reach it,
projected on its plane and pooled on the levels of
:func:`cadquad._features.point_caps` (one R-tree query per level instead of
a distance to every cap: trouble spots come by the thousand). A cap at
height ``z`` above the plane becomes the in-plane cap ``c + rate * z``,
never below the 3-D one (``d + z >= sqrt(d^2 + z^2)``), equal to it on the
plane. Everything is picklable, so faces meshed in worker processes see the
same field.
"""

from __future__ import annotations

import numbers

import numpy as np

from ._features import ThinFeatureCap, point_caps

__all__ = ["ModelCaps", "PlaneCaps"]

_RATE = 0.5  # growth per unit length, as in cadquad._features
_CHUNK = 1 << 20  # query points x caps evaluated at once
_CELL_WORK = 1 << 16  # above this many point-cap pairs, points are binned first
_SUBCELLS = 4  # the bins are this many times narrower than the largest reach
_SLACK = 1e-6  # relative to the sizes and distances: far above their rounding


class ModelCaps:
    """``base`` (a user size: number or callable on ``(K, 3)`` points) capped at points.

    Parameters
    ----------
    base : float or callable
        The user's size, as :class:`cadquad.SizeFunction` accepts it.
    points : (P, 3) array_like
        Where the caps sit, in model space.
    caps : (P,) array_like
        The size at each point.
    h_max : float
        An upper bound of ``base`` where it matters: a cap farther than
        ``(h_max - c) / rate`` from the queried points is not evaluated.
    """

    def __init__(self, base, points, caps, h_max: float, rate: float = _RATE):
        self.base = base
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.caps = np.asarray(caps, dtype=np.float64).reshape(-1)
        self.h_max = float(h_max)
        self.rate = float(rate)
        self.constant = None
        self.lattice_per_quad = 16  # distance queries per point, as ThinFeatureCap

    def _base(self, xyz):
        if isinstance(self.base, numbers.Real):
            return np.full(len(xyz), float(self.base))
        return np.asarray(self.base(xyz), dtype=np.float64).reshape(-1)

    def near(self, lo, hi) -> ModelCaps:
        """The caps that can reach the box ``[lo, hi]``: a smaller field to ship to a face."""
        keep = self._reaching(np.asarray(lo), np.asarray(hi))
        return ModelCaps(self.base, self.points[keep], self.caps[keep], self.h_max, self.rate)

    def on_plane(self, origin, x_axis, y_axis, lo, hi) -> PlaneCaps | None:
        """The caps reaching the box ``[lo, hi]`` of a planar face, in its plane (or None)."""
        keep = self._reaching(np.asarray(lo), np.asarray(hi))
        if not keep.any():
            return None
        origin, x_axis, y_axis = (np.asarray(a, dtype=np.float64) for a in (origin, x_axis, y_axis))
        d = self.points[keep] - origin
        uv = np.column_stack([d @ x_axis, d @ y_axis])
        c = self.caps[keep] + self.rate * np.abs(d @ np.cross(x_axis, y_axis))
        levels = point_caps(uv, c, self.h_max)
        base = _OnPlane(self.base, origin, x_axis, y_axis)
        return PlaneCaps(ThinFeatureCap(base, levels, self.rate), origin, x_axis, y_axis)

    def _reaching(self, lo, hi):
        d = np.maximum(np.maximum(lo - self.points, self.points - hi), 0.0)
        return self.rate * np.sqrt((d * d).sum(1)) < self.h_max - self.caps

    def __call__(self, xyz):
        xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        h = self._base(xyz)
        if not len(xyz) or not len(self.caps):
            return h
        keep = np.flatnonzero(self._reaching(xyz.min(0), xyz.max(0)))
        if not len(keep):
            return h
        P, C = self.points[keep], self.caps[keep]
        centre = P.mean(0)  # distances by one product (BLAS), about a nearby centre
        P = P - centre
        p2 = (P * P).sum(1)
        if len(xyz) * len(keep) <= _CELL_WORK:
            self._capped(h, xyz, slice(None), P, C, p2, centre)
            return h
        # many points and caps (a face's size lattice, its smoothing): a cap
        # reaches at most (h_max - c) / rate, so bin the points in cells that
        # wide and give each cell only the caps that reach its box; a cap left
        # out is >= h_max there, so the minimum is that over all of them
        reach = (self.h_max - float(C.min())) / self.rate
        # a slack far above the rounding of the distances (their expansion about the
        # centre cancels): a cap left out by the bound below is surely not the minimum
        span = float(np.abs(xyz - centre).max()) + float(np.abs(P).max())
        slack = _SLACK * (self.h_max + self.rate * span)
        for idx in _bins(xyz, idx=np.arange(len(xyz)), width=reach):
            q = xyz[idx]
            near = self._near_box(q.min(0), q.max(0), keep, C, np.arange(len(keep)))
            if len(near) > 1 and len(idx) * len(near) > _CELL_WORK:
                # many pairs still: narrower bins, each with the caps that can win there
                for sub in _bins(xyz, idx=idx, width=reach / _SUBCELLS):
                    q = xyz[sub]
                    few = self._winners(q.min(0), q.max(0), keep, C, near, slack)
                    if len(few):
                        self._capped(h, xyz, sub, P[few], C[few], p2[few], centre)
                continue
            near = self._winners(q.min(0), q.max(0), keep, C, near, slack)
            if len(near):
                self._capped(h, xyz, idx, P[near], C[near], p2[near], centre)
        return h

    def _near_box(self, lo, hi, keep, C, among):
        """The caps of ``among`` that reach the box ``[lo, hi]``, and their distances."""
        pts = self.points[keep[among]]
        d = np.maximum(np.maximum(lo - pts, pts - hi), 0.0)
        return among[self.rate * np.sqrt((d * d).sum(1)) < self.h_max - C[among]]

    def _winners(self, lo, hi, keep, C, among, slack):
        """The caps of ``among`` that reach the box and can be the minimum somewhere in it.

        The cap smallest at its farthest corner of the box bounds the minimum
        over the box: a cap above that bound (plus ``slack``, far above the
        rounding of the distances) even at its nearest point never wins.
        """
        pts = self.points[keep[among]]
        d = np.maximum(np.maximum(lo - pts, pts - hi), 0.0)
        lower = C[among] + self.rate * np.sqrt((d * d).sum(1))
        reach = lower < self.h_max
        among, lower, pts = among[reach], lower[reach], pts[reach]
        if len(among) < 2:
            return among
        far = np.maximum(np.abs(pts - lo), np.abs(pts - hi))
        bound = (C[among] + self.rate * np.sqrt((far * far).sum(1))).min()
        return among[lower <= bound + slack]

    def _capped(self, h, xyz, rows, P, C, p2, centre):
        """``h[rows] = min(h[rows], min_i C_i + rate |x - centre - P_i|)``, in chunks."""
        sub = xyz[rows]
        out = h[rows]
        step = max(1, _CHUNK // len(P))
        for a in range(0, len(sub), step):
            q = sub[a : a + step] - centre
            d2 = (q * q).sum(1)[:, None] + p2[None, :] - 2.0 * (q @ P.T)
            d = np.sqrt(np.maximum(d2, 0.0))
            out[a : a + step] = np.minimum(out[a : a + step], (C + self.rate * d).min(1))
        h[rows] = out


def _bins(xyz, idx, width):
    """``idx`` split by the cubic cells ``width`` wide of their points ``xyz[idx]``."""
    pts = xyz[idx]
    cell = np.floor((pts - pts.min(0)) / max(width, 1e-300)).astype(np.int64)
    dims = cell.max(0) + 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    cuts = np.flatnonzero(np.diff(key[order])) + 1
    return np.split(idx[order], cuts)


class _OnPlane:
    """The user's size at plane points of a face (what ThinFeatureCap caps)."""

    def __init__(self, base, origin, x_axis, y_axis):
        self.base, self.origin, self.x_axis, self.y_axis = base, origin, x_axis, y_axis

    def __call__(self, uv):
        if isinstance(self.base, numbers.Real):
            return np.full(len(uv), float(self.base))
        xyz = self.origin + uv[:, :1] * self.x_axis + uv[:, 1:2] * self.y_axis
        return np.asarray(self.base(xyz), dtype=np.float64).reshape(-1)


class PlaneCaps:
    """Caps pooled in a face's plane; called, like a user size, with model points."""

    def __init__(self, capped: ThinFeatureCap, origin, x_axis, y_axis):
        self.capped, self.origin, self.x_axis, self.y_axis = capped, origin, x_axis, y_axis
        self.constant = None
        self.lattice_per_quad = 16  # distance queries per point, as ThinFeatureCap

    def __call__(self, xyz):
        d = np.asarray(xyz, dtype=np.float64).reshape(-1, 3) - self.origin
        return self.capped(np.column_stack([d @ self.x_axis, d @ self.y_axis]))
