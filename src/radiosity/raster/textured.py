"""Images of textured scenes: texture times irradiance, sharp at any mesh size.

The solve knows each element's mean reflectance rho_e, not its texels. What
it does know exactly is the light arriving: an element's irradiance (over pi)
``H = (B - E) / rho_e``. Smooth irradiance times a sharp albedo map is the
image: each sample shows

    L = L_e + albedo(uv) * H / pi

with ``H / pi`` shaded as radiance would be (flat, Gouraud or cubic, from the
elements to the vertices) and ``albedo(uv)`` looked up per sample in the map
(bilinear, :func:`radiosity.raster.rasterize.render_image`'s ``textures``),
so the texture's detail does not depend on the mesh, while its mean over an
element reproduces the solved radiance (the texels' mean is rho_e).
Untextured surfaces are drawn from their radiance as before.

An emission map is shown the same way: ``L_e`` in that sum is the map's
emitted radiance at the sample (``L = glow(uv) + albedo(uv) * H / pi``), the
glowing detail sharp, while its mean over an element is the element's mean
emission, which the solve used.

The shaded cells get vertices of their own (values and texture coordinates
per cell corner), since a texture seam may run along any cell edge; each
corner's coordinates are found on the input polygons
(:class:`radiosity.meshing.texture.UVLocator`) at a point moved a thousandth
of the way towards the cell's centroid, so a corner on a seam takes the
coordinates of the side its cell lies on.
"""

from __future__ import annotations

import numpy as np

from ..meshing import Mesh
from ..meshing.texture import UVLocator, emissive_surfaces, textured_surfaces
from ..scene import Camera, Scene, back_to_back
from ..shading import shade
from .rasterize import render_image

__all__ = ["render_textured", "element_irradiance_radiance"]


def element_irradiance_radiance(scene: Scene, mesh: Mesh, element_radiance: np.ndarray):
    """Per element, (E, 3) ``a`` and (E, 3) ``b`` with ``L = b * glow + albedo * a``.

    Textured elements (an albedo or an emission map): ``a = (L - L_e) / rho_e``
    (irradiance over pi, W m^-2 sr^-1; 0 where rho_e is 0, whose texels are
    all black; ``rho_e`` taken as 1 without an albedo map) and ``b = L_e``,
    the element's mean emitted radiance, or 1 where an emission map gives it
    per sample (``glow``); other elements ``a = L``, ``b = 0`` (albedo 1).
    Also returns the (S,) albedo map index of each mesh surface (-1: none),
    its (S,) emission map index, the maps, and the surfaces with each kind.
    """
    surfaces = textured_surfaces(scene, mesh)
    glowing = emissive_surfaces(scene, mesh)
    tex_of = np.full(len(mesh.surface_names), -1, np.int64)
    glow_of = np.full(len(mesh.surface_names), -1, np.int64)
    maps = []
    for k, (_, tex) in surfaces.items():
        tex_of[k] = len(maps)
        maps.append(tex)
    for k, (_, tex) in glowing.items():
        glow_of[k] = len(maps)
        maps.append(tex)
    L = np.asarray(element_radiance, dtype=np.float64).reshape(mesh.n_elements, -1)
    if L.shape[1] == 1:
        L = np.repeat(L, 3, axis=1)
    a, b = L.copy(), np.zeros_like(L)
    es = mesh.element_surface
    sel = (tex_of[es] >= 0) | (glow_of[es] >= 0)
    rho = np.where((tex_of[es[sel]] >= 0)[:, None], mesh.element_reflectance[sel], 1.0)
    le = mesh.element_emitted_radiance[sel]
    a[sel] = np.divide(L[sel] - le, rho, out=np.zeros_like(rho), where=rho > 0)
    b[sel] = np.where((glow_of[es[sel]] >= 0)[:, None], 1.0, le)
    return a, b, tex_of, glow_of, maps, {**surfaces, **glowing}


def render_textured(camera: Camera, scene: Scene, mesh: Mesh, element_radiance: np.ndarray, *,
                    interpolation: str = "gouraud", crease_angle_deg: float = 30.0,
                    spp: int = 4) -> np.ndarray:
    """(H, W, 3) float32 radiance image of a textured scene, W sr^-1 m^-2.

    Parameters
    ----------
    camera : Camera
    scene : Scene
        Its textured materials and the surfaces' ``uv``.
    mesh : Mesh
        With ``element_albedo`` (:func:`radiosity.meshing.texture.texture_mesh`)
        or per-surface means.
    element_radiance : (E, 3) array_like
        Solved radiance L = B / pi per element.
    interpolation, crease_angle_deg, spp
        As :func:`radiosity.shading.shade` and :func:`render_image`.
    """
    a, b, tex_of, glow_of, maps, surfaces = element_irradiance_radiance(scene, mesh,
                                                                        element_radiance)
    # the irradiance is shaded as reflected light over reflectance, each interpolated:
    # interpolating a itself would let a black element (a = 0: all its texels black)
    # pull its lit neighbours' corners dark
    w = np.ones_like(a)
    albedo = tex_of[mesh.element_surface] >= 0
    w[albedo] = mesh.element_reflectance[albedo]
    sh = shade(mesh, np.concatenate([a * w, w, b], axis=1), interpolation,
               crease_angle_deg=crease_angle_deg)
    cells = np.asarray(sh.cells, dtype=np.int64)
    n = len(cells)
    used = cells >= 0
    safe = np.where(used, cells, cells[:, :1])
    verts = sh.vertices[safe].reshape(-1, 3)
    corner_cells = np.where(used, np.arange(4 * n).reshape(n, 4), -1)
    if sh.vertex_values is not None:
        vals = np.asarray(sh.vertex_values, dtype=np.float64).reshape(len(sh.vertices), -1)[safe]
    else:
        vals = np.repeat(np.asarray(sh.cell_values, dtype=np.float64).reshape(n, 1, -1), 4, axis=1)
    num, den = vals[..., 0:3], vals[..., 3:6]
    values = np.zeros((n, 4, 10))
    values[:, :, 0:3] = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    values[:, :, 3:6] = vals[..., 6:9]
    cell_el = np.asarray(sh.cell_element, dtype=np.int64)
    cell_surf = mesh.element_surface[cell_el]
    tid = tex_of[cell_surf]
    values[:, :, 8] = (tid + 1)[:, None]
    values[:, :, 9] = (glow_of[cell_surf] + 1)[:, None]
    p = sh.vertices[safe]
    centroid = (p * used[:, :, None]).sum(axis=1) / used.sum(axis=1, keepdims=True)
    inside = p + 1e-3 * (centroid[:, None, :] - p)
    normal = mesh.element_normal[cell_el]
    for k, (surface, _) in surfaces.items():
        sel = np.flatnonzero(cell_surf == k)
        if not len(sel):
            continue
        uv = UVLocator(surface)(inside[sel].reshape(-1, 3), np.repeat(normal[sel], 4, axis=0))
        values[sel, :, 6:8] = uv.reshape(len(sel), 4, 2)
    sided = back_to_back(mesh.surface_names, scene)
    return render_image(camera, verts, corner_cells, values.reshape(-1, 10), spp=spp,
                        textures=maps, front_only=sided[cell_surf])
