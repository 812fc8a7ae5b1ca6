"""Jacobi iteration: every row gathers from the whole previous estimate.

Splitting ``(I - R F) B = E`` into its diagonal and the rest gives

    B_i^(k+1) = (E_i + R_i (sum_j F_ij B_j^(k) - F_ii B_i^(k))) / (1 - R_i F_ii),

which for planar patches (``F_ii = 0``) is the plain fixed-point iteration
``B^(k+1) = E + R F B^(k)``: starting from ``B = 0``, estimate ``k`` holds the
light after ``k - 1`` bounces. Rows are independent, so the sweep runs in
parallel over blocks of rows; each row is summed in a fixed order, so the
result does not depend on the number of threads.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ..jit import njit
from .sweeps import run_sweeps

__all__ = ["solve_jacobi"]

# Enough blocks to balance rows of unequal length over the threads, few
# enough that the per-block overhead is nothing.
_BLOCKS = 256
# Below this many multiply-adds per sweep, waking the thread pool costs more
# than it saves.
PARALLEL_MIN_WORK = 200_000


@njit
def update_rows(lo, hi, indptr, indices, data, diag, R, E, B, out):
    """Rows lo..hi-1 of a sweep into ``out``; returns max|new - old|.

    With ``out`` a separate array this is Jacobi. With ``out is B`` each row
    reads the rows already updated in this sweep, which is Gauss-Seidel: row
    i's own old value is read before it is overwritten, so both share this body.
    """
    c = B.shape[1]
    m = 0.0
    if c == 3:
        for i in range(lo, hi):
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
            out[i, 0] = v0
            out[i, 1] = v1
            out[i, 2] = v2
    elif c == 1:
        for i in range(lo, hi):
            a0 = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                a0 += data[p] * B[indices[p], 0]
            d = diag[i]
            v0 = (E[i, 0] + R[i, 0] * (a0 - d * B[i, 0])) / (1.0 - R[i, 0] * d)
            m = max(m, abs(v0 - B[i, 0]))
            out[i, 0] = v0
    else:
        acc = np.empty(c)
        for i in range(lo, hi):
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
                out[i, k] = v
    return m


@njit(parallel=True)
def _jacobi_sweep_parallel(indptr, indices, data, diag, R, E, B, out, stats, fstate):
    """One Jacobi sweep over CSR rows, in parallel blocks; B updated in place.

    stats[0] (sweeps) and stats[1] (entries processed) are advanced and
    fstate[0] set to max|B_new - B_old| here, inside compiled code, so that a
    Ctrl-C (which Python only sees after the call returns) always finds the
    estimate and the counters in step.
    """
    n, c = B.shape
    nb = min(n, _BLOCKS)
    changes = np.zeros(max(nb, 1))
    for t in prange(nb):
        changes[t] = update_rows((t * n) // nb, ((t + 1) * n) // nb,
                                  indptr, indices, data, diag, R, E, B, out)
    for i in prange(n):
        for k in range(c):
            B[i, k] = out[i, k]
    fstate[0] = changes.max()
    stats[0] += 1
    stats[1] += indptr[n]


@njit
def _jacobi_sweep_serial(indptr, indices, data, diag, R, E, B, out, stats, fstate):
    """The same sweep on one thread (small problems: no thread start-up)."""
    n = B.shape[0]
    m = update_rows(0, n, indptr, indices, data, diag, R, E, B, out)
    B[:, :] = out
    fstate[0] = m
    stats[0] += 1
    stats[1] += indptr[n]


def solve_jacobi(problem, *, tol, max_iterations, callback):
    """Jacobi sweeps from ``B = 0``; see :func:`radiosity.solvers.solve`."""
    return run_sweeps(problem, _make_sweep, "jacobi", tol, max_iterations, callback)


def _make_sweep(M, diag, B):
    out = np.empty_like(B)
    indptr, indices, data = M.indptr, M.indices, M.data
    kernel = _jacobi_sweep_parallel if M.nnz * B.shape[1] >= PARALLEL_MIN_WORK else _jacobi_sweep_serial

    def sweep(R, E, B, stats, fstate):
        kernel(indptr, indices, data, diag, R, E, B, out, stats, fstate)

    return sweep
