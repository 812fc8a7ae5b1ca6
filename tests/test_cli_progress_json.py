"""``render --progress-format json``: the progress reports as one JSON object a line
(for programs that show them, like the Blender add-on)."""
import json

import pytest
from typer.testing import CliRunner

from radiosity.cli import app as cli


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_json_progress_gives_stage_fraction_and_time_left(capsys):
    clock = _Clock()
    p = cli._JsonProgress(clock=clock)
    p("form_factors", total=100)
    clock.t = 1.0
    p("form_factors", advance=25)                  # a quarter in 1 s: 3 s left
    rec = json.loads(capsys.readouterr().err.strip().splitlines()[-1])
    assert rec["stage"] == "form_factors"
    assert rec["fraction"] == pytest.approx(0.25)
    assert rec["seconds_left"] == pytest.approx(3.0)
    assert rec["text"] == "form factors: 25/100 (25%), 1 s, about 3 s left"


def test_json_progress_reports_at_most_twice_a_second(capsys):
    clock = _Clock()
    p = cli._JsonProgress(clock=clock)
    p("form_factors", total=100)
    for k in range(10):
        clock.t = 0.6 + 0.01 * k
        p("form_factors", advance=1)
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_json_progress_plan_is_a_json_line(capsys):
    cli._JsonProgress().plan("100 patches: about 1 s")
    assert json.loads(capsys.readouterr().err) == {"plan": "100 patches: about 1 s"}


def test_progress_format_other_than_text_or_json_is_a_usage_error(tmp_path):
    r = CliRunner().invoke(cli.app, ["render", "cornell-box", "-o", str(tmp_path / "x.png"),
                                     "--progress-format", "xml"])
    assert r.exit_code == 2
    assert not (tmp_path / "x.png").exists()
