"""Delaunay flips and longest-edge bisection (radiosity.meshing.triangles)."""

import numpy as np
import pytest

from radiosity.meshing.triangles import bisect_longest_edges, delaunay_flips, neighbours
from radiosity.meshing.uniform import _ear_clip, _lattice_triangulate, mesh_scene
from radiosity.scene import Material, Scene, Surface


def _shape(shapes, name):
    return {"comb": lambda: shapes["comb"](6), "star": lambda: shapes["star"](40),
            "L": lambda: np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3.0]])}[name]()


def _signed_areas(uv, tris):
    a, b, c = uv[tris[:, 0]], uv[tris[:, 1]], uv[tris[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _polygon_area(uv):
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def _edges(tris):
    e = np.sort(np.r_[tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]], axis=1)
    return np.unique(e, axis=0, return_counts=True)


def _in_circle(p, a, b, c):
    m = np.array([[a[0] - p[0], a[1] - p[1], (a[0] - p[0]) ** 2 + (a[1] - p[1]) ** 2],
                  [b[0] - p[0], b[1] - p[1], (b[0] - p[0]) ** 2 + (b[1] - p[1]) ** 2],
                  [c[0] - p[0], c[1] - p[1], (c[0] - p[0]) ** 2 + (c[1] - p[1]) ** 2]])
    return np.linalg.det(m)


@pytest.mark.parametrize("name", ["comb", "star", "L"])
def test_flips_give_a_delaunay_triangulation_of_the_same_polygon(name, shapes):
    uv = _shape(shapes, name)
    tris = delaunay_flips(uv, np.asarray(_ear_clip(np.c_[uv, np.zeros(len(uv))])))
    assert np.all(_signed_areas(uv, tris) > 0)
    assert _signed_areas(uv, tris).sum() == pytest.approx(_polygon_area(uv), rel=1e-12)
    edges, counts = _edges(tris)
    boundary = {tuple(sorted((i, (i + 1) % len(uv)))) for i in range(len(uv))}
    assert {tuple(e) for e in edges[counts == 1]} == boundary      # the polygon's own edges
    nbr = neighbours(tris)
    size = np.ptp(uv, axis=0).max()
    for t in range(len(tris)):
        for k in range(3):
            w = nbr[t, k]
            if w < 0:
                continue
            d = [v for v in tris[w] if v not in (tris[t, k], tris[t, (k + 1) % 3])][0]
            assert _in_circle(uv[d], *uv[tris[t]]) <= 1e-9 * size ** 4


def _smallest_angle(uv, tris):
    p = uv[tris]
    ang = []
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        ang.append(np.arccos(np.clip(cos, -1, 1)))
    return np.min(ang)


def test_flips_raise_the_smallest_angle_of_a_comb_ear_clipping(shapes):
    uv = shapes["comb"](40)          # right-angled corners: the boundary forces no sharp angle
    tris = np.asarray(_ear_clip(np.c_[uv, np.zeros(len(uv))]))
    flipped = delaunay_flips(uv, tris)
    assert _smallest_angle(uv, flipped) > 1.5 * _smallest_angle(uv, tris)


def _assert_conforming(points, tris):
    edges, counts = _edges(tris)
    assert counts.max() <= 2
    # no vertex in the interior of an edge (a T-junction)
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    for v in range(len(points)):
        ab = b - a
        t = np.einsum("ij,ij->i", points[v] - a, ab) / np.einsum("ij,ij->i", ab, ab)
        d = np.linalg.norm(a + t[:, None] * ab - points[v], axis=1)
        on = (t > 1e-9) & (t < 1 - 1e-9) & (d < 1e-9)
        assert not on.any()


def test_bisection_bounds_every_edge_keeps_area_and_conforms(shapes):
    uv = shapes["star"](12)
    p = np.c_[uv, np.zeros(len(uv))]
    tris = np.asarray(_ear_clip(p))
    points, fine = bisect_longest_edges(p, tris, 0.2, 10**6)
    e = points[np.roll(fine, -1, axis=1)] - points[fine]
    assert np.linalg.norm(e, axis=2).max() <= 0.2 * (1 + 1e-9)
    assert _signed_areas(points[:, :2], fine).sum() == pytest.approx(_polygon_area(uv), rel=1e-12)
    assert np.all(_signed_areas(points[:, :2], fine) > 0)
    _assert_conforming(points, fine)


def test_bisection_gives_up_past_its_triangle_budget():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    assert bisect_longest_edges(p, np.array([[0, 1, 2]]), 1e-3, 1000) is None


@pytest.mark.parametrize("name, size", [("comb", 30), ("star", 200)])
def test_lattice_triangulation_covers_the_polygon_with_short_edges(name, size, shapes):
    uv = shapes[name](size)
    p = np.c_[uv, np.zeros(len(uv))]
    size = np.ptp(uv, axis=0).max()
    points, tris = _lattice_triangulate(p, 0.02 * size)
    assert np.all(_signed_areas(points[:, :2], tris) > 0)
    assert _signed_areas(points[:, :2], tris).sum() == pytest.approx(_polygon_area(uv), rel=1e-9)
    e = np.linalg.norm(points[np.roll(tris, -1, axis=1)] - points[tris], axis=2)
    assert e.max() <= 2 * 0.02 * size          # bisection finishes the rest
    edges, counts = _edges(tris)
    assert counts.max() <= 2


@pytest.mark.parametrize("shape", ["comb", "star"])
def test_concave_polygon_patch_count_follows_area_and_boundary(shape, shapes):
    # before Delaunay, ear-clipped fans made bisection's count grow with the
    # square of the longest edge (a 125-tooth comb: millions of triangles)
    uv = shapes[shape](125 if shape == "comb" else 1000)
    size = np.ptp(uv, axis=0).max()
    p = np.c_[uv[:, 0], np.zeros(len(uv)), uv[:, 1]][::-1]     # floor, facing up
    scene = Scene([Surface.from_polygons("s", "m", [p])], {"m": Material("m", diffuse=(0.5,) * 3)})
    for max_edge in (0.01 * size, 0.05 * size):
        mesh = mesh_scene(scene, max_edge=max_edge)
        area = abs(_polygon_area(uv))
        perimeter = np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1).sum()
        assert mesh.n_patches <= 4 * area / (0.433 * max_edge ** 2) + 4 * perimeter / max_edge
        assert mesh.patch_area.sum() == pytest.approx(area, rel=1e-9)
