"""Lightmaps: the radiosity solution baked into a texture ("compute a texture map").

A radiosity solution does not depend on the viewpoint, so it can be stored once
as a texture and shown by any renderer that maps textures: the classic
*lightmap*. :func:`bake_lightmap` does it in four steps.

1. **Display data.** Element radiance is averaged to the vertices and split at
   creases (:func:`radiosity.shading.vertex_values`): the Gouraud data the
   renderer and the glTF export interpolate. Quads ``abcd`` become the two
   triangles ``abc`` and ``acd``, as in the renderer and the export.
2. **UV unwrap** with xatlas (Young 2018, after Lévy et al. 2002 and Sander et
   al. 2002): the surface is cut into *charts*, each flattened with little
   distortion, and the charts are packed into one ``resolution`` x
   ``resolution`` atlas, ``padding`` texels apart (plus the one texel that
   xatlas keeps for bilinear filtering). Every connected piece of the shading
   mesh (a surface, or one side of a crease) is given to xatlas as a mesh of
   its own, so no chart ever spans a jump in the radiance: a chart border is
   the only place a texture could bleed, and borders are handled in step 4.
   ``texels_per_unit`` (texels per scene unit of length) is the texture's
   sampling density; by default it is the largest for which every chart fits in
   the one atlas. xatlas splits a vertex where a chart seam runs through it, so
   the baked mesh has at least as many vertices as the display mesh.
3. **Rasterize** each triangle in texel space: a texel whose centre lies in a
   triangle gets the linear (barycentric) interpolation of the triangle's
   vertex radiance at that centre, exactly the value Gouraud shading gives the
   same surface point. These texels are the *coverage*.
4. **Borders and dilation.** Bilinear filtering of a point inside a chart reads
   the four texels around it, and near a border some of those have their
   centres just outside the chart. Every texel within one texel (in the
   max norm) to a triangle of a chart is therefore filled too, with the nearest
   triangle's linear function extrapolated to the texel centre (clamped to
   that triangle's vertex range), so filtering reproduces the linear shading
   up to the chart's edge. Then ``dilate`` rings of the remaining empty texels
   are filled with the mean of their filled neighbours, so that lower mipmap
   levels and coarser filters do not pull in black either. Charts lie far
   enough apart that no texel read for one chart belongs to another
   (:attr:`Lightmap.overlap_texels` counts any that do: 0 at the default
   padding).

Texel ``(row, col)`` covers ``u`` in ``[col, col + 1] / width`` and ``v`` in
``[row, row + 1] / height``; row 0 is at the top of the image, which is glTF's
convention (``TEXCOORD_0`` (0, 0) is the first pixel of the image), so the UVs
are written as they are.

The atlas holds linear radiance ``L = B / pi`` in W sr^-1 m^-2 per channel,
the same units as ``Result.element_radiance``. This module bakes and writes no
file: :func:`radiosity.pipeline.outputs.write_lightmap_images` writes the atlas as
OpenEXR (linear float, as is) and PNG (exposure, clamp, sRGB), and
:func:`radiosity.pipeline.outputs.write_result_gltf` embeds the PNG form as the base
colour texture of an unlit material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import RadiosityError
from ..geometry import triangulate_cells
from ..jit import njit

__all__ = ["Lightmap", "bake_lightmap", "check_lightmap_setup", "MIN_RESOLUTION", "MAX_RESOLUTION"]


MIN_RESOLUTION, MAX_RESOLUTION = 16, 16384   # atlas edge, texels
_FIT_TRIES = 16          # shrink texels_per_unit this many times before giving up
_FIT_SHRINK = 0.93


@dataclass(frozen=True, eq=False)
class Lightmap:
    """A baked lightmap: the mesh with its UVs and the atlas of radiance texels.

    Attributes
    ----------
    vertices : (W2, 3) float64
        Positions in scene units: the shading vertices, split where a chart
        seam runs through them (W2 >= W of :func:`vertex_values`).
    triangles : (T, 3) int64
        Counter-clockwise from the front, into ``vertices``; quads split
        ``abc`` + ``acd``, in element order.
    uv : (W2, 2) float64
        Texture coordinates in [0, 1]: ``u`` to the right, ``v`` down the image
        (glTF's ``TEXCOORD_0`` convention).
    vertex_radiance : (W2, 3) float64
        The Gouraud radiance at each vertex (what the texels interpolate).
    cell_surface : (T,) int64
        Each triangle's surface, an index into ``mesh.surface_names``.
    triangle_element : (T,) int64
        The mesh element each triangle is part of.
    triangle_chart : (T,) int64
        The atlas chart each triangle lies in.
    shading_vertex : (W2,) int64
        The :func:`vertex_values` shading vertex under each vertex.
    image : (H, W, 3) float32
        Radiance texels, linear, W sr^-1 m^-2; 0 in texels nothing reads.
    coverage : (H, W) bool
        Texels whose centre lies in a triangle: their value is the Gouraud
        radiance at that centre.
    filled : (H, W) bool
        Texels holding a value: the coverage, the border ring around each
        chart that bilinear filtering reads, and the ``dilate`` extra rings.
    texel_triangle : (H, W) int32
        The triangle that gave a covered or border texel its value, else -1.
    texels_per_unit : float
        Texels per scene unit of length.
    padding : int
        Texels xatlas kept between charts (plus one for bilinear filtering).
    dilate : int
        Rings of dilation beyond the border ring.
    overlap_texels : int
        Texels that the bilinear footprint of more than one chart reaches
        (a bleed between charts there): 0 unless ``padding`` is too small.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    vertex_radiance: np.ndarray
    cell_surface: np.ndarray
    triangle_element: np.ndarray
    triangle_chart: np.ndarray
    shading_vertex: np.ndarray
    image: np.ndarray
    coverage: np.ndarray
    filled: np.ndarray
    texel_triangle: np.ndarray
    texels_per_unit: float
    padding: int
    dilate: int
    overlap_texels: int

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def cells(self) -> np.ndarray:
        """(T, 4) triangles in the mesh's cell layout (``-1`` last), for ``write_gltf``."""
        return np.concatenate([self.triangles, np.full((len(self.triangles), 1), -1,
                                                       dtype=np.int64)], axis=1)

    @property
    def n_charts(self) -> int:
        return int(self.triangle_chart.max()) + 1 if len(self.triangle_chart) else 0

    @property
    def uv_texels(self) -> np.ndarray:
        """(W2, 2) UVs in texel units: texel ``(row, col)`` is ``[col, col+1] x [row, row+1]``."""
        return self.uv * np.array([self.width, self.height], dtype=np.float64)


# --------------------------------------------------------------------------- helpers

def _components(tris: np.ndarray, n_vertices: int) -> np.ndarray:
    """Connected component of each triangle, through shared vertex indices."""
    if len(tris) == 0:
        return np.zeros(0, dtype=np.int64)
    rows = np.concatenate([tris[:, 0], tris[:, 1]])
    cols = np.concatenate([tris[:, 1], tris[:, 2]])
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)),
                       shape=(n_vertices, n_vertices))
    _, label = connected_components(graph, directed=False)
    # renumber in order of first appearance, so the numbering does not depend
    # on scipy's choice of labels
    comp = label[tris[:, 0]]
    _, first = np.unique(comp, return_index=True)
    rank = np.empty(label.max() + 1, dtype=np.int64)
    rank[comp[np.sort(first)]] = np.arange(len(first))
    return rank[comp]


def _xatlas():
    try:
        import xatlas
    except ImportError:
        raise RadiosityError("lightmaps need the xatlas package (pip install xatlas)") from None
    return xatlas


def _generate(pieces, resolution: int, texels_per_unit: float, padding: int):
    xatlas = _xatlas()
    atlas = xatlas.Atlas()
    for positions, indices in pieces:
        atlas.add_mesh(positions, indices)
    pack = xatlas.PackOptions()
    pack.resolution = int(resolution)
    pack.texels_per_unit = float(texels_per_unit)
    pack.padding = int(padding)
    pack.bilinear = True
    pack.create_image = False
    atlas.generate(xatlas.ChartOptions(), pack)
    return atlas


def _unwrap(pieces, resolution: int, texels_per_unit: float | None, padding: int):
    """An xatlas Atlas with exactly one ``resolution`` square atlas."""
    if texels_per_unit is not None:
        atlas = _generate(pieces, resolution, texels_per_unit, padding)
        if atlas.atlas_count != 1:
            raise RadiosityError(
                f"lightmap: the charts do not fit in one {resolution} x {resolution} atlas at "
                f"{texels_per_unit:g} texels per unit (they need {atlas.atlas_count}); "
                "lower texels_per_unit or raise the resolution")
        return atlas
    # xatlas's own estimate for this resolution gives an atlas of roughly that
    # size; scale it so the larger side fits, then pack into exactly that size,
    # shrinking until one atlas holds every chart.
    estimate = _generate(pieces, resolution, 0.0, padding)
    tpu = float(estimate.texels_per_unit)
    side = max(int(estimate.width), int(estimate.height), 1)
    if estimate.atlas_count == 1:
        tpu *= resolution / side
    for _ in range(_FIT_TRIES):
        atlas = _generate(pieces, resolution, tpu, padding)
        if atlas.atlas_count == 1:
            return atlas
        tpu *= _FIT_SHRINK
    raise RadiosityError(f"lightmap: cannot fit the charts in one {resolution} x {resolution} "
                         f"atlas with padding {padding}; raise the resolution")


# --------------------------------------------------------------------------- kernels

@njit
def _seg_dist2(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    t = 0.0
    if l2 > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / l2
        t = min(max(t, 0.0), 1.0)
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@njit
def _rasterize(px, tris, tri_chart, vals, height, width, reach):
    """Covered texels, then the border ring; see the module docstring.

    Returns image (H, W, C) float64, state (H, W) uint8 (2 covered, 1 border,
    0 empty), owner (H, W) int32 and the number of texels read by two charts.
    """
    n_tri = tris.shape[0]
    n_ch = vals.shape[1]
    image = np.zeros((height, width, n_ch))
    state = np.zeros((height, width), np.uint8)
    owner = np.full((height, width), -1, np.int32)
    best = np.full((height, width), np.inf)
    first_chart = np.full((height, width), -1, np.int64)
    shared = np.zeros((height, width), np.bool_)
    eps = 1e-9

    # pass 1: texel centres inside a triangle get the barycentric interpolation
    for t in range(n_tri):
        a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
        ax, ay = px[a, 0], px[a, 1]
        bx, by = px[b, 0], px[b, 1]
        cx, cy = px[c, 0], px[c, 1]
        area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if abs(area2) < 1e-12:
            continue
        x0 = max(int(np.ceil(min(ax, bx, cx) - 0.5)), 0)
        x1 = min(int(np.floor(max(ax, bx, cx) - 0.5)), width - 1)
        y0 = max(int(np.ceil(min(ay, by, cy) - 0.5)), 0)
        y1 = min(int(np.floor(max(ay, by, cy) - 0.5)), height - 1)
        for y in range(y0, y1 + 1):
            qy = y + 0.5
            for x in range(x0, x1 + 1):
                qx = x + 0.5
                wa = ((bx - qx) * (cy - qy) - (by - qy) * (cx - qx)) / area2
                wb = ((cx - qx) * (ay - qy) - (cy - qy) * (ax - qx)) / area2
                wc = 1.0 - wa - wb
                if wa >= -eps and wb >= -eps and wc >= -eps:
                    for k in range(n_ch):
                        image[y, x, k] = wa * vals[a, k] + wb * vals[b, k] + wc * vals[c, k]
                    state[y, x] = 2
                    owner[y, x] = t
                    best[y, x] = 0.0

    # pass 2: every texel whose centre is within `reach` (max norm, inclusive:
    # a point on a chart edge that runs through texel centres reads the next
    # texel with weight 0) of a triangle is read by bilinear filtering inside
    # it: fill the uncovered ones
    # from the nearest triangle, and note texels two charts read.
    for t in range(n_tri):
        a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
        ax, ay = px[a, 0], px[a, 1]
        bx, by = px[b, 0], px[b, 1]
        cx, cy = px[c, 0], px[c, 1]
        area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        sgn = 1.0 if area2 >= 0.0 else -1.0
        lo_x, hi_x = min(ax, bx, cx), max(ax, bx, cx)
        lo_y, hi_y = min(ay, by, cy), max(ay, by, cy)
        x0 = max(int(np.ceil(lo_x - 0.5 - reach)), 0)
        x1 = min(int(np.floor(hi_x - 0.5 + reach)), width - 1)
        y0 = max(int(np.ceil(lo_y - 0.5 - reach)), 0)
        y1 = min(int(np.floor(hi_y - 0.5 + reach)), height - 1)
        chart = tri_chart[t]
        for y in range(y0, y1 + 1):
            qy = y + 0.5
            if not (lo_y <= qy + reach and hi_y >= qy - reach):
                continue
            for x in range(x0, x1 + 1):
                qx = x + 0.5
                if not (lo_x <= qx + reach and hi_x >= qx - reach):
                    continue
                # separating axis: the three edge normals (pointing inwards)
                apart = False
                for e in range(3):
                    if e == 0:
                        p0x, p0y, p1x, p1y = ax, ay, bx, by
                    elif e == 1:
                        p0x, p0y, p1x, p1y = bx, by, cx, cy
                    else:
                        p0x, p0y, p1x, p1y = cx, cy, ax, ay
                    nx, ny = -(p1y - p0y) * sgn, (p1x - p0x) * sgn
                    if nx * (qx - p0x) + ny * (qy - p0y) + reach * (abs(nx) + abs(ny)) < 0.0:
                        if nx != 0.0 or ny != 0.0:
                            apart = True
                            break
                if apart:
                    continue
                if first_chart[y, x] < 0:
                    first_chart[y, x] = chart
                elif first_chart[y, x] != chart:
                    shared[y, x] = True
                if state[y, x] == 2:
                    continue
                d2 = min(_seg_dist2(qx, qy, ax, ay, bx, by),
                         _seg_dist2(qx, qy, bx, by, cx, cy),
                         _seg_dist2(qx, qy, cx, cy, ax, ay))
                if d2 >= best[y, x]:
                    continue
                best[y, x] = d2
                owner[y, x] = t
                state[y, x] = 1
                if abs(area2) < 1e-12:
                    for k in range(n_ch):
                        image[y, x, k] = (vals[a, k] + vals[b, k] + vals[c, k]) / 3.0
                    continue
                wa = ((bx - qx) * (cy - qy) - (by - qy) * (cx - qx)) / area2
                wb = ((cx - qx) * (ay - qy) - (cy - qy) * (ax - qx)) / area2
                wc = 1.0 - wa - wb
                for k in range(n_ch):
                    v = wa * vals[a, k] + wb * vals[b, k] + wc * vals[c, k]
                    lo = min(vals[a, k], vals[b, k], vals[c, k])
                    hi = max(vals[a, k], vals[b, k], vals[c, k])
                    image[y, x, k] = min(max(v, lo), hi)
    return image, state, owner, int(shared.sum())


@njit
def _dilate(image, filled, rings):
    """``rings`` times: each empty texel next to a filled one (8-neighbourhood)
    takes the mean of its filled neighbours."""
    height, width, n_ch = image.shape
    for _ in range(rings):
        before = filled.copy()
        grew = False
        for y in range(height):
            for x in range(width):
                if before[y, x]:
                    continue
                n = 0
                for dy in range(-1, 2):
                    yy = y + dy
                    if yy < 0 or yy >= height:
                        continue
                    for dx in range(-1, 2):
                        xx = x + dx
                        if xx < 0 or xx >= width or not before[yy, xx]:
                            continue
                        if n == 0:
                            for k in range(n_ch):
                                image[y, x, k] = 0.0
                        for k in range(n_ch):
                            image[y, x, k] += image[yy, xx, k]
                        n += 1
                if n > 0:
                    for k in range(n_ch):
                        image[y, x, k] /= n
                    filled[y, x] = True
                    grew = True
        if not grew:
            break
    return image, filled


# --------------------------------------------------------------------------- bake

def _int_option(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise RadiosityError(f"lightmap: {name} must be an integer, got {value!r}")
    if not lo <= int(value) <= hi:
        raise RadiosityError(f"lightmap: {name} must be between {lo} and {hi}, got {value}")
    return int(value)


def check_lightmap_setup(resolution: int = 1024) -> None:
    """Raise the one-line error a bake would, before a long solve.

    Checks the resolution and that xatlas imports.
    """
    _int_option("resolution", resolution, MIN_RESOLUTION, MAX_RESOLUTION)
    _xatlas()


def bake_lightmap(mesh, element_radiance, *, resolution: int = 1024,
                  texels_per_unit: float | None = None, padding: int = 2, dilate: int = 4,
                  crease_angle_deg: float = 30.0) -> Lightmap:
    """Unwrap the mesh into one atlas and bake the Gouraud radiance into it.

    Parameters
    ----------
    mesh : radiosity.meshing.Mesh
    element_radiance : (E, 3) array_like
        Radiance per element, e.g. ``Result.element_radiance`` (W sr^-1 m^-2);
        any non-negative per-element RGB works (the bake is linear).
    resolution : int, default 1024
        The atlas is ``resolution`` x ``resolution`` texels (16 to 16384).
    texels_per_unit : float, optional
        Texels per scene unit of length. Default: the largest at which every
        chart fits in the one atlas. Given, the charts must fit at it.
    padding : int, default 2
        Texels between charts, on top of the one xatlas keeps for bilinear
        filtering.
    dilate : int, default 4
        Rings of empty texels around each chart, beyond the border ring that
        bilinear filtering reads, filled from their neighbours.
    crease_angle_deg : float, default 30
        As for :func:`radiosity.shading.vertex_values`.

    Returns
    -------
    Lightmap

    Raises
    ------
    RadiosityError
        Bad options or radiance, xatlas missing, or charts that do not fit.
    """
    from .vertex import vertex_values

    resolution = _int_option("resolution", resolution, MIN_RESOLUTION, MAX_RESOLUTION)
    padding = _int_option("padding", padding, 0, 64)
    dilate = _int_option("dilate", dilate, 0, 256)
    if texels_per_unit is not None:
        try:
            texels_per_unit = float(texels_per_unit)
        except (TypeError, ValueError):
            raise RadiosityError(f"lightmap: texels_per_unit must be a number, got "
                                 f"{texels_per_unit!r}") from None
        if not (np.isfinite(texels_per_unit) and texels_per_unit > 0):
            raise RadiosityError(f"lightmap: texels_per_unit must be positive, got "
                                 f"{texels_per_unit}")
    radiance = np.asarray(element_radiance, dtype=np.float64)
    if radiance.shape != (mesh.n_elements, 3):
        raise RadiosityError(f"lightmap: element radiance must have shape ({mesh.n_elements}, 3), "
                             f"got {radiance.shape}")
    if not np.all(np.isfinite(radiance)):
        raise RadiosityError("lightmap: element radiance is NaN or infinite")
    if mesh.n_elements == 0:
        raise RadiosityError("lightmap: the mesh has no elements")

    verts, cells, values = vertex_values(mesh, radiance, crease_angle_deg=crease_angle_deg)
    tris, tri_element = triangulate_cells(cells)
    comp = _components(tris, len(verts))
    n_comp = int(comp.max()) + 1

    # One xatlas mesh per connected piece: no chart can span a radiance jump.
    order = np.argsort(comp, kind="stable")
    bounds = np.searchsorted(comp[order], np.arange(n_comp + 1))
    pieces, piece_tris, piece_used = [], [], []
    for i in range(n_comp):
        sel = order[bounds[i]:bounds[i + 1]]
        used, local = np.unique(tris[sel], return_inverse=True)
        pieces.append((np.ascontiguousarray(verts[used], dtype=np.float32),
                       np.ascontiguousarray(local.reshape(-1, 3), dtype=np.uint32)))
        piece_tris.append(sel)
        piece_used.append(used)
    atlas = _unwrap(pieces, resolution, texels_per_unit, padding)
    width, height = int(atlas.width), int(atlas.height)

    out_tris = np.empty_like(tris)
    tri_chart = np.empty(len(tris), dtype=np.int64)
    shading_vertex, uvs = [], []
    base = 0
    chart_base = 0
    for i in range(n_comp):
        vmap, index, uv = atlas.get_mesh(i)
        index = np.asarray(index, dtype=np.int64).reshape(-1, 3)
        sel = piece_tris[i]
        if len(index) != len(sel):
            raise RadiosityError("lightmap: xatlas dropped triangles (degenerate geometry?)")
        out_tris[sel] = index + base
        shading_vertex.append(piece_used[i][np.asarray(vmap, dtype=np.int64)])
        uvs.append(np.asarray(uv, dtype=np.float64))
        base += len(vmap)
        local_chart = np.full(len(sel), -1, dtype=np.int64)
        n_charts = atlas.get_mesh_chart_count(i)
        for k in range(n_charts):
            local_chart[np.asarray(atlas.get_mesh_chart(i, k).faces, dtype=np.int64)] = k
        # faces xatlas left out of every chart (zero area) each count as their own
        loose = local_chart < 0
        local_chart[loose] = n_charts + np.arange(int(loose.sum()))
        tri_chart[sel] = chart_base + local_chart
        chart_base += n_charts + int(loose.sum())
    shading_vertex = np.concatenate(shading_vertex)
    uv = np.concatenate(uvs)
    vertex_values = values[shading_vertex]

    px = uv * np.array([width, height], dtype=np.float64)
    image, state, owner, overlap = _rasterize(px, out_tris, tri_chart, vertex_values,
                                              height, width, 1.0)
    filled = state > 0
    if dilate:
        image, filled = _dilate(image, filled, dilate)
    return Lightmap(
        vertices=verts[shading_vertex],
        triangles=out_tris,
        uv=uv,
        vertex_radiance=vertex_values,
        cell_surface=np.asarray(mesh.element_surface, dtype=np.int64)[tri_element],
        triangle_element=tri_element,
        triangle_chart=tri_chart,
        shading_vertex=shading_vertex,
        image=image.astype(np.float32),
        coverage=state == 2,
        filled=filled,
        texel_triangle=owner,
        texels_per_unit=float(atlas.texels_per_unit),
        padding=padding,
        dilate=dilate,
        overlap_texels=int(overlap),
    )
