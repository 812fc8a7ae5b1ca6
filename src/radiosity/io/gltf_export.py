"""glTF 2.0 export of a lit mesh: ``.glb`` (binary) or ``.gltf`` (JSON).

The radiosity solution is view-independent, so the lit scene can be looked at
in any glTF viewer (the built-in one: ``radiosity view``, Blender, three.js
editors, ...). What is written:

- One node per surface, named after it, with a mesh of the same name holding
  one triangle primitive (mode 4). Quads are split into the two triangles
  ``(a, b, c)`` and ``(a, c, d)``, which keeps the counter-clockwise winding,
  so glTF's back-face culling shows each surface from its front only (the
  radiosity scene's surfaces are one-sided). A surface without cells gets no
  node. Nodes carry no transform: positions are in scene units.
- ``POSITION``: VEC3 float32 with ``min`` / ``max``, one vertex per vertex
  that the surface's cells use.
- ``COLOR_0``: VEC3 float32, the *linear* display colour: radiance
  (W sr^-1 m^-2 per channel) times ``2 ** exposure``, clipped to 1, as glTF
  requires float colours to lie in [0, 1] (the validator reports larger values
  as errors). That is what a screen shows anyway; pick ``exposure`` so that the
  surfaces of interest stay below 1 (an emitter is usually clipped to white).
- ``_RADIANCE``: VEC3 float32, the unclipped linear radiance, without the
  exposure (an application-specific attribute: glTF allows names starting with
  ``_``, and other viewers ignore it). The built-in viewer draws from it, so
  its exposure control has the full range; ``asset.extras.radiosity`` records
  the ``exposure`` the file was written with and this attribute's name.
- ``indices``: SCALAR uint16 where a surface has at most 65535 vertices
  (65535 itself is kept clear, as it is the strip-restart value), else uint32.
- One material, ``radiosity-unlit``: ``KHR_materials_unlit`` (in
  ``extensionsUsed``, not ``extensionsRequired``: a viewer without it falls
  back to a plain rough dielectric), ``baseColorFactor`` [1, 1, 1, 1],
  ``metallicFactor`` 0, ``roughnessFactor`` 1, so that the colour shown is
  exactly ``COLOR_0`` and is not lit a second time.
- ``asset``: ``version`` "2.0", ``generator`` "radiosity".

``.gltf`` files are self-contained: the buffer is embedded as a base64
``data:`` URI (a third larger than the ``.glb``, but one file to move around,
and the only kind of ``.gltf`` the built-in viewer can show, since it serves
one file). Every file is written atomically (:mod:`radiosity.io.atomic`).

Reading the file back: :func:`radiosity.io.gltf.load_gltf` refuses it as it
stands, since it reads ``baseColorFactor`` as a diffuse reflectance and 1 is not
a valid one (the radiosity equation would not converge); the export is a lit
display mesh and carries no reflectances. With the material swapped for a
valid one, :func:`radiosity.io.gltf.parse_gltf` gives back the same surface
names and geometry, to float32 rounding (``tests/test_gltf_export.py``).

Lightmaps
---------
With ``lightmap`` (a :class:`radiosity.shading.lightmap.Lightmap`, from
:func:`~radiosity.shading.lightmap.bake_lightmap`) the geometry passed in must
be the lightmap's own (``lightmap.vertices``, ``lightmap.cells``,
``lightmap.vertex_radiance``, ``lightmap.cell_surface``; xatlas splits
vertices at chart seams, so it differs from the display mesh), and then:

- each primitive has ``TEXCOORD_0`` (VEC2 float32, ``lightmap.uv``) and no
  ``COLOR_0``, so that a standard viewer shows the texture alone;
  ``_RADIANCE`` stays (the Gouraud radiance at the vertices);
- the one material is ``radiosity-lightmap``: ``KHR_materials_unlit``,
  ``baseColorFactor`` [1, 1, 1, 1] and ``baseColorTexture`` 0;
- the texture is the atlas as an 8-bit sRGB PNG holding the display value
  ``min(L * 2 ** exposure, 1)`` (clamp, then the sRGB curve, ordered dither:
  the same pixels as :func:`~radiosity.shading.lightmap.write_lightmap_images`
  writes at that exposure), stored in a bufferView of the binary buffer (in a
  ``.glb`` the BIN chunk, in a ``.gltf`` the embedded ``data:`` buffer), with
  a sampler ``LINEAR`` / ``LINEAR`` (no mipmaps: a mip level would average
  texels of neighbouring charts) and ``CLAMP_TO_EDGE``;
- ``asset.extras.radiosity.lightmap`` records the atlas size, the texels per
  scene unit and the encoding.

The built-in viewer draws such a primitive from the texture (``viewer.js``:
``loadLightmap``), and its exposure control then scales the clamped texture.
"""

from __future__ import annotations

import base64
import json
import math
import struct
from pathlib import Path

import numpy as np

from ..errors import RadiosityError
from .atomic import atomic_write_bytes

__all__ = ["write_gltf", "write_result_gltf", "gltf_document", "check_export_path",
           "EXPORT_FORMATS",
           "UNLIT_MATERIAL", "LIGHTMAP_MATERIAL", "RADIANCE_ATTRIBUTE"]

EXPORT_FORMATS = (".glb", ".gltf")
UNLIT_MATERIAL = "radiosity-unlit"
LIGHTMAP_MATERIAL = "radiosity-lightmap"
RADIANCE_ATTRIBUTE = "_RADIANCE"

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _CLAMP_TO_EDGE = 9729, 33071
_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_UINT16_MAX_VERTICES = 65535      # indices 0..65534; 65535 is the restart value


def _check_inputs(vertices, cells, vertex_radiance, cell_surface, surface_names):
    try:
        vertices = np.asarray(vertices, dtype=np.float64)
        cells = np.asarray(cells)
        radiance = np.asarray(vertex_radiance, dtype=np.float64)
        cell_surface = np.asarray(cell_surface)
    except (TypeError, ValueError) as exc:
        raise RadiosityError(f"glTF export: inputs are not numeric arrays ({exc})") from None
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise RadiosityError(f"glTF export: vertices must have shape (W, 3), got {vertices.shape}")
    n_vertices = len(vertices)
    if radiance.shape != (n_vertices, 3):
        raise RadiosityError(f"glTF export: vertex_radiance must have shape ({n_vertices}, 3) "
                             f"like the vertices, got {radiance.shape}")
    if cells.ndim != 2 or cells.shape[1] != 4 or not (
            cells.size == 0 or np.issubdtype(cells.dtype, np.integer)):
        raise RadiosityError(f"glTF export: cells must be an (N, 4) integer array, got "
                             f"shape {cells.shape} of {cells.dtype}")
    cells = cells.astype(np.int64)
    if cell_surface.shape != (len(cells),) or not (
            cell_surface.size == 0 or np.issubdtype(cell_surface.dtype, np.integer)):
        raise RadiosityError(f"glTF export: cell_surface must be ({len(cells)},) integers, "
                             f"got shape {cell_surface.shape}")
    cell_surface = cell_surface.astype(np.int64)
    names = [str(n) for n in surface_names]
    if len(set(names)) != len(names):
        raise RadiosityError("glTF export: surface names must be unique")
    if len(cells) == 0:
        raise RadiosityError("glTF export: there are no cells to write")
    if cells[:, :3].min() < 0 or cells.max() >= n_vertices or cells[:, 3].min() < -1:
        raise RadiosityError(f"glTF export: a cell refers to a vertex out of range "
                             f"(there are {n_vertices} vertices)")
    if cell_surface.min() < 0 or cell_surface.max() >= len(names):
        raise RadiosityError(f"glTF export: cell_surface refers to a surface out of range "
                             f"(there are {len(names)} surface names)")
    if not np.all(np.isfinite(vertices)):
        raise RadiosityError("glTF export: vertex positions are NaN or infinite")
    if not np.all(np.isfinite(radiance)):
        raise RadiosityError("glTF export: vertex radiance is NaN or infinite")
    if np.any(radiance < 0):
        raise RadiosityError("glTF export: vertex radiance is negative")
    f32 = np.finfo(np.float32).max
    if np.abs(vertices).max() > f32:
        raise RadiosityError("glTF export: vertex positions overflow 32-bit floats")
    return vertices, cells, radiance, cell_surface, names


def _triangles(cells: np.ndarray) -> np.ndarray:
    """(T, 3) triangles of tri/quad cells: quad abcd -> abc, acd (same winding)."""
    quad = cells[:, 3] >= 0
    first = cells[:, :3]
    second = cells[quad][:, [0, 2, 3]]
    # keep each quad's two triangles next to each other, in cell order
    order = np.concatenate([np.arange(len(cells)), np.flatnonzero(quad) + 0.5])
    return np.concatenate([first, second])[np.argsort(order, kind="stable")]


class _Buffer:
    """The one binary buffer, its bufferViews and accessors, each 4-byte aligned."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, array: np.ndarray, component_type: int, kind: str, target: int,
            minmax: bool = False) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        raw = np.ascontiguousarray(array).tobytes()
        self.views.append({"buffer": 0, "byteOffset": len(self.data),
                           "byteLength": len(raw), "target": target})
        self.data += raw
        accessor = {"bufferView": len(self.views) - 1, "componentType": component_type,
                    "count": int(len(array) if array.ndim > 1 else array.size), "type": kind}
        if minmax:
            accessor["min"] = [float(x) for x in array.min(axis=0)]
            accessor["max"] = [float(x) for x in array.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def add_bytes(self, raw: bytes) -> int:
        """A bufferView of raw bytes (an image): no target, no accessor."""
        self.data += b"\0" * (-len(self.data) % 4)
        self.views.append({"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)})
        self.data += raw
        return len(self.views) - 1


def _check_lightmap(lightmap, n_vertices: int):
    """(uv float32 (W, 2), image float32 (H, W, 3)) of a Lightmap, or a one-line error."""
    uv = getattr(lightmap, "uv", None)
    image = getattr(lightmap, "image", None)
    if uv is None or image is None:
        raise RadiosityError("glTF export: lightmap must be a Lightmap from "
                             "radiosity.shading.lightmap.bake_lightmap (or None), got "
                             f"{type(lightmap).__name__}")
    uv = np.asarray(uv, dtype=np.float64)
    image = np.asarray(image, dtype=np.float32)
    if uv.shape != (n_vertices, 2):
        raise RadiosityError(f"glTF export: lightmap.uv has shape {uv.shape} but there are "
                             f"{n_vertices} vertices: pass the lightmap's own vertices, cells, "
                             "vertex_radiance and cell_surface")
    if not np.all(np.isfinite(uv)) or uv.min(initial=0.0) < -1e-6 or uv.max(initial=0.0) > 1 + 1e-6:
        raise RadiosityError("glTF export: lightmap UVs must lie in [0, 1]")
    if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
        raise RadiosityError(f"glTF export: lightmap.image must have shape (H, W, 3), "
                             f"got {image.shape}")
    if not np.all(np.isfinite(image)):
        raise RadiosityError("glTF export: lightmap image is NaN or infinite")
    if np.any(image < 0):
        raise RadiosityError("glTF export: lightmap image is negative")
    return np.clip(uv, 0.0, 1.0).astype(np.float32), image


def _png_bytes(image: np.ndarray, exposure: float) -> bytes:
    """The atlas as an 8-bit sRGB PNG of ``min(L * 2**exposure, 1)`` (as write_image)."""
    import io

    from PIL import Image

    from ..raster.tonemap import to_srgb8
    out = io.BytesIO()
    Image.fromarray(to_srgb8(image, exposure, "clamp")).save(out, format="PNG")
    return out.getvalue()


def gltf_document(vertices, cells, vertex_radiance, cell_surface, surface_names, *,
                  exposure: float = 0.0, lightmap=None) -> tuple[dict, bytes]:
    """The glTF JSON (without ``buffers[0].uri``) and the binary buffer.

    Same parameters as :func:`write_gltf`; this is the part that touches no
    file, for callers that want to embed or stream the result.
    """
    try:
        exposure = float(exposure)
    except (TypeError, ValueError):
        raise RadiosityError(f"glTF export: exposure must be a number, got {exposure!r}") \
            from None
    if not math.isfinite(exposure):
        raise RadiosityError(f"glTF export: exposure {exposure} is not finite")
    vertices, cells, radiance, cell_surface, names = _check_inputs(
        vertices, cells, vertex_radiance, cell_surface, surface_names)
    if np.abs(radiance).max() > np.finfo(np.float32).max:
        raise RadiosityError("glTF export: vertex radiance overflows 32-bit floats")
    uv = image = None
    if lightmap is not None:
        uv, image = _check_lightmap(lightmap, len(vertices))
    # glTF requires float COLOR_0 in [0, 1]: the display value at this exposure,
    # clipped as a screen clips it; _RADIANCE keeps the unclipped radiance.
    with np.errstate(over="ignore"):
        colours = np.minimum(radiance * 2.0 ** exposure, 1.0).astype(np.float32)
    hdr = radiance.astype(np.float32)

    buf = _Buffer()
    nodes, meshes = [], []
    for s, name in enumerate(names):
        sel = cell_surface == s
        if not np.any(sel):
            continue
        tris = _triangles(cells[sel])
        used, local = np.unique(tris, return_inverse=True)
        local = local.reshape(tris.shape)
        positions = vertices[used].astype(np.float32)
        pos = buf.add(positions, _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True)
        if uv is None:
            attributes = {"POSITION": pos,
                          "COLOR_0": buf.add(colours[used], _FLOAT, "VEC3", _ARRAY_BUFFER)}
        else:
            attributes = {"POSITION": pos,
                          "TEXCOORD_0": buf.add(uv[used], _FLOAT, "VEC2", _ARRAY_BUFFER)}
        attributes[RADIANCE_ATTRIBUTE] = buf.add(hdr[used], _FLOAT, "VEC3", _ARRAY_BUFFER)
        if len(used) <= _UINT16_MAX_VERTICES:
            idx = buf.add(local.reshape(-1).astype("<u2"), _USHORT, "SCALAR",
                          _ELEMENT_ARRAY_BUFFER)
        else:
            idx = buf.add(local.reshape(-1).astype("<u4"), _UINT, "SCALAR",
                          _ELEMENT_ARRAY_BUFFER)
        meshes.append({"name": name, "primitives": [{
            "attributes": attributes, "indices": idx, "material": 0, "mode": 4}]})
        nodes.append({"name": name, "mesh": len(meshes) - 1})
    image_view = buf.add_bytes(_png_bytes(image, exposure)) if image is not None else None
    buf.data += b"\0" * (-len(buf.data) % 4)

    material = {
        "name": UNLIT_MATERIAL,
        "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                                 "metallicFactor": 0.0, "roughnessFactor": 1.0},
        "extensions": {"KHR_materials_unlit": {}},
    }
    if image_view is not None:
        material["name"] = LIGHTMAP_MATERIAL
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    doc = {
        "asset": {"version": "2.0", "generator": "radiosity"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"name": "radiosity", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [material],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": len(buf.data)}],
    }
    if image_view is not None:
        doc["samplers"] = [{"magFilter": _LINEAR, "minFilter": _LINEAR,
                            "wrapS": _CLAMP_TO_EDGE, "wrapT": _CLAMP_TO_EDGE}]
        doc["images"] = [{"name": "lightmap", "bufferView": image_view, "mimeType": "image/png"}]
        doc["textures"] = [{"name": "lightmap", "sampler": 0, "source": 0}]
    extras = {"exposure": exposure, "radiance_attribute": RADIANCE_ATTRIBUTE}
    if image_view is not None:
        tpu = getattr(lightmap, "texels_per_unit", None)
        extras["lightmap"] = {
            "texture": 0, "width": int(image.shape[1]), "height": int(image.shape[0]),
            "texels_per_unit": float(tpu) if tpu is not None else None,
            "encoding": "sRGB 8-bit of min(radiance * 2**exposure, 1)"}
    doc["asset"]["extras"] = {"radiosity": extras}
    return doc, bytes(buf.data)


def _glb(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)              # JSON chunk padded with spaces
    binary += b"\0" * (-len(binary) % 4)
    length = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", _GLB_MAGIC, 2, length),
                     struct.pack("<II", len(text), _CHUNK_JSON), text,
                     struct.pack("<II", len(binary), _CHUNK_BIN), binary])


def check_export_path(path) -> Path:
    """``path`` as a Path if it names a format :func:`write_gltf` writes, else one-line error.

    Lets a caller refuse a bad ``--export`` before a long solve.
    """
    path = Path(path)
    if path.suffix.lower() not in EXPORT_FORMATS:
        raise RadiosityError(f"{path}: unsupported export type '{path.suffix or '(none)'}' "
                             "(use .glb or .gltf)")
    return path


def write_gltf(path, vertices, cells, vertex_radiance, cell_surface, surface_names, *,
               exposure: float = 0.0, lightmap=None) -> Path:
    """Write a lit mesh as ``.glb`` or self-contained ``.gltf``, chosen by extension.

    Parameters
    ----------
    path : str or Path
        Ends in ``.glb`` (binary container) or ``.gltf`` (JSON with the buffer
        embedded as a base64 ``data:`` URI); case does not matter.
    vertices : (W, 3) float
        Positions in scene units.
    cells : (N, 4) int
        Quads, or triangles with ``-1`` last, into ``vertices``,
        counter-clockwise seen from the front.
    vertex_radiance : (W, 3) float
        Linear outgoing radiance L = B / pi at each vertex, >= 0.
    cell_surface : (N,) int
        Each cell's surface, an index into ``surface_names``.
    surface_names : list of str
        Unique; each surface with cells becomes a node and a mesh of this name.
    exposure : float, default 0
        Stops: ``COLOR_0`` (or the lightmap texture) is
        ``min(radiance * 2 ** exposure, 1)``; ``_RADIANCE`` is
        ``vertex_radiance`` whatever the exposure.
    lightmap : Lightmap, optional
        A baked lightmap (:func:`radiosity.shading.lightmap.bake_lightmap`):
        write ``TEXCOORD_0`` and the atlas as the base colour texture instead
        of ``COLOR_0``. The other arrays must then be the lightmap's own
        (``vertices``, ``cells``, ``vertex_radiance``, ``cell_surface``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RadiosityError
        One line: an unsupported extension, inconsistent arrays, NaN, negative
        radiance, a lightmap that does not fit the vertices, or a file that
        cannot be written.
    """
    path = check_export_path(path)
    ext = path.suffix.lower()
    doc, binary = gltf_document(vertices, cells, vertex_radiance, cell_surface, surface_names,
                                exposure=exposure, lightmap=lightmap)
    if ext == ".glb":
        data = _glb(doc, binary)
    else:
        doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                    + base64.b64encode(binary).decode("ascii"))
        data = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
    atomic_write_bytes(path, data)
    return path


def write_result_gltf(path, result, *, interpolation: str = "gouraud",
                      crease_angle_deg: float = 30.0, exposure: float = 0.0,
                      lightmap=None) -> Path:
    """Export a solved :class:`radiosity.pipeline.Result` (radiance L = B / pi).

    ``gouraud`` (default) averages element radiance to the vertices, split at
    creases (:func:`radiosity.shading.vertex_radiosity`), as the renderer
    interpolates it; ``flat`` gives every element its own corners, so each
    shows its own constant radiance.

    With ``lightmap`` (baked from this result by
    :func:`radiosity.shading.lightmap.bake_lightmap`) the file carries the
    lightmap's geometry, UVs and texture; ``interpolation`` and
    ``crease_angle_deg`` are then not used (the bake has its own).
    """
    mesh = result.mesh
    if lightmap is not None:
        for name in ("vertices", "cells", "vertex_radiance", "cell_surface"):
            if not hasattr(lightmap, name):
                raise RadiosityError("glTF export: lightmap must be a Lightmap from "
                                     "radiosity.shading.lightmap.bake_lightmap (or None)")
        return write_gltf(path, lightmap.vertices, lightmap.cells, lightmap.vertex_radiance,
                          lightmap.cell_surface, mesh.surface_names, exposure=exposure,
                          lightmap=lightmap)
    element_radiance = np.asarray(result.element_radiance)
    if interpolation == "gouraud":
        from ..shading import vertex_radiosity
        verts, cells, values = vertex_radiosity(mesh, element_radiance,
                                                crease_angle_deg=crease_angle_deg)
    elif interpolation == "flat":
        cells = np.asarray(mesh.elements)
        corner = cells >= 0
        verts = mesh.vertices[cells[corner]]
        values = np.repeat(element_radiance, corner.sum(axis=1), axis=0)
        new = np.full(cells.shape, -1, dtype=np.int64)
        new[corner] = np.arange(int(corner.sum()))
        cells = new
    else:
        raise RadiosityError(f"unknown interpolation '{interpolation}' (use flat, gouraud)")
    return write_gltf(path, verts, cells, values, mesh.element_surface, mesh.surface_names,
                      exposure=exposure)
