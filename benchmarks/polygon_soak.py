"""Soak on random polygon fields with no-fly zones: every mission must finish and keep
every constraint (exact check), on fields no test has seen.

    python benchmarks/polygon_soak.py --seeds 100 --jobs 2 [--budget 120]
        [--formulations information-none,information-none-nlp,information-global,lawnmower]

Field ``seed``: a star-shaped (often non-convex) or L-shaped boundary in the 50 x 50 m
field, 0-3 rectangular or triangular no-fly zones clear of the start, a random start
altitude.  Prints one Markdown row per formulation: missions, failures, worst exact
excess over the boundary / zones / altitude (m), worst speed and acceleration ratio.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def random_scenario(seed: int, budget_s: float):
    from ipp_opt.field import FieldSpec
    from ipp_opt.scenario import Scenario, StartState

    rng = np.random.default_rng([7, seed])
    if rng.random() < 0.5:
        n = int(rng.integers(5, 11))
        ang = (np.arange(n) + rng.uniform(-0.35, 0.35, n)) * 2 * np.pi / n
        r = rng.uniform(12.0, 24.0, n)
        boundary = np.column_stack([25 + r * np.cos(ang), 25 + r * np.sin(ang)])
        start = np.array([25.0, 25.0])
    else:
        cx, cy = rng.uniform(15.0, 35.0, 2)
        boundary = np.array([[0, 0], [50, 0], [50, cy], [cx, cy], [cx, 50], [0, 50]], float)
        start = np.array([cx / 2, cy / 2])
    zones = []
    for _ in range(int(rng.integers(0, 4))):
        c = rng.uniform(8.0, 42.0, 2)
        h = rng.uniform(1.5, 4.5, 2)
        if np.all(np.abs(c - start) <= h + 3.0):
            continue
        if rng.random() < 0.5:
            zones.append(
                (
                    (c[0] - h[0], c[1] - h[1]),
                    (c[0] + h[0], c[1] - h[1]),
                    (c[0] + h[0], c[1] + h[1]),
                    (c[0] - h[0], c[1] + h[1]),
                )
            )
        else:
            zones.append(
                ((c[0] - h[0], c[1] - h[1]), (c[0] + h[0], c[1] - h[1]), (c[0], c[1] + h[1]))
            )
    field = FieldSpec(boundary=tuple(map(tuple, boundary)), no_fly=tuple(zones))
    z = float(rng.uniform(8.0, 45.0))
    return Scenario(field=field, budget_s=budget_s, start=StartState(np.array([*start, z])))


def trial(args):
    import formulations
    from ipp_opt.constraints import check, geometric
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.trajectory import check_dynamics

    name, seed, budget = args
    try:
        sc = random_scenario(seed, budget)
        r = run_mission(sc, formulations.get(name), seed=seed)
    except Exception as exc:  # noqa: BLE001 - a soak records every failure
        return name, seed, f"{type(exc).__name__}: {exc}", np.nan, np.nan, np.nan
    geo = max(v.excess for v in check(r.trajectory, geometric(sc.constraints)).items)
    dyn = check_dynamics(r.trajectory, sc.limits)
    short = name != "lawnmower" and abs(r.trajectory.duration - budget) > 1e-6
    return name, seed, "short" if short else None, geo, dyn.speed_ratio, dyn.accel_ratio


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--budget", type=float, default=120.0)
    p.add_argument(
        "--formulations",
        default="information-none,information-none-nlp,information-global,lawnmower",
    )
    a = p.parse_args(argv)
    names = a.formulations.split(",")
    jobs = [(n, s, a.budget) for n in names for s in range(a.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        out = list(pool.map(trial, jobs, chunksize=2))
    print(f"{len(out)} missions, {time.perf_counter() - t0:.0f} s on {a.jobs} processes\n")
    print(
        "| formulation | missions | failed | worst geometric excess (m) | worst speed ratio "
        "| worst accel ratio |"
    )
    print("|---|---|---|---|---|---|")
    for n in names:
        rows = [o for o in out if o[0] == n]
        bad = [o for o in rows if o[2] is not None]
        geo = np.nanmax([o[3] for o in rows])
        print(
            f"| {n} | {len(rows)} | {len(bad)} | {geo:.2g} | "
            f"{np.nanmax([o[4] for o in rows]):.10f} | {np.nanmax([o[5] for o in rows]):.10f} |"
        )
        for o in bad[:5]:
            print(f"  - seed {o[1]}: {o[2][:300]}")


if __name__ == "__main__":
    main()
