"""Benchmark: the belief update the planner runs thousands of times per replan.

One candidate path's score needs 15 maximum-likelihood images at mixed altitudes
applied to a copy of the belief and the entropy change.  This script times

(a) ``MLSimulation.gain`` -- the planner's fused float32 path, and
(b) the plain public API -- ``grid.copy()``, ``Sensor.observe_ml``,
    ``OccupancyGrid.apply`` and ``OccupancyGrid.entropy`` -- as the baseline,

on the default 100 x 100 grid holding 30 noisy images, in the same process, and
prints the medians, their ratio, the target (<= 0.5 ms, issue 2 item 8) and a note
of the machine.  A plain script (not a timed test): ``python benchmarks/bench_belief.py``.
"""

from __future__ import annotations

import os

# one core: no BLAS / OpenMP thread pools (set before numpy is imported)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ipp_opt import OccupancyGrid, Scenario, entropy_bits  # noqa: E402
from ipp_opt.simulate import MLSimulation  # noqa: E402

TARGET_MS = 0.5  # per candidate (15 images + entropy change), issue 2 item 8
N_IMAGES = 15  # images per candidate path (a horizon of viewpoints and intermediates)
N_BASE_IMAGES = 30  # noisy images already in the belief
ALTITUDES = (2.0, 30.0)  # metres: spread over the planner's useful range
N_CANDIDATES = 200  # distinct random candidate paths, cycled through
REPS_FAST = 3000
REPS_SLOW = 600
ROUNDS = 5
SEED = 20160926


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def timed(fn, candidates, reps, start) -> tuple[list[float], list[float]]:
    """Wall and thread-CPU times (ms) of ``fn(poses)`` over ``reps`` candidates."""
    wall, cpu = [], []
    for k in range(start, start + reps):
        poses = candidates[k % len(candidates)]
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        fn(poses)
        wall.append((time.perf_counter_ns() - t0) * 1e-6)
        cpu.append((time.thread_time_ns() - c0) * 1e-6)
    return wall, cpu


def summary(times: list[float]) -> str:
    q = statistics.quantiles(times, n=10)
    return f"median {statistics.median(times):.4f} ms (p10 {q[0]:.4f}, p90 {q[-1]:.4f})"


def main() -> int:
    scenario = Scenario()
    sensor = scenario.sensor
    rng = np.random.default_rng(SEED)
    truth = scenario.sample_truth(rng)

    grid = OccupancyGrid(scenario.field.shape)
    for _ in range(N_BASE_IMAGES):
        pose = (rng.uniform(0, 50), rng.uniform(0, 50), rng.uniform(*ALTITUDES))
        grid.apply(sensor.observe(truth, pose, rng))

    candidates = [
        np.column_stack([rng.uniform(0, 50, (N_IMAGES, 2)), rng.uniform(*ALTITUDES, N_IMAGES)])
        for _ in range(N_CANDIDATES)
    ]

    # (a) the planner's path; the simulation object is built once per replan
    t0 = time.perf_counter()
    sim = MLSimulation(sensor, grid, entropy_bits)
    setup_ms = (time.perf_counter() - t0) * 1e3

    # (b) the plain public API; the base entropy is likewise computed once
    base_entropy = grid.entropy()

    def slow_gain(poses):
        g = grid.copy()
        for pose in poses:
            g.apply(sensor.observe_ml(g.logodds, pose))
        return base_entropy - g.entropy()

    worst = max(abs(sim.gain(p) - slow_gain(p)) for p in candidates)  # also a warm-up

    # interleaved rounds, so that both paths see the same load on a shared machine
    load_before = os.getloadavg()[0]
    fast_wall, fast_cpu, slow_wall, slow_cpu, round_medians = [], [], [], [], []
    for r in range(ROUNDS):
        w, c = timed(sim.gain, candidates, REPS_FAST // ROUNDS, r * REPS_FAST)
        fast_wall += w
        fast_cpu += c
        round_medians.append(statistics.median(w))
        w, c = timed(slow_gain, candidates, REPS_SLOW // ROUNDS, r * REPS_SLOW)
        slow_wall += w
        slow_cpu += c
    load_after = os.getloadavg()[0]
    fast = statistics.median(fast_wall)
    slow = statistics.median(slow_wall)

    # cells touched per candidate: the footprint windows' sizes
    counts = []
    for poses in candidates:
        w = scenario.camera.windows(scenario.field, poses)
        counts.append(int(np.sum((w[:, 1] - w[:, 0]) * (w[:, 3] - w[:, 2]))))
    gains = [sim.gain(p) for p in candidates]

    print("bench_belief: 15 ML images at mixed altitudes + entropy change, default grid")
    print(f"  grid                {scenario.field.shape[0]} x {scenario.field.shape[1]} = "
          f"{scenario.field.n_cells} cells, belief holding {N_BASE_IMAGES} noisy images")
    print(f"  candidates          {N_CANDIDATES} random paths of {N_IMAGES} poses, x, y uniform "
          f"over the field, altitude uniform {ALTITUDES[0]:g}-{ALTITUDES[1]:g} m")
    print(f"  cells touched       median {statistics.median(counts):.0f} per candidate "
          f"(min {min(counts)}, max {max(counts)}; with repeats)")
    print(f"  entropy gain        median {statistics.median(gains):.1f} bits per candidate")
    print(f"  agreement           max |fast - baseline| = {worst:.2e} bits (float32 vs float64)")
    print(f"  MLSimulation setup  {setup_ms:.3f} ms (once per replan)")
    print(f"  (a) MLSimulation.gain    wall {summary(fast_wall)}")
    print(f"                           CPU  {summary(fast_cpu)}")
    print(f"                           round medians {min(round_medians):.4f}-"
          f"{max(round_medians):.4f} ms over {ROUNDS} rounds, {len(fast_wall)} reps")
    print(f"  (b) public API baseline  wall {summary(slow_wall)}")
    print(f"                           CPU  {summary(slow_cpu)}; {len(slow_wall)} reps")
    print(f"  ratio (b)/(a)       {slow / fast:.2f}x (wall medians)")
    ok = fast <= TARGET_MS
    print(f"  target              <= {TARGET_MS} ms per candidate: {'PASS' if ok else 'FAIL'} "
          f"(wall median {fast:.4f} ms)")
    print("  machine             "
          f"{platform.platform()}; CPU {cpu_model()} ({os.cpu_count()} logical CPUs, "
          "shared with other jobs)")
    print(f"                      Python {platform.python_version()}, numpy {np.__version__}; "
          "single-threaded (OMP/OPENBLAS/MKL_NUM_THREADS=1), one core")
    print(f"                      1-min load average {load_before:.2f} before, "
          f"{load_after:.2f} after (other jobs share the cores: wall times vary with it)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
