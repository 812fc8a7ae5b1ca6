"""A basis as a glTF with each group's radiance as a vertex attribute, and its display exposure."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ...errors import ArgumentError, RadiosityError, type_name
from .groups import group_strengths
from .basis import Basis



#: ``asset.extras.radiosity`` field of an export with light groups; each group's
#: radiance at strength 1 is the vertex attribute ``_RADIANCE_<k>``.
GROUPS_EXTRA = "light_groups"


def export_basis(basis: Basis, path, strengths: Mapping | None = None, *,
                 interpolation: str | None = None, crease_angle_deg: float | None = None,
                 exposure: float = 0.0):
    """A lit glTF/GLB carrying each light group's radiance, for a viewer to mix live.

    The usual export (:func:`radiosity.io.gltf.write_gltf`: ``COLOR_0`` and
    ``_RADIANCE``, here of the mix at ``strengths``), plus one float VEC3
    vertex attribute ``_RADIANCE_<k>`` per group ``k``: that group's radiance
    at strength 1, W sr^-1 m^-2. ``asset.extras.radiosity.light_groups``
    lists ``{"name", "attribute", "members", "strength"}`` in order; the
    built-in viewer (``radiosity view``) gives each a slider. Vertex colours
    only (no lightmap, no albedo textures).

    Parameters
    ----------
    basis : Basis
    path : str or Path
        ``.glb`` or ``.gltf``.
    strengths : mapping, optional
        As for :func:`relight`: the mix ``COLOR_0``/``_RADIANCE`` show and
        the sliders start at.
    interpolation, crease_angle_deg : optional
        As for :func:`radiosity.export`; None: the run's.
    exposure : float
        Stops of ``COLOR_0``.

    Returns
    -------
    Path
    """
    from ...io.gltf import write_gltf
    from ...shading import shade

    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis, got {type_name(basis)}")
    s = group_strengths(basis.names, strengths)
    mesh = basis.get_mesh()
    interp = interpolation or basis.render_option("interpolation")
    crease = basis.render_option("crease_angle_deg") if crease_angle_deg is None \
        else crease_angle_deg
    per_group, first = [], None
    for g in range(len(basis.groups)):
        sh = shade(mesh, basis.element_radiosity[g] / np.pi, interp, crease_angle_deg=crease)
        if sh.cell_values is not None:
            sh = sh.unshared()          # glTF interpolates vertex colours
        if first is None:
            first = sh
        elif sh.vertices.shape != first.vertices.shape or not np.array_equal(sh.cells,
                                                                             first.cells):
            raise RadiosityError("glTF export of light groups: the shading mesh differs "
                                 "between groups (use --interpolation gouraud or flat)")
        per_group.append(np.asarray(sh.vertex_values, dtype=np.float64))
    mix = np.einsum("kvc,kc->vc", np.stack(per_group), s)
    attributes = {f"_RADIANCE_{g}": v for g, v in enumerate(per_group)}
    extras = {GROUPS_EXTRA: [{"name": grp.name, "attribute": f"_RADIANCE_{g}",
                              "members": list(grp.members), "strength": s[g].tolist()}
                             for g, grp in enumerate(basis.groups)]}
    return write_gltf(path, first.vertices, first.cells, mix,
                      mesh.element_surface[first.cell_element], mesh.surface_names,
                      exposure=exposure, vertex_attributes=attributes, extras=extras)


def display_stops(basis: Basis, image: np.ndarray, exposure=None, tonemap: str = "clamp"
                  ) -> tuple[float, str]:
    """Stops a PNG of a relit image is written with, as :func:`radiosity.pipeline.runner.display_exposure`."""
    from ...raster.tonemap import resolve_exposure

    if exposure is None:
        exposure = basis.render_option("exposure")
    return resolve_exposure(image, exposure, tonemap, basis.scene_exposure)
