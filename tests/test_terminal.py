"""Terminal values: the next step's worth from the belief a candidate leaves
(issue [Payoff] deliverable 4: the utility prefers a map whose uncertainty one image
can take whole over the same uncertainty fragmented)."""

from __future__ import annotations

import numpy as np
import pytest

from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.belief import entropy_bits
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.lattice import Lattice
from ipp_opt.planning.objectives import rate
from ipp_opt.planning.terminal import NextImage
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap, velocity_ramp_times

SCEN = Scenario()
LATTICE = Lattice().points(SCEN.field, SCEN.camera)
CERTAIN = -8.0  # log-odds of a cell known to be free of weeds


def evaluator(logodds, terminal=None, remaining_s=300.0):
    grid = OccupancyGrid(SCEN.field.shape, logodds=logodds)
    sim = MLSimulation(SCEN.sensor, grid, entropy_bits, "expected")
    start = BoundaryState(np.array([25.0, 25.0, 20.0]))
    return PathEvaluator.from_state(
        SCEN, sim, ClosedFormMinSnap(), start, 0.0, 1.0, remaining_s, terminal
    )


def test_next_image_is_the_best_lattice_image_with_its_travel_time():
    rng = np.random.default_rng(0)
    logodds = rng.normal(0.0, 1.5, SCEN.field.shape)
    ev = evaluator(logodds)
    end = np.array([10.0, 40.0, 12.0])
    gain, seconds = NextImage(LATTICE).value(ev, logodds, end)
    sim = MLSimulation(
        SCEN.sensor, OccupancyGrid(SCEN.field.shape, logodds=logodds), entropy_bits, "expected"
    )
    best = -np.inf
    for p in LATTICE:  # brute force: every lattice point's rate
        if np.linalg.norm(p - end) < 0.5:
            continue
        t = velocity_ramp_times(np.vstack([end, p]), SCEN.limits)[0]
        r = rate(sim.gain(p[None]), t, SCEN.camera.period_s)
        if r > best:
            best, want = r, (r * max(t, SCEN.camera.period_s), max(t, SCEN.camera.period_s))
    assert gain == pytest.approx(want[0], rel=1e-9) and seconds == pytest.approx(want[1])


def test_a_block_of_uncertainty_is_worth_more_than_the_same_fragmented():
    """Same number of uncertain cells, same entropy: one 10 x 10 m block, or spread as a
    sparse pattern over the field. One image takes the block; the fragments need many."""
    block = np.full(SCEN.field.shape, CERTAIN)
    block[30:50, 30:50] = 0.0  # 400 cells, 10 x 10 m
    scattered = np.full(SCEN.field.shape, CERTAIN)
    scattered[::5, ::5] = 0.0  # 400 cells, one in 25, everywhere
    assert entropy_bits(block).sum() == pytest.approx(entropy_bits(scattered).sum())
    end = np.array([25.0, 25.0, 14.0])
    nb = NextImage(LATTICE).value(evaluator(block), block, end)[0]
    ns = NextImage(LATTICE).value(evaluator(scattered), scattered, end)[0]
    assert nb > 2.0 * ns


def test_the_evaluator_adds_the_terminal_step_to_the_rate():
    rng = np.random.default_rng(1)
    logodds = rng.normal(0.0, 1.0, SCEN.field.shape)
    plain = evaluator(logodds)
    with_next = evaluator(logodds, NextImage(LATTICE))
    wps = np.array([[15.0, 15.0, 15.0], [35.0, 20.0, 18.0]])
    a, b = plain.evaluate(wps), with_next.evaluate(wps)
    _, after = plain.sim.run(np.clip(a.trajectory(a.image_times), plain.lower, plain.upper))
    g, s = NextImage(LATTICE).value(plain, after, a.trajectory.waypoints[-1])
    assert b.utility == pytest.approx((a.gain + g) / (a.trajectory.duration + s), rel=1e-6)
    assert b.gain == pytest.approx(a.gain, rel=1e-9)  # the plan's own gain is unchanged
    # no budget left after the plan: no terminal step
    short = evaluator(logodds, NextImage(LATTICE), remaining_s=a.trajectory.duration)
    assert short.evaluate(wps).utility == pytest.approx(a.utility, rel=1e-9)
