"""Replan wall time of named formulations, flown in one process on the same fields
(printed figures, not tests): median and p90 over every replan, and the ratio of the
median to the first formulation's (the baseline, run in the same process).

Run: ``.venv/bin/python benchmarks/replan_time.py [--seeds 3000-3009]
[--formulations information-none-nlp,information-local-trust-nlp,...]``.
The issue's target (#9) for the best optimised formulation is a median <= 0.5 s on one
core.  Greedy steps of every formulation use ``MLSimulation.gains_each``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402

import numpy as np  # noqa: E402

import formulations  # noqa: E402
from ipp_opt import Scenario  # noqa: E402
from ipp_opt.planning.mission import run_mission  # noqa: E402

DEFAULT = (
    "information-none-nlp,information-global-dominant-nlp,information-global-dominant-every-nlp,"
    "time-varying-global-dominant-every-nlp"
)


def seed_range(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="3000-3009", help="fields, e.g. 3000-3009")
    ap.add_argument(
        "--formulations", default=DEFAULT, help="comma-separated; the first is the baseline"
    )
    args = ap.parse_args()
    names = args.formulations.split(",")
    scenario = Scenario()
    walls = {}
    for name in names:
        f = formulations.get(name)
        walls[name] = np.array(
            [r.wall_s for s in seed_range(args.seeds) for r in run_mission(scenario, f, s).replans]
        )
        print(f"{name}: {len(walls[name])} replans", flush=True)
    base = np.median(walls[names[0]])
    print("\n| formulation | replans | median (s) | p90 (s) | median ÷ baseline |")
    print("|---|---|---|---|---|")
    for name in names:
        w = walls[name]
        med = np.median(w)
        print(f"| {name} | {len(w)} | {med:.2f} | {np.percentile(w, 90):.2f} | {med / base:.1f} |")


if __name__ == "__main__":
    main()
