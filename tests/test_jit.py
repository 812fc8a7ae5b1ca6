"""The kernels' numba cache: keyed to the package's numba sources, and still hit across processes."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import radiosity
from radiosity import jit

SRC = Path(radiosity.__file__).resolve().parent.parent


@pytest.fixture
def package_copy(tmp_path):
    root = tmp_path / "radiosity"
    shutil.copytree(jit.PACKAGE_ROOT, root, ignore=shutil.ignore_patterns("__pycache__", "static"))
    return root


def test_key_follows_the_numba_modules_only(package_copy):
    key = jit.source_key(package_copy)
    assert key == jit.source_key()             # the copy has the package's sources
    assert len(key) == 16 and set(key) <= set("0123456789abcdef")
    # a jitted callee in another file than its callers: the hazard this guards against
    geometry = package_copy / "geometry.py"
    geometry.write_text(geometry.read_text() + "\n# edited\n")
    edited = jit.source_key(package_copy)
    assert edited != key
    # modules that do not use numba do not invalidate the compiled kernels
    errors = package_copy / "errors.py"
    errors.write_text(errors.read_text() + "\n# edited\n")
    assert jit.source_key(package_copy) == edited
    # a module starting to use numba joins the key
    errors.write_text(errors.read_text() + "from .jit import njit\n")
    assert jit.source_key(package_copy) != edited


def test_cache_dir_is_under_numba_cache_dir_when_set(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert jit.cache_dir("0123456789abcdef") == tmp_path / "radiosity-0123456789abcdef"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform.startswith("linux"):
        assert jit.cache_dir("k") == tmp_path / "xdg" / "radiosity" / "numba" / "k"


def test_decoration_leaves_numba_config_alone():
    from numba.core import config

    before = config.CACHE_DIR

    @jit.njit
    def twice(x):
        return 2 * x

    assert config.CACHE_DIR == before
    target = jit._writable_cache_dir()
    if target is not None:
        assert Path(twice.stats.cache_path).is_relative_to(target)


_PROBE = """
import json
import numpy as np
from radiosity import jit
from radiosity.geometry import clip_polygon
square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
out = np.empty((8, 3))
k = clip_polygon(square, 4, np.array([-1.0, 1.0, 1.0, -1.0]), out)
s = clip_polygon.stats
print(json.dumps({"k": int(k), "hits": sum(s.cache_hits.values()),
                  "misses": sum(s.cache_misses.values()), "dir": str(jit.cache_dir())}))
"""


def _probe(env):
    run = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_second_process_loads_from_the_keyed_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path),
               PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    first = _probe(env)
    assert first["k"] == 4 and first["misses"] == 1 and first["hits"] == 0
    keyed = Path(first["dir"])
    assert keyed.parent == tmp_path and keyed.name == f"radiosity-{jit.source_key()}"
    assert any(keyed.rglob("geometry.clip_polygon-*.nbi"))
    assert any(keyed.rglob("geometry.clip_polygon-*.nbc"))
    second = _probe(env)
    assert second["hits"] == 1 and second["misses"] == 0


@pytest.mark.parametrize("idle", [True, False])
def test_prune_keeps_the_most_recent_key_directories(tmp_path, idle):
    import time

    last = time.time() - (jit.PRUNE_AGE_S + 60 if idle else 60)
    dirs = []
    for i in range(jit.KEEP_KEYS + 3):
        d = tmp_path / f"radiosity-{i:016x}"
        d.mkdir()
        os.utime(d, (last - i, last - i))
        dirs.append(d)
    other = tmp_path / "site-packages_0123"       # numba's own entries are never touched
    other.mkdir()
    current = tmp_path / f"radiosity-{'f' * 16}"
    current.mkdir()
    jit._prune(current)
    assert current.exists() and other.exists()
    # a key used within the hour may still be in use by a running process
    assert [d.exists() for d in dirs] == [True] * jit.KEEP_KEYS + [not idle] * 3


def test_importing_the_package_does_not_import_numba():
    code = "import sys, radiosity, radiosity.jit; print('numba' in sys.modules)"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"
