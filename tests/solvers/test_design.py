"""Inverse lighting numerics: strengths recovered, constraints kept, binding ones named."""

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.studies.design_solve import max_constraint, solve_design, uniformity_constraint


def _basis(seed=0, T=5, G=3):
    rng = np.random.default_rng(seed)
    return rng.uniform(1.0, 100.0, (T, G))


def test_hidden_strengths_are_recovered_from_their_own_targets():
    A = _basis()
    hidden = np.array([2.5, 0.0, 0.7])
    sol = solve_design(A, A @ hidden)
    np.testing.assert_allclose(sol.strengths, hidden, rtol=1e-9, atol=1e-12)
    assert sol.met and sol.objective < 1e-18


def test_a_target_no_mix_can_reach_is_reported_as_missed():
    # one group lights both surfaces 1:1; asking 100 and 300 cannot be met
    sol = solve_design([[1.0], [1.0]], [100.0, 300.0])
    assert not sol.met
    # least squares on relative misses: s minimises (s/100-1)^2 + (s/300-1)^2
    s = (1 / 100 + 1 / 300) / (1 / 100**2 + 1 / 300**2)
    np.testing.assert_allclose(sol.strengths, [s], rtol=1e-9)
    np.testing.assert_allclose(sol.reached, [s, s], rtol=1e-9)


def test_a_max_that_holds_the_targets_back_binds_and_is_kept():
    # group 0 lights the desk (row 0) and the floor (row 1); group 1 only the floor
    A = np.array([[10.0, 0.0]])
    floor = np.array([5.0, 1.0])
    sol = solve_design(A, [500.0], [max_constraint("max floor 100", floor, 100.0)])
    assert floor @ sol.strengths <= 100.0 * (1 + 1e-9)
    np.testing.assert_allclose(sol.strengths[0], 20.0, rtol=1e-6)   # floor limit: 5 s = 100
    assert sol.binding == ["max floor 100"] and not sol.met


def test_a_max_that_is_met_anyway_does_not_bind():
    A = np.array([[10.0, 0.0]])
    sol = solve_design(A, [500.0], [max_constraint("max floor 1000", [[5.0, 1.0]], 1000.0)])
    np.testing.assert_allclose(sol.strengths[0], 50.0, rtol=1e-9)
    assert sol.met and sol.binding == []


def test_uniformity_is_met_by_mixing_in_the_even_group():
    # two elements of equal area: group 0 lights them 10:0, group 1 lights them 5:5
    elements = np.array([[10.0, 5.0], [0.0, 5.0]])
    mean = elements.mean(axis=0)
    sol = solve_design(mean[None, :], [100.0],
                       [uniformity_constraint("uniformity desk 0.7", elements, [1.0, 1.0], 0.7)])
    e = elements @ sol.strengths
    assert e.min() >= 0.7 * e.mean() * (1 - 1e-6)
    np.testing.assert_allclose(e.mean(), 100.0, rtol=1e-6)


def test_bad_shapes_and_values_are_refused():
    with pytest.raises(RadiosityError, match="values"):
        solve_design([[1.0]], [0.0])
    with pytest.raises(RadiosityError, match=">= 0"):
        solve_design([[-1.0]], [1.0])
    with pytest.raises(RadiosityError, match="uniformity"):
        uniformity_constraint("u", [[1.0]], [1.0], 1.5)


def test_best_uniformity_is_what_the_even_mix_reaches():
    # group 0 lights two equal elements 10:0, group 1 lights them 2:6; the mix s0 (10, 0)
    # + s1 (2, 6) is most even when both elements are equal: 10 s0 + 2 s1 = 6 s1, s1 = 2.5 s0
    from radiosity.studies.design_solve import best_uniformity
    u, s = best_uniformity([[10.0, 2.0], [0.0, 6.0]], [1.0, 1.0])
    assert u == pytest.approx(1.0, abs=1e-9)
    assert s[1] / s[0] == pytest.approx(2.5, rel=1e-9)
    # a dark element no group reaches: no mix is even at all
    u, _ = best_uniformity([[10.0, 2.0], [0.0, 0.0]], [1.0, 1.0])
    assert u == pytest.approx(0.0, abs=1e-12)
