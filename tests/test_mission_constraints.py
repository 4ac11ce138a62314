"""Constraints as one list, built once per mission and handed down (issue #19 [Parts]):
a constraint added to a mission is obeyed by what is flown, or refused before the mission
starts with a message naming it; no replan rebuilds the list."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_mission import assert_flyable, fast
from test_polygon_missions import dense_oracle, l_field_scenario

import formulations
from ipp_opt import Scenario
from ipp_opt import constraints as constraints_module
from ipp_opt.constraints import JerkNorm, NoFlyZone, SpeedNorm, check
from ipp_opt.geometry import Polygon
from ipp_opt.planning.flyable import Repairs
from ipp_opt.planning.mission import run_mission

SHORT = dataclasses.replace(Scenario(), budget_s=60.0)
DENSE_HZ = 200.0
LIMIT_TOL = 1e-6  # relative, as the exact checks
# away from the default start (25, 25): the mission must route around it
EXTRA_ZONE = NoFlyZone(
    Polygon([[30.0, 10.0], [40.0, 10.0], [40.0, 20.0], [30.0, 20.0]], name="extra"),
    name="extra zone",
)


def dense_peak(traj, order: int) -> float:
    """The largest derivative norm on dense samples (no code shared with the exact peak)."""
    t = np.linspace(0.0, traj.duration, int(traj.duration * DENSE_HZ) + 2)
    return float(np.linalg.norm(traj(t, order), axis=1).max())


@pytest.mark.parametrize(
    "name, replan_after",
    [("information-none", None), ("information-global", None), ("information-none", 2),
     ("information-global-nlp", None), ("lawnmower", None)],
)  # fmt: skip
def test_a_mission_with_a_jerk_norm_flies_a_path_that_meets_it(name, replan_after):
    f = fast(name)
    if replan_after is not None:  # moving starts: the timing re-solves from each state
        f = dataclasses.replace(f, replan_after=replan_after)
    plain = run_mission(SHORT, f, seed=1)
    limit = 0.5 * dense_peak(plain.trajectory, 3)  # the mission without it breaks it
    result = run_mission(SHORT, f, seed=1, constraints=(JerkNorm(limit),))
    assert dense_peak(result.trajectory, 3) <= limit * (1 + LIMIT_TOL)
    assert check(result.trajectory, (*SHORT.constraints, JerkNorm(limit))).ok
    assert_flyable(result, SHORT)


@pytest.mark.parametrize("name", ["information-none", "lawnmower"])
def test_a_jerk_norm_on_a_polygon_field_with_zones(name):
    sc = l_field_scenario(60.0)
    result = run_mission(sc, fast(name), seed=2, constraints=(JerkNorm(0.2),))
    assert dense_peak(result.trajectory, 3) <= 0.2 * (1 + LIMIT_TOL)
    dense_oracle(result.trajectory, sc)


def test_a_tighter_speed_norm_and_an_extra_zone_are_obeyed():
    speed = SpeedNorm(2.0)
    result = run_mission(SHORT, fast("information-global"), seed=2, constraints=(EXTRA_ZONE, speed))
    assert dense_peak(result.trajectory, 1) <= 2.0 * (1 + LIMIT_TOL)
    p = result.trajectory(np.linspace(0.0, result.trajectory.duration, 40_000))
    inside = (p[:, 0] > 30.0 + 1e-6) & (p[:, 0] < 40.0 - 1e-6)
    inside &= (p[:, 1] > 10.0 + 1e-6) & (p[:, 1] < 20.0 - 1e-6)
    assert not inside.any()
    assert check(result.trajectory, (EXTRA_ZONE, speed)).ok


class _Climb:
    """A constraint no part enforces (it is a constraint: name, kind, excess, penalty)."""

    name = "climb rate"
    kind = "dynamic"

    def excess(self, trajectory):
        return 0.0, float("nan")

    def penalty(self, p, v, a):
        return 0.0


@pytest.mark.parametrize(
    "formulation, extra, match",
    [
        (dataclasses.replace(formulations.get("information-none"),
                             repairs=Repairs(steps=("qp",))),
         (JerkNorm(0.3),), "jerk: a jerk norm is met by time scaling or stretching"),
        (formulations.get("information-none"), (_Climb(),), "climb rate: no part"),
        (formulations.get("lawnmower"), (EXTRA_ZONE,), "extra zone: the lawnmower lays"),
        (formulations.get("lawnmower"), (_Climb(),), "climb rate: the lawnmower does not"),
    ],
)  # fmt: skip
def test_a_constraint_no_part_enforces_is_refused_before_the_mission(formulation, extra, match):
    with pytest.raises(ValueError, match=match):
        run_mission(SHORT, formulation, seed=0, constraints=extra)


def test_bad_constraints_are_refused_with_their_reason():
    with pytest.raises(ValueError, match="constraint objects"):
        run_mission(SHORT, formulations.get("information-none"), constraints=(3.0,))
    start_zone = NoFlyZone(Polygon([[20, 20], [30, 20], [30, 30], [20, 30]]), name="over start")
    with pytest.raises(ValueError, match="over start does not admit"):
        run_mission(SHORT, formulations.get("information-none"), constraints=(start_zone,))

    class Legacy:  # plans without a constraints argument: it gets the scenario's only
        name = "legacy"

        def plan(self, scenario, grid, state, t, first_image_s, rng, objective_rng=None):
            raise AssertionError("never reached")

    with pytest.raises(ValueError, match="jerk: the formulation cannot say"):
        run_mission(SHORT, Legacy(), constraints=(JerkNorm(1.0),))


@pytest.mark.parametrize(
    "name", ["information-global", "time-varying-global-rollout", "information-global-refined",
             "information-global-dominant-every-nlp", "lawnmower"],
)  # fmt: skip
def test_the_list_is_built_once_per_mission(name, monkeypatch):
    """No replan (planner, evaluator, repairs, safe plans, acceptance, continuations,
    refinement) rebuilds the constraints from the scenario: ``for_scenario`` runs once."""
    calls = []
    real = constraints_module.for_scenario

    def counting(scenario):
        calls.append(scenario)
        return real(scenario)

    monkeypatch.setattr(constraints_module, "for_scenario", counting)
    f = fast(name)
    if getattr(f, "optimiser", None) is not None:
        f = dataclasses.replace(f, replan_after=2)  # several replans, moving starts
    result = run_mission(dataclasses.replace(SHORT, budget_s=45.0), f, seed=4)
    assert len(result.replans) >= (1 if name == "lawnmower" else 2)
    assert len(calls) == 1
