"""The stages every entry point is composed of, each a function with typed inputs and outputs.

A run (:func:`radiosity.pipeline.runner.solve_scene`), a relighting basis,
the lighting design, thermal exchange, photometry, the view factors, ``info``
and batch jobs all start from :func:`prepare_scene`, so that they all see the
same scene for the same file and options: its scale and lights checked, its
two-sided surfaces expanded into back-to-back copies, its form factor method
decided. They then mesh it with :func:`solve_mesh` (a solve: discontinuity
lines where they help) or :func:`patch_mesh` (a patch matrix of the uniform
mesh: view factors, thermal exchange, ``info``'s counts).

Each stage is timed into a ``timings`` dict (seconds by stage name) by
:class:`Stage`, which also turns a MemoryError into one line naming what ran
out and what would fit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..errors import ArgumentError, RadiosityError, type_name
from ..meshing import Mesh
from ..scene import Scene, check_scale, expand_two_sided
from .budget import OutOfMemory
from .options import OptionsError, Settings

__all__ = ["Stage", "PreparedScene", "check_settings", "check_progress", "prepare_scene",
           "solve_mesh", "patch_mesh", "AUTO_HIERARCHICAL_POLYGONS", "choose_method"]


class Stage:
    """Times a stage into ``timings[name]``; a MemoryError in it becomes one line naming what ran out.

    ``advice`` is that line: what the stage was holding and what would fit.
    """

    def __init__(self, timings: dict, name: str, advice: str | None = None):
        self.timings, self.name, self.advice = timings, name, advice

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, kind, value, tb):
        self.timings[self.name] = time.perf_counter() - self.t0
        if kind is not None and issubclass(kind, MemoryError):
            raise OutOfMemory(f"out of memory {self.advice or 'in ' + self.name}") from None


def check_settings(settings: Settings | None) -> Settings:
    """``settings``, or ``Settings()`` for None; anything else is one RadiosityError line."""
    if settings is None:
        return Settings()
    if not isinstance(settings, Settings):
        raise RadiosityError(f"settings must be a radiosity Settings, got {type(settings).__name__}")
    return settings


def check_progress(progress):
    """``progress`` if callable (or None: a no-op), else the one-line ArgumentError."""
    if progress is None:
        return lambda *a, **k: None
    if not callable(progress):
        raise ArgumentError(f"progress must be a callable or None, got {type_name(progress)}")
    return progress


#: A scene of more polygons than this is solved hierarchically when the settings
#: leave the method open: each polygon would be at least one patch, and the
#: hemicube's all-pairs matrix grows as the square (10,000 patches: ~1 GB and
#: minutes here; hierarchical: 100,000 leaves in ~16 s, docs/hierarchical.md).
AUTO_HIERARCHICAL_POLYGONS = 10_000


def choose_method(scene: Scene, settings: Settings) -> Settings:
    """The settings with their form factor method decided for ``scene``.

    A method given is kept. None: ``"hierarchical"`` for a scene of more than
    :data:`AUTO_HIERARCHICAL_POLYGONS` polygons, unless an option only the
    matrix methods take is set (a patch count or edge, element splits, a
    hemicube resolution, reciprocity, matrix-free, adaptive refinement,
    discontinuity lines asked for, a cluster); else ``"hemicube"``, the
    lecture's method.
    """
    ff, mo = settings.form_factors, settings.mesh
    if ff.method is not None:
        return settings
    matrix_options = (mo.patches is not None or mo.max_edge is not None
                      or mo.element_split != 1 or mo.discontinuities is True
                      or ff.resolution is not None or ff.reciprocity is not None
                      or ff.matrix_free or settings.refine.adaptive is not None
                      or ff.cluster is not None)
    big = sum(s.n_faces for s in scene.surfaces) > AUTO_HIERARCHICAL_POLYGONS
    hierarchical = big and not matrix_options
    return settings.replace(method="hierarchical" if hierarchical else "hemicube")


@dataclass(frozen=True)
class PreparedScene:
    """A scene as every stage after loading sees it, and the settings decided for it.

    Attributes
    ----------
    scene : Scene
        Scale and lights checked; each two-sided surface followed by its back
        copy (:func:`radiosity.scene.expand_two_sided`; the loaded scene
        itself when none is two-sided).
    settings : Settings
        As given, with the form factor method decided (:func:`choose_method`).
    loaded : Scene
        The scene as loaded, before the two-sided expansion: for reports of
        the file as written (which polygons face away, for instance).
    """

    scene: Scene
    settings: Settings
    loaded: Scene


def prepare_scene(scene: Scene, settings: Settings | None = None, notify=None) -> PreparedScene:
    """The first stage of every entry point: check the scene, expand two-sided surfaces, decide the method.

    Parameters
    ----------
    scene : Scene
        As loaded or built; its units and lights are what the stages use
        (lights set after the scene was built are checked here).
    settings : Settings, optional
        Already checked when built; None: ``Settings()``. Its mesh group's
        ``two_sided`` says which surfaces get a back copy.
    notify : callable, optional
        A progress object; if it has ``plan(text)``, it is told when the
        method left open is decided to be hierarchical (a big scene).

    Raises
    ------
    ArgumentError
        ``scene`` is not a Scene.
    SceneError
        A scene too small or too large for the stages' precision, or a bad light.
    OptionsError
        ``two_sided`` names a material the scene lacks.
    """
    settings = check_settings(settings)
    if not isinstance(scene, Scene):
        raise ArgumentError(f"scene must be a radiosity Scene (from radiosity.load), "
                            f"got {type_name(scene)}")
    check_scale(scene)
    scene.check_lights()                # they may have been set after the scene was built
    # two-sided surfaces become two one-sided ones back to back, for every later stage
    expanded = expand_two_sided(scene, settings.mesh.two_sided, OptionsError)
    chosen = choose_method(expanded, settings)
    if settings.form_factors.method is None and chosen.form_factors.method == "hierarchical":
        plan = getattr(notify, "plan", None)
        if plan is not None:
            plan(f"{sum(s.n_faces for s in expanded.surfaces):,} polygons: solved hierarchically "
                 "(--method hemicube for the all-pairs matrix)")
    return PreparedScene(expanded, chosen, scene)


def solve_mesh(prepared: PreparedScene, timings: dict) -> Mesh:
    """The patches and elements a matrix solve runs on (timed as ``mesh``).

    Discontinuity lines (contacts and the lights' shadow boundaries) where
    the settings ask for them, or, left open, where
    :func:`radiosity.meshing.shadows.auto_discontinuities` finds them worth it
    (never before r-refinement, which moves the lines itself); else the
    uniform mesh of :func:`patch_mesh`.
    """
    scene, settings = prepared.scene, prepared.settings
    mo = settings.mesh
    with Stage(timings, "mesh", "meshing: use fewer patches (--patches) or a longer "
                                "--max-edge"):
        lines = mo.discontinuities
        if lines is None:
            from ..meshing.shadows import auto_discontinuities
            lines = settings.refine.adaptive != "r" and auto_discontinuities(scene)
        if lines:
            from ..meshing.discontinuity import discontinuity_mesh
            return discontinuity_mesh(scene, max_edge=mo.max_edge, patches=mo.patches,
                                      element_split=mo.element_split)
        from ..meshing import mesh_scene
        return mesh_scene(scene, max_edge=mo.max_edge, patches=mo.patches,
                          element_split=mo.element_split)


def patch_mesh(prepared: PreparedScene) -> Mesh:
    """The uniform mesh of the prepared scene at the settings' size: each side of a
    two-sided surface its own patches (view factors, thermal exchange, ``info``)."""
    from ..meshing import mesh_scene

    mo = prepared.settings.mesh
    return mesh_scene(prepared.scene, max_edge=mo.max_edge, patches=mo.patches,
                      element_split=mo.element_split)
