"""Progressive refinement (shooting), Cohen, Chen, Wallace & Greenberg 1988.

State: the gathered radiosity ``B`` (starts at ``E``) and the unshot radiosity
``dB`` (starts at ``E``). A *shot* from patch ``i`` sends its unshot light to
every patch ``j`` that sees it,

    dB_j += R_j F_ji * s,   B_j += R_j F_ji * s,   dB_i -= s,   s = w * dB_i,

with ``w`` = 1 (or the overshooting factor). After any number of shots
``B = E + R F (B - dB)`` holds exactly, so ``dB`` is the residual of the shot
light and the light still to come is ``(I - R F)^-1 R F dB``.

``F_ji`` for all ``j`` is *column* ``i`` of ``F``. With a stored matrix it is
read from a CSC copy (exact for any ``F``, reciprocal or not); a row oracle
computes row ``i`` (the hemicube on the shooter) and reciprocity
``A_j F_ji = A_i F_ij`` turns it into the column, which needs the areas.

Shots with a stored matrix run in batches inside compiled code; Python only
sees the batch boundaries (history, callback, Ctrl-C).

Reciprocity is exact for exact form factors but not for a hemicube's or a
ray cast's: a small receiver far from the shooter is aliased on the
shooter's hemicube, and ``F_ij A_i / A_j`` amplifies that error by the area
ratio. A gathering solver never divides by ``A_j``. So once the shooting
has converged, a matrix-free run ends with ``gather_sweeps`` Gauss-Seidel
sweeps on the receivers' own rows (``B_j = E_j + R_j sum_k F_jk B_k``, one
oracle row per patch and sweep), which take the shot solution to the one a
gathering solver reaches on the same rows.
"""

from __future__ import annotations

import numpy as np

from radiosity.errors import RadiosityError
from radiosity.jit import njit

from .base import Clock, Problem, Progress, Record, Solution, check_row, readonly, wants_stop

__all__ = ["solve_progressive", "ambient_term"]

SELECTIONS = ("energy", "radiosity")


def default_max_shots(n: int) -> int:
    """Safety cap on shots when ``max_iterations`` is None."""
    return max(10_000, 1000 * n)


def default_callback_every(n: int) -> int:
    """Shots between history records, callbacks and Ctrl-C checks."""
    return max(1, n // 100)


# --------------------------------------------------------------------------- #
# Kernels
# --------------------------------------------------------------------------- #


#: Patches per block of the two-level maximum used to pick the next shooter:
#: a pick scans n / _BLOCK block maxima and one block, not all n patches.
_BLOCK = 128


@njit
def _rekey(j, old, new, s, keyw, bmax):
    """Keep bmax[j // _BLOCK] = max of s * keyw over the block after a change at j."""
    b = j // _BLOCK
    if new >= bmax[b]:
        bmax[b] = new
    elif old == bmax[b]:
        # The block's maximum went down: rescan the block (rare: the shooter,
        # or a receiver whose negative, overshot dB grew towards 0).
        lo = b * _BLOCK
        hi = min(lo + _BLOCK, s.shape[0])
        m = 0.0
        for q in range(lo, hi):
            m = max(m, s[q] * keyw[q])
        bmax[b] = m


@njit
def _init_blocks(s, keyw):
    n = s.shape[0]
    nb = (n + _BLOCK - 1) // _BLOCK
    bmax = np.zeros(max(nb, 1))
    for j in range(n):
        b = j // _BLOCK
        bmax[b] = max(bmax[b], s[j] * keyw[j])
    return bmax


@njit
def _select(s, keyw, bmax):
    """Index of the largest s[j] * keyw[j]; the first one on ties."""
    bb = 0
    bv = -1.0
    for b in range(bmax.shape[0]):
        if bmax[b] > bv:
            bv = bmax[b]
            bb = b
    lo = bb * _BLOCK
    hi = min(lo + _BLOCK, s.shape[0])
    for j in range(lo, hi):
        if s[j] * keyw[j] == bv:
            return j
    return lo


@njit
def _shoot(i, idx, val, lo, hi, recip, areas, keyw, R, B, dB, s, bmax, shot, omega, fstate):
    """Shoot patch i through entries idx[lo:hi], val[lo:hi].

    The entries are F_ji (a column) or, with ``recip``, F_ij (a row) scaled by
    A_i / A_j. ``s[j]`` caches sum_k |dB_jk|, ``bmax`` the block maxima of
    ``s * keyw`` and fstate[0] the unshot energy sum_j A_j s[j]; all are
    updated only where something changed, so a shot costs O(entries), not
    O(n c).
    """
    c = B.shape[1]
    u = fstate[0]
    t = 0.0
    for k in range(c):
        shot[k] = omega * dB[i, k]
        dB[i, k] -= shot[k]
        t += abs(dB[i, k])
    u += areas[i] * (t - s[i])
    old = s[i] * keyw[i]
    s[i] = t
    _rekey(i, old, t * keyw[i], s, keyw, bmax)
    ai = areas[i]
    if c == 3:
        s0 = shot[0]
        s1 = shot[1]
        s2 = shot[2]
        for p in range(lo, hi):
            j = idx[p]
            f = val[p]
            if recip:
                f = f * ai / areas[j]
            d0 = R[j, 0] * f * s0
            d1 = R[j, 1] * f * s1
            d2 = R[j, 2] * f * s2
            x0 = dB[j, 0] + d0
            x1 = dB[j, 1] + d1
            x2 = dB[j, 2] + d2
            dB[j, 0] = x0
            dB[j, 1] = x1
            dB[j, 2] = x2
            B[j, 0] += d0
            B[j, 1] += d1
            B[j, 2] += d2
            t = abs(x0) + abs(x1) + abs(x2)
            u += areas[j] * (t - s[j])
            old = s[j] * keyw[j]
            s[j] = t
            _rekey(j, old, t * keyw[j], s, keyw, bmax)
    else:
        for p in range(lo, hi):
            j = idx[p]
            f = val[p]
            if recip:
                f = f * ai / areas[j]
            t = 0.0
            for k in range(c):
                d = R[j, k] * f * shot[k]
                dB[j, k] += d
                B[j, k] += d
                t += abs(dB[j, k])
            u += areas[j] * (t - s[j])
            old = s[j] * keyw[j]
            s[j] = t
            _rekey(j, old, t * keyw[j], s, keyw, bmax)
    fstate[0] = u


@njit
def _exact_unshot(s, areas):
    u = 0.0
    for j in range(s.shape[0]):
        u += areas[j] * s[j]
    return u


@njit
def _shoot_batch(ptr, idx, val, recip, areas, keyw, R, B, dB, s, bmax, shot, omega,
                 nshots, stop_u, stats, fstate):
    """Up to ``nshots`` shots from a stored column (or row) structure.

    stats = [shots, entries processed, next shooter]; fstate = [unshot energy].
    Stops early once the unshot energy is <= stop_u. Ends with an exact
    re-summation of the unshot energy, so rounding in the running total never
    accumulates past one batch.
    """
    for _ in range(nshots):
        if fstate[0] <= stop_u:
            break
        i = stats[2]
        lo = ptr[i]
        hi = ptr[i + 1]
        _shoot(i, idx, val, lo, hi, recip, areas, keyw, R, B, dB, s, bmax, shot, omega, fstate)
        stats[0] += 1
        stats[1] += hi - lo
        stats[2] = _select(s, keyw, bmax)
    fstate[0] = _exact_unshot(s, areas)


@njit
def _shoot_one(i, idx, val, areas, keyw, R, B, dB, s, bmax, shot, omega, stats, fstate):
    """One shot from an oracle row (F_ij for the listed j), by reciprocity."""
    _shoot(i, idx, val, 0, idx.shape[0], True, areas, keyw, R, B, dB, s, bmax, shot, omega, fstate)
    stats[0] += 1
    stats[1] += idx.shape[0]
    stats[2] = _select(s, keyw, bmax)


# --------------------------------------------------------------------------- #
# Driver
# --------------------------------------------------------------------------- #


def ambient_term(dB: np.ndarray, R: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Ambient radiosity per channel (Cohen et al. 1988), W m^-2.

    ``sum_j dB_j A_j / sum_j A_j / (1 - R_avg)`` with ``R_avg`` the
    area-weighted mean reflectance: the unshot light spread evenly over the
    scene and bounced an unlimited number of times. Patch ``i`` shows
    ``B_i + R_i * ambient``.

    Parameters
    ----------
    dB : (n, c) unshot radiosity
    R : (n, c) reflectance
    areas : (n,) patch areas (any unit; only ratios matter)

    Returns
    -------
    (c,) ndarray
    """
    total = areas.sum()
    r_avg = (areas @ R) / total
    return (areas @ dB) / total / (1.0 - r_avg)


#: Gathering sweeps after a converged matrix-free shooting (module docstring).
#: Measured on McGuire's CornellBox-Original at the default 2,918 patches: the
#: worst surface differs from Gauss-Seidel by 1.14% after the shooting alone,
#: and each sweep costs one row per patch (about 1/6 of the shooting's rows).
DEFAULT_GATHER_SWEEPS = 2


def _gather_sweeps(problem: Problem, B: np.ndarray, sweeps: int) -> tuple[np.ndarray, bool]:
    """Gauss-Seidel sweeps on the oracle's rows, in place; the last sweep's change.

    Returns the change of the last complete sweep, (n, c), and whether Ctrl-C
    stopped a sweep (its rows so far are kept: each is a valid update).
    """
    R, E, n = problem.R, problem.E, problem.n
    change = np.zeros_like(B)
    try:
        for _ in range(sweeps):
            change[:] = 0.0
            for j in range(n):
                idx, val = check_row(j, *problem.oracle.row(j), n)
                new = E[j] + R[j] * (val @ B[idx])
                change[j] = new - B[j]
                B[j] = new
    except KeyboardInterrupt:
        return change, True
    return change, False


def solve_progressive(problem: Problem, *, tol, max_iterations, callback,
                      selection="energy", overshoot=1.0, callback_every=None,
                      reciprocity=False, gather_sweeps=None) -> Solution:
    """Progressive refinement; see :func:`radiosity.solvers.solve` for the options."""
    clock = Clock()
    if gather_sweeps is None:
        gather_sweeps = DEFAULT_GATHER_SWEEPS if problem.matrix is None else 0
    if isinstance(gather_sweeps, bool) or not isinstance(gather_sweeps, (int, np.integer)) \
            or gather_sweeps < 0:
        raise RadiosityError(f"gather_sweeps must be a non-negative integer, got {gather_sweeps!r}")
    if gather_sweeps and problem.matrix is not None:
        raise RadiosityError("gather_sweeps applies to a row oracle (matrix-free) only")
    if selection not in SELECTIONS:
        raise RadiosityError(f"selection must be one of {', '.join(SELECTIONS)}, got {selection!r}")
    try:
        omega = float(overshoot)
    except (TypeError, ValueError):
        raise RadiosityError(f"overshoot must be a number in [1, 2), got {overshoot!r}") from None
    if not 1.0 <= omega < 2.0:
        raise RadiosityError(f"overshoot must be a number in [1, 2), got {overshoot!r}")
    n, c = problem.n, problem.c
    every = default_callback_every(n) if callback_every is None else _positive_int(callback_every, "callback_every")
    limit = default_max_shots(n) if max_iterations is None else int(max_iterations)

    matrix_free = problem.matrix is None
    if matrix_free and problem.areas is None:
        raise RadiosityError(
            "matrix-free progressive refinement needs areas (to turn row i into column i by reciprocity)"
        )
    if reciprocity and problem.areas is None:
        raise RadiosityError("reciprocity=True needs areas")
    # Without areas every patch counts as the same size: energy and radiosity
    # selection coincide and the ambient term is a plain mean.
    areas = problem.areas if problem.areas is not None else np.ones(n)
    keyw = areas if selection == "energy" else np.ones(n)

    R, E = problem.R, problem.E
    B = E.copy()
    dB = E.copy()
    s = np.ascontiguousarray(np.abs(dB).sum(axis=1))
    shot = np.zeros(c)
    u0 = float(areas @ s)
    stats = np.zeros(3, dtype=np.int64)
    bmax = _init_blocks(s, keyw)
    stats[2] = _select(s, keyw, bmax) if n else 0
    fstate = np.array([u0])
    reflect = problem.out(R)

    if u0 == 0.0:
        return Solution(problem.out(B), 0, 0.0, [], "progressive", True, unshot=problem.out(dB),
                        ambient=problem.channel_value(np.zeros(c)), tol=tol,
                        elapsed=clock(), reflectance=reflect)

    if not matrix_free:
        M = problem.matrix
        if reciprocity:
            M = M.tocsr() if M.format != "csr" else M
        else:
            M = M.tocsc() if M.format != "csc" else M
        ptr, idx, val = M.indptr, M.indices, M.data
    stop_u = tol * u0
    history: list[Record] = []
    converged = stopped = False
    view_B, view_dB = problem.out(B), problem.out(dB)

    def fraction() -> float:
        return max(float(fstate[0]), 0.0) / u0

    def record() -> Record:
        return Record(int(stats[0]), fraction(), clock(), int(stats[1]), int(stats[0]))

    try:
        while stats[0] < limit and fstate[0] > stop_u:
            batch = int(min(every, limit - stats[0]))
            if matrix_free:
                for _ in range(batch):
                    if fstate[0] <= stop_u:
                        break
                    i = int(stats[2])
                    ridx, rval = check_row(i, *problem.oracle.row(i), n)
                    _shoot_one(i, ridx, rval, areas, keyw, R, B, dB, s, bmax, shot, omega, stats, fstate)
                fstate[0] = _exact_unshot(s, areas)
            else:
                _shoot_batch(ptr, idx, val, bool(reciprocity), areas, keyw, R, B, dB, s, bmax,
                             shot, omega, batch, stop_u, stats, fstate)
            rec = record()
            history.append(rec)
            if not np.isfinite(rec.residual):
                raise RadiosityError("progressive refinement diverged; do rows of F sum to more than 1?")
            if callback is not None:
                amb = ambient_term(dB, R, areas)
                state = Progress("progressive", rec.iteration, rec.residual, rec.elapsed, rec.work,
                                 readonly(view_B), readonly(view_dB), problem.channel_value(amb), reflect)
                if wants_stop(callback(state)):
                    stopped = True
                    break
    except KeyboardInterrupt:
        stopped = True
        if matrix_free:
            fstate[0] = _exact_unshot(s, areas)
        if stats[0] and (not history or history[-1].iteration != stats[0]):
            history.append(record())
    converged = fraction() <= tol
    gathered = 0
    if matrix_free and gather_sweeps and converged and not stopped:
        # the light still to come is about the last sweep's change: it stands
        # in for the unshot radiosity (ambient term, residual)
        dB[:], stopped = _gather_sweeps(problem, B, int(gather_sweeps))
        gathered = 0 if stopped else int(gather_sweeps)

    if matrix_free:
        residual = float(np.abs(dB).max()) / problem.scale
    else:
        residual = float(np.abs(R * (problem.matrix @ dB)).max()) / problem.scale
    return Solution(
        radiosity=view_B,
        iterations=int(stats[0]),
        residual=residual,
        history=history,
        method="progressive",
        converged=converged,
        stopped=stopped,
        unshot=view_dB,
        ambient=problem.channel_value(ambient_term(dB, R, areas)),
        tol=tol,
        elapsed=clock(),
        reflectance=reflect,
        gather_sweeps=gathered,
    )


def _positive_int(v, name: str) -> int:
    try:
        k = int(v)
    except (TypeError, ValueError):
        raise RadiosityError(f"{name} must be a positive integer, got {v!r}") from None
    if k < 1 or k != v:
        raise RadiosityError(f"{name} must be a positive integer, got {v!r}")
    return k
