"""Speed of the three form factor methods, how far from their floors, and a peer.

    python benchmarks/bench_formfactor_methods.py [--full] [--big] [--sections 1 2 3]
                                                  [--max-config-s 180] [--budget-s 200]

Prints markdown tables:

1. ``radiosity.formfactors.form_factors`` on the Cornell box at N = 1000 and 5000
   patches (``--big``: also the hemicube at res 128 on 20000): hemicube (res 256,
   128), raycast (res 64, 128) and exact. Rows per second, total time (wall and
   CPU: ``time.process_time`` counts every thread of the process, so on a shared
   machine it is the steadier measure of the work done), nonzeros, CSR bytes,
   peak RSS during the call (Linux: VmHWM, reset through /proc/self/clear_refs
   before each call; elsewhere the process-wide ru_maxrss) and the accuracy of
   the surface aggregates against the exact method at the same N. Every
   configuration is first *estimated* from a few rows (hemicube:
   ``HemicubeRows.rows_dense`` on rows spread over the mesh; raycast and exact:
   the first blocks of the real call, stopped from its progress callback), and
   not run but reported as "est." when the estimate exceeds ``--max-config-s``
   (3 minutes) or what is left of ``--budget-s`` (section 1's wall-clock budget;
   ``--full`` lifts it, keeping the per-configuration cap).
2. The floors: hemicube pixels (3 res^2 per patch) and rays the work needs, the
   cost of merely touching a pixel (a numba kernel doing the minimum per pixel:
   clear, one depth test, one accumulation), Embree's raw rate for random rays in
   the Cornell box (raw ``scene.run`` on float32 arrays, ``RayScene.intersect``
   and ``RayScene.occluded32``, in chunks of 1M), and each measured run set
   against them.
3. pyviewfactor (``pip install pyviewfactor``, a benchmark-only dependency) beside
   the exact method: unit squares facing each other and at right angles, meshed
   with max_edge 0.25 and 0.1, and the Cornell box at ~100 and ~1000 patches with
   and without occlusion. Time, patch-level agreement, and the surface aggregate
   against the closed forms (Howell C-11, C-14).

Numba compilation is excluded (warm-up on tiny meshes first; pyviewfactor's
kernels are not cached on disk, its compile time is printed separately).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import sys
import time

import numba as nb
import numpy as np

from radiosity.formfactors import HemicubeRows, form_factors, surface_view_factors
from radiosity.formfactors import closed_forms
from radiosity.formfactors.exact import exact_form_factors
from radiosity.formfactors.raycast import raycast_form_factors
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene
from radiosity.rays import RayScene
from radiosity.scene import Material, Scene, Surface

CONFIGS = [("exact", None), ("hemicube", 128), ("hemicube", 256), ("raycast", 64),
           ("raycast", 128)]
ACC_THRESHOLD = 0.02          # accuracy over surface pairs with F_exact > this


# --------------------------------------------------------------------------
# measuring
# --------------------------------------------------------------------------

def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _rss_mb(key: str = "VmHWM") -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class Measure:
    """Wall time, CPU time (all threads) and peak RSS of a block."""

    def __enter__(self):
        self.peak_ok = _reset_peak()
        self.rss0 = _rss_mb("VmRSS")
        self.t0 = time.perf_counter()
        self.c0 = time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.t0
        self.cpu = time.process_time() - self.c0
        self.peak = _rss_mb("VmHWM")
        return False


class CountingRayScene(RayScene):
    """A RayScene that counts the rays it traces and the time spent tracing them."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.rays = 0
        self.wall = 0.0
        self.cpu = 0.0

    def _tick(self, fn, n, *a, **k):
        t, c = time.perf_counter(), time.process_time()
        out = fn(*a, **k)
        self.wall += time.perf_counter() - t
        self.cpu += time.process_time() - c
        self.rays += n
        return out

    def intersect(self, origins, directions, *a, **k):
        return self._tick(super().intersect, len(origins), origins, directions, *a, **k)

    def occluded32(self, origins, directions, tfar):
        return self._tick(super().occluded32, len(origins), origins, directions, tfar)


class _Stop(Exception):
    pass


def fmt_s(x):
    if x is None:
        return "—"
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}"
    return f"{x:.2f}"


def fmt_e(x):
    return "—" if x is None else f"{x:.1e}"


def table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(str(c) for c in r) + " |")
    print()


def load_note():
    try:
        la = os.getloadavg()
        return f"load average {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f}"
    except OSError:
        return "load average n/a"


def label(method, res):
    return method if res is None else f"{method} {res}"


# --------------------------------------------------------------------------
# section 1: the three methods on the Cornell box
# --------------------------------------------------------------------------

def estimate_hemicube(mesh, res, k=24):
    """Setup plus per-row time from ``k`` rows spread over the mesh, scaled to all rows."""
    n = mesh.n_patches
    with Measure() as m0:
        hc = HemicubeRows(mesh, res)
    sample = np.unique(np.linspace(0, n - 1, min(n, k)).astype(np.int64))
    with Measure() as m1:
        hc.rows_dense(sample)
    per_w, per_c = m1.wall / len(sample), m1.cpu / len(sample)
    # matrix() sizes its arrays from a 48-row sample first: 48 rows more
    rows = n + 48
    return (m0.wall + per_w * rows, m0.cpu + per_c * rows, m0.wall + m1.wall,
            f"{len(sample)} rows")


def estimate_by_progress(call, n, min_rows, min_calls=2):
    """Run ``call(progress)`` until ``min_rows`` rows and ``min_calls`` callbacks, then stop.

    The time to the first callback is taken as setup plus that block; later
    blocks give the per-row rate. Returns (wall, cpu) estimates of the full call
    up to its last progress callback, and the probe's own wall time.
    """
    marks = []
    t0, c0 = time.perf_counter(), time.process_time()

    def progress(k):
        done = (marks[-1][0] if marks else 0) + k
        marks.append((done, time.perf_counter() - t0, time.process_time() - c0))
        if done >= min(n, min_rows) and len(marks) >= min_calls:
            raise _Stop

    try:
        call(progress)
    except _Stop:
        pass
    spent = time.perf_counter() - t0
    if len(marks) < 2 or marks[-1][0] >= n:
        return marks[-1][1], marks[-1][2], spent     # it finished: that is the time
    (r0, w0, u0), (r1, w1, u1) = marks[0], marks[-1]
    per_w, per_c = (w1 - w0) / (r1 - r0), (u1 - u0) / (r1 - r0)
    return w0 + per_w * (n - r0), u0 + per_c * (n - r0), spent


def estimate(mesh, method, res, state):
    n = mesh.n_patches
    if method == "hemicube":
        return estimate_hemicube(mesh, res)
    if method == "raycast":
        per = max(1, (1 << 20) // (3 * res * res))
        w, c, spent = estimate_by_progress(
            lambda p: raycast_form_factors(mesh, res, progress=p), n, 3 * per, 3)
        return w, c, spent, f"{3 * per} rows"
    # exact: progress comes after each 256-row block of the unoccluded integrals;
    # the visibility rays follow. Their share is taken from the last measured run.
    w, c, spent = estimate_by_progress(lambda p: exact_form_factors(mesh, progress=p), n,
                                       512, 2)
    share = state.get("exact_share")
    if share is None:
        share, how = (2.0, "x2 for visibility (guess)")
    else:
        how = f"x{share[0]:.2f} for visibility (share at N={share[2]})"
        share = share[0]
    return w * share, c * share, spent, f"2 blocks, {how}"


def run_config(mesh, method, res):
    """Run one configuration; returns (F, Measure, extra)."""
    extra = {}
    marks = []

    def progress(k):
        marks.append(time.perf_counter())

    with Measure() as m:
        if method == "hemicube":
            F = form_factors(mesh, "hemicube", resolution=res)
        elif method == "raycast":
            rs = CountingRayScene(mesh.vertices, mesh.patches)
            F = raycast_form_factors(mesh, res, ray_scene=rs)
        else:
            rs = CountingRayScene(mesh.vertices, mesh.patches)
            F = exact_form_factors(mesh, ray_scene=rs, progress=progress)
    if method != "hemicube":
        extra.update(rays=rs.rays, ray_wall=rs.wall, ray_cpu=rs.cpu)
    if method == "exact" and marks:
        extra["unoccluded_wall"] = marks[-1] - m.t0
    return F, m, extra


def accuracy(S, S_ref):
    if S_ref is None:
        return None, None
    mask = S_ref > ACC_THRESHOLD
    d = np.abs(S - S_ref)[mask]
    return float(d.max()), float((d / S_ref[mask]).max())


def section1(args, scene):
    print("## 1. The three methods on the Cornell box\n")
    print(f"{load_note()} at the start; {os.cpu_count()} cores. Times in seconds; "
          "CPU = time.process_time (all threads). \"est.\" rows were not run: "
          "their times are extrapolated from the first rows.\n")
    sizes = list(args.patches)
    if args.big:
        sizes.append(20000)
    budget = math.inf if args.full else args.budget_s
    t_start = time.perf_counter()
    rss_start = _rss_mb("VmRSS")
    results = []
    state = {}
    header = ["N", "method", "rows/s", "wall s", "CPU s", "nnz", "CSR MB", "peak RSS MB",
              "max abs diff", "max rel diff"]
    rows = []
    for N in sizes:
        mesh = mesh_scene(scene, patches=N)
        n = mesh.n_patches
        configs = [("hemicube", 128)] if N >= 20000 else CONFIGS
        S_ref = None
        for method, res in configs:
            est_w, est_c, spent, how = estimate(mesh, method, res, state)
            elapsed = time.perf_counter() - t_start
            rec = dict(N=n, method=method, res=res, est_wall=est_w, est_cpu=est_c)
            reason = None
            if est_w > args.max_config_s:
                reason = f"est. > {args.max_config_s:.0f} s"
            elif elapsed + est_w > budget:
                reason = "est., over budget (--full runs it)"
            if reason:
                rec["estimated"] = True
                results.append(rec)
                rows.append([n, label(method, res), f"{n / est_w:.0f} (est.)",
                             f"{fmt_s(est_w)} ({reason})", f"{fmt_s(est_c)} (est.)",
                             "—", "—", "—", "—", "—"])
                print(f"<!-- {label(method, res)} N={n}: estimated from {how} -->",
                      file=sys.stderr)
                continue
            F, m, extra = run_config(mesh, method, res)
            S = surface_view_factors(mesh, F)
            csr = F.data.nbytes + F.indices.nbytes + F.indptr.nbytes
            if method == "exact":
                S_ref = S
                if "unoccluded_wall" in extra:
                    state["exact_share"] = (m.wall / extra["unoccluded_wall"], None, n)
                acc = (None, None)
            else:
                acc = accuracy(S, S_ref)
            rec.update(estimated=False, wall=m.wall, cpu=m.cpu, nnz=F.nnz, csr=csr,
                       peak=m.peak, peak_ok=m.peak_ok, rss0=m.rss0, **extra)
            results.append(rec)
            a_abs = "(reference)" if method == "exact" else (
                fmt_e(acc[0]) if S_ref is not None else "no exact at this N")
            a_rel = "" if method == "exact" else fmt_e(acc[1]) if S_ref is not None else ""
            rows.append([n, label(method, res), f"{n / m.wall:.0f}", fmt_s(m.wall),
                         fmt_s(m.cpu), f"{F.nnz:,}", f"{csr / 2 ** 20:.1f}",
                         f"{m.peak:.0f}", a_abs, a_rel])
            print(f"<!-- {label(method, res)} N={n}: est. {est_w:.1f} s wall / "
                  f"{est_c:.1f} s CPU from {how}, measured {m.wall:.1f} / {m.cpu:.1f} -->",
                  file=sys.stderr)
            del F
    table(header, rows)
    print(f"Accuracy: surface-to-surface aggregates (surface_view_factors) against the "
          f"exact method at the same N, over surface pairs with F_exact > {ACC_THRESHOLD}. "
          f"Peak RSS is the process's high-water mark during the call "
          f"({'reset before each call' if _reset_peak() else 'process-wide, never reset'}); "
          f"the process held {rss_start:.0f} MB before the first call "
          f"(imports, warm-up) and {_rss_mb('VmRSS'):.0f} MB after the last. "
          f"Section 1 took {time.perf_counter() - t_start:.0f} s wall; {load_note()}.\n")
    return results


# --------------------------------------------------------------------------
# section 2: floors
# --------------------------------------------------------------------------

@nb.njit(parallel=True)
def _touch_pixels(nrows, pattern, dff, out):
    """The least a hemicube row can do per pixel: clear it, one depth test, one sum."""
    npix = dff.shape[0]
    for k in nb.prange(nrows):
        item = np.empty(npix, np.int64)
        z = np.empty(npix)
        for p in range(npix):
            item[p] = -1
            z[p] = 0.0
        inv = 1.0
        for p in range(npix):
            if inv > z[p]:
                z[p] = inv
                item[p] = pattern[p]
            inv += 1e-9
        for p in range(npix):
            j = item[p]
            if j >= 0:
                out[k, j] += dff[p]


def pixel_cost(res, ncols, nrows=64):
    """CPU and wall seconds per touched pixel of the floor kernel."""
    from radiosity.formfactors import delta_form_factors
    dff = delta_form_factors(res).astype(np.float64)
    npix = len(dff)
    pattern = ((np.arange(npix) // 37) % ncols).astype(np.int64)   # runs, like a raster
    out = np.zeros((2, ncols), np.float32)
    _touch_pixels(2, pattern, dff, out)                            # compile
    best = None
    for _ in range(3):
        out = np.zeros((nrows, ncols), np.float32)
        with Measure() as m:
            _touch_pixels(nrows, pattern, dff, out)
        pix = nrows * npix
        cand = (m.cpu / pix, m.wall / pix)
        best = cand if best is None or cand[0] < best[0] else best
    return best


def ray_rates(mesh, n_chunks=4, chunk=1 << 20, seed=0):
    """Rays per CPU second and per wall second for random rays in the scene."""
    rs = RayScene(mesh.vertices, mesh.patches)
    rng = np.random.default_rng(seed)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    o = lo + rng.random((chunk, 3)) * (hi - lo)
    d = rng.normal(size=(chunk, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    far = np.full(chunk, np.float32(np.linalg.norm(hi - lo)))
    hits = np.count_nonzero(rs._scene.run(o32, d32, query="INTERSECT") >= 0)   # warm
    out = {}
    tests = {
        "Embree raw (scene.run INTERSECT, float32 in)":
            lambda: rs._scene.run(o32, d32, dists=np.full(chunk, np.inf, np.float32),
                                  query="INTERSECT", output=1),
        "RayScene.intersect (cell, t, front side)": lambda: rs.intersect(o, d),
        "RayScene.occluded32 (segments of the box diagonal)":
            lambda: rs.occluded32(o32, d32, far),
    }
    for name, fn in tests.items():
        with Measure() as m:
            for _ in range(n_chunks):
                fn()
        out[name] = (n_chunks * chunk / m.cpu, n_chunks * chunk / m.wall)
    return out, hits / chunk


def section2(args, scene, results):
    print("## 2. Floors: pixels, rays and what they cost here\n")
    print(f"{load_note()}.\n")
    rates = {}
    rrows = []
    for N in args.patches:
        mesh = mesh_scene(scene, patches=N)
        r, hit = ray_rates(mesh)
        rates[mesh.n_patches] = r
        for name, (rc, rw) in r.items():
            rrows.append([mesh.n_patches, name, f"{rc / 1e6:.2f}", f"{rw / 1e6:.2f}"])
    print("Embree, 4 chunks of 1M random rays (origins uniform in the box's bounding box, "
          f"directions uniform on the sphere; {hit:.0%} hit something):\n")
    table(["N", "query", "M rays / CPU s", "M rays / wall s"], rrows)

    pcost = {}
    prow = []
    for res in (128, 256):
        c, w = pixel_cost(res, 1000)
        pcost[res] = (c, w)
        prow.append([res, f"{3 * res * res:,}", f"{c * 1e9:.2f}", f"{w * 1e9:.2f}"])
    print("Touching a hemicube pixel: a numba kernel that, per pixel, clears the item and "
          "depth buffers, makes one depth test and write, and adds the delta form factor "
          "to a dense row (64 rows, 1000 columns, parallel like the real kernel); no "
          "projection, no clipping, no overdraw:\n")
    table(["res", "pixels per row", "ns / pixel (CPU)", "ns / pixel (wall)"], prow)

    rows = []
    for rec in results:
        n, method, res = rec["N"], rec["method"], rec["res"]
        est = rec.get("estimated")
        cpu = rec["est_cpu"] if est else rec["cpu"]
        tag = " (est.)" if est else ""
        rate = rates.get(n) or next(iter(rates.values()))
        if method == "hemicube":
            work = n * 3 * res * res
            floor = work * pcost[res][0]
            rows.append([n, label(method, res), f"{work:.2e} pixels",
                         f"{cpu * 1e9 / work:.2f} ns/pixel{tag}", fmt_s(floor),
                         fmt_s(cpu) + tag, f"{cpu / floor:.1f}x", "—"])
        elif method == "raycast":
            work = n * 3 * res * res
            raw = rate["Embree raw (scene.run INTERSECT, float32 in)"][0]
            floor = work / raw
            share = "—" if est else f"{rec['ray_cpu'] / cpu:.0%}"
            rows.append([n, label(method, res), f"{work:.2e} rays",
                         f"{work / cpu / 1e6:.2f} M rays/CPU s{tag}", fmt_s(floor),
                         fmt_s(cpu) + tag, f"{cpu / floor:.1f}x", share])
        else:
            if est:
                rows.append([n, "exact", "—", "—", "—", fmt_s(cpu) + tag, "—", "—"])
                continue
            work = rec["rays"]
            occ = rate["RayScene.occluded32 (segments of the box diagonal)"][0]
            floor = work / occ
            rows.append([n, "exact", f"{work:.2e} visibility rays",
                         f"{work / rec['ray_cpu'] / 1e6:.2f} M rays/CPU s in Embree",
                         fmt_s(floor) + " (rays only)", fmt_s(cpu),
                         f"{cpu / floor:.1f}x", f"{rec['ray_cpu'] / cpu:.0%}"])
    print("Each run against its floor (CPU seconds; the floor is the work times the cost "
          "of one unit above: touching a pixel, one raw Embree ray, one occlusion ray). "
          "\"in Embree\" is the share of the run's CPU time spent inside RayScene "
          "queries (counted by a wrapper around the scene passed as ray_scene):\n")
    table(["N", "method", "work", "rate", "floor CPU s", "measured CPU s",
           "measured / floor", "in Embree"], rows)

    # The hemicube row cost has two parts: every receiver is culled/projected/clipped
    # (O(N) per row), and every pixel is cleared, filled and summed (O(res^2) per row).
    hc = [r for r in results if r["method"] == "hemicube" and not r.get("estimated")]
    A = np.array([[r["N"], 3 * r["res"] ** 2] for r in hc], float).reshape(-1, 2)
    if len(hc) >= 2 and np.linalg.matrix_rank(A) == 2:
        y = np.array([r["cpu"] / r["N"] for r in hc])
        (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
        print(f"Hemicube CPU time per row fitted to the measured runs as a N + b pixels: "
              f"a = {a * 1e9:.0f} ns per receiver per hemicube, b = {b * 1e9:.1f} ns per "
              f"pixel (the touch floor above: {pcost[128][0] * 1e9:.1f} to "
              f"{pcost[256][0] * 1e9:.1f} ns):\n")
        frows = []
        for rec in results:
            if rec["method"] != "hemicube":
                continue
            n, res = rec["N"], rec["res"]
            pred = n * (a * n + b * 3 * res * res)
            got = rec["est_cpu"] if rec.get("estimated") else rec["cpu"]
            share = a * n / (a * n + b * 3 * res * res)
            frows.append([n, res, fmt_s(pred), fmt_s(got) + (" (est.)" if rec.get("estimated")
                                                             else ""), f"{share:.0%}"])
        table(["N", "res", "model CPU s", "measured CPU s", "receiver share"], frows)


# --------------------------------------------------------------------------
# section 3: pyviewfactor
# --------------------------------------------------------------------------

FLOOR = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)      # z = 0, normal +z
WALL = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1]], float)       # x = 0, normal +x
CEILING = np.array([[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]], float)    # z = 1, normal -z


def two_squares(receiver, max_edge):
    scene = Scene([Surface.from_polygons("s0", "m", [FLOOR]),
                   Surface.from_polygons("s1", "m", [receiver])], {"m": Material("m")})
    return mesh_scene(scene, max_edge=max_edge)


def to_polydata(mesh):
    import pyvista as pv
    faces = []
    for c in mesh.patches:
        k = 4 if c[3] >= 0 else 3
        faces.extend([k, *c[:k]])
    return pv.PolyData(np.asarray(mesh.vertices, float), np.asarray(faces, np.int64))


def pvf_matrix(mesh, occlusion):
    """pyviewfactor's patch matrix, transposed to our convention F[i, j] = F(i -> j)."""
    import pyviewfactor as pvf
    pd = to_polydata(mesh)
    with Measure() as m:
        if occlusion:
            F = pvf.compute_viewfactor_matrix(pd, obstacles=[pd])
        else:
            F = pvf.compute_viewfactor_matrix(pd, skip_obstruction=True)
    return F.T, m


def straddling(mesh):
    """(P, P) bool: pairs where either patch has corners on both sides of the other's plane."""
    cells = mesh.patches
    idx = np.where(cells >= 0, cells, cells[:, [0]])
    corners = mesh.vertices[idx]                                   # (P, 4, 3)
    nrm, cen = mesh.patch_normal, mesh.patch_centroid
    tol = 1e-9 * float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    # h[i, j, k]: height of corner k of patch j above the plane of patch i
    h = np.einsum("ia,jka->ijk", nrm, corners) - np.einsum("ia,ia->i", nrm, cen)[:, None, None]
    cross = (h.max(axis=2) > tol) & (h.min(axis=2) < -tol)
    return cross | cross.T


def high_order(mesh, i, j):
    from radiosity.formfactors.exact import unoccluded_form_factor
    ci = mesh.vertices[mesh.patches[i][mesh.patches[i] >= 0]]
    cj = mesh.vertices[mesh.patches[j][mesh.patches[j] >= 0]]
    return unoccluded_form_factor(ci, cj, quadrature=12, split=(16, 16), rtol=1e-9,
                                  max_refine=4096)


def section3(args, scene):
    print("## 3. pyviewfactor beside the exact method\n")
    try:
        import pyviewfactor as pvf
        version = pvf.__version__
    except Exception as exc:                          # pragma: no cover - optional
        print(f"pyviewfactor is not available ({type(exc).__name__}: {exc}); the exact "
              "method against the closed forms only.\n")
        pvf = None
        version = None
    if pvf is not None:
        with Measure() as mc:
            m = two_squares(CEILING, 1.0)
            pvf_matrix(m, True)
            pvf_matrix(m, False)
        print(f"pyviewfactor {version}; its numba kernels compile on first use "
              f"({mc.wall:.0f} s wall here, excluded below). {load_note()}.\n")
    cases = [
        ("parallel unit squares, d = 1", CEILING, 0.25,
         float(closed_forms.parallel_rectangles(1.0, 1.0, 1.0))),
        ("parallel unit squares, d = 1", CEILING, 0.1,
         float(closed_forms.parallel_rectangles(1.0, 1.0, 1.0))),
        ("perpendicular unit squares, shared edge", WALL, 0.25,
         float(closed_forms.perpendicular_rectangles(1.0, 1.0, 1.0))),
        ("perpendicular unit squares, shared edge", WALL, 0.1,
         float(closed_forms.perpendicular_rectangles(1.0, 1.0, 1.0))),
    ]
    rows = []
    for title, rec, me, ref in cases:
        mesh = two_squares(rec, me)
        with Measure() as mo:
            Fo = exact_form_factors(mesh).toarray().astype(np.float64)
        agg_o = surface_view_factors(mesh, Fo)[0, 1]
        row = [f"{title} (F = {ref:.5f})", me, mesh.n_patches]
        if pvf is not None:
            Fp, mp = pvf_matrix(mesh, False)
            agg_p = surface_view_factors(mesh, Fp)[0, 1]
            row += [fmt_s(mp.wall), fmt_s(mp.cpu), fmt_s(mo.wall), fmt_s(mo.cpu),
                    fmt_e(np.abs(Fp - Fo).max()), f"{agg_p / ref - 1:+.1e}",
                    f"{agg_o / ref - 1:+.1e}"]
        else:
            row += ["—", "—", fmt_s(mo.wall), fmt_s(mo.cpu), "—", "—",
                    f"{agg_o / ref - 1:+.1e}"]
        rows.append(row)
    print("No occluders (pyviewfactor with skip_obstruction; ours traces no rays for "
          "these, as no third patch can block a pair). Aggregate = the surface-to-surface "
          "factor from the patch matrix, relative error against the closed form:\n")
    table(["case", "max_edge", "patches", "pvf wall s", "pvf CPU s", "ours wall s",
           "ours CPU s", "max |F_pvf - F_ours| (patches)", "pvf aggregate err",
           "ours aggregate err"], rows)

    if pvf is None:
        return
    rows = []
    for N in args.pvf_patches:
        mesh = mesh_scene(scene, patches=N)
        cross = straddling(mesh)
        F_free = None
        for occ in (False, True):
            with Measure() as mo:
                Fo = exact_form_factors(mesh, visibility_samples=16 if occ else 0)
            Fo = Fo.toarray().astype(np.float64)
            Fp, mp = pvf_matrix(mesh, occ)
            d = np.abs(Fp - Fo)
            # tiny factors between patches of the same (not quite planar) wall are noise
            clean = ~cross & (Fo > 1e-5) & (Fp > 0)
            if occ:
                clean &= Fo == F_free          # and wholly visible in ours
            else:
                F_free = Fo
            dc = np.where(clean, d, 0.0)
            i, j = np.unravel_index(np.argmax(dc), dc.shape)
            ref = high_order(mesh, i, j)
            worst = (f"{abs(Fp[i, j] - ref):.1e} / {abs(Fo[i, j] - ref):.1e} "
                     f"({mesh.surface_names[mesh.patch_surface[i]]} -> "
                     f"{mesh.surface_names[mesh.patch_surface[j]]})")
            Sp, So = surface_view_factors(mesh, Fp), surface_view_factors(mesh, Fo)
            only_o = int(((Fo > 1e-6) & (Fp == 0)).sum())
            only_p = int(((Fp > 1e-6) & (Fo == 0)).sum())
            rows.append([mesh.n_patches, "yes" if occ else "no", fmt_s(mp.wall),
                         fmt_s(mp.cpu), fmt_s(mo.wall), fmt_s(mo.cpu), fmt_e(d.max()),
                         fmt_e(dc.max()), fmt_e(float((d[clean] / Fo[clean]).max())), worst,
                         fmt_e(np.abs(Sp - So).max()), f"{only_o} / {only_p}",
                         f"{Fp.sum(axis=1).mean():.4f} / {Fo.sum(axis=1).mean():.4f}"])
    print("The Cornell box. Occlusion: pyviewfactor tests one segment between the two "
          "centroids against the mesh (obstacles=[mesh]: a pair is wholly visible or "
          "wholly blocked) and keeps a pair only when each centroid is in front of the "
          "other patch; ours clips each patch to the other's front half-space and "
          "weights 16 rays per pair. Without occlusion both integrate every facing "
          "pair. \"Clean pairs\": F > 1e-5 in both, neither patch crosses the other's "
          "plane (the others are mostly block faces standing on floor patches, which "
          "pyviewfactor integrates unclipped) and, with occlusion, no ray of ours "
          "blocked. The worst clean pair is checked against a high-order value "
          "(unoccluded_form_factor, 12 x 12 Gauss points on 16 x 16 sub-cells, "
          "adaptive to 1e-9):\n")
    table(["N", "occlusion", "pvf wall s", "pvf CPU s", "ours wall s", "ours CPU s",
           "max abs diff (patches)", "clean pairs: max abs diff", "clean: max rel diff",
           "worst clean pair: error of pvf / ours", "max abs diff (surfaces)",
           "pairs > 0 only in ours / only in pvf", "mean row sum pvf / ours"], rows)


# --------------------------------------------------------------------------

def warm_up(scene):
    m = mesh_scene(scene, patches=50)
    for method, res in CONFIGS:
        form_factors(m, method, resolution=res or 16)
    raycast_form_factors(m, 8, ray_scene=CountingRayScene(m.vertices, m.patches))
    exact_form_factors(m, ray_scene=CountingRayScene(m.vertices, m.patches))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patches", type=int, nargs="+", default=[1000, 5000])
    ap.add_argument("--big", action="store_true", help="also the hemicube 128 at N = 20000")
    ap.add_argument("--full", action="store_true",
                    help="no total budget for section 1 (the per-configuration cap stays)")
    ap.add_argument("--max-config-s", type=float, default=180.0,
                    help="estimate instead of running a configuration above this (wall s)")
    ap.add_argument("--budget-s", type=float, default=200.0,
                    help="wall-clock budget of section 1 (default run)")
    ap.add_argument("--pvf-patches", type=int, nargs="+", default=[100, 1000])
    ap.add_argument("--sections", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    scene = load_scene("cornell-box")
    warm_up(scene)
    print(f"# Form factor methods: speed\n\nmachine: {platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, numba "
          f"{nb.__version__} ({nb.config.NUMBA_NUM_THREADS} threads); {load_note()}\n")
    results = section1(args, scene) if 1 in args.sections else []
    if 2 in args.sections:
        section2(args, scene, results)
    if 3 in args.sections:
        section3(args, scene)
    print(f"Total {time.perf_counter() - t0:.0f} s wall; {load_note()}.")


if __name__ == "__main__":
    main()
