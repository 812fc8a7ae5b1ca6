"""Direct irradiance from point, spot and directional lights at the mesh's cells.

A punctual light (:mod:`radiosity.lights`) has no area and so no form factor:
the light it sends a cell is computed here in closed form, with shadow rays
through the one Embree gateway (:class:`radiosity.rays.RayScene`), and enters
the radiosity equation as emission: a cell's initial radiosity becomes
``E_i + rho_i H_i``, and the solve gives ``B = E + rho H + rho F B``.

At a receiver point x with front normal n:

- point light at p, intensity I (W sr^-1): ``H = I cos(theta) / r^2``,
  r = |p - x|, cos(theta) = n . (p - x) / r;
- spot light: the same times glTF's cone falloff ``t^2``,
  ``t = clamp((cos a - cos outer) / (cos inner - cos outer), 0, 1)`` with a
  the angle between the spot axis and x - p;
- either, with a ``range``: times glTF's window ``clamp(1 - (r/range)^4, 0, 1)``;
- directional light travelling along d, irradiance E (W m^-2):
  ``H = E cos(theta)``, cos(theta) = -n . d;

each times the visibility of the light from x (0 or 1; through glass, the
product of the panes' transmission, per channel:
:meth:`radiosity.rays.RayScene.transmitted`), and 0 where the light is behind
the surface (one-sided surfaces: the back is black).

A cell's value is the area mean of H over it, by a midpoint rule on an
``samples`` x ``samples`` grid of its bilinear parameterisation (a triangle is
the quad with its last two corners equal), weighted by the Jacobian. The
default 3 x 3 puts points at 1/6, 1/2 and 5/6 of each side: the centre, near
each edge's midpoint and near each corner, so a shadow edge that crosses a
cell makes it partly lit (a fraction of its points in shadow) rather than all
or nothing as with the centroid alone, and the vertex averages Gouraud
shading draws show where the edge runs to within a cell. The smooth part is
integrated with error O(h^2) in the cell size h.

A :class:`radiosity.lights.sky.Sky` among the lights is sampled at the same points
by :mod:`radiosity.formfactors.sky_light` (its sun, if it has one, is a
directional light here), so every function below takes it too.
"""

from __future__ import annotations

import math

import numpy as np

from ..lights import DirectionalLight, SpotLight
from ..lights.sky import Sky
from .sky_light import sky_cell_irradiance, sky_point_irradiance

__all__ = ["cell_samples", "point_irradiance", "patch_transmission", "cell_irradiance", "cell_irradiance_spread",
           "element_irradiance", "patch_irradiance", "DEFAULT_SAMPLES"]

#: Grid points along each side of a cell (samples**2 points per cell and light).
DEFAULT_SAMPLES = 3

# sample points traced per batch: bounds the temporary arrays (about 200 bytes a point)
_BATCH = 1 << 18


def cell_samples(vertices, cells, samples: int = DEFAULT_SAMPLES):
    """Midpoint-rule points and weights over tri/quad cells.

    Parameters
    ----------
    vertices : (V, 3) float64
    cells : (N, 4) int64
        ``-1`` in the last column for a triangle.
    samples : int
        Points along each side, >= 1.

    Returns
    -------
    points : (N, samples**2, 3) float64
        Scene units, inside each cell.
    weights : (N, samples**2) float64
        Each row sums to 1 (area fractions).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    a, b, c = (vertices[cells[:, k]] for k in range(3))
    d = vertices[np.where(cells[:, 3] >= 0, cells[:, 3], cells[:, 2])]
    t = (np.arange(samples) + 0.5) / samples
    u, v = (x.reshape(-1) for x in np.meshgrid(t, t, indexing="ij"))
    u, v = u[None, :, None], v[None, :, None]
    a, b, c, d = (x[:, None, :] for x in (a, b, c, d))
    points = (1 - u) * (1 - v) * a + u * (1 - v) * b + u * v * c + (1 - u) * v * d
    du = (1 - v) * (b - a) + v * (c - d)
    dv = (1 - u) * (d - a) + u * (c - b)
    jac = np.linalg.norm(np.cross(du, dv), axis=2)
    total = jac.sum(axis=1, keepdims=True)
    weights = np.where(total > 0, jac / np.where(total > 0, total, 1.0), 1.0 / jac.shape[1])
    return points, weights


def _unoccluded(points, normals, light):
    """(N,) unshadowed irradiance factor of one light (per unit intensity or
    irradiance), and what the shadow ray needs: the light's position (point and
    spot) or the way towards it (directional)."""
    if isinstance(light, DirectionalLight):
        towards = -np.asarray(light.direction)
        cos = normals @ towards
        return np.maximum(cos, 0.0), None, towards
    p = np.asarray(light.position)
    to = p - points
    r2 = np.einsum("ij,ij->i", to, to)
    r = np.sqrt(r2)
    safe = np.where(r > 0, r, 1.0)
    cos = np.einsum("ij,ij->i", normals, to) / safe
    factor = np.where((r > 0) & (cos > 0), cos / np.where(r2 > 0, r2, 1.0), 0.0)
    if isinstance(light, SpotLight):
        ci = math.cos(math.radians(light.inner_deg))
        co = math.cos(math.radians(light.outer_deg))
        cos_axis = -(to @ np.asarray(light.direction)) / safe
        t = np.clip((cos_axis - co) / (ci - co), 0.0, 1.0)
        factor = factor * t * t
    if light.range is not None:
        factor = factor * np.clip(1 - (r / light.range) ** 4, 0.0, 1.0)
    return factor, p, None


def _split(lights):
    """The punctual lights (a sky's sun among them) and the skies of ``lights``."""
    punctual, skies = [], []
    for light in lights:
        if isinstance(light, Sky):
            skies.append(light)
            if light.sun is not None:
                punctual.append(light.sun_light())
        else:
            punctual.append(light)
    return punctual, skies


def point_irradiance(points, normals, lights, rays) -> np.ndarray:
    """Direct irradiance from ``lights`` at surface points, shadows included.

    Parameters
    ----------
    points : (N, 3) array_like
        Receiver points on the scene's surfaces, scene units.
    normals : (N, 3) array_like
        Their unit front normals.
    lights : sequence of PointLight, SpotLight, DirectionalLight, Sky
        A sky is sampled with ``Sky.rays`` directions at each point.
    rays : RayScene
        The scene's occluders; shadow rays are lifted off the receiver by
        ``rays.eps`` along its normal (:meth:`RayScene.visible`).

    Returns
    -------
    (N, 3) float64
        Irradiance per RGB channel, W per square scene unit (intensity in
        W sr^-1, irradiance in W m^-2 with lengths in scene units).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    lights, skies = _split(lights)
    out = np.zeros((len(points), 3))
    for sky in skies:
        out += sky_point_irradiance(points, normals, sky, rays)
    for light in lights:
        factor, position, towards = _unoccluded(points, normals, light)
        lit = np.nonzero(factor > 0)[0]
        if len(lit) == 0:
            continue
        value = np.asarray(light.irradiance if towards is not None else light.intensity)
        if getattr(rays, "has_glass", False):
            # through glass: the fraction of the light its panes pass, per channel
            if position is not None:
                passed = rays.transmitted(points[lit], position[None, :], normals_a=normals[lit])
            else:
                origin = points[lit] + rays.eps * normals[lit]
                passed = rays.transmittance(origin, np.broadcast_to(towards, origin.shape))
            out[lit] += factor[lit, None] * passed * value[None, :]
            continue
        if position is not None:
            seen = rays.visible(points[lit], position[None, :], normals_a=normals[lit])
        else:
            origin = points[lit] + rays.eps * normals[lit]
            seen = ~rays.occluded(origin, np.broadcast_to(towards, origin.shape))
        lit = lit[seen]
        out[lit] += factor[lit, None] * value[None, :]
    return out


def cell_irradiance(vertices, cells, normals, lights, rays, *,
                    samples: int = DEFAULT_SAMPLES) -> np.ndarray:
    """Area-mean direct irradiance (N, 3) over tri/quad cells (module notes), W per square unit.

    ``normals`` (N, 3) are the cells' unit front normals; the cells are
    processed in batches so memory stays bounded whatever their number.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(cells), 3))
    if not lights or len(cells) == 0:
        return out
    lights, skies = _split(lights)
    for sky in skies:
        out += sky_cell_irradiance(vertices, cells, normals, sky, rays, samples=samples)
    if not lights:
        return out
    for sl, w, h in _cell_points(vertices, cells, normals, lights, rays, samples):
        out[sl] += np.einsum("ek,ekc->ec", w, h)
    return out


def _cell_points(vertices, cells, normals, lights, rays, samples):
    """Per batch of cells: their slice, quadrature weights (n, k) and the direct
    irradiance at their k points (n, k, 3), the batches sized to ``_BATCH`` points."""
    k = samples * samples
    step = max(1, _BATCH // k)
    for s in range(0, len(cells), step):
        sl = slice(s, min(len(cells), s + step))
        pts, w = cell_samples(vertices, cells[sl], samples)
        n = np.repeat(normals[sl], k, axis=0)
        yield sl, w, point_irradiance(pts.reshape(-1, 3), n, lights, rays).reshape(-1, k, 3)


def cell_irradiance_spread(vertices, cells, normals, lights, rays, *,
                           samples: int = DEFAULT_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
    """Area-mean direct irradiance over tri/quad cells and its spread over the same points.

    The mean is :func:`cell_irradiance`'s (the same points, weights and shadow
    rays, so the same numbers); the spread, the largest minus the smallest of
    the ``samples**2`` point values, says how far the light varies inside a
    cell: a shadow edge across it, or a light close by. Hierarchical radiosity
    splits a cell while its reflected spread times its area is above its
    tolerance.

    Parameters
    ----------
    vertices : (V, 3) float64
    cells : (N, 4) int64
        ``-1`` in the last column for a triangle.
    normals : (N, 3) float64
        Unit front normals.
    lights : sequence of PointLight, SpotLight, DirectionalLight
    rays : RayScene
    samples : int

    Returns
    -------
    mean, spread : (N, 3) float64
        W per square scene unit, per RGB channel.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 4)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    mean = np.zeros((len(cells), 3))
    spread = np.zeros((len(cells), 3))
    if not lights or len(cells) == 0:
        return mean, spread
    for sl, w, h in _cell_points(vertices, cells, normals, lights, rays, samples):
        mean[sl] = np.einsum("ek,ekc->ec", w, h)
        spread[sl] = h.max(axis=1) - h.min(axis=1)
    return mean, spread


def _ray_scene(mesh, transmission=None):
    from ..rays import RayScene
    return RayScene(mesh.vertices, mesh.patches, transmission=transmission)


def patch_transmission(scene, mesh) -> np.ndarray | None:
    """(P, 3) thin-pane transmission of each of ``mesh``'s patches, from its surface's
    material (:meth:`radiosity.scene.Scene.surface_transmission`); None without glass.
    The ``transmission`` of a :class:`radiosity.rays.RayScene` over ``mesh.patches``."""
    per_surface = scene.surface_transmission()
    if per_surface is None:
        return None
    index = {s.name: k for k, s in enumerate(scene.surfaces)}
    t = np.array([per_surface[index[name]] for name in mesh.surface_names]).reshape(-1, 3)
    return t[mesh.patch_surface]


def element_irradiance(mesh, lights, elements=None, *, rays=None,
                       samples: int = DEFAULT_SAMPLES, transmission=None) -> np.ndarray:
    """Area-mean direct irradiance (n, 3) of a mesh's elements from ``lights``.

    Parameters
    ----------
    mesh : Mesh
    lights : sequence of PointLight, SpotLight, DirectionalLight, Sky
    elements : (n,) int array_like, optional
        Which elements (default all).
    rays : RayScene, optional
        Default: one built over the mesh's patches.
    samples : int
        Grid points along each side of an element.
    transmission : (P, 3) array_like, optional
        Per patch, for the ray scene built when ``rays`` is not given
        (:func:`patch_transmission`); None: no glass.

    Returns
    -------
    (n, 3) float64
        W per square scene unit.
    """
    if elements is None:
        elements = np.arange(mesh.n_elements)
    elements = np.asarray(elements, dtype=np.int64)
    if not lights or len(elements) == 0:
        return np.zeros((len(elements), 3))
    rays = _ray_scene(mesh, transmission) if rays is None else rays
    return cell_irradiance(mesh.vertices, mesh.elements[elements],
                           mesh.element_normal[elements], lights, rays, samples=samples)


def patch_irradiance(mesh, element_h) -> np.ndarray:
    """(P, 3) area means over each patch of its elements' irradiance ``element_h`` (E, 3)."""
    a = mesh.element_area
    h = np.zeros((mesh.n_patches, 3))
    np.add.at(h, mesh.element_patch, np.asarray(element_h) * a[:, None])
    area = np.bincount(mesh.element_patch, weights=a, minlength=mesh.n_patches)
    return h / np.where(area > 0, area, 1.0)[:, None]
