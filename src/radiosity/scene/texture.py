"""Albedo textures: the colour space, the size bound and the sampling rule, once.

A texture is a diffuse-reflectance map: an ``(H, W, 3)`` float32 array of
*linear* RGB reflectance in [0, 1], row 0 at the top of the image. Files hold
sRGB-encoded 8-bit values (PNG, JPEG, glTF's ``baseColorTexture`` is sRGB by
specification, MTL ``map_Kd`` by convention); :func:`srgb_to_linear` decodes
them with the exact IEC 61966-2-1 curve, so a 50% sRGB grey (0.5 encoded) is
0.214 linear reflectance, not 0.5 (the 8-bit value 128, 0.502, is 0.216).

Texture coordinates follow OBJ: ``u`` runs left to right, ``v`` bottom to top,
the image spans [0, 1]^2 and repeats outside it (glTF's default ``REPEAT``
wrap; glTF's ``v`` runs downward and is flipped by its reader). The mean
over a region (what the solve uses) is the area-weighted mean of the texels
it covers, taken as piecewise-constant squares (:func:`sample_nearest` at
stratified points, :func:`triangle_points`); images sample bilinearly between
texel centres (:func:`sample_bilinear`), the same mean over whole texels,
without the squares' blockiness when magnified.
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError

__all__ = ["MAX_TEXTURE_PIXELS", "TextureTooLarge", "srgb_to_linear", "check_texture", "sample_bilinear", "sample_nearest",
           "triangle_points", "samples_per_side"]

#: The largest texture accepted, in pixels: 2^26 (8192 x 8192), 768 MiB as
#: float32 RGB. Far above what a diffuse map needs (the solve sees its mean per
#: element and the image one texel per pixel); a larger one is refused with one
#: line rather than allocated.
MAX_TEXTURE_PIXELS = 1 << 26


class TextureTooLarge(SceneError):
    """A texture larger than :data:`MAX_TEXTURE_PIXELS`: refused, not replaced by a colour."""


def srgb_to_linear(values) -> np.ndarray:
    """Decode sRGB-encoded values in [0, 1] to linear ones (IEC 61966-2-1), float32.

    ``c <= 0.04045``: ``c / 12.92``; otherwise ``((c + 0.055) / 1.055) ** 2.4``.
    """
    c = np.asarray(values, dtype=np.float64)
    out = np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4)
    return out.astype(np.float32)


def check_texture(texture, what: str) -> np.ndarray:
    """``texture`` as a read-only (H, W, 3) float32 array of linear reflectance in [0, 1].

    (H, W) and (H, W, 1) are grey; a fourth channel (alpha) is dropped: the
    radiosity solve has no transparency. Raises :class:`SceneError` (one line
    starting with ``what``) for any other shape, an empty or too large image
    (:data:`MAX_TEXTURE_PIXELS`), or values that are not finite or outside [0, 1].
    """
    try:
        t = np.asarray(texture, dtype=np.float32)
    except (TypeError, ValueError):
        raise SceneError(f"{what}: a texture must be an (H, W, 3) array of numbers") from None
    if t.ndim == 2:
        t = t[:, :, None]
    if t.ndim != 3 or t.shape[2] not in (1, 3, 4) or min(t.shape[:2]) < 1:
        raise SceneError(f"{what}: a texture must have shape (H, W, 3), got {np.shape(texture)}")
    if t.shape[0] * t.shape[1] > MAX_TEXTURE_PIXELS:
        raise TextureTooLarge(f"{what}: texture of {t.shape[1]}x{t.shape[0]} pixels is larger than "
                         f"the {MAX_TEXTURE_PIXELS} pixels accepted (8192 x 8192); scale it down")
    if t.shape[2] == 4:
        t = t[:, :, :3]
    elif t.shape[2] == 1:
        t = np.repeat(t, 3, axis=2)
    if not np.all(np.isfinite(t)):
        raise SceneError(f"{what}: texture values are NaN or infinite")
    if t.min() < 0 or t.max() > 1:
        raise SceneError(f"{what}: texture values must lie in [0, 1] (linear reflectance), "
                         f"got {float(t.min()):.3g}..{float(t.max()):.3g}")
    t = np.ascontiguousarray(t)
    t.setflags(write=False)
    return t


def sample_bilinear(texture: np.ndarray, uv) -> np.ndarray:
    """Bilinear samples of ``texture`` (H, W, C) at texture coordinates ``uv`` (N, 2); (N, C).

    ``u`` right, ``v`` up, [0, 1]^2 the image, repeating outside it; texel
    ``(row, col)`` has its centre at ``((col + 0.5) / W, 1 - (row + 0.5) / H)``.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    h, w = texture.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    c0 = np.mod(x0, w).astype(np.int64)
    r0 = np.mod(y0, h).astype(np.int64)
    c1, r1 = (c0 + 1) % w, (r0 + 1) % h
    top = texture[r0, c0] * (1 - fx) + texture[r0, c1] * fx
    bottom = texture[r1, c0] * (1 - fx) + texture[r1, c1] * fx
    return top * (1 - fy) + bottom * fy


def sample_nearest(texture: np.ndarray, uv) -> np.ndarray:
    """The texel (N, C) under each texture coordinate (N, 2), repeating: the
    texture as piecewise-constant squares, whose mean over a region is its
    area-weighted texel mean (the reflectance the solve uses)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    h, w = texture.shape[:2]
    col = np.mod(np.floor(uv[:, 0] * w), w).astype(np.int64)
    row = np.mod(np.floor((1.0 - uv[:, 1]) * h), h).astype(np.int64)
    return texture[row, col]


def triangle_points(n: int) -> np.ndarray:
    """Barycentric coordinates (n^2, 3) of the centroids of a triangle cut into n^2
    equal sub-triangles: stratified, equal-area sample points."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = (i + j) < n
    down = (i + j) < n - 1
    a = np.concatenate([(i[up] + 1 / 3) / n, (i[down] + 2 / 3) / n])
    b = np.concatenate([(j[up] + 1 / 3) / n, (j[down] + 2 / 3) / n])
    return np.stack([1 - a - b, a, b], axis=1)


def samples_per_side(texels: np.ndarray, lo: int = 2, hi: int = 24) -> np.ndarray:
    """Stratified samples per side of a region spanning ``texels`` texels per side:
    four per texel, within [lo, hi]. An edge between texels of contrast c that
    crosses the region moves its mean by at most about c / (2 n) from the exact
    texel mean (n the samples per side)."""
    t = np.nan_to_num(np.asarray(texels, dtype=np.float64), nan=hi, posinf=hi)
    return np.clip(np.ceil(4.0 * t), lo, hi).astype(np.int64)
