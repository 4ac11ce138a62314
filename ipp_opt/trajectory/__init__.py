"""Dynamically feasible trajectories: minimum-snap polynomials (closed form and OSQP with
limit rows), time allocation (velocity ramp, and an IPOPT NLP on a CasADi model), TOPP-RA
retiming and feasibility checks.

See ``docs/trajectories.md`` for the formulation.
"""

from ipp_opt.trajectory.feasibility import (
    DYNAMICS_TOL,
    DynamicsReport,
    TrajectoryInfeasible,
    box_excursion,
    check_dynamics,
    meets_limits,
)
from ipp_opt.trajectory.generator import TrajectoryGenerator
from ipp_opt.trajectory.io import read_waypoints_csv, write_trajectory_csv
from ipp_opt.trajectory.limits import (
    BasisRows,
    DynamicLimits,
    NormPolytope,
    jerk_limit,
    limit_values,
)
from ipp_opt.trajectory.minsnap import BoundaryState, ClosedFormMinSnap, QPMinSnap, Solution
from ipp_opt.trajectory.polynomial import Trajectory, concatenate
from ipp_opt.trajectory.time_allocation import AllocationResult, TimeAllocator
from ipp_opt.trajectory.timing import (
    TimeOptimal,
    TimingResult,
    scale_to_limits,
    stretch_until_feasible,
    trapezoid_times,
    velocity_ramp_times,
)

__all__ = [
    "AllocationResult",
    "DYNAMICS_TOL",
    "BasisRows",
    "BoundaryState",
    "ClosedFormMinSnap",
    "DynamicLimits",
    "DynamicsReport",
    "NormPolytope",
    "QPMinSnap",
    "Solution",
    "TimeAllocator",
    "TimeOptimal",
    "TimingResult",
    "Trajectory",
    "TrajectoryGenerator",
    "TrajectoryInfeasible",
    "box_excursion",
    "check_dynamics",
    "concatenate",
    "jerk_limit",
    "limit_values",
    "meets_limits",
    "read_waypoints_csv",
    "scale_to_limits",
    "stretch_until_feasible",
    "trapezoid_times",
    "velocity_ramp_times",
    "write_trajectory_csv",
]
