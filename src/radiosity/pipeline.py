"""The one place the stages are wired together.

scene -> mesh -> form factors -> solution -> shading -> image. Each stage is
timed; the command line and the library both call :func:`run`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import RadiosityError
from .formfactors.hemicube import hemicube_resolution
from .meshing import Mesh, mesh_scene
from .scene import Camera, Scene

__all__ = ["Settings", "Result", "run", "solve_scene", "render_result"]


@dataclass
class Settings:
    """Everything a run can be told; defaults give an accurate Cornell box."""

    max_edge: float | None = None
    patches: int | None = None
    element_split: int = 1
    method: str = "hemicube"
    resolution: int | None = None        # None: formfactors.auto_resolution(patch count)
    reciprocity: str | None = None       # None, "average" or "upper"
    matrix_free: bool = False            # progressive only: rows by hemicube on demand, O(n) memory
    solver: str = "gauss-seidel"
    tol: float | None = None             # None: the solver's own default for its measure
    max_iterations: int | None = None
    interpolation: str = "gouraud"
    crease_angle: float = 30.0
    spp: int = 64
    camera: Camera | None = None
    progress_frames: object = None       # a directory: one PNG per sweep or group of shots
    frames_every: int | None = None      # shots between frame checks (progressive); default 1
    ambient: bool = False                # add the ambient term to progressive frames
    exposure: float = 0.0
    tonemap: str = "clamp"
    specular: bool = True                # add the ray-traced specular pass where Ks > 0
    seed: int = 0
    discontinuities: bool = False        # a priori mesh lines at contacts and shadow boundaries
    adaptive: str | None = None          # None, "h" (refine elements by gathering) or "r" (move lines, re-solve)
    threshold: float = 0.05              # h-refinement: relative radiosity span that splits an element
    max_elements: int | None = None      # h-refinement element budget


@dataclass
class Result:
    """What a run produced, stage by stage."""

    scene: Scene
    mesh: Mesh
    form_factors: object
    solution: object
    patch_radiosity: np.ndarray          # (P, 3) B
    timings: dict = field(default_factory=dict)
    image: np.ndarray | None = None      # (H, W, 3) radiance
    element_radiosity: np.ndarray | None = None   # (E, 3) B; None: each element shows its patch

    @property
    def patch_radiance(self) -> np.ndarray:
        """(P, 3) outgoing radiance L = B / pi."""
        return self.patch_radiosity / np.pi

    @property
    def element_radiance(self) -> np.ndarray:
        """(E, 3) outgoing radiance of each element."""
        if self.element_radiosity is not None:
            return self.element_radiosity / np.pi
        return self.patch_radiance[self.mesh.element_patch]

    def surface_radiance(self) -> dict[str, np.ndarray]:
        """Area-weighted mean radiance of each surface, by name."""
        m = self.mesh
        surf = m.element_surface
        a = m.element_area
        L = self.element_radiance
        out = {}
        for s, name in enumerate(m.surface_names):
            sel = surf == s
            out[name] = (L[sel] * a[sel, None]).sum(axis=0) / a[sel].sum()
        return out


class _Stage:
    def __init__(self, timings: dict, name: str):
        self.timings, self.name = timings, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.timings[self.name] = time.perf_counter() - self.t0


def solve_scene(scene: Scene, settings: Settings, progress=None) -> Result:
    """Mesh, form factors and solve (then refine, if asked); no image."""
    notify = progress or (lambda *a, **k: None)
    timings: dict = {}
    if settings.adaptive not in (None, "h", "r"):
        raise RadiosityError(f"unknown adaptive meshing '{settings.adaptive}' (h or r)")
    if settings.adaptive == "r" and settings.discontinuities:
        # r-refinement re-grids the surfaces uniformly and would drop the lines
        raise RadiosityError("--adaptive r re-grids the surfaces: use --adaptive h with --discontinuities")
    with _Stage(timings, "mesh"):
        if settings.discontinuities:
            from .meshing.discontinuity import discontinuity_mesh
            mesh = discontinuity_mesh(scene, max_edge=settings.max_edge, patches=settings.patches,
                                      element_split=settings.element_split)
        else:
            mesh = mesh_scene(scene, max_edge=settings.max_edge, patches=settings.patches,
                              element_split=settings.element_split)
    result = _form_factors_and_solve(scene, mesh, settings, notify, timings)
    if settings.adaptive == "h":
        from .refine import refine_h
        with _Stage(timings, "refine"):
            fine, element_b = refine_h(result.mesh, result.patch_radiosity,
                                       threshold=settings.threshold,
                                       max_elements=settings.max_elements,
                                       resolution=_resolution(settings, result.mesh),
                                       crease_angle_deg=settings.crease_angle)
        result.mesh, result.element_radiosity = fine, np.asarray(element_b, dtype=np.float64)
    elif settings.adaptive == "r":
        from .refine import refine_r
        with _Stage(timings, "refine"):
            moved = refine_r(scene, result.mesh, result.patch_radiosity,
                             max_edge=settings.max_edge, patches=settings.patches)
        first = dict(timings)
        result = _form_factors_and_solve(scene, moved, settings, notify, timings)
        for k in ("form_factors", "solve"):
            result.timings[k] = result.timings.get(k, 0.0) + first.get(k, 0.0)
    return result


def _resolution(settings: Settings, mesh: Mesh) -> int:
    return hemicube_resolution(settings.resolution, mesh.n_patches)


def _form_factors_and_solve(scene, mesh, settings, notify, timings) -> "Result":
    from .formfactors import form_factors
    from .solvers import solve

    resolution = _resolution(settings, mesh)
    if settings.matrix_free:
        if settings.solver != "progressive" or settings.method != "hemicube":
            raise RadiosityError("--matrix-free needs --solver progressive and the hemicube")
        from .formfactors import HemicubeRows
        # "re-calculate the form factors every time we need them": one hemicube
        # per shot gives the shooter's row, reciprocity the rest
        F = HemicubeRows(mesh, resolution)
        timings["form_factors"] = 0.0
    else:
        with _Stage(timings, "form_factors"):
            notify("form_factors", total=mesh.n_patches)
            F = form_factors(mesh, settings.method, resolution=resolution,
                             progress=lambda k: notify("form_factors", advance=k),
                             reciprocity=settings.reciprocity)
    options = {}
    callback = None
    if settings.progress_frames is not None:
        callback = _FrameWriter(scene, mesh, settings)
        if settings.solver == "progressive":
            options["callback_every"] = settings.frames_every or 1
    with _Stage(timings, "solve"):
        notify("solve", total=None)
        sol = solve(F, mesh.patch_reflectance, mesh.patch_emission, method=settings.solver,
                    tol=settings.tol, max_iterations=settings.max_iterations,
                    areas=mesh.patch_area, callback=callback, **options)
    if callback is not None:
        callback.final(sol)
    radiosity = np.asarray(sol.radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    if not np.all(np.isfinite(radiosity)):
        raise RadiosityError("the solve produced non-finite radiosity")
    return Result(scene, mesh, F, sol, radiosity, timings)


def render_radiance(scene: Scene, mesh: Mesh, patch_radiance: np.ndarray,
                    settings: Settings, element_radiance: np.ndarray | None = None) -> np.ndarray:
    """Image (H, W, 3) of radiance for per-patch (P, 3) or per-element (E, 3) radiance."""
    from .raster import render_image
    from .shading import shade

    camera = settings.camera or scene.camera or default_camera(scene)
    if element_radiance is None:
        element_radiance = patch_radiance[mesh.element_patch]
    sh = shade(mesh, element_radiance, settings.interpolation,
               crease_angle_deg=settings.crease_angle)
    return render_image(camera, sh.vertices, sh.cells, sh.vertex_values, spp=settings.spp,
                        flat_values=sh.cell_values)


def render_result(result: Result, settings: Settings) -> np.ndarray:
    """Shade the solution and render it from the settings' or the scene's camera."""
    with _Stage(result.timings, "render"):
        image = render_radiance(result.scene, result.mesh, result.patch_radiance, settings,
                                result.element_radiance)
    from .raster.specular import has_specular, specular_image

    if settings.specular and has_specular(result.scene):
        with _Stage(result.timings, "specular"):
            camera = settings.camera or result.scene.camera or default_camera(result.scene)
            interp = "flat" if settings.interpolation == "flat" else "gouraud"
            image = image + specular_image(result.scene, result.mesh, result.element_radiance,
                                           camera, spp=settings.spp, seed=settings.seed,
                                           interpolation=interp,
                                           crease_angle_deg=settings.crease_angle)
    result.image = image
    return image


class _FrameWriter:
    """Solver callback writing the partial solution as numbered PNG frames.

    Without the ambient term the room starts dark and brightens frame by
    frame, as the lecture describes; with it, unshot energy is shown as a
    uniform ambient glow from the first frame.
    """

    def __init__(self, scene: Scene, mesh: Mesh, settings: Settings):
        from pathlib import Path

        self.scene, self.mesh, self.settings = scene, mesh, settings
        self.dir = Path(settings.progress_frames)
        if self.dir.exists() and not self.dir.is_dir():
            raise RadiosityError(f"{self.dir}: not a directory")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.count = 0
        self.next = 0

    def _write(self, radiosity) -> None:
        from .io.images import write_image

        radiance = np.asarray(radiosity, dtype=np.float64).reshape(self.mesh.n_patches, -1) / np.pi
        image = render_radiance(self.scene, self.mesh, radiance, self.settings)
        write_image(self.dir / f"frame_{self.count:04d}.png", image,
                    exposure=self.settings.exposure, tonemap=self.settings.tonemap)
        self.count += 1

    def __call__(self, state) -> bool:
        # frames thin out geometrically: early shots change the image most
        if state.iteration >= self.next:
            progressive = state.unshot is not None
            self._write(state.display_radiosity(self.settings.ambient) if progressive
                        else state.radiosity)
            self.next = max(state.iteration + 1, int(state.iteration * 1.25)) if progressive \
                else state.iteration + 1
        return True

    def final(self, solution) -> None:
        """The last frame is the final solution, as the final image shows it."""
        self._write(solution.radiosity)


def default_camera(scene: Scene, width: int = 256, height: int = 256) -> Camera:
    """A camera looking at the scene's bounding box centre from its -z side."""
    lo, hi = scene.bounds
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    fov = 40.0
    dist = radius / np.tan(np.radians(fov / 2)) * 1.1
    return Camera(tuple(centre - np.array([0, 0, dist])), tuple(centre), (0, 1, 0), fov,
                  width, height)


def run(scene: Scene, settings: Settings | None = None, progress=None) -> Result:
    """The whole pipeline: solve, then render an image."""
    settings = settings or Settings()
    result = solve_scene(scene, settings, progress)
    render_result(result, settings)
    return result


def with_camera(settings: Settings, camera: Camera) -> Settings:
    return replace(settings, camera=camera)
