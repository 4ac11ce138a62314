"""Randomness per part: each part of a replan draws from a named stream of its own
(ipp_opt.planning.streams), and each replan from a child of the mission's plan stream.

The property: a stream's draws do not depend on what was drawn from its parent or its
siblings. The mechanism, on real replans and missions: an optimiser or an acceptance
rule that draws more leaves every other part's draws, and the later replans, exactly as
they were."""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.planning.acceptance import HoldOut, acceptance_rng
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.online import mission_streams
from ipp_opt.planning.streams import PARTS, TAG, part_rng
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState

SCEN = Scenario()
SHORT = dataclasses.replace(Scenario(), budget_s=40.0)
names = st.text(min_size=1, max_size=12)

# ------------------------------------------------------------------ the streams


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**63),
    path=st.lists(st.integers(0, 5), max_size=3),
    pair=st.lists(names, min_size=2, max_size=2, unique=True),
    amounts=st.lists(st.integers(0, 3000), min_size=3, max_size=3),
)
def test_a_part_stream_ignores_the_draws_of_its_parent_and_siblings(seed, path, pair, amounts):
    def replan():  # the same replan generator, made afresh: a child at ``path``
        seq = np.random.SeedSequence(seed)
        for i in path:
            seq = seq.spawn(i + 1)[i]
        return np.random.default_rng(seq)

    a, b = pair
    fresh = replan()
    want_a, want_b = part_rng(fresh, a).random(5), part_rng(fresh, b).random(5)
    parent_first = fresh.random(5)

    used = replan()
    used.random(amounts[0])  # the parent draws ...
    used.spawn(2)  # ... and spawns children
    first = part_rng(used, a)
    first.random(amounts[1])  # sibling a draws
    first.spawn(3)
    np.testing.assert_array_equal(part_rng(used, b).random(5), want_b)
    got_b = part_rng(used, b)
    got_b.random(amounts[2])
    np.testing.assert_array_equal(part_rng(used, a).random(5), want_a)  # same name, same
    # different names, the parent and the parent's own children: different streams
    assert not np.array_equal(want_a, want_b)
    assert not np.array_equal(want_a, parent_first)
    for child in replan().spawn(3):
        assert not np.array_equal(child.random(5), want_a)


def test_a_part_key_is_the_parents_then_the_tag_then_the_names_crc():
    seq = np.random.SeedSequence(7).spawn(3)[2]
    got = part_rng(np.random.default_rng(seq), "gain")
    want = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(2, TAG, zlib.crc32(b"gain"))))
    np.testing.assert_array_equal(got.random(8), want.random(8))
    assert got.bit_generator.seed_seq.spawn_key == (2, TAG, zlib.crc32(b"gain"))
    assert len({zlib.crc32(n.encode()) for n in PARTS}) == len(PARTS)


def test_part_rng_refuses_a_generator_without_a_seed_sequence_and_a_bad_name():
    legacy = np.random.MT19937()
    legacy._legacy_seeding(3)  # a RandomState-style seed: no SeedSequence
    for bad in (np.random.Generator(legacy), np.random.RandomState(0), None, 3):
        with pytest.raises(ValueError, match=r"^rng must be a numpy.random.Generator made"):
            part_rng(bad, "gain")
    with pytest.raises(ValueError, match=r"^context.rng must be"):
        part_rng(None, "acceptance", label="context.rng")
    for bad in ("", 3, None):
        with pytest.raises(ValueError, match=r"^name must be a non-empty string"):
            part_rng(np.random.default_rng(0), bad)


# ------------------------------------------------------------------ one replan


@dataclasses.dataclass(frozen=True)
class Greedier:
    """An optimiser: ``inner`` with ``extra`` more uniforms drawn from ``problem.rng``,
    ``before`` or after its run; ``log`` marks when it ran."""

    inner: object
    extra: int
    before: bool = True
    log: list = dataclasses.field(default_factory=list, compare=False)

    @property
    def lattice(self):
        return self.inner.lattice

    def free_mask(self, is_global):
        return self.inner.free_mask(is_global)

    def minimise(self, problem):
        self.log.append("optimiser")
        if self.before:
            problem.rng.random(self.extra)
        res = self.inner.minimise(problem)
        if not self.before:
            problem.rng.random(self.extra)
        return res


@dataclasses.dataclass(frozen=True)
class Hungrier:
    """An acceptance rule: ``inner``'s choice, after ``extra`` uniforms drawn from the
    replan's generator and from the acceptance stream."""

    inner: object
    extra: int

    def choose(self, context, candidates):
        context.rng.random(self.extra)
        acceptance_rng(context).random(self.extra)
        return self.inner.choose(context, candidates)

    def extra_candidates(self, greedy, optimised):
        return self.inner.extra_candidates(greedy, optimised)


def small(**parts):
    """information-global with a small CMA-ES and two hold-out draws (quick)."""
    f = formulations.get("information-global")
    opt = dataclasses.replace(f.optimiser, popsize=6, iterations=4)
    return dataclasses.replace(f, **{"optimiser": opt, "acceptance": HoldOut(draws=2), **parts})


def record_uniforms(monkeypatch, log):
    """Log ``(sim number, new rows)`` whenever a sampled simulation draws uniforms."""
    draw, made = MLSimulation.uniforms, []

    def uniforms(self, n_images):
        have = self._uniforms.shape[0]
        out = draw(self, n_images)
        if out.shape[0] > have:
            if not any(s is self for s in made):
                made.append(self)
            tag = next(i for i, s in enumerate(made) if s is self)
            log.append((tag, out[have:].copy()))
        return out

    monkeypatch.setattr(MLSimulation, "uniforms", uniforms)


def replan_grid():
    rng = np.random.default_rng(4)
    grid = OccupancyGrid(SCEN.field.shape)
    truth = SCEN.sample_truth(rng)
    for _ in range(4):
        grid.apply(SCEN.sensor.observe(truth, [*rng.uniform(8, 42, 2), rng.uniform(8, 20)], rng))
    return grid


def test_an_optimiser_that_draws_more_leaves_the_gains_and_the_acceptance_draws(monkeypatch):
    """The sampled gains' uniforms (also those drawn while and after the optimiser ran)
    and the hold-out's are the same whatever the optimiser draws; so are the greedy
    plan's flown utility and its hold-out score."""
    runs = []
    for extra in (0, 5000):
        log: list = []
        opt = Greedier(small().optimiser, extra, log=log)
        f = small(optimiser=opt)
        start = BoundaryState(np.array([25.0, 25.0, 15.0]))
        with monkeypatch.context() as patch:
            record_uniforms(patch, log)
            # (a seed where both optimisers found a plan, so the hold-out had to choose)
            res = f.plan(SCEN, replan_grid(), start, 30.0, 1.0, np.random.default_rng(19))
        runs.append((log, res))
    per_sim = []
    for log, _ in runs:
        rows: dict = {}
        for entry in log:
            if entry != "optimiser":
                rows.setdefault(entry[0], []).append(entry[1])
        per_sim.append({k: np.concatenate(v) for k, v in rows.items()})
    (log0, a), (_, b) = runs
    assert set(per_sim[0]) == set(per_sim[1]) and len(per_sim[0]) == 3  # gain + 2 hold-out
    for k in per_sim[0]:
        n = min(len(per_sim[0][k]), len(per_sim[1][k]))
        np.testing.assert_array_equal(per_sim[0][k][:n], per_sim[1][k][:n])
    # the gains drew rows after the optimiser started (where one generator in call order
    # would have shifted them), and they matched
    after = log0[log0.index("optimiser") :]
    assert sum(len(e[1]) for e in after if e != "optimiser" and e[0] == 0) > 0
    assert a.objective_before == b.objective_before
    assert a.status["holdout_greedy"] == b.status["holdout_greedy"]


# ------------------------------------------------------------------ missions


class Spy:
    """A formulation: ``inner``'s plans, each kept in ``plans`` with the generator the
    mission handed it."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.plans: list = []
        self.rngs: list = []

    def plan(self, *args, **kwargs):
        self.rngs.append(args[5].bit_generator.seed_seq.spawn_key)
        out = self.inner.plan(*args, **kwargs)
        self.plans.append(out)
        return out


def fly(formulation, seed=2):
    """A 40 s mission replanning after every two viewpoints (several replans)."""
    spy = Spy(dataclasses.replace(formulation, replan_after=2))
    return run_mission(SHORT, spy, seed), spy


def assert_same_mission(a, b):
    (ra, sa), (rb, sb) = a, b
    assert len(sa.plans) == len(sb.plans) >= 2
    for p, q in zip(sa.plans, sb.plans, strict=True):
        np.testing.assert_array_equal(p.greedy_waypoints, q.greedy_waypoints)
        np.testing.assert_array_equal(p.waypoints, q.waypoints)
        assert (p.optimised_waypoints is None) == (q.optimised_waypoints is None)
        if p.optimised_waypoints is not None:
            np.testing.assert_array_equal(p.optimised_waypoints, q.optimised_waypoints)
        assert p.objective_before == q.objective_before
        assert p.objective_after == q.objective_after
        assert p.status["path"] == q.status["path"]
    np.testing.assert_array_equal(ra.trajectory.coeffs, rb.trajectory.coeffs)
    np.testing.assert_array_equal(ra.logodds, rb.logodds)


def test_replan_k_plans_with_child_k_of_the_plan_stream():
    _, spy = fly(small())
    plan = mission_streams(2)["plan"]
    assert spy.rngs == [(*plan.spawn_key, k) for k in range(len(spy.rngs))]


def test_an_optimiser_that_draws_more_leaves_the_later_replans_unchanged():
    base = small()
    hungry = small(optimiser=Greedier(base.optimiser, 5000, before=False))
    assert_same_mission(fly(base), fly(hungry))


def test_an_acceptance_rule_that_draws_more_leaves_the_optimiser_and_the_mission():
    base = small()
    hungry = small(acceptance=Hungrier(base.acceptance, 5000))
    a, b = fly(base), fly(hungry)
    assert any(p.optimised_waypoints is not None for p in a[1].plans)  # it had to choose
    assert_same_mission(a, b)
