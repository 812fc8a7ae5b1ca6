"""Running the ``radiosity`` command out of Blender's process: the command line, the
progress lines it prints, a job that never blocks the caller, and the environment
(a venv with the package) the add-on can make for it.

Standard library only (no bpy): Blender's Python must not import the solver (its
embreex binds to a distribution's Embree 3, which clashes with Blender's own).
"""
from __future__ import annotations

import json
import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

# Quality presets, in the solver's own options. Draft is for looking at the light while
# arranging a scene; final is what a bake that ships is made with.
PRESETS = {
    "DRAFT": ["--patches", "1500"],
    "FINAL": ["--patches", "8000"],
}

# How far each of the solver's stages takes the whole run (for one progress bar).
_STAGE_SPAN = {"form factors": (0.05, 0.75), "solve": (0.75, 0.95), "refine": (0.75, 0.95),
               "links": (0.05, 0.75)}

_LINE = re.compile(r"^(?P<stage>[a-z][a-z _-]*): (?P<rest>.*)$")
_COUNT = re.compile(r"(?P<done>\d+)/(?P<total>\d+) \((?P<pct>\d+)%\)")
_LEFT = re.compile(r"about (?P<left>\d+(?:\.\d+)?) s left")


@dataclass
class Progress:
    """What the add-on shows: the stage, the fraction of the whole run, time left."""
    stage: str = "starting"
    fraction: float = 0.0
    seconds_left: float | None = None
    lines: list = field(default_factory=list)


def parse_line(line: str, progress: Progress) -> Progress:
    """Update ``progress`` from one line of the solver's output.

    Two forms: the JSON lines of ``--progress-format json`` (``{"stage": ...,
    "fraction": ..., "seconds_left": ...}``) and the plain lines the command prints
    when its output is not a terminal (``form factors: 120/400 (30%), 12 s, about
    28 s left``). Anything else is kept as a log line and changes nothing.
    """
    text = line.strip()
    if not text:
        return progress
    progress.lines.append(text)
    del progress.lines[:-200]
    stage, frac, left = None, None, None
    if text.startswith("{"):
        try:
            rec = json.loads(text)
        except ValueError:
            rec = None
        if isinstance(rec, dict) and "stage" in rec:
            stage = str(rec["stage"]).replace("_", " ")
            frac = rec.get("fraction")
            left = rec.get("seconds_left")
    else:
        m = _LINE.match(text)
        if m and m.group("stage") not in ("warning", "error"):
            stage = m.group("stage").strip()
            c = _COUNT.search(m.group("rest"))
            if c:
                frac = int(c.group("pct")) / 100.0
            t = _LEFT.search(m.group("rest"))
            if t:
                left = float(t.group("left"))
    if stage is None:
        return progress
    lo, hi = _STAGE_SPAN.get(stage, (progress.fraction, progress.fraction))
    progress.stage = stage
    if frac is not None:
        progress.fraction = max(progress.fraction, lo + (hi - lo) * float(frac))
    else:
        progress.fraction = max(progress.fraction, lo)
    progress.seconds_left = None if left is None else float(left)
    return progress


class Job:
    """A command run in the background; :meth:`poll` never blocks.

    A reader thread moves the output lines to a queue (threads may not touch bpy, so
    it does nothing else); the caller (a modal operator's timer) drains it.
    """

    def __init__(self, argv, cwd=None, env=None):
        self.argv = [str(a) for a in argv]
        self.progress = Progress()
        self.returncode = None
        self.cancelled = False
        self.started = time.monotonic()
        self._lines: queue.Queue = queue.Queue()
        self.proc = subprocess.Popen(self.argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     text=True, bufsize=1, errors="replace")
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self._lines.put(line)
        self.proc.stdout.close()

    def poll(self) -> bool:
        """Take in what was printed; True once the command has ended."""
        while True:
            try:
                parse_line(self._lines.get_nowait(), self.progress)
            except queue.Empty:
                break
        if self.proc.poll() is None:
            return False
        self._reader.join(timeout=5)
        while not self._lines.empty():
            parse_line(self._lines.get_nowait(), self.progress)
        self.returncode = self.proc.returncode
        return True

    def wait(self, interval: float = 0.2) -> int:
        while not self.poll():
            time.sleep(interval)
        return self.returncode

    def cancel(self) -> None:
        self.cancelled = True
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def error_text(self) -> str:
        """The command's last words: its one-line error, if it gave one."""
        lines = self.progress.lines
        for text in reversed(lines):
            if text.lower().startswith("error"):
                return text
        return lines[-1] if lines else f"exit status {self.returncode}"


def find_executable(preference: str = "") -> str | None:
    """The ``radiosity`` command: the preference (a file, or a venv folder), else on PATH."""
    if preference:
        p = os.path.abspath(os.path.expanduser(preference))
        if os.path.isdir(p):
            for sub in (("bin", "radiosity"), ("Scripts", "radiosity.exe")):
                cand = os.path.join(p, *sub)
                if os.path.isfile(cand):
                    return cand
            return None
        return p if os.path.isfile(p) else None
    return shutil.which("radiosity")


def venv_commands(folder: str, package: str = "radiosity", python: str | None = None):
    """The two commands that make a venv at ``folder`` and install ``package`` (a pip
    requirement or a local path) into it, and the executable they leave."""
    py = python or shutil.which("python3") or sys.executable
    bindir = "Scripts" if os.name == "nt" else "bin"
    pip = os.path.join(folder, bindir, "python")
    return ([[py, "-m", "venv", folder], [pip, "-m", "pip", "install", package]],
            os.path.join(folder, bindir, "radiosity"))


_JSON_SUPPORT: dict = {}


def supports_json_progress(exe: str) -> bool:
    """Whether this ``radiosity`` has ``render --progress-format json`` (asked once per
    executable; an older one gets the plain lines, which parse too)."""
    if exe not in _JSON_SUPPORT:
        try:
            r = subprocess.run([exe, "render", "--help"], capture_output=True, text=True,
                               timeout=120, env={**os.environ, "COLUMNS": "200"})
            _JSON_SUPPORT[exe] = "--progress-format" in (r.stdout + r.stderr)
        except (OSError, subprocess.SubprocessError):
            _JSON_SUPPORT[exe] = False
    return _JSON_SUPPORT[exe]


def render_command(exe: str, scene: str, export: str, preview: str, *, quality="DRAFT",
                   extra=(), sky=None, save_result=None, light_groups=(),
                   lightmap=False, method=None, json_progress=False) -> list:
    """The ``radiosity render`` command line for a bake."""
    argv = [exe, "render", scene, "-o", preview, "--export", export,
            "--width", "64", "--height", "64", "--spp", "1", "--no-specular"]
    if json_progress:
        argv += ["--progress-format", "json"]
    argv += PRESETS[quality]
    if method:
        argv += ["--method", method]
    if sky is not None:
        argv += ["--sky", "uniform:" + ",".join(f"{c:.6g}" for c in sky)]
    if save_result:
        argv += ["--save-result", save_result]
        for name, members in light_groups:
            argv += ["--light-groups", f"{name}={','.join(members)}"]
    if lightmap:
        argv += ["--lightmap"]
    return argv + list(extra)


def relight_command(exe: str, basis: str, export: str, preview: str) -> list:
    """``radiosity relight``: every light group's radiance as its own attribute, from a
    basis saved by ``render --save-result`` (no new solve)."""
    return [exe, "relight", basis, "-o", preview, "--export", export]
