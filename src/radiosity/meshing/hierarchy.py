"""The element and cluster hierarchy of hierarchical radiosity (Hanrahan et al. 1991; Smits,
Arvo & Greenberg 1994; Sillion 1995).

- **Elements.** Every input polygon becomes one or a few *root elements*
  (convex planar quads stay quads, everything else is triangulated without
  refinement). An element is split on demand into four children (a quad at its
  edge midpoints and centre, a triangle at its edge midpoints), down to a
  minimum area; children always get larger ids than their parent, so one pass
  in id order pushes values down the trees and one pass backwards pulls them up.
- **Clusters.** The root elements are grouped by a bounding volume hierarchy
  (median split of centroids along the longest box axis) up to one root
  cluster. The root elements are renumbered in the BVH's leaf order, so every
  cluster holds a contiguous range of them, which is how its contents are
  sampled (by area) for visibility and summed for its directional exitance.

Everything is struct-of-arrays with spare capacity: element arrays grow by
doubling (:meth:`Hierarchy.reserve`) while links are refined.
"""

from __future__ import annotations

import numpy as np

from ..geometry import newell_area_vector
from ..jit import njit
from ..scene import Scene
from .uniform import surface_quad_mask, triangulate_polygon

__all__ = ["Hierarchy", "build_hierarchy", "subdivide_all", "CLUSTER_LEAF"]

#: Root elements per leaf cluster at most.
CLUSTER_LEAF = 4


class Hierarchy:
    """Elements (growable) and clusters (fixed) of one scene.

    Attributes
    ----------
    n, n_roots : int
        Elements in use; the first ``n_roots`` are the root elements.
    corners : (cap, 4, 3) float64
        Element corners, counter-clockwise from the front, scene units; a
        triangle repeats its last corner.
    is_quad : (cap,) bool
    area : (cap,) float64
    normal, centroid : (cap, 3) float64
    parent, child : (cap,) int64
        -1 for none; an element's four children are ``child .. child + 3``.
    surface : (cap,) int64
        The scene surface the element lies in.
    reflectance, emission : (S, 3) float64
        Per surface: diffuse reflectance, emitted radiosity (pi x radiance), W m^-2.
    cl_lo, cl_hi : (C, 3) float64
        Cluster boxes; cluster 0 is the root.
    cl_left, cl_right : (C,) int64
        Child clusters, -1 for a leaf cluster (which holds root elements).
    cl_first, cl_last : (C,) int64
        The root elements ``cl_first .. cl_last - 1`` inside the cluster.
    cl_area : (C,) float64
    cl_proj : (C, 6) float64
        Projected area towards +x, -x, +y, -y, +z, -z: sum of area x max(0, +-n_axis)
        over the contents; exact for axis-aligned surfaces, an upper bound otherwise.
    root_cumarea : (n_roots + 1,) float64
        Running area of the root elements, for sampling a cluster by area.
    direct : (cap, 3) float64 or None
        Direct irradiance of each element from the scene's point, spot and
        directional lights, W per square scene unit (an internal element: the
        area mean of its children's); None for a scene without them
        (:meth:`enable_direct`).
    direct_spread : (cap,) float64 or None
        The luminance of ``rho x`` the spread of the direct irradiance over the
        element's quadrature points, W per square scene unit: what an element
        that carries one value misses of it.
    """

    def __init__(self, corners, is_quad, surface, reflectance, emission):
        self.n = self.n_roots = len(corners)
        cap = max(16, 2 * self.n)
        self.corners = np.zeros((cap, 4, 3))
        self.corners[:self.n] = corners
        self.is_quad = np.zeros(cap, bool)
        self.is_quad[:self.n] = is_quad
        self.area = np.zeros(cap)
        self.normal = np.zeros((cap, 3))
        self.centroid = np.zeros((cap, 3))
        self.parent = -np.ones(cap, np.int64)
        self.child = -np.ones(cap, np.int64)
        self.surface = np.zeros(cap, np.int64)
        self.surface[:self.n] = surface
        self.reflectance = np.ascontiguousarray(reflectance, dtype=np.float64)
        self.emission = np.ascontiguousarray(emission, dtype=np.float64)
        c = self.corners[:self.n]
        _element_geometry(c, self.area[:self.n], self.normal[:self.n], self.centroid[:self.n])
        self.direct = self.direct_spread = None

    def enable_direct(self) -> None:
        """Allocate :attr:`direct` and :attr:`direct_spread` (zeros), grown with the elements."""
        if self.direct is None:
            self.direct = np.zeros((self.capacity, 3))
            self.direct_spread = np.zeros(self.capacity)

    @property
    def capacity(self) -> int:
        return len(self.area)

    def reserve(self, extra: int) -> None:
        """Make room for ``extra`` more elements (doubling, so growth is amortised)."""
        need = self.n + int(extra)
        if need <= self.capacity:
            return
        cap = max(need, 2 * self.capacity)
        for name in ("corners", "is_quad", "area", "normal", "centroid", "parent", "child",
                     "surface", "direct", "direct_spread"):
            old = getattr(self, name)
            if old is None:
                continue
            new = np.zeros((cap,) + old.shape[1:], old.dtype)
            if name in ("parent", "child"):
                new[:] = -1
            new[:self.n] = old[:self.n]
            setattr(self, name, new)

    def root_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """The root elements as corner rows (4 R, 3) and cells (R, 4), -1 padding
        triangles: the geometry a :class:`radiosity.rays.RayScene` is built on."""
        n = self.n_roots
        cells = np.arange(4 * n).reshape(n, 4)
        cells[~self.is_quad[:n], 3] = -1
        return self.corners[:n].reshape(-1, 3), cells

    def cells(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """Elements ``lo .. hi - 1`` as corner rows (4 m, 3) and cells (m, 4), -1 padding
        triangles (the form :func:`radiosity.formfactors.direct_light.cell_samples` reads)."""
        m = hi - lo
        cells = np.arange(4 * m).reshape(m, 4)
        cells[~self.is_quad[lo:hi], 3] = -1
        return self.corners[lo:hi].reshape(-1, 3), cells

    def leaves(self) -> np.ndarray:
        """Ids of the elements without children, (L,) int64."""
        return np.flatnonzero(self.child[:self.n] < 0)

    def nbytes(self) -> int:
        """Bytes held by the element and cluster arrays (capacity included)."""
        return int(sum(a.nbytes for a in vars(self).values() if isinstance(a, np.ndarray)))


@njit
def _element_geometry(corners, area, normal, centroid):
    """Area, unit normal and area centroid of quads/triangles (4 corners, last repeated)."""
    for i in range(len(corners)):
        a, b, c, d = corners[i, 0], corners[i, 1], corners[i, 2], corners[i, 3]
        v1 = 0.5 * np.cross(b - a, c - a)
        v2 = 0.5 * np.cross(c - a, d - a)
        v = v1 + v2
        s = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        a1 = np.sqrt(v1[0] ** 2 + v1[1] ** 2 + v1[2] ** 2)
        a2 = np.sqrt(v2[0] ** 2 + v2[1] ** 2 + v2[2] ** 2)
        area[i] = s
        normal[i] = v / max(s, 1e-300)
        w = max(a1 + a2, 1e-300)
        centroid[i] = ((a + b + c) * a1 + (a + c + d) * a2) / (3.0 * w)


@njit
def subdivide(corners, is_quad, area, normal, centroid, parent, child, surface, e, n):
    """Give element ``e`` its four children at ids ``n .. n + 3`` (capacity reserved); returns n + 4."""
    p0, p1, p2, p3 = corners[e, 0], corners[e, 1], corners[e, 2], corners[e, 3]
    if is_quad[e]:
        m01, m12, m23, m30 = 0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p3), 0.5 * (p3 + p0)
        c = 0.25 * (p0 + p1 + p2 + p3)
        quads = ((p0, m01, c, m30), (m01, p1, m12, c), (c, m12, p2, m23), (m30, c, m23, p3))
        for k in range(4):
            q = quads[k]
            for j in range(4):
                corners[n + k, j] = q[j]
            is_quad[n + k] = True
    else:
        m01, m12, m20 = 0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p0)
        tris = ((p0, m01, m20), (m01, p1, m12), (m20, m12, p2), (m01, m12, m20))
        for k in range(4):
            t = tris[k]
            for j in range(3):
                corners[n + k, j] = t[j]
            corners[n + k, 3] = t[2]
            is_quad[n + k] = False
    _element_geometry(corners[n:n + 4], area[n:n + 4], normal[n:n + 4], centroid[n:n + 4])
    for k in range(4):
        parent[n + k] = e
        child[n + k] = -1
        surface[n + k] = surface[e]
    child[e] = n
    return n + 4


@njit
def subdivide_all(corners, is_quad, area, normal, centroid, parent, child, surface, elements, n):
    """:func:`subdivide` each of ``elements`` (leaves, capacity reserved for 4 each), children
    numbered from ``n`` in their order; returns the new element count."""
    for e in elements:
        n = subdivide(corners, is_quad, area, normal, centroid, parent, child, surface, e, n)
    return n


def root_cells(scene: Scene):
    """Root elements of a scene: corners (R, 4, 3), is_quad (R,), surface (R,).

    Convex planar quads stay whole; triangles too; every other polygon is
    triangulated (ear clipping made Delaunay, no refinement). The common cases
    (quads and triangles) are handled in bulk, without a Python loop per face.
    """
    corners, quad, surf = [], [], []

    def add(c, is_quad, si):
        corners.append(c)
        quad.append(np.full(len(c), is_quad))
        surf.append(np.full(len(c), si, np.int64))

    for si, s in enumerate(scene.surfaces):
        counts = np.diff(s.face_offsets)
        is_q = surface_quad_mask(s)
        q = np.flatnonzero(is_q)
        if len(q):
            add(s.vertices[s.face_vertices[s.face_offsets[q][:, None] + np.arange(4)]], True, si)
        t = np.flatnonzero(counts == 3)
        if len(t):
            add(s.vertices[s.face_vertices[s.face_offsets[t][:, None] + np.array([0, 1, 2, 2])]],
                False, si)
        for k in np.flatnonzero(~is_q & (counts != 3)):
            p = s.face(int(k))
            tris = triangulate_polygon(p)
            if len(tris):
                add(p[tris[:, [0, 1, 2, 2]]], False, si)
    if not corners:
        return np.zeros((0, 4, 3)), np.zeros(0, bool), np.zeros(0, np.int64)
    corners, quad, surf = np.concatenate(corners), np.concatenate(quad), np.concatenate(surf)
    keep = np.linalg.norm(newell_area_vector(corners), axis=1) > 0
    return corners[keep], quad[keep], surf[keep]


@njit
def _bvh(centroid, lo_e, hi_e, leaf):
    """Median-split BVH over element boxes; returns the order of elements and the cluster arrays."""
    n = len(centroid)
    order = np.arange(n)
    cap = 2 * n + 2          # a binary tree whose leaves are not empty
    first = np.empty(cap, np.int64)
    last = np.empty(cap, np.int64)
    left = -np.ones(cap, np.int64)
    right = -np.ones(cap, np.int64)
    parent = -np.ones(cap, np.int64)
    first[0], last[0] = 0, n
    m = 1
    stack = np.empty(cap, np.int64)
    top = 0
    stack[top] = 0
    top += 1
    while top > 0:
        top -= 1
        c = stack[top]
        a, b = first[c], last[c]
        if b - a <= leaf:
            continue
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for i in range(a, b):
            for d in range(3):
                v = centroid[order[i], d]
                lo[d] = min(lo[d], v)
                hi[d] = max(hi[d], v)
        axis = int(np.argmax(hi - lo))
        sub = order[a:b].copy()
        keys = centroid[sub, axis]
        s = np.argsort(keys, kind="mergesort")
        order[a:b] = sub[s]
        mid = (a + b) // 2
        for half in range(2):
            k = m
            m += 1
            first[k] = a if half == 0 else mid
            last[k] = mid if half == 0 else b
            parent[k] = c
            if half == 0:
                left[c] = k
            else:
                right[c] = k
            stack[top] = k
            top += 1
    return order, first[:m], last[:m], left[:m], right[:m], parent[:m]


@njit
def _cluster_sums(first, last, left, right, area, normal, lo_e, hi_e, cl_lo, cl_hi, cl_area,
                  cl_proj):
    """Boxes, areas and projected areas of clusters, children before parents (ids descending)."""
    for c in range(len(first) - 1, -1, -1):
        if left[c] < 0:
            for d in range(3):
                cl_lo[c, d] = np.inf
                cl_hi[c, d] = -np.inf
            cl_area[c] = 0.0
            cl_proj[c, :] = 0.0
            for e in range(first[c], last[c]):
                for d in range(3):
                    cl_lo[c, d] = min(cl_lo[c, d], lo_e[e, d])
                    cl_hi[c, d] = max(cl_hi[c, d], hi_e[e, d])
                    cl_proj[c, 2 * d] += area[e] * max(0.0, normal[e, d])
                    cl_proj[c, 2 * d + 1] += area[e] * max(0.0, -normal[e, d])
                cl_area[c] += area[e]
        else:
            a, b = left[c], right[c]
            for d in range(3):
                cl_lo[c, d] = min(cl_lo[a, d], cl_lo[b, d])
                cl_hi[c, d] = max(cl_hi[a, d], cl_hi[b, d])
            cl_area[c] = cl_area[a] + cl_area[b]
            cl_proj[c] = cl_proj[a] + cl_proj[b]


def build_hierarchy(scene: Scene) -> Hierarchy:
    """Root elements and the cluster hierarchy over them.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    Hierarchy
        Root elements in BVH order; surfaces' reflectance and emitted radiosity
        (pi x the material's radiance) per surface.
    """
    corners, quad, surf = root_cells(scene)
    refl, radiance = scene.surface_optics()
    emis = np.pi * radiance
    h = Hierarchy(corners, quad, surf, refl, emis)
    n = h.n
    lo_e, hi_e = corners.min(axis=1), corners.max(axis=1)
    order, first, last, left, right, parent = _bvh(h.centroid[:n].copy(), lo_e, hi_e, CLUSTER_LEAF)
    # renumber the roots in leaf order: every cluster is a contiguous range
    h.corners[:n] = corners[order]
    h.is_quad[:n] = quad[order]
    h.surface[:n] = surf[order]
    for name in ("area", "normal", "centroid"):
        getattr(h, name)[:n] = getattr(h, name)[:n][order]
    lo_e, hi_e = lo_e[order], hi_e[order]
    c = len(first)
    h.cl_first, h.cl_last, h.cl_left, h.cl_right, h.cl_parent = first, last, left, right, parent
    h.cl_lo, h.cl_hi = np.zeros((c, 3)), np.zeros((c, 3))
    h.cl_area, h.cl_proj = np.zeros(c), np.zeros((c, 6))
    _cluster_sums(first, last, left, right, h.area[:n], h.normal[:n], lo_e, hi_e,
                  h.cl_lo, h.cl_hi, h.cl_area, h.cl_proj)
    h.root_cumarea = np.concatenate([[0.0], np.cumsum(h.area[:n])])
    return h
