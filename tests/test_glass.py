"""Glass: thin panes that pass a fraction T of the light, in the direct light, the sky,
the view pass and the energy balance."""

from __future__ import annotations

import base64
import math

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.formfactors.direct_light import point_irradiance
from radiosity.formfactors.sky_light import sky_point_irradiance
from radiosity.io.gltf import parse_gltf
from radiosity.io.obj import parse_mtl
from radiosity.lights import PointLight
from radiosity.rays import RayScene
from radiosity.scene import Material
from radiosity.sky import Sky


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
    pos = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    buf = pos.tobytes() + idx.tobytes()
    return {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1,
                                        "material": 0}]}],
            "materials": [material],
            "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64,"
                         + base64.b64encode(buf).decode()}],
            "bufferViews": [{"buffer": 0, "byteLength": 48},
                            {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                           "min": [-1, 0, -1], "max": [1, 0, 1]},
                          {"bufferView": 1, "componentType": 5123, "count": 6,
                           "type": "SCALAR"}],
            "extensionsUsed": ["KHR_materials_transmission", "KHR_materials_ior"]}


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
