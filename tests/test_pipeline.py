"""The wiring: stages composed by radiosity.pipeline.runner give consistent results."""

from pathlib import Path

import numpy as np
import pytest

from radiosity.formfactors import HemicubeRows
from radiosity.meshing import mesh_scene
from radiosity.pipeline.runner import Settings, run, solve_scene
from radiosity.solvers import solve


def test_matrix_free_equals_stored_rows_shooting(cornell_scene):
    """One hemicube per shot gives the same answer as the stored rows shot by reciprocity."""
    mesh = mesh_scene(cornell_scene, patches=200)
    oracle = HemicubeRows(mesh, 32)
    F = oracle.matrix()
    args = (mesh.patch_reflectance, mesh.patch_emitted_radiosity)
    free = solve(oracle, *args, method="progressive", areas=mesh.patch_area, tol=1e-7,
                 gather_sweeps=0)
    stored = solve(F, *args, method="progressive", areas=mesh.patch_area, tol=1e-7,
                   reciprocity=True)
    np.testing.assert_allclose(free.radiosity, stored.radiosity, rtol=1e-5, atol=1e-9)


def test_solvers_agree_through_the_pipeline(cornell_scene):
    base = dict(patches=150, resolution=32, spp=1)
    gs = solve_scene(cornell_scene, Settings(solver="gauss-seidel", **base))
    direct = solve_scene(cornell_scene, Settings(solver="direct", **base))
    np.testing.assert_allclose(gs.patch_radiosity, direct.patch_radiosity, rtol=1e-4, atol=1e-7)


def test_light_surface_radiance_is_emission_plus_reflection(cornell_scene):
    res = solve_scene(cornell_scene, Settings(patches=150, resolution=32))
    light = res.surface_radiance()["light"]
    np.testing.assert_array_less([17.0, 12.0, 4.0], light)          # emits, and reflects a bit
    np.testing.assert_array_less(light, [17.0 + 0.78 * 0.5, 12.0 + 0.78 * 0.5, 4.0 + 0.78 * 0.5])


def test_deterministic(cornell_scene):
    s = Settings(patches=150, resolution=32, spp=2)
    a, b = run(cornell_scene, s), run(cornell_scene, s)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.patch_radiosity, b.patch_radiosity)


def test_shooting_with_progress_frames_keeps_callback_every(cornell_scene, tmp_path, monkeypatch):
    """The alias is canonical before the pipeline compares names: frames_every reaches the solver."""
    import radiosity.solvers as solvers

    seen = []
    real = solvers.solve

    def spy(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(solvers, "solve", spy)
    frames = tmp_path / "frames"
    res = solve_scene(cornell_scene, Settings(patches=60, resolution=16, spp=1, solver="shooting",
                                        progress_frames=frames, frames_every=3))
    assert seen[0]["method"] == "progressive" and seen[0]["callback_every"] == 3
    assert res.solution.method == "progressive"
    assert len(list(frames.glob("frame_*.png"))) >= 2


def test_matrix_free_by_its_alias_runs(cornell_scene):
    res = solve_scene(cornell_scene, Settings(patches=60, resolution=16, solver="shooting",
                                        matrix_free=True))
    assert type(res.form_factors).__name__ == "HemicubeRows"
    assert res.timings["form_factors"] == 0.0 and np.all(res.patch_radiosity >= 0)


def test_settings_must_be_settings(cornell_scene):
    from radiosity.errors import RadiosityError

    with pytest.raises(RadiosityError, match="Settings"):
        solve_scene(cornell_scene, {"patches": 60})


def test_one_camera_fallback(cornell_scene):
    from radiosity.pipeline.runner import camera_for, default_camera
    from radiosity.scene import Camera, Scene

    own = Camera((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    assert camera_for(cornell_scene, own) is own
    assert cornell_scene.camera is not None and camera_for(cornell_scene) is cornell_scene.camera
    bare = Scene(cornell_scene.surfaces, cornell_scene.materials)
    assert bare.camera is None and camera_for(bare) == default_camera(bare)


def test_render_again_is_the_run_image_and_moves_with_the_camera():
    import radiosity

    result = radiosity.run("cornell-box", radiosity.Settings(patches=150, spp=1))
    same = radiosity.render(result)                    # the run's own settings
    np.testing.assert_array_equal(same, result.image)
    cam = result.scene.camera
    side = radiosity.Camera((cam.position[0] + 150, cam.position[1], cam.position[2]),
                            cam.look_at, cam.up, cam.fov, 64, 48)
    moved = radiosity.render(result, side, spp=1)
    assert moved.shape == (48, 64, 3)
    assert np.array_equal(result.image, same)          # the result is left as it was
    with pytest.raises(radiosity.RadiosityError, match="interpolation"):
        radiosity.render(result, interpolation="bicubic")


# --- the pipeline's own checks, for the Python API as for the command line ---------------

def _small(**kw):
    from radiosity.pipeline.options import Settings
    return Settings(patches=120, resolution=32, spp=1, **kw)


def test_the_pipeline_warns_of_an_unconverged_solve_and_a_dark_scene(cornell_scene):
    import dataclasses

    from radiosity.pipeline.runner import solve_scene

    with pytest.warns(UserWarning, match=r"stopped before converging, after 1 iteration .*"
                                         r"change per sweep [0-9.e+-]+ above the tolerance 1e-06"):
        solve_scene(cornell_scene, _small(max_iterations=1))
    dark = dataclasses.replace(cornell_scene, materials={
        k: dataclasses.replace(m, emission=(0.0, 0.0, 0.0))
        for k, m in cornell_scene.materials.items()})
    with pytest.warns(UserWarning, match="no emitter"):
        solve_scene(dark, _small())


@pytest.mark.parametrize("scale", [1e-40, 1e40])
def test_a_scene_out_of_scale_is_refused_before_meshing(cornell_scene, scale, monkeypatch):
    import copy

    import radiosity.meshing
    import radiosity.pipeline.runner
    from radiosity.errors import RadiosityError

    big = copy.deepcopy(cornell_scene)
    for s in big.surfaces:
        s.vertices = s.vertices * scale
    monkeypatch.setattr(radiosity.meshing, "mesh_scene", None)     # never reached
    with pytest.raises(RadiosityError, match=r"the scene's scale is out of range: it spans "
                                             r".* scenes from 1e-30 to 1e\+30 units across"):
        radiosity.pipeline.runner.solve_scene(big, _small())


def test_out_of_memory_in_a_stage_names_the_stage(cornell_scene, monkeypatch):
    import radiosity.formfactors
    from radiosity.pipeline.budget import OutOfMemory
    from radiosity.pipeline.runner import solve_scene

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(radiosity.formfactors, "form_factors", no_memory)
    with pytest.raises(OutOfMemory, match=r"^out of memory computing the form factors of 121 "
                                          r"patches: use fewer patches"):
        solve_scene(cornell_scene, _small())


@pytest.mark.parametrize("solver", ["progressive", "gauss-seidel"])
def test_auto_exposed_progress_frames_close_in_on_the_final_frame(tmp_path, solver):
    # metering each frame again made the room's brightness jump (frames 12 and 23 of this
    # box moved 4 grey levels away from the final image): one exposure for every frame
    from PIL import Image

    from radiosity.io import load_scene
    from radiosity.scene import Camera

    scene = load_scene(Path(__file__).parent / "data" / "cornell_box.obj")
    assert scene.exposure is None                                   # so frames are auto exposed
    cam = Camera((278, 273, -800), (278, 273, 0), (0, 1, 0), 39.3, 48, 48)
    frames = tmp_path / "frames"
    run(scene, Settings(solver=solver, patches=300, resolution=32, spp=1, camera=cam,
                        progress_frames=frames))
    images = [np.asarray(Image.open(f).convert("RGB"), dtype=float)
              for f in sorted(frames.glob("frame_*.png"))]
    assert len(images) >= 8
    dist = [np.abs(im - images[-1]).mean() for im in images]
    assert dist[0] > 5                                              # the first frames differ
    assert all(b <= a + 0.25 for a, b in zip(dist, dist[1:])), np.round(dist, 2)
