"""Every file of the hostile corpus (tests/io/hostile/) through the real command line.

Each one, with ``radiosity info`` and ``radiosity render -o``, must exit non-zero
with one clear line on stderr (no traceback, no "internal error"), write
nothing, and take under 2 s of wall time, interpreter start included (the
issue's bound for any file under 10 KB). A run over 2 s is tried once more
and the faster counts: the machine is shared, the bound is the program's.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

HOSTILE = Path(__file__).parent / "io" / "hostile"
FILES = sorted(p for p in HOSTILE.iterdir() if p.is_file() and p.suffix != ".py")
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _run(args, cwd):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("RADIOSITY_DEBUG", None)
    start = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "radiosity", *args], capture_output=True,
                       text=True, cwd=cwd, env=env, timeout=60)
    return p, time.perf_counter() - start


def test_the_corpus_is_there():
    assert len(FILES) >= 10 and all(p.stat().st_size < 10_000 for p in FILES)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["info", "render"])
@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_hostile_file_is_one_clear_line(path, command, tmp_path):
    args = [command, str(path)] + (["-o", str(tmp_path / "out.png"), "--quiet"]
                                   if command == "render" else [])
    p, seconds = _run(args, tmp_path)
    if seconds > 2.0:
        p, again = _run(args, tmp_path)
        seconds = min(seconds, again)
    assert p.returncode not in (0, None), (p.returncode, p.stderr)
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("error: "), p.stderr
    assert "Traceback" not in p.stderr and "internal error" not in p.stderr, p.stderr
    assert str(path) in p.stderr or path.name in p.stderr, p.stderr      # names the file
    assert list(tmp_path.iterdir()) == []                                # nothing written
    assert seconds < 2.0, f"{seconds:.2f} s"
