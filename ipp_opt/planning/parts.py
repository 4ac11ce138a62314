"""The interfaces of the parts a :class:`~ipp_opt.planning.planner.Formulation` holds.

Each protocol is the smallest interface the planner (and the steps it calls:
viewpoint selection, the evaluator, :func:`~ipp_opt.planning.flyable.make_flyable`)
actually uses; nothing else is probed.  All are ``runtime_checkable``, so
``isinstance(part, Optimiser)`` tells whether a part has the methods and attributes
(not whether their signatures match: tests/test_parts.py checks those too).

Units: positions in metres (``(H, 3)`` arrays of viewpoints, ``x, y, z``), times in
seconds, utilities in the objective's value units per second.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ipp_opt.planning.objectives import Objective
from ipp_opt.trajectory.generator import TrajectoryGenerator

if TYPE_CHECKING:
    from ipp_opt.planning.context import ReplanContext, Workspace
    from ipp_opt.planning.refine import RefineResult
    from ipp_opt.trajectory import BoundaryState, Trajectory

__all__ = [
    "AcceptanceRule",
    "CandidateLattice",
    "Continuation",
    "DominanceChecks",
    "Flight",
    "FurtherCandidates",
    "Objective",
    "OptimisationProblem",
    "Optimiser",
    "OptimiserResult",
    "Refinement",
    "RepairSteps",
    "Retimer",
    "RolloutCall",
    "TerminalFactory",
    "TerminalValue",
    "Timing",
    "TimingGate",
    "TrajectoryGenerator",
    "Verdict",
]


@dataclass(frozen=True, eq=False)
class OptimiserResult:
    """What :meth:`Optimiser.minimise` returns: ``x`` (H, 3) best viewpoints, ``cost`` its
    fitness, ``evaluations``, ``iterations``, ``status`` (pycma's stop reasons, or why
    nothing ran), ``improved`` (False when the start point was kept)."""

    x: np.ndarray
    cost: float
    evaluations: int
    iterations: int
    status: str
    improved: bool


@dataclass(frozen=True, eq=False)
class Flight:
    """A candidate as a :class:`Verdict`'s ``draw`` sees it: its image ``poses``
    ((K, 3) m) at ``shots`` ((K,) s) within the budget, its ``flown`` seconds, its ``end``
    ((3,) m) and the seconds ``left`` after it."""

    poses: np.ndarray
    shots: np.ndarray
    flown: float
    end: np.ndarray
    left: float


@runtime_checkable
class RolloutCall(Protocol):
    """One :meth:`~ipp_opt.planning.acceptance.Rollout.choose` call's rollouts as a
    :class:`Verdict` and :class:`DominanceChecks` see them
    (:class:`~ipp_opt.planning.acceptance.Rollouts`).

    Attributes
    ----------
    context : ReplanContext
        The (value- and lookahead-adjusted) replan context.
    continuation : Continuation
        The rule's continuation.
    curves : dict
        ``{label: [(times, values) per draw]}``, the value curves traced so far.
    """

    context: ReplanContext
    continuation: Continuation
    curves: dict

    def totals(self, label: str) -> np.ndarray:
        """(draws,) the candidate's gain plus its continuation's, per draw."""
        ...

    def own_margin(self, label: str, confidence=None) -> float:
        """The margin over greedy's curve at the candidate's own image times."""
        ...


@dataclass(frozen=True, eq=False)
class OptimisationProblem:
    """What an :class:`Optimiser` minimises: one replan's viewpoint problem.

    Attributes
    ----------
    cost : callable of (H, 3) viewpoints (m) -> float, lower is better (minus the
        utility, per second).
    x0 : (H, 3) m, the greedy viewpoints (the start point; read as float).
    free : (H,) bool, the viewpoints that may move (from :meth:`Optimiser.free_mask`).
    lower, upper : (3,) m (or (H, 3)), the box of every viewpoint.
    rng : numpy.random.Generator, the only source of randomness (the replan's
        ``"optimiser"`` stream, :mod:`ipp_opt.planning.streams`: however much the
        optimiser draws, the other parts' draws are the same).
    decode : optional map of a sampled (H, 3) candidate to the one scored (e.g. snapped
        to sequences of lattice points); ``None``: candidates are scored as sampled.
    """

    cost: Callable[[np.ndarray], float]
    x0: np.ndarray
    free: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    rng: np.random.Generator
    decode: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self):
        x0 = np.asarray(self.x0, dtype=float)
        if x0.ndim != 2 or x0.shape[1] != 3 or x0.shape[0] < 1:
            raise ValueError(f"problem.x0 must be (H, 3) viewpoints (m), got shape {x0.shape}")
        free = np.asarray(self.free)
        if free.shape != (x0.shape[0],) or free.dtype != bool:
            raise ValueError(
                f"problem.free must be ({x0.shape[0]},) bool, got {free.dtype} {free.shape}"
            )
        for name in ("lower", "upper"):
            bound = np.asarray(getattr(self, name), dtype=float)
            if bound.shape not in ((3,), x0.shape):
                raise ValueError(f"problem.{name} must be (3,) m, got shape {bound.shape}")
            object.__setattr__(self, name, bound)
        if not isinstance(self.rng, np.random.Generator):
            raise ValueError(f"problem.rng must be a numpy.random.Generator, got {self.rng!r}")
        if not callable(self.cost) or not (self.decode is None or callable(self.decode)):
            raise ValueError("problem.cost (and problem.decode, if given) must be callable")
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "free", free)


@runtime_checkable
class Optimiser(Protocol):
    """Moves the greedy viewpoints to lower the cost (:class:`~ipp_opt.planning.cmaes.CMAES`).

    Attributes
    ----------
    lattice : bool
        True: the planner's :class:`OptimisationProblem` has a ``decode`` that snaps
        candidates to sequences of lattice points
        (:class:`~ipp_opt.planning.lattice.LatticeDecoder`); False: ``decode`` is ``None``.
    """

    lattice: bool

    def free_mask(self, is_global: np.ndarray) -> np.ndarray:
        """(H,) bool: the viewpoints it moves, from ``is_global`` ((H,) bool)."""
        ...

    def minimise(self, problem: OptimisationProblem) -> OptimiserResult:
        """Minimise ``problem.cost`` over the ``problem.free`` rows of ``problem.x0``
        (an :class:`OptimisationProblem`), drawing randomness only from ``problem.rng``.

        Returns
        -------
        OptimiserResult with ``x`` ((H, 3) m), ``status`` (str) and ``improved``
        (bool: False when ``x0`` was kept); never worse than ``x0``.
        """
        ...


@runtime_checkable
class OptimiserGate(Protocol):
    """Decides, before the optimiser runs, which optimiser this replan gets
    (:mod:`ipp_opt.planning.saturation`); without one the formulation's always runs."""

    def select(self, context: ReplanContext, greedy, optimiser) -> tuple[object, dict]:
        """``(the optimiser to run or None, numbers for the replan record)`` from the
        replan's context, greedy's scored :class:`~ipp_opt.planning.evaluation.Candidate`
        and the formulation's ``optimiser`` (or None)."""
        ...


@runtime_checkable
class TimingGate(OptimiserGate, Protocol):
    """A gate that also picks the segment timings of a replan
    (:class:`~ipp_opt.planning.saturation.PaceGate` with ``open_timing``).  One that may
    pick more than one says so with a true ``several_timings`` attribute: the formulation
    then refuses acceptance rules that compare the optimised plans with one greedy plan
    (:data:`~ipp_opt.planning.planner.SEVERAL_TIMINGS_RULES`)."""

    def select_timed(self, context: ReplanContext, greedy, optimiser, timing):
        """``(the optimiser to run or None, timings, numbers for the replan record)``:
        :meth:`select`'s choice and, decided with it, the replan's timing parts (a
        non-empty tuple; ``None`` in it: the velocity ramp, uniformly scaled) for the
        formulation's own ``timing``: the candidates are scored with the first, and the
        greedy and optimised paths made flyable with each."""
        ...


@runtime_checkable
class AcceptanceRule(Protocol):
    """Chooses the plan to fly among the flyable candidates
    (:mod:`ipp_opt.planning.acceptance`)."""

    def choose(self, context: ReplanContext, candidates: dict) -> tuple[str, dict]:
        """``(label, info)``: the label of the chosen candidate (``candidates`` maps a
        label to a scored :class:`~ipp_opt.planning.evaluation.Candidate`) and a dict of
        numbers for the replan record.  Fresh randomness only from a named stream of the
        replan's ``context.rng``: ``acceptance_rng(context)`` (its ``"acceptance"``
        stream, :mod:`ipp_opt.planning.acceptance`) or
        ``ipp_opt.planning.streams.part_rng(context.rng, name)``."""
        ...

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """More candidates to make flyable and offer to :meth:`choose`, ``{label: (H, 3)
        m waypoints}``, from the greedy and the optimised waypoints ((H, 3) m); called
        only when the optimiser's candidate differs from greedy's.  Usually ``{}``."""
        ...


@runtime_checkable
class Continuation(Protocol):
    """What a :class:`~ipp_opt.planning.acceptance.Rollout` values the rest of the budget
    with (:class:`~ipp_opt.planning.continuations.HopsContinuation`,
    :class:`~ipp_opt.planning.continuations.PlanContinuation`)."""

    def value(self, context: ReplanContext, logodds, position, time_s, rng) -> float:
        """The value (the objective's units) it collects in ``time_s`` seconds from
        ``position`` ((3,) m) on the belief ``logodds`` ((ny, nx)), observations sampled
        with ``rng``."""
        ...


@runtime_checkable
class Verdict(Protocol):
    """How a :class:`~ipp_opt.planning.acceptance.Rollout` decides from its rollouts
    (:class:`~ipp_opt.planning.acceptance.BestTotal`,
    :class:`~ipp_opt.planning.acceptance.Dominance`).

    Attributes
    ----------
    confidence : float or None
        The one-sided Student-t level of its paired test (needs ``draws >= 2``), or None.
    """

    confidence: float | None

    def draw(self, roll: RolloutCall, label: str, sim, rng, flight: Flight) -> float:
        """One draw's total of candidate ``label`` (its gain on ``sim``, the draw's
        sampled-gain simulation, plus ``roll.continuation``'s with ``rng``); may record
        its value curve in ``roll.curves``."""
        ...

    def choose(self, roll: RolloutCall, candidates: dict, skip_behind: bool = True):
        """``(label, info)`` from ``roll.totals(label)`` (and ``roll.curves``)."""
        ...


@runtime_checkable
class DominanceChecks(Protocol):
    """Where a :class:`~ipp_opt.planning.acceptance.Dominance` verdict compares the value
    curves (:class:`~ipp_opt.planning.acceptance.PlanEnds`,
    :class:`~ipp_opt.planning.acceptance.EveryImage`)."""

    def draw(self, roll: RolloutCall, label: str, sim, rng, flight: Flight) -> float:
        """As :meth:`Verdict.draw`, recording the curve these checks compare."""
        ...

    def margin(self, pair: dict, remaining_s: float, confidence) -> float:
        """The smallest margin of ``pair["optimised"]``'s curves over ``pair["greedy"]``'s
        (one ``(times, values)`` per draw each); non-negative: it dominates."""
        ...

    def early_margin(self, roll: RolloutCall, label: str, confidence) -> float | None:
        """An upper bound of the margin from the candidate's own images alone (a
        negative one decides without its continuation), or None (no shortcut)."""
        ...


@runtime_checkable
class FurtherCandidates(Protocol):
    """A :class:`~ipp_opt.planning.acceptance.Rollout`'s further candidates
    (:class:`~ipp_opt.planning.acceptance.Shrink`)."""

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """``{label: (H, 3) m waypoints}`` to try, in order, after the optimised plan."""
        ...


@runtime_checkable
class Timing(Protocol):
    """Segment timing of the flown plan (:class:`~ipp_opt.planning.flyable.NLPTiming`)."""

    def time_shape(
        self,
        scenario,
        generator: TrajectoryGenerator,
        state: BoundaryState,
        waypoints: np.ndarray,
        limit_fraction: float,
        limits=None,
        workspace: Workspace | None = None,
    ) -> np.ndarray | None:
        """(S,) ratios of its segment times to the velocity-ramp times for the path from
        ``state`` through ``waypoints`` ((H, 3) m), mean 1, or ``None`` (uniform timing);
        the evaluator times candidates with it.  ``limit_fraction``: of the limits, in
        (0, 1]; ``limits``: the mission's dynamic limits (``None``: the scenario's);
        ``workspace``: the mission's caches (``None``: keep nothing)."""
        ...

    def allocate(
        self,
        limits,
        generator: TrajectoryGenerator,
        pts: np.ndarray,
        state,
        workspace: Workspace | None = None,
    ):
        """Segment times for the path ``pts`` ((N, 3) m, from ``state``) under ``limits``
        (``max_speed`` m/s, ``max_accel`` m/s²): a result with ``solution.trajectory``
        and ``status``; may raise ``ValueError``.  ``workspace``: the mission's caches
        (``None``: keep nothing); the part itself holds none."""
        ...


@runtime_checkable
class Refinement(Protocol):
    """Gradient refinement after the optimiser (:mod:`ipp_opt.planning.refine`)."""

    def refines(self, objective: Objective) -> bool:
        """Whether it refines any replan scored with ``objective`` (the formulation is
        refused at construction otherwise); it may still skip some replans, e.g. a
        time-varying objective's classification draws."""
        ...

    def refine(
        self,
        context: ReplanContext,
        waypoints: np.ndarray,
        true_utility: Callable[[np.ndarray], float],
    ) -> RefineResult:
        """Refined ``waypoints`` ((H, 3) m, the optimiser's) in the replan ``context``,
        judged by ``true_utility`` (the evaluator's utility of (H, 3) viewpoints), and its
        report; the planner flies them only if ``accepted``."""
        ...


@runtime_checkable
class TerminalValue(Protocol):
    """What the map a candidate leaves is worth to the next step
    (:mod:`ipp_opt.planning.terminal`)."""

    def value(self, ev, logodds: np.ndarray, end: np.ndarray) -> tuple[float, float]:
        """``(gain, seconds)`` of the next step from ``end`` ((3,) m) on the belief
        ``logodds`` ((ny, nx)), valued by the evaluator ``ev``'s cell value."""
        ...


@runtime_checkable
class CandidateLattice(Protocol):
    """A :attr:`Formulation.lattice`: the candidate viewpoints greedy selection picks
    from (:class:`~ipp_opt.planning.lattice.Lattice`,
    :class:`~ipp_opt.planning.lattice.FootprintLattice`)."""

    def points(self, field, camera) -> np.ndarray:
        """(M, 3) viewpoints (m: x, y, altitude) over ``field`` (a
        :class:`~ipp_opt.field.FieldSpec`) for ``camera``
        (:class:`~ipp_opt.sensor.Camera`), level by level, clear of its boundary and
        no-fly zones."""
        ...


@runtime_checkable
class TerminalFactory(Protocol):
    """A :attr:`Formulation.terminal`: called once a replan with the admissible lattice
    points."""

    def __call__(self, points: np.ndarray) -> TerminalValue:
        """The terminal value over ``points`` ((M, 3) m)."""
        ...


@runtime_checkable
class Retimer(Protocol):
    """The time-optimal report on the flown plan
    (:class:`~ipp_opt.planning.planner.ToppraCheck`)."""

    def retime(self, trajectory: Trajectory, limits):
        """A result with ``return_code``, ``min_duration`` (s) and ``gap``; raises
        ``ValueError`` when it cannot retime (the planner records the failure)."""
        ...


@runtime_checkable
class RepairSteps(Protocol):
    """The flyable-plan repairs and their order (:class:`~ipp_opt.planning.flyable.Repairs`).

    Attributes
    ----------
    steps : tuple of str
        Any of ``"scale"``, ``"stretch"``, ``"densify"``, ``"qp"``, in order.
    """

    steps: tuple

    @property
    def rounds(self) -> int:
        """Midpoint-insertion rounds allowed (0 without ``"densify"``)."""
        ...
