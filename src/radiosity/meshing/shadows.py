"""Shadow lines (D1, D2): umbra and penumbra boundaries of polygonal emitters,
and the sharp shadow boundaries of point, spot and directional lights.

For polygonal emitters and occluders, the umbra and penumbra edges are the
critical surfaces of the visual events between the emitter's vertices and
edges and the occluders' silhouette edges and vertices: a light corner v and
a silhouette edge e cast the segment "e projected from v" (VE); a light edge
and a silhouette vertex w cast "the light edge projected through w" (EV).
A punctual light is a light of one corner (a sun's lies far along its light),
so only VE events: the lecture's D0 lines of its sharp shadows. A spot light's
cones (:func:`cone_lines`) are lines too: its light falls off between the
inner and the outer cone and is cut at the outer one, so the irradiance's
slope jumps where each cone meets a surface (a conic section).
Each candidate segment is projected onto every receiver face in front of
both and then *traced*: rays from points along it to the light corner (or
edge point), passing the occluder at its edge, keep only the parts where the
event is actually seen (neither leg blocked), so lines hidden in another
shadow, under a block or behind the receiver disappear.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..scene import Scene
from .faces import (DiscontinuityLine, Face, clip_interval, clip_segment, on_boundary,
                    scene_extent, scene_faces)

__all__ = ["shadow_lines", "cone_lines", "auto_discontinuities", "shadow_events"]

_MAX_EVENTS = 5_000_000         # light vertices x occluder edges x receivers
#: The event search a run takes on by itself (``discontinuities=None``): about a
#: second of it; a larger one is asked for with ``discontinuities=True``.
AUTO_EVENTS = 200_000


def shadow_events(scene: Scene, faces: list[Face] | None = None) -> int:
    """Size of the pairwise event search: 2 x light corners x occluder edges x receivers."""
    faces = scene_faces(scene) if faces is None else faces
    n_light = sum(len(f.pts) for f in faces if f.emitter) + len(getattr(scene, "lights", ()))
    n_edges = sum(len(f.pts) for f in faces if not f.emitter)
    n_recv = sum(1 for f in faces if not f.emitter)
    return 2 * n_light * n_edges * n_recv


def auto_discontinuities(scene: Scene) -> bool:
    """Whether a run meshes shadow lines without being asked: the scene has a point,
    spot or sun light (a sky's sun included), whose shadows are sharp, and the event
    search is at most :data:`AUTO_EVENTS`."""
    if not _light_points(scene, 1.0):
        return False
    n_faces = sum(s.n_faces for s in scene.surfaces)
    if n_faces * n_faces > AUTO_EVENTS:     # a cheap bound before the faces are built
        return False
    return shadow_events(scene) <= AUTO_EVENTS


def _surface_topology(scene: Scene, faces: list[Face], ext: float):
    """Per surface: edges -> adjacent faces, vertex -> neighbour positions."""
    q = 1e-9 * ext
    topo = {}
    for si, s in enumerate(scene.surfaces):
        fs = [f for f in faces if f.surface == si]
        edges: dict = {}
        nbrs: dict = {}
        pos: dict = {}
        for f in fs:
            n = len(f.pts)
            keys = [tuple(np.round(p / q).astype(np.int64)) for p in f.pts]
            for i in range(n):
                a, b = keys[i], keys[(i + 1) % n]
                pos[a] = f.pts[i]
                key = (a, b) if a < b else (b, a)
                ent = edges.setdefault(key, [f.pts[i], f.pts[(i + 1) % n], []])
                ent[2].append(f)
                nbrs.setdefault(a, set()).add(b)
                nbrs.setdefault(b, set()).add(a)
        topo[si] = (edges, nbrs, pos)
    return topo


def _interval(c0, c1, lo, hi):
    """t in [0, 1] with lo <= c0 + c1 t <= hi; None if empty."""
    t = (0.0, 1.0)
    for bound, sgn in ((lo, 1.0), (hi, -1.0)):
        # sgn * (c0 + c1 t - bound) >= 0
        t = clip_interval(*t, sgn * (c0 - bound), sgn * c1)
        if t is None:
            return None
    return t if t[0] < t[1] else None


def _candidates(scene: Scene, faces: list[Face], ext: float):
    """Candidate event segments: (receiver, kind, parametrization) before tracing.

    Each candidate is (R, f, t0, t1, src, via) with f(t) -> (point on R, point on the
    occluder, point on the light) for t in [t0, t1].
    """
    topo = _surface_topology(scene, faces, ext)
    emit_faces = [f for f in faces if f.emitter]
    receivers = [f for f in faces if not f.emitter]
    eps = 1e-7 * ext
    cands = []
    occluders = [t for si, t in topo.items()
                 if not scene.materials[scene.surfaces[si].material].is_emitter]

    def vertex_events(v, edges):
        """VE: light point v x the silhouette edges (seen from v) of one occluder x every
        receiver."""
        for (ka, kb), (a, b, adj) in edges.items():
            side = [f.normal @ (v - a) > eps for f in adj]
            if len(adj) == 2 and side[0] == side[1]:
                continue
            for R in receivers:
                hv = R.height(v)
                if hv <= eps:
                    continue
                ha, hb = R.height(a), R.height(b)
                if abs(ha) <= eps and abs(hb) <= eps:
                    continue              # the edge lies on the receiver
                # x(t) = a + t (b - a) with 0 <= h(x) <= hv (1 - margin)
                iv = _interval(ha, hb - ha, 0.0, hv * 0.98)
                if iv is None:
                    continue
                cands.append(("VE", R, iv, v, a, b))

    # a point or spot light is a light with one corner: its shadows are all VE
    # events, and sharp (the umbra is the whole shadow); a sun is a corner far
    # away along its light (FAR_LIGHT extents: 1e-6 of the extent of parallax)
    for v in _light_points(scene, ext):
        for edges, _, _ in occluders:
            vertex_events(v, edges)
    for L in emit_faces:
        lv = L.pts
        nl = len(lv)
        for edges, nbrs, pos in occluders:
            for v in lv:
                vertex_events(v, edges)
            # EV: light edge x silhouette vertex
            for kw, w in pos.items():
                nb = [pos[k] for k in nbrs[kw]]
                for i in range(nl):
                    v1, v2 = lv[i], lv[(i + 1) % nl]
                    m = np.cross(v2 - v1, w - v1)
                    mn = np.linalg.norm(m)
                    if mn < 1e-12 * ext * ext:
                        continue
                    m /= mn
                    sd = np.array([m @ (q - w) for q in nb])
                    if not (np.all(sd >= -eps) or np.all(sd <= eps)):
                        continue                  # the plane cuts the occluder at w
                    for R in receivers:
                        hw = R.height(w)
                        if hw <= eps:
                            continue
                        h1, h2 = R.height(v1), R.height(v2)
                        # light points clearly farther from R than w
                        iv = _interval(h1, h2 - h1, hw + 0.02 * (max(h1, h2) - hw + eps), np.inf)
                        if iv is None:
                            continue
                        cands.append(("EV", R, iv, w, v1, v2))
    return cands


#: How far a sun's stand-in point lies, in scene extents.
FAR_LIGHT = 1e6


def _light_points(scene: Scene, ext: float) -> list[np.ndarray]:
    """The points the scene's punctual lights shine from (a sun's: far along its light)."""
    lo, hi = scene.bounds
    centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
    out = []
    for light in getattr(scene, "lights", ()):
        if hasattr(light, "sun_light"):         # a sky: its sun's beam, if it has one
            light = light.sun_light()
            if light is None:
                continue
        if hasattr(light, "position"):
            out.append(np.asarray(light.position, dtype=np.float64))
        elif hasattr(light, "direction"):
            d = np.asarray(light.direction, dtype=np.float64)
            out.append(centre - FAR_LIGHT * ext * d / np.linalg.norm(d))
    return out


def _eval(c, t):
    """Points (receiver, occluder, light) of candidate c at parameters t."""
    kind, R, _, p0, p1, p2 = c
    t = np.asarray(t, dtype=np.float64)[:, None]
    if kind == "VE":
        v, a, b = p0, p1, p2
        x = a + t * (b - a)                       # on the occluder edge
        hv = R.height(v)
        hx = R.height(x)
        s = hv / np.maximum(hv - hx, 1e-300)     # v + s (x - v) on R
        p = v + s[:, None] * (x - v)
        light = np.broadcast_to(v, x.shape)
    else:
        w, v1, v2 = p0, p1, p2
        light = v1 + t * (v2 - v1)
        hw = R.height(w)
        hl = R.height(light)
        s = hw / np.maximum(hl - hw, 1e-300)     # w + s (w - l) on R
        p = w + s[:, None] * (w - light)
        x = np.broadcast_to(w, light.shape)
    return p, x, light


def _meet(o, d, a, e):
    """Point of the line a + mu e nearest the line o + lam d (they meet for events)."""
    # least squares [e, -d] [mu, lam] = o - a, per row
    ee = np.einsum("ij,ij->i", e, e)
    dd = np.einsum("ij,ij->i", d, d)
    ed = np.einsum("ij,ij->i", e, d)
    r = o - a
    er = np.einsum("ij,ij->i", e, r)
    dr = np.einsum("ij,ij->i", d, r)
    det = ee * dd - ed * ed
    mu = (er * dd - ed * dr) / np.where(np.abs(det) > 1e-300, det, 1e-300)
    return a + mu[:, None] * e


def _image_points(c, P0, P1, u):
    """Receiver points Q = P0 + u (P1 - P0) and their occluder and light points."""
    kind, R, _, p0, p1, p2 = c
    u = np.asarray(u, dtype=np.float64)[:, None]
    q = P0 + u * (P1 - P0)
    if kind == "VE":
        v, a, b = p0, p1, p2
        x = _meet(np.broadcast_to(v, q.shape), q - v, np.broadcast_to(a, q.shape),
                  np.broadcast_to(b - a, q.shape))
        light = np.broadcast_to(v, q.shape)
    else:
        w, v1, v2 = p0, p1, p2
        light = _meet(np.broadcast_to(w, q.shape), w - q, np.broadcast_to(v1, q.shape),
                      np.broadcast_to(v2 - v1, q.shape))
        x = np.broadcast_to(w, q.shape)
    return q, x, light


def shadow_lines(scene: Scene, *, samples: int = 48, trace: bool = True,
                 min_length: float | None = None) -> list[DiscontinuityLine]:
    """Umbra and penumbra boundaries from polygonal emitters and occluders.

    Parameters
    ----------
    scene : Scene
    samples : int
        Points traced along each candidate segment (then bisected to the
        visibility changes).
    trace : bool
        Keep only the parts where the event is seen (rays from the receiver
        point past the occluder edge to the light are unobstructed). Without
        it every candidate segment clipped to its receiver is returned.
    min_length : float, optional
        Shorter pieces are dropped (default 1e-3 of the scene extent).

    Returns
    -------
    list of DiscontinuityLine
        ``kind == "shadow"``, on non-emitting faces, without repeats; none
        (with a warning) when the pairwise event search would be too large.
    """

    faces = scene_faces(scene)
    ext = scene_extent(scene)
    min_length = 1e-3 * ext if min_length is None else float(min_length)
    if shadow_events(scene, faces) > _MAX_EVENTS:
        warnings.warn("shadow lines skipped: too many emitter vertices, occluder edges and "
                      "receivers for the pairwise event search", stacklevel=2)
        return []
    cands = _candidates(scene, faces, ext)
    if not cands:
        return []
    rays = None
    if trace:
        # the ray tracer brings numba in: only a traced search pays for importing it
        from ..rays import RayScene

        verts, cells = [], []
        n = 0
        for f in faces:
            m = len(f.pts)
            verts.append(f.pts)
            for k in range(1, m - 1):
                cells.append([n, n + k, n + k + 1, -1])
            n += m
        rays = RayScene(np.concatenate(verts), np.array(cells))
    off = 2e-4 * ext
    # each candidate's image on its receiver, clipped to it: the event's segment
    images = []
    for c in cands:
        t0, t1 = c[2]
        p, _, _ = _eval(c, np.array([t0, t1]))
        seg = clip_segment(c[1], p[0], p[1])
        if seg is not None and not c[1].convex:
            seg = seg if c[1].inside(0.5 * (seg[0] + seg[1]))[0] else None
        images.append(seg)

    def seen(ci, u):
        """Whether the event of candidate ci is seen at image parameters u."""
        c = cands[ci]
        R = c[1]
        P0, P1 = images[ci]
        p, x, light = _image_points(c, P0, P1, u)
        if rays is None:
            return np.ones(len(p), dtype=bool)
        d1 = x - p
        l1 = np.linalg.norm(d1, axis=1, keepdims=True)
        d2 = light - x
        l2 = np.linalg.norm(d2, axis=1, keepdims=True)
        u1 = d1 / np.maximum(l1, 1e-300)
        u2 = d2 / np.maximum(l2, 1e-300)
        a1 = p + off * R.normal
        b1 = x - off * u1
        a2 = x + off * u2
        b2 = light - off * u2
        vis = (rays.visible(a1, b1, eps=0.1 * off) & rays.visible(a2, b2, eps=0.1 * off))
        return vis & (l1[:, 0] > 2 * off) & (l2[:, 0] > 2 * off)

    out = []
    us = np.linspace(0.0, 1.0, samples)
    for ci, c in enumerate(cands):
        if images[ci] is None or np.linalg.norm(images[ci][1] - images[ci][0]) < min_length:
            continue
        f = seen(ci, us)
        if not f.any():
            continue
        # runs of seen samples, ends bisected to the change
        idx = np.nonzero(f)[0]
        breaks = np.nonzero(np.diff(idx) > 1)[0]
        starts = np.concatenate([[idx[0]], idx[breaks + 1]])
        ends = np.concatenate([idx[breaks], [idx[-1]]])
        P0, P1 = images[ci]
        for s0, e0 in zip(starts, ends):
            ua, ub = us[s0], us[e0]
            if s0 > 0:
                ua = _bisect(lambda x: seen(ci, x), us[s0 - 1], us[s0])
            if e0 < samples - 1:
                ub = _bisect(lambda x: seen(ci, x), us[e0 + 1], us[e0])
            a, b = P0 + ua * (P1 - P0), P0 + ub * (P1 - P0)
            if np.linalg.norm(b - a) < min_length:
                continue
            if on_boundary(c[1], a, b, 1e-6 * ext):
                continue
            out.append(DiscontinuityLine(c[1].surface, c[1].face, tuple(a), tuple(b), "shadow"))
    return _dedupe(out, 1e-6 * ext)


def _bisect(pred, t_out, t_in, steps: int = 10):
    """Parameter of the change between t_out (False) and t_in (True)."""
    for _ in range(steps):
        mid = 0.5 * (t_out + t_in)
        if pred(np.array([mid]))[0]:
            t_in = mid
        else:
            t_out = mid
    return t_in


def _dedupe(lines, tol):
    """Drop lines that repeat another one (same face, same end points either way)."""
    seen, out = [], []
    for ln in lines:
        a, b = np.array(ln.a), np.array(ln.b)
        dup = False
        for (s, f, a2, b2) in seen:
            if s == ln.surface and f == ln.face and (
                    (np.linalg.norm(a - a2) < tol and np.linalg.norm(b - b2) < tol)
                    or (np.linalg.norm(a - b2) < tol and np.linalg.norm(b - a2) < tol)):
                dup = True
                break
        if not dup:
            seen.append((ln.surface, ln.face, a, b))
            out.append(ln)
    return out



def cone_lines(scene: Scene, *, segments: int = 48,
               min_length: float | None = None) -> list[DiscontinuityLine]:
    """Where each spot light's inner and outer cone meets each face: D1 lines.

    The direct light of a :class:`radiosity.lights.SpotLight` is continuous but
    its slope jumps at both cones (glTF's falloff starts at the inner cone and
    reaches 0 at the outer one), so an element straddling a cone interpolates
    across a kink. Each cone is cut by each face's plane in a conic; it is
    followed by ``segments`` chords (the cone's generators at equal angles about
    its axis, met with the plane), clipped to the face. A chord whose ends do
    not both meet the plane in front of the light (the parts of a hyperbola
    running off to infinity) is dropped; so are faces turned away from the
    light and emitters. Not traced: a cone line in another object's shadow is
    kept (it costs elements, not accuracy).

    Parameters
    ----------
    scene : Scene
    segments : int
        Chords per full turn of a cone.
    min_length : float, optional
        Shorter pieces are dropped (default 1e-3 of the scene extent).

    Returns
    -------
    list of DiscontinuityLine
        ``kind == "shadow"``.
    """
    spots = [lt for lt in getattr(scene, "lights", ()) if hasattr(lt, "outer_deg")]
    if not spots:
        return []
    faces = [f for f in scene_faces(scene) if not f.emitter]
    ext = scene_extent(scene)
    min_length = 1e-3 * ext if min_length is None else float(min_length)
    phi = 2 * np.pi * np.arange(segments + 1) / segments
    out = []
    for spot in spots:
        o = np.asarray(spot.position, dtype=np.float64)
        axis = np.asarray(spot.direction, dtype=np.float64)
        u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        reach = spot.range if spot.range is not None else 10 * ext
        for deg in (spot.inner_deg, spot.outer_deg):
            if deg <= 0 or deg >= 90:
                continue        # no inner cone, or a hemisphere's "cone" is its plane
            th = np.radians(deg)
            d = np.cos(th) * axis + np.sin(th) * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
            for f in faces:
                h = f.height(o)
                if h <= 0:
                    continue    # the light is behind the face: it lights nothing there
                dn = d @ f.normal
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = np.where(dn < 0, -h / dn, np.inf)
                ok = t <= reach
                pts = o + np.where(ok, t, 0.0)[:, None] * d
                for k in np.nonzero(ok[:-1] & ok[1:])[0]:
                    seg = clip_segment(f, pts[k], pts[k + 1])
                    if seg is None:
                        continue
                    a, b = seg
                    if not f.convex and not f.inside(0.5 * (a + b))[0]:
                        continue
                    if np.linalg.norm(b - a) < min_length or on_boundary(f, a, b, 1e-6 * ext):
                        continue
                    out.append(DiscontinuityLine(f.surface, f.face, tuple(a), tuple(b), "shadow"))
    return _dedupe(out, 1e-6 * ext)
