"""Image files: PNG (tone mapped, 8-bit sRGB), OpenEXR and Radiance HDR (linear).

:func:`write_image` picks the format from the extension. Every write is atomic:
the file is written under a temporary name in the target directory and moved
into place with :func:`os.replace`, so a reader never sees half a file and a
failed write leaves any existing file as it was.

HDR formats (``.exr``, ``.hdr``) store the radiance as computed, in
W sr^-1 m^-2 per channel: exposure and tone mapping apply to ``.png`` only.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import RadiosityError
from .atomic import atomic_path

__all__ = ["write_image", "read_hdr", "read_exr", "encode_rgbe", "decode_rgbe",
           "IMAGE_FORMATS"]

IMAGE_FORMATS = {".png": "png", ".exr": "exr", ".hdr": "hdr"}


# --------------------------------------------------------------------------- RGBE

def encode_rgbe(rgb) -> np.ndarray:
    """Float RGB (..., 3) to Ward's shared-exponent RGBE bytes (..., 4) uint8.

    Negative values are stored as 0; values below 2^-128 become 0 and above
    ~1.7e38 saturate.
    """
    c = np.maximum(np.asarray(rgb, dtype=np.float64), 0.0)
    m = c.max(axis=-1)
    mant, exp = np.frexp(m)                      # m = mant * 2**exp, mant in [0.5, 1)
    ok = m >= 2.0 ** -128
    big = exp > 127
    mant = np.where(big, np.nextafter(1.0, 0.0), mant)
    exp = np.where(big, 127, exp)
    m = np.where(big, np.ldexp(mant, exp), m)
    c = np.minimum(c, m[..., None])
    scale = np.where(ok, mant * 256.0 / np.where(ok, m, 1.0), 0.0)
    out = np.zeros(c.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = np.clip(np.floor(c * scale[..., None]), 0, 255).astype(np.uint8)
    out[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    return out


def decode_rgbe(rgbe) -> np.ndarray:
    """RGBE bytes (..., 4) to float32 RGB (..., 3), centre of each quantization bin."""
    b = np.asarray(rgbe, dtype=np.uint8)
    e = b[..., 3].astype(np.int64)
    f = np.where(e > 0, np.ldexp(1.0, e - (128 + 8)), 0.0)
    return ((b[..., :3].astype(np.float64) + 0.5) * f[..., None]).astype(np.float32)


def _hdr_bytes(rgb: np.ndarray) -> bytes:
    h, w = rgb.shape[:2]
    # Flat (uncompressed) scanlines are valid: a reader sees a new-style RLE
    # line only when a line starts (2, 2, x) with x < 128, and a real pixel's
    # largest mantissa byte is >= 128, so the two never collide.
    header = (f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nSOFTWARE=radiosity\n\n-Y {h} +X {w}\n")
    return header.encode("ascii") + encode_rgbe(rgb).tobytes()


def read_hdr(path) -> np.ndarray:
    """Read a Radiance RGBE ``.hdr`` file to float32 (H, W, 3).

    Reads flat and run-length encoded (old and new style) scanlines, in the
    standard ``-Y H +X W`` orientation. XYZE files are read as if RGB.
    """
    data = Path(path).read_bytes()
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise RadiosityError(f"{path}: not a Radiance HDR file")
    end = data.find(b"\n\n")
    if end < 0:
        raise RadiosityError(f"{path}: HDR header has no end")
    nl = data.find(b"\n", end + 2)
    res = data[end + 2:nl].decode("ascii", "replace")
    match = re.fullmatch(r"-Y (\d+) \+X (\d+)", res.strip())
    if not match:
        raise RadiosityError(f"{path}: unsupported HDR resolution line '{res.strip()}'")
    h, w = int(match.group(1)), int(match.group(2))
    buf = np.frombuffer(data, dtype=np.uint8, offset=nl + 1)
    out = np.zeros((h, w, 4), dtype=np.uint8)
    pos = 0
    for y in range(h):
        if 8 <= w < 32768 and len(buf) >= pos + 4 and buf[pos] == 2 and buf[pos + 1] == 2 \
                and buf[pos + 2] < 128:
            if (int(buf[pos + 2]) << 8 | int(buf[pos + 3])) != w:
                raise RadiosityError(f"{path}: HDR scanline length mismatch")
            pos += 4
            for ch in range(4):
                x = 0
                while x < w:
                    n = int(buf[pos])
                    pos += 1
                    if n > 128:
                        n -= 128
                        out[y, x:x + n, ch] = buf[pos]
                        pos += 1
                    else:
                        out[y, x:x + n, ch] = buf[pos:pos + n]
                        pos += n
                    x += n
        else:
            x = 0
            shift = 0
            while x < w:
                px = buf[pos:pos + 4]
                pos += 4
                if len(px) < 4:
                    raise RadiosityError(f"{path}: HDR file is truncated")
                if px[0] == 1 and px[1] == 1 and px[2] == 1:     # old-style run
                    n = int(px[3]) << shift
                    out[y, x:x + n] = out[y, x - 1]
                    x += n
                    shift += 8
                else:
                    out[y, x] = px
                    x += 1
                    shift = 0
    return decode_rgbe(out)


# --------------------------------------------------------------------------- EXR

def _openexr():
    try:
        import OpenEXR
    except ImportError:
        raise RadiosityError("writing .exr needs the OpenEXR package "
                             "(pip install 'radiosity[exr]' or pip install openexr)") from None
    if not hasattr(OpenEXR, "File"):
        raise RadiosityError("writing .exr needs OpenEXR >= 3.3 (pip install -U openexr)")
    return OpenEXR


def _write_exr(tmp: str, rgb: np.ndarray) -> None:
    exr = _openexr()
    header = {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    channels = {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}
    with exr.File(header, channels) as f:
        f.write(tmp)


def read_exr(path) -> np.ndarray:
    """Read the RGB channels of an OpenEXR file to float32 (H, W, 3)."""
    exr = _openexr()
    with exr.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            px = ch["RGB"].pixels
        else:
            px = np.stack([ch[k].pixels for k in ("R", "G", "B")], axis=-1)
    return np.asarray(px, dtype=np.float32)


# --------------------------------------------------------------------------- PNG

def _write_png(tmp: str, rgb: np.ndarray, exposure: float, tonemap: str) -> None:
    from PIL import Image

    from ..raster.tonemap import to_srgb8
    Image.fromarray(to_srgb8(rgb, exposure, tonemap)).save(tmp, format="PNG")


# --------------------------------------------------------------------------- write

def _as_rgb(image) -> np.ndarray:
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in (1, 3) or img.shape[0] < 1 or img.shape[1] < 1:
        raise RadiosityError(f"image must have shape (H, W, 3), got {np.shape(image)}")
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    if not np.all(np.isfinite(img)):
        raise RadiosityError("image holds NaN or infinite values; nothing written")
    return img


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
        PNG only: the tone curve, see :func:`radiosity.raster.tonemap`.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    RadiosityError
        Unsupported extension, missing directory, bad image, missing OpenEXR,
        or an OS error while writing; the existing file is then left untouched.
    """
    path = Path(path)
    ext = path.suffix.lower()
    fmt = IMAGE_FORMATS.get(ext)
    if fmt is None:
        raise RadiosityError(f"{path}: unsupported image type '{path.suffix or '(none)'}' "
                             "(use .png, .exr or .hdr)")
    rgb = _as_rgb(radiance_image)
    if fmt == "png":
        from ..raster.tonemap import TONEMAPS
        if tonemap not in TONEMAPS:
            raise RadiosityError(f"unknown tone mapping '{tonemap}' (use {', '.join(TONEMAPS)})")
    elif fmt == "exr":
        _openexr()                                # fail before touching the disk
    with atomic_path(path) as tmp:
        if fmt == "hdr":
            tmp.write_bytes(_hdr_bytes(rgb))
        elif fmt == "png":
            _write_png(str(tmp), rgb, exposure, tonemap)
        else:
            _write_exr(str(tmp), rgb)
    return path
