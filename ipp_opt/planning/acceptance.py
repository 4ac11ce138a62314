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
  off, not only faster now.  It is composed of parts: its continuation
  (:class:`HopsContinuation`, or :class:`PlanContinuation`, which flies greedy plans),
  its verdict (:class:`BestTotal`, or :class:`Dominance`: the optimised plan must never
  be behind greedy's on the whole value curve, checked at :class:`PlanEnds` or after
  :class:`EveryImage`) and optional further candidates (:class:`Shrink`).

Each rule has ``choose(context, candidates) -> (label, info)`` where ``candidates``
maps a label to a scored :class:`~ipp_opt.planning.evaluation.Candidate` and
``info`` is a dict of numbers for the replan record.  The parts' interfaces are in
:mod:`ipp_opt.planning.parts`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.continuations import HopsContinuation, PlanContinuation
from ipp_opt.planning.objectives import Objective, TimeVarying
from ipp_opt.planning.parts import (
    Continuation,
    DominanceChecks,
    Flight,
    FurtherCandidates,
    Verdict,
)
from ipp_opt.planning.streams import part_rng
from ipp_opt.simulate import MLSimulation

AcceptanceContext = ReplanContext
"""What an acceptance rule may look at: the replan's
:class:`~ipp_opt.planning.context.ReplanContext` (``scenario``, belief ``grid``, the
scoring objective's ``cell_value``, ``lattice`` points ((M, 3), m), ``remaining_s``,
the camera's clock ``image_times`` / ``first_image_s`` (also as ``ev.image_times`` /
``ev.first_image_s``), ``rng`` (the replan's generator: fresh draws come from its
``"acceptance"`` stream, :func:`acceptance_rng`), the planner's trajectory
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


def acceptance_rng(context: AcceptanceContext) -> np.random.Generator:
    """The acceptance rule's generator: the ``"acceptance"`` stream of the replan's
    ``context.rng`` (:func:`~ipp_opt.planning.streams.part_rng`; a fresh generator each
    call, the same stream: call it once per :meth:`choose`)."""
    return part_rng(context.rng, "acceptance", label="context.rng")


def _fresh_sims(context: AcceptanceContext, draws: int, rng) -> list[MLSimulation]:
    """``draws`` sampled-gain simulations on fresh uniforms, one child generator of
    ``rng`` each, shared by all candidates (paired comparison)."""
    sc = context.scenario
    return [
        MLSimulation(sc.sensor, context.grid, context.cell_value, "sampled", g)
        for g in rng.spawn(draws)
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
        sims = _fresh_sims(context, self.draws, acceptance_rng(context))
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


# ---------------------------------------------------------------- the rollout's parts
# A Rollout is composed of a continuation (what the rest of the budget is valued with),
# a verdict (how the candidates' rollouts decide) and optional further candidates.


def _check_confidence(confidence) -> None:
    if confidence is None:
        return
    number = isinstance(confidence, int | float) and not isinstance(confidence, bool)
    if not (number and 0.5 <= float(confidence) < 1.0):
        raise ValueError(f"verdict.confidence must be None or in [0.5, 1), got {confidence!r}")


@dataclass(frozen=True)
class BestTotal:
    """The candidate with the higher mean total (its gain plus its continuation's) over
    the draws; with ``confidence`` (e.g. 0.95) the optimised plan is flown only if the
    one-sided Student-t lower bound of its paired advantage over the greedy plan (per
    draw: its total minus greedy's, same observations and continuation draws) is above
    zero (needs ``draws >= 2``)."""

    confidence: float | None = None

    def __post_init__(self):
        _check_confidence(self.confidence)

    def draw(self, roll: Rollouts, label: str, sim, rng, flight: Flight) -> float:
        """One draw's total of candidate ``label``."""
        gain, after = sim.run(flight.poses) if len(flight.poses) else (0.0, sim.logodds)
        return gain + roll.continuation.value(roll.context, after, flight.end, flight.left, rng)

    def choose(self, roll: Rollouts, candidates: dict, skip_behind: bool = True):
        """``(label, info)`` by the totals."""
        return _best_total(roll, candidates, self.confidence)


@dataclass(frozen=True)
class PlanEnds:
    """Dominance checked on the value curves linear between plan ends, every
    :data:`CHECK_EVERY_S` seconds from when both plans have ended to the end of the
    budget."""

    def draw(self, roll: Rollouts, label: str, sim, rng, flight: Flight) -> float:
        """One draw's total; its curve (the value at every plan's end) in ``roll.curves``."""
        gain, after = sim.run(flight.poses) if len(flight.poses) else (0.0, sim.logodds)
        ends: list = []
        later = roll.continuation.value(roll.context, after, flight.end, flight.left, rng, ends)
        t_k = np.array([0.0, flight.flown] + [flight.flown + e for e, _ in ends])
        v_k = np.array([0.0, gain] + [gain + v for _, v in ends])
        roll.curves.setdefault(label, []).append((t_k, v_k))
        return gain + later

    def margin(self, pair: dict, remaining_s: float, confidence) -> float:
        return _dominance_margin(pair, remaining_s, confidence)

    def early_margin(self, roll: Rollouts, label: str, confidence) -> float | None:
        """None: no shortcut."""
        return None


@dataclass(frozen=True)
class EveryImage:
    """Dominance checked after every image, from the plan's first to the end of the
    budget (each image's gain from :meth:`~ipp_opt.simulate.MLSimulation.run_each`, the
    continuation's camera on the mission's clock, so both candidates' images fall at the
    same times): a plan that takes its gains later than greedy's, or leaves the next plan
    a slower start, is then behind somewhere, and is not flown."""

    def draw(self, roll: Rollouts, label: str, sim, rng, flight: Flight) -> float:
        """One draw's total; its curve (the value after every image) in ``roll.curves``."""
        context = roll.context
        poses, flown = flight.poses, flight.flown
        each, after = sim.run_each(poses) if len(poses) else (np.zeros(0), sim.logodds)
        gain = float(each.sum())
        marks: list = []
        phase = (context.ev.first_image_s - flown) % context.scenario.camera.period_s
        later = roll.continuation.value(
            context, after, flight.end, flight.left, rng, images=marks, phase_s=phase
        )
        t_k = np.concatenate([[0.0], flight.shots, [flown + e for e, _ in marks]])
        v_k = np.concatenate([[0.0], np.cumsum(each), [gain + v for _, v in marks]])
        roll.curves.setdefault(label, []).append((t_k, v_k))
        return gain + later

    def margin(self, pair: dict, remaining_s: float, confidence) -> float:
        return _step_margin(pair, remaining_s, confidence)

    def early_margin(self, roll: Rollouts, label: str, confidence) -> float | None:
        """The margin during the candidate's own images (:meth:`Rollouts.own_margin`): if
        negative it fails whatever its continuation does (an exact shortcut)."""
        return roll.own_margin(label, confidence)


@dataclass(frozen=True)
class Dominance:
    """The optimised plan (then each further candidate, in order) is flown only if its
    value curve is at least greedy's at every check (``checks``: :class:`PlanEnds` or
    :class:`EveryImage`): on the mean over the draws, or with ``confidence`` on the
    paired Student-t lower bound.  A plan ahead now but behind later is not flown
    (docs/planning.md, "The dominance rule").  Needs :class:`PlanContinuation` (its
    curves)."""

    checks: PlanEnds | EveryImage = PlanEnds()
    confidence: float | None = None

    def __post_init__(self):
        _check_confidence(self.confidence)
        if not isinstance(self.checks, DominanceChecks):
            raise ValueError(
                f"verdict.checks must be PlanEnds() or EveryImage(), got {self.checks!r}"
            )

    def draw(self, roll: Rollouts, label: str, sim, rng, flight: Flight) -> float:
        """One draw's total, its curve traced by ``checks``."""
        return self.checks.draw(roll, label, sim, rng, flight)

    def choose(self, roll: Rollouts, candidates: dict, skip_behind: bool = True):
        """The optimised plan, then the further ones in order, until one dominates
        greedy's value curve; greedy if none does.  ``skip_behind``: take the
        :meth:`EveryImage.early_margin` shortcut (the same decisions)."""
        if "greedy" not in candidates or len(candidates) < 2:
            return _best_total(roll, candidates, self.confidence)
        info = {"rollout_greedy": float(roll.totals("greedy").mean())}
        for label in candidates:
            if label == "greedy":
                continue
            key = "" if label == "optimised" else f"_{label}"
            early = self.checks.early_margin(roll, label, self.confidence) if skip_behind else None
            if early is not None and early < 0.0:  # behind already: not rolled out
                info[f"rollout_dominance_margin{key}"] = early
                continue
            info[f"rollout_{label}"] = float(roll.totals(label).mean())
            pair = {"greedy": roll.curves["greedy"], "optimised": roll.curves[label]}
            margin = self.checks.margin(pair, roll.context.remaining_s, self.confidence)
            info[f"rollout_dominance_margin{key}"] = margin
            if margin >= 0.0:
                return label, info
        return "greedy", info


@dataclass(frozen=True)
class Shrink:
    """Further candidates for :class:`Dominance`: the plans a fraction of the way from the
    greedy waypoints to the optimised ones, labels ``"optimised-<fraction>"``, tried in
    order after the optimised plan."""

    fractions: tuple[float, ...] = (0.5, 0.25)

    def __post_init__(self):
        fractions = tuple(self.fractions)
        number = all(isinstance(a, int | float) and not isinstance(a, bool) for a in fractions)
        if not fractions or not number or not all(0.0 < a < 1.0 for a in fractions):
            raise ValueError(
                "candidates.fractions must be one or more numbers in (0, 1), got "
                f"{self.fractions!r}"
            )
        object.__setattr__(self, "fractions", tuple(float(a) for a in fractions))

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """``{"optimised-<a>": greedy + a (optimised - greedy)}`` ((H, 3) m) per fraction."""
        return {f"optimised-{a:g}": greedy + a * (optimised - greedy) for a in self.fractions}


@dataclass(frozen=True)
class Rollout:
    """The candidate with the higher *total* value within the budget on ``draws`` fresh
    sets of sampled observations: the candidate's gain plus a greedy continuation's from
    where it ends, composed of

    - ``continuation``: :class:`HopsContinuation` (default) or :class:`PlanContinuation`;
    - ``verdict``: :class:`BestTotal` (default; the higher mean total, or with
      ``confidence`` a paired t test) or :class:`Dominance` (a value curve never below
      greedy's; needs :class:`PlanContinuation`);
    - ``candidates``: ``None`` (default) or :class:`Shrink` (plans part of the way from
      greedy's to the optimised one, tried in order; needs :class:`Dominance`).

    ``value``: the objective the rule measures in, e.g. ``Information()`` to compare in
    the mission's metric (entropy) whatever objective the replan scored with; ``None``
    (default) measures in the replan's scoring objective.  ``lookahead``: judge only to
    ``(1 + lookahead)`` times greedy's plan duration (``None``: to the end of the budget).

    The old keyword form (``continuation="plans", dominance=True, shrink=(0.5,),
    checks="every-image", confidence=0.95``) is :meth:`from_flags`.
    """

    draws: int = 2
    continuation: HopsContinuation | PlanContinuation = HopsContinuation()
    verdict: BestTotal | Dominance = BestTotal()
    candidates: Shrink | None = None
    value: object | None = None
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
        if self.value is not None and (
            isinstance(self.value, TimeVarying) or not isinstance(self.value, Objective)
        ):
            raise ValueError(
                "acceptance.value must be None or an objective with a fixed cell value "
                f"(Information(), Classification()), got {self.value!r}"
            )
        self._check_parts()

    def _check_parts(self) -> None:
        """The composition: each part of its kind (its protocol in
        :mod:`ipp_opt.planning.parts`); the cross-rules that remain."""
        for key, protocol, v, shipped in (
            (
                "continuation",
                Continuation,
                self.continuation,
                "HopsContinuation(), PlanContinuation()",
            ),
            ("verdict", Verdict, self.verdict, "BestTotal(...), Dominance(...)"),
            ("candidates", FurtherCandidates, self.candidates, "None, Shrink(...)"),
        ):
            if not (isinstance(v, protocol) or (v is None and key == "candidates")):
                old = " (the old keyword form is Rollout.from_flags)" if str(v) in OLD_FLAGS else ""
                raise ValueError(
                    f"acceptance.{key} must be a {protocol.__name__} ({shipped}), got {v!r}{old}"
                )
        if isinstance(self.verdict, Dominance) and not isinstance(
            self.continuation, PlanContinuation
        ):
            raise ValueError(
                f"acceptance.verdict {self.verdict!r} needs the plan continuation's curves: "
                f"acceptance.continuation=PlanContinuation(), got {self.continuation!r}"
            )
        if self.candidates is not None and not isinstance(self.verdict, Dominance):
            raise ValueError(
                f"acceptance.candidates {self.candidates!r} needs acceptance.verdict="
                f"Dominance(...) (the first that dominates is flown), got {self.verdict!r}"
            )
        confidence = self.verdict.confidence
        if confidence is not None and self.draws < 2:
            raise ValueError(
                f"acceptance.draws must be >= 2 with a verdict confidence, got "
                f"draws={self.draws!r}, confidence={confidence!r}"
            )

    @classmethod
    def from_flags(
        cls,
        draws: int = 2,
        confidence: float | None = None,
        continuation: str = "hops",
        dominance: bool = False,
        value=None,
        shrink: tuple = (),
        checks: str = "plan-ends",
        lookahead: float | None = None,
    ) -> Rollout:
        """The rule the old keyword form ``Rollout(draws, confidence, continuation,
        dominance, value, shrink, checks, lookahead)`` meant, composed (the old spelling
        ``checks="plans"`` is ``"plan-ends"``)."""
        if continuation not in CONTINUATIONS:
            raise ValueError(
                f"acceptance.continuation must be one of {CONTINUATIONS}, got {continuation!r}"
            )
        checks = OLD_CHECKS.get(checks, checks)
        if checks not in CHECKS:
            raise ValueError(f"acceptance.checks must be one of {CHECKS}, got {checks!r}")
        if not isinstance(dominance, bool):
            raise ValueError(f"acceptance.dominance must be true or false, got {dominance!r}")
        if checks != "plan-ends" and not dominance:
            raise ValueError(f"acceptance.checks={checks!r} needs acceptance.dominance=True")
        if tuple(shrink) and not dominance:
            raise ValueError(f"acceptance.shrink={shrink!r} needs acceptance.dominance=True")
        _check_confidence(confidence)
        if dominance:
            verdict = Dominance(CHECK_KINDS[checks](), confidence)
        else:
            verdict = BestTotal(confidence)
        return cls(
            draws=draws,
            continuation=CONTINUATION_KINDS[continuation](),
            verdict=verdict,
            candidates=Shrink(tuple(shrink)) if tuple(shrink) else None,
            value=value,
            lookahead=lookahead,
        )

    def choose(
        self, context: AcceptanceContext, candidates: dict, *, skip_behind: bool = True
    ) -> tuple[str, dict]:
        """``(label, info)`` (see the class docstring).  ``skip_behind`` (with
        ``Dominance(checks=EveryImage())``): do not roll out the continuation of a
        candidate already behind greedy's during its own images (an exact shortcut: the
        same decisions; ``False`` rolls every one out, as tests do to check that)."""
        if self.value is not None:  # measure in this objective, not the replan's
            context = dataclasses.replace(
                context, cell_value=self.value.cell_value(context.scenario)
            )
        if self.lookahead is not None and "greedy" in candidates:
            until = (1.0 + self.lookahead) * candidates["greedy"].trajectory.duration
            context = dataclasses.replace(context, remaining_s=min(context.remaining_s, until))
        rng = acceptance_rng(context)
        sims = _fresh_sims(context, self.draws, rng)
        # one continuation generator per draw, the same for every candidate (paired)
        seeds = [g.bit_generator.seed_seq for g in rng.spawn(self.draws)]
        roll = Rollouts(self, context, candidates, sims, seeds)
        return self.verdict.choose(roll, candidates, skip_behind)

    def extra_candidates(self, greedy: np.ndarray, optimised: np.ndarray) -> dict:
        """Waypoints ((H, 3), m) of the plans to try after the optimised one, by label
        (``candidates``' :meth:`Shrink.extra_candidates`; ``{}`` without)."""
        if self.candidates is None:
            return {}
        return self.candidates.extra_candidates(greedy, optimised)


def dominance_every(value: Objective | None = None) -> Rollout:
    """The rollout of the ``*-dominant-every-nlp`` formulations: greedy plans to the end
    of the budget, shrunk candidates (0.5, 0.25 of the way), and the optimised (or a
    shrunk) plan flown only if its value curve is never behind greedy's after any image;
    ``value``: measured in this objective (``None``: the replan's)."""
    return Rollout(
        continuation=PlanContinuation(),
        verdict=Dominance(checks=EveryImage()),
        candidates=Shrink(fractions=(0.5, 0.25)),
        value=value,
    )


CONTINUATION_KINDS = dict(zip(CONTINUATIONS, (HopsContinuation, PlanContinuation), strict=True))
"""The old ``Rollout(continuation=...)`` strings' parts (the strings are their TOML kinds)."""
CHECK_KINDS = dict(zip(CHECKS, (PlanEnds, EveryImage), strict=True))
"""The old ``Rollout(checks=...)`` strings' parts (the strings are their TOML kinds)."""
OLD_FLAGS = (*CONTINUATIONS, *CHECKS, *OLD_CHECKS)


def _best_total(roll: Rollouts, candidates: dict, confidence) -> tuple[str, dict]:
    """The candidate with the higher mean total or, with ``confidence``, the optimised
    one only if its paired advantage's lower bound is above zero."""
    values = {label: roll.totals(label) for label in candidates}
    total = {k: float(v.mean()) for k, v in values.items()}
    info = {f"rollout_{k}": v for k, v in total.items()}
    if confidence is not None and {"greedy", "optimised"} <= set(values):
        from scipy import stats

        d = values["optimised"] - values["greedy"]
        half = stats.t.ppf(confidence, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
        info["rollout_advantage_low"] = float(d.mean() - half)
        return ("optimised" if d.mean() - half > 0.0 else "greedy"), info
    return max(total, key=total.get), info


class Rollouts:
    """One :meth:`Rollout.choose` call's rollouts: per candidate and draw, its simulated
    gain plus its continuation's (:meth:`totals`, as the rule's verdict draws them), and
    the value curves a :class:`Dominance` verdict traces (``curves[label]``: one
    ``(times, values)`` per draw).  Its ``continuation`` and ``context`` are the rule's
    and the (value- and lookahead-adjusted) acceptance context."""

    def __init__(self, rule: Rollout, context: AcceptanceContext, candidates, sims, seeds):
        self.rule, self.context, self.candidates = rule, context, candidates
        self.continuation = rule.continuation
        self.sims, self.seeds = sims, seeds
        self.curves: dict = {}

    def totals(self, label) -> np.ndarray:
        """(draws,) the candidate's gain plus its continuation's, per draw."""
        context = self.context
        cand = self.candidates[label]
        poses, flown = _poses(context, cand)
        flight = Flight(
            poses,
            context.ev.image_times(flown),  # the times of ``poses``
            flown,
            cand.trajectory.waypoints[-1],
            context.remaining_s - flown,
        )
        per_draw = []
        for s, seq in zip(self.sims, self.seeds, strict=True):
            rng = np.random.default_rng(seq)
            per_draw.append(self.rule.verdict.draw(self, label, s, rng, flight))
        return np.array(per_draw)

    def own_margin(self, label, confidence=None) -> float:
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
        return _step_margin(pair, context.remaining_s, confidence, checks)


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


def _check_draws(draws) -> None:
    if isinstance(draws, bool) or int(draws) != draws or draws < 1:
        raise ValueError(f"acceptance.draws must be an integer >= 1, got {draws!r}")
