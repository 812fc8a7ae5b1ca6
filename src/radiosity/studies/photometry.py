"""Photometric outputs: lux and cd/m^2 per surface and element, and a work plane.

The renderer works in radiometric units: emission is radiance (W sr^-1 m^-2 per
RGB channel), radiosity B = pi L, irradiance E in W m^-2, lengths in scene
units. The quantities lighting designers read are photometric; this module
converts with the standard luminous efficacy and the CIE photopic weighting of
the three channels:

- each RGB channel value is taken as radiometric power (W, W m^-2, W sr^-1
  m^-2), the channels being linear sRGB / Rec. 709 primaries;
- the photopic weighting is the luminance row of the linear sRGB to CIE XYZ
  matrix, ``Y = 0.2126 R + 0.7152 G + 0.0722 B`` (weights summing to 1, so a
  grey of 1 W in every channel weighs 1 W);
- ``K_m = 683 lm/W`` (the definition of the candela, at 540 THz / 555 nm).

So luminance is ``683 Y(L)`` cd/m^2 and illuminance ``683 Y(E)`` lux, which is
only true when lengths are metres: photometric outputs are refused (one line,
:class:`PhotometryError`) unless the scene states ``units == "m"``
(:attr:`radiosity.scene.Scene.units`: glTF files and the procedural rooms do;
an OBJ file states nothing, and the command line's ``--units m`` says it).

The work plane
--------------
A horizontal plane (``+y`` up, the glTF and built-in convention) at ``height``
above the lowest floor-like surface (faces whose normal is within 25 degrees
of ``+y``), or above the top of a named surface (a desk: then over its
upward-facing faces, with no border by default), sampled at the centres of a regular grid of cells over the floor's
bounding rectangle inset by ``border`` (EN 12464-1 leaves a 0.5 m band along
the walls out of the task area), with the spacing of EN 12464-1 / EN 12193
``p = 0.2 * 5 ** log10(d)`` m at most (d the rectangle's longer side) unless
one is given. A grid point is kept only where the ray straight down from it
meets the front of an upward-facing surface: outside an L-shaped room, or
inside a cabinet the plane cuts, it is dropped (as it is where the ray straight up
meets the back of a surface: inside furniture that has no bottom face).

The illuminance at a point x (normal n = +y) is computed from the solution:

- *direct from point, spot and sun lights and the sky*: in closed form with
  shadow rays (:func:`radiosity.formfactors.direct_light.point_irradiance`),
  exact;
- *from every element* j, emitters and reflectors alike, radiosity B_j known:
  ``E += B_j F(x -> j) V(x, j)``, F the exact point-to-polygon form factor
  (Lambert's contour integral, the element clipped to the plane's upper
  half-space: :func:`radiosity.formfactors.lambert.point_to_polygons`) and V
  the fraction of the element's ``visibility_samples**2`` midpoint points
  seen from x (shadow rays). So the direct part from emitting surfaces is
  exact where they are fully seen or hidden and near-exact at a shadow's
  edge, and the indirect part carries the mesh's piecewise-constant
  approximation of B.

The figures designers quote (EN 12464-1 tables): the average ``E_avg``, the
minimum ``E_min``, the uniformity ``U_o = E_min / E_avg`` and ``E_min /
E_max``.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RadiosityError
from ..io.atomic import atomic_write_text
from ..formfactors.direct_light import cell_samples, patch_transmission, point_irradiance
from ..formfactors.lambert import point_to_polygons
from ..raster.falsecolour import false_colour, grid_picture
from ..rays import RayScene
from ..scene import LENGTH_UNITS, Scene, fan_triangles

__all__ = ["LUMINOUS_EFFICACY", "PHOTOPIC_RGB", "PhotometryError", "check_metres", "luminous",
           "element_luminance", "element_illuminance", "surface_photometry", "irradiance_at",
           "work_plane_grid", "work_plane", "WorkPlane", "en12464_spacing",
           "write_surface_csv", "luminance_picture", "FLOOR_COS", "UP"]

#: Maximum luminous efficacy of radiation, lm/W (the candela's definition, 555 nm).
LUMINOUS_EFFICACY = 683.0
#: CIE photopic weighting of linear sRGB / Rec. 709 channels (the Y row of RGB -> XYZ).
PHOTOPIC_RGB = np.array([0.2126, 0.7152, 0.0722])
#: The up axis of the work plane (+y: glTF and the built-in scenes).
UP = np.array([0.0, 1.0, 0.0])
#: A face is floor-like when its normal's up component is at least this (25 degrees).
FLOOR_COS = math.cos(math.radians(25.0))
#: Most grid points a work plane may have (each costs a row of form factors and rays).
MAX_POINTS = 100_000
#: Default band along the walls left out of the work plane, metres (EN 12464-1).
DEFAULT_BORDER = 0.5

# point x element form-factor entries per batch (8 bytes each, several copies)
_BATCH = 1 << 22
# shadow rays per chunk (about 200 bytes a ray in temporaries)
_RAYS = 1 << 20


class PhotometryError(RadiosityError):
    """Photometric output asked of a scene that cannot give it (units, no floor)."""


def check_metres(scene: Scene, what: str = "photometric outputs") -> None:
    """Raise :class:`PhotometryError` unless the scene's lengths are metres."""
    units = getattr(scene, "units", None)
    if units == "m":
        return
    if units is None:
        raise PhotometryError(f"{what} need a scene in metres: '{scene.name}' states no length "
                              "unit (if its lengths are metres, say so: --units m)")
    raise PhotometryError(f"{what} need a scene in metres: '{scene.name}' is in {units} "
                          f"(1 {units} = {LENGTH_UNITS[units]:g} m); rescale it to metres")


def luminous(rgb) -> np.ndarray:
    """Photometric value of radiometric RGB: ``683 * (0.2126 R + 0.7152 G + 0.0722 B)``.

    Parameters
    ----------
    rgb : (..., 3) array_like
        Radiance (W sr^-1 m^-2) or irradiance (W m^-2) per channel.

    Returns
    -------
    (...) float64
        Luminance in cd/m^2 or illuminance in lux.
    """
    return LUMINOUS_EFFICACY * (np.asarray(rgb, dtype=np.float64) @ PHOTOPIC_RGB)


def _element_radiosity(result) -> np.ndarray:
    if result.element_radiosity is not None:
        return np.asarray(result.element_radiosity, dtype=np.float64)
    return np.asarray(result.patch_radiosity, dtype=np.float64)[result.mesh.element_patch]


def element_luminance(result) -> np.ndarray:
    """(E,) luminance of each element of a solved result, cd/m^2 (scene in metres)."""
    check_metres(result.scene)
    return luminous(_element_radiosity(result) / np.pi)


def element_illuminance(result) -> np.ndarray:
    """(E,) illuminance on each element's front, lux (scene in metres).

    Where the element reflects (rho > 0 in a channel) the arriving light is
    what the solution says it reflects, ``(B - pi L_e) / rho``; on black
    elements it is gathered at the element's centroid (:func:`irradiance_at`).
    """
    check_metres(result.scene)
    mesh = result.mesh
    B = _element_radiosity(result)
    rho = np.asarray(mesh.element_reflectance, dtype=np.float64)
    reflected = np.maximum(B - np.pi * np.asarray(mesh.element_emitted_radiance), 0.0)
    E = np.divide(reflected, rho, out=np.zeros_like(reflected), where=rho > 0)
    black = np.nonzero(~np.all(rho > 0, axis=1))[0]
    if len(black):
        from ..geometry import cell_geometry
        _, normal, centroid = cell_geometry(mesh.vertices, mesh.elements[black])
        gathered = irradiance_at(result, centroid + 1e-6 * normal, normal)
        E[black] = np.where(rho[black] > 0, E[black], gathered)
    return luminous(E)


def surface_photometry(result) -> dict[str, dict[str, float]]:
    """Per surface: area, area-mean luminance (cd/m^2) and illuminance (lux), and their extremes."""
    mesh = result.mesh
    lum, ill = element_luminance(result), element_illuminance(result)
    a = mesh.element_area
    out = {}
    for s, name in enumerate(mesh.surface_names):
        sel = mesh.element_surface == s
        if not np.any(sel):
            continue
        w = a[sel] / a[sel].sum()
        out[name] = {"area_m2": float(a[sel].sum()),
                     "luminance_cd_m2": float(w @ lum[sel]),
                     "illuminance_lx": float(w @ ill[sel]),
                     "illuminance_min_lx": float(ill[sel].min()),
                     "illuminance_max_lx": float(ill[sel].max())}
    return out


def write_surface_csv(path, result) -> dict:
    """Write :func:`surface_photometry` as CSV (one row per surface), atomically; returns it."""
    rows = surface_photometry(result)
    keys = ("area_m2", "luminance_cd_m2", "illuminance_lx", "illuminance_min_lx",
            "illuminance_max_lx")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["surface", *keys])
    for name, r in rows.items():
        w.writerow([name] + [f"{r[k]:.6g}" for k in keys])
    atomic_write_text(Path(path), buf.getvalue())
    return rows


def irradiance_at(result, points, normals, *, visibility_samples: int = 3,
                  rays: RayScene | None = None) -> np.ndarray:
    """Irradiance (N, 3) at free points from a solved result, W per square scene unit.

    Direct light from the scene's point, spot and sun lights and sky in closed
    form with shadow rays, plus ``sum_j B_j F(x -> j) V(x, j)`` over every
    element j (module notes).

    Parameters
    ----------
    result : radiosity.pipeline.runner.Result
    points : (N, 3) array_like
        Receiver points, scene units (need not lie on a surface).
    normals : (N, 3) array_like
        Their unit normals (the side that receives).
    visibility_samples : int
        Shadow-ray points along each side of an element (``**2`` per element).
    rays : RayScene, optional
        The occluders; default the result's patches.

    Returns
    -------
    (N, 3) float64
    """
    mesh = result.mesh
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    nrm = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    if rays is None:
        rays = RayScene(mesh.vertices, mesh.patches,
                        transmission=patch_transmission(result.scene, mesh))
    out = point_irradiance(pts, nrm, result.scene.lights, rays)
    B = _element_radiosity(result)
    lit = np.nonzero(B.max(axis=1) > 0)[0]
    if len(lit) == 0 or len(pts) == 0:
        return out
    cells = mesh.elements[lit]
    B = B[lit]
    samples, weights = cell_samples(mesh.vertices, cells, visibility_samples)
    k = samples.shape[1]
    en = mesh.element_normal[lit]
    step = max(1, _BATCH // len(lit))
    for s in range(0, len(pts), step):
        p, n = pts[s:s + step], nrm[s:s + step]
        F = point_to_polygons(p, n, mesh.vertices, cells)
        i, j = np.nonzero(F > 0)            # front faces the point, above its plane
        if len(i) == 0:
            continue
        # shadow rays to each element's midpoint points, k per pair, in bounded chunks
        chunk = max(1, _RAYS // k)
        for c in range(0, len(i), chunk):
            ic, jc = i[c:c + chunk], j[c:c + chunk]
            ii, jj = np.repeat(ic, k), np.repeat(jc, k)
            q = samples[jc].reshape(-1, 3)
            if getattr(rays, "has_glass", False):
                # through glass: what the panes pass, per channel, as the form factors do
                seen = rays.transmitted(p[ii], q, normals_a=n[ii], normals_b=en[jj])
                v = np.einsum("pkc,pk->pc", seen.reshape(-1, k, 3), weights[jc])
                np.add.at(out, s + ic, F[ic, jc][:, None] * v * B[jc])
                continue
            seen = rays.visible(p[ii], q, normals_a=n[ii], normals_b=en[jj]).reshape(-1, k)
            v = np.einsum("pk,pk->p", seen.astype(np.float64), weights[jc])
            np.add.at(out, s + ic, (F[ic, jc] * v)[:, None] * B[jc])
    return out


def en12464_spacing(d: float) -> float:
    """EN 12464-1 / EN 12193 largest grid spacing for an area of longer side ``d`` metres:
    ``p = 0.2 * 5 ** log10(d)``."""
    return 0.2 * 5.0 ** math.log10(max(d, 1e-9))


@dataclass(frozen=True)
class WorkPlaneGrid:
    """Where a work plane is sampled.

    Attributes
    ----------
    x, z : (nx,), (nz,) float64
        Cell centres along the two horizontal axes, scene units.
    level : float
        The plane's y, scene units (floor level + height).
    floor : float
        The y of the lowest floor-like surface (of the named surface's top).
    inside : (nz, nx) bool
        The grid points kept (above a floor, not inside furniture).
    surface : str or None
        The surface sampled over; None: the floor.
    """

    x: np.ndarray
    z: np.ndarray
    level: float
    floor: float
    inside: np.ndarray
    surface: str | None = None

    @property
    def points(self) -> np.ndarray:
        """(N, 3) the kept points, row-major over (z, x)."""
        zz, xx = np.meshgrid(self.z, self.x, indexing="ij")
        pts = np.stack([xx, np.full_like(xx, self.level), zz], axis=-1)
        return pts[self.inside]

    @property
    def spacing(self) -> tuple[float, float]:
        dx = float(self.x[1] - self.x[0]) if len(self.x) > 1 else float("nan")
        dz = float(self.z[1] - self.z[0]) if len(self.z) > 1 else float("nan")
        return dx, dz


def _scene_rays(scene: Scene) -> tuple[RayScene, np.ndarray, np.ndarray, np.ndarray]:
    verts, tris, owner, off = [], [], [], 0
    for k, s in enumerate(scene.surfaces):
        corners, _ = fan_triangles(s)
        verts.append(np.asarray(s.vertices, dtype=np.float64))
        tris.append(np.asarray(s.face_vertices, dtype=np.int64)[corners] + off)
        owner.append(np.full(len(corners), k))
        off += len(s.vertices)
    v = np.concatenate(verts)
    t = np.concatenate(tris)
    cells = np.concatenate([t, -np.ones((len(t), 1), dtype=np.int64)], axis=1)
    return RayScene(v, cells), v, t, np.concatenate(owner)


def work_plane_grid(scene: Scene, height: float, *, spacing: float | None = None,
                    border: float | None = None, surface: str | None = None) -> WorkPlaneGrid:
    """The grid of a work plane ``height`` above the scene's lowest floor, or above the top
    of a named surface (module notes).

    Parameters
    ----------
    scene : Scene
    height : float
        Above the lowest floor-like surface, scene units, > 0; with ``surface``,
        above that surface's highest upward-facing faces, >= 0 (0: on them,
        lifted off by 1e-5 of the scene's size).
    spacing : float, optional
        Largest distance between grid points; default EN 12464-1's
        ``0.2 * 5 ** log10(d)`` (metres).
    border : float, optional
        Band along the bounding rectangle left out, scene units, >= 0; default
        :data:`DEFAULT_BORDER` over the floor, 0 over a named surface (a desk is
        the task area itself).
    surface : str, optional
        Sample over this surface's upward-facing faces (a desk) instead of the floor.

    Raises
    ------
    PhotometryError
        No floor-like surface (or no such surface, or none of its faces faces
        up), the border leaves nothing, or no grid point lies above a floor.
    """
    def bad(value, low_ok):
        return not (isinstance(value, (int, float, np.floating, np.integer))
                    and math.isfinite(value) and (value >= 0 if low_ok else value > 0))
    if bad(height, surface is not None):
        raise PhotometryError(f"a work plane's height must be a number > 0 (>= 0 over a "
                              f"surface), got {height!r}")
    if spacing is not None and bad(spacing, False):
        raise PhotometryError(f"a work plane's spacing must be a number > 0, got {spacing!r}")
    if border is not None and bad(border, True):
        raise PhotometryError(f"a work plane's border must be a number >= 0, got {border!r}")
    rays, v, t, owner = _scene_rays(scene)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    cr = np.cross(b - a, c - a)
    nn = cr / np.maximum(np.linalg.norm(cr, axis=1), 1e-300)[:, None]
    up = nn @ UP >= FLOOR_COS
    extent = max(float(np.ptp(v, axis=0).max()), 1e-300)
    tol = 1e-3 * extent
    if surface is not None:
        names = [s.name for s in scene.surfaces]
        if surface not in names:
            raise PhotometryError(f"no work plane on '{surface}': '{scene.name}' has no surface "
                                  f"of that name")
        up &= owner == names.index(surface)
        if not np.any(up):
            raise PhotometryError(f"no work plane on '{surface}': none of its faces faces up (+y)")
        high = np.maximum(np.maximum(a[:, 1], b[:, 1]), c[:, 1])
        base = float(high[up].max())
        base_tris = up & (high >= base - tol)
        level = base + (float(height) if height > 0 else 1e-5 * extent)
        border = 0.0 if border is None else border
        what = f"'{surface}'"
    else:
        if not np.any(up):
            raise PhotometryError(f"no work plane in '{scene.name}': it has no floor-like "
                                  "surface (faces facing +y)")
        low = np.minimum(np.minimum(a[:, 1], b[:, 1]), c[:, 1])
        base = float(low[up].min())
        base_tris = up & (low <= base + tol)
        level = base + float(height)
        border = DEFAULT_BORDER if border is None else border
        what = "its floor"
    fv = np.concatenate([a[base_tris], b[base_tris], c[base_tris]])
    lo, hi = fv.min(axis=0) + border, fv.max(axis=0) - border
    if hi[0] <= lo[0] or hi[2] <= lo[2]:
        raise PhotometryError(f"no work plane in '{scene.name}': a border of {border:g} leaves "
                              f"nothing of {what} ({np.ptp(fv[:, 0]):.3g} x "
                              f"{np.ptp(fv[:, 2]):.3g})")
    size = hi - lo
    p = spacing if spacing is not None else en12464_spacing(max(size[0], size[2]))
    nx, nz = max(1, math.ceil(size[0] / p - 1e-9)), max(1, math.ceil(size[2] / p - 1e-9))
    if nx * nz > MAX_POINTS:
        raise PhotometryError(f"a work plane spacing of {p:g} gives {nx} x {nz} points, more than "
                              f"{MAX_POINTS:,}: give a larger spacing")
    x = lo[0] + (np.arange(nx) + 0.5) * size[0] / nx
    z = lo[2] + (np.arange(nz) + 0.5) * size[2] / nz
    zz, xx = np.meshgrid(z, x, indexing="ij")
    o = np.stack([xx.ravel(), np.full(xx.size, level), zz.ravel()], axis=1)
    cell, _, front = rays.intersect(o, np.broadcast_to(-UP, o.shape))
    keep = np.zeros(len(o), dtype=bool)
    hit = cell >= 0
    keep[hit] = front[hit] & (nn[cell[hit]] @ UP > 0)
    if surface is not None:
        keep[hit] &= up[cell[hit]]          # over the named surface itself
    # inside furniture without a bottom face the ray down finds the floor: the ray up
    # then meets the back of the furniture's top
    cell, _, front = rays.intersect(o, np.broadcast_to(UP, o.shape))
    keep &= (cell < 0) | front
    if not np.any(keep):
        raise PhotometryError(f"no work plane in '{scene.name}': no grid point at height "
                              f"{height:g} lies above {what}")
    return WorkPlaneGrid(x=x, z=z, level=level, floor=base, inside=keep.reshape(nz, nx),
                         surface=surface)


@dataclass(frozen=True)
class WorkPlane:
    """Illuminance over a work plane and the figures designers quote.

    Attributes
    ----------
    grid : WorkPlaneGrid
    height : float
        Above the floor, metres.
    irradiance : (N, 3) float64
        W m^-2 per channel at ``grid.points``.
    illuminance : (N,) float64
        Lux at ``grid.points``.
    """

    grid: WorkPlaneGrid
    height: float
    irradiance: np.ndarray
    illuminance: np.ndarray

    @property
    def points(self) -> np.ndarray:
        return self.grid.points

    @property
    def average(self) -> float:
        """E_avg, lux: the mean over the grid points (equal cells)."""
        return float(self.illuminance.mean())

    @property
    def minimum(self) -> float:
        return float(self.illuminance.min())

    @property
    def maximum(self) -> float:
        return float(self.illuminance.max())

    @property
    def uniformity(self) -> float:
        """U_o = E_min / E_avg (EN 12464-1)."""
        return self.minimum / self.average if self.average > 0 else float("nan")

    @property
    def min_max(self) -> float:
        """E_min / E_max."""
        return self.minimum / self.maximum if self.maximum > 0 else float("nan")

    def image(self) -> np.ndarray:
        """(nz, nx) illuminance on the grid, NaN at dropped points; row 0 at the lowest z."""
        out = np.full(self.grid.inside.shape, np.nan)
        out[self.grid.inside] = self.illuminance
        return out

    def summary(self) -> dict:
        dx, dz = self.grid.spacing
        return {"height_m": self.height, "surface": self.grid.surface, "level_y": self.grid.level, "points": int(len(self.illuminance)),
                "grid": [int(len(self.grid.z)), int(len(self.grid.x))], "spacing_m": [dx, dz],
                "average_lx": self.average, "minimum_lx": self.minimum, "maximum_lx": self.maximum,
                "uniformity_min_avg": self.uniformity, "min_max": self.min_max}

    def write_csv(self, path) -> None:
        """One row per point: x, y, z (m), illuminance (lux), irradiance R, G, B (W/m^2);
        then the summary as ``# name value`` lines. Written atomically."""
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["x_m", "y_m", "z_m", "illuminance_lx", "irradiance_r_W_m2",
                    "irradiance_g_W_m2", "irradiance_b_W_m2"])
        for p, lx, e in zip(self.points, self.illuminance, self.irradiance):
            w.writerow([f"{p[0]:.4f}", f"{p[1]:.4f}", f"{p[2]:.4f}", f"{lx:.4f}",
                        f"{e[0]:.6g}", f"{e[1]:.6g}", f"{e[2]:.6g}"])
        for k, val in self.summary().items():
            buf.write(f"# {k} {val}\n")
        atomic_write_text(Path(path), buf.getvalue())

    def title(self) -> str:
        """The figures, one line, for a picture's caption."""
        where = f" above '{self.grid.surface}'" if self.grid.surface else ""
        return (f"work plane {self.height:g} m{where}, {len(self.illuminance)} points: E_avg "
                f"{self.average:.0f} lx, E_min {self.minimum:.0f} lx, E_max {self.maximum:.0f} lx, "
                f"Uo = E_min/E_avg {self.uniformity:.2f}\nplan view: x to the right, z down")

    def picture(self, cell: int = 48) -> np.ndarray:
        """(H, W, 3) uint8 false-colour plan of the illuminance with its scale, iso-lines
        and the value at each point (:func:`radiosity.raster.falsecolour.grid_picture`)."""
        return grid_picture(self.image(), cell=cell, unit="lx", title=self.title())


def work_plane(result, height: float, *, spacing: float | None = None,
               border: float | None = None, surface: str | None = None,
               visibility_samples: int = 3) -> WorkPlane:
    """Illuminance over a work plane ``height`` metres above the floor of a solved result
    (or above the top of the named ``surface``: :func:`work_plane_grid`).

    See the module notes for the grid and the method; the scene must be in metres.
    """
    check_metres(result.scene, "a work plane")
    grid = work_plane_grid(result.scene, height, spacing=spacing, border=border, surface=surface)
    pts = grid.points
    E = irradiance_at(result, pts, np.broadcast_to(UP, pts.shape),
                      visibility_samples=visibility_samples)
    return WorkPlane(grid=grid, height=float(height), irradiance=E, illuminance=luminous(E))


def luminance_picture(image, *, vmin: float | None = None, vmax: float | None = None,
                      scale: str = "log") -> np.ndarray:
    """(H, W, 3) uint8 false colour of a rendered radiance image's luminance (cd/m^2),
    log scale by default, with its labelled scale.

    Parameters
    ----------
    image : (H, W, 3) array_like
        Radiance, W sr^-1 m^-2 per channel (the renderer's image; metres).
    """
    lum = luminous(np.asarray(image, dtype=np.float64))
    return false_colour(lum, unit="cd/m2", vmin=vmin, vmax=vmax, scale=scale)
