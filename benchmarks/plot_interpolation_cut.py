"""The lecture's interpolation comparison on a 1-D cut through a shadow.

    python benchmarks/plot_interpolation_cut.py [--patches 600] [--row 236]

Renders the Cornell box with flat, Gouraud and cubic interpolation on a coarse mesh
and plots one image row that crosses the floor and the short block's shadow, beside
the converged path-traced reference ("true"). Writes docs/images/interpolation_cut.png
and prints the relative L1 error of each along the cut. Needs matplotlib
(benchmarks/requirements.txt).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from radiosity.io import load_scene
from radiosity.pipeline.runner import Settings, render_result, solve_scene

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patches", type=int, default=600)
    ap.add_argument("--row", type=int, default=236, help="image row (0 = top)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "interpolation_cut.png")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = np.load(ROOT / "benchmarks" / "reference" / "cornell_reference.npy")
    result = solve_scene(load_scene("cornell-box"), Settings(patches=args.patches))
    lum = np.array([0.2126, 0.7152, 0.0722])
    cuts = {"true (path traced)": ref[args.row] @ lum}
    for mode, label in (("flat", "constant (flat)"), ("gouraud", "linear (Gouraud)"),
                        ("cubic", "cubic (Clough-Tocher)")):
        img = render_result(result, Settings(patches=args.patches, interpolation=mode))
        cuts[label] = img[args.row] @ lum
    true = cuts["true (path traced)"]
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    for label, y in cuts.items():
        ax.plot(np.arange(len(y)), y, lw=2.2 if label.startswith("true") else 1.3, label=label,
                color="k" if label.startswith("true") else None)
        if not label.startswith("true"):
            err = np.abs(y - true).sum() / true.sum()
            print(f"{label:24s} relative L1 along the cut: {err:.4f}")
    ax.set_xlabel(f"pixel column (image row {args.row}: floor, through the short block's shadow)")
    ax.set_ylabel("luminance of radiance")
    ax.set_title(f"Cornell box, {result.mesh.n_patches} patches")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
