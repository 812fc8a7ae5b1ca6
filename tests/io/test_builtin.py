"""The built-in scenes: two-rooms (sealed, one lit) and office:N (scalable, deterministic)."""

import warnings

import numpy as np
import pytest

from radiosity.errors import RadiosityError, SceneError
from radiosity.io import BUILTIN_SCENES, load_scene
from radiosity.io.builtin import BUILTIN_HELP
from radiosity.rays import RayScene


def _quads(scene, names=None):
    """All faces as an (F, 4, 3) array and the surface name of each (every face is a quad)."""
    quads, owner = [], []
    for s in scene.surfaces:
        if names is not None and s.name not in names:
            continue
        assert np.all(np.diff(s.face_offsets) == 4), s.name
        quads.append(s.vertices[s.face_vertices.reshape(-1, 4)])
        owner += [s.name] * s.n_faces
    return np.concatenate(quads), np.array(owner)


def _ray_scene(scene):
    q, owner = _quads(scene)
    return RayScene(q.reshape(-1, 3), np.arange(4 * len(q)).reshape(-1, 4)), owner


def _sphere(n):
    """n unit directions, a Fibonacci spiral (deterministic, nearly even)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    # tilted off the axes, so no ray runs exactly along an edge or a face
    d = np.stack([r * np.cos(phi), z, r * np.sin(phi)], axis=1)
    c, s = np.cos(0.1), np.sin(0.1)
    return d @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T


def _cast(scene, origins, n_dirs=400):
    rs, owner = _ray_scene(scene)
    d = _sphere(n_dirs)
    o = np.repeat(np.asarray(origins, dtype=float), len(d), axis=0)
    d = np.tile(d, (len(origins), 1))
    cell, t, front = rs.intersect(o, d)
    return o, d, cell, t, front, owner


def test_builtin_names_and_help():
    assert set(BUILTIN_SCENES) == {"cornell-box", "two-rooms", "office"}
    for name in ("cornell-box", "two-rooms", "office"):
        assert name in BUILTIN_HELP


@pytest.mark.parametrize("spec", ["two-rooms", "office", "office:1", "office:3", "office:12"])
def test_scenes_load_with_positive_areas_and_no_dropped_faces(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # a dropped zero-area face warns
        scene = load_scene(spec)
    assert scene.camera is not None and scene.emitters
    for s in scene.surfaces:
        assert np.all(s.face_areas > 1e-4), s.name
    lo, hi = scene.bounds
    cam = np.array(scene.camera.position)
    assert np.all(cam > lo) and np.all(cam < hi)


def _overlaps(q):
    """Pairs of axis-aligned quads in one plane whose interiors overlap (should be none)."""
    bad = 0
    lo, hi = q.min(axis=1), q.max(axis=1)
    flat = (hi - lo) < 1e-9
    for axis in range(3):
        sel = np.flatnonzero(flat[:, axis] & (flat.sum(axis=1) == 1))
        others = [a for a in range(3) if a != axis]
        planes = np.round(lo[sel, axis], 6)
        for c in np.unique(planes):
            idx = sel[planes == c]
            a0, a1 = lo[idx][:, others], hi[idx][:, others]
            ov = np.minimum(a1[:, None], a1[None]) - np.maximum(a0[:, None], a0[None])
            area = np.clip(ov[..., 0], 0, None) * np.clip(ov[..., 1], 0, None)
            np.fill_diagonal(area, 0)
            bad += int((area > 1e-9).sum()) // 2
    return bad


@pytest.mark.parametrize("spec", ["two-rooms", "office:1", "office:5"])
def test_no_coplanar_faces_overlap(spec):
    q, _ = _quads(load_scene(spec))
    assert _overlaps(q) == 0


def test_two_rooms_dark_room_is_sealed_and_unlit():
    scene = load_scene("two-rooms")
    assert [s.name for s in scene.emitters] == ["light"]
    assert np.all(scene.surface("light").vertices[:, 0] < 4.0)
    # a grid of points in the dark room's air (x in [4.1, 8.1]), rays in every direction
    g = np.meshgrid(np.linspace(4.3, 7.9, 3), np.linspace(0.2, 2.3, 3), np.linspace(0.2, 2.8, 3))
    origins = np.stack([a.ravel() for a in g], axis=1)
    o, d, cell, t, front, owner = _cast(scene, origins)
    assert np.all(cell >= 0), "a ray left the dark room"
    assert np.all(front), "a ray met the back of a face"
    assert set(owner[cell]) == {"dark_room", "dark_floor"}
    hit = o + t[:, None] * d
    assert hit[:, 0].min() > 4.1 - 1e-4


def test_two_rooms_lit_room_sees_only_fronts():
    scene = load_scene("two-rooms")
    origins = [(2.0, 1.2, 1.5),            # the room's middle
               (1.5, 0.3, 2.6),            # under the table
               (1.5, 1.4, 2.6),            # above it
               (3.7, 0.2, 2.1),            # beside the box, near the floor
               (0.1, 0.1, 0.1), (3.9, 2.4, 2.9)]   # in corners
    o, d, cell, t, front, owner = _cast(scene, origins)
    assert np.all(cell >= 0) and np.all(front)
    assert not set(owner[cell]) & {"dark_room", "dark_floor", "wall_gap"}


def _office_air_points(scene_rooms, cols):
    """Points in each room's air: above the desks, between two desks, between desk and chair, a corner."""
    pts = []
    for k in range(scene_rooms):
        x0, z0 = (k % cols) * 6.1, (k // cols) * 5.1           # pitch: room + partition
        pts += [(x0 + 3.0, 1.5, z0 + 2.5), (x0 + 3.0, 0.3, z0 + 1.95), (x0 + 2.3, 0.3, z0 + 1.55),
                (x0 + 5.9, 2.9, z0 + 4.9)]
    return pts


@pytest.mark.parametrize("rooms", [1, 3, 4])
def test_office_rooms_are_closed_and_face_their_air(rooms):
    scene = load_scene(f"office:{rooms}")
    cols = int(np.ceil(np.sqrt(rooms)))
    o, d, cell, t, front, owner = _cast(scene, _office_air_points(rooms, cols), n_dirs=300)
    assert np.all(cell >= 0), "a ray left the building"
    assert np.all(front), "a ray met the back of a face"


def test_office_doorway_is_open():
    scene = load_scene("office:4")
    rs, owner = _ray_scene(scene)
    # from room (0, 0) east through the doorway (z in [0.6, 1.5], below 2.1 m) to room (1, 0)'s far wall
    cell, t, front = rs.intersect([[5.0, 1.0, 1.05]], [[1.0, 0.0, 0.0]])
    assert front[0] and owner[cell[0]] == "walls"
    np.testing.assert_allclose(5.0 + t[0], 12.1, atol=1e-4)
    # and north into room (0, 1)
    cell, t, front = rs.intersect([[1.05, 1.0, 4.0]], [[0.0, 0.0, 1.0]])
    assert front[0] and owner[cell[0]] == "walls"
    np.testing.assert_allclose(4.0 + t[0], 10.1, atol=1e-4)


def test_office_counts_grow_linearly_and_load_is_deterministic():
    counts = {n: sum(s.n_faces for s in load_scene(f"office:{n}").surfaces) for n in (1, 2, 10, 100)}
    assert 100 <= counts[1] and counts[2] < 1000
    assert 9 < counts[100] / counts[10] < 11
    assert 8 < counts[10] / counts[1] < 12
    a, b = load_scene("office:7"), load_scene("office:7")
    assert [s.name for s in a.surfaces] == [s.name for s in b.surfaces]
    for sa, sb in zip(a.surfaces, b.surfaces):
        np.testing.assert_array_equal(sa.vertices, sb.vertices)
        np.testing.assert_array_equal(sa.face_vertices, sb.face_vertices)
    assert load_scene("office").name == "office"
    assert sum(s.n_faces for s in load_scene("office").surfaces) == \
        sum(s.n_faces for s in load_scene("office:4").surfaces)


@pytest.mark.parametrize("spec", ["office:0", "office:10001", "office:abc", "office:", "office:-3",
                                  "office:2.5", "office: ", "office:1e3"])
def test_bad_office_size_is_one_line(spec):
    with pytest.raises(SceneError) as e:
        load_scene(spec)
    msg = str(e.value)
    assert "\n" not in msg and "1 to 10000" in msg and spec in msg


def test_office_function_checks_its_argument():
    from radiosity.io.builtin import office
    assert office(1).name == "office:1"
    for bad in (0, 10001, True, 2.0, "3"):
        with pytest.raises(SceneError, match="1 to 10000"):
            office(bad)


def test_other_builtins_take_no_size_and_unknown_names_fail():
    with pytest.raises(SceneError, match="takes no size"):
        load_scene("cornell-box:3")
    with pytest.raises(RadiosityError, match="office:N"):
        load_scene("officer")


def test_a_file_named_like_a_size_is_read_as_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "office:5.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert load_scene("office:5.obj").surfaces[0].n_faces == 1


def test_office_2_renders_quickly_and_not_black():
    import dataclasses

    from radiosity.pipeline.runner import Settings, run
    scene = load_scene("office:2")
    cam = dataclasses.replace(scene.camera, width=64, height=48)
    # max_edge, not patches: finding the edge for a patch count costs 1.3 s here (meshing's search)
    res = run(scene, Settings(max_edge=1.0, resolution=32, spp=1, camera=cam))
    assert res.image.shape == (48, 64, 3)
    assert float(res.image.mean()) > 0.01
