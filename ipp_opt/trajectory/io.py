"""Waypoint and trajectory files (CSV, SI units).

Both directions are bounded: a waypoint file is read row by row and refused at the
first bad row (or past ``max_waypoints``), and a trajectory file's row count
(duration × rate) is checked against :data:`MAX_TRAJECTORY_ROWS` before anything is
sampled. Errors are ``ValueError``s that name the file (and line) or the setting.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_target
from ipp_opt._validate import positive
from ipp_opt.trajectory.polynomial import TIME_TOL, Trajectory

__all__ = [
    "MAX_TRAJECTORY_ROWS",
    "TRAJECTORY_COLUMNS",
    "read_waypoints_csv",
    "trajectory_rows",
    "write_trajectory_csv",
]

TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
"""Header of a sampled trajectory file: time (s), position (m), velocity (m/s),
acceleration (m/s²)."""

MAX_TRAJECTORY_ROWS = 2_000_000
"""Most rows a trajectory file may have (≈ 11 h at 50 Hz; ≈ 250 MB of CSV): more is a
mistyped rate or a runaway duration, refused before sampling."""

_CHUNK_ROWS = 100_000  # rows sampled and formatted at a time (bounded memory)


def read_waypoints_csv(path, max_waypoints: int | None = None) -> np.ndarray:
    """Read waypoints from a CSV file with an ``x,y,z`` header (metres).

    Parameters
    ----------
    path : str or Path
        The file, UTF-8 (a byte-order mark is accepted). Blank lines are ignored;
        other columns are not allowed.
    max_waypoints : int, optional
        Refuse the file at its first row beyond this many (before reading the rest).

    Returns
    -------
    (N, 3) array, m
        The rows as read (finite values; the count and distinctness are checked by
        the consumers, e.g. :func:`~ipp_opt.trajectory.timing.velocity_ramp_times`).

    Raises
    ------
    ValueError
        A missing or wrong header, a row without exactly three fields, a field that
        is not a number, a NaN/inf value, a field over 128 kB, a NUL byte, text that
        is not UTF-8 (e.g. UTF-16 or binary), or too many rows; the message names the
        file and, where it applies, the line.
    FileNotFoundError, OSError
        The file cannot be read.
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p}: is a directory, expected a CSV file of waypoints")
    header = None
    out: list[list[float]] = []
    line = 0
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            for r in reader:
                line = reader.line_num
                if not any(f.strip() for f in r):
                    continue
                if header is None:
                    header = r
                    names = [h.strip().lower() for h in header]
                    if names != ["x", "y", "z"]:
                        shown = ",".join(header)
                        shown = shown if len(shown) <= 60 else shown[:57] + "..."
                        raise ValueError(f"{p}:{line}: header must be 'x,y,z', got {shown!r}")
                    continue
                out.append(_waypoint_row(p, line, r))
                if max_waypoints is not None and len(out) > max_waypoints:
                    raise ValueError(
                        f"{p}:{line}: more than {max_waypoints:,} waypoints (the limit)"
                    )
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{p}: not UTF-8 text (byte {exc.object[exc.start : exc.start + 1]!r} at offset "
            f"{exc.start}); save the waypoints as UTF-8 CSV"
        ) from None
    except csv.Error as exc:  # a field over csv's 128 kB limit, a NUL byte, ...
        raise ValueError(f"{p}:{line + 1}: not a valid CSV row ({exc})") from None
    if header is None:
        raise ValueError(f"{p}: empty file, expected an 'x,y,z' header and waypoint rows")
    return np.array(out, dtype=float).reshape(-1, 3)


def _waypoint_row(p: Path, line: int, r: list[str]) -> list[float]:
    if len(r) != 3:
        raise ValueError(f"{p}:{line}: expected 3 fields (x,y,z), got {len(r)}")
    shown = ",".join(r)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    try:
        vals = [float(f) for f in r]
    except ValueError:
        raise ValueError(f"{p}:{line}: not a number in {shown!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{p}:{line}: waypoint must be finite, got {shown!r}")
    return vals


def trajectory_rows(duration_s: float, rate_hz: float) -> int:
    """Rows :func:`write_trajectory_csv` writes for a duration (s) at a rate (Hz), at
    most: ``floor(duration · rate) + 2``; inf if that overflows."""
    n = float(duration_s) * float(rate_hz)
    return int(math.floor(n)) + 2 if math.isfinite(n) else math.inf


def write_trajectory_csv(
    path,
    trajectory: Trajectory,
    rate_hz: float = 50.0,
    *,
    max_rows: int = MAX_TRAJECTORY_ROWS,
    option: str | None = None,
) -> int:
    """Sample ``trajectory`` at ``rate_hz`` and write :data:`TRAJECTORY_COLUMNS` rows.

    The file is written atomically (a temporary sibling renamed over ``path``), so an
    existing file is always complete; a symbolic link is followed, a device, FIFO or
    ``/dev/stdout`` is written through (:func:`ipp_opt._files.atomic_target`). Rows are
    sampled and written in chunks, so memory does not grow with the row count.

    Parameters
    ----------
    path : str or Path
    trajectory : Trajectory
    rate_hz : float
        Samples per second; the final time is always included.
    max_rows : int
        Refuse (``ValueError``, before sampling) when duration × rate needs more rows.
    option : str, optional
        The setting that named ``path`` (e.g. ``"--out"``), for error messages.

    Returns
    -------
    int
        Number of rows written (excluding the header).
    """
    rate = positive("rate", rate_hz)
    need = trajectory_rows(trajectory.duration, rate)
    if need > max_rows:
        raise ValueError(
            f"rate {rate_hz!r} Hz x duration {trajectory.duration:.6g} s needs {need:.3g} rows, "
            f"more than the limit {max_rows:,}; lower the rate"
        )
    t = _sample_times(trajectory, rate)
    with atomic_target(path, option) as tmp, tmp.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for i in range(0, t.size, _CHUNK_ROWS):
            tc = t[i : i + _CHUNK_ROWS]
            block = np.column_stack([tc, trajectory(tc, 0), trajectory(tc, 1), trajectory(tc, 2)])
            np.savetxt(fh, block, delimiter=",", fmt="%.9g")
    return int(t.size)


def _sample_times(trajectory: Trajectory, rate: float) -> np.ndarray:
    """The times of :meth:`Trajectory.sample` (same rule) without the samples."""
    n = int(math.floor(trajectory.duration * rate + 1e-9))
    t = np.arange(n + 1) / rate
    t = t[t < trajectory.duration - TIME_TOL]
    return np.append(t, trajectory.duration)
