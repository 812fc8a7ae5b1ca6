"""The Embree wrapper: hits, misses, sides, occlusion, visibility, determinism."""

import numpy as np
import pytest

from radiosity.geometry import triangulate_cells
from radiosity.rays import RayScene


def _two_plates():
    """Cell 0: unit quad at z = 0 facing +z. Cell 1: triangle at z = 1 facing -z."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [0, 1, 1], [1, 0, 1]], float)
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, -1]])
    return v, cells


def test_triangulate_cells_keeps_orientation_and_owner():
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, -1], [7, 8, 9, 10]])
    tris, owner = triangulate_cells(cells)
    assert tris.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [7, 8, 9], [7, 9, 10]]
    assert owner.tolist() == [0, 0, 1, 2, 2]


def test_hits_misses_and_sides():
    rs = RayScene(*_two_plates())
    o = np.array([[0.8, 0.6, 2.0],       # down, beside the triangle (x + y > 1): quad's front
                  [0.25, 0.25, 2.0],     # down: triangle back first (its front faces -z)
                  [0.25, 0.75, -1.0],    # up from below: quad's back
                  [0.25, 0.25, 0.5],     # up between them: triangle's front
                  [3.0, 3.0, 2.0]])      # miss
    d = np.array([[0, 0, -1], [0, 0, -1], [0, 0, 1], [0, 0, 1], [0, 0, -1]], float)
    cell, t, front = rs.intersect(o, d)
    assert cell.tolist() == [0, 1, 0, 1, -1]
    np.testing.assert_allclose(t[:4], [2.0, 1.0, 1.0, 0.5], rtol=1e-6)
    assert np.isinf(t[4])
    assert front.tolist() == [True, False, False, True, False]


def test_quad_halves_report_the_same_cell():
    rs = RayScene(*_two_plates())
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.01, 0.99, size=(500, 2))
    o = np.column_stack([xy, np.full(500, -1.0)])
    cell, t, front = rs.intersect(o, np.array([[0, 0, 1.0]]))
    # every ray crosses the quad from below first, on either of its two triangles
    assert np.all(cell == 0) and not front.any()
    np.testing.assert_allclose(t, 1.0, rtol=1e-6)


def test_tnear_tfar_window():
    rs = RayScene(*_two_plates())
    o = np.array([[0.25, 0.25, -1.0]] * 3)
    d = np.array([[0, 0, 1.0]] * 3)
    cell, t, _ = rs.intersect(o, d, tnear=[0.0, 1.5, 0.0], tfar=[np.inf, np.inf, 0.5])
    assert cell.tolist() == [0, 1, -1]
    np.testing.assert_allclose(t[:2], [1.0, 2.0], rtol=1e-6)
    # directions need not be unit: t is in their units
    cell, t, _ = rs.intersect(o[:1], 2 * d[:1])
    assert cell[0] == 0 and t[0] == pytest.approx(0.5, rel=1e-6)
    with pytest.raises(ValueError):
        rs.intersect(o, d, tnear=-1.0)


def test_occluded_agrees_with_intersect():
    v, cells = _two_plates()
    rs = RayScene(v, cells)
    rng = np.random.default_rng(1)
    o = rng.uniform(-0.5, 1.5, size=(2000, 3))
    d = rng.normal(size=(2000, 3))
    tfar = rng.uniform(0.1, 3.0, size=2000)
    cell, t, _ = rs.intersect(o, d, tfar=tfar)
    occ = rs.occluded(o, d, tfar=tfar)
    # rays ending within float32 rounding of a plate may go either way
    t_hit = rs.intersect(o, d)[1]
    clear = np.abs(t_hit - tfar) > 1e-4
    assert np.array_equal(occ[clear], (cell >= 0)[clear])
    assert occ.any() and not occ.all()


def test_tfar_array_is_not_modified():
    rs = RayScene(*_two_plates())
    o = np.array([[0.25, 0.25, -1.0]], np.float32)
    d = np.array([[0, 0, 1.0]], np.float32)
    tfar = np.array([10.0], np.float32)
    rs.occluded32(o, d, tfar)
    rs.intersect(o, d, tfar=tfar)
    assert tfar[0] == 10.0


def test_visible_between_plates_and_blocker():
    v, cells = _two_plates()
    a = np.array([[0.2, 0.2, 0.0], [0.8, 0.8, 0.0]])
    b = np.array([[0.2, 0.2, 1.0], [0.8, 0.8, 1.0]])
    na = np.array([[0, 0, 1.0]] * 2)
    nb = np.array([[0, 0, -1.0]] * 2)
    # only the two end surfaces: both segments free (the end surfaces are not occluders)
    rs = RayScene(v, cells)
    assert rs.visible(a[:1], b[:1], na[:1], nb[:1]).all()
    # a blocker at z = 0.5 covering x < 0.5
    bv = np.vstack([v, [[-1, -1, 0.5], [0.5, -1, 0.5], [0.5, 2, 0.5], [-1, 2, 0.5]]])
    bc = np.vstack([cells, [[7, 8, 9, 10]]])
    rs = RayScene(bv, bc)
    assert rs.visible(a, b, na, nb).tolist() == [False, True]


def test_visible_grazing_along_a_surface():
    # two points on the same plane: lifted by eps, the segment does not touch it
    v, cells = _two_plates()
    rs = RayScene(v, cells)
    a = np.array([[0.1, 0.5, 0.0]])
    b = np.array([[0.9, 0.5, 0.0]])
    n = np.array([[0, 0, 1.0]])
    assert rs.visible(a, b, n, n).all()
    assert rs.visible(a, a).all()                      # coincident points


def test_no_self_hits_from_lifted_origins():
    # a large coarse floor far from the origin (float32 resolution is coarse there)
    off = np.array([1000.0, 2000.0, 500.0])
    v = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], float) + off
    rs = RayScene(v, np.array([[0, 1, 2, 3]]))
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.uniform(0, 10, 5000), rng.uniform(0, 10, 5000), np.zeros(5000)]) + off
    d = rng.normal(size=(5000, 3))
    d[:, 2] = np.abs(d[:, 2]) + 1e-3                 # into the upper hemisphere
    cell, _, _ = rs.intersect(p + rs.eps * np.array([0, 0, 1.0]), d)
    assert np.all(cell == -1)


def test_chunking_and_repeat_are_deterministic():
    v, cells = _two_plates()
    rng = np.random.default_rng(4)
    o = rng.uniform(-0.5, 1.5, size=(3000, 3))
    d = rng.normal(size=(3000, 3))
    big = RayScene(v, cells)
    small = RayScene(v, cells, chunk_size=7)
    r1 = big.intersect(o, d)
    r2 = small.intersect(o, d)
    r3 = big.intersect(o, d)
    for x, y, z in zip(r1, r2, r3):
        assert np.array_equal(x, y) and np.array_equal(x, z)
    assert np.array_equal(big.occluded(o, d, 1.0), small.occluded(o, d, 1.0))


def test_threaded_occlusion_answers_as_one_thread(monkeypatch):
    import radiosity.rays as rays
    v, cells = _two_plates()
    rng = np.random.default_rng(5)
    n = 3 * (1 << 16) + 17                 # enough for three threads
    o = rng.uniform(-0.5, 1.5, size=(n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    t = np.full(n, 1.5, np.float32)
    scene = RayScene(v, cells)
    monkeypatch.setattr(rays, "THREADS", 1)
    one = scene.occluded32(o, d, t)
    monkeypatch.setattr(rays, "THREADS", 3)
    three = scene.occluded32(o, d, t)
    assert 0 < one.sum() < n and np.array_equal(one, three)


def test_bad_input():
    v, cells = _two_plates()
    with pytest.raises(ValueError):
        RayScene(v, np.array([[0, 1, 99, -1]]))
    with pytest.raises(ValueError):
        RayScene(v, np.zeros((0, 4), int))
