"""Image files: PNG (8-bit sRGB), OpenEXR and Radiance HDR (linear float).

This module only encodes and decodes pixels; turning radiance into display
values (exposure, tone curve, sRGB, dither) is the renderer's business
(:func:`radiosity.raster.image.write_image` writes a radiance image through
here). :func:`write_pixels` picks the format from the extension. Every write is atomic:
the file is written under a temporary name in the target directory and moved
into place with :func:`os.replace`, so a reader never sees half a file and a
failed write leaves any existing file as it was.

HDR formats (``.exr``, ``.hdr``) store float values as given (radiance, in
W sr^-1 m^-2 per channel, as the program writes them); ``.png`` stores 8-bit
sRGB-encoded values as given.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import RadiosityError
from .atomic import as_path, atomic_path

__all__ = ["write_pixels", "png_bytes", "require_openexr", "read_hdr", "read_exr",
           "encode_rgbe", "decode_rgbe", "check_image_path", "IMAGE_FORMATS", "decode_texture"]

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

def require_openexr():
    """The OpenEXR module, or the one-line error saying how to install it."""
    try:
        import OpenEXR
    except ImportError:
        raise RadiosityError("writing .exr needs the OpenEXR package "
                             "(pip install 'radiosity[exr]' or pip install openexr)") from None
    if not hasattr(OpenEXR, "File"):
        raise RadiosityError("writing .exr needs OpenEXR >= 3.3 (pip install -U openexr)")
    return OpenEXR


def _write_exr(tmp: str, rgb: np.ndarray) -> None:
    exr = require_openexr()
    header = {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    channels = {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}
    with exr.File(header, channels) as f:
        f.write(tmp)


def read_exr(path) -> np.ndarray:
    """Read the RGB channels of an OpenEXR file to float32 (H, W, 3)."""
    exr = require_openexr()
    with exr.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            px = ch["RGB"].pixels
        else:
            px = np.stack([ch[k].pixels for k in ("R", "G", "B")], axis=-1)
    return np.asarray(px, dtype=np.float32)


# --------------------------------------------------------------------------- PNG

def png_bytes(srgb8) -> bytes:
    """PNG file bytes of an 8-bit image (H, W, 3) uint8, values stored as given."""
    import io

    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(_as_srgb8(srgb8)).save(out, format="PNG")
    return out.getvalue()


def _write_png(tmp: str, srgb8: np.ndarray) -> None:
    from PIL import Image

    Image.fromarray(srgb8).save(tmp, format="PNG")


# --------------------------------------------------------------------------- textures

def decode_texture(data: bytes, what: str) -> np.ndarray:
    """An albedo texture from PNG or JPEG file bytes: (H, W, 3) float32 *linear* RGB.

    The file's 8-bit (or 16-bit) values are taken as sRGB-encoded and decoded
    (:func:`radiosity.scene.texture.srgb_to_linear`); grey and palette images become
    RGB, alpha is dropped. The size is read from the header first: an image of
    more than :data:`radiosity.scene.texture.MAX_TEXTURE_PIXELS` pixels is refused
    before it is decoded (Pillow's decompression-bomb guard as well).

    Raises
    ------
    SceneError
        One line starting with ``what``: not an image Pillow reads, or
        corrupt; :class:`radiosity.scene.texture.TextureTooLarge` for one too large.
    """
    import io
    import warnings

    from PIL import Image, UnidentifiedImageError

    from ..errors import SceneError
    from ..scene import texture

    try:
        with warnings.catch_warnings():
            # Pillow's bomb warning (between its limit and twice it) becomes the error
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as img:
                w, h = img.size
                if w * h > texture.MAX_TEXTURE_PIXELS:
                    raise texture.TextureTooLarge(
                        f"{what}: texture of {w}x{h} pixels is larger than the "
                        f"{texture.MAX_TEXTURE_PIXELS} pixels accepted (8192 x 8192); "
                        "scale it down")
                if img.format not in ("PNG", "JPEG"):
                    raise SceneError(f"{what}: a {img.format} image; textures are read from "
                                     "PNG or JPEG")
                sixteen = img.mode in ("I;16", "I;16B", "I;16L", "I")
                if sixteen:
                    arr = np.asarray(img, dtype=np.float64) / 65535.0
                else:
                    arr = np.asarray(img.convert("RGB"), dtype=np.float64) / 255.0
    except SceneError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise SceneError(f"{what}: the image declares too many pixels (a decompression "
                         "bomb?); refused") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise SceneError(f"{what}: not a PNG or JPEG image Pillow can decode ({exc})") from None
    if arr.ndim == 2:
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    return texture.srgb_to_linear(np.clip(arr, 0.0, 1.0))


# --------------------------------------------------------------------------- write

def _as_srgb8(pixels) -> np.ndarray:
    img = np.asarray(pixels)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or min(img.shape[:2]) < 1:
        raise RadiosityError(f"PNG pixels must be (H, W, 3) uint8 (display values; "
                             f"radiosity.write_image tone maps radiance), got "
                             f"{img.shape} {img.dtype}")
    return img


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


def check_image_path(path) -> tuple[Path, str]:
    """``(path, format)`` for a supported image extension, else the one-line error.

    Also checks, for ``.exr``, that OpenEXR is installed: a caller can refuse
    an output before any work.
    """
    path = as_path(path, "the image path")
    fmt = IMAGE_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise RadiosityError(f"{path}: unsupported image type '{path.suffix or '(none)'}' "
                             "(use .png, .exr or .hdr)")
    if fmt == "exr":
        require_openexr()
    return path, fmt


def write_pixels(path, pixels) -> Path:
    """Write pixels to an image file, format by extension, atomically.

    Parameters
    ----------
    path : str or Path
        ``.png`` (8-bit, ``pixels`` uint8), ``.exr`` (float32 RGB, ZIP
        compressed) or ``.hdr`` (Radiance RGBE).
    pixels : (H, W, 3) array_like
        For ``.png``: uint8 display values (already sRGB encoded). For ``.exr``
        and ``.hdr``: finite floats, linear (the program writes radiance L in
        W sr^-1 m^-2); an (H, W) array is written grey.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    RadiosityError
        Unsupported extension, missing directory, bad pixels, missing OpenEXR,
        or an OS error while writing; the existing file is then left untouched.
    """
    path, fmt = check_image_path(path)
    data = _as_srgb8(pixels) if fmt == "png" else _as_rgb(pixels)
    with atomic_path(path) as tmp:
        if fmt == "hdr":
            tmp.write_bytes(_hdr_bytes(data))
        elif fmt == "png":
            _write_png(str(tmp), data)
        else:
            _write_exr(str(tmp), data)
    return path
