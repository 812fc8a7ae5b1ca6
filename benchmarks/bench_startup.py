"""The fixed cost of a run: a per-stage time table, whole processes, medians of 5.

    python benchmarks/bench_startup.py [--repeat 5] [--scene tests/data/cornell_box.obj]

``--src DIR`` runs another source tree's package (an older commit's
``git archive``) for a before/after in one sitting. Rows: the bare interpreter (``python -c pass``), an option error (``radiosity
render --patches 0``: refused before any work), ``radiosity --version`` (the CLI imported), the
tiny run (50 patches, 16 x 16 pixels) and the default run (PNG out). Each is a
fresh process, timed from outside (``process s``, and its ``CPU s``, user +
system, which a loaded machine disturbs less); the runs are also timed
from inside by a child that imports the CLI, runs it with ``--stats`` and
reports: the import, the pipeline's own stages (mesh, form factors, solve,
render), what is left of the command (reading the scene, framing, option
checks, writing the PNG), and, across the stages, the time spent loading
compiled kernels from numba's disk cache (with their number) and building
Embree scenes (with their number). The numba cache is warmed by one run first;
the figures are medians of ``--repeat`` runs. Say the machine's load
(``uptime``) beside the figures: timings on a shared machine swing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--patches", "50", "--width", "16", "--height", "16"]


def child(argv: list[str]) -> None:
    """Run the CLI in this process and print what each part took, as JSON."""
    t0 = time.perf_counter()
    import numba.core.caching as caching          # noqa: F401  (timed below, not here)
    t_numba = time.perf_counter() - t0
    loads = {"n": 0, "s": 0.0}
    original = caching.Cache.load_overload

    def load_overload(self, *a, **k):
        t = time.perf_counter()
        try:
            return original(self, *a, **k)
        finally:
            loads["n"] += 1
            loads["s"] += time.perf_counter() - t

    caching.Cache.load_overload = load_overload
    t1 = time.perf_counter()
    try:
        import radiosity.cli.app as cli          # the package layout since issue 23
    except ImportError:
        import radiosity.cli as cli
    t_import = time.perf_counter() - t1 + t_numba
    builds = {"n": 0, "s": 0.0}
    try:
        import radiosity.rays as rays

        init = rays.RayScene.__init__

        def timed_init(self, *a, **k):
            t = time.perf_counter()
            try:
                return init(self, *a, **k)
            finally:
                builds["n"] += 1
                builds["s"] += time.perf_counter() - t

        rays.RayScene.__init__ = timed_init
        t_import += 0.0
    except ImportError:
        pass
    with tempfile.TemporaryDirectory() as tmp:
        stats = Path(tmp) / "stats.json"
        sys.argv = ["radiosity", *argv, "--stats", str(stats), "-q"]
        t2 = time.perf_counter()
        try:
            cli.app()                  # what cli.main runs, before it ends the process
        except SystemExit as e:
            if e.code not in (0, None):
                raise
        t_main = time.perf_counter() - t2
        timings = json.loads(stats.read_text())["timings"]
    stages = {k: float(timings.get(k, 0.0)) for k in ("mesh", "form_factors", "solve", "render")}
    print(json.dumps({"import": t_import, **stages,
                      "rest": t_main - sum(stages.values()),
                      "kernels": loads["n"], "kernel_s": loads["s"],
                      "embree": builds["n"], "embree_s": builds["s"]}))
    end = getattr(cli, "_end_now", None)       # and end it as the command does
    if end is not None:
        end(0)


ENV = dict(os.environ)
# a user's installed package has its bytecode cached; without it every module is
# compiled again in every process (0.2 s of CPU for radiosity's own on the 2-core machine)
ENV.pop("PYTHONDONTWRITEBYTECODE", None)


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _process(cmd: list[str]) -> tuple[float, float, str]:
    """Wall and CPU seconds of a fresh process running ``cmd``, and its stdout."""
    t, c = time.perf_counter(), _cpu()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=ENV)
    return time.perf_counter() - t, _cpu() - c, p.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scene", default="tests/data/cornell_box.obj")
    ap.add_argument("--src", help="run this source tree's radiosity package instead (its src/ "
                    "folder first on PYTHONPATH), e.g. an older commit's `git archive`")
    ap.add_argument("--child", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.src:
        ENV["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(args.src).resolve() / "src"),
                                                         ENV.get("PYTHONPATH")]))
    if args.child is not None:
        child(args.child)
        return
    py = sys.executable
    out = os.path.join(tempfile.mkdtemp(), "out.png")
    runs = {"tiny run": ["render", args.scene, "-o", out, *TINY],
            "default run": ["render", args.scene, "-o", out]}
    for argv in runs.values():                     # warm the numba cache and the disk
        _process([py, __file__, "--child", *argv])
    plain = {"python -c pass": [py, "-c", "pass"],
             "option error": [py, "-m", "radiosity", "render", args.scene, "-o", out,
                              "--patches", "0"],
             "import the CLI": [py, "-m", "radiosity", "--version"]}
    cols = ["process s", "CPU s", "import s", "mesh s", "form factors s", "solve s", "render s",
            "rest s", "kernel loads s (n)", "Embree builds s (n)"]
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average {' '.join(load)}; medians of {args.repeat} processes"
          + (f"; package from {args.src}" if args.src else ""))
    print("| what | " + " | ".join(cols) + " |")
    print("|---|" + "---|" * len(cols))
    for name, cmd in plain.items():
        times = [_process(cmd)[:2] for _ in range(args.repeat)]
        t, c = (statistics.median(x[k] for x in times) for k in (0, 1))
        print(f"| {name} | {t:.2f} | {c:.2f} |" + " |" * (len(cols) - 2))
    for name, argv in runs.items():
        rows = []
        for _ in range(args.repeat):
            t, c, text = _process([py, __file__, "--child", *argv])
            rows.append({"process": t, "cpu": c, **json.loads(text.strip().splitlines()[-1])})
        m = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        print(f"| {name} | {m['process']:.2f} | {m['cpu']:.2f} | {m['import']:.2f} | {m['mesh']:.2f} | "
              f"{m['form_factors']:.2f} | {m['solve']:.2f} | {m['render']:.2f} | {m['rest']:.2f} | "
              f"{m['kernel_s']:.2f} ({m['kernels']:.0f}) | {m['embree_s']:.2f} ({m['embree']:.0f}) |")


if __name__ == "__main__":
    main()
