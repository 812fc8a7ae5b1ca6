"""The Python API meets the command line's standard: a bad argument is one RadiosityError line.

radiosity.load, run, render, export and write_image (and the Camera and Settings
they take) refuse wrong types, negative or non-finite sizes, unknown names,
folders and missing files with a :class:`radiosity.RadiosityError` (never a
bare TypeError, ValueError, KeyError, AttributeError or numpy error), with one
line, before any work and without writing anything.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import radiosity
from radiosity.errors import ArgumentError

NAN = math.nan
IMG = np.zeros((4, 4, 3), np.float32)


@pytest.fixture(scope="module")
def result():
    return radiosity.run("cornell-box", radiosity.Settings(patches=60, spp=1, solver="shooting",
                                                           specular=False))


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "dir.obj").mkdir()
    (tmp_path / "dir.png").mkdir()
    (tmp_path / "dir.glb").mkdir()
    return tmp_path


# name -> fn(result, folder): each must raise a RadiosityError before any work
BAD = {
    "load None": lambda r, d: radiosity.load(None),
    "load a number": lambda r, d: radiosity.load(3),
    "load bytes": lambda r, d: radiosity.load(b"box.obj"),
    "load an empty name": lambda r, d: radiosity.load(""),
    "load an unknown name": lambda r, d: radiosity.load("no-such-builtin"),
    "load a missing file": lambda r, d: radiosity.load(d / "missing.obj"),
    "load a folder": lambda r, d: radiosity.load(d / "dir.obj"),
    "load the folder itself": lambda r, d: radiosity.load(d),
    "load a NUL byte": lambda r, d: radiosity.load("a\0b.obj"),
    "load allow_outside_files='yes'": lambda r, d: radiosity.load("cornell-box",
                                                                  allow_outside_files="yes"),
    "run None": lambda r, d: radiosity.run(None),
    "run a number": lambda r, d: radiosity.run(3),
    "run a missing file": lambda r, d: radiosity.run(d / "missing.glb"),
    "run a folder": lambda r, d: radiosity.run(d / "dir.obj"),
    "run an unknown name": lambda r, d: radiosity.run("no-such-builtin"),
    "run settings as a dict": lambda r, d: radiosity.run("cornell-box", {"patches": 5}),
    "run progress not callable": lambda r, d: radiosity.run("cornell-box", progress=3),
    "Settings patches -1": lambda r, d: radiosity.Settings(patches=-1),
    "Settings patches nan": lambda r, d: radiosity.Settings(patches=NAN),
    "Settings patches '10'": lambda r, d: radiosity.Settings(patches="10"),
    "Settings max_edge nan": lambda r, d: radiosity.Settings(max_edge=NAN),
    "Settings tol nan": lambda r, d: radiosity.Settings(tol=NAN),
    "Settings spp 0": lambda r, d: radiosity.Settings(spp=0),
    "Settings unknown solver": lambda r, d: radiosity.Settings(solver="nope"),
    "Settings unknown option": lambda r, d: radiosity.Settings(bogus=1),
    "Camera a 2-vector": lambda r, d: radiosity.Camera((0, 0), (0, 0, 1)),
    "Camera nan": lambda r, d: radiosity.Camera((0, 0, NAN), (0, 0, 1)),
    "Camera a string position": lambda r, d: radiosity.Camera("abc", (0, 0, 1)),
    "Camera fov a string": lambda r, d: radiosity.Camera((0, 0, 0), (0, 0, 1), fov="wide"),
    "Camera fov nan": lambda r, d: radiosity.Camera((0, 0, 0), (0, 0, 1), fov=NAN),
    "Camera width -1": lambda r, d: radiosity.Camera((0, 0, 0), (0, 0, 1), width=-1),
    "Camera width 2.5": lambda r, d: radiosity.Camera((0, 0, 0), (0, 0, 1), width=2.5),
    "render None": lambda r, d: radiosity.render(None),
    "render a number": lambda r, d: radiosity.render(3),
    "render a string camera": lambda r, d: radiosity.render(r, "front"),
    "render spp -1": lambda r, d: radiosity.render(r, spp=-1),
    "render spp nan": lambda r, d: radiosity.render(r, spp=NAN),
    "render spp '4'": lambda r, d: radiosity.render(r, spp="4"),
    "render an unknown interpolation": lambda r, d: radiosity.render(r, interpolation="nope"),
    "render an unknown option": lambda r, d: radiosity.render(r, bogus=1),
    "render crease nan": lambda r, d: radiosity.render(r, crease_angle_deg=NAN),
    "render settings as a dict": lambda r, d: radiosity.render(r, settings={}),
    "export None": lambda r, d: radiosity.export(None, d / "x.glb"),
    "export a number": lambda r, d: radiosity.export(3, d / "x.glb"),
    "export path a number": lambda r, d: radiosity.export(r, 3),
    "export stats a number": lambda r, d: radiosity.export(r, stats=3),
    "export a folder": lambda r, d: radiosity.export(r, d / "dir.glb"),
    "export stats a folder": lambda r, d: radiosity.export(r, stats=d / "dir.png"),
    "export a missing folder": lambda r, d: radiosity.export(r, d / "no" / "x.glb"),
    "export an unknown type": lambda r, d: radiosity.export(r, d / "x.obj"),
    "export an unknown interpolation": lambda r, d: radiosity.export(r, d / "x.glb",
                                                                     interpolation="nope"),
    "export crease nan": lambda r, d: radiosity.export(r, d / "x.glb", crease_angle_deg=NAN),
    "export crease a string": lambda r, d: radiosity.export(r, d / "x.glb",
                                                            crease_angle_deg="x"),
    "export crease -1": lambda r, d: radiosity.export(r, d / "x.glb", crease_angle_deg=-1),
    "export exposure nan": lambda r, d: radiosity.export(r, d / "x.glb", exposure=NAN),
    "export exposure a string": lambda r, d: radiosity.export(r, d / "x.glb", exposure="1"),
    "export lightmap 'yes'": lambda r, d: radiosity.export(r, d / "x.glb", lightmap="yes"),
    "export lightmap resolution -1": lambda r, d: radiosity.export(
        r, d / "x.glb", lightmap=True, lightmap_resolution=-1),
    "export lightmap resolution nan": lambda r, d: radiosity.export(
        r, d / "x.glb", lightmap=True, lightmap_resolution=NAN),
    "export lightmap resolution a string": lambda r, d: radiosity.export(
        r, d / "x.glb", lightmap=True, lightmap_resolution="big"),
    "write_image path None": lambda r, d: radiosity.write_image(None, IMG),
    "write_image path a number": lambda r, d: radiosity.write_image(3, IMG),
    "write_image a folder": lambda r, d: radiosity.write_image(d / "dir.png", IMG),
    "write_image a missing folder": lambda r, d: radiosity.write_image(d / "no" / "x.png", IMG),
    "write_image an unknown type": lambda r, d: radiosity.write_image(d / "x.txt", IMG),
    "write_image image None": lambda r, d: radiosity.write_image(d / "x.png", None),
    "write_image image a string": lambda r, d: radiosity.write_image(d / "x.png", "abc"),
    "write_image image a string (hdr)": lambda r, d: radiosity.write_image(d / "x.hdr", "abc"),
    "write_image image 1-D": lambda r, d: radiosity.write_image(d / "x.png", np.zeros(5)),
    "write_image image 4-D": lambda r, d: radiosity.write_image(d / "x.png",
                                                                np.zeros((2, 2, 2, 2))),
    "write_image image empty": lambda r, d: radiosity.write_image(d / "x.png",
                                                                  np.zeros((0, 4, 3))),
    "write_image image 5 channels": lambda r, d: radiosity.write_image(d / "x.png",
                                                                       np.ones((2, 2, 5))),
    "write_image image nan": lambda r, d: radiosity.write_image(d / "x.png",
                                                                np.full((2, 2, 3), NAN)),
    "write_image image nan (hdr)": lambda r, d: radiosity.write_image(d / "x.hdr",
                                                                      np.full((2, 2, 3), NAN)),
    "write_image image of objects": lambda r, d: radiosity.write_image(
        d / "x.png", np.array([[object()]])),
    "write_image image complex": lambda r, d: radiosity.write_image(
        d / "x.png", np.ones((2, 2, 3), complex)),
    "write_image image ragged": lambda r, d: radiosity.write_image(d / "x.png", [[1, 2], [3]]),
    "write_image exposure nan": lambda r, d: radiosity.write_image(d / "x.png", IMG,
                                                                   exposure=NAN),
    "write_image exposure a string": lambda r, d: radiosity.write_image(d / "x.png", IMG,
                                                                        exposure="1"),
    "write_image exposure None": lambda r, d: radiosity.write_image(d / "x.png", IMG,
                                                                    exposure=None),
    "write_image unknown tonemap": lambda r, d: radiosity.write_image(d / "x.png", IMG,
                                                                      tonemap="nope"),
    "write_image tonemap a list": lambda r, d: radiosity.write_image(d / "x.png", IMG,
                                                                     tonemap=[]),
}


@pytest.mark.parametrize("name", list(BAD))
def test_a_bad_argument_is_one_radiosity_error_before_any_work(name, result, folder,
                                                                monkeypatch):
    import radiosity.meshing
    import radiosity.pipeline.runner

    def reached(*a, **k):
        raise AssertionError("the work began")

    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", reached)
    monkeypatch.setattr(radiosity.meshing, "mesh_scene", reached)
    before = sorted(folder.rglob("*"))
    with pytest.raises(radiosity.RadiosityError) as info:
        BAD[name](result, folder)
    message = str(info.value)
    assert message and "\n" not in message, message
    assert "Traceback" not in message and "internal error" not in message
    assert sorted(folder.rglob("*")) == before                    # nothing written


def test_wrong_types_are_type_errors_too():
    # a caller that catches TypeError, as for Python's own, still catches them
    for fn in (lambda: radiosity.load(None), lambda: radiosity.write_image(3, IMG),
               lambda: radiosity.render(None), lambda: radiosity.run(3)):
        with pytest.raises(ArgumentError) as info:
            fn()
        assert isinstance(info.value, TypeError) and isinstance(info.value, radiosity.RadiosityError)


def test_a_huge_image_is_refused_with_one_line(tmp_path):
    huge = np.broadcast_to(np.float32(0), (1 << 17, 1 << 17, 3))    # 2^34 pixels, no storage
    start = time.perf_counter()
    with pytest.raises(radiosity.RadiosityError) as info:
        radiosity.write_image(tmp_path / "x.png", huge)
    assert "\n" not in str(info.value) and "larger than" in str(info.value)
    assert time.perf_counter() - start < 1
    assert list(tmp_path.iterdir()) == []
