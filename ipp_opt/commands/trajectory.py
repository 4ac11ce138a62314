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

Every number is checked against the ranges in :data:`RANGES` and every size (waypoints,
output rows) against its limit before any work starts; docs/cli.md lists them. For
``closed-form`` and ``qp`` the TOPP-RA minimum duration is a report: if it cannot be
computed, ``toppra_min_duration_s`` is ``null`` and ``toppra_error`` says why.

A trajectory that leaves the altitude range between waypoints (minimum snap overshoots)
is an error (exit 2, nothing written) unless ``--allow-infeasible`` is given; then it is
written with a warning. ``--out`` follows symbolic links and writes through a device, a
FIFO or ``/dev/stdout`` (see :mod:`ipp_opt._files`).
"""

from __future__ import annotations

import json
import math
import os
import sys

METHODS = ("closed-form", "qp", "toppra")

RANGES = {
    "--vmax": (1e-2, 1e3, "m/s"),
    "--amax": (1e-2, 1e3, "m/s²"),
    "--rate": (1e-3, 1e3, "Hz"),
    "--min-altitude": (0.0, 1e4, "m"),
    "--max-altitude": (1e-3, 1e4, "m"),
}
"""Accepted closed ranges of the numeric options (low, high, unit): wide for a UAV, and
narrow enough that time scaling and TOPP-RA stay well inside floating point (outside
them, e.g. ``--vmax 1e200`` overflowed and ``--vmax 1e-300`` gave NaN coefficients)."""

MAX_HORIZONTAL = 1e5
"""Largest ``|x|`` and ``|y|`` of a waypoint, m (100 km: beyond it a flat field frame
makes no sense, and flight times and file sizes run away)."""

DEFAULT_MAX_ALTITUDE = 120.0
"""Default ``--max-altitude``, m: the usual legal ceiling for small UAVs (EU open
category, FAA part 107: 120 m / 400 ft). Raise it with the option."""

ALTITUDE_TOL = 1e-6
"""m: how far the trajectory may pass the altitude range before it is refused (rounding
of the polynomial's extremes, e.g. 10.000000000001 m at a waypoint at the ceiling)."""

MAX_WAYPOINTS = {"closed-form": 10_000, "qp": 100, "toppra": 1_000}
"""Most waypoints per method: the closed form is banded (10,000 in ≈0.2 s); OSQP's solve
grows faster than linearly (100 in ≈4 s, 200 in ≈70 s); TOPP-RA's grid grows with the
segments (1,000 in ≈5 s, ≈1 GB; the report of a longer closed-form path is ``null``)."""


def _number(name: str, text: str) -> float:
    """Parse a number given on the command line and check it against :data:`RANGES`."""
    lo, hi, unit = RANGES[name]
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {text!r}") from None
    if not lo <= value <= hi:  # also NaN
        raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}] {unit}, got {text!r}")
    return value


def _range_help(name: str) -> str:
    lo, hi, unit = RANGES[name]
    return f"{lo:g} to {hi:g} {unit}"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trajectory",
        help="plan a dynamically feasible trajectory through waypoints",
        description=__doc__.split("\n\n")[1]
        + f" At most {MAX_WAYPOINTS['closed-form']:,} waypoints (qp {MAX_WAYPOINTS['qp']:,}, "
        f"toppra {MAX_WAYPOINTS['toppra']:,}), |x|, |y| <= {MAX_HORIZONTAL:g} m, z within "
        "the altitude range; at most 2,000,000 output rows (duration x rate). See docs/cli.md.",
    )
    p.add_argument(
        "waypoints",
        metavar="WAYPOINTS.csv",
        help="UTF-8 CSV file with an x,y,z header (m, z up from the ground)",
    )
    p.add_argument(
        "--vmax", default="3", help=f"speed limit, {_range_help('--vmax')} (default 3 m/s)"
    )
    p.add_argument(
        "--amax",
        default="1.5",
        help=f"acceleration limit, {_range_help('--amax')} (default 1.5 m/s²)",
    )
    p.add_argument("--method", choices=METHODS, default="closed-form", help="trajectory method")
    p.add_argument(
        "--rate", default="50", help=f"output sample rate, {_range_help('--rate')} (default 50 Hz)"
    )
    p.add_argument(
        "--min-altitude",
        default="0",
        help=f"lowest waypoint z, {_range_help('--min-altitude')} (default 0: the ground)",
    )
    p.add_argument(
        "--max-altitude",
        default=f"{DEFAULT_MAX_ALTITUDE:g}",
        help=f"highest waypoint z, {_range_help('--max-altitude')} "
        f"(default {DEFAULT_MAX_ALTITUDE:g} m)",
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="write a trajectory that leaves the altitude range between waypoints (a "
        "warning instead of the error, exit 0)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="TRAJ.csv",
        help="output CSV file (not the input); a symbolic link is followed, a device or "
        "FIFO (/dev/stdout) is written through",
    )
    p.set_defaults(func=run)


def check_waypoints(waypoints, source: str, min_altitude: float, max_altitude: float) -> None:
    """Refuse waypoints outside ``|x|, |y| <= MAX_HORIZONTAL`` or the altitude range.

    Parameters
    ----------
    waypoints : (N, 3) array, m
    source : str
        The file, for the message.
    min_altitude, max_altitude : float, m
    """
    for axis, name in ((0, "x"), (1, "y")):
        bad = abs(waypoints[:, axis]) > MAX_HORIZONTAL
        if bad.any():
            i = int(bad.argmax())
            raise ValueError(
                f"{source}: waypoint {i} has {name} = {waypoints[i, axis]:g} m, outside "
                f"[-{MAX_HORIZONTAL:g}, {MAX_HORIZONTAL:g}] m"
            )
    z = waypoints[:, 2]
    for bad, option, bound in (
        (z < min_altitude, "--min-altitude", min_altitude),
        (z > max_altitude, "--max-altitude", max_altitude),
    ):
        if bad.any():
            i = int(bad.argmax())
            where = "below the ground" if z[i] < 0 else f"beyond {option} {bound:g} m"
            raise ValueError(f"{source}: waypoint {i} has z = {z[i]:g} m, {where}")


def altitude_excursion(min_z: float, max_z: float, zlo: float, zhi: float) -> str:
    """How a trajectory with extremes ``min_z``, ``max_z`` (m) leaves the range
    [``zlo``, ``zhi``] by more than :data:`ALTITUDE_TOL` (minimum snap overshoots between
    waypoints), as one phrase naming the option and the value; ``""`` when it stays in."""
    parts = []
    if min_z < zlo - ALTITUDE_TOL:
        parts.append(f"dips to z = {min_z:.6g} m, below --min-altitude {zlo:g} m")
    if max_z > zhi + ALTITUDE_TOL:
        parts.append(f"rises to z = {max_z:.6g} m, above --max-altitude {zhi:g} m")
    return f"the trajectory {' and '.join(parts)}, between waypoints" if parts else ""


def _same_file(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def run(args) -> int:
    # numbers and paths first: a bad option fails before the heavy imports
    vmax, amax = _number("--vmax", args.vmax), _number("--amax", args.amax)
    rate = _number("--rate", args.rate)
    zlo, zhi = (
        _number("--min-altitude", args.min_altitude),
        _number("--max-altitude", args.max_altitude),
    )
    if zlo >= zhi:
        raise ValueError(
            f"--min-altitude must be below --max-altitude, got {args.min_altitude!r} >= "
            f"{args.max_altitude!r}"
        )
    from ipp_opt._files import check_output_path

    out = check_output_path(args.out, "--out")
    if _same_file(args.out, args.waypoints):
        raise ValueError(f"--out {args.out!r} is the input file: it would overwrite the waypoints")
    from ipp_opt.trajectory import (
        ClosedFormMinSnap,
        DynamicLimits,
        QPMinSnap,
        TimeOptimal,
        TrajectoryInfeasible,
        check_dynamics,
        read_waypoints_csv,
        scale_to_limits,
        stretch_until_feasible,
        velocity_ramp_times,
        write_trajectory_csv,
    )
    from ipp_opt.trajectory.io import MAX_TRAJECTORY_ROWS, trajectory_rows

    limits = DynamicLimits(vmax, amax)
    waypoints = read_waypoints_csv(args.waypoints, max_waypoints=MAX_WAYPOINTS[args.method])
    if waypoints.shape[0] < 2:
        raise ValueError(f"{args.waypoints}: need at least 2 waypoints, got {waypoints.shape[0]}")
    check_waypoints(waypoints, args.waypoints, zlo, zhi)
    times = velocity_ramp_times(waypoints, limits)  # rejects consecutive duplicates

    def check_rows(duration: float, what: str) -> None:
        rows = trajectory_rows(duration, rate)
        if rows > MAX_TRAJECTORY_ROWS:
            raise ValueError(
                f"--rate {args.rate} Hz x {what} {duration:.6g} s = {rows:.3g} rows, more "
                f"than the limit {MAX_TRAJECTORY_ROWS:,}; lower --rate"
            )

    # the path is at least the polyline through the waypoints, flown at most at v_max
    length = float(math.fsum(((waypoints[1:] - waypoints[:-1]) ** 2).sum(axis=1) ** 0.5))
    check_rows(length / limits.max_speed, "the shortest possible duration")

    if args.method == "qp":
        sol = stretch_until_feasible(QPMinSnap(limits), waypoints, times)
    else:
        sol = scale_to_limits(ClosedFormMinSnap(), waypoints, times, limits)
    try:
        timing, toppra_error = TimeOptimal(limits).retime(sol.trajectory), None
    except (TrajectoryInfeasible, ValueError) as exc:  # a report: never fails the run
        timing, toppra_error = None, " ".join(str(exc).split())
    traj, status, solve_ms = sol.trajectory, sol.status, sol.solve_ms
    if args.method == "toppra":
        if timing is None:
            raise ValueError(
                f"--method toppra: TOPP-RA failed ({toppra_error}); try --method closed-form or qp"
            )
        traj, status = timing.trajectory, timing.return_code
        solve_ms += timing.solve_ms
    report = check_dynamics(traj, limits)
    if not report.ok:  # every method guarantees this; never write an infeasible file
        raise ValueError(
            f"internal check failed: max speed {report.max_speed:.6g} m/s, "
            f"max accel {report.max_accel:.6g} m/s² exceed the limits"
        )
    check_rows(traj.duration, "duration")
    lo, hi = traj.extent()
    outside = altitude_excursion(float(lo[2]), float(hi[2]), zlo, zhi)
    if outside and not args.allow_infeasible:
        raise ValueError(
            f"{outside}; nothing was written: add waypoints or move the low or high ones "
            "inward, widen the range, or pass --allow-infeasible to write it anyway"
        )
    if outside and not getattr(args, "quiet", False):
        print(
            f"ipp-opt trajectory: warning: {outside} (written because of --allow-infeasible; "
            "see min_z and max_z in the summary)",
            file=sys.stderr,
        )
    write_trajectory_csv(out, traj, rate, max_rows=MAX_TRAJECTORY_ROWS, option="--out")
    summary = {
        "method": args.method,
        "status": status,
        "duration_s": traj.duration,
        "toppra_min_duration_s": None if timing is None else timing.min_duration,
        "toppra_error": toppra_error,
        "max_speed": report.max_speed,
        "max_accel": report.max_accel,
        "min_z": float(lo[2]),
        "max_z": float(hi[2]),
        "cost": sol.cost,
        "time_scale": sol.trajectory.duration / float(times.sum()),
        "solve_ms": solve_ms,
        "n_waypoints": int(waypoints.shape[0]),
        "vmax": limits.max_speed,
        "amax": limits.max_accel,
        "out": str(args.out),
    }
    print(json.dumps(summary, allow_nan=False))
    return 0
