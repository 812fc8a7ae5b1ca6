"""Gauss-Seidel iteration: rows use the values already updated in this sweep.

    B_i <- (E_i + R_i (sum_j F_ij B_j - F_ii B_i)) / (1 - R_i F_ii),

in patch order, overwriting ``B`` as it goes, so ``B_j`` for ``j < i`` is
already this sweep's value. It typically needs about half the sweeps of
Jacobi, but the sweep is inherently sequential (one thread).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .sweeps import run_sweeps

__all__ = ["solve_gauss_seidel"]


@njit(cache=True)
def _gauss_seidel_sweep(indptr, indices, data, diag, R, E, B, stats, fstate):
    """One in-place Gauss-Seidel sweep over CSR rows, all channels per pass.

    Counters live in ``stats``/``fstate`` (see the Jacobi kernel) so that the
    estimate and the sweep count stay consistent under Ctrl-C.
    """
    n, c = B.shape
    m = 0.0
    if c == 3:
        for i in range(n):
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                j = indices[p]
                f = data[p]
                a0 += f * B[j, 0]
                a1 += f * B[j, 1]
                a2 += f * B[j, 2]
            d = diag[i]
            v0 = (E[i, 0] + R[i, 0] * (a0 - d * B[i, 0])) / (1.0 - R[i, 0] * d)
            v1 = (E[i, 1] + R[i, 1] * (a1 - d * B[i, 1])) / (1.0 - R[i, 1] * d)
            v2 = (E[i, 2] + R[i, 2] * (a2 - d * B[i, 2])) / (1.0 - R[i, 2] * d)
            m = max(m, abs(v0 - B[i, 0]), abs(v1 - B[i, 1]), abs(v2 - B[i, 2]))
            B[i, 0] = v0
            B[i, 1] = v1
            B[i, 2] = v2
    elif c == 1:
        for i in range(n):
            a0 = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                a0 += data[p] * B[indices[p], 0]
            d = diag[i]
            v0 = (E[i, 0] + R[i, 0] * (a0 - d * B[i, 0])) / (1.0 - R[i, 0] * d)
            m = max(m, abs(v0 - B[i, 0]))
            B[i, 0] = v0
    else:
        acc = np.empty(c)
        for i in range(n):
            acc[:] = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                j = indices[p]
                f = data[p]
                for k in range(c):
                    acc[k] += f * B[j, k]
            d = diag[i]
            for k in range(c):
                v = (E[i, k] + R[i, k] * (acc[k] - d * B[i, k])) / (1.0 - R[i, k] * d)
                m = max(m, abs(v - B[i, k]))
                B[i, k] = v
    fstate[0] = m
    stats[0] += 1
    stats[1] += indptr[n]


def _make_sweep(M, diag, B):
    indptr, indices, data = M.indptr, M.indices, M.data

    def sweep(R, E, B, stats, fstate):
        _gauss_seidel_sweep(indptr, indices, data, diag, R, E, B, stats, fstate)

    return sweep


def solve_gauss_seidel(problem, *, tol, max_iterations, callback):
    """Gauss-Seidel sweeps from ``B = 0``; see :func:`radiosity.solve.solve`."""
    return run_sweeps(problem, _make_sweep, "gauss-seidel", tol, max_iterations, callback)
