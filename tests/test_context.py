"""One replan context, one workspace per mission (issue #19 [Parts] deliverable 7).

The context is frozen and built once per replan; the evaluator, the refinement and the
acceptance rule read that one object (no copies that can disagree); formulation parts
hold no mutable caches, so one formulation object flies two missions at once in two
threads exactly as it flies each alone."""

from __future__ import annotations

import dataclasses
import hashlib
import threading

import numpy as np
import pytest

import formulations
from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.planning import planner as planner_module
from ipp_opt.planning.acceptance import AcceptanceContext, ReplanDraws
from ipp_opt.planning.context import ReplanContext, Workspace
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.flyable import NLPTiming
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.objectives import Information
from ipp_opt.planning.online import OnlinePlanner
from ipp_opt.planning.refine import SurrogateRefinement
from ipp_opt.trajectory import BoundaryState

SCEN = Scenario()
SHORT = dataclasses.replace(Scenario(), budget_s=40.0)


def small(name: str):
    """The named formulation with a small CMA-ES (quick, still optimising)."""
    f = formulations.get(name)
    if getattr(f, "optimiser", None) is not None:
        f = dataclasses.replace(
            f, optimiser=dataclasses.replace(f.optimiser, popsize=6, iterations=3)
        )
    return f


def fingerprint(result) -> str:
    """sha256 of a mission's flown coefficients, segment times and replan decisions."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(result.trajectory.coeffs).tobytes())
    h.update(np.ascontiguousarray(result.trajectory.segment_times).tobytes())
    for rec in result.replans:
        keep = {k: v for k, v in rec.status.items() if not k.endswith("_ms")}
        h.update(repr((rec.t, rec.evaluations, rec.objective_after, sorted(keep.items()))).encode())
    return h.hexdigest()


def test_the_context_is_frozen_and_fills_its_defaults_from_the_scenario():
    ctx = ReplanContext(SCEN, OccupancyGrid(SCEN.field.shape), BoundaryState(np.zeros(3)),
                        30.0, 1.5, objective=Information())  # fmt: skip
    assert ctx.remaining_s == SCEN.budget_s - 30.0
    assert ctx.period_s == SCEN.camera.period_s
    assert [repr(c) for c in ctx.constraints] == [repr(c) for c in SCEN.constraints]
    assert isinstance(ctx.workspace, Workspace) and len(ctx.workspace) == 0
    assert ctx.cell_value is not None and ctx.draws is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        ctx.remaining_s = 1.0
    # the camera's clock: first image, then every period, up to the duration
    times = ctx.image_times(1.5 + 3 * ctx.period_s + 0.1)
    assert np.allclose(times, 1.5 + ctx.period_s * np.arange(4), rtol=0, atol=1e-12)
    assert ctx.image_times(1.4).size == 0
    assert ctx.ev is ctx and AcceptanceContext is ReplanContext


@pytest.mark.parametrize(
    "kw, word",
    [({"limit_fraction": 0.0}, "limit_fraction"), ({"period_s": -1.0}, "period_s")],
)
def test_bad_context_values_are_named(kw, word):
    with pytest.raises(ValueError, match=word):
        ReplanContext(SCEN, None, BoundaryState(np.zeros(3)), 0.0, 0.0, **kw)


def test_the_evaluator_reads_the_context_and_keeps_no_copies():
    ctx = ReplanContext(SCEN, None, BoundaryState(np.array([5.0, 5.0, 10.0])), 0.0, 2.0,
                        limit_fraction=0.9, remaining_s=77.0)  # fmt: skip
    ev = PathEvaluator(ctx, None)
    shorter = dataclasses.replace(ctx, remaining_s=12.0)
    assert ev.remaining_s == 77.0 and PathEvaluator(shorter, None).remaining_s == 12.0
    for name, attr in [("start", "state"), ("first_image_s", "first_image_s"),
                       ("period_s", "period_s"), ("limit_fraction", "limit_fraction"),
                       ("constraints", "constraints"), ("scenario", "scenario")]:  # fmt: skip
        assert getattr(ev, name) is getattr(ctx, attr), name
    assert np.array_equal(ev.image_times(30.0), ctx.image_times(30.0))
    with pytest.raises(AttributeError):
        ev.period_s = 1.0  # what the refinement once patched: no longer possible


class _Spies:
    """Records every context built, every evaluator's context, and the contexts the
    acceptance rule and the refinement were handed."""

    def __init__(self, monkeypatch):
        self.built, self.evaluators, self.accepted, self.refined = [], [], [], []
        spies = self

        class CountedContext(ReplanContext):
            def __post_init__(self):
                super().__post_init__()
                spies.built.append(self)

        class SeenEvaluator(PathEvaluator):
            def __init__(self, context, sim, **kw):
                super().__init__(context, sim, **kw)
                spies.evaluators.append(context)

        monkeypatch.setattr(planner_module, "ReplanContext", CountedContext)
        monkeypatch.setattr(planner_module, "PathEvaluator", SeenEvaluator)

    def acceptance(self):
        spies = self

        @dataclasses.dataclass(frozen=True)
        class SeenAcceptance(ReplanDraws):
            def choose(self, context, candidates):
                spies.accepted.append(context)
                return super().choose(context, candidates)

        return SeenAcceptance()

    def refinement(self):
        spies = self

        @dataclasses.dataclass(frozen=True)
        class SeenRefinement(SurrogateRefinement):
            def refine(self, context, waypoints, true_utility):
                spies.refined.append(context)
                return super().refine(context, waypoints, true_utility)

        return SeenRefinement(max_iter=3)


def test_one_context_per_replan_read_by_evaluator_refinement_and_acceptance(monkeypatch):
    spies = _Spies(monkeypatch)
    f = dataclasses.replace(
        small("information-global"),
        acceptance=spies.acceptance(),
        refine=spies.refinement(),
        replan_after=2,
    )
    scen = dataclasses.replace(SHORT, budget_s=25.0)
    result = run_mission(scen, f, seed=5)
    n = len(result.replans)
    assert n >= 2 and len(spies.built) == n  # built once per replan
    assert [id(c) for c in spies.evaluators] == [id(c) for c in spies.built]
    assert [id(c) for c in spies.refined] == [id(c) for c in spies.built]
    assert spies.accepted and all(any(c is b for b in spies.built) for c in spies.accepted)
    workspaces = {id(c.workspace) for c in spies.built}
    assert len(workspaces) == 1  # the mission's one workspace, in every replan
    for rec, ctx in zip(result.replans, spies.built, strict=True):
        assert ctx.t == rec.t and ctx.remaining_s == scen.budget_s - rec.t


def _mutable_state(obj, path="formulation", seen=None):
    """Paths of mutable containers and ``init=False`` fields in a part tree."""
    seen = set() if seen is None else seen
    if id(obj) in seen or not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        return []
    seen.add(id(obj))
    out = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        where = f"{path}.{f.name}"
        if not f.init or isinstance(value, dict | list | set | bytearray):
            out.append(where)
        out += _mutable_state(value, where, seen)
    return out


@pytest.mark.parametrize("name", sorted(formulations.names()))
def test_formulation_parts_hold_no_mutable_caches(name):
    assert _mutable_state(formulations.get(name)) == []


def test_nlp_timing_keeps_its_caches_in_the_mission_workspace():
    f = formulations.get("information-none-nlp")
    planner = OnlinePlanner(SHORT, f, seed=1)
    step = planner.plan(BoundaryState(SHORT.start.position), 0.0)
    assert step.plan.status["timing"] == "nlp"
    ws = planner.workspace
    assert len(ws) >= 2  # an allocator and its last answer
    assert _mutable_state(f) == [] and vars(f.timing) == vars(NLPTiming())


def test_one_formulation_plans_in_two_threads_as_it_plans_alone():
    """The fast tier's version of the next test: one replan each (the IPOPT timing, its
    workspace), two threads at once on the same formulation object."""
    f = formulations.get("information-none-nlp")

    def first_plan(seed):
        step = OnlinePlanner(SHORT, f, seed=seed).plan(BoundaryState(SHORT.start.position), 0.0)
        assert step.plan.status["timing"] == "nlp"
        traj = step.plan.trajectory
        return traj.coeffs.tobytes() + traj.segment_times.tobytes()

    alone = {s: first_plan(s) for s in (1, 2)}
    together = {}
    threads = [
        threading.Thread(target=lambda s=s: together.__setitem__(s, first_plan(s))) for s in alone
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert together == alone


@pytest.mark.parametrize(
    "name, budget_s",
    [
        pytest.param("information-global-nlp", 40.0, marks=pytest.mark.slow),
        pytest.param("time-varying-global-rollout-nlp", 40.0, marks=pytest.mark.slow),
    ],
)
def test_one_formulation_flies_two_missions_at_once_as_it_flies_each_alone(name, budget_s):
    """Two threads fly the same formulation object (IPOPT timing, CMA-ES) concurrently;
    each mission is bit for bit the mission flown alone (same process, same machine)."""
    f = dataclasses.replace(small(name), replan_after=2)
    scen = dataclasses.replace(SHORT, budget_s=budget_s)
    seeds = (3, 4)
    alone = {s: fingerprint(run_mission(scen, f, seed=s)) for s in seeds}
    together, errors = {}, []

    def fly(seed):
        try:
            together[seed] = fingerprint(run_mission(scen, f, seed=seed))
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=fly, args=(s,)) for s in seeds]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors and together == alone
