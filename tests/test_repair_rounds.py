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
    """Mesh a square whose quads are declared invalid ``bad_after_each_smooth[k]`` times."""
    calls = {"pillow": 0, "smooth": 0}
    real_smooth = _face.smooth_points

    def smooth(*a, **k):
        calls["smooth"] += 1
        return real_smooth(*a, **k)

    def jac(P, quads):
        sj = np.full((len(quads), 4), 0.9)
        k = min(calls["smooth"], len(bad_after_each_smooth)) - 1
        sj[: min(bad_after_each_smooth[k], len(quads)), 0] = -1.0
        return sj

    def pillow(P, quads, h, fixed, bad):
        calls["pillow"] += 1
        return P, quads, h, fixed

    monkeypatch.setattr(_face, "smooth_points", smooth)
    monkeypatch.setattr(_face, "corner_jacobians", jac)
    monkeypatch.setattr(_face, "pillow", pillow)
    loops = [_square(6)]
    opt = _face.FaceOptions(mapped=False, worst_pass=False, repair_rounds=3)
    with pytest.raises(MeshingError):
        _face._pipeline(loops, 24, as_size_function(0.2), opt, False)
    return calls["pillow"]


def test_a_round_that_does_not_reduce_the_invalid_quads_ends_the_repair(monkeypatch):
    assert _run(monkeypatch, [4, 9, 20, 40]) == 1  # worse after the first round: stop


def test_rounds_go_on_while_they_help(monkeypatch):
    assert _run(monkeypatch, [8, 4, 2, 1]) == 3  # better each round: all rounds
