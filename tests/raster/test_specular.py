"""Specular pass: mirrors by geometry, glossy highlights, recursion depth, exact zeros."""

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.meshing import mesh_scene
from radiosity.pipeline.runner import Settings, render_radiance
from radiosity.rays import RayScene
from radiosity.raster import project, render_image
from radiosity.scene import Camera, Material, Scene, Surface
from radiosity.shading import vertex_values
from radiosity.raster.specular import has_specular, specular_image, specular_kind

SIZE = 32


def rect(name, material, corners):
    return Surface.from_polygons(name, material, [corners])


def mirror_scene(flip_wall=False, wall_material="wall"):
    """Floor mirror y = 0 (front +y) in front of a wall z = 2.5 facing the camera."""
    floor = rect("floor", "mirror", [(-1, 0, 0), (-1, 0, 2), (1, 0, 2), (1, 0, 0)])
    wall = [(-1, 0, 2.5), (-1, 1, 2.5), (1, 1, 2.5), (1, 0, 2.5)]
    wall = rect("wall", wall_material, wall[::-1] if flip_wall else wall)
    mats = {"mirror": Material("mirror", diffuse=0.05, specular=0.9, illum=3),
            "wall": Material("wall", diffuse=0.5),
            "lamp": Material("lamp", diffuse=0.0, emission=(3.0, 2.0, 1.0))}
    return Scene([floor, wall], mats)


MIRROR_CAM = Camera((0, 0.6, -0.5), (0, 0.25, 1.5), fov=60, width=SIZE, height=SIZE)


def surface_values(mesh, per_surface):
    return np.asarray(per_surface, dtype=float)[mesh.element_surface]


def test_material_rules():
    assert specular_kind(Material("d", diffuse=0.5)) is None
    assert specular_kind(Material("m", specular=0.9, illum=3)) == "mirror"
    assert specular_kind(Material("m", specular=0.9, illum=5)) == "mirror"
    assert specular_kind(Material("m", specular=0.9, shininess=1000)) == "mirror"
    assert specular_kind(Material("g", specular=0.5, shininess=999, illum=2)) == "glossy"
    assert specular_kind(Material("g", specular=0.5, shininess=20)) == "glossy"
    assert specular_kind(Material("off", specular=0.5, shininess=20, illum=1)) is None
    assert has_specular(mirror_scene())
    plain = Scene([rect("w", "wall", [(0, 0, 0), (1, 0, 0), (1, 1, 0)])],
                  {"wall": Material("wall"), "unused": Material("unused", specular=1.0)})
    assert not has_specular(plain)       # only materials that surfaces use count


def test_mirror_reflects_wall_point_geometrically():
    scene = mirror_scene()
    mesh = mesh_scene(scene, max_edge=0.25)
    wall_L = np.array([1.0, 0.5, 0.25])
    L = surface_values(mesh, [[0.05] * 3, wall_L])
    img = specular_image(scene, mesh, L, MIRROR_CAM, spp=1)
    assert img.shape == (SIZE, SIZE, 3) and img.dtype == np.float32
    # A wall point seen in the mirror appears where its mirror image y -> -y projects.
    for wall_point in [(0.3, 0.5, 2.5), (-0.6, 0.2, 2.5), (0.0, 0.8, 2.5)]:
        image_point = np.array(wall_point) * [1, -1, 1]
        (x, y), = project(MIRROR_CAM, [image_point])[0]
        assert 0 < x < SIZE and 0 < y < SIZE
        assert np.allclose(img[int(y), int(x)], 0.9 * wall_L, rtol=1e-5)
    # Floor points whose reflected ray passes over the wall see the black sky.
    cam = np.array(MIRROR_CAM.position)
    for floor_point in [(0.0, 0.0, 0.3), (0.4, 0.0, 0.5)]:
        p = np.array(floor_point)
        d = p - cam
        r = d * [1, -1, 1]
        y_at_wall = r[1] * (2.5 - p[2]) / r[2]
        assert y_at_wall > 1.0                   # over the wall's top edge
        (x, y), = project(MIRROR_CAM, [p])[0]
        assert 0 < x < SIZE and 0 < y < SIZE
        assert np.all(img[int(y), int(x)] == 0)
    # The wall itself is not specular: nothing there but its reflection's pixels.
    (x, y), = project(MIRROR_CAM, [(0.0, 0.5, 2.5)])[0]
    assert np.all(img[int(y), int(x)] == 0)
    # One-sided: the back of the wall reflects nothing.
    flipped = mirror_scene(flip_wall=True)
    m2 = mesh_scene(flipped, max_edge=0.25)
    img2 = specular_image(flipped, m2, surface_values(m2, [[0.05] * 3, wall_L]),
                          MIRROR_CAM, spp=1)
    assert np.all(img2 == 0)


def test_mirror_image_is_the_reflected_cameras_gouraud_image():
    # The mirror must show exactly what a camera reflected through the mirror
    # plane rasterizes of the wall (left-right flipped: a reflection reverses
    # handedness), Gouraud interpolation included.
    scene = mirror_scene()
    mesh = mesh_scene(scene, max_edge=0.25)
    c = mesh.element_centroid
    L = np.stack([1 + c[:, 1], 1 + 0.5 * c[:, 0], 0.5 + 0.2 * c[:, 1] * c[:, 0]], axis=1)
    L[mesh.element_surface == 0] = 0.05
    ks = 0.9
    img = specular_image(scene, mesh, L, MIRROR_CAM, spp=1)

    flip = np.array([1.0, -1.0, 1.0])
    mirrored = Camera(tuple(np.array(MIRROR_CAM.position) * flip),
                      tuple(np.array(MIRROR_CAM.look_at) * flip), (0, -1, 0),
                      MIRROR_CAM.fov, SIZE, SIZE)
    sv, sc, vals = vertex_values(mesh, L)
    wall_cells = sc[mesh.element_surface == 1]
    ref = ks * render_image(mirrored, sv, wall_cells, vals, spp=1)[:, ::-1]

    both = (img[..., 0] > 0) & (ref[..., 0] > 0)
    inner = both.copy()          # away from the reflection's outline
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner &= np.roll(np.roll(both, dy, 0), dx, 1)
    assert inner.sum() > 60
    assert np.allclose(img[inner], ref[inner], rtol=1e-3, atol=0)
    # interpolated, not flat: the wall's reflection is not piecewise constant
    assert len(np.unique(np.round(img[inner][:, 1], 4))) > 20


def glossy_scene(ns, illum=2):
    plane = rect("plane", "gloss", [(-1.5, 0, -1.5), (-1.5, 0, 1.5), (1.5, 0, 1.5),
                                    (1.5, 0, -1.5)])
    s = 0.2
    lamp = rect("lamp", "lamp", [(-s, 1, 0.5 - s), (s, 1, 0.5 - s), (s, 1, 0.5 + s),
                                 (-s, 1, 0.5 + s)])            # faces down
    mats = {"gloss": Material("gloss", diffuse=0.3, specular=0.5, shininess=ns, illum=illum),
            "lamp": Material("lamp", diffuse=0.0, emission=10.0)}
    return Scene([plane, lamp], mats)


GLOSSY_CAM = Camera((0, 1.5, -2), (0, 0, -0.5), fov=50, width=SIZE, height=SIZE)


def highlight(ns, **kw):
    scene = glossy_scene(ns)
    mesh = mesh_scene(scene, max_edge=0.5)
    L = surface_values(mesh, [[0.1] * 3, [10.0] * 3])
    img = specular_image(scene, mesh, L, GLOSSY_CAM, **kw)
    lum = img[..., 1].astype(float)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE] + 0.5
    tot = lum.sum()
    cx, cy = (lum * xx).sum() / tot, (lum * yy).sum() / tot
    spread = np.sqrt((lum * ((xx - cx) ** 2 + (yy - cy) ** 2)).sum() / tot)
    return img, (cx, cy), spread


def test_glossy_highlight_centred_on_mirror_image_and_spreads_with_lower_shininess():
    (ex, ey), = project(GLOSSY_CAM, [(0, -1, 0.5)])[0]     # the lamp's mirror image
    assert abs(ex - SIZE / 2) < 1 and abs(ey - SIZE / 2) < 1
    spreads, peaks = [], []
    for ns in (1000, 300, 60, 15):                        # 1000: a mirror
        img, (cx, cy), spread = highlight(ns, spp=4, glossy_samples=16)
        assert abs(cx - ex) < 0.5 and abs(cy - ey) < 1.5, (ns, cx, cy)
        spreads.append(spread)
        peaks.append(img[..., 1].max())
    assert peaks[0] == pytest.approx(0.5 * 10.0)           # mirror: Ks * L_lamp
    assert all(a < b for a, b in zip(spreads, spreads[1:])), spreads
    assert all(a > b for a, b in zip(peaks, peaks[1:])), peaks
    assert spreads[-1] > 2 * spreads[0]


def test_glossy_estimator_is_ks_times_mean_radiance():
    # In a uniform environment (every surface radiance 1), a sharp lobe seen
    # near the normal stays above the horizon: every sample sees 1, so the
    # estimate is exactly Ks, with no noise.
    scene = box_scene({"floor": "gloss"}, {"gloss": Material("gloss", diffuse=0.2,
                                                             specular=0.4, shininess=100)})
    mesh = mesh_scene(scene, max_edge=0.5)
    cam = Camera((0, 0.9, 0.05), (0, -1, 0), up=(0, 0, 1), fov=40, width=16, height=16)
    img = specular_image(scene, mesh, np.ones((mesh.n_elements, 3)), cam, max_depth=1,
                         glossy_samples=8)
    assert np.allclose(img, 0.4, rtol=1e-6)
    # Glossy in glossy: every face glossy (Ks 1/2), two reflections see about
    # 1/2 + 1/4 (a sharp lobe loses little below the horizon), never more.
    names = ["floor", "ceiling", "left", "right", "back", "front"]
    scene = box_scene({n: "gloss" for n in names},
                      {"gloss": Material("gloss", diffuse=0.2, specular=0.5, shininess=500)})
    mesh = mesh_scene(scene, max_edge=1.0)
    cam = Camera((0.1, 0.2, -0.7), (0.3, -0.2, 1.0), fov=70, width=16, height=16)
    img = specular_image(scene, mesh, np.ones((mesh.n_elements, 3)), cam, max_depth=2,
                         spp=1, glossy_samples=4)
    assert np.all(img <= 0.75 + 1e-6)
    assert img.mean() == pytest.approx(0.75, rel=0.01)


def box_scene(special, extra_materials, half=1.0):
    """Closed cube [-half, half]^3, faces pointing inward; ``special`` maps face -> material."""
    h = half
    faces = {
        "floor": [(-h, -h, -h), (-h, -h, h), (h, -h, h), (h, -h, -h)],
        "ceiling": [(-h, h, -h), (h, h, -h), (h, h, h), (-h, h, h)],
        "left": [(-h, -h, -h), (-h, h, -h), (-h, h, h), (-h, -h, h)],
        "right": [(h, -h, -h), (h, -h, h), (h, h, h), (h, h, -h)],
        "back": [(-h, -h, h), (-h, h, h), (h, h, h), (h, -h, h)],
        "front": [(-h, -h, -h), (h, -h, -h), (h, h, -h), (-h, h, -h)],
    }
    mats = {"white": Material("white", diffuse=0.5), **extra_materials}
    surfaces = [rect(n, special.get(n, "white"), p) for n, p in faces.items()]
    scene = Scene(surfaces, mats)
    for s in scene.surfaces:                      # all inward
        assert np.dot(s.area_vectors[0], -s.vertices.mean(axis=0)) > 0
    return scene


def test_recursion_depth_in_a_box_of_mirrors():
    # Every face a mirror (Ks 1/2) of radiance 1: a path of D reflections sees
    # 1/2 + 1/4 + ... + 1/2^D everywhere.
    names = ["floor", "ceiling", "left", "right", "back", "front"]
    scene = box_scene({n: "mirror" for n in names},
                      {"mirror": Material("mirror", diffuse=0.1, specular=0.5, illum=3)})
    mesh = mesh_scene(scene, max_edge=1.0)
    cam = Camera((0.1, 0.2, -0.7), (0.3, -0.2, 1.0), fov=70, width=16, height=16)
    L = np.ones((mesh.n_elements, 3))
    rs = RayScene(mesh.vertices, mesh.elements)
    assert np.all(specular_image(scene, mesh, L, cam, max_depth=0) == 0)
    for depth in (1, 2, 3, 5):
        img = specular_image(scene, mesh, L, cam, max_depth=depth, spp=1, ray_scene=rs)
        want = 1.0 - 0.5 ** depth
        ok = np.isclose(img, want, rtol=1e-6)
        assert ok.mean() > 0.99, (depth, ok.mean())


def test_primary_visibility_agrees_with_the_rasterizer():
    # Mirror floor in a box of radiance 1: the specular image is Ks times the
    # fraction of each pixel's samples that land on the floor, which the
    # rasterizer gives by drawing the floor's elements as 1 and the rest as 0.
    scene = box_scene({"floor": "mirror"},
                      {"mirror": Material("mirror", diffuse=0.1, specular=0.5, illum=3)})
    mesh = mesh_scene(scene, max_edge=0.5)
    cam = Camera((0.2, 0.5, -0.9), (-0.1, -0.6, 0.8), fov=70, width=SIZE, height=SIZE)
    img = specular_image(scene, mesh, np.ones((mesh.n_elements, 3)), cam, spp=4, max_depth=1)
    on_floor = (mesh.element_surface == 0).astype(float)
    cover = render_image(cam, mesh.vertices, mesh.elements, None, spp=4,
                         flat_values=on_floor)[..., 0]
    assert 0.2 < cover.mean() < 0.8
    diff = np.abs(img[..., 0] / 0.5 - cover)
    # any disagreement is a sample on the floor's outline (a silhouette)
    edge = (cover > 0) & (cover < 1)
    near_edge = edge.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near_edge |= np.roll(np.roll(edge, dy, 0), dx, 1)
    assert np.all(diff[~near_edge] < 1e-6)
    assert (diff > 1e-6).sum() <= 3


def test_no_specular_gives_exactly_the_diffuse_image():
    for scene in (mirror_scene(), glossy_scene(20.0)):
        plain = Scene(scene.surfaces, {k: Material(k, diffuse=m.diffuse, emission=m.emission)
                                       for k, m in scene.materials.items()})
        off = Scene(scene.surfaces, {k: Material(k, diffuse=m.diffuse, emission=m.emission,
                                                 specular=m.specular, shininess=m.shininess,
                                                 illum=1)
                                     for k, m in scene.materials.items()})
        for sc in (plain, off):
            assert not has_specular(sc)
            mesh = mesh_scene(sc, max_edge=0.5)
            L = np.random.default_rng(0).random((mesh.n_elements, 3))
            settings = Settings(camera=MIRROR_CAM, spp=4)
            diffuse = render_radiance(sc, mesh, L[mesh.element_patch], settings, L)
            spec = specular_image(sc, mesh, L, MIRROR_CAM, spp=settings.render.spp)
            assert spec.shape == diffuse.shape and spec.dtype == np.float32
            assert np.all(spec == 0)
            assert np.array_equal(diffuse + spec, diffuse)


def test_deterministic_with_a_seed_and_reusable_ray_scene():
    scene = glossy_scene(40.0)
    mesh = mesh_scene(scene, max_edge=0.5)
    L = surface_values(mesh, [[0.1] * 3, [10.0] * 3])
    a = specular_image(scene, mesh, L, GLOSSY_CAM, seed=3, glossy_samples=5)
    b = specular_image(scene, mesh, L, GLOSSY_CAM, seed=3, glossy_samples=5,
                       ray_scene=RayScene(mesh.vertices, mesh.elements))
    c = specular_image(scene, mesh, L, GLOSSY_CAM, seed=4, glossy_samples=5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert abs(float(a.sum()) - float(c.sum())) < 0.1 * float(a.sum())


def test_bad_arguments():
    scene = mirror_scene()
    mesh = mesh_scene(scene, max_edge=0.5)
    L = np.ones((mesh.n_elements, 3))
    with pytest.raises(ValueError):
        specular_image(scene, mesh, L[:-1], MIRROR_CAM)
    with pytest.raises(ValueError):
        specular_image(scene, mesh, L, MIRROR_CAM, ray_scene=RayScene(mesh.vertices,
                                                                      mesh.patches[:1]))
    with pytest.raises(RadiosityError):
        specular_image(scene, mesh, L, MIRROR_CAM, max_depth=-1)
    with pytest.raises(RadiosityError):
        specular_image(scene, mesh, L, MIRROR_CAM, glossy_samples=0)
    with pytest.raises(RadiosityError):
        specular_image(scene, mesh, L, MIRROR_CAM, spp=0)
