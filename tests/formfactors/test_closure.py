"""Energy balance of the hierarchical solve: the source closure of its links
(radiosity.formfactors.closure) makes absorbed = emitted in closed boxes, whatever the
links' tolerance."""

import dataclasses
import math

import numpy as np
import pytest

from radiosity.formfactors.closure import deal_rays, seen_fraction, sent_fraction
from radiosity.formfactors.lambert import point_to_polygons
from radiosity.lights import DirectionalLight, PointLight
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.pipeline.runner import Settings, solve_scene
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface
from radiosity.solvers.hierarchical import solve_hierarchical

RHO = 0.6


def _absorbed(h, B):
    """(3,) W absorbed by the leaves: A (1 - rho) x irradiance, irradiance (B - E) / rho."""
    leaves = h.leaves()
    rho = h.reflectance[h.surface[leaves]]
    e = h.emission[h.surface[leaves]]
    return (h.area[leaves, None] * (1 - rho) * (B[leaves] - e) / rho).sum(axis=0)


@pytest.fixture(scope="module")
def ceiling_box(closed_box):
    sc = closed_box(RHO, None)
    mats = {**sc.materials, "e": Material("e", diffuse=RHO, emission=(1 / np.pi,) * 3)}
    surfaces = [dataclasses.replace(s, material="e") if s.name == "ceiling" else s
                for s in sc.surfaces]
    return Scene(surfaces, mats, sc.camera)


def _solve(scene, **kw):
    h = build_hierarchy(scene)
    return h, solve_hierarchical(h, RayScene(*h.root_mesh()), tol=1e-8, **kw)


@pytest.mark.parametrize("epsilon", [1e-3, 1e-4])
def test_closed_box_lit_by_its_ceiling_absorbs_what_it_emits(ceiling_box, epsilon):
    h, sol = _solve(ceiling_box, epsilon=epsilon, min_area=6e-6)
    emitted = 1.0 * 1.0                       # the ceiling: radiosity 1 over area 1
    assert _absorbed(h, sol.radiosity) == pytest.approx(np.full(3, emitted), rel=1e-3)


def test_without_closure_the_same_box_gains_energy(ceiling_box):
    # what the closure corrects: the links' form factors, estimated at the receivers,
    # send the bright leaves near the emitter's edges more than all of their light
    h, sol = _solve(ceiling_box, epsilon=1e-4, min_area=6e-6, closure=False)
    assert _absorbed(h, sol.radiosity)[0] > 1.005


def test_every_leaf_of_a_closed_box_sends_exactly_what_it_sees(ceiling_box):
    h, sol = _solve(ceiling_box, epsilon=1e-4, min_area=6e-6)
    leaves = h.leaves()
    w = sent_fraction(h, sol.links)[leaves]
    # the links' own sums scatter (the closure's reason); closed, each leaf sees all
    assert w.max() - w.min() > 0.1
    assert np.allclose(sol.send[leaves] * w, 1.0, rtol=1e-12, atol=0)
    seen, glass = seen_fraction(h, leaves, RayScene(*h.root_mesh()), 16)
    assert np.all(seen == 1.0) and not glass.any()


def test_point_light_in_a_closed_box_all_absorbed_within_a_thousandth(closed_box):
    sc = closed_box(RHO, PointLight((0.3, 0.7, 0.4), 2.0))
    r = solve_scene(sc, Settings(method="hierarchical", epsilon=1e-3, tol=1e-8))
    h = r.solution.hierarchy
    assert _absorbed(h, r.solution.radiosity) == pytest.approx(
        np.full(3, 4 * math.pi * 2.0), rel=1e-3)


HOLE = np.array([[0.3, 1, 0.3], [0.7, 1, 0.3], [0.7, 1, 0.7], [0.3, 1, 0.7]])


def _skylit_room(closed_box):
    """The closed box with a 0.4 x 0.4 opening in its ceiling, the sun shining in."""
    sc = closed_box(RHO, None)
    surfaces = [s for s in sc.surfaces if s.name != "ceiling"]
    a, b = 0.3, 0.7
    polys = [[(x0, 1, z0), (x1, 1, z0), (x1, 1, z1), (x0, 1, z1)]
             for x0, x1, z0, z1 in ((0, 1, 0, a), (0, 1, b, 1), (0, a, a, b), (b, 1, a, b))]
    surfaces.append(Surface.from_polygons("ceiling", "m", polys))
    d = np.array([0.3, -1.0, 0.2])
    sun = DirectionalLight(tuple(d / np.linalg.norm(d)), 1000.0)
    return Scene(surfaces, sc.materials, sc.camera, lights=(sun,)), sun


def _balance(r, sun):
    """Absorbed, escaped through the opening (each leaf's B A times its closed-form view
    factor to it: nothing inside the box hides it), the direct light received, and the
    sun's power through the opening, W (red)."""
    h = r.solution.hierarchy
    leaves = h.leaves()
    B = r.solution.radiosity
    F = np.asarray(point_to_polygons(h.centroid[leaves], h.normal[leaves], HOLE,
                                     np.array([[0, 1, 2, 3]]))).reshape(len(leaves), -1).sum(1)
    escaped = float((h.area[leaves] * B[leaves, 0] * F).sum())
    received = float((h.area[leaves] * h.direct[leaves, 0]).sum())
    entering = 1000.0 * abs(sun.direction[1]) * 0.16
    return float(_absorbed(h, B)[0]), escaped, received, entering


def test_sun_through_a_skylight_what_the_leaves_receive_is_absorbed_or_leaves(closed_box):
    sc, sun = _skylit_room(closed_box)
    r = solve_scene(sc, Settings(method="hierarchical", epsilon=1e-4, tol=1e-8))
    absorbed, escaped, received, _ = _balance(r, sun)
    assert escaped > 0.03 * received            # the opening matters to the balance
    assert absorbed + escaped == pytest.approx(received, rel=1e-3)


@pytest.mark.slow
def test_sun_through_a_skylight_at_the_defaults_absorbed_plus_escaped_is_what_came_in(
        closed_box):
    sc, sun = _skylit_room(closed_box)
    r = solve_scene(sc, Settings(method="hierarchical", tol=1e-8))
    absorbed, escaped, received, entering = _balance(r, sun)
    assert absorbed + escaped == pytest.approx(entering, rel=1e-3)


def test_rays_are_dealt_by_power_within_their_bounds():
    n = deal_rays(np.array([0.0, 1.0, 1.0, 1e6]), 4000)
    assert n[0] == 4 and n[1] == n[2] == 4 and n[3] == 3969     # 63^2: a square <= 4000
    assert np.all(np.sqrt(n) == np.floor(np.sqrt(n)))
