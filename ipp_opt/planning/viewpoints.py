"""Greedy global viewpoint selection on the lattice (seed Alg. 1, lines 2-9)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.constraints import geometric, limits_of
from ipp_opt.planning.routing import points_between
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import velocity_ramp_times

MIN_HOP_M = 0.5  # a lattice point this close to the previous viewpoint is not a move


@dataclass(frozen=True, eq=False)
class Viewpoints:
    """The greedy horizon: ``waypoints`` (H, 3) m in flight order, ``is_global``
    (H,) bool (False for interpolated intermediate points), ``objectives`` the
    name of the objective that chose each global point, ``rates`` their scores."""

    waypoints: np.ndarray
    is_global: np.ndarray
    objectives: tuple[str, ...]
    rates: tuple[float, ...]


def best_next(
    sim: MLSimulation, candidates: np.ndarray, prev: np.ndarray, limits, period_s: float
) -> tuple[int, float, float]:
    """The candidate with the best rate from ``prev`` ((3,), m): gain of one
    simulated image there (``sim``) ÷ its velocity-ramp travel time, floored at one
    camera period.  Returns ``(index, rate, travel_s)``; points closer than
    :data:`MIN_HOP_M` to ``prev`` are not moves and are skipped."""
    movable = np.flatnonzero(np.linalg.norm(candidates - prev, axis=1) >= MIN_HOP_M)
    scores = np.full(len(candidates), -np.inf)
    times = np.full(len(candidates), np.inf)
    if movable.size:
        # one chain prev, c0, prev, c1, ...: its even segments are the hops prev -> c_i
        chain = np.empty((2 * movable.size, 3))
        chain[0::2], chain[1::2] = prev, candidates[movable]
        times[movable] = velocity_ramp_times(chain, limits)[0::2]
        scores[movable] = sim.gains_each(candidates[movable]) / np.maximum(times[movable], period_s)
    best = int(np.argmax(scores))
    return best, float(scores[best]), float(times[best])


def select_viewpoints(
    scenario,
    grid: OccupancyGrid,
    candidates: np.ndarray,
    objective,
    position,
    t: float,
    rng: np.random.Generator,
    horizon: int = 7,
    n_intermediate: int = 1,
    gain: str = "ml",
    constraints=None,
) -> Viewpoints:
    """Fill a horizon of ``horizon`` viewpoints greedily.

    Each step picks the candidate with the best rate (gain of one simulated ML
    image there ÷ travel time from the previous viewpoint, the time being the
    velocity-ramp segment time and at least one camera period), simulates that
    image on a copy of the belief, and appends ``n_intermediate`` points evenly
    spaced on the segment before it, followed by the point.  When fewer slots
    are left than a point and its intermediates need, the point goes in alone.

    Parameters
    ----------
    candidates : (M, 3) array, metres — the lattice.
    objective : has ``at(t, budget_s, rng)`` returning an objective with
        ``cell_value(scenario)``; a time-varying objective draws once per step
        at the planned time ``t + time so far``.
    position : (3,) metres — where the horizon starts.
    t : seconds of mission time at the replan.
    gain : how a simulated image is valued, ``"ml"`` or ``"expected"`` (see
        :class:`ipp_opt.simulate.MLSimulation`).
    constraints : the mission's constraint list (default: the scenario's own): travel
        times at its tightest speed and acceleration norms, intermediate points routed
        around its geometric constraints.
    """
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon!r}")
    if n_intermediate < 0:
        raise ValueError(f"n_intermediate must be >= 0, got {n_intermediate!r}")
    candidates = np.asarray(candidates, dtype=float).reshape(-1, 3)
    sensor = scenario.sensor
    constraints = scenario.constraints if constraints is None else constraints
    limits = limits_of(constraints)
    period = scenario.camera.period_s
    prev = np.asarray(position, dtype=float)
    geo = geometric(constraints)
    logodds = grid.logodds
    t_plan = float(t)
    points: list[np.ndarray] = []
    flags: list[bool] = []
    names: list[str] = []
    rates: list[float] = []
    while len(points) < horizon:
        chosen = objective.at(t_plan, scenario.budget_s, rng)
        sim = MLSimulation(
            sensor,
            OccupancyGrid(logodds.shape, clamp=grid.clamp, logodds=logodds, inside=grid.inside),
            chosen.cell_value(scenario),
            gain,
        )
        best, score, hop_s = best_next(sim, candidates, prev, limits, period)
        x = candidates[best]
        room = horizon - len(points)
        k = n_intermediate if room > n_intermediate else 0
        # evenly spaced on the way there (around no-fly zones when they are in the way)
        for p in points_between(prev, x, np.arange(1, k + 1) / (k + 1), geo):
            points.append(p)
            flags.append(False)
        points.append(x.copy())
        flags.append(True)
        names.append(chosen.name)
        rates.append(score)
        logodds = sim.run(x[None])[1]
        t_plan += max(hop_s, period)
        prev = x
    return Viewpoints(np.array(points), np.array(flags), tuple(names), tuple(rates))
