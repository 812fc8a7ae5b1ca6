"""glTF KHR_lights_punctual: lights on nodes, placed by the node transforms."""

import base64
import math

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.io.gltf import parse_gltf
from radiosity.lights import DirectionalLight, PointLight, SpotLight


def _quat(axis, degrees):
    """glTF quaternion (x, y, z, w) of a rotation by ``degrees`` about ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    half = math.radians(degrees) / 2
    return [*(a * math.sin(half)).tolist(), math.cos(half)]


def _doc(nodes, lights, roots=None, required=False):
    """A square floor (node 0) plus ``nodes``, with ``lights`` in the root extension."""
    pos = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    buf = pos.tobytes() + idx.tobytes()
    all_nodes = [{"mesh": 0}, *nodes]
    doc = {"asset": {"version": "2.0"}, "scene": 0,
           "scenes": [{"nodes": roots if roots is not None else list(range(len(all_nodes)))}],
           "nodes": all_nodes,
           "extensions": {"KHR_lights_punctual": {"lights": lights}},
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1,
                                       "material": 0}]}],
           "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1]}}],
           "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(buf).decode()}],
           "bufferViews": [{"buffer": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [-1, 0, -1], "max": [1, 0, 1]},
                         {"bufferView": 1, "componentType": 5123, "count": 6,
                          "type": "SCALAR"}]}
    if required:
        doc["extensionsRequired"] = doc["extensionsUsed"] = ["KHR_lights_punctual"]
    return doc


def _on(light, **node):
    return {"extensions": {"KHR_lights_punctual": {"light": light}}, **node}


def test_point_light_position_comes_from_the_node_translation():
    doc = _doc([_on(0, translation=[1, 2, 3])],
               [{"type": "point", "color": [1, 0.5, 0.25], "intensity": 8}], required=True)
    (light,) = parse_gltf(doc).lights
    assert isinstance(light, PointLight)
    assert light.position == (1, 2, 3) and light.intensity == (8, 4, 2) and light.range is None


def test_a_light_shines_down_its_nodes_minus_z_after_the_rotation():
    # -90 degrees about x turns -Z into -Y: a spot pointing down
    spot = {"type": "spot", "intensity": 5, "range": 10,
            "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}}
    doc = _doc([_on(0, translation=[0, 4, 0], rotation=_quat([1, 0, 0], -90))], [spot])
    (light,) = parse_gltf(doc).lights
    assert isinstance(light, SpotLight)
    assert light.position == pytest.approx((0, 4, 0))
    assert light.direction == pytest.approx((0, -1, 0))
    assert light.inner_deg == pytest.approx(math.degrees(0.2))
    assert light.outer_deg == pytest.approx(math.degrees(0.6)) and light.range == 10


def test_parent_transforms_place_a_child_light_and_spot_defaults_are_gltfs():
    # parent: translate (0, 1, 0) and turn 90 degrees about y (-Z becomes -X); child: 2 along its z
    child = _on(0, translation=[0, 0, 2])
    parent = {"translation": [0, 1, 0], "rotation": _quat([0, 1, 0], 90), "children": [2]}
    doc = _doc([parent, child], [{"type": "spot"}], roots=[0, 1])
    (light,) = parse_gltf(doc).lights
    assert light.position == pytest.approx((2, 1, 0))
    assert light.direction == pytest.approx((-1, 0, 0))
    assert (light.inner_deg, light.outer_deg) == pytest.approx((0.0, 45.0))
    assert light.intensity == (1, 1, 1)


def test_directional_light_takes_lux_as_irradiance_and_ignores_translation():
    doc = _doc([_on(0, translation=[5, 5, 5], rotation=_quat([1, 0, 0], -60))],
               [{"type": "directional", "intensity": 3, "color": [1, 1, 0.5]}])
    (light,) = parse_gltf(doc).lights
    assert isinstance(light, DirectionalLight) and light.irradiance == (3, 3, 1.5)
    assert light.direction == pytest.approx((0, -math.sin(math.radians(60)),
                                             -math.cos(math.radians(60))))


def test_one_light_on_two_nodes_is_two_lights():
    doc = _doc([_on(0, translation=[0, 1, 0]), _on(0, translation=[0, 2, 0])],
               [{"type": "point"}])
    assert [lt.position for lt in parse_gltf(doc).lights] == [(0, 1, 0), (0, 2, 0)]


@pytest.mark.parametrize("nodes, lights, words", [
    ([_on(3)], [{"type": "point"}], "does not exist"),
    ([_on(0)], [{"type": "area"}], "'type' must be point, spot or directional"),
    ([_on(0)], [{"type": "point", "intensity": -1}], "negative"),
    ([_on(0)], [{"type": "spot", "spot": {"innerConeAngle": 0.5, "outerConeAngle": 0.4}}],
     "inner < outer"),
    ([_on(0)], [{"type": "point", "color": [1, 1]}], "'color' must be 3 numbers"),
    ([_on(0, scale=[0, 0, 0])], [{"type": "directional"}], "must not be zero"),
])
def test_a_malformed_light_is_one_scene_error(nodes, lights, words):
    with pytest.raises(SceneError) as e:
        parse_gltf(_doc(nodes, lights))
    assert words in str(e.value) and "\n" not in str(e.value)
