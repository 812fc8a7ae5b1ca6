"""Hierarchical radiosity on clutter: many small parts far below the element floor.

A closed room whose floor carries a grid of small cubes (each face far below the
smallest element the refinement may make): the parts are clusters below the element
floor, linked as one element each, so the links grow with the parts, not with the
pairs of their faces, and the room still balances its power.
"""

import numpy as np

from radiosity.formfactors.hierarchical import LUMINANCE
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface
from radiosity.solvers.hierarchical import solve_hierarchical


def _box_faces(lo, hi, inward):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [0, 4, 7, 3], [1, 2, 6, 5]]
    out = [v[f] for f in faces]
    return [p[::-1] for p in out] if inward else out


def clutter_room(parts_per_side=20, size=0.01):
    """A closed 2 x 2 x 2 room, a 0.5 x 0.5 emitter under the ceiling, and a grid of
    ``parts_per_side``^2 cubes of side ``size`` on the floor."""
    m = {"wall": Material("wall", diffuse=(0.6,) * 3),
         "part": Material("part", diffuse=(0.5,) * 3),
         "lamp": Material("lamp", diffuse=(0.0,) * 3, emission=(5.0,) * 3)}
    room = _box_faces((0, 0, 0), (2, 2, 2), inward=True)
    lamp = np.array([[0.75, 0.75, 1.99], [0.75, 1.25, 1.99], [1.25, 1.25, 1.99],
                     [1.25, 0.75, 1.99]])        # facing down
    parts = []
    for i in range(parts_per_side):
        for j in range(parts_per_side):
            x = 0.2 + 1.6 * i / max(parts_per_side - 1, 1)
            y = 0.2 + 1.6 * j / max(parts_per_side - 1, 1)
            parts += _box_faces((x, y, 0.0), (x + size, y + size, size), inward=False)
    return Scene([Surface.from_polygons("room", "wall", room),
                  Surface.from_polygons("lamp", "lamp", [lamp]),
                  Surface.from_polygons("parts", "part", parts)], m)


def _solve(scene, **kw):
    h = build_hierarchy(scene)
    sol = solve_hierarchical(h, RayScene(*h.root_mesh()), **kw)
    return h, sol


def _balance(h, sol):
    """(absorbed - emitted) / emitted, luminance: a closed room absorbs what it emits."""
    leaves = h.leaves()
    B = sol.radiosity[leaves]
    s = h.surface[leaves]
    a = h.area[leaves]
    E = h.emission[s]
    rho = h.reflectance[s]
    # irradiance H = (B - E) / rho where rho > 0; an emitter of rho 0 absorbs its H,
    # which a closed room's emitter under its ceiling barely receives
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(rho > 0, (B - E) / np.where(rho > 0, rho, 1.0), 0.0)
    absorbed = ((1.0 - rho) * H * a[:, None]).sum(axis=0) @ LUMINANCE
    emitted = (E * a[:, None]).sum(axis=0) @ LUMINANCE
    return absorbed / emitted - 1.0


def test_many_small_parts_refine_to_a_bounded_link_count():
    # 2,500 cubes of 4 mm (15,000 faces of 1.6e-5, each cube's four-face clusters below
    # four times the element floor, 4 x 2.4e-5): the parts take their light as clusters,
    # so the links grow with the parts, not with the pairs of their faces. Measured:
    # 32,581 links (306,288 when every close pair of clusters was split to its faces)
    scene = clutter_room(parts_per_side=50, size=0.004)
    h, sol = _solve(scene, epsilon=1e-4)
    assert sol.links.n < 25 * 2500
    # and the parts are lit: their mean radiosity a fair share of the walls'
    leaves = h.leaves()
    lum = sol.radiosity[leaves] @ LUMINANCE
    s = h.surface[leaves]
    parts = np.average(lum[s == 2], weights=h.area[leaves][s == 2])
    walls = np.average(lum[s == 0], weights=h.area[leaves][s == 0])
    assert 0.3 * walls < parts < 3.0 * walls


def test_clutter_room_balances_its_power_as_before():
    # a closed room absorbs what it emits; the clustered clutter keeps the balance the
    # element links had (-1.26% before, -1.32% after, at epsilon 1e-4; the shortfall
    # is the refinement's, issue 25 item 3)
    scene = clutter_room(parts_per_side=50, size=0.004)
    h, sol = _solve(scene, epsilon=1e-4)
    assert abs(_balance(h, sol)) < 0.02
