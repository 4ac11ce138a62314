"""Whether a scenario's missions can start: the checks a mission makes as it starts, run
without flying (``ipp-opt scenario`` runs them, so a file it accepts can start every
mission)."""

from __future__ import annotations

import numpy as np

from ipp_opt.planning.coverage import Lawnmower
from ipp_opt.planning.evaluation import HEADROOM
from ipp_opt.planning.flyable import safe_plan
from ipp_opt.scenario import Scenario
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap

__all__ = ["check_mission_start"]


def check_mission_start(scenario: Scenario) -> None:
    """Run, without flying, the checks a mission makes as it starts; raise the
    ``ValueError`` a mission would raise (prefixed with what failed), so that a
    scenario that passes can start every mission.

    Construction has already checked the start against the field, the zones, the
    altitude range and the dynamic limits. This adds, reusing the mission's own code:

    * the ground truth is drawn and the initial belief made (:meth:`Scenario.sample_truth`,
      :meth:`Scenario.belief`): e.g. a weed mask whose shape is not the field's grid;
    * the lawnmower — every ``ipp-opt mission``'s reference and every sweep's baseline —
      plans from the start (:class:`~ipp_opt.planning.coverage.Lawnmower`, as
      ``run_mission`` calls it), where it can fail: from a moving start, or on a polygon
      field or one with zones (lanes cut off, no lane inside); from rest on the plain
      rectangle it always can;
    * from a moving start, the planner's fallback exists: a brake to rest inside the
      field and the altitude range, outside the zones, within the limits
      (:func:`~ipp_opt.planning.flyable.safe_plan`, at the full limits and at the
      headroom replans use). Every planner formulation flies it when nothing better is
      flyable, so its first replan cannot fail; from rest its fallback (a hover) always
      exists.
    """
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {scenario!r}")
    try:
        scenario.sample_truth(np.random.default_rng(0))
    except ValueError as exc:
        raise ValueError(f"weeds: {exc}") from None
    grid = scenario.belief()
    start = scenario.start
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    moving = bool(np.any(start.velocity) or np.any(start.acceleration))
    if moving:
        for fraction in (1.0, HEADROOM):
            if safe_plan(scenario, ClosedFormMinSnap(), state, np.empty((0, 3)), fraction) is None:
                lim = scenario.limits
                raise ValueError(
                    f"start: the UAV at start.position {start.position.tolist()} moving at "
                    f"start.velocity {start.velocity.tolist()} m/s cannot be brought to rest "
                    f"inside the field, the altitude range and outside field.no_fly within "
                    f"limits.max_speed {lim.max_speed:g} m/s and limits.max_accel "
                    f"{lim.max_accel:g} m/s^2 (at {fraction:g} of them): every planner's "
                    "first replan would fail"
                )
    if moving or not scenario.field.is_rectangle:
        period = scenario.camera.period_s
        try:
            Lawnmower().plan(scenario, grid, state, 0.0, period, np.random.default_rng(0))
        except ValueError as exc:
            raise ValueError(
                f"the lawnmower (the reference of every mission and sweep) cannot start: {exc}"
            ) from None
