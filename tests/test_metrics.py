"""Map metrics on hand-made cases (issue 2, item 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ipp_opt import MapMetrics, OccupancyGrid, map_metrics
from ipp_opt.belief import logit
from ipp_opt.metrics import classification_rate, f_score, precision_recall

EXACT = 1e-12  # ratios of small integers


def grid_of(p):
    """An OccupancyGrid holding the probabilities ``p`` ((ny, nx))."""
    return OccupancyGrid(None, logodds=logit(np.asarray(p, dtype=float)))


def test_hand_made_case():
    # 2 x 4 map; weed cells (p >= 0.75) predicted at four cells, three of them right
    p = [[0.90, 0.80, 0.10, 0.50],
         [0.76, 0.30, 0.99, 0.20]]
    truth = np.array([[1, 1, 0, 1],
                      [0, 0, 1, 1]], bool)
    # predicted: (0,0) TP, (0,1) TP, (1,0) FP, (1,2) TP; missed: (0,3), (1,3)
    m = map_metrics(grid_of(p), truth, t=12.5)
    precision, recall = 3 / 4, 3 / 5
    assert m.precision == pytest.approx(precision, abs=EXACT)
    assert m.recall == pytest.approx(recall, abs=EXACT)
    # F1 = 2PR / (P + R) = 2/3; F2 = 5PR / (4P + R) = 0.625
    assert m.f1 == pytest.approx(2 / 3, abs=EXACT)
    assert m.f2 == pytest.approx(0.625, abs=EXACT)
    # classified: p <= 0.25 or p >= 0.75 -> 6 of 8 (0.50 and 0.30 are unclassified)
    assert m.classification_rate == pytest.approx(6 / 8, abs=EXACT)
    h = sum(-(q * math.log2(q) + (1 - q) * math.log2(1 - q)) for row in p for q in row)
    assert m.entropy_bits == pytest.approx(h, rel=1e-12)
    assert m.t == 12.5


def test_f_scores_by_hand():
    # P = 2/3, R = 1/2: F1 = 4/7, F2 = 5 (1/3) / (8/3 + 1/2) = 10/19
    assert f_score(2 / 3, 1 / 2) == pytest.approx(4 / 7, abs=EXACT)
    assert f_score(2 / 3, 1 / 2, beta=2.0) == pytest.approx(10 / 19, abs=EXACT)
    assert f_score(1.0, 1.0, beta=2.0) == 1.0
    assert f_score(0.0, 0.0) == 0.0 and f_score(0.0, 0.0, beta=2.0) == 0.0
    assert f_score(0.0, 1.0) == 0.0


def test_threshold_is_inclusive():
    # a cell at exactly p = 0.75 counts as weed; a custom weed threshold is honoured
    grid = OccupancyGrid((1, 2), prior=0.75)
    truth = np.array([[True, False]])
    m = map_metrics(grid, truth)
    assert (m.precision, m.recall) == (0.5, 1.0)
    m = map_metrics(grid, truth, weed=0.8)
    assert (m.precision, m.recall) == (1.0, 0.0)  # nothing predicted
    assert m.f1 == 0.0


@pytest.mark.parametrize(
    "predicted, truth, expected",
    [
        # nothing predicted, no weeds: perfect by convention
        ([[0, 0], [0, 0]], [[0, 0], [0, 0]], (1.0, 1.0, 1.0, 1.0)),
        # weeds predicted where there are none: no recall to lose, all claims false
        ([[1, 0], [0, 0]], [[0, 0], [0, 0]], (0.0, 1.0, 0.0, 0.0)),
        # weeds exist, none predicted: no false claims, everything missed
        ([[0, 0], [0, 0]], [[0, 1], [0, 0]], (1.0, 0.0, 0.0, 0.0)),
        # predictions and weeds disjoint
        ([[1, 0], [0, 0]], [[0, 1], [0, 0]], (0.0, 0.0, 0.0, 0.0)),
        # perfect
        ([[1, 0], [0, 1]], [[1, 0], [0, 1]], (1.0, 1.0, 1.0, 1.0)),
    ],
)
def test_empty_and_extreme_cases(predicted, truth, expected):
    predicted = np.array(predicted, bool)
    truth = np.array(truth, bool)
    p, r = precision_recall(predicted, truth)
    assert (p, r) == expected[:2]
    grid = grid_of(np.where(predicted, 0.9, 0.1))
    m = map_metrics(grid, truth)
    assert (m.precision, m.recall, m.f1, m.f2) == expected
    for v in m.as_dict().values():
        assert not math.isnan(v)


def test_fresh_map():
    grid = OccupancyGrid((100, 100))
    truth = np.zeros((100, 100), bool)
    truth[5, 5] = True
    m = map_metrics(grid, truth)
    assert m.entropy_bits == 10_000.0
    assert m.classification_rate == 0.0
    assert (m.precision, m.recall, m.f1, m.f2) == (1.0, 0.0, 0.0, 0.0)


def test_classification_rate_with_custom_thresholds():
    grid = grid_of([[0.05, 0.2, 0.5, 0.85, 0.97]])
    assert classification_rate(grid) == pytest.approx(4 / 5, abs=EXACT)
    assert classification_rate(grid, 0.1, 0.9) == pytest.approx(2 / 5, abs=EXACT)


def test_metrics_row_columns():
    m = map_metrics(OccupancyGrid((2, 2)), np.zeros((2, 2), bool))
    assert isinstance(m, MapMetrics)
    # the metrics.csv columns of the file contract (docs/cli.md), in order
    assert list(m.as_dict()) == ["t", "entropy_bits", "classification_rate", "precision",
                                 "recall", "f1", "f2"]


def test_shape_mismatch():
    with pytest.raises(ValueError, match="shape"):
        precision_recall(np.zeros((2, 2), bool), np.zeros((2, 3), bool))
    with pytest.raises(ValueError, match="shape"):
        map_metrics(OccupancyGrid((2, 2)), np.zeros((3, 3), bool))
