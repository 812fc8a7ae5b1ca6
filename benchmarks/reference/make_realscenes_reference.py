"""Make the path-traced reference for public scene files (tests/data/mcguire) with Mitsuba 3.

    PYTHONPATH=src python benchmarks/reference/make_realscenes_reference.py   # ~10 min, 2 cores
    PYTHONPATH=src python benchmarks/reference/make_realscenes_reference.py --quick --out-dir /tmp/ref

Mitsuba is a benchmark-only dependency: ``tests/test_realscenes.py`` reads the stored
JSON, never Mitsuba. Each scene file is loaded with ``radiosity.load`` exactly as a user
would (no edits), and the Mitsuba scene is built from that Scene by
``make_cornell_reference.build_scene``: every polygon fanned into triangles in our
winding (so Mitsuba's face normals are our fronts, checked by ``check_orientation``),
one-sided ``diffuse`` BSDFs with our RGB reflectances, an ``area`` emitter on each
emissive material; the camera is the one the pipeline chooses
(:func:`radiosity.pipeline.runner.camera_for`), so the pictures match.

Per-surface mean outgoing radiance is estimated as in ``make_lights_reference`` (uniform
points by area, a probe ray from ``p + delta n`` toward ``-n`` traced by the path
integrator, a pilot that sizes each surface's sample count), in ``scalar_rgb``, one probe
at a time, spread over processes. ``delta`` is 2e-5 of the scene's bounding-box diagonal
(the Cornell script's 0.01 mm is 1.8e-5 of its 556 mm box): for CornellBox-Original
(diagonal 3.5) that is 7e-5, ~300 float32 ulps at its largest coordinate and 140x less
than its smallest gap (the light hangs 0.01 under the ceiling).

It writes ``realscenes_reference.json`` beside itself (or into ``--out-dir``) and, unless
``--no-images``, ``docs/images/realscenes_reference.png``: Mitsuba's render (left) beside
ours at the defaults (right), same camera, same exposure.
"""

from __future__ import annotations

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
    _geometry_fingerprint, _triangles, build_scene, check_orientation, machine_info, write_png)
from make_lights_reference import probe_arguments, probe_surface  # noqa: E402

# scene files, relative to the repository root; the test loads the same paths
SCENES = {
    "CornellBox-Original": "tests/data/mcguire/CornellBox-Original.obj",
}
DELTA_REL = 2e-5


def our_scene(path: str):
    import radiosity
    from radiosity.pipeline.runner import camera_for
    sc = radiosity.load(REPO / path)
    return sc, camera_for(sc)


def delta_for(sc) -> float:
    lo, hi = sc.bounds
    return DELTA_REL * float(np.linalg.norm(np.subtract(hi, lo)))


def mitsuba_scene(mi, dr, path: str, *, spp: int = 16, max_depth: int = 64, rr_depth: int = 10):
    sc, cam = our_scene(path)
    # the Cornell script's camera and integrator (given no surfaces: its mesh upload is
    # for the vectorised variants); the meshes are made here, in any variant
    base, _ = build_scene(mi, dr, SimpleNamespace(surfaces=[], materials={}, camera=cam),
                          sampler="independent", spp=spp, max_depth=max_depth, rr_depth=rr_depth)
    d = {"type": "scene", "sensor": base.sensors()[0], "integrator": base.integrator()}
    tri_sets = {}
    for s in sc.surfaces:
        key = mitsuba_id(s.name)
        tri_sets[key] = tris = _triangles(s)
        d[key] = _mesh(mi, key, tris, sc.materials[s.material])
    return mi.load_dict(d), tri_sets, sc, cam


def mitsuba_id(name: str) -> str:
    """Mitsuba's object keys may not hold '.' (its path delimiter)."""
    return name.replace(".", "_")


def _mesh(mi, name: str, tris: np.ndarray, material):
    """A one-sided diffuse Mitsuba mesh of (T, 3, 3) triangles, an area emitter if emissive."""
    verts = tris.reshape(-1, 3).astype(np.float32)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {
        "type": "rgb", "value": list(map(float, material.diffuse))}})
    if material.is_emitter:
        props["emitter"] = mi.load_dict({"type": "area", "radiance": {
            "type": "rgb", "value": list(map(float, material.emission))}})
    mesh = mi.Mesh(name, len(verts), len(verts) // 3, props=props,
                   has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = type(params["vertex_positions"])(verts.ravel())
    params["faces"] = type(params["faces"])(np.arange(len(verts), dtype=np.uint32))
    params.update()
    return mesh


_WORKER = {}


def _probe_task(args):
    """Mean outgoing radiance of one surface: (scene, surface index, n, batch, seed, variant)."""
    name, si_idx, n, batch, seed, variant = args
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(variant)
    if name not in _WORKER:
        _WORKER.clear()
        _WORKER[name] = mitsuba_scene(mi, dr, SCENES[name])
    scene, tri_sets, sc, _ = _WORKER[name]
    delta = delta_for(sc)
    s = sc.surfaces[si_idx]
    shape = {sh.id(): sh for sh in scene.shapes()}[mitsuba_id(s.name)]
    tris = tri_sets[mitsuba_id(s.name)]
    t0, c0 = time.perf_counter(), time.process_time()
    L, misses, area = probe_surface(mi, scene, shape, tris, n, batch, seed, si_idx, delta)
    mean = L.mean(0)
    se = L.std(0, ddof=1) / math.sqrt(n)
    mat = sc.materials[s.material]
    return name, s.name, {
        "radiance": mean.tolist(), "stderr": se.tolist(),
        "rel_stderr": (se / np.maximum(mean, 1e-30)).tolist(),
        "samples": int(n), "material": s.material, "reflectance": mat.diffuse.tolist(),
        "emission": mat.emission.tolist(), "area": float(area.sum()),
        "probe_misses_of_checked": [misses, (n + 63) // 64],
        "seed": [int(seed), si_idx], "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0}


def picture(path: Path, mits: dict, ours: dict | None):
    """Mitsuba (left) beside ours (right), one row per scene, both at our auto exposure."""
    rows = []
    for name in SCENES:
        tiles = [mits[name]] + ([ours[name][0]] if ours else [])
        scale = 2.0 ** (ours[name][1] if ours else 0.0)
        rows.append(np.concatenate([np.pad(t * scale, ((2, 2), (2, 2), (0, 0)), constant_values=1)
                                    for t in tiles], axis=1))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, np.concatenate(rows, axis=0))


def ours_images():
    from radiosity.pipeline.runner import Settings, display_exposure, run
    out = {}
    for name, path in SCENES.items():
        r = run(our_scene(path)[0], Settings())
        out[name] = (r.image, display_exposure(r.scene, r.image)[0])
    return out


def main(argv=None):
    args = probe_arguments(argv, __doc__, target=0.003, pilot=1 << 12, max_samples=1 << 19,
                           batch=1 << 12, seed=20240901, image_spp=64,
                           png="realscenes_reference.png", quick=(1 << 9, 1 << 11, 1 << 9))

    import drjit as dr
    import mitsuba as mi
    mi.set_variant(args.variant)
    t_start = time.perf_counter()
    load0 = os.getloadavg()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f}s] {msg}", flush=True)

    meta, surf_index = {}, {}
    for name, path in SCENES.items():
        scene, tri_sets, sc, cam = mitsuba_scene(mi, dr, path)
        meta[name] = {"min_cos": check_orientation(mi, scene, tri_sets),
                      "geometry_sha256": _geometry_fingerprint(
                          SimpleNamespace(surfaces=sc.surfaces, materials=sc.materials, camera=cam)),
                      "triangles": int(sum(len(t) for t in tri_sets.values())),
                      "delta": delta_for(sc),
                      "camera": {"position": list(cam.position), "look_at": list(cam.look_at),
                                 "up": list(cam.up), "fov_deg_vertical": cam.fov,
                                 "width": cam.width, "height": cam.height}}
        surf_index[name] = [s.name for s in sc.surfaces]
    log(f"mitsuba {mi.__version__}, drjit {dr.__version__}, {args.variant}; "
        f"{sum(map(len, surf_index.values()))} surfaces on {args.processes} processes")
    pool = mp.get_context("spawn").Pool(args.processes)

    # pilot: each surface's per-probe spread sizes its final run (pilot probes discarded,
    # so the estimate does not depend on the stopping rule)
    t0 = time.perf_counter()
    pilot = [(name, si, args.pilot, args.pilot, args.seed + 500 + ci, args.variant)
             for ci, name in enumerate(SCENES) for si in range(len(surf_index[name]))]
    plan = {}
    for name, sname, r in pool.imap_unordered(_probe_task, pilot):
        rel_std = max(r["rel_stderr"]) * math.sqrt(r["samples"])
        n = math.ceil(1.3 * (rel_std / args.target_rel_stderr) ** 2 / args.batch) * args.batch
        plan[name, sname] = int(min(max(n, args.batch), args.max_samples))
        log(f"  pilot {name} {sname:18s} rel std per probe {rel_std:.2f}: {plan[name, sname]} probes")
    t_pilot = time.perf_counter() - t0
    tasks = [(name, si, plan[name, sname], args.batch, args.seed + ci, args.variant)
             for ci, name in enumerate(SCENES) for si, sname in enumerate(surf_index[name])]
    tasks.sort(key=lambda t: -t[2])
    log(f"probes: {sum(t[2] for t in tasks)} in all")
    t0 = time.perf_counter()
    results = {name: {} for name in SCENES}
    with pool:
        for name, sname, r in pool.imap_unordered(_probe_task, tasks):
            results[name][sname] = r
            L, rs = r["radiance"], r["rel_stderr"]
            log(f"  {name} {sname:18s} L = [{L[0]:.5f} {L[1]:.5f} {L[2]:.5f}] rel se = "
                f"[{rs[0]:.1e} {rs[1]:.1e} {rs[2]:.1e}] {r['wall_s']:.0f} s")
    t_probes = time.perf_counter() - t0

    images, t_images = None, None
    if not args.no_images:
        log(f"images: {args.image_spp} spp")
        t0 = time.perf_counter()
        images = {name: np.array(mi.render(mitsuba_scene(mi, dr, path, spp=args.image_spp)[0],
                                           spp=args.image_spp, seed=args.seed + 77), dtype=np.float64)
                  for name, path in SCENES.items()}
        t_images = time.perf_counter() - t0
        picture(args.png, images, ours_images())

    scenes_out = {}
    for ci, (name, path) in enumerate(SCENES.items()):
        scenes_out[name] = {
            "file": path, **meta[name], "seed": args.seed + ci,
            "surfaces": {k: results[name][k] for k in surf_index[name]},
            "image": None if images is None else
                     {"spp": args.image_spp, "seed": args.seed + 77,
                      "mean_rgb": images[name].reshape(-1, 3).mean(0).tolist()}}
    data = {
        "what": "Path-traced reference (Mitsuba 3) for public scene files loaded with "
                "radiosity.load: per-surface area-weighted mean outgoing radiance, W sr^-1 per "
                "square scene unit per RGB channel. Made by "
                "benchmarks/reference/make_realscenes_reference.py.",
        "scenes": scenes_out,
        "renderer": {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": args.variant,
                     "integrator": {"type": "path", "max_depth": 64, "rr_depth": 10},
                     "bsdf": "diffuse (one-sided, RGB reflectance = Material.diffuse)",
                     "emitters": "area, radiance = Material.emission, on each emissive material"},
        "surfaces_method": {
            "definition": "area-weighted mean outgoing radiance over all of the surface's polygons "
                          "(parts hidden under the blocks included), per RGB channel",
            "probe": "uniform points by area over the fan triangles (numpy default_rng([seed, "
                     "surface index])); a ray from p + delta * n toward -n traced by the path "
                     "integrator (independent sampler); stderr = sample std / sqrt(samples); one "
                     "probe in 64 checked to hit its own surface at t ~ delta",
            "delta": f"{DELTA_REL} x the scene's bounding-box diagonal",
            "allocation": f"a pilot of {args.pilot} probes per surface (seeds base + 500 + scene "
                          "index; discarded) gives the per-probe relative std s of its worst "
                          f"channel; the surface then gets 1.3 (s / {args.target_rel_stderr})^2 "
                          f"probes, rounded up to {args.batch}, at most {args.max_samples}"},
        "timing": {"wall_s_total": time.perf_counter() - t_start, "wall_s_pilot": t_pilot,
                   "wall_s_probes": t_probes, "wall_s_images": t_images,
                   "processes": args.processes, "loadavg_start": list(load0),
                   "loadavg_end": list(os.getloadavg()),
                   "note": "the machine was shared with other jobs: wall times are upper bounds"},
        "machine": machine_info(),
        "base_seed": args.seed,
        "command": " ".join([os.path.basename(sys.argv[0])]
                            + (argv if argv is not None else sys.argv[1:])),
    }
    args.out_dir.mkdir(parents=True, exist_ok=True)
    (args.out_dir / "realscenes_reference.json").write_text(json.dumps(data, indent=1) + "\n")
    worst = max(max(r["rel_stderr"]) for c in results.values() for r in c.values()
                if max(r["radiance"]) > 0)
    log(f"wrote {args.out_dir / 'realscenes_reference.json'}; worst rel stderr {worst:.2e}; "
        f"total {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
