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
import inspect
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ipp_opt.constraints import Constraint, check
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
    constraints: Sequence = (),
) -> MissionResult:
    """Fly one mission of ``formulation`` on ``scenario``.

    Parameters
    ----------
    seed : int — the mission's only source of randomness.
    truth : (ny, nx) bool, optional — a given ground truth instead of one drawn
        from ``scenario.weeds``.
    progress : called with the mission time (s) after each executed piece.
    constraints : extra constraints (e.g. ``JerkNorm(2.0)``, another ``NoFlyZone``)
        added to the scenario's own (:attr:`Scenario.constraints`: speed and
        acceleration norms, the field boundary with the altitude range, the no-fly
        zones).  The list is built once, here, and handed to every replan; every flown
        piece is checked against all of it.  A constraint the formulation cannot
        enforce is refused before the mission starts (``ValueError`` naming it).
    """
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    mission_constraints = _mission_constraints(scenario, formulation, constraints)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=BLAS_THREADS):
        return _fly(scenario, formulation, int(seed), truth, progress, mission_constraints)


def _mission_constraints(scenario, formulation, extra) -> tuple:
    """The mission's constraint list: the scenario's own, then ``extra``; refuses (with a
    ``ValueError`` naming them) constraints the formulation does not enforce."""
    extra = tuple(extra)
    for c in extra:
        if not isinstance(c, Constraint):
            raise ValueError(
                f"constraints must be constraint objects (ipp_opt.constraints: name, kind, "
                f"excess, penalty), got {c!r}"
            )
    out = tuple(scenario.constraints) + extra
    name = getattr(formulation, "name", type(formulation).__name__)
    start = np.asarray(scenario.start.position, float)[None, :]
    for c in extra:
        if c.kind == "geometric" and hasattr(c, "admits") and not c.admits(start).all():
            raise ValueError(
                f"the mission starts at {start[0].tolist()}, which {c.name} does not admit"
            )
    judge = getattr(formulation, "unenforceable", None)
    if judge is not None:
        refused = judge(scenario, out)
    elif extra:  # a formulation that cannot say what it enforces gets the scenario's only
        refused = tuple(f"{c.name}: the formulation cannot say it enforces it" for c in extra)
    else:
        refused = ()
    if extra and not refused and not _takes_constraints(formulation.plan):
        refused = tuple(f"{c.name}: {name}.plan() takes no constraints" for c in extra)
    if refused:
        raise ValueError(f"{name} cannot enforce these constraints: " + "; ".join(refused))
    return out


def _takes_constraints(plan) -> bool:
    """Whether ``plan`` accepts a ``constraints`` keyword (older formulations do not:
    they plan with the scenario's own)."""
    try:
        params = inspect.signature(plan).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "constraints" or p.kind is p.VAR_KEYWORD for p in params)


class _Camera:
    """The mission's camera and map: the belief, and one metrics row, flown distance and
    pose per image (the camera fires at t = 0, 1/f, 2/f, ...)."""

    def __init__(self, scenario, truth: np.ndarray, noise_rng: np.random.Generator) -> None:
        self.grid = scenario.belief()
        self.truth, self.sensor, self.rng = truth, scenario.sensor, noise_rng
        self.thresholds = scenario.thresholds
        self.period, self.budget = scenario.camera.period_s, scenario.budget_s
        self.metrics: list[MapMetrics] = []
        self.distance: list[float] = []
        self.images: list[tuple] = []
        self.n_img, self.dist = 0, 0.0

    @property
    def next_image(self) -> float:
        """Mission time (s) of the next image."""
        return self.n_img * self.period

    def row(self, t: float) -> MapMetrics:
        th = self.thresholds
        return map_metrics(self.grid, self.truth, t, th.non_weed, th.weed)

    def shoot(self, t: float, pose, dist: float) -> None:
        """One image at mission time ``t`` from ``pose`` ((3,), m)."""
        self.grid.apply(self.sensor.observe(self.truth, pose, self.rng))
        self.images.append((t, *pose))
        self.metrics.append(self.row(t))
        self.distance.append(dist)
        self.n_img += 1

    def fly(self, piece: Trajectory, t: float) -> None:
        """The images in ``(t, t + piece.duration]`` (not after the budget), and the
        distance along the piece."""
        ts, ps, _, _ = piece.sample(50.0)
        seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ps, axis=0), axis=1))])
        while (
            self.next_image <= t + piece.duration + TIME_EPS
            and self.next_image <= self.budget + TIME_EPS
        ):
            local = min(max(self.next_image - t, 0.0), piece.duration)
            pose = piece(np.array([local]))[0]
            self.shoot(self.next_image, pose, self.dist + float(np.interp(local, ts, seg)))
        self.dist += float(seg[-1])

    def finish(self, t: float) -> None:
        """A last metrics row at the end of the flight if no image fell there."""
        if not self.metrics or self.metrics[-1].t < t - TIME_EPS:
            self.metrics.append(self.row(t))
            self.distance.append(self.dist)


def _fly(scenario, formulation, seed: int, truth, progress, constraints) -> MissionResult:
    """The body of :func:`run_mission` (arguments checked, threads limited)."""
    wall0 = time.perf_counter()
    # the first three children are the streams of before the objective had its own
    truth_seq, noise_seq, plan_seq, objective_seq = np.random.SeedSequence(int(seed)).spawn(4)
    truth_rng, noise_rng, plan_rng = (
        np.random.default_rng(s) for s in (truth_seq, noise_seq, plan_seq)
    )
    truth = _truth(scenario, truth, truth_rng)
    camera = _Camera(scenario, truth, noise_rng)
    budget = scenario.budget_s
    start = scenario.start
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    replan = _Replanner(scenario, formulation, constraints, plan_rng, objective_seq)
    log.debug(
        "%s seed %d: mission of %g s starts at %s",
        formulation.name,
        seed,
        budget,
        np.round(state.position, 2).tolist(),
    )
    camera.shoot(0.0, state.position, 0.0)
    t, flown, records = 0.0, [], []
    while budget - t > TIME_EPS:
        plan, piece = replan(camera.grid, state, t, camera.next_image - t)
        report = check(piece, constraints)
        if not report.ok:  # cannot happen: every plan was checked; say so loudly if it does
            raise RuntimeError(
                f"{formulation.name}: plan at t = {t:.2f} s breaks its constraints: "
                f"{report.failures()}"
            )
        camera.fly(piece, t)
        flown.append(piece)
        records.append(_record(plan, t, piece))
        _log_replan(formulation.name, len(records), records[-1])
        t += piece.duration
        state = BoundaryState.from_trajectory(piece, piece.duration)  # jerk included
        if progress is not None:
            progress(t)
        if plan.final:
            break
    camera.finish(t)
    return _result(formulation, seed, scenario, camera, flown, records, t, wall0)


def _truth(scenario, truth, rng: np.random.Generator) -> np.ndarray:
    """The mission's ground truth: ``truth`` checked, or one drawn with ``rng``."""
    if truth is None:
        truth = scenario.sample_truth(rng)
    truth = np.asarray(truth, dtype=bool)
    if truth.shape != scenario.field.shape:
        raise ValueError(
            f"truth shape {truth.shape} does not match the field {scenario.field.shape}"
        )
    return truth


class _Replanner:
    """The mission's replans: each call plans from the state reached (or, when that
    raises :class:`PlanningError`, keeps flying the rest of the previous plan) and
    returns ``(plan, piece)``: the plan and the piece of it to fly now (to its
    ``execute_s`` or the budget)."""

    def __init__(self, scenario, formulation, constraints, plan_rng, objective_seq) -> None:
        self.scenario, self.formulation = scenario, formulation
        self.plan_rng, self.objective_seq = plan_rng, objective_seq
        self.kwargs = {"constraints": constraints} if _takes_constraints(formulation.plan) else {}
        self.previous, self.remainder = None, None  # the last plan and what is left of it

    def __call__(self, grid, state, t: float, first_image_s: float):
        wall = time.perf_counter()
        try:
            # replan k draws its objective from child k: common across formulations
            objective_rng = np.random.default_rng(self.objective_seq.spawn(1)[0])
            plan = self.formulation.plan(
                self.scenario,
                grid,
                state,
                t,
                first_image_s,
                self.plan_rng,
                objective_rng=objective_rng,
                **self.kwargs,
            )
            rest = plan.trajectory
        except PlanningError as exc:
            # keep flying the last plan, already checked; replan at its end
            if self.remainder is None:
                raise
            plan = dataclasses.replace(
                self.previous,
                wall_s=time.perf_counter() - wall,
                evaluations=0,
                execute_s=self.remainder.duration,
                status={"fallback": f"continued the previous plan: {exc}", "dynamics": "ok"},
            )
            rest = self.remainder
        run_s = min(plan.execute_s, self.scenario.budget_s - t)
        piece = rest.truncate(run_s) if run_s < rest.duration - TIME_EPS else rest
        self.remainder = (
            rest.between(piece.duration, rest.duration)
            if (rest.duration - piece.duration > TIME_EPS)
            else None
        )
        self.previous = plan
        return plan, piece


def _record(plan, t: float, piece: Trajectory) -> ReplanRecord:
    """The replan record of ``plan``, made at mission time ``t``, of which ``piece`` flew."""
    return ReplanRecord(
        t=t,
        wall_s=plan.wall_s,
        evaluations=plan.evaluations,
        objective=plan.objective,
        objective_before=plan.objective_before,
        objective_after=plan.objective_after,
        executed_s=piece.duration,
        status=dict(plan.status),
    )


def _result(formulation, seed, scenario, camera: _Camera, flown, records, t, wall0):
    """The finished mission (and its DEBUG record)."""
    wall_s = time.perf_counter() - wall0
    log.debug(
        "%s seed %d: mission done, %d replans, %.1f s flown, %d images, entropy %.1f bits, "
        "wall %.2f s",
        formulation.name,
        seed,
        len(records),
        t,
        len(camera.images),
        camera.metrics[-1].entropy_bits,
        wall_s,
    )
    return MissionResult(
        formulation=formulation.name,
        seed=int(seed),
        budget_s=scenario.budget_s,
        trajectory=Trajectory.concatenate(flown),
        metrics=tuple(camera.metrics),
        distance_m=np.array(camera.distance),
        images=np.array(camera.images, dtype=float).reshape(-1, 4),
        replans=tuple(records),
        truth=camera.truth,
        logodds=camera.grid.logodds.copy(),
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
