"""Direct light evaluated at each lightmap texel, over a bake of the reflected light.

A lightmap baked from the elements (:func:`radiosity.shading.lightmap.bake_lightmap`)
is as sharp as the mesh: a shadow edge is smeared over the elements it
crosses. Under the direct image pass the mesh carries the reflected light
only; the direct part is evaluated at each texel's own surface point with the
image pass's sampling (:func:`radiosity.formfactors.area_lights.direct_irradiance`):
``texel = bake(indirect) + w_e E_direct(x) / pi``, ``w_e`` the element's
reflectance for a radiance map, 1 for an irradiance map.

The point of a texel is its centre mapped through its owning triangle's UVs
(:attr:`Lightmap.texel_triangle`), the barycentrics clamped to the triangle so
border texels (outside their chart, filled for bilinear filtering) take the
nearest point on the surface. The ``dilate`` rings beyond them take the mean of
their already-set neighbours' direct light, ring by ring, as the bake fills them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..formfactors.area_lights import direct_irradiance

__all__ = ["texel_points", "add_direct_light", "LIGHTMAP_LIGHT_SAMPLES"]

#: Shadow rays to the area lights per texel.
LIGHTMAP_LIGHT_SAMPLES = 16


def texel_points(lightmap):
    """(rows, cols, points (N, 3), triangles (N,)) of the texels a triangle owns."""
    rows, cols = np.nonzero(lightmap.texel_triangle >= 0)
    tri = lightmap.texel_triangle[rows, cols].astype(np.int64)
    corners = lightmap.triangles[tri]                                  # (N, 3)
    uv = lightmap.uv[corners] * np.array([lightmap.width, lightmap.height])   # (N, 3, 2)
    p = np.stack([cols + 0.5, rows + 0.5], axis=1)
    a, b, c = uv[:, 0], uv[:, 1], uv[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    safe = np.where(np.abs(den) > 0, den, 1.0)
    l1 = np.where(np.abs(den) > 0, (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / safe, 1 / 3)
    l2 = np.where(np.abs(den) > 0, (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / safe, 1 / 3)
    lam = np.clip(np.stack([1 - l1 - l2, l1, l2], axis=1), 0.0, None)
    lam /= lam.sum(axis=1, keepdims=True)
    xyz = lightmap.vertices[corners]                                   # (N, 3, 3)
    return rows, cols, np.einsum("nk,nkd->nd", lam, xyz), tri


def add_direct_light(lightmap, scene, mesh, rays, *, weight=None, emitters=None,
                     samples: int = LIGHTMAP_LIGHT_SAMPLES, seed: int = 0):
    """The lightmap with ``weight * E_direct / pi`` added at every texel (W m^-2 sr^-1).

    Parameters
    ----------
    lightmap : Lightmap
        Baked from the mesh's reflected light only.
    scene : Scene
        Its point, spot and directional lights.
    mesh : Mesh
        The mesh baked; its emissive elements are the area lights.
    rays : RayScene
        The occluders, over the mesh's patches or elements.
    weight : (E, 3) array_like, optional
        Per element: its reflectance for a radiance map; None: 1 (irradiance / pi).
    emitters : AreaEmitters, optional
        Default :func:`radiosity.formfactors.area_lights.area_emitters` of mesh and scene.
    samples : int
        Shadow rays to the area lights per texel.
    seed : int
    """
    from ..formfactors.area_lights import area_emitters

    emitters = area_emitters(mesh, scene) if emitters is None else emitters
    rows, cols, x, tri = texel_points(lightmap)
    element = lightmap.triangle_element[tri]
    n = np.asarray(mesh.element_normal, dtype=np.float64)[element]
    # moved a thousandth towards the triangle's centre and lifted off it: a border texel
    # clamped onto a concave edge otherwise sits on the other face's plane
    centre = lightmap.vertices[lightmap.triangles[tri]].mean(axis=1)
    x = x + 1e-3 * (centre - x) + rays.eps * n
    keys = rows.astype(np.int64) * lightmap.width + cols
    e = direct_irradiance(x, n, emitters, scene.lights, rays, samples=samples, keys=keys,
                          seed=seed)
    e = np.maximum(e, 0.0) / np.pi
    if weight is not None:
        e = e * np.asarray(weight, dtype=np.float64)[element]
    add = np.zeros(lightmap.image.shape, dtype=np.float64)
    add[rows, cols] = e
    done = np.zeros(lightmap.image.shape[:2], dtype=bool)
    done[rows, cols] = True
    # the dilated rings: each the mean of its set neighbours, as the bake filled them
    todo = lightmap.filled & ~done
    for _ in range(lightmap.dilate + 1):
        if not todo.any():
            break
        total = np.zeros_like(add)
        count = np.zeros(done.shape)
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            total += np.roll(np.where(done[..., None], add, 0.0), (dr, dc), axis=(0, 1))
            count += np.roll(done, (dr, dc), axis=(0, 1))
        ring = todo & (count > 0)
        add[ring] = total[ring] / count[ring][:, None]
        done |= ring
        todo &= ~ring
    image = (lightmap.image + add).astype(np.float32)
    return dataclasses.replace(lightmap, image=image)
