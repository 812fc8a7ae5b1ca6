"""Solvers for the radiosity equation ``B = E + diag(R) F B``.

This stage knows nothing about geometry: it works on any form-factor matrix
(dense, any scipy.sparse format) or on a :class:`RowOracle` that computes rows
on demand. See ``docs/solvers.md`` for the methods and their stopping rules.

>>> import numpy as np
>>> from radiosity.solvers import solve
>>> F = np.array([[0, .2, .1], [.2, 0, .3], [.1, .3, 0]])
>>> sol = solve(F, [.5, .5, .2], [0, 5, 0], method="jacobi", max_iterations=2)
>>> sol.radiosity.round(6).tolist()
[0.5, 5.0, 0.3]
"""

from __future__ import annotations

import math

from radiosity.errors import RadiosityError

from .base import MatrixRows, Progress, Record, RowOracle, Solution, prepare, relative_residual
from .direct import solve_direct
from .gauss_seidel import solve_gauss_seidel
from .jacobi import solve_jacobi
from .progressive import ambient_term, solve_progressive

__all__ = [
    "solve",
    "Solution",
    "Record",
    "Progress",
    "RowOracle",
    "MatrixRows",
    "relative_residual",
    "ambient_term",
    "METHODS",
    "SOLVERS",
    "ALIASES",
    "DEFAULT_TOL",
    "stopping_measure",
]

#: The solvers by name: ``fn(problem, tol=, max_iterations=, callback=, **options) -> Solution``,
#: the one place a name picks one (:func:`solve`); the options and the command line take
#: their names from here.
SOLVERS = {"progressive": solve_progressive, "gauss-seidel": solve_gauss_seidel,
           "jacobi": solve_jacobi, "direct": solve_direct}

METHODS = tuple(SOLVERS)

#: Tolerance used when ``tol`` is None. Each applies to that method's stopping
#: measure (docs/solvers.md): relative change per sweep, fraction of emitted
#: energy unshot, relative L2 residual of the Krylov inner solver.
DEFAULT_TOL = {"jacobi": 1e-6, "gauss-seidel": 1e-6, "progressive": 1e-4, "direct": 1e-10}

_OPTIONS = {
    "jacobi": (),
    "gauss-seidel": (),
    "progressive": ("selection", "overshoot", "callback_every", "reciprocity", "gather_sweeps"),
    "direct": ("solver",),
}

ALIASES = {"gauss_seidel": "gauss-seidel", "gaussseidel": "gauss-seidel", "gs": "gauss-seidel",
            "shooting": "progressive"}


def solve(F, reflectance, emission, *, method="progressive", tol=None, max_iterations=None,
          callback=None, areas=None, **options) -> Solution:
    """Solve ``B_i = E_i + R_i sum_j F_ij B_j`` for the radiosity ``B``.

    Parameters
    ----------
    F : (n, n) ndarray, scipy.sparse matrix/array, or RowOracle
        Form factors, dimensionless; row ``i`` holds ``F_ij`` (patch ``i`` to
        patch ``j``), so rows of a closed scene sum to 1. Sparse input is
        converted to CSR (CSC is kept as is for progressive refinement). A
        row oracle (``shape`` and ``row(i) -> (indices, values)``) is used
        matrix-free by progressive refinement and assembled once into a
        matrix by the other methods.
    reflectance : (n,) or (n, c) array_like
        Diffuse reflectance in [0, 1). A grey ``(n,)`` reflectance applies to
        every channel of an ``(n, c)`` emission.
    emission : (n,) or (n, c) array_like
        Emitted radiosity ``E`` in W m^-2 (pi times the emitted radiance), >= 0.
    method : {"progressive", "gauss-seidel", "jacobi", "direct"}
    tol : float, optional
        Stopping tolerance for the method's measure; None takes
        ``DEFAULT_TOL[method]`` (1e-6 Jacobi and Gauss-Seidel: relative change
        per sweep; 1e-4 progressive: fraction of emitted energy unshot; 1e-10
        direct with a Krylov inner solver: relative L2 residual).
    max_iterations : int, optional
        Sweeps (Jacobi, Gauss-Seidel; from ``B = 0``, sweep ``k`` gives the
        ``k``-th estimate), shots (progressive), or Krylov iterations per
        channel (direct). None: 10 000 sweeps, ``max(10 000, 1000 n)`` shots.
    callback : callable, optional
        ``callback(progress: Progress)`` after every sweep, every
        ``callback_every`` shots, or once after a direct solve. Returning
        False stops the solve; the partial solution comes back with
        ``stopped=True``. Ctrl-C does the same.
    areas : (n,) array_like, optional
        Patch areas (any consistent unit). Progressive refinement uses them
        to weigh energy (selection, stopping, ambient term); required with a
        row oracle. Without them every patch counts as the same size.
    **options
        Progressive: ``selection`` ("energy": largest ``A_i sum_c dB_ic``,
        default; "radiosity": largest ``sum_c dB_ic``), ``overshoot``
        (relaxation factor in [1, 2), default 1 = off), ``callback_every``
        (shots, default ``max(1, n // 100)``), ``reciprocity`` (shoot from
        rows of a stored matrix via ``F_ji = F_ij A_i / A_j`` instead of a
        CSC copy; needs areas), ``gather_sweeps`` (row oracle only: Gauss-Seidel
        sweeps on the receivers' own rows once the shooting has converged,
        default 2, which undo the aliasing that reciprocity amplifies on small
        receivers; 0: the shot solution as it is). Direct: ``solver`` ("auto", "dense", "lu",
        "gmres", "bicgstab").

    Returns
    -------
    Solution
        ``radiosity`` has shape ``(n,)`` when emission and reflectance are
        both ``(n,)``, else ``(n, c)``; W m^-2.

    Raises
    ------
    RadiosityError
        On invalid input (non-finite values, shape mismatches, reflectance
        outside [0, 1), negative emission, form factors or areas), an unknown
        method or option, or a diverging iteration.
    """
    name = str(method).lower().strip()
    name = ALIASES.get(name, name)
    if name not in METHODS:
        raise RadiosityError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    unknown = sorted(set(options) - set(_OPTIONS[name]))
    if unknown:
        allowed = ", ".join(_OPTIONS[name]) or "none"
        raise RadiosityError(
            f"unknown option(s) for method {name!r}: {', '.join(unknown)} (allowed: {allowed})"
        )
    if tol is None:
        tol = DEFAULT_TOL[name]
    try:
        tol = float(tol)
    except (TypeError, ValueError):
        raise RadiosityError(f"tol must be a number, got {tol!r}") from None
    if not (math.isfinite(tol) and tol >= 0):
        raise RadiosityError(f"tol must be finite and >= 0, got {tol!r}")
    if max_iterations is not None:
        if isinstance(max_iterations, bool) or int(max_iterations) != max_iterations or max_iterations < 0:
            raise RadiosityError(f"max_iterations must be a non-negative integer, got {max_iterations!r}")
        max_iterations = int(max_iterations)
    if callback is not None and not callable(callback):
        raise RadiosityError("callback must be callable")

    keep_csc = name == "progressive" and not options.get("reciprocity", False)
    problem = prepare(F, reflectance, emission, areas, keep_csc=keep_csc)
    common = dict(tol=tol, max_iterations=max_iterations, callback=callback)
    return SOLVERS[name](problem, **common, **options)


#: What each method stops on, as a summary line names it.
MEASURES = {"jacobi": "change per sweep", "gauss-seidel": "change per sweep",
            "progressive": "unshot energy", "direct": "residual",
            "hierarchical": "change per sweep"}


def stopping_measure(solution) -> tuple[str, float, float | None, bool]:
    """What a solve stopped on: its name, last value, tolerance, and whether it was reached.

    Parameters
    ----------
    solution : Solution or radiosity.solvers.hierarchical.HierarchicalSolution

    Returns
    -------
    name : str
        ``"change per sweep"`` (Jacobi, Gauss-Seidel: ``max|B_k - B_(k-1)| /
        max|E|``; hierarchical: the leaves' change), ``"unshot energy"``
        (progressive: the fraction of the emitted power not yet shot), or
        ``"residual"`` (direct: ``max|E + R F B - B| / max|E|``).
    value : float
        Its last value, dimensionless (0 when nothing emits).
    tol : float or None
        The tolerance it was compared with; None for a direct solve, which
        does not iterate to one (the dense and LU solves), or whose Krylov
        solver's own tolerance is not this measure.
    converged : bool
    """
    history = getattr(solution, "history", None) or []
    last = history[-1] if history else None
    if isinstance(last, Record):
        value = float(last.residual)
    else:                       # hierarchical (its history is per pass) or nothing emits
        value = float(solution.residual) if history or not solution.converged else 0.0
    method = getattr(solution, "method", "hierarchical")
    tol = None if method == "direct" else float(solution.tol)
    return MEASURES.get(method, "residual"), value, tol, bool(solution.converged)
