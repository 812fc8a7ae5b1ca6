"""Emission maps (MTL map_Ke, glTF emissiveTexture): the power each element emits
is its texels', the room is lit by it, and the image shows the glowing detail."""

import base64
import io

import numpy as np
import pytest
from PIL import Image

import radiosity
from radiosity.io.gltf import parse_gltf
from radiosity.io.obj import load_obj
from radiosity.meshing import mesh_scene
from radiosity.meshing.texture import texture_mesh
from radiosity.pipeline.runner import solve_scene
from radiosity.scene import Camera, Material, Scene, Surface
from radiosity.scene.texture import srgb_to_linear


def half_white(res=16):
    """Left half (u < 0.5) white, right half black."""
    t = np.zeros((res, res, 3), np.float32)
    t[:, : res // 2] = 1.0
    return t


def room(textured: bool):
    # a panel facing down over a floor, centred, so the floor sees its two halves alike
    panel = Surface.from_polygons("panel", "panel", [[(0.3, 0.5, -0.3), (0.3, 0.5, -0.7),
                                                      (0.7, 0.5, -0.7), (0.7, 0.5, -0.3)]])
    panel.uv = np.array([(0, 0), (0, 1), (1, 1), (1, 0)], float)    # u = (x - 0.3) / 0.4
    floor = Surface.from_polygons("floor", "floor", [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    mats = {"floor": Material("floor", diffuse=0.5),
            # no reflectance on the panel: the floor's light is linear in the emission
            "panel": Material("panel", diffuse=0.0, emission=10.0,
                              emission_texture=half_white() if textured else None)}
    return Scene([panel, floor], mats)


def emitted_power(mesh):
    return float((mesh.patch_emitted_radiosity[:, 0] * mesh.patch_area).sum())


def test_a_half_black_emission_map_emits_half_the_power_of_the_plain_panel():
    plain = mesh_scene(room(False), patches=50)
    half = texture_mesh(room(True), mesh_scene(room(True), patches=50))
    assert emitted_power(half) == pytest.approx(0.5 * emitted_power(plain), rel=1e-3)
    # per patch, the texels' mean: white patches 10, black 0
    le = half.patch_emission[half.patch_surface == 0, 0]
    assert le.max() == pytest.approx(10.0) and le.min() == pytest.approx(0.0)
    # the surface mean the hierarchical solve uses is half too
    assert room(True).surface_optics()[1][0] == pytest.approx([5.0] * 3, rel=1e-3)


def test_a_half_black_emission_map_lights_the_floor_half_as_much():
    settings = radiosity.Settings(patches=200)
    plain = solve_scene(room(False), settings).surface_radiance()["floor"]
    half = solve_scene(room(True), settings).surface_radiance()["floor"]
    assert half == pytest.approx(0.5 * np.asarray(plain), rel=0.02)


def test_the_image_shows_the_emission_maps_pattern_at_a_coarse_mesh():
    scene = room(True)
    cam = Camera((0.5, 0.0, -0.5), (0.5, 0.5, -0.5), (0, 0, -1), 50, 64, 64)
    result = radiosity.run(scene, radiosity.Settings(patches=4, camera=cam))
    image = result.image[:, :, 0].astype(np.float64)
    # the camera looks up: image right is scene -x; the panel spans x in 0.3..0.7
    # at the middle rows, x < 0.5 (u < 0.5: white) lies in the image's right half
    r, u, f = cam.basis()
    h = np.tan(np.radians(cam.fov) / 2)
    px = (np.arange(64) + 0.5) / 64 * 2 - 1
    X, Y = np.meshgrid(px * h, -px * h)
    d = f + X[..., None] * r + Y[..., None] * u
    t = (0.5 - cam.position[1]) / d[..., 1]
    hit = np.asarray(cam.position) + t[..., None] * d
    on = (np.abs(hit[..., 0] - 0.5) < 0.18) & (np.abs(hit[..., 2] + 0.5) < 0.18)
    white = on & (hit[..., 0] < 0.47)
    black = on & (hit[..., 0] > 0.53)
    assert white.sum() > 50 and black.sum() > 50
    assert image[white].mean() == pytest.approx(10.0, rel=0.02)
    assert image[black].max() < 0.05 * 10.0


def png_bytes(rgb8) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.asarray(rgb8, np.uint8)).save(out, format="PNG")
    return out.getvalue()


def test_map_ke_is_read_as_srgb_times_ke(tmp_path):
    (tmp_path / "g.png").write_bytes(png_bytes(np.full((2, 2, 3), 128)))
    (tmp_path / "m.mtl").write_text("newmtl glow\nKe 2 4 8\nmap_Ke g.png\n"
                                    "newmtl bare\nmap_Ke g.png\n")
    (tmp_path / "s.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 0 -1\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nusemtl glow\nf 1/1 2/2 3/3\n"
                                    "usemtl bare\nf 1/1 3/3 2/2\n")
    scene = load_obj(tmp_path / "s.obj")
    grey = float(srgb_to_linear(128 / 255))
    assert scene.materials["glow"].emission_map[0, 0] == pytest.approx(grey * np.array([2, 4, 8]))
    assert scene.materials["bare"].emission_map[0, 0] == pytest.approx([grey] * 3)   # no Ke: 1


def test_gltf_emissive_texture_is_srgb_times_factor_and_strength():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    uv = np.array([0, 1, 1, 1, 1, 0], np.float32).tobytes()
    blob = pos + uv
    uri = "data:image/png;base64," + base64.b64encode(png_bytes(np.full((2, 2, 3), 128))).decode()

    def doc(factor):
        return {
            "asset": {"version": "2.0"},
            "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                         + base64.b64encode(blob).decode()}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                            {"buffer": 0, "byteOffset": 36, "byteLength": 24}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
                          {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}],
            "images": [{"uri": uri}], "textures": [{"source": 0}],
            "materials": [{"name": "e", "emissiveTexture": {"index": 0},
                           **({"emissiveFactor": factor} if factor else {}),
                           "extensions": {"KHR_materials_emissive_strength":
                                          {"emissiveStrength": 3.0}}}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                        "material": 0}]}],
            "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
        }

    scene = parse_gltf(doc([1.0, 0.5, 0.25]))
    m = scene.materials["e"]
    grey = float(srgb_to_linear(128 / 255))
    assert m.emission_map[0, 0] == pytest.approx(grey * 3.0 * np.array([1.0, 0.5, 0.25]))
    assert scene.surfaces[0].uv == pytest.approx(np.array([[0, 0], [1, 0], [1, 1]]))
    assert scene.textured
    # glTF's emissiveFactor defaults to 0: the texture alone emits nothing
    assert not parse_gltf(doc(None)).materials["e"].is_emitter
