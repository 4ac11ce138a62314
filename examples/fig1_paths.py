"""Seed Fig. 1: lawnmower and adaptive paths over their final maps, and entropy.

Flies the lawnmower and an adaptive formulation on the same field (one seed) and
draws both paths (colour: altitude) and images over the final P(weed) maps side by
side, with map entropy against time.

    .venv/bin/python examples/fig1_paths.py --seed 0 --out out/fig1
    .venv/bin/python examples/fig1_paths.py --fast       # 30 s budget (the test suite)
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import formulations
from ipp_opt import scenario_io
from ipp_opt.experiments.figures import REFERENCE, fig1_paths
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario

FAST_BUDGET_S = 30.0  # --fast: a few replans, seconds of compute


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--formulation", default="time-varying-global")
    ap.add_argument("--budget", type=float, default=300.0, help="seconds (paper: 300)")
    ap.add_argument("--scenario", help="scenario TOML (default: the seed paper's)")
    ap.add_argument("--fast", action="store_true", help=f"{FAST_BUDGET_S:g} s budget")
    ap.add_argument("--out", default="out/fig1")
    args = ap.parse_args()
    scenario = scenario_io.load(args.scenario) if args.scenario else Scenario()
    budget = FAST_BUDGET_S if args.fast else args.budget
    scenario = dataclasses.replace(scenario, budget_s=budget)
    results = [
        run_mission(scenario, formulations.get(name), seed=args.seed)
        for name in (REFERENCE, args.formulation)
    ]
    for r in results:
        print(f"{r.formulation:<22} entropy {r.final.entropy_bits:7.0f} bits, F1 {r.final.f1:.3f}")
    paths = fig1_paths(results, scenario, Path(args.out) / "fig1_paths")
    print("wrote " + ", ".join(map(str, paths)))


if __name__ == "__main__":
    main()
