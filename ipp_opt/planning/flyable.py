"""Making a path flyable: exact timing, repairs, and the safe fallbacks.

A planned path is a list of knots (the UAV's position, then viewpoints).  To be
handed out it must meet every constraint of the mission *exactly*
(:mod:`ipp_opt.constraints`: the speed and acceleration limits, the field boundary
and altitude range, the no-fly zones; polynomial roots, not samples).  This module
holds the steps that get there, tried in order:

0. **route**: where the straight line between two knots crosses a no-fly zone or
   leaves a non-convex boundary, the corners of the shortest clear detour are
   inserted as knots (:mod:`ipp_opt.planning.routing`; nothing on the plain
   rectangle);
1. **timing** of the generator's solution through the knots: uniform time
   scaling (:func:`~ipp_opt.trajectory.scale_to_limits`), then per-segment
   stretching (:func:`stretch_segments`), both aiming at ``limit_fraction`` x
   the limits;
2. **densify**: if the timed path breaks a geometric constraint (minimum snap
   swings wide before a sharp reversal after a long segment, or cuts a detour's
   corner), insert the midpoint of every segment and time again, up to
   :data:`DENSIFY_ROUNDS` times.  The path then
   passes through points on the straight lines between the viewpoints, which
   pins the swing;
3. **qp**: the OSQP minimum-snap QP with the limits as constraints (the path
   shape changes, not only the timing), on the knots and on their densified
   versions, at the target and then at the limits themselves.

With a :class:`NLPTiming` part, a path made flyable by steps 1–2 is then re-timed by
the segment-timing NLP when that is faster (and still passes the checks).

When none of these gives a flyable path through the planned viewpoints, the
planner falls back to a **safe** plan (:func:`safe_plan`): a single segment to
the nearest admissible viewpoint (straight from rest, routed around zones), a brake to
rest, or — at rest — a hover of one camera period, after which it replans.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ipp_opt.constraints import check, geometric, limits_of
from ipp_opt.planning.context import Workspace
from ipp_opt.planning.evaluation import path_points
from ipp_opt.planning.routing import admissible, route_knots
from ipp_opt.trajectory import (
    BoundaryState,
    DynamicLimits,
    Trajectory,
    TrajectoryInfeasible,
    check_dynamics,
    meets_limits,
    scale_to_limits,
    stretch_until_feasible,
    velocity_ramp_times,
)

BOX_TOL_M = 1e-6  # how far a flown plan may stray outside the field / altitude box (exact)
DENSIFY_ROUNDS = 2  # midpoint insertions tried when a timed path leaves the box
STRETCH_MAX_ITER = 60  # per-segment stretching rounds before giving up
STRETCH_STEP = 1.02  # each round stretches a bad segment by its excess ratio times this
STRETCH_MAX_FACTOR = 20.0  # no segment is stretched beyond this multiple of the longest
REST_TOL = 1e-9  # speed (m/s) and acceleration (m/s^2) below which the UAV is at rest
SAFE_INSET_M = 0.5  # safe-plan targets keep this far inside the box


REPAIR_STEPS = ("scale", "stretch", "densify", "qp")


@dataclass(frozen=True)
class Repairs:
    """Which flyable-plan repairs a formulation uses, and in which order (a part of
    :class:`~ipp_opt.planning.planner.Formulation`).

    ``steps`` lists any of ``"scale"`` (one uniform time scale), ``"stretch"``
    (per-segment stretching), ``"densify"`` (midpoint insertion, up to
    ``densify_rounds`` times, when the timed path breaks a geometric constraint) and
    ``"qp"`` (the generator's constrained counterpart: limits and corridors as QP
    constraints).  The timing steps are tried in the listed order on each knot set;
    the QP, which changes the path's shape, comes after them.  Routing around zones
    is not a repair: a path through a zone is never flown.  Default: all four.
    """

    steps: tuple = REPAIR_STEPS
    densify_rounds: int = DENSIFY_ROUNDS

    def __post_init__(self):
        steps = tuple(self.steps)
        bad = [s for s in steps if s not in REPAIR_STEPS]
        if bad or len(set(steps)) != len(steps):
            raise ValueError(
                f"repairs.steps must be distinct names from {REPAIR_STEPS}, got {steps!r}"
            )
        if not any(s in steps for s in ("scale", "stretch", "qp")):
            raise ValueError(
                f"repairs.steps needs a timing step (scale, stretch or qp), got {steps!r}"
            )
        r = self.densify_rounds
        if isinstance(r, bool) or int(r) != r or r < 0:
            raise ValueError(f"repairs.densify_rounds must be an integer >= 0, got {r!r}")
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "densify_rounds", int(r))

    @property
    def rounds(self) -> int:
        """Midpoint-insertion rounds allowed (0 without ``"densify"``)."""
        return self.densify_rounds if "densify" in self.steps else 0


@dataclass(frozen=True)
class NLPTiming:
    """Near time-optimal segment timing for flown plans: once a path is flyable, the
    segment times are re-chosen by IPOPT (:class:`~ipp_opt.trajectory.TimeAllocator`:
    minimum duration under the speed and acceleration limits, exactly checked) and the
    faster trajectory is flown if it also stays in the box.  The evaluator keeps its
    uniform scaling; the flown plan is scored again on its own images.

    The part holds no state: its allocators (CasADi models, one per limit pair) and its
    last answer live in the mission's
    :class:`~ipp_opt.planning.context.Workspace` (``workspace``; ``None``: a fresh one,
    nothing kept between calls)."""

    samples_per_segment: int = 10

    def time_shape(
        self, scenario, generator, state, waypoints, limit_fraction, limits=None, workspace=None
    ) -> np.ndarray | None:
        """(S,) ratios of the NLP's segment times to the velocity-ramp times for the
        path from ``state`` through ``waypoints`` ((H, 3) m), normalised to a mean of
        1, or ``None`` if the NLP did not improve on uniform timing.  ``limits``: the
        mission's (:func:`~ipp_opt.constraints.limits_of` its constraints; default the
        scenario's)."""
        lim = limits_of(scenario.constraints) if limits is None else limits
        target = lim.scaled(limit_fraction)
        pts = path_points(state.position, waypoints, scenario.limits.max_altitude)
        try:
            res = self.allocate(target, generator, pts, state, workspace)
        except (ValueError, TrajectoryInfeasible):
            return None
        if not res.status.startswith("nlp"):
            return None
        shape = res.times / velocity_ramp_times(pts, lim)
        return shape / shape.mean()

    def allocate(self, limits, generator, pts, state, workspace=None):
        """``self.allocator(limits, workspace).allocate(generator, pts, state)``,
        remembering the last call in ``workspace``: a replan asks for the greedy path's
        timing twice (its time shape for the evaluator, then the flown plan), and IPOPT
        is a quarter of a replan."""
        ws = Workspace() if workspace is None else workspace
        pts = np.asarray(pts, dtype=float)
        key = (
            float(limits.max_speed),
            float(limits.max_accel),
            pts.shape,
            pts.tobytes(),
            *(np.asarray(state.derivative(k), float).tobytes() for k in range(4)),
        )
        last = ws.get(("NLPTiming.last", self.samples_per_segment), list)
        if last and last[0] == key and last[1] is generator:
            return last[2]
        res = self.allocator(limits, ws).allocate(generator, pts, state)
        last[:] = [key, generator, res]
        return res

    def allocator(self, limits, workspace=None):
        """The :class:`~ipp_opt.trajectory.TimeAllocator` for ``limits`` (``max_speed``,
        ``max_accel``), kept in ``workspace`` (``None``: a new one)."""
        from ipp_opt.trajectory import TimeAllocator

        key = (float(limits.max_speed), float(limits.max_accel))

        def build():
            return TimeAllocator(DynamicLimits(*key), samples_per_segment=self.samples_per_segment)

        if workspace is None:
            return build()
        return workspace.get(("NLPTiming.allocator", self.samples_per_segment, key), build)


class PlanningError(RuntimeError):
    """No dynamically feasible plan could be made from this state."""


def flight_box(scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` (3,) corners of where the UAV may fly: the field's rectangle
    shrunk by ``field.clearance_m`` in x-y, and the altitude range, metres."""
    f, lim = scenario.field, scenario.limits
    m = float(getattr(f, "clearance_m", 0.0))
    return (
        np.array([m, m, lim.min_altitude]),
        np.array([f.size_x - m, f.size_y - m, lim.max_altitude]),
    )


@dataclass(frozen=True, eq=False)
class Flyable:
    """A path made flyable: ``trajectory`` (passes the exact checks), ``timing``
    (``"scale"``, ``"stretch"``, ``"qp"`` or ``"nlp"``), ``rounds`` of midpoint
    insertion it needed (0: the planned knots as they were), ``knot_of`` ((H + 1,)
    index of the start and of each planned viewpoint among the trajectory's knots)
    and ``detours`` (route corners inserted around zones or boundary corners)."""

    trajectory: Trajectory
    timing: str
    rounds: int = 0
    knot_of: np.ndarray | None = None
    detours: int = 0

    @property
    def repair(self) -> str:
        """``"none"``, ``"densify-<rounds>"`` and/or ``"route-<detours>"``, for the
        replan record."""
        parts = [f"route-{self.detours}"] if self.detours else []
        parts += [f"densify-{self.rounds}"] if self.rounds else []
        return "+".join(parts) or "none"

    @property
    def stride(self) -> int:
        """Knots per planned viewpoint (``2 ** rounds`` after densifying) when no
        detour was inserted."""
        return 2**self.rounds


def stretch_segments(generator, waypoints, segment_times, limits, start=None):
    """Stretch only the segments whose exact maxima break the limits.

    Each round re-solves and multiplies the time of every violating segment by
    ``max(v / v_max, sqrt(a / a_max)[, cbrt(j / j_max)]) * STRETCH_STEP`` (jerk when
    ``limits.max_jerk`` is set).  Returns the first solution within the limits
    (:func:`~ipp_opt.trajectory.meets_limits`); raises ``ValueError`` after
    ``STRETCH_MAX_ITER`` rounds.
    """
    times = np.array(segment_times, dtype=float)
    vmax, amax = limits.max_speed, limits.max_accel
    jmax = getattr(limits, "max_jerk", None)
    for _ in range(STRETCH_MAX_ITER):
        sol = generator.solve(waypoints, times, start)
        tr = sol.trajectory
        ratio = np.maximum(tr.max_speed() / vmax, np.sqrt(tr.max_accel() / amax))
        if jmax is not None:
            ratio = np.maximum(ratio, np.cbrt(tr.max_jerk() / jmax))
        if meets_limits(tr, limits):
            return sol
        bad = ratio > 1.0
        times[bad] *= ratio[bad] * STRETCH_STEP
        if times.max() > STRETCH_MAX_FACTOR * float(np.max(segment_times)):
            break  # from a moving start, stretching can feed the excess instead
    raise ValueError(
        f"per-segment stretching did not meet the limits in {STRETCH_MAX_ITER} rounds "
        f"(worst ratio {ratio.max():.4g})"
    )


def densify(knots: np.ndarray) -> np.ndarray:
    """(2N - 1, 3) knots: ``knots`` ((N, 3), m) with every segment's midpoint inserted."""
    out = np.empty((2 * len(knots) - 1, 3))
    out[0::2] = knots
    out[1::2] = 0.5 * (knots[1:] + knots[:-1])
    return out


def make_flyable(
    scenario,
    generator,
    state: BoundaryState,
    waypoints,
    limit_fraction: float = 1.0,
    timing: NLPTiming | None = None,
    constraints=None,
    repairs: Repairs | None = None,
    workspace: Workspace | None = None,
) -> tuple[Flyable | None, str | None]:
    """A trajectory from ``state`` through ``waypoints`` that meets every constraint.

    Parameters
    ----------
    waypoints : (H, 3) array, m — the viewpoints after the current position.
    limit_fraction : float in (0, 1] — timing aims at this fraction of the
        limits (below 1 when the next replan starts moving, for headroom); the QP
        tries the limits themselves last.
    timing : optional :class:`NLPTiming`: a path made flyable by time scaling or
        stretching is then re-timed by the segment-timing NLP when that is faster
        (``Flyable.timing == "nlp"``).
    constraints : the mission's constraint list (default: the scenario's own,
        :attr:`Scenario.constraints`).  The timing steps meet its tightest speed,
        acceleration and jerk norms; its geometric constraints are checked exactly,
        and the knots are first routed around zones and inside a non-convex boundary
        (:func:`~ipp_opt.planning.routing.route_knots`).  Every constraint of the list
        is checked exactly on the result.
    repairs : which repairs to try, in which order (default :class:`Repairs`).
    workspace : the mission's :class:`~ipp_opt.planning.context.Workspace`, handed to
        ``timing`` (its caches; ``None``: a fresh one).

    Returns
    -------
    ``(Flyable, None)``, or ``(None, reason)`` naming why every attempt failed.
    """
    constraints = scenario.constraints if constraints is None else tuple(constraints)
    att = _Attempts(constraints, limit_fraction)
    top = scenario.limits.max_altitude
    routed = route_knots(path_points(state.position, waypoints, top), att.geo)
    if isinstance(routed, str):
        return None, f"route: {routed}"
    repairs = Repairs() if repairs is None else repairs
    att.knots, att.index = [routed[0]], routed[1]
    for _ in range(repairs.rounds):
        att.knots.append(densify(att.knots[-1]))
    timings, qps = _makers(generator, state, att, repairs, limit_fraction)
    for i, pts in enumerate(att.knots):  # timing first, densifying only when the geometry needs it
        for label, make in timings:
            if (got := att.attempt(label, i, pts, make)) is not None:
                if timing is not None:
                    got = _faster(timing, att, generator, pts, state, got, workspace)
                return got, None
        if not att.geo_failed:
            break  # the limits, not the geometry, failed: more knots will not help
    for i, pts in enumerate(att.knots if att.geo_failed else att.knots[:1]):
        for label, make in qps:
            if (got := att.attempt(label, i, pts, make)) is not None:
                return got, None
    return None, "; ".join(att.errors)


class _Attempts:
    """One :func:`make_flyable` call's constraints, knot sets and failures so far.

    ``limits``: the tightest dynamic norms (``limits_of``), ``target`` the timing's aim
    (``limit_fraction`` x them), ``others`` the dynamic constraints :func:`check_dynamics`
    does not cover (a jerk norm), ``geo`` the geometric ones; ``knots`` the routed
    knots and their densified versions, ``index`` each planned knot's place among
    them; ``errors`` every failed attempt's reason, ``geo_failed`` whether a geometric
    check failed (then densifying may help)."""

    def __init__(self, constraints, limit_fraction: float) -> None:
        self.limits = limits_of(constraints)
        self.target = self.limits.scaled(limit_fraction)
        self.others = tuple(
            c for c in constraints if c.kind == "dynamic" and getattr(c, "order", 0) not in (1, 2)
        )
        self.geo = geometric(constraints)
        self.knots: list[np.ndarray] = []
        self.index = None
        self.errors: list[str] = []
        self.geo_failed = False

    def attempt(self, label, rounds, pts, make) -> Flyable | None:
        """``make(knots, velocity-ramp times)``'s trajectory as a :class:`Flyable` if it
        meets every constraint; else ``None``, the reason recorded."""
        repair = f"densify-{rounds}" if rounds else "planned knots"
        try:
            traj = make(pts, velocity_ramp_times(pts, self.limits)).trajectory
        except (ValueError, TrajectoryInfeasible) as exc:
            self.errors.append(f"{label}/{repair}: {exc}")
            return None
        why = self.dynamics_failure(traj)
        if why is not None:
            self.errors.append(f"{label}/{repair}: {why}")
            return None
        where = check(traj, self.geo)
        if not where.ok:
            self.geo_failed = True
            self.errors.append(f"{label}/{repair}: {where.failures()}")
            return None
        detours = len(self.knots[0]) - len(self.index)
        return Flyable(traj, label, rounds, self.index * 2**rounds, detours)

    def dynamics_failure(self, traj) -> str | None:
        """Why ``traj`` breaks a dynamic constraint (exact), or ``None``."""
        report = check_dynamics(traj, self.limits)
        if not report.ok:
            return f"speed {report.max_speed:.4g} m/s, accel {report.max_accel:.4g} m/s^2"
        more = check(traj, self.others)
        return None if more.ok else more.failures()


def _makers(generator, state, att: _Attempts, repairs: Repairs, limit_fraction: float):
    """``(timings, qps)``: the repairs as ``(label, make(knots, times))``, in the order
    tried: the timing steps of ``repairs.steps`` at the target, then the QP at the
    target and (when there is headroom) at the limits themselves."""
    target = att.target
    makers = {
        "scale": lambda p, t: scale_to_limits(generator, p, t, target, start=state),
        "stretch": lambda p, t: stretch_segments(generator, p, t, target, start=state),
    }
    timings = tuple((s, makers[s]) for s in repairs.steps if s in makers)
    qp_limits = (
        ()
        if "qp" not in repairs.steps
        else ((target,) if limit_fraction >= 1.0 else (target, att.limits))
    )
    qps = tuple(
        (
            "qp",
            lambda p, t, q=q: stretch_until_feasible(
                generator.constrained(q, att.geo), p, t, state
            ),
        )
        for q in qp_limits
    )
    return timings, qps


def _faster(timing, att: _Attempts, generator, pts, state, got: Flyable, workspace) -> Flyable:
    """``got`` re-timed by the NLP (``timing`` at the target limits, its caches in
    ``workspace``) if that is faster and passes the exact checks."""
    try:
        traj = timing.allocate(att.target, generator, pts, state, workspace)
        traj = traj.solution.trajectory
    except (ValueError, TrajectoryInfeasible):
        return got
    if (
        traj.duration < got.trajectory.duration
        and att.dynamics_failure(traj) is None
        and check(traj, att.geo).ok
    ):
        return dataclasses.replace(got, trajectory=traj, timing="nlp")
    return got


def safe_plan(
    scenario,
    generator,
    state: BoundaryState,
    targets,
    limit_fraction: float = 1.0,
    constraints=None,
) -> tuple[Trajectory, str] | None:
    """A short plan that is always flyable when one exists: ``(trajectory, kind)``.

    Tried in order: a single segment to each of ``targets`` ((K, 3) m, e.g. the
    planned viewpoints, nearest first), moved :data:`SAFE_INSET_M` inside the
    box — from rest this is a straight line, so it stays in the convex box;
    from a moving state a brake to rest along the velocity; and at rest a hover
    for one camera period (``kind`` ``"straight"``, ``"brake"``, ``"hover"``).
    Returns ``None`` if even these fail (a moving state that cannot stop inside
    the box).  ``constraints``: the mission's list (default: the scenario's own),
    handed to :func:`make_flyable`.
    """
    lo, hi = flight_box(scenario)
    inset = np.minimum(SAFE_INSET_M, 0.25 * (hi - lo))
    clip_lo, clip_hi = lo + inset, hi - inset
    pos = state.position
    targets = np.clip(np.asarray(targets, float).reshape(-1, 3), clip_lo, clip_hi)
    constraints = scenario.constraints if constraints is None else tuple(constraints)
    targets = targets[
        admissible(targets, geometric(constraints))
    ]  # over the boundary, outside the zones
    targets = targets[np.argsort(np.linalg.norm(targets - pos, axis=1), kind="stable")]
    at_rest = all(np.linalg.norm(state.derivative(k)) <= REST_TOL for k in (1, 2, 3))
    tries = [("straight", p) for p in targets if np.linalg.norm(p - pos) > 10 * BOX_TOL_M]
    if not at_rest:
        speed = float(np.linalg.norm(state.velocity))
        stop_m = speed**2 / limits_of(constraints).max_accel  # twice a bang-bang stop
        ahead = pos + state.velocity / max(speed, REST_TOL) * stop_m
        tries.append(("brake", np.clip(ahead, clip_lo, clip_hi)))
    for kind, p in tries:  # make_flyable routes, densifies and checks every constraint
        got, _ = make_flyable(
            scenario, generator, state, p[None, :], limit_fraction, constraints=constraints
        )
        if got is not None:
            return got.trajectory, kind
    if at_rest:
        c = np.zeros((1, 2, 3))
        c[0, 0] = pos
        return Trajectory(c, np.array([scenario.camera.period_s])), "hover"
    return None
