"""Accuracy of the Cornell box against the converged path-traced reference.

    python benchmarks/bench_accuracy.py [--patches N ...] [--resolution R] [--image docs/images/accuracy.png]
    python benchmarks/bench_accuracy.py --method hierarchical [--epsilon E ...] [--seed S]

Prints, for each setting, every surface's mean radiance (reference, ours, relative
difference per channel) and the image's relative L1 error (radiance clamped at 1),
and writes a side-by-side picture: reference | ours | |difference| x 10.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from PIL import Image

from radiosity.io import load_scene
from radiosity.pipeline.runner import Settings, run
from radiosity.raster.tonemap import to_srgb8

REF = Path(__file__).resolve().parent / "reference"


def relative_l1(a, b):
    a, b = np.minimum(a, 1.0), np.minimum(b, 1.0)
    return float(np.abs(a - b).sum() / b.sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patches", type=int, nargs="+", default=[None])
    ap.add_argument("--resolution", type=int, default=None)
    ap.add_argument("--interpolation", default="gouraud")
    ap.add_argument("--method", default=None, help="form factor method (default: the program's)")
    ap.add_argument("--epsilon", type=float, nargs="+", default=[None],
                    help="hierarchical link tolerances to sweep")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--image", type=Path, default=None)
    args = ap.parse_args()
    meta = json.loads((REF / "cornell_reference.json").read_text())
    ref = np.load(REF / "cornell_reference.npy")
    scene = load_scene("cornell-box")
    last = None
    print("| patches | resolution / epsilon | time s | image rel. L1 | worst surface | worst channel error |")
    print("|---|---|---|---|---|---|")
    for n, eps in ((n, e) for n in args.patches for e in args.epsilon):
        kw = {k: v for k, v in dict(patches=n, resolution=args.resolution, method=args.method,
                                     epsilon=eps, seed=args.seed).items() if v is not None}
        s = Settings(interpolation=args.interpolation, **kw)
        t0 = time.perf_counter()
        res = run(scene, s)
        dt = time.perf_counter() - t0
        ours = res.surface_radiance()
        worst = ("", 0.0)
        rows = []
        for name, sref in meta["surfaces"].items():
            r = np.array(sref["radiance"])
            g = ours[name]
            rel = (g - r) / np.maximum(r, 1e-12)
            rows.append((name, r, g, rel))
            k = float(np.abs(rel).max())
            if k > abs(worst[1]):
                worst = (name, float(rel[np.argmax(np.abs(rel))]))
        err = relative_l1(res.image, ref)
        knob = s.form_factors.epsilon if s.form_factors.method == "hierarchical" else (
            s.form_factors.resolution or "auto")
        print(f"| {res.mesh.n_patches} | {knob} | {dt:.2f} | {err:.4f} | "
              f"{worst[0]} | {worst[1]:+.2%} |")
        last = (res, rows)
    res, rows = last
    print("\n| surface | reference radiance (R, G, B) | ours | difference |")
    print("|---|---|---|---|")
    for name, r, g, rel in rows:
        f = lambda v: ", ".join(f"{x:.4f}" for x in v)   # noqa: E731
        print(f"| {name} | {f(r)} | {f(g)} | {', '.join(f'{x:+.2%}' for x in rel)} |")
    if args.image:
        diff = np.abs(np.minimum(res.image, 1) - np.minimum(ref, 1)) * 10
        tiles = [to_srgb8(x) for x in (ref, res.image, diff)]
        Image.fromarray(np.concatenate(tiles, axis=1)).save(args.image)
        print(f"\nwrote {args.image}")


if __name__ == "__main__":
    main()
