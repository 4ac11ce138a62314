"""Time allocation: segment-time estimates, scaling to the limits, TOPP-RA retiming.

* :func:`velocity_ramp_times` — mav_trajectory_generation's default estimate with
  the 6.5 "magic" factor; :func:`trapezoid_times` — its rest-to-rest velocity ramp.
* :func:`scale_to_limits` — re-solve with all segment times scaled by one factor
  until the exact maxima meet the limits (the closed-form path's way to feasibility).
* :class:`TimeOptimal` (in :mod:`ipp_opt.trajectory.retime`, re-exported here) —
  time-optimal parametrisation of a trajectory's path with TOPP-RA.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ipp_opt.trajectory.feasibility import DYNAMICS_TOL, TrajectoryInfeasible
from ipp_opt.trajectory.limits import jerk_limit, limit_values
from ipp_opt.trajectory.polynomial import Trajectory
from ipp_opt.trajectory.problem import (
    BoundaryState,
    Solution,
    validate_inputs,
    validate_waypoints,
)
from ipp_opt.trajectory.retime import TimeOptimal, TimingResult

__all__ = [
    "MIN_WAYPOINT_DISTANCE",
    "SCALE_MAX_ITER",
    "SCALE_MAX_FACTOR",
    "SCALE_TOL",
    "TimeOptimal",
    "TimingResult",
    "scale_to_limits",
    "stretch_until_feasible",
    "trapezoid_times",
    "velocity_ramp_times",
]

MIN_WAYPOINT_DISTANCE = 1e-9
"""Consecutive waypoints closer than this (m) are duplicates for the time allocators."""

SCALE_TOL = 1e-3
""":func:`scale_to_limits` stops once the tighter of the two limits is used to within
this fraction: ``1 - SCALE_TOL <= max(v/v_max, a/a_max) <= 1 + DYNAMICS_TOL``."""

SCALE_MAX_ITER = 30
"""Most re-solves :func:`scale_to_limits` tries before giving up."""

SCALE_MAX_FACTOR = 1e3
"""Largest total time stretch :func:`scale_to_limits` tries before giving up."""

SCALE_STALL = 1e-3
"""A stretch improving the worst limit ratio by less than this fraction is followed by
a doubling; one that makes it worse makes :func:`scale_to_limits` minimise the ratio."""


def _minimise_ratio(measure, lo: float, hi: float):
    """Minimise the worst limit ratio over the scale on ``[lo, hi]`` (log-bounded)."""
    from scipy.optimize import minimize_scalar

    cache = {}

    def f(log_lam: float) -> float:
        cache[log_lam] = measure(math.exp(log_lam))
        return cache[log_lam][0]

    minimize_scalar(
        f, bounds=(math.log(lo), math.log(hi)), method="bounded", options={"xatol": 1e-3}
    )
    key = min(cache, key=lambda k: cache[k][0])  # the best evaluated, not just the last
    return math.exp(key), cache[key][0], cache[key][2]


def _distances(waypoints) -> np.ndarray:
    w = validate_waypoints(waypoints)
    d = np.linalg.norm(np.diff(w, axis=0), axis=1)
    if (d < MIN_WAYPOINT_DISTANCE).any():
        i = int(np.argmax(d < MIN_WAYPOINT_DISTANCE))
        raise ValueError(
            f"waypoints[{i}] and waypoints[{i + 1}] coincide ({w[i].tolist()}); "
            "consecutive waypoints must differ"
        )
    return d


def velocity_ramp_times(waypoints, limits, magic_factor: float = 6.5) -> np.ndarray:
    """Initial segment times, mav_trajectory_generation's default estimate.

    ``T_i = 2 d_i / v_max · (1 + κ · v_max / a_max · exp(−2 d_i / v_max))`` with the
    segment length ``d_i`` and ``κ = magic_factor`` (6.5, "determined in a student
    project"). This is ``estimateSegmentTimesNfabian``, which mav's
    ``estimateSegmentTimes`` calls by default: a velocity ramp with average speed
    ``v_max / 2`` on long segments and extra time on short ones, where a polynomial
    has to accelerate and brake within the segment. (mav's function literally named
    ``estimateSegmentTimesVelocityRamp`` has no 6.5 factor: that is
    :func:`trapezoid_times` here.) Follow with :func:`scale_to_limits`.

    Parameters
    ----------
    waypoints : (N, 3) array, m
        ``N >= 2`` finite points, consecutive ones distinct.
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
    magic_factor : float
        κ, non-negative.

    Returns
    -------
    (N - 1,) array, s
    """
    vmax, amax = limit_values(limits)
    kappa = float(magic_factor)
    if not math.isfinite(kappa) or kappa < 0:
        raise ValueError(f"magic_factor must be finite and non-negative, got {magic_factor!r}")
    d = _distances(waypoints)
    return 2.0 * d / vmax * (1.0 + kappa * vmax / amax * np.exp(-2.0 * d / vmax))


def trapezoid_times(
    waypoints, limits, time_factor: float = 1.0, min_segment_time: float = 0.1
) -> np.ndarray:
    """Rest-to-rest velocity-ramp (trapezoid/triangle) times per segment.

    ``T = 2 sqrt(d / a_max)`` if ``d < v_max² / a_max`` else
    ``d / v_max + v_max / a_max``, times ``time_factor``, at least
    ``min_segment_time`` (mav_trajectory_generation's
    ``estimateSegmentTimesVelocityRamp``, where the minimum is 0.1 s).

    Parameters
    ----------
    waypoints : (N, 3) array, m
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
    time_factor : float
        Positive multiplier (mav: "in [1, inf)").
    min_segment_time : float
        Non-negative lower bound, s.

    Returns
    -------
    (N - 1,) array, s
    """
    vmax, amax = limit_values(limits)
    factor = float(time_factor)
    if not math.isfinite(factor) or factor <= 0:
        raise ValueError(f"time_factor must be positive and finite, got {time_factor!r}")
    tmin = float(min_segment_time)
    if not math.isfinite(tmin) or tmin < 0:
        raise ValueError(f"min_segment_time must be finite and >= 0, got {min_segment_time!r}")
    d = _distances(waypoints)
    ramp = np.where(d < vmax * vmax / amax, 2.0 * np.sqrt(d / amax), d / vmax + vmax / amax)
    return np.maximum(ramp * factor, tmin)


def scale_to_limits(
    generator,
    waypoints,
    segment_times,
    limits,
    start: BoundaryState | None = None,
    *,
    allow_shrink: bool = True,
    tol: float = SCALE_TOL,
    max_iter: int = SCALE_MAX_ITER,
) -> Solution:
    """Solve with all segment times scaled by one factor λ so the limits are met.

    Each step re-solves ``generator.solve(waypoints, λ · segment_times, start)``,
    measures the exact maxima, and updates ``λ ← λ · max(v/v_max, sqrt(a/a_max))``.
    That update is exact in one step when the boundary derivatives are zero (the
    optimum then is the time-scaled curve ``p(t/λ)``: speed ∝ 1/λ, acceleration
    ∝ 1/λ²); for a ``time_homogeneous`` generator (e.g. :class:`ClosedFormMinSnap`)
    and a start at rest the
    scaled trajectory is then built directly from one solve (same normalised
    coefficients, times ``λ T``, cost ``λ^(1−2r)`` times). Otherwise (a moving start,
    or any other generator) fixed-point steps find a bracket
    ``[infeasible λ, feasible λ]`` and Illinois regula falsi on
    ``log(ratio)`` vs ``log λ`` closes it; if stretching makes the ratio worse before it
    is feasible (a fast start away from the next waypoint), the ratio is minimised
    over ``λ`` and, if even its minimum exceeds the limits, the call raises.

    Parameters
    ----------
    generator : :class:`~ipp_opt.trajectory.generator.TrajectoryGenerator`
        E.g. :class:`~ipp_opt.trajectory.minsnap.ClosedFormMinSnap`.
    waypoints : (N, 3) array, m
    segment_times : (N - 1,) array, s
        Initial times, e.g. from :func:`velocity_ramp_times`.
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
        and optionally ``max_jerk`` (m/s³, e.g. :class:`DynamicLimits`): then jerk is
        met too (``∝ 1/λ³``: the update takes ``cbrt(j/j_max)`` as well).
    start : BoundaryState, optional
        Moving start; its speed and acceleration must be within the limits.
    allow_shrink : bool
        Also shorten the times when they are slower than needed (default), so the
        result touches a limit; ``False`` only stretches (as mav_trajectory_generation).
    tol : float
        Relative tightness, see :data:`SCALE_TOL`.
    max_iter : int
        Most solves.

    Returns
    -------
    Solution
        Passes :func:`~ipp_opt.trajectory.feasibility.meets_limits`;
        ``iterations`` counts the solves and ``solve_ms`` their total time.

    Raises
    ------
    TrajectoryInfeasible
        The start state exceeds the limits (``status="start-infeasible"``), or no
        scale within :data:`SCALE_MAX_FACTOR` meets them (``"scale-failed"``).
    """
    t0 = time.perf_counter()
    vmax, amax = limit_values(limits)
    w, times, start = validate_inputs(waypoints, segment_times, start)
    tol = _check_settings(tol, max_iter)
    _check_start(start, vmax, amax)
    homogeneous = generator.time_homogeneous and not (
        np.any(start.velocity) or np.any(start.acceleration) or np.any(start.jerk)
    )
    jmax = jerk_limit(limits)
    if homogeneous:
        return _scale_homogeneous(generator, w, times, start, (vmax, amax, jmax), allow_shrink, t0)
    scaler = _Scaler(generator, w, times, start, vmax, amax, jmax)
    lo, hi = _bracket(scaler, tol, allow_shrink, max_iter)
    best = hi[2]
    if lo is not None and hi[1] < 1 - tol:
        best = _regula_falsi(scaler, lo, hi, tol, max_iter)
    ms = (time.perf_counter() - t0) * 1e3
    return Solution(best.trajectory, best.cost, best.status, ms, iterations=scaler.n_solves)


def _check_settings(tol, max_iter) -> float:
    """``tol`` as a float in (0, 1); raise unless ``max_iter`` is a positive integer."""
    tol = float(tol)
    if not 0 < tol < 1:
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")
    if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
    return tol


def _check_start(start: BoundaryState, vmax: float, amax: float) -> None:
    """Raise ``TrajectoryInfeasible("start-infeasible")`` if the start state is over a
    limit: no time scaling can fix that."""
    v0, a0 = float(np.linalg.norm(start.velocity)), float(np.linalg.norm(start.acceleration))
    if v0 > vmax * (1 + DYNAMICS_TOL) or a0 > amax * (1 + DYNAMICS_TOL):
        raise TrajectoryInfeasible(
            f"start state exceeds the limits (|v0| = {v0:.6g} m/s, |a0| = {a0:.6g} m/s²; "
            f"limits {vmax:g}, {amax:g}): no time scaling can fix it",
            status="start-infeasible",
        )


def _scale_homogeneous(generator, w, times, start, limits, allow_shrink, t0) -> Solution:
    """Zero boundary derivatives: the optimum for λT is p(t/λ), i.e. the same
    normalised-time coefficients. One solve gives the exact scale (``limits``:
    ``(v_max, a_max, j_max or None)``)."""
    vmax, amax, jmax = limits
    sol = generator.solve(w, times, start)
    rv = sol.trajectory.peak_speed()[0] / vmax
    ra = sol.trajectory.peak_accel()[0] / amax
    lam = max(rv, math.sqrt(ra))
    if jmax is not None:  # jerk ∝ 1/λ³
        lam = max(lam, (sol.trajectory.peak_jerk()[0] / jmax) ** (1.0 / 3.0))
    if not allow_shrink:
        lam = max(lam, 1.0)
    if not (math.isfinite(lam) and 0 < lam <= SCALE_MAX_FACTOR):
        raise TrajectoryInfeasible(
            f"cannot meet the limits by scaling segment times (scale {lam:.3g})",
            status="scale-failed",
        )
    traj = Trajectory(sol.trajectory.coeffs, lam * times)
    cost = sol.cost * lam ** (1 - 2 * generator.derivative)
    ms = (time.perf_counter() - t0) * 1e3
    return Solution(traj, cost, sol.status, ms, iterations=1)


class _Scaler:
    """Solves at a time scale λ and measures how far over the limits they are, counting
    the solves (:func:`scale_to_limits`' general path)."""

    def __init__(self, generator, w, times, start, vmax: float, amax: float, jmax=None) -> None:
        self.generator, self.w, self.times, self.start = generator, w, times, start
        self.vmax, self.amax, self.jmax = vmax, amax, jmax
        self.n_solves = 0

    def measure(self, lam: float):
        """``(worst ratio max(v/v_max, a/a_max[, j/j_max]), fixed-point step max(v/v_max,
        sqrt(a/a_max)[, cbrt(j/j_max)]), solution)`` of the times scaled by ``lam``."""
        self.n_solves += 1
        sol = self.generator.solve(self.w, lam * self.times, self.start)
        rv = sol.trajectory.peak_speed()[0] / self.vmax
        ra = sol.trajectory.peak_accel()[0] / self.amax
        if self.jmax is None:
            return max(rv, ra), max(rv, math.sqrt(ra)), sol
        rj = sol.trajectory.peak_jerk()[0] / self.jmax
        return max(rv, ra, rj), max(rv, math.sqrt(ra), rj ** (1.0 / 3.0)), sol

    def fail(self, detail: str):
        raise TrajectoryInfeasible(
            f"cannot meet the limits (v_max {self.vmax:g} m/s, a_max {self.amax:g} m/s²) by "
            f"scaling segment times: {detail} ({self.n_solves} solves)",
            status="scale-failed",
        )


def _bracket(scaler: _Scaler, tol: float, allow_shrink: bool, max_iter: int):
    """Phase 1: fixed-point steps from λ = 1 to a bracket ``lo`` = ``(λ, worst)``
    infeasible (or ``None``) and ``hi`` = ``(λ, worst, solution)`` feasible.  If
    stretching makes the ratio worse before it is feasible (a moving start), the ratio
    is minimised instead; raises when nothing feasible is found."""
    feasible = 1 + DYNAMICS_TOL
    lam = 1.0
    worst, step, sol = scaler.measure(lam)
    lo = hi = None  # (lam, worst[, sol])
    prev = None
    while scaler.n_solves < max_iter:
        if worst <= feasible:
            hi = (lam, worst, sol)
            if worst >= 1 - tol or not allow_shrink or lo is not None:
                break
            nxt = lam * min(step, 0.9) if step < 1 else lam * 0.5
        else:
            if hi is None and prev is not None and worst >= prev[1]:
                # stretching made it worse (moving start): the ratio has a minimum before
                lam_min, g_min, sol_min = _minimise_ratio(scaler.measure, prev[0] / 2, lam)
                if g_min > feasible:
                    scaler.fail(f"the best scale x{lam_min:.3g} still exceeds them by x{g_min:.4f}")
                hi = (lam_min, g_min, sol_min)
                break
            stalled = prev is not None and worst > prev[1] * (1 - SCALE_STALL)
            lo = prev = (lam, worst)
            if hi is not None:
                break
            nxt = lam * max(step, 2.0 if stalled else 1.0 + tol)
            if nxt > SCALE_MAX_FACTOR:
                scaler.fail(f"still x{worst:.4f} over at x{lam:.3g}")
        lam = nxt
        worst, step, sol = scaler.measure(lam)
    if hi is None:
        scaler.fail(f"still x{worst:.4f} over at x{lam:.3g}")
    return lo, hi


def _regula_falsi(scaler: _Scaler, lo, hi, tol: float, max_iter: int):
    """Phase 2: Illinois regula falsi on log(worst ratio) vs log(scale) in [lo, hi]
    (lo faster and infeasible, hi slower and feasible), towards the limit.  Returns the
    last feasible solution found (the fastest so far)."""
    feasible = 1 + DYNAMICS_TOL
    best = hi[2]
    target = math.log(1 - 0.5 * tol)
    xa, fa = math.log(lo[0]), math.log(lo[1]) - target
    xb, fb = math.log(hi[0]), math.log(hi[1]) - target
    side = 0
    while scaler.n_solves < max_iter and xb - xa > math.log1p(tol) and hi[1] < 1 - tol:
        x = (xa * fb - xb * fa) / (fb - fa)
        if not xa < x < xb:
            x = 0.5 * (xa + xb)
        worst, _, sol = scaler.measure(math.exp(x))
        fx = math.log(worst) - target
        if worst <= feasible:
            hi, best = (math.exp(x), worst, sol), sol
            xb, fb = x, fx
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            xa, fa = x, fx
            if side == 1:
                fb *= 0.5
            side = 1
    return best


def stretch_until_feasible(
    generator,
    waypoints,
    segment_times,
    start: BoundaryState | None = None,
    *,
    factor: float = 1.25,
    max_tries: int = 8,
) -> Solution:
    """Solve with a limit-enforcing generator, stretching all times until it succeeds.

    For generators that enforce the limits themselves (e.g.
    :class:`~ipp_opt.trajectory.minsnap.QPMinSnap`), whose QP is infeasible when the
    segment times are too short (the 6.5-factor estimate can be ≈10 % short for a
    polynomial). Each failure with
    :class:`~ipp_opt.trajectory.feasibility.TrajectoryInfeasible` multiplies every
    segment time by ``factor``.

    Parameters
    ----------
    generator : object with ``solve(waypoints, segment_times, start) -> Solution``
    waypoints : (N, 3) array, m
    segment_times : (N - 1,) array, s
    start : BoundaryState, optional
    factor : float
        Stretch per failure, > 1.
    max_tries : int
        Most solves.

    Returns
    -------
    Solution
        From the first successful solve; ``iterations`` counts the solves and
        ``solve_ms`` their total time.

    Raises
    ------
    TrajectoryInfeasible
        The last failure, if every try fails.
    """
    t0 = time.perf_counter()
    factor = float(factor)
    if not (math.isfinite(factor) and factor > 1):
        raise ValueError(f"factor must be finite and > 1, got {factor!r}")
    if not isinstance(max_tries, (int, np.integer)) or max_tries < 1:
        raise ValueError(f"max_tries must be a positive integer, got {max_tries!r}")
    times = np.asarray(segment_times, dtype=float)
    for k in range(int(max_tries)):
        try:
            sol = generator.solve(waypoints, times * factor**k, start)
        except TrajectoryInfeasible as exc:
            last = exc
            continue
        ms = (time.perf_counter() - t0) * 1e3
        return Solution(sol.trajectory, sol.cost, sol.status, ms, iterations=k + 1)
    raise TrajectoryInfeasible(
        f"still infeasible after stretching the times by x{factor ** (max_tries - 1):.3g}: {last}",
        status=last.status,
    )
