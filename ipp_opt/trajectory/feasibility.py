"""Dynamic feasibility: exact speed and acceleration (and jerk) maxima against the limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt.trajectory.limits import DYNAMICS_TOL, jerk_limit, limit_values
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = [
    "DYNAMICS_TOL",
    "DynamicsReport",
    "TrajectoryInfeasible",
    "check_dynamics",
    "meets_limits",
]


class TrajectoryInfeasible(ValueError):
    """No trajectory meeting the request could be produced (loudly, never silently).

    Raised for an infeasible or unsolved QP, limits still violated after the allowed
    refinements, time scaling that cannot meet the limits, or a failed TOPP-RA
    parametrisation. ``status`` holds the solver's status (OSQP's status string,
    toppra's return code, or a short reason).
    """

    def __init__(self, message: str, status: str = "infeasible") -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class DynamicsReport:
    """Result of :func:`check_dynamics`.

    Attributes
    ----------
    max_speed : float
        Exact maximum speed, m/s.
    t_max_speed : float
        Time where it occurs, s.
    max_accel : float
        Exact maximum acceleration norm, m/s².
    t_max_accel : float
        Time where it occurs, s.
    speed_limit, accel_limit : float
        The limits checked against, m/s and m/s².
    ok : bool
        Both maxima within ``limit * (1 + tol)``.
    tol : float
        Relative tolerance used.
    """

    max_speed: float
    t_max_speed: float
    max_accel: float
    t_max_accel: float
    speed_limit: float
    accel_limit: float
    ok: bool
    tol: float = DYNAMICS_TOL

    @property
    def speed_ratio(self) -> float:
        """``max_speed / speed_limit``."""
        return self.max_speed / self.speed_limit

    @property
    def accel_ratio(self) -> float:
        """``max_accel / accel_limit``."""
        return self.max_accel / self.accel_limit


def check_dynamics(trajectory: Trajectory, limits, tol: float = DYNAMICS_TOL) -> DynamicsReport:
    """Check a trajectory against Euclidean speed and acceleration limits, exactly.

    Parameters
    ----------
    trajectory : Trajectory
        The trajectory to check.
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
        E.g. :class:`~ipp_opt.trajectory.limits.DynamicLimits`.
    tol : float
        Relative tolerance (default :data:`DYNAMICS_TOL`), non-negative.

    Returns
    -------
    DynamicsReport
    """
    if not isinstance(trajectory, Trajectory):
        raise ValueError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    vmax, amax = limit_values(limits)
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be finite and non-negative, got {tol!r}")
    sp, st = trajectory.peak_speed()
    ap, at = trajectory.peak_accel()
    ok = bool(sp <= vmax * (1 + tol) and ap <= amax * (1 + tol))
    return DynamicsReport(
        max_speed=sp,
        t_max_speed=st,
        max_accel=ap,
        t_max_accel=at,
        speed_limit=vmax,
        accel_limit=amax,
        ok=ok,
        tol=tol,
    )


def meets_limits(trajectory: Trajectory, limits, tol: float = DYNAMICS_TOL) -> bool:
    """Whether ``trajectory`` passes :func:`check_dynamics` and, when ``limits`` has a
    jerk bound (:func:`~ipp_opt.trajectory.limits.jerk_limit`), its exact peak jerk is
    within ``max_jerk * (1 + tol)`` too."""
    if not check_dynamics(trajectory, limits, tol).ok:
        return False
    jerk = jerk_limit(limits)
    return jerk is None or trajectory.peak_jerk()[0] <= jerk * (1 + tol)


def box_excursion(trajectory: Trajectory, lower, upper) -> float:
    """Largest distance (m) by which ``trajectory`` leaves the axis-aligned box
    ``[lower, upper]`` ((3,) each, metres) on any axis; 0 when it stays inside.

    Exact: uses :meth:`Trajectory.extent` (segment extrema from the roots of
    dp/dτ), not samples.
    """
    lo, hi = trajectory.extent()
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    return float(max(np.max(lower - lo), np.max(hi - upper), 0.0))
