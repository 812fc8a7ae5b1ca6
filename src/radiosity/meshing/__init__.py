"""Meshing: scene surfaces to patches and elements."""

from .mesh import Mesh
from .uniform import (DEFAULT_PATCHES, check_element_split, check_mesh_size, max_edge_for_patches,
                      mesh_scene, resolve_max_edge)

__all__ = ["Mesh", "mesh_scene", "max_edge_for_patches", "DEFAULT_PATCHES", "check_mesh_size",
           "check_element_split", "resolve_max_edge"]
