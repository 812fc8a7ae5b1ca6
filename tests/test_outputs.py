"""radiosity.export: a solved result to glTF, lightmaps and statistics, checked before writing."""

import json

import numpy as np
import pytest

import radiosity


@pytest.fixture(scope="module")
def solved():
    return radiosity.run("cornell-box", radiosity.Settings(patches=150, spp=1, solver="shooting"))


def test_export_writes_gltf_and_stats_the_cli_way(solved, tmp_path):
    glb, stats = tmp_path / "box.glb", tmp_path / "stats.json"
    written = radiosity.export(solved, glb, stats=stats)
    assert written == [glb, stats]
    assert glb.read_bytes()[:4] == b"glTF"
    s = json.loads(stats.read_text())
    assert s["patches"] == solved.mesh.n_patches
    assert s["solver"] == "progressive"
    assert s["form_factors"]["nonzeros"] == solved.form_factors.nnz
    floor = solved.surface_radiance()["floor"]
    np.testing.assert_allclose(s["surfaces"]["floor"]["radiosity"], np.pi * floor, rtol=1e-12)


def test_export_refuses_before_writing_anything(solved, tmp_path):
    with pytest.raises(radiosity.RadiosityError, match="does not exist"):
        radiosity.export(solved, tmp_path / "box.glb", stats=tmp_path / "missing" / "s.json")
    with pytest.raises(radiosity.RadiosityError, match="give a glTF path"):
        radiosity.export(solved)
    with pytest.raises(radiosity.RadiosityError, match="unsupported export type"):
        radiosity.export(solved, tmp_path / "box.obj", stats=tmp_path / "s.json")
    assert list(tmp_path.iterdir()) == []


def test_one_output_directory_check_everywhere(tmp_path):
    """The CLI's option check, the export and stats writers and atomic writes: one rule, one line."""
    from typer.testing import CliRunner

    from radiosity.cli.app import app
    from radiosity.io.atomic import atomic_write_bytes
    from radiosity.pipeline.outputs import check_export, write_stats
    from radiosity.pipeline.runner import Result

    missing = tmp_path / "missing"
    (tmp_path / "folder.glb").mkdir()
    (tmp_path / "file").write_text("")
    stub = Result(None, None, None, None, None)          # refused before it is used
    for target, words in ((missing / "x.glb", f"the directory {missing} does not exist"),
                          (tmp_path / "file" / "x.glb",
                           f"the directory {tmp_path / 'file'} is not a directory"),
                          (tmp_path / "folder.glb", "is a directory")):
        for refuse in (lambda: check_export(target), lambda: write_stats(target, stub),
                       lambda: atomic_write_bytes(target, b"x"),
                       lambda: radiosity.export(stub, stats=target)):
            with pytest.raises(radiosity.RadiosityError) as info:
                refuse()
            assert str(info.value) == f"{target}: {words}"
        r = CliRunner().invoke(app, ["render", "cornell-box", "-o", str(tmp_path / "a.png"),
                                     "--export", str(target)])
        assert r.exit_code == 2 and r.stderr == f"error: --export {target}: {words}\n", r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.glb"]
