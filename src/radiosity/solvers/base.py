"""Shared pieces of the solvers: inputs, row oracles, results, progress reports.

Everything here is independent of how the form factors were made: the solvers
see an ``(n, n)`` matrix ``F`` (row ``i`` holds ``F_ij``, the fraction of the
energy leaving patch ``i`` that arrives at patch ``j``) or a *row oracle* that
computes one such row on demand, and solve

    B_i = E_i + R_i * sum_j F_ij B_j            for every patch i and channel,

with ``B`` and ``E`` radiosities (W m^-2, i.e. pi times radiance for a diffuse
surface) and ``R`` the diffuse reflectance in ``[0, 1)``.

Internally every per-patch quantity is a C-contiguous ``(n, c)`` float64 array
(``c`` = 1 for grey, 3 for RGB), so the compiled kernels handle all channels in
one pass over a row.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from radiosity.errors import RadiosityError
from radiosity.jit import njit

__all__ = [
    "RowOracle",
    "MatrixRows",
    "Record",
    "Progress",
    "Solution",
    "relative_residual",
]


# --------------------------------------------------------------------------- #
# Row oracles
# --------------------------------------------------------------------------- #


@runtime_checkable
class RowOracle(Protocol):
    """Anything that can compute one row of the form-factor matrix on demand.

    Attributes
    ----------
    shape : tuple of int
        ``(n, n)``.

    Methods
    -------
    row(i) -> (indices, values)
        Row ``i`` of ``F``: ``indices`` an integer array of patch numbers ``j``
        and ``values`` the matching float array of ``F_ij`` (dimensionless).
        Entries not listed are zero. A hemicube or ray caster placed on patch
        ``i`` produces exactly this.
    """

    shape: tuple[int, int]

    def row(self, i: int) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - protocol
        ...


class MatrixRows:
    """Adapter presenting a stored matrix as a :class:`RowOracle`.

    Mainly for tests and comparisons: it lets the matrix-free code path run on
    a matrix whose answer is known.

    Parameters
    ----------
    F : (n, n) array_like or scipy.sparse matrix
        Form factors, row ``i`` holding ``F_ij``.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix, (n, n)
    shape : tuple of int
    calls : int
        Number of rows handed out so far (the "form-factor work" a real oracle
        would have done).
    """

    def __init__(self, F) -> None:
        if sp.issparse(F):
            M = sp.csr_matrix(F, dtype=np.float64, copy=True)
        else:
            M = sp.csr_matrix(np.asarray(F, dtype=np.float64))
        M.sum_duplicates()
        self.matrix = M
        self.shape = M.shape
        self.calls = 0

    def row(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Row ``i`` as ``(indices, values)``; read-only views into the matrix."""
        M = self.matrix
        a, b = M.indptr[i], M.indptr[i + 1]
        self.calls += 1
        idx = M.indices[a:b]
        val = M.data[a:b]
        idx.flags.writeable = False
        val.flags.writeable = False
        return idx, val


def is_oracle(F) -> bool:
    """True for a row oracle (not a numpy array nor a scipy sparse matrix)."""
    if sp.issparse(F) or isinstance(F, np.ndarray):
        return False
    return callable(getattr(F, "row", None)) and hasattr(F, "shape")


# --------------------------------------------------------------------------- #
# Results
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class Record:
    """One entry of :attr:`Solution.history`.

    Attributes
    ----------
    iteration : int
        Sweeps done (Jacobi, Gauss-Seidel), shots done (progressive), or Krylov
        iterations (direct with an iterative inner solver; 1 for LU).
    residual : float
        The quantity the method stops on, dimensionless (see
        ``docs/solvers.md``): the relative change per sweep
        ``max|B_k - B_(k-1)| / max|E|`` for Jacobi and Gauss-Seidel, the
        fraction of emitted energy still unshot for progressive refinement,
        the true relative residual for direct.
    elapsed : float
        Seconds since the solve started.
    work : int
        Cumulative number of matrix entries (form factors) processed.
    rows : int
        Cumulative number of rows or columns of ``F`` fetched (``n`` per sweep,
        one per shot; for a row oracle, the rows it had to compute).
    """

    iteration: int
    residual: float
    elapsed: float
    work: int
    rows: int


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view (the callback may look at the working state, not edit it)."""
    v = a.view()
    v.flags.writeable = False
    return v


def _display(radiosity, reflectance, ambient, use_ambient):
    if not use_ambient or ambient is None or np.all(np.asarray(ambient) == 0):
        return np.array(radiosity, copy=True)
    return radiosity + reflectance * ambient


@dataclass(frozen=True)
class Progress:
    """State handed to the callback during a solve.

    The arrays are read-only views of the solver's working state, valid only
    during the call: copy them to keep them.

    Attributes
    ----------
    method : str
    iteration : int
        Sweeps or shots done so far.
    residual : float
        Current value of the stopping measure (see :class:`Record`).
    elapsed : float
        Seconds since the solve started.
    work : int
        Cumulative matrix entries processed.
    radiosity : ndarray, shape of the solution, W m^-2
        Current estimate (for progressive: the gathered radiosity, without the
        ambient term).
    unshot : ndarray or None
        Progressive only: unshot radiosity, same shape as ``radiosity``.
    ambient : ndarray or float
        Progressive only (else 0): the ambient radiosity, one per channel.
    """

    method: str
    iteration: int
    residual: float
    elapsed: float
    work: int
    radiosity: np.ndarray
    unshot: np.ndarray | None
    ambient: np.ndarray | float
    reflectance: np.ndarray = field(repr=False)

    def display_radiosity(self, ambient: bool = True) -> np.ndarray:
        """Estimate for display: ``radiosity + reflectance * ambient``.

        Returns a new array with the shape of ``radiosity`` (W m^-2).
        """
        return _display(self.radiosity, self.reflectance, self.ambient, ambient)


@dataclass
class Solution:
    """Result of :func:`radiosity.solvers.solve`.

    Attributes
    ----------
    radiosity : ndarray, (n,) or (n, c), W m^-2
        Radiosity per patch, shape of ``emission`` broadcast with
        ``reflectance``.
    iterations : int
        Sweeps (Jacobi, Gauss-Seidel), shots (progressive), Krylov iterations
        or 1 (direct).
    residual : float
        Relative residual ``max|E + R F B - B| / max|E|`` of ``radiosity``
        (max-abs over all patches and channels). For matrix-free progressive
        refinement, where it would need every row, the bound
        ``max|dB| / max|E|`` instead (valid when rows of ``F`` sum to <= 1).
    history : list of Record
        One record per sweep (Jacobi, Gauss-Seidel), per ``callback_every``
        shots (progressive), or one (direct).
    method : str
    converged : bool
        The stopping measure reached ``tol``.
    stopped : bool
        The callback returned False or the user pressed Ctrl-C.
    unshot : ndarray or None
        Progressive only: unshot radiosity ``dB``, same shape as ``radiosity``
        (after gathering sweeps: the last sweep's change, the light still to
        come to first order).
    ambient : ndarray or float
        Progressive only (else 0): ambient radiosity per channel (Cohen et al.
        1988), ``sum(dB A) / sum(A) / (1 - R_avg)``, W m^-2.
    tol : float
        Tolerance the solve ran with.
    elapsed : float
        Seconds the solve took.
    gather_sweeps : int
        Matrix-free progressive: Gauss-Seidel sweeps on the receivers' own
        rows run after the shooting converged (0: none, or stopped).
    """

    radiosity: np.ndarray
    iterations: int
    residual: float
    history: list[Record]
    method: str
    converged: bool
    stopped: bool = False
    unshot: np.ndarray | None = None
    ambient: np.ndarray | float = 0.0
    tol: float = 0.0
    elapsed: float = 0.0
    reflectance: np.ndarray | None = field(default=None, repr=False)
    gather_sweeps: int = 0

    def display_radiosity(self, ambient: bool = True) -> np.ndarray:
        """Radiosity for display, W m^-2, shape of :attr:`radiosity`.

        With ``ambient=True`` (and a progressive solution) adds the ambient
        term, ``radiosity + reflectance * ambient``: the light still unshot,
        spread uniformly, so that early images are neither too dark nor
        suddenly brighter. Otherwise a copy of :attr:`radiosity`.
        """
        return _display(self.radiosity, self.reflectance, self.ambient, ambient)


# --------------------------------------------------------------------------- #
# Input preparation and validation
# --------------------------------------------------------------------------- #


@dataclass
class Problem:
    """Validated inputs in the solver's internal layout."""

    n: int
    c: int
    out_shape: tuple[int, ...]
    R: np.ndarray           # (n, c) float64, C-contiguous
    E: np.ndarray           # (n, c) float64, C-contiguous
    areas: np.ndarray | None  # (n,) float64
    matrix: sp.csr_matrix | sp.csc_matrix | None
    oracle: object | None
    scale: float            # max|E|, the residual's denominator

    def out(self, a: np.ndarray) -> np.ndarray:
        """(n, c) working array -> user shape (a view when possible)."""
        return a.reshape(self.out_shape) if self.out_shape != a.shape else a

    def channel_value(self, v: np.ndarray):
        """(c,) per-channel value -> float for grey results, else the array."""
        return float(v[0]) if len(self.out_shape) == 1 else v

    def csr(self) -> sp.csr_matrix:
        """The matrix in CSR form, assembling it from the oracle if needed."""
        if self.matrix is None:
            self.matrix = assemble(self.oracle, self.n)
            self.oracle = None
        if self.matrix.format != "csr":
            self.matrix = self.matrix.tocsr()
        return self.matrix


def _as_float_array(x, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise RadiosityError(f"{name} must be an array of numbers") from None
    finite = np.isfinite(a)
    if not finite.all():
        if a.ndim == 0:
            raise RadiosityError(f"{name} is not finite")
        bad = int(np.flatnonzero(~finite.reshape(a.shape[0], -1).all(axis=1))[0])
        raise RadiosityError(f"{name} contains non-finite values (first at patch {bad})")
    return a


def _per_patch(a: np.ndarray, n: int, name: str) -> np.ndarray:
    """(n,) or (n, k) or scalar -> (n, k)."""
    if a.ndim == 0:
        return np.full((n, 1), float(a))
    if a.ndim == 1 and a.shape[0] == n:
        return a.reshape(n, 1)
    if a.ndim == 2 and a.shape[0] == n and a.shape[1] >= 1:
        return a
    raise RadiosityError(
        f"{name} must have shape ({n},) or ({n}, channels) to match {n} patches, got {a.shape}"
    )


def check_matrix(M: sp.spmatrix, name: str = "form factors") -> None:
    """Raise unless every stored entry is finite and non-negative."""
    d = M.data
    if d.size and not np.all(np.isfinite(d)):
        raise RadiosityError(f"{name} contain non-finite values")
    if d.size and d.min() < 0:
        raise RadiosityError(f"{name} must be non-negative (found {d.min():.3g})")


def as_matrix(F, *, keep_csc: bool = False):
    """Sparse or dense input -> CSR (or CSC when given as CSC and wanted), float."""
    if sp.issparse(F):
        if F.ndim != 2:
            raise RadiosityError(f"form-factor matrix must be 2-D, got shape {F.shape}")
        if keep_csc and F.format == "csc":
            M = F
        else:
            M = F.tocsr()
        if M.dtype not in (np.float32, np.float64):
            M = M.astype(np.float64)
        if not M.has_canonical_format:
            # Duplicates would be counted twice by the kernels; copy before
            # touching the caller's matrix.
            M = M.copy()
            M.sum_duplicates()
        return M
    try:
        A = np.asarray(F, dtype=np.float64)
    except (TypeError, ValueError):
        raise RadiosityError(
            "F must be a matrix (numpy or scipy.sparse) or a row oracle with shape and row(i)"
        ) from None
    if A.ndim != 2:
        raise RadiosityError(f"form-factor matrix must be 2-D, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise RadiosityError("form factors contain non-finite values")
    return sp.csr_matrix(A)


def check_row(i: int, idx, val, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate one oracle row; returns (int64 indices, float64 values)."""
    try:
        idx = np.asarray(idx)
        val = np.asarray(val, dtype=np.float64)
    except (TypeError, ValueError):
        raise RadiosityError(f"row oracle returned a malformed row {i}") from None
    if idx.ndim != 1 or val.shape != idx.shape:
        raise RadiosityError(
            f"row oracle returned indices of shape {idx.shape} and values of shape {val.shape} for row {i}"
        )
    if idx.size:
        if not np.issubdtype(idx.dtype, np.integer):
            raise RadiosityError(f"row oracle returned non-integer indices for row {i}")
        if idx.min() < 0 or idx.max() >= n:
            raise RadiosityError(f"row oracle returned a patch index outside 0..{n - 1} for row {i}")
        if not np.all(np.isfinite(val)) or val.min() < 0:
            raise RadiosityError(f"row oracle returned non-finite or negative form factors for row {i}")
    return idx.astype(np.int64, copy=False), val


def assemble(oracle, n: int) -> sp.csr_matrix:
    """Every row of an oracle, stacked into a CSR matrix (O(nnz) memory)."""
    if isinstance(oracle, MatrixRows):
        return oracle.matrix
    idx_parts, val_parts = [], []
    indptr = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        idx, val = check_row(i, *oracle.row(i), n)
        idx_parts.append(idx)
        val_parts.append(val)
        indptr[i + 1] = indptr[i] + idx.size
    indices = np.concatenate(idx_parts) if n else np.zeros(0, np.int64)
    data = np.concatenate(val_parts) if n else np.zeros(0)
    M = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    M.sum_duplicates()
    return M


def prepare(F, reflectance, emission, areas=None, *, keep_csc: bool = False) -> Problem:
    """Validate the inputs and bring them to the internal layout.

    Raises
    ------
    RadiosityError
        On non-finite values, shape mismatches, reflectance outside [0, 1),
        negative emission or form factors, non-positive areas.
    """
    E0 = _as_float_array(emission, "emission")
    if E0.ndim == 0:
        raise RadiosityError("emission must have one value (or one per channel) per patch")
    n = E0.shape[0]
    if E0.ndim > 2:
        raise RadiosityError(f"emission must have shape (n,) or (n, channels), got {E0.shape}")
    E = _per_patch(E0, n, "emission")
    R0 = _as_float_array(reflectance, "reflectance")
    R = _per_patch(R0, n, "reflectance")

    ce, cr = E.shape[1], R.shape[1]
    if ce != cr and 1 not in (ce, cr):
        raise RadiosityError(
            f"reflectance has {cr} channels but emission has {ce}; use one or the same number"
        )
    c = max(ce, cr)
    out_shape = (n,) if (E0.ndim < 2 and R0.ndim < 2) else (n, c)
    E = np.ascontiguousarray(np.broadcast_to(E, (n, c)), dtype=np.float64)
    R = np.ascontiguousarray(np.broadcast_to(R, (n, c)), dtype=np.float64)

    if R.size and (R.min() < 0 or R.max() >= 1):
        bad = int(np.flatnonzero(((R < 0) | (R >= 1)).any(axis=1))[0])
        raise RadiosityError(
            f"reflectance must lie in [0, 1); patch {bad} has {R[bad].tolist() if c > 1 else R[bad, 0]}"
        )
    if E.size and E.min() < 0:
        bad = int(np.flatnonzero((E < 0).any(axis=1))[0])
        raise RadiosityError(f"emission must be non-negative; patch {bad} has a negative value")

    A = None
    if areas is not None:
        A = _as_float_array(areas, "areas")
        if A.shape != (n,):
            raise RadiosityError(f"areas must have shape ({n},), got {A.shape}")
        if n and A.min() <= 0:
            raise RadiosityError(f"areas must be positive; patch {int(np.argmin(A))} has {A.min():g}")
        A = np.ascontiguousarray(A)

    matrix = oracle = None
    if is_oracle(F):
        shape = tuple(F.shape)
        oracle = F
    else:
        matrix = as_matrix(F, keep_csc=keep_csc)
        check_matrix(matrix)
        shape = matrix.shape
    if len(shape) != 2 or shape[0] != shape[1]:
        raise RadiosityError(f"form-factor matrix must be square, got shape {shape}")
    if shape[0] != n:
        raise RadiosityError(
            f"form-factor matrix is {shape[0]} x {shape[1]} but emission has {n} patches"
        )
    scale = float(np.abs(E).max()) if E.size else 0.0
    return Problem(n, c, out_shape, R, E, A, matrix, oracle, scale)


@njit
def _csr_matmul(indptr, indices, data, B, out):
    """out = M @ B for CSR M of any float dtype, accumulated in float64."""
    for i in range(out.shape[0]):
        for c in range(out.shape[1]):
            out[i, c] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            w = np.float64(data[p])
            for c in range(out.shape[1]):
                out[i, c] += w * B[j, c]


def matmul(M, B: np.ndarray) -> np.ndarray:
    """M @ B without scipy's upcast copy of a float32 matrix to float64.

    (A float32 matrix times a float64 array makes scipy copy the matrix's
    values to float64 first: 8 bytes per entry, a gigabyte at 20,000 patches.)
    """
    if sp.issparse(M) and M.format == "csr":
        out = np.empty((M.shape[0], B.shape[1]))
        _csr_matmul(M.indptr, M.indices, M.data, np.ascontiguousarray(B, dtype=np.float64), out)
        return out
    return M @ B


def true_residual(problem: Problem, M, B: np.ndarray) -> float:
    """max|E + R F B - B| / max|E| for a stored matrix ``M`` (CSR or CSC)."""
    if problem.scale == 0:
        return 0.0 if not np.any(B) else float("inf")
    r = problem.E + problem.R * matmul(M, B) - B
    return float(np.abs(r).max() / problem.scale)


def relative_residual(F, reflectance, emission, radiosity) -> float:
    """Relative residual of a radiosity estimate.

    Parameters
    ----------
    F : (n, n) matrix, sparse matrix or RowOracle
    reflectance : (n,) or (n, c) array, in [0, 1)
    emission : (n,) or (n, c) array, W m^-2
    radiosity : array broadcastable to the solution's shape, W m^-2

    Returns
    -------
    float
        ``max|E + R F B - B| / max|E|``, max-abs over all patches and
        channels (0 when nothing emits and ``B`` is zero). A row oracle is
        asked for every row.
    """
    p = prepare(F, reflectance, emission)
    B = np.asarray(radiosity, dtype=np.float64)
    B = np.ascontiguousarray(np.broadcast_to(B.reshape(p.n, -1), (p.n, p.c)))
    return true_residual(p, p.csr(), B)


# --------------------------------------------------------------------------- #
# Driver helpers
# --------------------------------------------------------------------------- #


class Clock:
    """Seconds since construction."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    def __call__(self) -> float:
        return time.perf_counter() - self.t0


def wants_stop(result) -> bool:
    """A callback's answer: False (or another falsy non-None value) stops."""
    return result is not None and not bool(result)


Callback = Callable[[Progress], object]
