"""Surface-to-surface view factors from patch form factors."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["surface_view_factors"]


def surface_view_factors(mesh, F) -> np.ndarray:
    """Area-weighted aggregate of patch form factors, (S, S) float64.

    F_SU = sum_{i in S} A_i sum_{j in U} F_ij / A_S: the fraction of the energy
    leaving surface S (uniformly, as a diffuse emitter) that reaches surface U.

    Parameters
    ----------
    mesh : Mesh
    F : (P, P) sparse or dense
        Patch form factors, row i from patch i.
    """
    n_s = len(mesh.surface_names)
    member = sp.csr_matrix((np.ones(mesh.n_patches), (np.arange(mesh.n_patches),
                                                      mesh.patch_surface)),
                           shape=(mesh.n_patches, n_s))
    Fa = sp.csr_matrix(F, dtype=np.float64)
    weighted = sp.diags(mesh.patch_area) @ Fa
    total = (member.T @ weighted @ member).toarray()
    return total / mesh.surface_area()[:, None]
