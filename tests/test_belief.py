"""The occupancy-grid belief (issue 2, item 4)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipp_opt import Camera, Classifier, FieldSpec, OccupancyGrid, Sensor, entropy_bits
from ipp_opt.belief import LOGODDS_CLAMP, logit

TP_10M, FP_10M = 0.90, 0.08  # the classifier's defining point at 10 m
PROB_TOL = 1e-12  # double-precision agreement of two exact formulas
ORDER_TOL = 1e-12  # reordering floating-point sums of a few O(1) terms


def binary_entropy_bits(p):
    """H(p) = -p log2 p - (1 - p) log2 (1 - p), computed directly."""
    p = np.asarray(p, dtype=float)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


# --------------------------------------------------------------------------- a fresh grid


def test_fresh_grid_has_exactly_one_bit_per_cell():
    grid = OccupancyGrid(FieldSpec().shape)
    assert grid.shape == (100, 100) and grid.n_cells == 10_000
    assert grid.entropy() == 10_000.0  # exactly, not approximately
    assert np.all(grid.cell_entropy() == 1.0)
    assert np.all(grid.probabilities() == 0.5)
    assert np.all(grid.logodds == 0.0)
    assert grid.unclassified().all()


def test_prior_other_than_one_half():
    grid = OccupancyGrid((3, 4), prior=0.2)
    np.testing.assert_allclose(grid.logodds, math.log(0.25), rtol=PROB_TOL)
    np.testing.assert_allclose(grid.probabilities(), 0.2, rtol=PROB_TOL)
    h = -(0.2 * math.log2(0.2) + 0.8 * math.log2(0.8))  # 0.7219 bits
    assert grid.entropy() == pytest.approx(12 * h, rel=PROB_TOL)
    assert not grid.unclassified().any()  # 0.2 < 0.25: classified non-weed


# --------------------------------------------------------------------------- the update


def test_hand_computed_log_odds_update():
    """Two images of one cell from 10 m: "weed", then "non-weed"."""
    grid = OccupancyGrid((2, 2))
    cell = (slice(0, 1), slice(1, 2))
    hit, miss = Classifier().increments(10.0)

    grid.update(cell, hit)
    # by hand: log(tp / fp) = log(0.90 / 0.08) = log(11.25)
    assert grid.logodds[0, 1] == pytest.approx(math.log(11.25), rel=PROB_TOL)
    assert grid.logodds[0, 1] == pytest.approx(2.420368128650429, rel=PROB_TOL)
    # Bayes' rule in probability space from the prior 0.5
    p1 = 0.5 * TP_10M / (0.5 * TP_10M + 0.5 * FP_10M)  # 0.918367...
    assert grid.probabilities()[0, 1] == pytest.approx(p1, rel=PROB_TOL)
    assert p1 == pytest.approx(0.9183673469387755, rel=PROB_TOL)

    grid.update(cell, miss)
    # log(11.25) + log(0.10 / 0.92) = log(1.125 / 0.92) = 0.2011...
    assert grid.logodds[0, 1] == pytest.approx(math.log(1.125 / 0.92), rel=PROB_TOL)
    p2 = p1 * (1 - TP_10M) / (p1 * (1 - TP_10M) + (1 - p1) * (1 - FP_10M))
    assert grid.probabilities()[0, 1] == pytest.approx(p2, rel=PROB_TOL)
    assert p2 == pytest.approx(1.125 / 2.045, rel=PROB_TOL)  # 0.5501...
    # the other cells are untouched
    np.testing.assert_array_equal(grid.logodds[[0, 1, 1], [0, 0, 1]], 0.0)
    # entropy of the updated cell: H(p2) by the direct formula
    assert grid.cell_entropy()[0, 1] == pytest.approx(binary_entropy_bits(p2), rel=1e-12)
    assert grid.entropy() == pytest.approx(3.0 + binary_entropy_bits(p2), rel=1e-12)


def test_update_index_kinds():
    grid = OccupancyGrid((4, 5))
    grid.update(np.array([[True, False, False, False, True]] + [[False] * 5] * 3), 1.5)
    assert grid.logodds[0, 0] == 1.5 and grid.logodds[0, 4] == 1.5 and grid.logodds[0, 1] == 0
    grid.update((np.array([1, 2]), np.array([3, 3])), np.array([0.5, -0.5]))
    assert grid.logodds[1, 3] == 0.5 and grid.logodds[2, 3] == -0.5
    # repeated integer indices: updated once (documented)
    grid.update((np.array([3, 3]), np.array([0, 0])), 1.0)
    assert grid.logodds[3, 0] == 1.0
    # broadcast increments over a window
    grid.update((slice(2, 4), slice(0, 2)), np.array([[1.0, 2.0], [3.0, 4.0]]))
    np.testing.assert_array_equal(grid.logodds[2:4, 0:2], [[1.0, 2.0], [4.0, 4.0]])  # [3, 0] held 1


def test_update_rejects_non_finite_increments():
    grid = OccupancyGrid((2, 2))
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite"):
            grid.update((slice(None), slice(None)), bad)
    assert np.all(grid.logodds == 0.0)


def test_clamping_keeps_long_missions_finite():
    grid = OccupancyGrid((2, 2))
    hit, miss = Classifier().increments(1.0)
    for _ in range(10_000):
        grid.update((slice(0, 1), slice(None)), hit)
        grid.update((slice(1, 2), slice(None)), miss)
    np.testing.assert_array_equal(grid.logodds[0], LOGODDS_CLAMP)
    np.testing.assert_array_equal(grid.logodds[1], -LOGODDS_CLAMP)
    p = grid.probabilities()
    assert np.all(np.isfinite(p)) and np.all(p[0] < 1) and np.all(p[1] > 0)
    assert 0 < grid.entropy() < 1e-6
    # one contradicting image still moves the clamped belief
    grid.update((slice(0, 1), slice(0, 1)), miss)
    assert grid.logodds[0, 0] == pytest.approx(LOGODDS_CLAMP + float(miss))
    # a custom clamp
    small = OccupancyGrid((1, 1), clamp=3.0)
    small.update((slice(None), slice(None)), 10.0)
    assert small.logodds[0, 0] == 3.0


def test_copy_is_independent():
    grid = OccupancyGrid((3, 3), clamp=7.0)
    grid.update((slice(0, 2), slice(0, 2)), 1.0)
    twin = grid.copy()
    assert twin.clamp == 7.0
    np.testing.assert_array_equal(twin.logodds, grid.logodds)
    twin.update((slice(None), slice(None)), 2.0)
    assert grid.logodds[2, 2] == 0.0 and twin.logodds[2, 2] == 2.0
    assert twin.logodds is not grid.logodds


def test_constructor_from_log_odds_and_invalid_arguments():
    g = OccupancyGrid(None, logodds=[[0.0, 30.0], [-30.0, 1.0]])
    np.testing.assert_array_equal(g.logodds, [[0.0, 20.0], [-20.0, 1.0]])  # clamped
    with pytest.raises(ValueError, match="prior"):
        OccupancyGrid((2, 2), prior=0.0)
    with pytest.raises(ValueError, match="prior"):
        OccupancyGrid((2, 2), prior=float("nan"))
    with pytest.raises(ValueError, match="clamp"):
        OccupancyGrid((2, 2), clamp=0.0)
    with pytest.raises(ValueError, match="shape"):
        OccupancyGrid((0, 3))
    with pytest.raises(ValueError, match="shape"):
        OccupancyGrid((2, 3, 4))
    with pytest.raises(ValueError, match="2-D"):
        OccupancyGrid(None, logodds=np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        OccupancyGrid(None, logodds=[[0.0, np.nan]])


def test_unclassified_set_boundaries():
    p = np.array([[0.1, 0.25, 0.2500001, 0.5], [0.7499999, 0.75, 0.9, 0.6]])
    grid = OccupancyGrid(None, logodds=logit(p))
    expected = [[False, False, True, True], [True, False, False, True]]
    np.testing.assert_array_equal(grid.unclassified(0.25, 0.75), expected)
    np.testing.assert_array_equal(grid.unclassified(0.05, 0.95), np.ones((2, 4), bool))


# --------------------------------------------------------------------------- entropy


def test_entropy_bits_matches_the_direct_formula():
    p = np.linspace(1e-6, 1 - 1e-6, 1001)
    np.testing.assert_allclose(entropy_bits(logit(p)), binary_entropy_bits(p), rtol=1e-9,
                               atol=1e-15)
    assert float(entropy_bits(0.0)) == 1.0
    assert float(entropy_bits(0)) == 1.0  # integer input
    np.testing.assert_allclose(entropy_bits(np.array([-1.0, 1.0])), binary_entropy_bits(
        1 / (1 + math.e)), rtol=1e-12)


def test_entropy_bits_is_stable_and_keeps_float32():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow / invalid warnings
        h = entropy_bits(np.array([-1e6, -800.0, -40.0, 40.0, 800.0, 1e6]))
    assert np.all(np.isfinite(h)) and np.all(h >= 0) and np.all(h < 1e-15)
    l32 = np.linspace(-20, 20, 81, dtype=np.float32)
    h32 = entropy_bits(l32)
    assert h32.dtype == np.float32
    np.testing.assert_allclose(h32, entropy_bits(l32.astype(float)), rtol=1e-6, atol=1e-7)


def test_logit():
    p = np.array([0.1, 0.5, 0.75, 0.999])
    np.testing.assert_allclose(logit(p), np.log(p / (1 - p)), rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------- properties

SHAPE = (6, 7)

window_strategy = st.tuples(
    st.integers(0, SHAPE[0]), st.integers(0, SHAPE[0]),
    st.integers(0, SHAPE[1]), st.integers(0, SHAPE[1]),
).map(lambda w: (slice(min(w[0], w[1]), max(w[0], w[1])), slice(min(w[2], w[3]), max(w[2], w[3]))))


@settings(max_examples=60, deadline=None)
@given(
    updates=st.lists(st.tuples(window_strategy, st.floats(-3.0, 3.0)), min_size=1, max_size=6),
    order=st.randoms(use_true_random=False),
)
def test_updates_commute(updates, order):
    # at most 6 increments of |l| <= 3: |l| <= 18 < clamp, so no clamping
    a = OccupancyGrid(SHAPE)
    for cells, inc in updates:
        a.update(cells, inc)
    shuffled = list(updates)
    order.shuffle(shuffled)
    b = OccupancyGrid(SHAPE)
    for cells, inc in shuffled:
        b.update(cells, inc)
    np.testing.assert_allclose(a.logodds, b.logodds, rtol=0, atol=ORDER_TOL)
    # and equal the sum of the increments, cell by cell
    total = np.zeros(SHAPE)
    for cells, inc in updates:
        total[cells] += inc
    np.testing.assert_allclose(a.logodds, total, rtol=0, atol=ORDER_TOL)


@settings(max_examples=60, deadline=None)
@given(
    updates=st.lists(st.tuples(window_strategy, st.floats(-50.0, 50.0)), max_size=12),
    prior=st.floats(0.01, 0.99),
)
def test_entropy_stays_between_zero_and_the_cell_count(updates, prior):
    grid = OccupancyGrid(SHAPE, prior=prior)
    for cells, inc in updates:
        grid.update(cells, inc)
        h = grid.cell_entropy()
        assert np.all(h >= 0) and np.all(h <= 1.0)
        assert 0.0 <= grid.entropy() <= grid.n_cells
        assert np.all(np.abs(grid.logodds) <= grid.clamp)


CONVERGED = 0.95  # probability a cell must reach (or fall below 1 - this)
N_IMAGES = 300  # images of the same cells; the log-odds drift >= 0.41 per image up to 25 m


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    altitude=st.floats(1.0, 25.0),
    offset=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_repeated_informative_measurements_converge_to_the_truth(seed, altitude, offset):
    field = FieldSpec(4.0, 4.0, 0.5)  # 8 x 8 cells
    sensor = Sensor(field, Camera(), Classifier())
    rng = np.random.default_rng(seed)
    truth = rng.random(field.shape) < 0.5
    pose = np.array([2.0 + offset[0], 2.0 + offset[1], altitude])
    grid = OccupancyGrid(field.shape)
    for _ in range(N_IMAGES):
        grid.apply(sensor.observe(truth, pose, rng))
    seen = np.zeros(field.shape, bool)
    seen[sensor.observe(truth, pose, rng).cells] = True
    assert seen.any()
    p = grid.probabilities()
    assert np.all(p[seen & truth] > CONVERGED)
    assert np.all(p[seen & ~truth] < 1 - CONVERGED)
    assert np.all(p[~seen] == 0.5)
