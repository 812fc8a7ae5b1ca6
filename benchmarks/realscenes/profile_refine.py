"""Counters for the hierarchical link refinement on one scene (numba kernels are one frame
to a sampling profiler, so this counts what they do instead).

Wraps the refinement's batch kernels (``_trace``, ``_decide``) of
:mod:`radiosity.formfactors.hierarchical` from the outside and prints, every few
seconds and at the end: candidates looked at by kind of pair (element <- element,
element <- cluster, cluster <- node), what became of them (accepted as links,
split, dropped), shadow rays, elements made, and the seconds spent in tracing
(form factors + rays) and deciding. Stops after ``--seconds`` (raising inside the
refinement) so a slow scene still reports where its time goes.

    python benchmarks/realscenes/profile_refine.py SCENE.obj [--seconds 120] [--epsilon E]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import radiosity
from radiosity.formfactors import hierarchical as hf
from radiosity.meshing.hierarchy import build_hierarchy
from radiosity.rays import RayScene
from radiosity.solvers.hierarchical import solve_hierarchical


class _Stop(Exception):
    pass


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("scene")
    p.add_argument("--seconds", type=float, default=120.0)
    p.add_argument("--epsilon", type=float, default=None)
    p.add_argument("--min-area", type=float, default=None)
    p.add_argument("--passes", type=int, default=None)
    a = p.parse_args()
    ff = radiosity.Settings().form_factors
    eps = ff.epsilon if a.epsilon is None else a.epsilon
    min_area = ff.min_area if a.min_area is None else a.min_area
    passes = ff.passes if a.passes is None else a.passes

    t0 = time.perf_counter()
    scene = radiosity.load(a.scene)
    h = build_hierarchy(scene)
    rs = RayScene(*h.root_mesh())
    t_build = time.perf_counter() - t0
    n = h.n_roots
    area = h.area[:n]
    print(f"roots {n}, clusters {len(h.cl_first)}, build+load {t_build:.1f} s; root areas: "
          f"median {np.median(area):.3g}, 1% {np.quantile(area, 0.01):.3g}, total "
          f"{area.sum():.3g}; min_area {min_area * area.sum():.3g}")
    em = h.emission[h.surface[:n]] @ hf.LUMINANCE
    print(f"emitting roots {(em > 0).sum()} of area {area[em > 0].sum():.3g}")

    stats = dict(trace_s=0.0, decide_s=0.0, rounds=0, cand=np.zeros(3, np.int64),
                 kinds=np.zeros(4, np.int64), acc=np.zeros(3, np.int64), new=0, rays=0,
                 second_rays=0)
    start = time.perf_counter()
    last = [start]
    orig_trace, orig_decide = hf._trace, hf._decide

    def report(tag=""):
        el = time.perf_counter() - start
        print(f"{tag}{el:7.1f} s  rounds {stats['rounds']}  cand e<-e/e<-c/c<-x "
              f"{'/'.join(f'{x:,}' for x in stats['cand'])}  kinds 0/1/2/3 "
              f"{'/'.join(f'{x:,}' for x in stats['kinds'])}  links e/c/g "
              f"{'/'.join(f'{x:,}' for x in stats['acc'])}  new {stats['new']:,}  elements "
              f"{h.n:,}  rays {stats['rays']:,} (+{stats['second_rays']:,} 2nd)  trace "
              f"{stats['trace_s']:.1f} s (embree {stats['embree_s']:.1f} s) decide {stats['decide_s']:.1f} s  peak "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB  cpu "
              f"{sum(resource.getrusage(resource.RUSAGE_SELF)[:2]):.0f} s", flush=True)

    def trace(h_, pr, ps, ray_scene, n_rays, eps_, seed, F, kind, links, need_F=True, **kw):
        t = time.perf_counter()
        r0 = links.rays
        out = orig_trace(h_, pr, ps, ray_scene, n_rays, eps_, seed, F, kind, links,
                         need_F=need_F, **kw)
        stats["trace_s"] += time.perf_counter() - t
        if need_F:
            stats["rays"] += links.rays - r0
            stats["cand"][0] += int(((pr >= 0) & (ps >= 0)).sum())
            stats["cand"][1] += int(((pr >= 0) & (ps < 0)).sum())
            stats["cand"][2] += int((pr < 0).sum())
            stats["kinds"] += np.bincount(kind.astype(np.int64), minlength=4)[:4]
        else:
            stats["second_rays"] += links.rays - r0
        if time.perf_counter() - last[0] > 10:
            last[0] = time.perf_counter()
            report()
        if time.perf_counter() - start > a.seconds:
            raise _Stop
        return out

    def decide(*args):
        t = time.perf_counter()
        out = orig_decide(*args)
        stats["decide_s"] += time.perf_counter() - t
        stats["rounds"] += 1
        stats["acc"] += np.array(out[:3])
        stats["new"] += out[3]
        return out

    hf._trace, hf._decide = trace, decide
    stats["embree_s"] = 0.0
    orig_occ = rs.occluded32

    def occluded32(*args, **kw):
        t = time.perf_counter()
        out = orig_occ(*args, **kw)
        stats["embree_s"] += time.perf_counter() - t
        return out

    rs.occluded32 = occluded32
    try:
        sol = solve_hierarchical(h, rs, epsilon=eps, min_area=min_area * float(area.sum()),
                                 passes=passes,
                                 callback=lambda s: print("pass", s.passes, s.history[-1]))
        report("done ")
        print(f"links {sol.links.n:,}, {sol.links.nbytes() / max(sol.links.n, 1):.1f} B/link, "
              f"leaves {len(h.leaves()):,}")
    except _Stop:
        report("stopped ")
    leaves = h.leaves()
    la = h.area[leaves]
    print(f"leaves {len(leaves):,}: area median {np.median(la):.3g}, min {la.min():.3g}")


if __name__ == "__main__":
    main()
