"""A z-buffered triangle rasterizer with perspective-correct Gouraud interpolation.

Pipeline, per call of :func:`render_image`:

1. world to camera space (numpy);
2. quads split into two triangles along the 0-2 diagonal;
3. per triangle (numba, parallel): trivial rejection against the view frustum,
   Sutherland-Hodgman clipping against the near plane and a guard band one
   image-size wide around the image (so fixed-point coordinates stay small),
   projection, snapping to a fixed-point grid of 1/256 pixel, fan triangulation;
4. binning into 32 x 32 pixel tiles (numba, serial, in input order);
5. per tile (numba, parallel over tiles): edge functions in exact int64
   arithmetic with a tie-break rule, so that every sample on an edge shared by
   two triangles is drawn by exactly one of them (no cracks, no double draw);
   z-test on 1/z (nearest wins; on equal depth the earlier cell wins);
   perspective-correct interpolation (attributes / z and 1/z are linear in
   screen space); box filter of the ``spp`` samples of each pixel.

Surfaces are one-sided: a triangle seen from its back is drawn black but still
hides what is behind it, except a cell marked ``front_only`` (one side of a
two-sided surface, whose other side lies a hair behind it, facing the other
way): seen from its back it is not drawn at all, so that of a surface and its
back copy only the one facing the camera reaches the depth test (two nearly
equal depths would otherwise z-fight: black speckle where the back wins).
Pixels where nothing is drawn are black.

The values interpolated are whatever the caller passes; this project passes
radiance L = B / pi (W sr^-1 m^-2 per channel), so the image is radiance.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from ..errors import RadiosityError
from ..geometry import clip_polygon, triangulate_cells
from ..jit import njit
from ..scene import Camera
from .camera import Projection

__all__ = ["render_image", "sample_offsets", "SUBPIXEL_BITS", "TILE"]

SUBPIXEL_BITS = 8
_SUB = 1 << SUBPIXEL_BITS          # fixed-point steps per pixel
TILE = 32                          # tile edge in pixels
_MAXV = 12                         # a triangle clipped by 5 planes has at most 8 corners
MAX_SPP = 1024                     # tile buffers grow with it: 32 * 32 * spp * (1 + C) doubles


def sample_offsets(spp: int) -> np.ndarray:
    """Sample positions inside a pixel, shape (spp, 2), in [0, 1).

    A perfect square gives a stratified sqrt(spp) x sqrt(spp) grid of cell
    centres (1 gives the pixel centre); other counts use the R2 low-discrepancy
    sequence (Roberts 2018), the same for every pixel.
    """
    spp = int(spp)
    if not 1 <= spp <= MAX_SPP:
        raise RadiosityError(f"samples per pixel must lie in 1..{MAX_SPP}, got {spp}")
    n = math.isqrt(spp)
    if n * n == spp:
        g = (np.arange(n) + 0.5) / n
        gx, gy = np.meshgrid(g, g)
        return np.stack([gx.ravel(), gy.ravel()], axis=1)
    phi = 1.324717957244746025960908854                 # plastic number
    k = np.arange(spp)[:, None]
    return np.mod(0.5 + k * np.array([1.0 / phi, 1.0 / phi ** 2]), 1.0)


# --------------------------------------------------------------------------- setup

@njit
def _setup_range(t0, t1, cam, tris, corner_idx, table, clip_planes, cull_planes,
                 focal, cx, cy, width, height, write, counts, offsets,
                 X, Y, IZ, A, FRONT, BOX):
    """Triangles t0..t1-1: clip, project, snap, fan-triangulate.

    With ``write`` false, store in ``counts[t]`` how many screen triangles
    triangle t makes (0 when culled); with ``write`` true, emit them into
    X, Y, IZ, A, FRONT, BOX from row ``offsets[t]``. (One function, not a call
    per triangle: passing 14 arrays with their reference counts costs more
    than the work for an unclipped triangle.)
    """
    nc = table.shape[1]
    ncol = 3 + nc
    poly = np.empty((_MAXV, ncol))
    tmp = np.empty((_MAXV, ncol))
    dist = np.empty(_MAXV)
    sx = np.empty(_MAXV, np.int64)
    sy = np.empty(_MAXV, np.int64)
    iz = np.empty(_MAXV)
    for t in range(t0, t1):
        if write and counts[t] == 0:
            continue
        for j in range(3):
            v = tris[t, j]
            poly[j, 0] = cam[v, 0]
            poly[j, 1] = cam[v, 1]
            poly[j, 2] = cam[v, 2]
            r = corner_idx[t, j]
            for k in range(nc):
                poly[j, 3 + k] = table[r, k]
        # Trivial rejection: all corners outside one plane of the view frustum.
        culled = False
        for p in range(cull_planes.shape[0]):
            nout = 0
            for j in range(3):
                d = (cull_planes[p, 0] * poly[j, 0] + cull_planes[p, 1] * poly[j, 1]
                     + cull_planes[p, 2] * poly[j, 2] + cull_planes[p, 3])
                if d < 0.0:
                    nout += 1
            if nout == 3:
                culled = True
        n = 3
        if not culled:
            need = False
            for p in range(clip_planes.shape[0]):
                for j in range(3):
                    d = (clip_planes[p, 0] * poly[j, 0] + clip_planes[p, 1] * poly[j, 1]
                         + clip_planes[p, 2] * poly[j, 2] + clip_planes[p, 3])
                    if d < 0.0:
                        need = True
            if need:
                for p in range(clip_planes.shape[0]):
                    a, b, c, d = (clip_planes[p, 0], clip_planes[p, 1], clip_planes[p, 2],
                                  clip_planes[p, 3])
                    for j in range(n):
                        dist[j] = a * poly[j, 0] + b * poly[j, 1] + c * poly[j, 2] + d
                    n = clip_polygon(poly, n, dist, tmp)
                    for j in range(n):
                        for k in range(ncol):
                            poly[j, k] = tmp[j, k]
                    if n < 3:
                        break
        if culled or n < 3:
            counts[t] = 0
            continue
        if not write:
            counts[t] = n - 2
            continue
        # Project and snap; keep 1/z and value/z for perspective-correct lerp.
        for j in range(n):
            z = poly[j, 2]
            sx[j] = np.int64(np.rint((cx + focal * poly[j, 0] / z) * _SUB))
            sy[j] = np.int64(np.rint((cy - focal * poly[j, 1] / z) * _SUB))
            iz[j] = 1.0 / z
        base = offsets[t]
        for f in range(n - 2):
            o = base + f
            i0, i1, i2 = 0, f + 1, f + 2
            area2 = ((sx[i1] - sx[i0]) * (sy[i2] - sy[i0])
                     - (sy[i1] - sy[i0]) * (sx[i2] - sx[i0]))
            # Pixel y points down, so a triangle counter-clockwise on screen (its
            # front, seen by the camera) has negative area here; flip it positive.
            front = area2 < 0
            if front:
                i1, i2 = i2, i1
            FRONT[o] = front
            for j in range(3):
                q = i0 if j == 0 else (i1 if j == 1 else i2)
                X[o, j] = sx[q]
                Y[o, j] = sy[q]
                IZ[o, j] = iz[q]
                for k in range(nc):
                    A[o, j, k] = poly[q, 3 + k] * iz[q]
            if area2 == 0:
                BOX[o, 0], BOX[o, 1], BOX[o, 2], BOX[o, 3] = 0, -1, 0, -1
                continue
            xmin = min(sx[i0], min(sx[i1], sx[i2]))
            xmax = max(sx[i0], max(sx[i1], sx[i2]))
            ymin = min(sy[i0], min(sy[i1], sy[i2]))
            ymax = max(sy[i0], max(sy[i1], sy[i2]))
            # Pixel p holds samples in [p * SUB, (p + 1) * SUB): floor division
            # gives exactly the pixels that can hold a covered sample.
            BOX[o, 0] = max(0, xmin // _SUB)
            BOX[o, 1] = min(width - 1, xmax // _SUB)
            BOX[o, 2] = max(0, ymin // _SUB)
            BOX[o, 3] = min(height - 1, ymax // _SUB)


# Two drivers over chunks of triangles, serial and parallel. They stay tiny so
# that the parallel one compiles fast; the work is in _setup_range.
@njit
def _setup_chunks_serial(step, cam, tris, corner_idx, table, clip_planes, cull_planes,
                         focal, cx, cy, width, height, write, counts, offsets,
                         X, Y, IZ, A, FRONT, BOX):
    nt = tris.shape[0]
    for c in range((nt + step - 1) // step):
        _setup_range(c * step, min(nt, (c + 1) * step), cam, tris, corner_idx, table,
                     clip_planes, cull_planes, focal, cx, cy, width, height, write,
                     counts, offsets, X, Y, IZ, A, FRONT, BOX)


@njit(parallel=True)
def _setup_chunks_parallel(step, cam, tris, corner_idx, table, clip_planes, cull_planes,
                           focal, cx, cy, width, height, write, counts, offsets,
                           X, Y, IZ, A, FRONT, BOX):
    nt = tris.shape[0]
    for c in prange((nt + step - 1) // step):
        _setup_range(c * step, min(nt, (c + 1) * step), cam, tris, corner_idx, table,
                     clip_planes, cull_planes, focal, cx, cy, width, height, write,
                     counts, offsets, X, Y, IZ, A, FRONT, BOX)


def _setup(parallel, chunks, cam, tris, corner_idx, table, clip_planes, cull_planes,
           focal, cx, cy, width, height):
    """Screen triangles of all input triangles, in input order.

    Returns X, Y (M, 3) int64 fixed-point corners (positive area), IZ (M, 3)
    1/z, A (M, 3, C) value/z, FRONT (M,) bool, BOX (M, 4) int64 inclusive pixel
    bounds x0, x1, y0, y1 (empty when x1 < x0), and counts (T,) int64: how many
    screen triangles each input triangle made.
    """
    drive = _setup_chunks_parallel if parallel else _setup_chunks_serial
    nt = len(tris)
    nc = table.shape[1]
    step = max(1, -(-nt // chunks))
    counts = np.zeros(nt, np.int64)
    offsets = np.zeros(nt + 1, np.int64)
    outs = (np.empty((0, 3), np.int64), np.empty((0, 3), np.int64), np.empty((0, 3)),
            np.empty((0, 3, nc)), np.empty(0, np.bool_), np.empty((0, 4), np.int64))
    args = (cam, tris, corner_idx, table, clip_planes, cull_planes,
            float(focal), float(cx), float(cy), int(width), int(height))
    drive(step, *args, False, counts, offsets, *outs)
    np.cumsum(counts, out=offsets[1:])
    m = int(offsets[-1])
    outs = (np.empty((m, 3), np.int64), np.empty((m, 3), np.int64), np.empty((m, 3)),
            np.empty((m, 3, nc)), np.empty(m, np.bool_), np.empty((m, 4), np.int64))
    drive(step, *args, True, counts, offsets, *outs)
    return (*outs, counts)


# --------------------------------------------------------------------------- raster

@njit
def _bin(BOX, ntx, nty):
    """Triangles per tile, CSR: tile k has tri_of[start[k]:start[k + 1]], in input order."""
    m = BOX.shape[0]
    count = np.zeros(ntx * nty, np.int64)
    for i in range(m):
        if BOX[i, 1] < BOX[i, 0] or BOX[i, 3] < BOX[i, 2]:
            continue
        for ty in range(BOX[i, 2] // TILE, BOX[i, 3] // TILE + 1):
            for tx in range(BOX[i, 0] // TILE, BOX[i, 1] // TILE + 1):
                count[ty * ntx + tx] += 1
    start = np.zeros(ntx * nty + 1, np.int64)
    for k in range(ntx * nty):
        start[k + 1] = start[k] + count[k]
    fill = start[:-1].copy()
    tri_of = np.empty(start[-1], np.int64)
    for i in range(m):
        if BOX[i, 1] < BOX[i, 0] or BOX[i, 3] < BOX[i, 2]:
            continue
        for ty in range(BOX[i, 2] // TILE, BOX[i, 3] // TILE + 1):
            for tx in range(BOX[i, 0] // TILE, BOX[i, 1] // TILE + 1):
                k = ty * ntx + tx
                tri_of[fill[k]] = i
                fill[k] += 1
    return start, tri_of


@njit
def _edge_bias(ax, ay, bx, by):
    """0 if samples exactly on edge a->b belong to this triangle, else -1.

    Ties go as if every sample were nudged by (eps, eps^2): on the edge's left
    (inside) iff dy < 0, or dy == 0 and dx > 0. The rule flips with the edge's
    direction, so of two triangles sharing an edge exactly one takes the
    sample, and a sample on a shared vertex goes to exactly one triangle.
    """
    dx = bx - ax
    dy = by - ay
    if dy < 0 or (dy == 0 and dx > 0):
        return 0
    return -1


@njit
def _span(c, d, k0, k1):
    """Narrow [k0, k1] to the integers k with c + k d >= 0."""
    if d > 0:
        k0 = max(k0, -(c // d))                    # ceil(-c / d)
    elif d < 0:
        k1 = min(k1, c // (-d))
    elif c < 0:
        k1 = k0 - 1
    return k0, k1


@njit
def _texel(data, off, w, h, u, v, k):
    """Bilinear, repeating lookup of channel k of texture (off, w, h) at (u, v):
    u right, v up, as :func:`radiosity.scene.texture.sample_bilinear`."""
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    c0 = int(x0) % w
    r0 = int(y0) % h
    c1 = (c0 + 1) % w
    r1 = (r0 + 1) % h
    t00 = data[off + (r0 * w + c0) * 3 + k]
    t01 = data[off + (r0 * w + c1) * 3 + k]
    t10 = data[off + (r1 * w + c0) * 3 + k]
    t11 = data[off + (r1 * w + c1) * 3 + k]
    return (t00 * (1 - fx) + t01 * fx) * (1 - fy) + (t10 * (1 - fx) + t11 * fx) * fy


@njit
def _raster_tile(tile, X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height,
                 ntx, image, TEX, TOFF, TW, TH):
    """Draw every triangle binned to one tile and resolve its pixels into image.

    With textures (``TOFF`` not empty) the 9 channels are ``a`` (3), ``b``
    (3), ``u``, ``v`` and texture id + 1 (0: none), and each sample resolves
    to ``b + albedo(u, v) * a`` before the box filter; a 10th channel, an
    emission map's id + 1, makes it ``glow(u, v) * b + albedo(u, v) * a``.
    """
    nc = A.shape[2]
    ns = offx.shape[0]
    inv_ns = 1.0 / ns
    if start[tile + 1] == start[tile]:
        return
    tx = tile % ntx
    ty = tile // ntx
    px0 = tx * TILE
    py0 = ty * TILE
    px1 = min(width, px0 + TILE) - 1
    py1 = min(height, py0 + TILE) - 1
    zb = np.zeros((TILE, TILE, ns))              # 1/z; 0 = nothing drawn yet
    cb = np.zeros((TILE, TILE, ns, nc))
    for q in range(start[tile], start[tile + 1]):
        i = tri_of[q]
        x0, x1, x2 = X[i, 0], X[i, 1], X[i, 2]
        y0, y1, y2 = Y[i, 0], Y[i, 1], Y[i, 2]
        area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
        inv_area = 1.0 / area
        b0 = _edge_bias(x1, y1, x2, y2)
        b1 = _edge_bias(x2, y2, x0, y0)
        b2 = _edge_bias(x0, y0, x1, y1)
        # Edge functions step by constants along a row of samples, so the
        # covered run of each sample row is solved for exactly, in integers.
        d0 = -(y2 - y1) * _SUB
        d1 = -(y0 - y2) * _SUB
        d2 = -(d0 + d1)
        iz0, iz1, iz2 = IZ[i, 0], IZ[i, 1], IZ[i, 2]
        front = FRONT[i]
        xa = max(BOX[i, 0], px0)
        xb = min(BOX[i, 1], px1)
        for py in range(max(BOX[i, 2], py0), min(BOX[i, 3], py1) + 1):
            ly = py - py0
            for s in range(ns):
                sxp = xa * _SUB + offx[s]
                syp = py * _SUB + offy[s]
                e0 = (x2 - x1) * (syp - y1) - (y2 - y1) * (sxp - x1)
                e1 = (x0 - x2) * (syp - y2) - (y0 - y2) * (sxp - x2)
                e2 = area - e0 - e1            # exact: the three sum to the area
                k0, k1 = _span(e0 + b0, d0, 0, xb - xa)
                k0, k1 = _span(e1 + b1, d1, k0, k1)
                k0, k1 = _span(e2 + b2, d2, k0, k1)
                for kk in range(k0, k1 + 1):
                    f0 = e0 + kk * d0
                    f1 = e1 + kk * d1
                    l0 = f0 * inv_area
                    l1 = f1 * inv_area
                    l2 = (area - f0 - f1) * inv_area
                    iz = l0 * iz0 + l1 * iz1 + l2 * iz2
                    lx = xa + kk - px0
                    if iz > zb[ly, lx, s]:
                        zb[ly, lx, s] = iz
                        if front:
                            w = 1.0 / iz
                            for k in range(nc):
                                cb[ly, lx, s, k] = (l0 * A[i, 0, k] + l1 * A[i, 1, k]
                                                    + l2 * A[i, 2, k]) * w
                        else:
                            for k in range(nc):
                                cb[ly, lx, s, k] = 0.0
    if TOFF.shape[0] > 0:
        for py in range(py0, py1 + 1):
            for px in range(px0, px1 + 1):
                for k in range(3):
                    image[py, px, k] = 0.0
                for s in range(ns):
                    c = cb[py - py0, px - px0, s]
                    tid = int(c[8] + 0.5) - 1
                    eid = int(c[9] + 0.5) - 1 if nc > 9 else -1
                    for k in range(3):
                        albedo = 1.0
                        if tid >= 0:
                            albedo = _texel(TEX, TOFF[tid], TW[tid], TH[tid], c[6], c[7], k)
                        glow = 1.0
                        if eid >= 0:
                            glow = _texel(TEX, TOFF[eid], TW[eid], TH[eid], c[6], c[7], k)
                        image[py, px, k] += (glow * c[3 + k] + albedo * c[k]) * inv_ns
        return
    for py in range(py0, py1 + 1):
        for px in range(px0, px1 + 1):
            for k in range(nc):
                acc = 0.0
                for s in range(ns):
                    acc += cb[py - py0, px - px0, s, k]
                image[py, px, k] = acc * inv_ns


@njit
def _raster_serial(X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height, ntx, nty,
                   TEX, TOFF, TW, TH):
    image = np.zeros((height, width, 3 if TOFF.shape[0] > 0 else A.shape[2]), np.float32)
    for tile in range(ntx * nty):
        _raster_tile(tile, X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height,
                     ntx, image, TEX, TOFF, TW, TH)
    return image


@njit(parallel=True)
def _raster_parallel(X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height,
                     ntx, nty, TEX, TOFF, TW, TH):
    image = np.zeros((height, width, 3 if TOFF.shape[0] > 0 else A.shape[2]), np.float32)
    # Tiles cover disjoint pixels, so tasks never write the same memory.
    for tile in prange(ntx * nty):
        _raster_tile(tile, X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height,
                     ntx, image, TEX, TOFF, TW, TH)
    return image


# Work below these sizes runs on one thread: waking the thread pool can cost
# more than it saves, most on a busy machine. (On 2 shared cores, the 3000-patch
# Cornell box at 256 x 256, spp 4: 16 to 22 ms serial; parallel 9 ms when the
# machine was idle, 40 to 96 ms when other jobs ran.) NUMBA_NUM_THREADS caps
# the threads.
PARALLEL_MIN_TRIANGLES = 1 << 16
PARALLEL_MIN_SAMPLES = 1 << 20


# --------------------------------------------------------------------------- public

def _planes(proj: Projection, guard: float, near: float) -> np.ndarray:
    """Half-spaces a x + b y + c z + d >= 0 (camera space) bounding the view.

    The side planes pass through the eye and hold pixel x in [-guard, W + guard]
    and y in [-guard, H + guard]; with the near plane they are the frustum.
    """
    f, cx, cy, w, h = proj.focal, proj.cx, proj.cy, proj.width, proj.height
    return np.array([
        [0.0, 0.0, 1.0, -near],
        [f, 0.0, cx + guard, 0.0],
        [-f, 0.0, w + guard - cx, 0.0],
        [0.0, -f, cy + guard, 0.0],
        [0.0, f, h + guard - cy, 0.0],
    ])


def render_image(camera: Camera, vertices, cells, vertex_values, *, spp: int = 4,
                 flat_values=None, near: float | None = None, textures=None,
                 front_only=None) -> np.ndarray:
    """Rasterize cells seen by a pinhole camera.

    Parameters
    ----------
    camera : Camera
        Position, look-at, up, vertical ``fov`` in degrees, image width x height.
    vertices : (W, 3) array_like
        World positions, scene units.
    cells : (N, 4) or (N, 3) array_like of int
        Quads, or triangles (-1 in the 4th column), counter-clockwise seen from
        the front. Quads are drawn as triangles (0, 1, 2) and (0, 2, 3).
    vertex_values : (W, C) or (W,) array_like, or None
        Per-vertex *radiance* L (W sr^-1 m^-2, per channel, usually C = 3),
        interpolated perspective-correctly over each triangle (Gouraud).
        Ignored (may be None) when ``flat_values`` is given.
    spp : int, default 4
        Samples per pixel, averaged with a box filter. A square number gives a
        stratified grid; 1 samples pixel centres.
    flat_values : (N, C) or (N,) array_like, optional
        Per-cell radiance: draw each cell constant (flat shading) instead.
    near : float, optional
        Near clipping distance along the view direction, scene units; anything
        closer is cut away. Default: 1e-5 times the largest camera-space
        coordinate of any vertex (depth is stored as 1/z in float64, so a
        small near distance costs no depth precision).
    textures : list of (H, W, 3) float32, optional
        Albedo maps (:mod:`radiosity.scene.texture`). Then the values have 9
        channels, ``a`` (3), ``b`` (3), ``u``, ``v`` and the texture's index
        + 1 (0: none, a constant over each cell), and each sample shows
        ``b + albedo(u, v) * a`` (for radiance: ``a`` the irradiance over pi,
        ``b`` the emitted radiance), sampled bilinearly, before the box
        filter; the image has 3 channels. A 10th channel, the index + 1 of an
        emission map among ``textures`` (0: none), multiplies ``b`` by that
        map at (u, v): ``glow(u, v) * b + albedo(u, v) * a``.
    front_only : (N,) array_like of bool, optional
        Cells not drawn at all where seen from the back (default: none): the
        cells of two-sided surfaces, whose back copy, facing the other way a
        hair behind, is what that side shows. Other cells seen from the back
        are drawn black and hide what lies behind them.

    Returns
    -------
    (H, W, C) float32
        Radiance per pixel, row 0 at the top. Back faces are black (0);
        background is black.
    """
    proj = Projection.from_camera(camera)
    verts = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.int64)
    if not np.all(np.isfinite(verts)):
        raise ValueError("vertex positions must be finite")
    if cells.ndim != 2 or cells.shape[1] not in (3, 4):
        raise ValueError(f"cells must have shape (N, 3) or (N, 4), got {cells.shape}")
    if cells.shape[1] == 3:
        cells = np.concatenate([cells, np.full((len(cells), 1), -1, np.int64)], axis=1)
    if len(cells) and (cells[:, :3].min() < 0 or cells.max() >= len(verts)):
        raise ValueError("cell vertex index out of range")
    if flat_values is not None:
        table = np.asarray(flat_values, dtype=np.float64)
        if table.shape[0] != len(cells):
            raise ValueError(f"flat_values needs one row per cell ({len(cells)}), "
                             f"got {table.shape}")
    else:
        if vertex_values is None:
            raise ValueError("pass vertex_values or flat_values")
        table = np.asarray(vertex_values, dtype=np.float64)
        if table.shape[0] != len(verts):
            raise ValueError(f"vertex_values needs one row per vertex ({len(verts)}), "
                             f"got {table.shape}")
    table = np.ascontiguousarray(table.reshape(len(table), -1))
    nc = table.shape[1]
    offsets = sample_offsets(spp)
    offx = np.minimum(np.rint(offsets[:, 0] * _SUB), _SUB - 1).astype(np.int64)
    offy = np.minimum(np.rint(offsets[:, 1] * _SUB), _SUB - 1).astype(np.int64)

    width, height = proj.width, proj.height
    tex, toff, tw, th = _texture_table(textures, nc)
    if len(cells) == 0:
        return np.zeros((height, width, 3 if len(toff) else nc), np.float32)
    cam = np.ascontiguousarray(proj.to_camera(verts))
    tris, tri_cell = triangulate_cells(cells)
    corner_idx = (np.repeat(tri_cell[:, None], 3, axis=1) if flat_values is not None
                  else tris)
    corner_idx = np.ascontiguousarray(corner_idx)
    if near is None:
        reach = float(np.abs(cam).max()) if len(cam) else 1.0
        near = 1e-5 * max(reach, 1e-300)
    if not near > 0:
        raise ValueError(f"near distance must be positive, got {near}")
    guard = float(max(width, height))
    clip = _planes(proj, guard, float(near))
    cull = _planes(proj, 0.0, float(near))
    threads = numba.get_num_threads()
    par = threads > 1 and len(tris) >= PARALLEL_MIN_TRIANGLES
    X, Y, IZ, A, FRONT, BOX, counts = _setup(par, 8 * threads if par else 1, cam, tris,
                                             corner_idx, table, clip, cull, proj.focal,
                                             proj.cx, proj.cy, width, height)
    if front_only is not None:
        front_only = np.asarray(front_only, dtype=bool).reshape(-1)
        if front_only.shape != (len(cells),):
            raise ValueError(f"front_only needs one flag per cell ({len(cells)}), "
                             f"got {front_only.shape}")
        hidden = ~FRONT & np.repeat(front_only[tri_cell], counts)
        BOX[hidden] = (0, -1, 0, -1)             # an empty box: binned nowhere
    ntx = -(-width // TILE)
    nty = -(-height // TILE)
    start, tri_of = _bin(BOX, ntx, nty)
    raster = _raster_parallel if threads > 1 and width * height * len(offx) \
        >= PARALLEL_MIN_SAMPLES else _raster_serial
    return raster(X, Y, IZ, A, FRONT, BOX, start, tri_of, offx, offy, width, height, ntx, nty,
                  tex, toff, tw, th)


def _texture_table(textures, nc: int):
    """The albedo maps as one flat float32 array and per map its offset, width, height."""
    if not textures:
        return np.zeros(0, np.float32), np.zeros(0, np.int64), np.zeros(0, np.int64), \
            np.zeros(0, np.int64)
    if nc not in (9, 10):
        raise ValueError(f"textured values need 9 or 10 channels (a, b, u, v, texture, "
                         f"emission texture), got {nc}")
    flat = [np.ascontiguousarray(t, dtype=np.float32).reshape(-1) for t in textures]
    sizes = np.array([len(f) for f in flat], np.int64)
    toff = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    tw = np.array([t.shape[1] for t in textures], np.int64)
    th = np.array([t.shape[0] for t in textures], np.int64)
    return np.concatenate(flat), toff, tw, th
