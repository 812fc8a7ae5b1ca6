"""Uniform meshing: every surface cut into patches no longer than a given edge.

- A planar convex quad becomes a grid of quads, sized so that no edge exceeds
  ``max_edge`` and cells stay close to square (aspect ratio <= 2 wherever the
  quad's short side is longer than ``max_edge``).
- A convex n-gon becomes rings of triangles; a flat concave one a Delaunay
  triangulation of its cut boundary and a lattice inside (or, with sharp
  spikes, ear clipping made constrained-Delaunay by flips); the surface's
  triangles are then refined together by Rivara's longest-edge bisection
  until no edge exceeds ``max_edge``.
  Longest-edge bisection keeps the mesh conforming (no T-junctions) and bounds
  the smallest angle below by half the input's (Rivara 1984).
- Patches are then split into ``element_split**2`` elements each, at the same
  parameters on both sides of every shared edge, so elements conform too.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from ..errors import SceneError
from ..scene import Scene, Surface
from ..geometry import grid_cells, newell_area_vector, plane_frame, triangle_lattice, unique_rows
from ..jit import njit
from .mesh import Mesh
from .triangles import bisect_longest_edges, delaunay_flips

__all__ = ["mesh_scene", "max_edge_for_patches", "VertexPool", "surface_cells", "split_cells",
           "finish_surface", "grid_counts", "bilinear_points", "is_planar_convex_quad",
           "planar_convex_quads", "surface_quad_mask", "triangulate_polygon", "assemble_mesh"]

_PLANAR_TOL = 1e-6   # off-plane deviation, relative to the polygon's size


class VertexPool:
    """Collects positions of one surface; merges equal ones so shared edges share vertices.

    ``add`` hands out provisional ids; ``finish`` merges positions equal to within
    1e-9 of the surface size (points on a shared edge computed from either side
    differ only by rounding) and returns the map from provisional to final ids.

    Parameters
    ----------
    scale : float
        Size of the surface, scene units (the merge tolerance is 1e-9 of it).

    Attributes
    ----------
    n : int
        Provisional ids handed out so far.
    """

    def __init__(self, scale: float):
        self.q = max(scale, 1e-300) * 1e-9
        self.chunks: list[np.ndarray] = []
        self.n = 0

    def add(self, pts: np.ndarray) -> np.ndarray:
        """Append (k, 3) positions; returns their (k,) provisional ids."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        self.chunks.append(pts)
        ids = np.arange(self.n, self.n + len(pts))
        self.n += len(pts)
        return ids

    def array(self) -> np.ndarray:
        """(n, 3) positions by provisional id (nothing merged)."""
        return np.concatenate(self.chunks) if self.chunks else np.zeros((0, 3))

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        """Merged positions (V, 3) and the (n,) map from provisional to final ids."""
        pts = self.array()
        first, inverse = unique_rows(np.round(pts / self.q).astype(np.int64))
        return pts[first], inverse


def planar_convex_quads(q: np.ndarray) -> np.ndarray:
    """Which quads, (Q, 4, 3), are flat (1e-6 of their size) and strictly convex; (Q,) bool.

    Those are meshed as bilinear grids; every other polygon is triangulated.
    """
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4, 3)
    n = newell_area_vector(q)
    area = np.linalg.norm(n, axis=1)
    n = n / np.maximum(area, 1e-300)[:, None]
    size = np.ptp(q, axis=1).max(axis=1)
    off = np.abs(np.einsum("qkd,qd->qk", q - q.mean(axis=1, keepdims=True), n)).max(axis=1)
    e = np.roll(q, -1, axis=1) - q
    turns = np.einsum("qkd,qd->qk", np.cross(e, np.roll(e, -1, axis=1)), n)
    return (area > 0) & (off <= _PLANAR_TOL * size) & np.all(turns > 1e-12 * (size * size)[:, None], axis=1)


def is_planar_convex_quad(p: np.ndarray) -> bool:
    """Whether a polygon, (n, 3), is a flat, strictly convex quad (:func:`planar_convex_quads`)."""
    return len(p) == 4 and bool(planar_convex_quads(p)[0])


def surface_quad_mask(surface: Surface) -> np.ndarray:
    """(F,) bool: the surface's faces that :func:`planar_convex_quads` grids."""
    counts = np.diff(surface.face_offsets)
    mask = np.zeros(len(counts), bool)
    four = np.flatnonzero(counts == 4)
    if len(four):
        idx = surface.face_offsets[four][:, None] + np.arange(4)
        mask[four] = planar_convex_quads(surface.vertices[surface.face_vertices[idx]])
    return mask


# Polygons with more corners than this go to the compiled ear clipper.
_SMALL_POLYGON = 32


def _plane_uv(p: np.ndarray) -> np.ndarray | None:
    """The polygon (n, 3) projected on the axis plane its normal is closest to, (n, 2),
    kept counter-clockwise; None for a polygon of zero area."""
    n = newell_area_vector(p)
    if np.linalg.norm(n) == 0:
        return None
    axis = int(np.argmax(np.abs(n)))
    uv = np.delete(p, axis, axis=1)
    return uv[:, ::-1] if n[axis] < 0 else uv


def _ear_clip(p: np.ndarray) -> list[tuple[int, int, int]]:
    """Triangulate a simple polygon (convex or not) in its best-fit plane.

    Small polygons by plain ear clipping (quadratic, but cheap at a few dozen
    corners); larger ones by :func:`_ear_clip_indexed`, which tests only the
    reflex corners near each candidate ear through a uniform grid.
    """
    uv = _plane_uv(p)
    if uv is None:
        return []
    if len(p) > _SMALL_POLYGON:
        return [tuple(t) for t in _ear_clip_indexed(uv).tolist()]
    idx = list(range(len(p)))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(p) ** 2:
        guard += 1
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = uv[i0], uv[i1], uv[i2]
            if cross(a, b, c) <= 0:
                continue          # reflex corner: not an ear
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                q = uv[j]
                if cross(a, b, q) >= 0 and cross(b, c, q) >= 0 and cross(c, a, q) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                idx.pop(k)
                break
        else:
            break                 # self-intersecting: fan the rest
    for k in range(1, len(idx) - 1):
        tris.append((idx[0], idx[k], idx[k + 1]))
    return tris


def triangulate_polygon(p: np.ndarray) -> np.ndarray:
    """Triangles (T, 3) of a simple polygon (n, 3): ear clipping, then Delaunay flips.

    Ear clipping alone fans slivers across combs and stars; the flips
    (:func:`radiosity.meshing.triangles.delaunay_flips`) make the triangulation
    constrained-Delaunay in the polygon's plane, which bisection then refines
    with a count near the polygon's area over the edge squared.
    """
    tris = np.asarray(_ear_clip(p), dtype=np.int64).reshape(-1, 3)
    if len(tris) < 2:
        return tris
    return delaunay_flips(_plane_uv(p), tris)


def _ear_clip_indexed(uv: np.ndarray) -> np.ndarray:
    """Ear clipping of a counter-clockwise simple polygon, (n, 2), fast in practice.

    Returns (n - 2, 3) corner indices, each triangle counter-clockwise. Only
    reflex (or flat) corners can lie inside an ear, and a corner never turns
    reflex once convex, so the ear test looks only at the reflex corners in the
    grid cells its triangle's box covers. A polygon with no ear left (self-
    intersecting) has its rest fanned, as the small-polygon path does.
    """
    uv = np.ascontiguousarray(uv, dtype=np.float64)
    return _ear_clip_kernel(uv[:, 0].copy(), uv[:, 1].copy())


@njit
def _ear_clip_kernel(x, y):
    n = len(x)
    out = np.empty((max(n - 2, 0), 3), np.int64)
    if n < 3:
        return out[:0]
    prv = np.empty(n, np.int64)
    nxt = np.empty(n, np.int64)
    for i in range(n):
        prv[i] = (i - 1) % n
        nxt[i] = (i + 1) % n
    alive = np.ones(n, np.bool_)
    reflex = np.zeros(n, np.bool_)
    for i in range(n):
        a, c = prv[i], nxt[i]
        reflex[i] = ((x[i] - x[a]) * (y[c] - y[a]) - (y[i] - y[a]) * (x[c] - x[a])) <= 0
    # uniform grid of about one corner per cell, cells about square
    x0, x1, y0, y1 = x.min(), x.max(), y.min(), y.max()
    w, h = max(x1 - x0, 1e-300), max(y1 - y0, 1e-300)
    gx = max(1, min(n, int(np.sqrt(n * w / h))))
    gy = max(1, min(n, int(np.sqrt(n * h / w))))
    wx, wy = w / gx, h / gy
    cell = np.empty(n, np.int64)
    for i in range(n):
        cx = min(gx - 1, int((x[i] - x0) / wx))
        cy = min(gy - 1, int((y[i] - y0) / wy))
        cell[i] = cy * gx + cx
    order = np.argsort(cell, kind="mergesort")
    start = np.searchsorted(cell[order], np.arange(gx * gy + 1))
    m = 0
    remaining = n
    ear = 0
    stop = 0
    while remaining > 3:
        a, c = prv[ear], nxt[ear]
        ax, ay, bx, by, qx, qy = x[a], y[a], x[ear], y[ear], x[c], y[c]
        is_ear = False
        if not reflex[ear]:
            is_ear = True
            cx0 = min(gx - 1, int((min(ax, bx, qx) - x0) / wx))
            cx1 = min(gx - 1, int((max(ax, bx, qx) - x0) / wx))
            cy0 = min(gy - 1, int((min(ay, by, qy) - y0) / wy))
            cy1 = min(gy - 1, int((max(ay, by, qy) - y0) / wy))
            for cy in range(cy0, cy1 + 1):
                if not is_ear:
                    break
                for cx in range(cx0, cx1 + 1):
                    k = cy * gx + cx
                    for t in range(start[k], start[k + 1]):
                        j = order[t]
                        if not alive[j] or not reflex[j] or j == a or j == ear or j == c:
                            continue
                        px, py = x[j], y[j]
                        if ((bx - ax) * (py - ay) - (by - ay) * (px - ax) >= 0
                                and (qx - bx) * (py - by) - (qy - by) * (px - bx) >= 0
                                and (ax - qx) * (py - qy) - (ay - qy) * (px - qx) >= 0):
                            is_ear = False
                            break
                    if not is_ear:
                        break
        if is_ear:
            out[m, 0], out[m, 1], out[m, 2] = a, ear, c
            m += 1
            alive[ear] = False
            nxt[a] = c
            prv[c] = a
            remaining -= 1
            for v in (a, c):
                pa, pc = prv[v], nxt[v]
                reflex[v] = ((x[v] - x[pa]) * (y[pc] - y[pa])
                             - (y[v] - y[pa]) * (x[pc] - x[pa])) <= 0
            # go on past c, as mapbox's earcut does: clipping at a again and
            # again would fan around c, long slivers with big boxes
            ear = nxt[c]
            stop = ear
            continue
        ear = nxt[ear]
        if ear == stop:
            break              # no ear left: self-intersecting, fan the rest
    first = ear
    v = nxt[first]
    while nxt[v] != first:
        out[m, 0], out[m, 1], out[m, 2] = first, v, nxt[v]
        m += 1
        v = nxt[v]
    return out[:m]


def _is_convex(p: np.ndarray) -> bool:
    n = newell_area_vector(p)
    size = np.ptp(p, axis=0).max()
    e = np.roll(p, -1, axis=0) - p
    turns = np.cross(e, np.roll(e, -1, axis=0)) @ n
    return bool(np.all(turns > -1e-12 * size ** 3))


def _split_edges(p: np.ndarray, max_edge: float) -> np.ndarray:
    """The polygon (n, 3) with each edge cut into equal pieces no longer than ``max_edge``.

    A concave polygon's long edges would otherwise stay single edges of the
    triangulation, and the slivers fanned from them cost bisection a count
    quadratic in the edge's length. Equal pieces put the same points on an
    edge from either side, so neighbouring polygons still conform.
    """
    q = np.roll(p, -1, axis=0)
    m = np.maximum(1, np.ceil(np.linalg.norm(q - p, axis=1) / max_edge - 1e-9)).astype(np.int64)
    if m.sum() > MAX_TRIANGLES:
        raise SceneError(f"a {max_edge:.3g}-unit patch edge would cut one polygon's boundary "
                         f"into more than {MAX_TRIANGLES:,} pieces: ask for fewer patches")
    k = np.repeat(np.arange(len(p)), m)
    t = (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)) / m[k]
    return p[k] + t[:, None] * (q[k] - p[k])


def _inside(ex0, ey0, ex1, ey1, px, py) -> np.ndarray:
    """Even-odd test of points (px, py) against closed edges (ex0, ey0) -> (ex1, ey1).

    A horizontal ray to the left of each point, counted per distinct y: the
    crossings of all edges with the rows are sorted once, then counted by
    binary search, O((E + P) log) instead of E * P.
    """
    rows, inv = np.unique(py, return_inverse=True)
    lo, hi = np.minimum(ey0, ey1), np.maximum(ey0, ey1)
    r0 = np.searchsorted(rows, lo, side="left")      # half-open: lo <= y < hi
    r1 = np.searchsorted(rows, hi, side="left")
    cnt = np.maximum(r1 - r0, 0)
    e = np.repeat(np.arange(len(ex0)), cnt)
    r = np.repeat(r0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    y = rows[r]
    f = (y - ey0[e]) / (ey1[e] - ey0[e])
    x = ex0[e] + f * (ex1[e] - ex0[e])
    width = max(float(np.ptp(np.r_[ex0, px])), 1e-300) * 4.0
    base = float(min(ex0.min(), px.min())) - width
    key = np.sort(r * width + (x - base))            # (row, x) as one sortable number
    left = np.searchsorted(key, inv * width + (px - base))
    first = np.searchsorted(key, inv * width)
    return (left - first) % 2 == 1


def _lattice_triangulate(p: np.ndarray, max_edge: float):
    """Quality triangles of a flat concave polygon (n, 3): points (V, 3), triangles (T, 3).

    The boundary is cut into pieces of about ``0.8 * max_edge``, a triangular
    lattice at that spacing fills the inside (kept clear of the boundary), and
    the Delaunay triangulation of the lot (Qhull) keeps the triangles inside
    (those not reachable from the hull without crossing the boundary).
    Boundary pieces that Delaunay misses (a thin part of the polygon, the other
    side closer than the spacing) are halved until all are edges. Returns None
    when the polygon is not flat, or the pieces do not all appear within a few
    rounds and twice the points (sharp spikes); the caller ear-clips then.
    """
    # imported here, not with the module: costly, and only concave polygons need them
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import Delaunay, cKDTree

    normal = newell_area_vector(p)
    area = float(np.linalg.norm(normal))
    size = float(np.ptp(p, axis=0).max())
    if area <= 0 or size <= 0:
        return None
    normal = normal / area
    origin = p.mean(axis=0)
    if np.abs((p - origin) @ normal).max() > _PLANAR_TOL * size:
        return None
    e1, e2 = plane_frame(normal, p[1] - p[0])
    h = 0.8 * max_edge
    b = _split_edges(p, h)
    uv = np.c_[(b - origin) @ e1, (b - origin) @ e2]
    if area / (0.433 * h * h) > MAX_TRIANGLES:
        raise SceneError(f"a {max_edge:.3g}-unit patch edge would need more than "
                         f"{MAX_TRIANGLES:,} triangles on one polygon: ask for fewer patches")
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    rows = np.arange(lo[1] + 0.5 * h, hi[1], h * 0.8660254037844386)
    cols = np.arange(lo[0] + 0.25 * h, hi[0], h)
    gx, gy = np.meshgrid(cols, rows)
    gx = gx + 0.5 * h * (np.arange(len(rows)) % 2)[:, None]
    lat = np.c_[gx.ravel(), gy.ravel()]
    nxt = np.roll(uv, -1, axis=0)
    if len(lat):
        lat = lat[_inside(uv[:, 0], uv[:, 1], nxt[:, 0], nxt[:, 1], lat[:, 0], lat[:, 1])]
    if len(lat):
        d, _ = cKDTree(uv).query(lat)
        lat = lat[d > 0.6 * h]
    ring, ring3 = uv, b
    # sharp spikes need their sides halved again and again before Delaunay
    # has them: past a few rounds or twice the points, ear clipping does better
    for _ in range(4):
        pts = np.r_[ring, lat]
        try:
            dt = Delaunay(pts)
        except Exception:                  # Qhull refuses (all points on a line)
            return None
        tri = dt.simplices.astype(np.int64)
        n = len(pts)
        # edge opposite corner j of each triangle, as one integer key
        ea, eb = tri[:, [1, 2, 0]], tri[:, [2, 0, 1]]
        ekey = np.minimum(ea, eb) * n + np.maximum(ea, eb)
        a = np.arange(len(ring))
        c = (a + 1) % len(ring)
        key = np.minimum(a, c) * n + np.maximum(a, c)
        missing = ~np.isin(key, ekey)
        if not missing.any():
            break
        if len(ring) + missing.sum() > 2 * len(uv) + 64:
            return None
        mid = 0.5 * (ring[missing] + ring[c[missing]])
        # points inside a missing piece's diametral circle keep it out: drop them
        if len(lat):
            r = 0.5 * np.linalg.norm(ring[c[missing]] - ring[missing], axis=1)
            near = cKDTree(lat).query_ball_point(mid, r * 1.0001)
            drop = np.unique(np.concatenate([np.asarray(x, np.int64) for x in near]))
            lat = np.delete(lat, drop, axis=0)
        ins = np.flatnonzero(missing) + 1
        ring = np.insert(ring, ins, mid, axis=0)
        ring3 = np.insert(ring3, ins, 0.5 * (ring3[missing] + ring3[c[missing]]), axis=0)
    else:
        return None
    # inside = not reachable from the hull without crossing the boundary
    nb = dt.neighbors.astype(np.int64)
    t = len(tri)
    free = ~np.isin(ekey, key)
    src = np.repeat(np.arange(t), 3).reshape(t, 3)
    dst = np.where(nb >= 0, nb, t)               # t: the outside, beyond the hull
    g = sp.coo_matrix((np.ones(free.sum()), (src[free], dst[free])), shape=(t + 1, t + 1))
    _, label = connected_components(g, directed=False)
    tri = tri[label[:t] != label[t]]
    d = pts[tri]
    signed = ((d[:, 1, 0] - d[:, 0, 0]) * (d[:, 2, 1] - d[:, 0, 1])
              - (d[:, 1, 1] - d[:, 0, 1]) * (d[:, 2, 0] - d[:, 0, 0]))
    tri[signed < 0] = tri[signed < 0][:, ::-1]
    xyz = origin + pts[:, :1] * e1 + pts[:, 1:] * e2
    xyz[:len(ring)] = ring3         # the boundary exactly, so neighbours still merge
    return xyz, tri


def _resample_loop(loop: np.ndarray, m: int) -> np.ndarray:
    """m points evenly spaced by arc length along a closed polyline."""
    seg = np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(m) * cum[-1] / m
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(loop) - 1)
    t = (s - cum[k]) / np.maximum(seg[k], 1e-300)
    return loop[k] + t[:, None] * (np.roll(loop, -1, axis=0)[k] - loop[k])


def _stitch(inner: list[int], outer: list[int], pos) -> list[tuple[int, int, int]]:
    """Triangulate the band between two closed loops of vertex ids (same winding).

    The classic greedy strip: advance along whichever loop gives the shorter
    diagonal. ``inner`` may be a single point (a fan).
    """
    if len(inner) == 1:
        c = inner[0]
        return [(c, outer[k], outer[(k + 1) % len(outer)]) for k in range(len(outer))]
    pa, pb = pos(inner), pos(outer)
    start = int(np.argmin(np.linalg.norm(pb - pa[0], axis=1)))
    outer = outer[start:] + outer[:start]
    pb = np.roll(pb, -start, axis=0)
    na, nb = len(inner), len(outer)
    i = j = 0
    tris = []
    while i < na or j < nb:
        a0, b0 = inner[i % na], outer[j % nb]
        a1, b1 = inner[(i + 1) % na], outer[(j + 1) % nb]
        adv_a = i < na and (j >= nb or np.linalg.norm(pa[(i + 1) % na] - pb[j % nb])
                            <= np.linalg.norm(pb[(j + 1) % nb] - pa[i % na]))
        if adv_a:
            tris.append((a0, b0, a1))
            i += 1
        else:
            tris.append((a0, b0, b1))
            j += 1
    return tris


def _ring_triangulate(pool: VertexPool, p: np.ndarray, max_edge: float) -> list:
    """Triangulate a convex polygon in rings shrinking to its centroid.

    Ear clipping a many-sided convex polygon (a disk) makes a fan of slivers
    that bisection can only fix with thousands of triangles; rings of evenly
    spaced points give triangles with edges near ``max_edge`` from the start.
    """
    centre = p.mean(axis=0)
    # the area centroid of the fan around the vertex mean
    tri_c = (p + np.roll(p, -1, axis=0) + centre) / 3.0
    w = np.linalg.norm(np.cross(p - centre, np.roll(p, -1, axis=0) - centre), axis=1)
    centre = (tri_c * w[:, None]).sum(axis=0) / max(w.sum(), 1e-300)
    radius = np.linalg.norm(p - centre, axis=1).max()
    # band diagonals run about sqrt(2) times the spacing: keep them under max_edge
    max_edge = 0.7 * max_edge
    rings = max(1, math.ceil(radius / max_edge - 1e-9))
    # boundary ring: the polygon's corners and its edges split to max_edge
    loops = [_split_edges(p, max_edge)]
    for r in range(rings - 1, 0, -1):
        scaled = centre + (p - centre) * (r / rings)
        perim = np.linalg.norm(np.roll(scaled, -1, axis=0) - scaled, axis=1).sum()
        loops.append(_resample_loop(scaled, max(3, math.ceil(perim / max_edge - 1e-9))))
    loops.append(centre[None, :])
    ids = [list(pool.add(lp)) for lp in loops]
    allpts = pool.array()
    tris = []
    for outer, inner in zip(ids[:-1], ids[1:]):
        tris.extend(_stitch(inner, outer, lambda v: allpts[v]))
    return tris


def grid_counts(p: np.ndarray, max_edge: float) -> tuple[int, int]:
    """Grid cells (nu, nv) of a quad, (4, 3), so that no edge exceeds ``max_edge``.

    nu divides the edges 0-1 and 3-2, nv the edges 0-3 and 1-2. The short
    direction gets the fewest cells under ``max_edge`` and the long one about
    as many as make the cells square (aspect ratio <= 2 wherever the short side
    is longer than ``max_edge``).
    """
    lu = max(np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[3]))
    lv = max(np.linalg.norm(p[3] - p[0]), np.linalg.norm(p[2] - p[1]))
    short, long_ = (lu, lv) if lu <= lv else (lv, lu)
    n_short = max(1, math.ceil(short / max_edge - 1e-9))
    h = short / n_short
    n_long = max(math.ceil(long_ / max_edge - 1e-9), round(long_ / h), 1)
    return (n_short, n_long) if lu <= lv else (n_long, n_short)


def bilinear_points(p: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of the bilinear patch through quad corners ``p`` (4, 3), at (s, t) in [0, 1]^2.

    ``s`` runs from corner 0 to 1, ``t`` from 0 to 3; the result has shape
    ``s.shape + (3,)``, scene units.
    """
    s = s[..., None]
    t = t[..., None]
    return ((1 - s) * (1 - t) * p[0] + s * (1 - t) * p[1] + s * t * p[2] + (1 - s) * t * p[3])


def _grid_quads(pool: VertexPool, p: np.ndarray, nu: int, nv: int) -> np.ndarray:
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    return grid_cells(pool.add(bilinear_points(p, s, t).reshape(-1, 3)).reshape(nu + 1, nv + 1))


# Triangles one surface's bisection may make: about 1 GB of working arrays.
MAX_TRIANGLES = 10_000_000


def _bisect(pts: np.ndarray, tris: np.ndarray, max_edge: float):
    """Longest-edge bisection of merged triangles, refused past :data:`MAX_TRIANGLES`."""
    out = bisect_longest_edges(pts, tris, max_edge, MAX_TRIANGLES)
    if out is None:
        raise SceneError(f"a {max_edge:.3g}-unit patch edge would need more than "
                         f"{MAX_TRIANGLES:,} triangles on one surface: ask for fewer patches")
    return out


def split_cells(pool: VertexPool, verts: np.ndarray, cells: np.ndarray, s: int):
    """Split each cell into s * s sub-cells, adding their new corners to ``pool``.

    Quads become bilinear s x s grids, triangles the barycentric lattice
    (:func:`radiosity.geometry.triangle_lattice`); both place the points of a
    shared edge at the same parameters from either side, so after
    ``pool.finish()`` the sub-cells conform.

    Parameters
    ----------
    pool : VertexPool
        Receives the sub-cells' corners (corners of ``cells`` included again).
    verts : (V, 3) float64
        Positions ``cells`` index, scene units.
    cells : (N, 4) int64
        Quads, or triangles with -1 last.
    s : int
        Divisions per edge, >= 1.

    Returns
    -------
    sub_cells : (N * s * s, 4) int64
        Provisional ids of ``pool``; -1 pads triangles.
    parent : (N * s * s,) int64
        The cell each sub-cell lies in.
    """
    out, parent = [], []
    u = np.linspace(0, 1, s + 1)
    lattice, local = triangle_lattice(s)
    for ci, cell in enumerate(cells):
        if cell[3] >= 0:
            sub = _grid_quads(pool, verts[cell], s, s)
        else:
            a, b, c = verts[cell[:3]]
            ids = pool.add(np.array([a + u[i] * (b - a) + u[j] * (c - a) for i, j in lattice]))
            sub = np.where(local >= 0, ids[local], -1)
        out.append(sub)
        parent.append(np.full(len(sub), ci))
    return np.concatenate(out), np.concatenate(parent)


def _uniform_split(pts: np.ndarray, tris: np.ndarray, max_edge: float) -> int:
    """Divisions per edge of the uniform split that precedes bisection.

    Sized to the triangle with the shortest longest edge, but never more than
    four times the triangles that the area needs: an n-split of a sliver makes
    n^2 slivers where bisection would make about n triangles.
    """
    e = pts[np.roll(tris, -1, axis=1)] - pts[tris]
    n = max(1, math.ceil(np.linalg.norm(e, axis=2).max(axis=1).min() / max_edge - 1e-9))
    area = 0.5 * np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1).sum()
    needed = area / (0.25 * math.sqrt(3.0) * max_edge * max_edge)
    return max(1, min(n, math.isqrt(max(1, int(4 * needed / len(tris))))))


def _run_ends(flag: np.ndarray) -> np.ndarray:
    """For each index, the end (exclusive) of the run of True values it starts or lies in."""
    n = len(flag)
    idx = np.arange(n)
    # the next False at or after each index (n where none)
    nxt = np.where(~flag, idx, n)
    return np.minimum.accumulate(nxt[::-1])[::-1] if n else nxt


def surface_cells(surface: Surface, max_edge: float):
    """Uniform patches of one surface, before its vertices are merged.

    Planar convex quads become grids (:func:`grid_counts`), convex n-gons rings
    of triangles, every other polygon ear-clipped triangles; triangles are then
    bisected until no edge exceeds ``max_edge``.

    Parameters
    ----------
    surface : Surface
    max_edge : float
        Longest patch edge, scene units.

    Returns
    -------
    pool : VertexPool
        The positions; ``pool.finish()`` merges the copies of shared corners.
    cells : (P, 4) int64
        Patches as provisional ids of ``pool``; -1 pads triangles.
    """
    scale = float(np.ptp(surface.vertices, axis=0).max())
    pool = VertexPool(scale)
    quads, tris = [], []
    is_quad = surface_quad_mask(surface)
    counts = np.diff(surface.face_offsets)
    # runs of triangles are added whole: a per-face ear clip of a triangle gives it
    # back as it is, at ~0.1 ms a face (a 250,000-triangle file spent a minute here)
    tri_run_end = _run_ends(counts == 3)
    k = 0
    while k < surface.n_faces:
        if counts[k] == 3:
            end = tri_run_end[k]
            fv = surface.face_vertices[surface.face_offsets[k]:surface.face_offsets[end]]
            # the run's vertices once each (not a copy per corner: the merge below
            # then sorts a third as many points), in the surface's order
            if k == 0 and end == surface.n_faces:
                used, local = None, fv
            else:
                used, local = np.unique(fv, return_inverse=True)
            pts = surface.vertices if used is None else surface.vertices[used]
            ids = pool.add(pts)[local].reshape(-1, 3)
            # what _plane_uv drops: a triangle of exactly zero area
            tris.append(ids[_nonzero_triangles(pts, local.reshape(-1, 3))])
            k = end
            continue
        p = surface.face(k)
        if is_quad[k]:
            quads.append(_grid_quads(pool, p, *grid_counts(p, max_edge)))
        elif len(p) > 4 and _is_convex(p):
            tris.append(np.asarray(_ring_triangulate(pool, p, max_edge), np.int64).reshape(-1, 3))
        else:
            lattice = None
            if len(p) > 3 and not _is_convex(p):
                lattice = _lattice_triangulate(p, max_edge)
                if lattice is None:
                    p = _split_edges(p, max_edge)
            if lattice is None:
                ids = pool.add(p)
                tris.append(ids[triangulate_polygon(p)].reshape(-1, 3))
            else:
                ids = pool.add(lattice[0])
                tris.append(np.asarray(ids[lattice[1]]).reshape(-1, 3))
        k += 1
    cells = []
    tris = np.concatenate(tris).astype(np.int64) if tris else np.zeros((0, 3), np.int64)
    if len(tris) and _longest_edge2(pool.array(), tris) <= max_edge * max_edge * (1 - 1e-6):
        # nothing to split (a fine input mesh): the triangles go on as they are,
        # as the split and the bisection below would give them back; the margin
        # keeps edges that merging corners could move across the limit out of it
        cells.append(np.concatenate([tris, -np.ones((len(tris), 1), np.int64)], axis=1))
    elif len(tris):
        # bisection needs shared corners merged first, or it cannot see neighbours
        pts, remap = pool.finish()
        tris = remap[tris]
        # a uniform n-split first, sized to the smallest triangle, gives counts that
        # grow smoothly as the edge shrinks; bisection then finishes larger ones
        n = _uniform_split(pts, tris, max_edge)
        if n > 1:
            sub = VertexPool(scale)
            sub.add(pts)
            cells3 = np.concatenate([tris, -np.ones((len(tris), 1), np.int64)], axis=1)
            fine, _ = split_cells(sub, pts, cells3, n)
            pts, remap = sub.finish()
            tris = remap[fine[:, :3]]
        pts, t = _bisect(pts, tris, max_edge)
        base = pool.n
        pool.add(pts)
        t = t + base
        cells.append(np.concatenate([t, -np.ones((len(t), 1), np.int64)], axis=1))
    if quads:
        cells.insert(0, np.concatenate(quads))
    return pool, np.concatenate(cells)


def finish_surface(pool: VertexPool, patches: np.ndarray, element_split: int):
    """Split one surface's patches into elements and merge its vertices.

    Parameters
    ----------
    pool : VertexPool
        The surface's positions; ``patches`` index them by provisional id.
    patches : (P, 4) int64
        -1 pads triangles.
    element_split : int
        Each patch becomes ``element_split**2`` elements (:func:`split_cells`).

    Returns
    -------
    vertices : (V, 3) float64
        Merged positions, scene units.
    patches : (P, 4) int64
    elements : (E, 4) int64
        Into ``vertices``; -1 pads triangles.
    element_patch : (E,) int64
        The patch each element lies in.
    """
    if element_split > 1:
        elements, parent = split_cells(pool, pool.array(), patches, element_split)
    else:
        elements, parent = patches.copy(), np.arange(len(patches))
    verts, remap = pool.finish()
    patches = remap[patches] * (patches >= 0) - (patches < 0)
    elements = remap[elements] * (elements >= 0) - (elements < 0)
    return verts, patches, elements, parent


def _mesh_surface(surface: Surface, max_edge: float, element_split: int):
    return finish_surface(*surface_cells(surface, max_edge), element_split)


def mesh_scene(scene: Scene, max_edge: float | None = None, patches: int | None = None,
               element_split: int = 1) -> Mesh:
    """Mesh every surface of ``scene`` uniformly.

    Parameters
    ----------
    scene : Scene
    max_edge : float, optional
        Longest patch edge, in scene units.
    patches : int, optional
        Target total number of patches instead of ``max_edge`` (met to within a
        few percent by adjusting the edge length).
    element_split : int
        Each patch is cut into ``element_split**2`` elements.
    """
    max_edge = resolve_max_edge(scene, max_edge, patches)
    check_element_split(element_split)
    return _mesh(scene, max_edge, element_split)


DEFAULT_PATCHES = 3000


def check_mesh_size(max_edge: float | None = None, patches: int | None = None) -> None:
    """Raise the one-line error for a bad mesh size, before any scene is read.

    At most one of ``max_edge`` (a positive, finite length in scene units) and
    ``patches`` (a positive whole number) may be given; neither means
    :data:`DEFAULT_PATCHES` patches.
    """
    if max_edge is not None and patches is not None:
        raise SceneError("give either a maximum edge length or a patch count, not both")
    if patches is not None and (isinstance(patches, bool) or int(patches) != patches
                                or patches < 1):
        raise SceneError(f"the patch count must be a positive whole number, got {patches}")
    if max_edge is not None and not (max_edge > 0 and math.isfinite(max_edge)):
        raise SceneError(f"maximum edge length must be positive, got {max_edge}")


def check_element_split(element_split: int) -> None:
    """Raise the one-line error unless ``element_split`` is a whole number >= 1."""
    if isinstance(element_split, bool) or int(element_split) != element_split or element_split < 1:
        raise SceneError(f"element split must be a whole number >= 1, got {element_split}")


def resolve_max_edge(scene: Scene, max_edge: float | None = None,
                     patches: int | None = None) -> float:
    """The patch edge length, scene units, that one mesh-size request asks for.

    The one place a ``max_edge`` / ``patches`` pair is checked
    (:func:`check_mesh_size`) and turned into a length: ``patches`` through
    :func:`max_edge_for_patches`, neither through :data:`DEFAULT_PATCHES`.
    """
    check_mesh_size(max_edge, patches)
    if max_edge is None:
        max_edge = max_edge_for_patches(scene, DEFAULT_PATCHES if patches is None else int(patches))
    return float(max_edge)


def _mesh(scene: Scene, max_edge: float, element_split: int) -> Mesh:
    return assemble_mesh(scene, (_mesh_surface(s, max_edge, element_split)
                                 for s in scene.surfaces))


def assemble_mesh(scene: Scene, parts) -> Mesh:
    """One Mesh from per-surface pieces, in the order of ``scene.surfaces``.

    ``parts`` yields, per surface, ``(vertices (V,3), patches (P,4), elements (E,4),
    element_parent (E,))`` with indices local to that surface (-1 pads triangles).
    """
    verts, pats, elems, epatch, psurf = [], [], [], [], []
    nv = npch = 0
    for si, (v, p, e, parent) in enumerate(parts):
        pats.append(np.where(p >= 0, p + nv, -1))
        elems.append(np.where(e >= 0, e + nv, -1))
        epatch.append(np.asarray(parent) + npch)
        psurf.append(np.full(len(p), si))
        verts.append(v)
        nv += len(v)
        npch += len(p)
    reflectance, emitted_radiance = scene.surface_optics()
    return Mesh(
        vertices=np.concatenate(verts),
        patches=np.concatenate(pats).astype(np.int64),
        patch_surface=np.concatenate(psurf).astype(np.int64),
        elements=np.concatenate(elems).astype(np.int64),
        element_patch=np.concatenate(epatch).astype(np.int64),
        surface_names=[s.name for s in scene.surfaces],
        surface_materials=[s.material for s in scene.surfaces],
        reflectance=reflectance,
        emitted_radiance=emitted_radiance,
    )


def _polygons_not_gridded(scene: Scene, masks: list[np.ndarray]) -> Surface | None:
    """Every polygon of the scene that is not a gridded quad, as one surface of
    unshared corners (as ``Surface.from_polygons`` builds it), in scene order;
    ``masks`` are the surfaces' :func:`surface_quad_mask`."""
    pts, counts = [], []
    for s, m in zip(scene.surfaces, masks):
        sel = np.flatnonzero(~m)
        if not len(sel):
            continue
        c = np.diff(s.face_offsets)[sel]
        start = s.face_offsets[sel]
        corner = np.repeat(start - np.r_[0, np.cumsum(c)[:-1]], c) + np.arange(c.sum())
        pts.append(s.vertices[s.face_vertices[corner]])
        counts.append(c)
    if not pts:
        return None
    counts = np.concatenate(counts)
    verts = np.concatenate(pts)
    return Surface("t", "t", verts, np.arange(len(verts)),
                   np.r_[0, np.cumsum(counts)].astype(np.int64))


@njit
def _nonzero_triangles(pts, tri):
    """(T,) bool: the triangles whose corners' cross product is not exactly zero."""
    out = np.empty(tri.shape[0], np.bool_)
    for t in range(tri.shape[0]):
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        ux, uy, uz = pts[b, 0] - pts[a, 0], pts[b, 1] - pts[a, 1], pts[b, 2] - pts[a, 2]
        vx, vy, vz = pts[c, 0] - pts[a, 0], pts[c, 1] - pts[a, 1], pts[c, 2] - pts[a, 2]
        out[t] = (uy * vz - uz * vy != 0) or (uz * vx - ux * vz != 0) or (ux * vy - uy * vx != 0)
    return out


@njit
def _longest_edge2(pts, tri):
    """The largest squared edge length of the triangles (T, 3) over ``pts``."""
    best = 0.0
    for t in range(tri.shape[0]):
        for k in range(3):
            a, b = tri[t, k], tri[t, (k + 1) % 3]
            d = ((pts[b, 0] - pts[a, 0]) ** 2 + (pts[b, 1] - pts[a, 1]) ** 2
                 + (pts[b, 2] - pts[a, 2]) ** 2)
            best = max(best, d)
    return best


@njit
def _polygon_edges(vertices, face_vertices, face_offsets):
    """Longest edge and perimeter of each polygon, (F,) each, in one pass (numpy's
    gathers and differences of every corner cost more in fresh memory than the sums)."""
    nf = face_offsets.shape[0] - 1
    longest = np.zeros(nf)
    perimeter = np.zeros(nf)
    for f in range(nf):
        lo, hi = face_offsets[f], face_offsets[f + 1]
        for k in range(lo, hi):
            a = face_vertices[k]
            b = face_vertices[k + 1] if k + 1 < hi else face_vertices[lo]
            d = math.sqrt((vertices[b, 0] - vertices[a, 0]) ** 2
                          + (vertices[b, 1] - vertices[a, 1]) ** 2
                          + (vertices[b, 2] - vertices[a, 2]) ** 2)
            longest[f] = max(longest[f], d)
            perimeter[f] += d
    return longest, perimeter


def max_edge_for_patches(scene: Scene, target: int) -> float:
    """The edge length whose uniform mesh has about ``target`` patches.

    Quad grids are counted exactly. Triangles (every polygon that is not a
    convex quad) are meshed at a first guess of the edge L and the count
    modelled from there: for triangles alone, the uniform n-split count where
    it suffices, else the count at L scaled as 1 / x^2 (bisection's count is a
    power-of-two staircase in x, so an exact count would not help a search);
    with other polygons, a / x^2 + b / x (area and boundary terms) fitted to
    the counts at L and 2 L, floored at the count without refinement. The
    count is a step function of x, falling as it grows: bisect log x and keep
    the best try.
    """
    length = math.sqrt(scene.total_area / target)
    diameter = float(np.linalg.norm(np.subtract(*scene.bounds)))
    masks = [surface_quad_mask(s) for s in scene.surfaces]       # gridded quads, once
    others = _polygons_not_gridded(scene, masks)
    n_others = others.n_faces if others is not None else 0
    if n_others:
        tri_longest, perimeters = _polygon_edges(others.vertices, others.face_vertices,
                                                 others.face_offsets)
    only_triangles = n_others and bool(np.all(np.diff(others.face_offsets) == 3))

    def mesh_count(x):
        return len(surface_cells(others, x)[1])

    if not n_others:
        def count_triangles(x):
            return 0.0
    elif only_triangles:
        density = []           # measured once, and only if a count needs it

        def count_triangles(x):
            n = max(1, math.ceil(tri_longest.min() / x - 1e-9))
            if tri_longest.max() / n <= x * (1 + 1e-9):
                return len(tri_longest) * n * n       # the uniform split alone suffices
            if not density:
                density.append(mesh_count(length) * length * length)
            return density[0] / (x * x)
    else:
        # sample where the mesh is about the target's size: a long boundary
        # (a star, a comb) needs perimeter / L triangles besides area / L^2
        perim = float(perimeters.sum())
        q = perim / 0.8
        length = (q + math.sqrt(q * q + 4 * target * scene.total_area / 0.433)) / (2 * target)
        n1, n2, floor = mesh_count(length), mesh_count(2 * length), mesh_count(4 * diameter)
        a = max(0.0, 2 * length * length * (n1 - 2 * n2))
        b = max(0.0, length * (n1 - a / (length * length)))

        def count_triangles(x):
            return max(floor, a / (x * x) + b / x)

    # every quad's two side lengths once: the search below counts grids in numpy
    q = [s.vertices[s.face_vertices[s.face_offsets[np.flatnonzero(m)][:, None] + np.arange(4)]]
         for s, m in zip(scene.surfaces, masks)]
    q = np.concatenate(q) if q else np.zeros((0, 4, 3))
    side = np.linalg.norm(np.roll(q, -1, axis=1) - q, axis=2)      # edges 01, 12, 23, 30
    lu, lv = np.maximum(side[:, 0], side[:, 2]), np.maximum(side[:, 3], side[:, 1])
    short, long_ = np.minimum(lu, lv), np.maximum(lu, lv)

    def count_quads(x):
        # grid_counts, vectorised
        n_short = np.maximum(1, np.ceil(short / x - 1e-9))
        h = short / n_short
        n_long = np.maximum(np.maximum(np.ceil(long_ / x - 1e-9), np.round(long_ / h)), 1)
        return float((n_short * n_long).sum())

    def count(x):
        return count_quads(x) + count_triangles(x)

    lo = hi = length
    while count(lo) < target and lo > 1e-12 * length:
        lo *= 0.5
    while count(hi) > target and hi < 4 * diameter:
        hi *= 2.0            # every polygon is at least one patch: the count has a floor
    best = min((abs(count(x) - target), x) for x in (lo, hi))
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        n = count(mid)
        best = min(best, (abs(n - target), mid))
        if hi / lo < 1 + 1e-9:
            break
        if n > target:
            lo = mid
        else:
            hi = mid
    return best[1]
