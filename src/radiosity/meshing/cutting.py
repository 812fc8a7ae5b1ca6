"""Cutting a surface's uniform cells along discontinuity lines.

Every cell a line crosses is cut along it (lines that end inside a cell are
carried on to that cell's boundary); interior cell corners within ``snap``
times the edge length of a line are first moved onto it instead of leaving
slivers, and the convex pieces, together with any vertex of a neighbour lying
on their edges, are cut into triangles and quads
(:func:`radiosity.geometry.split_convex`), so the cut mesh is conforming.
Across contact lines the cells are then given separate vertices
(:func:`separate_contact_regions`), so nothing is interpolated across them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..geometry import cell_edges, cell_geometry, newell_normal, split_convex
from .faces import DiscontinuityLine, Face, corner_turns, dist_to_segment, point_in_polygon

__all__ = ["cut_surface", "separate_contact_regions"]

_CUT_SNAP = 0.01      # corners this close (times the edge length) to a line count as on it


def cut_surface(P: np.ndarray, cells: np.ndarray, faces: list[Face],
                lines: list[DiscontinuityLine], max_edge: float, snap: float, ext: float):
    """Cut the cells of one surface along the lines on its faces.

    Parameters
    ----------
    P : (V, 3) float64
        The surface's vertices, scene units.
    cells : (N, 4) int64
        Its uniform patches into ``P``; -1 pads triangles.
    faces : list of Face
        The surface's polygons, in order (``line.face`` indexes them by ``face``).
    lines : list of DiscontinuityLine
        The lines on this surface (none: the cells come back as they are).
    max_edge : float
        The uniform mesh's edge length, scene units.
    snap : float
        Interior corners closer to a line than ``snap * max_edge`` move onto it.
    ext : float
        The scene's length scale (:func:`radiosity.meshing.faces.scene_extent`).

    Returns
    -------
    P : (V', 3) float64
    cells : (N', 4) int64
        Conforming convex triangles and quads whose edges follow the lines.
    contacts : dict of int to list of ((2,), (2,)) arrays
        Per index into ``faces``, the contact lines on it in that face's 2-D
        frame: the input of :func:`separate_contact_regions`.
    """
    contact2d: dict[int, list] = {}
    if not lines:
        return P, cells, contact2d
    scale = float(np.ptp(P, axis=0).max())
    tol = 1e-9 * max(scale, 1e-300)
    cell_face = _assign_faces(P, cells, faces, ext)
    cutter = _Cutter(P, _CUT_SNAP * max_edge)
    polys = []
    # contacts first, then the longest lines: later cuts snap to earlier ones
    order = sorted(range(len(lines)), key=lambda i: (lines[i].kind != "contact", -lines[i].length))
    for fj, f in enumerate(faces):
        fcells = [[int(x) for x in c if x >= 0] for c in cells[cell_face == fj]]
        mine = [i for i in order if lines[i].face == f.face]
        if not mine:
            polys.extend(fcells)
            continue
        segs = [(f.to2d(np.array(lines[i].a)), f.to2d(np.array(lines[i].b))) for i in mine]
        contact2d[fj] = [sg for i, sg in zip(mine, segs) if lines[i].kind == "contact"]
        _snap_vertices(cutter, fcells, f, segs, snap * max_edge)
        polys.extend(_cut_face_cells(cutter, fcells, f, segs, mine))
    P = np.array(cutter.P)
    polys = _polygon_hanging(P, polys, 1e-7 * scale)
    cell_list = []
    for poly in polys:
        pts = P[poly]
        for pc in split_convex(pts, newell_normal(pts)):
            ids = []
            for j in pc:
                if j == len(poly):            # the centroid of split_convex's fan fallback
                    P = np.concatenate([P, pts.mean(axis=0)[None]])
                    ids.append(len(P) - 1)
                else:
                    ids.append(poly[j])
            cell_list.append(ids + [-1] * (4 - len(ids)))
    cells = np.asarray(cell_list, dtype=np.int64)
    P, cells = _weld(P, cells, tol * 10)
    return P, cells, contact2d


def separate_contact_regions(P: np.ndarray, patches: np.ndarray, elements: np.ndarray,
                             element_patch: np.ndarray, faces: list[Face], contacts: dict,
                             max_edge: float, ext: float):
    """Give the cells on either side of a contact line their own vertices.

    Cells are joined into regions through shared edges that do not lie on a
    contact line; vertices used by several regions are copied (same position)
    so that no region shares one with another.

    Parameters
    ----------
    P : (V, 3) float64
        One surface's vertices, scene units.
    patches : (N, 4) int64
        Its cut patches (from :func:`cut_surface`, maybe split into elements).
    elements : (E, 4) int64
    element_patch : (E,) int64
        The patch each element lies in.
    faces : list of Face
        The surface's polygons, as given to :func:`cut_surface`.
    contacts : dict
        The contact lines per face, from :func:`cut_surface`.
    max_edge : float
        The uniform mesh's edge length, scene units.
    ext : float
        The scene's length scale.

    Returns
    -------
    P : (V', 3) float64
    patches : (N, 4) int64
    elements : (E, 4) int64
        Same cells, re-indexed where a vertex was copied.
    """
    if not contacts:
        return P, patches, elements
    scale = float(np.ptp(P, axis=0).max())
    cell_face = _assign_faces(P, patches, faces, ext)
    region = _regions(P, patches, contacts, cell_face, faces,
                      _CUT_SNAP * max_edge * 1.01 + 1e-7 * scale)
    if region.max() > 0:
        P, patches, elements = _split_regions(P, patches, elements, element_patch, region)
    return P, patches, elements


class _Cutter:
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


def _snap_vertices(cutter: _Cutter, cells: list[list[int]], face: Face,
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
        on_rim |= dist_to_segment(uv, poly[k], poly[(k + 1) % len(poly)]) <= 1e-9 * size
    around: dict[int, list[int]] = {}
    for ci, c in enumerate(cells):
        for v in c:
            around.setdefault(v, []).append(ci)
    pos = {int(v): uv[i] for i, v in enumerate(ids)}
    pinned = {int(v) for v in ids[on_rim]}

    def convex_ok(ci):
        turn = corner_turns(np.array([pos[v] for v in cells[ci]]))
        return bool(np.all(turn > 1e-9 * size * size))

    for (a, b) in lines2d:
        free = np.array([int(v) not in pinned for v in ids])
        if not free.any():
            break
        d = dist_to_segment(uv, a, b)
        for i in np.nonzero(free & (d <= reach) & (d > 0))[0]:
            v = int(ids[i])
            ab = b - a
            t = np.clip((uv[i] - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
            target = a + t * ab
            old = pos[v]
            pos[v] = target
            if all(convex_ok(ci) for ci in around[v]):
                uv[i] = target
                cutter.P[v] = face.to3d(target, face.height(cutter.P[v]))
                pinned.add(v)
            else:
                pos[v] = old


def _cut_face_cells(cutter: _Cutter, cells: list[list[int]], face: Face,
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


def _assign_faces(verts, cells, faces: list[Face], ext):
    """Face index (into ``faces``) of each cell of a surface."""
    _, normal, centre = cell_geometry(verts, cells)
    score = np.full((len(cells), len(faces)), -np.inf)
    for j, f in enumerate(faces):
        h = np.abs(f.height(centre))
        align = normal @ f.normal
        uv = f.to2d(centre)
        if f.convex:
            margin = f.margin(uv)
        else:
            margin = np.where(point_in_polygon(uv, f.uv), 0.0, -np.inf)
        ok = (h <= 1e-4 * ext) & (align > 0.99)
        score[:, j] = np.where(ok, margin, -np.inf)
    return np.argmax(score, axis=1)


def _regions(P, cells, contact2d_by_face, cell_face, faces, tol):
    """Components of cells, not joined across edges that lie on contact lines."""
    n = len(cells)
    c, _, a, b = cell_edges(cells)
    blocked = np.zeros(len(c), dtype=bool)
    for fj, segs in contact2d_by_face.items():
        sel = cell_face[c] == fj
        if not sel.any() or not segs:
            continue
        f = faces[fj]
        ua, ub = f.to2d(P[a[sel]]), f.to2d(P[b[sel]])
        on = np.zeros(sel.sum(), dtype=bool)
        for (s0, s1) in segs:
            on |= (dist_to_segment(ua, s0, s1) <= tol) & (dist_to_segment(ub, s0, s1) <= tol)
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

