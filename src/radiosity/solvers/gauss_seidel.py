"""Gauss-Seidel iteration: rows use the values already updated in this sweep.

    B_i <- (E_i + R_i (sum_j F_ij B_j - F_ii B_i)) / (1 - R_i F_ii),

in patch order, overwriting ``B`` as it goes, so ``B_j`` for ``j < i`` is
already this sweep's value. It typically needs about half the sweeps of
Jacobi, but the sweep is inherently sequential (one thread).
"""

from __future__ import annotations

from ..jit import njit
from .jacobi import update_rows
from .sweeps import run_sweeps

__all__ = ["solve_gauss_seidel"]


@njit
def _gauss_seidel_sweep(indptr, indices, data, diag, R, E, B, stats, fstate):
    """One in-place Gauss-Seidel sweep over CSR rows, all channels per pass.

    Counters live in ``stats``/``fstate`` (see the Jacobi kernel) so that the
    estimate and the sweep count stay consistent under Ctrl-C.
    """
    n = B.shape[0]
    m = update_rows(0, n, indptr, indices, data, diag, R, E, B, B)
    fstate[0] = m
    stats[0] += 1
    stats[1] += indptr[n]


def _make_sweep(M, diag, B):
    indptr, indices, data = M.indptr, M.indices, M.data

    def sweep(R, E, B, stats, fstate):
        _gauss_seidel_sweep(indptr, indices, data, diag, R, E, B, stats, fstate)

    return sweep


def solve_gauss_seidel(problem, *, tol, max_iterations, callback):
    """Gauss-Seidel sweeps from ``B = 0``; see :func:`radiosity.solvers.solve`."""
    return run_sweeps(problem, _make_sweep, "gauss-seidel", tol, max_iterations, callback)
