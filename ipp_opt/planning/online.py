"""The online planner: a stepping interface a flight stack calls (seed Alg. 1, one replan a
call), and the replan records it returns.

:class:`OnlinePlanner` owns the map (the belief, log-odds), the mission's constraint list
and the planner's random streams.  A flight loop alternates two calls:

* :meth:`OnlinePlanner.observe` with each classified image — a
  :class:`~ipp_opt.sensor.Measurement` (cells and their log-odds increments) or a
  :class:`ClassifiedImage` (the camera pose and, per cell of its footprint, weed /
  non-weed labels or weed probabilities);
* :meth:`OnlinePlanner.plan` with the UAV's state (position, velocity, acceleration,
  optionally jerk) at mission time ``t``; it returns a :class:`PlanStep`: the trajectory
  to fly now (local time 0 = mission time ``t``, checked against every constraint of
  the mission), the seconds to fly it before the next replan, the whole plan and the
  replan's record.

Randomness: ``SeedSequence(seed).spawn(4)`` gives the streams truth, noise, plan,
objective (:func:`mission_streams`, in this order; replan ``k`` gets the ``k``-th child of
plan and of objective, and its parts draw from named streams of the plan child,
:mod:`ipp_opt.planning.streams`); the planner uses the last two exactly
as :func:`~ipp_opt.planning.mission.run_mission` does, so a simulated mission stepped by
hand is the same mission, bit for bit (run_mission is this planner plus a simulated
camera that uses the first two).

Fallback: when a replan raises :class:`PlanningError` (no flyable plan from a moving
state), the step flies the rest of the previous plan (checked when it was planned; it
assumes the UAV flew the previous step as planned) and the record says so; with no
previous plan the error is raised.

Frames and units: the field frame (x east, y north, z up from the ground, metres, origin
at the field's south-west corner), seconds of mission time from t = 0.  Logging: one
record per replan on the ``"ipp_opt.planning.mission"`` logger (INFO; WARNING on a
fallback), its ``replan`` attribute the :class:`ReplanRecord`.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ipp_opt._threads import BLAS_THREADS, limited
from ipp_opt.constraints import Constraint, check
from ipp_opt.planning.context import Workspace
from ipp_opt.planning.flyable import PlanningError
from ipp_opt.sensor import Measurement
from ipp_opt.trajectory import BoundaryState, Trajectory

TIME_EPS = 1e-9  # seconds: two times closer than this are the same instant
STREAMS = ("truth", "noise", "plan", "objective")  # SeedSequence(seed).spawn(4), in order
REPLAN_LOGGER = "ipp_opt.planning.mission"  # where replan records have always gone

log = logging.getLogger(REPLAN_LOGGER)


def mission_streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """The mission's four independent streams of ``seed``, by name (:data:`STREAMS`):
    ``truth`` (the simulated field), ``noise`` (the simulated sensor), ``plan`` (one child
    per replan: the replan's generator, whose parts draw from named streams of it,
    :mod:`ipp_opt.planning.streams`), ``objective`` (one child per replan for the
    objective's draws)."""
    seed = check_seed(seed)
    return dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True))


def check_seed(seed) -> int:
    """``seed`` as an int; ``ValueError`` unless it is a non-negative integer."""
    try:
        bad = isinstance(seed, bool) or int(seed) != seed or seed < 0
    except (TypeError, ValueError, OverflowError):
        bad = True
    if bad:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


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
class ClassifiedImage:
    """One classified camera image, as a flight stack has it.

    ``pose`` : (3,) m, the camera's position (x, y, altitude above ground) in the field
    frame when the image was taken; it fixes the footprint (the cells seen,
    :meth:`ipp_opt.sensor.Camera.windows`).  Exactly one of:

    ``labels`` : bool (or 0/1) array, True = weed — of the footprint's shape
        ``(iy1 - iy0, ix1 - ix0)``, or of the field's ``(ny, nx)`` (only the footprint's
        cells are used); each cell gains the classifier's log-odds at that altitude
        (seed Eq. 2: ``log(tp/fp)`` for weed, ``log((1-tp)/(1-fp))`` otherwise);
    ``probabilities`` : float array in [0, 1], P(weed) per cell from a classifier
        calibrated on a uniform prior, same shapes; each cell gains ``logit(p)``
        (0 and 1 are capped at the belief's clamp).
    """

    pose: np.ndarray
    labels: np.ndarray | None = None
    probabilities: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PlanStep:
    """One replan's outcome, for the flight stack.

    ``t`` : mission time (s) of the replan.  ``trajectory`` : what to fly now, local time
    0 = mission time ``t`` (the plan truncated to its execution time and the budget;
    checked exactly against every constraint of the mission).  ``execute_s`` : its
    duration, the seconds to fly before the next replan.  ``plan`` : the planner's
    :class:`~ipp_opt.planning.planner.PlanResult` (``plan.trajectory`` may go on past
    ``execute_s``; its greedy and optimised waypoints and lattice feed the replay).
    ``record`` : the :class:`ReplanRecord`.  ``final`` : True when the mission ends with
    this piece (the budget is spent or the planner has nothing more to plan).
    ``fallback`` : True when the previous plan's rest is flown (a replan failed).
    """

    t: float
    trajectory: Trajectory
    execute_s: float
    plan: object
    record: ReplanRecord
    final: bool
    fallback: bool = False

    def end_state(self) -> BoundaryState:
        """The state (position to jerk) at the end of :attr:`trajectory`, where the next
        replan starts if the UAV flew it."""
        return BoundaryState.from_trajectory(self.trajectory, self.trajectory.duration)


@dataclass(frozen=True, eq=False)
class ReplanTrace:
    """What one replan saw and chose, for a replay (:func:`trace`).

    ``t`` : mission time (s).  ``belief`` : (ny, nx) float32 log-odds of the map before
    the replan.  ``lattice`` : (M, 3) m, the candidate viewpoints (None: the formulation
    has none, e.g. the lawnmower).  ``greedy`` : (H, 3) m, the greedy viewpoints
    (None without).  ``optimised`` : (H', 3) m, the optimiser's (or refinement's)
    viewpoints when they differ from greedy's, else None.  ``waypoints`` : (H'', 3) m,
    those of the plan flown (the lawnmower's corners).  ``path`` : which was flown
    (``status["path"]``: "greedy", "optimised", either with "-retimed" (a gate's second
    timing) or a shrunk plan's "optimised-<a>", a safe plan's kind, or "fallback").
    ``piece`` : the trajectory flown (local time 0 = ``t``).
    """

    t: float
    belief: np.ndarray
    lattice: np.ndarray | None
    greedy: np.ndarray | None
    optimised: np.ndarray | None
    waypoints: np.ndarray
    path: str
    piece: Trajectory


def trace(step: PlanStep, belief_before) -> ReplanTrace:
    """The :class:`ReplanTrace` of ``step``, the map before it being ``belief_before``
    ((ny, nx) log-odds, stored as float32)."""
    plan = step.plan

    def arr(name):
        v = None if step.fallback else getattr(plan, name, None)
        return None if v is None else np.asarray(v, float).reshape(-1, 3)

    return ReplanTrace(
        t=step.t,
        belief=np.asarray(belief_before, np.float32),
        lattice=arr("lattice"),
        greedy=arr("greedy_waypoints"),
        optimised=arr("optimised_waypoints"),
        waypoints=np.asarray(plan.waypoints, float).reshape(-1, 3),
        path="fallback" if step.fallback else str(plan.status.get("path", "-")),
        piece=step.trajectory,
    )


class OnlinePlanner:
    """The planner in a flight loop: :meth:`observe` images, :meth:`plan` from a state.

    Parameters
    ----------
    scenario : :class:`~ipp_opt.scenario.Scenario` — field, UAV limits, camera,
        classifier, budget; the belief starts from its prior.
    formulation : a formulation (``formulations.get(name)`` or your own).
    seed : non-negative int — the planner's random streams (:func:`mission_streams`).
    constraints : extra constraint objects added to the scenario's own; refused with a
        ``ValueError`` if the formulation cannot enforce them.
    """

    def __init__(self, scenario, formulation, seed: int = 0, constraints: Sequence = ()):
        streams = mission_streams(seed)
        self.scenario, self.formulation, self.seed = scenario, formulation, int(seed)
        self.constraints = mission_constraints(scenario, formulation, constraints)
        self._grid = scenario.belief()
        self._sensor = scenario.sensor
        self._replan = _Replanner(
            scenario,
            formulation,
            self.constraints,
            streams["plan"],
            streams["objective"],
        )
        self._t = -math.inf  # the last replan's mission time
        self._over = False
        self.images, self.replans = 0, 0

    @property
    def workspace(self):
        """The mission's :class:`~ipp_opt.planning.context.Workspace` (its caches, handed
        to every replan; ``None`` for a formulation whose ``plan`` takes none)."""
        return self._replan.kwargs.get("workspace")

    @property
    def belief(self):
        """The planner's map, an :class:`~ipp_opt.belief.OccupancyGrid` (log-odds);
        read it, do not change it (copy it to keep a snapshot)."""
        return self._grid

    def observe(self, image) -> Measurement:
        """Fuse one image into the map (seed Eq. 2) and return the measurement applied.

        ``image``: a :class:`~ipp_opt.sensor.Measurement` (a window inside the field and
        finite log-odds increments of the window's shape) or a :class:`ClassifiedImage`.
        Bad input raises ``ValueError`` naming the field and the value; the map is then
        unchanged."""
        m = self._measurement(image)
        self._grid.apply(m)
        self.images += 1
        return m

    def plan(self, state, t: float, first_image_s: float | None = None) -> PlanStep:
        """Replan from ``state`` at mission time ``t`` (s).

        ``state``: a :class:`~ipp_opt.trajectory.BoundaryState`, or a sequence
        ``(position, velocity, acceleration[, jerk])`` of (3,) arrays (m, m/s, m/s²,
        m/s³; field frame).  ``t``: not before the last replan, before the budget.
        ``first_image_s``: seconds until the camera's next image; default: the camera
        fires at 0, 1/f, 2/f, ... and every image was observed (``images / f - t``; if
        fewer were observed, the next instant of that schedule).
        """
        state, t = self._check_plan_args(state, t)
        if first_image_s is None:  # the camera's schedule 0, 1/f, 2/f, ...
            period = self.scenario.camera.period_s
            first_image_s = self.images * period - t
            if first_image_s < -TIME_EPS:  # fewer images observed than fired: the next one
                first_image_s = (-t) % period
        first_image_s = float(first_image_s)
        if not math.isfinite(first_image_s) or first_image_s < -TIME_EPS:
            raise ValueError(f"first_image_s must be a finite number >= 0, got {first_image_s!r}")
        with limited(BLAS_THREADS):
            plan, piece, fallback = self._replan(self._grid, state, t, first_image_s)
        report = check(piece, self.constraints)
        if not report.ok:  # cannot happen: every plan was checked; say so loudly if it does
            raise RuntimeError(
                f"{self.formulation.name}: plan at t = {t:.2f} s breaks its constraints: "
                f"{report.failures()}"
            )
        record = _record(plan, t, piece)
        self.replans += 1
        _log_replan(self.formulation.name, self.replans, record)
        final = bool(plan.final) or not self.scenario.budget_s - (t + piece.duration) > TIME_EPS
        self._t, self._over = t, final
        return PlanStep(t, piece, piece.duration, plan, record, final, fallback)

    def _check_plan_args(self, state, t) -> tuple[BoundaryState, float]:
        if self._over:
            raise ValueError("the mission is over: the last step was final (budget or plan spent)")
        if not isinstance(state, BoundaryState):
            try:
                state = BoundaryState(*state)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"state must be a BoundaryState or (position, velocity, acceleration"
                    f"[, jerk]) of (3,) arrays: {exc}"
                ) from None
        t = float(t)
        budget = self.scenario.budget_s
        if not math.isfinite(t) or t < 0 or t < self._t:
            raise ValueError(
                f"t must be a finite mission time >= 0 and >= the last replan's "
                f"({self._t:g} s), got {t!r}"
            )
        if not budget - t > TIME_EPS:
            raise ValueError(f"t = {t:g} s: the budget ({budget:g} s) is spent")
        return state, t

    def _measurement(self, image) -> Measurement:
        if isinstance(image, Measurement):
            return _checked_measurement(image, self._grid.shape)
        if isinstance(image, ClassifiedImage):
            return _classified(self._sensor, image, self._grid.clamp)
        raise ValueError(
            f"observe takes a Measurement or a ClassifiedImage, got {type(image).__name__}"
        )


def _checked_measurement(m: Measurement, shape) -> Measurement:
    """``m`` if its window lies in the grid of ``shape`` and its increments fit it."""
    ny, nx = shape
    try:
        iy0, iy1, ix0, ix1 = (int(v) for v in m.window)
        ok = list(m.window) == [iy0, iy1, ix0, ix1]
    except (TypeError, ValueError):
        ok = False
    if not ok or not (0 <= iy0 <= iy1 <= ny and 0 <= ix0 <= ix1 <= nx):
        raise ValueError(
            f"measurement.window must be integers [iy0, iy1, ix0, ix1] with "
            f"0 <= iy0 <= iy1 <= {ny} and 0 <= ix0 <= ix1 <= {nx}, got {m.window!r}"
        )
    inc = np.asarray(m.logodds)
    if inc.shape != (iy1 - iy0, ix1 - ix0) or inc.dtype.kind not in "fiu":
        raise ValueError(
            f"measurement.logodds must be a numeric array of the window's shape "
            f"{(iy1 - iy0, ix1 - ix0)}, got {inc.dtype} of shape {inc.shape}"
        )
    if not np.all(np.isfinite(inc)):
        raise ValueError("measurement.logodds must be finite, got NaN or infinity")
    h = float(m.altitude)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"measurement.altitude must be > 0 m, got {m.altitude!r}")
    return m


def _classified(sensor, image: ClassifiedImage, clamp: float) -> Measurement:
    """The measurement of a classified image (its pose, labels or probabilities)."""
    given = [k for k in ("labels", "probabilities") if getattr(image, k) is not None]
    if len(given) != 1:
        raise ValueError(
            f"a ClassifiedImage needs exactly one of labels, probabilities, got {given or 'none'}"
        )
    name = given[0]
    window, h = sensor.window(image.pose)
    iy0, iy1, ix0, ix1 = window
    values = np.asarray(getattr(image, name))
    if values.shape == sensor.field.shape:
        values = values[iy0:iy1, ix0:ix1]
    elif values.shape != (iy1 - iy0, ix1 - ix0):
        raise ValueError(
            f"image.{name} must have the footprint's shape {(iy1 - iy0, ix1 - ix0)} "
            f"(cells [{iy0}:{iy1}, {ix0}:{ix1}] seen from {np.round(image.pose, 3).tolist()}) "
            f"or the field's {sensor.field.shape}, got {values.shape}"
        )
    if name == "labels":
        return sensor.from_labels(image.pose, values)
    return sensor.from_probabilities(image.pose, values, clamp)


def mission_constraints(scenario, formulation, extra) -> tuple:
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
    if extra and not refused and not takes_constraints(formulation.plan):
        refused = tuple(f"{c.name}: {name}.plan() takes no constraints" for c in extra)
    if refused:
        raise ValueError(f"{name} cannot enforce these constraints: " + "; ".join(refused))
    return out


def takes_constraints(plan) -> bool:
    """Whether ``plan`` accepts a ``constraints`` keyword (older formulations do not:
    they plan with the scenario's own)."""
    return takes_keyword(plan, "constraints")


def takes_keyword(plan, name: str) -> bool:
    """Whether ``plan`` accepts the keyword ``name`` (or any keyword)."""
    try:
        params = inspect.signature(plan).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == name or p.kind is p.VAR_KEYWORD for p in params)


class _Replanner:
    """The replans: each call plans from the state reached (or, when that raises
    :class:`PlanningError`, keeps flying the rest of the previous plan) and returns
    ``(plan, piece, fallback)``: the plan, the piece of it to fly now (to its
    ``execute_s`` or the budget) and whether it is the previous plan's rest.  The
    mission's :class:`~ipp_opt.planning.context.Workspace` (its caches, made here once)
    goes into every replan of a formulation that takes one."""

    def __init__(self, scenario, formulation, constraints, plan_seq, objective_seq) -> None:
        self.scenario, self.formulation = scenario, formulation
        self.plan_seq, self.objective_seq = plan_seq, objective_seq
        self.kwargs = {"constraints": constraints} if takes_constraints(formulation.plan) else {}
        if takes_keyword(formulation.plan, "workspace"):
            self.kwargs["workspace"] = Workspace()
        self.previous, self.remainder = None, None  # the last plan and what is left of it

    def __call__(self, grid, state, t: float, first_image_s: float):
        wall = time.perf_counter()
        fallback = False
        try:
            # replan k draws from child k of the plan and of the objective streams: a
            # replan that draws more leaves the later ones' draws unchanged, and the
            # objective's draws are common across formulations
            plan_rng = np.random.default_rng(self.plan_seq.spawn(1)[0])
            objective_rng = np.random.default_rng(self.objective_seq.spawn(1)[0])
            plan = self.formulation.plan(
                self.scenario,
                grid,
                state,
                t,
                first_image_s,
                plan_rng,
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
            rest, fallback = self.remainder, True
        run_s = min(plan.execute_s, self.scenario.budget_s - t)
        piece = rest.truncate(run_s) if run_s < rest.duration - TIME_EPS else rest
        self.remainder = (
            rest.between(piece.duration, rest.duration)
            if (rest.duration - piece.duration > TIME_EPS)
            else None
        )
        self.previous = plan
        return plan, piece, fallback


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
