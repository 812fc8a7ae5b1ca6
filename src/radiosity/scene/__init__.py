"""The scene model: named surfaces of planar polygons, their materials, a camera.

:mod:`.material`, :mod:`.surface`, :mod:`.camera`, :mod:`.model` (the Scene, units, scale),
:mod:`.two_sided`, :mod:`.texture`; the names below are the model's public vocabulary,
so ``from radiosity.scene import Scene, Surface`` names them here.

Units are stated once here and kept everywhere:

- lengths are in scene units (the Cornell box is in millimetres);
- ``Material.emission`` is emitted *radiance* L_e (W sr^-1 m^-2 per channel, as
  MTL ``Ke`` and glTF ``emissiveFactor * emissive_strength``, like pbrt and
  Mitsuba); the radiosity equation works in radiosity B = pi L;
- ``Material.diffuse`` is the Lambertian reflectance rho in [0, 1) per RGB channel
  (a value of 1 or more is capped at :data:`MAX_REFLECTANCE`, with a warning).

Surfaces are one-sided unless marked two-sided: the front is the side from which
the polygon's vertices run counter-clockwise (the OBJ and glTF convention). The
back of a one-sided surface is opaque and black: it blocks light and reflects
none. A two-sided surface (``Surface.two_sided``, glTF ``doubleSided``) is lit
on both sides, each with its own radiosity: before meshing,
:func:`expand_two_sided` gives it a back copy, named ``"<name> (back)"``, with
the winding reversed and moved :func:`two_sided_offset` behind the front, so
that every later stage sees two ordinary one-sided surfaces back to back.

Polygons are stored struct-of-arrays, as in a CSR matrix: ``face_offsets[k]`` to
``face_offsets[k + 1]`` index ``face_vertices``, whose entries index
``vertices``. A Cornell box wall is one 4-gon; an OBJ object is many triangles.
"""

from .camera import Camera
from .material import MAX_REFLECTANCE, Material
from .model import LENGTH_UNITS, MAX_EXTENT, MIN_EXTENT, Scene, check_scale
from .surface import (Surface, fan_triangles, first_copies, polygon_area_vectors, surface_mean_albedo,
                      surface_mean_map)
from .two_sided import BACK_SUFFIX, back_to_back, expand_two_sided, two_sided_offset

__all__ = [
    "Material", "Surface", "Camera", "Scene", "polygon_area_vectors", "check_scale", "MIN_EXTENT",
    "MAX_EXTENT", "MAX_REFLECTANCE", "LENGTH_UNITS", "expand_two_sided", "two_sided_offset",
    "back_to_back",
    "BACK_SUFFIX", "fan_triangles", "surface_mean_albedo", "surface_mean_map", "first_copies",
]
