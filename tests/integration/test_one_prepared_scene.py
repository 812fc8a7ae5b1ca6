"""Every command prepares a scene file the same way (two-sided surfaces, lights, units), and thermal
exchange on a glTF ``doubleSided`` surface happens on both of its sides."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io"))
from gltf_doc import Gltf  # noqa: E402

SIGMA = 5.670374419e-8
PLATE = "plate"


def _quad(g: Gltf, name: str, corners, material: int, towards=None) -> None:
    """A node of one quad; wound so that its normal points at ``towards`` when given."""
    p = np.asarray(corners, dtype=np.float32)
    if towards is not None:
        n = np.cross(p[1] - p[0], p[2] - p[0])
        if np.dot(n, np.asarray(towards) - p.mean(axis=0)) < 0:
            p = p[::-1].copy()
    g.node(name=name, mesh=g.mesh(g.primitive(p, [0, 1, 2, 0, 2, 3], material=material), name=name))


def box_with_a_plate(path: Path, *, light: bool = True) -> Path:
    """A closed 1 m cube (faces turned inward, grey) around a horizontal plate at half height
    whose material is glTF ``doubleSided`` and emissive, and (``light``) a point light."""
    g = Gltf()
    grey = g.material("grey", base=(0.5, 0.5, 0.5))
    g.material("glow", base=(0.6, 0.6, 0.6), emissive=(1.0, 0.9, 0.8))
    g.doc["materials"][1]["doubleSided"] = True
    centre = (0.5, 0.5, 0.5)
    faces = {
        "floor": [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)],
        "ceiling": [(0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)],
        "wall_x0": [(0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)],
        "wall_x1": [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],
        "wall_z0": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)],
        "wall_z1": [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    }
    for name, corners in faces.items():
        _quad(g, name, corners, grey, towards=centre)
    _quad(g, PLATE, [(0.25, 0.5, 0.25), (0.25, 0.5, 0.75), (0.75, 0.5, 0.75), (0.75, 0.5, 0.25)], 1)
    if light:
        g.doc["extensions"] = {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 1, 1], "intensity": 2.0}]}}
        g.node(name="lamp", translation=[0.5, 0.8, 0.5],
               extensions={"KHR_lights_punctual": {"light": 0}})
    path.write_text(json.dumps(g.finish()))
    return path


def _spec(path: Path, plate_k: float = 400.0, walls_k: float = 300.0) -> Path:
    rows = ["surface,emissivity,temperature_K,flux_W_m2", f"{PLATE},1,{plate_k},"]
    rows += [f"{n},1,{walls_k}," for n in ("floor", "ceiling", "wall_x0", "wall_x1", "wall_z0", "wall_z1")]
    path.write_text("\n".join(rows) + "\n")
    return path


def _thermal_rows(csv_path: Path) -> dict[str, dict[str, float]]:
    import csv

    with open(csv_path, newline="") as f:
        return {r["surface"]: {k: float(v) for k, v in r.items() if k != "surface" and v}
                for r in csv.DictReader(f)}


def test_thermal_on_a_double_sided_gltf_exchanges_on_both_sides(tmp_path):
    from radiosity.cli.app import app

    scene = box_with_a_plate(tmp_path / "box.gltf", light=False)
    out = tmp_path / "heat.csv"
    r = CliRunner().invoke(app, ["thermal", str(scene), "--surfaces", str(_spec(tmp_path / "s.csv")),
                                 "--patches", "150", "-o", str(out)])
    assert r.exit_code == 0, r.output
    rows = _thermal_rows(out)
    # black surfaces: a flat plate sees only the walls, so each side's net flux is
    # sigma (T_plate^4 - T_walls^4), and the plate loses heat from both faces
    q = SIGMA * (400.0 ** 4 - 300.0 ** 4)
    back = f"{PLATE} (back)"
    assert set(rows) >= {PLATE, back}
    for side in (PLATE, back):
        assert rows[side]["flux_W_m2"] == pytest.approx(q, rel=0.02)
        assert rows[side]["area"] == pytest.approx(0.25, rel=1e-6)
    assert rows[PLATE]["heat_W"] + rows[back]["heat_W"] == pytest.approx(2 * 0.25 * q, rel=0.02)


def test_thermal_on_one_side_only_when_asked(tmp_path):
    """The contrast of the test above: two_sided=False leaves the plate one face."""
    from radiosity.io import load_scene
    from radiosity.studies.thermal import SurfaceSpec, thermal

    sc = load_scene(str(box_with_a_plate(tmp_path / "box.gltf", light=False)))
    specs = {s.name: SurfaceSpec(s.name, 1.0, 400.0 if s.name == PLATE else 300.0) for s in sc.surfaces}
    # one-sided, the plate's back is a hole to the surroundings: at the walls' temperature
    both = thermal(sc, specs, patches=120, ambient_temperature=300.0)
    one = thermal(sc, specs, patches=120, two_sided=False, ambient_temperature=300.0)
    assert f"{PLATE} (back)" in both.surfaces and f"{PLATE} (back)" not in one.surfaces
    plate_heat = lambda r: sum(h for n, h in zip(r.surfaces, r.heat) if n.startswith(PLATE))  # noqa: E731
    assert plate_heat(both) == pytest.approx(2 * plate_heat(one), rel=0.03)


def _what_the_stages_saw(prepared):
    sc = prepared.scene
    return (tuple((s.name, s.material, s.back_of, bool(s.two_sided)) for s in sc.surfaces),
            tuple(repr(light) for light in sc.lights), sc.units)


def test_every_command_prepares_the_same_scene(tmp_path, monkeypatch):
    from radiosity.cli.app import app
    from radiosity.pipeline import stages

    seen = {}
    command = ["?"]
    prepare = stages.prepare_scene

    def spy(scene, settings=None, notify=None):
        prepared = prepare(scene, settings, notify)
        seen.setdefault(command[0], []).append(_what_the_stages_saw(prepared))
        return prepared

    monkeypatch.setattr(stages, "prepare_scene", spy)
    f = str(box_with_a_plate(tmp_path / "box.gltf"))
    small = ["--patches", "60"]
    image = ["--width", "16", "--height", "16", "--spp", "1", "-q"]
    (tmp_path / "jobs.toml").write_text(
        f'[[job]]\nname = "one"\nscene = "{f}"\npatches = 60\nspp = 1\nwidth = 16\nheight = 16\n')
    runs = {
        "render": ["render", f, *small, *image, "-o", str(tmp_path / "r.png")],
        "render --save-result": ["render", f, *small, *image, "-o", str(tmp_path / "b.png"),
                                 "--save-result", str(tmp_path / "b.npz")],
        "info": ["info", f, *small],
        "viewfactors": ["viewfactors", f, *small, "-q", "-o", str(tmp_path / "vf.json")],
        "thermal": ["thermal", f, "--surfaces", str(_spec(tmp_path / "s.csv")), *small,
                    "--method", "hemicube", "-o", str(tmp_path / "t.csv")],
        "photometry": ["photometry", f, *small, "--work-plane", "0.2", "--border", "0.1", "-q",
                       "--work-plane-csv", str(tmp_path / "p.csv")],
        "design": ["design", f, *small, "--target", "floor=1", "-q", "--report", str(tmp_path / "d.csv")],
        "batch": ["batch", str(tmp_path / "jobs.toml"), "-q", "-o", str(tmp_path / "batch")],
    }
    for name, argv in runs.items():
        command[0] = name
        r = CliRunner().invoke(app, argv)
        assert r.exit_code == 0, (name, r.output)
    assert set(seen) == set(runs)
    views = {name: set(v) for name, v in seen.items()}
    first = views["render"]
    assert all(v == first for v in views.values()), views
    (surfaces, lights, units), = first
    assert (f"{PLATE} (back)", "glow", PLATE, True) in surfaces
    assert len(lights) == 1 and units == "m"
