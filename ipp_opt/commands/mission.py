"""``ipp-opt mission``: fly one mission of the default scenario and write its results."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path


def register(subparsers):
    p = subparsers.add_parser(
        "mission",
        help="run one mission of the default scenario",
        description="Run one mission of the default scenario (seed paper: 50 x 50 m field, "
        "120 weeds, start at the centre at 45 m, 300 s budget) and write trajectory.csv, "
        "metrics.csv, summary.json and mission.png under --out.",
    )
    p.add_argument(
        "--formulation",
        default="time-varying-global",
        help="named formulation (see `ipp-opt formulations`; default %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    p.add_argument(
        "--budget",
        type=float,
        default=300.0,
        help="flight-time budget in seconds (default %(default)s)",
    )
    p.add_argument("--out", default="out/mission", help="output folder (default %(default)s)")
    p.add_argument(
        "--rate",
        type=float,
        default=50.0,
        help="trajectory.csv sampling rate in Hz (default %(default)s)",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the lawnmower reference run drawn in the figure",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import formulations
    from ipp_opt.experiments.plots import mission_figure
    from ipp_opt.experiments.results import (
        summary,
        write_metrics_csv,
        write_summary_json,
        write_trajectory_csv,
    )
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.scenario import Scenario

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if not math.isfinite(args.budget) or args.budget <= 0:
        raise ValueError(f"--budget must be a positive number of seconds, got {args.budget}")
    if not math.isfinite(args.rate) or args.rate <= 0:
        raise ValueError(f"--rate must be a positive number of Hz, got {args.rate}")
    formulation = formulations.get(args.formulation)
    scenario = replace(Scenario(), budget_s=args.budget)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def mission(f, label):
        if args.no_progress:
            return run_mission(scenario, f, seed=args.seed)
        from tqdm import tqdm

        with tqdm(
            total=round(scenario.budget_s, 1),
            desc=label,
            unit="s",
            file=sys.stderr,
            bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s mission time [{elapsed}<{remaining}]",
        ) as bar:

            def progress(t):
                bar.update(round(t, 1) - bar.n)

            return run_mission(scenario, f, seed=args.seed, progress=progress)

    result = mission(formulation, formulation.name)
    write_trajectory_csv(out / "trajectory.csv", result.trajectory, args.rate)
    write_metrics_csv(out / "metrics.csv", result)
    write_summary_json(out / "summary.json", result)
    reference = None
    if not args.no_reference and formulation.name != "lawnmower":
        reference = mission(formulations.get("lawnmower"), "lawnmower (reference)")
        write_summary_json(out / "summary.json", result, reference)
    mission_figure(result, scenario, out / "mission.png", reference)
    s = summary(result, reference)
    fin = s["final"]
    print(
        f"{result.formulation} seed {result.seed}: {len(result.replans)} replans, "
        f"{s['duration_s']:.1f} s flown, entropy {fin['entropy_bits']:.0f} bits, "
        f"classified {fin['classification_rate']:.1%}, F1 {fin['f1']:.3f}"
        + (
            f" (lawnmower: entropy {reference.final.entropy_bits:.0f} bits, F1 "
            f"{reference.final.f1:.3f})"
            if reference is not None
            else ""
        )
    )
    print(f"wrote {out}/trajectory.csv, metrics.csv, summary.json, mission.png")
    return 0
