"""Shading: turn per-element solution values into something the rasterizer draws.

The rasterizer draws cells with per-vertex values interpolated linearly
(perspective-correct), or one constant per cell. Every interpolation mode is a
function ``mesh, element_values, **options -> Shading`` registered in
:data:`INTERPOLATIONS`:

- ``flat``: each element constant (``cell_values``);
- ``gouraud``: element values averaged to the vertices, split at creases
  (:func:`vertex_radiosity`), drawn with linear interpolation.

Extension point for ``cubic`` (or any higher-order reconstruction): the renderer
stays linear. A cubic mode tessellates each element into k x k sub-cells,
evaluates its interpolant at the sub-vertices and returns them as a finer
:class:`Shading` (``cell_element`` maps sub-cells back to elements); register it
with ``INTERPOLATIONS["cubic"] = shade_cubic``.

Values are passed through unchanged (the maps are linear): pass radiance
L = B / pi to get an image of radiance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import RadiosityError
from .vertex import flat_values, vertex_radiosity

__all__ = ["Shading", "shade", "INTERPOLATIONS", "vertex_radiosity", "flat_values"]


@dataclass(frozen=True)
class Shading:
    """Display geometry and values, ready for ``render_image``.

    Attributes
    ----------
    vertices : (W, 3) float64
        Positions in scene units.
    cells : (N, 4) int64
        Quads or triangles (-1 last) into ``vertices``, counter-clockwise from the front.
    vertex_values : (W, C) float64 or None
        Per-vertex values to interpolate (Gouraud), or None for flat.
    cell_values : (N, C) float64 or None
        Per-cell constants (flat), or None.
    cell_element : (N,) int64
        The mesh element each cell shows.
    """

    vertices: np.ndarray
    cells: np.ndarray
    vertex_values: np.ndarray | None
    cell_values: np.ndarray | None
    cell_element: np.ndarray


def _shade_flat(mesh, element_values, **_):
    v, c, vals = flat_values(mesh, element_values)
    return Shading(v, c, None, vals, np.arange(len(c)))


def _shade_gouraud(mesh, element_values, crease_angle_deg: float = 30.0, **_):
    v, c, vals = vertex_radiosity(mesh, element_values, crease_angle_deg)
    return Shading(v, c, vals, None, np.arange(len(c)))


INTERPOLATIONS: dict[str, Callable[..., Shading]] = {
    "flat": _shade_flat,
    "gouraud": _shade_gouraud,
}


def shade(mesh, element_values, interpolation: str = "gouraud", *,
          crease_angle_deg: float = 30.0) -> Shading:
    """Build display geometry and values for one interpolation mode.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_values : (E,) or (E, C) array_like
        One value per element, e.g. radiance L = B / pi per RGB channel.
    interpolation : {"flat", "gouraud"}
        Key into :data:`INTERPOLATIONS`.
    crease_angle_deg : float
        Gouraud only: normals differing by more than this are not averaged.

    Returns
    -------
    Shading
    """
    try:
        fn = INTERPOLATIONS[interpolation]
    except KeyError:
        known = ", ".join(sorted(INTERPOLATIONS))
        raise RadiosityError(f"unknown interpolation '{interpolation}' (use {known})") from None
    return fn(mesh, element_values, crease_angle_deg=crease_angle_deg)
