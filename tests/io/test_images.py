"""Image writers: PNG, Radiance HDR, OpenEXR; atomic writes; errors."""

import os
import sys

import numpy as np
import pytest
from PIL import Image

import radiosity.io.images as images
from radiosity.errors import RadiosityError
from radiosity.io.images import decode_rgbe, encode_rgbe, read_hdr
from radiosity.raster.image import write_image


def radiance(h=7, w=11, seed=0):
    rng = np.random.default_rng(seed)
    img = rng.random((h, w, 3)).astype(np.float32) * np.float32(5.0)
    img[0, 0] = 0.0
    img[0, 1] = (1e-3, 2e-3, 1e4)                 # wide range within one pixel
    return img


def test_hdr_round_trip(tmp_path):
    img = radiance()
    p = write_image(tmp_path / "out.hdr", img)
    head = p.read_bytes()[:80]
    assert head.startswith(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n")
    assert b"\n\n-Y 7 +X 11\n" in head
    back = read_hdr(p)
    assert back.shape == img.shape and back.dtype == np.float32
    # RGBE keeps 8 mantissa bits of the largest channel of each pixel.
    tol = img.max(axis=2, keepdims=True) / 128
    assert np.all(np.abs(back - img) <= tol)
    assert np.all(back[0, 0] == 0)
    assert len(p.read_bytes()) == head.index(b"+X 11\n") + 6 + 7 * 11 * 4


def test_rgbe_known_values():
    rgbe = encode_rgbe(np.array([[1.0, 0.5, 0.25], [0.0, 0.0, 0.0], [-1.0, 3.0, 0.0]]))
    assert rgbe.tolist() == [[128, 64, 32, 129], [0, 0, 0, 0], [0, 192, 0, 130]]
    assert np.allclose(decode_rgbe(rgbe[:1]), [[1.0 + 1 / 256, 0.5 + 1 / 256, 0.25 + 1 / 256]])


def test_read_hdr_run_length_encoded(tmp_path):
    # New-style RLE scanlines, as written by Radiance and most tools.
    w, h = 8, 2
    body = b""
    for y in range(h):
        body += bytes([2, 2, 0, w])
        for v in (128, 64, 32, 129 + y):
            body += bytes([128 + w, v])                            # one run of w
    p = tmp_path / "rle.hdr"
    p.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 2 +X 8\n" + body)
    img = read_hdr(p)
    assert img.shape == (2, 8, 3)
    assert np.allclose(img[0], decode_rgbe([128, 64, 32, 129]))
    assert np.allclose(img[1], decode_rgbe([128, 64, 32, 130]))


def test_exr_round_trip(tmp_path):
    pytest.importorskip("OpenEXR")
    img = radiance()
    p = write_image(tmp_path / "out.exr", img)
    back = images.read_exr(p)
    assert back.dtype == np.float32 and np.array_equal(back, img)


def test_exr_without_openexr_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "OpenEXR", None)             # import now fails
    with pytest.raises(RadiosityError, match="OpenEXR") as err:
        write_image(tmp_path / "out.exr", radiance())
    assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_png_is_tone_mapped_srgb(tmp_path):
    img = np.zeros((8, 8, 3), np.float32)
    img[:, :4] = 1.0
    img[:, 4:] = 0.25
    p = write_image(tmp_path / "out.png", img)
    px = np.asarray(Image.open(p))
    assert px.shape == (8, 8, 3) and px.dtype == np.uint8
    assert np.all(px[:, :4] == 255)
    assert np.all(np.abs(px[:, 4:].astype(int) - 137) <= 1)      # sRGB(0.25) = 0.537
    write_image(p, img, exposure=-1.0)
    px = np.asarray(Image.open(p))
    assert np.all(np.abs(px[:, :4].astype(int) - 188) <= 1)      # sRGB(0.5) = 0.735
    write_image(p, img * 100, tonemap="reinhard")
    assert np.asarray(Image.open(p)).max() < 255                   # 100 / 101 is not white
    assert oct(os.stat(p).st_mode & 0o777) != "0o600"            # not a temp file's mode


def test_atomic_write_keeps_old_file_on_failure(tmp_path, monkeypatch):
    img = radiance()
    for name, hook in (("out.png", "_write_png"), ("out.hdr", "_hdr_bytes")):
        p = tmp_path / name
        write_image(p, img)
        old = p.read_bytes()

        def fail(tmp, *args, **kwargs):
            if isinstance(tmp, str):
                with open(tmp, "wb") as f:                         # half a file, then die
                    f.write(b"partial")
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(images, hook, fail)
        with pytest.raises(RadiosityError, match="No space left") as err:
            write_image(p, img * 2)
        monkeypatch.undo()
        assert "\n" not in str(err.value)
        assert p.read_bytes() == old
        assert sorted(q.name for q in tmp_path.iterdir()) == sorted(
            {"out.png", name})                                     # no temp file left behind


def test_errors_are_one_line(tmp_path):
    img = radiance()
    cases = [
        (tmp_path / "out.jpg", img, "unsupported image type '.jpg'"),
        (tmp_path / "out", img, "unsupported image type"),
        (tmp_path / "missing" / "out.png", img, "does not exist"),
        (tmp_path / "out.png", np.full((2, 2, 3), np.nan), "NaN"),
        (tmp_path / "out.png", np.ones((2, 2, 4)), "shape"),
    ]
    for path, data, msg in cases:
        with pytest.raises(RadiosityError, match=msg) as err:
            write_image(path, data)
        assert "\n" not in str(err.value)
    with pytest.raises(RadiosityError, match="unknown tone mapping"):
        write_image(tmp_path / "out.png", img, tonemap="filmic")
    assert list(tmp_path.iterdir()) == []
