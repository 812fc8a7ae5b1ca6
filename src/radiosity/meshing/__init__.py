"""Meshing: scene surfaces to patches and elements."""

from .mesh import Mesh, cell_geometry
from .uniform import DEFAULT_PATCHES, max_edge_for_patches, mesh_scene

__all__ = ["Mesh", "cell_geometry", "mesh_scene", "max_edge_for_patches", "DEFAULT_PATCHES"]
