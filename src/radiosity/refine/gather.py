"""Element radiosity gathered from a patch solution (Cohen et al. 1986).

The global solve runs on patches; elements only gather. With ``F_ej`` the form
factor from element e to patch j (a hemicube at the element's centroid whose
receivers are the patches),

    B_e = E_e + rho_e * sum_j F_ej B_j .

This is the *substructuring* of the lecture: the patch radiosities are what
the elements see, and because a patch's radiosity is the area-weighted mean of
its elements' (``B_i ~ sum_e A_e B_e / A_i``), how a patch is cut into elements
barely changes the global solution, so elements can be refined after the solve
without solving again. For an element equal to its patch the hemicube is the
patch's own, so gathering reproduces the patch solution (to the solver's
tolerance).

:func:`patch_matrix_from_elements` goes the other way: the patch-to-patch form
factors as the area-weighted mean of the element rows, ``F_ij = sum_{e in i}
A_e F_ej / A_i``, a better estimate of F once elements resolve the shadows on a
patch (the hemicube at one centroid sees one point of a half-shadowed patch).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

__all__ = ["gather_elements", "element_rows", "patch_matrix_from_elements"]

_CHUNK = 256
_MAX_EMITTER_SAMPLES = 1024       # visibility samples per element over all emitting patches


def element_rows(mesh, elements=None, *, resolution: int | None = None, progress=None,
                 transmission=None) -> sp.csr_matrix:
    """Form factors ``F_ej`` from elements to patches, as CSR float32 (n, P).

    Parameters
    ----------
    mesh : Mesh
    elements : (n,) int array_like, optional
        Which elements (default all), in the order of the rows returned.
    resolution : int, optional
        Hemicube resolution (default: :func:`radiosity.formfactors.auto_resolution`) (even).
    progress : callable, optional
        Called with the number of rows finished after each chunk.
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch: light crosses panes
        (:class:`radiosity.formfactors.HemicubeRows`).
    """
    from ..formfactors.hemicube import HemicubeRows
    from ..formfactors.sparse import CSRBuilder

    rows = HemicubeRows(mesh, resolution, senders="elements", transmission=transmission)
    if elements is None:
        elements = np.arange(mesh.n_elements)
    elements = np.asarray(elements, dtype=np.int64)
    out = CSRBuilder((len(elements), mesh.n_patches))
    for start in range(0, len(elements), _CHUNK):
        dense = rows.rows_dense(elements[start:start + _CHUNK])
        out.append(dense)
        if progress is not None:
            progress(len(dense))
    return out.tocsr()


def emitter_form_factors(mesh, elements, *, samples: int = 4, rays=None,
                         transmission=None) -> tuple:
    """Form factors from element centroids to the emitting patches, with shadows.

    Lambert's contour formula gives the unoccluded point-to-polygon form factor
    exactly (:func:`radiosity.formfactors.lambert.point_to_polygons`); the
    visible fraction comes from rays to a fixed ``samples x samples`` stratified
    pattern on each emitting patch, weighted by the point-to-point kernel
    ``cos cos / r^2`` (a ratio estimator: exact when the patch is wholly seen or
    wholly hidden). No pixels, so no aliasing of a small, bright light. With
    many emitting patches the pattern shrinks to keep about 1024 rays per
    element. With glass (``transmission``, per patch, for the ray scene built
    when ``rays`` is not given), a ray through panes counts their
    luminance-weighted transmittance: a lamp behind a glass cover is seen.

    Returns
    -------
    emitters : (m,) int64
        The emitting patches (columns).
    F : (n, m) float64
    """
    from ..formfactors.lambert import point_to_polygons
    from ..rays import RayScene

    elements = np.asarray(elements, dtype=np.int64)
    emitting = np.any(mesh.emitted_radiance > 0, axis=1)[mesh.patch_surface]
    em = np.nonzero(emitting)[0]
    n = len(elements)
    if len(em) == 0 or n == 0:
        return em, np.zeros((n, len(em)))
    pts = mesh.element_centroid[elements]
    nrm = mesh.element_normal[elements]
    cells = mesh.patches[em]
    # keep the rays bounded for scenes with many emitting patches
    samples = max(1, min(int(samples), int(math.sqrt(_MAX_EMITTER_SAMPLES / len(em)))))
    F = point_to_polygons(pts, nrm, mesh.vertices, cells)
    # only the emitters' fronts emit
    front = np.einsum("nmk,mk->nm", pts[:, None, :] - mesh.patch_centroid[em][None],
                      mesh.patch_normal[em]) > 0
    F = np.where(front & (F > 0), F, 0.0)
    if rays is None:
        from ..formfactors.raycast import per_channel
        rays = RayScene(mesh.vertices, mesh.patches,
                        transmission=per_channel(transmission, mesh.n_patches))
    # stratified sample points on each emitting patch (quads bilinear, triangles folded)
    g = (np.arange(samples) + 0.5) / samples
    su, sv = [a.ravel() for a in np.meshgrid(g, g, indexing="ij")]
    V = np.ones_like(F)
    need = np.argwhere(F > 0)
    if len(need) == 0:
        return em, F
    for jj, j in enumerate(em):
        rows_j = need[need[:, 1] == jj, 0]
        if len(rows_j) == 0:
            continue
        c = mesh.vertices[mesh.patches[j][mesh.patches[j] >= 0]]
        if len(c) == 4:
            q = ((1 - su) * (1 - sv))[:, None] * c[0] + (su * (1 - sv))[:, None] * c[1] \
                + (su * sv)[:, None] * c[2] + ((1 - su) * sv)[:, None] * c[3]
        else:
            a, b = np.where(su + sv > 1, 1 - sv, su), np.where(su + sv > 1, 1 - su, sv)
            q = c[0] + a[:, None] * (c[1] - c[0]) + b[:, None] * (c[2] - c[0])
        nj = mesh.patch_normal[j]
        P = np.repeat(pts[rows_j], len(q), axis=0)
        N = np.repeat(nrm[rows_j], len(q), axis=0)
        Q = np.tile(q, (len(rows_j), 1))
        d = Q - P
        r2 = np.einsum("ij,ij->i", d, d)
        w = np.maximum(np.einsum("ij,ij->i", d, N), 0) * np.maximum(-(d @ nj), 0) / np.maximum(r2 * r2, 1e-300)
        vis = (rays.luminous_transmitted if rays.has_glass else rays.visible)(
            P, Q, N, np.broadcast_to(nj, Q.shape))
        w = w.reshape(len(rows_j), -1)
        vis = vis.reshape(len(rows_j), -1)
        tot = w.sum(axis=1)
        V[rows_j, jj] = np.where(tot > 0, (w * vis).sum(axis=1) / np.where(tot > 0, tot, 1), 1.0)
    return em, F * V


def gather_elements(mesh, patch_radiosity, elements=None, *, resolution: int | None = None,
                    rows=None, return_rows: bool = False, direct: str = "hemicube",
                    direct_samples: int = 4, irradiance=None, transmission=None):
    """Element radiosity ``B_e = E_e + rho_e sum_j F_ej B_j`` from a patch solution.

    Parameters
    ----------
    mesh : Mesh
    patch_radiosity : (P, C) or (P,) array_like
        The solved patch radiosity B (W m^-2).
    elements : (n,) int array_like, optional
        Elements to gather (default all).
    resolution : int, optional
        Hemicube resolution (default: :func:`radiosity.formfactors.auto_resolution`) of the element hemicubes.
    rows : scipy.sparse matrix, optional
        Precomputed ``element_rows(mesh, elements)``.
    return_rows : bool
        Also return the (n, P) rows used.
    direct : {"hemicube", "exact"}
        How the emitting patches are gathered: through the hemicube like every
        other patch, or by :func:`emitter_form_factors` (Lambert's formula and
        ray-traced visibility), which does not alias the light.
    direct_samples : int
        Visibility samples per emitting patch and direction (``"exact"``).
    irradiance : callable, optional
        ``irradiance(mesh, elements) -> (n, 3)`` direct irradiance from lights
        that are not patches (point, spot, sun; W per square unit), added to
        what the element gathers: ``B_e = E_e + rho_e (H_e + sum_j F_ej B_j)``.
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch: gathered light crosses panes.

    Returns
    -------
    (n, C) float64 radiosity of the elements (and the rows when asked).
    """
    B = np.asarray(patch_radiosity, dtype=np.float64)
    flat = B.ndim == 1
    B2 = B.reshape(mesh.n_patches, -1)
    if elements is None:
        elements = np.arange(mesh.n_elements)
    elements = np.asarray(elements, dtype=np.int64)
    if rows is None:
        rows = element_rows(mesh, elements, resolution=resolution, transmission=transmission)
    surf = mesh.element_surface[elements]
    rho = mesh.reflectance[surf]
    emit = np.pi * mesh.emitted_radiance[surf]
    if B2.shape[1] != rho.shape[1]:
        rho = rho.mean(axis=1, keepdims=True) * np.ones((1, B2.shape[1]))
        emit = emit.mean(axis=1, keepdims=True) * np.ones((1, B2.shape[1]))
    if direct == "exact":
        em, Fd = emitter_form_factors(mesh, elements, samples=direct_samples,
                                      transmission=transmission)
        keep = np.ones(mesh.n_patches)
        keep[em] = 0.0
        gathered = np.asarray(rows @ (B2 * keep[:, None])) + Fd @ B2[em]
    elif direct == "hemicube":
        gathered = np.asarray(rows @ B2)
    else:
        raise ValueError(f"direct must be 'hemicube' or 'exact', not {direct!r}")
    if irradiance is not None:
        h = np.asarray(irradiance(mesh, elements), dtype=np.float64).reshape(len(elements), -1)
        gathered = gathered + (h if h.shape[1] == gathered.shape[1]
                               else h.mean(axis=1, keepdims=True))
    out = emit + rho * gathered
    if flat:
        out = out[:, 0]
    return (out, rows) if return_rows else out


def patch_matrix_from_elements(mesh, rows) -> sp.csr_matrix:
    """Patch form factors as area-weighted means of element rows (all elements, in order).

    ``F_ij = sum_{e in i} A_e F_ej / A_i``; ``rows`` is ``element_rows(mesh)``.
    """
    a = mesh.element_area
    pa = np.bincount(mesh.element_patch, weights=a, minlength=mesh.n_patches)
    w = a / pa[mesh.element_patch]
    W = sp.csr_matrix((w, (mesh.element_patch, np.arange(mesh.n_elements))),
                      shape=(mesh.n_patches, mesh.n_elements))
    return (W @ rows).astype(np.float32).tocsr()
