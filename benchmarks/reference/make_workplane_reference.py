"""Make the path-traced reference for the work plane (radiosity.studies.photometry) with Mitsuba 3.

    PYTHONPATH=src /work/mivenv/bin/python benchmarks/reference/make_workplane_reference.py
    PYTHONPATH=src python benchmarks/reference/make_workplane_reference.py --quick --out-dir /tmp/ref

Mitsuba is a benchmark-only dependency: ``tests/test_workplane_reference.py`` reads the
stored JSON, never Mitsuba. The scene is a small office room in metres (:data:`ROOM`, in
our terms and stored in the JSON, from which the test rebuilds it): a closed 4 x 3 x 2.7 m
box, a desk below the work plane, a 1.6 m high screen that the work plane cuts and that
shadows part of it from a point light, an emissive ceiling panel, coloured walls.

The probes: at every point of our work-plane grid (:func:`radiosity.studies.photometry.work_plane_grid`
at 0.8 m, its defaults: 0.5 m border, EN 12464-1 spacing) a 1 cm square facing up, of
diffuse reflectance :data:`PROBE_RHO`, is added to the Mitsuba scene; its mean outgoing
radiance L, estimated as in ``make_lights_reference`` (:func:`probe_surface`: uniform points
on it, a ray from ``p + delta n`` back at it, traced by the path integrator, whose
next-event estimation sees the point light and the panel), gives the irradiance
``E = pi L / rho``. The squares' own shadow and reflection change the room's light by
far less than the probes' noise (their area is 1e-4 of the floor's). Emitters: the panel
is an ``area`` emitter (build_scene), the point light Mitsuba's ``point`` with
``intensity = I`` (the convention checked in ``make_lights_reference``).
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

from make_cornell_reference import _triangles, build_scene, check_orientation, machine_info  # noqa: E402
from make_lights_reference import _mesh, mitsuba_emitter, probe_surface  # noqa: E402

PROBE_RHO = 0.9
PROBE_HALF = 0.005          # m: the probes are 1 cm squares
DELTA = 1e-4                # m: probe rays start this far above the square
HEIGHT = 0.8                # m: the work plane above the floor


def _box(lo, hi, inward: bool, skip=()):
    """The faces of an axis-aligned box as named quads, CCW seen from outside (or inside)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = {   # each CCW seen from outside
        "bottom": [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
        "top": [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
        "x0": [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
        "x1": [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
        "z0": [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
        "z1": [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
    }
    return {k: (v[::-1] if inward else v) for k, v in faces.items() if k not in skip}


def room_definition() -> dict:
    """The room in our terms: materials, surfaces (polygons), lights; metres, +y up."""
    room = _box([0, 0, 0], [4.0, 2.7, 3.0], inward=True)
    desk = _box([1.2, 0, 1.0], [2.4, 0.72, 1.8], inward=False, skip=("bottom",))
    screen = _box([2.8, 0, 0.6], [3.1, 1.6, 1.6], inward=False, skip=("bottom",))
    panel = [[1.4, 2.69, 1.2], [2.6, 2.69, 1.2], [2.6, 2.69, 1.8], [1.4, 2.69, 1.8]]  # faces down
    surfaces = {"floor": {"material": "floor", "polygons": [room["bottom"]]},
                "ceiling": {"material": "ceiling", "polygons": [room["top"]]},
                "walls": {"material": "wall", "polygons": [room[k] for k in ("x0", "x1", "z0", "z1")]},
                "desk": {"material": "desk", "polygons": list(desk.values())},
                "screen": {"material": "screen", "polygons": list(screen.values())},
                "panel": {"material": "panel", "polygons": [panel]}}
    materials = {"floor": {"diffuse": [0.25, 0.2, 0.15], "emission": [0, 0, 0]},
                 "ceiling": {"diffuse": [0.75, 0.75, 0.75], "emission": [0, 0, 0]},
                 "wall": {"diffuse": [0.6, 0.55, 0.45], "emission": [0, 0, 0]},
                 "desk": {"diffuse": [0.4, 0.3, 0.2], "emission": [0, 0, 0]},
                 "screen": {"diffuse": [0.3, 0.4, 0.5], "emission": [0, 0, 0]},
                 "panel": {"diffuse": [0.7, 0.7, 0.7], "emission": [3.0, 3.0, 3.0]}}
    lights = [{"type": "point", "position": [3.6, 2.3, 1.1], "intensity": [0.25, 0.22, 0.18]}]
    return {"units": "m", "materials": materials, "surfaces": surfaces, "lights": lights}


def scene_from_definition(d: dict, extra_surfaces=(), extra_materials=None):
    """Our Scene from :func:`room_definition`'s dict (what the test does too)."""
    from radiosity.lights import PointLight
    from radiosity.scene import Material, Scene, Surface

    mats = {k: Material(k, diffuse=m["diffuse"], emission=m["emission"])
            for k, m in d["materials"].items()}
    mats.update(extra_materials or {})
    surfs = [Surface.from_polygons(k, s["material"], s["polygons"]) for k, s in d["surfaces"].items()]
    lights = tuple(PointLight(li["position"], li["intensity"]) for li in d["lights"])
    return Scene(surfs + list(extra_surfaces), mats, name="workplane-room", lights=lights,
                 units=d["units"])


def probe_squares(points):
    from radiosity.scene import Surface
    h = PROBE_HALF
    return [Surface.from_polygons(f"probe{k}", "probe",
                                  [[[x - h, y, z - h], [x - h, y, z + h], [x + h, y, z + h],
                                    [x + h, y, z - h]]])          # CCW from above: faces +y
            for k, (x, y, z) in enumerate(points)]


def mitsuba_scene(mi, dr, d: dict, points):
    """The room with its probes in Mitsuba: our camera and integrator (build_scene, given no
    surfaces), one-sided diffuse meshes (make_lights_reference._mesh), the panel an area
    emitter, the point lights Mitsuba's ``point``."""
    from radiosity.pipeline.runner import camera_for
    from radiosity.scene import Material
    sc = scene_from_definition(d, probe_squares(points),
                               {"probe": Material("probe", diffuse=[PROBE_RHO] * 3)})
    base, _ = build_scene(mi, dr, SimpleNamespace(surfaces=[], materials={}, camera=camera_for(sc)),
                          sampler="independent", spp=4, max_depth=64, rr_depth=10)
    md = {"type": "scene", "sensor": base.sensors()[0], "integrator": base.integrator()}
    tri_sets = {}
    for s in sc.surfaces:
        m = sc.materials[s.material]
        tri_sets[s.name] = tris = _triangles(s)
        md[s.name] = _mesh(mi, s.name, tris, m.diffuse, m.emission)
    for k, li in enumerate(d["lights"]):
        md[f"light{k}"] = mitsuba_emitter(mi, li)
    return mi.load_dict(md), tri_sets


_WORKER = {}


def _probe_task(args):
    """Irradiance at one grid point: (definition, points, index, n, batch, seed, variant)."""
    d, points, k, n, batch, seed, variant = args
    import drjit as dr
    import mitsuba as mi
    mi.set_variant(variant)
    if "scene" not in _WORKER:
        _WORKER["scene"] = mitsuba_scene(mi, dr, d, points)
    scene, tri_sets = _WORKER["scene"]
    name = f"probe{k}"
    shape = {sh.id(): sh for sh in scene.shapes()}[name]
    t0 = time.perf_counter()
    L, misses, _ = probe_surface(mi, scene, shape, tri_sets[name], n, batch, seed, k, DELTA)
    E = math.pi * L / PROBE_RHO
    return k, {"irradiance": E.mean(0).tolist(),
               "stderr": (E.std(0, ddof=1) / math.sqrt(n)).tolist(),
               "samples": int(n), "probe_misses_of_checked": [misses, (n + 63) // 64],
               "wall_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--samples", type=int, default=1 << 17, help="probes per grid point")
    ap.add_argument("--batch", type=int, default=1 << 13)
    ap.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seed", type=int, default=20261216)
    ap.add_argument("--out-dir", type=Path, default=HERE)
    ap.add_argument("--quick", action="store_true", help="2^10 probes per point")
    args = ap.parse_args(argv)
    if args.quick:
        args.samples, args.batch = 1 << 10, 1 << 8
        if args.out_dir == HERE:
            raise SystemExit("--quick needs --out-dir (it must not overwrite the reference)")

    import drjit as dr
    import mitsuba as mi
    from radiosity.studies.photometry import PHOTOPIC_RGB, luminous, work_plane_grid
    mi.set_variant(args.variant)
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    d = room_definition()
    grid = work_plane_grid(scene_from_definition(d), HEIGHT)
    points = grid.points
    scene, tri_sets = mitsuba_scene(mi, dr, d, points)
    min_cos = check_orientation(mi, scene, tri_sets)
    print(f"mitsuba {mi.__version__}, {args.variant}: {len(points)} probes x {args.samples} samples "
          f"on {args.processes} processes", flush=True)
    tasks = [(d, points, k, args.samples, args.batch, args.seed, args.variant)
             for k in range(len(points))]
    res = {}
    with mp.get_context("spawn").Pool(args.processes) as pool:
        for k, r in pool.imap_unordered(_probe_task, tasks):
            res[k] = r
            e, se = np.array(r["irradiance"]), np.array(r["stderr"])
            print(f"  probe {k:3d} E = {luminous(e):8.2f} lx, rel se {max(se / e):.2e}, "
                  f"{r['wall_s']:.0f} s", flush=True)
    E = np.array([res[k]["irradiance"] for k in range(len(points))])
    se = np.array([res[k]["stderr"] for k in range(len(points))])
    lux = luminous(E)
    lux_se = 683.0 * np.sqrt(se ** 2 @ PHOTOPIC_RGB ** 2)     # channels independent at worst
    data = {
        "what": "Path-traced irradiance (Mitsuba 3) at the points of the work plane of a small "
                "room, for radiosity.studies.photometry.work_plane. Made by "
                "benchmarks/reference/make_workplane_reference.py.",
        "scene": d,
        "work_plane": {"height_m": HEIGHT, "grid": "radiosity.studies.photometry.work_plane_grid defaults",
                       "points": points.tolist(), "grid_shape": list(grid.inside.shape),
                       "irradiance_W_m2": E.tolist(), "irradiance_stderr": se.tolist(),
                       "illuminance_lx": lux.tolist(), "illuminance_stderr_lx": lux_se.tolist(),
                       "average_lx": float(lux.mean()), "minimum_lx": float(lux.min()),
                       "uniformity_min_avg": float(lux.min() / lux.mean())},
        "photometry": "lux = 683 * (0.2126 R + 0.7152 G + 0.0722 B) of the irradiance in W/m^2",
        "probe": {"definition": f"a {2 * PROBE_HALF} m square facing +y at each point, diffuse "
                                f"reflectance {PROBE_RHO}; E = pi L / rho with L its mean outgoing "
                                "radiance by make_lights_reference.probe_surface",
                  "delta_m": DELTA, "samples": args.samples, "batch": args.batch,
                  "seed": args.seed, "normals_min_cos": min_cos},
        "renderer": {"mitsuba": mi.__version__, "drjit": dr.__version__, "variant": args.variant,
                     "integrator": {"type": "path", "max_depth": 64, "rr_depth": 10}},
        "timing": {"wall_s_total": time.perf_counter() - t_start, "processes": args.processes,
                   "loadavg_start": list(load0), "loadavg_end": list(os.getloadavg()),
                   "note": "the machine was shared with other jobs: wall times are upper bounds"},
        "machine": machine_info(),
        "command": " ".join([os.path.basename(sys.argv[0])] + (argv if argv is not None else sys.argv[1:])),
    }
    args.out_dir.mkdir(parents=True, exist_ok=True)
    out = args.out_dir / "workplane_reference.json"
    out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {out}: E_avg {lux.mean():.2f} lx, E_min {lux.min():.2f} lx, U_o "
          f"{lux.min() / lux.mean():.4f}; worst rel se {np.max(lux_se / lux):.2e}; "
          f"{time.perf_counter() - t_start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
