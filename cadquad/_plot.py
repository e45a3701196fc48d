"""Pictures of meshes with matplotlib, headless.

Without an ``ax``, :func:`plot` draws on a fresh :class:`matplotlib.figure.Figure`
(not through ``pyplot``), so it needs no display, leaves pyplot's state and
backend alone and never opens a window. In a notebook, show the result with
``ax.figure``.

3-D shells: matplotlib has no depth buffer; it paints the polygons of a
collection from far to near by their mean depth (the painter's algorithm),
which lets the inside of a far wall show through a near one where quads of
different sizes meet. A closed shell needs no such luck: the nearest surface
along any line of sight faces the viewer, so every quad that faces away from
the viewer (its outward normal pointing away) is painted first, and then the
quads that face the viewer, far to near. That is decided again at every
draw, from the projected orientation of each quad, so a rotated view stays
right. Each quad is also shaded by the angle between its normal and a light
near the eye (Lambert), so that faces in different directions can be told
apart when they have the same colour.
"""

from __future__ import annotations

import numpy as np

from ._errors import ExportError, require

__all__ = ["plot", "COLOR_BY"]

#: the named per-quad colourings, with their colour map and fixed limits
COLOR_BY = {
    "scaled_jacobian": ("RdYlGn", (0.0, 1.0)),
    "size_ratio": ("coolwarm", (0.5, 2.0)),  # log scale, 1 in the middle
    "face": ("tab10", None),
    "min_angle": ("RdYlGn", (0.0, 90.0)),
    "max_angle": ("RdYlGn_r", (90.0, 180.0)),
    "aspect_ratio": ("viridis_r", (1.0, None)),
}


def _values(mesh, color_by):
    from ._export._cells import cell_quality, size_ratio

    if color_by == "size_ratio":
        vals = size_ratio(mesh)
        if len(vals) and not np.isfinite(vals).any():
            raise ExportError(
                "color_by='size_ratio' needs mesh.node_sizes (the requested size at the "
                "nodes), but they are all NaN"
            )
        return vals
    if color_by == "face":
        return np.asarray(mesh.face_ids)
    return cell_quality(mesh)[color_by]


#: Lambert shading: a quad lit at angle θ keeps ``AMBIENT + (1 - AMBIENT) |cos θ|`` of
#: its colour and is lightened towards white by ``HIGHLIGHT cos² θ`` (dark colours of a
#: colour map, like the green of a good scaled Jacobian, would show no shading otherwise)
AMBIENT = 0.45
HIGHLIGHT = 0.3


def _shell_collection_class():
    """A ``Poly3DCollection`` that paints back-facing quads before front-facing ones."""
    from matplotlib.collections import PolyCollection
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    class ShellCollection(Poly3DCollection):
        def do_3d_projection(self):
            z = super().do_3d_projection()  # far to near by mean depth
            try:
                paths = self.get_paths()
                xy = np.array([p.vertices[:4] for p in paths])
                face2d, edge2d = self._facecolors2d, self._edgecolors2d
            except (AttributeError, ValueError):  # another matplotlib: keep its order
                return z
            if xy.ndim != 3 or xy.shape[1] != 4:
                return z
            # twice the signed area: > 0 where the counter-clockwise quad faces the viewer
            x, y = xy[..., 0], xy[..., 1]
            area = np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
            order = np.argsort(area > 0, kind="stable")  # back first, each far to near
            self.draw_order = order  # for tests: draw position -> position in the far-to-near list
            PolyCollection.set_verts(self, xy[order], self._closed)
            if len(face2d) == len(order):
                self._facecolors2d = face2d[order]
            if len(edge2d) == len(order):
                self._edgecolors2d = edge2d[order]
            return z

    return ShellCollection


#: points per edge of a second-order quad's drawn outline
_CURVE_SAMPLES = 6


def _outlines(mesh, pts) -> np.ndarray:
    """(M, K, 3) outline of every quad: its corners, or its curved edges sampled (order 2)."""
    quads = np.asarray(mesh.quads, dtype=np.int64)
    if mesh.order == 1:
        return pts[quads]
    # the quadratic through corner k, mid-side node k and corner k + 1, at t in [0, 1)
    t = np.arange(_CURVE_SAMPLES) / _CURVE_SAMPLES
    a, m, b = pts[quads], pts[np.asarray(mesh.mid_nodes)], pts[np.roll(quads, -1, axis=1)]
    w = [(1 - t) * (1 - 2 * t), 4 * t * (1 - t), t * (2 * t - 1)]
    out = sum(wk[None, None, :, None] * x[:, :, None, :] for wk, x in zip(w, (a, m, b)))
    return out.reshape(len(quads), -1, 3)


def _view_direction(ax) -> np.ndarray:
    """Unit vector from the scene towards the eye of a 3-D Axes."""
    el, az = np.radians(ax.elev), np.radians(ax.azim)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _lambert(colors: np.ndarray, corners: np.ndarray, light: np.ndarray) -> np.ndarray:
    """``colors`` (M, 4) darkened by the angle between each quad's normal and ``light``."""
    n = np.cross(corners[:, 2] - corners[:, 0], corners[:, 3] - corners[:, 1])
    length = np.linalg.norm(n, axis=1)
    cos = np.abs(n @ light) / np.where(length > 0, length, 1.0)
    cos = np.where(length > 0, cos, 1.0)[:, None]
    out = np.array(colors, dtype=np.float64)
    rgb = out[:, :3] * (AMBIENT + (1.0 - AMBIENT) * cos)
    out[:, :3] = rgb + (1.0 - rgb) * HIGHLIGHT * cos**2
    return out


def plot(
    mesh,
    color_by: str | np.ndarray | None = None,
    ax=None,
    path=None,
    *,
    cmap=None,
    clim: tuple[float, float] | None = None,
    edgecolor="k",
    linewidth: float | None = None,
    colorbar: bool = True,
    title: str | None = None,
    figsize: tuple[float, float] = (7.0, 5.0),
    dpi: int = 150,
):
    """Draw ``mesh``; 2-D meshes flat with equal aspect, 3-D shells in 3-D.

    Parameters
    ----------
    mesh : QuadMesh
    color_by : {"scaled_jacobian", "size_ratio", "face", "min_angle", \
"max_angle", "aspect_ratio"} or (M,) array, optional
        Colour each quad by a measure, by CAD face (``"face"``), or by the
        given per-quad values; ``None`` draws plain cells. ``size_ratio`` is
        the quad's mean edge length over the requested size at its nodes
        (1 = as asked; log colour scale from 0.5 to 2).
    ax : matplotlib Axes, optional
        Draw into it (a 3-D Axes for a 3-D mesh). Default: a new figure.
    path : str or os.PathLike, optional
        Also save the figure there (format from the extension, e.g. ``.png``).
    cmap, clim
        Colour map and colour limits overriding the defaults of ``color_by``.
    edgecolor, linewidth
        Cell outlines; the default width thins as the quad count grows.
    colorbar : bool
        Add a colour bar when colouring by a measure.
    title : str, optional
    figsize, dpi
        Size of a new figure, and resolution of the saved picture.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into (``Axes3D`` for a 3-D mesh).

    Examples
    --------
    >>> import cadquad
    >>> from shapely.geometry import box
    >>> ax = cadquad.plot(cadquad.mesh(box(0, 0, 2, 1), size=0.25), color_by="scaled_jacobian")
    >>> ax.figure.savefig("plate.png")  # doctest: +SKIP
    """
    require("matplotlib", "plot")
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm, Normalize

    from ._export._cells import plane_z

    pts = np.asarray(mesh.points, dtype=np.float64)
    quads = np.asarray(mesh.quads, dtype=np.int64)
    three_d = plane_z(mesh) is None

    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        ax = fig.add_subplot(projection="3d" if three_d else None)
    elif three_d and not hasattr(ax, "zaxis"):
        raise ExportError(
            "this mesh is not in a plane z = const: pass a 3-D Axes (projection='3d') or ax=None"
        )
    draw_3d = hasattr(ax, "zaxis")

    values = None
    norm = None
    name = None
    if color_by is None:
        pass
    elif isinstance(color_by, str):
        if color_by not in COLOR_BY:
            raise ExportError(
                f"unknown color_by {color_by!r}; choose one of {', '.join(COLOR_BY)} or None"
            )
        name = color_by
        values = np.asarray(_values(mesh, color_by), dtype=np.float64)
    else:
        values = np.asarray(color_by, dtype=np.float64).ravel()
        if len(values) != len(quads):
            raise ExportError(f"len(quads) = {len(quads)}, but len(color_by) = {len(values)}")

    facecolors = None
    if values is not None:
        if name == "face":
            ids = np.unique(values)
            cm = colormaps[cmap or "tab10"]
            rank = np.searchsorted(ids, values).astype(np.int64)
            facecolors = cm(rank % cm.N)  # integers index a listed colour map directly
        else:
            default_cmap, default_lim = COLOR_BY.get(name, ("viridis", None))
            cm = colormaps[cmap or default_cmap]
            finite = values[np.isfinite(values)]
            lo, hi = (clim if clim is not None else default_lim) or (None, None)
            if lo is None:
                lo = float(finite.min()) if len(finite) else 0.0
            if hi is None:
                hi = float(finite.max()) if len(finite) else 1.0
            if name == "scaled_jacobian" and clim is None and len(finite):
                lo = min(lo, float(finite.min()))  # keep inverted quads visible
            if hi <= lo:
                hi = lo + 1.0
            norm = LogNorm(lo, hi) if name == "size_ratio" and clim is None else Normalize(lo, hi)
            facecolors = cm(norm(np.where(np.isfinite(values), values, lo)))

    if linewidth is None:
        linewidth = 0.6 if len(quads) < 2_000 else 0.25 if len(quads) < 20_000 else 0.08
    if facecolors is None:
        facecolors = "#dbe6f2"

    if draw_3d:
        from matplotlib.colors import to_rgba_array

        corners = pts[quads]
        # light from above the eye and a little to its left, as in a studio
        eye = _view_direction(ax)
        left = np.cross([0.0, 0.0, 1.0], eye)
        light = eye + 0.5 * np.array([0.0, 0.0, 1.0]) + 0.3 * left
        light /= np.linalg.norm(light)
        rgba = to_rgba_array(facecolors)
        if len(rgba) == 1:
            rgba = np.repeat(rgba, len(quads), axis=0)
        shaded = _lambert(rgba, corners, light)
        coll = _shell_collection_class()(
            corners, facecolors=shaded, edgecolors=edgecolor, linewidths=linewidth
        )
        ax.add_collection3d(coll)
        used = pts[np.unique(quads)] if len(quads) else pts
        if len(used):
            lo3, hi3 = used.min(0), used.max(0)
            span = np.maximum(hi3 - lo3, 1e-3 * max(float((hi3 - lo3).max()), 1e-12))
            mid = 0.5 * (lo3 + hi3)
            ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
            ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
            ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
            ax.set_box_aspect(tuple(span))  # equal scale along x, y, z
            from matplotlib.ticker import MaxNLocator

            for axis, side in zip((ax.xaxis, ax.yaxis, ax.zaxis), span / span.max()):
                # ticks in proportion to the axis' length: on the short side of a flat
                # part five labels would run into each other
                axis.set_major_locator(MaxNLocator(int(np.clip(round(5 * side), 1, 5))))
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
    else:
        from matplotlib.collections import PolyCollection

        coll = PolyCollection(
            _outlines(mesh, pts)[:, :, :2],
            facecolors=facecolors,
            edgecolors=edgecolor,
            linewidths=linewidth,
        )
        ax.add_collection(coll)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x")
        ax.set_ylabel("y")

    if norm is not None and colorbar:
        from matplotlib.cm import ScalarMappable

        sm = ScalarMappable(norm=norm, cmap=cm)
        # a 3-D Axes draws its z tick labels right of its box, where a colour bar
        # at the default distance would sit on them
        pad = 0.12 if draw_3d else 0.05
        ax.figure.colorbar(
            sm, ax=ax, label=name or "value", shrink=0.7 if draw_3d else 0.8, pad=pad
        )
    if title is None:
        title = f"{len(quads)} quads" + (f", {name.replace('_', ' ')}" if name else "")
    ax.set_title(title)
    if path is not None:
        ax.figure.savefig(path, dpi=dpi, bbox_inches="tight")
    return ax
