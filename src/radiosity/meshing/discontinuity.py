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
    For polygonal emitters and occluders, the umbra and penumbra edges are the
    critical surfaces of the visual events between the emitter's vertices and
    edges and the occluders' silhouette edges and vertices: a light corner v and
    a silhouette edge e cast the segment "e projected from v" (VE); a light edge
    and a silhouette vertex w cast "the light edge projected through w" (EV).
    Each candidate segment is projected onto every receiver face in front of
    both and then *traced*: rays from points along it to the light corner (or
    edge point), passing the occluder at its edge, keep only the parts where the
    event is actually seen (neither leg blocked), so lines hidden in another
    shadow, under a block or behind the receiver disappear. For the Cornell box
    these are the light's corners and edges projected through the blocks' top
    and vertical silhouette edges onto the floor, the walls and the short block.

Meshing
    Each surface is first meshed uniformly (:func:`radiosity.meshing.mesh_scene`'s
    quad grids and bisected triangles); every cell a line crosses is cut along
    it (lines that end inside a cell are carried on to that cell's boundary),
    interior cell corners within ``snap`` times the edge length of a line are
    first moved onto it instead of leaving slivers, and the convex pieces, together with any
    vertex of a neighbour lying on their edges, are cut into triangles and
    quads (:func:`radiosity.geometry.split_convex`). Patches are these
    cells, so patches follow the lines and the form factors see the shadows;
    elements nest in patches. The mesh is conforming (no T-vertices).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import SceneError
from ..scene import Scene
from ..geometry import cell_geometry, split_convex
from .mesh import Mesh
from .uniform import (_split_cells, _surface_cells, _VertexPool, assemble_mesh,
                      check_element_split, resolve_max_edge)

_CUT_SNAP = 0.01      # corners this close (times the edge length) to a line count as on it

__all__ = ["DiscontinuityLine", "discontinuity_lines", "contact_lines", "shadow_lines",
           "discontinuity_mesh", "edges_on_line"]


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
        return float(np.linalg.norm(np.subtract(self.b, self.a)))


class _Face:
    def __init__(self, si, k, pts, emitter):
        self.surface, self.face, self.pts, self.emitter = si, k, pts, emitter
        nv = 0.5 * np.cross(pts, np.roll(pts, -1, axis=0)).sum(axis=0)
        self.area = float(np.linalg.norm(nv))
        self.normal = nv / max(self.area, 1e-300)
        self.centre = pts.mean(axis=0)
        self.offset = float(self.normal @ self.centre)
        t = pts[1] - pts[0]
        t = t - (t @ self.normal) * self.normal
        self.e1 = t / max(np.linalg.norm(t), 1e-300)
        self.e2 = np.cross(self.normal, self.e1)
        self.uv = self.to2d(pts)
        e = np.roll(self.uv, -1, axis=0) - self.uv
        turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        self.convex = bool(np.all(turn >= -1e-12 * max(np.abs(self.uv).max(), 1e-300) ** 2))

    def to2d(self, p):
        d = np.asarray(p, dtype=np.float64) - self.centre
        return np.stack([d @ self.e1, d @ self.e2], axis=-1)

    def height(self, p):
        return np.asarray(p, dtype=np.float64) @ self.normal - self.offset

    def inside(self, p, margin=0.0):
        """Whether points (projected on the plane) lie inside the (convex) face."""
        uv = self.to2d(p).reshape(-1, 2)
        if not self.convex:
            return _point_in_polygon(uv, self.uv)
        e = np.roll(self.uv, -1, axis=0) - self.uv
        rel = uv[:, None, :] - self.uv[None, :, :]
        cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
        lens = np.linalg.norm(e, axis=1)
        return np.all(cross / np.maximum(lens, 1e-300) >= -margin, axis=1)


def _point_in_polygon(uv, poly):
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


def _faces(scene: Scene) -> list[_Face]:
    out = []
    for si, s in enumerate(scene.surfaces):
        em = scene.materials[s.material].is_emitter
        for k in range(s.n_faces):
            out.append(_Face(si, k, s.face(k), em))
    return out


def _extent(scene: Scene) -> float:
    lo, hi = scene.bounds
    return float(max(np.linalg.norm(hi - lo), np.abs(np.concatenate([lo, hi])).max(), 1e-300))


def _clip_segment_2d(face: _Face, a, b):
    """Clip segment a-b (3D, on the face's plane) to the face; None when outside."""
    if not face.convex:
        return a, b
    pa, pb = face.to2d(a), face.to2d(b)
    d = pb - pa
    t0, t1 = 0.0, 1.0
    poly = face.uv
    n = len(poly)
    for i in range(n):
        e = poly[(i + 1) % n] - poly[i]
        # inside: cross(e, p - poly[i]) >= 0
        f0 = e[0] * (pa[1] - poly[i][1]) - e[1] * (pa[0] - poly[i][0])
        fd = e[0] * d[1] - e[1] * d[0]
        if abs(fd) < 1e-300:
            if f0 < 0:
                return None
            continue
        t = -f0 / fd
        if fd > 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    a3, b3 = np.asarray(a, float), np.asarray(b, float)
    return a3 + t0 * (b3 - a3), a3 + t1 * (b3 - a3)


# --------------------------------------------------------------------------- contacts

def contact_lines(scene: Scene, tol: float | None = None) -> list[DiscontinuityLine]:
    """Object boundaries and contacts: outlines of other surfaces touching each face.

    An edge of another surface's polygon with both ends within ``tol`` of a
    face's plane (a block's bottom edge on the floor), or every edge of a
    polygon lying flat against the face within ``tol`` (the light under the
    ceiling), projected onto the face and clipped to it. ``tol`` defaults to
    1e-3 of the scene's extent. Lines along the face's own boundary are dropped.
    """
    faces = _faces(scene)
    ext = _extent(scene)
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
                seg = _clip_segment_2d(R, a, b)
                if seg is None or np.linalg.norm(seg[1] - seg[0]) <= 1e-6 * ext:
                    continue
                if _on_boundary(R, seg[0], seg[1], 1e-6 * ext):
                    continue
                out.append(DiscontinuityLine(R.surface, R.face, tuple(seg[0]), tuple(seg[1]),
                                             "contact"))
    return out


def _on_boundary(face: _Face, a, b, tol) -> bool:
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


# --------------------------------------------------------------------------- shadows

def _surface_topology(scene: Scene, faces: list[_Face], ext: float):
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
    t0, t1 = 0.0, 1.0
    for bound, sgn in ((lo, 1.0), (hi, -1.0)):
        # sgn * (c0 + c1 t - bound) >= 0
        a, b = sgn * (c0 - bound), sgn * c1
        if abs(b) < 1e-300:
            if a < 0:
                return None
            continue
        t = -a / b
        if b > 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
    return (t0, t1) if t0 < t1 else None


def _candidates(scene: Scene, faces: list[_Face], ext: float):
    """Candidate event segments: (receiver, kind, parametrization) before tracing.

    Each candidate is (R, f, t0, t1, src, via) with f(t) -> (point on R, point on the
    occluder, point on the light) for t in [t0, t1].
    """
    topo = _surface_topology(scene, faces, ext)
    emit_faces = [f for f in faces if f.emitter]
    receivers = [f for f in faces if not f.emitter]
    eps = 1e-7 * ext
    cands = []
    for L in emit_faces:
        lv = L.pts
        nl = len(lv)
        for si, (edges, nbrs, pos) in topo.items():
            if scene.materials[scene.surfaces[si].material].is_emitter:
                continue
            # VE: light corner x silhouette edge
            for v in lv:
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
    n = len(q)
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
    del n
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
    """
    from ..rays import RayScene

    faces = _faces(scene)
    ext = _extent(scene)
    min_length = 1e-3 * ext if min_length is None else float(min_length)
    n_light = sum(len(f.pts) for f in faces if f.emitter)
    n_edges = sum(len(f.pts) for f in faces if not f.emitter)
    n_recv = sum(1 for f in faces if not f.emitter)
    if 2 * n_light * n_edges * n_recv > _MAX_EVENTS:
        warnings.warn("shadow lines skipped: too many emitter vertices, occluder edges and "
                      "receivers for the pairwise event search", stacklevel=2)
        return []
    cands = _candidates(scene, faces, ext)
    if not cands:
        return []
    rays = None
    if trace:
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
        seg = _clip_segment_2d(c[1], p[0], p[1])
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
            if _on_boundary(c[1], a, b, 1e-6 * ext):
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


_MAX_FACES = 2000               # the line search is pairwise over polygons
_MAX_EVENTS = 5_000_000         # light vertices x occluder edges x receivers


def discontinuity_lines(scene: Scene, *, contacts: bool = True, shadows: bool = True,
                        trace: bool = True) -> list[DiscontinuityLine]:
    """Contact lines, then shadow lines, of every non-emitting face.

    The search is pairwise over polygons, meant for scenes of modelled polygons
    (the Cornell box has 16); above 2000 polygons no lines are computed (with a
    warning) and the mesh is the uniform one.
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
    return out


# --------------------------------------------------------------------------- meshing

class _SurfaceCutter:
    """Cuts the cells of one surface along lines, sharing every new point."""

    def __init__(self, verts: np.ndarray, snap: float):
        self.P = [np.asarray(v, dtype=np.float64) for v in verts]
        self.snap = snap
        self.registry: dict = {}

    def point(self, lo, hi, li, d_lo, d_hi):
        key = (lo, hi, li)
        vid = self.registry.get(key)
        if vid is None:
            t = d_lo / (d_lo - d_hi)
            self.P.append(self.P[lo] + t * (self.P[hi] - self.P[lo]))
            vid = len(self.P) - 1
            self.registry[key] = vid
        return vid

    def cut(self, poly, li, line2d, face, allow_partial):
        """Split convex polygon ``poly`` (ids) along line li; None if it does not apply.

        Returns the two pieces, or "partial" when the segment ends inside the
        polygon and ``allow_partial`` is off.
        """
        a, b = line2d
        d_ab = b - a
        L = float(np.hypot(*d_ab))
        if L == 0:
            return None
        uv = face.to2d(np.array([self.P[i] for i in poly]))
        dist = (d_ab[0] * (uv[:, 1] - a[1]) - d_ab[1] * (uv[:, 0] - a[0])) / L
        sgn = np.where(np.abs(dist) <= self.snap, 0, np.sign(dist)).astype(int)
        if not ((sgn > 0).any() and (sgn < 0).any()):
            return None
        n = len(poly)
        # a snapped corner away from the crossing takes its neighbours' side
        for i in np.nonzero(sgn == 0)[0]:
            prev = next(sgn[(i - k) % n] for k in range(1, n) if sgn[(i - k) % n] != 0)
            nxt = next(sgn[(i + k) % n] for k in range(1, n) if sgn[(i + k) % n] != 0)
            if prev == nxt:
                sgn[i] = prev
        seq = [s for s in sgn if s != 0]
        changes = sum(1 for i in range(len(seq)) if seq[i] != seq[i - 1])
        if changes != 2:
            return None
        plus, minus, chord = [], [], []
        for i in range(n):
            j = (i + 1) % n
            vi = poly[i]
            if sgn[i] >= 0:
                plus.append(vi)
            if sgn[i] <= 0:
                minus.append(vi)
            if sgn[i] == 0:
                chord.append(vi)
            if sgn[i] * sgn[j] < 0:
                lo, hi = (poly[i], poly[j]) if poly[i] < poly[j] else (poly[j], poly[i])
                dlo = dist[i] if lo == poly[i] else dist[j]
                dhi = dist[j] if lo == poly[i] else dist[i]
                x = self.point(lo, hi, li, dlo, dhi)
                plus.append(x)
                minus.append(x)
                chord.append(x)
        if len(chord) != 2 or len(plus) < 3 or len(minus) < 3:
            return None
        cuv = face.to2d(np.array([self.P[i] for i in chord]))
        tau = ((cuv - a) @ d_ab) / (L * L)
        lo_t, hi_t = float(tau.min()), float(tau.max())
        eps = self.snap / L
        if hi_t <= eps or lo_t >= 1 - eps:
            return None                      # the segment does not reach this polygon
        if not allow_partial and (lo_t < -eps or hi_t > 1 + eps):
            return "partial"
        return plus, minus


def _snap_vertices(cutter: _SurfaceCutter, cells: list[list[int]], face: _Face,
                   lines2d: list, reach: float) -> None:
    """Move interior cell corners within ``reach`` of a line onto it (first line wins).

    Corners on the face's boundary stay (they are shared with other faces, and
    moving them would change the face's area); a move that would fold a cell
    is not made. Cutting then finds these corners on the line: no slivers.
    """
    if not cells or not lines2d:
        return
    ids = np.unique(np.concatenate([np.asarray(c) for c in cells]))
    uv = face.to2d(np.array([cutter.P[i] for i in ids]))
    poly = face.uv
    size = float(np.ptp(poly, axis=0).max())
    on_rim = np.zeros(len(ids), dtype=bool)
    for k in range(len(poly)):
        on_rim |= _dist_to_segment(uv, poly[k], poly[(k + 1) % len(poly)]) <= 1e-9 * size
    around: dict[int, list[int]] = {}
    for ci, c in enumerate(cells):
        for v in c:
            around.setdefault(v, []).append(ci)
    pos = {int(v): uv[i] for i, v in enumerate(ids)}
    pinned = {int(v) for v in ids[on_rim]}

    def convex_ok(ci):
        p = np.array([pos[v] for v in cells[ci]])
        e = np.roll(p, -1, axis=0) - p
        turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        return bool(np.all(turn > 1e-9 * size * size))

    for (a, b) in lines2d:
        free = np.array([int(v) not in pinned for v in ids])
        if not free.any():
            break
        d = _dist_to_segment(uv, a, b)
        for i in np.nonzero(free & (d <= reach) & (d > 0))[0]:
            v = int(ids[i])
            ab = b - a
            t = np.clip((uv[i] - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
            target = a + t * ab
            old = pos[v]
            pos[v] = target
            if all(convex_ok(ci) for ci in around[v]):
                uv[i] = target
                cutter.P[v] = face.centre + target[0] * face.e1 + target[1] * face.e2 \
                    + face.height(cutter.P[v]) * face.normal
                pinned.add(v)
            else:
                pos[v] = old


def _cut_face_cells(cutter: _SurfaceCutter, cells: list[list[int]], face: _Face,
                    lines2d: list, line_ids: list[int]):
    """Cut each cell by the lines crossing it; returns the list of convex polygons."""
    out = []
    boxes = []
    for (a, b) in lines2d:
        boxes.append((np.minimum(a, b), np.maximum(a, b)))
    for cell in cells:
        uv = face.to2d(np.array([cutter.P[i] for i in cell]))
        lo, hi = uv.min(axis=0) - cutter.snap, uv.max(axis=0) + cutter.snap
        mine = [k for k, (bl, bh) in enumerate(boxes)
                if np.all(bh >= lo) and np.all(bl <= hi)]
        polys = [list(cell)]
        if mine:
            polys = _cut_polys(cutter, polys, [(line_ids[k], lines2d[k]) for k in mine], face)
        out.extend(polys)
    return out


def _cut_polys(cutter, polys, lines, face):
    for _ in range(4 * len(lines) + 4):
        # whole crossings first, repeated until nothing changes
        changed = True
        while changed:
            changed = False
            for li, seg in lines:
                nxt = []
                for p in polys:
                    r = cutter.cut(p, li, seg, face, allow_partial=False)
                    if isinstance(r, tuple):
                        nxt.extend(r)
                        changed = True
                    else:
                        nxt.append(p)
                polys = nxt
        # then carry one segment that ends inside a polygon on to its boundary
        done = True
        for li, seg in lines:
            for k, p in enumerate(polys):
                r = cutter.cut(p, li, seg, face, allow_partial=True)
                if isinstance(r, tuple):
                    polys = polys[:k] + list(r) + polys[k + 1:]
                    done = False
                    break
            if not done:
                break
        if done:
            break
    return polys


def _polygon_hanging(P: np.ndarray, polys: list[list[int]], tol: float):
    """For each polygon, its boundary with every vertex lying inside its edges inserted."""
    used = np.unique(np.concatenate([np.asarray(p) for p in polys]))
    pts = P[used]
    tree = cKDTree(pts)
    out = []
    for poly in polys:
        new = []
        n = len(poly)
        for i in range(n):
            a, b = poly[i], poly[(i + 1) % n]
            new.append(a)
            pa, pb = P[a], P[b]
            d = pb - pa
            L = float(np.linalg.norm(d))
            if L <= tol:
                continue
            cand = used[tree.query_ball_point(0.5 * (pa + pb), 0.5 * L + tol)]
            if len(cand) == 0:
                continue
            q = P[cand]
            t = (q - pa) @ d / (L * L)
            dist = np.linalg.norm(q - (pa + t[:, None] * d), axis=1)
            ok = (dist <= tol) & (t * L > tol) & ((1 - t) * L > tol)
            if ok.any():
                order = np.argsort(t[ok])
                new.extend(int(v) for v in cand[ok][order])
        out.append(new)
    return out


def _weld(P: np.ndarray, cells: np.ndarray, tol: float):
    """Merge vertices closer than tol; returns (P', cells')."""
    tree = cKDTree(P)
    pairs = tree.query_pairs(tol, output_type="ndarray")
    n = len(P)
    if len(pairs):
        g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, lab = connected_components(g, directed=False)
    else:
        lab = np.arange(n)
    # representative: the first vertex of each class
    first = np.full(lab.max() + 1, n)
    np.minimum.at(first, lab, np.arange(n))
    rep = first[lab]
    used = np.zeros(n, dtype=bool)
    used[rep[cells[cells >= 0]]] = True
    remap = np.cumsum(used) - 1
    new_cells = np.where(cells >= 0, remap[rep[np.maximum(cells, 0)]], -1)
    return P[used], new_cells


def _assign_faces(verts, cells, faces: list[_Face], ext):
    """Face index (into ``faces``) of each cell of a surface."""
    _, normal, centre = cell_geometry(verts, cells)
    score = np.full((len(cells), len(faces)), -np.inf)
    for j, f in enumerate(faces):
        h = np.abs(f.height(centre))
        align = normal @ f.normal
        uv = f.to2d(centre)
        if f.convex:
            e = np.roll(f.uv, -1, axis=0) - f.uv
            rel = uv[:, None, :] - f.uv[None, :, :]
            cr = (e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]) / np.linalg.norm(e, axis=1)
            margin = cr.min(axis=1)
        else:
            margin = np.where(_point_in_polygon(uv, f.uv), 0.0, -np.inf)
        ok = (h <= 1e-4 * ext) & (align > 0.99)
        score[:, j] = np.where(ok, margin, -np.inf)
    return np.argmax(score, axis=1)


def _regions(P, cells, contact2d_by_face, cell_face, faces, tol):
    """Components of cells, not joined across edges that lie on contact lines."""
    n = len(cells)
    cells = np.asarray(cells)
    nxt = cells[:, [1, 2, 3, 0]].copy()
    tri = cells[:, 3] < 0
    nxt[tri, 2] = cells[tri, 0]
    c, k = np.nonzero(cells >= 0)
    a, b = cells[c, k], nxt[c, k]
    blocked = np.zeros(len(c), dtype=bool)
    for fj, segs in contact2d_by_face.items():
        sel = cell_face[c] == fj
        if not sel.any() or not segs:
            continue
        f = faces[fj]
        ua, ub = f.to2d(P[a[sel]]), f.to2d(P[b[sel]])
        on = np.zeros(sel.sum(), dtype=bool)
        for (s0, s1) in segs:
            on |= (_dist_to_segment(ua, s0, s1) <= tol) & (_dist_to_segment(ub, s0, s1) <= tol)
        blocked[np.nonzero(sel)[0][on]] = True
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(P.shape[0]) + 1) + hi
    order = np.argsort(key, kind="stable")
    ks, cs, bs = key[order], c[order], blocked[order]
    same = (ks[1:] == ks[:-1]) & ~bs[1:] & ~bs[:-1]
    i = np.nonzero(same)[0]
    g = sp.coo_matrix((np.ones(len(i)), (cs[i], cs[i + 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    return lab


def _dist_to_segment(p, a, b):
    d = b - a
    L2 = max(float(d @ d), 1e-300)
    t = np.clip((p - a) @ d / L2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


def _split_regions(P, patches, elements, element_patch, region_of_patch):
    """Copy vertices so that cells of different regions share none."""
    n = len(P)
    reg_e = region_of_patch[element_patch]
    new_P = [P]
    clone: dict = {}
    owner = np.full(n, -1, dtype=np.int64)
    count = [n]

    def fix(cells, regs):
        out = cells.copy()
        for ci in range(len(cells)):
            r = regs[ci]
            for j in range(4):
                v = cells[ci, j]
                if v < 0:
                    continue
                if owner[v] < 0:
                    owner[v] = r
                if owner[v] == r:
                    continue
                key = (int(v), int(r))
                if key not in clone:
                    clone[key] = count[0]
                    new_P.append(P[v][None, :])
                    count[0] += 1
                out[ci, j] = clone[key]
        return out

    patches = fix(patches, region_of_patch)
    elements = fix(elements, reg_e)
    return np.concatenate(new_P), patches, elements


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
    ext = _extent(scene)
    faces = _faces(scene)
    by_surface: dict[int, list] = {}
    for ln in lines:
        by_surface.setdefault(ln.surface, []).append(ln)
    parts = []
    for si, s in enumerate(scene.surfaces):
        pool, cells = _surface_cells(s, max_edge)
        P, remap = pool.finish()
        cells = np.where(cells >= 0, remap[np.maximum(cells, 0)], -1)
        s_lines = by_surface.get(si, [])
        scale = float(np.ptp(P, axis=0).max())
        tol = 1e-9 * max(scale, 1e-300)
        sfaces = [f for f in faces if f.surface == si]
        contact2d: dict[int, list] = {}
        if s_lines:
            cell_face = _assign_faces(P, cells, sfaces, ext)
            cutter = _SurfaceCutter(P, _CUT_SNAP * max_edge)
            polys = []
            order = sorted(range(len(s_lines)),
                           key=lambda i: (s_lines[i].kind != "contact", -s_lines[i].length))
            for fj, f in enumerate(sfaces):
                fcells = [[int(x) for x in c if x >= 0] for c in cells[cell_face == fj]]
                mine = [i for i in order if s_lines[i].face == f.face]
                if not mine:
                    polys.extend(fcells)
                    continue
                segs = [(f.to2d(np.array(s_lines[i].a)), f.to2d(np.array(s_lines[i].b)))
                        for i in mine]
                contact2d[fj] = [sg for i, sg in zip(mine, segs) if s_lines[i].kind == "contact"]
                _snap_vertices(cutter, fcells, f, segs, snap * max_edge)
                polys.extend(_cut_face_cells(cutter, fcells, f, segs, mine))
            P = np.array(cutter.P)
            polys = _polygon_hanging(P, polys, 1e-7 * scale)
            cell_list = []
            for poly in polys:
                pts = P[poly]
                nvec = 0.5 * np.cross(pts, np.roll(pts, -1, axis=0)).sum(axis=0)
                nrm = nvec / max(np.linalg.norm(nvec), 1e-300)
                pieces = split_convex(pts, nrm)
                for pc in pieces:
                    ids = []
                    for j in pc:
                        if j == len(poly):
                            P = np.concatenate([P, pts.mean(axis=0)[None]])
                            ids.append(len(P) - 1)
                        else:
                            ids.append(poly[j])
                    cell_list.append(ids + [-1] * (4 - len(ids)))
            cells = np.asarray(cell_list, dtype=np.int64)
            P, cells = _weld(P, cells, tol * 10)
        patches_s = cells
        if element_split > 1:
            sub = _VertexPool(scale)
            sub.add(P)
            elements_s, parent = _split_cells(sub, P, patches_s, element_split)
            P2, rmap = sub.finish()
            patches_s = rmap[patches_s] * (patches_s >= 0) - (patches_s < 0)
            elements_s = rmap[elements_s] * (elements_s >= 0) - (elements_s < 0)
            P = P2
        else:
            elements_s, parent = patches_s.copy(), np.arange(len(patches_s))
        if contact2d:
            cell_face = _assign_faces(P, patches_s, sfaces, ext)
            region = _regions(P, patches_s, contact2d, cell_face, sfaces,
                              _CUT_SNAP * max_edge * 1.01 + 1e-7 * scale)
            if region.max() > 0:
                P, patches_s, elements_s = _split_regions(P, patches_s, elements_s, parent, region)
        parts.append((P, patches_s, elements_s, parent))
    return assemble_mesh(scene, parts)


def edges_on_line(mesh: Mesh, line: DiscontinuityLine, tol: float) -> np.ndarray:
    """Element edges (as (n, 2, 3) end points) of the line's surface lying on the line."""
    sel = mesh.element_surface == line.surface
    cells = mesh.elements[sel]
    nxt = cells[:, [1, 2, 3, 0]].copy()
    tri = cells[:, 3] < 0
    nxt[tri, 2] = cells[tri, 0]
    c, k = np.nonzero(cells >= 0)
    a, b = mesh.vertices[cells[c, k]], mesh.vertices[nxt[c, k]]
    la, lb = np.asarray(line.a), np.asarray(line.b)

    def dist(p):
        d = lb - la
        t = np.clip((p - la) @ d / max(d @ d, 1e-300), 0, 1)
        return np.linalg.norm(p - (la + t[:, None] * d), axis=1)

    on = (dist(a) <= tol) & (dist(b) <= tol) & (np.linalg.norm(b - a, axis=1) > tol)
    return np.stack([a[on], b[on]], axis=1)
