"""Flyable plans: the repairs (densify, QP) and the safe fallbacks, and missions that
always finish (issue [Hardening] deliverable 1 and the random-scenario property)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import Scenario
from ipp_opt.field import FieldSpec, ThomasClusters
from ipp_opt.planning import planner
from ipp_opt.planning.acceptance import HoldOut
from ipp_opt.planning.flyable import (
    BOX_TOL_M,
    densify,
    flight_box,
    make_flyable,
    safe_plan,
)
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.terminal import NextImage
from ipp_opt.scenario import StartState, UAVLimits
from ipp_opt.sensor import Camera
from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    scale_to_limits,
    velocity_ramp_times,
)

DENSE_HZ = 200.0  # the oracle samples the flown polynomial this densely
LIMIT_TOL = 1e-6  # relative slack on the limits at the oracle's samples
SCEN = Scenario()
GEN = ClosedFormMinSnap()

# found by a 120-mission sweep: classification-none, seed 101, fifth replan. The
# time-scaled minimum snap swings 11 m out of the field before the sharp reversal at
# the end (a 26 m segment followed by a 14 m one back).
OVERSHOOT_START = BoundaryState(np.array([25.0, 41.91709623, 14.0]))
OVERSHOOT_WPS = np.array(
    [
        [31.73, 40.19, 17.0],
        [38.45, 38.45, 20.0],
        [40.19, 23.27, 17.0],
        [41.92, 8.08, 14.0],
        [23.27, 26.73, 11.0],
        [4.62, 45.38, 8.0],
        [18.21, 45.38, 8.0],
    ]
)


def dense_check(traj, scenario, start=None):
    """Independent oracle: limits and box on dense samples of the polynomial."""
    t = np.linspace(0.0, traj.duration, max(int(traj.duration * DENSE_HZ), 1000))
    lim = scenario.limits
    assert np.linalg.norm(traj(t, 1), axis=1).max() <= lim.max_speed * (1 + LIMIT_TOL)
    assert np.linalg.norm(traj(t, 2), axis=1).max() <= lim.max_accel * (1 + LIMIT_TOL)
    lo, hi = flight_box(scenario)
    p = traj(t)
    assert np.all(p >= lo - BOX_TOL_M) and np.all(p <= hi + BOX_TOL_M)
    if start is not None:
        assert np.allclose(traj(np.array([0.0]))[0], start.position)


def test_the_known_overshoot_leaves_the_box_when_only_timed():
    """The case is real: plain time scaling leaves the field (so the repair is needed)."""
    pts = np.vstack([OVERSHOOT_START.position, OVERSHOOT_WPS])
    sol = scale_to_limits(GEN, pts, velocity_ramp_times(pts, SCEN.limits), SCEN.limits)
    lo, _ = sol.trajectory.extent()
    assert lo[0] < -5.0


def test_densify_repairs_the_overshoot_and_keeps_the_viewpoints():
    got, why = make_flyable(SCEN, GEN, OVERSHOOT_START, OVERSHOOT_WPS)
    assert got is not None, why
    assert got.rounds >= 1 and got.repair.startswith("densify-")
    dense_check(got.trajectory, SCEN, OVERSHOOT_START)
    # every planned viewpoint is still a knot, `stride` knots apart
    knots = got.trajectory.waypoints
    assert np.allclose(knots[:: got.stride][1:], OVERSHOOT_WPS)


def test_densify_inserts_midpoints():
    k = np.array([[0.0, 0, 1], [2, 0, 1], [2, 4, 3]])
    d = densify(k)
    assert d.shape == (5, 3)
    assert np.allclose(d[::2], k) and np.allclose(d[1], [1, 0, 1]) and np.allclose(d[3], [2, 2, 2])


def test_safe_plan_from_rest_is_straight_and_inside():
    state = BoundaryState(np.array([1.0, 1.0, 2.0]))
    traj, kind = safe_plan(SCEN, GEN, state, np.array([[60.0, -5.0, 80.0]]))  # outside
    assert kind == "straight"
    dense_check(traj, SCEN, state)
    end = traj.waypoints[-1]
    lo, hi = flight_box(SCEN)
    assert np.all(end > lo) and np.all(end < hi)
    # straight: every sample lies on the chord from start to end
    p = traj(np.linspace(0, traj.duration, 200)) - state.position
    u = (end - state.position) / np.linalg.norm(end - state.position)
    assert np.abs(p - (p @ u)[:, None] * u).max() < 1e-9


def test_safe_plan_hovers_when_there_is_nowhere_to_go():
    state = BoundaryState(np.array([10.0, 10.0, 10.0]))
    traj, kind = safe_plan(SCEN, GEN, state, state.position[None, :])
    assert kind == "hover"
    assert traj.duration == pytest.approx(SCEN.camera.period_s)
    assert np.allclose(traj(np.linspace(0, traj.duration, 7)), state.position)


def test_safe_plan_brakes_a_moving_uav():
    state = BoundaryState(
        np.array([25.0, 25.0, 20.0]), np.array([2.0, 0.5, 0.0]), np.array([0.0, 0.3, 0.0])
    )
    traj, kind = safe_plan(SCEN, GEN, state, np.empty((0, 3)))
    assert kind == "brake"
    dense_check(traj, SCEN, state)
    _, v, a = traj.state(traj.duration)
    assert np.linalg.norm(v) < 1e-9 and np.linalg.norm(a) < 1e-9


def test_planner_falls_back_to_a_safe_plan(monkeypatch):
    """When neither the greedy nor the optimised path can be flown, the replan flies a
    safe plan (and says so) instead of raising."""
    monkeypatch.setattr(planner, "make_flyable", lambda *a, **k: (None, "refused (test)"))
    f = formulations.get("information-none")
    rng = np.random.default_rng(0)
    from ipp_opt import OccupancyGrid

    grid = OccupancyGrid(SCEN.field.shape)
    state = BoundaryState(np.array([25.0, 25.0, 45.0]))
    plan = f.plan(SCEN, grid, state, 0.0, 5.0, rng)
    assert plan.status["path"] in ("straight", "hover")
    assert plan.status["repair"] == plan.status["path"]
    assert "rejected_greedy" in plan.status
    dense_check(plan.trajectory, SCEN, state)


def test_the_mission_that_used_to_crash_finishes():
    result = run_mission(SCEN, formulations.get("classification-none"), seed=101)
    assert result.trajectory.duration == pytest.approx(SCEN.budget_s)
    assert any(r.status.get("repair", "none") != "none" for r in result.replans)
    dense_check(result.trajectory, SCEN)


# ----------------------------------------------------------- random valid scenarios

BUDGET_S = 30.0  # short missions: a few replans each


@st.composite
def scenarios(draw, budget_s=BUDGET_S):
    cell = draw(st.sampled_from([0.5, 1.0]))
    nx, ny = draw(st.integers(30, 160)), draw(st.integers(30, 160))
    clearance = draw(st.sampled_from([1.0, 0.0, 2.5]))  # the default first
    field = FieldSpec(nx * cell, ny * cell, cell, clearance_m=clearance)
    lo = draw(st.floats(1.0, 3.0))
    limits = UAVLimits(
        max_speed=draw(st.floats(1.0, 8.0)),
        max_accel=draw(st.floats(0.5, 4.0)),
        min_altitude=lo,
        max_altitude=draw(st.floats(lo + 10.0, 45.0)),
    )
    camera = Camera(
        fov_x_deg=draw(st.floats(30.0, 100.0)),
        fov_y_deg=draw(st.floats(30.0, 100.0)),
        frequency_hz=draw(st.floats(0.1, 1.0)),
    )
    pos = np.array(
        [
            clearance + draw(st.floats(0.0, 1.0)) * (field.size_x - 2 * clearance),
            clearance + draw(st.floats(0.0, 1.0)) * (field.size_y - 2 * clearance),
            draw(st.floats(limits.min_altitude, limits.max_altitude)),
        ]
    )
    weeds = draw(st.sampled_from([None, ThomasClusters(count=40, n_clusters=3)]))
    sc = Scenario(
        field=field,
        limits=limits,
        camera=camera,
        budget_s=budget_s,
        start=StartState(pos),
    )
    return sc if weeds is None else dataclasses.replace(sc, weeds=weeds)


# fast tier: one scenario, 12 s missions (a replan or two); slow tier: four, 30 s
@pytest.mark.parametrize(
    "examples, budget_s", [(1, 12.0), pytest.param(4, BUDGET_S, marks=pytest.mark.slow)]
)
def test_random_valid_scenarios_finish_for_every_formulation(examples, budget_s):
    # every seed formulation, and one of each added part (they share the rest)
    names = [n for n in formulations.names() if not n.endswith(("-rollout", "-refined", "-nlp"))]
    extra = [
        dataclasses.replace(formulations.get("information-global"), acceptance=HoldOut()),
        formulations.get("time-varying-local-rollout"),
        formulations.get("information-global-refined"),
        formulations.get("information-none-nlp"),
        dataclasses.replace(formulations.get("information-none"), terminal=NextImage),
    ]

    @settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(scenario=scenarios(budget_s), seed=st.integers(0, 2**16))
    def every_formulation_finishes(scenario, seed):
        for f in [*(formulations.get(n) for n in names), *extra]:
            name = f.name
            result = run_mission(scenario, f, seed=seed)
            if name != "lawnmower":  # the lawnmower may finish its coverage early
                assert result.trajectory.duration == pytest.approx(scenario.budget_s), name
            dense_check(result.trajectory, scenario)

    every_formulation_finishes()


def test_nlp_timing_flies_faster_and_still_meets_the_limits():
    from ipp_opt.planning.flyable import NLPTiming

    state = BoundaryState(np.array([25.0, 25.0, 20.0]))
    wps = np.array([[10.0, 10.0, 15.0], [40.0, 12.0, 18.0], [38.0, 40.0, 10.0], [12.0, 38.0, 14.0]])
    plain, _ = make_flyable(SCEN, GEN, state, wps)
    timed, why = make_flyable(SCEN, GEN, state, wps, timing=NLPTiming())
    assert timed is not None, why
    assert timed.timing == "nlp"
    assert timed.trajectory.duration < plain.trajectory.duration
    dense_check(timed.trajectory, SCEN, state)
    assert np.allclose(timed.trajectory.waypoints, plain.trajectory.waypoints)  # same path knots


def test_nlp_time_shape_times_the_evaluator_like_the_flown_plan():
    """The evaluator, given the NLP's time shape of a path, times that path as the NLP
    does (up to the one uniform scale both apply), so the images it scores are close to
    where the flown plan takes them."""
    from ipp_opt import OccupancyGrid
    from ipp_opt.belief import entropy_bits
    from ipp_opt.planning.evaluation import PathEvaluator
    from ipp_opt.planning.flyable import NLPTiming
    from ipp_opt.simulate import MLSimulation

    state = BoundaryState(np.array([25.0, 25.0, 20.0]))
    wps = np.array([[15.0, 15.0, 15.0], [35.0, 16.0, 18.0], [34.0, 35.0, 12.0], [16.0, 34.0, 14.0]])
    timing = NLPTiming()
    shape = timing.time_shape(SCEN, GEN, state, wps, 1.0)
    assert shape.shape == (4,) and np.isclose(shape.mean(), 1.0) and np.ptp(shape) > 0.05
    sim = MLSimulation(SCEN.sensor, OccupancyGrid(SCEN.field.shape), entropy_bits, "expected")
    ev = PathEvaluator.from_state(SCEN, sim, GEN, state, 0.0, 1.0, 300.0, None, shape)
    scored = ev.trajectory(wps)[0]
    flown, _ = make_flyable(SCEN, GEN, state, wps, timing=timing)
    assert flown.rounds == 0 and flown.timing == "nlp"  # the planned knots, NLP-timed
    rel = scored.segment_times / scored.duration
    assert np.allclose(rel, flown.trajectory.segment_times / flown.trajectory.duration, atol=0.02)
    assert abs(scored.duration / flown.trajectory.duration - 1.0) < 0.05
    plain = PathEvaluator.from_state(SCEN, sim, GEN, state, 0.0, 1.0, 300.0).trajectory(wps)[0]
    assert not np.allclose(plain.segment_times / plain.duration, rel, atol=0.02)


def test_nlp_timing_remembers_its_last_allocation_and_only_that():
    """In a workspace (the mission's caches), not on the part: without one nothing is
    kept, and another workspace starts empty."""
    from ipp_opt.planning.context import Workspace
    from ipp_opt.planning.evaluation import path_points
    from ipp_opt.planning.flyable import NLPTiming

    state = BoundaryState(np.array([25.0, 25.0, 20.0]))
    wps = np.array([[15.0, 15.0, 15.0], [35.0, 16.0, 18.0], [34.0, 35.0, 12.0]])
    pts = path_points(state.position, wps, SCEN.limits.max_altitude)
    timing, ws = NLPTiming(), Workspace()
    first = timing.allocate(SCEN.limits, GEN, pts, state, ws)
    assert timing.allocate(SCEN.limits, GEN, pts.copy(), state, ws) is first  # same question
    assert timing.allocate(SCEN.limits, GEN, pts, state, Workspace()) is not first
    assert timing.allocate(SCEN.limits, GEN, pts, state) is not first  # no workspace: no memo
    fresh = NLPTiming().allocator(SCEN.limits).allocate(GEN, pts, state)
    assert np.array_equal(first.times, fresh.times)  # the remembered answer is the answer
    assert timing.allocator(SCEN.limits, ws) is timing.allocator(SCEN.limits, ws)
    moved = pts.copy()
    moved[-1, 0] += 1.0
    assert timing.allocate(SCEN.limits, GEN, moved, state, ws) is not first
    moving = BoundaryState(state.position, np.array([0.5, 0.0, 0.0]))
    assert timing.allocate(SCEN.limits, GEN, pts, moving, ws).times is not first.times
    slower = UAVLimits(max_speed=2.0, max_accel=1.0)
    assert not np.array_equal(timing.allocate(slower, GEN, pts, state, ws).times, first.times)


def test_repairs_are_a_formulation_part_with_a_default_order():
    from ipp_opt.planning.flyable import REPAIR_STEPS, Repairs

    assert Repairs().steps == REPAIR_STEPS and formulations.get("information-none").repairs
    with pytest.raises(ValueError, match="repairs.steps"):
        Repairs(steps=("scale", "teleport"))
    with pytest.raises(ValueError, match="timing step"):
        Repairs(steps=("densify",))
    with pytest.raises(ValueError, match="densify_rounds"):
        Repairs(densify_rounds=-1)
    sc, state, gen = SCEN, OVERSHOOT_START, GEN
    # the overshooting path needs densifying: without it (and without the QP) it fails
    got, why = make_flyable(sc, gen, state, OVERSHOOT_WPS, repairs=Repairs(("scale",)))
    assert got is None and "scale" in why
    got, _ = make_flyable(sc, gen, state, OVERSHOOT_WPS, repairs=Repairs(("scale", "densify")))
    assert got is not None and got.rounds >= 1 and got.timing == "scale"
    # stretch first when asked: the first step that works is the one reported
    order = Repairs(("stretch", "scale", "densify"))
    got, _ = make_flyable(sc, gen, state, OVERSHOOT_WPS, repairs=order)
    assert got is not None and got.timing == "stretch"


def test_a_plan_toppra_cannot_retime_is_still_flown_and_says_why():
    """Found by the random-scenario test: on this field classification-none flies a plan
    through two viewpoints 1 mm apart, where it almost stops; TOPP-RA cannot retime a
    path that stands still inside, and its report must say so, not end the mission."""
    from ipp_opt.field import FieldSpec
    from ipp_opt.scenario import StartState, UAVLimits
    from ipp_opt.sensor import Camera

    sc = Scenario(
        field=FieldSpec(26.5, 36.5, 0.5, clearance_m=0.0),  # found before clearances
        limits=UAVLimits(
            2.6864208310511977, 1.350791697064515, 2.0972158819557425, 13.47124019152386
        ),
        camera=Camera(fov_x_deg=47.53000273500125, fov_y_deg=37.77672387608584, frequency_hz=1.0),
        budget_s=30.0,
        start=StartState(np.array([25.80922012, 0.0, 4.2])),
    )
    result = run_mission(sc, formulations.get("classification-none"), seed=0)
    assert result.trajectory.duration == pytest.approx(30.0)
    dense_check(result.trajectory, sc)
    reports = [r.status.get("toppra") for r in result.replans]
    assert any(str(x).startswith("failed: trajectory stands still") for x in reports)
