"""Direct light per lightmap texel over a bake of the reflected light."""

import math

import numpy as np
import pytest

pytest.importorskip("xatlas")

from radiosity.lights import PointLight                       # noqa: E402
from radiosity.meshing import mesh_scene                      # noqa: E402
from radiosity.rays import RayScene                           # noqa: E402
from radiosity.scene import Material, Scene, Surface          # noqa: E402
from radiosity.shading.lightmap import bake_lightmap          # noqa: E402
from radiosity.shading.lightmap_direct import add_direct_light, texel_points  # noqa: E402


def test_texels_of_a_point_lit_plane_get_i_cos_over_d2_and_a_shadow_edge_per_texel():
    rho, intensity, h = 0.5, 4.0, 1.0
    floor = Surface.from_polygons("floor", "m", [[(-2, 0, 2), (2, 0, 2), (2, 0, -2), (-2, 0, -2)]])
    # a small plate half way up casts a shadow much sharper than the 4 x 4 patches
    plate = Surface.from_polygons("plate", "m", [[(-0.3, 0.5, -0.3), (-0.3, 0.5, 0.3),
                                                  (0.3, 0.5, 0.3), (0.3, 0.5, -0.3)]])
    scene = Scene([floor, plate], {"m": Material("m", diffuse=rho)},
                  lights=(PointLight((0, h, 0), intensity),))
    mesh = mesh_scene(scene, patches=16)
    lm = bake_lightmap(mesh, np.zeros((mesh.n_elements, 3)), resolution=128)
    rays = RayScene(mesh.vertices, mesh.elements)
    lit = add_direct_light(lm, scene, mesh, rays, weight=mesh.element_reflectance)
    rows, cols, x, tri = texel_points(lm)
    on_floor = (mesh.element_surface[lm.triangle_element[tri]] == 0) & lm.coverage[rows, cols]
    x = x[on_floor]
    r = np.linalg.norm(x - [0, h, 0], axis=1)
    want = rho / math.pi * intensity * h / r ** 3
    # the plate's shadow on the floor: |x|, |z| < 0.6 (the plate's 0.3 projected from h / 2)
    shade = (np.abs(x[:, 0]) < 0.6) & (np.abs(x[:, 2]) < 0.6)
    near_edge = (np.abs(np.abs(x[:, 0]) - 0.6) < 0.05) | (np.abs(np.abs(x[:, 2]) - 0.6) < 0.05)
    got = lit.image[rows[on_floor], cols[on_floor], 0]
    ok = ~near_edge
    # each texel's point is moved a thousandth of its triangle towards the centre
    assert np.allclose(got[ok & ~shade], want[ok & ~shade], rtol=5e-3)
    assert np.all(got[ok & shade] == 0)
