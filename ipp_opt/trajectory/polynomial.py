"""Piecewise-polynomial 3-D trajectories in normalised per-segment time.

Segment ``s`` spans ``[t_s, t_s + T_s]``; with ``τ = (t - t_s) / T_s ∈ [0, 1]`` its
position is ``p_s(τ) = Σ_k coeffs[s, k, :] τ^k`` (metres, field frame: x east,
y north, z up) and its ``r``-th time derivative is ``p_s^(r)(τ) / T_s^r``.
Normalised time keeps every coefficient in metres and every matrix well scaled.
"""

from __future__ import annotations

import io
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ipp_opt.trajectory.polyops import (
    affine_reparametrize,
    derivative_coeffs,
    eval_rows,
    falling_factorial,
    poly_dot,
    rows_max,
    stationary_candidates,
    unit_poly_max,
)

__all__ = [
    "CONTINUITY_TOL",
    "FILE_FORMAT",
    "FILE_VERSION",
    "MIN_SEGMENT_DURATION",
    "TIME_TOL",
    "Trajectory",
    "concatenate",
]

TIME_TOL = 1e-9
"""Times within this many seconds outside ``[0, duration]`` are clamped silently, s."""

MIN_SEGMENT_DURATION = 1e-9
"""Pieces shorter than this (s) produced by :meth:`Trajectory.between` are dropped."""

CONTINUITY_TOL = 1e-6
"""Largest position jump (m) :func:`concatenate` accepts between consecutive pieces."""

FILE_FORMAT = "ipp_opt.Trajectory"
"""Value of the ``format`` key that marks a ``.npz`` file written by :meth:`Trajectory.save`."""

FILE_VERSION = 1
"""Layout version written by :meth:`Trajectory.save`; :meth:`Trajectory.load` reads up to it."""

PEAK_SAMPLES = 5
"""Points per segment (ends included) whose values seed the lower bound that prunes
segments from the exact global-peak search."""


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A piecewise-polynomial trajectory in 3-D, normalised time per segment.

    Parameters
    ----------
    coeffs : (S, C, 3) array, metres
        ``coeffs[s, k, :]`` multiplies ``τ^k`` in segment ``s`` (``τ ∈ [0, 1]``).
    segment_times : (S,) array, seconds
        Positive, finite durations ``T_s``.

    Notes
    -----
    Instances are immutable (arrays are stored as read-only copies). Continuity
    between segments is not checked here: generators guarantee it.
    """

    coeffs: np.ndarray
    segment_times: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.coeffs, dtype=float)
        t = np.array(self.segment_times, dtype=float).reshape(-1)
        if c.ndim != 3 or c.shape[0] < 1 or c.shape[1] < 1 or c.shape[2] != 3:
            raise ValueError(f"coeffs must have shape (S, C, 3) with S, C >= 1, got {c.shape}")
        if t.shape != (c.shape[0],):
            raise ValueError(
                f"segment_times must have shape ({c.shape[0]},) to match coeffs, got {t.shape}"
            )
        if not np.isfinite(c).all():
            raise ValueError("coeffs must be finite")
        if not (np.isfinite(t).all() and (t > 0).all()):
            bad = int(np.argmax(~(np.isfinite(t) & (t > 0))))
            raise ValueError(f"segment_times[{bad}] = {t[bad]!r} must be positive and finite")
        c.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "segment_times", t)

    # ------------------------------------------------------------------ basic properties

    @property
    def n_segments(self) -> int:
        """Number of polynomial segments ``S``."""
        return int(self.coeffs.shape[0])

    @property
    def n_coeffs(self) -> int:
        """Coefficients per segment ``C`` (degree + 1)."""
        return int(self.coeffs.shape[1])

    @cached_property
    def knot_times(self) -> np.ndarray:
        """(S + 1,) array, s: segment boundaries, starting at 0."""
        k = np.concatenate([[0.0], np.cumsum(self.segment_times)])
        k.setflags(write=False)
        return k

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self.knot_times[-1])

    @property
    def waypoints(self) -> np.ndarray:
        """(S + 1, 3) array, m: positions at the knots (start of each segment, then end)."""
        return np.vstack([self.coeffs[:, 0, :], self.coeffs[-1].sum(axis=0)])

    # ------------------------------------------------------------------ evaluation

    def _locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index and normalised time of clamped times ``t`` (1-D)."""
        if not np.isfinite(t).all():
            raise ValueError("t must be finite")
        t = np.clip(t, 0.0, self.duration)
        knots = self.knot_times
        idx = np.searchsorted(knots[1:-1], t, side="right")
        tau = (t - knots[idx]) / self.segment_times[idx]
        return idx, np.clip(tau, 0.0, 1.0)

    def __call__(self, t, order: int = 0) -> np.ndarray:
        """Evaluate position or a time derivative.

        Parameters
        ----------
        t : float or array-like of shape (N,), seconds
            Times; values outside ``[0, duration]`` are clamped to it. At a knot the
            later segment is used.
        order : int
            0 position (m), 1 velocity (m/s), 2 acceleration (m/s²), 3 jerk,
            4 snap, ... (any non-negative integer).

        Returns
        -------
        array of shape ``np.shape(t) + (3,)``
            ``(3,)`` for a scalar ``t``, ``(N, 3)`` for an array of ``N`` times.
        """
        if not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"order must be a non-negative integer, got {order!r}")
        t_arr = np.asarray(t, dtype=float)
        flat = t_arr.reshape(-1)
        idx, tau = self._locate(flat)
        dc = derivative_coeffs(self.coeffs, int(order))
        g = dc[idx]  # (N, C', 3)
        out = g[:, -1, :].copy()
        for k in range(g.shape[1] - 2, -1, -1):
            out *= tau[:, None]
            out += g[:, k, :]
        if order:
            out /= (self.segment_times[idx] ** order)[:, None]
        return out.reshape(t_arr.shape + (3,))

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), velocity (m/s) and acceleration (m/s²) at time ``t`` (s), each (3,)."""
        return self(float(t), 0), self(float(t), 1), self(float(t), 2)

    def sample(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sample at a fixed rate.

        Parameters
        ----------
        rate_hz : float
            Samples per second, positive.

        Returns
        -------
        t : (N,) array, s
            ``0, 1/rate, 2/rate, ...`` followed by ``duration`` (always included).
        pos, vel, acc : (N, 3) arrays
            Position (m), velocity (m/s), acceleration (m/s²).
        """
        try:
            rate = float(rate_hz)
        except (TypeError, ValueError):
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}") from None
        if not math.isfinite(rate) or rate <= 0:
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz!r}")
        n = int(math.floor(self.duration * rate + 1e-9))
        t = np.arange(n + 1) / rate
        t = t[t < self.duration - TIME_TOL]
        t = np.append(t, self.duration)
        return t, self(t, 0), self(t, 1), self(t, 2)

    # ------------------------------------------------------------------ exact maxima

    def _norm_peaks(self, order: int) -> tuple[np.ndarray, np.ndarray]:
        if self.n_coeffs <= order:
            return np.zeros(self.n_segments), self.knot_times[:-1].copy()
        dc = derivative_coeffs(self.coeffs, order)
        # max of |p^(order)(τ)|² on [0, 1]: at an end or a stationary point
        cands = stationary_candidates(poly_dot(dc, dc))
        vals = np.linalg.norm(eval_rows(dc, cands), axis=2)
        j = np.argmax(vals, axis=1)
        rows = np.arange(self.n_segments)
        peak = vals[rows, j] / self.segment_times**order
        return peak, self.knot_times[:-1] + cands[rows, j] * self.segment_times

    def _global_peak(self, order: int) -> tuple[float, float]:
        if self.n_coeffs <= order:
            return 0.0, 0.0
        dc = derivative_coeffs(self.coeffs, order)
        s = self.n_segments
        taus = np.broadcast_to(np.linspace(0.0, 1.0, PEAK_SAMPLES), (s, PEAK_SAMPLES))
        samp = np.linalg.norm(eval_rows(dc, np.ascontiguousarray(taus)), axis=2)
        samp /= (self.segment_times**order)[:, None]
        i, j = np.unravel_index(int(np.argmax(samp)), samp.shape)
        best, best_t = (
            float(samp[i, j]),
            float(self.knot_times[i] + taus[i, j] * self.segment_times[i]),
        )
        # |p^(order)|² in τ, rescaled to physical units, against the sampled lower bound
        sq = poly_dot(dc, dc) / (self.segment_times ** (2 * order))[:, None]
        _, tau, exact = rows_max(sq, floor=best * best)
        rows = np.nonzero(exact)[0]
        if rows.size:
            vals = np.linalg.norm(eval_rows(dc[rows], tau[rows, None]), axis=2)[:, 0]
            vals /= self.segment_times[rows] ** order
            k = int(np.argmax(vals))
            if vals[k] > best:
                r = rows[k]
                best, best_t = (
                    float(vals[k]),
                    float(self.knot_times[r] + tau[r] * self.segment_times[r]),
                )
        return best, best_t

    def peak_speed(self) -> tuple[float, float]:
        """Exact global maximum speed (m/s) and its time (s).

        Same exactness as :meth:`speed_peaks`, faster: segments whose Bernstein
        upper bound of ``|v|²`` cannot beat a sampled lower bound are skipped.
        """
        return self._global_peak(1)

    def peak_accel(self) -> tuple[float, float]:
        """Exact global maximum acceleration norm (m/s²) and its time (s)."""
        return self._global_peak(2)

    def peak_jerk(self) -> tuple[float, float]:
        """Exact global maximum jerk norm (m/s³) and its time (s)."""
        return self._global_peak(3)

    def speed_peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact per-segment maximum speed and where it occurs.

        Returns
        -------
        peak : (S,) array, m/s
            ``max |v|`` over each segment (closed interval).
        times : (S,) array, s
            Trajectory time of each maximum.

        Notes
        -----
        Exact up to floating point: the maximum of ``|v|²`` on a segment is at an end
        or at a real root of ``d|v|²/dτ`` (a polynomial of degree ``2C - 5``), found as
        companion-matrix eigenvalues, all segments batched.
        """
        return self._norm_peaks(1)

    def accel_peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact per-segment maximum acceleration norm (m/s²) and its time (s), (S,) each."""
        return self._norm_peaks(2)

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``(lowest (3,), highest (3,))`` position on each axis, metres: the
        extrema of every segment's polynomial (ends and real roots of dp/dτ)."""
        rows = self.coeffs.transpose(2, 0, 1).reshape(3 * self.n_segments, -1)
        hi = unit_poly_max(rows)[0].reshape(3, -1).max(axis=1)
        lo = -unit_poly_max(-rows)[0].reshape(3, -1).max(axis=1)
        return lo, hi

    def max_speed(self) -> np.ndarray:
        """(S,) array, m/s: exact maximum speed per segment (see :meth:`speed_peaks`)."""
        return self._norm_peaks(1)[0]

    def max_accel(self) -> np.ndarray:
        """(S,) array, m/s²: exact maximum acceleration norm per segment."""
        return self._norm_peaks(2)[0]

    def max_jerk(self) -> np.ndarray:
        """(S,) array, m/s³: exact maximum jerk norm per segment."""
        return self._norm_peaks(3)[0]

    # ------------------------------------------------------------------ cost

    def derivative_cost(self, order: int = 4) -> float:
        """Exact ``∫_0^duration |p^(order)(t)|² dt`` (e.g. snap cost for ``order=4``).

        Parameters
        ----------
        order : int
            Derivative order, >= 0.

        Returns
        -------
        float
            In m² / s^(2·order − 1).
        """
        if not isinstance(order, (int, np.integer)) or order < 0:
            raise ValueError(f"order must be a non-negative integer, got {order!r}")
        c = self.n_coeffs
        if order >= c:
            return 0.0
        k = np.arange(c)
        f = falling_factorial(k, order)
        denom = k[:, None] + k[None, :] - 2 * order + 1
        q = np.where(denom > 0, np.outer(f, f) / np.where(denom > 0, denom, 1), 0.0)
        per = np.einsum("skd,kl,sld->s", self.coeffs, q, self.coeffs)
        return float(np.sum(per * self.segment_times ** (1 - 2 * order)))

    # ------------------------------------------------------------------ files and scipy

    def save(self, path) -> Path:
        """Write this trajectory to a NumPy ``.npz`` file (no pickled objects).

        The file holds ``format`` (:data:`FILE_FORMAT`), ``format_version``
        (:data:`FILE_VERSION`), ``coeffs`` ((S, C, 3) float64, metres, per-segment
        normalised time) and ``segment_times`` ((S,) float64, seconds): everything
        that defines a :class:`Trajectory`, stored exactly (bit for bit). The file is
        written to a temporary sibling and renamed, so a file that exists is complete.

        Parameters
        ----------
        path : str or Path
            The file, written as given (NumPy's habit of appending ``.npz`` is not
            followed).

        Returns
        -------
        Path
            ``path``.
        """
        path = Path(path)
        buf = io.BytesIO()
        np.savez(
            buf,
            format=np.array(FILE_FORMAT),
            format_version=np.array(FILE_VERSION, dtype=np.int64),
            coeffs=self.coeffs,
            segment_times=self.segment_times,
        )
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            tmp.write_bytes(buf.getvalue())
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
        return path

    @classmethod
    def load(cls, path) -> Trajectory:
        """Read a trajectory written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            A ``.npz`` file with the keys :meth:`save` writes (extra keys are ignored).

        Returns
        -------
        Trajectory
            Equal to the saved one: the same coefficients and segment times, bit for bit.

        Raises
        ------
        ValueError
            The file is not an ``.npz`` archive, is not marked as a trajectory file,
            has a newer ``format_version``, lacks a key, or holds arrays that do not
            make a valid trajectory; the message names the file.
        FileNotFoundError
            No such file.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such trajectory file")
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile):
            # numpy's own message suggests unpickling, which must never be done here
            raise ValueError(f"{path}: not a trajectory .npz file (not a NumPy archive)") from None
        if not isinstance(data, np.lib.npyio.NpzFile):  # a plain .npy file is one array
            raise ValueError(f"{path}: not a trajectory .npz file (a single .npy array)")
        try:
            with data:  # only the keys this layout uses are read; others are ignored
                keys = ("format", "format_version", "coeffs", "segment_times")
                arrays = {k: data[k] for k in keys if k in data.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path}: unreadable trajectory .npz file ({exc})") from None
        fmt = arrays.get("format")
        if fmt is None or fmt.shape != () or str(fmt) != FILE_FORMAT:
            raise ValueError(
                f"{path}: not a trajectory file (its 'format' key is "
                f"{None if fmt is None else str(fmt)!r}, expected {FILE_FORMAT!r})"
            )
        version = arrays.get("format_version")
        if version is None or version.shape != () or not np.issubdtype(version.dtype, np.integer):
            raise ValueError(f"{path}: missing or malformed 'format_version' key")
        if not 1 <= int(version) <= FILE_VERSION:
            raise ValueError(
                f"{path}: format_version {int(version)} is not one this ipp-opt reads "
                f"(1 to {FILE_VERSION})"
            )
        for key in ("coeffs", "segment_times"):
            if key not in arrays:
                raise ValueError(f"{path}: missing the {key!r} array")
            if not np.issubdtype(arrays[key].dtype, np.floating):
                raise ValueError(f"{path}: {key!r} must be floating point, got {arrays[key].dtype}")
        try:
            return cls(arrays["coeffs"], arrays["segment_times"])
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def to_ppoly(self, extrapolate: bool = False):
        """The same curve as a :class:`scipy.interpolate.PPoly` in physical time.

        ``PPoly`` stores powers of ``t - t_s`` (seconds), highest first; this class
        stores powers of ``τ = (t - t_s) / T_s``, lowest first, so
        ``c[C - 1 - k, s, :] = coeffs[s, k, :] / T_s^k``.

        Parameters
        ----------
        extrapolate : bool
            Passed to ``PPoly``. With the default ``False`` times outside
            ``[0, duration]`` give NaN (this class clamps them instead).

        Returns
        -------
        scipy.interpolate.PPoly
            Breakpoints :attr:`knot_times` ((S + 1,), s); coefficients of shape
            ``(C, S, 3)``; ``ppoly(t)`` is ``(N, 3)`` metres for ``N`` times and
            ``ppoly(t, nu=r)`` the ``r``-th derivative. Like ``__call__``, a knot
            belongs to the later segment.
        """
        from scipy.interpolate import PPoly

        k = np.arange(self.n_coeffs)
        scale = self.segment_times[:, None] ** k[None, :]  # (S, C): T_s^k
        c = (self.coeffs / scale[:, :, None])[:, ::-1, :].transpose(1, 0, 2)
        return PPoly(np.ascontiguousarray(c), np.array(self.knot_times), extrapolate=extrapolate)

    # ------------------------------------------------------------------ cutting and joining

    def between(self, t_start: float, t_end: float) -> Trajectory:
        """The part of this trajectory on ``[t_start, t_end]``, re-timed to start at 0.

        Cut segments are re-parametrised exactly by polynomial composition
        (``τ = a + (b - a) τ'``), so the result is the same curve. Pieces shorter than
        :data:`MIN_SEGMENT_DURATION` are dropped.

        Parameters
        ----------
        t_start, t_end : float, seconds
            ``0 <= t_start < t_end <= duration`` (within :data:`TIME_TOL`).

        Returns
        -------
        Trajectory
            Duration ``t_end - t_start``.
        """
        t0, t1 = float(t_start), float(t_end)
        if not (math.isfinite(t0) and math.isfinite(t1)):
            raise ValueError(f"t_start and t_end must be finite, got {t_start!r}, {t_end!r}")
        dur = self.duration
        if t0 < -TIME_TOL or t1 > dur + TIME_TOL or t1 - t0 <= MIN_SEGMENT_DURATION:
            raise ValueError(
                f"need 0 <= t_start < t_end <= duration = {dur!r}, got t_start={t_start!r}, "
                f"t_end={t_end!r}"
            )
        t0, t1 = max(t0, 0.0), min(t1, dur)
        knots = self.knot_times
        lo = np.maximum(knots[:-1], t0)
        hi = np.minimum(knots[1:], t1)
        keep = np.nonzero(hi - lo > MIN_SEGMENT_DURATION)[0]
        if keep.size == 0:  # the whole window is shorter than a dropped sliver
            keep = np.array([int(np.argmax(hi - lo))])
        T = self.segment_times[keep]
        a = (lo[keep] - knots[keep]) / T
        w = (hi[keep] - lo[keep]) / T
        new = affine_reparametrize(self.coeffs[keep], a, w)
        return Trajectory(new, T * w)

    def truncate(self, t_end: float) -> Trajectory:
        """The part on ``[0, t_end]`` (``0 < t_end <= duration``), exactly; see :meth:`between`."""
        return self.between(0.0, t_end)

    @classmethod
    def concatenate(
        cls, trajectories: Sequence[Trajectory], tol: float = CONTINUITY_TOL
    ) -> Trajectory:
        """Join trajectories end to start (see :func:`concatenate`)."""
        return concatenate(trajectories, tol=tol)


def concatenate(trajectories: Sequence[Trajectory], tol: float = CONTINUITY_TOL) -> Trajectory:
    """Join trajectories one after the other into one trajectory.

    Parameters
    ----------
    trajectories : sequence of Trajectory
        At least one. Coefficient counts may differ: shorter ones are zero-padded.
    tol : float
        Largest accepted position jump (m) between the end of one and the start of
        the next (default :data:`CONTINUITY_TOL`).

    Returns
    -------
    Trajectory
        Segments in order; duration is the sum of durations.
    """
    trajs = list(trajectories)
    if not trajs:
        raise ValueError("trajectories must contain at least one Trajectory, got none")
    for i, tr in enumerate(trajs):
        if not isinstance(tr, Trajectory):
            raise ValueError(f"trajectories[{i}] must be a Trajectory, got {type(tr).__name__}")
    for i in range(len(trajs) - 1):
        gap = float(np.linalg.norm(trajs[i].waypoints[-1] - trajs[i + 1].waypoints[0]))
        if gap > tol:
            raise ValueError(
                f"trajectories[{i}] ends {gap:.3g} m from where trajectories[{i + 1}] starts "
                f"(tol {tol:g} m)"
            )
    c = max(tr.n_coeffs for tr in trajs)
    coeffs = np.concatenate(
        [np.pad(tr.coeffs, ((0, 0), (0, c - tr.n_coeffs), (0, 0))) for tr in trajs]
    )
    times = np.concatenate([tr.segment_times for tr in trajs])
    return Trajectory(coeffs, times)
