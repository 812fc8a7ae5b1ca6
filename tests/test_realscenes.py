"""Public scene files, loaded as published, at the default settings.

The files are Morgan McGuire's Cornell boxes (tests/data/mcguire, Public Domain): tabs
between fields, negative indices, walls whose corners do not meet, blocks standing on the
floor, a light 1 cm under the ceiling. The reference (Mitsuba 3, made once by
benchmarks/reference/make_realscenes_reference.py, stored as realscenes_reference.json)
gives each surface's mean outgoing radiance for the scene exactly as ``radiosity.load``
reads it; Mitsuba is never imported here.
"""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import radiosity
from radiosity.pipeline.runner import (Settings, back_face_fraction, camera_for, display_exposure, run,
                                solve_scene)
from radiosity.raster.tonemap import to_srgb8

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "benchmarks" / "reference" / "realscenes_reference.json"
META = json.loads(REF.read_text())
SCENES = sorted(META["scenes"])
DATA = ROOT / "tests" / "data" / "mcguire"


def scale(ref):
    # per channel, relative to the channel's value (tiny channels: to the surface's brightest)
    return np.maximum(ref, 0.1 * ref.max())


@pytest.fixture(scope="module", params=SCENES)
def default_run(request):
    data = META["scenes"][request.param]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run(radiosity.load(ROOT / data["file"]), Settings())
    return data, result


@pytest.mark.parametrize("name", SCENES)
def test_reference_is_converged(name):
    for surface, s in META["scenes"][name]["surfaces"].items():
        ref, err = np.array(s["radiance"]), np.array(s["stderr"])
        assert np.all(err <= 2e-3 * scale(ref)), (surface, (err / scale(ref)).tolist())


@pytest.mark.parametrize("name", SCENES)
def test_file_loads_as_the_reference_saw_it(name):
    data = META["scenes"][name]
    sc = radiosity.load(ROOT / data["file"])
    assert [s.name for s in sc.surfaces] == list(data["surfaces"])
    for s in sc.surfaces:
        m, ref = sc.materials[s.material], data["surfaces"][s.name]
        assert s.material == ref["material"]
        assert np.allclose(m.diffuse, ref["reflectance"]) and np.allclose(m.emission, ref["emission"])
    cam = camera_for(sc)
    assert np.allclose(cam.position, data["camera"]["position"])
    assert np.allclose(cam.look_at, data["camera"]["look_at"])


@pytest.mark.slow
def test_surface_radiance_at_the_defaults_within_3_percent(default_run):
    data, result = default_run
    ours = result.surface_radiance()
    for name, s in data["surfaces"].items():
        ref = np.array(s["radiance"])
        assert np.all(np.abs(ours[name] - ref) <= 0.03 * scale(ref)), (name, ours[name].tolist(),
                                                                      ref.tolist())


@pytest.mark.slow
def test_default_camera_sees_front_faces(default_run):
    _, result = default_run
    cam = camera_for(result.scene, result.settings.render.camera)
    assert back_face_fraction(result.scene, result.mesh, cam) < 0.05


@pytest.mark.slow
def test_default_picture_is_neither_black_nor_blown_out(default_run):
    _, result = default_run
    stops, _ = display_exposure(result.scene, result.image, result.settings)
    png = to_srgb8(result.image, stops, result.settings.render.tonemap)
    seen = result.image.max(axis=2) > 0          # pixels that show the scene, not the void
    assert seen.mean() > 0.3
    value = png[seen].max(axis=1)
    assert 40 <= np.median(value) <= 220
    assert (value >= 255).mean() < 0.05
    assert (value <= 5).mean() < 0.2


def test_empty_box_with_strip_ordered_quads_keeps_every_wall():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = radiosity.load(DATA / "CornellBox-Empty-CO.obj")
    assert {s.name for s in sc.surfaces} == {"floor", "ceiling", "backWall", "rightWall",
                                             "leftWall", "light"}
    # an open 2 x 2 x 2 box: five sides of area 4, the light's hole in the ceiling filled by it
    assert abs(sum(s.area for s in sc.surfaces) - 20.0) < 1e-9
    assert abs(sc.surface("light").area - 1.0) < 1e-9
    assert any("strip order" in str(w.message) for w in caught)


def test_face_repeated_in_its_surface_is_dropped_with_a_warning():
    # the file's block "bottoms" (f -12 -11 -10 -9, f -8 -7 -6 -5) index a side face again
    with pytest.warns(UserWarning, match="2 faces that repeat an earlier face"):
        sc = radiosity.load(DATA / "CornellBox-Original.obj")
    for s in sc.surfaces:
        corners = {tuple(sorted(map(tuple, s.face(k)))) for k in range(s.n_faces)}
        assert len(corners) == s.n_faces, s.name


def test_coincident_faces_with_the_same_front_are_one():
    from radiosity.scene import Material, Scene, Surface

    quad = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    turned = quad[2:] + quad[:2]                  # the same polygon from another corner
    flipped = quad[::-1]                          # the same corners, the other front
    with pytest.warns(UserWarning, match="1 face that repeats"):
        sc = Scene([Surface.from_polygons("a", "m", [quad, turned, flipped]),
                    Surface.from_polygons("b", "m", [quad])], {"m": Material("m")})
    assert [s.n_faces for s in sc.surfaces] == [2, 1]


@pytest.mark.slow
def test_matrix_free_shooting_agrees_with_gathering_on_the_published_box():
    # before the repeated faces were dropped, the hidden copy of each block's repeated
    # side got no light from shooting by reciprocity: the blocks came out 8-10% dark;
    # after that, reciprocity's aliasing on small receivers left 1.1% (gathering sweeps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = radiosity.load(DATA / "CornellBox-Original.obj")
        gather = solve_scene(sc, Settings(patches=1000)).surface_radiance()
        shoot = solve_scene(sc, Settings(patches=1000, solver="progressive",
                                                   matrix_free=True)).surface_radiance()
    for name, g in gather.items():
        assert np.all(np.abs(shoot[name] - g) <= 0.01 * scale(g)), (name, shoot[name], g)
