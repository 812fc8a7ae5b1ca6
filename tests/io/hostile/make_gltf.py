"""Writes the hostile glTF/GLB files of this folder (run from the repository root:
``python tests/io/hostile/make_gltf.py``); test_gltf_read.py loads each one."""

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from test_gltf_read import Gltf, _bufferless, _chain


def square():
    g = Gltf()
    g.square_node()
    return g, g.finish()


def with_uri(uri, byte_length=None):
    _, doc = square()
    doc["buffers"][0]["uri"] = uri
    if byte_length is not None:
        doc["buffers"][0]["byteLength"] = byte_length
    return doc


def main():
    files = {
        "gltf_uri_parent.gltf": with_uri("../../../../../../../../etc/passwd", 48),
        "gltf_uri_absolute.gltf": with_uri("/etc/passwd", 48),
        "gltf_uri_percent.gltf": with_uri("%2e%2e/%2E%2E/%2e%2e%2f%2e%2e/etc/passwd", 48),
        "gltf_uri_dev_zero.gltf": with_uri("/dev/zero", 1 << 30),
        "gltf_uri_file_scheme.gltf": with_uri("file:///etc/passwd", 48),
        "gltf_uri_short.gltf": with_uri("gltf_short.bin", 1 << 20),
        "gltf_count_bomb.gltf": _bufferless(3 * 10 ** 8),
        "gltf_twice_child.gltf": _chain(40, extra_child=True),
    }
    doc = with_uri("gltf_short.bin", 1 << 20)
    doc["buffers"][0]["uri"] = square()[1]["buffers"][0]["uri"]
    doc["buffers"][0]["byteLength"] = len(square()[0].data)
    doc["images"] = [{"uri": "../../../etc/passwd"}]
    files["gltf_image_outside.gltf"] = doc
    two = square()[1]
    two["nodes"] += [{"children": [0]}, {"children": [0]}]
    two["scenes"][0]["nodes"] = [1, 2]
    files["gltf_two_parents.gltf"] = two
    cyc = square()[1]
    cyc["nodes"] += [{"children": [2]}, {"children": [1]}]
    del cyc["scenes"], cyc["scene"]
    files["gltf_cycle.gltf"] = cyc
    for name, doc in files.items():
        (HERE / name).write_text(json.dumps(doc, separators=(",", ":")))
    (HERE / "gltf_short.bin").write_bytes(b"\0" * 16)
    g = Gltf()
    g.square_node()
    g.doc["accessors"].append({"componentType": 5125, "count": 10 ** 9, "type": "SCALAR"})
    g.doc["meshes"][0]["primitives"][0]["indices"] = len(g.doc["accessors"]) - 1
    (HERE / "gltf_count_bomb.glb").write_bytes(g.glb())


if __name__ == "__main__":
    main()
