"""The scene model: named surfaces of planar polygons, their materials, a camera.

Units are stated once here and kept everywhere:

- lengths are in scene units (the Cornell box is in millimetres);
- ``Material.emission`` is emitted *radiance* L_e (W sr^-1 m^-2 per channel, as
  MTL ``Ke`` and glTF ``emissiveFactor * emissive_strength``, like pbrt and
  Mitsuba); the radiosity equation works in radiosity B = pi L;
- ``Material.diffuse`` is the Lambertian reflectance rho in [0, 1) per RGB channel.

Surfaces are one-sided: the front is the side from which the polygon's vertices
run counter-clockwise (the OBJ and glTF convention). The back of a surface is
opaque and black: it blocks light and reflects none.

Polygons are stored struct-of-arrays, as in a CSR matrix: ``face_offsets[k]`` to
``face_offsets[k + 1]`` index ``face_vertices``, whose entries index
``vertices``. A Cornell box wall is one 4-gon; an OBJ object is many triangles.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError
from .lights import LIGHT_KINDS, DirectionalLight, PointLight, SpotLight

__all__ = ["Material", "Surface", "Camera", "Scene", "polygon_area_vectors", "check_scale",
           "MIN_EXTENT", "MAX_EXTENT"]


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
        Diffuse reflectance rho per RGB channel, each in [0, 1).
    emission : (3,) array_like
        Emitted radiance L_e per RGB channel, >= 0.
    specular : (3,) array_like
        Specular reflectance (MTL ``Ks``), used only by the specular render pass.
    shininess : float
        Phong exponent (MTL ``Ns``).
    illum : int or None
        MTL illumination model, kept as read.
    """

    name: str
    diffuse: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))
    emission: np.ndarray = field(default_factory=lambda: np.zeros(3))
    specular: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shininess: float = 0.0
    illum: int | None = None

    def __post_init__(self):
        d = _rgb(self.diffuse, f"material '{self.name}': diffuse reflectance")
        e = _rgb(self.emission, f"material '{self.name}': emission")
        s = _rgb(self.specular, f"material '{self.name}': specular reflectance")
        if np.any(d < 0) or np.any(d >= 1):
            raise SceneError(
                f"material '{self.name}': diffuse reflectance {d.tolist()} must lie in [0, 1) "
                "(a reflectance of 1 or more makes the radiosity equation diverge)"
            )
        if np.any(e < 0):
            raise SceneError(f"material '{self.name}': emission {e.tolist()} is negative")
        if np.any(s < 0) or np.any(s > 1):
            # Kd + Ks >= 1 is common in exported MTL files; the radiosity solve
            # only sees Kd, so only the specular value itself is checked here
            raise SceneError(f"material '{self.name}': specular reflectance {s.tolist()} "
                             "must lie in [0, 1]")
        shin = float(self.shininess)
        if not np.isfinite(shin) or shin < 0:
            raise SceneError(f"material '{self.name}': shininess {self.shininess} must be >= 0")
        for attr, val in (("diffuse", d), ("emission", e), ("specular", s)):
            val.setflags(write=False)
            object.__setattr__(self, attr, val)
        object.__setattr__(self, "shininess", shin)

    @property
    def is_emitter(self) -> bool:
        return bool(np.any(self.emission > 0))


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
    """

    name: str
    material: str
    vertices: np.ndarray
    face_vertices: np.ndarray
    face_offsets: np.ndarray

    def __post_init__(self):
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

    @classmethod
    def from_polygons(cls, name: str, material: str, polygons) -> "Surface":
        """Build a surface from a list of (n_k, 3) vertex arrays, one per polygon."""
        polys = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in polygons]
        counts = [len(p) for p in polys]
        verts = np.concatenate(polys) if polys else np.zeros((0, 3))
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(name, material, verts, np.arange(len(verts)), offsets)

    @classmethod
    def from_triangles(cls, name: str, material: str, vertices, triangles) -> "Surface":
        tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        return cls(name, material, vertices, tri.reshape(-1),
                   np.arange(0, 3 * len(tri) + 1, 3))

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
        n_drop = int((~keep).sum())
        if n_drop:
            starts, ends = self.face_offsets[:-1][keep], self.face_offsets[1:][keep]
            idx = [self.face_vertices[s:e] for s, e in zip(starts, ends)]
            self.face_vertices = np.concatenate(idx) if idx else np.zeros(0, np.int64)
            self.face_offsets = np.concatenate([[0], np.cumsum(ends - starts)]).astype(np.int64)
        return n_drop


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
        Every material a surface names: diffuse reflectance in [0, 1),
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
    lights : tuple of PointLight, SpotLight or DirectionalLight
        Lights that are not polygons (:mod:`radiosity.lights`): intensity
        W sr^-1, irradiance W m^-2; a scene lit by them alone needs no
        emissive material.
    exposure : float, optional
        Stops the scene is meant to be shown at in display images, when the
        run gives none; None: automatic exposure. The built-in scenes say 0
        (their emission was chosen for it).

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
    lights: tuple[PointLight | SpotLight | DirectionalLight, ...] = ()
    exposure: float | None = None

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
        self.surfaces = [s for s in self.surfaces if s.n_faces > 0]
        if not self.surfaces:
            raise SceneError("the scene is empty: it has no faces with area")
        names = [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise SceneError("surface names must be unique")
        self.check_lights()

    def check_lights(self) -> None:
        """Refuse (SceneError) anything in ``lights`` that is not a light; make it a tuple."""
        try:
            self.lights = tuple(self.lights)
        except TypeError:
            raise SceneError(f"scene lights must be a sequence of lights, got "
                             f"{type(self.lights).__name__}") from None
        for light in self.lights:
            if not isinstance(light, LIGHT_KINDS):
                raise SceneError(f"a scene light must be a PointLight, SpotLight or "
                                 f"DirectionalLight, got {type(light).__name__}")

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
        radiance (S, 3), W sr^-1 m^-2 (the materials' ``diffuse`` and ``emission``)."""
        mats = [self.materials[s.material] for s in self.surfaces]
        return (np.array([m.diffuse for m in mats], dtype=np.float64).reshape(-1, 3),
                np.array([m.emission for m in mats], dtype=np.float64).reshape(-1, 3))
