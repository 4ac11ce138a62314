"""Reading what an export needs from a mission folder written by ``ipp-opt mission``.

The flown path comes from ``trajectory.npz`` (:meth:`Trajectory.save`; exact, with
the polynomial's knots) when the folder has one, else from ``trajectory.csv``
(``t,x,y,z,vx,vy,vz,ax,ay,az`` samples), rebuilt as one quintic Hermite piece per
sample interval (matching position, velocity and acceleration at every sample; no
knots of the original polynomial are known then). Image positions are recomputed:
the camera fires at ``t = 0, P, 2P, ...`` up to the end of the flight and the
budget, as in :func:`ipp_opt.planning.mission.run_mission`, with the period ``P``
and the field from the scenario recorded in ``summary.json`` (``scenario``, TOML text).
A ``summary.json`` without a ``scenario`` (written before missions recorded one, when
every field was the default rectangle) means the default
:class:`~ipp_opt.scenario.Scenario`. A folder without ``summary.json`` has no record of
its field at all: :func:`read_mission` then needs the scenario passed in, and refuses
otherwise, so a polygon field is never exported without its boundary and zones. The
field's boundary is its polygon (``[field] boundary``) or the rectangle, and its no-fly
zones come with it (:func:`field_boundary`, :func:`field_zones`).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ipp_opt._validate import positive
from ipp_opt.export.legs import Clearance
from ipp_opt.trajectory.io import TRAJECTORY_COLUMNS
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = [
    "IMAGE_TIME_EPS",
    "MissionPath",
    "field_boundary",
    "field_zones",
    "image_positions",
    "read_mission",
    "trajectory_from_samples",
]

IMAGE_TIME_EPS = 1e-9
"""Seconds: an image due within this of the end is taken (``run_mission``'s TIME_EPS)."""

SAMPLE_MERGE_S = 1e-6
"""Rows of ``trajectory.csv`` closer in time than this (s) are one sample: the file's
nine significant digits cannot tell them apart (the last row, at the duration, can
fall that close to the one before)."""

INPUT_FILES = ("trajectory.npz", "trajectory.csv", "summary.json")
"""The files :func:`read_mission` may read in a mission folder."""


@dataclass(frozen=True, eq=False)
class MissionPath:
    """What an export needs from a mission.

    Attributes
    ----------
    trajectory : Trajectory
        The flown path, field frame (m, s).
    images : (K, 4) array
        ``[t (s), x, y, z (m)]`` of every image, in time order.
    boundary : (P, 2) array, metres
        The field boundary in the field frame, counter-clockwise, not closed: the
        field's polygon, or the rectangle's four corners.
    exact : bool
        True when the trajectory is the saved polynomial (``trajectory.npz``), so its
        knots are the planner's; False when rebuilt from samples.
    sources : tuple of Path
        The files read.
    zones : tuple of (Q, 2) arrays, metres
        The no-fly zones in the field frame, counter-clockwise, not closed.
    is_rectangle : bool
        True for the plain rectangle (no boundary polygon, no zones): its plan has no
        geofence, as before polygon fields existed.
    geo : FieldFrame or None
        Where the scenario's ``[geo]`` origin puts the field frame (None: not recorded).
    clearance : ipp_opt.export.legs.Clearance or None
        The field's boundary (or rectangle) and zones with their clearances
        (``field.clearance_m``, a zone's own): what every exported leg must keep.
    """

    trajectory: Trajectory
    images: np.ndarray
    boundary: np.ndarray
    exact: bool
    sources: tuple
    zones: tuple = ()
    is_rectangle: bool = True
    geo: object = None
    clearance: object = None

    @property
    def fence(self) -> np.ndarray | None:
        """The geofence's inclusion polygon: :attr:`boundary`, or None for the plain
        rectangle (whose plan carries no geofence)."""
        return None if self.is_rectangle else self.boundary


def trajectory_from_samples(t, pos, vel, acc) -> Trajectory:
    """The quintic Hermite trajectory through samples of position, velocity, acceleration.

    Parameters
    ----------
    t : (N,) array, seconds
        Increasing sample times, ``N >= 2``, starting anywhere (the result starts at 0).
    pos, vel, acc : (N, 3) arrays
        m, m/s, m/s² at those times.

    Returns
    -------
    Trajectory
        ``N - 1`` segments of degree 5; position, velocity and acceleration equal the
        samples at every sample time (continuous to second order).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    p, v, a = (np.asarray(x, dtype=float).reshape(-1, 3) for x in (pos, vel, acc))
    if t.size < 2 or not (p.shape == v.shape == a.shape == (t.size, 3)):
        raise ValueError(
            f"need N >= 2 times and (N, 3) positions, velocities, accelerations, got "
            f"{t.shape}, {p.shape}, {v.shape}, {a.shape}"
        )
    T = np.diff(t)
    if not np.all(T > 0):
        raise ValueError(f"sample times must increase, got a step of {T.min()!r} s")
    Tc = T[:, None]
    p0, p1 = p[:-1], p[1:]
    v0, v1 = v[:-1] * Tc, v[1:] * Tc
    a0, a1 = a[:-1] * Tc**2, a[1:] * Tc**2
    dp = p1 - p0
    c = np.stack(
        [
            p0,
            v0,
            a0 / 2,
            10 * dp - 6 * v0 - 4 * v1 - (3 * a0 - a1) / 2,
            -15 * dp + 8 * v0 + 7 * v1 + (3 * a0 - 2 * a1) / 2,
            6 * dp - 3 * (v0 + v1) - (a0 - a1) / 2,
        ],
        axis=1,
    )
    return Trajectory(c, T)


def image_positions(trajectory: Trajectory, period_s: float, budget_s: float = math.inf):
    """Where the camera fired: at ``t = 0, P, 2P, ...`` while ``t <= min(duration, budget)``.

    Parameters
    ----------
    trajectory : Trajectory
    period_s : float, seconds
        Camera period ``P`` (1 / frequency), positive.
    budget_s : float, seconds
        Mission budget (images stop there even if the path went on).

    Returns
    -------
    (K, 4) array
        ``[t (s), x, y, z (m)]``, the positions being ``trajectory(t)``.
    """
    period = positive("period_s", period_s)
    end = min(trajectory.duration, float(budget_s)) + IMAGE_TIME_EPS
    k = np.arange(int(math.floor(end / period)) + 1)
    t = k * period
    t = t[t <= end]
    return np.column_stack([t, trajectory(t)])


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _read_csv(path: Path) -> Trajectory:
    with path.open(newline="") as fh:
        header = next(csv.reader(fh), None)
    if header is None or tuple(h.strip() for h in header) != TRAJECTORY_COLUMNS:
        raise ValueError(
            f"{path}: header must be {','.join(TRAJECTORY_COLUMNS)!r}, got "
            f"{','.join(header or [])!r}"
        )
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: malformed row ({exc})") from None
    if data.shape[0] < 2 or data.shape[1] != len(TRAJECTORY_COLUMNS):
        raise ValueError(f"{path}: need at least 2 rows of {len(TRAJECTORY_COLUMNS)} numbers")
    if not np.all(np.isfinite(data)):
        raise ValueError(f"{path}: values must be finite")
    # keep the later of rows closer than SAMPLE_MERGE_S (the duration row is exact)
    keep = np.append(np.diff(data[:, 0]) > SAMPLE_MERGE_S, True)
    data = data[keep]
    if data.shape[0] < 2 or data[0, 0] != 0.0 or np.any(np.diff(data[:, 0]) <= 0):
        raise ValueError(f"{path}: times must start at 0 and increase")
    try:
        return trajectory_from_samples(data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def _scenario(summary: dict | None, path: Path, given, folder: Path):
    """The mission's Scenario: the one recorded in ``summary.json`` (TOML text under
    ``scenario``), which ``given`` must then equal; else ``given``; else, for a
    ``summary.json`` without a record, the default one. Without ``summary.json`` and
    without ``given`` the field is unknown: ``ValueError``."""
    from ipp_opt.scenario import Scenario

    if given is not None and not isinstance(given, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(given).__name__}")
    if summary is None:
        if given is None:
            raise ValueError(
                f"MISSION_DIR {str(folder)!r} has no summary.json, so its field (boundary, "
                "no-fly zones) and camera are unknown; give the mission's scenario "
                "(--scenario FILE) rather than export without its geofence"
            )
        return given
    if "scenario" not in summary:
        return Scenario() if given is None else given
    from ipp_opt.experiments.results import scenario_of
    from ipp_opt.scenario_io import same

    try:
        recorded = scenario_of(summary)
    except ValueError as exc:
        raise ValueError(f"{path}: its scenario record: {exc}") from None
    if given is not None and not same(recorded, given):
        raise ValueError(
            f"the scenario given (--scenario) differs from the one recorded in {path}; "
            "leave it out to use the record"
        )
    return recorded


def field_boundary(field) -> np.ndarray:
    """(P, 2) counter-clockwise vertices (m) of the field's outline, not closed: its
    boundary polygon when it has one (``FieldSpec.boundary``, as stored in
    ``FieldSpec.region``), else the four corners of ``[0, size_x] x [0, size_y]``."""
    if getattr(field, "boundary", None) is not None:
        return np.array(field.region.vertices, dtype=float)
    sx, sy = field.size_x, field.size_y
    return np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]])


def field_zones(field) -> tuple:
    """The field's no-fly zones: a tuple of (Q, 2) counter-clockwise vertex arrays (m),
    not closed (empty for a field without zones)."""
    return tuple(np.array(z.vertices, dtype=float) for z in getattr(field, "zones", ()))


def read_mission(folder, camera_period_s: float | None = None, scenario=None) -> MissionPath:
    """Read the flown path, image positions, field boundary and no-fly zones of a mission
    folder.

    Parameters
    ----------
    folder : str or Path
        A folder written by ``ipp-opt mission``: ``trajectory.npz`` or
        ``trajectory.csv``, and ``summary.json`` (without it, ``scenario`` is required
        and no budget is assumed).
    camera_period_s : float, optional
        Seconds between images; overrides the scenario's.
    scenario : Scenario, optional
        The mission's scenario: required when the folder has no ``summary.json``; when
        ``summary.json`` records one, it must be the same.

    Returns
    -------
    MissionPath

    Raises
    ------
    ValueError
        Not a folder, no trajectory file, a malformed file (the message names it), an
        image count that disagrees with ``summary.json``'s ``images``, no
        ``summary.json`` and no ``scenario``, or a ``scenario`` that differs from the
        recorded one.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"MISSION_DIR {str(folder)!r} is not a folder")
    sources = []
    summary_path = folder / "summary.json"
    record = None
    if summary_path.is_file():
        record = _read_json(summary_path)
        sources.append(summary_path)
    summary: dict = {} if record is None else record
    npz, csv_path = folder / "trajectory.npz", folder / "trajectory.csv"
    if npz.is_file():
        trajectory, exact = Trajectory.load(npz), True
        sources.append(npz)
    elif csv_path.is_file():
        trajectory, exact = _read_csv(csv_path), False
        sources.append(csv_path)
    else:
        raise ValueError(f"MISSION_DIR {str(folder)!r} has no trajectory.npz or trajectory.csv")
    scenario = _scenario(record, summary_path, scenario, folder)
    field = scenario.field
    period, boundary = scenario.camera.period_s, field_boundary(field)
    if camera_period_s is not None:
        period = positive("camera period", camera_period_s)
    budget = summary.get("budget_s", math.inf)
    try:
        budget = float(budget)
    except (TypeError, ValueError):
        raise ValueError(f"{summary_path}: budget_s must be a number, got {budget!r}") from None
    images = image_positions(trajectory, period, budget)
    expected = summary.get("images")
    if isinstance(expected, int) and expected != len(images):
        raise ValueError(
            f"{summary_path} records {expected} images but a camera period of {period:g} s "
            f"over {trajectory.duration:g} s gives {len(images)}; give the period explicitly "
            "(--camera-period)"
        )
    return MissionPath(
        trajectory,
        images,
        boundary,
        exact,
        tuple(sources),
        zones=field_zones(field),
        is_rectangle=bool(field.is_rectangle),
        geo=scenario.geo,
        clearance=Clearance.of_field(field),
    )
