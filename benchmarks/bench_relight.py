"""Relighting a solved basis against solving the mix again, at 256x256.

    python benchmarks/bench_relight.py [--patches 3000 --split 6] [--quick]

The Cornell box with a point light added (two light groups: the ceiling light
and the lamp), ``--patches`` patches each cut into ``--split``^2 elements
(the defaults: about 3,000 x 36 = 108,000 elements), 256x256 at 4 samples per
pixel. Times, in seconds:

- the basis: one solve of both groups (:func:`radiosity.studies.relighting.solve_basis`);
- a fresh run of one mix (the scene with its emitters scaled, solved again);
- relight in memory, the same camera (the weighted sum of the group images);
- load the saved ``.npz`` and relight, the same camera;
- ``radiosity relight FILE --set ...`` as a command, in a fresh process
  (interpreter start and imports included);
- relight through another camera (the mixed element radiosity rasterized).

and the relative L1 difference of the relit image from the fresh run, and the
speed-up. ``--quick``: 200 patches, split 2, to check the script runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import radiosity
from radiosity.lights import PointLight
from radiosity.studies.relighting import load_basis, relight, save_basis, scaled_scene, solve_basis
from radiosity.scene import Camera


def _timed(f, repeat=1):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patches", type=int, default=3000)
    ap.add_argument("--split", type=int, default=6)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.quick:
        a.patches, a.split = 200, 2
    scene = radiosity.load("cornell-box")
    scene.lights = (PointLight((278, 420, 220), 3e4, name="lamp"),)
    camera = Camera((278, 273, -800), (278, 273, 280), (0, 1, 0), 39, a.size, a.size)
    other = Camera((100, 300, -300), (300, 200, 300), (0, 1, 0), 50, a.size, a.size)
    settings = radiosity.Settings(patches=a.patches, element_split=a.split, spp=4,
                                  discontinuities=False, tol=1e-9, camera=camera)
    mix = {"light": (2.5, 2.0, 1.5), "lamp": 0.25}
    t_basis, basis = _timed(lambda: solve_basis(scene, settings))
    t_fresh, fresh = _timed(lambda: radiosity.run(scaled_scene(scene, mix), settings))
    t_mem, image = _timed(lambda: relight(basis, mix), repeat=5)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "basis.npz"
        save_basis(basis, path)
        size = path.stat().st_size
        t_file, _ = _timed(lambda: relight(load_basis(path), mix), repeat=3)
        cmd = [sys.executable, "-m", "radiosity", "relight", str(path), "-o",
               str(Path(tmp) / "relit.png"), "--set", "light=2.5,2,1.5", "--set", "lamp=0.25"]
        env = dict(os.environ, PYTHONWARNINGS="ignore")
        t_cli, _ = _timed(lambda: subprocess.run(cmd, check=True, capture_output=True, env=env),
                          repeat=3)
    t_other, _ = _timed(lambda: relight(basis, mix, other))
    err = float(np.abs(image.astype(np.float64) - fresh.image).sum()
                / np.abs(fresh.image).sum())
    m = basis.mesh
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{m.n_patches:,} patches, {m.n_elements:,} elements, {len(basis.groups)} groups, "
          f"{a.size}x{a.size} at 4 spp; basis file {size / 2**20:.1f} MiB")
    rows = [("solve the basis (both groups, one solve)", t_basis),
            ("fresh run of the mix", t_fresh),
            ("relight in memory, same camera", t_mem),
            ("load .npz + relight, same camera", t_file),
            ("`radiosity relight` command, fresh process", t_cli),
            ("relight through another camera", t_other)]
    print(f"| {'step':<44} | {'seconds':>9} | {'vs fresh run':>12} |")
    print(f"|{'-' * 46}|{'-' * 11}|{'-' * 14}|")
    for name, t in rows:
        print(f"| {name:<44} | {t:9.4f} | {t_fresh / t:11.3g}x |")
    print(f"relit vs fresh run: relative L1 {err:.2e}")


if __name__ == "__main__":
    main()
