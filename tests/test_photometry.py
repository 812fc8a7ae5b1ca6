"""Photometric outputs against closed forms: lux of a point light and of an emissive
ceiling over a black floor, the luminous weighting, the work plane's grid, the units."""

import math

import numpy as np
import pytest

from radiosity.formfactors.closed_forms import differential_to_rectangle_corner
from radiosity.lights import PointLight
from radiosity.studies.photometry import (LUMINOUS_EFFICACY, PHOTOPIC_RGB, PhotometryError,
                                  element_illuminance, element_luminance, en12464_spacing,
                                  luminous, work_plane, work_plane_grid)
from radiosity.pipeline.runner import Settings, solve_scene
from radiosity.scene import Material, Scene, Surface

BLACK = {"black": Material("black", diffuse=[0, 0, 0])}


def floor_quad(half: float, y: float = 0.0):
    # counter-clockwise seen from above: faces +y
    return [[-half, y, -half], [-half, y, half], [half, y, half], [half, y, -half]]


def solved(scene, patches=16):
    return solve_scene(scene, Settings(patches=patches, discontinuities=False))


def test_grey_watt_is_683_lumens_and_weights_are_photopic_y():
    assert luminous([1.0, 1.0, 1.0]) == pytest.approx(LUMINOUS_EFFICACY)
    # green carries most of the luminous weight, blue least (CIE photopic curve)
    y = [luminous(np.eye(3)[k]) for k in range(3)]
    assert y[1] > y[0] > y[2]
    assert PHOTOPIC_RGB.sum() == pytest.approx(1.0)


def test_point_light_over_a_black_plane_is_i_cos_over_r_squared():
    I, H, h = 40.0, 3.0, 0.8
    light = PointLight([0.3, H, -0.2], [I, I, I])
    sc = Scene([Surface.from_polygons("floor", "black", [floor_quad(20.0)])], dict(BLACK),
               lights=(light,), units="m")
    wp = work_plane(solved(sc), h, spacing=0.5, border=17.0)
    p = wp.points
    assert len(p) == 144 and np.allclose(p[:, 1], h)
    d = np.asarray(light.position) - p
    r = np.linalg.norm(d, axis=1)
    expected = LUMINOUS_EFFICACY * I * (d[:, 1] / r) / r ** 2
    assert np.allclose(wp.illuminance, expected, rtol=1e-9)
    assert wp.uniformity == pytest.approx(expected.min() / expected.mean(), rel=1e-9)


def test_emissive_ceiling_over_a_black_floor_is_the_parallel_rectangle_form_factor():
    L, H, h, a, b = 2.0, 2.5, 0.75, 3.0, 2.0
    ceiling = [[0, H, 0], [a, H, 0], [a, H, b], [0, H, b]]      # faces -y (down)
    mats = {**BLACK, "panel": Material("panel", diffuse=[0, 0, 0], emission=[L, L, L])}
    sc = Scene([Surface.from_polygons("floor", "black", [[[0, 0, 0], [0, 0, b], [a, 0, b],
                                                          [a, 0, 0]]]),
                Surface.from_polygons("ceiling", "panel", [ceiling])], mats, units="m")
    wp = work_plane(solved(sc, patches=60), h, spacing=0.4, border=0.2)
    x, z = wp.points[:, 0], wp.points[:, 2]
    c = H - h
    # four corner rectangles around the point's foot on the ceiling (Howell B-3)
    F = sum(differential_to_rectangle_corner(u, v, c)
            for u in (x, a - x) for v in (z, b - z))
    expected = LUMINOUS_EFFICACY * math.pi * L * F
    assert np.allclose(wp.illuminance, expected, rtol=1e-7)


def test_an_emissive_ceiling_seen_through_a_tinted_pane_gives_t_times_its_light():
    L, H, h, a, b = 2.0, 2.5, 0.75, 3.0, 2.0
    t = (0.8, 0.6, 0.4)
    ceiling = [[0, H, 0], [a, H, 0], [a, H, b], [0, H, b]]      # faces -y (down)
    pane = [[-1, 1.5, -1], [a + 1, 1.5, -1], [a + 1, 1.5, b + 1], [-1, 1.5, b + 1]]
    mats = {**BLACK, "panel": Material("panel", diffuse=[0, 0, 0], emission=[L, L, L]),
            "glass": Material("glass", diffuse=[0, 0, 0], transmission=t)}

    def plane(with_pane):
        extra = [Surface.from_polygons("pane", "glass", [pane])] if with_pane else []
        sc = Scene([Surface.from_polygons("floor", "black", [[[0, 0, 0], [0, 0, b], [a, 0, b],
                                                              [a, 0, 0]]]),
                    Surface.from_polygons("ceiling", "panel", [ceiling]), *extra], mats,
                   units="m")
        return work_plane(solved(sc, patches=60), h, spacing=0.4, border=0.2).irradiance

    # black pane and floor: the panel's light reaches the plane only straight through
    np.testing.assert_allclose(plane(True), plane(False) * np.array(t), rtol=1e-9)


def test_element_luminance_and_illuminance_agree_with_the_emission_and_the_light():
    I, H = 10.0, 2.0
    light = PointLight([0.0, H, 0.0], [I, I, I])
    mats = {"grey": Material("grey", diffuse=[0.5, 0.5, 0.5])}
    sc = Scene([Surface.from_polygons("floor", "grey", [floor_quad(0.05)])], mats,
               lights=(light,), units="m")
    r = solved(sc, patches=1)
    # a small patch straight under the light: E ~ I / H^2, L = rho E / pi
    ill = element_illuminance(r)
    lum = element_luminance(r)
    assert np.allclose(ill, LUMINOUS_EFFICACY * I / H ** 2, rtol=2e-3)
    assert np.allclose(lum, 0.5 * ill / math.pi, rtol=1e-9)


def test_photometric_outputs_refuse_a_scene_not_in_metres():
    mats = {"white": Material("white", diffuse=[0.5, 0.5, 0.5], emission=[1, 1, 1])}
    for units, said in ((None, "states no length unit"), ("mm", "is in mm")):
        sc = Scene([Surface.from_polygons("floor", "white", [floor_quad(1.0)])], dict(mats),
                   units=units)
        with pytest.raises(PhotometryError, match=said):
            work_plane(solved(sc, patches=4), 0.8)


def test_work_plane_grid_leaves_out_furniture_the_plane_cuts_and_keeps_the_spacing():
    from radiosity.errors import SceneError
    # a 4 x 3 m floor and a 1 x 1 m, 1.5 m tall block without a bottom face in it
    x0, x1, z0, z1, top = 1.5, 2.5, 1.0, 2.0, 1.5
    block = [[[x0, top, z0], [x0, top, z1], [x1, top, z1], [x1, top, z0]],
             [[x0, 0, z0], [x0, 0, z1], [x0, top, z1], [x0, top, z0]],
             [[x1, 0, z0], [x1, top, z0], [x1, top, z1], [x1, 0, z1]],
             [[x0, 0, z0], [x0, top, z0], [x1, top, z0], [x1, 0, z0]],
             [[x0, 0, z1], [x1, 0, z1], [x1, top, z1], [x0, top, z1]]]
    mats = {"grey": Material("grey", diffuse=[0.5, 0.5, 0.5])}
    sc = Scene([Surface.from_polygons("floor", "grey", [[[0, 0, 0], [0, 0, 3], [4, 0, 3],
                                                         [4, 0, 0]]]),
                Surface.from_polygons("block", "grey", block)], mats, units="m")
    g = work_plane_grid(sc, 0.8, border=0.5)
    p = g.points
    inside = (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 2] > z0) & (p[:, 2] < z1)
    assert not inside.any() and (~g.inside).sum() > 0
    assert p[:, 0].min() > 0.5 and p[:, 0].max() < 3.5 and p[:, 2].min() > 0.5
    dx, dz = g.spacing
    assert max(dx, dz) <= en12464_spacing(3.0) + 1e-12
    with pytest.raises(PhotometryError, match="border"):
        work_plane_grid(sc, 0.8, border=2.0)
    with pytest.raises(SceneError, match="unknown length unit"):
        Scene(sc.surfaces, mats, units="furlong")


def test_work_plane_on_a_named_surface_lies_on_its_top_and_over_it_only():
    I, H = 5.0, 2.0
    light = PointLight([0.0, H, 0.0], [I, I, I])
    desk = [[-0.6, 0.72, -0.4], [-0.6, 0.72, 0.4], [0.6, 0.72, 0.4], [0.6, 0.72, -0.4]]
    sc = Scene([Surface.from_polygons("floor", "black", [floor_quad(3.0)]),
                Surface.from_polygons("desk", "black", [desk])], dict(BLACK),
               lights=(light,), units="m")
    wp = work_plane(solved(sc), 0.0, surface="desk", spacing=0.1)
    p = wp.points
    assert np.all(np.abs(p[:, 0]) < 0.6) and np.all(np.abs(p[:, 2]) < 0.4) and len(p) == 96
    assert np.allclose(p[:, 1], 0.72, atol=1e-4)
    d = np.asarray(light.position) - p
    r = np.linalg.norm(d, axis=1)
    assert np.allclose(wp.illuminance, LUMINOUS_EFFICACY * I * d[:, 1] / r ** 3, rtol=1e-4)
    with pytest.raises(PhotometryError, match="no surface of that name"):
        work_plane(solved(sc), 0.0, surface="chair")


def test_a_bad_height_spacing_or_a_huge_grid_is_one_photometry_error():
    sc = Scene([Surface.from_polygons("floor", "black", [floor_quad(2.0)])], dict(BLACK), units="m")
    for kw, said in (({"height": float("nan")}, "height"), ({"height": 0.0}, "height"),
                     ({"height": 0.8, "spacing": -1.0}, "spacing"),
                     ({"height": 0.8, "spacing": 1e-4}, "more than")):
        with pytest.raises(PhotometryError, match=said):
            work_plane_grid(sc, **kw)
