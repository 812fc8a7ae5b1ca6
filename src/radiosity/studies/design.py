"""Lighting design backwards: from target light levels to the light groups' strengths.

A relighting basis (:func:`radiosity.studies.relighting.solve_basis`) holds each light
group's radiosity at unit strength; the illuminance on every element is linear
in the strengths, so asking for light levels is the small problem of
:mod:`radiosity.studies.design_solve` in the ``G`` group strengths. Requirements
name a surface (or a material: every surface made of it) and ask for

* ``target``: its area-mean illuminance, lux (the sum of squared relative
  misses over the targets is minimised);
* ``max``: its area-mean illuminance at most this, lux (hard);
* ``uniformity``: EN 12464-1's ``U_o = E_min / E_avg`` over its elements at
  least this ratio (hard).

The answer is rendered as a relit image of the basis (no second solve), and
reported per requirement (asked, reached, the miss), per group (strength,
the power it costs) and with the constraints that hold the targets back.
Illuminance needs a scene in metres (:func:`radiosity.studies.photometry.check_metres`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from ..errors import RadiosityError
from ..pipeline.options import OptionsError

if TYPE_CHECKING:
    from .relighting import Basis
    from ..scene import Scene
    from ..pipeline.options import Settings

__all__ = ["Requirement", "DesignResult", "parse_requirement", "check_requirements",
           "design", "group_power"]

_KINDS = ("target", "max", "uniformity")
_REQ = re.compile(r"^\s*([^=]+?)\s*=\s*([^=]+?)\s*$")


@dataclass(frozen=True)
class Requirement:
    """One thing asked of a surface's illuminance.

    Parameters
    ----------
    kind : {"target", "max", "uniformity"}
    surface : str
        A surface name, or a material name (every surface made of it).
    value : float
        Lux for ``target`` (> 0) and ``max`` (>= 0); a ratio in (0, 1] for
        ``uniformity``.
    """

    kind: str
    surface: str
    value: float

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise OptionsError(f"requirement kind must be one of {', '.join(_KINDS)}, "
                               f"got {self.kind!r}")
        if not isinstance(self.surface, str) or not self.surface.strip():
            raise OptionsError(f"--{self.kind}: a surface or material name is needed")
        try:
            v = float(self.value)
        except (TypeError, ValueError):
            v = math.nan
        ok = {"target": v > 0, "max": v >= 0, "uniformity": 0 < v <= 1}[self.kind]
        if not (math.isfinite(v) and ok):
            want = {"target": "a number of lux > 0", "max": "a number of lux >= 0",
                    "uniformity": "a ratio in (0, 1]"}[self.kind]
            raise OptionsError(f"--{self.kind} {self.surface}: {want}, got {self.value!r}")
        object.__setattr__(self, "value", v)

    @property
    def label(self) -> str:
        unit = "" if self.kind == "uniformity" else " lx"
        return f"{self.kind} {self.surface} {self.value:g}{unit}"


def parse_requirement(kind: str, text: str) -> Requirement:
    """``NAME=VALUE`` (``lx`` after a lux value is allowed) as a :class:`Requirement`."""
    m = _REQ.match(str(text))
    if not m:
        raise OptionsError(f"--{kind}: expected NAME=VALUE, got {text!r}")
    name, value = m.group(1), m.group(2)
    if kind != "uniformity" and value.lower().endswith("lx"):
        value = value[:-2].strip()
    try:
        v = float(value)
    except ValueError:
        raise OptionsError(f"--{kind} {name}: expected a number, got {m.group(2)!r}") from None
    return Requirement(kind, name, v)


def check_requirements(requirements: Iterable[Requirement]) -> list[Requirement]:
    """The requirements as a list: at least one target, no surface asked twice the same way."""
    reqs = list(requirements)
    for r in reqs:
        if not isinstance(r, Requirement):
            raise OptionsError(f"requirements must be Requirement objects, got {type(r).__name__}")
    if not any(r.kind == "target" for r in reqs):
        raise OptionsError("a design needs at least one --target NAME=LUX")
    seen = set()
    for r in reqs:
        if (r.kind, r.surface) in seen:
            raise OptionsError(f"--{r.kind} {r.surface} is given twice")
        seen.add((r.kind, r.surface))
    return reqs


def _elements_of(mesh, name: str) -> tuple[np.ndarray, bool]:
    """Element indices a requirement on ``name`` is about, and whether only the top.

    The elements of the surfaces named ``name`` or made of material ``name``;
    where some of them face up (within 25 degrees of +y, the work plane's test)
    only those: a requirement on a desk or a floor is on its working face, not
    on its legs and underside; one on walls is on all of them.
    """
    from .photometry import FLOOR_COS, UP

    hit = [k for k, (s, m) in enumerate(zip(mesh.surface_names, mesh.surface_materials))
           if s == name or m == name]
    idx = np.nonzero(np.isin(mesh.element_surface, hit))[0]
    up = mesh.element_normal[idx] @ UP >= FLOOR_COS
    if np.any(up) and not np.all(up):
        return idx[up], True
    return idx, False


def _resolve(mesh, reqs: list[Requirement]) -> tuple[dict[str, np.ndarray], set]:
    out, tops, missing = {}, set(), []
    for r in reqs:
        if r.surface in out:
            continue
        idx, top = _elements_of(mesh, r.surface)
        if len(idx) == 0:
            missing.append(r.surface)
        out[r.surface] = idx
        if top:
            tops.add(r.surface)
    _refuse_missing(missing, set(mesh.surface_names) | set(mesh.surface_materials))
    return out, tops


def _refuse_missing(missing, names) -> None:
    """One OptionsError line naming the requirements' unknown names and the known ones."""
    if missing:
        raise OptionsError(f"no surface or material named {', '.join(map(repr, missing))} "
                           f"(the scene has: {', '.join(sorted(names))})")


def group_power(basis: "Basis", scene: "Scene") -> np.ndarray:
    """(G, 3) radiant power of each group at unit strength, W (scene in metres).

    Emissive surfaces: ``pi L A`` summed over their elements (emission maps
    included); point and spot lights: :func:`radiosity.lights.light_power`; a
    sun or sky has no finite power (NaN).
    """
    from ..lights import light_power
    from .relighting import emitter_names

    mesh = basis.get_mesh()
    emitted = np.pi * np.asarray(mesh.element_emitted_radiance, dtype=np.float64) \
        * np.asarray(mesh.element_area, dtype=np.float64)[:, None]
    mat_of = np.asarray(mesh.surface_materials, dtype=object)[mesh.element_surface]
    _, light_names = emitter_names(scene)
    lights = dict(zip(light_names, scene.lights))
    out = np.zeros((len(basis.groups), 3))
    for g, grp in enumerate(basis.groups):
        for m in grp.materials:
            out[g] += emitted[mat_of == m].sum(axis=0)
        for name in grp.lights:
            lt = lights.get(name)
            out[g] += light_power(lt) if lt is not None and hasattr(lt, "position") \
                else np.full(3, np.nan)
    return out


@dataclass
class DesignResult:
    """What :func:`design` found.

    Attributes
    ----------
    strengths : dict of str to float
        Each light group's strength (1 = as the scene gives it).
    requirements : list of Requirement
    reached : list of float
        Per requirement, its value at the strengths: lux (target, max), the
        ratio E_min / E_avg (uniformity).
    binding : list of str
        Labels of the constraints that hold the targets back.
    notes : list of str
        Requirements left out, and why (a uniformity no mix reaches).
    top_only : list of str
        Requirement names that were taken on their upward faces only.
    met : bool
        Every target within 1% and every constraint kept.
    power_w : dict of str to float
        Radiant power per group at its strength, W (summed over RGB; NaN for
        a sun or sky).
    luminous_flux_lm : dict of str to float
        The same in lumens.
    image : ndarray, (H, W, 3), float32
        The relit image of the design, radiance.
    basis : Basis
    """

    strengths: dict
    requirements: list
    reached: list
    binding: list = field(default_factory=list)
    met: bool = True
    power_w: dict = field(default_factory=dict)
    luminous_flux_lm: dict = field(default_factory=dict)
    image: np.ndarray | None = None
    basis: "Basis | None" = None
    notes: list = field(default_factory=list)
    top_only: list = field(default_factory=list)

    def report(self) -> str:
        """A plain-text table of the requirements, the groups and what binds."""
        lines = ["requirement                     asked       reached     miss"]
        for r, v in zip(self.requirements, self.reached):
            unit = "" if r.kind == "uniformity" else " lx"
            miss = (v / r.value - 1) if r.value > 0 else 0.0
            lines.append(f"{r.kind + ' ' + r.surface:30s}  {r.value:9.4g}{unit:3s} "
                         f"{v:9.4g}{unit:3s} {miss:+7.2%}")
        lines.append("group                           strength    power (W)   flux (lm)")
        for name, s in self.strengths.items():
            lines.append(f"{name:30s}  {s:9.4g}   {self.power_w[name]:9.4g}   "
                         f"{self.luminous_flux_lm[name]:9.4g}")
        if self.binding:
            lines.append("binding: " + "; ".join(self.binding))
        for n in self.notes:
            lines.append("note: " + n)
        if self.top_only:
            lines.append("on their upward faces only: " + ", ".join(self.top_only))
        if self.met:
            lines.append("all requirements met")
        elif self.binding:
            lines.append("not every requirement can be met: the closest mix above, held back "
                         "by the binding constraints")
        else:
            lines.append("not every requirement can be met: no mix of the light groups gives "
                         "these targets together (the closest, in relative terms, above)")
        return "\n".join(lines)


def _group_illuminance(basis: "Basis", scene: "Scene") -> np.ndarray:
    """(G, E) illuminance on each element from each group at unit strength, lux."""
    from .photometry import element_illuminance
    from ..pipeline.runner import Result
    from .relighting.groups import scaled_mesh, surface_scale

    mesh = basis.get_mesh()
    G = len(basis.groups)
    ones = np.eye(G)[:, :, None] * np.ones(3)
    out = np.empty((G, mesh.n_elements))
    for g in range(G):
        me = scaled_mesh(mesh, surface_scale(mesh, basis.groups, ones[g]))
        part = Result(scene, me, None, None, basis.patch_radiosity[g], {},
                      element_radiosity=basis.element_radiosity[g])
        out[g] = element_illuminance(part)
    return out


def design(scene: "Scene", requirements: Iterable[Requirement],
           settings: "Settings | None" = None,
           light_groups: Mapping[str, Iterable[str]] | None = None, *,
           basis: "Basis | None" = None, progress=None, tol: float = 0.01) -> DesignResult:
    """The non-negative light-group strengths that best meet ``requirements``.

    Parameters
    ----------
    scene : Scene
        In metres (illuminance in lux).
    requirements : iterable of Requirement
        At least one target.
    settings : Settings, optional
        As for :func:`radiosity.studies.relighting.solve_basis`.
    light_groups : mapping, optional
        As for :func:`radiosity.studies.relighting.light_groups`.
    basis : Basis, optional
        A basis solved from ``scene`` already (skips the solve).
    progress : callable, optional
    tol : float
        Relative miss under which a target counts as met.

    Returns
    -------
    DesignResult

    Raises
    ------
    OptionsError
        Bad requirements or names that match no surface, before the solve.
    PhotometryError
        The scene is not in metres.
    """
    from .photometry import check_metres, luminous
    from .relighting import relight, solve_basis
    from .design_solve import (best_uniformity, max_constraint, solve_design,
                                 uniformity_constraint)

    reqs = check_requirements(requirements)
    check_metres(scene, "lighting designs in lux")
    if basis is None:
        # names are checked against the scene before the solve
        names = {s.name for s in scene.surfaces} | {s.material for s in scene.surfaces}
        _refuse_missing(sorted({r.surface for r in reqs} - names), names)
        basis = solve_basis(scene, settings, light_groups, progress=progress)
    mesh = basis.get_mesh()
    where, tops = _resolve(mesh, reqs)
    lux = _group_illuminance(basis, basis.scene if basis.scene is not None else scene)
    area = np.asarray(mesh.element_area, dtype=np.float64)

    def mean_row(name):
        idx = where[name]
        w = area[idx] / area[idx].sum()
        return lux[:, idx] @ w

    targets = [r for r in reqs if r.kind == "target"]
    A = np.array([mean_row(r.surface) for r in targets])
    if np.any(A.max(axis=1) <= 0):
        dark = [r.surface for r, row in zip(targets, A) if row.max() <= 0]
        raise RadiosityError(f"no light group lights {', '.join(dark)}: its target cannot be met")
    cons, notes = [], []
    for r in reqs:
        if r.kind == "max":
            cons.append(max_constraint(r.label, mean_row(r.surface), r.value))
        elif r.kind == "uniformity":
            idx = where[r.surface]
            best, _ = best_uniformity(lux[:, idx].T, area[idx])
            if best < r.value * (1 - 1e-9):
                # only the dark (s = 0) would keep it: say so and design without it
                notes.append(f"{r.label}: no mix of the light groups reaches it (at most "
                             f"{best:.3g}); left out")
                continue
            cons.append(uniformity_constraint(r.label, lux[:, idx].T, area[idx], r.value))
    sol = solve_design(A, [r.value for r in targets], cons, tol=tol)
    s = sol.strengths
    reached = []
    ok = sol.met
    for r in reqs:
        idx = where[r.surface]
        e = s @ lux[:, idx]
        mean = float(e @ area[idx] / area[idx].sum())
        if r.kind == "uniformity":
            v = float(e.min() / mean) if mean > 0 else 0.0
            ok &= v >= r.value * (1 - 1e-6)
        else:
            v = mean
            if r.kind == "max":
                ok &= v <= r.value * (1 + 1e-6)
        reached.append(v)
    names = basis.names
    strengths = {n: float(x) for n, x in zip(names, s)}
    power = group_power(basis, basis.scene if basis.scene is not None else scene) * s[:, None]
    image = relight(basis, strengths)
    return DesignResult(strengths=strengths, requirements=reqs, reached=reached,
                        binding=sol.binding, met=bool(ok), notes=notes,
                        top_only=sorted(tops),
                        power_w={n: float(p.sum()) for n, p in zip(names, power)},
                        luminous_flux_lm={n: float(luminous(p)) for n, p in zip(names, power)},
                        image=image, basis=basis)
