"""The objective function of the splitting line, eq. (1)-(10), vectorised.

Every function takes arrays over candidate lines and returns one value per
candidate, so a subdomain's candidates are scored in a handful of numpy
passes. The five criteria (§3.1):

* splitting angles ``phi`` (eq. 2-4) and, for six-node closure, eq. (10);
* structuring index ``sigma`` (eq. 5, Table 1);
* node placement error ``eps`` (eq. 6);
* length ``ell`` (eq. 7-8);
* symmetry ``alpha`` (eq. 9).

Readings of the garbled text, chosen so that ``phi`` is continuous:

* eq. (2) case 3 reads "(α1+α2 > 2π/3) and (φ2 > 2π/3)"; the second sum is
  meant: ``α3 + α4 > 2π/3``.
* ζ (below eq. 4) as printed, ``((α1+α2) - 2π/3) / (π/6)``, runs from -1 to 0
  on [π/2, 2π/3] and makes ``phi`` jump from 1 to ψ at 2π/3. The smooth
  transition the text announces is ``ζ = ((α1+α2) - π/2) / (π/6)``, from 0 at
  π/2 (``phi = 1``, case 1) to 1 at 2π/3 (``phi = ψ``, case 3). With ζ clipped
  to [0, 1] the three cases are one formula, ``phi = 1 - ζ1ζ2 + ζ1ζ2 ψ``,
  which also covers the cases the text leaves out (one sum below π/2 and the
  other above 2π/3 gives ``phi = 1``: never split an acute corner).
* Table 1: inner nodes score by the number of elements that will share them
  (3: 5.6, 4: 4.0, 5: 36, 6: 60, other: 80). A node with interior angle
  ``θ < 2π/3`` scores 100 on the initial boundary and 80 on a subdomain
  boundary (an inner node); an initial-boundary node with ``θ ≥ 2π/3`` scores
  the structured value 4.0. The number of elements at an inner node after
  the split is estimated as its current number of incident mesh edges plus
  the new line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Weights",
    "GENERAL_WEIGHTS",
    "CLOSURE_WEIGHTS_1",
    "CLOSURE_WEIGHTS_2",
    "splitting_angle",
    "closure_angle",
    "structuring_index",
    "node_score",
    "placement_error",
    "length_ratio",
    "symmetry",
]

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class Weights:
    """Weights ``c1..c5`` of eq. (1): angle, structure, placement, length, symmetry."""

    angle: float
    structure: float
    placement: float
    length: float
    symmetry: float


#: §3.1, "based on numerical experiments over a wide range of problems".
GENERAL_WEIGHTS = Weights(0.52, 0.17, 0.00, 0.17, 0.14)
#: Beyond the paper: structure weighted more than angles. Small faces are also
#: meshed with it (``FaceOptions.retry_weights``) and the better valid mesh is
#: kept; on graded domains it often gives both a better worst element and
#: fewer irregular nodes (graded rotated squares: SJ 0.666 -> 0.716,
#: irregular 11.4 % -> 9.5 %), and where it does not, the paper's mesh is kept.
STRUCTURED_WEIGHTS = Weights(0.35, 0.45, 0.00, 0.10, 0.10)
#: §3.2, first and second loop of the six-node closure.
CLOSURE_WEIGHTS_1 = Weights(0.56, 0.33, 0.11, 0.00, 0.00)
CLOSURE_WEIGHTS_2 = Weights(0.60, 0.25, 0.15, 0.00, 0.00)


def splitting_angle(a1, a2, a3, a4):
    """Splitting-angle criterion ``phi`` of eq. (2)-(4), in [0, 1].

    ``a1 + a2`` is the interior angle at the first endpoint, split by the
    line into ``a1`` and ``a2``; ``a3 + a4`` likewise at the second. Zero for
    a line that bisects two angles of at least 2π/3.
    """
    s1 = a1 + a2
    s2 = a3 + a4
    psi = (np.abs(a1 - a2) + np.abs(a3 - a4)) / (s1 + s2)  # eq. (3)
    z1 = np.clip((s1 - np.pi / 2) / (np.pi / 6), 0.0, 1.0)
    z2 = np.clip((s2 - np.pi / 2) / (np.pi / 6), 0.0, 1.0)
    z = z1 * z2
    return (1.0 - z) + z * psi  # eq. (4), which contains eq. (2)'s cases


def closure_angle(a1, a2, a3, a4):
    """Six-node closure angle criterion, eq. (10): deviation of the four angles from π/2."""
    half = np.pi / 2
    return (
        np.abs(np.abs(a1) - half)
        + np.abs(np.abs(a2) - half)
        + np.abs(np.abs(a3) - half)
        + np.abs(np.abs(a4) - half)
    ) / TWO_PI


_INNER_SCORE = np.array([80.0, 80.0, 80.0, 5.6, 4.0, 36.0, 60.0])  # by element count 0..6


def node_score(theta, on_initial, n_elements):
    """Table 1 score ``σ_i`` of a line endpoint.

    Parameters
    ----------
    theta : array
        Interior angle at the node in the current subdomain.
    on_initial : bool array
        The node lies on the initial boundary.
    n_elements : int array
        Estimated number of elements sharing an inner node after the split.
    """
    acute = theta < 2.0 * np.pi / 3.0
    k = np.clip(n_elements, 0, len(_INNER_SCORE))
    last = len(_INNER_SCORE) - 1
    inner = np.where(k <= last, _INNER_SCORE[np.minimum(k, last)], 80.0)
    return np.where(
        on_initial,
        np.where(acute, 100.0, 4.0),
        np.where(acute, 80.0, inner),
    )


def structuring_index(score_i, score_j):
    """Structuring index ``sigma`` of eq. (5), in [0.04, 1]."""
    return (score_i + score_j) / 200.0


def placement_error(nstar, n):
    """Node placement error ``eps`` of eq. (6): ``|n* - n|``."""
    return np.abs(nstar - n)


def length_ratio(length, l_char):
    """Length criterion ``ell`` of eq. (7)-(8): line length over the bounding-box diagonal."""
    return length / l_char


def symmetry(area1, area2):
    """Symmetry criterion ``alpha`` of eq. (9): relative area difference of the two parts."""
    return np.abs(area2 - area1) / (area2 + area1)
