"""A basis as an open ``.npz`` file (no pickle): its header, checksum and arrays (docs/relight.md)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import numpy as np

from ... import __version__
from ...errors import ArgumentError, RadiosityError, type_name
from .groups import LightGroup
from .basis import Basis, MESH_ARRAYS, MESH_OPTIONAL



#: The ``format`` field of a saved basis's header, and its version; a file of
#: another format or version (or written by another program version) is refused.
FORMAT = "radiosity-basis"
FORMAT_VERSION = 1


# --------------------------------------------------------------------------- #
# Files
# --------------------------------------------------------------------------- #

_BASIS_ARRAYS = ("patch_radiosity", "element_radiosity", "images")


def _jsonable(x):
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    raise TypeError(f"not JSON: {type(x).__name__}")


def _settings_record(settings) -> dict:
    groups = ("mesh", "form_factors", "solve", "refine", "render")
    out = {}
    for g in groups:
        d = dataclasses.asdict(getattr(settings, g))
        out[g] = json.loads(json.dumps(d, default=_jsonable))
    return out


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_basis(basis: Basis, path) -> "os.PathLike":
    """Write ``basis`` to ``path`` (``.npz``), atomically; docs/relight.md gives the format.

    Plain numpy arrays (no pickled objects) and a ``header`` array of UTF-8
    JSON: format and version, program version, the groups, the settings, the
    camera, the scene's hash, and a SHA-256 of every array.

    Returns
    -------
    Path
        The path written.
    """
    from ...io.atomic import atomic_path, check_output_path

    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis, got {type_name(basis)}")
    path = check_output_path(path)
    if path.suffix.lower() != ".npz":
        raise RadiosityError(f"{path}: a relighting basis is written as .npz")
    m = basis.get_mesh()
    arrays = {name: np.asarray(getattr(m, name)) for name in MESH_ARRAYS}
    for name in MESH_OPTIONAL:
        v = getattr(m, name)
        if v is not None:
            arrays[name] = np.asarray(v)
    arrays.update(patch_radiosity=np.asarray(basis.patch_radiosity, dtype=np.float64),
                  element_radiosity=np.asarray(basis.element_radiosity, dtype=np.float64),
                  images=np.asarray(basis.images, dtype=np.float32))
    c = basis.camera
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "program": "radiosity", "program_version": __version__,
        "groups": [{"name": g.name, "materials": list(g.materials), "lights": list(g.lights)}
                   for g in basis.groups],
        "surface_names": list(m.surface_names), "surface_materials": list(m.surface_materials),
        "camera": {"position": list(c.position), "look_at": list(c.look_at), "up": list(c.up),
                   "fov": c.fov, "width": c.width, "height": c.height},
        "settings": basis.settings_record if basis.settings is None
        else _settings_record(basis.settings),
        "scene": {"hash": basis.scene_hash, "exposure": basis.scene_exposure,
                  "needs_scene": basis.needs_scene},
        "arrays": {name: {"dtype": a.dtype.str, "shape": list(a.shape)}
                   for name, a in arrays.items()},
        "checksum": _checksum(arrays),
    }
    text = json.dumps(header, default=_jsonable).encode("utf-8")
    arrays["header"] = np.frombuffer(text, dtype=np.uint8)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    return path


def _refuse(path, why: str):
    raise RadiosityError(f"{path}: {why}")


def read_header(path) -> tuple[dict, dict]:
    """The header (dict) and arrays of a saved basis, checked; one RadiosityError line if not one.

    Refused: a file that is not a readable ``.npz`` of this format, another
    format version or program version (stale: solve again), or arrays that
    differ from what the header says (a damaged or changed file).
    """
    from ...io.atomic import as_path

    path = as_path(path, "result file")
    if not path.is_file():
        _refuse(path, "no such file" if not path.exists() else "not a file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except Exception as e:  # noqa: BLE001 - any unreadable file gets the same one line
        _refuse(path, f"not a radiosity result file (not a readable .npz: "
                      f"{type(e).__name__})")
    raw = arrays.pop("header", None)
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        _refuse(path, "not a radiosity result file (no header)")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        _refuse(path, "damaged radiosity result file (its header is not JSON)")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        _refuse(path, "not a radiosity result file (another format)")
    if header.get("format_version") != FORMAT_VERSION:
        _refuse(path, f"stale result file: format version {header.get('format_version')!r}, "
                      f"this program reads version {FORMAT_VERSION}; solve the scene again "
                      "(radiosity render SCENE --save-result FILE.npz)")
    if header.get("program_version") != __version__:
        _refuse(path, f"stale result file: written by radiosity "
                      f"{header.get('program_version')!r}, this is {__version__}; solve the "
                      "scene again (radiosity render SCENE --save-result FILE.npz)")
    try:
        listed = header["arrays"]
        same = set(listed) == set(arrays) and all(
            arrays[n].dtype.str == listed[n]["dtype"] and list(arrays[n].shape) == listed[n]["shape"]
            for n in listed)
        ok = same and header["checksum"] == _checksum(arrays)
    except (KeyError, TypeError):
        ok = False
    if not ok:
        _refuse(path, "damaged or changed radiosity result file (its arrays do not match "
                      "its header's checksum)")
    return header, arrays


def load_basis(path) -> Basis:
    """Read a basis written by :func:`save_basis`; refused with one RadiosityError line if stale,
    foreign or damaged (:func:`read_header`).

    The loaded basis has no scene (``scene`` None) and no ``result``;
    :func:`relight` mixes its images, or renders its mesh through another
    camera (with the scene where ``needs_scene``).
    """
    from ...scene import Camera

    header, arrays = read_header(path)
    try:
        k = len(header["groups"])
        groups = [LightGroup(g["name"], tuple(g["materials"]), tuple(g["lights"]))
                  for g in header["groups"]]
        mesh = {n: arrays[n] for n in MESH_ARRAYS}
        mesh.update({n: arrays[n] for n in MESH_OPTIONAL if n in arrays},
                    surface_names=list(header["surface_names"]),
                    surface_materials=list(header["surface_materials"]))
        n_patches, n_elements = len(mesh["patches"]), len(mesh["elements"])
        camera = Camera(**{key: tuple(v) if isinstance(v, list) else v
                           for key, v in header["camera"].items()})
        record = header["settings"]
        ok = all(isinstance(record.get(g), dict) for g in ("mesh", "render"))
        shapes_ok = (arrays["patch_radiosity"].shape == (k, n_patches, 3)
                     and arrays["element_radiosity"].shape == (k, n_elements, 3)
                     and arrays["images"].shape == (k, camera.height, camera.width, 3)) and ok
        scene = header["scene"]
    except (KeyError, TypeError, ValueError, IndexError, RadiosityError):
        shapes_ok = False
    if not shapes_ok:
        _refuse(path, "damaged radiosity result file (its header and arrays disagree)")
    return Basis(groups, None, arrays["patch_radiosity"], arrays["element_radiosity"],
                 arrays["images"], camera, None, scene=None, scene_hash=scene["hash"],
                 scene_exposure=scene["exposure"], needs_scene=bool(scene["needs_scene"]),
                 mesh_arrays=mesh, settings_record=record)
