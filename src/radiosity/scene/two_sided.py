"""Two-sided surfaces as two one-sided ones back to back: each side its own radiosity.

A two-sided surface (``Surface.two_sided``, glTF ``doubleSided``) is given a back copy
before meshing, named ``"<name> (back)"``, with the winding reversed and moved
:func:`two_sided_offset` behind the front, so that every later stage sees two ordinary
one-sided surfaces."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import SceneError
from .surface import Surface

if TYPE_CHECKING:
    from .model import Scene

__all__ = ["BACK_SUFFIX", "two_sided_offset", "expand_two_sided", "back_to_back"]


#: Appended to a two-sided surface's name to name its back copy.
BACK_SUFFIX = " (back)"

#: The back copy's distance behind the front, as a fraction of the scene's extent.
_BACK_OFFSET_REL = 1e-6


def two_sided_offset(scene: "Scene") -> float:
    """How far behind its front a two-sided surface's back copy lies, scene units.

    ``1e-6`` of the scene's extent as the ray tracer measures it
    (:class:`radiosity.rays.RayScene`: the larger of the bounding-box diagonal
    and the largest absolute coordinate). That is about 8 float32 ulps of the
    farthest coordinate (an ulp is 2^-23 of it), so Embree, which holds
    positions in float32, meets the two sides at definitely different
    distances; the hemicube's and the rasterizer's depth buffers are float64.
    It is a tenth of the offset by which rays leave surfaces
    (``RayScene.eps``, ``1e-5`` of the same extent), so the slit between the
    two sides at the rim of an open surface is narrower than the gaps that
    offset already opens at every corner, and a ray lifted off one side
    starts clear of the other. Far below any patch size, it changes no form
    factor measurably.
    """
    lo, hi = scene.bounds
    extent = max(float(np.linalg.norm(hi - lo)), float(np.abs(np.concatenate([lo, hi])).max()))
    return _BACK_OFFSET_REL * extent


def back_to_back(surface_names, scene: "Scene | None" = None) -> np.ndarray:
    """Which of ``surface_names`` are one of two sides back to back, (S,) bool.

    With ``scene`` (expanded by :func:`expand_two_sided`): the back copies it
    holds and their fronts. Without (a mesh read back from a file): the names
    ``"<name> (back)"`` or ``"<name> (back K)"`` whose ``<name>`` is there too,
    and those fronts. The renderer draws such a surface from its front only
    (:func:`radiosity.raster.render_image`, ``front_only``).
    """
    names = list(surface_names)
    if scene is not None:
        pair = {s.back_of for s in scene.surfaces if s.back_of is not None}
        pair |= {s.name for s in scene.surfaces if s.back_of is not None}
    else:
        import re

        present, pair = set(names), set()
        for n in names:
            m = re.fullmatch(r"(.*) \(back(?: \d+)?\)", n, flags=re.S)
            if m and m.group(1) in present:
                pair |= {n, m.group(1)}
    return np.array([n in pair for n in names], dtype=bool)


def _back_copy(surface: Surface, offset: float, name: str) -> Surface:
    """The back of ``surface``: winding reversed, moved ``offset`` behind it.

    A vertex is moved along the area-weighted mean normal of the faces that
    use it, so the copy stays connected (smooth shading stays smooth on the
    back); each face then lies between half the offset and all of it behind
    its front. Where a face's normal is more than 60 degrees from that mean
    (a sharp crease or fold, where the mean would move it too little or to
    the wrong side), that face's corner gets a vertex of its own, moved along
    the face's normal.
    """
    fv, fo = surface.face_vertices, surface.face_offsets
    nv, k = len(surface.vertices), len(fv)
    face_of = np.repeat(np.arange(surface.n_faces), np.diff(fo))
    av = surface.area_vectors
    n_face = av / np.linalg.norm(av, axis=1, keepdims=True)   # zero-area faces were dropped
    mean = np.zeros((nv, 3))
    np.add.at(mean, fv, av[face_of])
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    agree = np.einsum("ij,ij->i", mean[fv], n_face[face_of])
    worst = np.full(nv, np.inf)
    np.minimum.at(worst, fv, agree)
    own = worst[fv] < 0.5                        # corners that get a vertex of their own
    verts = np.concatenate([surface.vertices - offset * mean,
                            surface.vertices[fv[own]] - offset * n_face[face_of[own]]])
    corner = fv.copy()
    corner[own] = nv + np.arange(int(own.sum()))
    # reverse each polygon's corners: the back's counter-clockwise side faces the other way
    reverse = fo[face_of] + fo[face_of + 1] - 1 - np.arange(k)
    return Surface(name, surface.material, verts, corner[reverse], fo.copy(),
                   two_sided=True, back_of=surface.name,
                   uv=None if surface.uv is None else surface.uv[reverse],
                   normals=None if surface.normals is None else -surface.normals[reverse])


def expand_two_sided(scene: "Scene", two_sided=None, error=SceneError) -> "Scene":
    """The scene with a back copy after each two-sided surface.

    Parameters
    ----------
    scene : Scene
    two_sided : None, bool or collection of str
        Which surfaces are two-sided. None: those marked
        ``Surface.two_sided`` (glTF ``doubleSided``); True: every surface;
        False: none, whatever the file says; material names: those marked
        and those of the named materials.
    error : type
        The exception raised for a material name the scene does not have
        (the pipeline passes :class:`~radiosity.pipeline.options.OptionsError`).

    Returns
    -------
    Scene
        ``scene`` itself when no surface is two-sided (so a one-sided scene
        runs exactly as before). Otherwise a new Scene (same materials,
        camera, name and source files) where each two-sided surface is
        followed by its back copy (:func:`_back_copy`), named
        ``"<name> (back)"``, of the same material, lying
        :func:`two_sided_offset` behind it; both are marked ``two_sided``,
        the copy with ``back_of`` its front's name. A two-sided emitter emits
        from both sides. Surfaces that already have a back copy (a scene
        expanded before) are left as they are.
    """
    if two_sided is False:
        return scene
    names = set()
    if two_sided is not None and two_sided is not True:
        names = set(two_sided)
        missing = sorted(names - set(scene.materials))
        if missing:
            raise error(f"two_sided names material{'s' if len(missing) > 1 else ''} "
                        f"{', '.join(map(repr, missing))}, which the scene does not have "
                        f"(its materials: {', '.join(scene.materials)})")
    backed = {s.back_of for s in scene.surfaces if s.back_of is not None}
    chosen = [s.back_of is None and s.name not in backed
              and (two_sided is True or s.two_sided or s.material in names)
              for s in scene.surfaces]
    if not any(chosen):
        return scene
    offset = two_sided_offset(scene)
    taken = {s.name for s in scene.surfaces}
    surfaces = []
    for s, two in zip(scene.surfaces, chosen):
        if not two:
            surfaces.append(s)
            continue
        name, k = s.name + BACK_SUFFIX, 2
        while name in taken:
            name, k = f"{s.name} (back {k})", k + 1
        taken.add(name)
        surfaces.append(Surface(s.name, s.material, s.vertices, s.face_vertices, s.face_offsets,
                                two_sided=True, uv=s.uv, normals=s.normals))
        surfaces.append(_back_copy(s, offset, name))
    # every other field (camera, lights, exposure, ...) goes on as it is
    return dataclasses.replace(scene, surfaces=surfaces)
