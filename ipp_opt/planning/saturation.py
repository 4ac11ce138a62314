"""Is the mission short of time or of work?  The saturation pace, and the parts that
use it.

Two regimes want opposite plans (docs/suite.md):

- *saturated*: the budget left could remove all the value left on the map at the pace
  greedy plans gain it now (a small field, a long budget). Plans that gain faster now
  can leave the map fragmented and the rest of the mission poorer, so greedy's plan
  (or one a rule that looks at the whole rest of the mission accepts) is the safe one;
- *unsaturated*: the budget will run out with value still on the map (a large field, a
  fast mission). The mission then gains what its plans gain per second until the end,
  and the plan with the higher rate is the better one.

:func:`pace` measures

    pace = (greedy's rate of gain, value/s) × (budget left, s) / (value left on the map)

where the value left is the scoring objective's cell value summed over the map (bits of
entropy for the information objective, unclassified cells for classification);
``pace = 1``, its natural unit, is the budget left clearing the map at today's pace.
:func:`mission_pace` is the same ratio with the mission's whole budget.

- :class:`PaceGate` (``[formulation.gate] kind = "pace"``) picks the replan's optimiser
  before it runs: the formulation's at every replan of a mission whose
  :func:`start_pace` is below 1 (by default; ``irregular_start_threshold`` where the
  field cut the lattice), and in other missions while both paces are low; else
  its ``saturated`` one (default none: greedy's plan);
- :class:`Saturation` (``[formulation.acceptance] kind = "saturation"``) picks the
  acceptance rule by the pace instead.

:mod:`ipp_opt.planning.regime` says, before any flight, which regime a formulation's
missions of a scenario start in (``ipp-opt scenario FILE --regime``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ipp_opt.planning.acceptance import ReplanDraws, dominance_every
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.continuations import FixedValue
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.parts import AcceptanceRule, Optimiser
from ipp_opt.planning.viewpoints import select_viewpoints
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState


def pace(context: ReplanContext, candidates: dict) -> float:
    """The saturation ratio (dimensionless, ≥ 0; ``inf`` when no value is left): the
    value greedy's plan gains per second (its utility plus its penalties, i.e. its
    simulated gain's rate; the best candidate's if greedy's could not be flown) times
    the budget left, over the value left on the map."""
    left = _value_on(context.grid, context.cell_value)
    ref = (
        candidates["greedy"]
        if "greedy" in candidates
        else max(candidates.values(), key=lambda c: c.utility)
    )
    if left <= 0.0:
        return float("inf")
    return _gain_rate(ref) * float(context.remaining_s) / left


def _value_on(grid, cell_value) -> float:
    """The scoring objective's value summed over the map cells of ``grid``."""
    values = np.asarray(cell_value(grid.logodds), dtype=float)
    return float(values[grid.inside].sum() if grid.inside is not None else values.sum())


def _gain_rate(candidate) -> float:
    """What a scored candidate gains per second (≥ 0): its utility before the penalties
    (a greedy plan that must be routed round a no-fly zone gains as much as its rate
    says)."""
    return max(float(candidate.utility) + float(getattr(candidate, "penalty", 0.0)), 0.0)


def start_pace(context: ReplanContext) -> float:
    """The pace of the mission's start (dimensionless, ≥ 0; ``inf`` when the prior holds
    no value): the expected rate (value/s) of the greedy plan from the scenario's start
    state on its prior belief (:meth:`~ipp_opt.scenario.Scenario.belief`), times the
    whole budget, over the value on that belief.  A property of the field, the UAV, the
    camera and the budget, the same at every replan of a mission: computed once per
    mission (kept in ``context.workspace``) with expected gains, so it draws nothing.
    Measured in the replan's scoring objective (``context.cell_value``)."""
    key = ("start_pace", getattr(context.objective, "name", None))
    return context.workspace.get(key, lambda: _start_pace(context))


def _start_pace(context: ReplanContext) -> float:
    sc = context.scenario
    if context.lattice is None:  # nothing to plan greedily on: no start regime
        return float("inf")
    grid = sc.belief()
    total = _value_on(grid, context.cell_value)
    if total <= 0.0:
        return float("inf")
    start = sc.start
    vps = select_viewpoints(
        sc,
        grid,
        context.lattice,
        FixedValue(context.cell_value),
        start.position,
        0.0,
        np.random.default_rng(0),  # not drawn from: expected gains, a fixed objective
        context.horizon,
        context.n_intermediate,
        "expected",
        constraints=context.constraints,
    )
    sim = MLSimulation(sc.sensor, grid, context.cell_value, "expected")
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    ev = PathEvaluator.from_state(
        sc,
        sim,
        context.generator,
        state,
        0.0,
        context.limit_fraction,
        sc.budget_s,
        constraints=context.constraints,
    )
    return _gain_rate(ev.evaluate(vps.waypoints)) * float(sc.budget_s) / total


def _check_threshold(t, name: str = "threshold", infinite: bool = False) -> None:
    """A positive number (``inf`` too where ``infinite``), else ``ValueError`` naming it."""
    ok = not isinstance(t, bool) and isinstance(t, (int, float)) and 0.0 < t
    if not ok or not (t < np.inf or (infinite and t == np.inf)):
        what = "a positive number or inf" if infinite else "a positive finite number"
        raise ValueError(f"{name} must be {what}, got {t!r}")


def opens_from_start(start: float, threshold: float) -> bool:
    """Whether a mission whose :func:`start_pace` is ``start`` optimises at every replan
    under the start ``threshold``: ``start < threshold``, and always for ``inf`` (a start
    pace may be ``inf`` itself, on a prior without value)."""
    return bool(start < threshold or math.isinf(threshold))


def mission_pace(context: ReplanContext, candidates: dict) -> float:
    """:func:`pace` with the mission's whole budget in place of the budget left: how
    often the whole mission would clear the map at today's relative pace (greedy's rate
    over the value left), a property of the field, the UAV and the budget that stays
    put while the budget runs out."""
    return _to_mission(pace(context, candidates), context)


def _to_mission(p: float, context: ReplanContext) -> float:
    """The mission pace from the pace ``p`` of the same replan."""
    left = float(context.remaining_s)
    return float("inf") if left <= 0.0 else p * float(context.scenario.budget_s) / left


SATURATED_ON = ("any", "irregular-lattice")  # PaceGate.saturated_on
OPEN_TIMINGS = ("formulation", "ramp", "both")  # PaceGate.open_timing


@dataclass(frozen=True)
class PaceGate:
    """Run the formulation's optimiser at every replan of a mission whose
    :func:`start_pace` is below ``start_threshold`` (default 1: the whole budget, at
    greedy's pace on the fresh map, cannot clear it, so the mission is short of time
    from the start and faster plans are worth their compute to the end; ``None``: not
    checked); in other missions, only while :func:`pace` ``< threshold`` (default 1: the
    budget left cannot clear the map at greedy's pace now) and :func:`mission_pace`
    ``< mission_threshold`` (default 2; ``None``: not checked). Otherwise run
    ``saturated`` (an optimiser, e.g. CMA-ES in a trust region round greedy's plan,
    whose small moves do not fragment the map; ``None``: fly greedy's plan without
    optimising). The mission pace keeps a saturating mission from optimising at its end:
    a mission whose whole budget would clear its map twice at today's relative pace
    spends its last minutes on a fragmented map, where the budget left is short but
    myopic plans still cost the plans after them (docs/suite.md has the pilots that set
    it and the start threshold's evidence).

    ``saturated_on``: where the closed gate runs ``saturated`` — ``"any"`` (default:
    every lattice) or ``"irregular-lattice"`` (only where the replan's lattice is not its
    part's whole grid, :attr:`ReplanContext.lattice_regular` False: points dropped off a
    polygon or in a zone's clearance, or added for unseen ground; elsewhere greedy's plan
    is flown). On a rectangle the grid's footprints tile the field, and greedy's
    viewpoints are already where the images fit; where the field cut the grid, the kept
    and added points fit it less well, and small moves round greedy's plan pay
    (docs/suite.md has the fields that measured it).

    A start threshold of ``inf`` opens the gate at every replan of every mission it
    applies to.

    ``irregular_start_threshold``: the start threshold (a start pace, dimensionless) where
    the field cut the lattice (:attr:`ReplanContext.lattice_regular` False), in place of
    ``start_threshold`` there, not the larger of the two (default ``None``:
    ``start_threshold`` everywhere; a lattice of unknown regularity, ``None``, uses
    ``start_threshold``; with ``start_threshold = None`` only cut lattices are checked).
    Where the kept and added points fit the field less well, optimising every replan can
    pay on fields whose start pace is a little above 1 (docs/suite.md, "The start
    threshold"). A gate open at every replan on every lattice sets both to ``inf``.

    ``open_timing``: the segment timing of the replans the gate opens (where the
    formulation's optimiser runs) — ``"formulation"`` (default: the formulation's timing
    part), ``"ramp"`` (the velocity ramp, uniformly scaled: the evaluator scores the
    optimiser's candidates with the timing they are flown with, not with a time shape
    the timing NLP found for greedy's viewpoints) or ``"both"`` (scored with the ramp;
    greedy's and the optimiser's paths each made flyable with the ramp and with the
    formulation's timing, and the acceptance rule chooses among them all — an acceptance
    rule that takes the best of any candidates, the seed's or the hold-out, else the
    formulation is refused: a ramp plan routed round a zone can be much slower than the
    NLP's). Closed replans keep the
    formulation's timing (docs/suite.md, "The timing of the replans the gate opens").

    ``open_timing_on``: where ``open_timing`` applies — ``"any"`` (default: every lattice)
    or ``"irregular-lattice"`` (only where the replan's lattice was cut,
    :attr:`ReplanContext.lattice_regular` False; elsewhere the formulation's timing), as
    :attr:`saturated_on` does for the closed gate."""

    threshold: float = 1.0
    mission_threshold: float | None = 2.0
    saturated: Optimiser | None = None
    start_threshold: float | None = 1.0
    saturated_on: str = "any"
    irregular_start_threshold: float | None = None
    open_timing: str = "formulation"
    open_timing_on: str = "any"

    def __post_init__(self):
        _check_threshold(self.threshold)
        for name in ("mission_threshold", "start_threshold", "irregular_start_threshold"):
            if getattr(self, name) is not None:
                _check_threshold(getattr(self, name), name, infinite=name != "mission_threshold")
        if self.saturated is not None and not isinstance(self.saturated, Optimiser):
            raise ValueError(f"gate.saturated must be an optimiser or none, got {self.saturated!r}")
        for name in ("saturated_on", "open_timing_on"):
            if getattr(self, name) not in SATURATED_ON:
                raise ValueError(
                    f"gate.{name} must be one of {', '.join(SATURATED_ON)}, "
                    f"got {getattr(self, name)!r}"
                )
        if self.open_timing not in OPEN_TIMINGS:
            raise ValueError(
                f"gate.open_timing must be one of {', '.join(OPEN_TIMINGS)}, "
                f"got {self.open_timing!r}"
            )

    def opens(self, context: ReplanContext, greedy) -> tuple[bool, dict]:
        """``(open?, info)``: open when the start pace is below its threshold, or both
        paces are below theirs; ``info`` has ``saturation_pace`` (and
        ``saturation_mission_pace``, ``saturation_start_pace``: those checked)."""
        p = pace(context, {"greedy": greedy})
        info = {"saturation_pace": p}
        opens = p < self.threshold
        if self.mission_threshold is not None:
            m = _to_mission(p, context)
            info["saturation_mission_pace"] = m
            opens = opens and m < self.mission_threshold
        start = self.start_threshold_for(context)
        if start is not None:
            s = start_pace(context)
            info["saturation_start_pace"] = s
            opens = opens or opens_from_start(s, start)
        return opens, info

    def start_threshold_for(self, context: ReplanContext) -> float | None:
        """The start threshold of this replan's lattice (``None``: not checked):
        :attr:`irregular_start_threshold` where the field cut it (when set), else
        :attr:`start_threshold`."""
        if self.irregular_start_threshold is not None and context.lattice_regular is False:
            return self.irregular_start_threshold
        return self.start_threshold

    def select(self, context: ReplanContext, greedy, optimiser) -> tuple[object, dict]:
        """``optimiser`` when :meth:`opens`, else ``saturated`` where
        :attr:`saturated_on` admits the replan's lattice and ``None`` (greedy's plan)
        where it does not (``gate`` in the info: ``"open"`` or ``"closed"``)."""
        chosen, _, info = self.select_timed(context, greedy, optimiser, None)
        return chosen, info

    def select_timed(self, context: ReplanContext, greedy, optimiser, timing):
        """:meth:`select` and the replan's timings in one decision: ``(optimiser, timings,
        info)``, the timings :meth:`timings` gives for whether the gate opened."""
        opens, info = self.opens(context, greedy)
        chosen = optimiser if opens else self._closed(context)
        info = {**info, "gate": "open" if opens else "closed"}
        return chosen, self.timings(context, opens, timing), info

    def timings(self, context: ReplanContext, opened: bool, timing) -> tuple:
        """``(timing,)`` (the formulation's), except on a replan the gate ``opened`` on a
        lattice :attr:`open_timing_on` admits: ``(None,)`` (the velocity ramp) for
        :attr:`open_timing` ``"ramp"``, ``(None, timing)`` for ``"both"`` (``(None,)``
        when the formulation's is the ramp too)."""
        applies = opened and _admits(self.open_timing_on, context)
        if not applies or self.open_timing == "formulation":
            return (timing,)
        return (None,) if self.open_timing == "ramp" or timing is None else (None, timing)

    @property
    def several_timings(self) -> bool:
        """Whether an opened replan may be flown with two timings (``"both"``): the
        acceptance rule then chooses among more candidates than greedy's and the
        optimiser's."""
        return self.open_timing == "both"

    def _closed(self, context: ReplanContext):
        """The closed gate's optimiser: ``saturated`` where :attr:`saturated_on` admits
        this replan's lattice, else ``None`` (greedy's plan)."""
        return self.saturated if _admits(self.saturated_on, context) else None


def _admits(where: str, context: ReplanContext) -> bool:
    """Whether a part set to apply ``where`` (:data:`SATURATED_ON`: ``"any"`` lattice, or
    only an ``"irregular-lattice"``, one the field cut) applies to this replan's lattice."""
    return where == "any" or context.lattice_regular is False


@dataclass(frozen=True)
class Saturation:
    """``saturated`` when :func:`pace` ``>= threshold``, else ``unsaturated``.

    ``saturated`` / ``unsaturated``: acceptance rules (default: the dominance-every
    :class:`Rollout` and the seed's :class:`ReplanDraws`). ``threshold``: a positive
    number (default 1: the budget left clears the map at greedy's pace). The further
    candidates offered are ``saturated``'s (a choice by ``unsaturated`` sees them too).
    The replan record gets ``saturation_pace`` and the chosen rule's numbers.
    """

    saturated: AcceptanceRule = field(default_factory=dominance_every)
    unsaturated: AcceptanceRule = field(default_factory=ReplanDraws)
    threshold: float = 1.0

    def __post_init__(self):
        _check_threshold(self.threshold)
        for name in ("saturated", "unsaturated"):
            rule = getattr(self, name)
            if not isinstance(rule, AcceptanceRule):
                raise ValueError(
                    f"acceptance.{name} must be an acceptance rule (with choose), got {rule!r}"
                )

    def choose(self, context: ReplanContext, candidates: dict) -> tuple[str, dict]:
        p = pace(context, candidates)
        rule = self.saturated if p >= self.threshold else self.unsaturated
        label, info = rule.choose(context, candidates)
        return label, {"saturation_pace": p, **info}

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """``saturated``'s further candidates (waypoints (H, 3), m, by label)."""
        return self.saturated.extra_candidates(greedy, optimised)
