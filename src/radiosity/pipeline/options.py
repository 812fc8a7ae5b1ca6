"""What a run can be told, one frozen group per stage, checked when it is built.

A :class:`Settings` is made of five groups, in the order the stages run:

- ``settings.mesh`` (:class:`MeshOptions`): max_edge, patches, element_split,
  discontinuities, two_sided;
- ``settings.form_factors`` (:class:`FormFactorOptions`): method, resolution,
  reciprocity, matrix_free, cluster, and for ``method="hierarchical"`` epsilon,
  min_area, link_rays, passes, max_links;
- ``settings.solve`` (:class:`SolveOptions`): solver, tol, max_iterations;
- ``settings.refine`` (:class:`RefineOptions`): adaptive, threshold,
  max_elements;
- ``settings.render`` (:class:`RenderOptions`): interpolation,
  crease_angle_deg, spp, camera, specular, seed, exposure, tonemap,
  progress_frames, frames_every, ambient.

Every field is checked when its group is built, every group when the Settings
is built, so a bad value is refused before any scene is read or meshed, with
one line that names the option and what it may be (:class:`OptionsError`, a
:class:`~radiosity.errors.RadiosityError`); all the problems of one Settings
are reported together. Aliases are made canonical (``solver="shooting"`` is
stored as ``"progressive"``), so later stages compare canonical names only.
An unknown keyword is refused with its name, as pbrt's ``ReportUnused`` does.

The names each stage accepts come from that stage's own registry
(:data:`radiosity.formfactors.METHODS`, :data:`radiosity.solvers.METHODS`,
:data:`radiosity.shading.INTERPOLATIONS`, :data:`radiosity.raster.TONEMAPS`);
the ``Literal`` types below spell the same names for type checkers and the
command line, and a test keeps the two equal. The registries are imported
when the first group is checked, so importing this module stays cheap.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from ..errors import RadiosityError
from ..raster import MAX_EXPOSURE

if TYPE_CHECKING:
    from ..scene import Camera

__all__ = ["Settings", "MeshOptions", "FormFactorOptions", "SolveOptions", "RefineOptions",
           "RenderOptions", "OptionsError", "UnknownOptionError", "camera_problems",
           "FormFactorMethod", "Reciprocity", "SolverName", "SolverAlias", "Adaptive",
           "Interpolation", "Tonemap", "MAX_EXPOSURE", "parse_two_sided"]

FormFactorMethod = Literal["hemicube", "raycast", "exact", "hierarchical"]
Reciprocity = Literal["average", "upper"]
SolverName = Literal["progressive", "gauss-seidel", "jacobi", "direct"]
#: Other spellings :func:`radiosity.solvers.solve` takes, made canonical here.
SolverAlias = Literal["shooting", "gs", "gauss_seidel", "gaussseidel"]
Adaptive = Literal["h", "r"]
Interpolation = Literal["flat", "gouraud", "cubic"]
Tonemap = Literal["clamp", "reinhard", "aces"]
ImagePass = Literal["direct", "mesh"]

#: Most shadow rays per candidate link, and most refinement passes (hierarchical).
MAX_LINK_RAYS = 64
MAX_PASSES = 20


class OptionsError(RadiosityError, ValueError):
    """One or more option values that cannot work; ``problems`` lists each one.

    The message is the problems joined by ``"; "``, one line. The command line
    reports it as a usage error (exit status 2).
    """

    def __init__(self, problems):
        self.problems = tuple([problems] if isinstance(problems, str) else problems)
        super().__init__("; ".join(self.problems))


class UnknownOptionError(OptionsError, TypeError):
    """A keyword no stage knows (a TypeError too, as for any unexpected keyword)."""


# --------------------------------------------------------------------------- registries
# The stages' own lists, imported when first needed (they load numba).

def form_factor_methods() -> tuple[str, ...]:
    """Form factor methods, from :data:`radiosity.formfactors.METHODS`."""
    from ..formfactors import METHODS
    return tuple(METHODS)


def reciprocity_modes() -> tuple[str, ...]:
    """Modes of :func:`radiosity.formfactors.reciprocity.make_reciprocal`.

    That module has no registry of its own; the names are the Literal's.
    """
    return get_args(Reciprocity)


def solver_methods() -> tuple[str, ...]:
    """Solver methods, from :data:`radiosity.solvers.METHODS`."""
    from ..solvers import METHODS
    return tuple(METHODS)


def solver_aliases() -> dict[str, str]:
    """Alias -> canonical solver name, as :func:`radiosity.solvers.solve` resolves them."""
    from .. import solvers
    return dict(solvers.ALIASES)


def interpolations() -> tuple[str, ...]:
    """Interpolation modes, the keys of :data:`radiosity.shading.INTERPOLATIONS`."""
    from ..shading import INTERPOLATIONS
    return tuple(INTERPOLATIONS)


def tonemaps() -> tuple[str, ...]:
    """Tone curves, the keys of :data:`radiosity.raster.tonemap.TONEMAPS`."""
    from ..raster.tonemap import TONEMAPS
    return tuple(TONEMAPS)


def max_spp() -> int:
    """Most samples per pixel the rasterizer takes."""
    from ..raster.rasterize import MAX_SPP
    return int(MAX_SPP)


# --------------------------------------------------------------------------- checks

def _not_one_of(option, value, allowed, aliases=()) -> str:
    also = f" (or an alias: {', '.join(aliases)})" if aliases else ""
    return f"{option} must be one of {', '.join(allowed)}{also}, got {value!r}"


def _is_int(value) -> bool:
    if isinstance(value, bool):
        return False
    try:
        return int(value) == value
    except (TypeError, ValueError, OverflowError):
        return False


def _is_number(value) -> bool:
    if isinstance(value, bool):
        return False
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        return False


class _Checker:
    """Collects the problems of one group and writes back normalised values."""

    def __init__(self, obj):
        self.obj, self.problems = obj, []

    def set(self, name, value):
        object.__setattr__(self.obj, name, value)

    def choice(self, name, allowed, *, optional=False, aliases=None):
        value = getattr(self.obj, name)
        if value is None and optional:
            return
        key = value.lower().strip() if isinstance(value, str) else value
        key = (aliases or {}).get(key, key)
        if key in allowed:
            self.set(name, key)
        else:
            allowed = (*allowed, "None") if optional else allowed
            self.problems.append(_not_one_of(name, value, allowed, tuple(aliases or ())))

    def integer(self, name, low, high=None, *, optional=False):
        value = getattr(self.obj, name)
        if value is None and optional:
            return
        if _is_int(value) and value >= low and (high is None or value <= high):
            self.set(name, int(value))
            return
        bound = f"in {low}..{high}" if high is not None else f">= {low}"
        none = " or None" if optional else ""
        self.problems.append(f"{name} must be a whole number {bound}{none}, got {value!r}")

    def number(self, name, low=None, high=None, *, optional=False, what=""):
        value = getattr(self.obj, name)
        if value is None and optional:
            return
        ok = False
        if not isinstance(value, bool):
            try:
                x = float(value)
            except (TypeError, ValueError):
                x = math.nan
            ok = (math.isfinite(x) and (low is None or x >= low)
                  and (high is None or x <= high))
        if ok:
            self.set(name, x)
            return
        if low is not None and high is not None:
            bound = f" in [{low:g}, {high:g}]"
        elif low is not None:
            bound = f" >= {low:g}"
        else:
            bound = ""
        none = " or None" if optional else ""
        self.problems.append(f"{name} must be a finite number{what}{bound}{none}, got {value!r}")

    def positive(self, name, high=None):
        """A finite number > 0 (and <= ``high`` if given)."""
        value = getattr(self.obj, name)
        x = math.nan
        if not isinstance(value, bool):
            try:
                x = float(value)
            except (TypeError, ValueError, OverflowError):
                pass
        if math.isfinite(x) and x > 0 and (high is None or x <= high):
            self.set(name, x)
            return
        bound = f" in (0, {high:g}]" if high is not None else " > 0"
        self.problems.append(f"{name} must be a finite number{bound}, got {value!r}")

    def flag(self, name):
        value = getattr(self.obj, name)
        if isinstance(value, bool) or (type(value).__module__ == "numpy"
                                       and type(value).__name__ in ("bool", "bool_")):
            self.set(name, bool(value))
        else:
            self.problems.append(f"{name} must be True or False, got {value!r}")

    def call(self, check, value, *more, label):
        """Run a stage's own ``check_*(value, *more)``, keeping its message."""
        try:
            check(value, *more)
        except RadiosityError as e:
            self.problems.append(str(e))
        except (TypeError, ValueError, OverflowError):
            self.problems.append(f"{label} must be a whole number, got {value!r}")


class _Options:
    """Base of the option groups: validate and normalise every field when built."""

    def __post_init__(self):
        c = _Checker(self)
        self._check(c)
        if c.problems:
            raise OptionsError(c.problems)

    def _check(self, c: _Checker) -> None:  # pragma: no cover - every group overrides it
        raise NotImplementedError

    def replace(self, **changes):
        """A copy with ``changes``, checked again."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class MeshOptions(_Options):
    """How the surfaces are cut into patches and elements (:mod:`radiosity.meshing`).

    Parameters
    ----------
    max_edge : float, optional
        Longest patch edge, scene units, > 0. At most one of ``max_edge`` and
        ``patches``; neither gives :data:`radiosity.meshing.DEFAULT_PATCHES`.
    patches : int, optional
        About this many patches over the whole scene, >= 1.
    element_split : int, default 1
        Each patch is cut into ``element_split**2`` elements (>= 1) for shading.
    discontinuities : bool or None, default None
        A-priori mesh lines at contacts and shadow boundaries. None: on for a
        scene lit by point, spot or sun lights (their shadows are sharp) when
        the event search is small
        (:func:`radiosity.meshing.shadows.auto_discontinuities`), off otherwise.
    two_sided : None, bool, str or sequence of str, default None
        Which surfaces are lit on both sides (each side its own patches and
        radiosity, :func:`radiosity.scene.expand_two_sided`). None: those the
        file marks (glTF ``doubleSided``); True (or ``"all"``): every
        surface; False (or ``"none"``): none, whatever the file says; material
        names (a sequence, or one string of comma-separated names): those the
        file marks and every surface of those materials. Stored as None, a
        bool or a tuple of names; the names are checked against the scene
        when it is solved.
    """

    max_edge: float | None = None
    patches: int | None = None
    element_split: int = 1
    discontinuities: bool | None = None
    two_sided: bool | tuple[str, ...] | None = None

    def _check(self, c):
        from ..meshing import check_element_split, check_mesh_size

        kinds_ok = True
        if self.patches is not None and not _is_int(self.patches):
            c.problems.append(f"patches must be a whole number >= 1 or None, got {self.patches!r}")
            kinds_ok = False
        if self.max_edge is not None and not _is_number(self.max_edge):
            c.problems.append(f"max_edge must be a positive number or None, got {self.max_edge!r}")
            kinds_ok = False
        if kinds_ok:
            c.call(check_mesh_size, self.max_edge, self.patches, label="max_edge")
            if self.patches is not None:
                c.set("patches", int(self.patches))
            if self.max_edge is not None:
                c.set("max_edge", float(self.max_edge))
        c.call(check_element_split, self.element_split, label="element_split")
        if _is_int(self.element_split):
            c.set("element_split", int(self.element_split))
        if self.discontinuities is not None:
            c.flag("discontinuities")
        try:
            c.set("two_sided", parse_two_sided(self.two_sided))
        except OptionsError as e:
            c.problems.extend(e.problems)


def parse_two_sided(value) -> bool | tuple[str, ...] | None:
    """``MeshOptions.two_sided`` made canonical: None, a bool, or a tuple of material names.

    Takes None, a bool, ``"all"`` (True), ``"none"`` (False), a string of
    comma-separated material names, or a sequence of names; refuses
    anything else, and an empty name, with :class:`OptionsError`.
    """
    if value is None or isinstance(value, bool):
        return value
    if type(value).__module__ == "numpy" and type(value).__name__ in ("bool", "bool_"):
        return bool(value)
    if isinstance(value, str):
        key = value.strip().lower()
        if key in ("all", "none"):
            return key == "all"
        names = [n.strip() for n in value.split(",")]
    elif isinstance(value, (list, tuple, set, frozenset)):
        names = list(value)
        if not all(isinstance(n, str) for n in names):
            raise OptionsError(f"two_sided material names must be strings, got {value!r}")
        names = [n.strip() for n in names]
    else:
        raise OptionsError(f"two_sided must be None, True, False, 'all', 'none' or material "
                           f"names, got {value!r}")
    if not names or not all(names):
        raise OptionsError(f"two_sided: an empty material name in {value!r} (give 'all', "
                           "'none' or comma-separated material names)")
    return tuple(dict.fromkeys(names))


#: Most local worker processes ``cluster=N`` starts.
MAX_LOCAL_WORKERS = 512
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
                      r":(\d{1,5})$|^inproc://\S+$")


def cluster_problem(value) -> str | None:
    """What is wrong with a ``cluster`` value (None: nothing), without importing Dask.

    Accepted: None, a whole number of local workers in 1..MAX_LOCAL_WORKERS, a
    scheduler address ``[tcp://]HOST:PORT``, a ``distributed.Client``, or a
    cluster object (anything with a ``scheduler_address``).
    """
    if value is None:
        return None
    what = ("cluster must be a number of local workers (1..%d), a scheduler address like "
            "tcp://HOST:PORT, or a dask.distributed Client" % MAX_LOCAL_WORKERS)
    if isinstance(value, (bool, float)):
        return f"{what}, got {value!r}"
    if _is_int(value):
        return None if 1 <= value <= MAX_LOCAL_WORKERS else f"{what}, got {value!r}"
    if isinstance(value, str):
        m = _ADDRESS.match(value.strip())
        if m and (m.group(1) is None or 0 < int(m.group(1)) < 65536):
            return None
        return f"{what}, got {value!r}"
    kind = type(value)
    if (kind.__module__.split(".")[0] == "distributed" and kind.__name__ == "Client") \
            or hasattr(value, "scheduler_address"):
        return None
    return f"{what}, got a {kind.__name__} object"


@dataclass(frozen=True)
class FormFactorOptions(_Options):
    """How the form factors are computed (:mod:`radiosity.formfactors`).

    Parameters
    ----------
    method : {"hemicube", "raycast", "exact", "hierarchical"} or None, default None
        None: chosen for the scene when it is solved
        (:func:`radiosity.pipeline.stages.choose_method`): ``"hierarchical"`` for a
        scene of more than ``AUTO_HIERARCHICAL_POLYGONS`` polygons (every one
        would be a patch of an all-pairs matrix) when no option says otherwise,
        else ``"hemicube"``.
    resolution : int, optional
        Hemicube pixels along a full face edge, even, >= 2 (hemicube and
        raycast; ``exact`` ignores it). None: :func:`radiosity.formfactors.auto_resolution`
        of the patch count, decided once the mesh is known.
    reciprocity : {None, "average", "upper"}, default None
        Make the matrix reciprocal after computing it.
    matrix_free : bool, default False
        Compute hemicube rows on demand instead of storing the matrix, O(n)
        memory: needs ``method="hemicube"`` and the progressive solver.

    The rest apply to ``method="hierarchical"`` only (hierarchical radiosity
    with clustering, :mod:`radiosity.solvers.hierarchical`; the other methods
    ignore them, and it ignores ``resolution``):

    epsilon : float, default 2e-6
        Link tolerance, > 0: a link is refined while the light it carries
        exceeds ``epsilon`` times the scene's emitted power. The default is the
        largest that keeps the Cornell box within 1% per surface and 2.5%
        image L1 of the path-traced reference (docs/hierarchical.md).
    min_area : float, default 1e-6
        Smallest element, as a fraction of the scene's total area, in (0, 1].
    link_rays : int, default 4
        Shadow rays per candidate link, 1..64.
    passes : int, default 3
        Refinement passes (refine, solve, refine ...), 1..20.
    max_links : int, optional
        Link budget, >= 1: refinement stops there (and says so). None: what
        the memory available holds (:func:`radiosity.pipeline.budget.default_max_links`).
    time_limit : float, optional
        Seconds, > 0, the refinement may take from the start of the hierarchical
        solve: when reached it stops (the candidates pending become links as they
        are), the solve runs on the links made, and a warning says so in one line.
        None: no limit.
    cluster : int or str or distributed.Client, optional
        Compute the matrix's rows on a Dask cluster (:mod:`radiosity.formfactors.distributed`,
        hemicube, raycast and exact; the same matrix bit for bit): a whole
        number N >= 1 starts a local cluster of N worker processes for the run,
        a string is the address of a running scheduler (``tcp://HOST:PORT``),
        a ``dask.distributed.Client`` (or a cluster object with a
        ``scheduler_address``) is used as it is. None: this process only, and
        Dask is not imported.
    """

    method: FormFactorMethod | None = None
    resolution: int | None = None
    reciprocity: Reciprocity | None = None
    matrix_free: bool = False
    epsilon: float = 2e-6
    min_area: float = 1e-6
    link_rays: int = 4
    passes: int = 3
    max_links: int | None = None
    time_limit: float | None = None
    cluster: object = None

    def _check(self, c):
        from ..formfactors import hemicube_resolution

        c.choice("method", form_factor_methods(), optional=True)
        if self.resolution is not None:
            c.call(hemicube_resolution, self.resolution, 1, label="resolution")
            if _is_int(self.resolution):
                c.set("resolution", int(self.resolution))
        c.choice("reciprocity", reciprocity_modes(), optional=True)
        c.flag("matrix_free")
        if self.matrix_free is True and self.method not in (None, "hemicube"):
            c.problems.append(f"matrix_free needs method 'hemicube', got {self.method!r}")
        c.positive("epsilon")
        c.positive("min_area", 1.0)
        c.integer("link_rays", 1, MAX_LINK_RAYS)
        c.integer("passes", 1, MAX_PASSES)
        c.integer("max_links", 1, optional=True)
        if self.time_limit is not None:
            c.positive("time_limit")
        problem = cluster_problem(self.cluster)
        if problem:
            c.problems.append(problem)
        elif self.cluster is not None:
            if isinstance(self.cluster, str):
                c.set("cluster", self.cluster.strip())
            elif _is_int(self.cluster):
                c.set("cluster", int(self.cluster))
            if self.method == "hierarchical":
                c.problems.append("cluster does not apply with method 'hierarchical' (its links "
                                  "are refined in this process): use hemicube, raycast or exact")
            if self.matrix_free is True:
                c.problems.append("cluster does not apply with matrix_free (rows on demand "
                                  "are computed in this process, one per shot)")
        if self.method == "hierarchical" and self.reciprocity is not None:
            c.problems.append("reciprocity does not apply with method 'hierarchical' (it "
                              "stores links, not a form factor matrix)")


@dataclass(frozen=True)
class SolveOptions(_Options):
    """How the radiosity equation is solved (:func:`radiosity.solvers.solve`).

    Parameters
    ----------
    solver : {"gauss-seidel", "progressive", "jacobi", "direct"}, default "gauss-seidel"
        Aliases (``"shooting"`` for progressive, ``"gs"`` ...) are stored as
        the canonical name.
    tol : float, optional
        Stopping tolerance, finite and >= 0, for the solver's own measure;
        None: :data:`radiosity.solvers.DEFAULT_TOL` of the solver.
    max_iterations : int, optional
        Sweeps or shots at most, >= 0; None: the solver's default.
    """

    solver: SolverName = "gauss-seidel"
    tol: float | None = None
    max_iterations: int | None = None

    def _check(self, c):
        c.choice("solver", solver_methods(), aliases=solver_aliases())
        c.number("tol", 0.0, optional=True)
        c.integer("max_iterations", 0, optional=True)


@dataclass(frozen=True)
class RefineOptions(_Options):
    """A-posteriori refinement after the solve (:mod:`radiosity.refine`).

    Parameters
    ----------
    adaptive : {None, "h", "r"}, default None
        ``"h"``: split elements where the radiosity varies and gather their
        values; ``"r"``: move the mesh lines and solve again.
    threshold : float, default 0.05
        h-refinement: relative radiosity span that splits an element, >= 0.
    max_elements : int, optional
        h-refinement element budget, >= 1 (and at least the mesh's element
        count, checked once the mesh is known); None: 6 times the elements.
    """

    adaptive: Adaptive | None = None
    threshold: float = 0.05
    max_elements: int | None = None

    def _check(self, c):
        c.choice("adaptive", get_args(Adaptive), optional=True)
        c.number("threshold", 0.0)
        c.integer("max_elements", 1, optional=True)


@dataclass(frozen=True)
class RenderOptions(_Options):
    """How the solution is shaded and drawn, and what the solve shows as it goes.

    Parameters
    ----------
    interpolation : {"gouraud", "flat", "cubic"}, default "gouraud"
        Radiance across an element: constant, linear from vertex averages,
        or C1 cubic (Clough-Tocher).
    crease_angle_deg : float, default 30
        Degrees, in [0, 180]: elements whose normals differ by more do not
        share vertex values.
    spp : int, default 64
        Samples per pixel, 1..:data:`radiosity.raster.rasterize.MAX_SPP`.
    camera : Camera, optional
        None: the scene's camera, else :func:`radiosity.pipeline.runner.default_camera`.
    specular : bool, default True
        Add the ray-traced specular pass where a material has Ks > 0.
    seed : int, default 0
        Seed of the sampled parts (glossy reflection), >= 0.
    exposure : float or "auto", optional
        Display images only. Stops, |exposure| <= :data:`MAX_EXPOSURE`;
        ``"auto"``: metered on the image
        (:func:`radiosity.raster.tonemap.auto_exposure`); None (default): the
        scene's own (:attr:`radiosity.scene.Scene.exposure`, 0 for the
        built-in scenes), else automatic.
    tonemap : {"clamp", "reinhard", "aces"}, default "clamp"
        Display images only.
    progress_frames : path, optional
        A directory: one PNG per sweep or group of shots while solving.
    frames_every : int, optional
        Progressive: shots between frame checks, >= 1; None: 1.
    ambient : bool, default False
        Show unshot energy as an ambient term in progressive frames.
    image_pass : {"direct", "mesh"}, default "direct"
        ``"direct"``: direct light computed at each pixel sample, the mesh
        carrying only the reflected light (docs/accuracy.md, "The image pass");
        ``"mesh"``: everything from the mesh, interpolated.
    direct_spp : int, default 16
        Direct pass: camera samples per pixel that compute the direct light
        (at most ``spp``; the rasterized part keeps ``spp``).
    light_samples : int, default 1
        Direct pass: shadow rays to the area lights per camera sample, >= 1.
    final_gather : int, default 0
        Direct pass: rays per pixel sample that gather the first bounce from the
        solution where they land (0: the mesh's interpolated indirect light).
    """

    interpolation: Interpolation = "gouraud"
    crease_angle_deg: float = 30.0
    spp: int = 64
    camera: Camera | None = None
    specular: bool = True
    seed: int = 0
    exposure: float | Literal["auto"] | None = None
    tonemap: Tonemap = "clamp"
    progress_frames: Path | None = None
    frames_every: int | None = None
    ambient: bool = False
    image_pass: ImagePass = "direct"
    direct_spp: int = 16
    light_samples: int = 1
    final_gather: int = 0

    def _check(self, c):
        c.choice("interpolation", interpolations())
        c.choice("image_pass", get_args(ImagePass))
        c.integer("direct_spp", 1, max_spp())
        c.integer("light_samples", 1, 4096)
        c.integer("final_gather", 0, 4096)
        c.number("crease_angle_deg", 0.0, 180.0, what=" of degrees")
        c.integer("spp", 1, max_spp())
        if self.camera is not None:
            from ..scene import Camera
            if not isinstance(self.camera, Camera):
                c.problems.append(f"camera must be a radiosity.Camera or None, "
                                  f"got {type(self.camera).__name__}")
            else:
                c.problems.extend(camera_problems(self.camera.position, self.camera.look_at,
                                                  self.camera.up, self.camera.fov,
                                                  self.camera.width, self.camera.height))
        c.flag("specular")
        c.integer("seed", 0)
        if isinstance(self.exposure, str) and self.exposure.strip().lower() == "auto":
            c.set("exposure", "auto")
        else:
            before = len(c.problems)
            c.number("exposure", -MAX_EXPOSURE, MAX_EXPOSURE, optional=True, what=" of stops")
            if len(c.problems) > before:
                c.problems[-1] = c.problems[-1].replace(" or None,", ", 'auto' or None,")
        c.choice("tonemap", tonemaps())
        if self.progress_frames is not None:
            if isinstance(self.progress_frames, (str, os.PathLike)) and str(self.progress_frames):
                c.set("progress_frames", Path(self.progress_frames))
            else:
                c.problems.append(f"progress_frames must be a directory path or None, "
                                  f"got {self.progress_frames!r}")
        c.integer("frames_every", 1, optional=True)
        c.flag("ambient")


def camera_problems(position=None, look_at=None, up=None, fov=None, width=None,
                    height=None) -> list[str]:
    """What is wrong with a camera, or with the parts of one that are given.

    Checks each given part (three finite numbers; an up vector that is not
    zero; ``fov`` in (0, 180) degrees; width and height >= 1) and, where
    they are given together, that position and look-at differ and that up
    is not parallel to the view direction. Returns one line per problem.
    """
    out, vec = [], {}
    for name, v in (("position", position), ("look_at", look_at), ("up", up)):
        if v is None:
            continue
        try:
            t = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            t = ()
        if len(t) != 3 or not all(math.isfinite(x) for x in t):
            out.append(f"camera {name} must be three finite numbers, got {v!r}")
        else:
            vec[name] = t
    if "up" in vec and not any(vec["up"]):
        out.append("camera up vector must not be zero")
    if fov is not None and not (_is_number(fov) and 0 < float(fov) < 180):
        out.append(f"camera field of view must lie in (0, 180) degrees, got {fov!r}")
    for name, v in (("width", width), ("height", height)):
        if v is not None and not (_is_int(v) and v >= 1):
            out.append(f"image {name} must be a whole number >= 1, got {v!r}")
    if "position" in vec and "look_at" in vec:
        f = tuple(b - a for a, b in zip(vec["position"], vec["look_at"]))
        if not any(f):
            out.append("camera position and look-at point coincide")
        elif "up" in vec and any(vec["up"]):
            u = vec["up"]
            cross = (f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2],
                     f[0] * u[1] - f[1] * u[0])
            if math.hypot(*cross) <= 1e-12 * math.hypot(*f) * math.hypot(*u):
                out.append("camera up vector is parallel to the view direction")
    return out


# --------------------------------------------------------------------------- Settings

_GROUPS = {"mesh": MeshOptions, "form_factors": FormFactorOptions, "solve": SolveOptions,
           "refine": RefineOptions, "render": RenderOptions}
_FIELD_GROUP = {f.name: g for g, cls in _GROUPS.items() for f in fields(cls)}
assert len(_FIELD_GROUP) == sum(len(fields(c)) for c in _GROUPS.values()), "field names clash"


@dataclass(frozen=True, init=False)
class Settings:
    """Everything a run can be told; the defaults give an accurate Cornell box.

    Built from flat keywords, the names of the groups' fields, or from whole
    groups (or both: a keyword overrides its group's field)::

        Settings(patches=3000, solver="progressive")
        Settings(mesh=MeshOptions(patches=3000), tol=1e-5)

    and read by group: ``settings.mesh.patches``, ``settings.solve.solver``.
    Frozen: :meth:`replace` gives a changed, re-checked copy.

    Parameters
    ----------
    mesh : MeshOptions, optional
        ``max_edge``, ``patches``, ``element_split``, ``discontinuities``,
        ``two_sided``.
    form_factors : FormFactorOptions, optional
        ``method``, ``resolution``, ``reciprocity``, ``matrix_free``,
        ``cluster``; hierarchical: ``epsilon``, ``min_area``, ``link_rays``, ``passes``,
        ``max_links``.
    solve : SolveOptions, optional
        ``solver``, ``tol``, ``max_iterations``.
    refine : RefineOptions, optional
        ``adaptive``, ``threshold``, ``max_elements``.
    render : RenderOptions, optional
        ``interpolation``, ``crease_angle_deg``, ``spp``, ``camera``,
        ``specular``, ``seed``, ``exposure``, ``tonemap``,
        ``progress_frames``, ``frames_every``, ``ambient``.
    **options
        Any of the fields above by name; see each group for its meaning,
        unit and allowed values.

    Raises
    ------
    UnknownOptionError
        A keyword that names no field (also a TypeError).
    OptionsError
        Every value that is out of its set or range, and every combination
        that cannot run (``matrix_free`` without the progressive solver,
        ``adaptive="r"`` with ``discontinuities``, ``method="hierarchical"``
        with ``adaptive``, ``discontinuities`` or ``reciprocity``), all in one
        message.
    """

    mesh: MeshOptions
    form_factors: FormFactorOptions
    solve: SolveOptions
    refine: RefineOptions
    render: RenderOptions

    def __init__(self, *, mesh: MeshOptions | None = None,
                 form_factors: FormFactorOptions | None = None,
                 solve: SolveOptions | None = None, refine: RefineOptions | None = None,
                 render: RenderOptions | None = None, **options):
        unknown = [k for k in options if k not in _FIELD_GROUP]
        if unknown:
            raise UnknownOptionError([_unknown(k) for k in unknown])
        given = {"mesh": mesh, "form_factors": form_factors, "solve": solve,
                 "refine": refine, "render": render}
        problems, built = [], {}
        for group, cls in _GROUPS.items():
            flat = {k: v for k, v in options.items() if _FIELD_GROUP[k] == group}
            base = given[group]
            if base is not None and not isinstance(base, cls):
                problems.append(f"{group} must be a {cls.__name__}, got {type(base).__name__}")
                continue
            try:
                built[group] = dataclasses.replace(base, **flat) if base is not None \
                    else cls(**flat)
            except OptionsError as e:
                problems.extend(e.problems)
        problems.extend(_combination_problems(built))
        if problems:
            raise OptionsError(problems)
        for group, value in built.items():
            object.__setattr__(self, group, value)

    def replace(self, **changes) -> Settings:
        """A copy with ``changes`` (flat fields or whole groups), checked again."""
        kw = {g: getattr(self, g) for g in _GROUPS}
        kw.update(changes)
        return Settings(**kw)


def _unknown(name: str) -> str:
    close = difflib.get_close_matches(name, list(_FIELD_GROUP) + list(_GROUPS), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown option {name!r}{hint}; the options are the fields of " \
           f"{', '.join(c.__name__ for c in _GROUPS.values())}"


def _combination_problems(g: dict) -> list[str]:
    out = []
    ff, sv, mesh, refine = (g.get(k) for k in ("form_factors", "solve", "mesh", "refine"))
    if ff is not None and sv is not None and ff.matrix_free and sv.solver != "progressive":
        out.append(f"matrix_free needs solver 'progressive' (or 'shooting'), got {sv.solver!r}")
    if ff is not None and ff.method == "hierarchical":
        # the hierarchy refines itself: a-posteriori refinement and a-priori lines do not apply
        if refine is not None and refine.adaptive is not None:
            out.append(f"adaptive {refine.adaptive!r} does not apply with method "
                       "'hierarchical' (it refines its own elements: use epsilon and min_area)")
        if mesh is not None and mesh.discontinuities:
            out.append("discontinuities do not apply with method 'hierarchical' (its elements "
                       "are refined by the light, not meshed beforehand)")
    if refine is not None and mesh is not None and refine.adaptive == "r" and mesh.discontinuities:
        # r-refinement re-grids the surfaces uniformly and would drop the lines
        out.append("adaptive 'r' re-grids the surfaces and would drop the discontinuity "
                   "lines: use adaptive 'h' with discontinuities")
    return out

