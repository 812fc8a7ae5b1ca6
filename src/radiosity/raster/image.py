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
    if fmt != "png":
        return write_pixels(path, radiance_image)
    if tonemap not in TONEMAPS:
        raise RadiosityError(f"unknown tone mapping '{tonemap}' (use {', '.join(TONEMAPS)})")
    exposure = check_exposure(exposure)
    return write_pixels(path, to_srgb8(_as_radiance(radiance_image), exposure, tonemap))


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


def _as_radiance(image) -> np.ndarray:
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 1:
        raise RadiosityError(f"image must have shape (H, W, 3), got {np.shape(image)}")
    if not np.all(np.isfinite(img)):
        raise RadiosityError("image holds NaN or infinite values; nothing written")
    return img
