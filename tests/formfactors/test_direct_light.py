"""Direct irradiance from point, spot and directional lights at mesh elements."""

import math

import numpy as np
import pytest

from radiosity.formfactors.direct_light import element_irradiance, point_irradiance
from radiosity.lights import DirectionalLight, PointLight, SpotLight, light_power
from radiosity.meshing import mesh_scene
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface

MAT = {"m": Material("m", diffuse=0.5)}


def _floor(half, y=0.0, name="floor"):
    """A square of side 2 * half in the plane y, facing +y."""
    h = half
    return Surface.from_polygons(name, "m", [[(-h, y, h), (h, y, h), (h, y, -h), (-h, y, -h)]])


def _mesh(surfaces, max_edge):
    return mesh_scene(Scene(surfaces, MAT), max_edge=max_edge)


def _rect_solid_angle(x0, x1, z0, z1, h):
    """Solid angle of the rectangle [x0, x1] x [z0, z1] seen from height h above the origin."""
    f = lambda x, z: math.atan(x * z / (h * math.sqrt(x * x + z * z + h * h)))  # noqa: E731
    return f(x1, z1) - f(x0, z1) - f(x1, z0) + f(x0, z0)


def _element_boxes(mesh):
    c = mesh.vertices[mesh.elements]          # the floor's elements are quads
    return c[..., 0].min(1), c[..., 0].max(1), c[..., 2].min(1), c[..., 2].max(1)


def _box(mesh, slack=1e-9):
    """Element bounds in x and z, shrunk by ``slack`` against rounding in the mesher."""
    x0, x1, z0, z1 = _element_boxes(mesh)
    return x0 + slack, x1 - slack, z0 + slack, z1 - slack


def _point_light_errors(max_edge, h=2.0, intensity=3.0):
    mesh = _mesh([_floor(4.0)], max_edge)
    H = element_irradiance(mesh, [PointLight((0, h, 0), intensity)])
    x0, x1, z0, z1 = _element_boxes(mesh)
    # the mean of I h / r^3 over an element is I times its solid angle over its area
    exact = np.array([intensity * _rect_solid_angle(*b, h) for b in zip(x0, x1, z0, z1)])
    exact /= mesh.element_area
    return np.abs(H[:, 0] / exact - 1).max(), H, mesh


def test_point_light_on_a_plane_gives_the_element_mean_of_I_h_over_r_cubed():
    err, H, mesh = _point_light_errors(1.0)
    assert err < 0.01
    assert np.allclose(H[:, 0], H[:, 1]) and np.allclose(H[:, 1], H[:, 2])
    # and the centroid value I h / r^3, to the element size squared over h^2
    r = np.linalg.norm(mesh.element_centroid - [0, 2, 0], axis=1)
    assert np.abs(H[:, 0] / (3.0 * 2 / r ** 3) - 1).max() < (1.0 / 2.0) ** 2


def test_point_light_element_error_falls_as_the_element_size_squared():
    # second order: halving the elements quarters the error, once they are small next to h
    coarse, _, _ = _point_light_errors(0.5)
    fine, _, _ = _point_light_errors(0.25)
    assert coarse / fine > 3.3


def test_an_occluder_casts_the_shadow_its_projection_from_the_light_predicts():
    floor = _floor(4.0)
    blocker = _floor(0.5, y=1.0, name="blocker")     # light at y = 2: shadow [-1, 1]^2
    mesh = _mesh([floor, blocker], 0.25)
    light = [PointLight((0, 2, 0), 5.0)]
    H = element_irradiance(mesh, light)
    on_floor = mesh.element_surface == mesh.surface_names.index("floor")
    # the same elements with rays that see the floor alone: no blocker
    free = element_irradiance(mesh, light, rays=RayScene(mesh.vertices, mesh.patches[
        mesh.patch_surface == mesh.surface_names.index("floor")]))
    x0, x1, z0, z1 = _box(mesh)
    inside = on_floor & (x0 >= -1) & (x1 <= 1) & (z0 >= -1) & (z1 <= 1)
    outside = on_floor & ((x0 >= 1) | (x1 <= -1) | (z0 >= 1) | (z1 <= -1))
    assert inside.sum() == 64 and np.all(H[inside] == 0)
    assert np.all(free[inside] > 0)
    assert np.array_equal(H[outside], free[outside]) and np.all(H[outside] > 0)


def test_a_surface_behind_its_light_gets_nothing():
    mesh = _mesh([_floor(2.0)], 1.0)
    assert np.all(element_irradiance(mesh, [PointLight((0, -1, 0), 5.0)]) == 0)
    assert np.all(element_irradiance(mesh, [DirectionalLight((0, 1, 0), 5.0)]) == 0)


def test_spot_light_lights_nothing_outside_its_outer_cone():
    h, outer = 1.0, 30.0
    mesh = _mesh([_floor(3.0)], 0.125)
    spot = SpotLight((0, h, 0), (0, -1, 0), 2.0, inner_deg=20.0, outer_deg=outer)
    H = element_irradiance(mesh, [spot])[:, 0]
    corners = mesh.vertices[mesh.elements]
    rho = np.hypot(corners[..., 0], corners[..., 2])
    near, far = rho.min(axis=1), rho.max(axis=1)
    assert np.all(H[near > h * math.tan(math.radians(outer))] == 0)
    # inside the inner cone a spot is a point light
    inner = far < h * math.tan(math.radians(20.0))
    point = element_irradiance(mesh, [PointLight((0, h, 0), 2.0)])[:, 0]
    assert inner.sum() > 4 and np.allclose(H[inner], point[inner])
    # in between it lies between 0 and the point light
    assert np.all((H <= point + 1e-15) & (H >= 0))


def test_spot_light_power_on_a_plane_that_catches_all_of_it():
    # the falloff integrated over the sphere, in closed form, vs the sum of A H
    mesh = _mesh([_floor(1.0)], 0.05)
    spot = SpotLight((0, 0.5, 0), (0, -1, 0), 2.0, inner_deg=25.0, outer_deg=50.0)
    H = element_irradiance(mesh, [spot])[:, 0]
    assert (H * mesh.element_area).sum() == pytest.approx(light_power(spot)[0], rel=3e-3)


def test_directional_light_gives_E_cos_theta_on_a_tilted_plane():
    tilt = math.radians(35.0)
    n = np.array([0.0, math.cos(tilt), math.sin(tilt)])
    u = np.array([1.0, 0.0, 0.0])
    w = np.cross(n, u)
    quad = [tuple(a * u + b * w) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    surf = Surface.from_polygons("slope", "m", [quad])
    mesh = _mesh([surf], 0.5)
    assert np.allclose(mesh.element_normal, n)
    d = np.array([0.3, -1.0, 0.2])
    sun = DirectionalLight(d, (2.0, 1.0, 0.5))
    H = element_irradiance(mesh, [sun])
    cos = -n @ d / np.linalg.norm(d)
    assert np.allclose(H, np.array([2.0, 1.0, 0.5]) * cos)


def test_a_directional_light_is_shadowed_by_an_occluder_between_it_and_the_plane():
    floor, blocker = _floor(3.0), _floor(1.0, y=1.0, name="blocker")
    mesh = _mesh([floor, blocker], 0.5)
    H = element_irradiance(mesh, [DirectionalLight((0, -1, 0), 4.0)])[:, 0]
    on_floor = mesh.element_surface == mesh.surface_names.index("floor")
    x0, x1, z0, z1 = _box(mesh)
    under = on_floor & (x0 >= -1) & (x1 <= 1) & (z0 >= -1) & (z1 <= 1)
    assert under.sum() == 16 and np.all(H[under] == 0)
    assert np.allclose(H[on_floor & ~under], 4.0) and np.allclose(H[~on_floor], 4.0)


def test_point_irradiance_is_additive_over_lights():
    mesh = _mesh([_floor(2.0)], 1.0)
    rays = RayScene(mesh.vertices, mesh.patches)
    p, n = mesh.element_centroid, mesh.element_normal
    a, b = PointLight((0.3, 1, 0), 1.0), SpotLight((0, 2, 0.1), (0, -1, 0), 4.0, 10, 60)
    both = point_irradiance(p, n, [a, b], rays)
    assert np.allclose(both, point_irradiance(p, n, [a], rays) + point_irradiance(p, n, [b], rays))


def test_a_shadow_edge_through_an_element_leaves_it_partly_lit():
    floor, blocker = _floor(4.0), _floor(0.5, y=1.0, name="blocker")
    mesh = _mesh([floor, blocker], 0.25)
    # light at x = 0.1: the shadow is x in [-1.1, 0.9], edges through the middle of elements
    light = [PointLight((0.1, 2, 0), 5.0)]
    H = element_irradiance(mesh, light)[:, 0]
    floor_id = mesh.surface_names.index("floor")
    on_floor = mesh.element_surface == floor_id
    free = element_irradiance(mesh, light, rays=RayScene(
        mesh.vertices, mesh.patches[mesh.patch_surface == floor_id]))[:, 0]
    x0, x1, z0, z1 = _box(mesh)
    cut = on_floor & (z0 >= -1) & (z1 <= 1) & (((x0 < -1.1) & (x1 > -1.1)) | ((x0 < 0.9) & (x1 > 0.9)))
    assert cut.sum() == 16
    assert np.all((H[cut] > 0.2 * free[cut]) & (H[cut] < 0.8 * free[cut]))


def test_a_light_with_a_range_lights_nothing_past_it():
    mesh = _mesh([_floor(3.0)], 0.25)
    light = PointLight((0, 1, 0), 2.0, range=2.0)
    H = element_irradiance(mesh, [light])[:, 0]
    corners = mesh.vertices[mesh.elements]
    nearest = np.linalg.norm(corners - [0, 1, 0], axis=2).min(axis=1)
    # a point of an element is at least its distance from the nearest corner, less its size
    assert np.all(H[nearest > 2.0 + 0.25 * math.sqrt(2)] == 0) and np.all(H[nearest < 1.5] > 0)
    assert np.any(nearest > 2.0 + 0.25 * math.sqrt(2))
    # never more than without the range
    free = element_irradiance(mesh, [PointLight((0, 1, 0), 2.0)])[:, 0]
    assert np.all(H <= free)
