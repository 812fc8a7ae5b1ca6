"""The exact (reference) form factors against closed forms, closure, reciprocity and occlusion."""

import numpy as np
import pytest
import scipy.sparse as sp

from radiosity.formfactors import exact as exact_mod
from radiosity.formfactors.closed_forms import parallel_rectangles, perpendicular_rectangles
from radiosity.formfactors.exact import exact_form_factors, unoccluded_form_factor
from radiosity.meshing import Mesh, mesh_scene
from radiosity.scene import Material, Scene, Surface


def _scene(**polys):
    mats = {"m": Material("m")}
    return Scene([Surface.from_polygons(name, "m", p) for name, p in polys.items()], mats)


def _rect_z(x0, x1, y0, y1, z, up):
    p = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return p if up else p[::-1]


def _aggregate(mesh, F, s, u):
    """Area-weighted F from surface s to surface u: sum_{i in s} A_i sum_{j in u} F_ij / A_s."""
    a = mesh.patch_area
    S = mesh.patch_surface == s
    U = mesh.patch_surface == u
    return float((a[S] * np.asarray(F[S][:, U].sum(axis=1)).ravel()).sum() / a[S].sum())


def _grid_mesh(rects):
    """A Mesh from bilinear grids: rects is a list of (corners (4, 3), nu, nv)."""
    verts, cells, surf = [], [], []
    nv0 = 0
    for k, (c, nu, nv) in enumerate(rects):
        c = np.asarray(c, float)
        s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
        s, t = s[..., None], t[..., None]
        p = (1 - s) * (1 - t) * c[0] + s * (1 - t) * c[1] + s * t * c[2] + (1 - s) * t * c[3]
        ids = np.arange(p.size // 3).reshape(nu + 1, nv + 1) + nv0
        q = np.stack([ids[:-1, :-1], ids[1:, :-1], ids[1:, 1:], ids[:-1, 1:]], -1).reshape(-1, 4)
        verts.append(p.reshape(-1, 3))
        cells.append(q)
        surf.append(np.full(len(q), k))
        nv0 += p.size // 3
    patches = np.concatenate(cells)
    n = len(rects)
    return Mesh(vertices=np.concatenate(verts), patches=patches, patch_surface=np.concatenate(surf),
                elements=patches.copy(), element_patch=np.arange(len(patches)),
                surface_names=[f"s{k}" for k in range(n)], surface_materials=["m"] * n,
                reflectance=np.full((n, 3), 0.5), emitted_radiance=np.zeros((n, 3)))


def _cube(triangles=False):
    """Unit cube, faces pointing inward, as a Scene."""
    faces = {
        "bottom": _rect_z(0, 1, 0, 1, 0, up=True),
        "top": _rect_z(0, 1, 0, 1, 1, up=False),
        "y0": np.array([[0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 0, 0]], float),
        "y1": np.array([[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]], float),
        "x0": np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float),
        "x1": np.array([[1, 0, 0], [1, 0, 1], [1, 1, 1], [1, 1, 0]], float),
    }
    mats = {"m": Material("m")}
    surfaces = []
    for name, p in faces.items():
        centre_dir = np.array([0.5, 0.5, 0.5]) - p.mean(axis=0)
        normal = np.cross(p[1] - p[0], p[2] - p[0])
        assert normal @ centre_dir > 0, name          # inward
        if triangles:
            surfaces.append(Surface.from_triangles(name, "m", p, [[0, 1, 2], [0, 2, 3]]))
        else:
            surfaces.append(Surface.from_polygons(name, "m", [p]))
    return Scene(surfaces, mats)


def _box_with_block():
    """An open-fronted box with a block on its floor (the block's side planes cut floor patches)."""
    sc = {
        "floor": [_rect_z(0, 1, 0, 1, 0, up=True)],
        "ceiling": [_rect_z(0, 1, 0, 1, 1, up=False)],
        "back": [np.array([[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]], float)],
        "left": [np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float)],
        "block": [
            _rect_z(0.3, 0.65, 0.35, 0.7, 0.4, up=True),
            np.array([[0.3, 0.35, 0], [0.65, 0.35, 0], [0.65, 0.35, 0.4], [0.3, 0.35, 0.4]]),
            np.array([[0.65, 0.35, 0], [0.65, 0.7, 0], [0.65, 0.7, 0.4], [0.65, 0.35, 0.4]]),
            np.array([[0.65, 0.7, 0], [0.3, 0.7, 0], [0.3, 0.7, 0.4], [0.65, 0.7, 0.4]]),
            np.array([[0.3, 0.7, 0], [0.3, 0.35, 0], [0.3, 0.35, 0.4], [0.3, 0.7, 0.4]]),
        ],
    }
    return _scene(**sc)


# --------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------

def test_parallel_unit_squares():
    sc = _scene(S=[_rect_z(0, 1, 0, 1, 0, up=True)], U=[_rect_z(0, 1, 0, 1, 1, up=False)])
    m = mesh_scene(sc, max_edge=0.05)
    F = exact_form_factors(m)
    ref = parallel_rectangles(1, 1, 1)
    assert _aggregate(m, F, 0, 1) == pytest.approx(ref, rel=1e-5)
    assert _aggregate(m, F, 1, 0) == pytest.approx(ref, rel=1e-5)
    assert F.dtype == np.float32 and F.shape == (m.n_patches, m.n_patches)
    assert sp.isspmatrix_csr(F) and F.has_sorted_indices
    # coplanar patches of one plate never see each other
    S = np.flatnonzero(m.patch_surface == 0)
    assert F[S][:, S].nnz == 0


def test_perpendicular_sharing_an_edge():
    floor = _rect_z(0, 1, 0, 1, 0, up=True)
    wall = np.array([[0, 0, 0], [0, 0, 0.7], [1, 0, 0.7], [1, 0, 0]], float)   # y = 0, facing +y
    m = mesh_scene(_scene(S=[floor], U=[wall]), max_edge=0.1)
    F = exact_form_factors(m)
    assert _aggregate(m, F, 0, 1) == pytest.approx(perpendicular_rectangles(1, 1, 0.7), rel=1e-5)
    assert _aggregate(m, F, 1, 0) == pytest.approx(perpendicular_rectangles(1, 0.7, 1), rel=1e-5)


def test_perpendicular_mismatched_grids():
    # the two grids' cells meet the common edge at different points: the
    # integrand is not smooth where a receiver's edge ends, and the adaptive
    # refinement has to find that
    floor = _rect_z(0, 1, 0, 1, 0, up=True)
    wall = np.array([[0, 0, 0], [0, 0, 0.7], [1, 0, 0.7], [1, 0, 0]], float)   # y = 0, facing +y
    # 7 floor cells along the common edge (x), 10 wall cells
    m = _grid_mesh([(floor, 7, 5), (wall, 4, 10)])
    assert np.allclose(m.patch_normal[m.patch_surface == 1], [0, 1, 0])
    F = exact_form_factors(m)
    assert _aggregate(m, F, 0, 1) == pytest.approx(perpendicular_rectangles(1, 1, 0.7), rel=1e-5)
    a = m.patch_area
    G = F.multiply(a[:, None]).toarray()
    np.testing.assert_allclose(G, G.T, atol=1e-5 * G.max())
    # without refinement the touching pairs are visibly worse
    F0 = exact_form_factors(m, rtol=0)
    err0 = abs(_aggregate(m, F0, 0, 1) / perpendicular_rectangles(1, 1, 0.7) - 1)
    err = abs(_aggregate(m, F, 0, 1) / perpendicular_rectangles(1, 1, 0.7) - 1)
    assert err < err0


def test_unoccluded_pair_matches_matrix_entry():
    sc = _scene(S=[_rect_z(0, 1, 0, 1, 0, up=True)], U=[_rect_z(0, 1, 0, 1, 1, up=False)])
    m = mesh_scene(sc, max_edge=0.5)
    F = exact_form_factors(m).toarray()
    i, j = 0, m.n_patches - 1
    ci = m.vertices[m.patches[i]]
    cj = m.vertices[m.patches[j]]
    assert F[i, j] == pytest.approx(unoccluded_form_factor(ci, cj), rel=1e-6)
    # whole unit squares: one 4 x 4 rule is 8e-6 off, a 4 x 4 grid of them 1e-10
    lo, hi = _rect_z(0, 1, 0, 1, 0, True), _rect_z(0, 1, 0, 1, 1, False)
    ref = parallel_rectangles(1, 1, 1)
    assert unoccluded_form_factor(lo, hi) == pytest.approx(ref, rel=2e-5)
    assert unoccluded_form_factor(lo, hi, split=(4, 4)) == pytest.approx(ref, rel=1e-9)
    assert unoccluded_form_factor(lo, hi, rtol=1e-8) == pytest.approx(ref, rel=1e-8)
    assert unoccluded_form_factor(hi, lo[::-1]) == 0.0      # back to back


def test_one_sided():
    # both plates face +z: the lower one sees only the upper one's back
    sc = _scene(S=[_rect_z(0, 1, 0, 1, 0, up=True)], U=[_rect_z(0, 1, 0, 1, 1, up=True)])
    m = mesh_scene(sc, max_edge=0.25)
    assert exact_form_factors(m).nnz == 0


# --------------------------------------------------------------------------
# closure and reciprocity
# --------------------------------------------------------------------------

@pytest.mark.parametrize("triangles", [False, True])
def test_closed_cube(triangles, monkeypatch):
    # a convex enclosure: nothing can occlude, so no Embree scene may be built
    def no_rays(*args, **kwargs):
        raise AssertionError("rays traced in a convex scene")

    monkeypatch.setattr(exact_mod, "RayScene", no_rays)
    m = mesh_scene(_cube(triangles), max_edge=0.25)
    if triangles:
        assert np.all(m.patches[:, 3] < 0)
    F = exact_form_factors(m)
    rows = np.asarray(F.sum(axis=1)).ravel()
    np.testing.assert_allclose(rows, 1.0, atol=2e-5)
    a = m.patch_area
    G = F.multiply(a[:, None]).toarray()
    np.testing.assert_allclose(G, G.T, atol=2e-5 * G.max())
    names = m.surface_names
    b, t, y0 = names.index("bottom"), names.index("top"), names.index("y0")
    assert _aggregate(m, F, b, t) == pytest.approx(parallel_rectangles(1, 1, 1), rel=2e-5)
    assert _aggregate(m, F, b, y0) == pytest.approx(perpendicular_rectangles(1, 1, 1), rel=2e-5)


def test_box_with_block_reciprocity_and_culling():
    m = mesh_scene(_box_with_block(), max_edge=0.2)
    F = exact_form_factors(m)
    a = m.patch_area
    G = F.multiply(a[:, None]).toarray()
    # visibility is shared by (i, j) and (j, i): reciprocity holds to quadrature error
    np.testing.assert_allclose(G, G.T, atol=2e-5 * G.max())
    rows = np.asarray(F.sum(axis=1)).ravel()
    assert rows.max() < 1.01
    # floor patches under the block see only its insides (backs): nothing
    fl = m.patch_surface == m.surface_names.index("floor")
    c = m.patch_centroid
    under = fl & (c[:, 0] > 0.3) & (c[:, 0] < 0.65) & (c[:, 1] > 0.35) & (c[:, 1] < 0.7)
    # culled pairs are exactly the ones that no ray would find blocked
    full = exact_form_factors(m, cull_rays=False)
    assert abs(F - full).max() < 1e-6
    assert np.all(rows[under] < rows[fl & ~under].min())


# --------------------------------------------------------------------------
# occlusion
# --------------------------------------------------------------------------

def test_full_blocker():
    sc = _scene(S=[_rect_z(0, 1, 0, 1, 0, up=True)], U=[_rect_z(0, 1, 0, 1, 1, up=False)],
                B=[_rect_z(-0.1, 1.1, -0.1, 1.1, 0.5, up=False)])
    m = mesh_scene(sc, max_edge=0.2)
    F = exact_form_factors(m)
    assert _aggregate(m, F, 0, 1) == 0.0
    assert _aggregate(m, F, 1, 0) == 0.0
    # the blocker's front faces the lower plate and gets what the upper one lost
    assert _aggregate(m, F, 0, 2) > 0.5


def test_half_blocker():
    # a plate over x < 0.5 in the mid plane: a segment from (x1, .) to (x2, .)
    # passes iff x1 + x2 > 1, and mirroring x -> 1 - x maps the hidden pairs onto
    # the visible ones with the same kernel, so exactly half of F survives
    sc = _scene(S=[_rect_z(0, 1, 0, 1, 0, up=True)], U=[_rect_z(0, 1, 0, 1, 1, up=False)],
                B=[_rect_z(-0.1, 0.5, -0.1, 1.1, 0.5, up=True)])
    m = mesh_scene(sc, max_edge=0.1)
    F = exact_form_factors(m)
    half = 0.5 * parallel_rectangles(1, 1, 1)
    assert _aggregate(m, F, 0, 1) == pytest.approx(half, rel=5e-3)      # measured 6e-4
    assert _aggregate(m, F, 1, 0) == pytest.approx(half, rel=5e-3)
    # more rays, closer (measured 3e-4)
    F64 = exact_form_factors(m, visibility_samples=64)
    assert abs(_aggregate(m, F64, 0, 1) / half - 1) < 2e-3


def test_near_contact_occluder():
    # A ceiling-like plate (z = 1, facing down), a second plate 0.5% of its size
    # below it covering x > 0.53 (like the Cornell box light, 0.5 mm under the
    # ceiling), and a wall at x = 0. A covered point sees the wall only through
    # the 0.005 gap, at grazing angles; an uncovered point sees it unoccluded.
    gap, edge, n = 0.005, 0.53, 8
    top = _rect_z(0, 1, 0, 1, 1, up=False)
    occ = _rect_z(edge, 1, 0, 1, 1 - gap, up=False)
    wall = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float)   # facing +x
    m = _grid_mesh([(top, n, n), (occ, 2, 2), (wall, 4, 4)])
    assert np.allclose(m.patch_normal[m.patch_surface == 2], [1, 0, 0])
    F = exact_form_factors(m)
    T = np.flatnonzero(m.patch_surface == 0)
    f = np.asarray(F[T][:, m.patch_surface == 2].sum(axis=1)).ravel()
    x = m.patch_centroid[T, 0]
    unocc = np.array([unoccluded_form_factor(m.vertices[m.patches[p]], wall, rtol=1e-9)
                      for p in T])
    # fully covered patches at least 0.095 (19 gaps) from the occluder's edge:
    # ~0 (measured <= 4.2e-4 over seeds 0-4, against 0.06-0.1 unoccluded)
    covered = x > 0.625
    assert covered.sum() == 3 * n
    assert f[covered].max() < 1e-3
    # uncovered patches: no ray is blocked, the unoccluded factor exactly
    free = x < 0.5
    np.testing.assert_allclose(f[free], unocc[free], rtol=1e-6)
    a = m.patch_area[T]
    agg = float((a[free] * f[free]).sum() / a[free].sum())
    assert agg == pytest.approx(perpendicular_rectangles(1, 0.5, 1), rel=1e-6)
    # patches straddling the edge (x in [0.5, 0.625]) are not ~0: their
    # uncovered strip x < 0.53 sees the wall, plus a little through the gap
    # next to the edge (measured 0.0497 against 0.0390 for the strip alone)
    strip = np.array([[0.5, 0, 1], [0.5, 1, 1], [edge, 1, 1], [edge, 0, 1]], float)
    share = unoccluded_form_factor(strip, wall, rtol=1e-9) * (edge - 0.5) * n
    mid = ~free & ~covered
    assert share < f[mid].mean() < share + 0.2 * (unocc[mid].mean() - share)


def test_deterministic_and_seeded():
    m = mesh_scene(_box_with_block(), max_edge=0.25)
    F1 = exact_form_factors(m, seed=3)
    F2 = exact_form_factors(m, seed=3)
    assert np.array_equal(F1.indptr, F2.indptr) and np.array_equal(F1.indices, F2.indices)
    assert np.array_equal(F1.data, F2.data)
    F3 = exact_form_factors(m, seed=4)
    assert abs(F1 - F3).max() > 0          # partial occlusion is sampled
    assert abs(F1 - F3).max() < 0.05
    # no visibility at all: never below the occluded factors
    F0 = exact_form_factors(m, visibility_samples=0)
    assert (F0 - F1).min() > -1e-7


def test_bad_arguments():
    m = mesh_scene(_cube(), max_edge=0.5)
    with pytest.raises(ValueError):
        exact_form_factors(m, quadrature=0)
    with pytest.raises(ValueError):
        exact_form_factors(m, visibility_samples=-1)
