"""Ray-cast hemicube: same pixels and weights as the rasterizer, traced by Embree."""

import numpy as np
import pytest

from radiosity.formfactors import form_factors, hemicube_form_factors, surface_view_factors
from radiosity.formfactors import closed_forms
from radiosity.formfactors.raycast import hemicube_pixel_grid, raycast_form_factors
from radiosity.formfactors.hemicube import delta_form_factors
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface


def _scene(polys):
    return Scene([Surface.from_polygons(f"s{k}", "m", [p]) for k, p in enumerate(polys)],
                 {"m": Material("m")})


def _cube():
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    faces = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]
    return _scene([c[f] for f in faces])


def test_pixel_grid_matches_delta_layout():
    res = 8
    centres, du, dv = hemicube_pixel_grid(res)
    assert len(centres) == len(delta_form_factors(res))
    assert np.all(centres[:, 2] > 0)                    # every ray leaves the front
    # pixel weights fall off as the rasterizer's: cos / r^4-like at the top face centre
    w = delta_form_factors(res)
    assert np.argmax(w) < res * res


def test_closure_in_a_cube_and_agreement_with_the_rasterizer():
    mesh = mesh_scene(_cube(), max_edge=0.34)
    F = raycast_form_factors(mesh, 32)
    np.testing.assert_allclose(np.asarray(F.sum(axis=1)).ravel(), 1.0, atol=1e-5)
    G = hemicube_form_factors(mesh, 32)
    agg_r, agg_h = surface_view_factors(mesh, F), surface_view_factors(mesh, G)
    np.testing.assert_allclose(agg_r, agg_h, atol=5e-3)


def test_parallel_squares_against_closed_form():
    bottom = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    top = [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]]
    mesh = mesh_scene(_scene([bottom, top]), max_edge=0.1)
    F = form_factors(mesh, "raycast", resolution=64)
    f = surface_view_factors(mesh, F)[0, 1]
    assert f == pytest.approx(closed_forms.parallel_rectangles(1, 1, 1), rel=1e-2)


def test_deterministic_and_seeded():
    mesh = mesh_scene(_cube(), max_edge=0.5)
    a = raycast_form_factors(mesh, 16, seed=3).toarray()
    b = raycast_form_factors(mesh, 16, seed=3, chunk_rays=700).toarray()
    c = raycast_form_factors(mesh, 16, seed=4).toarray()
    np.testing.assert_array_equal(a, b)                 # chunking does not matter
    assert np.abs(a - c).max() > 0                      # the seed does
