"""Sparse rows from dense chunks: the one CSR assembly of the row-by-row form factor methods.

The hemicube, the ray-cast hemicube and the element gathering compute a few
hundred rows at a time as a dense ``(k, m)`` block. :class:`CSRBuilder` keeps
only their nonzeros, in arrays allocated once and grown geometrically, so the
peak memory is about the finished matrix plus one dense block (no list of
per-chunk pieces to concatenate at the end).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

from ..jit import njit

__all__ = ["CSRBuilder"]

_GROWTH = 1.25
_INT32_MAX = 2 ** 31 - 1


@njit(parallel=True)
def _row_counts(rows):
    counts = np.zeros(rows.shape[0], np.int64)
    for r in nb.prange(rows.shape[0]):
        c = 0
        for j in range(rows.shape[1]):
            if rows[r, j] != 0.0:
                c += 1
        counts[r] = c
    return counts


@njit(parallel=True)
def _scatter_rows(rows, starts, indices, data):
    """Row r's nonzeros, in column order, into the CSR arrays from starts[r] on."""
    for r in nb.prange(rows.shape[0]):
        q = starts[r]
        for j in range(rows.shape[1]):
            if rows[r, j] != 0.0:
                indices[q] = j
                data[q] = rows[r, j]
                q += 1


def _grow(a: np.ndarray, size: int) -> np.ndarray:
    out = np.empty(size, dtype=a.dtype)
    out[:len(a)] = a
    return out


class CSRBuilder:
    """A CSR matrix assembled from consecutive dense blocks of rows.

    Parameters
    ----------
    shape : (int, int)
        ``(n_rows, n_cols)`` of the finished matrix.
    capacity : int, optional
        Nonzeros to allocate for at first. Default: estimated from the first
        block's density (times 1.1, plus 1024). Either way the arrays grow by a
        quarter (or to what a block needs) when full.
    dtype : numpy dtype, default float32
        Of the stored values; a block of another float type is rounded to it.

    Examples
    --------
    >>> b = CSRBuilder((3, 4))
    >>> b.append(np.array([[0, 1.5, 0, 0], [0, 0, 0, 0]]))
    >>> b.append(np.array([[2.0, 0, 0, 3.0]]))
    >>> b.tocsr().toarray().tolist()
    [[0.0, 1.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 3.0]]
    """

    def __init__(self, shape, capacity: int | None = None, dtype=np.float32):
        self.shape = (int(shape[0]), int(shape[1]))
        self._capacity = capacity
        self._indptr = np.zeros(self.shape[0] + 1, np.int64)
        self._indices = np.empty(0 if capacity is None else int(capacity), np.int32)
        self._data = np.empty(len(self._indices), dtype)
        self._rows = 0
        self._nnz = 0

    @property
    def n_rows(self) -> int:
        """Rows appended so far."""
        return self._rows

    def append(self, rows: np.ndarray) -> None:
        """Add the next ``k`` rows of the matrix.

        Parameters
        ----------
        rows : (k, n_cols) float array_like
            Dense values; exact zeros are not stored. Rows follow the ones
            appended before.
        """
        rows = np.ascontiguousarray(rows)
        k = rows.shape[0]
        if rows.ndim != 2 or rows.shape[1] != self.shape[1]:
            raise ValueError(f"rows must have shape (k, {self.shape[1]}), got {rows.shape}")
        if self._rows + k > self.shape[0]:
            raise ValueError(f"{self._rows + k} rows appended to a matrix of {self.shape[0]}")
        if k == 0:
            return
        counts = _row_counts(rows)
        ends = self._nnz + np.cumsum(counts)
        need = int(ends[-1])
        self._reserve(need, need / k)
        _scatter_rows(rows, ends - counts, self._indices, self._data)
        self._indptr[self._rows + 1:self._rows + k + 1] = ends
        self._rows += k
        self._nnz = need

    def _reserve(self, need: int, per_row: float) -> None:
        """Room for ``need`` entries; the first block sizes the buffers for the whole
        matrix from its ``per_row`` entries (10% spare), later ones grow them."""
        if self._capacity is None:
            self._capacity = int(per_row * self.shape[0] * 1.1) + 1024
            self._indices = np.empty(max(self._capacity, need), np.int32)
            self._data = np.empty(len(self._indices), self._data.dtype)
        elif need > len(self._data):
            grow = max(need, int(len(self._data) * _GROWTH))
            self._indices = _grow(self._indices, grow)
            self._data = _grow(self._data, grow)

    def append_sparse(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray) -> None:
        """Add the next ``k`` rows given in CSR form (a block computed elsewhere).

        Parameters
        ----------
        indptr : (k + 1,) int array
            Offsets of each row's entries in ``indices`` and ``data``, from 0.
        indices : (nnz,) int array
            Column of each entry, sorted within each row.
        data : (nnz,) float array
            Values; rounded to the builder's dtype.
        """
        indptr = np.asarray(indptr, dtype=np.int64)
        k, nnz = len(indptr) - 1, int(indptr[-1])
        if k < 0 or indptr[0] != 0 or len(indices) != nnz or len(data) != nnz:
            raise ValueError("indptr must start at 0 and end at len(indices) == len(data)")
        if self._rows + k > self.shape[0]:
            raise ValueError(f"{self._rows + k} rows appended to a matrix of {self.shape[0]}")
        need = self._nnz + nnz
        self._reserve(need, nnz / max(k, 1))
        self._indices[self._nnz:need] = indices
        self._data[self._nnz:need] = data
        self._indptr[self._rows + 1:self._rows + k + 1] = self._nnz + indptr[1:]
        self._rows += k
        self._nnz = need

    def tocsr(self) -> sp.csr_matrix:
        """The matrix: ``(n_rows, n_cols)`` CSR, sorted indices, no explicit zeros.

        Rows never appended are empty. The builder's arrays are shrunk in place
        and handed to the matrix (a copy would double the peak for a moment),
        so the builder must not be used afterwards. Indices are int32; so is
        ``indptr`` while the nonzeros fit in it.
        """
        nnz = self._nnz
        self._indptr[self._rows + 1:] = nnz
        self._data.resize(nnz, refcheck=False)
        self._indices.resize(nnz, refcheck=False)
        indptr = self._indptr
        if nnz < _INT32_MAX:
            indptr = indptr.astype(np.int32)   # else scipy upcasts the indices to match
        F = sp.csr_matrix((self._data, self._indices, indptr), shape=self.shape)
        F.has_sorted_indices = True        # each row is written in column order
        return F
