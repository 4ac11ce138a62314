"""The adaptive planner: one replan of seed Alg. 1, as a swappable formulation.

:class:`Formulation` is a frozen dataclass of parts — objective, optimiser
(``None`` for greedy only), trajectory generator, retimer, lattice, horizon —
and :meth:`Formulation.plan` turns the mission's current state into a
:class:`PlanResult`.  Swap a part with ``dataclasses.replace``.

The plan handed to execution is always feasible: the optimised and the greedy
viewpoints are both made flyable (:func:`~ipp_opt.planning.flyable.make_flyable`:
routing, uniform time scaling, per-segment stretching, densifying, then the OSQP QP with
the limits as constraints), checked exactly against every constraint of the mission's
list (which the mission builds once and hands to :meth:`Formulation.plan`), and the one
the acceptance rule prefers is returned; if neither can be made flyable a safe plan is,
and when even that fails the call raises :class:`PlanningError`.  TOPP-RA reports how far
the plan is from time-optimal and whether its time-optimal traversal fits the remaining
budget.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ipp_opt.constraints import DerivativeNorm, NoFlyZone, Region, geometric, limits_of
from ipp_opt.planning.acceptance import HoldOut, ReplanDraws
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.context import ReplanContext, Workspace
from ipp_opt.planning.evaluation import HEADROOM, PathEvaluator
from ipp_opt.planning.flyable import (
    BOX_TOL_M,
    PlanningError,
    Repairs,
    flight_box,
    make_flyable,
    safe_plan,
)
from ipp_opt.planning.lattice import Lattice, LatticeDecoder
from ipp_opt.planning.objectives import TimeVarying
from ipp_opt.planning.parts import (
    AcceptanceRule,
    CandidateLattice,
    Objective,
    OptimisationProblem,
    Optimiser,
    OptimiserGate,
    Refinement,
    RepairSteps,
    Retimer,
    TerminalFactory,
    Timing,
    TimingGate,
    TrajectoryGenerator,
)
from ipp_opt.planning.routing import admissible
from ipp_opt.planning.streams import part_rng
from ipp_opt.planning.viewpoints import select_viewpoints
from ipp_opt.simulate import GAIN_MODELS, MLSimulation
from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    TimeOptimal,
    Trajectory,
)

__all__ = ["BOX_TOL_M", "Formulation", "PlanResult", "PlanningError", "flight_box"]

SEVERAL_TIMINGS_RULES = (ReplanDraws, HoldOut)
"""The acceptance rules that choose among any candidates by their own score, so a gate
that flies a replan's paths with several timings (``several_timings``) may be combined
with them; the rollout's verdicts compare the optimised plans with one greedy plan."""


@dataclass(frozen=True)
class ToppraCheck:
    """The retimer part of a formulation: TOPP-RA under the scenario's limits
    with at least ``gridpoints`` grid intervals (more on long paths: at least 16 a
    segment, refined until its minimum is honest; report only, the polynomial plan is
    flown)."""

    gridpoints: int = 100

    def retime(self, trajectory: Trajectory, limits):
        return TimeOptimal(limits, gridpoints=self.gridpoints).retime(trajectory)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """One replan's outcome (returned, never stored on the planner).

    Attributes
    ----------
    trajectory : Trajectory — from the current state through ``waypoints``;
        passes the dynamics check.
    execute_s : seconds of it to fly before the next replan.
    waypoints : (H, 3) m; is_global : (H,) bool.
    objective : name of the objective the optimiser scored with.
    objective_before, objective_after : utility (gain per second) of the greedy
        path (with the replan's first timing) and of the returned path as they would
        be flown, on the same evaluator (``objective_before`` is NaN if the greedy path
        could not be flown).
    evaluations : candidate evaluations (greedy + optimiser).
    wall_s : wall-clock seconds of the replan.
    status : solver statuses: ``optimiser`` (pycma's stop reasons or "none"),
        ``path`` ("optimised", "greedy", a shrunk optimised plan "optimised-<a>"
        (``Rollout(candidates=Shrink(...))``), either made flyable with a gate's second
        timing "<label>-retimed" (:class:`~ipp_opt.planning.parts.TimingGate`), or a safe
        plan's kind: "straight", "brake", "hover"), ``timing`` ("scale", "stretch",
        "qp", "nlp" or "safe"),
        ``repair`` ("none", "densify-<k>" or the safe plan's kind), ``dynamics``
        ("ok"), ``toppra`` (toppra's return code), ``toppra_min_duration_s``,
        ``toppra_gap``, ``fits_budget``, ``rejected_<path>`` with the reason when a
        path could not be flown, the acceptance rule's numbers (``holdout_<path>``,
        ``rollout_<path>``) and, with a refinement, ``refine``, ``refine_iterations``,
        ``refine_ms``, ``refine_before``, ``refine_after``, ``refine_accepted``.
    final : True when the planner has nothing more to plan (lawnmower's end).
    greedy_waypoints : (H, 3) m, the greedy viewpoints (seed Alg. 1 lines 2-9), or None
        (a planner without them, e.g. the lawnmower).
    optimised_waypoints : (H, 3) m, the optimiser's (and refinement's) viewpoints when
        they differ from the greedy ones, else None.
    lattice : (M, 3) m, the candidate viewpoints the greedy step chose from, or None.
    """

    trajectory: Trajectory
    execute_s: float
    waypoints: np.ndarray
    is_global: np.ndarray
    objective: str
    objective_before: float
    objective_after: float
    evaluations: int
    wall_s: float
    status: dict
    final: bool = False
    greedy_waypoints: np.ndarray | None = None
    optimised_waypoints: np.ndarray | None = None
    lattice: np.ndarray | None = None


@dataclass(frozen=True)
class Formulation:
    """An adaptive IPP formulation (seed Alg. 1), built from parts.

    Parameters
    ----------
    name : registry name, e.g. ``"time-varying-global"``.
    objective : Information, Classification, TimeVarying, or your own.
    optimiser : CMAES, or None for the greedy path only.
    generator : trajectory generator (``solve(waypoints, times, start)``).
    retimer : ToppraCheck (TOPP-RA report: optimality gap, budget fit), or None.
    lattice : candidate viewpoints.
    horizon : viewpoints per plan (seed: 7).
    n_intermediate : intermediate points before each global one (default 1).
    gain : how a simulated image is valued when scoring paths: ``"sampled"``
        (default: observations drawn from the sensor model, common random
        numbers per replan — an unbiased estimate of what the path would
        realise), ``"expected"`` (the expected drop per image, with the seed's
        ML belief propagation) or ``"ml"`` (the seed: the drop its ML
        observation causes).  The greedy step values its single images with
        ``"expected"`` when ``"sampled"`` is chosen (exact for one image, and
        noise-free).  See :mod:`ipp_opt.simulate` and docs/planning.md.
    replan_after : viewpoints flown before replanning (``None``: the whole plan,
        the seed's alternation of execution and replanning).
    acceptance : how the flown plan is chosen among the flyable greedy and
        optimised ones (:mod:`ipp_opt.planning.acceptance`): ``ReplanDraws()``
        (the seed's: higher utility on the replan's draws), ``HoldOut()`` or
        ``Rollout()``.
    terminal : optional terminal value, a factory called with the lattice points
        ((M, 3) m), e.g. :class:`~ipp_opt.planning.terminal.NextImage`: candidates
        are scored by their rate including the best next step from the belief they
        leave (:mod:`ipp_opt.planning.terminal`); ``None`` (the seed's) scores the
        plan alone.
    timing : optional segment timing of the flown plan,
        :class:`~ipp_opt.planning.flyable.NLPTiming` (near time-optimal, IPOPT);
        ``None`` (the default) flies the uniformly scaled plan.  A
        :class:`~ipp_opt.planning.parts.TimingGate` may pick others for a replan.
    refine : optional gradient refinement after the optimiser (or after greedy),
        e.g. :class:`~ipp_opt.planning.refine.SurrogateRefinement` (information replans
        only: with a time-varying objective its classification draws are not refined,
        and an objective it cannot refine at all is refused here); ``None`` (the
        default) skips it.
    repairs : :class:`~ipp_opt.planning.flyable.Repairs`, the flyable-plan repairs
        and their order (default: scale, stretch, densify, qp).
    gate : optional :class:`~ipp_opt.planning.parts.OptimiserGate` asked before the
        optimiser runs which optimiser this replan gets (``optimiser``, another, or
        none), e.g. :class:`~ipp_opt.planning.saturation.PaceGate` (``optimiser`` only
        while the budget cannot clear the map at greedy's pace); ``None`` (the
        default) always runs ``optimiser``.
    """

    name: str = "time-varying-global"
    objective: Objective = field(default_factory=TimeVarying)
    optimiser: Optimiser | None = field(default_factory=CMAES)
    generator: TrajectoryGenerator = field(default_factory=ClosedFormMinSnap)
    retimer: Retimer | None = field(default_factory=lambda: ToppraCheck())
    lattice: CandidateLattice = field(default_factory=Lattice)
    horizon: int = 7
    n_intermediate: int = 1
    gain: str = "sampled"
    replan_after: int | None = None
    acceptance: AcceptanceRule = field(default_factory=ReplanDraws)
    refine: Refinement | None = None
    terminal: TerminalFactory | None = None
    timing: Timing | None = None
    repairs: RepairSteps = field(default_factory=Repairs)
    gate: OptimiserGate | None = None

    def __post_init__(self):
        if self.gain not in GAIN_MODELS:
            raise ValueError(f"gain must be one of {GAIN_MODELS}, got {self.gain!r}")
        if self.replan_after is not None and (
            isinstance(self.replan_after, bool)
            or int(self.replan_after) != self.replan_after
            or self.replan_after < 1
        ):
            raise ValueError(
                f"replan_after must be None or an integer >= 1, got {self.replan_after!r}"
            )
        for name in ("horizon", "n_intermediate"):
            v = getattr(self, name)
            lo = 1 if name == "horizon" else 0
            if isinstance(v, bool) or int(v) != v or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if getattr(self.gate, "several_timings", False) and not isinstance(
            self.acceptance, SEVERAL_TIMINGS_RULES
        ):
            raise ValueError(
                f"gate {self.gate!r} flies a replan's paths with several timings, which only "
                f"an acceptance rule that takes the best of any candidates can choose among "
                f"({', '.join(r.__name__ for r in SEVERAL_TIMINGS_RULES)}), got acceptance "
                f"{self.acceptance!r}: set the gate's open_timing to 'ramp' or 'formulation', "
                f"or change the acceptance rule"
            )
        if self.refine is not None and not self.refine.refines(self.objective):
            raise ValueError(
                f"refine {type(self.refine).__name__} refines no replan scored with the "
                f"objective {self.objective!r}: drop the refinement or change the objective"
            )

    def plan(
        self,
        scenario,
        grid,
        state: BoundaryState,
        t: float,
        first_image_s: float,
        rng: np.random.Generator,
        objective_rng: np.random.Generator | None = None,
        constraints=None,
        workspace: Workspace | None = None,
    ) -> PlanResult:
        """Plan from ``state`` at mission time ``t`` (s) with the belief ``grid``.

        ``first_image_s``: seconds until the camera's next image.  ``rng``: the
        replan's generator, made from a ``SeedSequence`` (the mission passes replan
        ``k`` the ``k``-th child of its plan stream).  Nothing draws from it directly:
        each part draws from its own named stream of it
        (:func:`~ipp_opt.planning.streams.part_rng`) — ``"gain"`` (sampled gains),
        ``"optimiser"`` (``problem.rng``), ``"acceptance"`` (the rule's fresh draws) —
        so a part that draws more leaves the others' draws unchanged.  The streams
        depend on ``rng``'s seed sequence, not on its state: pass a fresh generator per
        replan.  ``objective_rng``: the objective's draws (which objective
        a time-varying one picks); the mission passes one per replan from its own
        stream, so the draws are common to all formulations; ``None``: the
        ``"objective"`` stream of ``rng``.
        ``constraints``: the mission's constraint list, handed to every step that
        plans, repairs or checks (the mission builds it once; ``None``: the scenario's
        own, :attr:`Scenario.constraints`).  ``workspace``: the mission's caches
        (:class:`~ipp_opt.planning.context.Workspace`; ``None``: a fresh one, nothing
        kept).  The replan's values go into one
        :class:`~ipp_opt.planning.context.ReplanContext`, read by the evaluator, the
        refinement and the acceptance rule.
        """
        wall0 = time.perf_counter()
        context, vps = self._context(
            scenario, grid, state, t, first_image_s, rng, objective_rng, constraints, workspace
        )
        ev = self._evaluator(context, vps, self.timing)
        greedy = ev.evaluate(vps.waypoints)
        status: dict = {}
        optimiser, timings = self.optimiser, (self.timing,)
        if self.gate is not None:
            optimiser, timings = self._gated(context, greedy, status)
        evaluations = 0
        if timings[0] is not self.timing:  # the gate chose another timing: score with it
            evaluations = ev.evaluations
            ev = self._evaluator(context, vps, timings[0])
            greedy = ev.evaluate(vps.waypoints)
        best = self._optimise(ev, vps, greedy, context, status, optimiser)
        if optimiser is None and self.optimiser is not None:  # the gate held it back
            status["optimiser"] = "gated"
        if self.refine is not None:  # gradient refinement on a smooth surrogate
            best = self._refine(context, ev, best, status)
        final, knot_of, before = self._flown(context, ev, greedy, best, status, timings)
        traj = final.trajectory
        status["dynamics"] = "ok"
        if self.retimer is not None:
            status.update(_toppra_report(self.retimer, traj, ev.limits, context.remaining_s))
        return PlanResult(
            trajectory=traj,
            execute_s=self._execute_s(traj, knot_of, context.period_s),
            waypoints=final.waypoints,
            is_global=vps.is_global.copy(),
            objective=context.objective.name,
            objective_before=before,
            objective_after=final.utility,
            evaluations=evaluations + ev.evaluations,
            wall_s=time.perf_counter() - wall0,
            status=status,
            greedy_waypoints=greedy.waypoints,
            optimised_waypoints=None if best is greedy else best.waypoints,
            lattice=context.lattice,
        )

    def _context(self, scenario, grid, state, t, first_image_s, rng, objective_rng,
                 constraints, workspace) -> tuple[ReplanContext, object]:  # fmt: skip
        """The replan's :class:`ReplanContext` (built once: the admitted lattice, the
        scoring objective drawn for mission time ``t``) and the greedy viewpoints."""
        own = constraints is None
        constraints = scenario.constraints if own else tuple(constraints)
        draws = part_rng(rng, "objective") if objective_rng is None else objective_rng
        workspace = Workspace() if workspace is None else workspace
        lattice, regular = self._mission_lattice(
            scenario, None if own else constraints, workspace
        )
        vps = select_viewpoints(
            scenario,
            grid,
            lattice,
            self.objective,
            state.position,
            t,
            draws,
            self.horizon,
            self.n_intermediate,
            "expected" if self.gain == "sampled" else self.gain,
            constraints=constraints,
        )
        context = ReplanContext(
            scenario,
            grid,
            state,
            t,
            first_image_s,
            rng,
            draws,
            constraints,
            lattice,
            self.objective.at(t, scenario.budget_s, draws),
            generator=self.generator,
            horizon=self.horizon,
            n_intermediate=self.n_intermediate,
            limit_fraction=self._limit_fraction(),
            workspace=workspace,
            lattice_regular=regular,
        )
        return context, vps

    def unenforceable(self, scenario, constraints) -> tuple[str, ...]:
        """The constraints of the list no part of this formulation enforces, each as
        ``"<name>: <why>"`` (empty: every one is met by the flown plans).  Speed and
        acceleration norms are met by every timing step and the QP, a jerk norm by time
        scaling or stretching (a :class:`Repairs` with ``"scale"`` or ``"stretch"``),
        no-fly zones by routing, one region (the field boundary) by routing and the
        checks; anything else is refused."""
        out = []
        regions = 0
        for c in constraints:
            if isinstance(c, DerivativeNorm):
                if c.order == 3 and not {"scale", "stretch"} & set(self.repairs.steps):
                    out.append(
                        f"{c.name}: a jerk norm is met by time scaling or stretching, and "
                        f"repairs.steps {self.repairs.steps!r} has neither"
                    )
            elif isinstance(c, Region):
                regions += 1
                if regions > 1:
                    out.append(f"{c.name}: the planner routes inside one region only")
            elif not isinstance(c, NoFlyZone):
                out.append(f"{getattr(c, 'name', c)!s}: no part of the planner enforces it")
        return tuple(out)

    def _mission_lattice(self, scenario, constraints, workspace: Workspace):
        """:meth:`_lattice`, built once per mission: kept in ``workspace`` under the ids of
        this lattice part, the scenario and ``constraints`` (``None``: the scenario's own,
        which it builds afresh on each call), with those objects themselves, so that no
        other object can take their ids while the entry lives."""
        refs = (self.lattice, scenario, constraints)
        key = ("lattice", id(self.lattice), id(scenario),
               "own" if constraints is None else tuple(id(c) for c in constraints))  # fmt: skip

        def build():
            own = scenario.constraints if constraints is None else constraints
            return refs, *self._lattice(scenario, own)

        _, points, regular = workspace.get(key, build)
        return points, regular

    def _lattice(self, scenario, constraints) -> tuple[np.ndarray, bool | None]:
        """The lattice's viewpoints that the geometric constraints admit (all of them
        for the scenario's own constraints: the lattice keeps clear of its zones), and
        whether they are the lattice part's whole grid, nothing dropped or added
        (``None``: the part has no ``grid`` to compare with)."""
        points = self.lattice.points(scenario.field, scenario.camera)
        keep = admissible(points, geometric(constraints))
        if not keep.any():
            raise ValueError("no lattice viewpoint lies outside the geometric constraints")
        points = points[keep]
        points.setflags(write=False)  # shared by the mission's replans
        grid = getattr(self.lattice, "grid", None)
        if grid is None:
            return points, None
        return points, bool(np.array_equal(grid(scenario.field, scenario.camera), points))

    def _limit_fraction(self) -> float:
        """Of the limits plans aim at: whole plans end at rest, so the next replan
        starts at rest and plans may use the full limits; a plan cut short hands a
        moving state on: leave headroom."""
        return 1.0 if self.replan_after is None and self.generator.ends_at_rest else HEADROOM

    def _evaluator(self, context: ReplanContext, vps, timing: Timing | None) -> PathEvaluator:
        """The replan's :class:`PathEvaluator`: candidates timed like the plan flown with
        ``timing`` (a timing part: its time shape on the greedy viewpoints; ``None``: the
        velocity ramp, uniformly scaled)."""
        shape = None
        if timing is not None:
            shape = timing.time_shape(
                context.scenario,
                self.generator,
                context.state,
                vps.waypoints,
                context.limit_fraction,
                limits=limits_of(context.constraints),
                workspace=context.workspace,
            )
        gain_rng = part_rng(context.rng, "gain") if self.gain == "sampled" else None
        sim = MLSimulation(
            context.scenario.sensor, context.grid, context.cell_value, self.gain, gain_rng
        )
        terminal = self.terminal(context.lattice) if self.terminal is not None else None
        return PathEvaluator(context, sim, terminal=terminal, time_shape=shape)

    def _gated(self, context: ReplanContext, greedy, status: dict):
        """``(optimiser, timings)`` the gate picks for this replan: the formulation's
        optimiser, another, or ``None``, its numbers recorded in ``status``; the timing
        parts the replan is scored with (the first) and flown with (each), the
        formulation's alone unless the gate is a
        :class:`~ipp_opt.planning.parts.TimingGate` that picks others."""
        if isinstance(self.gate, TimingGate):
            optimiser, timings, info = self.gate.select_timed(
                context, greedy, self.optimiser, self.timing
            )
            timings = tuple(timings)
            if not timings:
                raise ValueError(f"gate {self.gate!r} chose no timing for the replan")
        else:
            optimiser, info = self.gate.select(context, greedy, self.optimiser)
            timings = (self.timing,)
        status.update(info)
        return optimiser, timings

    def _optimise(self, ev, vps, greedy, context: ReplanContext, status, optimiser):
        """``optimiser``'s candidate (``greedy`` if there is none or it found nothing),
        drawing from the replan's ``"optimiser"`` stream."""
        if optimiser is None:
            status["optimiser"] = "none"
            return greedy
        decode = None
        if optimiser.lattice:  # search sequences of lattice points
            decode = LatticeDecoder(context.lattice, vps.is_global, ev.start.position, ev.geometric)
        problem = OptimisationProblem(
            ev.cost,
            vps.waypoints,
            optimiser.free_mask(vps.is_global),
            ev.lower,
            ev.upper,
            part_rng(context.rng, "optimiser"),
            decode,
        )
        res = optimiser.minimise(problem)
        status["optimiser"] = res.status
        return ev.evaluate(res.x) if res.improved else greedy

    def _refine(self, context: ReplanContext, ev: PathEvaluator, best, status):
        """``best`` after the refinement part, if it improves the discrete utility
        (``ev``'s)."""
        ref = self.refine.refine(context, best.waypoints, lambda w: ev.evaluate(w).utility)
        status.update(
            refine=ref.status,
            refine_iterations=ref.iterations,
            refine_ms=ref.wall_ms,
            refine_before=ref.true_before,
            refine_after=ref.true_after,
            refine_surrogate_before=ref.surrogate_before,
            refine_surrogate_after=ref.surrogate_after,
            refine_accepted=ref.accepted,
        )
        return ev.evaluate(ref.waypoints) if ref.accepted else best

    def _flown(self, context: ReplanContext, ev: PathEvaluator, greedy, best, status, timings):
        """The plan to fly: the greedy and the optimised paths (and the acceptance rule's
        ``extra_candidates``) made flyable with each of ``timings`` (the first under the
        path's own label, the others as ``<label>-retimed``, ``<label>-retimed2``, ...;
        exact timing, repairs,
        checks), one chosen by the acceptance rule; if none can be flown, a safe plan.
        Returns ``(candidate, knot_of, greedy utility)`` (knot_of: the trajectory knot of
        the start and of each viewpoint, ``None`` for a safe plan flown whole; the
        utility NaN when the greedy path could not be flown: there is no flown value to
        compare)."""
        scenario, state = context.scenario, context.state
        flown = {}
        tries = [("greedy", greedy)]
        if best is not greedy:
            tries.append(("optimised", best))
            for label, w in self.acceptance.extra_candidates(
                greedy.waypoints, best.waypoints
            ).items():
                tries.append((label, ev.evaluate(w)))
        suffixes = _timing_suffixes(timings)
        tries = [
            (label + suffix, cand, timing)
            for label, cand in tries
            for suffix, timing in zip(suffixes, timings, strict=True)
        ]
        if len({label for label, _, _ in tries}) != len(tries):
            raise ValueError(f"candidate labels collide: {[label for label, _, _ in tries]}")
        for label, cand, timing in tries:
            got, why = make_flyable(
                scenario,
                self.generator,
                state,
                cand.waypoints,
                context.limit_fraction,
                timing,
                constraints=context.constraints,
                repairs=self.repairs,
                workspace=context.workspace,
            )
            if got is None:
                status[f"rejected_{label}"] = why
            else:
                flown[label] = (ev.score(got.trajectory, cand.waypoints), got)
        greedy_flown = [f"greedy{suffix}" for suffix in suffixes if f"greedy{suffix}" in flown]
        before = flown[greedy_flown[0]][0].utility if greedy_flown else float("nan")
        if flown:
            path, info = (
                self.acceptance.choose(context, {k: v[0] for k, v in flown.items()})
                if len(flown) > 1
                else (next(iter(flown)), {})
            )
            status.update(info)
            final, got = flown[path]
            status.update(path=path, repair=got.repair, timing=got.timing)
            return final, got.knot_of, before
        safe = safe_plan(
            scenario,
            self.generator,
            state,
            greedy.waypoints,
            context.limit_fraction,
            constraints=context.constraints,
        )
        if safe is None:
            raise PlanningError(
                f"no feasible plan from {np.round(state.position, 3).tolist()}: "
                + "; ".join(f"{k}: {v}" for k, v in status.items() if k.startswith("rej"))
            )
        status.update(path=safe[1], repair=safe[1], timing="safe")
        return ev.score(safe[0]), None, before

    def _execute_s(self, traj, knot_of, period_s: float) -> float:
        """Seconds of ``traj`` to fly before the next replan: the first ``replan_after``
        viewpoints (up to knot ``knot_of[replan_after]``; the whole plan if ``None``),
        at least one camera period."""
        knots = traj.knot_times
        if self.replan_after is None or knot_of is None:  # safe plans are flown whole
            n_fly = len(knots) - 1
        else:
            n_fly = int(knot_of[min(self.replan_after, len(knot_of) - 1)])
        execute = knots[n_fly]
        if execute < period_s:  # fly at least one camera period
            later = knots[knots >= period_s]
            execute = later[0] if later.size else knots[-1]
        return float(execute)


def _timing_suffixes(timings) -> list[str]:
    """The label suffix of a candidate made flyable with each of a replan's ``timings``:
    none for the first, ``-retimed``, ``-retimed2``, ... for the others."""
    return ["" if k == 0 else "-retimed" if k == 1 else f"-retimed{k}" for k in range(len(timings))]


def _toppra_report(retimer, traj, limits, remaining_s: float) -> dict:
    """TOPP-RA's report on the flown plan under the speed and acceleration ``limits`` (a
    report only: its failure must not lose a flyable plan): return code, time-optimal
    duration, gap, and whether it fits the ``remaining_s`` budget."""
    try:
        timing = retimer.retime(traj, limits)
    except ValueError as exc:  # TrajectoryInfeasible, or a hover (a path that does not move)
        return {"toppra": f"failed: {exc}", "fits_budget": None}
    return {
        "toppra": timing.return_code,
        "toppra_min_duration_s": timing.min_duration,
        "toppra_gap": timing.gap,
        "fits_budget": bool(timing.min_duration <= remaining_s),
    }
