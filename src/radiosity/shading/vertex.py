"""Element values to display values: flat, or averaged to the vertices (Gouraud).

The radiosity solve gives one value per element (constant over the element).
Gouraud display needs one value per vertex: step 4 of the classic pipeline
(Cohen & Greenberg 1985) averages the values of the elements around each vertex,
weighted by element area, and the renderer interpolates them linearly.

Averaging must not blur across real discontinuities of the surface:

- across surfaces it cannot, because the mesh never shares a vertex between
  surfaces;
- across creases (the faces of a block are one surface but meet at 90 degrees)
  the vertex is split: elements around a vertex are grouped into *smooth groups*,
  elements joined through a shared edge whose dihedral angle is within the crease
  angle, and each group gets its own shading vertex.

Everything here is linear in the values and does not care about units: pass
radiosity or radiance, get the same back.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..geometry import corner_smooth_groups

__all__ = ["vertex_radiosity", "flat_values"]


def _as_values(mesh, element_values):
    vals = np.asarray(element_values, dtype=np.float64)
    if vals.shape[:1] != (mesh.n_elements,) or vals.ndim not in (1, 2):
        raise ValueError(f"element values must have shape (E,) or (E, C) with E = "
                         f"{mesh.n_elements}, got {vals.shape}")
    return vals


def vertex_radiosity(mesh, element_values, crease_angle_deg: float = 30.0):
    """Average element values to the vertices, split at creases.

    Each shading vertex gets the area-weighted mean of the values of the elements
    in its smooth group: ``B_v = sum_e A_e B_e / sum_e A_e``. Vertices are never
    shared across surfaces (a property of the mesh) and are split where elements
    meeting there differ in normal by more than ``crease_angle_deg``.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_values : (E,) or (E, C) array_like
        One value per element (radiosity B in W m^-2, or radiance, per channel).
    crease_angle_deg : float, default 30
        Largest angle between element normals, in degrees, that still averages.
        180 never splits; 0 splits at every fold.

    Returns
    -------
    shading_vertices : (W, 3) float64
        Positions in scene units, W >= V. The first V are ``mesh.vertices``; the
        rest duplicate crease vertices, one per extra smooth group.
    shading_cells : (E, 4) int64
        ``mesh.elements`` re-indexed into ``shading_vertices`` (-1 kept).
    values : (W,) or (W, C) float64
        Averaged values, same units and trailing shape as ``element_values``.
        A vertex no element uses gets 0.
    """
    vals = _as_values(mesh, element_values)
    n_vertices = len(mesh.vertices)
    cells, source = corner_smooth_groups(mesh.elements, mesh.element_normal, n_vertices,
                                         crease_angle_deg)
    n_shading = len(source)
    valid = cells >= 0
    cell_of, col = np.nonzero(valid)
    sv = cells[cell_of, col]
    area = mesh.element_area[cell_of]
    v2 = vals.reshape(len(vals), -1)
    weight = np.bincount(sv, weights=area, minlength=n_shading)
    count = np.bincount(sv, minlength=n_shading).astype(np.float64)
    out = np.zeros((n_shading, v2.shape[1]))
    for ch in range(v2.shape[1]):                    # channels, not elements
        num = np.bincount(sv, weights=area * v2[cell_of, ch], minlength=n_shading)
        plain = np.bincount(sv, weights=v2[cell_of, ch], minlength=n_shading)
        # Groups of zero-area (degenerate) elements fall back to the plain mean.
        out[:, ch] = np.where(weight > 0, num / np.where(weight > 0, weight, 1.0),
                              plain / np.maximum(count, 1.0))
    values = out.reshape((n_shading,) + vals.shape[1:])
    return mesh.vertices[source], cells, values


def flat_values(mesh, element_values):
    """Flat shading: each element shows its own value.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_values : (E,) or (E, C) array_like

    Returns
    -------
    vertices : (V, 3) float64
        ``mesh.vertices``.
    cells : (E, 4) int64
        ``mesh.elements``.
    cell_values : (E,) or (E, C) float64
        The element values, for the renderer's ``flat_values``.
    """
    vals = _as_values(mesh, element_values)
    return mesh.vertices, mesh.elements, vals
