"""A lamp under a glass cover: our per-surface radiosity against Mitsuba 3's path tracer.

    /work/mivenv/bin/python benchmarks/reference/glass_cover_reference.py [--probes N]

The scene is the closed unit box of reflectance 0.5 (``tests/conftest.py``'s
``_closed_box``) with a 0.4 x 0.4 lamp (radiance 1) 0.05 under the ceiling and a
wall-to-wall two-sided glass cover at y = 0.8 under it (diffuse 0.1, T 0.8), as in
``tests/formfactors/test_glass_formfactors.py``. In Mitsuba the cover is a ``mask``
of opacity 0.2 over a two-sided diffuse of reflectance 0.5: it reflects 0.1
diffusely, passes 0.8 straight through at every angle and absorbs 0.1, our thin-pane
model exactly (docs/glass.md). Per-surface mean outgoing radiance is estimated with
probe rays (``make_lights_reference.probe_surface``). Prints one line per opaque
surface (a probe of the cover would see the lamp through it). Measured (100,000
probes a surface, about 1.1% standard error; ours at 1000 patches, hemicube): floor
+0.01%, ceiling -0.8%, walls -0.7% to -2.3% (their mean -1.5%); 40 s on 2 cores.
Mitsuba is a benchmark-only dependency; the package never imports it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path.insert(0, str(HERE))


def _closed_box(rho, light, *, extra=(), materials=None):
    """``tests/conftest.py``'s ``_closed_box`` (which needs pytest): the closed unit cube
    of faces turned inward, material ``m`` of reflectance ``rho``."""
    from radiosity.scene import Camera, Material, Scene, Surface

    faces = {"floor": [(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)],
             "ceiling": [(0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)],
             "left": [(0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)],
             "right": [(1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0)],
             "back": [(0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)],
             "front": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]}
    surfaces = [Surface.from_polygons(k, "m", [f]) for k, f in faces.items()] + list(extra)
    camera = Camera((0.5, 0.5, 0.05), (0.5, 0.5, 1), fov=90, width=8, height=8)
    return Scene(surfaces, {"m": Material("m", diffuse=rho), **(materials or {})}, camera,
                 lights=() if light is None else (light,))


def covered_lamp(t=0.8):
    from radiosity.scene import Material, Surface

    lamp = Surface.from_polygons("lamp", "lamp", [[(0.3, 0.95, 0.3), (0.7, 0.95, 0.3),
                                                   (0.7, 0.95, 0.7), (0.3, 0.95, 0.7)]])
    cover = Surface.from_polygons("cover", "glass", [[(0, 0.8, 0), (1, 0.8, 0), (1, 0.8, 1),
                                                      (0, 0.8, 1)]], two_sided=True)
    return _closed_box(0.5, None, extra=[lamp, cover], materials={
        "lamp": Material("lamp", diffuse=0.0, emission=1.0),
        "glass": Material("glass", diffuse=0.1, transmission=t)})


def mitsuba_means(sc, probes: int, seed: int = 1):
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    from make_cornell_reference import _triangles
    from make_lights_reference import probe_surface

    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 200, "rr_depth": 20}}
    tri_sets = {}
    for s in sc.surfaces:
        tris = _triangles(s)
        tri_sets[s.name] = tris
        verts = tris.reshape(-1, 3).astype(np.float32)
        faces = np.arange(len(verts), dtype=np.uint32)
        m = sc.materials[s.material]
        props = mi.Properties()
        diffuse = {"type": "diffuse", "reflectance": {"type": "rgb", "value": m.diffuse.tolist()}}
        if np.any(np.asarray(m.transmission) > 0):
            t = float(np.mean(m.transmission))
            inner = {"type": "twosided", "material": {
                "type": "diffuse", "reflectance": {"type": "rgb",
                                                   "value": (m.diffuse / (1 - t)).tolist()}}}
            props["bsdf"] = mi.load_dict({"type": "mask", "opacity": 1 - t, "material": inner})
        else:
            props["bsdf"] = mi.load_dict(diffuse)
        if m.is_emitter:
            props["emitter"] = mi.load_dict({"type": "area", "radiance": {
                "type": "rgb", "value": m.emission.tolist()}})
        mesh = mi.Mesh(s.name, len(verts), len(verts) // 3, props=props,
                       has_vertex_normals=False, has_vertex_texcoords=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = type(params["vertex_positions"])(verts.ravel())
        params["faces"] = type(params["faces"])(faces)
        params.update()
        d[s.name] = mesh
    scene = mi.load_dict(d)
    out = {}
    for k, shape in enumerate(scene.shapes()):
        name = shape.id()
        # a probe at the cover sees through it (T times the lamp): not its diffuse radiosity
        if name == "lamp" or np.any(np.asarray(sc.materials[
                next(x.material for x in sc.surfaces if x.name == name)].transmission) > 0):
            continue
        L, misses, _ = probe_surface(mi, scene, shape, tri_sets[name], probes, 4096, seed, k,
                                     1e-4)
        out[name] = (L.mean(axis=0), L.std(axis=0) / np.sqrt(len(L)), misses)
    return out


def ours(sc, patches: int):
    from radiosity.pipeline.runner import Settings, solve_scene

    r = solve_scene(sc, Settings(patches=patches, tol=1e-10))
    m = r.mesh
    res = {}
    for k, name in enumerate(m.surface_names):
        on = m.patch_surface == k
        res[name] = np.average(r.patch_radiosity[on], axis=0, weights=m.patch_area[on]) / np.pi
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--probes", type=int, default=20000)
    ap.add_argument("--patches", type=int, default=1000)
    a = ap.parse_args()
    sc = covered_lamp()
    mine = ours(sc, a.patches)
    ref = mitsuba_means(sc, a.probes)
    for name, (L, se, misses) in ref.items():
        o = mine[name]
        print(f"{name:14s} mitsuba {L[0]:.5f} +- {se[0]:.5f}  ours {o[0]:.5f}  "
              f"ours/mitsuba - 1 = {o[0] / L[0] - 1:+.2%}  (probe misses {misses})")


if __name__ == "__main__":
    main()
