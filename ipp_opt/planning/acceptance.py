"""Choosing the plan to fly among the flyable candidates (greedy, optimised).

The optimiser tunes its candidate on the replan's own draws (common random numbers
of the sampled gain model) and on a 7-viewpoint rate.  Choosing between it and the
greedy plan on those same draws and that same rate favours the optimised plan twice:
its score is selected for luck (the optimiser's curse), and a rate over one plan says
nothing about the map the plan leaves for the rest of the mission (myopia).  An
*acceptance rule* is the formulation part that makes this choice:

- :class:`ReplanDraws` — the seed's rule, the higher utility on the replan's draws;
- :class:`HoldOut` — the higher mean rate on ``draws`` fresh sets of sampled
  observations, which the optimiser never saw;
- :class:`Rollout` — the higher *total* value by the end of the budget on fresh
  draws: the plan's simulated gain plus what a greedy continuation (straight hops
  between lattice points, best rate first, an image every camera period, expected
  gains) collects from the belief and the position the plan leaves, in the time
  left.  This is one step of policy improvement over the greedy policy (a rollout
  algorithm): it accepts the optimised plan only when it leaves the mission better
  off, not only faster now.  Its continuation can also fly greedy plans, and with
  ``dominance=True`` the optimised plan must never be behind greedy's on the whole
  value curve, not only at the end.

Each rule has ``choose(context, candidates) -> (label, info)`` where ``candidates``
maps a label to a scored :class:`~ipp_opt.planning.evaluation.Candidate` and
``info`` is a dict of numbers for the replan record.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.constraints import limits_of
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.objectives import Objective, TimeVarying
from ipp_opt.planning.viewpoints import best_next, select_viewpoints
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState

AcceptanceContext = ReplanContext
"""What an acceptance rule may look at: the replan's
:class:`~ipp_opt.planning.context.ReplanContext` (``scenario``, belief ``grid``, the
scoring objective's ``cell_value``, ``lattice`` points ((M, 3), m), ``remaining_s``,
the camera's clock ``image_times`` / ``first_image_s`` (also as ``ev.image_times`` /
``ev.first_image_s``), ``rng`` (fresh draws come from it), the planner's trajectory
``generator``, ``horizon`` and ``n_intermediate`` (for a continuation that flies greedy
plans as the planner does), and the mission's ``constraints``)."""


CONTINUATIONS = ("hops", "plans")
CHECKS = ("plan-ends", "every-image")
# old spellings of Rollout.checks, still read ("plans" was also a continuation's name)
OLD_CHECKS = {"plans": "plan-ends"}


@dataclass(frozen=True)
class ReplanDraws:
    """The seed's rule: the candidate with the higher utility on the replan's draws."""

    def choose(self, context: AcceptanceContext, candidates: dict) -> tuple[str, dict]:
        return max(candidates, key=lambda k: candidates[k].utility), {}

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """None: only the greedy and the optimised plans are offered."""
        return {}


def _fresh_sims(context: AcceptanceContext, draws: int) -> list[MLSimulation]:
    """``draws`` sampled-gain simulations on fresh uniforms, one generator each,
    shared by all candidates (paired comparison)."""
    sc = context.scenario
    return [
        MLSimulation(sc.sensor, context.grid, context.cell_value, "sampled", g)
        for g in context.rng.spawn(draws)
    ]


def _poses(context: AcceptanceContext, cand) -> tuple[np.ndarray, float]:
    """Image poses ((K, 3), m) of a candidate up to the budget, and its flown seconds."""
    flown = min(cand.trajectory.duration, context.remaining_s)
    return cand.trajectory(context.ev.image_times(flown)), flown


@dataclass(frozen=True)
class HoldOut:
    """The candidate with the higher mean rate (gain ÷ flown seconds) on ``draws``
    fresh sets of sampled observations."""

    draws: int = 4

    def __post_init__(self):
        _check_draws(self.draws)

    def choose(self, context: AcceptanceContext, candidates: dict) -> tuple[str, dict]:
        sims = _fresh_sims(context, self.draws)
        period = context.scenario.camera.period_s
        score = {}
        for label, cand in candidates.items():
            poses, flown = _poses(context, cand)
            gains = [s.gain(poses) if len(poses) else 0.0 for s in sims]
            score[label] = float(np.mean(gains)) / max(flown, period)
        best = max(score, key=score.get)
        return best, {f"holdout_{k}": v for k, v in score.items()}

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """None: only the greedy and the optimised plans are offered."""
        return {}


@dataclass(frozen=True)
class Rollout:
    """The candidate with the higher mean *total* value within the budget on
    ``draws`` fresh sets of sampled observations: the candidate's gain plus a
    greedy continuation's (:func:`greedy_continuation`) from where it ends.

    With ``confidence`` (e.g. 0.95) the optimised plan must *prove* it is better: it is
    flown only if the one-sided Student-t lower bound of its paired advantage over the
    greedy plan (per draw: its total minus greedy's, same observations and continuation
    draws) is above zero; otherwise the greedy plan is flown.  ``None`` (default)
    compares the means.

    ``continuation``: ``"hops"`` (default) values the rest of the budget with straight
    hops between lattice points (:func:`greedy_continuation`); ``"plans"`` with greedy
    *plans* flown from rest to rest as the mission flies them
    (:func:`plan_continuation`, dearer: every step plans and solves a trajectory).

    ``dominance=True`` (needs ``continuation="plans"``) asks more than a higher total:
    the optimised plan is flown only if its value curve (gain against time, linear
    between plan ends) is at least greedy's at every check, every
    :data:`CHECK_EVERY_S` seconds from when both plans have ended to the end of the
    budget: on the mean over the draws, or with ``confidence`` on the paired t lower
    bound.  A plan ahead now but behind later is not flown (docs/planning.md, "The
    dominance rule").

    ``value``: the objective the rule measures in, e.g. ``Information()`` to compare in
    the mission's metric (entropy) whatever objective the replan scored with; ``None``
    (default) measures in the replan's scoring objective.  With a time-varying
    objective the scoring objective is one draw (information or classification), so
    the rule would judge plans by the draw rather than by the map they leave.

    ``shrink`` (with ``dominance``), e.g. ``(0.5,)``: when the optimised plan does not
    dominate, the planner also offers the plans a fraction of the way from the greedy
    waypoints to the optimised ones (:meth:`extra_candidates`, labels
    ``"optimised-<fraction>"``), tried in order; the first that dominates is flown.

    ``checks`` (with ``dominance``): ``"plan-ends"`` (default; the old spelling
    ``"plans"`` is read as it) compares the curves, linear
    between plan ends, every :data:`CHECK_EVERY_S` from when both plans have ended;
    ``"every-image"`` compares the value after every image, from the plan's first to
    the end of the budget (each image's gain from
    :meth:`~ipp_opt.simulate.MLSimulation.run_each`, the continuation's camera on the
    mission's clock, so both candidates' images fall at the same times): a plan that
    takes its gains later than greedy's, or leaves the next plan a slower start, is
    then behind somewhere, and is not flown.
    """

    draws: int = 2
    confidence: float | None = None
    continuation: str = "hops"
    dominance: bool = False
    value: object | None = None
    shrink: tuple[float, ...] = ()
    checks: str = "plan-ends"
    lookahead: float | None = None

    def __post_init__(self):
        _check_draws(self.draws)
        la = self.lookahead
        number = isinstance(la, int | float) and not isinstance(la, bool)
        if la is not None and not (number and np.isfinite(la) and la > 0):
            raise ValueError(
                "acceptance.lookahead must be None or a positive number of greedy plans, "
                f"got {la!r}"
            )
        object.__setattr__(self, "checks", OLD_CHECKS.get(self.checks, self.checks))
        if self.checks not in CHECKS:
            raise ValueError(f"acceptance.checks must be one of {CHECKS}, got {self.checks!r}")
        if self.checks != "plan-ends" and not self.dominance:
            raise ValueError(f"acceptance.checks={self.checks!r} needs acceptance.dominance=True")
        shrink = tuple(self.shrink)
        if shrink and (not self.dominance or not all(0.0 < a < 1.0 for a in shrink)):
            raise ValueError(
                "acceptance.shrink needs dominance=True and fractions in (0, 1), got "
                f"shrink={self.shrink!r}, dominance={self.dominance!r}"
            )
        if self.value is not None and (
            isinstance(self.value, TimeVarying) or not isinstance(self.value, Objective)
        ):
            raise ValueError(
                "acceptance.value must be None or an objective with a fixed cell value "
                f"(Information(), Classification()), got {self.value!r}"
            )
        if self.dominance and self.continuation != "plans":
            raise ValueError("acceptance.dominance=True needs acceptance.continuation='plans'")
        if self.continuation not in CONTINUATIONS:
            raise ValueError(
                f"acceptance.continuation must be one of {CONTINUATIONS}, got {self.continuation!r}"
            )
        if self.confidence is not None:
            c = float(self.confidence)
            if not 0.5 <= c < 1.0 or self.draws < 2:
                raise ValueError(
                    "acceptance.confidence must be in [0.5, 1) with draws >= 2, got "
                    f"confidence={self.confidence!r}, draws={self.draws!r}"
                )

    def choose(
        self, context: AcceptanceContext, candidates: dict, *, skip_behind: bool = True
    ) -> tuple[str, dict]:
        """``(label, info)`` (see the class docstring).  ``skip_behind`` (with
        ``checks="every-image"``): do not roll out the continuation of a candidate already
        behind greedy's during its own images (an exact shortcut: the same decisions;
        ``False`` rolls every one out, as tests do to check that)."""
        if self.value is not None:  # measure in this objective, not the replan's
            context = dataclasses.replace(
                context, cell_value=self.value.cell_value(context.scenario)
            )
        if self.lookahead is not None and "greedy" in candidates:
            until = (1.0 + self.lookahead) * candidates["greedy"].trajectory.duration
            context = dataclasses.replace(context, remaining_s=min(context.remaining_s, until))
        sims = _fresh_sims(context, self.draws)
        # one continuation generator per draw, the same for every candidate (paired)
        seeds = [g.bit_generator.seed_seq for g in context.rng.spawn(self.draws)]
        roll = _Rollouts(self, context, candidates, sims, seeds)
        if self.dominance and "greedy" in candidates and len(candidates) > 1:
            return self._first_dominant(roll, candidates, skip_behind)
        return self._best_total(roll, candidates)

    def _first_dominant(
        self, roll: _Rollouts, candidates: dict, skip_behind: bool = True
    ) -> tuple[str, dict]:
        """The optimised plan, then the shrunk ones in order, until one dominates
        greedy's value curve; greedy if none does."""
        info = {"rollout_greedy": float(roll.totals("greedy").mean())}
        for label in candidates:
            if label == "greedy":
                continue
            key = "" if label == "optimised" else f"_{label}"
            if self.checks == "every-image" and skip_behind:
                # behind already during its own images: it fails whatever its
                # continuation does, so that is not rolled out (the same decision)
                early = roll.own_margin(label)
                if early < 0.0:
                    info[f"rollout_dominance_margin{key}"] = early
                    continue
            info[f"rollout_{label}"] = float(roll.totals(label).mean())
            pair = {"greedy": roll.curves["greedy"], "optimised": roll.curves[label]}
            if self.checks == "every-image":
                margin = _step_margin(pair, roll.context.remaining_s, self.confidence)
            else:
                margin = _dominance_margin(pair, roll.context.remaining_s, self.confidence)
            info[f"rollout_dominance_margin{key}"] = margin
            if margin >= 0.0:
                return label, info
        return "greedy", info

    def _best_total(self, roll: _Rollouts, candidates: dict) -> tuple[str, dict]:
        """The candidate with the higher mean total or, with ``confidence``, the
        optimised one only if its paired advantage's lower bound is above zero."""
        values = {label: roll.totals(label) for label in candidates}
        total = {k: float(v.mean()) for k, v in values.items()}
        info = {f"rollout_{k}": v for k, v in total.items()}
        if self.confidence is not None and {"greedy", "optimised"} <= set(values):
            from scipy import stats

            d = values["optimised"] - values["greedy"]
            half = stats.t.ppf(self.confidence, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
            info["rollout_advantage_low"] = float(d.mean() - half)
            return ("optimised" if d.mean() - half > 0.0 else "greedy"), info
        return max(total, key=total.get), info

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """Waypoints ((H, 3), m) of the plans to try after the optimised one, by label:
        ``"optimised-<a>"`` a fraction ``a`` of the way from ``greedy``'s waypoints to
        ``optimised``'s, for each ``a`` in ``shrink``."""
        return {f"optimised-{a:g}": greedy + a * (optimised - greedy) for a in self.shrink}


class _Rollouts:
    """One :meth:`Rollout.choose` call's rollouts: per candidate and draw, its simulated
    gain plus its continuation's (:meth:`totals`), and the value curves they trace
    (``curves[label]``: one ``(times, values)`` per draw)."""

    def __init__(self, rule: Rollout, context: AcceptanceContext, candidates, sims, seeds):
        self.rule, self.context, self.candidates = rule, context, candidates
        self.sims, self.seeds = sims, seeds
        self.curves: dict = {}

    def totals(self, label) -> np.ndarray:
        """Per draw, the candidate's gain plus its continuation's (and its curve)."""
        context = self.context
        cand = self.candidates[label]
        poses, flown = _poses(context, cand)
        end = cand.trajectory.waypoints[-1]
        left = context.remaining_s - flown
        shots = context.ev.image_times(flown)  # the times of ``poses``
        per_draw = []
        for s, seq in zip(self.sims, self.seeds, strict=True):
            rng = np.random.default_rng(seq)
            if self.rule.checks == "every-image":  # the value after every image
                per_draw.append(self._every_image(label, s, rng, poses, shots, flown, end, left))
            else:
                per_draw.append(self._after_plans(label, s, rng, poses, flown, end, left))
        return np.array(per_draw)

    def _every_image(self, label, s, rng, poses, shots, flown, end, left) -> float:
        """One draw's total, its curve the value after every image (the plan's, then the
        continuation's on the mission's camera clock)."""
        context = self.context
        each, after = s.run_each(poses) if len(poses) else (np.zeros(0), s.logodds)
        gain = float(each.sum())
        marks: list = []
        phase = (context.ev.first_image_s - flown) % context.scenario.camera.period_s
        later = plan_continuation(context, after, end, left, rng, images=marks, phase_s=phase)
        t_k = np.concatenate([[0.0], shots, [flown + e for e, _ in marks]])
        v_k = np.concatenate([[0.0], np.cumsum(each), [gain + v for _, v in marks]])
        self.curves.setdefault(label, []).append((t_k, v_k))
        return gain + later

    def _after_plans(self, label, s, rng, poses, flown, end, left) -> float:
        """One draw's total; with plan continuations its curve the value at every plan's
        end."""
        context = self.context
        gain, after = s.run(poses) if len(poses) else (0.0, s.logodds)
        if self.rule.continuation != "plans":
            return gain + greedy_continuation(context, after, end, left, rng)
        ends: list = []
        later = plan_continuation(context, after, end, left, rng, ends)
        t_k = np.array([0.0, flown] + [flown + e for e, _ in ends])
        v_k = np.array([0.0, gain] + [gain + v for _, v in ends])
        self.curves.setdefault(label, []).append((t_k, v_k))
        return gain + later

    def own_margin(self, label) -> float:
        """The margin over greedy's curve at the candidate's own image times before
        its end, where its full curve is its own images' (the continuation starts at
        its end): an upper bound of the every-image margin, so only a negative one
        decides."""
        context, sims = self.context, self.sims
        poses, flown = _poses(context, self.candidates[label])
        shots = context.ev.image_times(flown)
        each = [s.run_each(poses)[0] if len(poses) else np.zeros(0) for s in sims]
        own = [(np.append(0.0, shots), np.append(0.0, np.cumsum(e))) for e in each]
        checks = shots[(shots > 0.0) & (shots < flown - 1e-6)]
        pair = {"greedy": self.curves["greedy"], "optimised": own}
        return _step_margin(pair, context.remaining_s, self.rule.confidence, checks)


def greedy_continuation(
    context: AcceptanceContext,
    logodds: np.ndarray,
    position,
    time_s: float,
    rng: np.random.Generator | None = None,
) -> float:
    """Value a greedy continuation collects in ``time_s`` seconds from ``position``
    ((3,), m) on the belief ``logodds`` ((ny, nx)).

    It flies straight hops between lattice points, each time to the point with the
    best expected-gain rate from where it is
    (:func:`~ipp_opt.planning.viewpoints.best_next`), taking an image every camera
    period on the way, as the mission does (at the point reached at the mission's
    average hop speed).  With ``rng`` the images' observations are *sampled* from the
    sensor model (as the plan's own images are scored, unbiased for what the hops
    would realise); without, each image is worth its expected drop and advances the
    belief with its ML observation.  Returns the summed value (the objective's
    units)."""
    sc = context.scenario
    period = sc.camera.period_s
    limits = limits_of(context.constraints)
    prev = np.asarray(position, float)
    logodds = np.asarray(logodds)
    total, clock = 0.0, 0.0  # seconds flown; images at every multiple of the period
    while clock + period <= time_s:
        grid = OccupancyGrid(
            logodds.shape, clamp=context.grid.clamp, logodds=logodds, inside=context.grid.inside
        )
        sim = MLSimulation(sc.sensor, grid, context.cell_value, "expected")
        i, rate, hop_s = best_next(sim, context.lattice, prev, limits, period)
        if not np.isfinite(rate) or rate <= 0.0:
            break
        target = context.lattice[i]
        step = max(hop_s, period)
        end = min(clock + step, time_s)
        shots = period * np.arange(np.floor(clock / period) + 1, np.floor(end / period) + 1)
        frac = np.clip((shots - clock) / step, 0.0, 1.0)[:, None]
        poses = prev + frac * (target - prev)
        if rng is not None:  # value the hop's images as the plan's are: sampled
            sim = MLSimulation(sc.sensor, grid, context.cell_value, "sampled", rng)
        gain, logodds = sim.run(poses)
        total += gain
        clock += step
        prev = target
    return total


CHECK_EVERY_S = 25.0  # the dominance test compares the value curves this often


def _dominance_margin(curves: dict, remaining_s: float, confidence: float | None = None) -> float:
    """The smallest margin of the ``"optimised"`` value curve (linear between plan ends)
    over greedy's at the check times, every :data:`CHECK_EVERY_S` from when both plans
    have ended to the end of the budget: of the means over the draws or, with
    ``confidence``, of the one-sided Student-t lower bound of the paired difference (per
    draw, same observations).  Non-negative: the optimised curve dominates."""
    start = max(max(t[1] for t, _ in curves[k]) for k in ("greedy", "optimised"))
    checks = np.append(np.arange(start, remaining_s, CHECK_EVERY_S), remaining_s)

    def per_draw(label):
        return np.array([np.interp(checks, t, v) for t, v in curves[label]])

    return _lowest(per_draw("optimised") - per_draw("greedy"), confidence)


def _step_margin(
    curves: dict, remaining_s: float, confidence: float | None = None, checks=None
) -> float:
    """As :func:`_dominance_margin` for curves of the value after every image (steps at
    the image times, which both candidates share: the camera's clock), checked at every
    image time of either up to the end of the budget (or at the times ``checks``)."""
    if checks is None:
        times = np.unique(np.concatenate([t for k in curves for t, _ in curves[k]]))
        checks = times[(times > 0.0) & (times <= remaining_s + 1e-9)]

    def per_draw(label):  # the value after the last image at or before each check
        return np.array(
            [v[np.searchsorted(t, checks + 1e-6, side="right") - 1] for t, v in curves[label]]
        )

    if checks.size == 0:
        return 0.0
    return _lowest(per_draw("optimised") - per_draw("greedy"), confidence)


def _lowest(d: np.ndarray, confidence: float | None) -> float:
    """The smallest over the checks (columns of ``d``, (draws, checks)) of the mean
    difference or, with ``confidence``, of its one-sided Student-t lower bound."""
    margin = d.mean(axis=0)
    if confidence is not None:
        from scipy import stats

        n = d.shape[0]
        margin = margin - stats.t.ppf(confidence, n - 1) * d.std(axis=0, ddof=1) / np.sqrt(n)
    return float(margin.min())


@dataclass(frozen=True)
class _FixedValue:
    """An objective whose cell value never changes (the continuation's)."""

    value: object
    name: str = "continuation"

    def at(self, t, budget_s, rng):
        return self

    def cell_value(self, scenario):
        return self.value


def plan_continuation(
    context: AcceptanceContext,
    logodds: np.ndarray,
    position,
    time_s: float,
    rng: np.random.Generator,
    ends: list | None = None,
    images: list | None = None,
    phase_s: float = 0.0,
) -> float:
    """Value the greedy *planner* collects in ``time_s`` seconds from ``position``
    ((3,), m, at rest) on the belief ``logodds``: greedy horizons of
    ``context.horizon`` lattice viewpoints (with intermediates), each flown as a
    minimum-snap plan from rest to rest at the limits, an image every camera period,
    observations sampled with ``rng``; as the mission flies greedy plans (without
    the segment-timing NLP).  Returns the summed value (the objective's units); with
    a list ``ends``, appends ``(seconds, value so far)`` at the end of every plan, with
    a list ``images`` after every image.  The camera fires ``phase_s`` seconds after
    the continuation starts and every period after (0: at its start).  Two
    approximations: a plan that ends exactly on an image time gets that image again at
    the continuation's start, and the continuation stops when less than a period is
    left, even if the camera would still fire before the budget ends."""
    sc = context.scenario
    period = sc.camera.period_s
    objective = _FixedValue(context.cell_value)
    pos = np.asarray(position, float)
    logodds = np.asarray(logodds)
    total, clock = 0.0, 0.0
    while time_s - clock >= period:
        grid = OccupancyGrid(
            logodds.shape, clamp=context.grid.clamp, logodds=logodds, inside=context.grid.inside
        )
        vps = select_viewpoints(
            sc,
            grid,
            context.lattice,
            objective,
            pos,
            0.0,
            rng,
            context.horizon,
            context.n_intermediate,
            "expected",
            constraints=context.constraints,
        )
        sim = MLSimulation(sc.sensor, grid, context.cell_value, "sampled", rng)
        first = (phase_s - clock) % period
        ev = PathEvaluator.from_state(
            sc,
            sim,
            context.generator,
            BoundaryState(pos),
            first,
            1.0,
            time_s - clock,
            constraints=context.constraints,
        )
        cand = ev.evaluate(vps.waypoints)
        flown = min(cand.trajectory.duration, time_s - clock)
        if cand.image_times.size == 0 or flown <= 0:
            break
        if images is None:
            gain, logodds = sim.run(cand.trajectory(cand.image_times))
        else:
            each, logodds = sim.run_each(cand.trajectory(cand.image_times))
            images.extend(
                zip((clock + cand.image_times).tolist(), total + np.cumsum(each), strict=True)
            )
            gain = float(each.sum())
        total += gain
        clock += flown
        pos = cand.trajectory.waypoints[-1]
        if ends is not None:
            ends.append((clock, total))
    return total


def _check_draws(draws) -> None:
    if isinstance(draws, bool) or int(draws) != draws or draws < 1:
        raise ValueError(f"acceptance.draws must be an integer >= 1, got {draws!r}")
