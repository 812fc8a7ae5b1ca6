"""Relighting: the image of any mix of the groups' strengths, without touching the form factors."""

from __future__ import annotations

from typing import TYPE_CHECKING, Mapping

import numpy as np

from ...errors import ArgumentError, RadiosityError, type_name
from ...pipeline.options import OptionsError
from .groups import group_strengths, scale_emitters, scaled_mesh, surface_scale
from .basis import Basis, scene_hash

if TYPE_CHECKING:
    from ...scene import Camera, Scene


# --------------------------------------------------------------------------- #
# Relighting
# --------------------------------------------------------------------------- #


def relight(basis: Basis, strengths: Mapping | None = None, camera: "Camera | None" = None,
            scene: "Scene | None" = None) -> np.ndarray:
    """The image of a mix of the light groups, without touching the form factors.

    Parameters
    ----------
    basis : Basis
        From :func:`solve_basis` or :func:`load_basis`.
    strengths : mapping of str to float or (3,) array_like, optional
        Group name -> strength (1: as the scene gives it; a number, or an RGB
        colour), each >= 0; a group not named keeps 1.
    camera : Camera, optional
        None (or the basis's camera): the weighted sum of the group images.
        Another camera: the mixed element radiosity rendered through it.
    scene : Scene, optional
        For a loaded basis rendered through another camera when its scene has
        textures, a sky or specular materials (``basis.needs_scene``): the
        scene it was solved from (refused unless its hash matches).

    Returns
    -------
    ndarray, (H, W, 3), float32
        Radiance per pixel, W m^-2 sr^-1 (linear).

    Raises
    ------
    OptionsError
        An unknown group, or a negative, non-finite or malformed strength.
    RadiosityError
        Another camera for a loaded basis that needs its scene, without it or
        with another scene.
    """
    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis (from solve_basis or "
                            f"load_basis), got {type_name(basis)}")
    s = group_strengths(basis.names, strengths)
    if camera is None or camera == basis.camera:
        # radiance is linear in the strengths: the group images, weighted
        image = np.einsum("khwc,kc->hwc", basis.images, s.astype(np.float32))
        return np.ascontiguousarray(image, dtype=np.float32)
    from ...scene import Camera

    if not isinstance(camera, Camera):
        raise ArgumentError(f"camera must be a radiosity Camera or None, got {type_name(camera)}")
    element_b = np.einsum("kec,kc->ec", basis.element_radiosity, s)
    patch_b = np.einsum("kpc,kc->pc", basis.patch_radiosity, s)
    settings = basis.get_settings().replace(camera=camera)
    sc = basis.scene
    if sc is None and scene is not None:
        from ...scene import expand_two_sided

        sc = expand_two_sided(scene, settings.mesh.two_sided, OptionsError)
        if scene_hash(sc) != basis.scene_hash:
            raise RadiosityError("the scene given is not the one the basis was solved from "
                                 "(its geometry, materials or lights differ)")
    if sc is None:
        if basis.needs_scene:
            raise RadiosityError("rendering this basis through another camera needs its scene "
                                 "(it has textures, a sky, specular materials or the direct "
                                 "image pass): pass the scene (--scene)")
        return _diffuse_image(basis.get_mesh(), element_b / np.pi, camera, settings)
    from ...pipeline.runner import Result, render

    mix = scale_emitters(sc, basis.groups, s, drop_dark=True)
    mesh = basis.get_mesh()
    mesh = scaled_mesh(mesh, surface_scale(mesh, basis.groups, s))
    part = Result(mix, mesh, None, None, patch_b, {}, element_radiosity=element_b,
                  settings=settings)
    return render(part, settings=settings)


def _diffuse_image(mesh, element_radiance, camera, settings) -> np.ndarray:
    """The diffuse pass alone (an untextured scene without sky or specular materials)."""
    from ...raster import render_image
    from ...scene import back_to_back
    from ...shading import shade

    ro = settings.render
    sh = shade(mesh, element_radiance, ro.interpolation, crease_angle_deg=ro.crease_angle_deg)
    sided = back_to_back(mesh.surface_names)      # no scene here: by the back copies' names
    return render_image(camera, sh.vertices, sh.cells, sh.vertex_values, spp=ro.spp,
                        flat_values=sh.cell_values,
                        front_only=sided[mesh.element_surface[sh.cell_element]])
