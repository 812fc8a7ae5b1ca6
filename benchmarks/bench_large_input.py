"""A large triangle input end to end: load, hierarchical solve and render (issue 13).

Writes the built-in office floor as a triangle OBJ (every polygon fanned into
triangles; ``--size`` picks the floor, ``office:800`` is about 250,000
triangles) with its MTL into a temporary folder, then runs

    radiosity render big.obj -o big.png --method hierarchical --epsilon E

as a fresh process and prints the triangles, the wall time, the peak resident
memory of that process and its own stage times (``--stats``).

    python benchmarks/bench_large_input.py [--size 800] [--epsilon 1e-4]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import radiosity


def write_triangle_obj(scene, folder: Path) -> int:
    """The scene as OBJ + MTL in ``folder``, polygons fanned into triangles; returns the
    triangle count."""
    lines, mtl = ["mtllib big.mtl"], []
    for name, m in scene.materials.items():
        mtl.append(f"newmtl {name}")
        mtl.append("Kd {:.6g} {:.6g} {:.6g}".format(*m.diffuse))
        if any(m.emission):
            mtl.append("Ke {:.6g} {:.6g} {:.6g}".format(*m.emission))
    base, tris = 1, 0
    for s in scene.surfaces:
        lines.append(f"o {s.name}")
        lines.append(f"usemtl {s.material}")
        lines.extend("v {:.7g} {:.7g} {:.7g}".format(*v) for v in s.vertices)
        off = s.face_offsets
        for f in range(len(off) - 1):
            ids = s.face_vertices[off[f]:off[f + 1]] + base
            for k in range(1, len(ids) - 1):
                lines.append(f"f {ids[0]} {ids[k]} {ids[k + 1]}")
                tris += 1
        base += len(s.vertices)
    (folder / "big.obj").write_text("\n".join(lines) + "\n")
    (folder / "big.mtl").write_text("\n".join(mtl) + "\n")
    return tris


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=800)
    ap.add_argument("--epsilon", type=float, default=1e-4)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        tris = write_triangle_obj(radiosity.load(f"office:{args.size}"), folder)
        size_mb = (folder / "big.obj").stat().st_size / 1e6
        cmd = [sys.executable, "-m", "radiosity", "render", str(folder / "big.obj"), "-o",
               str(folder / "big.png"), "--method", "hierarchical", "--epsilon",
               str(args.epsilon), "--stats", str(folder / "stats.json"), "-q"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        stats = json.loads((folder / "stats.json").read_text())
    print(f"# {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}, "
          f"python {platform.python_version()}")
    print("| triangles | OBJ MB | epsilon | leaves | links | wall s | peak MB | stage seconds |")
    print("|---|---|---|---|---|---|---|---|")
    h = (stats.get("form_factors") or {}).get("hierarchical", {})
    times = stats.get("timings", {})
    stages = ", ".join(f"{k} {v:.1f}" for k, v in times.items() if isinstance(v, (int, float)))
    print(f"| {tris:,} | {size_mb:.0f} | {args.epsilon:g} | {h.get('leaves', '?'):,} | "
          f"{h.get('links', '?'):,} | {wall:.1f} | {peak:.0f} | {stages} |")


if __name__ == "__main__":
    main()
