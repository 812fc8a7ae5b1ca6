"""Blender's scene, as the solver reads it: the evaluated depsgraph (modifiers applied,
instances expanded) written to a glTF binary in metres with +y up.

Units (checked against Cycles by baking a plane under each lamp, tests/blender):
- material emission: Cycles' ``Emission Color x Emission Strength`` is radiance
  (W sr^-1 m^-2), as the solver reads glTF emission;
- point and spot lamps of power P watts: radiant intensity ``P / (4 pi)`` W/sr (the
  cone does not concentrate a Blender spot), glTF's candela read as W/sr;
- sun of strength S: irradiance S W/m^2;
- area lamp of power P and area A: a one-sided emissive polygon of radiance
  ``P / (pi A)``;
- the world's uniform background colour x strength: a uniform sky of that radiance
  (the solver's sky lights through openings from above the horizon only).
"""
from __future__ import annotations

import json
import math
import os
import re

import bpy
from mathutils import Matrix, Vector

from .glb import part_name, write_glb

# Blender's Z-up world to glTF's Y-up: (x, y, z) -> (x, z, -y)
TO_YUP = Matrix(((1, 0, 0, 0), (0, 0, 1, 0), (0, -1, 0, 0), (0, 0, 0, 1)))
MAX_REFLECTANCE = 0.95           # the solver's cap on an untextured reflectance of 1
DEFAULT_GREY = (0.8, 0.8, 0.8)   # Blender's default material colour


def _input(node, *names):
    for n in names:
        if n in node.inputs:
            return node.inputs[n]
    return None


def _value(sock, default):
    if sock is None:
        return default
    v = sock.default_value
    try:
        return tuple(v)[:3]
    except TypeError:
        return float(v)


def _linked_image(sock):
    """The Image Texture node feeding ``sock`` directly (or through a Reroute), if any."""
    if sock is None or not sock.is_linked:
        return None
    node = sock.links[0].from_node
    while node.type == "REROUTE" and node.inputs[0].is_linked:
        node = node.inputs[0].links[0].from_node
    return node if node.type == "TEX_IMAGE" and node.image is not None else None


def _surface_shader(mat):
    if not mat.use_nodes or mat.node_tree is None:
        return None
    outs = [n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL"]
    active = [n for n in outs if n.is_active_output] or outs
    for out in active:
        s = out.inputs["Surface"]
        if s.is_linked:
            node = s.links[0].from_node
            if node.name == "Radiosity Baked":
                # a baked material: the user's own surface is the Mix Shader's first
                # shader (what the bake inserted is not the material)
                first = node.inputs[1]
                return first.links[0].from_node if first.is_linked else None
            return node
    return None


def read_material(mat):
    """The solver's view of a Blender material: a dict for :func:`write_glb` (less the
    image index) and the Image Texture node of its base colour, if any.

    Principled BSDF: Base Color (or an image linked to it), Emission Color x
    Emission Strength, Transmission Weight and IOR; Diffuse BSDF: Color; Emission:
    Color x Strength; Glass BSDF: a clear pane of its colour. Anything else: the
    material's viewport colour. Two-sided unless Backface Culling is on.
    """
    if mat is None:
        return {"name": "default", "base": DEFAULT_GREY, "double_sided": True,
                "emission": (0, 0, 0)}, None
    out = {"name": mat.name, "base": tuple(mat.diffuse_color)[:3], "emission": (0.0, 0.0, 0.0),
           "double_sided": not mat.use_backface_culling, "transmission": 0.0, "ior": 1.5}
    node = _surface_shader(mat)
    tex = None
    if node is None:
        return out, None
    if node.type == "BSDF_PRINCIPLED":
        base = _input(node, "Base Color")
        tex = _linked_image(base)
        out["base"] = (1.0, 1.0, 1.0) if tex else _value(base, out["base"])
        colour = _value(_input(node, "Emission Color", "Emission"), (0, 0, 0))
        strength = _value(_input(node, "Emission Strength"), 1.0)
        out["emission"] = tuple(c * strength for c in colour)
        out["transmission"] = float(_value(_input(node, "Transmission Weight", "Transmission"), 0.0))
        out["ior"] = float(_value(_input(node, "IOR"), 1.5))
    elif node.type == "BSDF_DIFFUSE":
        base = _input(node, "Color")
        tex = _linked_image(base)
        out["base"] = (1.0, 1.0, 1.0) if tex else _value(base, out["base"])
    elif node.type == "EMISSION":
        colour = _value(_input(node, "Color"), (1, 1, 1))
        strength = _value(_input(node, "Strength"), 1.0)
        out["base"], out["emission"] = (0.0, 0.0, 0.0), tuple(c * strength for c in colour)
    elif node.type == "BSDF_GLASS":
        out["base"] = _value(_input(node, "Color"), (1, 1, 1))
        out["transmission"], out["ior"] = 1.0, float(_value(_input(node, "IOR"), 1.5))
    return out, tex


def solver_reflectance(m: dict, textured: bool):
    """The diffuse reflectance the solver gives an (untextured) material: the glTF
    reader's cap at 0.95 of a colour of 1, and a pane's ``(1 - t)`` share."""
    base = [min(float(c), 1.0) for c in m["base"]]
    if not textured and any(c >= 1.0 for c in base):
        base = [min(c, MAX_REFLECTANCE) for c in base]
    t = float(m.get("transmission", 0.0))
    return tuple((1.0 - t) * c for c in base)


def _save_png(image, folder: str, taken: dict) -> str:
    """``image`` as a PNG in ``folder`` (the solver reads nothing outside the scene's
    folder); its pixels as stored (sRGB for a colour image), no view transform."""
    if image.name in taken:
        return taken[image.name]
    name = f"tex{len(taken)}.png"
    copy = image.copy()
    try:
        copy.filepath_raw = os.path.join(folder, name)
        copy.file_format = "PNG"
        copy.save()
    finally:
        bpy.data.images.remove(copy)
    taken[image.name] = name
    return name


def _uv_layer(mesh, tex_node):
    name = None
    if tex_node is not None and tex_node.inputs["Vector"].is_linked:
        src = tex_node.inputs["Vector"].links[0].from_node
        if src.type == "UVMAP" and src.uv_map:
            name = src.uv_map
    if name and name in mesh.uv_layers:
        return mesh.uv_layers[name]
    for layer in mesh.uv_layers:
        if layer.active_render:
            return layer
    return mesh.uv_layers.active


def _mesh_parts(mesh, matrix, mat_index_of, materials_info, base_k):
    """Triangles of an evaluated ``mesh`` under ``matrix`` as parts, one per material
    slot, vertices shared where a Blender vertex has one UV."""
    mesh.calc_loop_triangles()
    world = TO_YUP @ matrix
    flip = matrix.determinant() < 0
    per_slot = {}
    for tri in mesh.loop_triangles:
        per_slot.setdefault(tri.material_index, []).append(tri)
    parts = []
    for slot, tris in sorted(per_slot.items()):
        mi = mat_index_of(slot)
        tex_node = materials_info[mi][1]
        uv = _uv_layer(mesh, tex_node) if tex_node is not None else None
        remap, positions, uvs, indices = {}, [], [], []
        for tri in tris:
            corner = []
            for loop in tri.loops:
                v = mesh.loops[loop].vertex_index
                key = (v, tuple(round(c, 6) for c in uv.data[loop].uv)) if uv else v
                k = remap.get(key)
                if k is None:
                    k = remap[key] = len(remap)
                    p = world @ mesh.vertices[v].co
                    positions += (p.x, p.y, p.z)
                    if uv:
                        u, w = uv.data[loop].uv
                        uvs += (u, 1.0 - w)
                corner.append(k)
            indices += (corner[0], corner[2], corner[1]) if flip else corner
        parts.append({"name": part_name(base_k + len(parts)), "positions": positions,
                      "indices": indices, "uvs": uvs if uv else None, "material": mi,
                      "slot": slot})
    return parts


def _light_entry(obj, matrix):
    light = obj.data
    colour = tuple(light.color)
    m = (TO_YUP @ matrix).normalized()
    flat = [m[r][c] for c in range(4) for r in range(4)]
    if light.type in ("POINT", "SPOT"):
        e = {"name": obj.name, "type": light.type.lower(), "color": colour,
             "intensity": light.energy / (4 * math.pi), "matrix": flat}
        if light.type == "SPOT":
            outer = light.spot_size / 2
            cos_in = math.cos(outer) + light.spot_blend * (1 - math.cos(outer))
            e["outer"], e["inner"] = outer, min(math.acos(min(cos_in, 1.0)), outer * 0.999)
        return e
    if light.type == "SUN":
        return {"name": obj.name, "type": "directional", "color": colour,
                "intensity": light.energy, "matrix": flat}
    return None


def _area_part(obj, matrix, k, segments=16):
    """An area lamp as an emissive polygon facing its -Z, radiance P / (pi A)."""
    light = obj.data
    sx = light.size
    sy = light.size_y if light.shape in ("RECTANGLE", "ELLIPSE") else light.size
    if light.shape in ("DISK", "ELLIPSE"):
        local = [Vector((0.5 * sx * math.cos(2 * math.pi * i / segments),
                         -0.5 * sy * math.sin(2 * math.pi * i / segments), 0.0))
                 for i in range(segments)]
        area0 = math.pi * sx * sy / 4
    else:
        local = [Vector((-sx / 2, sy / 2, 0)), Vector((sx / 2, sy / 2, 0)),
                 Vector((sx / 2, -sy / 2, 0)), Vector((-sx / 2, -sy / 2, 0))]
        area0 = sx * sy
    world_pts = [matrix @ p for p in local]
    # the world area (object scale included); clockwise seen from +Z: faces -Z
    area = 0.0
    for i in range(1, len(world_pts) - 1):
        area += 0.5 * (world_pts[i] - world_pts[0]).cross(world_pts[i + 1] - world_pts[0]).length
    area = area or area0
    pts = [TO_YUP @ p for p in world_pts]
    positions = [c for p in pts for c in (p.x, p.y, p.z)]
    indices = []
    for i in range(1, len(pts) - 1):
        indices += (0, i, i + 1)
    radiance = tuple(c * light.energy / (math.pi * area) for c in light.color)
    mat = {"name": f"lamp {obj.name}", "base": (0.0, 0.0, 0.0), "emission": radiance,
           "double_sided": False}
    return {"name": part_name(k), "positions": positions, "indices": indices,
            "uvs": None, "slot": 0}, mat


def _bake_single_instances(record):
    """An object shown only as one instance (a collection instanced once, its
    collection not in the scene itself) gets the light of that instance: its parts
    name it, with the instance's matrix. Instanced more than once, its one mesh cannot
    hold every instance's light: it is lit and lights, but is not baked."""
    direct = {r["object"] for r in record if r.get("object")}
    seen = {}
    for r in record:
        if r.get("instance") is not None:
            seen.setdefault(r["instance_of"], set()).add(r["instance"])
    for r in record:
        name = r.get("instance_of")
        if r.get("instance") is None or name in direct or len(seen.get(name, ())) != 1:
            continue
        obj = bpy.data.objects.get(name)
        if obj is not None and obj.type == "MESH" and obj.data.users == 1:
            r["object"] = name


def world_sky(scene):
    """The world's uniform background radiance (RGB), or None (black, or not uniform)."""
    world = scene.world
    if world is None:
        return None
    if world.use_nodes and world.node_tree is not None:
        bg = next((n for n in world.node_tree.nodes if n.type == "BACKGROUND"), None)
        if bg is None or bg.inputs["Color"].is_linked:
            return None
        c, s = tuple(bg.inputs["Color"].default_value)[:3], bg.inputs["Strength"].default_value
        sky = tuple(x * s for x in c)
    else:
        sky = tuple(world.color)
    return sky if max(sky) > 0 else None


def export_scene(context, folder: str, path: str):
    """Write the evaluated scene to ``path`` (a .glb in ``folder``).

    Returns the exchange record the result is mapped back with: ``parts`` (per
    part: its node name, the original object's name or None for an instance or a
    lamp, its material slot, two-sidedness, reflectance, emission and whether it is
    textured), the world's ``sky`` radiance and the ``lights``' names.
    """
    depsgraph = context.evaluated_depsgraph_get()
    materials, mat_key, images, image_uris = [], {}, {}, []
    materials_info = []

    def material_index(mat):
        # one glTF material per distinct translation, named after the first Blender
        # material that gives it, less Blender's .001 suffixes: the copies a bake makes
        # (one per object, for its lightmap) then export as before, and an unchanged
        # scene exports the same file (re-bake only what changed)
        info, tex = read_material(mat)
        key = json.dumps({k: info.get(k) for k in sorted(info) if k != "name"},
                         sort_keys=True, default=str) + (tex.image.name if tex else "")
        if key not in mat_key:
            if tex is not None:
                uri = _save_png(tex.image, folder, images)
                if uri not in image_uris:
                    image_uris.append(uri)
                info["image"] = image_uris.index(uri)
            info["name"] = f"m{len(materials)} {re.sub(r'[.][0-9]{3}$', '', info['name'])}"
            mat_key[key] = len(materials)
            materials.append(info)
            materials_info.append((info, tex))
        return mat_key[key]

    parts, record, lights = [], [], []
    n_inst = 0
    for inst in depsgraph.object_instances:
        obj = inst.object
        matrix = inst.matrix_world.copy()
        if obj.type == "LIGHT":
            if obj.data.type == "AREA":
                part, mat = _area_part(obj, matrix, len(parts))
                mat["name"] = f"m{len(materials)} {mat['name']}"
                part["material"] = len(materials)
                materials.append(mat)
                materials_info.append((mat, None))
                parts.append(part)
                record.append({"node": part["name"], "object": None, "lamp": obj.name,
                               "material_name": mat["name"],
                               "slot": 0, "double_sided": False, "rho": (0, 0, 0),
                               "emission": mat["emission"], "textured": False})
            else:
                entry = _light_entry(obj, matrix)
                if entry:
                    lights.append(entry)
            continue
        if obj.type not in ("MESH", "CURVE", "SURFACE", "META", "FONT"):
            continue
        try:
            mesh = obj.to_mesh()
        except RuntimeError:
            continue
        if mesh is None or not mesh.polygons:
            obj.to_mesh_clear()
            continue
        slots = [s.material for s in obj.material_slots] or [None]

        def mat_index_of(slot):
            return material_index(slots[slot] if slot < len(slots) else None)

        new = _mesh_parts(mesh, matrix, mat_index_of, materials_info, len(parts))
        obj.to_mesh_clear()
        original = None if inst.is_instance else obj.original.name
        n_inst += 1
        for part in new:
            info, tex = materials_info[part["material"]]
            record.append({"node": part["name"], "object": original,
                           "material_name": info["name"],
                           "instance_of": obj.original.name, "slot": part["slot"],
                           "double_sided": bool(info.get("double_sided")),
                           "rho": solver_reflectance(info, tex is not None),
                           "emission": tuple(info.get("emission", (0, 0, 0))),
                           "textured": tex is not None,
                           "instance": n_inst if inst.is_instance else None,
                           "matrix": [list(r) for r in matrix] if inst.is_instance else None})
        parts += new
    _bake_single_instances(record)
    for m in materials:
        m.setdefault("metallic", 0.0)
        m.setdefault("roughness", 1.0)     # the solve is diffuse: no glossy split
    write_glb(path, parts, materials, image_uris, lights)
    return {"parts": record, "sky": world_sky(context.scene),
            "lights": [light["name"] for light in lights], "n_parts": len(parts),
            "n_triangles": sum(len(p["indices"]) // 3 for p in parts)}
