"""Planner: lattice, objectives, greedy selection, CMA-ES, plans that can be flown."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import formulations
from ipp_opt import OccupancyGrid, Scenario
from ipp_opt.belief import logit
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.evaluation import PathEvaluator
from ipp_opt.planning.lattice import Lattice, LatticeDecoder
from ipp_opt.planning.objectives import Classification, Information, TimeVarying, rate
from ipp_opt.planning.parts import OptimisationProblem
from ipp_opt.planning.viewpoints import select_viewpoints
from ipp_opt.simulate import MLSimulation
from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap, check_dynamics

SCEN = Scenario()
LIMIT_TOL = 1e-6  # relative slack on the speed / acceleration limits on dense samples
DENSE_HZ = 200.0


def dense_ok(traj, limits, tol=LIMIT_TOL):
    t = np.linspace(0, traj.duration, max(int(traj.duration * DENSE_HZ), 2000))
    v = np.linalg.norm(traj(t, 1), axis=1).max()
    a = np.linalg.norm(traj(t, 2), axis=1).max()
    return v <= limits.max_speed * (1 + tol) and a <= limits.max_accel * (1 + tol), (v, a)


# ---------------------------------------------------------------- lattice
def test_lattice_levels_inset_by_half_footprint():
    lat = Lattice(altitudes=(8.0, 20.0, 30.0), counts=(16, 4, 1))
    pts = lat.points(SCEN.field, SCEN.camera)
    assert pts.shape == (21, 3)
    for h, n in ((8.0, 16), (20.0, 4), (30.0, 1)):
        level = pts[pts[:, 2] == h]
        assert len(level) == n
        half = h * np.tan(np.radians(30.0))
        if n > 1:
            assert level[:, 0].min() == pytest.approx(half)
            assert level[:, 0].max() == pytest.approx(50 - half)
            assert len(np.unique(level[:, 0])) == int(np.sqrt(n))
        else:
            assert level[0, :2] == pytest.approx([25.0, 25.0])


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"counts": (15, 4, 1)}, "perfect square"),
        ({"altitudes": (20.0, 8.0, 30.0)}, "increase"),
        ({"altitudes": (8.0,), "counts": (4, 1)}, "equal length"),
        ({"altitudes": (0.0, 8.0, 9.0)}, "positive"),
    ],
)
def test_lattice_rejects_bad_settings(kw, word):
    base = {"altitudes": (8.0, 20.0, 30.0), "counts": (16, 4, 1)}
    with pytest.raises(ValueError, match=word):
        Lattice(**{**base, **kw})


# ---------------------------------------------------------------- objectives
def test_information_gain_of_one_image_on_fresh_map_by_hand():
    grid = OccupancyGrid(SCEN.field.shape)
    h = 10.0
    sim = MLSimulation(SCEN.sensor, grid, Information().cell_value(SCEN))
    gain = sim.gain(np.array([[25.0, 25.0, h]]))
    # by hand: side 2*10*tan(30°) = 11.547 m -> cells whose centres lie in
    # [19.2265, 30.7735]: centres 19.25 .. 30.75 -> 24 per axis
    tp = -2.87356322e-04 * h**2 - 3.50574713e-03 * h + 9.63793103e-01
    fp = 3.50574713e-04 * h**2 - 5.22988506e-04 * h + 5.01724138e-02
    # prior p = 0.5: P(z = weed) = (tp + fp)/2 < 1/2 here, so the ML image says non-weed
    assert (tp + fp) / 2 < 0.5
    l_new = np.log((1 - tp) / (1 - fp))
    p = 1 / (1 + np.exp(-l_new))
    h_new = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
    assert gain == pytest.approx(24 * 24 * (1.0 - h_new), rel=1e-5)


def test_classification_gain_counts_cells_leaving_u():
    grid = OccupancyGrid(SCEN.field.shape)
    # certain everywhere except a 10 x 10 cell block
    grid.logodds[:] = 10.0
    grid.logodds[40:50, 40:50] = 0.0
    value = Classification().cell_value(SCEN)
    sim = MLSimulation(SCEN.sensor, grid, value)
    # a low image (h = 2 m, footprint ±1.15 m -> 4 x 4 cells) inside the block
    gain = sim.gain(np.array([[22.5, 22.5, 2.0]]))
    hit, miss = SCEN.classifier.increments(2.0)
    assert abs(hit) > logit(0.75) and abs(miss) > logit(0.75)  # one image classifies a cell
    assert gain == pytest.approx(16.0)
    assert value(grid.logodds).sum() == pytest.approx(100.0)


def test_time_varying_draws_classification_with_probability_t_over_b():
    tv = TimeVarying()
    rng = np.random.default_rng(3)
    n = 4000
    picks = [tv.at(225.0, 300.0, rng).name for _ in range(n)]
    frac = picks.count("classification") / n
    se = np.sqrt(0.75 * 0.25 / n)
    assert abs(frac - 0.75) < 5 * se
    assert tv.at(0.0, 300.0, rng).name == "information"
    assert tv.at(300.0, 300.0, rng).name == "classification"


def test_rate_floors_time_at_one_period():
    assert rate(10.0, 1.0, 5.0) == 2.0
    assert rate(10.0, 20.0, 5.0) == 0.5


# ---------------------------------------------------------------- greedy
def test_greedy_picks_the_obviously_best_viewpoint():
    grid = OccupancyGrid(SCEN.field.shape)
    grid.logodds[:] = 15.0  # everything known ...
    grid.logodds[75:95, 5:25] = 0.0  # ... but a 10 x 10 m patch around (7.5, 42.5)
    lattice = Lattice(altitudes=(8.0, 20.0, 30.0), counts=(16, 4, 1))
    pts = lattice.points(SCEN.field, SCEN.camera)
    vps = select_viewpoints(
        SCEN,
        grid,
        pts,
        Information(),
        np.array([25.0, 25.0, 30.0]),
        0.0,
        np.random.default_rng(0),
        horizon=2,
        n_intermediate=1,
    )
    first = vps.waypoints[vps.is_global][0]
    # oracle: brute force over the lattice with the slow public API
    best, best_rate = None, -np.inf
    from ipp_opt.trajectory import velocity_ramp_times

    for c in pts:
        if np.linalg.norm(c - [25.0, 25.0, 30.0]) < 0.5:  # where it already is: not a move
            continue
        g = grid.copy()
        h0 = g.entropy()
        g.apply(SCEN.sensor.observe_ml(g.logodds, c))
        t = velocity_ramp_times(np.vstack([[25.0, 25.0, 30.0], c]), SCEN.limits)[0]
        r = (h0 - g.entropy()) / max(t, SCEN.camera.period_s)
        if r > best_rate:
            best, best_rate = c, r
    assert first == pytest.approx(best)
    assert np.hypot(first[0] - 7.5, first[1] - 42.5) < 10.0  # over the patch
    assert vps.is_global.tolist() == [False, True]
    assert vps.waypoints[0] == pytest.approx((np.array([25.0, 25.0, 30.0]) + first) / 2)


def test_greedy_fills_the_horizon_with_intermediates():
    grid = OccupancyGrid(SCEN.field.shape)
    pts = Lattice().points(SCEN.field, SCEN.camera)
    vps = select_viewpoints(
        SCEN,
        grid,
        pts,
        Information(),
        SCEN.start.position,
        0.0,
        np.random.default_rng(0),
        horizon=7,
        n_intermediate=1,
    )
    assert vps.waypoints.shape == (7, 3)
    assert vps.is_global.tolist() == [False, True, False, True, False, True, True]
    gaps = np.linalg.norm(np.diff(np.vstack([SCEN.start.position, vps.waypoints]), axis=0), axis=1)
    assert np.all(gaps > 0.1)


# ---------------------------------------------------------------- CMA-ES
def _evaluator(grid=None, state=None):
    grid = grid if grid is not None else OccupancyGrid(SCEN.field.shape)
    state = state or BoundaryState(np.array([25.0, 25.0, 45.0]))
    sim = MLSimulation(SCEN.sensor, grid, Information().cell_value(SCEN))
    return PathEvaluator.from_state(SCEN, sim, ClosedFormMinSnap(), state, SCEN.camera.period_s)


def test_cmaes_never_worse_than_its_start_and_leaves_global_rng_alone():
    ev = _evaluator()
    pts = Lattice().points(SCEN.field, SCEN.camera)
    vps = select_viewpoints(
        SCEN,
        OccupancyGrid(SCEN.field.shape),
        pts,
        Information(),
        SCEN.start.position,
        0.0,
        np.random.default_rng(0),
    )
    np.random.seed(12345)  # noqa: NPY002 - the point is to watch the legacy global RNG
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    for scope in ("local", "global"):
        opt = CMAES(scope=scope, popsize=8, iterations=6)
        res = opt.minimise(
            OptimisationProblem(
                ev.cost,
                vps.waypoints,
                opt.free_mask(vps.is_global),
                ev.lower,
                ev.upper,
                np.random.default_rng(1),
            )
        )
        assert res.cost <= ev.cost(vps.waypoints) + 1e-12
        assert np.all(res.x >= ev.lower) and np.all(res.x <= ev.upper)
        if scope == "local":  # global viewpoints untouched
            assert np.array_equal(res.x[vps.is_global], vps.waypoints[vps.is_global])
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def _problem(ev, x0, seed):
    """Every viewpoint of ``x0`` free, in the evaluator's box."""
    return OptimisationProblem(
        ev.cost, x0, np.ones(len(x0), bool), ev.lower, ev.upper, np.random.default_rng(seed)
    )


def test_cmaes_is_deterministic_given_the_generator():
    ev = _evaluator()
    x0 = np.array([[20.0, 20.0, 20.0], [15.0, 15.0, 10.0], [30.0, 12.0, 10.0]])
    opt = CMAES(popsize=6, iterations=4)
    a = opt.minimise(_problem(ev, x0, 7))
    b = opt.minimise(_problem(ev, x0, 7))
    assert np.array_equal(a.x, b.x) and a.cost == b.cost


def test_cmaes_keeps_start_on_a_flat_fitness():
    x0 = np.array([[10.0, 10.0, 10.0]])
    flat = OptimisationProblem(
        lambda x: 1.0, x0, np.ones(1, bool), np.zeros(3), np.full(3, 50.0), np.random.default_rng(0)
    )
    res = CMAES(popsize=4, iterations=5).minimise(flat)
    assert np.array_equal(res.x, x0) and not res.improved


def test_cmaes_on_xy_keeps_the_altitudes_and_still_improves():
    ev = _evaluator()
    x0 = np.array([[20.0, 20.0, 20.0], [15.0, 15.0, 10.0], [30.0, 12.0, 10.0]])
    opt = CMAES(popsize=8, iterations=8, axes="xy")
    res = opt.minimise(_problem(ev, x0, 3))
    assert np.array_equal(res.x[:, 2], x0[:, 2])
    assert res.cost <= ev.cost(x0) + 1e-12
    assert res.improved and not np.array_equal(res.x[:, :2], x0[:, :2])


def test_cmaes_trust_region_keeps_every_coordinate_near_its_start():
    ev = _evaluator()
    x0 = np.array([[20.0, 20.0, 20.0], [15.0, 15.0, 10.0], [30.0, 12.0, 10.0]])
    opt = CMAES(popsize=8, iterations=10, radius=1.5, sigma=(1.0, 1.0, 1.0))
    res = opt.minimise(_problem(ev, x0, 4))
    assert np.all(np.abs(res.x - x0) <= 1.5 + 1e-9)
    assert res.cost <= ev.cost(x0) + 1e-12
    assert res.improved  # the region is small, not empty


def test_cmaes_scores_each_decoded_candidate_once():
    # a decode onto a 5 m grid: many samples collapse, each distinct point is costed once
    calls = []

    def cost(x):
        calls.append(x.copy())
        return float(((x - 17.0) ** 2).sum())

    x0 = np.array([[10.0, 10.0, 10.0]])
    res = CMAES(popsize=8, iterations=12, sigma=(4.0, 4.0, 4.0)).minimise(
        OptimisationProblem(
            cost,
            x0,
            np.ones(1, bool),
            np.zeros(3),
            np.full(3, 50.0),
            np.random.default_rng(0),
            decode=lambda x: np.round(x / 5.0) * 5.0,
        )
    )
    keys = [c.tobytes() for c in calls[1:]]  # after the start's own evaluation
    assert len(keys) == len(set(keys)) and res.evaluations == len(calls)
    assert np.all(np.mod(res.x, 5.0) == 0.0) and res.cost < cost(x0)


def test_lattice_decoder_snaps_global_points_and_respaces_intermediates():
    pts = Lattice().points(SCEN.field, SCEN.camera)
    is_global = np.array([False, True, False, True, True])
    start = np.array([25.0, 25.0, 10.0])
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(0, 50, (5, 2)), rng.uniform(5, 30, 5)])
    y = LatticeDecoder(pts, is_global, start)(x)
    for i in np.flatnonzero(is_global):  # the nearest lattice point, by brute force
        d = np.linalg.norm(pts - x[i], axis=1)
        assert np.array_equal(y[i], pts[np.argmin(d)])
    assert np.allclose(y[0], 0.5 * (start + y[1])) and np.allclose(y[2], 0.5 * (y[1] + y[3]))
    assert np.array_equal(LatticeDecoder(pts, is_global, start)(y), y)  # idempotent


def test_lattice_cmaes_flies_only_lattice_points():
    f = formulations.get("information-lattice-nlp")
    grid = OccupancyGrid(SCEN.field.shape)
    res = f.plan(SCEN, grid, BoundaryState(SCEN.start.position), 0.0, 0.0, np.random.default_rng(2))
    pts = Lattice().points(SCEN.field, SCEN.camera)
    for w in res.waypoints[res.is_global]:
        assert np.min(np.linalg.norm(pts - w, axis=1)) < 1e-9
    assert res.objective_after >= res.objective_before - 1e-9


@pytest.mark.parametrize(
    "kw",
    [
        {"scope": "everything"},
        {"sigma": (1.0, -1.0, 1.0)},
        {"popsize": 1},
        {"iterations": 0},
        {"axes": "z"},
        {"radius": 0.0},
        {"radius": float("nan")},
        {"scope": "local", "lattice": True},
    ],
)
def test_cmaes_rejects_bad_settings(kw):
    with pytest.raises(ValueError, match="cmaes"):
        CMAES(**kw)


# ---------------------------------------------------------------- plans
def test_plan_is_flyable_and_not_worse_than_greedy():
    f = dataclasses.replace(
        formulations.get("information-global"), optimiser=CMAES(popsize=8, iterations=8)
    )
    grid = OccupancyGrid(SCEN.field.shape)
    state = BoundaryState(
        np.array([20.0, 30.0, 25.0]), np.array([1.0, -0.5, -0.8]), np.array([0.2, 0.1, -0.1])
    )
    plan = f.plan(SCEN, grid, state, 0.0, 2.0, np.random.default_rng(0))
    assert plan.objective_after >= plan.objective_before
    assert check_dynamics(plan.trajectory, SCEN.limits).ok
    ok, va = dense_ok(plan.trajectory, SCEN.limits)
    assert ok, va
    p, v, a = plan.trajectory.state(0.0)
    assert p == pytest.approx(state.position) and v == pytest.approx(state.velocity)
    assert a == pytest.approx(state.acceleration, abs=1e-9)
    assert 0 < plan.execute_s <= plan.trajectory.duration
    assert plan.status["dynamics"] == "ok" and "toppra" in plan.status
    assert plan.evaluations > 8


def test_evaluator_penalises_leaving_the_field_gradually():
    ev = _evaluator()
    inside = ev.evaluate(np.array([[25.0, 25.0, 20.0], [30.0, 30.0, 15.0]]))
    assert inside.penalty == 0.0
    near = ev.evaluate(np.array([[25.0, 25.0, 20.0], [49.0, 49.0, 1.5]]))
    far = ev.evaluate(np.array([[25.0, 25.0, 20.0], [49.9, 49.9, 1.01]]))
    assert far.penalty >= near.penalty
    assert np.isfinite(far.utility)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x0": np.zeros((2, 2))}, "problem.x0 must be (H, 3) viewpoints (m), got shape (2, 2)"),
        ({"free": np.ones(3, int)}, "problem.free must be (2,) bool, got int64 (3,)"),
        ({"free": np.ones(3, bool)}, "problem.free must be (2,) bool, got bool (3,)"),
        ({"lower": np.zeros(2)}, "problem.lower must be (3,) m, got shape (2,)"),
        ({"rng": 3}, "problem.rng must be a numpy.random.Generator, got 3"),
        ({"cost": None}, "problem.cost (and problem.decode, if given) must be callable"),
    ],
)
def test_an_optimisation_problem_refuses_bad_input_naming_the_field(change, message):
    good = {"cost": lambda x: 0.0, "x0": np.zeros((2, 3)), "free": np.ones(2, bool),
            "lower": np.zeros(3), "upper": np.ones(3), "rng": np.random.default_rng(0)}  # fmt: skip
    p = OptimisationProblem(**good)
    assert p.x0.dtype == float and p.decode is None
    with pytest.raises(ValueError) as exc:
        OptimisationProblem(**{**good, **change})
    assert str(exc.value) == message
