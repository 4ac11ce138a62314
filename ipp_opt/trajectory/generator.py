"""The trajectory-generator protocol: what the planner and the timing functions ask
of a generator, stated once instead of probed with ``getattr``.

A generator turns waypoints and segment times into a :class:`Solution` (a
:class:`~ipp_opt.trajectory.polynomial.Trajectory` and its cost).  Besides
``solve`` it says

- ``ends_at_rest`` — whether its trajectories stop at the last waypoint (a mission
  that flies whole plans then replans from rest, where plans may use the full limits);
- ``time_homogeneous`` — whether, from a start at rest, the solution for times
  ``λ T`` is the solution for ``T`` slowed down, ``p(t / λ)`` (true for unconstrained
  minimum-derivative problems; then one solve gives the exact time scale);
- ``constrained(limits, geometric=())`` — its counterpart that enforces speed and
  acceleration limits itself and keeps the geometric constraints (field boundary,
  no-fly zones) by convex corridors: the OSQP QP for the minimum-snap generators,
  the planner's repair when timing and routing alone cannot make a path flyable.

:class:`~ipp_opt.trajectory.minsnap.ClosedFormMinSnap` and
:class:`~ipp_opt.trajectory.qp.QPMinSnap` implement it; docs/formulations.md says how
to write another.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from ipp_opt.trajectory.problem import BoundaryState, Solution


@runtime_checkable
class TrajectoryGenerator(Protocol):
    """See the module docstring."""

    @property
    def ends_at_rest(self) -> bool: ...

    @property
    def time_homogeneous(self) -> bool: ...

    def solve(self, waypoints, segment_times, start: BoundaryState | None = None) -> Solution:
        """Trajectory through ``waypoints`` ((N, 3) m) with ``segment_times`` ((N-1,) s)
        from ``start``; raises on failure (never returns an infeasible solution as
        feasible)."""
        ...

    def constrained(self, limits, geometric=()) -> TrajectoryGenerator:
        """The generator with the same cost and structure that enforces ``limits``
        (``max_speed`` m/s, ``max_accel`` m/s²) and the ``geometric`` constraints
        (:mod:`ipp_opt.constraints`: region, no-fly zones; each gives ``halfplanes(a, b)``
        of a convex corridor around the straight segment ``a`` → ``b``) itself."""
        ...
