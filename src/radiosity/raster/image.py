"""Radiance images to files: display formats tone mapped, HDR formats linear.

The renderer's output is radiance L = B / pi (W sr^-1 m^-2 per channel). A
``.png`` can only hold display values, so it gets the whole display chain of
:mod:`.tonemap` (exposure, tone curve, sRGB, ordered dither); ``.exr`` and
``.hdr`` hold the radiance as computed, and exposure and tone curve do not
apply to them. The bytes are written by :mod:`radiosity.io.images`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import RadiosityError
from ..io.images import check_image_path, png_bytes, write_pixels
from .tonemap import TONEMAPS, check_exposure, to_srgb8

__all__ = ["write_image", "display_png"]

def write_image(path, radiance_image, *, exposure: float = 0.0, tonemap: str = "clamp") -> Path:
    """Write a radiance image, format by extension, atomically.

    Parameters
    ----------
    path : str or Path
        ``.png`` (tone mapped, sRGB, 8-bit, ordered dither), ``.exr`` (linear
        float32 RGB, ZIP compressed) or ``.hdr`` (Radiance RGBE, linear).
    radiance_image : (H, W, 3) or (H, W) array_like
        Radiance L in W sr^-1 m^-2 per channel, row 0 at the top.
    exposure : float
        PNG only: stops, the image is scaled by ``2 ** exposure``.
    tonemap : {"clamp", "reinhard", "aces"}
        PNG only: the tone curve, see :func:`radiosity.raster.tonemap.tonemap`.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    RadiosityError
        Unsupported extension, missing directory, bad image, missing OpenEXR,
        bad exposure or tone curve, or an OS error while writing; an existing
        file is then left untouched.
    """
    path, fmt = check_image_path(path)
    if fmt == "png":
        if not isinstance(tonemap, str) or tonemap not in TONEMAPS:
            raise RadiosityError(f"unknown tone mapping {tonemap!r} (use {', '.join(TONEMAPS)})")
        exposure = check_exposure(exposure)
    image = _as_radiance(radiance_image)
    try:
        if fmt != "png":
            return write_pixels(path, image)
        return write_pixels(path, to_srgb8(image, exposure, tonemap))
    except MemoryError:
        h, w = image.shape[:2]
        raise RadiosityError(f"{path}: out of memory writing the {w}x{h} image") from None


def display_png(radiance_image, exposure: float = 0.0) -> bytes:
    """PNG bytes of ``min(L * 2**exposure, 1)``, sRGB, 8-bit: what ``write_image`` writes.

    Parameters
    ----------
    radiance_image : (H, W, 3) array_like
        Non-negative, finite radiance.
    exposure : float
        Stops.
    """
    return png_bytes(to_srgb8(_as_radiance(radiance_image), check_exposure(exposure), "clamp"))


# the most pixels written: 2^31 (46341 x 46341), a 24 GiB float32 RGB image
MAX_IMAGE_PIXELS = 1 << 31


def _as_radiance(image) -> np.ndarray:
    """``image`` as (H, W, 3) finite float32 radiance, or the one-line error.

    (H, W) and (H, W, 1) are grey. Only real numbers (integers or floats) are
    pixels: not booleans, complex numbers, strings, objects or ragged lists.
    """
    try:
        raw = np.asarray(image)
    except (TypeError, ValueError):          # ragged nested lists
        raise RadiosityError("image must be an (H, W, 3) array of numbers, got a ragged "
                             f"{type(image).__name__}") from None
    if raw.dtype == bool or not (np.issubdtype(raw.dtype, np.integer)
                                 or np.issubdtype(raw.dtype, np.floating)):
        raise RadiosityError(f"image must be an (H, W, 3) array of real numbers, got "
                             f"{type(image).__name__} of {raw.dtype}")
    if raw.ndim == 2:
        raw = raw[:, :, None]
    if raw.ndim != 3 or raw.shape[2] not in (1, 3) or min(raw.shape[:2]) < 1:
        raise RadiosityError(f"image must have shape (H, W, 3), got {np.shape(image)}")
    if raw.shape[0] * raw.shape[1] > MAX_IMAGE_PIXELS:
        raise RadiosityError(f"image of {raw.shape[1]}x{raw.shape[0]} pixels is larger than "
                             f"the {MAX_IMAGE_PIXELS} pixels an image file may hold here")
    try:
        img = raw.astype(np.float32, copy=False)
        if img.shape[2] == 1:
            img = np.repeat(img, 3, axis=2)
        if not np.all(np.isfinite(img)):
            raise RadiosityError("image holds NaN or infinite values; nothing written")
    except MemoryError:
        raise RadiosityError(f"out of memory reading the {raw.shape[1]}x{raw.shape[0]} "
                             "image") from None
    return img
