"""The element and cluster hierarchy (radiosity.meshing.hierarchy)."""

import numpy as np

import radiosity
from radiosity.meshing.hierarchy import CLUSTER_LEAF, build_hierarchy, subdivide


def test_roots_cover_the_scene_and_clusters_nest():
    scene = radiosity.load("office:3")
    h = build_hierarchy(scene)
    n = h.n_roots
    assert h.area[:n].sum() == np.float64(h.cl_area[0])
    assert abs(h.area[:n].sum() - scene.total_area) <= 1e-9 * scene.total_area
    assert h.cl_first[0] == 0 and h.cl_last[0] == n
    for c in range(len(h.cl_first)):
        a, b = h.cl_first[c], h.cl_last[c]
        lo, hi = h.corners[a:b].reshape(-1, 3).min(axis=0), h.corners[a:b].reshape(-1, 3).max(axis=0)
        assert np.all(lo >= h.cl_lo[c] - 1e-9) and np.all(hi <= h.cl_hi[c] + 1e-9)
        if h.cl_left[c] < 0:
            assert 1 <= b - a <= CLUSTER_LEAF
        else:
            l, r = h.cl_left[c], h.cl_right[c]
            assert (h.cl_first[l], h.cl_last[l], h.cl_last[r]) == (a, h.cl_first[r], b)
            assert abs(h.cl_area[c] - h.cl_area[l] - h.cl_area[r]) <= 1e-9 * h.cl_area[c]


def test_children_tile_their_parent():
    h = build_hierarchy(radiosity.load("cornell-box"))
    h.reserve(8)
    tri = int(np.flatnonzero(~h.is_quad[:h.n_roots])[0])
    quad = int(np.flatnonzero(h.is_quad[:h.n_roots])[0])
    for e in (tri, quad):
        n0 = h.n
        h.n = subdivide(h.corners, h.is_quad, h.area, h.normal, h.centroid, h.parent, h.child,
                        h.surface, e, h.n)
        kids = np.arange(n0, h.n)
        assert len(kids) == 4 and h.child[e] == n0 and np.all(h.parent[kids] == e)
        assert abs(h.area[kids].sum() - h.area[e]) <= 1e-9 * h.area[e]
        assert np.allclose(h.normal[kids], h.normal[e], atol=1e-9)
        assert np.allclose((h.centroid[kids] * h.area[kids, None]).sum(0) / h.area[e],
                           h.centroid[e])
