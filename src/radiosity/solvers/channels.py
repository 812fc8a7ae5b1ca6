"""One form-factor matrix per colour channel, solved as one block-diagonal system.

Tinted glass passes a different fraction of each channel between patches
(docs/glass.md), so the radiosity equation of channel c has its own matrix:
``B_c = E_c + R_c F_c B_c``. The channels do not couple, so the c systems are
stacked into one of ``c n`` unknowns with the block-diagonal matrix
``diag(F_1, ..., F_c)`` and solved by any method of :func:`radiosity.solvers.solve`
unchanged: the same stopping measures (over all channels at once, as for a
shared matrix), the same callbacks, whose states are handed on with their
arrays turned back into ``(n, c)``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from radiosity.errors import RadiosityError

__all__ = ["solve_channels"]


def _unstack(x, n, c):
    """(c n,) channel-major stack to (n, c); scalars and None pass."""
    if x is None or np.ndim(x) == 0:
        return x
    return np.asarray(x).reshape(c, n).T


def solve_channels(matrices, reflectance, emission, *, areas=None, callback=None, **kw):
    """:func:`radiosity.solvers.solve` with one matrix per channel.

    Parameters
    ----------
    matrices : sequence of c (n, n) scipy.sparse matrices
        ``F_c``, row i from patch i, of channel c.
    reflectance, emission : (n, c) array_like
    areas : (n,) array_like, optional
    callback : callable, optional
        Gets each state with ``radiosity``, ``unshot``, ``reflectance`` as (n, c)
        and the ambient term per channel.
    **kw
        As :func:`radiosity.solvers.solve` (method, tol, max_iterations, options).

    Returns
    -------
    Solution
        ``radiosity`` (and ``unshot``) (n, c); ``ambient`` per channel.
    """
    from . import solve
    from .progressive import ambient_term

    R = np.asarray(reflectance, dtype=np.float64)
    E = np.asarray(emission, dtype=np.float64)
    c = len(matrices)
    n = matrices[0].shape[0]
    if R.shape != (n, c) or E.shape != (n, c):
        raise RadiosityError(f"reflectance and emission must be ({n}, {c}) for {c} matrices")
    big = sp.block_diag([sp.csr_matrix(m) for m in matrices], format="csr")
    a = None if areas is None else np.tile(np.asarray(areas, dtype=np.float64), c)

    def ambient(unshot, refl):
        if unshot is None or areas is None:
            return 0.0
        return ambient_term(unshot, refl, np.asarray(areas, dtype=np.float64))

    wrapped = None
    if callback is not None:
        def wrapped(state):
            refl = _unstack(state.reflectance, n, c)
            unshot = _unstack(state.unshot, n, c)
            return callback(replace(state, radiosity=_unstack(state.radiosity, n, c),
                                    unshot=unshot, reflectance=refl,
                                    ambient=ambient(unshot, refl)))

    sol = solve(big, R.T.reshape(-1), E.T.reshape(-1), areas=a, callback=wrapped, **kw)
    sol.radiosity = _unstack(sol.radiosity, n, c)
    sol.unshot = _unstack(sol.unshot, n, c)
    if sol.reflectance is not None:
        sol.reflectance = _unstack(sol.reflectance, n, c)
    sol.ambient = ambient(sol.unshot, R)
    return sol
