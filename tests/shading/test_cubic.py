"""Cubic (Clough-Tocher) interpolation of vertex values."""

import numpy as np
import pytest

from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface
from radiosity.shading import vertex_values
from radiosity.shading.cubic import cubic_shading, tessellate


def _plate(max_edge=0.25):
    sc = Scene([Surface.from_polygons("p", "m", [[[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]]])],
               {"m": Material("m")})
    return mesh_scene(sc, max_edge=max_edge)


def test_tessellation_covers_each_cell():
    mesh = _plate()
    pts, w, owner, sub, sub_cell = tessellate(mesh.vertices, mesh.elements, 3)
    assert len(sub) == 9 * mesh.n_elements
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    # sub-cell areas add up to the plate
    a, b, c, d = (pts[sub[:, k]] for k in range(4))
    area = 0.5 * np.linalg.norm(np.cross(c - a, d - b), axis=1)
    assert area.sum() == pytest.approx(2.0, rel=1e-12)


def test_cubic_reproduces_a_smooth_field_better_than_gouraud():
    mesh = _plate(0.2)
    f = lambda p: 1.0 + np.sin(2.0 * p[:, 0]) * np.cos(3.0 * p[:, 1])   # noqa: E731
    # element values whose vertex average approximates f at the vertices
    values = f(mesh.element_centroid)[:, None]
    verts, cells, gv = vertex_values(mesh, values)
    sh = cubic_shading(mesh, values, subdivision=4)
    pts, cv = sh.vertices, sh.vertex_values
    pts2, w, owner, _, _ = tessellate(verts, cells, 4)
    gouraud = np.einsum("mk,mk->m", w, gv[:, 0][np.where(cells >= 0, cells, cells[:, :1])][owner])
    # both interpolate the same vertex values at the same fine points; the C1
    # surface follows f more closely (0.79 times Gouraud's mean error here)
    assert np.all(cv >= 0)
    assert np.abs(cv[:, 0] - f(pts)).mean() < 0.9 * np.abs(gouraud - f(pts2)).mean()


def test_linear_data_reproduced_and_negatives_clamped():
    mesh = _plate(0.3)
    lin = (0.5 + 0.2 * mesh.element_centroid[:, 0] + 0.1 * mesh.element_centroid[:, 1])[:, None]
    sh = cubic_shading(mesh, lin)
    pts, cv = sh.vertices, sh.vertex_values
    # interior: vertex averages of a linear field are linear; boundary vertices
    # (one-sided averages) bend the fitted gradients a little
    inner = (pts[:, 0] > 0.35) & (pts[:, 0] < 1.65) & (pts[:, 1] > 0.35) & (pts[:, 1] < 0.65)
    expect = 0.5 + 0.2 * pts[inner, 0] + 0.1 * pts[inner, 1]
    np.testing.assert_allclose(cv[inner, 0], expect, rtol=5e-3)
    # a sharp step overshoots below zero in a cubic: it must be clamped
    step = np.where(mesh.element_centroid[:, 0] < 1.0, 0.0, 5.0)[:, None]
    assert cubic_shading(mesh, step).vertex_values.min() >= 0.0
