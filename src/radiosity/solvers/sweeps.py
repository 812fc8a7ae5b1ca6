"""The Python loop around the compiled sweeps (Jacobi, Gauss-Seidel).

One sweep is a single compiled call; between sweeps this loop records the
history, calls the callback and notices Ctrl-C, so a stop always leaves a
complete estimate.
"""

from __future__ import annotations

import numpy as np

from radiosity.errors import RadiosityError

from .base import Clock, Problem, Progress, Record, Solution, readonly, true_residual, wants_stop

__all__ = ["run_sweeps", "DEFAULT_MAX_SWEEPS"]

#: Safety cap when ``max_iterations`` is None. With R <= 0.999 and rows of F
#: summing to <= 1 the change shrinks at least 0.1 % per sweep, so a solve
#: that needs more is better done with ``method="direct"``.
DEFAULT_MAX_SWEEPS = 10_000


def run_sweeps(problem: Problem, make_sweep, method: str, tol: float, max_iterations, callback) -> Solution:
    clock = Clock()
    n, c = problem.n, problem.c
    B = np.zeros((n, c))
    if problem.scale == 0.0:
        # Nothing emits: B = 0 is the exact answer.
        return Solution(problem.out(B), 0, 0.0, [], method, True, tol=tol,
                        elapsed=clock(), reflectance=problem.out(problem.R))
    rows_assembled = n if problem.matrix is None else 0
    M = problem.csr()
    diag = np.ascontiguousarray(M.diagonal(), dtype=np.float64)
    sweep = make_sweep(M, diag, B)
    R, E = problem.R, problem.E
    limit = DEFAULT_MAX_SWEEPS if max_iterations is None else int(max_iterations)

    stats = np.zeros(2, dtype=np.int64)      # sweeps done, entries processed
    fstate = np.full(1, np.inf)              # last max|change|
    history: list[Record] = []
    converged = stopped = False
    view = problem.out(B)

    def record() -> Record:
        k = int(stats[0])
        return Record(k, float(fstate[0]) / problem.scale, clock(), int(stats[1]),
                      rows_assembled + n * k)

    try:
        while stats[0] < limit:
            sweep(R, E, B, stats, fstate)
            rec = record()
            history.append(rec)
            if not np.isfinite(rec.residual):
                raise RadiosityError(
                    f"{method} diverged after {rec.iteration} sweeps; do rows of F sum to more than 1?"
                )
            if callback is not None:
                state = Progress(method, rec.iteration, rec.residual, rec.elapsed, rec.work,
                                 readonly(view), None, 0.0, problem.out(R))
                if wants_stop(callback(state)):
                    stopped = True
            if rec.residual <= tol:
                converged = True
                break
            if stopped:
                break
    except KeyboardInterrupt:
        stopped = True
        if stats[0] and (not history or history[-1].iteration != stats[0]):
            history.append(record())
        if history:
            converged = history[-1].residual <= tol

    return Solution(
        radiosity=view,
        iterations=int(stats[0]),
        residual=true_residual(problem, M, B),
        history=history,
        method=method,
        converged=converged,
        stopped=stopped,
        tol=tol,
        elapsed=clock(),
        reflectance=problem.out(R),
    )
