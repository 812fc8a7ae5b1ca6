"""Lights that are not polygons: point, spot and directional (a sun).

These are the punctual lights of glTF's ``KHR_lights_punctual``. They have no
area, so they are not surfaces: the renderer lights the elements with them
directly (:mod:`radiosity.formfactors.direct_light`) and the radiosity solve
carries their reflected light on, ``B = E + rho H_direct + rho F B``.

Units
-----
The renderer is radiometric and takes the numbers of a file as they are, with
a unit factor, as it does for emission (an emissive material's
``emissiveFactor * emissive_strength`` is read as radiance, W sr^-1 m^-2):

- a point or spot light's ``intensity`` is radiant intensity I, W sr^-1 per
  RGB channel; glTF gives candela (lm sr^-1): 1 cd is read as 1 W sr^-1;
- a directional light's ``irradiance`` is E, W m^-2 per channel, on a surface
  facing the light; glTF gives lux (lm m^-2): 1 lx is read as 1 W m^-2.

glTF's ``color`` times its ``intensity`` gives the RGB value. With lengths in
scene units, a point light of I = 1 W sr^-1 one unit above a surface gives it
an irradiance of 1 (W per square scene unit); the same scale as emission.

Geometry
--------
- Point: irradiance ``I cos(theta) / r^2`` at distance r, theta from the
  receiver's normal; it emits 4 pi I in all.
- Spot: the same, times glTF's smooth cone falloff in the angle ``a`` from
  its axis: ``t = clamp((cos a - cos outer) / (cos inner - cos outer), 0, 1)``,
  attenuation ``t^2``; 1 inside the inner cone, 0 outside the outer one.
- Directional: irradiance ``E cos(theta)``, light travelling along
  ``direction`` (a glTF light's -Z).
- ``range`` (point and spot, optional): glTF's recommended window
  ``clamp(1 - (r / range)^4, 0, 1)`` on the inverse-square law, so the light
  reaches nothing past ``range``. It is not physical (energy is lost), so it
  is off unless the file sets it; None: unlimited.

The command line's spellings (:func:`parse_light`, :func:`parse_sun`)::

    point:x,y,z:I             I one number (grey) or r,g,b, W sr^-1
    spot:x,y,z:dx,dy,dz:inner,outer:I     cone half-angles in degrees
    azimuth,elevation:E       the sun (--sun), degrees, E in W m^-2

The scene's up axis is +y (the camera default). Elevation is the sun's angle
above the horizontal x-z plane; azimuth is measured in that plane from -z
(north) towards +x (east): the direction towards the sun is
``(cos el sin az, sin el, -cos el cos az)``; the light travels opposite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError

__all__ = ["PointLight", "SpotLight", "DirectionalLight", "Light", "LIGHT_KINDS",
           "parse_light", "parse_sun", "sun_direction", "light_from_gltf", "light_power"]

def _vector(value, what: str, *, unit: bool = False) -> tuple[float, float, float]:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.size != 3 or not np.all(np.isfinite(v)):
        raise SceneError(f"{what} must be three finite numbers, got {value!r}")
    if unit:
        n = float(np.linalg.norm(v))
        if n == 0:
            raise SceneError(f"{what} must not be zero")
        v = v / n
    return tuple(float(x) for x in v)


def light_rgb(value, what: str) -> tuple[float, float, float]:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.size == 1:
        v = np.repeat(v, 3)
    if v.size != 3 or not np.all(np.isfinite(v)):
        raise SceneError(f"{what} must be one finite number or three (RGB), got {value!r}")
    if np.any(v < 0):
        raise SceneError(f"{what} must not be negative, got {v.tolist()}")
    return tuple(float(x) for x in v)


def _range(value, what: str) -> float | None:
    if value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = math.nan
    if not (math.isfinite(x) and x > 0):
        raise SceneError(f"{what} range must be a finite number > 0 or None, got {value!r}")
    return x


@dataclass(frozen=True)
class PointLight:
    """A point light radiating the same intensity in every direction.

    Parameters
    ----------
    position : (3,) float
        Scene units.
    intensity : float or (3,) float
        Radiant intensity I per RGB channel, W sr^-1, >= 0 (glTF candela,
        read with a unit factor).
    range : float, optional
        glTF's cut-off distance (scene units, > 0); None: unlimited.
    name : str
    """

    position: tuple[float, float, float]
    intensity: tuple[float, float, float]
    range: float | None = None
    name: str = "point"

    def __post_init__(self):
        object.__setattr__(self, "position", _vector(self.position, f"light '{self.name}': position"))
        object.__setattr__(self, "intensity", light_rgb(self.intensity, f"light '{self.name}': intensity"))
        object.__setattr__(self, "range", _range(self.range, f"light '{self.name}':"))


@dataclass(frozen=True)
class SpotLight:
    """A point light limited to a cone, with glTF's smooth falloff between two angles.

    Parameters
    ----------
    position : (3,) float
        Scene units.
    direction : (3,) float
        The cone's axis, the way the light shines (normalised here).
    intensity : float or (3,) float
        Radiant intensity on the axis, W sr^-1 per channel, >= 0.
    inner_deg, outer_deg : float
        Cone half-angles in degrees, ``0 <= inner < outer <= 90`` (glTF's
        ``innerConeAngle`` and ``outerConeAngle``, there in radians; glTF's
        defaults are 0 and 45 degrees).
    range : float, optional
        As :class:`PointLight`.
    name : str
    """

    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    intensity: tuple[float, float, float]
    inner_deg: float = 0.0
    outer_deg: float = 45.0
    range: float | None = None
    name: str = "spot"

    def __post_init__(self):
        who = f"light '{self.name}'"
        object.__setattr__(self, "position", _vector(self.position, f"{who}: position"))
        object.__setattr__(self, "direction", _vector(self.direction, f"{who}: direction",
                                                      unit=True))
        object.__setattr__(self, "intensity", light_rgb(self.intensity, f"{who}: intensity"))
        object.__setattr__(self, "range", _range(self.range, f"{who}:"))
        try:
            inner, outer = float(self.inner_deg), float(self.outer_deg)
        except (TypeError, ValueError):
            inner = outer = math.nan
        if not (math.isfinite(inner) and math.isfinite(outer) and 0 <= inner < outer <= 90):
            raise SceneError(f"{who}: cone angles must satisfy 0 <= inner < outer <= 90 "
                             f"degrees, got inner {self.inner_deg!r}, outer {self.outer_deg!r}")
        object.__setattr__(self, "inner_deg", inner)
        object.__setattr__(self, "outer_deg", outer)


@dataclass(frozen=True)
class DirectionalLight:
    """A light from infinitely far away, parallel rays: the sun.

    Parameters
    ----------
    direction : (3,) float
        The way the light travels (normalised here); glTF: the node's -Z.
    irradiance : float or (3,) float
        Irradiance E on a surface facing the light, W m^-2 per channel, >= 0
        (glTF lux, read with a unit factor).
    name : str
    """

    direction: tuple[float, float, float]
    irradiance: tuple[float, float, float]
    name: str = "sun"

    def __post_init__(self):
        who = f"light '{self.name}'"
        object.__setattr__(self, "direction", _vector(self.direction, f"{who}: direction",
                                                      unit=True))
        object.__setattr__(self, "irradiance", light_rgb(self.irradiance, f"{who}: irradiance"))


Light = PointLight | SpotLight | DirectionalLight
LIGHT_KINDS = (PointLight, SpotLight, DirectionalLight)


def light_power(light) -> np.ndarray:
    """(3,) radiant power a point light emits, 4 pi I, W; a spot light's, in its cone
    (the falloff integrated); a directional light has none finite: NaN."""
    if isinstance(light, PointLight):
        return 4 * np.pi * np.asarray(light.intensity)
    if isinstance(light, SpotLight):
        ci, co = math.cos(math.radians(light.inner_deg)), math.cos(math.radians(light.outer_deg))
        # inside the inner cone: 2 pi (1 - ci); the ramp t = (c - co) / (ci - co) squared,
        # integrated over c in [co, ci]: (ci - co) / 3
        return 2 * np.pi * ((1 - ci) + (ci - co) / 3) * np.asarray(light.intensity)
    return np.full(3, np.nan)


# --------------------------------------------------------------------------- text

def parse_numbers(text: str, what: str, count: tuple[int, ...]) -> list[float]:
    try:
        values = [float(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        values = []
    if len(values) not in count or not all(math.isfinite(v) for v in values):
        n = " or ".join(str(c) for c in count)
        raise SceneError(f"{what}: expected {n} comma-separated finite numbers, got '{text}'")
    return values


def parse_light(text: str):
    """A point or spot light from its command-line spelling.

    ``point:x,y,z:I`` or ``spot:x,y,z:dx,dy,dz:inner,outer:I``, ``I`` one
    number or ``r,g,b`` (W sr^-1), cone half-angles in degrees.

    Raises
    ------
    SceneError
        One line saying what is wrong (the command line makes it a usage error).
    """
    parts = str(text).strip().split(":")
    kind = parts[0].lower()
    if kind == "point" and len(parts) == 3:
        pos = parse_numbers(parts[1], "point light position", (3,))
        intensity = parse_numbers(parts[2], "point light intensity", (1, 3))
        return PointLight(pos, intensity)
    if kind == "spot" and len(parts) == 5:
        pos = parse_numbers(parts[1], "spot light position", (3,))
        direction = parse_numbers(parts[2], "spot light direction", (3,))
        inner, outer = parse_numbers(parts[3], "spot light cone angles (inner,outer degrees)", (2,))
        intensity = parse_numbers(parts[4], "spot light intensity", (1, 3))
        return SpotLight(pos, direction, intensity, inner, outer)
    raise SceneError(f"expected point:x,y,z:I or spot:x,y,z:dx,dy,dz:inner,outer:I "
                     f"(I one number or r,g,b), got '{text}'")


def sun_direction(azimuth_deg: float, elevation_deg: float) -> tuple[float, float, float]:
    """The direction sunlight travels, from the sun's azimuth and elevation in degrees.

    +y is up; elevation above the x-z plane, azimuth from -z towards +x (see the
    module notes). The light travels away from the sun, downwards for elevation > 0.
    """
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    to_sun = (math.cos(el) * math.sin(az), math.sin(el), -math.cos(el) * math.cos(az))
    return tuple(-x for x in to_sun)


def parse_sun(text: str) -> DirectionalLight:
    """A directional light from ``azimuth,elevation:E`` (degrees; E one number or r,g,b, W m^-2).

    Elevation must lie in [-90, 90], azimuth is any finite angle.
    """
    parts = str(text).strip().split(":")
    if len(parts) != 2:
        raise SceneError(f"expected azimuth,elevation:E (degrees, E one number or r,g,b), "
                         f"got '{text}'")
    az, el = parse_numbers(parts[0], "sun azimuth,elevation", (2,))
    if not -90 <= el <= 90:
        raise SceneError(f"sun elevation must lie in [-90, 90] degrees, got {el:g}")
    irradiance = parse_numbers(parts[1], "sun irradiance", (1, 3))
    return DirectionalLight(sun_direction(az, el), irradiance)


# --------------------------------------------------------------------------- glTF

def _gltf_number(obj: dict, key: str, default, what: str) -> float:
    value = obj.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(f"{what}: '{key}' must be a finite number, got {value!r}")
    return float(value)


def light_from_gltf(obj, world: np.ndarray, what: str):
    """A light from a ``KHR_lights_punctual`` entry placed by its node's world matrix.

    Parameters
    ----------
    obj : dict
        The entry of ``extensions.KHR_lights_punctual.lights``.
    world : (4, 4) float64
        The node's world transform; the light sits at its origin and points
        down its -Z (scale is ignored for the direction).
    what : str
        Names the entry in messages.

    Returns
    -------
    PointLight, SpotLight or DirectionalLight
        ``color * intensity`` per channel, candela and lux read with a unit
        factor (module notes); spot cone angles converted to degrees.

    Raises
    ------
    SceneError
        A malformed entry, one line.
    """
    if not isinstance(obj, dict):
        raise SceneError(f"{what} is not an object")
    kind = obj.get("type")
    color = obj.get("color", [1.0, 1.0, 1.0])
    if not (isinstance(color, list) and len(color) == 3
            and all(not isinstance(c, bool) and isinstance(c, (int, float)) for c in color)):
        raise SceneError(f"{what}: 'color' must be 3 numbers, got {color!r}")
    value = np.asarray(color, dtype=np.float64) * _gltf_number(obj, "intensity", 1.0, what)
    name = obj.get("name") if isinstance(obj.get("name"), str) else what
    position = world[:3, 3]
    forward = world[:3, :3] @ np.array([0.0, 0.0, -1.0])
    rng = obj.get("range")
    if rng is not None:
        rng = _gltf_number(obj, "range", None, what)
    try:
        if kind == "point":
            return PointLight(position, value, rng, name=name)
        if kind == "directional":
            return DirectionalLight(forward, value, name=name)
        if kind == "spot":
            spot = obj.get("spot", {})
            if not isinstance(spot, dict):
                raise SceneError("'spot' is not an object")
            inner = _gltf_number(spot, "innerConeAngle", 0.0, what)
            outer = _gltf_number(spot, "outerConeAngle", math.pi / 4, what)
            return SpotLight(position, forward, value, math.degrees(inner),
                             math.degrees(outer), rng, name=name)
    except SceneError as exc:
        raise SceneError(f"{what}: {exc}") from None
    raise SceneError(f"{what}: 'type' must be point, spot or directional, got {kind!r}")
