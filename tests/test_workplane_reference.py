"""The work plane of a small office room against a path-traced irradiance probe grid.

The reference (Mitsuba 3, made once by benchmarks/reference/make_workplane_reference.py
and stored beside it as workplane_reference.json) gives the irradiance at every point
of the work-plane grid, 0.8 m above the floor of a closed room lit by an emissive
ceiling panel and a point light that a screen shadows. The room is rebuilt here from
the JSON's definition; Mitsuba is never imported. Designers quote the average and the
uniformity U_o = E_min / E_avg: both must match within 2%.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from radiosity.lights import PointLight
from radiosity.studies.photometry import luminous, work_plane
from radiosity.pipeline.runner import Settings, solve_scene
from radiosity.scene import Material, Scene, Surface

REF = Path(__file__).resolve().parents[1] / "benchmarks" / "reference" / "workplane_reference.json"
META = json.loads(REF.read_text())
WP = META["work_plane"]


def room(d: dict) -> Scene:
    mats = {k: Material(k, diffuse=m["diffuse"], emission=m["emission"])
            for k, m in d["materials"].items()}
    surfs = [Surface.from_polygons(k, s["material"], s["polygons"]) for k, s in d["surfaces"].items()]
    lights = tuple(PointLight(li["position"], li["intensity"]) for li in d["lights"])
    return Scene(surfs, mats, name="workplane-room", lights=lights, units=d["units"])


def test_reference_is_converged_and_its_figures_are_its_points():
    lx, se = np.array(WP["illuminance_lx"]), np.array(WP["illuminance_stderr_lx"])
    assert np.all(se <= 3e-3 * lx)
    assert np.allclose(luminous(np.array(WP["irradiance_W_m2"])), lx)
    assert WP["average_lx"] == pytest.approx(lx.mean())
    assert WP["uniformity_min_avg"] == pytest.approx(lx.min() / lx.mean())


def _check(settings):
    wp = work_plane(solve_scene(room(META["scene"]), settings), WP["height_m"])
    assert np.allclose(wp.points, WP["points"])       # the same grid as the probes
    lx = np.array(WP["illuminance_lx"])
    assert abs(wp.average / lx.mean() - 1) <= 0.02, (wp.average, lx.mean())
    assert abs(wp.uniformity / (lx.min() / lx.mean()) - 1) <= 0.02, (wp.uniformity,
                                                                     lx.min() / lx.mean())
    # and point by point, where the mesh's constant elements carry the indirect part
    assert np.all(np.abs(wp.illuminance / lx - 1) <= 0.03)


def test_work_plane_average_and_uniformity_within_2_percent_on_a_coarse_mesh():
    _check(Settings(patches=500, discontinuities=False, resolution=128))


@pytest.mark.slow
def test_work_plane_average_and_uniformity_within_2_percent_at_the_defaults():
    _check(Settings())
