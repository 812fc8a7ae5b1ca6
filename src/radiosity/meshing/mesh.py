"""The mesh every later stage reads: patches, and elements inside patches.

A two-level hierarchy (Cohen et al. 1986): form factors and the global solve work
on *patches*; *elements* subdivide patches for display and for h-refinement,
where an element's radiosity is gathered from the patch solution.

Cells are convex quads or triangles stored as rows of a (N, 4) index array into
``Mesh.vertices``; a triangle has ``-1`` in its last column. Vertices are shared
within a surface (the mesh is conforming there) and never across surfaces, so
nothing is ever averaged across a surface boundary.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import cell_geometry

__all__ = ["Mesh"]


@dataclass
class Mesh:
    """Patches and elements of a scene.

    Attributes
    ----------
    vertices : (V, 3) float64
    patches : (P, 4) int64
        Patch corners, counter-clockwise seen from the front; ``-1`` pads triangles.
    patch_surface : (P,) int64
        Index of each patch's surface into ``surface_names``.
    elements : (E, 4) int64
    element_patch : (E,) int64
        The patch each element lies in.
    surface_names, surface_materials : list[str]
    reflectance : (S, 3) float64
        Diffuse reflectance per surface.
    emitted_radiance : (S, 3) float64
        Emitted radiance L_e per surface, W sr^-1 m^-2 (the material's
        ``emission``); the emitted radiosity is pi times it
        (:attr:`patch_emitted_radiosity`).
    patch_albedo, element_albedo : (P, 3), (E, 3) float64 or None
        Textured scenes: each patch's and element's mean reflectance over its
        texels (:func:`radiosity.meshing.texture.texture_mesh`), which
        :attr:`patch_reflectance` and :attr:`element_reflectance` then give;
        None: each cell has its surface's ``reflectance``.
    patch_emission, element_emission : (P, 3), (E, 3) float64 or None
        Surfaces with an emission map: each patch's and element's mean
        emitted radiance over its texels (W sr^-1 m^-2, same function), which
        :attr:`patch_emitted_radiosity` and :attr:`element_emitted_radiance`
        then give; None: each cell emits its surface's ``emitted_radiance``.
    """

    vertices: np.ndarray
    patches: np.ndarray
    patch_surface: np.ndarray
    elements: np.ndarray
    element_patch: np.ndarray
    surface_names: list[str]
    surface_materials: list[str]
    reflectance: np.ndarray
    emitted_radiance: np.ndarray
    patch_albedo: np.ndarray | None = field(default=None, repr=False)
    element_albedo: np.ndarray | None = field(default=None, repr=False)
    patch_emission: np.ndarray | None = field(default=None, repr=False)
    element_emission: np.ndarray | None = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_patches(self) -> int:
        return len(self.patches)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    def _geometry(self, which: str):
        if which not in self._cache:
            cells = self.patches if which == "patch" else self.elements
            self._cache[which] = cell_geometry(self.vertices, cells)
        return self._cache[which]

    @property
    def patch_area(self) -> np.ndarray:
        return self._geometry("patch")[0]

    @property
    def patch_normal(self) -> np.ndarray:
        return self._geometry("patch")[1]

    @property
    def patch_centroid(self) -> np.ndarray:
        return self._geometry("patch")[2]

    @property
    def element_area(self) -> np.ndarray:
        return self._geometry("element")[0]

    @property
    def element_normal(self) -> np.ndarray:
        return self._geometry("element")[1]

    @property
    def element_centroid(self) -> np.ndarray:
        return self._geometry("element")[2]

    @property
    def element_surface(self) -> np.ndarray:
        return self.patch_surface[self.element_patch]

    @property
    def patch_reflectance(self) -> np.ndarray:
        """(P, 3) diffuse reflectance of each patch (its texels' mean where textured)."""
        if self.patch_albedo is not None:
            return self.patch_albedo
        return self.reflectance[self.patch_surface]

    @property
    def element_reflectance(self) -> np.ndarray:
        """(E, 3) diffuse reflectance of each element (its texels' mean where textured)."""
        if self.element_albedo is not None:
            return self.element_albedo
        return self.reflectance[self.element_surface]

    @property
    def patch_emitted_radiosity(self) -> np.ndarray:
        """(P, 3) emitted radiosity E = pi L_e of each patch (its texels' mean where
        its surface has an emission map)."""
        if self.patch_emission is not None:
            return np.pi * self.patch_emission
        return np.pi * self.emitted_radiance[self.patch_surface]

    @property
    def element_emitted_radiance(self) -> np.ndarray:
        """(E, 3) emitted radiance L_e of each element, W sr^-1 m^-2 (its texels'
        mean where its surface has an emission map)."""
        if self.element_emission is not None:
            return self.element_emission
        return self.emitted_radiance[self.element_surface]

    def surface_area(self) -> np.ndarray:
        """(S,) total area of each surface."""
        return np.bincount(self.patch_surface, weights=self.patch_area,
                           minlength=len(self.surface_names))
