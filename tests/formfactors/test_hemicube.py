"""Hemicube form factors against closed forms (Howell's catalogue), closure, reciprocity."""

import numpy as np
import pytest

from radiosity.formfactors import HemicubeRows, delta_form_factors, hemicube_form_factors
from radiosity.formfactors import closed_forms
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface

SQUARE_UP = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]          # z = 0, normal +z


def _scene(polys):
    return Scene([Surface.from_polygons(f"s{k}", "m", [p]) for k, p in enumerate(polys)],
                 {"m": Material("m")})


def _aggregate(mesh, rows, senders, receiver_surface):
    """Area-weighted surface-to-surface factor from the sender rows."""
    a = mesh.patch_area[senders]
    cols = mesh.patch_surface == receiver_surface
    return float((a[:, None] * rows[:, cols]).sum() / a.sum())


def _surface_factor(polys, resolution, max_edge, sender=0, receiver=1):
    mesh = mesh_scene(_scene(polys), max_edge=max_edge)
    senders = np.flatnonzero(mesh.patch_surface == sender)
    rows = HemicubeRows(mesh, resolution).rows_dense(senders).astype(np.float64)
    return _aggregate(mesh, rows, senders, receiver)


@pytest.mark.parametrize("res", [16, 64, 256])
def test_delta_form_factors_sum_to_one(res):
    exact = delta_form_factors(res)
    assert exact.shape == (3 * res * res,)
    assert exact.sum() == pytest.approx(1.0, abs=1e-12)
    # the pixel-centre formula converges to the same values at second order
    mid = delta_form_factors(res, "midpoint")
    assert abs(mid.sum() - 1.0) < 0.6 / res ** 2
    assert np.abs(mid - exact).max() < 2.0 / res ** 2 * exact.max()


@pytest.mark.slow
def test_parallel_squares():
    top = [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]]            # z = 1, normal -z
    f = _surface_factor([SQUARE_UP, top], 512, 0.05)
    assert f == pytest.approx(closed_forms.parallel_rectangles(1.0, 1.0, 1.0), rel=1e-3)


def test_parallel_rectangles_close():
    """Close plates (c = a / 4): the factor approaches 1 and is still right."""
    top = [[0, 0, 0.25], [0, 1, 0.25], [2, 1, 0.25], [2, 0, 0.25]]
    bottom = [[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]]
    f = _surface_factor([bottom, top], 256, 0.1)
    assert f == pytest.approx(closed_forms.parallel_rectangles(2.0, 1.0, 0.25), rel=1e-2)


def test_perpendicular_squares_sharing_an_edge():
    wall = [[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]]           # x = 0, normal +x
    f = _surface_factor([SQUARE_UP, wall], 512, 0.05)
    assert f == pytest.approx(closed_forms.perpendicular_rectangles(1.0, 1.0, 1.0), rel=1e-2)
    # unequal rectangles: 1 x 2 floor to a 1 x 0.5 wall along the shared unit edge
    floor = [[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]]
    low = [[0, 0, 0], [0, 1, 0], [0, 1, 0.5], [0, 0, 0.5]]
    f = _surface_factor([floor, low], 512, 0.05)
    assert f == pytest.approx(closed_forms.perpendicular_rectangles(1.0, 2.0, 0.5), rel=1e-2)


def test_differential_element_below_rectangle_corner():
    """A tiny patch under the corner of a rectangle: the hemicube sees it from one point."""
    eps = 1e-3
    tiny = [[-eps, -eps, 0], [eps, -eps, 0], [eps, eps, 0], [-eps, eps, 0]]
    rect = [[0, 0, 1], [0, 1.5, 1], [2, 1.5, 1], [2, 0, 1]]
    mesh = mesh_scene(_scene([tiny, rect]), max_edge=0.05)
    senders = np.flatnonzero(mesh.patch_surface == 0)
    rows = HemicubeRows(mesh, 512).rows_dense(senders).astype(np.float64)
    f = _aggregate(mesh, rows, senders, 1)
    assert f == pytest.approx(closed_forms.differential_to_rectangle_corner(2.0, 1.5, 1.0), rel=1e-2)


def _disk(r, z, n, up):
    t = 2 * np.pi * np.arange(n) / n
    pts = np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)
    return pts if up else pts[::-1]


def test_coaxial_disks():
    # 128-gons: their area is 0.04% below the disks'; the factor's error is smaller
    d1, d2 = _disk(0.5, 0.0, 128, up=True), _disk(0.7, 0.6, 128, up=False)
    f = _surface_factor([d1, d2], 512, 0.08)
    assert f == pytest.approx(closed_forms.coaxial_disks(0.5, 0.7, 0.6), rel=1e-2)


def _closed_cube():
    # six inward-facing unit squares
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    faces = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]
    return _scene([c[f] for f in faces])


def test_closure_and_reciprocity_in_a_closed_cube():
    mesh = mesh_scene(_closed_cube(), max_edge=0.26)
    F = hemicube_form_factors(mesh, 128)
    rows = np.asarray(F.sum(axis=1)).ravel()
    np.testing.assert_allclose(rows, 1.0, atol=1e-5)   # every direction hits a patch
    assert F.dtype == np.float32
    dense = F.toarray().astype(np.float64)
    assert np.all(np.diag(dense) == 0)
    # reciprocity of the surface aggregates: A_S F_SU = A_U F_US
    a = mesh.patch_area
    S = mesh.patch_surface
    agg = np.zeros((6, 6))
    np.add.at(agg, (S[:, None].repeat(len(S), 1), S[None, :].repeat(len(S), 0)),
              a[:, None] * dense)
    np.testing.assert_allclose(agg, agg.T, rtol=2e-2)
    # opposite faces carry the parallel factor, neighbours the perpendicular one
    f_sum = agg / np.bincount(S, weights=a)[:, None]
    assert f_sum[0, 1] == pytest.approx(closed_forms.parallel_rectangles(1, 1, 1), rel=2e-2)
    assert f_sum[0, 2] == pytest.approx(closed_forms.perpendicular_rectangles(1, 1, 1), rel=2e-2)


def test_small_patches_on_pixel_centres_leave_no_cracks():
    """Patches of a few pixels each, with their edges through rows of pixel centres.

    The sender sits at a patch centroid of a 20 x 20 grid and the top face has 40
    pixels across, so on the opposite wall the patch edges project onto pixel
    centres: each such centre must go to exactly one of the two patches sharing
    the edge, or the row sums fall short of one.
    """
    mesh = mesh_scene(_closed_cube(), max_edge=0.05)
    c = mesh.patch_centroid
    bottom = np.flatnonzero(mesh.patch_surface == 0)
    senders = bottom[np.argsort(np.abs(c[bottom, 0] - 0.475) + np.abs(c[bottom, 1] - 0.475))[:3]]
    senders = np.concatenate([senders, np.flatnonzero(mesh.patch_surface == 2)[[0, 57]]])
    rows = HemicubeRows(mesh, 40).rows_dense(senders).astype(np.float64)
    np.testing.assert_allclose(rows.sum(axis=1), 1.0, atol=1e-5)
    # and the pixels are spread over many receivers, a few each
    assert (rows > 0).sum(axis=1).min() > 500


def test_occluder_blocks_and_back_faces_are_opaque():
    top = [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]]
    # a larger plate halfway, facing up toward the top plate's back... seen from below
    # it is a back face: it must hide the top plate and receive nothing
    mid_up = [[-1, -1, 0.5], [2, -1, 0.5], [2, 2, 0.5], [-1, 2, 0.5]]
    mesh = mesh_scene(_scene([SQUARE_UP, top, mid_up]), max_edge=0.25)
    senders = np.flatnonzero(mesh.patch_surface == 0)
    rows = HemicubeRows(mesh, 128).rows_dense(senders)
    assert rows[:, mesh.patch_surface == 1].sum() == 0.0
    assert rows[:, mesh.patch_surface == 2].sum() == 0.0
    # flipped to face down, the same plate receives what the top plate lost
    mid_down = [p for p in reversed(mid_up)]
    mesh = mesh_scene(_scene([SQUARE_UP, top, mid_down]), max_edge=0.25)
    senders = np.flatnonzero(mesh.patch_surface == 0)
    rows = HemicubeRows(mesh, 128).rows_dense(senders).astype(np.float64)
    assert rows[:, mesh.patch_surface == 1].sum() == 0.0
    f = _aggregate(mesh, rows, senders, 2)
    # from under the centre of a 3 x 3 plate at height 0.5: four corner rectangles
    assert f > closed_forms.parallel_rectangles(1.0, 1.0, 0.5)


def test_row_oracle_matches_matrix():
    mesh = mesh_scene(_closed_cube(), max_edge=0.5)
    oracle = HemicubeRows(mesh, 64)
    F = oracle.matrix(chunk=5)
    for i in (0, 7, mesh.n_patches - 1):
        idx, val = oracle.row(i)
        np.testing.assert_array_equal(F[i].indices, idx)
        np.testing.assert_array_equal(F[i].data, val)


def test_cornell_box_rows_sum_to_one_but_for_the_opening():
    """The box is open toward the camera: rows sum to less than one, never more."""
    mesh = mesh_scene(load_scene("cornell-box"), patches=300)
    F = hemicube_form_factors(mesh, 64)
    rows = np.asarray(F.sum(axis=1)).ravel()
    assert rows.max() <= 1 + 1e-5
    back = mesh.patch_surface == mesh.surface_names.index("back_wall")
    assert rows[back].min() > 0.4
    # floor patches under the blocks (which have no bottom) see only back faces
    floor = mesh.patch_surface == mesh.surface_names.index("floor")
    assert rows[floor].min() < 0.01 and rows[floor].max() > 0.99
    # ceiling patches just above the light look at its back, 0.5 mm away: covered
    ceiling = mesh.patch_surface == mesh.surface_names.index("ceiling")
    c = mesh.patch_centroid
    above = ceiling & (c[:, 0] > 213) & (c[:, 0] < 343) & (c[:, 2] > 227) & (c[:, 2] < 332)
    assert above.any() and rows[above].max() < 0.05
    assert F.nnz < mesh.n_patches ** 2


def test_element_senders_gather_from_patches():
    """Hemicubes on elements: E x P rows; their area-weighted sum per patch is the patch row."""
    mesh = mesh_scene(_closed_cube(), max_edge=0.5, element_split=2)
    rows = HemicubeRows(mesh, 64, senders="elements").matrix()
    assert rows.shape == (mesh.n_elements, mesh.n_patches)
    np.testing.assert_allclose(np.asarray(rows.sum(axis=1)).ravel(), 1.0, atol=1e-5)
    F = HemicubeRows(mesh, 64).matrix().toarray()
    a = mesh.element_area
    agg = np.zeros_like(F)
    np.add.at(agg, mesh.element_patch, a[:, None] * rows.toarray())
    agg /= mesh.patch_area[:, None]
    # the mean over a patch's elements estimates the patch row better than its centre does
    f_exact = closed_forms.parallel_rectangles(1, 1, 1)
    S = mesh.patch_surface
    opp = lambda M: (mesh.patch_area[S == 0][:, None] * M[np.ix_(S == 0, S == 1)]).sum() / 1.0  # noqa: E731
    assert abs(opp(agg) - f_exact) <= abs(opp(F) - f_exact) + 1e-4
