"""The command-line options several commands share, each declared once.

An option that means the same thing in every command that takes it is an
``Annotated`` type here, used as the parameter's annotation::

    def info(scene: SceneArg, patches: Patches = None, ...): ...

so its flag, bounds and help are written once; the value then goes to the
library's option objects (:class:`radiosity.pipeline.options.Settings`), which
check it and hold its default.
"""

from __future__ import annotations

from typing import Annotated, List, Optional

import typer

__all__ = ["SceneArg", "MaxEdge", "Patches", "TwoSided", "AllowOutsideFiles", "Lights", "Suns",
           "Workers", "Scheduler", "Quiet", "Units"]

SceneArg = Annotated[str, typer.Argument(
    help="A built-in scene (cornell-box, two-rooms, office, office:N for N rooms) or an OBJ, glTF "
         "or GLB file.")]
MaxEdge = Annotated[Optional[float], typer.Option(
    "--max-edge", min=0.0, help="Longest patch edge, in scene units (> 0).")]
Patches = Annotated[Optional[int], typer.Option(
    "--patches", min=1, help="About this many patches in total.")]
TwoSided = Annotated[Optional[str], typer.Option(
    "--two-sided", help="Surfaces lit on both sides: all, none, or comma-separated material names "
                        "(default: as the file says, glTF doubleSided).")]
AllowOutsideFiles = Annotated[bool, typer.Option(
    "--allow-outside-files",
    help="Let a trusted scene file read files outside its own folder (buffers, textures, MTL).")]
Lights = Annotated[Optional[List[str]], typer.Option(
    "--light", help="Add a light (repeatable): point:x,y,z:I or spot:x,y,z:dx,dy,dz:inner,outer:I, "
                    "I in W/sr (one number or r,g,b), cone half-angles in degrees.")]
Suns = Annotated[Optional[List[str]], typer.Option(
    "--sun", help="Add a sun (repeatable): azimuth,elevation:E in degrees (+y up, azimuth from -z "
                  "towards +x), E in W/m^2 (one number or r,g,b).")]
Workers = Annotated[Optional[int], typer.Option(
    "--workers", min=1, help="Compute the form factors on a local Dask cluster of N worker "
                             "processes, started and stopped by the run (needs the dask extra).")]
Scheduler = Annotated[Optional[str], typer.Option(
    "--scheduler", metavar="ADDRESS",
    help="Compute the form factors on a running Dask cluster: its scheduler's address, "
         "tcp://HOST:PORT (default: $DASK_SCHEDULER_ADDRESS).")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
Units = Annotated[Optional[str], typer.Option(
    "--units", help="The scene's length unit where the file states none (OBJ): m. Photometric "
                    "outputs need metres.")]
