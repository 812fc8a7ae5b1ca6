"""Write the built-in Cornell box as OBJ + MTL, glTF (+ .bin) and GLB.

Run from anywhere: ``python tests/data/make_cornell_files.py``. The outputs
sit beside this script and are committed; the loader tests check that each
file loads back to the same surfaces, areas and materials as
:func:`radiosity.io.builtin.cornell_box`.

glTF positions are 32-bit floats, which would round coordinates such as
552.8 mm. The box's coordinates are whole tenths of a millimetre, so the
geometry is stored in tenths (integers, exact in float32) under a parent node
scaled by 0.1, and loads back to float64 rounding.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

import numpy as np

from radiosity.io.builtin import cornell_box

HERE = Path(__file__).resolve().parent
STEM = "cornell_box"
QUANTUM = 0.1  # mm; every Cornell box coordinate is a whole multiple of it


def _num(x: float) -> str:
    """Shortest text that reads back as the same float64 (17.0 -> '17')."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _nums(values) -> str:
    return " ".join(_num(v) for v in values)


def write_obj(scene, folder: Path) -> None:
    mtl = [f"# {scene.name}: materials of the built-in scene, written by {Path(__file__).name}"]
    for m in scene.materials.values():
        mtl.append(f"\nnewmtl {m.name}")
        mtl.append(f"Kd {_nums(m.diffuse)}")
        if m.is_emitter:
            mtl.append(f"Ke {_nums(m.emission)}")
        if np.any(m.specular > 0):
            mtl.append(f"Ks {_nums(m.specular)}")
        if m.shininess:
            mtl.append(f"Ns {_num(m.shininess)}")
        if m.illum is not None:
            mtl.append(f"illum {m.illum}")
    (folder / f"{STEM}.mtl").write_text("\n".join(mtl) + "\n", encoding="utf-8")

    obj = [f"# {scene.name}: the built-in scene in millimetres, y up, "
           f"written by {Path(__file__).name}", f"mtllib {STEM}.mtl"]
    base = 1
    for s in scene.surfaces:
        obj.append(f"\no {s.name}")
        obj.append(f"usemtl {s.material}")
        obj.extend(f"v {_nums(v)}" for v in s.vertices)
        for k in range(s.n_faces):
            corners = s.face_vertices[s.face_offsets[k]:s.face_offsets[k + 1]] + base
            obj.append("f " + " ".join(str(c) for c in corners))
        base += len(s.vertices)
    (folder / f"{STEM}.obj").write_text("\n".join(obj) + "\n", encoding="utf-8")


def _fan(surface) -> np.ndarray:
    """Triangles of the surface's (convex, planar) polygons, winding kept."""
    tris = []
    for k in range(surface.n_faces):
        f = surface.face_vertices[surface.face_offsets[k]:surface.face_offsets[k + 1]]
        tris.extend((f[0], f[i], f[i + 1]) for i in range(1, len(f) - 1))
    return np.asarray(tris, dtype=np.uint16)


def _pad(data: bytes, fill: bytes) -> bytes:
    return data + fill * (-len(data) % 4)


def gltf_document(scene) -> tuple[dict, bytes]:
    """The glTF JSON (buffer 0 without a uri) and its binary buffer."""
    positions, indices = bytearray(), bytearray()
    doc = {
        "asset": {"version": "2.0", "generator": f"radiosity {Path(__file__).name}"},
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": [0, 1]}],
        "nodes": [
            {"name": STEM, "scale": [QUANTUM] * 3, "children": []},
        ],
        "meshes": [], "accessors": [], "materials": [], "cameras": [],
        "bufferViews": [], "buffers": [],
    }
    mat_index = {}
    for m in scene.materials.values():
        entry = {"name": m.name,
                 "pbrMetallicRoughness": {"baseColorFactor": [*map(float, m.diffuse), 1.0],
                                          "metallicFactor": 0.0, "roughnessFactor": 1.0}}
        if m.is_emitter:
            # emissiveFactor is limited to [0, 1]; the strength carries the scale
            peak = float(m.emission.max())
            entry["emissiveFactor"] = [float(e) / peak for e in m.emission]
            entry["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": peak}}
        mat_index[m.name] = len(doc["materials"])
        doc["materials"].append(entry)

    for s in scene.surfaces:
        tenths = np.round(s.vertices / QUANTUM)
        if not (np.all(np.abs(tenths) < 2 ** 24)
                and np.allclose(tenths * QUANTUM, s.vertices, rtol=0, atol=1e-9)):
            sys.exit(f"{s.name}: coordinates are not whole multiples of {QUANTUM}; "
                     "the glTF writer cannot store them exactly")
        pos = tenths.astype("<f4")
        tri = _fan(s).astype("<u2")
        doc["accessors"].append({
            "bufferView": 0, "byteOffset": len(positions), "componentType": 5126,
            "count": len(pos), "type": "VEC3",
            "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()})
        doc["accessors"].append({
            "bufferView": 1, "byteOffset": len(indices), "componentType": 5123,
            "count": tri.size, "type": "SCALAR"})
        positions += pos.tobytes()
        indices += tri.tobytes()
        indices += b"\0" * (-len(indices) % 4)
        doc["meshes"].append({"name": s.name, "primitives": [{
            "attributes": {"POSITION": len(doc["accessors"]) - 2},
            "indices": len(doc["accessors"]) - 1,
            "material": mat_index[s.material], "mode": 4}]})
        doc["nodes"][0]["children"].append(len(doc["nodes"]))
        doc["nodes"].append({"name": s.name, "mesh": len(doc["meshes"]) - 1})

    cam = scene.camera
    right, up, forward = cam.basis()
    # glTF cameras look down -Z with +Y up; columns are the camera axes in world space
    world = np.eye(4)
    world[:3, 0], world[:3, 1], world[:3, 2] = right, up, -forward
    world[:3, 3] = cam.position
    doc["cameras"].append({"name": "camera", "type": "perspective", "perspective": {
        "yfov": math.radians(cam.fov), "aspectRatio": cam.width / cam.height,
        "znear": 1.0, "zfar": 1e5}})
    doc["nodes"].insert(1, {"name": "camera", "camera": 0,
                            "matrix": world.T.reshape(-1).tolist()})
    # the camera node went in at index 1: shift the surface nodes' indices
    doc["nodes"][0]["children"] = [c + 1 for c in doc["nodes"][0]["children"]]

    binary = bytes(positions) + bytes(indices)
    doc["bufferViews"] = [
        {"buffer": 0, "byteOffset": 0, "byteLength": len(positions), "target": 34962},
        {"buffer": 0, "byteOffset": len(positions), "byteLength": len(indices),
         "target": 34963},
    ]
    doc["buffers"] = [{"byteLength": len(binary)}]
    return doc, binary


def write_gltf(scene, folder: Path) -> None:
    doc, binary = gltf_document(scene)
    doc["buffers"][0]["uri"] = f"{STEM}.bin"
    (folder / f"{STEM}.bin").write_bytes(binary)
    (folder / f"{STEM}.gltf").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")

    doc, binary = gltf_document(scene)
    json_chunk = _pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    bin_chunk = _pad(binary, b"\0")
    body = (struct.pack("<II", len(json_chunk), 0x4E4F534A) + json_chunk
            + struct.pack("<II", len(bin_chunk), 0x004E4942) + bin_chunk)
    (folder / f"{STEM}.glb").write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)


def main() -> None:
    scene = cornell_box()
    write_obj(scene, HERE)
    write_gltf(scene, HERE)
    print(f"wrote {STEM}.obj/.mtl/.gltf/.bin/.glb in {HERE}")


if __name__ == "__main__":
    main()
