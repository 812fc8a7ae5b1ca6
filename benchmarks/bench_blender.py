"""The Blender add-on's bake against Cycles' bake of the same scene: time and
per-surface agreement.

    python benchmarks/bench_blender.py [--quality FINAL] [--bpy .bpy-venv/bin/python]
        [--reference tests/blender/data/cycles_reference.json] [--noise 0.01]

Runs the add-on headless on the Blender test scene (tests/blender/scene_build.py:
room, window, sun, lamp, texture, modifier, linked duplicate, collection instance)
with colour attributes and 256 x 256 lightmaps, and prints per surface the
add-on's light (H/pi, lightmap mean) against Cycles' Diffuse bake (direct +
indirect, no colour) of the same lightmap UVs from the stored reference
(tests/blender/make_cycles_reference.py: 1024 samples a corner, 256 a texel, two
seeds), Cycles' own per-texel noise at its samples, and the times: the whole add-on
bake (export, solve, attributes, lightmaps) against Cycles' bake at its samples and
extrapolated (noise ~ 1/sqrt(samples)) to the samples at which its per-texel noise
(RMS over the surface's mean) would be ``--noise``. Cycles' times are those the
reference script measured; the machine's load is printed for both.
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quality", default="FINAL")
    ap.add_argument("--bpy", default=str(ROOT / ".bpy-venv" / "bin" / "python"))
    ap.add_argument("--reference", default=str(ROOT / "tests" / "blender" / "data" /
                                               "cycles_reference.json"))
    ap.add_argument("--noise", type=float, default=0.01)
    args = ap.parse_args()
    ref = json.load(open(args.reference))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "m.json"
        load0 = os.getloadavg()
        r = subprocess.run([args.bpy, str(ROOT / "tests" / "blender" / "run_bake.py"), "--",
                            "--radiosity", str(Path(sys.executable).with_name("radiosity")),
                            "--reference", args.reference, "--out", str(out),
                            "--work", str(Path(tmp) / "work"), "--quality", args.quality],
                           capture_output=True, text=True)
        if not out.is_file():
            sys.exit(r.stdout[-2000:] + r.stderr[-2000:])
        m = json.loads(out.read_text())
    print(f"machine: {platform.node()}, {os.cpu_count()} cores; load (1 min) "
          f"{load0[0]:.1f} before the add-on's bake, {ref.get('load', float('nan')):.1f} "
          f"before Cycles' reference; Blender {ref['blender']}")
    print(f"\n{'surface':<12} {'add-on':>8} {'Cycles':>8} {'diff':>7} {'Cycles noise/texel':>19}")
    worst_noise = 0.0
    for name, rec in m["objects"].items():
        cyc = sum(rec["cycles_image_mean"]) / 2
        noise = ref["objects"][name].get("image_noise_rms_rel", float("nan"))
        worst_noise = max(worst_noise, noise)
        print(f"{name:<12} {rec['lightmap_mean']:8.4f} {cyc:8.4f} "
              f"{100 * (rec['lightmap_mean'] / cyc - 1):+6.2f}% {100 * noise:18.2f}%")
    t = m["timings"]
    spp = ref["image_samples"]
    cyc_t = min(ref["times"]["images_seed0"], ref["times"]["images_seed1"])
    factor = (worst_noise / args.noise) ** 2
    print(f"\nadd-on bake ({args.quality}): {t['total']:.1f} s (export {t['export']:.2f} s, "
          f"solve {t.get('solve', 0):.1f} s, attributes + lightmaps {t['apply']:.1f} s)")
    print(f"Cycles lightmap bake, {spp} samples: {cyc_t:.1f} s, per-texel noise up to "
          f"{100 * worst_noise:.1f}%")
    cyc_texels = sum(len(ref["objects"][n]["image"]["pixels"]) for n in m["objects"])
    ours = sum(s["texels"] for s in m["lightmaps"].values()) if "lightmaps" in m else None
    print(f"Cycles to {100 * args.noise:.0f}% noise: ~{spp * factor:.0f} samples, "
          f"~{cyc_t * factor:.0f} s: {cyc_t * factor / t['total']:.0f}x the add-on's bake")
    if ours:
        scale = ours / cyc_texels
        print(f"texels: Cycles' reference {cyc_texels:,}, the add-on's lightmaps {ours:,}: at "
              f"the add-on's size Cycles would take ~{cyc_t * scale:.0f} s at {spp} samples, "
              f"~{cyc_t * scale * factor:.0f} s at {100 * args.noise:.0f}% noise")
    print(f"seams (worst, 8-bit levels, non-crease island borders): "
          f"{max(s['worst_levels'] for s in m['seams'].values()):.2f}")


if __name__ == "__main__":
    main()
