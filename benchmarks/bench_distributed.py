"""Form factors on a local Dask cluster: speed-up against workers, bytes moved per task.

    python benchmarks/bench_distributed.py [--patches 5000] [--method hemicube]
                                           [--resolution 128] [--workers 1 2] [--quick]

Needs the ``dask`` extra (``pip install -e .[dask]``). Prints one markdown
table: the single-process run (numba's threads over every core), then for each
worker count N a ``LocalCluster`` of N processes, one task thread each, whose
numba kernels share the cores out (``cores / N`` threads each). Columns:

- seconds of the matrix, wall clock, the cluster already started and warm
  (its start and the workers' first numba loads are timed apart, as ``start``);
- speed-up against the single-process run;
- tasks, and bytes moved per task: the geometry scattered once to each worker,
  plus every block's CSR result, plus the tasks' pickled arguments, over the
  tasks;
- whether the matrix equals the single-process one bit for bit.

On one machine the single process already uses every core, so the cluster's
gain here is bounded by what threads leave idle (the serial parts of a
hemicube row batch, the Python between numba calls); the point of the cluster
is more machines (docs/distributed.md). ``--quick``: 300 patches at resolution
32, to check that it runs.
"""

from __future__ import annotations

import argparse
import os
import pickle
import time

import numpy as np

from radiosity.formfactors import form_factors
from radiosity.formfactors.distributed import connect, distributed_form_factors
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--patches", type=int, default=5000)
    ap.add_argument("--method", default="hemicube", choices=["hemicube", "raycast", "exact"])
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--quick", action="store_true", help="300 patches, resolution 32")
    a = ap.parse_args()
    if a.quick:
        a.patches, a.resolution = 300, 32
    scene = load_scene("cornell-box")
    mesh = mesh_scene(scene, patches=a.patches)
    warm = mesh_scene(scene, patches=60)
    form_factors(warm, a.method, resolution=8)            # numba compile/load, not timed
    t = time.perf_counter()
    alone = form_factors(mesh, a.method, resolution=a.resolution)
    t_one = time.perf_counter() - t
    print(f"Cornell box, {mesh.n_patches} patches, {a.method}"
          f"{'' if a.method == 'exact' else f' res {a.resolution}'}, {os.cpu_count()} cores; "
          f"matrix {alone.nnz:,} nonzeros\n")
    print("| workers | start s | seconds | speed-up | tasks | bytes moved / task | same matrix |")
    print("|---:|---:|---:|---:|---:|---:|:---:|")
    print(f"| 1 process | - | {t_one:.2f} | 1.00 | - | - | - |")
    for n in a.workers:
        t = time.perf_counter()
        with connect(n) as client:
            distributed_form_factors(warm, a.method, client, resolution=8)   # workers warm
            t_start = time.perf_counter() - t
            stats = {}
            t = time.perf_counter()
            F = distributed_form_factors(mesh, a.method, client, resolution=a.resolution,
                                         stats=stats)
            t_run = time.perf_counter() - t
        same = (np.array_equal(F.indptr, alone.indptr) and np.array_equal(F.indices, alone.indices)
                and np.array_equal(F.data, alone.data))
        # a task's arguments: the data future's key, method, parameters, row range
        args = len(pickle.dumps(("x" * 40, a.method, (a.resolution, 0), 0, 0, None)))
        moved = stats["scattered_bytes"] * stats["workers"] + stats["returned_bytes"] \
            + args * stats["tasks"]
        print(f"| {n} | {t_start:.1f} | {t_run:.2f} | {t_one / t_run:.2f} | {stats['tasks']} | "
              f"{moved / stats['tasks']:,.0f} | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
