"""Constraint objects (ipp_opt.constraints), routing around zones, and the refactor's
promise: on the plain rectangle the missions give exactly the numbers they gave before."""

from __future__ import annotations

import dataclasses

import goldens
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt.constraints import (
    AccelNorm,
    JerkNorm,
    Region,
    SpeedNorm,
    check,
    for_scenario,
    limits_of,
)
from ipp_opt.geometry import Polygon, rectangle
from ipp_opt.planning.flyable import make_flyable
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.routing import route_knots
from ipp_opt.scenario import Scenario
from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    DynamicLimits,
    TrajectoryInfeasible,
    box_excursion,
    check_dynamics,
    stretch_until_feasible,
    velocity_ramp_times,
)

# Recorded with the code before the constraint objects existed (commit b971faf): the
# default rectangle must take the same decisions and give the same numbers (within the
# cross-machine tolerance of tests/goldens.py). The two time-varying missions were
# re-recorded when the objective's draws got their own stream (common random numbers
# across formulations, ipp_opt/planning/mission.py); the others did not change with it.
# information-global/5/60 was re-recorded when the 1 m clearance (field.clearance_m) came:
# its global CMA-ES may no longer place viewpoints within 1 m of the edges; so were the two
# chaotic *-nlp goldens, whose missions moved within their coarse tolerance (the other
# four, and both lawnmower missions, fly exactly as before). When each part got its own
# random stream (ipp_opt/planning/streams.py) the four that draw (CMA-ES, rollout) were
# re-recorded; the greedy *-none and lawnmower missions did not change.
RECTANGLE = [k for k in goldens.CASES if k != "lawnmower/0/300"]


@pytest.mark.parametrize("key", RECTANGLE)
def test_rectangle_missions_give_the_numbers_they_gave_before(key):
    name, seed, budget, _ = goldens.CASES[key]
    r = run_mission(dataclasses.replace(Scenario(), budget_s=budget), formulations.get(name), seed)
    goldens.assert_matches(r, key)


def _random_trajectory(rng, n=5, spread=20.0, times=1.5):
    w = rng.uniform(-spread, spread, size=(n, 3)) + np.array([25.0, 25.0, 20.0])
    t = rng.uniform(0.5, 2.0, size=n - 1) * times
    return ClosedFormMinSnap().solve(w, t).trajectory


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_norm_constraints_agree_with_check_dynamics(seed):
    rng = np.random.default_rng(seed)
    traj = _random_trajectory(rng)
    lim = DynamicLimits(rng.uniform(1, 6), rng.uniform(0.5, 4))
    cons = (SpeedNorm(lim.max_speed), AccelNorm(lim.max_accel))
    rep, dyn = check(traj, cons), check_dynamics(traj, lim)
    assert rep.ok == dyn.ok
    assert rep.items[0].excess == pytest.approx(max(dyn.max_speed - lim.max_speed, 0.0))
    assert rep.items[1].excess == pytest.approx(max(dyn.max_accel - lim.max_accel, 0.0))
    # the uniform stretch that brings the peak to the limit, checked by doing it
    lam = max(c.stretch(traj) for c in cons)
    slowed = type(traj)(traj.coeffs, traj.segment_times * lam)
    rep = check_dynamics(slowed, lim)
    assert rep.ok
    assert max(rep.speed_ratio, rep.accel_ratio) == pytest.approx(1.0, rel=1e-9)


def test_jerk_norm_is_exact_against_dense_sampling():
    traj = _random_trajectory(np.random.default_rng(3))
    t = np.linspace(0, traj.duration, 200_001)
    sampled = np.linalg.norm(traj(t, order=3), axis=1).max()
    peak, _ = JerkNorm(1.0).peak(traj)
    assert sampled <= peak * (1 + 1e-9)
    assert peak == pytest.approx(sampled, rel=1e-4)


def test_limits_of_reads_the_tightest_norms_and_needs_both():
    got = limits_of([SpeedNorm(3.0), AccelNorm(1.5), SpeedNorm(2.0)])
    assert (got.max_speed, got.max_accel) == (2.0, 1.5)
    with pytest.raises(ValueError, match="acceleration"):
        limits_of([SpeedNorm(3.0)])
    with pytest.raises(ValueError, match="speed.limit"):
        SpeedNorm(-1.0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_box_region_is_the_old_box_check_and_the_polygon_region_agrees(seed):
    rng = np.random.default_rng(seed)
    traj = _random_trajectory(rng, spread=30.0)
    box = Region(rectangle(50.0, 50.0), 1.0, 45.0, box=True)
    poly = Region(rectangle(50.0, 50.0), 1.0, 45.0, box=False)
    old = box_excursion(traj, [0, 0, 1.0], [50, 50, 45.0])
    assert box.excess(traj)[0] == old
    # a polygon's excursion is the distance outside it; the box's is per axis: equal
    # within the polygon check's certified resolution when the excursion is on one side
    assert (poly.excess(traj)[0] > 1e-6) == (old > 1e-6)


ZONE = Polygon(np.array([[20.0, 15.0], [30.0, 15.0], [30.0, 35.0], [20.0, 35.0]]), name="zone")


def _zone_scenario(zones=(ZONE,), clearance_m=1.0):
    from ipp_opt.field import FieldSpec
    from ipp_opt.scenario import StartState

    field = FieldSpec(
        no_fly=tuple(tuple(map(tuple, z.vertices)) for z in zones), clearance_m=clearance_m
    )
    return Scenario(field=field, start=StartState(np.array([5.0, 5.0, 45.0])))


def test_a_zone_constraint_catches_a_straight_crossing_and_routing_avoids_it():
    sc = _zone_scenario()
    cons = for_scenario(sc)
    assert [type(c).__name__ for c in cons] == [
        "DerivativeNorm",
        "DerivativeNorm",
        "Region",
        "NoFlyZone",
    ]
    a, b = np.array([10.0, 25.0, 10.0]), np.array([40.0, 25.0, 14.0])
    straight = ClosedFormMinSnap().solve(np.vstack([a, b]), np.array([15.0])).trajectory
    rep = check(straight, cons)
    assert not rep.ok and "no-fly zone 0" in rep.failures()
    # 5 m deep at the centre line, 6 m into the zone grown by its 1 m clearance
    assert rep.items[3].excess == pytest.approx(6.0, abs=2e-3)
    knots, index = route_knots(np.vstack([a, b]), cons)
    assert index.tolist() == [0, len(knots) - 1] and len(knots) >= 3
    for p, q in zip(knots[:-1], knots[1:], strict=True):
        assert ZONE.segment_outside(p[:2], q[:2])
    assert np.all(np.diff(knots[:, 2]) >= 0)  # altitude interpolated along the detour


def test_make_flyable_routes_around_a_zone_and_the_result_passes_every_check():
    sc = _zone_scenario()
    state = BoundaryState(np.array([10.0, 25.0, 10.0]))
    got, why = make_flyable(sc, ClosedFormMinSnap(), state, np.array([[40.0, 25.0, 14.0]]))
    assert got is not None, why
    assert got.detours > 0 and got.repair.startswith("route")
    assert check(got.trajectory, for_scenario(sc)).ok
    t = np.linspace(0, got.trajectory.duration, 50_001)  # dense-sampling oracle
    xy = got.trajectory(t)[:, :2]
    assert not ZONE.contains(xy).any() or ZONE.signed_distance(xy).min() >= -1e-6
    assert got.knot_of[-1] == got.trajectory.n_segments


def test_a_viewpoint_inside_a_zone_is_never_flown_to():
    sc = _zone_scenario()
    state = BoundaryState(np.array([10.0, 25.0, 10.0]))
    got, why = make_flyable(sc, ClosedFormMinSnap(), state, np.array([[25.0, 25.0, 14.0]]))
    assert got is None and "zone" in why


@pytest.mark.parametrize("m", [0.0, 1.0])
def test_the_qp_keeps_a_corridor_around_a_zone_that_plain_minimum_snap_cuts(m):
    # around two of the zone's corners, 0.3 m clear of the zone's clearance m, with
    # uneven segment times: the unconstrained minimum snap cuts into the zone (by 3.6 m)
    sc = _zone_scenario(clearance_m=m)
    cons = for_scenario(sc)
    geo = tuple(c for c in cons if c.kind == "geometric")
    d = 0.3 + m
    knots = np.array(
        [[10, 25, 10], [20 - d, 35 + d, 10], [30 + d, 35 + d, 10], [30 + d, 15 - d, 10],
         [40, 10, 10]], float,
    )  # fmt: skip
    times = np.array([1.455, 0.905, 0.561, 0.525]) * velocity_ramp_times(knots, sc.limits)
    free = ClosedFormMinSnap().solve(knots, times).trajectory
    assert not check(free, geo).ok  # the case is real
    qp = ClosedFormMinSnap().constrained(sc.limits, geo)
    traj = stretch_until_feasible(qp, knots, times).trajectory  # as the planner's repair
    assert check(traj, cons).ok
    t = np.linspace(0, traj.duration, 100_001)  # dense oracle
    assert ZONE.signed_distance(traj(t)[:, :2]).min() >= m - 1e-6
    # without geometric constraints the QP is the old one: same path as before
    old = stretch_until_feasible(ClosedFormMinSnap().constrained(sc.limits), knots, times)
    old = old.trajectory
    assert not check(old, geo).ok


def test_a_corridor_cannot_be_built_through_a_zone():
    sc = _zone_scenario()
    geo = tuple(c for c in for_scenario(sc) if c.kind == "geometric")
    qp = ClosedFormMinSnap().constrained(sc.limits, geo)
    w = np.array([[10.0, 25.0, 10.0], [40.0, 25.0, 10.0]])
    with pytest.raises(TrajectoryInfeasible, match="corridor"):
        qp.solve(w, np.array([20.0]))


def test_every_timing_algorithm_takes_the_constraint_list():
    from ipp_opt.trajectory import TimeOptimal, scale_to_limits

    sc = Scenario()
    cons = for_scenario(sc)
    w = np.array([[25.0, 25.0, 45.0], [10.0, 10.0, 8.0], [40.0, 12.0, 14.0]])
    t = velocity_ramp_times(w, sc.limits)
    by_list = scale_to_limits(ClosedFormMinSnap(), w, t, list(cons)).trajectory
    by_limits = scale_to_limits(ClosedFormMinSnap(), w, t, sc.limits).trajectory
    assert np.array_equal(by_list.segment_times, by_limits.segment_times)
    assert check_dynamics(by_list, cons).ok == check(by_list, cons).ok
    assert TimeOptimal(cons).retime(by_list).min_duration == pytest.approx(
        TimeOptimal(sc.limits).retime(by_list).min_duration
    )
