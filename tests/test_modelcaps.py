"""ModelCaps: the capped size equals the brute-force minimum over every cap."""

import numpy as np
import pytest

from cadquad._modelcaps import _CELL_WORK, ModelCaps


def _brute(base, P, C, X, rate=0.5):
    d = np.linalg.norm(X[:, None, :] - P[None, :, :], axis=2)
    return np.minimum(base(X), (C[None, :] + rate * d).min(1))


@pytest.mark.parametrize("n_points", [50, 40_000])  # below and above the binning threshold
def test_capped_size_is_the_minimum_over_all_caps(n_points):
    rng = np.random.default_rng(3)
    P = rng.uniform(0, 100, (120, 3))
    C = rng.uniform(0.1, 3.0, len(P))
    X = rng.uniform(0, 100, (n_points, 3))
    X[:10] = P[:10]  # on a cap: its own value there

    def base(x):
        return 3.0 + 0.01 * x[:, 0]  # at most h_max = 4 in the box

    assert (n_points * len(P) > _CELL_WORK) == (n_points > 1000)
    got = ModelCaps(base, P, C, 4.0)(X)
    want = _brute(base, P, C, X)
    # distances come from |q|^2 + |p|^2 - 2 q.p: on a cap, sqrt of a rounding error of |q|^2
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-6)
    assert np.allclose(got[:10], np.minimum(C[:10], base(X[:10])), atol=1e-6)
    assert (got < base(X)).any() and (got == base(X)).any()  # caps both bite and do not
