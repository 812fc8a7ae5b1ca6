"""Inverse lighting on a room: hidden strengths recovered, an infeasible ask explained."""

import numpy as np
import pytest

from radiosity.studies.design import Requirement, design, parse_requirement
from radiosity.lights import PointLight
from radiosity.pipeline.options import OptionsError, Settings
from radiosity.scene import Material, Scene, Surface

W, D, H = 4.0, 3.0, 2.8


def _box(name, material, x0, x1, y0, y1, z0, z1, inward=True):
    """The six faces of a box as polygons facing in (a room) or out (furniture)."""
    c = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    polys = [[c[i] for i in (q[::-1] if inward else q)] for q in quads]
    return polys


def room():
    walls = _box("room", "wall", 0, W, 0, H, 0, D, inward=True)
    floor = [p for p in walls if all(v[1] == 0 for v in p)]
    ceiling = [p for p in walls if all(v[1] == H for v in p)]
    sides = [p for p in walls if p not in floor and p not in ceiling]
    desk = [[(1.5, 0.75, 1.0), (1.5, 0.75, 2.0), (2.5, 0.75, 2.0), (2.5, 0.75, 1.0)]]
    panel = [[(0.5, H - 1e-3, 0.5), (0.5, H - 1e-3, 1.1), (1.1, H - 1e-3, 1.1), (1.1, H - 1e-3, 0.5)]]
    # the panel faces down: wind it so
    panel = [p[::-1] for p in panel]
    mats = {"wall": Material("wall", diffuse=(0.6, 0.6, 0.6)),
            "floor": Material("floor", diffuse=(0.3, 0.3, 0.3)),
            "ceiling": Material("ceiling", diffuse=(0.8, 0.8, 0.8)),
            "desk": Material("desk", diffuse=(0.5, 0.5, 0.5)),
            "panel": Material("panel", emission=(30.0, 30.0, 30.0))}
    sc = Scene([Surface.from_polygons("floor", "floor", floor),
                Surface.from_polygons("ceiling", "ceiling", ceiling),
                Surface.from_polygons("walls", "wall", sides),
                Surface.from_polygons("desk", "desk", desk),
                Surface.from_polygons("panel", "panel", panel)], mats, units="m")
    sc.lights = (PointLight(position=(3.0, 2.0, 2.0), intensity=(20.0, 20.0, 20.0), name="lamp"),)
    sc.validate()
    return sc


SETTINGS = Settings(patches=600, tol=1e-8, discontinuities=False)


@pytest.fixture(scope="module")
def basis():
    from radiosity.studies.relighting import solve_basis
    return solve_basis(room(), SETTINGS)


def _mean_lux(result, surface):
    from radiosity.studies.photometry import element_illuminance
    mesh = result.mesh
    e = element_illuminance(result)
    sel = np.isin(mesh.element_surface, [mesh.surface_names.index(surface)])
    return float(e[sel] @ mesh.element_area[sel] / mesh.element_area[sel].sum())


def test_hidden_strengths_are_recovered_from_a_forward_runs_light_levels(basis):
    from radiosity.pipeline.runner import solve_scene
    from radiosity.studies.relighting import scaled_scene
    hidden = {"panel": 2.0, "lamp": 0.5}
    forward = solve_scene(scaled_scene(room(), hidden), SETTINGS)
    reqs = [Requirement("target", s, _mean_lux(forward, s)) for s in ("desk", "floor", "walls")]
    got = design(room(), reqs, SETTINGS, basis=basis)
    for name, s in hidden.items():
        assert got.strengths[name] == pytest.approx(s, rel=0.01), (name, got.strengths)
    assert got.met and not got.binding


def _rows(basis, surface):
    """(G,) area-mean illuminance of ``surface`` per unit strength of each group, lux."""
    from radiosity.studies.design import _group_illuminance
    lux = _group_illuminance(basis, room())
    mesh = basis.get_mesh()
    sel = mesh.element_surface == mesh.surface_names.index(surface)
    return lux[:, sel] @ mesh.element_area[sel] / mesh.element_area[sel].sum()


def test_an_infeasible_ask_says_how_close_it_gets_and_which_constraint_binds(basis):
    # every group lights the floor as it lights the desk: any mix giving the desk 500 lx
    # gives the floor at least 500 x the least floor/desk ratio; cap the floor at half that
    desk, floor = _rows(basis, "desk"), _rows(basis, "floor")
    cap = 0.5 * 500.0 * float(np.min(floor / desk))
    reqs = [Requirement("target", "desk", 500.0), Requirement("max", "floor", cap)]
    got = design(room(), reqs, SETTINGS, basis=basis)
    assert not got.met
    assert got.binding == [reqs[1].label]
    assert got.reached[1] <= cap * (1 + 1e-6)             # the cap is kept
    assert got.reached[0] < 500.0 * 0.99                  # and the desk is short of its target
    assert "binding: max floor" in got.report()


def test_a_uniformity_ask_is_kept(basis):
    reqs = [Requirement("target", "desk", 300.0), Requirement("uniformity", "desk", 0.8)]
    got = design(room(), reqs, SETTINGS, basis=basis)
    assert got.reached[1] >= 0.8 * (1 - 1e-6)


def test_requirements_are_checked_before_any_work():
    with pytest.raises(OptionsError, match="NAME=VALUE"):
        parse_requirement("target", "desk")
    with pytest.raises(OptionsError, match="> 0"):
        parse_requirement("target", "desk=0lx")
    with pytest.raises(OptionsError, match=r"\(0, 1\]"):
        parse_requirement("uniformity", "desk=1.5")
    assert parse_requirement("max", "floor=300lx") == Requirement("max", "floor", 300.0)
    with pytest.raises(OptionsError, match="at least one --target"):
        design(room(), [Requirement("max", "floor", 1.0)])
    with pytest.raises(OptionsError, match="no surface or material named 'sofa'"):
        design(room(), [Requirement("target", "sofa", 100.0)])


@pytest.mark.cli
@pytest.mark.slow
def test_design_command_reports_and_writes_its_outputs(tmp_path):
    import subprocess
    import sys
    out, rep = tmp_path / "d.png", tmp_path / "d.csv"
    r = subprocess.run([sys.executable, "-m", "radiosity", "design", "two-rooms", "--patches", "300",
                        "--target", "table=100lx", "--light", "point:2,2,1.5:5", "-q",
                        "-o", str(out), "--report", str(rep)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "target table" in r.stdout and out.exists()
    rows = rep.read_text().splitlines()
    assert rows[0] == "kind,name,asked,reached"
    # one target, two groups: the least-squares mix meets it
    assert float(rows[1].split(",")[3]) == pytest.approx(100.0, rel=1e-3)
    bad = subprocess.run([sys.executable, "-m", "radiosity", "design", "two-rooms",
                          "--target", "table=-1"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
