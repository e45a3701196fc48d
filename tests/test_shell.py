"""Closed-shell checks (cadquad._shell) on hand-built 3-D quad meshes.

A unit cube of 6 n x n quads, the same with one quad flipped, one removed and
a fin added; a closed cylinder (structured side, caps meshed by cadquad);
single quads with a known warp angle and known corner Jacobians.
"""

from __future__ import annotations

import numpy as np
import pytest
from fe_cases import closed_cylinder_mesh
from shapely.geometry import box

import cadquad
from cadquad import GeometryError
from cadquad._shell import (
    check_shell,
    edge_topology,
    enclosed_volume,
    tangent_scaled_jacobian,
    warp_angle,
)


def cube(n=3, size=1.0, origin=(0.0, 0.0, 0.0)):
    """The surface of a cube as 6 n x n quads, counter-clockwise seen from outside."""
    ids: dict[tuple[int, int, int], int] = {}
    quads = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, n):
            for u in range(n):
                for v in range(n):
                    q = []
                    for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = [0, 0, 0]
                        p[a], p[b], p[c] = side, u + du, v + dv
                        q.append(ids.setdefault(tuple(p), len(ids)))
                    # e_b x e_c = e_a: outward on the side at n, reversed at 0
                    quads.append(q if side == n else q[::-1])
    lattice = np.array(sorted(ids, key=ids.get), dtype=float)
    return np.asarray(origin) + size * lattice / n, np.array(quads)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_cube_is_closed_outward_with_volume_one(n):
    pts, quads = cube(n)
    r = check_shell(points=pts, quads=quads)
    assert (r.closed, r.oriented, r.outward) == (True, True, True)
    assert r.n_quads == 6 * n * n
    assert r.n_edges == 2 * r.n_quads  # every edge shared by exactly two quads
    assert r.volume == pytest.approx(1.0, abs=1e-12)
    assert r.area == pytest.approx(6.0, abs=1e-12)
    assert r.warp_max == pytest.approx(0.0, abs=1e-9)
    assert r.sj_min == pytest.approx(1.0, abs=1e-12)
    # Euler: V - E + F = 2 for a closed genus-0 surface
    assert len(pts) - r.n_edges + r.n_quads == 2


def test_cube_volume_scales_and_ignores_where_it_is():
    pts, quads = cube(3, size=2.5, origin=(-7.0, 3.0, 11.0))
    assert enclosed_volume(pts, quads) == pytest.approx(2.5**3, rel=1e-12)


def test_reversed_cube_encloses_negative_volume():
    pts, quads = cube(2)
    r = check_shell(points=pts, quads=quads[:, ::-1])
    assert r.closed and r.oriented and not r.outward
    assert r.volume == pytest.approx(-1.0, abs=1e-12)


def test_one_flipped_quad_is_found():
    pts, quads = cube(3)
    quads[7] = quads[7][::-1]
    r = check_shell(points=pts, quads=quads)
    assert r.closed and not r.oriented and not r.outward
    expected = np.sort(np.column_stack([quads[7], np.roll(quads[7], -1)]), axis=1)
    np.testing.assert_array_equal(r.misoriented_edges, expected[np.lexsort(expected.T[::-1])])
    assert "misoriented edges              4" in str(r)


def test_one_removed_quad_leaves_its_four_free_edges():
    pts, quads = cube(3)
    gone = quads[10]
    r = check_shell(points=pts, quads=np.delete(quads, 10, axis=0))
    assert not r.closed and r.oriented and not r.outward
    expected = np.sort(np.column_stack([gone, np.roll(gone, -1)]), axis=1)
    assert {tuple(e) for e in r.free_edges} == {tuple(e) for e in expected}
    assert len(r.nonmanifold_edges) == 0


def test_fin_on_an_edge_is_non_manifold():
    pts, quads = cube(1)
    a, b = quads[0][:2]  # an edge of the cube
    fin = np.vstack([pts, pts[b] + [0.3, 0.4, 0.5], pts[a] + [0.3, 0.4, 0.5]])
    r = check_shell(points=fin, quads=np.vstack([quads, [a, b, len(pts), len(pts) + 1]]))
    assert not r.closed
    assert {tuple(e) for e in r.nonmanifold_edges} == {(min(a, b), max(a, b))}
    edges, uses, forward = edge_topology(np.vstack([quads, [a, b, len(pts), len(pts) + 1]]))
    assert uses.max() == 3 and len(r.free_edges) == 3  # the fin's other three sides


def test_closed_cylinder_volume_within_the_chord_error():
    R, L, h = 1.0, 4.0, 0.1
    mesh = closed_cylinder_mesh(h, R=R, L=L)
    r = check_shell(mesh)
    print(f"\nclosed cylinder, h = {h}:\n{r}")
    assert r.outward
    ring = np.flatnonzero(np.abs(mesh.points[:, 2]) < 1e-12)
    ring = ring[np.abs(np.hypot(*mesh.points[ring, :2].T) - R) < 1e-12]  # rim nodes
    m = len(ring)
    sagitta = R * (1 - np.cos(np.pi / m))
    exact = np.pi * R**2 * L
    # the side's quads are planar rectangles: the mesh bounds the prism on the
    # inscribed m-gon exactly, short of the cylinder by less than perimeter x sagitta x L
    assert r.volume == pytest.approx(0.5 * m * R**2 * np.sin(2 * np.pi / m) * L, rel=1e-12)
    assert 0 < exact - r.volume < 2 * np.pi * R * sagitta * L
    assert r.warp_max < 1e-6
    assert r.sj_min > 0.3


def test_warp_angle_of_a_lifted_corner():
    # corner 2 of the unit square lifted by d: the split along 0-2 folds most,
    # its triangles' normals (0, -d, 1) and (-d, 0, 1) are arccos(1 / (1 + d^2))
    # = arctan(d sqrt(2 + d^2)) apart (the arctan is the accurate one for small d)
    for d in (1e-4, 0.1, 0.5, 2.0):
        pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, d], [0, 1, 0]], float)
        expected = np.degrees(np.arctan(d * np.sqrt(2 + d * d)))
        # the same for any numbering start, orientation, rotation and scale
        rot = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
        quads = np.array([[0, 1, 2, 3], [1, 2, 3, 0], [3, 2, 1, 0]])
        w = warp_angle(7.0 * pts @ rot.T + 3.0, quads)
        np.testing.assert_allclose(w, expected, rtol=1e-9, atol=1e-12)


def test_warp_angle_of_a_twisted_quad():
    # corners alternately at z = +-d: both splits fold by the same angle,
    # normals (2d, -2d, 1) and (-2d, 2d, 1)
    d = 0.2
    pts = np.array([[0, 0, d], [1, 0, -d], [1, 1, d], [0, 1, -d]])
    expected = np.degrees(np.arccos((1 - 8 * d * d) / (1 + 8 * d * d)))
    assert warp_angle(pts, [[0, 1, 2, 3]])[0] == pytest.approx(expected, rel=1e-12)
    assert warp_angle(pts[:, :] * [1, 1, 0], [[0, 1, 2, 3]])[0] == 0.0


def test_tangent_scaled_jacobian_signs_against_the_normal():
    pts = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float)
    q = np.array([[0, 1, 2, 3]])
    np.testing.assert_allclose(tangent_scaled_jacobian(pts, q, [[0, 0, 5.0]]), 1.0)
    np.testing.assert_allclose(tangent_scaled_jacobian(pts, q, [[0, 0, -1.0]]), -1.0)
    # per-corner normals tilted by 60 degrees about x: cos 60 at every corner
    n = np.tile([0, -np.sin(np.pi / 3), np.cos(np.pi / 3)], (1, 4, 1))
    np.testing.assert_allclose(tangent_scaled_jacobian(pts, q, n), 0.5)
    # a dart: the reflex corner 2 is negative, the others positive
    dart = np.array([[0, 0, 0], [2, 1, 0], [0.5, 1, 0], [0, 2, 0]], float)
    sj = tangent_scaled_jacobian(dart, q, [[0, 0, 1.0]])[0]
    assert sj[2] < 0 and (np.delete(sj, 2) > 0).all()
    # a zero-length edge is invalid, not NaN
    pinched = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    assert tangent_scaled_jacobian(pinched, q, [[0, 0, 1.0]])[0].min() == -1.0


def test_inverted_quad_shows_with_the_mesh_face_normals():
    # a planar QuadMesh knows its face normal: a flipped quad is negative there
    mesh = cadquad.mesh(box(0, 0, 1, 1), size=0.25)
    q = mesh.quads.copy()
    q[3] = q[3][::-1]
    flipped = cadquad.QuadMesh(mesh.points, q, mesh.face_ids, faces=mesh.faces)
    r = check_shell(flipped)
    assert r.scaled_jacobian[3].max() < 0 and (np.delete(r.scaled_jacobian, 3, 0) > 0).all()
    assert not r.closed  # a square is open
    # every side of the flipped quad shared with a neighbour is misoriented
    edges, uses, _ = edge_topology(mesh.quads)
    sides = {tuple(sorted(e)) for e in zip(q[3], np.roll(q[3], -1))}
    inner = {tuple(e) for e in edges[uses == 2]} & sides
    assert {tuple(e) for e in r.misoriented_edges} == inner and inner


@pytest.mark.parametrize(
    ("points", "quads", "match"),
    [
        (np.zeros((4, 2)), [[0, 1, 2, 3]], r"points must be \(N, 3\)"),
        (np.zeros((4, 3)), [[0, 1, 2]], r"quads must be \(M, 4\)"),
        (np.zeros((4, 3)), [[0, 1, 2, 4]], "quad 0 has node ids"),
        (np.zeros((4, 3)), [[0.0, 1, 2, 3]], "integer"),
    ],
)
def test_bad_input_names_the_culprit(points, quads, match):
    with pytest.raises(GeometryError, match=match):
        check_shell(points=points, quads=quads)


def test_mesh_or_arrays_not_both():
    pts, quads = cube(1)
    with pytest.raises(TypeError):
        check_shell()
    with pytest.raises(TypeError):
        check_shell(closed_cylinder_mesh(0.5), points=pts, quads=quads)
    with pytest.raises(GeometryError, match=r"normals must be \(6, 3\)"):
        check_shell(points=pts, quads=quads, normals=np.ones((5, 3)))
