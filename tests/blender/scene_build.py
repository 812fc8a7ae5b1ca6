"""The test scene, built by script in Blender (bpy only): a 4 x 4 x 2.6 m room with a
window in its south wall, a sun through the window, a point lamp, a textured floor,
a box with a Bevel modifier, a linked duplicate of it (two objects, one mesh) and a
collection instance of a pillar. Surfaces are pure diffuse (Principled BSDF,
roughness 1, no specular layer) so that Cycles and radiosity light the same thing.

Used by the tests (tests/blender/run_bake.py) and by the script that makes the
Cycles reference (tests/blender/make_cycles_reference.py).
"""
import math

import bmesh
import bpy

ROOM = (4.0, 4.0, 2.6)
WINDOW = (-0.8, 0.8, 0.9, 2.0)          # x from, x to, z from, z to (south wall, y = -2)
SUN = {"strength": 10.0, "elevation": 35.0, "azimuth_from_south": 20.0}
LAMP = {"power": 150.0, "location": (1.0, 1.0, 2.2)}


def diffuse(name, colour, texture=None, culling=True):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    mat.use_backface_culling = culling
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Roughness"].default_value = 1.0
    bsdf.inputs["Specular IOR Level"].default_value = 0.0
    if texture is not None:
        tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
        tex.image = texture
        mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def checker(name="floor checker", n=64, squares=8):
    img = bpy.data.images.new(name, n, n, alpha=False)
    px = []
    for j in range(n):
        for i in range(n):
            on = ((i * squares // n) + (j * squares // n)) % 2
            c = (0.75, 0.6, 0.45) if on else (0.45, 0.35, 0.3)   # sRGB-encoded values
            px += (*c, 1.0)
    img.pixels = px
    img.pack()
    return img


def grid(name, size_u, size_v, nu, nv, matrix, mat, hole=None, split_lightmap=False):
    """A grid of nu x nv quads on the unit square mapped by ``matrix``; ``hole`` (u0,
    u1, v0, v1 in the square's units) removes the faces inside it. UVs: the square.
    ``split_lightmap``: also a user's lightmap UV map, ``Lightmap``, cut down the
    middle into two islands (a seam across the sun patch, for the seam test)."""
    bm = bmesh.new()
    uv_layer = bm.loops.layers.uv.new("UVMap")
    lm_layer = bm.loops.layers.uv.new("Lightmap") if split_lightmap else None
    verts = [[bm.verts.new((size_u * (i / nu - 0.5), size_v * (j / nv - 0.5), 0.0))
              for i in range(nu + 1)] for j in range(nv + 1)]
    for j in range(nv):
        for i in range(nu):
            cu, cv = (i + 0.5) / nu, (j + 0.5) / nv
            if hole and hole[0] < cu < hole[1] and hole[2] < cv < hole[3]:
                continue
            f = bm.faces.new((verts[j][i], verts[j][i + 1], verts[j + 1][i + 1], verts[j + 1][i]))
            left = cu < 0.5
            for loop in f.loops:
                x, y, _ = loop.vert.co
                loop[uv_layer].uv = (x / size_u + 0.5, y / size_v + 0.5)
                if lm_layer is not None:
                    u, v = x / size_u + 0.5, y / size_v + 0.5
                    # left half to u in [0.02, 0.48], right half to [0.52, 0.98]
                    u = 0.02 + 0.92 * u if left else 0.52 + 0.92 * (u - 0.5)
                    loop[lm_layer].uv = (u, 0.02 + 0.96 * v)
    bmesh.ops.delete(bm, geom=[v for v in bm.verts if not v.link_faces], context="VERTS")
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(mat)
    obj = bpy.data.objects.new(name, mesh)
    obj.matrix_world = matrix
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build(scene=None):
    from mathutils import Euler, Matrix, Vector

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.unit_settings.system = "METRIC"
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world
    w, d, h = ROOM
    wall = diffuse("wall", (0.7, 0.7, 0.68))
    floor_mat = diffuse("floor", (1.0, 1.0, 1.0), texture=checker())
    ceiling = diffuse("ceiling", (0.8, 0.8, 0.8))
    box_mat = diffuse("box", (0.6, 0.25, 0.2))
    pillar_mat = diffuse("pillar", (0.3, 0.45, 0.6))
    rot = lambda rx=0.0, rz=0.0: Euler((math.radians(rx), 0.0, math.radians(rz))).to_matrix().to_4x4()
    move = Matrix.Translation
    # floor faces +z, ceiling -z, walls inwards
    grid("Floor", w, d, 32, 32, move((0, 0, 0)), floor_mat, split_lightmap=True)
    grid("Ceiling", w, d, 16, 16, move((0, 0, h)) @ rot(180), ceiling)
    wx0, wx1, wz0, wz1 = WINDOW
    hole = ((wx0 + w / 2) / w, (wx1 + w / 2) / w, wz0 / h, wz1 / h)
    grid("South wall", w, h, 20, 13, move((0, -d / 2, h / 2)) @ rot(-90), wall,
         hole=(hole[0], hole[1], 1 - hole[3], 1 - hole[2]))
    grid("North wall", w, h, 20, 13, move((0, d / 2, h / 2)) @ rot(90), wall)
    grid("East wall", d, h, 20, 13, move((w / 2, 0, h / 2)) @ rot(90, -90), wall)
    grid("West wall", d, h, 20, 13, move((-w / 2, 0, h / 2)) @ rot(90, 90), wall)
    # a box with a modifier, and a linked duplicate of it
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(-0.6, 0.3, 0.3))
    box = bpy.context.active_object
    box.name = "Box"
    box.data.materials.append(box_mat)
    bev = box.modifiers.new("Bevel", "BEVEL")
    bev.width, bev.segments = 0.03, 2
    twin = box.copy()                     # Alt+D: the same mesh
    twin.name = "Box twin"
    twin.location = (1.2, -0.6, 0.3)
    scene.collection.objects.link(twin)
    # a collection instance (it lights and shades, it has no mesh of its own to bake)
    coll = bpy.data.collections.new("Pillars")
    bpy.ops.mesh.primitive_cylinder_add(radius=0.12, depth=1.6, location=(0, 0, 0.8), vertices=12)
    pillar = bpy.context.active_object
    pillar.name = "Pillar"
    pillar.data.materials.append(pillar_mat)
    for c in pillar.users_collection:
        c.objects.unlink(pillar)
    coll.objects.link(pillar)
    inst = bpy.data.objects.new("Pillar instance", None)
    inst.instance_type = "COLLECTION"
    inst.instance_collection = coll
    inst.location = (-1.3, 1.3, 0.0)
    scene.collection.objects.link(inst)
    # the lamps
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = SUN["strength"], 0.0
    sun_obj = bpy.data.objects.new("Sun", sun)
    # the light travels down the lamp's -Z: tilt it to come from the south, above
    el, az = math.radians(SUN["elevation"]), math.radians(SUN["azimuth_from_south"])
    to_sun = Vector((math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)))
    sun_obj.rotation_euler = to_sun.to_track_quat("Z", "Y").to_euler()
    scene.collection.objects.link(sun_obj)
    lamp = bpy.data.lights.new("Lamp", "POINT")
    lamp.energy, lamp.shadow_soft_size = LAMP["power"], 0.0
    lamp_obj = bpy.data.objects.new("Lamp", lamp)
    lamp_obj.location = LAMP["location"]
    scene.collection.objects.link(lamp_obj)
    bpy.context.view_layer.update()
    return scene


BAKED = ["Floor", "Ceiling", "South wall", "North wall", "East wall", "West wall", "Box",
         "Box twin"]
