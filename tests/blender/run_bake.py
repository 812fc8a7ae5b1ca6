"""Bake the test scene with the add-on, headless, and measure it (run by Blender's
Python: the bpy wheel, or ``blender -b --python-exit-code 1 --python run_bake.py --``).

    run_bake.py -- --radiosity PATH --reference data/cycles_reference.json --out metrics.json
        [--quality DRAFT|FINAL] [--lightmap-size 256] [--work DIR]

Writes ``metrics.json``: per baked object the add-on's light (face-area-weighted mean
of the colour attribute), the solver's own mean over that part's solved triangles,
Cycles' (two seeds), and per-corner agreement; the floor lightmap against Cycles'
image of it; the seam differences along the floor's UV island borders; the times.
The test (test_addon.py) asserts on them.
"""
import argparse
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "blender"))

import bpy  # noqa: E402

import scene_build  # noqa: E402
from measure import image_rgb, lum  # noqa: E402


def area_mean(obj, values):
    mesh = obj.data
    tot, acc = 0.0, 0.0
    for poly in mesh.polygons:
        w = poly.area / poly.loop_total
        for li in poly.loop_indices:
            acc += w * lum(values[li])
            tot += w
    return acc / tot


def solver_mean(surface):
    """Area-weighted mean of the solved light (vertex values, linear over triangles)."""
    tot, acc = 0.0, 0.0
    for a, b, c in surface.tris:
        va, vb, vc = surface.verts[a], surface.verts[b], surface.verts[c]
        area = 0.5 * (vb - va).cross(vc - va).length
        acc += area * (lum(surface.values[a]) + lum(surface.values[b]) + lum(surface.values[c])) / 3
        tot += area
    return acc / tot


def bilinear(px, size, u, v):
    """Blender's image convention: row 0 at the bottom, v up; texel centres at +0.5."""
    x, y = u * size - 0.5, v * size - 0.5
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    out = 0.0
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                      (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = min(max(x0 + dx, 0), size - 1), min(max(y0 + dy, 0), size - 1)
        out += w * lum(px[yi * size + xi])
    return out


def srgb8(x):
    x = min(max(x, 0.0), 1.0)
    s = 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055
    return 255.0 * s


def seams(obj, img, uv_name):
    """Along every edge of ``obj``'s evaluated mesh where its lightmap UVs are cut (two
    faces, two places in the image), the lightmap read from each side at points along
    the edge (bilinear, as a renderer reads it): the largest difference, in 8-bit sRGB
    levels, with the object's brightest texel shown white, and the number of such
    edges. Creases (faces more than 30 degrees apart) are left out: the light on two
    faces at an angle differs at their common edge, seam or not."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    mesh = ev.to_mesh()
    uv = mesh.uv_layers[uv_name].data
    size = img.size[0]
    px = image_rgb(img)
    exposure = 1.0 / max(lum(p) for p in px)
    edge_loops = {}
    for poly in mesh.polygons:
        ids = list(poly.loop_indices)
        for k, li in enumerate(ids):
            lj = ids[(k + 1) % len(ids)]
            a, b = mesh.loops[li].vertex_index, mesh.loops[lj].vertex_index
            edge_loops.setdefault(frozenset((a, b)), []).append(
                ({a: tuple(uv[li].uv), b: tuple(uv[lj].uv)}, poly.normal.copy()))
    worst, n = 0.0, 0
    for key, sides in edge_loops.items():
        if len(sides) != 2 or len(key) != 2:
            continue
        a, b = tuple(key)
        (s0, n0), (s1, n1) = sides
        if n0.dot(n1) < math.cos(math.radians(30)):
            continue         # a crease: the light differs across it, seam or not
        if all(math.dist(s0[v], s1[v]) < 1e-6 for v in (a, b)):
            continue                                 # not a seam
        n += 1
        for t in (0.25, 0.5, 0.75):
            p = [tuple(s[a][i] * (1 - t) + s[b][i] * t for i in range(2)) for s in (s0, s1)]
            v0 = srgb8(bilinear(px, size, *p[0]) * exposure)
            v1 = srgb8(bilinear(px, size, *p[1]) * exposure)
            worst = max(worst, abs(v0 - v1))
    ev.to_mesh_clear()
    return worst, n


def wired(mat):
    """The material shows base colour (or its texture) x the baked light: the Mix
    node's colour inputs fed by the texture (or holding the base colour) and by the
    Radiosity Light group, its colour result into the Emission, which the Mix Shader
    passes at factor 1."""
    nt = mat.node_tree
    mix, mult = nt.nodes.get("Radiosity Baked"), nt.nodes.get("Radiosity Multiply")
    emit = nt.nodes.get("Radiosity Emission")
    if mix is None or mult is None or emit is None:
        return False
    a = next(s for s in mult.inputs if s.name == "A" and s.enabled)
    b = next(s for s in mult.inputs if s.name == "B" and s.enabled)
    res = next(s for s in mult.outputs if s.name == "Result" and s.enabled)
    from_b = b.links[0].from_node if b.is_linked else None
    return (a.type == "RGBA" and b.type == "RGBA"
            and from_b is not None and from_b.type == "GROUP"
            and any(link.to_node == emit for link in res.links)
            and mix.inputs["Fac"].default_value == 1.0)


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("--radiosity", required=True)
    ap.add_argument("--reference", default=os.path.join(HERE, "data", "cycles_reference.json"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--quality", default="DRAFT")
    ap.add_argument("--lightmap-size", type=int, default=256)
    ap.add_argument("--work", default=None)
    ap.add_argument("--reuse", action="store_true", help="re-apply the last solution "
                    "in --work if the scene and options are unchanged")
    args = ap.parse_args(argv)

    import radiosity_bake
    from radiosity_bake import apply, bake, glb

    scene_build.build()
    radiosity_bake.register()
    props = bpy.context.scene.radiosity
    props.quality = args.quality
    props.lightmaps = True
    props.lightmap_size = args.lightmap_size
    props.reuse_solution = args.reuse
    if args.work:
        props.work_folder = args.work
    load = os.getloadavg()[0]
    # as the modal operator's timer does: step, and see that no step blocks while the
    # solver runs
    import time
    b = bake.Bake(bpy.context, os.path.abspath(args.radiosity))
    longest, fractions = 0.0, []
    while True:
        state = b.state
        t = time.monotonic()
        done = b.step()
        if state in ("solve", "groups"):
            longest = max(longest, time.monotonic() - t)
            fractions.append(b.fraction)
            time.sleep(0.05)
        if done:
            break
    if b.state != "done":
        print("bake failed:", b.error, "\n".join(b.job.progress.lines[-10:]) if b.job else "")
        sys.exit(1)
    ref = json.load(open(args.reference)) if os.path.isfile(args.reference) else None
    nodes, _ = glb.read_glb(b.out_path)
    groups = apply.group_by_object(nodes, b.record)
    out = {"timings": b.timings, "load": load, "objects": {}, "quality": args.quality,
           "longest_step_while_solving": longest, "polls": len(fractions),
           "fraction_rises": fractions == sorted(fractions) and len(set(fractions)) > 1}
    for name in scene_build.BAKED:
        obj = bpy.data.objects[name]
        attr = obj.data.color_attributes.get(apply.ATTRIBUTE)
        vals = [tuple(d.color)[:3] for d in attr.data]
        rec = {"mean": area_mean(obj, vals), "n_corners": len(vals),
               "solver_mean": solver_mean(apply.SolvedSurface(groups[name][0])),
               "single_user": obj.data.users == 1,
               "has_lightmap": name in b.images,
               "material_wired": all(wired(s.material) for s in obj.material_slots)}
        if ref and name in ref["objects"]:
            r = ref["objects"][name]
            rec["cycles_mean"] = [lum(r["mean_seed0"]), lum(r["mean_seed1"])]
            corners = r["corners"]
            if len(corners) == len(vals):
                # per-corner: the add-on against Cycles, relative to the surface's mean
                m = sum(lum(c) for c in corners) / len(corners)
                diffs = sorted(abs(lum(a) - lum(c)) / m for a, c in zip(vals, corners))
                rec["corner_median_rel"] = diffs[len(diffs) // 2]
                rec["corner_p90_rel"] = diffs[int(0.9 * len(diffs))]
        out["objects"][name] = rec
    # the pillar, shown only through one collection instance, baked through it
    pillar = bpy.data.objects["Pillar"]
    attr = pillar.data.color_attributes.get(apply.ATTRIBUTE)
    if attr is not None and "Pillar" in groups:
        vals = [tuple(d.color)[:3] for d in attr.data]
        out["instance"] = {"mean": area_mean(pillar, vals), "solver_mean": solver_mean(
            apply.SolvedSurface(groups["Pillar"][0]))}
    out["lightmaps"] = {n: {"texels": img.size[0] * img.size[1]} for n, img in b.images.items()}
    out["seams"] = {}
    for name in scene_build.BAKED:
        worst, n = seams(bpy.data.objects[name], b.images[name], props.lightmap_uv)
        out["seams"][name] = {"worst_levels": worst, "edges": n}
    floor = bpy.data.objects["Floor"]
    # shadow edges: the sun patch's border on the floor, light jumping between corners
    fvals = [tuple(d.color)[:3] for d in floor.data.color_attributes[apply.ATTRIBUTE].data]
    fl = sorted(lum(v) for v in fvals)
    out["floor_contrast"] = fl[-1] / max(fl[len(fl) // 2], 1e-9)

    def sharpest(values):
        """The largest jump of the light between the two ends of a floor edge (the
        corners of a vertex averaged), over the floor's mean."""
        mesh = floor.data
        per_vertex = {}
        for li, loop in enumerate(mesh.loops):
            per_vertex.setdefault(loop.vertex_index, []).append(lum(values[li]))
        v = {k: sum(x) / len(x) for k, x in per_vertex.items()}
        mean = sum(v.values()) / len(v)
        return max(abs(v[e.vertices[0]] - v[e.vertices[1]]) for e in mesh.edges) / mean

    out["floor_sharpest"] = sharpest(fvals)
    if ref and len(ref["objects"]["Floor"]["corners"]) == len(fvals):
        out["floor_sharpest_cycles"] = sharpest(ref["objects"]["Floor"]["corners"])
    if ref:
        # each lightmap against Cycles' image of the same object on the same UVs, at the
        # reference's covered texel centres
        for name in scene_build.BAKED:
            r = ref["objects"].get(name, {}).get("image")
            if r is None or name not in b.images:
                continue
            ours = image_rgb(b.images[name])
            size_ours = b.images[name].size[0]
            size = r["size"]
            got = [bilinear(ours, size_ours, (k % size + 0.5) / size, (k // size + 0.5) / size)
                   for k in r["covered"]]
            want = [lum(r["pixels"][k]) for k in r["covered"]]
            m_got, m_want = sum(got) / len(got), sum(want) / len(want)
            diffs = sorted(abs(g - w) / m_want for g, w in zip(got, want))
            rec = out["objects"][name]
            rec["lightmap_mean"] = m_got
            rec["cycles_image_mean"] = [m_want, ref["objects"][name]["image_mean_seed1"]]
            rec["lightmap_rel"] = m_got / m_want - 1
            rec["lightmap_texel_median_rel"] = diffs[len(diffs) // 2]
            rec["lightmap_texel_p90_rel"] = diffs[int(0.9 * len(diffs))]
        out["cycles_times"] = ref["times"]
        out["cycles_load"] = ref.get("load")
        out["cycles_samples"] = [ref["samples"], ref.get("image_samples")]
    # re-bake only what changed: a new lightmap size for one object changes nothing the
    # solver sees, so the second bake re-applies the first one's solution
    props.reuse_solution = True
    bpy.data.objects["Box"].radiosity.lightmap_size = 64
    b2 = bake.bake_now(bpy.context, args.radiosity)
    out["rebake"] = {"state": b2.state, "reused": b2.reused, "seconds": b2.timings.get("total"),
                     "box_size": list(b2.images["Box"].size) if b2.state == "done" else None,
                     "floor_size": list(b2.images["Floor"].size) if b2.state == "done" else None}
    # the engine workflow: Blender's glTF exporter carries the light as COLOR_0 and the
    # lightmap UVs as a texture coordinate set
    gl = os.path.join(b.folder, "engine.glb")
    bpy.ops.export_scene.gltf(filepath=gl, export_format="GLB", export_vertex_color="ACTIVE",
                              use_selection=False, export_apply=True)
    g_nodes, _ = glb.read_glb(gl)
    out["gltf_export"] = {n: sorted(k for k in d if k.startswith(("COLOR", "TEXCOORD")))
                          for n, d in g_nodes.items()}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out, indent=1))
    sys.stdout.flush()
    os._exit(0)          # the bpy module can crash in its own teardown after a bake


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
