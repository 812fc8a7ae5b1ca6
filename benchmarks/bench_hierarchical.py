"""Hierarchical radiosity at size: a sweep over the built-in office floor (issue 13).

Prints, per scene: input polygons, root elements, leaves, elements, links (and
cluster links), shadow rays, bytes per link, refinement and solve seconds,
the leaf mesh (with T-vertices removed) seconds, and the process's peak
resident memory after the solve and after the whole run. Each size runs in a fresh process, so the peak
is that size's own; kernels are compiled (or loaded from the cache) by a warm-up
run first, which is not timed.

    python benchmarks/bench_hierarchical.py [--sizes cornell-box office:2 office:10 office:40]
                                            [--epsilon 1e-4] [--min-area 1e-6]
    python benchmarks/bench_hierarchical.py --sizes office:16@2.5e-6 office:160@2.5e-7

``scene@epsilon`` sets one size's tolerance: the tolerance is a fraction of the whole
floor's emitted power, so a floor ten times larger needs one ten times smaller for the
same accuracy in each room.

Machine and load are printed with the table: compare rows from one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

CHILD = r"""
import json, resource, sys, time
import numpy as np
import radiosity
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.meshing.leaves import leaf_mesh
from radiosity.rays import RayScene
from radiosity.refine.topology import conforming_fans
from radiosity.solvers.hierarchical import solve_hierarchical

name, eps, min_area = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
scene = radiosity.load(name)
t0 = time.perf_counter()
h = build_hierarchy(scene)
n = h.n_roots
rs = RayScene(*h.root_mesh())
t1 = time.perf_counter()
sol = solve_hierarchical(h, rs, epsilon=eps, min_area=min_area * float(h.area[:n].sum()))
t2 = time.perf_counter()
peak_solve = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
mesh, ids = leaf_mesh(h, scene)
fine, _, _ = conforming_fans(mesh, sol.radiosity[ids])
t3 = time.perf_counter()
print(json.dumps(dict(
    polygons=int(sum(s.n_faces for s in scene.surfaces)), roots=int(n),
    leaves=int(len(ids)), elements=int(h.n), links=int(sol.links.n),
    cluster_links=int(len(sol.links.c_recv) + len(sol.links.g_recv)), rays=int(sol.links.rays),
    bytes_per_link=sol.links.nbytes() / max(sol.links.n, 1),
    build_s=t1 - t0, refine_s=sum(p["refine_s"] for p in sol.history),
    solve_s=sum(p["solve_s"] for p in sol.history), leaf_mesh_s=t3 - t2,
    total_s=t3 - t0, solve_peak_mb=peak_solve, peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def run(name, eps, min_area):
    out = subprocess.run([sys.executable, "-c", CHILD, name, str(eps), str(min_area)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="*",
                    default=["cornell-box", "office:2", "office:10", "office:40"])
    ap.add_argument("--epsilon", type=float, default=1e-4)
    ap.add_argument("--min-area", type=float, default=1e-6)
    args = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}, python {platform.python_version()}; "
          f"epsilon {args.epsilon}, min_area {args.min_area} of the scene's area")
    run("cornell-box", 1e-3, 1e-4)            # compile or load the kernels
    cols = ["polygons", "leaves", "elements", "links", "cluster_links", "rays", "bytes_per_link",
            "build_s", "refine_s", "solve_s", "leaf_mesh_s", "total_s", "solve_peak_mb", "peak_mb"]
    print(f"{'scene':12} " + " ".join(f"{c:>13}" for c in cols), flush=True)
    for spec in args.sizes:
        name, _, eps = spec.partition("@")
        t = time.perf_counter()
        r = run(name, float(eps) if eps else args.epsilon, args.min_area)
        r["wall"] = time.perf_counter() - t
        print(f"{spec:12} " + " ".join(
            f"{r[c]:13.2f}" if isinstance(r[c], float) else f"{r[c]:13d}" for c in cols),
            flush=True)


if __name__ == "__main__":
    main()
