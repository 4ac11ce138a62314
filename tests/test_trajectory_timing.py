"""Time allocation (velocity ramp, time scaling) and TOPP-RA retiming."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    DynamicLimits,
    TimeOptimal,
    TrajectoryInfeasible,
    check_dynamics,
    scale_to_limits,
    trapezoid_times,
    velocity_ramp_times,
)
from ipp_opt.trajectory.timing import SCALE_TOL

LIMITS = DynamicLimits(3.0, 1.5)
DENSE_RATE_HZ = 200.0  # dense-sampling cross-check of the exact checks
DENSE_TOL = 1e-6  # relative slack of the dense check (= DYNAMICS_TOL)
TOPP_ANALYTIC_TOL = 0.01  # straight line: TOPP-RA time vs trapezoid/triangle (issue: 1 %)


def dense_max(traj):
    _, _, v, a = traj.sample(DENSE_RATE_HZ)
    return np.linalg.norm(v, axis=1).max(), np.linalg.norm(a, axis=1).max()


def assert_within_limits(traj, limits=LIMITS):
    vmax, amax = dense_max(traj)
    assert vmax <= limits.max_speed * (1 + DENSE_TOL)
    assert amax <= limits.max_accel * (1 + DENSE_TOL)
    assert check_dynamics(traj, limits).ok


def test_velocity_ramp_formula():
    w = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 1], [3, 4, 31]], float)  # d = 5, 1, 30
    t = velocity_ramp_times(w, LIMITS)
    d = np.array([5.0, 1.0, 30.0])
    ref = 2 * d / 3 * (1 + 6.5 * 3 / 1.5 * np.exp(-2 * d / 3))
    np.testing.assert_allclose(t, ref, rtol=1e-14)
    assert t[2] == pytest.approx(20.0 * (1 + 13 * math.exp(-20)))  # long: average speed v/2
    np.testing.assert_allclose(velocity_ramp_times(w, LIMITS, magic_factor=0), 2 * d / 3)


def test_trapezoid_times():
    w = np.array([[0, 0, 0], [1.5, 0, 0], [21.5, 0, 0], [21.5, 0, 0.001]], float)
    t = trapezoid_times(w, LIMITS)
    # triangle for d < v²/a = 6 m: 2 sqrt(d/a); trapezoid: d/v + v/a; min 0.1 s
    np.testing.assert_allclose(t, [2 * math.sqrt(1.5 / 1.5), 20 / 3 + 2, 0.1])
    np.testing.assert_allclose(
        trapezoid_times(w, LIMITS, time_factor=2, min_segment_time=0)[:2], 2 * t[:2]
    )


@pytest.mark.parametrize("fn", [velocity_ramp_times, trapezoid_times])
@pytest.mark.parametrize(
    "waypoints, limits, match",
    [
        ([[0, 0, 0]], LIMITS, "N >= 2"),
        ([[0, 0, 0], [1, 1, 1], [1, 1, 1]], LIMITS, r"waypoints\[1\] and waypoints\[2\] coincide"),
        ([[0, 0, 0], [np.nan, 1, 1]], LIMITS, r"waypoints\[1\]"),
        ([[0, 0, 0], [1, 1, 1]], SimpleNamespace(max_speed=0.0, max_accel=1.0), "max_speed"),
        ([[0, 0, 0], [1, 1, 1]], SimpleNamespace(max_speed=1.0, max_accel=-2.0), "max_accel"),
    ],
)
def test_allocator_bad_inputs(fn, waypoints, limits, match):
    with pytest.raises(ValueError, match=match):
        fn(waypoints, limits)


@pytest.mark.parametrize(
    "vmax, amax", [(0, 1), (-1, 1), (1, 0), (float("nan"), 1), (1, float("inf"))]
)
def test_bad_limits(vmax, amax):
    with pytest.raises(ValueError, match="max_speed|max_accel"):
        DynamicLimits(vmax, amax)


class DuckLimits:  # the scenario's UAVLimits has more attributes; only these two are read
    max_speed = 3.0
    max_accel = 1.5
    min_altitude = 1.0


def random_waypoints(rng, n):
    return rng.uniform([0, 0, 1], [50, 50, 45], (n, 3))


@pytest.mark.parametrize("seed", range(4))
def test_scale_to_limits_rest_start_is_tight_and_feasible(seed):
    rng = np.random.default_rng(seed)
    w = random_waypoints(rng, 7)
    sol = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), DuckLimits())
    rep = check_dynamics(sol.trajectory, LIMITS)
    assert rep.ok
    assert max(rep.speed_ratio, rep.accel_ratio) >= 1 - SCALE_TOL  # a limit is touched
    assert_within_limits(sol.trajectory)
    assert sol.cost == pytest.approx(sol.trajectory.derivative_cost(4), rel=1e-9)
    np.testing.assert_allclose(sol.trajectory.waypoints, w, atol=1e-9)


def test_scale_to_limits_moving_start():
    rng = np.random.default_rng(11)
    w = random_waypoints(rng, 5)
    ahead = (w[1] - w[0]) / np.linalg.norm(w[1] - w[0])
    start = BoundaryState(w[0], 2.0 * ahead, [0.3, 0.2, -0.4])  # moving towards w[1]
    sol = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), LIMITS, start)
    rep = check_dynamics(sol.trajectory, LIMITS)
    assert rep.ok and max(rep.speed_ratio, rep.accel_ratio) >= 1 - SCALE_TOL
    np.testing.assert_allclose(sol.trajectory(0.0, 1), start.velocity, atol=1e-9)
    assert_within_limits(sol.trajectory)


def test_scale_to_limits_reports_an_unreachable_moving_start():
    # 2.9 m/s and 1.4 m/s² away from the next waypoints (1 m and 5 m behind): braking and
    # coming back exceeds a limit at every time scale
    w = np.array([[10, 10, 10], [9, 10, 10], [5, 10, 10]], float)
    start = BoundaryState(w[0], [2.9, 0, 0], [1.4, 0, 0])
    with pytest.raises(TrajectoryInfeasible, match="best scale") as err:
        scale_to_limits(ClosedFormMinSnap(), w, [3.0, 3.0], LIMITS, start)
    assert err.value.status == "scale-failed"


def test_scale_to_limits_only_stretches_when_asked():
    w = np.array([[0, 0, 10], [5, 0, 10]], float)
    slow = [100.0]
    sol = scale_to_limits(ClosedFormMinSnap(), w, slow, LIMITS, allow_shrink=False)
    assert sol.trajectory.duration == pytest.approx(100.0)
    fast = scale_to_limits(ClosedFormMinSnap(), w, slow, LIMITS)
    assert fast.trajectory.duration < 20.0


def test_scale_to_limits_rejects_start_beyond_limits():
    w = np.array([[0, 0, 10], [50, 0, 10]], float)
    start = BoundaryState(w[0], [3.5, 0, 0])
    with pytest.raises(TrajectoryInfeasible, match="start state") as err:
        scale_to_limits(ClosedFormMinSnap(), w, [20.0], LIMITS, start)
    assert err.value.status == "start-infeasible"


# ----------------------------------------------------------------- TOPP-RA


def analytic_rest_to_rest(d, v, a):
    return d / v + v / a if d >= v * v / a else 2 * math.sqrt(d / a)


@pytest.mark.parametrize("d", [0.5, 3.0, 6.0, 20.0, 80.0])  # triangle, boundary, trapezoid
def test_toppra_straight_line_matches_analytic_profile(d):
    direction = np.array([0.48, 0.6, 0.64])
    w = np.array([[5, 5, 5], [5, 5, 5] + d * direction])
    traj = ClosedFormMinSnap().solve(w, [7.0]).trajectory
    res = TimeOptimal(LIMITS, gridpoints=100).retime(traj)
    ref = analytic_rest_to_rest(d, LIMITS.max_speed, LIMITS.max_accel)
    assert res.min_duration == pytest.approx(ref, rel=TOPP_ANALYTIC_TOL)
    assert res.min_duration >= ref * (1 - 1e-9)  # never faster than the optimum
    assert res.return_code == "Ok" and res.fits(ref * 1.02) and not res.fits(ref * 0.98)
    assert res.gap == pytest.approx(7.0 / res.min_duration)
    assert res.path_error < 1e-6
    assert_within_limits(res.trajectory)


@pytest.mark.parametrize("seed", range(3))
def test_toppra_retimed_is_feasible_on_the_path_and_faster(seed):
    rng = np.random.default_rng(20 + seed)
    w = random_waypoints(rng, 6)
    poly = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), LIMITS)
    res = TimeOptimal(LIMITS).retime(poly.trajectory)
    assert res.gap >= 1.0 and res.min_duration <= poly.trajectory.duration
    assert_within_limits(res.trajectory)
    assert res.path_error < 0.01  # m: the refit stays on the polynomial's path
    np.testing.assert_allclose(res.trajectory.waypoints[[0, -1]], w[[0, -1]], atol=1e-9)
    np.testing.assert_allclose(res.trajectory(0.0, 1), 0.0, atol=1e-9)


def test_toppra_keeps_a_moving_start():
    rng = np.random.default_rng(30)
    w = random_waypoints(rng, 4)
    start = BoundaryState(w[0], [1.5, 1.0, -0.5])
    poly = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), LIMITS, start)
    res = TimeOptimal(LIMITS).retime(poly.trajectory)
    np.testing.assert_allclose(res.trajectory(0.0, 1), start.velocity, atol=1e-6)
    assert_within_limits(res.trajectory)


def test_toppra_fails_loudly():
    w = np.array([[0, 0, 10], [30, 0, 10]], float)
    start = BoundaryState(w[0], [5.0, 0, 0])  # faster than v_max: TOPP-RA cannot start
    traj = ClosedFormMinSnap().solve(w, [10.0], start).trajectory
    with pytest.raises(TrajectoryInfeasible, match="TOPP-RA failed") as err:
        TimeOptimal(LIMITS).retime(traj)
    assert err.value.status != "Ok"
    with pytest.raises(ValueError, match="gridpoints"):
        TimeOptimal(LIMITS, gridpoints=1)
    with pytest.raises(ValueError, match="Trajectory"):
        TimeOptimal(LIMITS).retime(w)
