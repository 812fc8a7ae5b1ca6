"""h-refinement (a posteriori, Cohen et al. 1986): split elements where the solution varies.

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
the elements with the largest variation times area go first. A 2:1 balance
(a cell with too many hanging edges, or two levels of hanging points on one
edge, is split itself) keeps the pieces that make the result conforming
(:func:`radiosity.refine.topology.conforming`) well shaped.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import RadiosityError
from ..geometry import cell_edges, corner_smooth_groups
from ..meshing.mesh import Mesh
from .gather import gather_elements
from .topology import conforming, element_groups, mesh_from_cells

__all__ = ["refine_h", "luminance"]

_LUMA = np.array([0.2126, 0.7152, 0.0722])


def luminance(values: np.ndarray) -> np.ndarray:
    """The scalar refinement measures: Rec. 709 luminance of per-cell values.

    Parameters
    ----------
    values : (N,) or (N, C) array_like
        RGB (C = 3) is weighted by Rec. 709; other channel counts are averaged;
        (N,) comes back as it is. Units are kept (radiosity in, radiosity out).

    Returns
    -------
    (N,) float64
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        return v
    if v.shape[1] == 3:
        return v @ _LUMA
    return v.mean(axis=1)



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

    def edge_midpoints(self, leaves: np.ndarray, n: int):
        """Corners (k, 4) of ``leaves`` (all with n corners) and the ids of their
        edges' midpoints, one (k,) array per edge k -> k + 1 in order."""
        c = self.cells[leaves]
        g = self.group[leaves]
        return c, [self.midpoints(c[:, k], c[:, (k + 1) % n], g) for k in range(n)]

    def split(self, which: np.ndarray) -> np.ndarray:
        """Split leaves ``which`` in four; returns the indices of the new leaves."""
        which = np.asarray(which, dtype=np.int64)
        if len(which) == 0:
            return np.zeros(0, np.int64)
        quad = self.cells[which][:, 3] >= 0
        new_cells, new_src = [], []
        q = which[quad]
        if len(q):
            c, (m01, m12, m23, m30) = self.edge_midpoints(q, 4)
            V = self.vertices()
            ctr = self.add(0.25 * (V[c[:, 0]] + V[c[:, 1]] + V[c[:, 2]] + V[c[:, 3]]))
            new_cells += [np.stack([c[:, 0], m01, ctr, m30], 1), np.stack([m01, c[:, 1], m12, ctr], 1),
                          np.stack([ctr, m12, c[:, 2], m23], 1), np.stack([m30, ctr, m23, c[:, 3]], 1)]
            new_src += [q] * 4
        t = which[~quad]
        if len(t):
            c, (m01, m12, m20) = self.edge_midpoints(t, 3)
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
        c, k, a, b = cell_edges(self.cells)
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


def _refinement_measure(mesh: Mesh, y: np.ndarray, crease_angle_deg: float, criterion: str,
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
                                         crease_angle_deg)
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
        c, k, a, b = cell_edges(cells)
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


def refine_h(mesh: Mesh, patch_radiosity, *, threshold: float = 0.05,
             absolute: float | None = None, max_elements: int | None = None,
             max_level: int = 3, resolution: int | None = None, element_radiosity=None,
             criterion: str = "span", boundary_weight: float = 2.0,
             crease_angle_deg: float = 30.0, direct: str = "exact", progress=None,
             irradiance=None, transmission=None):
    """h-refinement of the elements by gathering from a patch solution.

    The mesh carries the materials, and elements gather through hemicubes of
    their own, so neither the scene nor the patch form factors are needed.

    Parameters
    ----------
    mesh : Mesh
        The solved mesh; its elements are refined, its patches kept.
    patch_radiosity : (P, C) array_like
        The patch solution B, W m^-2.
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
    crease_angle_deg : float
        As the renderer's: vertices are split at creases for the measure.
    direct : {"exact", "hemicube"}
        How elements gather the emitting patches: Lambert's formula with
        ray-traced visibility (default; a hemicube's pixels alias a small
        bright light into bands across the walls), or the hemicube like every
        other patch. All other patches are gathered through the hemicube.
    progress : callable, optional
        ``progress(stage, **info)`` after each pass.
    irradiance : callable, optional
        ``irradiance(mesh, elements) -> (n, 3)``: the direct irradiance of
        lights that are not patches (point, spot, sun), which every gathered
        element adds (:func:`radiosity.refine.gather.gather_elements`).
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch (the patches do not change here):
        gathered light crosses panes (docs/glass.md).

    Returns
    -------
    mesh : Mesh
        Same patches, refined conforming elements (element_patch nests them).
    element_radiosity : (E', C) float64
    """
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
            element_radiosity = gather_elements(mesh, B, resolution=resolution, direct=direct,
                                               irradiance=irradiance, transmission=transmission)
    ref = _Refiner(mesh, element_radiosity)
    emitting = np.any(mesh.emitted_radiance > 0, axis=1)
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
        measure, local = _refinement_measure(m, y, crease_angle_deg, criterion, boundary_weight)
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
            vals = gather_elements(ref.mesh(), B, need, resolution=resolution, direct=direct,
                                  irradiance=irradiance, transmission=transmission)
            ref.values[need] = vals.reshape(len(need), -1)
            ref.fresh[:] = False
        notify("refine", level=level, elements=len(ref.cells), split=n_split)
    # conforming closure; pieces get their own gathered value
    m = ref.mesh()
    out, vals, parent = conforming(m, ref.values, cache=cache)
    counts = np.bincount(parent, minlength=m.n_elements)
    redo = np.nonzero(counts[parent] > 1)[0]
    if len(redo):
        vals[redo] = gather_elements(out, B, redo, resolution=resolution, direct=direct,
                                     irradiance=irradiance,
                                     transmission=transmission).reshape(len(redo), -1)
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
