"""The scene model: materials, surfaces, the camera, units and two-sided surfaces (:mod:`.model`), textures (:mod:`.texture`).

Every stage reads a :class:`Scene`; the names below are the model's public
vocabulary, so ``from radiosity.scene import Scene, Surface`` names them here.
"""

from .model import (
    Material, Surface, Camera, Scene, polygon_area_vectors, check_scale, MIN_EXTENT, MAX_EXTENT,
    MAX_REFLECTANCE, LENGTH_UNITS, expand_two_sided, two_sided_offset, BACK_SUFFIX, fan_triangles,
    surface_mean_albedo, surface_mean_map, first_copies,
)

__all__ = [
    "Material", "Surface", "Camera", "Scene", "polygon_area_vectors", "check_scale", "MIN_EXTENT",
    "MAX_EXTENT", "MAX_REFLECTANCE", "LENGTH_UNITS", "expand_two_sided", "two_sided_offset",
    "BACK_SUFFIX", "fan_triangles", "surface_mean_albedo", "surface_mean_map", "first_copies",
]
