"""The command line as a new user meets it: real processes, exit codes, stderr."""

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

FAST = ["--patches", "120", "--resolution", "32", "--width", "48", "--height", "48", "--spp", "1",
        "--quiet"]


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "radiosity", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def _one_clean_error(p, code=1):
    """One ``error:`` line, no traceback; exit 1 (a failure) or 2 (a usage error)."""
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, p.stderr
    return lines[0]


@pytest.mark.cli
def test_version_and_help():
    p = run("--version")
    assert p.returncode == 0 and p.stdout.startswith("radiosity ")
    for cmd in ("render", "info", "viewfactors"):
        p = run(cmd, "--help")
        assert p.returncode == 0 and "Usage" in p.stdout


@pytest.mark.cli
def test_usage_error_exits_2():
    assert run("render").returncode == 2                       # no scene, no output
    assert run("render", "cornell-box", "-o", "x.png", "--patches", "many").returncode == 2
    assert run("render", "cornell-box", "-o", "x.png", "--look-at", "1,2").returncode == 2


@pytest.mark.slow
@pytest.mark.cli
def test_render_cornell_png_and_stats(tmp_path):
    out, stats = tmp_path / "box.png", tmp_path / "stats.json"
    p = run("render", "cornell-box", "-o", out, "--stats", stats, *FAST)
    assert p.returncode == 0, p.stderr
    img = np.asarray(Image.open(out).convert("RGB"), dtype=float)
    assert img.shape == (48, 48, 3)
    # red wall on the left, green on the right
    left, right = img[16:32, :6].mean(axis=(0, 1)), img[16:32, -6:].mean(axis=(0, 1))
    assert left[0] > 2 * left[1] and right[1] > 1.3 * right[0] and right[1] > 1.3 * right[2]
    s = json.loads(stats.read_text())
    assert s["patches"] > 80 and s["elements"] >= s["patches"]
    assert set(s["surfaces"]) >= {"floor", "light", "left_wall", "short_block"}
    assert s["surfaces"]["light"]["radiance"][0] > 17.0        # emits 17 and reflects a little


@pytest.mark.cli
def test_info(tmp_path):
    p = run("info", "cornell-box", "--patches", "200")
    assert p.returncode == 0, p.stderr
    assert "tall_block" in p.stdout and "emitters: light" in p.stdout
    # the default light groups (one per emitting material and light), and the length unit
    assert "light groups (render --save-result, relight, design): light\n" in p.stdout
    assert "units: mm (photometric outputs in lux and cd/m^2 need metres)" in p.stdout


@pytest.mark.slow
@pytest.mark.cli
def test_viewfactors_json_and_csv(tmp_path):
    js, cs = tmp_path / "F.json", tmp_path / "F.csv"
    p = run("viewfactors", "cornell-box", "-o", js, "--patches", "150", "--resolution", "32", "-q")
    assert p.returncode == 0, p.stderr
    d = json.loads(js.read_text())
    F = np.array(d["F"])
    assert F.shape == (len(d["surfaces"]),) * 2
    assert np.all(F.sum(axis=1) <= 1 + 1e-5)
    A = np.array(d["areas"])
    # reciprocity of the aggregate holds approximately even for the hemicube
    i, j = d["surfaces"].index("floor"), d["surfaces"].index("ceiling")
    assert A[i] * F[i, j] == pytest.approx(A[j] * F[j, i], rel=0.1)
    p = run("viewfactors", "cornell-box", "-o", cs, "--patches", "150", "--resolution", "32", "-q")
    assert p.returncode == 0, p.stderr
    _same_as_csv(d, cs)


def _same_as_csv(d, path):
    """The CSV holds what the JSON holds: names, areas and F, exactly."""
    import csv
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0][:2] == ["from \\ to", "area"] and rows[0][2:] == d["surfaces"]
    assert [r[0] for r in rows[1:]] == d["surfaces"]
    assert [float(r[1]) for r in rows[1:]] == d["areas"]
    assert [[float(x) for x in r[2:]] for r in rows[1:]] == d["F"]


@pytest.mark.slow
@pytest.mark.cli
def test_viewfactors_without_suffix_writes_both(tmp_path):
    stem = tmp_path / "F"
    p = run("viewfactors", "cornell-box", "-o", stem, "--patches", "150", "--resolution", "32", "-q")
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["F.csv", "F.json"]
    _same_as_csv(json.loads((tmp_path / "F.json").read_text()), tmp_path / "F.csv")
    line = _one_clean_error(run("viewfactors", "cornell-box", "-o", tmp_path / "F.txt", "-q"))
    assert "unsupported" in line


BAD_OBJ = {
    "garbage.obj": "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n",
    "range.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n",
    "nan.obj": "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
    "inf.obj": "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n",
    "empty.obj": "# nothing here\n",
    "negative_kd.obj": "mtllib kd.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl b\nf 1 2 3\n",
}


@pytest.mark.cli
@pytest.mark.parametrize("name", sorted(BAD_OBJ))
def test_bad_obj_one_clean_error(tmp_path, name):
    (tmp_path / "kd.mtl").write_text("newmtl b\nKd -0.1 0.5 0.5\n")
    path = tmp_path / name
    path.write_text(BAD_OBJ[name])
    out = tmp_path / "out.png"
    out.write_bytes(b"earlier output")
    line = _one_clean_error(run("render", path, "-o", out, *FAST))
    assert len(line) < 300
    assert out.read_bytes() == b"earlier output"          # a failed run keeps it


@pytest.mark.slow
@pytest.mark.cli
def test_bad_paths_and_types(tmp_path):
    _one_clean_error(run("render", tmp_path / "missing.obj", "-o", tmp_path / "a.png"))
    (tmp_path / "scene.stl").write_text("solid x\nendsolid x\n")
    line = _one_clean_error(run("render", tmp_path / "scene.stl", "-o", tmp_path / "a.png"))
    assert "unsupported" in line
    _one_clean_error(run("render", "cornell-box", "-o", tmp_path / "a.bmp"))
    _one_clean_error(run("render", "no-such-builtin", "-o", tmp_path / "a.png"))
    # an output in a missing directory is a usage error, refused before the scene is read
    _one_clean_error(run("render", "cornell-box", "-o", tmp_path / "nodir" / "a.png", *FAST), 2)


@pytest.mark.cli
def test_broken_gltf(tmp_path):
    (tmp_path / "broken.gltf").write_text('{"asset": {"version": "2.0"}, "meshes": [')
    _one_clean_error(run("render", tmp_path / "broken.gltf", "-o", tmp_path / "a.png"))
    (tmp_path / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\xff")
    _one_clean_error(run("render", tmp_path / "broken.glb", "-o", tmp_path / "a.png"))


@pytest.mark.cli
def test_zero_area_faces_dropped_with_a_count(tmp_path):
    obj = tmp_path / "degenerate.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
                   "o floor\nf 1 2 3\no bad\nf 1 2 4\nf 1 4 2\n")
    p = run("info", obj)
    assert p.returncode == 0, p.stderr
    assert "dropped 2 zero-area faces" in p.stderr


def _means(folder):
    return [np.asarray(Image.open(f).convert("RGB"), dtype=float).mean()
            for f in sorted(folder.glob("frame_*.png"))]


@pytest.mark.slow
@pytest.mark.cli
@pytest.mark.parametrize("solver", ["progressive", "shooting", "gauss-seidel"])
def test_progress_frames_brighten_to_the_final_image(tmp_path, solver):
    out, frames = tmp_path / "final.png", tmp_path / "frames"
    p = run("render", "cornell-box", "-o", out, "--solver", solver,
            "--progress-frames", frames, *FAST)
    assert p.returncode == 0, p.stderr
    means = _means(frames)
    assert len(means) >= 4
    assert means[0] < 0.8 * means[-1]                          # starts dark
    solve = means[:-1]                                         # the solve's frames
    assert all(b >= a - 0.5 for a, b in zip(solve, solve[1:]))  # brighten
    # and the last is the rendered image (direct light per pixel, not the mesh's)
    assert abs(means[-1] - solve[-1]) < 1.5
    last = sorted(frames.glob("frame_*.png"))[-1]
    np.testing.assert_array_equal(np.asarray(Image.open(last)), np.asarray(Image.open(out)))


@pytest.mark.slow
@pytest.mark.cli
def test_ambient_frames_start_brighter(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for folder, extra in ((a, []), (b, ["--ambient"])):
        p = run("render", "cornell-box", "-o", tmp_path / "x.png", "--solver", "progressive",
                "--progress-frames", folder, *FAST, *extra)
        assert p.returncode == 0, p.stderr
    plain, amb = _means(a), _means(b)
    assert amb[0] > plain[0] + 5
    assert amb[-1] == pytest.approx(plain[-1], abs=0.01)


@pytest.mark.slow
@pytest.mark.cli
def test_export_glb_and_refuse_bad_export_before_solving(tmp_path):
    glb = tmp_path / "box.glb"
    p = run("render", "cornell-box", "-o", tmp_path / "a.png", "--export", glb, *FAST)
    assert p.returncode == 0, p.stderr
    assert glb.read_bytes()[:4] == b"glTF"
    p = run("info", glb)
    assert p.returncode == 0 and "left_wall" in p.stdout
    line = _one_clean_error(run("render", "cornell-box", "-o", tmp_path / "b.png",
                                "--export", tmp_path / "box.fbx", *FAST))
    assert "fbx" in line
    assert not (tmp_path / "b.png").exists()


@pytest.mark.cli
def test_view_refuses_missing_model(tmp_path):
    _one_clean_error(run("view", tmp_path / "none.glb", "--no-browser"))


@pytest.mark.slow
@pytest.mark.cli
def test_lightmap_export(tmp_path):
    glb = tmp_path / "box.glb"
    p = run("render", "cornell-box", "-o", tmp_path / "a.png", "--export", glb, "--lightmap",
            "--lightmap-resolution", "128", *FAST)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "box_lightmap.exr").stat().st_size > 0
    atlas = np.asarray(Image.open(tmp_path / "box_lightmap.png").convert("RGB"))
    assert atlas.shape == (128, 128, 3) and atlas.max() > 50
    _one_clean_error(run("render", "cornell-box", "-o", tmp_path / "b.png", "--lightmap", *FAST), 2)


@pytest.mark.slow
@pytest.mark.cli
def test_matrix_free_progressive_runs(tmp_path):
    stats = tmp_path / "s.json"
    p = run("render", "cornell-box", "-o", tmp_path / "x.png", "--solver", "shooting",
            "--matrix-free", "--stats", stats, *FAST)
    assert p.returncode == 0, p.stderr
    s = json.loads(stats.read_text())
    assert s["solver"] == "progressive"                            # the alias, made canonical
    assert s["form_factors"]["matrix_free"] and "nonzeros" not in s["form_factors"]
    assert s["surfaces"]["floor"]["radiance"][0] > 0.05
    # matrix-free needs the progressive solver: Settings refuses it, a usage error
    line = _one_clean_error(run("render", "cornell-box", "-o", tmp_path / "y.png", "--matrix-free",
                                *FAST), 2)
    assert "matrix_free" in line and "progressive" in line


# ------------------------------------------------------------------ refused before any work
# In-process (typer's runner): the scene loader, the mesher and the pipeline are
# tripwires, so a refusal that came after reading or meshing the scene fails.

def _invoke(*args):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    return CliRunner().invoke(app, [str(a) for a in args])


def _plain(text):
    """Text of a rich error panel as one line: no box drawing, single spaces."""
    return " ".join(text.replace("│", " ").replace("╭", " ").replace("╰", " ").split())


# (arguments after `render cornell-box`, words of the message); {d} is the test's folder
PARSER_REFUSES = [
    (["--solver", "bogus"], "Invalid value for '--solver': Value error, 'bogus' is not one of"),
    (["--tonemap", "bogus"], "Invalid value for '--tonemap'"),
    (["--interpolation", "bogus"], "Invalid value for '--interpolation'"),
    (["--reciprocity", "bogus"], "Invalid value for '--reciprocity'"),
    (["--method", "bogus"], "Invalid value for '--method'"),
    (["--adaptive", "q"], "Invalid value for '--adaptive'"),
    (["--spp", "0"], "Invalid value for '--spp'"),
    (["--resolution", "0"], "Invalid value for '--resolution'"),
    (["--tol", "-1"], "Invalid value for '--tol'"),
    (["--max-iterations", "-1"], "Invalid value for '--max-iterations'"),
    (["--exposure", "1e6"], "Invalid value for '--exposure'"),
    (["--export-exposure", "-100"], "Invalid value for '--export-exposure'"),
    (["--width", "0"], "Invalid value for '--width'"),
    (["--up", "0,0"], "expected three numbers"),
]

SETTINGS_REFUSE = [
    (["--up", "0,0,0"], "camera up vector must not be zero"),
    (["--fov", "180"], "field of view must lie in (0, 180)"),
    (["--camera-position", "1,2,3", "--look-at", "1,2,3"], "position and look-at point coincide"),
    (["--resolution", "33"], "hemicube resolution must be an even number >= 2, got 33"),
    (["--tol", "inf"], "tol must be a finite number"),
    (["--max-edge", "0"], "maximum edge length must be positive"),
    (["--max-edge", "0.5", "--patches", "10"], "not both"),
    (["--matrix-free"], "matrix_free needs solver 'progressive'"),
    (["--adaptive", "r", "--discontinuities"], "adaptive 'r' re-grids the surfaces"),
    (["--export", "{d}/missing_dir/x.glb"], "--export {d}/missing_dir/x.glb: the directory"),
    (["--stats", "{d}/missing_dir/s.json"], "--stats {d}/missing_dir/s.json: the directory"),
    (["--stats", "{d}/a.png"], "the same file as -o/--output"),
    (["--two-sided", "white,,red"], "two_sided: an empty material name"),
    (["--two-sided", ""], "two_sided: an empty material name"),
    (["--export", "{d}/a.glb", "--lightmap", "--stats", "{d}/a_lightmap.png"], "the same file"),
    (["--progress-frames", "{d}/a.png"], "--progress-frames {d}/a.png: the same path as -o"),
    (["--export", "{d}/a.glb", "--lightmap", "--lightmap-resolution", "20000"],
     "--lightmap-resolution must be between 16 and 16384"),
    (["--lightmap"], "--lightmap needs --export"),
    (["--progress-frames", "{d}/a.txt"], "is not a directory"),
]


@pytest.mark.parametrize("extra, message", PARSER_REFUSES + SETTINGS_REFUSE,
                         ids=[" ".join(e) for e, _ in PARSER_REFUSES + SETTINGS_REFUSE])
def test_refused_before_reading_the_scene(tmp_path, tripwires, extra, message):
    (tmp_path / "a.txt").write_text("not a folder")
    before = sorted(tmp_path.rglob("*"))
    args = [a.format(d=tmp_path) for a in extra]
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *args, "--quiet")
    assert r.exit_code == 2, (r.exit_code, r.stderr, r.exception)
    assert "Traceback" not in r.stderr and "reached" not in r.stderr
    assert message.format(d=tmp_path) in _plain(r.stderr), r.stderr
    if (extra, message) in SETTINGS_REFUSE:
        assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
    assert sorted(tmp_path.rglob("*")) == before                   # nothing written


def test_image_in_a_missing_directory_is_refused_first(tmp_path, tripwires):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "nodir" / "a.png",
                "--stats", tmp_path / "s.json", "--export", tmp_path / "a.glb")
    assert r.exit_code == 2 and "the directory" in r.stderr and "does not exist" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_refusal_is_the_python_api_message(tripwires, tmp_path):
    from radiosity.errors import RadiosityError
    from radiosity.pipeline.runner import Settings

    for extra, kwargs in ((["--resolution", "33"], dict(resolution=33)),
                          (["--matrix-free", "--solver", "jacobi"],
                           dict(matrix_free=True, solver="jacobi")),
                          (["--max-edge", "0.5", "--patches", "10"], dict(max_edge=0.5, patches=10))):
        with pytest.raises(RadiosityError) as e:
            Settings(**kwargs)
        r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *extra)
        assert r.exit_code == 2 and r.stderr == f"error: {e.value}\n"


def test_up_parallel_to_the_scenes_view_is_refused_before_meshing(tmp_path, monkeypatch):
    import radiosity.meshing
    import radiosity.pipeline.runner

    def reached(*a, **k):
        raise AssertionError("meshing was reached")

    monkeypatch.setattr(radiosity.meshing, "mesh_scene", reached)
    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", reached)
    # the Cornell box camera's up is +y: looking straight up makes them parallel
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png",
                "--camera-position", "278,100,279", "--look-at", "278,500,279")
    assert r.exit_code == 2 and r.stderr == "error: camera up vector is parallel to the view direction\n"
    assert list(tmp_path.iterdir()) == []


def _settings_the_cli_runs(monkeypatch, *args):
    """The Settings `render` hands the pipeline (which is stopped there)."""
    import radiosity.pipeline.runner

    got = []

    def stop(scene, settings, progress=None):
        got.append(settings)
        raise KeyboardInterrupt

    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", stop)
    _invoke("render", "cornell-box", "-o", "unused.png", *args)
    assert len(got) == 1
    return got[0]


def test_cli_aliases_reach_the_pipeline_canonical(monkeypatch):
    s = _settings_the_cli_runs(monkeypatch, "--solver", "shooting", "--matrix-free",
                               "--exposure", "-3", "--tonemap", "aces", "--fov", "50")
    assert s.solve.solver == "progressive" and s.form_factors.matrix_free
    assert s.render.exposure == -3.0 and s.render.tonemap == "aces"
    assert s.render.camera.fov == 50.0 and s.render.camera.width == 256
    assert _settings_the_cli_runs(monkeypatch, "--solver", "GS").solve.solver == "gauss-seidel"


def test_cli_choices_are_the_registries():
    from radiosity import formfactors, solvers
    from radiosity.cli import app as cli
    from radiosity.pipeline.options import interpolations
    from radiosity.raster.tonemap import TONEMAPS

    names = lambda choice: {m.value for m in choice}               # noqa: E731
    assert names(cli.MethodChoice) == set(formfactors.METHODS)
    assert names(cli.SolverChoice) == set(solvers.METHODS) | set(solvers.ALIASES)
    assert names(cli.TonemapChoice) == set(TONEMAPS)
    assert names(cli.InterpolationChoice) == set(interpolations())


@pytest.mark.slow
@pytest.mark.cli
def test_refusals_as_a_real_process(tmp_path):
    """The installed command: exit 2, one line, nothing written (no scene is read)."""
    for extra, words in ((["--up", "0,0,0"], "up vector must not be zero"),
                         (["--export", tmp_path / "missing_dir" / "x.glb"], "does not exist")):
        p = run("render", "cornell-box", "-o", tmp_path / "a.png", *extra)
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and words in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []
    p = run("info", "cornell-box", "--patches", "10", "--max-edge", "0.5")
    assert p.returncode == 2 and "not both" in p.stderr
    p = run("viewfactors", "cornell-box", "-o", tmp_path / "nodir" / "F.json", "--resolution", "33")
    assert p.returncode == 2 and "resolution" in p.stderr and "\n" not in p.stderr.strip()


# --- outputs onto the input, warnings, interrupts, memory, scale ------------------------

DATA = __import__("pathlib").Path(__file__).parent / "data"
SMALL = ["--patches", "120", "--resolution", "32", "--width", "48", "--height", "48", "--spp",
         "1", "--quiet"]


def _cornell_obj(folder, *, scale=1.0, reverse=False, emitter=True, name="box.obj"):
    """The Cornell box OBJ, scaled, with its faces turned around, or without its light."""
    lines = []
    for line in (DATA / "cornell_box.obj").read_text().splitlines():
        if line.startswith("v ") and scale != 1.0:
            line = "v " + " ".join(repr(float(x) * scale) for x in line.split()[1:])
        elif line.startswith("f ") and reverse:
            line = "f " + " ".join(reversed(line.split()[1:]))
        elif line == "usemtl light" and not emitter:
            line = "usemtl white"
        lines.append(line)
    (folder / "cornell_box.mtl").write_text((DATA / "cornell_box.mtl").read_text())
    path = folder / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _warnings(stderr):
    return [ln for ln in stderr.splitlines() if ln.startswith("warning:")]


def test_an_output_onto_the_input_scene_is_refused_before_reading_it(tmp_path, tripwires):
    import shutil

    scene = tmp_path / "scene.glb"
    shutil.copy(DATA / "cornell_box.glb", scene)
    before = scene.read_bytes()
    (tmp_path / "link.glb").symlink_to(scene)
    (tmp_path / "sub").mkdir()
    for extra in (["--export", scene], ["--export", tmp_path / "link.glb"],
                  ["--export", tmp_path / "sub" / ".." / "scene.glb"], ["--stats", scene]):
        r = _invoke("render", scene, "-o", tmp_path / "a.png", *extra)
        assert r.exit_code == 2, (r.stderr, r.exception)
        assert r.stderr.count("\n") == 1 and "is the input scene" in r.stderr, r.stderr
    # a hard link is the same file too; viewfactors and an image output as well
    os_link = __import__("os").link
    os_link(scene, tmp_path / "hard.json")
    r = _invoke("viewfactors", scene, "-o", tmp_path / "hard.json")
    assert r.exit_code == 2 and "is the input scene" in r.stderr, r.stderr
    (tmp_path / "scene.png").symlink_to(scene)
    r = _invoke("render", scene, "-o", tmp_path / "scene.png")
    assert r.exit_code == 2 and "is the input scene" in r.stderr, r.stderr
    assert scene.read_bytes() == before
    assert not (tmp_path / "a.png").exists()


def test_allow_outside_files_reaches_the_loader_only_when_given(monkeypatch, tmp_path):
    import radiosity.io
    from radiosity.errors import RadiosityError

    got = []

    def load(scene, **kwargs):
        got.append(kwargs)
        raise RadiosityError("stop here")

    monkeypatch.setattr(radiosity.io, "load_scene", load)
    for cmd, extra in (("render", ["-o", tmp_path / "a.png"]), ("info", []),
                       ("viewfactors", ["-o", tmp_path / "F.json"])):
        for flag in ([], ["--allow-outside-files"]):
            r = _invoke(cmd, "cornell-box", *extra, *flag)
            assert r.exit_code == 1 and r.stderr == "error: stop here\n", r.stderr
    assert got == [{"allow_outside_files": False}, {"allow_outside_files": True}] * 3


def test_a_scene_without_an_emitter_warns_the_image_is_black(tmp_path):
    r = _invoke("render", _cornell_obj(tmp_path, emitter=False), "-o", tmp_path / "a.png",
                *SMALL)
    assert r.exit_code == 0, r.stderr
    assert _warnings(r.stderr) == [
        "warning: the scene has no emitter (no material emits light): the image will be black"]


def test_faces_turned_away_from_the_camera_warn_of_reversed_normals(tmp_path):
    r = _invoke("render", _cornell_obj(tmp_path, reverse=True), "-o", tmp_path / "a.png",
                *SMALL)
    assert r.exit_code == 0, r.stderr
    (line,) = _warnings(r.stderr)
    assert "of the visible surfaces face away from the camera: are the normals reversed?" in line
    # the right way round: no warning at all
    r = _invoke("render", _cornell_obj(tmp_path, name="ok.obj"), "-o", tmp_path / "b.png",
                *SMALL)
    assert r.exit_code == 0 and _warnings(r.stderr) == [], r.stderr


def test_a_solve_cut_short_by_max_iterations_warns_and_says_not_converged_on_its_own_measure(
        tmp_path):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *SMALL, "--max-iterations", "1")
    assert r.exit_code == 0, r.stderr
    (line,) = _warnings(r.stderr)
    head = ("warning: the solve stopped before converging, after 1 iteration "
            "(the limit, --max-iterations): change per sweep ")
    assert line.startswith(head) and "above the tolerance 1e-06" in line
    # the value named is the measure the solver compared with the tolerance
    assert float(line[len(head):].split()[0]) > 1e-6
    summary = [x for x in r.stderr.splitlines() if x.startswith("wrote ")][0]
    assert ", not converged (tol 1e-06)" in summary and "change per sweep" in summary


def _interrupt_the_solve(monkeypatch):
    """The solver's callback raises KeyboardInterrupt at the second sweep, as Ctrl-C would."""
    import radiosity.solvers

    real = radiosity.solvers.solve

    def solve(*args, callback=None, **kwargs):
        def ctrl_c(state):
            if state.iteration >= 2:
                raise KeyboardInterrupt
            return True
        return real(*args, callback=ctrl_c, **kwargs)

    monkeypatch.setattr(radiosity.solvers, "solve", solve)


def test_ctrl_c_in_the_solve_writes_the_partial_result_and_exits_130(tmp_path, monkeypatch):
    _interrupt_the_solve(monkeypatch)
    out, stats = tmp_path / "a.png", tmp_path / "s.json"
    r = _invoke("render", "cornell-box", "-o", out, "--stats", stats, *SMALL)
    assert r.exit_code == 130, (r.stderr, r.exception)
    assert out.is_file() and stats.is_file()
    (line,) = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert line == (f"error: interrupted (Ctrl-C) during the solve after 2 iterations; "
                    f"wrote the partial solution ({out}, {stats})")
    assert "Traceback" not in r.stderr


def test_ctrl_c_before_the_solve_exits_130_writing_nothing(tmp_path, monkeypatch):
    import radiosity.formfactors

    def ctrl_c(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(radiosity.formfactors, "form_factors", ctrl_c)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *SMALL)
    assert r.exit_code == 130 and r.stderr == "error: interrupted (Ctrl-C)\n", r.stderr
    assert list(tmp_path.iterdir()) == []


SIGTERM_IN_A_WRITE = """
import sys, time
import radiosity.io.atomic as atomic
from radiosity.cli.app import app

def slow_fsync(path):
    print("writing", flush=True)
    time.sleep(60)

atomic._fsync = slow_fsync
app(sys.argv[1:])
"""


@pytest.mark.cli
def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    import signal

    p = subprocess.Popen([sys.executable, "-c", SIGTERM_IN_A_WRITE, "render", "cornell-box",
                          "-o", tmp_path / "a.png", *SMALL], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline() == "writing\n"
        assert [f.name for f in tmp_path.iterdir()][0].startswith(".a.png.")   # mid-write
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 143 and err == "error: terminated (SIGTERM)\n", (p.returncode, err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target, extra, words", [
    ("radiosity.formfactors.form_factors", [], "out of memory computing the form factors of "
     "121 patches: use fewer patches (--patches, now 121), or --matrix-free with --solver "
     "progressive (no stored matrix)"),
    ("radiosity.raster.render_image", [], "out of memory rendering the 48x48 image at 1 "
     "samples per pixel: use a smaller --width/--height or fewer --spp"),
    ("radiosity.shading.lightmap.bake_lightmap", ["--export", "{d}/a.glb", "--lightmap",
                                                  "--lightmap-resolution", "64"],
     "out of memory baking the 64x64 lightmap: use a lower --lightmap-resolution"),
])
def test_out_of_memory_names_what_ran_out(tmp_path, monkeypatch, target, extra, words):
    import importlib

    module, name = target.rsplit(".", 1)

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(importlib.import_module(module), name, no_memory)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", *SMALL,
                *[a.format(d=tmp_path) for a in extra])
    assert r.exit_code == 1 and r.stderr == f"error: {words}\n", r.stderr


@pytest.mark.parametrize("scale", [1e-35, 1e35])
def test_a_scene_out_of_scale_is_refused_with_the_range_that_works(tmp_path, scale):
    scene = _cornell_obj(tmp_path, scale=scale)
    r = _invoke("render", scene, "-o", tmp_path / "a.png", *SMALL)
    assert r.exit_code == 1, r.stderr
    assert r.stderr.startswith(f"error: {scene}: the scene's scale is out of range: it spans ")
    assert r.stderr.endswith("scenes from 1e-30 to 1e+30 units across work: rescale the file\n")
    assert r.stderr.count("\n") == 1 and not (tmp_path / "a.png").exists()


def test_a_run_too_big_for_the_memory_is_refused_before_the_form_factors(tmp_path, monkeypatch):
    import radiosity.pipeline.budget
    import radiosity.formfactors

    def reached(*a, **k):
        raise AssertionError("form factors reached")

    monkeypatch.setattr(radiosity.formfactors, "form_factors", reached)
    monkeypatch.setattr(radiosity.pipeline.budget, "available_memory", lambda: 200 * 2 ** 20)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--patches", "6000",
                "--quiet")
    assert r.exit_code == 1 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("error: not enough memory: the run needs about ")
    assert "for the form factors of 60" in r.stderr and "200 MiB is available" in r.stderr
    assert "patches would fit (--patches), or --matrix-free with --solver progressive (no " \
        "stored matrix)" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_lightmap_too_big_for_the_memory_is_refused_before_reading_the_scene(
        tmp_path, tripwires, monkeypatch):
    import radiosity.pipeline.budget

    monkeypatch.setattr(radiosity.pipeline.budget, "available_memory", lambda: 2 ** 30)
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--export", tmp_path / "a.glb",
                "--lightmap", "--lightmap-resolution", "16384")
    assert r.exit_code == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "for the 16384x16384 lightmap), 1.0 GiB is available" in r.stderr
    assert "a --lightmap-resolution of 5168 or less would fit" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_viewfactors_checks_the_memory_and_names_what_ran_out(tmp_path, monkeypatch):
    import radiosity.pipeline.budget
    import radiosity.formfactors

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(radiosity.formfactors, "form_factors", no_memory)
    r = _invoke("viewfactors", "cornell-box", "-o", tmp_path / "F.json", "--patches", "120")
    assert r.exit_code == 1 and r.stderr == ("error: out of memory computing the form factors "
                                             "of 121 patches: use fewer patches (--patches)\n")
    monkeypatch.setattr(radiosity.pipeline.budget, "available_memory", lambda: 100 * 2 ** 20)
    r = _invoke("viewfactors", "cornell-box", "-o", tmp_path / "F.json", "--patches", "6000")
    assert r.exit_code == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "100 MiB is available; about " in r.stderr and "matrix-free" not in r.stderr
    assert r.stderr.endswith("patches would fit (--patches)\n")
    assert list(tmp_path.iterdir()) == []


# about 70 sweeps of 0.15 s each (the frames): seconds between the first frame and the end
SIGINT_AFTER_A_FRAME = ["--progress-frames", "{d}/frames", "--tol", "0", "--max-iterations",
                        "100000", "--solver", "jacobi", "--width", "400", "--height", "400",
                        "--spp", "4"]


@pytest.mark.slow
@pytest.mark.cli
def test_a_real_ctrl_c_in_the_solve_exits_130_with_the_partial_image(tmp_path):
    import signal
    import time

    out = tmp_path / "a.png"
    p = subprocess.Popen([sys.executable, "-m", "radiosity", "render", "cornell-box", "-o", out,
                          *SMALL, *[a.format(d=tmp_path) for a in SIGINT_AFTER_A_FRAME]],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "frames" / "frame_0001.png").exists():
            assert p.poll() is None and time.monotonic() < deadline, p.stderr and p.stderr.read()
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "Traceback" not in err and out.is_file()
    assert "error: interrupted (Ctrl-C) during the solve after " in err
    assert f"wrote the partial solution ({out})" in err
    assert not [f for f in tmp_path.rglob(".*") if f.is_file()]


@pytest.mark.slow
@pytest.mark.cli
def test_a_real_address_space_limit_refuses_a_run_that_would_not_fit(tmp_path):
    import resource

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (4 * 10 ** 9, resource.RLIM_INFINITY))

    p = subprocess.run([sys.executable, "-m", "radiosity", "render", "cornell-box", "-o",
                        tmp_path / "a.png", "--patches", "40000", "--quiet"],
                       capture_output=True, text=True, timeout=300, preexec_fn=cap)
    line = _one_clean_error(p)
    assert "for the form factors of 399" in line and " is available; about " in line
    assert list(tmp_path.iterdir()) == []


def test_an_exr_output_without_openexr_is_refused_before_the_scene_is_read(tmp_path, tripwires,
                                                                           monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "OpenEXR", None)             # import now fails
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.exr", "--quiet")
    assert r.exit_code == 1 and "OpenEXR" in r.stderr and "reached" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.cli
def test_builtin_office_size_is_checked(tmp_path):
    line = _one_clean_error(run("render", "office:0", "-o", tmp_path / "a.png"))
    assert "office:N" in line and "1 to 10000" in line
    p = run("info", "office:3", "--max-edge", "2")
    assert p.returncode == 0 and "office:3" in p.stdout, p.stderr


def _gltf_with_external_files(folder, *, buffer_name="cornell_box.bin", image_name="tex.png"):
    """The Cornell box glTF with its buffer under ``buffer_name`` and an image ``image_name``."""
    doc = json.loads((DATA / "cornell_box.gltf").read_text())
    doc["buffers"][0]["uri"] = buffer_name
    doc["images"] = [{"uri": image_name}]
    (folder / buffer_name).write_bytes((DATA / "cornell_box.bin").read_bytes())
    Image.new("RGB", (2, 2)).save(folder / image_name)
    scene = folder / "scene.gltf"
    scene.write_text(json.dumps(doc))
    return scene


def test_an_output_onto_a_file_the_scene_reads_is_refused_before_work(tmp_path, monkeypatch):
    import radiosity.meshing

    def reached(*a, **k):
        raise AssertionError("mesh_scene was reached")

    monkeypatch.setattr(radiosity.meshing, "mesh_scene", reached)
    scene = _gltf_with_external_files(tmp_path, buffer_name="buf.csv")
    obj = _cornell_obj(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "tex_link.png").symlink_to(tmp_path / "tex.png")
    cases = [
        ("render", scene, "-o", tmp_path / "tex.png"),                   # a glTF image
        ("render", scene, "-o", tmp_path / "tex_link.png"),              # ... through a link
        ("render", scene, "-o", tmp_path / "a.png", "--stats", tmp_path / "buf.csv"),
        ("render", scene, "-o", tmp_path / "a.png",
         "--stats", tmp_path / "sub" / ".." / "buf.csv"),                 # a glTF buffer
        ("viewfactors", scene, "-o", tmp_path / "buf.csv"),
        ("render", obj, "-o", tmp_path / "a.png", "--stats", tmp_path / "cornell_box.mtl"),
    ]
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for args in cases:
        r = _invoke(*args, "--quiet")
        assert r.exit_code == 2, (args, r.stderr, r.exception)
        assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
        assert "a file the input scene reads" in r.stderr and "reached" not in r.stderr, r.stderr
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before                                              # nothing written


def test_load_records_the_files_a_scene_reads(tmp_path):
    import radiosity

    scene = _gltf_with_external_files(tmp_path)
    files = radiosity.load(scene).source_files
    assert files[0] == scene.resolve()                          # the scene file first
    assert set(files[1:]) == {(tmp_path / "cornell_box.bin").resolve(),
                              (tmp_path / "tex.png").resolve()}
    obj = _cornell_obj(tmp_path)
    assert radiosity.load(obj).source_files == (obj.resolve(),
                                                (tmp_path / "cornell_box.mtl").resolve())
    assert radiosity.load("cornell-box").source_files == ()


def test_api_export_refuses_the_scenes_own_files(tmp_path):
    import radiosity
    from radiosity.pipeline.runner import Result

    scene = _gltf_with_external_files(tmp_path)
    stub = Result(radiosity.load(scene), None, None, None, None)   # refused before it is used
    before = (tmp_path / "cornell_box.bin").read_bytes()
    with pytest.raises(radiosity.RadiosityError, match="a file the input scene reads"):
        radiosity.export(stub, stats=tmp_path / "cornell_box.bin")
    with pytest.raises(radiosity.RadiosityError, match="is the input scene"):
        radiosity.export(stub, scene)
    assert (tmp_path / "cornell_box.bin").read_bytes() == before


def test_progress_frames_may_not_overwrite_a_scene_texture(tmp_path):
    scene = _gltf_with_external_files(tmp_path, image_name="frame_0000.png")
    before = (tmp_path / "frame_0000.png").read_bytes()
    r = _invoke("render", scene, "-o", tmp_path / "a.png", "--progress-frames", tmp_path,
                "--patches", "20", "--quiet")
    assert r.exit_code == 2, (r.stderr, r.exception)
    assert r.stderr.count("\n") == 1 and "its frames would overwrite" in r.stderr, r.stderr
    assert (tmp_path / "frame_0000.png").read_bytes() == before
    assert not (tmp_path / "a.png").exists()


def test_two_sided_lights_the_backs_and_names_them_in_stats_and_export(tmp_path):
    out, stats, glb = tmp_path / "a.png", tmp_path / "s.json", tmp_path / "a.glb"
    r = _invoke("render", "cornell-box", "-o", out, "--stats", stats, "--export", glb,
                "--two-sided", "white", "--patches", "60", "--resolution", "16", "--width", "8",
                "--height", "8", "--spp", "1", "--quiet")
    assert r.exit_code == 0, r.stderr
    surfaces = json.loads(stats.read_text())["surfaces"]
    assert {"floor (back)", "tall_block (back)"} <= set(surfaces)
    assert "red_wall (back)" not in surfaces and "left_wall (back)" not in surfaces
    assert surfaces["floor (back)"]["radiance"] == [0.0, 0.0, 0.0]     # it faces the void
    from radiosity.io.gltf import _split_glb
    doc = json.loads(_split_glb(glb.read_bytes(), "a.glb")[0])
    names = [n["name"] for n in doc["nodes"]]
    assert "floor" in names and "floor (back)" in names


def test_two_sided_naming_a_material_the_scene_lacks_exits_2(tmp_path):
    r = _invoke("render", "cornell-box", "-o", tmp_path / "a.png", "--two-sided", "marble",
                "--quiet")
    assert r.exit_code == 2 and r.stderr.startswith("error: two_sided names material 'marble'")
    assert "Traceback" not in r.stderr and not (tmp_path / "a.png").exists()


def test_info_reports_two_sided_surfaces_and_faces_facing_away():
    r = _invoke("info", "cornell-box", "--patches", "40", "--two-sided", "red")
    assert r.exit_code == 0, r.stderr
    text = _plain(r.stdout)
    assert "two-sided: left_wall" in text and "left_wall (back)" in text
    # the blocks' hidden sides turn away from the camera: at least one polygon each
    assert "facing away:" in text and "of 17 polygons from the camera" in text
