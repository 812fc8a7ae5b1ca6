"""Meshing: scene surfaces to patches and elements."""

from .mesh import Mesh
from .uniform import DEFAULT_PATCHES, max_edge_for_patches, mesh_scene

__all__ = ["Mesh", "mesh_scene", "max_edge_for_patches", "DEFAULT_PATCHES"]
