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

    pace = (greedy's utility, value/s) × (budget left, s) / (value left on the map)

where the value left is the scoring objective's cell value summed over the map (bits of
entropy for the information objective, unclassified cells for classification);
``pace = 1``, its natural unit, is the budget left clearing the map at today's pace.
:func:`mission_pace` is the same ratio with the mission's whole budget.

- :class:`PaceGate` (``[formulation.gate] kind = "pace"``) picks the replan's optimiser
  before it runs: the formulation's while both paces are low, else its ``saturated``
  one (default none: greedy's plan);
- :class:`Saturation` (``[formulation.acceptance] kind = "saturation"``) picks the
  acceptance rule by the pace instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ipp_opt.planning.acceptance import ReplanDraws, dominance_every
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.parts import AcceptanceRule, Optimiser


def pace(context: ReplanContext, candidates: dict) -> float:
    """The saturation ratio (dimensionless, ≥ 0; ``inf`` when no value is left): the
    value greedy's plan gains per second (its utility; the best candidate's if greedy's
    could not be flown) times the budget left, over the value left on the map."""
    grid = context.grid
    values = np.asarray(context.cell_value(grid.logodds), dtype=float)
    left = float(values[grid.inside].sum() if grid.inside is not None else values.sum())
    ref = (
        candidates["greedy"]
        if "greedy" in candidates
        else max(candidates.values(), key=lambda c: c.utility)
    )
    rate = max(float(ref.utility), 0.0)
    if left <= 0.0:
        return float("inf")
    return rate * float(context.remaining_s) / left


def _check_threshold(t, name: str = "threshold") -> None:
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (0.0 < t < np.inf):
        raise ValueError(f"{name} must be a positive number, got {t!r}")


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


@dataclass(frozen=True)
class PaceGate:
    """Run the formulation's optimiser only while :func:`pace` ``< threshold`` (default 1:
    the budget left cannot clear the map at greedy's pace, so faster plans are worth
    their compute) and :func:`mission_pace` ``< mission_threshold`` (default 2; ``None``:
    not checked); otherwise run ``saturated`` (an optimiser, e.g. CMA-ES in a trust
    region round greedy's plan, whose small moves do not fragment the map; ``None``:
    fly greedy's plan without optimising). The second
    condition keeps a saturating mission from optimising at its end: a mission whose
    whole budget would clear its map twice at today's relative pace spends its last
    minutes on a fragmented map, where the budget left is short but myopic plans still
    cost the plans after them (docs/suite.md has the pilot that set it)."""

    threshold: float = 1.0
    mission_threshold: float | None = 2.0
    saturated: Optimiser | None = None

    def __post_init__(self):
        _check_threshold(self.threshold)
        if self.mission_threshold is not None:
            _check_threshold(self.mission_threshold, "mission_threshold")
        if self.saturated is not None and not isinstance(self.saturated, Optimiser):
            raise ValueError(f"gate.saturated must be an optimiser or none, got {self.saturated!r}")

    def opens(self, context: ReplanContext, greedy) -> tuple[bool, dict]:
        """``(open?, info)``: open when both paces are below their thresholds; ``info``
        has ``saturation_pace`` (and ``saturation_mission_pace``)."""
        p = pace(context, {"greedy": greedy})
        info = {"saturation_pace": p}
        opens = p < self.threshold
        if self.mission_threshold is not None:
            m = _to_mission(p, context)
            info["saturation_mission_pace"] = m
            opens = opens and m < self.mission_threshold
        return opens, info

    def select(self, context: ReplanContext, greedy, optimiser) -> tuple[object, dict]:
        """``optimiser`` when :meth:`opens`, else ``saturated`` (``gate`` in the info:
        ``"open"`` or ``"closed"``)."""
        opens, info = self.opens(context, greedy)
        return (optimiser if opens else self.saturated), {
            **info,
            "gate": "open" if opens else "closed",
        }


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
