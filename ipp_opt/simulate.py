"""Planning-time simulation: maximum-likelihood images on a copy of the belief.

The planner scores thousands of candidate paths per replan.  Each score needs the
map's change after a sequence of simulated images, so this module fuses the ML
observation, the log-odds update (seed Eq. 2) and the change of a per-cell
*value* (entropy for the information objective, the unclassified indicator for
the classification objective) into one pass over each footprint window.  The
base belief and its per-cell values are computed once per replan
(:class:`MLSimulation`), and each candidate works on private copies, so
candidates never see each other's simulated images.

Three gain models (``gain``), for what a not-yet-taken image is worth:

- ``"ml"`` (the seed): the belief copy advances with the most likely
  observation, and the image is worth the drop of the value that causes;
- ``"expected"``: the copy still advances with the ML observation, but the
  image is worth its expected drop under the sensor model,
  ``v(l) - [P(z=w) v(l + l_hit) + P(z=nw) v(l + l_miss)]`` with
  ``P(z=w) = tp p + fp (1 - p)`` (for entropy: the mutual information between
  the cell and the image).  ML assumes every image agrees with the belief, so
  it overrates repeated weak (high-altitude) images, and an optimiser exploits
  that (docs/planning.md has the measurements);
- ``"sampled"``: every cell's observation is *drawn* from ``P(z=w)``, with one
  uniform field per image index drawn once per simulation from the planner's
  generator (common random numbers: all candidates of a replan see the same
  draws), and the image is worth the drop it causes.  An unbiased estimate of
  the realised gain of a whole sequence, at the price of sampling noise.
The simulation runs in float32: candidates' gains differ by far more than
float32's rounding (tests compare with the float64 public API), and it halves
the memory traffic.  The mission's own belief stays float64.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ipp_opt.belief import OccupancyGrid
from ipp_opt.sensor import Sensor

CellValue = Callable[[np.ndarray], np.ndarray]
"""Maps a log-odds array to a same-shaped array of per-cell values (e.g. bits)."""

_DTYPE = np.float32


GAIN_MODELS = ("ml", "expected", "sampled")


def _p_weed(logodds: np.ndarray, tp: float, fp: float) -> np.ndarray:
    """P(z = weed) = tp p + fp (1 - p) with p = sigmoid(l) = (1 + tanh(l/2)) / 2."""
    return _DTYPE(0.5 * (tp + fp)) + _DTYPE(0.5 * (tp - fp)) * np.tanh(logodds * _DTYPE(0.5))


class MLSimulation:
    """Simulated images from a fixed base belief.

    Parameters
    ----------
    sensor : Sensor
        Field, camera and classifier.
    grid : OccupancyGrid
        The belief to simulate from (not modified; its log-odds are copied).
    cell_value : callable
        Per-cell value of a log-odds array; an image's gain is the drop of the
        total value.
    gain : "ml" | "expected" | "sampled"
        How an image is valued (module docstring).
    rng : numpy.random.Generator
        Needed by ``gain="sampled"`` only: the uniform fields are drawn from it,
        a block at a time as longer image sequences ask for them.
    """

    def __init__(
        self,
        sensor: Sensor,
        grid: OccupancyGrid,
        cell_value: CellValue,
        gain: str = "ml",
        rng: np.random.Generator | None = None,
    ):
        if gain not in GAIN_MODELS:
            raise ValueError(f"gain must be one of {GAIN_MODELS}, got {gain!r}")
        if gain == "sampled" and rng is None:
            raise ValueError("gain='sampled' needs rng, a numpy.random.Generator")
        self.sensor = sensor
        self.cell_value = cell_value
        self.gain_model = gain
        self.rng = rng
        self.clamp = float(grid.clamp)
        self.logodds = grid.logodds.astype(_DTYPE)
        inside = getattr(grid, "inside", None)  # cells off a polygon field never change
        self.inside = None if inside is None else np.asarray(inside, dtype=_DTYPE)
        self.values = np.asarray(cell_value(self.logodds), dtype=_DTYPE)
        self.total = float(self.values.sum(dtype=np.float64))
        self.max_abs = float(np.abs(self.logodds).max())
        self._uniforms = np.empty((0, *self.logodds.shape), dtype=_DTYPE)

    def gain(self, poses) -> float:
        """Gain of images from ``poses`` ((K, 3) m: x, y, altitude, in order)."""
        return self.run(poses)[0]

    def _images(self, poses: np.ndarray):
        """``(windows, hit, miss, threshold, keep, tp, fp)`` of images from ``poses``
        ((K, 3), m): their footprint windows (K, 4), the classifier's log-odds steps and ML
        thresholds (K,), which images can change the map at all (K,) bool, and the
        classifier's likelihoods (K,)."""
        windows = self.sensor.camera.windows(self.sensor.field, poses)
        tp, fp, hit, miss, thr = self.sensor.classifier.model(poses[:, 2])
        keep = (
            ((hit != 0.0) | (miss != 0.0))
            & (windows[:, 1] > windows[:, 0])
            & (windows[:, 3] > windows[:, 2])
        )
        return windows, hit, miss, thr, keep, tp, fp

    def gains_each(self, poses) -> np.ndarray:
        """(M,) gain of one image from each of ``poses`` ((M, 3), m), every one from the
        base belief: ``[self.gain(p[None]) for p in poses]``, bit for bit, with the
        windows and the classifier evaluated once (the greedy step's inner loop)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if self.gain_model == "sampled" or len(poses) == 0:
            return np.array([self.gain(p[None]) for p in poses], dtype=float)
        windows, hit, miss, thr, keep, tp, fp = self._images(poses)
        out = np.zeros(len(poses))
        clamp, value, inside = self.clamp, self.cell_value, self.inside
        for i in np.flatnonzero(keep):
            (iy0, iy1, ix0, ix1) = windows[i].tolist()
            h, m, t = float(hit[i]), float(miss[i]), float(thr[i])
            must_clip = self.max_abs + max(abs(h), abs(m)) > clamp
            block = self.logodds[iy0:iy1, ix0:ix1]
            mask = None if inside is None else inside[iy0:iy1, ix0:ix1]
            if self.gain_model == "ml":  # as _ml: the whole map's value summed again
                step = (block > t) * _DTYPE(h - m) + _DTYPE(m)
                new = block + (step if mask is None else step * mask)
                if must_clip:
                    np.minimum(new, clamp, out=new)
                    np.maximum(new, -clamp, out=new)
                V = self.values.copy()
                V[iy0:iy1, ix0:ix1] = value(new)
                out[i] = self.total - float(V.sum(dtype=np.float64))
                continue
            if mask is None:  # as _expected
                up, down = block + _DTYPE(h), block + _DTYPE(m)
            else:
                up, down = block + _DTYPE(h) * mask, block + _DTYPE(m) * mask
            if must_clip:
                np.minimum(up, clamp, out=up)
                np.maximum(down, -clamp, out=down)
            v_up, v_down = value(up), value(down)
            p_weed = _p_weed(block, float(tp[i]), float(fp[i]))
            old = self.values[iy0:iy1, ix0:ix1]
            out[i] = float(old.sum() - (v_down + p_weed * (v_up - v_down)).sum())
        return out

    def run(self, poses) -> tuple[float, np.ndarray]:
        """Simulate images from ``poses`` ((K, 3), m) in order.

        Returns ``(gain, logodds)``: the gain and the (ny, nx) float32 log-odds
        after the simulated images (a fresh array).
        """
        return self._run(poses, None)

    def run_each(self, poses) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`run`, with the gain of every image: ``(gains, logodds)``, gains (K,)
        in the objective's units, image k's drop of the map's value given images
        0..k-1 (the same draws as :meth:`run`; they sum to its gain up to rounding, and
        the log-odds are bit for bit its own)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        each: list = []
        _, L = self._run(poses, each)
        gains = np.zeros(len(poses))
        keep = self._images(poses)[4]
        gains[np.flatnonzero(keep)] = each
        return gains, L

    def _run(self, poses, each: list | None) -> tuple[float, np.ndarray]:
        """:meth:`run`; with a list ``each``, appends every kept image's gain to it."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        windows, hit, miss, thr, keep, tp, fp = self._images(poses)
        L = self.logodds.copy()
        if not keep.any():
            return 0.0, L
        index = np.flatnonzero(keep)
        hit, miss, thr = hit[keep], miss[keep], thr[keep]
        # clamping can only matter if the largest reachable |log-odds| exceeds the clamp
        must_clip = self.max_abs + float(np.maximum(np.abs(hit), np.abs(miss)).sum()) > self.clamp
        rows = zip(windows[keep].tolist(), hit.tolist(), miss.tolist(), thr.tolist(), strict=True)
        if self.gain_model == "ml":
            return self._ml(L, rows, must_clip, each), L
        tp, fp = tp[keep], fp[keep]
        if self.gain_model == "expected":
            return self._expected(L, rows, tp.tolist(), fp.tolist(), must_clip, each), L
        return self._sampled(L, rows, tp.tolist(), fp.tolist(), index, must_clip, each), L

    def _ml(self, L, rows, must_clip, each=None) -> float:
        V = self.values.copy()
        clamp, value = self.clamp, self.cell_value
        for (iy0, iy1, ix0, ix1), h, m, t in rows:
            block = L[iy0:iy1, ix0:ix1]
            before = None if each is None else float(V[iy0:iy1, ix0:ix1].sum(dtype=np.float64))
            step = (block > t) * _DTYPE(h - m) + _DTYPE(m)  # hit where "weed" is likelier
            block += step if self.inside is None else step * self.inside[iy0:iy1, ix0:ix1]
            if must_clip:
                np.minimum(block, clamp, out=block)
                np.maximum(block, -clamp, out=block)
            V[iy0:iy1, ix0:ix1] = value(block)
            if each is not None:
                each.append(before - float(V[iy0:iy1, ix0:ix1].sum(dtype=np.float64)))
        # the value only changed inside the windows: one sum at the end
        return self.total - float(V.sum(dtype=np.float64))

    def _expected(self, L, rows, tps, fps, must_clip, each=None) -> float:
        V = self.values.copy()
        clamp, value = self.clamp, self.cell_value
        gain = 0.0
        for ((iy0, iy1, ix0, ix1), h, m, t), tp, fp in zip(rows, tps, fps, strict=True):
            block = L[iy0:iy1, ix0:ix1]
            if self.inside is None:
                up, down = block + _DTYPE(h), block + _DTYPE(m)
            else:
                mask = self.inside[iy0:iy1, ix0:ix1]
                up, down = block + _DTYPE(h) * mask, block + _DTYPE(m) * mask
            if must_clip:
                np.minimum(up, clamp, out=up)
                np.maximum(down, -clamp, out=down)
            v_up, v_down = value(up), value(down)
            p_weed = _p_weed(block, tp, fp)
            old = V[iy0:iy1, ix0:ix1]
            g = float(old.sum() - (v_down + p_weed * (v_up - v_down)).sum())
            gain += g
            if each is not None:
                each.append(g)
            ml = block > t
            V[iy0:iy1, ix0:ix1] = np.where(ml, v_up, v_down)
            L[iy0:iy1, ix0:ix1] = np.where(ml, up, down)
        return gain

    def _sampled(self, L, rows, tps, fps, index, must_clip, each=None) -> float:
        U = self.uniforms(int(index[-1]) + 1)
        V = self.values.copy()
        clamp, value = self.clamp, self.cell_value
        for ((iy0, iy1, ix0, ix1), h, m, _), tp, fp, k in zip(
            rows, tps, fps, index.tolist(), strict=True
        ):
            block = L[iy0:iy1, ix0:ix1]
            before = None if each is None else float(V[iy0:iy1, ix0:ix1].sum(dtype=np.float64))
            weed = U[k, iy0:iy1, ix0:ix1] < _p_weed(block, tp, fp)
            step = weed * _DTYPE(h - m) + _DTYPE(m)
            block += step if self.inside is None else step * self.inside[iy0:iy1, ix0:ix1]
            if must_clip:
                np.minimum(block, clamp, out=block)
                np.maximum(block, -clamp, out=block)
            V[iy0:iy1, ix0:ix1] = value(block)
            if each is not None:
                each.append(before - float(V[iy0:iy1, ix0:ix1].sum(dtype=np.float64)))
        return self.total - float(V.sum(dtype=np.float64))

    def uniforms(self, n_images: int) -> np.ndarray:
        """(>= n_images, ny, nx) float32 uniforms of the sampled model, drawn
        from ``rng`` in blocks of 8 images as needed (the same for every call)."""
        have = self._uniforms.shape[0]
        if n_images > have:
            more = -(-(n_images - have) // 8) * 8
            block = self.rng.random((more, *self.logodds.shape), dtype=_DTYPE)
            self._uniforms = np.concatenate([self._uniforms, block])
        return self._uniforms
