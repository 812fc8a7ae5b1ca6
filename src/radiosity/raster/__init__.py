"""Images: pinhole projection, z-buffered rasterization, tone mapping.

:func:`render_image` draws cells with per-vertex (Gouraud) or per-cell (flat)
values and returns a linear float32 image of whatever was passed, in this
project radiance L = B / pi. :func:`tonemap` and :func:`to_srgb8` turn it into
display values; :mod:`radiosity.io.images` writes files.
"""

import importlib

# 2**64 already turns the faintest float32 radiance into white; beyond it the
# scale overflows float32 and an image would be all NaN or all black.
# Kept here, not in .tonemap, so that option checks can read it without numpy.
MAX_EXPOSURE = 64.0

# name -> submodule; imported on first use, so that the tone curves and the
# image writer can be had without compiling or loading the rasterizer
_LAZY = {"Projection": "camera", "project": "camera", "render_image": "rasterize",
         "sample_offsets": "rasterize", "tonemap": "tonemap", "TONEMAPS": "tonemap",
         "srgb_encode": "tonemap", "srgb_decode": "tonemap", "quantize": "tonemap",
         "to_srgb8": "tonemap", "write_image": "image"}

__all__ = ["MAX_EXPOSURE", *_LAZY]


def __getattr__(name: str):
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
