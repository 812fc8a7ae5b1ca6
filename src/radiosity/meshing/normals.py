"""Shading normals for the view pass: the file's vertex normals, or smoothed ones.

A tessellated sphere is flat facets; mirrored and glossy reflections off the
facets' own normals are blocky. The view-direction pass
(:mod:`radiosity.raster.specular`) reflects about a *shading* normal instead,
interpolated across each input triangle from its corners, so the reflected
direction varies continuously across facet edges:

- a surface's own corner normals (``Surface.normals``: OBJ ``vn``, glTF
  ``NORMAL``) where the file gives them;
- otherwise each corner gets the area-weighted mean normal of the faces
  around its vertex that are smoothly joined to its face (no crease sharper
  than the crease angle between them:
  :func:`radiosity.geometry.corner_smooth_groups`, the Gouraud rule), so a
  cube keeps its sharp edges and a sphere is smooth.

As texture coordinates, the normal at a point of the mesh is recovered from
the input polygons (:class:`radiosity.meshing.texture.UVLocator`): it follows
any mesher and refinement. The radiosity solve does not use it.
"""

from __future__ import annotations

import numpy as np

from ..geometry import corner_smooth_groups
from ..scene import Scene, Surface, fan_triangles
from .mesh import Mesh
from .texture import UVLocator

__all__ = ["corner_normals", "ShadingNormals"]


def corner_normals(surface: Surface, crease_angle_deg: float = 30.0) -> np.ndarray:
    """(K, 3) unit shading normal of each polygon corner of ``surface``:
    ``surface.normals`` when set, else smoothed across creases up to
    ``crease_angle_deg`` (area-weighted face normals of each smooth group)."""
    if surface.normals is not None:
        return surface.normals
    fv, fo = surface.face_vertices, surface.face_offsets
    av = surface.area_vectors
    unit = av / np.maximum(np.linalg.norm(av, axis=1, keepdims=True), 1e-300)
    corners, face = fan_triangles(surface)
    cells = np.concatenate([fv[corners], np.full((len(corners), 1), -1)], axis=1)
    groups, _ = corner_smooth_groups(cells, unit[face], len(surface.vertices),
                                     crease_angle_deg)
    # each fan triangle carries its face's area vector once per corner it has
    n_groups = int(groups.max()) + 1 if groups.size else 0
    acc = np.zeros((n_groups, 3))
    np.add.at(acc, groups[:, :3].reshape(-1), np.repeat(av[face], 3, axis=0))
    acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-300)
    out = np.repeat(unit, np.diff(fo), axis=0)       # a corner in no triangle: its face's
    out[corners.reshape(-1)] = acc[groups[:, :3].reshape(-1)]
    return out


class ShadingNormals:
    """Shading normals at points on a mesh's elements.

    Parameters
    ----------
    scene : Scene
        The surfaces (by name) of the mesh.
    mesh : Mesh
    crease_angle_deg : float
        For surfaces without normals of their own (:func:`corner_normals`).
    """

    def __init__(self, scene: Scene, mesh: Mesh, crease_angle_deg: float = 30.0):
        self.scene, self.mesh, self.crease = scene, mesh, float(crease_angle_deg)
        self._by_name = {s.name: s for s in scene.surfaces}
        self._locators: dict[int, UVLocator | None] = {}

    def _locator(self, k: int) -> UVLocator | None:
        if k not in self._locators:
            s = self._by_name.get(self.mesh.surface_names[k])
            self._locators[k] = None if s is None else UVLocator(
                s, corner_normals(s, self.crease))
        return self._locators[k]

    def __call__(self, elements: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(N, 3) unit shading normals at points (N, 3) on elements (N,); the
        element's own normal where the interpolated one is not on its front."""
        elements = np.asarray(elements, dtype=np.int64)
        geo = self.mesh.element_normal[elements]
        out = geo.copy()
        surf = self.mesh.element_surface[elements]
        for k in np.unique(surf):
            loc = self._locator(int(k))
            if loc is None:
                continue
            sel = np.flatnonzero(surf == k)
            out[sel] = loc(points[sel], geo[sel])
        length = np.linalg.norm(out, axis=1, keepdims=True)
        out = out / np.maximum(length, 1e-300)
        bad = (np.einsum("ij,ij->i", out, geo) <= 0) | (length[:, 0] < 1e-12)
        out[bad] = geo[bad]
        return out
