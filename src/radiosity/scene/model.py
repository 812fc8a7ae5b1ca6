"""The scene: named surfaces, their materials, a camera, lights and a sky, the length unit; the
scale check every run makes first (:func:`check_scale`)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..lights import LIGHT_KINDS, DirectionalLight, PointLight, SpotLight
from ..lights.sky import Sky
from .camera import Camera
from .material import Material
from .surface import Surface, first_copies, surface_mean_albedo, surface_mean_map

__all__ = ["Scene", "check_scale", "MIN_EXTENT", "MAX_EXTENT", "LENGTH_UNITS"]


#: Length units a scene may state, by their symbol, in metres.
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}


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
