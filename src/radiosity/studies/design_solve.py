"""Inverse lighting: the non-negative light-group strengths that best meet targets.

Radiosity is linear in the emission, so the illuminance anywhere is a
non-negative combination of the light groups' illuminance at unit strength
(their *basis*): ``E(s) = sum_g s_g E_g``. Asking for light levels is then a
small problem in the ``G`` strengths ``s >= 0``:

* a **target** on a surface: its area-mean illuminance ``a_t . s`` should be
  ``tau_t``; the objective is the sum of squared *relative* misses,
  ``sum_t ((a_t . s - tau_t) / tau_t)^2``, so a 500 lx desk and a 150 lx wall
  weigh alike;
* a **max** (``a_m . s <= mu_m``) on a surface's area-mean illuminance: a
  hard constraint;
* a **uniformity** ``u`` on a surface (EN 12464-1's ``U_o = E_min / E_avg``):
  every element ``e`` of it at least ``u`` times the mean, ``(b_e - u a_t) . s
  >= 0``, one linear constraint per element, hard.

Without constraints the problem is a non-negative least-squares problem
(:func:`scipy.optimize.nnls`, exact); with them, a least-squares problem
under linear inequalities, solved by SLSQP from the NNLS start. ``s = 0``
meets every constraint, so there is always an answer; when the targets
cannot all be met the result says by how much, and which constraint binds:
a constraint binds when it is tight at the answer *and* dropping it would let
the targets be met better (measured by solving again without it).

This module is numerics only (matrices in, strengths out); the lighting
study that builds the matrices from a solved basis lives with the pipeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import RadiosityError

__all__ = ["Constraint", "DesignSolution", "solve_design", "max_constraint",
           "uniformity_constraint", "best_uniformity", "KINDS"]

#: What a requirement can ask of a surface's illuminance.
KINDS = ("target", "max", "uniformity")

#: A constraint whose slack is below this fraction of its scale is tight.
_TIGHT = 1e-6


@dataclass(frozen=True)
class Constraint:
    """One hard constraint ``rows @ s >= 0`` (after the sign and shift below).

    Parameters
    ----------
    name : str
        How the report names it, e.g. ``"max floor 300 lx"``.
    rows : (k, G) ndarray
        ``rows @ s >= offset`` must hold for every row.
    offset : (k,) ndarray
        <= 0, so that ``s = 0`` meets the constraint (every kind here does:
        a max, a uniformity).
    """

    name: str
    rows: np.ndarray
    offset: np.ndarray


@dataclass
class DesignSolution:
    """What :func:`solve_design` found.

    Attributes
    ----------
    strengths : (G,) ndarray
        Non-negative strength of each group (1 = the group as given).
    reached : (T,) ndarray
        Each target's value at ``strengths`` (the units of the targets).
    relative_miss : (T,) ndarray
        ``reached / target - 1`` per target.
    objective : float
        ``sum relative_miss^2``.
    binding : list of str
        Names of the constraints that are tight and hold the targets back.
    met : bool
        Every target within ``tol`` (relative) of its value.
    method : str
        ``"nnls"`` or ``"slsqp"``.
    """

    strengths: np.ndarray
    reached: np.ndarray
    relative_miss: np.ndarray
    objective: float
    binding: list[str] = field(default_factory=list)
    met: bool = True
    method: str = "nnls"


def _check_matrix(a, name: str, g: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or (g is not None and a.shape[1] != g):
        want = f"(k, {g})" if g is not None else "(k, G)"
        raise RadiosityError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RadiosityError(f"{name} must be finite")
    return a


def _nnls(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy.optimize import nnls

    # maxiter: the default 3 G is too few for nearly collinear groups
    s, _ = nnls(A, b, maxiter=max(50, 30 * A.shape[1]))
    return s


def _slsqp(A, b, G_rows, h, s0):
    """min |A s - b|^2 s.t. G_rows s >= h, s >= 0 (SLSQP from s0)."""
    from scipy.optimize import minimize

    AtA, Atb = A.T @ A, A.T @ b
    cons = [{"type": "ineq", "fun": lambda s: G_rows @ s - h, "jac": lambda s: G_rows}]
    res = minimize(lambda s: float(s @ AtA @ s - 2 * Atb @ s + b @ b), s0,
                   jac=lambda s: 2 * (AtA @ s - Atb), method="SLSQP",
                   bounds=[(0.0, None)] * A.shape[1], constraints=cons,
                   options={"ftol": 1e-14, "maxiter": 500})
    s = np.maximum(res.x, 0.0)
    # SLSQP ends on its active constraints to rounding; a real miss (an early
    # stop) is scaled back towards s = 0, which meets every constraint
    viol = G_rows @ s - h
    if viol.size and np.any(viol < -_TIGHT * _scale(G_rows, s)):
        s = s * _feasible_scale(G_rows, h, s)
    return s


def _feasible_scale(G_rows, h, s) -> float:
    """Largest t in [0, 1] with G_rows (t s) >= h, given h <= 0 (s = 0 feasible)."""
    g = G_rows @ s
    t = 1.0
    bad = g < h - _TIGHT * _scale(G_rows, s)
    if np.any(bad):
        # g t >= h with g < h <= 0: t <= h / g
        t = float(np.min(h[bad] / g[bad]))
    return max(0.0, min(1.0, t))


def _solve(A, b, cons: list[Constraint]):
    s = _nnls(A, b)
    if not cons:
        return s, "nnls"
    G_rows = np.vstack([c.rows for c in cons])
    h = np.concatenate([c.offset for c in cons])
    if np.all(G_rows @ s >= h - _TIGHT * _scale(G_rows, s)):
        return s, "nnls"              # the unconstrained answer already meets them
    start = s * _feasible_scale(G_rows, h, s)
    return _slsqp(A, b, G_rows, h, start), "slsqp"


def _scale(G_rows, s) -> np.ndarray:
    return np.abs(G_rows) @ np.abs(s) + 1e-300


def solve_design(targets, values, constraints=(), *, tol: float = 1e-3) -> DesignSolution:
    """Non-negative strengths ``s`` that meet ``targets @ s ~= values`` best under ``constraints``.

    Parameters
    ----------
    targets : (T, G) array_like
        Row ``t``: target ``t``'s quantity per unit strength of each group
        (e.g. a surface's mean illuminance in lux), >= 0.
    values : (T,) array_like
        The wanted value of each target, > 0 (same units).
    constraints : sequence of Constraint
        Hard constraints ``rows @ s >= offset`` with ``offset <= 0``, so that
        ``s = 0`` meets them (a max ``mu - a.s >= 0`` is ``rows = -a``,
        ``offset = -mu``: :func:`max_constraint`).
    tol : float
        Relative miss under which a target counts as met.

    Returns
    -------
    DesignSolution

    Raises
    ------
    RadiosityError
        On shapes that do not match, non-finite or negative entries, or a
        target value <= 0.
    """
    A = _check_matrix(targets, "targets")
    T, G = A.shape
    if T == 0 or G == 0:
        raise RadiosityError("a design needs at least one target and one light group")
    if np.any(A < 0):
        raise RadiosityError("targets' per-group values must be >= 0")
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape != (T,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise RadiosityError(f"values must be {T} finite numbers > 0")
    cons = []
    for c in constraints:
        rows = _check_matrix(c.rows, f"constraint {c.name!r}", G)
        off = np.asarray(c.offset, dtype=np.float64).reshape(-1)
        if off.shape != (rows.shape[0],) or not np.all(np.isfinite(off)) or np.any(off > 0):
            raise RadiosityError(f"constraint {c.name!r}: offset must have one finite value <= 0 per row")
        cons.append(Constraint(c.name, rows, off))
    # relative rows: each target weighs by its own size
    Ar, br = A / v[:, None], np.ones(T)
    s, method = _solve(Ar, br, cons)
    miss = Ar @ s - 1.0
    obj = float(miss @ miss)
    binding = []
    if method == "slsqp":
        for k, c in enumerate(cons):
            slack = c.rows @ s - c.offset
            if slack.size == 0 or slack.min() > _TIGHT * float(_scale(c.rows, s).max()):
                continue
            s_without, _ = _solve(Ar, br, cons[:k] + cons[k + 1:])
            m = Ar @ s_without - 1.0
            if float(m @ m) < obj * (1 - 1e-6) - 1e-15:
                binding.append(c.name)
    met = bool(np.all(np.abs(miss) <= tol))
    return DesignSolution(strengths=s, reached=A @ s, relative_miss=miss, objective=obj,
                          binding=binding, met=met, method=method)


def max_constraint(name: str, row, limit: float) -> Constraint:
    """``row @ s <= limit`` as a :class:`Constraint` (limit >= 0)."""
    if not (math.isfinite(limit) and limit >= 0):
        raise RadiosityError(f"a max must be a finite number >= 0, got {limit!r}")
    row = np.atleast_2d(np.asarray(row, dtype=np.float64))
    return Constraint(name, -row, np.full(row.shape[0], -float(limit)))


def uniformity_constraint(name: str, element_rows, weights, ratio: float) -> Constraint:
    """Every element at least ``ratio`` times the area mean: ``(b_e - ratio a) . s >= 0``.

    Parameters
    ----------
    element_rows : (k, G) array_like
        Each element's value per unit strength of each group.
    weights : (k,) array_like
        The elements' areas (any unit), > 0: the mean is ``weights @ rows /
        sum(weights)``.
    ratio : float
        In (0, 1].
    """
    b = np.asarray(element_rows, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if not (0 < ratio <= 1) or not math.isfinite(ratio):
        raise RadiosityError(f"uniformity must lie in (0, 1], got {ratio!r}")
    if b.ndim != 2 or w.shape != (b.shape[0],) or np.any(w <= 0):
        raise RadiosityError("uniformity needs (k, G) element rows and k positive weights")
    mean = (w @ b) / w.sum()
    return Constraint(name, b - ratio * mean[None, :], np.zeros(b.shape[0]))


def best_uniformity(element_rows, weights) -> tuple[float, np.ndarray]:
    """The highest ``min_e E_e / mean E`` any non-negative mix reaches, and that mix.

    With the mix scaled so that the mean is 1 this is the linear program
    ``max t`` subject to ``b_e . s >= t`` for every element and ``a . s = 1``,
    ``s >= 0`` (``a`` the area-weighted mean row), solved by HiGHS.

    Parameters
    ----------
    element_rows : (k, G) array_like
        Each element's value per unit strength of each group, >= 0.
    weights : (k,) array_like
        The elements' areas, > 0.

    Returns
    -------
    u : float
        In [0, 1]; 0 when no group lights the elements at all.
    s : (G,) ndarray
        A mix that reaches it (mean 1), zeros when ``u`` is 0.
    """
    from scipy.optimize import linprog

    b = np.asarray(element_rows, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    k, G = b.shape
    mean = (w @ b) / w.sum()
    if not np.any(mean > 0):
        return 0.0, np.zeros(G)
    # variables [s (G), t]; minimise -t
    c = np.zeros(G + 1)
    c[-1] = -1.0
    A_ub = np.hstack([-b, np.ones((k, 1))])           # t - b_e . s <= 0
    A_eq = np.concatenate([mean, [0.0]])[None, :]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(k), A_eq=A_eq, b_eq=[1.0],
                  bounds=[(0, None)] * G + [(0, 1)], method="highs")
    if res.status != 0:
        return 0.0, np.zeros(G)
    return float(res.x[-1]), res.x[:G]
