"""The solution, written onto the user's own objects.

The solver's export holds one node per part (``rb<k>``, and ``rb<k> (back)`` for the
back of a two-sided one) with the solved mesh: positions (+y up) and, per vertex, the
radiance ``_RADIANCE`` (and ``_IRRADIANCE`` on textured surfaces). What the add-on
writes is the *light*, the irradiance term ``H / pi`` (W m^-2 sr^-1): the radiance a
white diffuse surface there would show, which the material multiplies by its own base
colour or texture (so texture detail stays sharp) and which is what Cycles' Diffuse
bake without its Color pass holds. On an untextured part it is ``(L - L_e) / rho``
with the solver's reflectance ``rho``.

Each face corner of an object's *original* mesh gets the light at the point of the
solved surface nearest to it, found in a BVH of that object's parts: the corner is
moved a little towards its face's centre first, so that a corner shared by a wall
and the floor finds its own face, not the other one.
"""
from __future__ import annotations

import math

import bpy
import mathutils
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from .glb import yup_to_blender

ATTRIBUTE = "Radiosity"
BACK_ATTRIBUTE = "Radiosity Back"
NODE_GROUP = "Radiosity Light"
INSET = 0.01            # how far a corner moves towards its face's centre (fraction)


def _light_values(node: dict, rec: dict):
    """Per-vertex light (flat RGB list) of one solved node."""
    if "_IRRADIANCE" in node and rec.get("textured"):
        return node["_IRRADIANCE"]
    rad = node.get("_RADIANCE") or node.get("COLOR_0")
    rho, em = rec["rho"], rec["emission"]
    out = []
    for i in range(0, len(rad), 3):
        for c in range(3):
            out.append(max(0.0, rad[i + c] - em[c]) / rho[c] if rho[c] > 0 else 0.0)
    return out


class SolvedSurface:
    """The solved triangles of some parts, in Blender's world coordinates, with the
    light at their vertices, and a BVH over them."""

    def __init__(self, nodes_and_records, values_of=None, width=3):
        verts, tris, values = [], [], []
        values_of = values_of or _light_values
        for node, rec in nodes_and_records:
            base = len(verts)
            pos = node["POSITION"]
            for i in range(0, len(pos), 3):
                verts.append(Vector(yup_to_blender(pos[i], pos[i + 1], pos[i + 2])))
            light = values_of(node, rec)
            values += [tuple(light[i:i + width]) for i in range(0, len(light), width)]
            idx = node["indices"]
            tris += [(base + idx[i], base + idx[i + 1], base + idx[i + 2])
                     for i in range(0, len(idx), 3)]
        self.verts, self.tris, self.values = verts, tris, values
        self.bvh = BVHTree.FromPolygons(verts, tris, epsilon=0.0) if tris else None

    def sample(self, point: Vector):
        """The light at the solved surface's point nearest to ``point``."""
        loc, _normal, index, _dist = self.bvh.find_nearest(point)
        if index is None:
            return (0.0, 0.0, 0.0)
        a, b, c = self.tris[index]
        va, vb, vc = self.verts[a], self.verts[b], self.verts[c]
        w = mathutils.geometry.barycentric_transform(
            loc, va, vb, vc, Vector((1, 0, 0)), Vector((0, 1, 0)), Vector((0, 0, 1)))
        la, lb, lc = self.values[a], self.values[b], self.values[c]
        return tuple(max(0.0, w[0] * la[k] + w[1] * lb[k] + w[2] * lc[k])
                     for k in range(len(la)))


def instance_matrix(front):
    """The instance matrix the parts of an object baked through its one instance
    carry, else None (a real object: its own matrix)."""
    m = front[0][1].get("matrix") if front else None
    return mathutils.Matrix(m) if m else None


def group_by_object(nodes: dict, record: dict):
    """{object name: (front [(node, rec)], back [(node, rec)])} for the parts of real
    objects and of objects shown as exactly one instance (lamps, and objects instanced
    more than once, light the scene but are not baked)."""
    out = {}
    for rec in record["parts"]:
        if rec.get("object") is None:
            continue
        front, back = out.setdefault(rec["object"], ([], []))
        if rec["node"] in nodes:
            front.append((nodes[rec["node"]], rec))
        if rec["double_sided"] and f"{rec['node']} (back)" in nodes:
            back.append((nodes[f"{rec['node']} (back)"], rec))
    return out


def corner_points(obj, matrix=None):
    """Where each face corner of ``obj``'s original mesh samples the solution: the
    corner (world coordinates, under ``matrix``: the object's, or its instance's)
    moved :data:`INSET` of the way to its face's centre."""
    mesh = obj.data
    matrix = obj.matrix_world if matrix is None else matrix
    co = [matrix @ v.co for v in mesh.vertices]
    out = [None] * len(mesh.loops)
    for poly in mesh.polygons:
        centre = matrix @ poly.center
        for li in poly.loop_indices:
            p = co[mesh.loops[li].vertex_index]
            out[li] = p + (centre - p) * INSET
    return out


def corner_samples(obj, surface: SolvedSurface, matrix=None):
    """The light at each face corner of ``obj``'s original mesh (flat RGBA list)."""
    out = []
    for p in corner_points(obj, matrix):
        r, g, b = surface.sample(p)
        out += (r, g, b, 1.0)
    return out


def write_attribute(mesh, name: str, rgba):
    attr = mesh.color_attributes.get(name)
    if attr is not None and (attr.domain != "CORNER" or attr.data_type != "FLOAT_COLOR"):
        mesh.color_attributes.remove(attr)
        attr = None
    if attr is None:
        attr = mesh.color_attributes.new(name, "FLOAT_COLOR", "CORNER")
    attr.data.foreach_set("color", rgba)
    mesh.update()
    return attr


def make_single_user(obj):
    """A mesh shared by several objects gets a copy, so each can carry its own light."""
    if obj.data.users > 1:
        obj.data = obj.data.copy()


def apply_attributes(nodes: dict, record: dict, scene=None) -> dict:
    """Write :data:`ATTRIBUTE` (and :data:`BACK_ATTRIBUTE` for two-sided parts) onto
    every real object of the bake. Returns {object name: SolvedSurface (front)}."""
    surfaces = {}
    for name, (front, back) in group_by_object(nodes, record).items():
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "MESH" or not front:
            continue
        make_single_user(obj)
        surf = SolvedSurface(front)
        m = instance_matrix(front)
        attr = write_attribute(obj.data, ATTRIBUTE, corner_samples(obj, surf, m))
        # the active colour attribute: what the viewport's Attribute colour shows and
        # the glTF exporter's Vertex Color: Active writes as COLOR_0
        obj.data.color_attributes.active_color = attr
        if back:
            write_attribute(obj.data, BACK_ATTRIBUTE,
                            corner_samples(obj, SolvedSurface(back), m))
        surfaces[name] = surf
    return surfaces


def group_attribute(name: str) -> str:
    return f"{ATTRIBUTE} {name}"


def apply_groups(nodes: dict, extras: dict, record: dict) -> list:
    """Light groups from ``radiosity relight --export``: one corner attribute per group
    (``Radiosity <group>``), the group's share of the light at each corner.

    The export holds each group's radiance ``_RADIANCE_k`` at unit strength and their
    sum ``_RADIANCE``; the light (``H / pi``) of group k is the corner's light times
    ``(L_k - own emission) / (L - emission)``, the emission counted in the group its
    material belongs to. Returns the groups' names, in order."""
    groups = extras.get("radiosity", {}).get("light_groups", [])
    if not groups:
        return []
    members = [set(g.get("members", [])) for g in groups]
    keys = [g["attribute"] for g in groups]
    width = 3 * len(groups)

    def values_of(node, rec):
        em = rec["emission"]
        mat = rec.get("material_name")
        rad = node["_RADIANCE"]
        per = [node[k] for k in keys]
        out = []
        for i in range(0, len(rad), 3):
            tot = [rad[i + c] - em[c] for c in range(3)]
            for k, arr in enumerate(per):
                own = em if mat in members[k] else (0.0, 0.0, 0.0)
                out += [max(0.0, arr[i + c] - own[c]) / tot[c] if tot[c] > 1e-12 else 0.0
                        for c in range(3)]
        return out

    for name, (front, _back) in group_by_object(nodes, record).items():
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "MESH" or not front:
            continue
        # the light as written from the render's export (texture-aware), shared out
        # by the groups' shares of the radiance at the same point
        light = [tuple(d.color)[:3] for d in obj.data.color_attributes[ATTRIBUTE].data]
        surf = SolvedSurface(front, values_of, width)
        cols = [[] for _ in groups]
        for li, p in enumerate(corner_points(obj, instance_matrix(front))):
            v, w = surf.sample(p), light[li]
            for k in range(len(groups)):
                share = v[3 * k:3 * k + 3]
                cols[k] += (w[0] * share[0], w[1] * share[1], w[2] * share[2], 1.0)
        for k, g in enumerate(groups):
            write_attribute(obj.data, group_attribute(g["name"]), cols[k])
    return [g["name"] for g in groups]


# --- lightmaps -------------------------------------------------------------------

def ensure_lightmap_uv(obj, uv_name: str):
    """The UV map ``uv_name`` of ``obj``: the user's, or made by Blender's Smart UV
    Project (islands cut at sharp angles only, so few seams, none overlapping, as a
    lightmap needs)."""
    mesh = obj.data
    if uv_name in mesh.uv_layers:
        return mesh.uv_layers[uv_name]
    active = mesh.uv_layers.active.name if mesh.uv_layers.active else None
    layer = mesh.uv_layers.new(name=uv_name)
    mesh.uv_layers.active = layer
    view_layer = bpy.context.view_layer
    before = (view_layer.objects.active, [o for o in view_layer.objects if o.select_get()])
    for o in before[1]:
        o.select_set(False)
    obj.select_set(True)
    view_layer.objects.active = obj
    try:
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.smart_project(angle_limit=math.radians(66), island_margin=0.02,
                                 correct_aspect=True, scale_to_bounds=False)
        bpy.ops.object.mode_set(mode="OBJECT")
    finally:
        obj.select_set(False)
        for o in before[1]:
            o.select_set(True)
        view_layer.objects.active = before[0]
    if active:
        mesh.uv_layers.active = mesh.uv_layers[active]
    return mesh.uv_layers[uv_name]


def _source_object(surface: SolvedSurface, name: str):
    """A temporary mesh of the solved surface, emitting its light (for Cycles to bake
    from, selected to active)."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in surface.verts], [], surface.tris)
    attr = mesh.color_attributes.new("rb_light", "FLOAT_COLOR", "POINT")
    flat = []
    for v in surface.values:
        flat += (v[0], v[1], v[2], 1.0)
    attr.data.foreach_set("color", flat)
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    a = nt.nodes.new("ShaderNodeAttribute")
    a.attribute_name = "rb_light"
    e = nt.nodes.new("ShaderNodeEmission")
    o = nt.nodes.new("ShaderNodeOutputMaterial")
    nt.links.new(a.outputs["Color"], e.inputs["Color"])
    nt.links.new(e.outputs["Emission"], o.inputs["Surface"])
    mesh.materials.append(mat)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj, mat


def bake_lightmap(obj, surface: SolvedSurface, uv_name: str, size: int, margin: int = 16):
    """Bake the light of ``obj``'s solved surface into a float image on its UV map
    ``uv_name`` by Cycles (emission only, selected to active: one sample a texel, no
    noise), with ``margin`` texels beyond every island filled from the faces across
    its border in 3D (Cycles' Adjacent Faces margin), so that filtering at a border
    reads the same light from both sides: no seam. Returns the image (packed)."""
    scene = bpy.context.scene
    ensure_lightmap_uv(obj, uv_name)
    img_name = f"{obj.name} lightmap"
    img = bpy.data.images.get(img_name)
    if img is not None and (img.size[0] != size or img.size[1] != size):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(img_name, size, size, float_buffer=True, alpha=False)
    img.colorspace_settings.name = "Linear Rec.709"
    src, src_mat = _source_object(surface, f"rb_source {obj.name}")
    if not obj.material_slots:
        obj.data.materials.append(bpy.data.materials.new(f"{obj.name} material"))
    temp_nodes = []
    for slot in obj.material_slots:
        mat = slot.material
        if mat is None:
            slot.material = mat = bpy.data.materials.new(f"{obj.name} material")
        mat.use_nodes = True
        n = mat.node_tree.nodes.new("ShaderNodeTexImage")
        n.image = img
        mat.node_tree.nodes.active = n
        temp_nodes.append((mat, n))
    saved = (scene.render.engine, scene.cycles.samples, scene.cycles.use_denoising,
             obj.data.uv_layers.active.name if obj.data.uv_layers.active else None)
    try:
        scene.render.engine = "CYCLES"
        scene.cycles.samples = 1
        scene.cycles.use_denoising = False
        obj.data.uv_layers.active = obj.data.uv_layers[uv_name]
        diag = max(obj.dimensions) or 1.0
        with bpy.context.temp_override(object=obj, active_object=obj,
                                       selected_objects=[src, obj],
                                       selected_editable_objects=[src, obj]):
            for o in bpy.context.view_layer.objects:
                o.select_set(False)
            src.select_set(True)
            obj.select_set(True)
            bpy.context.view_layer.objects.active = obj
            bpy.ops.object.bake(type="EMIT", use_selected_to_active=True,
                                cage_extrusion=1e-3 * diag, max_ray_distance=4e-3 * diag,
                                margin=margin, margin_type="ADJACENT_FACES", use_clear=True,
                                target="IMAGE_TEXTURES")
    finally:
        scene.render.engine, scene.cycles.samples, scene.cycles.use_denoising = saved[:3]
        if saved[3]:
            obj.data.uv_layers.active = obj.data.uv_layers[saved[3]]
        for mat, n in temp_nodes:
            mat.node_tree.nodes.remove(n)
        mesh = src.data
        bpy.data.objects.remove(src)
        bpy.data.meshes.remove(mesh)
        bpy.data.materials.remove(src_mat)
    img.pack()
    return img


# --- materials ---------------------------------------------------------------------

def _in(node, name):
    """The input socket ``name`` that is in use: a Mix node has one A per data type,
    and only those of its data type are enabled."""
    return next(s for s in node.inputs if s.name == name and s.enabled)


def _out(node, name):
    return next(s for s in node.outputs if s.name == name and s.enabled)


def light_group_tree(groups=()):
    """The shared node group that gives a material its baked light: the lightmap where
    one is wired to its input, else the corner attribute (its back-side attribute on
    back faces); with light groups, the groups' attributes times their strengths (the
    Value nodes ``strength <group>``, which the panel's sliders set), summed. One group
    for all materials, so one slider moves them all. Rebuilt by every bake."""
    tree = bpy.data.node_groups.get(NODE_GROUP)
    if tree is None:
        tree = bpy.data.node_groups.new(NODE_GROUP, "ShaderNodeTree")
        tree.interface.new_socket("Lightmap", in_out="INPUT", socket_type="NodeSocketColor")
        tree.interface.new_socket("Use Lightmap", in_out="INPUT", socket_type="NodeSocketFloat")
        tree.interface.new_socket("Light", in_out="OUTPUT", socket_type="NodeSocketColor")
    old = {n.name: n.outputs[0].default_value for n in tree.nodes
           if n.name.startswith("strength ")}
    tree.nodes.clear()
    n, link = tree.nodes, tree.links.new
    gin, gout = n.new("NodeGroupInput"), n.new("NodeGroupOutput")
    gout.location = (900, 0)
    front = None
    for k, name in enumerate(groups):
        attr = n.new("ShaderNodeAttribute")
        attr.attribute_name = group_attribute(name)
        attr.location = (-400, -200 * k)
        val = n.new("ShaderNodeValue")
        val.name = val.label = f"strength {name}"
        val.outputs[0].default_value = old.get(val.name, 1.0)
        val.location = (-400, -200 * k - 100)
        scale = n.new("ShaderNodeVectorMath")
        scale.operation = "SCALE"
        scale.location = (-200, -200 * k)
        link(attr.outputs["Color"], scale.inputs[0])
        link(val.outputs[0], scale.inputs["Scale"])
        if front is None:
            front = scale.outputs["Vector"]
        else:
            add = n.new("ShaderNodeVectorMath")
            add.operation = "ADD"
            add.location = (0, -200 * k)
            link(front, add.inputs[0])
            link(scale.outputs["Vector"], add.inputs[1])
            front = add.outputs["Vector"]
    if front is None:
        attr = n.new("ShaderNodeAttribute")
        attr.attribute_name = ATTRIBUTE
        front = attr.outputs["Color"]
    back = n.new("ShaderNodeAttribute")
    back.attribute_name = BACK_ATTRIBUTE
    geo = n.new("ShaderNodeNewGeometry")
    side = n.new("ShaderNodeMix")
    side.data_type = "RGBA"
    side.location = (300, 0)
    link(geo.outputs["Backfacing"], _in(side, "Factor"))
    link(front, _in(side, "A"))
    link(back.outputs["Color"], _in(side, "B"))
    pick = n.new("ShaderNodeMix")
    pick.data_type = "RGBA"
    pick.location = (600, 0)
    link(gin.outputs["Use Lightmap"], _in(pick, "Factor"))
    link(_out(side, "Result"), _in(pick, "A"))
    link(gin.outputs["Lightmap"], _in(pick, "B"))
    link(_out(pick, "Result"), gout.inputs["Light"])
    return tree


def set_group_strength(name: str, strength: float):
    tree = bpy.data.node_groups.get(NODE_GROUP)
    node = tree.nodes.get(f"strength {name}") if tree else None
    if node is not None:
        node.outputs[0].default_value = strength


def wire_material(mat, lightmap=None, uv_name=None):
    """Show the baked light in ``mat`` (EEVEE, Cycles, the viewport): its surface
    becomes base colour (the texture, if any) x light + its own emission, through
    :data:`NODE_GROUP`; the original surface link is kept on a Mix Shader (factor 1:
    baked, 0: as before), so nothing of the user's is deleted."""
    if mat is None:
        return
    mat.use_nodes = True
    nt = mat.node_tree
    out = next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL" and n.is_active_output),
               None) or next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"), None)
    if out is None:
        return
    existing = nt.nodes.get("Radiosity Baked")
    shader_in = out.inputs["Surface"]
    if existing is None:
        original = shader_in.links[0].from_socket if shader_in.is_linked else None
        mix = nt.nodes.new("ShaderNodeMixShader")
        mix.name = mix.label = "Radiosity Baked"
        mix.location = out.location + Vector((0, 250))
        mix.inputs["Fac"].default_value = 1.0
        if original is not None:
            nt.links.new(original, mix.inputs[1])
        nt.links.new(mix.outputs["Shader"], shader_in)
        group = nt.nodes.new("ShaderNodeGroup")
        group.name = "Radiosity Light"
        group.node_tree = bpy.data.node_groups.get(NODE_GROUP) or light_group_tree()
        mult = nt.nodes.new("ShaderNodeMix")
        mult.name = "Radiosity Multiply"
        mult.data_type, mult.blend_type = "RGBA", "MULTIPLY"
        _in(mult, "Factor").default_value = 1.0
        emit = nt.nodes.new("ShaderNodeEmission")
        emit.name = "Radiosity Emission"
        add = nt.nodes.new("ShaderNodeAddShader")
        add.name = "Radiosity Add"
        own = nt.nodes.new("ShaderNodeEmission")
        own.name = "Radiosity Own Emission"
        from .translate import read_material
        info, tex = read_material(mat)
        if tex is not None:
            nt.links.new(tex.outputs["Color"], _in(mult, "A"))
        else:
            _in(mult, "A").default_value = (*info["base"], 1.0)
        own.inputs["Color"].default_value = (*[min(c, 1e6) for c in info["emission"]], 1.0)
        own.inputs["Strength"].default_value = 1.0
        nt.links.new(group.outputs["Light"], _in(mult, "B"))
        nt.links.new(_out(mult, "Result"), emit.inputs["Color"])
        nt.links.new(emit.outputs["Emission"], add.inputs[0])
        nt.links.new(own.outputs["Emission"], add.inputs[1])
        nt.links.new(add.outputs["Shader"], mix.inputs[2])
        for i, node in enumerate((group, mult, emit, own, add)):
            node.location = out.location + Vector((-900 + 180 * i, 500))
    group = nt.nodes["Radiosity Light"]
    if lightmap is not None:
        tex = nt.nodes.get("Radiosity Lightmap") or nt.nodes.new("ShaderNodeTexImage")
        tex.name = tex.label = "Radiosity Lightmap"
        tex.image = lightmap
        tex.interpolation = "Linear"
        tex.location = group.location + Vector((-300, 0))
        uv = nt.nodes.get("Radiosity Lightmap UV") or nt.nodes.new("ShaderNodeUVMap")
        uv.name = "Radiosity Lightmap UV"
        uv.uv_map = uv_name
        uv.location = tex.location + Vector((-200, 0))
        nt.links.new(uv.outputs["UV"], tex.inputs["Vector"])
        nt.links.new(tex.outputs["Color"], group.inputs["Lightmap"])
        group.inputs["Use Lightmap"].default_value = 1.0
    else:
        group.inputs["Use Lightmap"].default_value = 0.0


def set_show_baked(mat, baked: bool):
    node = mat.node_tree.nodes.get("Radiosity Baked") if mat and mat.node_tree else None
    if node is not None:
        node.inputs["Fac"].default_value = 1.0 if baked else 0.0
