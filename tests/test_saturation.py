"""The saturation pace, the optimiser gate and the saturation acceptance rule (issue #20
[Suite]: a formulation that adapts to the field and the budget left).

The pace is checked against a hand computation on fresh and partly observed maps (the
value left is the map's entropy in bits, or its unclassified cells), the gate's decision
at the threshold exactly, and the planner's use of it by spies: a closed gate never calls
the optimiser, an open one does; the acceptance rule hands the choice to the rule its
regime names."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import OccupancyGrid, Scenario, scenario_io, suite
from ipp_opt.belief import entropy_bits
from ipp_opt.constraints import NoFlyZone
from ipp_opt.formulation_io import dumps, from_table, loads, to_table
from ipp_opt.geometry import Polygon
from ipp_opt.planning.acceptance import ReplanDraws
from ipp_opt.planning.context import ReplanContext, Workspace
from ipp_opt.planning.objectives import Classification, Information
from ipp_opt.planning.regime import NotAPlanner, start_regime
from ipp_opt.planning.saturation import (
    PaceGate,
    Saturation,
    mission_pace,
    pace,
    start_pace,
)
from ipp_opt.trajectory import BoundaryState

SCEN = Scenario()


def context(grid, t=0.0, objective=None, scenario=SCEN):
    return ReplanContext(scenario, grid, BoundaryState(np.array([25.0, 25.0, 20.0])), t, 1.0,
                         objective=objective or Information())  # fmt: skip


def cand(utility):
    return SimpleNamespace(utility=float(utility))


def test_pace_on_a_fresh_map_is_rate_times_budget_over_the_maps_bits():
    grid = OccupancyGrid(SCEN.field.shape)  # prior 0.5: one bit a cell
    ctx = context(grid, t=100.0)
    n = grid.n_map_cells
    got = pace(ctx, {"greedy": cand(40.0), "optimised": cand(90.0)})
    assert got == pytest.approx(40.0 * (SCEN.budget_s - 100.0) / n, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.floats(0.0, 200.0),
    st.floats(0.0, 299.0),
)
def test_pace_equals_a_hand_computation_on_random_beliefs(seed, rate, t):
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid((20, 30), logodds=rng.normal(0.0, 3.0, (20, 30)))
    ctx = context(grid, t=t)
    want = rate * (SCEN.budget_s - t) / float(entropy_bits(grid.logodds).sum())
    assert pace(ctx, {"greedy": cand(rate)}) == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_pace_counts_unclassified_cells_for_the_classification_objective():
    lo = np.zeros((10, 10))
    lo[:, :4] = 5.0  # 40 classified weed cells, 60 unclassified at p = 0.5
    ctx = context(OccupancyGrid((10, 10), logodds=lo), objective=Classification())
    assert pace(ctx, {"greedy": cand(3.0)}) == pytest.approx(3.0 * SCEN.budget_s / 60.0)


def test_pace_counts_a_penalised_greedy_plan_at_its_rate_of_gain():
    """A greedy plan that must be routed round a no-fly zone carries a penalty (its
    utility may be negative); what it gains per second is its utility plus the penalty,
    and the pace uses that (it is not a cleared, nor an empty, map)."""
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = context(grid)
    clean = SimpleNamespace(utility=5.0, penalty=0.0)
    routed = SimpleNamespace(utility=-95.0, penalty=100.0)
    assert pace(ctx, {"greedy": routed}) == pace(ctx, {"greedy": clean}) > 0.0


def test_pace_without_greedy_uses_the_best_candidate_and_a_cleared_map_is_saturated():
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = context(grid)
    both = pace(ctx, {"optimised": cand(10.0), "optimised-0.5": cand(20.0)})
    assert both == pytest.approx(20.0 * SCEN.budget_s / grid.n_map_cells)
    assert pace(ctx, {"greedy": cand(-5.0)}) == 0.0  # a losing plan gains nothing
    cleared = OccupancyGrid(SCEN.field.shape, logodds=np.full(SCEN.field.shape, 1e3))
    assert pace(context(cleared, objective=Classification()), {"greedy": cand(1.0)}) == np.inf


def test_the_gate_opens_strictly_below_its_threshold():
    grid = OccupancyGrid(SCEN.field.shape)
    n = grid.n_map_cells
    rate = n / SCEN.budget_s  # pace exactly 1 at t = 0
    ctx = context(grid)
    gate = PaceGate(start_threshold=None, mission_threshold=None)
    assert gate.opens(ctx, cand(rate)) == (False, {"saturation_pace": 1.0})
    opens, info = gate.opens(ctx, cand(rate * 0.999))
    assert opens and info["saturation_pace"] == pytest.approx(0.999)
    assert PaceGate(start_threshold=None, threshold=2.0, mission_threshold=None).opens(
        ctx, cand(rate * 1.5)
    )[0]


def test_the_mission_pace_uses_the_whole_budget_and_closes_the_gate_at_its_threshold():
    grid = OccupancyGrid(SCEN.field.shape)
    n = grid.n_map_cells
    ctx = context(grid, t=200.0)  # 100 s of 300 left: the mission pace is 3x the pace
    rate = 0.5 * n / 100.0  # pace 0.5, mission pace 1.5
    assert mission_pace(ctx, {"greedy": cand(rate)}) == pytest.approx(1.5)
    opens, info = PaceGate(start_threshold=None).opens(ctx, cand(rate))
    assert opens and info == {"saturation_pace": pytest.approx(0.5),
                              "saturation_mission_pace": pytest.approx(1.5)}  # fmt: skip
    exact = 2.0 / 3.0 * n / 100.0  # mission pace exactly 2, pace 2/3 < 1
    assert not PaceGate(start_threshold=None).opens(ctx, cand(exact))[0]
    assert PaceGate(start_threshold=None, mission_threshold=2.5).opens(ctx, cand(exact))[0]
    assert PaceGate(start_threshold=None, mission_threshold=None).opens(ctx, cand(exact))[0]
    at_t0 = context(grid)  # at the start both paces are one number
    assert mission_pace(at_t0, {"greedy": cand(3.0)}) == pace(at_t0, {"greedy": cand(3.0)})


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_bad_thresholds_are_named(bad):
    with pytest.raises(ValueError, match="threshold"):
        PaceGate(threshold=bad)
    with pytest.raises(ValueError, match="threshold"):
        Saturation(threshold=bad)
    with pytest.raises(ValueError, match="mission_threshold"):
        PaceGate(mission_threshold=bad)
    if bad != float("inf"):  # a start threshold may be inf: open at every replan
        with pytest.raises(ValueError, match="start_threshold"):
            PaceGate(start_threshold=bad)


def test_saturation_needs_acceptance_rules():
    with pytest.raises(ValueError, match="acceptance.saturated"):
        Saturation(saturated="rollout")


class Spy:
    """An acceptance rule that records its calls and picks a fixed label."""

    def __init__(self, label):
        self.label, self.calls = label, 0

    def choose(self, context, candidates):
        self.calls += 1
        return self.label, {"spy": self.label}

    def extra_candidates(self, greedy, optimised):
        return {"half": (greedy + optimised) / 2}


def test_saturation_hands_the_choice_to_the_rule_of_its_regime():
    grid = OccupancyGrid(SCEN.field.shape)
    rate = grid.n_map_cells / SCEN.budget_s
    sat, uns = Spy("greedy"), Spy("optimised")
    rule = Saturation(saturated=sat, unsaturated=uns)
    label, info = rule.choose(context(grid), {"greedy": cand(2 * rate), "optimised": cand(1)})
    assert (label, sat.calls, uns.calls) == ("greedy", 1, 0)
    assert info == {"saturation_pace": pytest.approx(2.0), "spy": "greedy"}
    label, info = rule.choose(context(grid), {"greedy": cand(rate / 2), "optimised": cand(1)})
    assert (label, sat.calls, uns.calls) == ("optimised", 1, 1)
    w = np.ones((2, 3))
    assert set(rule.extra_candidates(w, 3 * w)) == {"half"}  # the saturated rule's


class CountingOptimiser:
    """Wraps an optimiser and counts its calls."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def minimise(self, problem):
        self.calls += 1
        return self.inner.minimise(problem)


@pytest.mark.parametrize(
    "t, gate, opens",
    [
        (0.0, PaceGate(), False),
        (285.0, PaceGate(mission_threshold=None), True),
        (285.0, PaceGate(mission_threshold=1.0), False),
    ],
)
def test_the_planner_skips_the_optimiser_when_the_gate_is_closed(t, gate, opens):
    """At the start of the seed's mission the map is saturated (pace ≈ 1.9: the budget
    clears it at greedy's pace); 15 s before the end the budget left cannot clear the
    fresh map (pace ≈ 0.06), but the mission pace (the whole budget's, 20× the pace:
    ≈ 1.2) closes a gate with a mission threshold of 1."""
    base = formulations.get("information-global-nlp")
    opt = CountingOptimiser(dataclasses.replace(base.optimiser, popsize=4, iterations=2))
    f = dataclasses.replace(base, optimiser=opt, gate=gate)
    grid = SCEN.belief()
    state = BoundaryState(SCEN.start.position)
    plan = f.plan(SCEN, grid, state, t, 1.0, np.random.default_rng(3))
    assert plan.status["gate"] == ("open" if opens else "closed")
    p = plan.status["saturation_pace"]
    m = plan.status.get("saturation_mission_pace", 0.0)
    assert (p < 1.0 and m < (gate.mission_threshold or np.inf)) == opens
    assert opt.calls == int(opens)
    assert (plan.status["optimiser"] == "gated") == (not opens)
    if not opens:  # greedy's plan, flown as without a gate
        ungated = dataclasses.replace(f, gate=None, optimiser=None)
        ref = ungated.plan(SCEN, grid, state, t, 1.0, np.random.default_rng(3))
        assert np.array_equal(plan.waypoints, ref.waypoints)


def test_gate_and_saturation_round_trip_through_toml():
    f = dataclasses.replace(
        formulations.get("information-global-nlp"),
        name="gated",
        gate=PaceGate(threshold=0.8),
        acceptance=Saturation(unsaturated=ReplanDraws(), threshold=1.5),
    )
    table = to_table(f)
    assert table["gate"] == {"kind": "pace", "threshold": 0.8, "mission_threshold": 2.0,
                             "saturated": {"kind": "none"}, "start_threshold": 1.0,
                             "saturated_on": "any",
                             "irregular_start_threshold": "none",
                             "open_timing": "formulation", "open_timing_on": "any"}  # fmt: skip
    assert table["acceptance"]["kind"] == "saturation"
    back = from_table(table)
    assert to_table(back) == table
    two = dataclasses.replace(f, gate=PaceGate(irregular_start_threshold=1.3, open_timing="ramp"))
    back = to_table(from_table(to_table(two)))["gate"]
    assert (back["irregular_start_threshold"], back["open_timing"]) == (1.3, "ramp")


def _small_global_nlp():
    base = formulations.get("information-global-nlp")
    return dataclasses.replace(base, optimiser=dataclasses.replace(base.optimiser, popsize=4,
                                                                   iterations=2))  # fmt: skip


def _same_plan(a, b) -> bool:
    return (
        np.array_equal(a.waypoints, b.waypoints)
        and np.array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
        and np.array_equal(a.trajectory.segment_times, b.trajectory.segment_times)
        and a.objective_after == b.objective_after
        and a.status["path"] == b.status["path"]
        and a.status["timing"] == b.status["timing"]
    )


@pytest.mark.parametrize("t", [0.0, 150.0])
def test_open_timing_ramp_plans_an_open_replan_as_the_formulation_without_timing(t):
    """``open_timing = "ramp"``: a replan the gate opens is scored and flown with the
    velocity ramp — the same plan, bit for bit, as the formulation without a timing part
    makes (a second formulation of the same replan), with one more evaluation (greedy's,
    scored first with the NLP's time shape for the gate)."""
    f = _small_global_nlp()
    gate = PaceGate(start_threshold=np.inf, open_timing="ramp")
    v = dataclasses.replace(f, gate=gate)
    ref = dataclasses.replace(f, timing=None, gate=PaceGate(start_threshold=np.inf))
    grid, state = SCEN.belief(), BoundaryState(SCEN.start.position)
    got = v.plan(SCEN, grid, state, t, 1.0, np.random.default_rng(5))
    want = ref.plan(SCEN, grid, state, t, 1.0, np.random.default_rng(5))
    assert got.status["gate"] == want.status["gate"] == "open"
    assert _same_plan(got, want) and got.status["timing"] != "nlp"
    assert got.evaluations == want.evaluations + 1
    nlp = dataclasses.replace(f, gate=PaceGate(start_threshold=np.inf)).plan(
        SCEN, grid, state, t, 1.0, np.random.default_rng(5)
    )
    assert nlp.status["timing"] == "nlp" and not _same_plan(got, nlp)  # the test can fail


def test_open_timing_ramp_leaves_a_closed_replan_as_the_formulations_timing_plans_it():
    """At the seed's start the gate is closed (the map is saturated): the closed gate's
    trust region is scored and flown with the formulation's NLP timing, as without
    ``open_timing``."""
    f = dataclasses.replace(_small_global_nlp(), gate=PaceGate(saturated=_small_global_nlp(
        ).optimiser))  # fmt: skip
    v = dataclasses.replace(f, gate=dataclasses.replace(f.gate, open_timing="ramp"))
    grid, state = SCEN.belief(), BoundaryState(SCEN.start.position)
    got = v.plan(SCEN, grid, state, 0.0, 1.0, np.random.default_rng(5))
    want = f.plan(SCEN, grid, state, 0.0, 1.0, np.random.default_rng(5))
    assert got.status["gate"] == "closed" and got.status["optimiser"] != "none"
    assert _same_plan(got, want) and got.evaluations == want.evaluations


@pytest.mark.parametrize("name, cut", [("seed", False), ("l-shaped-nofly", True)])
def test_open_timing_on_a_cut_lattice_only_leaves_whole_grids_to_the_formulations_timing(
    name, cut
):
    """``open_timing_on = "irregular-lattice"``: on the seed's rectangle (a whole grid) an
    open replan is the formulation's own, bit for bit; round the L's zones (a cut lattice)
    it is the ``open_timing = "both"`` replan's."""
    scen = suite.load(name)
    f = dataclasses.replace(_small_global_nlp(), lattice=formulations.get(
        formulations.RECOMMENDED).lattice)  # fmt: skip
    grid, state = scen.belief(), BoundaryState(scen.start.position)

    def plan(**gate):
        opened = PaceGate(start_threshold=np.inf, irregular_start_threshold=np.inf, **gate)
        g = dataclasses.replace(f, gate=opened)
        return g.plan(scen, grid, state, 0.0, 1.0, np.random.default_rng(7))

    got = plan(open_timing="both", open_timing_on="irregular-lattice")
    own, both = plan(), plan(open_timing="both")
    assert got.status["gate"] == "open"
    want = both if cut else own
    assert _same_plan(got, want) and got.evaluations == want.evaluations
    assert not _same_plan(own, both)  # the two differ here: the test can fail


@pytest.mark.parametrize("regular", [True, None, False])
def test_the_timings_swap_only_on_opened_replans_and_a_bad_value_is_named(regular):
    """The formulation's timing on closed replans, the ramp (and, for "both", the
    formulation's too) on opened ones; with ``open_timing_on = "irregular-lattice"`` only
    where the lattice was cut (False), not on a whole grid (True) or an unknown one.
    ``select_timed`` decides both from one opening: its optimiser is ``select``'s."""
    timing = object()
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = dataclasses.replace(context(grid), lattice_regular=regular)
    rate = grid.n_map_cells / SCEN.budget_s
    trust = formulations.get("information-local-trust-nlp").optimiser
    own, other = CountingOptimiser(trust), CountingOptimiser(trust)
    for on in ("any", "irregular-lattice"):
        admitted = on == "any" or regular is False
        for kind, opened in (("ramp", (None,)), ("both", (None, timing))):
            gate = PaceGate(open_timing=kind, open_timing_on=on, saturated=own)
            assert gate.timings(ctx, True, timing) == (opened if admitted else (timing,))
            assert gate.timings(ctx, True, None) == (None,)  # the formulation's: the ramp
            assert gate.timings(ctx, False, timing) == (timing,)  # closed
            # the saturated optimiser may be the formulation's own object: the gate's
            # decision, not the object, says whether it opened
            chosen, timings, info = gate.select_timed(ctx, cand(rate * 2), own, timing)
            assert (chosen, timings, info["gate"]) == (own, (timing,), "closed")
            chosen, timings, info = gate.select_timed(ctx, cand(rate / 2), own, timing)
            assert (chosen, info["gate"]) == (own, "open")
            assert timings == (opened if admitted else (timing,))
            assert gate.select(ctx, cand(rate / 2), other)[0] is other
    assert PaceGate().timings(ctx, True, timing) == (timing,)
    with pytest.raises(ValueError, match="gate.open_timing must be one of formulation, ramp, "
                                         "both, got 'nlp'"):  # fmt: skip
        PaceGate(open_timing="nlp")
    with pytest.raises(ValueError, match="gate.open_timing_on must be one of any, "
                                         "irregular-lattice, got 'cut'"):  # fmt: skip
        PaceGate(open_timing_on="cut")


def test_several_timings_need_an_acceptance_rule_that_takes_the_best_of_any_candidates():
    """A rollout's verdicts compare optimised plans with one greedy plan: a gate that
    flies two timings is refused with them, named; the seed's rule and the hold-out take it."""
    from ipp_opt.planning.acceptance import HoldOut, Rollout

    f = _small_global_nlp()
    both = PaceGate(open_timing="both")
    for rule in (ReplanDraws(), HoldOut()):
        dataclasses.replace(f, gate=both, acceptance=rule)
    dataclasses.replace(f, gate=PaceGate(open_timing="ramp"), acceptance=Rollout())
    with pytest.raises(ValueError, match="several timings.*got acceptance Rollout"):
        dataclasses.replace(f, gate=both, acceptance=Rollout())


@pytest.mark.parametrize("t", [0.0, 150.0])
def test_open_timing_both_flies_the_best_of_the_ramp_plans_and_the_nlp_timed_ones(t):
    """``open_timing = "both"``: the optimiser searches as with ``"ramp"`` (the same
    viewpoints), and the flown plan is the best as flown of greedy's and the optimiser's
    paths, each with the ramp and with the NLP: at least the ``"ramp"`` replan's plan and
    greedy's NLP-timed plan (the ``"formulation"`` replan's ``objective_before``)."""
    f = _small_global_nlp()
    grid, state = SCEN.belief(), BoundaryState(SCEN.start.position)

    def plan(kind):
        g = dataclasses.replace(f, gate=PaceGate(start_threshold=np.inf, open_timing=kind))
        return g.plan(SCEN, grid, state, t, 1.0, np.random.default_rng(5))

    both, ramp, nlp = plan("both"), plan("ramp"), plan("formulation")
    assert np.array_equal(both.optimised_waypoints, ramp.optimised_waypoints)
    assert both.objective_before == ramp.objective_before  # greedy's ramp plan: "greedy"
    assert both.objective_after >= max(ramp.objective_after, nlp.objective_before)
    assert both.status["path"] in ("greedy", "optimised", "greedy-retimed", "optimised-retimed")
    if not both.status["path"].endswith("-retimed"):  # a ramp plan: never the NLP's timing
        assert both.status["timing"] != "nlp"


def test_a_closed_gate_runs_its_saturated_optimiser_instead():
    """At the seed's start (saturated) the gate hands the replan to its ``saturated``
    optimiser, drawing from the same ``"optimiser"`` stream; the formulation's is not
    called."""
    base = formulations.get("information-global-nlp")
    main = CountingOptimiser(dataclasses.replace(base.optimiser, popsize=4, iterations=2))
    trust = CountingOptimiser(
        dataclasses.replace(
            formulations.get("information-local-trust-nlp").optimiser, popsize=4, iterations=2
        )  # fmt: skip
    )
    f = dataclasses.replace(base, optimiser=main, gate=PaceGate(saturated=trust))
    grid = SCEN.belief()
    state = BoundaryState(SCEN.start.position)
    plan = f.plan(SCEN, grid, state, 0.0, 1.0, np.random.default_rng(3))
    assert plan.status["gate"] == "closed" and (main.calls, trust.calls) == (0, 1)
    assert plan.status["optimiser"] != "gated"  # the trust region ran
    # the same replan with the trust-region optimiser as the formulation's own, no gate
    alone = dataclasses.replace(base, optimiser=trust.inner, gate=None)
    ref = alone.plan(SCEN, grid, state, 0.0, 1.0, np.random.default_rng(3))
    assert np.array_equal(plan.waypoints, ref.waypoints)
    assert plan.status["optimiser"] == ref.status["optimiser"]


def test_select_returns_the_formulations_optimiser_when_open_and_saturated_when_closed():
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = context(grid)
    rate = grid.n_map_cells / SCEN.budget_s
    own = object()
    other = CountingOptimiser(formulations.get("information-local-trust-nlp").optimiser)
    gate = PaceGate(saturated=other)
    assert gate.select(ctx, cand(rate / 2), own)[0] is own
    chosen, info = gate.select(ctx, cand(rate * 2), own)
    assert chosen is other and info["gate"] == "closed"
    assert PaceGate().select(ctx, cand(rate * 2), own)[0] is None
    with pytest.raises(ValueError, match="gate.saturated"):
        PaceGate(saturated="cmaes")



@pytest.mark.parametrize("regular, runs", [(True, False), (None, False), (False, True)])
def test_saturated_on_an_irregular_lattice_runs_only_where_the_lattice_was_cut(regular, runs):
    """``saturated_on = "irregular-lattice"``: the closed gate runs ``saturated`` only
    where the context says points were dropped or added (False); on a whole grid (True)
    or an unknown lattice (None) it flies greedy's plan.  ``"any"`` runs it on all three;
    the open gate is the formulation's optimiser either way."""
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = dataclasses.replace(context(grid), lattice_regular=regular)
    rate = grid.n_map_cells / SCEN.budget_s
    own = object()
    other = CountingOptimiser(formulations.get("information-local-trust-nlp").optimiser)
    gate = PaceGate(saturated=other, saturated_on="irregular-lattice")
    chosen, info = gate.select(ctx, cand(rate * 2), own)
    assert info["gate"] == "closed" and (chosen is other) == runs
    assert (chosen is None) == (not runs)
    assert gate.select(ctx, cand(rate / 2), own)[0] is own
    assert PaceGate(saturated=other).select(ctx, cand(rate * 2), own)[0] is other


@pytest.mark.parametrize("regular", [True, None, False])
@pytest.mark.parametrize("start", [0.9, 1.2, 1.4])
def test_the_irregular_start_threshold_applies_only_where_the_lattice_was_cut(regular, start):
    """``irregular_start_threshold = 1.3`` with ``start_threshold = 1``: a mission whose
    start pace is 1.2 optimises at every replan where the field cut the lattice (False)
    and not on a whole grid (True) or an unknown lattice (None); 0.9 opens everywhere and
    1.4 nowhere. Unset, the start threshold is the same on every lattice."""
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = dataclasses.replace(context(grid), lattice_regular=regular)
    ctx.workspace.get(("start_pace", "information"), lambda: start)  # the mission's start pace
    rate = grid.n_map_cells / SCEN.budget_s
    saturated = cand(rate * 2)  # the replan's own pace is 2: closed by the per-replan rule
    gate = PaceGate(irregular_start_threshold=1.3)
    opens, info = gate.opens(ctx, saturated)
    assert info["saturation_start_pace"] == start
    assert opens == (start < 1.0 or (start < 1.3 and regular is False))
    assert PaceGate().opens(ctx, saturated)[0] == (start < 1.0)
    only = PaceGate(start_threshold=None, irregular_start_threshold=1.3)
    assert only.opens(ctx, saturated)[0] == (start < 1.3 and regular is False)


def test_a_bad_irregular_start_threshold_is_named():
    with pytest.raises(ValueError, match="irregular_start_threshold must be a positive number"):
        PaceGate(irregular_start_threshold=0.0)
    for bad in (float("nan"), -float("inf"), True, "1"):
        with pytest.raises(ValueError, match="start_threshold must be a positive number or inf"):
            PaceGate(start_threshold=bad)
    with pytest.raises(ValueError, match="mission_threshold must be a positive finite number"):
        PaceGate(mission_threshold=float("inf"))


@pytest.mark.parametrize("regular", [True, None, False])
def test_an_infinite_start_threshold_opens_at_any_start_pace(regular):
    """``inf``: open at every replan whatever the start pace (1e9 here), on the lattices it
    applies to; the TOML table writes and reads it back as ``inf``."""
    grid = OccupancyGrid(SCEN.field.shape)
    ctx = dataclasses.replace(context(grid), lattice_regular=regular)
    ctx.workspace.get(("start_pace", "information"), lambda: 1e9)
    saturated = cand(grid.n_map_cells / SCEN.budget_s * 2)
    cut_only = PaceGate(irregular_start_threshold=float("inf"))
    assert cut_only.opens(ctx, saturated)[0] == (regular is False)
    assert PaceGate(start_threshold=float("inf")).opens(ctx, saturated)[0]
    f = dataclasses.replace(formulations.get("information-global-nlp"), name="g", gate=cut_only)
    text = dumps(f)
    assert "irregular_start_threshold = inf" in text
    assert loads(text).gate == cut_only


def test_a_bad_saturated_on_is_named():
    with pytest.raises(ValueError, match="gate.saturated_on .*'rectangle'"):
        PaceGate(saturated_on="rectangle")


@pytest.mark.parametrize("name, trust_runs", [("seed", False), ("l-shaped-nofly", True),
                                              ("fast-uav-dense", False)])  # fmt: skip
def test_on_a_saturated_map_the_trust_region_runs_only_where_the_field_cut_the_lattice(
    name, trust_runs
):
    """The first replan of a saturated mission (the gate closed: start pace 1.6–2.0):
    on the L, whose lattice lost points off the polygon and in its zones' clearance, the
    recommended formulation runs its trust region; on the rectangles it flies greedy's
    plan, as the formulation without a ``saturated`` optimiser does, waypoint for
    waypoint.  The global optimiser runs on neither."""
    sc = suite.load(name)
    f = formulations.get(formulations.RECOMMENDED)
    main_opt = CountingOptimiser(dataclasses.replace(f.optimiser, popsize=4, iterations=2))
    trust = CountingOptimiser(dataclasses.replace(f.gate.saturated, popsize=4, iterations=2))
    spied = dataclasses.replace(
        f, optimiser=main_opt, gate=dataclasses.replace(f.gate, saturated=trust)
    )
    args = (sc, sc.belief(), BoundaryState(sc.start.position), 0.0, 0.0)
    plan = spied.plan(*args, np.random.default_rng(4))
    assert plan.status["gate"] == "closed"
    assert (main_opt.calls, trust.calls) == (0, int(trust_runs))
    if not trust_runs:
        plain = dataclasses.replace(f, gate=dataclasses.replace(f.gate, saturated=None))
        ref = plain.plan(*args, np.random.default_rng(4))
        assert np.array_equal(plan.waypoints, ref.waypoints)


class RegularProbe:
    """A gate that records the context's ``lattice_regular`` and never opens."""

    def select(self, context, greedy, optimiser):
        self.regular = context.lattice_regular
        return None, {}


def _regular(f, sc, constraints=None):
    probe = RegularProbe()
    dataclasses.replace(f, gate=probe).plan(
        sc, sc.belief(), BoundaryState(sc.start.position), 0.0, 0.0,
        np.random.default_rng(0), constraints=constraints,
    )  # fmt: skip
    return probe.regular


@pytest.mark.parametrize("lattice", ["information-paced-nlp", "information-global-nlp"])
def test_the_lattice_is_regular_exactly_on_the_suites_rectangles(lattice):
    """The planner marks its lattice regular where it is the part's whole grid: on the
    suite's rectangles without zones (every scenario but the L); not on the L (points off
    the polygon and in its zones' clearance dropped, three added), nor on a rectangle
    once a no-fly zone drops a point; unknown (None) for a lattice part without a
    grid.  Independent of the flag's code: the rectangles are the scenarios with neither
    a boundary nor zones."""
    f = formulations.get(lattice)
    for name in suite.names():
        sc = suite.load(name)
        plain = sc.field.boundary is None and not sc.field.no_fly
        assert _regular(f, sc) is plain, name
    sc = suite.load("seed")
    zone = NoFlyZone(Polygon([(20.0, 20.0), (30.0, 20.0), (30.0, 30.0), (20.0, 30.0)]))
    assert _regular(f, sc, (*sc.constraints, zone)) is False

    class NoGrid:
        def points(self, field, camera):
            return f.lattice.points(field, camera)

    assert _regular(dataclasses.replace(f, lattice=NoGrid()), sc) is None


# ------------------------------------------------------------------ the start pace


class StartProbe:
    """A gate that records the start pace and the pace of the replan it is asked at, and
    never opens."""

    def select(self, context, greedy, optimiser):
        self.start = start_pace(context)
        self.pace = pace(context, {"greedy": greedy})
        self.greedy_rate = greedy.utility
        return None, {}


def _probe(f, scenario, grid, state, t, seed=1, workspace=None):
    probe = StartProbe()
    plan = dataclasses.replace(f, gate=probe).plan(
        scenario, grid, state, t, 0.0, np.random.default_rng(seed), workspace=workspace
    )
    return probe, plan


def test_the_start_pace_is_the_planners_expected_greedy_rate_on_the_fresh_map():
    """Independent of the gate's code path: the planner itself, with expected gains (no
    optimiser), plans from the scenario's start on its prior belief; its greedy
    candidate's utility (bits/s, scored by the planner's own evaluator) × the budget ÷
    the prior's bits is the start pace."""
    f = dataclasses.replace(formulations.get("information-global"), gain="expected", optimiser=None)
    grid = SCEN.belief()
    probe, _ = _probe(f, SCEN, grid, BoundaryState(SCEN.start.position), 0.0)
    bits = float(entropy_bits(grid.logodds).sum())
    assert probe.start == pytest.approx(probe.greedy_rate * SCEN.budget_s / bits, rel=1e-9)
    assert probe.pace == pytest.approx(probe.start, rel=1e-9)  # one number at the start


def test_start_regime_of_a_formulation_without_a_gate():
    """No gate: the start pace as the planner's own greedy rate gives it (independent of
    the gate's path), no threshold, no claim to optimise throughout; a formulation with no
    gate field (the lawnmower) is refused by name."""
    f = dataclasses.replace(formulations.get("information-global"), gain="expected", optimiser=None)
    grid = SCEN.belief()
    probe, _ = _probe(f, SCEN, grid, BoundaryState(SCEN.start.position), 0.0)
    bits = float(entropy_bits(grid.logodds).sum())
    regime = start_regime(f, SCEN)
    assert regime.pace == pytest.approx(probe.greedy_rate * SCEN.budget_s / bits, rel=1e-9)
    assert (regime.lattice_regular, regime.threshold) == (True, None)
    assert regime.optimises_throughout is None
    with pytest.raises(NotAPlanner, match="'lawnmower' is not a planner formulation"):
        start_regime(formulations.get("lawnmower"), SCEN)


@pytest.mark.parametrize("name", ["l-shaped-nofly", "crop-rows-mask"])
def test_start_regime_is_what_a_real_missions_first_replan_decides(name):
    """Another path: the flight stack's planner (OnlinePlanner, seed 3) replans from the
    scenario's start; its first replan's recorded start pace and gate decision are the
    ones start_regime gives without planning past the gate (closed on the L, open on the
    crop rows)."""
    from ipp_opt.planning.online import OnlinePlanner

    sc = suite.load(name)
    f = formulations.get(formulations.RECOMMENDED)
    regime = start_regime(f, sc)
    start = sc.start
    state = (start.position, start.velocity, start.acceleration)
    step = OnlinePlanner(sc, f, seed=3).plan(state, 0.0)
    status = step.plan.status
    assert status["saturation_start_pace"] == pytest.approx(regime.pace, rel=1e-12)
    assert (status["gate"] == "open") == regime.optimises_throughout == (name == "crop-rows-mask")


@pytest.mark.parametrize(
    "start, threshold, opens",
    [(1.2, 1.3, True), (1.3, 1.3, False), (1e9, float("inf"), True),
     (float("inf"), float("inf"), True), (float("inf"), 1.3, False)],
)  # fmt: skip
def test_the_start_rule_with_finite_and_infinite_paces(start, threshold, opens):
    """Below the threshold opens; an inf threshold opens whatever the start pace, inf
    (a prior without value) included; the regime reports the gate's own rule."""
    from ipp_opt.planning.regime import StartRegime
    from ipp_opt.planning.saturation import opens_from_start

    assert opens_from_start(start, threshold) is opens
    assert StartRegime(start, False, threshold).optimises_throughout is opens
    assert StartRegime(start, False, None).optimises_throughout is None


@settings(max_examples=5, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(10.0, 280.0))
def test_the_start_pace_is_the_same_at_every_replan_and_kept_once(seed, t):
    """Whatever the belief, the time and the UAV's state, a replan sees its mission's
    start pace; a mission's workspace computes it once (a pure cache: the same value
    without one)."""
    f = formulations.get("information-paced-nlp")
    fresh, _ = _probe(f, SCEN, SCEN.belief(), BoundaryState(SCEN.start.position), 0.0)
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid(SCEN.field.shape, logodds=rng.normal(0.0, 3.0, SCEN.field.shape))
    where = BoundaryState(np.array([rng.uniform(5, 45), rng.uniform(5, 45), 20.0]))
    ws = Workspace()
    later, _ = _probe(f, SCEN, grid, where, t, seed=seed, workspace=ws)
    assert later.start == fresh.start
    assert later.pace != fresh.pace
    kept = ws.get(("start_pace", "information"), lambda: pytest.fail("not kept"))
    assert kept == fresh.start


def test_the_start_pace_is_linear_in_the_budget():
    """The start pace is the fresh map's clearing rate × the whole budget: twice the
    budget, twice the pace (the first greedy plan does not depend on the budget)."""
    f = formulations.get("information-paced-nlp")
    twice = dataclasses.replace(SCEN, budget_s=2 * SCEN.budget_s)
    state = BoundaryState(SCEN.start.position)
    one, _ = _probe(f, SCEN, SCEN.belief(), state, 0.0)
    two, _ = _probe(f, twice, twice.belief(), state, 0.0)
    assert two.start == pytest.approx(2.0 * one.start, rel=1e-9)


def test_a_mission_short_of_time_from_the_start_optimises_at_every_replan():
    """On 1 ha at 600 s (start pace ≈ 0.5) the gate is open even on a nearly cleared map
    late in the mission, where the replan's own pace (≫ 1) would close it; without the
    start condition it is closed."""
    sc = suite.load("ha1-poisson-sparse")
    base = formulations.get("information-paced-nlp")
    rng = np.random.default_rng(5)
    logodds = rng.choice([-6.0, 6.0], sc.field.shape)
    logodds[:20, :20] = 0.0  # a little value left, under the UAV
    grid = OccupancyGrid(sc.field.shape, logodds=logodds)
    state = BoundaryState(np.array([10.0, 10.0, 15.0]))
    for gate, opens in ((PaceGate(), True), (PaceGate(start_threshold=None), False)):
        opt = CountingOptimiser(dataclasses.replace(base.optimiser, popsize=4, iterations=2))
        f = dataclasses.replace(base, optimiser=opt, gate=gate)
        plan = f.plan(sc, grid, state, 400.0, 0.0, np.random.default_rng(2))
        assert plan.status["saturation_pace"] > 1.0
        assert plan.status["gate"] == ("open" if opens else "closed")
        assert opt.calls == int(opens)
        if opens:
            assert plan.status["saturation_start_pace"] < 1.0


def test_the_pentagon_optimises_from_its_first_replan_and_the_wide_camera_does_not():
    """Both start a little above 1 (1.09, 1.15). The pentagon's lattice is cut by its
    boundary and zone, so the recommended gate's irregular start threshold (1.3) opens it
    at the first replan, where the replan's own pace (> 1) would close it; without that
    threshold it is closed. camera-wide-slow is a rectangle: closed either way."""
    from pathlib import Path

    pentagon = scenario_io.load(
        Path(__file__).resolve().parents[1] / "examples" / "data" / "pentagon_field.toml"
    )
    base = formulations.get(formulations.RECOMMENDED)
    for sc, irregular, opens in ((pentagon, 1.3, True), (pentagon, None, False),
                                 (suite.load("camera-wide-slow"), 1.3, False)):  # fmt: skip
        opt = CountingOptimiser(dataclasses.replace(base.optimiser, popsize=4, iterations=2))
        gate = dataclasses.replace(base.gate, irregular_start_threshold=irregular,
                                   saturated=None)  # fmt: skip
        f = dataclasses.replace(base, optimiser=opt, gate=gate)
        plan = f.plan(sc, sc.belief(), BoundaryState(sc.start.position), 0.0, 0.0,
                      np.random.default_rng(3))  # fmt: skip
        assert 1.0 < plan.status["saturation_start_pace"] < 1.3
        assert plan.status["saturation_pace"] > 1.0
        assert plan.status["gate"] == ("open" if opens else "closed")
        assert opt.calls == int(opens)


class StartLatticeProbe(StartProbe):
    """Records the start pace, whether the replan's lattice is its whole grid, and the
    start threshold ``gate`` reads for it."""

    def __init__(self, gate):
        self.gate = gate

    def select(self, context, greedy, optimiser):
        self.regular = context.lattice_regular
        self.threshold = self.gate.start_threshold_for(context)
        return super().select(context, greedy, optimiser)


def test_the_suites_missions_short_of_time_from_the_start():
    """The recommended formulation's start thresholds (1, and 1.3 where the field cut the
    lattice) split the suite and the held-out fields as their studies do (docs/suite.md,
    "The start threshold"): the fields the budget cannot clear optimise throughout (crop
    rows among them, 0.80, since the footprint lattice's top level is one point), and so
    do the three polygons whose start pace is 1.09-1.16 (the T among them); the
    rectangles at 1.08-1.18 (the wide camera among them), the seed-like fields (1.6-2.0)
    and the polygons at 1.38-1.70 keep the per-replan rule. Decisions, so compared
    exactly."""
    from pathlib import Path

    f = formulations.get(formulations.RECOMMENDED)
    data = Path(__file__).resolve().parents[1] / "examples" / "data"
    scenarios = {name: suite.load(name) for name in suite.names()}
    for name in HELD_OUT_PACE:
        scenarios[name] = scenario_io.load(data / f"{name}.toml")
    below = set()
    for name, sc in scenarios.items():
        probe = StartLatticeProbe(f.gate)
        dataclasses.replace(f, gate=probe).plan(sc, sc.belief(), BoundaryState(sc.start.position),
                                                0.0, 0.0, np.random.default_rng(1))  # fmt: skip
        assert probe.threshold == (1.3 if probe.regular is False else 1.0), name
        if probe.start < probe.threshold:
            below.add(name)
        # the public answer (from the start state, another generator) is the probe's
        regime = start_regime(f, sc)
        assert (regime.lattice_regular, regime.threshold) == (probe.regular, probe.threshold)
        assert regime.pace == pytest.approx(probe.start, rel=1e-12), name
        assert regime.optimises_throughout == (probe.start < probe.threshold), name
    assert below == {
        "ha1-poisson-sparse",
        "ha1-thomas-dense",
        "ha4-fast-long",
        "camera-narrow-fast",
        "crop-rows-mask",
        "pentagon_field",
        "hexagon_field",
        "t_field",
    }


HELD_OUT_PACE = ("pentagon_field", "rect_thomas_field", "hexagon_field", "rect_wide_field",
                 "u_field", "triangle_field", "trapezoid_zone_field",
                 "parallelogram_fast_field", "t_field")  # fmt: skip
