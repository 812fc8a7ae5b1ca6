"""OBJ/MTL textures: map_Kd read as linear reflectance, confined to the scene's folder."""

import warnings

import numpy as np
import pytest
from PIL import Image

from radiosity.errors import SceneError
from radiosity.io.obj import load_obj
from radiosity.scene.texture import srgb_to_linear

QUAD = ("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl tex\nf 1/1 2/2 3/3 4/4\n")


def write_png(path, rgb8):
    Image.fromarray(np.asarray(rgb8, dtype=np.uint8)).save(path)


def test_srgb_half_grey_decodes_to_0214_linear():
    assert srgb_to_linear(0.5) == pytest.approx(0.214, abs=5e-4)
    # the curve's ends and its linear toe
    assert srgb_to_linear([0.0, 1.0]) == pytest.approx([0.0, 1.0])
    assert srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92)


def test_map_kd_is_read_as_linear_reflectance_times_kd(tmp_path):
    write_png(tmp_path / "grey.png", np.full((2, 2, 3), 128))
    (tmp_path / "m.mtl").write_text("newmtl tex\nKd 0.5 1 1\nmap_Kd -s 1 1 1 grey.png\n")
    (tmp_path / "s.obj").write_text(QUAD)
    scene = load_obj(tmp_path / "s.obj")
    m = scene.materials["tex"]
    assert m.texture == pytest.approx(np.full((2, 2, 3), srgb_to_linear(128 / 255)))
    assert m.albedo_texture[0, 0] == pytest.approx(srgb_to_linear(128 / 255) * np.array([0.5, 1, 1]))
    assert scene.surfaces[0].uv == pytest.approx(np.array([[0, 0], [1, 0], [1, 1], [0, 1]]))
    # the solve's surface reflectance is the map's mean
    assert scene.surface_optics()[0][0] == pytest.approx(m.albedo_texture[0, 0], rel=1e-6)


def test_a_texture_outside_the_scene_folder_is_refused(tmp_path):
    inner = tmp_path / "scene"
    inner.mkdir()
    write_png(tmp_path / "grey.png", np.full((2, 2, 3), 128))
    (inner / "m.mtl").write_text("newmtl tex\nmap_Kd ../grey.png\n")
    (inner / "s.obj").write_text(QUAD)
    with pytest.raises(SceneError, match="leads outside the scene's folder") as info:
        load_obj(inner / "s.obj")
    assert "\n" not in str(info.value)


def test_a_missing_texture_warns_and_keeps_the_material_colour(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl tex\nKd 0.3 0.4 0.5\nmap_Kd nowhere.png\n")
    (tmp_path / "s.obj").write_text(QUAD)
    with pytest.warns(UserWarning, match="nowhere.png.*not found.*keeps its colour"):
        scene = load_obj(tmp_path / "s.obj")
    m = scene.materials["tex"]
    assert m.texture is None
    assert m.diffuse == pytest.approx([0.3, 0.4, 0.5])


def test_a_file_that_is_not_an_image_warns_and_keeps_the_colour(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"not an image at all")
    (tmp_path / "m.mtl").write_text("newmtl tex\nKd 0.3 0.4 0.5\nmap_Kd bad.png\n")
    (tmp_path / "s.obj").write_text(QUAD)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_obj(tmp_path / "s.obj")
    assert any("not a PNG or JPEG" in str(w.message) for w in caught)
    assert scene.materials["tex"].texture is None


def test_a_texture_of_absurd_size_is_refused_before_decoding(tmp_path, monkeypatch):
    import radiosity.scene.texture as texture

    monkeypatch.setattr(texture, "MAX_TEXTURE_PIXELS", 15)
    write_png(tmp_path / "big.png", np.zeros((4, 4, 3)))
    (tmp_path / "m.mtl").write_text("newmtl tex\nmap_Kd big.png\n")
    (tmp_path / "s.obj").write_text(QUAD)
    with pytest.raises(SceneError, match="m.mtl:2: texture 'big.png': texture of 4x4 pixels is "
                                         "larger than the 15 pixels") as info:
        load_obj(tmp_path / "s.obj")
    assert "\n" not in str(info.value)
