"""Textured surfaces in the glTF export (texture x irradiance) and the lightmap's quantity."""

from __future__ import annotations

import subprocess
import sys
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import radiosity
from radiosity.pipeline.options import OptionsError
from radiosity.io.gltf import IRRADIANCE_ATTRIBUTE, RADIANCE_ATTRIBUTE
from radiosity.lights import DirectionalLight
from radiosity.scene import Camera, Material, Scene, Surface
from radiosity.scene.texture import sample_bilinear, srgb_to_linear

sys.path.insert(0, str(Path(__file__).parent / "io"))
from test_gltf_write import accessor, read_file, validate, _assert_clean  # noqa: E402

E_SUN = 3.0                       # W m^-2 on the floor from straight above


def checker(res=64, squares=8, lo=0.0, hi=1.0):
    c = np.arange(res) * squares // res
    t = np.full((res, res, 3), lo, np.float32)
    t[(c[:, None] + c[None, :]) % 2 == 0] = hi
    return t


def floor(name="floor", material="floor", x0=0.0):
    # the unit square at y = 0 facing up; u = x - x0, v = -z
    s = Surface.from_polygons(name, material, [[(x0, 0, 0), (x0 + 1, 0, 0), (x0 + 1, 0, -1),
                                                (x0, 0, -1)]])
    s.uv = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], float)
    return s


def sunlit(materials, surfaces, patches=16):
    scene = Scene(surfaces, materials, lights=(DirectionalLight((0, -1, 0), E_SUN),))
    cam = Camera((0.5, 1.0, -0.5), (0.5, 0.0, -0.5), (0, 0, -1), 40, 24, 24)
    return radiosity.run(scene, radiosity.Settings(patches=patches, camera=cam, spp=1))


def primitive(doc, binary, name):
    """(attributes {name: array}, triangles (T, 3), material dict) of the mesh ``name``."""
    (mesh,) = [m for m in doc["meshes"] if m["name"] == name]
    (prim,) = mesh["primitives"]
    attrs = {k: accessor(doc, binary, i) for k, i in prim["attributes"].items()}
    return attrs, accessor(doc, binary, prim["indices"]).reshape(-1, 3), \
        doc["materials"][prim["material"]]


def albedo_image(doc, binary, material):
    """The material's base colour texture decoded to linear, times its recorded scale."""
    tex = doc["textures"][material["pbrMetallicRoughness"]["baseColorTexture"]["index"]]
    view = doc["bufferViews"][doc["images"][tex["source"]]["bufferView"]]
    png = binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    texels = np.asarray(Image.open(BytesIO(png)).convert("RGB")) / 255.0
    return srgb_to_linear(texels), material["extras"]["radiosity"]["albedo_scale"]


def points_in_triangles(attr, tris, bary):
    """``attr`` (W, C) interpolated at barycentric points ``bary`` (P, 3) of every triangle."""
    return np.einsum("pk,tkc->tpc", bary, attr[tris]).reshape(-1, attr.shape[1])


BARY = np.array([[1, 0, 0], [0.2, 0.3, 0.5], [0.6, 0.3, 0.1], [0.1, 0.1, 0.8]])


@pytest.mark.parametrize("patches", [4, 37])
def test_a_sunlit_checkerboard_floor_shows_texel_times_e_over_pi(tmp_path, patches):
    # nothing but the sun lights the floor, so its irradiance is E everywhere and the
    # radiance at a point is albedo(uv) E / pi, sharp at any mesh size
    tex = checker(lo=0.05, hi=0.9)
    result = sunlit({"floor": Material("floor", diffuse=1.0, texture=tex)}, [floor()], patches)
    path = radiosity.export(result, tmp_path / "floor.glb")[0]
    doc, binary = read_file(path)
    attrs, tris, material = primitive(doc, binary, "floor")
    assert {"TEXCOORD_0", "COLOR_0", IRRADIANCE_ATTRIBUTE} <= set(attrs)
    assert "KHR_materials_unlit" in material["extensions"]
    assert doc["samplers"][0]["wrapS"] == doc["samplers"][0]["wrapT"] == 10497   # REPEAT
    image, scale = albedo_image(doc, binary, material)
    assert scale == pytest.approx(0.9, abs=1e-6)              # the brightest texel
    pos = points_in_triangles(attrs["POSITION"].astype(np.float64), tris, BARY)
    st = points_in_triangles(attrs["TEXCOORD_0"].astype(np.float64), tris, BARY)
    colour = points_in_triangles(attrs["COLOR_0"].astype(np.float64), tris, BARY)
    # glTF's v runs down the image: u = x, 1 - v = -z at every point, corners included
    assert np.allclose(st[:, 0], pos[:, 0], atol=1e-5)
    assert np.allclose(1.0 - st[:, 1], -pos[:, 2], atol=1e-5)
    # what an unlit viewer shows: texture (bilinear) x COLOR_0
    shown = sample_bilinear(image, np.stack([st[:, 0], 1 - st[:, 1]], axis=1)) * colour
    expected = sample_bilinear(tex, np.stack([pos[:, 0], -pos[:, 2]], axis=1)) * E_SUN / np.pi
    # 8-bit sRGB texels: under 1% of the brightest value
    assert np.abs(shown - expected).max() < 0.01 * 0.9 * E_SUN / np.pi
    assert np.ptp(shown) > 0.5 * 0.85 * E_SUN / np.pi       # the squares are sharp
    # unclipped, the irradiance term is E / pi itself
    assert np.allclose(attrs[IRRADIANCE_ATTRIBUTE], E_SUN / np.pi, rtol=1e-4)


def test_textured_and_untextured_floors_of_one_albedo_export_the_same_colour(tmp_path):
    # a uniform 0.6 map against a plain 0.6 floor: texture x COLOR_0 = COLOR_0, also
    # where an exposure clips it (clipping falls where the radiance reaches 1)
    mats = {"map": Material("map", diffuse=1.0, texture=np.full((4, 4, 3), 0.6, np.float32)),
            "plain": Material("plain", diffuse=0.6)}
    result = sunlit(mats, [floor("a", "map"), floor("b", "plain", x0=2.0)])
    for exposure in (0.0, 1.2):
        path = radiosity.export(result, tmp_path / f"two{exposure}.glb", exposure=exposure)[0]
        doc, binary = read_file(path)
        a, _, mat_a = primitive(doc, binary, "a")
        b, _, mat_b = primitive(doc, binary, "b")
        assert "TEXCOORD_0" in a and "TEXCOORD_0" not in b
        image, _ = albedo_image(doc, binary, mat_a)
        shown_a = image.mean(axis=(0, 1)) * a["COLOR_0"].mean(axis=0)
        assert shown_a == pytest.approx(b["COLOR_0"].mean(axis=0), rel=0.005)
        assert a[RADIANCE_ATTRIBUTE].mean() == pytest.approx(b[RADIANCE_ATTRIBUTE].mean(),
                                                             rel=1e-3)


def test_viewer_colour_of_an_interreflecting_checker_floor_averages_to_its_solved_radiance(
        tmp_path):
    # an off-centre panel light: the floor's irradiance varies; texture x COLOR_0
    # integrated over the floor is the floor's solved outgoing power (elements are
    # the patches: each element's radiance is then its own albedo times its irradiance)
    mats = {"floor": Material("floor", diffuse=0.8, texture=checker()),
            "light": Material("light", diffuse=0.5, emission=10.0)}
    light = Surface.from_polygons("light", "light", [[(0.15, 0.6, -0.55), (0.15, 0.6, -0.75),
                                                      (0.35, 0.6, -0.75), (0.35, 0.6, -0.55)]])
    scene = Scene([floor(), light], mats)
    result = radiosity.run(scene, radiosity.Settings(patches=200, element_split=1, spp=1,
                                                     camera=Camera((0.5, 2, -0.5), (0.5, 0, -0.5),
                                                                   (0, 0, -1), 40, 16, 16)))
    doc, binary = read_file(radiosity.export(result, tmp_path / "lit.glb", exposure=-4)[0])
    attrs, tris, material = primitive(doc, binary, "floor")
    image, _ = albedo_image(doc, binary, material)
    g = np.linspace(0.05, 0.95, 6)
    a, b = np.meshgrid(g, g)
    keep = a + b < 1
    bary = np.stack([1 - a[keep] - b[keep], a[keep], b[keep]], axis=1)   # equal weights
    p = attrs["POSITION"].astype(np.float64)[tris]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    st = points_in_triangles(attrs["TEXCOORD_0"].astype(np.float64), tris, bary)
    colour = points_in_triangles(attrs["COLOR_0"].astype(np.float64), tris, bary)
    assert colour.max() < 1                                    # nothing clipped at -4 stops
    shown = sample_bilinear(image, np.stack([st[:, 0], 1 - st[:, 1]], axis=1)) * colour
    shown = shown.reshape(len(tris), -1, 3).mean(axis=1)
    mean = (shown * area[:, None]).sum(axis=0) / area.sum() / 2.0 ** -4
    assert mean == pytest.approx(result.surface_radiance()["floor"], rel=0.03)
    # the emitter keeps its radiance colours
    light_attrs, _, light_mat = primitive(doc, binary, "light")
    assert "TEXCOORD_0" not in light_attrs and "baseColorTexture" not in \
        light_mat["pbrMetallicRoughness"]


def test_a_surface_with_an_emission_map_is_exported_from_its_radiance(tmp_path):
    mats = {"screen": Material("screen", diffuse=0.5, texture=checker(),
                               emission=1.0, emission_texture=checker(8, 2))}
    result = sunlit(mats, [floor("screen", "screen")])
    doc, binary = read_file(radiosity.export(result, tmp_path / "glow.glb")[0])
    attrs, _, material = primitive(doc, binary, "screen")
    assert "TEXCOORD_0" not in attrs and "COLOR_0" in attrs
    assert "textures" not in doc and material["name"] == "radiosity-unlit"


def test_an_untextured_export_has_no_texture_and_is_byte_identical_to_the_plain_writer(
        tmp_path):
    from radiosity.io.gltf import write_gltf
    from radiosity.shading import shade

    result = sunlit({"floor": Material("floor", diffuse=0.4)}, [floor()])
    path = radiosity.export(result, tmp_path / "plain.glb")[0]
    doc, binary = read_file(path)
    assert "textures" not in doc and len(doc["materials"]) == 1
    sh = shade(result.mesh, result.element_radiance, "gouraud")
    again = write_gltf(tmp_path / "again.glb", sh.vertices, sh.cells, sh.vertex_values,
                       result.mesh.element_surface[sh.cell_element], result.mesh.surface_names)
    assert path.read_bytes() == again.read_bytes()


@pytest.mark.browser
def test_khronos_validator_accepts_a_textured_export(tmp_path):
    result = sunlit({"floor": Material("floor", diffuse=1.0, texture=checker())}, [floor()])
    paths = [radiosity.export(result, tmp_path / f"floor{ext}")[0] for ext in (".glb", ".gltf")]
    for path, report in validate(paths).items():
        _assert_clean(path, report)


# --- the lightmap's quantity -------------------------------------------------------

def _atlas(path: Path) -> np.ndarray:
    png = path.with_name(f"{path.stem}_lightmap.png")
    return srgb_to_linear(np.asarray(Image.open(png).convert("RGB")) / 255.0)


@pytest.mark.parametrize("quantity, albedo_factor", [("radiance", 0.4), ("irradiance", 1.0)])
def test_lightmap_holds_radiance_or_irradiance(tmp_path, quantity, albedo_factor):
    pytest.importorskip("xatlas")
    result = sunlit({"floor": Material("floor", diffuse=0.4)}, [floor()])
    path = tmp_path / f"{quantity}.glb"
    radiosity.export(result, path, lightmap=True, lightmap_resolution=32,
                     lightmap_quantity=quantity)
    atlas = _atlas(path)
    filled = atlas.max(axis=2) > 0.05
    assert filled.mean() > 0.2
    # sunlit and alone: radiance 0.4 E / pi, irradiance over pi E / pi
    assert np.median(atlas[filled], axis=0) == pytest.approx([albedo_factor * E_SUN / np.pi] * 3,
                                                             rel=0.01)
    doc, binary = read_file(path)
    attrs, _, _ = primitive(doc, binary, "floor")
    # _RADIANCE stays radiance whatever the atlas holds
    assert np.allclose(attrs[RADIANCE_ATTRIBUTE], 0.4 * E_SUN / np.pi, rtol=1e-4)
    assert doc["asset"]["extras"]["radiosity"]["lightmap"]["quantity"] == quantity


def test_irradiance_of_a_black_element_is_zero_and_emission_is_left_out():
    from radiosity.pipeline.outputs import element_irradiance

    mats = {"black": Material("black", diffuse=0.0), "glow": Material("glow", diffuse=0.5,
                                                                      emission=2.0)}
    result = sunlit(mats, [floor("a", "black"), floor("b", "glow", x0=2.0)])
    h = element_irradiance(result.mesh, result.element_radiance)
    es = result.mesh.element_surface
    assert np.all(h[es == 0] == 0)
    # the glowing floor: (L - Le) / rho = E / pi, its own emission not counted
    assert np.allclose(h[es == 1], E_SUN / np.pi, rtol=1e-3)


def test_a_bad_lightmap_quantity_is_refused():
    with pytest.raises(OptionsError, match="--lightmap-quantity must be one of radiance, "
                                           "irradiance"):
        radiosity.export(sunlit({"floor": Material("floor", diffuse=0.4)}, [floor()]),
                         "x.glb", lightmap=True, lightmap_quantity="luminance")


@pytest.mark.cli
@pytest.mark.parametrize("args, message", [
    (["--lightmap", "--lightmap-quantity", "luminance"], "--lightmap-quantity must be one of"),
    (["--lightmap-quantity", "irradiance"], "--lightmap-quantity needs --lightmap"),
])
def test_cli_refuses_a_bad_lightmap_quantity_with_exit_2(tmp_path, args, message):
    p = subprocess.run([sys.executable, "-m", "radiosity", "render", "cornell-box", "-o",
                        str(tmp_path / "a.png"), "--export", str(tmp_path / "a.glb"), *args,
                        "--quiet"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    (line,) = [ln for ln in p.stderr.strip().splitlines() if ln.startswith("error:")]
    assert message in line
    assert not (tmp_path / "a.png").exists()
