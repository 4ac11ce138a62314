"""Terminal values: what the map a plan leaves behind is worth to the next plan.

A plan's rate (gain ÷ duration) scores only the images inside the plan.  Missions
measured over 100 fields show that plans which win on that rate can leave the
remaining uncertainty *fragmented* (scattered over many footprints instead of in
blocks one image can take), so the plans after them gain less (docs/planning.md).
A terminal value extends each candidate's rate by what the next step could gain from
the belief the candidate leaves:

- :class:`NextImage` — one greedy step: the best expected gain of a single image at
  a lattice point, from the candidate's end, with its travel time (velocity ramp, at
  least one camera period).  The candidate's utility becomes
  ``(gain + next gain) / (duration + next time)``.

A terminal value has ``value(evaluator, logodds, end) -> (gain, seconds)``; the
evaluator calls it with the simulated belief after the candidate's images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.planning.viewpoints import best_next
from ipp_opt.simulate import MLSimulation


@dataclass(frozen=True, eq=False)
class NextImage:
    """One greedy lookahead step over ``points`` ((M, 3) m, e.g. the lattice)."""

    points: np.ndarray

    def value(self, ev, logodds: np.ndarray, end) -> tuple[float, float]:
        """``(gain, seconds)`` of the best next image from ``end`` ((3,), m) on the
        belief ``logodds`` ((ny, nx)), valued like the plan (the evaluator's cell
        value), with its expected gain."""
        sc = ev.scenario
        inside = None if ev.sim.inside is None else ev.sim.inside > 0
        grid = OccupancyGrid(logodds.shape, clamp=ev.sim.clamp, logodds=logodds, inside=inside)
        sim = MLSimulation(sc.sensor, grid, ev.sim.cell_value, "expected")
        i, rate, hop_s = best_next(sim, self.points, np.asarray(end, float), ev.limits, ev.period_s)
        if not np.isfinite(rate) or rate <= 0.0:
            return 0.0, 0.0
        step = max(hop_s, ev.period_s)
        return rate * step, step
