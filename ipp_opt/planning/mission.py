"""Missions: alternate replanning and execution until the budget is spent.

A mission is an :class:`~ipp_opt.planning.online.OnlinePlanner` fed by a simulated camera:
:func:`run_mission` draws a ground truth, flies each step the planner returns, and hands
it the noisy images the camera takes on the way.  Stepping the planner by hand with the
same camera gives the same mission, bit for bit (docs/online.md).

One seed fixes everything: ``SeedSequence(seed)`` is split into independent
generators for the ground truth, the sensor noise, the planner and the objective's
draws (:func:`~ipp_opt.planning.online.mission_streams`), so every formulation run with
the same seed maps the *same* field, with noise from the same generator — comparisons
between formulations are paired by field (which cell gets which noise draw depends on
the path flown).  The objective's draws (the time-varying objective's choice, seed
Alg. 1 line 3) are common random numbers too: replan ``k`` gets the ``k``-th child of
the objective stream, whatever the optimiser consumed before, so two formulations at
replan ``k`` at the same time face the same objective.  Likewise replan ``k`` plans with
the ``k``-th child of the plan stream, and inside it each part (sampled gains, optimiser,
acceptance rule) draws from a named stream of its own (:mod:`ipp_opt.planning.streams`):
a part or a replan that draws more leaves every other's draws unchanged.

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

Threads: a mission runs with one BLAS/OpenMP thread (:func:`ipp_opt._threads.limited`:
numpy's and scipy's through threadpoolctl, and CasADi's own OpenBLAS under IPOPT), restored
on return: the planner's linear algebra is on small matrices, where more threads only cost
time, and the bits do not depend on how the process started.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ipp_opt._threads import BLAS_THREADS, limited
from ipp_opt.metrics import MapMetrics, map_metrics
from ipp_opt.planning.online import (
    TIME_EPS,
    OnlinePlanner,
    ReplanRecord,
    ReplanTrace,
    check_seed,
    mission_streams,
    trace,
)
from ipp_opt.trajectory import BoundaryState, Trajectory

__all__ = ["TIME_EPS", "MissionResult", "ReplanRecord", "SimulatedCamera", "run_mission"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class MissionResult:
    """A finished mission.

    ``trajectory``: the flown path (starts at t = 0); ``metrics``: one row
    after each image (the camera fires at t = 0, 1/f, 2/f, ...), and a last one
    at the end of the flight if no image fell there; ``distance_m``: (len(metrics),) distance
    flown at each row's time; ``images``: (K, 4) ``[t, x, y, z]`` of every
    image; ``replans``: one record per replan; ``truth``: (ny, nx) bool;
    ``logodds``: (ny, nx) final belief; ``wall_s``: total wall time; ``replay``: one
    :class:`~ipp_opt.planning.online.ReplanTrace` per replan with ``replay=True``, else
    None; ``measurements``: with ``replay=True`` the
    :class:`~ipp_opt.sensor.Measurement` of every image (as ``images``), else None.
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
    replay: tuple[ReplanTrace, ...] | None = None
    measurements: tuple | None = None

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
    replay: bool = False,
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
    replay : keep a :class:`~ipp_opt.planning.online.ReplanTrace` per replan (the map
        before it as float32, the lattice, the greedy and optimised waypoints, the piece
        flown) in :attr:`MissionResult.replay`.
    """
    seed = check_seed(seed)
    planner = OnlinePlanner(scenario, formulation, seed, constraints)
    with limited(BLAS_THREADS):
        return _fly(scenario, planner, truth, progress, replay)


class SimulatedCamera:
    """The simulated camera of a mission: noisy images of a ground truth, fed to a
    planner's :meth:`~ipp_opt.planning.online.OnlinePlanner.observe`; one metrics row,
    flown distance and pose per image (the camera fires at t = 0, 1/f, 2/f, ...).

    ``planner``: the :class:`~ipp_opt.planning.online.OnlinePlanner` whose map it feeds;
    ``truth``: (ny, nx) bool; ``noise_rng``: the sensor's generator; ``keep``: keep
    every image's measurement in :attr:`measurements` (for a replay)."""

    def __init__(self, scenario, planner, truth, noise_rng: np.random.Generator, keep=False):
        self.planner = planner
        self.measurements: list | None = [] if keep else None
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
        return map_metrics(self.planner.belief, self.truth, t, th.non_weed, th.weed)

    def shoot(self, t: float, pose, dist: float) -> None:
        """One image at mission time ``t`` from ``pose`` ((3,), m)."""
        m = self.planner.observe(self.sensor.observe(self.truth, pose, self.rng))
        if self.measurements is not None:  # float32, as the replay file keeps them
            self.measurements.append(dataclasses.replace(m, logodds=m.logodds.astype(np.float32)))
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


def _fly(scenario, planner: OnlinePlanner, truth, progress, replay: bool) -> MissionResult:
    """The body of :func:`run_mission` (arguments checked, threads limited)."""
    wall0 = time.perf_counter()
    streams = mission_streams(planner.seed)
    truth = _truth(scenario, truth, np.random.default_rng(streams["truth"]))
    noise = np.random.default_rng(streams["noise"])
    camera = SimulatedCamera(scenario, planner, truth, noise, keep=replay)
    start = scenario.start
    state = BoundaryState(start.position, start.velocity, start.acceleration)
    log.debug(
        "%s seed %d: mission of %g s starts at %s",
        planner.formulation.name,
        planner.seed,
        scenario.budget_s,
        np.round(state.position, 2).tolist(),
    )
    camera.shoot(0.0, state.position, 0.0)
    t, flown, records, traces = 0.0, [], [], []
    while True:
        before = planner.belief.logodds.astype(np.float32) if replay else None
        step = planner.plan(state, t, camera.next_image - t)
        camera.fly(step.trajectory, t)
        flown.append(step.trajectory)
        records.append(step.record)
        if replay:
            traces.append(trace(step, before))
        t += step.execute_s
        state = step.end_state()  # jerk included
        if progress is not None:
            progress(t)
        if step.final:
            break
    camera.finish(t)
    return _result(planner, scenario, camera, flown, records, traces if replay else None, t, wall0)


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


def _result(planner, scenario, camera: SimulatedCamera, flown, records, traces, t, wall0):
    """The finished mission (and its DEBUG record)."""
    wall_s = time.perf_counter() - wall0
    name = planner.formulation.name
    log.debug(
        "%s seed %d: mission done, %d replans, %.1f s flown, %d images, entropy %.1f bits, "
        "wall %.2f s",
        name,
        planner.seed,
        len(records),
        t,
        len(camera.images),
        camera.metrics[-1].entropy_bits,
        wall_s,
    )
    return MissionResult(
        formulation=name,
        seed=planner.seed,
        budget_s=scenario.budget_s,
        trajectory=Trajectory.concatenate(flown),
        metrics=tuple(camera.metrics),
        distance_m=np.array(camera.distance),
        images=np.array(camera.images, dtype=float).reshape(-1, 4),
        replans=tuple(records),
        truth=camera.truth,
        logodds=planner.belief.logodds.copy(),
        wall_s=wall_s,
        replay=None if traces is None else tuple(traces),
        measurements=None if traces is None else tuple(camera.measurements),
    )
