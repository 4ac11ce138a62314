"""QGroundControl plan files (``.plan``, JSON) from a trajectory and its images.

The plan is a list of MAVLink mission items, as QGroundControl writes them
(``fileType`` "Plan", version 1; mission version 2):

* ``MAV_CMD_NAV_WAYPOINT`` (16) at the trajectory's start, its knots (when given),
  every image position and enough points in between that each straight leg stays
  within ``tolerance`` of the polynomial (:func:`~ipp_opt.export.path.waypoint_times`);
  altitudes relative to home (``MAV_FRAME_GLOBAL_RELATIVE_ALT``, 3), home being the
  field origin;
* ``MAV_CMD_DO_CHANGE_SPEED`` (178) after a waypoint when the next leg's speed
  (its length over the planned time) differs from the last commanded one by
  :data:`SPEED_STEP_M_S` or more, so the vehicle keeps roughly to the planned timing;
* ``MAV_CMD_IMAGE_START_CAPTURE`` (2000, one image) right after the waypoint at each
  image position;
* optionally ``MAV_CMD_NAV_TAKEOFF`` (22) first, to the start's altitude.

With a ``clearance`` (:class:`~ipp_opt.export.legs.Clearance`: the field's boundary and
zones with their margins) waypoints are added until every straight leg, and with
``acceptance_radius > 0`` every corner's cut, keeps the margins exactly
(:func:`~ipp_opt.export.legs.safe_waypoint_times`); the plan is refused (``ValueError``,
one line) when they cannot.

Command items have ``frame`` ``MAV_FRAME_MISSION`` (2), as QGroundControl writes them.

The ``geoFence`` (version 2) holds the field's boundary as an *inclusion* polygon and
each no-fly zone as an *exclusion* polygon when they are given (``boundary``,
``no_fly``): the polygons themselves, not offset by the clearance, so that the fence is
breached only where the margin is used up (the legs keep the margin inside it), each
``{"inclusion": bool, "polygon": [[lat, lon], ...], "version": 1}`` as QGroundControl's
``QGCFencePolygon`` saves it (vertices not closed, on the ground); without them (the
plain rectangle) the geofence stays empty.

**Where the plan is refused.** A plan whose waypoints or fence cross the antimeridian
(±180° longitude) is refused: PX4 tests its fence with straight lines in raw longitude
and latitude, so a fence across it would be inverted. So is a plan within
:data:`~ipp_opt.export.geodesy.POLE_MIN_DISTANCE_M` of a pole, and a fence edge whose
straight line in longitude and latitude strays more than
:data:`~ipp_opt.export.geodesy.LONLAT_LINE_TOL_M` from the field's edge
(:meth:`~ipp_opt.export.geodesy.FieldFrame.check_lonlat_lines`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt._validate import positive
from ipp_opt.export.geodesy import FieldFrame, band, unwrap_longitude
from ipp_opt.export.legs import safe_waypoint_times
from ipp_opt.export.path import waypoint_times
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = [
    "FENCE_POLYGON_VERSION",
    "FIRMWARE_TYPES",
    "IMAGE_POSITION_TOL_M",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_IMAGE_START_CAPTURE",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_MISSION",
    "MIN_SPEED_M_S",
    "SPEED_STEP_M_S",
    "geofence",
    "qgc_plan",
    "write_qgc_plan",
]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_IMAGE_START_CAPTURE = 2000
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_TYPE_QUADROTOR = 2
ALTITUDE_MODE_RELATIVE = 1  # QGroundControl's AltitudeModeRelative (frame 3)
SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param1: ground speed (multicopters)

FIRMWARE_TYPES = {"px4": 12, "ardupilot": 3, "generic": 0}
"""``--firmware`` names and their MAV_AUTOPILOT values (the plan's ``firmwareType``)."""

SPEED_STEP_M_S = 0.5
"""A speed change is commanded when a leg's speed differs from the last commanded one by
this much (m/s): finer steps would add items without changing what the vehicle does
(autopilots ramp speed at their own acceleration limits)."""

MIN_SPEED_M_S = 0.5
"""Commanded speeds are at least this (m/s): slow legs next to a hover would otherwise
ask for a crawl (some autopilots read tiny speeds as "no change")."""

SPEED_DECIMALS = 1
"""Commanded speeds are rounded to 0.1 m/s."""

IMAGE_POSITION_TOL_M = 0.01
"""An image's recorded position may differ from ``trajectory(t)`` by this much (m): it is
the same curve evaluated on a piece rather than the joined trajectory."""


FENCE_POLYGON_VERSION = 1
"""``version`` of each geofence polygon (QGroundControl's ``QGCFencePolygon``)."""

GEOFENCE_VERSION = 2
"""``version`` of the plan's ``geoFence`` object."""


def _ring(name: str, vertices) -> np.ndarray:
    """``vertices`` as a finite (P, 2) array, P >= 3, without a repeated closing vertex."""
    try:
        v = np.array(vertices, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (P, 2) numbers, got {vertices!r}") from None
    if v.ndim != 2 or v.shape[1] != 2 or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be (P, 2) finite numbers, got shape {v.shape}")
    if v.shape[0] >= 2 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    if v.shape[0] < 3:
        raise ValueError(f"{name} needs at least 3 vertices, got {v.shape[0]}")
    return v


def geofence(frame: FieldFrame, boundary=None, no_fly=()) -> dict:
    """A plan's ``geoFence`` object: ``boundary`` as an inclusion polygon, each of
    ``no_fly`` as an exclusion polygon.

    Parameters
    ----------
    frame : FieldFrame
    boundary : (P, 2) array, metres, optional
        The field's outline in the field frame (not closed; a repeated closing vertex
        is dropped); ``None``: no inclusion polygon.
    no_fly : sequence of (Q, 2) arrays, metres
        No-fly zones in the field frame.

    Returns
    -------
    dict
        ``{"circles": [], "polygons": [...], "version": 2}``; each polygon
        ``{"inclusion": bool, "polygon": [[lat, lon], ...], "version": 1}``, vertices
        in the given order, on the ground at the origin's altitude.
    """
    if not isinstance(frame, FieldFrame):
        raise ValueError(f"frame must be a FieldFrame, got {type(frame).__name__}")
    rings = [] if boundary is None else [(True, _ring("boundary", boundary))]
    zones = () if no_fly is None else no_fly
    rings += [(False, _ring(f"no_fly[{i}]", z)) for i, z in enumerate(zones)]
    polygons = []
    for (inclusion, v), name in zip(rings, _ring_names(boundary, zones), strict=True):
        frame.check_lonlat_lines(v, f"the geofence's {name}", closed=True)
        lat, lon, _ = frame.to_geodetic(np.column_stack([v, np.zeros(len(v))]))
        _check_antimeridian(np.concatenate([[frame.longitude], lon]), f"the geofence's {name}")
        polygons.append(
            {
                "inclusion": inclusion,
                "polygon": np.column_stack([lat, lon]).tolist(),
                "version": FENCE_POLYGON_VERSION,
            }
        )
    return {"circles": [], "polygons": polygons, "version": GEOFENCE_VERSION}


def _ring_names(boundary, zones) -> list[str]:
    return ([] if boundary is None else ["boundary"]) + [f"no_fly[{i}]" for i in range(len(zones))]


def _check_antimeridian(lon, what: str) -> None:
    """Refuse points (their longitudes, in order) that cross ±180° longitude."""
    k = band(unwrap_longitude(lon))
    if k.size and k.min() != k.max():
        raise ValueError(
            f"{what} crosses the antimeridian (±180° longitude), which QGroundControl plans "
            "cannot: PX4 tests its geofence in raw longitudes; export GeoJSON (cut at "
            "±180°) or the CSV instead"
        )


def _item(seq: int, command: int, frame: int, params, altitude: float | None = None) -> dict:
    item = {
        "autoContinue": True,
        "command": command,
        "doJumpId": seq,
        "frame": frame,
        "params": [None if (p is None or math.isnan(p)) else p for p in params],
        "type": "SimpleItem",
    }
    if altitude is not None:  # items with a coordinate carry QGC's altitude keys
        item["AMSLAltAboveTerrain"] = None
        item["Altitude"] = altitude
        item["AltitudeMode"] = ALTITUDE_MODE_RELATIVE
    return dict(sorted(item.items()))


def qgc_plan(
    trajectory: Trajectory,
    images,
    frame: FieldFrame,
    tolerance: float = 1.0,
    knots: bool = True,
    firmware: str = "px4",
    takeoff: bool = False,
    boundary=None,
    no_fly=(),
    clearance=None,
    acceptance_radius: float = 0.0,
) -> dict:
    """A QGroundControl plan (a JSON-ready dict) that flies ``trajectory``.

    Parameters
    ----------
    trajectory : Trajectory
        The path, field frame (x, y, z m; z up from the ground at the origin).
    images : (K, 4) array
        ``[t (s), x, y, z (m)]`` of the images to take (e.g. ``MissionResult.images``);
        each position must be ``trajectory(t)`` within :data:`IMAGE_POSITION_TOL_M`.
    frame : FieldFrame
        Where the field origin lies and how the field is turned; it is also the
        planned home position (altitudes are relative to it).
    tolerance : float, metres
        Largest distance between a straight leg and the polynomial (default 1 m).
    knots : bool
        Put waypoints at the trajectory's knots too (set False for a trajectory
        rebuilt from samples, whose knots are just the samples).
    firmware : {"px4", "ardupilot", "generic"}
        The plan's ``firmwareType``.
    takeoff : bool
        Start with a ``MAV_CMD_NAV_TAKEOFF`` to the start's altitude above the start
        (for a vehicle on the ground; ArduPilot needs it).
    boundary : (P, 2) array, metres, optional
        The field's outline (field frame): the geofence's inclusion polygon
        (:func:`geofence`). Leave it ``None`` for the plain rectangle (empty geofence).
    no_fly : sequence of (Q, 2) arrays, metres
        No-fly zones (field frame): the geofence's exclusion polygons.
    clearance : ipp_opt.export.legs.Clearance, optional
        Polygons and margins every straight leg must keep (exact check; waypoints are
        added where a chord would eat a margin); ``None``: legs are not checked.
    acceptance_radius : float, metres, >= 0
        The autopilot's acceptance radius: with ``clearance``, each corner's cut
        within it is checked too (default 0: the legs as drawn).

    Returns
    -------
    dict
        ``fileType``, ``version``, ``groundStation``, ``mission`` (``items``,
        ``plannedHomePosition`` [lat, lon, alt AMSL], ``cruiseSpeed``, ``hoverSpeed``,
        ``firmwareType``, ``vehicleType``, ``version``, ``globalPlanAltitudeMode``),
        ``geoFence`` (:func:`geofence`: empty without ``boundary`` and ``no_fly``) and
        ``rallyPoints`` (empty).
    """
    if not isinstance(trajectory, Trajectory):
        raise ValueError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if not isinstance(frame, FieldFrame):
        raise ValueError(f"frame must be a FieldFrame, got {type(frame).__name__}")
    if firmware not in FIRMWARE_TYPES:
        raise ValueError(f"firmware must be one of {', '.join(FIRMWARE_TYPES)}, got {firmware!r}")
    tol = positive("tolerance", tolerance)
    fence = geofence(frame, boundary, no_fly)
    img = np.asarray(images, dtype=float).reshape(-1, 4)
    if not np.all(np.isfinite(img)):
        raise ValueError("images must be finite")
    img = img[np.argsort(img[:, 0], kind="stable")]
    if img.size:
        gap = np.linalg.norm(trajectory(img[:, 0]) - img[:, 1:], axis=1)
        if gap.max() > IMAGE_POSITION_TOL_M:
            k = int(np.argmax(gap))
            raise ValueError(
                f"images[{k}] at t = {img[k, 0]:g} s lies {gap[k]:.3g} m from the trajectory"
            )
    times = waypoint_times(
        trajectory,
        tol,
        required=img[:, 0],
        optional=trajectory.knot_times[1:-1] if knots else (),
    )
    # waypoint_times keeps every required time exactly; those waypoints sit where the
    # pictures were taken
    t_img = np.clip(img[:, 0], 0.0, trajectory.duration)
    if clearance is not None:
        fixed = (t_img, img[:, 1:])
        times = safe_waypoint_times(trajectory, times, clearance, acceptance_radius, fixed)
    pos = trajectory(times)
    img_idx = np.searchsorted(times, t_img).astype(int)
    assert np.array_equal(times[img_idx], t_img), "image times must be waypoint times"
    pos[img_idx] = img[:, 1:]
    frame.check_poles(pos, "the plan's waypoints")
    lat, lon, alt = frame.to_geodetic(pos)
    _check_antimeridian(np.concatenate([[frame.longitude], lon]), "the plan's waypoints")
    rel = alt - frame.altitude_amsl
    legs = np.linalg.norm(np.diff(pos, axis=0), axis=1) / np.diff(times)
    shots = np.bincount(img_idx, minlength=times.size)

    items: list[dict] = []

    def add(command, item_frame, params, altitude=None):
        items.append(_item(len(items) + 1, command, item_frame, params, altitude))

    if takeoff:
        add(
            MAV_CMD_NAV_TAKEOFF,
            MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [0, 0, 0, math.nan, lat[0], lon[0], rel[0]],
            altitude=float(rel[0]),
        )
    commanded = None
    speeds = []
    n_shots = 0
    for i in range(times.size):
        add(
            MAV_CMD_NAV_WAYPOINT,
            MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [0, 0, 0, math.nan, float(lat[i]), float(lon[i]), float(rel[i])],
            altitude=float(rel[i]),
        )
        for _ in range(int(shots[i])):
            n_shots += 1
            # camera 0 (all), no interval, one image, capture sequence number from 1
            add(MAV_CMD_IMAGE_START_CAPTURE, MAV_FRAME_MISSION, [0, 0, 1, n_shots, 0, 0, 0])
        if i < legs.size:
            v = max(MIN_SPEED_M_S, round(float(legs[i]), SPEED_DECIMALS))
            if commanded is None or abs(v - commanded) >= SPEED_STEP_M_S:
                commanded = v
                speeds.append(v)
                # ground speed, no throttle change, absolute
                add(
                    MAV_CMD_DO_CHANGE_SPEED,
                    MAV_FRAME_MISSION,
                    [SPEED_TYPE_GROUND, v, -1, 0, 0, 0, 0],
                )
    cruise = max(speeds) if speeds else MIN_SPEED_M_S
    return {
        "fileType": "Plan",
        "geoFence": fence,
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": FIRMWARE_TYPES[firmware],
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": cruise,
            "items": items,
            "plannedHomePosition": [frame.latitude, frame.longitude, frame.altitude_amsl],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_qgc_plan(path, plan: dict) -> Path:
    """Write a plan from :func:`qgc_plan` as indented JSON, atomically; returns the path."""
    return atomic_write_text(path, json.dumps(plan, indent=4, allow_nan=False) + "\n")
