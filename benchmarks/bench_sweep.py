"""Sweep throughput (printed figures, not tests).

Runs the same small sample of trials (formulations x seeds) on 1 and on 2 local worker
processes, prints missions per minute and the speed-up, and extrapolates the wall time
of the full default study (the seed's 260 fields per configuration, 300 s budget)
from the measured per-mission times.  Targets on a 2-core machine: speed-up >= 1.8,
full study <= 50 min.  Other load on the machine lowers every figure: read them with
the load average printed alongside.

    .venv/bin/python benchmarks/bench_sweep.py              # 1 seed per formulation, 300 s
    .venv/bin/python benchmarks/bench_sweep.py --quick      # 60 s budget (scaled, rough)
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ipp_opt import scenario_io
from ipp_opt.experiments import sweep  # noqa: E402
from ipp_opt.scenario import Scenario  # noqa: E402

STUDY_TRIALS = 260  # the seed paper's fields per configuration
STUDY_BUDGET_S = 300.0  # the seed paper's budget
# the issue counts 7 configurations: 3 objectives with local CMA-ES + 3 optimisers with
# the time-varying objective + the lawnmower; time-varying-local is in both groups, so
# the default sweep runs 6 distinct ones and the 7-count runs time-varying-local twice
ISSUE_COUNTED_TWICE = "time-varying-local"
STARTUP_PROBE_BUDGET_S = 1.0  # s: a lawnmower mission this short costs ~nothing


def _timed_sweep(root: Path, label: str, spec, jobs: int):
    out = root / label
    t0, c0 = time.perf_counter(), time.process_time()
    report = sweep.run_sweep(out, spec, sweep.Backend("local", jobs), progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0  # cpu: this process only
    trials = sweep.read_trials(out, spec)
    return wall, cpu, report, trials


def pool_startup_s(jobs: int) -> float:
    """Seconds to start ``jobs`` worker processes and have each import the planner
    (measured by one tiny lawnmower trial per worker)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    tiny = scenario_io.dumps(dataclasses.replace(Scenario(), budget_s=STARTUP_PROBE_BUDGET_S))
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("forkserver")
    with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
        list(pool.map(sweep.run_trial, [tiny] * jobs, ["lawnmower"] * jobs, range(jobs)))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1, help="seeds per formulation (default 1)")
    ap.add_argument("--budget", type=float, default=STUDY_BUDGET_S, help="mission budget, s")
    ap.add_argument("--formulations", default=",".join(sweep.DEFAULT_FORMULATIONS))
    ap.add_argument("--quick", action="store_true", help="60 s budget, times scaled to 300 s")
    args = ap.parse_args()
    budget = 60.0 if args.quick else args.budget
    names = sweep.parse_formulations(args.formulations)
    # seeds away from the tests' 0-2, so the sample is not a warm cache of anything
    seeds = tuple(range(100, 100 + args.seeds))
    scenario = dataclasses.replace(Scenario(), budget_s=budget)
    spec = sweep.SweepSpec.create(scenario, names, seeds)
    n = len(spec.trials())
    print(
        f"cpu: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.2f} (other work on the machine slows this)"
    )
    print(
        f"sample: {len(names)} formulations x {len(seeds)} seeds = {n} missions, "
        f"budget {budget:g} s"
    )
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        w1, cpu1, _, trials = _timed_sweep(root, "one", spec, 1)  # in this process
        w2, _, _, _ = _timed_sweep(root, "two", spec, 2)
    startup = pool_startup_s(2)
    steady2 = max(w2 - startup, 1e-9)
    rate1, rate2, rate2s = 60.0 * n / w1, 60.0 * n / w2, 60.0 * n / steady2
    speedup = w1 / steady2
    print(
        f"1 worker : {w1:7.1f} s wall, {rate1:6.2f} missions/min (in this process; "
        f"{cpu1:.1f} s CPU, {cpu1 / w1:.0%} of a core)"
    )
    print(
        f"2 workers: {w2:7.1f} s wall, {rate2:6.2f} missions/min; without the {startup:.1f} s "
        f"of worker start-up {rate2s:6.2f} missions/min"
    )
    print(
        f"speed-up 2 vs 1 worker: {speedup:.2f}x (start-up excluded; {w1 / w2:.2f}x raw); "
        "target >= 1.8x"
    )
    per = {}
    for f in names:
        walls = [
            trials[(f, s)]["summary"]["wall_s"]
            for s in seeds
            if (f, s) in trials and trials[(f, s)]["status"] == "ok"
        ]
        replan = [
            sum(r["wall_s"] for r in trials[(f, s)]["summary"]["replans"])
            for s in seeds
            if (f, s) in trials and trials[(f, s)]["status"] == "ok"
        ]
        per[f] = (
            float(np.mean(walls)) if walls else float("nan"),
            float(np.mean(replan)) if replan else float("nan"),
        )
    scale = STUDY_BUDGET_S / budget  # missions' cost grows about linearly with the budget
    print(
        f"where the time goes (1 worker, per mission{', scaled to 300 s' if scale != 1 else ''}):"
    )
    for f, (wall, replan) in per.items():
        print(f"  {f:<22} {wall * scale:7.1f} s  ({replan / wall:.0%} in replanning)")
    cpu_s = sum(wall for wall, _ in per.values()) * scale * STUDY_TRIALS
    seven = cpu_s + per.get(ISSUE_COUNTED_TWICE, (0.0, 0.0))[0] * scale * STUDY_TRIALS
    for label, total in (
        (f"{len(names)} configurations (the default sweep)", cpu_s),
        ("7 configurations (the issue's count, time-varying-local twice)", seven),
    ):
        cpu_total = total * cpu1 / w1  # the CPU share the 1-worker run really got
        print(
            f"full study, {label} x {STUDY_TRIALS} trials x {STUDY_BUDGET_S:g} s: "
            f"{cpu_total / 60:.0f} CPU-min, so ~{cpu_total / 2 / 60:.0f} min on 2 free cores; "
            "measured here:"
        )
        print(
            "    "
            f"{total / 60:.0f} min on 1 worker, {(total / speedup + startup) / 60:.0f} min on 2 "
            "workers "
            f"(target <= 50 min)"
        )


if __name__ == "__main__":
    main()
