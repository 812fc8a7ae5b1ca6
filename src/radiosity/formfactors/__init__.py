"""Form factors: F_ij, the fraction of energy leaving patch i that reaches patch j.

Every method returns a scipy.sparse CSR float32 (P, P) matrix for a mesh, row i
from sending patch i; :func:`form_factors` picks one by name:

- ``hemicube``: the lecture's method, a numba z-buffer rasterizer (the default);
- ``raycast``: the same hemicube, one Embree ray per pixel, rotated and jittered;
- ``exact``: the analytic contour integral over the receiver, quadrature over the
  sender, Embree rays for visibility: the reference the others are checked against.

Beside them: :mod:`.closed_forms` (Howell's catalogue of closed-form view
factors, the tests' and benchmarks' ground truth), :mod:`.lambert` (the exact
point-to-polygon factor), :mod:`.sparse` (the CSR assembly of row-by-row
methods), :mod:`.reciprocity` and :mod:`.aggregate`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import RadiosityError
from .aggregate import surface_view_factors
from .hemicube import (HemicubeRows, auto_resolution, delta_form_factors, hemicube_form_factors,
                       hemicube_resolution)

__all__ = ["form_factors", "channel_form_factors", "tinted_matrices", "luminance_matrix", "hemicube_form_factors", "HemicubeRows", "delta_form_factors",
           "auto_resolution", "hemicube_resolution",
           "METHODS", "MATRIX_METHODS", "surface_view_factors"]


def _hemicube(mesh, resolution, progress, transmission):
    return hemicube_form_factors(mesh, resolution, progress=progress, transmission=transmission)


def _raycast(mesh, resolution, progress, transmission):
    from .raycast import raycast_form_factors
    return raycast_form_factors(mesh, resolution, progress=progress, transmission=transmission)


def _exact(mesh, resolution, progress, transmission):
    from .exact import exact_form_factors
    return exact_form_factors(mesh, progress=progress, transmission=transmission)


#: The methods that give a patch-to-patch matrix, by name: ``fn(mesh, resolution,
#: progress, transmission) -> (P, P) CSR``. The one place a name picks one
#: (:func:`form_factors`); the options, the command line's choices, view factors
#: and thermal exchange take their names from here.
MATRIX_METHODS = {"hemicube": _hemicube, "raycast": _raycast, "exact": _exact}

#: Every form factor method: the matrix ones and ``hierarchical``, which has no
#: patch-to-patch matrix: it is solved with its links
#: (:mod:`radiosity.solvers.hierarchical`, through :func:`radiosity.run`).
METHODS = (*MATRIX_METHODS, "hierarchical")


def form_factors(mesh, method: str = "hemicube", *, resolution: int | None = None, progress=None,
                 reciprocity: str | None = None, transmission=None, cluster=None):
    """Patch-to-patch form factor matrix of ``mesh`` by ``method``.

    Parameters
    ----------
    mesh : Mesh
    method : {"hemicube", "raycast", "exact"}
    resolution : int, optional
        Hemicube resolution (hemicube and raycast); default :func:`auto_resolution`
        of the patch count.
    progress : callable, optional
        Called with the number of rows finished.
    reciprocity : {None, "average", "upper"}
        Make the result reciprocal afterwards (see :mod:`.reciprocity`).
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch (:func:`.direct_light.patch_transmission`):
        light from patch i reaches the patches behind a pane k, times the
        luminance-weighted mean of T_k (docs/glass.md). None or all 0: no glass.
    cluster : int or str or distributed.Client, optional
        Compute the rows in blocks on a Dask cluster (:mod:`.distributed`): N
        local worker processes, a scheduler address, or a Client. The same
        matrix, bit for bit. None: this process only, and Dask is not imported.

    Returns
    -------
    scipy.sparse.csr_matrix, (P, P) float32
        ``F[i, j]``: the dimensionless fraction of the energy leaving patch i
        that arrives at patch j; rows of a closed scene sum to 1 (with glass,
        to more: 1 plus T times the fraction seen through panes).
    """
    resolution = hemicube_resolution(resolution, mesh.n_patches)
    if cluster is not None and method in MATRIX_METHODS:
        from .distributed import connect, distributed_form_factors
        with connect(cluster) as client:
            F = distributed_form_factors(mesh, method, client, resolution=resolution,
                                         progress=progress, transmission=transmission)
    elif method in MATRIX_METHODS:
        F = MATRIX_METHODS[method](mesh, resolution, progress, transmission)
    elif method == "hierarchical":
        raise RadiosityError("method 'hierarchical' has no patch-to-patch form factor matrix: "
                             "it links elements as it solves (radiosity.run or solve_scene)")
    else:
        raise RadiosityError(f"unknown form factor method '{method}' "
                             f"(choose from {', '.join(METHODS)})")
    if reciprocity:
        from .reciprocity import make_reciprocal
        F = make_reciprocal(F, mesh.patch_area, reciprocity)
    return F


def tinted_matrices(transmission) -> int:
    """How many matrices :func:`channel_form_factors` computes for ``transmission``
    (P, 3): the distinct channels of tinted glass, 0 for grey glass or none."""
    if transmission is None:
        return 0
    t = np.asarray(transmission, dtype=np.float64).reshape(-1, 3)
    if np.all(t == t[:, :1]):
        return 0
    return len({t[:, c].tobytes() for c in range(3)})


def channel_form_factors(mesh, method: str, transmission, **kw):
    """One form factor matrix per RGB channel where the glass is tinted; None otherwise.

    With ``transmission`` (P, 3) whose glass patches pass the channels differently,
    each channel's matrix is :func:`form_factors` with that channel's T as a grey
    pane (channels of equal T share one matrix, computed once): the through part
    per channel, exact, at up to three times the cost. For grey glass (or none)
    the luminance-weighted scalar of :func:`form_factors` is already exact, and
    None is returned.

    Parameters
    ----------
    mesh : Mesh
    method : {"hemicube", "raycast", "exact"}
    transmission : (P, 3) array_like or None
    **kw
        As :func:`form_factors` (resolution, progress, reciprocity).

    Returns
    -------
    list of 3 scipy.sparse.csr_matrix, (P, P) float32, or None
    """
    if tinted_matrices(transmission) == 0:
        return None
    t = np.asarray(transmission, dtype=np.float64).reshape(mesh.n_patches, 3)
    made = {}
    out = []
    for c in range(3):
        key = t[:, c].tobytes()
        if key not in made:
            made[key] = form_factors(mesh, method, transmission=t[:, c], **kw)
        out.append(made[key])
    return out


def luminance_matrix(matrices):
    """The luminance-weighted mean (P, P) float32 CSR of three channels' matrices."""
    from ..rays import LUMINANCE

    out = sum(float(w) * m for w, m in zip(LUMINANCE, matrices))
    return sp.csr_matrix(out, dtype=np.float32)
