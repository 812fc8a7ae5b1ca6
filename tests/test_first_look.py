"""Seeing a result without knowing the scene: auto exposure, `info`, and what a run reports."""

import math

import numpy as np
import pytest
from PIL import Image

from radiosity.raster.tonemap import AUTO_KEYS, auto_exposure, resolve_exposure

SMALL = ["--patches", "120", "--resolution", "32", "--width", "48", "--height", "48", "--spp",
         "1", "--quiet"]

_ROOM = """v 0 0 0\nv 4 0 0\nv 4 2.5 0\nv 0 2.5 0\nv 0 0 3\nv 4 0 3\nv 4 2.5 3\nv 0 2.5 3
v 1.5 2.49 1\nv 2.5 2.49 1\nv 2.5 2.49 2\nv 1.5 2.49 2
mtllib room.mtl\nusemtl wall
f 5 6 2 1\nf 3 7 8 4\nf 2 3 4 1\nf 8 7 6 5\nf 4 8 5 1\nf 6 7 3 2
"""
_LAMP = "usemtl light\ng lamp\nf 12 11 10 9\n"


def _room(tmp_path, emission=1.0, lamp=True, name="room"):
    """A closed room, walls facing in, without a camera; a ceiling lamp of radiance ``emission``."""
    (tmp_path / f"{name}.obj").write_text(_ROOM.replace("room.mtl", f"{name}.mtl")
                                          + (_LAMP if lamp else ""))
    (tmp_path / f"{name}.mtl").write_text(f"newmtl wall\nKd 0.6 0.5 0.4\nnewmtl light\nKd 0 0 0\n"
                                          f"Ke {emission} {emission} {emission}\n")
    return tmp_path / f"{name}.obj"


def _invoke(*args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    return CliRunner().invoke(app, [str(a) for a in args])


def _summary(stderr):
    return [ln for ln in stderr.splitlines() if ln.startswith("wrote ")][-1]


def _pixels(path):
    return np.asarray(Image.open(path), dtype=np.int64)


# ----------------------------------------------------------------- auto exposure

def test_auto_exposure_brings_a_uniform_image_to_the_key():
    for method, key in AUTO_KEYS.items():
        img = np.full((4, 5, 3), 0.37)
        assert auto_exposure(img, method) == pytest.approx(math.log2(key / 0.37))


def test_auto_exposure_is_the_log_average_and_ignores_black_background():
    img = np.zeros((2, 2, 3))
    img[0, 0], img[0, 1] = 0.01, 1.0                   # geometric mean 0.1; the rest unlit
    assert auto_exposure(img) == pytest.approx(math.log2(AUTO_KEYS["clamp"] / 0.1))
    assert auto_exposure(np.zeros((3, 3, 3))) == 0.0


def test_auto_exposure_of_a_scaled_image_differs_by_the_scale_in_stops():
    rng = np.random.default_rng(1)
    img = rng.random((16, 16, 3)) ** 4
    assert auto_exposure(100 * img) == pytest.approx(auto_exposure(img) - math.log2(100))


def test_a_given_exposure_wins_over_the_scene_and_the_meter():
    img = np.full((2, 2, 3), 0.01)
    assert resolve_exposure(img, 1.5, "clamp", preset=0.0) == (1.5, "given")
    assert resolve_exposure(img, None, "clamp", preset=0.0) == (0.0, "the scene's")
    stops, whose = resolve_exposure(img, "auto", "clamp", preset=0.0)
    assert whose == "auto" and stops == pytest.approx(math.log2(AUTO_KEYS["clamp"] / 0.01))


def test_a_room_lit_100_times_brighter_gives_the_same_png_under_auto_exposure(tmp_path):
    outs = []
    for k, emission in enumerate((1.0, 100.0)):
        scene = _room(tmp_path, emission, name=f"room{k}")
        out = tmp_path / f"r{k}.png"
        r = _invoke("render", scene, "-o", out, *SMALL)
        assert r.exit_code == 0, r.stderr
        assert "(auto)" in _summary(r.stderr)
        outs.append(_pixels(out))
    # the solve is linear in the emission; float rounding may move a dithered level by one
    assert np.abs(outs[0] - outs[1]).max() <= 1
    assert outs[0].mean() > 20                          # not black


def test_an_explicit_exposure_turns_auto_exposure_off(tmp_path):
    scene = _room(tmp_path)
    r = _invoke("render", scene, "-o", tmp_path / "auto.png", *SMALL)
    auto = float(_summary(r.stderr).split("exposure ")[1].split()[0])
    r = _invoke("render", scene, "-o", tmp_path / "given.png", *SMALL, "--exposure", "0")
    assert r.exit_code == 0 and "exposure +0.00 stops (given)" in _summary(r.stderr)
    # the lamp is dim (radiance 1): 0 stops is darker than the metered exposure
    assert auto > 1 and _pixels(tmp_path / "given.png").mean() < _pixels(tmp_path / "auto.png").mean()


def test_a_built_in_scene_is_shown_at_its_own_exposure_unless_asked(tmp_path):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *SMALL)
    assert "exposure +0.00 stops (the scene's)" in _summary(r.stderr)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "b.png", *SMALL, "--exposure", "auto")
    assert "(auto)" in _summary(r.stderr)


def test_an_exr_output_stays_linear_and_names_no_exposure(tmp_path):
    pytest.importorskip("OpenEXR")
    r = _invoke("render", _room(tmp_path), "-o", tmp_path / "a.exr", *SMALL)
    assert r.exit_code == 0, r.stderr
    assert "exposure" not in _summary(r.stderr)


# ----------------------------------------------------------------- what a run says

def test_a_scene_without_emitters_is_warned_about_before_the_solve(tmp_path, monkeypatch):
    import radiosity.formfactors as ff

    seen = []
    real = ff.form_factors

    def spy(*a, **k):
        seen.append("form factors")
        return real(*a, **k)

    monkeypatch.setattr(ff, "form_factors", spy)
    r = _invoke("render", _room(tmp_path, lamp=False), "-o", tmp_path / "a.png", *SMALL)
    assert r.exit_code == 0
    (line,) = [ln for ln in r.stderr.splitlines() if "no emitter" in ln]
    assert line.startswith("warning:") and seen == ["form factors"]


def test_a_converged_progressive_run_reports_the_unshot_energy_below_its_tolerance(tmp_path):
    r = _invoke("render", _room(tmp_path), "-o", tmp_path / "a.png", *SMALL,
                "--solver", "progressive")
    line = _summary(r.stderr)
    value = float(line.split("unshot energy ")[1].split()[0])
    assert "<= tol 0.0001" in line and value <= 1e-4


def test_info_gives_each_emitter_its_power_pi_l_a_and_names_the_chosen_camera(tmp_path):
    r = _invoke("info", _room(tmp_path, emission=2.0))
    assert r.exit_code == 0, r.stderr
    text = " ".join(r.stdout.split())
    power = math.pi * 2.0 * 1.0                         # the lamp is 1 x 1
    assert f"({power:.4g}, {power:.4g}, {power:.4g})" in text
    assert "camera: chosen (none in the file): from inside" in text


def test_info_warns_of_a_scene_without_emitters(tmp_path):
    r = _invoke("info", _room(tmp_path, lamp=False))
    assert r.exit_code == 0
    assert any(ln.startswith("warning: the scene has no emitter") for ln in r.stderr.splitlines())


def test_info_says_a_built_in_scene_uses_its_own_camera():
    r = _invoke("info", "cornell-box")
    assert "camera: the scene's" in " ".join(r.stdout.split())


def test_log_progress_is_silent_for_short_stages_and_estimates_the_time_left(capsys):
    from radiosity.cli.app import _LogProgress

    now = [0.0]
    log = _LogProgress(period=5.0, clock=lambda: now[0])
    log("form_factors", total=100)
    now[0] = 4.0
    log("form_factors", advance=40)
    assert capsys.readouterr().err == ""               # under the period: nothing
    now[0] = 6.0
    log("form_factors", advance=20)                    # 60% in 6 s: 4 s to go
    err = capsys.readouterr().err
    assert err.startswith("form factors: 60/100 (60%), 6 s") and "about 4 s left" in err


def test_log_progress_extrapolates_a_geometrically_falling_measure_to_the_tolerance(capsys):
    from radiosity.cli.app import _LogProgress

    class State:
        def __init__(self, k, r):
            self.iteration, self.residual = k, r

    now = [0.0]
    log = _LogProgress(period=5.0, clock=lambda: now[0])
    log("solve", total=None)
    log.solve_state(State(1, 1e-2), 1e-6)
    now[0] = 6.0
    log.solve_state(State(7, 1e-3), 1e-6)              # a decade in 6 s: 3 more decades, 18 s
    err = capsys.readouterr().err
    assert "change per sweep 1.00e-03 (tol 1e-06)" in err and "about 18 s left" in err


class _Plans:
    def __init__(self):
        self.lines = []

    def plan(self, text):
        self.lines.append(text)

    def __call__(self, stage, total=None, advance=None):
        pass


def test_a_long_run_announces_its_timed_form_factor_cost_before_it_starts(monkeypatch):
    import radiosity
    from radiosity.pipeline import runner as pipeline

    monkeypatch.setattr(pipeline, "ANNOUNCE_SECONDS", 0.0)
    monkeypatch.setattr(pipeline, "ANNOUNCE_MIN_PATCHES", 2)
    plans = _Plans()
    result = pipeline.solve_scene(radiosity.load("cornell-box"), radiosity.Settings(patches=300),
                                  progress=plans)
    assert len(plans.lines) == 1
    n = result.mesh.n_patches
    assert f"{n:,} patches" in plans.lines[0] and "MB" in plans.lines[0]
    seconds = float(plans.lines[0].split("about ")[1].split(" s")[0])
    # the estimate extrapolates a timed sample: it is of the order of the real stage
    assert seconds <= 10 * max(result.timings["form_factors"], 0.5)


def test_a_short_run_announces_nothing():
    import radiosity
    from radiosity.pipeline import runner as pipeline

    plans = _Plans()
    pipeline.solve_scene(radiosity.load("cornell-box"), radiosity.Settings(patches=300),
                         progress=plans)
    assert plans.lines == []


def test_a_small_run_runs_each_hemicube_once(monkeypatch):
    # the cost estimate timed 16 + 2 sample hemicubes on top of the stage's own: a third
    # of the form factor work of the 50-patch box, for an announcement it could never make
    import radiosity
    from radiosity.formfactors import HemicubeRows
    from radiosity.pipeline import runner as pipeline

    rows = []
    original = HemicubeRows.rows_dense
    monkeypatch.setattr(HemicubeRows, "rows_dense",
                        lambda self, senders: rows.append(len(senders)) or original(self, senders))
    result = pipeline.solve_scene(radiosity.load("cornell-box"),
                                  radiosity.Settings(patches=50, resolution=32), progress=_Plans())
    assert sum(rows) == result.mesh.n_patches
