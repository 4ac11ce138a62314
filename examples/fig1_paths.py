"""Seed Fig. 1: lawnmower and adaptive paths over their final maps, and entropy.

Flies the lawnmower and an adaptive formulation on the same field (one seed) and
draws both paths and images (colour: altitude) over the final P(weed) maps side by
side, with map entropy against time.

    .venv/bin/python examples/fig1_paths.py --seed 0 --out out/fig1
    .venv/bin/python examples/fig1_paths.py --fast       # 30 s budget (the test suite)
    .venv/bin/python examples/fig1_paths.py --docs       # docs/figures/study100/fig1_paths.*

``--docs`` draws the docs' figure (default scenario, seed 0, 300 s,
time-varying-global) as ``docs/figures/study100/fig1_paths.png`` with its numbers in
``fig1_paths.json`` beside it (checked by ``tests/test_docs_figures.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from _docs import DOCS, write_numbers

import formulations
from ipp_opt import scenario_io
from ipp_opt._files import atomic_target
from ipp_opt.experiments.figures import DPI, REFERENCE, fig1_paths, paths_figure, paths_numbers
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario

FAST_BUDGET_S = 30.0  # --fast: a few replans, seconds of compute
DOCS_OUT = DOCS / "study100" / "fig1_paths.png"
DOCS_FORMULATION = "time-varying-global"  # the default of `ipp-opt figures`


def missions(scenario, formulation: str, seed: int):
    """The lawnmower and ``formulation`` flown on ``scenario`` with ``seed``."""
    return [run_mission(scenario, formulations.get(n), seed=seed) for n in (REFERENCE, formulation)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--formulation", default=DOCS_FORMULATION)
    ap.add_argument("--budget", type=float, default=300.0, help="seconds (paper: 300)")
    ap.add_argument("--scenario", help="scenario TOML (default: the seed paper's)")
    ap.add_argument("--fast", action="store_true", help=f"{FAST_BUDGET_S:g} s budget")
    ap.add_argument("--docs", action="store_true", help=f"regenerate the docs' figure ({DOCS_OUT})")
    ap.add_argument("--out", default="out/fig1")
    args = ap.parse_args()
    docs = (args.seed, args.formulation, args.budget, args.scenario) == (0, DOCS_FORMULATION,
                                                                          300.0, None)  # fmt: skip
    if args.docs and (args.fast or not docs):
        ap.error("--docs draws the docs' figure: not with --fast, --seed, --formulation, "
                 "--budget or --scenario")  # fmt: skip
    scenario = scenario_io.load(args.scenario) if args.scenario else Scenario()
    budget = FAST_BUDGET_S if args.fast else args.budget
    scenario = dataclasses.replace(scenario, budget_s=budget)
    results = missions(scenario, args.formulation, args.seed)
    for r in results:
        print(f"{r.formulation:<22} entropy {r.final.entropy_bits:7.0f} bits, F1 {r.final.f1:.3f}")
    if args.docs:
        with atomic_target(DOCS_OUT) as tmp:
            paths_figure(results, scenario).savefig(tmp, format="png", dpi=DPI)
        numbers = {"budget_s": budget, **paths_numbers(results)}
        paths = [DOCS_OUT, write_numbers(DOCS_OUT, "examples/fig1_paths.py --docs", numbers)]
    else:
        paths = fig1_paths(results, scenario, Path(args.out) / "fig1_paths")
    print("wrote " + ", ".join(map(str, paths)))


if __name__ == "__main__":
    main()
