"""Geometric primitives shared by every stage: cell areas and normals, plane
frames, convex splitting, smooth corner groups, cell edges, polygon normals and
the grids and lattices that subdivide cells.

Cells are rows of a (N, 4) index array into a (V, 3) vertex array, counter-
clockwise seen from the front, ``-1`` in the last column for a triangle. This
module is a leaf: it imports nothing from the package, so any stage may use it.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.sparse import coo_matrix

from .jit import njit

__all__ = ["cell_geometry", "plane_coords", "split_convex", "corner_smooth_groups",
           "edge_successors", "cell_edges", "newell_normal",
           "plane_frame", "grid_cells", "triangle_lattice"]


def cell_geometry(vertices: np.ndarray, cells: np.ndarray):
    """Areas (N,), unit normals (N, 3) and centroids (N, 3) of tri/quad cells.

    The centroid is the area centroid (exact for planar quads), not the mean of
    the corners: a hemicube placed there sees the patch's true centre.
    """
    cells = np.asarray(cells)
    a = vertices[cells[:, 0]]
    b = vertices[cells[:, 1]]
    c = vertices[cells[:, 2]]
    is_quad = cells[:, 3] >= 0
    d = vertices[np.where(is_quad, cells[:, 3], cells[:, 2])]
    v1 = 0.5 * np.cross(b - a, c - a)          # triangle abc
    v2 = 0.5 * np.cross(c - a, d - a)          # triangle acd (zero for triangles)
    vec = v1 + v2
    area = np.linalg.norm(vec, axis=1)
    a1 = np.linalg.norm(v1, axis=1)
    a2 = np.linalg.norm(v2, axis=1)
    c1 = (a + b + c) / 3.0
    c2 = (a + c + d) / 3.0
    w = np.maximum(a1 + a2, 1e-300)
    centroid = (c1 * a1[:, None] + c2 * a2[:, None]) / w[:, None]
    normal = vec / np.maximum(area, 1e-300)[:, None]
    return area, normal, centroid



def plane_coords(pts: np.ndarray, normal: np.ndarray) -> list[tuple[float, float]]:
    """2D coordinates of points in the plane with the given normal (counter-clockwise kept)."""
    e1, e2 = plane_frame(normal)
    d = pts - pts.mean(axis=0)
    return list(zip((d @ e1).tolist(), (d @ e2).tolist()))


def split_convex(pts: np.ndarray, normal: np.ndarray, min_sin: float = 1e-7) -> list[list[int]]:
    """Cut a convex polygon with points on its edges into triangles and quads.

    Every point is kept as a corner of the pieces it touches (those are the
    hanging vertices to be absorbed), and no piece has a corner where its own
    boundary runs straight, so the pieces form a conforming mesh with their
    neighbours. Greedy: cut off the best-shaped valid quad or triangle (quads
    preferred) until the rest is one. When no valid cut is left (a polygon
    that is not convex after all), the whole polygon is fanned around its
    centroid instead.

    Parameters
    ----------
    pts : (n, 3) array_like
        Corners in order, counter-clockwise about ``normal``, scene units.
    normal : (3,) array_like
        Unit normal of the polygon's plane.
    min_sin : float
        Corners turning by less than this sine count as straight.

    Returns
    -------
    list of list of int
        Each piece's corners as local indices into ``pts``; the index
        ``len(pts)`` stands for the centroid, used only by the fan fallback.
    """
    pts = np.asarray(pts, dtype=np.float64)
    n0 = len(pts)
    if n0 < 3:
        return []
    xy = plane_coords(pts, normal)
    size = max(max(abs(x), abs(y)) for x, y in xy) or 1.0
    tiny = 1e-12 * size * size

    def area2(idx):
        a = 0.0
        m = len(idx)
        for k in range(m):
            x0, y0 = xy[idx[k]]
            x1, y1 = xy[idx[(k + 1) % m]]
            a += x0 * y1 - x1 * y0
        return a

    def corner(i0, i1, i2):
        """(sine of the turn, cosine of the interior angle) at i1."""
        ax, ay = xy[i1][0] - xy[i0][0], xy[i1][1] - xy[i0][1]
        bx, by = xy[i2][0] - xy[i1][0], xy[i2][1] - xy[i1][1]
        la = math.hypot(ax, ay)
        lb = math.hypot(bx, by)
        if la == 0 or lb == 0:
            return -1.0, 1.0
        return (ax * by - ay * bx) / (la * lb), -(ax * bx + ay * by) / (la * lb)

    def shape(idx):
        """Smallest interior angle (degrees) if all corners turn left, else None."""
        m = len(idx)
        worst = 180.0
        for k in range(m):
            sn, cs = corner(idx[k - 1], idx[k], idx[(k + 1) % m])
            if sn <= min_sin:
                return None
            worst = min(worst, math.degrees(math.acos(max(-1.0, min(1.0, cs)))))
        return worst

    def best_cut(poly):
        """(score, piece, rest) of the best-shaped quad or triangle to cut off, or None."""
        n = len(poly)
        best = None
        for m in (4, 3):
            if m > n:
                continue
            for i in range(n):
                piece = [poly[(i + k) % n] for k in range(m)]
                rest = [poly[(i + m - 1 + k) % n] for k in range(n - m + 2)]
                if len(rest) < 3:
                    continue
                sh = shape(piece)
                if sh is None or area2(rest) <= tiny:
                    continue
                score = sh + (12.0 if m == 4 else 0.0)
                if best is None or score > best[0]:
                    best = (score, piece, rest)
        return best

    pieces: list[list[int]] = []
    poly = list(range(n0))
    for depth in itertools.count():
        if len(poly) < 3 or area2(poly) <= tiny:
            return pieces
        n = len(poly)
        strict = [corner(poly[k - 1], poly[k], poly[(k + 1) % n])[0] > min_sin for k in range(n)]
        if sum(strict) < 3:
            return pieces
        if n <= 4 and all(strict):
            return pieces + [list(poly)]
        if depth > 4 * n0:          # every cut removes a corner: only a runaway gets here
            break
        cut = best_cut(poly)
        if cut is None:
            break
        pieces.append(cut[1])
        poly = cut[2]
    c = pts.mean(axis=0)
    return [[n0, k, (k + 1) % n0] for k in range(n0)
            if np.linalg.norm(np.cross(pts[k] - c, pts[(k + 1) % n0] - c)) > tiny]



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

    e_cell, e_col, a, b = cell_edges(cells)
    e_nxt = edge_successors(cells)[e_cell, e_col]
    ca, cb = corner_id[e_cell, e_col], corner_id[e_cell, e_nxt]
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
        from scipy.sparse.csgraph import connected_components   # costly import, rarely used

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


# ---- mesh topology and polygons

def edge_successors(cells: np.ndarray) -> np.ndarray:
    """Column of the corner each corner of a tri/quad cell runs to.

    Edge k of a cell goes from corner k to corner ``succ[:, k]``, so that every
    stage walks a cell's boundary the same way: quads ``[1, 2, 3, 0]``,
    triangles ``[1, 2, 0, 0]`` (the third edge wraps 2 -> 0; the padding column
    is no edge, its entry only keeps indexing in range).

    Parameters
    ----------
    cells : (N, 4) int array_like
        Quads, or triangles with -1 in the last column.

    Returns
    -------
    (N, 4) int64
    """
    cells = np.asarray(cells)
    succ = np.tile(np.array([1, 2, 3, 0], dtype=np.int64), (len(cells), 1))
    succ[cells[:, 3] < 0, 2] = 0
    return succ


def cell_edges(cells: np.ndarray):
    """Directed boundary edges of (N, 4) tri/quad cells, one per corner.

    Returns
    -------
    cell, corner, a, b : (K,) int64
        Edge ``corner`` of cell ``cell`` runs from vertex ``a`` to vertex ``b``
        (see :func:`edge_successors`); K = 4 per quad and 3 per triangle, in
        row-major order of the corners.
    """
    cells = np.asarray(cells)
    c, k = np.nonzero(cells >= 0)
    return c, k, cells[c, k], cells[c, edge_successors(cells)[c, k]]


def newell_normal(points: np.ndarray) -> np.ndarray:
    """Unit normal (3,) of a polygon of (n, 3) corners: :func:`newell_area_vector`
    scaled to length 1; the zero vector for a polygon of zero area."""
    v = newell_area_vector(points)
    return v / max(float(np.linalg.norm(v)), 1e-300)


def plane_frame(normal: np.ndarray, tangent: np.ndarray | None = None):
    """Orthonormal in-plane axes (e1, e2) with e1 x e2 = normal.

    Parameters
    ----------
    normal : (3,) array_like
        Unit normal of the plane.
    tangent : (3,) array_like, optional
        Direction e1 should follow (its part in the plane is used), e.g. a
        polygon's first edge; default the x axis, or y when the normal is
        near x.

    Returns
    -------
    e1, e2 : (3,) float64
        Unit vectors; counter-clockwise about ``normal`` stays counter-clockwise
        in (e1, e2) coordinates.
    """
    n = np.asarray(normal, dtype=np.float64)
    if tangent is None:
        tangent = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.asarray(tangent, dtype=np.float64)
    e1 = t - (t @ n) * n
    e1 = e1 / max(float(np.linalg.norm(e1)), 1e-300)
    return e1, np.cross(n, e1)


def grid_cells(ids: np.ndarray) -> np.ndarray:
    """Quads of a structured grid of vertex ids, (nu * nv, 4) int64.

    Parameters
    ----------
    ids : (nu + 1, nv + 1) int array_like
        Vertex id of grid point (i, j); i runs along the first parameter.

    Returns
    -------
    (nu * nv, 4) int64
        Cell (i, j) is ``[ids[i, j], ids[i+1, j], ids[i+1, j+1], ids[i, j+1]]``,
        counter-clockwise when (i, j) is; row-major in (i, j).
    """
    ids = np.asarray(ids)
    return np.stack([ids[:-1, :-1], ids[1:, :-1], ids[1:, 1:], ids[:-1, 1:]],
                    axis=-1).reshape(-1, 4).astype(np.int64)


def triangle_lattice(s: int):
    """The barycentric lattice that splits a triangle into s * s similar ones.

    Point (i, j) is ``a + i/s (b - a) + j/s (c - a)`` for corners a, b, c.

    Parameters
    ----------
    s : int
        Divisions per edge, >= 1.

    Returns
    -------
    lattice : list of (int, int)
        The (s + 1)(s + 2) / 2 points (i, j), i + j <= s, i outer.
    triangles : (s * s, 4) int64
        Sub-triangles as indices into ``lattice``, counter-clockwise as abc,
        -1 in the last column; rows of i, upward then downward ones.
    """
    lattice = [(i, j) for i in range(s + 1) for j in range(s + 1 - i)]
    index = {ij: k for k, ij in enumerate(lattice)}
    tris = []
    for i in range(s):
        for j in range(s - i):
            tris.append([index[i, j], index[i + 1, j], index[i, j + 1], -1])
            if i + j < s - 1:
                tris.append([index[i + 1, j], index[i + 1, j + 1], index[i, j + 1], -1])
    return lattice, np.array(tris, dtype=np.int64).reshape(-1, 4)


# ---- rays, clipping, frames (numba)
#
# Shared by the form factors, the rays and the rasterizer. The kernels are
# compiled through radiosity.jit, whose cache is keyed to the sources of every
# numba module, so a kernel calling these from another file never runs stale code.

__all__ += ["triangulate_cells", "newell_area_vector", "tangent_frames", "plane_distances",
            "clip_polygon", "unique_rows"]


def unique_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Groups of equal integer rows: ``np.unique(keys, axis=0, return_index=True,
    return_inverse=True)`` without the values, several times faster.

    Parameters
    ----------
    keys : (N, K) int64

    Returns
    -------
    first : (G,) int64
        The first row of each group, groups in lexicographic order of their key.
    inverse : (N,) int64
        The group of each row.
    """
    keys = np.asarray(keys)
    if len(keys) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # a stable sort keeps each group's first row first, as np.unique does
    order = np.lexsort(keys.T[::-1])
    ks = keys[order]
    new = np.r_[True, (ks[1:] != ks[:-1]).any(axis=1)]
    inverse = np.empty(len(keys), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


def triangulate_cells(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split tri/quad cells into triangles along the 0-2 diagonal.

    Parameters
    ----------
    cells : (N, 4) int array_like
        Counter-clockwise corners; ``-1`` in the last column marks a triangle.

    Returns
    -------
    triangles : (T, 3) int64
        Same orientation as their cells: quad ``abcd`` gives ``abc`` then ``acd``,
        the diagonal the rasterizer, Embree and the glTF export all draw. A
        cell's triangles are next to each other, cells in order.
    triangle_cell : (T,) int64
        The cell each triangle came from (non-decreasing).
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    quad = cells[:, 3] >= 0
    tris = np.concatenate([cells[:, :3], cells[quad][:, [0, 2, 3]]])
    owner = np.concatenate([np.arange(len(cells)), np.flatnonzero(quad)])
    order = np.argsort(owner, kind="stable")      # a stable sort keeps abc before acd
    return tris[order], owner[order]


def newell_area_vector(points: np.ndarray) -> np.ndarray:
    """Newell's area vector of polygons: unit normal times area.

    ``0.5 * sum_k p_k x p_{k+1}``, exact for planar polygons, convex or not,
    and for a slightly warped one the area vector of its projection on the
    best-fit plane. A corner repeated in place (a triangle padded to four
    corners) adds nothing.

    Parameters
    ----------
    points : (..., K, 3) array_like
        Corners of each polygon in order, counter-clockwise seen from the front.

    Returns
    -------
    (..., 3) float64
        Area vectors, length units squared; zero for a degenerate polygon.
    """
    p = np.asarray(points, dtype=np.float64)
    return 0.5 * np.cross(p, np.roll(p, -1, axis=-2)).sum(axis=-2)


def tangent_frames(normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Orthonormal right-handed frames ``(t1, t2, n)``, t1 along the given tangents.

    Parameters
    ----------
    normals : (N, 3) array_like
        Normals, any length > 0.
    tangents : (N, 3) array_like
        Directions for t1 (e.g. a cell's first edge); their normal part is
        removed. Where less than 1e-9 of one is left, the x axis (or y when the
        normal is within about 25 degrees of x) is used instead.

    Returns
    -------
    (N, 3, 3) float64
        Rows t1, t2 = n x t1 and the unit normal: ``frames[i] @ v`` gives the
        components of ``v`` in frame i.
    """
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    t = tangents - (tangents * n).sum(axis=1, keepdims=True) * n
    bad = np.linalg.norm(t, axis=1) < 1e-9
    if np.any(bad):
        alt = np.where(np.abs(n[bad, 0:1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        t[bad] = alt - (alt * n[bad]).sum(axis=1, keepdims=True) * n[bad]
    t1 = t / np.linalg.norm(t, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=1)


@njit
def plane_distances(px, py, pz, nx, ny, nz, poly, m, dist):
    """Signed heights ``n . (poly[k] - p)`` of a polygon's corners over a plane.

    Parameters
    ----------
    px, py, pz : float
        A point of the plane.
    nx, ny, nz : float
        Its normal (the heights are in units of its length).
    poly : (>= m, >= 3) float64
        Corners in the first three columns.
    m : int
        Number of corners.
    dist : (>= m,) float64
        Receives the heights, as :func:`clip_polygon` takes them.

    Returns
    -------
    lo, hi : float
        The smallest and largest height (``inf``, ``-inf`` for ``m = 0``).
    """
    lo = np.inf
    hi = -np.inf
    for k in range(m):
        h = nx * (poly[k, 0] - px) + ny * (poly[k, 1] - py) + nz * (poly[k, 2] - pz)
        dist[k] = h
        lo = min(lo, h)
        hi = max(hi, h)
    return lo, hi


@njit
def clip_polygon(src, n, dist, dst):
    """Sutherland-Hodgman: the part of polygon ``src[:n]`` where ``dist >= 0``.

    Every column of ``src`` (position and any attributes) is interpolated
    linearly along the cut edges. A crossing point is interpolated from the
    edge's inside end towards its outside end, whichever way the polygon runs,
    so two polygons sharing an edge get bit-identical crossing points there:
    neighbours stay watertight after clipping.

    Parameters
    ----------
    src : (>= n, C) float64
        Corners in order.
    n : int
        Number of corners.
    dist : (>= n,) float64
        Signed distance of each corner from the clipping plane, any scale,
        inside >= 0 (e.g. from :func:`plane_distances`).
    dst : (>= 2 n, C) float64
        Receives the clipped polygon, same orientation, starting with the
        crossing on the edge into corner 0 if there is one. A convex polygon
        gains at most one corner; a non-convex one up to one per edge.

    Returns
    -------
    int
        Corners written to ``dst`` (0 when nothing is inside; fewer than 3
        means nothing of area is left).
    """
    if n == 0:
        return 0
    nd = 0
    prev = n - 1
    dp = dist[prev]
    for i in range(n):
        di = dist[i]
        pin = dp >= 0.0
        iin = di >= 0.0
        if pin != iin:
            if pin:
                s_in, d_in, s_out, d_out = prev, dp, i, di
            else:
                s_in, d_in, s_out, d_out = i, di, prev, dp
            t = d_in / (d_in - d_out)
            for k in range(src.shape[1]):
                dst[nd, k] = src[s_in, k] + t * (src[s_out, k] - src[s_in, k])
            nd += 1
        if iin:
            for k in range(src.shape[1]):
                dst[nd, k] = src[i, k]
            nd += 1
        prev = i
        dp = di
    return nd
