"""Every mode's outputs on the Cornell box, and their sha256 manifest: the check that a reshaping changed nothing.

A reshaping of the code (moving modules, composing the stages once, one
options channel) must leave every output bit-identical. This script runs the
command line through every mode that exists, on small settings (about a
minute in all on a loaded 2-core machine), writes the outputs into one folder
and prints one ``sha256  name`` line per output. Run it before and after and
compare the manifests (``--compare OLD_MANIFEST`` does it and exits 1 on a
difference)::

    python benchmarks/reshape_outputs.py OUT_DIR > before.txt
    ...reshape...
    python benchmarks/reshape_outputs.py OUT_DIR2 --compare before.txt

What is hashed, and what is left out (and why):

- images (PNG, EXR, false-colour PNGs), glTF/GLB files, lightmap atlases,
  CSV tables (thermal, photometry, design report, view factors): the bytes
  as written;
- ``--stats`` JSON (render, batch): hashed after removing ``timings`` (seconds
  per stage), ``peak_memory_bytes`` (the process's peak RSS) and every key
  ending in ``_s`` (seconds: the hierarchical history's ``refine_s``,
  ``solve_s``): these measure the machine, not the result. The hierarchical
  run is given ``--max-links``: its default is half the memory available
  at the time, which the stats report and which varies from run to run;
- the ``--save-result`` basis (.npz, a zip): each member's bytes, by member
  name, not the zip file itself: a zip entry records the time it was written;
- ``info`` and ``relight --list``: their standard output (rich tables at a
  fixed 100 columns);
- view factor JSON: as written (it holds no time).

The runs go through ``python -m radiosity`` so that the entry point, not an
import path, is what is exercised: the same command line works before and
after modules move.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GLTF = REPO / "tests" / "data" / "cornell_box.gltf"     # the Cornell box in metres (glTF) for lux outputs

# Small and fast: a hemicube run and a hierarchical one, 64x64 images, one sample per pixel.
SMALL = ["--patches", "120", "--width", "64", "--height", "64", "--spp", "1", "-q"]
VOLATILE = ("timings", "peak_memory_bytes")

THERMAL_SPEC = """surface,emissivity,temperature_K,flux_W_m2
floor,0.9,350,
ceiling,0.8,300,
back_wall,0.7,,0
right_wall,0.6,320,
left_wall,0.5,,100
short_block,0.9,400,
tall_block,0.85,,-50
light,0.95,500,
"""

BATCH = """[defaults]
patches = 100
spp = 1
width = 48
height = 48

[[job]]
name = "box"
scene = "cornell-box"

[[job]]
name = "box-progressive"
scene = "cornell-box"
solver = "progressive"
tonemap = "aces"
"""


def commands(out: Path) -> list[tuple[str, list[str]]]:
    """(label, argv after ``radiosity``) of every mode, in an order where each input exists."""
    g = str(GLTF)
    o = lambda name: str(out / name)                       # noqa: E731
    return [
        ("info", ["info", "cornell-box", "--patches", "120"]),
        ("info-gltf", ["info", g, "--patches", "120", "--two-sided", "all"]),
        ("render-png", ["render", "cornell-box", *SMALL, "-o", o("render.png"), "--stats", o("render.json"),
                        "--export", o("render.glb"), "--lightmap", "--lightmap-resolution", "64",
                        "--save-result", o("basis.npz"), "--tonemap", "reinhard"]),
        ("render-exr", ["render", "cornell-box", *SMALL, "--method", "hierarchical", "--passes", "1", "--max-links", "2000000", "-o", o("hier.exr"),
                        "--stats", o("hier.json"), "--export", o("hier.gltf")]),
        ("render-h", ["render", "cornell-box", *SMALL, "--solver", "progressive", "--adaptive", "h", "--max-elements", "700",
                      "--interpolation", "cubic", "--light", "point:278,400,280:20000",
                      "-o", o("adaptive.png"), "--stats", o("adaptive.json")]),
        ("render-gltf-two-sided", ["render", g, *SMALL, "--two-sided", "all", "-o", o("gltf.png"),
                                   "--stats", o("gltf.json")]),
        ("relight-list", ["relight", o("basis.npz"), "--list"]),
        ("relight", ["relight", o("basis.npz"), "--set", "light=0.5,1,2", "-o", o("relight.png"),
                     "--export", o("relight.glb")]),
        ("relight-camera", ["relight", o("basis.npz"), "--set", "light=2", "-o", o("relight-cam.exr"),
                            "--width", "40", "--height", "32", "--camera-position", "278,273,-600"]),
        ("viewfactors", ["viewfactors", "cornell-box", "--patches", "60", "-q", "-o", o("vf")]),
        ("viewfactors-exact", ["viewfactors", "cornell-box", "--patches", "40", "--method", "exact", "-q",
                               "-o", o("vf-exact.json")]),
        ("thermal", ["thermal", "cornell-box", "--surfaces", o("thermal_spec.csv"), "--patches", "80",
                     "--ambient-temperature", "290", "-o", o("thermal.csv")]),
        ("thermal-gltf", ["thermal", g, "--surfaces", o("thermal_spec.csv"), "--patches", "80",
                          "--method", "hemicube", "--ambient-temperature", "290", "-o", o("thermal-gltf.csv")]),
        ("photometry", ["photometry", g, "--patches", "60", "--work-plane", "0.8", "-q",
                        "--work-plane-csv", o("plane.csv"), "--false-colour", o("plane.png"),
                        "--surfaces", o("surfaces.csv"), "--luminance", o("luminance.png")]),
        ("design", ["design", g, "--patches", "120", "--target", "floor=50", "--max", "ceiling=400",
                    "--light", "point:27.8,40,28:200", "-q",
                    "--report", o("design.csv"), "-o", o("design.png"), "--save-result", o("design.npz")]),
        ("batch", ["batch", o("jobs.toml"), "-q", "-o", o("batch")]),
    ]


def run_all(out: Path) -> dict[str, str]:
    """Run every mode into ``out``; the captured standard output of each, by label."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "thermal_spec.csv").write_text(THERMAL_SPEC)
    (out / "jobs.toml").write_text(BATCH)
    env = dict(os.environ, COLUMNS="100", NO_COLOR="1", TERM="dumb")
    stdout = {}
    for label, argv in commands(out):
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "radiosity", *argv], capture_output=True, text=True,
                              env=env, cwd=out)
        print(f"{label}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
        if proc.returncode != 0:
            sys.exit(f"{label} failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
        stdout[label] = proc.stdout
    return stdout


def _stable_json(data):
    if isinstance(data, dict):
        return {k: _stable_json(v) for k, v in data.items() if k not in VOLATILE and not k.endswith("_s")}
    if isinstance(data, list):
        return [_stable_json(v) for v in data]
    return data


def manifest(out: Path, stdout: dict[str, str]) -> list[tuple[str, str]]:
    """(sha256, name) of every output, volatile parts removed as the module docstring says."""
    rows = []
    sha = lambda b: hashlib.sha256(b).hexdigest()          # noqa: E731
    for label, text in sorted(stdout.items()):
        if label in ("info", "info-gltf", "relight-list"):
            rows.append((sha(text.replace(str(out), "OUT").encode()), f"stdout:{label}"))
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        name = path.relative_to(out).as_posix()
        if name in ("thermal_spec.csv", "jobs.toml"):
            continue
        if path.suffix == ".json" and not name.startswith("vf"):        # run statistics
            data = _stable_json(json.loads(path.read_text()))
            rows.append((sha(json.dumps(data, sort_keys=True).encode()), f"{name} (stable fields)"))
        elif path.suffix == ".npz":
            with zipfile.ZipFile(path) as z:
                for member in sorted(z.namelist()):
                    rows.append((sha(z.read(member)), f"{name}:{member}"))
        else:
            rows.append((sha(path.read_bytes()), name))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder for the outputs (created)")
    ap.add_argument("--compare", type=Path, help="a manifest printed before: exit 1 on any difference")
    args = ap.parse_args()
    rows = manifest(args.out, run_all(args.out))
    text = "".join(f"{h}  {n}\n" for h, n in rows)
    sys.stdout.write(text)
    if args.compare:
        old = dict((n, h) for h, n in (line.split("  ", 1) for line in args.compare.read_text().splitlines()))
        new = {n: h for h, n in rows}
        diff = sorted(n for n in old.keys() | new.keys() if old.get(n) != new.get(n))
        for n in diff:
            print(f"DIFFERS: {n}", file=sys.stderr)
        print(f"{len(new)} outputs, {len(diff)} differ", file=sys.stderr)
        sys.exit(1 if diff else 0)


if __name__ == "__main__":
    main()
