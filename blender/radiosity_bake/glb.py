"""The files the add-on exchanges with the solver: a glTF binary written from plain
Python lists, and the solver's lit export read back.

Standard library only (no bpy, no numpy), so it runs inside Blender's Python and in
the project's tests alike.

Identity is the crux of the round trip: every part the add-on writes (one Blender
object instance and one material slot) is a glTF node of its own, named ``rb<k>``.
The solver names a surface after its node (``radiosity.io.gltf``), keeps the node's
triangles in file order, and its export writes one node per surface under the same
name (``rb<k> (back)`` for the back of a two-sided one), so a part's solved mesh is
found by name, whatever the solver did to its triangles.
"""
from __future__ import annotations

import json
import math
import struct

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
FLOAT, UINT32 = 5126, 5125


def part_name(k: int) -> str:
    """The node name of part ``k`` (what the solver's surface will be called)."""
    return f"rb{k}"


class _Buffer:
    def __init__(self):
        self.data = bytearray()
        self.views, self.accessors = [], []

    def add(self, values, fmt: str, ctype: int, atype: str, ncomp: int, target=None,
            minmax=False) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        offset = len(self.data)
        self.data += struct.pack(f"<{len(values)}{fmt}", *values)
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(self.data) - offset}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        acc = {"bufferView": len(self.views) - 1, "componentType": ctype,
               "count": len(values) // ncomp, "type": atype}
        if minmax:
            acc["min"] = [min(values[i::ncomp]) for i in range(ncomp)]
            acc["max"] = [max(values[i::ncomp]) for i in range(ncomp)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def write_glb(path, parts, materials, images=(), lights=()) -> None:
    """Write a scene for the solver.

    Parameters
    ----------
    parts : list of dict
        ``name``, ``positions`` (flat list, 3 per vertex, metres, +y up),
        ``indices`` (flat list, 3 per triangle, counter-clockwise from the front),
        ``material`` (index into ``materials``) and optionally ``uvs`` (flat, 2 per
        vertex, glTF's v down).
    materials : list of dict
        ``name``, ``base`` (linear RGB), ``metallic``, ``roughness``, ``emission``
        (linear RGB radiance, W sr^-1 m^-2), ``double_sided``, ``transmission``,
        ``ior`` and ``image`` (an index into ``images`` for the base colour, or None).
    images : list of str
        URIs of PNG files beside ``path``.
    lights : list of dict
        ``name``, ``type`` (point, spot, directional), ``color``, ``intensity``
        (W/sr, or W/m^2 for directional), ``matrix`` (16 floats, column-major, the
        light shining down its -Z), and for spots ``inner``/``outer`` (radians).
    """
    buf = _Buffer()
    doc = {"asset": {"version": "2.0", "generator": "radiosity-bake (Blender add-on)"},
           "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
           "materials": [], "extensionsUsed": []}
    used = set()
    for m in materials:
        pbr = {"baseColorFactor": [*map(float, m["base"]), 1.0],
               "metallicFactor": float(m.get("metallic", 0.0)),
               "roughnessFactor": float(m.get("roughness", 1.0))}
        if m.get("image") is not None:
            pbr["baseColorTexture"] = {"index": int(m["image"])}
        mat = {"name": m["name"], "pbrMetallicRoughness": pbr,
               "doubleSided": bool(m.get("double_sided", False))}
        em = [max(0.0, float(c)) for c in m.get("emission", (0.0, 0.0, 0.0))]
        peak = max(em)
        if peak > 0:
            mat["emissiveFactor"] = [c / peak for c in em]
            if peak != 1.0:
                mat["extensions"] = {"KHR_materials_emissive_strength":
                                     {"emissiveStrength": peak}}
                used.add("KHR_materials_emissive_strength")
        t = float(m.get("transmission", 0.0))
        if t > 0:
            ext = mat.setdefault("extensions", {})
            ext["KHR_materials_transmission"] = {"transmissionFactor": min(t, 1.0)}
            ext["KHR_materials_ior"] = {"ior": float(m.get("ior", 1.5))}
            used.update(("KHR_materials_transmission", "KHR_materials_ior"))
        doc["materials"].append(mat)
    if images:
        doc["images"] = [{"uri": uri} for uri in images]
        doc["samplers"] = [{"wrapS": 10497, "wrapT": 10497}]
        doc["textures"] = [{"source": i, "sampler": 0} for i in range(len(images))]
    for part in parts:
        attrs = {"POSITION": buf.add(part["positions"], "f", FLOAT, "VEC3", 3, 34962, True)}
        if part.get("uvs"):
            attrs["TEXCOORD_0"] = buf.add(part["uvs"], "f", FLOAT, "VEC2", 2, 34962)
        idx = buf.add(part["indices"], "I", UINT32, "SCALAR", 1, 34963)
        doc["meshes"].append({"name": part["name"], "primitives": [
            {"attributes": attrs, "indices": idx, "material": int(part["material"])}]})
        doc["nodes"].append({"name": part["name"], "mesh": len(doc["meshes"]) - 1})
    if lights:
        entries = []
        for light in lights:
            e = {"name": light["name"], "type": light["type"],
                 "color": [float(c) for c in light["color"]],
                 "intensity": float(light["intensity"])}
            if light["type"] == "spot":
                e["spot"] = {"innerConeAngle": float(light["inner"]),
                             "outerConeAngle": float(light["outer"])}
            entries.append(e)
            doc["nodes"].append({"name": light["name"], "matrix": [float(v) for v in light["matrix"]],
                                 "extensions": {"KHR_lights_punctual": {"light": len(entries) - 1}}})
        doc["extensions"] = {"KHR_lights_punctual": {"lights": entries}}
        used.add("KHR_lights_punctual")
    doc["scenes"][0]["nodes"] = list(range(len(doc["nodes"])))
    doc["extensionsUsed"] = sorted(used)
    if not doc["extensionsUsed"]:
        del doc["extensionsUsed"]
    while len(buf.data) % 4:
        buf.data.append(0)
    doc["buffers"] = [{"byteLength": len(buf.data)}]
    doc["bufferViews"], doc["accessors"] = buf.views, buf.accessors
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(buf.data)
    blob = struct.pack("<III", GLB_MAGIC, 2, total) + struct.pack("<II", len(text), CHUNK_JSON) \
        + text + struct.pack("<II", len(buf.data), CHUNK_BIN) + bytes(buf.data)
    with open(path, "wb") as f:
        f.write(blob)


_FMT = {5126: ("f", 4), 5125: ("I", 4), 5123: ("H", 2), 5121: ("B", 1)}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read_glb(path) -> tuple[dict, dict]:
    """The solver's export: ``({node name: {attribute: flat list, 'indices': flat
    list}}, asset extras)``.

    Nodes carry no transforms in the solver's export (positions are world, +y up).
    """
    with open(path, "rb") as f:
        blob = f.read()
    magic, _version, _total = struct.unpack_from("<III", blob, 0)
    if magic != GLB_MAGIC:
        raise ValueError(f"{path}: not a glTF binary")
    pos, doc, binary = 12, None, b""
    while pos < len(blob):
        length, kind = struct.unpack_from("<II", blob, pos)
        chunk = blob[pos + 8:pos + 8 + length]
        if kind == CHUNK_JSON:
            doc = json.loads(chunk)
        elif kind == CHUNK_BIN:
            binary = chunk
        pos += 8 + length
    views, accessors = doc.get("bufferViews", []), doc.get("accessors", [])

    def accessor(i):
        acc = accessors[i]
        view = views[acc["bufferView"]]
        fmt, size = _FMT[acc["componentType"]]
        n = acc["count"] * _NCOMP[acc["type"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride")
        ncomp = _NCOMP[acc["type"]]
        if stride and stride != size * ncomp:
            out = []
            for k in range(acc["count"]):
                out += struct.unpack_from(f"<{ncomp}{fmt}", binary, start + k * stride)
            return out
        return list(struct.unpack_from(f"<{n}{fmt}", binary, start))

    nodes = {}
    for node in doc.get("nodes", []):
        if "mesh" not in node:
            continue
        prim_data = {}
        for prim in doc["meshes"][node["mesh"]]["primitives"]:
            base = len(prim_data.get("POSITION", ())) // 3
            for key, i in prim["attributes"].items():
                prim_data.setdefault(key, []).extend(accessor(i))
            idx = accessor(prim["indices"])
            prim_data.setdefault("indices", []).extend(v + base for v in idx)
        nodes[node.get("name", "")] = prim_data
    return nodes, doc.get("asset", {}).get("extras", {})


def blender_to_yup(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Blender's Z-up to glTF's Y-up (what the solver's ``--sun`` and skies also use)."""
    return (x, z, -y)


def yup_to_blender(x: float, y: float, z: float) -> tuple[float, float, float]:
    return (x, -z, y)


def sun_angles(direction_yup) -> tuple[float, float]:
    """(azimuth, elevation) in degrees of a sun whose light travels along
    ``direction_yup`` (the solver's convention: elevation above the x-z plane,
    azimuth from -z towards +x)."""
    dx, dy, dz = (-c for c in direction_yup)            # towards the sun
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / n, dy / n, dz / n
    return math.degrees(math.atan2(dx, -dz)), math.degrees(math.asin(max(-1.0, min(1.0, dy))))
