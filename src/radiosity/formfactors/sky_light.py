"""Direct irradiance from the sky (:class:`radiosity.lights.sky.Sky`) at the mesh's cells.

At a receiver point x with front normal n the sky sends

    H(x) = integral over the hemisphere about n of L(w) V(x, w) cos(theta) dw,

V = 1 when a ray from x along w leaves the scene without meeting a surface
(either side: backs are opaque; through glass, the product of the panes'
transmission per channel, :meth:`radiosity.rays.RayScene.transmittance`), L the sky's radiance (the ground's below the
horizon). It is estimated by cosine-weighted directions, so that
``H = pi / N sum_k L(w_k) V(x, w_k)``, with shadow rays through the one Embree
gateway (:class:`radiosity.rays.RayScene`).

Stratification
--------------
A cell takes the ``s x s`` points of :func:`radiosity.formfactors.direct_light.cell_samples`
(the punctual lights' points, area-weighted), and each point ``k x k``
directions. The cell's ``m x m`` strata of the unit square (``m = s k``)
that map to the hemisphere (``r = sqrt(u1)``, ``phi = 2 pi u2``: Malley's
method) are dealt out interleaved: point ``(a, b)`` gets strata
``(i s + a, j s + b)``, so each point's directions spread over the whole
hemisphere and the cell's together stratify it ``m x m``. Each direction is
jittered in its stratum by a seeded generator, so a run is deterministic (the
same mesh and sky give the same numbers); the tangent frame turns with each
cell.

The work is ``s^2 k^2`` rays per cell, ``k = round(sqrt(Sky.rays / s^2))``
(>= 1), lowered so that cells x rays stays within ``Sky.max_rays`` (with a
warning). Measured noise: see docs/lights.md.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..lights.sky import Sky

__all__ = ["directions_per_point", "sky_point_irradiance", "sky_cell_irradiance"]

# rays traced per batch: bounds the temporary arrays (about 150 bytes a ray)
_BATCH = 1 << 19


def directions_per_point(sky: Sky, cells: int, points: int) -> int:
    """``k``: the side of each point's k x k directions, for ``cells`` cells of ``points`` points.

    ``round(sqrt(sky.rays / points))``, at least 1, lowered (with a warning)
    so that ``cells * points * k^2 <= sky.max_rays`` while k > 1.
    """
    k = max(1, round(math.sqrt(sky.rays / points)))
    if cells * points * k * k > sky.max_rays:
        fit = max(1, math.isqrt(sky.max_rays // max(1, cells * points)))
        warnings.warn(f"the sky: {sky.rays} rays per element x {cells} elements is over the "
                      f"bound of {sky.max_rays} rays; {points * fit * fit} per element instead "
                      f"(noisier; raise Sky.max_rays or use fewer elements)", stacklevel=4)
        k = fit
    return k


def _frames(normals):
    """Two unit tangents (N, 3) each, completing the unit normals (N, 3) to a frame."""
    n = normals
    # pick the axis least aligned with n for a stable cross product
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(helper, n)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _strata(s: int, k: int) -> np.ndarray:
    """(s*s, k*k, 2) integer strata (i, j) of an m x m grid, m = s k, dealt out interleaved."""
    a, b = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    si = i.reshape(1, -1) * s + a.reshape(-1, 1)
    sj = j.reshape(1, -1) * s + b.reshape(-1, 1)
    return np.stack([si, sj], axis=-1)


def _estimate(points, normals, strata, m, sky, rays, rng):
    """(N, 3) sky irradiance at points (N, 3) with normals (N, 3), the directions of
    ``strata`` (N, D, 2) in an m x m grid."""
    n_pts, n_dir = strata.shape[:2]
    u = (strata + rng.random(strata.shape)) / m
    r = np.sqrt(u[..., 0])
    phi = 2 * math.pi * u[..., 1]
    z = np.sqrt(np.maximum(0.0, 1 - u[..., 0]))
    t1, t2 = _frames(normals)
    w = ((r * np.cos(phi))[..., None] * t1[:, None, :] + (r * np.sin(phi))[..., None] * t2[:, None, :]
         + z[..., None] * normals[:, None, :]).reshape(-1, 3)
    up = w[:, 1] > 0
    # under a black ground a ray below the horizon sees nothing whatever it meets
    traced = np.nonzero(up)[0] if sky.ground == 0 else np.arange(len(w))
    origin = np.repeat(points + rays.eps * normals, n_dir, axis=0)
    if getattr(rays, "has_glass", False):
        return _estimate_glass(w, up, traced, origin, n_pts, n_dir, sky, rays)
    free = np.zeros(len(w), dtype=bool)
    free[traced] = ~rays.occluded(origin[traced], w[traced])
    sky_part = np.where(free & up, sky.relative(w), 0.0).reshape(n_pts, n_dir).mean(axis=1)
    out = math.pi * sky_part[:, None] * np.asarray(sky.zenith)[None, :]
    if sky.ground > 0:
        ground = (free & ~up).reshape(n_pts, n_dir).mean(axis=1)
        out += math.pi * ground[:, None] * sky.ground_radiance[None, :]
    return out


def _estimate_glass(w, up, traced, origin, n_pts, n_dir, sky, rays):
    """:func:`_estimate`'s sum with each direction weighted by what its panes pass (per
    channel) rather than 0 or 1."""
    passed = np.zeros((len(w), 3))
    passed[traced] = rays.transmittance(origin[traced], w[traced])
    rel = np.where(up, sky.relative(w), 0.0)
    sky_part = (passed * rel[:, None]).reshape(n_pts, n_dir, 3).mean(axis=1)
    out = math.pi * sky_part * np.asarray(sky.zenith)[None, :]
    if sky.ground > 0:
        ground = (passed * (~up)[:, None]).reshape(n_pts, n_dir, 3).mean(axis=1)
        out += math.pi * ground * sky.ground_radiance[None, :]
    return out


def sky_point_irradiance(points, normals, sky: Sky, rays, *, seed: int = 0) -> np.ndarray:
    """Sky irradiance (N, 3) at surface points, ``sky.rays`` stratified directions each.

    Parameters
    ----------
    points : (N, 3) array_like
        Receiver points on the scene's surfaces, scene units.
    normals : (N, 3) array_like
        Their unit front normals.
    sky : Sky
    rays : RayScene
        The scene's occluders; rays leave ``rays.eps`` off the surface.
    seed : int
        Seeds the jitter.

    Returns
    -------
    (N, 3) float64
        W per square scene unit (radiance W sr^-1 m^-2 with lengths in scene units).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    k = directions_per_point(sky, len(points), 1)
    strata = _strata(1, k)
    out = np.zeros((len(points), 3))
    step = max(1, _BATCH // (k * k))
    for s in range(0, len(points), step):
        sl = slice(s, min(len(points), s + step))
        rng = np.random.default_rng([seed, s])
        st = np.broadcast_to(strata, (sl.stop - sl.start,) + strata.shape[1:])
        out[sl] = _estimate(points[sl], normals[sl], st, k, sky, rays, rng)
    return out


def sky_cell_irradiance(vertices, cells, normals, sky: Sky, rays, *, samples: int = 3,
                        seed: int = 0) -> np.ndarray:
    """Area-mean sky irradiance (N, 3) over tri/quad cells (module notes), W per square unit.

    Parameters
    ----------
    vertices : (V, 3) array_like
    cells : (N, 4) int array_like
        ``-1`` in the last column for a triangle.
    normals : (N, 3) array_like
        The cells' unit front normals.
    sky : Sky
    rays : RayScene
    samples : int
        Points along each side of a cell (``samples**2`` points, each with
        its share of ``sky.rays``).
    seed : int
        Seeds the jitter.
    """
    from .direct_light import cell_samples

    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(cells), 3))
    if len(cells) == 0:
        return out
    p = samples * samples
    k = directions_per_point(sky, len(cells), p)
    strata = _strata(samples, k)                              # (p, k*k, 2)
    step = max(1, _BATCH // (p * k * k))
    for s in range(0, len(cells), step):
        sl = slice(s, min(len(cells), s + step))
        nb = sl.stop - sl.start
        pts, w = cell_samples(vertices, cells[sl], samples)
        n = np.repeat(normals[sl], p, axis=0)
        st = np.broadcast_to(strata[None], (nb,) + strata.shape).reshape(nb * p, k * k, 2)
        rng = np.random.default_rng([seed, s])
        h = _estimate(pts.reshape(-1, 3), n, st, samples * k, sky, rays, rng).reshape(nb, p, 3)
        out[sl] = np.einsum("ek,ekc->ec", w, h)
    return out
