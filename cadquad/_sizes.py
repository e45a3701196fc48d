"""Element size fields: how the requested size ``h(x)`` is given and evaluated.

The paper (§2.2) allows two ways to prescribe the size: (i) at the boundary,
interpolated inside, and (ii) at the nodes of a background mesh of triangles,
interpolated linearly inside the containing triangle. cadquad accepts both,
plus a constant and any callable. Internally everything becomes a
:class:`SizeFunction`: a vectorised callable ``(K, 2|3) -> (K,)`` that checks
its output once (positive and finite) and names the first bad point.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Union

import numpy as np
import shapely

from ._errors import SizeError
from ._shepard import EXACT_MAX, ShepardLevels

__all__ = ["BoundarySizes", "BackgroundMesh", "SizeFunction", "as_size_function", "SizeLike"]


class BoundarySizes:
    """Sizes prescribed at boundary vertices, interpolated everywhere else.

    The paper's option (i). Inside the domain and along the boundary the size
    is the inverse-distance-squared (Shepard) interpolant of the prescribed
    values: it reproduces the given value at each prescribed point, varies
    smoothly between them and never leaves the range of the given values, so
    it is positive wherever they are.

    With more than 256 points the sums are done by multilevel summation
    (``cadquad._shepard``; its lattices are built on the first call): a
    query then costs about 0.1 µs whatever the number of points, and the
    value is within 0.3 % of the exact sum (measured at most 0.13 % for
    sizes spanning a factor of 10; a constant field stays exact), still
    continuous, in range and exact at the prescribed points. Queries
    outside the points' box widened by 10 % get the exact sum.

    Parameters
    ----------
    points : (K, 2) or (K, 3) array_like
        Where the sizes are prescribed (usually the polygon's vertices).
    sizes : (K,) array_like
        The sizes there.

    Examples
    --------
    >>> import cadquad
    >>> bs = cadquad.BoundarySizes([[0, 0], [1, 0]], [0.1, 0.3])
    >>> float(bs(np.array([[0.0, 0.0]]))[0])
    0.1
    """

    def __init__(self, points, sizes):
        pts = np.asarray(points, dtype=np.float64)
        vals = np.asarray(sizes, dtype=np.float64).ravel()
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise SizeError(f"BoundarySizes points must be (K, 2) or (K, 3), got {pts.shape}")
        if len(pts) != len(vals):
            raise SizeError(f"len(points) = {len(pts)}, but len(sizes) = {len(vals)}")
        if not len(vals):
            raise SizeError("BoundarySizes needs at least one point with its size")
        _check_sizes(vals, pts, "BoundarySizes")
        self.points = pts[:, :2].copy()
        self.sizes = vals.copy()
        self._levels: ShepardLevels | None = None

    def __call__(self, points: np.ndarray) -> np.ndarray:
        q = np.asarray(points, dtype=np.float64)[:, :2]
        qx, qy = np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1])
        kernels = _loaded_kernels()
        levels = self._multilevel(kernels)
        if levels is None:
            return self._exact(qx, qy, kernels)
        inside = levels.inside(qx, qy)
        if inside.all():
            return levels(qx, qy, kernels)
        out = np.empty(len(q))
        out[inside] = levels(qx[inside], qy[inside], kernels)
        out[~inside] = self._exact(qx[~inside], qy[~inside], kernels)
        return out

    def _multilevel(self, kernels):
        """The multilevel sums (``_shepard``), built on first use; ``None``: sum exactly.

        Few points (at most ``EXACT_MAX``) are summed directly, as are points
        that all coincide (no box to put lattices on).
        """
        if self._levels is None and len(self.sizes) > EXACT_MAX:
            lo, hi = self.points.min(0), self.points.max(0)
            if (hi - lo).max() > 1e-9 * (1.0 + float(np.abs(self.points).max())):
                self._levels = ShepardLevels(self.points, self.sizes, kernels)
        return self._levels

    def _exact(self, qx: np.ndarray, qy: np.ndarray, kernels) -> np.ndarray:
        """Shepard's sum over every prescribed point."""
        px, py = self.points[:, 0].copy(), self.points[:, 1].copy()
        if kernels is not None:
            return kernels.shepard(qx, qy, px, py, self.sizes)
        # blocks of about half a million point pairs, one coordinate at a time (an
        # axis of length 2 is the slowest thing numpy sums over); the sums over the
        # prescribed points are sequential (cumsum), in the kernel's order, so both
        # give the same sizes, bit for bit
        out = np.empty(len(qx))
        step = max(1, (1 << 19) // max(len(px), 1))
        for a in range(0, len(qx), step):
            bx, by = qx[a : a + step, None], qy[a : a + step, None]
            dx = bx - px
            d2 = dx * dx
            dy = np.subtract(by, py, out=dx)
            d2 += dy * dy
            exact = d2 < 1e-24
            w = np.divide(1.0, np.maximum(d2, 1e-24), out=dx)
            den = np.cumsum(w, axis=1)[:, -1]
            num = np.cumsum(np.multiply(w, self.sizes, out=w), axis=1)[:, -1]
            val = num / den
            hit = exact.sum(1)
            on = np.flatnonzero(hit)
            if len(on):  # at a prescribed point: its value (the mean of coincident ones)
                val[on] = np.cumsum(np.where(exact[on], self.sizes, 0.0), axis=1)[:, -1] / hit[on]
            out[a : a + len(bx)] = val
        return out


class BackgroundMesh:
    """Sizes at the nodes of a background triangulation (the paper's option (ii)).

    Inside a triangle the size is the linear interpolant of its three nodal
    values (§2.2); outside every triangle it is the value at the nearest
    background node, so the background mesh need not describe the geometry
    accurately.

    Parameters
    ----------
    points : (P, 2) or (P, 3) array_like
        Background nodes (only x and y are used).
    triangles : (T, 3) array_like of int
        Node indices of each triangle.
    sizes : (P,) array_like
        Size at each node.
    """

    def __init__(self, points, triangles, sizes):
        pts = np.asarray(points, dtype=np.float64)
        tri = np.asarray(triangles)
        vals = np.asarray(sizes, dtype=np.float64).ravel()
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise SizeError(f"BackgroundMesh points must be (P, 2) or (P, 3), got {pts.shape}")
        if tri.ndim != 2 or tri.shape[1] != 3 or not np.issubdtype(tri.dtype, np.integer):
            raise SizeError(f"BackgroundMesh triangles must be (T, 3) integers, got {tri.shape}")
        if len(vals) != len(pts):
            raise SizeError(f"len(points) = {len(pts)}, but len(sizes) = {len(vals)}")
        if tri.size and (tri.min() < 0 or tri.max() >= len(pts)):
            raise SizeError(
                f"BackgroundMesh triangles index nodes 0..{len(pts) - 1}, "
                f"got {tri.min()}..{tri.max()}"
            )
        _check_sizes(vals, pts, "BackgroundMesh")
        self.points = pts[:, :2].copy()
        self.triangles = tri.astype(np.int64)
        self.sizes = vals.copy()
        self._buckets = _TriangleBuckets(self.points, self.triangles)
        self._tri_sizes = np.ascontiguousarray(self.sizes[self.triangles])
        self._node_tree = shapely.STRtree(shapely.points(self.points))

    @classmethod
    def from_mesh(cls, mesh, sizes_at_nodes) -> BackgroundMesh:
        """The paper's adaptive construction (§6, fifth example).

        Each quad of ``mesh`` is split into two triangles by joining two
        opposite nodes (0-2), and ``sizes_at_nodes`` become the nodal sizes.
        """
        quads = np.asarray(mesh.quads)
        tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
        return cls(np.asarray(mesh.points)[:, :2], tris, sizes_at_nodes)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        q = np.asarray(points, dtype=np.float64)[:, :2]
        kernels = _loaded_kernels()
        if kernels is not None:
            b = self._buckets
            out = kernels.locate_linear(
                np.ascontiguousarray(q[:, 0]),
                np.ascontiguousarray(q[:, 1]),
                float(b.lo[0]),
                float(b.lo[1]),
                b.cell,
                int(b.shape[0]),
                int(b.shape[1]),
                b.start,
                b.members,
                b.p0,
                b.d1,
                b.d2,
                b.det,
                self._tri_sizes,
                b.EPS,
            )
        else:
            out = np.full(len(q), np.nan)
            qi, ti, l1, l2 = self._buckets.locate(q)
            v = self._tri_sizes[ti]
            # the last hit wins (as the kernel); on shared sides all hits agree
            out[qi] = v[:, 0] * (1 - l1 - l2) + v[:, 1] * l1 + v[:, 2] * l2
        miss = np.isnan(out)
        if miss.any():
            nearest = self._node_tree.query_nearest(shapely.points(q[miss]), return_distance=False)
            # query_nearest returns (2, k): [input index, tree index]; keep one per input
            qidx, nidx = nearest
            first = np.unique(qidx, return_index=True)[1]
            out[np.flatnonzero(miss)[qidx[first]]] = self.sizes[nidx[first]]
        return out


class _TriangleBuckets:
    """Point location in a triangulation by a uniform grid of buckets (beyond the paper).

    Each triangle is listed in every bucket its bounding box overlaps (about
    one triangle per bucket on average); a point is tested against the
    triangles of its bucket only, all points at once. It replaces an R-tree
    of shapely triangles (a GEOS predicate per candidate), which cost more
    than the mesh itself on a face of 25,000 quads. A point counts as inside
    a triangle when its barycentric coordinates are at least ``-EPS`` (a
    point on a shared side is inside both); those coordinates are clipped
    to the triangle as before, so a point within rounding of the mesh's
    outer boundary gets the clipped linear value instead of its nearest
    node's (the two differ by rounding).
    """

    EPS = 1e-12

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        self.p0 = points[triangles[:, 0]]
        self.d1 = points[triangles[:, 1]] - self.p0
        self.d2 = points[triangles[:, 2]] - self.p0
        det = self.d1[:, 0] * self.d2[:, 1] - self.d1[:, 1] * self.d2[:, 0]
        self.det = np.where(det == 0, 1e-300, det)
        tp = points[triangles]
        lo, hi = tp.min(1), tp.max(1)
        self.lo = lo.min(0) if len(lo) else np.zeros(2)
        span = np.maximum((hi.max(0) if len(hi) else np.ones(2)) - self.lo, 1e-300)
        n = max(len(triangles), 1)
        self.cell = float(np.sqrt(span[0] * span[1] / n)) or float(span.max() / np.sqrt(n))
        self.shape = np.minimum(np.ceil(span / self.cell).astype(np.int64) + 1, 1 << 15)
        i0 = self._index(lo)
        i1 = self._index(hi)
        nx, ny = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        count = nx * ny
        tri = np.repeat(np.arange(len(triangles)), count)
        k = np.arange(len(tri)) - np.repeat(np.cumsum(count) - count, count)
        ix = np.repeat(i0[:, 0], count) + k // np.repeat(ny, count)
        iy = np.repeat(i0[:, 1], count) + k % np.repeat(ny, count)
        bucket = ix * self.shape[1] + iy
        order = np.argsort(bucket, kind="stable")
        self.members = tri[order]
        self.start = np.searchsorted(bucket[order], np.arange(self.shape[0] * self.shape[1] + 1))

    def _index(self, xy: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((xy - self.lo) / self.cell), 0, self.shape - 1).astype(np.int64)

    def locate(self, q: np.ndarray):
        """``(point, triangle, l1, l2)`` of every point-in-triangle hit (clipped barycentrics)."""
        ij = self._index(q)
        b = ij[:, 0] * self.shape[1] + ij[:, 1]
        a, count = self.start[b], self.start[b + 1] - self.start[b]
        qi = np.repeat(np.arange(len(q)), count)
        ti = self.members[
            np.repeat(a, count) + np.arange(len(qi)) - np.repeat(np.cumsum(count) - count, count)
        ]
        d1, d2, det = self.d1[ti], self.d2[ti], self.det[ti]
        r = q[qi] - self.p0[ti]
        l1 = (r[:, 0] * d2[:, 1] - r[:, 1] * d2[:, 0]) / det
        l2 = (d1[:, 0] * r[:, 1] - d1[:, 1] * r[:, 0]) / det
        hit = (l1 >= -self.EPS) & (l2 >= -self.EPS) & (l1 + l2 <= 1 + self.EPS)
        qi, ti, l1, l2 = qi[hit], ti[hit], l1[hit], l2[hit]
        l1 = np.clip(l1, 0, 1)
        l2 = np.clip(l2, 0, 1 - l1)
        return qi, ti, l1, l2


SizeLike = Union[float, int, Callable[[np.ndarray], np.ndarray], BoundarySizes, BackgroundMesh]  # noqa: UP007 (runtime alias on py3.10)


def _check_sizes(vals: np.ndarray, pts: np.ndarray, what: str, index: bool = True) -> None:
    """Raise :class:`SizeError` naming the first non-positive or non-finite size.

    ``index`` says whether the point's index means something to the caller
    (the k-th prescribed point of BoundarySizes) or only its coordinates do
    (a sample of a size field).
    """
    bad = ~np.isfinite(vals) | (vals <= 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        where = "(" + ", ".join(f"{float(c):.6g}" for c in pts[k]) + ")"
        at = f"at point {k} {where}" if index else f"at {where}"
        raise SizeError(
            f"{what} gave size {float(vals[k])!r} {at}; sizes must be positive and finite"
            + (f" ({int(bad.sum())} of {len(vals)} values are bad)" if bad.sum() > 1 else "")
        )


class SizeFunction:
    """A validated, vectorised size field on plane points.

    ``SizeFunction(size, to_model=None)``; calling it with ``(K, 2)`` plane
    coordinates returns ``(K,)`` sizes. ``to_model`` maps plane points to the
    model-space ``(K, 3)`` points a user callable expects (identity plus
    ``z = 0`` for 2-D input).
    """

    def __init__(self, size: SizeLike, to_model: Callable[[np.ndarray], np.ndarray] | None = None):
        self.constant: float | None = None
        if isinstance(size, numbers.Real) and not isinstance(size, (bool, np.bool_)):
            try:
                h = float(size)
            except OverflowError:
                h = float("inf")
            if not np.isfinite(h) or h <= 0:
                raise SizeError(f"size must be positive and finite, got {size!r}")
            self.constant = h
        elif not callable(size):
            raise SizeError(
                "size must be a positive number, a callable f(points (K, 3)) -> (K,), "
                f"cadquad.BoundarySizes or cadquad.BackgroundMesh; got {type(size).__name__}"
            )
        self.size = size
        self.to_model = to_model

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.constant is not None:
            return np.full(len(xy), self.constant)
        model = self.to_model(xy) if self.to_model is not None else _lift(xy)
        try:
            raw = self.size(model)
        except Exception as exc:  # the user's callable failed: say so, keep the cause
            raise SizeError(f"the size callable raised {type(exc).__name__}: {exc}") from exc
        try:
            vals = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise SizeError(
                f"the size callable must return (K,) numbers; it returned {type(raw).__name__}: "
                f"{exc}"
            ) from exc
        if vals.ndim == 0:
            vals = np.full(len(xy), float(vals))
        vals = vals.reshape(-1)
        if len(vals) != len(xy):
            raise SizeError(
                f"the size callable got {len(xy)} points but returned {len(vals)} sizes"
            )
        _check_sizes(vals, model, "the size field", index=False)
        return vals


def _loaded_kernels():
    """The numba kernels if this process has loaded them already (never loads them)."""
    from . import _kernels

    return _kernels._KERNELS


def _lift(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([xy, np.zeros(len(xy))])


def sample_sizes(size, xy: np.ndarray) -> np.ndarray | None:
    """Sizes of any size field at ``xy``, or ``None`` where it is not usable there.

    For sampling a field where it need not be defined (a lattice over a
    face's bounding box reaches outside the face): instead of raising, a
    field that fails, or gives a non-positive or non-finite value anywhere,
    makes this return ``None``.
    """
    try:
        vals = np.asarray(size(xy), dtype=np.float64).reshape(-1)
    except SizeError:
        return None
    if len(vals) != len(xy) or not (np.isfinite(vals) & (vals > 0)).all():
        return None
    return vals


def as_size_function(size: SizeLike, to_model=None) -> SizeFunction:
    """Normalise any accepted size specification into a :class:`SizeFunction`."""
    if isinstance(size, SizeFunction):
        return size
    return SizeFunction(size, to_model)
