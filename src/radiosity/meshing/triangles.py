"""Compiled operations on triangle meshes: Delaunay edge flips and longest-edge bisection.

Both work on a triangle-neighbour table (``nbr[t, k]`` is the triangle across
edge k of triangle t, the edge from corner k to corner k + 1, or -1), so each
step touches a few triangles and the whole is linear in the output, where the
dictionary-of-edges version it replaces spent seconds per ten thousand splits.
"""

from __future__ import annotations

import numpy as np

from ..jit import njit

__all__ = ["delaunay_flips", "bisect_longest_edges", "neighbours"]


def neighbours(tris: np.ndarray) -> np.ndarray:
    """Triangle across each edge, (T, 3) int64; -1 on the boundary.

    Edge k of triangle t runs from corner k to corner k + 1. An edge used by
    more than two triangles (a non-manifold fin) pairs its first two; the rest
    see it as boundary.
    """
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    return _neighbours(tris)


@njit
def _neighbours(tris):
    n = len(tris)
    nbr = -np.ones((n, 3), np.int64)
    lo = np.empty(3 * n, np.int64)
    hi = np.empty(3 * n, np.int64)
    for t in range(n):
        for k in range(3):
            a, b = tris[t, k], tris[t, (k + 1) % 3]
            lo[3 * t + k] = min(a, b)
            hi[3 * t + k] = max(a, b)
    # vertex ids stay far below 2**31, so (lo, hi) packs into one sortable key
    order = np.argsort(lo * (hi.max() + 1) + hi, kind="mergesort")
    i = 0
    while i < 3 * n:
        j = i + 1
        while j < 3 * n and lo[order[j]] == lo[order[i]] and hi[order[j]] == hi[order[i]]:
            j += 1
        if j - i >= 2:
            e0, e1 = order[i], order[i + 1]
            nbr[e0 // 3, e0 % 3] = e1 // 3
            nbr[e1 // 3, e1 % 3] = e0 // 3
        i = j
    return nbr


def delaunay_flips(uv: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Flip interior edges of a polygon's triangulation until it is constrained-Delaunay.

    Ear clipping a comb or a star makes fans of slivers across the polygon;
    Lawson's flips turn any triangulation of the same polygon into the
    constrained Delaunay one (boundary edges stay, as they have no neighbour),
    which maximises the smallest angle, so that bisection later needs far fewer
    triangles. The flip count is capped (at 50 per triangle, far above what
    Lawson's algorithm needs on a simple polygon), so a self-intersecting
    polygon cannot loop.

    Parameters
    ----------
    uv : (n, 2) float64
        The polygon's corners in its plane.
    tris : (T, 3) int64
        Counter-clockwise triangles over ``uv``.

    Returns
    -------
    (T, 3) int64
        The same corners, counter-clockwise, re-triangulated.
    """
    tris = np.array(tris, dtype=np.int64).reshape(-1, 3)
    if len(tris) < 2:
        return tris
    uv = np.ascontiguousarray(uv, dtype=np.float64)
    _flip(uv[:, 0].copy(), uv[:, 1].copy(), tris, _neighbours(tris))
    return tris


@njit
def _orient(x, y, a, b, c):
    return (x[b] - x[a]) * (y[c] - y[a]) - (y[b] - y[a]) * (x[c] - x[a])


@njit
def _incircle(x, y, a, b, c, d):
    """> 0 when d lies inside the circle through the counter-clockwise a, b, c."""
    adx, ady = x[a] - x[d], y[a] - y[d]
    bdx, bdy = x[b] - x[d], y[b] - y[d]
    cdx, cdy = x[c] - x[d], y[c] - y[d]
    ad = adx * adx + ady * ady
    bd = bdx * bdx + bdy * bdy
    cd = cdx * cdx + cdy * cdy
    return (adx * (bdy * cd - bd * cdy) - ady * (bdx * cd - bd * cdx)
            + ad * (bdx * cdy - bdy * cdx))


@njit
def _slot(nbr, t, old):
    for j in range(3):
        if nbr[t, j] == old:
            return j
    return -1


@njit
def _flip(x, y, tris, nbr):
    n = len(tris)
    size = max(x.max() - x.min(), y.max() - y.min())
    tol = 1e-12 * size ** 4
    stack_t = np.empty(3 * n + 8 * n, np.int64)
    stack_k = np.empty(3 * n + 8 * n, np.int64)
    top = 0
    for t in range(n):
        for k in range(3):
            if nbr[t, k] > t:
                stack_t[top] = t
                stack_k[top] = k
                top += 1
    flips = 0
    max_flips = 50 * n
    while top > 0 and flips < max_flips:
        top -= 1
        t, k = stack_t[top], stack_k[top]
        w = nbr[t, k]
        if w < 0:
            continue
        a, b, c = tris[t, k], tris[t, (k + 1) % 3], tris[t, (k + 2) % 3]
        kw = -1
        for j in range(3):
            if tris[w, j] == b and tris[w, (j + 1) % 3] == a:
                kw = j
        if kw < 0:
            continue
        d = tris[w, (kw + 2) % 3]
        if _incircle(x, y, a, b, c, d) <= tol:
            continue
        if _orient(x, y, a, d, c) <= 0 or _orient(x, y, d, b, c) <= 0:
            continue            # not a convex quad (only on a degenerate polygon)
        n_bc, n_ca = nbr[t, (k + 1) % 3], nbr[t, (k + 2) % 3]
        n_ad, n_db = nbr[w, (kw + 1) % 3], nbr[w, (kw + 2) % 3]
        tris[t, 0], tris[t, 1], tris[t, 2] = a, d, c
        tris[w, 0], tris[w, 1], tris[w, 2] = d, b, c
        nbr[t, 0], nbr[t, 1], nbr[t, 2] = n_ad, w, n_ca
        nbr[w, 0], nbr[w, 1], nbr[w, 2] = n_db, n_bc, t
        if n_ad >= 0:
            nbr[n_ad, _slot(nbr, n_ad, w)] = t
        if n_bc >= 0:
            nbr[n_bc, _slot(nbr, n_bc, t)] = w
        flips += 1
        if top + 4 > len(stack_t):
            stack_t = np.concatenate((stack_t, np.empty(len(stack_t), np.int64)))
            stack_k = np.concatenate((stack_k, np.empty(len(stack_k), np.int64)))
        stack_t[top], stack_k[top] = t, 0
        stack_t[top + 1], stack_k[top + 1] = t, 2
        stack_t[top + 2], stack_k[top + 2] = w, 0
        stack_t[top + 3], stack_k[top + 3] = w, 1
        top += 4


def bisect_longest_edges(points: np.ndarray, tris: np.ndarray, max_edge: float,
                         max_triangles: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Rivara longest-edge (LEPP) bisection until every edge is <= ``max_edge``.

    A triangle is split at the midpoint of its longest edge together with its
    neighbour across that edge, once the neighbour's own longest edge is that
    same edge (walking the longest-edge propagation path to it), so the mesh
    stays conforming. Edges are ranked by squared length with the vertex pair
    as tie-break, a total order shared by both triangles of an edge, so every
    path is strictly increasing and ends.

    Parameters
    ----------
    points : (V, 3) float64
        Positions, scene units; shared corners already merged.
    tris : (T, 3) int64
    max_edge : float
        Longest edge allowed, scene units.
    max_triangles : int
        Give up (return None) past this many triangles.

    Returns
    -------
    points : (V', 3) float64
        ``points`` followed by the new midpoints.
    tris : (T', 3) int64
        None if ``max_triangles`` would be exceeded.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    tris = np.ascontiguousarray(tris, dtype=np.int64).reshape(-1, 3)
    if len(tris) == 0:
        return pts.copy(), tris.copy()
    limit2 = max_edge * max_edge * (1 + 1e-9)
    out_p, out_t, nv, nt = _bisect(pts, tris, _neighbours(tris), limit2, int(max_triangles))
    if nt < 0:
        return None
    return out_p[:nv].copy(), out_t[:nt].copy()


@njit
def _len2(p, a, b):
    dx, dy, dz = p[a, 0] - p[b, 0], p[a, 1] - p[b, 1], p[a, 2] - p[b, 2]
    return dx * dx + dy * dy + dz * dz


@njit
def _longest(p, tris, t):
    """Corner index k of triangle t's longest edge (k to k + 1), and its squared length."""
    best, bl, blo, bhi = 0, -1.0, 0, 0
    for k in range(3):
        a, b = tris[t, k], tris[t, (k + 1) % 3]
        ll = _len2(p, a, b)
        lo, hi = min(a, b), max(a, b)
        if ll > bl or (ll == bl and (lo > blo or (lo == blo and hi > bhi))):
            best, bl, blo, bhi = k, ll, lo, hi
    return best, bl


@njit
def _split(tris, nbr, t, k, m, new):
    """Halve triangle t across edge k at vertex m: (a, m, c) stays in t, (m, b, c) goes to ``new``.

    Edge 0 of both halves is the half of the split edge; the caller links those.
    """
    a, b, c = tris[t, k], tris[t, (k + 1) % 3], tris[t, (k + 2) % 3]
    n_bc, n_ca = nbr[t, (k + 1) % 3], nbr[t, (k + 2) % 3]
    tris[t, 0], tris[t, 1], tris[t, 2] = a, m, c
    tris[new, 0], tris[new, 1], tris[new, 2] = m, b, c
    nbr[t, 0], nbr[t, 1], nbr[t, 2] = -1, new, n_ca
    nbr[new, 0], nbr[new, 1], nbr[new, 2] = -1, n_bc, t
    if n_bc >= 0:
        nbr[n_bc, _slot(nbr, n_bc, t)] = new


@njit
def _bisect(pts, tris0, nbr0, limit2, max_tris):
    cap_t = max(16, 2 * len(tris0))
    cap_p = max(16, len(pts) + len(tris0))
    tris = np.empty((cap_t, 3), np.int64)
    nbr = np.empty((cap_t, 3), np.int64)
    p = np.empty((cap_p, 3), np.float64)
    nt, nv = len(tris0), len(pts)
    tris[:nt] = tris0
    nbr[:nt] = nbr0
    p[:nv] = pts
    i = 0
    while i < nt:
        k, ll = _longest(p, tris, i)
        if ll <= limit2:
            i += 1
            continue
        # walk the longest-edge path from i to its terminal edge, split there
        u, ku = i, k
        while True:
            w = nbr[u, ku]
            kw = -1
            if w >= 0:
                a, b = tris[u, ku], tris[u, (ku + 1) % 3]
                for j in range(3):
                    if tris[w, j] == b and tris[w, (j + 1) % 3] == a:
                        kw = j
                if kw < 0:            # opposite winding across the edge: treat as boundary
                    w = -1
            if w >= 0:
                kl, _ = _longest(p, tris, w)
                if kl != kw:
                    u, ku = w, kl
                    continue
            if nt + 2 > max_tris:
                return p, tris, -1, -1
            if nt + 2 > cap_t:
                cap_t *= 2
                t2 = np.empty((cap_t, 3), np.int64)
                n2 = np.empty((cap_t, 3), np.int64)
                t2[:nt] = tris[:nt]
                n2[:nt] = nbr[:nt]
                tris, nbr = t2, n2
            if nv + 1 > cap_p:
                cap_p *= 2
                p2 = np.empty((cap_p, 3), np.float64)
                p2[:nv] = p[:nv]
                p = p2
            a, b = tris[u, ku], tris[u, (ku + 1) % 3]
            m = nv
            for d in range(3):
                p[m, d] = 0.5 * (p[a, d] + p[b, d])
            nv += 1
            un = nt
            _split(tris, nbr, u, ku, m, un)
            nt += 1
            if w >= 0:
                wn = nt
                _split(tris, nbr, w, kw, m, wn)
                nt += 1
                # u = (a, m, c), un = (m, b, c); w = (b, m, d), wn = (m, a, d)
                nbr[u, 0], nbr[wn, 0] = wn, u
                nbr[un, 0], nbr[w, 0] = w, un
            break
    return p, tris, nv, nt
