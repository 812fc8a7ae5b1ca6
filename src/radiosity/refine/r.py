"""r-refinement: move the mesh lines of each surface toward where the radiosity changes.

Keeps the count and the quad-grid topology of a uniform mesh and moves the
grid lines of every planar quad face, direction by direction, so that the
radiosity variation is spread evenly over the cells (equidistribution of a
gradient monitor); the moved mesh is then solved again.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import grid_cells
from ..meshing.mesh import Mesh
from ..meshing.uniform import (VertexPool, bilinear_points, grid_counts, is_planar_convex_quad,
                               resolve_max_edge, surface_cells)
from ..scene import Surface
from .h import luminance
from .topology import conforming, mesh_from_cells

__all__ = ["refine_r"]


def _equidistribute(density: np.ndarray, n: int) -> np.ndarray:
    """n + 1 lines in [0, 1] with equal integrals of a piecewise-constant density."""
    m = len(density)
    cum = np.concatenate([[0.0], np.cumsum(density)]) / max(density.sum(), 1e-300)
    x = np.linspace(0.0, 1.0, m + 1)
    lines = np.interp(np.linspace(0.0, 1.0, n + 1), cum, x)
    lines[0], lines[-1] = 0.0, 1.0
    return lines


def _monitor(Y: np.ndarray, axis: int, strength: float, min_size: float, max_size: float,
             samples: int) -> np.ndarray:
    """Density along one grid direction from the variation of Y (fine samples).

    ``Y`` is normalized by its mean; the density is ``1 + strength * c`` with c the
    relative change of Y across one uniform cell (averaged across the other
    direction), clamped so that no cell is smaller than ``min_size`` or larger
    than ``max_size`` times the uniform one.
    """
    d = np.abs(np.diff(Y, axis=axis)).mean(axis=1 - axis)        # (m - 1,) between samples
    if d.size == 0 or not np.isfinite(d).all() or d.max() <= 0:
        return np.ones(Y.shape[axis])
    g = np.concatenate([[d[0]], 0.5 * (d[1:] + d[:-1]), [d[-1]]])  # at the samples
    for _ in range(samples // 2 + 1):                             # [1 2 1] smoothing
        g = np.concatenate([[g[0]], g, [g[-1]]])
        g = 0.25 * g[:-2] + 0.5 * g[1:-1] + 0.25 * g[2:]
    rho = 1.0 + strength * samples * g
    for _ in range(8):
        rho = np.clip(rho, rho.mean() / max_size, rho.mean() / min_size)
    return rho


def refine_r(scene, mesh: Mesh, patch_radiosity, *, max_edge: float | None = None,
             patches: int | None = None, strength: float = 2.0, min_size: float = 0.3,
             max_size: float = 2.0, samples: int = 4) -> Mesh:
    """r-refinement: move the grid lines of every quad face toward radiosity gradients.

    Each planar convex quad face keeps the ``nu x nv`` grid of the uniform mesh
    (same ``max_edge`` or ``patches``), but its lines along each direction are
    placed so that every column (row) holds the same share of a monitor
    ``1 + strength * c``, with c the relative change of the luminance of the
    solution across one uniform cell (sampled ``samples`` times per cell,
    averaged across the other direction); no cell shrinks below ``min_size`` or
    grows beyond ``max_size`` times the uniform cell. Other faces keep
    their uniform triangles. Patches are the moved cells (elements = patches,
    made conforming where two faces of one surface now cut their shared edge
    differently). Solve the returned mesh again (new form factors).

    Parameters
    ----------
    scene : Scene
    mesh : Mesh
        The solved mesh (any: the solution is sampled by nearest patch).
    patch_radiosity : (P, C) array_like
    max_edge, patches : optional
        Size of the uniform grid, as given to :func:`mesh_scene` for ``mesh``
        (neither: its default patch count).
    strength, min_size, max_size, samples : float, float, float, int

    Returns
    -------
    Mesh
    """
    max_edge = resolve_max_edge(scene, max_edge, patches)
    B = np.asarray(patch_radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    Yp = luminance(B)
    verts, pats, psurf = [], [], []
    nv = 0
    for si, s in enumerate(scene.surfaces):
        scale = float(np.ptp(s.vertices, axis=0).max())
        pool = VertexPool(scale)
        cells = []
        others = []
        mine = np.nonzero(mesh.patch_surface == si)[0]
        cen = mesh.patch_centroid[mine]
        nrm = mesh.patch_normal[mine]
        for k in range(s.n_faces):
            p = s.face(k)
            if not is_planar_convex_quad(p):
                others.append(p)
                continue
            nu, nv_ = grid_counts(p, max_edge)
            fn = np.cross(p[1] - p[0], p[3] - p[0])
            fn /= np.linalg.norm(fn)
            on = (nrm @ fn > 0.99) & (np.abs((cen - p[0]) @ fn) < 1e-3 * max(scale, 1e-300))
            su = np.linspace(0, 1, samples * nu + 1)
            sv = np.linspace(0, 1, samples * nv_ + 1)
            uc, vc = 0.5 * (su[1:] + su[:-1]), 0.5 * (sv[1:] + sv[:-1])
            S, T = np.meshgrid(uc, vc, indexing="ij")
            lines_u = np.linspace(0, 1, nu + 1)
            lines_v = np.linspace(0, 1, nv_ + 1)
            if on.sum() >= 1 and strength > 0:
                tree = cKDTree(cen[on])
                _, j = tree.query(bilinear_points(p, S, T).reshape(-1, 3))
                Y = Yp[mine[on]][j].reshape(S.shape)
                if Y.mean() > 0:
                    Y = Y / Y.mean()
                    if nu > 1:
                        lines_u = _equidistribute(_monitor(Y, 0, strength, min_size, max_size, samples), nu)
                    if nv_ > 1:
                        lines_v = _equidistribute(_monitor(Y, 1, strength, min_size, max_size, samples), nv_)
            G, H = np.meshgrid(lines_u, lines_v, indexing="ij")
            ids = pool.add(bilinear_points(p, G, H).reshape(-1, 3)).reshape(nu + 1, nv_ + 1)
            cells.append(grid_cells(ids))
        if others:
            sub_pool, sub_cells = surface_cells(Surface.from_polygons(s.name, s.material, others),
                                                 max_edge)
            base = pool.n
            pool.add(sub_pool.array())
            cells.append(np.where(sub_cells >= 0, sub_cells + base, -1))
        cells = np.concatenate(cells)
        P, remap = pool.finish()
        cells = np.where(cells >= 0, remap[np.maximum(cells, 0)], -1)
        pats.append(np.where(cells >= 0, cells + nv, -1))
        psurf.append(np.full(len(cells), si))
        verts.append(P)
        nv += len(P)
    patches_all = np.concatenate(pats).astype(np.int64)
    out = mesh_from_cells(mesh, np.concatenate(verts), patches_all, np.arange(len(patches_all)),
                          patches=patches_all, patch_surface=np.concatenate(psurf))
    out, _, _ = conforming(out)
    return out
