"""The basis: one solve for every light group at unit strength, one image per group."""

from __future__ import annotations

import dataclasses
import hashlib
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from ...errors import RadiosityError
from ...pipeline.options import OptionsError
from .groups import LightGroup, emitter_names, light_groups, scale_emitters, scaled_mesh, surface_scale

if TYPE_CHECKING:
    from ...meshing import Mesh
    from ...pipeline.runner import Result
    from ...pipeline.options import Settings
    from ...scene import Camera, Scene


#: The mesh arrays a basis keeps (and saves), and the optional ones (textures).
MESH_ARRAYS = ("vertices", "patches", "patch_surface", "elements", "element_patch",
               "reflectance", "emitted_radiance")
MESH_OPTIONAL = ("patch_albedo", "element_albedo", "patch_emission", "element_emission")


# --------------------------------------------------------------------------- #
# The basis
# --------------------------------------------------------------------------- #


@dataclass
class Basis:
    """The radiosity and image of each light group at unit strength.

    Attributes
    ----------
    groups : list of LightGroup
        ``k`` groups, in the order of the arrays.
    mesh : Mesh
        ``P`` patches, ``E`` elements (emission as the scene gives it). A
        loaded basis builds it on first use (:meth:`get_mesh`), so mixing its
        images loads no meshing code.
    patch_radiosity : ndarray, (k, P, 3), float64
        Radiosity of each patch for each group alone at strength 1, W m^-2.
    element_radiosity : ndarray, (k, E, 3), float64
        The same per element (the lights' direct light per element included).
    images : ndarray, (k, H, W, 3), float32
        Radiance image of each group alone, W m^-2 sr^-1, through ``camera``
        (diffuse, sky and specular passes).
    camera : Camera
    settings : Settings or None
        The settings of the run (its camera set to ``camera``); a loaded
        basis builds its render options on first use (:meth:`get_settings`:
        checking a Settings loads every stage).
    scene : Scene or None
        The scene as solved (two-sided surfaces expanded); None for a basis
        loaded from a file.
    scene_hash : str
        SHA-256 of the scene's inputs (:func:`scene_hash`).
    scene_exposure : float or None
        The scene's preset exposure, stops (:attr:`Scene.exposure`).
    needs_scene : bool
        Rendering another camera needs the scene (textures, a sky, specular
        materials), not only the mesh.
    result : Result or None
        The run with every group at strength 1 (a :class:`radiosity.Result`:
        export, statistics); None for a loaded basis.
    timings : dict of str to float
        Seconds per stage.
    """

    groups: list[LightGroup]
    mesh: "Mesh"
    patch_radiosity: np.ndarray
    element_radiosity: np.ndarray
    images: np.ndarray
    camera: "Camera"
    settings: "Settings"
    scene: "Scene | None" = None
    scene_hash: str = ""
    scene_exposure: float | None = None
    needs_scene: bool = False
    result: "Result | None" = field(default=None, repr=False)
    timings: dict = field(default_factory=dict)
    mesh_arrays: dict | None = field(default=None, repr=False)
    settings_record: dict | None = field(default=None, repr=False)

    @property
    def names(self) -> list[str]:
        return [g.name for g in self.groups]

    def render_option(self, name: str):
        """A field of the run's render options (``"tonemap"``, ``"exposure"``, ...)."""
        if self.settings is not None:
            return getattr(self.settings.render, name)
        return self.settings_record["render"][name]

    def get_settings(self) -> "Settings":
        """The settings, built from the file's record the first time for a loaded basis:
        its render options, two-sided surfaces and camera (the rest is kept as a record)."""
        if self.settings is None:
            from ...pipeline.options import Settings

            r = self.settings_record["render"]
            two = self.settings_record["mesh"].get("two_sided")
            self.settings = Settings(
                interpolation=r["interpolation"], crease_angle_deg=r["crease_angle_deg"],
                spp=r["spp"], specular=r["specular"], seed=r["seed"], exposure=r["exposure"],
                tonemap=r["tonemap"], two_sided=tuple(two) if isinstance(two, list) else two,
                camera=self.camera)
        return self.settings

    def get_mesh(self) -> "Mesh":
        """The mesh, built from the file's arrays the first time for a loaded basis."""
        if self.mesh is None:
            from ...meshing import Mesh

            a = self.mesh_arrays
            self.mesh = Mesh(*(a[n] for n in MESH_ARRAYS[:5]), list(a["surface_names"]),
                             list(a["surface_materials"]), a["reflectance"],
                             a["emitted_radiance"], **{n: a.get(n) for n in MESH_OPTIONAL})
        return self.mesh


def scene_hash(scene: "Scene") -> str:
    """SHA-256 (hex) of what a solve reads from the scene: geometry, materials, lights."""
    h = hashlib.sha256()

    def add(x):
        if isinstance(x, np.ndarray):
            h.update(str((x.dtype.str, x.shape)).encode())
            h.update(np.ascontiguousarray(x).tobytes())
        else:
            h.update(repr(x).encode())

    for s in scene.surfaces:
        add((s.name, s.material))
        for attr in ("vertices", "face_vertices", "face_offsets", "uv", "normals"):
            v = getattr(s, attr, None)
            if v is not None:
                add(np.asarray(v))
    for name, m in sorted(scene.materials.items()):
        add(name)
        for f in dataclasses.fields(m):
            v = getattr(m, f.name)
            add(np.asarray(v) if isinstance(v, np.ndarray) else v)
    for light in scene.lights:
        add(light)
    return h.hexdigest()


def check_basis_settings(settings: "Settings") -> None:
    """Refuse (OptionsError) settings a basis cannot be solved with, before any work.

    Adaptive refinement refines its mesh by the solution, which is not linear
    in the strengths. Progress frames would show every group at once. (The
    hierarchical method refines its links once, for every group at strength 1,
    and solves each group on them: :func:`solve_basis`.)
    """
    problems = []
    if settings.refine.adaptive is not None:
        problems.append(f"adaptive refinement ({settings.refine.adaptive!r}) refines by the "
                        "solution, which is not linear in the light: a relighting basis "
                        "needs a fixed mesh (leave adaptive refinement off)")
    if settings.render.progress_frames is not None:
        problems.append("progress frames do not apply to a relighting basis (its solve "
                        "holds every light group at once)")
    if problems:
        raise OptionsError(problems)


def solve_basis(scene: "Scene", settings: "Settings | None" = None,
                light_groups_: Mapping[str, Iterable[str]] | None = None,
                progress=None) -> Basis:
    """Solve each light group at unit strength in one solve, and render each group's image.

    Parameters
    ----------
    scene : Scene
    settings : Settings, optional
        As for :func:`radiosity.pipeline.runner.solve_scene`; its camera (None: the
        scene's, else the framed one) is the camera of the group images. The
        hemicube, ray-cast and exact form factors with any solver, and the
        hierarchical method; not adaptive refinement (its mesh follows the
        light, so the solution is not linear in it; :func:`check_basis_settings`).
        A method left open is chosen as a run chooses it
        (:func:`radiosity.pipeline.stages.choose_method`: hierarchical for a big scene).
        Hierarchical: the hierarchy and links are refined once with every group
        at strength 1 (that run is ``Basis.result``), then each group is solved
        alone on those links (:func:`radiosity.solvers.hierarchical.solve_on_links`);
        the mixes are exact on that hierarchy, and a fresh run of another mix
        refines its own links (its difference from the mix is of the order of
        the link tolerance ``epsilon``).
    light_groups_ : mapping of str to iterable of str, optional
        As for :func:`light_groups`.
    progress : callable, optional
        As for :func:`radiosity.pipeline.runner.solve_scene`.

    Returns
    -------
    Basis
        With ``result``: the run with every group at strength 1.

    Raises
    ------
    OptionsError
        Bad groups, or a method without a basis; before any work.
    RadiosityError
        As for :func:`radiosity.pipeline.runner.solve_scene`.
    """
    from ...pipeline import runner as pl
    from ...pipeline import stages

    settings = stages.check_settings(settings)
    notify = stages.check_progress(progress)
    check_basis_settings(settings)
    prepared = stages.prepare_scene(scene, settings, notify)
    groups = light_groups(prepared.loaded, light_groups_)
    scene, settings = prepared.scene, prepared.settings
    timings: dict = {}
    if settings.form_factors.method == "hierarchical":
        return _basis_hierarchical(prepared, groups, notify, timings)
    mesh = stages.solve_mesh(prepared, timings)
    # first: it frames the scene (if it has no camera) on the ray scene it traces anyway
    pl.warn_if_silly(scene, mesh, settings)
    camera = pl.camera_for(scene, settings.render.camera)
    settings = settings.replace(camera=camera)
    F, channels = pl.patch_form_factors(scene, mesh, settings, notify, timings)
    k = len(groups)
    ones = np.eye(k)[:, :, None] * np.ones(3)          # (k, k, 3): group g alone at 1
    group_scenes, group_meshes, emissions, to_elements, direct_h = [], [], [], [], []
    area = settings.render.image_pass == "direct"     # as a run solves for the direct pass
    for g in range(k):
        sc = scale_emitters(scene, groups, ones[g], drop_dark=True)
        me = scaled_mesh(mesh, surface_scale(mesh, groups, ones[g]))
        direct: dict = {}
        if area:
            e, f, h = pl.area_light_emission(sc, me, direct)
            direct_h.append(h)
        else:
            e, f = pl.light_emission(sc, me, direct)
        if direct:
            timings["direct_light"] = timings.get("direct_light", 0.0) + direct["direct_light"]
        group_scenes.append(sc)
        group_meshes.append(me)
        emissions.append(np.asarray(e, dtype=np.float64))
        to_elements.append(f)
    patch_b = _solve_stacked(F, mesh, emissions, settings, notify, timings, channels)
    if area:                       # solved for the reflected light: B = E + R, group by group
        patch_b = patch_b + np.stack([np.broadcast_to(m.patch_emitted_radiosity, patch_b[0].shape)
                                      for m in group_meshes])
    element_b = np.empty((k, mesh.n_elements, 3))
    for g in range(k):
        eb = to_elements[g](patch_b[g])
        element_b[g] = patch_b[g][mesh.element_patch] if eb is None else eb
    sol = timings.pop("_solution")
    images = _group_images([pl.Result(group_scenes[g], group_meshes[g], F, sol, patch_b[g], {},
                                      element_radiosity=element_b[g], settings=settings,
                                      direct_irradiance=direct_h[g] if area else None)
                            for g in range(k)], settings, timings)
    needs = needs_scene(scene, settings)
    result = pl.Result(scene, mesh, F, sol, patch_b.sum(axis=0), timings,
                       image=images.sum(axis=0), element_radiosity=element_b.sum(axis=0),
                       settings=settings)
    return Basis(groups, mesh, patch_b, element_b, images, camera, settings, scene=scene,
                 scene_hash=scene_hash(scene), scene_exposure=scene.exposure,
                 needs_scene=needs, result=result, timings=timings)


def _group_images(parts, settings, timings) -> np.ndarray:
    """(k, H, W, 3) float32: each group's Result rendered through the run's camera; the
    render stages' seconds added to ``timings``."""
    from ...pipeline.runner import render_result

    images = []
    for part in parts:
        images.append(render_result(part, settings))
        for name, v in part.timings.items():
            timings[name] = timings.get(name, 0.0) + v
    return np.stack(images).astype(np.float32)


def needs_scene(scene, settings) -> bool:
    """Whether rendering another camera needs the scene (textures, a sky, gloss, or the
    direct image pass's lights and emitters), not only the mesh."""
    from ...raster.specular import has_specular

    direct = settings.render.image_pass == "direct" and settings.form_factors.method != \
        "hierarchical"
    return bool(scene.textured or scene.sky is not None or direct
                or (settings.render.specular and has_specular(scene)))


def _basis_hierarchical(prepared, groups, notify, timings) -> Basis:
    """:func:`solve_basis` by the hierarchical method: links refined with every group
    at 1, then each group's light alone on them."""
    from ...pipeline import runner as pl
    from ...meshing.leaves import leaf_mesh
    from ...rays import RayScene
    from ...refine.topology import conforming_fans
    from ...solvers.hierarchical import lights_direct, solve_on_links

    from ...pipeline.stages import Stage

    scene, settings = prepared.scene, prepared.settings
    result = pl.solve_prepared(prepared, notify, timings)
    sol = result.solution
    if sol.stopped:
        raise KeyboardInterrupt            # a partial basis would relight wrongly ever after
    camera = pl.camera_for(scene, settings.render.camera)       # framed by the run
    settings = settings.replace(camera=camera)
    result.settings = settings
    h, links = sol.hierarchy, sol.links
    leaves = h.leaves()
    mesh0, ids = leaf_mesh(h, scene, leaves)
    glass = scene.surface_transmission()
    rays = RayScene(*h.root_mesh(), transmission=None if glass is None
                    else glass[h.surface[:h.n_roots]])
    _, light_names = emitter_names(scene)
    by_name = dict(zip(light_names, scene.lights))
    k = len(groups)
    ones = np.eye(k)[:, :, None] * np.ones(3)
    so = settings.solve
    kw = {} if so.tol is None else {"tol": so.tol}
    if so.max_iterations is not None:
        kw["max_sweeps"] = max(so.max_iterations, 1)
    patch_b, element_b, fine = [], [], None
    group_scenes = [scale_emitters(scene, groups, ones[g], drop_dark=True) for g in range(k)]
    with Stage(timings, "group_solves", "solving each light group on the links: use a "
                                         "larger --epsilon"):
        for g, grp in enumerate(groups):
            emission = np.pi * group_scenes[g].surface_optics()[1]
            lights = [by_name[n] for n in grp.lights if n in by_name]
            direct = lights_direct(h, lights, rays) if lights else None
            B, _, converged = solve_on_links(h, links, emission, direct, send=sol.send, **kw)
            if not converged:
                warnings.warn(f"light group '{grp.name}': its solve on the links stopped "
                              "before converging (--max-iterations)", stacklevel=3)
            pb = np.asarray(B[ids], dtype=np.float64)
            fine, eb, _ = conforming_fans(mesh0, pb)
            patch_b.append(pb)
            element_b.append(np.asarray(eb, dtype=np.float64))
    patch_b, element_b = np.stack(patch_b), np.stack(element_b)
    images = _group_images([pl.Result(group_scenes[g], fine, links, sol, patch_b[g], {},
                                      element_radiosity=element_b[g], settings=settings,
                                      hierarchy_ids=ids)
                            for g in range(k)], settings, timings)
    needs = needs_scene(scene, settings)
    result.image = images.sum(axis=0)
    return Basis(groups, fine, patch_b, element_b, images, camera, settings, scene=scene,
                 scene_hash=scene_hash(scene), scene_exposure=scene.exposure,
                 needs_scene=needs, result=result, timings=timings)


def _solve_stacked(F, mesh, emissions, settings, notify, timings, channels=None) -> np.ndarray:
    """(k, P, 3) radiosity of each group: one solve with the groups as extra channels.

    ``channels``: with tinted glass, the three channels' matrices (each group's
    channel c solved on matrix c).

    Each group's emission is divided by its largest value first, so that the
    solvers' stopping measures (relative to the largest emission over all
    channels) hold each group to the same relative accuracy, however weak.
    """
    from ...pipeline.runner import fewer_patches_advice, warn_if_unconverged
    from ...pipeline.stages import Stage
    from ...solvers import solve

    so = settings.solve
    k, n = len(emissions), mesh.n_patches
    peak = np.array([e.max() if e.size and e.max() > 0 else 1.0 for e in emissions])
    stacked = np.concatenate([e / p for e, p in zip(emissions, peak)], axis=1)   # (P, 3k)
    rho = np.tile(np.asarray(mesh.patch_reflectance, dtype=np.float64), (1, k))
    with Stage(timings, "solve", f"in the solve: {fewer_patches_advice(mesh, settings)}"):
        notify("solve", total=None)
        if channels is None:
            sol = solve(F, rho, stacked, method=so.solver, tol=so.tol,
                        max_iterations=so.max_iterations, areas=mesh.patch_area)
        else:
            from ...solvers.channels import solve_channels
            sol = solve_channels(list(channels) * k, rho, stacked, method=so.solver,
                                 tol=so.tol, max_iterations=so.max_iterations,
                                 areas=mesh.patch_area)
    if sol.stopped:
        # Ctrl-C: a partial basis would relight wrongly ever after; nothing is kept
        raise KeyboardInterrupt
    warn_if_unconverged(sol)
    b = np.asarray(sol.radiosity, dtype=np.float64).reshape(n, k, 3).transpose(1, 0, 2)
    if not np.all(np.isfinite(b)):
        raise RadiosityError("the solve produced non-finite radiosity")
    timings["_solution"] = sol
    return b * peak[:, None, None]
