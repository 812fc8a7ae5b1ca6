"""glTF metallic-roughness: the diffuse part to the solve, the specular part to the view pass."""

import base64

import numpy as np
import pytest

import radiosity
from radiosity.io.gltf import GLOSSY_ROUGHNESS, metal_rough, parse_gltf
from radiosity.pipeline.runner import solve_scene
from radiosity.raster.specular import specular_kind
from radiosity.scene import Material, Scene, Surface


def doc(pbr):
    """A unit square (two triangles) facing +y, of one material, and a light above it."""
    pos = np.array([[0, 0, 0], [0, 0, -1], [1, 0, -1], [1, 0, 0]], np.float32).tobytes()
    idx = np.array([0, 2, 1, 0, 3, 2], np.uint16).tobytes()
    blob = pos + idx
    return {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [0, 0, -1], "max": [1, 0, 0]},
                      {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "materials": [{"name": "m", "pbrMetallicRoughness": pbr}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1,
                                    "material": 0}]}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
    }


GOLD = [1.0, 0.77, 0.34, 1.0]


def test_a_smooth_metal_has_no_diffuse_part_and_its_base_colour_as_specular():
    m = parse_gltf(doc({"baseColorFactor": GOLD, "metallicFactor": 1.0,
                        "roughnessFactor": 0.2})).materials["m"]
    assert m.diffuse == pytest.approx([0, 0, 0])
    assert m.specular == pytest.approx(GOLD[:3])
    assert specular_kind(m) == "glossy"


def test_a_rough_dielectric_is_its_base_colour_and_has_no_specular():
    m = parse_gltf(doc({"baseColorFactor": [0.2, 0.4, 0.6, 1], "metallicFactor": 0.0,
                        "roughnessFactor": 0.9})).materials["m"]
    assert m.diffuse == pytest.approx([0.2, 0.4, 0.6])
    assert specular_kind(m) is None


def test_a_smooth_dielectric_gets_the_four_percent_white_specular():
    diffuse, spec, _ = metal_rough([0.2, 0.4, 0.6], 0.0, 0.2)
    assert diffuse == pytest.approx([0.2, 0.4, 0.6])
    assert spec == pytest.approx([0.04] * 3)


def test_the_exponent_falls_with_roughness_and_is_a_mirror_when_smooth():
    shin = [metal_rough([0.5] * 3, 1.0, r)[2] for r in (0.05, 0.2, 0.3, 0.45)]
    assert shin[0] == 1000.0                        # capped: the view pass's mirror
    assert shin[1] > shin[2] > shin[3] > 1.0
    # the mapping: alpha = r^2, Blinn-Phong 2 / alpha^2 - 2, Phong a quarter of it
    assert shin[2] == pytest.approx((2 / 0.3 ** 4 - 2) / 4)
    assert metal_rough([0.5] * 3, 1.0, GLOSSY_ROUGHNESS)[1] == pytest.approx([0, 0, 0])


def test_a_smooth_metal_floor_reflects_nothing_into_the_solve():
    scene = parse_gltf(doc({"baseColorFactor": GOLD, "metallicFactor": 1.0,
                            "roughnessFactor": 0.2}))
    light = Surface.from_polygons("light", "light", [[(0.4, 0.5, -0.4), (0.6, 0.5, -0.4),
                                                      (0.6, 0.5, -0.6), (0.4, 0.5, -0.6)]])
    scene = Scene(scene.surfaces + [light], {**scene.materials,
                                             "light": Material("light", emission=5.0)})
    result = solve_scene(scene, radiosity.Settings(patches=20))
    floor = [s.name for s in scene.surfaces if s.material == "m"][0]
    assert result.surface_radiance()[floor] == pytest.approx([0, 0, 0], abs=1e-12)
