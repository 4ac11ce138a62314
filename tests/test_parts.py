"""The parts' interfaces (ipp_opt/planning/parts.py): every preset's and catalogue
entry's parts satisfy their protocol, with the methods the planner calls under the
documented parameter names; the docs' "Part interfaces" are the code's."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import formulations
from ipp_opt.planning import parts
from ipp_opt.planning.acceptance import (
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
)
from ipp_opt.planning.objectives import Classification, Information, TimeVarying
from ipp_opt.planning.planner import Formulation
from ipp_opt.planning.refine import SurrogateRefinement
from ipp_opt.planning.saturation import PaceGate, Saturation

ROOT = Path(__file__).resolve().parents[1]

# Formulation field -> its protocol
SLOTS = {
    "objective": parts.Objective,
    "optimiser": parts.Optimiser,
    "generator": parts.TrajectoryGenerator,
    "retimer": parts.Retimer,
    "acceptance": parts.AcceptanceRule,
    "refine": parts.Refinement,
    "terminal": parts.TerminalFactory,
    "timing": parts.Timing,
    "repairs": parts.RepairSteps,
    "gate": parts.OptimiserGate,
}


def _methods(protocol) -> dict:
    """``{name: parameter names}`` of the protocol's methods (``self`` left out)."""
    out = {}
    for name, member in vars(protocol).items():
        if name.startswith("_") and name != "__call__":
            continue
        if inspect.isfunction(member):
            out[name] = list(inspect.signature(member).parameters)[1:]
    return out


def _check(part, protocol) -> None:
    assert isinstance(part, protocol), (part, protocol.__name__)
    for name, params in _methods(protocol).items():
        # a class as a factory: its constructor's parameters
        sig = inspect.signature(part if inspect.isclass(part) else getattr(part, name))
        got = list(sig.parameters)
        assert got[: len(params)] == params, (part, name, got, params)
        extra = [
            p
            for p in list(sig.parameters.values())[len(params) :]
            if p.default is p.empty and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]
        assert not extra, (part, name, extra)  # the planner passes no more than these


@pytest.mark.parametrize("name", formulations.names())
def test_every_shipped_part_satisfies_its_protocol(name):
    f = formulations.get(name)
    if not isinstance(f, Formulation):  # the lawnmower: a generator only
        _check(f.generator, parts.TrajectoryGenerator)
        return
    for slot, protocol in SLOTS.items():
        part = getattr(f, slot)
        if part is not None:
            _check(part, protocol)
    if isinstance(f.objective, TimeVarying):
        _check(f.objective.information, parts.Objective)
        _check(f.objective.classification, parts.Objective)


# a Rollout's parts -> their protocol
ROLLOUT_PARTS = {
    "continuation": parts.Continuation,
    "verdict": parts.Verdict,
    "candidates": parts.FurtherCandidates,
}


def test_the_part_classes_satisfy_their_protocols():
    for rule in (ReplanDraws(), HoldOut(), Rollout(), Rollout(continuation=PlanContinuation())):
        _check(rule, parts.AcceptanceRule)
    for c in (HopsContinuation(), PlanContinuation()):
        _check(c, parts.Continuation)
    for v in (BestTotal(), BestTotal(0.9), Dominance(), Dominance(EveryImage(), 0.95)):
        _check(v, parts.Verdict)
    for c in (PlanEnds(), EveryImage()):
        _check(c, parts.DominanceChecks)
    _check(Shrink(), parts.FurtherCandidates)
    for objective in (Information(), Classification(), TimeVarying()):
        _check(objective, parts.Objective)
    _check(SurrogateRefinement(), parts.Refinement)
    _check(PaceGate(), parts.OptimiserGate)
    _check(PaceGate(), parts.TimingGate)
    _check(Saturation(), parts.AcceptanceRule)


def test_every_acceptance_rule_offers_extra_candidates():
    g, o = np.zeros((3, 3)), np.ones((3, 3))
    assert ReplanDraws().extra_candidates(g, o) == {}
    assert HoldOut().extra_candidates(g, o) == {}
    assert Rollout().extra_candidates(g, o) == {}
    rule = Rollout(continuation=PlanContinuation(), verdict=Dominance(), candidates=Shrink((0.5,)))
    assert list(rule.extra_candidates(g, o)) == ["optimised-0.5"]


@pytest.mark.parametrize("name", formulations.names())
def test_every_shipped_rollout_is_made_of_parts_of_their_protocols(name):
    rule = getattr(formulations.get(name), "acceptance", None)
    if not isinstance(rule, Rollout):
        return
    for slot, protocol in ROLLOUT_PARTS.items():
        if getattr(rule, slot) is not None:
            _check(getattr(rule, slot), protocol)
    if isinstance(rule.verdict, Dominance):
        _check(rule.verdict.checks, parts.DominanceChecks)


def test_the_protocols_document_their_methods():
    for protocol in [*SLOTS.values(), *ROLLOUT_PARTS.values(), parts.DominanceChecks]:
        assert protocol.__doc__
        for name in _methods(protocol):
            assert getattr(protocol, name).__doc__, (protocol.__name__, name)


def test_refinement_refuses_an_objective_it_cannot_refine():
    with pytest.raises(ValueError, match="refines no replan"):
        Formulation(objective=Classification(), refine=SurrogateRefinement())
    # a time-varying objective is refined on its information draws only
    f = formulations.get("time-varying-global-refined")
    assert f.refine.refines(f.objective)
    assert f.refine.refines(Information()) and not f.refine.refines(Classification())
    assert not f.refine.refines(TimeVarying(information=Classification()))


def test_time_varying_refined_refines_only_its_information_replans():
    from ipp_opt import Scenario
    from ipp_opt.belief import OccupancyGrid
    from ipp_opt.trajectory import BoundaryState

    sc = Scenario()
    f = dataclasses.replace(formulations.get("time-varying-global-refined"), optimiser=None)
    start = BoundaryState(np.array([25.0, 25.0, 15.0]))
    seen = set()
    for i in range(6):
        grid = OccupancyGrid(sc.field.shape)
        t = 0.0 if i % 2 == 0 else 0.95 * sc.budget_s  # draws information / classification
        r = f.plan(sc, grid, start, t, 0.0, np.random.default_rng(i), np.random.default_rng(i))
        skipped = str(r.status["refine"]).startswith("skipped: objective")
        assert skipped == (r.objective == "classification"), (r.objective, r.status["refine"])
        seen.add(r.objective)
    assert seen == {"information", "classification"}


def _signature(func) -> str:
    out, star = [], False
    for p in list(inspect.signature(func).parameters.values())[1:]:  # without self
        if p.kind is p.KEYWORD_ONLY and not star:
            out.append("*")
            star = True
        out.append(p.name if p.default is p.empty else f"{p.name}={p.default!r}")
    return ", ".join(out)


def test_the_docs_part_interfaces_are_the_codes():
    doc = (ROOT / "docs" / "formulations.md").read_text()
    section = doc.split("## Part interfaces", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"`(\w+)\.(\w+)\(([^`]*)\)`", section)
    documented = {(p, m) for p, m, _ in rows}
    protocols = [*SLOTS.values(), parts.TerminalValue, *ROLLOUT_PARTS.values()]
    protocols.append(parts.DominanceChecks)
    want = {(proto.__name__, m) for proto in protocols for m in _methods(proto)}
    assert documented == want
    for protocol, method, args in rows:
        assert args == _signature(getattr(getattr(parts, protocol), method)), (protocol, method)


def test_the_old_spelling_of_checks_is_read_as_the_new():
    from ipp_opt import formulation_io

    old = Rollout.from_flags(continuation="plans", dominance=True, checks="plans")
    assert old == Rollout(continuation=PlanContinuation(), verdict=Dominance(checks=PlanEnds()))
    f = dataclasses.replace(formulations.get("information-global-dominant-nlp"))
    text = formulation_io.dumps(f)
    assert '[formulation.acceptance.verdict.checks]\nkind = "plan-ends"' in text
    old_text = text.replace(
        '[formulation.acceptance.verdict]\nkind = "dominance"\nconfidence = "none"\n\n'
        '[formulation.acceptance.verdict.checks]\nkind = "plan-ends"\n\n'
        '[formulation.acceptance.candidates]\nkind = "none"\n',
        "",
    ).replace('kind = "rollout"\n', 'kind = "rollout"\ndominance = true\nchecks = "plans"\n')
    assert old_text != text and "verdict" not in old_text
    back = formulation_io.loads(old_text)
    assert formulation_io.same(back, f) and back.acceptance.verdict.checks == PlanEnds()
