"""glTF / GLB export of a lit mesh (radiosity.io.gltf writer, radiosity.pipeline.outputs)."""

from __future__ import annotations

import base64
import copy
import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.io.gltf import load_gltf, parse_gltf
from radiosity.pipeline.outputs import lightmap_texture, write_result_gltf
from radiosity.io.gltf import (RADIANCE_ATTRIBUTE, UNLIT_MATERIAL, check_export_path,
                               gltf_document, write_gltf)
from radiosity.pipeline.runner import Result

JS = Path(__file__).resolve().parents[1] / "js"
SETUP = "run .ci/setup-web to install it"
EXTS = [".glb", ".gltf"]
_DTYPES = {5123: "<u2", 5125: "<u4", 5126: "<f4"}
_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}


# --- helpers --------------------------------------------------------------------

@pytest.fixture(scope="module")
def cornell(cornell_mesh_300):
    """The Cornell box mesh and made-up per-vertex radiance: 0.8 x reflectance."""
    return cornell_mesh_300, surface_radiance(cornell_mesh_300, 0.8)


def surface_radiance(mesh, scale: float, emission: bool = False) -> np.ndarray:
    vertex_surface = np.zeros(len(mesh.vertices), dtype=np.int64)
    for cell, s in zip(mesh.patches, mesh.patch_surface):
        vertex_surface[cell[cell >= 0]] = s
    radiance = scale * mesh.reflectance[vertex_surface]
    if emission:
        radiance = radiance + mesh.emitted_radiance[vertex_surface]
    return radiance


def export(mesh, radiance, path, **kw):
    return write_gltf(path, mesh.vertices, mesh.patches, radiance, mesh.patch_surface,
                      mesh.surface_names, **kw)


def read_file(path: Path) -> tuple[dict, bytes]:
    """The JSON and buffer 0 of a .glb or (embedded) .gltf, parsed independently."""
    data = path.read_bytes()
    if path.suffix == ".glb":
        magic, version, length = struct.unpack_from("<4sII", data)
        assert (magic, version, length) == (b"glTF", 2, len(data))
        n_json, kind = struct.unpack_from("<II", data, 12)
        assert kind == 0x4E4F534A and n_json % 4 == 0
        doc = json.loads(data[20:20 + n_json])
        n_bin, kind = struct.unpack_from("<II", data, 20 + n_json)
        assert kind == 0x004E4942 and n_bin % 4 == 0
        binary = data[28 + n_json:28 + n_json + n_bin]
        assert 28 + n_json + n_bin == len(data)
        assert "uri" not in doc["buffers"][0]
    else:
        doc = json.loads(data)
        header, payload = doc["buffers"][0]["uri"].split(",", 1)
        assert header.startswith("data:") and header.endswith(";base64")
        binary = base64.b64decode(payload)
    assert len(binary) >= doc["buffers"][0]["byteLength"]
    return doc, binary


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    size = _SIZES[acc["type"]]
    dtype = np.dtype(_DTYPES[acc["componentType"]])
    start = view["byteOffset"] + acc.get("byteOffset", 0)
    assert "byteStride" not in view
    assert start % dtype.itemsize == 0
    out = np.frombuffer(binary, dtype, count=acc["count"] * size, offset=start)
    return out.reshape(acc["count"], size) if size > 1 else out


def primitives(doc, binary):
    """{mesh name: (positions, COLOR_0, _RADIANCE, triangles)}."""
    out = {}
    for node in doc["nodes"]:
        mesh = doc["meshes"][node["mesh"]]
        assert node["name"] == mesh["name"]
        (prim,) = mesh["primitives"]
        attrs = prim["attributes"]
        out[mesh["name"]] = (accessor(doc, binary, attrs["POSITION"]),
                             accessor(doc, binary, attrs["COLOR_0"]),
                             accessor(doc, binary, attrs[RADIANCE_ATTRIBUTE]),
                             accessor(doc, binary, prim["indices"]).reshape(-1, 3))
    return out


def load_geometry(path: Path):
    """Load with the project's glTF reader, the display material made a valid reflectance.

    The exported material is unlit with baseColorFactor 1, which the reader
    (rightly, for a scene to solve) refuses as a reflectance; the geometry and
    names are what is checked here.
    """
    doc, binary = read_file(path)
    doc = copy.deepcopy(doc)
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [0.5, 0.5, 0.5, 1.0]
    return parse_gltf(doc, name=path.stem, source=str(path), glb_bin=binary)


# --- structure and round trip ---------------------------------------------------

@pytest.mark.parametrize("ext", EXTS)
def test_round_trip_names_and_areas(cornell, tmp_path, ext):
    mesh, radiance = cornell
    path = export(mesh, radiance, tmp_path / f"box{ext}")
    scene = load_geometry(path)
    assert [s.name for s in scene.surfaces] == mesh.surface_names
    areas = np.array([s.area for s in scene.surfaces])
    np.testing.assert_allclose(areas, mesh.surface_area(), rtol=1e-6)
    # every quad became two triangles, every triangle stayed one
    n_tris = int((mesh.patches[:, 3] >= 0).sum() + len(mesh.patches))
    assert sum(s.n_faces for s in scene.surfaces) == n_tris


@pytest.mark.parametrize("ext", EXTS)
def test_winding_kept_counter_clockwise(cornell, tmp_path, ext):
    """Each surface's summed area vector (normal x area) survives the quad split."""
    mesh, radiance = cornell
    scene = load_geometry(export(mesh, radiance, tmp_path / f"box{ext}"))
    area_vec = mesh.patch_normal * mesh.patch_area[:, None]
    for s, surf in enumerate(scene.surfaces):
        expected = area_vec[mesh.patch_surface == s].sum(axis=0)
        got = surf.area_vectors.sum(axis=0)
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())


def test_load_gltf_reads_export_directly(cornell, tmp_path):
    mesh, radiance = cornell
    scene = load_gltf(export(mesh, radiance, tmp_path / "box.glb"))
    assert [s.name for s in scene.surfaces] == mesh.surface_names


@pytest.mark.parametrize("ext", EXTS)
def test_document_structure(cornell, tmp_path, ext):
    mesh, radiance = cornell
    doc, binary = read_file(export(mesh, radiance, tmp_path / f"box{ext}"))
    assert doc["asset"]["version"] == "2.0"
    assert doc["asset"]["generator"] == "radiosity"
    assert doc["extensionsUsed"] == ["KHR_materials_unlit"]
    assert "extensionsRequired" not in doc
    (material,) = doc["materials"]
    assert material["name"] == UNLIT_MATERIAL
    assert material["extensions"] == {"KHR_materials_unlit": {}}
    assert material["pbrMetallicRoughness"]["baseColorFactor"] == [1.0, 1.0, 1.0, 1.0]
    assert [n["name"] for n in doc["nodes"]] == mesh.surface_names
    assert doc["scenes"][doc["scene"]]["nodes"] == list(range(len(mesh.surface_names)))
    for mesh_doc in doc["meshes"]:
        (prim,) = mesh_doc["primitives"]
        assert prim["mode"] == 4 and prim["material"] == 0
        pos = doc["accessors"][prim["attributes"]["POSITION"]]
        col = doc["accessors"][prim["attributes"]["COLOR_0"]]
        idx = doc["accessors"][prim["indices"]]
        assert (pos["type"], pos["componentType"]) == ("VEC3", 5126)
        assert (col["type"], col["componentType"]) == ("VEC3", 5126)
        assert (idx["type"], idx["componentType"]) == ("SCALAR", 5123)   # small: uint16
        values = accessor(doc, binary, prim["attributes"]["POSITION"])
        assert pos["min"] == values.min(axis=0).tolist()
        assert pos["max"] == values.max(axis=0).tolist()
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0


@pytest.mark.parametrize("ext", EXTS)
def test_colours_are_the_given_radiance(cornell, tmp_path, ext):
    mesh, radiance = cornell
    doc, binary = read_file(export(mesh, radiance, tmp_path / f"box{ext}"))
    prims = primitives(doc, binary)
    assert list(prims) == mesh.surface_names
    for s, name in enumerate(mesh.surface_names):
        positions, colour, hdr, tris = prims[name]
        used = np.unique(mesh.patches[mesh.patch_surface == s])
        used = used[used >= 0]
        assert len(positions) == len(used)
        # match exported vertices to the surface's own by position
        ref = mesh.vertices[used].astype(np.float32)
        match = np.all(positions[:, None, :] == ref[None, :, :], axis=2)
        assert np.all(match.sum(axis=1) == 1)
        original = used[np.argmax(match, axis=1)]
        np.testing.assert_array_equal(colour, radiance[original].astype(np.float32))
        np.testing.assert_array_equal(hdr, radiance[original].astype(np.float32))
        assert tris.max() < len(positions)


def test_exposure_scales_and_clips_colour(cornell, tmp_path):
    mesh, _ = cornell
    radiance = surface_radiance(mesh, 0.8, emission=True)       # the light is ~17: > 1
    doc, binary = read_file(export(mesh, radiance, tmp_path / "box.glb", exposure=-2.0))
    assert doc["asset"]["extras"]["radiosity"]["exposure"] == -2.0
    prims = primitives(doc, binary)
    for name, (positions, colour, hdr, _) in prims.items():
        np.testing.assert_allclose(colour, np.minimum(hdr * 0.25, 1.0), rtol=1e-6)
        assert colour.max() <= 1.0 and colour.min() >= 0.0
    light = prims["light"]
    assert np.all(light[1] == 1.0) and light[2].max() > 4       # clipped, HDR kept
    floor = prims["floor"][1]
    np.testing.assert_allclose(floor, np.broadcast_to(0.2 * mesh.reflectance[0], floor.shape),
                               rtol=1e-6)


def test_quad_split_and_triangles_kept():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    cells = np.array([[0, 1, 2, 3], [1, 4, 2, -1]])
    doc, binary = gltf_document(vertices, cells, np.full((5, 3), 0.5), [0, 0], ["sq"])
    (prim,) = doc["meshes"][0]["primitives"]
    tris = accessor(doc, binary, prim["indices"]).reshape(-1, 3)
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]


def test_uint32_indices_for_large_surfaces():
    n = 70_000
    x = np.arange(n, dtype=np.float64)
    vertices = np.stack([x, (x % 2), np.zeros(n)], axis=1)
    i = np.arange(n - 2)
    cells = np.stack([i, i + 1, i + 2, np.full(n - 2, -1)], axis=1)
    doc, binary = gltf_document(vertices, cells, np.zeros((n, 3)), np.zeros(n - 2, int), ["big"])
    (prim,) = doc["meshes"][0]["primitives"]
    assert doc["accessors"][prim["indices"]]["componentType"] == 5125
    assert accessor(doc, binary, prim["indices"]).max() == n - 1


def test_empty_surface_gets_no_node():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    doc, _ = gltf_document(vertices, [[0, 1, 2, -1]], np.zeros((3, 3)), [1], ["unused", "tri"])
    assert [n["name"] for n in doc["nodes"]] == ["tri"]


# --- errors ---------------------------------------------------------------------

TRI = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), np.array([[0, 1, 2, -1]]),
       np.full((3, 3), 0.5), np.array([0]), ["t"])


@pytest.mark.parametrize("name", ["out.obj", "out.png", "out", "out.glb.txt"])
def test_unsupported_extension(tmp_path, name):
    with pytest.raises(RadiosityError, match="unsupported export type") as err:
        write_gltf(tmp_path / name, *TRI)
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RadiosityError, match="unsupported export type"):
        check_export_path(tmp_path / name)


def test_uppercase_extension_is_fine(tmp_path):
    assert check_export_path(tmp_path / "OUT.GLB") == tmp_path / "OUT.GLB"
    write_gltf(tmp_path / "OUT.GLB", *TRI)
    assert (tmp_path / "OUT.GLB").read_bytes()[:4] == b"glTF"


def test_texture_must_be_a_texture_and_lightmap_a_lightmap(tmp_path):
    with pytest.raises(RadiosityError, match="texture must be a GltfTexture"):
        write_gltf(tmp_path / "out.glb", *TRI, texture=np.zeros((4, 4, 3)))
    with pytest.raises(RadiosityError, match="lightmap must be a Lightmap"):
        lightmap_texture(np.zeros((4, 4, 3)))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("change, message", [
    (lambda a: a.__setitem__(2, np.full((3, 3), np.nan)), "NaN"),
    (lambda a: a.__setitem__(2, np.full((3, 3), -1.0)), "negative"),
    (lambda a: a.__setitem__(2, np.zeros((2, 3))), "vertex_radiance must have shape"),
    (lambda a: a.__setitem__(1, np.array([[0, 1, 3, -1]])), "out of range"),
    (lambda a: a.__setitem__(3, np.array([1])), "out of range"),
    (lambda a: a.__setitem__(0, np.full((3, 3), np.inf)), "NaN or infinite"),
    (lambda a: a.__setitem__(1, np.zeros((0, 4), int)), "no cells"),
    (lambda a: a.__setitem__(1, np.array([[0.0, 1, 2, -1]])), "integer"),
])
def test_bad_inputs_are_one_line_errors(tmp_path, change, message):
    args = list(TRI)
    change(args)
    if len(args[1]) == 0:
        args[3] = np.zeros(0, int)
    with pytest.raises(RadiosityError, match=message) as err:
        write_gltf(tmp_path / "out.glb", *args)
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_missing_directory(tmp_path):
    with pytest.raises(RadiosityError, match="does not exist"):
        write_gltf(tmp_path / "nowhere" / "out.glb", *TRI)


def test_existing_file_replaced(tmp_path):
    path = tmp_path / "out.gltf"
    path.write_text("old")
    write_gltf(path, *TRI)
    assert json.loads(path.read_text())["asset"]["generator"] == "radiosity"
    assert [p.name for p in tmp_path.iterdir()] == ["out.gltf"]


# --- a solved result ------------------------------------------------------------

@pytest.mark.parametrize("interpolation", ["flat", "gouraud", "cubic"])
def test_write_result(cornell, cornell_scene, tmp_path, interpolation):
    mesh, _ = cornell
    scene = cornell_scene
    radiosity = np.pi * (0.5 * mesh.patch_reflectance + mesh.emitted_radiance[mesh.patch_surface])
    result = Result(scene, mesh, None, None, radiosity)
    path = write_result_gltf(tmp_path / "r.glb", result, interpolation=interpolation)
    doc, binary = read_file(path)
    prims = primitives(doc, binary)
    # every surface is one colour here, so every interpolation gives it exactly
    for s, name in enumerate(mesh.surface_names):
        hdr = prims[name][2]
        expected = (0.5 * mesh.reflectance[s] + mesh.emitted_radiance[s]).astype(np.float32)
        np.testing.assert_allclose(hdr, np.broadcast_to(expected, hdr.shape), rtol=1e-6)
    np.testing.assert_allclose([s.area for s in load_geometry(path).surfaces],
                               mesh.surface_area(), rtol=1e-6)


def test_write_result_unknown_interpolation(cornell, cornell_scene, tmp_path):
    mesh, _ = cornell
    result = Result(cornell_scene, mesh, None, None, np.zeros((mesh.n_patches, 3)))
    with pytest.raises(RadiosityError, match="interpolation"):
        write_result_gltf(tmp_path / "r.glb", result, interpolation="bicubic")


# --- the Khronos validator ------------------------------------------------------

def _assert_clean(path, report):
    """No error and no warning in one file's Khronos validator report."""
    issues = report["issues"]
    messages = [(m["code"], m.get("pointer"), m["message"]) for m in issues["messages"]]
    assert issues["numErrors"] == 0, (path, messages[:5])
    assert issues["numWarnings"] == 0, (path, messages[:5])


def validate(paths) -> dict:
    node = shutil.which("node")
    if node is None:
        pytest.skip(f"node is not installed ({SETUP})")
    if not (JS / "node_modules" / "gltf-validator" / "package.json").is_file():
        pytest.skip(f"npm package gltf-validator is not installed in tests/js ({SETUP})")
    proc = subprocess.run([node, str(JS / "validate_gltf.mjs"), *map(str, paths)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.browser
def test_khronos_validator_finds_no_errors(cornell, tmp_path):
    mesh, radiance = cornell
    hdr = surface_radiance(mesh, 0.8, emission=True)
    paths = [export(mesh, radiance, tmp_path / "box.glb"),
             export(mesh, radiance, tmp_path / "box.gltf"),
             export(mesh, hdr, tmp_path / "hdr.glb", exposure=1.5),
             export(mesh, hdr, tmp_path / "hdr.gltf", exposure=-3)]
    reports = validate(paths)
    assert len(reports) == len(paths)
    for path, report in reports.items():
        _assert_clean(path, report)
        assert report["info"]["generator"] == "radiosity"
        assert report["info"]["drawCallCount"] == len(mesh.surface_names)


# --- lightmaps ------------------------------------------------------------------

@pytest.fixture(scope="module")
def baked(cornell):
    """A 256 x 256 lightmap of the Cornell box, radiance = 0.8 x reflectance + emission."""
    pytest.importorskip("xatlas")
    from radiosity.shading.lightmap import bake_lightmap
    mesh, _ = cornell
    radiance = 0.8 * mesh.reflectance[mesh.element_surface] + mesh.emitted_radiance[mesh.element_surface]
    return mesh, bake_lightmap(mesh, radiance, resolution=256)


def export_lightmap(mesh, lm, path, exposure=0.0):
    return write_gltf(path, lm.vertices, lm.cells, lm.vertex_radiance, lm.cell_surface,
                      mesh.surface_names, exposure=exposure,
                      texture=lightmap_texture(lm, exposure))


def embedded_png(doc: dict, binary: bytes) -> np.ndarray:
    from io import BytesIO

    from PIL import Image
    (image,) = doc["images"]
    assert image["mimeType"] == "image/png"
    view = doc["bufferViews"][image["bufferView"]]
    assert "target" not in view and "byteStride" not in view
    data = binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return np.asarray(Image.open(BytesIO(data)).convert("RGB"))


@pytest.mark.parametrize("ext", EXTS)
def test_lightmap_document_structure(baked, tmp_path, ext):
    from radiosity.io.gltf import LIGHTMAP_MATERIAL
    mesh, lm = baked
    doc, binary = read_file(export_lightmap(mesh, lm, tmp_path / f"lm{ext}", exposure=-1.0))
    (material,) = doc["materials"]
    assert material["name"] == LIGHTMAP_MATERIAL
    assert material["extensions"] == {"KHR_materials_unlit": {}}
    pbr = material["pbrMetallicRoughness"]
    assert pbr["baseColorTexture"] == {"index": 0} and pbr["baseColorFactor"] == [1, 1, 1, 1]
    assert doc["textures"] == [{"name": "lightmap", "sampler": 0, "source": 0}]
    (sampler,) = doc["samplers"]
    assert sampler == {"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}
    extras = doc["asset"]["extras"]["radiosity"]
    assert extras["exposure"] == -1.0
    assert extras["lightmap"]["width"] == extras["lightmap"]["height"] == 256
    assert extras["lightmap"]["texels_per_unit"] == pytest.approx(lm.texels_per_unit)
    n_tris = 0
    for s, mesh_doc in enumerate(doc["meshes"]):
        (prim,) = mesh_doc["primitives"]
        attrs = prim["attributes"]
        assert set(attrs) == {"POSITION", "TEXCOORD_0", RADIANCE_ATTRIBUTE}   # no COLOR_0
        uv_acc = doc["accessors"][attrs["TEXCOORD_0"]]
        assert (uv_acc["type"], uv_acc["componentType"]) == ("VEC2", 5126)
        positions = accessor(doc, binary, attrs["POSITION"])
        uv = accessor(doc, binary, attrs["TEXCOORD_0"])
        hdr = accessor(doc, binary, attrs[RADIANCE_ATTRIBUTE])
        tris = accessor(doc, binary, prim["indices"]).reshape(-1, 3)
        n_tris += len(tris)
        # each exported vertex is a lightmap vertex: position, UV and radiance together
        sel = lm.cell_surface == mesh.surface_names.index(mesh_doc["name"])
        used = np.unique(lm.triangles[sel])
        np.testing.assert_array_equal(positions, lm.vertices[used].astype(np.float32))
        np.testing.assert_array_equal(uv, lm.uv[used].astype(np.float32))
        np.testing.assert_array_equal(hdr, lm.vertex_radiance[used].astype(np.float32))
        np.testing.assert_array_equal(used[tris], lm.triangles[sel])
    assert n_tris == len(lm.triangles)
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0


@pytest.mark.parametrize("exposure", [0.0, -1.5])
def test_lightmap_texture_is_the_tone_mapped_atlas(baked, tmp_path, exposure):
    """The PNG holds min(L * 2**exposure, 1), sRGB encoded, as write_lightmap_images writes."""
    from radiosity.raster.tonemap import srgb_encode, to_srgb8
    from radiosity.pipeline.outputs import write_lightmap_images
    mesh, lm = baked
    doc, binary = read_file(export_lightmap(mesh, lm, tmp_path / "lm.glb", exposure=exposure))
    pixels = embedded_png(doc, binary)
    assert pixels.shape == lm.image.shape
    np.testing.assert_array_equal(pixels, to_srgb8(lm.image, exposure, "clamp"))
    expected = 255 * srgb_encode(np.minimum(lm.image * 2.0 ** exposure, 1.0))
    assert np.abs(pixels - expected).max() <= 1.0
    (png,) = write_lightmap_images(tmp_path / "atlas.png", lm, exposure=exposure)
    from PIL import Image
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), pixels)


@pytest.mark.parametrize("ext", EXTS)
def test_lightmap_round_trip_geometry(baked, tmp_path, ext):
    mesh, lm = baked
    scene = load_geometry(export_lightmap(mesh, lm, tmp_path / f"lm{ext}"))
    assert [s.name for s in scene.surfaces] == mesh.surface_names
    np.testing.assert_allclose([s.area for s in scene.surfaces], mesh.surface_area(), rtol=1e-6)
    assert sum(s.n_faces for s in scene.surfaces) == len(lm.triangles)


def test_write_result_with_lightmap(baked, cornell_scene, tmp_path):
    mesh, lm = baked
    radiosity = np.pi * (0.8 * mesh.patch_reflectance + mesh.emitted_radiance[mesh.patch_surface])
    result = Result(cornell_scene, mesh, None, None, radiosity)
    path = write_result_gltf(tmp_path / "r.glb", result, exposure=-2.0, lightmap=lm)
    doc, binary = read_file(path)
    assert doc["asset"]["extras"]["radiosity"]["exposure"] == -2.0
    assert sum(doc["accessors"][m["primitives"][0]["indices"]]["count"]
               for m in doc["meshes"]) == 3 * len(lm.triangles)
    assert embedded_png(doc, binary).shape == lm.image.shape
    with pytest.raises(RadiosityError, match="Lightmap"):
        write_result_gltf(tmp_path / "bad.glb", result, lightmap=np.zeros((4, 4, 3)))


def test_lightmap_needs_its_own_vertices(baked, tmp_path):
    mesh, lm = baked
    with pytest.raises(RadiosityError, match="lightmap's own vertices"):
        write_gltf(tmp_path / "x.glb", mesh.vertices, mesh.patches,
                   np.zeros((len(mesh.vertices), 3)), mesh.patch_surface, mesh.surface_names,
                   texture=lightmap_texture(lm))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.browser
def test_khronos_validator_accepts_lightmaps(baked, tmp_path):
    mesh, lm = baked
    paths = [export_lightmap(mesh, lm, tmp_path / "lm.glb"),
             export_lightmap(mesh, lm, tmp_path / "lm.gltf", exposure=-2.5)]
    reports = validate(paths)
    assert len(reports) == len(paths)
    for path, report in reports.items():
        _assert_clean(path, report)
        assert report["info"]["drawCallCount"] == len(mesh.surface_names)
        (image,) = [r for r in report["info"]["resources"] if r["pointer"] == "/images/0"]
        assert image["image"]["width"] == image["image"]["height"] == 256


@pytest.mark.parametrize("exposure", [2000.0, float("inf"), float("nan")])
def test_exposure_out_of_range_is_one_line(tmp_path, exposure):
    with pytest.raises(RadiosityError, match="exposure .* out of range"):
        write_gltf(tmp_path / "out.glb", *TRI, exposure=exposure)
    assert list(tmp_path.iterdir()) == []
