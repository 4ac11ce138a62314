"""What one replan knows, and the mission's workspace of caches.

:class:`ReplanContext` is built once per replan by
:meth:`~ipp_opt.planning.planner.Formulation.plan` and handed, the same object, to every
step that needs the replan's values: the evaluator
(:class:`~ipp_opt.planning.evaluation.PathEvaluator` reads them from it, it keeps no
copies), the acceptance rule and the refinement.  It is frozen: a step that needs other
values (a rollout's shorter budget) makes its own with ``dataclasses.replace``.

:class:`Workspace` holds one mission's mutable caches (the segment-timing NLP's
allocators, its last answer; the compiled NLPs themselves are the same for every mission
and kept per thread, :func:`ipp_opt.trajectory.time_allocation.compiled_model`).  The
mission (:class:`~ipp_opt.planning.online.OnlinePlanner`) makes one and passes it into
every replan; formulation parts hold none, so one formulation object can fly two
missions at once.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass

import numpy as np

__all__ = ["ReplanContext", "Workspace"]


class Workspace:
    """One mission's mutable caches: ``get(key, build)`` returns the entry under
    ``key``, building it with ``build()`` the first time.  Entries must be pure caches
    (a result is the same with or without them).  Not shared between missions (nor
    threads): a mission makes one; ``Workspace()`` is an empty one."""

    def __init__(self) -> None:
        self._entries: dict = {}

    def get(self, key: Hashable, build: Callable[[], object]):
        """The entry under ``key`` (built by ``build()`` when absent)."""
        try:
            return self._entries[key]
        except KeyError:
            entry = self._entries[key] = build()
            return entry

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Workspace({len(self._entries)} entries)"


@dataclass(frozen=True, eq=False)
class ReplanContext:
    """What one replan knows (built once per replan; read by the evaluator, the
    acceptance rule and the refinement).

    Attributes
    ----------
    scenario : Scenario — field, limits, camera, budget.
    grid : OccupancyGrid — the belief (log-odds) the replan plans on.
    state : BoundaryState — the UAV's position (m), velocity, acceleration now.
    t : s — mission time of the replan.
    first_image_s : s — time from now to the camera's next image.
    rng : numpy.random.Generator — the replan's generator (in a mission, this replan's
        child of the plan stream).  The planner draws nothing from it directly: each part
        draws from its own named stream of it,
        ``ipp_opt.planning.streams.part_rng(rng, name)`` (``"gain"``, ``"optimiser"``,
        ``"acceptance"``; a part of your own takes a name of its own).
    objective_rng : numpy.random.Generator or None — the objective's draws (which
        objective a time-varying one picks; :meth:`Formulation.plan` always sets it:
        the mission's per-replan objective generator, else ``rng``'s ``"objective"``
        stream); ``None``: ``rng`` (:attr:`draws`).
    constraints : tuple — the mission's constraint list (default: the scenario's own,
        :attr:`Scenario.constraints`).
    lattice : (M, 3) m — the candidate viewpoints the constraints admit, or None.
    objective : the objective scoring this replan (after ``Objective.at``), or None.
    cell_value : callable log-odds -> per-cell value of the scoring objective (default:
        ``objective.cell_value(scenario)``, computed once here; a ``dataclasses.replace``
        of ``objective`` passes ``cell_value=None`` to derive it again, while a rule that
        measures in another objective replaces ``cell_value`` alone).
    generator : trajectory generator of the planner (``solve(waypoints, times, start)``).
    horizon : viewpoints per plan; n_intermediate : intermediates before each global one.
    limit_fraction : in (0, 1] — plans are timed to this fraction of the limits.
    remaining_s : s — budget left (default ``scenario.budget_s - t``).
    period_s : s — camera period (default ``scenario.camera.period_s``).
    workspace : Workspace — the mission's caches (default: a fresh, empty one).
    lattice_regular : bool or None — True: ``lattice`` is its lattice part's grid with
        nothing dropped or added (a rectangle without zones); False: points were dropped
        (off a polygon, in a zone's clearance, outside the constraints) or added
        (:func:`~ipp_opt.planning.lattice.fill_unseen`); None: not known (a lattice part
        without a ``grid``, or no lattice).
    """

    scenario: object
    grid: object
    state: object
    t: float
    first_image_s: float
    rng: np.random.Generator | None = None
    objective_rng: np.random.Generator | None = None
    constraints: tuple | None = None
    lattice: np.ndarray | None = None
    objective: object | None = None
    cell_value: object | None = None
    generator: object | None = None
    horizon: int = 7
    n_intermediate: int = 1
    limit_fraction: float = 1.0
    remaining_s: float | None = None
    period_s: float | None = None
    workspace: Workspace | None = None
    lattice_regular: bool | None = None

    def __post_init__(self):
        sc = self.scenario
        remaining = sc.budget_s - self.t if self.remaining_s is None else self.remaining_s
        fill = {
            "t": float(self.t),
            "first_image_s": float(self.first_image_s),
            "constraints": sc.constraints if self.constraints is None else tuple(self.constraints),
            "limit_fraction": float(self.limit_fraction),
            "remaining_s": float(remaining),
            "period_s": float(sc.camera.period_s if self.period_s is None else self.period_s),
            "workspace": Workspace() if self.workspace is None else self.workspace,
        }
        if self.cell_value is None and self.objective is not None:
            fill["cell_value"] = self.objective.cell_value(sc)
        if not 0.0 < fill["limit_fraction"] <= 1.0:
            raise ValueError(f"limit_fraction must be in (0, 1], got {self.limit_fraction!r}")
        if not fill["period_s"] > 0.0:
            raise ValueError(f"period_s must be positive, got {self.period_s!r}")
        for name, value in fill.items():
            object.__setattr__(self, name, value)

    @property
    def draws(self) -> np.random.Generator | None:
        """The objective's generator: ``objective_rng``, or ``rng`` without one."""
        return self.rng if self.objective_rng is None else self.objective_rng

    @property
    def ev(self) -> ReplanContext:
        """The context itself, for acceptance rules written against the evaluator
        (``context.ev.image_times``, ``context.ev.first_image_s``): the camera's clock is
        the context's, one definition for every step."""
        return self

    def image_times(self, duration: float) -> np.ndarray:
        """(K,) seconds after the plan starts at which the camera fires within
        ``duration`` seconds: ``first_image_s``, then every ``period_s``."""
        if duration < self.first_image_s:
            return np.empty(0)
        return self.first_image_s + self.period_s * np.arange(
            int(np.floor((duration - self.first_image_s) / self.period_s + 1e-9)) + 1
        )
