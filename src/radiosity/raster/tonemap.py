"""Radiance to display values: exposure, tone curve, sRGB encoding, 8-bit dither.

The chain for an 8-bit image is::

    radiance --(x 2**exposure)--> tone curve --> linear [0, 1]
             --sRGB OETF--> encoded [0, 1] --dither + quantize--> uint8

Radiance is used as is: a white Lambertian surface with radiosity B = pi shows
radiance 1, which maps to full white with ``exposure=0`` and ``clamp``.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import RadiosityError
from . import MAX_EXPOSURE

__all__ = ["tonemap", "check_exposure", "MAX_EXPOSURE", "TONEMAPS", "srgb_encode", "srgb_decode",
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
