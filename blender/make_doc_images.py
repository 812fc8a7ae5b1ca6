"""The before/after pictures of docs/blender.md (Blender's Python, headless):
the test scene rendered by Cycles as it is, at a few samples (noisy), and after the
add-on's bake, its materials showing the baked light (noise-free at the same samples).

    .bpy-venv/bin/python blender/make_doc_images.py -- --radiosity .venv/bin/radiosity
        [--samples 16] [--out docs/images]
"""
import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "tests", "blender"))

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

import scene_build  # noqa: E402


def render(path, samples):
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = 480, 320
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.exposure = -1.0
    scene.render.filepath = path
    t = time.monotonic()
    bpy.ops.render.render(write_still=True)
    return time.monotonic() - t


def side_by_side(left, right, out, gap=8):
    """One PNG of two, left and right, a white gap between (the two are removed)."""
    import numpy as np
    a, b = bpy.data.images.load(left), bpy.data.images.load(right)
    w, h = a.size
    pa = np.array(a.pixels[:]).reshape(h, w, 4)
    pb = np.array(b.pixels[:]).reshape(h, w, 4)
    both = np.ones((h, 2 * w + gap, 4))
    both[:, :w], both[:, w + gap:] = pa, pb
    img = bpy.data.images.new("both", 2 * w + gap, h)
    img.pixels = both.ravel()
    img.filepath_raw, img.file_format = out, "PNG"
    img.save()
    for p in (left, right):
        os.remove(p)


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--radiosity", required=True)
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs", "images"))
    args = ap.parse_args(argv)
    import radiosity_bake
    from radiosity_bake import bake
    scene_build.build()
    radiosity_bake.register()
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = 16
    cam.location = (1.7, 1.7, 1.6)
    cam.rotation_euler = (Vector((-0.6, -1.0, 0.6)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam)
    scene.camera = cam
    before = render(os.path.join(args.out, "blender_before.png"), args.samples)
    scene.radiosity.quality = "FINAL"
    scene.radiosity.lightmaps = True
    scene.radiosity.lightmap_size = 512
    b = bake.bake_now(bpy.context, args.radiosity)
    assert b.state == "done", b.error
    after = render(os.path.join(args.out, "blender_after.png"), args.samples)
    side_by_side(os.path.join(args.out, "blender_before.png"),
                 os.path.join(args.out, "blender_after.png"),
                 os.path.join(args.out, "blender_before_after.png"))
    print(f"before {before:.1f} s, bake {b.timings['total']:.1f} s, after {after:.1f} s "
          f"({args.samples} samples, load {os.getloadavg()[0]:.1f})")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
