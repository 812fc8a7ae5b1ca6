"""Ray queries against a mesh of tri/quad cells, by Embree (through ``embreex``).

This module is the one place the project talks to Embree. :class:`RayScene`
triangulates the cells once (:func:`radiosity.geometry.triangulate_cells`: a
quad ``abcd`` becomes ``abc`` and ``acd``), remembers which cell each triangle
came from, and answers three queries:
nearest hit (:meth:`RayScene.intersect`), any hit (:meth:`RayScene.occluded`)
and point-to-point visibility (:meth:`RayScene.visible`); with glass
(``transmission``), also the fraction of light that gets through
(:meth:`RayScene.transmittance`, :meth:`RayScene.transmitted`).

Glass
-----
Cells given a ``transmission`` T > 0 are thin panes. The three queries above
do not change: every cell, glass included, stops a ray there (the ray-cast
form factors walk on past panes themselves). The light queries answer per RGB
channel: 0 when an opaque cell lies on the segment, else the product of T
over the glass cells it crosses; the form factors' scalar ones
(:meth:`RayScene.luminous_transmittance`, :meth:`RayScene.luminous_transmitted`)
the same product of each pane's luminance-weighted T (docs/glass.md). They use two
more Embree scenes built beside the full one: the opaque cells alone (one
any-hit query, as :meth:`occluded`) and the glass cells alone, walked hit by
hit (nearest hit, then on from ``eps`` past it, at most
:data:`MAX_CROSSINGS` panes). The step of ``eps`` means a pane is crossed once
even where a ray meets both triangles of a quad at its diagonal. A cell of
T = 1 in every channel is not there for light (the pipeline gives the back
copy of a two-sided pane T = 1, so that the pane, two cells back to back
``1e-6`` of the extent apart, attenuates once). A scene without glass builds
neither extra scene, and its light queries are its visibility queries.

Conventions
-----------
- Cells are ``(N, 4)`` int rows into ``vertices``, counter-clockwise seen from
  the front, ``-1`` in the last column for a triangle (as
  :class:`radiosity.meshing.Mesh`). Surfaces are one-sided for light but opaque
  from both sides for rays: a ray stops at the first cell it meets from either
  side, and ``hit_front`` tells which side.
- Ray parameters ``t`` are in units of the direction vector's length (unit
  directions give distances), as in Embree.
- Embree works in float32. A ray leaving a surface point can re-hit that surface
  at ``t ~ 1e-7 * |coordinates|`` from rounding alone, and a segment aimed exactly
  at a surface point may stop on it or just miss it. :meth:`visible` therefore
  lifts both end points off their surfaces along the normals by ``eps`` and
  shortens the segment by ``eps`` at its far end. The default ``eps`` is
  ``1e-5`` of the scene extent (the larger of the bounding-box diagonal and the
  largest absolute coordinate, since float32 resolution follows the coordinate
  magnitude): about 100 float32 ulps, far above the rounding error and far below
  any patch size. It opens gaps of that width at corners, which lets no
  measurable light through.
- Rays are traced in chunks of ``chunk_size`` so the float32 copies embreex
  needs stay bounded; results are deterministic (no sampling here, and Embree's
  single-ray queries do not depend on order).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

from .geometry import cell_geometry, triangulate_cells

__all__ = ["RayScene", "LUMINANCE", "MAX_CROSSINGS"]

_EPS_REL = 1e-5

#: Most glass panes one light query crosses; a ray still meeting glass after
#: that many is taken as blocked (0).
MAX_CROSSINGS = 8

#: Rec. 709 luminance weights of the RGB channels: the scalar transmission of a pane
#: between patches (:meth:`RayScene.luminous_transmittance`, docs/glass.md).
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])

#: Threads that trace one large batch of occlusion rays (the machine's cores).
THREADS = max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
              else (os.cpu_count() or 1))
_RAYS_PER_THREAD = 1 << 16       # below this a batch stays on one thread


class RayScene:
    """An Embree scene over the cells of a mesh, built once and queried many times.

    Parameters
    ----------
    vertices : (V, 3) array_like
        Corner positions (scene units).
    cells : (N, 4) int array_like
        Tri/quad cells, ``-1`` padding triangles.
    chunk_size : int
        Rays per call into Embree; bounds the temporary float32 arrays.
    robust : bool
        Build with Embree's robust flag: watertight triangle tests, so a ray
        through a shared edge (a quad's diagonal included) cannot slip between
        the two triangles. Slightly slower; on by default since occlusion
        between patches is exactly the case where leaks matter.
    transmission : (N, 3) array_like, optional
        Thin-pane transmittance of each cell per RGB channel, in [0, 1]; 0 for
        opaque cells. None (or all 0): no glass.

    Attributes
    ----------
    n_cells : int
    cell_normal : (N, 3) float64
        Unit front normals of the cells.
    extent : float
        Larger of the bounding-box diagonal and the largest absolute coordinate.
    eps : float
        Default surface offset of :meth:`visible`, ``1e-5 * extent``.
    has_glass : bool
        Whether some cell transmits light (the light queries then walk the panes).
    glass_cells : (N,) bool or None
        The cells of T > 0 in some channel (back copies of T = 1 included); None
        without glass.
    """

    def __init__(self, vertices, cells, *, chunk_size: int = 1 << 20, robust: bool = True,
                 transmission=None):
        verts = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
        cells = np.ascontiguousarray(cells, dtype=np.int64).reshape(-1, 4)
        if len(cells) == 0:
            raise ValueError("a ray scene needs at least one cell")
        if cells.min() < -1 or cells[:, :3].min() < 0 or cells.max() >= len(verts):
            raise ValueError("cell corner index out of range")
        self.vertices = verts
        self.cells = cells
        self.n_cells = len(cells)
        self.chunk_size = max(1, int(chunk_size))
        _, self.cell_normal, _ = cell_geometry(verts, cells)
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        self.extent = float(max(np.linalg.norm(hi - lo), np.abs(verts).max(), 1e-300))
        self.eps = _EPS_REL * self.extent
        tris, self.triangle_cell = triangulate_cells(cells)
        self._scene = rtcs.EmbreeScene(robust=robust)
        # the mesh object must outlive the scene's use of its buffers
        self._mesh = TriangleMesh(self._scene, verts.astype(np.float32), tris.astype(np.int32))
        # commit now, so the first query does not pay for the build
        self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32),
                        dists=np.zeros(1, np.float32), query="OCCLUDED")
        self.has_glass = False
        self.glass_cells = None
        if transmission is not None:
            self._build_glass(transmission, robust)

    def _build_glass(self, transmission, robust) -> None:
        t = np.asarray(transmission, dtype=np.float64)
        if t.shape != (self.n_cells, 3):
            raise ValueError(f"transmission must have shape ({self.n_cells}, 3), got {t.shape}")
        if not np.all((t >= 0) & (t <= 1)):
            raise ValueError("transmission must lie in [0, 1]")
        glass = np.any(t > 0, axis=1)
        if not glass.any():
            return
        self.has_glass = True
        self.glass_cells = glass
        opaque = ~glass
        # cells of T = 1 are not there for light: only the others need walking
        walked = glass & np.any(t < 1, axis=1)
        kw = dict(chunk_size=self.chunk_size, robust=robust)
        self._opaque = RayScene(self.vertices, self.cells[opaque], **kw) if opaque.any() else None
        self._panes = RayScene(self.vertices, self.cells[walked], **kw) if walked.any() else None
        self._pane_t = t[walked]
        self._pane_lum = self._pane_t @ LUMINANCE

    # ------------------------------------------------------------------
    @staticmethod
    def _rays(origins, directions, tnear, tfar):
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        o, d = np.broadcast_arrays(o, d)
        n = len(o)
        tnear = np.broadcast_to(np.asarray(tnear, dtype=np.float64), (n,))
        tfar = np.broadcast_to(np.asarray(tfar, dtype=np.float64), (n,))
        if np.any(tnear < 0):
            raise ValueError("tnear must be >= 0")
        return o, d, tnear, tfar

    def _chunks(self, n):
        for s in range(0, n, self.chunk_size):
            yield slice(s, min(n, s + self.chunk_size))

    def intersect(self, origins, directions, tnear=0.0, tfar=np.inf):
        """Nearest cell hit by each ray within ``(tnear, tfar)``.

        Parameters
        ----------
        origins : (N, 3) array_like
        directions : (N, 3) array_like
            Need not be unit; ``t`` is in units of their length.
        tnear, tfar : float or (N,) array_like
            The ray segment searched, ``0 <= tnear``. Embree's embreex binding
            fixes tnear at 0, so tnear is applied by moving the origin forward.

        Returns
        -------
        cell : (N,) int64
            Index of the cell hit, ``-1`` for a miss.
        t : (N,) float64
            Ray parameter of the hit (float32 precision), ``inf`` for a miss.
        hit_front : (N,) bool
            True when the ray met the cell's front (counter-clockwise) side,
            i.e. ``direction . normal < 0``; False for back hits and misses.
        """
        o, d, tnear, tfar = self._rays(origins, directions, tnear, tfar)
        n = len(o)
        cell = np.full(n, -1, dtype=np.int64)
        t = np.full(n, np.inf)
        for sl in self._chunks(n):
            oo = np.ascontiguousarray(o[sl] + tnear[sl, None] * d[sl], dtype=np.float32)
            dd = np.ascontiguousarray(d[sl], dtype=np.float32)
            span = np.maximum(tfar[sl] - tnear[sl], 0.0)
            # embreex writes the hit distance into the array it is given: pass a fresh one
            far = np.ascontiguousarray(np.minimum(span, np.finfo(np.float32).max), dtype=np.float32)
            res = self._scene.run(oo, dd, dists=far, query="INTERSECT", output=1)
            prim = res["primID"].astype(np.int64)
            hit = (prim >= 0) & (span > 0)
            cs = np.full(len(prim), -1, dtype=np.int64)
            cs[hit] = self.triangle_cell[prim[hit]]
            cell[sl] = cs
            t[sl] = np.where(hit, res["tfar"].astype(np.float64) + tnear[sl], np.inf)
        front = np.zeros(n, dtype=bool)
        hit = cell >= 0
        front[hit] = np.einsum("ij,ij->i", d[hit], self.cell_normal[cell[hit]]) < 0
        return cell, t, front

    def occluded(self, origins, directions, tfar=np.inf, tnear=0.0) -> np.ndarray:
        """Whether any cell lies on each ray within ``(tnear, tfar)``.

        Parameters
        ----------
        origins, directions : (N, 3) array_like
        tfar, tnear : float or (N,) array_like
            In units of the direction length.

        Returns
        -------
        (N,) bool
            True when something is hit (either side counts: backs are opaque).
        """
        o, d, tnear, tfar = self._rays(origins, directions, tnear, tfar)
        if np.any(tnear):
            o = o + tnear[:, None] * d
        span = np.minimum(np.maximum(tfar - tnear, 0.0), np.finfo(np.float32).max)
        return self.occluded32(np.ascontiguousarray(o, dtype=np.float32),
                               np.ascontiguousarray(d, dtype=np.float32),
                               np.ascontiguousarray(span, dtype=np.float32))

    def occluded32(self, origins, directions, tfar) -> np.ndarray:
        """:meth:`occluded` for rays already in Embree's layout (no copies but per chunk).

        A large batch is split between :data:`THREADS` threads (embreex lets go of
        the interpreter lock while Embree traces: 4 M rays on the 2-core machine,
        0.63 s on one thread, 0.38 s on two); the answers do not depend on it.

        Parameters
        ----------
        origins, directions : (N, 3) float32, C-contiguous
        tfar : (N,) float32
            Segment lengths from the origin (tnear is 0); rays with
            ``tfar <= 0`` are reported free without being traced.

        Returns
        -------
        (N,) bool
        """
        n = len(origins)
        out = np.zeros(n, dtype=bool)
        threads = min(THREADS, n // _RAYS_PER_THREAD)
        if threads > 1:
            bounds = np.linspace(0, n, threads + 1).astype(np.int64)
            parts = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
            with ThreadPoolExecutor(threads) as pool:
                for sl, res in zip(parts, pool.map(
                        lambda sl: self._occluded_serial(origins[sl], directions[sl], tfar[sl]),
                        parts)):
                    out[sl] = res
            return out
        return self._occluded_serial(origins, directions, tfar)

    def _occluded_serial(self, origins, directions, tfar) -> np.ndarray:
        n = len(origins)
        out = np.zeros(n, dtype=bool)
        for sl in self._chunks(n):
            # embreex may write into the distance array it is given: pass a copy
            far = np.array(tfar[sl], dtype=np.float32)
            res = self._scene.run(origins[sl], directions[sl], dists=far, query="OCCLUDED")
            # embreex returns 0 for an occluded ray and -1 for a free one
            out[sl] = (np.asarray(res) == 0) & (tfar[sl] > 0)
        return out

    def transmittance(self, origins, directions, tfar=np.inf, tnear=0.0) -> np.ndarray:
        """The fraction of light (N, 3) passing along each ray within ``(tnear, tfar)``.

        Without glass, ``1 - occluded`` in every channel (the same rays and
        numbers as :meth:`occluded`). With glass: 0 where an opaque cell lies
        on the segment, else the product of the transmission of the panes it
        crosses (module notes), 0 past :data:`MAX_CROSSINGS` of them.

        Parameters
        ----------
        origins, directions : (N, 3) array_like
        tfar, tnear : float or (N,) array_like
            In units of the direction length.

        Returns
        -------
        (N, 3) float64
            In [0, 1], per RGB channel.
        """
        if not self.has_glass:
            free = ~self.occluded(origins, directions, tfar, tnear)
            return np.repeat(free[:, None].astype(np.float64), 3, axis=1)
        return self._walk(origins, directions, tfar, tnear, self._pane_t)

    def luminous_transmittance(self, origins, directions, tfar=np.inf, tnear=0.0) -> np.ndarray:
        """:meth:`transmittance` in one scalar per ray: each pane counts with the
        luminance-weighted mean of its T (:data:`LUMINANCE`), products over the panes
        crossed. The visibility of the form factors through glass (docs/glass.md):
        their matrix holds one number per pair, not one per channel.

        Returns
        -------
        (N,) float64
            In [0, 1]; without glass ``1 - occluded`` (the same rays).
        """
        if not self.has_glass:
            return 1.0 - self.occluded(origins, directions, tfar, tnear)
        return self._walk(origins, directions, tfar, tnear, self._pane_lum)

    def _walk(self, origins, directions, tfar, tnear, table):
        """The panes' walk of :meth:`transmittance` with ``table`` (walked panes, per
        channel or scalar) as their transmission."""
        o, d, tnear, tfar = self._rays(origins, directions, tnear, tfar)
        n = len(o)
        out = np.ones((n,) + table.shape[1:])
        if self._opaque is not None:
            out[self._opaque.occluded(o, d, tfar, tnear)] = 0.0
        if self._panes is None:
            return out
        live = np.flatnonzero(out.reshape(n, -1)[:, 0] > 0)
        # the step past a pane, in units of each ray's direction length
        step = self.eps / np.maximum(np.linalg.norm(d, axis=1), 1e-300)
        near = tnear.astype(np.float64).copy()
        for _ in range(MAX_CROSSINGS + 1):
            if len(live) == 0:
                break
            cell, t, _ = self._panes.intersect(o[live], d[live], near[live], tfar[live])
            hit = cell >= 0
            live, cell, t = live[hit], cell[hit], t[hit]
            out[live] *= table[cell]
            near[live] = t + step[live]
        out[live] = 0.0          # still meeting glass after MAX_CROSSINGS panes
        return out

    def _segments(self, points_a, points_b, normals_a, normals_b, eps):
        """Lifted segments of :meth:`visible`: origins, unit directions, tnear, tfar, eps."""
        eps = self.eps if eps is None else float(eps)
        a = np.asarray(points_a, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(points_b, dtype=np.float64).reshape(-1, 3)
        a, b = np.broadcast_arrays(a, b)
        tnear = 0.0
        if normals_a is not None:
            a = a + eps * np.asarray(normals_a, dtype=np.float64).reshape(-1, 3)
        else:
            tnear = eps
        if normals_b is not None:
            b = b + eps * np.asarray(normals_b, dtype=np.float64).reshape(-1, 3)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        unit = d / np.maximum(length, 1e-300)[:, None]
        return a, unit, tnear, length - eps

    def transmitted(self, points_a, points_b, normals_a=None, normals_b=None,
                    eps=None) -> np.ndarray:
        """:meth:`visible` as a fraction of light (N, 3): :meth:`transmittance` of the
        same lifted segments (coincident points pass everything)."""
        a, unit, tnear, tfar = self._segments(points_a, points_b, normals_a, normals_b, eps)
        out = np.ones((len(a), 3))
        live = tfar > tnear
        if np.any(live):
            out[live] = self.transmittance(a[live], unit[live], tfar[live], tnear)
        return out

    def luminous_transmitted(self, points_a, points_b, normals_a=None, normals_b=None,
                             eps=None) -> np.ndarray:
        """:meth:`transmitted` in one scalar per segment (N,):
        :meth:`luminous_transmittance` of the same lifted segments."""
        a, unit, tnear, tfar = self._segments(points_a, points_b, normals_a, normals_b, eps)
        out = np.ones(len(a))
        live = tfar > tnear
        if np.any(live):
            out[live] = self.luminous_transmittance(a[live], unit[live], tfar[live], tnear)
        return out

    def visible(self, points_a, points_b, normals_a=None, normals_b=None, eps=None) -> np.ndarray:
        """Whether the segment between each pair of surface points is unobstructed.

        Each end point is lifted by ``eps`` along its normal, off the surface it
        lies on (see the module notes on float32); without normals the origin is
        moved ``eps`` along the segment instead, which fails for grazing
        segments. The segment then stops ``eps`` short of the (lifted) far end,
        so the surface under ``points_b`` does not count as an occluder.

        Parameters
        ----------
        points_a, points_b : (N, 3) array_like
            Segment end points (scene units).
        normals_a, normals_b : (N, 3) array_like, optional
            Unit normals at the end points, pointing to the side the segment
            leaves from / arrives at (the front of the surfaces they lie on).
        eps : float, optional
            Offset in scene units; default :attr:`eps`.

        Returns
        -------
        (N,) bool
            True when nothing lies between the lifted end points. Coincident
            points are visible.
        """
        a, unit, tnear, tfar = self._segments(points_a, points_b, normals_a, normals_b, eps)
        vis = np.ones(len(a), dtype=bool)
        live = tfar > tnear
        if np.any(live):
            vis[live] = ~self.occluded(a[live], unit[live], tfar[live], tnear)
        return vis
