"""Hierarchical radiosity's solve: gather over links, push-pull, alternating with refinement.

One *sweep* gathers every link's transfer into its receiver (``G_r += coef
B_s``; a cluster source by its directional exitance towards the receiver; a
receiving cluster per axis direction, pushed down its tree and taken by each
root element's normal), pushes each element's gathered irradiance down to the
leaves (a leaf's radiosity is ``E + rho (G_leaf + sum of its ancestors' G)``),
and pulls area means back up, to internal elements and clusters (Hanrahan,
Salzman & Aupperle 1991). Sweeps repeat until the leaves change by less than ``tol``.

The outer loop is multigridding: refine the links against the current
radiosity (the first time against emission alone), solve, refine again, until
a refinement adds nothing or the passes run out (Cohen & Wallace 1993, 7.4).

Point, spot and directional lights (:mod:`radiosity.lights`) have no area and
so no links. Each element's direct irradiance ``H`` from them is computed when
the element is made (the 3 x 3 quadrature and shadow rays of
:mod:`radiosity.formfactors.direct_light`) and is a fixed source term of the
gather, ``B = E + rho (H + gathered)``; an internal element's ``H`` is the area
mean of its children's, as its radiosity is. The lights' power joins the
emitters' in the links' tolerance, and the light an element reflects of them
is part of its radiosity, so links from it refine by the usual oracle. An
element whose direct light varies across it (a shadow's edge, a light close
by) by more than the tolerance allows is split: while ``rho`` times the spread
of its quadrature points times its area exceeds the tolerance, down to the
minimum area (an adaptive discontinuity meshing for point lights).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..formfactors.hierarchical import (LUMINANCE, Links, candidate_arrays, cluster_reflectance,
                                        directional_exitance, link_transfer, node_exitance,
                                        refine_links)
from ..formfactors.closure import SourceClosure
from .hierarchical_progress import Reporter
from ..formfactors.direct_light import cell_irradiance, cell_irradiance_spread
from ..formfactors.sky_light import sky_cell_irradiance
from ..errors import RadiosityError
from ..jit import njit
from ..lights import DirectionalLight, light_power
from ..lights.sky import Sky
from ..meshing.hierarchy import Hierarchy, subdivide_all

__all__ = ["HierarchicalSolution", "solve_hierarchical", "sweep", "solve_on_links",
           "lights_direct"]


@njit
def _pull_elements(n, B, area, child):
    """Internal elements' radiosity: the area mean of their four children (children first)."""
    for e in range(n - 1, -1, -1):
        c = child[e]
        if c >= 0:
            for ch in range(3):
                B[e, ch] = (area[c] * B[c, ch] + area[c + 1] * B[c + 1, ch]
                            + area[c + 2] * B[c + 2, ch] + area[c + 3] * B[c + 3, ch]) / area[e]


@njit
def _pull_clusters(B, area, normal, cl_first, cl_last, cl_left, cl_right, Q):
    for c in range(len(cl_first) - 1, -1, -1):
        if cl_left[c] < 0:
            Q[c] = 0.0
            for e in range(cl_first[c], cl_last[c]):
                for d in range(3):
                    wp = area[e] * max(0.0, normal[e, d])
                    wm = area[e] * max(0.0, -normal[e, d])
                    for ch in range(3):
                        Q[c, 2 * d, ch] += wp * B[e, ch]
                        Q[c, 2 * d + 1, ch] += wm * B[e, ch]
        else:
            Q[c] = Q[cl_left[c]] + Q[cl_right[c]]


@njit
def _sweep(n, recv, src, coef, c_recv, c_src, c_coef, c_dir, g_recv, g_src, g_coef, g_dir, B, Q,
           area, parent, child, surface, refl, emis, G, down, P, cl_first, cl_last, cl_left,
           cl_right, cl_parent, normal, H, S, K):
    """One gather + push-pull; returns the largest change of a leaf's radiosity and the
    largest reflected radiosity (B - E) of a leaf, the scale the change is judged by.

    The links gather from ``S``, what the elements send: ``B`` itself when ``K`` is
    empty, else each leaf's ``K B`` (its source closure,
    :mod:`radiosity.formfactors.closure`), pulled up as ``B`` is; ``Q`` is ``S``'s."""
    G[:n] = 0.0
    for i in range(len(recv)):
        r, s, f = recv[i], src[i], coef[i]
        for ch in range(3):
            G[r, ch] += f * S[s, ch]
    for i in range(len(c_recv)):
        r, c, f = c_recv[i], c_src[i], c_coef[i]
        wx, wy, wz = c_dir[i, 0], c_dir[i, 1], c_dir[i, 2]
        for ch in range(3):
            G[r, ch] += f * directional_exitance(Q, c, wx, wy, wz, ch)
    # a receiving cluster gathers irradiance per axis direction (towards the
    # source, -w), the mirror of a source cluster's exitance; its contents take
    # it by their own normals
    P[:] = 0.0
    for i in range(len(g_recv)):
        c, s, f = g_recv[i], g_src[i], g_coef[i]
        wx, wy, wz = g_dir[i, 0], g_dir[i, 1], g_dir[i, 2]
        for ch in range(3):
            x = f * node_exitance(S, Q, area, normal, s, wx, wy, wz, ch)
            P[c, 0, ch] += x * max(0.0, -wx)
            P[c, 1, ch] += x * max(0.0, wx)
            P[c, 2, ch] += x * max(0.0, -wy)
            P[c, 3, ch] += x * max(0.0, wy)
            P[c, 4, ch] += x * max(0.0, -wz)
            P[c, 5, ch] += x * max(0.0, wz)
    if len(g_recv):
        for c in range(1, len(cl_first)):      # parents before children
            P[c] += P[cl_parent[c]]
        for c in range(len(cl_first)):
            if cl_left[c] < 0:
                for e in range(cl_first[c], cl_last[c]):
                    for ch in range(3):
                        G[e, ch] += directional_exitance(P, c, normal[e, 0], normal[e, 1],
                                                         normal[e, 2], ch)
    change = 0.0
    reflected = 0.0
    for e in range(n):            # parents before children
        p = parent[e]
        for ch in range(3):
            down[e, ch] = 0.0 if p < 0 else down[p, ch] + G[p, ch]
        if child[e] < 0:
            sf = surface[e]
            for ch in range(3):
                b = emis[sf, ch] + refl[sf, ch] * (G[e, ch] + down[e, ch] + H[e, ch])
                change = max(change, abs(b - B[e, ch]))
                reflected = max(reflected, b - emis[sf, ch])
                B[e, ch] = b
    _pull_elements(n, B, area, child)
    if len(K):
        _send(n, B, K, child, S)
        _pull_elements(n, S, area, child)
    _pull_clusters(S, area, normal, cl_first, cl_last, cl_left, cl_right, Q)
    return change, reflected


@njit
def _send(n, B, K, child, S):
    """What the leaves send: ``K B`` (internal elements: pulled afterwards)."""
    for e in range(n):
        if child[e] < 0:
            for ch in range(3):
                S[e, ch] = K[e] * B[e, ch]


def sweep(h: Hierarchy, links: Links, B, Q, G=None, down=None, K=None,
          S=None) -> tuple[float, float]:
    """One gather and push-pull in place: the largest leaf change and the largest
    reflected leaf radiosity, W m^-2. A leaf's direct irradiance ``h.direct`` (lights)
    is a fixed source: ``B = E + rho (H + gathered)``. With ``K`` (n,) the links
    gather ``S`` (n, 3), each leaf's ``K B`` (source closure, kept in ``S`` between
    sweeps; ``Q`` is then ``S``'s exitance)."""
    n = h.n
    G = np.zeros((n, 3)) if G is None else G
    down = np.zeros((n, 3)) if down is None else down
    H = h.direct if h.direct is not None else np.zeros((n, 3))
    P = np.zeros_like(Q)
    if K is None:
        K, S = np.zeros(0), B
    return _sweep(n, links.recv, links.src, links.coef, links.c_recv, links.c_src, links.c_coef,
                  links.c_dir, links.g_recv, links.g_src, links.g_coef, links.g_dir, B, Q,
                  h.area, h.parent, h.child, h.surface, h.reflectance, h.emission, G, down, P,
                  h.cl_first, h.cl_last, h.cl_left, h.cl_right, h.cl_parent, h.normal, H, S, K)


@njit
def _initial(n, B, area, parent, child, surface, emis, refl, ambient, H):
    for e in range(n):
        if child[e] < 0:
            B[e] = emis[surface[e]] + refl[surface[e]] * (ambient + H[e])
    _pull_elements(n, B, area, child)


class _Direct:
    """The lights' direct irradiance at the hierarchy's elements, as they are made.

    ``direct(lo, hi)`` fills ``h.direct`` (the area mean over the element, by
    :func:`radiosity.formfactors.direct_light.cell_irradiance_spread`) and
    ``h.direct_spread`` (the luminance of rho x its spread over the quadrature
    points) of elements ``lo .. hi - 1``; ``points`` counts the quadrature
    points traced, each one shadow ray per light that faces it.

    A sky (:class:`radiosity.lights.sky.Sky`) adds its area-mean irradiance
    through the openings, as for the other methods
    (:func:`radiosity.formfactors.sky_light.sky_cell_irradiance`: ``Sky.rays``
    stratified directions per element, shared among its points), and its sun is
    a directional light. The sky's part has no spread (a point's few directions
    would make noise of it and split everything): where its light varies, the
    links' refinement, driven by the radiosity it makes, splits.
    """

    def __init__(self, h: Hierarchy, lights, rays, samples: int = 3):
        self.h, self.lights, self.rays, self.samples = h, tuple(lights), rays, samples
        self.skies = tuple(x for x in self.lights if isinstance(x, Sky))
        self.punctual = tuple(x for x in self.lights if not isinstance(x, Sky)) + tuple(
            x.sun_light() for x in self.skies if x.sun is not None)
        self.points = 0
        h.enable_direct()

    def __call__(self, lo: int, hi: int) -> None:
        h = self.h
        if hi <= lo:
            return
        vertices, cells = h.cells(lo, hi)
        mean, spread = cell_irradiance_spread(vertices, cells, h.normal[lo:hi], self.punctual,
                                              self.rays, samples=self.samples)
        for sky in self.skies:          # its sun is among the punctual lights
            mean = mean + sky_cell_irradiance(vertices, cells, h.normal[lo:hi], sky,
                                              self.rays, samples=self.samples)
        h.direct[lo:hi] = mean
        h.direct_spread[lo:hi] = (h.reflectance[h.surface[lo:hi]] * spread) @ LUMINANCE
        self.points += (hi - lo) * self.samples ** 2

    def resample(self, elements, samples: int = 8) -> None:
        """The mean direct light of ``elements`` again, on ``samples x samples`` points:
        leaves across a shadow's edge that the minimum area keeps from splitting,
        whose 3 x 3 points would count a third of them lit or dark at a time (a sun
        patch's edges: -0.13% of its power at the defaults, grid-aligned)."""
        h = self.h
        elements = np.asarray(elements, np.int64)
        if len(elements) == 0:
            return
        corners = h.corners[elements]
        cells = np.arange(4 * len(elements)).reshape(-1, 4)
        cells[~h.is_quad[elements], 3] = -1
        h.direct[elements] = cell_irradiance(corners.reshape(-1, 3), cells, h.normal[elements],
                                             self.lights, self.rays, samples=samples)
        self.points += len(elements) * samples ** 2

    def power(self) -> np.ndarray:
        """(3,) W: the point and spot lights' emitted power, and what the directional
        lights and the sky deliver to the root elements (a sun's own power is infinite)."""
        h, n = self.h, self.h.n_roots
        total = np.zeros(3)
        # a sun's and a sky's: what they deliver to the root elements
        suns = [x for x in self.punctual if isinstance(x, DirectionalLight)]
        for x in self.punctual:
            if not isinstance(x, DirectionalLight):
                total += light_power(x)
        vertices, cells = h.cells(0, n)
        if suns:
            e = cell_irradiance(vertices, cells, h.normal[:n], suns, self.rays,
                                samples=self.samples)
            total += (e * h.area[:n, None]).sum(axis=0)
        for sky in self.skies:
            e = sky_cell_irradiance(vertices, cells, h.normal[:n], sky, self.rays,
                                    samples=self.samples)
            total += (e * h.area[:n, None]).sum(axis=0)
        return total


def _refine_direct(h: Hierarchy, direct: _Direct, eps_abs: float, min_area: float, B=None):
    """Split every leaf whose reflected direct light varies across it by more than the
    tolerance (``direct_spread x area > eps_abs``) and that is above the minimum
    area, and its children again, until none is; ``B`` (if given) extended to the
    new elements, each its parent's plus rho times the difference of direct light.
    Returns B and the number of elements split."""
    splits = 0
    while True:
        leaves = h.leaves()
        a = h.area[leaves]
        todo = leaves[(h.direct_spread[leaves] * a > eps_abs) & (a >= 4.0 * min_area)]
        if len(todo) == 0:
            return B, splits
        h.reserve(4 * len(todo))
        n0 = h.n
        h.n = subdivide_all(h.corners, h.is_quad, h.area, h.normal, h.centroid, h.parent,
                            h.child, h.surface, todo, h.n)
        direct(n0, h.n)
        splits += len(todo)
        if B is not None:
            if len(B) < h.capacity:
                B = np.concatenate([B, np.zeros((h.capacity - len(B), 3))])
            up = h.parent[n0:h.n]
            B[n0:h.n] = B[up] + h.reflectance[h.surface[n0:h.n]] * (h.direct[n0:h.n]
                                                                    - h.direct[up])


def _resample_edges(h: Hierarchy, direct: _Direct, eps_abs: float, min_area: float,
                    done: set) -> None:
    """:meth:`_Direct.resample` the leaves that :func:`_refine_direct` would split but
    for the minimum area (each once: ``done`` holds their ids)."""
    leaves = h.leaves()
    a = h.area[leaves]
    edge = leaves[(h.direct_spread[leaves] * a > eps_abs) & (a < 4.0 * min_area)]
    edge = np.array([e for e in edge.tolist() if e not in done], np.int64)
    if len(edge):
        direct.resample(edge)
        done.update(edge.tolist())


@njit
def _stale_links(recv, src, mode, coef, B, Q, area, surface, centroid, normal, cl_lo, cl_hi,
                 cl_proj, cl_rho, refl, lum, eps_abs, min_area):
    """Links whose transfer now exceeds the tolerance and that can still be split. ``mode``
    says what the ids are: 0 element <- element, 1 element <- cluster, 2 cluster <- node
    (signed, as candidates)."""
    out = np.zeros(len(recv), np.bool_)
    for i in range(len(recv)):
        r, s = np.int64(recv[i]), np.int64(src[i])
        if mode == 0:
            if area[r] < 4.0 * min_area and area[s] < 4.0 * min_area:
                continue
        elif mode == 1:
            s = -s - 1
        else:
            r = -r - 1
        out[i] = link_transfer(r, s, coef[i], area, surface, centroid, normal, cl_lo, cl_hi,
                               cl_proj, cl_rho, B, Q, refl, lum) > eps_abs
    return out


@dataclass
class HierarchicalSolution:
    """What :func:`solve_hierarchical` produced.

    Attributes
    ----------
    hierarchy : Hierarchy
    links : Links
    radiosity : (n, 3) float64
        Every element's radiosity (leaves solved, internal ones area means), W m^-2.
    iterations : int
        Sweeps over all passes.
    passes : int
        Refinement passes.
    residual : float
        Largest leaf change of the last sweep, relative to the largest radiosity.
    converged : bool
    capped : bool
        Whether the link budget stopped refinement.
    timed_out : bool
        Whether the time limit stopped refinement (the solve ran on the links made).
    history : list of dict
        Per pass: links, elements, rays, sweeps, seconds of refinement and solve.
    tol : float
        The sweeps' tolerance (relative to the largest reflected radiosity).
    max_links : int or None
        The link budget the refinement ran under.
    stopped : bool
        Whether the run was interrupted (Ctrl-C) and this is the last finished pass.
    light_power : (3,) float64
        The lights' power in the tolerance, W (zeros without lights).
    direct_splits : int
        Elements split because their direct light varied across them.
    direct_points : int
        Quadrature points of the direct light traced (one shadow ray per light each).
    send : (n,) float64 or None
        Each leaf's source closure factor: the links gather ``send x B`` of it
        (:mod:`radiosity.formfactors.closure`); None without closure.
    closure_rays : int
        Rays the closure traced.
    """

    hierarchy: Hierarchy
    links: Links
    radiosity: np.ndarray
    iterations: int = 0
    passes: int = 0
    residual: float = np.inf
    converged: bool = False
    capped: bool = False
    timed_out: bool = False
    history: list = field(default_factory=list)
    Q: np.ndarray | None = None
    tol: float = 1e-4
    max_links: int | None = None
    stopped: bool = False
    light_power: np.ndarray = field(default_factory=lambda: np.zeros(3))
    direct_splits: int = 0
    direct_points: int = 0
    send: np.ndarray | None = None
    closure_rays: int = 0


def solve_hierarchical(h: Hierarchy, ray_scene, *, epsilon: float = 1e-5,
                       min_area: float | None = None, tol: float = 1e-4,
                       max_sweeps: int = 500, passes: int = 3, n_rays: int = 4, seed: int = 0,
                       max_links: int | None = None, callback=None,
                       lights=(), closure: bool = True, time_limit: float | None = None,
                       progress=None, clock=time.monotonic) -> HierarchicalSolution:
    """Refine links and solve, alternating (multigridding).

    Parameters
    ----------
    h : Hierarchy
        Built by :func:`radiosity.meshing.hierarchy.build_hierarchy`; grows.
    ray_scene : radiosity.rays.RayScene
        Over the root elements.
    epsilon : float
        Link tolerance: a link is accepted once its transfer is at most
        ``epsilon`` times the scene's emitted power (luminance-weighted).
    min_area : float, optional
        Smallest element, scene units^2; default 1e-6 of the scene's area (the
        defaults are those of :class:`radiosity.pipeline.options.FormFactorOptions`).
    tol : float
        Sweeps stop when no leaf changes by more than ``tol`` times the largest
        reflected radiosity (B - E) of a leaf.
    max_sweeps : int
        Per pass.
    passes : int
        Refinement passes (the first against emission only).
    n_rays : int
        Shadow rays per candidate link.
    seed : int
        Jitter of the shadow rays: same seed, same result.
    max_links : int, optional
        Link budget; refinement stops (and says so in ``capped``) when reached.
    callback : callable, optional
        ``callback(solution)`` after each pass.
    lights : sequence of PointLight, SpotLight, DirectionalLight
        The scene's punctual lights: each element's direct irradiance from them
        (shadow rays through ``ray_scene``) is a fixed source of the gather,
        their power joins the tolerance, and elements across which it varies
        too much are split (module notes).
    closure : bool
        Weigh what each leaf sends so that its links deliver the light it sees
        (:mod:`radiosity.formfactors.closure`): energy conserved whatever the
        tolerance. False: the links as refined (what the closure corrects).
    time_limit : float, optional
        Seconds from the call: once reached, refinement stops (the pending
        candidates become links as they are, as under a spent ``max_links``), no
        further pass starts, and the solve runs on the links made
        (``timed_out``).
    progress : callable, optional
        ``progress(stage, text)`` with ``stage`` ``"refine"`` before each batch of
        candidates and ``"gather"`` after each sweep: a line of links, leaves, rays,
        elapsed time and an estimate of the time left
        (:class:`radiosity.solvers.hierarchical_progress.Reporter` words them).
    clock : callable
        Seconds, monotonic (a test's stand-in).

    Returns
    -------
    HierarchicalSolution
    """
    start = clock()
    n = h.n_roots
    total_area = float(h.area[:n].sum())
    min_area = 1e-6 * total_area if min_area is None else float(min_area)
    power = float((h.emission[h.surface[:n]] @ LUMINANCE * h.area[:n]).sum())
    direct = None
    lights_power = np.zeros(3)
    if lights:
        direct = _Direct(h, lights, ray_scene)
        direct(0, h.n)
        lights_power = direct.power()
        power += float(lights_power @ LUMINANCE)
    eps_abs = epsilon * max(power, 1e-300)
    direct_splits = 0
    if direct is not None:
        _, direct_splits = _refine_direct(h, direct, eps_abs, min_area)
        H = h.direct
    else:
        H = np.zeros((h.capacity, 3))
    B = np.zeros((h.capacity, 3))
    Q = np.zeros((len(h.cl_first), 6, 3))
    # The first refinement cannot know the reflected light yet, and would link
    # every unlit pair at the top level (and drop the ones its few rays miss,
    # for good). It judges them by the ambient irradiance of a closed room
    # instead: the emitted power spread over the area, raised by the mean
    # reflectance's geometric series. The solve starts from emission alone: a
    # closed dark room would keep what it was given to within the tolerance.
    rho = float(np.average(h.reflectance[h.surface[:n]] @ LUMINANCE, weights=h.area[:n]))
    ambient = (h.emission[h.surface[:n]] * h.area[:n, None]).sum(axis=0) / total_area
    ambient = ambient / max(1.0 - rho, 0.05)
    if direct is not None:
        # the lights' reflected light, spread the same way (their direct part is H)
        received = (h.direct[:n] * h.area[:n, None]).sum(axis=0) / total_area
        ambient = ambient + received * rho / max(1.0 - rho, 0.05)
        _pull_elements(h.n, h.direct, h.area, h.child)
    _initial(h.n, B, h.area, h.parent, h.child, h.surface, h.emission, h.reflectance, ambient, H)
    _pull_clusters(B, h.area, h.normal, h.cl_first, h.cl_last, h.cl_left, h.cl_right, Q)
    cl_rho = cluster_reflectance(h.reflectance, h.surface, LUMINANCE, h.cl_first, h.cl_last,
                                 h.cl_left, h.cl_right)
    links = Links()
    sol = HierarchicalSolution(h, links, B, tol=tol, max_links=max_links,
                               light_power=lights_power, direct_splits=direct_splits)
    pr, ps = candidate_arrays(h)
    report = Reporter(progress, clock, start, time_limit)

    def tick(made, elements, pending):
        report.refine(p, made, elements, pending, links.rays)
        if time_limit is not None and clock() - start >= time_limit:
            sol.timed_out = True
            return True
        return False

    closing = SourceClosure(h, ray_scene, seed) if closure else None
    resampled = set()
    for p in range(passes):
        t0 = time.perf_counter()
        rays0 = links.rays
        B, capped = refine_links(h, links, pr, ps, B, Q, ray_scene, epsilon_power=eps_abs,
                                 min_area=min_area, n_rays=n_rays, seed=seed + 1000 * p,
                                 max_links=max_links, direct=direct,
                                 tick=tick if (progress is not None or time_limit is not None)
                                 else None)
        sol.capped |= capped and not sol.timed_out
        if direct is not None:
            # link refinement's new leaves may see a shadow edge their parent's points missed
            B, k = _refine_direct(h, direct, eps_abs, min_area, B)
            sol.direct_splits += k
            _resample_edges(h, direct, eps_abs, min_area, resampled)
            _pull_elements(h.n, h.direct, h.area, h.child)
            H = h.direct
            sol.direct_points = direct.points
        if p == 0:
            if len(H) < h.capacity:
                H = np.zeros((h.capacity, 3))
            _initial(h.n, B, h.area, h.parent, h.child, h.surface, h.emission, h.reflectance,
                     np.zeros(3), H)
            _pull_clusters(B, h.area, h.normal, h.cl_first, h.cl_last, h.cl_left, h.cl_right, Q)
        # the closure's adjoint is checked on element links only: with cluster links
        # among them it mis-weights (a two-sided plate's back 37% dark, clutter -3.0%
        # where -1.3% without), so such links are gathered as refined
        if closing is not None and (len(links.c_recv) or len(links.g_recv)):
            sol.send = None
        elif closing is not None:
            sol.send = closing.factors(links, B)
            sol.closure_rays = closing.rays
        t1 = time.perf_counter()
        sweeps, sol.residual = _converge(h, links, B, Q, tol, max_sweeps, sol.send,
                                         report=report.gather if progress is not None else None)
        sol.iterations += sweeps
        sol.converged = sol.residual <= tol
        sol.passes = p + 1
        sol.radiosity, sol.Q = B, Q
        sol.history.append(dict(links=links.n, elements=h.n, rays=links.rays - rays0,
                                sweeps=sweeps, refine_s=t1 - t0,
                                solve_s=time.perf_counter() - t1))
        if callback is not None:
            callback(sol)
        if p + 1 == passes or sol.capped or sol.timed_out:
            break
        if time_limit is not None and clock() - start >= time_limit:
            sol.timed_out = True
            break
        # multigridding: the links that the new radiosity makes too coarse, group by
        # group (a concatenation of all links would double their memory)
        groups = (("recv", "src", "coef", None), ("c_recv", "c_src", "c_coef", "c_dir"),
                  ("g_recv", "g_src", "g_coef", "g_dir"))
        stale = [_stale_links(getattr(links, r), getattr(links, s), mode, getattr(links, c), B,
                              Q, h.area, h.surface, h.centroid, h.normal, h.cl_lo, h.cl_hi,
                              h.cl_proj, cl_rho, h.reflectance, LUMINANCE, eps_abs, min_area)
                 for mode, (r, s, c, _) in enumerate(groups)]
        if not any(x.any() for x in stale):
            break
        pr = np.concatenate([links.recv[stale[0]], links.c_recv[stale[1]],
                             -(links.g_recv[stale[2]].astype(np.int64) + 1)]).astype(np.int64)
        ps = np.concatenate([links.src[stale[0]], -(links.c_src[stale[1]].astype(np.int64) + 1),
                             links.g_src[stale[2]]]).astype(np.int64)
        for x, names in zip(stale, groups):
            if x.any():
                keep = ~x
                for name in names:
                    if name is not None:
                        setattr(links, name, getattr(links, name)[keep])
    return sol


def _converge(h: Hierarchy, links: Links, B, Q, tol: float, max_sweeps: int,
              K=None, report=None) -> tuple[int, float]:
    """Sweeps in place until no leaf changes by more than ``tol`` times the largest
    reflected leaf radiosity (or ``max_sweeps``); the sweeps and that relative change.
    With ``K`` the leaves send ``K B`` (source closure; ``Q`` becomes that's exitance)."""
    G, down = np.zeros((h.n, 3)), np.zeros((h.n, 3))
    S = None
    if K is not None:
        S = np.zeros_like(B)
        _send(h.n, B, K, h.child, S)
        _pull_elements(h.n, S, h.area, h.child)
        _pull_clusters(S, h.area, h.normal, h.cl_first, h.cl_last, h.cl_left, h.cl_right, Q)
    sweeps, change, scale = 0, np.inf, 1.0
    while sweeps < max_sweeps:
        change, reflected = sweep(h, links, B, Q, G, down, K, S)
        sweeps += 1
        scale = max(reflected, 1e-300)
        if report is not None:
            report(sweeps, change / scale, tol, links.n, h.n)
        if change <= tol * scale:
            break
    return sweeps, change / scale


def solve_on_links(h: Hierarchy, links: Links, emission, direct=None, *, tol: float = 1e-4,
                   max_sweeps: int = 500, send=None) -> tuple[np.ndarray, int, bool]:
    """The gather on a refined hierarchy and its links, for another emission.

    With the links fixed the solve is linear in the sources, so a light group's
    radiosity is this solve with the group's emission and direct light alone
    (the relighting basis of a hierarchical run: the groups' solutions sum to
    the run's, to the sweeps' tolerance). Nothing is refined.

    Parameters
    ----------
    h : Hierarchy
        As :func:`solve_hierarchical` left it; ``h.emission`` and ``h.direct``
        are swapped for the call's and put back.
    links : Links
    emission : (S, 3) array_like
        Emitted radiosity per surface, W m^-2 (``h.emission``'s shape).
    direct : (capacity, 3) array_like, optional
        Each element's direct irradiance from the lights (parents the area mean
        of their children), W m^-2; None: no lights.
    tol, max_sweeps
        As for :func:`solve_hierarchical`.
    send : (n,) array_like, optional
        The run's source closure factors (``HierarchicalSolution.send``), so that
        the groups' solutions sum to the run's.

    Returns
    -------
    B : (capacity, 3) float64
        Radiosity of every element (leaves and parents).
    sweeps : int
    converged : bool
    """
    emission = np.ascontiguousarray(emission, dtype=np.float64)
    if emission.shape != h.emission.shape:
        raise RadiosityError(f"emission must have shape {h.emission.shape}, got {emission.shape}")
    H = np.zeros((h.capacity, 3)) if direct is None else np.ascontiguousarray(direct, np.float64)
    saved = h.emission, h.direct
    try:
        h.emission, h.direct = emission, H
        B = np.zeros((h.capacity, 3))
        Q = np.zeros((len(h.cl_first), 6, 3))
        _initial(h.n, B, h.area, h.parent, h.child, h.surface, emission, h.reflectance,
                 np.zeros(3), H)
        _pull_clusters(B, h.area, h.normal, h.cl_first, h.cl_last, h.cl_left, h.cl_right, Q)
        sweeps, residual = _converge(h, links, B, Q, tol, max_sweeps,
                                     None if send is None else np.asarray(send, np.float64))
    finally:
        h.emission, h.direct = saved
    return B, sweeps, residual <= tol


def lights_direct(h: Hierarchy, lights, rays) -> np.ndarray:
    """(capacity, 3) direct irradiance of ``lights`` at every element of ``h``, W m^-2
    (leaves by quadrature, parents the area mean of their children); ``h.direct``
    is left as it was."""
    saved = None if h.direct is None else (h.direct.copy(), h.direct_spread.copy())
    try:
        d = _Direct(h, lights, rays)
        d(0, h.n)
        _pull_elements(h.n, h.direct, h.area, h.child)
        return h.direct.copy()
    finally:
        if saved is None:
            h.direct = h.direct_spread = None
        else:
            h.direct, h.direct_spread = saved
