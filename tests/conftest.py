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
