"""Gradient refinement on the surrogate: never worse than its input, inside the bounds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.lattice import Lattice
from ipp_opt.planning.objectives import Classification, Information
from ipp_opt.planning.refine import SurrogateRefinement, affine_maps
from ipp_opt.planning.viewpoints import select_viewpoints
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap

SCEN = Scenario()
GEN = ClosedFormMinSnap()
AFFINE_TOL_M = 1e-8  # the affine map reproduces a fresh solve to round-off (m, m/s, m/s^2)
BOX_TOL_M = 1e-9  # refined waypoints may not leave the box or the trust region by more


def replan_state(seed, first_image_s=2.0, moving=False, n_images=None):
    """A belief after a few noisy images, a start, greedy viewpoints and the evaluator."""
    rng = np.random.default_rng(seed)
    truth = SCEN.sample_truth(rng)
    grid = OccupancyGrid(SCEN.field.shape)
    for _ in range(int(rng.integers(0, 10)) if n_images is None else n_images):
        pose = np.array([rng.uniform(5, 45), rng.uniform(5, 45), rng.uniform(8, 25)])
        grid.apply(SCEN.sensor.observe(truth, pose, rng))
    pos = np.array([rng.uniform(8, 42), rng.uniform(8, 42), rng.uniform(10, 40)])
    vel = rng.uniform(-0.5, 0.5, 3) if moving else np.zeros(3)
    start = BoundaryState(pos, vel)
    obj = Information()
    lattice = Lattice().points(SCEN.field, SCEN.camera)
    vps = select_viewpoints(SCEN, grid, lattice, obj, pos, 0.0, rng, 7, 1, "expected")
    sim = MLSimulation(SCEN.sensor, grid, obj.cell_value(SCEN), "sampled", rng)
    ctx = ReplanContext(
        SCEN,
        grid,
        start,
        0.0,
        first_image_s,
        rng,
        lattice=lattice,
        objective=obj,
        generator=GEN,
        remaining_s=SCEN.budget_s,
    )
    return ctx, PathEvaluator(ctx, sim), vps.waypoints


def refine(ref, ctx, ev, waypoints):
    """``ref`` on ``waypoints`` in ``ctx``, judged by ``ev``'s utility (as the planner)."""
    return ref.refine(ctx, waypoints, lambda w: ev.evaluate(w).utility)


def test_affine_maps_reproduce_the_generator():
    rng = np.random.default_rng(0)
    pts = np.vstack([[25.0, 25.0, 30.0], rng.uniform([0, 0, 5], [50, 50, 30], (5, 3))])
    start = BoundaryState(pts[0], [0.5, -0.3, 0.1], [0.1, 0.0, -0.2])
    times = rng.uniform(8.0, 20.0, 5)
    t = np.linspace(0.0, times.sum(), 37)
    maps = affine_maps(GEN, start, pts, times, t)
    other = pts.copy()
    other[1:] += rng.normal(0, 3, (5, 3))
    traj = GEN.solve(other, times, start).trajectory
    for order, (G, g0) in maps.items():
        assert np.allclose(G @ other[1:] + g0, traj(t, order), atol=AFFINE_TOL_M)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), moving=st.booleans())
def test_refinement_never_returns_a_worse_true_objective_and_stays_in_bounds(seed, moving):
    ctx, ev, wps = replan_state(seed, moving=moving)
    ref = SurrogateRefinement(max_iter=10)
    res = refine(ref, ctx, ev, wps)
    assert res.true_before == pytest.approx(ev.evaluate(wps).utility, rel=1e-12)
    returned = ev.evaluate(res.waypoints).utility
    assert returned >= res.true_before
    assert res.accepted == (res.true_after > res.true_before)
    if res.accepted:
        assert returned == pytest.approx(res.true_after, rel=1e-12)
    else:
        assert np.array_equal(res.waypoints, wps)
    assert res.waypoints.shape == wps.shape
    assert np.all(res.waypoints >= ev.lower - BOX_TOL_M)
    assert np.all(res.waypoints <= ev.upper + BOX_TOL_M)
    assert np.all(np.abs(res.waypoints - wps) <= ref.max_step_m + BOX_TOL_M)
    assert res.iterations >= 1 and res.status
    assert res.n_images >= 1 and res.n_cells >= 1


def test_refinement_improves_a_greedy_plan_on_a_fresh_map():
    # on a fresh map greedy plans leave room: the surrogate's gradient finds some
    ctx, ev, wps = replan_state(1, n_images=0)
    res = refine(SurrogateRefinement(), ctx, ev, wps)
    assert res.surrogate_after > res.surrogate_before
    assert res.accepted and res.true_after > res.true_before


def test_classification_is_skipped_and_returns_the_input():
    ctx, ev, wps = replan_state(2)
    ctx = dataclasses.replace(ctx, objective=Classification(), cell_value=None)
    res = refine(SurrogateRefinement(), ctx, ev, wps)
    assert res.status.startswith("skipped") and "classification" in res.status
    assert not res.accepted and np.array_equal(res.waypoints, wps)
    assert res.true_after == res.true_before


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"sharpness": -1.0}, "sharpness"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"max_step_m": float("inf")}, "max_step_m"),
        ({"samples_per_segment": 1}, "samples_per_segment"),
        ({"tol": 0.0}, "tol"),
        ({"max_wall_s": True}, "max_wall_s"),
    ],
)
def test_bad_settings_are_named(kw, word):
    with pytest.raises(ValueError, match=word):
        SurrogateRefinement(**kw)


def test_bad_waypoints_are_named():
    ctx, ev, _ = replan_state(3)
    with pytest.raises(ValueError, match="waypoints"):
        refine(SurrogateRefinement(), ctx, ev, np.zeros((3, 2)))
