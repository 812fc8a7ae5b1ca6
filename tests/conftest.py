"""Fixtures shared across the suite, and its markers.

Markers (registered in pyproject.toml):

- ``slow``: over about 1.5 s each on the 2-core machine, warm;
  ``python -m pytest -m "not slow"`` is the everyday loop (under a minute).
- ``cli``: runs the ``radiosity`` command in a subprocess.
- ``browser``: needs Node.js and the packages of ``tests/js`` (and Chromium
  for screenshots); installed by ``.ci/setup-web``, skipped without them.

The tests mirror the package: ``tests/<room>/`` holds the tests of
``src/radiosity/<room>/``, top-level modules have theirs at the top.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def cornell_scene():
    """The built-in measured Cornell box (a Scene; do not modify it)."""
    from radiosity.io import load_scene
    return load_scene("cornell-box")


@pytest.fixture(scope="session")
def cornell_mesh_300(cornell_scene):
    """The Cornell box meshed into about 300 patches (one element each)."""
    from radiosity.meshing import mesh_scene
    return mesh_scene(cornell_scene, patches=300)


JS = Path(__file__).resolve().parent / "js"
SETUP = "run .ci/setup-web to install it"


@pytest.fixture(scope="session")
def browser_tools() -> tuple[str, str]:
    """``(node, chromium)`` executables for the viewer's screenshots, else skip."""
    node = shutil.which("node")
    if node is None:
        pytest.skip(f"node is not installed ({SETUP})")
    version = subprocess.run([node, "--version"], capture_output=True, text=True).stdout
    if int(version.strip().lstrip("v").split(".")[0] or 0) < 20:
        pytest.skip(f"node {version.strip()} is too old for playwright-core (needs 20 or newer)")
    if not (JS / "node_modules" / "playwright-core" / "package.json").is_file():
        pytest.skip(f"npm package playwright-core is not installed in tests/js ({SETUP})")
    for candidate in (os.environ.get("CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if candidate and os.access(candidate, os.X_OK):
            return node, candidate
    pytest.skip(f"chromium is not installed ({SETUP})")


@pytest.fixture(scope="session")
def screenshot(browser_tools):
    """``shoot(model, views, size="320x240", query="") -> report``: the built-in
    viewer serving ``model``, photographed by tests/js/screenshot.mjs in Chromium.

    ``views`` maps ``"yaw,pitch,zoom"`` to the PNG path to write; the report is
    the script's JSON (``info``, ``console``, ...).
    """
    node, chromium = browser_tools

    def shoot(model: Path, views: dict, size: str = "320x240", query: str = "") -> dict:
        from radiosity.viewer import serve

        srv, url = serve(model)
        try:
            proc = subprocess.run(
                [node, str(JS / "screenshot.mjs"), url + query,
                 *[f"{view}={path}" for view, path in views.items()],
                 "--size", size, "--chromium", chromium, "--timeout", "45000"],
                capture_output=True, text=True, timeout=120)
        finally:
            srv.shutdown()
            srv.server_close()
        lines = proc.stdout.strip().splitlines()
        report = json.loads(lines[-1]) if lines else {}
        assert proc.returncode == 0, (report.get("error"), report.get("console"),
                                      proc.stderr[-2000:])
        return report

    return shoot


@pytest.fixture
def tripwires(monkeypatch):
    """Loading, meshing or solving a scene fails the test: for options refused before any work."""
    import radiosity.io
    import radiosity.meshing
    import radiosity.pipeline.runner

    def wire(name):
        def reached(*a, **k):
            raise AssertionError(f"{name} was reached")
        return reached

    monkeypatch.setattr(radiosity.io, "load_scene", wire("load_scene"))
    monkeypatch.setattr(radiosity.meshing, "mesh_scene", wire("mesh_scene"))
    monkeypatch.setattr(radiosity.pipeline.runner, "solve_scene", wire("solve_scene"))


def _closed_box(rho, light, n=1.0, *, extra=(), materials=None):
    """A closed cube [0, n]^3 of faces turned inward, one grey material ``m`` of reflectance
    ``rho``, lit by ``light`` (or ``None``); ``extra`` surfaces and ``materials`` join it."""
    import numpy as np

    from radiosity.scene import Camera, Material, Scene, Surface

    def p(*v):
        return tuple(n * np.array(v, float))

    faces = {"floor": [p(0, 0, 0), p(0, 0, 1), p(1, 0, 1), p(1, 0, 0)],
             "ceiling": [p(0, 1, 0), p(1, 1, 0), p(1, 1, 1), p(0, 1, 1)],
             "left": [p(0, 0, 0), p(0, 1, 0), p(0, 1, 1), p(0, 0, 1)],
             "right": [p(1, 0, 0), p(1, 0, 1), p(1, 1, 1), p(1, 1, 0)],
             "back": [p(0, 0, 1), p(0, 1, 1), p(1, 1, 1), p(1, 0, 1)],
             "front": [p(0, 0, 0), p(1, 0, 0), p(1, 1, 0), p(0, 1, 0)]}
    surfaces = [Surface.from_polygons(k, "m", [f]) for k, f in faces.items()] + list(extra)
    camera = Camera((0.5 * n, 0.5 * n, 0.05 * n), (0.5 * n, 0.5 * n, n), fov=90, width=8,
                    height=8)
    return Scene(surfaces, {"m": Material("m", diffuse=rho), **(materials or {})}, camera,
                 lights=() if light is None else (light,))


@pytest.fixture(scope="session")
def closed_box():
    """:func:`_closed_box`: a closed, inward-facing cube lit by a light, to build on."""
    return _closed_box
