"""Contact lines (D0): where another surface touches or lies flat against a face.

A block standing on the floor and the light 0.5 mm under the ceiling leave
their outlines on the surface they touch. Radiosity jumps across such an
outline (dark and hidden under the block, lit around it), so it becomes a mesh
line whose two sides share no vertices (:func:`radiosity.meshing.discontinuity.discontinuity_mesh`).
"""

from __future__ import annotations

import numpy as np

from ..scene import Scene
from .faces import DiscontinuityLine, clip_segment, on_boundary, scene_extent, scene_faces

__all__ = ["contact_lines"]


def contact_lines(scene: Scene, tol: float | None = None) -> list[DiscontinuityLine]:
    """Object boundaries and contacts: outlines of other surfaces touching each face.

    An edge of another surface's polygon with both ends within ``tol`` of a
    face's plane (a block's bottom edge on the floor), or every edge of a
    polygon lying flat against the face within ``tol`` (the light under the
    ceiling), projected onto the face and clipped to it. ``tol`` defaults to
    1e-3 of the scene's extent. Lines along the face's own boundary are dropped.

    Parameters
    ----------
    scene : Scene
    tol : float, optional
        Distance from a face's plane that counts as touching, scene units.

    Returns
    -------
    list of DiscontinuityLine
        ``kind == "contact"``, on non-emitting faces only.
    """
    faces = scene_faces(scene)
    ext = scene_extent(scene)
    tol = 1e-3 * ext if tol is None else float(tol)
    out = []
    for R in faces:
        if R.emitter:
            continue
        for O in faces:
            if O.surface == R.surface:
                continue
            h = R.height(O.pts)
            near = np.abs(h) <= tol
            if not near.any():
                continue
            n = len(O.pts)
            for i in range(n):
                j = (i + 1) % n
                if not (near[i] and near[j]):
                    continue
                a = O.pts[i] - R.height(O.pts[i]) * R.normal
                b = O.pts[j] - R.height(O.pts[j]) * R.normal
                seg = clip_segment(R, a, b)
                if seg is None or np.linalg.norm(seg[1] - seg[0]) <= 1e-6 * ext:
                    continue
                if on_boundary(R, seg[0], seg[1], 1e-6 * ext):
                    continue
                out.append(DiscontinuityLine(R.surface, R.face, tuple(seg[0]), tuple(seg[1]),
                                             "contact"))
    return out
