"""``method="hierarchical"`` with point, spot and directional lights: the direct light at the
hierarchy's elements, in the gather, the tolerance and the refinement."""

import dataclasses
import json
import math

import numpy as np
import pytest

import radiosity
from radiosity.lights import DirectionalLight, PointLight
from radiosity.pipeline.runner import Settings, solve_scene
from radiosity.scene import Camera, Material, Scene, Surface




RHO, INTENSITY = 0.6, 2.0
OFF_CENTRE = (0.3, 0.7, 0.4)        # no symmetry between the faces


@pytest.fixture(scope="module")
def box(closed_box):
    sc = closed_box(RHO, PointLight(OFF_CENTRE, INTENSITY))
    return solve_scene(sc, Settings(method="hierarchical", epsilon=1e-3, tol=1e-8))


def test_point_light_in_a_closed_box_matches_the_exact_method_per_surface(box, closed_box):
    sc = closed_box(RHO, PointLight(OFF_CENTRE, INTENSITY))
    exact = solve_scene(sc, Settings(patches=150, method="exact", tol=1e-10, element_split=2))
    ours, theirs = box.surface_radiance(), exact.surface_radiance()
    assert set(ours) == set(theirs)
    for name in ours:
        assert ours[name] == pytest.approx(theirs[name], rel=0.02), name


def test_point_light_in_a_closed_box_is_all_absorbed(box):
    m = box.mesh
    # B = rho (H + gathered): a leaf absorbs (1 - rho) / rho of its B A
    absorbed = (box.patch_radiosity * m.patch_area[:, None]).sum(axis=0) * (1 - RHO) / RHO
    assert absorbed == pytest.approx(np.full(3, 4 * math.pi * INTENSITY), rel=0.02)


def test_the_leaves_direct_light_integrates_to_the_lights_power_and_parents_are_area_means(box):
    h = box.solution.hierarchy
    leaves = h.leaves()
    # a closed box catches all of a point light's 4 pi I, and only the direct part
    direct = (h.direct[leaves] * h.area[leaves, None]).sum(axis=0)
    assert direct == pytest.approx(np.full(3, 4 * math.pi * INTENSITY), rel=0.005)
    assert box.solution.light_power == pytest.approx(np.full(3, 4 * math.pi * INTENSITY))
    inner = np.flatnonzero(h.child[:h.n] >= 0)
    c = h.child[inner][:, None] + np.arange(4)
    mean = (h.direct[c] * h.area[c][..., None]).sum(axis=1) / h.area[inner, None]
    assert np.allclose(h.direct[inner], mean, rtol=1e-12, atol=0)


def test_a_scene_lit_only_by_a_light_solves_and_no_leaf_is_black(box):
    assert not box.scene.emitters
    assert box.solution.converged
    assert np.all(box.patch_radiosity > 0)            # every face of a box sees the light


def test_sun_on_a_plane_gives_rho_e_cos_everywhere_without_splitting():
    # one plane, nothing to interreflect: B = rho E cos(theta), uniform, so the direct
    # light varies nowhere and nothing is split for it; the tolerance is the power the
    # sun delivers (its own is infinite)
    rho, e = 0.5, 3.0
    d = np.array([0.3, -1.0, 0.2])
    cos = 1.0 / np.linalg.norm(d)
    floor = Surface.from_polygons("floor", "m", [[(-2, 0, 2), (2, 0, 2), (2, 0, -2),
                                                  (-2, 0, -2)]])
    sc = Scene([floor], {"m": Material("m", diffuse=rho)}, Camera((0, 3, 3), (0, 0, 0)),
               lights=(DirectionalLight(tuple(d), e),))
    r = solve_scene(sc, Settings(method="hierarchical", epsilon=1e-4))
    assert np.allclose(r.patch_radiosity, rho * e * cos, rtol=1e-9)
    assert r.solution.direct_splits == 0
    assert r.solution.light_power == pytest.approx(np.full(3, 16 * e * cos))


# --------------------------------------------------------------------------- shadows

# the plate [-0.4, 0.4]^2 at height 1 under a light at height 3: a shadow 0.6 across, its
# edges off the lines that halving the floor makes (an edge on them would need no splits)
HALF = 0.6


@pytest.fixture(scope="module")
def shadow():
    floor = Surface.from_polygons("floor", "m", [[(-2, 0, 2), (2, 0, 2), (2, 0, -2),
                                                  (-2, 0, -2)]])
    plate = Surface.from_polygons("plate", "m", [[(-0.4, 1, 0.4), (0.4, 1, 0.4),
                                                  (0.4, 1, -0.4), (-0.4, 1, -0.4)]])
    sc = Scene([floor, plate], {"m": Material("m", diffuse=0.5)}, Camera((0, 3, 4), (0, 0, 0)),
               lights=(PointLight((0, 3, 0), 9.0),))
    r = solve_scene(sc, Settings(method="hierarchical", epsilon=1e-5))
    h = r.solution.hierarchy
    leaves = h.leaves()
    leaves = leaves[h.surface[leaves] == 0]                        # the floor's
    return h, leaves


def test_shadow_edge_of_a_point_light_is_refined_more_than_the_lit_floor(shadow):
    h, leaves = shadow
    c = h.centroid[leaves]
    cheb = np.maximum(np.abs(c[:, 0]), np.abs(c[:, 2]))    # squares around the light's foot
    near = np.abs(cheb - HALF) < 0.1
    far = cheb > HALF + 0.5
    area_near = (2 * (HALF + 0.1)) ** 2 - (2 * (HALF - 0.1)) ** 2
    area_far = 16.0 - (2 * (HALF + 0.5)) ** 2
    assert near.sum() / area_near > 4 * far.sum() / area_far
    assert np.median(h.area[leaves[near]]) < h.area[leaves[far]].min() / 4


def test_the_umbra_of_a_point_light_gets_no_direct_light(shadow):
    h, leaves = shadow
    corners = h.corners[leaves]
    inside = np.all(np.maximum(np.abs(corners[..., 0]), np.abs(corners[..., 2])) < HALF - 1e-6,
                    axis=1)
    assert inside.sum() > 0
    assert np.all(h.direct[leaves[inside]] == 0)
    lit = np.all(np.maximum(np.abs(corners[..., 0]), np.abs(corners[..., 2])) > HALF + 1e-6,
                 axis=1)
    assert np.all(h.direct[leaves[lit]] > 0)


# --------------------------------------------------------------------------- no lights

def test_a_light_that_adds_nothing_changes_no_leaf_and_no_radiosity_bit_for_bit():
    # the light path with zero light must be the no-light path exactly: same
    # tolerance, same oracle, same leaves, same radiosity to the last bit
    scene = radiosity.load("cornell-box")
    fast = dict(method="hierarchical", epsilon=1e-4, min_area=1e-5)
    plain = solve_scene(scene, Settings(**fast))
    dark = dataclasses.replace(scene, lights=(PointLight((278, 400, 280), 0.0),))
    lit = solve_scene(dark, Settings(**fast))
    a, b = plain.solution.hierarchy, lit.solution.hierarchy
    assert a.n == b.n and np.array_equal(a.corners[:a.n], b.corners[:b.n])
    assert np.array_equal(plain.solution.radiosity[:a.n], lit.solution.radiosity[:b.n])
    assert np.array_equal(plain.patch_radiosity, lit.patch_radiosity)
    assert a.direct is None and not np.any(b.direct[:b.n])


def test_cli_renders_cornell_box_with_a_light_and_a_sun_hierarchically(tmp_path):
    from typer.testing import CliRunner

    from radiosity.cli.app import app

    out, stats = tmp_path / "a.png", tmp_path / "s.json"
    r = CliRunner().invoke(app, ["render", "cornell-box", "-o", str(out), "--stats", str(stats),
                                 "--light",
                                 "point:278,400,280:1000", "--sun", "45,60:2", "--method",
                                 "hierarchical", "--epsilon", "1e-4", "--min-area", "1e-5",
                                 "--width", "32", "--height", "32", "--spp", "1", "--quiet"])
    assert r.exit_code == 0, (r.stderr, r.exception)
    assert out.stat().st_size > 0
    block = json.loads(stats.read_text())["form_factors"]["hierarchical"]
    # the point light's 4 pi I, plus what the sun delivers through the open side
    assert np.all(np.array(block["light_power"]) > 4 * math.pi * 1000)
    # each element once, 3 x 3, and the shadow edges' leaves at the minimum area once
    # more, 8 x 8
    extra = block["direct_points"] - 9 * block["elements"]
    assert extra >= 0 and extra % 64 == 0
