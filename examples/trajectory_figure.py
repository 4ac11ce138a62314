"""Figure for docs/trajectories.md: speed and acceleration norms against the limits.

One set of 7 waypoints in the 50 × 50 × 45 m field, three ways to meet the limits
(3 m/s, 1.5 m/s²): the closed-form minimum-snap polynomial with its times scaled to
the limits, the OSQP QP with the limits as constraints (velocity-ramp times), and the
closed-form path retimed time-optimally by TOPP-RA.

Run: ``.venv/bin/python examples/trajectory_figure.py [--out PATH]`` (default
``out/trajectory_limits.png``; ``--docs`` regenerates ``docs/figures/trajectory_limits.png``
and the durations it prints, ``trajectory_limits.json``)
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from ipp_opt.trajectory import (
    ClosedFormMinSnap,
    DynamicLimits,
    QPMinSnap,
    TimeOptimal,
    check_dynamics,
    scale_to_limits,
    stretch_until_feasible,
    velocity_ramp_times,
)

LIMITS = DynamicLimits(3.0, 1.5)
WAYPOINTS = np.array(
    [[25, 25, 45], [12, 30, 30], [8, 8, 18], [30, 5, 10], [42, 20, 12], [38, 42, 20], [20, 44, 9]],
    dtype=float,
)


def trajectories():
    """The three trajectories, labelled, each checked against the limits."""
    ramp = velocity_ramp_times(WAYPOINTS, LIMITS)
    closed = scale_to_limits(ClosedFormMinSnap(), WAYPOINTS, ramp, LIMITS).trajectory
    qp = stretch_until_feasible(QPMinSnap(LIMITS), WAYPOINTS, ramp).trajectory
    topp = TimeOptimal(LIMITS).retime(closed)
    out = [
        ("closed form, times scaled to the limits", closed),
        ("OSQP QP with limit constraints", qp),
        (f"TOPP-RA retiming (gap {topp.gap:.2f})", topp.trajectory),
    ]
    for label, traj in out:
        if not check_dynamics(traj, LIMITS).ok:
            raise RuntimeError(f"{label}: limits violated")
    return out


def numbers(trajs) -> dict:
    """The numbers the figure prints: each trajectory's duration (s, the legend, rounded
    to 1 s there) by its label."""
    return {"duration_s": {label: float(traj.duration) for label, traj in trajs}}


def plot(path: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 6.5), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=[2.2, 1])
    ax_v, ax_a = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0])
    ax_p = fig.add_subplot(grid[:, 1], projection="3d")
    trajs = trajectories()
    for (label, traj), color in zip(trajs, ("C0", "C1", "C2"), strict=True):
        t, pos, vel, acc = traj.sample(20.0)
        ax_v.plot(
            t, np.linalg.norm(vel, axis=1), color=color, label=f"{label}, {traj.duration:.0f} s"
        )
        ax_a.plot(t, np.linalg.norm(acc, axis=1), color=color)
        ax_p.plot(*pos.T, color=color)
    for ax, lim, name in (
        (ax_v, LIMITS.max_speed, "|v| (m/s)"),
        (ax_a, LIMITS.max_accel, "|a| (m/s²)"),
    ):
        ax.axhline(lim, color="k", ls="--", lw=1, label="limit")
        ax.set_ylabel(name)
        ax.set_ylim(0, lim * 1.15)
        ax.grid(alpha=0.3)
    ax_a.set_xlabel("t (s)")
    ax_v.legend(loc="lower center", fontsize=8)
    ax_p.scatter(*WAYPOINTS.T, color="k", s=12)
    ax_p.set_xlabel("x east (m)")
    ax_p.set_ylabel("y north (m)")
    ax_p.set_zlabel("z up (m)")
    ax_p.set_title("path (same waypoints)", fontsize=9)
    fig.suptitle("Speed and acceleration norms against the limits (3 m/s, 1.5 m/s²)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return numbers(trajs)


OUT = Path("out") / "trajectory_limits.png"
DOCS_OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "trajectory_limits.png"


def parse(argv=None) -> argparse.Namespace:
    """The options; ``out``: ``--out``, else ``docs/figures/`` with ``--docs``, else
    ``out/trajectory_limits.png``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help=f"PNG to write (default {OUT})")
    parser.add_argument(
        "--docs", action="store_true", help=f"regenerate the docs' figure ({DOCS_OUT})"
    )
    args = parser.parse_args(argv)
    args.out = args.out or (DOCS_OUT if args.docs else OUT)
    return args


def main(argv=None) -> int:
    args = parse(argv)
    logging.disable(logging.WARNING)
    drawn = plot(args.out)
    print(f"wrote {args.out}")
    if args.docs:  # checked by tests/test_docs_figures.py
        from _docs import write_numbers  # beside this script: run as one

        print(f"wrote {write_numbers(args.out, 'examples/trajectory_figure.py --docs', drawn)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
