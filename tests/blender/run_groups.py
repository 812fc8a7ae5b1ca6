"""Bake the test scene with light groups (Blender's Python) and measure: each group's
attribute, their sum against the whole light, and a slider relighting the material's
node group without a solve.

    run_groups.py -- --radiosity PATH --out metrics.json [--work DIR]
"""
import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "blender"))

import bpy  # noqa: E402

import scene_build  # noqa: E402
from measure import lum  # noqa: E402


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--radiosity", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--work", default=None)
    args = ap.parse_args(argv)
    import radiosity_bake
    from radiosity_bake import apply, bake

    scene_build.build()
    radiosity_bake.register()
    props = bpy.context.scene.radiosity
    props.light_groups = True
    props.reuse_solution = False
    if args.work:
        props.work_folder = args.work
    b = bake.bake_now(bpy.context, args.radiosity)
    out = {"state": b.state, "error": b.error, "groups": list(b.group_names)
           if b.state == "done" else [], "timings": b.timings, "objects": {}}
    if b.state == "done":
        for name in scene_build.BAKED:
            mesh = bpy.data.objects[name].data
            whole = [lum(d.color) for d in mesh.color_attributes[apply.ATTRIBUTE].data]
            parts = [[lum(d.color) for d in
                      mesh.color_attributes[apply.group_attribute(g)].data]
                     for g in b.group_names]
            total = [sum(p[i] for p in parts) for i in range(len(whole))]
            err = max(abs(t - w) for t, w in zip(total, whole)) / (sum(whole) / len(whole))
            out["objects"][name] = {"sum_vs_whole": err,
                                    "group_means": [sum(p) / len(p) for p in parts]}
        props.groups[0].strength = 0.25
        tree = bpy.data.node_groups[apply.NODE_GROUP]
        out["slider_sets_node"] = tree.nodes[f"strength {b.group_names[0]}"].outputs[0]\
            .default_value
        out["slider_strengths"] = [g.strength for g in props.groups]
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out, indent=1))
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
