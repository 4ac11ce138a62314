"""MLSimulation, the planner's fused fast path, against the plain public API."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ipp_opt import OccupancyGrid, Scenario, entropy_bits
from ipp_opt.belief import logit
from ipp_opt.simulate import MLSimulation

SCENARIO = Scenario()
SENSOR = SCENARIO.sensor
N_CELLS = SCENARIO.field.n_cells
F32_EPS = float(np.finfo(np.float32).eps)
# float32 per-cell values (<= 1 bit) are off by a few ulps; over every cell of the map:
GAIN_TOL_BITS = 2 * N_CELLS * F32_EPS  # 2.4e-3 bits
LOGODDS_TOL = 64 * 20.0 * F32_EPS  # 1.5e-4: float32 ulps at the clamp, over many images
TIE_MARGIN = 1e-4  # log-odds closer than this to a decision boundary: float32 may decide
# differently from float64, so such (measure-zero) cases are excluded


def unclassified_value(l):
    """Per-cell indicator of the unclassified set U = {0.25 < p < 0.75}."""
    lo, hi = logit(0.25), logit(0.75)
    return ((l > lo) & (l < hi)).astype(np.float32)


def slow_path(grid, poses, value):
    """The plain public API: copy, ML image, apply, total value difference.

    Returns ``(gain, logodds after, smallest margin to any decision boundary)``.
    """
    g = grid.copy()
    before = float(np.sum(value(g.logodds), dtype=np.float64))
    margin = math.inf
    lo, hi = logit(0.25), logit(0.75)
    for pose in poses:
        m = SENSOR.observe_ml(g.logodds, pose)
        l_star = float(SCENARIO.classifier.ml_threshold(pose[2]))
        block = g.logodds[m.cells]
        if block.size and math.isfinite(l_star) and np.any(m.logodds != 0):
            margin = min(margin, float(np.min(np.abs(block - l_star))))
        g.apply(m)
    after = float(np.sum(value(g.logodds), dtype=np.float64))
    for boundary in (lo, hi):
        margin = min(margin, float(np.min(np.abs(g.logodds - boundary))))
    return before - after, g.logodds, margin


def noisy_belief(seed, n_images):
    rng = np.random.default_rng(seed)
    truth = SCENARIO.sample_truth(rng)
    grid = OccupancyGrid(SCENARIO.field.shape)
    for _ in range(n_images):
        pose = (rng.uniform(0, 50), rng.uniform(0, 50), rng.uniform(1, 45))
        grid.apply(SENSOR.observe(truth, pose, rng))
    return grid


pose_strategy = st.tuples(st.floats(-5.0, 55.0), st.floats(-5.0, 55.0), st.floats(1.0, 45.0))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_images=st.integers(0, 30),
    poses=st.lists(pose_strategy, min_size=1, max_size=15),
)
def test_gain_equals_the_slow_path(seed, n_images, poses):
    grid = noisy_belief(seed, n_images)
    poses = np.array(poses)
    for value in (entropy_bits, unclassified_value):
        slow_gain, slow_l, margin = slow_path(grid, poses, value)
        assume(margin > TIE_MARGIN)
        sim = MLSimulation(SENSOR, grid, value)
        gain, fast_l = sim.run(poses)
        assert fast_l.dtype == np.float32
        np.testing.assert_allclose(fast_l, slow_l, rtol=0, atol=LOGODDS_TOL)
        if value is unclassified_value:
            assert gain == slow_gain  # a count of cells: exact
        else:
            assert abs(gain - slow_gain) <= GAIN_TOL_BITS, (gain, slow_gain)
        assert sim.gain(poses) == gain


def fresh_posterior(tp, fp, weed_seen):
    """Bayes from p = 0.5 after one observation."""
    return tp / (tp + fp) if weed_seen else (1 - tp) / ((1 - tp) + (1 - fp))


def binary_entropy_bits(p):
    return -(p * math.log2(p) + (1 - p) * math.log2(1 - p))


def test_one_image_on_a_fresh_map_by_hand():
    grid = OccupancyGrid(SCENARIO.field.shape)
    # 10 m: half side 5.7735 m -> cell centres 19.25..30.75 -> 24 x 24 cells; a fresh cell's
    # ML observation is "non-weed" since 0.5 (0.90 + 0.08) < 0.5
    p = fresh_posterior(0.90, 0.08, weed_seen=False)  # 0.098
    expected = 24 * 24 * (1.0 - binary_entropy_bits(p))
    sim = MLSimulation(SENSOR, grid, entropy_bits)
    assert sim.gain([[25.0, 25.0, 10.0]]) == pytest.approx(expected, abs=GAIN_TOL_BITS)
    # all 576 cells become classified (p < 0.25)
    assert MLSimulation(SENSOR, grid, unclassified_value).gain([[25.0, 25.0, 10.0]]) == 576.0
    # 2 m: tp + fp > 1 so the fresh cells are seen as weed; half side 1.1547 -> 4 x 4 cells
    tp, fp = (float(v) for v in SCENARIO.classifier.likelihoods(2.0))
    assert tp + fp > 1
    expected = 16 * (1.0 - binary_entropy_bits(fresh_posterior(tp, fp, weed_seen=True)))
    assert sim.gain([[25.0, 25.0, 2.0]]) == pytest.approx(expected, abs=GAIN_TOL_BITS)


def test_images_that_see_nothing_gain_nothing():
    grid = noisy_belief(1, 10)
    sim = MLSimulation(SENSOR, grid, entropy_bits)
    for poses in (
        [[-30.0, 25.0, 10.0]],
        [[25.0, 25.0, 40.0]],
        [[80.0, 80.0, 5.0]] * 3,
        np.zeros((0, 3)),
    ):
        gain, L = sim.run(poses)
        assert gain == 0.0
        np.testing.assert_array_equal(L, grid.logodds.astype(np.float32))


def test_base_belief_is_never_modified_and_candidates_are_independent():
    grid = noisy_belief(2, 20)
    before = grid.logodds.copy()
    sim = MLSimulation(SENSOR, grid, entropy_bits)
    a = [[20.0, 20.0, 12.0], [22.0, 20.0, 12.0]]
    b = [[30.0, 35.0, 6.0]]
    g_a = sim.gain(a)
    g_b = sim.gain(b)
    assert sim.gain(a) == g_a and sim.gain(b) == g_b  # no candidate saw the other's images
    np.testing.assert_array_equal(grid.logodds, before)
    # the same images twice give more than once (diminishing but positive)
    assert sim.gain(a + a) > g_a


def test_clamp_is_respected():
    grid = OccupancyGrid(SCENARIO.field.shape)
    grid.update((slice(40, 60), slice(40, 60)), 19.9)
    sim = MLSimulation(SENSOR, grid, entropy_bits)
    _, L = sim.run([[25.0, 25.0, 1.0]] * 5)
    _, slow_l, _ = slow_path(grid, np.array([[25.0, 25.0, 1.0]] * 5), entropy_bits)
    assert float(L.max()) == grid.clamp
    np.testing.assert_allclose(L, slow_l, atol=LOGODDS_TOL)


# ---------------------------------------------------------------- expected gain
def slow_expected(grid, poses, value):
    """Independent float64 loop: per image, sum over seen cells of
    v(l) - [P(z=w) v(l + hit) + P(z=nw) v(l + miss)], then the ML update."""
    g = grid.copy()
    total = 0.0
    for pose in poses:
        h = pose[2]
        tp, fp = (float(v) for v in SCENARIO.classifier.likelihoods(h))
        if tp == fp:
            continue
        m = SENSOR.observe_ml(g.logodds, pose)
        block = g.logodds[m.cells]
        p = 1.0 / (1.0 + np.exp(-block))
        p_weed = tp * p + fp * (1.0 - p)
        up = np.clip(block + math.log(tp / fp), -g.clamp, g.clamp)
        down = np.clip(block + math.log((1 - tp) / (1 - fp)), -g.clamp, g.clamp)
        exp_after = p_weed * value(up) + (1 - p_weed) * value(down)
        total += float(np.sum(value(block) - exp_after, dtype=np.float64))
        g.apply(m)
    return total, g.logodds


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_images=st.integers(0, 20),
    poses=st.lists(pose_strategy, min_size=1, max_size=10),
)
def test_expected_gain_equals_an_independent_loop(seed, n_images, poses):
    grid = noisy_belief(seed, n_images)
    poses = np.array(poses)
    _, _, margin = slow_path(grid, poses, entropy_bits)
    assume(margin > TIE_MARGIN)
    for value in (entropy_bits, unclassified_value):
        want, want_l = slow_expected(grid, poses, value)
        sim = MLSimulation(SENSOR, grid, value, gain="expected")
        gain, l_after = sim.run(poses)
        np.testing.assert_allclose(l_after, want_l, rtol=0, atol=LOGODDS_TOL)
        assert abs(gain - want) <= GAIN_TOL_BITS + 1e-6 * abs(want), (gain, want)


def test_expected_entropy_gain_is_the_mutual_information_of_one_image():
    """On a fresh map, one image's expected entropy drop per cell is
    I(m; z) = H(z) - H(z | m) with P(z=w) = (tp + fp) / 2."""
    h = 25.0
    tp, fp = (float(v) for v in SCENARIO.classifier.likelihoods(h))
    pz = 0.5 * (tp + fp)
    mi = binary_entropy_bits(pz) - 0.5 * (binary_entropy_bits(tp) + binary_entropy_bits(fp))
    sim = MLSimulation(SENSOR, OccupancyGrid(SCENARIO.field.shape), entropy_bits, "expected")
    pose = np.array([[25.0, 25.0, h]])
    iy0, iy1, ix0, ix1 = SCENARIO.camera.windows(SCENARIO.field, pose)[0]
    cells = (iy1 - iy0) * (ix1 - ix0)
    assert sim.gain(pose) == pytest.approx(cells * mi, rel=1e-5)
    # ML rates a second weak image of the same cells higher than the first;
    # the expected gain rates it lower (diminishing returns)
    ml = MLSimulation(SENSOR, OccupancyGrid(SCENARIO.field.shape), entropy_bits)
    twice = np.vstack([pose, pose])
    assert ml.gain(twice) - ml.gain(pose) > ml.gain(pose)
    assert sim.gain(twice) - sim.gain(pose) < sim.gain(pose)


# ---------------------------------------------------------------- sampled gain
def slow_sampled(grid, poses, value, uniforms):
    """Independent float64 loop with the same uniforms: image k's cell draws
    "weed" when its uniform is below P(z=w) = tp p + fp (1 - p)."""
    g = grid.copy()
    before = float(np.sum(value(g.logodds), dtype=np.float64))
    for k, pose in enumerate(poses):
        tp, fp = (float(v) for v in SCENARIO.classifier.likelihoods(pose[2]))
        if tp == fp:
            continue
        m = SENSOR.observe_ml(g.logodds, pose)  # only for its window
        block = g.logodds[m.cells]
        p = 1.0 / (1.0 + np.exp(-block))
        weed = uniforms[k][m.cells] < tp * p + fp * (1.0 - p)
        g.update(m.cells, np.where(weed, math.log(tp / fp), math.log((1 - tp) / (1 - fp))))
    return before - float(np.sum(value(g.logodds), dtype=np.float64)), g.logodds


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_images=st.integers(0, 20),
    poses=st.lists(pose_strategy, min_size=1, max_size=10),
)
def test_sampled_gain_equals_an_independent_loop(seed, n_images, poses):
    grid = noisy_belief(seed, n_images)
    poses = np.array(poses)
    for value in (entropy_bits, unclassified_value):
        sim = MLSimulation(SENSOR, grid, value, gain="sampled", rng=np.random.default_rng(seed))
        gain, l_after = sim.run(poses)
        U = sim.uniforms(len(poses)).astype(float)
        want, want_l = slow_sampled(grid, poses, value, U)
        # a cell whose uniform sits within float32 rounding of P(z=w) may draw differently
        np.testing.assert_allclose(l_after, want_l, rtol=0, atol=LOGODDS_TOL)
        if value is unclassified_value:
            assert gain == want
        else:
            assert abs(gain - want) <= GAIN_TOL_BITS, (gain, want)
        assert sim.gain(poses) == gain  # the draws are fixed: common random numbers


def test_sampled_gain_is_unbiased_for_one_image():
    """E[sampled gain of one image] = the expected gain (the mutual information)."""
    grid = noisy_belief(7, 20)
    pose = np.array([[22.0, 27.0, 18.0]])
    want = MLSimulation(SENSOR, grid, entropy_bits, gain="expected").gain(pose)
    draws = np.array(
        [
            MLSimulation(
                SENSOR, grid, entropy_bits, gain="sampled", rng=np.random.default_rng(s)
            ).gain(pose)
            for s in range(400)
        ]
    )
    se = draws.std(ddof=1) / np.sqrt(len(draws))
    assert abs(draws.mean() - want) < 5 * se, (draws.mean(), want, se)


def test_gain_model_errors_name_the_problem():
    grid = OccupancyGrid(SCENARIO.field.shape)
    with pytest.raises(ValueError, match="gain must be one of"):
        MLSimulation(SENSOR, grid, entropy_bits, gain="mean")
    with pytest.raises(ValueError, match="needs rng"):
        MLSimulation(SENSOR, grid, entropy_bits, gain="sampled")


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_images=st.integers(0, 30),
    poses=st.lists(pose_strategy, min_size=1, max_size=12),
    model=st.sampled_from(["ml", "expected", "sampled"]),
    clamp=st.sampled_from([3.0, 20.0]),
    polygon=st.booleans(),
)
def test_gains_each_is_one_gain_call_per_pose_bit_for_bit(
    seed, n_images, poses, model, clamp, polygon
):
    base = noisy_belief(seed, n_images)
    inside = None
    if polygon:  # a field whose right part is off the map
        inside = np.ones(SCENARIO.field.shape, dtype=bool)
        inside[:, 70:] = False
    grid = OccupancyGrid(base.logodds.shape, clamp=clamp, logodds=base.logodds, inside=inside)
    poses = np.array(poses)
    for value in (entropy_bits, unclassified_value):
        sim = MLSimulation(SENSOR, grid, value, model, np.random.default_rng(seed))
        each = sim.gains_each(poses)
        one_by_one = [sim.gain(p[None]) for p in poses]
        assert each.tolist() == one_by_one


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_images=st.integers(0, 30),
    poses=st.lists(pose_strategy, min_size=0, max_size=12),
    model=st.sampled_from(["ml", "expected", "sampled"]),
    clamp=st.sampled_from([3.0, 20.0]),
)
def test_run_each_splits_run_into_the_gains_of_its_images(seed, n_images, poses, model, clamp):
    """Per-image gains: the same belief as ``run`` bit for bit, summing to its gain, and
    image k's gain is what ``run`` adds by taking image k after images 0..k-1."""
    base = noisy_belief(seed, n_images)
    grid = OccupancyGrid(base.logodds.shape, clamp=clamp, logodds=base.logodds)
    poses = np.array(poses, dtype=float).reshape(-1, 3)
    for value in (entropy_bits, unclassified_value):
        sim = MLSimulation(SENSOR, grid, value, model, np.random.default_rng(seed))
        gain, L = sim.run(poses)
        each, L_each = sim.run_each(poses)
        assert each.shape == (len(poses),)
        assert np.array_equal(L, L_each)
        assert each.sum() == pytest.approx(gain, rel=1e-6, abs=1e-6)
        prefix = [sim.run(poses[:k])[0] for k in range(len(poses) + 1)]
        np.testing.assert_allclose(each, np.diff(prefix), rtol=1e-5, atol=1e-5)
