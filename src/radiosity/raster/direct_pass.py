"""The image pass "direct": direct light per pixel sample, the solution for the bounces.

A radiosity mesh carries light as one value per element, interpolated; what
makes shadows and the light's fall-off sharp is almost all *direct* light from
the emitters, and that can be computed at each pixel's own sample points. The
image is

    L(x) = L_e(x) + rho(x) / pi * (E_direct(x) + E_indirect(x))

- ``E_direct(x)``: at the point each camera ray meets, from every emissive
  element (stratified solid-angle samples with shadow rays, the unoccluded part
  in closed form: :func:`radiosity.formfactors.area_lights.area_light_irradiance`)
  and every point, spot and directional light (exactly, one shadow ray each);
- ``E_indirect``: what each patch gathers from *reflected* light only, from the
  solution (:func:`indirect_irradiance`), shaded across the elements as the
  mesh pass shades radiance (flat, Gouraud or cubic) and drawn by the
  rasterizer with ``L_e`` (emission maps included) and the albedo maps, so
  nothing is counted twice: the emitters' direct light is taken out of the mesh
  exactly as the solve put it in.

The rasterized part and the ray-traced part use the same sample positions in
each pixel (the rasterizer's, snapped to its sub-pixel grid) and the same box
filter. The camera rays run through one Embree scene over the mesh's elements
(glass passes the lights' transmission; the specular pass reuses it).
"""

from __future__ import annotations

import numpy as np

from ..formfactors.area_lights import AreaEmitters, area_emitters, direct_irradiance, \
    punctual_lights
from ..meshing import Mesh
from ..scene import Camera, Scene
from .camera import Projection
from .rasterize import SUBPIXEL_BITS, sample_offsets

__all__ = ["indirect_irradiance", "reflected_irradiance", "indirect_element_radiance", "direct_image", "element_rays",
           "gather_irradiance",
           "DEFAULT_LIGHT_SAMPLES"]

#: Shadow rays to the area lights per camera sample.
DEFAULT_LIGHT_SAMPLES = 1
# camera samples per batch: bounds the temporary arrays
_CHUNK = 1 << 16


def element_rays(scene: Scene, mesh: Mesh):
    """One :class:`radiosity.rays.RayScene` over ``mesh.elements``, glass passing light."""
    from ..formfactors.direct_light import patch_transmission
    from ..rays import RayScene

    t = patch_transmission(scene, mesh)
    return RayScene(mesh.vertices, mesh.elements,
                    transmission=None if t is None else t[mesh.element_patch])


def _emitter_columns(form_factors, emitted, areas):
    """(P, 3) ``F @ emitted`` from the rows of the emitting patches only (reciprocity
    ``F_ij = F_ji A_j / A_i`` for a row oracle; a matrix multiplies directly)."""
    if hasattr(form_factors, "dot") and not hasattr(form_factors, "rows_dense"):
        return np.asarray(form_factors @ emitted, dtype=np.float64)
    hot = np.flatnonzero(np.any(emitted > 0, axis=1))
    out = np.zeros_like(emitted)
    if len(hot):
        rows = np.asarray(form_factors.rows_dense(hot), dtype=np.float64)   # (h, P): F_jk
        ratio = areas[hot][:, None] / np.where(areas > 0, areas, 1.0)[None, :]
        out = (rows * ratio).T @ emitted[hot]
    return out


def indirect_irradiance(scene: Scene, mesh: Mesh, form_factors, patch_radiosity,
                        rays=None) -> np.ndarray:
    """(P, 3) irradiance each patch gathers from reflected light only, W per square unit.

    The solve's balance ``B = E + rho (F B + H_lights)`` gives each patch's whole
    gathered irradiance ``(B - E) / rho``; the direct part, the emitters' ``F E``
    and the punctual lights' ``H`` (the same points and rays as the solve:
    :func:`radiosity.formfactors.direct_light.element_irradiance`), is taken out,
    leaving what arrived from reflected light (and a sky dome's light, which the
    direct pass leaves to the mesh). Clamped at 0; 0 on black patches.

    Parameters
    ----------
    scene : Scene
    mesh : Mesh
        The mesh the solution lives on.
    form_factors : scipy.sparse matrix or HemicubeRows
        The run's ``(P, P)`` form factors (row i: from patch i), or its row oracle.
    patch_radiosity : (P, 3) array_like
        Solved B, W m^-2.
    rays : RayScene, optional
        Over the mesh's patches or elements, for the lights' shadow rays.
    """
    b = np.asarray(patch_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    e = np.asarray(mesh.patch_emitted_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    rho = np.asarray(mesh.patch_reflectance, dtype=np.float64).reshape(mesh.n_patches, -1)
    if e.shape[1] != b.shape[1]:
        e = np.broadcast_to(e, b.shape)
    gathered = np.divide(b - e, rho, out=np.zeros_like(b), where=rho > 0)
    direct = _emitter_columns(form_factors, e, mesh.patch_area)
    punctual = punctual_lights(scene.lights)
    if punctual:
        from ..formfactors.direct_light import element_irradiance, patch_irradiance
        if rays is None:
            from ..formfactors.direct_light import patch_transmission
            from ..rays import RayScene
            rays = RayScene(mesh.vertices, mesh.patches,
                            transmission=patch_transmission(scene, mesh))
        direct = direct + patch_irradiance(mesh, element_irradiance(mesh, punctual, rays=rays))
    return np.maximum(gathered - direct, 0.0)


def reflected_irradiance(mesh: Mesh, patch_radiosity, direct_irradiance) -> np.ndarray:
    """(P, 3) irradiance from reflected light, from a solve that took the direct light
    apart: ``(B - E) / rho - H_direct``, clamped at 0 (0 on black patches)."""
    b = np.asarray(patch_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    e = np.asarray(mesh.patch_emitted_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    rho = np.asarray(mesh.patch_reflectance, dtype=np.float64).reshape(mesh.n_patches, -1)
    gathered = np.divide(b - e, rho, out=np.zeros_like(b), where=rho > 0)
    return np.maximum(gathered - np.asarray(direct_irradiance), 0.0)


def indirect_element_radiance(mesh: Mesh, patch_indirect) -> np.ndarray:
    """(E, 3) ``L_e + rho_e H_ind / pi``: what the mesh draws under the direct pass."""
    le = np.asarray(mesh.element_emitted_radiance, dtype=np.float64).reshape(mesh.n_elements, -1)
    rho = np.asarray(mesh.element_reflectance, dtype=np.float64).reshape(mesh.n_elements, -1)
    h = np.asarray(patch_indirect, dtype=np.float64)
    return le + rho * (h[mesh.element_patch] if h.ndim else h) / np.pi


def _albedo(scene, mesh, cell, points):
    """(N, 3) reflectance at hit points: the element's, or its albedo map's texel."""
    rho = np.asarray(mesh.element_reflectance, dtype=np.float64)[cell]
    if not scene.textured:
        return rho
    from ..meshing.texture import UVLocator, textured_surfaces
    from ..scene.texture import sample_bilinear

    surf = mesh.element_surface[cell]
    for k, (surface, tex) in textured_surfaces(scene, mesh).items():
        sel = np.flatnonzero(surf == k)
        if len(sel):
            uv = UVLocator(surface)(points[sel], mesh.element_normal[cell[sel]])
            rho[sel] = sample_bilinear(tex, uv)
    return rho


def _pixel_rays(proj, x, y):
    """Unit directions (N, 3) through pixel coordinates, as ``Projection.pixel_rays``
    (written out: a (N, 3) x (3, 3) product through BLAS threads is slower here)."""
    a = (x - proj.cx) / proj.focal
    b = (proj.cy - y) / proj.focal
    r = proj.rotation
    d = a[:, None] * r[0][None, :] + b[:, None] * r[1][None, :] + r[2][None, :]
    return d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]


def _frames(n):
    """Two unit tangents (N, 3) completing unit normals (N, 3) to a frame."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(helper, n)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def gather_irradiance(points, normals, rays, element_reflected, *, samples: int, keys, first,
                      seed: int = 0, sky=None) -> np.ndarray:
    """(N, 3) irradiance from reflected light at points, by ``samples`` cosine rays each.

    Each ray reads the reflected radiance ``(B - E) / pi`` of the element it
    meets from the front (no emission: that is the direct light, computed on
    its own), 0 on a back face, the sky's radiance when it leaves the scene;
    ``E = pi * mean``. Directions are stratified like the light samples
    (:func:`radiosity.formfactors.area_lights.sample_sequence`), on a sequence
    of their own (another seed).
    """
    from ..formfactors.area_lights import sample_sequence

    n = len(points)
    k = int(samples)
    src = np.repeat(np.arange(n), k)
    j = np.repeat(np.asarray(first, dtype=np.int64), k) + np.tile(np.arange(k), n)
    u = sample_sequence(int(seed) + 0x5EED, np.repeat(np.asarray(keys, dtype=np.int64), k), j)
    r = np.sqrt(u[:, 1])
    phi = 2 * np.pi * u[:, 2]
    z = np.sqrt(np.maximum(0.0, 1 - u[:, 1]))
    t1, t2 = _frames(normals)
    w = (r * np.cos(phi))[:, None] * t1[src] + (r * np.sin(phi))[:, None] * t2[src] \
        + z[:, None] * normals[src]
    o = points[src] + rays.eps * normals[src]
    cell, _, front = _intersect(rays, o, w)
    value = np.zeros((len(w), 3))
    value[front] = element_reflected[cell[front]]
    if sky is not None:
        miss = cell < 0
        value[miss] = sky.radiance(w[miss])
    out = np.zeros((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(src, weights=value[:, c], minlength=n)
    return out * (np.pi / k)


def _intersect(rays, o, d, **kw):
    """:meth:`RayScene.intersect` on both halves of a batch at once (Embree lets go
    of the interpreter lock while it traces)."""
    from concurrent.futures import ThreadPoolExecutor

    from ..rays import THREADS

    n = len(d)
    if THREADS < 2 or n < 1 << 14:
        return rays.intersect(o, d, **kw)
    bounds = np.linspace(0, n, THREADS + 1).astype(np.int64)
    with ThreadPoolExecutor(THREADS) as pool:
        parts = list(pool.map(lambda k: rays.intersect(o[bounds[k]:bounds[k + 1]],
                                                       d[bounds[k]:bounds[k + 1]], **kw),
                              range(THREADS)))
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))


def direct_image(scene: Scene, mesh: Mesh, camera: Camera, *, spp: int = 16,
                 light_samples: int = DEFAULT_LIGHT_SAMPLES, seed: int = 0, rays=None,
                 emitters: AreaEmitters | None = None, final_gather: int = 0,
                 element_reflected=None) -> np.ndarray:
    """(H, W, 3) float64 radiance ``rho(x) E_direct(x) / pi`` per pixel, W m^-2 sr^-1.

    Parameters
    ----------
    scene : Scene
        Its lights (point, spot, directional, a sky's sun) and albedo maps.
    mesh : Mesh
        Its emissive elements are the area lights; its elements are what the
        camera rays meet.
    camera : Camera
    spp : int
        Camera samples per pixel, at the rasterizer's positions.
    light_samples : int
        Shadow rays to the area lights per camera sample; a pixel's
        ``spp * light_samples`` samples are stratified together.
    seed : int
    rays : RayScene, optional
        Over ``mesh.elements`` (:func:`element_rays`); built when not given.
    emitters : AreaEmitters, optional
        Default: :func:`radiosity.formfactors.area_lights.area_emitters` of the mesh and scene.
    final_gather : int
        With > 0, ``rho(x) E_gather(x) / pi`` is added too: the first bounce
        gathered at x with that many cosine rays per camera sample
        (:func:`gather_irradiance`) reading ``element_reflected``.
    element_reflected : (E, 3) array_like, optional
        Reflected radiance ``(B - E) / pi`` per element, W m^-2 sr^-1 (final gather).
    """
    offsets = sample_offsets(spp)
    sub = 1 << SUBPIXEL_BITS
    offsets = np.minimum(np.rint(offsets * sub), sub - 1) / sub
    proj = Projection.from_camera(camera)
    h, w = proj.height, proj.width
    image = np.zeros((h * w, 3))
    emitters = area_emitters(mesh, scene) if emitters is None else emitters
    gather = int(final_gather)
    if emitters.n == 0 and not punctual_lights(scene.lights) and gather == 0:
        return image.reshape(h, w, 3)
    if gather:
        element_reflected = np.ascontiguousarray(element_reflected, dtype=np.float64)
    rays = element_rays(scene, mesh) if rays is None else rays
    normal = rays.cell_normal
    ns = len(offsets)
    n_l = int(light_samples)
    n_samples = h * w * ns
    for start in range(0, n_samples, _CHUNK):
        idx = np.arange(start, min(n_samples, start + _CHUNK))
        pix, s = np.divmod(idx, ns)
        py, px = np.divmod(pix, w)
        d = _pixel_rays(proj, px + offsets[s, 0], py + offsets[s, 1])
        o = np.broadcast_to(proj.origin, d.shape)
        cell, t, front = _intersect(rays, o, d)
        # a two-sided surface's back copy lies a hair in front of its face: look past it
        back = np.flatnonzero((cell >= 0) & ~front)
        if len(back):
            gap = 20.0 * rays.eps / np.linalg.norm(d[back], axis=1)
            c2, t2, f2 = rays.intersect(o[back], d[back], tnear=t[back] + 1e-3 * gap,
                                        tfar=t[back] + gap)
            ok = (c2 >= 0) & f2
            cell[back[ok]], t[back[ok]], front[back[ok]] = c2[ok], t2[ok], True
        hit = np.flatnonzero(front)
        if not len(hit):
            continue
        c = cell[hit]
        # pulled back towards the eye by eps: a hit on (or, in float32, just past) a concave
        # edge would otherwise sit behind the other face and see every light through it
        x = o[hit] + (t[hit, None] - rays.eps) * d[hit]
        rho = _albedo(scene, mesh, c, x)
        lit = np.flatnonzero(np.any(rho > 0, axis=1))
        if not len(lit):
            continue
        e = direct_irradiance(x[lit], normal[c[lit]], emitters, scene.lights, rays,
                              samples=n_l, keys=pix[hit[lit]], first=s[hit[lit]] * n_l,
                              seed=seed)
        if gather:
            e += gather_irradiance(x[lit], normal[c[lit]], rays, element_reflected,
                                   samples=gather, keys=pix[hit[lit]], first=s[hit[lit]] * gather,
                                   seed=seed, sky=scene.sky)
        contrib = rho[lit] * e / (np.pi * ns)
        for k in range(3):
            image[:, k] += np.bincount(pix[hit[lit]], weights=contrib[:, k], minlength=h * w)
    # a shadowed sample's estimate has mean 0 but either sign: clamp the pixel, not the sample
    return np.maximum(image, 0.0).reshape(h, w, 3)
