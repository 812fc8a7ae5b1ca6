"""Closed-form view factors and Lambert's contour integral.

The closed forms are taken from J. R. Howell's *A Catalog of Radiation Heat
Transfer Configuration Factors* (3rd ed., University of Texas at Austin; also in
Howell, Menguc & Siegel, *Thermal Radiation Heat Transfer*, 6th ed., 2016,
appendix C); the catalogue numbers (B-3, C-11, C-14, C-41) are quoted with each
function. ``docs/closed_forms.md`` restates every formula with its derivation
notes and the checks that back it.

All functions take lengths in any consistent unit (the view factor is
dimensionless) and broadcast over numpy arrays where that is natural.

Lambert's contour form (Lambert 1760; Hottel & Sarofim 1967; Baum, Rushmeier &
Winget 1989 for its use in radiosity) gives the form factor from a differential
area at ``x`` with unit normal ``n`` to a planar polygon with corners ``p_k``::

    F = 1/(2 pi) * sum_k gamma_k * n . unit(R_{k+1} x R_k),   R_k = p_k - x

where ``gamma_k`` is the angle between ``R_k`` and ``R_{k+1}``. It is exact for a
polygon lying entirely in the closed half-space in front of the element's
tangent plane, so the polygon is clipped to that half-space first.

Orientation: polygons are counter-clockwise seen from their front (the scene's
convention). With the ``R_{k+1} x R_k`` order above, a polygon whose *front*
faces the point gives a positive form factor and one seen from *behind* gives
the same magnitude negated; callers that treat surfaces as one-sided keep the
positive values only.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "parallel_rectangles",
    "perpendicular_rectangles",
    "differential_to_rectangle_corner",
    "coaxial_disks",
    "point_to_polygon",
    "point_to_polygons",
    "clip_polygon_to_halfspace",
]


def parallel_rectangles(a, b, c):
    """View factor between identical, parallel, directly opposed rectangles (Howell C-11).

    With ``X = a / c`` and ``Y = b / c``::

        F = 2 / (pi X Y) * { ln sqrt[ (1 + X^2)(1 + Y^2) / (1 + X^2 + Y^2) ]
                             + X sqrt(1 + Y^2) atan( X / sqrt(1 + Y^2) )
                             + Y sqrt(1 + X^2) atan( Y / sqrt(1 + X^2) )
                             - X atan X - Y atan Y }

    Parameters
    ----------
    a, b : array_like
        Side lengths of each rectangle (length units), > 0.
    c : array_like
        Distance between the two planes (same units), > 0.

    Returns
    -------
    F : ndarray or float
        F_12 = F_21 (the areas are equal), in [0, 1]. Broadcast shape of the inputs.
        Unit squares at unit distance (opposite faces of a cube): 0.19982.
    """
    a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, c)))
    x = a / c
    y = b / c
    x2, y2 = x * x, y * y
    sx, sy = np.sqrt(1 + x2), np.sqrt(1 + y2)
    f = (0.5 * np.log((1 + x2) * (1 + y2) / (1 + x2 + y2))
         + x * sy * np.arctan(x / sy) + y * sx * np.arctan(y / sx)
         - x * np.arctan(x) - y * np.arctan(y))
    out = 2.0 / (np.pi * x * y) * f
    return out[()] if out.ndim == 0 else out


def perpendicular_rectangles(l, w, h):
    """View factor between two rectangles at 90 degrees sharing a full edge (Howell C-14).

    Rectangle 1 (the sender) is ``l x w`` and rectangle 2 is ``l x h``; they meet
    along their common edge of length ``l``, rectangle 1 extends a distance ``w``
    from that edge and rectangle 2 a distance ``h``. With ``H = h / l`` and
    ``W = w / l``::

        F_12 = 1 / (pi W) * { W atan(1/W) + H atan(1/H) - sqrt(H^2 + W^2) atan(1 / sqrt(H^2 + W^2))
               + 1/4 ln[ (1 + W^2)(1 + H^2) / (1 + W^2 + H^2)
                         * ( W^2 (1 + W^2 + H^2) / ((1 + W^2)(W^2 + H^2)) )^(W^2)
                         * ( H^2 (1 + H^2 + W^2) / ((1 + H^2)(H^2 + W^2)) )^(H^2) ] }

    The braces are symmetric in ``H`` and ``W``, so reciprocity
    ``w l F_12 = h l F_21`` holds by construction.

    Parameters
    ----------
    l : array_like
        Length of the common edge (length units), > 0.
    w : array_like
        Extent of the sending rectangle 1 away from the common edge, > 0.
    h : array_like
        Extent of the receiving rectangle 2 away from the common edge, > 0.

    Returns
    -------
    F_12 : ndarray or float
        From rectangle 1 (area ``l w``) to rectangle 2 (area ``l h``).
        Adjacent faces of a cube (l = w = h): 0.20004.
    """
    l, w, h = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (l, w, h)))
    H = h / l
    W = w / l
    H2, W2 = H * H, W * W
    s = np.sqrt(H2 + W2)
    # the logarithm of the product, summed term by term to keep large powers finite
    log_term = (np.log((1 + W2) * (1 + H2) / (1 + W2 + H2))
                + W2 * np.log(W2 * (1 + W2 + H2) / ((1 + W2) * (W2 + H2)))
                + H2 * np.log(H2 * (1 + H2 + W2) / ((1 + H2) * (H2 + W2))))
    f = W * np.arctan(1 / W) + H * np.arctan(1 / H) - s * np.arctan(1 / s) + 0.25 * log_term
    out = f / (np.pi * W)
    return out[()] if out.ndim == 0 else out


def differential_to_rectangle_corner(a, b, c):
    """From a differential area to a parallel rectangle, the element above one corner (Howell B-3).

    The element's plane is parallel to the rectangle's, at distance ``c``, and its
    normal passes through one corner of the ``a x b`` rectangle. With
    ``A = a / c`` and ``B = b / c``::

        F = 1 / (2 pi) * { A / sqrt(1 + A^2) atan( B / sqrt(1 + A^2) )
                         + B / sqrt(1 + B^2) atan( A / sqrt(1 + B^2) ) }

    By superposition of four such corner rectangles this gives the factor from
    any point above a parallel rectangle.

    Parameters
    ----------
    a, b : array_like
        Rectangle side lengths (length units), > 0.
    c : array_like
        Distance from the element to the rectangle's plane, > 0.

    Returns
    -------
    F : ndarray or float
        In [0, 1/4]; tends to 1/4 as ``a, b >> c``.
    """
    a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (a, b, c)))
    A = a / c
    B = b / c
    sa, sb = np.sqrt(1 + A * A), np.sqrt(1 + B * B)
    out = (A / sa * np.arctan(B / sa) + B / sb * np.arctan(A / sb)) / (2 * np.pi)
    return out[()] if out.ndim == 0 else out


def coaxial_disks(r1, r2, h):
    """View factor between parallel coaxial disks (Howell C-41).

    With ``R1 = r1 / h``, ``R2 = r2 / h`` and ``X = 1 + (1 + R2^2) / R1^2``::

        F_12 = 1/2 * { X - sqrt( X^2 - 4 (R2 / R1)^2 ) }

    Parameters
    ----------
    r1 : array_like
        Radius of the sending disk 1 (length units), > 0.
    r2 : array_like
        Radius of the receiving disk 2, > 0.
    h : array_like
        Distance between the disks' planes, > 0.

    Returns
    -------
    F_12 : ndarray or float
        From disk 1 to disk 2.
    """
    r1, r2, h = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (r1, r2, h)))
    R1 = r1 / h
    R2 = r2 / h
    X = 1 + (1 + R2 * R2) / (R1 * R1)
    q = 4 * (R2 / R1) ** 2
    # X - sqrt(X^2 - q) cancels badly when q << X^2 (small receivers): use the
    # conjugate form q / (X + sqrt(X^2 - q)), algebraically identical
    out = 0.5 * q / (X + np.sqrt(np.maximum(X * X - q, 0.0)))
    return out[()] if out.ndim == 0 else out


# --------------------------------------------------------------------------
# Lambert's contour integral (numba kernels shared with formfactors.exact)
# --------------------------------------------------------------------------

@nb.njit(cache=True, fastmath=False)
def _clip(px, py, pz, nx, ny, nz, poly, m, out):
    """Sutherland-Hodgman clip of poly[:m] to {y : n . (y - p) >= 0}; returns the new count.

    ``out`` must hold ``2 m`` rows: each edge emits at most two vertices (a convex
    polygon gains at most one, but a non-convex one may cross the plane often).
    """
    k = 0
    for a in range(m):
        b = a + 1 if a + 1 < m else 0
        ax, ay, az = poly[a, 0], poly[a, 1], poly[a, 2]
        bx, by, bz = poly[b, 0], poly[b, 1], poly[b, 2]
        da = nx * (ax - px) + ny * (ay - py) + nz * (az - pz)
        db = nx * (bx - px) + ny * (by - py) + nz * (bz - pz)
        if da >= 0.0:
            out[k, 0] = ax
            out[k, 1] = ay
            out[k, 2] = az
            k += 1
        if (da >= 0.0) != (db >= 0.0):
            # an edge strictly crossing the plane: keep its crossing point
            t = da / (da - db)
            out[k, 0] = ax + t * (bx - ax)
            out[k, 1] = ay + t * (by - ay)
            out[k, 2] = az + t * (bz - az)
            k += 1
    return k


# Cephes atan (S. L. Moshier): range reduction to |t| <= tan(pi/8) and a (4, 5)
# rational minimax fit, accurate to about 1 ulp. About twice as fast as glibc's
# atan2 in the contour loop, which is where the exact form factors spend their time.
_AP = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
       -1.228866684490136173410e2, -6.485021904942025371773e1)
_AQ = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
       4.853903996359136964868e2, 1.945506571482613964425e2)
_T3P8 = 2.41421356237309504880      # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17


@nb.njit(cache=True, inline="always")
def _angle(y, x):
    """atan2(y, x) for y >= 0, in [0, pi]."""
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


@nb.njit(cache=True, inline="always")
def _contour(px, py, pz, nx, ny, nz, poly, m):
    """Lambert's contour sum for poly[:m] (already clipped), signed as in the module doc."""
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
        s += _angle(cn, dot) * (nx * cx + ny * cy + nz * cz) / cn
    return s * (0.5 / math.pi)


@nb.njit(cache=True, inline="always")
def _point_polygon(px, py, pz, nx, ny, nz, poly, m, buf):
    """Clipped Lambert form factor from (p, n) to poly[:m]; ``buf`` holds >= 2 m rows."""
    lo = np.inf
    hi = -np.inf
    for a in range(m):
        h = nx * (poly[a, 0] - px) + ny * (poly[a, 1] - py) + nz * (poly[a, 2] - pz)
        lo = min(lo, h)
        hi = max(hi, h)
    if hi <= 0.0:
        return 0.0              # nothing strictly in front of the tangent plane
    if lo >= 0.0:
        return _contour(px, py, pz, nx, ny, nz, poly, m)
    k = _clip(px, py, pz, nx, ny, nz, poly, m, buf)
    if k < 3:
        return 0.0
    return _contour(px, py, pz, nx, ny, nz, buf, k)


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
    out = np.empty((2 * len(poly), 3))
    k = _clip(p[0], p[1], p[2], n[0], n[1], n[2], poly, len(poly), out)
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
    buf = np.empty((2 * len(poly), 3))
    return float(_point_polygon(p[0], p[1], p[2], n[0], n[1], n[2], poly, len(poly), buf))


@nb.njit(parallel=True, cache=True)
def _point_to_polygons(points, normals, vertices, cells):
    n_pts = points.shape[0]
    n_cells = cells.shape[0]
    width = cells.shape[1]
    out = np.zeros((n_pts, n_cells))
    for i in nb.prange(n_pts):
        poly = np.empty((width, 3))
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
                out[i, j] = _point_polygon(px, py, pz, nx, ny, nz, poly, m, buf)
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
