"""Soak runs: many missions, every formulation, counting failures and repairs.

A soak flies every named formulation on many seeds of one or more scenarios and
reports, per formulation: missions that raised (target 0), missions that ended
before the budget, the repairs and fallbacks the replans used (the replan
records' ``status["repair"]`` and ``status["fallback"]``), and the worst speed,
acceleration and field/altitude-box excess of any flown trajectory, measured
exactly on the whole flown polynomial (not on samples).

``benchmarks/soak.py`` is the command-line front end; a small soak runs in the
test suite (``tests/test_soak.py``).
"""

from __future__ import annotations

import time
import traceback
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ipp_opt.constraints import check, geometric
from ipp_opt.trajectory import check_dynamics

END_TOL_S = 1e-6  # a mission ending this close to the budget has used it all


@dataclass(frozen=True)
class TrialOutcome:
    """One soak mission: ``error`` is ``None`` when it finished; excesses are
    relative (speed, acceleration: max / limit - 1) and metres (box)."""

    scenario: str
    formulation: str
    seed: int
    error: str | None = None
    duration_s: float = 0.0
    budget_s: float = 0.0
    speed_excess: float = -np.inf
    accel_excess: float = -np.inf
    box_excess_m: float = 0.0  # worst exact excess (m) over the geometric constraints:
    # the field boundary and altitude range, and every no-fly zone
    repairs: dict = field(default_factory=dict)
    wall_s: float = 0.0


def soak_trial(scenario_name: str, scenario, formulation_name: str, seed: int) -> TrialOutcome:
    """Fly one mission and measure it; never raises (the error is recorded)."""
    import formulations
    from ipp_opt.planning.mission import run_mission

    wall = time.perf_counter()
    try:
        result = run_mission(scenario, formulations.get(formulation_name), seed=seed)
    except Exception as exc:  # noqa: BLE001 - a soak records every failure
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return TrialOutcome(
            scenario_name,
            formulation_name,
            seed,
            error=f"{type(exc).__name__}: {exc} ({last.filename}:{last.lineno})",
            budget_s=scenario.budget_s,
            wall_s=time.perf_counter() - wall,
        )
    traj = result.trajectory
    report = check_dynamics(traj, scenario.limits)
    repairs: Counter = Counter()
    for r in result.replans:
        repairs[f"repair:{r.status.get('repair', 'none')}"] += 1
        repairs[f"timing:{r.status.get('timing', '?')}"] += 1
        if "fallback" in r.status:
            repairs["fallback:previous-plan"] += 1
    return TrialOutcome(
        scenario_name,
        formulation_name,
        seed,
        duration_s=traj.duration,
        budget_s=scenario.budget_s,
        speed_excess=report.max_speed / scenario.limits.max_speed - 1.0,
        accel_excess=report.max_accel / scenario.limits.max_accel - 1.0,
        box_excess_m=max(
            (v.excess for v in check(traj, geometric(scenario.constraints)).items), default=0.0
        ),
        repairs=dict(repairs),
        wall_s=time.perf_counter() - wall,
    )


def _star(args):
    return soak_trial(*args)


def run_soak(
    scenarios: dict, formulation_names, seeds, jobs: int = 1, progress=None
) -> list[TrialOutcome]:
    """Every ``(scenario, formulation, seed)``; ``scenarios`` maps a label to a
    :class:`~ipp_opt.scenario.Scenario`.  ``jobs`` worker processes (1: in this
    process).  ``progress(done, total)`` is called after each trial."""
    tasks = [
        (label, sc, name, int(seed))
        for label, sc in scenarios.items()
        for name in formulation_names
        for seed in seeds
    ]
    out = []
    if jobs <= 1:
        for i, task in enumerate(tasks):
            out.append(soak_trial(*task))
            if progress is not None:
                progress(i + 1, len(tasks))
        return out
    import multiprocessing as mp

    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
        for i, res in enumerate(pool.map(_star, tasks, chunksize=4)):
            out.append(res)
            if progress is not None:
                progress(i + 1, len(tasks))
    return out


def soak_table(outcomes: list[TrialOutcome]) -> str:
    """A markdown table: per scenario and formulation, missions, failures, short
    missions, the repairs used, and the worst excesses."""
    rows = [
        "| scenario | formulation | missions | failed | ended early | worst speed excess "
        "| worst accel excess | worst box excess (m) | repairs and fallbacks (replans) "
        "| wall / mission (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(o.scenario, o.formulation) for o in outcomes}, key=str)
    for key in keys:
        group = [o for o in outcomes if (o.scenario, o.formulation) == key]
        ok = [o for o in group if o.error is None]
        early = sum(o.duration_s < o.budget_s - END_TOL_S for o in ok)
        counts: Counter = Counter()
        for o in ok:
            counts.update(o.repairs)
        notable = {k: v for k, v in counts.items() if k not in ("repair:none", "timing:scale")}
        text = ", ".join(f"{k} {v}" for k, v in sorted(notable.items())) or "none"

        wall = np.mean([o.wall_s for o in group])
        worst = {
            a: f"{max(getattr(o, a) for o in ok):.2e}" if ok else "–"
            for a in ("speed_excess", "accel_excess", "box_excess_m")
        }
        rows.append(
            f"| {key[0]} | {key[1]} | {len(group)} | {len(group) - len(ok)} | {early} | "
            f"{worst['speed_excess']} | {worst['accel_excess']} | {worst['box_excess_m']} | "
            f"{text} | {wall:.2f} |"
        )
    return "\n".join(rows)
