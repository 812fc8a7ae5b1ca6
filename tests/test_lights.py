"""The light model (radiosity.lights), its command-line spellings, and lights through the pipeline."""

import math

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.lights import (DirectionalLight, PointLight, SpotLight, light_power, parse_light,
                              parse_sun, sun_direction)
from radiosity.scene import Camera, Material, Scene, Surface


# --------------------------------------------------------------------------- model

def test_one_intensity_number_is_grey_and_directions_are_unit():
    assert PointLight((0, 1, 2), 3.0).intensity == (3.0, 3.0, 3.0)
    spot = SpotLight((0, 0, 0), (0, -2, 0), (1, 2, 3), 10, 20)
    assert spot.direction == (0.0, -1.0, 0.0) and spot.intensity == (1.0, 2.0, 3.0)
    assert DirectionalLight((3, 0, -4), 1).direction == pytest.approx((0.6, 0.0, -0.8))


@pytest.mark.parametrize("make", [
    lambda: PointLight((0, 0), 1.0),
    lambda: PointLight((0, 0, math.nan), 1.0),
    lambda: PointLight((0, 0, 0), -1.0),
    lambda: PointLight((0, 0, 0), (1, 2)),
    lambda: PointLight((0, 0, 0), 1.0, range=0),
    lambda: SpotLight((0, 0, 0), (0, 0, 0), 1.0),
    lambda: SpotLight((0, 0, 0), (0, -1, 0), 1.0, 30, 20),
    lambda: SpotLight((0, 0, 0), (0, -1, 0), 1.0, 10, 95),
    lambda: DirectionalLight((0, -1, 0), math.inf),
])
def test_a_bad_light_is_one_scene_error(make):
    with pytest.raises(SceneError) as e:
        make()
    assert "\n" not in str(e.value)


def test_point_light_power_is_4_pi_I_and_a_spot_without_falloff_its_cap():
    assert light_power(PointLight((0, 0, 0), 2.0)) == pytest.approx(np.full(3, 8 * math.pi))
    # inner -> outer: the falloff vanishes and the spot lights the cap 2 pi (1 - cos outer)
    spot = SpotLight((0, 0, 0), (0, -1, 0), 1.0, 59.999999, 60.0)
    assert light_power(spot)[0] == pytest.approx(2 * math.pi * 0.5, rel=1e-6)


def test_a_scene_takes_lights_and_refuses_other_things_as_lights():
    sq = Surface.from_polygons("f", "m", [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    mats = {"m": Material("m")}
    sc = Scene([sq], mats, lights=[PointLight((0, 1, 0), 1.0)])
    assert isinstance(sc.lights, tuple) and len(sc.lights) == 1 and not sc.emitters
    with pytest.raises(SceneError):
        Scene([sq], mats, lights=[(0, 1, 0)])
    sc.lights = (sc.lights[0], "sun")              # set after building: refused when run
    from radiosity.pipeline.runner import solve_scene
    with pytest.raises(SceneError, match="got str"):
        solve_scene(sc)


# --------------------------------------------------------------------------- text

def test_light_spellings_parse():
    p = parse_light("point:1,2,3:4")
    assert isinstance(p, PointLight) and p.position == (1, 2, 3) and p.intensity == (4, 4, 4)
    s = parse_light("spot:0,5,0:0,-1,0:15,30:1,2,3")
    assert isinstance(s, SpotLight) and (s.inner_deg, s.outer_deg) == (15, 30)
    assert s.intensity == (1, 2, 3) and s.direction == (0, -1, 0)
    sun = parse_sun("0,90:5")
    assert sun.direction == pytest.approx((0, -1, 0)) and sun.irradiance == (5, 5, 5)


def test_sun_azimuth_runs_from_minus_z_towards_plus_x_with_y_up():
    assert sun_direction(0, 0) == pytest.approx((0, 0, 1))      # sun in the north (-z)
    assert sun_direction(90, 0) == pytest.approx((-1, 0, 0))    # sun in the east (+x)
    d = np.array(sun_direction(200, 30))
    assert np.linalg.norm(d) == pytest.approx(1) and d[1] == pytest.approx(-0.5)


@pytest.mark.parametrize("text", ["point:1,2:3", "point:1,2,3", "point:1,2,3:a", "point:1,2,3:-1",
                                  "point:1,2,3:1,2", "spot:0,1,0:0,-1,0:30,20:5",
                                  "spot:0,1,0:0,0,0:10,20:5", "spot:0,1,0:0,-1,0:20:5",
                                  "lamp:1,2,3:4", "point:1,2,nan:4", ""])
def test_bad_light_spellings_are_refused(text):
    with pytest.raises(SceneError):
        parse_light(text)


@pytest.mark.parametrize("text", ["10:5", "10,95:5", "10,45", "10,45:-1", "a,b:1"])
def test_bad_sun_spellings_are_refused(text):
    with pytest.raises(SceneError):
        parse_sun(text)


# --------------------------------------------------------------------------- command line

def _invoke(*args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("extra, words", [
    (["--light", "point:1,2:3"], "--light point:1,2:3"),
    (["--light", "spot:0,1,0:0,-1,0:30,20:5"], "inner < outer"),
    (["--sun", "10,100:3"], "elevation must lie in [-90, 90]"),
])
def test_bad_light_options_exit_2_before_the_scene_is_read(tmp_path, tripwires, extra, words):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *extra, "--quiet")
    assert r.exit_code == 2, (r.stderr, r.exception)
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1 and words in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_two_bad_light_options_are_reported_together(tmp_path, tripwires):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--light", "point:x",
                "--sun", "1:2")
    assert r.exit_code == 2 and "--light point:x" in r.stderr and "--sun 1:2" in r.stderr


def test_cli_lights_are_added_to_the_scene(tmp_path, monkeypatch):
    import radiosity.pipeline.runner

    seen = {}

    def solve(scene, settings, progress=None):
        seen["lights"] = scene.lights
        raise KeyboardInterrupt          # stop here: the lights are what is checked

    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", solve)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--light",
                "point:278,400,280:1000", "--sun", "45,60:2", "--quiet")
    assert r.exit_code == 130
    kinds = [type(x) for x in seen["lights"]]
    assert kinds == [PointLight, DirectionalLight]


# --------------------------------------------------------------------------- pipeline



@pytest.mark.parametrize("method", ["exact", "hemicube"])
def test_a_point_light_in_a_closed_box_is_all_absorbed(method, closed_box):
    from radiosity.pipeline.runner import Settings, solve_scene

    rho, intensity = 0.6, 2.0
    sc = closed_box(rho, PointLight((0.5, 0.5, 0.5), intensity))
    r = solve_scene(sc, Settings(patches=150, method=method, tol=1e-10, element_split=2))
    m = r.mesh
    # B = rho H: what a patch absorbs is (1 - rho) H A = (1 - rho) / rho B A
    absorbed = (r.patch_radiosity * m.patch_area[:, None]).sum(axis=0) * (1 - rho) / rho
    assert absorbed == pytest.approx(np.full(3, 4 * math.pi * intensity), rel=0.01)
    # the elements carry their own direct light, on the patch's mean
    eb = r.element_radiosity
    a = m.element_area
    mean = np.zeros_like(r.patch_radiosity)
    np.add.at(mean, m.element_patch, eb * a[:, None])
    assert np.allclose(mean / m.patch_area[:, None], r.patch_radiosity)
    assert not np.allclose(eb, r.patch_radiosity[m.element_patch])


def test_a_scene_lit_only_by_a_light_is_not_refused_nor_warned_as_without_emitter(recwarn,
                                                                                 closed_box):
    from radiosity.pipeline.runner import Settings, solve_scene

    sc = closed_box(0.5, DirectionalLight((0, -1, 0), 1.0))     # a closed box: all shadow
    sc2 = closed_box(0.5, PointLight((0.5, 0.9, 0.5), 1.0))
    r = solve_scene(sc2, Settings(patches=60, method="exact"))
    assert np.all(r.patch_radiosity > 0)
    r = solve_scene(sc, Settings(patches=60, method="exact"))
    assert np.all(r.patch_radiosity == 0)                     # the roof shades the sun
    assert not [w for w in recwarn if "no emitter" in str(w.message)]


def test_h_refinement_gathers_the_lights_direct_part():
    from radiosity.pipeline.runner import Settings, solve_scene

    # one plane: nothing interreflects, so every element's radiosity is rho I h / r^3
    rho, intensity, h = 0.5, 4.0, 1.0
    sq = Surface.from_polygons("floor", "m", [[(-2, 0, 2), (2, 0, 2), (2, 0, -2), (-2, 0, -2)]])
    cam = Camera((0, 3, 3), (0, 0, 0), width=8, height=8)
    sc = Scene([sq], {"m": Material("m", diffuse=rho)}, cam,
               lights=(PointLight((0, h, 0), intensity),))
    r = solve_scene(sc, Settings(patches=16, adaptive="h", threshold=0.02, method="exact"))
    m = r.mesh
    assert m.n_elements > 4 * m.n_patches
    rr = np.linalg.norm(m.element_centroid - [0, h, 0], axis=1)
    corners = m.vertices[m.elements]
    corners = np.where((m.elements >= 0)[..., None], corners, corners[:, :1])
    size = np.max([np.linalg.norm(corners[:, i] - corners[:, (i + 1) % 4], axis=1)
                   for i in range(4)], axis=0)           # longest edge
    exact = rho * intensity * h / rr ** 3
    err = np.abs(r.element_radiosity[:, 0] / exact - 1)
    # the midpoint error bound, second order in the element size over the distance
    assert np.all(err < 0.5 * (size / rr) ** 2 + 1e-9)
