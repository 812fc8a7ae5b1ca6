"""h- and r-refinement, element gathering, and crack-free (conforming) element meshes."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity.formfactors import form_factors
from radiosity.meshing import mesh_scene
from radiosity.geometry import split_convex
from radiosity.meshing.mesh import Mesh
from radiosity.refine import refine_h, refine_r
from radiosity.refine.gather import element_rows, gather_elements, patch_matrix_from_elements
from radiosity.refine.topology import conforming, element_groups, hanging_vertices, mesh_from_cells
from radiosity.scene import Material, Scene, Surface
from radiosity.shading import vertex_values
from radiosity.solvers import solve

RES = 128


def shadow_plate_scene() -> Scene:
    """A unit floor plate lit by a light strip over x = 0.5, half shadowed by a plate.

    The occluder (y = 0.2) covers x < 0.5: the floor is in umbra for x < 0.475,
    in penumbra for 0.475 < x < 0.525 and fully lit beyond, so the shadow line
    is x = 0.5 across the whole plate.
    """
    floor = Surface.from_polygons("floor", "white", [[(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)]])
    light = Surface.from_polygons("light", "light",
                                  [[(0.4, 1, -0.5), (0.6, 1, -0.5), (0.6, 1, 1.5), (0.4, 1, 1.5)]])
    occ = Surface.from_polygons("occluder", "white",
                                [[(-0.5, 0.2, -0.5), (-0.5, 0.2, 1.5), (0.5, 0.2, 1.5), (0.5, 0.2, -0.5)]])
    mats = {"white": Material("white", diffuse=(0.5, 0.5, 0.5)),
            "light": Material("light", diffuse=(0.0, 0.0, 0.0), emission=(1.0, 1.0, 1.0))}
    return Scene([floor, light, occ], mats, name="shadow-plate")


def _solve(mesh):
    F = form_factors(mesh, "hemicube", resolution=RES)
    sol = solve(F, mesh.patch_reflectance, mesh.patch_emitted_radiosity, method="gauss-seidel",
                tol=1e-8, areas=mesh.patch_area)
    return F, np.asarray(sol.radiosity).reshape(mesh.n_patches, -1)


@pytest.fixture(scope="module")
def plate():
    sc = shadow_plate_scene()
    mesh = mesh_scene(sc, max_edge=0.1)
    F, B = _solve(mesh)
    return sc, mesh, F, B


def _check_hierarchy(mesh: Mesh):
    # areas: the elements of each patch tile it exactly
    pa = np.bincount(mesh.element_patch, weights=mesh.element_area, minlength=mesh.n_patches)
    assert np.allclose(pa, mesh.patch_area, rtol=1e-9, atol=0)
    assert abs(mesh.element_area.sum() - mesh.patch_area.sum()) <= 1e-9 * mesh.patch_area.sum()
    # nesting: every element corner lies in (or on) its patch, in its plane
    for e in range(mesh.n_elements):
        p = mesh.element_patch[e]
        poly = mesh.vertices[mesh.patches[p][mesh.patches[p] >= 0]]
        n = mesh.patch_normal[p]
        size = np.ptp(poly, axis=0).max()
        for v in mesh.vertices[mesh.elements[e][mesh.elements[e] >= 0]]:
            assert abs((v - poly[0]) @ n) <= 1e-9 * size
            for k in range(len(poly)):
                edge = poly[(k + 1) % len(poly)] - poly[k]
                assert np.cross(edge, v - poly[k]) @ n >= -1e-9 * size * size


def _edge_uses(cells):
    from collections import Counter
    cnt = Counter()
    for c in cells:
        c = [x for x in c if x >= 0]
        for k in range(len(c)):
            a, b = c[k], c[(k + 1) % len(c)]
            cnt[(min(a, b), max(a, b))] += 1
    return cnt


# --------------------------------------------------------------------------- gathering

def test_gathering_unrefined_mesh_reproduces_patch_solution(plate):
    _, mesh, _, B = plate
    Be = gather_elements(mesh, B, resolution=RES)
    assert Be.shape == B.shape
    assert np.allclose(Be, B, rtol=1e-5, atol=1e-7 * B.max())


def test_gathering_split_elements_averages_to_patch(plate):
    sc, _, _, _ = plate
    mesh = mesh_scene(sc, max_edge=0.2, element_split=2)
    F, B = _solve(mesh)
    Be = gather_elements(mesh, B, resolution=RES)
    a = mesh.element_area
    mean = np.zeros_like(B)
    np.add.at(mean, mesh.element_patch, Be * a[:, None])
    mean /= mesh.patch_area[:, None]
    smooth = (mesh.patch_surface == 0) & (np.abs(mesh.patch_centroid[:, 0] - 0.5) > 0.3)
    # away from the shadow, a patch's radiosity is (about) the area-weighted mean
    # of its elements' (across it, the elements resolve what the patch's one
    # hemicube could only sample)
    assert np.abs(mean[smooth] - B[smooth]).max() < 0.05 * B[smooth].max()
    # and substructuring gives patch rows that still sum as the patch rows do
    Fs = patch_matrix_from_elements(mesh, element_rows(mesh, resolution=RES))
    assert np.allclose(np.asarray(Fs.sum(axis=1)).ravel(), np.asarray(F.sum(axis=1)).ravel(),
                       atol=0.05)


# --------------------------------------------------------------------------- h-refinement

def test_h_refinement_follows_the_shadow_line(plate):
    sc, mesh, F, B = plate
    m2, Be = refine_h(mesh, B, threshold=0.2, max_level=2, resolution=RES, boundary_weight=1.0)
    assert Be.shape == (m2.n_elements, 3)
    assert m2.n_elements > mesh.n_elements
    assert m2.n_patches == mesh.n_patches
    _check_hierarchy(m2)
    floor = np.nonzero(m2.element_surface == 0)[0]
    small = floor[m2.element_area[floor] < 0.5 * 0.01]
    assert len(small) > 0
    x = m2.element_centroid[small, 0]
    z = m2.element_centroid[small, 2]
    # refined only around the penumbra (0.45 < x < 0.55) ...
    assert np.all(np.abs(x - 0.5) < 0.2)
    # ... and all along it
    assert np.histogram(z, bins=5, range=(0, 1))[0].min() > 0
    # the umbra and the fully lit side keep their patches as elements
    far = floor[np.abs(m2.element_centroid[floor, 0] - 0.5) > 0.3]
    assert np.allclose(m2.element_area[far], 0.01, rtol=1e-6)
    # refined elements resolve the penumbra better than the patches did
    assert len(np.unique(np.round(Be[small, 0], 6))) > 10


def test_h_refinement_respects_the_element_budget(plate):
    sc, mesh, F, B = plate
    budget = mesh.n_elements + 60
    m2, Be = refine_h(mesh, B, threshold=0.05, max_level=3, max_elements=budget, resolution=RES)
    assert mesh.n_elements < m2.n_elements <= budget
    _check_hierarchy(m2)


def test_h_refinement_output_is_conforming(plate):
    sc, mesh, F, B = plate
    m2, Be = refine_h(mesh, B, threshold=0.2, max_level=3, resolution=RES)
    c, _, _, _ = hanging_vertices(m2)
    assert len(c) == 0
    # every interior edge of the floor is used by exactly two elements, whole
    uses = _edge_uses(m2.elements[m2.element_surface == 0])
    assert set(uses.values()) <= {1, 2}
    boundary = [k for k, n in uses.items() if n == 1]
    pts = m2.vertices[np.array(boundary)]
    on_rim = ((np.abs(pts[..., 0]) < 1e-12) | (np.abs(pts[..., 0] - 1) < 1e-12)
              | (np.abs(pts[..., 2]) < 1e-12) | (np.abs(pts[..., 2] - 1) < 1e-12)).all(axis=1)
    assert on_rim.all()


def test_h_refinement_rejects_bad_input(plate):
    from radiosity.errors import RadiosityError

    sc, mesh, F, B = plate
    with pytest.raises(RadiosityError):
        refine_h(mesh, None)
    with pytest.raises(RadiosityError):
        refine_h(mesh, B, max_elements=mesh.n_elements - 1)


# --------------------------------------------------------------------------- T-vertices

def _t_mesh():
    """One unit quad beside two half-height quads: a T-vertex at (1, 0.5)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [2, 0, 0], [2, 0.5, 0], [1, 0.5, 0], [2, 1, 0]], dtype=float)
    el = np.array([[0, 1, 2, 3], [1, 4, 5, 6], [6, 5, 7, 2]])
    base = Mesh(vertices=V, patches=np.array([[0, 4, 7, 3]]), patch_surface=np.array([0]),
                elements=el, element_patch=np.zeros(3, np.int64), surface_names=["s"],
                surface_materials=["m"], reflectance=np.full((1, 3), 0.5),
                emitted_radiance=np.zeros((1, 3)))
    return base


def test_t_vertex_is_found_and_removed():
    m = _t_mesh()
    c, k, v, t = hanging_vertices(m)
    assert c.tolist() == [0] and k.tolist() == [1] and v.tolist() == [6]
    assert t[0] == pytest.approx(0.5)
    vals = np.array([[1.0] * 3, [3.0] * 3, [5.0] * 3])
    m2, v2, parent = conforming(m, vals)
    assert len(hanging_vertices(m2)[0]) == 0
    assert m2.n_elements == 4                      # the big quad: a quad and a triangle
    assert np.isclose(m2.element_area.sum(), 2.0, rtol=1e-12)
    assert parent.tolist().count(0) == 2 and np.all(v2[parent == 0] == 1.0)
    assert 6 in m2.elements[parent == 0]


def test_interpolation_is_continuous_across_the_former_t_vertex():
    m = _t_mesh()
    vals = np.array([[1.0] * 3, [3.0] * 3, [5.0] * 3])
    m2, v2, _ = conforming(m, vals)
    verts, cells, vv = vertex_values(m2, v2)

    def along(cell_rows, y):
        # linear interpolation along x = 1 from the edges of the given cells there
        out = []
        for c in cell_rows:
            c = [x for x in c if x >= 0]
            for i in range(len(c)):
                a, b = c[i], c[(i + 1) % len(c)]
                pa, pb = verts[a], verts[b]
                if abs(pa[0] - 1) < 1e-12 and abs(pb[0] - 1) < 1e-12 and \
                        min(pa[1], pb[1]) <= y <= max(pa[1], pb[1]):
                    t = (y - pa[1]) / (pb[1] - pa[1])
                    out.append((1 - t) * vv[a, 0] + t * vv[b, 0])
        return out

    left = cells[np.isin(np.arange(len(cells)), np.nonzero(m2.element_centroid[:, 0] < 1)[0])]
    right = cells[m2.element_centroid[:, 0] > 1]
    for y in (0.1, 0.25, 0.5, 0.7, 0.9):
        a, b = along(left, y), along(right, y)
        assert a and b and np.allclose(a[0], b[0])
    # without the closure the coarse edge interpolates only its ends: a jump
    verts0, cells0, vv0 = vertex_values(m, vals)
    mid_coarse = 0.5 * (vv0[1, 0] + vv0[2, 0])
    assert abs(mid_coarse - vv0[6, 0]) > 0.1


def test_split_convex_keeps_every_point_and_has_no_straight_corners():
    pts = np.array([[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0.5, 0], [1, 1, 0], [0, 1, 0]], float)
    pieces = split_convex(pts, np.array([0, 0, 1.0]))
    used = sorted({i for p in pieces for i in p})
    assert used == list(range(6))
    area = 0.0
    for p in pieces:
        assert len(p) in (3, 4)
        q = pts[p]
        area += 0.5 * np.cross(q, np.roll(q, -1, axis=0)).sum(axis=0)[2]
        e1 = q - np.roll(q, 1, axis=0)
        e2 = np.roll(q, -1, axis=0) - q
        assert np.all(np.cross(e1, e2)[:, 2] > 1e-9)
    assert area == pytest.approx(1.0)


def test_element_groups_separate_unshared_regions():
    m = _t_mesh()
    assert element_groups(m).tolist() == [0, 0, 0]
    V = np.concatenate([m.vertices, m.vertices[[1, 2]]])
    el = m.elements.copy()
    el[1:] = np.where(el[1:] == 1, 8, np.where(el[1:] == 2, 9, el[1:]))
    m2 = mesh_from_cells(m, V, el, m.element_patch)
    g = element_groups(m2)
    assert g[0] != g[1] and g[1] == g[2]


# --------------------------------------------------------------------------- r-refinement

def test_r_refinement_moves_lines_toward_the_step(plate):
    sc, mesh, F, B = plate
    m2 = refine_r(sc, mesh, B, max_edge=0.1, strength=4.0)
    assert m2.n_patches == mesh.n_patches
    _check_hierarchy(m2)
    assert len(hanging_vertices(m2)[0]) == 0
    floor = np.nonzero(m2.patch_surface == 0)[0]
    cells = m2.patches[floor]
    xs = m2.vertices[cells][..., 0]
    width = xs.max(axis=1) - xs.min(axis=1)
    cx = m2.patch_centroid[floor, 0]
    near = width[np.abs(cx - 0.5) < 0.1].mean()
    far = width[np.abs(cx - 0.5) > 0.3].mean()
    assert near < 0.7 * 0.1 < far
    # lines along z (parallel to the shadow) do not crowd: z widths stay uniform
    zs = m2.vertices[cells][..., 2]
    assert np.allclose(zs.max(axis=1) - zs.min(axis=1), 0.1, rtol=0.1)
    # and the re-solved moved mesh is no worse a mesh: same total area
    assert np.isclose(m2.patch_area.sum(), mesh.patch_area.sum(), rtol=1e-12)


def test_exact_direct_gather_agrees_with_the_hemicube_and_sees_the_shadow(plate):
    from radiosity.refine.gather import emitter_form_factors

    sc, mesh, _, B = plate
    floor = np.nonzero(mesh.patch_surface == 0)[0]
    em, Fd = emitter_form_factors(mesh, floor, samples=6)
    assert np.all(mesh.patch_surface[em] == 1) and len(em) > 0
    rows = element_rows(mesh, floor, resolution=256).toarray()[:, em]
    x = mesh.element_centroid[floor, 0]
    lit, umbra = x > 0.6, x < 0.4
    assert np.allclose(Fd[lit].sum(axis=1), rows[lit].sum(axis=1), rtol=0.03)
    assert np.all(Fd[umbra] == 0)
    Bh = gather_elements(mesh, B, floor, resolution=256)
    Bx = gather_elements(mesh, B, floor, resolution=RES, direct="exact")
    assert np.allclose(Bx[lit], Bh[lit], rtol=0.04)
    assert np.all(Bx[umbra] == 0)


def _quadtree_mesh(levels=3):
    """A unit square whose corner quadrant is split ``levels`` times: T-vertices on every
    coarse edge beside the finer cells (several per edge, and on two edges of a corner)."""
    cells, verts = [], {}

    def vid(x, y):
        return verts.setdefault((round(x, 12), round(y, 12)), len(verts))

    def add(x, y, s, depth):
        if depth > 0 and x < 0.5 and y < 0.5:
            h = s / 2
            for dx, dy in ((0, 0), (h, 0), (h, h), (0, h)):
                add(x + dx, y + dy, h, depth - 1)
            return
        cells.append([vid(x, y), vid(x + s, y), vid(x + s, y + s), vid(x, y + s)])

    for dx, dy in ((0, 0), (0.5, 0), (0.5, 0.5), (0, 0.5)):
        add(dx, dy, 0.5, levels)
    V = np.array([[x, y, 0.0] for (x, y) in verts])
    el = np.array(cells)
    return Mesh(vertices=V, patches=el.copy(), patch_surface=np.zeros(len(el), np.int64),
                elements=el, element_patch=np.arange(len(el)), surface_names=["s"],
                surface_materials=["m"], reflectance=np.full((1, 3), 0.5),
                emitted_radiance=np.zeros((1, 3)))


def test_fan_conforming_removes_every_t_vertex_and_keeps_area_and_values():
    from radiosity.refine.topology import conforming_fans
    m = _quadtree_mesh()
    assert len(hanging_vertices(m)[0]) > 0
    vals = np.arange(m.n_elements, dtype=float)[:, None] * np.ones(3)
    m2, v2, parent = conforming_fans(m, vals)
    assert len(hanging_vertices(m2)[0]) == 0
    assert np.isclose(m2.element_area.sum(), 1.0, rtol=1e-12)
    assert np.all(m2.element_area > 0)                      # no flat fan triangle
    np.testing.assert_allclose(np.bincount(parent, weights=m2.element_area), m.element_area)
    assert np.all(v2 == vals[parent])
