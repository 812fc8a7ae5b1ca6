"""Textured reflectance on the mesh: each element's and patch's mean albedo.

Meshing cuts surfaces without regard to texture coordinates (and refinement
cuts them again), so instead of carrying coordinates through every mesher they
are *recovered* at any point of a surface: :class:`UVLocator` finds the input
triangle a point lies on (a short Embree ray down the normal onto the
surface's own polygons, fanned as :func:`radiosity.scene.fan_triangles`) and
interpolates that triangle's corner coordinates barycentrically. That holds
for any mesher, for seams (a point belongs to one input triangle) and for
elements that span several input polygons.

An element's reflectance is the area mean of the albedo map over it
(:func:`element_albedo`): the map is sampled at stratified points of the
element (the centres of an n x n grid of its bilinear parameters, weighted by
the area each stands for; the centroids of n^2 equal sub-triangles of a
triangle), n from the element's size in texels (four samples per texel, 2..24
per side: an edge of contrast c across an element moves its mean at most
about c / (2 n) from the exact texel mean). Sampling rather than an exact box filter over a summed-area table:
an element's image in texture space is a general quadrilateral (rotated,
sheared, across a seam), which a summed-area table integrates exactly only
when it is an axis-aligned rectangle. A patch's reflectance is the area mean
of its elements', so the light a patch reflects in the solve is the light its
texels reflect (energy-correct to the sampling error). Emission maps are
averaged the same way (:func:`element_emission`): a patch emits the power its
texels emit.
"""

from __future__ import annotations

import numpy as np

from ..rays import RayScene
from ..scene import Scene, Surface, fan_triangles
from ..scene.texture import sample_nearest, samples_per_side, triangle_points
from .mesh import Mesh

__all__ = ["UVLocator", "element_albedo", "element_emission", "texture_mesh",
           "textured_surfaces", "emissive_surfaces", "SAMPLE_BUDGET"]

#: The most texture samples taken over all elements; above it the samples per
#: element side are lowered evenly (the mean then has a larger sampling error).
SAMPLE_BUDGET = 1 << 21


class UVLocator:
    """Texture coordinates at points on one surface.

    Parameters
    ----------
    surface : Surface
        With ``uv`` set.
    values : (K, d) array, optional
        Another per-corner attribute to interpolate instead of ``uv``
        (:mod:`radiosity.meshing.normals`: shading normals).
    """

    def __init__(self, surface: Surface, values: np.ndarray | None = None):
        corners, _ = fan_triangles(surface)
        self.pos = surface.vertices[surface.face_vertices[corners]]      # (T, 3, 3)
        # any per-corner attribute (K, d) interpolates the same way: shading normals too
        self.uv = (surface.uv if values is None else values)[corners]    # (T, 3, d)
        t = len(self.pos)
        cells = np.concatenate([np.arange(3 * t).reshape(t, 3), np.full((t, 1), -1)], axis=1)
        self.rays = RayScene(self.pos.reshape(-1, 3), cells)
        # ten times the rays' surface offset: well clear of float32 rounding,
        # far below any triangle
        self.h = 10.0 * self.rays.eps
        self._tree = None

    def __call__(self, points: np.ndarray, normals: np.ndarray,
                 at: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) texture coordinates at points (N, 3) on the surface, whose unit
        normals (N, 3) are given (the element's normal).

        A point no ray finds (on the rim, within float32 rounding) takes the
        input triangle whose centroid is nearest, extrapolated. With ``at``
        (N, 3), the input triangle is the one found at ``points`` and its
        coordinates are interpolated (or extrapolated) at ``at`` instead: a
        cell corner on a seam, probed from just inside its cell, gets the
        coordinates of its cell's side exactly at the corner.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        tri, _, _ = self.rays.intersect(points + self.h * normals, -normals, tfar=2 * self.h)
        miss = tri < 0
        if miss.any():
            if self._tree is None:
                from scipy.spatial import cKDTree     # costly import, rarely needed

                self._tree = cKDTree(self.pos.mean(axis=1))
            tri[miss] = self._tree.query(points[miss])[1]
        if at is not None:
            points = np.asarray(at, dtype=np.float64).reshape(-1, 3)
        a, b, c = self.pos[tri, 0], self.pos[tri, 1], self.pos[tri, 2]
        v0, v1, v2 = b - a, c - a, points - a
        d00 = np.einsum("ij,ij->i", v0, v0)
        d01 = np.einsum("ij,ij->i", v0, v1)
        d11 = np.einsum("ij,ij->i", v1, v1)
        d20 = np.einsum("ij,ij->i", v2, v0)
        d21 = np.einsum("ij,ij->i", v2, v1)
        den = np.maximum(d00 * d11 - d01 * d01, 1e-300)
        beta = (d11 * d20 - d01 * d21) / den
        gamma = (d00 * d21 - d01 * d20) / den
        uv = self.uv[tri]
        return (uv[:, 0] * (1 - beta - gamma)[:, None] + uv[:, 1] * beta[:, None]
                + uv[:, 2] * gamma[:, None])


def textured_surfaces(scene: Scene, mesh: Mesh, which: str = "albedo_texture"
                      ) -> dict[int, tuple[Surface, np.ndarray]]:
    """Mesh surface index -> (scene surface, its (H, W, 3) albedo map), for every
    mesh surface that shows a texture; ``which="emission_map"``: its emission map."""
    by_name = {s.name: s for s in scene.surfaces}
    out = {}
    for k, name in enumerate(mesh.surface_names):
        s = by_name.get(name)
        if s is None or s.uv is None:
            continue
        tex = getattr(scene.materials[s.material], which)
        if tex is not None:
            out[k] = (s, tex)
    return out


def emissive_surfaces(scene: Scene, mesh: Mesh) -> dict[int, tuple[Surface, np.ndarray]]:
    """Mesh surface index -> (scene surface, its (H, W, 3) emitted-radiance map)."""
    return textured_surfaces(scene, mesh, "emission_map")


def _quad_samples(p: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points (Q, n*n, 3) and area weights (Q, n*n) of quads p (Q, 4, 3): the
    bilinear map's values and Jacobians at the centres of an n x n grid."""
    g = (np.arange(n) + 0.5) / n
    s, t = (x.reshape(-1) for x in np.meshgrid(g, g, indexing="ij"))
    w = np.stack([(1 - s) * (1 - t), s * (1 - t), s * t, (1 - s) * t], axis=1)   # (n*n, 4)
    pts = np.einsum("mk,qkd->qmd", w, p)
    ds = np.stack([-(1 - t), 1 - t, t, -t], axis=1)
    dt = np.stack([-(1 - s), -s, s, 1 - s], axis=1)
    jac = np.linalg.norm(np.cross(np.einsum("mk,qkd->qmd", ds, p),
                                  np.einsum("mk,qkd->qmd", dt, p)), axis=2)
    return pts, jac


def element_albedo(scene: Scene, mesh: Mesh) -> np.ndarray | None:
    """(E, 3) mean reflectance of each element: over its texels where its surface
    is textured, its surface's ``mesh.reflectance`` elsewhere; None when no
    surface of the mesh is textured."""
    surfaces = textured_surfaces(scene, mesh)
    if not surfaces:
        return None
    return _element_means(mesh, surfaces, mesh.reflectance)


def element_emission(scene: Scene, mesh: Mesh) -> np.ndarray | None:
    """(E, 3) mean emitted radiance of each element, W sr^-1 m^-2: over its
    texels where its surface has an emission map (the same stratified
    sampling as :func:`element_albedo`, so an element emits the power its
    texels emit), its surface's ``mesh.emitted_radiance`` elsewhere; None when
    no surface of the mesh has an emission map."""
    surfaces = emissive_surfaces(scene, mesh)
    if not surfaces:
        return None
    return _element_means(mesh, surfaces, mesh.emitted_radiance)


def _element_means(mesh: Mesh, surfaces, per_surface: np.ndarray) -> np.ndarray:
    """(E, 3) area mean of each textured surface's map over each of its elements,
    ``per_surface[surface]`` on the others."""
    rho = per_surface[mesh.element_surface].astype(np.float64)
    esurf = mesh.element_surface
    area, normal = mesh.element_area, mesh.element_normal
    work = []
    for k, (surface, tex) in surfaces.items():
        els = np.flatnonzero(esurf == k)
        if not len(els):
            continue
        loc = UVLocator(surface)
        tri_uv = loc.uv
        e1, e2 = tri_uv[:, 1] - tri_uv[:, 0], tri_uv[:, 2] - tri_uv[:, 0]
        uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
        texels_per_area = uv_area * tex.shape[0] * tex.shape[1] / max(surface.area, 1e-300)
        n = samples_per_side(np.sqrt(area[els] * texels_per_area))
        work.append((els, loc, tex, n))
    total = sum(int((n * n).sum()) for _, _, _, n in work)
    shrink = min(1.0, np.sqrt(SAMPLE_BUDGET / max(total, 1)))
    for els, loc, tex, n in work:
        n = np.maximum(1, np.floor(n * shrink)).astype(np.int64)
        cells = mesh.elements[els]
        is_tri = cells[:, 3] < 0
        for m in np.unique(n):
            for tri in (False, True):
                sel = np.flatnonzero((n == m) & (is_tri == tri))
                if not len(sel):
                    continue
                if tri:
                    p = mesh.vertices[cells[sel, :3]]
                    pts = np.einsum("mk,qkd->qmd", triangle_points(int(m)), p)
                    wts = np.ones(pts.shape[:2])
                else:
                    pts, wts = _quad_samples(mesh.vertices[cells[sel]], int(m))
                nrm = np.repeat(normal[els[sel]], pts.shape[1], axis=0)
                uv = loc(pts.reshape(-1, 3), nrm)
                a = sample_nearest(tex, uv).reshape(len(sel), pts.shape[1], 3)
                rho[els[sel]] = (a * wts[:, :, None]).sum(axis=1) / np.maximum(
                    wts.sum(axis=1), 1e-300)[:, None]
    return rho


def _patch_means(mesh: Mesh, per_element: np.ndarray) -> np.ndarray:
    a = mesh.element_area
    out = np.zeros((mesh.n_patches, 3))
    np.add.at(out, mesh.element_patch, per_element * a[:, None])
    w = np.bincount(mesh.element_patch, weights=a, minlength=mesh.n_patches)
    return out / np.maximum(w, 1e-300)[:, None]


def texture_mesh(scene: Scene, mesh: Mesh) -> Mesh:
    """Set ``mesh.element_albedo`` and ``mesh.patch_albedo`` (the area means of
    the elements' in each patch) from the scene's albedo maps, and
    ``mesh.element_emission`` and ``mesh.patch_emission`` likewise from its
    emission maps; returns ``mesh``. What no surface of the mesh has a map
    for is left as it is."""
    rho_e = element_albedo(scene, mesh)
    if rho_e is not None:
        mesh.element_albedo = rho_e
        mesh.patch_albedo = _patch_means(mesh, rho_e)
    le_e = element_emission(scene, mesh)
    if le_e is not None:
        mesh.element_emission = le_e
        mesh.patch_emission = _patch_means(mesh, le_e)
    return mesh
