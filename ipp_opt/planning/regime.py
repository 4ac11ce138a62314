"""Which regime a formulation's missions of a scenario start in, without flying one.

:func:`start_regime` asks the formulation's first replan — from the scenario's start, on
its prior — for what its pace gate would decide on, and stops there: the mission's
:func:`~ipp_opt.planning.saturation.start_pace`, whether the field cut the replan's
lattice, and the start threshold the gate reads on it (docs/suite.md, "The start
threshold"). ``ipp-opt scenario FILE --regime`` prints it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.saturation import PaceGate, opens_from_start, start_pace
from ipp_opt.trajectory import BoundaryState


class NotAPlanner(TypeError):
    """The formulation has no gate to ask (e.g. the lawnmower)."""


@dataclass(frozen=True)
class StartRegime:
    """Where a mission starts: :func:`start_regime`'s answer.

    ``pace``: the start pace (dimensionless, ≥ 0, ``inf`` on a prior without value; 1:
    the whole budget clears the prior at greedy's pace). ``lattice_regular``: whether the
    replan's lattice is its part's whole grid (:attr:`ReplanContext.lattice_regular`;
    ``False`` where the field's boundary or zones cut it, ``None`` for a lattice that does
    not say). ``threshold``: the start threshold the formulation's :class:`PaceGate` reads
    on that lattice (``None``: no pace gate, or one that does not check the start)."""

    pace: float
    lattice_regular: bool | None
    threshold: float | None

    @property
    def optimises_throughout(self) -> bool | None:
        """Whether the pace gate opens at every replan of the mission; ``None`` without a
        start threshold (no pace gate, or one that decides per replan only)."""
        return None if self.threshold is None else opens_from_start(self.pace, self.threshold)


class _Asked(Exception):
    """Raised by the probe once the gate was asked: nothing after it is planned."""


class _StartProbe:
    """A gate that records what :func:`start_regime` reports, then stops the replan."""

    def __init__(self, gate):
        self.gate = gate
        self.regime: StartRegime | None = None

    def select(self, context: ReplanContext, greedy, optimiser):
        threshold = (
            self.gate.start_threshold_for(context) if isinstance(self.gate, PaceGate) else None
        )
        self.regime = StartRegime(start_pace(context), context.lattice_regular, threshold)
        raise _Asked


def start_regime(formulation, scenario) -> StartRegime:
    """The start regime of ``formulation``'s missions of ``scenario``: from its first
    replan, at the scenario's start on its prior, up to the gate's question (greedy's
    viewpoints are chosen; nothing is optimised, timed or flown). The same for every
    seed: the start pace draws nothing, and the lattice is the first replan's.

    ``formulation``: a planner formulation (a dataclass with a ``gate`` field and
    ``plan``, as :class:`~ipp_opt.planning.planner.Formulation`); else
    :class:`NotAPlanner`. A time-varying objective is measured with the objective of the
    first replan (information, at t = 0); its classification replans measure their own."""
    if not dataclasses.is_dataclass(formulation) or not any(
        f.name == "gate" for f in dataclasses.fields(formulation)
    ):
        raise NotAPlanner(
            f"{getattr(formulation, 'name', formulation)!r} is not a planner formulation "
            f"(a {type(formulation).__name__}, without a gate)"
        )
    probe = _StartProbe(formulation.gate)
    start = scenario.start
    try:
        dataclasses.replace(formulation, gate=probe).plan(
            scenario,
            scenario.belief(),
            BoundaryState(start.position, start.velocity, start.acceleration),
            0.0,
            0.0,
            np.random.default_rng(0),
        )
    except _Asked:
        return probe.regime
    raise NotAPlanner(f"{formulation.name!r}: its planner did not ask the gate at its first replan")
