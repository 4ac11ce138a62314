"""How replan time and mission time grow with the field's cells, the budget and the
horizon (printed figures, not tests): for each setting, the median replan wall time and
the median mission wall time of every formulation, and their ratios to the first
formulation's (the baseline, greedy by default) flown in the same process on the same
fields.

Run: ``.venv/bin/python benchmarks/replan_scaling.py [--seeds 0-2]
[--formulations information-none-nlp,information-global]
[--formulation-file F.toml ...] [--sizes 50,100,200] [--budgets 300,600,1200]
[--horizons 3,5,7]``.

Each axis is varied alone from the seed paper's scenario (50 × 50 m, 0.5 m cells, 300 s,
horizon 7): field side (cells grow with its square; 0.5 m cells up to 100 m, then 1 m,
as the suite's 4 ha field has), budget, and horizon (set on every formulation that has
one).  One core: OPENBLAS/OMP threads are set to 1 before numpy loads.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402

import numpy as np  # noqa: E402

import formulations  # noqa: E402
from ipp_opt import Scenario  # noqa: E402
from ipp_opt.field import FieldSpec  # noqa: E402
from ipp_opt.planning.mission import run_mission  # noqa: E402


def _ints(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def _settings(sizes, budgets, horizons):
    """(label, scenario, horizon or None) for each setting, one axis at a time."""
    base = Scenario()
    for side in sizes:
        cell = 0.5 if side <= 100 else 1.0
        field = FieldSpec(size_x=float(side), size_y=float(side), cell_size=cell)
        label = f"field {side} m ({field.shape[0] * field.shape[1]:,} cells)"
        yield label, dataclasses.replace(base, field=field, start=None), None
    for b in budgets:
        yield f"budget {b} s", dataclasses.replace(base, budget_s=float(b)), None
    for h in horizons:
        yield f"horizon {h}", base, h


def _with_horizon(f, horizon):
    if horizon is None or not hasattr(f, "horizon"):
        return f
    return dataclasses.replace(f, horizon=horizon)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-2", help="fields, e.g. 0-2")
    ap.add_argument(
        "--formulations",
        default="information-none-nlp,information-global",
        help="comma-separated; the first is the baseline",
    )
    ap.add_argument("--formulation-file", action="append", default=[], metavar="F.toml")
    ap.add_argument("--sizes", default="50,100,200")
    ap.add_argument("--budgets", default="300,600,1200")
    ap.add_argument("--horizons", default="3,5,7")
    args = ap.parse_args()
    forms = [formulations.get(n) for n in args.formulations.split(",") if n]
    forms += [formulations.from_file(p) for p in args.formulation_file]
    seeds = _ints(args.seeds)
    print("| setting | formulation | replans | replan median (s) | ÷ baseline "
          "| mission median (s) | ÷ baseline |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for label, scenario, horizon in _settings(
        _ints(args.sizes), _ints(args.budgets), _ints(args.horizons)
    ):
        rows = []
        for f in forms:
            results = [run_mission(scenario, _with_horizon(f, horizon), s) for s in seeds]
            replans = np.array([r.wall_s for m in results for r in m.replans])
            rows.append((f.name, len(replans), np.median(replans),
                         np.median([m.wall_s for m in results])))  # fmt: skip
        _, _, r0, m0 = rows[0]
        for name, n, r, m in rows:
            print(f"| {label} | {name} | {n} | {r:.3f} | {r / r0:.1f} | {m:.2f} | {m / m0:.1f} |",
                  flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
