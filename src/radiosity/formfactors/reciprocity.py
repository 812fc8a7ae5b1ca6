"""Reciprocity (A_i F_ij = A_j F_ji) and closure (rows sum to 1): enforce and measure.

The hemicube computes each row from one point of the sending patch, so its
matrix is only approximately reciprocal. Two remedies, both keeping the
sparsity pattern's union:

- ``"average"``: replace A_i F_ij and A_j F_ji by their mean (Cohen & Wallace,
  section 4.11); errors of the two one-sided estimates partly cancel.
- ``"upper"``: keep the entries with i < j as computed and derive the others,
  F_ji = F_ij A_i / A_j: the lecture's "only half need be computed". Useful
  where the half is cheaper to compute (the exact method), and a test of how
  much one-sided error the other half carried.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import RadiosityError

__all__ = ["make_reciprocal", "reciprocity_error", "closure_error"]


def make_reciprocal(F, areas: np.ndarray, mode: str = "average") -> sp.csr_matrix:
    """A reciprocal version of ``F`` (CSR float32).

    Parameters
    ----------
    F : (P, P) sparse or dense
    areas : (P,) float
        Patch areas.
    mode : {"average", "upper"}
    """
    F = sp.csr_matrix(F, dtype=np.float64)
    a = np.asarray(areas, dtype=np.float64)
    AF = sp.diags(a) @ F                       # energy-like, symmetric when reciprocal
    if mode == "average":
        S = 0.5 * (AF + AF.T)
    elif mode == "upper":
        U = sp.triu(AF, k=1)
        S = U + U.T
    else:
        raise RadiosityError(f"unknown reciprocity mode '{mode}' (average or upper)")
    out = sp.diags(1.0 / a) @ S
    out = sp.csr_matrix(out, dtype=np.float32)
    out.eliminate_zeros()
    out.sort_indices()
    return out


def reciprocity_error(F, areas: np.ndarray) -> float:
    """Relative asymmetry of A F: ||A F - (A F)^T||_1 / ||A F||_1 (sums of absolute entries)."""
    F = sp.csr_matrix(F, dtype=np.float64)
    AF = sp.diags(np.asarray(areas, dtype=np.float64)) @ F
    total = abs(AF).sum()
    return float(abs(AF - AF.T).sum() / total) if total else 0.0


def closure_error(F) -> float:
    """Largest deviation of a row sum from 1 (meaningful in a closed room)."""
    rows = np.asarray(sp.csr_matrix(F, dtype=np.float64).sum(axis=1)).ravel()
    return float(np.abs(rows - 1.0).max()) if len(rows) else 0.0
