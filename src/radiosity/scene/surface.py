"""Surfaces: named planar polygons stored struct-of-arrays (CSR-like face offsets), their
areas, repeated faces, fan triangles and texture means."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError
from .texture import sample_nearest, samples_per_side, triangle_points
from .material import Material

__all__ = ["Surface", "polygon_area_vectors", "first_copies", "fan_triangles", "surface_mean_albedo", "surface_mean_map"]


def polygon_area_vectors(vertices: np.ndarray, face_vertices: np.ndarray,
                         face_offsets: np.ndarray) -> np.ndarray:
    """Newell area vectors of polygons: normal * area, shape (F, 3).

    Exact for planar polygons, convex or not; for a slightly warped polygon it is
    the area vector of its projection on the best-fit plane.
    """
    nf = len(face_offsets) - 1
    if nf == 0:
        return np.zeros((0, 3))
    counts = np.diff(face_offsets)
    face_of = np.repeat(np.arange(nf), counts)
    # next vertex of each corner, cycling within its polygon
    pos = np.arange(len(face_vertices))
    nxt = pos + 1
    last = face_offsets[1:] - 1
    nxt[last] = face_offsets[:-1]
    p = vertices[face_vertices]
    q = vertices[face_vertices[nxt]]
    cross = np.cross(p, q)
    out = np.zeros((nf, 3))
    np.add.at(out, face_of, cross)
    return 0.5 * out


@dataclass
class Surface:
    """A named set of polygons sharing one material.

    Parameters
    ----------
    name : str
    material : str
        Key into ``Scene.materials``.
    vertices : (V, 3) float64
    face_vertices : (K,) int64
        Polygon corners, indices into ``vertices``.
    face_offsets : (F + 1,) int64
        Polygon k has corners ``face_vertices[face_offsets[k]:face_offsets[k+1]]``.
    two_sided : bool, default False
        Lit on both sides (glTF ``doubleSided``): the pipeline gives it a back
        copy before meshing (:func:`expand_two_sided`). False: the back is
        opaque and black.
    back_of : str, optional
        Set by :func:`expand_two_sided` on a back copy: the name of the
        surface it is the back of. None for every surface read from a file.
    uv : (K, 2) float64, optional
        Texture coordinates of each polygon corner (one row per entry of
        ``face_vertices``: OBJ's ``v/vt`` corners index positions and
        coordinates separately), ``u`` right and ``v`` up
        (:mod:`radiosity.scene.texture`); interpolated linearly over each triangle of
        a polygon's fan. None: the surface shows its material's plain colour.
    normals : (K, 3) float64, optional
        Shading normals of each polygon corner (OBJ ``vn``, glTF ``NORMAL``),
        unit length, on the front side; used only by the view pass's
        reflections (:mod:`radiosity.meshing.normals`). None: smoothed from the
        faces across shallow creases.
    """

    name: str
    material: str
    vertices: np.ndarray
    face_vertices: np.ndarray
    face_offsets: np.ndarray
    two_sided: bool = False
    back_of: str | None = None
    uv: np.ndarray | None = field(default=None, repr=False)
    normals: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if not isinstance(self.two_sided, (bool, np.bool_)):
            raise SceneError(f"surface '{self.name}': two_sided must be True or False, "
                             f"got {self.two_sided!r}")
        self.two_sided = bool(self.two_sided)
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.face_vertices = np.ascontiguousarray(self.face_vertices, dtype=np.int64).reshape(-1)
        self.face_offsets = np.ascontiguousarray(self.face_offsets, dtype=np.int64).reshape(-1)
        if not np.all(np.isfinite(self.vertices)):
            raise SceneError(f"surface '{self.name}': vertex coordinates are NaN or infinite")
        if len(self.face_offsets) == 0 or self.face_offsets[0] != 0 \
                or self.face_offsets[-1] != len(self.face_vertices) \
                or np.any(np.diff(self.face_offsets) < 3):
            raise SceneError(f"surface '{self.name}': malformed polygon list")
        if len(self.face_vertices) and (self.face_vertices.min() < 0
                                        or self.face_vertices.max() >= len(self.vertices)):
            raise SceneError(f"surface '{self.name}': vertex index out of range")
        if self.uv is not None:
            uv = self._per_corner(self.uv, 2, "texture coordinates")
            if not np.all(np.isfinite(uv)):
                raise SceneError(f"surface '{self.name}': texture coordinates are NaN or "
                                 "infinite")
            self.uv = np.ascontiguousarray(uv)
        if self.normals is not None:
            nrm = self._per_corner(self.normals, 3, "normals")
            length = np.linalg.norm(nrm, axis=1, keepdims=True)
            if not np.all(np.isfinite(nrm)) or np.any(length == 0):
                raise SceneError(f"surface '{self.name}': normals are NaN, infinite or zero")
            self.normals = np.ascontiguousarray(nrm / length)

    def _per_corner(self, value, width: int, what: str) -> np.ndarray:
        """``value`` as (K, width) float64, one row per polygon corner, or the SceneError."""
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (len(self.face_vertices), width):
            raise SceneError(f"surface '{self.name}': {what} must have shape "
                             f"({len(self.face_vertices)}, {width}), one row per polygon corner; "
                             f"got {arr.shape}")
        return arr

    @classmethod
    def from_polygons(cls, name: str, material: str, polygons, *,
                      two_sided: bool = False) -> "Surface":
        """Build a surface from a list of (n_k, 3) vertex arrays, one per polygon."""
        polys = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in polygons]
        counts = [len(p) for p in polys]
        verts = np.concatenate(polys) if polys else np.zeros((0, 3))
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(name, material, verts, np.arange(len(verts)), offsets, two_sided=two_sided)

    @classmethod
    def from_triangles(cls, name: str, material: str, vertices, triangles, *,
                       two_sided: bool = False) -> "Surface":
        tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        return cls(name, material, vertices, tri.reshape(-1),
                   np.arange(0, 3 * len(tri) + 1, 3), two_sided=two_sided)

    @property
    def n_faces(self) -> int:
        return len(self.face_offsets) - 1

    def face(self, k: int) -> np.ndarray:
        """Corner positions of polygon k, shape (n_k, 3)."""
        return self.vertices[self.face_vertices[self.face_offsets[k]:self.face_offsets[k + 1]]]

    @property
    def area_vectors(self) -> np.ndarray:
        return polygon_area_vectors(self.vertices, self.face_vertices, self.face_offsets)

    @property
    def face_areas(self) -> np.ndarray:
        return np.linalg.norm(self.area_vectors, axis=1)

    @property
    def area(self) -> float:
        return float(self.face_areas.sum())

    def drop_degenerate_faces(self, rel_tol: float = 1e-12) -> int:
        """Remove zero-area polygons in place; return how many were removed."""
        areas = self.face_areas
        if not np.all(np.isfinite(areas)):
            raise SceneError(f"surface '{self.name}': coordinates too large (areas overflow)")
        scale = np.ptp(self.vertices, axis=0).max() if len(self.vertices) else 0.0
        keep = areas > rel_tol * max(scale, 1e-300) ** 2
        return self.keep_faces(keep)

    def keep_faces(self, keep: np.ndarray) -> int:
        """Keep only the polygons where ``keep`` (n_faces,) bool is true; return how many went."""
        keep = np.asarray(keep, dtype=bool)
        n_drop = int((~keep).sum())
        if n_drop:
            counts = np.diff(self.face_offsets)
            corner_keep = np.repeat(keep, counts)
            self.face_vertices = self.face_vertices[corner_keep]
            if self.uv is not None:
                self.uv = self.uv[corner_keep]
            if self.normals is not None:
                self.normals = self.normals[corner_keep]
            self.face_offsets = np.concatenate([[0], np.cumsum(counts[keep])]).astype(np.int64)
        return n_drop


def first_copies(surfaces) -> list[np.ndarray]:
    """For each surface, (n_faces,) bool: false where a polygon repeats an earlier one.

    A repeat has the same corners (bit for bit, in any rotation) and the same front,
    earlier in the same surface (real files have them: CornellBox-Original's block
    "bottoms" index a side face again). Two coincident patches facing the same way
    are one polygon, of which a hemicube sees only one copy: gathering still lights
    both, but shooting by reciprocity (matrix-free progressive refinement) gives the
    hidden copy no light at all, so it is kept out of the scene. Copies in different
    surfaces (an object placed twice) are kept: each surface is named by the file.
    """
    # here, not at the top: geometry brings numba in, and a Scene is made without it
    from ..geometry import unique_rows

    keep = [np.ones(s.n_faces, bool) for s in surfaces]
    for si, s in enumerate(surfaces):
        cnt = np.diff(s.face_offsets)
        if len(cnt) < 2:
            continue
        # corner ids by exact position: the bits of each coordinate (-0.0 made 0.0 first)
        _, vid = unique_rows(np.ascontiguousarray(s.vertices + 0.0).view(np.int64))
        cid = vid[s.face_vertices]
        for k in np.unique(cnt):
            fk = np.flatnonzero(cnt == k)
            at = s.face_offsets[fk][:, None] + np.arange(k)       # (m, k) corner slots
            ids = np.sort(cid[at], axis=1)
            cand = _repeated_rows(ids)
            if not len(cand):
                continue
            # among the repeats, the same front: the sign of the area vector's largest component
            c = s.vertices[s.face_vertices[at[cand]]]
            av = 0.5 * np.cross(c, np.roll(c, -1, axis=1)).sum(axis=1)
            big = np.argmax(np.abs(av), axis=1)
            side = np.sign(av[np.arange(len(av)), big]).astype(np.int64)
            first, _ = unique_rows(np.column_stack([ids[cand], big, side]))
            first_copy = np.zeros(len(cand), bool)
            first_copy[first] = True
            keep[si][fk[cand[~first_copy]]] = False
    return keep


#: Odd 64-bit multipliers of a row hash (fixed: the same file gives the same answer).
_HASH = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9,
                  0xD6E8FEB86659FD93, 0xFF51AFD7ED558CCD, 0xC4CEB9FE1A85EC53,
                  0x94D049BB133111EB, 0xBF58476D1CE4E5B9], dtype=np.uint64)


def _repeated_rows(ids: np.ndarray) -> np.ndarray:
    """Sorted indices of the rows of ``ids`` (m, k) int whose hash another row shares.

    Every row that equals another is among them (and, rarely, rows whose hashes
    collide: the caller compares the candidates exactly). One sort of m hashes,
    instead of a lexicographic sort of all m rows, for files that repeat nothing.
    """
    m, k = ids.shape
    if m < 2:
        return np.zeros(0, np.int64)
    mult = np.resize(_HASH, k)
    with np.errstate(over="ignore"):
        h = (ids.astype(np.uint64) * mult).sum(axis=1, dtype=np.uint64)
        h ^= h >> np.uint64(29)
    order = np.argsort(h, kind="stable")
    hs = h[order]
    eq = hs[1:] == hs[:-1]
    if not eq.any():
        return np.zeros(0, np.int64)
    dup = np.zeros(m, bool)
    dup[order[1:][eq]] = True
    dup[order[:-1][eq]] = True
    return np.flatnonzero(dup)


def fan_triangles(surface: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Each polygon's fan from its first corner: (T, 3) corner positions into
    ``face_vertices`` (so also rows of ``uv``) and the (T,) polygon of each.

    The triangles texture coordinates are interpolated over (as in glTF, where
    every polygon is a triangle, and in OBJ renderers, which fan polygons).
    """
    counts = np.diff(surface.face_offsets)
    n_tri = counts - 2
    face = np.repeat(np.arange(surface.n_faces), n_tri)
    start = surface.face_offsets[:-1][face]
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    return np.stack([start, start + k + 1, start + k + 2], axis=1), face


def surface_mean_albedo(surface: Surface, material: Material) -> np.ndarray:
    """(3,) area-weighted mean of the material's reflectance map over the surface
    (:func:`surface_mean_map`)."""
    return surface_mean_map(surface, material.albedo_texture, material.diffuse)


def surface_mean_map(surface: Surface, tex: np.ndarray, default) -> np.ndarray:
    """(3,) area-weighted mean of the map ``tex`` (H, W, 3) over the surface;
    ``default`` for a surface without area.

    Each fan triangle (:func:`fan_triangles`) is sampled at the centroids of
    n^2 equal sub-triangles, n from its size in texels
    (:func:`radiosity.scene.texture.samples_per_side`), so the mean is the texel
    mean over the surface to within a fraction of a texel at the edges.
    """
    corners, _ = fan_triangles(surface)
    p = surface.vertices[surface.face_vertices[corners]]
    uv = surface.uv[corners]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    uv_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    n = samples_per_side(np.sqrt(uv_area * tex.shape[0] * tex.shape[1]), hi=32)
    total, weight = np.zeros(3), 0.0
    for m in np.unique(n):
        sel = np.flatnonzero(n == m)
        bary = triangle_points(int(m))
        pts = np.einsum("sk,tkd->tsd", bary, uv[sel]).reshape(-1, 2)
        samples = sample_nearest(tex, pts).reshape(len(sel), len(bary), 3).mean(axis=1)
        total += (samples * area[sel, None]).sum(axis=0)
        weight += area[sel].sum()
    return total / weight if weight > 0 else np.asarray(default, dtype=np.float64)
