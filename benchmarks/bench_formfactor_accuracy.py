"""Where the hemicube fails: its form factors against closed forms, as markdown tables.

    python benchmarks/bench_formfactor_accuracy.py [--quick] [--trials 32] [--no-exact]

Every number is a *signed relative error* ``F_method / F_true - 1`` of a
surface-to-surface view factor (the area-weighted aggregate of patch rows,
``sum_i A_i sum_j F_ij / A_S``), except where a table says otherwise. The
sections:

A. resolution x subdivision: unit squares facing each other at distance 1 and
   at right angles sharing an edge (Howell C-11, C-14), the whole scene meshed
   with ``max_edge``. Cells with senders x res^2 > 110 x 1024^2 and the exact
   method above 1600 patches are skipped to keep the run short (``--full``
   runs them: several minutes more). The "res -> inf" column is Lambert's
   formula from each sender patch's centroid: the value the hemicube converges
   to, whose error is the one-point-per-patch (midpoint rule) error alone.
B. close plates: unit squares at distance 0.05 .. 1, the sender one patch or
   pre-split into k x k patches (the receiver stays one patch: for the
   hemicube only the sender's subdivision matters).
C. small receivers: a square of side s at distance 1 seen from a (nearly)
   differential sender, s = 0.3 .. 0.003; against Lambert's formula from the
   sender's centre (what one hemicube estimates), aligned with the pixel grid
   and at random offsets and rotations (aliasing spread). C3 runs the
   ray-cast hemicube (rotated, jittered) on the aligned case, C4 shows the
   reciprocity fix for a large sender and a small receiver.
D. exact per-pixel delta form factors against the midpoint (Cohen-Greenberg)
   formula.

If ``radiosity.formfactors.exact`` imports, its ``exact_form_factors`` is run on
the same cases (columns marked "exact"). Its output is float32, so errors
below about 1e-7 are rounding.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from radiosity.formfactors import HemicubeRows, closed_forms, delta_form_factors, lambert
from radiosity.formfactors.aggregate import surface_view_factors
from radiosity.meshing import mesh_scene
from radiosity.scene import Material, Scene, Surface

try:  # the reference method (another module; optional)
    from radiosity.formfactors.exact import exact_form_factors
except Exception as exc:  # pragma: no cover - depends on the checkout
    exact_form_factors = None
    EXACT_IMPORT_ERROR = f"{type(exc).__name__}: {exc}"
else:
    EXACT_IMPORT_ERROR = None

try:  # the ray-cast hemicube (Embree; optional)
    from radiosity.formfactors.raycast import raycast_form_factors
except Exception:  # pragma: no cover - depends on the checkout
    raycast_form_factors = None

RESOLUTIONS = [32, 64, 128, 256, 512, 1024]
MAX_EDGES = [0.5, 0.25, 0.1, 0.05, 0.025]

FLOOR = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)      # z = 0, normal +z
WALL = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float)       # x = 0, normal +x


def ceiling(d, side=1.0):
    """Square [0, side]^2 at height d, facing down (-z)."""
    return np.array([[0, 0, d], [0, side, d], [side, side, d], [side, 0, d]], float)


def scene_of(*surfaces):
    """A scene with one surface per polygon list (first = sender, second = receiver)."""
    return Scene([Surface.from_polygons(f"s{k}", "m", polys) for k, polys in enumerate(surfaces)],
                 {"m": Material("m")})


def split_square(poly, k):
    """A planar quad cut into k x k quads (bilinear), same orientation."""
    p0, p1, p2, p3 = poly
    out = []
    t = np.linspace(0.0, 1.0, k + 1)
    for a in range(k):
        for b in range(k):
            def at(u, v):
                return (1 - u) * (1 - v) * p0 + u * (1 - v) * p1 + u * v * p2 + (1 - u) * v * p3
            out.append(np.array([at(t[a], t[b]), at(t[a + 1], t[b]),
                                 at(t[a + 1], t[b + 1]), at(t[a], t[b + 1])]))
    return out


def hemicube_factor(mesh, res, delta="exact", sender=0, receiver=1):
    """Surface factor sender -> receiver from hemicube rows of the sender's patches."""
    senders = np.flatnonzero(mesh.patch_surface == sender)
    hc = HemicubeRows(mesh, res, delta)
    cols = mesh.patch_surface == receiver
    total = 0.0
    for start in range(0, len(senders), 256):        # dense rows: bound the memory
        chunk = senders[start:start + 256]
        rows = hc.rows_dense(chunk)[:, cols].astype(np.float64)
        total += float((mesh.patch_area[chunk] * rows.sum(axis=1)).sum())
    return total / float(mesh.patch_area[senders].sum())


def centroid_factor(mesh, sender=0, receiver=1):
    """The hemicube's limit as res -> infinity: Lambert's formula from each sender centroid.

    No occlusion (the cases that use it have none); rows are area-averaged as above.
    """
    senders = np.flatnonzero(mesh.patch_surface == sender)
    cells = mesh.patches[mesh.patch_surface == receiver]
    F = lambert.point_to_polygons(mesh.patch_centroid[senders], mesh.patch_normal[senders],
                                   mesh.vertices, cells)
    F = np.clip(F, 0.0, None).sum(axis=1)
    a = mesh.patch_area[senders]
    return float((a * F).sum() / a.sum())


def raycast_factor(mesh, res, seed=0, sender=0, receiver=1):
    F = raycast_form_factors(mesh, res, seed=seed)
    return float(surface_view_factors(mesh, F)[sender, receiver])


def exact_factor(mesh, sender=0, receiver=1):
    F = exact_form_factors(mesh)
    return float(surface_view_factors(mesh, F)[sender, receiver])


def fmt(x):
    if x is None:
        return "—"
    if isinstance(x, str):
        return x
    if x == 0:
        return "0"
    return f"{x:+.1e}"


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append("| " + " | ".join(str(c) for c in r) + " |")
    print("\n".join(lines))
    print()


# --------------------------------------------------------------------------
# A. resolution x subdivision
# --------------------------------------------------------------------------

def section_a(args):
    print("## A. Resolution x subdivision (hemicube, exact delta form factors)\n")
    cases = [("parallel unit squares, distance 1", ceiling(1.0),
              float(closed_forms.parallel_rectangles(1.0, 1.0, 1.0))),
             ("perpendicular unit squares sharing an edge", WALL,
              float(closed_forms.perpendicular_rectangles(1.0, 1.0, 1.0)))]
    budget = math.inf if args.full else 110 * 1024 ** 2     # senders x res^2
    for title, receiver, ref in cases:
        print(f"### {title}: F = {ref:.6f}\n")
        header = (["max_edge", "sender patches"] + [f"res {r}" for r in args.resolutions]
                  + ["res -> inf (centroid rule)"])
        if exact_form_factors is not None and not args.no_exact:
            header.append("exact method")
        rows = []
        for me in args.max_edges:
            mesh = mesh_scene(scene_of([FLOOR], [receiver]), max_edge=me)
            ns = int((mesh.patch_surface == 0).sum())
            row = [me, ns]
            for res in args.resolutions:
                if ns * res * res > budget:
                    row.append("(skipped)")
                    continue
                row.append(fmt(hemicube_factor(mesh, res) / ref - 1))
            row.append(fmt(centroid_factor(mesh) / ref - 1))
            if exact_form_factors is not None and not args.no_exact:
                row.append(fmt(exact_factor(mesh) / ref - 1) if mesh.n_patches <= 1600 or args.full
                           else "(skipped)")
            rows.append(row)
        table(header, rows)


# --------------------------------------------------------------------------
# B. close plates
# --------------------------------------------------------------------------

def section_b(args):
    res = 256
    print(f"## B. Close parallel plates (unit squares, hemicube res {res})\n")
    print("The receiver is one patch; the sender is one patch or k x k patches.\n")
    splits = [1, 4, 16]
    header = (["distance d", "F true", "sender 1 patch (F)"] + [f"k = {k}" for k in splits[1:]]
              + ["k = ceil(2/d) (patch ~ d/2)"])
    use_exact = exact_form_factors is not None and not args.no_exact
    if use_exact:
        header.append("exact method, 1 patch")
    rows = []
    for d in args.distances:
        ref = float(closed_forms.parallel_rectangles(1.0, 1.0, d))
        row = [d, f"{ref:.5f}"]
        for k in splits + [math.ceil(2 / d - 1e-9)]:
            mesh = mesh_scene(scene_of(split_square(FLOOR, k), [ceiling(d)]), max_edge=1.0)
            f = hemicube_factor(mesh, res)
            cell = fmt(f / ref - 1)
            row.append(cell if k > 1 else cell + f" (F={f:.4f})")
        if use_exact:
            mesh = mesh_scene(scene_of([FLOOR], [ceiling(d)]), max_edge=1.0)
            row.append(fmt(exact_factor(mesh) / ref - 1))
        rows.append(row)
    table(header, rows)


# --------------------------------------------------------------------------
# C. small receivers
# --------------------------------------------------------------------------

EPS = 1e-4   # the sender: a square of side 2 EPS at the origin, facing +z


def _tiny_sender():
    e = EPS
    return np.array([[-e, -e, 0], [e, -e, 0], [e, e, 0], [-e, e, 0]], float)


def _small_receiver(s, d, cx, cy, theta):
    """Square of side s centred at (cx, cy, d), rotated by theta about z, facing down."""
    h = 0.5 * s
    c, si = math.cos(theta), math.sin(theta)
    pts = [(-h, -h), (h, -h), (h, h), (-h, h)]                      # CCW from above
    poly = np.array([[cx + c * x - si * y, cy + si * x + c * y, d] for x, y in pts])
    return poly[::-1].copy()                                         # CCW from below


def _point_reference(mesh, receiver_poly):
    p = mesh.patch_centroid[0]
    return lambert.point_to_polygon(p, [0, 0, 1.0], receiver_poly)


def section_c(args):
    d = 1.0
    sizes = args.sizes
    rng = np.random.default_rng(12345)
    placements = [(rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(0, math.pi / 2))
                  for _ in range(args.trials)]
    print(f"## C. Small receivers: a square of side s at distance {d:g} from a point-like sender\n")
    print("Reference: Lambert's formula from the sender's centre to the square (exactly what one\n"
          "hemicube estimates, so only the rasterization error remains). Covered top-face pixels\n"
          "~ (s res / 2)^2.\n")
    # C1: aligned and centred
    print("### C1. Centred over the sender, edges aligned with the pixel grid\n")
    header = ["s/d"] + [f"res {r}" for r in args.resolutions] + ["pixels @256"]
    rows = []
    for s in sizes:
        poly = _small_receiver(s, d, 0.0, 0.0, 0.0)
        mesh = mesh_scene(scene_of([_tiny_sender()], [poly]), max_edge=1.0)
        ref = _point_reference(mesh, poly)
        row = [s / d] + [fmt(hemicube_factor(mesh, r) / ref - 1) for r in args.resolutions]
        row.append(f"{(s * 256 / 2) ** 2:.3g}")
        rows.append(row)
    table(header, rows)

    # C2: random placements
    print(f"### C2. {args.trials} random placements (offset in [-0.25, 0.25]^2, rotation in "
          "[0, 90) deg)\n")
    print("Each cell: RMS relative error, [min, max], and the fraction of placements where the\n"
          "receiver got no pixel at all (F = 0).\n")
    errs = {}            # (s, res) -> array of errors
    exact_errs = {}
    use_exact = exact_form_factors is not None and not args.no_exact
    for s in sizes:
        for cx, cy, th in placements:
            poly = _small_receiver(s, d, cx, cy, th)
            mesh = mesh_scene(scene_of([_tiny_sender()], [poly]), max_edge=1.0)
            ref = _point_reference(mesh, poly)
            for r in args.resolutions:
                errs.setdefault((s, r), []).append(hemicube_factor(mesh, r) / ref - 1)
            if use_exact:
                exact_errs.setdefault(s, []).append(exact_factor(mesh) / ref - 1)
    header = ["s/d"] + [f"res {r}" for r in args.resolutions]
    if use_exact:
        header.append("exact method (max abs)")
    rows = []
    for s in sizes:
        row = [s / d]
        for r in args.resolutions:
            e = np.array(errs[(s, r)])
            miss = np.mean(e == -1.0)
            cell = f"{np.sqrt(np.mean(e ** 2)):.1e} [{e.min():+.0e}, {e.max():+.0e}]"
            if miss > 0:
                cell += f" miss {100 * miss:.0f}%"
            row.append(cell)
        if use_exact:
            row.append(f"{np.abs(exact_errs[s]).max():.1e}")
        rows.append(row)
    table(header, rows)

    # C3: ray-cast hemicube (rotated, jittered) on the aligned case
    if raycast_form_factors is not None and not args.no_raycast:
        res = 128
        seeds = range(args.raycast_seeds)
        print(f"### C3. Ray-cast hemicube (random turn about the normal, jittered rays), "
              f"res {res}, centred and aligned as in C1\n")
        print(f"Over {len(seeds)} seeds: mean error (the bias), RMS, and the fraction of seeds "
              "that missed the receiver.\n")
        header = ["s/d", "rasterized (C1)", "ray-cast mean", "ray-cast RMS", "ray-cast miss",
                  "pixels"]
        rows = []
        for s in sizes:
            poly = _small_receiver(s, d, 0.0, 0.0, 0.0)
            mesh = mesh_scene(scene_of([_tiny_sender()], [poly]), max_edge=1.0)
            ref = _point_reference(mesh, poly)
            e = np.array([raycast_factor(mesh, res, seed) / ref - 1 for seed in seeds])
            rows.append([s / d, fmt(hemicube_factor(mesh, res) / ref - 1), fmt(float(e.mean())),
                         f"{np.sqrt(np.mean(e ** 2)):.1e}", f"{100 * np.mean(e == -1):.0f}%",
                         f"{(s * res / 2) ** 2:.3g}"])
        table(header, rows)

    # C4: large sender, small receiver: direct vs reciprocity
    res = 256
    k = 8
    print(f"### C4. Fix by reciprocity: unit-square sender ({k} x {k} patches) to a centred small "
          f"square at distance 1 (res {res})\n")
    print("Direct: the sender's hemicubes see the small square (undersampled). Reciprocity:\n"
          "F_big->small = (A_small / A_big) F_small->big, with F_small->big from the small\n"
          "patch's hemicube, which sees the large square as many pixels. Reference: 8 x 8\n"
          "Gauss-Legendre over the small square of Lambert's formula to the large one.\n")
    gx, gw = np.polynomial.legendre.leggauss(8)
    gx, gw = 0.5 * (gx + 1), 0.5 * gw
    header = ["s", "F big->small true", "direct", "via reciprocity"]
    if use_exact:
        header.append("exact method")
    rows = []
    big = FLOOR - [0.5, 0.5, 0.0]
    for s in sizes:
        small = _small_receiver(s, 1.0, 0.0, 0.0, 0.3)
        # reference F_small->big: average of the point factor over the small square
        c0 = small[0]
        eu, ev = small[1] - small[0], small[3] - small[0]
        acc = 0.0
        for a, wa in zip(gx, gw):
            for b, wb in zip(gx, gw):
                acc += wa * wb * lambert.point_to_polygon(c0 + a * eu + b * ev, [0, 0, -1.0], big)
        ref = s * s * acc          # A_small / A_big * F_small->big, A_big = 1
        mesh = mesh_scene(scene_of(split_square(big, k), [small]), max_edge=1.0)
        direct = hemicube_factor(mesh, res, sender=0, receiver=1)
        back = hemicube_factor(mesh, res, sender=1, receiver=0)
        recip = mesh.surface_area()[1] / mesh.surface_area()[0] * back
        row = [s, f"{ref:.4e}", fmt(direct / ref - 1), fmt(recip / ref - 1)]
        if use_exact:
            row.append(fmt(exact_factor(mesh) / ref - 1))
        rows.append(row)
    table(header, rows)


# --------------------------------------------------------------------------
# D. exact vs midpoint delta form factors
# --------------------------------------------------------------------------

def _closed_cube():
    c = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    faces = [[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [3, 2, 6, 7], [0, 3, 7, 4], [1, 5, 6, 2]]
    return scene_of(*[[c[f]] for f in faces])


def section_d(args):
    print("## D. Exact per-pixel delta form factors vs the midpoint (Cohen-Greenberg) formula\n")
    print("Sum of the delta form factors (1 is closure), the largest per-pixel relative\n"
          "difference, the largest deviation of a row sum from 1 in a closed unit cube (96\n"
          "patches), and the parallel / perpendicular unit-square errors at max_edge 0.1.\n")
    cube = mesh_scene(_closed_cube(), max_edge=0.26)
    par = mesh_scene(scene_of([FLOOR], [ceiling(1.0)]), max_edge=0.1)
    per = mesh_scene(scene_of([FLOOR], [WALL]), max_edge=0.1)
    f_par = float(closed_forms.parallel_rectangles(1.0, 1.0, 1.0))
    f_per = float(closed_forms.perpendicular_rectangles(1.0, 1.0, 1.0))
    header = ["res", "sum mid - 1", "max abs(mid/exact - 1)", "cube rows: exact", "cube rows: mid",
              "parallel: exact", "parallel: mid", "perp.: exact", "perp.: mid"]
    rows = []
    for res in [r for r in args.resolutions if r <= 512]:
        ex = delta_form_factors(res, "exact")
        mid = delta_form_factors(res, "midpoint")
        row = [res, fmt(mid.sum() - 1), f"{np.abs(mid / ex - 1).max():.1e}"]
        for delta in ("exact", "midpoint"):
            R = HemicubeRows(cube, res, delta).rows_dense(np.arange(cube.n_patches))
            row.append(f"{np.abs(R.astype(np.float64).sum(axis=1) - 1).max():.1e}")
        for mesh, ref in ((par, f_par), (per, f_per)):
            for delta in ("exact", "midpoint"):
                row.append(fmt(hemicube_factor(mesh, res, delta) / ref - 1))
        rows.append(row)
    table(header, rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer resolutions and trials")
    ap.add_argument("--full", action="store_true", help="run the skipped large cells of A")
    ap.add_argument("--trials", type=int, default=32, help="random placements in C2")
    ap.add_argument("--no-exact", action="store_true", help="skip the exact method")
    ap.add_argument("--no-raycast", action="store_true", help="skip the ray-cast hemicube (C3)")
    ap.add_argument("--raycast-seeds", type=int, default=32)
    ap.add_argument("--sections", default="ABCD")
    args = ap.parse_args()
    args.resolutions = [32, 128, 512] if args.quick else RESOLUTIONS
    args.max_edges = [0.5, 0.1, 0.05] if args.quick else MAX_EDGES
    args.distances = [1.0, 0.5, 0.2, 0.1, 0.05]
    args.sizes = [0.3, 0.1, 0.03, 0.01, 0.003]
    if args.quick:
        args.trials = min(args.trials, 8)

    # warm up numba (compiled kernels are cached on disk, but loading costs a little)
    warm = mesh_scene(scene_of([FLOOR], [ceiling(1.0)]), max_edge=1.0)
    hemicube_factor(warm, 16)
    if exact_form_factors is not None and not args.no_exact:
        exact_factor(warm)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    if EXACT_IMPORT_ERROR:
        print(f"exact method unavailable ({EXACT_IMPORT_ERROR}); its columns are left out")
    print()
    t0 = time.perf_counter()
    for sec, fn in (("A", section_a), ("B", section_b), ("C", section_c), ("D", section_d)):
        if sec in args.sections:
            t = time.perf_counter()
            fn(args)
            print(f"_section {sec}: {time.perf_counter() - t:.1f} s_\n")
    print(f"_total: {time.perf_counter() - t0:.1f} s_")


if __name__ == "__main__":
    main()
