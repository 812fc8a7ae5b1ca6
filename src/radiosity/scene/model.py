"""The scene model: named surfaces of planar polygons, their materials, a camera.

Units are stated once here and kept everywhere:

- lengths are in scene units (the Cornell box is in millimetres);
- ``Material.emission`` is emitted *radiance* L_e (W sr^-1 m^-2 per channel, as
  MTL ``Ke`` and glTF ``emissiveFactor * emissive_strength``, like pbrt and
  Mitsuba); the radiosity equation works in radiosity B = pi L;
- ``Material.diffuse`` is the Lambertian reflectance rho in [0, 1) per RGB channel
  (a value of 1 or more is capped at :data:`MAX_REFLECTANCE`, with a warning).

Surfaces are one-sided unless marked two-sided: the front is the side from which
the polygon's vertices run counter-clockwise (the OBJ and glTF convention). The
back of a one-sided surface is opaque and black: it blocks light and reflects
none. A two-sided surface (``Surface.two_sided``, glTF ``doubleSided``) is lit
on both sides, each with its own radiosity: before meshing,
:func:`expand_two_sided` gives it a back copy, named ``"<name> (back)"``, with
the winding reversed and moved :func:`two_sided_offset` behind the front, so
that every later stage sees two ordinary one-sided surfaces back to back.

Polygons are stored struct-of-arrays, as in a CSR matrix: ``face_offsets[k]`` to
``face_offsets[k + 1]`` index ``face_vertices``, whose entries index
``vertices``. A Cornell box wall is one 4-gon; an OBJ object is many triangles.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..lights import LIGHT_KINDS, DirectionalLight, PointLight, SpotLight
from ..lights.sky import Sky
from .texture import check_texture, sample_nearest, samples_per_side, triangle_points

__all__ = ["Material", "Surface", "Camera", "Scene", "polygon_area_vectors", "check_scale",
           "MIN_EXTENT", "MAX_EXTENT", "MAX_REFLECTANCE", "LENGTH_UNITS", "expand_two_sided",
           "two_sided_offset", "BACK_SUFFIX", "fan_triangles", "surface_mean_albedo",
           "surface_mean_map", "first_copies"]

#: The diffuse reflectance a material of reflectance 1 or more gets (glTF
#: ``baseColorFactor`` [1, 1, 1], MTL ``Kd 1 1 1``: "white"). 1 is not physical
#: (no real diffuse surface reflects all the light; white paint is 0.8-0.9,
#: Spectralon 0.99) and makes a closed scene's radiosity equation singular. At
#: 0.95 a closed room of it amplifies its light 1 / (1 - 0.95) = 20 times and
#: a Jacobi sweep shrinks the error at least 0.95 times, so the solve reaches a
#: relative change of 1e-6 within ln(1e-6) / ln(0.95) = 270 sweeps and the
#: hierarchical solve's 1e-4 within 180, inside every solver's default limit
#: (10,000 sweeps; 500 hierarchical); 0.99 would need 1,375 and 916.
MAX_REFLECTANCE = 0.95

#: Length units a scene may state, by their symbol, in metres.
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}


def _rgb(value, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.size != 3:
        raise SceneError(f"{what} must be one number or three (RGB), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{what} is not finite: {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Material:
    """A Lambertian material with optional emission and a specular part.

    Parameters
    ----------
    name : str
    diffuse : (3,) array_like
        Diffuse reflectance rho per RGB channel, each in [0, 1). Where a
        channel is 1 or more (a "white" that reflects everything, which the
        radiosity equation cannot take in a closed scene), every channel is
        capped at :data:`MAX_REFLECTANCE`, with one warning.
    emission : (3,) array_like
        Emitted radiance L_e per RGB channel, >= 0.
    specular : (3,) array_like
        Specular reflectance (MTL ``Ks``), used only by the specular render pass.
    shininess : float
        Phong exponent (MTL ``Ns``).
    illum : int or None
        MTL illumination model, kept as read.
    texture : (H, W, 3) array_like, optional
        A diffuse-reflectance map, *linear* RGB in [0, 1], row 0 at the top
        (MTL ``map_Kd``, glTF ``baseColorTexture``, decoded from sRGB by the
        readers: :func:`radiosity.scene.texture.srgb_to_linear`). The reflectance at
        texture coordinate ``uv`` is ``diffuse * texture(uv)``, capped at
        :data:`MAX_REFLECTANCE` (:attr:`albedo_texture`): ``diffuse`` is the
        factor that multiplies the map (glTF ``baseColorFactor``, MTL ``Kd``),
        in [0, 1] (a factor of 1 is not capped: only the product is), and the
        colour a surface without texture coordinates gets. A surface of this
        material needs ``Surface.uv`` to show the map.
    emission_texture : (H, W, 3) array_like, optional
        An emission map, linear RGB in [0, 1], row 0 at the top (MTL
        ``map_Ke``, glTF ``emissiveTexture``, decoded from sRGB by the
        readers). The emitted radiance at ``uv`` is ``emission *
        emission_texture(uv)`` (:attr:`emission_map`): ``emission`` is the
        factor (glTF ``emissiveFactor`` x ``emissiveStrength``, MTL ``Ke``),
        and what a surface without texture coordinates emits. It uses the
        surface's ``uv``, as ``texture`` does.
    transmission : (3,) array_like, default 0
        Thin-pane transmittance T per RGB channel, in [0, 1]: the fraction of
        the light reaching the surface (either side) that passes straight
        through it, undeviated, Fresnel reflection at both faces folded in (MTL
        ``Tf`` under ``illum`` 4, 6, 7 or 9, or ``1 - d``; glTF
        ``KHR_materials_transmission`` times ``baseColorFactor``: see
        docs/glass.md). Shadow rays from lights and the sky cross such a
        surface attenuated by T (:meth:`radiosity.rays.RayScene.transmittance`);
        the view pass shows what lies behind it times T
        (:mod:`radiosity.raster.specular`); between patches it is an ordinary
        opaque occluder. Where ``diffuse + transmission`` exceeds 1 in a channel
        (reflected plus transmitted light more than arrives), the diffuse
        reflectance is lowered to ``1 - transmission``, with a warning.
    ior : float, default 1.5
        Index of refraction (MTL ``Ni``, glTF ``KHR_materials_ior``), in [1, 10];
        gives the Fresnel reflection of a transmitting surface in the view pass.
    """

    name: str
    diffuse: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    specular: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shininess: float = 0.0
    illum: int | None = None
    texture: np.ndarray | None = field(default=None, repr=False, compare=False)
    emission_texture: np.ndarray | None = field(default=None, repr=False, compare=False)
    transmission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ior: float = 1.5

    def __post_init__(self):
        d = _rgb(self.diffuse, f"material '{self.name}': diffuse reflectance")
        if self.texture is not None:
            tex = check_texture(self.texture, f"material '{self.name}'")
            object.__setattr__(self, "texture", tex)
            if np.any(d > 1):
                raise SceneError(f"material '{self.name}': the factor {d.tolist()} that "
                                 "multiplies its texture must lie in [0, 1]")
            # the factor multiplies the map; the product is what is capped
            albedo = np.minimum(tex * d.astype(np.float32), np.float32(MAX_REFLECTANCE))
            albedo.setflags(write=False)
            object.__setattr__(self, "_albedo", albedo)
            d = np.minimum(d, MAX_REFLECTANCE)
        e = _rgb(self.emission, f"material '{self.name}': emission")
        s = _rgb(self.specular, f"material '{self.name}': specular reflectance")
        if np.any(d < 0):
            raise SceneError(
                f"material '{self.name}': diffuse reflectance {d.tolist()} is negative "
                "(it must lie in [0, 1))"
            )
        if np.any(d >= 1):
            # clamping every channel (not only those >= 1) keeps their order
            capped = np.minimum(d, MAX_REFLECTANCE)
            warnings.warn(f"material '{self.name}': diffuse reflectance {d.tolist()} is 1 or "
                          f"more (no diffuse surface reflects all the light): capped at "
                          f"{capped.tolist()}, so that the radiosity equation converges",
                          stacklevel=3)
            d = capped
        if np.any(e < 0):
            raise SceneError(f"material '{self.name}': emission {e.tolist()} is negative")
        if np.any(s < 0) or np.any(s > 1):
            # Kd + Ks >= 1 is common in exported MTL files; the radiosity solve
            # only sees Kd, so only the specular value itself is checked here
            raise SceneError(f"material '{self.name}': specular reflectance {s.tolist()} "
                             "must lie in [0, 1]")
        t = _rgb(self.transmission, f"material '{self.name}': transmission")
        if np.any(t < 0) or np.any(t > 1):
            raise SceneError(f"material '{self.name}': transmission {t.tolist()} must lie in "
                             "[0, 1]")
        if np.any(d + t > 1):
            # transmitted plus reflected light would exceed what arrives: keep the
            # light the pane passes (what glass is for), lower its reflectance
            lowered = np.minimum(d, 1.0 - t)
            warnings.warn(f"material '{self.name}': diffuse reflectance {d.tolist()} plus "
                          f"transmission {t.tolist()} exceeds 1: reflectance lowered to "
                          f"{lowered.tolist()}", stacklevel=3)
            d = lowered
        try:
            ior = float(self.ior)
        except (TypeError, ValueError):
            raise SceneError(f"material '{self.name}': index of refraction {self.ior!r} is "
                             "not a number") from None
        if not (1.0 <= ior <= 10.0):
            raise SceneError(f"material '{self.name}': index of refraction {self.ior} must "
                             "lie in [1, 10]")
        object.__setattr__(self, "ior", ior)
        shin = float(self.shininess)
        if not np.isfinite(shin) or shin < 0:
            raise SceneError(f"material '{self.name}': shininess {self.shininess} must be >= 0")
        for attr, val in (("diffuse", d), ("emission", e), ("specular", s),
                          ("transmission", t)):
            val.setflags(write=False)
            object.__setattr__(self, attr, val)
        object.__setattr__(self, "shininess", shin)
        if self.emission_texture is not None:
            etex = check_texture(self.emission_texture, f"material '{self.name}': emission")
            object.__setattr__(self, "emission_texture", etex)
            # radiance is not capped: only the reflectance has a physical bound
            emap = np.ascontiguousarray(etex * e.astype(np.float32))
            emap.setflags(write=False)
            object.__setattr__(self, "_emission_map", emap)

    @property
    def is_emitter(self) -> bool:
        return bool(np.any(self.emission > 0))

    @property
    def is_transmitting(self) -> bool:
        """Whether any channel of ``transmission`` is above 0 (glass)."""
        return bool(np.any(self.transmission > 0))

    @property
    def albedo_texture(self) -> np.ndarray | None:
        """(H, W, 3) float32 reflectance map ``min(diffuse * texture, MAX_REFLECTANCE)``,
        or None without a texture."""
        return getattr(self, "_albedo", None)

    @property
    def emission_map(self) -> np.ndarray | None:
        """(H, W, 3) float32 emitted-radiance map ``emission * emission_texture``,
        W sr^-1 m^-2, or None without an emission texture."""
        return getattr(self, "_emission_map", None)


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


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: right-handed look-at, scene up is image up.

    Parameters
    ----------
    position, look_at : (3,) float
        Eye and target points, scene units; they must differ.
    up : (3,) float
        The direction that appears upward in the image; not parallel to
        ``look_at - position`` (nor zero).
    fov : float
        Vertical field of view, degrees, in (0, 180).
    width, height : int
        Image size in pixels, >= 1.

    Raises
    ------
    SceneError
        One line naming the bad parameter.
    """

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 256
    height: int = 256

    def __post_init__(self):
        for name in ("position", "look_at", "up"):
            try:
                v = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                v = np.zeros(0)
            if v.size != 3 or not np.all(np.isfinite(v)):
                raise SceneError(f"camera {name} must be three finite numbers")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        if isinstance(self.fov, (str, bytes, bool, np.bool_)) or \
                not isinstance(self.fov, (int, float, np.integer, np.floating)):
            raise SceneError(f"camera field of view must be a number of degrees, "
                             f"got {type(self.fov).__name__}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise SceneError(f"image {name} must be a whole number of pixels, "
                                 f"got {value!r}")
        if not (0 < self.fov < 180):
            raise SceneError(f"camera field of view {self.fov} must lie in (0, 180) degrees")
        if self.width < 1 or self.height < 1:
            raise SceneError("image width and height must be positive")
        fwd = np.subtract(self.look_at, self.position)
        if np.linalg.norm(fwd) == 0:
            raise SceneError("camera position and look-at point coincide")
        if np.linalg.norm(np.cross(fwd, self.up)) <= 1e-12 * np.linalg.norm(fwd) * np.linalg.norm(self.up):
            raise SceneError("camera up vector is parallel to the view direction")

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors in world space."""
        f = np.subtract(self.look_at, self.position).astype(np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        return r, u, f


# a scene's extent (largest bounding-box side) and its farthest coordinate must
# lie in this range. Measured on the Cornell box scaled by 10^k: meshing, the
# hemicube and the solve give the same solution from 1e-60 to 1e60 (they work
# relative to the extent), but the ray tracer (Embree: the specular pass,
# discontinuity meshing, the back-face check) holds coordinates in float32,
# whose normal numbers span 1.2e-38..3.4e38, and offsets rays by 1e-5 of the
# extent: 1e-30..1e30 keeps both well inside
MIN_EXTENT, MAX_EXTENT = 1e-30, 1e30


def check_scale(scene: "Scene") -> None:
    """Refuse a scene whose size the stages cannot represent, with the range that works."""
    lo, hi = scene.bounds
    extent = float(np.max(np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)))
    far = float(np.max(np.abs(np.concatenate([lo, hi]))))
    if not (np.isfinite(extent) and np.isfinite(far)) or extent > MAX_EXTENT \
            or far > MAX_EXTENT or 0 < extent < MIN_EXTENT:
        raise SceneError(f"the scene's scale is out of range: it spans {extent:.3g} units "
                             f"(farthest coordinate {far:.3g}); scenes from {MIN_EXTENT:g} to "
                             f"{MAX_EXTENT:g} units across work: rescale the file")


@dataclass
class Scene:
    """Named surfaces, the materials they use, and an optional camera.

    Parameters
    ----------
    surfaces : list of Surface
        Planar polygons (scene units), counter-clockwise seen from their lit
        front; zero-area faces are dropped with one warning.
    materials : dict of str to Material
        Every material a surface names: diffuse reflectance in [0, 1)
        (:data:`MAX_REFLECTANCE` where it was 1 or more),
        emission as radiance (W sr^-1 m^-2 per RGB channel).
    camera : Camera, optional
        The file's camera; None: the pipeline frames the scene's bounds.
    name : str
        Shown in statistics and messages.
    source_files : tuple of Path
        The files the scene was read from, resolved: the scene file and every
        file it refers to (buffers, images, MTL libraries); set by
        :func:`radiosity.io.load_scene`, empty for a built-in or hand-made
        scene. No output may overwrite one of them.
    lights : tuple of PointLight, SpotLight, DirectionalLight or Sky
        Lights that are not polygons (:mod:`radiosity.lights`): intensity
        W sr^-1, irradiance W m^-2; a scene lit by them alone needs no
        emissive material. At most one :class:`radiosity.lights.sky.Sky`
        (:mod:`radiosity.lights.sky`), seen through the scene's openings.
    exposure : float, optional
        Stops the scene is meant to be shown at in display images, when the
        run gives none; None: automatic exposure. The built-in scenes say 0
        (their emission was chosen for it).
    units : str, optional
        The length unit, where the scene states one (:data:`LENGTH_UNITS`):
        ``"m"`` for glTF (metres by specification) and the procedural rooms,
        ``"mm"`` for the Cornell box; None for OBJ, which has no notion of
        units. Photometric outputs (lux, cd/m^2: :mod:`radiosity.studies.photometry`)
        need ``"m"``.

    Raises
    ------
    SceneError
        A surface names a material that is not given.
    """

    surfaces: list[Surface]
    materials: dict[str, Material]
    camera: Camera | None = None
    name: str = "scene"
    source_files: tuple[Path, ...] = ()
    lights: tuple[PointLight | SpotLight | DirectionalLight | Sky, ...] = ()
    exposure: float | None = None
    units: str | None = None

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check the scene can be lit; drop zero-area faces with one warning."""
        if self.surfaces:
            check_scale(self)       # before areas are computed: they would overflow
        dropped = 0
        for s in self.surfaces:
            if s.material not in self.materials:
                raise SceneError(f"surface '{s.name}' uses unknown material '{s.material}'")
            dropped += s.drop_degenerate_faces()
        if dropped:
            warnings.warn(f"dropped {dropped} zero-area face{'s' if dropped != 1 else ''}",
                          stacklevel=3)
        copies = sum(s.keep_faces(k) for s, k in zip(self.surfaces, first_copies(self.surfaces)))
        if copies:
            warnings.warn(f"dropped {copies} face{'s that repeat' if copies != 1 else ' that repeats'} "
                          "an earlier face of its surface (same corners, same front)", stacklevel=3)
        self.surfaces = [s for s in self.surfaces if s.n_faces > 0]
        if not self.surfaces:
            raise SceneError("the scene is empty: it has no faces with area")
        names = [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise SceneError("surface names must be unique")
        self.check_lights()
        if self.units is not None and self.units not in LENGTH_UNITS:
            raise SceneError(f"unknown length unit {self.units!r} (use one of "
                             f"{', '.join(LENGTH_UNITS)}, or None)")

    def check_lights(self) -> None:
        """Refuse (SceneError) anything in ``lights`` that is not a light; make it a tuple."""
        try:
            self.lights = tuple(self.lights)
        except TypeError:
            raise SceneError(f"scene lights must be a sequence of lights, got "
                             f"{type(self.lights).__name__}") from None
        for light in self.lights:
            if not isinstance(light, (*LIGHT_KINDS, Sky)):
                raise SceneError(f"a scene light must be a PointLight, SpotLight, "
                                 f"DirectionalLight or Sky, got {type(light).__name__}")
        if sum(isinstance(light, Sky) for light in self.lights) > 1:
            raise SceneError("a scene has one sky at most")

    @property
    def sky(self) -> Sky | None:
        """The :class:`radiosity.lights.sky.Sky` among ``lights``, or None."""
        return next((light for light in self.lights if isinstance(light, Sky)), None)

    @property
    def emitters(self) -> list[Surface]:
        return [s for s in self.surfaces if self.materials[s.material].is_emitter]

    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        allv = np.concatenate([s.vertices for s in self.surfaces])
        return allv.min(axis=0), allv.max(axis=0)

    @property
    def total_area(self) -> float:
        return sum(s.area for s in self.surfaces)

    def surface_optics(self) -> tuple[np.ndarray, np.ndarray]:
        """Per surface, in ``surfaces`` order: diffuse reflectance (S, 3) and emitted
        radiance (S, 3), W sr^-1 m^-2 (the materials' ``diffuse`` and ``emission``;
        a textured surface's reflectance is its map's mean over its area,
        :func:`surface_mean_albedo`)."""
        mats = [self.materials[s.material] for s in self.surfaces]
        rho = np.array([m.diffuse for m in mats], dtype=np.float64).reshape(-1, 3)
        emit = np.array([m.emission for m in mats], dtype=np.float64).reshape(-1, 3)
        for k, (s, m) in enumerate(zip(self.surfaces, mats)):
            if m.albedo_texture is not None and s.uv is not None:
                rho[k] = surface_mean_albedo(s, m)
            if m.emission_map is not None and s.uv is not None:
                # the mean over the area: the surface's emitted power is its texels'
                emit[k] = surface_mean_map(s, m.emission_map, m.emission)
        return rho, emit

    def surface_transmission(self) -> np.ndarray | None:
        """(S, 3) thin-pane transmission of each surface, in ``surfaces`` order, as
        light sees it; None when no material transmits.

        The back copy of a two-sided glass surface (:func:`expand_two_sided`)
        gets 1: its front, ``two_sided_offset`` away, stands for the pane, which
        light then crosses once (:class:`radiosity.rays.RayScene`).
        """
        t = np.array([self.materials[s.material].transmission for s in self.surfaces],
                     dtype=np.float64).reshape(-1, 3)
        if not np.any(t > 0):
            return None
        for k, s in enumerate(self.surfaces):
            if s.back_of is not None and np.any(t[k] > 0):
                t[k] = 1.0
        return t

    @property
    def textured(self) -> bool:
        """Whether any surface shows a texture (has ``uv`` and a material with an
        albedo or an emission map)."""
        return any(s.uv is not None and (self.materials[s.material].albedo_texture is not None
                                         or self.materials[s.material].emission_map is not None)
                   for s in self.surfaces)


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


# --------------------------------------------------------------------------- two-sided surfaces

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
