"""One matrix per channel: the channels do not couple, so the stacked solve is the
three single-channel solves."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from radiosity.solvers import solve
from radiosity.solvers.channels import solve_channels


def _problem(n=12, seed=3):
    rng = np.random.default_rng(seed)
    mats = []
    for c in range(3):
        F = rng.random((n, n)) * (rng.random((n, n)) < 0.6)
        np.fill_diagonal(F, 0.0)
        F /= F.sum(axis=1, keepdims=True) * (1.0 + 0.1 * c)     # rows below 1
        mats.append(sp.csr_matrix(F.astype(np.float32)))
    rho = rng.uniform(0.2, 0.8, (n, 3))
    emit = np.zeros((n, 3))
    emit[:2] = rng.uniform(1, 5, (2, 3))
    return mats, rho, emit, rng.uniform(0.5, 2.0, n)


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "progressive", "direct"])
def test_the_stacked_solve_is_each_channel_solved_with_its_own_matrix(method):
    mats, rho, emit, areas = _problem()
    seen = []
    sol = solve_channels(mats, rho, emit, areas=areas, method=method, tol=1e-12,
                         callback=lambda s: seen.append(s.radiosity.shape))
    for c in range(3):
        one = solve(mats[c], rho[:, c], emit[:, c], areas=areas, method=method, tol=1e-12)
        np.testing.assert_allclose(sol.radiosity[:, c], one.radiosity, rtol=1e-8, atol=1e-12)
    assert sol.radiosity.shape == (12, 3)
    assert seen and set(seen) == {(12, 3)}
