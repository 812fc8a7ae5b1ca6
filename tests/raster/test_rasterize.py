"""Projection and rasterization: coverage, fill rule, z-buffer, clipping, interpolation."""

import numpy as np
import pytest

from radiosity.errors import RadiosityError
from radiosity.raster import Projection, project, render_image, sample_offsets
from radiosity.scene import Camera

# Eye at the origin looking down +z. Right-handed look-at: right = forward x up
# = -x, so camera-space (x, y, z) is world (-x, y, z). fov 90 on 8 px gives a
# focal length of 4 px: pixel = (4 - 4 X / Z, 4 - 4 Y / Z) for world (X, Y, Z).
CAM8 = Camera((0, 0, 0), (0, 0, 1), (0, 1, 0), fov=90.0, width=8, height=8)


def world(xc, yc, z):
    """World point at camera-space (xc, yc, z) for the cameras above."""
    return (-xc, yc, z)


def quad(x0, x1, y0, y1, z):
    """Front-facing (counter-clockwise seen from the eye) camera-space rectangle."""
    return [world(x0, y0, z), world(x1, y0, z), world(x1, y1, z), world(x0, y1, z)]


def draw(camera, polys, values=None, spp=1, flat=None):
    verts = np.array([p for poly in polys for p in poly], dtype=float)
    cells, k = [], 0
    for poly in polys:
        cells.append(list(range(k, k + len(poly))) + [-1] * (4 - len(poly)))
        k += len(poly)
    if values is None and flat is None:
        values = np.ones((len(verts), 3))
    return render_image(camera, verts, np.array(cells), values, spp=spp, flat_values=flat)


def test_projection_by_hand():
    px, depth = project(CAM8, [world(0.5, 0.5, 1.0), world(0, 0, 2.0), world(-1, -0.5, 2.0)])
    assert np.allclose(px, [[6, 2], [4, 4], [2, 5]])
    assert np.allclose(depth, [1, 2, 2])
    # The default Cornell box camera sees the red wall (x ~ 555) on the left.
    cb = Camera((278, 273, -800), (278, 273, -799), fov=39.3076, width=100, height=100)
    (xr, _), (xg, _) = project(cb, [(555, 273, 0), (0, 273, 0)])[0]
    assert xr < 50 < xg
    proj = Projection.from_camera(CAM8)
    d = proj.pixel_rays([[6, 2]])[0]
    assert np.allclose(d, np.array(world(0.5, 0.5, 1.0)) / np.sqrt(1.5))


def test_single_quad_covers_expected_pixels():
    cam = Camera((0, 0, 0), (0, 0, 1), (0, 1, 0), fov=90.0, width=64, height=64)
    f = 32.0
    x0, x1, y0, y1, z = 0.1, 0.4, -0.2, 0.3, 2.0
    img = draw(cam, [quad(x0, x1, y0, y1, z)], spp=1)
    # pixel x in [32 + f x0 / z, 32 + f x1 / z], pixel y in [32 - f y1 / z, 32 - f y0 / z]
    c = np.arange(64) + 0.5
    cols = (c > 32 + f * x0 / z) & (c < 32 + f * x1 / z)
    rows = (c > 32 - f * y1 / z) & (c < 32 - f * y0 / z)
    expect = rows[:, None] & cols[None, :]
    assert expect.sum() == 4 * 8
    assert img.shape == (64, 64, 3) and img.dtype == np.float32
    assert np.array_equal(img[..., 0] == 1.0, expect)
    assert np.all(img[~expect] == 0.0)


def test_back_face_is_black_but_occludes():
    front = quad(-1.5, 1.5, -1.5, 1.5, 2.0)
    back = quad(-0.25, 0.25, -0.25, 0.25, 1.0)[::-1]             # nearer, reversed
    img_back = draw(CAM8, [back], spp=1)
    assert np.all(img_back == 0)
    img = draw(CAM8, [front, back], spp=1)
    assert img[4, 4, 0] == 0.0 and img[4, 2, 0] == 1.0             # hole where the back is


def test_shared_edges_drawn_exactly_once():
    # Edges run exactly through sample positions (pixel centres) horizontally,
    # vertically and diagonally, and vertices sit on samples where 4 to 8
    # triangles meet. Each triangle drawn alone; the sum of all single renders
    # must be the render of all together: no sample is taken twice, none is lost.
    rng = np.random.default_rng(1)
    cam = Camera((0, 0, 0), (0, 0, 1), (0, 1, 0), fov=90.0, width=16, height=16)
    n = 5
    g = (np.arange(n + 1) * 2 + 2.5 - 8.0) / 8.0                  # pixel centres 2.5 .. 12.5
    tris = []
    for i in range(n):
        for j in range(n):
            a, b = world(g[i], g[j], 1), world(g[i + 1], g[j], 1)
            c, d = world(g[i + 1], g[j + 1], 1), world(g[i], g[j + 1], 1)
            if rng.random() < 0.5:
                tris += [[a, c, d], [a, b, c]]
            else:
                tris += [[a, b, d], [d, b, c]]
    for spp in (1, 4):
        total = sum(draw(cam, [t], spp=spp)[..., 0].astype(np.float64) for t in tris)
        union = draw(cam, tris, spp=spp)[..., 0]
        assert np.array_equal(total, union)
        assert total.max() == 1.0
        assert np.all(union[4:13, 3:12] == 1.0)                   # interior: no cracks
        assert np.all(union[:2] == 0) and np.all(union[:, 14:] == 0)


def test_two_quads_sharing_an_edge():
    left = quad(-0.5, 0.125, -0.375, 0.375, 1.0)                  # edge at pixel x = 4.5
    right = quad(0.125, 0.75, -0.375, 0.375, 1.0)
    a = draw(CAM8, [left])[..., 0]
    b = draw(CAM8, [right])[..., 0]
    ab = draw(CAM8, [left, right])[..., 0]
    assert np.array_equal(a + b, ab)
    assert np.all(ab[3:5, 2:7] == 1.0)
    assert np.all(a[3:5, 4] + b[3:5, 4] == 1.0)


def test_supersampling_box_filter():
    # Edge through the middle of pixel column 4 (pixel x = 4.5): a 2 x 2 grid
    # puts one sample column on each side.
    img = draw(CAM8, [quad(0.125, 1.0, -1.0, 1.0, 1.0)], spp=4)[..., 0]
    assert np.allclose(img[:, 4], 0.5) and np.allclose(img[:, 5:], 1.0)
    assert np.allclose(img[:, :4], 0.0)
    assert sample_offsets(1).tolist() == [[0.5, 0.5]]
    for s in (2, 4, 5, 9):
        o = sample_offsets(s)
        assert o.shape == (s, 2) and np.all((o >= 0) & (o < 1))
    assert len(np.unique(sample_offsets(9), axis=0)) == 9


def test_z_buffer_nearest_wins_in_any_order():
    near = quad(-0.25, 0.5, -0.25, 0.5, 1.0)
    far = quad(-1.0, 0.25, -1.0, 0.25, 2.0)
    for polys, vals in (([near, far], [1.0] * 4 + [2.0] * 4),
                        ([far, near], [2.0] * 4 + [1.0] * 4)):
        v = np.repeat(np.array(vals)[:, None], 3, axis=1)
        img = draw(CAM8, polys, v)[..., 0]
        assert img[4, 3] == 1.0                                   # overlap: near
        assert img[5, 2] == 2.0                                   # far only (pixel 2, 5)
        assert img[2, 5] == 1.0                                   # near only


def floor_reference(camera, tri_xz, height):
    """Ray-cast the floor plane y = 0 seen from ``height``: hit mask and hit z per pixel."""
    proj = Projection.from_camera(camera)
    jj, ii = np.mgrid[0:camera.height, 0:camera.width]
    d = proj.pixel_rays(np.stack([ii.ravel() + 0.5, jj.ravel() + 0.5], axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -height / d[:, 1]
    p = d * t[:, None]
    a, b, c = (np.asarray(q, dtype=float) for q in tri_xz)

    def side(u, v):
        return (v[0] - u[0]) * (p[:, 2] - u[1]) - (v[1] - u[1]) * (p[:, 0] - u[0])
    s1, s2, s3 = side(a, b), side(b, c), side(c, a)
    inside = (t > 0) & (((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0)))
    shape = (camera.height, camera.width)
    return inside.reshape(shape), p[:, 2].reshape(shape)


def test_triangle_crossing_near_plane_renders_visible_part():
    # Floor triangle under an eye at height 1, reaching 5 units behind it.
    cam = Camera((0, 1, 0), (0, 0.5, 1), (0, 1, 0), fov=60.0, width=48, height=48)
    xz = [(-10, -5), (0, 20), (10, -5)]
    verts = np.array([(x, 0.0, z) for x, z in xz])
    n = np.cross(verts[1] - verts[0], verts[2] - verts[0])
    assert n[1] > 0                                               # front faces up
    vals = np.repeat(verts[:, 2:3], 3, axis=1)                    # value = world z
    img = render_image(cam, verts, np.array([[0, 1, 2, -1]]), vals, spp=1)
    inside, zhit = floor_reference(cam, xz, 1.0)
    covered = img[..., 0] != 0
    # Coverage matches the ray-cast except possibly right at the two side edges.
    edge = inside ^ np.roll(inside, 1, 1) | inside ^ np.roll(inside, -1, 1) \
        | inside ^ np.roll(inside, 1, 0) | inside ^ np.roll(inside, -1, 0)
    assert np.array_equal(covered[~edge], inside[~edge])
    assert inside[-1].all() and covered[-1].all()                 # the floor under the eye
    assert not covered[0].any()                                   # sky
    ok = inside & ~edge & (zhit < 15)
    assert ok.sum() > 300
    assert np.allclose(img[..., 0][ok], zhit[ok], rtol=2e-3, atol=2e-3)


def test_gouraud_is_perspective_correct():
    # A floor strip receding from z = 1 to z = 21; value = world z at its corners.
    cam = Camera((0, 1, 0), (0, 0.6, 1), (0, 1, 0), fov=50.0, width=64, height=64)
    verts = np.array([(-2, 0, 1), (-2, 0, 21), (2, 0, 21), (2, 0, 1)], dtype=float)
    vals = np.repeat(verts[:, 2:3], 3, axis=1)
    img = render_image(cam, verts, np.array([[0, 1, 2, 3]]), vals, spp=1)[..., 0]
    inside, zhit = floor_reference(cam, [(-2, 1), (-2, 21), (2, 21)], 1.0)
    inside |= floor_reference(cam, [(-2, 1), (2, 21), (2, 1)], 1.0)[0]
    edge = inside ^ np.roll(inside, 1, 1) | inside ^ np.roll(inside, -1, 1) \
        | inside ^ np.roll(inside, 1, 0) | inside ^ np.roll(inside, -1, 0)
    ok = inside & ~edge
    assert ok.sum() > 200
    err = np.abs(img[ok] - zhit[ok]) / zhit[ok]
    assert err.max() < 1e-3
    # Screen-linear interpolation would be far off: the row midway on screen
    # between the near and far edges is much nearer than z = 11.
    rows = np.nonzero(ok.any(axis=1))[0]
    mid = rows[len(rows) // 2]
    assert img[mid][ok[mid]].mean() < 6


def test_flat_values_and_gray_input():
    polys = [quad(-1, 0, -1, 1, 1.0), quad(0, 1, -1, 1, 1.0)]
    img = draw(CAM8, polys, flat=np.array([[1.0, 0, 0], [0, 0, 2.0]]))
    assert np.allclose(img[4, 1], [1, 0, 0]) and np.allclose(img[4, 6], [0, 0, 2])
    verts = np.array([p for q in polys for p in q], dtype=float)
    gray = render_image(CAM8, verts, np.array([[0, 1, 2, 3], [4, 5, 6, 7]]),
                        np.full(8, 0.25), spp=1)
    assert gray.shape == (8, 8, 1) and np.allclose(gray, 0.25)
    empty = render_image(CAM8, verts, np.zeros((0, 4), int), np.zeros((8, 3)))
    assert empty.shape == (8, 8, 3) and not empty.any()


def test_geometry_behind_the_camera_is_invisible():
    img = draw(CAM8, [quad(-1, 1, -1, 1, -1.0), quad(-1, 1, -1, 1, -1.0)[::-1]])
    assert not img.any()


def test_cornell_box_orientation():
    from radiosity.io import load_scene
    from radiosity.meshing import mesh_scene
    from radiosity.shading import shade

    scene = load_scene("cornell-box")
    m = mesh_scene(scene, patches=300)
    cam = Camera(scene.camera.position, scene.camera.look_at, scene.camera.up,
                 scene.camera.fov, 32, 32)
    colour = m.reflectance[m.element_surface]
    for mode in ("flat", "gouraud"):
        sh = shade(m, colour, mode)
        img = render_image(cam, sh.vertices, sh.cells, sh.vertex_values,
                           flat_values=sh.cell_values, spp=4)
        left, right = img[8:24, 0:3].reshape(-1, 3), img[8:24, -3:].reshape(-1, 3)
        assert np.all(left[:, 0] > 3 * left[:, 1]), mode               # red wall on the left
        assert np.all(right[:, 1] > 2 * right[:, 0]), mode             # green on the right
        assert img[1, 16].min() > 0.5 and img[-2, 16].min() > 0.5     # ceiling, floor: white


def test_rejects_bad_input():
    verts = np.zeros((3, 3))
    with pytest.raises(ValueError):
        render_image(CAM8, verts, np.array([[0, 1, 3, -1]]), np.ones((3, 3)))
    with pytest.raises(ValueError):
        render_image(CAM8, verts, np.array([[0, 1, 2, -1]]), np.ones((2, 3)))
    with pytest.raises(ValueError):
        render_image(CAM8, verts, np.array([[0, 1, 2, -1]]), None)
    with pytest.raises(RadiosityError, match="samples per pixel"):
        render_image(CAM8, verts, np.array([[0, 1, 2, -1]]), np.ones((3, 3)), spp=0)


def test_parallel_path_matches_serial(monkeypatch):
    import radiosity.raster.rasterize as R
    from radiosity.io import load_scene
    from radiosity.meshing import mesh_scene
    from radiosity.shading import shade

    scene = load_scene("cornell-box")
    m = mesh_scene(scene, patches=300)
    sh = shade(m, m.reflectance[m.element_surface], "gouraud")
    cam = Camera(scene.camera.position, scene.camera.look_at, scene.camera.up,
                 scene.camera.fov, 40, 24)                        # partial tiles, not square
    serial = render_image(cam, sh.vertices, sh.cells, sh.vertex_values, spp=4)
    monkeypatch.setattr(R, "PARALLEL_MIN_TRIANGLES", 0)
    monkeypatch.setattr(R, "PARALLEL_MIN_SAMPLES", 0)
    monkeypatch.setattr(R.numba, "get_num_threads", lambda: 2)
    parallel = render_image(cam, sh.vertices, sh.cells, sh.vertex_values, spp=4)
    assert np.array_equal(serial, parallel)


def test_a_front_only_cell_seen_from_its_back_is_not_drawn_and_hides_nothing():
    import numpy as np

    from radiosity.raster import render_image
    from radiosity.scene import Camera

    cam = Camera((0.5, 0.5, 2.0), (0.5, 0.5, 0.0), (0, 1, 0), 30.0, 8, 8)
    # a far square facing the camera, a near one facing away (wound clockwise seen from it)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]], dtype=float)
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    values = np.array([[1.0], [2.0]])
    drawn = render_image(cam, v, cells, None, flat_values=values, spp=1)
    assert drawn[4, 4, 0] == 0.0                    # the near back face: black, hiding the far
    seen = render_image(cam, v, cells, None, flat_values=values, spp=1,
                        front_only=[False, True])
    assert seen[4, 4, 0] == 1.0                     # not drawn: the far square shows
