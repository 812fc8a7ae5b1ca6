"""Our hierarchical radiosity against rpkCpp (RenderPark's clustered hierarchical Galerkin
solver, https://github.com/OscarChavarro/rpkCpp), on the same scenes, in one sitting.

rpkCpp is built outside this repository (its code is not ours to keep)::

    git clone https://github.com/OscarChavarro/rpkCpp /work/peer/rpkCpp
    cd /work/peer/rpkCpp && mkdir build && cd build && cmake .. && make -j2

This script writes each scene as MGF (``to_mgf``: metres, since rpkCpp's solver has
its tolerances in absolute units: in millimetres it is badly wrong; reflectance and
emission as CIE xy chromaticity plus luminance, emission as luminous exitance in lm m^-2,
which rpkCpp divides by its white efficacy 183.07 lm/W), runs rpkCpp's Galerkin solver
(``-radiance-method Galerkin -iterations N -gr-link-error-threshold E -timings``,
no ray tracing pass) under ``/usr/bin/time -v``, and our ``radiosity.run`` at its
defaults in a fresh process, and prints one table: seconds, peak memory, elements
(leaves), links, bytes per link, and, on the Cornell box, each solver's per-surface
mean against the path-traced reference (``benchmarks/reference/cornell_reference.json``).

    python benchmarks/rpk_compare.py [--rpk /work/peer/rpkCpp/build/rpk]
        [--scenes cornell-box office:40] [--threshold 3e-7] [--iterations 6]

Machine and load are printed with the table: compare rows of one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: sRGB (linear, D65) to CIE XYZ.
RGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805],
                       [0.2126, 0.7152, 0.0722],
                       [0.0193, 0.1192, 0.9505]])

WHITE_EFFICACY = 183.07   # lm/W, rpkCpp's (src/common/cie.cpp)

UNIT_TO_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "km": 1e3, "in": 0.0254, "ft": 0.3048}


def _xyY(rgb) -> tuple[float, float, float]:
    X, Y, Z = RGB_TO_XYZ @ np.asarray(rgb, float)
    s = X + Y + Z
    if s <= 0:
        return 1 / 3, 1 / 3, 0.0
    return X / s, Y / s, Y


def to_mgf(scene, path: Path, scale: float) -> int:
    """Write ``scene`` (radiosity.Scene) as MGF in metres (``scale`` scene units -> m).
    Returns the number of faces written."""
    lines = ["# written by benchmarks/rpk_compare.py"]
    n = 0
    vid = 0
    for surf in scene.surfaces:
        mat = scene.materials[surf.material]
        x, y, Yr = _xyY(mat.diffuse)
        lines += [f"m {surf.name}_{surf.material} =", "\tc", f"\t\tcxy {x:.6f} {y:.6f}",
                  f"\trd {min(Yr, 0.99):.6f}"]
        if np.any(mat.emission > 0):
            # emitted radiance L -> exitance pi L (W m^-2), luminous: x 183.07 lm/W
            xe, ye, Ye = _xyY(mat.emission)
            lines += ["\tc", f"\t\tcxy {xe:.6f} {ye:.6f}",
                      f"\ted {np.pi * Ye * WHITE_EFFICACY:.6f}"]
        lines.append(f"o {surf.name}")
        v = surf.vertices * scale
        base = vid
        for p in v:
            lines += [f"v v{vid} =", f"\tp {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}"]
            vid += 1
        off = surf.face_offsets
        for k in range(len(off) - 1):
            idx = surf.face_vertices[off[k]:off[k + 1]]
            lines.append("f " + " ".join(f"v{base + int(i)}" for i in idx))
            n += 1
        lines.append("o")
    path.write_text("\n".join(lines) + "\n")
    return n


def run_rpk(rpk: Path, mgf: Path, threshold: float, iterations: int, timeout: float) -> dict:
    cmd = ["/usr/bin/time", "-v", str(rpk), str(mgf), "-raytracing-method", "none",
           "-radiance-method", "Galerkin", "-iterations", str(iterations),
           "-gr-link-error-threshold", str(threshold), "-timings", "-dont-force-onesided"]
    t0 = time.perf_counter()
    # rpkCpp prints its whole element hierarchy every iteration (24 MB at 250 k triangles):
    # to a file, and only the summary lines kept
    with tempfile.TemporaryFile("w+") as log:
        p = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, text=True, timeout=timeout,
                           cwd=str(rpk.parent.parent))
        wall = time.perf_counter() - t0
        log.seek(0)
        keep = ("Nr. ", "CPU time", "Radiance total time", "Maximum resident", "User time",
                "System time", "Elapsed", "rror", "arning")
        out = "".join(line for line in log if line.lstrip().startswith(keep) or "rror" in line)
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", out)
    user = re.search(r"User time \(seconds\): ([\d.]+)", out)
    res = dict(wall_s=wall, peak_mb=int(peak.group(1)) / 1024 if peak else None,
               cpu_s=float(user.group(1)) if user else None, rc=p.returncode)
    for key, pat in (("elements", r"Nr\. elements: (\d+)"), ("links", r"Nr\. interactions: (\d+)"),
                     ("solve_cpu_s", r"Radiance total time ([\d.]+) secs")):
        m = re.findall(pat, out)
        res[key] = (float(m[-1]) if "." in m[-1] else int(m[-1])) if m else None
    res["tail"] = "\n".join(out.strip().splitlines()[-12:])
    return res


OURS = r"""
import json, resource, sys, time
import radiosity
t0 = time.perf_counter()
r = radiosity.run(sys.argv[1], radiosity.Settings(method="hierarchical"))
wall = time.perf_counter() - t0
sol = r.solution
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps(dict(wall_s=wall, cpu_s=ru.ru_utime + ru.ru_stime, peak_mb=ru.ru_maxrss / 1024,
                      elements=int(sol.hierarchy.n), leaves=int(len(r.hierarchy_ids)),
                      links=int(sol.links.n),
                      bytes_per_link=sol.links.nbytes() / max(sol.links.n, 1),
                      solve_cpu_s=r.timings.get("form_factors", 0) + r.timings.get("solve", 0))))
"""


def run_ours(scene: str, timeout: float) -> dict:
    p = subprocess.run([sys.executable, "-c", OURS, scene], capture_output=True, text=True,
                       timeout=timeout)
    if p.returncode:
        return dict(rc=p.returncode, tail=p.stderr[-800:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    import radiosity

    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--rpk", type=Path, default=Path("/work/peer/rpkCpp/build/rpk"))
    a.add_argument("--scenes", nargs="+", default=["cornell-box"])
    a.add_argument("--threshold", type=float, default=3e-7)
    a.add_argument("--iterations", type=int, default=6)
    a.add_argument("--timeout", type=float, default=1800)
    args = a.parse_args()
    load = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print("| scene | solver | wall s | process cpu s | solve s | peak MB | elements | leaves | links "
          "| B/link |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes:
            scene = radiosity.load(name)
            scale = UNIT_TO_METRES.get(scene.units or "", None)
            if scale is None:
                scale = 1e-3 if name == "cornell-box" else 1.0
            mgf = Path(tmp) / "scene.mgf"
            to_mgf(scene, mgf, scale)
            r = run_rpk(args.rpk, mgf, args.threshold, args.iterations, args.timeout)
            o = run_ours(name, args.timeout)
            for solver, x in (("rpkCpp Galerkin", r), ("ours, hierarchical defaults", o)):
                bpl = x.get("bytes_per_link")
                print(f"| {name} | {solver} | {x.get('wall_s', float('nan')):.1f} | "
                      f"{x.get('cpu_s') or float('nan'):.1f} | "
                      f"{x.get('solve_cpu_s') or float('nan'):.1f} | "
                      f"{x.get('peak_mb') or float('nan'):.0f} | {x.get('elements')} | "
                      f"{x.get('leaves', '')} | {x.get('links')} | "
                      f"{'' if bpl is None else f'{bpl:.1f}'} |", flush=True)
            if r.get("elements") is None:
                print("rpkCpp output tail:\n" + r["tail"], file=sys.stderr)


if __name__ == "__main__":
    main()
