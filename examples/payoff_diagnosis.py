"""Why does CMA-ES not pay off over a mission? Per-replan measurements.

Along missions of an optimised formulation, at every replan, the plan that was flown
and the greedy plan from the same state are scored three ways:

- ``crn``: on the replan's own common random numbers (what the planner compared);
- ``fresh``: the mean over ``--draws`` fresh sets of sampled observations (what the
  planner's model predicts without selection bias);
- ``truth``: the drop the images along the plan cause when the observations are drawn
  from the ground truth (what the mission would realise), mean over the same count.

The gap ``crn - fresh`` of the chosen plan is the optimiser's curse; ``fresh - truth``
is model error (the prior, the sensor model); greedy's values are the reference.
Also reported: the median image altitude and the path length of both plans.

Run: ``.venv/bin/python examples/payoff_diagnosis.py --seeds 20 [--formulation
information-global] [--fast]``.  Prints a table, writes ``out/payoff/diagnosis.csv``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import formulations  # noqa: E402
from ipp_opt import Scenario  # noqa: E402
from ipp_opt.planning.evaluation import PathEvaluator  # noqa: E402
from ipp_opt.planning.mission import run_mission  # noqa: E402
from ipp_opt.simulate import MLSimulation  # noqa: E402

SEED_BASE = 20_000  # away from the seeds the tests use


class Spy:
    """Wraps a formulation: records, at each replan, the flown plan and the greedy one."""

    def __init__(self, inner, greedy, draws, truth):
        self.inner, self.greedy, self.draws, self.truth = inner, greedy, draws, truth
        self.name = inner.name
        self.rows = []

    def plan(self, scenario, grid, state, t, first_image_s, rng, objective_rng=None):
        g = grid.copy()
        plan = self.inner.plan(scenario, grid, state, t, first_image_s, rng, objective_rng)
        # greedy from the same state, on its own generator (Information: deterministic)
        greedy = self.greedy.plan(scenario, g, state, t, first_image_s, np.random.default_rng(0))
        scoring = self.inner.objective.at(t, scenario.budget_s, np.random.default_rng(1))
        value = scoring.cell_value(scenario)
        remaining = scenario.budget_s - t
        truth = self.truth

        def score(traj, sim):
            ev = PathEvaluator.from_state(
                scenario, sim, self.inner.generator, state, first_image_s, 1.0, remaining
            )
            return ev.score(traj).utility, ev

        row = {"t": t, "path": plan.status.get("path")}
        for label, p in (("flown", plan), ("greedy", greedy)):
            traj = p.trajectory
            fresh, real = [], []
            for k in range(self.draws):
                sim = MLSimulation(
                    scenario.sensor, g, value, "sampled", np.random.default_rng(1000 + k)
                )
                u, ev = score(traj, sim)
                fresh.append(u)
                # truth: images drawn from the ground truth on a copy of the belief
                times = ev.image_times(min(traj.duration, remaining))
                tg = g.copy()
                before = float(value(tg.logodds).sum())
                nrng = np.random.default_rng(5000 + k)
                for pose in traj(times):
                    tg.apply(scenario.sensor.observe(truth, pose, nrng))
                gain = before - float(value(tg.logodds).sum())
                real.append(gain / max(min(traj.duration, remaining), scenario.camera.period_s))
            row[f"{label}_crn"] = p.objective_after
            row[f"{label}_fresh"] = float(np.mean(fresh))
            row[f"{label}_truth"] = float(np.mean(real))
            pos = traj(np.linspace(0, traj.duration, 200))
            row[f"{label}_alt"] = float(np.median(pos[:, 2]))
            row[f"{label}_len"] = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
            row[f"{label}_dur"] = traj.duration
        self.rows.append(row)
        return plan


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--formulation", default="information-global")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--budget", type=float, default=300.0)
    ap.add_argument("--fast", action="store_true", help="2 seeds, 60 s, 2 draws")
    ap.add_argument("--out", default="out/payoff/diagnosis.csv")
    a = ap.parse_args(argv)
    if a.fast:
        a.seeds, a.budget, a.draws = 2, 60.0, 2
    scenario = dataclasses.replace(Scenario(), budget_s=a.budget)
    inner = formulations.get(a.formulation)
    greedy = dataclasses.replace(inner, optimiser=None)
    rows = []
    for s in range(SEED_BASE, SEED_BASE + a.seeds):
        # the mission's own truth (its first spawned generator), given to the spy too
        truth = scenario.sample_truth(np.random.default_rng(np.random.SeedSequence(s).spawn(3)[0]))
        spy = Spy(inner, greedy, a.draws, truth)
        run_mission(scenario, spy, seed=s, truth=truth)
        rows += [{"seed": s, **r} for r in spy.rows]
    keys = list(rows[0])
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        ",".join(keys) + "\n" + "\n".join(",".join(str(r[k]) for k in keys) for r in rows) + "\n"
    )
    opt = [r for r in rows if r["path"] == "optimised"]
    print(
        f"{a.formulation}: {len(rows)} replans over {a.seeds} fields, optimised flown in {len(opt)}"
    )
    for label in ("flown", "greedy"):
        sel = opt if opt else rows
        crn = np.mean([r[f"{label}_crn"] for r in sel])
        fresh = np.mean([r[f"{label}_fresh"] for r in sel])
        truth = np.mean([r[f"{label}_truth"] for r in sel])
        alt = np.median([r[f"{label}_alt"] for r in sel])
        ln = np.mean([r[f"{label}_len"] for r in sel])
        print(
            f"  {label:7s} (replans where the optimised plan was flown): crn {crn:.2f}, "
            f"fresh {fresh:.2f}, truth {truth:.2f} /s; median altitude {alt:.1f} m, "
            f"length {ln:.0f} m"
        )
    d = np.array([r["flown_fresh"] - r["greedy_fresh"] for r in opt])
    dt = np.array([r["flown_truth"] - r["greedy_truth"] for r in opt])
    if d.size > 1:
        for name, x in (("fresh", d), ("truth", dt)):
            h = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
            print(
                f"  optimised - greedy on {name} draws: {x.mean():+.3f} ± {h:.3f} /s "
                f"(wins {np.mean(x > 0):.0%})"
            )


if __name__ == "__main__":
    main()
