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

Every interpolation mode returns a :class:`Shading`: the geometry and values
the rasterizer draws and the glTF export writes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import corner_smooth_groups

__all__ = ["Shading", "vertex_values", "flat_shading", "gouraud_shading"]


@dataclass(frozen=True)
class Shading:
    """Display geometry and values, ready for ``render_image`` or a glTF file.

    Exactly one of ``vertex_values`` (interpolated) and ``cell_values`` (each
    cell constant) is set. Values keep the units they came in (radiance
    L = B / pi, W sr^-1 m^-2, for an image).

    Attributes
    ----------
    vertices : (W, 3) float64
        Positions in scene units.
    cells : (N, 4) int64
        Quads or triangles (-1 last) into ``vertices``, counter-clockwise from the front.
    vertex_values : (W,) or (W, C) float64 or None
        Per-vertex values to interpolate linearly (Gouraud, cubic), or None.
    cell_values : (N,) or (N, C) float64 or None
        Per-cell constants (flat), or None.
    cell_element : (N,) int64
        The mesh element each cell shows (its surface is
        ``mesh.element_surface[cell_element]``).
    """

    vertices: np.ndarray
    cells: np.ndarray
    vertex_values: np.ndarray | None
    cell_values: np.ndarray | None
    cell_element: np.ndarray

    def unshared(self) -> "Shading":
        """The same picture with every cell on its own corners, values at the vertices.

        For formats that only interpolate vertex values (glTF): a flat cell's
        corners all carry its constant, so nothing blends across cell edges.

        Returns
        -------
        Shading
            ``vertices`` (K, 3) with K the number of corners (4 per quad, 3 per
            triangle, in row-major order), ``cells`` (N, 4) into them,
            ``vertex_values`` (K, ...) set, ``cell_values`` as before.
        """
        corner = self.cells >= 0
        counts = corner.sum(axis=1)
        if self.cell_values is not None:
            values = np.repeat(np.asarray(self.cell_values), counts, axis=0)
        else:
            values = np.asarray(self.vertex_values)[self.cells[corner]]
        cells = np.full(self.cells.shape, -1, dtype=np.int64)
        cells[corner] = np.arange(int(corner.sum()))
        return Shading(self.vertices[self.cells[corner]], cells, values, self.cell_values,
                       self.cell_element)


def _as_values(mesh, element_values):
    vals = np.asarray(element_values, dtype=np.float64)
    if vals.shape[:1] != (mesh.n_elements,) or vals.ndim not in (1, 2):
        raise ValueError(f"element values must have shape (E,) or (E, C) with E = "
                         f"{mesh.n_elements}, got {vals.shape}")
    return vals


def vertex_values(mesh, element_values, crease_angle_deg: float = 30.0):
    """Average element values to the vertices, split at creases.

    Each shading vertex gets the area-weighted mean of the values of the elements
    in its smooth group: ``B_v = sum_e A_e B_e / sum_e A_e``. Vertices are never
    shared across surfaces (a property of the mesh) and are split where elements
    meeting there differ in normal by more than ``crease_angle_deg``. Linear in
    the values: radiosity in gives radiosity, radiance in gives radiance.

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


def flat_shading(mesh, element_values, *, crease_angle_deg: float = 30.0) -> Shading:
    """Flat shading: each element drawn as a constant, its own value.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_values : (E,) or (E, C) array_like
    crease_angle_deg : float
        Not used (nothing is averaged); accepted like every interpolation mode.

    Returns
    -------
    Shading
        ``mesh.vertices`` and ``mesh.elements`` with ``cell_values`` set.
    """
    vals = _as_values(mesh, element_values)
    return Shading(mesh.vertices, mesh.elements, None, vals, np.arange(mesh.n_elements))


def gouraud_shading(mesh, element_values, *, crease_angle_deg: float = 30.0) -> Shading:
    """Gouraud shading: :func:`vertex_values` (same arguments) as a :class:`Shading`.

    The shading vertices (crease vertices split) carry ``vertex_values``; the
    cells are the elements, re-indexed.
    """
    verts, cells, vals = vertex_values(mesh, element_values, crease_angle_deg)
    return Shading(verts, cells, vals, None, np.arange(len(cells)))

