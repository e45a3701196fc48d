"""Pictures: headless, 2-D flat with equal aspect, 3-D shells in 3-D, colourings."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import cadquad
from cadquad import ExportError, FaceMesh, QuadMesh

mpl = pytest.importorskip("matplotlib")


def grid(nx=4, ny=2, w=2.0, h=1.0):
    xs, ys = np.linspace(0, w, nx + 1), np.linspace(0, h, ny + 1)
    X, Y = np.meshgrid(xs, ys)
    pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange(X.size).reshape(ny + 1, nx + 1)
    q = np.column_stack(
        [idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]
    )
    return QuadMesh(pts, q, np.zeros(len(q), int), node_sizes=np.full(len(pts), w / nx))


def cube_shell():
    """The six faces of a unit cube, one quad each, face ids 1..6, outward normals."""
    p = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    normals = [[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0]]
    faces = {
        k + 1: FaceMesh(
            k + 1, q, [[0, 1, 2, 3]], np.zeros((4, 2)), [-1] * 4, [np.nan] * 4, normal=n
        )
        for k, (q, n) in enumerate(zip(quads, normals))
    }
    return QuadMesh(p, quads, np.arange(1, 7), node_sizes=np.ones(8), faces=faces)


def test_2d_plot_draws_every_quad_flat(tmp_path):
    from matplotlib.collections import PolyCollection

    m = grid()
    ax = cadquad.plot(m, path=tmp_path / "m.png")
    assert not hasattr(ax, "zaxis")
    colls = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(colls) == 1 and len(colls[0].get_paths()) == m.n_quads
    verts = np.array([p.vertices[:4] for p in colls[0].get_paths()])
    np.testing.assert_allclose(verts, m.points[m.quads][:, :, :2])
    assert ax.get_aspect() == 1.0
    x0, x1 = ax.get_xlim()
    assert x0 <= 0 and x1 >= 2
    png = (tmp_path / "m.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpl.image.imread(tmp_path / "m.png")
    assert img.shape[0] > 100 and img.shape[1] > 100


def test_mesh_method_and_axes_passed_in():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    assert grid().plot(ax=ax, color_by="face") is ax
    assert len(ax.collections) == 1


@pytest.mark.parametrize(
    "color_by",
    ["scaled_jacobian", "size_ratio", "face", "min_angle", "max_angle", "aspect_ratio", None],
)
def test_every_colouring_colours_each_quad(color_by):
    m = grid()
    ax = cadquad.plot(m, color_by=color_by)
    colors = ax.collections[0].get_facecolor()
    assert len(colors) in (1, m.n_quads)
    if color_by not in (None, "face"):
        assert len(ax.figure.axes) == 2  # the colour bar


def test_scaled_jacobian_colour_marks_the_bad_quad():
    m = grid(2, 1, w=2.0, h=1.0)
    pts = np.array(m.points)
    pts[5, 0] += 3.0  # shear the second quad: scaled Jacobian 1 / sqrt(10)
    ax = cadquad.plot(m.with_points(pts), color_by="scaled_jacobian")
    good, bad = ax.collections[0].get_facecolor()
    cmap = mpl.colormaps["RdYlGn"]
    np.testing.assert_allclose(good, cmap(1.0))
    np.testing.assert_allclose(bad, cmap(1 / np.sqrt(10)))
    assert bad[0] > bad[1]  # redder than green: the sheared quad stands out


def test_size_ratio_colour_is_centred_on_one():
    m = grid(4, 2)  # edge 0.5, node size 0.5: ratio 1 everywhere
    colors = cadquad.plot(m, color_by="size_ratio").collections[0].get_facecolor()
    mid = mpl.colormaps["coolwarm"](0.5)
    np.testing.assert_allclose(colors, np.tile(mid, (m.n_quads, 1)), atol=0.01)
    no_sizes = QuadMesh(m.points, m.quads, m.face_ids)
    with pytest.raises(ExportError, match="node_sizes"):
        cadquad.plot(no_sizes, color_by="size_ratio")


def test_face_colours_differ_between_faces():
    ax = cadquad.plot(cube_shell(), color_by="face")
    colors = ax.collections[0].get_facecolor()
    assert len({tuple(np.round(c, 4)) for c in colors}) == 6


def test_3d_shell_is_drawn_in_3d(tmp_path):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    m = cube_shell()
    ax = cadquad.plot(m, color_by="scaled_jacobian", path=tmp_path / "cube.png")
    assert hasattr(ax, "zaxis")
    colls = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert len(colls) == 1
    assert ax.get_zlim()[0] <= 0 and ax.get_zlim()[1] >= 1
    assert (tmp_path / "cube.png").stat().st_size > 1000
    # every quad has the colour of its value, lit (Lambert): a brightness factor of the
    # colour map's colour, then a lightening towards white, the same on all channels
    colors = colls[0].get_facecolor()[:, :3]
    base = np.array(mpl.colormaps["RdYlGn"](1.0)[:3])
    assert len(colors) == 6
    for c in colors:
        # c = k b + (1 - k b) w for one k in [AMBIENT, 1] and one w in [0, HIGHLIGHT]
        w = c[0]  # the red channel of this green is 0, so all its light is the highlight
        k = (c[1:] - w) / ((1 - w) * base[1:])
        np.testing.assert_allclose(k[0], k[1], rtol=1e-6)
        assert 0.4 < k[0] <= 1.0 and 0 <= w <= 0.3
    # three sides of the cube face the eye, lit differently: one can tell them apart
    assert len({round(float(c[1]), 3) for c in colors}) >= 3


def test_3d_mesh_needs_3d_axes():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    with pytest.raises(ExportError, match="3-D Axes"):
        cadquad.plot(cube_shell(), ax=ax)


def test_bad_colourings_name_the_choices():
    with pytest.raises(ExportError, match="scaled_jacobian, size_ratio, face"):
        cadquad.plot(grid(), color_by="beauty")
    with pytest.raises(ExportError, match=r"len\(quads\) = 8, but len\(color_by\) = 3"):
        cadquad.plot(grid(), color_by=[1.0, 2.0, 3.0])
    ax = cadquad.plot(grid(), color_by=np.arange(8.0))  # per-quad values are fine
    assert len(ax.collections[0].get_facecolor()) == 8


def test_plot_leaves_pyplot_alone():
    backend = mpl.get_backend()
    had_pyplot = "matplotlib.pyplot" in sys.modules
    figs = sys.modules["matplotlib.pyplot"].get_fignums() if had_pyplot else []
    cadquad.plot(grid(), color_by="face")
    cadquad.plot(cube_shell())
    assert mpl.get_backend() == backend
    if had_pyplot:
        assert sys.modules["matplotlib.pyplot"].get_fignums() == figs


def test_real_mesh_picture(tmp_path):
    from shapely.geometry import Point, box

    m = cadquad.mesh(box(0, 0, 2, 1).difference(Point(1, 0.5).buffer(0.2)), size=0.1)
    ax = cadquad.plot(m, color_by="size_ratio", path=tmp_path / "plate.png")
    assert len(ax.collections[0].get_paths()) == m.n_quads
    assert (tmp_path / "plate.png").stat().st_size > 10_000


def long_bar(n=20, length=20.0):
    """A closed 1 x length x 1 box along y, outward quads; the top cut into n quads along y.

    Returns the mesh and, per quad, its outward normal.
    """
    L = length
    faces = {
        (0, 0, -1): [[0, 0, 0], [0, L, 0], [1, L, 0], [1, 0, 0]],
        (0, -1, 0): [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]],
        (0, 1, 0): [[0, L, 0], [0, L, 1], [1, L, 1], [1, L, 0]],
        (-1, 0, 0): [[0, 0, 0], [0, 0, 1], [0, L, 1], [0, L, 0]],
        (1, 0, 0): [[1, 0, 0], [1, L, 0], [1, L, 1], [1, 0, 1]],
    }
    ys = np.linspace(0, L, n + 1)
    top = [[[0, a, 1], [1, a, 1], [1, b, 1], [0, b, 1]] for a, b in zip(ys[:-1], ys[1:])]
    quads = [(np.array(q, float), np.array(nrm, float)) for nrm, q in faces.items()]
    quads += [(np.array(q, float), np.array([0.0, 0.0, 1.0])) for q in top]
    pts = np.concatenate([q for q, _ in quads])
    for q, nrm in quads:  # counter-clockwise about the outward normal, as cadquad's are
        assert np.cross(q[2] - q[0], q[3] - q[1]) @ nrm > 0
    mesh = QuadMesh(pts, np.arange(len(pts)).reshape(-1, 4), np.zeros(len(quads), int))
    return mesh, np.array([nrm for _, nrm in quads])


def drawn_order(ax, mesh):
    """Index of the quad drawn at each position (matched by projected vertices)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from mpl_toolkits.mplot3d import proj3d

    FigureCanvasAgg(ax.figure).draw()
    corners = mesh.points[mesh.quads]
    x, y, _ = proj3d.proj_transform(*corners.reshape(-1, 3).T, ax.M)
    projected = np.column_stack([x, y]).reshape(-1, 4, 2)
    drawn = np.array([p.vertices[:4] for p in ax.collections[0].get_paths()])
    dist = np.abs(drawn[:, None] - projected[None]).max(axis=(2, 3))
    order = dist.argmin(1)
    assert dist.min(1).max() < 1e-9 and len(set(order.tolist())) == len(order)
    return order


@pytest.mark.parametrize("ortho", [False, True], ids=["persp", "ortho"])
@pytest.mark.parametrize("azim", [-60.0, 30.0, 120.0])
def test_3d_quads_facing_away_are_drawn_first(azim, ortho):
    """The far end of a long top must not be painted over by the side behind it.

    By mean depth, the far quads of the top lie behind the centre of the (back-facing)
    left side, so painting far to near would put that side over them.
    """
    from matplotlib.figure import Figure

    mesh, normals = long_bar()
    ax = Figure().add_subplot(projection="3d")
    ax.view_init(elev=30, azim=azim)
    if ortho:
        ax.set_proj_type("ortho")
    cadquad.plot(mesh, ax=ax)
    el, az = np.radians(30.0), np.radians(azim)
    eye = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    front = normals @ eye > 0
    assert front.sum() == 20 + 2 and (~front).sum() == 3  # top and two sides; three hidden
    order = drawn_order(ax, mesh)
    faces_eye = front[order]
    last_back = np.flatnonzero(~faces_eye).max()
    first_front = np.flatnonzero(faces_eye).min()
    assert last_back < first_front, f"drawn: {faces_eye.astype(int)}"
    if ortho:  # the quads facing the eye are still painted far to near among themselves
        depth = mesh.points[mesh.quads].mean(1) @ eye
        assert np.all(np.diff(depth[order][faces_eye]) >= -1e-9)


@pytest.mark.parametrize("shape", ["cube", "bar", "walls"])
def test_3d_colour_bar_sits_clear_of_the_axis_labels(shape):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    mesh = cube_shell() if shape == "cube" else long_bar()[0]
    if shape == "walls":  # the proportions and numbers of a house's walls, in mm
        pts = mesh.points * [14400, 2600 / 20, 7100] - [2000, 0, 7100]
        mesh = mesh.with_points(pts)
    ax = cadquad.plot(mesh, color_by="scaled_jacobian")
    fig = ax.figure
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    bar = fig.axes[1].get_tightbbox(renderer)  # the colour bar with its ticks and label
    texts = [t for axis in (ax.xaxis, ax.yaxis, ax.zaxis) for t in axis.get_ticklabels()]
    texts += [ax.xaxis.label, ax.yaxis.label, ax.zaxis.label]
    texts = [t for t in texts if t.get_visible() and t.get_text()]
    assert len(texts) >= 6
    hits = [t.get_text() for t in texts if t.get_window_extent(renderer).overlaps(bar)]
    assert not hits, f"drawn over the colour bar: {hits}"
    # nor do the tick labels of one axis run into each other
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        tb = [t.get_window_extent(renderer) for t in axis.get_ticklabels() if t.get_text()]
        assert not any(a.overlaps(b) for i, a in enumerate(tb) for b in tb[i + 1 :]), [
            t.get_text() for t in axis.get_ticklabels()
        ]
