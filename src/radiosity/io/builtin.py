"""Built-in scenes, shipped inside the package (no files outside it needed)."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np

from ..errors import SceneError
from ..scene import Camera, Material, Scene, Surface
from .procedural import OFFICE_MAX_ROOMS, office, two_rooms

__all__ = ["BUILTIN_SCENES", "BUILTIN_HELP", "builtin_scene", "cornell_box", "two_rooms", "office"]

# Reflectances and emission as in Bitterli's and McGuire's RGB Cornell box.
_CORNELL_MATERIALS = {
    "white": Material("white", diffuse=(0.725, 0.71, 0.68)),
    "red": Material("red", diffuse=(0.63, 0.065, 0.05)),
    "green": Material("green", diffuse=(0.14, 0.45, 0.091)),
    "light": Material("light", diffuse=(0.78, 0.78, 0.78), emission=(17.0, 12.0, 4.0)),
}
_LIGHT_DROP_MM = 0.5      # the light is coplanar with the ceiling in the data; Mitsuba lowers it


def cornell_box() -> Scene:
    """The measured Cornell box (millimetres, y up), with its standard camera."""
    data = json.loads(resources.files("radiosity").joinpath("data/cornell_box.json").read_text())
    surfaces = []
    for name, s in data["surfaces"].items():
        v = np.array(s["vertices"], dtype=np.float64)
        if name == "light":
            v[:, 1] -= _LIGHT_DROP_MM
        if s.get("max_offplane_deviation_mm", 0.0) > 0:
            # not planar (the left wall is 0.8 mm off): two triangles, both planar
            surfaces.append(Surface.from_triangles(name, s["material"], v, [[0, 1, 2], [0, 2, 3]]))
        else:
            surfaces.append(Surface.from_polygons(name, s["material"], [v]))
    for name, b in data["blocks"].items():
        faces = [f["vertices"] for f in b["faces_top_then_sides"]]
        surfaces.append(Surface.from_polygons(name, b["material"], faces))
    cam = data["camera"]
    pos = np.array(cam["position"], dtype=np.float64)
    camera = Camera(position=tuple(pos), look_at=tuple(pos + np.array(cam["direction"])),
                    up=tuple(cam["up"]), fov=float(cam["equivalent_fov_deg"]),
                    width=256, height=256)
    return Scene(surfaces, dict(_CORNELL_MATERIALS), camera, name="cornell-box", exposure=0.0, units="mm")


BUILTIN_SCENES = {"cornell-box": cornell_box, "two-rooms": two_rooms, "office": office}
"""Built-in scenes by name; each loader called with no argument gives the default scene."""

SIZED_SCENES = {"office": office}
"""Built-ins that take a size, spelt ``NAME:N`` (``office:40``)."""

BUILTIN_HELP = "cornell-box, two-rooms, office or office:N for N rooms"
"""The built-in names as help texts list them."""


def builtin_scene(spec: str) -> Scene | None:
    """The built-in scene a spec names (``cornell-box``, ``office``, ``office:40``), or None.

    Raises
    ------
    SceneError
        ``NAME:N`` for a built-in that takes no size, or a size that is not a
        whole number in range: one line.
    """
    if spec in BUILTIN_SCENES:
        return BUILTIN_SCENES[spec]()
    name, sep, size = spec.partition(":")
    if not sep or name not in BUILTIN_SCENES:
        return None
    if name not in SIZED_SCENES:
        raise SceneError(f"scene '{spec}': the built-in '{name}' takes no size")
    text = size.strip()
    if not (text.isascii() and text.isdigit()) or not 1 <= int(text) <= OFFICE_MAX_ROOMS:
        raise SceneError(f"scene '{spec}': N in {name}:N must be a whole number of rooms "
                         f"from 1 to {OFFICE_MAX_ROOMS}, got '{size}'")
    return SIZED_SCENES[name](int(text))
