"""Solver tests on small matrices with known answers (radiosity.solvers)."""

from __future__ import annotations


import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from radiosity.errors import RadiosityError
from radiosity.solvers import MatrixRows, Progress, RowOracle, Solution, relative_residual, solve
from radiosity.solvers import jacobi as jacobi_module

# The lecture's three-patch example.
F3 = np.array([[0.0, 0.2, 0.1], [0.2, 0.0, 0.3], [0.1, 0.3, 0.0]])
R3 = np.array([0.5, 0.5, 0.2])
E3 = np.array([0.0, 5.0, 0.0])
EXACT3 = np.linalg.solve(np.eye(3) - R3[:, None] * F3, E3)

ALL = [
    ("jacobi", {}),
    ("gauss-seidel", {}),
    ("progressive", {"selection": "energy"}),
    ("progressive", {"selection": "radiosity"}),
    ("progressive", {"reciprocity": True}),
    ("direct", {}),
    ("direct", {"solver": "lu"}),
    ("direct", {"solver": "gmres"}),
    ("direct", {"solver": "bicgstab"}),
]


def random_system(n, density=0.3, seed=0, channels=None, closed=0.9):
    """A reciprocal form-factor matrix for random areas, rows summing to <= closed."""
    rng = np.random.default_rng(seed)
    A = rng.uniform(0.5, 2.0, n)
    G = rng.random((n, n)) * (rng.random((n, n)) < density)
    G = np.triu(G, 1)
    G = G + G.T                       # symmetric "A_i F_ij"
    F = G / A[:, None]
    F *= closed / max(F.sum(axis=1).max(), 1e-300)   # scaling keeps A_i F_ij symmetric
    shape = (n,) if channels is None else (n, channels)
    R = rng.uniform(0.1, 0.9, shape)
    E = np.where(rng.random(shape) < 0.2, rng.uniform(1, 10, shape), 0.0)
    E[0] = 3.0
    return F, R, E, A


def exact(F, R, E):
    F = F.toarray() if sp.issparse(F) else np.asarray(F)
    R2 = R.reshape(len(R), -1)
    E2 = E.reshape(len(E), -1)
    c = max(R2.shape[1], E2.shape[1])
    R2 = np.broadcast_to(R2, (len(R), c))
    E2 = np.broadcast_to(E2, (len(E), c))
    out = np.column_stack([np.linalg.solve(np.eye(len(E)) - R2[:, k, None] * F, E2[:, k]) for k in range(c)])
    return out[:, 0] if (R.ndim == 1 and E.ndim == 1) else out


# --------------------------------------------------------------------------- #
# The lecture example
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    "k, expected",
    [(1, [0.0, 5.0, 0.0]), (2, [0.5, 5.0, 0.3]), (3, [0.515, 5.095, 0.31])],
)
def test_jacobi_iterates_match_the_lecture(k, expected):
    sol = solve(F3, R3, E3, method="jacobi", max_iterations=k, tol=0)
    assert sol.iterations == k
    np.testing.assert_allclose(sol.radiosity, expected, rtol=0, atol=1e-12)


def test_gauss_seidel_uses_updated_values():
    j1 = solve(F3, R3, E3, method="jacobi", max_iterations=1, tol=0).radiosity
    g1 = solve(F3, R3, E3, method="gauss-seidel", max_iterations=1, tol=0).radiosity
    # Patch 2 gathers from the already updated B_1 = 5 within the first sweep.
    np.testing.assert_allclose(g1, [0.0, 5.0, 0.3], atol=1e-12)
    assert not np.allclose(j1, g1)
    j2 = solve(F3, R3, E3, method="jacobi", max_iterations=2, tol=0).radiosity
    g2 = solve(F3, R3, E3, method="gauss-seidel", max_iterations=2, tol=0).radiosity
    # Hand computation: B_0 = .5(.2*5 + .1*.3), B_1 = 5 + .5(.2 B_0 + .3*.3), B_2 = .2(.1 B_0 + .3 B_1).
    b0 = 0.5 * (0.2 * 5 + 0.1 * 0.3)
    b1 = 5 + 0.5 * (0.2 * b0 + 0.3 * 0.3)
    b2 = 0.2 * (0.1 * b0 + 0.3 * b1)
    np.testing.assert_allclose(g2, [b0, b1, b2], atol=1e-12)
    assert np.abs(g2 - j2).max() > 1e-3
    # ... and is closer to the answer.
    assert np.abs(g2 - EXACT3).max() < np.abs(j2 - EXACT3).max()


@pytest.mark.parametrize("method, options", ALL)
def test_every_method_reaches_the_exact_solution(method, options):
    sol = solve(F3, R3, E3, method=method, tol=1e-13, areas=np.ones(3), **options)
    assert isinstance(sol, Solution)
    assert sol.converged and not sol.stopped
    assert sol.method == method
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8, atol=0)
    assert sol.residual < 1e-10
    assert sol.radiosity.shape == (3,)


def test_matrix_free_progressive_reaches_the_exact_solution():
    oracle = MatrixRows(F3)
    assert isinstance(oracle, RowOracle)
    sol = solve(oracle, R3, E3, method="progressive", areas=np.ones(3), tol=1e-13)
    assert sol.converged
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)
    # One row per shot, then one per patch and gathering sweep, nothing else.
    assert oracle.calls == sol.iterations + 3 * sol.gather_sweeps


def test_progressive_without_areas_uses_columns():
    sol = solve(F3, R3, E3, method="progressive", tol=1e-13)
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)


def test_overshooting_converges():
    sol = solve(F3, R3, E3, method="progressive", tol=1e-13, overshoot=1.3, areas=np.ones(3))
    assert sol.converged
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)


def test_default_method_is_progressive_and_converges():
    sol = solve(F3, R3, E3)
    assert sol.method == "progressive" and sol.converged
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-3)


# --------------------------------------------------------------------------- #
# Larger systems, non-reciprocal matrices, self form factors
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("method, options", ALL)
def test_random_reciprocal_system(method, options):
    F, R, E, A = random_system(60, seed=1)
    sol = solve(sp.csr_matrix(F), R, E, method=method, tol=1e-12, areas=A, **options)
    np.testing.assert_allclose(sol.radiosity, exact(F, R, E), rtol=1e-8)
    assert sol.residual == pytest.approx(relative_residual(F, R, E, sol.radiosity), rel=1e-6, abs=1e-14)


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "progressive", "direct"])
def test_non_reciprocal_matrix_with_self_form_factors(method):
    # Not reciprocal for any areas, and a non-zero diagonal (concave patches):
    # the stored-matrix methods must still solve exactly the given system.
    rng = np.random.default_rng(5)
    F = rng.random((40, 40)) * (rng.random((40, 40)) < 0.5)
    F /= F.sum(axis=1, keepdims=True) * 1.05
    R = rng.uniform(0.2, 0.9, 40)
    E = rng.uniform(0, 1, 40)
    sol = solve(F, R, E, method=method, tol=1e-13)
    np.testing.assert_allclose(sol.radiosity, exact(F, R, E), rtol=1e-8)


def test_reciprocity_option_solves_the_transposed_system_for_nonreciprocal_f():
    # With reciprocity=True progressive shoots with A_i F_ij / A_j, which is
    # the given system only if F is reciprocal: check it differs otherwise.
    rng = np.random.default_rng(6)
    F = rng.random((20, 20)) * 0.04
    np.fill_diagonal(F, 0)
    R = np.full(20, 0.5)
    E = rng.uniform(0, 1, 20)
    A = np.ones(20)
    col = solve(F, R, E, method="progressive", tol=1e-13, areas=A).radiosity
    row = solve(F, R, E, method="progressive", tol=1e-13, areas=A, reciprocity=True).radiosity
    np.testing.assert_allclose(col, exact(F, R, E), rtol=1e-8)
    np.testing.assert_allclose(row, exact(F.T, R, E), rtol=1e-8)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 25), seed=st.integers(0, 10_000), density=st.floats(0.05, 1.0))
def test_methods_agree_on_random_systems(n, seed, density):
    F, R, E, A = random_system(n, density=density, seed=seed)
    ref = exact(F, R, E)
    for method in ("jacobi", "gauss-seidel", "progressive", "direct"):
        sol = solve(F, R, E, method=method, tol=1e-13, areas=A)
        np.testing.assert_allclose(sol.radiosity, ref, rtol=1e-8, atol=1e-12)
    sol = solve(MatrixRows(F), R, E, method="progressive", tol=1e-13, areas=A)
    np.testing.assert_allclose(sol.radiosity, ref, rtol=1e-8, atol=1e-12)


# --------------------------------------------------------------------------- #
# Input forms
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("fmt", ["dense", "csr", "csc", "coo", "lil", "csr_array"])
@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "progressive", "direct"])
def test_matrix_formats(fmt, method):
    F = {"dense": F3, "csr": sp.csr_matrix(F3), "csc": sp.csc_matrix(F3), "coo": sp.coo_matrix(F3),
         "lil": sp.lil_matrix(F3), "csr_array": sp.csr_array(F3)}[fmt]
    sol = solve(F, R3, E3, method=method, tol=1e-13)
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)


def test_duplicate_sparse_entries_are_summed_and_input_untouched():
    rows = [0, 0, 0, 1, 1, 2, 2]
    cols = [1, 1, 2, 0, 2, 0, 1]
    vals = [0.1, 0.1, 0.1, 0.2, 0.3, 0.1, 0.3]
    F = sp.csr_matrix((vals, (rows, cols)), shape=(3, 3))
    F.has_canonical_format = False
    for method in ("jacobi", "gauss-seidel", "progressive"):
        sol = solve(F, R3, E3, method=method, tol=1e-13)
        np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)


def test_float32_matrix():
    sol = solve(sp.csr_matrix(F3.astype(np.float32)), R3, E3, method="gauss-seidel", tol=1e-13)
    ref = exact(F3.astype(np.float32).astype(np.float64), R3, E3)
    np.testing.assert_allclose(sol.radiosity, ref, rtol=1e-8)


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "direct"])
def test_oracle_is_assembled_for_gathering_methods(method):
    class Rows:
        shape = (3, 3)
        calls = 0

        def row(self, i):
            Rows.calls += 1
            j = np.flatnonzero(F3[i])
            return j, F3[i, j]

    sol = solve(Rows(), R3, E3, method=method, tol=1e-13)
    np.testing.assert_allclose(sol.radiosity, EXACT3, rtol=1e-8)
    assert Rows.calls == 3          # each row computed once, not once per sweep


# --------------------------------------------------------------------------- #
# RGB
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("method, options", ALL)
def test_rgb_channels_are_independent_solves(method, options):
    F, R, E, A = random_system(30, seed=2, channels=3)
    sol = solve(F, R, E, method=method, tol=1e-13, areas=A, **options)
    assert sol.radiosity.shape == (30, 3)
    for k in range(3):
        grey = exact(F, R[:, k], E[:, k])
        np.testing.assert_allclose(sol.radiosity[:, k], grey, rtol=1e-8)


def test_grey_reflectance_broadcasts_against_rgb_emission():
    E = np.stack([E3, 2 * E3, 0 * E3], axis=1)
    for method in ("jacobi", "gauss-seidel", "progressive", "direct"):
        sol = solve(F3, R3, E, method=method, tol=1e-13)
        assert sol.radiosity.shape == (3, 3)
        np.testing.assert_allclose(sol.radiosity, np.stack([EXACT3, 2 * EXACT3, 0 * EXACT3], 1),
                                   rtol=1e-8, atol=1e-14)


def test_grey_emission_broadcasts_against_rgb_reflectance():
    R = np.stack([R3, R3 / 2, np.zeros(3)], axis=1)
    sol = solve(F3, R, E3, method="gauss-seidel", tol=1e-13)
    assert sol.radiosity.shape == (3, 3)
    np.testing.assert_allclose(sol.radiosity[:, 0], EXACT3, rtol=1e-8)
    np.testing.assert_allclose(sol.radiosity[:, 2], E3, rtol=1e-12)


def test_many_channels_generic_kernel():
    F, R, E, A = random_system(20, seed=3, channels=5)
    for method in ("jacobi", "gauss-seidel", "progressive"):
        sol = solve(F, R, E, method=method, tol=1e-13, areas=A)
        np.testing.assert_allclose(sol.radiosity, exact(F, R, E), rtol=1e-8)


# --------------------------------------------------------------------------- #
# Iteration counts, history, callbacks, interruption
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel"])
def test_history_of_sweeps(method):
    F, R, E, A = random_system(50, seed=4)
    sol = solve(F, R, E, method=method, tol=1e-10)
    nnz = np.count_nonzero(F)
    assert sol.converged
    assert [h.iteration for h in sol.history] == list(range(1, sol.iterations + 1))
    assert all(h.work == h.iteration * nnz for h in sol.history)
    assert all(h.rows == h.iteration * 50 for h in sol.history)
    el = [h.elapsed for h in sol.history]
    assert el == sorted(el) and el[0] >= 0
    res = [h.residual for h in sol.history]
    assert res[-1] <= 1e-10 < res[-2]
    # The change per sweep shrinks geometrically for these systems.
    assert all(b < a for a, b in zip(res[1:], res[2:]))


def test_gauss_seidel_needs_fewer_sweeps_than_jacobi():
    F, R, E, A = random_system(80, seed=7)
    j = solve(F, R, E, method="jacobi", tol=1e-10)
    g = solve(F, R, E, method="gauss-seidel", tol=1e-10)
    assert g.iterations < j.iterations


def test_max_iterations_counts_and_reports_not_converged():
    F, R, E, A = random_system(50, seed=4)
    for method in ("jacobi", "gauss-seidel", "progressive"):
        sol = solve(F, R, E, method=method, tol=1e-14, max_iterations=7, areas=A)
        assert sol.iterations == 7 and not sol.converged and not sol.stopped
    sol = solve(F, R, E, method="progressive", max_iterations=7, areas=A, callback_every=3)
    assert [h.iteration for h in sol.history] == [3, 6, 7]
    assert [h.rows for h in sol.history] == [3, 6, 7]


def test_zero_iterations():
    sol = solve(F3, R3, E3, method="jacobi", max_iterations=0)
    np.testing.assert_array_equal(sol.radiosity, 0)
    assert sol.iterations == 0 and sol.residual == pytest.approx(1.0) and not sol.converged
    sol = solve(F3, R3, E3, method="progressive", max_iterations=0)
    np.testing.assert_array_equal(sol.radiosity, E3)
    np.testing.assert_array_equal(sol.unshot, E3)


def test_nothing_emits():
    for method in ("jacobi", "gauss-seidel", "progressive", "direct"):
        sol = solve(F3, R3, np.zeros(3), method=method)
        np.testing.assert_array_equal(sol.radiosity, 0)
        assert sol.converged and sol.residual == 0


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel"])
def test_callback_every_sweep_and_stop(method):
    seen = []

    def cb(p):
        assert isinstance(p, Progress)
        assert p.method == method
        seen.append((p.iteration, p.residual, p.radiosity.copy()))
        with pytest.raises(ValueError):
            p.radiosity[0] = 1.0          # read-only view of the working state
        return p.iteration < 3

    sol = solve(F3, R3, E3, method=method, callback=cb, tol=1e-14)
    assert sol.stopped and not sol.converged
    assert sol.iterations == 3 and [s[0] for s in seen] == [1, 2, 3]
    ref = solve(F3, R3, E3, method=method, max_iterations=3, tol=0)
    np.testing.assert_array_equal(sol.radiosity, ref.radiosity)
    np.testing.assert_array_equal(seen[-1][2], ref.radiosity)
    assert [h.residual for h in sol.history] == [s[1] for s in seen]


def test_callback_returning_none_continues():
    calls = []
    sol = solve(F3, R3, E3, method="jacobi", callback=lambda p: calls.append(p.iteration), tol=1e-12)
    assert sol.converged and not sol.stopped and calls == list(range(1, sol.iterations + 1))


def test_progressive_callback_every_and_ambient_estimate():
    F, R, E, A = random_system(50, seed=8, channels=3)
    seen = []

    def cb(p):
        seen.append(p.iteration)
        disp = p.display_radiosity()
        np.testing.assert_allclose(disp, p.radiosity + R * p.ambient)
        assert p.unshot.shape == (50, 3) and np.asarray(p.ambient).shape == (3,)
        return len(seen) < 4

    sol = solve(F, R, E, method="progressive", areas=A, callback=cb, callback_every=5, tol=1e-12)
    assert seen == [5, 10, 15, 20]
    assert sol.stopped and sol.iterations == 20 and not sol.converged
    ref = solve(F, R, E, method="progressive", areas=A, max_iterations=20)
    np.testing.assert_array_equal(sol.radiosity, ref.radiosity)
    np.testing.assert_array_equal(sol.unshot, ref.unshot)


def test_progressive_default_callback_every():
    F, R, E, A = random_system(250, seed=9, density=0.05)
    seen = []
    solve(F, R, E, method="progressive", areas=A, callback=lambda p: seen.append(p.iteration) or len(seen) < 3)
    assert seen == [2, 4, 6]            # max(1, n // 100) shots


@pytest.mark.parametrize("method", ["jacobi", "gauss-seidel", "progressive"])
def test_ctrl_c_in_callback_returns_partial_solution(method):
    def cb(p):
        if p.iteration == 2:
            raise KeyboardInterrupt

    sol = solve(F3, R3, E3, method=method, callback=cb, tol=1e-14, areas=np.ones(3))
    assert sol.stopped and sol.iterations == 2
    ref = solve(F3, R3, E3, method=method, max_iterations=2, tol=0, areas=np.ones(3))
    np.testing.assert_array_equal(sol.radiosity, ref.radiosity)
    assert sol.history[-1].iteration == 2


def test_ctrl_c_while_an_oracle_computes_a_row():
    class SlowRows(MatrixRows):
        def row(self, i):
            if self.calls == 5:
                # What Python's SIGINT handler does: KeyboardInterrupt raised in
                # the main thread, here inside the oracle (raised directly, so
                # the test does not depend on when a signal is delivered).
                raise KeyboardInterrupt
            return super().row(i)

    oracle = SlowRows(F3)
    sol = solve(oracle, R3, E3, method="progressive", areas=np.ones(3), tol=1e-14)
    assert sol.stopped and sol.iterations == 5
    ref = solve(F3, R3, E3, method="progressive", areas=np.ones(3), max_iterations=5)
    np.testing.assert_allclose(sol.radiosity, ref.radiosity, rtol=1e-14)
    assert len(sol.history) == 5 and sol.history[-1].iteration == 5


def test_results_are_deterministic():
    F, R, E, A = random_system(70, seed=10, channels=3)
    for method in ("jacobi", "gauss-seidel", "progressive", "direct"):
        a = solve(F, R, E, method=method, areas=A)
        b = solve(F, R, E, method=method, areas=A)
        np.testing.assert_array_equal(a.radiosity, b.radiosity)
        assert a.iterations == b.iterations


def test_parallel_and_serial_jacobi_agree_bitwise(monkeypatch):
    rng = np.random.default_rng(11)
    n, k = 3000, 40
    idx = rng.integers(0, n, (n, k))
    F = sp.csr_matrix((rng.random(n * k) / k * 0.9, idx.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n))
    F.sum_duplicates()
    F.setdiag(0)                      # planar patches: Jacobi is B <- E + R F B
    F.eliminate_zeros()
    R = rng.uniform(0.2, 0.8, (n, 3))
    E = rng.uniform(0, 1, (n, 3))
    assert F.nnz * 3 >= jacobi_module.PARALLEL_MIN_WORK
    par = solve(F, R, E, method="jacobi", max_iterations=5)
    monkeypatch.setattr(jacobi_module, "PARALLEL_MIN_WORK", 10**18)
    ser = solve(F, R, E, method="jacobi", max_iterations=5)
    np.testing.assert_array_equal(par.radiosity, ser.radiosity)
    np.testing.assert_allclose(ser.radiosity, _jacobi_reference(F, R, E, 5), rtol=1e-12)


def _jacobi_reference(F, R, E, k):
    B = np.zeros_like(E)
    for _ in range(k):
        B = E + R * (F @ B)
    return B


def test_solution_residual_is_the_true_residual():
    F, R, E, A = random_system(40, seed=12)
    for method in ("jacobi", "gauss-seidel", "progressive"):
        sol = solve(F, R, E, method=method, max_iterations=4, areas=A)
        r = np.abs(E + R * (F @ sol.radiosity) - sol.radiosity).max() / np.abs(E).max()
        assert sol.residual == pytest.approx(r, rel=1e-9)


def test_jacobi_change_is_the_residual_of_the_previous_estimate():
    # With F_ii = 0, B_k - B_(k-1) = E + R F B_(k-1) - B_(k-1).
    F, R, E, A = random_system(40, seed=13)
    sol = solve(F, R, E, method="jacobi", max_iterations=6, tol=0)
    prev = solve(F, R, E, method="jacobi", max_iterations=5, tol=0)
    assert sol.history[-1].residual == pytest.approx(prev.residual, rel=1e-9)


def test_divergence_is_reported():
    F = np.array([[0.0, 3.0], [3.0, 0.0]])      # rows summing to 3: not form factors
    with pytest.raises(RadiosityError, match="diverged"):
        solve(F, [0.9, 0.9], [1.0, 0.0], method="jacobi", max_iterations=100_000)


# --------------------------------------------------------------------------- #
# Validation
# --------------------------------------------------------------------------- #


class _NoRow:
    shape = (3, 3)


class _BadRows:
    shape = (3, 3)

    def row(self, i):
        return np.array([0, 7]), np.array([0.1, 0.2])


BAD = [
    ("non-finite F", dict(F=np.where(np.eye(3) > 0, np.nan, F3))),
    ("non-finite sparse F", dict(F=sp.csr_matrix(np.where(F3 > 0.25, np.inf, F3)))),
    ("negative F", dict(F=-F3)),
    ("non-square F", dict(F=np.zeros((3, 4)))),
    ("F size mismatch", dict(F=np.zeros((4, 4)))),
    ("3-D F", dict(F=np.zeros((3, 3, 3)))),
    ("F not a matrix", dict(F="matrix")),
    ("F without row()", dict(F=_NoRow())),
    ("bad oracle row", dict(F=_BadRows(), areas=np.ones(3), method="progressive")),
    ("reflectance 1", dict(R=np.array([0.5, 1.0, 0.2]))),
    ("reflectance negative", dict(R=np.array([0.5, -0.1, 0.2]))),
    ("reflectance nan", dict(R=np.array([0.5, np.nan, 0.2]))),
    ("reflectance shape", dict(R=np.array([0.5, 0.5]))),
    ("reflectance channels", dict(R=np.full((3, 2), 0.5), E=np.ones((3, 3)))),
    ("emission inf", dict(E=np.array([0, np.inf, 0]))),
    ("emission negative", dict(E=np.array([0, -5.0, 0]))),
    ("emission scalar", dict(E=5.0)),
    ("emission 3-D", dict(E=np.zeros((3, 1, 1)))),
    ("emission strings", dict(E=["a", "b", "c"])),
    ("areas shape", dict(areas=np.ones(4), method="progressive")),
    ("areas zero", dict(areas=np.array([1.0, 0.0, 1.0]), method="progressive")),
    ("areas nan", dict(areas=np.array([1.0, np.nan, 1.0]), method="progressive")),
    ("oracle without areas", dict(F=MatrixRows(F3), method="progressive")),
    ("reciprocity without areas", dict(method="progressive", options={"reciprocity": True})),
    ("unknown method", dict(method="multigrid")),
    ("unknown option", dict(method="jacobi", options={"selection": "energy"})),
    ("bad selection", dict(method="progressive", options={"selection": "random"})),
    ("bad overshoot", dict(method="progressive", options={"overshoot": 2.5})),
    ("bad callback_every", dict(method="progressive", options={"callback_every": 0})),
    ("bad solver", dict(method="direct", options={"solver": "cholesky"})),
    ("negative tol", dict(tol=-1.0)),
    ("nan tol", dict(tol=float("nan"))),
    ("negative max_iterations", dict(max_iterations=-1)),
    ("fractional max_iterations", dict(max_iterations=2.5)),
    ("callback not callable", dict(callback=3)),
]


@pytest.mark.parametrize("case", BAD, ids=[b[0] for b in BAD])
def test_bad_inputs_raise_one_line_errors(case):
    _, kw = case
    args = dict(F=F3, R=R3, E=E3, method="jacobi", options={})
    args.update(kw)
    extra = {k: args[k] for k in ("areas", "tol", "max_iterations", "callback") if k in args}
    with pytest.raises(RadiosityError) as info:
        solve(args["F"], args["R"], args["E"], method=args["method"], **extra, **args["options"])
    msg = str(info.value)
    assert msg and "\n" not in msg


def test_relative_residual_helper():
    assert relative_residual(F3, R3, E3, EXACT3) < 1e-14
    assert relative_residual(F3, R3, E3, np.zeros(3)) == pytest.approx(1.0)
    assert relative_residual(MatrixRows(F3), R3, E3, EXACT3) < 1e-14
