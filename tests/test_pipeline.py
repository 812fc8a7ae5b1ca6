"""The wiring: stages composed by radiosity.pipeline give consistent results."""

import numpy as np
import pytest

from radiosity.formfactors import HemicubeRows
from radiosity.meshing import mesh_scene
from radiosity.pipeline import Settings, run, solve_scene
from radiosity.solvers import solve


def test_matrix_free_equals_stored_rows_shooting(cornell_scene):
    """One hemicube per shot gives the same answer as the stored rows shot by reciprocity."""
    mesh = mesh_scene(cornell_scene, patches=200)
    oracle = HemicubeRows(mesh, 32)
    F = oracle.matrix()
    args = (mesh.patch_reflectance, mesh.patch_emitted_radiosity)
    free = solve(oracle, *args, method="progressive", areas=mesh.patch_area, tol=1e-7)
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
    from radiosity.pipeline import camera_for, default_camera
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
