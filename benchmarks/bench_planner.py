"""Planner benchmarks (printed figures, not tests).

Targets on one core: one candidate-path evaluation <= 1 ms, one replan with
global CMA-ES <= 1 s (median; the seed paper allowed ~20 s), one 300 s mission
<= 15 s.  Run: ``.venv/bin/python benchmarks/bench_planner.py [--quick]``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import formulations  # noqa: E402
from ipp_opt import OccupancyGrid, Scenario  # noqa: E402
from ipp_opt.planning.evaluation import PathEvaluator  # noqa: E402
from ipp_opt.planning.lattice import Lattice  # noqa: E402
from ipp_opt.planning.mission import run_mission  # noqa: E402
from ipp_opt.planning.objectives import Information  # noqa: E402
from ipp_opt.planning.planner import Formulation  # noqa: E402
from ipp_opt.planning.viewpoints import select_viewpoints  # noqa: E402
from ipp_opt.simulate import MLSimulation  # noqa: E402
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap  # noqa: E402


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def midmission_belief(scen: Scenario, rng) -> OccupancyGrid:
    """A belief after ~30 noisy images, like the middle of a mission."""
    grid = OccupancyGrid(scen.field.shape)
    truth = scen.sample_truth(rng)
    for _ in range(30):
        pose = [*rng.uniform(5, 45, 2), rng.uniform(5, 26)]
        grid.apply(scen.sensor.observe(truth, pose, rng))
    return grid


def line(name, value, unit, target):
    verdict = "ok" if value <= target else "OVER TARGET"
    print(f"  {name:<44} {value:10.3f} {unit:<3} (target <= {target:g} {unit}: {verdict})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    print(
        f"machine: {platform.platform()}, {cpu_model()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; one thread (OMP/OPENBLAS_NUM_THREADS=1)"
    )
    scen = Scenario()
    rng = np.random.default_rng(0)
    grid = midmission_belief(scen, rng)
    position = np.array([20.0, 30.0, 15.0])
    pts = Lattice().points(scen.field, scen.camera)
    vps = select_viewpoints(scen, grid, pts, Information(), position, 60.0, rng)
    gain = Formulation().gain  # the planner's default gain model
    x = vps.waypoints
    jitter = [x + rng.normal(0, 2.0, x.shape) for _ in range(200)]
    # The default mission flies whole plans, which end at rest, so replans start at
    # rest (one closed-form solve per candidate); with replan_after the start moves
    # and each candidate is solved twice (timing from a moving start is not a scaling).
    starts = (
        ("from rest (default missions)", BoundaryState(position), 1.0),
        ("from a moving start", BoundaryState(position, np.array([1.0, -0.5, -0.3])), None),
    )
    for label, start, target in starts:
        sim = MLSimulation(
            scen.sensor, grid, Information().cell_value(scen), gain, np.random.default_rng(1)
        )
        ev = PathEvaluator.from_state(scen, sim, ClosedFormMinSnap(), start, 2.0)
        for j in jitter[:20]:
            ev.evaluate(np.clip(j, ev.lower, ev.upper))
        times = []
        for j in jitter * (1 if args.quick else 3):
            j = np.clip(j, ev.lower, ev.upper)
            t0 = time.perf_counter()
            ev.evaluate(j)
            times.append(time.perf_counter() - t0)
        cand = ev.evaluate(x)
        print(
            f"candidate path {label}: {len(x)} viewpoints, {cand.trajectory.duration:.1f} s, "
            f"{cand.image_times.size} images, gain model {gain!r}"
        )
        ms = 1e3 * statistics.median(times)
        if target is None:
            print(f"  {'one candidate evaluation (median)':<44} {ms:10.3f} ms")
        else:
            line("one candidate evaluation (median)", ms, "ms", target)
    state = starts[1][1]

    f = formulations.get("time-varying-global")
    walls, evals = [], []
    for k in range(3 if args.quick else 7):
        r = np.random.default_rng(100 + k)
        t0 = time.perf_counter()
        plan = f.plan(scen, grid, state, 60.0, 2.0, r)
        walls.append(time.perf_counter() - t0)
        evals.append(plan.evaluations)
    print(
        f"replan: {statistics.median(evals):.0f} evaluations (median), CMA-ES popsize "
        f"{f.optimiser.popsize}, {f.optimiser.iterations} iterations"
    )
    line("one replan, global CMA-ES (median)", statistics.median(walls), "s", 1.0)

    t0 = time.perf_counter()
    res = run_mission(scen, f, seed=0)
    wall = time.perf_counter() - t0
    print(
        f"mission: {len(res.replans)} replans, final entropy {res.final.entropy_bits:.0f} bits, "
        f"F1 {res.final.f1:.3f}"
    )
    line("one 300 s mission, time-varying-global", wall, "s", 15.0)
    t0 = time.perf_counter()
    lm = run_mission(scen, formulations.get("lawnmower"), seed=0)
    print(
        f"baseline in the same process: lawnmower mission {time.perf_counter() - t0:.2f} s "
        f"(final entropy {lm.final.entropy_bits:.0f} bits; adaptive/lawnmower entropy ratio "
        f"{res.final.entropy_bits / lm.final.entropy_bits:.2f})"
    )


if __name__ == "__main__":
    main()
