"""The pictures and the table of docs/photometry.md: the work-plane room lit three ways.

    PYTHONPATH=src python benchmarks/photometry_pictures.py      # ~1 min on 2 cores

The room is the one of benchmarks/reference/workplane_reference.json (rebuilt from its
definition, as the test does). For each light mix it solves at the default settings and
prints a markdown row: E_avg, E_min, E_max, Uo and E_min/E_max on the default grid (for
the reference mix also Mitsuba's figures); it writes, for the reference mix, the work
plane in false colour on the default grid with each point's value
(docs/images/photometry_workplane.png), on a 0.1 m grid (photometry_workplane_fine.png),
and the default view's luminance (photometry_luminance.png).
"""

import copy
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE / "reference"))

from make_workplane_reference import scene_from_definition  # noqa: E402

MIXES = {"panel + pendant (the reference)": (1.0, 1.0), "panel alone": (1.0, 0.0),
         "panel at 50 %, pendant x 4": (0.5, 4.0)}


def main():
    from radiosity.io.images import write_pixels
    from radiosity.studies.photometry import luminance_picture, work_plane
    from radiosity.pipeline.runner import Settings, render_result, solve_scene

    ref = json.loads((HERE / "reference" / "workplane_reference.json").read_text())
    out = REPO / "docs" / "images"
    lx = np.array(ref["work_plane"]["illuminance_lx"])
    print("| light mix | E_avg (lx) | E_min (lx) | E_max (lx) | Uo = E_min/E_avg | E_min/E_max |")
    print("|---|---:|---:|---:|---:|---:|")
    print(f"| Mitsuba probes, panel + pendant | {lx.mean():.1f} | {lx.min():.1f} | {lx.max():.1f} | "
          f"{lx.min() / lx.mean():.3f} | {lx.min() / lx.max():.3f} |")
    for name, (panel, pendant) in MIXES.items():
        d = copy.deepcopy(ref["scene"])
        d["materials"]["panel"]["emission"] = [panel * e for e in d["materials"]["panel"]["emission"]]
        for li in d["lights"]:
            li["intensity"] = [pendant * i for i in li["intensity"]]
        d["lights"] = [li for li in d["lights"] if max(li["intensity"]) > 0]
        settings = Settings()
        result = solve_scene(scene_from_definition(d), settings)
        wp = work_plane(result, ref["work_plane"]["height_m"])
        s = wp.summary()
        print(f"| {name} | {s['average_lx']:.1f} | {s['minimum_lx']:.1f} | {s['maximum_lx']:.1f} | "
              f"{s['uniformity_min_avg']:.3f} | {s['min_max']:.3f} |")
        if (panel, pendant) == (1.0, 1.0):
            write_pixels(out / "photometry_workplane.png", wp.picture())
            fine = work_plane(result, ref["work_plane"]["height_m"], spacing=0.1)
            write_pixels(out / "photometry_workplane_fine.png", fine.picture(cell=12))
            write_pixels(out / "photometry_luminance.png",
                         luminance_picture(render_result(result, settings)))


if __name__ == "__main__":
    main()
