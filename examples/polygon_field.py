"""Missions on an L-shaped field with two no-fly zones: the figure of the README.

Flies the lawnmower, a greedy formulation (``information-none``) and a global CMA-ES
one (``information-global``) on the same L-shaped field with a square and a triangular
no-fly zone, prints each mission's final entropy and F1, checks every constraint of the
flown trajectory exactly (``ipp_opt.constraints.check``: speed, acceleration, the field
boundary, each zone) and draws the paths (colour: altitude) and images over the final
P(weed) maps, with the boundary, the hatched zones, the cells outside the field grey,
and entropy against time.

    .venv/bin/python examples/polygon_field.py            # 180 s budget, ~1 min: out/
    .venv/bin/python examples/polygon_field.py --fast     # 30 s budget (the test suite)
    .venv/bin/python examples/polygon_field.py --docs     # regenerate docs/figures/

``--docs`` also writes the numbers in the titles to ``docs/figures/polygon_field.json``
(checked by ``tests/test_docs_figures.py``).

The same field as a scenario file (``ipp-opt mission --scenario FILE``)::

    [field]
    boundary = [[0, 0], [50, 0], [50, 20], [20, 20], [20, 50], [0, 50]]
    [[field.no_fly]]
    polygon = [[28, 5], [36, 5], [36, 13], [28, 13]]
    [[field.no_fly]]
    polygon = [[5, 30], [12, 30], [8, 40]]
    [start]
    position = [10, 10, 30]

with ``budget_s = 180.0`` at the top (the README's snippet, which draws this figure).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import formulations
from ipp_opt._files import atomic_target
from ipp_opt.constraints import check, for_scenario
from ipp_opt.experiments.figures import paths_figure, paths_numbers
from ipp_opt.field import FieldSpec
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario, StartState

ROOT = Path(__file__).resolve().parents[1]
OUT = Path("out") / "polygon_field.png"
DOCS_OUT = ROOT / "docs" / "figures" / "polygon_field.png"

BOUNDARY = ((0.0, 0.0), (50.0, 0.0), (50.0, 20.0), (20.0, 20.0), (20.0, 50.0), (0.0, 50.0))
NO_FLY = (
    ((28.0, 5.0), (36.0, 5.0), (36.0, 13.0), (28.0, 13.0)),  # a square in the lower arm
    ((5.0, 30.0), (12.0, 30.0), (8.0, 40.0)),  # a triangle in the upper arm
)
START = (10.0, 10.0, 30.0)  # the default start (the rectangle's centre) is off the L
NAMES = ("lawnmower", "information-none", "information-global")
BUDGET_S = 180.0
FAST_BUDGET_S = 30.0  # --fast: a replan or two, seconds of compute
DPI = 130


def scenario(budget_s: float) -> Scenario:
    """The L-shaped field with its two zones, starting over the lower arm."""
    field = FieldSpec(boundary=BOUNDARY, no_fly=NO_FLY)
    return Scenario(field=field, budget_s=budget_s, start=StartState(np.array(START)))


def parse(argv=None) -> argparse.Namespace:
    """The options; ``out`` resolved: ``--out``, else ``docs/figures/`` with ``--docs``,
    else ``out/polygon_field.png``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=BUDGET_S, help="seconds")
    ap.add_argument("--fast", action="store_true", help=f"{FAST_BUDGET_S:g} s budget")
    ap.add_argument("--docs", action="store_true", help=f"regenerate the docs' figure ({DOCS_OUT})")
    ap.add_argument("--out", type=Path, help=f"PNG to write (default {OUT})")
    args = ap.parse_args(argv)
    if args.docs and args.fast:
        ap.error("--docs draws the docs' figure: not with --fast")
    args.out = args.out or (DOCS_OUT if args.docs else OUT)
    return args


def main(argv=None) -> int:
    args = parse(argv)
    out = args.out
    sc = scenario(FAST_BUDGET_S if args.fast else args.budget)
    constraints = for_scenario(sc)
    results, all_ok = [], True
    for name in NAMES:
        r = run_mission(sc, formulations.get(name), seed=args.seed)
        report = check(r.trajectory, constraints)
        all_ok &= bool(report.ok)
        worst = ", ".join(f"{v.name} {v.excess:.1e}" for v in report.items)
        print(
            f"{name:<20} entropy {r.final.entropy_bits:6.0f} bits, F1 {r.final.f1:.3f}, "
            f"{len(r.images)} images, {r.distance_m[-1]:5.0f} m; constraints "
            f"{'ok' if report.ok else 'VIOLATED'} (excess: {worst})"
        )
        results.append(r)
    fig = paths_figure(results, sc, f1=True)
    fig.suptitle(
        f"L-shaped field, two no-fly zones, {sc.budget_s:g} s budget: every constraint "
        + ("holds" if all_ok else "NOT held")
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(out) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    print(f"wrote {out}")
    if args.docs:  # the numbers in the titles, checked by tests/test_docs_figures.py
        from _docs import write_numbers  # beside this script: run as one

        numbers = {"budget_s": sc.budget_s, "constraints_ok": all_ok}
        numbers.update(paths_numbers(results, f1=True))
        print(f"wrote {write_numbers(out, 'examples/polygon_field.py --docs', numbers)}")
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
