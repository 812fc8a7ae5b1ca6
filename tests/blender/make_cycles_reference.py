"""Make the Cycles reference for the Blender tests (expensive: run once, the result is
stored beside this script as data/cycles_reference.json).

The test scene (scene_build.py) is baked by Cycles' own bake: the Diffuse pass, direct
and indirect, without its Color pass, which is the light H / pi the add-on writes.
Into each baked object's face corners (a colour attribute, as the add-on does), and
for the floor into an image on the same lightmap UVs the add-on makes. Two seeds at
the given samples give the reference's own noise (their relative difference per
surface), so a test knows how much of a difference is Cycles' noise.

    .bpy-venv/bin/python tests/blender/make_cycles_reference.py [--samples 1024]
        [--floor-size 128] [--out tests/blender/data/cycles_reference.json]
"""
import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "blender"))

import bpy  # noqa: E402

import scene_build  # noqa: E402


def corner_means(obj, attr_name):
    """The face-area-weighted mean of a corner attribute, and the values."""
    mesh = obj.data
    attr = mesh.color_attributes[attr_name]
    vals = [tuple(d.color)[:3] for d in attr.data]
    tot, acc = 0.0, [0.0, 0.0, 0.0]
    for poly in mesh.polygons:
        w = poly.area / poly.loop_total
        for li in poly.loop_indices:
            for c in range(3):
                acc[c] += w * vals[li][c]
            tot += w
    return [a / tot for a in acc], vals


def cycles(samples, seed=0):
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.seed = seed
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 64
    scene.cycles.diffuse_bounces = 64


def bake_corners(objects, samples, seed):
    cycles(samples, seed)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objects:
        if "Cycles" not in o.data.color_attributes:
            o.data.color_attributes.new("Cycles", "FLOAT_COLOR", "CORNER")
        o.data.color_attributes.active_color = o.data.color_attributes["Cycles"]
        o.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    t = time.monotonic()
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT", "INDIRECT"},
                        target="VERTEX_COLORS", use_clear=True)
    return time.monotonic() - t


def bake_floor_image(floor, size, samples, uv_name="Lightmap"):
    from radiosity_bake.apply import ensure_lightmap_uv
    cycles(samples)
    ensure_lightmap_uv(floor, uv_name)
    floor.data.uv_layers.active = floor.data.uv_layers[uv_name]
    img = bpy.data.images.new("ref", size, size, float_buffer=True)
    mat = floor.material_slots[0].material
    node = mat.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = img
    mat.node_tree.nodes.active = node
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    floor.select_set(True)
    bpy.context.view_layer.objects.active = floor
    t = time.monotonic()
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT", "INDIRECT"}, margin=16,
                        margin_type="EXTEND", use_clear=True, target="IMAGE_TEXTURES")
    took = time.monotonic() - t
    px = list(img.pixels)
    return [px[i:i + 3] for i in range(0, len(px), 4)], took


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--floor-size", type=int, default=128)
    ap.add_argument("--floor-samples", type=int, default=256)
    ap.add_argument("--out", default=os.path.join(HERE, "data", "cycles_reference.json"))
    args = ap.parse_args(argv)
    out = {"samples": args.samples, "blender": bpy.app.version_string, "objects": {},
           "times": {}, "load": os.getloadavg()[0]}
    for seed in (0, 1):
        scene_build.build()
        objs = [bpy.data.objects[n] for n in scene_build.BAKED]
        took = bake_corners(objs, args.samples, seed)
        out["times"][f"corners_seed{seed}"] = took
        for o in objs:
            mean, vals = corner_means(o, "Cycles")
            rec = out["objects"].setdefault(o.name, {})
            rec[f"mean_seed{seed}"] = mean
            if seed == 0:
                rec["corners"] = [[round(c, 5) for c in v] for v in vals]
        print(f"seed {seed}: corners baked in {took:.1f} s", flush=True)
    if args.floor_size:
        scene_build.build()
        px, took = bake_floor_image(bpy.data.objects["Floor"], args.floor_size,
                                    args.floor_samples)
        out["floor_image"] = {"size": args.floor_size, "samples": args.floor_samples,
                              "pixels": [[round(c, 5) for c in p] for p in px]}
        out["times"]["floor_image"] = took
        print(f"floor image baked in {took:.1f} s", flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f)
    print("wrote", args.out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
