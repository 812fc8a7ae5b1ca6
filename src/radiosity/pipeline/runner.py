"""The one place the stages are wired together.

scene -> mesh -> form factors -> solution -> (refinement) -> shading -> image.
Each stage is timed; the command line and the library both call :func:`run`
(or :func:`solve_scene` then :func:`render_result`). What a run is told is a
:class:`~radiosity.pipeline.options.Settings`, checked in full when it is built.
"""

from __future__ import annotations

import dataclasses
import os
import re
import time
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .budget import OutOfMemory, check_memory
from ..errors import ArgumentError, RadiosityError, type_name
from ..formfactors.hemicube import hemicube_resolution
from ..meshing import Mesh
from .options import OptionsError, Settings
from ..scene import Camera, Scene, back_to_back
from . import stages
from .stages import PreparedScene, Stage, check_progress, check_settings

if TYPE_CHECKING:
    import scipy.sparse

    from ..formfactors import HemicubeRows
    from ..formfactors.hierarchical import Links
    from ..solvers import Solution
    from ..solvers.hierarchical import HierarchicalSolution

__all__ = ["Settings", "Result", "run", "render", "solve_scene", "solve_prepared", "render_result", "render_radiance",
           "patch_form_factors", "light_emission", "warn_if_silly", "warn_if_unconverged", "fewer_patches_advice",
           "camera_for", "default_camera", "framed_camera", "display_exposure"]


@dataclass
class Result:
    """What a run produced, stage by stage.

    Attributes
    ----------
    scene : Scene
        The scene as solved: as loaded, with a back copy after each two-sided
        surface (:func:`radiosity.scene.expand_two_sided`; the same object
        when none is).
    mesh : Mesh
        The mesh the solution lives on: ``P`` patches, ``E`` elements (after
        refinement, if any, the refined mesh). Hierarchical: the leaf
        elements are the patches, and the elements are the leaves made
        conforming (T-vertices split away), each inside its leaf.
    form_factors : scipy.sparse.csr_matrix or HemicubeRows or Links
        ``(P, P)`` dimensionless form factors, row ``i`` from patch ``i``
        (float32 CSR); with ``matrix_free`` the row oracle that computed them
        on demand instead; hierarchical: the element and cluster links
        (:class:`radiosity.formfactors.hierarchical.Links`).
    solution : radiosity.solvers.Solution or HierarchicalSolution
        The solver's full record (iterations, residual, history, ...);
        hierarchical: :class:`radiosity.solvers.hierarchical.HierarchicalSolution`
        (with its hierarchy, per-pass history, and ``stopped``: Ctrl-C).
    patch_radiosity : ndarray, (P, 3), float64
        Radiosity ``B`` per patch and RGB channel, W m^-2.
    timings : dict of str to float
        Seconds per stage: ``mesh``, ``form_factors``, ``solve``, and where
        they ran ``refine``, ``render``, ``specular``.
    image : ndarray, (H, W, 3), float32, optional
        Radiance of each pixel, W m^-2 sr^-1, before exposure and tone
        mapping; None until rendered.
    element_radiosity : ndarray, (E, 3), float64, optional
        Radiosity per element after h-refinement, W m^-2; None: each element
        shows its patch's value.
    settings : Settings, optional
        The settings the run used (None for a Result built by hand).
    hierarchy_ids : ndarray, (P,), int64, optional
        Hierarchical: the hierarchy element id of each patch (leaf); None otherwise.
    direct_irradiance : ndarray, (P, 3), float64, optional
        Solved for the direct image pass: each patch's mean direct irradiance
        from the area emitters and the punctual lights (W per square unit), the
        part the image computes per pixel; None otherwise.
    """

    scene: Scene
    mesh: Mesh
    form_factors: scipy.sparse.csr_matrix | HemicubeRows | Links
    solution: Solution | HierarchicalSolution
    patch_radiosity: np.ndarray          # (P, 3) B
    timings: dict = field(default_factory=dict)
    image: np.ndarray | None = None      # (H, W, 3) radiance
    element_radiosity: np.ndarray | None = None   # (E, 3) B; None: each element shows its patch
    settings: Settings | None = None
    hierarchy_ids: np.ndarray | None = None      # (P,) hierarchical: element id of each leaf
    direct_irradiance: np.ndarray | None = None  # (P, 3) direct pass: H from emitters and lights
    # direct pass: the progress frames' writer, whose last frame is the rendered image
    frames: object | None = field(default=None, repr=False, compare=False)

    @property
    def patch_radiance(self) -> np.ndarray:
        """(P, 3) outgoing radiance L = B / pi, W m^-2 sr^-1."""
        return self.patch_radiosity / np.pi

    @property
    def element_radiance(self) -> np.ndarray:
        """(E, 3) outgoing radiance of each element, W m^-2 sr^-1."""
        if self.element_radiosity is not None:
            return self.element_radiosity / np.pi
        return self.patch_radiance[self.mesh.element_patch]

    def surface_radiance(self) -> dict[str, np.ndarray]:
        """Area-weighted mean radiance (3,) of each surface, by name, W m^-2 sr^-1."""
        m = self.mesh
        surf = m.element_surface
        a = m.element_area
        L = self.element_radiance
        out = {}
        for s, name in enumerate(m.surface_names):
            sel = surf == s
            out[name] = (L[sel] * a[sel, None]).sum(axis=0) / a[sel].sum()
        return out


def fewer_patches_advice(mesh: Mesh, settings: Settings) -> str:
    tail = "" if settings.form_factors.matrix_free else \
        ", or --matrix-free with --solver progressive (no stored matrix)"
    return f"use fewer patches (--patches, now {mesh.n_patches}){tail}"


def _image_advice(camera: Camera, spp: int) -> str:
    return (f"rendering the {camera.width}x{camera.height} image at {spp} samples per pixel: "
            "use a smaller --width/--height or fewer --spp")


def back_face_fraction(scene: Scene, mesh: Mesh, camera: Camera, n: int = 32, *,
                       rays=None) -> float:
    """Of the surfaces a ``n`` x ``n`` grid of camera rays meets, the fraction met from behind.

    ``rays``: :func:`radiosity.raster.camera.scene_rays` of the scene, if built
    already (the scene's polygons: a patch faces the way its polygon does);
    else the mesh's patches are traced.
    """
    from ..rays import RayScene

    r, u, f = camera.basis()
    half = np.tan(np.radians(camera.fov) / 2)
    aspect = camera.width / camera.height
    s = (np.arange(n) + 0.5) / n * 2 - 1
    sx, sy = np.meshgrid(s * half * aspect, s * half)
    d = f + sx.reshape(-1, 1) * r + sy.reshape(-1, 1) * u
    rs = RayScene(mesh.vertices, mesh.patches) if rays is None else rays
    cell, _, front = rs.intersect(np.broadcast_to(camera.position, d.shape), d)
    hit = cell >= 0
    return float((~front[hit]).sum() / hit.sum()) if hit.any() else 0.0


def warn_if_silly(scene: Scene, mesh: Mesh, settings: Settings) -> None:
    """One warning each for a run that would give a black or inside-out image."""
    if not scene.emitters and not scene.lights:
        warnings.warn("the scene has no emitter (no material emits light): the image will be "
                      "black", stacklevel=3)
    try:
        # one ray scene of the polygons for the framing (if it is still to do) and this check
        from ..raster.camera import scene_rays
        rays = scene_rays(scene)
        camera = settings.render.camera or scene.camera or framed_camera(scene, rays=rays)[0]
        back = back_face_fraction(scene, mesh, camera, rays=rays)
    except (ValueError, ImportError):             # no cells, or no ray tracer: no check
        return
    if back > 0.5:
        warnings.warn(f"{back:.0%} of the visible surfaces face away from the camera: are the "
                      "normals reversed? (faces are lit on their counter-clockwise side; "
                      "--two-sided lights both)", stacklevel=3)


def warn_if_unconverged(sol) -> None:
    if not sol.converged and not sol.stopped:
        n = sol.iterations
        from ..solvers import stopping_measure
        name, value, tol, _ = stopping_measure(sol)
        above = f" above the tolerance {tol:.2g}" if tol is not None else ""
        warnings.warn(f"the solve stopped before converging, after {n} iteration"
                      f"{'' if n == 1 else 's'} (the limit, --max-iterations): {name} "
                      f"{value:.2e}{above}; the image is darker than the solution",
                      stacklevel=3)


def _result(result) -> "Result":
    if not isinstance(result, Result):
        raise ArgumentError(f"result must be a radiosity Result (from radiosity.run), "
                            f"got {type_name(result)}")
    return result


_FRAME_NAME = re.compile(r"frame_\d{4,}\.png")


def _check_frames_spare_the_scene(scene: Scene, frames) -> None:
    """Refuse (OptionsError) progress frames that would overwrite a file the scene reads.

    Frames are ``frame_NNNN.png`` in their folder; a texture of that name
    there (``Scene.source_files``) would be replaced.
    """
    if frames is None or not scene.source_files:
        return
    folder = os.path.realpath(frames)
    for source in scene.source_files:
        if os.path.dirname(source) == folder and _FRAME_NAME.fullmatch(os.path.basename(source)):
            raise OptionsError(f"--progress-frames {frames}: its frames would overwrite "
                               f"{source}, a file the input scene reads")


def solve_scene(scene: Scene, settings: Settings | None = None, progress=None) -> Result:
    """Mesh the scene, compute the form factors and solve (then refine, if asked); no image.

    Parameters
    ----------
    scene : Scene
        Surfaces, materials (reflectance in [0, 1), emission as radiance,
        W m^-2 sr^-1) and optionally a camera, in any consistent length unit.
    settings : Settings, optional
        Already checked when built; None: ``Settings()``.
    progress : callable, optional
        ``progress(stage, total=None, advance=None)``: ``total`` once when a
        stage starts (rows for ``form_factors``, None for ``solve``), then
        ``advance`` with the rows finished. If it has a ``solve_state(state,
        tol)`` method, that is called with each
        :class:`radiosity.solvers.Progress` of the solve (each sweep, or
        group of shots) and the tolerance the solver stops at.

    Returns
    -------
    Result
        With ``mesh``, ``form_factors``, ``solution``, ``patch_radiosity``
        ``(P, 3)`` W m^-2, ``element_radiosity`` ``(E, 3)`` after
        h-refinement, and ``timings`` in seconds; ``image`` is None.

    Raises
    ------
    RadiosityError
        A scene the stages cannot mesh or solve (for instance an element
        budget below the mesh's element count, or a diverging solve).
    """
    settings = check_settings(settings)
    notify = check_progress(progress)
    prepared = stages.prepare_scene(scene, settings, notify)
    _check_frames_spare_the_scene(prepared.loaded, settings.render.progress_frames)
    return solve_prepared(prepared, notify)


def solve_prepared(prepared: PreparedScene, notify, timings: dict | None = None) -> Result:
    """The solve of :func:`solve_scene` on a scene already prepared: mesh, form factors
    (or the hierarchy and its links), solve, then refine if the settings ask.

    ``notify`` is a checked progress callable (:func:`radiosity.pipeline.stages.check_progress`);
    ``timings`` collects seconds by stage (a new dict when None).
    """
    scene, settings = prepared.scene, prepared.settings
    timings = {} if timings is None else timings
    mo, refine = settings.mesh, settings.refine
    if settings.form_factors.method == "hierarchical":
        return _solve_hierarchical(scene, settings, notify, timings)
    mesh = stages.solve_mesh(prepared, timings)
    warn_if_silly(scene, mesh, settings)
    result = _form_factors_and_solve(scene, mesh, settings, notify, timings)
    if refine.adaptive == "h":
        from ..formfactors.direct_light import patch_transmission
        from ..refine import refine_h
        with Stage(timings, "refine", "refining the mesh: lower --max-elements or raise "
                                       "--threshold"):
            fine, element_b = refine_h(result.mesh, result.patch_radiosity,
                                       threshold=refine.threshold,
                                       max_elements=refine.max_elements,
                                       resolution=_resolution(settings, result.mesh),
                                       crease_angle_deg=settings.render.crease_angle_deg,
                                       irradiance=_light_irradiance(scene),
                                       transmission=patch_transmission(scene, result.mesh))
        result.mesh, result.element_radiosity = fine, np.asarray(element_b, dtype=np.float64)
        if scene.textured:
            _retexture_refined(scene, result)
    elif refine.adaptive == "r":
        from ..refine import refine_r
        with Stage(timings, "refine", "refining the mesh: use fewer patches (--patches)"):
            moved = refine_r(scene, result.mesh, result.patch_radiosity,
                             max_edge=mo.max_edge, patches=mo.patches)
        first = dict(timings)
        result = _form_factors_and_solve(scene, moved, settings, notify, timings)
        for k in ("form_factors", "solve"):
            result.timings[k] = result.timings.get(k, 0.0) + first.get(k, 0.0)
    return result


def _resolution(settings: Settings, mesh: Mesh) -> int:
    return hemicube_resolution(settings.form_factors.resolution, mesh.n_patches)


def patch_form_factors(scene, mesh, settings, notify, timings):
    """Textures averaged over the cells, the memory check, then the patch form factors.

    The one form-factor step of a run and of a relighting basis. Returns ``(F,
    channels)``: ``F`` the (P, P) CSR matrix, or the hemicube row oracle when
    ``matrix_free``; ``channels`` None, or with tinted glass the three channels'
    matrices (``F`` is then their luminance mean). Light crosses glass panes.
    """
    from ..formfactors import (channel_form_factors, form_factors, luminance_matrix,
                              tinted_matrices)
    from ..formfactors.direct_light import patch_transmission   # light crosses panes

    ff = settings.form_factors
    if scene.textured:
        from ..meshing.texture import texture_mesh
        with Stage(timings, "textures", "averaging the textures over the elements: use "
                                         "fewer patches (--patches)"):
            texture_mesh(scene, mesh)
    resolution = _resolution(settings, mesh)
    camera = camera_for(scene, settings.render.camera)
    # before the big allocations: refuse a run that cannot fit, with what would
    refine_rows = emitter_patches = 0
    if settings.refine.adaptive == "h":
        # refine_h's default budget; its gathers hold up to that many element rows
        refine_rows = settings.refine.max_elements or 6 * mesh.n_elements
        emitter_patches = int(np.any(mesh.emitted_radiance > 0, axis=1)[mesh.patch_surface].sum())
    check_memory(mesh.n_patches, None if ff.method == "exact" else resolution,
                 matrix_free=ff.matrix_free, width=camera.width, height=camera.height,
                 refine_rows=refine_rows, emitter_patches=emitter_patches)
    _announce_cost(notify, mesh, settings, resolution, camera)
    trans = patch_transmission(scene, mesh)
    if ff.matrix_free:
        # Settings allows it only with the hemicube and the progressive solver
        from ..formfactors import HemicubeRows
        # "re-calculate the form factors every time we need them": one hemicube
        # per shot gives the shooter's row, reciprocity the rest (tinted glass:
        # its luminance mean)
        timings["form_factors"] = 0.0
        return HemicubeRows(mesh, resolution, transmission=trans), None
    tinted = tinted_matrices(trans)              # tinted glass: a matrix per channel
    with Stage(timings, "form_factors", f"computing the form factors of {mesh.n_patches} "
               f"patches: {fewer_patches_advice(mesh, settings)}"):
        notify("form_factors", total=mesh.n_patches * max(tinted, 1))
        kw = dict(resolution=resolution, reciprocity=ff.reciprocity,
                  progress=lambda k: notify("form_factors", advance=k), cluster=ff.cluster)
        if tinted:
            # the one matrix a Result holds is the channels' luminance mean
            channels = channel_form_factors(mesh, ff.method, trans, **kw)
            return luminance_matrix(channels), channels
        return form_factors(mesh, ff.method, transmission=trans, **kw), None


def _form_factors_and_solve(scene, mesh, settings, notify, timings) -> Result:
    from ..solvers import solve
    from ..solvers.channels import solve_channels

    so = settings.solve
    F, channels = patch_form_factors(scene, mesh, settings, notify, timings)
    options = {}
    callback = None
    if settings.render.progress_frames is not None:
        callback = _FrameWriter(scene, mesh, settings)
        if so.solver == "progressive":           # canonical: "shooting" was made this
            options["callback_every"] = settings.render.frames_every or 1
    frames = callback
    watch = getattr(notify, "solve_state", None)
    if watch is not None:
        # a progress object that follows the solve: each state, with the tolerance
        from ..solvers import DEFAULT_TOL
        tol = so.tol if so.tol is not None else DEFAULT_TOL[so.solver]

        def callback(state):
            watch(state, tol)
            return True if frames is None else frames(state)
    # the direct image pass: the emitters' direct light sampled at the elements, like the lights'
    if settings.render.image_pass == "direct":
        emission, element_direct, direct_h = area_light_emission(scene, mesh, timings)
    else:
        (emission, element_direct), direct_h = light_emission(scene, mesh, timings), None
    if frames is not None and direct_h is not None:
        frames.emitted = mesh.patch_emitted_radiosity
    with Stage(timings, "solve", f"in the solve: {fewer_patches_advice(mesh, settings)}"):
        notify("solve", total=None)
        sol = (solve if channels is None else solve_channels)(
            F if channels is None else channels, mesh.patch_reflectance, emission,
            method=so.solver, tol=so.tol, max_iterations=so.max_iterations,
            areas=mesh.patch_area, callback=callback, **options)
    if frames is not None and direct_h is None:
        frames.final(sol)
    warn_if_unconverged(sol)
    radiosity = np.asarray(sol.radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)
    if direct_h is not None:
        # solved for the reflected light R (emission rho H): B = E + R
        radiosity = radiosity + mesh.patch_emitted_radiosity
        sol.radiosity = radiosity if np.ndim(sol.radiosity) == 2 else radiosity.reshape(
            np.shape(sol.radiosity))
    if not np.all(np.isfinite(radiosity)):
        raise RadiosityError("the solve produced non-finite radiosity")
    return Result(scene, mesh, F, sol, radiosity, timings, settings=settings,
                  element_radiosity=element_direct(radiosity), direct_irradiance=direct_h,
                  frames=frames if direct_h is not None else None)


def _light_irradiance(scene):
    """``irradiance(mesh, elements)`` of the scene's lights for h-refinement; None without."""
    if not scene.lights:
        return None
    from ..formfactors.direct_light import element_irradiance, patch_transmission

    return lambda mesh, elements: element_irradiance(
        mesh, scene.lights, elements, transmission=patch_transmission(scene, mesh))


def _element_setup(mesh):
    """Whether the elements are the patches, each element's emission less its patch's
    (an emission map; 0.0 without), and whether elements have their own albedo."""
    same = mesh.n_elements == mesh.n_patches and np.array_equal(mesh.element_patch,
                                                                np.arange(mesh.n_patches))
    d_emit = 0.0 if same or mesh.element_emission is None else \
        np.pi * mesh.element_emission - mesh.patch_emitted_radiosity[mesh.element_patch]
    return same, d_emit, not same and mesh.element_albedo is not None


def light_emission(scene, mesh, timings):
    """The solve's emission E + rho H (P, 3) with the lights' direct irradiance H, and a
    function of the patch solution giving the element radiosity (None: the patches').

    The elements show their own direct light on the patch's indirect light,
    ``B_e = B_p + rho (H_e - H_p)``, so shadow edges follow the elements.
    """
    # an emission map: each element emits its own texels' mean, not its patch's
    same, d_emit, textured = _element_setup(mesh)
    if not scene.lights:
        if textured:
            return mesh.patch_emitted_radiosity, _textured_elements(mesh, d_emit, 0.0, 0.0)
        if np.isscalar(d_emit):
            return mesh.patch_emitted_radiosity, lambda b: None
        return mesh.patch_emitted_radiosity, lambda b: b[mesh.element_patch] + d_emit
    from ..formfactors.direct_light import element_irradiance, patch_irradiance, patch_transmission
    from ..rays import RayScene

    with Stage(timings, "direct_light", "tracing the lights' shadow rays: use fewer "
                                         "patches (--patches)"):
        rays = RayScene(mesh.vertices, mesh.patches,
                        transmission=patch_transmission(scene, mesh))
        h_e = element_irradiance(mesh, scene.lights, rays=rays)
        h_p = patch_irradiance(mesh, h_e)
    emission = mesh.patch_emitted_radiosity + mesh.patch_reflectance * h_p
    return emission, _element_function(mesh, same, textured, d_emit, h_e, h_p)


def _element_function(mesh, same, textured, d_emit, h_e, h_p):
    """:func:`light_emission`'s second value: the element B from the patch B (None
    where the elements are the patches)."""
    if same:
        return lambda b: None
    if textured:
        return _textured_elements(mesh, d_emit, h_e, h_p)
    rho_e = mesh.element_reflectance
    return lambda b: (b[mesh.element_patch] + d_emit + rho_e * (h_e - h_p[mesh.element_patch]))


def area_light_emission(scene, mesh, timings):
    """The solve's emission for the direct image pass: ``rho H`` (P, 3), H the direct
    irradiance from the area emitters (sampled at the elements:
    :func:`radiosity.formfactors.area_lights.element_area_irradiance`) and every
    light, so the solve gives the reflected light R and the caller adds E
    (``B = E + R``): no form factor carries direct light. Also the element function
    (as :func:`light_emission`'s) and the (P, 3) patch H of what the image computes
    per pixel (area emitters and punctual lights, not a sky dome)."""
    same, d_emit, textured = _element_setup(mesh)
    from ..formfactors.area_lights import area_emitters, element_area_irradiance, \
        punctual_lights
    from ..formfactors.direct_light import element_irradiance, patch_irradiance, patch_transmission
    from ..rays import RayScene

    with Stage(timings, "direct_light", "tracing the lights' shadow rays: use fewer "
                                         "patches (--patches)"):
        rays = RayScene(mesh.vertices, mesh.patches,
                        transmission=patch_transmission(scene, mesh))
        h_px = element_area_irradiance(mesh, area_emitters(mesh, scene), rays)
        punctual = punctual_lights(scene.lights)
        if punctual:
            h_px = h_px + element_irradiance(mesh, punctual, rays=rays)
        # the dome alone: its sun is among the punctual lights above, counted once
        h_e = h_px + (element_irradiance(mesh, [dataclasses.replace(scene.sky, sun=None)],
                                         rays=rays)
                      if scene.sky is not None else 0.0)
        h_p = patch_irradiance(mesh, h_e)
    emission = mesh.patch_reflectance * h_p
    return emission, _element_function(mesh, same, textured, d_emit, h_e, h_p), \
        patch_irradiance(mesh, h_px)


def _textured_elements(mesh, d_emit, h_e, h_p):
    """Element radiosity where elements have their own albedo (a texture): each reflects
    its patch's gathered irradiance with its own reflectance, plus its own direct light,
    ``B_e = E_e + rho_e (H_gathered,p + H_e)``, ``H_gathered,p = (B_p - E_p - rho_p H_p) /
    rho_p`` (0 for a black patch); copying the patch's radiosity would show a black
    element of a lit patch as lit and average the texels' contrast away."""
    ep = mesh.element_patch
    e_p, rho_p, rho_e = mesh.patch_emitted_radiosity, mesh.patch_reflectance, \
        mesh.element_reflectance

    def element_b(b):
        gathered = np.divide(b - e_p - rho_p * h_p, rho_p, out=np.zeros_like(b),
                             where=rho_p > 0)
        return e_p[ep] + d_emit + rho_e * (gathered[ep] + h_e)
    return element_b


#: A run whose form factors are estimated to take longer than this says so first.
ANNOUNCE_SECONDS = 10.0
#: Hemicube rows timed for that estimate (spread over the patches).
SAMPLE_ROWS = 16
#: Below this many patches nothing is timed or announced: the form factors of such a
#: mesh take a small fraction of ANNOUNCE_SECONDS, and the sample would be a third of a
#: tiny run's hemicubes (18 of 51 for the Cornell box at 50 patches).
ANNOUNCE_MIN_PATCHES = 500


def _announce_cost(notify, mesh, settings, resolution, camera) -> None:
    """Tell a progress object that has ``plan`` what a long run will cost, before it starts.

    The time is measured, not modelled: ``SAMPLE_ROWS`` hemicubes spread over
    the patches are timed (a fraction of a percent of the work of any run long
    enough to be announced), and the memory is the estimate the memory check
    made (:func:`radiosity.pipeline.budget.estimate`).
    """
    plan = getattr(notify, "plan", None)
    ff = settings.form_factors
    if plan is None or ff.method != "hemicube" or ff.matrix_free \
            or mesh.n_patches < ANNOUNCE_MIN_PATCHES:
        return
    import time

    from .budget import estimate
    from ..formfactors import HemicubeRows

    n = mesh.n_patches
    sample = np.unique(np.linspace(0, n - 1, min(n, SAMPLE_ROWS)).astype(np.int64))
    rows = HemicubeRows(mesh, resolution)
    rows.rows_dense(sample[:2])          # loads the compiled kernel: not part of the rate
    t0 = time.perf_counter()
    rows.rows_dense(sample)
    seconds = (time.perf_counter() - t0) * n / len(sample)
    if seconds < ANNOUNCE_SECONDS:
        return
    memory = estimate(n, resolution, width=camera.width, height=camera.height).total
    plan(f"{n:,} patches: the form factors will take about {seconds:.0f} s "
         f"({len(sample)} of {n:,} hemicubes timed) and about {memory / 2**20:,.0f} MB; "
         "fewer patches (--patches) or --method hierarchical for a quicker run")


def _retexture_refined(scene, result) -> None:
    """After h-refinement: the fine elements' own texel means, and their radiosity
    ``E_e + rho (B - E) / rho_gathered`` (the gather used each surface's mean
    reflectance and emission E; E_e the element's own texels' emission)."""
    from ..meshing.texture import texture_mesh

    fine = result.mesh
    rho_used = fine.reflectance[fine.element_surface]
    texture_mesh(scene, fine)
    e = np.pi * fine.emitted_radiance[fine.element_surface]     # what the gather used
    b = result.element_radiosity
    ratio = np.divide(fine.element_reflectance, rho_used, out=np.zeros_like(rho_used),
                      where=rho_used > 0)
    result.element_radiosity = np.pi * fine.element_emitted_radiance + ratio * (b - e)


def _leaf_result_mesh(h, scene, leaves, radiosity):
    """The conforming leaf mesh, the leaves' radiosity (P, 3), per element (E, 3), leaf ids."""
    from ..meshing.leaves import leaf_mesh
    from ..refine.topology import conforming_fans

    mesh, ids = leaf_mesh(h, scene, leaves)
    patch_b = np.asarray(radiosity[ids], dtype=np.float64)
    fine, element_b, _ = conforming_fans(mesh, patch_b)
    return fine, patch_b, np.asarray(element_b, dtype=np.float64), ids


class _PassKeeper:
    """Callback of the hierarchical solve: after each pass, keep what Ctrl-C would leave,
    advance the progress bar and write a frame if asked.

    What is kept is the leaves and their radiosity as that pass left them
    (the hierarchy only grows: an element's corners never change, so the
    leaves of an earlier pass still tile the surfaces).
    """

    def __init__(self, scene, settings, notify, frames):
        self.scene, self.settings, self.notify, self.frames = scene, settings, notify, frames
        self.solution = None
        self.leaves = self.radiosity = None
        self.record = None
        self.frame_s = 0.0

    def __call__(self, sol) -> None:
        h = sol.hierarchy
        self.solution = sol
        self.leaves = h.leaves()
        self.radiosity = np.array(sol.radiosity[:h.n], dtype=np.float64)
        self.record = dict(iterations=sol.iterations, passes=sol.passes, residual=sol.residual,
                           converged=sol.converged)
        self.notify("solve", advance=1)
        if self.frames is not None:
            t0 = time.perf_counter()
            mesh, patch_b, element_b, _ = _leaf_result_mesh(h, self.scene, self.leaves,
                                                            self.radiosity)
            self.frames.write_mesh(mesh, patch_b, element_b)
            self.frame_s += time.perf_counter() - t0


def _solve_hierarchical(scene: Scene, settings: Settings, notify, timings) -> Result:
    """Hierarchical radiosity with clustering: hierarchy, links and solve, the leaves as mesh."""
    from .budget import check_hierarchical_memory, default_max_links
    from ..meshing.hierarchy import build_hierarchy
    from ..meshing.leaves import leaf_mesh
    from ..rays import RayScene
    from ..solvers.hierarchical import solve_hierarchical

    ff, so, ro = settings.form_factors, settings.solve, settings.render
    simpler = "use a larger --min-area or --epsilon, or a lower --max-links"
    with Stage(timings, "mesh", "building the element hierarchy: use a simpler scene"):
        h = build_hierarchy(scene)
        if h.n_roots == 0:
            raise RadiosityError("the scene has no surface with an area: nothing to solve")
        # glass passes the lights and, scaled by its luminance-weighted T, the links
        glass = scene.surface_transmission()
        ray_scene = RayScene(*h.root_mesh(), transmission=None if glass is None
                             else glass[h.surface[:h.n_roots]])
    roots, _ = leaf_mesh(h, scene, np.arange(h.n_roots))
    warn_if_silly(scene, roots, settings)
    max_links = ff.max_links if ff.max_links is not None else default_max_links()
    camera = camera_for(scene, ro.camera)
    check_hierarchical_memory(h.n_roots, ff.min_area, max_links, width=camera.width,
                              height=camera.height)
    frames = None if ro.progress_frames is None else _FrameWriter(scene, roots, settings)
    keeper = _PassKeeper(scene, settings, notify, frames)
    total_area = float(h.area[:h.n_roots].sum())
    options = {} if so.tol is None else {"tol": so.tol}
    if so.max_iterations is not None:
        options["max_sweeps"] = max(so.max_iterations, 1)
    stopped = False
    notify("solve", total=ff.passes)
    try:
        sol = solve_hierarchical(h, ray_scene, epsilon=ff.epsilon,
                                 min_area=ff.min_area * total_area, passes=ff.passes,
                                 n_rays=ff.link_rays, seed=ro.seed, max_links=max_links,
                                 callback=keeper, lights=scene.lights,
                                 time_limit=ff.time_limit,
                                 progress=getattr(notify, "status", None), **options)
        leaves, radiosity = h.leaves(), sol.radiosity
    except KeyboardInterrupt:
        if keeper.solution is None:          # not one pass done: nothing to keep
            raise
        # Ctrl-C: the last finished pass's leaves and radiosity, as its frame showed them
        stopped = True
        sol = keeper.solution
        for k, v in keeper.record.items():
            setattr(sol, k, v)
        leaves, radiosity = keeper.leaves, keeper.radiosity
    except MemoryError:
        raise OutOfMemory(f"out of memory refining and solving the hierarchy: {simpler}") \
            from None
    # the passes' own clocks: link refinement is the form factors, sweeps the solve
    timings["form_factors"] = sum(p["refine_s"] for p in sol.history)
    timings["solve"] = sum(p["solve_s"] for p in sol.history)
    if frames is not None:
        timings["frames"] = keeper.frame_s
    sol.stopped = stopped
    if getattr(sol, "timed_out", False):
        warnings.warn(f"time limit of {ff.time_limit:g} s reached: refinement stopped at "
                      f"{sol.links.n} links and {h.n} elements, solved on those (raise "
                      "--time-limit or --epsilon)", stacklevel=3)
    elif sol.capped:
        warnings.warn(f"link budget reached: refinement stopped at {sol.links.n} links; raise "
                      "--max-links or --epsilon", stacklevel=3)
    elif not sol.converged and not stopped:
        warnings.warn(f"the hierarchical solve stopped before converging, after "
                      f"{sol.history[-1]['sweeps'] if sol.history else 0} sweeps in its last "
                      f"pass (the limit, --max-iterations): change per sweep "
                      f"{sol.residual:.2e} above the tolerance {sol.tol:.2g}; the "
                      "image is darker than the solution", stacklevel=3)
    with Stage(timings, "leaf_mesh", f"making the mesh of the leaves: {simpler}"):
        mesh, patch_b, element_b, ids = _leaf_result_mesh(h, scene, leaves, radiosity)
    if not (np.all(np.isfinite(patch_b)) and np.all(np.isfinite(element_b))):
        raise RadiosityError("the solve produced non-finite radiosity")
    return Result(scene, mesh, sol.links, sol, patch_b, timings, element_radiosity=element_b,
                  settings=settings, hierarchy_ids=ids)


def render_radiance(scene: Scene, mesh: Mesh, patch_radiance: np.ndarray,
                    settings: Settings, element_radiance: np.ndarray | None = None) -> np.ndarray:
    """Image (H, W, 3) of radiance for per-patch (P, 3) or per-element (E, 3) radiance."""
    from ..raster import render_image
    from ..shading import shade

    camera = camera_for(scene, settings.render.camera)
    if element_radiance is None:
        element_radiance = patch_radiance[mesh.element_patch]
    ro = settings.render
    if scene.textured:
        # texture x irradiance per sample: detail sharper than the mesh
        from ..raster.textured import render_textured
        return render_textured(camera, scene, mesh, element_radiance,
                               interpolation=ro.interpolation,
                               crease_angle_deg=ro.crease_angle_deg, spp=ro.spp)
    sh = shade(mesh, element_radiance, ro.interpolation, crease_angle_deg=ro.crease_angle_deg)
    sided = back_to_back(mesh.surface_names, scene)
    return render_image(camera, sh.vertices, sh.cells, sh.vertex_values, spp=ro.spp,
                        flat_values=sh.cell_values,
                        front_only=sided[mesh.element_surface[sh.cell_element]])


def render_result(result: Result, settings: Settings | None = None) -> np.ndarray:
    """Shade the solution and render it: the diffuse image plus the specular pass.

    Parameters
    ----------
    result : Result
        From :func:`solve_scene`; its ``image`` and ``timings`` (``render``,
        ``specular``) are filled in.
    settings : Settings, optional
        Its ``render`` group: interpolation, crease angle, samples per pixel,
        camera (None: :func:`camera_for` the scene), specular pass and seed.
        None: ``Settings()``.

    Returns
    -------
    ndarray, (H, W, 3), float32
        Radiance per pixel, W m^-2 sr^-1, for the camera's ``height`` x
        ``width``; exposure and tone mapping come when an image is written.
    """
    image = _render(_result(result), check_settings(settings), result.timings)
    result.image = image
    if result.frames is not None:            # the progress frames end on this image
        result.frames.final_image(image)
        result.frames = None
    return image


def render(result: Result, camera: Camera | None = None, *, settings: Settings | None = None,
           **render_options) -> np.ndarray:
    """Render a solved result again, from any camera: the solution does not depend on it.

    Parameters
    ----------
    result : Result
        From :func:`run` or :func:`solve_scene`; left unchanged.
    camera : Camera, optional
        Where to look from; None: the settings' camera, else the scene's
        (:func:`camera_for`).
    settings : Settings, optional
        Whose ``render`` group to start from; None: the settings the run used
        (``result.settings``), else ``Settings()``.
    **render_options
        Fields of :class:`radiosity.pipeline.options.RenderOptions` to change, checked
        before any work: ``interpolation`` ("flat", "gouraud", "cubic"),
        ``crease_angle_deg``, ``spp``, ``specular``, ``seed``.

    Returns
    -------
    ndarray, (H, W, 3), float32
        Radiance per pixel, W m^-2 sr^-1 (linear; :func:`radiosity.write_image`
        tone maps it for PNG).

    Examples
    --------
    >>> import radiosity                                              # doctest: +SKIP
    >>> result = radiosity.run("cornell-box")                         # doctest: +SKIP
    >>> side = radiosity.Camera((0, 273, -500), (278, 273, 280), (0, 1, 0), 40, 320, 240)
    >>> image = radiosity.render(result, side, interpolation="cubic")  # doctest: +SKIP
    """
    result = _result(result)
    settings = check_settings(settings if settings is not None else result.settings)
    if camera is not None and not isinstance(camera, Camera):
        raise ArgumentError(f"camera must be a radiosity Camera or None, got {type_name(camera)}")
    if camera is not None:
        render_options["camera"] = camera
    if render_options:
        settings = settings.replace(**render_options)
    return _render(result, settings, {})


def _render(result: Result, settings: Settings, timings: dict) -> np.ndarray:
    ro = settings.render
    advice = _image_advice(camera_for(result.scene, ro.camera), ro.spp)
    rays = None
    solved = result.settings or settings
    if ro.image_pass == "direct" and result.hierarchy_ids is None and \
            solved.form_factors.method != "hierarchical":
        # direct light per pixel sample; the mesh shows the reflected light only
        image, rays = _render_direct(result, settings, timings, advice)
    else:
        with Stage(timings, "render", advice):
            image = render_radiance(result.scene, result.mesh, result.patch_radiance, settings,
                                    result.element_radiance)
    sky = result.scene.sky
    if sky is not None:
        # camera rays that leave the scene see the sky (the raster leaves them black)
        from ..raster.background import sky_background
        with Stage(timings, "sky", advice):
            image = image + sky_background(camera_for(result.scene, ro.camera),
                                           result.mesh.vertices, result.mesh.patches, sky,
                                           spp=ro.spp)
    from ..raster.specular import has_specular, specular_image

    if ro.specular and has_specular(result.scene):
        with Stage(timings, "specular", "in the specular pass, " + advice):
            camera = camera_for(result.scene, ro.camera)
            interp = "flat" if ro.interpolation == "flat" else "gouraud"
            image = image + specular_image(result.scene, result.mesh, result.element_radiance,
                                           camera, spp=ro.spp, seed=ro.seed, ray_scene=rays,
                                           interpolation=interp,
                                           crease_angle_deg=ro.crease_angle_deg)
    return image


def _render_direct(result: Result, settings: Settings, timings: dict, advice: str):
    """The direct image pass (:mod:`radiosity.raster.direct_pass`): the mesh drawn with
    its reflected light only, plus the direct light at each pixel sample. Returns the
    image and the ray scene over the elements (for the specular pass)."""
    from ..raster.direct_pass import (direct_image, element_rays, indirect_element_radiance,
                                     indirect_irradiance, reflected_irradiance)

    ro, scene, mesh = settings.render, result.scene, result.mesh
    with Stage(timings, "render", advice):
        rays = element_rays(scene, mesh)
        # with a final gather the first bounce is gathered per sample: the mesh shows L_e only
        if ro.final_gather:
            h_ind = 0.0
        elif result.direct_irradiance is not None or result.form_factors is None:
            # no form factors kept (a relit basis): the direct part again, as the solve took it
            h = result.direct_irradiance if result.direct_irradiance is not None else \
                area_light_emission(scene, mesh, {})[2]
            h_ind = reflected_irradiance(mesh, result.patch_radiosity, h)
        else:
            h_ind = indirect_irradiance(scene, mesh, result.form_factors, result.patch_radiosity,
                                        rays)
        image = render_radiance(scene, mesh, result.patch_radiance, settings,
                                indirect_element_radiance(mesh, h_ind))
    with Stage(timings, "direct", advice):
        reflected = result.element_radiance - mesh.element_emitted_radiance
        image = image + direct_image(scene, mesh, camera_for(scene, ro.camera),
                                     spp=min(ro.direct_spp, ro.spp),
                                     light_samples=ro.light_samples, seed=ro.seed, rays=rays,
                                     final_gather=ro.final_gather,
                                     element_reflected=reflected).astype(np.float32)
    return image, rays


class _FrameWriter:
    """Solver callback writing the partial solution as numbered PNG frames.

    Without the ambient term the room starts dark and brightens frame by
    frame, as the lecture describes; with it, unshot energy is shown as a
    uniform ambient glow from the first frame. Under auto exposure a frame is
    not metered on itself (that made the brightness jump back and forth
    between frames) but on the solution it heads for: the current radiosity
    plus the lecture's ambient term of the light not yet passed on (the unshot
    radiosity; for the sweeping solvers, the last sweep's change), which tends
    to the final solution, so the frames close in on the final image. The last
    frame is the final solution with the final image's own exposure.
    """

    def __init__(self, scene: Scene, mesh: Mesh, settings: Settings):
        from pathlib import Path

        self.scene, self.mesh, self.settings = scene, mesh, settings
        self.dir = Path(settings.render.progress_frames)
        if self.dir.exists() and not self.dir.is_dir():
            raise RadiosityError(f"{self.dir}: not a directory")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.count = 0
        self.next = 0
        self.emitted = None                  # set when the solve is for the reflected light only
        self.previous = None                 # the last sweep's radiosity (sweeping solvers)

    def _radiance(self, radiosity) -> np.ndarray:
        radiance = np.asarray(radiosity, dtype=np.float64).reshape(self.mesh.n_patches, -1) / np.pi
        if self.emitted is not None:          # solved for the reflected light only
            radiance = radiance + self.emitted / np.pi
        return radiance

    def _write(self, radiosity, heading_for=None) -> None:
        """A frame of ``radiosity``; auto exposed as ``heading_for`` would be (None: itself)."""
        from ..raster.image import write_image

        image = render_radiance(self.scene, self.mesh, self._radiance(radiosity), self.settings)
        stops, source = display_exposure(self.scene, image, self.settings)
        if source == "auto" and heading_for is not None:
            stops, _ = display_exposure(self.scene, render_radiance(
                self.scene, self.mesh, self._radiance(heading_for), self.settings), self.settings)
        write_image(self.dir / f"frame_{self.count:04d}.png", image, exposure=stops,
                    tonemap=self.settings.render.tonemap)
        self.count += 1

    def write_mesh(self, mesh: Mesh, patch_radiosity, element_radiosity) -> None:
        """A frame of a solution on its own mesh (hierarchical: each pass's leaves).

        Each pass ends converged on its links: metered on itself, as a final image is.
        """
        from ..raster.image import write_image

        image = render_radiance(self.scene, mesh, np.asarray(patch_radiosity) / np.pi,
                                self.settings, np.asarray(element_radiosity) / np.pi)
        write_image(self.dir / f"frame_{self.count:04d}.png", image,
                    exposure=display_exposure(self.scene, image, self.settings)[0],
                    tonemap=self.settings.render.tonemap)
        self.count += 1

    def _heading_for(self, state) -> np.ndarray:
        """``B + rho * ambient(U)``: U the unshot radiosity, or the last sweep's change."""
        from ..solvers.progressive import ambient_term

        m = self.mesh
        B = np.asarray(state.radiosity, dtype=np.float64).reshape(m.n_patches, -1)
        if state.unshot is not None:
            U = np.asarray(state.unshot, dtype=np.float64).reshape(B.shape)
        else:
            U = B if self.previous is None else B - self.previous
            self.previous = B.copy()
        R = np.broadcast_to(np.asarray(state.reflectance, dtype=np.float64).reshape(
            m.n_patches, -1), B.shape)
        return B + R * ambient_term(np.maximum(U, 0.0), R, m.patch_area)

    def __call__(self, state) -> bool:
        # frames thin out geometrically: early shots change the image most
        progressive = state.unshot is not None
        if state.iteration >= self.next:
            self._write(state.display_radiosity(self.settings.render.ambient) if progressive
                        else state.radiosity, self._heading_for(state))
            self.next = max(state.iteration + 1, int(state.iteration * 1.25)) if progressive \
                else state.iteration + 1
        elif not progressive:
            self.previous = np.array(state.radiosity, dtype=np.float64).reshape(
                self.mesh.n_patches, -1)
        return True

    def final(self, solution) -> None:
        """The last frame is the final solution, as the final image shows it."""
        self._write(solution.radiosity)

    def final_image(self, image) -> None:
        """The last frame is the rendered image itself (the direct pass computes its
        direct light per pixel, which the frames of the solve do not show)."""
        from ..raster.image import write_image

        write_image(self.dir / f"frame_{self.count:04d}.png", image,
                    exposure=display_exposure(self.scene, image, self.settings)[0],
                    tonemap=self.settings.render.tonemap)
        self.count += 1


def default_camera(scene: Scene, width: int = 256, height: int = 256) -> Camera:
    """The camera chosen for a scene without one: :func:`radiosity.raster.camera.frame_scene`.

    From inside a scene that encloses its centre (a room: from near a corner,
    towards the centre), else from the outside side that shows the most front
    faces; ``width`` x ``height`` pixels. Framed once per scene and size
    (kept on the scene, made again if its surfaces change).
    """
    return framed_camera(scene, width, height)[0]


def framed_camera(scene: Scene, width: int = 256, height: int = 256, *, rays=None
                  ) -> tuple[Camera, str]:
    """:func:`default_camera` and how it was placed: ``"inside"`` or ``"outside"``.

    ``rays``: the scene's :func:`radiosity.raster.camera.scene_rays`, if built already.
    """
    from ..raster.camera import frame_scene

    key = (width, height, len(scene.surfaces), sum(s.n_faces for s in scene.surfaces),
           tuple(np.concatenate(scene.bounds).tolist()))
    kept = getattr(scene, "_framing", None)
    if kept is None or kept[0] != key:
        kept = (key, frame_scene(scene, width, height, rays=rays))
        scene._framing = kept
    return kept[1]


def display_exposure(scene: Scene, image: np.ndarray, settings: Settings | None = None
                     ) -> tuple[float, str]:
    """Stops a PNG of ``image`` is written with, and whose: ``"given"``, ``"the scene's"``, ``"auto"``.

    The settings' exposure if a number; else the scene's own
    (:attr:`Scene.exposure`, 0 for the built-ins) unless the settings say
    ``"auto"``; else :func:`radiosity.raster.tonemap.auto_exposure` of the image
    for the settings' tone curve. (Progress frames under auto exposure are
    metered on the solution they head for: ``_FrameWriter``.)
    """
    from ..raster.tonemap import resolve_exposure

    ro = check_settings(settings).render
    return resolve_exposure(image, ro.exposure, ro.tonemap, getattr(scene, "exposure", None))


def camera_for(scene: Scene, camera: Camera | None = None) -> Camera:
    """The camera a run looks through: ``camera``, else the scene's, else :func:`default_camera`."""
    return camera or scene.camera or default_camera(scene)


def run(scene: Scene | str, settings: Settings | None = None, progress=None) -> Result:
    """The whole pipeline: mesh, form factors, solve, (refine,) then render an image.

    Parameters
    ----------
    scene : Scene or str or Path
        From :func:`radiosity.load` or built in code; a file path or a
        built-in name is loaded first (after the settings are checked).
    settings : Settings, optional
        Checked in full when built, so nothing here runs on a bad option;
        None: ``Settings()`` (an accurate Cornell box: about 3000 patches,
        hemicube, Gauss-Seidel, Gouraud shading, 64 samples per pixel).
    progress : callable, optional
        As for :func:`solve_scene`.

    Returns
    -------
    Result
        ``patch_radiosity`` ``(P, 3)`` W m^-2 and ``image`` ``(H, W, 3)``
        radiance W m^-2 sr^-1 (linear; write it with
        :func:`radiosity.write_image`), ``timings`` in seconds.

    Examples
    --------
    >>> from radiosity.io import load_scene
    >>> result = run(load_scene("cornell-box"), Settings(patches=150, spp=1))  # doctest: +SKIP
    >>> result.image.shape                                                      # doctest: +SKIP
    (256, 256, 3)
    """
    settings = check_settings(settings)
    check_progress(progress)
    if not isinstance(scene, Scene):
        if not isinstance(scene, (str, os.PathLike)):
            raise ArgumentError(f"scene must be a radiosity Scene, a file path or a built-in "
                                f"scene's name, got {type_name(scene)}")
        from ..io import load_scene
        scene = load_scene(scene)
    result = solve_scene(scene, settings, progress)
    render_result(result, settings)
    return result
