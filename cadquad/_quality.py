"""The quality judge: element shape, regularity and size conformity.

``quality(mesh)`` returns a :class:`QualityReport`. Measures:

* scaled Jacobian of a quad: the smallest, over its four corners, of
  ``(e1 × e2) · n / (|e1| |e2|)`` (the sine of the corner angle, signed by
  the face normal ``n``); 1 for a rectangle, ≤ 0 for an inverted corner;
* corner angles (degrees);
* valence (number of quads sharing an interior node); a node is irregular
  when its valence is not 4. Boundary nodes are judged apart, against their
  angle θ (the sum of their quads' corners): irregular when their valence is
  not ``max(1, round(θ / 90°))`` (a flat boundary node in three quads, a
  right-angled corner in two). The interior share is the one compared with
  gmsh in the README; the boundary share says where defects were moved to
  (a 5 moved onto a flat boundary leaves the interior count);
* edge length over the requested size ``h`` (mean of the two end nodes'
  ``node_sizes``); the share of edges within ``[h/√2, √2 h]``;
* Jacobian ratio of a quad: min over max of ``det J`` at the 3 x 3 Gauss
  points, with every node of the element (so the curved edges of a
  second-order mesh count; 1 for a parallelogram with straight edges).

The shape measures above (scaled Jacobian, angles) are those of the corner
quad, also for a second-order mesh.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = ["QualityReport", "quality", "element_quality", "unique_edges"]


def unique_edges(quads: np.ndarray):
    """Unique undirected edges ``(E, 2)`` and how many quads use each ``(E,)``."""
    e = np.concatenate([quads[:, [k, (k + 1) % 4]] for k in range(4)])
    e.sort(axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    return uniq, counts


def _normals(points, quads, face_normals=None):
    Q = points[quads]
    e1 = np.roll(Q, -1, axis=1) - Q
    e2 = np.roll(Q, 1, axis=1) - Q
    cr = np.cross(e1, e2)  # (M, 4, 3)
    if face_normals is None:
        n = cr.sum(1)
    else:
        n = face_normals
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    n = n / np.where(nn > 0, nn, 1.0)
    return e1, e2, cr, n


def element_quality(points, quads, face_normals=None) -> dict:
    """Per-quad measures: ``scaled_jacobian``, ``min_angle``, ``max_angle``, ``aspect_ratio``.

    Parameters
    ----------
    points : (N, 3) or (N, 2)
    quads : (M, 4)
    face_normals : (M, 3), optional
        The face normal each quad should face; default the quad's own mean normal.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.shape[1] == 2:
        P = np.column_stack([P, np.zeros(len(P))])
        if face_normals is None:
            face_normals = np.tile([0.0, 0.0, 1.0], (len(quads), 1))
    e1, e2, cr, n = _normals(P, np.asarray(quads), face_normals)
    l1 = np.linalg.norm(e1, axis=2)
    l2 = np.linalg.norm(e2, axis=2)
    denom = l1 * l2
    with np.errstate(invalid="ignore", divide="ignore"):
        sj = np.einsum("mkc,mc->mk", cr, n) / denom
        cosang = np.einsum("mkc,mkc->mk", e1, e2) / denom
    sj = np.where(np.isfinite(sj), sj, -1.0)
    ang = np.degrees(np.arctan2(sj, np.nan_to_num(cosang, nan=1.0)))
    ang = np.where(ang < 0, ang + 360.0, ang)
    with np.errstate(invalid="ignore", divide="ignore"):
        aspect = l1.max(1) / l1.min(1)
    return {
        "scaled_jacobian": sj.min(1),
        "min_angle": ang.min(1),
        "max_angle": ang.max(1),
        "aspect_ratio": np.where(np.isfinite(aspect), aspect, np.inf),
    }


def edge_lengths_at_nodes(mesh) -> np.ndarray:
    """Mean length of the edges at each node (a stand-in size where none is known)."""
    edges, _ = unique_edges(mesh.quads)
    L = np.linalg.norm(mesh.points[edges[:, 0]] - mesh.points[edges[:, 1]], axis=1)
    s = np.bincount(edges.ravel(), weights=np.repeat(L, 2), minlength=mesh.n_points)
    c = np.bincount(edges.ravel(), minlength=mesh.n_points)
    return s / np.maximum(c, 1)


@dataclass(frozen=True)
class QualityReport:
    """Quality measures of a mesh (see the module docstring). ``str()`` gives a table."""

    n_nodes: int
    n_quads: int
    sj_min: float
    sj_mean: float
    sj_p1: float
    sj_p5: float
    sj_median: float
    angle_min: float
    angle_max: float
    valence: dict = field(default_factory=dict)
    irregular_fraction: float = 0.0
    irregular_boundary_fraction: float = 0.0
    size_ratio_mean: float = float("nan")
    size_ratio_min: float = float("nan")
    size_ratio_max: float = float("nan")
    size_in_range: float = float("nan")
    inverted: int = 0
    order: int = 1
    jacobian_ratio_min: float = float("nan")
    jacobian_ratio_mean: float = float("nan")
    warp_max: float = 0.0  # degrees (0 for flat quads; see cadquad._shell.warp_angle)
    warp_mean: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)

    def __getitem__(self, key):
        return getattr(self, key)

    def __str__(self) -> str:
        rows = [
            ("nodes / quads", f"{self.n_nodes} / {self.n_quads}"),
            ("scaled Jacobian min / mean", f"{self.sj_min:.3f} / {self.sj_mean:.3f}"),
            (
                "scaled Jacobian p1 / p5 / median",
                f"{self.sj_p1:.3f} / {self.sj_p5:.3f} / {self.sj_median:.3f}",
            ),
            ("angle min / max (deg)", f"{self.angle_min:.1f} / {self.angle_max:.1f}"),
            ("irregular interior nodes", f"{100 * self.irregular_fraction:.1f} %"),
            (
                "irregular boundary nodes (against their angle)",
                f"{100 * self.irregular_boundary_fraction:.1f} %",
            ),
            ("valence histogram", " ".join(f"{k}:{v}" for k, v in sorted(self.valence.items()))),
            (
                "edge / h mean [min, max]",
                f"{self.size_ratio_mean:.3f} "
                f"[{self.size_ratio_min:.3f}, {self.size_ratio_max:.3f}]",
            ),
            ("edges within [h/sqrt2, sqrt2 h]", f"{100 * self.size_in_range:.1f} %"),
            ("inverted quads", f"{self.inverted}"),
            (
                f"Jacobian ratio min / mean (order {self.order})",
                f"{self.jacobian_ratio_min:.3f} / {self.jacobian_ratio_mean:.3f}",
            ),
            ("warp angle max / mean (deg)", f"{self.warp_max:.1f} / {self.warp_mean:.1f}"),
        ]
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"{a:<{w}}  {b}" for a, b in rows)


def _face_normals(mesh):
    if not mesh.faces:
        return None
    normals = np.zeros((mesh.n_quads, 3))
    known = np.zeros(mesh.n_quads, dtype=bool)
    for fid, fm in mesh.faces.items():
        sel = mesh.face_ids == fid
        normals[sel] = fm.normals()
        known |= sel
    return normals if known.all() else None


def _irregular_boundary(P, quads, normals, valence, outer) -> float:
    """Share of the boundary nodes ``outer`` whose valence is not ``max(1, round(θ / 90°))``."""
    if not len(outer):
        return 0.0
    P3 = P if P.shape[1] == 3 else np.column_stack([P, np.zeros(len(P))])
    e1, e2, cr, n = _normals(P3, quads, normals)
    ang = np.arctan2(np.einsum("mkc,mc->mk", cr, n), np.einsum("mkc,mkc->mk", e1, e2))
    ang = np.where(ang < 0, ang + 2 * np.pi, ang)
    theta = np.bincount(quads.ravel(), weights=ang.ravel(), minlength=len(P))
    ideal = np.maximum(1, np.round(theta[outer] / (np.pi / 2)))
    return float(np.mean(valence[outer] != ideal))


def quality(mesh, *, face_id: int | None = None) -> QualityReport:
    """Judge a :class:`~cadquad.QuadMesh` (or one face of it with ``face_id``)."""
    from ._order2 import jacobian_ratio

    P = np.asarray(mesh.points)
    quads = np.asarray(mesh.quads)
    normals = _face_normals(mesh)
    ratio = jacobian_ratio(mesh)
    elements = np.asarray(mesh.elements)
    if face_id is not None:
        sel = np.asarray(mesh.face_ids) == face_id
        quads = quads[sel]
        elements = elements[sel]
        ratio = ratio[sel]
        normals = None if normals is None else normals[sel]
    if not len(quads):
        raise ValueError("quality() of a mesh without quads")
    eq = element_quality(P, quads, normals)
    from ._shell import warp_angle

    warp = warp_angle(P, quads)
    sj = eq["scaled_jacobian"]
    edges, counts = unique_edges(quads)
    used = np.unique(quads)
    boundary = np.zeros(len(P), dtype=bool)
    boundary[edges[counts == 1].ravel()] = True
    if mesh.boundary is not None and mesh.boundary.any():
        boundary |= np.asarray(mesh.boundary)
    valence = np.bincount(quads.ravel(), minlength=len(P))
    inner = np.setdiff1d(used, np.flatnonzero(boundary))
    hist = {int(k): int(v) for k, v in zip(*np.unique(valence[inner], return_counts=True))}
    irregular = float(np.mean(valence[inner] != 4)) if len(inner) else 0.0
    outer = np.intersect1d(used, np.flatnonzero(boundary))
    irregular_boundary = _irregular_boundary(P, quads, normals, valence, outer)
    h = np.asarray(mesh.node_sizes)
    ratio_stats = dict(
        size_ratio_mean=float("nan"),
        size_ratio_min=float("nan"),
        size_ratio_max=float("nan"),
        size_in_range=float("nan"),
    )
    if len(h) == len(P) and np.isfinite(h[used]).all():
        L = np.linalg.norm(P[edges[:, 0]] - P[edges[:, 1]], axis=1)
        r = L / (0.5 * (h[edges[:, 0]] + h[edges[:, 1]]))
        ratio_stats = dict(
            size_ratio_mean=float(r.mean()),
            size_ratio_min=float(r.min()),
            size_ratio_max=float(r.max()),
            size_in_range=float(np.mean((r >= 2**-0.5) & (r <= 2**0.5))),
        )
    return QualityReport(
        n_nodes=int(len(np.unique(elements))),
        n_quads=int(len(quads)),
        sj_min=float(sj.min()),
        sj_mean=float(sj.mean()),
        sj_p1=float(np.percentile(sj, 1)),
        sj_p5=float(np.percentile(sj, 5)),
        sj_median=float(np.median(sj)),
        angle_min=float(eq["min_angle"].min()),
        angle_max=float(eq["max_angle"].max()),
        valence=hist,
        irregular_fraction=irregular,
        irregular_boundary_fraction=irregular_boundary,
        inverted=int(np.count_nonzero((sj <= 0) | (ratio <= 0))),
        order=mesh.order,
        jacobian_ratio_min=float(ratio.min()),
        jacobian_ratio_mean=float(ratio.mean()),
        warp_max=float(warp.max()),
        warp_mean=float(warp.mean()),
        **ratio_stats,
    )
