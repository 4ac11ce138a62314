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
    inside : (ny, nx) bool array, optional
        The cells that are part of the map (a polygon field's
        :attr:`~ipp_opt.field.FieldSpec.inside`); ``None``: every cell.  Cells outside
        hold log-odds ``-clamp`` (surely no weed) and never change: updates leave them
        as they are, and they count neither in :meth:`entropy` (0 bits) nor in
        :meth:`unclassified` (classified).

    ``logodds`` is the only state that changes; everything else derives from it.
    """

    __slots__ = ("logodds", "clamp", "inside")

    def __init__(
        self, shape, prior: float = 0.5, clamp: float = LOGODDS_CLAMP, logodds=None, inside=None
    ):
        self.clamp = positive("clamp", clamp)
        if logodds is not None:
            arr = np.array(logodds, dtype=float)
            if arr.ndim != 2:
                raise ValueError(f"logodds must be a 2-D array, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError("logodds must be finite")
            self.logodds = np.clip(arr, -self.clamp, self.clamp)
        else:
            shape = tuple(int(n) for n in shape)
            if len(shape) != 2 or min(shape) < 1:
                raise ValueError(f"shape must be (ny, nx) with both >= 1, got {shape}")
            l0 = float(logit(probability("prior", prior)))
            self.logodds = np.full(shape, np.clip(l0, -self.clamp, self.clamp))
        self.inside = None
        if inside is not None:
            mask = np.asarray(inside)
            if mask.dtype != bool or mask.shape != self.logodds.shape:
                raise ValueError(
                    f"inside must be a bool array of the grid's shape {self.logodds.shape}, "
                    f"got {mask.dtype} of shape {mask.shape}"
                )
            if not mask.all():
                if mask.flags.writeable:
                    mask = mask.copy()
                    mask.setflags(write=False)
                self.inside = mask
                self.logodds[~mask] = -self.clamp

    @property
    def shape(self) -> tuple[int, int]:
        return self.logodds.shape

    @property
    def n_cells(self) -> int:
        """Cells of the grid, inside the map or not."""
        return self.logodds.size

    @property
    def n_map_cells(self) -> int:
        """Cells that are part of the map (``n_cells`` without an ``inside`` mask)."""
        return self.logodds.size if self.inside is None else int(np.count_nonzero(self.inside))

    def copy(self) -> OccupancyGrid:
        """An independent copy (one array copy: cheap enough for planning); the
        ``inside`` mask (read-only) is shared."""
        grid = OccupancyGrid(self.shape, clamp=self.clamp, logodds=self.logodds)
        grid.inside = self.inside
        return grid

    def update(self, cells, logodds) -> None:
        """Seed Eq. 2: add the inverse sensor model's log-odds to the observed cells.

        ``cells`` indexes the (ny, nx) grid (a ``(rows, cols)`` pair of slices, a
        boolean mask, or integer index arrays); ``logodds`` broadcasts to the
        selected cells.  With integer indices a repeated cell is updated once.
        Cells outside the map (``inside``) are left as they are.
        """
        inc = np.asarray(logodds, dtype=float)
        if not np.all(np.isfinite(inc)):
            raise ValueError("logodds increments must be finite")
        view = self.logodds[cells] + inc
        np.clip(view, -self.clamp, self.clamp, out=view)
        if self.inside is not None:
            view = np.where(self.inside[cells], view, -self.clamp)
        self.logodds[cells] = view

    def apply(self, measurement) -> None:
        """Apply a :class:`ipp_opt.sensor.Measurement`."""
        self.update(measurement.cells, measurement.logodds)

    def probabilities(self) -> np.ndarray:
        """(ny, nx) weed probabilities."""
        return 0.5 * (1.0 + np.tanh(0.5 * self.logodds))

    def cell_entropy(self) -> np.ndarray:
        """(ny, nx) per-cell entropy, bits (0 outside the map)."""
        h = entropy_bits(self.logodds)
        if self.inside is not None:
            h[~self.inside] = 0.0
        return h

    def entropy(self) -> float:
        """Total map entropy, bits (``n_map_cells`` for a fresh 0.5-prior grid)."""
        return float(self.cell_entropy().sum())

    def unclassified(self, non_weed: float = 0.25, weed: float = 0.75) -> np.ndarray:
        """(ny, nx) bool: the unclassified set U = {non_weed < p < weed} (inside the map)."""
        lo, hi = logit(non_weed), logit(weed)
        u = (self.logodds > lo) & (self.logodds < hi)
        if self.inside is not None:
            u &= self.inside
        return u
