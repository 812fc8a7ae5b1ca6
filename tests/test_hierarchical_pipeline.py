"""``method="hierarchical"`` end to end: options, pipeline, outputs, command line."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import radiosity
from radiosity.pipeline.budget import OutOfMemory, check_hierarchical_memory, default_max_links
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.meshing.leaves import leaf_mesh
from radiosity.pipeline.options import OptionsError
from radiosity.pipeline.runner import render_result, solve_scene
from radiosity.refine.topology import hanging_vertices

REF = Path(__file__).resolve().parents[1] / "benchmarks" / "reference"
FAST = dict(method="hierarchical", epsilon=1e-4, min_area=1e-5, spp=2)
CLI_FAST = ["--method", "hierarchical", "--epsilon", "1e-4", "--min-area", "1e-5",
            "--width", "48", "--height", "48", "--spp", "1", "--quiet"]


@pytest.fixture(scope="module")
def scene():
    return radiosity.load("cornell-box")


@pytest.fixture(scope="module")
def result(scene):
    return radiosity.run(scene, radiosity.Settings(**FAST))


def small(scene, n):
    return dataclasses.replace(scene.camera, width=n, height=n)


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "radiosity", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


# --------------------------------------------------------------------------- options

def test_options_defaults_and_every_problem_at_once():
    ff = radiosity.Settings(method="hierarchical").form_factors
    assert (ff.epsilon, ff.min_area, ff.link_rays, ff.passes, ff.max_links) == \
        (2e-6, 1e-6, 4, 3, None)
    with pytest.raises(OptionsError) as e:
        radiosity.Settings(method="hierarchical", epsilon=0, min_area=-1, link_rays=0,
                           passes=21, max_links=0)
    assert len(e.value.problems) == 5
    for name in ("epsilon", "min_area", "link_rays", "passes", "max_links"):
        assert any(p.startswith(name) for p in e.value.problems), name


@pytest.mark.parametrize("extra, words", [
    (dict(adaptive="h"), "adaptive 'h' does not apply"),
    (dict(adaptive="r"), "adaptive 'r' does not apply"),
    (dict(discontinuities=True), "discontinuities do not apply"),
    (dict(reciprocity="average"), "reciprocity does not apply"),
    (dict(matrix_free=True, solver="progressive"), "matrix_free needs method 'hemicube'"),
])
def test_combinations_that_do_not_apply_are_refused(extra, words):
    with pytest.raises(OptionsError, match=words):
        radiosity.Settings(method="hierarchical", **extra)


def test_memory_check_without_a_matrix():
    assert default_max_links(64 * 2 ** 30) == 2 ** 29
    parts = check_hierarchical_memory(100, 1e-6, 10 ** 6, available=2 ** 34)
    assert parts["links"] == 24 * 10 ** 6
    with pytest.raises(OutOfMemory, match="--max-links of about"):
        check_hierarchical_memory(100, 1e-2, 10 ** 9, available=2 ** 30)
    with pytest.raises(OutOfMemory, match="--min-area"):
        check_hierarchical_memory(100, 1e-12, None, available=2 ** 30)


# --------------------------------------------------------------------------- leaf mesh

def test_leaf_mesh_of_the_roots_tiles_the_scene(scene):
    h = build_hierarchy(scene)
    mesh, ids = leaf_mesh(h, scene)
    assert mesh.n_patches == mesh.n_elements == h.n_roots
    assert sorted(ids.tolist()) == list(range(h.n_roots))
    assert np.all(np.diff(mesh.patch_surface) >= 0)               # in surface order
    np.testing.assert_allclose(mesh.patch_area.sum(), scene.total_area, rtol=1e-12)
    np.testing.assert_allclose(mesh.patch_area, h.area[ids], rtol=1e-9)
    # vertices shared within a surface, never across surfaces
    owner = np.full(len(mesh.vertices), -1)
    for c, s in zip(mesh.patches, mesh.patch_surface):
        for v in c[c >= 0]:
            assert owner[v] in (-1, s)
            owner[v] = s
    assert len(mesh.vertices) < 4 * mesh.n_patches


# --------------------------------------------------------------------------- pipeline

def test_cornell_box_within_8_percent_of_the_reference(result):
    assert np.all(np.isfinite(result.image)) and result.image.mean() > 0.01
    ref = json.loads((REF / "cornell_reference.json").read_text())["surfaces"]
    ours = result.surface_radiance()
    for name, s in ref.items():
        r = np.array(s["radiance"])
        scale = np.maximum(r, 0.1 * r.max())
        assert np.all(np.abs(ours[name] - r) <= 0.08 * scale), (name, ours[name], r)


def test_result_is_the_conforming_leaf_mesh(result, scene):
    m, sol = result.mesh, result.solution
    assert len(hanging_vertices(m)[0]) == 0
    np.testing.assert_allclose(m.element_area.sum(), scene.total_area, rtol=1e-9)
    np.testing.assert_allclose(m.patch_area.sum(), scene.total_area, rtol=1e-9)
    assert m.n_patches == len(sol.hierarchy.leaves()) == len(result.hierarchy_ids)
    assert result.element_radiosity.shape == (m.n_elements, 3)
    # each conforming piece shows its leaf's radiosity
    np.testing.assert_array_equal(result.element_radiosity,
                                  result.patch_radiosity[m.element_patch])
    np.testing.assert_array_equal(result.patch_radiosity,
                                  sol.radiosity[result.hierarchy_ids])
    assert result.form_factors is sol.links and sol.links.n > 0
    assert {"mesh", "form_factors", "solve", "leaf_mesh", "render"} <= set(result.timings)
    assert not sol.stopped and not sol.capped


def test_same_settings_same_image(result, scene):
    again = radiosity.run(scene, radiosity.Settings(**FAST))
    np.testing.assert_array_equal(again.image, result.image)
    assert again.solution.links.n == result.solution.links.n


def test_link_budget_stops_refinement_with_one_warning(scene):
    with pytest.warns(UserWarning, match=r"link budget reached: refinement stopped at \d+ "
                                         r"links; raise --max-links or --epsilon"):
        r = solve_scene(scene, radiosity.Settings(**FAST, max_links=2000))
    assert r.solution.capped and np.all(np.isfinite(r.patch_radiosity))


def test_progress_frames_after_each_pass(scene, tmp_path):
    s = radiosity.Settings(**FAST, camera=small(scene, 32), progress_frames=tmp_path / "f")
    r = solve_scene(scene, s)
    frames = sorted((tmp_path / "f").iterdir())
    assert len(frames) == r.solution.passes >= 1
    assert "frames" in r.timings


def test_ctrl_c_keeps_the_last_pass(scene, monkeypatch):
    import radiosity.solvers.hierarchical as hs

    real = hs.solve_hierarchical

    def interrupted(*a, callback=None, **k):
        def cb(sol):
            callback(sol)
            raise KeyboardInterrupt          # Ctrl-C right after the first pass
        return real(*a, callback=cb, **k)

    monkeypatch.setattr(hs, "solve_hierarchical", interrupted)
    r = solve_scene(scene, radiosity.Settings(**FAST))
    sol = r.solution
    assert sol.stopped and sol.passes == 1
    assert r.mesh.n_patches == len(r.hierarchy_ids) and np.all(r.patch_radiosity > 0)
    assert len(hanging_vertices(r.mesh)[0]) == 0


def test_specular_pass_adds_to_the_hierarchical_image(scene):
    mats = dict(scene.materials)
    name = next(s.material for s in scene.surfaces if s.name == "tall_block")
    mats[name] = dataclasses.replace(mats[name], specular=np.full(3, 0.5), shininess=20.0)
    shiny = dataclasses.replace(scene, materials=mats)
    s = radiosity.Settings(**FAST, camera=small(scene, 48))
    r = solve_scene(shiny, s)
    plain = render_result(r, s.replace(specular=False))
    lit = render_result(r, s)
    assert "specular" in r.timings
    assert np.all(np.isfinite(lit)) and np.abs(lit - plain).max() > 0


def test_export_loads_back_and_lightmap(result, tmp_path):
    glb = tmp_path / "box.glb"
    radiosity.export(result, glb, stats=tmp_path / "s.json")
    back = radiosity.load(glb)
    np.testing.assert_allclose(back.total_area, result.scene.total_area, rtol=1e-5)
    s = json.loads((tmp_path / "s.json").read_text())
    hs = s["form_factors"]["hierarchical"]
    assert hs["leaves"] == result.mesh.n_patches and hs["links"] == result.form_factors.n
    written = radiosity.export(result, tmp_path / "lm.glb", lightmap=True,
                               lightmap_resolution=128)
    assert [p.name for p in written] == ["lm.glb", "lm_lightmap.exr", "lm_lightmap.png"]
    np.testing.assert_allclose(radiosity.load(written[0]).total_area,
                               result.scene.total_area, rtol=1e-5)


# --------------------------------------------------------------------------- command line

@pytest.mark.cli
def test_cli_render_writes_png_stats_and_gltf(tmp_path):
    png, stats, glb = tmp_path / "h.png", tmp_path / "h.json", tmp_path / "h.glb"
    p = cli("render", "cornell-box", "-o", png, "--stats", stats, "--export", glb, *CLI_FAST)
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = json.loads(stats.read_text())
    hs = s["form_factors"]["hierarchical"]
    assert s["form_factors"]["method"] == "hierarchical"
    assert hs["links"] > 0 and hs["leaves"] == s["patches"] and hs["rays"] > 0
    assert hs["bytes_per_link"] > 0 and hs["passes"] == len(hs["history"]) >= 1
    assert hs["sweeps"] == sum(p["sweeps"] for p in hs["history"])
    back = radiosity.load(glb)
    assert len(back.surfaces) == len(s["surfaces"])


@pytest.mark.cli
@pytest.mark.parametrize("bad, name", [(["--epsilon", "0"], "epsilon"),
                                       (["--min-area", "-1"], "min_area"),
                                       (["--link-rays", "0"], "link_rays"),
                                       (["--passes", "0"], "passes"),
                                       (["--max-links", "0"], "max_links"),
                                       (["--adaptive", "h"], "does not apply")])
def test_cli_bad_hierarchical_options_exit_2_before_any_work(bad, name, tmp_path):
    # the scene does not exist: an exit 2 naming the option came before reading it
    p = cli("render", tmp_path / "missing.obj", "-o", tmp_path / "x.png",
            "--method", "hierarchical", *bad)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and name in p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.cli
def test_cli_viewfactors_refuses_hierarchical(tmp_path):
    p = cli("viewfactors", "cornell-box", "-o", tmp_path / "f.json", "--method", "hierarchical")
    assert p.returncode == 2 and "no patch-to-patch matrix" in p.stderr


# --------------------------------------------------------------------------- method left open

def _grid_scene(n):
    """A floor of 2 n^2 triangles under a small lamp: more polygons than a matrix wants."""
    from radiosity.scene import Material, Scene, Surface
    x = np.linspace(0, 1, n + 1)
    v = np.array([(a, 0.0, b) for b in x for a in x])
    k = lambda i, j: i * (n + 1) + j
    tris = [t for i in range(n) for j in range(n)
            for t in ((k(i, j), k(i + 1, j), k(i + 1, j + 1)), (k(i, j), k(i + 1, j + 1), k(i, j + 1)))]
    floor = Surface.from_triangles("floor", "w", v, tris)
    lamp = Surface.from_polygons("lamp", "e", [[(0.4, 1, 0.4), (0.6, 1, 0.4), (0.6, 1, 0.6),
                                                (0.4, 1, 0.6)]])
    return Scene([floor, lamp], {"w": radiosity.Material("w", diffuse=0.5),
                                 "e": Material("e", emission=1.0)})


def test_a_scene_of_many_polygons_is_solved_hierarchically_when_the_method_is_open():
    from radiosity.pipeline.stages import AUTO_HIERARCHICAL_POLYGONS, choose_method
    big = _grid_scene(72)
    assert sum(s.n_faces for s in big.surfaces) > AUTO_HIERARCHICAL_POLYGONS
    assert radiosity.Settings().form_factors.method is None
    assert choose_method(big, radiosity.Settings()).form_factors.method == "hierarchical"
    # a method given, or an option only the matrix methods take, keeps the hemicube's way
    for kw in (dict(method="hemicube"), dict(patches=20_000), dict(resolution=64),
               dict(adaptive="h"), dict(element_split=2)):
        got = choose_method(big, radiosity.Settings(**kw)).form_factors.method
        assert got == kw.get("method", "hemicube"), kw
    small = _grid_scene(10)
    assert choose_method(small, radiosity.Settings()).form_factors.method == "hemicube"


def test_the_open_method_says_when_it_chose_hierarchical(monkeypatch):
    from radiosity.pipeline import runner, stages
    monkeypatch.setattr(stages, "AUTO_HIERARCHICAL_POLYGONS", 10)

    class Plans:
        lines = []

        def plan(self, text):
            self.lines.append(text)

        def __call__(self, stage, total=None, advance=None):
            pass

    plans = Plans()
    result = runner.solve_scene(radiosity.load("cornell-box"),
                                  radiosity.Settings(epsilon=1e-3, min_area=1e-4), progress=plans)
    assert result.settings.form_factors.method == "hierarchical"
    assert any("solved hierarchically" in line for line in plans.lines)
