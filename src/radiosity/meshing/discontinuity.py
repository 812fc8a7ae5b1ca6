"""Discontinuity meshing (a priori): mesh lines where the radiosity jumps or kinks.

Before anything is solved, the lines along which the radiosity function is
discontinuous (D0) or has discontinuous derivatives (D1, D2) are computed from
the geometry and built into the mesh, so that no patch or element straddles
them (Heckbert 1992; Lischinski, Tampieri and Greenberg 1992):

Contacts and object boundaries (D0)
    Where another surface touches a face (an edge of it lies in the face's
    plane: the blocks' footprints on the floor) or lies flat against it (the
    light, 0.5 mm under the ceiling), the outline is a contact line. The two
    sides of a contact line do not share vertices, so nothing is averaged
    across it: the floor under a block (dark, and hidden) does not darken the
    floor around it.

Material boundaries
    Every surface has one material and surfaces never share vertices, so every
    albedo change is a mesh line already.

Shadow boundaries (D1, D2)
    The umbra and penumbra edges of polygonal emitters and occluders: the
    visual events between a light's corners and edges and the occluders'
    silhouette edges and vertices, projected onto each receiver and traced so
    that only the parts actually seen remain (:mod:`.shadows`). For the
    Cornell box these are the light's corners and edges projected through the
    blocks' top and vertical silhouette edges onto the floor, the walls and the
    short block.

Meshing
    Each surface is first meshed uniformly (:func:`radiosity.meshing.mesh_scene`'s
    quad grids and bisected triangles), then its cells are cut along the lines
    into convex triangles and quads (:mod:`.cutting`). Patches are these
    cells, so patches follow the lines and the form factors see the shadows;
    elements nest in patches. The mesh is conforming (no T-vertices).

This module is the entry point; the stages live beside it: :mod:`.faces` (the
scene's polygons in 2-D, and :class:`DiscontinuityLine`), :mod:`.contacts`
(:func:`contact_lines`), :mod:`.shadows` (:func:`shadow_lines`) and
:mod:`.cutting` (cells cut along the lines, regions split at contacts).
"""

from __future__ import annotations

import warnings

import numpy as np

from ..geometry import cell_edges
from ..scene import Scene
from .contacts import contact_lines
from .cutting import cut_surface, separate_contact_regions
from .faces import DiscontinuityLine, dist_to_segment, scene_extent, scene_faces
from .mesh import Mesh
from .shadows import cone_lines, shadow_lines
from .uniform import (VertexPool, assemble_mesh, check_element_split, finish_surface,
                      resolve_max_edge, surface_cells)

__all__ = ["DiscontinuityLine", "discontinuity_lines", "contact_lines", "shadow_lines",
           "discontinuity_mesh", "edges_on_line"]

_MAX_FACES = 2000               # the line search is pairwise over polygons


def discontinuity_lines(scene: Scene, *, contacts: bool = True, shadows: bool = True,
                        trace: bool = True) -> list[DiscontinuityLine]:
    """Contact lines, then shadow lines, of every non-emitting face.

    The search is pairwise over polygons, meant for scenes of modelled polygons
    (the Cornell box has 16); above 2000 polygons no lines are computed (with a
    warning) and the mesh is the uniform one.

    Parameters
    ----------
    scene : Scene
    contacts, shadows : bool
        Which lines to compute (:func:`contact_lines`, :func:`shadow_lines`).
    trace : bool
        Keep only the shadow lines' visible parts (see :func:`shadow_lines`).

    Returns
    -------
    list of DiscontinuityLine
    """
    n_faces = sum(s.n_faces for s in scene.surfaces)
    if n_faces > _MAX_FACES:
        warnings.warn(f"discontinuity meshing skipped: {n_faces} polygons (at most "
                      f"{_MAX_FACES}); the mesh is uniform", stacklevel=2)
        return []
    out = []
    if contacts:
        out += contact_lines(scene)
    if shadows:
        out += shadow_lines(scene, trace=trace)
        out += cone_lines(scene)
    return out


def discontinuity_mesh(scene: Scene, max_edge: float | None = None, patches: int | None = None,
                       *, lines: list[DiscontinuityLine] | None = None, element_split: int = 1,
                       snap: float = 0.05, contacts: bool = True, shadows: bool = True) -> Mesh:
    """A mesh whose patch boundaries follow the discontinuity lines.

    Parameters
    ----------
    scene : Scene
    max_edge, patches : optional
        Size of the underlying uniform mesh, as for :func:`mesh_scene` (the cuts
        add patches: expect a few hundred more on the Cornell box).
    lines : list of DiscontinuityLine, optional
        Lines to use (default :func:`discontinuity_lines`).
    element_split : int
        Each patch is cut into ``element_split**2`` elements.
    snap : float
        Interior cell corners closer to a line than ``snap * max_edge`` are
        moved onto it (no slivers thinner than that); corners on a face's
        boundary, which cannot move, count as on a line within 0.01 of the edge.
    contacts, shadows : bool
        Which lines to compute when ``lines`` is not given.

    Returns
    -------
    Mesh
        Conforming patches and elements; vertices are not shared across
        contact lines (both sides keep their own copies, at the same positions).
    """
    max_edge = resolve_max_edge(scene, max_edge, patches)
    check_element_split(element_split)
    if lines is None:
        lines = discontinuity_lines(scene, contacts=contacts, shadows=shadows)
    ext = scene_extent(scene)
    faces = scene_faces(scene)
    by_surface: dict[int, list] = {}
    for ln in lines:
        by_surface.setdefault(ln.surface, []).append(ln)
    parts = []
    for si, s in enumerate(scene.surfaces):
        pool, cells = surface_cells(s, max_edge)
        P, remap = pool.finish()
        cells = np.where(cells >= 0, remap[np.maximum(cells, 0)], -1)
        scale = float(np.ptp(P, axis=0).max())
        sfaces = [f for f in faces if f.surface == si]
        P, patches_s, contacts2d = cut_surface(P, cells, sfaces, by_surface.get(si, []),
                                               max_edge, snap, ext)
        if element_split > 1:
            sub = VertexPool(scale)
            sub.add(P)
            P, patches_s, elements_s, parent = finish_surface(sub, patches_s, element_split)
        else:
            elements_s, parent = patches_s.copy(), np.arange(len(patches_s))
        P, patches_s, elements_s = separate_contact_regions(P, patches_s, elements_s, parent,
                                                            sfaces, contacts2d, max_edge, ext)
        parts.append((P, patches_s, elements_s, parent))
    return assemble_mesh(scene, parts)


def edges_on_line(mesh: Mesh, line: DiscontinuityLine, tol: float) -> np.ndarray:
    """Element edges of the line's surface that lie on the line.

    Parameters
    ----------
    mesh : Mesh
    line : DiscontinuityLine
    tol : float
        Largest distance of an edge's ends from the line, scene units.

    Returns
    -------
    (n, 2, 3) float64
        End points of each edge on the line (longer than ``tol``), scene units.
    """
    _, _, ia, ib = cell_edges(mesh.elements[mesh.element_surface == line.surface])
    a, b = mesh.vertices[ia], mesh.vertices[ib]
    la, lb = np.asarray(line.a, dtype=np.float64), np.asarray(line.b, dtype=np.float64)
    on = ((dist_to_segment(a, la, lb) <= tol) & (dist_to_segment(b, la, lb) <= tol)
          & (np.linalg.norm(b - a, axis=1) > tol))
    return np.stack([a[on], b[on]], axis=1)
