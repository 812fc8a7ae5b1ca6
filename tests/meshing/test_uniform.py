import math

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.geometry import cell_edges
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface


def _scene(*surfaces):
    return Scene(list(surfaces), {"m": Material("m")})


def _edges(cells):
    """Undirected edges of tri/quad cells with multiplicity, as (k, 2) sorted pairs."""
    out = []
    for c in cells:
        n = 4 if c[3] >= 0 else 3
        for k in range(n):
            a, b = c[k], c[(k + 1) % n]
            out.append((min(a, b), max(a, b)))
    return out


def _edge_lengths(mesh, cells):
    """Length of every edge of tri/quad cells, (N, 4); a triangle's fourth is nan."""
    c, k, a, b = cell_edges(cells)
    out = np.full(np.shape(cells), np.nan)
    out[c, k] = np.linalg.norm(mesh.vertices[b] - mesh.vertices[a], axis=1)
    return out


def _boundary_length(mesh, cells):
    from collections import Counter
    cnt = Counter(_edges(cells))
    return sum(np.linalg.norm(mesh.vertices[a] - mesh.vertices[b])
               for (a, b), k in cnt.items() if k == 1)


@pytest.mark.parametrize("max_edge", [200.0, 61.0, 25.0])
def test_area_preserved_and_max_edge(cornell_scene, max_edge):
    mesh = mesh_scene(cornell_scene, max_edge=max_edge)
    areas = mesh.surface_area()
    for s, surf in enumerate(cornell_scene.surfaces):
        assert areas[s] == pytest.approx(surf.area, rel=1e-9)
    assert mesh.patch_area.sum() == pytest.approx(cornell_scene.total_area, rel=1e-9)
    assert np.nanmax(_edge_lengths(mesh, mesh.patches)) <= max_edge * (1 + 1e-9)


@pytest.mark.parametrize("target", [300, 1000, 3000, 10000])
def test_patch_count_near_target(cornell_scene, target):
    mesh = mesh_scene(cornell_scene, patches=target)
    assert abs(mesh.n_patches - target) <= 0.05 * target


def test_elements_nest_in_patches(cornell_scene):
    mesh = mesh_scene(cornell_scene, max_edge=100.0, element_split=3)
    assert mesh.n_elements == 9 * mesh.n_patches
    per_patch = np.bincount(mesh.element_patch, weights=mesh.element_area,
                            minlength=mesh.n_patches)
    np.testing.assert_allclose(per_patch, mesh.patch_area, rtol=1e-9)
    # each element's centroid lies in its patch's plane
    d = ((mesh.element_centroid - mesh.patch_centroid[mesh.element_patch])
         * mesh.patch_normal[mesh.element_patch]).sum(axis=1)
    assert np.abs(d).max() < 1e-6


def test_conforming_within_surface(cornell_scene):
    """No T-junctions: edges used by one cell only trace the surface outline."""
    mesh = mesh_scene(cornell_scene, max_edge=40.0, element_split=2)
    for s, surf in enumerate(cornell_scene.surfaces):
        if surf.n_faces != 1 and s != [x.name for x in cornell_scene.surfaces].index("left_wall"):
            continue
        sel = mesh.patch_surface == s
        poly = surf.vertices[surf.face_vertices]
        perimeter = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum()
        if surf.name == "left_wall":   # two triangles: the outline is the quad's
            quad = surf.vertices
            perimeter = np.linalg.norm(np.roll(quad, -1, axis=0) - quad, axis=1).sum()
        assert _boundary_length(mesh, mesh.patches[sel]) == pytest.approx(perimeter, rel=1e-9)
        esel = sel[mesh.element_patch]
        assert _boundary_length(mesh, mesh.elements[esel]) == pytest.approx(perimeter, rel=1e-9)


def test_quads_stay_quads_and_are_well_shaped(cornell_scene):
    mesh = mesh_scene(cornell_scene, max_edge=30.0)
    names = mesh.surface_names
    quads = mesh.patches[:, 3] >= 0
    floor = mesh.patch_surface == names.index("floor")
    left = mesh.patch_surface == names.index("left_wall")
    assert quads[floor].all()          # a planar quad meshes into quads
    assert not quads[left].any()       # the warped left wall is triangulated
    e = _edge_lengths(mesh, mesh.patches)
    eq = e[quads]
    assert (eq.max(axis=1) / eq.min(axis=1)).max() < 2.5


def test_triangles_bounded_angles():
    """Rivara bisection keeps the smallest angle above half the input's."""
    tri = Surface.from_triangles("t", "m", [[0, 0, 0], [3, 0, 0], [0.4, 2, 0]], [[0, 1, 2]])
    mesh = mesh_scene(_scene(tri), max_edge=0.1)
    v = mesh.vertices[mesh.patches[:, :3]]

    def min_angle(p):
        out = []
        for k in range(3):
            a, b = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
            cos = (a * b).sum(1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
            out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
        return np.min(out, axis=0)

    input_min = min_angle(np.array([[[0, 0, 0], [3, 0, 0], [0.4, 2, 0]]], float))[0]
    assert min_angle(v).min() >= input_min / 2 - 1e-9
    assert np.nanmax(_edge_lengths(mesh, mesh.patches)) <= 0.1 * (1 + 1e-9)
    assert mesh.patch_area.sum() == pytest.approx(3.0, rel=1e-9)


def test_concave_polygon_area():
    # an L-shaped hexagon, area 3
    L = Surface.from_polygons("L", "m", [[[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0],
                                          [1, 2, 0], [0, 2, 0]]])
    mesh = mesh_scene(_scene(L), max_edge=0.3)
    assert mesh.patch_area.sum() == pytest.approx(3.0, rel=1e-9)
    # every patch faces +z: the triangulation kept the orientation
    assert np.allclose(mesh.patch_normal, [0, 0, 1])
    # no patch centroid in the notch
    c = mesh.patch_centroid
    assert not np.any((c[:, 0] > 1) & (c[:, 1] > 1))


def test_orientation_kept(cornell_scene):
    mesh = mesh_scene(cornell_scene, max_edge=100.0)
    floor = mesh.patch_surface == mesh.surface_names.index("floor")
    assert np.allclose(mesh.patch_normal[floor], [0, 1, 0])
    light = mesh.patch_surface == mesh.surface_names.index("light")
    assert np.allclose(mesh.patch_normal[light], [0, -1, 0])


def test_bad_sizes(cornell_scene):
    with pytest.raises(RadiosityError):
        mesh_scene(cornell_scene, max_edge=-1.0)
    with pytest.raises(RadiosityError):
        mesh_scene(cornell_scene, max_edge=math.nan)
    with pytest.raises(RadiosityError):
        mesh_scene(cornell_scene, patches=0)
    with pytest.raises(RadiosityError):
        mesh_scene(cornell_scene, max_edge=10.0, patches=10)


def test_patch_target_below_the_polygon_count_gives_the_coarsest_mesh(cornell_scene):
    n_polys = sum(s.n_faces for s in cornell_scene.surfaces)
    mesh = mesh_scene(cornell_scene, patches=3)
    assert n_polys <= mesh.n_patches <= 2 * n_polys


# --- triangulating big polygons -------------------------------------------------

def _check_triangulation(uv):
    from radiosity.meshing.uniform import _ear_clip
    p = np.c_[uv, np.zeros(len(uv))]
    tris = np.asarray(_ear_clip(p))
    assert len(tris) == len(p) - 2
    a, b, c = uv[tris[:, 0]], uv[tris[:, 1]], uv[tris[:, 2]]
    signed = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                    - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    x, y = uv[:, 0], uv[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert np.all(signed > 0)                     # none inverted, none empty
    assert signed.sum() == pytest.approx(area, rel=1e-9)


@pytest.mark.parametrize("shape", ["comb", "star", "star_cw"])
def test_big_polygons_triangulate_with_their_area(shape, shapes):
    # 20,000 corners: ear clipping that is quadratic takes minutes here
    comb, star = shapes["comb"], shapes["star"]
    uv = {"comb": lambda: comb(5000), "star": lambda: star(20000),
          "star_cw": lambda: star(20000)[::-1]}[shape]()
    if shape == "star_cw":        # clockwise: triangles follow the polygon's own side
        uv = uv[:, ::-1]
    _check_triangulation(uv)


def test_small_concave_polygons_still_triangulate(shapes):
    for uv in (shapes["comb"](3), shapes["star"](10), np.array([[0, 0], [2, 0], [2, 2], [1, 1], [0, 2.0]])):
        _check_triangulation(uv)


def test_indexed_ear_clip_on_small_polygons(shapes):
    from radiosity.meshing.uniform import _ear_clip_indexed
    for uv in (shapes["comb"](3), shapes["star"](10), np.array([[0, 0], [2, 0], [2, 2], [1, 1], [0, 2.0]]),
               np.array([[0, 0], [1, 0], [1, 1.0]])):
        tris = _ear_clip_indexed(uv)
        assert len(tris) == len(uv) - 2
        a, b, c = uv[tris[:, 0]], uv[tris[:, 1]], uv[tris[:, 2]]
        signed = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                        - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        x, y = uv[:, 0], uv[:, 1]
        assert np.all(signed > 0)
        assert signed.sum() == pytest.approx(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
