"""A solved result to files: lit glTF meshes, lightmap atlases (the ``export`` verb).

The one place a :class:`radiosity.pipeline.runner.Result` becomes files other than
the rendered image; the command line (``--export``, ``--lightmap``) and the
library (:func:`radiosity.export`) both call :func:`export`. It shades (the
interpolation registry of :mod:`radiosity.shading`), bakes
(:mod:`radiosity.shading.lightmap`), encodes display values
(:mod:`radiosity.raster.image`) and hands finished arrays and bytes to the
format writers of :mod:`radiosity.io`, which only serialise.

Every output is checked before anything is written (:func:`check_export`), and
each file is written atomically, so a failure leaves earlier files intact.
Radiance is L = B / pi, W sr^-1 m^-2 per channel, throughout.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .budget import OutOfMemory
from ..errors import ArgumentError, RadiosityError, type_name
from ..io.atomic import as_path, atomic_write_bytes, check_output_path
from ..io.gltf import GltfAlbedo, GltfTexture, check_export_path, write_gltf
from ..io.images import IMAGE_FORMATS, check_image_path
from .options import OptionsError, RenderOptions
from ..raster.image import display_png, write_image
from ..raster.tonemap import check_exposure

__all__ = ["export", "check_export", "check_not_sources", "same_file", "write_result_gltf", "write_lightmap_images",
           "lightmap_image_paths", "lightmap_texture", "run_stats", "hierarchical_stats",
           "write_stats", "albedo_export", "element_irradiance", "check_lightmap_quantity",
           "LIGHTMAP_FORMATS", "LIGHTMAP_QUANTITIES"]

LIGHTMAP_FORMATS = (".exr", ".png")
#: What a lightmap's texels hold: ``radiance`` L = B / pi (what the surface
#: shows), or ``irradiance`` H / pi = (B - E) / (pi rho) (what a renderer
#: multiplies by its own albedo texture, emission left out).
LIGHTMAP_QUANTITIES = ("radiance", "irradiance")
_TEXTURE_ENCODING = "sRGB 8-bit of min(radiance * 2**exposure, 1)"


def same_file(a, b) -> bool:
    """``a`` and ``b`` name one file: equal after resolving, or one inode (a hard link)."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):             # either one does not exist yet
        return False


def check_not_sources(files, sources) -> None:
    """Refuse (OptionsError, exit 2) an output that is one of the scene's own files.

    ``files`` are ``(label, path)`` of the outputs; ``sources`` the scene's
    :attr:`~radiosity.scene.Scene.source_files`, the scene file first, then
    every file it refers to (glTF buffers and images, OBJ MTL libraries). An
    output onto any of them (after resolving ``..`` and symbolic links, or a
    hard link) would change the scene: one rule for every format.
    """
    sources = [Path(s) for s in sources or ()]
    for label, path in files:
        for k, source in enumerate(sources):
            if same_file(path, source):
                if k == 0:
                    raise OptionsError(f"{label} {path}: is the input scene; "
                                       "writing it would replace the scene")
                raise OptionsError(f"{label} {path}: is {source}, a file the input scene "
                                   "reads; writing it would change the scene")


def check_lightmap_quantity(quantity) -> str:
    """``quantity`` if it is one of :data:`LIGHTMAP_QUANTITIES`, else OptionsError (exit 2)."""
    if not isinstance(quantity, str) or quantity not in LIGHTMAP_QUANTITIES:
        raise OptionsError(f"--lightmap-quantity must be one of {', '.join(LIGHTMAP_QUANTITIES)}, "
                           f"got {quantity!r}")
    return quantity


def check_export(path, *, lightmap: bool = False, lightmap_resolution: int = 1024,
                 exposure: float = 0.0, lightmap_quantity: str = "radiance") -> Path:
    """Refuse, with one line, an export that :func:`export` could not write.

    Checks the extension, that the target directory exists, the exposure and,
    with ``lightmap``, the bake options and that OpenEXR is there for the
    ``.exr`` atlas. Touches no file; call it before a long solve.

    Returns
    -------
    Path
        ``path`` as a Path.
    """
    check_lightmap_quantity(lightmap_quantity)
    path = check_export_path(path)
    check_output_path(path)
    check_exposure(exposure)
    if lightmap:
        from ..shading.lightmap import check_lightmap_setup
        check_lightmap_setup(lightmap_resolution)
        for p in lightmap_image_paths(path):
            check_image_path(p)
    return path


def export(result, path=None, *, stats=None, interpolation: str = "gouraud",
           crease_angle_deg: float = 30.0, exposure: float = 0.0, lightmap: bool = False,
           lightmap_resolution: int = 1024, lightmap_quantity: str = "radiance") -> list[Path]:
    """Write a solved result as a lit glTF mesh (with a baked lightmap if asked)
    and its run statistics: what ``--export``, ``--lightmap`` and ``--stats`` write.

    Parameters
    ----------
    result : radiosity.pipeline.runner.Result
        A solved run (:func:`radiosity.run`).
    path : str or Path, optional
        ``.glb`` (binary) or ``.gltf`` (self-contained JSON).
    stats : str or Path, optional
        A ``.json`` file for :func:`run_stats`.
    interpolation : {"gouraud", "flat", "cubic"}
        How element radiance becomes vertex colours (the shading registry);
        not used with ``lightmap``, which bakes the Gouraud data.
    crease_angle_deg : float
        Normals further apart than this (degrees) are not averaged.
    exposure : float
        Stops applied to the display colours and texture (``_RADIANCE`` keeps
        the unscaled radiance).
    lightmap : bool
        Bake a lightmap atlas (:func:`radiosity.shading.lightmap.bake_lightmap`),
        embed it as the base colour texture and write it beside ``path`` as
        ``STEM_lightmap.exr`` (linear) and ``STEM_lightmap.png`` (display).
    lightmap_resolution : int
        Atlas size in texels, 16 to 16384.
    lightmap_quantity : {"radiance", "irradiance"}
        What the atlas holds: radiance L = B / pi (what the surfaces show), or
        the irradiance term H / pi = (B - E) / (pi rho) of
        :func:`element_irradiance`, which a renderer multiplies by its own
        albedo (the glTF then shows it as if every albedo were 1; its
        ``_RADIANCE`` stays radiance).

    Returns
    -------
    list of Path
        The files written: the glTF first, then any lightmap images, then the
        statistics.

    Raises
    ------
    RadiosityError
        One line, before anything is written where the request itself is bad.
    """
    from .runner import Result

    if not isinstance(result, Result):
        raise ArgumentError(f"result must be a radiosity Result (from radiosity.run), "
                            f"got {type_name(result)}")
    if not isinstance(lightmap, (bool, np.bool_)):
        raise ArgumentError(f"lightmap must be True or False, got {type_name(lightmap)}")
    # the render options' own checks: interpolation's name, a crease angle in [0, 180]
    RenderOptions(interpolation=interpolation, crease_angle_deg=crease_angle_deg)
    if path is None and stats is None:
        raise RadiosityError("export: give a glTF path, a stats path, or both")
    if path is None and lightmap:
        raise RadiosityError("export: a lightmap is written with a glTF file: give its path")
    if path is not None:
        path = check_export(path, lightmap=lightmap, lightmap_resolution=lightmap_resolution,
                            exposure=exposure, lightmap_quantity=lightmap_quantity)
    else:
        check_lightmap_quantity(lightmap_quantity)
    if stats is not None:
        stats = check_output_path(as_path(stats, "the stats path"))
    planned = []
    if path is not None:
        planned.append(("export", path))
        if lightmap:
            planned += [("export lightmap", p) for p in lightmap_image_paths(path)]
    if stats is not None:
        planned.append(("export stats", stats))
    check_not_sources(planned, getattr(getattr(result, "scene", None), "source_files", ()))
    written = []
    if path is not None and not lightmap:
        written.append(write_result_gltf(path, result, interpolation=interpolation,
                                         crease_angle_deg=crease_angle_deg, exposure=exposure))
    elif path is not None:
        from ..shading.lightmap import bake_lightmap

        try:
            direct = _direct_split(result)
            shown = result.element_radiance if direct is None else direct
            baked = (shown if lightmap_quantity == "radiance"
                     else element_irradiance(result.mesh, shown))
            lm = bake_lightmap(result.mesh, baked,
                               resolution=lightmap_resolution, crease_angle_deg=crease_angle_deg)
            if direct is not None:
                # the direct image pass's split: the direct light per texel, on the bounces
                from ..raster.direct_pass import element_rays
                from ..shading.lightmap_direct import add_direct_light
                lm = add_direct_light(lm, result.scene, result.mesh,
                                      element_rays(result.scene, result.mesh),
                                      weight=result.mesh.element_reflectance
                                      if lightmap_quantity == "radiance" else None)
            # the display texture is encoded once: embedded, and written as the PNG atlas
            texture = lightmap_texture(lm, exposure, quantity=lightmap_quantity)
            radiance = None
            if lightmap_quantity != "radiance" or direct is not None:
                # _RADIANCE stays the solved radiance: the same Gouraud data, on the bake's
                # vertices (the bake itself holds the reflected light only, under the direct pass)
                from ..shading import vertex_values
                radiance = vertex_values(result.mesh, np.asarray(result.element_radiance),
                                         crease_angle_deg=crease_angle_deg)[2][lm.shading_vertex]
            written.append(write_result_gltf(path, result, exposure=exposure, lightmap=lm,
                                             texture=texture, lightmap_radiance=radiance))
            exr, png = lightmap_image_paths(path)
            written.append(write_image(exr, lm.image))
            atomic_write_bytes(png, texture.png)
            written.append(png)
        except MemoryError:
            raise OutOfMemory(f"out of memory baking the {lightmap_resolution}x"
                              f"{lightmap_resolution} lightmap: use a lower "
                              "--lightmap-resolution") from None
    if stats is not None:
        written.append(write_stats(stats, result))
    return written


def _direct_split(result):
    """(E, 3) the radiance the mesh shows under the direct image pass (emission and the
    reflected light: :func:`radiosity.raster.direct_pass.indirect_element_radiance`), or
    None for a result not solved for it."""
    settings = getattr(result, "settings", None)
    if getattr(result, "direct_irradiance", None) is None or settings is None or \
            settings.render.image_pass != "direct":
        return None
    from ..raster.direct_pass import indirect_element_radiance, reflected_irradiance

    return indirect_element_radiance(result.mesh, reflected_irradiance(
        result.mesh, result.patch_radiosity, result.direct_irradiance))


def element_irradiance(mesh, element_radiance) -> np.ndarray:
    """(E, 3) irradiance over pi of each element, ``H / pi = (L - L_e) / rho`` (W m^-2 sr^-1).

    ``L`` the solved radiance (E, 3), ``L_e`` the element's emitted radiance
    and ``rho`` its reflectance (its texels' mean where textured): the light
    arriving, which an albedo multiplies back to the reflected radiance. 0
    where ``rho`` is 0 (a black element reflects nothing, so its arriving
    light is not known from ``L``); never negative.
    """
    L = np.asarray(element_radiance, dtype=np.float64).reshape(mesh.n_elements, -1)
    if L.shape[1] == 1:
        L = np.repeat(L, 3, axis=1)
    rho = np.asarray(mesh.element_reflectance, dtype=np.float64)
    reflected = np.maximum(L - mesh.element_emitted_radiance, 0.0)
    return np.divide(reflected, rho, out=np.zeros_like(reflected), where=rho > 0)


def lightmap_texture(lightmap, exposure: float = 0.0, *, quantity: str = "radiance") -> GltfTexture:
    """The glTF base colour texture of a baked lightmap at ``exposure`` stops.

    The texels are ``min(L * 2**exposure, 1)``, sRGB encoded, 8-bit with
    ordered dither: the same pixels as the PNG :func:`write_lightmap_images`
    writes at that exposure (``L`` being what was baked: ``quantity``,
    recorded in the extras).
    """
    image = getattr(lightmap, "image", None)
    if image is None or getattr(lightmap, "uv", None) is None:
        raise RadiosityError("glTF export: lightmap must be a Lightmap from "
                             "radiosity.shading.lightmap.bake_lightmap (or None), got "
                             f"{type(lightmap).__name__}")
    image = np.asarray(image, dtype=np.float32)
    if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
        raise RadiosityError(f"glTF export: lightmap.image must have shape (H, W, 3), "
                             f"got {image.shape}")
    if not np.all(np.isfinite(image)):
        raise RadiosityError("glTF export: lightmap image is NaN or infinite")
    if np.any(image < 0):
        raise RadiosityError("glTF export: lightmap image is negative")
    tpu = getattr(lightmap, "texels_per_unit", None)
    return GltfTexture(uv=lightmap.uv, png=display_png(image, exposure),
                       width=int(image.shape[1]), height=int(image.shape[0]),
                       extras={"texels_per_unit": float(tpu) if tpu is not None else None,
                               "encoding": _TEXTURE_ENCODING.replace("radiance", quantity),
                               "quantity": quantity})


def write_result_gltf(path, result, *, interpolation: str = "gouraud",
                      crease_angle_deg: float = 30.0, exposure: float = 0.0,
                      lightmap=None, texture: GltfTexture | None = None,
                      lightmap_radiance=None) -> Path:
    """Export a solved :class:`radiosity.pipeline.runner.Result` (radiance L = B / pi).

    ``gouraud`` (default) averages element radiance to the vertices, split at
    creases, as the renderer interpolates it; ``flat`` gives every element its
    own corners, so each shows its own constant radiance; any other mode of
    the shading registry exports its display mesh. A surface with an albedo
    texture (and no emission) carries its texture and the irradiance term
    instead (:func:`albedo_export`), so viewers show texture x irradiance.

    With ``lightmap`` (baked from this result by
    :func:`radiosity.shading.lightmap.bake_lightmap`) the file carries the
    lightmap's geometry, UVs and texture; ``interpolation`` and
    ``crease_angle_deg`` are then not used (the bake has its own). ``texture``
    is that lightmap's :func:`lightmap_texture` at ``exposure`` when the caller
    already has it (None: made here); ``lightmap_radiance`` (W2, 3) the
    radiance at the bake's vertices for ``_RADIANCE`` when the bake holds
    another quantity (None: the bake's own vertex values).
    """
    mesh = result.mesh
    if lightmap is not None:
        for name in ("vertices", "cells", "vertex_radiance", "cell_surface"):
            if not hasattr(lightmap, name):
                raise RadiosityError("glTF export: lightmap must be a Lightmap from "
                                     "radiosity.shading.lightmap.bake_lightmap (or None)")
        radiance = lightmap.vertex_radiance if lightmap_radiance is None else lightmap_radiance
        return write_gltf(path, lightmap.vertices, lightmap.cells, radiance,
                          lightmap.cell_surface, mesh.surface_names, exposure=exposure,
                          texture=texture or lightmap_texture(lightmap, exposure))
    scene = getattr(result, "scene", None)
    if scene is not None and getattr(scene, "textured", False):
        parts = albedo_export(scene, mesh, result.element_radiance, interpolation=interpolation,
                              crease_angle_deg=crease_angle_deg)
        if parts is not None:
            vertices, cells, radiance, cell_surface, albedo = parts
            return write_gltf(path, vertices, cells, radiance, cell_surface, mesh.surface_names,
                              exposure=exposure, albedo=albedo)
    from ..shading import shade

    element_radiance = np.asarray(result.element_radiance)
    sh = shade(mesh, element_radiance, interpolation, crease_angle_deg=crease_angle_deg)
    if sh.cell_values is not None:
        sh = sh.unshared()          # glTF interpolates vertex colours: flat cells get own corners
    return write_gltf(path, sh.vertices, sh.cells, sh.vertex_values,
                      mesh.element_surface[sh.cell_element], mesh.surface_names,
                      exposure=exposure)


def _albedo_png(texture: np.ndarray) -> tuple[bytes, float]:
    """PNG bytes of a linear albedo map scaled to its brightest texel, and that scale.

    Rounded, not dithered: the texels are reflectances to be multiplied, and a
    dither pattern would show as texture detail.
    """
    from ..io.images import png_bytes
    from ..raster.tonemap import quantize, srgb_encode

    tex = np.asarray(texture, dtype=np.float64)
    top = float(tex.max(initial=0.0))
    scale = top if top > 0 else 1.0
    return png_bytes(quantize(srgb_encode(tex / scale), 8, "none")), scale


def albedo_export(scene, mesh, element_radiance, *, interpolation: str = "gouraud",
                  crease_angle_deg: float = 30.0):
    """The arrays :func:`radiosity.io.gltf.write_gltf` takes for texture x irradiance.

    A surface with an albedo map, texture coordinates and no emission
    (neither a map nor a plain one on any of its elements) is exported with
    its map (scaled to its brightest texel ``s``, sRGB PNG) as base colour
    texture and ``COLOR_0 = s x H / pi``, the irradiance term: ``(L - L_e) /
    rho`` with the reflected radiance and the reflectance each shaded to the
    vertices (flat, Gouraud or cubic) as radiance is, so the vertex value is
    an albedo-weighted mean of the elements' irradiance; its cells get corners of their own where their
    texture coordinates differ (seams), welded where they agree. An unlit
    viewer's ``texture x COLOR_0`` is then ``albedo(uv) x H / pi``, the
    radiance the image shows. Other surfaces (emitting textured ones
    included: glTF's unlit model has no term to add the emission) are
    exported from their radiance as without textures.

    Returns
    -------
    tuple or None
        ``(vertices (W, 3), cells (N, 4), vertex_radiance (W, 3),
        cell_surface (N,), GltfAlbedo)``; None when no surface qualifies.
    """
    from ..meshing.texture import UVLocator
    from ..raster.textured import element_irradiance_radiance
    from ..shading import shade

    L = np.asarray(element_radiance, dtype=np.float64).reshape(mesh.n_elements, -1)
    if L.shape[1] == 1:
        L = np.repeat(L, 3, axis=1)
    _, _, tex_of, glow_of, _, surfaces = element_irradiance_radiance(scene, mesh, L)
    es = mesh.element_surface
    emits = np.zeros(len(mesh.surface_names), bool)
    np.logical_or.at(emits, es, np.any(mesh.element_emitted_radiance > 0, axis=1))
    chosen = [k for k in surfaces if tex_of[k] >= 0 and glow_of[k] < 0 and not emits[k]]
    if not chosen:
        return None
    # the irradiance term per vertex is (L - L_e) / rho with both shaded to the vertex:
    # an albedo-weighted mean of the elements' irradiance, so a black element (whose
    # radiance says nothing of the light it gets) does not pull its corners to 0
    reflected = np.maximum(L - mesh.element_emitted_radiance, 0.0)
    rho = np.asarray(mesh.element_reflectance, dtype=np.float64)
    sh = shade(mesh, np.concatenate([L, reflected, rho], axis=1), interpolation,
               crease_angle_deg=crease_angle_deg)
    if sh.cell_values is not None:
        sh = sh.unshared()
    verts = np.asarray(sh.vertices, dtype=np.float64)
    cells = np.asarray(sh.cells, dtype=np.int64).copy()
    values = np.asarray(sh.vertex_values, dtype=np.float64).reshape(len(verts), -1)
    num, den = values[:, 3:6], values[:, 6:9]
    values = np.concatenate([values[:, :3], np.divide(num, den, out=np.zeros_like(num),
                                                      where=den > 1e-6)], axis=1)
    cell_el = np.asarray(sh.cell_element, dtype=np.int64)
    cell_surface = es[cell_el]
    # one image per albedo map (materials share theirs), in the surfaces' order
    image_of, pngs, scales, names = {}, [], [], []
    surface_image = np.full(len(mesh.surface_names), -1, np.int64)
    new_pos, new_val, new_uv = [verts], [values], [np.zeros((len(verts), 2))]
    n_vertices = len(verts)
    for k in chosen:
        surface, tex = surfaces[k]
        key = id(tex)
        if key not in image_of:
            image_of[key] = len(pngs)
            png, scale = _albedo_png(tex)
            pngs.append(png)
            scales.append(scale)
            names.append(scene.materials[surface.material].name)
        surface_image[k] = image_of[key]
        sel = np.flatnonzero(cell_surface == k)
        if not len(sel):
            continue
        c = cells[sel]
        used = c >= 0
        safe = np.where(used, c, c[:, :1])
        p = verts[safe]                                            # (n, 4, 3)
        centroid = (p * used[:, :, None]).sum(axis=1) / used.sum(axis=1, keepdims=True)
        # the input triangle is found just inside the cell (a corner on a seam takes
        # its own cell's side), the coordinates taken at the corner itself
        inside = p + 1e-3 * (centroid[:, None, :] - p)
        normal = np.repeat(mesh.element_normal[cell_el[sel]], 4, axis=0)
        uv = UVLocator(surface)(inside.reshape(-1, 3), normal, at=p.reshape(-1, 3))
        # glTF's v runs down the image
        uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)
        corner_vertex = safe.reshape(-1)
        flat_used = used.reshape(-1)
        # weld the corners that share a shading vertex and (to float32) coordinates
        key_rows = np.concatenate([corner_vertex[:, None].astype(np.float64),
                                   uv.astype(np.float32).astype(np.float64)], axis=1)[flat_used]
        uniq, inverse = np.unique(key_rows, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        first = np.zeros(len(uniq), np.int64)
        first[inverse[::-1]] = np.flatnonzero(flat_used)[::-1]
        new_pos.append(verts[corner_vertex[first]])
        new_val.append(values[corner_vertex[first]])
        new_uv.append(uv[first])
        index = np.full(len(corner_vertex), -1, np.int64)
        index[flat_used] = n_vertices + inverse
        cells[sel] = index.reshape(-1, 4)
        n_vertices += len(uniq)
    values = np.concatenate(new_val)
    albedo = GltfAlbedo(uv=np.concatenate(new_uv), irradiance=np.maximum(values[:, 3:6], 0.0),
                        surface_image=surface_image, pngs=tuple(pngs), scales=tuple(scales),
                        names=tuple(names))
    return (np.concatenate(new_pos), cells, np.maximum(values[:, :3], 0.0), cell_surface, albedo)


def lightmap_image_paths(export_path) -> tuple[Path, Path]:
    """The atlas files that go with an export: ``OUT.glb`` -> ``OUT_lightmap.exr``, ``.png``."""
    p = Path(export_path)
    return tuple(p.with_name(f"{p.stem}_lightmap{ext}") for ext in LIGHTMAP_FORMATS)


def write_lightmap_images(target, lightmap, *, exposure: float = 0.0) -> list[Path]:
    """Write the atlas as OpenEXR (linear radiance) and/or PNG (display).

    Parameters
    ----------
    target : str, Path, or a sequence of them
        A path ending in ``.exr``, ``.png`` or ``.hdr`` writes that file; a
        sequence writes each; a path without an image extension is a prefix:
        ``PREFIX.exr`` and ``PREFIX.png`` are written.
    lightmap : radiosity.shading.lightmap.Lightmap
    exposure : float, default 0
        PNG only: stops. The PNG holds ``min(L * 2**exposure, 1)`` sRGB encoded,
        8-bit (ordered dither), the same pixels as the texture
        :func:`write_result_gltf` embeds at that exposure. The EXR holds ``L``
        as is.

    Returns
    -------
    list of Path
        The files written, EXR first.
    """
    if isinstance(target, (str, Path)):
        p = Path(target)
        if p.suffix.lower() in IMAGE_FORMATS:
            paths = [p]
        else:
            paths = [Path(f"{p}{ext}") for ext in LIGHTMAP_FORMATS]
    else:
        paths = [Path(t) for t in target]
    for p in paths:
        check_image_path(p)             # type, and a missing OpenEXR, before any write
    # HDR files first, as documented
    paths.sort(key=lambda q: q.suffix.lower() == ".png")
    return [write_image(p, lightmap.image, exposure=exposure, tonemap="clamp") for p in paths]


def run_stats(result) -> dict:
    """What a run did, as plain JSON-ready data (``--stats``).

    Mesh size, the form factor method and storage, the solver's iterations and
    residual, seconds per stage, the process's peak memory, and each surface's
    area (scene units squared), mean outgoing radiance L (W sr^-1 m^-2) and
    radiosity B = pi L (W m^-2) per RGB channel. Form factor and solver
    entries come from ``result.settings`` (``null`` for a Result built by hand).
    """
    import resource

    m = result.mesh
    sol = result.solution
    settings = getattr(result, "settings", None)
    areas = m.surface_area()
    radiance = result.surface_radiance()
    ff = None
    if settings is not None:
        from ..formfactors import hemicube_resolution

        fo = settings.form_factors
        hier = fo.method == "hierarchical"
        ff = {"method": fo.method,
              "resolution": None if hier else hemicube_resolution(fo.resolution, m.n_patches),
              "matrix_free": bool(fo.matrix_free)}
        F = result.form_factors
        if hier:
            ff["hierarchical"] = hierarchical_stats(result)
        elif hasattr(F, "nnz"):
            ff["nonzeros"] = int(F.nnz)
            ff["bytes"] = int(F.data.nbytes + F.indices.nbytes + F.indptr.nbytes)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "scene": result.scene.name,
        "patches": m.n_patches,
        "elements": m.n_elements,
        "form_factors": ff,
        "solver": settings.solve.solver if settings is not None else None,
        "iterations": int(sol.iterations) if sol is not None else None,
        "residual": float(sol.residual) if sol is not None else None,
        "timings": {k: round(v, 4) for k, v in result.timings.items()},
        "peak_memory_bytes": int(peak_kb) * 1024,
        "surfaces": {
            name: {"area": float(areas[s]),
                   "radiance": [float(x) for x in radiance[name]],
                   "radiosity": [float(x) for x in radiance[name] * np.pi],
                   "material": m.surface_materials[s]}
            for s, name in enumerate(m.surface_names)
        },
    }


def hierarchical_stats(result) -> dict:
    """What a hierarchical run refined and solved (the ``--stats`` block of that method).

    Elements in the hierarchy and leaves among them (patches of the mesh),
    links (element and cluster), shadow rays, bytes per link, passes, sweeps,
    the options it ran with, and the per-pass history (links, elements, rays,
    sweeps, seconds of refinement and of solving); with point, spot or
    directional lights also ``light_power`` (W, RGB), ``direct_splits`` and
    ``direct_points``.
    """
    sol = result.solution
    links = result.form_factors
    fo = result.settings.form_factors
    h = sol.hierarchy
    n_links = int(links.n)
    lit = {}
    if getattr(h, "direct", None) is not None:
        # point, spot and directional lights: their power in the tolerance, the elements
        # split where their direct light varies, the quadrature points traced for it
        lit = {"light_power": [float(x) for x in sol.light_power],
               "direct_splits": int(sol.direct_splits),
               "direct_points": int(sol.direct_points)}
    return {
        "epsilon": fo.epsilon, "min_area": fo.min_area, "link_rays": fo.link_rays,
        "max_links": getattr(sol, "max_links", fo.max_links),
        "elements": int(h.n),
        "root_elements": int(h.n_roots),
        "leaves": int(result.mesh.n_patches),
        "clusters": int(len(h.cl_first)),
        "links": n_links,
        "element_links": int(len(links.recv)),
        "cluster_links": int(len(links.c_recv)),
        "cluster_receiver_links": int(len(links.g_recv)),
        "rays": int(links.rays),
        "link_bytes": int(links.nbytes()),
        "bytes_per_link": float(links.nbytes() / n_links) if n_links else None,
        "passes": int(sol.passes),
        "sweeps": int(sol.iterations),
        "converged": bool(sol.converged),
        "capped": bool(sol.capped),
        "stopped": bool(getattr(sol, "stopped", False)),
        "history": [{k: (round(v, 4) if isinstance(v, float) else int(v)) for k, v in p.items()}
                    for p in sol.history],
        **lit,
    }


def write_stats(path, result) -> Path:
    """Write :func:`run_stats` of ``result`` as indented JSON, atomically."""
    import json

    from ..io.atomic import atomic_write_text

    path = Path(path)
    check_output_path(path)
    atomic_write_text(path, json.dumps(run_stats(result), indent=2))
    return path
