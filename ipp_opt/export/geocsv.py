"""A trajectory sampled in geodetic coordinates, as CSV.

Columns (:data:`GEO_CSV_COLUMNS`): time (s), latitude and longitude (degrees, WGS 84;
longitude in [-180, 180], so a path across the antimeridian jumps from 180 to -180
between rows), altitude above home (the origin) and above mean sea level (m), velocity
north, east and down (m/s, each sample's own north, east and down), speed (m/s) and yaw
(degrees **clockwise from true north** at the sample, in [0, 360)). Samples within
:data:`~ipp_opt.export.geodesy.POLE_MIN_DISTANCE_M` of a pole are refused. Yaw is the
direction of horizontal travel, or a fixed value; where the vehicle barely moves
horizontally (below :data:`YAW_MIN_SPEED_M_S`) the yaw of the nearest moving sample
before it is kept (after it, at the start; 0 if the vehicle never moves horizontally).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt._validate import finite, positive
from ipp_opt.export.geodesy import FieldFrame, compass_bearing
from ipp_opt.trajectory.io import MAX_TRAJECTORY_ROWS, trajectory_rows
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = ["GEO_CSV_COLUMNS", "YAW_MIN_SPEED_M_S", "geo_csv", "write_geo_csv"]

GEO_CSV_COLUMNS = (
    "t",
    "latitude_deg",
    "longitude_deg",
    "altitude_rel_m",
    "altitude_amsl_m",
    "v_north_m_s",
    "v_east_m_s",
    "v_down_m_s",
    "speed_m_s",
    "yaw_deg",
)
"""Header of a geodetic CSV file."""

YAW_MIN_SPEED_M_S = 0.05
"""Below this horizontal speed (m/s) the direction of travel is noise (a hover or a
vertical move) and the previous yaw is held."""


def _travel_yaw(v_north: np.ndarray, v_east: np.ndarray) -> np.ndarray:
    """(N,) yaw along horizontal travel, held through slow samples (see module docs)."""
    moving = np.hypot(v_north, v_east) >= YAW_MIN_SPEED_M_S
    yaw = compass_bearing(v_north, v_east)
    if not np.any(moving):
        return np.zeros_like(yaw)
    idx = np.where(moving, np.arange(yaw.size), -1)
    idx = np.maximum.accumulate(idx)  # last moving sample at or before each one
    idx[idx < 0] = int(np.argmax(moving))  # before the first: the first moving one
    return yaw[idx]


def geo_csv(
    trajectory: Trajectory, frame: FieldFrame, rate_hz: float = 10.0, yaw_deg: float | None = None
) -> tuple[tuple[str, ...], np.ndarray]:
    """Sample ``trajectory`` in geodetic coordinates.

    Parameters
    ----------
    trajectory : Trajectory
        Field frame (m, s).
    frame : FieldFrame
    rate_hz : float
        Samples per second (the final time is always included); at most
        :data:`~ipp_opt.trajectory.io.MAX_TRAJECTORY_ROWS` rows, as for
        ``trajectory.csv``.
    yaw_deg : float, optional
        Fixed yaw, degrees clockwise from true north; default: along the direction
        of travel.

    Returns
    -------
    columns : tuple of str
        :data:`GEO_CSV_COLUMNS`.
    table : (N, 10) array
        One row per sample, in those columns' units.
    """
    rate = positive("rate_hz", rate_hz)
    rows = trajectory_rows(trajectory.duration, rate)
    if rows > MAX_TRAJECTORY_ROWS:
        raise ValueError(
            f"rate_hz={rate_hz!r} Hz x {trajectory.duration:g} s = {rows:.3g} rows, more than "
            f"the limit {MAX_TRAJECTORY_ROWS:,}; lower the rate"
        )
    t, pos, vel, _ = trajectory.sample(rate)
    frame.check_poles(pos, "the path")
    lat, lon, alt = frame.to_geodetic(pos)
    ned = frame.velocity_ned(vel, lat, lon)
    speed = np.linalg.norm(vel, axis=1)
    if yaw_deg is None:
        yaw = _travel_yaw(ned[:, 0], ned[:, 1])
    else:
        y = finite("yaw_deg", yaw_deg) % 360.0
        yaw = np.full(t.size, 0.0 if y >= 360.0 else y)
    table = np.column_stack([t, lat, lon, alt - frame.altitude_amsl, alt, ned, speed, yaw])
    table += 0.0  # no "-0" in the file
    return GEO_CSV_COLUMNS, table


def write_geo_csv(path, columns, table: np.ndarray) -> Path:
    """Write :func:`geo_csv`'s result atomically (latitude and longitude to 1e-10°,
    about 0.01 mm; the rest to nine significant digits); returns the path."""
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    fmt = ["%.9g", "%.10f", "%.10f"] + ["%.9g"] * (len(columns) - 3)
    np.savetxt(buf, table, delimiter=",", fmt=fmt)
    return atomic_write_text(path, buf.getvalue())
