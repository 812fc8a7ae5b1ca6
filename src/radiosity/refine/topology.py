"""Mesh topology for refinement: element groups, T-vertices, crack-free cells.

A split leaves *hanging* (T-) vertices on the edges of unsplit neighbours.
Left there, the renderer's interpolation would jump along the coarse edge
(the fine side interpolates the hanging vertex's own value, the coarse side
the mean of the edge's ends) and rasterization could leave pinholes where
the hanging vertex rounds off the coarse edge. :func:`conforming` removes
them: every cell with vertices inside its edges is cut into triangles and
quads that use those vertices, so the element mesh is conforming again and
Gouraud interpolation is continuous across every element boundary. Refined
meshes come out conforming: rendering and export need nothing special.

Vertex ids, not positions, say what is connected (:func:`element_groups`): a
discontinuity mesh keeps the two sides of a contact line apart by giving them
separate vertices at the same positions, and refinement keeps them apart too.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..geometry import cell_edges, split_convex
from ..jit import njit
from ..meshing.mesh import Mesh

__all__ = ["mesh_from_cells", "element_groups", "hanging_vertices", "conforming",
           "conforming_fans"]

_TOL_REL = 1e-7          # geometric tolerance, relative to a surface's size


def mesh_from_cells(template: Mesh, vertices, elements, element_patch, patches=None,
                    patch_surface=None) -> Mesh:
    """A Mesh with the template's surfaces and materials and the given cells.

    Parameters
    ----------
    template : Mesh
        Gives the surfaces, materials and (by default) the patches.
    vertices : (V, 3) array_like
        Scene units.
    elements : (E, 4) int array_like
        -1 pads triangles.
    element_patch : (E,) int array_like
    patches : (P, 4) int array_like, optional
        Default ``template.patches`` (the vertices must then still hold them).
    patch_surface : (P,) int array_like, optional
        Default ``template.patch_surface``.

    Returns
    -------
    Mesh
    """
    return Mesh(
        vertices=np.ascontiguousarray(vertices, dtype=np.float64),
        patches=np.asarray(template.patches if patches is None else patches, dtype=np.int64),
        patch_surface=np.asarray(template.patch_surface if patch_surface is None
                                 else patch_surface, dtype=np.int64),
        elements=np.asarray(elements, dtype=np.int64).reshape(-1, 4),
        element_patch=np.asarray(element_patch, dtype=np.int64),
        surface_names=list(template.surface_names),
        surface_materials=list(template.surface_materials),
        reflectance=np.asarray(template.reflectance, dtype=np.float64),
        emitted_radiance=np.asarray(template.emitted_radiance, dtype=np.float64),
    )


def element_groups(mesh: Mesh) -> np.ndarray:
    """Connected components of elements through shared vertex ids, (E,) int64.

    Uniform meshes have one group per surface (per connected piece of it); a
    discontinuity mesh also separates the regions cut apart by contact lines
    (the floor under a block), whose vertices are not shared.
    """
    cells = np.asarray(mesh.elements)
    n_e, n_v = len(cells), len(mesh.vertices)
    e_idx, col = np.nonzero(cells >= 0)
    v = cells[e_idx, col]
    g = sp.coo_matrix((np.ones(len(v), np.int8), (e_idx, n_e + v)), shape=(n_e + n_v,) * 2)
    _, label = connected_components(g, directed=False)
    _, out = np.unique(label[:n_e], return_inverse=True)
    return out.astype(np.int64)


def hanging_vertices(mesh: Mesh, cells: np.ndarray | None = None, tol: float = _TOL_REL):
    """Vertices lying inside cell edges (T-vertices), within each surface.

    Parameters
    ----------
    mesh : Mesh
    cells : (N, 4) int, optional
        Cells to check (default ``mesh.elements``); they must be the mesh's
        elements or patches, so that their surface is known.
    tol : float
        Distance tolerance relative to the surface's size.

    Returns
    -------
    cell, edge, vertex, t : (H,) arrays
        Vertex ``vertex`` lies on edge ``edge`` (corner ``edge`` to the next) of
        cell ``cell`` at parameter ``t`` in (0, 1), at a position no corner of
        the cell has. Sorted by cell, edge and t.
    """
    if cells is None or cells is mesh.elements:
        cells = np.asarray(mesh.elements)
        surface = mesh.element_surface
    else:
        cells = np.asarray(cells)
        surface = mesh.patch_surface if len(cells) == mesh.n_patches else mesh.element_surface
    verts = mesh.vertices
    c, k, a, b = cell_edges(cells)
    # an edge whose reverse is another cell's edge is shared whole: no vertex lies
    # inside it (the cells tile their surface). Only the others are searched: at
    # a million leaves, four million ball queries were most of the time
    n_v = max(len(verts), 1)
    fwd, rev = a * n_v + b, b * n_v + a
    srt = np.sort(fwd)
    pos = np.minimum(np.searchsorted(srt, rev), len(srt) - 1)
    open_ = srt[pos] != rev if len(srt) else np.zeros(0, bool)
    c, k, a, b = c[open_], k[open_], a[open_], b[open_]
    out = []
    for s in np.unique(surface):
        sel = surface[c] == s
        cs, ks, as_, bs = c[sel], k[sel], a[sel], b[sel]
        used = np.unique(cells[surface == s])
        used = used[used >= 0]
        pts = verts[used]
        scale = float(np.ptp(pts, axis=0).max()) if len(pts) else 1.0
        eps = tol * max(scale, 1e-300)
        pa, pb = verts[as_], verts[bs]
        d = pb - pa
        length = np.linalg.norm(d, axis=1)
        tree = cKDTree(pts)
        cand = tree.query_ball_point(0.5 * (pa + pb), 0.5 * length + eps)
        counts = np.fromiter((len(x) for x in cand), dtype=np.int64, count=len(cand))
        if counts.sum() == 0:
            continue
        edge_of = np.repeat(np.arange(len(cand)), counts)
        vid = used[np.concatenate([np.asarray(x, dtype=np.int64) for x in cand if len(x)])]
        p = verts[vid]
        ea, ed, el = pa[edge_of], d[edge_of], length[edge_of]
        t = np.einsum("ij,ij->i", p - ea, ed) / np.maximum(el * el, 1e-300)
        foot = ea + t[:, None] * ed
        dist = np.linalg.norm(p - foot, axis=1)
        keep = (dist <= eps) & (t * el > eps) & ((1 - t) * el > eps)
        if not keep.any():
            continue
        ce, ke, ve, te = cs[edge_of[keep]], ks[edge_of[keep]], vid[keep], t[keep]
        # a vertex at the position of one of the cell's own corners is not hanging
        corner_pos = verts[np.where(cells[ce] >= 0, cells[ce], cells[ce][:, :1])]
        at_corner = (np.linalg.norm(corner_pos - verts[ve][:, None, :], axis=2) <= eps).any(axis=1)
        ce, ke, ve, te = ce[~at_corner], ke[~at_corner], ve[~at_corner], te[~at_corner]
        out.append((ce, ke, ve, te))
    if not out:
        z = np.zeros(0, np.int64)
        return z, z, z, np.zeros(0)
    ce, ke, ve, te = (np.concatenate(x) for x in zip(*out))
    order = np.lexsort((te, ke, ce))
    ce, ke, ve, te = ce[order], ke[order], ve[order], te[order]
    # the same position reached through two vertex ids (regions apart): keep one
    if len(ce) > 1:
        same = np.ones(len(ce), dtype=bool)
        same[1:] = ~((ce[1:] == ce[:-1]) & (ke[1:] == ke[:-1])
                     & (np.abs(te[1:] - te[:-1]) * 1.0 < 1e-9))
        ce, ke, ve, te = ce[same], ke[same], ve[same], te[same]
    return ce, ke, ve, te


def _vertex_group(n_vertices: int, cells: np.ndarray, groups: np.ndarray) -> np.ndarray:
    vg = np.full(n_vertices, -1, dtype=np.int64)
    c, k = np.nonzero(cells >= 0)
    vg[cells[c, k]] = groups[c]
    return vg


def conforming(mesh: Mesh, element_values=None, *, tol: float = _TOL_REL, cache=None):
    """Remove T-vertices from the elements: a crack-free, conforming element mesh.

    Each element with vertices of its surface inside its edges is cut into
    triangles and quads having those vertices as corners (:func:`split_convex`),
    so that every edge is shared whole by the elements on both sides and
    interpolated values are continuous (the value at a former hanging vertex is
    the same on both sides). Vertex ids stay separate across regions that do not
    share vertices (discontinuity meshes keep the two sides of a contact line
    apart): a hanging vertex of another region is copied (same position) into
    the element's region.

    Parameters
    ----------
    mesh : Mesh
    element_values : (E, ...) array_like, optional
        Values carried to the pieces (each piece gets its element's value).
    tol : float
        Relative geometric tolerance.
    cache : dict, optional
        Pieces of polygons already split, by vertex ids (for repeated calls on
        meshes that share vertices).

    Returns
    -------
    mesh : Mesh
        Same patches; elements split where needed (element_patch follows).
    values : (E', ...) or None
    parent : (E',) int64
        The input element each output element comes from.
    """
    cells = np.asarray(mesh.elements)
    hc, hk, hv, _ = hanging_vertices(mesh, cells, tol)
    if len(hc) == 0:
        vals = None if element_values is None else np.asarray(element_values)
        return mesh, vals, np.arange(len(cells))
    groups = element_groups(mesh)
    vgroup = _vertex_group(len(mesh.vertices), cells, groups)
    n_v = len(mesh.vertices)
    clones: dict[tuple[int, int], int] = {}
    extra: list[np.ndarray] = []
    normals = mesh.element_normal
    by_cell: dict[int, list[tuple[int, int]]] = {}
    for c, k, v in zip(hc.tolist(), hk.tolist(), hv.tolist()):
        by_cell.setdefault(c, []).append((k, v))
    new_cells, parent = [], []
    affected = np.zeros(len(cells), dtype=bool)
    affected[list(by_cell)] = True

    def local(v, g):
        nonlocal n_v
        if vgroup[v] == g or vgroup[v] < 0:
            return v
        key = (g, v)
        if key not in clones:
            clones[key] = n_v
            extra.append(mesh.vertices[v])
            n_v += 1
        return clones[key]

    pieces_of: dict[int, list[list[int]]] = {}
    for c, items in by_cell.items():
        cell = cells[c]
        corners = [int(x) for x in cell if x >= 0]
        g = groups[c]
        src = []
        for k, a in enumerate(corners):
            src.append(a)
            src.extend(v for kk, v in items if kk == k)
        cs = set(corners)
        poly = [v if v in cs else local(v, g) for v in src]
        pts = mesh.vertices[src]
        key = tuple(src)
        pieces = None if cache is None else cache.get(key)
        if pieces is None:
            pieces = split_convex(pts, normals[c])
            if cache is not None:
                cache[key] = pieces
        out = []
        for pc in pieces:
            ids = []
            for j in pc:
                if j == len(poly):            # centroid of a fan fallback
                    extra.append(pts.mean(axis=0))
                    ids.append(n_v)
                    n_v += 1
                else:
                    ids.append(poly[j])
            out.append(ids + [-1] * (4 - len(ids)))
        pieces_of[c] = out
    for c in range(len(cells)):
        if affected[c]:
            for p in pieces_of[c]:
                new_cells.append(p)
                parent.append(c)
        else:
            new_cells.append(cells[c].tolist())
            parent.append(c)
    parent = np.asarray(parent, dtype=np.int64)
    all_verts = np.concatenate([mesh.vertices] + ([np.array(extra)] if extra else []))
    out_mesh = mesh_from_cells(mesh, all_verts, np.asarray(new_cells, dtype=np.int64),
                               mesh.element_patch[parent])
    vals = None if element_values is None else np.asarray(element_values)[parent]
    return out_mesh, vals, parent



@njit
def _fan_cells(cells, hc, hk, hv, n_vertices, vertices, out_cells, out_parent, extra):
    """Cut every cell with hanging vertices into a fan of triangles through them.

    The fan's apex is a corner neither of whose edges holds a hanging vertex
    (then no triangle is flat); failing one, a new vertex at the cell's centre.
    Returns the number of output cells and of new vertices.
    """
    n_out = 0
    n_new = 0
    poly = np.empty(4096, np.int64)     # a coarse leaf beside leaves 10 levels finer
    corner_at = np.empty(4, np.int64)
    h = 0
    for c in range(len(cells)):
        m = 4 if cells[c, 3] >= 0 else 3
        if h >= len(hc) or hc[h] != c:
            for j in range(4):
                out_cells[n_out, j] = cells[c, j]
            out_parent[n_out] = c
            n_out += 1
            continue
        busy = np.zeros(4, np.bool_)
        k = 0
        for corner in range(m):
            if k >= len(poly) - 1:
                break
            poly[k] = cells[c, corner]
            corner_at[corner] = k
            k += 1
            while h < len(hc) and hc[h] == c and hk[h] == corner:
                if k < len(poly) - 1:
                    poly[k] = hv[h]
                    k += 1
                busy[corner] = True
                h += 1
        while h < len(hc) and hc[h] == c:
            h += 1
        apex = -1
        for corner in range(m):
            if not busy[corner] and not busy[(corner - 1) % m]:
                apex = corner
                break
        if apex >= 0:
            a = corner_at[apex]
            for t in range(1, k - 1):
                out_cells[n_out, 0] = poly[a]
                out_cells[n_out, 1] = poly[(a + t) % k]
                out_cells[n_out, 2] = poly[(a + t + 1) % k]
                out_cells[n_out, 3] = -1
                out_parent[n_out] = c
                n_out += 1
        else:
            centre = n_vertices + n_new
            for d in range(3):
                s = 0.0
                for corner in range(m):
                    s += vertices[cells[c, corner], d]
                extra[n_new, d] = s / m
            n_new += 1
            for t in range(k):
                out_cells[n_out, 0] = centre
                out_cells[n_out, 1] = poly[t]
                out_cells[n_out, 2] = poly[(t + 1) % k]
                out_cells[n_out, 3] = -1
                out_parent[n_out] = c
                n_out += 1
    return n_out, n_new


def conforming_fans(mesh: Mesh, element_values=None, *, tol: float = _TOL_REL):
    """:func:`conforming` for meshes whose vertices are shared within each surface.

    Each cell with hanging vertices becomes a fan of triangles through them
    (compiled; linear in the cells), instead of :func:`split_convex`'s best-shaped
    quads and triangles. For the leaf meshes of hierarchical radiosity, where
    a quadtree's coarse leaves border fine ones everywhere: 50,000 leaves take
    a fraction of a second instead of seconds. Same returns as :func:`conforming`.
    """
    cells = np.ascontiguousarray(mesh.elements, dtype=np.int64)
    hc, hk, hv, _ = hanging_vertices(mesh, cells, tol)
    if len(hc) == 0:
        vals = None if element_values is None else np.asarray(element_values)
        return mesh, vals, np.arange(len(cells))
    per_cell = np.bincount(hc, minlength=len(cells))
    cap = len(cells) + int((per_cell + 4 * (per_cell > 0)).sum())
    out_cells = np.empty((cap, 4), np.int64)
    out_parent = np.empty(cap, np.int64)
    extra = np.empty((int((per_cell > 0).sum()), 3))
    n_out, n_new = _fan_cells(cells, hc, hk, hv, len(mesh.vertices), mesh.vertices,
                              out_cells, out_parent, extra)
    parent = out_parent[:n_out].copy()
    verts = np.concatenate([mesh.vertices, extra[:n_new]])
    out_mesh = mesh_from_cells(mesh, verts, out_cells[:n_out].copy(), mesh.element_patch[parent])
    vals = None if element_values is None else np.asarray(element_values)[parent]
    return out_mesh, vals, parent
