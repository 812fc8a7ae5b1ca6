"""Closed-form view factors and Lambert's contour integral, against independent computations."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from radiosity.formfactors.closed_forms import (
    coaxial_disks,
    differential_to_rectangle_corner,
    parallel_rectangles,
    perpendicular_rectangles,
)
from radiosity.formfactors.lambert import (
    clip_polygon_to_halfspace,
    contour_sum,
    fast_atan2,
    point_to_polygon,
    point_to_polygons,
)


def _gauss(n, lo, hi):
    x, w = np.polynomial.legendre.leggauss(n)
    return lo + (hi - lo) * (x + 1) / 2, w * (hi - lo) / 2


def _rect(x0, x1, y0, y1, z, up=True):
    """Axis-aligned rectangle in the plane z, front +z (up) or -z."""
    p = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return p if up else p[::-1]


# --------------------------------------------------------------------------
# unit cube values and limits
# --------------------------------------------------------------------------

def test_unit_cube_values():
    assert parallel_rectangles(1, 1, 1) == pytest.approx(0.19982, abs=5e-6)
    assert perpendicular_rectangles(1, 1, 1) == pytest.approx(0.20004, abs=5e-6)
    # one face sees the opposite face and four adjacent ones: the row closes
    total = parallel_rectangles(1, 1, 1) + 4 * perpendicular_rectangles(1, 1, 1)
    assert total == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("a, b, h", [(1.0, 2.0, 0.5), (3.0, 0.4, 2.0), (0.2, 0.3, 5.0)])
def test_box_closure_checks_c14_against_c11(a, b, h):
    # floor a x b of a box of height h: ceiling + 2 walls along a + 2 walls along b = 1
    total = (parallel_rectangles(a, b, h)
             + 2 * perpendicular_rectangles(a, b, h)      # walls sharing the floor's a-edges
             + 2 * perpendicular_rectangles(b, a, h))     # walls sharing the b-edges
    assert total == pytest.approx(1.0, abs=1e-12)


def test_parallel_limits():
    assert parallel_rectangles(1, 1, 1e-6) == pytest.approx(1.0, abs=1e-5)
    c = np.array([50.0, 200.0, 1000.0])
    far = parallel_rectangles(1.0, 2.0, c)
    # far field: F -> A / (pi c^2)
    np.testing.assert_allclose(far, 2.0 / (np.pi * c * c), rtol=3e-3)
    assert np.all(np.diff(parallel_rectangles(1, 1, np.linspace(0.1, 10, 50))) < 0)


def test_broadcasting_and_scalars():
    out = parallel_rectangles(np.array([1.0, 2.0]), 1.0, np.array([[1.0], [2.0]]))
    assert out.shape == (2, 2)
    assert isinstance(parallel_rectangles(1, 1, 1), float)
    assert out[0, 0] == pytest.approx(parallel_rectangles(1, 1, 1))


# --------------------------------------------------------------------------
# C-11 against a brute-force double area integral
# --------------------------------------------------------------------------

@pytest.mark.parametrize("a, b, c", [(1.0, 1.0, 1.0), (2.0, 0.5, 0.7), (1.0, 3.0, 2.0)])
def test_parallel_against_double_area_integral(a, b, c):
    # cos1 cos2 / (pi r^2) = c^2 / (pi r^4): smooth for c > 0, so a tensor
    # Gauss rule over both rectangles converges fast
    xs, wx = _gauss(24, 0, a)
    ys, wy = _gauss(24, 0, b)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    W = np.outer(wx, wy).ravel()
    P = np.stack([X.ravel(), Y.ravel()], axis=1)
    d2 = ((P[:, None, :] - P[None, :, :]) ** 2).sum(-1) + c * c
    K = c * c / (np.pi * d2 * d2)
    F = W @ K @ W / (a * b)
    assert parallel_rectangles(a, b, c) == pytest.approx(F, rel=1e-6)


def test_parallel_against_lambert_over_sender():
    a, b, c = 1.3, 0.8, 0.9
    xs, wx = _gauss(16, 0, a)
    ys, wy = _gauss(16, 0, b)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    F = point_to_polygons(pts, np.tile([0, 0, 1.0], (len(pts), 1)),
                          _rect(0, a, 0, b, c, up=False), np.array([[0, 1, 2, 3]]))[:, 0]
    assert np.outer(wx, wy).ravel() @ F / (a * b) == pytest.approx(parallel_rectangles(a, b, c),
                                                                   rel=1e-9)


# --------------------------------------------------------------------------
# C-14
# --------------------------------------------------------------------------

def _perp_numeric(l, w, h):
    """F from the floor [0, l] x [0, w] (z = 0, +z) to the wall y = 0, 0 <= z <= h (facing +y).

    Nested adaptive quadrature (QUADPACK copes with the log-type behaviour at
    the common edge) of Lambert's factor from each floor point.
    """
    wall = np.array([[0, 0, 0], [0, 0, h], [l, 0, h], [l, 0, 0]], float)
    n = np.array([0, 0, 1.0])

    def inner(y):
        return integrate.quad(lambda x: point_to_polygon([x, y, 0.0], n, wall), 0, l,
                              epsabs=1e-12, epsrel=1e-10, limit=200)[0]

    return integrate.quad(inner, 0, w, epsabs=1e-12, epsrel=1e-10, limit=200)[0] / (l * w)


@pytest.mark.parametrize("l, w, h", [(1.0, 1.0, 1.0), (1.0, 0.4, 2.0), (2.0, 1.5, 0.3)])
def test_perpendicular_against_quadrature(l, w, h):
    wall = np.array([[0, 0, 0], [0, 0, h], [l, 0, h], [l, 0, 0]], float)
    # the wall as written faces +y, towards the floor
    normal = 0.5 * np.cross(wall, np.roll(wall, -1, axis=0)).sum(axis=0)
    assert normal[1] > 0
    assert perpendicular_rectangles(l, w, h) == pytest.approx(_perp_numeric(l, w, h), rel=1e-7)


@given(st.floats(0.05, 20), st.floats(0.05, 20), st.floats(0.05, 20))
@settings(max_examples=60, deadline=None)
def test_perpendicular_reciprocity(l, w, h):
    # A1 F12 = A2 F21 with A1 = l w, A2 = l h
    f12 = perpendicular_rectangles(l, w, h)
    f21 = perpendicular_rectangles(l, h, w)
    assert l * w * f12 == pytest.approx(l * h * f21, rel=1e-9)
    assert 0 < f12 < 0.5


def test_perpendicular_limits():
    # infinitely long strips (l -> inf) sharing an edge: Hottel's crossed strings
    w, h = 0.7, 1.3
    strings = (w + h - math.hypot(w, h)) / (2 * w)
    assert perpendicular_rectangles(1e5, w, h) == pytest.approx(strings, rel=1e-4)
    # a tiny receiver strip next to the edge sees almost nothing
    assert perpendicular_rectangles(1.0, 1.0, 1e-6) < 1e-4


# --------------------------------------------------------------------------
# B-3
# --------------------------------------------------------------------------

@pytest.mark.parametrize("a, b, c", [(1.0, 1.0, 1.0), (2.0, 0.3, 0.5), (0.1, 0.2, 3.0)])
def test_corner_element(a, b, c):
    # kernel cos1 cos2 / (pi r^2) = c^2 / (pi (x^2 + y^2 + c^2)^2) over the rectangle
    ref = integrate.dblquad(lambda y, x: c * c / (np.pi * (x * x + y * y + c * c) ** 2),
                            0, a, 0, b, epsabs=1e-13, epsrel=1e-11)[0]
    assert differential_to_rectangle_corner(a, b, c) == pytest.approx(ref, rel=1e-9)
    lam = point_to_polygon([0, 0, 0], [0, 0, 1], _rect(0, a, 0, b, c, up=False))
    assert lam == pytest.approx(ref, rel=1e-12)


def test_corner_element_limits():
    assert differential_to_rectangle_corner(1e6, 1e6, 1.0) == pytest.approx(0.25, abs=1e-6)
    small = differential_to_rectangle_corner(1e-3, 2e-3, 1.0)
    assert small == pytest.approx(2e-6 / np.pi, rel=1e-5)


def test_corner_superposition_point_above_rectangle():
    # a point above (0.3, 0.6) under a 1 x 2 rectangle: four corner rectangles
    c = 0.8
    parts = sum(differential_to_rectangle_corner(a, b, c) for a in (0.3, 0.7) for b in (0.6, 1.4))
    lam = point_to_polygon([0.3, 0.6, 0], [0, 0, 1], _rect(0, 1, 0, 2, c, up=False))
    assert lam == pytest.approx(parts, rel=1e-12)


# --------------------------------------------------------------------------
# C-41
# --------------------------------------------------------------------------

def _disk(r, z, n, up):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.stack([r * np.cos(t), r * np.sin(t), np.full(n, z)], axis=1)
    return p if up else p[::-1]


@pytest.mark.parametrize("r1, r2, h", [(1.0, 1.0, 1.0), (0.5, 2.0, 1.0), (2.0, 0.3, 0.7)])
def test_coaxial_disks_against_polygonal_disk(r1, r2, h):
    n = 4096
    # scale the polygon to the disk's area, so the only difference is its shape
    rpoly = r2 * math.sqrt(2 * np.pi / (n * math.sin(2 * np.pi / n)))
    disk2 = _disk(rpoly, h, n, up=False)
    rho, w = _gauss(40, 0, r1)
    pts = np.stack([rho, np.zeros_like(rho), np.zeros_like(rho)], axis=1)
    F = np.array([point_to_polygon(p, [0, 0, 1], disk2) for p in pts])
    # rotational symmetry: F_12 = 2 / r1^2 * int_0^r1 rho F(rho) d rho
    ref = 2.0 / r1 ** 2 * (w * rho) @ F
    assert coaxial_disks(r1, r2, h) == pytest.approx(ref, rel=2e-6)


def test_coaxial_disks_reciprocity_and_limits():
    r1, r2, h = np.array([0.3, 1.0, 4.0]), np.array([2.0, 0.5, 1.0]), np.array([1.0, 0.2, 3.0])
    np.testing.assert_allclose(r1 ** 2 * coaxial_disks(r1, r2, h),
                               r2 ** 2 * coaxial_disks(r2, r1, h), rtol=1e-12)
    assert coaxial_disks(1.0, 1.0, 1e-6) == pytest.approx(1.0, abs=1e-5)
    # a small far receiver: F -> r2^2 / h^2 (on axis, a disk element sees pi r2^2 / (pi h^2))
    assert coaxial_disks(1e-3, 1e-3, 1e3) == pytest.approx(1e-12, rel=1e-5)
    # a small receiver where the conjugate form matters (X - sqrt(...) would cancel)
    assert coaxial_disks(1.0, 1e-5, 1.0) > 0


# --------------------------------------------------------------------------
# Lambert: orientation, clipping, closure, the fast atan
# --------------------------------------------------------------------------

def test_orientation_convention():
    front = _rect(-1, 1, -1, 1, 1.0, up=False)      # faces down, towards the origin
    f = point_to_polygon([0, 0, 0], [0, 0, 1], front)
    assert f > 0
    assert point_to_polygon([0, 0, 0], [0, 0, 1], front[::-1]) == pytest.approx(-f)
    # wholly behind the tangent plane: nothing
    assert point_to_polygon([0, 0, 0], [0, 0, -1], front) == 0.0


def test_clipping_partly_behind():
    # a wall x = 1 from z = -1 to 1, facing -x; the element at the origin looks up (+z)
    wall = np.array([[1, -1, -1], [1, -1, 1], [1, 1, 1], [1, 1, -1]], float)
    n = np.array([0, 0, 1.0])
    f = point_to_polygon([0, 0, 0], n, wall)
    # only the upper half is seen: the kernel cos1 cos2 / (pi r^2) over it
    ref = integrate.dblquad(lambda z, y: z * 1.0 / (np.pi * (1 + y * y + z * z) ** 2),
                            -1, 1, 0, 1, epsabs=1e-13, epsrel=1e-11)[0]
    assert f == pytest.approx(ref, rel=1e-9)
    upper = clip_polygon_to_halfspace(wall, [0, 0, 0], n)
    assert upper[:, 2].min() == pytest.approx(0.0)
    assert point_to_polygon([0, 0, 0], n, upper) == pytest.approx(f, rel=1e-14)
    # without clipping the contour sum counts the hidden half with cos < 0
    unclipped = contour_sum(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, wall, 4)
    assert abs(unclipped - ref) > 0.1 * ref


@given(st.floats(0.05, 0.95), st.floats(0.05, 0.95),
       st.floats(0.2, 5), st.floats(0.2, 5), st.floats(0.2, 5))
@settings(max_examples=60, deadline=None)
def test_point_in_closed_box_sees_everything(u, v, a, b, h):
    # an element on the floor of an a x b x h box sees ceiling + 4 walls: sum 1
    p = np.array([u * a, v * b, 0.0])
    n = np.array([0, 0, 1.0])
    faces = [
        _rect(0, a, 0, b, h, up=False),                                      # ceiling
        np.array([[0, 0, 0], [0, 0, h], [a, 0, h], [a, 0, 0]], float),     # y = 0, +y
        np.array([[0, b, 0], [a, b, 0], [a, b, h], [0, b, h]], float),     # y = b, -y
        np.array([[0, 0, 0], [0, b, 0], [0, b, h], [0, 0, h]], float),     # x = 0, +x
        np.array([[a, 0, 0], [a, 0, h], [a, b, h], [a, b, 0]], float),     # x = a, -x
    ]
    parts = [point_to_polygon(p, n, f) for f in faces]
    assert min(parts) > 0
    assert sum(parts) == pytest.approx(1.0, abs=1e-12)


def test_point_to_polygons_matches_single_and_triangles():
    rng = np.random.default_rng(3)
    verts = rng.normal(size=(20, 3)) + [0, 0, 3]
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, -1], [7, 8, 9, 10], [11, 12, 13, -1]])
    pts = rng.normal(size=(6, 3))
    nrm = rng.normal(size=(6, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    F = point_to_polygons(pts, nrm, verts, cells)
    assert F.shape == (6, 4)
    for i in range(6):
        for j, c in enumerate(cells):
            poly = verts[c[c >= 0]]
            assert F[i, j] == pytest.approx(point_to_polygon(pts[i], nrm[i], poly), abs=1e-15)
    with pytest.raises(ValueError):
        point_to_polygons(pts, nrm[:2], verts, cells)


def test_nonconvex_polygon_clip():
    # an L-shaped (non-convex) polygon crossing the tangent plane twice
    L = np.array([[0, 0, 0], [0, 3, 0], [1, 3, 0], [1, 1, 0], [3, 1, 0], [3, 0, 0]], float)
    L -= [1.5, 1.5, 0]
    # tilt into the plane z = x + y + 0.5: the tangent plane z = 0 cuts off the
    # L's corner and leaves its two arm tips, two separate pieces
    L[:, 2] = L[:, 0] + L[:, 1] + 0.5
    n = np.array([0, 0, 1.0])
    clipped = clip_polygon_to_halfspace(L, [0, 0, 0], n)
    assert np.all(clipped[:, 2] >= -1e-15)
    assert len(clipped) > len(L)
    # the same factor as the polygon fanned into triangles, each clipped alone
    tris = [L[[0, 1, 2]], L[[0, 2, 3]], L[[0, 3, 5]], L[[3, 4, 5]]]
    parts = sum(point_to_polygon([0, 0, 0], n, t) for t in tris)
    assert point_to_polygon([0, 0, 0], n, L) == pytest.approx(parts, rel=1e-12)


def test_fast_angle_matches_arctan2():
    rng = np.random.default_rng(0)
    y = np.abs(rng.normal(size=20000)) * np.exp(rng.uniform(-30, 30, 20000))
    x = rng.normal(size=20000) * np.exp(rng.uniform(-30, 30, 20000))
    y[:4] = [0.0, 0.0, 1.0, 1.0]
    x[:4] = [1.0, -1.0, 0.0, -0.0]
    got = np.array([fast_atan2(a, b) for a, b in zip(y, x)])
    np.testing.assert_allclose(got, np.arctan2(y, x), rtol=1e-15, atol=1e-300)
