"""glTF 2.0 reader and writer (``.gltf`` with external or ``data:`` buffers, and ``.glb``).

Parsed with json, struct and numpy only, to need no extra dependency.

What is read
------------
- The default scene (``scene``, else the first of ``scenes``, else every root
  node), its node hierarchy and node transforms (``matrix``, or ``translation``
  / ``rotation`` quaternion / ``scale``).
- Mesh primitives of mode 4 (triangles), 5 (strip) and 6 (fan), indexed or
  not. Modes 0 to 3 (points and lines) have no area: they are skipped with a
  warning. Any other mode is an error.
- Accessors of any component type, with ``byteOffset``, ``byteStride``,
  ``normalized`` (``KHR_mesh_quantization``) and sparse substitution.
  Indices must be unsigned bytes, shorts or ints.
- Materials: ``pbrMetallicRoughness.baseColorFactor`` RGB is the diffuse
  reflectance; ``emissiveFactor`` times ``KHR_materials_emissive_strength`` is
  the emitted radiance. A reflectance of 1 or more (also glTF's default of 1
  for a material without ``baseColorFactor``) is capped at
  :data:`radiosity.scene.MAX_REFLECTANCE` with one warning per material.
  ``doubleSided: true`` makes the material's surfaces two-sided
  (``Surface.two_sided``: lit on both sides, each with its own radiosity);
  false or absent, one-sided (the back is black).
  ``baseColorTexture`` (PNG or JPEG, sRGB, from a file beside the scene, a
  ``data:`` URI or a bufferView of the buffers, GLB's included) becomes
  ``Material.texture``, multiplied by ``baseColorFactor``; its ``texCoord``
  picks ``TEXCOORD_n`` (flipped to ``v`` up), ``KHR_texture_transform``
  (offset, rotation, scale, texCoord) is applied to them, samplers are taken
  as ``REPEAT``. A texture file that is missing or cannot be decoded warns
  and the material keeps its factor. ``emissiveTexture`` (sRGB) times the
  emitted radiance becomes ``Material.emission_texture``, on the same
  coordinates (a different ``texCoord`` or transform warns).
  ``metallicFactor`` and ``roughnessFactor`` split the base colour into the
  solve's diffuse reflectance and the view pass's specular colour and
  exponent (:func:`metal_rough`); a ``baseColorTexture`` scales the diffuse
  part only. ``NORMAL`` gives the view pass's shading normals (by the node's
  inverse transpose; zero ones: smoothed instead). Normal, occlusion and
  metallic-roughness textures are not used.
  ``KHR_materials_transmission`` (``transmissionFactor`` t)
  makes a thin glass pane of transmittance ``t * baseColorFactor`` and diffuse
  reflectance ``(1 - t) * baseColorFactor``; ``KHR_materials_ior`` gives its
  index of refraction (docs/glass.md). A primitive without a material gets a
  grey one (reflectance 0.5) with a warning, as glTF's default is white.
- The first perspective camera met in the node hierarchy becomes
  ``Scene.camera``: it looks down its node's -Z with +Y up, ``yfov`` is
  converted to degrees and the image is 256 pixels high, ``aspectRatio`` times
  that wide.
- ``KHR_lights_punctual`` lights, on every node that names one, become
  ``Scene.lights`` (:func:`radiosity.lights.light_from_gltf`): the light sits
  at the node's world origin and shines down its -Z; ``color`` times
  ``intensity`` is read with a unit factor, candela as W sr^-1 (point, spot)
  and lux as W m^-2 (directional), as emission is read as radiance; spot cone
  angles keep glTF's smooth falloff, and ``range`` its recommended window.

Surfaces
--------
One Surface per node and material: a node whose mesh has one material gives a
surface named after the node (else the mesh, else ``node<i>``); where the mesh
uses several materials the surfaces are named ``name.material``. Names are made
unique with ``_2``, ``_3``, ... suffixes. Triangles are kept in file order, and
reversed under a node whose world transform mirrors (negative determinant), as
the glTF spec asks, so the front is always the counter-clockwise side.

Files read, and limits
----------------------
Buffers come from ``data:`` URIs, the GLB binary chunk, or files named by a
relative URI, which must lie inside the glTF file's folder after percent-decoding
and resolving ``..`` and symbolic links (:mod:`radiosity.io.confine`);
``allow_outside_files=True`` (``--allow-outside-files``) lifts that for trusted
files. URIs with a scheme (``file:``, ``http:``) are refused. Only regular files
are opened (never a FIFO or a device), and exactly ``byteLength`` bytes are
read: a shorter file is refused. Images are read only as a material's
``baseColorTexture`` (at most 256 MiB of file, 8192 x 8192 pixels), and an
image URI leading outside the folder is refused whether used or not.

What the file's numbers make the reader allocate (accessors, also those
without a bufferView, sparse copies, the vertices and triangles of every mesh
instance) is counted before it is allocated, against 64 MiB plus 32 times the
bytes the file and its buffers hold. The node hierarchy must be disjoint trees
(one parent per node, no cycle) and is walked in linear time.

Every problem the file causes raises :class:`~radiosity.errors.SceneError` with
one line naming the file.

Writing
-------
:func:`write_gltf` writes a lit mesh: ``.glb`` (binary) or ``.gltf`` (JSON).

The radiosity solution is view-independent, so the lit scene can be looked at
in any glTF viewer (the built-in one: ``radiosity view``, Blender, three.js
editors, ...). What is written:

- One node per surface, named after it, with a mesh of the same name holding
  one triangle primitive (mode 4). Quads are split into the two triangles
  ``(a, b, c)`` and ``(a, c, d)``, which keeps the counter-clockwise winding,
  so glTF's back-face culling shows each surface from its front only (the
  radiosity scene's surfaces are one-sided; a two-sided one comes as two
  surfaces, ``name`` and ``name (back)``, back to back, so each side shows its
  own radiance). A surface without cells gets no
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

Reading the file back: the export is a lit display mesh and carries no
reflectances; :func:`radiosity.io.gltf.load_gltf` gives its unlit material the
grey reflectance 0.5 with a warning. With the material swapped for a
valid one, :func:`radiosity.io.gltf.parse_gltf` gives back the same surface
names and geometry, to float32 rounding (``tests/test_gltf_export.py``).

Lightmaps (textures)
~~~~~~~~~~~~~~~~~~~~
With ``texture`` (a :class:`GltfTexture`; :func:`radiosity.pipeline.outputs.lightmap_texture`
makes one from a baked :class:`radiosity.shading.lightmap.Lightmap`) the geometry
passed in must be the lightmap's own (``lightmap.vertices``, ``lightmap.cells``,
``lightmap.vertex_radiance``, ``lightmap.cell_surface``; xatlas splits
vertices at chart seams, so it differs from the display mesh), and then:

- each primitive has ``TEXCOORD_0`` (VEC2 float32, ``lightmap.uv``) and no
  ``COLOR_0``, so that a standard viewer shows the texture alone;
  ``_RADIANCE`` stays (the Gouraud radiance at the vertices);
- the one material is ``radiosity-lightmap``: ``KHR_materials_unlit``,
  ``baseColorFactor`` [1, 1, 1, 1] and ``baseColorTexture`` 0;
- the texture is the atlas as an 8-bit sRGB PNG holding the display value
  ``min(L * 2 ** exposure, 1)`` (clamp, then the sRGB curve, ordered dither:
  the same pixels as :func:`~radiosity.pipeline.outputs.write_lightmap_images`
  writes at that exposure), stored in a bufferView of the binary buffer (in a
  ``.glb`` the BIN chunk, in a ``.gltf`` the embedded ``data:`` buffer), with
  a sampler ``LINEAR`` / ``LINEAR`` (no mipmaps: a mip level would average
  texels of neighbouring charts) and ``CLAMP_TO_EDGE``;
- ``asset.extras.radiosity.lightmap`` records the atlas size, the texels per
  scene unit and the encoding.

The built-in viewer draws such a primitive from the texture (``viewer.js``:
``loadLightmap``), and its exposure control then scales the clamped texture.

Albedo textures
~~~~~~~~~~~~~~~
With ``albedo`` (a :class:`GltfAlbedo`; :func:`radiosity.pipeline.outputs.albedo_export`
makes one with its arrays from a solved textured scene) each surface that has
an image gets: ``TEXCOORD_0`` (VEC2 float32, glTF's ``v`` down, any range);
``COLOR_0`` the irradiance term ``min(scale x H / pi x 2 ** exposure, 1)``;
``_IRRADIANCE`` (VEC3 float32, ``H / pi`` unclipped, no exposure); ``_RADIANCE``
as usual; and a material ``radiosity-albedo NAME`` (unlit, ``baseColorFactor``
1, ``baseColorTexture`` the image holding ``albedo / scale`` in sRGB, its
``extras.radiosity.albedo_scale``). Images sit in bufferViews of the one buffer
with a sampler ``LINEAR`` / ``LINEAR_MIPMAP_LINEAR``, ``REPEAT``. An unlit
viewer's ``texture x COLOR_0`` is then the radiance, clipped where a plain
surface of the brightest texel's albedo clips; the other surfaces keep
material 0 and ``COLOR_0`` as above. The built-in viewer draws such a primitive
from ``texture x _IRRADIANCE x albedo_scale``.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RadiosityError, SceneError
from ..geometry import triangulate_cells
from ..lights import light_from_gltf
from ..scene import MAX_REFLECTANCE, Camera, Material, Scene, Surface
from ..scene.texture import TextureTooLarge
from .atomic import as_path, atomic_write_bytes
from .images import decode_texture
from .confine import (MAX_SCENE_FILE_BYTES, FileAccessError, read_limited, read_whole,
                      resolve_reference)

__all__ = ["load_gltf", "parse_gltf", "parse_glb", "GLB_MAGIC", "write_gltf", "gltf_document",
           "check_export_path", "GltfTexture", "EXPORT_FORMATS", "UNLIT_MATERIAL",
           "LIGHTMAP_MATERIAL", "RADIANCE_ATTRIBUTE", "GltfAlbedo", "ALBEDO_MATERIAL",
           "IRRADIANCE_ATTRIBUTE"]

GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_DEFAULT_DIFFUSE = 0.5
_IMAGE_HEIGHT = 256

_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_DTYPES = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"),
           5123: np.dtype("<u2"), 5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
_INDEX_TYPES = (5121, 5123, 5125)
# What a file's numbers may make us allocate (accessor arrays, sparse copies,
# the surfaces' vertices and triangles, instances included): this many bytes,
# plus a multiple of the bytes the file and its buffers really hold.
_ALLOC_FIXED = 1 << 26  # 64 MiB
_ALLOC_PER_INPUT_BYTE = 32
# the largest scene file read into memory (its buffers are read as declared)
_URI_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
# Extensions whose absence of support cannot change the geometry or light we
# read; a file that *requires* any other one cannot be read faithfully.
_SUPPORTED_EXTENSIONS = frozenset({
    "KHR_materials_emissive_strength", "KHR_mesh_quantization", "KHR_texture_transform",
    "KHR_lights_punctual", "KHR_materials_transmission", "KHR_materials_ior",
})


_MAX_TEXTURE_BYTES = 1 << 28      # 256 MiB of compressed image


class _Reader:
    """One glTF document and its buffers; methods raise one-line SceneErrors."""

    def __init__(self, doc, source: str, base_dir: Path | None, glb_bin: bytes | None,
                 allow_outside: bool = False, input_bytes: int = 0):
        if not isinstance(doc, dict):
            raise self.error_at(source, "the JSON top level is not an object")
        self.doc = doc
        self.source = source
        self.base_dir = base_dir
        self.glb_bin = glb_bin
        self.allow_outside = allow_outside
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}
        # the allocation budget grows with the bytes actually read
        self.input_bytes = input_bytes
        self.allocated = 0

    def charge(self, n_bytes: int, what: str) -> None:
        """Count ``n_bytes`` against the file's allocation budget before allocating them."""
        budget = _ALLOC_FIXED + _ALLOC_PER_INPUT_BYTE * self.input_bytes
        if self.allocated + n_bytes > budget:
            raise self.error(f"{what} would need {_size(self.allocated + n_bytes)} in all, "
                             f"over this file's limit of {_size(budget)} (64 MiB + "
                             f"{_ALLOC_PER_INPUT_BYTE} x its {_size(self.input_bytes)}); "
                             "refused as malformed or hostile")
        self.allocated += n_bytes

    @staticmethod
    def error_at(source: str, message: str) -> SceneError:
        return SceneError(f"{source}: {message}")

    def error(self, message: str) -> SceneError:
        return self.error_at(self.source, message)

    # --- generic JSON access -------------------------------------------------

    def array(self, name: str) -> list:
        value = self.doc.get(name, [])
        if not isinstance(value, list):
            raise self.error(f"'{name}' is not an array")
        return value

    def item(self, name: str, index, what: str) -> dict:
        """``doc[name][index]``, checked to exist and to be an object."""
        items = self.array(name)
        if not _is_int(index) or not 0 <= index < len(items):
            raise self.error(f"{what} refers to {name}[{index!r}], which does not exist "
                             f"(there are {len(items)})")
        value = items[index]
        if not isinstance(value, dict):
            raise self.error(f"{name}[{index}] is not an object")
        return value

    def number(self, obj: dict, key: str, default, what: str, size: int | None = None):
        """A finite number, or a list of ``size`` of them, from ``obj[key]``."""
        value = obj.get(key, default)
        if size is None:
            if not _is_number(value) or not math.isfinite(value):
                raise self.error(f"{what}: '{key}' must be a finite number, got {_short(value)}")
            return float(value)
        if not (isinstance(value, list) and len(value) == size
                and all(_is_number(x) for x in value)):
            raise self.error(f"{what}: '{key}' must be {size} numbers, got {_short(value)}")
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise self.error(f"{what}: '{key}' contains NaN or infinity")
        return arr

    def integer(self, obj: dict, key: str, default, what: str, minimum: int = 0) -> int:
        value = obj.get(key, default)
        if not _is_int(value) or value < minimum:
            raise self.error(f"{what}: '{key}' must be an integer >= {minimum}, "
                             f"got {_short(value)}")
        return value

    # --- buffers and accessors -----------------------------------------------

    def buffer(self, index, what: str) -> bytes:
        buf = self.item("buffers", index, what)
        if index in self._buffers:
            return self._buffers[index]
        label = f"buffers[{index}]"
        length = self.integer(buf, "byteLength", None, label, minimum=0)
        uri = buf.get("uri")
        if uri is None:
            if self.glb_bin is None or index != 0:
                raise self.error(f"missing buffer: {label} has no 'uri' and the file has "
                                 "no GLB binary chunk for it")
            data = self.glb_bin
        elif not isinstance(uri, str):
            raise self.error(f"{label}: 'uri' is not a string")
        elif uri.startswith("data:"):
            data = self._data_uri(uri, label)
        else:
            data = self._external(uri, label, length)
        if len(data) < length:
            raise self.error(f"{label} declares {length} bytes but holds only {len(data)}")
        self._buffers[index] = data[:length]
        self.input_bytes += length
        return self._buffers[index]

    def _data_uri(self, uri: str, label: str) -> bytes:
        header, sep, payload = uri.partition(",")
        if not sep or not header.endswith(";base64"):
            raise self.error(f"{label}: only base64 'data:' URIs are supported")
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            raise self.error(f"{label}: the base64 data URI is corrupt") from None

    def reference(self, uri: str, label: str) -> Path:
        """The file a (non-``data:``) URI names, confined to the scene's folder."""
        if _URI_SCHEME.match(uri):
            raise self.error(f"{label} URI {_short(uri, 80)} has a scheme; only relative "
                             "paths and 'data:' URIs are read")
        if self.base_dir is None:
            raise self.error(f"missing buffer: {label} refers to the file {_short(uri, 80)} "
                             "but there is no folder to look for it in")
        try:
            return resolve_reference(self.base_dir, uri, allow_outside=self.allow_outside,
                                     what=f"{label} URI")
        except FileAccessError as exc:
            raise self.error(str(exc)) from None

    def _external(self, uri: str, label: str, length: int) -> bytes:
        path = self.reference(uri, label)
        try:
            return read_limited(path, length, what=f"{label} URI {_short(uri, 80)}")
        except FileAccessError as exc:
            raise self.error(f"missing buffer: {exc}") from None

    def check_images(self) -> None:
        """Image URIs are not read, but one leading outside the folder is refused."""
        for k, image in enumerate(self.array("images")):
            uri = image.get("uri") if isinstance(image, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                if self.base_dir is None and not _URI_SCHEME.match(uri):
                    continue
                self.reference(uri, f"images[{k}]")

    def accessor(self, index, what: str, allowed: tuple[int, ...] | None = None,
                 types: tuple[str, ...] | None = None) -> np.ndarray:
        """The accessor's elements as an (count, components) array of its dtype."""
        acc = self.item("accessors", index, what)
        label = f"accessors[{index}]"
        ctype = acc.get("componentType")
        if not _is_int(ctype) or ctype not in _DTYPES or (allowed and ctype not in allowed):
            raise self.error(f"{label} ({what}): unsupported componentType {_short(ctype)}")
        kind = acc.get("type")
        if not isinstance(kind, str) or kind not in _COMPONENTS or (types and kind not in types):
            raise self.error(f"{label} ({what}): unsupported type {_short(kind)}")
        if index in self._accessors:
            return self._accessors[index]
        dtype, ncomp = _DTYPES[ctype], _COMPONENTS[kind]
        count = self.integer(acc, "count", None, label, minimum=1)
        offset = self.integer(acc, "byteOffset", 0, label)
        normalized = acc.get("normalized") is True and ctype != 5126
        if "bufferView" in acc:
            # its buffer first: the bytes it holds raise the budget charged below
            view = self.item("bufferViews", acc["bufferView"], label)
            self.buffer(view.get("buffer"), f"bufferViews[{acc['bufferView']}]")
        # bounded before anything is allocated: the elements, a sparse copy, floats
        n_bytes = count * ncomp * (dtype.itemsize * (1 + ("sparse" in acc)) + 8 * normalized)
        self.charge(n_bytes, f"{label} ({what}) of count {count}")
        if "bufferView" in acc:
            out = self._view_elements(acc["bufferView"], label, offset, count, dtype, ncomp)
        else:
            out = np.zeros((count, ncomp), dtype)  # the spec's all-zero accessor
        if "sparse" in acc:
            out = self._sparse(acc["sparse"], label, out)
        if normalized:
            out = _denormalize(out)
        self._accessors[index] = out
        return out

    def _view_elements(self, view_index, label: str, offset: int, count: int,
                       dtype: np.dtype, ncomp: int) -> np.ndarray:
        view = self.item("bufferViews", view_index, label)
        vlabel = f"bufferViews[{view_index}]"
        data = self.buffer(view.get("buffer"), vlabel)
        v_offset = self.integer(view, "byteOffset", 0, vlabel)
        v_length = self.integer(view, "byteLength", None, vlabel, minimum=1)
        elem = dtype.itemsize * ncomp
        stride = self.integer(view, "byteStride", elem, vlabel, minimum=1)
        if stride < elem:
            raise self.error(f"{vlabel}: byteStride {stride} is smaller than the "
                             f"{elem}-byte elements of {label}")
        if v_offset + v_length > len(data):
            raise self.error(f"{vlabel} (bytes {v_offset} to {v_offset + v_length}) lies "
                             f"outside its {len(data)}-byte buffer")
        end = offset + stride * (count - 1) + elem
        if end > v_length:
            raise self.error(f"{label} is out of bounds: it needs {end} bytes of "
                             f"{vlabel}, which has {v_length}")
        raw = np.frombuffer(data, np.uint8, count=v_length - offset, offset=v_offset + offset)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
        return np.ascontiguousarray(rows).view(dtype).reshape(count, ncomp)

    def _sparse(self, sparse, label: str, out: np.ndarray) -> np.ndarray:
        if not isinstance(sparse, dict):
            raise self.error(f"{label}: 'sparse' is not an object")
        n = self.integer(sparse, "count", None, f"{label} sparse", minimum=1)
        idx_spec, val_spec = sparse.get("indices"), sparse.get("values")
        if not isinstance(idx_spec, dict) or not isinstance(val_spec, dict):
            raise self.error(f"{label}: sparse 'indices' and 'values' must be objects")
        ctype = idx_spec.get("componentType")
        if not _is_int(ctype) or ctype not in _INDEX_TYPES:
            raise self.error(f"{label}: unsupported sparse index componentType {_short(ctype)}")
        where = self._view_elements(
            idx_spec.get("bufferView"), f"{label} sparse indices",
            self.integer(idx_spec, "byteOffset", 0, label), n, _DTYPES[ctype], 1).reshape(-1)
        values = self._view_elements(
            val_spec.get("bufferView"), f"{label} sparse values",
            self.integer(val_spec, "byteOffset", 0, label), n, out.dtype, out.shape[1])
        if np.any(where >= len(out)):
            raise self.error(f"{label}: sparse index out of range")
        out = out.copy()
        out[where.astype(np.int64)] = values
        return out

    # --- scene content -------------------------------------------------------

    def material(self, index, taken: dict[str, int], cache: dict) -> Material:
        if index in cache:
            return cache[index]
        if index is None:
            name = _unique("default", taken)
            warnings.warn(f"{self.source}: primitives without a material get the grey "
                          f"material '{name}' (reflectance {_DEFAULT_DIFFUSE})", stacklevel=4)
            cache[None] = Material(name, diffuse=_DEFAULT_DIFFUSE)
            return cache[None]
        mat = self.item("materials", index, "a primitive")
        raw_name = mat.get("name")
        name = _unique(raw_name if isinstance(raw_name, str) and raw_name
                       else f"material{index}", taken)
        label = f"material '{name}'"
        pbr = mat.get("pbrMetallicRoughness", {})
        if not isinstance(pbr, dict):
            raise self.error(f"{label}: 'pbrMetallicRoughness' is not an object")
        base = self.number(pbr, "baseColorFactor", [1.0, 1.0, 1.0, 1.0], label, size=4)[:3]
        texture = self.base_color_texture(pbr, label)
        exts = mat.get("extensions", {})
        if isinstance(exts, dict) and "KHR_materials_unlit" in exts:
            # an unlit material (a baked export, ours included) carries no reflectance
            warnings.warn(f"{self.source}: {label} is unlit (KHR_materials_unlit); it gets "
                          f"the grey reflectance {_DEFAULT_DIFFUSE}", stacklevel=4)
            base = np.full(3, _DEFAULT_DIFFUSE)
        # split before the cap: a metal's specular colour may be 1, only diffuse is capped
        base, spec, shin = metal_rough(
            base, self.number(pbr, "metallicFactor", 1.0, label),
            self.number(pbr, "roughnessFactor", 1.0, label))
        if texture is None and np.any(base >= 1):
            absent = " (glTF's default when baseColorFactor is absent)" \
                if "baseColorFactor" not in pbr else ""
            warnings.warn(f"{self.source}: {label}: baseColorFactor RGB {base.tolist()}{absent} "
                          f"is a diffuse reflectance of 1 or more (no diffuse surface reflects "
                          f"all the light): capped at "
                          f"{np.minimum(base, MAX_REFLECTANCE).tolist()}, so that the radiosity "
                          "equation converges", stacklevel=4)
            base = np.minimum(base, MAX_REFLECTANCE)
        emissive = self.number(mat, "emissiveFactor", [0.0, 0.0, 0.0], label, size=3)
        ext = mat.get("extensions", {})
        strength_ext = ext.get("KHR_materials_emissive_strength", {}) \
            if isinstance(ext, dict) else {}
        if not isinstance(strength_ext, dict):
            raise self.error(f"{label}: KHR_materials_emissive_strength is not an object")
        strength = self.number(strength_ext, "emissiveStrength", 1.0, label)
        # sRGB like the base colour (glTF 2.0, 3.9.3); the factor (default 0)
        # multiplies it, so a texture without emissiveFactor emits nothing
        glow = self.base_color_texture(mat, label, "emissiveTexture", "emissiveFactor") \
            if np.any(emissive * strength > 0) else None
        transmission, ior, base = self.glass(mat, pbr, base, label)
        try:
            cache[index] = Material(name, diffuse=np.minimum(base, 1.0), specular=spec,
                                    shininess=shin,
                                    emission=emissive * strength, texture=texture,
                                    emission_texture=glow, transmission=transmission, ior=ior)
        except SceneError as exc:
            raise self.error(str(exc)) from None
        return cache[index]

    def glass(self, mat: dict, pbr: dict, base: np.ndarray, label: str):
        """(transmission (3,), ior, diffuse (3,)) of a material, from
        ``KHR_materials_transmission`` and ``KHR_materials_ior``.

        glTF mixes the diffuse lobe and the transmission lobe by
        ``transmissionFactor`` t, the transmitted light tinted by
        ``baseColorFactor``: the thin-pane transmittance is ``t * base`` and the
        diffuse reflectance what is left of it, ``(1 - t) * base``. The
        ``transmissionTexture`` is not read (its factor is).
        """
        ext = mat.get("extensions", {})
        ext = ext if isinstance(ext, dict) else {}
        trans, ior = ext.get("KHR_materials_transmission"), ext.get("KHR_materials_ior", {})
        if not isinstance(ior, dict):
            raise self.error(f"{label}: KHR_materials_ior is not an object")
        ior = self.number(ior, "ior", 1.5, label)
        if trans is None:
            return np.zeros(3), ior, base
        if not isinstance(trans, dict):
            raise self.error(f"{label}: KHR_materials_transmission is not an object")
        t = self.number(trans, "transmissionFactor", 0.0, label)
        if not 0.0 <= t <= 1.0:
            raise self.error(f"{label}: 'transmissionFactor' must lie in [0, 1], got {t}")
        tint = np.clip(self.number(pbr, "baseColorFactor", [1.0, 1.0, 1.0, 1.0], label,
                                   size=4)[:3], 0.0, 1.0)
        return t * tint, ior, (1.0 - t) * base

    def texture_info(self, index):
        """(TEXCOORD set, 3 x 3 transform of glTF texture coordinates) of material
        ``index``'s ``baseColorTexture``, else of its ``emissiveTexture``, or None
        without either. A surface has one set of coordinates: an
        ``emissiveTexture`` on other coordinates than the base colour's is
        shown on the base colour's, with a warning."""
        if index is None:
            return None
        mat = self.item("materials", index, "a primitive")
        pbr = mat.get("pbrMetallicRoughness", {})
        info = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
        glow = mat.get("emissiveTexture")
        found = [self._texture_coords(i, f"materials[{index}].{key}")
                 for i, key in ((info, "baseColorTexture"), (glow, "emissiveTexture"))
                 if isinstance(i, dict)]
        if len(found) == 2 and (found[0][0] != found[1][0]
                                or not np.allclose(found[0][1], found[1][1])):
            warnings.warn(f"{self.source}: materials[{index}]: its emissiveTexture uses other "
                          "texture coordinates than its baseColorTexture; it is shown on the "
                          "baseColorTexture's", stacklevel=4)
        return found[0] if found else None

    def _texture_coords(self, info: dict, label: str):
        """(TEXCOORD set, 3 x 3 transform) of one textureInfo."""
        n = self.integer(info, "texCoord", 0, label)
        m = np.eye(3)
        ext = info.get("extensions", {})
        tt = ext.get("KHR_texture_transform") if isinstance(ext, dict) else None
        if isinstance(tt, dict):
            off = self.number(tt, "offset", [0.0, 0.0], label, size=2)
            rot = float(self.number(tt, "rotation", 0.0, label))
            sc = self.number(tt, "scale", [1.0, 1.0], label, size=2)
            n = self.integer(tt, "texCoord", n, label)
            c, si = np.cos(rot), np.sin(rot)
            # the extension's order: translation x rotation x scale
            m = (np.array([[1, 0, off[0]], [0, 1, off[1]], [0, 0, 1]])
                 @ np.array([[c, si, 0], [-si, c, 0], [0, 0, 1]])
                 @ np.diag([sc[0], sc[1], 1.0]))
        return n, m

    def base_color_texture(self, pbr: dict, label: str, key: str = "baseColorTexture",
                           factor: str = "baseColorFactor") -> np.ndarray | None:
        """The linear (H, W, 3) map of ``pbr[key]`` (``baseColorTexture``; also
        ``emissiveTexture`` of a material); None without one, or with a warning
        (the material keeps its ``factor``) when its image is missing or cannot
        be decoded."""
        info = pbr.get(key)
        if info is None:
            return None
        if not isinstance(info, dict):
            raise self.error(f"{label}: '{key}' is not an object")
        tex = self.item("textures", info.get("index"), f"{label} {key}")
        src = tex.get("source")
        image = self.item("images", src, f"{label} texture")
        what = f"images[{src}]"
        try:
            if "bufferView" in image:
                view = self.item("bufferViews", image["bufferView"], what)
                data = self.buffer(view.get("buffer"), f"bufferViews[{image['bufferView']}]")
                start = self.integer(view, "byteOffset", 0, what)
                length = self.integer(view, "byteLength", None, what, minimum=0)
                if start + length > len(data):
                    raise self.error(f"{what}: its bufferView runs past its buffer")
                raw = data[start:start + length]
            else:
                uri = image.get("uri")
                if not isinstance(uri, str):
                    raise self.error(f"{what} has neither a 'uri' nor a 'bufferView'")
                if uri.startswith("data:"):
                    raw = self._data_uri(uri, what)
                else:
                    path = self.reference(uri, what)     # refuses a path outside the folder
                    try:
                        raw = read_whole(path, max_bytes=_MAX_TEXTURE_BYTES,
                                         what=f"{what} URI {_short(uri, 80)}")
                    except FileAccessError as exc:
                        raise SceneError(f"{exc}") from None
            return decode_texture(raw, what)
        except TextureTooLarge as exc:
            raise self.error(str(exc)) from None
        except SceneError as exc:
            if str(exc).startswith(self.source):
                raise
            warnings.warn(f"{self.source}: {label}: {exc}; it keeps its {factor}",
                          stacklevel=5)
            return None

    def double_sided(self, index) -> bool:
        """The material's ``doubleSided`` (False when absent, or without a material)."""
        if index is None:
            return False
        value = self.item("materials", index, "a primitive").get("doubleSided", False)
        if not isinstance(value, bool):
            raise self.error(f"materials[{index}]: 'doubleSided' must be true or false, "
                             f"got {_short(value)}")
        return value

    def camera(self, index, world: np.ndarray) -> Camera | None:
        cam = self.item("cameras", index, "a node")
        if cam.get("type") != "perspective":
            warnings.warn(f"{self.source}: cameras[{index}] is not a perspective camera; "
                          "ignored", stacklevel=4)
            return None
        persp = cam.get("perspective")
        if not isinstance(persp, dict):
            raise self.error(f"cameras[{index}]: 'perspective' is not an object")
        label = f"cameras[{index}]"
        yfov = self.number(persp, "yfov", None, label)
        aspect = self.number(persp, "aspectRatio", 1.0, label)
        if not 1 / _IMAGE_HEIGHT <= aspect <= _IMAGE_HEIGHT:
            raise self.error(f"{label}: aspectRatio {aspect} is out of range "
                             f"[1/{_IMAGE_HEIGHT}, {_IMAGE_HEIGHT}]")
        linear = world[:3, :3]
        position = world[:3, 3]
        forward = linear @ np.array([0.0, 0.0, -1.0])
        up = linear @ np.array([0.0, 1.0, 0.0])
        if np.linalg.norm(forward) == 0 or np.linalg.norm(up) == 0:
            raise self.error(f"{label}: its node transform is singular")
        forward /= np.linalg.norm(forward)
        try:
            return Camera(position=tuple(position), look_at=tuple(position + forward),
                          up=tuple(up / np.linalg.norm(up)), fov=math.degrees(yfov),
                          width=max(1, round(_IMAGE_HEIGHT * aspect)), height=_IMAGE_HEIGHT)
        except SceneError as exc:
            raise self.error(f"{label}: {exc}") from None


def _size(n_bytes: int) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if n_bytes < 1024 or unit == "TiB":
            return f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.1f} {unit}"
        n_bytes /= 1024
    raise AssertionError


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _short(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _unique(name: str, taken: dict[str, int]) -> str:
    """``name``, or ``name_2``, ``name_3``, ... if already taken; marks it taken.

    ``taken`` maps each name taken to the next suffix to try for it, so that n
    equal names cost O(n), not O(n^2).
    """
    if name not in taken:
        taken[name] = 2
        return name
    k = taken[name]
    while f"{name}_{k}" in taken:
        k += 1
    taken[name] = k + 1
    candidate = f"{name}_{k}"
    taken[candidate] = 2
    return candidate


def _denormalize(values: np.ndarray) -> np.ndarray:
    """Normalized integers to floats, as the glTF spec maps them."""
    info = np.iinfo(values.dtype)
    out = values.astype(np.float64) / info.max
    return np.maximum(out, -1.0) if info.min < 0 else out


def _quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


_TRANSFORM_KEYS = ("matrix", "translation", "rotation", "scale")


def _local_matrix(reader: _Reader, node: dict, label: str) -> np.ndarray | None:
    """The node's local transform, or None for the identity (no transform given)."""
    if not any(key in node for key in _TRANSFORM_KEYS):
        return None
    if "matrix" in node:
        # glTF stores matrices column-major
        return reader.number(node, "matrix", None, label, size=16).reshape(4, 4).T
    t = reader.number(node, "translation", [0.0, 0.0, 0.0], label, size=3)
    r = reader.number(node, "rotation", [0.0, 0.0, 0.0, 1.0], label, size=4)
    s = reader.number(node, "scale", [1.0, 1.0, 1.0], label, size=3)
    if np.linalg.norm(r) == 0:
        raise reader.error(f"{label}: rotation quaternion is zero")
    m = np.eye(4)
    m[:3, :3] = _quaternion_matrix(r) * s  # R @ diag(s)
    m[:3, 3] = t
    return m


def _triangles(reader: _Reader, prim: dict, n_vertices: int, label: str) -> np.ndarray | None:
    """(T, 3) vertex indices of a primitive, or None if it has no area."""
    mode = prim.get("mode", 4)
    if _is_int(mode) and 0 <= mode <= 3:
        warnings.warn(f"{reader.source}: {label} has point or line mode {mode}, which has "
                      "no area; skipped", stacklevel=4)
        return None
    if not _is_int(mode) or mode not in (4, 5, 6):
        raise reader.error(f"{label}: unsupported primitive mode {_short(mode)} "
                           "(supported: 4 triangles, 5 strip, 6 fan)")
    if "indices" in prim:
        raw = reader.accessor(prim["indices"], f"{label} indices", allowed=_INDEX_TYPES,
                              types=("SCALAR",))
        reader.charge(raw.size * 8 * 4, f"{label} indices")  # int64 and the triangles
        idx = raw.reshape(-1).astype(np.int64)
        if idx.size and idx.max() >= n_vertices:
            raise reader.error(f"{label}: vertex index {int(idx.max())} is out of range "
                               f"({n_vertices} vertices)")
    else:
        reader.charge(n_vertices * 8 * 4, f"{label} triangles")
        idx = np.arange(n_vertices, dtype=np.int64)
    if mode == 4:
        if len(idx) % 3:
            raise reader.error(f"{label}: {len(idx)} triangle indices is not a multiple of 3")
        return idx.reshape(-1, 3)
    n = len(idx) - 2
    if n < 1:
        raise reader.error(f"{label}: a strip or fan needs at least 3 vertices")
    i = np.arange(n)
    if mode == 5:
        # every other strip triangle is flipped back to the strip's winding
        odd = i % 2
        return np.stack([idx[i], idx[i + 1 + odd], idx[i + 2 - odd]], axis=1)
    return np.stack([idx[i + 1], idx[i + 2], np.full(n, idx[0])], axis=1)


def _node_parents(reader: _Reader) -> list[int | None]:
    """Each node's parent, checked to form disjoint strict trees (glTF 2.0, 3.5.3).

    A node listed twice as a child (by one parent or by two), and a cycle, are
    refused: one pass over the nodes, then one over the trees, so linear.
    """
    nodes = reader.array("nodes")
    parents: list[int | None] = [None] * len(nodes)
    for p, node in enumerate(nodes):
        if not isinstance(node, dict) or "children" not in node:
            continue
        children = node["children"]
        if not isinstance(children, list):
            raise reader.error(f"nodes[{p}]: 'children' is not an array")
        for c in children:
            if not _is_int(c) or not 0 <= c < len(nodes):
                raise reader.error(f"nodes[{p}] refers to nodes[{_short(c)}], which does not "
                                   f"exist (there are {len(nodes)})")
            if c == p:
                raise reader.error(f"nodes[{c}] is its own child (a cycle in the hierarchy)")
            if parents[c] is not None:
                how = (f"is listed twice as a child of nodes[{p}]" if parents[c] == p
                       else f"has two parents, nodes[{parents[c]}] and nodes[{p}]")
                raise reader.error(f"nodes[{c}] {how}; a node may have one parent (glTF: "
                                   "the hierarchy is a set of disjoint trees)")
            parents[c] = p
    # with one parent each, a node that no root reaches lies on (or under) a cycle
    reached = [False] * len(nodes)
    stack = [i for i in range(len(nodes)) if parents[i] is None]
    while stack:
        i = stack.pop()
        reached[i] = True
        node = nodes[i]
        if isinstance(node, dict):
            stack.extend(node.get("children", ()))
    if not all(reached):
        first = reached.index(False)
        raise reader.error(f"nodes[{first}] is its own ancestor (a cycle in the hierarchy)")
    return parents


def _scene_roots(reader: _Reader, parents: list[int | None]) -> list[int]:
    scenes = reader.array("scenes")
    if not scenes:
        return [i for i, p in enumerate(parents) if p is None]
    index = reader.doc.get("scene", 0)
    scene = reader.item("scenes", index, "'scene'")
    roots = scene.get("nodes", [])
    if not isinstance(roots, list):
        raise reader.error(f"scenes[{index}]: 'nodes' is not an array")
    seen = set()
    for r in roots:
        reader.item("nodes", r, f"scenes[{index}]")
        if parents[r] is not None:
            raise reader.error(f"scenes[{index}] lists nodes[{r}], a child of "
                               f"nodes[{parents[r]}], as a root; scene roots must be root "
                               "nodes")
        if r in seen:
            raise reader.error(f"scenes[{index}] lists nodes[{r}] twice")
        seen.add(r)
    return roots


def _check_extensions(reader: _Reader) -> None:
    required = reader.doc.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise reader.error("'extensionsRequired' is not an array")
    missing = [str(e) for e in required if not isinstance(e, str) or e not in _SUPPORTED_EXTENSIONS]
    if missing:
        raise reader.error(f"requires unsupported extension{'s' if len(missing) > 1 else ''} "
                           f"{', '.join(_short(m) for m in missing)}")
    asset = reader.doc.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if isinstance(version, str) and not version.startswith("2"):
        raise reader.error(f"glTF version {_short(version)} is not supported (only 2.x)")


def _build_scene(reader: _Reader, name: str) -> Scene:
    _check_extensions(reader)
    surfaces: list[Surface] = []
    surface_names: dict[str, int] = {}
    material_names: dict[str, int] = {}
    materials: dict = {}
    camera: Camera | None = None
    lights: list = []
    meshes_cache: dict = {}

    reader.check_images()
    parents = _node_parents(reader)
    # depth first in file order; the trees were checked, so each node comes once
    stack = [(root, np.eye(4)) for root in reversed(_scene_roots(reader, parents))]
    while stack:
        index, parent = stack.pop()
        node = reader.item("nodes", index, "a scene" if parents[index] is None
                           else f"nodes[{parents[index]}]")
        label = f"nodes[{index}]"
        local = _local_matrix(reader, node, label)
        world = parent if local is None else parent @ local  # shared, never written to
        children = node.get("children", [])
        stack.extend((c, world) for c in reversed(children))
        if "camera" in node and camera is None:
            camera = reader.camera(node["camera"], world)
        lights.extend(_node_lights(reader, node, world, label))
        if "mesh" not in node:
            continue
        mesh = reader.item("meshes", node["mesh"], label)
        prims = _mesh_primitives(reader, node["mesh"], mesh, meshes_cache)
        node_name = node.get("name") if isinstance(node.get("name"), str) else None
        mesh_name = mesh.get("name") if isinstance(mesh.get("name"), str) else None
        base_name = node_name or mesh_name or f"node{index}"
        # group this node's triangles by material, keeping first-use order
        by_material: dict = {}
        for mat_index, positions, tris, uv, normal in prims:
            by_material.setdefault(mat_index, []).append((positions, tris, uv, normal))
        mirrored = np.linalg.det(world[:3, :3]) < 0
        for mat_index, parts in by_material.items():
            mat = reader.material(mat_index, material_names, materials)
            surf_name = f"{base_name}.{mat.name}" if len(by_material) > 1 else base_name
            surf_name = _unique(surf_name, surface_names)
            # every instance is a copy: vertices and triangles, and the Surface's own
            reader.charge(2 * 24 * sum(len(p) + len(t) for p, t, _, _ in parts),
                          f"{label} (an instance of meshes[{node['mesh']}])")
            verts, tris, uvs, nrms, shift = [], [], [], [], 0
            # normals go by the inverse transpose (a non-uniform scale bends them)
            normal_matrix = np.linalg.inv(world[:3, :3]).T if np.linalg.det(world[:3, :3]) \
                else None
            for positions, t, uv, normal in parts:
                verts.append(positions @ world[:3, :3].T + world[:3, 3])
                tris.append((t[:, ::-1] if mirrored else t) + shift)
                uvs.append(uv)
                nrms.append(None if normal is None or normal_matrix is None
                            else normal @ normal_matrix.T)
                shift += len(positions)
            vertices = np.concatenate(verts)
            corner_uv = None
            if all(u is not None for u in uvs):
                corner_uv = np.concatenate(uvs)[np.concatenate(tris).reshape(-1)]
            elif any(u is not None for u in uvs):
                warnings.warn(f"{reader.source}: {label}: some primitives of material "
                              f"'{mat.name}' have no texture coordinates; its surface shows "
                              "the material's colour", stacklevel=3)
            corner_normals = None
            if all(n is not None for n in nrms):
                corner_normals = np.concatenate(nrms)[np.concatenate(tris).reshape(-1)]
                if not np.all(np.linalg.norm(corner_normals, axis=1) > 0):
                    warnings.warn(f"{reader.source}: {label}: NORMAL has zero vectors; the "
                                  f"reflections of '{surf_name}' use smoothed normals",
                                  stacklevel=3)
                    corner_normals = None
            if not np.all(np.isfinite(vertices)):
                raise reader.error(f"{label}: vertex positions are NaN or infinite")
            try:
                surface = Surface.from_triangles(
                    surf_name, mat.name, vertices, np.concatenate(tris),
                    two_sided=reader.double_sided(mat_index))
                surface.uv = corner_uv
                surface.normals = corner_normals
                surface.__post_init__()          # checks the coordinates and normals
                surfaces.append(surface)
            except SceneError as exc:
                raise reader.error(str(exc)) from None
    if not surfaces:
        raise reader.error("empty scene: no triangles in the default scene")
    used = {s.material for s in surfaces}
    try:
        return Scene(surfaces, {m.name: m for m in materials.values() if m.name in used},
                     camera, name=name, lights=tuple(lights), units="m")
    except SceneError as exc:
        raise reader.error(str(exc)) from None


def _node_lights(reader: _Reader, node: dict, world: np.ndarray, label: str) -> list:
    """The ``KHR_lights_punctual`` light a node carries, placed by its world transform."""
    ext = node.get("extensions")
    ref = ext.get("KHR_lights_punctual") if isinstance(ext, dict) else None
    if ref is None:
        return []
    index = ref.get("light") if isinstance(ref, dict) else None
    root = reader.doc.get("extensions")
    table = root.get("KHR_lights_punctual") if isinstance(root, dict) else None
    items = table.get("lights") if isinstance(table, dict) else None
    if not isinstance(items, list) or not _is_int(index) or not 0 <= index < len(items):
        raise reader.error(f"{label}: KHR_lights_punctual light {_short(index)} does not exist "
                           f"(there are {len(items) if isinstance(items, list) else 0})")
    try:
        return [light_from_gltf(items[index], world, f"KHR_lights_punctual.lights[{index}]")]
    except SceneError as exc:
        raise reader.error(str(exc)) from None


def _mesh_primitives(reader: _Reader, mesh_index, mesh: dict, cache: dict) -> list:
    """(material index, (V, 3) float64 positions, (T, 3) triangles) per primitive."""
    if mesh_index in cache:
        return cache[mesh_index]
    prims = mesh.get("primitives")
    if not isinstance(prims, list) or not prims:
        raise reader.error(f"meshes[{mesh_index}] has no 'primitives'")
    out = []
    for k, prim in enumerate(prims):
        label = f"meshes[{mesh_index}].primitives[{k}]"
        if not isinstance(prim, dict):
            raise reader.error(f"{label} is not an object")
        attrs = prim.get("attributes")
        if not isinstance(attrs, dict) or "POSITION" not in attrs:
            raise reader.error(f"{label} has no POSITION attribute")
        raw_positions = reader.accessor(attrs["POSITION"], f"{label} POSITION",
                                        types=("VEC3",))
        reader.charge(raw_positions.size * 8, f"{label} POSITION")
        positions = raw_positions.astype(np.float64)
        if not np.all(np.isfinite(positions)):
            raise reader.error(f"{label}: POSITION contains NaN or infinity")
        tris = _triangles(reader, prim, len(positions), label)
        if tris is None:
            continue
        mat = prim.get("material")
        if mat is not None and not _is_int(mat):
            raise reader.error(f"{label}: 'material' must be an index, got {_short(mat)}")
        uv = None
        tex = reader.texture_info(mat)
        if tex is not None and f"TEXCOORD_{tex[0]}" in attrs:
            raw = reader.accessor(attrs[f"TEXCOORD_{tex[0]}"], f"{label} TEXCOORD_{tex[0]}",
                                  types=("VEC2",))
            if len(raw) != len(positions):
                raise reader.error(f"{label}: TEXCOORD_{tex[0]} has {len(raw)} entries for "
                                   f"{len(positions)} positions")
            reader.charge(raw.size * 16, f"{label} TEXCOORD_{tex[0]}")
            st = raw.astype(np.float64) if raw.dtype.kind == "f" else _denormalize(raw)
            st = st @ tex[1][:2, :2].T + tex[1][:2, 2]
            uv = np.stack([st[:, 0], 1.0 - st[:, 1]], axis=1)     # glTF's v runs down
            if not np.all(np.isfinite(uv)):
                raise reader.error(f"{label}: TEXCOORD_{tex[0]} contains NaN or infinity")
        normal = None
        if "NORMAL" in attrs:
            raw = reader.accessor(attrs["NORMAL"], f"{label} NORMAL", types=("VEC3",))
            if len(raw) != len(positions):
                raise reader.error(f"{label}: NORMAL has {len(raw)} entries for "
                                   f"{len(positions)} positions")
            reader.charge(raw.size * 8, f"{label} NORMAL")
            normal = raw.astype(np.float64) if raw.dtype.kind == "f" else _denormalize(raw)
            if not np.all(np.isfinite(normal)):
                raise reader.error(f"{label}: NORMAL contains NaN or infinity")
        out.append((mat, positions, tris, uv, normal))
    cache[mesh_index] = out
    return out


#: Below this roughnessFactor a glTF material's specular lobe is narrow enough
#: to show as a highlight or reflection in the view pass (Phong exponent >= 7.5
#: by :func:`metal_rough`'s mapping); at or above it the lobe is taken as diffuse.
GLOSSY_ROUGHNESS = 0.5
#: The highest Phong exponent :func:`metal_rough` gives: the MTL range's top,
#: where the view pass reflects as a mirror.
MAX_SHININESS = 1000.0


def metal_rough(base, metallic, roughness) -> tuple[np.ndarray, np.ndarray, float]:
    """glTF metallic-roughness as (diffuse (3,), specular colour (3,), Phong exponent).

    The diffuse part goes to the radiosity solve, the specular part to the
    view-direction pass, as MTL ``Kd`` / ``Ks`` / ``Ns`` do. With ``alpha =
    roughness^2`` (the glTF BRDF's GGX width) the matching Blinn-Phong exponent
    is ``2 / alpha^2 - 2``, and the Phong exponent about the mirror direction
    (the view pass's lobe) a quarter of that, capped at :data:`MAX_SHININESS`
    (a mirror). Below :data:`GLOSSY_ROUGHNESS`: diffuse ``base (1 - metallic)``,
    specular ``F0 = lerp(0.04, base, metallic)`` (the dielectric's 4% and the
    metal's tinted reflectance at normal incidence). At or above it the lobe
    is too wide to show as a highlight: no specular, and a metal's reflection
    is taken as diffuse (diffuse ``base`` whatever ``metallic``), so a rough
    metal is not black and glTF's defaults (metallic 1, roughness 1) read as
    the plain base colour.
    """
    base = np.minimum(np.asarray(base, dtype=np.float64), 1.0)
    m = float(np.clip(metallic, 0.0, 1.0))
    r = float(np.clip(roughness, 0.0, 1.0))
    if r >= GLOSSY_ROUGHNESS:
        return base, np.zeros(3), 0.0
    alpha2 = max(r, 1e-6) ** 4
    shininess = min(MAX_SHININESS, 0.25 * (2.0 / alpha2 - 2.0))
    return base * (1.0 - m), 0.04 * (1.0 - m) + base * m, shininess


def _read_json(data: bytes, source: str):
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise SceneError(f"{source}: the glTF JSON is not UTF-8 text") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{source}:{exc.lineno}: broken glTF JSON: {exc.msg} "
                         f"(column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:
        raise SceneError(f"{source}: broken glTF JSON: {type(exc).__name__}") from None


def _split_glb(data: bytes, source: str) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the optional BIN chunk of a GLB container."""
    if len(data) < 12:
        raise SceneError(f"{source}: not a GLB file: {len(data)} bytes is shorter than "
                         "its 12-byte header")
    magic, version, length = struct.unpack_from("<4sII", data)
    if magic != GLB_MAGIC:
        raise SceneError(f"{source}: not a GLB file: bad magic {magic!r} (expected b'glTF')")
    if version != 2:
        raise SceneError(f"{source}: GLB version {version} is not supported (only 2)")
    if length != len(data):
        raise SceneError(f"{source}: GLB header gives length {length} but the file has "
                         f"{len(data)} bytes")
    chunks, pos = [], 12
    while pos < length:
        if pos + 8 > length:
            raise SceneError(f"{source}: GLB chunk header at byte {pos} is truncated")
        size, kind = struct.unpack_from("<II", data, pos)
        if pos + 8 + size > length:
            raise SceneError(f"{source}: GLB chunk at byte {pos} ({size} bytes) runs past "
                             "the end of the file")
        chunks.append((kind, data[pos + 8:pos + 8 + size]))
        pos += 8 + size
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        raise SceneError(f"{source}: GLB file does not start with a JSON chunk")
    binary = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == _CHUNK_BIN else None
    return chunks[0][1], binary


def parse_gltf(doc, base_dir: str | Path | None = None, name: str = "scene",
               source: str | None = None, glb_bin: bytes | None = None, *,
               allow_outside_files: bool = False) -> Scene:
    """Build a Scene from a parsed glTF JSON document.

    Parameters
    ----------
    doc : dict
        The glTF JSON, as from :func:`json.loads`.
    base_dir : str or Path, optional
        Folder that external buffer URIs are relative to; without it only
        ``data:`` URIs and the GLB chunk can be read.
    name : str
        Scene name.
    source : str, optional
        Name used in error messages; defaults to ``name``.
    glb_bin : bytes, optional
        The GLB binary chunk, which buffer 0 without a ``uri`` refers to.
    allow_outside_files : bool
        Let buffer and image URIs lead outside ``base_dir`` (for trusted files;
        :mod:`radiosity.io.confine`). Only regular files are read either way.

    Raises
    ------
    SceneError
        One line naming ``source``.

    Notes
    -----
    What the file's numbers may make the reader allocate (accessors, sparse
    copies, the surfaces of every mesh instance) is bounded before it is
    allocated: 64 MiB plus 32 times the bytes the file and its buffers hold.
    """
    return _parse(doc, base_dir, name, source or name, glb_bin, allow_outside_files, 0)


def _parse(doc, base_dir, name: str, source: str, glb_bin: bytes | None,
           allow_outside: bool, input_bytes: int) -> Scene:
    """:func:`parse_gltf`, knowing the size of the file the document came from."""
    reader = _Reader(doc, source, Path(base_dir) if base_dir is not None else None, glb_bin,
                     allow_outside=allow_outside, input_bytes=input_bytes)
    try:
        # overflow to infinity is caught where it matters, as non-finite vertices
        with np.errstate(over="ignore", invalid="ignore"):
            return _build_scene(reader, name)
    except SceneError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError,
            MemoryError) as exc:
        # A last net for malformed structures the checks above do not foresee,
        # so users still get one line and no traceback.
        raise SceneError(f"{source}: malformed glTF ({type(exc).__name__}: "
                         f"{_short(str(exc), 60)})") from None


def parse_glb(data: bytes, base_dir: str | Path | None = None, name: str = "scene",
              source: str | None = None, *, allow_outside_files: bool = False) -> Scene:
    """Build a Scene from the bytes of a GLB file (or of a glTF JSON file).

    Parameters
    ----------
    data : bytes
        The file contents; text not starting with the GLB magic is read as
        glTF JSON.
    base_dir, name, source, allow_outside_files
        As for :func:`parse_gltf`.

    Raises
    ------
    SceneError
        One line naming ``source``.
    """
    source = source or name
    if data[:4] == GLB_MAGIC:
        json_chunk, binary = _split_glb(data, source)
        doc = _read_json(json_chunk, source)
    else:
        doc, binary = _read_json(data, source), None
    return _parse(doc, base_dir, name, source, binary, allow_outside_files, len(data))


def load_gltf(path: str | Path, *, allow_outside_files: bool = False) -> Scene:
    """Load a ``.gltf`` or ``.glb`` file as a Scene.

    Parameters
    ----------
    path : str or Path
    allow_outside_files : bool
        Let buffer and image URIs lead outside the file's folder (trusted files
        only; see :mod:`radiosity.io.confine`).

    Returns
    -------
    Scene
        Named after the file stem, with the file's first perspective camera.

    Raises
    ------
    SceneError
        If the file cannot be read or is not a usable glTF scene; one line
        naming the file.
    """
    path = Path(path)
    try:
        data = read_whole(path, max_bytes=MAX_SCENE_FILE_BYTES, what="cannot read")
    except FileAccessError as exc:
        raise SceneError(f"{path}: {exc}") from None
    if path.suffix.lower() == ".glb" and data[:4] != GLB_MAGIC:
        # check the header even if someone saved JSON under .glb: say what is wrong
        _split_glb(data, str(path))
    return parse_glb(data, base_dir=path.parent, name=path.stem, source=str(path),
                     allow_outside_files=allow_outside_files)


# --------------------------------------------------------------------------- writing

EXPORT_FORMATS = (".glb", ".gltf")
UNLIT_MATERIAL = "radiosity-unlit"
LIGHTMAP_MATERIAL = "radiosity-lightmap"
RADIANCE_ATTRIBUTE = "_RADIANCE"
ALBEDO_MATERIAL = "radiosity-albedo"
IRRADIANCE_ATTRIBUTE = "_IRRADIANCE"

_FLOAT, _USHORT, _UINT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_LINEAR, _CLAMP_TO_EDGE = 9729, 33071
_LINEAR_MIPMAP_LINEAR, _REPEAT = 9987, 10497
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


@dataclass(frozen=True)
class GltfTexture:
    """A base-colour texture for :func:`write_gltf`: UVs and an encoded image.

    Attributes
    ----------
    uv : (W, 2) float
        Texture coordinates of each vertex passed to :func:`write_gltf`, in
        [0, 1]; (0, 0) is the first row's first texel (glTF's convention).
    png : bytes
        The image, PNG encoded, exactly as it is to be stored.
    width, height : int
        Its size in texels.
    extras : dict
        Recorded in ``asset.extras.radiosity.lightmap`` (for instance the
        texels per scene unit and how the texels were encoded).
    """

    uv: np.ndarray
    png: bytes
    width: int
    height: int
    extras: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GltfAlbedo:
    """Albedo textures for :func:`write_gltf`: texture times irradiance on textured surfaces.

    A surface ``s`` with ``surface_image[s] = k >= 0`` is written with the
    image ``pngs[k]`` as its base colour texture and ``COLOR_0`` the
    irradiance term, so an unlit viewer's ``texture x COLOR_0`` is its
    radiance with the texture's detail (:func:`radiosity.pipeline.outputs.albedo_export`
    makes one from a solved result).

    Attributes
    ----------
    uv : (W, 2) float
        ``TEXCOORD_0`` of each vertex passed to :func:`write_gltf` (glTF's
        convention: ``v`` down the image), any range (the sampler repeats);
        read only on the textured surfaces' vertices.
    irradiance : (W, 3) float
        Irradiance over pi, ``H / pi = (B - E) / (pi rho)`` (W m^-2 sr^-1), at
        each vertex: what the albedo multiplies to give radiance; >= 0, read
        only on the textured surfaces' vertices.
    surface_image : (S,) int
        Per surface name, the index into ``pngs``, or -1 (drawn from
        ``COLOR_0`` alone, as without albedo textures).
    pngs : tuple of bytes
        Each albedo image, PNG encoded sRGB: the texels hold ``albedo / scale``.
    scales : tuple of float
        Each image's ``scale`` in (0, 1]: ``COLOR_0 = min(scale x H / pi x
        2 ** exposure, 1)``, so ``texture x COLOR_0`` is the radiance and
        clips where the brightest texel's radiance reaches 1.
    names : tuple of str
        Each image's name (the scene material's).
    """

    uv: np.ndarray
    irradiance: np.ndarray
    surface_image: np.ndarray
    pngs: tuple
    scales: tuple
    names: tuple


def _check_albedo(albedo, n_vertices: int, n_surfaces: int):
    """(uv float32 (W, 2), irradiance float64 (W, 3), surface_image (S,)) or one-line error."""
    if not isinstance(albedo, GltfAlbedo):
        raise RadiosityError("glTF export: albedo must be a GltfAlbedo (or None), got "
                             f"{type(albedo).__name__}")
    uv = np.asarray(albedo.uv, dtype=np.float64)
    irr = np.asarray(albedo.irradiance, dtype=np.float64)
    img = np.asarray(albedo.surface_image)
    if uv.shape != (n_vertices, 2) or irr.shape != (n_vertices, 3):
        raise RadiosityError(f"glTF export: albedo uv {uv.shape} and irradiance {irr.shape} must "
                             f"have one row per vertex ({n_vertices})")
    if img.shape != (n_surfaces,) or not (img.size == 0 or np.issubdtype(img.dtype, np.integer)):
        raise RadiosityError(f"glTF export: albedo surface_image must be ({n_surfaces},) integers")
    n = len(albedo.pngs)
    if len(albedo.scales) != n or len(albedo.names) != n:
        raise RadiosityError("glTF export: albedo pngs, scales and names differ in length")
    if img.size and (img.min() < -1 or img.max() >= n):
        raise RadiosityError(f"glTF export: albedo surface_image refers to an image out of "
                             f"range (there are {n})")
    if not all(isinstance(p, bytes) and p.startswith(b"\x89PNG") for p in albedo.pngs):
        raise RadiosityError("glTF export: an albedo texture is not PNG data")
    if not all(0 < float(x) <= 1 for x in albedo.scales):
        raise RadiosityError("glTF export: albedo scales must lie in (0, 1]")
    if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(irr))):
        raise RadiosityError("glTF export: albedo uv or irradiance is NaN or infinite")
    if np.any(irr < 0):
        raise RadiosityError("glTF export: irradiance is negative")
    if np.abs(uv).max(initial=0.0) > 1e6 or irr.max(initial=0.0) > np.finfo(np.float32).max:
        raise RadiosityError("glTF export: albedo uv or irradiance overflows 32-bit floats")
    return uv.astype(np.float32), irr, img.astype(np.int64)


def _check_texture(texture, n_vertices: int) -> np.ndarray:
    """The texture's UVs as float32 (W, 2), or a one-line error."""
    if not isinstance(texture, GltfTexture):
        raise RadiosityError("glTF export: texture must be a GltfTexture (or None), got "
                             f"{type(texture).__name__}")
    uv = np.asarray(texture.uv, dtype=np.float64)
    if uv.shape != (n_vertices, 2):
        raise RadiosityError(f"glTF export: the texture's uv has shape {uv.shape} but there are "
                             f"{n_vertices} vertices: pass the lightmap's own vertices, cells, "
                             "vertex_radiance and cell_surface")
    if not np.all(np.isfinite(uv)) or uv.min(initial=0.0) < -1e-6 or uv.max(initial=0.0) > 1 + 1e-6:
        raise RadiosityError("glTF export: lightmap UVs must lie in [0, 1]")
    if not texture.png.startswith(b"\x89PNG"):
        raise RadiosityError("glTF export: the texture is not PNG data")
    return np.clip(uv, 0.0, 1.0).astype(np.float32)


def gltf_document(vertices, cells, vertex_radiance, cell_surface, surface_names, *,
                  exposure: float = 0.0, texture: GltfTexture | None = None,
                  albedo: GltfAlbedo | None = None, vertex_attributes: dict | None = None,
                  extras: dict | None = None) -> tuple[dict, bytes]:
    """The glTF JSON (without ``buffers[0].uri``) and the binary buffer.

    Same parameters as :func:`write_gltf`; this is the part that touches no
    file, for callers that want to embed or stream the result.
    """
    more = _check_vertex_attributes(vertex_attributes, len(np.asarray(vertices)))
    try:
        exposure = float(exposure)
    except (TypeError, ValueError):
        raise RadiosityError(f"glTF export: exposure must be a number, got {exposure!r}") \
            from None
    try:
        gain = 2.0 ** exposure
    except OverflowError:
        gain = math.inf
    if not (math.isfinite(exposure) and math.isfinite(gain)):
        raise RadiosityError(f"glTF export: exposure {exposure} is out of range")
    vertices, cells, radiance, cell_surface, names = _check_inputs(
        vertices, cells, vertex_radiance, cell_surface, surface_names)
    if np.abs(radiance).max() > np.finfo(np.float32).max:
        raise RadiosityError("glTF export: vertex radiance overflows 32-bit floats")
    uv = _check_texture(texture, len(vertices)) if texture is not None else None
    if albedo is not None and texture is not None:
        raise RadiosityError("glTF export: a lightmap texture and albedo textures cannot be "
                             "written together")
    if albedo is not None:
        albedo_uv, irradiance, surface_image = _check_albedo(albedo, len(vertices), len(names))
    # glTF requires float COLOR_0 in [0, 1]: the display value at this exposure,
    # clipped as a screen clips it; _RADIANCE keeps the unclipped radiance.
    with np.errstate(over="ignore"):
        colours = np.minimum(radiance * gain, 1.0).astype(np.float32)
    hdr = radiance.astype(np.float32)

    buf = _Buffer()
    nodes, meshes = [], []
    for s, name in enumerate(names):
        sel = cell_surface == s
        if not np.any(sel):
            continue
        tris = triangulate_cells(cells[sel])[0]
        used, local = np.unique(tris, return_inverse=True)
        local = local.reshape(tris.shape)
        positions = vertices[used].astype(np.float32)
        pos = buf.add(positions, _FLOAT, "VEC3", _ARRAY_BUFFER, minmax=True)
        image = int(surface_image[s]) if albedo is not None else -1
        material_index = 0
        if image >= 0:
            # texture x COLOR_0 is the radiance: COLOR_0 the irradiance term times the
            # image's scale, at this exposure, clipped as an untextured COLOR_0 is
            with np.errstate(over="ignore"):
                factor = np.minimum(irradiance[used] * (float(albedo.scales[image]) * gain), 1.0)
            attributes = {"POSITION": pos,
                          "COLOR_0": buf.add(factor.astype(np.float32), _FLOAT, "VEC3",
                                             _ARRAY_BUFFER),
                          "TEXCOORD_0": buf.add(albedo_uv[used], _FLOAT, "VEC2", _ARRAY_BUFFER),
                          IRRADIANCE_ATTRIBUTE: buf.add(irradiance[used].astype(np.float32),
                                                        _FLOAT, "VEC3", _ARRAY_BUFFER)}
            material_index = 1 + image
        elif uv is None:
            attributes = {"POSITION": pos,
                          "COLOR_0": buf.add(colours[used], _FLOAT, "VEC3", _ARRAY_BUFFER)}
        else:
            attributes = {"POSITION": pos,
                          "TEXCOORD_0": buf.add(uv[used], _FLOAT, "VEC2", _ARRAY_BUFFER)}
        attributes[RADIANCE_ATTRIBUTE] = buf.add(hdr[used], _FLOAT, "VEC3", _ARRAY_BUFFER)
        for key, values in more.items():
            attributes[key] = buf.add(values[used], _FLOAT, "VEC3", _ARRAY_BUFFER)
        if len(used) <= _UINT16_MAX_VERTICES:
            idx = buf.add(local.reshape(-1).astype("<u2"), _USHORT, "SCALAR",
                          _ELEMENT_ARRAY_BUFFER)
        else:
            idx = buf.add(local.reshape(-1).astype("<u4"), _UINT, "SCALAR",
                          _ELEMENT_ARRAY_BUFFER)
        meshes.append({"name": name, "primitives": [{
            "attributes": attributes, "indices": idx, "material": material_index, "mode": 4}]})
        nodes.append({"name": name, "mesh": len(meshes) - 1})
    image_view = buf.add_bytes(texture.png) if texture is not None else None
    albedo_views = [buf.add_bytes(p) for p in albedo.pngs] if albedo is not None else []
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
    if albedo_views:
        # albedo maps repeat (texture coordinates outside [0, 1] tile), and are
        # minified through mipmaps: a fine texture seen from afar would alias
        doc["samplers"] = [{"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR,
                            "wrapS": _REPEAT, "wrapT": _REPEAT}]
        doc["images"] = [{"name": str(n), "bufferView": v, "mimeType": "image/png"}
                         for n, v in zip(albedo.names, albedo_views)]
        doc["textures"] = [{"name": str(n), "sampler": 0, "source": k}
                           for k, n in enumerate(albedo.names)]
        for k, (n, scale) in enumerate(zip(albedo.names, albedo.scales)):
            doc["materials"].append({
                "name": f"{ALBEDO_MATERIAL} {n}",
                "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                                         "baseColorTexture": {"index": k},
                                         "metallicFactor": 0.0, "roughnessFactor": 1.0},
                "extensions": {"KHR_materials_unlit": {}},
                "extras": {"radiosity": {"albedo_scale": float(scale)}},
            })
    more_extras = extras
    extras = {"exposure": exposure, "radiance_attribute": RADIANCE_ATTRIBUTE}
    if albedo_views:
        extras["irradiance_attribute"] = IRRADIANCE_ATTRIBUTE
    if image_view is not None:
        extras["lightmap"] = {"texture": 0, "width": int(texture.width),
                              "height": int(texture.height), **texture.extras}
    doc["asset"]["extras"] = {"radiosity": {**(more_extras or {}), **extras}}
    return doc, bytes(buf.data)


def _check_vertex_attributes(attributes, n_vertices: int) -> dict:
    """Extra per-vertex VEC3 float attributes: ``_NAME`` -> (W, 3) finite float32."""
    out = {}
    for key, values in (attributes or {}).items():
        if not (isinstance(key, str) and key.startswith("_") and key != RADIANCE_ATTRIBUTE):
            raise RadiosityError(f"glTF export: an extra vertex attribute's name must start "
                                 f"with '_' (application-specific), got {key!r}")
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (n_vertices, 3) or not np.all(np.isfinite(v)) \
                or np.abs(v).max(initial=0) > np.finfo(np.float32).max:
            raise RadiosityError(f"glTF export: vertex attribute {key} must be finite "
                                 f"(W, 3) float32 values, one per vertex")
        out[key] = v.astype(np.float32)
    return out


def _glb(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)              # JSON chunk padded with spaces
    binary += b"\0" * (-len(binary) % 4)
    length = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", GLB_MAGIC, 2, length),
                     struct.pack("<II", len(text), _CHUNK_JSON), text,
                     struct.pack("<II", len(binary), _CHUNK_BIN), binary])


def check_export_path(path) -> Path:
    """``path`` as a Path if it names a format :func:`write_gltf` writes, else one-line error.

    Lets a caller refuse a bad ``--export`` before a long solve.
    """
    path = as_path(path, "the export path")
    if path.suffix.lower() not in EXPORT_FORMATS:
        raise RadiosityError(f"{path}: unsupported export type '{path.suffix or '(none)'}' "
                             "(use .glb or .gltf)")
    return path


def write_gltf(path, vertices, cells, vertex_radiance, cell_surface, surface_names, *,
               exposure: float = 0.0, texture: GltfTexture | None = None,
               albedo: GltfAlbedo | None = None, vertex_attributes: dict | None = None,
               extras: dict | None = None) -> Path:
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
    texture : GltfTexture, optional
        A base-colour texture (a baked lightmap, from :func:`radiosity.pipeline.outputs.
        lightmap_texture`): write ``TEXCOORD_0`` and the texture instead of
        ``COLOR_0``. The other arrays must then be the lightmap's own
        (``vertices``, ``cells``, ``vertex_radiance``, ``cell_surface``).
    albedo : GltfAlbedo, optional
        Albedo textures: each textured surface gets its image, ``TEXCOORD_0``
        and ``COLOR_0`` the irradiance term (scaled, exposed, clipped), so a
        viewer shows texture x irradiance; ``_IRRADIANCE`` holds ``H / pi``
        unclipped. Not with ``texture``.
    vertex_attributes : dict of str to (W, 3) array_like, optional
        More per-vertex float VEC3 attributes, each name starting with ``_``
        (the light groups' radiance: :func:`radiosity.studies.relighting.export_basis`).
    extras : dict, optional
        More fields of ``asset.extras.radiosity`` (JSON values; the fields
        written here take precedence).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RadiosityError
        One line: an unsupported extension, inconsistent arrays, NaN, negative
        radiance, a texture that does not fit the vertices, or a file that
        cannot be written.
    """
    path = check_export_path(path)
    ext = path.suffix.lower()
    doc, binary = gltf_document(vertices, cells, vertex_radiance, cell_surface, surface_names,
                                exposure=exposure, texture=texture, albedo=albedo,
                                vertex_attributes=vertex_attributes, extras=extras)
    if ext == ".glb":
        data = _glb(doc, binary)
    else:
        doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                    + base64.b64encode(binary).decode("ascii"))
        data = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
    atomic_write_bytes(path, data)
    return path
