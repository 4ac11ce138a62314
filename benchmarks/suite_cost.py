"""What a suite study costs, from one that ran: mission wall times per scenario and
formulation, and the study scaled to other seed counts and worker counts (printed
figures, not a timed test).

A trial's ``wall_s`` is its mission's wall time on the worker that flew it, so run the
measured study on an otherwise idle machine with as many workers as cores (then the
times include what the workers cost each other). The scaled figure is the mission time
of ``--seeds`` seeds per scenario, from the measured mean per (scenario, formulation),
divided by the workers: what a single batch on that many workers takes
(``sweep --suite`` sends all scenarios' trials as one batch), never less than its
longest mission. Its 95 % interval treats the seeds as the sample: a seed's cost is the
sum over scenarios and formulations of its missions, and the study's is ``--seeds``
times their mean (t interval over the measured seeds).

Run: ``.venv/bin/python benchmarks/suite_cost.py STUDY_DIR [STUDY_DIR ...] [--seeds 50]
[--workers 2] [--wall SECONDS]`` (several folders: studies of other seeds, pooled;
``--wall``: the measured runs' own wall time, to compare with the mission sum).
"""

from __future__ import annotations

import argparse
import math
import statistics

from scipy import stats

from ipp_opt.experiments import sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="+", help="suite study folders (other seeds each)")
    ap.add_argument("--seeds", type=int, default=50, help="seeds per scenario to scale to")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--wall", type=float, help="the measured run's wall time, s")
    args = ap.parse_args()
    names = [e["name"] for e in sweep.read_suite(args.study[0])["scenarios"]]
    forms: list[str] = []
    table: dict[tuple[str, str], list[float]] = {}
    by_seed: dict[int, float] = {}
    for name, study in ((n, d) for n in names for d in args.study):
        for (form, seed), rec in sweep.read_trials(f"{study}/{name}").items():
            if rec["status"] != "ok":
                continue
            if form not in forms:
                forms.append(form)
            table.setdefault((name, form), []).append(rec["summary"]["wall_s"])
            by_seed[seed] = by_seed.get(seed, 0.0) + rec["summary"]["wall_s"]
    measured = sum(sum(v) for v in table.values())
    n_trials = sum(len(v) for v in table.values())
    print(f"{', '.join(args.study)}: {n_trials} trials, mission time {measured / 3600:.2f} h")
    if args.wall:
        print(
            f"measured wall {args.wall / 3600:.2f} h on {args.workers} workers: mission "
            f"time / (workers x wall) = {measured / (args.workers * args.wall):.2f}"
        )
    print("\nMean mission wall time (s):\n")
    print("| scenario | " + " | ".join(forms) + " |")
    print("|---|" + "---:|" * len(forms))
    per_seed = {f: 0.0 for f in forms}
    longest = 0.0
    for name in names:
        row = []
        for f in forms:
            w = table.get((name, f), [])
            mean = statistics.fmean(w) if w else math.nan
            per_seed[f] += 0.0 if not w else mean
            longest = max([longest, *w])
            row.append(f"{mean:.1f}")
        print(f"| `{name}` | " + " | ".join(row) + " |")
    print("| **one seed of every scenario** | " + " | ".join(
        f"**{per_seed[f]:.0f}**" for f in forms) + " |")  # fmt: skip
    total = args.seeds * sum(per_seed.values())
    wall = max(total / args.workers, longest)
    seeds = list(by_seed.values())
    band = ""
    if len(seeds) > 1:
        half = stats.t.ppf(0.975, len(seeds) - 1) * statistics.stdev(seeds) / len(seeds) ** 0.5
        lo, hi = (args.seeds * (statistics.fmean(seeds) + k * half) for k in (-1, 1))
        band = (
            f" (95 % interval over the {len(seeds)} measured seeds: "
            f"{lo / args.workers / 3600:.2f}–{hi / args.workers / 3600:.2f} h)"
        )
    print(
        f"\n{args.seeds} seeds per scenario: mission time {total / 3600:.2f} h, so "
        f"≈ {wall / 3600:.2f} h on {args.workers} workers{band}; on a Dask cluster of N "
        f"workers ≈ {total / 3600:.1f} h / N, never under the longest mission ({longest:.0f} s)"
    )


if __name__ == "__main__":
    main()
