"""Lightmaps: UV unwrap, bake of the Gouraud radiance, borders, dilation, files, viewer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

pytest.importorskip("xatlas")

from radiosity.errors import RadiosityError  # noqa: E402
from radiosity.shading import vertex_values  # noqa: E402
from radiosity.pipeline.outputs import lightmap_image_paths, write_lightmap_images  # noqa: E402
from radiosity.geometry import triangulate_cells  # noqa: E402
from radiosity.shading.lightmap import Lightmap, bake_lightmap, check_lightmap_setup  # noqa: E402

RES = 256


def smooth_radiance(mesh) -> np.ndarray:
    """Positive radiance that varies over every surface: reflectance x a smooth field."""
    c = mesh.element_centroid
    lo, hi = c.min(axis=0), c.max(axis=0)
    t = (c - lo) / np.where(hi > lo, hi - lo, 1.0)
    field = 0.35 + 0.3 * t[:, 0] + 0.2 * np.sin(3.0 * t[:, 1]) + 0.1 * t[:, 2] ** 2
    return mesh.reflectance[mesh.element_surface] * field[:, None]


@pytest.fixture(scope="module")
def cornell(cornell_mesh_300):
    return cornell_mesh_300, smooth_radiance(cornell_mesh_300)


@pytest.fixture(scope="module")
def baked(cornell):
    mesh, radiance = cornell
    return bake_lightmap(mesh, radiance, resolution=RES)


@pytest.fixture(scope="module")
def undilated(cornell):
    mesh, radiance = cornell
    return bake_lightmap(mesh, radiance, resolution=RES, dilate=0)


def texel_centres(shape):
    rows, cols = np.indices(shape)
    return np.stack([cols + 0.5, rows + 0.5], axis=-1)


def barycentric(points, tri_px):
    """Barycentric coordinates (N, T, 3) of points (N, 2) in triangles (T, 3, 2)."""
    a, b, c = tri_px[:, 0], tri_px[:, 1], tri_px[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    p = points[:, None, :]

    def cross(u, v):
        return (u[..., 0] - p[..., 0]) * (v[..., 1] - p[..., 1]) \
            - (u[..., 1] - p[..., 1]) * (v[..., 0] - p[..., 0])
    wa = cross(b[None], c[None]) / area2
    wb = cross(c[None], a[None]) / area2
    return np.stack([wa, wb, 1.0 - wa - wb], axis=-1)


def bilinear(image, points):
    """GL_LINEAR sampling (clamp to edge) of image at texel-space points (N, 2)."""
    h, w = image.shape[:2]
    x, y = points[:, 0] - 0.5, points[:, 1] - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    cx = np.clip([x0, x0 + 1], 0, w - 1)
    cy = np.clip([y0, y0 + 1], 0, h - 1)
    return ((1 - fx) * (1 - fy) * image[cy[0], cx[0]] + fx * (1 - fy) * image[cy[0], cx[1]]
            + (1 - fx) * fy * image[cy[1], cx[0]] + fx * fy * image[cy[1], cx[1]])


def footprint(points, shape):
    """The 4 texels (rows, cols) (N, 4) that bilinear filtering reads at each point."""
    h, w = shape
    x0 = np.floor(points[:, 0] - 0.5).astype(int)
    y0 = np.floor(points[:, 1] - 0.5).astype(int)
    rows = np.clip(np.stack([y0, y0, y0 + 1, y0 + 1], axis=1), 0, h - 1)
    cols = np.clip(np.stack([x0, x0 + 1, x0, x0 + 1], axis=1), 0, w - 1)
    return rows, cols


def interior_samples(lm, per_triangle=12, seed=0):
    """Random points in every triangle (texel space), with their triangle and Gouraud value."""
    rng = np.random.default_rng(seed)
    n = len(lm.triangles)
    r = rng.random((n, per_triangle, 2))
    flip = r.sum(axis=2) > 1
    r[flip] = 1 - r[flip]
    w = np.concatenate([1 - r.sum(axis=2, keepdims=True), r], axis=2)      # (T, k, 3)
    # and the corners and edge midpoints, where borders are hardest
    extra = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [.5, .5, 0], [0, .5, .5], [.5, 0, .5]])
    w = np.concatenate([w, np.broadcast_to(extra, (n,) + extra.shape)], axis=1)
    px = lm.uv_texels[lm.triangles]                                         # (T, 3, 2)
    pts = np.einsum("tkj,tjd->tkd", w, px).reshape(-1, 2)
    vals = np.einsum("tkj,tjc->tkc", w, lm.vertex_radiance[lm.triangles]).reshape(-1, 3)
    tri = np.repeat(np.arange(n), w.shape[1])
    return pts, tri, vals


# --- what the bake returns ------------------------------------------------------

def test_shapes_and_geometry(cornell, baked):
    mesh, radiance = cornell
    lm = baked
    assert isinstance(lm, Lightmap)
    verts, cells, values = vertex_values(mesh, radiance)
    tris, cell = triangulate_cells(cells)
    n_tri = mesh.n_elements + int((mesh.elements[:, 3] >= 0).sum())
    assert lm.triangles.shape == (n_tri, 3) and len(tris) == n_tri
    assert lm.image.shape == (RES, RES, 3) and lm.image.dtype == np.float32
    assert lm.coverage.shape == lm.filled.shape == lm.texel_triangle.shape == (RES, RES)
    w2 = len(lm.vertices)
    assert w2 >= len(verts)
    assert lm.uv.shape == (w2, 2) and lm.vertex_radiance.shape == (w2, 3)
    assert lm.uv.min() >= 0 and lm.uv.max() <= 1
    assert lm.cells.shape == (n_tri, 4) and np.all(lm.cells[:, 3] == -1)
    # the same triangles, in the same order, over the same shading vertices
    np.testing.assert_array_equal(lm.shading_vertex[lm.triangles], tris)
    np.testing.assert_array_equal(lm.triangle_element, cell)
    np.testing.assert_array_equal(lm.vertices, verts[lm.shading_vertex])
    np.testing.assert_array_equal(lm.vertex_radiance, values[lm.shading_vertex])
    np.testing.assert_array_equal(lm.cell_surface, mesh.element_surface[cell])
    assert lm.padding == 2 and lm.dilate == 4 and lm.texels_per_unit > 0


def test_triangulate_cells_keeps_winding_and_order():
    cells = np.array([[0, 1, 2, 3], [4, 5, 6, -1], [7, 8, 9, 10]])
    tris, cell = triangulate_cells(cells)
    np.testing.assert_array_equal(tris, [[0, 1, 2], [0, 2, 3], [4, 5, 6], [7, 8, 9], [7, 9, 10]])
    np.testing.assert_array_equal(cell, [0, 0, 1, 2, 2])


def test_uvs_keep_the_3d_proportions_within_a_chart(baked):
    """xatlas flattens with little distortion: UV area / 3D area ~ texels_per_unit^2."""
    lm = baked
    p = lm.vertices[lm.triangles]
    area3 = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    q = lm.uv_texels[lm.triangles]
    area2 = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                         - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    ratio = area2.sum() / area3.sum()
    assert ratio == pytest.approx(lm.texels_per_unit ** 2, rel=0.05)


# --- coverage and values --------------------------------------------------------

def test_every_triangle_gets_its_texels(baked):
    """Covered texels per triangle match its UV area, up to its perimeter."""
    lm = baked
    q = lm.uv_texels[lm.triangles]
    area = 0.5 * np.abs((q[:, 1, 0] - q[:, 0, 0]) * (q[:, 2, 1] - q[:, 0, 1])
                        - (q[:, 1, 1] - q[:, 0, 1]) * (q[:, 2, 0] - q[:, 0, 0]))
    perimeter = np.linalg.norm(q - q[:, [1, 2, 0]], axis=2).sum(axis=1)
    owners = lm.texel_triangle[lm.coverage]
    count = np.bincount(owners, minlength=len(lm.triangles))
    assert np.all(np.abs(count - area) <= perimeter + 2)
    # texel centres on a chart's outline count as inside, so a little over the area
    assert area.sum() <= count.sum() <= 1.05 * area.sum()
    assert np.all(count[area > 4] > 0)


def test_covered_texels_are_the_gouraud_radiance_at_their_centres(baked):
    """Recompute, by brute force, the triangle under each texel centre and interpolate."""
    lm = baked
    rng = np.random.default_rng(1)
    rows, cols = np.nonzero(lm.coverage)
    pick = rng.choice(len(rows), size=1500, replace=False)
    centres = np.stack([cols[pick] + 0.5, rows[pick] + 0.5], axis=1)
    w = barycentric(centres, lm.uv_texels[lm.triangles])          # (N, T, 3)
    inside = np.all(w >= -1e-9, axis=2)
    assert inside.any(axis=1).all()
    t = np.argmax(inside, axis=1)
    wt = w[np.arange(len(t)), t]
    expected = np.einsum("nj,njc->nc", wt, lm.vertex_radiance[lm.triangles[t]])
    got = lm.image[rows[pick], cols[pick]]
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-7)


def test_no_covered_texel_is_black(baked):
    lm = baked
    assert lm.vertex_radiance.min() > 0
    assert lm.image[lm.coverage].min() > 0
    assert lm.image[lm.filled].min() > 0
    assert np.all(lm.image[~lm.filled] == 0)


def test_bilinear_filtering_never_reads_an_empty_texel(undilated):
    """Without any dilation, the border ring alone feeds every bilinear read in a chart."""
    lm = undilated
    pts, _, _ = interior_samples(lm)
    rows, cols = footprint(pts, lm.coverage.shape)
    assert lm.filled[rows, cols].all()


def test_no_bleed_between_charts(baked):
    """Every texel a chart's bilinear reads touch was filled from that same chart."""
    lm = baked
    assert lm.n_charts >= len(np.unique(lm.cell_surface))
    assert lm.overlap_texels == 0
    pts, tri, _ = interior_samples(lm)
    rows, cols = footprint(pts, lm.coverage.shape)
    owner = lm.texel_triangle[rows, cols]
    assert np.all(owner >= 0)
    np.testing.assert_array_equal(lm.triangle_chart[owner],
                                  np.broadcast_to(lm.triangle_chart[tri][:, None], owner.shape))


def test_no_chart_spans_two_surfaces_or_a_crease(baked):
    lm = baked
    for k in range(lm.n_charts):
        sel = lm.triangle_chart == k
        assert len(np.unique(lm.cell_surface[sel])) == 1
    # a chart's triangles are joined through shared vertices only: xatlas got
    # every connected piece as its own mesh, so a crease split never rejoins
    n = lm.n_charts
    chart_of_vertex = np.full(len(lm.vertices), -1)
    chart_of_vertex[lm.triangles.ravel()] = np.repeat(lm.triangle_chart, 3)
    assert np.all(chart_of_vertex[lm.triangles] == lm.triangle_chart[:, None])
    assert n == len(np.unique(lm.triangle_chart))


def test_bilinear_reconstruction_matches_gouraud(baked):
    """Sampling the texture as a GPU does gives the interpolated radiance back."""
    lm = baked
    pts, _, expected = interior_samples(lm, per_triangle=20, seed=2)
    got = bilinear(lm.image.astype(np.float64), pts)
    err = np.abs(got - expected)
    scale = expected.max()
    assert err.mean() < 2e-3 * scale
    assert err.max() < 0.05 * scale


def test_dilation_fills_exactly_the_rings(cornell, undilated, baked):
    """dilate=d fills every texel within d (max norm) of the border ring, and no other."""
    grown = binary_dilation(undilated.filled, structure=np.ones((3, 3), bool), iterations=4)
    np.testing.assert_array_equal(baked.filled, grown)
    # what was there before dilation is unchanged; new texels are means of neighbours
    np.testing.assert_array_equal(baked.image[undilated.filled], undilated.image[undilated.filled])
    new = baked.filled & ~undilated.filled
    assert new.any()
    lo, hi = undilated.image[undilated.filled].min(), undilated.image[undilated.filled].max()
    assert baked.image[new].min() >= lo and baked.image[new].max() <= hi
    np.testing.assert_array_equal(undilated.texel_triangle, baked.texel_triangle)


def test_deterministic(cornell, baked):
    mesh, radiance = cornell
    again = bake_lightmap(mesh, radiance, resolution=RES)
    np.testing.assert_array_equal(again.uv, baked.uv)
    np.testing.assert_array_equal(again.triangles, baked.triangles)
    assert again.image.tobytes() == baked.image.tobytes()


# --- options --------------------------------------------------------------------

def test_explicit_texels_per_unit(cornell, baked):
    mesh, radiance = cornell
    half = bake_lightmap(mesh, radiance, resolution=RES, texels_per_unit=baked.texels_per_unit / 2)
    assert half.texels_per_unit == pytest.approx(baked.texels_per_unit / 2, rel=1e-6)
    assert half.coverage.sum() < 0.4 * baked.coverage.sum()
    with pytest.raises(RadiosityError, match="do not fit"):
        bake_lightmap(mesh, radiance, resolution=64, texels_per_unit=baked.texels_per_unit * 4)


def test_overlap_is_counted_at_padding_zero_and_gone_at_padding_one(cornell):
    """xatlas packs charts edge to edge at padding 0, so two charts' bilinear
    footprints meet; one texel of padding separates them."""
    mesh, radiance = cornell
    touching = bake_lightmap(mesh, radiance, resolution=128, padding=0, dilate=0)
    apart = bake_lightmap(mesh, radiance, resolution=128, padding=1, dilate=0)
    assert touching.overlap_texels > 0 and touching.filled.any()
    assert apart.overlap_texels == 0


@pytest.mark.parametrize("kw, message", [
    ({"resolution": 8}, "resolution"),
    ({"resolution": 256.5}, "resolution"),
    ({"padding": -1}, "padding"),
    ({"dilate": -2}, "dilate"),
    ({"texels_per_unit": 0.0}, "texels_per_unit"),
    ({"texels_per_unit": "x"}, "texels_per_unit"),
])
def test_bad_options(cornell, kw, message):
    mesh, radiance = cornell
    with pytest.raises(RadiosityError, match=message):
        bake_lightmap(mesh, radiance, **kw)


def test_setup_check():
    check_lightmap_setup(512)
    with pytest.raises(RadiosityError, match="resolution"):
        check_lightmap_setup(4)


def test_bad_radiance(cornell):
    mesh, radiance = cornell
    with pytest.raises(RadiosityError, match="shape"):
        bake_lightmap(mesh, radiance[:-1])
    bad = radiance.copy()
    bad[0, 0] = np.nan
    with pytest.raises(RadiosityError, match="NaN"):
        bake_lightmap(mesh, bad)


# --- image files ----------------------------------------------------------------

def test_image_paths_for_an_export():
    exr, png = lightmap_image_paths(Path("out") / "box.glb")
    assert exr == Path("out") / "box_lightmap.exr" and png == Path("out") / "box_lightmap.png"


def test_write_lightmap_images(baked, tmp_path):
    from PIL import Image

    from radiosity.io.images import read_exr
    from radiosity.raster.tonemap import to_srgb8
    pytest.importorskip("OpenEXR")
    exr, png = lightmap_image_paths(tmp_path / "box.glb")
    written = write_lightmap_images(tmp_path / "box_lightmap", baked, exposure=-0.5)
    assert written == [exr, png]
    np.testing.assert_array_equal(read_exr(exr), baked.image)            # linear, as is
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")),
                                  to_srgb8(baked.image, -0.5, "clamp"))
    only = write_lightmap_images(tmp_path / "just.png", baked)
    assert only == [tmp_path / "just.png"]
    assert write_lightmap_images([tmp_path / "a.hdr", tmp_path / "b.png"], baked) == \
        [tmp_path / "a.hdr", tmp_path / "b.png"]
    with pytest.raises(RadiosityError, match="unsupported"):
        write_lightmap_images([tmp_path / "c.jpg"], baked)


# --- the viewer draws the texture -----------------------------------------------

@pytest.mark.slow
@pytest.mark.browser
def test_viewer_draws_the_lightmap_like_the_vertex_colours(cornell, tmp_path, screenshot):
    """The same Gouraud radiance, as a texture and as vertex radiance, looks the same."""
    from PIL import Image

    from radiosity.pipeline.outputs import lightmap_texture
    from radiosity.io.gltf import write_gltf
    mesh, radiance = cornell
    lm = bake_lightmap(mesh, radiance, resolution=512)
    textured, plain = tmp_path / "textured.glb", tmp_path / "plain.glb"
    write_gltf(textured, lm.vertices, lm.cells, lm.vertex_radiance, lm.cell_surface,
               mesh.surface_names, texture=lightmap_texture(lm))
    write_gltf(plain, lm.vertices, lm.cells, lm.vertex_radiance, lm.cell_surface,
               mesh.surface_names)
    a = screenshot(textured, {"30,20,1": tmp_path / "textured.png"}, query="?ui=0")
    b = screenshot(plain, {"30,20,1": tmp_path / "plain.png"}, query="?ui=0")
    assert a["info"]["colourSource"] == ["lightmap"] and a["info"]["textures"] == 1
    assert b["info"]["colourSource"] == ["_RADIANCE"]
    img_a = np.asarray(Image.open(tmp_path / "textured.png").convert("RGB")).astype(int)
    img_b = np.asarray(Image.open(tmp_path / "plain.png").convert("RGB")).astype(int)
    scene = np.any(np.abs(img_b - img_b[-1, -1]) > 2, axis=2)      # not the background
    assert scene.mean() > 0.2
    diff = np.abs(img_a - img_b)[scene]
    # an 8-bit dithered texture against float vertex colours: a level or so;
    # a flipped or misplaced UV would mix walls of different colours
    assert np.mean(diff) < 0.75
    assert np.percentile(diff.max(axis=1), 99.5) <= 2
