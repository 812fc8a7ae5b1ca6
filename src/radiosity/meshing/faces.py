"""The polygons of a scene as planar faces with a 2-D frame, and lines drawn on them.

Discontinuity meshing works face by face: a line is found on one face of one
surface (:class:`DiscontinuityLine`), clipped to it and cut into its cells in
the face's own 2-D coordinates (:class:`Face`). The helpers here are the plane
geometry those stages share: inside tests, segment clipping, distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import newell_area_vector, newell_normal, plane_frame
from ..scene import Scene

__all__ = ["DiscontinuityLine", "Face", "scene_faces", "scene_extent", "point_in_polygon",
           "clip_segment", "on_boundary", "dist_to_segment", "corner_turns", "clip_interval"]


@dataclass(frozen=True)
class DiscontinuityLine:
    """A mesh line on one face of a surface.

    ``surface`` indexes ``scene.surfaces``, ``face`` that surface's polygons;
    ``a`` and ``b`` are the end points (scene units, in the face's plane);
    ``kind`` is ``"contact"`` (D0: the two sides are not interpolated across) or
    ``"shadow"`` (an umbra or penumbra boundary).
    """

    surface: int
    face: int
    a: tuple
    b: tuple
    kind: str

    @property
    def length(self) -> float:
        """Distance from ``a`` to ``b``, scene units."""
        return float(np.linalg.norm(np.subtract(self.b, self.a)))


class Face:
    """One polygon of a surface, its plane and a 2-D frame in that plane.

    The frame's first axis follows the polygon's first edge, so the 2-D
    coordinates of a rectangle run along its sides.

    Parameters
    ----------
    surface, face : int
        Index of the surface in ``scene.surfaces`` and of the polygon in it.
    pts : (n, 3) float64
        Corners, counter-clockwise from the front, scene units.
    emitter : bool
        Whether the surface's material emits.

    Attributes
    ----------
    area : float
        Scene units squared.
    normal : (3,) float64
        Unit normal (Newell).
    centre : (3,) float64
        Mean of the corners: the origin of the 2-D frame.
    offset : float
        ``normal @ centre``: the plane is ``normal @ x = offset``.
    e1, e2 : (3,) float64
        The frame's in-plane unit axes.
    uv : (n, 2) float64
        The corners in the frame.
    convex : bool
        Whether no corner turns right (to rounding).
    """

    def __init__(self, surface: int, face: int, pts: np.ndarray, emitter: bool):
        self.surface, self.face, self.pts, self.emitter = surface, face, pts, emitter
        self.area = float(np.linalg.norm(newell_area_vector(pts)))
        self.normal = newell_normal(pts)
        self.centre = pts.mean(axis=0)
        self.offset = float(self.normal @ self.centre)
        self.e1, self.e2 = plane_frame(self.normal, pts[1] - pts[0])
        self.uv = self.to2d(pts)
        turn = corner_turns(self.uv)
        self.convex = bool(np.all(turn >= -1e-12 * max(np.abs(self.uv).max(), 1e-300) ** 2))

    def to2d(self, p) -> np.ndarray:
        """Frame coordinates (..., 2) of points (..., 3) projected on the plane."""
        d = np.asarray(p, dtype=np.float64) - self.centre
        return np.stack([d @ self.e1, d @ self.e2], axis=-1)

    def to3d(self, uv, height=0.0) -> np.ndarray:
        """Points (..., 3) at frame coordinates ``uv`` (..., 2), ``height`` above the plane."""
        uv = np.asarray(uv, dtype=np.float64)
        return self.centre + uv[..., :1] * self.e1 + uv[..., 1:] * self.e2 \
            + np.asarray(height)[..., None] * self.normal

    def height(self, p):
        """Signed distance of points (..., 3) above the plane, scene units."""
        return np.asarray(p, dtype=np.float64) @ self.normal - self.offset

    def margin(self, uv) -> np.ndarray:
        """Signed distance (k,) of frame points (k, 2) inside the nearest edge line.

        Positive inside a convex face; the smallest distance over the edges,
        so ``margin >= -eps`` accepts points up to ``eps`` outside.
        """
        e = np.roll(self.uv, -1, axis=0) - self.uv
        rel = uv[:, None, :] - self.uv[None, :, :]
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        lens = np.linalg.norm(e, axis=1)
        return (cross / np.maximum(lens, 1e-300)).min(axis=1)

    def inside(self, p, margin=0.0) -> np.ndarray:
        """Whether points (k, 3), projected on the plane, lie inside the face (k,)."""
        uv = self.to2d(p).reshape(-1, 2)
        if not self.convex:
            return point_in_polygon(uv, self.uv)
        return self.margin(uv) >= -margin


def corner_turns(uv: np.ndarray) -> np.ndarray:
    """Cross product (n,) of the edges into and out of each corner of a 2-D polygon.

    Entry k belongs to corner k + 1 (edge k to k + 1, then k + 1 to k + 2):
    all positive for a strictly convex, counter-clockwise polygon.
    """
    e = np.roll(uv, -1, axis=0) - uv
    nxt = np.roll(e, -1, axis=0)
    return e[:, 0] * nxt[:, 1] - e[:, 1] * nxt[:, 0]


def point_in_polygon(uv: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points (k, 2) against a polygon (n, 2), convex or not; (k,) bool."""
    x, y = uv[:, 0], uv[:, 1]
    inside = np.zeros(len(uv), dtype=bool)
    n = len(poly)
    for i in range(n):
        x0, y0 = poly[i]
        x1, y1 = poly[(i + 1) % n]
        cond = (y0 > y) != (y1 > y)
        xi = x0 + (y - y0) * (x1 - x0) / np.where(y1 != y0, y1 - y0, 1e-300)
        inside ^= cond & (x < xi)
    return inside


def scene_faces(scene: Scene) -> list[Face]:
    """Every polygon of every surface, in order of surface then polygon."""
    out = []
    for si, s in enumerate(scene.surfaces):
        em = scene.materials[s.material].is_emitter
        for k in range(s.n_faces):
            out.append(Face(si, k, s.face(k), em))
    return out


def scene_extent(scene: Scene) -> float:
    """Length scale of a scene, scene units: tolerances are fractions of it.

    The larger of the bounding box's diagonal and its farthest coordinate, so
    that a small scene far from the origin still gets tolerances above rounding.
    """
    lo, hi = scene.bounds
    return float(max(np.linalg.norm(hi - lo), np.abs(np.concatenate([lo, hi])).max(), 1e-300))


def clip_interval(t0: float, t1: float, f0: float, fd: float):
    """Narrow [t0, t1] to where ``f0 + fd t >= 0`` (one Liang-Barsky half-plane).

    Returns
    -------
    (t0, t1) or None
        None when the constraint holds nowhere (``fd`` is 0 and ``f0 < 0``);
        the interval may come back empty (t0 > t1): the caller decides.
    """
    if abs(fd) < 1e-300:
        return None if f0 < 0 else (t0, t1)
    t = -f0 / fd
    return (max(t0, t), t1) if fd > 0 else (t0, min(t1, t))


def clip_segment(face: Face, a, b):
    """Clip segment a-b (3-D, on the face's plane) to a convex face.

    Returns
    -------
    (a', b') or None
        The clipped end points, (3,) each, or None when the segment misses the
        face. A non-convex face returns the segment unclipped.
    """
    if not face.convex:
        return a, b
    pa, pb = face.to2d(a), face.to2d(b)
    d = pb - pa
    t = (0.0, 1.0)
    poly = face.uv
    n = len(poly)
    for i in range(n):
        e = poly[(i + 1) % n] - poly[i]
        # inside: cross(e, p - poly[i]) >= 0
        f0 = e[0] * (pa[1] - poly[i][1]) - e[1] * (pa[0] - poly[i][0])
        fd = e[0] * d[1] - e[1] * d[0]
        t = clip_interval(*t, f0, fd)
        if t is None or t[0] > t[1]:
            return None
    a3, b3 = np.asarray(a, float), np.asarray(b, float)
    return a3 + t[0] * (b3 - a3), a3 + t[1] * (b3 - a3)


def on_boundary(face: Face, a, b, tol: float) -> bool:
    """Whether segment a-b (3-D) lies along one edge of the face, within ``tol``."""
    uv = face.to2d(np.array([a, b]))
    poly = face.uv
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        e = q - p
        L = np.linalg.norm(e)
        if L == 0:
            continue
        d = np.abs(e[0] * (uv[:, 1] - p[1]) - e[1] * (uv[:, 0] - p[0])) / L
        if np.all(d <= tol):
            return True
    return False


def dist_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (k,) of points p (k, d) to the segment a-b (d,), same units."""
    d = b - a
    L2 = max(float(d @ d), 1e-300)
    t = np.clip((p - a) @ d / L2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)
