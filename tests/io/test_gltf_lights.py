"""glTF KHR_lights_punctual: lights on nodes, placed by the node transforms."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.io.gltf import parse_gltf
from radiosity.lights import DirectionalLight, PointLight, SpotLight

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gltf_doc import SQUARE_TRIS, Gltf  # noqa: E402

#: A 2 x 2 floor at y = 0, facing up.
FLOOR = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)


def _quat(axis, degrees):
    """glTF quaternion (x, y, z, w) of a rotation by ``degrees`` about ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    half = math.radians(degrees) / 2
    return [*(a * math.sin(half)).tolist(), math.cos(half)]


def _doc(nodes, lights, roots=None, required=False):
    """A square floor (node 0) plus ``nodes``, with ``lights`` in the root extension."""
    g = Gltf()
    g.material(base=(0.5, 0.5, 0.5))
    g.node(mesh=g.mesh(g.primitive(FLOOR, SQUARE_TRIS, index_dtype="<u2")))
    for node in nodes:
        g.node(root=False, **node)
    g.doc["scenes"][0]["nodes"] = roots if roots is not None else list(range(len(g.doc["nodes"])))
    g.doc["extensions"] = {"KHR_lights_punctual": {"lights": lights}}
    doc = g.finish()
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
