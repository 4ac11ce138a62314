"""Missions: budget, dynamics of everything flown, determinism, coverage, every formulation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formulations
from ipp_opt import Scenario, StartState
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.mission import run_mission
from ipp_opt.trajectory import check_dynamics

LIMIT_TOL = 1e-6  # relative slack on the limits on dense samples
TIME_TOL = 1e-9  # seconds
BOX_TOL = 1e-6  # metres outside the field / altitude range
SHORT = dataclasses.replace(Scenario(), budget_s=60.0)


def fast(name):
    """The named formulation with a small CMA-ES, to keep the suite quick."""
    f = formulations.get(name)
    if getattr(f, "optimiser", None) is not None:
        f = dataclasses.replace(
            f, optimiser=dataclasses.replace(f.optimiser, popsize=6, iterations=4)
        )
    return f


def assert_flyable(result, scenario):
    traj = result.trajectory
    assert traj.duration <= scenario.budget_s + TIME_TOL
    t = np.linspace(0.0, traj.duration, int(traj.duration * 200) + 2)
    v = np.linalg.norm(traj(t, 1), axis=1)
    a = np.linalg.norm(traj(t, 2), axis=1)
    assert v.max() <= scenario.limits.max_speed * (1 + LIMIT_TOL), v.max()
    assert a.max() <= scenario.limits.max_accel * (1 + LIMIT_TOL), a.max()
    assert check_dynamics(traj, scenario.limits).ok
    # smooth across replans: position to jerk continuous at every knot
    k = traj.knot_times[1:-1]
    for order in (0, 1, 2, 3) if k.size else ():
        left = traj(k - 1e-7, order)
        right = traj(k + 1e-7, order)
        assert np.abs(left - right).max() < 1e-4 * (10**order), order
    # inside the field and the altitude range: exact extrema, and dense samples
    lo, hi = traj.extent()
    f, lim = scenario.field, scenario.limits
    assert lo[0] >= -BOX_TOL and lo[1] >= -BOX_TOL and lo[2] >= lim.min_altitude - BOX_TOL
    assert hi[0] <= f.size_x + BOX_TOL and hi[1] <= f.size_y + BOX_TOL
    assert hi[2] <= lim.max_altitude + BOX_TOL
    p = traj(t)
    assert np.all(p >= lo - 1e-12) and np.all(p <= hi + 1e-12)  # extent really bounds it


# the presets in the fast tier, the catalogue's research variants (the same parts,
# recombined) in the slow tier
@pytest.mark.parametrize(
    "name",
    [
        *formulations.presets(),
        *(
            pytest.param(n, marks=pytest.mark.slow)
            for n in formulations.names()
            if n not in formulations.presets()
        ),
    ],
)
def test_short_mission_of_every_formulation(name):
    result = run_mission(SHORT, fast(name), seed=1)
    assert result.formulation == name
    assert_flyable(result, SHORT)
    assert result.trajectory.duration == pytest.approx(SHORT.budget_s, abs=SHORT.camera.period_s)
    s = result.series()
    assert s["t"][0] == 0.0 and np.all(np.diff(s["t"]) >= 0)
    assert s["entropy_bits"][-1] < s["entropy_bits"][0]  # it learned something
    assert np.all(np.diff(s["distance_m"]) >= -1e-12)
    assert len(result.images) == int(SHORT.budget_s / SHORT.camera.period_s) + 1
    for r in result.replans:
        assert r.status["dynamics"] == "ok"
        if name != "lawnmower" and np.isfinite(r.objective_before):
            assert r.objective_after >= r.objective_before - 1e-9


def test_same_seed_same_mission_and_paired_truth():
    f = fast("time-varying-global")
    a = run_mission(SHORT, f, seed=4)
    b = run_mission(SHORT, f, seed=4)
    assert np.array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
    assert np.array_equal(a.logodds, b.logodds)
    assert [m.entropy_bits for m in a.metrics] == [m.entropy_bits for m in b.metrics]
    c = run_mission(SHORT, fast("lawnmower"), seed=4)
    assert np.array_equal(a.truth, c.truth)  # formulations compared on the same field
    d = run_mission(SHORT, f, seed=5)
    assert not np.array_equal(a.truth, d.truth)


def test_lawnmower_covers_every_cell_within_the_budget():
    scen = Scenario()
    result = run_mission(scen, formulations.get("lawnmower"), seed=0)
    assert_flyable(result, scen)
    assert result.replans[0].status["complete_within_budget"]
    seen = np.zeros(scen.field.shape, bool)
    for pose in result.images[:, 1:]:
        iy0, iy1, ix0, ix1 = scen.camera.windows(scen.field, pose[None])[0]
        seen[iy0:iy1, ix0:ix1] = True
    assert seen.all(), f"{(~seen).sum()} cells never seen"
    # after the descent every image is taken at the lawnmower's altitude
    low = result.images[result.images[:, 3] < 9.0]
    assert len(low) > 40 and np.allclose(low[:, 3], 8.66, atol=1e-6)


def test_budget_is_never_exceeded_for_odd_budgets():
    for budget in (7.3, 23.0):
        scen = dataclasses.replace(Scenario(), budget_s=budget)
        f = dataclasses.replace(
            formulations.get("information-local"),
            optimiser=CMAES(scope="local", popsize=4, iterations=2),
        )
        result = run_mission(scen, f, seed=2)
        assert result.trajectory.duration <= budget + TIME_TOL
        assert result.metrics[-1].t <= budget + TIME_TOL
        assert_flyable(result, scen)
        period = scen.camera.period_s
        n = int(budget // period) + 1  # images at 0, 5, 10, ... <= budget
        assert np.allclose(result.images[:, 0], period * np.arange(n))
        assert np.allclose(result.images[:, 1:], result.trajectory(result.images[:, 0]))


def test_mission_rejects_bad_seed():
    with pytest.raises(ValueError, match="seed"):
        run_mission(SHORT, fast("lawnmower"), seed=-1)


class FailsOnSecondReplan:
    """Wraps a formulation; its second replan finds no flyable plan."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.calls = 0

    def plan(self, *args, **kwargs):
        from ipp_opt.planning.planner import PlanningError

        self.calls += 1
        if self.calls == 2:
            raise PlanningError("no feasible plan (test)")
        return self.inner.plan(*args, **kwargs)


def test_a_failed_replan_continues_the_previous_plan_to_rest():
    inner = dataclasses.replace(fast("information-none"), replan_after=2)
    result = run_mission(SHORT, FailsOnSecondReplan(inner), seed=3)
    assert_flyable(result, SHORT)
    fallback = result.replans[1]
    assert "fallback" in fallback.status and fallback.evaluations == 0
    # the UAV came to rest at the end of the first plan before the third replan
    t_rest = result.replans[2].t
    _, v, a = result.trajectory.state(t_rest)
    assert np.linalg.norm(v) < 1e-6 and np.linalg.norm(a) < 1e-6


def test_a_failed_first_replan_raises():
    from ipp_opt.planning.planner import PlanningError

    class Never:
        name = "never"

        def plan(self, *args, **kwargs):
            raise PlanningError("no feasible plan (test)")

    with pytest.raises(PlanningError):
        run_mission(SHORT, Never(), seed=0)


class BurnsPlannerDraws:
    """Wraps a formulation; takes numbers from the planner's generator before every replan,
    as an optimiser would, and plans as the formulation does."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def plan(self, scenario, grid, state, t, first_image_s, rng, objective_rng=None):
        rng.random(1000)
        return self.inner.plan(scenario, grid, state, t, first_image_s, rng, objective_rng)


def test_time_varying_draws_are_common_random_numbers():
    """The time-varying objective's choices do not depend on what else drew from the
    planner's generator: a greedy mission that burns planner draws flies the same path and
    faces the same objectives (the paired comparisons of docs/planning.md rely on it)."""
    scen = dataclasses.replace(Scenario(), budget_s=120.0)
    f = formulations.get("time-varying-none")
    plain = run_mission(scen, f, seed=5)
    burnt = run_mission(scen, BurnsPlannerDraws(f), seed=5)
    objectives = [r.objective for r in plain.replans]
    assert {"information", "classification"} <= set(objectives)  # both were drawn
    assert [r.objective for r in burnt.replans] == objectives
    assert np.array_equal(burnt.images, plain.images)


def test_a_whole_mission_leaves_the_global_rng_alone():
    np.random.seed(7)  # noqa: NPY002 - the point is to watch the legacy global RNG
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    run_mission(SHORT, fast("time-varying-global"), seed=0)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_lawnmower_from_a_state_it_cannot_recover_says_so():
    """Climbing at 2.5 m/s 1 m below the ceiling: no leg stays in the box."""
    scen = dataclasses.replace(
        Scenario(), start=StartState(np.array([25.0, 25.0, 44.0]), np.array([0.0, 0.0, 2.5]))
    )
    with pytest.raises(ValueError, match="field/altitude box"):
        run_mission(scen, formulations.get("lawnmower"), seed=0)
