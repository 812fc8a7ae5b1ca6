"""Make the Cycles reference for the Blender tests (expensive: run once, the result is
stored beside this script as data/cycles_reference.json).

The test scene (scene_build.py) is baked by Cycles' own bake: the Diffuse pass, direct
and indirect, without its Color pass, which is the light H / pi the add-on writes:
into each baked object's face corners (a colour attribute, as the add-on does) and
into an image per object on the same lightmap UVs the add-on makes (Smart UV
Project), with the texels each object's triangles cover. Two seeds at
the given samples give the reference's own noise (their relative difference per
surface), so a test knows how much of a difference is Cycles' noise.

    .bpy-venv/bin/python tests/blender/make_cycles_reference.py [--samples 1024]
        [--image-samples 256] [--image-size 64] [--floor-size 128]
        [--out tests/blender/data/cycles_reference.json]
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
from measure import covered_texels, image_rgb, lum  # noqa: E402


def corner_means(obj, attr_name):  # noqa: D103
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


def bake_images(objects, samples, seed, sizes, uv_name="Lightmap"):
    """Each object's light into an image of its own on the add-on's lightmap UVs."""
    from radiosity_bake.apply import ensure_lightmap_uv
    cycles(samples, seed)
    out, took = {}, 0.0
    for obj in objects:
        ensure_lightmap_uv(obj, uv_name)
        size = sizes.get(obj.name, sizes["default"])
        img = bpy.data.images.new(f"ref {obj.name}", size, size, float_buffer=True)
        nodes = []
        for slot in obj.material_slots:
            node = slot.material.node_tree.nodes.new("ShaderNodeTexImage")
            node.image = img
            slot.material.node_tree.nodes.active = node
            nodes.append((slot.material, node))
        obj.data.uv_layers.active = obj.data.uv_layers[uv_name]
        for o in bpy.context.view_layer.objects:
            o.select_set(False)
        obj.select_set(True)
        bpy.context.view_layer.objects.active = obj
        t = time.monotonic()
        bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT", "INDIRECT"}, margin=16,
                            margin_type="EXTEND", use_clear=True, target="IMAGE_TEXTURES")
        took += time.monotonic() - t
        for mat, node in nodes:
            mat.node_tree.nodes.remove(node)
        rgb = image_rgb(img)
        cov = covered_texels(obj, uv_name, size)
        out[obj.name] = {"size": size, "covered": cov,
                         "pixels": [[round(c, 4) for c in p] for p in rgb],
                         "mean": sum(lum(rgb[k]) for k in cov) / len(cov)}
    return out, took


def prepare():
    """The scene as the add-on leaves it before baking: meshes and materials of the
    baked objects their own (the linked duplicate and the shared wall material)."""
    scene_build.build()
    objs = [bpy.data.objects[n] for n in scene_build.BAKED]
    for o in objs:
        if o.data.users > 1:
            o.data = o.data.copy()
        for slot in o.material_slots:
            if slot.material.users > 1:
                slot.material = slot.material.copy()
    return objs


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--floor-size", type=int, default=128)
    ap.add_argument("--image-size", type=int, default=64)
    ap.add_argument("--image-samples", type=int, default=256)
    ap.add_argument("--out", default=os.path.join(HERE, "data", "cycles_reference.json"))
    args = ap.parse_args(argv)
    out = {"samples": args.samples, "image_samples": args.image_samples,
           "blender": bpy.app.version_string, "objects": {}, "times": {},
           "load": os.getloadavg()[0]}
    for seed in (0, 1):
        objs = prepare()
        took = bake_corners(objs, args.samples, seed)
        out["times"][f"corners_seed{seed}"] = took
        for o in objs:
            mean, vals = corner_means(o, "Cycles")
            rec = out["objects"].setdefault(o.name, {})
            rec[f"mean_seed{seed}"] = mean
            if seed == 0:
                rec["corners"] = [[round(c, 5) for c in v] for v in vals]
        print(f"seed {seed}: corners baked in {took:.1f} s", flush=True)
        images, took = bake_images(objs, args.image_samples, seed,
                                   {"default": args.image_size, "Floor": args.floor_size})
        out["times"][f"images_seed{seed}"] = took
        for name, rec in images.items():
            if seed == 0:
                out["objects"][name]["image"] = rec
            else:
                # Cycles' own noise per texel: the two seeds' difference over sqrt(2)
                p0, cov = out["objects"][name]["image"]["pixels"], rec["covered"]
                d = sorted(abs(lum(rec["pixels"][k]) - lum(p0[k])) / 2 ** 0.5 / rec["mean"]
                           for k in cov)
                out["objects"][name]["image_noise_median_rel"] = d[len(d) // 2]
                out["objects"][name]["image_noise_rms_rel"] = \
                    (sum(x * x for x in d) / len(d)) ** 0.5
            out["objects"][name][f"image_mean_seed{seed}"] = rec["mean"]
        print(f"seed {seed}: images baked in {took:.1f} s", flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f)
    print("wrote", args.out)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
