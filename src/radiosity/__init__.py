"""radiosity: global illumination by the radiosity method.

The data flow is one way, one subpackage per stage::

    scene (io) -> mesh (meshing) -> form factors (formfactors) -> solution (solvers)
          -> refinement (refine) -> shading (shading) -> image (raster) -> files (pipeline.outputs)

on the model of :mod:`radiosity.scene` and :mod:`radiosity.lights`;
:mod:`radiosity.pipeline` wires the stages, :mod:`radiosity.studies` holds the
applications composed of them (relighting, design, thermal, photometry,
batch) and :mod:`radiosity.cli` the command line. The names below are the stable public
surface; everything is imported on first use, so ``import radiosity`` is fast.

>>> import radiosity                                        # doctest: +SKIP
>>> result = radiosity.run("cornell-box", radiosity.Settings(patches=3000))
>>> radiosity.write_image("box.png", result.image)
>>> radiosity.export(result, "box.glb", lightmap=True)

Verbs
-----
load(path_or_builtin) -> Scene
    Read an OBJ/MTL, glTF or GLB file, or a built-in scene (``"cornell-box"``,
    ``"two-rooms"``, ``"office"``, ``"office:N"`` for N rooms).
mesh(scene, ...) -> Mesh
    Patches and elements (uniform, or cut along discontinuity lines).
form_factors(mesh, method=...) -> (P, P) scipy.sparse.csr_matrix
    Hemicube, ray-cast or exact patch-to-patch form factors.
solve(F, reflectance, emission, *, method=..., tol=..., max_iterations=..., callback=...) -> Solution
    The matrix-level solver of ``B = E + R F B``.
run(scene, settings) -> Result
    The whole pipeline: mesh, form factors, solve, refine, render.
render(result, camera=..., ...) -> (H, W, 3) float32 radiance image
export(result, path, ...) -> list of Path
    Lit glTF/GLB, lightmap atlases.
write_image(path, image, ...) -> Path
    PNG (tone mapped), EXR or HDR (linear radiance).
solve_basis(scene, settings, light_groups) -> Basis
    One solve for every light group at unit strength (docs/relight.md).
relight(basis, {"group": strength}, camera=...) -> (H, W, 3) float32 radiance image
    Any mix of the groups' strengths, without touching the form factors.
save_basis(basis, path), load_basis(path) -> Basis
    The basis as an open .npz file (no pickle).
design(scene, [Requirement("target", "desk", 500), ...], settings) -> DesignResult
    The light group strengths that meet target light levels best (docs/design.md).
work_plane(result, height, ...) -> WorkPlane
    Illuminance (lux) on a grid over the floor, its average and uniformity
    (:mod:`radiosity.studies.photometry`; scenes in metres).

Types
-----
Scene, Material, Camera, PointLight, SpotLight, DirectionalLight, Mesh, Settings, Result, Solution, RadiosityError, SceneError.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> (module, attribute); the module is imported on first access
_LAZY = {
    "load": ("radiosity.io", "load_scene"),
    "mesh": ("radiosity.meshing", "mesh"),
    "form_factors": ("radiosity.formfactors", "form_factors"),
    "solve": ("radiosity.solvers", "solve"),
    "run": ("radiosity.pipeline.runner", "run"),
    "render": ("radiosity.pipeline.runner", "render"),
    "export": ("radiosity.pipeline.outputs", "export"),
    "write_image": ("radiosity.raster.image", "write_image"),
    "thermal": ("radiosity.studies.thermal", "thermal"),
    "solve_basis": ("radiosity.studies.relighting", "solve_basis"),
    "relight": ("radiosity.studies.relighting", "relight"),
    "save_basis": ("radiosity.studies.relighting", "save_basis"),
    "load_basis": ("radiosity.studies.relighting", "load_basis"),
    "work_plane": ("radiosity.studies.photometry", "work_plane"),
    "design": ("radiosity.studies.design", "design"),
    "Requirement": ("radiosity.studies.design", "Requirement"),
    "Scene": ("radiosity.scene", "Scene"),
    "Material": ("radiosity.scene", "Material"),
    "Camera": ("radiosity.scene", "Camera"),
    "PointLight": ("radiosity.lights", "PointLight"),
    "SpotLight": ("radiosity.lights", "SpotLight"),
    "DirectionalLight": ("radiosity.lights", "DirectionalLight"),
    "Sky": ("radiosity.lights.sky", "Sky"),
    "Mesh": ("radiosity.meshing", "Mesh"),
    "Settings": ("radiosity.pipeline.options", "Settings"),
    "Result": ("radiosity.pipeline.runner", "Result"),
    "Solution": ("radiosity.solvers", "Solution"),
    "RadiosityError": ("radiosity.errors", "RadiosityError"),
    "SceneError": ("radiosity.errors", "SceneError"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'radiosity' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value          # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
