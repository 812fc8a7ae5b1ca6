"""Direct irradiance from the sky at points and elements: closed forms of the hemisphere and of openings."""

import math

import numpy as np
import pytest

from radiosity.formfactors.closed_forms import differential_to_rectangle_corner as corner
from radiosity.formfactors.direct_light import element_irradiance, point_irradiance
from radiosity.formfactors.sky_light import directions_per_point
from radiosity.meshing import mesh_scene
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface
from radiosity.lights.sky import Sky

MAT = {"m": Material("m", diffuse=0.5)}


def _quad(*p):
    return [tuple(float(x) for x in q) for q in p]


def _plane(normal_axis="y", half=1.0):
    h = half
    if normal_axis == "y":          # facing +y
        q = _quad((-h, 0, h), (h, 0, h), (h, 0, -h), (-h, 0, -h))
    else:                           # facing +x, vertical
        q = _quad((0, -h, -h), (0, h, -h), (0, h, h), (0, -h, h))
    return Surface.from_polygons("plane", "m", [q])


def _mesh(surfaces, max_edge):
    return mesh_scene(Scene(surfaces, MAT), max_edge=max_edge)


def _roof_box(a, h, b=1.0):
    """The inside of a box [-b, b] x [0, h] x [-b, b] with a square opening [-a, a]^2 in its roof."""
    def down(x0, x1, z0, z1):
        return _quad((x0, h, z0), (x1, h, z0), (x1, h, z1), (x0, h, z1))
    polys = [_quad((-b, 0, b), (b, 0, b), (b, 0, -b), (-b, 0, -b)),
             down(-b, b, -b, -a), down(-b, b, a, b), down(-b, -a, -a, a), down(a, b, -a, a),
             _quad((-b, 0, -b), (b, 0, -b), (b, h, -b), (-b, h, -b)),
             _quad((b, 0, b), (-b, 0, b), (-b, h, b), (b, h, b)),
             _quad((-b, 0, b), (-b, 0, -b), (-b, h, -b), (-b, h, b)),
             _quad((b, 0, -b), (b, 0, b), (b, h, b), (b, h, -b))]
    return Surface.from_polygons("box", "m", polys)


def test_a_horizontal_plane_under_a_uniform_sky_gets_pi_L():
    L = 2.5
    m = _mesh([_plane()], 0.5)
    H = element_irradiance(m, [Sky.uniform(L)])
    assert H == pytest.approx(np.full_like(H, math.pi * L), rel=1e-12)


def test_a_horizontal_plane_under_an_overcast_sky_gets_7_pi_Lz_over_9():
    Lz = 3.0
    m = _mesh([_plane()], 0.5)
    H = element_irradiance(m, [Sky.overcast(Lz)])
    assert np.abs(H / (7 * math.pi * Lz / 9) - 1).max() < 0.01


def test_a_vertical_plane_gets_half_the_uniform_sky():
    L = 1.0
    m = _mesh([_plane("x")], 0.5)
    H = element_irradiance(m, [Sky.uniform(L)])
    assert np.abs(H / (math.pi * L / 2) - 1).max() < 0.02


@pytest.mark.parametrize("az, el", [(30.0, 15.0), (200.0, 60.0)])
def test_the_clear_sky_on_an_open_plane_integrates_to_the_irradiance_it_is_scaled_to(az, el):
    E = 10000.0
    m = _mesh([_plane()], 0.5)
    H = element_irradiance(m, [Sky.clear(az, el, irradiance=E)])
    # the sampler against the quadrature the sky was scaled by; near the sun's
    # cusp one element's 1089 rays scatter by 0.4% (measured; worst of 64 elements 1.2%)
    assert np.abs(H.mean(axis=0) / E - 1).max() < 0.005
    assert np.abs(H / E - 1).max() < 0.03


def test_a_closed_box_gets_nothing_from_the_sky():
    m = _mesh([_roof_box(0.3, 1.0)], 0.5)
    closed = Surface.from_polygons("lid", "m", [_quad((-0.3, 1, -0.3), (0.3, 1, -0.3),
                                                      (0.3, 1, 0.3), (-0.3, 1, 0.3))])
    m = _mesh([_roof_box(0.3, 1.0), closed], 0.5)
    H = element_irradiance(m, [Sky.uniform(1.0, ground=0.5)])
    assert np.all(H == 0)


@pytest.mark.parametrize("x, z", [(0.0, 0.0), (0.2, 0.1), (-0.5, 0.6)])
def test_a_point_below_a_roof_opening_gets_L_pi_times_its_view_factor(x, z):
    a, h, L = 0.3, 1.0, 2.0
    m = _mesh([_roof_box(a, h)], 0.5)
    rays = RayScene(m.vertices, m.patches)
    H = point_irradiance([(x, 0.0, z)], [(0, 1.0, 0)], [Sky.uniform(L, rays=1 << 14)], rays)
    # the opening split at the point's foot into four rectangles, each with a corner above it
    # (signed sides: a rectangle beyond the opening's edge is taken away)
    F = sum(np.sign(u) * np.sign(v) * corner(abs(u), abs(v), h)
            for u in (a - x, a + x) for v in (a - z, a + z))
    # 16384 stratified rays: the measured noise is 0.3% to 0.8% (20 seeds)
    assert H[0] == pytest.approx(np.full(3, L * math.pi * F), rel=0.02)


def test_a_floor_element_below_the_opening_is_lit_and_one_in_its_shadow_less():
    m = _mesh([_roof_box(0.3, 1.0)], 0.25)
    H = element_irradiance(m, [Sky.uniform(1.0)])[:, 0]
    floor = m.element_normal[:, 1] > 0.5
    centre = floor & (np.abs(m.element_centroid[:, [0, 2]]).max(axis=1) < 0.2)
    corner_ = floor & (np.abs(m.element_centroid[:, [0, 2]]).min(axis=1) > 0.8)
    ceiling = m.element_normal[:, 1] < -0.5
    assert centre.any() and corner_.any()
    assert H[centre].min() > H[corner_].max() > 0
    assert np.all(H[ceiling] == 0)           # it faces the black ground: nothing


def test_the_rays_per_element_are_bounded():
    sky = Sky.uniform(1.0, rays=576, max_rays=9 * 16 * 1000)
    assert directions_per_point(sky, 100, 9) == 8                  # 576 rays each
    with pytest.warns(UserWarning, match="over the bound"):
        k = directions_per_point(sky, 1000, 9)
    assert 1000 * 9 * k * k <= sky.max_rays
