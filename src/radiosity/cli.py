"""The ``radiosity`` command.

Exit status: 0 on success, 2 on a usage error (typer/click), 1 on a failure,
which is reported as one ``error:`` line on stderr, never a traceback. Set
``RADIOSITY_DEBUG=1`` to see the traceback of an unexpected error.
"""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer

from . import __version__
from .errors import RadiosityError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Light scenes by the radiosity method.")


def _version(value: bool):
    if value:
        typer.echo(f"radiosity {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    """Light scenes by the radiosity method."""


def _err(msg: str) -> None:
    typer.echo(f"error: {msg}", err=True)


@contextmanager
def _user_errors():
    """Turn known failures into one line and exit 1; show warnings as one line each."""
    def show(message, category, filename, lineno, file=None, line=None):
        typer.echo(f"warning: {message}", err=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    except RadiosityError as e:
        _err(str(e))
        raise typer.Exit(1)
    except (typer.Exit, typer.Abort, KeyboardInterrupt):
        raise
    except MemoryError:
        _err("out of memory: try fewer patches (--patches) or a lower --resolution")
        raise typer.Exit(1)
    except Exception as e:  # noqa: BLE001 - the promise is: no tracebacks for users
        if os.environ.get("RADIOSITY_DEBUG"):
            raise
        _err(f"internal error ({type(e).__name__}: {e}); rerun with RADIOSITY_DEBUG=1 "
             "for a traceback and please report it")
        raise typer.Exit(1)
    finally:
        warnings.showwarning = old


def _vec3(text: Optional[str], name: str):
    if text is None:
        return None
    try:
        parts = [float(x) for x in text.replace(" ", "").split(",")]
    except ValueError:
        raise typer.BadParameter(f"expected three numbers like 1,2,3, got '{text}'",
                                 param_hint=name)
    if len(parts) != 3:
        raise typer.BadParameter(f"expected three numbers like 1,2,3, got '{text}'",
                                 param_hint=name)
    return tuple(parts)


class _Progress:
    """Rich progress bars keyed by stage name, quiet when stderr is not a terminal."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.tasks = {}
        self.bar = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn)
            self.bar = Progress(TextColumn("{task.description:<14}"), BarColumn(),
                                MofNCompleteColumn(), TimeElapsedColumn(),
                                console=Console(stderr=True), transient=False)
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def __call__(self, stage: str, total=None, advance=None):
        if self.bar is None:
            return
        if stage not in self.tasks:
            self.tasks[stage] = self.bar.add_task(stage.replace("_", " "), total=total)
        if advance:
            self.bar.advance(self.tasks[stage], advance)
        elif total is not None:
            self.bar.update(self.tasks[stage], total=total)


def _atomic_json(path: Path, data) -> None:
    from .io.atomic import atomic_write_text
    atomic_write_text(path, json.dumps(data, indent=2))


@app.command()
def render(
    scene: str = typer.Argument(..., help="A built-in scene (cornell-box) or an OBJ, glTF or GLB file."),
    output: Path = typer.Option(..., "-o", "--output", help="Image to write: .png, .exr or .hdr."),
    max_edge: Optional[float] = typer.Option(None, "--max-edge", help="Longest patch edge, in scene units."),
    patches: Optional[int] = typer.Option(None, "--patches", help="About this many patches in total."),
    method: str = typer.Option("hemicube", "--method", help="Form factor method."),
    resolution: Optional[int] = typer.Option(None, "--resolution", help="Hemicube resolution (pixels along a face edge, even); default 256, 128 above 1500 patches."),
    reciprocity: Optional[str] = typer.Option(None, "--reciprocity", help="Make F reciprocal: average | upper."),
    matrix_free: bool = typer.Option(False, "--matrix-free", help="Progressive only: hemicube rows on demand, no stored matrix."),
    solver: str = typer.Option("gauss-seidel", "--solver", help="progressive | gauss-seidel | jacobi | direct."),
    tol: Optional[float] = typer.Option(None, "--tol", help="Stop when the solver's measure is below this (default: 1e-6 sweep change; 1e-4 unshot energy for progressive)."),
    max_iterations: Optional[int] = typer.Option(None, "--max-iterations", help="Sweeps (or shots) at most."),
    interpolation: str = typer.Option("gouraud", "--interpolation", help="flat | gouraud | cubic (C1 Clough-Tocher)."),
    spp: int = typer.Option(64, "--spp", help="Samples per pixel (antialiasing, box filter)."),
    width: Optional[int] = typer.Option(None, "--width", help="Image width in pixels."),
    height: Optional[int] = typer.Option(None, "--height", help="Image height in pixels."),
    camera_position: Optional[str] = typer.Option(None, "--camera-position", help="x,y,z"),
    look_at: Optional[str] = typer.Option(None, "--look-at", help="x,y,z"),
    up: Optional[str] = typer.Option(None, "--up", help="x,y,z"),
    fov: Optional[float] = typer.Option(None, "--fov", help="Vertical field of view, degrees."),
    exposure: float = typer.Option(0.0, "--exposure", help="Exposure in stops (PNG only)."),
    tonemap: str = typer.Option("clamp", "--tonemap", help="clamp | reinhard | aces (PNG only)."),
    stats: Optional[Path] = typer.Option(None, "--stats", help="Write run statistics as JSON."),
    export: Optional[Path] = typer.Option(None, "--export", help="Also write the lit mesh: .glb or .gltf."),
    export_exposure: float = typer.Option(0.0, "--export-exposure", help="Exposure (stops) of the exported vertex colours."),
    lightmap: bool = typer.Option(False, "--lightmap", help="Bake the solution into a texture atlas (with --export)."),
    lightmap_resolution: int = typer.Option(1024, "--lightmap-resolution", help="Lightmap atlas size in texels."),
    progress_frames: Optional[Path] = typer.Option(
        None, "--progress-frames", help="Directory: a PNG after each sweep or group of shots."),
    ambient: bool = typer.Option(False, "--ambient", help="Show unshot energy as ambient light in progress frames."),
    discontinuities: bool = typer.Option(False, "--discontinuities", help="Mesh lines at contacts and shadow boundaries, before solving."),
    adaptive: Optional[str] = typer.Option(None, "--adaptive", help="Refine after solving: h (split elements, gather) | r (move lines, re-solve)."),
    threshold: float = typer.Option(0.05, "--threshold", help="h-refinement: relative radiosity span that splits an element."),
    max_elements: Optional[int] = typer.Option(None, "--max-elements", help="h-refinement element budget."),
    no_specular: bool = typer.Option(False, "--no-specular", help="Skip the ray-traced specular pass."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sampled parts (glossy reflection)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
):
    """Light SCENE by radiosity and render it to an image."""
    cam_pos, cam_look, cam_up = (_vec3(camera_position, "--camera-position"),
                                 _vec3(look_at, "--look-at"), _vec3(up, "--up"))
    with _user_errors():
        from .io import load_scene
        from .io.images import IMAGE_FORMATS as IMAGE_EXTENSIONS
        from .raster.image import write_image
        from .pipeline import Settings, default_camera, render_result, solve_scene
        from .scene import Camera

        if output.suffix.lower() not in IMAGE_EXTENSIONS:
            raise RadiosityError(f"{output}: unsupported image type '{output.suffix}' "
                                 f"(use {', '.join(IMAGE_EXTENSIONS)})")
        if max_edge is not None and patches is not None:
            raise RadiosityError("give --max-edge or --patches, not both")
        if lightmap and export is None:
            raise RadiosityError("--lightmap needs --export OUT.glb (the lightmap is written with it)")
        if export is not None:
            from .outputs import check_export
            check_export(export, lightmap=lightmap, lightmap_resolution=lightmap_resolution,
                         exposure=export_exposure)       # refuse before a long solve
        if not math.isfinite(exposure):
            raise RadiosityError(f"exposure must be a finite number of stops, got {exposure}")
        sc = load_scene(scene)
        base = sc.camera or default_camera(sc)
        camera = Camera(
            position=cam_pos or base.position, look_at=cam_look or base.look_at,
            up=cam_up or base.up, fov=fov if fov is not None else base.fov,
            width=base.width if width is None else width,
            height=base.height if height is None else height)
        settings = Settings(max_edge=max_edge, patches=patches, method=method,
                            resolution=resolution, reciprocity=reciprocity,
                            matrix_free=matrix_free, solver=solver, tol=tol,
                            max_iterations=max_iterations, interpolation=interpolation,
                            spp=spp, camera=camera, progress_frames=progress_frames,
                            ambient=ambient, exposure=exposure, tonemap=tonemap,
                            specular=not no_specular, seed=seed,
                            discontinuities=discontinuities, adaptive=adaptive,
                            threshold=threshold, max_elements=max_elements)
        with _Progress(not quiet and sys.stderr.isatty()) as progress:
            result = solve_scene(sc, settings, progress)
            image = render_result(result, settings)
        write_image(output, image, exposure=exposure, tonemap=tonemap)
        if export is not None:
            from .outputs import export as export_result
            export_result(result, export, interpolation=settings.interpolation,
                          crease_angle_deg=settings.crease_angle, exposure=export_exposure,
                          lightmap=lightmap, lightmap_resolution=lightmap_resolution)
        if stats is not None:
            _atomic_json(stats, _stats(result, settings))
        sol = result.solution
        if getattr(sol, "stopped", False):
            typer.echo("warning: the solve was stopped early (Ctrl-C or callback); "
                       "the image shows the partial solution", err=True)
        typer.echo(f"wrote {output} ({camera.width}x{camera.height}, {result.mesh.n_patches} patches, "
                   f"{sol.iterations} iterations, residual {sol.residual:.2e}, "
                   f"{sum(result.timings.values()):.1f} s)", err=True)


def _ff_stats(F, settings, mesh) -> dict:
    from .formfactors import hemicube_resolution

    out = {"method": settings.method,
           "resolution": hemicube_resolution(settings.resolution, mesh.n_patches),
           "matrix_free": bool(settings.matrix_free)}
    if hasattr(F, "nnz"):
        out["nonzeros"] = int(F.nnz)
        out["bytes"] = int(F.data.nbytes + F.indices.nbytes + F.indptr.nbytes)
    return out


def _stats(result, settings) -> dict:
    import resource

    m = result.mesh
    sol = result.solution
    areas = m.surface_area()
    radiance = result.surface_radiance()
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "scene": result.scene.name,
        "patches": m.n_patches,
        "elements": m.n_elements,
        "form_factors": _ff_stats(result.form_factors, settings, m),
        "solver": settings.solver,
        "iterations": int(sol.iterations),
        "residual": float(sol.residual),
        "timings": {k: round(v, 4) for k, v in result.timings.items()},
        "peak_memory_bytes": int(peak_kb) * 1024,
        "surfaces": {
            name: {"area": float(areas[s]),
                   "radiance": [float(x) for x in radiance[name]],
                   "radiosity": [float(x) for x in radiance[name] * 3.141592653589793],
                   "material": m.surface_materials[s]}
            for s, name in enumerate(m.surface_names)
        },
    }


@app.command()
def info(
    scene: str = typer.Argument(..., help="A built-in scene (cornell-box) or an OBJ, glTF or GLB file."),
    max_edge: Optional[float] = typer.Option(None, "--max-edge", help="Longest patch edge, in scene units."),
    patches: Optional[int] = typer.Option(None, "--patches", help="About this many patches in total."),
):
    """Describe SCENE: surfaces, materials, areas, emitters and patch counts."""
    with _user_errors():
        import numpy as np
        from rich.console import Console
        from rich.table import Table

        from .io import load_scene
        from .meshing import mesh_scene

        if max_edge is not None and patches is not None:
            raise RadiosityError("give --max-edge or --patches, not both")
        sc = load_scene(scene)
        mesh = mesh_scene(sc, max_edge=max_edge, patches=patches)
        counts = np.bincount(mesh.patch_surface, minlength=len(sc.surfaces))
        con = Console()
        lo, hi = sc.bounds
        con.print(f"[bold]{sc.name}[/bold]: {len(sc.surfaces)} surfaces, "
                  f"{sum(s.n_faces for s in sc.surfaces)} polygons, total area {sc.total_area:.6g}, "
                  f"bounds {np.round(lo, 4).tolist()} to {np.round(hi, 4).tolist()}")
        t = Table("surface", "material", "polygons", "area", "patches")
        for s, n in zip(sc.surfaces, counts):
            t.add_row(s.name, s.material, str(s.n_faces), f"{s.area:.6g}", str(int(n)))
        con.print(t)
        t = Table("material", "diffuse", "emission (radiance)", "specular")
        for mname, mat in sc.materials.items():
            t.add_row(mname, _fmt(mat.diffuse), _fmt(mat.emission), _fmt(mat.specular))
        con.print(t)
        em = ", ".join(s.name for s in sc.emitters) or "none (the image will be black)"
        con.print(f"emitters: {em}")
        con.print(f"patches: {mesh.n_patches}, elements: {mesh.n_elements}")
        if sc.camera:
            c = sc.camera
            con.print(f"camera: position {list(c.position)}, look-at {list(c.look_at)}, "
                      f"up {list(c.up)}, fov {c.fov:.4g} deg, {c.width}x{c.height}")


@app.command()
def viewfactors(
    scene: str = typer.Argument(..., help="A built-in scene (cornell-box) or an OBJ, glTF or GLB file."),
    output: Path = typer.Option(..., "-o", "--output",
                                help="Matrix to write: OUT.json, OUT.csv, or OUT (no suffix) for both."),
    method: str = typer.Option("hemicube", "--method", help="hemicube | raycast | exact."),
    resolution: Optional[int] = typer.Option(None, "--resolution", help="Hemicube resolution (pixels along a face edge, even); default 256, 128 above 1500 patches."),
    reciprocity: Optional[str] = typer.Option(None, "--reciprocity", help="Make F reciprocal: average | upper."),
    max_edge: Optional[float] = typer.Option(None, "--max-edge", help="Longest patch edge, in scene units."),
    patches: Optional[int] = typer.Option(None, "--patches", help="About this many patches in total."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
):
    """Surface-to-surface view factor matrix of SCENE (for radiative heat transfer).

    F[i][j] is the fraction of the energy leaving surface i (diffusely, uniformly
    over its area) that reaches surface j directly.
    """
    with _user_errors():
        import csv
        import io as _io

        import numpy as np

        from .formfactors import form_factors, hemicube_resolution, surface_view_factors
        from .io import load_scene
        from .io.atomic import atomic_write_text
        from .meshing import mesh_scene

        ext = output.suffix.lower()
        if ext == "":
            outputs = [output.with_suffix(".json"), output.with_suffix(".csv")]
        elif ext in (".json", ".csv"):
            outputs = [output]
        else:
            raise RadiosityError(f"{output}: unsupported output type '{output.suffix}' "
                                 "(use .json, .csv, or no suffix for both)")
        if max_edge is not None and patches is not None:
            raise RadiosityError("give --max-edge or --patches, not both")
        sc = load_scene(scene)
        mesh = mesh_scene(sc, max_edge=max_edge, patches=patches)
        if method != "exact":
            resolution = hemicube_resolution(resolution, mesh.n_patches)
        with _Progress(not quiet and sys.stderr.isatty()) as progress:
            progress("form_factors", total=mesh.n_patches)
            F = form_factors(mesh, method, resolution=resolution,
                             progress=lambda k: progress("form_factors", advance=k),
                             reciprocity=reciprocity)
        from .formfactors.reciprocity import closure_error, reciprocity_error

        agg = surface_view_factors(mesh, F)
        checks = {"reciprocity_error": reciprocity_error(F, mesh.patch_area),
                  "max_row_sum": float(np.asarray(F.sum(axis=1)).max()),
                  "closure_error": closure_error(F)}
        names = list(mesh.surface_names)
        areas = [float(a) for a in mesh.surface_area()]
        for out in outputs:
            if out.suffix.lower() == ".json":
                atomic_write_text(out, json.dumps(
                    {"surfaces": names, "areas": areas, "F": agg.tolist(),
                     "method": method, "resolution": resolution, "patches": mesh.n_patches,
                     "patch_level": checks},
                    indent=1))
            else:
                # the areas ride along, as in the JSON: A_i F_ij = A_j F_ji needs them
                buf = _io.StringIO()
                w = csv.writer(buf)
                w.writerow(["from \\ to", "area", *names])
                for name, area, row in zip(names, areas, agg):
                    w.writerow([name, repr(area), *[repr(float(x)) for x in row]])
                atomic_write_text(out, buf.getvalue())
        typer.echo(f"wrote {', '.join(map(str, outputs))} ({len(names)} surfaces, "
                   f"{mesh.n_patches} patches, method {method})", err=True)


@app.command()
def view(
    model: Path = typer.Argument(..., help="A .glb written by `radiosity render --export`."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to serve on (loopback by default)."),
    port: int = typer.Option(0, "--port", help="Port (0 picks a free one)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser."),
):
    """Serve a local page that shows MODEL; drag to orbit, wheel to zoom. Ctrl-C stops."""
    with _user_errors():
        from rich.console import Console

        from .viewer import serve_forever

        if not model.is_file():
            raise RadiosityError(f"{model}: no such file")
        if model.suffix.lower() != ".glb":
            raise RadiosityError(f"{model}: the viewer reads .glb files")
        try:
            serve_forever(model, host=host, port=port, open_browser=not no_browser,
                          echo=Console(stderr=True).print)
        except KeyboardInterrupt:
            pass


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def main() -> None:
    app()


if __name__ == "__main__":
    main()
