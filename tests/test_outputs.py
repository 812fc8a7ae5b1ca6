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
