"""The sky: an emitter at infinity, seen through the scene's openings.

A :class:`Sky` sits in ``Scene.lights`` beside the point, spot and directional
lights of :mod:`radiosity.lights`. It is not a surface: the renderer gathers
the light it sends each element by sampling the element's hemisphere with
shadow rays (:mod:`radiosity.formfactors.sky_light`); a ray that leaves the
scene's bounds without meeting a surface sees the sky. The reflected light is
carried on by the solve as for the other lights, ``B = E + rho H + rho F B``,
and a camera ray that leaves the scene shows the sky's radiance.

Axes and units
--------------
+y is up (as :mod:`radiosity.lights` has it for the sun). theta is a
direction's angle from the zenith; only the upper hemisphere (``y > 0``) is
sky. Below the horizon is the ground: black by default, or, with a ground
reflectance ``rho_g``, a uniform radiance ``rho_g E_g / pi`` where
``E_g = E_h + E_sun sin(elevation)`` is the irradiance of an unobstructed
horizontal ground under this sky and its sun (a Lambertian ground, its own
shadows and interreflection ignored). Radiance is W sr^-1 m^-2 per RGB
channel (the scale of emission); irradiance W m^-2.

Models (``L_z`` the zenith radiance)
------------------------------------
- ``uniform``: ``L = L_z`` everywhere above the horizon;
  ``E_h = pi L_z``.
- ``overcast``: CIE standard overcast sky (Moon & Spencer 1942),
  ``L(theta) = L_z (1 + 2 cos theta) / 3``; ``E_h = 7 pi L_z / 9``.
- ``clear``: CIE clear sky (CIE 1973; ISO 15469:2004 / CIE S 011 type 12,
  "CIE standard clear sky, low atmospheric turbidity")::

      L(theta, chi) = L_z f(chi) phi(theta) / (f(Z_s) phi(0))
      phi(theta) = 1 + a exp(b / cos theta)                    gradation
      f(chi) = 1 + c (exp(d chi) - exp(d pi / 2)) + e cos^2 chi  indicatrix

  with ``a = -1, b = -0.32, c = 10, d = -3, e = 0.45``; chi the angle between
  the direction and the sun, Z_s the sun's zenith angle. (The 1973 formula
  ``(0.91 + 10 exp(-3 chi) + 0.45 cos^2 chi)(1 - exp(-0.32 / cos theta))``
  is the same: ``1 - 10 exp(-3 pi / 2) = 0.910``.) ``E_h`` has no closed
  form: it is integrated numerically (:func:`zenith_to_horizontal`).

Horizontal irradiance ``E_h`` is the integral of ``L cos theta`` over the
upper hemisphere: the diffuse irradiance an unobstructed horizontal surface
gets from the sky, the sun's beam not included. A sky is scaled by ``L_z`` or
by ``E_h`` (:meth:`Sky.uniform`, :meth:`Sky.overcast`, :meth:`Sky.clear`).

The sun
-------
``sun`` (optional) is the sun's beam, irradiance on a surface facing it,
W m^-2: it becomes a :class:`radiosity.lights.DirectionalLight` from the
sky's sun position (:meth:`Sky.sun_light`), lit with the other punctual
lights. The sun position uses the convention of :func:`radiosity.lights.sun_direction`.

Command line (:func:`parse_sky`)::

    uniform:L                 overcast:Lz             clear:az,el:Lz
    uniform:E=Eh              overcast:E=Eh           clear:az,el:E=Eh
    ... then optional :sun=E  :ground=rho  :rays=N  :az=deg,el=deg (uniform/overcast sun)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from .punctual import DirectionalLight, parse_numbers, light_rgb, sun_direction

__all__ = ["Sky", "SKY_MODELS", "DEFAULT_RAYS", "DEFAULT_MAX_RAYS",
           "CLEAR_SKY_COEFFICIENTS", "parse_sky", "zenith_to_horizontal", "relative_radiance"]

SKY_MODELS = ("uniform", "overcast", "clear")

#: Shadow rays per element for the sky (each element point gets its share;
#: with 3 x 3 points, 9 x 11^2 = 1089 are traced).
DEFAULT_RAYS = 1024
#: Sky shadow rays in one run, all elements together: above it the rays per
#: element are lowered (with a warning) so the work stays bounded.
DEFAULT_MAX_RAYS = 1 << 25

#: ISO 15469 type 12 gradation (a, b) and indicatrix (c, d, e) coefficients.
CLEAR_SKY_COEFFICIENTS = {"a": -1.0, "b": -0.32, "c": 10.0, "d": -3.0, "e": 0.45}


def _to_sun(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    return -np.asarray(sun_direction(azimuth_deg, elevation_deg))


def relative_radiance(model: str, directions, to_sun=None) -> np.ndarray:
    """Sky radiance over the zenith's, ``L / L_z``, for unit directions (N, 3); 0 below the horizon.

    Parameters
    ----------
    model : {"uniform", "overcast", "clear"}
    directions : (N, 3) array_like
        Unit vectors, +y up.
    to_sun : (3,) array_like, optional
        Unit vector towards the sun (``clear`` only).

    Returns
    -------
    (N,) float64
    """
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    mu = d[:, 1]
    up = mu > 0
    if model == "uniform":
        return up.astype(np.float64)
    if model == "overcast":
        return np.where(up, (1 + 2 * mu) / 3, 0.0)
    k = CLEAR_SKY_COEFFICIENTS
    s = np.asarray(to_sun, dtype=np.float64)
    chi = np.arccos(np.clip(d @ s, -1.0, 1.0))
    zs = math.acos(min(1.0, max(-1.0, float(s[1]))))

    def f(x):
        return 1 + k["c"] * (np.exp(k["d"] * x) - math.exp(k["d"] * math.pi / 2)) \
            + k["e"] * np.cos(x) ** 2

    # exp(b / cos theta) -> 0 at the horizon (b < 0): no division by zero there
    grad = 1 + k["a"] * np.exp(k["b"] / np.where(up, mu, 1.0))
    norm = f(zs) * (1 + k["a"] * math.exp(k["b"]))
    return np.where(up, f(chi) * grad / norm, 0.0)


@functools.lru_cache(maxsize=64)
def zenith_to_horizontal(model: str, elevation_deg: float = 90.0, n: int = 512) -> float:
    """``E_h / L_z``: the integral of ``L / L_z cos theta`` over the upper hemisphere, sr.

    ``pi`` (uniform) and ``7 pi / 9`` (overcast) in closed form; for the clear
    sky a midpoint rule in ``(u, phi)`` with ``u = cos^2 theta``, where
    ``cos theta d omega = du dphi / 2`` (n x 2n cells; the azimuth of the sun
    does not change it). n = 512 and n = 1024 agree to 3e-5 (relative), the
    sun's cusp in the indicatrix being the roughest part.
    """
    if model == "uniform":
        return math.pi
    if model == "overcast":
        return 7 * math.pi / 9
    u = (np.arange(n) + 0.5) / n
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * math.pi
    mu = np.sqrt(u)[:, None]
    st = np.sqrt(1 - u)[:, None]
    d = np.stack(np.broadcast_arrays(st * np.sin(phi), mu, -st * np.cos(phi)), axis=-1)
    l = relative_radiance(model, d.reshape(-1, 3), _to_sun(0.0, elevation_deg))
    return float(l.mean() * math.pi)       # (1/2) * area 2 pi of the (u, phi) square


def _count(value, what: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise SceneError(f"{what} must be a whole number >= {low}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Sky:
    """A sky dome at infinity (module notes); put it in ``Scene.lights``.

    Prefer the constructors :meth:`uniform`, :meth:`overcast` and
    :meth:`clear`, which also scale by horizontal irradiance.

    Parameters
    ----------
    model : {"uniform", "overcast", "clear"}
    zenith : float or (3,) float
        Zenith radiance ``L_z`` per RGB channel, W sr^-1 m^-2, >= 0 (the
        uniform sky's radiance everywhere).
    sun_azimuth_deg, sun_elevation_deg : float
        The sun's position (:func:`radiosity.lights.sun_direction`); shapes
        the clear sky and places ``sun``. Elevation in [0, 90] for the clear
        sky, [-90, 90] otherwise.
    sun : float or (3,) float, optional
        The sun's beam irradiance (on a surface facing it), W m^-2; None: no sun.
    ground : float
        Reflectance of the ground below the horizon, in [0, 1); 0: black.
    rays : int
        Sky shadow rays per element, >= 1 (shared among its sample points).
    max_rays : int
        Bound on the sky rays of one pass over the mesh; above it the rays
        per element are lowered, with a warning.
    name : str
    """

    model: str
    zenith: tuple[float, float, float]
    sun_azimuth_deg: float = 180.0
    sun_elevation_deg: float = 45.0
    sun: tuple[float, float, float] | None = None
    ground: float = 0.0
    rays: int = DEFAULT_RAYS
    max_rays: int = DEFAULT_MAX_RAYS
    name: str = "sky"

    def __post_init__(self):
        who = f"sky '{self.name}'"
        if self.model not in SKY_MODELS:
            raise SceneError(f"{who}: model must be one of {', '.join(SKY_MODELS)}, "
                             f"got {self.model!r}")
        object.__setattr__(self, "zenith", light_rgb(self.zenith, f"{who}: zenith radiance"))
        if self.sun is not None:
            object.__setattr__(self, "sun", light_rgb(self.sun, f"{who}: sun irradiance"))
        try:
            az, el, g = (float(self.sun_azimuth_deg), float(self.sun_elevation_deg),
                         float(self.ground))
        except (TypeError, ValueError):
            raise SceneError(f"{who}: sun angles and ground reflectance must be numbers") from None
        low = 0.0 if self.model == "clear" else -90.0
        if not (math.isfinite(az) and math.isfinite(el) and low <= el <= 90):
            raise SceneError(f"{who}: sun elevation must lie in [{low:g}, 90] degrees and the "
                             f"azimuth be finite, got {self.sun_azimuth_deg!r}, "
                             f"{self.sun_elevation_deg!r}")
        if not (math.isfinite(g) and 0 <= g < 1):
            raise SceneError(f"{who}: ground reflectance must lie in [0, 1), got {self.ground!r}")
        object.__setattr__(self, "sun_azimuth_deg", az)
        object.__setattr__(self, "sun_elevation_deg", el)
        object.__setattr__(self, "ground", g)
        object.__setattr__(self, "rays", _count(self.rays, f"{who}: rays", 1))
        object.__setattr__(self, "max_rays", _count(self.max_rays, f"{who}: max_rays", 1))

    # ------------------------------------------------------------ constructors
    @classmethod
    def _scaled(cls, model, zenith, irradiance, el, **kw):
        if (zenith is None) == (irradiance is None):
            raise SceneError(f"{model} sky: give the zenith radiance or the horizontal "
                             f"irradiance E_h, one of them")
        if irradiance is not None:
            e = np.asarray(light_rgb(irradiance, f"{model} sky: horizontal irradiance"))
            zenith = e / zenith_to_horizontal(model, el)
        return cls(model, zenith, sun_elevation_deg=el, **kw)

    @classmethod
    def uniform(cls, radiance=None, *, irradiance=None, **kw) -> "Sky":
        """A uniform sky of ``radiance`` L, or the one with ``E_h = pi L = irradiance``."""
        return cls._scaled("uniform", radiance, irradiance, kw.pop("sun_elevation_deg", 45.0),
                           **kw)

    @classmethod
    def overcast(cls, zenith=None, *, irradiance=None, **kw) -> "Sky":
        """The CIE overcast sky of zenith radiance ``zenith``, or of ``E_h = 7 pi L_z / 9 = irradiance``."""
        return cls._scaled("overcast", zenith, irradiance, kw.pop("sun_elevation_deg", 45.0),
                           **kw)

    @classmethod
    def clear(cls, azimuth_deg: float, elevation_deg: float, zenith=None, *, irradiance=None,
              **kw) -> "Sky":
        """The CIE clear sky with the sun at ``azimuth_deg, elevation_deg``, scaled by
        zenith radiance or horizontal irradiance (integrated numerically)."""
        try:
            el = float(elevation_deg)
        except (TypeError, ValueError):
            el = math.nan
        if not (math.isfinite(el) and 0 <= el <= 90):
            raise SceneError(f"clear sky: sun elevation must lie in [0, 90] degrees, "
                             f"got {elevation_deg!r}")
        return cls._scaled("clear", zenith, irradiance, el, sun_azimuth_deg=azimuth_deg, **kw)

    # ------------------------------------------------------------ what it is
    @property
    def to_sun(self) -> np.ndarray:
        """(3,) unit vector towards the sun."""
        return _to_sun(self.sun_azimuth_deg, self.sun_elevation_deg)

    @property
    def horizontal_irradiance(self) -> np.ndarray:
        """(3,) ``E_h``, W m^-2: the sky's diffuse irradiance on an unobstructed horizontal
        surface (without the sun's beam)."""
        return np.asarray(self.zenith) * zenith_to_horizontal(self.model, self.sun_elevation_deg)

    @property
    def ground_radiance(self) -> np.ndarray:
        """(3,) radiance of the ground below the horizon (0 unless ``ground`` > 0)."""
        e = self.horizontal_irradiance
        if self.sun is not None:
            e = e + np.asarray(self.sun) * max(0.0, math.sin(math.radians(self.sun_elevation_deg)))
        return self.ground * e / math.pi

    def relative(self, directions) -> np.ndarray:
        """(N,) ``L / L_z`` above the horizon for unit directions (N, 3), 0 below."""
        return relative_radiance(self.model, directions, self.to_sun)

    def radiance(self, directions) -> np.ndarray:
        """(N, 3) radiance seen along unit directions (N, 3): the sky, or the ground below."""
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        out = self.relative(d)[:, None] * np.asarray(self.zenith)[None, :]
        if self.ground > 0:
            out[d[:, 1] <= 0] = self.ground_radiance
        return out

    def sun_light(self) -> DirectionalLight | None:
        """The sun's beam as a directional light, or None."""
        if self.sun is None:
            return None
        return DirectionalLight(sun_direction(self.sun_azimuth_deg, self.sun_elevation_deg),
                                self.sun, name=f"{self.name} sun")


# --------------------------------------------------------------------------- text

def _extras(parts, text):
    out = {}
    for p in parts:
        key, eq, value = p.partition("=")
        key = key.strip().lower()
        if not eq or key not in ("sun", "ground", "rays", "az", "el") or key in out:
            raise SceneError(f"sky option '{p}': expected sun=E, ground=rho, rays=N, az=deg "
                             f"or el=deg (each once), in '{text}'")
        out[key] = value
    kw = {}
    if "sun" in out:
        kw["sun"] = parse_numbers(out["sun"], "sun irradiance", (1, 3))
    if "ground" in out:
        kw["ground"] = parse_numbers(out["ground"], "ground reflectance", (1,))[0]
    if "rays" in out:
        n = parse_numbers(out["rays"], "sky rays per element", (1,))[0]
        if n != int(n) or n < 1:
            raise SceneError(f"sky rays per element must be a whole number >= 1, "
                             f"got '{out['rays']}'")
        kw["rays"] = int(n)
    for key, field in (("az", "sun_azimuth_deg"), ("el", "sun_elevation_deg")):
        if key in out:
            kw[field] = parse_numbers(out[key], f"sun {key}", (1,))[0]
    return kw


def parse_sky(text: str) -> Sky:
    """A sky from its command-line spelling (module notes).

    ``uniform:L``, ``overcast:Lz``, ``clear:az,el:Lz``; the radiance one
    number or ``r,g,b`` (W sr^-1 m^-2), or ``E=Eh`` for the horizontal
    irradiance (W m^-2); then optional ``sun=E``, ``ground=rho``, ``rays=N``
    and, for the uniform and overcast skies, ``az=deg``, ``el=deg`` placing the
    sun. A clear sky's ``sun=E`` shines from its own sun position.

    Raises
    ------
    SceneError
        One line saying what is wrong (the command line makes it a usage error).
    """
    parts = str(text).strip().split(":")
    model = parts[0].strip().lower()
    usage = ("expected uniform:L, overcast:Lz or clear:azimuth,elevation:Lz (Lz or E=Eh, "
             "then optional :sun=E :ground=rho :rays=N)")
    head = 3 if model == "clear" else 2
    if model not in SKY_MODELS or len(parts) < head:
        raise SceneError(f"{usage}, got '{text}'")
    scale = parts[head - 1].strip()
    kw = _extras(parts[head:], text)
    if model == "clear" and ("sun_azimuth_deg" in kw or "sun_elevation_deg" in kw):
        raise SceneError("a clear sky's sun position is its azimuth,elevation: no az=, el=")
    if scale.lower().startswith("e="):
        value, key = parse_numbers(scale[2:], "sky horizontal irradiance E_h", (1, 3)), "irradiance"
    else:
        value, key = parse_numbers(scale, "sky zenith radiance", (1, 3)), None
    if model == "clear":
        az, el = parse_numbers(parts[1], "clear sky sun azimuth,elevation", (2,))
        return Sky.clear(az, el, **({key: value} if key else {"zenith": value}), **kw)
    make = Sky.uniform if model == "uniform" else Sky.overcast
    return make(**({key: value} if key else {("radiance" if model == "uniform" else "zenith"):
                                             value}), **kw)
