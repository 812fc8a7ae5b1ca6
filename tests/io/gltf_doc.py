"""A builder of small glTF documents for the tests (one embedded buffer; GLB too)."""

from __future__ import annotations

import base64
import copy
import json
import struct

import numpy as np

UNIT_SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
SQUARE_TRIS = np.array([0, 1, 2, 0, 2, 3])


class Gltf:
    """Builds small glTF documents with one embedded (data: URI) buffer."""

    def __init__(self):
        self.data = bytearray()
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}],
                    "nodes": [], "meshes": [], "materials": [], "accessors": [],
                    "bufferViews": [], "buffers": []}

    def view(self, raw: bytes, stride: int | None = None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if stride:
            view["byteStride"] = stride
        self.data += raw
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, component_type: int, kind: str, **extra) -> int:
        array = np.asarray(array)
        view = self.view(array.tobytes())
        count = len(array) if kind != "SCALAR" else array.size
        self.doc["accessors"].append({"bufferView": view, "componentType": component_type,
                                      "count": count, "type": kind, **extra})
        return len(self.doc["accessors"]) - 1

    def material(self, name="grey", base=(0.5, 0.5, 0.5), emissive=None, strength=None) -> int:
        mat = {"name": name, "pbrMetallicRoughness": {"baseColorFactor": [*base, 1.0]}}
        if emissive is not None:
            mat["emissiveFactor"] = list(emissive)
        if strength is not None:
            mat["extensions"] = {"KHR_materials_emissive_strength":
                                 {"emissiveStrength": strength}}
        self.doc["materials"].append(mat)
        return len(self.doc["materials"]) - 1

    def primitive(self, positions=UNIT_SQUARE, indices=SQUARE_TRIS, material=0, mode=4,
                  index_dtype="<u4") -> dict:
        prim = {"attributes": {"POSITION": self.accessor(
            np.asarray(positions, "<f4"), 5126, "VEC3")}, "mode": mode}
        if indices is not None:
            ctype = {"<u1": 5121, "<u2": 5123, "<u4": 5125}[index_dtype]
            prim["indices"] = self.accessor(np.asarray(indices, index_dtype), ctype, "SCALAR")
        if material is not None:
            prim["material"] = material
        return prim

    def mesh(self, *primitives, name=None) -> int:
        mesh = {"primitives": list(primitives)}
        if name:
            mesh["name"] = name
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def node(self, root=True, **fields) -> int:
        self.doc["nodes"].append(fields)
        index = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(index)
        return index

    def square_node(self, name="square", **fields) -> int:
        if not self.doc["materials"]:
            self.material()
        return self.node(name=name, mesh=self.mesh(self.primitive()), **fields)

    def finish(self) -> dict:
        doc = copy.deepcopy(self.doc)
        uri = "data:application/octet-stream;base64," + base64.b64encode(self.data).decode()
        doc["buffers"] = [{"byteLength": len(self.data), "uri": uri}]
        return doc

    def glb(self) -> bytes:
        doc = copy.deepcopy(self.doc)
        doc["buffers"] = [{"byteLength": len(self.data)}]
        js = json.dumps(doc).encode()
        js += b" " * (-len(js) % 4)
        binary = bytes(self.data) + b"\0" * (-len(self.data) % 4)
        body = (struct.pack("<II", len(js), 0x4E4F534A) + js
                + struct.pack("<II", len(binary), 0x004E4942) + binary)
        return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body
