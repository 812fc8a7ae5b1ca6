"""Energy closure of hierarchical radiosity's links: each leaf sends what it sees.

A gather over links conserves energy only if the light a leaf sends is all
received: summed over every link whose source holds the leaf (the leaf, its
ancestors, the clusters around it), the receivers' area times the link's
coefficient, per unit of the leaf's radiosity, must equal the leaf's area
times the fraction of its hemisphere that meets the front of a surface. The
links' form factors are estimated at the *receiver* (point-to-polygon at a few
of its points, or cluster points), each at the level it was accepted at, so a
leaf's sum is off by its quadrature and level errors: -13% to +51% per leaf in
a closed box at ``epsilon = 1e-4``, and a closed box lit by its ceiling
absorbed 0.7-2.0% more than it emitted, because the leaves that over-send are
the bright ones near the emitter's edges.

Closure weighs each leaf's outgoing light instead (a source closure): with
``w_e`` the leaf's sum above (the adjoint of one gather, :func:`sent_fraction`)
and ``f_e`` the fraction of its cosine-weighted hemisphere that meets a
surface's front (:func:`seen_fraction`, by rays: 1 in a closed room, exactly),
the gather takes ``k_e B_e`` as the leaf's exitance, ``k_e = f_e / w_e``.
Then the power received by all is ``sum_e f_e A_e B_e``, which in a closed
scene is all that leaves the surfaces, so absorbed = emitted to the sweeps'
tolerance, whatever the links' tolerance. The radiosity a leaf shows is its
own ``B``; only what it sends is scaled.

What it trades: ``LEAF_RAYS`` rays per leaf on average (each leaf once,
unless a later pass finds it deserves four times more; a few percent of the
links' rays, which are several per link and there are tens of links per
leaf), dealt in proportion to the leaves' power ``A B``: the error of a
leaf's seen fraction costs energy in proportion to what it sends, so a sun
patch under a skylight gets its thousands of rays and a dim corner four (16
rays each: 0.3% of energy astray under a skylight at the defaults; dealt by
power, at least ``MIN_BUDGET`` in all: within 0.1%). A test per root element instead would cost
less but decide wrongly for a root that sees a small opening (64 rays miss a
3% one 14% of the time, and its leaves would all count as closed: +0.3% of
energy in a room under a skylight). ``k`` is kept within
``[1 / K_BOUND, K_BOUND]`` (a leaf whose links were dropped as negligible keeps
its few, rather than sending through them many times its light), and a leaf
whose rays meet a glass pane first keeps ``k = 1`` (what crosses a pane is
counted by the links beyond it, which a ray that stops at the pane does not
see).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import njit

__all__ = ["sent_fraction", "seen_fraction", "SourceClosure", "source_factors", "deal_rays",
           "closure_factors", "LEAF_RAYS", "K_BOUND"]

#: Rays per leaf on average, dealt in proportion to the leaves' power (stratified
#: over the leaf and the hemisphere).
LEAF_RAYS = 16

#: Fewest and most rays of one leaf.
MIN_RAYS, MAX_RAYS = 4, 1 << 16

#: Rays of one closure pass at least, however few the leaves.
MIN_BUDGET = 1 << 20

#: The source closure factor is kept within [1 / K_BOUND, K_BOUND].
K_BOUND = 2.0


@njit
def _add_axes(WQ, c, a, wx, wy, wz):
    """Adds weight ``a`` along direction w to cluster c's six axis exitances (+x, -x, +y,
    -y, +z, -z: each axis takes the part of w that points its way)."""
    if wx > 0:
        WQ[c, 0] += a * wx
    else:
        WQ[c, 1] -= a * wx
    if wy > 0:
        WQ[c, 2] += a * wy
    else:
        WQ[c, 3] -= a * wy
    if wz > 0:
        WQ[c, 4] += a * wz
    else:
        WQ[c, 5] -= a * wz


@njit
def _adjoint(n, recv, src, coef, c_recv, c_src, c_coef, c_dir, g_recv, g_src, g_coef, g_dir,
             area, normal, parent, cl_first, cl_last, cl_left, cl_parent, cl_proj, n_roots, W, WQ):
    """The adjoint of one gather: ``W[e]`` the power received by all receivers per unit
    radiosity of element e (its own links, then down from its ancestors and clusters),
    W (scene units^2). ``WQ`` (C, 6) the same per unit of a cluster's axis exitance."""
    W[:n] = 0.0
    WQ[:] = 0.0
    for i in range(len(recv)):
        W[src[i]] += area[recv[i]] * coef[i]
    for i in range(len(c_recv)):
        a = area[c_recv[i]] * c_coef[i]
        c = c_src[i]
        wx, wy, wz = c_dir[i, 0], c_dir[i, 1], c_dir[i, 2]
        _add_axes(WQ, c, a, wx, wy, wz)
    for i in range(len(g_recv)):
        c, s, f = g_recv[i], g_src[i], g_coef[i]
        wx, wy, wz = g_dir[i, 0], g_dir[i, 1], g_dir[i, 2]
        # what the receiving cluster's contents take of a unit irradiance along -w
        proj = (max(0.0, -wx) * cl_proj[c, 0] + max(0.0, wx) * cl_proj[c, 1]
                + max(0.0, -wy) * cl_proj[c, 2] + max(0.0, wy) * cl_proj[c, 3]
                + max(0.0, -wz) * cl_proj[c, 4] + max(0.0, wz) * cl_proj[c, 5])
        a = f * proj
        if s >= 0:
            W[s] += a * area[s] * max(0.0, normal[s, 0] * wx + normal[s, 1] * wy
                                      + normal[s, 2] * wz)
        else:
            q = -s - 1
            _add_axes(WQ, q, a, wx, wy, wz)
    # a cluster's exitance is the sum of its children's: their weight is their parent's
    for c in range(1, len(cl_first)):
        p = cl_parent[c]
        for k in range(6):
            WQ[c, k] += WQ[p, k]
    for c in range(len(cl_first)):
        if cl_left[c] < 0:
            for e in range(cl_first[c], cl_last[c]):
                for d in range(3):
                    W[e] += WQ[c, 2 * d] * area[e] * max(0.0, normal[e, d])
                    W[e] += WQ[c, 2 * d + 1] * area[e] * max(0.0, -normal[e, d])
    # an element's radiosity is its children's area mean: each takes its area's share
    for e in range(n_roots, n):          # parents before children
        p = parent[e]
        W[e] += W[p] * area[e] / area[p]


def sent_fraction(h, links) -> np.ndarray:
    """(n,) the fraction of each element's light (B A) that the links deliver to receivers.

    For a leaf: every link whose source holds it, weighed as the gather weighs it.
    In a closed scene of exact links it is 1 for every leaf.
    """
    n = h.n
    W = np.zeros(n)
    WQ = np.zeros((len(h.cl_first), 6))
    _adjoint(n, links.recv, links.src, links.coef, links.c_recv, links.c_src, links.c_coef,
             links.c_dir, links.g_recv, links.g_src, links.g_coef, links.g_dir, h.area, h.normal,
             h.parent, h.cl_first, h.cl_last, h.cl_left, h.cl_parent, h.cl_proj, h.n_roots, W, WQ)
    return W / np.maximum(h.area[:n], 1e-300)


@njit
def _hemisphere_rays(corners, is_quad, normal, elements, m, seed, eps, org, dirs):
    """``m * m`` rays per element: points stratified over the element, cosine-weighted
    directions (Malley) stratified over the hemisphere, the two strata paired by a
    per-element shuffle so that neither follows the other."""
    for idx in range(len(elements)):
        e = elements[idx]
        nx, ny, nz = normal[e, 0], normal[e, 1], normal[e, 2]
        # a tangent frame
        if abs(nx) < 0.9:
            tx, ty, tz = 0.0, nz, -ny
        else:
            tx, ty, tz = -nz, 0.0, nx
        inv = 1.0 / math.sqrt(tx * tx + ty * ty + tz * tz)
        tx, ty, tz = tx * inv, ty * inv, tz * inv
        bx, by, bz = ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx
        state = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(e + 1)
        perm = np.arange(m * m)
        for k in range(m * m - 1, 0, -1):
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            j = int((state >> np.uint64(33)) % np.uint64(k + 1))
            perm[k], perm[j] = perm[j], perm[k]
        for k in range(m * m):
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            r1 = float(state >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            r2 = float(state >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            r3 = float(state >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            r4 = float(state >> np.uint64(11)) * (1.0 / 9007199254740992.0)
            u, v = (k % m + r1) / m, (k // m + r2) / m
            if is_quad[e]:
                w0, w1, w2, w3 = (1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v
            else:
                su = math.sqrt(u)
                w0, w1, w2, w3 = 1 - su, su * (1 - v), su * v, 0.0
            j = idx * m * m + k
            for d in range(3):
                p = (w0 * corners[e, 0, d] + w1 * corners[e, 1, d] + w2 * corners[e, 2, d]
                     + w3 * corners[e, 3, d])
                org[j, d] = p + eps * normal[e, d]
            q = perm[k]
            a, b = (q % m + r3) / m, (q // m + r4) / m
            rad, phi = math.sqrt(a), 2.0 * math.pi * b
            x, y, z = rad * math.cos(phi), rad * math.sin(phi), math.sqrt(max(0.0, 1.0 - a))
            dirs[j, 0] = x * tx + y * bx + z * nx
            dirs[j, 1] = x * ty + y * by + z * ny
            dirs[j, 2] = x * tz + y * bz + z * nz


#: Rays traced per batch (bounds the temporary arrays).
_BATCH = 1 << 20


def seen_fraction(h, elements, ray_scene, rays: int, seed: int = 0):
    """The fraction of each element's cosine-weighted hemisphere that meets a surface's front.

    Parameters
    ----------
    h : Hierarchy
    elements : (N,) int64
    ray_scene : RayScene
        Over the root elements (glass included).
    rays : int
        Per element, rounded down to a square, at least 1.
    seed : int

    Returns
    -------
    seen : (N,) float64
        In [0, 1]: rays whose first hit is a front face, over all.
    glass : (N,) bool
        Whether a ray's first hit was a glass pane.
    """
    elements = np.asarray(elements, np.int64)
    m = max(1, math.isqrt(int(rays)))
    seen = np.zeros(len(elements))
    glass = np.zeros(len(elements), bool)
    panes = getattr(ray_scene, "glass_cells", None)
    step = max(1, _BATCH // (m * m))
    for a in range(0, len(elements), step):
        el = elements[a:a + step]
        org = np.empty((len(el) * m * m, 3))
        dirs = np.empty_like(org)
        _hemisphere_rays(h.corners, h.is_quad, h.normal, el, m, seed, ray_scene.eps, org, dirs)
        cell, _, front = ray_scene.intersect(org, dirs)
        seen[a:a + len(el)] = front.reshape(len(el), m * m).mean(axis=1)
        if panes is not None:
            hit = cell >= 0
            on = np.zeros(len(cell), bool)
            on[hit] = panes[cell[hit]]
            glass[a:a + len(el)] = on.reshape(len(el), m * m).any(axis=1)
    return seen, glass


class SourceClosure:
    """The per-leaf source closure factors ``k`` of a hierarchy's links (module notes).

    The rays' answers are kept per element id (an element's geometry never
    changes), so a later refinement pass traces only its new leaves.
    """

    def __init__(self, h, ray_scene, seed: int = 0):
        self.h, self.ray_scene, self.seed = h, ray_scene, seed
        self.seen = np.full(0, np.nan)
        self.glass = np.zeros(0, bool)
        self.used = np.zeros(0, np.int64)
        self.rays = 0

    def factors(self, links, B) -> np.ndarray:
        """(n,) ``k`` per element (1 for internal elements, which send nothing of their own),
        the rays dealt by ``B`` (cap, 3), the current radiosity."""
        h = self.h
        n = h.n
        if len(self.seen) < n:
            grow = n - len(self.seen)
            self.seen = np.concatenate([self.seen, np.full(grow, np.nan)])
            self.glass = np.concatenate([self.glass, np.zeros(grow, bool)])
            self.used = np.concatenate([self.used, np.zeros(grow, np.int64)])
        leaves = h.leaves()
        want = deal_rays(h.area[leaves] * (B[leaves] @ _LUM), max(LEAF_RAYS * len(leaves), MIN_BUDGET))
        # a leaf is traced again only when it now deserves four times its rays
        todo = np.isnan(self.seen[leaves]) | (want >= 4 * self.used[leaves])
        for m2 in np.unique(want[todo]):
            el = leaves[todo & (want == m2)]
            self.seen[el], self.glass[el] = seen_fraction(h, el, self.ray_scene, int(m2),
                                                          self.seed)
            self.used[el] = m2
            self.rays += len(el) * int(m2)
        f, skip = self.seen[leaves], self.glass[leaves]
        w = sent_fraction(h, links)[leaves]
        k = np.ones(n)
        k[leaves] = closure_factors(w, f, skip)
        return k


def source_factors(h, links, B, ray_scene, seed: int = 0) -> np.ndarray:
    """(n,) :class:`SourceClosure` factors of ``links`` for radiosity ``B``, computed once."""
    return SourceClosure(h, ray_scene, seed).factors(links, B)


def closure_factors(w, f, skip) -> np.ndarray:
    """Closure factors ``k = f / w`` (N,) of leaves that send ``w`` and see ``f``, within
    [1 / K_BOUND, K_BOUND]; ``skip`` (glass) and ``w = 0`` leaves keep 1.

    The rays' noise is left in (a leaf of ``f = 0.2`` is off by 2% at 4096 rays):
    unbiased, it averages out over the many leaves a receiver gathers from, while a
    bias of the links' sums, which does not, is corrected however small it is (a
    test of significance per leaf, tried, kept a room under a skylight 0.37% over:
    the links' bias is small per leaf and the same sign on all).
    """
    w, f = np.asarray(w, np.float64), np.asarray(f, np.float64)
    ok = (w > 0) & ~np.asarray(skip, bool)
    k = np.ones(len(w))
    k[ok] = np.clip(f[ok] / w[ok], 1.0 / K_BOUND, K_BOUND)
    return k


#: Rec. 709 luminance, how the rays are dealt among the channels.
_LUM = np.array([0.2126, 0.7152, 0.0722])


def deal_rays(power, budget: int) -> np.ndarray:
    """Rays per leaf, (N,) int64 squares in [MIN_RAYS, MAX_RAYS]: ``budget`` in proportion
    to each leaf's power ``A B`` (N,), where an error of its seen fraction weighs."""
    power = np.maximum(np.asarray(power, np.float64), 0.0)
    total = power.sum()
    share = power / total if total > 0 else np.full(len(power), 1.0 / max(len(power), 1))
    n = np.clip(share * budget, MIN_RAYS, MAX_RAYS)
    m = np.maximum(np.floor(np.sqrt(n)).astype(np.int64), 1)
    return m * m
