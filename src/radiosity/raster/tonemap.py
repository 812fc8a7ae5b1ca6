"""Radiance to display values: exposure, tone curve, sRGB encoding, 8-bit dither.

The chain for an 8-bit image is::

    radiance --(x 2**exposure)--> tone curve --> linear [0, 1]
             --sRGB OETF--> encoded [0, 1] --dither + quantize--> uint8

Radiance is used as is: a white Lambertian surface with radiosity B = pi shows
radiance 1, which maps to full white with ``exposure=0`` and ``clamp``.

Automatic exposure (:func:`auto_exposure`) meters the image as a camera does:
the log-average luminance of what it shows is brought to the tone curve's
*key* (Reinhard et al. 2002), so the same scene with every emission scaled
by any factor gives the same display image.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import RadiosityError
from . import MAX_EXPOSURE

__all__ = ["tonemap", "check_exposure", "auto_exposure", "resolve_exposure", "AUTO_KEYS", "MAX_EXPOSURE", "TONEMAPS", "srgb_encode", "srgb_decode",
           "quantize", "to_srgb8", "bayer_matrix"]


def check_exposure(exposure) -> float:
    """``exposure`` in stops as a float, or the one-line error (finite, |stops| <= 64)."""
    try:
        if isinstance(exposure, (str, bytes, bool, np.bool_)):
            raise TypeError
        value = float(exposure)
    except (TypeError, ValueError):
        raise RadiosityError(f"exposure must be a number of stops, got {exposure!r}") from None
    if not (math.isfinite(value) and abs(value) <= MAX_EXPOSURE):
        raise RadiosityError(f"exposure must be a finite number of stops between "
                             f"-{MAX_EXPOSURE:g} and {MAX_EXPOSURE:g}, got {exposure}")
    return value


#: What auto exposure maps the log-average luminance to, per tone curve.
#: ``reinhard``, ``aces``: 0.18, Reinhard et al.'s (2002) key of a normal scene
#: (middle grey), for curves that roll off the highlights. ``clamp`` clips at 1
#: like a camera sensor saturating, so it takes the saturation-based exposure
#: of photography (ISO 12232 speed with the reflected-light meter constant
#: K = 12.5 and lens factor q = 0.65, Lagarde & de Rousiers 2014, "Moving
#: Frostbite to PBR"): the clip level is L_max = 78 / (q K) L_avg = 9.6 L_avg,
#: so the average sits 3.3 stops below white, where 0.18 would leave 2.5 stops
#: and clip the lit walls beside a light.
AUTO_KEYS = {"clamp": 1.0 / 9.6, "reinhard": 0.18, "aces": 0.18}
_LUMA = np.array([0.2126, 0.7152, 0.0722])     # Rec. 709 / sRGB luminance weights


def auto_exposure(image, method: str = "clamp") -> float:
    """Stops that bring the image's log-average luminance to the curve's key.

    ``log2(key / exp(mean(log Y)))`` over the pixels with luminance
    ``Y > 0`` (Reinhard et al. 2002, eq. 1; black pixels are background the
    camera missed, or unlit, and are not metered, which also keeps the
    result exactly scale invariant: ``c * image`` gives ``log2(1/c)`` stops
    less).

    Parameters
    ----------
    image : (H, W, 3) or (H, W) array_like
        Linear radiance, W m^-2 sr^-1; NaN and negative values are not metered.
    method : {"clamp", "reinhard", "aces"}
        The tone curve the exposure is for (its key: :data:`AUTO_KEYS`).

    Returns
    -------
    float
        Stops, within +-:data:`MAX_EXPOSURE`; 0 for an image with nothing lit.
    """
    if method not in AUTO_KEYS:
        raise RadiosityError(f"unknown tone mapping '{method}' (use {', '.join(AUTO_KEYS)})")
    x = np.asarray(image, dtype=np.float64)
    y = x @ _LUMA if x.ndim == 3 and x.shape[-1] == 3 else x.reshape(x.shape[:2])
    y = y[np.isfinite(y) & (y > 0)]
    if y.size == 0:
        return 0.0
    stops = math.log2(AUTO_KEYS[method]) - float(np.mean(np.log2(y)))
    return float(np.clip(stops, -MAX_EXPOSURE, MAX_EXPOSURE))


def resolve_exposure(image, exposure=None, method: str = "clamp",
                     preset: float | None = None) -> tuple[float, str]:
    """The stops a display image is written with, and where they came from.

    Parameters
    ----------
    image : (H, W, 3) array_like
        Radiance, metered when the exposure is automatic.
    exposure : float or "auto" or None
        A number: those stops (``"given"``). ``"auto"``: :func:`auto_exposure`.
        None: ``preset`` if there is one (``"the scene's"``), else automatic.
    method : str
        The tone curve.
    preset : float, optional
        The scene's own exposure (the built-in scenes': 0, what their light
        levels were chosen for).

    Returns
    -------
    stops : float
    source : {"given", "the scene's", "auto"}
    """
    if exposure is not None and not (isinstance(exposure, str) and exposure == "auto"):
        return check_exposure(exposure), "given"
    if exposure is None and preset is not None:
        return check_exposure(preset), "the scene's"
    return auto_exposure(image, method), "auto"


def _clamp(x):
    return x


def _reinhard(x):
    # Per channel x / (1 + x) (Reinhard et al. 2002, eq. 3): never clips, so
    # bright saturated colours desaturate towards white only through clamping.
    return x / (1.0 + x)


# Stephen Hill's fit of the ACES RRT + sRGB ODT ("BakingLab", 2016): sRGB-linear
# in, sRGB-linear out. The matrices fold the sRGB <-> ACES AP1 conversion and
# the RRT saturation.
_ACES_IN = np.array([[0.59719, 0.35458, 0.04823],
                     [0.07600, 0.90834, 0.01566],
                     [0.02840, 0.13383, 0.83777]])
_ACES_OUT = np.array([[1.60475, -0.53108, -0.07367],
                      [-0.10208, 1.10813, -0.00605],
                      [-0.00327, -0.07276, 1.07602]])


def _aces(x):
    if x.shape[-1] != 3:
        raise RadiosityError("the ACES tone curve needs RGB images (3 channels)")
    v = x @ _ACES_IN.T
    v = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    return v @ _ACES_OUT.T


TONEMAPS = {"clamp": _clamp, "reinhard": _reinhard, "aces": _aces}


def tonemap(image, exposure: float = 0.0, method: str = "clamp") -> np.ndarray:
    """Map radiance to linear display values in [0, 1].

    Parameters
    ----------
    image : (H, W, C) array_like
        Linear radiance, any non-negative scale. NaN counts as 0.
    exposure : float
        Stops: the image is multiplied by ``2 ** exposure`` first.
    method : {"clamp", "reinhard", "aces"}
        ``clamp`` clips at 1; ``reinhard`` is x / (1 + x) per channel; ``aces``
        is Hill's fit of the ACES filmic curve (RGB only).

    Returns
    -------
    (H, W, C) float64
        Linear (not yet sRGB-encoded) values in [0, 1].
    """
    try:
        curve = TONEMAPS[method]
    except KeyError:
        known = ", ".join(TONEMAPS)
        raise RadiosityError(f"unknown tone mapping '{method}' (use {known})") from None
    x = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0, posinf=np.inf)
    x = np.maximum(x, 0.0) * (2.0 ** float(exposure))
    with np.errstate(invalid="ignore"):
        y = curve(x)
    # inf / inf in the rational curves is white, not NaN
    y = np.where(np.isnan(y), 1.0, y)
    return np.clip(y, 0.0, 1.0)


def srgb_encode(linear) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1), exact piecewise form.

    ``12.92 x`` for x <= 0.0031308, else ``1.055 x^(1/2.4) - 0.055``. Input and
    output in [0, 1] (values outside are clipped first).
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded) -> np.ndarray:
    """Inverse of :func:`srgb_encode`: sRGB-encoded [0, 1] to linear [0, 1]."""
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


def bayer_matrix(n: int = 8) -> np.ndarray:
    """Ordered-dither thresholds, (n, n) in (0, 1), n a power of two."""
    m = np.zeros((1, 1), dtype=np.int64)
    while m.shape[0] < n:
        m = np.block([[4 * m, 4 * m + 2], [4 * m + 3, 4 * m + 1]])
    return (m + 0.5) / m.size


def quantize(encoded, bits: int = 8, dither: str = "ordered", seed: int = 0) -> np.ndarray:
    """Quantize [0, 1] values to integers, with dithering against banding.

    ``q = floor(v * (2**bits - 1) + t)`` with threshold t: 0.5 for ``none``
    (rounding), an 8 x 8 Bayer matrix tiled over the image for ``ordered``, or
    uniform noise from ``numpy.random.default_rng(seed)`` for ``random``. All
    thresholds lie in (0, 1), so 0 stays 0 and 1 stays full scale, and the
    mean of t is 1/2, so flat regions keep their average.

    Parameters
    ----------
    encoded : (H, W, ...) array_like
        Display-encoded values in [0, 1].
    bits : int
        8 gives uint8, up to 16 gives uint16.
    dither : {"ordered", "random", "none"}
    seed : int
        Seed for ``random``; the same seed gives the same image.

    Returns
    -------
    uint8 or uint16 array, same shape
    """
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    top = (1 << bits) - 1
    if dither == "none":
        t = 0.5
    elif dither == "ordered":
        b = bayer_matrix(8)
        h, w = v.shape[:2]
        t = np.tile(b, (-(-h // 8), -(-w // 8)))[:h, :w]
        t = t.reshape(t.shape + (1,) * (v.ndim - 2))
    elif dither == "random":
        t = np.random.default_rng(seed).random(v.shape)
    else:
        raise RadiosityError(f"unknown dither '{dither}' (use ordered, random or none)")
    q = np.floor(v * top + t)
    return np.clip(q, 0, top).astype(np.uint8 if bits <= 8 else np.uint16)


def to_srgb8(image, exposure: float = 0.0, method: str = "clamp",
             dither: str = "ordered", seed: int = 0) -> np.ndarray:
    """Radiance (H, W, C) to 8-bit sRGB (H, W, C) uint8: the whole display chain."""
    return quantize(srgb_encode(tonemap(image, exposure, method)), 8, dither, seed)
