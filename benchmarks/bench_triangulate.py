"""Time the ear clipping of big concave polygons (issue 12, item 5).

Prints a table of polygon corners n against seconds for a comb (long thin
teeth: half the corners reflex) and a star, for the compiled, grid-indexed ear
clipper and (up to ``--quadratic-max``) the plain quadratic one that small
polygons still use.

    python benchmarks/bench_triangulate.py [--quadratic-max 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from radiosity.meshing import uniform


def comb(n):
    teeth = max(1, (n - 2) // 4)
    pts = [(2 * teeth - 1, 0.0), (0.0, 0.0)]
    for k in range(teeth):
        x = 2.0 * k
        pts += [(x, 1.0), (x, 10.0), (x + 1, 10.0), (x + 1, 1.0)]
    return np.array(pts)[::-1]


def star(n):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, 1.0, 0.3)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def seconds(uv, quadratic):
    p = np.c_[uv, np.zeros(len(uv))]
    saved = uniform._SMALL_POLYGON
    uniform._SMALL_POLYGON = len(p) if quadratic else saved
    try:
        t0 = time.perf_counter()
        tris = uniform._ear_clip(p)
        dt = time.perf_counter() - t0
    finally:
        uniform._SMALL_POLYGON = saved
    assert len(tris) == len(p) - 2
    return dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quadratic-max", type=int, default=2000)
    ap.add_argument("--sizes", type=int, nargs="*",
                    default=[500, 1000, 2000, 5000, 20000, 100000])
    args = ap.parse_args()
    seconds(star(100), False)          # compile (or load the cached kernel)
    print(f"{'shape':6} {'n':>7} {'indexed s':>10} {'quadratic s':>12}")
    for name, make in (("comb", comb), ("star", star)):
        for n in args.sizes:
            uv = make(n)
            fast = seconds(uv, False)
            slow = seconds(uv, True) if n <= args.quadratic_max else float("nan")
            print(f"{name:6} {len(uv):7d} {fast:10.4f} {slow:12.3f}")


if __name__ == "__main__":
    main()
