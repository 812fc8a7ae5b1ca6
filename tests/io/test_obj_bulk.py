"""The OBJ reader's bulk path (numpy reads the numbers) against its general
statement-by-statement path: the same scene from every file either can read, and
the general path's one-line messages for files the bulk path declines."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from radiosity.errors import SceneError
from radiosity.io import obj


def general(text, name="t"):
    ctx = obj._Context(name)
    v, groups, materials, _, texcoords, normals = obj._parse_statements(text, None, name, ctx,
                                                                        False)
    groups = {g: {m: tuple(np.asarray(x, np.int64) for x in parts) for m, parts in d.items()}
              for g, d in groups.items()}
    return obj._scene(np.asarray(v, dtype=np.float64).reshape(-1, 3), groups, materials, name, ctx,
                      texcoords, normals)


def same_scene(a, b):
    assert [s.name for s in a.surfaces] == [s.name for s in b.surfaces]
    for x, y in zip(a.surfaces, b.surfaces):
        assert x.material == y.material
        assert np.array_equal(x.vertices, y.vertices)
        assert np.array_equal(x.face_vertices, y.face_vertices)
        assert np.array_equal(x.face_offsets, y.face_offsets)
        assert (x.uv is None) == (y.uv is None)
        if x.uv is not None:
            assert np.array_equal(x.uv, y.uv)
        assert (x.normals is None) == (y.normals is None)
        if x.normals is not None:
            assert np.array_equal(x.normals, y.normals)


@st.composite
def obj_texts(draw):
    n = draw(st.integers(4, 12))
    coords = draw(st.lists(st.tuples(*[st.floats(-100, 100, allow_nan=False, width=32)] * 3),
                           min_size=n, max_size=n))
    colours = draw(st.booleans())
    # what separates tokens: a space, runs of them, or tabs (McGuire's files mix them)
    sep = draw(st.sampled_from([" ", "  ", "\t", " \t"]))
    lines = []
    for c in coords:
        extra = sep + sep.join(["0.5", "0.25", "1"]) if colours else ""
        lines.append("v" + sep + sep.join(repr(float(x)) for x in c) + extra)
    # texture coordinates: as many as vertices, one, two or three values each
    width = draw(st.integers(1, 3))
    uvs = draw(st.lists(st.tuples(*[st.floats(-4, 4, allow_nan=False, width=32)] * width),
                        min_size=n, max_size=n))
    for t in uvs:
        lines.append("vt " + " ".join(repr(float(x)) for x in t))
    # normals: as many as vertices, some of them zero (a surface that names one gets none)
    zero = draw(st.booleans())
    for k in range(n):
        lines.append("vn" + sep + sep.join(["0", "0", "0"] if zero and k == 0
                                           else [repr(0.1 * k), "1", "0.5"]))
    form = draw(st.sampled_from(["{v}", "{v}/{t}", "{v}//{n}", "{v}/{t}/{n}"]))
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["face", "face", "face", "g", "o", "usemtl", "vt", "s"]))
        if kind == "face":
            k = draw(st.integers(3, 5))
            # repeats on purpose: the readers must drop them alike
            idx = draw(st.lists(st.integers(1, n), min_size=k, max_size=k))
            tc = draw(st.lists(st.integers(1, n), min_size=k, max_size=k))
            lines.append("f" + sep + sep.join(form.format(v=i, t=j, n=j) for i, j in zip(idx, tc)))
        elif kind in ("g", "o"):
            lines.append(f"{kind} part{draw(st.integers(0, 2))}")
        elif kind == "usemtl":
            lines.append(f"usemtl m{draw(st.integers(0, 2))}")
        elif kind == "vt":
            lines.append("vt " + " ".join(["0.5"] * width))
        else:
            lines.append("s off")
    lines.append("f " + " ".join(form.format(v=i, t=4 - i, n=4 - i) for i in (1, 2, 3)))
    return "\n".join(lines) + "\n"


@pytest.mark.filterwarnings("ignore::UserWarning")   # undefined materials become grey
@settings(max_examples=60, deadline=None)
@given(obj_texts())
def test_bulk_and_general_readers_give_the_same_scene(text):
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is not None  # plain
    try:
        expected = general(text)
    except SceneError:
        with pytest.raises(SceneError):
            obj.parse_obj(text, name="t")
        return
    same_scene(obj.parse_obj(text, name="t"), expected)


@pytest.mark.parametrize("text, words", [
    ("v 0 0 0\nv 1 0 0\nv 0 1\nf 1 2 3\n", "t:3: vertex needs three coordinates"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "t:4: vertex index 4 is out of range"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "t:4: vertex index 0 is invalid"),
    ("v 0 0 0\nv 1 0 0\nv 0 1e999 0\nf 1 2 3\n", "t:3: vertex coordinate '1e999' overflows"),
    ("v 0 0 0\nv 1 0 0\nv 0 1.2.3 0\nf 1 2 3\n", "t:3: cannot parse vertex coordinate"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/1/1\n", "t:4: cannot parse face vertex"),
])
def test_files_the_bulk_path_declines_get_the_line_numbered_message(text, words):
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is None
    with pytest.raises(SceneError, match=words.replace(".", r"\.")):
        obj.parse_obj(text, name="t")


def test_negative_indices_are_read_by_the_general_path_alike():
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is None
    scene = obj.parse_obj(text, name="t")
    assert scene.surfaces[0].n_faces == 1


def test_texture_coordinates_are_read_per_corner_by_both_paths_alike():
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
            "vt 0 0\nvt 0.5 0\nvt 0.5 0.25\nvt 0 0.25\n"
            "f 1/1 2/2 3/3 4/4\nf 1/4 3/2 4/1\n")
    bulk = obj.parse_obj(text, name="t")
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is not None
    same_scene(bulk, general(text))
    uv = bulk.surfaces[0].uv
    # corner k of the file's faces carries the vt its corner names
    assert np.allclose(uv, [[0, 0], [0.5, 0], [0.5, 0.25], [0, 0.25],
                            [0, 0.25], [0.5, 0], [0, 0]])


def test_a_surface_with_texture_coordinates_on_only_some_corners_gets_none_by_both_paths():
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 1 3 2\n"
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is None
    with pytest.warns(UserWarning, match="no texture coordinates"):
        scene = obj.parse_obj(text, name="t")
    assert scene.surfaces[0].uv is None


def test_a_texture_index_out_of_range_is_a_line_numbered_error():
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nf 1/1 2/2 3/1\n"
    assert obj._parse_bulk(text, None, "t", obj._Context("t"), False) is None
    with pytest.raises(SceneError, match="t:5: texture coordinate index 2 is out of range"):
        obj.parse_obj(text, name="t")


def test_obj_normals_are_read_per_corner_by_either_reader():
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nvn 0 1 1\nvn 1 0 1\n"
            "f 1//1 2//2 3//3\n")
    for scene in (obj.parse_obj(text, name="t"), general(text)):
        n = scene.surfaces[0].normals
        assert n.shape == (3, 3)
        assert np.allclose(n, [[0, 0, 1], [0, 2 ** -0.5, 2 ** -0.5], [2 ** -0.5, 0, 2 ** -0.5]])
    # a negative normal index is relative to the normals read so far (general reader)
    neg = text.replace("f 1//1 2//2 3//3", "f 1//-3 2//-2 3//-1")
    assert np.array_equal(obj.parse_obj(neg, name="t").surfaces[0].normals,
                          obj.parse_obj(text, name="t").surfaces[0].normals)
