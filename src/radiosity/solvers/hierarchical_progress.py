"""What the hierarchical solve tells while it works: one line per stage and moment.

The refinement's lines count the links made, the elements, the candidates
pending and the shadow rays cast; the gather's, the sweeps and the change of
the last one against the tolerance. Each line has the time since the solve
began and, where it can be told, the time left: under a time limit, what is
left of it (the refinement stops there); for the gather, the sweeps still
needed at the rate the change has been falling (geometrically, as the sweeps
converge) times the time a sweep takes. The refinement's own end cannot be
told in advance (what it splits depends on what it finds), so without a limit
it says what is pending instead.

The lines go to ``progress(stage, text)``; how often they are shown is the
caller's (the command line shows one every few seconds in a log,
:class:`radiosity.cli.app._LogProgress`).
"""

from __future__ import annotations

import math

__all__ = ["Reporter"]


class Reporter:
    """Words the solve's state for ``progress(stage, text)``; does nothing when it is None."""

    def __init__(self, progress, clock, start: float, time_limit: float | None = None):
        self.progress, self.clock, self.start, self.limit = progress, clock, start, time_limit
        self.sweep_t = None
        self.first = None

    def _times(self) -> tuple[float, str]:
        elapsed = self.clock() - self.start
        return elapsed, f"{elapsed:.0f} s"

    def refine(self, pass_, links: int, elements: int, pending: int, rays: int) -> None:
        if self.progress is None:
            return
        elapsed, said = self._times()
        text = (f"pass {pass_ + 1}: {links:,} links, {elements:,} elements, {pending:,} "
                f"candidates pending, {rays:,} rays, {said}")
        if self.limit is not None:
            text += f", at most {max(0.0, self.limit - elapsed):.0f} s left (time limit)"
        self.progress("refine", text)
        self.first = None

    def gather(self, sweeps: int, change: float, tol: float, links: int, elements: int) -> None:
        if self.progress is None:
            return
        now = self.clock()
        elapsed, said = self._times()
        text = (f"sweep {sweeps} over {links:,} links, {elements:,} elements: change "
                f"{change:.2e} (tol {tol:.2g}), {said}")
        if change > 0 and math.isfinite(change):
            point = (sweeps, now, math.log(change))
            if self.first is None or sweeps <= self.first[0]:
                self.first = point
            k0, t0, m0 = self.first
            if sweeps > k0 and now > t0:
                per_sweep = (point[2] - m0) / (sweeps - k0)
                if per_sweep < 0 and tol > 0:
                    left = max(0.0, (math.log(tol) - point[2]) / per_sweep)
                    text += f", about {left * (now - t0) / (sweeps - k0):.0f} s left"
        self.progress("gather", text)
