"""Scoring a candidate path: the planner's inner loop (seed Eq. 1).

A candidate is a sequence of viewpoints after the UAV's current position.  Its
score is built in four steps, thousands of times per replan:

1. a minimum-snap trajectory from the current state (position, velocity,
   acceleration) through the viewpoints, with velocity-ramp segment times
   (closed form: the fast path);
2. one time scaling from a cheap limit check on a fixed grid of samples per
   segment, so the candidate is timed like the plan that would be flown (at
   ``limit_fraction`` x the limits); the exact check and time scaling happen once,
   on the plan that is flown (:mod:`ipp_opt.planning.planner`);
3. camera poses along it at the mission's image times (0.2 Hz by default);
4. images simulated on a copy of the belief (the formulation's gain model:
   sampled observations by default, see :mod:`ipp_opt.simulate`); utility =
   gain / duration, both counted only up to the remaining budget.

Candidates whose path leaves the field or the altitude range, or stays over the
limits after stretching, keep their utility minus a *graded* penalty
proportional to the excursion, so CMA-ES always sees a slope (pycma stops on a
flat fitness and accepts NaN silently).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.constraints import geometric, limits_of
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.objectives import rate
from ipp_opt.planning.routing import needs_routing, route_knots
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState, Trajectory, velocity_ramp_times

PENALTY_PER_METRE = 50.0  # utility units lost per metre of excursion outside the box
PENALTY_PER_RATIO = 50.0  # utility units lost per unit of limit excess after stretching
SAMPLES_PER_SEGMENT = 12  # inner-loop limit check; the flown plan is checked exactly
HEADROOM = 0.9  # fraction of the limits plans aim at when the next replan starts moving:
# from a start at a limit, every time scaling can fail; below it there is room to turn
RETIME_TOL = 0.02  # sampled maxima within 2 % of the planning target need no re-timing
MIN_SEGMENT_M = 1e-3  # viewpoints closer than this to the previous one are nudged apart


def path_points(position, waypoints, max_altitude: float) -> np.ndarray:
    """(H + 1, 3) knots of a path: the current ``position`` then ``waypoints``
    ((H, 3), m), with any point that coincides with its predecessor (closer
    than ``MIN_SEGMENT_M``) moved vertically by that much, away from
    ``max_altitude``, so every segment has a length."""
    pts = np.vstack([np.asarray(position, float), np.asarray(waypoints, float).reshape(-1, 3)])
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    for i in np.flatnonzero(gaps < MIN_SEGMENT_M):
        step = MIN_SEGMENT_M if pts[i, 2] + MIN_SEGMENT_M <= max_altitude else -MIN_SEGMENT_M
        pts[i + 1, 2] = pts[i, 2] + step
    return pts


def _box(scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` (3,) m: the field's rectangle shrunk by its clearance (the
    field's edge keeps it) and the altitude range."""
    f, lim = scenario.field, scenario.limits
    m = float(getattr(f, "clearance_m", 0.0))
    return (
        np.array([m, m, lim.min_altitude]),
        np.array([f.size_x - m, f.size_y - m, lim.max_altitude]),
    )


@dataclass(frozen=True, eq=False)
class Candidate:
    """A scored candidate path.

    ``waypoints``: (H, 3) m, the viewpoints after the current position;
    ``trajectory``: from the current state through them; ``utility``: gain per
    second minus penalties; ``gain``: drop of the objective's value over the
    simulated images; ``penalty``: what was subtracted; ``image_times``: (K,)
    s after the plan starts.
    """

    waypoints: np.ndarray
    trajectory: Trajectory
    utility: float
    gain: float
    penalty: float
    image_times: np.ndarray


class PathEvaluator:
    """Scores candidate viewpoint sequences from one replanning state.

    Parameters
    ----------
    context : :class:`~ipp_opt.planning.context.ReplanContext`
        The replan's values, read from it (never copied): the scenario, the UAV's
        ``state`` (position, velocity, acceleration), ``first_image_s`` and
        ``period_s`` (the camera's clock, :meth:`ReplanContext.image_times`),
        ``remaining_s`` (a plan is cut there: only the images and the time before it
        count), ``generator`` (the closed form in the inner loop), ``limit_fraction``
        (plans are timed to this fraction of the speed and acceleration limits: 1 when
        the next replan starts at rest, :data:`HEADROOM` otherwise) and
        ``constraints`` (the timing aims at ``limit_fraction`` x their tightest speed,
        acceleration (and jerk) norms, :attr:`limits`; their geometric constraints are
        routed around and penalised).
    sim : MLSimulation or None
        The belief and the objective's cell value, fixed for this replan (``None``: an
        evaluator that only times paths, :meth:`trajectory`).
    terminal : optional terminal value (:mod:`ipp_opt.planning.terminal`): what the
        belief a candidate leaves is worth to the next step; its gain and time are
        added to the candidate's before the rate is taken (only while budget is
        left after the candidate).
    time_shape : (S,) array, optional
        Per-segment factors applied to the velocity-ramp times before the uniform
        scaling (a candidate with another segment count ignores them): the ratios
        the segment-timing NLP chose for the greedy path, so candidates are timed
        like the flown plan (:class:`~ipp_opt.planning.flyable.NLPTiming`).
    """

    def __init__(
        self, context: ReplanContext, sim: MLSimulation | None, *, terminal=None, time_shape=None
    ):
        self.context = context
        self.sim = sim
        self.terminal = terminal
        self.time_shape = None if time_shape is None else np.asarray(time_shape, float)
        self.lower, self.upper = _box(context.scenario)
        self.limits = limits_of(context.constraints)
        self.geometric = geometric(context.constraints)
        self._route = needs_routing(self.geometric)
        self.evaluations = 0
        self.target = self.limits.scaled(context.limit_fraction)
        start = context.state
        # time scaling is exact only when no start derivative is fixed away from zero
        self._from_rest = not (
            np.any(start.velocity)
            or np.any(start.acceleration)
            or np.any(getattr(start, "jerk", 0.0))
        )
        self._tau = np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT)
        self._basis_cache = None

    @classmethod
    def from_state(
        cls,
        scenario,
        sim: MLSimulation | None,
        generator,
        start: BoundaryState,
        first_image_s: float,
        limit_fraction: float = 1.0,
        remaining_s: float = np.inf,
        terminal=None,
        time_shape=None,
        constraints=None,
    ) -> PathEvaluator:
        """An evaluator outside a replan (a rollout's continuation, tests, benchmarks):
        its own :class:`~ipp_opt.planning.context.ReplanContext` from these values
        (``start`` the UAV's state, ``first_image_s`` and ``remaining_s`` in seconds,
        ``constraints`` the list, default the scenario's own)."""
        context = ReplanContext(
            scenario,
            None,
            start,
            0.0,
            first_image_s,
            constraints=constraints,
            generator=generator,
            limit_fraction=limit_fraction,
            remaining_s=remaining_s,
        )
        return cls(context, sim, terminal=terminal, time_shape=time_shape)

    # the replan's values, read from the context (one copy of each)
    scenario = property(lambda self: self.context.scenario)
    start = property(lambda self: self.context.state)
    generator = property(lambda self: self.context.generator)
    first_image_s = property(lambda self: self.context.first_image_s)
    period_s = property(lambda self: self.context.period_s)
    remaining_s = property(lambda self: self.context.remaining_s)
    limit_fraction = property(lambda self: self.context.limit_fraction)
    constraints = property(lambda self: self.context.constraints)

    def trajectory(self, waypoints) -> tuple[Trajectory, tuple[float, float]]:
        """Minimum-snap trajectory through ``waypoints`` ((H, 3), m) from the
        start, timed like the plan that would be flown, and its check
        ``(ratio, out)``: the sampled maxima over the planning target (1 = at
        ``limit_fraction`` x the limits) and the excursion outside the box (m).

        The velocity-ramp times are scaled by one factor so that the sampled
        maxima reach the target, as :func:`ipp_opt.trajectory.scale_to_limits`
        does exactly for the flown plan; the image positions scored here are
        then those the UAV would really fly over.  From rest the scaled curve is
        the same polynomial in normalised time (no new solve); from a moving
        start it is solved again.
        """
        pts = path_points(self.start.position, waypoints, self.upper[2])
        if self._route:  # around no-fly zones, as the flown plan will be
            routed = route_knots(pts, self.geometric)
            pts = pts if isinstance(routed, str) else routed[0]
        times = velocity_ramp_times(pts, self.limits)
        if self.time_shape is not None and self.time_shape.shape == times.shape:
            times = times * self.time_shape
        traj = self.generator.solve(pts, times, self.start).trajectory
        ratio, out = self._check(traj)
        if abs(ratio - 1.0) > RETIME_TOL:
            if self._from_rest:
                traj = Trajectory(traj.coeffs, traj.segment_times * ratio)
            else:
                traj = self.generator.solve(pts, times * ratio, self.start).trajectory
            ratio, out = self._check(traj)
        return traj, (ratio, out)

    def _basis(self, n_coeffs: int) -> np.ndarray:
        """(3M, C): tau^k and its first two derivatives at the M check taus, stacked."""
        if self._basis_cache is None or self._basis_cache.shape[1] != n_coeffs:
            k = np.arange(n_coeffs)
            tau = self._tau[:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                b0 = tau**k
                b1 = np.where(k >= 1, k * tau ** np.maximum(k - 1, 0), 0.0)
                b2 = np.where(k >= 2, k * (k - 1) * tau ** np.maximum(k - 2, 0), 0.0)
            self._basis_cache = np.concatenate([b0, b1, b2])
        return self._basis_cache

    def _samples(self, traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at the check samples, each (S, M, 3)."""
        b = self._basis(traj.coeffs.shape[1])
        out = np.matmul(b, traj.coeffs)  # (S, 3M, 3)
        m = len(self._tau)
        inv_t = (1.0 / traj.segment_times)[:, None, None]
        return out[:, :m], out[:, m : 2 * m] * inv_t, out[:, 2 * m :] * (inv_t * inv_t)

    def _check(self, traj: Trajectory) -> tuple[float, float]:
        """Sampled limit ratio over the planning target (speed scales with
        1/stretch, acceleration with 1/stretch^2, so this is the stretch that
        reaches the target) and the summed geometric penalty (m: excursions out of
        the boundary and altitude range, depth into no-fly zones)."""
        p, v, a = self._samples(traj)
        v2 = (v * v).sum(axis=2).max()
        a2 = (a * a).sum(axis=2).max()
        ratio = max(np.sqrt(v2) / self.target.max_speed, a2**0.25 / np.sqrt(self.target.max_accel))
        if self.target.max_jerk is not None:  # jerk scales with 1/stretch^3
            ratio = max(ratio, self._jerk_stretch(traj))
        out = sum(c.penalty(p, v, a) for c in self.geometric)
        return float(ratio), float(out)

    def _jerk_stretch(self, traj: Trajectory) -> float:
        """The stretch that brings the sampled jerk to the target's jerk limit."""
        n = traj.coeffs.shape[1]
        k = np.arange(n)
        with np.errstate(divide="ignore", invalid="ignore"):
            b3 = np.where(
                k >= 3, k * (k - 1) * (k - 2) * self._tau[:, None] ** np.maximum(k - 3, 0), 0.0
            )
        j = np.matmul(b3, traj.coeffs) / (traj.segment_times**3)[:, None, None]
        j2 = (j * j).sum(axis=2).max()
        return float(j2 ** (1.0 / 6.0) / self.target.max_jerk ** (1.0 / 3.0))

    def image_times(self, duration: float) -> np.ndarray:
        """(K,) seconds after the plan starts at which the camera fires
        (:meth:`ReplanContext.image_times`)."""
        return self.context.image_times(duration)

    def evaluate(self, waypoints) -> Candidate:
        """Score one candidate ((H, 3) viewpoints, m)."""
        self.evaluations += 1
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 3)
        traj, check = self.trajectory(wp)
        return self.score(traj, wp, check)

    def score(self, traj: Trajectory, waypoints=None, check=None) -> Candidate:
        """Score a trajectory that starts at the current state: images at the
        camera's times, simulated gain, utility = gain / duration - penalties.

        ``check``: ``(ratio, out)`` from :meth:`trajectory`, penalising sampled
        maxima still over the target and excursions outside the box; ``None``
        (a plan already checked exactly) penalises box excursions only.
        """
        flown_s = min(traj.duration, self.remaining_s)  # the budget cuts the plan
        t_img = self.image_times(flown_s)
        ratio, out = check if check is not None else (1.0, self._check(traj)[1])
        penalty = PENALTY_PER_METRE * out + PENALTY_PER_RATIO * max(ratio - 1.0 - RETIME_TOL, 0.0)
        poses = np.clip(traj(t_img), self.lower, self.upper)
        extra_gain, extra_s = 0.0, 0.0
        if self.terminal is not None and self.remaining_s - flown_s >= self.period_s:
            gain, after = self.sim.run(poses) if t_img.size else (0.0, self.sim.logodds)
            extra_gain, extra_s = self.terminal.value(self, after, traj.waypoints[-1])
        else:
            gain = self.sim.gain(poses) if t_img.size else 0.0
        utility = rate(gain + extra_gain, flown_s + extra_s, self.period_s) - penalty
        wp = traj.waypoints[1:] if waypoints is None else waypoints
        return Candidate(wp, traj, utility, gain, penalty, t_img)

    def cost(self, x) -> float:
        """CMA-ES fitness: ``-utility`` of the flat vector ``x`` ((3H,), m)."""
        return -self.evaluate(np.asarray(x, float).reshape(-1, 3)).utility
