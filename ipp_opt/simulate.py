"""Planning-time simulation: maximum-likelihood images on a copy of the belief.

The planner scores thousands of candidate paths per replan.  Each score needs the
map's change after a sequence of simulated images, so this module fuses the ML
observation, the log-odds update (seed Eq. 2) and the change of a per-cell
*value* (entropy for the information objective, the unclassified indicator for
the classification objective) into one pass over each footprint window.  The
base belief and its per-cell values are computed once per replan
(:class:`MLSimulation`), and each candidate works on private copies, so
candidates never see each other's simulated images.

The simulation runs in float32: planning compares candidates whose gains differ
by far more than float32's relative error (~1e-7 per cell, pairwise sums), and
it is ~30 % faster than float64.  The mission's own belief stays float64.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.sensor import Sensor

CellValue = Callable[[np.ndarray], np.ndarray]
"""Maps a log-odds array to a same-shaped array of per-cell values (e.g. bits)."""

_DTYPE = np.float32


class MLSimulation:
    """Simulated ML images from a fixed base belief.

    Parameters
    ----------
    sensor : Sensor
        Field, camera and classifier.
    grid : OccupancyGrid
        The belief to simulate from (not modified; its log-odds are copied).
    cell_value : callable
        Per-cell value of a log-odds array; the gain of a sequence of images is
        the drop of the total value, ``sum(value(before)) - sum(value(after))``.
    """

    def __init__(
        self, sensor: Sensor, grid: OccupancyGrid, cell_value: CellValue, expected: bool = False
    ):
        self.expected = bool(expected)
        self.sensor = sensor
        self.cell_value = cell_value
        self.clamp = float(grid.clamp)
        self.logodds = grid.logodds.astype(_DTYPE)
        self.values = np.asarray(cell_value(self.logodds), dtype=_DTYPE)
        self.total = float(self.values.sum(dtype=np.float64))
        self.max_abs = float(np.abs(self.logodds).max())

    def gain(self, poses) -> float:
        """Drop of the total cell value after ML images from ``poses``.

        Parameters
        ----------
        poses : (K, 3) array, metres (x, y, altitude), in the order taken.
        """
        return self.run(poses)[0]

    def run(self, poses) -> tuple[float, np.ndarray]:
        """Simulate ML images from ``poses`` ((K, 3), m) in order.

        Returns ``(gain, logodds)``: the drop of the total cell value and the
        (ny, nx) float32 log-odds after the images (a fresh array).
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        windows = self.sensor.camera.windows(self.sensor.field, poses)
        hit, miss, thr = self.sensor.classifier.ml_model(poses[:, 2])
        keep = (
            ((hit != 0.0) | (miss != 0.0))
            & (windows[:, 1] > windows[:, 0])
            & (windows[:, 3] > windows[:, 2])
        )
        L = self.logodds.copy()
        if not keep.any():
            return 0.0, L
        V = self.values.copy()
        clamp = self.clamp
        value = self.cell_value
        hit, miss, thr = hit[keep], miss[keep], thr[keep]
        # clamping can only matter if the largest reachable |log-odds| exceeds the clamp
        must_clip = self.max_abs + float(np.maximum(np.abs(hit), np.abs(miss)).sum()) > clamp
        if self.expected:
            tp, fp = self.sensor.classifier.likelihoods(poses[keep, 2])
            gain = 0.0
            rows = zip(
                windows[keep].tolist(),
                hit.tolist(),
                miss.tolist(),
                thr.tolist(),
                tp.tolist(),
                fp.tolist(),
                strict=True,
            )
            for (iy0, iy1, ix0, ix1), h, m, t, a, b in rows:
                block = L[iy0:iy1, ix0:ix1]
                up = block + _DTYPE(h)
                down = block + _DTYPE(m)
                if must_clip:
                    np.minimum(up, clamp, out=up)
                    np.maximum(down, -clamp, out=down)
                vu = value(up)
                vd = value(down)
                pw = _DTYPE(b) + _DTYPE(a - b) / (1 + np.exp(-block))
                old = V[iy0:iy1, ix0:ix1]
                gain += float(old.sum() - (vd + pw * (vu - vd)).sum())
                ml = block > t
                L[iy0:iy1, ix0:ix1] = np.where(ml, up, down)
                V[iy0:iy1, ix0:ix1] = np.where(ml, vu, vd)
            return gain, L
        rows = zip(windows[keep].tolist(), hit.tolist(), miss.tolist(), thr.tolist(), strict=True)
        for (iy0, iy1, ix0, ix1), h, m, t in rows:
            block = L[iy0:iy1, ix0:ix1]
            block += np.where(block > t, _DTYPE(h), _DTYPE(m))
            if must_clip:
                np.minimum(block, clamp, out=block)
                np.maximum(block, -clamp, out=block)
            V[iy0:iy1, ix0:ix1] = value(block)
        return self.total - float(V.sum(dtype=np.float64)), L
