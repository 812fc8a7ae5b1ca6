"""The hierarchical solve's time limit and progress lines (radiosity.solvers.hierarchical_progress)."""

import warnings

import numpy as np
import pytest

import radiosity
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.pipeline.options import OptionsError
from radiosity.pipeline.runner import solve_scene
from radiosity.rays import RayScene
from radiosity.solvers.hierarchical import solve_hierarchical


class Clock:
    """A clock that moves ``step`` seconds each time it is read."""

    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step
        return self.t


@pytest.fixture(scope="module")
def cornell():
    return radiosity.load("cornell-box")


def _solve(scene, **kw):
    h = build_hierarchy(scene)
    return h, solve_hierarchical(h, RayScene(*h.root_mesh()), epsilon=1e-4, min_area=1e-5, **kw)


def test_a_time_limit_reached_stops_refining_and_still_lights_every_surface(cornell):
    _, full = _solve(cornell)
    lines = []
    h, cut = _solve(cornell, time_limit=5.0, clock=Clock(1.0),
                    progress=lambda stage, text: lines.append((stage, text)))
    assert cut.timed_out and not full.timed_out and not cut.capped
    assert cut.passes == 1 and cut.links.n < full.links.n / 2
    leaves = h.leaves()
    for s in range(len(cornell.surfaces)):
        sel = h.surface[leaves] == s
        assert np.average(cut.radiosity[leaves][sel][:, 0], weights=h.area[leaves][sel]) > 0
    # each refinement line says how long the limit still allows
    refine = [t for st, t in lines if st == "refine"]
    assert "at most 0 s left (time limit)" in refine[-1]


def test_progress_lines_name_links_elements_rays_and_time_left(cornell):
    lines = []
    _, sol = _solve(cornell, progress=lambda stage, text: lines.append((stage, text)),
                    clock=Clock(0.01))
    refine = [t for st, t in lines if st == "refine"]
    gather = [t for st, t in lines if st == "gather"]
    assert refine and gather
    assert all(w in refine[-1] for w in ("links", "elements", "pending", "rays", " s"))
    assert f"{sol.links.n:,} links" in gather[-1] and "tol" in gather[-1]
    assert any("s left" in t for t in gather)            # a rate once two sweeps are in


def test_the_pipeline_says_in_one_line_that_the_time_limit_cut_the_refinement(cornell):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = solve_scene(cornell, radiosity.Settings(method="hierarchical", time_limit=1e-9,
                                                    epsilon=1e-4, min_area=1e-5))
    said = [str(w.message) for w in caught if "time limit" in str(w.message)]
    assert len(said) == 1 and "\n" not in said[0] and "links" in said[0]
    assert r.solution.timed_out and np.mean(r.patch_radiosity) > 0


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), "soon"])
def test_a_time_limit_must_be_a_positive_number(bad):
    with pytest.raises(OptionsError, match="time_limit"):
        radiosity.Settings(method="hierarchical", time_limit=bad)


def test_log_progress_prints_a_stage_line_once_a_period():
    from radiosity.cli.app import _LogProgress

    clock = Clock(1.0)
    log = _LogProgress(period=5.0, clock=clock)
    import typer
    out = []
    orig = typer.echo
    typer.echo = lambda text, err=False: out.append((clock.t, text))
    try:
        for k in range(30):
            log.status("refine", f"step {k}")
    finally:
        typer.echo = orig
    # a clock moving 1 s a read, two reads a call: a line as soon as a period has passed
    times = np.array([t for t, _ in out])
    gaps = np.diff(times)
    assert len(out) >= 9 and np.all(gaps >= 5) and np.all(gaps <= 5 + 2)
    assert all(x.startswith("refine: step") for _, x in out)


def test_cli_bad_time_limit_exits_2_before_any_work(tmp_path, tripwires):
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    r = CliRunner().invoke(app, ["render", "cornell-box", "-o", str(tmp_path / "x.png"),
                                 "--method", "hierarchical", "--time-limit", "-1"])
    assert r.exit_code == 2 and "time_limit" in r.stderr
