"""Map quality: entropy, classification rate, and precision / recall / F-scores.

Empty cases are defined, never NaN: precision is 1 when no cell is predicted
weed (no false claims), recall is 1 when the truth holds no weed (nothing
missed), and an F-score is 0 when precision and recall are both 0.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ipp_opt.belief import OccupancyGrid, logit


@dataclass(frozen=True)
class MapMetrics:
    """One row of a mission's metrics time series (``t`` in seconds)."""

    t: float
    entropy_bits: float
    classification_rate: float
    precision: float
    recall: float
    f1: float
    f2: float

    def as_dict(self) -> dict:
        return asdict(self)


def f_score(precision: float, recall: float, beta: float = 1.0) -> float:
    """F-beta score; 0 when both inputs are 0."""
    b2 = beta * beta
    den = b2 * precision + recall
    return float((1 + b2) * precision * recall / den) if den > 0 else 0.0


def precision_recall(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Precision and recall of boolean ``predicted`` against boolean ``truth`` (same shape)."""
    predicted = np.asarray(predicted, dtype=bool)
    truth = np.asarray(truth, dtype=bool)
    if predicted.shape != truth.shape:
        raise ValueError(f"predicted shape {predicted.shape} != truth shape {truth.shape}")
    tp = int(np.count_nonzero(predicted & truth))
    n_pred = int(np.count_nonzero(predicted))
    n_true = int(np.count_nonzero(truth))
    return (tp / n_pred if n_pred else 1.0), (tp / n_true if n_true else 1.0)


def classification_rate(grid: OccupancyGrid, non_weed: float = 0.25, weed: float = 0.75) -> float:
    """(cells - |U|) / cells, over the map's cells (``grid.n_map_cells``)."""
    return 1.0 - float(np.count_nonzero(grid.unclassified(non_weed, weed))) / grid.n_map_cells


def map_metrics(
    grid: OccupancyGrid,
    truth: np.ndarray,
    t: float = 0.0,
    non_weed: float = 0.25,
    weed: float = 0.75,
) -> MapMetrics:
    """All metrics of ``grid`` against ``truth`` ((ny, nx) bool); weed cells are
    those with ``p >= weed``.  Only the map's cells count (``grid.inside``): a polygon
    field's cells outside its boundary are neither predicted nor true weeds."""
    predicted = grid.logodds >= logit(weed)
    if grid.inside is not None:
        truth = np.asarray(truth, dtype=bool)
        if truth.shape == grid.shape:  # else precision_recall names the mismatch
            truth = truth & grid.inside
        predicted &= grid.inside
    p, r = precision_recall(predicted, truth)
    return MapMetrics(
        t=float(t),
        entropy_bits=grid.entropy(),
        classification_rate=classification_rate(grid, non_weed, weed),
        precision=p,
        recall=r,
        f1=f_score(p, r, 1.0),
        f2=f_score(p, r, 2.0),
    )
