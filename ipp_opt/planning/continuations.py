"""Valuing the rest of the mission: the greedy continuations a
:class:`~ipp_opt.planning.acceptance.Rollout` adds to each candidate's own gain.

- :class:`HopsContinuation` (:func:`greedy_continuation`): straight hops between lattice
  points, best expected-gain rate first, an image every camera period; cheap, no curve;
- :class:`PlanContinuation` (:func:`plan_continuation`): greedy *plans* flown from rest
  to rest as the mission flies them; dearer, with the value curves (at every plan end or
  after every image) that the dominance verdicts compare.

Both take the acceptance context (:data:`~ipp_opt.planning.acceptance.AcceptanceContext`,
the replan's :class:`~ipp_opt.planning.context.ReplanContext`), a belief in log-odds
((ny, nx)), a position ((3,), m) and a time (s), and return a value in the objective's
units (bits for information, cells for classification).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.constraints import limits_of
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.viewpoints import best_next, select_viewpoints
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState


@dataclass(frozen=True)
class HopsContinuation:
    """The rest of the budget valued with straight hops between lattice points
    (:func:`greedy_continuation`): cheap, no value curve."""

    def value(self, context: ReplanContext, logodds, position, time_s, rng) -> float:
        """What the continuation collects in ``time_s`` seconds from ``position`` ((3,) m)
        on the belief ``logodds`` ((ny, nx)), observations sampled with ``rng``."""
        return greedy_continuation(context, logodds, position, time_s, rng)


@dataclass(frozen=True)
class PlanContinuation:
    """The rest of the budget valued with greedy *plans* flown from rest to rest as the
    mission flies them (:func:`plan_continuation`; dearer: every step plans and solves a
    trajectory).  Its value curves (``ends``, ``images``) are what :class:`Dominance`
    compares."""

    def value(
        self,
        context: ReplanContext,
        logodds,
        position,
        time_s,
        rng,
        ends: list | None = None,
        images: list | None = None,
        phase_s: float = 0.0,
    ) -> float:
        """As :meth:`HopsContinuation.value`; with lists ``ends``/``images`` the curve
        points at every plan end / after every image (:func:`plan_continuation`)."""
        return plan_continuation(context, logodds, position, time_s, rng, ends, images, phase_s)


def greedy_continuation(
    context: ReplanContext,
    logodds: np.ndarray,
    position,
    time_s: float,
    rng: np.random.Generator | None = None,
) -> float:
    """Value a greedy continuation collects in ``time_s`` seconds from ``position``
    ((3,), m) on the belief ``logodds`` ((ny, nx)).

    It flies straight hops between lattice points, each time to the point with the
    best expected-gain rate from where it is
    (:func:`~ipp_opt.planning.viewpoints.best_next`), taking an image every camera
    period on the way, as the mission does (at the point reached at the mission's
    average hop speed).  With ``rng`` the images' observations are *sampled* from the
    sensor model (as the plan's own images are scored, unbiased for what the hops
    would realise); without, each image is worth its expected drop and advances the
    belief with its ML observation.  Returns the summed value (the objective's
    units)."""
    sc = context.scenario
    period = sc.camera.period_s
    limits = limits_of(context.constraints)
    prev = np.asarray(position, float)
    logodds = np.asarray(logodds)
    total, clock = 0.0, 0.0  # seconds flown; images at every multiple of the period
    while clock + period <= time_s:
        grid = OccupancyGrid(
            logodds.shape, clamp=context.grid.clamp, logodds=logodds, inside=context.grid.inside
        )
        sim = MLSimulation(sc.sensor, grid, context.cell_value, "expected")
        i, rate, hop_s = best_next(sim, context.lattice, prev, limits, period)
        if not np.isfinite(rate) or rate <= 0.0:
            break
        target = context.lattice[i]
        step = max(hop_s, period)
        end = min(clock + step, time_s)
        shots = period * np.arange(np.floor(clock / period) + 1, np.floor(end / period) + 1)
        frac = np.clip((shots - clock) / step, 0.0, 1.0)[:, None]
        poses = prev + frac * (target - prev)
        if rng is not None:  # value the hop's images as the plan's are: sampled
            sim = MLSimulation(sc.sensor, grid, context.cell_value, "sampled", rng)
        gain, logodds = sim.run(poses)
        total += gain
        clock += step
        prev = target
    return total


@dataclass(frozen=True)
class FixedValue:
    """An objective whose cell value never changes (the continuation's)."""

    value: object
    name: str = "continuation"

    def at(self, t, budget_s, rng):
        return self

    def cell_value(self, scenario):
        return self.value


def plan_continuation(
    context: ReplanContext,
    logodds: np.ndarray,
    position,
    time_s: float,
    rng: np.random.Generator,
    ends: list | None = None,
    images: list | None = None,
    phase_s: float = 0.0,
) -> float:
    """Value the greedy *planner* collects in ``time_s`` seconds from ``position``
    ((3,), m, at rest) on the belief ``logodds``: greedy horizons of
    ``context.horizon`` lattice viewpoints (with intermediates), each flown as a
    minimum-snap plan from rest to rest at the limits, an image every camera period,
    observations sampled with ``rng``; as the mission flies greedy plans (without
    the segment-timing NLP).  Returns the summed value (the objective's units); with
    a list ``ends``, appends ``(seconds, value so far)`` at the end of every plan, with
    a list ``images`` after every image.  The camera fires ``phase_s`` seconds after
    the continuation starts and every period after (0: at its start).  Two
    approximations: a plan that ends exactly on an image time gets that image again at
    the continuation's start, and the continuation stops when less than a period is
    left, even if the camera would still fire before the budget ends."""
    sc = context.scenario
    period = sc.camera.period_s
    objective = FixedValue(context.cell_value)
    pos = np.asarray(position, float)
    logodds = np.asarray(logodds)
    total, clock = 0.0, 0.0
    while time_s - clock >= period:
        grid = OccupancyGrid(
            logodds.shape, clamp=context.grid.clamp, logodds=logodds, inside=context.grid.inside
        )
        vps = select_viewpoints(
            sc,
            grid,
            context.lattice,
            objective,
            pos,
            0.0,
            rng,
            context.horizon,
            context.n_intermediate,
            "expected",
            constraints=context.constraints,
        )
        sim = MLSimulation(sc.sensor, grid, context.cell_value, "sampled", rng)
        first = (phase_s - clock) % period
        ev = PathEvaluator.from_state(
            sc,
            sim,
            context.generator,
            BoundaryState(pos),
            first,
            1.0,
            time_s - clock,
            constraints=context.constraints,
        )
        cand = ev.evaluate(vps.waypoints)
        flown = min(cand.trajectory.duration, time_s - clock)
        if cand.image_times.size == 0 or flown <= 0:
            break
        if images is None:
            gain, logodds = sim.run(cand.trajectory(cand.image_times))
        else:
            each, logodds = sim.run_each(cand.trajectory(cand.image_times))
            images.extend(
                zip((clock + cand.image_times).tolist(), total + np.cumsum(each), strict=True)
            )
            gain = float(each.sum())
        total += gain
        clock += flown
        pos = cand.trajectory.waypoints[-1]
        if ends is not None:
            ends.append((clock, total))
    return total
