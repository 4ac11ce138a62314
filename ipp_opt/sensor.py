"""The down-looking camera, the height-dependent weed classifier, and measurements.

A camera at altitude ``h`` (metres above ground) sees the rectangle of side
``2 h tan(fov/2)`` on each axis, centred below it and clipped to the field; it
observes the cells whose centres the rectangle covers (edges included).  A
footprint is always a contiguous block of cells, so it is represented as a
*window* ``(iy0, iy1, ix0, ix1)`` (half-open) and applied to grids as slices,
which keeps the planner's inner loop free of fancy indexing.

The classifier gives ``P(z = weed | weed, h)`` (true positive) and
``P(z = weed | non-weed, h)`` (false positive).  With a uniform prior, the
inverse sensor model of the seed's Eq. 2 in log-odds is the log-likelihood ratio:
``log(tp/fp)`` for a weed observation and ``log((1-tp)/(1-fp))`` otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ipp_opt._validate import finite, positive
from ipp_opt.field import FieldSpec

UNINFORMATIVE = 0.5  # the classifier's output where it no longer discriminates

MAX_IMAGES = 20_000
"""Most images a mission may take (budget × camera frequency; the seed's is 60): 5.5 h
at 1 Hz. The planner simulates every image of every candidate path, so time and memory
grow with it; ``Scenario`` refuses more before anything is flown."""
_COEF_TOL = 1e-12  # a fitted term smaller than this (probability units) over the heights is 0


@dataclass(frozen=True)
class QuadraticCurve:
    """A probability against altitude: the quadratic through three
    ``(height, value)`` points, held at 0.5 from the first altitude above
    ``heights[0]`` where the quadratic reaches 0.5 (the classifier then says
    nothing).  Defaults: the true-positive curve of the authors' code."""

    heights: tuple[float, float, float] = (1.0, 10.0, 30.0)
    values: tuple[float, float, float] = (0.96, 0.90, 0.60)

    def __post_init__(self):
        h = tuple(finite(f"curve.heights[{i}]", v) for i, v in enumerate(self.heights))
        p = tuple(finite(f"curve.values[{i}]", v) for i, v in enumerate(self.values))
        if len(h) != 3 or len(p) != 3:
            raise ValueError(
                f"a quadratic curve needs 3 points, got {len(h)} heights, {len(p)} values"
            )
        if len(set(h)) != 3:
            raise ValueError(f"curve.heights must be distinct, got {h}")
        for i, v in enumerate(p):
            if not 0.0 < v < 1.0:
                raise ValueError(f"curve.values[{i}] must lie in (0, 1), got {v!r}")
        object.__setattr__(self, "heights", h)
        object.__setattr__(self, "values", p)
        coef = np.polyfit(h, p, 2)
        # rounding leaves ~1e-17 where a coefficient is really zero (e.g. constant
        # values), which would put a phantom 0.5 crossing at ~1e7 m: snap those to 0
        span = max(abs(v) for v in h)
        coef[0] = 0.0 if abs(coef[0]) * span**2 < _COEF_TOL else coef[0]
        coef[1] = 0.0 if abs(coef[1]) * span < _COEF_TOL else coef[1]
        c = coef - np.array([0.0, 0.0, UNINFORMATIVE])
        roots = np.roots(np.trim_zeros(c, "f")) if np.any(c[:2]) else np.array([])
        real = [r.real for r in roots if abs(r.imag) < 1e-12 and r.real > min(h)]
        # derived once here: the curve is evaluated thousands of times per replan
        object.__setattr__(self, "_coef", tuple(coef.tolist()))
        object.__setattr__(self, "_sat", float(min(real)) if real else math.inf)

    @property
    def coefficients(self) -> np.ndarray:
        """(3,) polynomial coefficients, highest power first (``numpy.polyval``)."""
        return np.array(self._coef)

    @property
    def saturation_height(self) -> float:
        """Altitude (m) from which the curve is held at 0.5 (``inf`` if never)."""
        return self._sat

    def __call__(self, h):
        h = np.asarray(h, dtype=float)
        a, b, c = self._coef
        return np.where(h >= self._sat, UNINFORMATIVE, (a * h + b) * h + c)


@dataclass(frozen=True)
class TableCurve:
    """A probability against altitude interpolated linearly in a table (held
    constant beyond its ends), for classifiers measured at a few altitudes."""

    heights: tuple[float, ...]
    values: tuple[float, ...]

    def __post_init__(self):
        h = np.array([finite(f"curve.heights[{i}]", v) for i, v in enumerate(self.heights)])
        p = np.array([finite(f"curve.values[{i}]", v) for i, v in enumerate(self.values)])
        if h.size < 1 or h.size != p.size:
            raise ValueError(
                f"curve.heights and curve.values must be non-empty and of equal length, "
                f"got {h.size} and {p.size}"
            )
        if np.any(np.diff(h) <= 0):
            raise ValueError(f"curve.heights must be strictly increasing, got {h.tolist()}")
        for i, v in enumerate(p):
            if not 0.0 < v < 1.0:
                raise ValueError(f"curve.values[{i}] must lie in (0, 1), got {v!r}")
        object.__setattr__(self, "heights", tuple(h.tolist()))
        object.__setattr__(self, "values", tuple(p.tolist()))

    def __call__(self, h):
        return np.interp(np.asarray(h, dtype=float), self.heights, self.values)


def _ml_threshold(tp, fp):
    gap = tp - fp
    with np.errstate(divide="ignore", invalid="ignore"):
        p = (UNINFORMATIVE - fp) / gap
        l_star = np.log(p) - np.log1p(-p)
    # p* >= 1 (tp <= 1/2): never "weed"; p* <= 0 (fp >= 1/2): always.  Infinite, so
    # no log-odds, whatever the grid's clamp, lands on the wrong side.
    l_star = np.where(p >= 1.0, np.inf, np.where(p <= 0.0, -np.inf, l_star))
    return np.where(gap > 0, l_star, 0.0)


@dataclass(frozen=True)
class Classifier:
    """The height-dependent weed classifier.

    ``true_positive(h) = P(z = weed | weed, h)`` and
    ``false_positive(h) = P(z = weed | non-weed, h)``; any callables mapping an
    altitude array (m) to probabilities work.  Defaults: the quadratics of the
    authors' code through (1, 10, 30 m) -> (0.96, 0.90, 0.60) and (0.05, 0.08, 0.35).
    """

    true_positive: object = field(default_factory=QuadraticCurve)
    false_positive: object = field(
        default_factory=lambda: QuadraticCurve(values=(0.05, 0.08, 0.35))
    )

    def likelihoods(self, h):
        """``(tp, fp)`` arrays shaped like ``h`` (altitude, m)."""
        return np.asarray(self.true_positive(h), float), np.asarray(self.false_positive(h), float)

    def increments(self, h):
        """``(l_hit, l_miss)``: log-odds added to a cell observed as weed / non-weed
        from altitude ``h`` (m); arrays shaped like ``h``."""
        tp, fp = self.likelihoods(h)
        return np.log(tp / fp), np.log((1.0 - tp) / (1.0 - fp))

    def ml_model(self, h):
        """``(l_hit, l_miss, l_star)`` of :meth:`increments` and
        :meth:`ml_threshold` from one evaluation of the curves."""
        return self.model(h)[2:]

    def model(self, h):
        """``(tp, fp, l_hit, l_miss, l_star)``: :meth:`likelihoods` and :meth:`ml_model`
        from one evaluation of the curves, arrays shaped like ``h`` (m)."""
        tp, fp = self.likelihoods(h)
        return tp, fp, np.log(tp / fp), np.log((1.0 - tp) / (1.0 - fp)), _ml_threshold(tp, fp)

    def ml_threshold(self, h):
        """Log-odds ``l*(h)`` above which the most likely observation is "weed".

        ``P(z = weed) = p tp + (1 - p) fp > 1/2  <=>  p > (1/2 - fp) / (tp - fp)``.
        Where the classifier is uninformative (tp = fp) the threshold is 0 (the
        observation then changes nothing); it is ``+inf`` where ``tp <= 1/2`` (never
        "weed") and ``-inf`` where ``fp >= 1/2`` (always "weed").
        """
        return _ml_threshold(*self.likelihoods(h))

    def validate(self, min_altitude: float, max_altitude: float, n: int = 400) -> None:
        """Raise ``ValueError`` unless both curves lie in (0, 1) and
        ``tp >= fp`` at every altitude of ``[min_altitude, max_altitude]``
        (checked on ``n`` altitudes and at the curves' breakpoints)."""
        hs = [np.linspace(min_altitude, max_altitude, n)]
        for curve in (self.true_positive, self.false_positive):
            for attr in ("heights",):
                if hasattr(curve, attr):
                    hs.append(np.asarray(getattr(curve, attr), float))
            sat = getattr(curve, "saturation_height", math.inf)
            if math.isfinite(sat):
                hs.append(np.array([sat]))
        h = np.concatenate(hs)
        h = h[(h >= min_altitude) & (h <= max_altitude)]
        tp, fp = self.likelihoods(h)
        for name, p in (("classifier.true_positive", tp), ("classifier.false_positive", fp)):
            bad = ~((p > 0) & (p < 1))
            if bad.any():
                i = int(np.argmax(bad))
                raise ValueError(f"{name} must lie in (0, 1), got {p[i]!r} at h = {h[i]:.3g} m")
        bad = tp < fp
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                "classifier.true_positive must be >= classifier.false_positive at every altitude, "
                f"got {tp[i]:.4g} < {fp[i]:.4g} at h = {h[i]:.3g} m"
            )


@dataclass(frozen=True)
class Camera:
    """A down-looking camera with a rectangular field of view.

    Parameters
    ----------
    fov_x_deg, fov_y_deg : float, degrees in (0, 180)
        Full opening angles along x and y (arXiv v1: 60 deg, 10 m side at 8.66 m).
    frequency_hz : float, Hz
        Image rate (arXiv v1: 0.2 Hz, one image every 5 s).
    """

    fov_x_deg: float = 60.0
    fov_y_deg: float = 60.0
    frequency_hz: float = 0.2

    def __post_init__(self):
        for name in ("fov_x_deg", "fov_y_deg"):
            v = finite(f"camera.{name}", getattr(self, name))
            if not 0.0 < v < 180.0:
                raise ValueError(f"camera.{name} must lie in (0, 180) degrees, got {v!r}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "frequency_hz", positive("camera.frequency_hz", self.frequency_hz))

    @property
    def period_s(self) -> float:
        """Seconds between images."""
        return 1.0 / self.frequency_hz

    def half_extent(self, h):
        """``(hx, hy)`` half-sides (m) of the footprint at altitude ``h`` (m)."""
        h = np.asarray(h, dtype=float)
        return (
            h * math.tan(math.radians(self.fov_x_deg) / 2.0),
            h * math.tan(math.radians(self.fov_y_deg) / 2.0),
        )

    def windows(self, field: FieldSpec, poses) -> np.ndarray:
        """Cells seen from each pose, as half-open windows.

        Parameters
        ----------
        field : FieldSpec
        poses : (N, 3) array, metres (x, y, altitude), field frame

        Returns
        -------
        (N, 4) int array ``[iy0, iy1, ix0, ix1]``: pose ``k`` sees the cells
        ``[iy0:iy1, ix0:ix1]``, clipped to the field (empty when ``iy1 <= iy0``
        or ``ix1 <= ix0``, e.g. outside the field).
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        hx, hy = self.half_extent(np.maximum(poses[:, 2], 0.0))
        c = field.cell_size
        ny, nx = field.shape
        # centre (i + 1/2) c in [x - hx, x + hx]  <=>  i in [(x-hx)/c - 1/2, (x+hx)/c - 1/2]
        eps = 1e-9  # metres of slack so a centre exactly on the edge counts as covered
        # both axes at once, columns (y, x): the same operations, element by element
        centre = poses[:, 1::-1]
        half = np.stack([hy, hx], axis=1)
        low = np.ceil((centre - half - eps) / c - 0.5)
        high = np.floor((centre + half + eps) / c - 0.5) + 1
        size = np.array([ny, nx], dtype=float)
        out = np.empty((len(poses), 4), dtype=np.intp)
        out[:, 0::2] = np.minimum(np.maximum(low, 0.0), size)  # iy0, ix0
        out[:, 1::2] = np.minimum(np.maximum(high, 0.0), size)  # iy1, ix1
        np.maximum(out[:, 1::2], out[:, 0::2], out=out[:, 1::2])
        return out


def window_slices(window) -> tuple[slice, slice]:
    """``(rows, cols)`` slices of a window ``[iy0, iy1, ix0, ix1]``."""
    iy0, iy1, ix0, ix1 = (int(v) for v in window)
    return slice(iy0, iy1), slice(ix0, ix1)


@dataclass(frozen=True, eq=False)
class Measurement:
    """One image's effect on the map: the cells it saw and the log-odds each gains.

    ``window``: ``[iy0, iy1, ix0, ix1]``; ``logodds``: (iy1-iy0, ix1-ix0) array;
    ``altitude``: metres.  Apply with ``grid.update(m.cells, m.logodds)``.
    """

    window: tuple[int, int, int, int]
    logodds: np.ndarray
    altitude: float

    @property
    def cells(self) -> tuple[slice, slice]:
        return window_slices(self.window)


@dataclass(frozen=True)
class Sensor:
    """Camera + classifier over a field: turns poses into measurements."""

    field: FieldSpec
    camera: Camera
    classifier: Classifier

    def window(self, pose) -> tuple[tuple[int, int, int, int], float]:
        """``(window, altitude)`` of an image from ``pose`` ((3,), m): the cells it sees
        ``[iy0, iy1, ix0, ix1]`` and its altitude (m); ``ValueError`` for a bad pose."""
        return self._window(pose)

    def _window(self, pose) -> tuple[tuple[int, ...], float]:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"pose must be a finite (3,) array (x, y, altitude), got {pose!r}")
        if pose[2] <= 0:
            raise ValueError(f"pose altitude must be > 0 m (above the ground), got {pose[2]!r}")
        return tuple(int(v) for v in self.camera.windows(self.field, pose[None])[0]), float(pose[2])

    def _grid(self, name: str, array) -> np.ndarray:
        a = np.asarray(array)
        if a.shape != self.field.shape:
            raise ValueError(
                f"{name} must have the field's shape {self.field.shape}, got {a.shape}"
            )
        return a

    def observe(self, truth: np.ndarray, pose, rng: np.random.Generator) -> Measurement:
        """A noisy image: each seen cell reports weed with probability ``tp(h)``
        if it is weed in ``truth`` ((ny, nx) bool) and ``fp(h)`` otherwise."""
        window, h = self._window(pose)
        cells = window_slices(window)
        t = self._grid("truth", truth).astype(bool, copy=False)[cells]
        tp, fp = self.classifier.likelihoods(h)
        z = rng.random(t.shape) < np.where(t, tp, fp)
        hit, miss = self.classifier.increments(h)
        return Measurement(window, np.where(z, hit, miss), h)

    def observe_ml(self, logodds: np.ndarray, pose) -> Measurement:
        """The maximum-likelihood image given the belief ``logodds`` ((ny, nx)):
        each cell reports its most likely observation (planning simulations)."""
        window, h = self._window(pose)
        cells = window_slices(window)
        hit, miss = self.classifier.increments(h)
        z = self._grid("logodds", logodds)[cells] > self.classifier.ml_threshold(h)
        return Measurement(window, np.where(z, hit, miss), h)

    def from_labels(self, pose, labels) -> Measurement:
        """The measurement of a real classified image from ``pose`` ((3,), m):
        ``labels`` (footprint-shaped, bool or 0/1, True = weed) gain the classifier's
        log-odds at that altitude, exactly as :meth:`observe`'s simulated labels do."""
        window, h = self._window(pose)
        z = np.asarray(labels)
        shape = (window[1] - window[0], window[3] - window[2])
        if z.shape != shape:
            raise ValueError(f"labels must have the footprint's shape {shape}, got {z.shape}")
        if z.dtype != bool:
            if z.dtype.kind not in "iuf" or not np.all((z == 0) | (z == 1)):
                raise ValueError("labels must be bool or 0/1 (1 = weed)")
            z = z == 1
        hit, miss = self.classifier.increments(h)
        return Measurement(window, np.where(z, hit, miss), h)

    def from_probabilities(self, pose, probabilities, clamp: float = 20.0) -> Measurement:
        """The measurement of a classifier's per-cell weed probabilities (footprint-shaped,
        in [0, 1], calibrated on a uniform prior) from ``pose``: each cell gains
        ``logit(p)``, capped at ``±clamp``."""
        window, h = self._window(pose)
        p = np.asarray(probabilities)
        shape = (window[1] - window[0], window[3] - window[2])
        if p.shape != shape:
            raise ValueError(
                f"probabilities must have the footprint's shape {shape}, got {p.shape}"
            )
        if p.dtype.kind not in "iuf" or not np.all((p >= 0) & (p <= 1)):
            raise ValueError("probabilities must be numbers in [0, 1] (NaN is not one)")
        p = p.astype(float)
        with np.errstate(divide="ignore"):
            inc = np.log(p) - np.log1p(-p)
        return Measurement(window, np.clip(inc, -clamp, clamp), h)
