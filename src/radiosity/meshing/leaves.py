"""The leaf elements of a hierarchy as the Mesh that shading, rendering and export read.

Hierarchical radiosity solves on a tree of elements (:mod:`.hierarchy`); what
is drawn is its leaves. :func:`leaf_mesh` makes each leaf both a patch and an
element of a :class:`~radiosity.meshing.mesh.Mesh`, in the scene's surface
order, with vertices merged within a surface (positions equal to 1e-9 of the
surface's size) and never across surfaces, as every other mesh of the program.

Neighbours refined to different depths leave hanging (T-) vertices on the
coarser side's edges; the mesh returned here still has them (its patches are
the leaves as they are). :func:`radiosity.refine.topology.conforming` makes
the elements conforming for Gouraud shading; the pipeline calls it.
"""

from __future__ import annotations

import numpy as np

from ..geometry import unique_rows
from ..scene import Scene
from .hierarchy import Hierarchy
from .mesh import Mesh

__all__ = ["leaf_mesh", "MERGE_TOL"]

#: Corners closer than this, relative to their surface's size, are one vertex.
MERGE_TOL = 1e-9


def leaf_mesh(h: Hierarchy, scene: Scene, leaves=None) -> tuple[Mesh, np.ndarray]:
    """The leaves of ``h`` as patches and elements (one element per patch).

    Parameters
    ----------
    h : Hierarchy
        Built by :func:`~radiosity.meshing.hierarchy.build_hierarchy` from ``scene``.
    scene : Scene
        Gives the surfaces' names and materials (reflectance, emitted
        radiance), as :func:`~radiosity.meshing.uniform.assemble_mesh` takes them.
    leaves : (L,) int array_like, optional
        The element ids to use; default ``h.leaves()``. Any set of elements
        that tiles the surfaces (for instance the roots, or the leaves as
        they were after an earlier pass) works.

    Returns
    -------
    mesh : Mesh
        ``L`` patches and ``L`` elements (row ``i`` of both is the same cell),
        sorted by surface, then by element id; triangles pad with -1.
    ids : (L,) int64
        The hierarchy element id of each patch (and element) row.
    """
    ids = h.leaves() if leaves is None else np.asarray(leaves, dtype=np.int64).ravel()
    surf = h.surface[ids]
    order = np.argsort(surf, kind="stable")
    ids, surf = ids[order], surf[order]
    n = len(ids)
    corners = h.corners[ids]                         # (L, 4, 3)
    quad = h.is_quad[ids]
    # corner slots in use: all four of a quad, three of a triangle
    used = np.ones((n, 4), dtype=bool)
    used[:, 3] = quad
    pts = corners[used]                              # (K, 3), row-major over (cell, corner)
    psurf = np.repeat(surf, used.sum(axis=1))
    # quantise each surface's corners to MERGE_TOL of its size; equal keys are one vertex
    n_surf = len(scene.surfaces)
    lo = np.full((max(n_surf, 1), 3), np.inf)
    hi = np.full((max(n_surf, 1), 3), -np.inf)
    if len(pts):
        # psurf is sorted: each surface's corners are one run
        starts = np.flatnonzero(np.r_[True, psurf[1:] != psurf[:-1]])
        lo[psurf[starts]] = np.minimum.reduceat(pts, starts, axis=0)
        hi[psurf[starts]] = np.maximum.reduceat(pts, starts, axis=0)
    size = np.where(np.isfinite(hi - lo), hi - lo, 0.0).max(axis=1)
    step = MERGE_TOL * np.maximum(size, 1e-300)
    q = np.rint((pts - lo[psurf]) / step[psurf, None]).astype(np.int64)
    # equal (surface, quantised position) keys are one vertex, numbered in key
    # order, each at its first corner's position
    first, inverse = unique_rows(np.column_stack([psurf, q]))
    vertices = pts[first] if len(q) else np.zeros((0, 3))
    cells = np.full((n, 4), -1, dtype=np.int64)
    cells[used] = inverse
    reflectance, emitted_radiance = scene.surface_optics()
    mesh = Mesh(
        vertices=np.ascontiguousarray(vertices, dtype=np.float64),
        patches=cells,
        patch_surface=surf.astype(np.int64),
        elements=cells.copy(),
        element_patch=np.arange(n, dtype=np.int64),
        surface_names=[s.name for s in scene.surfaces],
        surface_materials=[s.material for s in scene.surfaces],
        reflectance=reflectance,
        emitted_radiance=emitted_radiance,
    )
    return mesh, ids.astype(np.int64)
