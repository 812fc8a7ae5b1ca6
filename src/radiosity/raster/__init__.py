"""Images: pinhole projection, z-buffered rasterization, tone mapping.

:func:`render_image` draws cells with per-vertex (Gouraud) or per-cell (flat)
values and returns a linear float32 image of whatever was passed, in this
project radiance L = B / pi. :func:`tonemap` and :func:`to_srgb8` turn it into
display values; :mod:`radiosity.io.images` writes files.
"""

from .camera import Projection, project
from .rasterize import render_image, sample_offsets
from .tonemap import TONEMAPS, quantize, srgb_decode, srgb_encode, to_srgb8, tonemap

__all__ = ["Projection", "project", "render_image", "sample_offsets", "tonemap",
           "TONEMAPS", "srgb_encode", "srgb_decode", "quantize", "to_srgb8"]
