"""The add-on in real Blender, headless (slow; skipped where no Blender is found).

Blender is the ``bpy`` wheel in a venv of its own (``.ci/setup-blender`` makes
.bpy-venv; or $RADIOSITY_BPY_PYTHON names a Python that has bpy), or a ``blender``
executable (``$RADIOSITY_BLENDER`` or on PATH) run with ``-b --python-exit-code 1``.
It never imports the solver: the add-on runs the ``radiosity`` command beside this
test's Python.

The scene is built by script (scene_build.py: a room, a lamp, a sun through a
window, a texture, a linked duplicate, a collection instance, a Bevel modifier),
baked by the add-on, and compared with the Cycles reference stored in
data/cycles_reference.json (make_cycles_reference.py; 1024 samples a corner, 256 a
texel, two seeds).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
REFERENCE = HERE / "data" / "cycles_reference.json"


def blender_command():
    """argv prefix that runs a script in Blender's Python, or None. Cheap (no process
    started): collecting this file is part of the everyday loop."""
    py = os.environ.get("RADIOSITY_BPY_PYTHON")
    if py and Path(py).is_file():
        return [py]
    venv = ROOT / ".bpy-venv"
    if (venv / "bin" / "python").is_file() and list(venv.glob("lib/python3*/site-packages/bpy")):
        return [str(venv / "bin" / "python")]
    exe = os.environ.get("RADIOSITY_BLENDER") or shutil.which("blender")
    if exe:
        return [exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python"]
    return None


BLENDER = blender_command()
needs_blender = pytest.mark.skipif(BLENDER is None, reason="no Blender (bpy wheel or "
                                   "blender executable): .ci/setup-blender installs it")
pytestmark = [pytest.mark.slow, needs_blender]


def run_script(script, *args, env=None, timeout=1200):
    argv = [*BLENDER, str(script), "--", *map(str, args)]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, **(env or {})})
    return r


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bake")
    exe = Path(sys.executable).with_name("radiosity")
    out = tmp / "metrics.json"
    r = run_script(HERE / "run_bake.py", "--radiosity", exe, "--reference", REFERENCE,
                   "--out", out, "--work", tmp / "work", "--quality", "FINAL")
    assert out.is_file(), r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(out.read_text())


def test_every_baked_object_gets_its_light_attribute_lightmap_and_wired_material(baked):
    for name, rec in baked["objects"].items():
        assert rec["n_corners"] > 0, name
        assert rec["has_lightmap"] and rec["material_wired"], name
        assert rec["single_user"], name            # the linked duplicate got its own mesh


def test_an_object_shown_through_one_instance_is_baked_through_it(baked):
    assert baked["instance"]["mean"] == pytest.approx(baked["instance"]["solver_mean"],
                                                      rel=0.05)
    assert baked["instance"]["mean"] > 0


def test_blender_is_never_blocked_while_the_solver_runs(baked):
    """The timer's step returns at once while the solver works, and the progress it
    reads from the solver's lines only rises."""
    assert baked["polls"] > 10
    assert baked["longest_step_while_solving"] < 0.1
    assert baked["fraction_rises"]


def test_a_rebake_that_changes_only_a_lightmap_size_reuses_the_solution(baked):
    r = baked["rebake"]
    assert r["state"] == "done" and r["reused"]
    assert r["box_size"] == [64, 64] and r["floor_size"] == [256, 256]


def test_blenders_gltf_exporter_carries_the_light_and_the_lightmap_uvs(baked):
    got = baked["gltf_export"]
    for name in ("Floor", "Box", "North wall"):
        assert "COLOR_0" in got[name], (name, got[name])
    assert {"TEXCOORD_0", "TEXCOORD_1"} <= set(got["Floor"])   # its UVMap and Lightmap


def test_attributes_are_the_solvers_own_light(baked):
    """Corner means against the solver's area means of the same parts: within 2% where
    the mesh has no topology-changing modifier (the boxes' corners sit on a bevel)."""
    for name, rec in baked["objects"].items():
        if name.startswith("Box"):
            continue
        assert rec["mean"] == pytest.approx(rec["solver_mean"], rel=0.02), name


@pytest.mark.skipif(not REFERENCE.is_file(), reason="no Cycles reference stored")
def test_every_surface_within_5_percent_of_cycles(baked):
    for name, rec in baked["objects"].items():
        cyc = sum(rec["cycles_image_mean"]) / 2
        assert abs(rec["lightmap_mean"] / cyc - 1) < 0.05, (name, rec["lightmap_mean"], cyc)
        if not name.startswith("Box"):
            c = sum(rec["cycles_mean"]) / 2
            assert abs(rec["mean"] / c - 1) < 0.05, (name, rec["mean"], c)


@pytest.mark.skipif(not REFERENCE.is_file(), reason="no Cycles reference stored")
def test_shadow_edges_are_kept(baked):
    """The sun patch's border and the boxes' shadows: the sharpest jump of light along
    a floor edge at least half of Cycles' on the same edges."""
    assert baked["floor_sharpest"] >= 0.5 * baked["floor_sharpest_cycles"]
    assert baked["floor_contrast"] > 2.0


def test_no_seams_along_uv_island_borders(baked):
    assert any(s["edges"] > 0 for s in baked["seams"].values())   # some islands to check
    for name, s in baked["seams"].items():
        assert s["worst_levels"] <= 2.0, (name, s)


def test_extension_zip_installs_and_enables_in_a_fresh_blender(tmp_path):
    z = subprocess.run([sys.executable, str(ROOT / "blender" / "build_extension.py"),
                        "-o", str(tmp_path / "radiosity_bake.zip")],
                       capture_output=True, text=True)
    assert z.returncode == 0, z.stderr
    (tmp_path / "profile").mkdir()
    out = tmp_path / "install.json"
    r = run_script(HERE / "install_extension.py", tmp_path / "radiosity_bake.zip", out,
                   env={"BLENDER_USER_RESOURCES": str(tmp_path / "profile")}, timeout=300)
    assert out.is_file(), r.stdout[-2000:] + r.stderr[-2000:]
    got = json.loads(out.read_text())
    assert got.get("enabled") and got.get("operator") and got.get("scene_props"), got


def test_light_groups_add_up_to_the_whole_and_sliders_relight(tmp_path):
    exe = Path(sys.executable).with_name("radiosity")
    out = tmp_path / "groups.json"
    r = run_script(HERE / "run_groups.py", "--radiosity", exe, "--out", out,
                   "--work", tmp_path / "work")
    assert out.is_file(), r.stdout[-3000:] + r.stderr[-3000:]
    got = json.loads(out.read_text())
    assert got["groups"] == ["Sun", "Lamp"], got.get("error")
    for name, rec in got["objects"].items():
        assert rec["sum_vs_whole"] < 0.01, name       # the groups' attributes sum to it
        assert all(m >= 0 for m in rec["group_means"])
    # the sun through the window lights the floor; the lamp lights the ceiling
    assert got["objects"]["Floor"]["group_means"][0] > 0
    assert got["objects"]["Ceiling"]["group_means"][1] > got["objects"]["Ceiling"]["group_means"][0]
    assert got["slider_sets_node"] == pytest.approx(0.25)   # a slider moves the shader


def test_blenders_own_builder_validates_and_packs_the_extension(tmp_path):
    sys.path.insert(0, str(ROOT / "blender"))
    try:
        import build_extension
    finally:
        sys.path.pop(0)
    if build_extension.official_builder() is None:
        pytest.skip("no Blender extension builder")
    out = build_extension.build_official(str(tmp_path / "official.zip"))
    import zipfile
    with zipfile.ZipFile(out) as z:
        names = set(z.namelist())
    with zipfile.ZipFile(build_extension.build(str(tmp_path / "by_hand.zip"))) as z:
        assert set(z.namelist()) == names          # the hand-made zip packs the same
