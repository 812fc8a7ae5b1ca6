"""Glass: thin panes that pass a fraction T of the light, in the direct light, the sky,
the view pass and the energy balance."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.formfactors.direct_light import point_irradiance
from radiosity.formfactors.sky_light import sky_point_irradiance
from radiosity.io.gltf import parse_gltf
from radiosity.io.obj import parse_mtl
from radiosity.lights import PointLight
from radiosity.meshing import mesh_scene
from radiosity.raster import render_image
from radiosity.raster.specular import pane_reflectance, specular_image
from radiosity.rays import RayScene
from radiosity.scene import Camera, Material, Scene, Surface, expand_two_sided
from radiosity.lights.sky import Sky

sys.path.insert(0, str(Path(__file__).resolve().parent / "io"))
from gltf_doc import SQUARE_TRIS, Gltf  # noqa: E402


# --------------------------------------------------------------------------- model and readers

@pytest.mark.parametrize("kw, words", [
    (dict(transmission=(0.5, 1.2, 0.5)), "transmission"),
    (dict(transmission=-0.1), "transmission"),
    (dict(ior=0.5), "index of refraction"),
    (dict(ior=float("nan")), "index of refraction"),
])
def test_a_bad_transmission_or_ior_is_one_scene_error(kw, words):
    with pytest.raises(SceneError, match=words) as err:
        Material("g", diffuse=0.05, **kw)
    assert "\n" not in str(err.value)


def test_reflectance_plus_transmission_above_one_lowers_the_reflectance():
    with pytest.warns(UserWarning, match="lowered"):
        m = Material("g", diffuse=0.5, transmission=0.8)
    assert np.allclose(m.diffuse + m.transmission, 1.0)


def test_mtl_tf_under_illum_4_and_ni_are_read():
    m = parse_mtl("newmtl glass\nKd 0.05 0.05 0.05\nTf 0.9 0.9 0.9\nillum 4\nNi 1.52\n")["glass"]
    assert np.allclose(m.transmission, 0.9) and m.ior == pytest.approx(1.52)
    assert np.allclose(m.diffuse, 0.05)


def test_mtl_dissolve_gives_one_minus_d_and_an_opaque_tf_is_ignored():
    mats = parse_mtl("newmtl half\nKd 0.1 0.1 0.1\nd 0.25\n"
                     "newmtl tr\nKd 0.1 0.1 0.1\nTr 0.6\n"
                     "newmtl max\nKd 0.5 0.5 0.5\nTf 1 1 1\nillum 2\nNi 0\n")
    assert np.allclose(mats["half"].transmission, 0.75)
    assert np.allclose(mats["tr"].transmission, 0.6)
    # 3ds Max writes Tf 1 1 1 (and Ni 0) on opaque materials: not glass
    assert not mats["max"].is_transmitting and mats["max"].ior == 1.5


def _gltf(material):
    """A 2 x 2 floor of ``material`` (a glTF material object)."""
    g = Gltf()
    g.doc["materials"].append(material)
    floor = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
    g.node(mesh=g.mesh(g.primitive(floor, SQUARE_TRIS, index_dtype="<u2")))
    doc = g.finish()
    doc["extensionsUsed"] = ["KHR_materials_transmission", "KHR_materials_ior"]
    return doc


def test_gltf_transmission_is_the_factor_times_the_base_colour_and_ior_is_read():
    scene = parse_gltf(_gltf({"name": "glass",
                              "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.9, 0.6, 1]},
                              "extensions": {"KHR_materials_transmission":
                                             {"transmissionFactor": 0.75},
                                             "KHR_materials_ior": {"ior": 1.33}}}))
    m = scene.materials["glass"]
    assert np.allclose(m.transmission, 0.75 * np.array([0.8, 0.9, 0.6]))
    # glTF mixes diffuse and transmission lobes by the factor
    assert np.allclose(m.diffuse, 0.25 * np.array([0.8, 0.9, 0.6]))
    assert m.ior == pytest.approx(1.33)


def test_gltf_transmission_factor_out_of_range_is_one_scene_error():
    with pytest.raises(SceneError, match="transmissionFactor"):
        parse_gltf(_gltf({"pbrMetallicRoughness": {},
                          "extensions": {"KHR_materials_transmission":
                                         {"transmissionFactor": 1.5}}}))


# --------------------------------------------------------------------------- direct light

def _quad(x0, x1, z0, z1, y, up=True):
    c = [[x0, y, z0], [x0, y, z1], [x1, y, z1], [x1, y, z0]]
    return c if up else c[::-1]


def _floor_and_pane(t, up=True):
    """A floor (cells 0) 4 x 4 at y = 0 facing up and a pane 1 x 1 at y = 1 (cell 1)."""
    verts = np.array(_quad(-2, 2, -2, 2, 0.0) + _quad(-0.5, 0.5, -0.5, 0.5, 1.0, up), float)
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    trans = np.array([[0.0] * 3, [t] * 3])
    return RayScene(verts, cells, transmission=trans), RayScene(verts[:4], cells[:1])


@pytest.mark.parametrize("up", [True, False])
def test_a_pane_of_t_passes_t_of_a_point_lights_closed_form(up):
    rays, bare = _floor_and_pane(0.8, up)
    light = PointLight((0.1, 3.0, 0.0), 10.0)
    pts = np.array([[0.0, 0, 0], [0.3, 0, 0.2], [-0.2, 0, -0.1], [1.8, 0, 1.5]])
    n = np.tile([0.0, 1, 0], (len(pts), 1))
    open_ = point_irradiance(pts, n, [light], bare)
    to = np.asarray(light.position) - pts
    r = np.linalg.norm(to, axis=1)
    closed = 10.0 * to[:, 1] / r ** 3
    assert np.allclose(open_[:, 0], closed, rtol=1e-12)
    glazed = point_irradiance(pts, n, [light], rays)
    assert np.allclose(glazed[:3], 0.8 * open_[:3], rtol=1e-12)
    assert np.allclose(glazed[3], open_[3], rtol=1e-12)     # not under the pane


def test_a_pane_of_t_zero_shadows_as_an_opaque_occluder():
    rays, _ = _floor_and_pane(0.0)
    opaque = RayScene(rays.vertices, rays.cells)
    light = PointLight((0.1, 3.0, 0.0), 10.0)
    g = np.random.default_rng(1)
    pts = np.c_[g.uniform(-2, 2, 200), np.zeros(200), g.uniform(-2, 2, 200)]
    n = np.tile([0.0, 1, 0], (200, 1))
    assert not rays.has_glass
    assert np.array_equal(point_irradiance(pts, n, [light], rays),
                          point_irradiance(pts, n, [light], opaque))


def test_two_panes_multiply_and_a_back_copy_of_t_one_is_not_there_for_light():
    verts = np.array(_quad(-2, 2, -2, 2, 0.0) + _quad(-1, 1, -1, 1, 1.0)
                     + _quad(-1, 1, -1, 1, 1.5) + _quad(-1, 1, -1, 1, 1.5 - 1e-6, up=False),
                     float)
    cells = np.arange(16).reshape(4, 4)
    trans = np.array([[0.0] * 3, [0.5, 0.8, 0.9], [0.6] * 3, [1.0] * 3])
    rays = RayScene(verts, cells, transmission=trans)
    got = rays.transmitted([[0.0, 0, 0]], [[0.0, 3, 0]], normals_a=[[0.0, 1, 0]])
    assert np.allclose(got, [[0.5 * 0.6, 0.8 * 0.6, 0.9 * 0.6]])


def test_the_sky_through_a_glazed_window_is_t_times_the_opening():
    # a closed room 2 x 1 x 2 (inward faces) whose ceiling has a 1 x 1 opening
    walls = [_quad(-1, 1, -1, 1, 0.0),                                    # floor, up
             [[-1, 0, -1], [-1, 1, -1], [1, 1, -1], [1, 0, -1]][::-1],
             [[-1, 0, 1], [-1, 1, 1], [1, 1, 1], [1, 0, 1]],
             [[-1, 0, -1], [-1, 0, 1], [-1, 1, 1], [-1, 1, -1]][::-1],
             [[1, 0, -1], [1, 0, 1], [1, 1, 1], [1, 1, -1]],
             _quad(-1, 1, -1, -0.5, 1.0, up=False), _quad(-1, 1, 0.5, 1, 1.0, up=False),
             _quad(-1, -0.5, -0.5, 0.5, 1.0, up=False), _quad(0.5, 1, -0.5, 0.5, 1.0, up=False)]
    pane = _quad(-0.5, 0.5, -0.5, 0.5, 1.0, up=False)
    verts = np.array(sum(walls, []) + pane, float)
    cells = np.arange(len(verts)).reshape(-1, 4)
    trans = np.zeros((len(cells), 3))
    trans[-1] = (0.7, 0.8, 0.9)
    open_rays = RayScene(verts[:-4], cells[:-1])
    glazed = RayScene(verts, cells, transmission=trans)
    sky = Sky.overcast(1.0, rays=256)
    g = np.random.default_rng(2)
    pts = np.c_[g.uniform(-0.9, 0.9, 50), np.zeros(50), g.uniform(-0.9, 0.9, 50)]
    n = np.tile([0.0, 1, 0], (50, 1))
    h_open = sky_point_irradiance(pts, n, sky, open_rays)
    h_glazed = sky_point_irradiance(pts, n, sky, glazed)
    assert np.all(h_open > 0)
    assert np.allclose(h_glazed, h_open * np.array([0.7, 0.8, 0.9]), rtol=1e-12)


# --------------------------------------------------------------------------- view pass

def _wall(name, mat, z, half, facing):
    """A square at depth z, half-side ``half``, front facing +z (facing=1) or -z."""
    c = [[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]]
    return Surface.from_polygons(name, mat, [c if facing > 0 else c[::-1]])


def _view_scene(transmission, two_sided=False):
    mats = {"object": Material("object", diffuse=0.0, emission=(2.0, 3.0, 4.0)),
            "behind_camera": Material("behind_camera", diffuse=0.0, emission=(5.0, 5.0, 5.0)),
            "glass": Material("glass", diffuse=0.0, transmission=transmission, ior=1.5)}
    pane = _wall("pane", "glass", -1.0, 1.0, 1)
    pane.two_sided = two_sided
    scene = Scene([_wall("object", "object", -3.0, 3.0, 1), pane,
                   _wall("behind_camera", "behind_camera", 1.0, 5.0, -1)], mats)
    return expand_two_sided(scene)


@pytest.mark.parametrize("two_sided", [False, True])
def test_an_object_behind_a_pane_shows_t_times_its_radiance_plus_the_fresnel_reflection(
        two_sided):
    scene = _view_scene((0.8, 0.7, 0.6), two_sided)
    mesh = mesh_scene(scene, patches=len(scene.surfaces))
    radiance = mesh.emitted_radiance[mesh.element_surface]        # the emitters' L, 0 elsewhere
    cam = Camera((0.0, 0, 0), (0.0, 0, -1), fov=20.0, width=9, height=9)
    diffuse = render_image(cam, mesh.vertices, mesh.elements, None, spp=1, flat_values=radiance)
    image = diffuse + specular_image(scene, mesh, radiance, cam, spp=1, interpolation="flat")
    r0 = 0.04                                      # ((1.5 - 1) / (1.5 + 1))^2, one face
    pane_r = 2 * r0 / (1 + r0)
    expected = np.array([0.8, 0.7, 0.6]) * [2.0, 3.0, 4.0] + pane_r * 5.0
    # the centre pixel looks straight through the pane (all 9 pixels are within 5 degrees)
    assert np.allclose(image[4, 4], expected, rtol=1e-3)
    assert np.allclose(image, expected, rtol=2e-2)
    assert pane_reflectance([1.0], 1.5)[0] == pytest.approx(pane_r)


def test_a_clear_pane_of_t_zero_is_a_fresnel_reflector_hiding_what_is_behind():
    scene = _view_scene(0.0)
    assert not scene.materials["glass"].is_transmitting
    mesh = mesh_scene(scene, patches=len(scene.surfaces))
    radiance = mesh.emitted_radiance[mesh.element_surface]
    cam = Camera((0.0, 0, 0), (0.0, 0, -1), fov=20.0, width=5, height=5)
    image = render_image(cam, mesh.vertices, mesh.elements, None, spp=1, flat_values=radiance) \
        + specular_image(scene, mesh, radiance, cam, spp=1, interpolation="flat")
    assert np.all(image == 0)        # a black opaque pane: nothing behind shows


def test_pane_reflectance_is_the_slab_sum_of_fresnel_and_one_at_grazing():
    c = np.linspace(0.0, 1.0, 11)
    r = pane_reflectance(c, 1.5)
    assert r[0] == pytest.approx(1.0) and np.all(np.diff(r) <= 1e-15)
    assert np.allclose(pane_reflectance(c, 1.0), np.where(c > 0, 0.0, 1.0))


# --------------------------------------------------------------------------- energy

@pytest.mark.parametrize("method", ["hemicube", pytest.param("exact", marks=pytest.mark.slow)])
def test_a_closed_box_with_a_pane_absorbs_all_of_a_point_lights_power(method, closed_box):
    from radiosity.formfactors.direct_light import (element_irradiance, patch_irradiance,
                                                    patch_transmission)
    from radiosity.pipeline.runner import Settings, solve_scene

    rho, intensity, t = 0.6, 2.0, np.array([0.8, 0.6, 0.4])
    pane = Surface.from_polygons("pane", "glass", [[(0.2, 0.4, 0.2), (0.2, 0.4, 0.8),
                                                    (0.8, 0.4, 0.8), (0.8, 0.4, 0.2)]],
                                 two_sided=True)
    sc = closed_box(rho, PointLight((0.5, 0.7, 0.5), intensity), extra=[pane],
                    materials={"glass": Material("glass", diffuse=0.1, transmission=t)})
    r = solve_scene(sc, Settings(patches=300, method=method, tol=1e-10))
    m = r.mesh
    h = patch_irradiance(m, element_irradiance(m, sc.lights,
                                               transmission=patch_transmission(r.scene, m)))
    trans = patch_transmission(r.scene, m)
    refl = m.patch_reflectance
    # between patches each side of the pane passes T, per channel
    t_ff = np.where(np.any(trans > 0, axis=1)[:, None], t, 0.0)
    # B = rho (H + G): a patch takes in H + G = B / rho and absorbs (1 - rho) of it,
    # except what a pane passes on to the patches behind it: T H of the direct light
    # and T G of the interreflected
    g = r.patch_radiosity / refl - h
    absorbed = (m.patch_area[:, None] * ((1 - refl) / refl * r.patch_radiosity
                                          - trans * h - t_ff * g)).sum(axis=0)
    assert absorbed == pytest.approx(np.full(3, 4 * math.pi * intensity), rel=0.01)
    # the pane does pass light: the floor under it is lit by T of the light
    floor = m.patch_surface == m.surface_names.index("floor")
    assert np.all(h[floor].max(axis=0) > 0)
