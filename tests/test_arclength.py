"""The speed-table arc length and its inverse (cadquad._arclength) against closed forms."""

import numpy as np
import pytest

from cadquad._arclength import cumulative_length, gauss_params, invert_length


def _parabola_length(u):
    # arc length of (u, u^2) from 0: closed form
    return 0.5 * u * np.sqrt(1 + 4 * u * u) + 0.25 * np.arcsinh(2 * u)


def _speed(u):
    return np.sqrt(1 + 4 * u * u)


@pytest.mark.parametrize("steps", [8, 128, 1000])
def test_length_and_inverse_match_the_closed_form(steps):
    breaks = np.array([0.0, 0.3, 2.0])  # a break, unevenly placed: shares by parameter length
    u, ug = gauss_params(breaks, steps)
    assert u[0] == 0.0 and u[-1] == 2.0 and np.all(np.diff(u) > 0)
    assert 0.3 in u  # the break is a node
    s = cumulative_length(u, _speed(ug))
    assert np.abs(s - _parabola_length(u)).max() < 1e-10
    L = _parabola_length(2.0)
    targets = np.linspace(0.0, L, 57)
    back = invert_length(u, s, _speed(u[:-1]), _speed(u[1:]), targets)
    assert np.all(np.diff(back) > 0)
    # the parameters found have the arc lengths asked for
    tol = 1e-4 if steps == 8 else 1e-8
    assert np.abs(_parabola_length(back) - targets).max() < tol * L


def test_inverse_clamps_outside_the_curve():
    u, ug = gauss_params(np.array([0.0, 1.0]), 16)
    s = cumulative_length(u, _speed(ug))
    out = invert_length(u, s, _speed(u[:-1]), _speed(u[1:]), np.array([-1.0, s[-1] + 1.0]))
    assert out[0] == 0.0 and out[1] == 1.0


def test_a_kink_keeps_each_sides_speed():
    # a polyline in parameter: speed 1 on [0, 1], 3 on [1, 2] (a C0 break at 1)
    def speed(u):
        return np.where(u < 1.0, 1.0, 3.0)

    u, ug = gauss_params(np.array([0.0, 1.0, 2.0]), 4)
    s = cumulative_length(u, speed(ug))
    start, end = speed(u[:-1]), speed(u[1:])
    end[np.flatnonzero(u[1:] == 1.0)] = 1.0  # the left side's speed at the kink
    assert s[-1] == pytest.approx(4.0)
    back = invert_length(u, s, start, end, np.array([0.5, 1.0, 2.5, 4.0]))
    np.testing.assert_allclose(back, [0.5, 1.0, 1.5, 2.0], atol=1e-12)
