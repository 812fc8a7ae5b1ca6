"""Meshing, a priori: scene surfaces to patches and elements.

:func:`mesh` is the stage's entry: a uniform mesh (:mod:`.uniform`), or one
cut along the scene's discontinuity lines first (:mod:`.discontinuity`).
Refinement after a solve is a later stage (:mod:`radiosity.refine`).
"""

from .mesh import Mesh
from .uniform import (DEFAULT_PATCHES, check_element_split, check_mesh_size, max_edge_for_patches,
                      mesh_scene, resolve_max_edge)

__all__ = ["Mesh", "mesh", "mesh_scene", "max_edge_for_patches", "DEFAULT_PATCHES",
           "check_mesh_size", "check_element_split", "resolve_max_edge"]


def mesh(scene, *, max_edge: float | None = None, patches: int | None = None,
         element_split: int = 1, discontinuities: bool = False) -> Mesh:
    """Mesh a scene into patches and elements.

    Parameters
    ----------
    scene : radiosity.scene.Scene
    max_edge : float, optional
        Longest patch edge, in scene units.
    patches : int, optional
        Target total number of patches instead (met to within a few percent);
        neither gives :data:`DEFAULT_PATCHES`.
    element_split : int
        Each patch is cut into ``element_split**2`` elements.
    discontinuities : bool
        Cut the surfaces along contact lines and shadow boundaries of the
        emitters first (:func:`radiosity.meshing.discontinuity.discontinuity_mesh`).

    Returns
    -------
    Mesh
        Patches (P, 4) and elements (E, 4) as corner indices into
        ``vertices`` (V, 3), scene units.
    """
    if discontinuities:
        from .discontinuity import discontinuity_mesh
        return discontinuity_mesh(scene, max_edge=max_edge, patches=patches,
                                  element_split=element_split)
    return mesh_scene(scene, max_edge=max_edge, patches=patches, element_split=element_split)
