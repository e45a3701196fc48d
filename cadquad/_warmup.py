"""Compile the numba kernels into numba's on-disk cache: ``python -m cadquad._warmup``.

Started in the background by :func:`cadquad._kernels.auto_kernels` when the
cache is cold. It meshes a few small domains with ``compiled=True`` through
the real pipeline, so every kernel is compiled with the argument types the
pipeline passes (numba caches one entry per type signature): a graded face
with a hole (splitter, closure, smoother, and 3-5 pairs for the glide) and a
face with a sharp tip, and a star (ring closures: the kernels the reference
calls directly), the size fields' kernels, the worst pass's pattern search,
the regularity anneal, its beam search and polish, and the size caps'
point-set cells (one level, and a face's levels at once). While it runs, a
lock file in the temporary directory holds its pid, so a second run of
cadquad waits for it instead of compiling again. It runs at a lower priority
(``nice``), so the run that started it keeps the CPU it needs.
"""

from __future__ import annotations

import os

import numpy as np


def warm_up() -> None:
    """Mesh small domains with the compiled kernels (filling numba's cache)."""
    from shapely.geometry import Point, Polygon, box

    from ._api import mesh
    from ._sizes import BackgroundMesh, BoundarySizes
    from ._worst import improve_worst

    graded = box(0, 0, 1, 0.4).difference(Point(0.7, 0.2).buffer(0.08))
    mesh(graded, size=lambda p: 0.02 + 0.15 * p[:, 1], compiled=True)
    mesh(Polygon([(0, 0), (1, 0), (1, 0.6), (0.5, 0.08), (0, 0.6)]), size=0.05, compiled=True)
    # a star: ring closures, which the splitting kernel leaves to the reference,
    # whose line search then calls best_split and six_choice directly
    t = np.linspace(0, 2 * np.pi, 15)[:-1]
    r = np.where(np.arange(14) % 2, 0.35, 1.0)
    mesh(Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)])), size=0.08, compiled=True)
    # the size fields' kernels (used once this process has the kernels loaded)
    q = np.array([[0.2, 0.1], [0.5, 0.5]])
    BoundarySizes([[0, 0], [1, 0]], [0.1, 0.2])(q)
    ring = np.linspace(0, 2 * np.pi, 400)[:-1]  # enough points for the multilevel sums
    ring = np.column_stack([np.cos(ring), np.sin(ring)])
    BoundarySizes(ring, 0.1 + 0.1 * ring[:, 0] ** 2)(q)
    BackgroundMesh([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], [0.1, 0.2, 0.3])(q)
    # the worst pass's pattern search (``minmax_sweep``): a 2 x 2 grid whose middle
    # node is pushed into a corner quad, so min-max smoothing has a quad to lift
    x = np.array([0.0, 0.5, 1.0])
    P = np.array([[a, b] for a in x for b in x])  # node 3 i + j at (x_i, x_j)
    quads = np.array([[0, 3, 4, 1], [3, 6, 7, 4], [4, 7, 8, 5], [1, 4, 5, 2]])
    order = np.array([0, 1, 2, 3, 5, 6, 7, 8, 4])  # the boundary nodes first
    P = P[order]
    P[8] = [0.1, 0.12]
    improve_worst(P, np.argsort(order)[quads], np.full(9, 0.5), 8, 0.6, compiled=True)
    # the regularity anneal (``count_anneal``): a few swaps on the same grid
    from ._kernels import get_kernels
    from ._lookahead import count_anneal

    fixed = np.arange(9) < 8
    count_anneal(P, np.argsort(order)[quads], fixed, fixed, 50, 0, kernels=get_kernels())
    # the beam search over swaps (``_beam_nb.count_beam``) on the same grid
    from ._beam import count_beam

    count_beam(P, np.argsort(order)[quads], fixed, fixed, depth=2, width=3, kernels=get_kernels())
    # ... and the polish of its candidates (``_kernels_nb.polish_*``): the grid with
    # its middle node off centre (no corner near the floor), edges too long for h
    from ._smooth import range_polish

    G = P.copy()
    G[8] = [0.45, 0.5]
    size = lambda x: np.full(len(x), 0.3)  # noqa: E731
    range_polish(G, np.argsort(order)[quads], fixed, size, kernels=get_kernels())
    # the size caps' point-set cells (``_features_nb.cells_nearest``), kernels loaded,
    # and a face's model caps, all levels at once (``_features_nb.capped_levels``)
    from ._features import ThinFeatureCap, _PointSet, point_caps

    _PointSet(ring).distance_within(q, 0.3)
    ThinFeatureCap(
        lambda x: np.full(len(x), 0.5), point_caps(ring, 0.05 + 0.1 * ring[:, 0] ** 2, 0.5)
    )(q)


#: niceness of the warm-up: it yields the CPU to the run that started it
NICE = 10


def main() -> None:
    try:
        # on a 2-core machine the compile (a minute of CPU) would otherwise slow
        # down the mesh it was started for, which meanwhile runs on the reference
        os.nice(NICE)
    except (AttributeError, OSError):
        pass  # no nice on this platform: compile at normal priority
    try:
        warm_up()
    finally:
        from ._kernels import _lock_path

        try:
            os.remove(_lock_path())
        except OSError:
            pass


if __name__ == "__main__":
    main()
