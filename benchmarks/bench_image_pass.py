"""Error against time of the image passes on the Cornell box: mesh, direct, direct + final gather.

    python benchmarks/bench_image_pass.py [--patches N ...] [--spp S ...] [--gather G ...]
                                          [--light-samples L ...] [--repeat R] [--plot docs/images/image_pass.png]

Each row is one whole run (mesh, form factors, solve, image) in this process,
after one warm-up run that loads the compiled kernels; the time is the median
of ``--repeat`` runs. The error is the image's relative L1 against the
8192-spp path-traced reference (radiance clamped at 1, as
benchmarks/bench_accuracy.py), and the worst surface's mean radiance error
(per channel). ``flat wall`` is the pixel-to-pixel variation on a flat-lit
patch of the back wall: the standard deviation of the image's luminance
minus a quadratic fitted over a 24 x 24 pixel window (noise, not the smooth
fall-off), relative to the mean.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from radiosity.io import load_scene
from radiosity.pipeline.runner import Settings, run

REF = Path(__file__).resolve().parent / "reference"
LUMA = np.array([0.2126, 0.7152, 0.0722])
# a window on the back wall, lit evenly, away from the blocks' shadows (rows, columns)
WALL = (slice(70, 94), slice(140, 164))


def relative_l1(a, b):
    a, b = np.minimum(a, 1.0), np.minimum(b, 1.0)
    return float(np.abs(a - b).sum() / b.sum())


def wall_noise(image):
    """Relative std of luminance minus its best quadratic over the :data:`WALL` window."""
    y = image[WALL] @ LUMA
    r, c = np.mgrid[0:y.shape[0], 0:y.shape[1]]
    r, c = r.ravel() / y.shape[0], c.ravel() / y.shape[1]
    a = np.stack([np.ones_like(r), r, c, r * r, r * c, c * c], axis=1)
    coef, *_ = np.linalg.lstsq(a, y.ravel(), rcond=None)
    return float(np.std(y.ravel() - a @ coef) / y.mean())


def surface_error(res, meta):
    ours = res.surface_radiance()
    worst = 0.0
    for name, sref in meta["surfaces"].items():
        r = np.array(sref["radiance"])
        worst = max(worst, float(np.abs((ours[name] - r) / np.maximum(r, 1e-12)).max()))
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patches", type=int, nargs="+", default=[150, 300, 600, 1200, 3000])
    ap.add_argument("--spp", type=int, nargs="+", default=[16])
    ap.add_argument("--light-samples", type=int, nargs="+", default=[1])
    ap.add_argument("--direct-spp", type=int, default=None,
                    help="camera samples of the direct pass (default: the program's)")
    ap.add_argument("--gather", type=int, nargs="+", default=[0])
    ap.add_argument("--passes", nargs="+", default=["mesh", "direct"])
    ap.add_argument("--resolution", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the rows here too")
    ap.add_argument("--from-json", type=Path, nargs="+", default=None,
                    help="plot rows written by earlier runs (--json) instead of running")
    args = ap.parse_args()
    if args.from_json:
        plot([r for f in args.from_json for r in json.loads(f.read_text())], args.plot)
        return
    meta = json.loads((REF / "cornell_reference.json").read_text())
    ref = np.load(REF / "cornell_reference.npy")
    scene = load_scene("cornell-box")
    run(scene, Settings(patches=50, spp=1, final_gather=1))        # load the kernels
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    print("| pass | patches | spp | direct spp | light samples | gather | time s | image rel. L1 "
          "| worst surface | flat wall |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for image_pass in args.passes:
        for n in args.patches:
            for spp in args.spp:
                gathers = args.gather if image_pass == "direct" else [0]
                lights = args.light_samples if image_pass == "direct" else [1]
                for g in gathers:
                    for ls in lights:
                        kw = dict(image_pass=image_pass, patches=n, spp=spp, final_gather=g,
                                  light_samples=ls)
                        if args.resolution:
                            kw["resolution"] = args.resolution
                        if args.direct_spp:
                            kw["direct_spp"] = args.direct_spp
                        times = []
                        for _ in range(args.repeat):
                            t0 = time.perf_counter()
                            res = run(scene, Settings(**kw))
                            times.append(time.perf_counter() - t0)
                        dt = float(np.median(times))
                        row = dict(kw, time=dt, l1=relative_l1(res.image, ref),
                                   surface=surface_error(res, meta),
                                   wall=wall_noise(res.image), timings=res.timings)
                        rows.append(row)
                        dspp = min(res.settings.render.direct_spp, spp)
                        print(f"| {image_pass} | {res.mesh.n_patches} | {spp} | {dspp} | {ls} | {g} | "
                              f"{dt:.2f} | {row['l1']:.4f} | {row['surface']:.2%} | "
                              f"{row['wall']:.2%} |", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    if args.plot:
        plot(rows, args.plot)


def plot(rows, path):
    """Image error against time, one line per pass."""
    if path is not None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for label, sel in (("mesh pass", lambda r: r["image_pass"] == "mesh"),
                           ("direct pass", lambda r: r["image_pass"] == "direct"
                            and not r["final_gather"]),
                           ("direct + final gather", lambda r: r["final_gather"] > 0)):
            mine = [r for r in rows if sel(r)]
            if mine:
                ax.plot([r["time"] for r in mine], [r["l1"] for r in mine], "o", label=label)
                for r in mine:
                    ax.annotate(f"{r['patches']}/{r['spp']}", (r["time"], r["l1"]),
                                textcoords="offset points", xytext=(4, 3), fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("run time, s (2 cores, shared: see docs/accuracy.md)")
        ax.set_ylabel("image relative L1 vs path tracer")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(title="patches / spp", fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
