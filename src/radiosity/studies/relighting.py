"""Light groups and relighting: solve once per group, mix any strengths afterwards.

The radiosity equation ``B = E + R F B`` is linear in the emission ``E``, and
so is everything after it (the lights' direct irradiance, the element
radiosity, the shaded image, the sky seen past the surfaces, the specular
view pass). The emitters of a scene -- emissive materials, punctual lights
and the sky -- are put in named *groups* (by default one per emitting material
and one per light); :func:`solve_basis` solves the radiosity of every element
for each group at unit strength (strength 1 = as the scene gives it), on one
set of form factors, in one solve with the groups stacked as extra channels
(``(P, 3k)`` emission, the reflectance tiled), and renders one image per
group. :func:`relight` then gives the image of any mix -- a strength per
group, a scalar or an RGB colour -- as the weighted sum of the group images
(the same camera), or by rendering the mixed element radiosity (another
camera); no form factor is touched. :func:`save_basis` and :func:`load_basis`
keep a basis in an open ``.npz`` file (docs/relight.md describes the format);
:func:`export_basis` writes a glTF carrying each group's radiance as a vertex
attribute, which the viewer mixes with a slider per group.

The hierarchical solve refines its links by the light, so its basis refines
them once (every group at strength 1) and solves each group alone on them.
Adaptive refinement refines the mesh by the solution, which is not linear in
the strengths: it is refused (OptionsError) rather than mixed approximately.

This module imports only numpy at load time; the solve and rendering stages
come in when a function needs them, so relighting a saved basis with the
camera it was solved for loads no compiled kernel.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from .. import __version__
from ..errors import ArgumentError, RadiosityError, type_name
from ..pipeline.options import OptionsError

if TYPE_CHECKING:
    from ..meshing import Mesh
    from ..pipeline.runner import Result
    from ..pipeline.options import Settings
    from ..scene import Camera, Scene

__all__ = ["LightGroup", "Basis", "light_groups", "scaled_scene", "solve_basis", "relight",
           "save_basis", "load_basis", "export_basis", "check_basis_settings", "read_header",
           "scene_hash", "emitter_names", "display_stops", "parse_strength", "parse_group",
           "FORMAT", "FORMAT_VERSION"]

#: The ``format`` field of a saved basis's header, and its version; a file of
#: another format or version (or written by another program version) is refused.
FORMAT = "radiosity-basis"
FORMAT_VERSION = 1

#: A group name: anything without '=' or ',' (emissive materials' names may hold spaces),
#: not blank at either end.
_NAME = re.compile(r"[^\s=,](?:[^=,]*[^\s=,])?")


@dataclass(frozen=True)
class LightGroup:
    """A named set of emitters whose strengths are changed together.

    Attributes
    ----------
    name : str
    materials : tuple of str
        Emissive materials of the group (every surface made of one emits with it).
    lights : tuple of str
        Names (:func:`emitter_names`) of the scene's lights in the group, the
        sky among them.
    """

    name: str
    materials: tuple[str, ...] = ()
    lights: tuple[str, ...] = ()

    @property
    def members(self) -> tuple[str, ...]:
        return self.materials + self.lights


def emitter_names(scene: "Scene") -> tuple[list[str], list[str]]:
    """The emissive materials any surface uses, and a unique name for each light.

    A light is named by its ``name`` (``"point"``, ``"spot"``, ``"sun"``,
    ``"sky"`` by default); a name already taken (by a material or an earlier
    light) gets ``_2``, ``_3``, ... appended. Lights are listed in the order of
    ``scene.lights``.
    """
    used = {s.material for s in scene.surfaces}
    materials = [name for name, m in scene.materials.items()
                 if name in used and (m.is_emitter or m.emission_map is not None
                                      and np.any(m.emission_map > 0))]
    taken = set(materials)
    lights = []
    for light in scene.lights:
        base = str(light.name)
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        lights.append(name)
    return materials, lights


def light_groups(scene: "Scene", groups: Mapping[str, Iterable[str]] | None = None
                 ) -> list[LightGroup]:
    """The scene's light groups: those asked for, then one per remaining emitter.

    Parameters
    ----------
    scene : Scene
    groups : mapping of str to iterable of str, optional
        Group name -> the emitters in it: emissive material names and light
        names (:func:`emitter_names`). An emitter named in no group is a group
        of its own, of its own name.

    Returns
    -------
    list of LightGroup
        The given groups in their order, then the others in the scene's order.

    Raises
    ------
    OptionsError
        A group naming no emitter of the scene, an emitter in two groups, a
        group name that is also the name of an ungrouped emitter, an empty
        group, or a scene without emitters.
    """
    materials, lights = emitter_names(scene)
    known = materials + lights
    if not known:
        raise OptionsError("the scene has no emitter (no emissive material, light or sky): "
                           "there is nothing to relight")
    groups = {} if groups is None else groups
    if not isinstance(groups, Mapping):
        raise ArgumentError(f"light_groups must be a mapping of group name to emitter names, "
                            f"got {type_name(groups)}")
    problems, owner, out = [], {}, []
    for name, members in groups.items():
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            problems.append(f"light group name {name!r} must be non-empty, without '=' or "
                            "',' and without spaces at its ends")
            continue
        members = [members] if isinstance(members, str) else list(members)
        if not members:
            problems.append(f"light group '{name}' is empty")
        for m in members:
            if m not in known:
                problems.append(f"light group '{name}': the scene has no emitter named {m!r} "
                                f"(its emitters: {', '.join(known)})")
            elif m in owner:
                problems.append(f"emitter '{m}' is in two light groups, '{owner[m]}' and "
                                f"'{name}'")
            else:
                owner[m] = name
        out.append(LightGroup(name, tuple(m for m in materials if owner.get(m) == name),
                              tuple(m for m in lights if owner.get(m) == name)))
    for m in known:
        if m in owner:
            continue
        if m in groups:
            problems.append(f"light group '{m}' has the name of an emitter that is not in it")
            continue
        out.append(LightGroup(m, (m,) if m in materials else (), (m,) if m in lights else ()))
    if problems:
        raise OptionsError(problems)
    return out


def parse_group(text: str) -> tuple[str, list[str]]:
    """``"NAME=emitter1,emitter2"`` -> ``("NAME", ["emitter1", "emitter2"])``; OptionsError if malformed."""
    name, sep, rest = str(text).partition("=")
    members = [m.strip() for m in rest.split(",") if m.strip()]
    if not sep or not _NAME.fullmatch(name.strip()) or not members:
        raise OptionsError(f"--light-groups {text!r}: give NAME=EMITTER[,EMITTER...] (emissive "
                           "material or light names)")
    return name.strip(), members


def parse_strength(text: str) -> tuple[str, np.ndarray]:
    """``"NAME=2.5"`` or ``"NAME=r,g,b"`` -> (name, (3,) strength); OptionsError if malformed."""
    name, sep, rest = str(text).partition("=")
    if not sep or not _NAME.fullmatch(name.strip()):
        raise OptionsError(f"--set {text!r}: give GROUP=STRENGTH (a number, or r,g,b)")
    try:
        value = [float(v) for v in rest.split(",")]
    except ValueError:
        raise OptionsError(f"--set {text!r}: the strength must be a number or r,g,b") from None
    return name.strip(), _strength(value, f"--set {name.strip()}")


def _strength(value, what: str) -> np.ndarray:
    try:
        s = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise OptionsError(f"{what}: the strength must be a number or r,g,b, "
                           f"got {value!r}") from None
    if s.size == 1:
        s = np.repeat(s, 3)
    if s.size != 3:
        raise OptionsError(f"{what}: the strength must be one number or three (r,g,b), "
                           f"got {s.size}")
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise OptionsError(f"{what}: the strength must be finite and >= 0, got "
                           f"{', '.join(f'{v:g}' for v in s)}")
    return s


def _strengths(names: list[str], strengths) -> np.ndarray:
    """(k, 3) strength per group (1 for a group not given); OptionsError on a bad one."""
    if strengths is None:
        strengths = {}
    if not isinstance(strengths, Mapping):
        raise ArgumentError(f"strengths must be a mapping of group name to a number or "
                            f"(r, g, b), got {type_name(strengths)}")
    out = np.ones((len(names), 3))
    problems = []
    for name, value in strengths.items():
        if name not in names:
            problems.append(f"no light group named {name!r} (the groups: {', '.join(names)})")
            continue
        try:
            out[names.index(name)] = _strength(value, f"light group '{name}'")
        except OptionsError as e:
            problems.extend(e.problems)
    if problems:
        raise OptionsError(problems)
    return out


# --------------------------------------------------------------------------- #
# Scenes with their emitters scaled
# --------------------------------------------------------------------------- #


def _scaled_light(light, s: np.ndarray):
    from ..lights import DirectionalLight
    from ..lights.sky import Sky

    if isinstance(light, Sky):
        sun = None if light.sun is None else tuple(np.asarray(light.sun) * s)
        return dataclasses.replace(light, zenith=tuple(np.asarray(light.zenith) * s), sun=sun)
    if isinstance(light, DirectionalLight):
        return dataclasses.replace(light, irradiance=tuple(np.asarray(light.irradiance) * s))
    return dataclasses.replace(light, intensity=tuple(np.asarray(light.intensity) * s))


def _scale(scene: "Scene", groups: list[LightGroup], s: np.ndarray, drop_dark: bool) -> "Scene":
    """``scene`` with each group's emitters times its (3,) strength in ``s`` (k, 3).

    ``drop_dark``: lights of strength 0 are left out rather than kept at 0.
    """
    _, light_names = emitter_names(scene)
    factor = {}
    for g, row in zip(groups, s):
        for m in g.members:
            factor[m] = row
    materials = {name: dataclasses.replace(m, emission=np.asarray(m.emission) * factor[name])
                 if name in factor else m for name, m in scene.materials.items()}
    lights = []
    for name, light in zip(light_names, scene.lights):
        f = factor.get(name, np.ones(3))
        if drop_dark and not np.any(f > 0):
            continue
        lights.append(light if np.all(f == 1) else _scaled_light(light, f))
    return dataclasses.replace(scene, materials=materials, lights=tuple(lights))


def scaled_scene(scene: "Scene", strengths: Mapping, light_groups_: Mapping | None = None
                 ) -> "Scene":
    """A copy of ``scene`` with each light group's emitters scaled by its strength.

    What a fresh run of the mix would be given: emissive materials' emission,
    point and spot lights' intensity, directional lights' irradiance, and the
    sky's zenith radiance and sun, times the group's strength (a number or
    RGB). ``light_groups_`` as for :func:`light_groups`.
    """
    groups = light_groups(scene, light_groups_)
    s = _strengths([g.name for g in groups], strengths)
    return _scale(scene, groups, s, drop_dark=False)


def scaled_mesh(mesh: "Mesh", surface_scale: np.ndarray) -> "Mesh":
    """The mesh with each surface's emission times its (S, 3) factor (textured cells too)."""
    per_patch = surface_scale[mesh.patch_surface]
    return dataclasses.replace(
        mesh, emitted_radiance=mesh.emitted_radiance * surface_scale,
        patch_emission=None if mesh.patch_emission is None else mesh.patch_emission * per_patch,
        element_emission=None if mesh.element_emission is None
        else mesh.element_emission * surface_scale[mesh.element_surface])


def surface_scale(mesh: "Mesh", groups: list[LightGroup], s: np.ndarray) -> np.ndarray:
    scale = np.ones((len(mesh.surface_names), 3))
    for g, row in zip(groups, s):
        for k, material in enumerate(mesh.surface_materials):
            if material in g.materials:
                scale[k] = row
    return scale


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
            from ..pipeline.options import Settings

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
            from ..meshing import Mesh

            a = self.mesh_arrays
            self.mesh = Mesh(*(a[n] for n in _MESH_ARRAYS[:5]), list(a["surface_names"]),
                             list(a["surface_materials"]), a["reflectance"],
                             a["emitted_radiance"], **{n: a.get(n) for n in _MESH_OPTIONAL})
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
    from ..pipeline import runner as pl
    from ..pipeline import stages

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
    group_scenes, group_meshes, emissions, to_elements = [], [], [], []
    for g in range(k):
        sc = _scale(scene, groups, ones[g], drop_dark=True)
        me = scaled_mesh(mesh, surface_scale(mesh, groups, ones[g]))
        direct: dict = {}
        e, f = pl.light_emission(sc, me, direct)
        if direct:
            timings["direct_light"] = timings.get("direct_light", 0.0) + direct["direct_light"]
        group_scenes.append(sc)
        group_meshes.append(me)
        emissions.append(np.asarray(e, dtype=np.float64))
        to_elements.append(f)
    patch_b = _solve_stacked(F, mesh, emissions, settings, notify, timings, channels)
    element_b = np.empty((k, mesh.n_elements, 3))
    for g in range(k):
        eb = to_elements[g](patch_b[g])
        element_b[g] = patch_b[g][mesh.element_patch] if eb is None else eb
    sol = timings.pop("_solution")
    images = _group_images([pl.Result(group_scenes[g], group_meshes[g], F, sol, patch_b[g], {},
                                      element_radiosity=element_b[g], settings=settings)
                            for g in range(k)], settings, timings)
    needs = _needs_scene(scene, settings)
    result = pl.Result(scene, mesh, F, sol, patch_b.sum(axis=0), timings,
                       image=images.sum(axis=0), element_radiosity=element_b.sum(axis=0),
                       settings=settings)
    return Basis(groups, mesh, patch_b, element_b, images, camera, settings, scene=scene,
                 scene_hash=scene_hash(scene), scene_exposure=scene.exposure,
                 needs_scene=needs, result=result, timings=timings)


def _group_images(parts, settings, timings) -> np.ndarray:
    """(k, H, W, 3) float32: each group's Result rendered through the run's camera; the
    render stages' seconds added to ``timings``."""
    from ..pipeline.runner import render_result

    images = []
    for part in parts:
        images.append(render_result(part, settings))
        for name, v in part.timings.items():
            timings[name] = timings.get(name, 0.0) + v
    return np.stack(images).astype(np.float32)


def _needs_scene(scene, settings) -> bool:
    """Whether rendering another camera needs the scene (textures, a sky, gloss), not only the mesh."""
    from ..raster.specular import has_specular

    return bool(scene.textured or scene.sky is not None
                or (settings.render.specular and has_specular(scene)))


def _basis_hierarchical(prepared, groups, notify, timings) -> Basis:
    """:func:`solve_basis` by the hierarchical method: links refined with every group
    at 1, then each group's light alone on them."""
    from ..pipeline import runner as pl
    from ..meshing.leaves import leaf_mesh
    from ..rays import RayScene
    from ..refine.topology import conforming_fans
    from ..solvers.hierarchical import lights_direct, solve_on_links

    from ..pipeline.stages import Stage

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
    group_scenes = [_scale(scene, groups, ones[g], drop_dark=True) for g in range(k)]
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
    needs = _needs_scene(scene, settings)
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
    from ..pipeline.runner import fewer_patches_advice, warn_if_unconverged
    from ..pipeline.stages import Stage
    from ..solvers import solve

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
            from ..solvers.channels import solve_channels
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


# --------------------------------------------------------------------------- #
# Relighting
# --------------------------------------------------------------------------- #


def relight(basis: Basis, strengths: Mapping | None = None, camera: "Camera | None" = None,
            scene: "Scene | None" = None) -> np.ndarray:
    """The image of a mix of the light groups, without touching the form factors.

    Parameters
    ----------
    basis : Basis
        From :func:`solve_basis` or :func:`load_basis`.
    strengths : mapping of str to float or (3,) array_like, optional
        Group name -> strength (1: as the scene gives it; a number, or an RGB
        colour), each >= 0; a group not named keeps 1.
    camera : Camera, optional
        None (or the basis's camera): the weighted sum of the group images.
        Another camera: the mixed element radiosity rendered through it.
    scene : Scene, optional
        For a loaded basis rendered through another camera when its scene has
        textures, a sky or specular materials (``basis.needs_scene``): the
        scene it was solved from (refused unless its hash matches).

    Returns
    -------
    ndarray, (H, W, 3), float32
        Radiance per pixel, W m^-2 sr^-1 (linear).

    Raises
    ------
    OptionsError
        An unknown group, or a negative, non-finite or malformed strength.
    RadiosityError
        Another camera for a loaded basis that needs its scene, without it or
        with another scene.
    """
    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis (from solve_basis or "
                            f"load_basis), got {type_name(basis)}")
    s = _strengths(basis.names, strengths)
    if camera is None or camera == basis.camera:
        # radiance is linear in the strengths: the group images, weighted
        image = np.einsum("khwc,kc->hwc", basis.images, s.astype(np.float32))
        return np.ascontiguousarray(image, dtype=np.float32)
    from ..scene import Camera

    if not isinstance(camera, Camera):
        raise ArgumentError(f"camera must be a radiosity Camera or None, got {type_name(camera)}")
    element_b = np.einsum("kec,kc->ec", basis.element_radiosity, s)
    patch_b = np.einsum("kpc,kc->pc", basis.patch_radiosity, s)
    settings = basis.get_settings().replace(camera=camera)
    sc = basis.scene
    if sc is None and scene is not None:
        from ..scene import expand_two_sided

        sc = expand_two_sided(scene, settings.mesh.two_sided, OptionsError)
        if scene_hash(sc) != basis.scene_hash:
            raise RadiosityError("the scene given is not the one the basis was solved from "
                                 "(its geometry, materials or lights differ)")
    if sc is None:
        if basis.needs_scene:
            raise RadiosityError("rendering this basis through another camera needs its scene "
                                 "(it has textures, a sky or specular materials): pass the "
                                 "scene (--scene)")
        return _diffuse_image(basis.get_mesh(), element_b / np.pi, camera, settings)
    from ..pipeline.runner import Result, render

    mix = _scale(sc, basis.groups, s, drop_dark=True)
    mesh = basis.get_mesh()
    mesh = scaled_mesh(mesh, surface_scale(mesh, basis.groups, s))
    part = Result(mix, mesh, None, None, patch_b, {}, element_radiosity=element_b,
                  settings=settings)
    return render(part, settings=settings)


def _diffuse_image(mesh, element_radiance, camera, settings) -> np.ndarray:
    """The diffuse pass alone (an untextured scene without sky or specular materials)."""
    from ..raster import render_image
    from ..shading import shade

    ro = settings.render
    sh = shade(mesh, element_radiance, ro.interpolation, crease_angle_deg=ro.crease_angle_deg)
    return render_image(camera, sh.vertices, sh.cells, sh.vertex_values, spp=ro.spp,
                        flat_values=sh.cell_values)


# --------------------------------------------------------------------------- #
# Files
# --------------------------------------------------------------------------- #

_MESH_ARRAYS = ("vertices", "patches", "patch_surface", "elements", "element_patch",
                "reflectance", "emitted_radiance")
_MESH_OPTIONAL = ("patch_albedo", "element_albedo", "patch_emission", "element_emission")
_BASIS_ARRAYS = ("patch_radiosity", "element_radiosity", "images")


def _jsonable(x):
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    raise TypeError(f"not JSON: {type(x).__name__}")


def _settings_record(settings) -> dict:
    groups = ("mesh", "form_factors", "solve", "refine", "render")
    out = {}
    for g in groups:
        d = dataclasses.asdict(getattr(settings, g))
        out[g] = json.loads(json.dumps(d, default=_jsonable))
    return out


def _checksum(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_basis(basis: Basis, path) -> "os.PathLike":
    """Write ``basis`` to ``path`` (``.npz``), atomically; docs/relight.md gives the format.

    Plain numpy arrays (no pickled objects) and a ``header`` array of UTF-8
    JSON: format and version, program version, the groups, the settings, the
    camera, the scene's hash, and a SHA-256 of every array.

    Returns
    -------
    Path
        The path written.
    """
    from ..io.atomic import atomic_path, check_output_path

    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis, got {type_name(basis)}")
    path = check_output_path(path)
    if path.suffix.lower() != ".npz":
        raise RadiosityError(f"{path}: a relighting basis is written as .npz")
    m = basis.get_mesh()
    arrays = {name: np.asarray(getattr(m, name)) for name in _MESH_ARRAYS}
    for name in _MESH_OPTIONAL:
        v = getattr(m, name)
        if v is not None:
            arrays[name] = np.asarray(v)
    arrays.update(patch_radiosity=np.asarray(basis.patch_radiosity, dtype=np.float64),
                  element_radiosity=np.asarray(basis.element_radiosity, dtype=np.float64),
                  images=np.asarray(basis.images, dtype=np.float32))
    c = basis.camera
    header = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "program": "radiosity", "program_version": __version__,
        "groups": [{"name": g.name, "materials": list(g.materials), "lights": list(g.lights)}
                   for g in basis.groups],
        "surface_names": list(m.surface_names), "surface_materials": list(m.surface_materials),
        "camera": {"position": list(c.position), "look_at": list(c.look_at), "up": list(c.up),
                   "fov": c.fov, "width": c.width, "height": c.height},
        "settings": basis.settings_record if basis.settings is None
        else _settings_record(basis.settings),
        "scene": {"hash": basis.scene_hash, "exposure": basis.scene_exposure,
                  "needs_scene": basis.needs_scene},
        "arrays": {name: {"dtype": a.dtype.str, "shape": list(a.shape)}
                   for name, a in arrays.items()},
        "checksum": _checksum(arrays),
    }
    text = json.dumps(header, default=_jsonable).encode("utf-8")
    arrays["header"] = np.frombuffer(text, dtype=np.uint8)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    return path


def _refuse(path, why: str):
    raise RadiosityError(f"{path}: {why}")


def read_header(path) -> tuple[dict, dict]:
    """The header (dict) and arrays of a saved basis, checked; one RadiosityError line if not one.

    Refused: a file that is not a readable ``.npz`` of this format, another
    format version or program version (stale: solve again), or arrays that
    differ from what the header says (a damaged or changed file).
    """
    from ..io.atomic import as_path

    path = as_path(path, "result file")
    if not path.is_file():
        _refuse(path, "no such file" if not path.exists() else "not a file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except Exception as e:  # noqa: BLE001 - any unreadable file gets the same one line
        _refuse(path, f"not a radiosity result file (not a readable .npz: "
                      f"{type(e).__name__})")
    raw = arrays.pop("header", None)
    if raw is None or raw.dtype != np.uint8 or raw.ndim != 1:
        _refuse(path, "not a radiosity result file (no header)")
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        _refuse(path, "damaged radiosity result file (its header is not JSON)")
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        _refuse(path, "not a radiosity result file (another format)")
    if header.get("format_version") != FORMAT_VERSION:
        _refuse(path, f"stale result file: format version {header.get('format_version')!r}, "
                      f"this program reads version {FORMAT_VERSION}; solve the scene again "
                      "(radiosity render SCENE --save-result FILE.npz)")
    if header.get("program_version") != __version__:
        _refuse(path, f"stale result file: written by radiosity "
                      f"{header.get('program_version')!r}, this is {__version__}; solve the "
                      "scene again (radiosity render SCENE --save-result FILE.npz)")
    try:
        listed = header["arrays"]
        same = set(listed) == set(arrays) and all(
            arrays[n].dtype.str == listed[n]["dtype"] and list(arrays[n].shape) == listed[n]["shape"]
            for n in listed)
        ok = same and header["checksum"] == _checksum(arrays)
    except (KeyError, TypeError):
        ok = False
    if not ok:
        _refuse(path, "damaged or changed radiosity result file (its arrays do not match "
                      "its header's checksum)")
    return header, arrays


def load_basis(path) -> Basis:
    """Read a basis written by :func:`save_basis`; refused with one RadiosityError line if stale,
    foreign or damaged (:func:`read_header`).

    The loaded basis has no scene (``scene`` None) and no ``result``;
    :func:`relight` mixes its images, or renders its mesh through another
    camera (with the scene where ``needs_scene``).
    """
    from ..scene import Camera

    header, arrays = read_header(path)
    try:
        k = len(header["groups"])
        groups = [LightGroup(g["name"], tuple(g["materials"]), tuple(g["lights"]))
                  for g in header["groups"]]
        mesh = {n: arrays[n] for n in _MESH_ARRAYS}
        mesh.update({n: arrays[n] for n in _MESH_OPTIONAL if n in arrays},
                    surface_names=list(header["surface_names"]),
                    surface_materials=list(header["surface_materials"]))
        n_patches, n_elements = len(mesh["patches"]), len(mesh["elements"])
        camera = Camera(**{key: tuple(v) if isinstance(v, list) else v
                           for key, v in header["camera"].items()})
        record = header["settings"]
        ok = all(isinstance(record.get(g), dict) for g in ("mesh", "render"))
        shapes_ok = (arrays["patch_radiosity"].shape == (k, n_patches, 3)
                     and arrays["element_radiosity"].shape == (k, n_elements, 3)
                     and arrays["images"].shape == (k, camera.height, camera.width, 3)) and ok
        scene = header["scene"]
    except (KeyError, TypeError, ValueError, IndexError, RadiosityError):
        shapes_ok = False
    if not shapes_ok:
        _refuse(path, "damaged radiosity result file (its header and arrays disagree)")
    return Basis(groups, None, arrays["patch_radiosity"], arrays["element_radiosity"],
                 arrays["images"], camera, None, scene=None, scene_hash=scene["hash"],
                 scene_exposure=scene["exposure"], needs_scene=bool(scene["needs_scene"]),
                 mesh_arrays=mesh, settings_record=record)


#: ``asset.extras.radiosity`` field of an export with light groups; each group's
#: radiance at strength 1 is the vertex attribute ``_RADIANCE_<k>``.
GROUPS_EXTRA = "light_groups"


def export_basis(basis: Basis, path, strengths: Mapping | None = None, *,
                 interpolation: str | None = None, crease_angle_deg: float | None = None,
                 exposure: float = 0.0):
    """A lit glTF/GLB carrying each light group's radiance, for a viewer to mix live.

    The usual export (:func:`radiosity.io.gltf.write_gltf`: ``COLOR_0`` and
    ``_RADIANCE``, here of the mix at ``strengths``), plus one float VEC3
    vertex attribute ``_RADIANCE_<k>`` per group ``k``: that group's radiance
    at strength 1, W sr^-1 m^-2. ``asset.extras.radiosity.light_groups``
    lists ``{"name", "attribute", "members", "strength"}`` in order; the
    built-in viewer (``radiosity view``) gives each a slider. Vertex colours
    only (no lightmap, no albedo textures).

    Parameters
    ----------
    basis : Basis
    path : str or Path
        ``.glb`` or ``.gltf``.
    strengths : mapping, optional
        As for :func:`relight`: the mix ``COLOR_0``/``_RADIANCE`` show and
        the sliders start at.
    interpolation, crease_angle_deg : optional
        As for :func:`radiosity.export`; None: the run's.
    exposure : float
        Stops of ``COLOR_0``.

    Returns
    -------
    Path
    """
    from ..io.gltf import write_gltf
    from ..shading import shade

    if not isinstance(basis, Basis):
        raise ArgumentError(f"basis must be a radiosity relight Basis, got {type_name(basis)}")
    s = _strengths(basis.names, strengths)
    mesh = basis.get_mesh()
    interp = interpolation or basis.render_option("interpolation")
    crease = basis.render_option("crease_angle_deg") if crease_angle_deg is None \
        else crease_angle_deg
    per_group, first = [], None
    for g in range(len(basis.groups)):
        sh = shade(mesh, basis.element_radiosity[g] / np.pi, interp, crease_angle_deg=crease)
        if sh.cell_values is not None:
            sh = sh.unshared()          # glTF interpolates vertex colours
        if first is None:
            first = sh
        elif sh.vertices.shape != first.vertices.shape or not np.array_equal(sh.cells,
                                                                             first.cells):
            raise RadiosityError("glTF export of light groups: the shading mesh differs "
                                 "between groups (use --interpolation gouraud or flat)")
        per_group.append(np.asarray(sh.vertex_values, dtype=np.float64))
    mix = np.einsum("kvc,kc->vc", np.stack(per_group), s)
    attributes = {f"_RADIANCE_{g}": v for g, v in enumerate(per_group)}
    extras = {GROUPS_EXTRA: [{"name": grp.name, "attribute": f"_RADIANCE_{g}",
                              "members": list(grp.members), "strength": s[g].tolist()}
                             for g, grp in enumerate(basis.groups)]}
    return write_gltf(path, first.vertices, first.cells, mix,
                      mesh.element_surface[first.cell_element], mesh.surface_names,
                      exposure=exposure, vertex_attributes=attributes, extras=extras)


def display_stops(basis: Basis, image: np.ndarray, exposure=None, tonemap: str = "clamp"
                  ) -> tuple[float, str]:
    """Stops a PNG of a relit image is written with, as :func:`radiosity.pipeline.runner.display_exposure`."""
    from ..raster.tonemap import resolve_exposure

    if exposure is None:
        exposure = basis.render_option("exposure")
    return resolve_exposure(image, exposure, tonemap, basis.scene_exposure)

