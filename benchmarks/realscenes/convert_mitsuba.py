"""Convert a Mitsuba 0.5 scene (Bitterli's rendering resources) to one OBJ + MTL and a camera.

Bitterli's Mitsuba scenes ("The Wooden Staircase", "The Grey & White Room", ...: CC-BY 3.0,
https://benedikt-bitterli.me/resources/) are a ``scene.xml`` over many ``models/MeshNNN.obj``
files. This writes them as one ``scene.obj`` (one ``g`` per shape, named after its file) with
a ``scene.mtl`` of Lambertian materials, and ``camera.json`` / ``camera.args`` with the file's
own camera as our ``--camera-position --look-at --up --fov --width --height`` flags.

What a radiosity program can take of them, and how:

- diffuse / roughplastic / twosided / bumpmap: ``Kd`` from the ``reflectance`` or
  ``diffuseReflectance`` (a bitmap: its mean colour, linearised from sRGB);
- conductor / roughconductor: ``Kd`` = 0.5 x ``specularReflectance`` (no mirrors here);
- dielectric (glass panes, lamp glass): left out (a pane in a radiosity scene is opaque);
- mask (leaf cut-outs): their mean opacity times a leaf green;
- area emitters: ``Ke`` = their radiance; ``--emit MATERIAL=R`` makes every shape of that
  material emit radiance R (the Grey & White Room's two wall sconces are lamp shades of the
  material ``Transluscent`` lit, in the Mitsuba file, only by a sky through the windows);
- ``envmap`` emitters: left out (say so).

Usage::

    python benchmarks/realscenes/convert_mitsuba.py SCENE_DIR OUT_DIR [--emit Transluscent=20]

Scene units: the files are in metres.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def _floats(text: str) -> np.ndarray:
    return np.array([float(t) for t in text.replace(",", " ").split()], dtype=float)


def _matrix(node: ET.Element | None) -> np.ndarray:
    if node is None:
        return np.eye(4)
    t = node.find("transform")
    if t is None:
        return np.eye(4)
    m = t.find("matrix")
    if m is None:
        return np.eye(4)
    return _floats(m.get("value")).reshape(4, 4)


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _bitmap_mean(folder: Path, filename: str) -> np.ndarray:
    from PIL import Image

    path = folder / filename
    if not path.exists():
        return np.full(3, 0.5)
    image = Image.open(path).convert("RGB")
    image.thumbnail((256, 256))
    rgb = np.asarray(image, dtype=float) / 255.0
    return _srgb_to_linear(rgb).reshape(-1, 3).mean(axis=0)


def _spectrum(node: ET.Element, names: tuple[str, ...], folder: Path) -> np.ndarray | None:
    for child in node:
        if child.get("name") not in names:
            continue
        if child.tag == "rgb":
            v = _floats(child.get("value"))
            return v if v.size == 3 else np.full(3, v[0])
        if child.tag in ("float", "spectrum"):
            return np.full(3, float(child.get("value")))
        if child.tag == "texture":
            fn = child.find("string[@name='filename']")
            if fn is not None:
                return _bitmap_mean(folder, fn.get("value"))
    return None


def _material(bsdf: ET.Element, folder: Path) -> tuple[np.ndarray | None, str]:
    """(Kd or None to drop the shape, why) for one Mitsuba BSDF element."""
    kind = bsdf.get("type")
    if kind in ("twosided", "bumpmap"):
        inner = bsdf.find("bsdf")
        return _material(inner, folder) if inner is not None else (np.full(3, 0.5), kind)
    if kind == "dielectric" or kind == "roughdielectric" or kind == "thindielectric":
        return None, "glass left out"
    if kind in ("conductor", "roughconductor"):
        s = _spectrum(bsdf, ("specularReflectance",), folder)
        return 0.5 * (s if s is not None else np.ones(3)), "metal as 0.5 x its specular colour"
    if kind == "mask":
        inner = bsdf.find("bsdf")
        rho = _material(inner, folder)[0] if inner is not None else np.array([0.1, 0.25, 0.05])
        opacity = _spectrum(bsdf, ("opacity",), folder)
        if rho is None:
            rho = np.array([0.1, 0.25, 0.05])
        return rho * (opacity.mean() if opacity is not None else 1.0), "cut-out as mean opacity"
    rho = _spectrum(bsdf, ("reflectance", "diffuseReflectance"), folder)
    return (rho if rho is not None else np.full(3, 0.5)), kind


def _read_obj(path: Path) -> tuple[np.ndarray, list[list[int]]]:
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(t) for t in line.split()[1:4]])
            elif line.startswith("f "):
                idx = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                faces.append(idx)
    return np.array(verts, dtype=float).reshape(-1, 3), faces


def _rectangle() -> tuple[np.ndarray, list[list[int]]]:
    return np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float), [[0, 1, 2, 3]]


def convert(scene_dir: Path, out_dir: Path, emit: dict[str, float]) -> dict:
    root = ET.parse(scene_dir / "scene.xml").getroot()
    materials: dict[str, tuple[np.ndarray | None, str]] = {}
    for bsdf in root.findall("bsdf"):
        materials[bsdf.get("id")] = _material(bsdf, scene_dir)
    # a bumpmap wraps the twosided that carries the id
    for bsdf in root.iter("bsdf"):
        if bsdf.get("id") and bsdf.get("id") not in materials:
            materials[bsdf.get("id")] = _material(bsdf, scene_dir)

    out_dir.mkdir(parents=True, exist_ok=True)
    used: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    notes: list[str] = []
    n_faces = 0
    offset = 0
    with open(out_dir / "scene.obj", "w") as obj:
        obj.write("# converted by benchmarks/realscenes/convert_mitsuba.py\nmtllib scene.mtl\n")
        for k, shape in enumerate(root.findall("shape")):
            kind = shape.get("type")
            if kind == "obj":
                fn = shape.find("string[@name='filename']").get("value")
                verts, faces = _read_obj(scene_dir / fn)
                name = Path(fn).stem
            elif kind == "rectangle":
                verts, faces = _rectangle()
                name = f"rectangle{k}"
            else:
                notes.append(f"shape {k} of type {kind} left out")
                continue
            m = _matrix(shape)
            verts = verts @ m[:3, :3].T + m[:3, 3]
            ref = shape.find("ref")
            emitter = shape.find("emitter")
            if ref is not None:
                mat_name = ref.get("id")
                rho, why = materials.get(mat_name, (np.full(3, 0.5), "unknown"))
            else:
                inner = shape.find("bsdf")
                mat_name = f"shape{k}"
                rho, why = _material(inner, scene_dir) if inner is not None else (np.full(3, 0.5), "none")
            ke = np.zeros(3)
            if emitter is not None and emitter.get("type") == "area":
                r = _spectrum(emitter, ("radiance",), scene_dir)
                ke = r if r is not None else np.ones(3)
                mat_name = f"{mat_name}_emitter{k}"
                rho = np.zeros(3) if rho is None else rho
            if mat_name in emit:
                ke = np.full(3, emit[mat_name])
                rho = np.full(3, 0.5) if rho is None else rho
            if rho is None:
                notes.append(f"{name} ({mat_name}): {why}")
                continue
            used[mat_name] = (np.clip(rho, 0.0, 0.95), ke)
            obj.write(f"g {name}\nusemtl {mat_name}\n")
            for v in verts:
                obj.write(f"v {v[0]:.6g} {v[1]:.6g} {v[2]:.6g}\n")
            for f in faces:
                obj.write("f " + " ".join(str(offset + i + 1) for i in f) + "\n")
            offset += len(verts)
            n_faces += len(faces)
    for e in root.findall("emitter"):
        notes.append(f"emitter of type {e.get('type')} left out")
    with open(out_dir / "scene.mtl", "w") as mtl:
        for name, (rho, ke) in used.items():
            mtl.write(f"newmtl {name}\nKd {rho[0]:.6g} {rho[1]:.6g} {rho[2]:.6g}\n")
            if np.any(ke > 0):
                mtl.write(f"Ke {ke[0]:.6g} {ke[1]:.6g} {ke[2]:.6g}\n")
            mtl.write("\n")

    sensor = root.find("sensor")
    m = _matrix(sensor)
    pos = m[:3, 3]
    look = pos + m[:3, :3] @ np.array([0.0, 0.0, 1.0])
    up = m[:3, :3] @ np.array([0.0, 1.0, 0.0])
    film = sensor.find("film")
    width = int(film.find("integer[@name='width']").get("value"))
    height = int(film.find("integer[@name='height']").get("value"))
    fov = float(sensor.find("float[@name='fov']").get("value"))
    axis_node = sensor.find("string[@name='fovAxis']")
    axis = axis_node.get("value") if axis_node is not None else "x"
    if axis == "x":
        vfov = math.degrees(2 * math.atan(math.tan(math.radians(fov) / 2) * height / width))
    else:
        vfov = fov
    # keep the picture small enough for the benchmark, the aspect the file's
    scale = 640 / max(width, height)
    camera = {
        "position": pos.round(6).tolist(),
        "look_at": look.round(6).tolist(),
        "up": up.round(6).tolist(),
        "fov": round(vfov, 4),
        "width": int(round(width * scale)),
        "height": int(round(height * scale)),
    }
    args = (
        f"--camera-position {','.join(map(str, camera['position']))} "
        f"--look-at {','.join(map(str, camera['look_at']))} "
        f"--up {','.join(map(str, camera['up']))} --fov {camera['fov']} "
        f"--width {camera['width']} --height {camera['height']}"
    )
    (out_dir / "camera.json").write_text(json.dumps(camera, indent=1) + "\n")
    (out_dir / "camera.args").write_text(args + "\n")
    summary = {"faces": n_faces, "materials": len(used), "notes": notes, "camera": camera}
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene_dir", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--emit", action="append", default=[], help="MATERIAL=RADIANCE")
    a = p.parse_args(argv)
    emit = {}
    for item in a.emit:
        name, _, value = item.partition("=")
        emit[name] = float(value)
    s = convert(a.scene_dir, a.out_dir, emit)
    print(f"{s['faces']} faces, {s['materials']} materials -> {a.out_dir / 'scene.obj'}")
    for n in s["notes"]:
        print("  " + n)
    print("camera:", (a.out_dir / "camera.args").read_text().strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
