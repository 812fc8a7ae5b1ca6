"""Pinhole projection of world points to pixel coordinates.

Conventions (shared with :class:`radiosity.scene.Camera`):

- camera space: x right, y up, z forward (the view direction), in scene units;
- pixel space: x to the right, y *down*, origin at the top-left corner of the
  image; pixel (i, j) is the unit square [i, i+1) x [j, j+1) and its centre is
  (i + 0.5, j + 0.5);
- ``fov`` is the vertical field of view; pixels are square.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scene import Camera, Scene

__all__ = ["Projection", "project", "frame_scene", "OUTSIDE_FOV", "INSIDE_FOV"]


@dataclass(frozen=True)
class Projection:
    """A camera as numbers: ``pixel = (cx + f x / z, cy - f y / z)``.

    Attributes
    ----------
    origin : (3,) float64
        Eye position, scene units.
    rotation : (3, 3) float64
        Rows are the right, up and forward unit vectors: ``p_cam = R (p - origin)``.
    focal : float
        Focal length in pixels, ``(height / 2) / tan(fov / 2)``.
    cx, cy : float
        Principal point in pixels (the image centre).
    width, height : int
    """

    origin: np.ndarray
    rotation: np.ndarray
    focal: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_camera(cls, camera: Camera) -> "Projection":
        r, u, f = camera.basis()
        focal = 0.5 * camera.height / np.tan(np.radians(camera.fov) / 2.0)
        return cls(np.asarray(camera.position, dtype=np.float64), np.stack([r, u, f]),
                   float(focal), 0.5 * camera.width, 0.5 * camera.height,
                   int(camera.width), int(camera.height))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to camera space (N, 3): x right, y up, z forward."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return (p - self.origin) @ self.rotation.T

    def camera_to_pixels(self, cam: np.ndarray) -> np.ndarray:
        """Camera-space points (N, 3), z > 0, to pixel coordinates (N, 2)."""
        z = cam[:, 2]
        return np.stack([self.cx + self.focal * cam[:, 0] / z,
                         self.cy - self.focal * cam[:, 1] / z], axis=1)

    def pixel_rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit world-space directions (N, 3) through pixel coordinates (N, 2)."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        d = np.stack([(px[:, 0] - self.cx) / self.focal, (self.cy - px[:, 1]) / self.focal,
                      np.ones(len(px))], axis=1) @ self.rotation
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def project(camera: Camera, points) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels.

    Parameters
    ----------
    camera : Camera
    points : (N, 3) array_like
        World positions, scene units.

    Returns
    -------
    pixels : (N, 2) float64
        (x, y) pixel coordinates, y down, (0, 0) the top-left image corner.
        Meaningless where ``depth <= 0`` (behind the eye).
    depth : (N,) float64
        Distance along the view direction, scene units.
    """
    proj = Projection.from_camera(camera)
    cam = proj.to_camera(points)
    with np.errstate(divide="ignore", invalid="ignore"):
        return proj.camera_to_pixels(cam), cam[:, 2]


# --------------------------------------------------------------------------- framing
# A scene without a camera is framed from its geometry: inside if it encloses
# its centre (a room), else from the outside side that shows the most fronts.

#: Vertical field of view, degrees: from outside (the bounding sphere fits with
#: 10% to spare) and from inside a room (wide, as an interior photograph).
OUTSIDE_FOV, INSIDE_FOV = 40.0, 60.0
#: A probe point is inside when more than this fraction of the rays from it
#: (uniform over the sphere) meets surfaces from the front.
_INSIDE_FRONT = 0.5
#: ... and at most this fraction escapes: a room with a window is closed; a box
#: open on one side (the Cornell box) is seen from outside, through the opening.
_INSIDE_ESCAPE = 0.02
_PROBE_RAYS = 256
_VIEW_RAYS = 24          # per image side, for scoring a view
#: The eye stands this fraction of the room's width in from a corner, at this
#: fraction of the floor-to-ceiling height (1.5 m in a 2.5 m room).
_CORNER_INSET, _EYE_HEIGHT = 0.12, 0.6
#: Views inside meeting fronts this much less often than the best still compete on depth.
_FRONT_SLACK = 0.05
#: A probe point's enclosure is a room when its walls lie (median) this fraction of the
#: bounding box's smallest side away (a floor of rooms: about half its height).
_ROOM_REACH = 0.2


def _sphere_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (3 - np.sqrt(5)) * k
    s = np.sqrt(1 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


def _scene_triangles(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Every polygon of the scene fanned into triangles: vertices (V, 3), cells (T, 4)."""
    verts, cells, base = [], [], 0
    for s in scene.surfaces:
        off = s.face_offsets
        n = np.diff(off)
        face = np.repeat(np.arange(len(n)), n - 2)
        # the k-th fan triangle of a face: corners 0, k+1, k+2
        k = np.arange(len(face)) - np.repeat(np.cumsum(n - 2) - (n - 2), n - 2)
        first = off[face]
        fv = s.face_vertices
        tri = np.stack([fv[first], fv[first + k + 1], fv[first + k + 2]], axis=1) + base
        cells.append(np.concatenate([tri, np.full((len(tri), 1), -1)], axis=1))
        verts.append(s.vertices)
        base += len(s.vertices)
    return np.concatenate(verts), np.concatenate(cells)


def _sphere_hits(rays, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P,) fractions of a sphere of rays from each point: meeting a front face, escaping;
    and the median distance to what they meet."""
    d = _sphere_directions(_PROBE_RAYS)
    o = np.repeat(points, len(d), axis=0)
    cell, t, front = rays.intersect(o, np.tile(d, (len(points), 1)))
    t = np.where(cell >= 0, t * np.linalg.norm(np.tile(d, (len(points), 1)), axis=1), np.inf)
    return (front.reshape(len(points), -1).mean(axis=1),
            (cell < 0).reshape(len(points), -1).mean(axis=1),
            np.median(t.reshape(len(points), -1), axis=1))


def _view_directions(camera: Camera) -> np.ndarray:
    """(_VIEW_RAYS^2, 3) directions of a grid of the camera's rays, over its image."""
    r, u, f = camera.basis()
    half = np.tan(np.radians(camera.fov) / 2)
    s = (np.arange(_VIEW_RAYS) + 0.5) / _VIEW_RAYS * 2 - 1
    sx, sy = np.meshgrid(s * half * camera.width / camera.height, s * half)
    return f + sx.reshape(-1, 1) * r + sy.reshape(-1, 1) * u


def _view_score(rays, camera: Camera) -> float:
    """Of the surfaces a grid of the camera's rays meets, the fraction met from the front.

    -1 when the rays meet almost nothing (under 5% of them: an edge-on view).
    """
    d = _view_directions(camera)
    cell, _, front = rays.intersect(np.broadcast_to(camera.position, d.shape), d)
    hit = cell >= 0
    if hit.sum() < 0.05 * len(d):
        return -1.0
    return float(front[hit].mean())


def _view_depth(rays, camera: Camera) -> float:
    """Median distance to what a grid of the camera's rays meets (0 when nothing)."""
    d = _view_directions(camera)
    cell, t, _ = rays.intersect(np.broadcast_to(camera.position, d.shape), d)
    hit = cell >= 0
    return float(np.median(t[hit] * np.linalg.norm(d[hit], axis=1))) if hit.any() else 0.0


def _most_open(rays, views) -> int:
    """Of the views that meet fronts within :data:`_FRONT_SLACK` as often as the best,
    the one that sees farthest (the median hit distance; first on ties): a view
    across a room, not into the partition beside the camera."""
    fronts = np.array([_view_score(rays, c) for c in views])
    ok = fronts >= fronts.max() - _FRONT_SLACK
    depth = np.array([_view_depth(rays, c) if good else -1.0 for c, good in zip(views, ok)])
    return _first_best(depth)


def _first_best(scores) -> int:
    """The first of the highest scores (the order of the candidates breaks ties)."""
    scores = np.asarray(scores, dtype=np.float64)
    return int(np.flatnonzero(scores >= scores.max() - 1e-9)[0])


def _has_floor(scene: Scene, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether upward-facing polygons near the bottom cover a quarter of the footprint."""
    size = hi - lo
    covered = 0.0
    for s in scene.surfaces:
        if s.n_faces == 0:
            continue
        a = s.area_vectors
        top = np.maximum.reduceat(s.vertices[s.face_vertices, 1], s.face_offsets[:-1])
        up = (a[:, 1] > 0.9 * np.linalg.norm(a, axis=1)) & (top <= lo[1] + 0.05 * size[1])
        covered += float(a[up, 1].sum())
    return size[1] > 0 and covered >= 0.25 * size[0] * size[2]


def scene_rays(scene: Scene):
    """A :class:`radiosity.rays.RayScene` of the scene's polygons (fanned into triangles).

    What the framing traces; a caller that also traces the scene otherwise (the
    back-face check) builds it once and hands it to both. Raises ImportError
    without a ray tracer and ValueError for a scene without polygons.
    """
    from ..rays import RayScene
    return RayScene(*_scene_triangles(scene))


def frame_scene(scene: Scene, width: int = 256, height: int = 256, *, rays=None
                ) -> tuple[Camera, str]:
    """A camera for a scene that has none, and how it was placed.

    A scene that encloses points near its centre (from one of nine probe
    points, the bounding-box centre and the points half way to its corners,
    more than half of the rays meet front faces and at most 2% escape: a
    closed room, whose walls face inward) is seen from inside: from a corner of the box, :data:`_CORNER_INSET` of its
    width in, towards the centre, with a :data:`INSIDE_FOV` field of view; at
    :data:`_EYE_HEIGHT` of the height above the floor when upward-facing
    polygons cover the bottom (scene up is +y), else at the centre's height.
    Of the four corners the first whose view meets surfaces from the front
    most often is taken. Any other scene (an object, or a box open on one
    side, seen through the opening) is seen from outside, from the -z, +z,
    -x, +x, +y or -y side: the first whose view (meeting at least 5% of its
    rays) meets surfaces from the front most often; far enough back that the
    bounding sphere fits a :data:`OUTSIDE_FOV` field of view with 10% to spare.

    Parameters
    ----------
    scene : Scene
    width, height : int
        Pixels of the camera made.
    rays : RayScene, optional
        :func:`scene_rays` of the scene, if the caller has it already.

    Returns
    -------
    camera : Camera
    how : {"inside", "outside"}
        Where it was placed; without a ray tracer (no embreex), "outside"
        from -z, as before framing.
    """
    lo, hi = (np.asarray(b, dtype=np.float64) for b in scene.bounds)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    dist = radius / np.tan(np.radians(OUTSIDE_FOV / 2)) * 1.1
    y = np.array([0.0, 1.0, 0.0])
    sides = [(np.array([0, 0, -1.0]), y), (np.array([0, 0, 1.0]), y),
             (np.array([-1.0, 0, 0]), y), (np.array([1.0, 0, 0]), y),
             (np.array([0, 1.0, 0]), np.array([0, 0, -1.0])),
             (np.array([0, -1.0, 0]), np.array([0, 0, 1.0]))]
    outside = [Camera(tuple(centre + dist * side), tuple(centre), tuple(up), OUTSIDE_FOV,
                      width, height) for side, up in sides]
    if rays is None:
        try:
            rays = scene_rays(scene)
        except (ImportError, ValueError):
            return outside[0], "outside"
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    probes = np.concatenate([centre[None], centre + 0.5 * (lo + corners * (hi - lo) - centre)])
    front, escape, reach = _sphere_hits(rays, probes)
    if np.any((front > _INSIDE_FRONT) & (escape <= _INSIDE_ESCAPE)):
        size = hi - lo
        floor = _has_floor(scene, lo, hi)
        eye_y = lo[1] + _EYE_HEIGHT * size[1] if floor else centre[1]
        target = centre.copy()
        if floor:
            target[1] = lo[1] + 0.5 * size[1]
        views = []
        for cx in (0, 1):
            for cz in (0, 1):
                eye = np.array([lo[0] + (_CORNER_INSET if cx == 0 else 1 - _CORNER_INSET) * size[0],
                                eye_y,
                                lo[2] + (_CORNER_INSET if cz == 0 else 1 - _CORNER_INSET) * size[2]])
                if np.allclose(eye, target):
                    continue
                views.append(Camera(tuple(eye), tuple(target), (0.0, 1.0, 0.0), INSIDE_FOV,
                                    width, height))
        # and from each enclosed probe point, level, along the four axes: in a floor
        # of rooms the box's corners may look into a partition. Only where the
        # enclosure is room-sized (its walls at least _ROOM_REACH of the box's
        # smallest side away): inside a solid whose faces were turned in, a view
        # would meet only fronts and hide the reversed faces
        enclosed = probes[(front > _INSIDE_FRONT) & (escape <= _INSIDE_ESCAPE)
                          & (reach >= _ROOM_REACH * size.min())]
        for p in enclosed:
            eye = np.array([p[0], eye_y, p[2]])
            for d in ((1.0, 0, 0), (-1.0, 0, 0), (0, 0, 1.0), (0, 0, -1.0)):
                views.append(Camera(tuple(eye), tuple(eye + np.multiply(d, size)),
                                    (0.0, 1.0, 0.0), INSIDE_FOV, width, height))
        if views:
            return views[_most_open(rays, views)], "inside"
    scores = [_view_score(rays, c) for c in outside]
    return outside[_first_best(scores)], "outside"
