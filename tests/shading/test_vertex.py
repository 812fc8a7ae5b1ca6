"""Element values to vertex values: area weights, creases, surfaces, flat mode."""

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.geometry import cell_geometry
from radiosity.meshing import Mesh
from radiosity.shading import INTERPOLATIONS, Shading, shade, vertex_values


def make_mesh(vertices, cells, surface=None):
    cells = np.asarray(cells, dtype=np.int64)
    if cells.shape[1] == 3:
        cells = np.concatenate([cells, np.full((len(cells), 1), -1)], axis=1)
    n = len(cells)
    surface = np.zeros(n, np.int64) if surface is None else np.asarray(surface, np.int64)
    ns = int(surface.max()) + 1
    return Mesh(np.asarray(vertices, dtype=np.float64), cells, surface, cells.copy(),
                np.arange(n), [f"s{i}" for i in range(ns)], ["m"] * ns,
                np.full((ns, 3), 0.5), np.zeros((ns, 3)))


def test_area_weighted_average_by_hand():
    # A: unit square (area 1, value 1); B: 2 x 1 (area 2, value 4) to its right;
    # C: triangle on top of A (area 1/2, value 7). All in the plane z = 0.
    v = [(0, 0, 0), (1, 0, 0), (3, 0, 0), (3, 1, 0), (1, 1, 0), (0, 1, 0), (0, 2, 0)]
    cells = [[0, 1, 4, 5], [1, 2, 3, 4], [5, 4, 6, -1]]
    m = make_mesh(v, cells)
    sv, sc, val = vertex_values(m, np.array([1.0, 4.0, 7.0]))
    assert sv.shape == (7, 3) and np.array_equal(sc, m.elements)     # coplanar: no split
    expect = {
        0: 1.0,                                   # A only
        1: (1 * 1 + 2 * 4) / 3,                   # A, B
        2: 4.0, 3: 4.0,                           # B only
        4: (1 * 1 + 2 * 4 + 0.5 * 7) / 3.5,       # A, B, C
        5: (1 * 1 + 0.5 * 7) / 1.5,               # A, C
        6: 7.0,                                   # C only
    }
    for k, want in expect.items():
        assert val[k] == pytest.approx(want, rel=1e-12), k


def test_channels_and_shape_kept():
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
    m = make_mesh(v, [[0, 1, 2, 3]])
    _, _, val = vertex_values(m, np.array([[1.0, 2.0, 3.0]]))
    assert val.shape == (4, 3)
    assert np.allclose(val, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        vertex_values(m, np.ones(2))


def cube_mesh(n=2):
    """Unit cube, one surface, each face an n x n grid of quads, outward CCW."""
    verts, cells, face_of = [], [], []
    index = {}

    def vid(p):
        key = tuple(np.round(p, 9))
        if key not in index:
            index[key] = len(verts)
            verts.append(p)
        return index[key]

    faces = []
    for axis in range(3):
        for side in (0.0, 1.0):
            normal = np.zeros(3)
            normal[axis] = 1.0 if side else -1.0
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            w = np.cross(normal, u)
            origin = np.full(3, 0.5) + 0.5 * normal - 0.5 * u - 0.5 * w
            faces.append((origin, u, w))
    for f, (o, u, w) in enumerate(faces):
        for i in range(n):
            for j in range(n):
                p = [o + u * (i + a) / n + w * (j + b) / n
                     for a, b in ((0, 0), (1, 0), (1, 1), (0, 1))]
                cells.append([vid(q) for q in p])
                face_of.append(f)
    return make_mesh(np.array(verts), cells), np.array(face_of)


def test_cube_creases_split_vertices():
    m, face = cube_mesh(2)
    assert len(m.vertices) == 26
    # Outward normals: the mesh helper must really be consistent for the test to mean anything.
    assert np.allclose(np.abs(m.element_normal).sum(axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", m.element_centroid - 0.5, m.element_normal) > 0)
    vals = face.astype(float) * 10.0
    sv, sc, val = vertex_values(m, vals, crease_angle_deg=30.0)
    # 8 corners x 3 faces + 12 edge midpoints x 2 + 6 face centres = 54
    assert len(sv) == 54
    assert np.array_equal(sv[:26], m.vertices)
    assert np.allclose(sv[sc], m.vertices[m.elements])               # geometry unchanged
    # No averaging across a crease: every corner shows its own face's value.
    assert np.allclose(val[sc], vals[:, None])
    # Each shading vertex is used by elements of one face only.
    for k in range(len(sv)):
        assert len(set(face[np.any(sc == k, axis=1)])) == 1


def test_cube_without_crease_splitting_averages():
    m, face = cube_mesh(2)
    vals = face.astype(float)
    sv, sc, val = vertex_values(m, vals, crease_angle_deg=180.0)
    assert len(sv) == 26 and np.array_equal(sc, m.elements)
    corner = np.nonzero(np.all(np.isin(m.vertices, [0.0, 1.0]), axis=1))[0]
    assert len(corner) == 8
    for v in corner:
        faces = np.unique(face[np.any(m.elements == v, axis=1)])
        assert len(faces) == 3
        # three equal-area elements meet there, one per face
        assert val[v] == pytest.approx(faces.mean(), rel=1e-12)


def test_gentle_fold_is_smooth_sharp_fold_splits():
    # Two unit quads sharing the edge x = 0, folded by 10 degrees.
    a = np.radians(10.0)
    v = [(0, 0, 0), (0, 1, 0), (-1, 1, 0), (-1, 0, 0),
         (np.cos(a), 1, np.sin(a)), (np.cos(a), 0, np.sin(a))]
    m = make_mesh(v, [[0, 1, 2, 3], [0, 5, 4, 1]])
    assert np.degrees(np.arccos(m.element_normal[0] @ m.element_normal[1])) == pytest.approx(10)
    sv, _, val = vertex_values(m, [1.0, 3.0], crease_angle_deg=30.0)
    assert len(sv) == 6 and val[0] == pytest.approx(2.0)
    sv, sc, val = vertex_values(m, [1.0, 3.0], crease_angle_deg=5.0)
    assert len(sv) == 8
    assert np.allclose(val[sc[0]], 1.0) and np.allclose(val[sc[1]], 3.0)


def test_cornell_box_never_averages_across_surfaces_or_creases(cornell_mesh):
    m = cornell_mesh
    # A value that differs between any two surfaces and any two block faces, but
    # not across the slight warp of the measured left wall (two planes 0.7 deg
    # apart, which must average: they are within the crease angle).
    vals = 10.0 * m.element_surface + np.round(m.element_normal, 1) @ np.array([1.0, 2.0, 4.0])
    sv, sc, val = vertex_values(m, vals)
    valid = sc >= 0
    rows = np.nonzero(valid)[0]
    assert np.allclose(val[sc[valid]], vals[rows], atol=1e-9)
    assert len(sv) > len(m.vertices)                  # the blocks' edges were split
    assert np.allclose(sv[sc[valid]], m.vertices[m.elements[valid]])


def test_shade_modes():
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)]
    m = make_mesh(v, [[0, 1, 2, 3], [1, 4, 5, 2]])
    vals = np.array([[1.0, 1, 1], [3.0, 3, 3]])
    flat = shade(m, vals, "flat")
    assert flat.vertex_values is None and np.array_equal(flat.cell_values, vals)
    assert np.array_equal(flat.cells, m.elements) and np.array_equal(flat.cell_element, [0, 1])
    g = shade(m, vals, "gouraud")
    assert g.cell_values is None and np.allclose(g.vertex_values[1], 2.0)
    assert np.array_equal(g.cell_element, [0, 1])
    with pytest.raises(RadiosityError, match=r"unknown interpolation 'bogus' \(use cubic, flat, "
                                             r"gouraud\)"):
        shade(m, vals, "bogus")


def test_every_registered_mode_shades_through_shade():
    """The registry is the one dispatch: flat, gouraud and cubic, each a Shading of the mesh."""
    from radiosity.shading.cubic import cubic_shading

    assert set(INTERPOLATIONS) == {"flat", "gouraud", "cubic"}
    assert INTERPOLATIONS["cubic"] is cubic_shading
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (1, 2, 0)]
    m = make_mesh(v, [[0, 1, 2, 3], [1, 4, 5, 2], [3, 2, 6, -1]])
    vals = np.array([[1.0, 2, 3], [3.0, 2, 1], [2.0, 2, 2]])
    area = m.element_area
    for name in INTERPOLATIONS:
        sh = shade(m, vals, name, crease_angle_deg=30.0)
        assert isinstance(sh, Shading)
        assert (sh.vertex_values is None) != (sh.cell_values is None), name
        assert sh.cells.shape[1] == 4 and len(sh.cell_element) == len(sh.cells)
        # every cell shows part of one element, and together they tile each element
        a, _, _ = cell_geometry(sh.vertices, sh.cells)
        np.testing.assert_allclose(np.bincount(sh.cell_element, weights=a, minlength=3), area,
                                   rtol=1e-12, err_msg=name)
        # the same call through the registry entry directly
        direct = INTERPOLATIONS[name](m, vals, crease_angle_deg=30.0)
        for field in ("vertices", "cells", "vertex_values", "cell_values", "cell_element"):
            x, y = getattr(sh, field), getattr(direct, field)
            assert (x is None and y is None) or np.array_equal(x, y), (name, field)
    cubic = shade(m, vals, "cubic")
    assert len(cubic.cells) == 9 * m.n_elements and np.all(cubic.vertex_values >= 0)


def test_unshared_gives_every_cell_its_own_corners():
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0), (1, 2, 0)]
    m = make_mesh(v, [[0, 1, 2, 3], [1, 4, 5, 2], [3, 2, 6, -1]])
    vals = np.array([[1.0, 2, 3], [3.0, 2, 1], [2.0, 2, 2]])
    for name in ("flat", "gouraud"):
        sh = shade(m, vals, name)
        u = sh.unshared()
        assert len(u.vertices) == 11 and u.vertex_values.shape == (11, 3)
        used = u.cells[u.cells >= 0]
        assert np.array_equal(np.sort(used), np.arange(11))          # no corner shared
        assert np.array_equal(u.vertices[u.cells[:, :3]], sh.vertices[sh.cells[:, :3]])
        assert np.array_equal(u.cells < 0, sh.cells < 0)
    flat = shade(m, vals, "flat").unshared()
    for c in range(3):
        corners = flat.cells[c][flat.cells[c] >= 0]
        assert np.all(flat.vertex_values[corners] == vals[c])


@pytest.fixture(scope="module")
def cornell_mesh(cornell_scene):
    from radiosity.meshing import mesh_scene
    return mesh_scene(cornell_scene, patches=600)
