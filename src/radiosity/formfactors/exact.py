"""Reference form factors: Lambert's contour integral, sender quadrature, ray-cast visibility.

For a sending patch i and a receiving patch j::

    F_ij = V_ij * 1/A_i * integral over x in (i in front of j) of F_{dx -> (j in front of i)} dA_x

- ``F_{dx -> j}`` is the form factor from the differential area at ``x`` to the
  polygon j by Lambert's contour formula (:mod:`.lambert`), exact. A planar
  sender has one tangent plane, so j is clipped to the half-space in front of
  i once per pair; i is clipped to the half-space in front of j (points behind
  j see its back, which receives nothing). With both clippings the double
  integral is symmetric in i and j, so reciprocity holds to quadrature error,
  and for an unoccluded pair the only error is the quadrature over the sender.
- The sender integral uses a ``q x q`` Gauss-Legendre product rule through the
  bilinear map of the cell (a triangle is the quad ``abcc``, i.e. the Duffy
  collapse, whose Jacobian the rule integrates exactly; a clipped sender is
  fanned into such triangles). The sender starts as a grid of sub-cells of edge
  at most ``near * max(gap_ij, thickness_j)``, where ``gap_ij`` is the distance
  between the patches' bounding spheres and ``thickness_j = A_j / longest edge
  of j``, within a 2:1 aspect ratio and at most ``max_split`` per direction.
- Near pairs (bounding spheres closer than the larger radius) are then refined
  adaptively to a relative error ``rtol``: touching patches whose edges do not
  match have an integrand that is continuous but not smooth where the
  receiver's edge ends, and a fixed grid converges slowly there.
- ``V_ij`` is the visibility, estimated by rays between sample points of i and
  of j: ``visibility_samples`` point pairs from a 4-D low-discrepancy R-sequence
  (Roberts 2018) under a per-pair random shift, each weighted by the
  point-to-point kernel ``cos_i cos_j / r^2`` (times the map Jacobians). ``V`` is
  the kernel-weighted fraction of unoccluded rays: a ratio estimator of
  ``integral(K vis) / integral(K)`` that is exact for a fully visible or fully
  hidden pair and converges for partial occlusion. It is computed once per
  unordered pair and shared by ``F_ij`` and ``F_ji``, so reciprocity
  ``A_i F_ij = A_j F_ji`` is not disturbed by visibility noise. A pair whose
  samples all have zero kernel (they never face each other) keeps ``V = 1``.
  Ray ends are lifted ``RayScene.eps`` (``1e-5`` of the scene extent) off their
  patches, so an occluder closer than that to a patch is not seen by its rays;
  the Cornell box light, 0.5 mm under the ceiling, is 50 eps away.

Which pairs are evaluated, and which need rays:

- Only pairs where some corner of j lies strictly in front of i's plane *and*
  some corner of i strictly in front of j's plane (surfaces are one-sided).
- A patch k can block a segment from x to y only if x or y lies strictly behind
  k's plane (a segment with both ends on the front side of a plane cannot cross
  it). So a pair (i, j) needs rays only if some third patch has a corner of i
  or of j strictly behind its plane. In a convex enclosure (an empty box) or for
  two facing plates no pair needs rays and the result is exact to quadrature.

Glass (``transmission``): a ray that crosses thin panes counts as the
luminance-weighted product of their transmission instead of 0
(:meth:`radiosity.rays.RayScene.luminous_transmittance`), so ``V_ij`` becomes
the kernel-weighted mean transmittance between i and j, and light passes
windows; a pane itself is a patch like any other (docs/glass.md).

"Strictly" uses a tolerance of ``1e-6`` of the scene's bounding-box diagonal,
the mesher's planarity tolerance, so nearly coplanar neighbours count as
coplanar.

Rows are senders, columns receivers: ``F[i, j]`` is the fraction of the energy
leaving patch i that reaches patch j. Memory is O(number of facing pairs): the
pair list is built whole (about 20 bytes per pair), rays in chunks of 2^20.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import scipy.sparse as sp

from ..geometry import cell_geometry, clip_polygon, plane_distances
from ..jit import njit
from ..rays import RayScene
from .lambert import contour_sum

__all__ = ["exact_form_factors", "ExactRows", "unoccluded_form_factor"]

_PLANE_TOL = 1e-6
# 4-D R-sequence (Roberts 2018): alpha_d = phi^-d, phi the real root of x^5 = x + 1
_PHI4 = 1.1673039782614187
_ALPHA = np.array([_PHI4 ** -(d + 1) for d in range(4)])
_RAY_CHUNK = 1 << 20


# --------------------------------------------------------------------------
# geometry
# --------------------------------------------------------------------------

def _patch_geometry(vertices, cells):
    """Per-patch arrays the kernels need (all float64 / int64, contiguous)."""
    cells = np.asarray(cells, dtype=np.int64)
    tri = cells[:, 3] < 0
    c4 = np.where(tri[:, None], cells[:, [0, 1, 2, 2]], cells)
    corners = np.ascontiguousarray(vertices[c4])                       # (P, 4, 3)
    nvert = np.where(tri, 3, 4).astype(np.int64)
    area, normal, centroid = cell_geometry(vertices, cells)
    radius = np.linalg.norm(corners - centroid[:, None, :], axis=2).max(axis=1)
    edges = np.linalg.norm(np.roll(corners, -1, axis=1) - corners, axis=2)   # (P, 4)
    thick = area / np.maximum(edges.max(axis=1), 1e-300)
    len_u = np.maximum(edges[:, 0], edges[:, 2])
    len_v = np.maximum(edges[:, 3], edges[:, 1])
    return dict(corners=corners, nvert=nvert, area=np.ascontiguousarray(area),
                normal=np.ascontiguousarray(normal), centroid=np.ascontiguousarray(centroid),
                radius=radius, thick=thick, len_u=len_u, len_v=len_v)


# --------------------------------------------------------------------------
# pair structure
# --------------------------------------------------------------------------

@njit(inline="always")
def _heights(corners, nv, j, normal, offset, i):
    """(min, max) signed height of patch j's corners over patch i's plane."""
    lo = np.inf
    hi = -np.inf
    for k in range(nv[j]):
        h = (normal[i, 0] * corners[j, k, 0] + normal[i, 1] * corners[j, k, 1]
             + normal[i, 2] * corners[j, k, 2]) - offset[i]
        lo = min(lo, h)
        hi = max(hi, h)
    return lo, hi


@njit(parallel=True)
def _pair_counts(corners, nv, normal, offset, tol):
    n = corners.shape[0]
    row_count = np.zeros(n, np.int64)
    behind_count = np.zeros(n, np.int64)
    for i in nb.prange(n):
        rc = 0
        bc = 0
        for j in range(n):
            if j == i:
                continue
            lo_ij, hi_ij = _heights(corners, nv, i, normal, offset, j)   # i over j's plane
            if lo_ij < -tol:
                bc += 1
            if hi_ij > tol:
                _, hi_ji = _heights(corners, nv, j, normal, offset, i)
                if hi_ji > tol:
                    rc += 1
        row_count[i] = rc
        behind_count[i] = bc
    return row_count, behind_count


@njit(parallel=True)
def _pair_fill(corners, nv, normal, offset, tol, indptr, behind_count, indices, need):
    n = corners.shape[0]
    for i in nb.prange(n):
        e = indptr[i]
        for j in range(n):
            if j == i:
                continue
            lo_ij, hi_ij = _heights(corners, nv, i, normal, offset, j)
            if hi_ij <= tol:
                continue
            lo_ji, hi_ji = _heights(corners, nv, j, normal, offset, i)
            if hi_ji <= tol:
                continue
            indices[e] = j
            # third patches with i or j behind them (i behind j and j behind i
            # do not count: a patch cannot block a segment that ends on it)
            oi = behind_count[i] - (1 if lo_ij < -tol else 0)
            oj = behind_count[j] - (1 if lo_ji < -tol else 0)
            need[e] = (oi > 0) or (oj > 0)
            e += 1


# --------------------------------------------------------------------------
# unoccluded factors: Gauss rule over the sender, Lambert over the receiver
# --------------------------------------------------------------------------

@njit(inline="always")
def _bilinear(c, s, u, v):
    """Point and Jacobian |dx/du x dx/dv| of the bilinear map of quad c[s] at (u, v)."""
    w0 = (1 - u) * (1 - v)
    w1 = u * (1 - v)
    w2 = u * v
    w3 = (1 - u) * v
    x = w0 * c[s, 0, 0] + w1 * c[s, 1, 0] + w2 * c[s, 2, 0] + w3 * c[s, 3, 0]
    y = w0 * c[s, 0, 1] + w1 * c[s, 1, 1] + w2 * c[s, 2, 1] + w3 * c[s, 3, 1]
    z = w0 * c[s, 0, 2] + w1 * c[s, 1, 2] + w2 * c[s, 2, 2] + w3 * c[s, 3, 2]
    dux = (1 - v) * (c[s, 1, 0] - c[s, 0, 0]) + v * (c[s, 2, 0] - c[s, 3, 0])
    duy = (1 - v) * (c[s, 1, 1] - c[s, 0, 1]) + v * (c[s, 2, 1] - c[s, 3, 1])
    duz = (1 - v) * (c[s, 1, 2] - c[s, 0, 2]) + v * (c[s, 2, 2] - c[s, 3, 2])
    dvx = (1 - u) * (c[s, 3, 0] - c[s, 0, 0]) + u * (c[s, 2, 0] - c[s, 1, 0])
    dvy = (1 - u) * (c[s, 3, 1] - c[s, 0, 1]) + u * (c[s, 2, 1] - c[s, 1, 1])
    dvz = (1 - u) * (c[s, 3, 2] - c[s, 0, 2]) + u * (c[s, 2, 2] - c[s, 1, 2])
    jx = duy * dvz - duz * dvy
    jy = duz * dvx - dux * dvz
    jz = dux * dvy - duy * dvx
    return x, y, z, math.sqrt(jx * jx + jy * jy + jz * jz)


@njit(inline="always")
def _pair_scales(i, j, centroid, radius, thick, len_u, len_v, near, max_split):
    """Initial sender grid (nu, nv) and whether the pair is near (refined adaptively)."""
    dx = centroid[i, 0] - centroid[j, 0]
    dy = centroid[i, 1] - centroid[j, 1]
    dz = centroid[i, 2] - centroid[j, 2]
    gap = math.sqrt(dx * dx + dy * dy + dz * dz) - radius[i] - radius[j]
    size = max(near * max(gap, thick[j]), 1e-300)
    nu = max(1, min(max_split, int(math.ceil(len_u[i] / size - 1e-9))))
    nv = max(1, min(max_split, int(math.ceil(len_v[i] / size - 1e-9))))
    # keep sub-cells within 2:1 so the rule resolves both directions alike
    su = len_u[i] / nu
    sv = len_v[i] / nv
    if su > 2.0 * sv:
        nu = max(1, min(max_split, int(math.ceil(len_u[i] / (2.0 * sv) - 1e-9))))
    elif sv > 2.0 * su:
        nv = max(1, min(max_split, int(math.ceil(len_v[i] / (2.0 * su) - 1e-9))))
    return nu, nv, gap < max(radius[i], radius[j])


@njit
def _rect_rule(cq, s, u0, v0, du, dv, gx, gw, nx, ny, nz, rec, m):
    """q x q Gauss rule for the integral of F_{x -> rec} dA over a parameter rectangle.

    The rectangle is [u0, u0 + du] x [v0, v0 + dv] of the bilinear map of quad cq[s].
    """
    q = gx.shape[0]
    acc = 0.0
    for s1 in range(q):
        u = u0 + du * gx[s1]
        for t1 in range(q):
            v = v0 + dv * gx[t1]
            x, y, z, jac = _bilinear(cq, s, u, v)
            acc += gw[s1] * gw[t1] * jac * contour_sum(x, y, z, nx, ny, nz, rec, m)
    return acc * du * dv


@njit
def _integrate(cq, s, nu, nv, gx, gw, nx, ny, nz, rec, m, adaptive, rtol, atol, max_refine):
    """Integral of F_{x -> rec} over the quad cq[s]: an nu x nv grid of q x q rules.

    With ``adaptive``, the grid is refined globally: every cell carries the sum
    of its four children's rules as its value and the difference from its own
    rule as its error; the cell with the largest error is split until the total
    error is below ``rtol * |total| + atol`` or ``max_refine`` splits are made.
    The integrand of touching cells is continuous but not smooth where the
    receiver's edge ends along the sender, and this refines just there.
    """
    du = 1.0 / nu
    dv = 1.0 / nv
    if not adaptive:
        acc = 0.0
        for a in range(nu):
            for b in range(nv):
                acc += _rect_rule(cq, s, a * du, b * dv, du, dv, gx, gw, nx, ny, nz, rec, m)
        return acc
    cap = nu * nv + 3 * max_refine
    cu = np.empty(cap)
    cv = np.empty(cap)
    cdu = np.empty(cap)
    cdv = np.empty(cap)
    val = np.empty(cap)
    err = np.empty(cap)
    kid = np.empty((cap, 4))
    n = 0
    for a in range(nu):
        for b in range(nv):
            cu[n] = a * du
            cv[n] = b * dv
            cdu[n] = du
            cdv[n] = dv
            n += 1
    for c in range(n):
        whole = _rect_rule(cq, s, cu[c], cv[c], cdu[c], cdv[c], gx, gw, nx, ny, nz, rec, m)
        tot = 0.0
        for k in range(4):
            hu = 0.5 * cdu[c]
            hv = 0.5 * cdv[c]
            kid[c, k] = _rect_rule(cq, s, cu[c] + (k & 1) * hu, cv[c] + (k >> 1) * hv, hu, hv,
                                   gx, gw, nx, ny, nz, rec, m)
            tot += kid[c, k]
        val[c] = tot
        err[c] = abs(tot - whole)
    for _ in range(max_refine):
        total = 0.0
        etotal = 0.0
        worst = 0
        for c in range(n):
            total += val[c]
            etotal += err[c]
            if err[c] > err[worst]:
                worst = c
        if etotal <= rtol * abs(total) + atol:
            break
        # split the worst cell; its children's rules are already known
        pu, pv, hu, hv = cu[worst], cv[worst], 0.5 * cdu[worst], 0.5 * cdv[worst]
        wk0, wk1, wk2, wk3 = kid[worst, 0], kid[worst, 1], kid[worst, 2], kid[worst, 3]
        for k in range(4):
            slot = worst if k == 0 else n + k - 1
            whole = wk0 if k == 0 else (wk1 if k == 1 else (wk2 if k == 2 else wk3))
            cu[slot] = pu + (k & 1) * hu
            cv[slot] = pv + (k >> 1) * hv
            cdu[slot] = hu
            cdv[slot] = hv
            tot = 0.0
            for g in range(4):
                qu = 0.5 * hu
                qv = 0.5 * hv
                kid[slot, g] = _rect_rule(cq, s, cu[slot] + (g & 1) * qu, cv[slot] + (g >> 1) * qv,
                                          qu, qv, gx, gw, nx, ny, nz, rec, m)
                tot += kid[slot, g]
            val[slot] = tot
            err[slot] = abs(tot - whole)
        n += 3
    total = 0.0
    for c in range(n):
        total += val[c]
    return total


@njit
def _pair_factor(i, j, corners, nvert, normal, area, nu, nv, adaptive, gx, gw, tol, rtol,
                 max_refine, work, dist):
    """Unoccluded F_ij by quadrature over sender i of the Lambert factor to j.

    Both cells are clipped first: the receiver to the half-space in front of
    the sender (the contour formula needs it) and the sender to the half-space
    in front of the receiver (points behind j see its back, which receives
    nothing). Corners within ``tol`` of a plane count as on it, so cells
    sharing an edge are not clipped by rounding. ``work`` is a (5, 8, 3) and
    ``dist`` an (8,) scratch array.
    """
    poly = work[0]
    rec_buf = work[1]
    snd = work[2]
    snd_buf = work[3]
    tri = work[4:5]                      # (1, 8, 3); rows 0-3 used as a quad
    m = nvert[j]
    for k in range(m):
        for c in range(3):
            poly[k, c] = corners[j, k, c]
    nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
    # Every point of the planar sender has the same tangent plane, so the
    # receiver is clipped once per pair, not once per quadrature point.
    ox, oy, oz = corners[i, 0, 0], corners[i, 0, 1], corners[i, 0, 2]
    lo, hi = plane_distances(ox, oy, oz, nx, ny, nz, poly, m, dist)
    if hi <= tol:
        return 0.0
    rec = poly
    if lo < -tol:
        m = clip_polygon(poly, m, dist, rec_buf)
        if m < 3:
            return 0.0
        rec = rec_buf
    atol = 1e-10 * area[i]
    # the sender against the receiver's plane
    mx, my, mz = normal[j, 0], normal[j, 1], normal[j, 2]
    px, py, pz = corners[j, 0, 0], corners[j, 0, 1], corners[j, 0, 2]
    ms = nvert[i]
    for k in range(ms):
        for c in range(3):
            snd[k, c] = corners[i, k, c]
    lo, _ = plane_distances(px, py, pz, mx, my, mz, snd, ms, dist)
    if lo >= -tol:
        acc = _integrate(corners, i, nu, nv, gx, gw, nx, ny, nz, rec, m, adaptive, rtol, atol,
                         max_refine)
    else:
        k = clip_polygon(snd, ms, dist, snd_buf)
        # The fan's apex decides the quadrature's triangles: put it at the
        # sender's corner 0 when that is kept (else the crossing after it), not
        # at the crossing the clipper lists first, so the rule sees the same
        # triangles however the clipped polygon's listing starts.
        o = 1 if (dist[ms - 1] >= 0.0) != (dist[0] >= 0.0) else 0
        acc = 0.0
        # fan of the clipped (convex) sender, each triangle a collapsed quad
        for t in range(1, k - 1):
            b = (o + t) % k
            e = (o + t + 1) % k
            for c in range(3):
                tri[0, 0, c] = snd_buf[o, c]
                tri[0, 1, c] = snd_buf[b, c]
                tri[0, 2, c] = snd_buf[e, c]
                tri[0, 3, c] = snd_buf[e, c]
            acc += _integrate(tri, 0, nu, nv, gx, gw, nx, ny, nz, rec, m, adaptive, rtol, atol,
                              max_refine)
    return acc / area[i]


@njit(parallel=True)
def _unoccluded(rows, indptr, indices, corners, nvert, normal, area, centroid, radius, thick,
                len_u, len_v, near, max_split, gx, gw, tol, rtol, max_refine, data, base):
    """``data[e - base]`` = the unoccluded factor of every entry e of ``rows``."""
    for r in nb.prange(rows.shape[0]):
        i = rows[r]
        work = np.empty((5, 8, 3))
        dist = np.empty(8)
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            nu, nv, close = _pair_scales(i, j, centroid, radius, thick, len_u, len_v, near,
                                         max_split)
            f = _pair_factor(i, j, corners, nvert, normal, area, nu, nv, close and rtol > 0.0,
                             gx, gw, tol, rtol, max_refine, work, dist)
            # a front-facing receiver gives f >= 0; clamp rounding below zero
            data[e - base] = f if f > 0.0 else 0.0


def unoccluded_form_factor(corners_i, corners_j, *, quadrature: int = 4, split=(1, 1),
                           rtol: float = 0.0, max_refine: int = 64) -> float:
    """Unoccluded F_ij between two planar cells, by the quadrature of :func:`exact_form_factors`.

    Parameters
    ----------
    corners_i, corners_j : (3, 3) or (4, 3) array_like
        Sender and receiver corners, counter-clockwise seen from the front.
    quadrature : int
        Gauss-Legendre points per direction on each sender sub-cell.
    split : (int, int)
        Initial sub-cells of the sender along its first and second edge directions.
    rtol : float
        Relative tolerance of adaptive refinement; 0 keeps the fixed grid.
    max_refine : int
        Most adaptive cell splits.

    Returns
    -------
    float
        ``1/A_i`` times the integral over the part of i in front of j of the
        clipped Lambert factor to j; 0 when the cells do not face each other.
    """
    ci = np.asarray(corners_i, dtype=np.float64).reshape(-1, 3)
    cj = np.asarray(corners_j, dtype=np.float64).reshape(-1, 3)
    verts = np.concatenate([ci, cj])
    cells = np.array([[0, 1, 2, 3 if len(ci) == 4 else -1],
                      [len(ci), len(ci) + 1, len(ci) + 2, len(ci) + 3 if len(cj) == 4 else -1]])
    g = _patch_geometry(verts, cells)
    tol = _PLANE_TOL * float(np.linalg.norm(np.ptp(verts, axis=0)))
    gx, gw = _gauss(quadrature)
    return float(_pair_factor(0, 1, g["corners"], g["nvert"], g["normal"], g["area"],
                              int(split[0]), int(split[1]), rtol > 0, gx, gw, tol, float(rtol),
                              int(max_refine), np.empty((5, 8, 3)), np.empty(8)))


def _gauss(q: int):
    x, w = np.polynomial.legendre.leggauss(int(q))
    return 0.5 * (x + 1.0), 0.5 * w


# --------------------------------------------------------------------------
# visibility
# --------------------------------------------------------------------------

@njit(inline="always")
def _mix(x):
    """splitmix64 finaliser: a counter-based hash, so samples never depend on order."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(inline="always")
def _unit(seed, i, j, d):
    key = (np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
           ^ _mix(np.uint64(i) * np.uint64(0xD1B54A32D192ED03) + np.uint64(j))
           ^ _mix(np.uint64(d) + np.uint64(0x632BE59BD9B4E019)))
    return float(_mix(key) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(parallel=True)
def _make_rays(pi, pj, n_rays, seed, corners, normal, alpha, eps, org, dirs, tfar, weight):
    for p in nb.prange(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        sh0 = _unit(seed, i, j, 0)
        sh1 = _unit(seed, i, j, 1)
        sh2 = _unit(seed, i, j, 2)
        sh3 = _unit(seed, i, j, 3)
        for k in range(n_rays):
            r = p * n_rays + k
            u0 = sh0 + (k + 1) * alpha[0]
            v0 = sh1 + (k + 1) * alpha[1]
            u1 = sh2 + (k + 1) * alpha[2]
            v1 = sh3 + (k + 1) * alpha[3]
            u0 -= math.floor(u0)
            v0 -= math.floor(v0)
            u1 -= math.floor(u1)
            v1 -= math.floor(v1)
            x0, y0, z0, j0 = _bilinear(corners, i, u0, v0)
            x1, y1, z1, j1 = _bilinear(corners, j, u1, v1)
            rx, ry, rz = x1 - x0, y1 - y0, z1 - z0
            r2 = rx * rx + ry * ry + rz * rz
            ci = normal[i, 0] * rx + normal[i, 1] * ry + normal[i, 2] * rz
            cj = -(normal[j, 0] * rx + normal[j, 1] * ry + normal[j, 2] * rz)
            if ci <= 0.0 or cj <= 0.0 or r2 <= 0.0:
                # the points do not face each other: no energy, no ray
                weight[r] = 0.0
                tfar[r] = 0.0
                for c in range(3):
                    org[r, c] = 0.0
                    dirs[r, c] = 1.0
                continue
            weight[r] = ci * cj / (r2 * r2) * j0 * j1
            # lift both ends off their surfaces (float32 self-hits), stop eps short
            ox = x0 + eps * normal[i, 0]
            oy = y0 + eps * normal[i, 1]
            oz = z0 + eps * normal[i, 2]
            tx = x1 + eps * normal[j, 0] - ox
            ty = y1 + eps * normal[j, 1] - oy
            tz = z1 + eps * normal[j, 2] - oz
            L = math.sqrt(tx * tx + ty * ty + tz * tz)
            org[r, 0] = ox
            org[r, 1] = oy
            org[r, 2] = oz
            dirs[r, 0] = tx / L
            dirs[r, 1] = ty / L
            dirs[r, 2] = tz / L
            tfar[r] = L - eps


@njit(parallel=True)
def _visibility_through(n_pairs, n_rays, weight, through):
    """Weighted share (n_pairs,) of each pair's rays that gets through: ``through``
    (0..1) per ray, 0 or 1 where nothing but opaque cells can stop it."""
    vis = np.ones(n_pairs)
    for p in nb.prange(n_pairs):
        tot = 0.0
        free = 0.0
        for k in range(n_rays):
            w = weight[p * n_rays + k]
            tot += w
            free += w * through[p * n_rays + k]
        if tot > 0.0:
            vis[p] = free / tot
    return vis


@njit
def _upper_needing_rays(indptr, indices, need):
    """(i, j, entry of (i, j), entry of (j, i)) for i < j pairs that need rays."""
    n = indptr.shape[0] - 1
    cnt = 0
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            if need[e] and indices[e] > i:
                cnt += 1
    pi = np.empty(cnt, np.int64)
    pj = np.empty(cnt, np.int64)
    eij = np.empty(cnt, np.int64)
    eji = np.empty(cnt, np.int64)
    c = 0
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if need[e] and j > i:
                # the pair set is symmetric and rows are sorted: binary search row j
                lo = indptr[j]
                hi = indptr[j + 1]
                while lo < hi:
                    mid = (lo + hi) // 2
                    if indices[mid] < i:
                        lo = mid + 1
                    else:
                        hi = mid
                pi[c] = i
                pj[c] = j
                eij[c] = e
                eji[c] = lo
                c += 1
    return pi, pj, eij, eji


# --------------------------------------------------------------------------
# driver
# --------------------------------------------------------------------------

def exact_form_factors(mesh, *, quadrature: int = 4, visibility_samples: int = 16,
                       seed: int = 0, near: float = 1.0, max_split: int = 8,
                       rtol: float = 1e-5, max_refine: int = 64, cull_rays: bool = True,
                       ray_scene: RayScene | None = None, progress=None,
                       transmission=None) -> sp.csr_matrix:
    """Reference patch-to-patch form factors (see the module docstring for the method).

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
        Patches are the rows and columns.
    quadrature : int
        Gauss-Legendre points per direction on the sender (``q^2`` per sub-cell);
        4 gives about 2e-6 relative error for adjacent equal squares.
    visibility_samples : int
        Rays per unordered pair that needs them (0: assume no occlusion).
    seed : int
        Seed of the per-pair sample shifts; results are deterministic for a
        given seed, independent of thread count.
    near : float
        Sub-cell size of the sender relative to ``max(gap, receiver thickness)``.
    max_split : int
        Most sender sub-cells per direction in the initial grid.
    rtol : float
        Relative error target of the adaptive refinement of near pairs (whose
        bounding spheres are closer than the larger radius); 0 turns it off.
    max_refine : int
        Most adaptive splits per near pair.
    cull_rays : bool
        Trace no rays for pairs that no third patch can block (see the module
        docstring). False traces every pair: slower, and the same result up to
        the eps offsets, which is how the test suite checks the culling.
    ray_scene : RayScene, optional
        An Embree scene of the same patches, to reuse one already built.
    progress : callable, optional
        Called with the number of rows whose unoccluded factors are done, after
        each block of rows; visibility is applied afterwards.
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch; rays cross panes (module notes).
        None or all 0: no glass, bit for bit the result without it. Ignored
        when ``ray_scene`` is given (which carries its own).

    Returns
    -------
    scipy.sparse.csr_matrix, (P, P) float32
        ``F[i, j]``: fraction of the energy leaving patch i that reaches patch j.
        Sorted indices, no explicit zeros.
    """
    rows = ExactRows(mesh, quadrature=quadrature, visibility_samples=visibility_samples,
                     seed=seed, near=near, max_split=max_split, rtol=rtol,
                     max_refine=max_refine, cull_rays=cull_rays, ray_scene=ray_scene,
                     transmission=transmission)
    n = rows.shape[0]
    data = np.empty(rows.nnz)
    block = max(1, min(n, 256))
    for start in range(0, n, block):
        stop = min(n, start + block)
        data[rows.indptr[start]:rows.indptr[stop]] = rows.block(start, stop)
        if progress is not None:
            progress(stop - start)
    per = rows.pairs_per_chunk
    pairs = rows.ray_pairs()
    for s in range(0, pairs, per):
        rows.apply_visibility(data, s, min(pairs, s + per), rows.visibility(s, min(pairs, s + per)))
    return rows.finish(data)


class ExactRows:
    """The exact method in parts: the pair lists, then rows and visibility by blocks.

    :func:`exact_form_factors` runs the parts in one process; the cluster
    (:mod:`.distributed`) runs :meth:`block` and :meth:`visibility` as tasks.
    Every entry depends on its own pair only (the ray samples are seeded by
    the seed and the pair), so any partition gives the same matrix.

    Parameters are those of :func:`exact_form_factors`; ``mesh`` may be
    anything with ``vertices`` and ``patches``.
    """

    def __init__(self, mesh, *, quadrature: int = 4, visibility_samples: int = 16,
                 seed: int = 0, near: float = 1.0, max_split: int = 8, rtol: float = 1e-5,
                 max_refine: int = 64, cull_rays: bool = True,
                 ray_scene: RayScene | None = None, visibility: bool = True,
                 transmission=None):
        if quadrature < 1:
            raise ValueError("quadrature must be at least 1")
        if visibility_samples < 0:
            raise ValueError("visibility_samples must be >= 0")
        if not near > 0:
            raise ValueError("near must be positive")
        self.seed = int(seed) & 0xFFFFFFFFFFFFFFFF
        self.verts = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        self.cells = np.ascontiguousarray(mesh.patches, dtype=np.int64)
        n = len(self.cells)
        self.shape = (n, n)
        g = self.g = _patch_geometry(self.verts, self.cells)
        corners, nvert, normal = g["corners"], g["nvert"], g["normal"]
        offset = np.einsum("ij,ij->i", normal, g["centroid"])
        lo, hi = self.verts.min(axis=0), self.verts.max(axis=0)
        self.tol = _PLANE_TOL * float(np.linalg.norm(hi - lo))

        row_count, behind_count = _pair_counts(corners, nvert, normal, offset, self.tol)
        self.indptr = np.zeros(n + 1, np.int64)
        np.cumsum(row_count, out=self.indptr[1:])
        self.nnz = int(self.indptr[-1])
        self.indices = np.empty(self.nnz, np.int64)
        self.need = np.zeros(self.nnz, np.bool_)
        _pair_fill(corners, nvert, normal, offset, self.tol, self.indptr, behind_count,
                   self.indices, self.need)
        if not cull_rays:
            self.need[:] = True
        self.gx, self.gw = _gauss(quadrature)
        self.near, self.max_split = float(near), int(max_split)
        self.rtol, self.max_refine = float(rtol), int(max_refine)
        self.samples = int(visibility_samples)
        self.pairs_per_chunk = max(1, _RAY_CHUNK // max(1, self.samples))
        self._rs = ray_scene
        self._transmission = transmission
        self._pairs = None

    def block(self, start: int, stop: int) -> np.ndarray:
        """Unoccluded factors of the entries of rows ``start:stop`` (float64, row order)."""
        g, lo = self.g, int(self.indptr[start])
        data = np.zeros(int(self.indptr[stop]) - lo)
        _unoccluded(np.arange(start, stop, dtype=np.int64), self.indptr, self.indices,
                    g["corners"], g["nvert"], g["normal"], g["area"], g["centroid"],
                    g["radius"], g["thick"], g["len_u"], g["len_v"], self.near,
                    self.max_split, self.gx, self.gw, self.tol, self.rtol, self.max_refine,
                    data, lo)
        return data

    def ray_pairs(self) -> int:
        """Number of unordered pairs whose visibility is traced (0: none is)."""
        if self._pairs is None:
            if self.samples > 0 and self.need.any():
                self._pairs = _upper_needing_rays(self.indptr, self.indices, self.need)
            else:
                self._pairs = (np.empty(0, np.int64),) * 4
        return len(self._pairs[0])

    def visibility(self, start: int, stop: int) -> np.ndarray:
        """Visibility ``V`` of ray pairs ``start:stop``, (stop - start,) float64 in [0, 1]."""
        self.ray_pairs()
        if self._rs is None:
            from .raycast import per_channel
            self._rs = RayScene(self.verts, self.cells,
                                transmission=per_channel(self._transmission, self.shape[0]))
        rs, k = self._rs, self.samples
        pi, pj = self._pairs[0][start:stop], self._pairs[1][start:stop]
        m = stop - start
        nr = m * k
        org = np.empty((nr, 3), np.float32)
        dirs = np.empty((nr, 3), np.float32)
        tfar = np.empty(nr, np.float32)
        weight = np.empty(nr)
        _make_rays(pi, pj, k, self.seed, self.g["corners"], self.g["normal"], _ALPHA,
                   float(rs.eps), org, dirs, tfar, weight)
        if rs.has_glass:
            return _visibility_through(m, k, weight, rs.luminous_transmittance(org, dirs, tfar))
        # w * 1.0 and w * 0.0 sum as w and nothing: the same as counting the free rays
        return _visibility_through(m, k, weight, 1.0 - rs.occluded32(org, dirs, tfar))

    def apply_visibility(self, data: np.ndarray, start: int, stop: int, vis: np.ndarray) -> None:
        """Scale both entries (i, j) and (j, i) of ray pairs ``start:stop`` by ``vis``."""
        self.ray_pairs()
        data[self._pairs[2][start:stop]] *= vis
        data[self._pairs[3][start:stop]] *= vis

    def finish(self, data: np.ndarray) -> sp.csr_matrix:
        """The matrix from all entries' values: CSR float32, sorted, no explicit zeros."""
        n = self.shape[0]
        out = sp.csr_matrix((data.astype(np.float32), self.indices.astype(np.int32),
                             self.indptr), shape=(n, n))
        out.eliminate_zeros()
        out.has_sorted_indices = True
        return out
