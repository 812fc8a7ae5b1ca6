"""Ray-cast hemicube form factors: "for each patch ray trace through the hemicube".

The same hemicube as :mod:`.hemicube` (same pixels, same exact delta form
factors), but instead of rasterizing every patch onto it, one ray per pixel is
traced from the sending patch's centroid through the pixel with Embree; the
patch it hits first, from the front, receives the pixel's delta form factor.
A hit on a back face receives nothing (backs are opaque and black).

Against aliasing, each sender's hemicube can be turned about its normal by a
random angle (``rotate``) and each ray moved to a random point of its pixel
(``jitter``); both are seeded per patch, so results are deterministic and do
not depend on chunking. The delta form factor of a jittered pixel is kept: it
is the pixel's exact integral, and the sample point is uniform in it.

Glass (``transmission``): a ray that meets a pane (either side) gives the pane
its pixel as any patch, then goes on; each later patch it meets from the front
receives the pixel's delta form factor times the luminance-weighted
transmittance of the panes before it (:meth:`radiosity.rays.RayScene.luminous_transmittance`
of the ray up to ``eps`` short of that patch, the light queries' own walk),
until a ray meets an opaque patch or has crossed
:data:`radiosity.rays.MAX_CROSSINGS` panes (docs/glass.md).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..geometry import tangent_frames
from .hemicube import FACE_AXES, delta_form_factors, hemicube_resolution
from .sparse import CSRBuilder

__all__ = ["raycast_form_factors", "RaycastRows", "hemicube_pixel_grid"]


def hemicube_pixel_grid(res: int):
    """Pixel centres and sizes of the hemicube in the patch frame.

    Returns
    -------
    centres : (3 res^2, 3) float64
        In the same order as :func:`~.hemicube.delta_form_factors`.
    du, dv : (3 res^2, 3) float64
        The pixel's edge vectors (for jittering within it).
    """
    cs, dus, dvs = [], [], []
    for face in range(5):
        rows = res if face == 0 else res // 2
        v0 = -1.0 if face == 0 else 0.0
        u = -1.0 + (np.arange(res) + 0.5) * (2.0 / res)
        v = v0 + (np.arange(rows) + 0.5) * ((1.0 - v0) / rows)
        uu, vv = np.meshgrid(u, v)
        fa, fs, ua, us, va, vs = FACE_AXES[face]
        p = np.zeros(uu.shape + (3,))
        p[..., fa] = fs
        p[..., ua] = us * uu
        p[..., va] = vs * vv
        du = np.zeros(3)
        du[ua] = us * 2.0 / res
        dv = np.zeros(3)
        dv[va] = vs * (1.0 - v0) / rows
        cs.append(p.reshape(-1, 3))
        dus.append(np.broadcast_to(du, (uu.size, 3)))
        dvs.append(np.broadcast_to(dv, (uu.size, 3)))
    return np.concatenate(cs), np.concatenate(dus), np.concatenate(dvs)


class RaycastRows:
    """Ray-cast hemicube rows on demand: ``rows_dense(senders)`` traces their hemicubes.

    Each row depends only on its sender and the seed (the rotation and jitter
    are drawn from ``default_rng([seed, i])``), so any partition of the rows
    into blocks (threads, chunks, cluster tasks) gives the same matrix.

    Parameters
    ----------
    mesh : Mesh
        Or anything with ``vertices``, ``patches``, ``patch_normal``,
        ``patch_centroid`` and ``n_patches``.
    resolution : int, optional
        Hemicube pixels along a full face edge (even).
    rotate, jitter : bool
    seed : int
    ray_scene : RayScene, optional
        An Embree scene of ``mesh.patches`` to reuse (it carries its own glass).
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch, as :func:`raycast_form_factors`.
    """

    def __init__(self, mesh, resolution: int | None = None, *, rotate: bool = True,
                 jitter: bool = True, seed: int = 0, ray_scene=None, transmission=None):
        from ..rays import RayScene

        if ray_scene is None:
            ray_scene = RayScene(mesh.vertices, mesh.patches,
                                 transmission=per_channel(transmission, mesh.n_patches))
        self.rs = ray_scene
        self.glass = _glass_cells(ray_scene)
        self.n = mesh.n_patches
        self.shape = (self.n, self.n)
        self.resolution = hemicube_resolution(resolution, mesh.n_patches)
        self.dff = delta_form_factors(self.resolution)
        self.centres, self.du, self.dv = hemicube_pixel_grid(self.resolution)
        first_edge = mesh.vertices[mesh.patches[:, 1]] - mesh.vertices[mesh.patches[:, 0]]
        self.frames = tangent_frames(mesh.patch_normal, first_edge)     # rows t1, t2, n
        self.origins = mesh.patch_centroid + self.rs.eps * mesh.patch_normal
        self.rotate, self.jitter, self.seed = rotate, jitter, seed

    def rows_dense(self, senders: np.ndarray) -> np.ndarray:
        """Rows ``senders`` of F as a dense ``(len(senders), P)`` float64 block."""
        n, npix, dff = self.n, len(self.dff), self.dff
        senders = np.asarray(senders, dtype=np.int64)
        local = np.broadcast_to(self.centres, (len(senders), npix, 3)).copy()
        for k, i in enumerate(senders):
            rng = np.random.default_rng([self.seed, int(i)])
            if self.jitter:
                a = rng.random((npix, 2)) - 0.5
                local[k] += a[:, :1] * self.du + a[:, 1:] * self.dv
            if self.rotate:
                t = rng.random() * 2 * np.pi
                c, s = np.cos(t), np.sin(t)
                x, y = local[k, :, 0].copy(), local[k, :, 1].copy()
                local[k, :, 0], local[k, :, 1] = c * x - s * y, s * x + c * y
        # patch frame to world: d = x t1 + y t2 + z n
        dirs = np.einsum("spa,sab->spb", local, self.frames[senders])
        dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
        org = np.repeat(self.origins[senders], npix, axis=0)
        cell, t, front = self.rs.intersect(org, dirs.reshape(-1, 3))
        row = np.repeat(np.arange(len(senders)), npix)
        w = np.tile(dff, len(senders))
        ok = (cell >= 0) & front
        dense = np.bincount(row[ok] * n + cell[ok], weights=w[ok],
                            minlength=len(senders) * n).reshape(len(senders), n)
        if self.glass is not None:
            _through_panes(self.rs, self.glass, org, dirs.reshape(-1, 3), cell, t, row, w, dense)
        return dense


def raycast_form_factors(mesh, resolution: int | None = None, *, rotate: bool = True,
                         jitter: bool = True, seed: int = 0, ray_scene=None,
                         progress=None, chunk_rays: int = 1 << 20,
                         transmission=None) -> sp.csr_matrix:
    """Patch-to-patch form factors by tracing one ray per hemicube pixel.

    Parameters
    ----------
    mesh : Mesh
    resolution : int, optional
        Hemicube pixels along a full face edge (even): 3 resolution^2 rays per patch.
        Default: :func:`~radiosity.formfactors.hemicube.auto_resolution` of the patch count.
    rotate, jitter : bool
        Random turn of each hemicube about its normal; random point within each pixel.
    seed : int
    ray_scene : RayScene, optional
        Reuse an existing Embree scene of ``mesh.patches``.
    progress : callable, optional
        Called with the number of rows finished after each chunk.
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch (per channel: reduced to its
        luminance-weighted mean); None or all 0: no glass, and the result is
        bit for bit that of a scene without it. Ignored when ``ray_scene`` is
        given (which carries its own).

    Returns
    -------
    scipy.sparse.csr_matrix, (P, P) float32
    """
    rows = RaycastRows(mesh, resolution, rotate=rotate, jitter=jitter, seed=seed,
                       ray_scene=ray_scene, transmission=transmission)
    n = rows.n
    per_chunk = max(1, chunk_rays // len(rows.dff))
    out = CSRBuilder((n, n))
    for start in range(0, n, per_chunk):
        out.append(rows.rows_dense(np.arange(start, min(n, start + per_chunk))))
        if progress is not None:
            progress(min(n, start + per_chunk) - start)
    return out.tocsr()


def per_channel(transmission, n):
    """(n, 3) transmission for a RayScene from (n,) or (n, 3); None without glass."""
    if transmission is None:
        return None
    t = np.asarray(transmission, dtype=np.float64)
    t = np.repeat(t.reshape(n, 1), 3, axis=1) if t.ndim == 1 else t.reshape(n, 3)
    return t if np.any(t > 0) else None


def _glass_cells(rs):
    """(N,) bool: the cells of ``rs`` a ray goes on through (T > 0); None without glass."""
    return rs.glass_cells if rs.has_glass else None


def _through_panes(rs, glass, org, dirs, cell, t, row, w, dense):
    """Add to ``dense`` (senders, P) what the rays in ``(org, dirs)`` deliver past the
    panes they met first: each next patch met from the front gets the ray's delta form
    factor ``w`` times the transmittance of the panes before it."""
    from ..rays import MAX_CROSSINGS

    n = dense.shape[1]
    live = np.flatnonzero((cell >= 0) & glass[np.maximum(cell, 0)])
    near = t[live]
    for _ in range(MAX_CROSSINGS):
        if len(live) == 0:
            break
        # on from eps past the pane: the step the light queries take (a two-sided
        # pane's back copy, 1e-6 of the extent away, counts T = 1 and is skipped)
        c, tt, fr = rs.intersect(org[live], dirs[live], near + rs.eps)
        hit = c >= 0
        live, c, tt, fr = live[hit], c[hit], tt[hit], fr[hit]
        through = rs.luminous_transmittance(org[live], dirs[live], np.maximum(tt - rs.eps, 0.0))
        get = fr & (through > 0)
        np.add.at(dense.reshape(-1), row[live[get]] * n + c[get], w[live[get]] * through[get])
        go = glass[c] & (through > 0)
        live, near = live[go], tt[go]
