"""Acceptance rules: which flyable plan is flown (issue [Payoff] deliverable 4).

The mechanisms, not the numbers: the hold-out rule never accepts a plan that loses on
its fresh draws; the rollout rule values what a plan leaves for the rest of the budget
(a plan that ends next to the remaining uncertainty beats one that ends far from it
when both see the same now); the continuation's value behaves as a value should."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.belief import entropy_bits
from ipp_opt.planning.acceptance import (
    AcceptanceContext,
    BestTotal,
    Dominance,
    EveryImage,
    HoldOut,
    HopsContinuation,
    PlanContinuation,
    PlanEnds,
    ReplanDraws,
    Rollout,
    Shrink,
    _dominance_margin,
    _step_margin,
)
from ipp_opt.planning.continuations import greedy_continuation, plan_continuation
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.lattice import Lattice
from ipp_opt.planning.objectives import Information, TimeVarying
from ipp_opt.planning.streams import part_rng
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap, check_dynamics

SCEN = Scenario()
GEN = ClosedFormMinSnap()
CERTAIN = -8.0  # log-odds of a cell the map is sure holds no weed (p = 3e-4)
NOW_BITS = 5.0  # what a plan over certain cells can gain (0.005 bits a cell)


def context(grid, remaining_s, seed=0):
    sim = MLSimulation(SCEN.sensor, grid, entropy_bits, "sampled", np.random.default_rng(99))
    start = BoundaryState(np.array([25.0, 25.0, 15.0]))
    lattice = Lattice().points(SCEN.field, SCEN.camera)
    ctx = AcceptanceContext(
        SCEN,
        grid,
        start,
        0.0,
        0.0,
        np.random.default_rng(seed),
        lattice=lattice,
        cell_value=entropy_bits,
        generator=GEN,
        remaining_s=remaining_s,
    )
    return ctx, PathEvaluator(ctx, sim), start


def candidates(ev, start, ends):
    """Scored candidates from ``start`` through the given viewpoint lists."""
    return {
        label: ev.score(GEN.solve(np.vstack([start.position, wps]), times).trajectory)
        for label, (wps, times) in ends.items()
    }


def fresh_grid(seed=0):
    """A belief after a few images: uneven, so plans differ in what they gain."""
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid(SCEN.field.shape)
    truth = SCEN.sample_truth(rng)
    for _ in range(4):
        grid.apply(SCEN.sensor.observe(truth, [*rng.uniform(8, 42, 2), rng.uniform(8, 20)], rng))
    return grid


def test_holdout_never_accepts_a_plan_that_loses_on_its_draws():
    grid = fresh_grid(1)
    for seed in range(5):
        ctx, ev, start = context(grid, 200.0, seed)
        rng = np.random.default_rng(seed + 10)
        ends = {
            f"c{i}": (
                np.column_stack([rng.uniform(5, 45, (3, 2)), rng.uniform(6, 25, 3)]),
                np.array([8.0, 8.0, 8.0]),
            )
            for i in range(3)
        }
        cands = candidates(ev, start, ends)
        label, info = HoldOut(draws=3).choose(ctx, cands)
        # independent recomputation on the same fresh draws: the acceptance stream's
        sims = [
            MLSimulation(SCEN.sensor, grid, entropy_bits, "sampled", g)
            for g in part_rng(np.random.default_rng(seed), "acceptance").spawn(3)
        ]
        score = {}
        for k, c in cands.items():
            poses = c.trajectory(ev.image_times(c.trajectory.duration))
            score[k] = np.mean([s.gain(poses) for s in sims]) / c.trajectory.duration
        assert label == max(score, key=score.get)
        for k in cands:
            assert info[f"holdout_{k}"] == pytest.approx(score[k], rel=1e-12)


def test_rollout_prefers_the_plan_that_ends_next_to_what_is_left():
    """Both plans fly over a map that is already certain (they gain nothing now) and
    take equally long; only one ends next to the one uncertain patch. The seed's rule
    sees a tie; the rollout sees the rest of the budget."""
    logodds = np.full(SCEN.field.shape, CERTAIN)
    logodds[:20, :20] = 0.0  # a 10 x 10 m uncertain patch in the south-west corner
    grid = OccupancyGrid(SCEN.field.shape, logodds=logodds)
    ctx, ev, start = context(grid, 40.0)
    # low at the end (3.5 m footprint), so neither plan's images reach the patch
    ends = {
        "far": (np.array([[45.0, 45.0, 3.0]]), np.array([20.0])),
        "near": (np.array([[16.0, 16.0, 3.0]]), np.array([20.0])),
    }
    cands = candidates(ev, start, ends)
    # what they gain now: crumbs of the certain cells' entropy (the patch holds 400 bits)
    assert cands["near"].gain < NOW_BITS and cands["far"].gain < NOW_BITS
    label, info = Rollout(draws=1).choose(ctx, cands)
    assert label == "near"
    assert info["rollout_near"] > info["rollout_far"] + 10 * NOW_BITS
    # the seed's rule has little to tell them apart with (a rate of crumbs)
    assert abs(cands["near"].utility - cands["far"].utility) < NOW_BITS / 20.0
    assert ReplanDraws().choose(ctx, cands)[0] in cands


def test_rollout_measures_in_its_value_objective_not_the_replans():
    """``Rollout(value=Information())`` judges in entropy whatever the replan scored with:
    on a replan whose objective values nothing it chooses exactly as on an entropy one."""
    logodds = np.full(SCEN.field.shape, CERTAIN)
    logodds[:20, :20] = 0.0
    grid = OccupancyGrid(SCEN.field.shape, logodds=logodds)
    ends = {
        "far": (np.array([[45.0, 45.0, 3.0]]), np.array([20.0])),
        "near": (np.array([[16.0, 16.0, 3.0]]), np.array([20.0])),
    }

    def blind(lo):  # an objective that values nothing
        return np.zeros(np.shape(lo), np.float32)

    ctx, ev, start = context(grid, 40.0)
    cands = candidates(ev, start, ends)
    _, info = Rollout(draws=1).choose(dataclasses.replace(ctx, cell_value=blind), cands)
    assert info == {"rollout_far": 0.0, "rollout_near": 0.0}  # it sees nothing to choose by
    in_entropy = Rollout(draws=1, value=Information()).choose(
        dataclasses.replace(context(grid, 40.0)[0], cell_value=blind), cands
    )
    assert in_entropy == Rollout(draws=1).choose(context(grid, 40.0)[0], cands)
    assert in_entropy[0] == "near"
    for bad in (TimeVarying(), "entropy"):
        with pytest.raises(ValueError, match="acceptance.value"):
            Rollout(value=bad)


def test_continuation_value_is_zero_without_time_or_uncertainty_and_grows_with_time():
    grid = fresh_grid(2)
    ctx, _, start = context(grid, 300.0)
    pos = start.position
    assert greedy_continuation(ctx, grid.logodds, pos, 0.0) == 0.0
    assert greedy_continuation(ctx, grid.logodds, pos, 0.99 * SCEN.camera.period_s) == 0.0
    certain = np.full(SCEN.field.shape, CERTAIN)
    crumbs = greedy_continuation(ctx, certain, pos, 100.0)
    assert 0.0 <= crumbs < float(entropy_bits(certain).sum())  # bounded by what is left
    values = [greedy_continuation(ctx, grid.logodds, pos, s) for s in (10.0, 40.0, 120.0)]
    assert values[0] > 0 and values[0] < values[1] < values[2]
    assert values[0] > 10 * crumbs
    # never more than the map's whole entropy
    assert values[2] <= float(entropy_bits(grid.logodds).sum())


@pytest.mark.parametrize("name", ["information-global-holdout", "time-varying-local-rollout"])
def test_formulations_with_an_acceptance_rule_plan_flyable_paths(name):
    if name.endswith("holdout"):  # a part, not a registered name
        f = dataclasses.replace(formulations.get("information-global"), acceptance=HoldOut())
    else:
        f = formulations.get(name)
    grid = fresh_grid(3)
    state = BoundaryState(np.array([25.0, 25.0, 20.0]))
    plan = f.plan(SCEN, grid, state, 100.0, 1.0, np.random.default_rng(0))
    assert plan.status["path"] in ("greedy", "optimised")
    key = "holdout_" if name.endswith("holdout") else "rollout_"
    info = {k[len(key) :]: v for k, v in plan.status.items() if k.startswith(key)}
    if info:  # both plans were flyable: the flown one is the rule's choice
        assert plan.status["path"] == max(info, key=info.get)


def test_acceptance_draws_are_validated():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="acceptance.draws"):
            HoldOut(draws=bad)
        with pytest.raises(ValueError, match="acceptance.draws"):
            Rollout(draws=bad)


def test_rollout_with_confidence_flies_the_optimised_plan_only_when_it_proves_better():
    # the same trap as above: "near" leaves the patch next to the UAV
    logodds = np.full(SCEN.field.shape, CERTAIN)
    logodds[:20, :20] = 0.0
    grid = OccupancyGrid(SCEN.field.shape, logodds=logodds)
    ctx, ev, start = context(grid, 40.0)
    ends = {
        "greedy": (np.array([[45.0, 45.0, 3.0]]), np.array([20.0])),
        "optimised": (np.array([[16.0, 16.0, 3.0]]), np.array([20.0])),
    }
    cands = candidates(ev, start, ends)
    rule = Rollout(draws=4, verdict=BestTotal(confidence=0.95))
    label, info = rule.choose(ctx, cands)
    assert label == "optimised" and info["rollout_advantage_low"] > 0
    # swapped: the optimised plan is the worse one, and it is never flown
    swapped = {"greedy": cands["optimised"], "optimised": cands["greedy"]}
    label, info = rule.choose(ctx, swapped)
    assert label == "greedy" and info["rollout_advantage_low"] < 0
    # a tie is not proof: identical plans keep the greedy one
    label, info = rule.choose(ctx, {"greedy": cands["greedy"], "optimised": cands["greedy"]})
    assert label == "greedy" and info["rollout_advantage_low"] == 0.0


def test_rollout_confidence_is_validated():
    for bad in (0.4, 1.0, 2, True, "0.9"):
        for verdict in (BestTotal, lambda c: Dominance(confidence=c)):
            with pytest.raises(ValueError, match="verdict.confidence must be None or in"):
                verdict(bad)
    with pytest.raises(ValueError, match="acceptance.draws must be >= 2 with a verdict"):
        Rollout(draws=1, verdict=BestTotal(0.95))
    with pytest.raises(ValueError, match="acceptance.draws must be >= 2 with a verdict"):
        Rollout(draws=1, continuation=PlanContinuation(), verdict=Dominance(confidence=0.95))


def test_dominance_rollout_flies_the_optimised_plan_only_when_its_curve_is_never_below():
    # value curves (seconds, value) per draw: optimised ahead early, behind late
    early = {
        "greedy": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 100.0, 400.0]))],
        "optimised": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 150.0, 390.0]))],
    }
    assert _dominance_margin(early, 90.0) == pytest.approx(-10.0)  # not flown
    ahead = {
        "greedy": early["greedy"],
        "optimised": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 150.0, 400.0]))],
    }
    assert _dominance_margin(ahead, 90.0) >= 0.0  # flown
    # with confidence, a lead on the mean is not enough when the draws disagree
    noisy = {
        "greedy": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 100.0, v])) for v in (400, 400)],
        "optimised": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 150.0, v])) for v in (380, 440)],
    }
    assert _dominance_margin(noisy, 90.0) >= 0.0  # mean lead of 10
    assert _dominance_margin(noisy, 90.0, confidence=0.95) < 0.0
    steady = {
        "greedy": noisy["greedy"],
        "optimised": [(np.array([0.0, 30.0, 90.0]), np.array([0.0, 150.0, v])) for v in (409, 411)],
    }
    assert _dominance_margin(steady, 90.0, confidence=0.95) >= 0.0
    with pytest.raises(ValueError, match="needs the plan continuation's curves"):
        Rollout(verdict=Dominance())  # needs the plan continuation


def test_plan_continuation_is_zero_without_time_and_grows_with_time_within_the_map():
    grid = fresh_grid(5)
    ctx, _, start = context(grid, 300.0)
    ctx = dataclasses.replace(ctx, generator=GEN)
    pos = start.position

    def value(s):
        return plan_continuation(ctx, grid.logodds, pos, s, np.random.default_rng(8))

    assert value(0.0) == 0.0 and value(0.99 * SCEN.camera.period_s) == 0.0
    values = [value(s) for s in (20.0, 60.0, 150.0)]
    assert 0.0 < values[0] <= values[1] <= values[2]  # the same draws, flown further
    assert values[2] <= float(entropy_bits(grid.logodds).sum())
    assert value(60.0) == values[1]  # deterministic given the generator
    # a map with nothing left to learn leaves (almost) nothing to gain
    certain = np.full(SCEN.field.shape, CERTAIN)
    assert plan_continuation(ctx, certain, pos, 60.0, np.random.default_rng(8)) < 0.1 * values[1]


def test_rollout_continuation_is_validated():
    with pytest.raises(ValueError, match="acceptance.continuation must be a Continuation"):
        Rollout(continuation="teleport")
    with pytest.raises(ValueError, match="old keyword form is Rollout.from_flags"):
        Rollout(continuation="plans")  # a string: the old form
    with pytest.raises(ValueError, match="acceptance.continuation must be one of"):
        Rollout.from_flags(continuation="teleport")


@pytest.mark.parametrize(("seed", "t"), [(1, 0.0), (14, 150.0)])
def test_dominant_formulation_flies_the_optimised_plan_only_with_a_non_negative_margin(seed, t):
    f = formulations.get("information-global-dominant-nlp")
    grid = fresh_grid(seed)
    start = BoundaryState(np.array([25.0, 25.0, 15.0]))
    res = f.plan(SCEN, grid, start, t, 0.0, np.random.default_rng(seed))
    # in these states CMA-ES found a different flyable plan, so the rule had to choose
    margin = res.status["rollout_dominance_margin"]
    assert (res.status["path"] == "optimised") == (margin >= 0.0)


def test_shrunk_plans_are_tried_in_order_after_the_optimised_one():
    """The optimised plan idles (it lags greedy's curve), the shrunk one is greedy's own
    plan (margin exactly 0): the rule flies the first dominating candidate in order."""
    grid = fresh_grid(3)
    ctx, ev, start = context(grid, 60.0)
    ctx = dataclasses.replace(ctx, generator=GEN)
    quick = (np.array([[30.0, 25.0, 15.0]]), np.array([4.0]))
    idle = (np.array([[30.0, 25.0, 15.0]]), np.array([30.0]))  # the same hop, 30 s long
    cands = candidates(ev, start, {"greedy": quick, "optimised": idle, "optimised-0.5": quick})
    rule = Rollout(continuation=PlanContinuation(), verdict=Dominance(), candidates=Shrink((0.5,)))
    label, info = rule.choose(ctx, cands)
    assert info["rollout_dominance_margin"] < 0.0
    assert info["rollout_dominance_margin_optimised-0.5"] == 0.0
    assert label == "optimised-0.5"
    # without the shrunk candidate the rule falls back to greedy
    two = {k: cands[k] for k in ("greedy", "optimised")}
    fresh = dataclasses.replace(context(grid, 60.0)[0], generator=GEN)
    assert rule.choose(fresh, two)[0] == "greedy"
    g, o = np.zeros((2, 3)), np.ones((2, 3))
    blends = dataclasses.replace(rule, candidates=Shrink((0.5, 0.25))).extra_candidates(g, o)
    assert list(blends) == ["optimised-0.5", "optimised-0.25"]
    np.testing.assert_array_equal(blends["optimised-0.25"], np.full((2, 3), 0.25))
    with pytest.raises(ValueError, match="needs acceptance.verdict=Dominance"):
        Rollout(continuation=PlanContinuation(), candidates=Shrink((0.5,)))
    for bad in ((1.0,), (0.5, 0.0), (), (True,), ("0.5",)):
        with pytest.raises(ValueError, match="candidates.fractions must be one or more"):
            Shrink(bad)
    for bad in ({"shrink": (0.5,)}, {"shrink": (1.0,), "dominance": True}):
        with pytest.raises(ValueError, match="shrink|fractions"):
            Rollout.from_flags(continuation="plans", **bad)


@pytest.mark.parametrize(("seed", "t"), [(1, 0.0), (14, 150.0)])
def test_a_shrinking_formulation_flies_the_blend_it_tested(seed, t):
    base = formulations.get("information-global-dominant-nlp")
    blend = dataclasses.replace(base.acceptance, candidates=Shrink((0.5,)))
    f = dataclasses.replace(base, acceptance=blend)
    grid = fresh_grid(seed)
    start = BoundaryState(np.array([25.0, 25.0, 15.0]))
    res = f.plan(SCEN, grid, start, t, 0.0, np.random.default_rng(seed))
    st = res.status
    tried_blend = "rollout_dominance_margin_optimised-0.5" in st
    assert tried_blend == (st["rollout_dominance_margin"] < 0.0)  # only when optimised lost
    if st["path"] == "optimised-0.5":
        assert st["rollout_dominance_margin_optimised-0.5"] >= 0.0
    elif st["path"] == "greedy" and tried_blend:
        assert st["rollout_dominance_margin_optimised-0.5"] < 0.0
    # the flown plan passes the dynamics check whichever candidate it is
    assert check_dynamics(res.trajectory, SCEN.limits).ok


def test_every_image_checks_catch_a_plan_that_is_behind_between_plan_ends():
    """Optimised ahead at the plan ends, behind after one image in between: the plan-end
    checks let it through, the per-image checks do not."""
    ends = np.array([0.0, 15.0, 40.0])
    plans = {
        "greedy": [(ends, np.array([0.0, 30.0, 60.0]))],
        "optimised": [(ends, np.array([0.0, 35.0, 65.0]))],
    }
    assert _dominance_margin(plans, 40.0) == 5.0
    shots = np.array([0.0, 5.0, 10.0, 15.0, 40.0])
    images = {
        "greedy": [(shots, np.array([0.0, 10.0, 20.0, 30.0, 60.0]))],
        "optimised": [(shots, np.array([0.0, 5.0, 25.0, 35.0, 65.0]))],
    }
    assert _step_margin(images, 40.0) == -5.0
    two = [(shots, np.array([0.0, 10.0, 20.0, 30.0, 60.0]))] * 2
    wobbly = [
        (shots, np.array([0.0, 12.0, 21.0, 31.0, 61.0])),
        (shots, np.array([0.0, 12.0, 19.0, 35.0, 63.0])),
    ]  # mean ahead, draws disagree
    assert _step_margin({"greedy": two, "optimised": wobbly}, 40.0) == 0.0
    assert _step_margin({"greedy": two, "optimised": wobbly}, 40.0, confidence=0.95) < 0.0
    with pytest.raises(ValueError, match="verdict.checks must be PlanEnds"):
        Dominance(checks="images")
    with pytest.raises(ValueError, match="checks"):
        Rollout.from_flags(continuation="plans", dominance=True, checks="images")
    with pytest.raises(ValueError, match="needs acceptance.dominance=True"):
        Rollout.from_flags(continuation="plans", checks="every-image")


def test_every_image_checks_compare_steps_on_the_shared_clock():
    t = np.array([0.0, 5.0, 10.0, 15.0, 20.0])
    greedy = [(t, np.array([0.0, 10.0, 20.0, 30.0, 40.0]))]
    dip = [(t, np.array([0.0, 12.0, 19.0, 35.0, 45.0]))]  # behind after the second image
    assert _step_margin({"greedy": greedy, "optimised": dip}, 20.0) == -1.0
    assert _step_margin({"greedy": greedy, "optimised": dip}, 8.0) == 2.0  # budget ends
    shifted = [(t + 2.5, np.array([0.0, 10.0, 20.0, 30.0, 40.0]))]  # the same, later
    assert _step_margin({"greedy": greedy, "optimised": shifted}, 20.0) == -10.0


def test_plan_continuation_images_follow_the_camera_clock():
    grid = fresh_grid(4)
    ctx, _, start = context(grid, 300.0)
    ctx = dataclasses.replace(ctx, generator=GEN)
    period = SCEN.camera.period_s
    for phase in (0.0, 1.5):
        marks: list = []
        total = plan_continuation(
            ctx,
            grid.logodds,
            start.position,
            45.0,
            np.random.default_rng(3),
            images=marks,
            phase_s=phase,
        )
        times = np.array([m[0] for m in marks])
        assert times.size >= 5 and np.all(np.diff(times) > 0)
        np.testing.assert_allclose((times - phase) % period, 0.0, atol=1e-6)
        assert marks[-1][1] == pytest.approx(total, rel=1e-6)
    plain = plan_continuation(ctx, grid.logodds, start.position, 45.0, np.random.default_rng(3))
    assert plain == pytest.approx(
        plan_continuation(
            ctx, grid.logodds, start.position, 45.0, np.random.default_rng(3), images=[]
        ),
        rel=1e-6,
    )


@pytest.mark.parametrize(("seed", "t"), [(1, 0.0), (14, 150.0)])
def test_every_image_formulation_flies_what_its_margin_allows(seed, t):
    f = formulations.get("information-global-dominant-every-nlp")
    grid = fresh_grid(seed)
    res = f.plan(
        SCEN, grid, BoundaryState(np.array([25.0, 25.0, 15.0])), t, 0.0, np.random.default_rng(seed)
    )
    st = res.status
    margins = {k: v for k, v in st.items() if k.startswith("rollout_dominance_margin")}
    assert margins  # the rule had to choose
    if st["path"] == "greedy":
        assert all(v < 0.0 for v in margins.values())
    else:
        key = "rollout_dominance_margin" + ("" if st["path"] == "optimised" else f"_{st['path']}")
        assert margins[key] >= 0.0
    assert check_dynamics(res.trajectory, SCEN.limits).ok


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), draws=st.integers(1, 3), confidence=st.booleans())
def test_own_image_margin_bounds_the_full_margin_from_above(seed, draws, confidence):
    """The every-image rule skips a candidate's continuation when it is behind during its
    own images. That is the same decision only if the margin over its own image times
    (before its end) is never below the margin over every image: checked on random
    curves whose continuation starts at the plan's end, as plan_continuation's do."""
    rng = np.random.default_rng(seed)
    period, remaining = 5.0, 100.0

    def curve(flown, first):
        own_t = first + period * np.arange(int((flown - first) // period) + 1)
        cont_t = flown + ((first - flown) % period) + period * np.arange(30)
        t = np.concatenate([[0.0], own_t, cont_t])
        v = np.concatenate([[0.0], np.cumsum(rng.uniform(0, 20, t.size - 1))])
        return own_t, t, v

    first = rng.uniform(0.0, period)
    g = [curve(rng.uniform(10, 40), first)[1:] for _ in range(draws)]
    flown = rng.uniform(10, 40)
    full, own, shots = [], [], None
    for _ in range(draws):
        shots, t, v = curve(flown, first)
        full.append((t, v))
        n = shots.size + 1
        own.append((t[:n], v[:n]))
    conf = 0.9 if confidence and draws > 1 else None
    whole = _step_margin({"greedy": g, "optimised": full}, remaining, conf)
    checks = shots[(shots > 0.0) & (shots < flown - 1e-6)]
    early = _step_margin({"greedy": g, "optimised": own}, remaining, conf, checks)
    assert early >= whole - 1e-9


@dataclasses.dataclass(frozen=True)
class _EveryRollout:
    """An acceptance rule: ``rule`` with ``skip_behind=False`` (every candidate's
    continuation rolled out)."""

    rule: Rollout

    def choose(self, context, candidates):
        return self.rule.choose(context, candidates, skip_behind=False)

    def extra_candidates(self, greedy, optimised):
        return self.rule.extra_candidates(greedy, optimised)


def test_the_every_image_shortcut_changes_no_decision():
    """Skipping the continuation of a candidate already behind during its own images is
    exact: with and without it the replans fly the same plan."""
    f = formulations.get("information-global-dominant-every-nlp")
    variants = {True: f, False: dataclasses.replace(f, acceptance=_EveryRollout(f.acceptance))}
    start = BoundaryState(np.array([25.0, 25.0, 15.0]))
    skipped = 0
    for seed, t in [(1, 0.0), (14, 150.0), (36, 0.0), (15, 150.0)]:
        runs = {}
        for skip, g in variants.items():
            runs[skip] = g.plan(SCEN, fresh_grid(seed), start, t, 0.0, np.random.default_rng(seed))
        fast, full = runs[True], runs[False]
        assert fast.status["path"] == full.status["path"]
        assert np.array_equal(fast.waypoints, full.waypoints)
        tried = [k for k in full.status if k.startswith("rollout_dominance_margin")]
        skipped += sum(
            f"rollout_{k[25:].lstrip('_') or 'optimised'}" not in fast.status for k in tried
        )
        for k in tried:  # a skipped candidate's recorded margin bounds its full one
            assert fast.status[k] >= full.status[k] - 1e-9
    assert skipped > 0  # the shortcut was taken at least once


def test_a_lookahead_judges_only_to_its_horizon_and_a_long_one_is_the_whole_budget():
    """With ``lookahead`` the rollouts stop at (1 + lookahead) × greedy's duration: the
    totals are those of a rule whose budget ends there; a lookahead past the budget
    decides as no lookahead, with the same totals."""
    grid = fresh_grid(3)
    quick = (np.array([[30.0, 25.0, 15.0]]), np.array([4.0]))
    far = (np.array([[12.0, 40.0, 10.0]]), np.array([12.0]))
    for rule in (
        Rollout(continuation=PlanContinuation()),
        Rollout(continuation=PlanContinuation(), verdict=Dominance(checks=EveryImage())),
    ):
        ctx, ev, start = context(grid, 120.0)
        ctx = dataclasses.replace(ctx, generator=GEN)
        cands = candidates(ev, start, {"greedy": quick, "optimised": far})
        greedy_s = cands["greedy"].trajectory.duration
        short = dataclasses.replace(rule, lookahead=1.5)
        cut = dataclasses.replace(
            context(grid, (1 + 1.5) * greedy_s)[0], generator=GEN
        )  # the same context with the budget ending at the horizon
        assert short.choose(ctx, cands) == rule.choose(cut, cands)
        long = dataclasses.replace(rule, lookahead=1e6)
        fresh = [dataclasses.replace(context(grid, 120.0)[0], generator=GEN) for _ in range(2)]
        assert long.choose(fresh[0], cands) == rule.choose(fresh[1], cands)
        # and the horizon matters: judged to the whole budget, the totals are larger
        assert (
            rule.choose(fresh[1], cands)[1]["rollout_greedy"]
            > short.choose(dataclasses.replace(context(grid, 120.0)[0], generator=GEN), cands)[1][
                "rollout_greedy"
            ]
        )


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "2"])
def test_the_lookahead_is_validated(bad):
    with pytest.raises(ValueError, match="acceptance.lookahead must be None or a positive"):
        Rollout(lookahead=bad)


# every combination of the old keyword form, as the composed parts it means
FLAG_COMBINATIONS = [
    dict(continuation=c, dominance=d, checks=k, shrink=s, confidence=q, draws=n)
    for c in ("hops", "plans")
    for d in (False, True)
    for k in ("plan-ends", "plans", "every-image")
    for s in ((), (0.5,), (0.5, 0.25))
    for q in (None, 0.95)
    for n in (1, 4)
]


@pytest.mark.parametrize("flags", FLAG_COMBINATIONS, ids=str)
def test_every_old_flag_combination_maps_to_the_composed_parts_or_is_refused(flags):
    """The old accumulated flags and their if-chain of rules (dominance needs the plan
    continuation, checks and shrink need dominance, confidence needs draws >= 2), written
    out independently: a valid combination is exactly the composed rule, an invalid one is
    refused by both forms."""
    keys = ("continuation", "dominance", "checks", "shrink", "confidence", "draws")
    c, d, k, s, q, n = (flags[key] for key in keys)
    needs_dominance = k == "every-image" or bool(s)
    valid = (not d or c == "plans") and (d or not needs_dominance) and (q is None or n >= 2)
    if not valid:
        with pytest.raises(ValueError, match="acceptance"):
            Rollout.from_flags(**flags)
        return
    checks = EveryImage() if k == "every-image" else PlanEnds()
    want = Rollout(
        draws=n,
        continuation=PlanContinuation() if c == "plans" else HopsContinuation(),
        verdict=Dominance(checks, q) if d else BestTotal(q),
        candidates=Shrink(s) if s else None,
    )
    assert Rollout.from_flags(**flags) == want
