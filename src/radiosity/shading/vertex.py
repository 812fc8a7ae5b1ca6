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

__all__ = ["vertex_radiosity", "flat_values", "corner_smooth_groups"]


def _as_values(mesh, element_values):
    vals = np.asarray(element_values, dtype=np.float64)
    if vals.shape[:1] != (mesh.n_elements,) or vals.ndim not in (1, 2):
        raise ValueError(f"element values must have shape (E,) or (E, C) with E = "
                         f"{mesh.n_elements}, got {vals.shape}")
    return vals


def corner_smooth_groups(cells: np.ndarray, normals: np.ndarray, n_vertices: int,
                         crease_angle_deg: float = 30.0):
    """Split each vertex's corners into smooth groups; number the groups.

    Two cells sharing an edge are *smoothly joined* at that edge when their unit
    normals differ by at most the crease angle. The corners of one vertex form a
    group when they are connected through smooth joins at edges through that
    vertex. Every vertex's first group keeps the vertex's own index, so a mesh
    without creases maps onto itself; extra groups are numbered from
    ``n_vertices`` up, in order of first appearance.

    Parameters
    ----------
    cells : (N, 4) int64
        Quads, or triangles with -1 in the last column, indexing vertices.
    normals : (N, 3) float64
        Unit normal of each cell (a zero normal joins nothing).
    n_vertices : int
        Number of mesh vertices V.
    crease_angle_deg : float
        Largest angle between normals, in degrees, still shaded as smooth.

    Returns
    -------
    shading_cells : (N, 4) int64
        ``cells`` with each corner renumbered to its shading vertex, -1 kept.
    source_vertex : (W,) int64
        The mesh vertex under each shading vertex, W >= V; ``source_vertex[v] = v``
        for v < V (including vertices no cell uses).
    """
    cells = np.asarray(cells, dtype=np.int64)
    normals = np.asarray(normals, dtype=np.float64)
    n_cells = len(cells)
    valid = cells >= 0
    cell_of, col = np.nonzero(valid)                 # corners, row-major
    n_corners = len(cell_of)
    corner_vertex = cells[cell_of, col]
    corner_id = np.full(cells.shape, -1, dtype=np.int64)
    corner_id[cell_of, col] = np.arange(n_corners)

    # Edges k -> k+1 of every cell; a triangle's third edge wraps 2 -> 0.
    nxt_col = np.array([1, 2, 3, 0])
    nxt = cells[:, nxt_col]
    nxt_id = corner_id[:, nxt_col]
    tri = ~valid[:, 3]
    nxt[tri, 2] = cells[tri, 0]
    nxt_id[tri, 2] = corner_id[tri, 0]
    e_cell, e_col = np.nonzero(valid)
    a, b = cells[e_cell, e_col], nxt[e_cell, e_col]
    ca, cb = corner_id[e_cell, e_col], nxt_id[e_cell, e_col]
    keep = a != b
    a, b, ca, cb, e_cell = a[keep], b[keep], ca[keep], cb[keep], e_cell[keep]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c_lo = np.where(a < b, ca, cb)                   # corner at the lower-numbered end
    c_hi = np.where(a < b, cb, ca)
    # One int64 key per undirected edge; a stable sort keeps cell order within it.
    key = lo * np.int64(max(n_vertices, 1)) + hi
    order = np.argsort(key, kind="stable")
    key, c_lo, c_hi, e_cell = key[order], c_lo[order], c_hi[order], e_cell[order]

    cos_t = np.cos(np.radians(float(crease_angle_deg)))
    rows, cols = [], []
    # Pair every edge record with every later one on the same edge, so that a
    # non-manifold edge (three or more cells) still joins each smooth pair.
    d = 1
    while d < len(key):
        same = key[d:] == key[:-d]
        if not same.any():
            break
        i = np.nonzero(same)[0]
        j = i + d
        ni, nj = normals[e_cell[i]], normals[e_cell[j]]
        smooth = (np.einsum("ij,ij->i", ni, nj) >= cos_t - 1e-12) & (e_cell[i] != e_cell[j])
        i, j = i[smooth], j[smooth]
        rows += [c_lo[i], c_hi[i]]
        cols += [c_lo[j], c_hi[j]]
        d += 1

    if rows:
        r = np.concatenate(rows)
        c = np.concatenate(cols)
        graph = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)),
                           shape=(n_corners, n_corners))
        _, label = connected_components(graph, directed=False)
    else:
        label = np.arange(n_corners)

    # Renumber groups: a vertex's group containing its first corner keeps the
    # vertex index; the others are appended in order of their first corner.
    n_groups = int(label.max()) + 1 if n_corners else 0
    first_corner = np.full(n_groups, n_corners, dtype=np.int64)
    np.minimum.at(first_corner, label, np.arange(n_corners))
    group_vertex = corner_vertex[first_corner] if n_groups else np.zeros(0, np.int64)
    vertex_first = np.full(n_vertices, n_corners, dtype=np.int64)
    np.minimum.at(vertex_first, corner_vertex, np.arange(n_corners))
    is_primary = vertex_first[group_vertex] == first_corner
    extra = np.nonzero(~is_primary)[0]
    extra = extra[np.argsort(first_corner[extra], kind="stable")]
    group_id = np.empty(n_groups, dtype=np.int64)
    group_id[is_primary] = group_vertex[is_primary]
    group_id[extra] = n_vertices + np.arange(len(extra))

    shading_cells = np.full((n_cells, cells.shape[1]), -1, dtype=np.int64)
    shading_cells[cell_of, col] = group_id[label]
    source_vertex = np.concatenate([np.arange(n_vertices, dtype=np.int64),
                                    group_vertex[extra]])
    return shading_cells, source_vertex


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
