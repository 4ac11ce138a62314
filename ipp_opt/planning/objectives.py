"""Viewpoint objectives: what a unit of information is (seed Eqs. 3 and 4).

An objective turns the belief into a per-cell *value* whose drop is the gain:
entropy (bits) for :class:`Information`, the unclassified indicator for
:class:`Classification`.  The planner scores a candidate as a **rate**, gain
divided by the time it takes (:func:`rate`).  :class:`TimeVarying` is not a
value itself: it picks one of its two objectives, classification with
probability ``t / B``, drawing from the generator it is given (in a mission, the
replan's ``objective_rng``: a stream of its own, so every formulation flown on a seed
faces the same draws; :mod:`ipp_opt.planning.mission`).

To write a new objective, give it ``name`` and ``cell_value(scenario)``
returning a function of a log-odds array (float32 or float64, any shape) and,
if it changes with time, ``at(t, budget_s, rng)`` (docs/formulations.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ipp_opt.belief import entropy_bits, logit


@runtime_checkable
class Objective(Protocol):
    """What a unit of information is (:mod:`ipp_opt.planning.objectives`).

    Attributes
    ----------
    name : str
        Recorded as the replan's ``objective``.
    """

    name: str

    def at(self, t: float, budget_s: float, rng: np.random.Generator) -> Objective:
        """The objective to score with at mission time ``t`` (s) of a ``budget_s`` (s)
        mission; a fixed objective returns itself, a time-varying one draws from ``rng``.
        """
        ...

    def cell_value(self, scenario) -> Callable[[np.ndarray], np.ndarray]:
        """A function of a log-odds array (float32 or float64, any shape) giving the
        per-cell value (same shape) whose drop is the gain.  May raise ``TypeError``
        for an objective that must be resolved with :meth:`at` first."""
        ...


def rate(gain: float, time_s: float, min_time_s: float) -> float:
    """Gain per second, with the time floored at ``min_time_s`` (one camera period)."""
    return gain / max(time_s, min_time_s)


@dataclass(frozen=True)
class Information:
    """Entropy reduction, seed Eq. 3: value = per-cell entropy in bits."""

    name: str = "information"

    def cell_value(self, scenario):
        return entropy_bits

    def at(self, t: float, budget_s: float, rng: np.random.Generator):
        return self


@dataclass(frozen=True)
class Classification:
    """Reduction of the unclassified set U, seed Eq. 4: value = 1 on cells with
    ``non_weed < p < weed`` (the scenario's thresholds), else 0."""

    name: str = "classification"

    def cell_value(self, scenario):
        lo = float(logit(scenario.thresholds.non_weed))
        hi = float(logit(scenario.thresholds.weed))

        def unclassified(logodds):
            return ((logodds > lo) & (logodds < hi)).astype(np.float32)

        return unclassified

    def at(self, t: float, budget_s: float, rng: np.random.Generator):
        return self


@dataclass(frozen=True)
class TimeVarying:
    """Seed Alg. 1 line 3: classification with probability ``t / B``, else
    information, one draw from ``rng`` per call of :meth:`at`."""

    information: object = field(default_factory=Information)
    classification: object = field(default_factory=Classification)
    name: str = "time-varying"

    def at(self, t: float, budget_s: float, rng: np.random.Generator):
        frac = min(max(t / budget_s, 0.0), 1.0)
        return self.classification if rng.random() < frac else self.information

    def cell_value(self, scenario):
        raise TypeError("TimeVarying has no cell value of its own: call at(t, budget_s, rng) first")
