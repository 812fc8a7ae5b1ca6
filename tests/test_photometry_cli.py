"""`radiosity photometry`: the work plane's figures, CSV and pictures; refusals in one line."""

import csv

import numpy as np
from typer.testing import CliRunner

from radiosity.cli.app import app

DATA = __import__("pathlib").Path(__file__).resolve().parent / "data"


def invoke(*args):
    return CliRunner().invoke(app, ["photometry", *map(str, args)])


def test_work_plane_csv_figures_and_pictures(tmp_path):
    from PIL import Image

    out = invoke("two-rooms", "--work-plane", "0.8", "--patches", "120", "-q",
                 "--work-plane-csv", tmp_path / "wp.csv", "--false-colour", tmp_path / "wp.png",
                 "--surfaces", tmp_path / "s.csv")
    assert out.exit_code == 0, out.output
    rows = [r for r in csv.reader(open(tmp_path / "wp.csv")) if r and not r[0].startswith("#")]
    lx = np.array([float(r[3]) for r in rows[1:]])
    avg = float(out.output.split("E_avg ")[1].split()[0])
    assert abs(avg - lx.mean()) <= 0.05 + 1e-9 * avg
    assert Image.open(tmp_path / "wp.png").size[0] > 100
    surf = {r["surface"]: r for r in csv.DictReader(open(tmp_path / "s.csv"))}
    assert float(surf["dark_room"]["illuminance_lx"]) < float(surf["lit_floor"]["illuminance_lx"])


def test_a_scene_without_units_is_refused_in_one_line():
    out = invoke(DATA / "cornell_box.obj", "--work-plane", "0.8", "-q")
    assert out.exit_code == 1
    assert "states no length unit" in out.output and "--units m" in out.output
    assert len(out.output.strip().splitlines()) == 1


def test_bad_options_are_usage_errors(tmp_path):
    for args in (["--work-plane", "-1"], ["--false-colour", tmp_path / "a.png"],
                 ["--work-plane", "0.8", "--false-colour", tmp_path / "a.jpg"],
                 ["--units", "furlong", "--work-plane", "0.8"], []):
        out = invoke("two-rooms", *args)
        assert out.exit_code == 2, (args, out.output)
