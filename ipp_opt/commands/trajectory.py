"""``ipp-opt trajectory``: a dynamically feasible trajectory through waypoints.

Reads ``x,y,z`` waypoints (metres), plans a minimum-snap trajectory from rest to
rest that meets the speed and acceleration limits, writes it sampled
(``t,x,y,z,vx,vy,vz,ax,ay,az``) and prints one JSON object on stdout.

Methods:

* ``closed-form`` — velocity-ramp segment times, closed-form minimum snap, times
  scaled until the exact maxima meet the limits;
* ``qp`` — velocity-ramp segment times (stretched by 1.25 while the QP is
  infeasible), OSQP minimum snap with the limits as constraints;
* ``toppra`` — the closed-form path, retimed time-optimally with TOPP-RA (the
  written trajectory is the retimed one; ``cost`` is the path polynomial's).
"""

from __future__ import annotations

import json
import math

METHODS = ("closed-form", "qp", "toppra")


def _positive(name: str, text: str) -> float:
    """Parse a positive finite number given on the command line (one-line errors)."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be positive and finite, got {text!r}")
    return value


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trajectory",
        help="plan a dynamically feasible trajectory through waypoints",
        description=__doc__.split("\n\n")[1],
    )
    p.add_argument("waypoints", metavar="WAYPOINTS.csv", help="CSV file with an x,y,z header (m)")
    p.add_argument("--vmax", default="3", help="speed limit, m/s (default 3)")
    p.add_argument("--amax", default="1.5", help="acceleration limit, m/s² (default 1.5)")
    p.add_argument("--method", choices=METHODS, default="closed-form", help="trajectory method")
    p.add_argument("--rate", default="50", help="output sample rate, Hz (default 50)")
    p.add_argument("--out", required=True, metavar="TRAJ.csv", help="output CSV file")
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt.trajectory import (
        ClosedFormMinSnap,
        DynamicLimits,
        QPMinSnap,
        TimeOptimal,
        check_dynamics,
        read_waypoints_csv,
        scale_to_limits,
        stretch_until_feasible,
        velocity_ramp_times,
        write_trajectory_csv,
    )

    limits = DynamicLimits(_positive("--vmax", args.vmax), _positive("--amax", args.amax))
    rate = _positive("--rate", args.rate)
    waypoints = read_waypoints_csv(args.waypoints)
    if waypoints.shape[0] < 2:
        raise ValueError(f"{args.waypoints}: need at least 2 waypoints, got {waypoints.shape[0]}")
    times = velocity_ramp_times(waypoints, limits)  # rejects consecutive duplicates
    if args.method == "qp":
        sol = stretch_until_feasible(QPMinSnap(limits), waypoints, times)
    else:
        sol = scale_to_limits(ClosedFormMinSnap(), waypoints, times, limits)
    timing = TimeOptimal(limits).retime(sol.trajectory)
    traj, status, solve_ms = sol.trajectory, sol.status, sol.solve_ms
    if args.method == "toppra":
        traj, status = timing.trajectory, timing.return_code
        solve_ms += timing.solve_ms
    report = check_dynamics(traj, limits)
    if not report.ok:  # every method guarantees this; never write an infeasible file
        raise ValueError(
            f"internal check failed: max speed {report.max_speed:.6g} m/s, "
            f"max accel {report.max_accel:.6g} m/s² exceed the limits"
        )
    write_trajectory_csv(args.out, traj, rate)
    summary = {
        "method": args.method,
        "status": status,
        "duration_s": traj.duration,
        "toppra_min_duration_s": timing.min_duration,
        "max_speed": report.max_speed,
        "max_accel": report.max_accel,
        "cost": sol.cost,
        "time_scale": sol.trajectory.duration / float(times.sum()),
        "solve_ms": solve_ms,
        "n_waypoints": int(waypoints.shape[0]),
        "vmax": limits.max_speed,
        "amax": limits.max_accel,
        "out": str(args.out),
    }
    print(json.dumps(summary))
    return 0
