"""Adaptive meshing after a solve: h-refinement, r-refinement, and crack-free cells.

h-refinement (a posteriori, Cohen et al. 1986)
    After the patch solve, elements are split in four (quads at their edge
    midpoints and centre, triangles at their edge midpoints) wherever the
    radiosity at neighbouring vertices differs by more than a threshold, both
    relative (``threshold`` times the local level) and absolute (``absolute``).
    The new elements' radiosity is *gathered* from the patch solution,
    ``B_e = E_e + rho_e sum_j F_ej B_j``, with ``F_ej`` from a hemicube at the
    element centroid over the patches (:mod:`radiosity.refine.gather`; the
    emitting patches by Lambert's formula and traced rays instead, by default);
    the patches and their solution stay as they are. This repeats up to
    ``max_level`` splits deep or until the element budget ``max_elements``;
    the elements with the largest variation times area go first.

r-refinement
    Keeps the count and the quad-grid topology of a uniform mesh and moves the
    grid lines of every planar quad face, direction by direction, so that the
    radiosity variation is spread evenly over the cells (equidistribution of a
    gradient monitor); the moved mesh is then solved again.

No cracks
    A split leaves *hanging* (T-) vertices on the edges of unsplit neighbours.
    Left there, the renderer's interpolation would jump along the coarse edge
    (the fine side interpolates the hanging vertex's own value, the coarse side
    the mean of the edge's ends) and rasterization could leave pinholes where
    the hanging vertex rounds off the coarse edge. :func:`conforming` removes
    them: every cell with vertices inside its edges is cut into triangles and
    quads that use those vertices, so the element mesh is conforming again and
    Gouraud interpolation is continuous across every element boundary. A 2:1
    balance (a cell with too many hanging edges, or two levels of hanging points
    on one edge, is split itself) keeps the pieces well shaped. Refined meshes
    come out conforming: rendering and export need nothing special.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import RadiosityError
from ..geometry import corner_smooth_groups, split_convex
from ..meshing.mesh import Mesh

__all__ = ["refine_h", "refine_r", "conforming", "hanging_vertices", "element_groups",
           "luminance", "mesh_from_cells"]

_LUMA = np.array([0.2126, 0.7152, 0.0722])
_TOL_REL = 1e-7          # geometric tolerance, relative to a surface's size


def luminance(values: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of (N, 3) values; (N,) values are returned as they are."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        return v
    if v.shape[1] == 3:
        return v @ _LUMA
    return v.mean(axis=1)


def mesh_from_cells(template: Mesh, vertices, elements, element_patch, patches=None,
                    patch_surface=None) -> Mesh:
    """A Mesh with the template's surfaces and materials and the given cells."""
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
        emission=np.asarray(template.emission, dtype=np.float64),
    )


# --------------------------------------------------------------------------- topology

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


def _cell_edges(cells: np.ndarray):
    """Edge k -> k+1 of each cell as (cell, k, a, b); triangles wrap 2 -> 0."""
    cells = np.asarray(cells)
    nxt = cells[:, [1, 2, 3, 0]].copy()
    tri = cells[:, 3] < 0
    nxt[tri, 2] = cells[tri, 0]
    c, k = np.nonzero(cells >= 0)
    return c, k, cells[c, k], nxt[c, k]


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
    c, k, a, b = _cell_edges(cells)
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
        ea, eb, ed, el = pa[edge_of], pb[edge_of], d[edge_of], length[edge_of]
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
    verts = [mesh.vertices]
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


# --------------------------------------------------------------------------- h-refinement

class _Refiner:
    """Leaves of the element quadtree with their vertex registry."""

    def __init__(self, mesh: Mesh, values: np.ndarray):
        self.base = mesh
        self.verts = [np.asarray(mesh.vertices, dtype=np.float64)]
        self.n_v = len(mesh.vertices)
        self.cells = np.asarray(mesh.elements, dtype=np.int64).copy()
        self.patch = np.asarray(mesh.element_patch, dtype=np.int64).copy()
        self.group = element_groups(mesh)
        self.depth = np.zeros(len(self.cells), dtype=np.int64)
        self.values = np.asarray(values, dtype=np.float64).reshape(len(self.cells), -1).copy()
        self.fresh = np.zeros(len(self.cells), dtype=bool)     # made since the last gather
        self.mid: dict[tuple[int, int, int], int] = {}

    def snapshot(self):
        return (self.cells, self.patch, self.group, self.depth, self.values, self.fresh,
                dict(self.mid), self.n_v, list(self.verts))

    def restore(self, snap) -> None:
        (self.cells, self.patch, self.group, self.depth, self.values, self.fresh,
         self.mid, self.n_v, self.verts) = snap

    def vertices(self) -> np.ndarray:
        if len(self.verts) > 1:
            self.verts = [np.concatenate(self.verts)]
        return self.verts[0]

    def add(self, pts: np.ndarray) -> np.ndarray:
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        ids = np.arange(self.n_v, self.n_v + len(pts))
        self.verts.append(pts)
        self.n_v += len(pts)
        return ids

    def mesh(self, cells=None, patch=None) -> Mesh:
        return mesh_from_cells(self.base, self.vertices(), self.cells if cells is None else cells,
                               self.patch if patch is None else patch)

    def midpoints(self, a: np.ndarray, b: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Ids of the midpoints of edges (a, b) in groups g, made once per edge."""
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        out = np.empty(len(a), dtype=np.int64)
        todo_keys, todo_idx = {}, []
        for i, key in enumerate(zip(g.tolist(), lo.tolist(), hi.tolist())):
            m = self.mid.get(key)
            if m is None:
                m = todo_keys.get(key)
                if m is None:
                    todo_keys[key] = len(todo_idx)
                    todo_idx.append(i)
                    out[i] = -1 - todo_keys[key]
                    continue
                out[i] = -1 - m
                continue
            out[i] = m
        if todo_idx:
            V = self.vertices()
            idx = np.asarray(todo_idx)
            # lo + hi in id order: the same bits from both cells sharing the edge,
            # and from both regions of a contact line (their vertices are copies)
            ids = self.add(0.5 * (V[lo[idx]] + V[hi[idx]]))
            for key, j in todo_keys.items():
                self.mid[key] = int(ids[j])
            neg = out < 0
            out[neg] = ids[-1 - out[neg]]
        return out

    def split(self, which: np.ndarray) -> np.ndarray:
        """Split leaves ``which`` in four; returns the indices of the new leaves."""
        which = np.asarray(which, dtype=np.int64)
        if len(which) == 0:
            return np.zeros(0, np.int64)
        quad = self.cells[which][:, 3] >= 0
        new_cells, new_src = [], []
        q = which[quad]
        if len(q):
            c = self.cells[q]
            gq = self.group[q]
            m01 = self.midpoints(c[:, 0], c[:, 1], gq)
            m12 = self.midpoints(c[:, 1], c[:, 2], gq)
            m23 = self.midpoints(c[:, 2], c[:, 3], gq)
            m30 = self.midpoints(c[:, 3], c[:, 0], gq)
            V = self.vertices()
            ctr = self.add(0.25 * (V[c[:, 0]] + V[c[:, 1]] + V[c[:, 2]] + V[c[:, 3]]))
            new_cells += [np.stack([c[:, 0], m01, ctr, m30], 1), np.stack([m01, c[:, 1], m12, ctr], 1),
                          np.stack([ctr, m12, c[:, 2], m23], 1), np.stack([m30, ctr, m23, c[:, 3]], 1)]
            new_src += [q] * 4
        t = which[~quad]
        if len(t):
            c = self.cells[t]
            gt = self.group[t]
            m01 = self.midpoints(c[:, 0], c[:, 1], gt)
            m12 = self.midpoints(c[:, 1], c[:, 2], gt)
            m20 = self.midpoints(c[:, 2], c[:, 0], gt)
            neg = -np.ones(len(t), np.int64)
            new_cells += [np.stack([c[:, 0], m01, m20, neg], 1), np.stack([m01, c[:, 1], m12, neg], 1),
                          np.stack([m20, m12, c[:, 2], neg], 1), np.stack([m01, m12, m20, neg], 1)]
            new_src += [t] * 4
        new_cells = np.concatenate(new_cells)
        src = np.concatenate(new_src)
        keep = np.ones(len(self.cells), dtype=bool)
        keep[which] = False
        start = int(keep.sum())
        self.cells = np.concatenate([self.cells[keep], new_cells])
        self.patch = np.concatenate([self.patch[keep], self.patch[src]])
        self.group = np.concatenate([self.group[keep], self.group[src]])
        self.depth = np.concatenate([self.depth[keep], self.depth[src] + 1])
        self.values = np.concatenate([self.values[keep], self.values[src]])
        self.fresh = np.concatenate([self.fresh[keep], np.ones(len(src), dtype=bool)])
        return np.arange(start, len(self.cells))

    def hanging_counts(self):
        """Per leaf: edges with a hanging midpoint, and whether any edge has two levels."""
        c, k, a, b = _cell_edges(self.cells)
        g = self.group[c]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        hang = np.zeros(len(c), dtype=bool)
        deep = np.zeros(len(c), dtype=bool)
        mid = self.mid
        for i, key in enumerate(zip(g.tolist(), lo.tolist(), hi.tolist())):
            m = mid.get(key)
            if m is not None:
                hang[i] = True
                gg, x, y = key
                if (gg, min(x, m), max(x, m)) in mid or (gg, min(m, y), max(m, y)) in mid:
                    deep[i] = True
        n_hang = np.bincount(c, weights=hang, minlength=len(self.cells)).astype(np.int64)
        n_deep = np.bincount(c, weights=deep, minlength=len(self.cells)).astype(np.int64)
        return n_hang, n_deep

    def balance(self) -> None:
        """Split leaves until no edge has two levels of hanging points and no leaf
        has hanging points on all but one of its edges (2:1 balance)."""
        for _ in range(64):
            n_hang, n_deep = self.hanging_counts()
            corners = np.where(self.cells[:, 3] >= 0, 4, 3)
            bad = np.nonzero((n_deep > 0) | (n_hang >= corners - 1))[0]
            if len(bad) == 0:
                break
            self.split(bad)


def _refinement_measure(mesh: Mesh, y: np.ndarray, crease_angle: float, criterion: str,
                        boundary_weight: float = 1.0):
    """Per element: how much its vertex radiosities disagree, and the local level.

    The vertex radiosities are those the renderer interpolates (area-weighted
    means of the elements around each vertex, split at creases). ``"span"``: the
    range of the element's own value and its corners'; ``"interpolation"``: the
    difference between the element's value and the mean of the Gouraud
    interpolant over it (zero for a linear field, first order in the element
    size where a surface boundary cuts off a gradient, as in the room's
    corners); ``"both"``: the larger of the interpolation difference and a
    quarter of the span. Spans of elements touching their surface's boundary
    (or a crease) are multiplied by ``boundary_weight``.
    """

    cells, source = corner_smooth_groups(mesh.elements, mesh.element_normal, len(mesh.vertices),
                                         crease_angle)
    vy = _vertex_values(len(source), cells, mesh.element_area, y)
    cv = np.where(cells >= 0, vy[np.maximum(cells, 0)], np.nan)
    allv = np.concatenate([cv, y[:, None]], axis=1)
    span = np.nanmax(allv, axis=1) - np.nanmin(allv, axis=1)
    local = np.nanmean(allv, axis=1)
    quad = cells[:, 3] >= 0
    # mean of the interpolant: quads are drawn as triangles 012 and 023
    gmean = np.where(quad, (2 * cv[:, 0] + cv[:, 1] + 2 * cv[:, 2] + np.nan_to_num(cv[:, 3])) / 6,
                     np.nanmean(cv[:, :3], axis=1))
    interp = np.abs(y - gmean)
    if boundary_weight != 1.0:
        # elements along a boundary or crease of their surface: there the vertex
        # value is the mean of elements beside the edge, not an extrapolation,
        # and Gouraud's error is first order in the element size
        c, k, a, b = _cell_edges(cells)
        key = np.minimum(a, b) * (len(source) + 1) + np.maximum(a, b)
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        on_rim = np.zeros(len(cells), dtype=bool)
        on_rim[c[cnt[inv] == 1]] = True
        weight = np.where(on_rim, boundary_weight, 1.0)
    else:
        weight = 1.0
    span = span * weight
    if criterion == "span":
        return span, local
    if criterion == "interpolation":
        return interp, local
    if criterion == "both":
        return np.maximum(interp, 0.25 * span), local
    raise RadiosityError(f"unknown refinement criterion {criterion!r}")


def _vertex_values(vertices_n: int, cells: np.ndarray, area: np.ndarray, y: np.ndarray):
    c, k = np.nonzero(cells >= 0)
    v = cells[c, k]
    w = np.bincount(v, weights=area[c], minlength=vertices_n)
    s = np.bincount(v, weights=area[c] * y[c], minlength=vertices_n)
    return s / np.maximum(w, 1e-300)


def refine_h(scene, mesh: Mesh, F=None, patch_radiosity=None, *, threshold: float = 0.05,
             absolute: float | None = None, max_elements: int | None = None,
             max_level: int = 3, resolution: int | None = None, element_radiosity=None,
             criterion: str = "span", boundary_weight: float = 2.0, crease_angle: float = 30.0,
             direct: str = "exact", progress=None):
    """h-refinement of the elements by gathering from a patch solution.

    Parameters
    ----------
    scene : Scene or None
        Unused (the mesh carries the materials); kept for a uniform call.
    mesh : Mesh
        The solved mesh; its elements are refined, its patches kept.
    F : matrix, optional
        The patch form factors (unused: elements gather through their own
        hemicubes); accepted so that callers can pass what they have.
    patch_radiosity : (P, C) array_like
        The patch solution B.
    threshold : float
        Relative threshold: an element may be split when the luminance of the
        radiosity at its corners (the vertex values the renderer interpolates)
        and at itself spans more than ``threshold`` times their mean ...
    absolute : float, optional
        ... and more than ``absolute`` (W m^-2). Default: ``threshold / 10``
        times the area-weighted mean luminance of the non-emitting elements.
    max_elements : int, optional
        Element budget, counting the pieces that make the mesh conforming.
        Elements with the largest span times area are split first, so the
        budget goes where the image error is. Default: 6 times the input's
        elements. Pass a large number to refine by the thresholds alone.
    max_level : int
        Most splits of one initial element (each halves the edge).
    resolution : int, optional
        Hemicube resolution (default: :func:`radiosity.formfactors.auto_resolution`) of the element hemicubes.
    element_radiosity : (E, C) array_like, optional
        Radiosity of the input elements when already known (else gathered;
        with ``direct="hemicube"`` and elements equal to the patches, the patch
        solution is used as is).
    criterion : {"span", "interpolation", "both"}
        The measure compared with the thresholds (see ``_refinement_measure``).
    boundary_weight : float
        Factor on the measure of elements along a surface boundary or crease,
        where the vertex values (means of the elements beside the edge) make
        Gouraud's error first order in the element size (the room's corners).
    crease_angle : float
        As the renderer's: vertices are split at creases for the measure.
    direct : {"exact", "hemicube"}
        How elements gather the emitting patches: Lambert's formula with
        ray-traced visibility (default; a hemicube's pixels alias a small
        bright light into bands across the walls), or the hemicube like every
        other patch. All other patches are gathered through the hemicube.
    progress : callable, optional
        ``progress(stage, **info)`` after each pass.

    Returns
    -------
    mesh : Mesh
        Same patches, refined conforming elements (element_patch nests them).
    element_radiosity : (E', C) float64
    """
    from .gather import gather_elements

    if patch_radiosity is None:
        raise RadiosityError("h-refinement needs the patch solution")
    if threshold < 0 or not math.isfinite(threshold):
        raise RadiosityError(f"the refinement threshold must be >= 0, got {threshold}")
    if max_elements is None:
        max_elements = 6 * mesh.n_elements
    if max_elements < mesh.n_elements:
        raise RadiosityError(f"the element budget {max_elements} is below the "
                             f"{mesh.n_elements} elements the mesh already has")
    B = np.asarray(patch_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    if element_radiosity is None:
        if (direct == "hemicube" and mesh.n_elements == mesh.n_patches
                and np.array_equal(mesh.elements, mesh.patches)
                and np.array_equal(mesh.element_patch, np.arange(mesh.n_patches))):
            # elements are the patches: their hemicubes are the patches' own, so
            # gathering would give back the solution (to the solver's tolerance)
            element_radiosity = B.copy()
        else:
            element_radiosity = gather_elements(mesh, B, resolution=resolution, direct=direct)
    ref = _Refiner(mesh, element_radiosity)
    emitting = np.any(mesh.emission > 0, axis=1)
    y0 = luminance(ref.values)
    lit = ~emitting[mesh.element_surface]
    if absolute is None:
        a0 = mesh.element_area
        mean = float((y0[lit] * a0[lit]).sum() / max(a0[lit].sum(), 1e-300)) if lit.any() else 0.0
        absolute = 0.1 * threshold * mean
    notify = progress or (lambda *a, **k: None)
    cost = 7.0                      # elements added per split, closure included (updated)
    cache: dict = {}
    for level in range(64):
        m = ref.mesh()
        area = m.element_area
        y = luminance(ref.values)
        measure, local = _refinement_measure(m, y, crease_angle, criterion, boundary_weight)
        surf = mesh.patch_surface[ref.patch]
        ok = (~emitting[surf]) & (ref.depth < max_level)
        want = ok & (measure > threshold * np.abs(local)) & (measure > absolute)
        cand = np.nonzero(want)[0]
        if len(cand) == 0:
            break
        cand = cand[np.argsort(-(measure[cand] * area[cand]), kind="stable")]
        before = conforming(m, cache=cache)[0].n_elements
        k = min(len(cand), int((max_elements - before) / cost))
        while k > 0:
            snap = ref.snapshot()
            ref.split(cand[:k])
            ref.balance()
            total = conforming(ref.mesh(), cache=cache)[0].n_elements
            if total <= max_elements:
                cost = max(1.0, (total - before) / k)
                break
            ref.restore(snap)
            k = min(k - 1, int(k * 0.9 * (max_elements - before) / max(total - before, 1)))
        if k <= 0:
            break
        n_split = k
        need = np.nonzero(ref.fresh)[0]
        if len(need):
            vals = gather_elements(ref.mesh(), B, need, resolution=resolution, direct=direct)
            ref.values[need] = vals.reshape(len(need), -1)
            ref.fresh[:] = False
        notify("refine", level=level, elements=len(ref.cells), split=n_split)
    # conforming closure; pieces get their own gathered value
    m = ref.mesh()
    out, vals, parent = conforming(m, ref.values, cache=cache)
    counts = np.bincount(parent, minlength=m.n_elements)
    redo = np.nonzero(counts[parent] > 1)[0]
    if len(redo):
        vals[redo] = gather_elements(out, B, redo, resolution=resolution, direct=direct).reshape(len(redo), -1)
    out = _compact(out)
    return out, vals


def _compact(mesh: Mesh) -> Mesh:
    """Drop vertices no cell uses."""
    used = np.zeros(len(mesh.vertices), dtype=bool)
    for cells in (mesh.patches, mesh.elements):
        used[cells[cells >= 0]] = True
    if used.all():
        return mesh
    remap = np.cumsum(used) - 1
    fix = lambda c: np.where(c >= 0, remap[np.maximum(c, 0)], -1)  # noqa: E731
    return mesh_from_cells(mesh, mesh.vertices[used], fix(mesh.elements), mesh.element_patch,
                           patches=fix(mesh.patches), patch_surface=mesh.patch_surface)


# --------------------------------------------------------------------------- r-refinement

def _equidistribute(density: np.ndarray, n: int) -> np.ndarray:
    """n + 1 lines in [0, 1] with equal integrals of a piecewise-constant density."""
    m = len(density)
    cum = np.concatenate([[0.0], np.cumsum(density)]) / max(density.sum(), 1e-300)
    x = np.linspace(0.0, 1.0, m + 1)
    lines = np.interp(np.linspace(0.0, 1.0, n + 1), cum, x)
    lines[0], lines[-1] = 0.0, 1.0
    return lines


def _monitor(Y: np.ndarray, axis: int, strength: float, min_size: float, max_size: float,
             samples: int) -> np.ndarray:
    """Density along one grid direction from the variation of Y (fine samples).

    ``Y`` is normalized by its mean; the density is ``1 + strength * c`` with c the
    relative change of Y across one uniform cell (averaged across the other
    direction), clamped so that no cell is smaller than ``min_size`` or larger
    than ``max_size`` times the uniform one.
    """
    d = np.abs(np.diff(Y, axis=axis)).mean(axis=1 - axis)        # (m - 1,) between samples
    if d.size == 0 or not np.isfinite(d).all() or d.max() <= 0:
        return np.ones(Y.shape[axis])
    g = np.concatenate([[d[0]], 0.5 * (d[1:] + d[:-1]), [d[-1]]])  # at the samples
    for _ in range(samples // 2 + 1):                             # [1 2 1] smoothing
        g = np.concatenate([[g[0]], g, [g[-1]]])
        g = 0.25 * g[:-2] + 0.5 * g[1:-1] + 0.25 * g[2:]
    rho = 1.0 + strength * samples * g
    for _ in range(8):
        rho = np.clip(rho, rho.mean() / max_size, rho.mean() / min_size)
    return rho


def refine_r(scene, mesh: Mesh, patch_radiosity, *, max_edge: float | None = None,
             patches: int | None = None, strength: float = 2.0, min_size: float = 0.3,
             max_size: float = 2.0, samples: int = 4) -> Mesh:
    """r-refinement: move the grid lines of every quad face toward radiosity gradients.

    Each planar convex quad face keeps the ``nu x nv`` grid of the uniform mesh
    (same ``max_edge`` or ``patches``), but its lines along each direction are
    placed so that every column (row) holds the same share of a monitor
    ``1 + strength * c``, with c the relative change of the luminance of the
    solution across one uniform cell (sampled ``samples`` times per cell,
    averaged across the other direction); no cell shrinks below ``min_size`` or
    grows beyond ``max_size`` times the uniform cell. Other faces keep
    their uniform triangles. Patches are the moved cells (elements = patches,
    made conforming where two faces of one surface now cut their shared edge
    differently). Solve the returned mesh again (new form factors).

    Parameters
    ----------
    scene : Scene
    mesh : Mesh
        The solved mesh (any: the solution is sampled by nearest patch).
    patch_radiosity : (P, C) array_like
    max_edge, patches : optional
        Size of the uniform grid, as given to :func:`mesh_scene` for ``mesh``
        (neither: its default patch count).
    strength, min_size, max_size, samples : float, float, float, int

    Returns
    -------
    Mesh
    """
    from ..scene import Surface
    from ..meshing.uniform import (VertexPool, bilinear_points, grid_counts,
                                   is_planar_convex_quad, resolve_max_edge, surface_cells)

    max_edge = resolve_max_edge(scene, max_edge, patches)
    B = np.asarray(patch_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    Yp = luminance(B)
    verts, pats, psurf = [], [], []
    nv = 0
    for si, s in enumerate(scene.surfaces):
        scale = float(np.ptp(s.vertices, axis=0).max())
        pool = VertexPool(scale)
        cells = []
        others = []
        mine = np.nonzero(mesh.patch_surface == si)[0]
        cen = mesh.patch_centroid[mine]
        nrm = mesh.patch_normal[mine]
        for k in range(s.n_faces):
            p = s.face(k)
            if not is_planar_convex_quad(p):
                others.append(p)
                continue
            nu, nv_ = grid_counts(p, max_edge)
            fn = np.cross(p[1] - p[0], p[3] - p[0])
            fn /= np.linalg.norm(fn)
            on = (nrm @ fn > 0.99) & (np.abs((cen - p[0]) @ fn) < 1e-3 * max(scale, 1e-300))
            su = np.linspace(0, 1, samples * nu + 1)
            sv = np.linspace(0, 1, samples * nv_ + 1)
            uc, vc = 0.5 * (su[1:] + su[:-1]), 0.5 * (sv[1:] + sv[:-1])
            S, T = np.meshgrid(uc, vc, indexing="ij")
            lines_u = np.linspace(0, 1, nu + 1)
            lines_v = np.linspace(0, 1, nv_ + 1)
            if on.sum() >= 1 and strength > 0:
                tree = cKDTree(cen[on])
                _, j = tree.query(bilinear_points(p, S, T).reshape(-1, 3))
                Y = Yp[mine[on]][j].reshape(S.shape)
                if Y.mean() > 0:
                    Y = Y / Y.mean()
                    if nu > 1:
                        lines_u = _equidistribute(_monitor(Y, 0, strength, min_size, max_size, samples), nu)
                    if nv_ > 1:
                        lines_v = _equidistribute(_monitor(Y, 1, strength, min_size, max_size, samples), nv_)
            G, H = np.meshgrid(lines_u, lines_v, indexing="ij")
            ids = pool.add(bilinear_points(p, G, H).reshape(-1, 3)).reshape(nu + 1, nv_ + 1)
            cells.append(np.stack([ids[:-1, :-1], ids[1:, :-1], ids[1:, 1:], ids[:-1, 1:]],
                                  axis=-1).reshape(-1, 4))
        if others:
            sub_pool, sub_cells = surface_cells(Surface.from_polygons(s.name, s.material, others),
                                                 max_edge)
            base = pool.n
            pool.add(sub_pool.array())
            cells.append(np.where(sub_cells >= 0, sub_cells + base, -1))
        cells = np.concatenate(cells)
        P, remap = pool.finish()
        cells = np.where(cells >= 0, remap[np.maximum(cells, 0)], -1)
        pats.append(np.where(cells >= 0, cells + nv, -1))
        psurf.append(np.full(len(cells), si))
        verts.append(P)
        nv += len(P)
    patches_all = np.concatenate(pats).astype(np.int64)
    out = mesh_from_cells(mesh, np.concatenate(verts), patches_all, np.arange(len(patches_all)),
                          patches=patches_all, patch_surface=np.concatenate(psurf))
    out, _, _ = conforming(out)
    return out
