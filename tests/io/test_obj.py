"""The OBJ + MTL loader, and the load_scene dispatcher."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from radiosity.errors import RadiosityError, SceneError
from radiosity.io import load_scene
from radiosity.io.builtin import cornell_box
from radiosity.io.obj import load_obj, parse_mtl, parse_obj
from radiosity.scene import Scene

DATA = Path(__file__).resolve().parents[1] / "data"

# Grey-default and similar warnings are asserted where they matter; elsewhere
# they are noise.
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def parse_quietly(text: str, **kwargs) -> Scene:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return parse_obj(text, **kwargs)


def write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def assert_same_materials(got, want):
    assert set(got) == set(want)
    for name, m in want.items():
        g = got[name]
        assert g.name == name
        np.testing.assert_array_equal(g.diffuse, m.diffuse)
        np.testing.assert_array_equal(g.emission, m.emission)
        np.testing.assert_array_equal(g.specular, m.specular)
        assert g.shininess == m.shininess


# --- the Cornell box round trip ------------------------------------------------

def test_cornell_obj_matches_builtin():
    want = cornell_box()
    got = load_obj(DATA / "cornell_box.obj")
    assert got.name == "cornell_box"
    assert [s.name for s in got.surfaces] == [s.name for s in want.surfaces]
    for g, w in zip(got.surfaces, want.surfaces):
        assert g.material == w.material
        assert g.n_faces == w.n_faces
        assert g.area == pytest.approx(w.area, rel=1e-9)
        # same polygons in the same corner order: the same fronts
        np.testing.assert_allclose(g.area_vectors, w.area_vectors, rtol=1e-12, atol=1e-9)
    assert_same_materials(got.materials, want.materials)
    assert got.camera is None


def test_cornell_mtl_keeps_full_precision():
    text = (DATA / "cornell_box.mtl").read_text()
    assert "Kd 0.725 0.71 0.68" in text
    assert "Ke 17 12 4" in text


def test_load_scene_dispatches_obj():
    scene = load_scene(DATA / "cornell_box.obj")
    assert len(scene.surfaces) == 8
    assert scene.materials["light"].is_emitter


# --- features ---------------------------------------------------------------

def test_fixture_in_subdirectory(monkeypatch, tmp_path):
    # mtllib names are relative to the OBJ file, not to the working directory
    monkeypatch.chdir(tmp_path)
    scene = load_obj(DATA / "nested" / "room.obj")
    pent, tri = scene.surfaces
    assert (pent.name, pent.material, pent.n_faces) == ("pentagon", "wall", 1)
    assert len(pent.face(0)) == 5                     # n-gons stay n-gons
    assert pent.area == pytest.approx(3.0, rel=1e-12)
    np.testing.assert_allclose(pent.area_vectors, [[0, 0, 3]])
    assert (tri.name, tri.material) == ("triangle", "lamp")
    np.testing.assert_allclose(tri.vertices, [[0, 0, 1], [1, 0, 1], [0, 1, 1]])
    wall, lamp = scene.materials["wall"], scene.materials["lamp"]
    assert wall.diffuse[0] == 0.123456789012345       # not rounded to 8 bits
    np.testing.assert_array_equal(wall.specular, [0.125] * 3)
    assert (wall.shininess, wall.illum) == (32.0, 2)
    np.testing.assert_array_equal(lamp.diffuse, [0.25] * 3)   # one value: grey
    np.testing.assert_array_equal(lamp.emission, [3.5, 2.25, 1e-3])


@pytest.mark.parametrize("corner", ["{}", "{}/1", "{}//1", "{}/1/1"])
def test_corner_syntaxes_and_negative_indices_agree(corner):
    head = SQUARE + "vt 0 0\nvn 0 0 1\n"
    positive = parse_obj(head + "f " + " ".join(corner.format(i) for i in (1, 2, 3, 4)))
    negative = parse_obj(head + "f " + " ".join(corner.format(i) for i in (-4, -3, -2, -1)))
    for scene in (positive, negative):
        (s,) = scene.surfaces
        np.testing.assert_array_equal(s.face(0), [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])


def test_negative_indices_are_relative_to_vertices_so_far():
    text = SQUARE + "f -4 -3 -2\nv 5 5 5\nv 6 5 5\nv 5 6 5\nf -3 -2 -1\n"
    (s,) = parse_quietly(text).surfaces
    np.testing.assert_array_equal(s.face(0), [[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    np.testing.assert_array_equal(s.face(1), [[5, 5, 5], [6, 5, 5], [5, 6, 5]])


def test_counter_clockwise_is_front():
    scene = parse_quietly(SQUARE + "o front\nf 1 2 3 4\no back\nf 4 3 2 1\n")
    np.testing.assert_allclose(scene.surface("front").area_vectors, [[0, 0, 1]])
    np.testing.assert_allclose(scene.surface("back").area_vectors, [[0, 0, -1]])


def test_names_and_groups():
    text = (SQUARE + "f 1 2 3\n"                        # before any o/g: the file stem
            "o box\nusemtl a\nf 1 2 3\n"
            "g lid\nusemtl a\nf 1 3 4\n"
            "o box\nusemtl a\nf 2 3 4\n"               # a name that comes back joins it
            "g multi\nusemtl a\nf 1 2 3\nusemtl b\nf 1 3 4\n")
    scene = parse_quietly(text, name="room")
    names = [s.name for s in scene.surfaces]
    assert names == ["room", "box", "lid", "multi.a", "multi.b"]
    assert scene.surface("box").n_faces == 2
    assert scene.surface("multi.b").material == "b"
    assert scene.name == "room"


def test_split_names_do_not_clash_with_existing_names():
    text = SQUARE + "o a.m\nusemtl m\nf 1 2 3\no a\nusemtl m\nf 1 2 3\nusemtl n\nf 1 3 4\n"
    names = [s.name for s in parse_quietly(text).surfaces]
    assert len(set(names)) == len(names) == 3
    assert names[0] == "a.m"


def test_each_surface_keeps_only_its_vertices():
    text = SQUARE + "v 9 9 9\no a\nf 1 2 3\no b\nf 1 3 4\n"
    scene = parse_quietly(text)
    assert [len(s.vertices) for s in scene.surfaces] == [3, 3]


def test_vertex_extras_line_continuation_and_comments():
    text = ("v 0 0 0 1.0  # a weight\nv 1 0 0 0.5 0.5 0.5\nv 1 1 0\n"
            "s 1\nvp 0.5\nf 1 \\\n 2 3  # continued\n")
    (s,) = parse_obj(text).surfaces
    assert s.area == pytest.approx(0.5)


def test_unknown_statements_warn_once():
    with pytest.warns(UserWarning, match="unknown statements 'zz' .line 5."):
        parse_obj(SQUARE + "zz top\nf 1 2 3\nzz again\nusemtl m\n", name="t")


def test_crlf_and_bom():
    text = "\ufeff" + SQUARE.replace("\n", "\r\n") + "f 1 2 3\r\n"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = parse_obj(text)
    assert scene.surfaces[0].area == pytest.approx(0.5)


# --- default materials --------------------------------------------------------

def test_faces_without_usemtl_get_grey_default():
    with pytest.warns(UserWarning, match="without 'usemtl'"):
        scene = parse_obj(SQUARE + "f 1 2 3\n")
    (s,) = scene.surfaces
    np.testing.assert_array_equal(scene.materials[s.material].diffuse, [0.5] * 3)


def test_undefined_material_is_grey_with_warning():
    with pytest.warns(UserWarning, match="material 'ghost' is not defined"):
        scene = parse_obj(SQUARE + "usemtl ghost\nf 1 2 3\n")
    np.testing.assert_array_equal(scene.materials["ghost"].diffuse, [0.5] * 3)


def test_missing_mtllib_warns_and_uses_defaults(tmp_path):
    path = write(tmp_path, "a.obj", "mtllib nowhere.mtl\n" + SQUARE + "usemtl m\nf 1 2 3\n")
    with pytest.warns(UserWarning, match="'nowhere.mtl' not found"):
        scene = load_obj(path)
    np.testing.assert_array_equal(scene.materials["m"].diffuse, [0.5] * 3)


def test_default_material_name_avoids_defined_names(tmp_path):
    write(tmp_path, "a.mtl", "newmtl default\nKd 0.2 0.2 0.2\n")
    path = write(tmp_path, "a.obj",
                 "mtllib a.mtl\n" + SQUARE + "o x\nf 1 2 3\no y\nusemtl default\nf 1 3 4\n")
    with pytest.warns(UserWarning, match="without 'usemtl'"):
        scene = load_obj(path)
    x, y = scene.surfaces
    assert y.material == "default" and x.material != "default"
    np.testing.assert_array_equal(scene.materials["default"].diffuse, [0.2] * 3)
    np.testing.assert_array_equal(scene.materials[x.material].diffuse, [0.5] * 3)


def test_mtllib_in_text_mode_is_skipped():
    with pytest.warns(UserWarning, match="no folder to resolve"):
        parse_obj("mtllib x.mtl\n" + SQUARE + "usemtl m\nf 1 2 3\n")


def test_zero_area_faces_are_dropped_with_warning(tmp_path):
    path = write(tmp_path, "z.obj", SQUARE + "v 2 0 0\nusemtl m\nf 1 2 3\nf 1 2 5\n")
    with pytest.warns(UserWarning, match="dropped 1 zero-area face"):
        scene = load_obj(path)
    assert scene.surfaces[0].n_faces == 1


# --- errors -------------------------------------------------------------------

OBJ_ERRORS = [
    ("v 1 x 3\n", 1, "cannot parse vertex coordinate 'x'"),
    ("v 1 2\n", 1, "three coordinates"),
    ("v 1,5 2 3\n", 1, "cannot parse"),
    ("v nan 0 0\n", 1, "NaN or infinite"),
    ("v 0 inf 0\n", 1, "NaN or infinite"),
    ("v 0 0 1e999\n", 1, "infinity"),
    (SQUARE + "f 1 2 9\n", 5, "vertex index 9 is out of range"),
    (SQUARE + "f 1 2 99999999999999999999999\n", 5, "out of range"),
    (SQUARE + "f 0 1 2\n", 5, "index 0 is invalid"),
    (SQUARE + "f -5 1 2\n", 5, "vertex index -5 is out of range"),
    (SQUARE + "f 1 2\n", 5, "at least three vertices"),
    (SQUARE + "f 1 2 a\n", 5, "cannot parse vertex index 'a'"),
    (SQUARE + "f 1 2 3/x\n", 5, "cannot parse texture index 'x'"),
    (SQUARE + "f 1 2 3/1/2/4\n", 5, "cannot parse face vertex"),
    (SQUARE + "f 1 2 /3\n", 5, "cannot parse face vertex"),
    (SQUARE + "f 1 2 \u0663\n", 5, "cannot parse"),        # Arabic-Indic digit
    ("v 0 0 0\n\x00\x01\x02", 2, "binary"),
]


@pytest.mark.parametrize("text, line, message", OBJ_ERRORS)
def test_bad_obj_raises_one_line(tmp_path, text, line, message):
    path = write(tmp_path, "bad.obj", text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneError) as info:
            load_obj(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}:{line}: ")
    assert message in msg


@pytest.mark.parametrize("text", ["", "# nothing\n", SQUARE, "o a\nusemtl m\n"])
def test_file_without_faces_is_an_empty_scene(tmp_path, text):
    path = write(tmp_path, "empty.obj", text)
    with pytest.raises(SceneError, match=f"^{path}: empty scene"):
        load_obj(path)


def test_only_degenerate_faces_is_an_empty_scene(tmp_path):
    path = write(tmp_path, "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nusemtl m\nf 1 2 3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneError, match=f"^{path}: .*empty"):
            load_obj(path)


def test_forward_references_are_allowed_but_checked():
    (s,) = parse_quietly("f 1 2 3\n" + SQUARE).surfaces
    assert s.area == pytest.approx(0.5)
    with pytest.raises(SceneError, match=r"^s:1: vertex index 5 is out of range \(the file has 4"):
        parse_quietly("f 1 2 5\n" + SQUARE, name="s")


@pytest.mark.parametrize("content", [
    b"v 0 0 0\nv 1 0 0\nv \xff\xfe 1 0\nf 1 2 3\n",
    bytes(range(256)) * 4,
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
])
def test_binary_or_non_utf8_files(tmp_path, content):
    path = write(tmp_path, "junk.obj", content)
    with pytest.raises(SceneError, match=r"^.*junk\.obj:\d+: .*(UTF-8|binary)") as info:
        load_obj(path)
    assert "\n" not in str(info.value)


MTL_ERRORS = [
    ("newmtl neg\nKd -0.1 0.5 0.5\n", "material 'neg'", "[0, 1)"),
    ("newmtl hot\nKd 0.5\nKe -1 0 0\n", "material 'hot'", "negative"),
    ("newmtl shiny\nKd 0.6\nKs 1.5\n", "material 'shiny'", "must lie in [0, 1]"),
    ("newmtl two\nKd 0.5 0.5\n", ":2:", "one or three numbers"),
    ("newmtl bad\nKd 0.5 x 0.5\n", ":2:", "cannot parse"),
    ("newmtl bad\nKd spectral file.rfl\n", ":2:", "not supported"),
    ("newmtl bad\nNs -1\n", "material 'bad'", "shininess"),
    ("newmtl bad\nNs 1 2\n", ":2:", "one number"),
    ("newmtl bad\nillum 2.5\n", ":2:", "integer"),
    ("newmtl\n", ":1:", "without a material name"),
]


@pytest.mark.parametrize("mtl, where, message", MTL_ERRORS)
def test_bad_mtl_raises_naming_file_and_material(tmp_path, mtl, where, message):
    write(tmp_path, "m.mtl", mtl)
    path = write(tmp_path, "a.obj", "mtllib m.mtl\n" + SQUARE + "usemtl x\nf 1 2 3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneError) as info:
            load_obj(path)
    msg = str(info.value)
    assert msg.startswith(str(tmp_path / "m.mtl") + ":")
    assert where in msg and message in msg
    assert "\n" not in msg


def test_mtl_reflectance_of_one_is_capped_with_one_warning_naming_the_file(tmp_path):
    from radiosity.scene import MAX_REFLECTANCE

    write(tmp_path, "m.mtl", "newmtl white\nKd 1 1 1\n")
    path = write(tmp_path, "a.obj", "mtllib m.mtl\n" + SQUARE + "usemtl white\nf 1 2 3\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = load_obj(path)
    assert np.all(scene.materials["white"].diffuse == MAX_REFLECTANCE)
    capped = [str(w.message) for w in caught if "capped" in str(w.message)]
    assert len(capped) == 1 and capped[0].startswith(str(tmp_path / "m.mtl") + ":1:")


def test_non_utf8_mtl(tmp_path):
    write(tmp_path, "m.mtl", b"newmtl \xe9t\xe9\nKd 0.5\n")
    path = write(tmp_path, "a.obj", "mtllib m.mtl\n" + SQUARE + "usemtl x\nf 1 2 3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneError, match=r"m\.mtl:1: not UTF-8"):
            load_obj(path)


def test_parse_mtl_keeps_first_of_duplicate_definitions():
    with pytest.warns(UserWarning, match="defined again"):
        mats = parse_mtl("newmtl a\nKd 0.1\nnewmtl a\nKd 0.2\n")
    np.testing.assert_array_equal(mats["a"].diffuse, [0.1] * 3)


def test_unreadable_file(tmp_path):
    with pytest.raises(SceneError, match="cannot read"):
        load_obj(tmp_path)          # a folder, not a file


# --- fuzzing ------------------------------------------------------------------

def _parses_or_explains(text: str) -> None:
    try:
        scene = parse_quietly(text, name="fuzz")
    except RadiosityError as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert isinstance(scene, Scene) and scene.surfaces


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.text())
def test_fuzz_any_text(text):
    _parses_or_explains(text)


_good_number = st.one_of(st.integers(-5, 5).map(str),
                         st.floats(-10, 10, allow_nan=False).map(repr))
_numbers = st.one_of(
    _good_number,
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["-1e3", "1e999", ".5", "5.", "+2", "nan", "x", "", "1_0"]),
)
_good_index = st.one_of(st.integers(1, 4), st.integers(-3, -1)).map(str)
_index_tokens = st.one_of(
    _good_index,
    st.integers(-6, 8).map(str),
    st.tuples(st.integers(-6, 8), st.integers(-3, 3)).map(lambda t: f"{t[0]}/{t[1]}"),
    st.tuples(st.integers(-6, 8), st.integers(-3, 3)).map(lambda t: f"{t[0]}//{t[1]}"),
    st.sampled_from(["1/2/3", "/", "//", "1///", "a", "2/b"]),
)
_good_vertex = st.lists(_good_number, min_size=3, max_size=3).map(lambda xs: " ".join(["v", *xs]))
_good_statement = st.one_of(
    _good_vertex,
    st.lists(_good_index, min_size=3, max_size=5).map(lambda xs: " ".join(["f", *xs])),
    st.sampled_from(["o a", "o b", "g a", "g", "usemtl m", "usemtl n", "usemtl",
                     "vt 0 0", "vn 0 0 1", "s off", "# comment", "", "mtllib x.mtl",
                     "v 0 0 0", "v 1 0 0", "v 0 1 0", "f 1 2 3", "f -1 -2 -3", "zz"]),
)
_bad_statement = st.one_of(
    st.lists(_numbers, min_size=0, max_size=5).map(lambda xs: " ".join(["v", *xs])),
    st.lists(_index_tokens, min_size=0, max_size=6).map(lambda xs: " ".join(["f", *xs])),
    st.sampled_from(["\\", "f", "v", "o", "usemtl \\", "#\\"]),
    st.text(max_size=10),
)


@FUZZ
@given(st.lists(_good_vertex, min_size=3, max_size=6), st.lists(_good_statement, max_size=25),
       st.lists(st.tuples(st.integers(0, 30), _bad_statement), max_size=2),
       st.sampled_from(["\n", "\r\n", "\r"]))
def test_fuzz_obj_like_text(vertices, statements, noise, newline):
    # mostly well-formed statements, so that examples also get through the
    # whole parser and Scene's checks, with a little noise mixed in
    lines = vertices + statements
    for position, bad in noise:
        lines.insert(position, bad)
    _parses_or_explains(newline.join(lines))


# --- the load_scene dispatcher ---------------------------------------------------

def test_load_scene_unknown_extension(tmp_path):
    path = write(tmp_path, "scene.ply", "ply\n")
    with pytest.raises(RadiosityError, match="unsupported file type '.ply'"):
        load_scene(path)


def test_load_scene_missing_file(tmp_path):
    with pytest.raises(RadiosityError, match="no such file"):
        load_scene(tmp_path / "absent.obj")


def test_load_scene_unknown_builtin():
    with pytest.raises(RadiosityError, match="unknown scene 'cornell-boxx'.*cornell-box"):
        load_scene("cornell-boxx")


def test_load_scene_builtin():
    assert load_scene("cornell-box").name == "cornell-box"


# --- repeated vertices --------------------------------------------------------

@pytest.mark.parametrize("face, corners", [
    ("f 5 6 2 2 1", [4, 5, 1, 0]),      # a repeated corner inside the polygon
    ("f 1 2 3 3", [0, 1, 2]),           # ... at the end
    ("f 1 2 3 1", [0, 1, 2]),           # the closing pair repeats the first
    ("f 1 1 2 3 3 3", [0, 1, 2]),
])
def test_repeated_consecutive_vertices_are_dropped(face, corners):
    text = SQUARE + "v 0 0 1\nv 1 0 1\n" + face + "\n"
    scene = parse_quietly(text)
    (s,) = scene.surfaces
    assert s.n_faces == 1
    assert np.all(np.diff(s.face_offsets) == len(corners))
    # no zero-length edge is left
    p = s.face(0)
    assert np.all(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1) > 0)


def test_polygon_left_with_two_vertices_is_dropped_with_the_zero_area_count():
    text = SQUARE + "f 1 2 3\nf 1 1 2\nf 3 3 3\n"
    with pytest.warns(UserWarning, match="dropped 2 zero-area faces"):
        scene = parse_obj(text)
    assert scene.surfaces[0].n_faces == 1


def test_repeated_vertex_polygon_solves(tmp_path):
    from radiosity.pipeline.runner import Settings, solve_scene
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
            "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
            "mtllib m.mtl\nusemtl wall\n"
            "f 1 2 3 3 4\nf 5 8 7 6 6\nf 1 5 6 2 2\nf 2 6 7 3\nf 3 7 7 8 4\n"
            "usemtl light\nf 1 4 8 5 1\n")
    write(tmp_path, "m.mtl", "newmtl wall\nKd 0.5 0.5 0.5\nnewmtl light\nKe 1 1 1\nKd 0 0 0\n")
    path = write(tmp_path, "box.obj", text)
    scene = load_obj(path)
    assert sum(s.n_faces for s in scene.surfaces) == 6       # each face kept, its repeats dropped
    result = solve_scene(scene, Settings(patches=50, resolution=16))
    b = result.patch_radiosity
    assert np.all(np.isfinite(b)) and np.all(b >= 0)
    light = np.asarray(result.mesh.surface_materials)[result.mesh.patch_surface] == "light"
    # a black emitter of radiance 1 leaves exactly its emission: B = pi L
    assert light.any() and np.allclose(b[light], np.pi, rtol=1e-9)


# --- what an OBJ may read ------------------------------------------------------

MTL = "newmtl m\nKd 0.25 0.25 0.25\n"
FACE = SQUARE + "usemtl m\nf 1 2 3\n"


def _outside_cases(tmp_path):
    scene_dir = tmp_path / "a" / "b"
    scene_dir.mkdir(parents=True)
    outside = write(tmp_path, "secret.mtl", MTL)
    (scene_dir / "link.mtl").symlink_to(outside)
    (scene_dir / "sub").mkdir()
    (scene_dir / "dirlink").symlink_to(tmp_path, target_is_directory=True)
    return scene_dir, {
        "dotdot": "../../secret.mtl",
        "absolute": str(outside),
        "symlink": "link.mtl",
        "through_sub": "sub/../../../secret.mtl",
        "dir_symlink": "dirlink/secret.mtl",
        "percent": "%2e%2e/%2e%2e/secret.mtl",
    }


@pytest.mark.parametrize("case", ["dotdot", "absolute", "symlink", "through_sub",
                                  "dir_symlink", "percent"])
def test_mtllib_outside_the_folder_is_refused(tmp_path, case):
    scene_dir, refs = _outside_cases(tmp_path)
    ref = refs[case]
    path = write(scene_dir, "s.obj", f"mtllib {ref}\n" + FACE)
    with pytest.raises(SceneError) as info:
        load_obj(path)
    message = str(info.value)
    assert "\n" not in message
    assert ref in message and "s.obj:1" in message and "outside" in message


@pytest.mark.parametrize("case", ["dotdot", "absolute", "symlink"])
def test_mtllib_outside_the_folder_is_read_when_allowed(tmp_path, case):
    scene_dir, refs = _outside_cases(tmp_path)
    path = write(scene_dir, "s.obj", f"mtllib {refs[case]}\n" + FACE)
    scene = load_obj(path, allow_outside_files=True)
    assert np.allclose(scene.materials["m"].diffuse, 0.25)


def test_mtllib_inside_the_folder_and_subfolders_is_read(tmp_path):
    write(tmp_path, "mats/m.mtl", MTL)
    path = write(tmp_path, "s.obj", "mtllib mats/../mats/m.mtl\n" + FACE)
    assert np.allclose(load_obj(path).materials["m"].diffuse, 0.25)


def test_mtllib_that_is_a_fifo_or_folder_is_refused_without_hanging(tmp_path):
    import os
    os.mkfifo(tmp_path / "pipe.mtl")
    (tmp_path / "dir.mtl").mkdir()
    for ref in ("pipe.mtl", "dir.mtl"):
        path = write(tmp_path, "s.obj", f"mtllib {ref}\n" + FACE)
        with pytest.raises(SceneError, match=f"'{ref}'.*not a regular file"):
            load_obj(path)


def test_obj_that_is_a_fifo_is_refused_without_hanging(tmp_path):
    import os
    os.mkfifo(tmp_path / "pipe.obj")
    with pytest.raises(SceneError, match="not a regular file"):
        load_obj(tmp_path / "pipe.obj")


def test_a_quad_in_strip_order_is_read_as_the_quad_it_means():
    from radiosity.io.obj import parse_obj
    strip = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 4\n"
    with pytest.warns(UserWarning, match="strip order"):
        sc = parse_obj(strip, name="t")
    assert sc.surfaces[0].area == pytest.approx(1.0)
    # a simple quad, convex or a dart, is kept as it is
    for text in ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n",
                 "v 0 0 0\nv 2 0 0\nv 0.5 0.5 0\nv 0 2 0\nf 1 2 3 4\n"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            s = parse_obj(text, name="t").surfaces[0]
        assert not any("strip order" in str(w.message) for w in caught)
        assert np.array_equal(s.vertices[s.face_vertices], parse_obj(text, name="t").surfaces[0].vertices[[0, 1, 2, 3]])
