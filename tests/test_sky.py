"""The sky model (radiosity.lights.sky), its command-line spelling, and a sky through the pipeline."""

import math

import numpy as np
import pytest

from radiosity.errors import SceneError
from radiosity.lights import DirectionalLight, sun_direction
from radiosity.pipeline.options import OptionsError
from radiosity.scene import Camera, Material, Scene, Surface
from radiosity.lights.sky import Sky, parse_sky, zenith_to_horizontal


# --------------------------------------------------------------------------- model

def test_horizontal_irradiance_closed_forms_and_the_quadrature_agree():
    assert zenith_to_horizontal("uniform") == pytest.approx(math.pi)
    assert zenith_to_horizontal("overcast") == pytest.approx(7 * math.pi / 9)
    # the clear sky's rule applied to the overcast law: 7 pi / 9 again
    n = 512
    u = (np.arange(n) + 0.5) / n
    assert np.mean((1 + 2 * np.sqrt(u)) / 3) * math.pi == pytest.approx(7 * math.pi / 9,
                                                                          rel=1e-5)
    assert zenith_to_horizontal("clear", 30.0, 512) == pytest.approx(
        zenith_to_horizontal("clear", 30.0, 1024), rel=1e-4)


@pytest.mark.parametrize("make, model", [
    (lambda: Sky.uniform(irradiance=100.0), "uniform"),
    (lambda: Sky.overcast(irradiance=100.0), "overcast"),
    (lambda: Sky.clear(120, 35, irradiance=100.0), "clear"),
])
def test_a_sky_scaled_by_irradiance_has_that_horizontal_irradiance(make, model):
    sky = make()
    assert sky.model == model
    assert sky.horizontal_irradiance == pytest.approx(np.full(3, 100.0))


def test_clear_sky_follows_the_1973_formula_its_zenith_is_L_z_and_the_sun_is_brightest():
    el = 30.0
    sky = Sky.clear(90, el, zenith=2.0)
    up = np.array([[0.0, 1.0, 0.0]])
    assert sky.radiance(up)[0] == pytest.approx(np.full(3, 2.0))
    to_sun = sky.to_sun
    assert to_sun == pytest.approx(-np.asarray(sun_direction(90, el)))
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    d[:, 1] = np.abs(d[:, 1])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    chi = np.arccos(np.clip(d @ to_sun, -1, 1))
    zs = math.radians(90 - el)

    def f(x):
        return 0.91 + 10 * np.exp(-3 * x) + 0.45 * np.cos(x) ** 2
    cie = f(chi) * (1 - np.exp(-0.32 / d[:, 1])) / (f(zs) * (1 - math.exp(-0.32)))
    # 0.91 is the ISO form's 1 - 10 exp(-3 pi / 2) = 0.9102 rounded
    assert sky.relative(d) == pytest.approx(cie, rel=2e-4)
    assert sky.relative([to_sun])[0] > sky.relative(d).max()


def test_below_the_horizon_is_black_or_the_lit_ground():
    down = np.array([[0.0, -1.0, 0.0]])
    assert np.all(Sky.overcast(1.0).radiance(down) == 0)
    sky = Sky.overcast(1.0, ground=0.2, sun=50.0, sun_elevation_deg=30.0)
    # a Lambertian ground of reflectance rho under E_h and the sun's E sin(el)
    expected = 0.2 * (7 * math.pi / 9 + 50.0 * 0.5) / math.pi
    assert sky.radiance(down)[0] == pytest.approx(np.full(3, expected))


def test_the_sun_of_a_sky_is_a_directional_light_from_its_position():
    sky = Sky.clear(200, 40, zenith=1.0, sun=(3, 2, 1))
    sun = sky.sun_light()
    assert isinstance(sun, DirectionalLight) and sun.irradiance == (3.0, 2.0, 1.0)
    assert sun.direction == pytest.approx(sun_direction(200, 40))
    assert Sky.uniform(1.0).sun_light() is None


@pytest.mark.parametrize("make", [
    lambda: Sky("cloudy", 1.0),
    lambda: Sky.uniform(-1.0),
    lambda: Sky.uniform(),
    lambda: Sky.uniform(1.0, irradiance=3.0),
    lambda: Sky.clear(0, 95, zenith=1.0),
    lambda: Sky.clear(0, -5, zenith=1.0),
    lambda: Sky.overcast(1.0, ground=1.0),
    lambda: Sky.overcast(1.0, rays=0),
    lambda: Sky.overcast(1.0, sun=-2.0),
])
def test_a_bad_sky_is_one_scene_error(make):
    with pytest.raises(SceneError) as e:
        make()
    assert "\n" not in str(e.value)


def test_a_scene_takes_one_sky_at_most():
    sq = Surface.from_polygons("f", "m", [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    mats = {"m": Material("m")}
    sc = Scene([sq], mats, lights=[Sky.uniform(1.0)])
    assert sc.sky is sc.lights[0]
    with pytest.raises(SceneError, match="one sky"):
        Scene([sq], mats, lights=[Sky.uniform(1.0), Sky.overcast(1.0)])


# --------------------------------------------------------------------------- text

def test_sky_spellings_parse():
    s = parse_sky("uniform:2")
    assert s.model == "uniform" and s.zenith == (2.0, 2.0, 2.0)
    s = parse_sky("overcast:E=10000")
    assert s.horizontal_irradiance == pytest.approx(np.full(3, 10000.0))
    s = parse_sky("clear:135,40:1,2,3:sun=800:ground=0.2:rays=100")
    assert (s.model, s.sun_azimuth_deg, s.sun_elevation_deg) == ("clear", 135.0, 40.0)
    assert s.zenith == (1.0, 2.0, 3.0) and s.sun == (800.0,) * 3
    assert s.ground == 0.2 and s.rays == 100
    s = parse_sky("overcast:1:sun=5:az=90:el=20")
    assert s.sun_light().direction == pytest.approx(sun_direction(90, 20))


@pytest.mark.parametrize("text", ["sunny:1", "uniform", "uniform:-1", "uniform:E=-5",
                                  "overcast:x", "clear:10:1", "clear:10,95:1",
                                  "clear:10,40:1:az=3", "uniform:1:rays=0", "uniform:1:rays=2.5",
                                  "uniform:1:ground=1", "uniform:1:foo=2", "uniform:1:sun=1:sun=2"])
def test_bad_sky_spellings_are_refused(text):
    with pytest.raises(SceneError) as e:
        parse_sky(text)
    assert "\n" not in str(e.value)


def _invoke(*args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("extra, words", [
    (["--sky", "cloudy:1"], "--sky cloudy:1"),
    (["--sky", "clear:0,100:1"], "elevation must lie in [0, 90]"),
    (["--sky", "overcast:E=-1"], "must not be negative"),
])
def test_bad_sky_options_exit_2_before_the_scene_is_read(tmp_path, tripwires, extra, words):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *extra, "--quiet")
    assert r.exit_code == 2, (r.stderr, r.exception)
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1 and words in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_cli_sky_is_added_to_the_scene(tmp_path, monkeypatch):
    import radiosity.pipeline.runner

    seen = {}

    def solve(scene, settings, progress=None):
        seen["lights"] = scene.lights
        raise KeyboardInterrupt

    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", solve)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--sky",
                "overcast:E=10000", "--sun", "45,60:2", "--quiet")
    assert r.exit_code == 130
    assert [type(x) for x in seen["lights"]] == [DirectionalLight, Sky]


# --------------------------------------------------------------------------- pipeline

def _q(*p):
    return [tuple(float(x) for x in q) for q in p]


def _room(window: bool):
    """Inside of a 2 x 1 x 2 room, faces inward; the +x wall with a window z in [-0.4, 0.4],
    y in [0.3, 0.8] (or closed)."""
    b, h = 1.0, 1.0
    polys = {"floor": [_q((-b, 0, b), (b, 0, b), (b, 0, -b), (-b, 0, -b))],
             "ceiling": [_q((-b, h, -b), (b, h, -b), (b, h, b), (-b, h, b))],
             "walls": [_q((-b, 0, -b), (b, 0, -b), (b, h, -b), (-b, h, -b)),
                       _q((b, 0, b), (-b, 0, b), (-b, h, b), (b, h, b)),
                       _q((-b, 0, b), (-b, 0, -b), (-b, h, -b), (-b, h, b))]}

    def wall(y0, y1, z0, z1):
        return _q((b, y0, z0), (b, y0, z1), (b, y1, z1), (b, y1, z0))
    polys["walls"] += [wall(0, 0.3, -b, b), wall(0.8, h, -b, b), wall(0.3, 0.8, -b, -0.4),
                       wall(0.3, 0.8, 0.4, b)]
    if not window:
        polys["walls"].append(wall(0.3, 0.8, -0.4, 0.4))
    surfaces = [Surface.from_polygons(k, k, v) for k, v in polys.items()]
    mats = {k: Material(k, diffuse=0.5) for k in polys}
    # inside, looking a little up at the window
    cam = Camera((-0.9, 0.55, 0.0), (1.0, 0.7, 0.0), fov=60, width=24, height=16)
    return surfaces, mats, cam


def _solve(window, sky, **kw):
    from radiosity.pipeline.runner import Settings, render_result, solve_scene

    surfaces, mats, cam = _room(window)
    sc = Scene(surfaces, mats, cam, lights=(sky,) if sky is not None else ())
    settings = Settings(max_edge=0.25, method="exact", tol=1e-9, **kw)
    r = solve_scene(sc, settings)
    return r, render_result(r, settings)


def test_the_sun_through_the_window_lights_the_floor_where_its_beam_lands():
    # sun due east (+x) 30 degrees up: through the window's centre (1, 0.55, 0) it
    # lands on the floor at x = 1 - 0.55 / tan 30 deg
    sky = Sky.uniform(1.0, sun=100.0, sun_azimuth_deg=90.0, sun_elevation_deg=30.0)
    r, _ = _solve(True, sky)
    m = r.mesh
    floor = np.nonzero(m.patch_normal[:, 1] > 0.5)[0]
    cen = np.array([m.element_centroid[m.element_patch == p].mean(axis=0) for p in floor])
    spot = 1 - 0.55 / math.tan(math.radians(30))
    beam = floor[np.argmin(np.hypot(cen[:, 0] - spot, cen[:, 2]))]
    far = floor[np.argmin(np.hypot(cen[:, 0] - spot, cen[:, 2] - 0.9))]
    B = r.patch_radiosity[:, 0]
    # in the beam: rho E sin(el) from the sun alone
    assert B[beam] > 0.5 * 100.0 * 0.5 * 0.9
    assert 0 < B[far] < 0.1 * B[beam]


def test_a_closed_room_under_a_sky_is_dark_and_its_image_black():
    r, image = _solve(False, Sky.uniform(5.0, sun=100.0, sun_azimuth_deg=90.0,
                                         sun_elevation_deg=30.0))
    assert np.all(r.patch_radiosity == 0) and np.all(image == 0)


def test_through_the_window_the_camera_sees_the_sky():
    from radiosity.raster.camera import Projection

    L = 3.0
    r, image = _solve(True, Sky.overcast(L), spp=1)
    cam = r.scene.camera
    proj = Projection.from_camera(cam)
    # the image centre looks straight out of the window at the horizon's height
    hh, ww = cam.height // 2, cam.width // 2
    d = proj.pixel_rays(np.array([[ww + 0.5, hh + 0.5]]))
    assert 0 < d[0, 1] < 0.2
    expected = L * (1 + 2 * d[0, 1]) / 3
    assert image[hh, ww] == pytest.approx(np.full(3, expected), rel=1e-5)
    # the image's corners show the lit walls, darker than the sky
    assert 0 < image[0, 0, 0] < expected and 0 < image[-1, -1, 0] < expected
    # without a sky (and no other light) nothing shows
    r2, image2 = _solve(True, None, spp=1)
    assert np.all(image2 == 0)


@pytest.mark.parametrize("sky", [Sky.uniform(1.0), Sky.clear(100.0, 35.0, 1.0, sun=300.0)],
                         ids=["uniform", "clear-with-sun"])
def test_sky_through_a_window_hierarchical_matches_the_stored_matrix_per_surface(sky):
    from radiosity.pipeline.runner import Settings, solve_scene

    surfaces, mats, cam = _room(True)
    sc = Scene(surfaces, mats, cam, lights=(sky,))
    ours = solve_scene(sc, Settings(method="hierarchical", epsilon=1e-4, tol=1e-8))
    ref = solve_scene(sc, Settings(max_edge=0.1, method="exact", tol=1e-9))
    a, b = ours.surface_radiance(), ref.surface_radiance()
    assert set(a) == set(b)
    for name in a:
        assert a[name] == pytest.approx(b[name], rel=0.03), name


def test_direct_and_mesh_image_passes_solve_a_sky_with_sun_alike():
    # the direct pass solves for the reflected light with the sun among the punctual
    # lights; the dome's own irradiance must not carry the sun a second time
    from radiosity.pipeline.runner import Settings, solve_scene

    surfaces, mats, cam = _room(True)
    sc = Scene(surfaces, mats, cam, lights=(Sky.clear(100.0, 35.0, 1.0, sun=300.0),))
    a = solve_scene(sc, Settings(max_edge=0.2, method="exact", tol=1e-9, image_pass="mesh"))
    b = solve_scene(sc, Settings(max_edge=0.2, method="exact", tol=1e-9, image_pass="direct"))
    ra, rb = a.surface_radiance(), b.surface_radiance()
    for name in ra:
        assert rb[name] == pytest.approx(ra[name], rel=1e-3), name
