"""The measured Cornell box at default settings against a converged path-traced reference.

The reference (Mitsuba 3, made once by benchmarks/reference/make_cornell_reference.py and
stored beside it) gives each surface's mean outgoing radiance and the standard 256 x 256 view.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from radiosity.io import load_scene
from radiosity.pipeline.runner import Settings, run

REF = Path(__file__).resolve().parents[1] / "benchmarks" / "reference"


@pytest.fixture(scope="module")
def reference():
    meta = json.loads((REF / "cornell_reference.json").read_text())
    image = np.load(REF / "cornell_reference.npy")
    return meta, image


@pytest.fixture(scope="module")
def result():
    return run(load_scene("cornell-box"), Settings())


def relative_l1(image, ref):
    """Relative L1 with radiance clamped at 1, as the accuracy goal defines it."""
    a, b = np.minimum(image, 1.0), np.minimum(ref, 1.0)
    return float(np.abs(a - b).sum() / b.sum())


def test_reference_is_converged(reference):
    meta, image = reference
    assert image.shape == (256, 256, 3)
    for name, s in meta["surfaces"].items():
        rad, err = np.array(s["radiance"]), np.array(s["stderr"])
        assert np.all(err <= 2e-3 * np.maximum(rad, 1e-3) + 1e-6), name


@pytest.mark.slow
def test_surface_radiance_within_2_percent(reference, result):
    meta, _ = reference
    ours = result.surface_radiance()
    for name, s in meta["surfaces"].items():
        ref = np.array(s["radiance"])
        got = ours[name]
        # per channel, relative to the channel's value (tiny channels: to the surface's brightest)
        scale = np.maximum(ref, 0.1 * ref.max())
        assert np.all(np.abs(got - ref) <= 0.02 * scale), (name, got.tolist(), ref.tolist())


@pytest.mark.slow
def test_image_within_1_8_percent_l1(reference, result):
    # the direct image pass (the default, 16 direct samples per pixel): 1.58% measured
    # (64: 1.38%; the mesh pass: 2.52%)
    _, ref = reference
    assert relative_l1(result.image, ref) < 0.018


@pytest.mark.slow
def test_mesh_pass_image_within_2_8_percent_l1(reference):
    _, ref = reference
    mesh = run(load_scene("cornell-box"), Settings(image_pass="mesh"))
    assert relative_l1(mesh.image, ref) < 0.028


@pytest.fixture(scope="module")
def hierarchical():
    return run(load_scene("cornell-box"), Settings(method="hierarchical"))


@pytest.mark.slow
def test_hierarchical_defaults_surfaces_within_1_percent(reference, hierarchical):
    meta, _ = reference
    ours = hierarchical.surface_radiance()
    for name, s in meta["surfaces"].items():
        ref = np.array(s["radiance"])
        scale = np.maximum(ref, 0.1 * ref.max())
        assert np.all(np.abs(ours[name] - ref) <= 0.01 * scale), (name, ours[name].tolist(),
                                                                 ref.tolist())


@pytest.mark.slow
def test_hierarchical_defaults_image_within_2_5_percent_l1(reference, hierarchical):
    _, ref = reference
    assert relative_l1(hierarchical.image, ref) < 0.025
