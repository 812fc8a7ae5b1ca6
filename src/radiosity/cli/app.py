"""The ``radiosity`` command.

Exit status: 0 on success; 2 on a usage error, found before any scene is read
or meshed: a value outside its choices or range (refused by the parser), an
option the :class:`~radiosity.pipeline.options.Settings` refuses (the same one line as
the Python API gives), or an output in a directory that is missing; 1 on a
failure (a scene that cannot be read or solved, an unsupported file type, a
write that fails, a run that would not fit the memory), reported as one
``error:`` line on stderr, never a traceback; 130 on Ctrl-C (during the solve
the partial solution is still written, and said), 143 on SIGTERM, neither
leaving a temporary file behind. When any requested output cannot be
written, none is; no output may be the input scene file or a file it reads. Set
``RADIOSITY_DEBUG=1`` to see the traceback of an unexpected error.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import warnings
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import List, Optional, get_args

import typer

from .. import __version__
from ..errors import RadiosityError
from .params import (AllowOutsideFiles, Lights, MaxEdge, Patches, Quiet, SceneArg, Scheduler, Suns,
                     TwoSided, Units, Workers)
from ..pipeline.options import (MAX_EXPOSURE, Adaptive, FormFactorMethod, Interpolation, OptionsError,
                      Reciprocity, SolverAlias, SolverName, Tonemap)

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


def _choice(name: str, *literals) -> type[Enum]:
    """A parser choice of the names a Literal type (or several) allows."""
    names = [v for lit in literals for v in get_args(lit)]
    return Enum(name, {v: v for v in names}, type=str)


# the names pipeline/options.py allows (kept equal to the stages' registries by a test);
# the parser refuses anything else as a usage error
MethodChoice = _choice("MethodChoice", FormFactorMethod)
ReciprocityChoice = _choice("ReciprocityChoice", Reciprocity)
SolverChoice = _choice("SolverChoice", SolverName, SolverAlias)
InterpolationChoice = _choice("InterpolationChoice", Interpolation)
TonemapChoice = _choice("TonemapChoice", Tonemap)
AdaptiveChoice = _choice("AdaptiveChoice", Adaptive)
# how progress is reported (the command line's own business, no stage's option)
ProgressFormat = Enum("ProgressFormat", {"text": "text", "json": "json"}, type=str)


def _value(choice):
    return None if choice is None else choice.value


class _Terminated(BaseException):
    """SIGTERM, raised where the program is so that clean-ups (``finally``) run.

    A BaseException, like KeyboardInterrupt, so that no ``except Exception``
    swallows it; the atomic writers remove their temporary files on the way out.
    """


def _on_sigterm(signum, frame):
    raise _Terminated


@contextmanager
def _sigterm_raises():
    """While a command runs, SIGTERM unwinds the stack as Ctrl-C does (exit 143)."""
    try:
        old = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:                        # not the main thread: leave it alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextmanager
def _user_errors():
    """Turn known failures into one line and exit 1; show warnings as one line each.

    Ctrl-C exits 130 and SIGTERM 143, as a shell expects, after the clean-ups
    (no temporary file is left behind).
    """
    def show(message, category, filename, lineno, file=None, line=None):
        typer.echo(f"warning: {message}", err=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        # the command's warnings are messages to its user: shown whatever the filters say
        with _sigterm_raises(), warnings.catch_warnings():
            warnings.simplefilter("default")
            yield
    except OptionsError as e:                 # a usage error the parser could not see
        _err(str(e))
        raise typer.Exit(2)
    except RadiosityError as e:
        _err(str(e))
        raise typer.Exit(1)
    except (typer.Exit, typer.Abort):
        raise
    except KeyboardInterrupt:
        _err("interrupted (Ctrl-C)")
        raise typer.Exit(130)
    except _Terminated:
        _err("terminated (SIGTERM)")
        raise typer.Exit(143)
    except MemoryError:
        # the pipeline names the stage that ran out (RadiosityError above); this is the rest
        _err("out of memory: try fewer patches (--patches), a smaller image (--width, "
             "--height) or a lower --lightmap-resolution")
        raise typer.Exit(1)
    except Exception as e:  # noqa: BLE001 - the promise is: no tracebacks for users
        if os.environ.get("RADIOSITY_DEBUG"):
            raise
        _err(f"internal error ({type(e).__name__}: {e}); rerun with RADIOSITY_DEBUG=1 "
             "for a traceback and please report it")
        raise typer.Exit(1)
    finally:
        warnings.showwarning = old


def cluster_option(workers: Optional[int], scheduler: Optional[str]):
    """The ``cluster`` of ``--workers`` / ``--scheduler`` (or ``$DASK_SCHEDULER_ADDRESS``).

    None when neither is given and the variable is unset or empty: then
    nothing of Dask is imported. Both given: an OptionsError (exit 2).
    """
    if workers is not None and scheduler is not None:
        raise OptionsError("give either --workers or --scheduler, not both")
    if workers is not None:
        return workers
    if scheduler is None:
        scheduler = os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if scheduler is not None:
        from ..pipeline.options import cluster_problem
        if cluster_problem(scheduler) is not None or _is_number_text(scheduler):
            raise OptionsError(f"--scheduler must be an address like tcp://HOST:PORT, "
                               f"got {scheduler!r}")
    return scheduler


def _is_number_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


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


def _exposure(text: Optional[str]):
    """``--exposure``: None (not given), ``"auto"``, or stops within the range."""
    if text is None or text.strip().lower() == "auto":
        return None if text is None else "auto"
    try:
        value = float(text)
    except ValueError:
        raise typer.BadParameter(f"expected a number of stops or 'auto', got '{text}'")
    if not abs(value) <= MAX_EXPOSURE:
        raise typer.BadParameter(f"{text} is not in the range {-MAX_EXPOSURE:g}<=x<="
                                 f"{MAX_EXPOSURE:g}")
    return value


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
                                       TimeElapsedColumn, TimeRemainingColumn)
            self.bar = Progress(TextColumn("{task.description:<14}"), BarColumn(),
                                MofNCompleteColumn(), TimeElapsedColumn(),
                                TimeRemainingColumn(), console=Console(stderr=True),
                                transient=False)
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def plan(self, text: str) -> None:
        """What the run will cost, said once before it starts."""
        if self.bar is not None:
            self.bar.console.print(text, markup=False, soft_wrap=True)

    def status(self, stage: str, text: str) -> None:
        """A stage's state in words (the hierarchical refinement and gather): its bar's label."""
        if self.bar is None:
            return
        if stage not in self.tasks:
            self.tasks[stage] = self.bar.add_task(stage, total=None)
        self.bar.update(self.tasks[stage], description=f"{stage}: {text}")

    def __call__(self, stage: str, total=None, advance=None):
        if self.bar is None:
            return
        if stage not in self.tasks:
            self.tasks[stage] = self.bar.add_task(stage.replace("_", " "), total=total)
        if advance:
            self.bar.advance(self.tasks[stage], advance)
        elif total is not None:
            self.bar.update(self.tasks[stage], total=total)


def parse_lights(lights=None, suns=None, sky=None) -> list:
    """The ``--light``, ``--sun`` and ``--sky`` values as light objects; a bad one is an
    OptionsError (exit 2).

    Spellings: :func:`radiosity.lights.parse_light`, :func:`radiosity.lights.parse_sun`
    and :func:`radiosity.lights.sky.parse_sky`.
    """
    from ..errors import SceneError
    from ..lights import parse_light, parse_sun
    from ..lights.sky import parse_sky

    out, problems = [], []
    for flag, parse, values in (("--light", parse_light, lights), ("--sun", parse_sun, suns),
                                ("--sky", parse_sky, [sky] if sky is not None else [])):
        for text in values or ():
            try:
                out.append(parse(text))
            except SceneError as exc:
                problems.append(f"{flag} {text}: {exc}")
    if problems:
        raise OptionsError(problems)
    return out


class _LogProgress:
    """Progress without a terminal (logs, CI): a plain line every ``period`` seconds.

    Only for a stage that has run that long, so short runs (and tests) print
    nothing. Rows of the form factors give a fraction done and the time left
    at the rate so far; the solve (fed by :meth:`solve_state`) gives its
    stopping measure, and the time left where the measure falls towards the
    tolerance at a steady rate (geometrically, as the iterations converge).
    """

    def __init__(self, method: str = "gauss-seidel", period: float = 5.0, clock=None):
        import time

        self.method, self.period, self.clock = method, period, clock or time.monotonic
        self.stages: dict[str, dict] = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def _stage(self, stage: str) -> dict:
        now = self.clock()
        return self.stages.setdefault(stage, {"t0": now, "last": now, "done": 0, "total": None,
                                              "first": None, "measure": None})

    def __call__(self, stage: str, total=None, advance=None):
        st = self._stage(stage)
        if total is not None:
            st["total"] = total
        if advance:
            st["done"] += advance
        self._report(stage, st)

    def plan(self, text: str) -> None:
        """What the run will cost, said once before it starts."""
        typer.echo(text, err=True)

    def status(self, stage: str, text: str) -> None:
        """A stage's state in words (the hierarchical refinement and gather, which carry
        their own elapsed and time-left figures): a line every ``period`` seconds."""
        st = self._stage(stage)
        now = self.clock()
        if now - st["last"] < self.period:
            return
        st["last"] = now
        typer.echo(f"{stage}: {text}", err=True)

    def solve_state(self, state, tol: float) -> None:
        """A solver's :class:`~radiosity.solvers.Progress`, and the tolerance it stops at."""
        import math

        st = self._stage("solve")
        now = self.clock()
        if state.residual > 0 and math.isfinite(state.residual):
            point = (now, math.log(state.residual))
            st["first"] = st["first"] or point
            st["measure"] = (state.iteration, state.residual, tol, point)
        self._report("solve", st)

    def _report(self, stage: str, st: dict) -> None:
        now = self.clock()
        if now - st["last"] < self.period:
            return
        st["last"] = now
        elapsed = now - st["t0"]
        parts, left, frac = [], None, None
        if st["total"]:
            frac = min(st["done"] / st["total"], 1.0)
            parts.append(f"{st['done']}/{st['total']} ({frac:.0%})")
            if frac > 0:
                left = elapsed * (1 - frac) / frac
        if st["measure"] is not None:
            import math

            from ..solvers import MEASURES
            k, value, tol, (t1, m1) = st["measure"]
            parts.append(f"iteration {k}, {MEASURES.get(self.method, 'measure')} {value:.2e} "
                         f"(tol {tol:.2g})")
            t0, m0 = st["first"]
            rate = (m1 - m0) / (t1 - t0) if t1 > t0 else 0.0
            if rate < 0 and tol > 0:
                left = max(0.0, (math.log(tol) - m1) / rate)
                if frac is None and m0 > math.log(tol):
                    frac = min(max((m0 - m1) / (m0 - math.log(tol)), 0.0), 1.0)
        line = f"{stage.replace('_', ' ')}: {', '.join(parts + [f'{elapsed:.0f} s'])}"
        if left is not None:
            line += f", about {left:.0f} s left"
        self._emit(stage, line, frac, left, elapsed)

    def _emit(self, stage, line, fraction, left, elapsed) -> None:
        typer.echo(line, err=True)


class _JsonProgress(_LogProgress):
    """``--progress-format json``: the same reports as one JSON object a line, twice a
    second, for programs that show the progress (the Blender add-on):
    ``{"stage", "fraction" (0..1 or null), "seconds_left" (or null), "elapsed",
    "text"}``; what the run will cost comes as ``{"plan": text}``."""

    def __init__(self, method: str = "gauss-seidel", period: float = 0.5, clock=None):
        super().__init__(method, period, clock)

    def plan(self, text: str) -> None:
        import json
        typer.echo(json.dumps({"plan": text}), err=True)

    def _emit(self, stage, line, fraction, left, elapsed) -> None:
        import json
        typer.echo(json.dumps({"stage": stage, "fraction": fraction, "seconds_left": left,
                               "elapsed": round(elapsed, 3), "text": line}), err=True)


def _progress_for(quiet: bool, method: str = "gauss-seidel", fmt: str = "text"):
    """Bars on a terminal, log lines elsewhere, nothing with ``--quiet``; JSON lines
    with ``fmt="json"`` (terminal or not)."""
    if fmt == "json" and not quiet:
        return _JsonProgress(method)
    if sys.stderr.isatty():
        return _Progress(not quiet)
    if quiet:
        return _Progress(False)
    return _LogProgress(method)


def _check_file(label: str, path: Path) -> Path:
    """Refuse an output ``path`` that cannot be written where it is asked for (exit 2)."""
    from ..io.atomic import check_output_path
    return check_output_path(path, label, OptionsError)


def check_not_input(files, scene: Optional[str]) -> None:
    """Refuse (OptionsError, exit 2) an output that is the input scene file.

    Before the scene is read, only its own file is known; once it is loaded,
    :func:`check_not_read` extends the rule to every file it read.
    ``files`` are ``(label, path)``.
    """
    if scene is None or not Path(scene).is_file():
        return                                # a built-in scene, or none to protect
    from ..pipeline.outputs import check_not_sources
    check_not_sources(files, [scene])


def check_not_read(files, sc) -> None:
    """Refuse (OptionsError, exit 2) an output onto any file the loaded scene ``sc`` read.

    The scene file, its glTF buffers and images, its OBJ MTL libraries
    (``Scene.source_files``): checked right after loading, before any work.
    """
    from ..pipeline.outputs import check_not_sources
    check_not_sources(files, getattr(sc, "source_files", ()))


def _output_files(image, export, stats, lightmap) -> list[tuple[str, Path]]:
    """``(label, path)`` of every file ``render`` writes (already checked by check_outputs)."""
    files = [("-o/--output", Path(image))]
    if export is not None:
        from ..pipeline.outputs import lightmap_image_paths
        files.append(("--export", Path(export)))
        if lightmap:
            files += [("--lightmap", p) for p in lightmap_image_paths(export)]
    if stats is not None:
        files.append(("--stats", Path(stats)))
    return files


def check_outputs(image: Optional[Path] = None, *, export: Optional[Path] = None,
                  stats: Optional[Path] = None, lightmap: bool = False,
                  lightmap_resolution: int = 1024, export_exposure: float = 0.0,
                  progress_frames: Optional[Path] = None,
                  scene: Optional[str] = None,
                  lightmap_quantity: Optional[str] = None) -> list[Path]:
    """Check every output ``render`` is asked for, before the scene is read.

    When any output cannot be written, none is: each file's type must be one
    its writer supports and the lightmap's tools must be installed (else
    RadiosityError, exit 1, as for any unsupported request), and each file's
    directory must exist and be writable and no two outputs may be the same
    file, nor the input ``scene`` file (else OptionsError, a usage error, exit 2).
    Returns the files that will be written, in order.
    """
    from ..io.images import check_image_path

    files: list[tuple[str, Path]] = []
    if image is not None:
        check_image_path(image)             # the writer's own check: type, and OpenEXR for .exr
        files.append(("-o/--output", Path(image)))
    if lightmap and export is None:
        raise OptionsError("--lightmap needs --export OUT.glb (the lightmap is written with it)")
    if lightmap_quantity is not None:
        from ..pipeline.outputs import check_lightmap_quantity
        check_lightmap_quantity(lightmap_quantity)
        if not lightmap:
            raise OptionsError("--lightmap-quantity needs --lightmap (it chooses what the "
                               "lightmap holds)")
    if lightmap:
        from ..shading.lightmap import MAX_RESOLUTION, MIN_RESOLUTION
        if not MIN_RESOLUTION <= lightmap_resolution <= MAX_RESOLUTION:
            raise OptionsError(f"--lightmap-resolution must be between {MIN_RESOLUTION} and "
                               f"{MAX_RESOLUTION}, got {lightmap_resolution}")
        from ..pipeline.budget import check_memory
        check_memory(0, None, width=0, height=0, lightmap_resolution=lightmap_resolution)
    if export is not None:
        from ..io.gltf import check_export_path
        from ..pipeline.outputs import lightmap_image_paths
        check_export_path(export)
        files.append(("--export", Path(export)))
        if lightmap:
            files += [("--lightmap", p) for p in lightmap_image_paths(export)]
    if stats is not None:
        files.append(("--stats", Path(stats)))
    for label, path in files:
        _check_file(label, path)
    check_not_input(files, scene)
    if export is not None:
        from ..pipeline.outputs import check_export
        check_export(export, lightmap=lightmap, lightmap_resolution=lightmap_resolution,
                     exposure=export_exposure)
    seen: dict[Path, str] = {}
    for label, path in files:
        key = path.resolve()
        if key in seen:
            raise OptionsError(f"{label} {path}: the same file as {seen[key]}")
        seen[key] = label
    if progress_frames is not None:
        frames = Path(progress_frames)
        if frames.exists() and not frames.is_dir():
            raise OptionsError(f"--progress-frames {frames}: exists and is not a directory")
        if frames.resolve() in seen:
            raise OptionsError(f"--progress-frames {frames}: the same path as "
                               f"{seen[frames.resolve()]}")
    return [p for _, p in files]


@app.command()
def render(
    scene: SceneArg,
    output: Path = typer.Option(..., "-o", "--output", help="Image to write: .png, .exr or .hdr."),
    max_edge: MaxEdge = None,
    patches: Patches = None,
    method: Optional[MethodChoice] = typer.Option(None, "--method", help="Form factor method (default: hemicube; hierarchical for scenes of more than 10,000 polygons unless a hemicube-only option is given)."),
    resolution: Optional[int] = typer.Option(None, "--resolution", min=2, help="Hemicube resolution (pixels along a face edge, even); default 256, 128 above 1500 patches."),
    reciprocity: Optional[ReciprocityChoice] = typer.Option(None, "--reciprocity", help="Make F reciprocal."),
    matrix_free: bool = typer.Option(False, "--matrix-free", help="Progressive only: hemicube rows on demand, no stored matrix."),
    epsilon: float = typer.Option(2e-6, "--epsilon", help="Hierarchical: link tolerance, a fraction of the emitted power (> 0)."),
    min_area: float = typer.Option(1e-6, "--min-area", help="Hierarchical: smallest element, a fraction of the scene's area, in (0, 1]."),
    link_rays: int = typer.Option(4, "--link-rays", help="Hierarchical: shadow rays per candidate link, 1..64."),
    passes: int = typer.Option(3, "--passes", help="Hierarchical: refinement passes (refine, solve, refine ...), 1..20."),
    max_links: Optional[int] = typer.Option(None, "--max-links", help="Hierarchical: link budget (default: half the memory available at 64 bytes a link)."),
    time_limit: Optional[float] = typer.Option(None, "--time-limit", metavar="SECONDS", help="Hierarchical: stop refining after this many seconds of the solve and solve on the links made (says so in one line)."),
    solver: SolverChoice = typer.Option("gauss-seidel", "--solver", case_sensitive=False, help="Solver (shooting is progressive; gs is gauss-seidel)."),
    tol: Optional[float] = typer.Option(None, "--tol", min=0.0, help="Stop when the solver's measure is below this (default: 1e-6 sweep change; 1e-4 unshot energy for progressive)."),
    max_iterations: Optional[int] = typer.Option(None, "--max-iterations", min=0, help="Sweeps (or shots) at most."),
    interpolation: InterpolationChoice = typer.Option("gouraud", "--interpolation", help="Shading across elements (cubic: C1 Clough-Tocher)."),
    spp: int = typer.Option(64, "--spp", min=1, help="Samples per pixel (antialiasing, box filter)."),
    image_pass: Optional[str] = typer.Option(None, "--image-pass", metavar="direct|mesh", help="direct (default): direct light computed per pixel sample, the mesh carrying the reflected light; mesh: everything from the mesh."),
    direct_spp: Optional[int] = typer.Option(None, "--direct-spp", help="Direct pass: camera samples per pixel that compute the direct light, at most --spp (default 16)."),
    light_samples: Optional[int] = typer.Option(None, "--light-samples", help="Direct pass: shadow rays to the area lights per camera sample (default 1)."),
    final_gather: Optional[int] = typer.Option(None, "--final-gather", metavar="N", help="Direct pass: gather the first bounce per pixel sample with N rays (default 0: from the mesh)."),
    width: Optional[int] = typer.Option(None, "--width", min=1, help="Image width in pixels."),
    height: Optional[int] = typer.Option(None, "--height", min=1, help="Image height in pixels."),
    camera_position: Optional[str] = typer.Option(None, "--camera-position", help="x,y,z"),
    look_at: Optional[str] = typer.Option(None, "--look-at", help="x,y,z"),
    up: Optional[str] = typer.Option(None, "--up", help="x,y,z"),
    fov: Optional[float] = typer.Option(None, "--fov", help="Vertical field of view, degrees, in (0, 180)."),
    exposure: Optional[str] = typer.Option(None, "--exposure", callback=_exposure, metavar="EV|auto", help="PNG only: exposure in stops, or auto (metered on the image; the default, but for the built-in scenes, shown at 0)."),
    tonemap: TonemapChoice = typer.Option("clamp", "--tonemap", help="Tone curve (PNG only)."),
    stats: Optional[Path] = typer.Option(None, "--stats", help="Write run statistics as JSON."),
    export: Optional[Path] = typer.Option(None, "--export", help="Also write the lit mesh: .glb or .gltf."),
    export_exposure: float = typer.Option(0.0, "--export-exposure", min=-MAX_EXPOSURE, max=MAX_EXPOSURE, help="Exposure (stops) of the exported vertex colours."),
    lightmap: bool = typer.Option(False, "--lightmap", help="Bake the solution into a texture atlas (with --export)."),
    lightmap_resolution: int = typer.Option(1024, "--lightmap-resolution", min=16, help="Lightmap atlas size in texels."),
    lightmap_quantity: Optional[str] = typer.Option(None, "--lightmap-quantity", metavar="radiance|irradiance", help="What the lightmap holds: radiance (default; what the surfaces show) or irradiance (H/pi, for a renderer to multiply by its own albedo textures)."),
    progress_frames: Optional[Path] = typer.Option(
        None, "--progress-frames", help="Directory: a PNG after each sweep or group of shots."),
    ambient: bool = typer.Option(False, "--ambient", help="Show unshot energy as ambient light in progress frames."),
    discontinuities: Optional[bool] = typer.Option(None, "--discontinuities/--no-discontinuities", help="Mesh lines at contacts and shadow boundaries, before solving (default: on for scenes lit by point, spot or sun lights, when the search is small)."),
    two_sided: TwoSided = None,
    adaptive: Optional[AdaptiveChoice] = typer.Option(None, "--adaptive", help="Refine after solving: h (split elements, gather) | r (move lines, re-solve)."),
    threshold: float = typer.Option(0.05, "--threshold", min=0.0, help="h-refinement: relative radiosity span that splits an element."),
    max_elements: Optional[int] = typer.Option(None, "--max-elements", min=1, help="h-refinement element budget."),
    no_specular: bool = typer.Option(False, "--no-specular", help="Skip the ray-traced specular pass."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the sampled parts (glossy reflection)."),
    allow_outside_files: AllowOutsideFiles = False,
    light: Lights = None,
    sun: Suns = None,
    sky: Optional[str] = typer.Option(None, "--sky", help="Light through the openings by a sky (+y up): uniform:L, overcast:Lz or clear:azimuth,elevation:Lz, radiance in W/(sr m^2) or E=Eh the horizontal irradiance in W/m^2; then optional :sun=E :ground=rho :rays=N (per element)."),
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
    progress_format: ProgressFormat = typer.Option("text", "--progress-format", help="Progress as text (bars on a terminal, lines elsewhere) or json: one JSON object a line on stderr, twice a second (stage, fraction, seconds_left)."),
    save_result: Optional[Path] = typer.Option(None, "--save-result", help="Also solve each light group at unit strength (one solve) and save that basis as .npz, for `radiosity relight` (docs/relight.md)."),
    light_groups: Optional[List[str]] = typer.Option(None, "--light-groups", help="With --save-result: a light group (repeatable), NAME=EMITTER[,EMITTER...] naming emissive materials and lights; other emitters are a group each."),
):
    """Light SCENE by radiosity and render it to an image."""
    cam_pos, cam_look, cam_up = (_vec3(camera_position, "--camera-position"),
                                 _vec3(look_at, "--look-at"), _vec3(up, "--up"))
    with _user_errors():
        from ..pipeline.options import Settings, camera_problems

        # every option, then every output, before the scene is read
        settings = Settings(max_edge=max_edge, patches=patches, method=_value(method),
                            resolution=resolution, reciprocity=_value(reciprocity),
                            matrix_free=matrix_free, epsilon=epsilon, min_area=min_area,
                            link_rays=link_rays, passes=passes, max_links=max_links,
                            time_limit=time_limit,
                            solver=_value(solver), tol=tol,
                            max_iterations=max_iterations, interpolation=_value(interpolation),
                            spp=spp, progress_frames=progress_frames,
                            ambient=ambient, exposure=exposure, tonemap=_value(tonemap),
                            specular=not no_specular, seed=seed,
                            discontinuities=discontinuities, adaptive=_value(adaptive),
                            threshold=threshold, max_elements=max_elements,
                            two_sided=two_sided, cluster=cluster_option(workers, scheduler),
                            **{k: v for k, v in dict(image_pass=image_pass, direct_spp=direct_spp,
                                                     light_samples=light_samples,
                                                     final_gather=final_gather).items()
                               if v is not None})
        added = parse_lights(light, sun, sky)
        given = dict(position=cam_pos, look_at=cam_look, up=cam_up, fov=fov)
        problems = camera_problems(**given, width=width, height=height)
        if problems:
            raise OptionsError(problems)
        check_outputs(output, export=export, stats=stats, lightmap=lightmap,
                      lightmap_resolution=lightmap_resolution, export_exposure=export_exposure,
                      progress_frames=settings.render.progress_frames, scene=scene,
                      lightmap_quantity=lightmap_quantity)
        groups = _basis_options(settings, save_result, light_groups, output, scene)

        from ..pipeline.runner import camera_for, display_exposure, render_result, solve_scene
        from ..raster.image import write_image
        from ..scene import Camera

        sc = _load(scene, allow_outside_files)
        check_not_read(_output_files(output, export, stats, lightmap), sc)
        sc.lights = (*sc.lights, *added)
        base = camera_for(sc)
        view = {k: getattr(base, k) if v is None else v for k, v in given.items()}
        view.update(width=base.width if width is None else width,
                    height=base.height if height is None else height)
        problems = camera_problems(**view)       # the overrides against the scene's camera
        if problems:
            raise OptionsError(problems)
        camera = Camera(**view)
        settings = settings.replace(camera=camera)
        method = "hierarchical" if settings.form_factors.method == "hierarchical" \
            else settings.solve.solver
        with _progress_for(quiet, method, _value(progress_format)) as progress:
            if save_result is None:
                result = solve_scene(sc, settings, progress)
                image = render_result(result, settings)
            else:
                basis = _solve_basis(sc, settings, groups, progress, save_result)
                result, image = basis.result, basis.result.image
        ro = settings.render
        png = output.suffix.lower() == ".png"
        stops, whose = display_exposure(sc, image, settings) if png else (0.0, "")
        write_image(output, image, exposure=stops, tonemap=ro.tonemap)
        if export is not None:
            from ..pipeline.outputs import export as export_result
            export_result(result, export, interpolation=ro.interpolation,
                          crease_angle_deg=ro.crease_angle_deg, exposure=export_exposure,
                          lightmap=lightmap, lightmap_resolution=lightmap_resolution,
                          lightmap_quantity=lightmap_quantity or "radiance")
        if stats is not None:
            from ..pipeline.outputs import write_stats
            write_stats(stats, result)
        sol = result.solution
        from ..solvers import stopping_measure
        measure, value, tol, reached = stopping_measure(sol)
        stop = f"{measure} {value:.2e}"
        if tol is not None:
            stop += f" <= tol {tol:.2g}" if reached else f", not converged (tol {tol:.2g})"
        elif not reached:
            stop += ", not converged"
        if getattr(sol, "gather_sweeps", 0):
            stop += f", then {sol.gather_sweeps} gathering sweeps"
        shown = f", exposure {stops:+.2f} stops ({whose})" if png else ""
        typer.echo(f"wrote {output} ({camera.width}x{camera.height}, {result.mesh.n_patches} patches, "
                   f"{sol.iterations} iterations, {stop}{shown}, "
                   f"{sum(result.timings.values()):.1f} s)", err=True)
        if getattr(sol, "stopped", False):
            # the command's own callback never stops a solve: this was Ctrl-C
            written = ", ".join(map(str, [output, *[p for p in (export, stats) if p is not None]]))
            _err(f"interrupted (Ctrl-C) during the solve after {sol.iterations} iterations; "
                 f"wrote the partial solution ({written})")
            raise typer.Exit(130)


@app.command()
def info(
    scene: SceneArg,
    max_edge: MaxEdge = None,
    patches: Patches = None,
    two_sided: TwoSided = None,
    allow_outside_files: AllowOutsideFiles = False,
):
    """Describe SCENE: surfaces, materials, areas, emitters and patch counts."""
    with _user_errors():
        from ..pipeline.options import Settings

        settings = Settings(max_edge=max_edge, patches=patches, two_sided=two_sided)

        import numpy as np
        from rich.console import Console
        from rich.table import Table

        from ..pipeline import stages
        from ..pipeline.runner import back_face_fraction, framed_camera
        from ..raster.camera import scene_rays

        prepared = stages.prepare_scene(_load(scene, allow_outside_files), settings)
        sc, original = prepared.scene, prepared.loaded
        # one ray scene of the polygons (as the run sees them) for the framing and the
        # back-face check
        try:
            rays = scene_rays(sc)
        except (ValueError, ImportError):          # no polygons, or no ray tracer
            rays = None
        if sc.camera:
            c, whose = sc.camera, "the file's" if sc.source_files else "the scene's"
        else:
            c, how = framed_camera(sc, rays=rays)
            whose = ("chosen (none in the file): from inside, near a corner, towards the centre"
                     if how == "inside" else
                     "chosen (none in the file): from outside, the side that shows the most "
                     "front faces")
        away_camera, away_centre, n_faces = _facing_away(original, c)
        mesh = stages.patch_mesh(prepared)
        counts = np.bincount(mesh.patch_surface, minlength=len(sc.surfaces))
        con = Console()
        lo, hi = sc.bounds
        con.print(f"[bold]{sc.name}[/bold]: {len(sc.surfaces)} surfaces, "
                  f"{sum(s.n_faces for s in sc.surfaces)} polygons, total area {sc.total_area:.6g}, "
                  f"bounds {np.round(lo, 4).tolist()} to {np.round(hi, 4).tolist()}")
        t = Table("surface", "material", "polygons", "area", "patches", "sides")
        for s, n in zip(sc.surfaces, counts):
            sides = "back" if s.back_of is not None else "two" if s.two_sided else "front"
            t.add_row(s.name, s.material, str(s.n_faces), f"{s.area:.6g}", str(int(n)), sides)
        con.print(t)
        t = Table("material", "diffuse", "emission (radiance)", "specular")
        for mname, mat in sc.materials.items():
            t.add_row(mname, _fmt(mat.diffuse), _fmt(mat.emission), _fmt(mat.specular))
        con.print(t)
        if sc.emitters:
            con.print(f"emitters: {', '.join(e.name for e in sc.emitters)}")
            # a Lambertian emitter of radiance L over area A sends pi L A watts (per channel)
            t = Table("emitter", "radiance L (W sr^-1 m^-2)", "area", "power pi L A (W)")
            total = np.zeros(3)
            for e in sc.emitters:
                L = np.asarray(sc.materials[e.material].emission, dtype=np.float64)
                total += np.pi * L * e.area
                t.add_row(e.name, _fmt(L), f"{e.area:.6g}", _fmt(np.pi * L * e.area))
            con.print(t)
            con.print(f"emitted power: {_fmt(total)} (W when the scene units are metres)")
        elif sc.lights:
            con.print("emitters: none (lit by lights)")
        else:
            con.print("emitters: none (the image will be black)")
            typer.echo("warning: the scene has no emitter (no material emits light): a render "
                       "will be black", err=True)
        for lt in sc.lights:
            con.print(f"light: {lt}", markup=False, soft_wrap=True)
        from ..studies.relighting import emitter_names
        materials, light_names = emitter_names(sc)
        if materials or light_names:
            con.print("light groups (render --save-result, relight, design): "
                      + ", ".join(materials + light_names), markup=False)
        con.print("units: " + (f"{sc.units} (photometric outputs in lux and cd/m^2"
                               + (")" if sc.units == "m" else " need metres)")
                               if sc.units else "not stated (--units m for photometric outputs)"),
                  markup=False)
        con.print(f"patches: {mesh.n_patches}, elements: {mesh.n_elements}")
        two = [s.name for s in sc.surfaces if s.two_sided and s.back_of is None]
        con.print(f"two-sided: {', '.join(two)} (each side its own patches)" if two else
                  "two-sided: none (the back of every surface is black; --two-sided all "
                  "lights both sides)", markup=False)
        con.print(f"facing away: {away_camera} of {n_faces} polygons from the camera, "
                  f"{away_centre} from the centre of the bounds (lit on their "
                  "counter-clockwise side)", markup=False)
        try:
            if rays is None:
                raise ValueError("nothing to trace")
            seen = back_face_fraction(sc, mesh, c, rays=rays)
            con.print(f"seen from behind (black): {seen:.0%} of what the camera sees",
                      markup=False)
        except (ValueError, ImportError):          # no cells, or no ray tracer: no check
            pass
        con.print(f"camera: {whose}; position {_fmt(c.position)}, look-at {_fmt(c.look_at)}, "
                  f"up {_fmt(c.up)}, fov {c.fov:.4g} deg, {c.width}x{c.height}")
        con.print("exposure (PNG): " + (f"{sc.exposure:+g} stops (the scene's)"
                                        if sc.exposure is not None else
                                        "automatic (metered on the image)"))


@app.command()
def viewfactors(
    scene: SceneArg,
    output: Path = typer.Option(..., "-o", "--output",
                                help="Matrix to write: OUT.json, OUT.csv, or OUT (no suffix) for both."),
    method: Optional[MethodChoice] = typer.Option(None, "--method", help="Form factor method (default: hemicube)."),
    resolution: Optional[int] = typer.Option(None, "--resolution", min=2, help="Hemicube resolution (pixels along a face edge, even); default 256, 128 above 1500 patches."),
    reciprocity: Optional[ReciprocityChoice] = typer.Option(None, "--reciprocity", help="Make F reciprocal."),
    max_edge: MaxEdge = None,
    patches: Patches = None,
    two_sided: TwoSided = None,
    allow_outside_files: AllowOutsideFiles = False,
    workers: Workers = None,
    scheduler: Scheduler = None,
    quiet: Quiet = False,
):
    """Surface-to-surface view factor matrix of SCENE (for radiative heat transfer).

    F[i][j] is the fraction of the energy leaving surface i (diffusely, uniformly
    over its area) that reaches surface j directly.
    """
    with _user_errors():
        from ..pipeline.options import Settings

        # every option and output before the scene is read
        # a matrix method: the method a run would choose for a big scene has no matrix
        checked = Settings(max_edge=max_edge, patches=patches, method=_value(method) or "hemicube",
                           resolution=resolution, reciprocity=_value(reciprocity),
                           two_sided=two_sided, cluster=cluster_option(workers, scheduler))
        ff = checked.form_factors
        if ff.method == "hierarchical":
            raise OptionsError("--method hierarchical has no patch-to-patch matrix: use "
                               "hemicube, raycast or exact for view factors")
        ext = output.suffix.lower()
        if ext == "":
            outputs = [output.with_suffix(".json"), output.with_suffix(".csv")]
        elif ext in (".json", ".csv"):
            outputs = [output]
        else:
            raise RadiosityError(f"{output}: unsupported output type '{output.suffix}' "
                                 "(use .json, .csv, or no suffix for both)")
        for out in outputs:
            _check_file("-o/--output", out)
        check_not_input([("-o/--output", out) for out in outputs], scene)

        import csv
        import io as _io

        import numpy as np

        from ..formfactors import form_factors, hemicube_resolution, surface_view_factors
        from ..io.atomic import atomic_write_text
        from ..pipeline import stages

        sc = _load(scene, allow_outside_files)
        check_not_read([("-o/--output", out) for out in outputs], sc)
        prepared = stages.prepare_scene(sc, checked)            # each side its own row
        method, resolution = prepared.settings.form_factors.method, ff.resolution
        mesh = stages.patch_mesh(prepared)
        if method != "exact":
            resolution = hemicube_resolution(resolution, mesh.n_patches)
        from ..pipeline.budget import OutOfMemory, check_memory
        check_memory(mesh.n_patches, resolution if method != "exact" else None,
                     width=0, height=0, suggest_matrix_free=False)
        with _progress_for(quiet) as progress:
            progress("form_factors", total=mesh.n_patches)
            try:
                F = form_factors(mesh, method, resolution=resolution,
                                 progress=lambda k: progress("form_factors", advance=k),
                                 reciprocity=ff.reciprocity, cluster=ff.cluster)
            except MemoryError:
                raise OutOfMemory(f"out of memory computing the form factors of "
                                  f"{mesh.n_patches} patches: use fewer patches (--patches)"
                                  ) from None
        from ..formfactors.reciprocity import closure_error, reciprocity_error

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
def thermal(
    scene: str = typer.Argument(..., help="A built-in scene or an OBJ, glTF or GLB file (lengths in metres for W totals)."),
    surfaces: Path = typer.Option(..., "--surfaces", help="CSV surface,emissivity,temperature_K,flux_W_m2: one row per surface, exactly one of temperature and flux."),
    output: Path = typer.Option(..., "-o", "--output", help="CSV to write: surface,area,emissivity,temperature_K,flux_W_m2,heat_W."),
    method: str = typer.Option("exact", "--method", help="Form factor method: exact, hemicube or raycast."),
    patches: Patches = None,
    max_edge: MaxEdge = None,
    ambient_temperature: Optional[float] = typer.Option(None, "--ambient-temperature", help="Black surroundings beyond the openings, K (needed for an open scene)."),
    allow_outside_files: AllowOutsideFiles = False,
    workers: Workers = None,
    scheduler: Scheduler = None,
):
    """Net radiative heat exchange between grey diffuse surfaces of SCENE.

    Each surface has an emissivity and either a temperature (its net flux is
    solved) or a net flux (its temperature is solved); the balance sum Q is
    printed (0 for a closed enclosure).
    """
    with _user_errors():
        import csv
        import io as _io
        import math

        from ..studies.thermal import THERMAL_METHODS, read_spec
        from ..studies.thermal import thermal as run_thermal

        # every option, the spec and the output before the scene is read
        if method not in THERMAL_METHODS:
            raise OptionsError(f"--method must be {', '.join(THERMAL_METHODS[:-1])} or "
                               f"{THERMAL_METHODS[-1]}, got '{method}'")
        if max_edge is not None and patches is not None:
            raise OptionsError("give either --patches or --max-edge, not both")
        if max_edge is not None and not (max_edge > 0 and math.isfinite(max_edge)):
            raise OptionsError(f"--max-edge must be a positive length, got {max_edge}")
        if ambient_temperature is not None and not (math.isfinite(ambient_temperature)
                                                    and ambient_temperature >= 0):
            raise OptionsError(f"--ambient-temperature must be >= 0 K, got {ambient_temperature}")
        if output.suffix.lower() != ".csv":
            raise OptionsError(f"-o/--output {output}: must be a .csv file")
        _check_file("-o/--output", output)
        check_not_input([("-o/--output", output)], scene)
        if Path(surfaces).resolve() == output.resolve():
            raise OptionsError(f"-o/--output {output}: the same file as --surfaces")
        specs = read_spec(surfaces, OptionsError)
        cluster = cluster_option(workers, scheduler)

        from ..io.atomic import atomic_write_text

        sc = _load(scene, allow_outside_files)
        check_not_read([("-o/--output", output)], sc)
        r = run_thermal(sc, specs, method=method, patches=patches, max_edge=max_edge,
                        ambient_temperature=ambient_temperature, cluster=cluster,
                        error=OptionsError, source=str(surfaces))
        buf = _io.StringIO()
        w = csv.writer(buf)
        w.writerow(["surface", "area", "emissivity", "temperature_K", "flux_W_m2", "heat_W"])
        for name, area, eps, t, q, heat in r.rows():
            w.writerow([name, repr(float(area)), repr(float(eps)), repr(float(t)),
                        repr(float(q)), repr(float(heat))])
        if ambient_temperature is not None:
            w.writerow(["(ambient)", "", "1.0", repr(float(ambient_temperature)), "",
                        repr(float(-r.ambient_heat))])
        atomic_write_text(output, buf.getvalue())
        amb = (f", surroundings at {ambient_temperature:g} K gain {r.ambient_heat:.6g} W"
               if ambient_temperature is not None else "")
        typer.echo(f"balance: sum Q = {r.balance:.3e} W ({r.relative_balance:.1e} of the largest "
                   f"|Q|){amb}")
        typer.echo(f"wrote {output} ({len(r.surfaces)} surfaces, {r.n_patches} patches, method "
                   f"{method}, {r.solver})", err=True)


@app.command()
def batch(
    jobs: Path = typer.Argument(..., help="A TOML jobs file: optional [defaults], then one [[job]] table per run with name, scene and any render setting (docs/distributed.md#batches)."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Folder of the results, NAME/image.png and NAME/stats.json per job (default: the jobs file's path without .toml)."),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Run the jobs on a local Dask cluster of N worker processes, one job a task (needs the dask extra)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDRESS", help="Run the jobs on a running Dask cluster: its scheduler's address, tcp://HOST:PORT (default: $DASK_SCHEDULER_ADDRESS)."),
    quiet: Quiet = False,
):
    """Run every job of a TOML jobs file, each into its own result folder."""
    with _user_errors():
        from ..studies.batch import read_jobs, run_batch

        cluster = cluster_option(workers, scheduler)
        todo = read_jobs(jobs)
        out = output if output is not None else jobs.with_suffix("")
        if out.exists() and not out.is_dir():
            raise OptionsError(f"-o/--output {out}: exists and is not a folder")
        with _progress_for(quiet) as progress:
            folders = run_batch(todo, out, cluster=cluster, progress=progress)
        typer.echo(f"wrote {len(folders)} job folders under {out}", err=True)


@app.command()
def photometry(
    scene: str = typer.Argument(..., help="A built-in scene or an OBJ, glTF or GLB file, in metres."),
    units: Units = None,
    work_plane: Optional[float] = typer.Option(None, "--work-plane", help="Height of the work plane above the lowest floor, m (> 0)."),
    spacing: Optional[float] = typer.Option(None, "--spacing", help="Work plane: largest grid spacing, m (default EN 12464-1's 0.2*5^log10(d))."),
    work_plane_surface: Optional[str] = typer.Option(None, "--work-plane-surface", help="Sample the work plane over this surface's top (a desk) instead of the floor; --work-plane is then the height above it (default 0)."),
    border: Optional[float] = typer.Option(None, "--border", help="Work plane: band along the edges left out, m (>= 0; default 0.5 over the floor, 0 over a surface)."),
    work_plane_csv: Optional[Path] = typer.Option(None, "--work-plane-csv", help="Write the work plane's points, lux and W/m^2 as CSV."),
    false_colour: Optional[Path] = typer.Option(None, "--false-colour", help="Write the work plane as a false-colour PNG with scale, iso-lines and figures."),
    surfaces_csv: Optional[Path] = typer.Option(None, "--surfaces", help="Write each surface's luminance (cd/m^2) and illuminance (lux) as CSV."),
    luminance: Optional[Path] = typer.Option(None, "--luminance", help="Render the view and write its luminance as a false-colour PNG (log scale)."),
    patches: Patches = None,
    max_edge: MaxEdge = None,
    light: Lights = None,
    sun: Suns = None,
    allow_outside_files: AllowOutsideFiles = False,
    quiet: Quiet = False,
):
    """Photometric outputs of SCENE: a work plane's illuminance (average, minimum,
    uniformity), per-surface lux and cd/m^2, false-colour pictures.

    Luminous efficacy 683 lm/W with the Rec. 709 weighting Y = 0.2126 R + 0.7152 G
    + 0.0722 B of the RGB channels, each taken as radiometric W (docs/photometry.md).
    """
    with _user_errors():
        import math

        from ..pipeline.options import Settings

        # every option and output before the scene is read
        _check_units(units)
        if work_plane is None and work_plane_surface is not None:
            work_plane = 0.0
        if work_plane is not None and not (math.isfinite(work_plane) and (
                work_plane > 0 or (work_plane == 0 and work_plane_surface is not None))):
            raise OptionsError(f"--work-plane must be a height > 0 m (>= 0 over a "
                               f"--work-plane-surface), got {work_plane}")
        if spacing is not None and not (math.isfinite(spacing) and spacing > 0):
            raise OptionsError(f"--spacing must be > 0 m, got {spacing}")
        if border is not None and not (math.isfinite(border) and border >= 0):
            raise OptionsError(f"--border must be >= 0 m, got {border}")
        if work_plane is None and (work_plane_csv or false_colour):
            raise OptionsError("--work-plane-csv and --false-colour need --work-plane HEIGHT")
        files = [(label, Path(p)) for label, p in (("--work-plane-csv", work_plane_csv),
                                                     ("--false-colour", false_colour),
                                                     ("--surfaces", surfaces_csv),
                                                     ("--luminance", luminance)) if p is not None]
        if not files and work_plane is None:
            raise OptionsError("nothing to do: give --work-plane HEIGHT, --surfaces CSV or "
                               "--luminance PNG")
        for label, path in files:
            want = ".png" if label in ("--false-colour", "--luminance") else ".csv"
            if path.suffix.lower() != want:
                raise OptionsError(f"{label} {path}: must be a {want} file")
            _check_file(label, path)
        if len({p.resolve() for _, p in files}) != len(files):
            raise OptionsError("two outputs are the same file")
        check_not_input(files, scene)
        settings = Settings(patches=patches, max_edge=max_edge)
        added = parse_lights(light, sun, None)

        from ..studies import photometry as ph
        from ..io.images import write_pixels
        from ..pipeline.runner import render_result, solve_scene

        sc = _load(scene, allow_outside_files)
        check_not_read(files, sc)
        _set_units(sc, units)
        ph.check_metres(sc)
        sc.lights = (*sc.lights, *added)
        if work_plane is not None:      # the grid's own refusals, before the solve
            ph.work_plane_grid(sc, work_plane, spacing=spacing, border=border,
                               surface=work_plane_surface)
        with _progress_for(quiet) as progress:
            result = solve_scene(sc, settings, progress)
        if work_plane is not None:
            wp = ph.work_plane(result, work_plane, spacing=spacing, border=border,
                               surface=work_plane_surface)
            s = wp.summary()
            on = f" above '{work_plane_surface}'" if work_plane_surface else ""
            typer.echo(f"work plane {work_plane:g} m{on} ({s['points']} points, {s['grid'][0]}x"
                       f"{s['grid'][1]} grid): E_avg {s['average_lx']:.1f} lx, E_min "
                       f"{s['minimum_lx']:.1f} lx, E_max {s['maximum_lx']:.1f} lx, "
                       f"Uo {s['uniformity_min_avg']:.3f}, E_min/E_max {s['min_max']:.3f}")
            if work_plane_csv is not None:
                wp.write_csv(work_plane_csv)
            if false_colour is not None:
                write_pixels(false_colour, wp.picture())
        if surfaces_csv is not None:
            ph.write_surface_csv(surfaces_csv, result)
        if luminance is not None:
            write_pixels(luminance, ph.luminance_picture(render_result(result, settings)))
        if files:
            typer.echo("wrote " + ", ".join(str(p) for _, p in files), err=True)


@app.command()
def design(
    scene: str = typer.Argument(..., help="A built-in scene or an OBJ, glTF or GLB file, in metres."),
    target: Optional[List[str]] = typer.Option(None, "--target", help="NAME=LUX (repeatable): the area-mean illuminance wanted on a surface, or on every surface of a material, e.g. desk=500lx."),
    maximum: Optional[List[str]] = typer.Option(None, "--max", help="NAME=LUX (repeatable): the most area-mean illuminance a surface may get."),
    uniformity: Optional[List[str]] = typer.Option(None, "--uniformity", help="NAME=RATIO (repeatable): EN 12464-1's Uo = E_min/E_avg over the surface's elements at least RATIO, in (0, 1]."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Render the design: .png, .exr or .hdr."),
    report: Optional[Path] = typer.Option(None, "--report", help="Write the strengths and what each requirement reached as CSV."),
    light_groups: Optional[List[str]] = typer.Option(None, "--light-groups", help="A light group (repeatable), NAME=EMITTER[,EMITTER...]; other emitters are a group each."),
    save_result: Optional[Path] = typer.Option(None, "--save-result", help="Also keep the basis (.npz) for `radiosity relight`."),
    units: Units = None,
    patches: Patches = None,
    max_edge: MaxEdge = None,
    solver: Optional[str] = typer.Option(None, "--solver", help="Solver for the basis (default gauss-seidel)."),
    light: Lights = None,
    sun: Suns = None,
    allow_outside_files: AllowOutsideFiles = False,
    quiet: Quiet = False,
):
    """Find the light group strengths that meet target light levels (lux) best.

    One solve gives every light group's light at unit strength; the strengths
    (>= 0) that meet the targets best, keeping every --max and --uniformity,
    come from a small least-squares problem (docs/design.md). The result is
    reported per requirement and group, with the constraints that hold it back.
    """
    with _user_errors():
        from ..studies.design import check_requirements, parse_requirement
        from ..pipeline.options import Settings

        reqs = check_requirements(
            [parse_requirement("target", t) for t in target or ()]
            + [parse_requirement("max", t) for t in maximum or ()]
            + [parse_requirement("uniformity", t) for t in uniformity or ()])
        _check_units(units)
        settings = Settings(patches=patches, max_edge=max_edge,
                            **({} if solver is None else {"solver": solver}))
        files = [(label, Path(p)) for label, p in (("-o/--output", output), ("--report", report),
                                                     ("--save-result", save_result))
                 if p is not None]
        if report is not None and report.suffix.lower() != ".csv":
            raise OptionsError(f"--report {report}: must be a .csv file")
        if save_result is not None and save_result.suffix.lower() != ".npz":
            raise OptionsError(f"--save-result {save_result}: must be a .npz file")
        check_outputs(output)
        for label, path in files:
            _check_file(label, path)
        if len({p.resolve() for _, p in files}) != len(files):
            raise OptionsError("two outputs are the same file")
        check_not_input(files, scene)
        groups = _light_groups(light_groups)
        added = parse_lights(light, sun, None)

        from ..studies.design import design as run_design
        from ..studies.photometry import check_metres

        sc = _load(scene, allow_outside_files)
        check_not_read(files, sc)
        _set_units(sc, units)
        check_metres(sc, "lighting designs in lux")
        sc.lights = (*sc.lights, *added)
        with _progress_for(quiet) as progress:
            got = run_design(sc, reqs, settings, groups or None, progress=progress)
        typer.echo(got.report())
        if report is not None:
            from ..io.atomic import atomic_write_text

            rows = ["kind,name,asked,reached"]
            rows += [f"{r.kind},{r.surface},{r.value:.6g},{v:.6g}"
                     for r, v in zip(got.requirements, got.reached)]
            rows += [f"strength,{n},,{s:.6g}" for n, s in got.strengths.items()]
            atomic_write_text(report, "\n".join(rows) + "\n")
        if save_result is not None:
            from ..studies.relighting import save_basis

            save_basis(got.basis, save_result)
        if output is not None:
            from ..raster.image import write_image
            from ..studies.relighting import display_stops

            curve = got.basis.render_option("tonemap")
            png = Path(output).suffix.lower() == ".png"
            stops = display_stops(got.basis, got.image, None, curve)[0] if png else 0.0
            write_image(output, got.image, exposure=stops, tonemap=curve)
        if files:
            typer.echo("wrote " + ", ".join(str(p) for _, p in files), err=True)


@app.command()
def view(
    model: Path = typer.Argument(..., help="A .glb written by `radiosity render --export`, or a "
                                 ".gltf with embedded buffers."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to serve on (loopback by default; "
                             "an IPv6 address such as ::1 or [::1] serves IPv6)."),
    port: int = typer.Option(0, "--port", help="Port (0 picks a free one)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser."),
):
    """Serve a local page that shows MODEL; drag to orbit, wheel to zoom. Ctrl-C stops."""
    with _user_errors():
        from rich.console import Console

        from ..viewer import serve_forever      # checks the model (one check: viewer.check_model)

        console = Console(stderr=True)
        try:
            # markup off: a path (or an IPv6 URL) with [brackets] is printed as it is;
            # soft wrap: the URL stays on one line for a terminal to link it
            serve_forever(model, host=host, port=port, open_browser=not no_browser,
                          echo=lambda line: console.print(line, markup=False, soft_wrap=True))
        except KeyboardInterrupt:
            pass


# ------------------------------------------------------------------ relighting


def _basis_options(settings, save_result, light_groups, output, scene):
    """``render``'s --save-result and --light-groups, checked before the scene is read."""
    if save_result is None:
        if light_groups:
            raise OptionsError("--light-groups needs --save-result FILE.npz (the groups are "
                               "what the saved basis holds)")
        return None
    from ..studies.relighting import check_basis_settings

    _check_file("--save-result", save_result)
    if save_result.suffix.lower() != ".npz":
        raise OptionsError(f"--save-result {save_result}: must be a .npz file")
    if save_result.resolve() == Path(output).resolve():
        raise OptionsError(f"--save-result {save_result}: the same file as -o/--output")
    check_not_input([("--save-result", save_result)], scene)
    check_basis_settings(settings)
    return _light_groups(light_groups)


def _named(texts, parse, option: str) -> dict:
    """Repeatable ``NAME=...`` options parsed by ``parse`` into a mapping, each name once."""
    out = {}
    for text in texts or ():
        name, value = parse(text)
        if name in out:
            raise OptionsError(f"{option}: group '{name}' is given twice")
        out[name] = value
    return out


def _light_groups(texts) -> dict:
    """``--light-groups NAME=EMITTER,...`` (repeatable) as a mapping, each name once."""
    from ..studies.relighting import parse_group

    return _named(texts, parse_group, "--light-groups")


def _solve_basis(sc, settings, groups, progress, path):
    from ..studies.relighting import save_basis, solve_basis

    basis = solve_basis(sc, settings, groups, progress)
    save_basis(basis, path)
    typer.echo(f"wrote {path} (a relighting basis of {len(basis.groups)} light groups: "
               f"{', '.join(basis.names)})", err=True)
    return basis


@app.command("relight")
def relight_command(
    result: Path = typer.Argument(..., help="A basis saved by `radiosity render SCENE --save-result FILE.npz`."),
    output: Optional[Path] = typer.Option(None, "-o", "--output", help="Image to write: .png, .exr or .hdr."),
    set_: Optional[List[str]] = typer.Option(None, "--set", help="A light group's strength (repeatable): GROUP=S (1: as solved) or GROUP=r,g,b, each >= 0; groups not set keep 1."),
    list_groups: bool = typer.Option(False, "--list", help="Print the light groups and their emitters, and exit."),
    export: Optional[Path] = typer.Option(None, "--export", help="Also write the lit mesh (.glb or .gltf) with each group's radiance as a vertex attribute, mixed at --set; `radiosity view` gives a slider per group."),
    exposure: Optional[str] = typer.Option(None, "--exposure", callback=_exposure, metavar="EV|auto", help="PNG only: exposure in stops, or auto (default: as the solve's run)."),
    tonemap: Optional[TonemapChoice] = typer.Option(None, "--tonemap", help="Tone curve (PNG only; default: as the solve's run)."),
    width: Optional[int] = typer.Option(None, "--width", min=1, help="Image width: another camera (re-rasterizes the mixed solution)."),
    height: Optional[int] = typer.Option(None, "--height", min=1, help="Image height: another camera."),
    camera_position: Optional[str] = typer.Option(None, "--camera-position", help="x,y,z: another camera."),
    look_at: Optional[str] = typer.Option(None, "--look-at", help="x,y,z: another camera."),
    up: Optional[str] = typer.Option(None, "--up", help="x,y,z: another camera."),
    fov: Optional[float] = typer.Option(None, "--fov", help="Vertical field of view, degrees: another camera."),
    scene: Optional[str] = typer.Option(None, "--scene", help="The scene the basis was solved from: needed for another camera when it has textures, a sky or specular materials."),
    allow_outside_files: AllowOutsideFiles = False,
):
    """Render a saved basis with any mix of light group strengths, without solving again."""
    import time

    t0 = time.perf_counter()
    cam_pos, cam_look, cam_up = (_vec3(camera_position, "--camera-position"),
                                 _vec3(look_at, "--look-at"), _vec3(up, "--up"))
    with _user_errors():
        from ..pipeline.options import camera_problems
        from ..studies.relighting import parse_strength

        strengths = _named(set_, parse_strength, "--set")
        given = dict(position=cam_pos, look_at=cam_look, up=cam_up, fov=fov)
        problems = camera_problems(**given, width=width, height=height)
        if problems:
            raise OptionsError(problems)
        if output is None and export is None and not list_groups:
            raise OptionsError("give -o/--output IMAGE, --export OUT.glb or --list")
        check_outputs(output, export=export, scene=scene)
        for label, path in (("-o/--output", output), ("--export", export)):
            if path is not None and Path(path).resolve() == Path(result).resolve():
                raise OptionsError(f"{label} {path}: the same file as the result file")
        from ..studies.relighting import display_stops, load_basis, relight

        basis = load_basis(result)
        if list_groups:
            for g in basis.groups:
                typer.echo(f"{g.name}: {', '.join(g.members)}")
            if output is None and export is None:
                return
        names = basis.names
        unknown = [n for n in strengths if n not in names]
        if unknown:
            raise OptionsError(f"--set {unknown[0]}: no such light group in {result} (its "
                               f"groups: {', '.join(names)})")
        camera = None
        changed = {k: v for k, v in dict(given, width=width, height=height).items()
                   if v is not None}
        if changed:
            from ..scene import Camera

            base = basis.camera
            view = {k: changed.get(k, getattr(base, k))
                    for k in ("position", "look_at", "up", "fov", "width", "height")}
            problems = camera_problems(**view)
            if problems:
                raise OptionsError(problems)
            camera = Camera(**view)
        sc = None if scene is None else _load(scene, allow_outside_files)
        if sc is not None:
            check_not_read([(label, Path(p)) for label, p in
                            (("-o/--output", output), ("--export", export)) if p is not None], sc)
        if export is not None:
            from ..studies.relighting import export_basis

            export_basis(basis, export, strengths)
            typer.echo(f"wrote {export} ({len(names)} light groups: {', '.join(names)})",
                       err=True)
        if output is None:
            return
        image = relight(basis, strengths, camera, scene=sc)
        from ..raster.image import write_image

        curve = _value(tonemap) if tonemap is not None else basis.render_option("tonemap")
        png = Path(output).suffix.lower() == ".png"
        stops, whose = display_stops(basis, image, exposure, curve) if png else (0.0, "")
        write_image(output, image, exposure=stops, tonemap=curve)
        mix = ", ".join(f"{n}={_fmt(strengths[n]) if n in strengths else 1}" for n in names)
        shown = f", exposure {stops:+.2f} stops ({whose})" if png else ""
        typer.echo(f"wrote {output} ({image.shape[1]}x{image.shape[0]}, {mix}{shown}, "
                   f"{time.perf_counter() - t0:.2f} s)", err=True)


def _check_units(units: Optional[str]) -> None:
    """``--units``, before the scene is read."""
    from ..scene import LENGTH_UNITS

    if units is not None and units not in LENGTH_UNITS:
        raise OptionsError(f"--units must be one of {', '.join(LENGTH_UNITS)}, got '{units}'")


def _set_units(sc, units: Optional[str]) -> None:
    """Give a scene that states no length unit the ``--units`` one; a stated one must agree."""
    if units is not None:
        if sc.units is not None and sc.units != units:
            raise OptionsError(f"--units {units}: the scene states its unit, {sc.units}")
        sc.units = units


def _load(scene: str, allow_outside_files: bool):
    """The scene, through the ``radiosity.io.load_scene`` of the moment (tests patch it)."""
    from .. import io

    return io.load_scene(scene, allow_outside_files=allow_outside_files)


def _facing_away(sc, camera) -> tuple[int, int, int]:
    """Polygons whose front turns away from the camera, and from the bounds' centre; how many.

    A polygon faces away from a point when the point lies behind its plane
    (its own corners' mean on the plane); ``camera`` is the run's (the file's,
    else the default framing).
    """
    import numpy as np

    eye = np.asarray(camera.position, dtype=np.float64)
    lo, hi = sc.bounds
    centre = 0.5 * (lo + hi)
    cam = ctr = total = 0
    for s in sc.surfaces:
        counts = np.diff(s.face_offsets)
        face_of = np.repeat(np.arange(s.n_faces), counts)
        mid = np.zeros((s.n_faces, 3))
        np.add.at(mid, face_of, s.vertices[s.face_vertices])
        mid /= counts[:, None]
        av = s.area_vectors
        cam += int((np.einsum("ij,ij->i", av, eye - mid) < 0).sum())
        ctr += int((np.einsum("ij,ij->i", av, centre - mid) < 0).sum())
        total += s.n_faces
    return cam, ctr, total


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def main() -> None:
    """The ``radiosity`` command: run it, then end the process without the interpreter's teardown.

    Tearing down the interpreter (every module, numba's compiled kernels and
    LLVM state) took longer than many a small run's work: about 1.2 s of a 6 s
    tiny run on the loaded 2-core machine (benchmarks/bench_startup.py). By the
    time the command returns its outputs are written (atomically) and closed,
    so the process ends at once, as ``sys.exit`` would, once it has done what
    matters of the teardown: threads still running are waited for, the
    ``atexit`` functions run (Dask's clusters, temporary folders) and the
    standard streams are flushed. An exception other than SystemExit (a bug, or
    Ctrl-C) ends the process the ordinary way.
    """
    try:
        app()
        code = 0
    except SystemExit as e:
        code = e.code
    _end_now(code)


def _end_now(code) -> None:
    import atexit
    import threading

    if code is None:
        code = 0
    elif not isinstance(code, int):
        print(code, file=sys.stderr)        # as sys.exit("message") does
        code = 1
    for t in threading.enumerate():
        if t is not threading.current_thread() and not t.daemon:
            t.join()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    main()
