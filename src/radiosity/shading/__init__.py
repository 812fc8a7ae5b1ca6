"""Shading: turn per-element solution values into something the rasterizer draws.

The rasterizer draws cells with per-vertex values interpolated linearly
(perspective-correct), or one constant per cell. Every interpolation mode is a
function ``mesh, element_values, *, crease_angle_deg -> Shading`` registered in
:data:`INTERPOLATIONS`, and :func:`shade` is the one place a mode is picked
(the renderer and the glTF export both call it):

- ``flat``: each element constant (``cell_values``; :func:`flat_shading`);
- ``gouraud``: element values averaged to the vertices, split at creases
  (:func:`vertex_values`), drawn with linear interpolation
  (:func:`gouraud_shading`);
- ``cubic``: the Gouraud vertex values interpolated C1 (Clough-Tocher) and
  sampled on each element tessellated into 3 x 3 sub-cells
  (:func:`radiosity.shading.cubic.cubic_shading`); ``cell_element`` maps the
  sub-cells back to elements.

The renderer stays linear: a higher-order mode returns a finer
:class:`Shading`. Add one with ``INTERPOLATIONS[name] = fn``.

Values are passed through unchanged (the maps are linear): pass radiance
L = B / pi to get an image of radiance.
"""

from __future__ import annotations

from typing import Callable

from ..errors import RadiosityError
from .cubic import cubic_shading
from .vertex import Shading, flat_shading, gouraud_shading, vertex_values

__all__ = ["Shading", "shade", "INTERPOLATIONS", "vertex_values", "flat_shading",
           "gouraud_shading", "cubic_shading"]

INTERPOLATIONS: dict[str, Callable[..., Shading]] = {
    "flat": flat_shading,
    "gouraud": gouraud_shading,
    "cubic": cubic_shading,
}


def shade(mesh, element_values, interpolation: str = "gouraud", *,
          crease_angle_deg: float = 30.0) -> Shading:
    """Build display geometry and values for one interpolation mode.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_values : (E,) or (E, C) array_like
        One value per element, e.g. radiance L = B / pi per RGB channel.
    interpolation : str
        A key of :data:`INTERPOLATIONS`: ``"flat"``, ``"gouraud"`` or ``"cubic"``.
    crease_angle_deg : float
        Gouraud and cubic: normals differing by more than this, in degrees,
        are not averaged.

    Returns
    -------
    Shading

    Raises
    ------
    RadiosityError
        For a mode not in :data:`INTERPOLATIONS`.
    """
    try:
        fn = INTERPOLATIONS[interpolation]
    except KeyError:
        known = ", ".join(sorted(INTERPOLATIONS))
        raise RadiosityError(f"unknown interpolation '{interpolation}' (use {known})") from None
    return fn(mesh, element_values, crease_angle_deg=crease_angle_deg)
