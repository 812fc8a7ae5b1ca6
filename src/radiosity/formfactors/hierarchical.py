"""Links of hierarchical radiosity with clustering: refinement by a BF oracle.

A *link* carries light from a source node (an element or a cluster) to a
receiving node (an element or a cluster); its coefficient is the form factor
times the visible fraction. Refinement starts from the root cluster receiving
from itself and splits a candidate link while its estimated transfer

    delta = A_r * rho_r * F_rs * B_s        (power, luminance-weighted)

exceeds ``epsilon`` times the scene's emitted power, splitting the larger side
(a cluster into its children; an element into four) until both sides are at
the minimum area (Hanrahan, Salzman & Aupperle 1991; Smits, Arvo & Greenberg
1994). A cluster receives too, so that two groups far apart (or two rooms
behind a wall) are settled by one link and one set of rays, not one per
element: the links grow with the elements, not with their pairs.

- **Element source.** ``F`` is Lambert's exact point-to-polygon form factor
  from the receiver's centroid (clipped to its front half-space), times the
  visible fraction.
- **Cluster source.** The cluster radiates by its directional exitance ``Q``
  (per axis direction, the sum of ``B A max(0, +-n_axis)`` of its contents:
  exact for axis-aligned surfaces); the link stores ``V cos_r / (pi d^2)``
  and the direction, and the gather evaluates ``Q`` towards the receiver with
  the current radiosity. A cluster closer than twice its radius, or whose
  bounding sphere straddles the receiver's plane, is always split.
- **Cluster receiver.** Both ends are points at their centres (at least twice
  their radii apart, or the larger is split); the link stores ``V / (pi d^2)``
  and the direction; the gather takes the source's exitance towards the
  receiver and files it per axis direction, and each element inside takes it
  by its own normal (exact for axis-aligned surfaces). Its transfer is judged
  by the receiver's projected area towards the source and its largest
  reflectance.
- **Visibility.** ``rays`` jittered segments per candidate, from random points
  of the receiver's actual surfaces to random points of the source's (a
  cluster's are drawn by area among its root elements, front-facing ones
  preferred), through the one Embree scene of all root elements. Partial
  visibility is a fraction; a partly visible link is judged by its unoccluded
  transfer, so shadow boundaries refine. A candidate whose rays are all
  blocked gets a second look with 4, 16 or 32 times the rays, by what dropping
  it could lose, and is dropped only if those are all blocked too (four rays
  alone would drop a 20%-visible link 41% of the time, and darken shadows).

Links live in flat arrays: element links 12 bytes (int32 receiver, int32
source, float32 coefficient), links with a cluster at either end 24 bytes (plus a
float32 direction).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..jit import njit
from ..meshing.hierarchy import Hierarchy, subdivide
from .lambert import point_polygon

__all__ = ["Links", "refine_links", "LUMINANCE", "candidate_arrays", "directional_exitance",
           "node_exitance", "link_transfer", "cluster_reflectance"]

#: A partly visible link with a cluster at either end is accepted only below this
#: fraction of the tolerance (else split down to elements, whose own rays tell what is
#: behind a wall): none of them at all made a triangulated office 20% more links, and
#: at a hundredth the sealed dark room of ``two-rooms`` still gets exactly nothing.
LEAK_FACTOR = 0.01

#: A wholly blocked candidate is dropped only when its unoccluded transfer is at most
#: this many times the tolerance; a larger one is split, and its parts looked at again.
DROP_FACTOR = 100.0

#: A wholly visible element link is judged by its transfer times its relative spread
#: (of the form factor over the receiver, and the source's angular size), but never
#: less than this fraction of its transfer.
VAR_FLOOR = 0.1

#: Rays (times the candidate's) of the second look at a link accepted for its spread.
CONFIRM = 4

#: The source's part of a link's spread: this times its size over its distance.
SOURCE_SIZE = 2.0

#: The 4-, 16- or 64-point mean's error is taken as this many times its distance from
#: the centroid's value.
CURVATURE = 3.0

#: Rec. 709 luminance weights: how the oracle weighs the RGB channels.
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


class Links:
    """Element links and cluster links, flat arrays.

    Attributes
    ----------
    recv, src : (L,) int32
        Receiving element, source element.
    coef : (L,) float32
        Form factor times visible fraction, dimensionless.
    c_recv, c_src : (K,) int32
        Receiving element, source cluster.
    c_coef : (K,) float32
        ``V cos_r / (pi d^2)``, scene units^-2.
    c_dir : (K, 3) float32
        Unit direction from the cluster's centre to the receiver.
    g_recv : (G,) int32
        Receiving cluster.
    g_src : (G,) int32
        Source: element id, or ``-(cluster + 1)``.
    g_coef : (G,) float32
        ``V / (pi d^2)`` between the centres, scene units^-2.
    g_dir : (G, 3) float32
        Unit direction from the source's centre to the receiving cluster's.
    rays : int
        Shadow rays cast so far.
    """

    def __init__(self):
        self.recv = np.zeros(0, np.int32)
        self.src = np.zeros(0, np.int32)
        self.coef = np.zeros(0, np.float32)
        self.c_recv = np.zeros(0, np.int32)
        self.c_src = np.zeros(0, np.int32)
        self.c_coef = np.zeros(0, np.float32)
        self.c_dir = np.zeros((0, 3), np.float32)
        self.g_recv = np.zeros(0, np.int32)
        self.g_src = np.zeros(0, np.int32)
        self.g_coef = np.zeros(0, np.float32)
        self.g_dir = np.zeros((0, 3), np.float32)
        self.rays = 0

    @property
    def n(self) -> int:
        return len(self.recv) + len(self.c_recv) + len(self.g_recv)

    def nbytes(self) -> int:
        return int(sum(a.nbytes for a in (self.recv, self.src, self.coef, self.c_recv,
                                          self.c_src, self.c_coef, self.c_dir, self.g_recv,
                                          self.g_src, self.g_coef, self.g_dir)))


# --- geometry of one candidate --------------------------------------------------

@njit
def _cluster_geometry(h_cent, h_norm, r, cl_lo, cl_hi, c):
    """Centre distance d, receiver cosine, direction (cluster -> receiver) and radius."""
    cx = 0.5 * (cl_lo[c, 0] + cl_hi[c, 0])
    cy = 0.5 * (cl_lo[c, 1] + cl_hi[c, 1])
    cz = 0.5 * (cl_lo[c, 2] + cl_hi[c, 2])
    rad = 0.5 * math.sqrt((cl_hi[c, 0] - cl_lo[c, 0]) ** 2 + (cl_hi[c, 1] - cl_lo[c, 1]) ** 2
                          + (cl_hi[c, 2] - cl_lo[c, 2]) ** 2)
    dx, dy, dz = h_cent[r, 0] - cx, h_cent[r, 1] - cy, h_cent[r, 2] - cz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / max(d, 1e-300)
    wx, wy, wz = dx * inv, dy * inv, dz * inv
    # receiver cosine towards the cluster (the cluster lies along -w)
    cos_r = -(h_norm[r, 0] * wx + h_norm[r, 1] * wy + h_norm[r, 2] * wz)
    return d, cos_r, wx, wy, wz, rad


@njit(inline="always")
def directional_exitance(Q, c, wx, wy, wz, ch):
    """Exitance x projected area of cluster c towards unit direction w, channel ch (numba).

    ``Q`` (C, 6, 3) holds, per cluster, the sum of B A max(0, +-n_axis) of its
    contents towards +x, -x, +y, -y, +z, -z; a direction weighs the three it faces.
    """
    s = 0.0
    s += Q[c, 0, ch] * wx if wx > 0 else -Q[c, 1, ch] * wx
    s += Q[c, 2, ch] * wy if wy > 0 else -Q[c, 3, ch] * wy
    s += Q[c, 4, ch] * wz if wz > 0 else -Q[c, 5, ch] * wz
    return s


@njit(inline="always")
def _sample_element(corners, is_quad, e, u, v):
    """A point (x, y, z) of element e: bilinear (u, v) on a quad, uniform from two
    uniform numbers on a triangle."""
    if is_quad[e]:
        w0, w1, w2, w3 = (1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v
        return (w0 * corners[e, 0, 0] + w1 * corners[e, 1, 0] + w2 * corners[e, 2, 0]
                + w3 * corners[e, 3, 0],
                w0 * corners[e, 0, 1] + w1 * corners[e, 1, 1] + w2 * corners[e, 2, 1]
                + w3 * corners[e, 3, 1],
                w0 * corners[e, 0, 2] + w1 * corners[e, 1, 2] + w2 * corners[e, 2, 2]
                + w3 * corners[e, 3, 2])
    su = math.sqrt(u)
    a, b = 1 - su, su * (1 - v)
    c = 1 - a - b
    return (a * corners[e, 0, 0] + b * corners[e, 1, 0] + c * corners[e, 2, 0],
            a * corners[e, 0, 1] + b * corners[e, 1, 1] + c * corners[e, 2, 1],
            a * corners[e, 0, 2] + b * corners[e, 1, 2] + c * corners[e, 2, 2])


@njit(inline="always")
def _quadrature_point(corners, is_quad, centroid, e, k, n):
    """The k-th of n equal-area points (x, y, z) of element e: n = 1 (its centroid),
    4, 16 or 64 (centroids of its descendants, for parallelograms and triangles)."""
    if n == 1:
        return centroid[e, 0], centroid[e, 1], centroid[e, 2]
    side = int(math.sqrt(n) + 0.5)
    if is_quad[e]:
        return _sample_element(corners, is_quad, e, (k % side + 0.5) / side,
                               (k // side + 0.5) / side)
    # triangles: the side x side lattice's upright cells, then its inverted ones
    i = j = 0
    up = True
    m = k
    for a in range(side):
        for b in range(side - a):
            if m == 0:
                i, j = a, b
            m -= 1
    if m >= 0:
        up = False
        for a in range(side - 1):
            for b in range(side - 1 - a):
                if m == 0:
                    i, j = a, b
                m -= 1
    off = 1.0 / 3.0 if up else 2.0 / 3.0
    u, v = (i + off) / side, (j + off) / side
    return (corners[e, 0, 0] + u * (corners[e, 1, 0] - corners[e, 0, 0])
            + v * (corners[e, 2, 0] - corners[e, 0, 0]),
            corners[e, 0, 1] + u * (corners[e, 1, 1] - corners[e, 0, 1])
            + v * (corners[e, 2, 1] - corners[e, 0, 1]),
            corners[e, 0, 2] + u * (corners[e, 1, 2] - corners[e, 0, 2])
            + v * (corners[e, 2, 2] - corners[e, 0, 2]))


@njit
def _pick_root(cum, first, last, x):
    """Root element in [first, last) drawn by area from a uniform x."""
    target = cum[first] + x * (cum[last] - cum[first])
    lo, hi = first, last - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cum[mid + 1] <= target:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(inline="always")
def _uniform(seed, i, k):
    """A uniform number in [0, 1) from (seed, candidate, draw): SplitMix64 of a counter,
    so that the draws do not depend on which thread takes which candidate."""
    x = (np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
         + np.uint64(i) * np.uint64(0xD1B54A32D192ED03)
         + np.uint64(k) * np.uint64(0x8CB92BA72F3D8DD7))
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return float(x >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(inline="always")
def _sample_node(corners, is_quad, cum, cl_first, cl_last, x, seed, i, k_pick, k_u, k_v):
    """A point of node x's surfaces: the element (x itself, or a cluster's root drawn by
    area with draw ``k_pick``) and the point (x, y, z) on it from draws ``k_u, k_v``."""
    e = x
    if x < 0:
        c = -x - 1
        e = _pick_root(cum, cl_first[c], cl_last[c], _uniform(seed, i, k_pick))
    return e, _sample_element(corners, is_quad, e, _uniform(seed, i, k_u), _uniform(seed, i, k_v))


@njit(inline="always")
def _point(centroid, cl_lo, cl_hi, x):
    if x >= 0:
        return centroid[x, 0], centroid[x, 1], centroid[x, 2]
    c = -x - 1
    return (0.5 * (cl_lo[c, 0] + cl_hi[c, 0]), 0.5 * (cl_lo[c, 1] + cl_hi[c, 1]),
            0.5 * (cl_lo[c, 2] + cl_hi[c, 2]))


@njit(inline="always")
def _centre(corners, is_quad, centroid, cl_lo, cl_hi, x):
    """Centre (x, y, z) and bounding radius of node x (element >= 0, cluster -(c+1))."""
    cx, cy, cz = _point(centroid, cl_lo, cl_hi, x)
    if x >= 0:
        rad = 0.0
        for k in range(4 if is_quad[x] else 3):
            rad = max(rad, math.sqrt((corners[x, k, 0] - cx) ** 2 + (corners[x, k, 1] - cy) ** 2
                                     + (corners[x, k, 2] - cz) ** 2))
        return cx, cy, cz, rad
    c = -x - 1
    rad = 0.5 * math.sqrt((cl_hi[c, 0] - cl_lo[c, 0]) ** 2 + (cl_hi[c, 1] - cl_lo[c, 1]) ** 2
                          + (cl_hi[c, 2] - cl_lo[c, 2]) ** 2)
    return cx, cy, cz, rad


@njit
def cluster_planes(normal, centroid, cl_first, cl_last, cl_left, cl_right, tol):
    """(C, 4) plane ``(n, n . x)`` of each cluster whose root elements all lie in one plane
    (the same normal up to sign, offsets within ``tol``), NaN for the others."""
    C = len(cl_first)
    out = np.full((C, 4), np.nan)
    for c in range(C - 1, -1, -1):
        if cl_left[c] < 0:
            e0 = cl_first[c]
            n0 = normal[e0]
            off = n0[0] * centroid[e0, 0] + n0[1] * centroid[e0, 1] + n0[2] * centroid[e0, 2]
            flat = True
            for e in range(e0 + 1, cl_last[c]):
                dot = n0[0] * normal[e, 0] + n0[1] * normal[e, 1] + n0[2] * normal[e, 2]
                o = n0[0] * centroid[e, 0] + n0[1] * centroid[e, 1] + n0[2] * centroid[e, 2]
                if abs(abs(dot) - 1.0) > 1e-6 or abs(o - off) > tol:
                    flat = False
                    break
            if flat:
                out[c, 0], out[c, 1], out[c, 2], out[c, 3] = n0[0], n0[1], n0[2], off
        else:
            a, b = cl_left[c], cl_right[c]
            if not (np.isnan(out[a, 0]) or np.isnan(out[b, 0])):
                dot = out[a, 0] * out[b, 0] + out[a, 1] * out[b, 1] + out[a, 2] * out[b, 2]
                if abs(abs(dot) - 1.0) <= 1e-6 and abs(out[b, 3] * (1.0 if dot > 0 else -1.0)
                                                       - out[a, 3]) <= tol:
                    out[c] = out[a]
    return out


@njit(inline="always")
def _in_plane_of(cl_plane, c, centroid, normal, e, tol):
    """Whether cluster c lies wholly in element e's plane (it and e exchange no light)."""
    if np.isnan(cl_plane[c, 0]):
        return False
    dot = (cl_plane[c, 0] * normal[e, 0] + cl_plane[c, 1] * normal[e, 1]
           + cl_plane[c, 2] * normal[e, 2])
    if abs(abs(dot) - 1.0) > 1e-6:
        return False
    off = (normal[e, 0] * centroid[e, 0] + normal[e, 1] * centroid[e, 1]
           + normal[e, 2] * centroid[e, 2])
    return abs(cl_plane[c, 3] * (1.0 if dot > 0 else -1.0) - off) <= tol


@njit(inline="always")
def _box_heights(cl_lo, cl_hi, c, centroid, normal, e):
    """Lowest and highest signed height of cluster c's box over element e's plane."""
    h = 0.0
    spread = 0.0
    for k in range(3):
        mid = 0.5 * (cl_lo[c, k] + cl_hi[c, k])
        h += normal[e, k] * (mid - centroid[e, k])
        spread += abs(normal[e, k]) * 0.5 * (cl_hi[c, k] - cl_lo[c, k])
    return h - spread, h + spread


@njit(parallel=True)
def _prepare(pr, ps, corners, is_quad, area, normal, centroid, cl_lo, cl_hi, cl_first,
             cl_last, cum, n_rays, eps, seed, need_F, split_close, settle, cl_atomic, min_area,
             cl_plane, F_out, var_out, kind, promoted, org, dirs, tfar, first=0):
    """Unoccluded form factor and kind of each candidate; shadow rays for those that need them.

    kind: 0 drop (nothing passes), 1 trace ``n_rays`` rays, 2 split the source
    at once, 3 split the receiving cluster at once (too close, or straddling a plane;
    unless not ``split_close``: under a spent link budget, everything is traced as it is;
    nor when ``settle[i]``: the light it can carry at most is within the tolerance; nor
    a cluster below the element floor, ``cl_atomic``, which is never split: then the
    other side is, or, neither splittable, it is traced as it is).
    ``promoted[i]`` says a candidate too close for its point estimate is traced anyway
    (its transfer is then capped by its flux bound, :func:`flux_bound`).
    For a receiving cluster ``F_out`` is ``1 / (pi d^2)`` between the centres.
    """
    # blocks of candidates, the scratch buffers allocated once per block
    n_blocks = min(len(pr), 256)
    for blk in prange(n_blocks):
        poly = np.empty((4, 3))
        dist = np.empty(8)
        buf = np.empty((8, 3))
        for i in range(blk * len(pr) // n_blocks, (blk + 1) * len(pr) // n_blocks):
            r, s = pr[i], ps[i]
            if need_F:
                promoted[i] = False
            if not need_F:
                pass                   # a second look: only the rays
            elif r < 0:
                # a receiving cluster: both ends as points, apart by at least
                # twice their radii, or the larger is split
                rx, ry, rz, rr = _centre(corners, is_quad, centroid, cl_lo, cl_hi, r)
                sx, sy, sz, rs = _centre(corners, is_quad, centroid, cl_lo, cl_hi, s)
                dx, dy, dz = rx - sx, ry - sy, rz - sz
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                F_out[i] = 0.0
                exact = False
                atom_r = cl_atomic[-r - 1]
                if s >= 0:
                    # the receiving box against the source's plane: wholly behind or in
                    # it (a wall's own coplanar triangles) it receives nothing
                    lo_h, hi_h = _box_heights(cl_lo, cl_hi, -r - 1, centroid, normal, s)
                    if hi_h <= eps or _in_plane_of(cl_plane, -r - 1, centroid, normal, s, eps):
                        kind[i] = 0
                    elif lo_h >= -eps and rs > rr and d < 2.0 * (rr + rs):
                        # wholly in front of a larger source polygon and close to it
                        # for its size: splitting the receiver would not make it less
                        # close (clutter along a wall, down to every part). The exact
                        # point-to-polygon factor at its centre, facing the source,
                        # stored so that the gather's B_s A_s cos_s times it is F B_s
                        m = 4 if is_quad[s] else 3
                        for k in range(m):
                            for q in range(3):
                                poly[k, q] = corners[s, k, q]
                        inv = 1.0 / max(d, 1e-300)
                        f = max(0.0, point_polygon(rx, ry, rz, -dx * inv, -dy * inv,
                                                    -dz * inv, poly, m, dist, buf))
                        cos_s = (dx * normal[s, 0] + dy * normal[s, 1] + dz * normal[s, 2]) * inv
                        kind[i] = 1 if f > 0.0 else 0
                        exact = True
                        F_out[i] = f / (area[s] * max(cos_s, 1e-9))
                    elif lo_h < -eps or d < 2.0 * (rr + rs):
                        # straddling, or close to a source no larger: the receiver is
                        # split (a source element split for small clutter next to it
                        # would make leaves, and links, all over a wall), down to the
                        # element floor
                        kind[i] = 1 if atom_r else 3
                        promoted[i] = atom_r
                    else:
                        kind[i] = 1
                elif d < 2.0 * (rr + rs):
                    atom_s = cl_atomic[-s - 1]
                    if atom_r and atom_s:
                        kind[i] = 1
                        promoted[i] = True
                    elif atom_r or (rr < rs and not atom_s):
                        kind[i] = 2
                    else:
                        kind[i] = 3
                else:
                    kind[i] = 1
                if kind[i] > 1 and (settle[i] or not split_close):
                    kind[i] = 1
                    promoted[i] = settle[i]
                if kind[i] == 1 and not exact:
                    F_out[i] = 1.0 / (math.pi * max(d, rr + rs) ** 2)
            elif s >= 0:
                nx, ny, nz = normal[r, 0], normal[r, 1], normal[r, 2]
                m = 4 if is_quad[s] else 3
                for k in range(m):
                    for d in range(3):
                        poly[k, d] = corners[s, k, d]
                # the mean over equal-area points of the receiver: the form factor
                # peaks along the receiver's edges next to its source (adjacent walls),
                # where a centroid alone underestimates it; 64 points close by, 16 at
                # one or two sizes, 4 beyond
                dx = centroid[s, 0] - centroid[r, 0]
                dy = centroid[s, 1] - centroid[r, 1]
                dz = centroid[s, 2] - centroid[r, 2]
                ratio = math.sqrt(dx * dx + dy * dy + dz * dz) / math.sqrt(area[r] + area[s])
                k_pts = 64 if ratio < 1.0 else (16 if ratio < 2.0 else 4)
                F = 0.0
                f_lo, f_hi = np.inf, 0.0
                for k in range(k_pts):
                    q = _quadrature_point(corners, is_quad, centroid, r, k, k_pts)
                    f = max(0.0, point_polygon(q[0], q[1], q[2], nx, ny, nz, poly, m, dist, buf))
                    F += f
                    f_lo, f_hi = min(f_lo, f), max(f_hi, f)
                F /= k_pts
                F_out[i] = F
                # how far the link's one number is from the truth, relative: the
                # form factor's spread over the receiver's points; the quadrature's
                # own error, from the centroid's value (a bright spot under a lamp
                # is flat across the receiver, not even); and the source's angular
                # size (its radiosity is taken as its mean)
                fc = max(0.0, point_polygon(centroid[r, 0], centroid[r, 1], centroid[r, 2],
                                             nx, ny, nz, poly, m, dist, buf))
                var_out[i] = max((f_hi - f_lo) / F if F > 0 else 1.0,
                                 CURVATURE * abs(fc - F) / max(F, 1e-300),
                                 min(1.0, SOURCE_SIZE * math.sqrt(area[s]) / max(ratio * math.sqrt(
                                     area[r] + area[s]), 1e-300)))
                kind[i] = 1 if F > 0 else 0
            else:
                c = -s - 1
                d, cos_r, wx, wy, wz, rad = _cluster_geometry(centroid, normal, r, cl_lo, cl_hi, c)
                lo_h, hi_h = _box_heights(cl_lo, cl_hi, c, centroid, normal, r)
                if hi_h <= eps or _in_plane_of(cl_plane, c, centroid, normal, r, eps):
                    kind[i] = 0        # wholly behind the receiver, or in its plane
                    F_out[i] = 0.0
                    continue
                if d < 2.0 * rad or lo_h < -eps:
                    # close or straddling: the source cluster is split, down to the
                    # element floor
                    if split_close and not settle[i] and not cl_atomic[c]:
                        kind[i] = 2
                        F_out[i] = 0.0
                        continue
                    promoted[i] = True
                F_out[i] = max(cos_r, 0.0) / (math.pi * max(d, rad) ** 2)
                kind[i] = 1
            if kind[i] != 1:
                for k in range(n_rays):
                    tfar[i * n_rays + k] = -1.0
                continue
            # shadow rays: a point of the receiver's surfaces -> a point of the
            # source's (a cluster's drawn by area among its root elements). Only
            # pairs that face each other count: the form factor above already leaves
            # out what lies behind either plane, and a segment into a surface's back
            # would count as blocked (its own solid is in the way)
            for k in range(n_rays):
                j = i * n_rays + k
                tfar[j] = -1.0                    # not traced, not counted
                for attempt in range(4):
                    base = 8 * (4 * k + attempt)
                    er, q = _sample_node(corners, is_quad, cum, cl_first, cl_last, r, seed,
                                         first + i, base + 5, base, base + 1)
                    e, t = _sample_node(corners, is_quad, cum, cl_first, cl_last, s, seed,
                                        first + i, base + 2, base + 3, base + 4)
                    nx, ny, nz = normal[er, 0], normal[er, 1], normal[er, 2]
                    dx, dy, dz = t[0] - q[0], t[1] - q[1], t[2] - q[2]
                    cr_ = dx * nx + dy * ny + dz * nz
                    cs = -(dx * normal[e, 0] + dy * normal[e, 1] + dz * normal[e, 2])
                    if cr_ <= 0.0 or cs <= 0.0:
                        continue
                    ox, oy, oz = q[0] + eps * nx, q[1] + eps * ny, q[2] + eps * nz
                    dx = t[0] + eps * normal[e, 0] - ox
                    dy = t[1] + eps * normal[e, 1] - oy
                    dz = t[2] + eps * normal[e, 2] - oz
                    L = math.sqrt(dx * dx + dy * dy + dz * dz)
                    inv = 1.0 / max(L, 1e-300)
                    org[j, 0], org[j, 1], org[j, 2] = ox, oy, oz
                    dirs[j, 0], dirs[j, 1], dirs[j, 2] = dx * inv, dy * inv, dz * inv
                    tfar[j] = max(L - eps, 0.0)
                    break


@njit(inline="always")
def cluster_link_direction(centroid, cl_lo, cl_hi, r, s):
    """Unit direction (x, y, z) from source node s to receiving node r, centre to centre."""
    rx, ry, rz = _point(centroid, cl_lo, cl_hi, r)
    sx, sy, sz = _point(centroid, cl_lo, cl_hi, s)
    dx, dy, dz = rx - sx, ry - sy, rz - sz
    inv = 1.0 / max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-300)
    return dx * inv, dy * inv, dz * inv


@njit(inline="always")
def node_exitance(B, Q, area, normal, s, wx, wy, wz, ch):
    """Exitance x projected area of node s (element or cluster) towards unit w, channel ch:
    an element by its own cosine, a cluster by :func:`directional_exitance`."""
    if s >= 0:
        return B[s, ch] * area[s] * max(0.0, normal[s, 0] * wx + normal[s, 1] * wy
                                        + normal[s, 2] * wz)
    return directional_exitance(Q, -s - 1, wx, wy, wz, ch)


@njit(inline="always")
def link_transfer(r, s, F, area, surface, centroid, normal, cl_lo, cl_hi, cl_proj, cl_rho, B, Q,
                  refl, lum):
    """The oracle's estimate of a candidate's transfer (luminance, W), ignoring occlusion:
    ``A_r rho_r F B_s`` for an element pair; through the source's directional exitance for
    a source cluster; a receiving cluster by its projected area towards the source and its
    largest reflectance, with ``F = 1 / (pi d^2)``."""
    delta = 0.0
    if r < 0:
        c = -r - 1
        wx, wy, wz = cluster_link_direction(centroid, cl_lo, cl_hi, r, s)
        for ch in range(3):
            delta += lum[ch] * node_exitance(B, Q, area, normal, s, wx, wy, wz, ch)
        # the receiver's contents that face the source (direction -w)
        proj = (cl_proj[c, 1] * wx if wx > 0 else -cl_proj[c, 0] * wx)
        proj += (cl_proj[c, 3] * wy if wy > 0 else -cl_proj[c, 2] * wy)
        proj += (cl_proj[c, 5] * wz if wz > 0 else -cl_proj[c, 4] * wz)
        return delta * cl_rho[c] * proj * F
    sr = surface[r]
    if s >= 0:
        for ch in range(3):
            delta += lum[ch] * refl[sr, ch] * B[s, ch]
    else:
        c = -s - 1
        d, cos_r, wx, wy, wz, rad = _cluster_geometry(centroid, normal, r, cl_lo, cl_hi, c)
        for ch in range(3):
            delta += lum[ch] * refl[sr, ch] * directional_exitance(Q, c, wx, wy, wz, ch)
    return delta * area[r] * F


@njit
def node_peaks(B, lum, n, child, cl_first, cl_last, cl_left, cl_right):
    """Largest luminance radiosity in each element's subtree, (cap,), and in each cluster's
    contents, (C,) (element children and child clusters have larger ids than their parents)."""
    peak = np.zeros(len(B))
    for e in range(n - 1, -1, -1):
        v = lum[0] * B[e, 0] + lum[1] * B[e, 1] + lum[2] * B[e, 2]
        c = child[e]
        if c >= 0:
            for k in range(4):
                v = max(v, peak[c + k])
        peak[e] = v
    C = len(cl_first)
    cl_peak = np.zeros(C)
    for c in range(C - 1, -1, -1):
        if cl_left[c] < 0:
            for e in range(cl_first[c], cl_last[c]):
                cl_peak[c] = max(cl_peak[c], peak[e])
        else:
            cl_peak[c] = max(cl_peak[cl_left[c]], cl_peak[cl_right[c]])
    return peak, cl_peak


@njit(inline="always")
def flux_bound(r, s, area, surface, refl, lum, cl_area, cl_rho, B, Q, peak, cl_peak):
    """An upper bound of the light (luminance, W) that node s can send node r, whatever
    their geometry: ``rho_r`` times the least of the source's whole exitance and its
    largest radiosity over the receiver's area (``A_s F_sr = A_r F_rs <= A_r``)."""
    if r >= 0:
        rho = lum[0] * refl[surface[r], 0] + lum[1] * refl[surface[r], 1] \
            + lum[2] * refl[surface[r], 2]
        a_r = area[r]
    else:
        rho = cl_rho[-r - 1]
        a_r = cl_area[-r - 1]
    if s >= 0:
        phi = (lum[0] * B[s, 0] + lum[1] * B[s, 1] + lum[2] * B[s, 2]) * area[s]
        top = peak[s]
    else:
        c = -s - 1
        phi = 0.0            # the sum over the six axis directions bounds the whole exitance
        for d in range(6):
            for ch in range(3):
                phi += lum[ch] * Q[c, d, ch]
        top = cl_peak[c]
    return rho * min(phi, top * a_r)


@njit(parallel=True)
def _flux_bounds(pr, ps, area, surface, refl, lum, cl_area, cl_rho, B, Q, peak, cl_peak, out):
    for i in prange(len(pr)):
        out[i] = flux_bound(pr[i], ps[i], area, surface, refl, lum, cl_area, cl_rho, B, Q, peak,
                            cl_peak)


@njit
def _small_and_blocked(pr, ps, F, kind, hits, valid, area, surface, centroid, normal, cl_lo,
                       cl_hi, cl_proj, cl_rho, B, Q, refl, lum, low, limit):
    """Candidates whose rays all missed and whose unoccluded transfer is in (low, limit]:
    small enough to be dropped for it (larger ones are split regardless)."""
    out = np.zeros(len(pr), np.bool_)
    for i in range(len(pr)):
        if kind[i] == 1 and hits[i] == 0 and valid[i] > 0:
            d = link_transfer(pr[i], ps[i], F[i], area, surface, centroid, normal, cl_lo, cl_hi,
                              cl_proj, cl_rho, B, Q, refl, lum)
            out[i] = low < d <= limit
    return out


@njit
def _judged_by_spread(pr, ps, F, var, kind, hits, valid, area, surface, centroid, normal, cl_lo,
                      cl_hi, cl_proj, cl_rho, B, Q, refl, lum, eps_abs):
    """Wholly visible element pairs that only their small spread would accept (their
    transfer exceeds the tolerance): a few rays can miss a shadow's edge, so these get
    a second look before they are trusted."""
    out = np.zeros(len(pr), np.bool_)
    for i in range(len(pr)):
        if kind[i] == 1 and pr[i] >= 0 and ps[i] >= 0 and hits[i] == valid[i] and valid[i] > 0:
            d = link_transfer(pr[i], ps[i], F[i], area, surface, centroid, normal, cl_lo, cl_hi,
                              cl_proj, cl_rho, B, Q, refl, lum)
            out[i] = d > eps_abs and d * max(var[i], VAR_FLOOR) <= eps_abs
    return out


@njit
def cluster_reflectance(refl, surface, lum, cl_first, cl_last, cl_left, cl_right):
    """Largest luminance reflectance of each cluster's contents, (C,) (children before parents)."""
    C = len(cl_first)
    out = np.zeros(C)
    for c in range(C - 1, -1, -1):
        if cl_left[c] < 0:
            for e in range(cl_first[c], cl_last[c]):
                rho = 0.0
                for ch in range(3):
                    rho += lum[ch] * refl[surface[e], ch]
                out[c] = max(out[c], rho)
        else:
            out[c] = max(out[cl_left[c]], out[cl_right[c]])
    return out


@njit(inline="always")
def _splittable(x, area, cl_area, cl_atomic, min_area):
    """Whether node x can be split (a cluster unless below the element floor; an element
    down to the minimum), and its area."""
    if x >= 0:
        return area[x] >= 4.0 * min_area, area[x]
    return not cl_atomic[-x - 1], cl_area[-x - 1]


@njit
def _decide(pr, ps, F, kind, n_hits, n_valid, frac, h_arrays, n_elem, cl_left, cl_right, cl_first,
            cl_last, cl_lo, cl_hi, cl_area, cl_proj, cl_rho, var, B, Q, refl, lum, eps_abs,
            min_area, cl_atomic, promoted, bound,
            out_r, out_s, out_coef, out_cr, out_cs, out_ccoef, out_cdir, out_gr, out_gs,
            out_gcoef, out_gdir, new_r, new_s, out_F, out_part, out_cF, out_cpart):
    """Accept or split each candidate; returns counts and the new element count."""
    corners, is_quad, area, normal, centroid, parent, child, surface = h_arrays
    n_l = n_c = n_g = n_new = 0
    n = n_elem
    for i in range(len(pr)):
        r, s = pr[i], ps[i]
        if kind[i] == 0:
            continue
        split_src = kind[i] == 2
        if kind[i] == 1:
            hits, valid = n_hits[i], n_valid[i]
            # no facing pair found (a cluster whose sampled contents all faced
            # away): nothing is known, so never trust it as visible; refine it
            V = frac[i] if valid > 0 else 0.0
            # a partly blocked candidate is judged by its unoccluded transfer, so
            # that shadow boundaries refine
            Vj = V if (hits == valid and valid > 0) else 1.0
            Fi = F[i]
            t = link_transfer(r, s, Fi, area, surface, centroid, normal, cl_lo, cl_hi,
                              cl_proj, cl_rho, B, Q, refl, lum)
            if promoted[i] and t > bound[i]:
                # too close for its point estimate: the transfer is at most its flux
                # bound, and so is the link's coefficient made
                Fi *= bound[i] / t
                t = bound[i]
            delta = t * Vj
            can_r, size_r = _splittable(r, area, cl_area, cl_atomic, min_area)
            can_s, size_s = _splittable(s, area, cl_area, cl_atomic, min_area)
            # a partly visible link with a cluster at either end is where light
            # leaks: its rays saw some of the contents, its exitance (or its
            # receiving area) is all of them (a lit room behind a wall); it is
            # split down to elements, whose own rays tell what is behind a wall
            tol = eps_abs
            if not ((s >= 0 and r >= 0) or hits == valid or eps_abs == np.inf):
                tol = LEAK_FACTOR * eps_abs
            if valid > 0 and hits == 0:
                # wholly blocked, even to a second look with more rays: dropped when
                # small, split when not (a quarter of a floor 25% visible is missed
                # by twenty rays 0.3% of the time, and its whole subtree with it)
                if delta <= DROP_FACTOR * eps_abs or not (can_r or can_s):
                    continue
            elif (delta * (max(var[i], VAR_FLOOR) if (r >= 0 and s >= 0 and hits == valid)
                           else 1.0) <= tol or not (can_r or can_s)):
                if valid == 0:
                    continue      # small, and not seen: no link
                part = 0 < hits < valid
                if r < 0:
                    wx, wy, wz = cluster_link_direction(centroid, cl_lo, cl_hi, r, s)
                    out_gr[n_g], out_gs[n_g], out_gcoef[n_g] = -r - 1, s, Fi * V
                    out_gdir[n_g, 0], out_gdir[n_g, 1], out_gdir[n_g, 2] = wx, wy, wz
                    n_g += 1
                elif s >= 0:
                    out_r[n_l], out_s[n_l], out_coef[n_l] = r, s, Fi * V
                    out_F[n_l], out_part[n_l] = Fi, part
                    n_l += 1
                else:
                    c = -s - 1
                    d, cos_r, wx, wy, wz, rad = _cluster_geometry(centroid, normal, r, cl_lo,
                                                                  cl_hi, c)
                    out_cr[n_c], out_cs[n_c], out_ccoef[n_c] = r, c, Fi * V
                    out_cF[n_c], out_cpart[n_c] = Fi, part
                    out_cdir[n_c, 0], out_cdir[n_c, 1], out_cdir[n_c, 2] = wx, wy, wz
                    n_c += 1
                continue
            split_src = can_s and (size_s >= size_r or not can_r)
        if split_src:
            if s >= 0:
                if child[s] < 0:
                    n = subdivide(corners, is_quad, area, normal, centroid, parent, child,
                                  surface, s, n)
                for k in range(4):
                    new_r[n_new], new_s[n_new] = r, child[s] + k
                    n_new += 1
            else:
                c = -s - 1
                if cl_left[c] >= 0:
                    new_r[n_new], new_s[n_new] = r, -(cl_left[c] + 1)
                    new_r[n_new + 1], new_s[n_new + 1] = r, -(cl_right[c] + 1)
                    n_new += 2
                else:
                    for e in range(cl_first[c], cl_last[c]):
                        new_r[n_new], new_s[n_new] = r, e
                        n_new += 1
        elif r < 0:
            c = -r - 1
            if cl_left[c] >= 0:
                new_r[n_new], new_s[n_new] = -(cl_left[c] + 1), s
                new_r[n_new + 1], new_s[n_new + 1] = -(cl_right[c] + 1), s
                n_new += 2
            else:
                for e in range(cl_first[c], cl_last[c]):
                    new_r[n_new], new_s[n_new] = e, s
                    n_new += 1
        else:
            if child[r] < 0:
                n = subdivide(corners, is_quad, area, normal, centroid, parent, child,
                              surface, r, n)
            for k in range(4):
                new_r[n_new], new_s[n_new] = child[r] + k, s
                n_new += 1
    return n_l, n_c, n_g, n_new, n


def candidate_arrays(h: Hierarchy):
    """The first candidate: the root cluster receiving from itself."""
    return np.full(1, -1, np.int64), np.full(1, -1, np.int64)


#: Candidates examined per batch (bounds the working arrays: ~100 bytes each).
CHUNK = 1 << 19


@njit
def _compact(kind, org, dirs, tfar, n_rays, out_o, out_d, out_t, owner):
    """The rays to trace, packed: candidates of kind 1, pairs that face each other."""
    k = 0
    for i in range(len(kind)):
        if kind[i] != 1:
            continue
        for j in range(i * n_rays, (i + 1) * n_rays):
            if tfar[j] >= 0.0:
                out_o[k] = org[j]
                out_d[k] = dirs[j]
                out_t[k] = tfar[j]
                owner[k] = i
                k += 1
    return k


@njit
def _tally(owner, blocked, n, hits, valid):
    for k in range(len(owner)):
        valid[owner[k]] += 1
        if not blocked[k]:
            hits[owner[k]] += 1


@njit
def _tally_through(owner, through, hits, valid):
    """:func:`_tally` with glass: a ray counts the fraction of light it carries."""
    for k in range(len(owner)):
        valid[owner[k]] += 1
        hits[owner[k]] += through[k]


#: Shadow rays held at once: candidates are traced in slices of at most this many rays,
#: through buffers kept for the whole refinement (fresh pages are slow to fault in,
#: several seconds a gigabyte on a virtual machine).
RAY_BATCH = 1 << 22


class _RayBuffers:
    """Ray origin, direction, length and owner arrays, grown by doubling and reused."""

    def __init__(self):
        self.cap = 0

    def get(self, n):
        if n > self.cap:
            self.cap = max(n, 2 * self.cap)
            self.org = np.empty((self.cap, 3), np.float32)
            self.dirs = np.empty((self.cap, 3), np.float32)
            self.tfar = np.empty(self.cap, np.float32)
            self.owner = np.empty(self.cap, np.int64)
        return self.org[:n], self.dirs[:n], self.tfar[:n], self.owner[:n]


def _trace(h, pr, ps, ray_scene, n_rays, eps, seed, F, kind, links, need_F=True,
           split_close=True, var=None, buffers=None, settle=None, cl_atomic=None,
           promoted=None, min_area=np.inf, cl_plane=None):
    """Form factors and kinds of candidates; their shadow rays' hit and valid counts and
    the visible fraction.

    With glass in ``ray_scene`` a ray through panes counts as their luminance-weighted
    transmittance (:meth:`radiosity.rays.RayScene.luminous_transmittance`), so the
    hits are fractional and a link through a pane is partly visible (docs/glass.md).
    """
    m = len(pr)
    var = np.ones(m) if var is None else var
    buffers = _RayBuffers() if buffers is None else buffers
    settle = np.zeros(m, np.bool_) if settle is None else settle
    cl_atomic = np.zeros(len(h.cl_first), np.bool_) if cl_atomic is None else cl_atomic
    promoted = np.zeros(m, np.bool_) if promoted is None else promoted
    if cl_plane is None:
        cl_plane = np.full((len(h.cl_first), 4), np.nan)
    glass = bool(getattr(ray_scene, "has_glass", False))
    hits = np.zeros(m, np.float64 if glass else np.int32)
    valid = np.zeros(m, np.int32)
    step = max(1, RAY_BATCH // n_rays)
    for a in range(0, m, step):
        b = min(m, a + step)
        org, dirs, tfar, owner = buffers.get((b - a) * n_rays)
        # the slice's draws are numbered as in one call: seeds per candidate index
        _prepare(pr[a:b], ps[a:b], h.corners, h.is_quad, h.area, h.normal, h.centroid, h.cl_lo,
                 h.cl_hi, h.cl_first, h.cl_last, h.root_cumarea, n_rays, eps, seed,
                 need_F, split_close, settle[a:b], cl_atomic, min_area, cl_plane, F[a:b],
                 var[a:b],
                 kind[a:b],
                 promoted[a:b], org, dirs, tfar, a)
        n = _compact(kind[a:b], org, dirs, tfar, n_rays, org, dirs, tfar, owner)  # k <= j
        if n and glass:
            through = ray_scene.luminous_transmittance(org[:n], dirs[:n], tfar[:n])
            links.rays += n
            _tally_through(owner[:n], through, hits[a:b], valid[a:b])
        elif n:
            blocked = ray_scene.occluded32(org[:n], dirs[:n], tfar[:n])
            links.rays += n
            _tally(owner[:n], blocked, b - a, hits[a:b], valid[a:b])
    frac = hits / np.maximum(valid, 1)
    return hits, valid, frac


def refine_links(h: Hierarchy, links: Links, pr, ps, B, Q, ray_scene, *, epsilon_power: float,
                 min_area: float, n_rays: int = 4, seed: int = 0, max_links: int | None = None,
                 eps: float | None = None, direct=None, tick=None):
    """Refine candidate links ``(pr[i] <- ps[i])`` until each is accepted or dropped.

    Parameters
    ----------
    h : Hierarchy
        Grows as elements are split.
    links : Links
        Accepted links are appended.
    pr, ps : (N,) int64
        Receivers and sources: element id, or ``-(cluster + 1)``.
    B : (cap, 3) float64
        Current radiosity of every element (internal ones: area means), W m^-2.
    Q : (C, 6, 3) float64
        Current directional exitance of the clusters.
    ray_scene : radiosity.rays.RayScene
    epsilon_power : float
        Accept a link once its estimated transfer is at most this, W (luminance).
    min_area : float
        Elements are not split below this area, scene units^2.
    n_rays : int
        Shadow rays per candidate.
    seed : int
    max_links : int, optional
        Stop splitting (accept what is pending) once this many links exist.
    direct : callable, optional
        ``direct(lo, hi)`` fills ``h.direct`` of the new elements ``lo .. hi - 1``
        (a scene with point, spot or directional lights); their ``B`` then starts
        from their parent's plus ``rho`` times the difference of direct light.
    tick : callable, optional
        ``tick(links_made, elements, pending)`` before each batch; True stops the
        splitting as a spent ``max_links`` does (a time limit), but for clusters
        too close to be linked as points (a cluster linked to itself lights nothing).

    Returns
    -------
    B : (cap', 3) float64
        ``B`` extended to new elements (a child starts with its parent's value).
    capped : bool
        Whether ``max_links`` stopped the refinement.
    """
    eps = ray_scene.eps if eps is None else eps
    capped = timed = False
    rnd = 0
    acc = [[links.recv], [links.src], [links.coef], [links.c_recv], [links.c_src],
           [links.c_coef], [links.c_dir], [links.g_recv], [links.g_src], [links.g_coef],
           [links.g_dir]]
    cl_rho = cluster_reflectance(h.reflectance, h.surface, LUMINANCE, h.cl_first, h.cl_last,
                                 h.cl_left, h.cl_right)
    buffers = _RayBuffers()
    n_links = links.n
    # a cluster of less area than an element may be split to is one element (many
    # small parts: a chair's thousand triangles far below the floor on element size
    # take their light together, by their own normals, and never pair one by one)
    cl_atomic = h.cl_area < 4.0 * min_area
    # which clusters are flat: a wall's own triangles neither light it nor straddle it
    cl_plane = cluster_planes(h.normal, h.centroid, h.cl_first, h.cl_last, h.cl_left,
                              h.cl_right, eps)
    peak, cl_peak = node_peaks(B, LUMINANCE, h.n, h.child, h.cl_first, h.cl_last, h.cl_left,
                               h.cl_right)
    leaf = h.cl_left < 0
    fan = max(4, int(np.max((h.cl_last - h.cl_first)[leaf])))   # new candidates per split
    # a stack of candidate batches, at most CHUNK each: memory stays bounded by
    # the links made, not by how wide the refinement fans out
    # (int32 while they wait: half the memory of a wide fan-out)
    work = [(np.asarray(pr, np.int32), np.asarray(ps, np.int32))]
    pending = len(pr)
    while work:
        pr, ps = work.pop()
        # under a link budget, batches small enough that one batch's children
        # cannot overshoot it: pending candidates all become links once it is met
        chunk = CHUNK
        if max_links is not None and not capped:
            chunk = max(64, min(CHUNK, (max_links - n_links - pending) // fan))
        if len(pr) > chunk:
            work.append((pr[chunk:], ps[chunk:]))
            pr, ps = pr[:chunk], ps[:chunk]
        pending -= len(pr)
        pr, ps = pr.astype(np.int64), ps.astype(np.int64)
        rnd += 1
        m = len(pr)
        F = np.zeros(m)
        kind = np.zeros(m, np.int8)
        var = np.ones(m)
        if max_links is not None and n_links + pending + len(pr) >= max_links:
            capped = True
        if tick is not None and not capped and tick(n_links, h.n, pending + len(pr)):
            capped = timed = True
        # past the time limit, clusters too close to be linked as points are still split
        # (a cluster linked to itself lights nothing)
        split_close = not capped or timed
        # what each candidate can carry at most, whatever its geometry: a pair too close
        # for its point estimate is not split for its closeness when that is within
        # the tolerance (touching and interpenetrating parts, clutter on a floor)
        bound = np.empty(m)
        _flux_bounds(pr, ps, h.area, h.surface, h.reflectance, LUMINANCE, h.cl_area, cl_rho, B,
                     Q, peak, cl_peak, bound)
        promoted = np.zeros(m, np.bool_)
        hits, valid, frac = _trace(h, pr, ps, ray_scene, n_rays, eps, seed * 7919 + rnd, F, kind,
                                   links, split_close=split_close, var=var,
                                   buffers=buffers, settle=bound <= epsilon_power,
                                   cl_atomic=cl_atomic, promoted=promoted,
                                   min_area=min_area if split_close else np.inf,
                                   cl_plane=cl_plane)
        # a second look at the wholly blocked that would be dropped for it. Dropping
        # a candidate of unoccluded transfer T when its n rays all miss loses
        # T V (1 - V)^n, at most T / (e n): four times the rays up to epsilon,
        # sixteen times up to 10 epsilon, 32 times up to 100 epsilon (beyond,
        # they are split anyway), so no drop risks more than ~epsilon / 4
        for lo, hi, more in ((0.0, 1.0, 4), (1.0, 10.0, 16), (10.0, DROP_FACTOR, 32)):
            again = np.flatnonzero(_small_and_blocked(
                pr, ps, F, kind, hits, valid, h.area, h.surface, h.centroid, h.normal, h.cl_lo,
                h.cl_hi, h.cl_proj, cl_rho, B, Q, h.reflectance, LUMINANCE, lo * epsilon_power,
                hi * epsilon_power))
            if len(again):
                F2 = F[again]
                k2 = np.ones(len(again), np.int8)
                h2, v2, f2 = _trace(h, pr[again], ps[again], ray_scene, more * n_rays, eps,
                                    seed * 7919 + rnd + 104729 * more, F2, k2, links,
                                    need_F=False, buffers=buffers)
                hits[again], valid[again], frac[again] = h2, v2, f2
        again = np.flatnonzero(_judged_by_spread(
            pr, ps, F, var, kind, hits, valid, h.area, h.surface, h.centroid, h.normal, h.cl_lo,
            h.cl_hi, h.cl_proj, cl_rho, B, Q, h.reflectance, LUMINANCE, epsilon_power))
        if len(again) and not capped:
            h2, v2, f2 = _trace(h, pr[again], ps[again], ray_scene, CONFIRM * n_rays, eps,
                                seed * 7919 + rnd + 331337, F[again], np.ones(len(again), np.int8),
                                links, need_F=False, buffers=buffers)
            hits[again] += h2
            valid[again] += v2
            frac[again] = hits[again] / np.maximum(valid[again], 1)
        if capped:
            min_area_now, eps_now = np.inf, np.inf        # accept everything pending
        else:
            min_area_now, eps_now = min_area, epsilon_power
        h.reserve(4 * m)
        if len(B) < h.capacity:
            B = np.concatenate([B, np.zeros((h.capacity - len(B), 3))])
        out_r = np.empty(m, np.int32)
        out_s = np.empty(m, np.int32)
        out_coef = np.empty(m, np.float32)
        out_cr = np.empty(m, np.int32)
        out_cs = np.empty(m, np.int32)
        out_ccoef = np.empty(m, np.float32)
        out_cdir = np.empty((m, 3), np.float32)
        out_gr = np.empty(m, np.int32)
        out_gs = np.empty(m, np.int32)
        out_gcoef = np.empty(m, np.float32)
        out_gdir = np.empty((m, 3), np.float32)
        out_F, out_cF = np.empty(m), np.empty(m)
        out_part, out_cpart = np.empty(m, np.bool_), np.empty(m, np.bool_)
        new_r = np.empty(m * fan, np.int64)
        new_s = np.empty(m * fan, np.int64)
        n0 = h.n
        arrays = (h.corners, h.is_quad, h.area, h.normal, h.centroid, h.parent, h.child, h.surface)
        n_l, n_c, n_g, n_new, h.n = _decide(
            pr, ps, F, kind, hits, valid, frac, arrays, h.n, h.cl_left, h.cl_right, h.cl_first,
            h.cl_last, h.cl_lo, h.cl_hi, h.cl_area, h.cl_proj, cl_rho, var, B, Q, h.reflectance,
            LUMINANCE, eps_now, min_area_now, cl_atomic, promoted, bound, out_r, out_s, out_coef,
            out_cr, out_cs, out_ccoef, out_cdir, out_gr, out_gs, out_gcoef, out_gdir, new_r, new_s, out_F, out_part, out_cF,
            out_cpart)
        # more rays where they disagree: a partly visible link's fraction from
        # four times more rays (it was accepted as small, but a shadow's edge
        # is made of many of them)
        for rr, ss, cc, FF, part, is_cluster in (
                (out_r[:n_l], out_s[:n_l], out_coef[:n_l], out_F[:n_l], out_part[:n_l], False),
                (out_cr[:n_c], out_cs[:n_c], out_ccoef[:n_c], out_cF[:n_c], out_cpart[:n_c], True)):
            idx = np.flatnonzero(part)
            if len(idx) == 0:
                continue
            src = -(ss[idx].astype(np.int64) + 1) if is_cluster else ss[idx].astype(np.int64)
            Fi = FF[idx].copy()
            h3, v3, f3 = _trace(h, rr[idx].astype(np.int64), src, ray_scene, 4 * n_rays, eps,
                                seed * 7919 + rnd + 224737, Fi, np.ones(len(idx), np.int8),
                                links, need_F=False, buffers=buffers)
            v1 = n_rays
            V1 = cc[idx] / np.maximum(FF[idx], 1e-300)
            V = np.where(v3 > 0, (V1 * v1 + f3 * v3) / (v1 + v3), V1)
            cc[idx] = FF[idx] * V
        # new children start from their parent's radiosity (for the oracle's next look)
        if len(peak) < len(B):
            peak = np.concatenate([peak, np.zeros(len(B) - len(peak))])
        if h.n > n0:
            B[n0:h.n] = B[h.parent[n0:h.n]]
            if direct is not None:
                # and their own direct light in place of their parent's
                direct(n0, h.n)
                up = h.parent[n0:h.n]
                B[n0:h.n] += h.reflectance[h.surface[n0:h.n]] * (h.direct[n0:h.n] - h.direct[up])
            peak[n0:h.n] = np.maximum(peak[h.parent[n0:h.n]], B[n0:h.n] @ LUMINANCE)
        for lst, arr, k in zip(acc, (out_r, out_s, out_coef, out_cr, out_cs, out_ccoef, out_cdir,
                                     out_gr, out_gs, out_gcoef, out_gdir),
                               (n_l, n_l, n_l, n_c, n_c, n_c, n_c, n_g, n_g, n_g, n_g)):
            lst.append(arr[:k].copy())
        n_links += n_l + n_c + n_g
        if n_new:
            work.append((new_r[:n_new].astype(np.int32), new_s[:n_new].astype(np.int32)))
            pending += n_new
    (links.recv, links.src, links.coef, links.c_recv, links.c_src, links.c_coef, links.c_dir,
     links.g_recv, links.g_src, links.g_coef, links.g_dir) = (np.concatenate(x) for x in acc)
    return B, capped
