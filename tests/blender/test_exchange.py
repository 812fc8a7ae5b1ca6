"""The add-on's standard-library half (blender/radiosity_bake/glb.py and solver.py),
without Blender: the scene file it writes is read by the solver's own glTF reader as
meant (names, units, materials, lamps), the solver's export is read back by name,
the progress lines parse, a job can be cancelled, and the extension zip is laid out
as Blender installs it. The add-on in real Blender: test_addon.py (slow)."""
import importlib.util
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "blender" / "radiosity_bake"


def _load(name):
    # the package's __init__ imports bpy: load the standard-library modules alone
    spec = importlib.util.spec_from_file_location(f"rb_{name}", PKG / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod                 # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


glb = _load("glb")
solver = _load("solver")

SQUARE = [0, 0, 0, 1, 0, 0, 1, 0, -1, 0, 0, -1]   # 1 m square in y = 0, front +y
SQUARE_TRIS = [0, 1, 2, 0, 2, 3]


def _scene(tmp_path, **lamp):
    parts = [{"name": glb.part_name(0), "positions": SQUARE, "indices": SQUARE_TRIS,
              "material": 0},
             {"name": glb.part_name(1), "positions": [x + (2.0 if i % 3 == 0 else 0.0)
                                                       for i, x in enumerate(SQUARE)],
              "indices": SQUARE_TRIS, "material": 1}]
    materials = [{"name": "m0 wall", "base": (0.5, 0.4, 0.3), "double_sided": True},
                 {"name": "m1 glow", "base": (0.0, 0.0, 0.0), "emission": (3.0, 6.0, 1.5),
                  "transmission": 0.25, "ior": 1.4}]
    lights = [{"name": "Lamp", "type": "point", "color": (1, 1, 1), "intensity": 10.0,
               "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.5, 2.0, -0.5, 1]},
              {"name": "Sun", "type": "directional", "color": (1, 0.5, 0.25),
               "intensity": 4.0, "matrix": [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0, 0, 0, 1]}]
    path = tmp_path / "scene.glb"
    glb.write_glb(path, parts, materials, (), lights)
    return path


def test_written_scene_reads_in_the_solver_by_part_name_with_units_kept(tmp_path):
    from radiosity.io.gltf import load_gltf
    from radiosity.lights import DirectionalLight, PointLight

    sc = load_gltf(_scene(tmp_path))
    names = [s.name for s in sc.surfaces]
    assert names == ["rb0", "rb1"]
    wall = sc.materials[sc.surfaces[0].material]
    glow = sc.materials[sc.surfaces[1].material]
    np.testing.assert_allclose(wall.diffuse, (0.5, 0.4, 0.3))
    np.testing.assert_allclose(glow.emission, (3.0, 6.0, 1.5))     # radiance, as given
    np.testing.assert_allclose(glow.transmission, (0, 0, 0))       # black pane: t x base
    assert sc.surfaces[0].two_sided and not sc.surfaces[1].two_sided
    point = next(lt for lt in sc.lights if isinstance(lt, PointLight))
    np.testing.assert_allclose(point.position, (0.5, 2.0, -0.5))
    np.testing.assert_allclose(point.intensity, (10, 10, 10))      # W/sr as written
    sun = next(lt for lt in sc.lights if isinstance(lt, DirectionalLight))
    np.testing.assert_allclose(sun.irradiance, (4, 2, 1))
    np.testing.assert_allclose(sun.direction, (0, -1, 0), atol=1e-12)   # down its -Z


@pytest.mark.slow
def test_solver_export_is_found_again_by_part_name_front_and_back(tmp_path):
    import radiosity

    path = _scene(tmp_path)
    result = radiosity.run(str(path), radiosity.Settings(patches=40))
    out = tmp_path / "lit.glb"
    radiosity.export(result, str(out))
    nodes, extras = glb.read_glb(out)
    assert {"rb0", "rb0 (back)", "rb1"} <= set(nodes)
    # the glowing square emits its radiance: the export's unclipped radiance holds it
    rad = np.array(nodes["rb1"]["_RADIANCE"]).reshape(-1, 3)
    np.testing.assert_allclose(rad, np.tile((3.0, 6.0, 1.5), (len(rad), 1)), rtol=1e-5)
    pos = np.array(nodes["rb0"]["POSITION"]).reshape(-1, 3)
    np.testing.assert_allclose(pos[:, 1], 0.0, atol=1e-6)          # the plane y = 0 kept
    assert len(nodes["rb0"]["indices"]) % 3 == 0 and max(nodes["rb0"]["indices"]) < len(pos)


def test_axis_conversion_round_trips_and_is_a_rotation():
    p = (1.0, 2.0, 3.0)
    assert glb.blender_to_yup(*p) == (1.0, 3.0, -2.0)               # Blender's up is +z
    assert glb.yup_to_blender(*glb.blender_to_yup(*p)) == p


@pytest.mark.parametrize("az, el", [(0.0, 30.0), (135.0, 40.0), (-60.0, 75.0)])
def test_sun_angles_invert_the_solvers_sun_direction(az, el):
    from radiosity.lights import sun_direction
    got = glb.sun_angles(sun_direction(az, el))
    assert got == pytest.approx((az, el), abs=1e-9)


def test_progress_lines_parse_into_a_stage_fraction_and_time_left():
    p = solver.Progress()
    solver.parse_line("5,036 patches: the form factors will take about 24 s", p)
    assert p.stage == "starting" and p.fraction == 0.0      # a plan line moves nothing
    solver.parse_line("form factors: 1536/5036 (31%), 6 s, about 13 s left", p)
    assert p.stage == "form factors" and p.seconds_left == 13.0
    assert p.fraction == pytest.approx(0.05 + 0.7 * 0.31)
    solver.parse_line('{"stage": "solve", "fraction": 0.5, "seconds_left": 2.5}', p)
    assert p.stage == "solve" and p.seconds_left == 2.5
    assert p.fraction == pytest.approx(0.85)
    before = p.fraction
    solver.parse_line("form factors: 10/5036 (0%), 1 s", p)            # never backwards
    assert p.fraction == before


def test_job_reads_lines_without_blocking_and_cancel_stops_it():
    code = "import time, sys\nprint('form factors: 1/2 (50%), 1 s, about 1 s left', flush=True)\ntime.sleep(60)"
    job = solver.Job([sys.executable, "-c", code])
    for _ in range(100):
        job.poll()
        if job.progress.stage == "form factors":
            break
        __import__("time").sleep(0.05)
    assert job.progress.stage == "form factors"
    assert job.poll() is False                               # still running: no wait
    job.cancel()
    assert job.poll() is True and job.returncode != 0 and job.cancelled


def test_failed_command_gives_its_error_line():
    job = solver.Job([sys.executable, "-c",
                      "import sys; print('error: --patches must be positive'); sys.exit(2)"])
    assert job.wait(0.02) == 2
    assert job.error_text() == "error: --patches must be positive"


def test_render_command_maps_presets_and_sky():
    argv = solver.render_command("radiosity", "s.glb", "o.glb", "p.png", quality="FINAL",
                                 sky=(0.1, 0.2, 0.3), method="hemicube")
    assert argv[:8] == ["radiosity", "render", "s.glb", "-o", "p.png", "--export", "o.glb",
                        "--width"]
    assert argv[argv.index("--patches") + 1] == solver.PRESETS["FINAL"][1]
    assert argv[argv.index("--sky") + 1] == "uniform:0.1,0.2,0.3"
    assert argv[argv.index("--method") + 1] == "hemicube"


@pytest.mark.slow
@pytest.mark.cli
def test_render_command_line_is_accepted_by_the_cli(tmp_path):
    """Every option the add-on passes exists: the command runs to the end."""
    path = _scene(tmp_path)
    exe = Path(sys.executable).with_name("radiosity")
    argv = solver.render_command(str(exe), str(path), str(tmp_path / "o.glb"),
                                 str(tmp_path / "p.png"), quality="DRAFT", json_progress=True)
    argv[argv.index("--patches") + 1] = "40"
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o.glb").is_file()



def test_extension_zip_has_the_manifest_on_top_and_bl_info(tmp_path):
    build = subprocess.run([sys.executable, str(ROOT / "blender" / "build_extension.py"),
                            "-o", str(tmp_path / "x.zip")], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    with zipfile.ZipFile(tmp_path / "x.zip") as z:
        names = z.namelist()
        manifest = z.read("blender_manifest.toml").decode()
        init = z.read("__init__.py").decode()
        texts = {n: z.read(n).decode() for n in names}
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert all("/" not in n for n in names)                 # flat: the package itself
    assert 'id = "radiosity_bake"' in manifest and 'type = "add-on"' in manifest
    assert "bl_info" in init
    # nothing inside Blender may import the solver or numpy-based libraries
    banned = re.compile(r"^\s*(import|from)\s+(radiosity|numpy|numba|embreex|llvmlite)\b", re.M)
    for name, text in texts.items():
        assert not banned.search(text), name


@pytest.mark.slow
@pytest.mark.cli
def test_the_cli_is_seen_to_support_json_progress():
    exe = str(Path(sys.executable).with_name("radiosity"))
    assert solver.supports_json_progress(exe)
    assert not solver.supports_json_progress(sys.executable + "-missing")
