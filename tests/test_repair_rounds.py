"""The pillow-and-smooth repair of _face._pipeline stops when a round does not help."""

import numpy as np
import pytest

from cadquad import _face
from cadquad._errors import MeshingError
from cadquad._sizes import as_size_function


def _square(n):
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    one = np.ones_like(t)
    return np.concatenate(
        [
            np.column_stack([t, 0 * t]),
            np.column_stack([one, t]),
            np.column_stack([1 - t, one]),
            np.column_stack([0 * t, 1 - t]),
        ]
    )


def _run(monkeypatch, bad_after_each_smooth):
    """Pillow rounds on a square whose first ``bad_after_each_smooth[k]`` quads are
    declared invalid after smoothing ``k``; the repair then raises."""
    calls = {"pillow": 0, "smooth": 0}
    real_smooth = _face.smooth_points

    def smooth(*a, **k):
        calls["smooth"] += 1
        return real_smooth(*a, **k)

    def jac(P, quads):
        sj = np.full((len(quads), 4), 0.9)
        k = min(calls["smooth"], len(bad_after_each_smooth)) - 1
        assert bad_after_each_smooth[k] <= len(quads)
        sj[: bad_after_each_smooth[k], 0] = -1.0
        return sj

    def pillow(P, quads, h, fixed, bad):
        calls["pillow"] += 1
        return P, quads, h, fixed

    monkeypatch.setattr(_face, "smooth_points", smooth)
    monkeypatch.setattr(_face, "corner_jacobians", jac)
    monkeypatch.setattr(_face, "pillow", pillow)
    monkeypatch.setattr(_face, "_HOPELESS", 10)  # a tangle of 10 quads is "large" here
    loops = [_square(8)]
    opt = _face.FaceOptions(mapped=False, worst_pass=False, repair_rounds=3)
    with pytest.raises(MeshingError):
        _face._pipeline(loops, 32, as_size_function(0.15), opt, False)
    return calls["pillow"]


def test_a_large_tangle_that_a_round_does_not_reduce_ends_the_repair(monkeypatch):
    assert _run(monkeypatch, [5, 20, 30, 40]) == 1  # more, and over the limit: stop
    assert _run(monkeypatch, [12, 12, 12, 12]) == 1  # no fewer, and over it: stop


def test_small_or_shrinking_tangles_keep_every_round(monkeypatch):
    assert _run(monkeypatch, [2, 5, 8, 9]) == 3  # more, but under the limit: every round
    assert _run(monkeypatch, [30, 25, 20, 15]) == 3  # over it, but fewer each round
