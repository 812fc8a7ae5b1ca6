"""Speed as a ratio: path-tracer time to reach our error / our whole-process time.

    python benchmarks/bench_vs_pathtracer.py [--runs 3] [-- extra radiosity render options]

1. Runs ``radiosity render cornell-box -o OUT.exr`` as a fresh process (the whole
   process: start-up, loading, meshing, form factors, solve, render, write), the
   best of ``--runs``, and measures its image error against the stored converged
   reference: relative L1 with radiance clamped at 1.
2. Reads the path tracer's error-versus-samples curve stored with the reference
   (Mitsuba 3, one render of N spp against the reference, with its wall time),
   fits error = a / sqrt(spp) and time = t0 + b * spp, and finds the samples, and
   so the time, the path tracer needs to reach our error.
3. Prints both and their ratio. The curve's timings were taken when the
   reference was made: for a like-for-like ratio, make the reference's curve
   and run this on the same, otherwise idle, machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from radiosity.io.images import read_exr

REF = Path(__file__).resolve().parent / "reference"


def relative_l1(a, b):
    a, b = np.minimum(a, 1.0), np.minimum(b, 1.0)
    return float(np.abs(a - b).sum() / b.sum())


def ours(runs: int, extra: list[str]) -> tuple[float, float]:
    best = np.inf
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "box.exr"
        for _ in range(runs):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "radiosity", "render", "cornell-box", "-o",
                            str(out), "-q", *extra], check=True)
            best = min(best, time.perf_counter() - t0)
        image = read_exr(out)
    ref = np.load(REF / "cornell_reference.npy")
    return best, relative_l1(image, ref)


def path_tracer_time_to(err: float, rows: list[dict]) -> tuple[float, float]:
    spp = np.array([r["spp"] for r in rows], float)
    e = np.array([r["rel_l1"] for r in rows], float)
    t = np.array([r["wall_s"] for r in rows], float)
    # Monte Carlo error falls as 1/sqrt(spp): fit a in log space on all points
    a = float(np.exp(np.mean(np.log(e) + 0.5 * np.log(spp))))
    need = (a / err) ** 2
    slope, t0 = np.polyfit(spp, t, 1)
    return need, float(t0 + slope * need)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("extra", nargs="*", help="options passed to radiosity render")
    args = ap.parse_args()
    meta = json.loads((REF / "cornell_reference.json").read_text())
    t_ours, err = ours(args.runs, args.extra)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; "
          f"radiosity render cornell-box {' '.join(args.extra)}")
    print("| path tracer sampler | spp to reach our error | its time s | our time s | our rel. L1 | ratio |")
    print("|---|---|---|---|---|---|")
    curves = {k: v for k, v in meta["error_curve"].items() if isinstance(v, list)}
    for sampler, rows in curves.items():
        need, t_pt = path_tracer_time_to(err, rows)
        print(f"| {sampler} | {need:.0f} | {t_pt:.1f} | {t_ours:.2f} | {err:.4f} | {t_pt / t_ours:.2f} |")
    floor = meta["error_curve"].get("reference_noise_floor")
    if floor:
        print(f"\nreference noise floor (rel. L1): {floor['rel_l1']:.4f}")


if __name__ == "__main__":
    main()
