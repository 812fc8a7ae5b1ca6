"""Direct irradiance from emissive polygons at points, against closed forms."""

import math

import numpy as np
import pytest

from radiosity.formfactors.area_lights import (AreaEmitters, area_light_irradiance,
                                               unoccluded_irradiance)
from radiosity.formfactors.closed_forms import differential_to_rectangle_corner
from radiosity.rays import RayScene

L = np.array([3.0, 2.0, 1.0])


def _square(x0, x1, y0, y1, h, facing_down=True):
    """A square emitter at height h over the xy plane, as two triangles."""
    a, b, c, d = (x0, y0, h), (x1, y0, h), (x1, y1, h), (x0, y1, h)
    tri = np.array([[a, c, b], [a, d, c]] if facing_down else [[a, b, c], [a, c, d]], float)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(n, axis=1)
    return AreaEmitters(tri, np.tile(L, (2, 1)), n / (2 * area[:, None]), area)


def _point_to_square(px, py, x0, x1, y0, y1, h):
    """pi x the form factor from a point under a parallel rectangle (corner superposition)."""
    # signed corner rectangles: F(rect) = sum over corners of +-F(corner rect)
    def corner(dx, dy):
        if dx == 0 or dy == 0:
            return 0.0
        return math.copysign(1, dx) * math.copysign(1, dy) * \
            differential_to_rectangle_corner(abs(dx), abs(dy), h)
    total = corner(x1 - px, y1 - py) - corner(x0 - px, y1 - py) - corner(x1 - px, y0 - py) \
        + corner(x0 - px, y0 - py)
    return math.pi * total


@pytest.mark.parametrize("px, py", [(0.5, 0.5), (0.1, 0.8), (2.0, -1.0), (0.0, 0.0)])
def test_unoccluded_irradiance_is_the_point_to_rectangle_form_factor(px, py):
    em = _square(0.0, 1.0, 0.0, 1.0, 0.7)
    got = unoccluded_irradiance([[px, py, 0.0]], [[0.0, 0.0, 1.0]], em)[0]
    want = _point_to_square(px, py, 0.0, 1.0, 0.0, 1.0, 0.7) * L
    assert got == pytest.approx(want, rel=1e-9)


def test_a_tilted_receiver_sees_only_the_part_above_its_horizon():
    # facing +x from x = 0.5: the half x > 0.5 only, which is a rectangle over a tilted
    # plane: compare with the sample mean of cos over it instead of a closed form
    em = _square(0.0, 1.0, 0.0, 1.0, 0.5)
    x = np.array([[0.5, 0.5, 0.0]])
    n = np.array([[1.0, 0.0, 0.0]])
    got = unoccluded_irradiance(x, n, em)[0, 0] / L[0]
    # midpoint rule over the visible half, integrand cos_x cos_y / r^2
    g = (np.arange(400) + 0.5) / 400
    u, v = np.meshgrid(0.5 + 0.5 * g, g)
    d = np.stack([u - 0.5, v - 0.5, np.full_like(u, 0.5)], axis=-1)
    r2 = (d ** 2).sum(-1)
    f = (d[..., 0] / np.sqrt(r2)) * (0.5 / np.sqrt(r2)) / r2
    assert got == pytest.approx(f.mean() * 0.5, rel=1e-4)


def test_a_receiver_behind_a_one_sided_light_gets_nothing():
    em = _square(0.0, 1.0, 0.0, 1.0, 0.5, facing_down=False)      # emits upwards
    rays = RayScene(em.triangles.reshape(-1, 3), np.array([[0, 1, 2, -1], [3, 4, 5, -1]]))
    got = area_light_irradiance([[0.5, 0.5, 0.0]], [[0.0, 0.0, 1.0]], em, rays, samples=8)
    assert np.all(got == 0.0)


def _scene_rays(em, occluder=None):
    verts = [em.triangles.reshape(-1, 3)]
    cells = [np.array([[0, 1, 2, -1], [3, 4, 5, -1]])]
    if occluder is not None:
        verts.append(np.asarray(occluder, float))
        cells.append(np.array([[6, 7, 8, 9]]))
    return RayScene(np.concatenate(verts), np.concatenate(cells))


def test_unshadowed_points_get_the_closed_form_exactly_with_one_sample():
    em = _square(0.0, 1.0, 0.0, 1.0, 0.7)
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.uniform(-1, 2, 50), rng.uniform(-1, 2, 50), np.zeros(50)])
    n = np.tile([0.0, 0.0, 1.0], (50, 1))
    got = area_light_irradiance(x, n, em, _scene_rays(em), samples=1)
    assert got == pytest.approx(unoccluded_irradiance(x, n, em), rel=1e-12)


def test_a_plate_hiding_half_the_light_halves_it_and_samples_converge():
    # the plate covers y < 0.5 at mid height: by symmetry the point under the centre sees
    # exactly half of the cosine-weighted solid angle
    em = _square(0.0, 1.0, 0.0, 1.0, 1.0)
    plate = [(-5, -5, 0.5), (5, -5, 0.5), (5, 0.5, 0.5), (-5, 0.5, 0.5)]
    rays = _scene_rays(em, plate)
    x, n = np.array([[0.5, 0.5, 0.0]]), np.array([[0.0, 0.0, 1.0]])
    full = unoccluded_irradiance(x, n, em)[0]
    errors = []
    for samples in (16, 256):
        got = area_light_irradiance(x, n, em, rays, samples=samples, seed=3)[0]
        errors.append(abs(got[0] / full[0] - 0.5))
    assert errors[1] < 0.01
    assert errors[1] <= errors[0]


def test_samples_are_deterministic_and_follow_the_seed():
    em = _square(0.0, 1.0, 0.0, 1.0, 1.0)
    plate = [(-5, -5, 0.5), (5, -5, 0.5), (5, 0.5, 0.5), (-5, 0.5, 0.5)]
    rays = _scene_rays(em, plate)
    x = np.column_stack([np.linspace(0, 1, 20), np.full(20, 0.5), np.zeros(20)])
    n = np.tile([0.0, 0.0, 1.0], (20, 1))
    a = area_light_irradiance(x, n, em, rays, samples=4, seed=5)
    b = area_light_irradiance(x, n, em, rays, samples=4, seed=5)
    c = area_light_irradiance(x, n, em, rays, samples=4, seed=6)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
