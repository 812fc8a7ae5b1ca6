"""Tone curves, the sRGB transfer function and dithered quantization."""

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.raster.tonemap import (bayer_matrix, quantize, srgb_decode, srgb_encode,
                                      to_srgb8, tonemap)


def test_srgb_known_values():
    x = np.array([0.0, 0.0031308, 0.18, 0.5, 1.0])
    want = [0.0, 0.0031308 * 12.92, 0.4613561295, 0.7353569831, 1.0]
    assert np.allclose(srgb_encode(x), want, atol=1e-9)
    # The two pieces meet at the break point (continuous to 1e-7).
    lo = 12.92 * 0.0031308
    hi = 1.055 * 0.0031308 ** (1 / 2.4) - 0.055
    assert abs(lo - hi) < 1e-7
    assert srgb_encode(0.001) == pytest.approx(0.01292)          # linear toe
    v = np.linspace(0, 1, 1001)
    assert np.allclose(srgb_decode(srgb_encode(v)), v, atol=1e-12)
    assert np.all(np.diff(srgb_encode(v)) > 0)


def test_exposure_and_curves():
    img = np.array([[[0.25, 1.0, 4.0]]])
    assert np.allclose(tonemap(img, 1.0, "clamp"), [[[0.5, 1.0, 1.0]]])
    assert np.allclose(tonemap(img, -2.0, "clamp"), [[[0.0625, 0.25, 1.0]]])
    assert np.allclose(tonemap(img, 0.0, "reinhard"), [[[0.2, 0.5, 0.8]]])
    x = np.geomspace(1e-4, 1e4, 200)
    grey = np.repeat(x[None, :, None], 3, axis=2)
    aces = tonemap(grey, 0.0, "aces")[0, :, 0]
    assert np.all(np.diff(aces) >= 0) and aces[0] < 1e-3 and aces[-1] == 1.0
    assert 0.1 < tonemap(np.full((1, 1, 3), 0.18), 0.0, "aces")[0, 0, 0] < 0.3
    assert tonemap(np.array([[[np.nan, -1.0, np.inf]]]), 0.0, "reinhard").tolist() \
        == [[[0.0, 0.0, 1.0]]]
    with pytest.raises(RadiosityError, match="unknown tone mapping"):
        tonemap(img, 0.0, "filmic")


def test_quantize_endpoints_and_mean():
    assert quantize(np.zeros((8, 8, 3))).max() == 0
    assert quantize(np.ones((8, 8, 3))).min() == 255
    assert quantize(np.ones((4, 4)), dither="random").min() == 255
    assert quantize(np.array([[0.5]]), dither="none")[0, 0] == 128
    flat = np.full((64, 64, 3), 100.3 / 255)
    for mode in ("ordered", "random"):
        q = quantize(flat, dither=mode).astype(float)
        assert set(np.unique(q)) == {100.0, 101.0}
        assert q.mean() == pytest.approx(100.3, abs=0.02)
    b = bayer_matrix(8)
    assert sorted(((b * 64) - 0.5).ravel().astype(int)) == list(range(64))


def test_random_dither_is_seeded():
    img = np.random.default_rng(3).random((16, 16, 3))
    assert np.array_equal(quantize(img, dither="random", seed=5),
                          quantize(img, dither="random", seed=5))
    assert not np.array_equal(quantize(img, dither="random", seed=5),
                              quantize(img, dither="random", seed=6))
    assert np.array_equal(quantize(img), quantize(img))            # ordered: deterministic


def test_to_srgb8_chain():
    img = np.array([[[0.0, 0.5, 1.0], [2.0, 0.18, 0.0031308]]])
    out = to_srgb8(img, dither="none")
    assert out.dtype == np.uint8
    assert out.tolist() == [[[0, 188, 255], [255, 118, 10]]]
