"""Property: from any state within the limits, the planner hands out a plan that is
flyable on dense sampling, or says clearly that it cannot (PlanningError)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.planning.flyable import PlanningError, make_flyable
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap

SCEN = Scenario()
LIMIT_TOL = 1e-6  # relative slack on the limits on dense samples
BOX_TOL_M = 1e-6
DENSE_HZ = 100.0
GEN = ClosedFormMinSnap()


def vec(norm_max):
    return st.tuples(
        st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.0, norm_max)
    ).map(lambda t: np.array(t[:3]) / max(np.linalg.norm(t[:3]), 1e-9) * t[3])


states = st.builds(
    lambda p, v, a: BoundaryState(np.array(p), v, a),
    st.tuples(st.floats(3, 47), st.floats(3, 47), st.floats(4, 40)),
    vec(0.9 * SCEN.limits.max_speed),
    vec(0.9 * SCEN.limits.max_accel),
)
points = st.lists(
    st.tuples(st.floats(0, 50), st.floats(0, 50), st.floats(1, 45)), min_size=1, max_size=7
)


def assert_flyable(traj, state):
    t = np.linspace(0, traj.duration, max(int(traj.duration * DENSE_HZ), 500))
    v = np.linalg.norm(traj(t, 1), axis=1).max()
    a = np.linalg.norm(traj(t, 2), axis=1).max()
    assert v <= SCEN.limits.max_speed * (1 + LIMIT_TOL), v
    assert a <= SCEN.limits.max_accel * (1 + LIMIT_TOL), a
    p = traj(t)
    assert p[:, 2].min() >= SCEN.limits.min_altitude - BOX_TOL_M
    assert p[:, 2].max() <= SCEN.limits.max_altitude + BOX_TOL_M
    assert p[:, :2].min() >= -BOX_TOL_M and p[:, :2].max() <= 50 + BOX_TOL_M
    p0, v0, a0 = traj.state(0.0)
    assert np.allclose(p0, state.position) and np.allclose(v0, state.velocity, atol=1e-9)
    assert np.allclose(a0, state.acceleration, atol=1e-9)


@pytest.mark.parametrize("examples", [15, pytest.param(60, marks=pytest.mark.slow)])
def test_flyable_paths_meet_the_limits_or_say_why(examples):
    @settings(max_examples=examples, deadline=None)
    @given(state=states, waypoints=points)
    def flyable_or_why(state, waypoints):
        got, why = make_flyable(SCEN, GEN, state, np.array(waypoints))
        if got is None:
            assert isinstance(why, str) and why
        else:
            assert got.timing in ("scale", "stretch", "qp")
            assert_flyable(got.trajectory, state)

    flyable_or_why()


# found in review: TOPP-RA (a report only) failed here and used to abort the plan
TOPPRA_FAILS = BoundaryState(
    np.array([3.0, 3.0, 4.0]), np.array([0.0, 0.0, 0.375]), np.array([0.0, 0.0, -1.0])
)


@settings(max_examples=12, deadline=None)
@example(state=TOPPRA_FAILS, seed=0)
@given(state=states, seed=st.integers(0, 2**31 - 1))
def test_plans_from_moving_states_are_flyable_or_raise(state, seed):
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid(SCEN.field.shape)
    truth = SCEN.sample_truth(rng)
    for _ in range(5):
        grid.apply(SCEN.sensor.observe(truth, [*rng.uniform(5, 45, 2), rng.uniform(5, 25)], rng))
    f = formulations.get("information-none")
    try:
        plan = f.plan(SCEN, grid, state, 30.0, 2.0, rng)
    except PlanningError as exc:
        assert "no feasible plan" in str(exc)
        return
    assert_flyable(plan.trajectory, state)
