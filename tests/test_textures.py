"""Textured albedo through the solve and the image: energy, texel means, sharp detail."""

import warnings

import numpy as np
import pytest

import radiosity
from radiosity.errors import SceneError
from radiosity.pipeline.runner import solve_scene
from radiosity.lights import DirectionalLight
from radiosity.meshing import mesh_scene
from radiosity.meshing.texture import element_albedo
from radiosity.scene import Camera, Material, Scene, Surface
from radiosity.scene.texture import sample_bilinear


def checker(res=64, squares=8):
    c = np.arange(res) * squares // res
    t = np.zeros((res, res, 3), np.float32)
    t[(c[:, None] + c[None, :]) % 2 == 0] = 1.0
    return t


def floor(material="floor"):
    # the unit square at y = 0 facing up; u = x, v = -z
    s = Surface.from_polygons("floor", material, [[(0, 0, 0), (1, 0, 0), (1, 0, -1), (0, 0, -1)]])
    s.uv = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], float)
    return s


def lit_floor(textured: bool, light_at=(0.15, 0.55)):
    mats = {"floor": Material("floor", diffuse=0.8, texture=checker()) if textured
            else Material("floor", diffuse=0.4),
            "light": Material("light", diffuse=0.5, emission=10.0)}
    x, z = light_at
    light = Surface.from_polygons("light", "light", [[(x, 0.6, -z), (x, 0.6, -z - 0.2),
                                                      (x + 0.2, 0.6, -z - 0.2), (x + 0.2, 0.6, -z)]])
    return Scene([floor(), light], mats)


def test_checkerboard_floor_reflects_as_much_as_an_untextured_floor_of_its_mean_albedo():
    # the checker's mean albedo is 0.8 * 0.5 = 0.4; the light is off-centre, so the
    # white and black squares do not see it alike
    settings = radiosity.Settings(patches=400, element_split=2)
    textured = solve_scene(lit_floor(True), settings)
    plain = solve_scene(lit_floor(False), settings)
    a = textured.surface_radiance()["floor"]
    b = plain.surface_radiance()["floor"]
    assert a == pytest.approx(b, rel=0.03)
    # and the patches see their own squares: white ones reflect far more than black
    rho = textured.mesh.patch_reflectance[textured.mesh.patch_surface == 0, 0]
    assert rho.max() > 0.7 and rho.min() < 0.1


def test_an_elements_reflectance_is_its_texel_mean():
    scene = Scene([floor()], {"floor": Material("floor", diffuse=1.0, texture=checker())})
    mesh = mesh_scene(scene, patches=37, element_split=2)     # cells not aligned to squares
    rho = element_albedo(scene, mesh)[:, 0]
    # reference: the texel mean over each element's rectangle in texture space,
    # from a dense grid of nearest-texel samples (u = x, v = -z)
    tex = scene.materials["floor"].albedo_texture[:, :, 0]
    corners = mesh.vertices[mesh.elements]
    for e in range(mesh.n_elements):
        u0, u1 = corners[e, :, 0].min(), corners[e, :, 0].max()
        v0, v1 = -corners[e, :, 2].max(), -corners[e, :, 2].min()
        u, v = np.meshgrid(np.linspace(u0, u1, 201)[1:-1:2], np.linspace(v0, v1, 201)[1:-1:2])
        col = np.minimum((u * 64).astype(int), 63)
        row = np.minimum(((1 - v) * 64).astype(int), 63)
        # to the sampling error: contrast 0.95 / (2 x 24 samples per side), twice over
        assert rho[e] == pytest.approx(tex[row, col].mean(), abs=0.04)
    assert np.ptp(rho) > 0.3                     # the elements do differ


def test_image_of_a_textured_plane_under_uniform_light_reproduces_the_texture_at_a_coarse_mesh():
    scene = Scene([floor()], {"floor": Material("floor", diffuse=1.0, texture=checker())},
                  lights=(DirectionalLight((0, -1, 0), 3.0),))
    cam = Camera((0.5, 1.0, -0.5), (0.5, 0.0, -0.5), (0, 0, -1), 40, 96, 96)
    result = radiosity.run(scene, radiosity.Settings(patches=4, camera=cam))
    image = result.image[:, :, 0].astype(np.float64)
    # expected: each pixel centre's floor point, its texel (bilinear), times E / pi
    r, u, f = cam.basis()
    h = np.tan(np.radians(cam.fov) / 2)
    px = (np.arange(96) + 0.5) / 96 * 2 - 1
    X, Y = np.meshgrid(px * h, -px * h)
    d = f + X[..., None] * r + Y[..., None] * u
    t = -cam.position[1] / d[..., 1]
    hit = np.asarray(cam.position) + t[..., None] * d
    inside = (hit[..., 0] > 0.02) & (hit[..., 0] < 0.98) & (hit[..., 2] < -0.02) & (hit[..., 2] > -0.98)
    uv = np.stack([hit[..., 0], -hit[..., 2]], axis=-1)[inside]
    expected = sample_bilinear(scene.materials["floor"].albedo_texture, uv)[:, 0] * 3.0 / np.pi
    got = image[inside]
    assert np.corrcoef(got, expected)[0, 1] > 0.95
    # sharp at 4 patches: the squares are white or black, not the patch means
    assert np.mean((got > 0.2 * 3 / np.pi) & (got < 0.75 * 3 / np.pi)) < 0.2
    assert got.mean() == pytest.approx(expected.mean(), rel=0.05)


def test_without_texture_coordinates_a_textured_material_shows_its_colour():
    s = floor()
    s.uv = None
    scene = Scene([s], {"floor": Material("floor", diffuse=0.6, texture=checker())})
    assert not scene.textured
    assert scene.surface_optics()[0][0] == pytest.approx([0.6] * 3)


def test_a_texture_factor_above_one_is_refused():
    with pytest.raises(SceneError, match="must lie in \\[0, 1\\]"):
        Material("m", diffuse=1.5, texture=checker())


def test_two_sided_back_copy_keeps_texture_coordinates_per_corner():
    from radiosity.scene import expand_two_sided

    s = floor()
    s.two_sided = True
    scene = Scene([s], {"floor": Material("floor", diffuse=1.0, texture=checker())})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        two = expand_two_sided(scene)
    front, back = two.surfaces
    # each back corner has the coordinates of the front corner it lies behind
    fp = front.vertices[front.face_vertices]
    bp = back.vertices[back.face_vertices]
    for k in range(len(bp)):
        j = np.argmin(np.linalg.norm(fp - bp[k], axis=1))
        assert back.uv[k] == pytest.approx(front.uv[j])


def test_elements_of_a_textured_patch_reflect_its_irradiance_with_their_own_albedo():
    # patches larger than the checker's squares, each split into 4 elements; the mesh
    # pass's solve, whose emitters light a patch through its form factors (the direct
    # pass's samples the light at each element, so the irradiance varies inside a patch)
    r = solve_scene(lit_floor(True), radiosity.Settings(patches=16, element_split=3,
                                                        image_pass="mesh"))
    m = r.mesh
    on_floor = m.element_surface == 0
    b = r.element_radiance[on_floor, 0] * np.pi
    rho = m.element_reflectance[on_floor, 0]
    patch = m.element_patch[on_floor]
    # one irradiance per patch: B_e / rho_e is the same for the elements of a patch ...
    ratio = np.where(rho > 1e-6, b / np.maximum(rho, 1e-12), np.nan)
    for p in np.unique(patch):
        sel = (patch == p) & np.isfinite(ratio)
        if sel.sum() > 1:
            assert np.ptp(ratio[sel]) <= 1e-9 * ratio[sel].max()
    # ... a black element is black, and the patch's mean of its elements is the patch
    assert np.all(b[rho < 1e-6] <= 1e-12)
    a = m.element_area[on_floor]
    bp = r.patch_radiosity[:, 0]
    for p in np.unique(patch):
        sel = patch == p
        assert (a[sel] * b[sel]).sum() / a[sel].sum() == pytest.approx(bp[p], rel=1e-9)


def test_black_elements_do_not_darken_their_lit_neighbours_in_the_image():
    # a sunlit checker floor meshed finer than its squares: every element is all white or
    # all black, and the white texels must show E rho / pi everywhere, edges included
    scene = Scene([floor()], {"floor": Material("floor", diffuse=0.9, texture=checker(64, 4))},
                  lights=(DirectionalLight((0, -1, 0), 3.0),))
    cam = Camera((0.5, 1.0, -0.5), (0.5, 0.0, -0.5), (0, 0, -1), 40, 96, 96)
    result = radiosity.run(scene, radiosity.Settings(patches=64, camera=cam, spp=1))
    image = result.image[:, :, 0].astype(np.float64)
    want = 0.9 * 3.0 / np.pi
    white = image > 0.5 * want
    assert white.mean() > 0.2
    # all but the pixels that straddle a square's edge (bilinear texels)
    assert np.mean(np.abs(image[white] / want - 1) < 0.02) > 0.8     # was 0.0007
