"""Scene loaders and image writers.

:func:`load_scene` takes a built-in scene name or a path to an OBJ, glTF or GLB
file and returns a :class:`~radiosity.scene.Scene`, or raises
:class:`~radiosity.errors.RadiosityError` with one clear line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import ArgumentError, RadiosityError, SceneError, type_name
from ..scene import Scene
from .atomic import as_path
from .builtin import BUILTIN_SCENES, builtin_scene
from .confine import recording_files

__all__ = ["load_scene", "BUILTIN_SCENES"]

LOADERS = {".obj": "obj", ".gltf": "gltf", ".glb": "gltf"}


def load_scene(spec: str | Path, *, allow_outside_files: bool = False) -> Scene:
    """Load a scene from a built-in name (``cornell-box``, ``office:40``) or a file path.

    Parameters
    ----------
    spec : str or Path
        A built-in scene's name (:data:`BUILTIN_SCENES`: ``cornell-box``,
        ``two-rooms``, ``office``), ``office:N`` for an office floor of N rooms
        (1 to 10,000), or a ``.obj`` (with its MTL libraries), ``.gltf`` or
        ``.glb`` file. A file that exists is read even when its name looks
        like ``office:N``.
    allow_outside_files : bool
        Let the file refer to files outside its own folder (glTF buffers and
        images, OBJ ``mtllib`` and textures): for trusted files only. Without
        it such a reference is refused (:mod:`radiosity.io.confine`).

    Returns
    -------
    Scene
        Lengths in the file's units; emission as radiance, W sr^-1 m^-2. Its
        ``source_files`` are the scene file and every file it referred to
        (:func:`radiosity.io.confine.recording_files`), resolved.

    Raises
    ------
    RadiosityError
        One line: unknown name, bad ``office:N``, unsupported type, missing or
        malformed file.
    """
    if not isinstance(allow_outside_files, (bool, np.bool_)):
        raise ArgumentError(f"allow_outside_files must be True or False, "
                            f"got {type_name(allow_outside_files)}")
    if isinstance(spec, str) and (spec in BUILTIN_SCENES or not Path(spec).exists()):
        scene = builtin_scene(spec)
        if scene is not None:
            return scene
    path = as_path(spec, "the scene")
    ext = path.suffix.lower()
    if ext not in LOADERS:
        known = ", ".join(sorted(BUILTIN_SCENES)) + ", office:N"
        if not path.suffix and not path.exists():
            raise RadiosityError(f"unknown scene '{spec}': not a file and not a built-in ({known})")
        raise RadiosityError(
            f"{path}: unsupported file type '{path.suffix or '(none)'}' (use .obj, .gltf or .glb)")
    if not path.exists():
        raise RadiosityError(f"{path}: no such file")
    if not path.is_file():
        # a folder, FIFO or device: refused before anything opens it (a FIFO would block)
        raise SceneError(f"{path}: not a regular file")
    if LOADERS[ext] == "obj":
        from .obj import load_obj as loader
    else:
        from .gltf import load_gltf as loader
    with recording_files() as read:
        scene = loader(path, allow_outside_files=allow_outside_files)
    main = Path(os.path.realpath(path))
    scene.source_files = (main, *[p for p in read if p != main])
    return scene
