"""Closed-cube tests with exact form factors: white furnace and energy balance.

The form factors between axis-aligned rectangles on the faces of the unit cube
come from the closed forms obtained by integrating the kernel
cos(t1) cos(t2) / (pi r^2) four times (the alternating-sum form of Howell's
catalogue entries for parallel and perpendicular rectangles):

* parallel rectangles a distance c apart, u = x - xi, v = y - eta:
  G(u, v) = [u sqrt(v^2+c^2) atan(u / sqrt(v^2+c^2))
             + v sqrt(u^2+c^2) atan(v / sqrt(u^2+c^2))
             - c^2/2 ln(u^2+v^2+c^2)] / (2 pi)
* perpendicular rectangles, y and eta the distances from the common line,
  u = x - xi along it, r^2 = y^2 + eta^2:
  G(u, y, eta) = [u r atan(u / r) + (u^2 - r^2)/4 ln(u^2 + r^2)] / (2 pi)

and A_1 F_12 = sum over the 16 corners (-1)^(i+j+k+l) G. For whole faces this
gives Howell's 0.19982 (opposite) and 0.20004 (adjacent).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from radiosity.solvers import MatrixRows, solve

SIGNS = np.array([(-1) ** (i + j + k + l) for i in (0, 1) for j in (0, 1) for k in (0, 1) for l in (0, 1)])
CORNERS = np.array([(i, j, k, l) for i in (0, 1) for j in (0, 1) for k in (0, 1) for l in (0, 1)])


def _g_parallel(u, v, c):
    a = np.sqrt(v * v + c * c)
    b = np.sqrt(u * u + c * c)
    return (u * a * np.arctan(u / a) + v * b * np.arctan(v / b) - 0.5 * c * c * np.log(u * u + v * v + c * c)) / (2 * np.pi)


def _g_perpendicular(u, y, eta):
    r2 = y * y + eta * eta
    r = np.sqrt(r2)
    q = u * u + r2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(r > 0, u * r * np.arctan(u / np.where(r > 0, r, 1.0)), 0.0)
        # (u^2 - r^2) ln q -> 0 as q -> 0 (a corner shared by both rectangles).
        t2 = np.where(q > 0, 0.25 * (u * u - r2) * np.log(np.where(q > 0, q, 1.0)), 0.0)
    return (t1 + t2) / (2 * np.pi)


def _corner_sum(g, x, y, xi, eta, *extra):
    """sum (-1)^(i+j+k+l) g(x_i - xi_k, y_j or eta_l ...) / area; arrays of (m, 2) ranges."""
    i, j, k, l = CORNERS.T
    xs = x[:, i] - xi[:, k]                     # (m, 16)
    if g is _g_parallel:
        val = g(xs, y[:, j] - eta[:, l], extra[0])
    else:
        val = g(xs, y[:, j], eta[:, l])
    area = (x[:, 1] - x[:, 0]) * (y[:, 1] - y[:, 0])
    return (val * SIGNS).sum(axis=1) / area


def cube(k=1):
    """The unit cube's faces split into k x k squares.

    Returns
    -------
    F : (6k^2, 6k^2) ndarray, row i holding F_ij
    areas : (6k^2,) ndarray
    face : (6k^2,) int, the face (axis * 2 + side) of each patch
    """
    patches = []   # (axis, side, range on first other axis, range on second)
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for side in (0, 1):
            for p in range(k):
                for q in range(k):
                    rng = {others[0]: (p / k, (p + 1) / k), others[1]: (q / k, (q + 1) / k)}
                    patches.append((axis, side, rng))
    n = len(patches)
    F = np.zeros((n, n))
    par_pairs, perp_pairs = [], []
    for a, (ax1, s1, r1) in enumerate(patches):
        for b, (ax2, s2, r2) in enumerate(patches):
            if ax1 == ax2:
                if s1 != s2:
                    o = [t for t in range(3) if t != ax1]
                    par_pairs.append((a, b, r1[o[0]], r1[o[1]], r2[o[0]], r2[o[1]]))
            else:
                common = 3 - ax1 - ax2
                # Distances from the line where the two face planes meet.
                y = sorted(abs(t - s2) for t in r1[ax2])
                eta = sorted(abs(t - s1) for t in r2[ax1])
                perp_pairs.append((a, b, r1[common], y, r2[common], eta))
    for pairs, g in ((par_pairs, _g_parallel), (perp_pairs, _g_perpendicular)):
        a = np.array([p[0] for p in pairs])
        b = np.array([p[1] for p in pairs])
        x, y, xi, eta = (np.array([p[m] for p in pairs], dtype=float) for m in range(2, 6))
        F[a, b] = _corner_sum(g, x, y, xi, eta, 1.0)
    areas = np.full(n, 1.0 / k**2)
    face = np.array([2 * ax + s for ax, s, _ in patches])
    return F, areas, face


def test_cube_form_factors_match_howell():
    F, A, face = cube(1)
    opposite = F[0, 1]
    adjacent = F[0, 2]
    assert opposite == pytest.approx(0.199825, abs=2e-6)
    assert adjacent == pytest.approx(0.200044, abs=2e-6)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("k", [2, 3])
def test_subdivided_cube_is_closed_and_reciprocal(k):
    F, A, face = cube(k)
    assert (F >= 0).all()
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(A[:, None] * F, (A[:, None] * F).T, atol=1e-13)
    # Sub-patch factors add up to the whole-face ones.
    F1, _, _ = cube(1)
    for f1 in range(6):
        for f2 in range(6):
            block = F[np.ix_(face == f1, face == f2)]
            assert block.sum(axis=1).mean() == pytest.approx(F1[f1, f2], abs=1e-12)


METHODS = [
    ("jacobi", {}),
    ("gauss-seidel", {}),
    ("progressive", {}),
    ("progressive", {"selection": "radiosity"}),
    ("progressive-oracle", {}),
    ("direct", {}),
]


def _solve(F, R, E, A, method, options, **kw):
    if method == "progressive-oracle":
        return solve(MatrixRows(F), R, E, method="progressive", areas=A, **options, **kw)
    return solve(sp.csr_matrix(F), R, E, method=method, areas=A, **options, **kw)


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("method, options", METHODS)
def test_white_furnace(k, method, options):
    # Every face emits radiance 1 (radiosity pi) and reflects 90 %: the
    # radiance everywhere is 1 / (1 - 0.9) = 10. Default tolerances.
    F, A, face = cube(k)
    n = len(A)
    E = np.full((n, 3), np.pi)
    R = np.full(n, 0.9)
    sol = _solve(F, R, E, A, method, options)
    assert sol.converged
    np.testing.assert_allclose(sol.radiosity / np.pi, 10.0, rtol=2e-3)


@pytest.mark.parametrize("method, options", METHODS)
def test_energy_balance_one_face_emitting(method, options):
    F, A, face = cube(3)
    E = np.where(face == 3, np.pi, 0.0)
    R = np.full(len(A), 0.5)
    sol = _solve(F, R, E, A, method, options)
    total = (A * sol.radiosity).sum()
    assert total == pytest.approx((A * E).sum() / (1 - 0.5), rel=2e-3)
    # Nothing escapes a closed box: everything not reflected is absorbed.
    absorbed = (A * (1 - R) / R * (sol.radiosity - E)).sum()
    assert absorbed == pytest.approx((A * E).sum(), rel=2e-3)


def test_progressive_ambient_term_improves_early_estimates():
    F, A, face = cube(3)
    E = np.where(face == 3, np.pi, 0.0)
    R = np.where(face % 2 == 0, 0.7, 0.4)
    final = solve(F, R, E, method="direct").radiosity
    for shots in (1, 5, 20, 60):
        sol = solve(F, R, E, method="progressive", areas=A, max_iterations=shots)
        err_plain = np.abs(sol.radiosity - final) @ A
        err_amb = np.abs(sol.display_radiosity(ambient=True) - final) @ A
        assert err_amb < 0.3 * err_plain, shots
        np.testing.assert_array_equal(sol.display_radiosity(ambient=False), sol.radiosity)


def test_ambient_term_is_exact_in_the_white_furnace():
    # A uniform closed box with uniform unshot light: the ambient term is the
    # whole remaining answer, so the display estimate is exact after any shot.
    F, A, face = cube(2)
    n = len(A)
    E = np.full(n, np.pi)
    R = np.full(n, 0.9)
    sol = solve(F, R, E, method="progressive", areas=A, max_iterations=0)
    assert sol.ambient == pytest.approx(np.pi * 1.0 / (1 - 0.9))
    np.testing.assert_allclose(sol.display_radiosity(), 10 * np.pi, rtol=1e-12)
