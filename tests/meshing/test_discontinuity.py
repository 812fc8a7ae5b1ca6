"""Discontinuity meshing: contact lines, shadow lines, and meshes that follow them."""

from __future__ import annotations

import numpy as np
import pytest

from radiosity.meshing.discontinuity import (DiscontinuityLine, contact_lines,
                                             discontinuity_lines, discontinuity_mesh,
                                             edges_on_line, shadow_lines)
from radiosity.meshing.uniform import max_edge_for_patches
from radiosity.refine import refine_h
from radiosity.refine.topology import element_groups, hanging_vertices
from radiosity.scene import Material, Scene, Surface

SNAP = 0.011      # lines are met to within 0.01 of the edge length


@pytest.fixture(scope="module")
def cornell(cornell_scene):
    sc = cornell_scene
    lines = discontinuity_lines(sc)
    h = max_edge_for_patches(sc, 300)
    mesh = discontinuity_mesh(sc, max_edge=h, lines=lines)
    return sc, lines, h, mesh


def _covered(mesh, line, tol):
    """Length of the line covered by element edges lying on it (one side)."""
    e = edges_on_line(mesh, line, tol)
    if not len(e):
        return 0.0
    a, b = np.asarray(line.a), np.asarray(line.b)
    d = (b - a) / np.linalg.norm(b - a)
    t = np.sort((e - a) @ d, axis=1)
    # union of the intervals
    t = t[np.argsort(t[:, 0])]
    total, lo, hi = 0.0, t[0, 0], t[0, 1]
    for s, f in t[1:]:
        if s > hi:
            total += hi - lo
            lo, hi = s, f
        else:
            hi = max(hi, f)
    return total + hi - lo


def _block_bottom(sc, name):
    s = sc.surface(name)
    pts = s.vertices[np.abs(s.vertices[:, 1]) < 1e-9]
    return np.unique(np.round(pts, 6), axis=0)


def test_contacts_are_the_block_footprints_and_the_light_outline(cornell_scene):
    sc = cornell_scene
    lines = contact_lines(sc)
    floor = sc.surfaces.index(sc.surface("floor"))
    ceiling = sc.surfaces.index(sc.surface("ceiling"))
    on_floor = [ln for ln in lines if ln.surface == floor]
    assert len(on_floor) == 8
    ends = np.unique(np.round([p for ln in on_floor for p in (ln.a, ln.b)], 6), axis=0)
    corners = np.concatenate([_block_bottom(sc, "short_block"), _block_bottom(sc, "tall_block")])
    assert len(ends) == 8
    assert np.allclose(np.sort(ends, axis=0), np.sort(corners, axis=0))
    on_ceiling = [ln for ln in lines if ln.surface == ceiling]
    assert sorted(round(ln.length, 6) for ln in on_ceiling) == [105.0, 105.0, 130.0, 130.0]
    for ln in on_ceiling:                     # projected onto the ceiling's plane
        assert ln.a[1] == pytest.approx(548.8) and ln.b[1] == pytest.approx(548.8)
    assert all(ln.kind == "contact" for ln in lines)
    # nothing along the room's own corners (they are surface boundaries already)
    assert len(lines) == 12


def test_mesh_hierarchy_is_valid(cornell):
    sc, _, _, mesh = cornell
    areas = np.array([s.area for s in sc.surfaces])
    assert np.allclose(mesh.surface_area(), areas, rtol=1e-9, atol=0)
    pa = np.bincount(mesh.element_patch, weights=mesh.element_area, minlength=mesh.n_patches)
    assert np.allclose(pa, mesh.patch_area, rtol=1e-9)
    assert np.all(mesh.patch_area > 0)
    assert np.array_equal(mesh.element_surface, mesh.patch_surface[mesh.element_patch])
    assert len(hanging_vertices(mesh)[0]) == 0
    assert len(hanging_vertices(mesh, mesh.patches)[0]) == 0
    # cells are convex and counter-clockwise about their surface's normal
    for cells, normal in ((mesh.patches, mesh.patch_normal),):
        p = mesh.vertices[np.where(cells >= 0, cells, cells[:, :1])]
        nxt = np.roll(p, -1, axis=1)
        quad = cells[:, 3] >= 0
        e = nxt - p
        turn = np.einsum("nkj,nj->nk", np.cross(e, np.roll(e, -1, axis=1)), normal)
        assert np.all(turn[quad] > 0)
        assert np.all(turn[~quad][:, :2] > 0)


def test_element_split_nests_in_patches(cornell):
    sc, lines, h, _ = cornell
    mesh = discontinuity_mesh(sc, max_edge=2 * h, lines=lines, element_split=2)
    assert mesh.n_elements == 4 * mesh.n_patches
    pa = np.bincount(mesh.element_patch, weights=mesh.element_area, minlength=mesh.n_patches)
    assert np.allclose(pa, mesh.patch_area, rtol=1e-9)
    assert len(hanging_vertices(mesh)[0]) == 0


def test_footprints_are_mesh_lines(cornell):
    sc, lines, h, mesh = cornell
    floor = sc.surfaces.index(sc.surface("floor"))
    for ln in lines:
        if ln.kind == "contact" and ln.surface == floor:
            assert _covered(mesh, ln, SNAP * h) == pytest.approx(ln.length, rel=1e-6)


def test_the_floor_under_a_block_shares_no_vertex_with_the_floor_around_it(cornell):
    sc, _, _, mesh = cornell
    floor = sc.surfaces.index(sc.surface("floor"))
    sel = np.nonzero(mesh.element_surface == floor)[0]
    g = element_groups(mesh)[sel]
    c = mesh.element_centroid[sel]
    fp = _block_bottom(sc, "short_block")[:, [0, 2]]
    centre = fp.mean(axis=0)
    ang = np.arctan2(fp[:, 1] - centre[1], fp[:, 0] - centre[0])
    poly = fp[np.argsort(ang)]
    inside = np.ones(len(sel), dtype=bool)
    for k in range(4):
        e = poly[(k + 1) % 4] - poly[k]
        r = c[:, [0, 2]] - poly[k]
        inside &= e[0] * r[:, 1] - e[1] * r[:, 0] > 0
    assert inside.any() and (~inside).any()
    assert not set(g[inside]) & set(g[~inside])
    assert len(set(g[inside])) == 1


def test_shadow_lines_include_a_light_corner_through_a_block_edge(cornell):
    sc, lines, h, mesh = cornell
    floor = sc.surfaces.index(sc.surface("floor"))
    shadows = [ln for ln in lines if ln.kind == "shadow" and ln.surface == floor]
    assert len(shadows) >= 8
    # light corner (213, 548.3, 227) and the short block's top edge from (130, 165, 65)
    # to (82, 165, 225): its side face below looks away from the corner, the top
    # toward it, so the edge is a silhouette and its shadow from the corner is an
    # umbra/penumbra edge on the floor
    v = np.array([213.0, 548.8 - 0.5, 227.0])
    a, b = np.array([130.0, 165, 65]), np.array([82.0, 165, 225])
    s = v[1] / (v[1] - 165.0)
    pa, pb = v + s * (a - v), v + s * (b - v)
    d = (pb - pa) / np.linalg.norm(pb - pa)

    def dist(p):
        r = np.asarray(p) - pa
        return np.linalg.norm(r - (r @ d) * d)

    match = [ln for ln in shadows if dist(ln.a) < 0.5 and dist(ln.b) < 0.5 and ln.length > 20]
    assert match
    # and the mesh has element edges along it
    best = max(match, key=lambda ln: ln.length)
    assert _covered(mesh, best, SNAP * h * 1.01) > 0.8 * best.length


def test_long_shadow_lines_are_mesh_lines(cornell):
    sc, lines, h, mesh = cornell
    long_ = [ln for ln in lines if ln.kind == "shadow" and ln.length > 1.5 * h]
    assert len(long_) > 10
    covered = [_covered(mesh, ln, SNAP * h * 1.01) / ln.length for ln in long_]
    assert np.median(covered) > 0.95
    assert min(covered) > 0.5


def _plate_scene():
    floor = Surface.from_polygons("floor", "white", [[(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)]])
    light = Surface.from_polygons("light", "light",
                                  [[(0.4, 1, -0.5), (0.6, 1, -0.5), (0.6, 1, 1.5), (0.4, 1, 1.5)]])
    occ = Surface.from_polygons("occluder", "white",
                                [[(-0.5, 0.2, -0.5), (-0.5, 0.2, 1.5), (0.5, 0.2, 1.5),
                                  (0.5, 0.2, -0.5)]])
    mats = {"white": Material("white", diffuse=(0.5, 0.5, 0.5)),
            "light": Material("light", emission=(1.0, 1.0, 1.0))}
    return Scene([floor, light, occ], mats)


def test_umbra_and_penumbra_edges_of_a_plate():
    sc = _plate_scene()
    lines = shadow_lines(sc)
    on_floor = [ln for ln in lines if ln.surface == 0]
    xs = sorted({round(x, 9) for ln in on_floor for x in (ln.a[0], ln.b[0])})
    # the light's edges x = 0.6 and 0.4 through the occluder edge x = 0.5 at a
    # quarter of the way down: umbra edge x = 0.475, outer penumbra edge 0.525
    assert xs == pytest.approx([0.475, 0.525])
    for ln in on_floor:
        assert abs(ln.a[0] - ln.b[0]) < 1e-9              # straight across the plate
        assert ln.length == pytest.approx(1.0)
    # the occluder's far edges cast nothing onto the plate; its top is lit whole
    assert all(ln.surface == 0 for ln in lines)
    mesh = discontinuity_mesh(sc, max_edge=0.1, lines=lines)
    for ln in on_floor:
        assert _covered(mesh, ln, 1e-9) == pytest.approx(1.0)


def test_untraced_candidates_are_a_superset():
    sc = _plate_scene()
    traced = shadow_lines(sc)
    raw = shadow_lines(sc, trace=False)
    assert len(raw) >= len(traced)


def test_h_refinement_on_a_discontinuity_mesh(cornell):
    from radiosity.formfactors import form_factors
    from radiosity.solvers import solve

    sc, lines, h, _ = cornell
    mesh = discontinuity_mesh(sc, max_edge=2 * h, lines=lines)
    F = form_factors(mesh, "hemicube", resolution=32)
    sol = solve(F, mesh.patch_reflectance, mesh.patch_emitted_radiosity, method="gauss-seidel",
                tol=1e-4, areas=mesh.patch_area)
    B = np.asarray(sol.radiosity).reshape(mesh.n_patches, -1)
    m2, Be = refine_h(mesh, B, threshold=0.3, max_level=1, resolution=32,
                      max_elements=mesh.n_elements + 150)
    assert mesh.n_elements < m2.n_elements <= mesh.n_elements + 150
    assert np.allclose(m2.surface_area(), mesh.surface_area(), rtol=1e-9)
    assert len(hanging_vertices(m2)[0]) == 0
    # the region under each block stays apart
    floor = sc.surfaces.index(sc.surface("floor"))
    g = element_groups(m2)[m2.element_surface == floor]
    assert len(set(g)) == 3


def test_bad_sizes_are_refused():
    from radiosity.errors import SceneError

    sc = _plate_scene()
    with pytest.raises(SceneError):
        discontinuity_mesh(sc, max_edge=0.1, patches=10)
    with pytest.raises(SceneError):
        discontinuity_mesh(sc, max_edge=-1.0, lines=[])
    ln = DiscontinuityLine(0, 0, (0.5, 0, 0), (0.5, 0, 1), "shadow")
    mesh = discontinuity_mesh(sc, max_edge=0.3, lines=[ln])
    assert _covered(mesh, ln, 1e-9) == pytest.approx(1.0)


def test_large_scenes_fall_back_to_uniform(monkeypatch):
    import radiosity.meshing.discontinuity as D
    import radiosity.meshing.shadows as S

    sc = _plate_scene()
    monkeypatch.setattr(D, "_MAX_FACES", 2)
    with pytest.warns(UserWarning, match="discontinuity meshing skipped"):
        assert D.discontinuity_lines(sc) == []
    monkeypatch.setattr(D, "_MAX_FACES", 2000)
    monkeypatch.setattr(S, "_MAX_EVENTS", 10)
    with pytest.warns(UserWarning, match="shadow lines skipped"):
        assert S.shadow_lines(sc) == []


def _lit_by(lights, occluder_size=0.2):
    floor = Surface.from_polygons("floor", "white", [[(-2, 0, -2), (-2, 0, 2), (2, 0, 2), (2, 0, -2)]])
    h = occluder_size
    occ = Surface.from_polygons("plate", "white",
                                [[(-h, 0.5, -h), (-h, 0.5, h), (h, 0.5, h), (h, 0.5, -h)]])
    mats = {"white": Material("white", diffuse=(0.5, 0.5, 0.5))}
    sc = Scene([floor, occ], mats)
    sc.lights = tuple(lights)
    return sc


def test_a_point_lights_shadow_lines_are_the_plate_projected_from_it():
    from radiosity.lights import PointLight
    # light at (0.1, 2, 0): the plate at height 0.5 projects onto the floor scaled by
    # 2 / 1.5 about the light's foot, its corners at +-0.2 -> foot + (+-0.2 - foot) 4/3
    sc = _lit_by([PointLight(position=(0.1, 2.0, 0.0), intensity=1.0)])
    lines = [ln for ln in shadow_lines(sc) if ln.surface == 0]
    assert len(lines) == 4
    xs = sorted({round(0.1 + (x - 0.1) * 4 / 3, 9) for x in (-0.2, 0.2)})
    zs = sorted({round(z * 4 / 3, 9) for z in (-0.2, 0.2)})
    total = 0.0
    for ln in lines:
        a, b = np.array(ln.a), np.array(ln.b)
        on_x = any(abs(a[0] - x) < 1e-6 and abs(b[0] - x) < 1e-6 for x in xs)
        on_z = any(abs(a[2] - z) < 1e-6 and abs(b[2] - z) < 1e-6 for z in zs)
        assert on_x or on_z
        total += ln.length
    assert total == pytest.approx(4 * 0.4 * 4 / 3, rel=1e-6)


def test_a_suns_shadow_lines_are_the_plate_shifted_along_its_light():
    from radiosity.lights import DirectionalLight
    # light travelling along (1, -2, 0) / |.|: the plate at height 0.5 casts its
    # outline shifted by +0.25 in x, the same size
    sc = _lit_by([DirectionalLight(direction=(1.0, -2.0, 0.0), irradiance=1.0)])
    lines = [ln for ln in shadow_lines(sc) if ln.surface == 0]
    assert len(lines) == 4
    ends = np.array([p for ln in lines for p in (ln.a, ln.b)])
    assert ends[:, 0].min() == pytest.approx(-0.2 + 0.25, abs=1e-5)
    assert ends[:, 0].max() == pytest.approx(0.2 + 0.25, abs=1e-5)
    assert sum(ln.length for ln in lines) == pytest.approx(1.6, rel=1e-5)


def test_a_spots_cone_lines_are_circles_on_the_floor_below_it():
    from radiosity.lights import SpotLight
    from radiosity.meshing.shadows import cone_lines
    # straight down from height 2: the cones meet the floor in circles of radius 2 tan(angle)
    spot = SpotLight(position=(0.0, 2.0, 0.0), direction=(0, -1, 0), intensity=1.0,
                     inner_deg=20.0, outer_deg=35.0)
    sc = _lit_by([spot])
    lines = [ln for ln in cone_lines(sc) if ln.surface == 0]
    ends = np.array([p for ln in lines for p in (ln.a, ln.b)])
    r = np.hypot(ends[:, 0], ends[:, 2])
    radii = 2 * np.tan(np.radians([20.0, 35.0]))
    assert np.all(np.min(np.abs(r[:, None] - radii[None, :]), axis=1) < 1e-9)
    np.testing.assert_allclose(ends[:, 1], 0.0, atol=1e-12)
    # chords of each circle, 48 a turn: their total length is the inscribed polygon's
    total = sum(ln.length for ln in lines)
    assert total == pytest.approx(sum(2 * 48 * R * np.sin(np.pi / 48) for R in radii), rel=1e-9)
    # the plate above the floor is lit from below-behind: turned away, no lines on it
    assert all(ln.surface == 0 for ln in cone_lines(sc))


def test_the_discontinuity_mesh_follows_a_spots_outer_cone():
    from radiosity.lights import SpotLight
    from radiosity.meshing.shadows import cone_lines
    spot = SpotLight(position=(0.3, 2.0, 0.0), direction=(0, -1, 0), intensity=1.0,
                     inner_deg=0.0, outer_deg=30.0)
    sc = _lit_by([spot])
    lines = [ln for ln in cone_lines(sc) if ln.surface == 0]
    assert len(lines) == 48                     # no inner cone: one circle
    mesh = discontinuity_mesh(sc, max_edge=0.5, contacts=False)
    # cell corners within snap x max_edge of a line are moved onto it
    covered = [_covered(mesh, ln, 0.05 * 0.5 * 1.01) / ln.length for ln in lines]
    assert np.median(covered) > 0.99
    assert min(covered) > 0.8                  # where the plate's shadow lines cross it
