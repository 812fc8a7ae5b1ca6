"""Reference solution of ``(I - diag(R) F) B = E``, one system per channel.

Three inner solvers:

``"dense"``
    LAPACK on the dense matrix (``numpy.linalg.solve``): exact to rounding,
    O(n^3) time and O(n^2) memory; the default up to n = 2000.
``"lu"``
    Sparse LU (SuperLU, ``scipy.sparse.linalg.splu``): exact, but form-factor
    matrices fill in badly, so only for genuinely sparse F.
``"gmres"`` / ``"bicgstab"``
    Krylov iteration on the operator ``x -> x - R * (F @ x)`` (no copy of F),
    stopping at relative L2 residual ``tol`` per channel; the default for
    large n. ``I - R F`` has its spectrum in a disc of radius < 1 around 1, so
    these converge in a few dozen iterations.

Channels with identical reflectance share one factorisation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from radiosity.errors import RadiosityError

from .base import Clock, Problem, Progress, Record, Solution, true_residual

__all__ = ["solve_direct", "INNER_SOLVERS"]

INNER_SOLVERS = ("auto", "dense", "lu", "gmres", "bicgstab")
DENSE_LIMIT = 2000
#: Default relative L2 tolerance for the Krylov inner solvers.
KRYLOV_TOL = 1e-10


def _groups(R: np.ndarray) -> list[list[int]]:
    """Channel indices grouped by identical reflectance columns."""
    groups: list[list[int]] = []
    for k in range(R.shape[1]):
        for g in groups:
            if np.array_equal(R[:, g[0]], R[:, k]):
                g.append(k)
                break
        else:
            groups.append([k])
    return groups


def solve_direct(problem: Problem, *, tol, max_iterations, callback, solver="auto") -> Solution:
    """Direct or Krylov solve; see :func:`radiosity.solvers.solve`."""
    clock = Clock()
    if solver not in INNER_SOLVERS:
        raise RadiosityError(f"solver must be one of {', '.join(INNER_SOLVERS)}, got {solver!r}")
    n, c = problem.n, problem.c
    rows = n if problem.matrix is None else 0
    M = problem.csr()
    if solver == "auto":
        solver = "dense" if n <= DENSE_LIMIT else "gmres"
    import scipy.sparse.linalg as spla       # costly import (SuperLU, Krylov): only this solver

    R, E = problem.R, problem.E
    B = np.zeros((n, c))
    iterations = 0
    converged = True
    if problem.scale > 0.0:
        for g in _groups(R):
            r = R[:, g[0]]
            rhs = E[:, g]
            if solver == "dense":
                A = -(r[:, None] * M.toarray())
                A[np.diag_indices(n)] += 1.0
                try:
                    B[:, g] = np.linalg.solve(A, rhs)
                except np.linalg.LinAlgError:
                    raise RadiosityError("the radiosity system is singular") from None
                iterations = 1
            elif solver == "lu":
                A = (sp.identity(n, format="csc") - sp.diags(r) @ M).tocsc()
                try:
                    lu = spla.splu(A)
                except RuntimeError as exc:
                    raise RadiosityError(f"sparse LU failed: {exc}") from None
                B[:, g] = lu.solve(np.ascontiguousarray(rhs))
                iterations = 1
            else:
                op = spla.LinearOperator((n, n), matvec=lambda x, r=r: x - r * (M @ x), dtype=np.float64)
                krylov = spla.gmres if solver == "gmres" else spla.bicgstab
                maxiter = None if max_iterations is None else int(max_iterations)
                for k in g:
                    count = [0]

                    def tick(_x, count=count):
                        count[0] += 1

                    kw = dict(rtol=tol, atol=0.0, maxiter=maxiter, callback=tick)
                    if solver == "gmres":
                        kw.update(restart=50, callback_type="pr_norm")
                    x, info = krylov(op, E[:, k], x0=E[:, k].copy(), **kw)
                    if info < 0:
                        raise RadiosityError(f"{solver} broke down (info={info})")
                    converged &= info == 0
                    iterations += count[0]
                    B[:, k] = x
    if not np.all(np.isfinite(B)):
        raise RadiosityError("the radiosity system is singular")
    residual = true_residual(problem, M, B)
    work = int(M.nnz) * max(iterations, 1)
    history = [Record(iterations, residual, clock(), work, rows)]
    if callback is not None:
        # Called once, for a uniform interface; there is nothing left to stop.
        callback(Progress("direct", iterations, residual, clock(), work, problem.out(B), None, 0.0,
                          problem.out(R)))
    return Solution(problem.out(B), iterations, residual, history, "direct", converged,
                    tol=tol, elapsed=clock(), reflectance=problem.out(R))
