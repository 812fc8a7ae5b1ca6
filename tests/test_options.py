"""Settings and its option groups: checked in full when built, canonical, frozen."""

import dataclasses
import math
from pathlib import Path
from typing import get_args

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.pipeline.options import (MAX_EXPOSURE, Adaptive, FormFactorMethod, FormFactorOptions,
                               Interpolation, MeshOptions, OptionsError, Reciprocity,
                               RefineOptions, RenderOptions, Settings, SolveOptions, SolverAlias,
                               SolverName, Tonemap, UnknownOptionError, camera_problems,
                               interpolations)
from radiosity.scene import Camera

CAM = Camera((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, 32, 24)


# ----------------------------------------------------------------- names come from the stages

def test_literal_names_are_the_stages_registries():
    from radiosity import formfactors, shading, solvers
    from radiosity.raster.tonemap import TONEMAPS

    assert set(get_args(FormFactorMethod)) == set(formfactors.METHODS)
    assert set(get_args(SolverName)) == set(solvers.METHODS)
    assert set(get_args(SolverAlias)) == set(solvers.ALIASES)
    assert set(get_args(Tonemap)) == set(TONEMAPS)
    assert set(get_args(Interpolation)) == set(interpolations())
    assert set(shading.INTERPOLATIONS) <= set(get_args(Interpolation))
    assert set(get_args(Reciprocity)) == {"average", "upper"}
    assert set(get_args(Adaptive)) == {"h", "r"}


def test_every_alias_is_accepted_and_stored_canonical():
    from radiosity.solvers import ALIASES

    for alias, name in ALIASES.items():
        assert Settings(solver=alias).solve.solver == name
    assert Settings(solver="shooting").solve.solver == "progressive"
    assert Settings(solver=" GS ").solve.solver == "gauss-seidel"
    assert Settings(method="Hemicube").form_factors.method == "hemicube"
    assert SolveOptions("shooting").solver == "progressive"


def test_the_solver_takes_every_name_settings_stores():
    """What Settings accepts, radiosity.solvers.solve runs: no name is refused late."""
    from radiosity.solvers import solve

    F = np.array([[0.0, 0.5], [0.5, 0.0]])
    for name in (*get_args(SolverName), *get_args(SolverAlias)):
        s = Settings(solver=name)
        sol = solve(F, [0.5, 0.5], [1.0, 0.0], method=s.solve.solver, areas=[1.0, 1.0])
        assert sol.radiosity[0] > 1.0


# ----------------------------------------------------------------- the one object a user builds

def test_flat_keywords_land_in_their_groups():
    s = Settings(patches=3000, solver="progressive", resolution=64, adaptive="h", spp=4,
                 crease_angle_deg=45, tonemap="aces", progress_frames="frames")
    assert s.mesh == MeshOptions(patches=3000)
    assert s.form_factors == FormFactorOptions(resolution=64)
    assert s.solve == SolveOptions(solver="progressive")
    assert s.refine == RefineOptions(adaptive="h")
    assert s.render.spp == 4 and s.render.crease_angle_deg == 45.0
    assert s.render.tonemap == "aces" and s.render.progress_frames == Path("frames")
    assert Settings() == Settings(mesh=MeshOptions(), solve=SolveOptions())


def test_groups_and_keywords_combine_and_keywords_win():
    s = Settings(mesh=MeshOptions(patches=10, element_split=2), patches=20)
    assert (s.mesh.patches, s.mesh.element_split) == (20, 2)
    with pytest.raises(OptionsError, match="mesh must be a MeshOptions"):
        Settings(mesh=SolveOptions())


def test_values_are_normalised():
    s = Settings(patches=3000.0, max_iterations=np.int64(7), spp=np.int32(4), exposure=1,
                 specular=np.bool_(False))
    assert type(s.mesh.patches) is int and s.mesh.patches == 3000
    assert type(s.solve.max_iterations) is int and type(s.render.spp) is int
    assert type(s.render.exposure) is float and s.render.specular is False


def test_frozen():
    s = Settings(patches=100)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.mesh = MeshOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.solve.solver = "jacobi"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.render.spp = 1
    assert s.mesh.patches == 100 and s.solve.solver == "gauss-seidel"


def test_replace_checks_again():
    s = Settings(patches=100)
    t = s.replace(solver="shooting", spp=2)
    assert (t.solve.solver, t.render.spp, t.mesh.patches) == ("progressive", 2, 100)
    assert s.solve.solver == "gauss-seidel"                      # the original is untouched
    assert dataclasses.replace(s, render=RenderOptions(spp=3)).render.spp == 3
    with pytest.raises(OptionsError, match="spp"):
        s.replace(spp=0)
    with pytest.raises(OptionsError, match="tol"):
        s.solve.replace(tol=-1.0)


def test_unknown_keyword_is_named():
    with pytest.raises(UnknownOptionError, match="'crease_angle'.*did you mean 'crease_angle_deg'"):
        Settings(crease_angle=30.0)
    with pytest.raises(TypeError, match="'bogus'"):                 # a TypeError as for any kwarg
        Settings(bogus=1)
    with pytest.raises(RadiosityError, match="'solvr'.*'solver'"):
        Settings(solvr="jacobi")
    with pytest.raises(TypeError):
        Settings(None)                                              # keywords only
    with pytest.raises(TypeError):
        MeshOptions(crease_angle=1)


# ----------------------------------------------------------------- refused when built

REFUSED = [
    (dict(solver="bogus"), "solver must be one of progressive, gauss-seidel, jacobi, direct"),
    (dict(method="radiosity"), "method must be one of hemicube, raycast, exact"),
    (dict(reciprocity="both"), "reciprocity must be one of average, upper, None"),
    (dict(interpolation="bicubic"), "interpolation must be one of flat, gouraud"),
    (dict(tonemap="filmic"), "tonemap must be one of clamp, reinhard, aces"),
    (dict(adaptive="x"), "adaptive must be one of h, r, None"),
    (dict(spp=0), "spp must be a whole number in 1..1024"),
    (dict(spp=2000), "spp must be a whole number in 1..1024"),
    (dict(spp=1.5), "spp"),
    (dict(resolution=0), "hemicube resolution must be an even number >= 2, got 0"),
    (dict(resolution=33), "hemicube resolution must be an even number >= 2, got 33"),
    (dict(resolution="big"), "resolution"),
    (dict(tol=-1), "tol must be a finite number >= 0"),
    (dict(tol=math.nan), "tol"),
    (dict(max_iterations=-1), "max_iterations must be a whole number >= 0"),
    (dict(exposure=1e6), "exposure must be a finite number of stops in [-64, 64]"),
    (dict(exposure=-math.inf), "exposure"),
    (dict(crease_angle_deg=200), "crease_angle_deg"),
    (dict(seed=-1), "seed"),
    (dict(threshold=-0.1), "threshold"),
    (dict(max_elements=0), "max_elements"),
    (dict(frames_every=0), "frames_every"),
    (dict(patches=0), "patch count must be a positive whole number"),
    (dict(patches="many"), "patches must be a whole number"),
    (dict(max_edge=-1.0), "maximum edge length must be positive"),
    (dict(max_edge=0.5, patches=100), "not both"),
    (dict(element_split=0), "element split"),
    (dict(matrix_free="yes"), "matrix_free must be True or False"),
    (dict(specular=None), "specular must be True or False"),
    (dict(camera="front"), "camera must be a radiosity.Camera"),
    (dict(progress_frames=3), "progress_frames"),
    (dict(matrix_free=True), "matrix_free needs solver 'progressive'"),
    (dict(matrix_free=True, solver="progressive", method="exact"), "matrix_free needs method 'hemicube'"),
    (dict(adaptive="r", discontinuities=True), "adaptive 'r' re-grids the surfaces"),
]


@pytest.mark.parametrize("kwargs, message", REFUSED, ids=[", ".join(k) for k, _ in REFUSED])
def test_refused_when_built(kwargs, message):
    with pytest.raises(OptionsError) as e:
        Settings(**kwargs)
    assert message in str(e.value)
    assert isinstance(e.value, RadiosityError) and isinstance(e.value, ValueError)
    assert "\n" not in str(e.value) and len(e.value.problems) == 1


def test_all_problems_reported_at_once():
    with pytest.raises(OptionsError) as e:
        Settings(solver="bogus", spp=0, exposure=1e6, resolution=3, patches=-2)
    problems = e.value.problems
    assert len(problems) == 5
    for word in ("solver", "spp", "exposure", "resolution", "patch count"):
        assert sum(word in p for p in problems) == 1, (word, problems)
    assert str(e.value) == "; ".join(problems)


def test_bounds_are_inclusive():
    s = Settings(exposure=MAX_EXPOSURE, spp=1024, resolution=2, crease_angle_deg=180, tol=0,
                 max_iterations=0, seed=0, threshold=0)
    assert s.render.exposure == 64.0 and s.solve.tol == 0.0
    assert Settings(exposure=-MAX_EXPOSURE).render.exposure == -64.0
    assert Settings(solver="shooting", matrix_free=True).form_factors.matrix_free


# ----------------------------------------------------------------- cameras

def test_camera_problems():
    assert camera_problems(CAM.position, CAM.look_at, CAM.up, CAM.fov, CAM.width, CAM.height) == []
    assert camera_problems() == []
    assert camera_problems(up=(0, 0, 0)) == ["camera up vector must not be zero"]
    assert "parallel" in camera_problems((0, 0, 0), (0, 5, 0), (0, 2, 0))[0]
    assert "coincide" in camera_problems((1, 2, 3), (1, 2, 3))[0]
    assert "field of view" in camera_problems(fov=180)[0]
    assert "field of view" in camera_problems(fov=0)[0]
    assert "three finite numbers" in camera_problems(position=(0, math.nan, 0))[0]
    assert "width" in camera_problems(width=0)[0]


def test_a_zero_up_vector_is_refused_in_parts_and_as_a_camera():
    from radiosity.errors import SceneError
    from radiosity.pipeline.options import camera_problems

    assert any("up vector must not be zero" in p for p in camera_problems(up=(0.0, 0.0, 0.0)))
    with pytest.raises(SceneError, match="up vector"):
        Camera((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert Settings(camera=CAM).render.camera is CAM
