"""Image error against a converged reference as a function of element count.

    python benchmarks/bench_meshing.py                       # all four curves + the plot
    python benchmarks/bench_meshing.py --quick               # fewer points
    python benchmarks/bench_meshing.py --check               # only the acceptance ratio

Meshes compared on the measured Cornell box (standard 256 x 256 view, the
pipeline's default settings: hemicube 256 up to 1500 patches and 128 above,
Gauss-Seidel, Gouraud, 64 spp; elements gather at the patches' resolution):

- uniform: ``mesh_scene(patches=N)``, one element per patch;
- h: a uniform 1500-patch solution, elements h-refined by gathering, at element
  budgets of 2, 3, 4 and 8 times the base's elements and at the default (6);
- r: uniform meshes whose grid lines are moved toward the gradients and solved
  again (two rounds of ``refine_r``), one element per patch;
- discontinuity + h: ``discontinuity_mesh(patches=1500)`` (contacts and traced
  shadow lines), solved, then h-refined like the uniform one.

The error of an image is the relative L1 distance with radiance clamped at 1
(what a display shows): ``sum |min(a, 1) - min(r, 1)| / sum min(r, 1)``, over
every pixel and channel. The reference is the path-traced
``benchmarks/reference/cornell_reference.npy``; without it (``--standin``) a
fine radiosity solution is used (2500 patches, 22 500 gathered elements), which
shares the radiosity renderer's own biases and so flatters uniform meshes.

The acceptance check of the issue: at equal element count (``elements`` in the
stats), ``--patches 1500 --adaptive h --discontinuities`` has at most 0.7 times
the image error of a uniform mesh. The uniform mesh with the same number of
elements is solved directly (``--patches E``, E the discontinuity + h count).

Writes ``docs/images/meshing_error.png`` and prints a markdown table. Results
are cached in ``--cache`` (default /tmp/bench_meshing) by configuration.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from radiosity.formfactors import form_factors
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene
from radiosity.refine import refine_h, refine_r
from radiosity.meshing.discontinuity import discontinuity_lines, discontinuity_mesh
from radiosity.refine.gather import gather_elements
from radiosity.formfactors import hemicube_resolution
from radiosity.pipeline.runner import Settings, render_radiance
from radiosity.solvers import solve

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
REFERENCE = HERE / "reference" / "cornell_reference.npy"
PLOT = REPO / "docs" / "images" / "meshing_error.png"
BASE_PATCHES = 1500


def image_error(image: np.ndarray, reference: np.ndarray) -> float:
    """Relative L1 error with radiance clamped at 1."""
    a = np.minimum(np.asarray(image, dtype=np.float64), 1.0)
    b = np.minimum(np.asarray(reference, dtype=np.float64), 1.0)
    return float(np.abs(a - b).sum() / b.sum())


def resolution_for(mesh, settings: Settings) -> int:
    """The hemicube resolution the pipeline uses for this mesh."""
    return hemicube_resolution(settings.form_factors.resolution, mesh.n_patches)


def solve_mesh(mesh, settings: Settings):
    F = form_factors(mesh, settings.form_factors.method, resolution=resolution_for(mesh, settings))
    sol = solve(F, mesh.patch_reflectance, mesh.patch_emitted_radiosity, method=settings.solve.solver,
                tol=settings.solve.tol, areas=mesh.patch_area)
    return F, np.asarray(sol.radiosity, dtype=np.float64).reshape(mesh.n_patches, -1)


def render(scene, mesh, B, settings, Be=None):
    return render_radiance(scene, mesh, B / np.pi, settings, None if Be is None else Be / np.pi)


class Cache:
    def __init__(self, root: Path):
        self.root = root
        root.mkdir(parents=True, exist_ok=True)

    def get(self, key: str, make):
        path = self.root / f"{key}.npz"
        if path.exists():
            z = np.load(path)
            return z["image"], json.loads(str(z["info"]))
        t0 = time.perf_counter()
        image, info = make()
        info["seconds"] = round(time.perf_counter() - t0, 1)
        np.savez(path, image=image, info=json.dumps(info))
        return image, info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer points per curve")
    ap.add_argument("--check", action="store_true", help="only the acceptance comparison")
    ap.add_argument("--standin", action="store_true",
                    help="use a fine radiosity solution when the path-traced reference is missing")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/bench_meshing"))
    ap.add_argument("--plot", type=Path, default=PLOT)
    args = ap.parse_args(argv)

    scene = load_scene("cornell-box")
    settings = Settings()
    cache = Cache(args.cache)

    if REFERENCE.exists():
        reference = np.load(REFERENCE)
        ref_name = "path-traced reference (benchmarks/reference/cornell_reference.npy)"
    elif args.standin:
        def make_standin():
            m = mesh_scene(scene, patches=2500, element_split=3)
            _, B = solve_mesh(m, settings)
            Be = gather_elements(m, B, resolution=256, direct="exact")
            return render(scene, m, B, settings, Be), {"elements": m.n_elements}
        reference, _ = cache.get("standin", make_standin)
        ref_name = "radiosity stand-in (2500 patches, 22 500 gathered elements)"
    else:
        raise SystemExit(f"{REFERENCE} is missing (make it, or pass --standin)")

    rows = []

    def record(method, key, make):
        image, info = cache.get(key, make)
        err = image_error(image, reference)
        rows.append({"method": method, "elements": info["elements"],
                     "patches": info.get("patches"), "error": err,
                     "seconds": info.get("seconds")})
        print(f"  {method:>18}  {info['elements']:6d} elements  {info.get('patches', 0):6d} patches"
              f"  error {err:.4f}  ({info.get('seconds', 0)} s)", flush=True)
        return info, err

    # ---- the bases: uniform and discontinuity meshes at 1500 patches, solved
    def uniform(n):
        def make():
            m = mesh_scene(scene, patches=n)
            _, B = solve_mesh(m, settings)
            return render(scene, m, B, settings), {"elements": m.n_elements, "patches": m.n_patches}
        return make

    lines = None

    def dm_base():
        nonlocal lines
        if lines is None:
            lines = discontinuity_lines(scene)
        m = discontinuity_mesh(scene, patches=BASE_PATCHES, lines=lines)
        F, B = solve_mesh(m, settings)
        return m, F, B

    def with_h(base, factor):
        def make():
            m, F, B = base()
            if factor == 0:
                return render(scene, m, B, settings), {"elements": m.n_elements,
                                                        "patches": m.n_patches}
            budget = None if factor is None else int(factor * m.n_elements)
            m2, Be = refine_h(m, B, max_elements=budget,
                              resolution=resolution_for(m, settings))
            return render(scene, m2, B, settings, Be), {"elements": m2.n_elements,
                                                         "patches": m2.n_patches}
        return make

    def u_base():
        m = mesh_scene(scene, patches=BASE_PATCHES)
        F, B = solve_mesh(m, settings)
        return m, F, B

    def r_mesh(n, rounds=2):
        def make():
            m = mesh_scene(scene, patches=n)
            _, B = solve_mesh(m, settings)
            for _ in range(rounds):
                m = refine_r(scene, m, B, patches=n)
                _, B = solve_mesh(m, settings)
            return render(scene, m, B, settings), {"elements": m.n_elements, "patches": m.n_patches}
        return make

    print(f"reference: {ref_name}")
    # ---- the acceptance check
    print("acceptance: --patches 1500 --adaptive h --discontinuities vs uniform, equal elements")
    info_dh, err_dh = record("discontinuity + h", "dmh_default", with_h(dm_base, None))
    e = info_dh["elements"]
    info_u, err_u = record("uniform", f"uniform_{e}", uniform(e))
    ratio = err_dh / err_u
    print(f"  ratio {ratio:.3f} at {info_dh['elements']} vs {info_u['elements']} elements "
          f"(required <= 0.7)")
    if args.check:
        return 0 if ratio <= 0.7 else 1

    sizes = [500, 1500, 6000] if args.quick else [500, 1000, 1500, 3000, 6000, 9000, 12800]
    factors = [3] if args.quick else [2, 3, 4, 8]        # element budgets, times the base's
    print("uniform")
    for n in sizes:
        record("uniform", f"uniform_{n}", uniform(n))
    print("h (from 1500 uniform patches)")
    record("h", "uh_0", with_h(u_base, 0))
    for f in factors:
        record("h", f"uh_{f}", with_h(u_base, f))
    record("h", "uh_default", with_h(u_base, None))
    print("r (two rounds)")
    for n in sizes[:-2]:
        record("r", f"r_{n}", r_mesh(n))
    print("discontinuity + h (from 1500)")
    record("discontinuity + h", "dmh_0", with_h(dm_base, 0))
    for f in factors:
        record("discontinuity + h", f"dmh_{f}", with_h(dm_base, f))

    print()
    print("| method | elements | patches | image error | time s |")
    print("|---|---|---|---|---|")
    seen = set()
    for r in sorted(rows, key=lambda r: (r["method"], r["elements"])):
        k = (r["method"], r["elements"])
        if k in seen:
            continue
        seen.add(k)
        print(f"| {r['method']} | {r['elements']} | {r['patches']} | {r['error']:.4f} | "
              f"{r['seconds']} |")
    print(f"\nacceptance ratio: {ratio:.3f} ({err_dh:.4f} / {err_u:.4f} at "
          f"{info_dh['elements']} / {info_u['elements']} elements)")
    _plot(rows, args.plot, ref_name, (info_dh["elements"], err_dh))
    return 0


def _plot(rows, path: Path, ref_name: str, judged):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    style = {"uniform": ("k", "o"), "h": ("tab:blue", "s"), "r": ("tab:orange", "^"),
             "discontinuity + h": ("tab:red", "D")}
    for method, (color, marker) in style.items():
        pts = sorted({(r["elements"], r["error"]) for r in rows if r["method"] == method})
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, marker=marker, color=color, label=method)
    ax.plot(*judged, marker="*", color="tab:red", markersize=14, linestyle="none",
            label="--patches 1500 --adaptive h --discontinuities")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("elements")
    ax.set_ylabel("image error (relative L1, radiance clamped at 1)")
    ax.set_title(f"Cornell box, 256 x 256: error against the {ref_name.split(' (')[0]}",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
