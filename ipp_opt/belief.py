"""The weed map: an occupancy grid of Bernoulli cells held in log-odds."""

from __future__ import annotations

import math

import numpy as np

from ipp_opt._validate import positive, probability

LOGODDS_CLAMP = 20.0  # |log-odds| cap: p within 2e-9 of 0 or 1, so nothing overflows
_INV_LN2 = 1.0 / math.log(2.0)


def entropy_bits(logodds):
    """Per-cell Shannon entropy in bits of Bernoulli cells given in log-odds.

    Uses ``H = (log(1 + e^-|l|) + |l| e^-|l| / (1 + e^-|l|)) / ln 2``, exact and
    stable for any ``l`` (``H(0) = 1`` bit).  Shape and floating dtype follow
    ``logodds`` (float32 in, float32 out: the planner's simulations use it).
    """
    a = np.abs(np.asarray(logodds))
    if a.dtype.kind != "f":
        a = a.astype(float)
    e = np.exp(-a)
    h = np.log1p(e)
    h += a * e / (1 + e)
    h *= a.dtype.type(_INV_LN2)
    return h


def logit(p):
    p = np.asarray(p, dtype=float)
    return np.log(p) - np.log1p(-p)


class OccupancyGrid:
    """Log-odds occupancy grid over a field's cells.

    Parameters
    ----------
    shape : (ny, nx)
    prior : float in (0, 1)
        Prior weed probability of every cell (seed: 0.5).
    clamp : float > 0
        Log-odds are kept in ``[-clamp, clamp]``.
    logodds : (ny, nx) array, optional
        Initial log-odds (copied); overrides ``prior``.

    ``logodds`` is the only state; everything else derives from it.
    """

    __slots__ = ("logodds", "clamp")

    def __init__(self, shape, prior: float = 0.5, clamp: float = LOGODDS_CLAMP, logodds=None):
        self.clamp = positive("clamp", clamp)
        if logodds is not None:
            arr = np.array(logodds, dtype=float)
            if arr.ndim != 2:
                raise ValueError(f"logodds must be a 2-D array, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError("logodds must be finite")
            self.logodds = np.clip(arr, -self.clamp, self.clamp)
            return
        shape = tuple(int(n) for n in shape)
        if len(shape) != 2 or min(shape) < 1:
            raise ValueError(f"shape must be (ny, nx) with both >= 1, got {shape}")
        l0 = float(logit(probability("prior", prior)))
        self.logodds = np.full(shape, np.clip(l0, -self.clamp, self.clamp))

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    @property
    def n_cells(self) -> int:
        return self.logodds.size

    def copy(self) -> OccupancyGrid:
        """An independent copy (one array copy: cheap enough for planning)."""
        return OccupancyGrid(self.shape, clamp=self.clamp, logodds=self.logodds)

    def update(self, cells, logodds) -> None:
        """Seed Eq. 2: add the inverse sensor model's log-odds to the observed cells.

        ``cells`` indexes the (ny, nx) grid (a ``(rows, cols)`` pair of slices, a
        boolean mask, or integer index arrays); ``logodds`` broadcasts to the
        selected cells.  With integer indices a repeated cell is updated once.
        """
        inc = np.asarray(logodds, dtype=float)
        if not np.all(np.isfinite(inc)):
            raise ValueError("logodds increments must be finite")
        view = self.logodds[cells] + inc
        np.clip(view, -self.clamp, self.clamp, out=view)
        self.logodds[cells] = view

    def apply(self, measurement) -> None:
        """Apply a :class:`ipp_opt.sensor.Measurement`."""
        self.update(measurement.cells, measurement.logodds)

    def probabilities(self) -> np.ndarray:
        """(ny, nx) weed probabilities."""
        return 0.5 * (1.0 + np.tanh(0.5 * self.logodds))

    def cell_entropy(self) -> np.ndarray:
        """(ny, nx) per-cell entropy, bits."""
        return entropy_bits(self.logodds)

    def entropy(self) -> float:
        """Total map entropy, bits (``n_cells`` for a fresh 0.5-prior grid)."""
        return float(self.cell_entropy().sum())

    def unclassified(self, non_weed: float = 0.25, weed: float = 0.75) -> np.ndarray:
        """(ny, nx) bool: the unclassified set U = {non_weed < p < weed}."""
        lo, hi = logit(non_weed), logit(weed)
        return (self.logodds > lo) & (self.logodds < hi)
