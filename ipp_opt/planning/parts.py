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
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ipp_opt.planning.objectives import Objective
from ipp_opt.trajectory.generator import TrajectoryGenerator

if TYPE_CHECKING:
    from ipp_opt.planning.acceptance import AcceptanceContext
    from ipp_opt.planning.cmaes import OptimiserResult
    from ipp_opt.planning.context import ReplanContext, Workspace
    from ipp_opt.planning.refine import RefineResult
    from ipp_opt.trajectory import BoundaryState, Trajectory

__all__ = [
    "AcceptanceRule",
    "CandidateLattice",
    "Objective",
    "Optimiser",
    "Refinement",
    "RepairSteps",
    "Retimer",
    "TerminalFactory",
    "TerminalValue",
    "Timing",
    "TrajectoryGenerator",
]


@runtime_checkable
class Optimiser(Protocol):
    """Moves the greedy viewpoints to lower the cost (:class:`~ipp_opt.planning.cmaes.CMAES`).

    Attributes
    ----------
    lattice : bool
        True: the planner hands :meth:`minimise` a ``decode`` that snaps candidates to
        sequences of lattice points (:class:`~ipp_opt.planning.lattice.LatticeDecoder`);
        False: ``decode`` is ``None``.
    """

    lattice: bool

    def free_mask(self, is_global: np.ndarray) -> np.ndarray:
        """(H,) bool: the viewpoints it moves, from ``is_global`` ((H,) bool)."""
        ...

    def minimise(
        self,
        cost: Callable[[np.ndarray], float],
        x0: np.ndarray,
        free: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        rng: np.random.Generator,
        decode: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> OptimiserResult:
        """Minimise ``cost`` over the ``free`` rows of ``x0``; the planner calls it
        positionally in this order.

        Parameters
        ----------
        cost : callable of (H, 3) viewpoints (m) -> float, lower is better (minus the
            utility, per second).
        x0 : (H, 3) m, the greedy viewpoints (the start point).
        free : (H,) bool, from :meth:`free_mask`.
        lower, upper : (3,) m, the box of every viewpoint.
        rng : the only source of randomness.
        decode : optional map of a sampled (H, 3) candidate to the one scored.

        Returns
        -------
        OptimiserResult with ``x`` ((H, 3) m), ``status`` (str) and ``improved``
        (bool: False when ``x0`` was kept); never worse than ``x0``.
        """
        ...


@runtime_checkable
class AcceptanceRule(Protocol):
    """Chooses the plan to fly among the flyable candidates
    (:mod:`ipp_opt.planning.acceptance`)."""

    def choose(self, context: AcceptanceContext, candidates: dict) -> tuple[str, dict]:
        """``(label, info)``: the label of the chosen candidate (``candidates`` maps a
        label to a scored :class:`~ipp_opt.planning.evaluation.Candidate`) and a dict of
        numbers for the replan record.  Fresh randomness only from ``context.rng``."""
        ...

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """More candidates to make flyable and offer to :meth:`choose`, ``{label: (H, 3)
        m waypoints}``, from the greedy and the optimised waypoints ((H, 3) m); called
        only when the optimiser's candidate differs from greedy's.  Usually ``{}``."""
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
