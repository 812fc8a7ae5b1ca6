"""Light groups and relighting: a mix of group strengths is the fresh run of the scaled scene."""

import dataclasses
import json

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.io import load_scene
from radiosity.lights import PointLight
from radiosity.pipeline.options import OptionsError, Settings
from radiosity.pipeline.runner import run
from radiosity.studies.relighting import (light_groups, load_basis, read_header, relight, save_basis,
                               scaled_scene, solve_basis)
from radiosity.scene import Camera

CAMERA = Camera((278, 273, -800), (278, 273, 280), (0, 1, 0), 39, 48, 48)
OTHER = Camera((100, 300, -300), (300, 200, 300), (0, 1, 0), 50, 40, 32)
# tight tolerance: the 0.1 % comparisons must measure the mixing, not the stopping rule
SETTINGS = Settings(patches=80, spp=1, discontinuities=False, tol=1e-10, camera=CAMERA)


def _scene():
    sc = load_scene("cornell-box")
    sc.lights = (PointLight((278, 420, 220), 3e4, name="lamp"),)
    return sc


def _rel_l1(a, b):
    return float(np.abs(np.asarray(a, np.float64) - b).sum() / np.abs(b).sum())


@pytest.fixture(scope="module")
def basis():
    return solve_basis(_scene(), SETTINGS)


def test_default_groups_are_one_per_emitting_material_and_light():
    groups = light_groups(_scene())
    assert [(g.name, g.members) for g in groups] == [("light", ("light",)),
                                                      ("lamp", ("lamp",))]


@pytest.mark.parametrize("strengths", [{"light": 2.5, "lamp": 0.4},
                                       {"light": (1.0, 0.3, 0.1), "lamp": 3.0}])
def test_relit_image_equals_a_fresh_run_of_the_scaled_scene(basis, strengths):
    fresh = run(scaled_scene(_scene(), strengths), SETTINGS).image
    assert _rel_l1(relight(basis, strengths), fresh) < 1e-3


def test_relit_through_another_camera_equals_a_fresh_run_through_it(basis):
    strengths = {"light": 0.5, "lamp": 2.0}
    fresh = run(scaled_scene(_scene(), strengths), SETTINGS.replace(camera=OTHER)).image
    assert _rel_l1(relight(basis, strengths, OTHER), fresh) < 1e-3


def test_group_at_zero_equals_the_run_without_that_emitter(basis):
    without_lamp = load_scene("cornell-box")
    assert _rel_l1(relight(basis, {"lamp": 0}), run(without_lamp, SETTINGS).image) < 1e-3
    dark = _scene()
    dark.materials["light"] = dataclasses.replace(dark.materials["light"], emission=(0, 0, 0))
    assert _rel_l1(relight(basis, {"light": 0}), run(dark, SETTINGS).image) < 1e-3


def test_all_groups_at_one_sum_to_the_ordinary_run(basis):
    full = run(_scene(), SETTINGS)
    assert _rel_l1(basis.result.image, full.image) < 1e-3
    assert _rel_l1(basis.patch_radiosity.sum(axis=0), full.patch_radiosity) < 1e-6


def test_each_group_solves_the_radiosity_equation_alone(basis):
    # the direct pass's solve: R_g = B_g - E_g reflects each group's own direct light,
    # R - rho F R = rho H_g >= 0: the stacked solve kept the groups apart
    F, mesh = basis.result.form_factors, basis.mesh
    rho, e = mesh.patch_reflectance, mesh.patch_emitted_radiosity
    light, lamp = (b - e * (g == 0) - rho * (F @ (b - e * (g == 0)))
                   for g, b in enumerate(basis.patch_radiosity))
    # the light's group: its direct light sampled at the elements, against the form
    # factors' F E, in total over the room: two quadratures over 80 large patches (the
    # hemicube from each centre, 3 x 3 points each), 3.6% apart
    a = mesh.patch_area[:, None]
    assert (light * a).sum() == pytest.approx((rho * (F @ e) * a).sum(), rel=0.05)
    assert light.min() > -1e-6 * light.max()
    # the lamp is no polygon: its group emits only the reflected direct light rho H >= 0
    assert lamp.min() > -1e-6 * lamp.max() and lamp.max() > 0
    assert np.all(lamp[rho.max(axis=1) == 0] < 1e-9 * lamp.max())


def test_relighting_is_linear_in_the_strengths(basis):
    a, b = {"light": 2.0, "lamp": 0.0}, {"light": 0.0, "lamp": 3.0}
    both = relight(basis, {"light": 2.0, "lamp": 3.0})
    assert np.allclose(both, relight(basis, a) + relight(basis, b), rtol=1e-5,
                       atol=1e-6 * both.max())
    assert np.allclose(relight(basis, {"light": 4.0, "lamp": 6.0}), 2 * both, rtol=1e-5,
                       atol=1e-6 * both.max())


def test_user_groups_move_emitters_together(basis):
    grouped = solve_basis(_scene(), SETTINGS, {"all": ["light", "lamp"]})
    assert grouped.names == ["all"]
    assert _rel_l1(relight(grouped, {"all": 0.7}),
                   relight(basis, {"light": 0.7, "lamp": 0.7})) < 1e-4


def test_save_then_load_gives_identical_arrays(basis, tmp_path):
    path = save_basis(basis, tmp_path / "b.npz")
    back = load_basis(path)
    for name in ("patch_radiosity", "element_radiosity", "images"):
        assert np.array_equal(getattr(back, name), getattr(basis, name))
    for name in ("vertices", "patches", "elements", "element_patch", "emitted_radiance"):
        assert np.array_equal(getattr(back.get_mesh(), name), getattr(basis.mesh, name))
    assert back.names == basis.names and back.camera == basis.camera
    mix = {"light": (0.2, 0.4, 1.0), "lamp": 2}
    assert np.array_equal(relight(back, mix), relight(basis, mix))
    # through another camera the direct pass traces the scene's lights again: pass the scene
    assert np.allclose(relight(back, mix, OTHER, scene=_scene()), relight(basis, mix, OTHER),
                       rtol=1e-6, atol=1e-7)


def _rewrite(src, dst, change):
    with np.load(src, allow_pickle=False) as z:
        arrays = {n: z[n] for n in z.files}
    change(arrays)
    np.savez(dst, **arrays)


def _one_line(excinfo):
    text = str(excinfo.value)
    assert "\n" not in text
    return text


def test_tampered_foreign_stale_and_corrupt_files_are_refused_with_one_line(basis, tmp_path):
    good = save_basis(basis, tmp_path / "good.npz")

    def tamper(a):
        a["element_radiosity"] = a["element_radiosity"] * 1.01

    def stale(a):
        header = json.loads(a["header"].tobytes())
        header["program_version"] = "0.0.1"
        a["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)

    cases = {"tampered": (tamper, "changed"), "stale": (stale, "stale")}
    for name, (change, word) in cases.items():
        _rewrite(good, tmp_path / f"{name}.npz", change)
        with pytest.raises(RadiosityError) as e:
            load_basis(tmp_path / f"{name}.npz")
        assert word in _one_line(e)
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    with pytest.raises(RadiosityError) as e:
        load_basis(tmp_path / "foreign.npz")
    assert "not a radiosity result" in _one_line(e)
    data = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[:len(data) // 2])
    with pytest.raises(RadiosityError) as e:
        read_header(tmp_path / "cut.npz")
    _one_line(e)


def test_bad_strengths_and_groups_are_option_errors(basis):
    for strengths in ({"nosuch": 1}, {"lamp": -1}, {"lamp": float("nan")}, {"lamp": (1, 2)}):
        with pytest.raises(OptionsError):
            relight(basis, strengths)
    for groups in ({"g": ["nosuch"]}, {"a": ["lamp"], "b": ["lamp"]}, {"lamp": ["light"]}):
        with pytest.raises(OptionsError):
            light_groups(_scene(), groups)


def test_methods_without_a_basis_are_refused_before_any_work():
    for settings in (Settings(adaptive="h"), Settings(adaptive="r")):
        with pytest.raises(OptionsError):
            solve_basis(_scene(), settings)


HIER = Settings(method="hierarchical", epsilon=1e-3, spp=1, discontinuities=False, camera=CAMERA)


@pytest.fixture(scope="module")
def hier_basis():
    return solve_basis(_scene(), HIER)


def test_hierarchical_groups_solved_on_the_runs_links_sum_to_a_fresh_run(hier_basis):
    # every strength doubled: the refinement (relative to the power) makes the same
    # links, so the fresh run is the mix, to the sweeps' tolerance (1e-4 of the light)
    mix = {"light": 2.0, "lamp": 2.0}
    fresh = run(scaled_scene(_scene(), mix), HIER)
    assert fresh.mesh.n_patches == hier_basis.mesh.n_patches
    assert _rel_l1(relight(hier_basis, mix), fresh.image) < 1e-3
    assert _rel_l1(relight(hier_basis, mix, OTHER), run(scaled_scene(_scene(), mix),
                                                        HIER.replace(camera=OTHER)).image) < 1e-3


def test_hierarchical_mixes_are_within_the_link_tolerance_of_a_fresh_run(hier_basis):
    # another mix: a fresh run refines its own links; the two differ by the refinement
    mix = {"light": 0.5, "lamp": 2.0}
    fresh = run(scaled_scene(_scene(), mix), HIER).image
    assert _rel_l1(relight(hier_basis, mix), fresh) < 0.02


def _invoke(*args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    return CliRunner().invoke(app, [str(a) for a in args])


def test_cli_saves_a_basis_and_relights_it(tmp_path):
    saved = tmp_path / "b.npz"
    r = _invoke("render", "cornell-box", "-o", tmp_path / "full.hdr", "--patches", 60, "--spp", 1, "--width", 32,
                "--height", 32, "--no-discontinuities", "--light", "point:278,420,220:30000",
                "--save-result", saved, "--quiet")
    assert r.exit_code == 0, r.output
    r = _invoke("relight", saved, "-o", tmp_path / "relit.hdr", "--set", "point=0",
                "--set", "light=2,1,0.5")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "relit.hdr").is_file()
    r = _invoke("relight", saved, "--export", tmp_path / "groups.gltf", "--set", "point=0.5")
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "groups.gltf").read_text())
    assert [g["name"] for g in doc["asset"]["extras"]["radiosity"]["light_groups"]] == \
        ["light", "point"]
    for args, code in ((("--set", "nosuch=1"), 2), (("--set", "point=-2"), 2),
                       (("--set", "point"), 2)):
        r = _invoke("relight", saved, "-o", tmp_path / "x.png", *args)
        assert r.exit_code == code and len(r.output.strip().splitlines()) == 1, r.output
    (tmp_path / "junk.npz").write_bytes(b"junk")
    r = _invoke("relight", tmp_path / "junk.npz", "-o", tmp_path / "x.png")
    assert r.exit_code == 1 and len(r.output.strip().splitlines()) == 1, r.output
    r = _invoke("render", "cornell-box", "-o", tmp_path / "y.png", "--light-groups", "a=light")
    assert r.exit_code == 2


def _open_room():
    """A room with a window under a sky with a sun, an emissive ceiling and a glossy floor:
    every pass a relit image sums (diffuse, direct sun and sky, sky seen, specular)."""
    from radiosity.scene import Material, Scene, Surface
    from radiosity.lights.sky import Sky

    def q(*p):
        return [tuple(float(x) for x in c) for c in p]

    # 2 x 1 x 2, faces inward; the +x wall has a window z in [-0.4, 0.4], y in [0.3, 0.8]
    polys = {"floor": [q((-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1))],
             "ceiling": [q((-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1))],
             "walls": [q((-1, 0, -1), (1, 0, -1), (1, 1, -1), (-1, 1, -1)),
                       q((1, 0, 1), (-1, 0, 1), (-1, 1, 1), (1, 1, 1)),
                       q((-1, 0, 1), (-1, 0, -1), (-1, 1, -1), (-1, 1, 1)),
                       q((1, 0, -1), (1, 0, 1), (1, 0.3, 1), (1, 0.3, -1)),
                       q((1, 0.8, -1), (1, 0.8, 1), (1, 1, 1), (1, 1, -1)),
                       q((1, 0.3, -1), (1, 0.3, -0.4), (1, 0.8, -0.4), (1, 0.8, -1)),
                       q((1, 0.3, 0.4), (1, 0.3, 1), (1, 0.8, 1), (1, 0.8, 0.4))]}
    surfaces = [Surface.from_polygons(k, k, v) for k, v in polys.items()]
    mats = {"floor": Material("floor", diffuse=0.5, specular=(0.3, 0.3, 0.3), shininess=50.0),
            "ceiling": Material("ceiling", diffuse=0.5, emission=(0.4, 0.4, 0.3)),
            "walls": Material("walls", diffuse=0.5)}
    sky = Sky.uniform(1.0, sun=30.0, sun_azimuth_deg=90.0, sun_elevation_deg=30.0, rays=64)
    cam = Camera((-0.9, 0.55, 0.0), (1.0, 0.7, 0.0), fov=60, width=32, height=24)
    return Scene(surfaces, mats, cam, lights=(sky,)), cam


def test_sky_specular_and_emitter_mix_equals_a_fresh_run_through_either_camera(tmp_path):
    scene, cam = _open_room()
    settings = Settings(max_edge=0.35, method="exact", tol=1e-10, spp=2,
                        discontinuities=False)
    basis = solve_basis(scene, settings)
    assert basis.names == ["ceiling", "sky"] and basis.needs_scene
    mix = {"ceiling": 3.0, "sky": (0.2, 0.5, 1.0)}
    fresh = run(scaled_scene(_open_room()[0], mix), settings).image
    assert _rel_l1(relight(basis, mix), fresh) < 1e-3
    side = Camera((0.5, 0.5, 0.8), (-0.5, 0.2, -0.5), (0, 1, 0), 70, 24, 16)
    fresh_side = run(scaled_scene(_open_room()[0], mix), settings.replace(camera=side)).image
    assert _rel_l1(relight(basis, mix, side), fresh_side) < 1e-3
    loaded = load_basis(save_basis(basis, tmp_path / "room.npz"))
    with pytest.raises(RadiosityError):
        relight(loaded, mix, side)                       # its sky and gloss need the scene
    assert _rel_l1(relight(loaded, mix, side, scene=_open_room()[0]), fresh_side) < 1e-3


def _gltf_arrays(path):
    """{attribute: (V, 3)} of each primitive of a .gltf written with an embedded buffer."""
    import base64

    doc = json.loads(path.read_text())
    data = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    out = []
    for m in doc["meshes"]:
        attrs = {}
        for name, index in m["primitives"][0]["attributes"].items():
            acc = doc["accessors"][index]
            view = doc["bufferViews"][acc["bufferView"]]
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            width = {"VEC2": 2, "VEC3": 3}[acc["type"]]
            attrs[name] = np.frombuffer(data, "<f4", acc["count"] * width, start).reshape(-1, width)
        out.append(attrs)
    return doc, out


def test_export_carries_each_group_and_its_mix_is_the_radiance(basis, tmp_path):
    from radiosity.studies.relighting import export_basis

    mix = {"light": 0.5, "lamp": 2.0}
    doc, prims = _gltf_arrays(export_basis(basis, tmp_path / "g.gltf", mix))
    groups = doc["asset"]["extras"]["radiosity"]["light_groups"]
    assert [g["name"] for g in groups] == basis.names
    assert [g["strength"] for g in groups] == [[0.5] * 3, [2.0] * 3]
    for attrs in prims:
        mixed = sum(g["strength"][0] * attrs[g["attribute"]].astype(np.float64) for g in groups)
        assert np.allclose(attrs["_RADIANCE"], mixed, rtol=1e-5, atol=1e-6 * mixed.max())
    # a group's attribute is its radiance alone: the lamp's export at 0 has none of it
    _, dark = _gltf_arrays(export_basis(basis, tmp_path / "d.gltf", {"lamp": 0}))
    for a, d in zip(prims, dark):
        assert np.allclose(d["_RADIANCE"], a["_RADIANCE_0"], rtol=1e-5, atol=1e-6)


def _textured_room():
    """An emission-mapped panel (half black) over a checkered floor, and a point light."""
    from radiosity.scene import Material, Scene, Surface

    panel = Surface.from_polygons("panel", "panel", [[(0.3, 0.5, -0.3), (0.3, 0.5, -0.7),
                                                      (0.7, 0.5, -0.7), (0.7, 0.5, -0.3)]])
    panel.uv = np.array([(0, 0), (0, 1), (1, 1), (1, 0)], float)
    floor = Surface.from_polygons("floor", "floor",
                                  [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    floor.uv = np.array([(0, 0), (4, 0), (4, 4), (0, 4)], float)
    half = np.zeros((16, 16, 3), np.float32)
    half[:, :8] = 1.0
    c = np.arange(16) * 2 // 16
    checker = np.full((16, 16, 3), 0.1, np.float32)
    checker[(c[:, None] + c[None, :]) % 2 == 0] = 0.9
    mats = {"floor": Material("floor", diffuse=0.8, texture=checker),
            "panel": Material("panel", diffuse=0.3, emission=10.0, emission_texture=half)}
    return Scene([panel, floor], mats, lights=(PointLight((0.5, 0.4, -0.2), 0.5, name="lamp"),))


def test_textured_mix_equals_a_fresh_run_through_either_camera():
    cam = Camera((0.5, 0.9, 0.6), (0.5, 0.2, -0.5), (0, 1, 0), 60, 40, 32)
    side = Camera((-0.3, 0.6, 0.2), (0.6, 0.1, -0.6), (0, 1, 0), 60, 32, 24)
    settings = Settings(patches=60, element_split=2, spp=2, tol=1e-10, camera=cam,
                        discontinuities=False)
    basis = solve_basis(_textured_room(), settings)
    assert basis.names == ["panel", "lamp"] and basis.needs_scene
    mix = {"panel": 0.3, "lamp": (2.0, 1.0, 0.5)}
    fresh = run(scaled_scene(_textured_room(), mix), settings).image
    assert _rel_l1(relight(basis, mix), fresh) < 1e-3
    fresh = run(scaled_scene(_textured_room(), mix), settings.replace(camera=side)).image
    assert _rel_l1(relight(basis, mix, side), fresh) < 1e-3


def test_relighting_a_saved_basis_loads_no_compiled_stage(basis, tmp_path):
    import subprocess
    import sys

    path = save_basis(basis, tmp_path / "b.npz")
    code = (
        "import sys\n"
        "from radiosity.cli.app import app\n"
        f"app(['relight', {str(path)!r}, '-o', {str(tmp_path / 'r.png')!r}, '--set', 'lamp=2'],"
        " standalone_mode=False)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'scipy')\n"
        "             or m.startswith(('radiosity.meshing', 'radiosity.formfactors',"
        " 'radiosity.solvers', 'radiosity.pipeline.runner'))))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "r.png").is_file()


@pytest.mark.parametrize("t", [0.7, (0.8, 0.6, 0.4)])
def test_a_lamp_under_glass_relights_as_a_fresh_run(closed_box, t):
    # light crosses the pane in the basis as in a run (grey: one matrix; tinted: one per channel)
    from radiosity.scene import Material, Surface
    lamp = Surface.from_polygons("lamp", "lamp", [[(0.3, 0.95, 0.3), (0.7, 0.95, 0.3),
                                                   (0.7, 0.95, 0.7), (0.3, 0.95, 0.7)]])
    cover = Surface.from_polygons("cover", "glass", [[(0, 0.8, 0), (1, 0.8, 0), (1, 0.8, 1),
                                                      (0, 0.8, 1)]], two_sided=True)

    def scene():
        sc = closed_box(0.5, None, extra=[lamp, cover], materials={
            "lamp": Material("lamp", diffuse=0.0, emission=1.0),
            "glass": Material("glass", diffuse=0.1, transmission=t)})
        sc.lights = (PointLight((0.5, 0.5, 0.5), 0.2, name="bulb"),)
        return sc

    cam = Camera((0.5, 0.4, 0.02), (0.5, 0.5, 1.0), (0, 1, 0), 80, 24, 24)
    settings = Settings(patches=150, spp=1, discontinuities=False, tol=1e-10, camera=cam)
    b = solve_basis(scene(), settings)
    mix = {"lamp": 2.0, "bulb": 0.5}
    fresh = run(scaled_scene(scene(), mix), settings).image
    assert _rel_l1(relight(b, mix), fresh) < 1e-3
