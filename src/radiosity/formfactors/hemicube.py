"""Hemicube form factors (Cohen and Greenberg 1985).

A unit hemicube sits on each sending patch's centre, oriented by the patch
normal: a top face z = 1 with (x, y) in [-1, 1]^2 and four half side faces. Every
patch of the scene is projected onto the five faces and rasterized with a
z-buffer, so each hemicube pixel records the nearest patch in its direction.
Summing the pixels' *delta form factors* over the pixels a patch won gives the
form factor F_ij from the sending patch i to receiving patch j.

Delta form factors are the form factors from the differential area at the
hemicube's centre to each pixel. Cohen and Greenberg evaluate the integrand at
the pixel centre (top: dA / (pi (x^2 + y^2 + 1)^2); side: z dA / (pi (y^2 + z^2
+ 1)^2)); we integrate each pixel exactly with Lambert's contour formula
instead (``delta="exact"``, the default), so that the pixels of one hemicube sum
to 1 to rounding and closure holds by construction. ``delta="midpoint"`` keeps the
textbook formula.

Conventions: one-sided surfaces. A receiver whose front faces the hemicube
centre contributes its id; a receiver seen from behind is opaque and black (it
hides what lies behind it and receives nothing), as in the path tracer.
Coverage follows a top-left fill rule, so a pixel centre on an edge shared by two
patches is counted exactly once.

Glass (``transmission``, thin panes: docs/glass.md): a pane wins its pixels as
any patch (its own diffuse radiosity sees its full solid angle). Pixels whose
nearest cell is a pane, from either side, are then *peeled*: the hemicube is
filled again keeping only fragments strictly beyond that pixel's depth, and
the patch found there receives the pixel's delta form factor times the
pane's luminance-weighted T; through a pane again, again, up to 8 panes in
series (:data:`radiosity.rays.MAX_CROSSINGS`), each a product. This is exact
for panes in series (depth peeling, float64 depths: a two-sided pane's back
copy 1e-6 of the extent behind its front is a layer of its own, of T = 1), at
the cost of one more pass over the receivers per layer for the hemicubes that
see glass. Without glass nothing changes, bit for bit.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numba as nb
import numpy as np
import scipy.sparse as sp

from ..errors import RadiosityError
from ..geometry import clip_polygon, newell_area_vector, tangent_frames
from ..jit import njit
from .sparse import CSRBuilder

__all__ = ["delta_form_factors", "hemicube_form_factors", "HemicubeRows", "FACE_AXES",
           "auto_resolution", "hemicube_resolution"]

#: The five faces as signed axes of the patch frame (0 = t1, 1 = t2, 2 = the
#: normal): per face, the forward axis and its sign, then the screen-u and
#: screen-v axes with theirs; on the four side faces v is the normal. Faces are
#: in the order of :func:`delta_form_factors` (top, +x, -x, +y, -y).
FACE_AXES = np.array([
    # fwd axis, fwd sign, u axis, u sign, v axis, v sign
    [2, 1, 0, 1, 1, 1],      # top
    [0, 1, 1, 1, 2, 1],      # +x
    [0, -1, 1, -1, 2, 1],    # -x
    [1, 1, 0, -1, 2, 1],     # +y
    [1, -1, 0, 1, 2, 1],     # -y
], dtype=np.int64)


def _face_pixel_corners(res: int):
    """Corners of every hemicube pixel in the patch frame, (n_pixels, 4, 3)."""
    out = []
    for face in range(5):
        rows = res if face == 0 else res // 2
        v0 = -1.0 if face == 0 else 0.0
        u = np.linspace(-1.0, 1.0, res + 1)
        v = np.linspace(v0, 1.0, rows + 1)
        uu0, vv0 = np.meshgrid(u[:-1], v[:-1])
        uu1, vv1 = np.meshgrid(u[1:], v[1:])
        cu = np.stack([uu0, uu1, uu1, uu0], axis=-1)
        cv = np.stack([vv0, vv0, vv1, vv1], axis=-1)
        fa, fs, ua, us, va, vs = FACE_AXES[face]
        pts = np.zeros(cu.shape + (3,))
        pts[..., fa] = fs * 1.0
        pts[..., ua] = us * cu
        pts[..., va] = vs * cv
        out.append(pts.reshape(-1, 4, 3))
    return np.concatenate(out)


@lru_cache(maxsize=8)
def delta_form_factors(res: int, delta: str = "exact") -> np.ndarray:
    """Delta form factors of every hemicube pixel, faces concatenated.

    Layout: the top face (res x res, row-major, v rows then u columns), then the
    four side faces (+x, -x, +y, -y), each (res/2) x res.

    Parameters
    ----------
    res : int
        Pixels along a full face edge; must be even.
    delta : {"exact", "midpoint"}
        ``exact`` integrates each pixel with Lambert's contour formula (sums to
        1); ``midpoint`` is Cohen and Greenberg's pixel-centre formula.

    Returns
    -------
    (3 res^2,) float64
    """
    if res < 2 or res % 2:
        raise ValueError("hemicube resolution must be an even number >= 2")
    corners = _face_pixel_corners(res)
    if delta == "midpoint":
        centre = corners.mean(axis=1)
        d_a = (2.0 / res) ** 2
        r2 = (centre ** 2).sum(axis=1)
        # cos at the patch (z / r) times cos at the pixel (face distance 1 / r), / (pi r^2)
        return centre[:, 2] * d_a / (np.pi * r2 ** 2)
    if delta != "exact":
        raise ValueError(f"unknown delta form factor rule '{delta}'")
    r = corners / np.linalg.norm(corners, axis=2, keepdims=True)
    total = np.zeros(len(corners))
    for k in range(4):
        a, b = r[:, k], r[:, (k + 1) % 4]
        cr = np.cross(a, b)
        sin = np.linalg.norm(cr, axis=1)
        gamma = np.arctan2(sin, (a * b).sum(axis=1))
        total += gamma * cr[:, 2] / np.maximum(sin, 1e-300)
    return np.abs(total) / (2.0 * np.pi)


@njit(inline="always")
def _canonical_edges(px, py, m, edge):
    """Edges of a convex polygon set up for the exact coverage test.

    Each edge is written from its lexicographically first endpoint, so the two
    patches sharing an edge evaluate it with the same operands and get exactly
    opposite values on it; ``edge[k]`` holds (x, y of that endpoint, its
    difference vector, the sign that makes inside positive, 1 if the edge owns
    centres lying exactly on it by the top-left rule). Returns the orientation
    of the polygon (+1 or -1), or 0 for a degenerate one.
    """
    area = 0.0
    for k in range(m):
        k2 = k + 1 if k + 1 < m else 0
        area += px[k] * py[k2] - px[k2] * py[k]
    if area == 0.0:
        return 0.0
    sign = 1.0 if area > 0 else -1.0
    for k in range(m):
        k2 = k + 1 if k + 1 < m else 0
        a = k
        b = k2
        flip = sign
        if px[k2] < px[k] or (px[k2] == px[k] and py[k2] < py[k]):
            a = k2
            b = k
            flip = -sign
        ex = px[b] - px[a]
        ey = py[b] - py[a]
        edge[k, 0] = px[a]
        edge[k, 1] = py[a]
        edge[k, 2] = ex
        edge[k, 3] = ey
        edge[k, 4] = flip
        # top-left rule: a shared edge is owned by exactly one of its patches
        oy = ey * flip
        edge[k, 5] = 1.0 if oy < 0.0 or (oy == 0.0 and ex * flip > 0.0) else 0.0
    return sign


@njit(inline="always")
def _covers(edge, m, x, y):
    """Exact test of the point (x, y) against edges from :func:`_canonical_edges`."""
    for k in range(m):
        e = (edge[k, 2] * (y - edge[k, 1]) - edge[k, 3] * (x - edge[k, 0])) * edge[k, 4]
        if e < 0.0 or (e == 0.0 and edge[k, 5] == 0.0):
            return False
    return True


@njit
def _raster_face(px, py, m, sign, edge, cols, rows, base, nsu, nsv, nfw, dplane, u0, du,
                 v0, dv, item_id, zbuf, ident, zlim):
    """Rasterize a convex projected polygon into one face's buffers.

    px, py are pixel coordinates of the m vertices, ``sign`` and ``edge`` what
    :func:`_canonical_edges` made of them; pixel centres lie at (i + 0.5,
    j + 0.5). Each row's span is found from the edges, then its two ends are
    settled by the exact test, so the fill rule holds while the interior costs
    one depth compare per pixel. Depth is stored as 1 / fw, which is affine in
    screen space; larger is nearer.
    """
    ymin = py[0]
    ymax = py[0]
    for k in range(1, m):
        ymin = min(ymin, py[k])
        ymax = max(ymax, py[k])
    j0 = max(0, int(math.floor(ymin - 0.5)))
    j1 = min(rows - 1, int(math.ceil(ymax - 0.5)))
    for j in range(j0, j1 + 1):
        y = j + 0.5
        # span of the row: intersect the half-planes (edges as x-constraints)
        xl = -1e300
        xr = 1e300
        empty = False
        for k in range(m):
            k2 = k + 1 if k + 1 < m else 0
            ex = (px[k2] - px[k]) * sign
            ey = (py[k2] - py[k]) * sign
            # inside: ex (y - py) - ey (x - px) >= 0
            c = ex * (y - py[k])
            if ey > 0.0:
                xr = min(xr, px[k] + c / ey)
            elif ey < 0.0:
                xl = max(xl, px[k] + c / ey)
            elif c < 0.0:
                empty = True
        if empty or xl > xr + 1.0:
            continue
        # centres clearly inside [xl, xr] need no test; within rounding of an
        # edge, the exact test and the fill rule decide
        tol = 1e-7
        i0 = int(math.ceil(xl - 0.5))
        i1 = int(math.floor(xr - 0.5))
        if xl - (i0 - 0.5) < tol and _covers(edge, m, i0 - 0.5, y):
            i0 -= 1
        if (i0 + 0.5) - xl < tol and not _covers(edge, m, i0 + 0.5, y):
            i0 += 1
        if (i1 + 1.5) - xr < tol and _covers(edge, m, i1 + 1.5, y):
            i1 += 1
        if xr - (i1 + 0.5) < tol and not _covers(edge, m, i1 + 0.5, y):
            i1 -= 1
        i0 = max(i0, 0)
        i1 = min(i1, cols - 1)
        if i0 > i1:
            continue
        v = v0 + y * dv
        row_inv = (nsv * v + nfw) / dplane
        step = nsu * du / dplane
        inv = row_inv + nsu * (u0 + (i0 + 0.5) * du) / dplane
        p = base + j * cols + i0
        for i in range(i0, i1 + 1):
            if inv > zbuf[p] and inv < zlim[p]:
                zbuf[p] = inv
                item_id[p] = ident
            inv += step
            p += 1


# Outcodes: bit 5 f + k is set when a vertex lies strictly outside plane k of
# face f's frustum (k: right, left, top, bottom, near); bit 25 when it is not
# above the hemicube's base. A receiver whose vertices share a bit misses that
# face (or the whole hemicube); one whose vertices set no bit of a face lies
# wholly inside it and needs no clipping.
_BELOW = 1 << 25


@njit(inline="always")
def _side_code(fw, u, z, near):
    """Outcode bits of a point against one side face (forward fw, across u, up z)."""
    code = 0
    if u > fw:
        code |= 1
    if -u > fw:
        code |= 2
    if z > fw:
        code |= 4
    if z < 0.0:
        code |= 8
    if fw < near:
        code |= 16
    return code


@njit
def _outcode(x, y, z, near):
    code = 0
    # top: forward z, u = x, v = y in [-1, 1]
    if x > z:
        code |= 1
    if -x > z:
        code |= 2
    if y > z:
        code |= 4
    if -y > z:
        code |= 8
    if z < near:
        code |= 16
    # sides, as FACE_AXES orders them: +x, -x, +y, -y, each with v = z in [0, 1]
    code |= _side_code(x, y, z, near) << 5
    code |= _side_code(-x, -y, z, near) << 10
    code |= _side_code(y, -x, z, near) << 15
    code |= _side_code(-y, x, z, near) << 20
    if z <= near:
        code |= _BELOW
    return code


_SMALL = 48   # box pixels below which testing every centre beats row spans


@njit
def _hemicube_one(c, frame, vertices, cells, nvert, rnormal, roffset, res, near, face_axes,
                  item_id, zbuf, ccentre, cradius, csize, zlim):
    """Fill the item buffer of one hemicube at centre c with frame (t1, t2, n).

    Only fragments strictly beyond ``zlim`` are kept (per pixel, in the buffer's
    1 / depth, where larger is nearer: ``inv < zlim``; ``inf`` keeps
    everything); the glass passes peel layers with it.

    The scene's vertices are moved into the patch frame once and given
    outcodes; each receiver then combines its corners' codes to find the faces
    it can touch. Receivers come in clusters of ``csize`` consecutive patches
    with bounding spheres, and a cluster wholly below the base is skipped.
    """
    nrec = cells.shape[0]
    nv = vertices.shape[0]
    loc = np.empty((nv, 3))
    code = np.empty(nv, np.int64)
    for v in range(nv):
        dx = vertices[v, 0] - c[0]
        dy = vertices[v, 1] - c[1]
        dz = vertices[v, 2] - c[2]
        x = frame[0, 0] * dx + frame[0, 1] * dy + frame[0, 2] * dz
        y = frame[1, 0] * dx + frame[1, 1] * dy + frame[1, 2] * dz
        z = frame[2, 0] * dx + frame[2, 1] * dy + frame[2, 2] * dz
        loc[v, 0] = x
        loc[v, 1] = y
        loc[v, 2] = z
        code[v] = _outcode(x, y, z, near)
    near_poly = np.empty((4, 3))  # a receiver as (forward, u, v), to clip at the near plane
    near_dist = np.empty(4)
    clipped = np.empty((8, 3))
    px = np.empty(6)
    py = np.empty(6)
    nloc = np.empty(3)
    edge = np.empty((6, 6))       # of the polygon being filled
    for p in range(item_id.shape[0]):
        item_id[p] = -1
        zbuf[p] = 0.0
    for cl in range(ccentre.shape[0]):
        dx = ccentre[cl, 0] - c[0]
        dy = ccentre[cl, 1] - c[1]
        dz = ccentre[cl, 2] - c[2]
        if frame[2, 0] * dx + frame[2, 1] * dy + frame[2, 2] * dz + cradius[cl] < near:
            continue
        for j in range(cl * csize, min(nrec, (cl + 1) * csize)):
            n = nvert[j]
            c_and = code[cells[j, 0]]
            c_or = c_and
            for k in range(1, n):
                cv = code[cells[j, k]]
                c_and &= cv
                c_or |= cv
            if c_and & _BELOW:
                continue
            # signed distance of the hemicube centre from receiver j's plane
            side = rnormal[j, 0] * c[0] + rnormal[j, 1] * c[1] + rnormal[j, 2] * c[2] - roffset[j]
            v0 = cells[j, 0]
            scale = abs(loc[v0, 0]) + abs(loc[v0, 1]) + abs(loc[v0, 2]) + 1e-300
            if abs(side) <= 1e-9 * scale:
                continue                      # seen edge-on: covers no solid angle
            # back faces occlude but receive nothing: -3 - j keeps which cell for glass
            ident = j if side > 0 else -3 - j
            for a in range(3):
                nloc[a] = frame[a, 0] * rnormal[j, 0] + frame[a, 1] * rnormal[j, 1] + frame[a, 2] * rnormal[j, 2]
            dpl = nloc[0] * loc[v0, 0] + nloc[1] * loc[v0, 1] + nloc[2] * loc[v0, 2]
            base = 0
            for f in range(5):
                rows = res if f == 0 else res // 2
                if (c_and >> (5 * f)) & 31:
                    base += rows * res
                    continue
                fa = face_axes[f, 0]
                fsg = face_axes[f, 1]
                ua = face_axes[f, 2]
                usg = face_axes[f, 3]
                va = face_axes[f, 4]
                vsg = face_axes[f, 5]
                vmin = -1.0 if f == 0 else 0.0
                scale_u = res / 2.0
                scale_v = rows / (1.0 - vmin)
                if (c_or >> (5 * f)) & 16:
                    for k in range(n):
                        vk = cells[j, k]
                        w = fsg * loc[vk, fa]
                        near_poly[k, 0] = w
                        near_poly[k, 1] = usg * loc[vk, ua]
                        near_poly[k, 2] = vsg * loc[vk, va]
                        near_dist[k] = w - near
                    m = clip_polygon(near_poly, n, near_dist, clipped)
                    if m < 3:
                        base += rows * res
                        continue
                    for k in range(m):
                        px[k] = (clipped[k, 1] / clipped[k, 0] + 1.0) * scale_u
                        py[k] = (clipped[k, 2] / clipped[k, 0] - vmin) * scale_v
                else:
                    m = n
                    for k in range(n):
                        vk = cells[j, k]
                        w = fsg * loc[vk, fa]
                        px[k] = (usg * loc[vk, ua] / w + 1.0) * scale_u
                        py[k] = (vsg * loc[vk, va] / w - vmin) * scale_v
                xmin = px[0]
                xmax = px[0]
                ymin = py[0]
                ymax = py[0]
                for k in range(1, m):
                    xmin = min(xmin, px[k])
                    xmax = max(xmax, px[k])
                    ymin = min(ymin, py[k])
                    ymax = max(ymax, py[k])
                i0 = max(0, int(math.ceil(xmin - 0.5)))
                i1 = min(res - 1, int(math.floor(xmax - 0.5)))
                j0 = max(0, int(math.ceil(ymin - 0.5)))
                j1 = min(rows - 1, int(math.floor(ymax - 0.5)))
                sign = 0.0
                if i0 <= i1 and j0 <= j1:
                    sign = _canonical_edges(px, py, m, edge)
                if sign != 0.0:
                    nfw = fsg * nloc[fa]
                    nsu = usg * nloc[ua]
                    nsv = vsg * nloc[va]
                    if (i1 - i0 + 1) * (j1 - j0 + 1) <= _SMALL:
                        # every pixel centre of the box, tested exactly; inline,
                        # because a call per receiver costs more than the test
                        step = nsu / (scale_u * dpl)
                        for jj in range(j0, j1 + 1):
                            y = jj + 0.5
                            row_inv = (nsv * (vmin + y / scale_v) + nfw - nsu) / dpl
                            p = base + jj * res
                            for ii in range(i0, i1 + 1):
                                x = ii + 0.5
                                if _covers(edge, m, x, y):
                                    inv = row_inv + x * step
                                    if inv > zbuf[p + ii] and inv < zlim[p + ii]:
                                        zbuf[p + ii] = inv
                                        item_id[p + ii] = ident
                    else:
                        _raster_face(px, py, m, sign, edge, res, rows, base, nsu, nsv, nfw, dpl,
                                     -1.0, 1.0 / scale_u, vmin, 1.0 / scale_v,
                                     item_id, zbuf, ident, zlim)
                base += rows * res


@njit
def _one_row(k, senders, centres, frames, vertices, cells, nvert, rnormal, roffset, res, near,
             face_axes, dff, out, ccentre, cradius, csize, trans, has_glass, max_layers):
    """``out[k, :] = F[senders[k], :]`` (float32).

    With glass (``trans[j] > 0``), pixels whose nearest cell is a pane (either
    side) are peeled: the hemicube is filled again keeping only what lies
    beyond each such pixel's depth, and the next layer receives the pixel's
    delta form factor times the product of ``trans`` over the panes in front
    of it, up to ``max_layers`` panes (module notes).
    """
    npix = dff.shape[0]
    i = senders[k]
    item_id = np.empty(npix, np.int32)
    zbuf = np.empty(npix)
    zlim = np.full(npix, np.inf)
    _hemicube_one(centres[i], frames[i], vertices, cells, nvert, rnormal, roffset, res, near,
                  face_axes, item_id, zbuf, ccentre, cradius, csize, zlim)
    for p in range(npix):
        j = item_id[p]
        if j >= 0:
            out[k, j] += dff[p]
    if not has_glass:
        return
    weight = np.ones(npix)
    for _ in range(max_layers):
        more = False
        for p in range(npix):
            j = item_id[p]
            c = j if j >= 0 else -3 - j
            if j != -1 and trans[c] > 0.0:
                weight[p] *= trans[c]
                zlim[p] = zbuf[p]           # strictly beyond this pane from now on
                more = True
            else:
                zlim[p] = -1.0              # nothing passes: below every depth
        if not more:
            return
        _hemicube_one(centres[i], frames[i], vertices, cells, nvert, rnormal, roffset, res,
                      near, face_axes, item_id, zbuf, ccentre, cradius, csize, zlim)
        for p in range(npix):
            j = item_id[p]
            if j >= 0:
                out[k, j] += dff[p] * weight[p]


@njit(parallel=True)
def _hemicube_rows(senders, *args):
    for k in nb.prange(senders.shape[0]):
        _one_row(k, senders, *args)


@njit
def _hemicube_rows_serial(senders, *args):
    """One thread: for a single row (the matrix-free oracle) threads cost more than they give."""
    for k in range(senders.shape[0]):
        _one_row(k, senders, *args)


_CLUSTER = 32


class _Receivers:
    """Receiver polygons packed for the kernel."""

    def __init__(self, vertices, cells):
        cells = np.asarray(cells)
        self.nvert = np.where(cells[:, 3] >= 0, 4, 3).astype(np.int64)
        idx = np.where(cells >= 0, cells, cells[:, [0]])
        # only the patches' own corners: the kernel moves every one into each
        # hemicube's frame, and element vertices would be dead weight
        used, local = np.unique(idx, return_inverse=True)
        self.vertices = np.ascontiguousarray(vertices[used], dtype=np.float64)
        self.cells = np.ascontiguousarray(local.reshape(idx.shape), dtype=np.int64)
        # plane through the centroid with the Newell normal (robust for quads)
        v = vertices[idx]
        nrm = newell_area_vector(v)
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        self.normal = np.ascontiguousarray(nrm)
        cen = v.sum(axis=1) / 4.0
        tri = self.nvert == 3
        cen[tri] = v[tri, :3].mean(axis=1)
        self.offset = (nrm * cen).sum(axis=1)
        # bounding spheres of runs of consecutive patches (neighbours on a surface)
        self.csize = _CLUSTER
        k = (len(cells) + _CLUSTER - 1) // _CLUSTER
        pad = k * _CLUSTER - len(cells)
        pts = np.concatenate([v, np.repeat(v[-1:], pad, axis=0)]).reshape(k, _CLUSTER * 4, 3)
        lo, hi = pts.min(axis=1), pts.max(axis=1)
        self.ccentre = np.ascontiguousarray(0.5 * (lo + hi))
        self.cradius = np.ascontiguousarray(
            np.linalg.norm(pts - self.ccentre[:, None, :], axis=2).max(axis=1) * (1 + 1e-9))


def auto_resolution(n_patches: int) -> int:
    """Default hemicube resolution: 256 up to 1500 patches, 128 above.

    Measured on the Cornell box against the path-traced reference: at 3000
    patches, 128 and 256 give the same image error (3.49% and 3.52% relative
    L1) and per-surface means, while 128 costs half the time. Every hemicube
    costs a pass over every patch plus its pixels, so finer meshes want fewer
    pixels each; small meshes can afford 256 against aliasing of small patches.
    """
    return 256 if n_patches <= 1500 else 128


def hemicube_resolution(resolution: int | None, n_patches: int) -> int:
    """The hemicube resolution to use: ``resolution`` checked, or the default.

    The one place the default lives: ``None`` gives :func:`auto_resolution` of
    the patch count; anything else must be an even whole number >= 2.
    """
    if resolution is None:
        return auto_resolution(n_patches)
    if isinstance(resolution, bool) or int(resolution) != resolution or resolution < 2 \
            or resolution % 2:
        raise RadiosityError(f"hemicube resolution must be an even number >= 2, got {resolution}")
    return int(resolution)


class HemicubeRows:
    """Form factor rows on demand: ``row(i)`` runs one hemicube from patch i.

    A row oracle for matrix-free progressive refinement (memory O(n)), and the
    engine behind :func:`hemicube_form_factors`.

    Parameters
    ----------
    mesh : Mesh
    resolution : int
        Hemicube pixels along a full face edge (even).
    delta : {"exact", "midpoint"}
    senders : {"patches", "elements"}
        Where the hemicubes sit: on patches (the P x P matrix), or on elements
        (an E x P matrix F_ej from element e to patch j, for gathering element
        radiosity from a patch solution, Cohen et al. 1986). Receivers are
        always the patches.
    transmission : (P,) or (P, 3) array_like, optional
        Thin-pane transmission of each patch (per channel: reduced to its
        luminance-weighted mean, :data:`radiosity.rays.LUMINANCE`); light from
        a sender crosses panes (module notes). None or all 0: no glass, bit for
        bit the result without the argument.
    """

    def __init__(self, mesh, resolution: int | None = None, delta: str = "exact",
                 senders: str = "patches", transmission=None):
        self.mesh = mesh
        self.trans = _scalar_transmission(transmission, mesh.n_patches)
        self.has_glass = bool(np.any(self.trans > 0))
        self.max_layers = 8               # radiosity.rays.MAX_CROSSINGS, without loading Embree
        self.resolution = hemicube_resolution(resolution, mesh.n_patches)
        self.dff = delta_form_factors(self.resolution, delta)
        self.rec = _Receivers(mesh.vertices, mesh.patches)
        if senders == "patches":
            cells, normal, centre = mesh.patches, mesh.patch_normal, mesh.patch_centroid
        elif senders == "elements":
            cells, normal, centre = mesh.elements, mesh.element_normal, mesh.element_centroid
        else:
            raise ValueError(f"senders must be 'patches' or 'elements', not {senders!r}")
        first_edge = mesh.vertices[cells[:, 1]] - mesh.vertices[cells[:, 0]]
        self.frames = np.ascontiguousarray(tangent_frames(normal, first_edge))
        self.centres = np.ascontiguousarray(centre)
        lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
        self.near = 1e-7 * float(np.linalg.norm(hi - lo))
        self.shape = (len(cells), mesh.n_patches)

    def rows_dense(self, senders: np.ndarray) -> np.ndarray:
        senders = np.ascontiguousarray(senders, dtype=np.int64)
        out = np.zeros((len(senders), self.shape[1]), dtype=np.float32)
        kernel = _hemicube_rows if len(senders) > 1 else _hemicube_rows_serial
        kernel(senders, self.centres, self.frames, self.rec.vertices, self.rec.cells, self.rec.nvert,
                       self.rec.normal, self.rec.offset, self.resolution, self.near,
                       FACE_AXES, self.dff, out, self.rec.ccentre, self.rec.cradius,
                       self.rec.csize, self.trans, self.has_glass, self.max_layers)
        return out

    def row(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Column indices and values of the nonzero entries of row i."""
        dense = self.rows_dense(np.array([i]))[0]
        idx = np.flatnonzero(dense)
        return idx, dense[idx]

    def matrix(self, chunk: int = 256, progress=None) -> sp.csr_matrix:
        """All rows as a CSR float32 matrix, built chunk by chunk.

        The index and value arrays are sized once from a sample of rows spread
        over the mesh (a mesh of one chunk, from its rows themselves) (:class:`.sparse.CSRBuilder` grows them when that was too
        little), so the peak memory is about the matrix plus one dense chunk.
        """
        n = self.shape[0]
        if n <= chunk:
            # one chunk: its own count sizes the arrays (a 48-row sample would nearly
            # double a small mesh's hemicubes)
            block = self.rows_dense(np.arange(n))
            out = CSRBuilder(self.shape, capacity=int(np.count_nonzero(block)) + 1024)
            out.append(block)
            if progress is not None:
                progress(n)
            return out.tocsr()
        sample = np.unique(np.linspace(0, n - 1, min(n, 48)).astype(np.int64))
        density = np.count_nonzero(self.rows_dense(sample)) / max(len(sample), 1)
        out = CSRBuilder(self.shape, capacity=int(density * n * 1.1) + 1024)
        for start in range(0, n, chunk):
            stop = min(n, start + chunk)
            out.append(self.rows_dense(np.arange(start, stop)))
            if progress is not None:
                progress(stop - start)
        return out.tocsr()


def _scalar_transmission(transmission, n):
    """(n,) float64 luminance-weighted pane transmission from (n,) or (n, 3); zeros for None."""
    if transmission is None:
        return np.zeros(n)
    from ..rays import LUMINANCE      # not at import: it loads Embree

    t = np.asarray(transmission, dtype=np.float64)
    t = t.reshape(n) if t.ndim == 1 else t.reshape(n, 3) @ LUMINANCE
    if not np.all((t >= 0) & (t <= 1)):
        raise ValueError("transmission must lie in [0, 1]")
    return np.ascontiguousarray(t)


def hemicube_form_factors(mesh, resolution: int | None = None, delta: str = "exact",
                          progress=None, transmission=None) -> sp.csr_matrix:
    """Patch-to-patch form factors by the hemicube method.

    Parameters
    ----------
    mesh : Mesh
    resolution : int, optional
        Hemicube pixels along a full face edge (even); the face count is 3 res^2.
        Default: :func:`auto_resolution` of the patch count.
    delta : {"exact", "midpoint"}
        Delta form factor rule (see module docstring).
    progress : callable, optional
        Called with the number of rows finished after each chunk.
    transmission : (P,) or (P, 3) array_like, optional
        Thin panes (:class:`HemicubeRows`).

    Returns
    -------
    scipy.sparse.csr_matrix, (P, P) float32
        ``F[i, j]``: fraction of the energy leaving patch i that reaches patch j
        (through panes: times their transmittance).
    """
    return HemicubeRows(mesh, resolution, delta,
                        transmission=transmission).matrix(progress=progress)
