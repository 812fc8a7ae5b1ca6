"""Make the path-traced reference of the measured Cornell box with Mitsuba 3.

    pip install -r benchmarks/reference/requirements.txt     # mitsuba + drjit
    apt-get install -y libllvm19                             # LLVM >= 16 for llvm_ad_rgb
    python benchmarks/reference/make_cornell_reference.py    # ~12-25 min on 2 cores
    python benchmarks/reference/make_cornell_reference.py --quick --out-dir /tmp/ref

Mitsuba is a benchmark-only dependency: the ``radiosity`` package never imports it,
and the tests read the stored data, not this script.

The Mitsuba scene is built from ``radiosity.io.load_scene('cornell-box')`` itself
(every polygon fanned into triangles, in our winding, so Mitsuba's face normals
are our front sides), not from Mitsuba's own Cornell box files. All surfaces are
one-sided ``diffuse`` BSDFs with our RGB reflectances (the back side is black in
Mitsuba as in ours); the light is an ``area`` emitter with radiance (17, 12, 4) on
a diffuse 0.78 BSDF. The variant is ``llvm_ad_rgb`` (RGB rendering: each channel
is transported independently, as in the radiosity solver).

It writes, beside itself (or into ``--out-dir``):

- ``cornell_reference.npy``: (256, 256, 3) float32 linear radiance, row 0 = top of
  the image, column 0 = left (the red wall, x ~ 555, is on the left), from our
  camera, box pixel filter (each pixel is the mean radiance over its area);
- ``cornell_reference_stderr.npy``: (256, 256, 3) float16 standard error of each
  pixel, from the spread of the independent renders that were averaged;
- ``cornell_reference.json``: per-surface area-weighted mean outgoing radiance
  with standard errors, image statistics, timings, the error-vs-spp curve, the
  seeds and versions;
- ``docs/images/cornell_reference.png``: a clamp + sRGB preview.

Everything is seeded, so a rerun on the same versions gives the same numbers
(up to the CPU's floating-point vector width in LLVM).

LLVM: the ``llvm_ad_rgb`` variant JIT-compiles through the system's libLLVM.
Dr.Jit 1.5 crashes on Debian 12's default LLVM 15 ("LLVM ERROR: Cannot select ...
fminimum"); LLVM 19 works (``apt-get install -y libllvm19``). This script points
Dr.Jit at the newest ``libLLVM`` it finds unless ``DRJIT_LIBLLVM_PATH`` is set.
``--variant scalar_rgb`` needs no LLVM but is far slower.
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import json
import os
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent

# Ray origin offset for the surface-radiance probes, in scene units (mm). The probe
# for a point p on a surface with front normal n starts at p + DELTA n and points
# along -n, so it hits p at distance DELTA and returns the radiance leaving p
# toward n (Lambertian: the same in every direction). DELTA = 0.01 mm is
#  - ~160 float32 ulps at the box's largest coordinate (556 mm: ulp 6.1e-5 mm), so
#    the origin is well separated from the surface after rounding to float32;
#  - 50x smaller than the smallest gap in the scene (the light hangs 0.5 mm below
#    the ceiling), so no probe starts beyond a neighbouring surface;
#  - 5x smaller than Mitsuba's own spawn offset for continuation rays at this
#    scale ((1 + 556) * 8.9e-5 = 0.05 mm), so it adds nothing coarser than what
#    the path tracer already does; 1.8e-5 of the box size.
# Probes that do not hit the intended surface at t ~ DELTA are counted (none were).
DELTA_MM = 0.01

PIXELS = 256 * 256


# --------------------------------------------------------------------------- setup

def _pick_llvm():
    """Point Dr.Jit at the newest system libLLVM (>= 16) unless the user chose one."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    found = []
    for pat in ("/usr/lib/x86_64-linux-gnu/libLLVM-*.so*", "/usr/lib/aarch64-linux-gnu/libLLVM-*.so*",
                "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib64/libLLVM*.so*",
                "/opt/homebrew/opt/llvm/lib/libLLVM.dylib"):
        for f in glob.glob(pat):
            m = re.search(r"LLVM[-.]?(\d+)", os.path.basename(f)) or re.search(r"llvm-(\d+)", f)
            if m:
                found.append((int(m.group(1)), f))
    if not found:
        return None
    ver, path = max(found)
    if ver < 16:
        print(f"warning: newest libLLVM found is {ver} ({path}); Dr.Jit 1.5 needs >= 16 "
              "(apt-get install -y libllvm19)", file=sys.stderr)
    os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path


def _triangles(surface) -> np.ndarray:
    """Fan every polygon of a surface into triangles, keeping its winding: (T, 3, 3)."""
    tris = []
    for k in range(surface.n_faces):
        f = np.asarray(surface.face(k), dtype=np.float64)
        for i in range(1, len(f) - 1):
            tris.append([f[0], f[i], f[i + 1]])
    return np.asarray(tris, dtype=np.float64)


def _geometry_fingerprint(sc) -> str:
    """sha256 of the geometry, materials and camera the reference was made for."""
    h = hashlib.sha256()
    for s in sc.surfaces:
        h.update(s.name.encode())
        h.update(s.material.encode())
        h.update(np.round(_triangles(s), 6).astype("<f8").tobytes())
    for name in sorted(sc.materials):
        m = sc.materials[name]
        h.update(name.encode())
        h.update(np.asarray([*m.diffuse, *m.emission], dtype="<f8").tobytes())
    c = sc.camera
    h.update(np.asarray([*c.position, *c.look_at, *c.up, c.fov, c.width, c.height],
                        dtype="<f8").tobytes())
    return h.hexdigest()


def build_scene(mi, dr, sc, *, sampler: str, spp: int, max_depth: int, rr_depth: int):
    """Mitsuba scene dict from our Scene: one mesh per surface, our camera."""
    d = {"type": "scene"}
    tri_sets = {}
    for s in sc.surfaces:
        tris = _triangles(s)
        tri_sets[s.name] = tris
        verts = tris.reshape(-1, 3).astype(np.float32)
        faces = np.arange(len(verts), dtype=np.uint32).reshape(-1, 3)
        m = sc.materials[s.material]
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({"type": "diffuse",
                                      "reflectance": {"type": "rgb", "value": m.diffuse.tolist()}})
        if m.is_emitter:
            props["emitter"] = mi.load_dict({"type": "area",
                                             "radiance": {"type": "rgb", "value": m.emission.tolist()}})
        mesh = mi.Mesh(s.name, len(verts), len(faces), props=props,
                       has_vertex_normals=False, has_vertex_texcoords=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = dr.ravel(mi.Point3f(verts.T))
        params["faces"] = dr.ravel(mi.Vector3u(faces.T))
        params.update()
        d[s.name] = mesh
    cam = sc.camera
    d["sensor"] = {
        "type": "perspective",
        "fov": float(cam.fov), "fov_axis": "y",
        "near_clip": 1.0, "far_clip": 1.0e5,
        "to_world": mi.ScalarTransform4f().look_at(origin=list(map(float, cam.position)),
                                                   target=list(map(float, cam.look_at)),
                                                   up=list(map(float, cam.up))),
        "film": {"type": "hdrfilm", "width": int(cam.width), "height": int(cam.height),
                 "rfilter": {"type": "box"}, "pixel_format": "rgb",
                 "component_format": "float32", "sample_border": False},
        "sampler": {"type": sampler, "sample_count": int(spp)},
    }
    d["integrator"] = {"type": "path", "max_depth": int(max_depth), "rr_depth": int(rr_depth),
                       "hide_emitters": False}
    return mi.load_dict(d), tri_sets


def check_orientation(mi, scene, tri_sets):
    """Every Mitsuba face normal must be our front normal (the lit side)."""
    worst = 1.0
    for shape in scene.shapes():
        tris = tri_sets[shape.id()]
        cr = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        ours = cr / np.linalg.norm(cr, axis=1, keepdims=True)
        for k in range(shape.face_count()):
            n = np.array(shape.face_normal(k), dtype=np.float64).reshape(-1)[:3]
            worst = min(worst, float(ours[k] @ n))
    if worst < 0.9999:
        raise SystemExit(f"Mitsuba face normals disagree with ours (min cos {worst})")
    return worst


# --------------------------------------------------------------------------- image

def render_once(mi, dr, scene, spp: int, seed: int):
    t0, c0 = time.perf_counter(), time.process_time()
    img = mi.render(scene, spp=int(spp), seed=int(seed))
    arr = np.array(img, dtype=np.float64)  # forces evaluation
    return arr, time.perf_counter() - t0, time.process_time() - c0


def render_reference(mi, dr, scene, renders: int, spp: int, seed0: int, log):
    s1 = np.zeros((256, 256, 3))
    s2 = np.zeros((256, 256, 3))
    walls, cpus = [], []
    for k in range(renders):
        arr, w, c = render_once(mi, dr, scene, spp, seed0 + k)
        s1 += arr
        s2 += arr * arr
        walls.append(w)
        cpus.append(c)
        log(f"  render {k + 1}/{renders}: {spp} spp, seed {seed0 + k}, {w:.1f} s wall, "
            f"{c:.1f} s cpu, mean {arr.mean():.5f}")
    mean = s1 / renders
    var = np.maximum(s2 / renders - mean * mean, 0.0) * renders / (renders - 1)
    stderr = np.sqrt(var / renders)
    return mean, stderr, var, walls, cpus


def image_stats(mean, stderr, var_per_render, spp_per_render, renders):
    lit = mean.mean(axis=2) > 1e-6
    rel = np.where(mean > 1e-6, stderr / np.maximum(mean, 1e-30), np.nan)
    relc = rel[lit]
    out = {
        "mean_radiance_rgb": mean.reshape(-1, 3).mean(0).tolist(),
        "max_radiance_rgb": mean.reshape(-1, 3).max(0).tolist(),
        "pixels_black": int((~lit).sum()),
        "definition": "rel_stderr = stderr / radiance per pixel and channel, over pixels "
                      "whose mean RGB radiance > 1e-6; stderr = std over the renders / sqrt(renders)",
        "rel_stderr_mean": float(np.nanmean(relc)),
        "rel_stderr_median": float(np.nanmedian(relc)),
        "rel_stderr_p95": float(np.nanpercentile(relc, 95)),
        "rel_stderr_max": float(np.nanmax(relc)),
        "rel_stderr_mean_per_channel": [float(np.nanmean(rel[..., c][lit])) for c in range(3)],
        "image_mean_rel_stderr_rgb": (np.sqrt((stderr ** 2).sum((0, 1))) / PIXELS
                                      / mean.mean((0, 1))).tolist(),
    }
    # per-sample (1 spp) relative variance: var of one render * its spp (exact for the
    # independent sampler; for a stratified sampler it is the equivalent per-spp value)
    rv = var_per_render * spp_per_render / np.maximum(mean, 1e-30) ** 2
    out["rel_variance_per_spp_mean"] = float(np.mean(rv[lit]))
    out["rel_variance_per_spp_median"] = float(np.median(rv[lit]))
    out["rel_std_per_spp_mean"] = float(np.mean(np.sqrt(rv[lit])))
    return out


def clamp01(x):
    return np.clip(x, 0.0, 1.0)


def error_metrics(img, ref):
    a, b = clamp01(img), clamp01(ref)
    diff = np.abs(a - b)
    return {
        "rel_l1": float(diff.sum() / b.sum()),
        "mrae": float(np.mean(diff / (b + 0.01))),
        "rmse": float(np.sqrt(np.mean((a - b) ** 2))),
    }


def error_curve(mi, dr, build, sampler, counts, seed0, ref, ref_stderr, log, repeats_small=3):
    scene, _ = build(sampler=sampler, spp=max(counts))
    # warm up the kernels (JIT compile) outside the timings
    render_once(mi, dr, scene, 1, seed0 + 999)
    rows = []
    for i, n in enumerate(counts):
        arr, w, c = render_once(mi, dr, scene, n, seed0 + i)
        ws, cs = [w], [c]
        for r in range(repeats_small if n <= 16 else 0):
            _, w2, c2 = render_once(mi, dr, scene, n, seed0 + 100 + 10 * i + r)
            ws.append(w2)
            cs.append(c2)
        row = {"spp": int(n), "seed": int(seed0 + i),
               "wall_s": float(np.median(ws)), "cpu_s": float(np.median(cs))}
        row.update(error_metrics(arr, ref))
        rows.append(row)
        log(f"  {sampler} {n:5d} spp: rel_l1 {row['rel_l1']:.4f} mrae {row['mrae']:.4f} "
            f"rmse {row['rmse']:.5f}, {row['wall_s']:.2f} s wall")
    # the error the reference's own noise adds (expected |N(0, se)| on the clamped image)
    b = clamp01(ref)
    se = np.where(ref < 1.0, ref_stderr, 0.0)
    floor = {"rel_l1": float(np.sqrt(2 / np.pi) * se.sum() / b.sum()),
             "mrae": float(np.mean(np.sqrt(2 / np.pi) * se / (b + 0.01))),
             "rmse": float(np.sqrt(np.mean(se ** 2)))}
    return rows, floor


# --------------------------------------------------------------------------- surfaces

def surface_radiance(mi, dr, scene, sc, tri_sets, n_samples: int, batch: int, seed0: int, log):
    integ = scene.integrator()
    shapes = {s.id(): s for s in scene.shapes()}
    out = {}
    for si_idx, s in enumerate(sc.surfaces):
        tris = tri_sets[s.name]
        cr = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        area = 0.5 * np.linalg.norm(cr, axis=1)
        nrm = cr / (2 * area[:, None])
        rng = np.random.default_rng([seed0, si_idx])
        s1 = np.zeros(3)
        s2 = np.zeros(3)
        batch_means = []
        misses = 0
        t0, c0 = time.perf_counter(), time.process_time()
        nb = n_samples // batch
        for b in range(nb):
            t = rng.choice(len(tris), batch, p=area / area.sum())
            u, v = rng.random(batch), rng.random(batch)
            su = np.sqrt(u)
            w0, w1, w2 = 1 - su, su * (1 - v), su * v
            p = w0[:, None] * tris[t, 0] + w1[:, None] * tris[t, 1] + w2[:, None] * tris[t, 2]
            n = nrm[t]
            o = (p + DELTA_MM * n).astype(np.float32)
            dirn = (-n).astype(np.float32)
            ray = mi.Ray3f(o=mi.Point3f(o[:, 0], o[:, 1], o[:, 2]),
                           d=mi.Vector3f(dirn[:, 0], dirn[:, 1], dirn[:, 2]))
            hit = scene.ray_intersect(ray)
            ok = np.array((hit.shape == mi.ShapePtr(shapes[s.name]))
                          & (dr.abs(hit.t - DELTA_MM) < 0.1 * DELTA_MM))
            misses += int((~ok).sum())
            sampler = mi.load_dict({"type": "independent"})
            sampler.seed(int(seed0 * 1000 + si_idx * 100 + b), batch)
            L, _, _ = integ.sample(scene, sampler, ray, None, True)
            dr.eval(L)  # one kernel for all three channels (else each is traced anew)
            L = np.stack([np.array(L[c], dtype=np.float64) for c in range(3)], axis=1)
            s1 += L.sum(0)
            s2 += (L * L).sum(0)
            batch_means.append(L.mean(0))
        N = nb * batch
        mean = s1 / N
        var = np.maximum(s2 / N - mean * mean, 0.0) * N / (N - 1)
        se = np.sqrt(var / N)
        bm = np.array(batch_means)
        se_batches = bm.std(0, ddof=1) / np.sqrt(len(bm)) if len(bm) > 1 else se
        m = sc.materials[s.material]
        out[s.name] = {
            "radiance": mean.tolist(),
            "stderr": se.tolist(),
            "rel_stderr": (se / np.maximum(mean, 1e-30)).tolist(),
            "stderr_from_batch_means": se_batches.tolist(),
            "samples": int(N),
            "reflected": (mean - m.emission).tolist(),
            "emission": m.emission.tolist(),
            "material": s.material,
            "area_mm2": float(area.sum()),
            "probe_misses": misses,
            "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
        }
        log(f"  {s.name:12s} L = [{mean[0]:.5f} {mean[1]:.5f} {mean[2]:.5f}]  rel se = "
            f"[{se[0] / mean[0]:.2e} {se[1] / mean[1]:.2e} {se[2] / mean[2]:.2e}]  misses {misses}")
    return out


# --------------------------------------------------------------------------- output

def write_png(path: Path, img):
    from PIL import Image
    x = clamp01(img)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    Image.fromarray(np.round(srgb * 255).astype(np.uint8)).save(path, optimize=True)


def machine_info():
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--renders", type=int, default=32, help="independent reference renders")
    ap.add_argument("--spp", type=int, default=256, help="samples per pixel of each render")
    ap.add_argument("--sampler", default="multijitter",
                    help="Mitsuba sampler of the reference renders")
    ap.add_argument("--surface-samples", type=int, default=1 << 23, help="probes per surface")
    ap.add_argument("--batch", type=int, default=1 << 20, help="probes per surface batch")
    ap.add_argument("--max-depth", type=int, default=64)
    ap.add_argument("--rr-depth", type=int, default=10)
    ap.add_argument("--curve", default="1,4,16,64,256,1024", help="spp of the error curve")
    ap.add_argument("--curve-samplers", default="independent,multijitter")
    ap.add_argument("--seed", type=int, default=20240601, help="base seed")
    ap.add_argument("--out-dir", type=Path, default=HERE)
    ap.add_argument("--png", type=Path, default=REPO / "docs" / "images" / "cornell_reference.png")
    ap.add_argument("--quick", action="store_true",
                    help="tiny smoke run (4 x 16 spp, 2^16 probes); writes to --out-dir")
    args = ap.parse_args(argv)
    if args.quick:
        args.renders, args.spp, args.surface_samples, args.batch = 4, 16, 1 << 16, 1 << 15
        args.curve = "1,4,16"
        if args.out_dir == HERE:
            raise SystemExit("--quick needs --out-dir (it must not overwrite the reference)")
        if args.png == REPO / "docs" / "images" / "cornell_reference.png":
            args.png = args.out_dir / "cornell_reference.png"

    llvm = _pick_llvm() if args.variant.startswith("llvm") else None
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(args.variant)
    from radiosity.io import load_scene

    args.out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    load0 = os.getloadavg()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f}s] {msg}", flush=True)

    sc = load_scene("cornell-box")
    assert (sc.camera.width, sc.camera.height) == (256, 256)

    def build(sampler, spp):
        return build_scene(mi, dr, sc, sampler=sampler, spp=spp,
                           max_depth=args.max_depth, rr_depth=args.rr_depth)

    scene, tri_sets = build(args.sampler, args.spp)
    min_cos = check_orientation(mi, scene, tri_sets)
    log(f"mitsuba {mi.__version__}, drjit {dr.__version__}, variant {args.variant}, "
        f"libLLVM {llvm}, {dr.thread_count()} threads; normals agree (min cos {min_cos:.6f})")

    # warm-up: compile the kernels once, outside the timings
    _, w_jit, _ = render_once(mi, dr, scene, 1, args.seed - 1)
    log(f"warm-up render (JIT compile) {w_jit:.1f} s")

    log(f"surface radiance: {args.surface_samples} probes per surface")
    t0 = time.perf_counter()
    surfaces = surface_radiance(mi, dr, scene, sc, tri_sets, args.surface_samples,
                                args.batch, args.seed % 100000, log)
    t_surfaces = time.perf_counter() - t0

    log(f"reference image: {args.renders} renders x {args.spp} spp ({args.sampler})")
    t0 = time.perf_counter()
    seed_img = args.seed + 1000
    mean, stderr, var, walls, cpus = render_reference(mi, dr, scene, args.renders, args.spp,
                                                      seed_img, log)
    t_image = time.perf_counter() - t0
    img = mean.astype(np.float32)

    # orientation of the image: red wall on the left, green on the right
    left, right = mean[:, :20].mean((0, 1)), mean[:, -20:].mean((0, 1))
    if not (left[0] > left[1] and right[1] > right[0]):
        raise SystemExit(f"image is mirrored: left {left}, right {right}")

    stats = image_stats(mean, stderr, var, args.spp, args.renders)
    log(f"image: mean {stats['mean_radiance_rgb']}, per-pixel rel stderr mean "
        f"{stats['rel_stderr_mean']:.4%} median {stats['rel_stderr_median']:.4%} "
        f"p95 {stats['rel_stderr_p95']:.4%}")

    curves, floor = {}, None
    counts = [int(c) for c in args.curve.split(",") if c]
    for k, smp in enumerate([s for s in args.curve_samplers.split(",") if s]):
        log(f"error curve, {smp} sampler")
        rows, floor = error_curve(mi, dr, build, smp, counts, args.seed + 5000 + 1000 * k,
                                  mean, stderr, log)
        curves[smp] = rows
    t_total = time.perf_counter() - t_start

    spp_total = args.renders * args.spp
    walls_a, cpus_a = np.array(walls), np.array(cpus)
    data = {
        "what": "Path-traced reference of the radiosity package's built-in 'cornell-box' "
                "scene (Mitsuba 3). Radiance in W sr^-1 m^-2 per RGB channel, the units of "
                "Material.emission. Made by benchmarks/reference/make_cornell_reference.py.",
        "scene": "cornell-box",
        "geometry_sha256": _geometry_fingerprint(sc),
        "camera": {"position": list(sc.camera.position), "look_at": list(sc.camera.look_at),
                   "up": list(sc.camera.up), "fov_deg_vertical": sc.camera.fov,
                   "width": sc.camera.width, "height": sc.camera.height},
        "image_file": "cornell_reference.npy",
        "image_layout": "(256, 256, 3) float32, row 0 = top, column 0 = left (red wall), "
                        "linear radiance, box pixel filter (pixel-area mean)",
        "stderr_file": "cornell_reference_stderr.npy",
        "stderr_layout": "(256, 256, 3) float16, standard error of each pixel and channel",
        "renderer": {
            "mitsuba": mi.__version__, "drjit": dr.__version__, "variant": args.variant,
            "libllvm": os.path.basename(llvm) if llvm else None,
            "integrator": {"type": "path", "max_depth": args.max_depth,
                           "rr_depth": args.rr_depth, "hide_emitters": False},
            "bsdf": "diffuse (one-sided, RGB reflectance = Material.diffuse)",
            "emitter": "area, RGB radiance = Material.emission, on a diffuse BSDF",
            "rfilter": "box", "film": "hdrfilm rgb float32",
            "threads": dr.thread_count(),
        },
        "image": {
            "sampler": args.sampler, "renders": args.renders, "spp_per_render": args.spp,
            "spp_total": spp_total, "seeds": [seed_img, seed_img + args.renders - 1],
            "accumulation": "each render summed by Mitsuba in float32 over spp_per_render; "
                            "renders averaged here in float64",
            **stats,
        },
        "surfaces": surfaces,
        "surfaces_method": {
            "definition": "area-weighted mean outgoing radiance over all of the surface's "
                          "polygons (including parts hidden under the blocks or above the "
                          "light, which are black), per RGB channel",
            "probe": f"uniform points by area over the fan triangles; a ray from p + {DELTA_MM} mm * n "
                     "toward -n traced by the same path integrator, so it returns emission + "
                     "reflected radiance leaving p; mean and sample variance in float64",
            "delta_mm": DELTA_MM,
            "sampler": "independent",
            "samples_per_surface": args.surface_samples,
            "batch": args.batch,
            "point_rng": f"numpy default_rng([{args.seed % 100000}, surface index])",
        },
        "error_curve": {
            "definition": "one render of spp samples per pixel (own seeds, independent of the "
                          "reference) vs the reference, both clamped to [0, 1] per channel: "
                          "rel_l1 = sum|a - b| / sum b; mrae = mean(|a - b| / (b + 0.01)); "
                          "rmse = sqrt(mean (a - b)^2). wall_s/cpu_s: time of that render "
                          "alone (kernels already compiled; median of 4 runs for spp <= 16).",
            "reference_noise_floor": floor if curves else None,
            **curves,
        },
        "timing": {
            "wall_s_total": t_total,
            "wall_s_surfaces": t_surfaces,
            "wall_s_image": t_image,
            "wall_s_jit_warmup": w_jit,
            "image_render_wall_s_median": float(np.median(walls_a)),
            "image_render_cpu_s_median": float(np.median(cpus_a)),
            "ns_per_sample_wall": float(np.median(walls_a) / (args.spp * PIXELS) * 1e9),
            "ns_per_sample_cpu": float(np.median(cpus_a) / (args.spp * PIXELS) * 1e9),
            "note": "ns_per_sample_* = time of one reference render / (spp * 65536 pixels); "
                    "cpu = process CPU time of all threads. The machine was shared with other "
                    "jobs, so wall times are upper bounds; cpu times are steadier.",
            "loadavg_start": list(load0),
            "loadavg_end": list(os.getloadavg()),
        },
        "machine": machine_info(),
        "base_seed": args.seed,
        "command": " ".join([os.path.basename(sys.argv[0])] + (argv if argv is not None else sys.argv[1:])),
    }
    np.save(args.out_dir / "cornell_reference.npy", img)
    np.save(args.out_dir / "cornell_reference_stderr.npy", stderr.astype(np.float16))
    (args.out_dir / "cornell_reference.json").write_text(json.dumps(data, indent=1) + "\n")
    args.png.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.png, img)
    log(f"wrote {args.out_dir / 'cornell_reference.json'} and the images; total {t_total:.0f} s")


if __name__ == "__main__":
    main()
