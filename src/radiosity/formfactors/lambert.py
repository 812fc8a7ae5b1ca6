"""Lambert's contour integral: the exact form factor from a differential area to a polygon.

Lambert's contour form (Lambert 1760; Hottel & Sarofim 1967; Baum, Rushmeier &
Winget 1989 for its use in radiosity) gives the form factor from a differential
area at ``x`` with unit normal ``n`` to a planar polygon with corners ``p_k``::

    F = 1/(2 pi) * sum_k gamma_k * n . unit(R_{k+1} x R_k),   R_k = p_k - x

where ``gamma_k`` is the angle between ``R_k`` and ``R_{k+1}``. It is exact for a
polygon lying entirely in the closed half-space in front of the element's
tangent plane, so the polygon is clipped to that half-space first
(:func:`radiosity.geometry.clip_polygon`).

Orientation: polygons are counter-clockwise seen from their front (the scene's
convention). With the ``R_{k+1} x R_k`` order above, a polygon whose *front*
faces the point gives a positive form factor and one seen from *behind* gives
the same magnitude negated; callers that treat surfaces as one-sided keep the
positive values only.

The numba kernels :func:`contour_sum` and :func:`fast_atan2` are what the
reference method (:mod:`.exact`) integrates over its senders; the numpy-facing
functions serve the element gathering (:mod:`radiosity.refine.gather`), the
tests and the benchmarks.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..geometry import clip_polygon, plane_distances
from ..jit import njit

__all__ = [
    "point_to_polygon",
    "point_to_polygons",
    "clip_polygon_to_halfspace",
    "contour_sum",
    "fast_atan2",
]


# Cephes atan (S. L. Moshier): range reduction to |t| <= tan(pi/8) and a (4, 5)
# rational minimax fit, accurate to about 1 ulp. About twice as fast as glibc's
# atan2 in the contour loop, which is where the exact form factors spend their time.
_AP = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
       -1.228866684490136173410e2, -6.485021904942025371773e1)
_AQ = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
       4.853903996359136964868e2, 1.945506571482613964425e2)
_T3P8 = 2.41421356237309504880      # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17


@njit(inline="always")
def fast_atan2(y, x):
    """``atan2(y, x)`` for ``y >= 0``, to about 1 ulp (numba).

    Parameters
    ----------
    y : float
        >= 0.
    x : float

    Returns
    -------
    float
        The angle in radians, in [0, pi].
    """
    if y == 0.0:
        return 0.0 if x >= 0.0 else math.pi
    neg = x < 0.0
    ax = -x if neg else x
    if y > _T3P8 * ax:
        y0 = 0.5 * math.pi
        t = -ax / y
        mb = _MOREBITS
    elif y <= 0.66 * ax:
        y0 = 0.0
        t = y / ax
        mb = 0.0
    else:
        y0 = 0.25 * math.pi
        t = (y - ax) / (y + ax)
        mb = 0.5 * _MOREBITS
    z = t * t
    p = (((_AP[0] * z + _AP[1]) * z + _AP[2]) * z + _AP[3]) * z + _AP[4]
    q = ((((z + _AQ[0]) * z + _AQ[1]) * z + _AQ[2]) * z + _AQ[3]) * z + _AQ[4]
    r = y0 + (t + t * z * p / q + mb)
    return math.pi - r if neg else r


@njit(inline="always")
def contour_sum(px, py, pz, nx, ny, nz, poly, m):
    """Lambert's contour sum from the differential area (p, n) to ``poly[:m]`` (numba).

    No clipping: the result is the form factor only when the polygon lies in
    front of the tangent plane ``n . (y - p) >= 0`` (clip it first otherwise).

    Parameters
    ----------
    px, py, pz : float
        Position of the differential area.
    nx, ny, nz : float
        Its unit normal.
    poly : (>= m, >= 3) float64
        Polygon corners (first three columns), counter-clockwise seen from its front.
    m : int
        Number of corners.

    Returns
    -------
    float
        ``1/(2 pi) sum_k gamma_k n . unit(R_{k+1} x R_k)``, signed as in the
        module notes (dimensionless).
    """
    s = 0.0
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        r0x, r0y, r0z = poly[a, 0] - px, poly[a, 1] - py, poly[a, 2] - pz
        r1x, r1y, r1z = poly[b, 0] - px, poly[b, 1] - py, poly[b, 2] - pz
        # c = R_{k+1} x R_k
        cx = r1y * r0z - r1z * r0y
        cy = r1z * r0x - r1x * r0z
        cz = r1x * r0y - r1y * r0x
        cn = math.sqrt(cx * cx + cy * cy + cz * cz)
        if cn <= 0.0:
            # collinear with the point: the edge subtends no solid angle
            continue
        dot = r0x * r1x + r0y * r1y + r0z * r1z
        # atan2(|R0 x R1|, R0 . R1) is the angle between them, accurate at all angles
        s += fast_atan2(cn, dot) * (nx * cx + ny * cy + nz * cz) / cn
    return s * (0.5 / math.pi)


@njit(inline="always")
def point_polygon(px, py, pz, nx, ny, nz, poly, m, dist, buf):
    """Clipped Lambert form factor from (p, n) to poly[:m]; ``buf`` holds >= 2 m rows."""
    lo, hi = plane_distances(px, py, pz, nx, ny, nz, poly, m, dist)
    if hi <= 0.0:
        return 0.0              # nothing strictly in front of the tangent plane
    if lo >= 0.0:
        return contour_sum(px, py, pz, nx, ny, nz, poly, m)
    k = clip_polygon(poly, m, dist, buf)
    if k < 3:
        return 0.0
    return contour_sum(px, py, pz, nx, ny, nz, buf, k)


def clip_polygon_to_halfspace(polygon, point, normal):
    """Clip a planar polygon to the closed half-space ``normal . (y - point) >= 0``.

    Parameters
    ----------
    polygon : (n, 3) array_like
    point : (3,) array_like
    normal : (3,) array_like
        Need not be unit.

    Returns
    -------
    (k, 3) ndarray
        The clipped polygon, same orientation; ``k`` may be 0.
    """
    poly = np.ascontiguousarray(polygon, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(point, dtype=np.float64).reshape(3)
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    dist = np.empty(len(poly))
    out = np.empty((2 * len(poly), 3))
    plane_distances(p[0], p[1], p[2], n[0], n[1], n[2], poly, len(poly), dist)
    k = clip_polygon(poly, len(poly), dist, out)
    return out[:k].copy()


def point_to_polygon(point, normal, polygon) -> float:
    """Form factor from a differential area to a planar polygon (Lambert's contour formula).

    The polygon is first clipped to the half-space in front of the element's
    tangent plane (only that part is seen, and the contour formula holds only
    for it), then::

        F = 1/(2 pi) * sum_k gamma_k * n . unit(R_{k+1} x R_k)

    Parameters
    ----------
    point : (3,) array_like
        Position of the differential area.
    normal : (3,) array_like
        Its unit normal (the side it looks towards).
    polygon : (n, 3) array_like
        Planar polygon corners, counter-clockwise seen from the polygon's front.

    Returns
    -------
    float
        Positive when the polygon's front faces the point, negative (same
        magnitude) when the point sees its back, 0 when nothing of it lies in
        front of the tangent plane. No occlusion is considered. Undefined for a
        point on the polygon's boundary.
    """
    poly = np.ascontiguousarray(polygon, dtype=np.float64).reshape(-1, 3)
    p = np.asarray(point, dtype=np.float64).reshape(3)
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    dist = np.empty(len(poly))
    buf = np.empty((2 * len(poly), 3))
    return float(point_polygon(p[0], p[1], p[2], n[0], n[1], n[2], poly, len(poly), dist, buf))


@njit(parallel=True)
def _point_to_polygons(points, normals, vertices, cells):
    n_pts = points.shape[0]
    n_cells = cells.shape[0]
    width = cells.shape[1]
    out = np.zeros((n_pts, n_cells))
    for i in nb.prange(n_pts):
        poly = np.empty((width, 3))
        dist = np.empty(width)
        buf = np.empty((2 * width, 3))
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        for j in range(n_cells):
            m = 0
            for c in range(width):
                v = cells[j, c]
                if v < 0:
                    break
                poly[m, 0] = vertices[v, 0]
                poly[m, 1] = vertices[v, 1]
                poly[m, 2] = vertices[v, 2]
                m += 1
            if m >= 3:
                out[i, j] = point_polygon(px, py, pz, nx, ny, nz, poly, m, dist, buf)
    return out


def point_to_polygons(points, normals, vertices, cells) -> np.ndarray:
    """Lambert form factors from many differential areas to many polygons (numba, parallel).

    Parameters
    ----------
    points : (N, 3) array_like
        Positions of the differential areas.
    normals : (N, 3) array_like
        Their unit normals.
    vertices : (V, 3) array_like
        Polygon corner positions.
    cells : (M, K) array_like of int
        Corner indices into ``vertices``, counter-clockwise seen from the front;
        a row ends at its first negative entry (``-1`` pads triangles in a
        quad array, as in :class:`radiosity.meshing.Mesh`).

    Returns
    -------
    (N, M) float64
        ``F[i, j]``: signed clipped form factor from element ``i`` to polygon
        ``j``, as :func:`point_to_polygon`. No occlusion.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    nrm = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    if len(nrm) != len(pts):
        raise ValueError(f"{len(pts)} points but {len(nrm)} normals")
    verts = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
    cl = np.ascontiguousarray(cells, dtype=np.int64)
    if cl.ndim != 2:
        raise ValueError("cells must be a 2-D index array")
    return _point_to_polygons(pts, nrm, verts, cl)
