"""Time each stage of the pipeline on the Cornell box and print a table.

    python benchmarks/bench_stages.py [--patches 1000 3000] [--resolution 256]

Numba's first-call compilation is excluded by a warm-up run on a tiny mesh
(the kernels are cached on disk after the first run anyway).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time

from radiosity.io import load_scene
from radiosity.pipeline.runner import Settings, render_result, solve_scene


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--patches", type=int, nargs="+", default=[1000, 3000])
    ap.add_argument("--resolution", type=int, default=None, help="default: the pipeline's automatic choice")
    ap.add_argument("--solver", default="gauss-seidel")
    args = ap.parse_args()

    scene = load_scene("cornell-box")
    warm = Settings(patches=50, resolution=16, solver=args.solver, spp=1)
    render_result(solve_scene(scene, warm), warm)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    header = ["patches", "mesh s", "form factors s", "solve s", "render s", "total s",
              "nnz", "F MB", "iterations", "peak RSS MB"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for n in args.patches:
        settings = Settings(patches=n, resolution=args.resolution, solver=args.solver)
        t0 = time.perf_counter()
        result = solve_scene(scene, settings)
        render_result(result, settings)
        total = time.perf_counter() - t0
        t = result.timings
        F = result.form_factors
        mb = (F.data.nbytes + F.indices.nbytes + F.indptr.nbytes) / 2 ** 20
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        row = [result.mesh.n_patches, f"{t['mesh']:.2f}", f"{t['form_factors']:.2f}",
               f"{t['solve']:.3f}", f"{t['render']:.2f}", f"{total:.2f}", F.nnz, f"{mb:.1f}",
               result.solution.iterations, f"{rss:.0f}"]
        print("| " + " | ".join(str(x) for x in row) + " |")


if __name__ == "__main__":
    main()
