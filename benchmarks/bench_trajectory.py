"""Trajectory-layer timings (printed figures, not a timed test).

7 segments in 3-D (8 waypoints in the 50 × 50 × 45 m field), limits 3 m/s and
1.5 m/s². Medians of many runs on one core; issue targets: closed form ≤ 0.3 ms,
OSQP with limits ≤ 5 ms, TOPP-RA with ~100 gridpoints ≤ 3 ms. If the PyPI package
``minsnap-trajectories`` is installed, it solves the same problem (same waypoints,
times, rest ends, continuity through snap) and both snap costs are computed by the
same Gauss–Legendre integrator on each library's own snap evaluation.

Run: ``.venv/bin/python benchmarks/bench_trajectory.py``
"""

from __future__ import annotations

import os

# One core, as the targets say: numpy's and scipy's OpenBLAS pools otherwise spin
# against each other on a small shared machine (a 20 µs scipy triangular solve then
# takes milliseconds). Must be set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import logging  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ipp_opt.trajectory import (  # noqa: E402
    ClosedFormMinSnap,
    DynamicLimits,
    QPMinSnap,
    TimeOptimal,
    check_dynamics,
    scale_to_limits,
    stretch_until_feasible,
    velocity_ramp_times,
)

LIMITS = DynamicLimits(3.0, 1.5)
N_WAYPOINTS = 8
SEED = 2016


def median_ms(fn, repeat: int, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def snap_cost(snap_at, knots: np.ndarray, nodes: int = 8) -> float:
    """∫ |snap|² dt by Gauss–Legendre per piece; ``snap_at(t) -> (N, 3)``."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    a, b = knots[:-1], knots[1:]
    t = (0.5 * (a + b))[:, None] + (0.5 * (b - a))[:, None] * x[None, :]
    s = snap_at(t.ravel()).reshape(t.shape + (3,))
    return float(np.sum(0.5 * (b - a)[:, None] * w[None, :] * np.sum(s**2, axis=2)))


def machine_note() -> str:
    return (
        f"{platform.platform()} | {platform.processor() or platform.machine()} | "
        f"{os.cpu_count()} logical CPUs | Python {platform.python_version()} | "
        f"numpy {np.__version__} | OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )


def main() -> int:
    logging.disable(logging.WARNING)  # toppra logs failed attempts
    rng = np.random.default_rng(SEED)
    w = rng.uniform([0, 0, 1], [50, 50, 45], (N_WAYPOINTS, 3))
    ramp = velocity_ramp_times(w, LIMITS)
    gen = ClosedFormMinSnap()
    scaled = scale_to_limits(gen, w, ramp, LIMITS)
    times = scaled.trajectory.segment_times  # feasible times, used by every method below
    print("ipp-opt trajectory benchmark")
    print(f"machine: {machine_note()}")
    print(
        f"problem: {N_WAYPOINTS - 1} segments, limits {LIMITS.max_speed} m/s, "
        f"{LIMITS.max_accel} m/s², duration {times.sum():.2f} s"
    )
    print()

    cf_ms = median_ms(lambda: gen.solve(w, times), 2000)
    print(f"closed-form minimum snap (Richter)      {cf_ms:8.3f} ms   (target <= 0.3 ms)")
    sc_ms = median_ms(lambda: scale_to_limits(gen, w, ramp, LIMITS), 500)
    print(f"  + scale_to_limits (exact maxima)      {sc_ms:8.3f} ms")

    qp = QPMinSnap(LIMITS)

    def limits_active(waypoints, seg_times, sol) -> bool:
        return sol.cost > gen.solve(waypoints, seg_times).cost * (1 + 1e-9)

    for label, factor in (("inactive", 1.25), ("active", None)):
        if factor is None:  # shortest stretch of the ramp times where the QP is feasible
            sol = stretch_until_feasible(qp, w, ramp, factor=1.05)
            seg = sol.trajectory.segment_times
        else:
            seg = factor * ramp
            sol = qp.solve(w, seg)
        same = median_ms(lambda seg=seg: qp.solve(w, seg), 50)
        state = "active" if limits_active(w, seg, sol) else "inactive"
        print(
            f"OSQP with limits ({label:8s}), same     {same:8.3f} ms   (target <= 5 ms; "
            f"{sol.iterations} QP solve(s); limits {state})"
        )
    per, its, active = [], [], 0
    for _ in range(40):
        wo = rng.uniform([0, 0, 1], [50, 50, 45], (N_WAYPOINTS, 3))
        t0 = time.perf_counter()
        s = stretch_until_feasible(qp, wo, velocity_ramp_times(wo, LIMITS), factor=1.05)
        per.append((time.perf_counter() - t0) * 1e3)
        its.append(s.iterations)
        active += limits_active(wo, s.trajectory.segment_times, s)
    print(
        f"OSQP, 40 other problems (ramp times,    {statistics.median(per):8.3f} ms   median, "
        f"p90 {np.percentile(per, 90):.1f} ms;"
    )
    print(
        f"  stretched x1.05 until feasible)       limits active in {active}/40, "
        f"solves median {statistics.median(its):.0f}"
    )

    topp = TimeOptimal(LIMITS, gridpoints=100)
    res = topp.retime(scaled.trajectory)
    topp_ms = median_ms(lambda: topp.retime(scaled.trajectory), 30)
    print(
        f"TOPP-RA retime, 100 gridpoints          {topp_ms:8.3f} ms   (target <= 3 ms; "
        f"{res.attempts} toppra run(s) incl. exact check; gap {res.gap:.3f})"
    )
    single = _single_toppra_run_ms(topp, scaled.trajectory)
    print(f"  one toppra run (setup + solve)        {single:8.3f} ms")
    ok = check_dynamics(res.trajectory, LIMITS).ok and check_dynamics(sol.trajectory, LIMITS).ok
    print(f"  all results pass check_dynamics: {ok}")
    print()

    ours = gen.solve(w, times).trajectory
    our_cost = snap_cost(lambda t: ours(t, 4), ours.knot_times)
    try:
        import minsnap_trajectories as ms
    except ImportError:
        print("minsnap-trajectories not installed (dev extra): comparison skipped")
        return 0
    knots = np.concatenate([[0.0], np.cumsum(times)])
    zero = np.zeros(3)
    refs = [ms.Waypoint(time=0.0, position=w[0], velocity=zero, acceleration=zero, jerk=zero)]
    refs += [ms.Waypoint(time=float(knots[i]), position=w[i]) for i in range(1, N_WAYPOINTS - 1)]
    refs.append(
        ms.Waypoint(
            time=float(knots[-1]), position=w[-1], velocity=zero, acceleration=zero, jerk=zero
        )
    )

    def theirs():
        return ms.generate_trajectory(
            refs, degree=9, idx_minimized_orders=4, num_continuous_orders=5, algorithm="closed-form"
        )

    their_ms = median_ms(theirs, 50)
    poly = theirs()
    their_cost = snap_cost(lambda t: ms.compute_trajectory_derivatives(poly, t, 5)[4], knots)
    print(
        f"minsnap-trajectories {getattr(ms, '__version__', '0.3')} closed form        "
        f"{their_ms:8.3f} ms"
    )
    print(
        f"ipp-opt closed form                     {cf_ms:8.3f} ms   "
        f"-> {their_ms / cf_ms:.1f}x faster"
    )
    print(
        f"snap cost ∫|snap|² dt (same integrator): ipp-opt {our_cost:.9g}, "
        f"minsnap-trajectories {their_cost:.9g} (ratio {our_cost / their_cost:.9f})"
    )
    return 0


def _single_toppra_run_ms(topp: TimeOptimal, traj) -> float:
    """One TOPP-RA parametrisation on the same arc-length grid (no verification)."""
    from toppra.algorithm import TOPPRA

    from ipp_opt.trajectory.retime import _tangent_curvature

    t_grid, r = topp.grid(traj)
    tan, curv = _tangent_curvature(traj, t_grid)
    path_cls, speed_cls, accel_cls = topp._classes
    path = path_cls(r, traj(t_grid), tan, curv)

    def run():
        inst = TOPPRA(
            [
                speed_cls(np.full(r.size, LIMITS.max_speed)),
                accel_cls(np.full(r.size, LIMITS.max_accel), LIMITS.max_accel, topp.accel_sides),
            ],
            path,
            gridpoints=r,
            solver_wrapper="seidel",
            parametrizer="ParametrizeConstAccel",
        )
        return inst.compute_trajectory(0.0, 0.0)

    return median_ms(run, 30)


if __name__ == "__main__":
    sys.exit(main())
