"""Convergence of every solver on the Cornell box: true error against time and work.

    python benchmarks/bench_solvers.py [--patches 1500] [--resolution 128]
                                       [--oracle-budget 60] [--oracle-threads 1]
                                       [--plots docs/images] [--no-plots]

The hemicube form factors ``F`` are computed once (CSR, float32). The direct
dense solution is the reference ``B_ref``. Every iterative method runs with a
callback that measures the *true* error of its current estimate,

    max error  = max over non-emitting patches and channels of |B - B_ref|
                 / max over non-emitting patches and channels of B_ref
    L1 error   = sum_i A_i sum_c |B - B_ref|  /  sum_i A_i sum_c B_ref
                 (non-emitting patches i only),

against the solver's own clock (callback time subtracted) and its work counter
(form-factor entries touched; rows computed are reported too). Progressive
refinement is also evaluated on its ambient-corrected display estimate
``B + R * ambient``.

Methods: Jacobi (also with one numba thread), Gauss-Seidel, progressive with ``selection="energy"`` and
``"radiosity"`` (stored matrix, CSC columns), progressive from stored rows with
``reciprocity=True``, progressive matrix-free with the ``HemicubeRows`` oracle
(one hemicube per shot, reciprocity, needs areas), direct dense (the
reference) and direct GMRES at a sweep of tolerances.

Matrix-free progressive refinement turns row ``i`` into column ``i`` by
reciprocity, ``F_ji = F_ij A_i / A_j``. Hemicube form factors are not exactly
reciprocal, so it solves a slightly different system, with the matrix
``G = diag(A)^-1 F^T diag(A)``; its error is also reported against the direct
solution of that system ("own system").

``HemicubeRows.row`` runs a numba ``prange`` kernel for a single sender; a
parallel launch for one row only adds thread wake-up overhead (large on a
loaded machine), so the matrix-free solve runs with ``numba.set_num_threads``
= ``--oracle-threads`` (default 1). The row cost with both settings is printed.

Numba compilation is excluded by a warm-up on a small mesh. Runtime at the
default size: about 1-2 minutes on a loaded 2-core machine (the matrix-free run is capped at
``--oracle-budget`` seconds of solver time).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp

from radiosity.formfactors.hemicube import HemicubeRows
from radiosity.io import load_scene
from radiosity.meshing import mesh_scene
from radiosity.solvers import relative_residual, solve

THRESHOLDS = (1e-2, 1e-3, 1e-4)


# --------------------------------------------------------------------------- #
# Error measurement
# --------------------------------------------------------------------------- #


class Errors:
    """True error of an estimate against a reference solution."""

    def __init__(self, ref: np.ndarray, emission: np.ndarray, areas: np.ndarray):
        self.mask = ~(np.asarray(emission).reshape(len(areas), -1) > 0).any(axis=1)
        self.ref = np.asarray(ref, dtype=np.float64).reshape(len(areas), -1)[self.mask]
        self.w = np.asarray(areas, dtype=np.float64)[self.mask]
        self.scale_max = float(self.ref.max())
        self.scale_l1 = float(self.w @ self.ref.sum(axis=1))

    def __call__(self, B) -> tuple[float, float]:
        d = np.abs(np.asarray(B).reshape(len(self.mask), -1)[self.mask] - self.ref)
        return float(d.max()) / self.scale_max, float(self.w @ d.sum(axis=1)) / self.scale_l1


@dataclass
class Curve:
    """One convergence curve: a point per callback (plus the start)."""

    label: str
    iterations: list = field(default_factory=list)
    time: list = field(default_factory=list)
    work: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    err_max: list = field(default_factory=list)
    err_l1: list = field(default_factory=list)
    final_residual: float = float("nan")
    true_residual: float = float("nan")
    residual_note: str = ""
    matrix_bytes: int = 0
    memory_note: str = ""
    style: dict = field(default_factory=dict)

    def add(self, it, t, work, rows, errs):
        self.iterations.append(it)
        self.time.append(t)
        self.work.append(work)
        self.rows.append(rows)
        self.err_max.append(errs[0])
        self.err_l1.append(errs[1])

    def first_below(self, thr: float, which: str = "max"):
        """(iterations, time, work, rows) at the first point with error <= thr, or None."""
        err = self.err_max if which == "max" else self.err_l1
        for k, e in enumerate(err):
            if e <= thr:
                return self.iterations[k], self.time[k], self.work[k], self.rows[k]
        return None


class Tracker:
    """Callback that records true errors and subtracts its own run time.

    ``curves_eval`` pairs a curve with ``(estimate(progress), Errors)``. Stops
    the solve (returns False) once the max error of every curve listed in
    ``stop_on`` (default: all) is below ``floor``, or the solver time exceeds
    ``budget`` seconds.
    """

    def __init__(self, curves_eval, *, rows_per_iteration, floor, budget=float("inf"), stop_on=None):
        self.curves_eval = curves_eval
        self.stop_on = set(range(len(curves_eval))) if stop_on is None else set(stop_on)
        self.rows_per_iteration = rows_per_iteration
        self.floor = floor
        self.budget = budget
        self.overhead = 0.0

    def start(self, B0):
        for curve, (_, err) in self.curves_eval:
            curve.add(0, 0.0, 0, 0, err(B0))

    def __call__(self, p):
        t0 = time.perf_counter()
        t = p.elapsed - self.overhead
        done = True
        for k, (curve, (estimate, err)) in enumerate(self.curves_eval):
            e = err(estimate(p))
            curve.add(p.iteration, t, p.work, p.iteration * self.rows_per_iteration, e)
            if k in self.stop_on:
                done &= e[0] <= self.floor
        self.overhead += time.perf_counter() - t0
        if done or t > self.budget:
            return False
        return None


def raw(p):
    return p.radiosity


def display(p):
    return p.display_radiosity(ambient=True)


# --------------------------------------------------------------------------- #
# Memory accounting
# --------------------------------------------------------------------------- #


def sparse_bytes(M) -> int:
    return int(M.data.nbytes + M.indices.nbytes + M.indptr.nbytes)


def oracle_bytes(oracle: HemicubeRows) -> tuple[int, int]:
    """(persistent arrays, per-row working buffers) of a HemicubeRows oracle."""
    rec = oracle.rec
    persistent = sum(a.nbytes for a in (oracle.dff, rec.verts, rec.nvert, rec.normal, rec.offset,
                                        oracle.frames, oracle.centres))
    npix = oracle.dff.shape[0]
    n = oracle.shape[0]
    # item buffer (int64) + z-buffer (float64) per hemicube, the dense float32 row
    working = npix * 16 + n * 4
    return int(persistent), int(working)


def fmt_bytes(b: float) -> str:
    for unit, s in (("GB", 2 ** 30), ("MB", 2 ** 20), ("kB", 2 ** 10)):
        if b >= s:
            return f"{b / s:.1f} {unit}"
    return f"{int(b)} B"


def fmt_count(x) -> str:
    x = float(x)
    for unit, s in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if x >= s:
            return f"{x / s:.3g}{unit}"
    return f"{x:.0f}"


# --------------------------------------------------------------------------- #
# Runs
# --------------------------------------------------------------------------- #


def run_sweeps(method, F, R, E, err, n, floor, max_sweeps):
    curve = Curve(method)
    tr = Tracker([(curve, (raw, err))], rows_per_iteration=n, floor=floor)
    tr.start(np.zeros_like(E))
    sol = solve(F, R, E, method=method, tol=0.0, max_iterations=max_sweeps, callback=tr)
    curve.final_residual = sol.residual
    curve.true_residual = relative_residual(F, R, E, sol.radiosity)
    return curve, sol


def run_progressive(label, F, R, E, A, errs, floor, max_shots, every, budget=float("inf"),
                    stop_on=None, F_true=None, **options):
    """errs: list of (suffix, Errors); curves for raw and ambient-corrected estimates.

    Returns the curves in the order (raw, ambient) for each entry of ``errs``.
    """
    curves = []
    pairs = []
    for suffix, err in errs:
        c_raw = Curve(f"{label}{suffix}")
        c_amb = Curve(f"{label}{suffix} + ambient")
        curves += [c_raw, c_amb]
        pairs += [(c_raw, (raw, err)), (c_amb, (display, err))]
    tr = Tracker(pairs, rows_per_iteration=1, floor=floor, budget=budget, stop_on=stop_on)
    # start state B = E, ambient from dB = E
    for curve, (estimate, err) in pairs:
        curve.add(0, 0.0, 0, 0, err(E))
    sol = solve(F, R, E, method="progressive", tol=0.0, max_iterations=max_shots, callback=tr,
                areas=A, callback_every=every, **options)
    true = relative_residual(F if F_true is None else F_true, R, E, sol.radiosity)
    for c in curves:
        c.final_residual = sol.residual
        c.true_residual = true
    return curves, sol


def run_gmres(F, R, E, err, tols, n):
    curve = Curve("direct, GMRES (tol sweep)")
    curve.add(0, 0.0, 0, 0, err(E))
    sol = None
    for tol in tols:
        sol = solve(F, R, E, method="direct", solver="gmres", tol=tol)
        rec = sol.history[-1]
        # one Krylov iteration = one product with F (all n rows), one channel
        curve.add(sol.iterations, sol.elapsed, rec.work, n * sol.iterations, err(sol.radiosity))
    curve.final_residual = sol.residual
    curve.true_residual = relative_residual(F, R, E, sol.radiosity)
    return curve


def warm_up(scene):
    """Compile (or load from numba's cache) every kernel on a small problem."""
    mesh = mesh_scene(scene, patches=80)
    oracle = HemicubeRows(mesh, 16)
    F = oracle.matrix()
    R, E, A = mesh.patch_reflectance, mesh.patch_emitted_radiosity, mesh.patch_area
    cb = lambda p: None  # noqa: E731
    for m in ("jacobi", "gauss-seidel", "direct"):
        solve(F, R, E, method=m, max_iterations=3, callback=cb)
    solve(F, R, E, method="direct", solver="gmres", tol=1e-3)
    for sel in ("energy", "radiosity"):
        solve(F, R, E, method="progressive", areas=A, selection=sel, max_iterations=50, callback=cb)
    solve(F, R, E, method="progressive", areas=A, reciprocity=True, max_iterations=50, callback=cb)
    solve(oracle, R, E, method="progressive", areas=A, max_iterations=20, callback=cb)
    # the sweep kernels switch to a parallel version above a size threshold
    big = sp.random(3000, 3000, density=0.03, format="csr", random_state=0) * (0.5 / 90)
    solve(big, np.full(3000, 0.5), np.ones(3000), method="jacobi", max_iterations=2)


def row_cost(oracle, threads_list, count=60):
    """Seconds per oracle row for each numba thread count."""
    n = oracle.shape[0]
    ids = np.random.default_rng(0).integers(0, n, count)
    old = numba.get_num_threads()
    out = {}
    for t in threads_list:
        numba.set_num_threads(t)
        oracle.row(int(ids[0]))
        t0 = time.perf_counter()
        for i in ids:
            oracle.row(int(i))
        out[t] = (time.perf_counter() - t0) / count
    numba.set_num_threads(old)
    return out


# --------------------------------------------------------------------------- #
# Output
# --------------------------------------------------------------------------- #


def table(curves, which):
    """Markdown table; a cell per threshold: iterations, time, work (rows)."""
    thr_names = [f"{t * 100:g}%" for t in THRESHOLDS]
    header = (["method"] + [f"to {s}: it / time / work (rows)" for s in thr_names]
              + ["matrix memory", "final residual (reported)", "true residual vs F"])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for c in curves:
        cells = []
        for t in THRESHOLDS:
            h = c.first_below(t, which)
            if h is None:
                cells.append("not reached")
            elif c.work[-1] == 0:      # direct dense: no entry counter
                cells.append(f"{h[0]} / {h[1]:.3f} s / dense LU")
            else:
                cells.append(f"{h[0]} / {h[1]:.3f} s / {fmt_count(h[2])} ({fmt_count(h[3])})")
        mem = fmt_bytes(c.matrix_bytes) + (f" {c.memory_note}" if c.memory_note else "")
        res = f"{c.final_residual:.1e}{c.residual_note}"
        lines.append("| " + " | ".join([c.label] + cells + [mem, res, f"{c.true_residual:.1e}"]) + " |")
    return "\n".join(lines)


def plot(curves, direct_time, f_time, outdir, which_x, fname):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2), sharey=True)
    for ax, which, title in ((axes[0], "max", "max error (non-emitters)"),
                             (axes[1], "l1", "area-weighted relative L1 error")):
        for c in curves:
            x = np.asarray(c.time if which_x == "time" else c.work, dtype=float)
            y = np.asarray(c.err_max if which == "max" else c.err_l1, dtype=float)
            keep = (x > 0) & (y > 0)
            ax.plot(x[keep], y[keep], label=c.label, **c.style)
        for t in THRESHOLDS:
            ax.axhline(t, color="0.8", lw=0.8, zorder=0)
        if which_x == "time":
            ax.axvline(direct_time, color="k", ls=":", lw=1)
            ax.text(direct_time, 2e-7, "direct (dense) ", rotation=90, va="bottom", ha="right",
                    fontsize=8)
            ax.axvline(f_time, color="0.4", ls="-.", lw=1)
            ax.text(f_time, 2e-7, "computing F ", rotation=90, va="bottom", ha="right", fontsize=8)
            ax.set_xlabel("solver wall time, s (callback time excluded)")
        else:
            ax.set_xlabel("form-factor entries touched")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(1e-7, 2.0)
        ax.set_title(title)
        ax.grid(True, which="major", color="0.92")
    axes[0].set_ylabel("true relative error vs direct solution")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    os.makedirs(outdir, exist_ok=True)
    path = os.path.join(outdir, fname)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- #
# Main
# --------------------------------------------------------------------------- #


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patches", type=int, default=1500)
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--floor", type=float, default=1e-6,
                    help="stop each iterative run once its max error is below this")
    ap.add_argument("--oracle-budget", type=float, default=60.0,
                    help="seconds of solver time for the matrix-free run")
    ap.add_argument("--oracle-threads", type=int, default=1,
                    help="numba threads during the matrix-free run")
    ap.add_argument("--every", type=int, default=None,
                    help="shots between progressive callbacks (default n // 100)")
    ap.add_argument("--plots", default=os.path.normpath(
        os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "images")))
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args()

    wall0 = time.perf_counter()
    scene = load_scene("cornell-box")
    t0 = time.perf_counter()
    warm_up(scene)
    t_warm = time.perf_counter() - t0

    mesh = mesh_scene(scene, patches=args.patches)
    n = mesh.n_patches
    R, E, A = mesh.patch_reflectance, mesh.patch_emitted_radiosity, mesh.patch_area
    oracle = HemicubeRows(mesh, args.resolution)
    t0 = time.perf_counter()
    F = oracle.matrix()
    f_time = time.perf_counter() - t0
    every = args.every or max(1, n // 100)

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numba threads {numba.get_num_threads()}, Python {platform.python_version()}, "
          f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"Cornell box: {n} patches, hemicube {args.resolution}, F: {F.nnz} entries "
          f"({F.nnz / n:.0f} per row, {F.dtype}), {fmt_bytes(sparse_bytes(F))} CSR, "
          f"computed in {f_time:.2f} s; warm-up {t_warm:.1f} s")
    rs = np.asarray(F.sum(axis=1)).ravel()
    print(f"row sums: {rs.min():.3f} .. {rs.max():.3f}; reflectance max {R.max():.2f}; "
          f"{int((E > 0).any(axis=1).sum())} emitting patches")

    # reference: direct dense; and the reciprocal system seen through row + reciprocity
    # the dense solve's time varies a lot under load (BLAS threads): best of 3
    ref_times = []
    for _ in range(3):
        ref_sol = solve(F, R, E, method="direct", solver="dense")
        ref_times.append(ref_sol.elapsed)
    direct_time = min(ref_times)
    err = Errors(ref_sol.radiosity, E, A)
    F64 = F.astype(np.float64)
    G = (sp.diags(1.0 / A) @ F64.T @ sp.diags(A)).tocsr()
    err_own_ref = solve(G, R, E, method="direct", solver="dense").radiosity
    err_own = Errors(err_own_ref, E, A)
    AF = sp.diags(A) @ F64
    defect = abs(AF - AF.T).sum() / (2 * AF.sum())
    print(f"reciprocity defect of F: sum|A_i F_ij - A_j F_ji| / sum 2 A_i F_ij = {defect:.2e}; "
          f"the reciprocal system's solution differs from B_ref by "
          f"{err(err_own_ref)[0]:.2e} (max) / {err(err_own_ref)[1]:.2e} (L1)")

    costs = row_cost(oracle, sorted({numba.get_num_threads(), args.oracle_threads}))
    print("oracle row cost: " + ", ".join(f"{1e3 * c:.2f} ms with {t} numba thread(s)"
                                           for t, c in costs.items()))

    csr_b = sparse_bytes(F)
    pers, work_b = oracle_bytes(oracle)
    curves = []
    colors = iter(["C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9"])

    for m in ("jacobi", "gauss-seidel"):
        c, _ = run_sweeps(m, F, R, E, err, n, args.floor, 500)
        c.matrix_bytes = csr_b
        c.memory_note = "(CSR)"
        c.style = dict(color=next(colors), marker=".", ms=3)
        curves.append(c)
    # Jacobi's parallel kernel on one thread: the cost of the parallel launch
    old_threads = numba.get_num_threads()
    if old_threads > 1:
        numba.set_num_threads(1)
        try:
            c, _ = run_sweeps("jacobi", F, R, E, err, n, args.floor, 500)
        finally:
            numba.set_num_threads(old_threads)
        c.label = "jacobi, 1 numba thread"
        c.matrix_bytes = csr_b
        c.memory_note = "(CSR)"
        c.style = dict(color=curves[0].style["color"], marker=".", ms=3, ls=":")
        curves.append(c)

    for sel in ("energy", "radiosity"):
        cs, _ = run_progressive(f"progressive {sel}", F, R, E, A, [("", err)], args.floor,
                                40 * n, every, selection=sel)
        col = next(colors)
        for c, ls in zip(cs, ("-", "--")):
            c.matrix_bytes = 2 * csr_b
            c.memory_note = "(CSR + CSC copy)"
            c.style = dict(color=col, ls=ls)
        curves += cs

    # rows + reciprocity solves the reciprocal system (matrix G), so its true
    # error floors at the reciprocity defect: stop on its error against G's
    # solution instead, and keep only the curves against B_ref
    cs, _ = run_progressive("progressive rows+reciprocity", F, R, E, A,
                            [("", err), (" (own system)", err_own)], args.floor, 40 * n, every,
                            stop_on=(2,), reciprocity=True)
    col = next(colors)
    for c, ls in zip(cs[:2], ("-", "--")):
        c.matrix_bytes = csr_b
        c.memory_note = "(CSR)"
        c.style = dict(color=col, ls=ls, lw=0.8)
    curves += cs[:2]

    old_threads = numba.get_num_threads()
    numba.set_num_threads(args.oracle_threads)
    try:
        cs, mf = run_progressive("matrix-free", oracle, R, E, A,
                                 [("", err), (" (own system)", err_own)], args.floor, 40 * n,
                                 every, budget=args.oracle_budget, stop_on=(2,), F_true=F)
    finally:
        numba.set_num_threads(old_threads)
    col = next(colors)
    for c, ls in zip(cs, ("-", "--", ":", "-.")):
        c.matrix_bytes = pers + work_b
        c.memory_note = f"(oracle: {fmt_bytes(pers)} + {fmt_bytes(work_b)}/row)"
        c.residual_note = " (bound)"
        c.style = dict(color=col, ls=ls, lw=1.6)
    curves += cs
    print(f"matrix-free: {mf.iterations} shots in {mf.elapsed:.1f} s "
          f"({1e3 * mf.elapsed / max(mf.iterations, 1):.2f} ms/shot), stopped={mf.stopped}")

    gm = run_gmres(F, R, E, err, [10.0 ** -k for k in range(1, 11)], n)
    gm.matrix_bytes = csr_b
    gm.memory_note = "(CSR)"
    gm.style = dict(color=next(colors), marker="o", ms=4)
    curves.append(gm)

    direct = Curve("direct, dense (reference)")
    direct.add(1, direct_time, 0, n, (0.0, 0.0))
    print(f"direct dense: {', '.join(f'{t:.3f}' for t in ref_times)} s (best is used)")
    direct.final_residual = ref_sol.residual
    direct.true_residual = relative_residual(F, R, E, ref_sol.radiosity)
    direct.matrix_bytes = 8 * n * n
    direct.memory_note = "(dense I - RF, float64, plus temporaries)"
    table_curves = curves + [direct]

    print()
    print("True error: max over non-emitters of |B - B_ref| / max B_ref. Times: solver wall time,")
    print("callback time excluded. Work: form-factor entries touched (rows or columns fetched).")
    print()
    print(table(table_curves, "max"))
    print()
    print("Same, area-weighted relative L1 error:")
    print()
    print(table(table_curves, "l1"))
    print()
    if not args.no_plots:
        for which_x, fname in (("time", "convergence_time.png"), ("work", "convergence_work.png")):
            print("wrote", plot(curves, direct_time, f_time, args.plots, which_x, fname))
    print(f"total benchmark time {time.perf_counter() - wall0:.0f} s")


if __name__ == "__main__":
    main()
