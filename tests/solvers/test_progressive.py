"""Progressive refinement against a plain-numpy reference shooter."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from radiosity.errors import RadiosityError
from radiosity.solvers import MatrixRows, ambient_term, solve


def reference_shooting(F, R, E, A, shots, selection="energy", omega=1.0):
    """Cohen et al. 1988, written out with dense numpy, one shot at a time."""
    R = np.broadcast_to(R.reshape(len(R), -1), E.reshape(len(E), -1).shape).astype(float)
    B = E.reshape(len(E), -1).astype(float).copy()
    dB = B.copy()
    order = []
    for _ in range(shots):
        key = np.abs(dB).sum(axis=1) * (A if selection == "energy" else 1.0)
        i = int(np.argmax(key))
        order.append(i)
        s = omega * dB[i].copy()
        dB[i] -= s
        col = F[:, i][:, None]             # F_ji for all j
        B += R * col * s
        dB += R * col * s
    return B, dB, order


def system(n, seed, channels=3, density=0.2):
    rng = np.random.default_rng(seed)
    A = rng.uniform(0.2, 3.0, n)
    G = np.triu(rng.random((n, n)) * (rng.random((n, n)) < density), 1)
    G = G + G.T
    F = G / A[:, None]
    F *= 0.95 / F.sum(axis=1).max()
    R = rng.uniform(0.1, 0.9, (n, channels))
    E = np.where(rng.random((n, channels)) < 0.1, rng.uniform(0, 10, (n, channels)), 0.0)
    E[3] = 1.0
    return F, R, E, A


@pytest.mark.parametrize("selection", ["energy", "radiosity"])
@pytest.mark.parametrize("n", [7, 300, 1000])       # 1 block, several blocks, a partial last block
def test_matches_reference_shot_for_shot(n, selection):
    F, R, E, A = system(n, seed=n)
    shots = 150
    B_ref, dB_ref, order = reference_shooting(F, R, E, A, shots, selection)
    for how in ("columns", "rows", "oracle"):
        if how == "oracle":
            sol = solve(MatrixRows(F), R, E, method="progressive", areas=A, selection=selection,
                        max_iterations=shots, callback_every=1, tol=0)
        else:
            sol = solve(sp.csr_matrix(F), R, E, method="progressive", areas=A, selection=selection,
                        max_iterations=shots, reciprocity=how == "rows", tol=0)
        np.testing.assert_allclose(sol.radiosity, B_ref, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(sol.unshot, dB_ref, rtol=1e-9, atol=1e-13)
        assert sol.iterations == shots


def test_shooter_order_follows_selection():
    # Patch 0 has the most unshot radiosity, patch 1 (10x the area) the most
    # unshot energy.
    F = np.full((3, 3), 0.1)
    np.fill_diagonal(F, 0)
    A = np.array([1.0, 10.0, 1.0])
    E = np.array([5.0, 1.0, 0.0])
    R = np.full(3, 0.5)
    for selection, first in (("energy", 1), ("radiosity", 0)):
        sol = solve(F, R, E, method="progressive", areas=A, selection=selection, max_iterations=1)
        # After one shot only the shooter has no unshot radiosity left.
        others = [j for j in range(3) if j != first]
        assert sol.unshot[first] == 0 and np.all(sol.unshot[others] > 0)


def test_unshot_energy_decreases_monotonically_and_stops_at_tol():
    F, R, E, A = system(200, seed=4)
    sol = solve(F, R, E, method="progressive", areas=A, tol=1e-6, callback_every=7)
    res = [h.residual for h in sol.history]
    assert res[0] < 1 and all(b <= a for a, b in zip(res, res[1:]))
    assert sol.converged and res[-1] <= 1e-6 < res[-2]
    u = (A[:, None] * sol.unshot).sum() / (A[:, None] * E).sum()
    assert res[-1] == pytest.approx(u, rel=1e-9)
    assert sol.iterations == sol.history[-1].iteration
    assert [h.rows for h in sol.history] == [h.iteration for h in sol.history]


def test_invariant_gathered_equals_emission_plus_reflected_shot_light():
    F, R, E, A = system(120, seed=5)
    sol = solve(F, R, E, method="progressive", areas=A, max_iterations=77)
    shot = sol.radiosity - sol.unshot
    np.testing.assert_allclose(sol.radiosity, E + R * (F @ shot), rtol=1e-12, atol=1e-14)
    # The residual of B is R F dB exactly.
    r = np.abs(R * (F @ sol.unshot)).max() / np.abs(E).max()
    assert sol.residual == pytest.approx(r, rel=1e-9)


def test_matrix_free_residual_is_an_upper_bound():
    F, R, E, A = system(120, seed=6)
    sol = solve(MatrixRows(F), R, E, method="progressive", areas=A, max_iterations=50)
    true = np.abs(E + R * (F @ sol.radiosity) - sol.radiosity).max() / np.abs(E).max()
    assert true <= sol.residual
    assert sol.residual == pytest.approx(np.abs(sol.unshot).max() / np.abs(E).max())


def test_ambient_formula_and_display():
    F, R, E, A = system(80, seed=7)
    sol = solve(F, R, E, method="progressive", areas=A, max_iterations=10)
    r_avg = (A @ R) / A.sum()
    amb = (A @ sol.unshot) / A.sum() / (1 - r_avg)
    np.testing.assert_allclose(sol.ambient, amb, rtol=1e-12)
    np.testing.assert_allclose(ambient_term(sol.unshot, R, A), amb, rtol=1e-12)
    np.testing.assert_allclose(sol.display_radiosity(), sol.radiosity + R * amb, rtol=1e-12)
    # Converged: the ambient term has vanished.
    done = solve(F, R, E, method="progressive", areas=A, tol=1e-12)
    assert np.abs(done.ambient).max() < 1e-10 * np.abs(E).max()


def test_grey_solution_has_scalar_ambient():
    F, R, E, A = system(30, seed=8, channels=1)
    sol = solve(F, R[:, 0], E[:, 0], method="progressive", areas=A, max_iterations=3)
    assert isinstance(sol.ambient, float)
    assert sol.radiosity.shape == sol.unshot.shape == (30,)
    j = solve(F, R[:, 0], E[:, 0], method="jacobi")
    assert j.ambient == 0 and j.unshot is None
    np.testing.assert_array_equal(j.display_radiosity(), j.radiosity)


def test_overshooting_matches_reference_and_converges():
    F, R, E, A = system(150, seed=9)
    B_ref, dB_ref, _ = reference_shooting(F, R, E, A, 40, omega=1.4)
    sol = solve(F, R, E, method="progressive", areas=A, overshoot=1.4, max_iterations=40, tol=0)
    np.testing.assert_allclose(sol.radiosity, B_ref, rtol=1e-11, atol=1e-13)
    assert (sol.unshot < 0).any()               # shooters overshot
    full = solve(F, R, E, method="progressive", areas=A, overshoot=1.4, tol=1e-12)
    ref = solve(F, R, E, method="direct").radiosity
    np.testing.assert_allclose(full.radiosity, ref, rtol=1e-8)


def test_progressive_many_shots_on_a_large_matrix():
    # speed lives in benchmarks/; here: 5000 shots on n = 20000 run and count right
    rng = np.random.default_rng(1)
    n, k = 20_000, 50
    idx = rng.integers(0, n, (n, k))
    F = sp.csr_matrix((rng.random(n * k) / k * 0.9, idx.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n))
    F.sum_duplicates()
    A = rng.uniform(0.5, 2, n)
    R = rng.uniform(0.2, 0.8, (n, 3))
    E = np.zeros((n, 3))
    E[:100] = 1.0
    solve(F, R, E, method="progressive", areas=A, max_iterations=10)   # compile
    sol = solve(F, R, E, method="progressive", areas=A, max_iterations=5000, tol=0)
    assert sol.iterations == 5000
    assert np.all(np.isfinite(sol.radiosity)) and (sol.radiosity >= 0).all()


def _aliased_rows(seed=3, n=30):
    """Rows of a closed-ish scene whose entries are scattered as a hemicube's are
    (each row keeps its sum, reciprocity A_i F_ij = A_j F_ji no longer holds)."""
    rng = np.random.default_rng(seed)
    A = rng.uniform(0.2, 2.0, n)
    G = rng.uniform(0, 1, (n, n))
    G = G + G.T
    np.fill_diagonal(G, 0)
    F = G / A[:, None]
    F *= 0.9 / F.sum(1, keepdims=True)
    Fp = F * rng.uniform(0.5, 1.5, F.shape)
    Fp *= (F.sum(1) / Fp.sum(1))[:, None]
    return Fp, A


def test_gathering_sweeps_take_matrix_free_shooting_towards_the_rows_solution():
    F, A = _aliased_rows()
    n = F.shape[0]
    R = np.full(n, 0.6)
    E = np.zeros(n)
    E[0] = 1.0
    exact = np.linalg.solve(np.eye(n) - R[:, None] * F, E)
    err = {}
    for g in (0, 2):
        sol = solve(MatrixRows(F), R, E, method="progressive", areas=A, tol=1e-12, gather_sweeps=g)
        assert sol.gather_sweeps == g
        err[g] = np.abs(sol.radiosity - exact).max() / exact.max()
    # shooting by reciprocity solves with A^-1 F^T A, not F: visibly off
    assert err[0] > 0.02
    assert err[2] < 0.2 * err[0]


def test_gathering_sweeps_are_refused_with_a_stored_matrix():
    F, A = _aliased_rows(n=5)
    with pytest.raises(RadiosityError, match="gather_sweeps"):
        solve(F, 0.5, np.ones(5), method="progressive", areas=A, gather_sweeps=1)
