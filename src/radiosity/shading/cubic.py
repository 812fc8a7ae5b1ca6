"""C1 (cubic) interpolation of vertex values: Clough-Tocher on each planar face.

Gouraud interpolation is continuous but its gradient jumps at every element
edge (Mach bands); the lecture's cubic interpolation removes the jumps. Per
planar group of shading cells (one surface, one smooth group, one plane), the
vertex values are interpolated with the Clough-Tocher scheme (a C1 piecewise
cubic on a triangulation of the vertices, gradients estimated by minimum-
curvature, scipy's ``CloughTocher2DInterpolator``). Each element is then
tessellated into ``subdivision`` x ``subdivision`` sub-cells and the interpolant
evaluated at their corners, so the linear rasterizer draws the cubic surface.
Values are clamped at zero: a cubic overshoots next to sharp shadows, and
radiance cannot be negative.

Groups that are not planar (curved meshes) keep Gouraud values on the
tessellation: a 2-D parameterisation would have to be built for them.
"""

from __future__ import annotations

import numpy as np

from ..geometry import grid_cells, triangle_lattice
from .vertex import Shading, vertex_values

__all__ = ["cubic_shading", "tessellate"]


def tessellate(vertices: np.ndarray, cells: np.ndarray, s: int):
    """Split each tri/quad cell into s*s sub-cells.

    Returns
    -------
    points : (M, 3) float64
        Sub-vertex positions (shared edges produce coincident duplicates).
    weights : (M, 4) float64
        Each point as a combination of its cell's corners (for interpolating
        corner values linearly, as Gouraud would).
    owner : (M,) int64
        The cell each point lies in.
    sub : (N * s * s, 4) int64
        Sub-cells into ``points``; -1 pads triangles.
    sub_cell : (N * s * s,) int64
        The cell each sub-cell came from.
    """
    pts, wts, own, subs, subc = [], [], [], [], []
    base = 0
    t = np.linspace(0.0, 1.0, s + 1)
    quads = np.flatnonzero(cells[:, 3] >= 0)
    tris = np.flatnonzero(cells[:, 3] < 0)
    if len(quads):
        uu, vv = np.meshgrid(t, t, indexing="ij")          # (s+1, s+1)
        w = np.stack([(1 - uu) * (1 - vv), uu * (1 - vv), uu * vv, (1 - uu) * vv], -1).reshape(-1, 4)
        corners = vertices[cells[quads]]                     # (Q, 4, 3)
        p = np.einsum("kc,qcd->qkd", w, corners).reshape(-1, 3)
        local = grid_cells(np.arange((s + 1) ** 2).reshape(s + 1, s + 1))
        offs = (base + np.arange(len(quads)) * (s + 1) ** 2)[:, None, None]
        subs.append((local[None] + offs).reshape(-1, 4))
        subc.append(np.repeat(quads, s * s))
        pts.append(p)
        wts.append(np.tile(w, (len(quads), 1)))
        own.append(np.repeat(quads, (s + 1) ** 2))
        base += len(quads) * (s + 1) ** 2
    if len(tris):
        lattice, local = triangle_lattice(s)
        li = np.array([i for i, _ in lattice], float) / s
        lj = np.array([j for _, j in lattice], float) / s
        w = np.stack([1 - li - lj, li, lj, np.zeros_like(li)], -1)
        corners = vertices[cells[tris][:, :3]]
        p = np.einsum("kc,qcd->qkd", w[:, :3], corners).reshape(-1, 3)
        offs = (base + np.arange(len(tris)) * len(lattice))[:, None, None]
        st = np.where(local[None] >= 0, local[None] + offs, -1).reshape(-1, 4)
        subs.append(st)
        subc.append(np.repeat(tris, len(local)))
        pts.append(p)
        wts.append(np.tile(w, (len(tris), 1)))
        own.append(np.repeat(tris, len(lattice)))
    return (np.concatenate(pts), np.concatenate(wts), np.concatenate(own),
            np.concatenate(subs), np.concatenate(subc))


def _groups(vertices, cells, cell_surface):
    """Planar groups: cells of one surface whose normals agree (to 1e-6)."""
    a, b, c = (vertices[cells[:, k]] for k in range(3))
    d = vertices[np.where(cells[:, 3] >= 0, cells[:, 3], cells[:, 2])]
    n = np.cross(c - a, d - b) + np.cross(b - a, c - a) * (cells[:, 3] < 0)[:, None]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    offset = (n * a).sum(axis=1)
    scale = max(float(np.ptp(vertices, axis=0).max()), 1e-300)
    key = np.concatenate([cell_surface[:, None].astype(float), np.round(n * 1e5),
                          np.round(offset / scale * 1e5)[:, None]], axis=1)
    _, group = np.unique(key, axis=0, return_inverse=True)
    return group.reshape(-1), n


def cubic_shading(mesh, element_values, *, subdivision: int = 3,
                  crease_angle_deg: float = 30.0) -> Shading:
    """Tessellated geometry with C1-interpolated, non-negative vertex values.

    Parameters
    ----------
    mesh : Mesh
    element_values : (E,) or (E, C) array_like
        Per-element values (radiance L = B / pi for an image).
    subdivision : int
        Sub-cells per element edge, s.
    crease_angle_deg : float
        As for Gouraud (:func:`radiosity.shading.vertex_values`): the vertex
        values the cubic interpolates are split at creases.

    Returns
    -------
    Shading
        ``vertices`` (M, 3), ``cells`` (E s^2, 4), ``vertex_values`` (M, C) and
        ``cell_element`` (E s^2,): sub-cells follow their element's order.
    """
    # scipy.interpolate is slow to import and only this mode needs it
    from scipy.interpolate import CloughTocher2DInterpolator

    verts, cells, vals = vertex_values(mesh, element_values, crease_angle_deg)
    vals = np.asarray(vals, dtype=np.float64).reshape(len(verts), -1)
    points, weights, owner, sub, sub_cell = tessellate(verts, cells, subdivision)
    # Gouraud values first: the fallback for curved groups and degenerate fits
    corner_vals = vals[np.where(cells >= 0, cells, cells[:, :1])]       # (N, 4, C)
    out = np.einsum("mk,mkc->mc", weights, corner_vals[owner])
    group, normal = _groups(verts, cells, mesh.element_surface)
    cell_order = np.argsort(group, kind="stable")
    cell_bounds = np.searchsorted(group[cell_order], np.arange(group.max() + 2))
    point_group = group[owner]
    point_order = np.argsort(point_group, kind="stable")
    point_bounds = np.searchsorted(point_group[point_order], np.arange(group.max() + 2))
    for g in range(group.max() + 1):
        members = cell_order[cell_bounds[g]:cell_bounds[g + 1]]
        vid = np.unique(cells[members][cells[members] >= 0])
        if len(vid) < 4:
            continue
        n = normal[members[0]]
        # not geometry.plane_frame: that frame's rounding differs in the last bit, and
        # the Delaunay triangulation of a regular grid (cocircular points) can flip
        # its diagonals on such a change
        t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        origin = verts[vid].mean(axis=0)
        uv = np.stack([(verts[vid] - origin) @ t1, (verts[vid] - origin) @ t2], axis=1)
        idx = point_order[point_bounds[g]:point_bounds[g + 1]]
        q = points[idx] - origin
        quv = np.stack([q @ t1, q @ t2], axis=1)
        try:
            interp = CloughTocher2DInterpolator(uv, vals[vid])
        except Exception:   # noqa: BLE001 - collinear points: keep Gouraud there
            continue
        fit = interp(quv)
        good = np.all(np.isfinite(fit), axis=1)
        out[idx[good]] = fit[good]
    np.maximum(out, 0.0, out=out)
    return Shading(points, sub, out, None, sub_cell)
