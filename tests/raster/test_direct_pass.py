"""The direct image pass: direct light per pixel sample over the solution's reflected light."""

import math

import numpy as np
import pytest

from radiosity.formfactors.closed_forms import differential_to_rectangle_corner
from radiosity.lights import PointLight
from radiosity.pipeline.options import OptionsError
from radiosity.pipeline.runner import Settings, run
from radiosity.raster.camera import Projection
from radiosity.scene import Camera, Material, Scene, Surface


def _plane_hits(camera, y0=0.0):
    """(H, W, 3) points where each pixel centre's ray meets the plane y = y0."""
    proj = Projection.from_camera(camera)
    py, px = np.mgrid[0:camera.height, 0:camera.width] + 0.5
    d = proj.pixel_rays(np.stack([px.ravel(), py.ravel()], axis=1))
    o = np.asarray(camera.position, float)
    t = (y0 - o[1]) / d[:, 1]
    return (o + t[:, None] * d).reshape(camera.height, camera.width, 3)


def test_a_point_light_over_a_plane_gives_i_cos_over_d2_in_every_pixel():
    rho, intensity, h = 0.5, 4.0, 1.0
    floor = Surface.from_polygons("floor", "m", [[(-3, 0, 3), (3, 0, 3), (3, 0, -3), (-3, 0, -3)]])
    cam = Camera((0.3, 2.0, 0.2), (0, 0, 0), fov=60, width=16, height=16)
    scene = Scene([floor], {"m": Material("m", diffuse=rho)}, cam,
                  lights=(PointLight((0, h, 0), intensity),))
    image = run(scene, Settings(patches=4, spp=1, method="exact")).image
    x = _plane_hits(cam)
    r = np.linalg.norm(x - [0, h, 0], axis=-1)
    want = rho / math.pi * intensity * h / r ** 3
    # coarse mesh (4 patches): one plane has no bounce, so the mesh adds nothing
    assert np.allclose(image[..., 0], want, rtol=5e-4)


def _rectangle_factor(px, pz, x0, x1, z0, z1, h):
    """pi x the form factor from points (px, pz) under a parallel rectangle at height h."""
    def corner(dx, dz):
        return np.sign(dx) * np.sign(dz) * differential_to_rectangle_corner(
            np.maximum(np.abs(dx), 1e-300), np.maximum(np.abs(dz), 1e-300), h)
    return math.pi * (corner(x1 - px, z1 - pz) - corner(x0 - px, z1 - pz)
                      - corner(x1 - px, z0 - pz) + corner(x0 - px, z0 - pz))


def test_a_square_emitter_over_a_parallel_plate_gives_the_point_to_polygon_form_factor():
    rho, le, h = 0.6, 5.0, 1.0
    plate = Surface.from_polygons("plate", "m", [[(-2, 0, 2), (2, 0, 2), (2, 0, -2), (-2, 0, -2)]])
    # the light faces down (its corners clockwise seen from above)
    light = Surface.from_polygons("light", "e", [[(-0.5, h, -0.5), (0.5, h, -0.5),
                                                  (0.5, h, 0.5), (-0.5, h, 0.5)]])
    cam = Camera((0.2, 0.6, 0.1), (0.1, 0, 0), fov=90, width=16, height=16)
    scene = Scene([plate, light], {"m": Material("m", diffuse=rho),
                                   "e": Material("e", diffuse=0.0, emission=le)}, cam)
    image = run(scene, Settings(patches=8, spp=1, method="exact")).image
    x = _plane_hits(cam)
    on = (np.abs(x[..., 0]) < 2) & (np.abs(x[..., 2]) < 2)
    want = rho / math.pi * le * _rectangle_factor(x[..., 0], x[..., 2], -0.5, 0.5, -0.5, 0.5, h)
    # the plate's light reflected onto the black light goes nowhere: the image is direct only
    assert on.all()
    assert np.allclose(image[..., 0], want, rtol=5e-4)


def test_the_white_furnace_balances_with_the_split(closed_box):
    rho, le = 0.5, 1.0
    sc = closed_box(rho, None)
    sc.materials["m"] = Material("m", diffuse=rho, emission=le)
    image = run(sc, Settings(patches=24, spp=4, method="exact")).image
    # every surface emits and reflects the same: L = Le / (1 - rho) everywhere
    assert np.allclose(image, le / (1 - rho), rtol=2e-3)


def test_the_direct_pass_is_deterministic_and_follows_the_seed(cornell_scene):
    kw = dict(patches=100, spp=4, camera=Camera((278, 273, -800), (278, 273, 0), fov=39.3,
                                                width=24, height=24))
    a = run(cornell_scene, Settings(**kw)).image
    b = run(cornell_scene, Settings(**kw)).image
    c = run(cornell_scene, Settings(seed=1, **kw)).image
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_the_mesh_pass_draws_the_solution_and_the_direct_pass_differs_only_by_sampling(
        cornell_scene):
    cam = Camera((278, 273, -800), (278, 273, 0), fov=39.3, width=24, height=24)
    mesh = run(cornell_scene, Settings(patches=300, spp=4, camera=cam, image_pass="mesh")).image
    direct = run(cornell_scene, Settings(patches=300, spp=4, camera=cam)).image
    # both show the same room: the means agree to the mesh's error, pixels do not
    assert abs(direct.mean() / mesh.mean() - 1) < 0.05
    assert not np.allclose(direct, mesh, rtol=1e-3)


@pytest.mark.parametrize("options", [dict(image_pass="both"), dict(light_samples=0),
                                     dict(final_gather=-1)])
def test_bad_image_pass_options_are_refused(options):
    with pytest.raises(OptionsError):
        Settings(**options)
