"""Loading and meshing at real sizes: OBJ and GLB files of up to a million triangles.

    python benchmarks/bench_load.py [--sizes 800 3200]

For each ``office:N`` floor (``office:800`` is 251,888 triangles, ``office:3200``
1,009,376), writes it as a triangle OBJ (+ MTL) and as a GLB into a temporary
folder, then, each in a fresh process: loads the file (``radiosity.load``) and
meshes it at the defaults (``mesh_scene``: the patch-count search included), and
prints the times, the peak resident memory of that process and its ratio to the
file's size. The floor beside them: reading the file's bytes, and numpy's own
text parsing rate on the OBJ's numbers (``np.fromstring`` of every coordinate
and index, nothing else), the least any text reader in this process could take.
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

import radiosity

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_large_input import write_triangle_obj  # noqa: E402

CHILD = r"""
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import radiosity
from radiosity.meshing.uniform import mesh_scene
t1 = time.perf_counter()
scene = radiosity.load(sys.argv[1])
t2 = time.perf_counter()
mesh = mesh_scene(scene)
t3 = time.perf_counter()
print(json.dumps(dict(imports=t1 - t0, load=t2 - t1, mesh=t3 - t2, patches=mesh.n_patches,
                      triangles=sum(s.n_faces for s in scene.surfaces),
                      peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def write_glb(scene, path: Path) -> None:
    """The triangle scene as a GLB (one primitive per surface), through the package's writer."""
    from radiosity.io.gltf import write_gltf

    verts, cells, surf, base = [], [], [], 0
    for k, s in enumerate(scene.surfaces):
        tri = s.face_vertices.reshape(-1, 3)
        verts.append(s.vertices)
        cells.append(np.c_[tri + base, -np.ones(len(tri), np.int64)])
        surf.append(np.full(len(tri), k))
        base += len(s.vertices)
    v = np.concatenate(verts)
    write_gltf(path, v, np.concatenate(cells), np.zeros((len(v), 3), np.float32),
               np.concatenate(surf), [s.name for s in scene.surfaces])


def numpy_floor(path: Path) -> tuple[float, float]:
    """Seconds to read the file's bytes, and for numpy to parse every number in it."""
    t = time.perf_counter()
    data = path.read_bytes()
    read = time.perf_counter() - t
    lines = data.split(b"\n")
    v = b"\n".join(x[2:] for x in lines if x.startswith(b"v "))
    f = b"\n".join(x[2:] for x in lines if x.startswith(b"f "))
    t = time.perf_counter()
    np.fromstring(v, sep=" ")
    np.fromstring(f, dtype=np.int64, sep=" ")
    return read, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[800, 3200])
    args = ap.parse_args()
    print(f"# {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    print("| file | triangles | MB | load s | mesh s | load + mesh s | patches | peak MB "
          "| peak / file | floor: read s | floor: numpy parse s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for size in args.sizes:
        with tempfile.TemporaryDirectory() as d:
            folder = Path(d)
            scene = radiosity.load(f"office:{size}")
            write_triangle_obj(scene, folder)
            write_glb(radiosity.load(folder / "big.obj"), folder / "big.glb")
            del scene
            for name in ("big.obj", "big.glb"):
                path = folder / name
                mb = path.stat().st_size / 1e6
                out = subprocess.run([sys.executable, "-c", CHILD, str(path)], check=True,
                                     capture_output=True, text=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                if name.endswith(".obj"):
                    read, parse = numpy_floor(path)
                    floor = f"{read:.2f} | {parse:.2f}"
                else:
                    t = time.perf_counter()
                    path.read_bytes()
                    floor = f"{time.perf_counter() - t:.2f} | -"
                print(f"| office:{size} {name[-3:].upper()} | {r['triangles']:,} | {mb:.0f} "
                      f"| {r['load']:.2f} | {r['mesh']:.2f} | {r['load'] + r['mesh']:.2f} "
                      f"| {r['patches']:,} | {r['peak_mb']:.0f} | {r['peak_mb'] / mb:.1f} "
                      f"| {floor} |", flush=True)


if __name__ == "__main__":
    main()
