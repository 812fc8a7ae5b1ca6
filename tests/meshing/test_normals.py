"""Shading normals for the view pass: smooth across a tessellated sphere's facets,
sharp across a cube's edges, the surface's own normals where it has them."""

import numpy as np
import pytest

from radiosity.meshing import mesh_scene
from radiosity.meshing.normals import ShadingNormals, corner_normals
from radiosity.scene import Material, Scene, Surface


def uv_sphere(n_lat=10, n_lon=20):
    th = np.linspace(0, np.pi, n_lat + 1)
    ph = np.linspace(0, 2 * np.pi, n_lon + 1)[:-1]
    verts = [(0, 0, 1)] + [(np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t))
                           for t in th[1:-1] for p in ph] + [(0, 0, -1)]
    ring = lambda i, j: 1 + i * n_lon + j % n_lon           # noqa: E731
    tris = [(0, ring(0, j), ring(0, j + 1)) for j in range(n_lon)]
    for i in range(n_lat - 2):
        for j in range(n_lon):
            tris += [(ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)),
                     (ring(i, j), ring(i + 1, j + 1), ring(i, j + 1))]
    last = len(verts) - 1
    tris += [(ring(n_lat - 2, j), last, ring(n_lat - 2, j + 1)) for j in range(n_lon)]
    return Surface.from_triangles("ball", "m", np.array(verts, float), tris)


def along_equator_band(mesh, k=400):
    """Points on the mesh's facets along a circle of latitude 20 degrees north, and their elements."""
    phi = np.linspace(0.05, 2 * np.pi - 0.05, k)
    d = np.stack([np.cos(phi) * np.cos(0.35), np.sin(phi) * np.cos(0.35),
                  np.full(k, np.sin(0.35))], axis=1)
    from radiosity.rays import RayScene
    rays = RayScene(mesh.vertices, mesh.elements)
    cell, t, _ = rays.intersect(np.zeros((k, 3)), d)
    return cell, t[:, None] * d, d


def test_a_tessellated_spheres_shading_normal_is_continuous_and_near_the_true_normal():
    scene = Scene([uv_sphere()], {"m": Material("m")})
    mesh = mesh_scene(scene, patches=len(scene.surfaces[0].face_offsets))
    cell, pts, radial = along_equator_band(mesh)
    assert np.all(cell >= 0)
    facet = mesh.element_normal[cell]
    smooth = ShadingNormals(scene, mesh)(cell, pts)
    # facet normals jump at every edge crossed (18 degrees of longitude apart);
    # interpolated ones change little between neighbouring points
    step = lambda n: np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[1:], n[:-1]), -1, 1)))  # noqa: E731
    assert step(facet).max() > 10
    assert step(smooth).max() < 2.5
    # and lie nearer the sphere's true normal than the facets do
    err = lambda n: np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, radial), -1, 1)))  # noqa: E731
    assert err(smooth).max() < 0.5 * err(facet).max()


def test_a_cube_keeps_its_sharp_edges():
    cube = []
    for axis in range(3):
        for sign in (-1, 1):
            q = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], float)
            if sign < 0:
                q = q[::-1]
            p = np.insert(q, axis, sign, axis=1)
            if axis == 1:
                p = p[::-1]
            cube.append(p)
    s = Surface.from_polygons("cube", "m", cube)
    n = corner_normals(s)
    face = np.repeat(np.arange(6), 4)
    av = s.area_vectors
    assert n == pytest.approx(av[face] / np.linalg.norm(av[face], axis=1, keepdims=True))


def test_a_surfaces_own_normals_are_used_and_interpolated():
    # a flat square whose file normals tilt 30 degrees towards +x at x = 1
    s = Surface.from_polygons("sq", "m", [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    tilt = np.radians(30)
    s.normals = np.array([(0, 1, 0), (np.sin(tilt), np.cos(tilt), 0),
                          (np.sin(tilt), np.cos(tilt), 0), (0, 1, 0)])
    scene = Scene([s], {"m": Material("m")})
    mesh = mesh_scene(scene, patches=16)
    x = np.linspace(0.05, 0.95, 7)
    pts = np.stack([x, np.zeros(7), np.full(7, -0.5)], axis=1)
    from radiosity.rays import RayScene
    cell, _, _ = RayScene(mesh.vertices, mesh.elements).intersect(pts + [0, 1, 0], np.tile([0, -1, 0], (7, 1)))
    n = ShadingNormals(scene, mesh)(cell, pts)
    expect = (1 - x)[:, None] * [0, 1, 0] + x[:, None] * [np.sin(tilt), np.cos(tilt), 0]
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    assert n == pytest.approx(expect, abs=1e-6)
