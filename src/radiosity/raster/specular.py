"""Specular highlights and reflections, ray traced in the view direction only.

The radiosity solution is diffuse: it knows only ``Material.diffuse``. The
lecture's last step adds specularity at render time, "by ray tracing; the
complete ray tracing solution is not required, just the specular component in
the viewpoint direction". :func:`specular_image` computes that component as an
image to *add* to the diffuse image of the rasterizer::

    final = render_image(...) + specular_image(scene, mesh, element_radiance, camera)

Per pixel sample (the rasterizer's sample positions, box filtered the same way)
a primary ray is traced with Embree (:class:`radiosity.rays.RayScene`, over
``mesh.elements``). Where it meets the front of an element whose material is
specular (see :func:`specular_kind`), the ray is reflected:

- **mirror** (MTL ``illum`` 3 or 5, or ``Ns >= MIRROR_SHININESS``): one ray in
  the mirror direction; the specular radiance is ``Ks * L(hit)``;
- **glossy** (any other specular material): the normalized Phong lobe
  ``p(w) = (Ns + 1) / (2 pi) cos^Ns(alpha)`` around the mirror direction
  (``alpha`` the angle from it) is importance sampled with ``glossy_samples``
  stratified rays, so the estimate is ``Ks * mean(L)`` (rays that leave below
  the surface see nothing).

``L(hit)`` is the radiance the reflected ray sees: the radiosity solution at the
hit point (Gouraud: interpolated linearly in the hit triangle from the shading
vertices of :func:`radiosity.shading.vertex_values`, exactly what the
rasterizer draws there; flat: the element's value), which includes emission, so
highlights of the lights come out by themselves; plus, when the surface hit is
specular too, its own specular term, recursively, up to ``max_depth``
reflections. Misses see the scene's sky (:meth:`radiosity.lights.sky.Sky.radiance`)
when it has one, else black; backs of surfaces see black.

**Glass** (a material with ``transmission`` T > 0, thin panes: docs/glass.md)
is met from either side. A ray that hits it splits in two: the reflection in
the mirror direction, of weight the pane's Fresnel reflectance
(:func:`pane_reflectance`, from ``ior``), and the view straight through the
pane (no refraction offset), of weight ``min(T, 1 - R)``; both leave ``eps``
off the pane along its normal, on their own side, so a two-sided pane's two
cells are crossed as one. The pane's own diffuse radiance is what the
rasterizer (or the hit shader, further along a path) draws there. Each pane
on a path counts one of ``max_depth``. ``Ks`` and ``Ns`` of a glass material
are not used (its reflection is the Fresnel one).

Rays reflect about the *shading* normal at the hit
(:class:`radiosity.meshing.normals.ShadingNormals`: the file's vertex normals
interpolated across the triangle, or normals smoothed across creases below
``crease_angle_deg``), so a tessellated sphere mirrors smoothly; where that
normal faces away from the incoming ray, the facet's own is used.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import RadiosityError
from ..jit import njit
from ..meshing.normals import ShadingNormals
from ..shading.vertex import vertex_values
from .camera import Projection
from .rasterize import SUBPIXEL_BITS, sample_offsets

__all__ = ["specular_image", "has_specular", "specular_kind", "MIRROR_SHININESS",
           "MIRROR_ILLUM", "NO_SPECULAR_ILLUM", "pane_reflectance"]

MIRROR_SHININESS = 1000.0
"""``Ns`` at or above this is a perfect mirror (1000 is the top of the MTL range)."""
MIRROR_ILLUM = frozenset({3, 5})
"""MTL illumination models with ray-traced reflection: mirrors."""
NO_SPECULAR_ILLUM = frozenset({0, 1})
"""MTL illumination models that switch highlights off (``Ks`` is then ignored)."""

_INTERPOLATIONS = ("gouraud", "flat", "cubic")
_CHUNK = 1 << 15           # primary samples per batch: bounds the glossy rays in flight


def specular_kind(material) -> str | None:
    """How a material reflects specularly: ``"glass"``, ``"mirror"``, ``"glossy"`` or None.

    ``"glass"`` for any transmitting material (``Material.transmission`` > 0).

    None when ``Ks`` is zero in every channel or ``illum`` is 0 or 1 (MTL:
    colour and ambient only, no highlights); ``"mirror"`` for ``illum`` 3 or 5
    (reflection by ray tracing) or ``Ns >= MIRROR_SHININESS``; otherwise
    ``"glossy"``, a Phong lobe of exponent ``Ns``.
    """
    if getattr(material, "is_transmitting", False):
        return "glass"
    if not np.any(np.asarray(material.specular) > 0):
        return None
    if material.illum in NO_SPECULAR_ILLUM:
        return None
    if material.illum in MIRROR_ILLUM or material.shininess >= MIRROR_SHININESS:
        return "mirror"
    return "glossy"


def has_specular(scene) -> bool:
    """Whether any surface of the scene has a specular material (:func:`specular_kind`)."""
    return any(specular_kind(scene.materials[s.material]) is not None for s in scene.surfaces)


# --------------------------------------------------------------------------- helpers

def _element_materials(scene, mesh):
    """Per element: Ks (E, 3), Ns (E,), is_specular (E,), is_mirror (E,)."""
    ns = len(mesh.surface_names)
    ks = np.zeros((ns, 3))
    shin = np.zeros(ns)
    spec = np.zeros(ns, dtype=bool)
    mirror = np.zeros(ns, dtype=bool)
    for s, name in enumerate(mesh.surface_materials):
        try:
            mat = scene.materials[name]
        except KeyError:
            raise RadiosityError(f"mesh surface '{mesh.surface_names[s]}' uses material "
                                 f"'{name}', which the scene does not define") from None
        kind = specular_kind(mat)
        if kind is not None and kind != "glass":        # glass: _element_glass
            ks[s] = mat.specular
            shin[s] = mat.shininess
            spec[s] = True
            mirror[s] = kind == "mirror"
    es = mesh.element_surface
    return ks[es], shin[es], spec[es], mirror[es]


def pane_reflectance(cos_i, ior) -> np.ndarray:
    """Fresnel reflectance of a thin pane, both faces, for incidence cosines ``cos_i``.

    The unpolarised Fresnel reflectance R of one air-glass face (exact
    dielectric formula, ``ior`` n), summed over the light bouncing between the
    two faces of a non-absorbing slab: ``2 R / (1 + R)``; 0.077 at normal
    incidence for n = 1.5, 1 at grazing.

    Parameters
    ----------
    cos_i : (N,) array_like
        |cos| of the angle between the ray and the pane's normal.
    ior : float or (N,) array_like

    Returns
    -------
    (N,) float64
    """
    c = np.clip(np.abs(np.asarray(cos_i, dtype=np.float64)), 0.0, 1.0)
    n = np.asarray(ior, dtype=np.float64)
    sin_t2 = (1.0 - c * c) / (n * n)
    ct = np.sqrt(np.maximum(0.0, 1.0 - sin_t2))
    rs = ((c - n * ct) / np.maximum(c + n * ct, 1e-300)) ** 2
    rp = ((ct - n * c) / np.maximum(ct + n * c, 1e-300)) ** 2
    r = np.where(c > 0, 0.5 * (rs + rp), 1.0)
    return 2 * r / (1 + r)


def _element_glass(scene, mesh):
    """Per element: is_glass (E,), transmission (E, 3), ior (E,)."""
    ns = len(mesh.surface_names)
    glass = np.zeros(ns, dtype=bool)
    trans = np.zeros((ns, 3))
    ior = np.ones(ns)
    for s, name in enumerate(mesh.surface_materials):
        mat = scene.materials.get(name)
        if mat is not None and getattr(mat, "is_transmitting", False):
            glass[s], trans[s], ior[s] = True, mat.transmission, mat.ior
    es = mesh.element_surface
    return glass[es], trans[es], ior[es]


def _glass_split(o, d, t, normal, trans, ior, wgt, eps):
    """The two rays of each ray hitting a pane (module notes): origins, directions, weights
    (2 N, 3) and the source row of each, reflections first."""
    n = normal.copy()
    dn = np.einsum("ij,ij->i", d, n)
    n[dn > 0] *= -1.0                     # the normal on the side the ray came from
    dn = -np.abs(dn)
    hit = o + t[:, None] * d
    r = pane_reflectance(-dn, ior)
    refl = d - 2.0 * dn[:, None] * n
    refl /= np.linalg.norm(refl, axis=1, keepdims=True)
    o2 = np.concatenate([hit + eps * n, hit - eps * n])
    d2 = np.concatenate([refl, d])
    w2 = np.concatenate([wgt * r[:, None], wgt * np.minimum(trans, (1.0 - r)[:, None])])
    src = np.concatenate([np.arange(len(o)), np.arange(len(o))])
    return o2, d2, w2, src


def _shading_table(mesh, element_radiance, interpolation, crease_angle_deg):
    """(vertices, cells, values, flat) the hit shader reads, as the rasterizer draws them."""
    if interpolation == "flat":                      # _gather reads values[cell]
        return (np.zeros((1, 3)), np.zeros((1, 4), np.int64),
                np.ascontiguousarray(element_radiance), True)
    verts, cells, values = vertex_values(mesh, element_radiance, crease_angle_deg)
    return (np.ascontiguousarray(verts), np.ascontiguousarray(cells),
            np.ascontiguousarray(values), False)


@njit
def _barycentric(px, py, pz, verts, ia, ib, ic):
    """Barycentric coordinates of p in triangle (verts[ia], verts[ib], verts[ic]).

    p is projected on the triangle's plane; a degenerate triangle gives (1, 0, 0).
    """
    ax, ay, az = verts[ia, 0], verts[ia, 1], verts[ia, 2]
    ux, uy, uz = verts[ib, 0] - ax, verts[ib, 1] - ay, verts[ib, 2] - az
    vx, vy, vz = verts[ic, 0] - ax, verts[ic, 1] - ay, verts[ic, 2] - az
    wx, wy, wz = px - ax, py - ay, pz - az
    d00 = ux * ux + uy * uy + uz * uz
    d01 = ux * vx + uy * vy + uz * vz
    d11 = vx * vx + vy * vy + vz * vz
    d20 = wx * ux + wy * uy + wz * uz
    d21 = wx * vx + wy * vy + wz * vz
    den = d00 * d11 - d01 * d01
    if den <= 0.0:
        return 1.0, 0.0, 0.0
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return 1.0 - v - w, v, w


@njit
def _gather(image, pix, weight, cell, origin, direction, t, cells, verts, values, flat):
    """image[pix] += weight * (radiance at the hit), for rays that hit a front face.

    Gouraud: linear in the rasterizer's triangle (0, 1, 2) or (0, 2, 3) of the
    hit cell, from the shading vertex values; barycentrics a hair outside the
    triangle (float32 hits) are clamped, not extrapolated. Flat: the cell's value.
    """
    nch = values.shape[1]
    for i in range(cell.shape[0]):
        c = cell[i]
        q = pix[i]
        if flat:
            for k in range(nch):
                image[q, k] += weight[i, k] * values[c, k]
            continue
        px = origin[i, 0] + t[i] * direction[i, 0]
        py = origin[i, 1] + t[i] * direction[i, 1]
        pz = origin[i, 2] + t[i] * direction[i, 2]
        i0, i1, i2, i3 = cells[c, 0], cells[c, 1], cells[c, 2], cells[c, 3]
        l0, l1, l2 = _barycentric(px, py, pz, verts, i0, i1, i2)
        if i3 >= 0:
            m0, m1, m2 = _barycentric(px, py, pz, verts, i0, i2, i3)
            if min(m0, min(m1, m2)) > min(l0, min(l1, l2)):
                i1, i2 = i2, i3
                l0, l1, l2 = m0, m1, m2
        l0 = max(l0, 0.0)
        l1 = max(l1, 0.0)
        l2 = max(l2, 0.0)
        s = l0 + l1 + l2
        if s <= 0.0:
            l0, s = 1.0, 1.0
        for k in range(nch):
            v = (l0 * values[i0, k] + l1 * values[i1, k] + l2 * values[i2, k]) / s
            image[q, k] += weight[i, k] * v


@njit
def _scatter(origin, direction, t, normal, ks, shininess, mirror, reps, weight, u, eps,
             out_o, out_d, out_w, out_src):
    """Reflect the rays at their hits; write the new rays, return how many.

    Ray i hits at ``origin + t direction``, front normal ``normal[i]``. A
    mirror sends one ray along the mirror direction r with weight ``weight *
    ks``; a glossy surface sends ``reps[i]`` rays drawn from the normalized
    Phong lobe ``(n + 1) / (2 pi) cos^n`` around r, using the next rows of
    ``u``, each with weight ``weight * ks / reps[i]``; those leaving below the
    surface are dropped (absorbed). New origins are lifted ``eps`` along the normal.
    """
    m = 0
    row = 0
    for i in range(origin.shape[0]):
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        dx, dy, dz = direction[i, 0], direction[i, 1], direction[i, 2]
        px = origin[i, 0] + t[i] * dx + eps * nx
        py = origin[i, 1] + t[i] * dy + eps * ny
        pz = origin[i, 2] + t[i] * dz + eps * nz
        dn = dx * nx + dy * ny + dz * nz
        rx, ry, rz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
        rl = math.sqrt(rx * rx + ry * ry + rz * rz)
        rx, ry, rz = rx / rl, ry / rl, rz / rl
        if mirror[i]:
            out_o[m, 0], out_o[m, 1], out_o[m, 2] = px, py, pz
            out_d[m, 0], out_d[m, 1], out_d[m, 2] = rx, ry, rz
            for k in range(3):
                out_w[m, k] = weight[i, k] * ks[i, k]
            out_src[m] = i
            m += 1
            continue
        # orthonormal frame (t, s, r): Duff et al. 2017
        sign = 1.0 if rz >= 0.0 else -1.0
        a = -1.0 / (sign + rz)
        b = rx * ry * a
        tx, ty, tz = 1.0 + sign * rx * rx * a, sign * b, -sign * rx
        sx, sy, sz = b, sign + ry * ry * a, -ry
        inv_exp = 1.0 / (shininess[i] + 1.0)
        share = 1.0 / reps[i]
        for _ in range(reps[i]):
            cos_a = u[row, 0] ** inv_exp
            sin_a = math.sqrt(max(0.0, 1.0 - cos_a * cos_a))
            phi = 2.0 * math.pi * u[row, 1]
            row += 1
            ca, sa = sin_a * math.cos(phi), sin_a * math.sin(phi)
            qx = ca * tx + sa * sx + cos_a * rx
            qy = ca * ty + sa * sy + cos_a * ry
            qz = ca * tz + sa * sz + cos_a * rz
            if qx * nx + qy * ny + qz * nz <= 0.0:
                continue
            ql = math.sqrt(qx * qx + qy * qy + qz * qz)
            out_o[m, 0], out_o[m, 1], out_o[m, 2] = px, py, pz
            out_d[m, 0], out_d[m, 1], out_d[m, 2] = qx / ql, qy / ql, qz / ql
            for k in range(3):
                out_w[m, k] = weight[i, k] * ks[i, k] * share
            out_src[m] = i
            m += 1
    return m


def _lobe_samples(rng, reps, split, k):
    """Uniform numbers (sum(reps), 2) for the glossy rays, path by path.

    A path's first glossy reflection (``split``) takes k stratified pairs: a
    jittered sqrt(k) x sqrt(k) grid when k is square, else Latin hypercube
    samples (one per row and column of a k x k grid); later ones take one
    uniform pair.
    """
    n_rows = int(reps.sum())
    u = rng.random((n_rows, 2))
    n_split = int(split.sum())
    if n_split == 0:
        return u
    rows = np.repeat(split, reps)
    us = u[rows].reshape(n_split, k, 2)
    m = math.isqrt(k)
    if m * m == k:
        i, j = np.divmod(np.arange(k), m)
        us = (np.stack([i, j], axis=1)[None] + us) / m
    else:
        perm = np.stack([np.argsort(rng.random((n_split, k)), axis=1) for _ in range(2)], axis=2)
        us = (perm + us) / k
    u[rows] = us.reshape(-1, 2)
    return u


# --------------------------------------------------------------------------- public

def specular_image(scene, mesh, element_radiance, camera, *, spp: int = 4, max_depth: int = 4,
                   glossy_samples: int = 16, seed: int = 0, ray_scene=None,
                   interpolation: str = "gouraud",
                   crease_angle_deg: float = 30.0) -> np.ndarray:
    """The specular component seen by the camera, to add to the diffuse image.

    Parameters
    ----------
    scene : Scene
        Its materials give ``Ks`` (``specular``), ``Ns`` (``shininess``) and
        ``illum``; see :func:`specular_kind` for the mirror and glossy rules.
    mesh : Mesh
        The mesh the solution lives on; rays are traced against its elements.
    element_radiance : (E, 3) array_like
        Outgoing radiance L = B / pi of each element (emission included), as
        ``Result.element_radiance``.
    camera : Camera
        The camera of the diffuse image.
    spp : int, default 4
        Samples per pixel, at the rasterizer's sample positions
        (:func:`radiosity.raster.sample_offsets`), box filtered.
    max_depth : int, default 4
        Most specular reflections along a path; 0 gives a zero image, 1 shows
        the diffuse solution in mirrors and highlights, 2 and more add
        reflections of specular surfaces in specular surfaces.
    glossy_samples : int, default 16
        Lobe samples at a path's first glossy reflection, per pixel sample;
        later glossy reflections on the same path take one sample each (path
        tracing), so the ray count does not grow with ``glossy_samples ** depth``.
    seed : int, default 0
        Seeds the lobe sampling; the image is a deterministic function of it.
    ray_scene : RayScene, optional
        A :class:`radiosity.rays.RayScene` over ``mesh.vertices`` and
        ``mesh.elements`` to reuse; built when not given.
    interpolation : {"gouraud", "flat", "cubic"}, default "gouraud"
        How the solution is read at a hit point: as the rasterizer's Gouraud
        shading (``"cubic"`` falls back to it) or the element's constant.
    crease_angle_deg : float, default 30
        Crease angle of the Gouraud vertex averaging; pass the diffuse image's.

    Returns
    -------
    (H, W, 3) float32
        Specular radiance per pixel, zero wherever no specular surface is seen
        and exactly zero everywhere when the scene has no specular material.
    """
    values = np.asarray(element_radiance, dtype=np.float64)
    if values.shape != (mesh.n_elements, 3):
        raise ValueError(f"element radiance must have shape ({mesh.n_elements}, 3), "
                         f"got {values.shape}")
    if int(max_depth) < 0:
        raise RadiosityError(f"max_depth must be >= 0, got {max_depth}")
    if int(glossy_samples) < 1:
        raise RadiosityError(f"glossy_samples must be >= 1, got {glossy_samples}")
    if interpolation not in _INTERPOLATIONS:
        raise RadiosityError(f"unknown interpolation '{interpolation}' (flat, gouraud or cubic)")
    offsets = sample_offsets(spp)             # validates spp
    proj = Projection.from_camera(camera)
    h, w = proj.height, proj.width
    image = np.zeros((h * w, 3))
    ks, shin, spec, mirror = _element_materials(scene, mesh)
    glass, trans, ior = _element_glass(scene, mesh)
    if int(max_depth) == 0 or not (spec.any() or glass.any()):
        return image.reshape(h, w, 3).astype(np.float32)

    if ray_scene is None:
        from ..rays import RayScene
        ray_scene = RayScene(mesh.vertices, mesh.elements)
    elif ray_scene.n_cells != mesh.n_elements:
        raise ValueError(f"ray_scene has {ray_scene.n_cells} cells; it must be built over "
                         f"mesh.elements ({mesh.n_elements})")
    normal = ray_scene.cell_normal
    shading = ShadingNormals(scene, mesh, crease_angle_deg)
    eps = float(ray_scene.eps)
    sh_verts, sh_cells, sh_values, flat = _shading_table(mesh, values, interpolation,
                                                         crease_angle_deg)
    rng = np.random.default_rng(seed)
    k_glossy = int(glossy_samples)
    sky = getattr(scene, "sky", None)

    # The rasterizer samples at offsets snapped to its 1/2^SUBPIXEL_BITS pixel grid.
    sub = 1 << SUBPIXEL_BITS
    offsets = np.minimum(np.rint(offsets * sub), sub - 1) / sub
    ns = len(offsets)
    n_samples = h * w * ns
    for start in range(0, n_samples, _CHUNK):
        idx = np.arange(start, min(n_samples, start + _CHUNK))
        pix, s = np.divmod(idx, ns)
        py, px = np.divmod(pix, w)
        d = proj.pixel_rays(np.stack([px + offsets[s, 0], py + offsets[s, 1]], axis=1))
        o = np.broadcast_to(proj.origin, d.shape)
        cell, t, front = ray_scene.intersect(o, d)
        wgt = np.full((len(idx), 3), 1.0 / ns)
        branched = np.zeros(len(idx), dtype=bool)
        for _ in range(int(max_depth)):
            # reflect where a ray met the front of a specular element; split at glass
            pane = (cell >= 0) & glass[np.maximum(cell, 0)]
            live = (front & spec[np.maximum(cell, 0)]) | pane
            if not live.any():
                break
            cell, t, d, o, wgt, pix, branched, pane = (
                x[live] for x in (cell, t, d, o, wgt, pix, branched, pane))
            if pane.any():
                go, gd, gw, gs = _glass_split(o[pane], d[pane], t[pane], normal[cell[pane]],
                                              trans[cell[pane]], ior[cell[pane]], wgt[pane],
                                              eps)
                gpix, gbr = pix[pane][gs], branched[pane][gs]
                cell, t, d, o, wgt, pix, branched = (
                    x[~pane] for x in (cell, t, d, o, wgt, pix, branched))
            glossy = ~mirror[cell]
            split = glossy & ~branched      # a path's first glossy reflection branches
            reps = np.where(split, k_glossy, 1).astype(np.int64)
            u = _lobe_samples(rng, reps[glossy], split[glossy], k_glossy)
            n_out = int(reps.sum())
            o2, d2, w2 = np.empty((n_out, 3)), np.empty((n_out, 3)), np.empty((n_out, 3))
            src = np.empty(n_out, np.int64)
            # reflect about the interpolated shading normal, not the facet's
            n_hit = shading(cell, o + t[:, None] * d)
            n_hit = np.where((np.einsum("ij,ij->i", n_hit, d) < 0)[:, None], n_hit, normal[cell])
            m = _scatter(np.ascontiguousarray(o), np.ascontiguousarray(d), t,
                         np.ascontiguousarray(n_hit), np.ascontiguousarray(ks[cell]),
                         shin[cell], mirror[cell], reps, wgt, u, eps, o2, d2, w2, src)
            o, d, wgt, src = o2[:m], d2[:m], w2[:m], src[:m]
            pix = pix[src]
            branched = (branched | glossy)[src]
            if pane.any():
                o, d, wgt = np.concatenate([o, go]), np.concatenate([d, gd]), \
                    np.concatenate([wgt, gw])
                pix, branched = np.concatenate([pix, gpix]), np.concatenate([branched, gbr])
            cell, t, front = ray_scene.intersect(o, d)
            # backs of surfaces see black, misses the sky (black without one)
            _gather(image, pix[front], wgt[front], cell[front], o[front], d[front], t[front],
                    sh_cells, sh_verts, sh_values, flat)
            if sky is not None and np.any(cell < 0):
                miss = cell < 0
                np.add.at(image, pix[miss], wgt[miss] * sky.radiance(d[miss]))
    return image.reshape(h, w, 3).astype(np.float32)
