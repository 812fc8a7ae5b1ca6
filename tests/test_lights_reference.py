"""Point, spot and directional lights at default settings against a path-traced reference.

The reference (Mitsuba 3, made once by benchmarks/reference/make_lights_reference.py and
stored beside it as lights_reference.json) gives each surface's mean outgoing radiance
for two scenes of the Cornell box geometry with its ceiling light switched off: one lit
by a point light and a spot light (glTF cone falloff, part of the box outside the cone),
one by the sun alone through the box's open front. The scenes are rebuilt here from the
JSON's definition by the script's own builder; Mitsuba is never imported.

The runs use the default settings with discontinuity meshing: on the uniform mesh the
floor's patches straddle the blocks' footprints and the lights' hard shadow lines, so
their mean radiosity is too low next to the blocks, whose lower faces see them most
(1 to 2.1% low at 3016 patches); the discontinuity lines remove that.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from radiosity.pipeline.runner import Settings, run

REF = Path(__file__).resolve().parents[1] / "benchmarks" / "reference" / "lights_reference.json"
META = json.loads(REF.read_text())
CASES = sorted(META["cases"])


def _reference_script():
    """The reference script as a module (numpy only at import; Mitsuba only in its run)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_lights_reference", REF.with_name(
        "make_lights_reference.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: The case's scene in our terms (base scene, material overrides, lights), as the
#: reference script built it beside Mitsuba's.
scene_from_definition = _reference_script().our_scene


def scale(ref):
    # per channel, relative to the channel's value (tiny channels: to the surface's brightest)
    return np.maximum(ref, 0.1 * ref.max())


def test_mitsuba_emitters_matched_closed_forms():
    assert META["convention_checks"]["worst_rel_diff"] < 2e-3


@pytest.mark.parametrize("case", CASES)
def test_reference_is_converged(case):
    for name, s in META["cases"][case]["surfaces"].items():
        ref, err = np.array(s["radiance"]), np.array(s["stderr"])
        assert np.all(err <= 3e-3 * scale(ref)), (name, (err / scale(ref)).tolist())


@pytest.mark.parametrize("case", CASES)
def test_surface_radiance_at_the_defaults_within_2_percent(case):
    from radiosity.meshing.shadows import auto_discontinuities

    data = META["cases"][case]
    sc = scene_from_definition(data)
    assert {s.name for s in sc.surfaces} == set(data["surfaces"])
    assert auto_discontinuities(sc)       # the defaults mesh these lights' shadow lines
    ours = run(sc, Settings()).surface_radiance()
    for name, s in data["surfaces"].items():
        ref = np.array(s["radiance"])
        assert np.all(np.abs(ours[name] - ref) <= 0.02 * scale(ref)), (name, ours[name].tolist(),
                                                                      ref.tolist())
