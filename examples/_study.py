"""Shared by the figure scripts: run (or resume) a small sweep, then draw a figure.

Not a script itself; see fig3_objectives.py and fig4_optimisers.py.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ipp_opt import scenario_io

FAST_TRIALS = 2  # --fast: a smoke test of the pipeline, not a result
FAST_BUDGET_S = 20.0


def main(doc: str, names, draw, default_out: str) -> None:
    from ipp_opt.experiments import sweep
    from ipp_opt.experiments.stats import read_summary_csv
    from ipp_opt.scenario import Scenario

    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="seeds 0..N-1 (paper: 260)")
    ap.add_argument("--budget", type=float, default=300.0, help="seconds (paper: 300)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default: all)")
    ap.add_argument("--scenario", help="scenario TOML (default: the seed paper's)")
    ap.add_argument("--fast", action="store_true", help="2 trials, 20 s budget, 1 process")
    ap.add_argument("--out", default=default_out)
    args = ap.parse_args()
    if args.fast:
        args.trials, args.budget, args.jobs = FAST_TRIALS, FAST_BUDGET_S, 1
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    scenario = scenario_io.load(args.scenario) if args.scenario else Scenario()
    scenario = dataclasses.replace(scenario, budget_s=args.budget)
    out = Path(args.out)
    spec = sweep.SweepSpec.create(scenario, names, range(args.trials))
    report = sweep.run_sweep(out / "sweep", spec, sweep.Backend("local", args.jobs))
    print(f"{report.computed} trials run, {report.skipped} reused, {len(report.failed)} failed")
    paths = draw(read_summary_csv(out / "sweep" / "summary.csv"), out / Path(default_out).name)
    print("wrote " + ", ".join(map(str, paths)))
