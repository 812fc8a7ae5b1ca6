"""The glTF / GLB loader."""

from __future__ import annotations

import json
import math
import os
import struct
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from radiosity.errors import RadiosityError, SceneError
from radiosity.io import load_scene
from radiosity.io.builtin import cornell_box
from radiosity.io.gltf import load_gltf, parse_glb, parse_gltf
from radiosity.scene import Scene

DATA = Path(__file__).resolve().parents[1] / "data"
HOSTILE = Path(__file__).resolve().parent / "hostile"

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gltf_doc import SQUARE_TRIS, UNIT_SQUARE, Gltf  # noqa: E402


def one_square(**node_fields) -> dict:
    g = Gltf()
    g.square_node(**node_fields)
    return g.finish()


# --- the Cornell box round trip ------------------------------------------------

@pytest.mark.parametrize("filename", ["cornell_box.gltf", "cornell_box.glb"])
def test_cornell_gltf_matches_builtin(filename):
    want = cornell_box()
    got = load_gltf(DATA / filename)
    assert got.name == "cornell_box"
    assert [s.name for s in got.surfaces] == [s.name for s in want.surfaces]
    for g, w in zip(got.surfaces, want.surfaces):
        assert g.material == w.material
        assert g.area == pytest.approx(w.area, rel=1e-9)
        # fronts face the same way: the summed area vectors agree
        np.testing.assert_allclose(g.area_vectors.sum(axis=0), w.area_vectors.sum(axis=0),
                                   rtol=1e-9, atol=1e-6)
    assert set(got.materials) == set(want.materials)
    for name, m in want.materials.items():
        np.testing.assert_allclose(got.materials[name].diffuse, m.diffuse, rtol=1e-15)
        np.testing.assert_allclose(got.materials[name].emission, m.emission, rtol=1e-12)
    cam, ref = got.camera, want.camera
    np.testing.assert_allclose(cam.position, ref.position, atol=1e-9)
    np.testing.assert_allclose(cam.look_at, ref.look_at, atol=1e-9)
    np.testing.assert_allclose(cam.up, ref.up, atol=1e-12)
    assert cam.fov == pytest.approx(ref.fov, rel=1e-12)
    assert (cam.width, cam.height) == (ref.width, ref.height)


def test_load_scene_dispatches_gltf_and_glb():
    for name in ("cornell_box.gltf", "cornell_box.glb"):
        assert len(load_scene(DATA / name).surfaces) == 8


# --- geometry -----------------------------------------------------------------

def test_translated_rotated_scaled_node():
    # 90 degrees about +z, then scale (2, 3, 1) before it: the square becomes 2 x 3
    half = math.sqrt(0.5)
    doc = one_square(translation=[1, 2, 3], rotation=[0, 0, half, half], scale=[2, 3, 1])
    (s,) = parse_gltf(doc).surfaces
    assert s.area == pytest.approx(6.0, rel=1e-12)
    # corner (1, 1, 0) -> scaled (2, 3, 0) -> rotated (-3, 2, 0) -> moved (-2, 4, 3)
    np.testing.assert_allclose(s.vertices, [[1, 2, 3], [1, 4, 3], [-2, 4, 3], [-2, 2, 3]],
                               atol=1e-12)
    np.testing.assert_allclose(s.area_vectors.sum(axis=0), [0, 0, 6], atol=1e-12)


def test_matrix_equals_trs_and_hierarchy_composes():
    g = Gltf()
    g.material()
    mesh = g.mesh(g.primitive())
    child = g.node(root=False, name="child", mesh=mesh, translation=[0, 0, 5])
    g.node(name="parent", children=[child], scale=[2, 2, 2], translation=[10, 0, 0])
    # the same world transform as one column-major matrix
    g.node(name="flat", mesh=mesh, matrix=[2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 10, 0, 10, 1])
    scene = parse_gltf(g.finish())
    np.testing.assert_allclose(scene.surface("child").vertices, scene.surface("flat").vertices)
    np.testing.assert_allclose(scene.surface("child").vertices[2], [12, 2, 10])
    assert scene.surface("child").area == pytest.approx(4.0)


def test_mirroring_transform_keeps_the_front():
    (s,) = parse_gltf(one_square(scale=[-1, 1, 1])).surfaces
    # the spec: under a negative determinant the clockwise side is the front,
    # so the front still faces +z
    np.testing.assert_allclose(s.area_vectors.sum(axis=0), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(s.vertices[:, 0], [0, -1, -1, 0])


@pytest.mark.parametrize("mode, indices", [
    (4, [0, 1, 2, 0, 2, 3]),
    (5, [1, 2, 0, 3]),       # strip: (1 2 0), (0 2 3) after the odd flip
    (6, [0, 1, 2, 3]),       # fan around corner 0
    (4, None),               # not indexed: one triangle
])
def test_primitive_modes(mode, indices):
    g = Gltf()
    g.material()
    positions = UNIT_SQUARE[:3] if indices is None else UNIT_SQUARE
    g.node(name="n", mesh=g.mesh(g.primitive(positions, indices=indices, mode=mode)))
    (s,) = parse_gltf(g.finish()).surfaces
    want = 0.5 if indices is None else 1.0
    assert s.area == pytest.approx(want)
    np.testing.assert_allclose(s.area_vectors, np.tile([0, 0, want / s.n_faces], (s.n_faces, 1)),
                               atol=1e-12)


@pytest.mark.parametrize("index_dtype", ["<u1", "<u2", "<u4"])
def test_index_component_types(index_dtype):
    g = Gltf()
    g.material()
    g.node(name="n", mesh=g.mesh(g.primitive(index_dtype=index_dtype)))
    assert parse_gltf(g.finish()).surfaces[0].area == pytest.approx(1.0)


def test_byte_stride_and_accessor_offset():
    g = Gltf()
    g.material()
    # interleaved: position (12 bytes) + 8 bytes of other data per vertex,
    # behind 20 unrelated bytes at the start of the view
    rows = b"".join(p.astype("<f4").tobytes() + b"\xff" * 8 for p in UNIT_SQUARE)
    view = g.view(b"\x07" * 20 + rows, stride=20)
    g.doc["accessors"].append({"bufferView": view, "byteOffset": 20, "componentType": 5126,
                               "count": 4, "type": "VEC3"})
    idx = g.accessor(SQUARE_TRIS.astype("<u2"), 5123, "SCALAR")
    g.node(name="n", mesh=g.mesh({"attributes": {"POSITION": 0}, "indices": idx,
                                  "material": 0}))
    (s,) = parse_gltf(g.finish()).surfaces
    np.testing.assert_allclose(s.vertices, UNIT_SQUARE)


def test_normalized_quantized_positions():
    g = Gltf()
    g.material()
    pos = g.accessor((UNIT_SQUARE * 255).astype("<u1").repeat(1, axis=0), 5121, "VEC3",
                     normalized=True)
    g.node(name="n", mesh=g.mesh({"attributes": {"POSITION": pos}, "material": 0,
                                  "indices": g.accessor(SQUARE_TRIS.astype("<u1"), 5121,
                                                        "SCALAR")}))
    assert parse_gltf(g.finish()).surfaces[0].area == pytest.approx(1.0)


def test_sparse_accessor_substitution():
    g = Gltf()
    g.material()
    prim = g.primitive()
    acc = g.doc["accessors"][prim["attributes"]["POSITION"]]
    acc["sparse"] = {"count": 1,
                     "indices": {"bufferView": g.view(np.array([2], "<u2").tobytes()),
                                 "componentType": 5123},
                     "values": {"bufferView": g.view(np.array([2, 2, 0], "<f4").tobytes())}}
    g.node(name="n", mesh=g.mesh(prim))
    (s,) = parse_gltf(g.finish()).surfaces
    np.testing.assert_allclose(s.vertices[2], [2, 2, 0])
    assert s.area == pytest.approx(2.0)


# --- names, materials, camera ---------------------------------------------------

def test_surface_names():
    g = Gltf()
    a, b = g.material("a"), g.material("b")
    two = g.mesh(g.primitive(material=a), g.primitive(material=b), name="two")
    g.node(name="multi", mesh=two)                                    # multi.a, multi.b
    g.node(mesh=g.mesh(g.primitive(material=a), name="meshname"))     # mesh name
    g.node(mesh=g.mesh(g.primitive(material=a)))                      # node<i>
    g.node(name="dup", mesh=g.mesh(g.primitive(material=a)))
    g.node(name="dup", mesh=g.mesh(g.primitive(material=a)))
    g.node(name="same", mesh=g.mesh(g.primitive(material=a), g.primitive(material=a)))
    names = [s.name for s in parse_gltf(g.finish()).surfaces]
    assert names == ["multi.a", "multi.b", "meshname", "node2", "dup", "dup_2", "same"]


def test_instanced_mesh_gives_one_surface_per_node():
    g = Gltf()
    g.material()
    mesh = g.mesh(g.primitive())
    g.node(name="a", mesh=mesh)
    g.node(name="b", mesh=mesh, translation=[0, 0, 1])
    scene = parse_gltf(g.finish())
    assert [s.name for s in scene.surfaces] == ["a", "b"]
    assert scene.surface("b").vertices[:, 2].tolist() == [1, 1, 1, 1]


def test_material_mapping():
    g = Gltf()
    g.material("lamp", base=(0.25, 0.5, 0.75), emissive=(1.0, 0.5, 0.0), strength=8.0)
    g.square_node()
    scene = parse_gltf(g.finish())
    m = scene.materials["lamp"]
    np.testing.assert_array_equal(m.diffuse, [0.25, 0.5, 0.75])
    np.testing.assert_array_equal(m.emission, [8.0, 4.0, 0.0])
    assert scene.emitters[0].name == "square"


def test_primitive_without_material_is_grey():
    g = Gltf()
    g.node(name="n", mesh=g.mesh(g.primitive(material=None)))
    with pytest.warns(UserWarning, match="without a material"):
        scene = parse_gltf(g.finish())
    np.testing.assert_array_equal(scene.materials[scene.surfaces[0].material].diffuse,
                                  [0.5] * 3)


def test_camera_from_node():
    g = Gltf()
    g.square_node()
    g.doc["cameras"] = [{"type": "perspective",
                         "perspective": {"yfov": 0.5, "aspectRatio": 1.5, "znear": 0.1}}]
    # turned 90 degrees about +y: it looks down world -x
    half = math.sqrt(0.5)
    g.node(camera=0, translation=[5, 1, 0], rotation=[0, half, 0, half])
    cam = parse_gltf(g.finish()).camera
    np.testing.assert_allclose(cam.position, [5, 1, 0])
    np.testing.assert_allclose(np.subtract(cam.look_at, cam.position), [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cam.up, [0, 1, 0], atol=1e-12)
    assert cam.fov == pytest.approx(math.degrees(0.5))
    assert (cam.width, cam.height) == (384, 256)


def test_points_and_lines_are_skipped_with_warning():
    g = Gltf()
    g.material()
    g.node(name="n", mesh=g.mesh(g.primitive(), g.primitive(mode=1, indices=[0, 1])))
    with pytest.warns(UserWarning, match="no area; skipped"):
        scene = parse_gltf(g.finish())
    assert scene.surfaces[0].area == pytest.approx(1.0)


def test_external_buffer_and_glb(tmp_path):
    g = Gltf()
    g.square_node()
    doc = g.finish()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "my data.bin").write_bytes(bytes(g.data))
    doc["buffers"][0]["uri"] = "my%20data.bin"
    (tmp_path / "sub" / "s.gltf").write_text(json.dumps(doc))
    (tmp_path / "s.glb").write_bytes(g.glb())
    for path in (tmp_path / "sub" / "s.gltf", tmp_path / "s.glb"):
        scene = load_gltf(path)
        assert scene.name == "s" and scene.surfaces[0].area == pytest.approx(1.0)


def test_no_scenes_uses_root_nodes():
    doc = one_square(translation=[0, 0, 2])
    del doc["scenes"], doc["scene"]
    assert parse_gltf(doc).surfaces[0].vertices[0, 2] == 2


# --- errors -------------------------------------------------------------------

def _broken(edit) -> dict:
    g = Gltf()
    g.square_node()
    doc = g.finish()
    edit(doc)
    return doc


def _set(path, value):
    def edit(doc):
        obj = doc
        for key in path[:-1]:
            obj = obj[key]
        obj[path[-1]] = value
    return edit


def _delete(path):
    def edit(doc):
        obj = doc
        for key in path[:-1]:
            obj = obj[key]
        del obj[path[-1]]
    return edit


GLTF_ERRORS = [
    (_set(["buffers", 0, "uri"], "missing.bin"), "missing buffer"),
    (_delete(["buffers", 0, "uri"]), "missing buffer"),
    (_set(["buffers", 0, "uri"], "data:application/octet-stream;base64,@@@"), "base64"),
    (_set(["buffers", 0, "byteLength"], 10 ** 6), "declares 1000000 bytes"),
    (_set(["accessors", 0, "count"], 1000), "out of bounds"),
    (_set(["accessors", 0, "byteOffset"], 40), "out of bounds"),
    (_set(["bufferViews", 0, "byteLength"], 10 ** 6), "outside its"),
    (_set(["bufferViews", 0, "byteStride"], 4), "byteStride"),
    (_set(["accessors", 0, "componentType"], 5130), "componentType"),
    (_set(["accessors", 0, "type"], "VEC2"), "unsupported type"),
    (_set(["accessors", 1, "componentType"], 5126), "componentType"),
    (_set(["meshes", 0, "primitives", 0, "mode"], 7), "unsupported primitive mode 7"),
    (_set(["meshes", 0, "primitives", 0, "attributes"], {"NORMAL": 0}), "no POSITION"),
    (_set(["meshes", 0, "primitives", 0, "attributes", "POSITION"], 9), "does not exist"),
    (_set(["meshes", 0, "primitives", 0, "material"], 3), "does not exist"),
    (_set(["nodes", 0, "mesh"], "zero"), "does not exist"),
    (_set(["nodes", 0, "translation"], [float("nan"), 0, 0]), "NaN"),
    (_set(["nodes", 0, "translation"], [1e308, 0, 0]), None),
    (_set(["nodes", 0, "matrix"], [1e308] * 16), "NaN or infinite"),
    (_set(["nodes", 0, "rotation"], [0, 0, 0, 0]), "quaternion is zero"),
    (_set(["nodes", 0, "children"], [0]), "cycle"),
    (_set(["scene"], 4), "does not exist"),
    (_set(["materials", 0, "doubleSided"], "yes"), "'doubleSided' must be true or false"),
    (_set(["materials", 0, "emissiveFactor"], [-1, 0, 0]), "negative"),
    (_set(["extensionsRequired"], ["KHR_draco_mesh_compression"]), "unsupported extension"),
    (_set(["asset", "version"], "1.0"), "version"),
    (_set(["nodes"], []), "does not exist"),
    (_set(["scenes", 0, "nodes"], []), "empty scene"),
    (_set(["meshes", 0, "primitives"], []), "no 'primitives'"),
    (_set(["meshes", 0, "primitives", 0, "indices"], 0), "componentType"),
    (_set(["accessors", 1, "count"], 5), "not a multiple of 3"),
]


@pytest.mark.parametrize("edit, message", GLTF_ERRORS)
def test_bad_gltf_raises_one_line(edit, message):
    doc = _broken(edit)
    with pytest.raises(SceneError) as info:
        parse_gltf(doc, source="f.gltf")
    msg = str(info.value)
    assert msg.startswith("f.gltf: ") and "\n" not in msg
    if message:
        assert message in msg


@pytest.mark.parametrize("edit, what", [
    (_set(["materials", 0, "pbrMetallicRoughness", "baseColorFactor"], [1, 1, 1, 1]),
     "baseColorFactor RGB [1.0, 1.0, 1.0]"),
    (_delete(["materials", 0, "pbrMetallicRoughness", "baseColorFactor"]),
     "default when baseColorFactor is absent"),
])
def test_a_reflectance_of_one_is_capped_with_one_warning(edit, what):
    from radiosity.scene import MAX_REFLECTANCE

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = parse_gltf(_broken(edit), source="f.gltf")
    (mat,) = scene.materials.values()
    assert np.all(mat.diffuse == MAX_REFLECTANCE) and MAX_REFLECTANCE < 1
    capped = [w for w in caught if "capped" in str(w.message)]
    assert len(capped) == 1 and what in str(capped[0].message)


def test_double_sided_material_makes_its_surfaces_two_sided():
    g = Gltf()
    g.material("one")
    g.material("two")
    g.doc["materials"][1]["doubleSided"] = True
    g.node(name="a", mesh=g.mesh(g.primitive(material=0)))
    g.node(name="b", mesh=g.mesh(g.primitive(material=1)))
    scene = parse_gltf(g.finish())
    assert {s.name: s.two_sided for s in scene.surfaces} == {"a": False, "b": True}


def test_index_out_of_range():
    g = Gltf()
    g.material()
    g.node(name="n", mesh=g.mesh(g.primitive(indices=[0, 1, 4])))
    with pytest.raises(SceneError, match="vertex index 4 is out of range"):
        parse_gltf(g.finish())


def test_nan_positions():
    g = Gltf()
    g.material()
    g.node(name="n", mesh=g.mesh(g.primitive(positions=[[0, 0, 0], [1, 0, 0], [0, np.nan, 0]],
                                             indices=None)))
    with pytest.raises(SceneError, match="NaN"):
        parse_gltf(g.finish())


@pytest.mark.parametrize("content, message", [
    (b'{"asset": {"version": "2.0"}, ', "broken glTF JSON"),
    (b'[1, 2]', "top level is not an object"),
    (b'{"asset": 1, "nodes": {"a": 1}}', "not an array"),
    (b"\xff\xfe{}", "not UTF-8"),
    (b"[" * 100000, "broken glTF JSON"),
])
def test_bad_json_files(tmp_path, content, message):
    path = tmp_path / "bad.gltf"
    path.write_bytes(content)
    with pytest.raises(SceneError, match=f"^{path}(:\\d+)?: .*{message}"):
        load_gltf(path)


def _glb_with(header=None, chunk=None, extra=b"") -> bytes:
    g = Gltf()
    g.square_node()
    data = bytearray(g.glb())
    if header:
        data[:12] = struct.pack("<4sII", *header)
    if chunk:
        data[12:20] = struct.pack("<II", *chunk)
    return bytes(data) + extra


@pytest.mark.parametrize("data, message", [
    (_glb_with(header=(b"glTF", 1, 0)), "version 1"),
    (_glb_with(extra=b"\0\0\0\0"), "header gives length"),
    (_glb_with(chunk=(10 ** 6, 0x4E4F534A)), "runs past the end"),
    (b"glTF" + struct.pack("<IIII", 2, 24, 4, 0x004E4942) + b"\0" * 4,
     "does not start with a JSON chunk"),
    (b"glTF" + struct.pack("<II", 2, 16) + b"\0\0\0\0", "truncated"),
])
def test_bad_glb(data, message):
    with pytest.raises(SceneError, match=message):
        parse_glb(data, source="x.glb")


@pytest.mark.parametrize("data, message", [
    (b"GLTF" + bytes(20), r"bad magic b'GLTF'"),
    (b"glT", "shorter than its 12-byte header"),
    (b'{"asset": {"version": "2.0"}}', "bad magic"),   # JSON saved as .glb
])
def test_bad_glb_file(tmp_path, data, message):
    path = tmp_path / "x.glb"
    path.write_bytes(data)
    with pytest.raises(SceneError, match=f"^{path}: .*{message}"):
        load_gltf(path)


# --- fuzzing ------------------------------------------------------------------

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
_GOOD_GLB = _glb_with()


def _loads_or_explains(call) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scene = call()
    except RadiosityError as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert isinstance(scene, Scene)


@FUZZ
@given(st.binary(min_size=0, max_size=40), st.integers(0, 40))
def test_fuzz_glb_header(garbage, cut):
    # overwrite the start (header, first chunk header, start of the JSON) and
    # cut the file short
    data = garbage + _GOOD_GLB[len(garbage):]
    _loads_or_explains(lambda: parse_glb(data[:len(data) - cut], source="fuzz.glb"))


@FUZZ
@given(st.binary(max_size=300))
def test_fuzz_any_bytes(data):
    _loads_or_explains(lambda: parse_glb(data, source="fuzz"))


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 10) | st.floats() | st.text(max_size=5)
    | st.sampled_from([2 ** 31, 3 * 10 ** 8, 2 ** 62, "../../etc/passwd", "/dev/zero",
                       "%2e%2e/x.bin", "file:///etc/passwd"]),
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(["nodes", "mesh", "meshes", "primitives", "attributes",
                                       "POSITION", "indices", "accessors", "bufferView",
                                       "count", "type", "componentType", "scenes", "scene",
                                       "children", "matrix", "materials", "camera",
                                       "uri", "byteLength", "sparse", "images"]),
                      inner, max_size=4),
    max_leaves=20)


@FUZZ
@given(st.sampled_from(["nodes", "meshes", "accessors", "bufferViews", "materials",
                        "scenes", "cameras", "buffers"]), st.integers(0, 3), _json)
def test_fuzz_document_structure(key, index, value):
    # replace one part of a good document with random JSON
    g = Gltf()
    g.square_node()
    doc = g.finish()
    items = doc.setdefault(key, [])
    if index < len(items):
        items[index] = value
    else:
        doc[key] = value
    _loads_or_explains(lambda: parse_gltf(doc, source="fuzz.gltf"))


# --- hostile files: what a scene may read, and what it may make us allocate -------

def _one_line_fast(fn, seconds=1.0):
    """The one-line SceneError that ``fn()`` raises within ``seconds``."""
    start = time.perf_counter()
    with pytest.raises(SceneError) as info:
        fn()
    assert time.perf_counter() - start < seconds
    msg = str(info.value)
    assert "\n" not in msg and msg
    return msg


def _external_scene(tmp_path, uri, byte_length=None):
    """scene/s.gltf with one square whose buffer is the file ``uri``; the buffer's
    bytes are also written to scene/buf.bin and to secret.bin outside the folder."""
    g = Gltf()
    g.square_node()
    doc = g.finish()
    folder = tmp_path / "scene"
    folder.mkdir(exist_ok=True)
    (folder / "buf.bin").write_bytes(bytes(g.data))
    (tmp_path / "secret.bin").write_bytes(bytes(g.data))
    doc["buffers"][0]["uri"] = uri
    if byte_length is not None:
        doc["buffers"][0]["byteLength"] = byte_length
    path = folder / "s.gltf"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("uri", ["../secret.bin", "%2e%2e/secret.bin", "%2E%2E%2Fsecret.bin",
                                 "ABSOLUTE", "LINK", "sub/../../secret.bin"])
def test_buffer_uri_outside_the_folder_is_refused(tmp_path, uri):
    if uri == "ABSOLUTE":
        uri = str(tmp_path / "secret.bin")
    path = _external_scene(tmp_path, uri)
    if uri == "LINK":
        (path.parent / "LINK").symlink_to(tmp_path / "secret.bin")
    msg = _one_line_fast(lambda: load_gltf(path))
    assert str(path) in msg and repr(uri) in msg and "outside" in msg
    msg = _one_line_fast(lambda: load_scene(path))
    assert repr(uri) in msg
    # trusted: the opt-in reads it
    assert load_gltf(path, allow_outside_files=True).surfaces[0].area == pytest.approx(1.0)
    assert load_scene(path, allow_outside_files=True).surfaces[0].area == pytest.approx(1.0)


def test_etc_passwd_is_never_vertex_data(tmp_path):
    path = _external_scene(tmp_path, "../../../../../../../../etc/passwd", byte_length=48)
    assert "outside" in _one_line_fast(lambda: load_gltf(path))


@pytest.mark.parametrize("uri", ["file:///etc/passwd", "http://example.com/a.bin",
                                 "buf.bin%00.png", ""])
def test_buffer_uri_with_a_scheme_or_junk_is_refused(tmp_path, uri):
    path = _external_scene(tmp_path, uri)
    assert repr(uri) in _one_line_fast(lambda: load_gltf(path, allow_outside_files=True))


def test_inside_buffer_and_symlink_inside_still_load(tmp_path):
    path = _external_scene(tmp_path, "alias.bin")
    (path.parent / "alias.bin").symlink_to(path.parent / "buf.bin")
    assert load_gltf(path).surfaces[0].area == pytest.approx(1.0)


def test_image_uri_outside_the_folder_is_refused(tmp_path):
    path = _external_scene(tmp_path, "buf.bin")
    doc = json.loads(path.read_text())
    doc["images"] = [{"uri": "../../etc/passwd"}]
    path.write_text(json.dumps(doc))
    assert "images[0]" in _one_line_fast(lambda: load_gltf(path))
    doc["images"] = [{"uri": "texture.png"}, {"uri": "data:image/png;base64,AAAA"}]
    path.write_text(json.dumps(doc))
    load_gltf(path)  # images inside the folder are not read at all: no complaint


def _load_without_blocking(path, seconds=5.0):
    """load_gltf(path) in a thread: it must refuse within ``seconds``; the SceneError's text."""
    box = {}

    def run():
        try:
            load_gltf(path)
        except SceneError as exc:
            box["msg"] = str(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), "load_gltf blocked on a FIFO"
    return box["msg"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_fifo_buffer_is_refused_without_blocking(tmp_path):
    path = _external_scene(tmp_path, "pipe.bin")
    os.mkfifo(path.parent / "pipe.bin")
    msg = _load_without_blocking(path)
    assert "FIFO" in msg and "\n" not in msg


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_device_buffer_is_refused(tmp_path, device):
    path = _external_scene(tmp_path, device, byte_length=1 << 30)
    msg = _one_line_fast(lambda: load_gltf(path, allow_outside_files=True))
    assert "device" in msg
    (path.parent / "zero.bin").symlink_to(device)
    path2 = _external_scene(tmp_path, "zero.bin", byte_length=1 << 30)
    assert "outside" in _one_line_fast(lambda: load_gltf(path2))
    assert "device" in _one_line_fast(lambda: load_gltf(path2, allow_outside_files=True))


def test_buffer_file_shorter_than_declared_is_refused(tmp_path):
    path = _external_scene(tmp_path, "buf.bin", byte_length=10 ** 12)
    msg = _one_line_fast(lambda: load_gltf(path))
    assert "declares 1000000000000 bytes" in msg


def test_buffer_file_longer_than_declared_reads_the_declared_part(tmp_path):
    path = _external_scene(tmp_path, "buf.bin")
    with open(path.parent / "buf.bin", "ab") as f:
        f.write(b"\xff" * 4096)
    assert load_gltf(path).surfaces[0].area == pytest.approx(1.0)


def test_scene_file_that_is_a_fifo_is_refused(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs here")
    os.mkfifo(tmp_path / "p.gltf")
    assert "FIFO" in _load_without_blocking(tmp_path / "p.gltf")
    assert "not a regular file" in _one_line_fast(lambda: load_scene(tmp_path / "p.gltf"))
    (tmp_path / "d.gltf").mkdir()
    assert "not a regular file" in _one_line_fast(lambda: load_scene(tmp_path / "d.gltf"))


def _bufferless(count, kind="SCALAR", ctype=5125, sparse=None):
    """A square whose indices accessor has no bufferView and ``count`` elements."""
    g = Gltf()
    g.square_node()
    doc = g.finish()
    acc = {"componentType": ctype, "count": count, "type": kind}
    if sparse is not None:
        acc["sparse"] = sparse
    doc["accessors"].append(acc)
    doc["meshes"][0]["primitives"][0]["indices"] = len(doc["accessors"]) - 1
    return doc


@pytest.mark.parametrize("count", [3 * 10 ** 8, 10 ** 9, 2 ** 62])
def test_bufferless_accessor_count_bomb_is_refused(count):
    doc = _bufferless(count)
    assert len(json.dumps(doc)) < 2000
    msg = _one_line_fast(lambda: parse_gltf(doc, source="bomb.gltf"))
    assert "accessors[2]" in msg and str(count) in msg


def test_bufferless_position_bomb_is_refused():
    g = Gltf()
    g.square_node()
    doc = g.finish()
    doc["accessors"].append({"componentType": 5126, "count": 3 * 10 ** 8, "type": "VEC3"})
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = len(doc["accessors"]) - 1
    del doc["meshes"][0]["primitives"][0]["indices"]
    _one_line_fast(lambda: parse_gltf(doc, source="bomb.gltf"))


def test_sparse_accessor_bomb_is_refused():
    g = Gltf()
    g.square_node()
    where = g.view(np.array([0], "<u4").tobytes())
    values = g.view(np.array([1], "<u4").tobytes())
    doc = g.finish()
    doc["accessors"].append({"componentType": 5125, "count": 3 * 10 ** 8, "type": "SCALAR",
                             "sparse": {"count": 1, "indices": {"bufferView": where,
                                                                "componentType": 5125},
                                        "values": {"bufferView": values}}})
    doc["meshes"][0]["primitives"][0]["indices"] = len(doc["accessors"]) - 1
    _one_line_fast(lambda: parse_gltf(doc, source="bomb.gltf"))


def test_small_bufferless_accessor_still_reads_as_zeros():
    # six zero indices: two degenerate triangles, which the scene refuses as having no area
    with pytest.raises(SceneError):
        parse_gltf(_bufferless(6))
    g = Gltf()
    g.square_node()
    doc = g.finish()
    doc["accessors"].append({"componentType": 5126, "count": 4, "type": "VEC3"})
    assert parse_gltf(doc).surfaces[0].area == pytest.approx(1.0)  # unused: no effect


def test_instancing_bomb_is_refused():
    # one big mesh (a bufferless POSITION of 300,000 vertices, within the
    # accessor budget) instanced by thousands of nodes: the output is bounded too
    g = Gltf()
    g.material()
    doc = g.finish()
    doc["accessors"] = [{"componentType": 5126, "count": 300_000, "type": "VEC3"}]
    doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}]
    doc["nodes"] = [{"mesh": 0} for _ in range(5000)]
    doc["scenes"] = [{"nodes": list(range(5000))}]
    assert len(json.dumps(doc)) < 100_000
    _one_line_fast(lambda: parse_gltf(doc, source="bomb.gltf"), seconds=2)


def _chain(depth, extra_child=False):
    g = Gltf()
    g.square_node()  # node 0, a root
    doc = g.finish()
    doc["nodes"][0]["children"] = [1]
    for i in range(1, depth):
        doc["nodes"].append({"children": [i + 1, i + 1] if extra_child else [i + 1]})
    doc["nodes"].append({"mesh": 0})
    return doc


def test_node_listed_twice_as_a_child_is_refused():
    doc = _chain(40, extra_child=True)
    assert len(json.dumps(doc)) < 3000
    msg = _one_line_fast(lambda: parse_gltf(doc, source="twice.gltf"))
    assert "nodes[2]" in msg and "parent" in msg


def test_node_under_two_parents_is_refused():
    doc = one_square()
    doc["nodes"] += [{"children": [0]}, {"children": [0]}]
    doc["scenes"][0]["nodes"] = [1, 2]
    msg = _one_line_fast(lambda: parse_gltf(doc, source="two.gltf"))
    assert "nodes[0]" in msg and "parent" in msg


def test_scene_root_that_is_a_child_is_refused():
    doc = one_square()
    doc["nodes"].append({"children": [0]})
    doc["scenes"][0]["nodes"] = [1, 0]
    assert "nodes[0]" in _one_line_fast(lambda: parse_gltf(doc, source="r.gltf"))
    doc["scenes"][0]["nodes"] = [0, 0]
    assert "nodes[0]" in _one_line_fast(lambda: parse_gltf(doc, source="r.gltf"))


@pytest.mark.parametrize("cycle", [[[0]], [[1], [0]], [[1], [2], [0]]])
def test_cycles_are_refused(cycle):
    doc = one_square()
    base = len(doc["nodes"])
    for children in cycle:
        doc["nodes"].append({"children": [base + c for c in children]})
    if cycle == [[0]]:
        doc["nodes"][base]["children"] = [base]
    doc["scenes"][0]["nodes"].append(base)
    _one_line_fast(lambda: parse_gltf(doc, source="c.gltf"))
    del doc["scenes"], doc["scene"]  # no scenes: every root node; the cycle has none
    assert "cycle" in _one_line_fast(lambda: parse_gltf(doc, source="c.gltf"))


def test_deep_chain_loads_in_linear_time():
    times = []
    for depth in (10_000, 100_000):
        doc = _chain(depth)
        start = time.perf_counter()
        scene = parse_gltf(doc)
        times.append(time.perf_counter() - start)
        assert len(scene.surfaces) == 2
    assert times[1] < 10  # 0.2 s alone; it was 113 s with the path copied per level


def test_many_equal_names_are_made_unique_in_linear_time():
    doc = one_square(name="a")
    n = 20_000
    doc["nodes"] += [{"mesh": 0, "name": "a"} for _ in range(n)] + [{"mesh": 0, "name": "a_3"}]
    doc["scenes"][0]["nodes"] = list(range(n + 2))
    start = time.perf_counter()
    scene = parse_gltf(doc)
    assert time.perf_counter() - start < 20  # about 2 s; it was 46 s when quadratic
    names = [s.name for s in scene.surfaces]
    assert len(set(names)) == n + 2
    assert names[:4] == ["a", "a_2", "a_3", "a_4"] and names[-1] == "a_3_2"


@FUZZ
@given(st.lists(st.lists(st.integers(0, 7), max_size=4), min_size=1, max_size=8),
       st.lists(st.integers(0, 7), max_size=4))
def test_fuzz_node_hierarchy(children, roots):
    # random children lists and scene roots over up to eight nodes, one with the square
    doc = one_square()
    doc["nodes"] = [{"children": [c for c in kids if c < len(children)], "mesh": 0}
                    for kids in children]
    doc["scenes"][0]["nodes"] = [r for r in roots if r < len(children)]
    start = time.perf_counter()
    _loads_or_explains(lambda: parse_gltf(doc, source="fuzz.gltf"))
    assert time.perf_counter() - start < 1


_HOSTILE_SAYS = {
    "gltf_uri_parent.gltf": "outside", "gltf_uri_absolute.gltf": "outside",
    "gltf_uri_percent.gltf": "outside", "gltf_uri_dev_zero.gltf": "outside",
    "gltf_uri_file_scheme.gltf": "scheme", "gltf_uri_short.gltf": "declares 1048576 bytes",
    "gltf_image_outside.gltf": "images[0]", "gltf_count_bomb.gltf": "count 300000000",
    "gltf_count_bomb.glb": "count 1000000000", "gltf_twice_child.gltf": "twice",
    "gltf_two_parents.gltf": "two parents", "gltf_cycle.gltf": "cycle",
}


@pytest.mark.parametrize("name", sorted(_HOSTILE_SAYS))
def test_hostile_files(name):
    # the fixed corpus (tests/io/hostile/make_gltf.py writes it): one line, at once
    path = HOSTILE / name
    assert path.stat().st_size < 10_000
    msg = _one_line_fast(lambda: load_scene(path))
    assert msg.startswith(str(path)) and _HOSTILE_SAYS[name] in msg


def test_hostile_corpus_is_complete():
    assert sorted(p.name for p in HOSTILE.glob("gltf_*.gl*")) == sorted(_HOSTILE_SAYS)


def test_budget_counts_external_buffers_before_their_accessors(tmp_path, monkeypatch):
    # a big external buffer is counted in the file's size before its accessors
    # are charged, so a legitimate large scene is not refused
    import radiosity.io.gltf as gltf_module
    monkeypatch.setattr(gltf_module, "_ALLOC_FIXED", 0)
    g = Gltf()
    g.material()
    rng = np.random.default_rng(1)
    g.node(mesh=g.mesh(g.primitive(positions=rng.random((30_000, 3)), indices=None)))
    doc = g.finish()
    (tmp_path / "big.bin").write_bytes(bytes(g.data))
    doc["buffers"][0]["uri"] = "big.bin"
    (tmp_path / "big.gltf").write_text(json.dumps(doc))
    assert len(load_gltf(tmp_path / "big.gltf").surfaces) == 1


_SEGMENTS = ["..", ".", "%2e%2e", "%2E.", "buf.bin", "secret.bin", "sub", "link", "%2f", "",
             "out", "%2e%2e%2fsecret.bin"]


@FUZZ
@given(st.lists(st.sampled_from(_SEGMENTS), min_size=1, max_size=6), st.booleans())
def test_fuzz_buffer_uri_never_reads_outside(segments, absolute):
    # a square inside the folder (area 1) and one outside it (area 49): whatever
    # the URI, the outside one is never read
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        g = Gltf()
        g.square_node()
        inside = bytes(g.data)
        outside = bytearray(inside)
        outside[:48] = (UNIT_SQUARE * 7).tobytes()
        folder = tmp / "scene"
        (folder / "sub").mkdir(parents=True)
        (folder / "buf.bin").write_bytes(inside)
        (folder / "sub" / "buf.bin").write_bytes(inside)
        (tmp / "secret.bin").write_bytes(bytes(outside))
        (folder / "link").symlink_to(tmp)
        (folder / "out").symlink_to(tmp / "secret.bin")
        uri = "/".join(segments)
        if absolute:
            uri = str(folder) + "/" + uri
        doc = g.finish()
        doc["buffers"][0]["uri"] = uri
        (folder / "s.gltf").write_text(json.dumps(doc))
        try:
            scene = load_gltf(folder / "s.gltf")
        except SceneError as exc:
            assert "\n" not in str(exc)
        else:
            assert scene.surfaces[0].area == pytest.approx(1.0), uri


def test_a_double_sided_plate_between_two_lamps_is_lit_on_each_side():
    from radiosity.formfactors.closed_forms import parallel_rectangles
    from radiosity.pipeline.runner import Settings, solve_scene

    g = Gltf()
    g.material("grey", base=(0.6, 0.6, 0.6))
    g.doc["materials"][0]["doubleSided"] = True
    g.material("lamp_a", base=(0, 0, 0), emissive=(1, 1, 1), strength=2.0)
    g.material("lamp_b", base=(0, 0, 0), emissive=(0.5, 0.5, 0.5))
    g.node(name="plate", mesh=g.mesh(g.primitive(material=0)))
    # the unit square, turned to face down at z = 0.5 and up at z = -0.5
    g.node(name="top", mesh=g.mesh(g.primitive(material=1)),
           translation=[0, 1, 0.5], rotation=[1, 0, 0, 0])
    g.node(name="bottom", mesh=g.mesh(g.primitive(material=2)), translation=[0, 0, -0.5])
    # the mesh pass: the lamps' light through the exact form factors (the direct pass
    # samples it at 3 x 3 points an element, 0.45% off at 32 patches)
    L = solve_scene(parse_gltf(g.finish()),
                    Settings(method="exact", patches=32, image_pass="mesh")).surface_radiance()
    F = parallel_rectangles(1.0, 1.0, 0.5)
    assert L["plate"] == pytest.approx(np.full(3, 0.6 * 2.0 * F), rel=2e-3)
    assert L["plate (back)"] == pytest.approx(np.full(3, 0.6 * 0.5 * F), rel=2e-3)


def test_normals_are_read_per_corner_and_bent_by_a_non_uniform_scale():
    g = Gltf()
    g.material()
    prim = g.primitive()
    # a tilted normal on the square (the shading normal is the file's, not the facet's)
    n = np.tile(np.array([[1.0, 0.0, 1.0]]) / np.sqrt(2), (4, 1)).astype("<f4")
    prim["attributes"]["NORMAL"] = g.accessor(n, 5126, "VEC3")
    g.node(name="square", mesh=g.mesh(prim), scale=[2.0, 1.0, 1.0])
    scene = parse_gltf(g.finish())
    got = scene.surfaces[0].normals
    assert got.shape == (6, 3)
    # positions stretch 2x in x: a normal (1, 0, 1) goes by the inverse transpose to (1/2, 0, 1)
    want = np.array([0.5, 0.0, 1.0]) / np.linalg.norm([0.5, 0.0, 1.0])
    assert np.allclose(got, want)


def test_zero_normals_leave_the_surface_smoothed_with_a_warning():
    g = Gltf()
    g.material()
    prim = g.primitive()
    prim["attributes"]["NORMAL"] = g.accessor(np.zeros((4, 3), "<f4"), 5126, "VEC3")
    g.node(name="square", mesh=g.mesh(prim))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = parse_gltf(g.finish())
    assert scene.surfaces[0].normals is None
    assert any("NORMAL has zero vectors" in str(w.message) for w in caught)
