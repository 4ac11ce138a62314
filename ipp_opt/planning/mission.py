"""Missions: alternate replanning and execution until the budget is spent.

One seed fixes everything: ``SeedSequence(seed)`` is split into independent
generators for the ground truth, the sensor noise, the planner and the objective's
draws, so every formulation run with the same seed maps the *same* field, with noise
from the same generator — comparisons between formulations are paired by field (which
cell gets which noise draw depends on the path flown).  The objective's draws (the
time-varying objective's choice, seed Alg. 1 line 3) are common random numbers too:
replan ``k`` gets the ``k``-th child of the objective stream, whatever the optimiser
consumed before, so two formulations at replan ``k`` at the same time face the same
objective.

Execution: the camera fires every ``1 / frequency`` seconds of mission time
(from t = 0); each image updates the belief with a noisy measurement drawn from
the ground truth.  Each plan is flown for its ``execute_s`` (or to the budget),
and the next plan starts from the position, velocity and acceleration reached,
so the flown path is smooth (continuous through jerk).  Every flown piece passes
the exact dynamics check and stays in the field and the altitude range (exact
extrema); a piece that would not raises ``RuntimeError`` instead of being flown.
If a replan raises :class:`PlanningError` (no flyable plan from a moving state),
the mission keeps flying what is left of the previous plan, which was checked
(and ends at rest with an ``end="rest"`` generator), and replans at its end; the
replan record says so.

Logging: each replan emits one record on the ``"ipp_opt.planning.mission"`` logger (a
child of ``"ipp_opt"``) — INFO, or WARNING when the mission had to keep flying the
previous plan — with the mission time, wall time, the path flown (greedy or optimised),
its timing and repair; the record's ``replan`` attribute holds the :class:`ReplanRecord`.
The start and the end of a mission are DEBUG records.  The library only adds a
``NullHandler``: where the records go is the application's choice.

Threads: a mission runs with one BLAS/OpenMP thread (threadpoolctl), restored on return:
the planner's linear algebra is on small matrices, where more threads only cost time.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ipp_opt.constraints import check, for_scenario
from ipp_opt.metrics import MapMetrics, map_metrics
from ipp_opt.planning.flyable import PlanningError
from ipp_opt.trajectory import BoundaryState, Trajectory

TIME_EPS = 1e-9  # seconds: two times closer than this are the same instant
BLAS_THREADS = 1  # the planner's matrices are small: more threads only add overhead

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ReplanRecord:
    """What one replan did: mission time ``t`` (s), ``wall_s``, ``evaluations``,
    ``objective``, ``objective_before``/``objective_after`` (utility of the greedy
    and of the flown path), ``executed_s`` (seconds flown of it), ``status``."""

    t: float
    wall_s: float
    evaluations: int
    objective: str
    objective_before: float
    objective_after: float
    executed_s: float
    status: dict

    def as_dict(self) -> dict:
        return {
            "t": self.t,
            "wall_s": self.wall_s,
            "evaluations": self.evaluations,
            "objective": self.objective,
            "objective_before": _json_float(self.objective_before),
            "objective_after": _json_float(self.objective_after),
            "executed_s": self.executed_s,
            "status": {k: _json_value(v) for k, v in self.status.items()},
        }


@dataclass(frozen=True, eq=False)
class MissionResult:
    """A finished mission.

    ``trajectory``: the flown path (starts at t = 0); ``metrics``: one row
    after each image (the camera fires at t = 0, 1/f, 2/f, ...), and a last one
    at the end of the flight if no image fell there; ``distance_m``: (len(metrics),) distance
    flown at each row's time; ``images``: (K, 4) ``[t, x, y, z]`` of every
    image; ``replans``: one record per replan; ``truth``: (ny, nx) bool;
    ``logodds``: (ny, nx) final belief; ``wall_s``: total wall time.
    """

    formulation: str
    seed: int
    budget_s: float
    trajectory: Trajectory
    metrics: tuple[MapMetrics, ...]
    distance_m: np.ndarray
    images: np.ndarray
    replans: tuple[ReplanRecord, ...]
    truth: np.ndarray
    logodds: np.ndarray
    wall_s: float

    @property
    def final(self) -> MapMetrics:
        return self.metrics[-1]

    def series(self) -> dict[str, np.ndarray]:
        """The metrics as columns: ``t, entropy_bits, classification_rate,
        precision, recall, f1, f2, distance_m``."""
        cols = {
            k: np.array([getattr(m, k) for m in self.metrics])
            for k in ("t", "entropy_bits", "classification_rate", "precision", "recall", "f1", "f2")
        }
        cols["distance_m"] = np.asarray(self.distance_m)
        return cols


def run_mission(
    scenario,
    formulation,
    seed: int = 0,
    truth: np.ndarray | None = None,
    progress: Callable[[float], None] | None = None,
) -> MissionResult:
    """Fly one mission of ``formulation`` on ``scenario``.

    Parameters
    ----------
    seed : int — the mission's only source of randomness.
    truth : (ny, nx) bool, optional — a given ground truth instead of one drawn
        from ``scenario.weeds``.
    progress : called with the mission time (s) after each executed piece.
    """
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=BLAS_THREADS):
        return _fly(scenario, formulation, int(seed), truth, progress)


def _fly(scenario, formulation, seed: int, truth, progress) -> MissionResult:
    """The body of :func:`run_mission` (arguments checked, threads limited)."""
    wall0 = time.perf_counter()
    # the first three children are the streams of before the objective had its own
    truth_seq, noise_seq, plan_seq, objective_seq = np.random.SeedSequence(int(seed)).spawn(4)
    truth_rng, noise_rng, plan_rng = (
        np.random.default_rng(s) for s in (truth_seq, noise_seq, plan_seq)
    )
    if truth is None:
        truth = scenario.sample_truth(truth_rng)
    truth = np.asarray(truth, dtype=bool)
    if truth.shape != scenario.field.shape:
        raise ValueError(
            f"truth shape {truth.shape} does not match the field {scenario.field.shape}"
        )
    budget = scenario.budget_s
    period = scenario.camera.period_s
    sensor = scenario.sensor
    th = scenario.thresholds
    grid = scenario.belief()
    start = scenario.start
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    constraints = for_scenario(scenario)

    def row(t):
        return map_metrics(grid, truth, t, th.non_weed, th.weed)

    metrics = []
    distance = []
    images = []

    def shoot(t, pose, dist):
        grid.apply(sensor.observe(truth, pose, noise_rng))
        images.append((t, *pose))
        metrics.append(row(t))
        distance.append(dist)

    log.debug(
        "%s seed %d: mission of %g s starts at %s",
        formulation.name,
        seed,
        budget,
        np.round(state.position, 2).tolist(),
    )
    shoot(0.0, state.position, 0.0)
    t, flown, records, n_img, dist = 0.0, [], [], 1, 0.0
    previous, remainder = None, None  # the last plan and what is left of it
    while budget - t > TIME_EPS:
        next_image = n_img * period
        wall = time.perf_counter()
        try:
            # replan k draws its objective from child k: common across formulations
            objective_rng = np.random.default_rng(objective_seq.spawn(1)[0])
            plan = formulation.plan(
                scenario, grid, state, t, next_image - t, plan_rng, objective_rng=objective_rng
            )
            rest = plan.trajectory
        except PlanningError as exc:
            # keep flying the last plan, already checked; replan at its end
            if remainder is None:
                raise
            plan = dataclasses.replace(
                previous,
                wall_s=time.perf_counter() - wall,
                evaluations=0,
                execute_s=remainder.duration,
                status={"fallback": f"continued the previous plan: {exc}", "dynamics": "ok"},
            )
            rest = remainder
        run_s = min(plan.execute_s, budget - t)
        piece = rest.truncate(run_s) if run_s < rest.duration - TIME_EPS else rest
        remainder = (
            rest.between(piece.duration, rest.duration)
            if (rest.duration - piece.duration > TIME_EPS)
            else None
        )
        previous = plan
        report = check(piece, constraints)
        if not report.ok:  # cannot happen: every plan was checked; say so loudly if it does
            raise RuntimeError(
                f"{formulation.name}: plan at t = {t:.2f} s breaks its constraints: "
                f"{report.failures()}"
            )
        # images in (t, t + run_s], and distance along the piece
        ts, ps, _, _ = piece.sample(50.0)
        seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ps, axis=0), axis=1))])
        while (
            n_img * period <= t + piece.duration + TIME_EPS and n_img * period <= budget + TIME_EPS
        ):
            ti = n_img * period
            local = min(max(ti - t, 0.0), piece.duration)
            shoot(ti, piece(np.array([local]))[0], dist + float(np.interp(local, ts, seg)))
            n_img += 1
        dist += float(seg[-1])
        flown.append(piece)
        record = ReplanRecord(
            t=t,
            wall_s=plan.wall_s,
            evaluations=plan.evaluations,
            objective=plan.objective,
            objective_before=plan.objective_before,
            objective_after=plan.objective_after,
            executed_s=piece.duration,
            status=dict(plan.status),
        )
        records.append(record)
        _log_replan(formulation.name, len(records), record)
        t += piece.duration
        state = BoundaryState.from_trajectory(piece, piece.duration)  # jerk included
        if progress is not None:
            progress(t)
        if plan.final:
            break
    if not metrics or metrics[-1].t < t - TIME_EPS:
        metrics.append(row(t))
        distance.append(dist)
    wall_s = time.perf_counter() - wall0
    log.debug(
        "%s seed %d: mission done, %d replans, %.1f s flown, %d images, entropy %.1f bits, "
        "wall %.2f s",
        formulation.name,
        seed,
        len(records),
        t,
        len(images),
        metrics[-1].entropy_bits,
        wall_s,
    )
    return MissionResult(
        formulation=formulation.name,
        seed=int(seed),
        budget_s=budget,
        trajectory=Trajectory.concatenate(flown),
        metrics=tuple(metrics),
        distance_m=np.array(distance),
        images=np.array(images, dtype=float).reshape(-1, 4),
        replans=tuple(records),
        truth=truth,
        logodds=grid.logodds.copy(),
        wall_s=wall_s,
    )


def _log_replan(name: str, index: int, record: ReplanRecord) -> None:
    """One log record for one replan (INFO; WARNING when the previous plan was kept)."""
    status = record.status
    fallback = status.get("fallback")
    log.log(
        logging.WARNING if fallback else logging.INFO,
        "%s replan %d at t = %.1f s: wall %.2f s, %d evaluations, path %s, timing %s, "
        "repair %s, objective %.4g -> %.4g, flies %.1f s%s",
        name,
        index,
        record.t,
        record.wall_s,
        record.evaluations,
        status.get("path", "-"),
        status.get("timing", "-"),
        status.get("repair", "-"),
        record.objective_before,
        record.objective_after,
        record.executed_s,
        f" ({fallback})" if fallback else "",
        extra={"replan": record},
    )


def _json_float(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _json_value(v):
    if isinstance(v, bool | str) or v is None:
        return v
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return _json_float(v)
    return str(v)
