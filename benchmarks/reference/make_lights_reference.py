"""Make the path-traced reference for point, spot and directional lights with Mitsuba 3.

    pip install -r benchmarks/reference/requirements.txt     # mitsuba + drjit
    python benchmarks/reference/make_lights_reference.py     # ~10 min on 2 cores
    python benchmarks/reference/make_lights_reference.py --quick --out-dir /tmp/ref

Mitsuba is a benchmark-only dependency: the ``radiosity`` package never imports it,
and ``tests/test_lights_reference.py`` reads the stored JSON, not this script.

The scenes are the built-in ``cornell-box`` (``radiosity.io.load_scene``), meshed
for Mitsuba by ``make_cornell_reference.build_scene`` (one-sided diffuse BSDFs, our
winding), with the ceiling light's emission set to 0: its quad stays, as a diffuse
surface of reflectance 0.78 hanging 0.5 mm under the ceiling. Two cases:

- ``point_spot``: a point light under the ceiling and a spot light in a front
  corner aimed down at the tall block, with glTF's cone falloff between inner
  15 and outer 30 degrees, so the floor, walls and blocks are partly outside its
  cone;
- ``sun``: a directional light only, entering through the box's open front
  (z = 0; the box has no front wall), 55 degrees above the horizon.

Units are the same numbers on both sides (checked by :func:`convention_checks` on a
plane before anything else): our point/spot intensity I (W sr^-1) is Mitsuba's
``point``/``spot`` ``intensity``, our directional irradiance E (W per square scene
unit on a surface facing the light) is Mitsuba's ``directional`` ``irradiance``.

Spot falloff: Mitsuba's ``spot`` ramps *linearly in the angle* between
``beam_width`` and ``cutoff_angle``; glTF (ours) ramps as ``t^2`` with t linear in
the *cosine*. So the Mitsuba spot is given ``beam_width = cutoff_angle = outer``
(no ramp of its own) and a projected ``texture`` that holds glTF's falloff, sampled
at 2048 x 2048 (bilinear) over Mitsuba's projection ``uv = 0.5 + 0.5 tan(a) /
tan(cutoff) (cos phi, sin phi)``; the check on a plane gives its error.

Per-surface mean outgoing radiance is estimated as in ``make_cornell_reference``
(uniform points by area, a probe ray from ``p + DELTA n`` toward ``-n`` traced by
the path integrator), in the ``scalar_rgb`` variant (no LLVM needed), one probe at
a time, spread over processes. It writes ``lights_reference.json`` beside itself
(or into ``--out-dir``) and, unless ``--no-images``, small Mitsuba renders of both
views (``docs/images/lights_reference.png``, with ours beside them when the package
can run).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path.insert(0, str(HERE))

from make_cornell_reference import (  # noqa: E402
    DELTA_MM, _geometry_fingerprint, _triangles, build_scene, check_orientation,
    machine_info, write_png)

# Resolution of the texture that carries glTF's cone falloff into Mitsuba's spot.
SPOT_TEXTURE = 2048

# The scene definitions, in our terms; the test rebuilds the scenes from these
# (stored in the JSON) without Mitsuba.
LIGHT_QUAD = {"light": {"diffuse": [0.78, 0.78, 0.78], "emission": [0.0, 0.0, 0.0]}}
CASES = {
    "point_spot": {
        "base_scene": "cornell-box",
        "material_overrides": LIGHT_QUAD,
        "lights": [
            {"type": "point", "position": [278.0, 480.0, 250.0],
             "intensity": [60000.0, 50000.0, 40000.0]},
            {"type": "spot", "position": [60.0, 520.0, 60.0], "target": [370.0, 160.0, 350.0],
             "intensity": [30000.0, 45000.0, 70000.0], "inner_deg": 15.0, "outer_deg": 30.0},
        ],
    },
    "sun": {
        "base_scene": "cornell-box",
        "material_overrides": LIGHT_QUAD,
        # az 25, el 55 (radiosity.lights.sun_direction): the sun stands in front of the
        # open box (-z), a little to the +x side, and shines in through the front
        "lights": [{"type": "directional", "azimuth_deg": 25.0, "elevation_deg": 55.0,
                    "irradiance": [14.0, 12.5, 10.0]}],
    },
}


# --------------------------------------------------------------------------- our side

def our_scene(case: dict):
    """The case as a radiosity Scene (also what the test does)."""
    from radiosity.io import load_scene
    from radiosity.lights import DirectionalLight, PointLight, SpotLight, sun_direction
    from radiosity.scene import Material

    sc = load_scene(case["base_scene"])
    for name, m in case["material_overrides"].items():
        sc.materials[name] = Material(name, diffuse=m["diffuse"], emission=m["emission"])
    lights = []
    for li in case["lights"]:
        if li["type"] == "point":
            lights.append(PointLight(li["position"], li["intensity"]))
        elif li["type"] == "spot":
            d = np.subtract(li["target"], li["position"])
            lights.append(SpotLight(li["position"], d, li["intensity"], li["inner_deg"],
                                    li["outer_deg"]))
        else:
            lights.append(DirectionalLight(sun_direction(li["azimuth_deg"], li["elevation_deg"]),
                                           li["irradiance"]))
    sc.lights = tuple(lights)
    sc.validate()
    return sc


# --------------------------------------------------------------------------- Mitsuba side

def gltf_falloff_texture(inner_deg: float, outer_deg: float, n: int = SPOT_TEXTURE) -> np.ndarray:
    """(n, n, 3) float32: glTF's spot falloff over Mitsuba's spot projection.

    Mitsuba looks the texture up at ``uv = 0.5 + 0.5 (x, y) / (z tan(cutoff))`` for
    a local direction (x, y, z); so the texel at radius rr (in [0, 1] of the disc)
    is the direction at ``tan(a) = rr tan(outer)``.
    """
    u = (np.arange(n) + 0.5) / n * 2 - 1
    x, y = np.meshgrid(u, u)
    tan_a = np.hypot(x, y) * math.tan(math.radians(outer_deg))
    cos_a = 1 / np.sqrt(1 + tan_a ** 2)
    ci, co = math.cos(math.radians(inner_deg)), math.cos(math.radians(outer_deg))
    t = np.clip((cos_a - co) / (ci - co), 0, 1) ** 2
    return np.repeat(t[..., None].astype(np.float32), 3, axis=2)


def gltf_falloff(cos_a, inner_deg, outer_deg):
    ci, co = math.cos(math.radians(inner_deg)), math.cos(math.radians(outer_deg))
    return np.clip((np.asarray(cos_a) - co) / (ci - co), 0, 1) ** 2


def mitsuba_emitter(mi, li: dict):
    T = mi.ScalarTransform4f
    if li["type"] == "point":
        return {"type": "point", "position": list(map(float, li["position"])),
                "intensity": {"type": "rgb", "value": list(map(float, li["intensity"]))}}
    if li["type"] == "spot":
        p, tgt = np.asarray(li["position"], float), np.asarray(li["target"], float)
        d = (tgt - p) / np.linalg.norm(tgt - p)
        up = [0.0, 1.0, 0.0] if abs(d[1]) < 0.9 else [1.0, 0.0, 0.0]
        bmp = mi.Bitmap(gltf_falloff_texture(li["inner_deg"], li["outer_deg"]))
        return {"type": "spot", "to_world": T().look_at(origin=p.tolist(), target=tgt.tolist(), up=up),
                "intensity": {"type": "rgb", "value": list(map(float, li["intensity"]))},
                "cutoff_angle": float(li["outer_deg"]), "beam_width": float(li["outer_deg"]),
                "texture": {"type": "bitmap", "bitmap": bmp, "raw": True,
                            "filter_type": "bilinear", "wrap_mode": "clamp"}}
    from radiosity.lights import sun_direction
    d = sun_direction(li["azimuth_deg"], li["elevation_deg"])
    return {"type": "directional", "direction": list(d),
            "irradiance": {"type": "rgb", "value": list(map(float, li["irradiance"]))}}


def _mesh(mi, name: str, tris: np.ndarray, rho, emission=None):
    """A one-sided diffuse Mitsuba mesh of (T, 3, 3) triangles, in any variant; with
    ``emission`` (RGB radiance, not all 0) an ``area`` emitter too."""
    verts = tris.reshape(-1, 3).astype(np.float32)
    faces = np.arange(len(verts), dtype=np.uint32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse",
                                  "reflectance": {"type": "rgb", "value": list(map(float, rho))}})
    if emission is not None and np.any(np.asarray(emission) > 0):
        props["emitter"] = mi.load_dict({"type": "area", "radiance": {
            "type": "rgb", "value": list(map(float, emission))}})
    mesh = mi.Mesh(name, len(verts), len(verts) // 3, props=props,
                   has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = type(params["vertex_positions"])(verts.ravel())
    params["faces"] = type(params["faces"])(faces)
    params.update()
    return mesh


def mitsuba_scene(mi, dr, case: dict, *, spp: int = 16, max_depth: int = 64, rr_depth: int = 10):
    """The case in Mitsuba: Cornell's meshes, sensor and integrator plus our lights."""
    sc = our_scene(case)
    # the Cornell script's camera and integrator (it is given no surfaces: its mesh
    # upload is for the vectorised variants only); the meshes are made here
    base, _ = build_scene(mi, dr, SimpleNamespace(surfaces=[], materials={}, camera=sc.camera),
                          sampler="independent", spp=spp, max_depth=max_depth, rr_depth=rr_depth)
    d = {"type": "scene", "sensor": base.sensors()[0], "integrator": base.integrator()}
    tri_sets = {}
    for s in sc.surfaces:
        tri_sets[s.name] = tris = _triangles(s)
        d[s.name] = _mesh(mi, s.name, tris, sc.materials[s.material].diffuse)
    for k, li in enumerate(case["lights"]):
        d[f"light{k}"] = mitsuba_emitter(mi, li)
    return mi.load_dict(d), tri_sets, sc


def convention_checks(mi):
    """Mitsuba's emitters against the closed forms we use, on a plane (rho 0.5, no walls)."""
    T = mi.ScalarTransform4f
    rho, h, I, E = 0.5, 2.0, 7.0, 3.0

    def plane(emitter):
        return mi.load_dict({
            "type": "scene",
            "plane": {"type": "rectangle", "to_world": T().scale(1000.0),      # normal +z
                      "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [rho] * 3}}},
            "em": emitter, "integrator": {"type": "path", "max_depth": 4}})

    def probe(scene, x, y):
        s = mi.load_dict({"type": "independent"})
        s.seed(1)
        L, _, _ = scene.integrator().sample(scene, s, mi.Ray3f(o=mi.Point3f(x, y, 0.01),
                                                               d=mi.Vector3f(0, 0, -1)), None, True)
        return float(L[0])

    rows = []
    sc = plane({"type": "point", "position": [0, 0, h], "intensity": {"type": "rgb", "value": [I] * 3}})
    for x, y in [(0, 0), (1, 0), (2, 1), (3, -2)]:
        r2 = x * x + y * y + h * h
        rows.append({"light": "point", "at": [x, y], "mitsuba": probe(sc, x, y),
                     "closed_form": rho / math.pi * I * h / math.sqrt(r2) / r2})
    dvec = np.array([0.3, 0.2, -1.0]) / np.linalg.norm([0.3, 0.2, -1.0])
    sc = plane({"type": "directional", "direction": dvec.tolist(),
                "irradiance": {"type": "rgb", "value": [E] * 3}})
    rows.append({"light": "directional", "at": [0.5, 0.5], "mitsuba": probe(sc, 0.5, 0.5),
                 "closed_form": rho / math.pi * E * -dvec[2]})
    inner, outer = 15.0, 30.0
    sc = plane(mitsuba_emitter(mi, {"type": "spot", "position": [0, 0, h], "target": [0, 0, 0],
                                    "intensity": [I] * 3, "inner_deg": inner, "outer_deg": outer}))
    for x, y in [(0, 0), (0.5, 0), (0, 0.6), (0.5, 0.5), (-0.65, 0.3), (0.9, 0), (1.0, 0.2),
                 (1.1, 0), (1.2, 0)]:
        r2 = x * x + y * y + h * h
        cos = h / math.sqrt(r2)
        rows.append({"light": "spot 15-30 deg", "at": [x, y], "angle_deg": math.degrees(math.acos(cos)),
                     "mitsuba": probe(sc, x, y),
                     "closed_form": rho / math.pi * I * cos / r2 * float(gltf_falloff(cos, inner, outer))})
    for r in rows:
        r["rel_diff"] = (r["mitsuba"] - r["closed_form"]) / max(r["closed_form"], 1e-3 * I / h ** 2)
    return rows


# --------------------------------------------------------------------------- probes

def probe_surface(mi, scene, shape, tris, n: int, batch: int, seed: int, si_idx: int,
                  delta: float):
    """Outgoing radiance at ``n`` points of one surface (its triangles ``tris``, (T, 3, 3)),
    sampled uniformly by area in batches, each probed by a ray started ``delta`` in front
    and aimed back at it; every 64th probe is checked to land on ``shape`` at ``delta``.

    Returns (n, 3) radiance, the misses among the checked probes, and the (T,) areas.
    """
    integ = scene.integrator()
    cr = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    area = 0.5 * np.linalg.norm(cr, axis=1)
    nrm = cr / (2 * area[:, None])
    rng = np.random.default_rng([seed, si_idx])
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(int((seed * 1000 + si_idx) % 2 ** 32))
    L = np.zeros((n, 3))
    misses = 0
    for b0 in range(0, n, batch):
        m = min(batch, n - b0)
        t = rng.choice(len(tris), m, p=area / area.sum())
        su, v = np.sqrt(rng.random(m)), rng.random(m)
        p = ((1 - su)[:, None] * tris[t, 0] + (su * (1 - v))[:, None] * tris[t, 1]
             + (su * v)[:, None] * tris[t, 2])
        o = (p + delta * nrm[t]).astype(np.float32).tolist()
        dn = (-nrm[t]).astype(np.float32).tolist()
        for k in range(m):
            ray = mi.Ray3f(o=mi.Point3f(*o[k]), d=mi.Vector3f(*dn[k]))
            if k % 64 == 0:
                hit = scene.ray_intersect(ray)
                if not (hit.shape == shape and abs(hit.t - delta) < 0.1 * delta):
                    misses += 1
            r, _, _ = integ.sample(scene, sampler, ray, None, True)
            L[b0 + k] = (r[0], r[1], r[2])
    return L, misses, area


_WORKER = {}


def _probe_task(args):
    """Mean outgoing radiance of one surface of one case: (case, surface index, n, seed)."""
    case_name, case, si_idx, n, batch, seed, variant = args
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(variant)
    if case_name not in _WORKER:
        _WORKER.clear()
        _WORKER[case_name] = mitsuba_scene(mi, dr, case)
    scene, tri_sets, sc = _WORKER[case_name]
    s = sc.surfaces[si_idx]
    shape = {sh.id(): sh for sh in scene.shapes()}[s.name]
    tris = tri_sets[s.name]
    t0, c0 = time.perf_counter(), time.process_time()
    L, misses, area = probe_surface(mi, scene, shape, tris, n, batch, seed, si_idx, DELTA_MM)
    mean = L.mean(0)
    se = L.std(0, ddof=1) / math.sqrt(n)
    bm = L[: (n // batch) * batch].reshape(-1, batch, 3).mean(1)
    se_b = bm.std(0, ddof=1) / math.sqrt(len(bm)) if len(bm) > 1 else se
    mat = sc.materials[s.material]
    return case_name, s.name, {
        "radiance": mean.tolist(), "stderr": se.tolist(),
        "rel_stderr": (se / np.maximum(mean, 1e-30)).tolist(),
        "stderr_from_batch_means": se_b.tolist(),
        "samples": int(n), "material": s.material, "reflectance": mat.diffuse.tolist(),
        "area_mm2": float(area.sum()), "probe_misses_of_checked": [misses, (n + 63) // 64],
        "seed": [int(seed), si_idx], "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0}


# --------------------------------------------------------------------------- images

def render_images(mi, dr, spp, seed, variant):
    out = {}
    for name, case in CASES.items():
        scene, _, _ = mitsuba_scene(mi, dr, case, spp=spp)
        t0 = time.perf_counter()
        out[name] = (np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64),
                     time.perf_counter() - t0)
    return out


def ours_images():
    try:
        from radiosity.pipeline.runner import Settings, run
    except ImportError:
        return None
    return {name: run(our_scene(case), Settings()).image for name, case in CASES.items()}


# stops for the picture only (the sun's case is far brighter)
PICTURE_EXPOSURE = {"point_spot": 0.5, "sun": -1.5}


def picture(path: Path, mits: dict, ours: dict | None):
    """Mitsuba's render (left) beside ours (right), one row per case."""
    rows = []
    for name in CASES:
        scale = 2.0 ** PICTURE_EXPOSURE[name]
        tiles = [mits[name][0]] + ([ours[name]] if ours else [])
        rows.append(np.concatenate([np.pad(t * scale, ((2, 2), (2, 2), (0, 0)), constant_values=1)
                                    for t in tiles], axis=1))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, np.concatenate(rows, axis=0))


# --------------------------------------------------------------------------- main

def probe_arguments(argv, doc: str, *, target: float, pilot: int, max_samples: int, batch: int,
                    seed: int, image_spp: int, png: str, quick: tuple[int, int, int]):
    """The options of a per-surface probe reference (this script's and the real scenes'),
    parsed; ``--quick`` sets pilot, most and batch probes to ``quick``, 4 spp images,
    and needs an ``--out-dir`` (it must not overwrite the reference)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--target-rel-stderr", type=float, default=target,
                    help="aim of each surface's relative standard error (its worst channel)")
    ap.add_argument("--pilot", type=int, default=pilot, help="pilot probes per surface")
    ap.add_argument("--max-samples", type=int, default=max_samples, help="most probes per surface")
    ap.add_argument("--batch", type=int, default=batch, help="probes per batch (batch-mean stderr)")
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--image-spp", type=int, default=image_spp)
    ap.add_argument("--no-images", action="store_true")
    ap.add_argument("--out-dir", type=Path, default=HERE)
    ap.add_argument("--png", type=Path, default=REPO / "docs" / "images" / png)
    ap.add_argument("--quick", action="store_true",
                    help=f"2^{quick[1].bit_length() - 1} probes per surface, 4 spp images")
    args = ap.parse_args(argv)
    if args.quick:
        (args.pilot, args.max_samples, args.batch), args.image_spp = quick, 4
        if args.out_dir == HERE:
            raise SystemExit("--quick needs --out-dir (it must not overwrite the reference)")
        args.png = args.out_dir / png
    return args


def main(argv=None):
    args = probe_arguments(argv, __doc__, target=0.0025, pilot=1 << 14, max_samples=1 << 22,
                           batch=1 << 14, seed=20240714, image_spp=256,
                           png="lights_reference.png", quick=(1 << 11, 1 << 13, 1 << 10))

    import drjit as dr
    import mitsuba as mi
    mi.set_variant(args.variant)
    t_start = time.perf_counter()
    load0 = os.getloadavg()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f}s] {msg}", flush=True)

    checks = convention_checks(mi)
    worst = max(abs(r["rel_diff"]) for r in checks)
    for r in checks:
        log(f"  check {r['light']:15s} at {r['at']}: mitsuba {r['mitsuba']:.6f} closed form "
            f"{r['closed_form']:.6f} ({r['rel_diff']:+.2e})")
    if worst > 2e-3:
        raise SystemExit(f"Mitsuba's emitters disagree with the closed forms ({worst:.2e})")

    meta, surf_index = {}, {}
    for name, case in CASES.items():
        scene, tri_sets, sc = mitsuba_scene(mi, dr, case)
        meta[name] = {"min_cos": check_orientation(mi, scene, tri_sets),
                      "geometry_sha256": _geometry_fingerprint(sc)}
        surf_index[name] = [s.name for s in sc.surfaces]
    log(f"mitsuba {mi.__version__}, drjit {dr.__version__}, {args.variant}; "
        f"{sum(map(len, surf_index.values()))} surfaces on {args.processes} processes")
    ctx = mp.get_context("spawn")
    pool = ctx.Pool(args.processes)

    # pilot: each surface's per-probe spread, to give it the probes that reach the
    # target standard error (the pilot's own probes, on other seeds, are not reused,
    # so the final estimate does not depend on the stopping rule)
    t0 = time.perf_counter()
    pilot_tasks = [(name, case, si, args.pilot, args.pilot, args.seed + 500 + ci, args.variant)
                   for ci, (name, case) in enumerate(CASES.items())
                   for si in range(len(surf_index[name]))]
    plan = {}
    for cname, sname, r in pool.imap_unordered(_probe_task, pilot_tasks):
        rel_std = max(r["rel_stderr"]) * math.sqrt(r["samples"])
        n = math.ceil(1.3 * (rel_std / args.target_rel_stderr) ** 2 / args.batch) * args.batch
        plan[cname, sname] = int(min(max(n, args.batch), args.max_samples))
        log(f"  pilot {cname:10s} {sname:12s} rel std per probe {rel_std:.2f}: "
            f"{plan[cname, sname]} probes")
    t_pilot = time.perf_counter() - t0
    tasks = [(name, case, si, plan[name, sname], args.batch, args.seed + ci, args.variant)
             for ci, (name, case) in enumerate(CASES.items())
             for si, sname in enumerate(surf_index[name])]
    tasks.sort(key=lambda t: -t[3])     # longest first: the two processes end together
    log(f"probes: {sum(t[3] for t in tasks)} in all")
    t0 = time.perf_counter()
    results = {name: {} for name in CASES}
    with pool:
        for cname, sname, r in pool.imap_unordered(_probe_task, tasks):
            results[cname][sname] = r
            L, rs = r["radiance"], r["rel_stderr"]
            log(f"  {cname:10s} {sname:12s} L = [{L[0]:.5f} {L[1]:.5f} {L[2]:.5f}] rel se = "
                f"[{rs[0]:.2e} {rs[1]:.2e} {rs[2]:.2e}] {r['wall_s']:.0f} s")
    t_probes = time.perf_counter() - t0

    images = None
    if not args.no_images:
        log(f"images: {args.image_spp} spp")
        images = render_images(mi, dr, args.image_spp, args.seed + 77, args.variant)
        ours = ours_images()
        picture(args.png, images, ours)

    cases_out = {}
    for ci, (name, case) in enumerate(CASES.items()):
        sc = our_scene(case)
        order = [s.name for s in sc.surfaces]
        cases_out[name] = {
            **case,
            "surfaces": {k: results[name][k] for k in order},
            "geometry_sha256": meta[name]["geometry_sha256"],
            "normals_min_cos": meta[name]["min_cos"],
            "seed": args.seed + ci,
            "image": None if images is None else
                     {"spp": args.image_spp, "seed": args.seed + 77, "wall_s": images[name][1],
                      "mean_rgb": images[name][0].reshape(-1, 3).mean(0).tolist()},
        }
    data = {
        "what": "Path-traced reference for the radiosity package's point, spot and directional "
                "lights (Mitsuba 3): per-surface area-weighted mean outgoing radiance, W sr^-1 "
                "per square scene unit per RGB channel. Made by "
                "benchmarks/reference/make_lights_reference.py.",
        "scene_definition": "base_scene loaded with radiosity.io.load_scene; each material in "
                            "material_overrides replaced (diffuse, emission); lights in our terms: "
                            "point(position, intensity W/sr), spot(position, aimed at target, "
                            "intensity W/sr on the axis, glTF inner/outer cone half-angles in "
                            "degrees), directional(radiosity.lights.sun_direction(azimuth_deg, "
                            "elevation_deg), irradiance W per square unit facing the light)",
        "cases": cases_out,
        "renderer": {
            "mitsuba": mi.__version__, "drjit": dr.__version__, "variant": args.variant,
            "integrator": {"type": "path", "max_depth": 64, "rr_depth": 10},
            "bsdf": "diffuse (one-sided, RGB reflectance = Material.diffuse)",
            "emitters": "point: intensity = I; directional: irradiance = E; spot: intensity = I, "
                        "cutoff_angle = beam_width = outer, projected bitmap texture "
                        f"{SPOT_TEXTURE}^2 (bilinear, raw) holding glTF's t^2 falloff",
        },
        "convention_checks": {"definition": "probe radiance on a plane of reflectance 0.5 vs "
                                            "rho/pi * (I cos / r^2 [* glTF falloff] or E cos)",
                              "worst_rel_diff": worst, "rows": checks},
        "surfaces_method": {
            "definition": "area-weighted mean outgoing radiance over all of the surface's polygons "
                          "(parts hidden under the blocks included), per RGB channel",
            "probe": f"uniform points by area over the fan triangles (numpy default_rng([seed, "
                     f"surface index])); a ray from p + {DELTA_MM} mm * n toward -n traced by the "
                     "path integrator (independent sampler); stderr = sample std / sqrt(samples); "
                     "one probe in 64 checked to hit its own surface at t ~ DELTA",
            "delta_mm": DELTA_MM, "batch": args.batch,
            "allocation": f"a pilot of {args.pilot} probes per surface (seeds base + 500 + case "
                          "index; discarded) gives the per-probe relative std s of its worst "
                          f"channel; the surface then gets 1.3 (s / {args.target_rel_stderr})^2 "
                          f"probes, rounded up to the batch, at most {args.max_samples}",
        },
        "timing": {"wall_s_total": time.perf_counter() - t_start, "wall_s_pilot": t_pilot,
                   "wall_s_probes": t_probes,
                   "processes": args.processes, "loadavg_start": list(load0),
                   "loadavg_end": list(os.getloadavg()),
                   "note": "the machine was shared with other jobs: wall times are upper bounds"},
        "machine": machine_info(),
        "base_seed": args.seed,
        "command": " ".join([os.path.basename(sys.argv[0])] + (argv if argv is not None else sys.argv[1:])),
    }
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "lights_reference.json").write_text(json.dumps(data, indent=1) + "\n")
    worst_se = max(max(r["rel_stderr"]) for c in results.values() for r in c.values())
    log(f"wrote {args.out_dir / 'lights_reference.json'}; worst rel stderr {worst_se:.2e}; "
        f"total {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
