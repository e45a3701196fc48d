"""The structured rings of quads around smooth convex holes (``cadquad._rings``)."""

from __future__ import annotations

import numpy as np
import pytest
from invariants import check_mesh
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient

import cadquad
from cadquad._face import FaceOptions, mesh_face_loops
from cadquad._geometry import discretize_domain
from cadquad._rings import GROWTH, grow_rings, smooth_convex
from cadquad._sizes import as_size_function

R = 0.05


class Graded:
    """``h = min(h0 + rate (|p - c| - R), hmax)``, refined toward a hole at ``c``."""

    def __init__(self, h0=0.004, rate=0.1, hmax=0.08, c=(0.0, 0.0)):
        self.h0, self.rate, self.hmax, self.c = h0, rate, hmax, c

    def __call__(self, p):
        r = np.hypot(p[:, 0] - self.c[0], p[:, 1] - self.c[1])
        return np.minimum(self.h0 + self.rate * np.maximum(r - R, 0.0), self.hmax)


class TwoHoles:
    """The smaller of two :class:`Graded` sizes, one refined toward each hole."""

    def __init__(self, a, b):
        self.a, self.b = a, b

    def __call__(self, p):
        return np.minimum(self.a(p), self.b(p))


def _plate(w=0.5, hole=None):
    hole = hole if hole is not None else Point(0, 0).buffer(R, quad_segs=90)
    return orient(box(-w, -w, w, w).difference(hole))


def _loops(poly, size):
    return discretize_domain(poly, size, np.deg2rad(15.0)).loops


def test_ring_layers_follow_the_size_field():
    size = as_size_function(Graded())
    loops = _loops(_plate(), size)
    rings = grow_rings(loops, size)
    assert rings is not None and list(rings.layers) == [1]
    layers = [loops[1], *rings.layers[1]]
    assert len(layers) >= 4
    r = [np.hypot(*X.T) for X in layers]
    for a, b in zip(r, r[1:]):
        # concentric: every node of a layer at one radius, outside the previous one
        assert np.ptp(b) < 1e-3 * b.mean() and b.min() > a.max()
        t = b.mean() - a.mean()
        s = 2 * np.pi * 0.5 * (a.mean() + b.mean()) / len(loops[1])
        h = size(np.array([[0.0, 0.5 * (a.mean() + b.mean())]]))[0]
        # the quad's area is what the field asks for (t = h^2 / s at mid-layer)
        assert t == pytest.approx(h * h / s, rel=0.05)
    # the ring is kept because the size has grown by the layer growth across it
    assert size(layers[-1]).mean() >= GROWTH * size(layers[0]).mean()
    # the last layer's edges are still within the growth of the size there
    Y = layers[-1]
    e = np.hypot(*(np.roll(Y, -1, axis=0) - Y).T)
    h = size(0.5 * (Y + np.roll(Y, -1, axis=0)))
    assert (e <= GROWTH * h).all() and (e >= h / GROWTH).all()


def test_ringed_face_is_valid_conforming_and_regular_in_the_ring():
    size = as_size_function(Graded())
    poly = _plate()
    loops = _loops(poly, size)
    rings = grow_rings(loops, size)
    P, Q, h = mesh_face_loops(loops, size)
    nb = sum(len(x) for x in loops)
    assert np.array_equal(P[:nb], np.concatenate(loops))  # the contract: given nodes first
    assert np.allclose(h, size(P))
    # valid, and the ring and the rest tile the face exactly once (conforming)
    check_mesh(cadquad.mesh(poly, size=Graded()), poly)
    edges = np.sort(np.stack([Q, np.roll(Q, -1, axis=1)], -1).reshape(-1, 2), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert count.max() == 2 and (count == 1).sum() == nb  # only the loops' edges are free
    # every node of the ring below its last layer has four quads: no 3-5 pair there
    K, L = len(loops[1]), len(rings.layers[1])
    ring_nodes = nb + np.arange(K * (L - 1))
    valence = np.bincount(Q.ravel(), minlength=len(P))
    assert (valence[ring_nodes] == 4).all()
    # the hole's nodes (two quads each) all sit in the first layer
    hole = np.arange(len(loops[0]), nb)
    assert (valence[hole] == 2).all()
    # the rest meets the last layer: its nodes are shared with quads outside the ring
    last = nb + K * (L - 1) + np.arange(K)
    assert (valence[last] >= 3).all()


def test_no_ring_in_a_uniform_size():
    size = as_size_function(0.01)
    assert grow_rings(_loops(_plate(), size), size) is None


def test_ring_off_and_no_ring_around_corners():
    size = as_size_function(Graded())
    loops = _loops(_plate(), size)
    P, Q, _ = mesh_face_loops(loops, size, options=FaceOptions(rings=False))
    P2, Q2, _ = mesh_face_loops(loops, size)
    assert not np.array_equal(Q, Q2)
    # a square hole has corners, a star-shaped one is not convex: no ring
    square = box(-R, -R, R, R)
    assert grow_rings(_loops(_plate(hole=square), size), size) is None
    star = Polygon(
        [
            (R * (1 + 0.3 * np.cos(5 * a)) * np.cos(a), R * (1 + 0.3 * np.cos(5 * a)) * np.sin(a))
            for a in np.linspace(0, 2 * np.pi, 200, endpoint=False)
        ]
    )
    X = _loops(_plate(hole=star), size)[1]
    assert not smooth_convex(X)
    assert smooth_convex(_loops(_plate(), size)[1])


def test_rings_of_close_holes_keep_clear_of_each_other_and_the_edge():
    holes = Point(-0.07, 0).buffer(R, quad_segs=90).union(Point(0.1, 0).buffer(R, quad_segs=90))
    poly = orient(box(-0.2, -0.15, 0.3, 0.15).difference(holes))
    field = TwoHoles(Graded(0.006, 0.15, c=(-0.07, 0.0)), Graded(0.006, 0.15, c=(0.1, 0.0)))
    size = as_size_function(field)
    loops = _loops(poly, size)
    rings = grow_rings(loops, size)
    assert rings is not None and set(rings.layers) == {1, 2}
    import shapely

    fronts = [shapely.LinearRing(rings.layers[k][-1]) for k in (1, 2)]
    # the two rings stop short of each other (the holes are 0.07 apart)
    assert shapely.distance(*fronts) > 0.01
    assert shapely.Polygon(loops[0]).contains(shapely.Polygon(rings.layers[1][-1]))
    mesh = cadquad.mesh(poly, size=field)
    check_mesh(mesh, poly)


def test_no_ring_of_one_layer_and_no_ring_when_the_rest_fails():
    from cadquad._errors import MeshingError
    from cadquad._rings import mesh_with_rings

    # 26 nodes on the hole and a size growing at 0.4: one layer fits, which is not a ring
    steep = as_size_function(Graded(h0=0.012, rate=0.4, hmax=0.16))
    assert grow_rings(_loops(_plate(), steep), steep) is None
    size = as_size_function(Graded())
    loops = _loops(_plate(), size)

    def failing(inner):
        assert len(inner[1]) == len(loops[1]) and not np.array_equal(inner[1], loops[1])
        raise MeshingError("the rest cannot be meshed")

    assert mesh_with_rings(loops, size, failing) is None
