"""Direct irradiance at arbitrary surface points: emissive polygons sampled, lights exact.

The radiosity mesh carries light as one value per element; the direct light
from the emitters is what makes shadows sharp, and it can be computed at any
point exactly enough to need no mesh. At a receiver point x with unit front
normal n the irradiance from the emissive triangles t (radiance L_t, W m^-2
sr^-1, one-sided: only their front emits) is

    E(x) = sum_t L_t integral_{Omega_t} V(x, w) max(n . w, 0) dw,

V the visibility. Two pieces make it cheap and quiet:

- **The unoccluded part in closed form.** Lambert's formula for a polygon
  clipped to the receiver's horizon: ``Phi_t = 1/2 |sum_j gamma_j n . g_j|``,
  over the clipped polygon's edges (``gamma_j`` the angle the edge subtends at
  x, ``g_j`` the unit normal of the plane through x and the edge), is
  ``integral max(n . w, 0) dw`` without occluders (pi times the point-to-polygon
  form factor).
- **Visibility by stratified solid-angle sampling.** Each sample picks a
  triangle with probability ``p_t ~ Phi_t lum(L_t)`` and a direction uniformly
  inside its spherical triangle (Arvo 1995, *Stratified sampling of spherical
  triangles*), so its weight ``w_k = L_t cos(theta) Omega_t / p_t`` (an
  unbiased estimate of the unoccluded irradiance) varies only with the
  cosine. The closed form is the control variate:
  ``E = sum_t Phi_t L_t - mean_k (1 - V_k) w_k``, unbiased, and exact wherever
  every sample sees its light (a lit wall has no noise at all); only the
  samples that are blocked add noise. (The ratio ``Phi sum V w / sum w``
  would be exact there too but is biased low in a penumbra with few
  samples: 1 to 2.5 % on the Cornell box's floor and blocks with one sample.)
  A point in full shadow has mean 0 but single values of either sign; the
  image pass averages a pixel's samples before anything is clamped.

Triangles seen under less than :data:`MIN_SOLID_ANGLE` steradians are sampled
by area instead (``w = L cos cos' A / (r^2 p_t)``), where Arvo's construction
loses its digits. Shadow rays run in batches through the one Embree gateway
(:meth:`radiosity.rays.RayScene.visible`; through glass,
:meth:`~radiosity.rays.RayScene.transmitted` per channel).

Samples are deterministic: sample ``j`` of point key ``q`` is the ``j``-th
point of the 3-D R-sequence (Roberts 2018, additive recurrence with the
generalised golden ratio) shifted toroidally by a hash of ``(seed, q)``, so the
samples of one pixel (``key`` the pixel, ``j`` running over its camera samples
and their light samples) are stratified together and the same inputs give the
same numbers whatever the batching or threads.

Point, spot and directional lights (a sky's sun among them) add their closed
form with one shadow ray each (:func:`radiosity.formfactors.direct_light.point_irradiance`).
A sky dome is not sampled here: its light stays in the mesh solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from ..jit import njit

__all__ = ["AreaEmitters", "area_emitters", "unoccluded_irradiance", "area_light_irradiance",
           "direct_irradiance", "punctual_lights", "MIN_SOLID_ANGLE", "sample_sequence",
           "element_area_irradiance", "SOLVE_LIGHT_SAMPLES"]

#: Below this solid angle (sr) a triangle is sampled by area, not by solid angle.
MIN_SOLID_ANGLE = 1e-5
# points per batch of shadow rays: bounds the temporary arrays
_BATCH = 1 << 16
_LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class AreaEmitters:
    """Emissive triangles: what :func:`area_light_irradiance` samples.

    Attributes
    ----------
    triangles : (T, 3, 3) float64
        Corners, counter-clockwise seen from the emitting front, scene units.
    radiance : (T, 3) float64
        Emitted radiance per RGB channel, W m^-2 sr^-1.
    normal : (T, 3) float64
        Unit front normals.
    area : (T,) float64
    """

    triangles: np.ndarray
    radiance: np.ndarray
    normal: np.ndarray
    area: np.ndarray

    @property
    def n(self) -> int:
        return len(self.triangles)


def area_emitters(mesh, scene=None) -> AreaEmitters:
    """The emissive surfaces of a mesh as triangles.

    With ``scene``, a surface of uniform emission is its own polygons, fanned
    (the fewest triangles: the mesh may cut a light into many elements); a
    surface with an emission map, or every surface without ``scene``, is its
    mesh elements, each with its element's emitted radiance (the map's texels'
    mean over it).
    """
    le = np.asarray(mesh.element_emitted_radiance, dtype=np.float64).reshape(mesh.n_elements, -1)
    if le.shape[1] == 1:
        le = np.repeat(le, 3, axis=1)
    hot = np.any(le > 0, axis=1)
    tri, rad = [np.zeros((0, 3, 3))], [np.zeros((0, 3))]
    if scene is not None:
        from ..scene import fan_triangles

        by_name = {s.name: s for s in scene.surfaces}
        for k, name in enumerate(mesh.surface_names):
            s = by_name.get(name)
            mine = hot & (mesh.element_surface == k)
            if s is None or not mine.any() or \
                    getattr(scene.materials[s.material], "emission_map", None) is not None:
                continue
            corners, _ = fan_triangles(s)
            tri.append(s.vertices[s.face_vertices[corners]])
            rad.append(np.broadcast_to(np.asarray(mesh.emitted_radiance[k], dtype=np.float64),
                                       (len(corners), 3)))
            hot = hot & ~mine
    cells = np.asarray(mesh.elements, dtype=np.int64)[hot]
    v = np.asarray(mesh.vertices, dtype=np.float64)
    tri.append(np.stack([v[cells[:, 0]], v[cells[:, 1]], v[cells[:, 2]]], axis=1))
    rad.append(le[hot])
    quad = cells[:, 3] >= 0
    tri.append(np.stack([v[cells[quad, 0]], v[cells[quad, 2]], v[cells[quad, 3]]], axis=1))
    rad.append(le[hot][quad])
    tri, rad = np.concatenate(tri), np.concatenate(rad)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    keep = norm > 0
    tri, rad, cross, norm = tri[keep], rad[keep], cross[keep], norm[keep]
    return AreaEmitters(np.ascontiguousarray(tri), np.ascontiguousarray(rad),
                        np.ascontiguousarray(cross / norm[:, None]), 0.5 * norm)


# --------------------------------------------------------------------------- kernels

@njit(inline="always")
def _polygon_factor(px, py, pz, nx, ny, nz, tri, buf):
    """``integral max(n . w, 0) dw`` (sr) over triangle ``tri`` (3, 3) seen from p, unoccluded.

    The triangle is clipped to the half space in front of the receiver
    (Sutherland-Hodgman), then Lambert's edge sum is taken over the clipped
    polygon; ``buf`` (3, 6) holds its corners (scratch: no allocation per call).
    """
    cx = buf[0]
    cy = buf[1]
    cz = buf[2]
    m = 0
    for j in range(3):
        k = (j + 1) % 3
        ax, ay, az = tri[j, 0] - px, tri[j, 1] - py, tri[j, 2] - pz
        bx, by, bz = tri[k, 0] - px, tri[k, 1] - py, tri[k, 2] - pz
        da = ax * nx + ay * ny + az * nz
        db = bx * nx + by * ny + bz * nz
        if da > 0.0:
            cx[m], cy[m], cz[m] = ax, ay, az
            m += 1
        if (da > 0.0) != (db > 0.0) and da != db:
            s = da / (da - db)
            cx[m] = ax + s * (bx - ax)
            cy[m] = ay + s * (by - ay)
            cz[m] = az + s * (bz - az)
            m += 1
    if m < 3:
        return 0.0
    total = 0.0
    for j in range(m):
        k = (j + 1) % m
        ax, ay, az = cx[j], cy[j], cz[j]
        bx, by, bz = cx[k], cy[k], cz[k]
        la = math.sqrt(ax * ax + ay * ay + az * az)
        lb = math.sqrt(bx * bx + by * by + bz * bz)
        if la <= 0.0 or lb <= 0.0:
            continue
        gx = ay * bz - az * by
        gy = az * bx - ax * bz
        gz = ax * by - ay * bx
        lg = math.sqrt(gx * gx + gy * gy + gz * gz)
        if lg <= 0.0:
            continue
        gamma = math.atan2(lg, ax * bx + ay * by + az * bz)
        total += gamma * (gx * nx + gy * ny + gz * nz) / lg
    return 0.5 * abs(total)


@njit(inline="always")
def _unit(x, y, z):
    r = math.sqrt(x * x + y * y + z * z)
    if r <= 0.0:
        return 0.0, 0.0, 0.0
    return x / r, y / r, z / r


@njit(inline="always")
def _corner_angle(ax, ay, az, bx, by, bz, cx, cy, cz):
    """Angle at unit vector a of the spherical triangle (a, b, c)."""
    d = ax * bx + ay * by + az * bz
    ux, uy, uz = _unit(bx - d * ax, by - d * ay, bz - d * az)
    d = ax * cx + ay * cy + az * cz
    vx, vy, vz = _unit(cx - d * ax, cy - d * ay, cz - d * az)
    c = ux * vx + uy * vy + uz * vz
    return math.acos(min(1.0, max(-1.0, c)))


@njit(inline="always")
def _hash(a, b):
    """A 64-bit mix of two integers (splitmix64), as a float in [0, 1)."""
    z = (np.uint64(a) * np.uint64(0x9E3779B97F4A7C15)) ^ np.uint64(b)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(inline="always")
def _sequence(seed, key, j, dim):
    """Coordinate ``dim`` (0..2) of sample ``j`` of key ``key``: the R3 point, shifted.

    The steps are ``1 / phi3^(dim + 1)``, phi3 = 1.2207440846... the real root of
    ``x^4 = x + 1`` (Roberts 2018)."""
    if dim == 0:
        a = 0.8191725133961645
    elif dim == 1:
        a = 0.6710436067037893
    else:
        a = 0.5497004779019703
    shift = _hash(seed * 3 + dim + 1, key)
    x = 0.5 + j * a + shift
    return x - math.floor(x)


@njit
def sample_sequence(seed, keys, j):
    """(N, 3) the sequence's points for ``keys`` (N,) and sample indices ``j`` (N,)."""
    out = np.empty((keys.shape[0], 3))
    for i in range(keys.shape[0]):
        for d in range(3):
            out[i, d] = _sequence(seed, keys[i], j[i], d)
    return out


@njit(parallel=True)
def _unoccluded(points, normals, tris, rad, out):
    """out[i] = sum_t Phi_t(x_i) L_t, the unoccluded direct irradiance."""
    scratch = np.empty((points.shape[0], 3, 6))
    for i in prange(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        for c in range(3):
            out[i, c] = 0.0
        for t in range(tris.shape[0]):
            phi = _polygon_factor(px, py, pz, nx, ny, nz, tris[t], scratch[i])
            if phi > 0.0:
                for c in range(3):
                    out[i, c] += phi * rad[t, c]


@njit(parallel=True)
def _sample(points, normals, keys, j0, n_l, seed, tris, rad, enormal, area, min_sa,
            phi_out, ends, end_normal, weight):
    """Per point i: ``phi_out[i]`` (3,) its unoccluded irradiance; per sample
    s = i * n_l + k the point ``ends[s]`` on a light, that light's normal and the
    unbiased weight ``weight[s]`` (3,) of the sample (0: none drawn)."""
    nt = tris.shape[0]
    scratch = np.empty((points.shape[0], 3, 6))
    cdfs = np.empty((points.shape[0], nt))
    for i in prange(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        cdf = cdfs[i]
        acc = 0.0
        for c in range(3):
            phi_out[i, c] = 0.0
        for t in range(nt):
            # only a light's front emits: a receiver behind its plane gets nothing
            side = (enormal[t, 0] * (px - tris[t, 0, 0]) + enormal[t, 1] * (py - tris[t, 0, 1])
                    + enormal[t, 2] * (pz - tris[t, 0, 2]))
            phi = _polygon_factor(px, py, pz, nx, ny, nz, tris[t], scratch[i]) \
                if side > 0.0 else 0.0
            for c in range(3):
                phi_out[i, c] += phi * rad[t, c]
            acc += phi * (0.2126 * rad[t, 0] + 0.7152 * rad[t, 1] + 0.0722 * rad[t, 2])
            cdf[t] = acc
        for k in range(n_l):
            s = i * n_l + k
            for c in range(3):
                weight[s, c] = 0.0
                ends[s, c] = px
                end_normal[s, c] = 0.0
            ends[s, 1] = py
            ends[s, 2] = pz
            if acc <= 0.0:
                continue
            j = j0[i] + k
            u0 = _sequence(seed, keys[i], j, 0) * acc
            t = 0
            while t < nt - 1 and cdf[t] <= u0:
                t += 1
            lo = cdf[t - 1] if t > 0 else 0.0
            p_t = (cdf[t] - lo) / acc
            if p_t <= 0.0:
                continue
            u1 = _sequence(seed, keys[i], j, 1)
            u2 = _sequence(seed, keys[i], j, 2)
            # corners as unit directions from p
            ax, ay, az = _unit(tris[t, 0, 0] - px, tris[t, 0, 1] - py, tris[t, 0, 2] - pz)
            bx, by, bz = _unit(tris[t, 1, 0] - px, tris[t, 1, 1] - py, tris[t, 1, 2] - pz)
            cx, cy, cz = _unit(tris[t, 2, 0] - px, tris[t, 2, 1] - py, tris[t, 2, 2] - pz)
            alpha = _corner_angle(ax, ay, az, bx, by, bz, cx, cy, cz)
            beta = _corner_angle(bx, by, bz, cx, cy, cz, ax, ay, az)
            gamma = _corner_angle(cx, cy, cz, ax, ay, az, bx, by, bz)
            omega = alpha + beta + gamma - math.pi
            ex, ey, ez = enormal[t, 0], enormal[t, 1], enormal[t, 2]
            if omega > min_sa:
                # Arvo: the sub-triangle of area u1 * omega, then a point on its far arc
                ah = u1 * omega
                sn, cs = math.sin(ah - alpha), math.cos(ah - alpha)
                uu = cs - math.cos(alpha)
                vv = sn + math.sin(alpha) * (ax * bx + ay * by + az * bz)
                den = (vv * sn + uu * cs) * math.sin(alpha)
                q = ((vv * cs - uu * sn) * math.cos(alpha) - vv) / den if den != 0.0 else 1.0
                q = min(1.0, max(-1.0, q))
                d = cx * ax + cy * ay + cz * az
                ox, oy, oz = _unit(cx - d * ax, cy - d * ay, cz - d * az)
                r = math.sqrt(max(0.0, 1.0 - q * q))
                chx, chy, chz = q * ax + r * ox, q * ay + r * oy, q * az + r * oz
                z = 1.0 - u2 * (1.0 - (chx * bx + chy * by + chz * bz))
                z = min(1.0, max(-1.0, z))
                d = chx * bx + chy * by + chz * bz
                ox, oy, oz = _unit(chx - d * bx, chy - d * by, chz - d * bz)
                r = math.sqrt(max(0.0, 1.0 - z * z))
                wx, wy, wz = z * bx + r * ox, z * by + r * oy, z * bz + r * oz
                cos_x = wx * nx + wy * ny + wz * nz
                # where the direction meets the light's plane
                den = wx * ex + wy * ey + wz * ez
                if cos_x <= 0.0 or den >= 0.0:
                    continue
                dist = ((tris[t, 0, 0] - px) * ex + (tris[t, 0, 1] - py) * ey
                        + (tris[t, 0, 2] - pz) * ez) / den
                if dist <= 0.0:
                    continue
                g = cos_x * omega / p_t
                ends[s, 0], ends[s, 1], ends[s, 2] = px + dist * wx, py + dist * wy, pz + dist * wz
            else:
                # uniform by area (the square-root map), density 1 / A
                su = math.sqrt(u1)
                b0, b1 = 1.0 - su, u2 * su
                b2 = 1.0 - b0 - b1
                yx = b0 * tris[t, 0, 0] + b1 * tris[t, 1, 0] + b2 * tris[t, 2, 0]
                yy = b0 * tris[t, 0, 1] + b1 * tris[t, 1, 1] + b2 * tris[t, 2, 1]
                yz = b0 * tris[t, 0, 2] + b1 * tris[t, 1, 2] + b2 * tris[t, 2, 2]
                dx, dy, dz = yx - px, yy - py, yz - pz
                r2 = dx * dx + dy * dy + dz * dz
                if r2 <= 0.0:
                    continue
                rr = math.sqrt(r2)
                cos_x = (dx * nx + dy * ny + dz * nz) / rr
                cos_y = -(dx * ex + dy * ey + dz * ez) / rr
                if cos_x <= 0.0 or cos_y <= 0.0:
                    continue
                g = cos_x * cos_y * area[t] / (r2 * p_t)
                ends[s, 0], ends[s, 1], ends[s, 2] = yx, yy, yz
            for c in range(3):
                weight[s, c] = g * rad[t, c]
                end_normal[s, c] = enormal[t, c]


@njit(parallel=True)
def _estimate(phi, weight, seen, n_l, out):
    """out[i] = phi[i] - mean_k (1 - seen) w, per channel (the unoccluded closed form as
    control variate: exact where every sample is seen, unbiased everywhere)."""
    for i in prange(phi.shape[0]):
        for c in range(3):
            hidden = 0.0
            for k in range(n_l):
                s = i * n_l + k
                hidden += weight[s, c] * (1.0 - seen[s, c])
            out[i, c] = phi[i, c] - hidden / n_l


# --------------------------------------------------------------------------- drivers

def unoccluded_irradiance(points, normals, emitters: AreaEmitters) -> np.ndarray:
    """(N, 3) irradiance from ``emitters`` at points (N, 3) with unit normals (N, 3),
    no occluders (closed form), W per square scene unit."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(points), 3))
    if emitters.n and len(points):
        _unoccluded(points, normals, emitters.triangles, emitters.radiance, out)
    return out


def area_light_irradiance(points, normals, emitters: AreaEmitters, rays, *, samples: int = 4,
                          keys=None, first=None, seed: int = 0) -> np.ndarray:
    """Direct irradiance (N, 3) from emissive triangles at surface points, shadows included.

    Parameters
    ----------
    points, normals : (N, 3) array_like
        Receiver points (scene units) and their unit front normals.
    emitters : AreaEmitters
    rays : RayScene
        The occluders (the lights' own cells among them); glass passes its
        transmission per channel.
    samples : int
        Shadow rays per point, >= 1.
    keys, first : (N,) int array_like, optional
        Each point's sequence key and the index of its first sample (module
        notes); default each point its own key, from 0.
    seed : int

    Returns
    -------
    (N, 3) float64
        W per square scene unit.
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    out = np.zeros((n, 3))
    if emitters.n == 0 or n == 0:
        return out
    n_l = int(samples)
    if n_l < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    keys = np.arange(n, dtype=np.int64) if keys is None else \
        np.ascontiguousarray(keys, dtype=np.int64).reshape(n)
    first = np.zeros(n, dtype=np.int64) if first is None else \
        np.ascontiguousarray(first, dtype=np.int64).reshape(n)
    glass = getattr(rays, "has_glass", False)
    # the kernel's scratch is (points, triangles): bound it too
    step = max(1, min(_BATCH // n_l, (1 << 24) // max(emitters.n, 1)))
    for s in range(0, n, step):
        sl = slice(s, min(n, s + step))
        m = sl.stop - sl.start
        phi = np.empty((m, 3))
        ends = np.empty((m * n_l, 3))
        end_n = np.empty((m * n_l, 3))
        w = np.empty((m * n_l, 3))
        _sample(points[sl], normals[sl], keys[sl], first[sl], n_l, int(seed),
                emitters.triangles, emitters.radiance, emitters.normal, emitters.area,
                MIN_SOLID_ANGLE, phi, ends, end_n, w)
        drawn = np.flatnonzero(np.any(w > 0, axis=1))
        seen = np.zeros((m * n_l, 3))
        if len(drawn):
            src = drawn // n_l
            a, na = points[sl][src], normals[sl][src]
            if glass:
                seen[drawn] = rays.transmitted(a, ends[drawn], normals_a=na,
                                               normals_b=end_n[drawn])
            else:
                seen[drawn] = rays.visible(a, ends[drawn], normals_a=na,
                                           normals_b=end_n[drawn])[:, None]
        _estimate(phi, w, seen, n_l, out[sl])
    return out


def punctual_lights(lights) -> list:
    """The point, spot and directional lights of ``lights``, a sky's sun among them
    (the lights :func:`direct_irradiance` computes exactly; a sky dome is not one)."""
    from ..lights.sky import Sky

    out = []
    for light in lights or ():
        if isinstance(light, Sky):
            if light.sun is not None:
                out.append(light.sun_light())
        else:
            out.append(light)
    return out


def direct_irradiance(points, normals, emitters: AreaEmitters, lights, rays, *,
                      samples: int = 4, keys=None, first=None, seed: int = 0) -> np.ndarray:
    """(N, 3) direct irradiance at surface points from the area emitters (sampled,
    :func:`area_light_irradiance`) and the punctual lights (exact, one shadow ray
    each); W per square scene unit. ``lights`` as :func:`punctual_lights` takes."""
    from .direct_light import point_irradiance

    out = area_light_irradiance(points, normals, emitters, rays, samples=samples, keys=keys,
                                first=first, seed=seed)
    punctual = punctual_lights(lights)
    if punctual and len(out):
        out += point_irradiance(points, normals, punctual, rays)
    return out


#: Shadow rays per quadrature point when the solve takes the area lights' direct
#: light at the elements (:func:`element_area_irradiance`).
SOLVE_LIGHT_SAMPLES = 16


def element_area_irradiance(mesh, emitters: AreaEmitters, rays, *,
                            samples: int = SOLVE_LIGHT_SAMPLES, points: int = 3,
                            seed: int = 0) -> np.ndarray:
    """(E, 3) area-mean direct irradiance of each element from the area emitters.

    The mean over a ``points`` x ``points`` midpoint grid of each element
    (:func:`radiosity.formfactors.direct_light.cell_samples`, as the punctual
    lights' element irradiance), each point :func:`area_light_irradiance` with
    ``samples`` shadow rays; W per square scene unit.
    """
    from .direct_light import cell_samples

    out = np.zeros((mesh.n_elements, 3))
    if emitters.n == 0 or mesh.n_elements == 0:
        return out
    k = points * points
    step = max(1, _BATCH // k)
    for s in range(0, mesh.n_elements, step):
        sl = slice(s, min(mesh.n_elements, s + step))
        pts, w = cell_samples(mesh.vertices, mesh.elements[sl], points)
        nrm = np.repeat(mesh.element_normal[sl], k, axis=0)
        keys = np.arange(sl.start * k, sl.stop * k, dtype=np.int64)
        h = area_light_irradiance(pts.reshape(-1, 3), nrm, emitters, rays, samples=samples,
                                  keys=keys, seed=seed)
        out[sl] = np.einsum("ek,ekc->ec", w, h.reshape(-1, k, 3))
    return np.maximum(out, 0.0)
