"""Light groups: the emitters of a scene by name, strengths parsed and checked, the
scene and mesh with each group's emitters scaled."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from ...errors import ArgumentError, type_name
from ...pipeline.options import OptionsError

if TYPE_CHECKING:
    from ...meshing import Mesh
    from ...scene import Scene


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


def group_strengths(names: list[str], strengths) -> np.ndarray:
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
    from ...lights import DirectionalLight
    from ...lights.sky import Sky

    if isinstance(light, Sky):
        sun = None if light.sun is None else tuple(np.asarray(light.sun) * s)
        return dataclasses.replace(light, zenith=tuple(np.asarray(light.zenith) * s), sun=sun)
    if isinstance(light, DirectionalLight):
        return dataclasses.replace(light, irradiance=tuple(np.asarray(light.irradiance) * s))
    return dataclasses.replace(light, intensity=tuple(np.asarray(light.intensity) * s))


def scale_emitters(scene: "Scene", groups: list[LightGroup], s: np.ndarray, drop_dark: bool) -> "Scene":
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
    s = group_strengths([g.name for g in groups], strengths)
    return scale_emitters(scene, groups, s, drop_dark=False)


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
