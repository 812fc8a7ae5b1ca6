"""Many runs in one call: ``radiosity batch JOBS.toml``, each job a task, one folder each.

A jobs file is TOML (read with the standard library's ``tomllib``)::

    [defaults]                 # optional: settings every job starts from
    patches = 1000
    spp = 16

    [[job]]
    name = "box-1000"          # the job's result folder (default: job-1, job-2, ...)
    scene = "cornell-box"      # a built-in scene or a file (relative to the jobs file)

    [[job]]
    name = "box-3000-progressive"
    scene = "cornell-box"
    patches = 3000
    solver = "progressive"

Every other key is a :class:`~radiosity.pipeline.options.Settings` field by its flat
name (``patches``, ``method``, ``solver``, ``tol``, ``spp``, ``tonemap`` ...),
plus ``width`` and ``height`` of the image. Everything is checked before any
job runs: an unknown key or a bad value is one :class:`OptionsError` line that
names the job.

Each job writes ``OUT/NAME/image.png`` (exposed as ``radiosity render``
would) and ``OUT/NAME/stats.json`` (:func:`radiosity.pipeline.outputs.run_stats`).
Without a cluster the jobs run one after the other in this process; with one
(``cluster=`` as :func:`radiosity.formfactors.distributed.connect` takes it)
each job is one task on a worker, which returns its image and statistics, and
the files are written here, atomically, as each job finishes.
"""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import RadiosityError
from ..jit import set_threads
from ..pipeline.options import OptionsError, Settings

__all__ = ["Job", "read_jobs", "run_batch", "run_job"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,127}$")
_OWN = ("name", "scene", "width", "height")


@dataclass(frozen=True)
class Job:
    """One run of a batch: its folder name, scene, options and image size."""

    name: str
    scene: str
    options: dict
    width: int | None = None
    height: int | None = None

    def settings(self) -> Settings:
        return Settings(**self.options)


def read_jobs(path) -> list[Job]:
    """The jobs of a TOML jobs file, every one checked (see the module docstring).

    Raises
    ------
    OptionsError
        An unreadable file, no ``[[job]]``, a job without ``scene``, a name
        that is not a plain folder name or is used twice, or a setting that
        :class:`Settings` refuses; the line names the job.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise OptionsError(f"{path}: cannot read the jobs file ({e.__class__.__name__})") from None
    except tomllib.TOMLDecodeError as e:
        raise OptionsError(f"{path}: not valid TOML ({e})") from None
    unknown = sorted(set(doc) - {"defaults", "job"})
    if unknown:
        raise OptionsError(f"{path}: unknown table {unknown[0]!r} (use [defaults] and [[job]])")
    defaults = doc.get("defaults", {})
    jobs = doc.get("job", [])
    if not isinstance(defaults, dict) or not isinstance(jobs, list) or not jobs:
        raise OptionsError(f"{path}: no jobs: give one [[job]] table per run")
    out, seen = [], set()
    for k, entry in enumerate(jobs, 1):
        merged = {**defaults, **entry}
        name = str(merged.get("name", f"job-{k}"))
        label = f"{path}: job {name!r}"
        if not _NAME.match(name):
            raise OptionsError(f"{label}: name must be a plain folder name (letters, digits, "
                               "_ . + -)")
        if name in seen:
            raise OptionsError(f"{label}: the name is used twice")
        seen.add(name)
        scene = merged.get("scene")
        if not isinstance(scene, str) or not scene:
            raise OptionsError(f"{label}: needs scene = \"a built-in scene or a file\"")
        if not _builtin(scene) and not Path(scene).is_absolute():
            scene = str(path.parent / scene)
        size = {}
        for key in ("width", "height"):
            v = merged.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
                raise OptionsError(f"{label}: {key} must be a whole number >= 1, got {v!r}")
            size[key] = v
        options = {k: v for k, v in merged.items() if k not in _OWN}
        job = Job(name, scene, options, **size)
        try:
            job.settings()
        except OptionsError as e:
            raise OptionsError(f"{label}: {e}") from None
        except TypeError as e:       # a value Settings cannot even compare
            raise OptionsError(f"{label}: {e}") from None
        out.append(job)
    return out


def _builtin(scene: str) -> bool:
    from ..io.builtin import BUILTIN_SCENES
    return scene.split(":")[0] in BUILTIN_SCENES


def run_job(job: Job, threads: int | None = None) -> dict:
    """Run one job here; ``{"name", "image", "exposure", "tonemap", "stats"}``.

    What a worker runs for a task of the batch: the whole pipeline in its
    process (no nested cluster), its numba kernels on ``threads`` threads if
    given.
    """
    set_threads(threads)
    from ..io import load_scene
    from ..pipeline.outputs import run_stats
    from ..pipeline.runner import camera_for, display_exposure, run

    scene = load_scene(job.scene)
    settings = job.settings()
    if job.width is not None or job.height is not None:
        import dataclasses
        cam = camera_for(scene, settings.render.camera)
        cam = dataclasses.replace(cam, width=job.width or cam.width,
                                  height=job.height or cam.height)
        settings = settings.replace(camera=cam)
    result = run(scene, settings)
    stops, _ = display_exposure(result.scene, result.image, settings)
    return {"name": job.name, "image": result.image, "exposure": stops,
            "tonemap": settings.render.tonemap, "stats": run_stats(result)}


def _write(out_dir: Path, done: dict) -> Path:
    from ..io.atomic import atomic_write_text
    from ..raster.image import write_image

    folder = out_dir / done["name"]
    folder.mkdir(parents=True, exist_ok=True)
    write_image(folder / "image.png", done["image"], exposure=done["exposure"],
                tonemap=done["tonemap"])
    atomic_write_text(folder / "stats.json", json.dumps(done["stats"], indent=1))
    return folder


def run_batch(jobs: list[Job], out_dir, *, cluster=None, progress=None) -> list[Path]:
    """Run ``jobs`` and write each one's folder under ``out_dir``; the folders, in job order.

    Parameters
    ----------
    jobs : list of Job
        From :func:`read_jobs`.
    out_dir : str or Path
        Created if missing; each job writes ``out_dir/NAME/``.
    cluster : optional
        None: one job after the other here. Else anything
        :func:`radiosity.formfactors.distributed.connect` takes: each job is a
        task on the cluster (retried if its worker dies); scene files must be
        readable by the workers at the same path.
    progress : callable, optional
        ``progress(stage, total=None, advance=None)`` as :func:`radiosity.run`
        takes it: stage ``"jobs"``, advanced by one as each job finishes.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    note = progress or (lambda *a, **k: None)
    note("jobs", total=len(jobs))
    folders = {}
    if cluster is None:
        for job in jobs:
            folders[job.name] = _write(out_dir, run_job(job))
            note("jobs", advance=1)
        return [folders[j.name] for j in jobs]
    import distributed

    from ..formfactors.distributed import RETRIES, ClusterError, connect

    with connect(cluster) as client:
        threads = getattr(client, "radiosity_threads", None)
        futures = [client.submit(run_job, job, threads, retries=RETRIES, pure=False)
                   for job in jobs]
        try:
            for fut in distributed.as_completed(futures, loop=client.loop):
                done = fut.result()
                folders[done["name"]] = _write(out_dir, done)
                fut.release()
                note("jobs", advance=1)
        except distributed.KilledWorker as e:
            raise ClusterError(f"the workers running one job died too often ({e})") from None
        except (distributed.client.FutureCancelledError, OSError, TimeoutError) as e:
            raise ClusterError(f"lost the Dask cluster during the batch ({e})") from None
        finally:
            for f in futures:
                f.release()
    if len(folders) != len(jobs):
        raise RadiosityError("the batch ended before every job finished")
    return [folders[j.name] for j in jobs]
