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
OUTSIDE_FOV, INSIDE_FOV = 40.0, 75.0
#: A probe point is inside when more than this fraction of the rays from it
#: (uniform over the sphere) meets surfaces from the front.
_INSIDE_FRONT = 0.5
#: ... and at most this fraction escapes: a room with a window is closed; a box
#: open on one side (the Cornell box) is seen from outside, through the opening.
_INSIDE_ESCAPE = 0.02
_PROBE_RAYS = 256
_VIEW_RAYS = 24          # per image side, for scoring a view
#: Points spread over the surfaces to find what a picture shows, and the samples
#: of the emitters that light them (:func:`_content`).
_CONTENT_POINTS, _LIGHT_SAMPLES = 1024, 16
#: From outside, the sphere framed holds every point weighing this much (5% of
#: the median light's: a far, nearly unlit wall does not count).
_SHOWN = 0.05
#: ... when that sphere's radius is under this fraction of the bounding sphere's; else the
#: box is framed.
_SMALLER = 0.8
#: The eye stands this fraction of the room's width in from a corner, at this
#: fraction of the floor-to-ceiling height (1.5 m in a 2.5 m room).
_CORNER_INSET, _EYE_HEIGHT = 0.12, 0.6
#: ... or this fraction of the room's size in from a corner or the middle of a wall.
_WALL_INSET = 0.05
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


def _surface_of_triangles(scene: Scene) -> np.ndarray:
    """(T,) index into ``scene.surfaces`` of each triangle of :func:`_scene_triangles`."""
    return np.concatenate([np.full(int((np.diff(s.face_offsets) - 2).sum()), k)
                           for k, s in enumerate(scene.surfaces)]).astype(np.int64)


def _area_samples(verts, cells, n, rng):
    """n points on the triangles, uniform by area: points, unit normals, triangle index."""
    a, b, c = (verts[cells[:, j]] for j in range(3))
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    cdf = np.cumsum(area)
    tri = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), len(area) - 1)
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    p = a[tri] + u[:, None] * (b[tri] - a[tri]) + v[:, None] * (c[tri] - a[tri])
    nrm = cross[tri] / np.maximum(2 * area[tri], 1e-300)[:, None]
    return p, nrm, tri, float(cdf[-1])


def _content(scene: Scene, rays, n: int = _CONTENT_POINTS, seed: int = 0):
    """Points that show in a picture of the scene, and how much each shows.

    ``n`` points spread over the surfaces by area (seeded: the same each time),
    each weighted by a guess of the radiance its front shows: its emission, or
    its reflectance times the direct light it gets from the emitters (sampled,
    with shadow rays) and the scene's point, spot and directional lights.
    Weights are compressed as a tone curve would, ``L / (L + median L)``, so a
    bright lamp counts no more than the wall it lights, and what is unlit
    counts nothing. A scene without any light weighs every point alike.

    Returns
    -------
    points, normals : (n, 3) float64
    weight : (n,) float64, in [0, 1)
    """
    verts, cells = _scene_triangles(scene)
    surf = _surface_of_triangles(scene)
    rng = np.random.default_rng(seed)
    p, nrm, tri, _ = _area_samples(verts, cells, n, rng)
    mats = [scene.materials[s.material] for s in scene.surfaces]
    le = np.array([float(np.mean(m.emission)) for m in mats])
    rho = np.array([float(np.mean(m.diffuse)) for m in mats])
    E = np.zeros(len(p))
    ps = surf[tri]
    glow = le[ps] > 0
    if np.any(le > 0):
        sel = np.flatnonzero(le[surf] > 0)
        q, qn, qt, area = _area_samples(verts, cells[sel], _LIGHT_SAMPLES, rng)
        lq = le[surf[sel[qt]]]
        d = q[None, :, :] - p[:, None, :]
        r2 = np.maximum(np.einsum("ijk,ijk->ij", d, d), 1e-300)
        cos_p = np.einsum("ijk,ik->ij", d, nrm) / np.sqrt(r2)
        cos_q = -np.einsum("ijk,jk->ij", d, qn) / np.sqrt(r2)
        g = np.where((cos_p > 0) & (cos_q > 0), cos_p * cos_q / r2, 0.0) * lq[None, :]
        i, j = np.nonzero(g)
        if len(i):
            vis = rays.visible(p[i], q[j], nrm[i], qn[j])
            np.add.at(E, i[vis], g[i[vis], j[vis]])
        E *= area / _LIGHT_SAMPLES
    for light in scene.lights:
        power = float(np.mean(getattr(light, "intensity", getattr(light, "irradiance", 0.0))))
        if hasattr(light, "position"):
            d = np.asarray(light.position, dtype=np.float64) - p
            r2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
            cos_p = np.einsum("ij,ij->i", d, nrm) / np.sqrt(r2)
            if hasattr(light, "outer_deg"):
                axis = np.asarray(light.direction, dtype=np.float64)
                axis = axis / np.linalg.norm(axis)
                inside = -(d @ axis) / np.sqrt(r2) >= np.cos(np.radians(light.outer_deg))
                cos_p = np.where(inside, cos_p, 0.0)
            lit = cos_p > 0
            if lit.any():
                ok = rays.visible(p[lit], p[lit] + d[lit], nrm[lit], None)
                E[np.flatnonzero(lit)[ok]] += power * cos_p[lit][ok] / r2[lit][ok]
        else:
            w = -np.asarray(light.direction, dtype=np.float64)
            w = w / np.linalg.norm(w)
            cos_p = nrm @ w
            lit = np.flatnonzero(cos_p > 0)
            if len(lit):
                ok = ~rays.occluded(p[lit] + rays.eps * nrm[lit], np.broadcast_to(w, (len(lit), 3)))
                E[lit[ok]] += power * cos_p[lit[ok]]
    L = np.where(glow, le[ps], rho[ps] * E / np.pi)
    if not np.any(L > 0):
        return p, nrm, np.full(len(p), 0.5)
    med = float(np.median(L[L > 0]))
    return p, nrm, L / (L + med)


def _seen(rays, camera: Camera, points, normals) -> np.ndarray:
    """(N,) bool: each surface point in the camera's frame, its front towards the eye, unhidden."""
    pix, depth = project(camera, points)
    eye = np.asarray(camera.position, dtype=np.float64)
    to_eye = eye - points
    inframe = ((depth > 0) & (pix[:, 0] >= 0) & (pix[:, 0] <= camera.width)
               & (pix[:, 1] >= 0) & (pix[:, 1] <= camera.height)
               & (np.einsum("ij,ij->i", to_eye, normals) > 0))
    seen = np.zeros(len(points), dtype=bool)
    k = np.flatnonzero(inframe)
    if len(k):
        seen[k] = rays.visible(points[k], np.broadcast_to(eye, (len(k), 3)), normals[k], None)
    return seen


def _aimed(camera: Camera, target) -> Camera:
    """``camera`` turned to look at ``target`` (same eye, up, field of view and size)."""
    target = np.asarray(target, dtype=np.float64)
    eye = np.asarray(camera.position, dtype=np.float64)
    f = target - eye
    up = np.asarray(camera.up, dtype=np.float64)
    if np.linalg.norm(f) < 1e-12 * max(1.0, np.linalg.norm(eye)) or \
            np.linalg.norm(np.cross(f, up)) < 1e-6 * np.linalg.norm(f) * np.linalg.norm(up):
        return camera
    return Camera(tuple(eye), tuple(target), camera.up, camera.fov, camera.width, camera.height)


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
    closed room, whose walls face inward) is seen from inside, with a
    :data:`INSIDE_FOV` field of view, at :data:`_EYE_HEIGHT` of the height
    above the floor when upward-facing polygons cover the bottom (scene up is
    +y), else at the centre's height: from a corner of the box
    (:data:`_CORNER_INSET` or :data:`_WALL_INSET` of its size in) towards the
    centre, from the middle of a wall (:data:`_WALL_INSET` in) across the
    room, or from an enclosed probe point along an axis; of these the view
    that meets fronts most often, and of those within :data:`_FRONT_SLACK` of
    it the one that sees farthest. Any other scene (an object, or a box open
    on one side, seen through the opening) is seen from outside, from the -z,
    +z, -x, +x, +y or -y side: the first whose view (meeting at least 5% of
    its rays) meets surfaces from the front most often; far enough back that
    the bounding sphere fits a :data:`OUTSIDE_FOV` field of view with 10% to
    spare; but where what is lit (:func:`_content`: every point showing at
    least :data:`_SHOWN` of the median light) lies in a sphere whose radius
    is under :data:`_SMALLER` of the bounding sphere's, that sphere is framed instead,
    and the view turned to the middle of the lit content it shows: one small
    lit object in a large, mostly empty box is not left in a corner of the
    picture. From inside, the view is turned (only about the vertical) to the
    middle of the lit content it shows.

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
    y = np.array([0.0, 1.0, 0.0])
    sides = [(np.array([0, 0, -1.0]), y), (np.array([0, 0, 1.0]), y),
             (np.array([-1.0, 0, 0]), y), (np.array([1.0, 0, 0]), y),
             (np.array([0, 1.0, 0]), np.array([0, 0, -1.0])),
             (np.array([0, -1.0, 0]), np.array([0, 0, 1.0]))]

    def around(middle, reach):
        dist = reach / np.tan(np.radians(OUTSIDE_FOV / 2)) * 1.1
        return [Camera(tuple(middle + dist * side), tuple(middle), tuple(up), OUTSIDE_FOV,
                       width, height) for side, up in sides]

    if rays is None:
        try:
            rays = scene_rays(scene)
        except (ImportError, ValueError):
            return around(centre, radius)[0], "outside"
    points, normals, weight = _content(scene, rays)

    def centred(camera, turn_only=False):
        # turned to the middle of what it shows (weighted): a lit object, not its box;
        # in a room only turned about the vertical, not tipped down to a lit floor
        seen = _seen(rays, camera, points, normals)
        w = weight * seen
        if w.sum() <= 0:
            return camera
        middle = (w[:, None] * points).sum(axis=0) / w.sum()
        if turn_only:
            eye = np.asarray(camera.position, dtype=np.float64)
            was = np.asarray(camera.look_at, dtype=np.float64) - eye
            to = middle - eye
            flat = np.hypot(to[0], to[2])
            if flat <= 1e-12 * max(1.0, float(np.linalg.norm(to))):
                return camera
            rise = was[1] / max(np.hypot(was[0], was[2]), 1e-300)
            middle = eye + np.array([to[0], rise * flat, to[2]])
        return _aimed(camera, middle)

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
        for inset in (_CORNER_INSET, _WALL_INSET):
            for cx in (0, 1):
                for cz in (0, 1):
                    eye = np.array([lo[0] + (inset if cx == 0 else 1 - inset) * size[0], eye_y,
                                    lo[2] + (inset if cz == 0 else 1 - inset) * size[2]])
                    if np.allclose(eye, target):
                        continue
                    views.append(Camera(tuple(eye), tuple(target), (0.0, 1.0, 0.0), INSIDE_FOV,
                                        width, height))
        # from the middle of each wall, a little in, across the room: what a corner
        # view misses when something stands between the corner and the centre
        for axis in (0, 2):
            for end in (0, 1):
                eye = target.copy()
                eye[1] = eye_y
                eye[axis] = lo[axis] + (_WALL_INSET if end == 0 else 1 - _WALL_INSET) * size[axis]
                look = eye.copy()
                look[axis] = lo[axis] + (1 - end) * size[axis]
                views.append(Camera(tuple(eye), tuple(look), (0.0, 1.0, 0.0), INSIDE_FOV,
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
            return centred(views[_most_open(rays, views)], turn_only=True), "inside"
    # from outside: around the content, not the bounding box (a small lit object in a
    # large, mostly empty box would sit in a corner of the picture, small); a scene
    # whose lit content fills its box keeps the box's framing
    if weight.sum() > 0:
        middle = (weight[:, None] * points).sum(axis=0) / weight.sum()
        dist = np.linalg.norm(points - middle, axis=1)
        reach = float(dist[weight >= _SHOWN].max(initial=0.0))
        if 0 < reach < _SMALLER * radius:
            outside = around(middle, reach)
            scores = [_view_score(rays, c) for c in outside]
            return centred(outside[_first_best(scores)]), "outside"
    outside = around(centre, radius)
    scores = [_view_score(rays, c) for c in outside]
    return outside[_first_best(scores)], "outside"
