"""glTF baseColorTexture: images from buffers or files beside the scene, TEXCOORD_n,
KHR_texture_transform, the factor multiplying the map, the folder rule."""

import base64
import io
import json

import numpy as np
import pytest
from PIL import Image

from radiosity.errors import SceneError
from radiosity.io.gltf import load_gltf, parse_gltf
from radiosity.scene.texture import srgb_to_linear


def png(rgb8) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.asarray(rgb8, np.uint8)).save(out, format="PNG")
    return out.getvalue()


def doc(image, texcoord=(0, 1, 1, 1, 1, 0), texture_info=None, factor=(0.5, 1, 1, 1)):
    """One triangle with TEXCOORD_1 (glTF's v down) and a textured material."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    uv = np.asarray(texcoord, np.float32).tobytes()
    blob = pos + uv
    info = {"index": 0, "texCoord": 1, **(texture_info or {})}
    return {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                      {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}],
        "images": [image], "textures": [{"source": 0}],
        "materials": [{"name": "t", "pbrMetallicRoughness": {
            "baseColorFactor": list(factor), "baseColorTexture": info}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_1": 1},
                                    "material": 0}]}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
    }


GREY = png(np.full((2, 2, 3), 128))


def data_uri(raw):
    return {"uri": "data:image/png;base64," + base64.b64encode(raw).decode()}


def test_base_color_texture_times_factor_and_texcoord_flipped_to_v_up():
    scene = parse_gltf(doc(data_uri(GREY)))
    m = scene.materials["t"]
    assert m.albedo_texture[0, 0] == pytest.approx(srgb_to_linear(128 / 255) * np.array([0.5, 1, 1]))
    # TEXCOORD_1 (s, t) = (0, 1), (1, 1), (1, 0): v = 1 - t
    assert scene.surfaces[0].uv == pytest.approx(np.array([[0, 0], [1, 0], [1, 1]]))


def test_khr_texture_transform_offsets_rotates_and_scales_the_coordinates():
    tt = {"extensions": {"KHR_texture_transform": {"offset": [0.5, 0.25], "rotation": np.pi / 2,
                                                   "scale": [2, 3]}}}
    scene = parse_gltf(doc(data_uri(GREY), texture_info=tt))
    st = np.array([[0, 1], [1, 1], [1, 0]], float)
    # the spec's T * R * S, R = [[cos, sin], [-sin, cos]]
    scaled = st * [2, 3]
    rot = np.stack([scaled[:, 1], -scaled[:, 0]], axis=1)
    expect = rot + [0.5, 0.25]
    assert scene.surfaces[0].uv == pytest.approx(np.c_[expect[:, 0], 1 - expect[:, 1]])


def test_a_texture_file_beside_the_scene_is_read_and_one_outside_is_refused(tmp_path):
    inner = tmp_path / "scene"
    inner.mkdir()
    (inner / "grey.png").write_bytes(GREY)
    (tmp_path / "out.png").write_bytes(GREY)
    (inner / "a.gltf").write_text(json.dumps(doc({"uri": "grey.png"})))
    assert load_gltf(inner / "a.gltf").materials["t"].texture is not None
    (inner / "b.gltf").write_text(json.dumps(doc({"uri": "../out.png"})))
    with pytest.raises(SceneError, match="leads outside the scene's folder") as info:
        load_gltf(inner / "b.gltf")
    assert "\n" not in str(info.value)


def test_a_missing_texture_file_warns_and_keeps_the_factor(tmp_path):
    (tmp_path / "a.gltf").write_text(json.dumps(doc({"uri": "nowhere.png"})))
    with pytest.warns(UserWarning, match="keeps its baseColorFactor"):
        scene = load_gltf(tmp_path / "a.gltf")
    assert scene.materials["t"].texture is None
    assert scene.materials["t"].diffuse == pytest.approx([0.5, 0.95, 0.95])
