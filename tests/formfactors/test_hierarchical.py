"""Hierarchical radiosity's links and solve against closed forms, closure and leaks."""

import numpy as np
import pytest

import radiosity
from radiosity.formfactors.closed_forms import parallel_rectangles, perpendicular_rectangles
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface
from radiosity.solvers.hierarchical import solve_hierarchical


def _ray_scene(h):
    return RayScene(*h.root_mesh())


def _solve(scene, **kw):
    h = build_hierarchy(scene)
    sol = solve_hierarchical(h, _ray_scene(h), **kw)
    leaves = h.leaves()
    return h, sol, leaves


def _surface_mean(h, sol, leaves, s):
    sel = h.surface[leaves] == s
    return np.average(sol.radiosity[leaves][sel], weights=h.area[leaves][sel], axis=0)


def _pair(recv, src):
    m = {"r": Material("r", diffuse=(0.5,) * 3),
         "e": Material("e", diffuse=(0.0,) * 3, emission=(1 / np.pi,) * 3)}
    return Scene([Surface.from_polygons("recv", "r", [recv]),
                  Surface.from_polygons("src", "e", [src])], m)


FLOOR = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.]])


@pytest.mark.parametrize("src, exact", [
    (np.array([[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1.]]), parallel_rectangles(1, 1, 1)),
    (np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1.]]), perpendicular_rectangles(1, 1, 1)),
], ids=["parallel", "perpendicular"])
def test_receiver_radiosity_matches_the_closed_form_factor(src, exact):
    # emitted radiosity 1, reflectance 0.5: the receiver's mean B is 0.5 F
    h, sol, leaves = _solve(_pair(FLOOR, src), epsilon=1e-3, min_area=1e-5)
    assert _surface_mean(h, sol, leaves, 0)[0] / 0.5 == pytest.approx(exact, rel=0.01)


def _tiles(z, n, up):
    """The unit square at height z as n x n quads, facing +z when ``up``."""
    out = []
    for i in range(n):
        for j in range(n):
            x0, x1, y0, y1 = i / n, (i + 1) / n, j / n, (j + 1) / n
            p = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
            out.append(p if up else p[::-1])
    return out


def test_far_tiled_plates_are_linked_cluster_to_cluster_and_match_the_closed_form():
    # two unit squares 6 apart, each 256 tiles: an element-only receiver needs a
    # link per receiving tile; clusters receiving need a handful, and the mean
    # irradiance still matches the view factor
    m = {"r": Material("r", diffuse=(0.5,) * 3),
         "e": Material("e", diffuse=(0.0,) * 3, emission=(1 / np.pi,) * 3)}
    scene = Scene([Surface.from_polygons("recv", "r", _tiles(0.0, 16, True)),
                   Surface.from_polygons("src", "e", _tiles(6.0, 16, False))], m)
    h, sol, leaves = _solve(scene, epsilon=1e-3, min_area=1e-6)
    assert _surface_mean(h, sol, leaves, 0)[0] / 0.5 == pytest.approx(
        parallel_rectangles(1, 1, 6), rel=0.015)
    assert len(sol.links.g_recv) > 0 and sol.links.n < 256 / 4


def _box(lo, hi, inward):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [0, 4, 7, 3], [1, 2, 6, 5]]
    return [v[f[::-1] if inward else f] for f in faces]


def test_white_furnace_closed_room_reaches_e_over_one_minus_rho():
    # everything emits 1 and reflects 0.5 in a closed room with a floating block:
    # B = 1 / (1 - 0.5) = 2 everywhere, whatever the form factors' distribution
    m = {"w": Material("w", diffuse=(0.5,) * 3, emission=(1.0 / np.pi,) * 3)}
    scene = Scene([Surface.from_polygons("room", "w", _box((0, 0, 0), (1, 1, 1), True)),
                   Surface.from_polygons("block", "w", _box((0.3, 0.1, 0.3), (0.6, 0.5, 0.6),
                                                            False))], m)
    h, sol, leaves = _solve(scene, epsilon=1e-3, min_area=1e-5)
    for s in range(2):
        assert _surface_mean(h, sol, leaves, s)[0] == pytest.approx(2.0, rel=0.02)


def test_no_light_leaks_into_the_closed_dark_room():
    h, sol, leaves = _solve(radiosity.load("two-rooms"), epsilon=1e-4, min_area=1e-5)
    names = [s.name for s in radiosity.load("two-rooms").surfaces]
    lit = _surface_mean(h, sol, leaves, names.index("lit_room"))
    for dark in ("dark_room", "dark_floor"):
        b = _surface_mean(h, sol, leaves, names.index(dark))
        assert np.all(b <= 1e-4 * lit)


def test_same_seed_same_radiosity_other_seed_close():
    scene = radiosity.load("cornell-box")
    runs = [_solve(scene, epsilon=1e-3, min_area=1e-4, seed=s) for s in (0, 0, 1)]
    (h0, s0, l0), (h1, s1, l1), (h2, s2, l2) = runs
    assert np.array_equal(l0, l1) and np.array_equal(s0.radiosity[l0], s1.radiosity[l1])
    assert not (len(l0) == len(l2) and np.array_equal(s0.radiosity[l0], s2.radiosity[l2]))
    for s in range(len(scene.surfaces)):
        a, b = _surface_mean(h0, s0, l0, s), _surface_mean(h2, s2, l2, s)
        assert np.allclose(a, b, rtol=0.05, atol=1e-3 * a.max())


def test_cornell_box_surfaces_near_the_path_tracer():
    import json
    from pathlib import Path
    ref = json.loads((Path(__file__).resolve().parents[2] / "benchmarks" / "reference"
                      / "cornell_reference.json").read_text())["surfaces"]
    scene = radiosity.load("cornell-box")
    h, sol, leaves = _solve(scene, epsilon=1e-4, min_area=1e-5)
    for s, surf in enumerate(scene.surfaces):
        got = _surface_mean(h, sol, leaves, s) / np.pi
        r = np.array(ref[surf.name]["radiance"])
        assert np.all(np.abs(got - r) <= 0.05 * np.maximum(r, 0.1 * r.max())), surf.name


def test_links_take_at_most_24_bytes_and_refinement_stops_at_the_budget():
    scene = radiosity.load("cornell-box")
    h, sol, _ = _solve(scene, epsilon=1e-4, min_area=1e-5)
    assert sol.links.nbytes() <= 24 * sol.links.n
    assert sol.links.nbytes() / sol.links.n < 13        # element links dominate: 12 bytes
    h2, capped, _ = _solve(scene, epsilon=1e-5, min_area=1e-6, max_links=2000)
    assert capped.capped and capped.links.n <= 1.25 * 2000
