"""Waypoint and trajectory files (CSV, SI units)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = ["TRAJECTORY_COLUMNS", "read_waypoints_csv", "write_trajectory_csv"]

TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
"""Header of a sampled trajectory file: time (s), position (m), velocity (m/s),
acceleration (m/s²)."""


def read_waypoints_csv(path) -> np.ndarray:
    """Read waypoints from a CSV file with an ``x,y,z`` header (metres).

    Parameters
    ----------
    path : str or Path
        The file. Blank lines are ignored; other columns are not allowed.

    Returns
    -------
    (N, 3) array, m
        The rows as read (finite values; the count and distinctness are checked by
        the consumers, e.g. :func:`~ipp_opt.trajectory.timing.velocity_ramp_times`).

    Raises
    ------
    ValueError
        A missing or wrong header, a row without exactly three fields, a field that
        is not a number, or a NaN/inf value; the message names the line.
    FileNotFoundError, OSError
        The file cannot be read.
    """
    p = Path(path)
    with p.open(newline="") as fh:
        rows = [(i + 1, r) for i, r in enumerate(csv.reader(fh)) if any(f.strip() for f in r)]
    if not rows:
        raise ValueError(f"{p}: empty file, expected an 'x,y,z' header and waypoint rows")
    line, header = rows[0]
    names = [h.strip().lower() for h in header]
    if names != ["x", "y", "z"]:
        raise ValueError(f"{p}:{line}: header must be 'x,y,z', got {','.join(header)!r}")
    out = []
    for line, r in rows[1:]:
        if len(r) != 3:
            raise ValueError(f"{p}:{line}: expected 3 fields (x,y,z), got {len(r)}")
        try:
            vals = [float(f) for f in r]
        except ValueError:
            raise ValueError(f"{p}:{line}: not a number in {','.join(r)!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{p}:{line}: waypoint must be finite, got {','.join(r)!r}")
        out.append(vals)
    return np.array(out, dtype=float).reshape(-1, 3)


def write_trajectory_csv(path, trajectory: Trajectory, rate_hz: float = 50.0) -> int:
    """Sample ``trajectory`` at ``rate_hz`` and write :data:`TRAJECTORY_COLUMNS` rows.

    Parameters
    ----------
    path : str or Path
    trajectory : Trajectory
    rate_hz : float
        Samples per second; the final time is always included.

    Returns
    -------
    int
        Number of rows written (excluding the header).
    """
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    t, pos, vel, acc = trajectory.sample(rate_hz)
    buf = io.StringIO()
    buf.write(",".join(TRAJECTORY_COLUMNS) + "\n")
    np.savetxt(buf, np.column_stack([t, pos, vel, acc]), delimiter=",", fmt="%.9g")
    atomic_write_text(path, buf.getvalue())  # an existing file is always complete
    return int(t.size)
