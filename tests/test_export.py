"""``ipp-opt export`` and ``ipp_opt.export``: QGroundControl plans, GeoJSON, geodetic CSV.

Coordinates are checked against an independent inverse: pymap3d's ``geodetic2enu`` and
the heading rotation written out here, not :meth:`FieldFrame.from_geodetic`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pymap3d
import pytest

from ipp_opt.cli import main
from ipp_opt.export import (
    FieldFrame,
    geo_csv,
    geojson,
    image_positions,
    qgc_plan,
    read_mission,
    waypoint_times,
    write_geo_csv,
)
from ipp_opt.export.mission import trajectory_from_samples
from ipp_opt.export.path import CHORD_SAMPLE_DT
from ipp_opt.export.qgc import MIN_SPEED_M_S, SPEED_STEP_M_S
from ipp_opt.trajectory import ClosedFormMinSnap, Trajectory, write_trajectory_csv

ROUND_TRIP_TOL_M = 0.1  # the bound on export -> inverse conversion -> field frame
# the checker samples 10x denser than the exporter; between the exporter's samples the
# deviation can grow by at most |a| (dt/2)^2 / 2 ~ 2e-5 m at 1.5 m/s^2, so 1 mm is ample
CHORD_CHECK_SLACK_M = 1e-3
CHECK_DENSITY = 10
HERMITE_TOL_M = 1e-6  # quintic Hermite through 50 Hz samples vs the original polynomial

ZURICH = FieldFrame(47.397742, 8.545594, 488.0, heading_deg=30.0)
QGC_TOP_KEYS = {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
QGC_MISSION_KEYS = {
    "items",
    "plannedHomePosition",
    "cruiseSpeed",
    "hoverSpeed",
    "firmwareType",
    "vehicleType",
    "version",
}
QGC_ITEM_KEYS = {"autoContinue", "command", "doJumpId", "frame", "params", "type"}
QGC_ALT_KEYS = {"AMSLAltAboveTerrain", "Altitude", "AltitudeMode"}


def curvy_trajectory() -> Trajectory:
    """A minimum-snap path over the default field with sharp turns (needs refinement)."""
    wps = np.array(
        [[25.0, 25, 45], [8, 8, 20], [42, 10, 12], [44, 42, 18], [6, 44, 9], [25, 26, 15]]
    )
    return ClosedFormMinSnap().solve(wps, np.array([14.0, 14, 14, 14, 12])).trajectory


def field_trajectory() -> Trajectory:
    """:func:`curvy_trajectory` drawn in towards the centre: it keeps the default 1 m
    clearance (x 12.2..46.2, y 11.9..41.3), so mission folders with it export."""
    wps = np.array(
        [[25.0, 25, 45], [8, 8, 20], [42, 10, 12], [44, 42, 18], [6, 44, 9], [25, 26, 15]]
    )
    wps[:, :2] = 25 + (wps[:, :2] - 25) * 0.55
    return ClosedFormMinSnap().solve(wps, np.array([14.0, 14, 14, 14, 12])).trajectory


def to_field(frame: FieldFrame, lat, lon, alt) -> np.ndarray:
    """Independent inverse: pymap3d's geodetic2enu, then the heading rotation undone."""
    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat), np.asarray(lon), np.asarray(alt),
        frame.latitude, frame.longitude, frame.altitude_amsl,
    )  # fmt: skip
    th = math.radians(frame.heading_deg)
    # field y points at bearing th, x at th + 90 deg: (e, n) = x (cos, -sin) + y (sin, cos)
    x = np.cos(th) * e - np.sin(th) * n
    y = np.sin(th) * e + np.cos(th) * n
    return np.column_stack([x, y, u])


def waypoints_of(plan: dict, frame: FieldFrame) -> np.ndarray:
    wps = [it for it in plan["mission"]["items"] if it["command"] == 16]
    lat, lon, rel = (np.array([w["params"][k] for w in wps]) for k in (4, 5, 6))
    return to_field(frame, lat, lon, frame.altitude_amsl + rel)


def nearest(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(T,) distance of each target to the nearest point."""
    d = np.linalg.norm(targets[:, None, :] - points[None, :, :], axis=2)
    return d.min(axis=1)


def seg_dist(p, a, b):
    d = b - a
    s = np.clip((p - a) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


# ---------------------------------------------------------------------- geodesy


def test_heading_turns_the_field_clockwise_from_north():
    east = FieldFrame(10.0, 20.0, 0.0, heading_deg=90.0)
    lat, lon, _ = east.to_geodetic([[0.0, 100.0, 0.0], [100.0, 0.0, 0.0]])
    e, n, _ = pymap3d.geodetic2enu(lat, lon, np.zeros(2), 10.0, 20.0, 0.0)
    np.testing.assert_allclose([e[0], n[0]], [100.0, 0.0], atol=1e-6)  # +y -> east
    np.testing.assert_allclose([e[1], n[1]], [0.0, -100.0], atol=1e-6)  # +x -> south
    north = FieldFrame(10.0, 20.0, 0.0)
    lat, lon, _ = north.to_geodetic([[100.0, 0.0, 0.0]])
    assert lon[0] > 20.0 and lat[0] == pytest.approx(10.0, abs=1e-6)  # +x -> east


@pytest.mark.parametrize(
    "text, match",
    [
        ("47.3", "LAT,LON"),
        ("1,2,3,4", "LAT,LON"),
        ("a,b", "numbers"),
        ("91,8", "latitude"),
        ("47,181", "longitude"),
        ("nan,8", "latitude"),
        ("47,8,inf", "altitude_amsl"),
    ],
)
def test_origin_parsing_names_the_option(text, match):
    with pytest.raises(ValueError, match=match) as info:
        FieldFrame.parse(text)
    assert "--origin" in str(info.value)


def test_field_frame_round_trip_and_altitudes():
    pts = np.array([[0.0, 0, 0], [50, 0, 10], [50, 50, 45], [12.3, 40.1, 1.0]])
    lat, lon, alt = ZURICH.to_geodetic(pts)
    np.testing.assert_allclose(to_field(ZURICH, lat, lon, alt), pts, atol=1e-6)
    np.testing.assert_allclose(ZURICH.from_geodetic(lat, lon, alt), pts, atol=1e-6)
    # altitudes are the origin's plus the height (Earth curvature: < 1 mm over the field)
    np.testing.assert_allclose(alt - ZURICH.altitude_amsl, pts[:, 2], atol=1e-3)


# ---------------------------------------------------------------------- QGroundControl


@pytest.fixture(scope="module")
def traj():
    return curvy_trajectory()


@pytest.fixture(scope="module")
def ftraj():
    return field_trajectory()


@pytest.fixture(scope="module")
def images(traj):
    return image_positions(traj, 5.0)


@pytest.fixture(scope="module")
def plan(traj, images):
    return qgc_plan(traj, images, ZURICH, tolerance=1.0)


def test_plan_has_every_key_qgroundcontrol_requires(plan):
    text = json.dumps(plan, allow_nan=False)  # NaN is written as null, as QGC does
    plan = json.loads(text)
    assert QGC_TOP_KEYS <= set(plan)
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert isinstance(plan["groundStation"], str)
    m = plan["mission"]
    assert QGC_MISSION_KEYS <= set(m)
    assert m["version"] == 2 and m["vehicleType"] == 2 and m["firmwareType"] == 12
    assert m["plannedHomePosition"] == [ZURICH.latitude, ZURICH.longitude, ZURICH.altitude_amsl]
    assert m["cruiseSpeed"] > 0 and m["hoverSpeed"] > 0
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan["rallyPoints"] == {"points": [], "version": 2}
    items = m["items"]
    assert items, "a plan needs at least one item"
    for seq, it in enumerate(items, start=1):
        assert QGC_ITEM_KEYS <= set(it)
        assert it["type"] == "SimpleItem" and it["autoContinue"] is True
        assert it["doJumpId"] == seq
        assert len(it["params"]) == 7
        assert it["command"] in (16, 178, 2000)
        if it["command"] == 16:
            assert it["frame"] == 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
            assert QGC_ALT_KEYS <= set(it)
            assert it["AltitudeMode"] == 1 and it["AMSLAltAboveTerrain"] is None
            assert it["Altitude"] == it["params"][6]
            assert -90 < it["params"][4] < 90 and -180 <= it["params"][5] <= 180
        else:
            assert it["frame"] == 2  # MAV_FRAME_MISSION
    commands = [it["command"] for it in items]
    assert commands[0] == 16
    assert {16, 178, 2000} <= set(commands)


def test_an_image_trigger_follows_a_waypoint_at_every_image(plan, images):
    items = plan["mission"]["items"]
    shots = [i for i, it in enumerate(items) if it["command"] == 2000]
    assert len(shots) == len(images)
    wps = waypoints_of(plan, ZURICH)
    wp_index = np.cumsum([it["command"] == 16 for it in items]) - 1
    for k, i in enumerate(shots):
        # the item before is the waypoint (or an earlier trigger at the same waypoint)
        assert items[i - 1]["command"] in (16, 2000)
        assert items[i]["params"][:4] == [0, 0, 1, k + 1]
        got = wps[wp_index[i]]
        assert np.linalg.norm(got - images[k, 1:]) <= ROUND_TRIP_TOL_M


def test_coordinates_round_trip_to_the_knots_and_images(plan, traj, images):
    wps = waypoints_of(plan, ZURICH)
    assert nearest(wps, traj.waypoints).max() <= ROUND_TRIP_TOL_M
    assert nearest(wps, images[:, 1:]).max() <= ROUND_TRIP_TOL_M
    np.testing.assert_allclose(wps[0], traj(0.0), atol=ROUND_TRIP_TOL_M)
    np.testing.assert_allclose(wps[-1], traj(traj.duration), atol=ROUND_TRIP_TOL_M)


@pytest.mark.parametrize("tolerance", [1.0, 0.25])
def test_every_leg_stays_within_the_tolerance_of_the_polynomial(traj, images, tolerance):
    times = waypoint_times(traj, tolerance, required=images[:, 0], optional=traj.knot_times)
    assert times[0] == 0.0 and times[-1] == traj.duration and np.all(np.diff(times) > 0)
    assert set(images[:, 0]) <= set(times) and set(traj.knot_times) <= set(times)
    worst = 0.0
    for a, b in zip(times[:-1], times[1:], strict=True):
        n = CHECK_DENSITY * max(33, math.ceil((b - a) / CHORD_SAMPLE_DT))
        p = traj(np.linspace(a, b, n))
        worst = max(worst, float(seg_dist(p, p[0], p[-1]).max()))
    assert worst <= tolerance + CHORD_CHECK_SLACK_M
    # the refinement was needed: knots and images alone are too coarse
    coarse = np.unique(np.concatenate([traj.knot_times, images[:, 0]]))
    assert len(times) > len(coarse)
    # and it is not wasteful: no leg could be merged with the next within the tolerance
    assert worst > tolerance / 4


def test_the_plan_file_path_stays_within_the_tolerance_both_ways(plan, traj):
    """File-level check (no times needed): the polyline of the plan's waypoints and the
    densely sampled polynomial are within the tolerance of each other (Hausdorff)."""
    wps = waypoints_of(plan, ZURICH)
    curve = traj(np.linspace(0, traj.duration, 20_001))
    to_poly = np.min(
        [seg_dist(curve, a, b) for a, b in zip(wps[:-1], wps[1:], strict=True)], axis=0
    )
    assert to_poly.max() <= 1.0 + CHORD_CHECK_SLACK_M
    chord_pts = np.concatenate(
        [
            a + np.linspace(0, 1, 50)[:, None] * (b - a)
            for a, b in zip(wps[:-1], wps[1:], strict=True)
        ]
    )
    step = np.linalg.norm(np.diff(curve, axis=0), axis=1).max()
    assert nearest(curve, chord_pts).max() <= 1.0 + step


def test_speed_changes_are_meaningful_and_match_the_legs(plan, traj):
    items = plan["mission"]["items"]
    speeds = [it["params"][1] for it in items if it["command"] == 178]
    assert len(speeds) >= 2
    assert all(
        it["params"][0] == 1 and it["params"][2] == -1 for it in items if it["command"] == 178
    )
    assert min(speeds) >= MIN_SPEED_M_S
    assert np.all(np.abs(np.diff(speeds)) >= SPEED_STEP_M_S - 1e-9)
    # commanded speeds are those planned: none above the trajectory's peak speed
    assert max(speeds) <= traj.peak_speed()[0] + 0.05
    assert plan["mission"]["cruiseSpeed"] == max(speeds)
    # the first speed is set before the first leg is flown (right after waypoint 1)
    first_178 = next(i for i, it in enumerate(items) if it["command"] == 178)
    assert all(it["command"] != 16 for it in items[1:first_178])


def test_options_takeoff_firmware_and_no_knots(traj, images):
    plan = qgc_plan(traj, images, ZURICH, tolerance=1000.0, knots=False, firmware="ardupilot",
                    takeoff=True)  # fmt: skip
    items = plan["mission"]["items"]
    assert items[0]["command"] == 22 and items[0]["frame"] == 3
    assert plan["mission"]["firmwareType"] == 3
    # a huge tolerance leaves only the start, the images and the end
    n_wp = sum(it["command"] == 16 for it in items)
    assert n_wp == len(np.unique(np.concatenate([[0, traj.duration], images[:, 0]])))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(tolerance=0.0), "tolerance"),
        (dict(tolerance=0.001), "tolerance"),
        (dict(firmware="betaflight"), "firmware"),
    ],
)
def test_qgc_plan_rejects_bad_settings(traj, images, kwargs, match):
    with pytest.raises(ValueError, match=match):
        qgc_plan(traj, images, ZURICH, **kwargs)


def test_images_off_the_trajectory_are_rejected(traj, images):
    bad = images.copy()
    bad[2, 1] += 1.0
    with pytest.raises(ValueError, match=r"images\[2\]"):
        qgc_plan(traj, bad, ZURICH)


# ---------------------------------------------------------------------- GeoJSON


@pytest.mark.parametrize(
    "frame",
    [
        FieldFrame(60.0, -150.0, 30.0),  # Alaska: lat and lon far apart, lon negative
        FieldFrame(-33.9, 151.2, 5.0, heading_deg=-45.0),  # Sydney: lat negative
    ],
)
def test_geojson_is_valid_rfc7946_with_longitude_first(traj, images, frame):
    boundary = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0], [0.0, 50.0]])
    doc = json.loads(json.dumps(geojson(traj, images, frame, boundary), allow_nan=False))
    assert doc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("path") == 1 and kinds.count("field") == 1
    assert kinds.count("image") == len(images)
    for f in doc["features"]:
        assert f["type"] == "Feature" and isinstance(f["properties"], dict)
    path = doc["features"][kinds.index("path")]["geometry"]
    assert path["type"] == "LineString" and len(path["coordinates"]) >= 2
    coords = np.array(path["coordinates"])
    assert coords.shape[1] == 3
    # longitude first: the origin's lon and lat differ by > 90 degrees, a swap is caught
    np.testing.assert_allclose(coords[:, 0], frame.longitude, atol=0.01)
    np.testing.assert_allclose(coords[:, 1], frame.latitude, atol=0.01)
    back = to_field(frame, coords[:, 1], coords[:, 0], coords[:, 2])
    assert nearest(back, traj.waypoints).max() <= ROUND_TRIP_TOL_M
    points = [f for f in doc["features"] if f["properties"]["kind"] == "image"]
    for k, f in enumerate(points):
        assert f["geometry"]["type"] == "Point"
        lon, lat, alt = f["geometry"]["coordinates"]
        got = to_field(frame, [lat], [lon], [alt])[0]
        assert np.linalg.norm(got - images[k, 1:]) <= ROUND_TRIP_TOL_M
        assert f["properties"]["time_s"] == pytest.approx(images[k, 0])
        assert f["properties"]["altitude_m"] == pytest.approx(images[k, 3], abs=1e-3)
    poly = doc["features"][kinds.index("field")]["geometry"]
    assert poly["type"] == "Polygon" and len(poly["coordinates"]) == 1
    ring = np.array(poly["coordinates"][0])
    assert ring.shape == (5, 2) and np.array_equal(ring[0], ring[-1])  # closed
    x, y = ring[:-1, 0], ring[:-1, 1]
    area = np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) / 2
    assert area > 0  # counter-clockwise in (lon, lat): the right-hand rule
    corners = to_field(frame, ring[:-1, 1], ring[:-1, 0], np.full(4, frame.altitude_amsl))
    assert nearest(corners[:, :2], boundary).max() <= ROUND_TRIP_TOL_M


def test_geojson_reorients_a_clockwise_boundary(traj, images):
    cw = np.array([[0.0, 0.0], [0.0, 50.0], [50.0, 50.0], [50.0, 0.0], [0.0, 0.0]])
    doc = geojson(traj, images, FieldFrame(10.0, 10.0), cw)
    ring = np.array(doc["features"][-1]["geometry"]["coordinates"][0])
    x, y = ring[:-1, 0], ring[:-1, 1]
    assert ring.shape == (5, 2) and np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


# ---------------------------------------------------------------------- CSV


def straight_line(direction) -> Trajectory:
    """Rest to rest along ``direction`` (field frame), 10 m in 10 s, at 20 m altitude."""
    d = np.asarray(direction, float)
    c = np.zeros((1, 6, 3))
    c[0, 0] = [25.0, 25.0, 20.0]
    # 10 τ^3 - 15 τ^4 + 6 τ^5: a smooth 0 -> 1 step
    c[0, 3], c[0, 4], c[0, 5] = 100 * d / 10, -150 * d / 10, 60 * d / 10
    return Trajectory(c, [10.0])


@pytest.mark.parametrize(
    "heading, direction, yaw",
    [(0.0, [1, 0, 0], 90.0), (0.0, [0, 1, 0], 0.0), (90.0, [1, 0, 0], 180.0),
     (30.0, [0, -1, 0], 210.0)],
)  # fmt: skip
def test_csv_yaw_is_clockwise_from_north_along_travel(heading, direction, yaw):
    frame = FieldFrame(47.0, 8.0, 400.0, heading_deg=heading)
    cols, table = geo_csv(straight_line(direction), frame, rate_hz=5.0)
    y = table[:, cols.index("yaw_deg")]
    # each sample's north is the origin's turned by the meridians' convergence,
    # about d tan(latitude) / R: 0.0003 degrees 35 m from the origin at 47 degrees
    convergence_deg = math.degrees(40.0 * math.tan(math.radians(47.0)) / 6.371e6)
    np.testing.assert_allclose(y, yaw, atol=convergence_deg)
    # velocity north/east/down against the rotation written out here
    i = table.shape[0] // 2
    th = math.radians(heading)
    v = straight_line(direction)(table[i, 0], 1)
    east = v[0] * math.cos(th) + v[1] * math.sin(th)
    north = -v[0] * math.sin(th) + v[1] * math.cos(th)
    got = table[i, [cols.index(c) for c in ("v_north_m_s", "v_east_m_s", "v_down_m_s")]]
    speed = np.linalg.norm(v)
    np.testing.assert_allclose(
        got, [north, east, -v[2]], atol=speed * math.radians(convergence_deg)
    )
    assert table[i, cols.index("speed_m_s")] == pytest.approx(speed)


def local_bearings(table, cols) -> np.ndarray:
    """Independent yaw: the bearing of the step from sample i-1 to i+1, in the ENU frame
    of sample i (pymap3d's geodetic2enu at that sample)."""
    lat, lon, alt = (table[:, cols.index(c)] for c in ("latitude_deg", "longitude_deg",
                                                        "altitude_amsl_m"))  # fmt: skip
    e, n, _ = pymap3d.geodetic2enu(lat[2:], lon[2:], alt[2:], lat[1:-1], lon[1:-1], alt[1:-1])
    e0, n0, _ = pymap3d.geodetic2enu(lat[:-2], lon[:-2], alt[:-2], lat[1:-1], lon[1:-1],
                                     alt[1:-1])  # fmt: skip
    return np.degrees(np.arctan2(e - e0, n - n0)) % 360.0


@pytest.mark.parametrize("latitude", [47.0, 89.98, -89.98])
def test_csv_yaw_and_velocity_are_each_samples_own(latitude):
    # 2 km from a pole the origin's north and a sample's 35 m away differ by about a
    # degree: the CSV gives each sample's own (the bearing of travel there)
    frame = FieldFrame(latitude, 8.0, 0.0, heading_deg=20.0)
    cols, table = geo_csv(straight_line([1, 1, 0]), frame, rate_hz=5.0)
    moving = table[:, cols.index("speed_m_s")] > 0.1
    want = local_bearings(table, cols)
    got = table[1:-1, cols.index("yaw_deg")]
    diff = (got - want + 180.0) % 360.0 - 180.0
    assert np.abs(diff[moving[1:-1]]).max() < 1e-3
    ned = table[:, [cols.index("v_north_m_s"), cols.index("v_east_m_s")]]
    from_ned = np.degrees(np.arctan2(ned[:, 1], ned[:, 0])) % 360.0
    np.testing.assert_allclose(from_ned[moving], table[moving, cols.index("yaw_deg")], atol=1e-9)


def test_csv_fixed_yaw_columns_and_round_trip(tmp_path, traj):
    cols, table = geo_csv(traj, ZURICH, rate_hz=2.0, yaw_deg=-90.0)
    np.testing.assert_array_equal(table[:, cols.index("yaw_deg")], 270.0)
    path = write_geo_csv(tmp_path / "g.csv", cols, table)
    with open(path) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(cols)
    data = np.array(rows[1:], dtype=float)
    t = data[:, 0]
    back = to_field(ZURICH, data[:, 1], data[:, 2], data[:, 4])
    assert np.abs(back - traj(t)).max() <= ROUND_TRIP_TOL_M / 10
    np.testing.assert_allclose(data[:, 4] - data[:, 3], ZURICH.altitude_amsl, atol=1e-5)


# ---------------------------------------------------------------------- mission folders


def test_images_match_the_mission_that_took_them():
    import formulations
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.scenario import Scenario

    scenario = dataclasses.replace(Scenario(), budget_s=20.0)
    result = run_mission(scenario, formulations.get("information-none"), seed=1)
    got = image_positions(result.trajectory, scenario.camera.period_s, scenario.budget_s)
    assert got.shape == result.images.shape
    np.testing.assert_allclose(got, result.images, atol=1e-6)


def test_trajectory_rebuilt_from_samples_matches_the_polynomial(traj):
    t, p, v, a = traj.sample(50.0)
    rebuilt = trajectory_from_samples(t, p, v, a)
    for order, x in enumerate((p, v, a)):
        np.testing.assert_allclose(rebuilt(t, order), x, atol=1e-9)
    dense = np.linspace(0, traj.duration, 7919)
    assert np.abs(rebuilt(dense) - traj(dense)).max() <= HERMITE_TOL_M


def make_mission(folder, traj, npz=False, images=None, budget=None):
    folder.mkdir()
    write_trajectory_csv(folder / "trajectory.csv", traj, 50.0)
    if npz:
        traj.save(folder / "trajectory.npz")
    n = len(image_positions(traj, 5.0)) if images is None else images
    summary = {"formulation": "test", "seed": 0, "budget_s": budget or traj.duration, "images": n}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@pytest.mark.parametrize("npz", [False, True])
def test_read_mission_prefers_the_exact_npz(tmp_path, traj, npz):
    m = read_mission(make_mission(tmp_path / "m", traj, npz=npz))
    assert m.exact is npz
    assert m.sources[-1].name == ("trajectory.npz" if npz else "trajectory.csv")
    np.testing.assert_allclose(m.images, image_positions(traj, 5.0), atol=1e-6)
    np.testing.assert_array_equal(m.boundary, [[0, 0], [50, 0], [50, 50], [0, 50]])
    if npz:
        assert np.array_equal(m.trajectory.coeffs, traj.coeffs)


def test_read_mission_checks_the_image_count(tmp_path, traj):
    folder = make_mission(tmp_path / "m", traj, images=3)
    with pytest.raises(ValueError, match="camera-period"):
        read_mission(folder)
    assert len(read_mission(folder, camera_period_s=traj.duration / 2.5).images) == 3


@pytest.mark.parametrize(
    "fmt, suffix", [("qgc", ".plan"), ("geojson", ".geojson"), ("csv", ".csv")]
)
def test_export_cli_writes_each_format(tmp_path, capsys, ftraj, fmt, suffix):
    folder = make_mission(tmp_path / "m", ftraj, npz=True)
    out = tmp_path / "out" / f"mission{suffix}"
    code = main(["export", str(folder), "--format", fmt, "--origin", "47.397742,8.545594,488",
                 "--heading", "30", "--out", str(out)])  # fmt: skip
    assert code == 0
    assert f"wrote {out}" in capsys.readouterr().out
    text = out.read_text()
    if fmt == "qgc":
        plan = json.loads(text)
        assert plan["fileType"] == "Plan"
        wps = waypoints_of(plan, ZURICH)
        assert nearest(wps, ftraj.waypoints).max() <= ROUND_TRIP_TOL_M
    elif fmt == "geojson":
        assert json.loads(text)["type"] == "FeatureCollection"
    else:
        assert text.splitlines()[0].startswith("t,latitude_deg,longitude_deg")
    assert not list(out.parent.glob(".*.tmp"))


def test_export_cli_from_the_csv_only(tmp_path, capsys, ftraj):
    folder = make_mission(tmp_path / "m", ftraj)
    out = tmp_path / "m.plan"
    assert main(["export", str(folder), "--origin", "47.397742,8.545594,488", "--heading",
                 "30", "--out", str(out)]) == 0  # fmt: skip
    plan = json.loads(out.read_text())
    assert sum(it["command"] == 2000 for it in plan["mission"]["items"]) == len(
        image_positions(ftraj, 5.0)
    )
    wps = waypoints_of(plan, ZURICH)
    assert nearest(wps, image_positions(ftraj, 5.0)[:, 1:]).max() <= ROUND_TRIP_TOL_M


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--origin", "47.3"], "--origin"),
        (["--origin", "north,east"], "--origin"),
        (["--origin", "95,8"], "latitude"),
        (["--origin", "47,8", "--format", "kml"], "--format"),
        (["--origin", "47,8", "--tolerance", "-1"], "--tolerance"),
        (["--origin", "47,8", "--heading", "east"], "--heading"),
        (["--origin", "47,8", "--firmware", "inav"], "--firmware"),
    ],
)
def test_export_cli_bad_options_give_one_line_errors(tmp_path, capsys, traj, extra, match):
    folder = make_mission(tmp_path / "m", traj)
    code = main(["export", str(folder), *extra, "--out", str(tmp_path / "x.plan")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err and match in err
    assert not (tmp_path / "x.plan").exists()


@pytest.mark.parametrize("name", ["trajectory.csv", "summary.json", "trajectory.npz"])
def test_export_cli_refuses_to_overwrite_an_input(tmp_path, capsys, traj, name):
    folder = make_mission(tmp_path / "m", traj, npz=True)
    before = (folder / name).read_bytes()
    code = main(["export", str(folder), "--origin", "47,8", "--out", str(folder / name)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "overwrite" in err
    assert (folder / name).read_bytes() == before


def test_export_cli_missing_or_empty_folder(tmp_path, capsys):
    code = main(["export", str(tmp_path / "nope"), "--origin", "47,8", "--out", "x.plan"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a folder" in err
    (tmp_path / "empty").mkdir()
    code = main(["export", str(tmp_path / "empty"), "--origin", "47,8", "--out", "x.plan"])
    assert code == 2
    assert "no trajectory" in capsys.readouterr().err


def test_export_cli_southern_origin_written_with_equals(tmp_path, capsys, ftraj):
    folder = make_mission(tmp_path / "m", ftraj)
    out = tmp_path / "s.geojson"
    assert main(["export", str(folder), "--format", "geojson", "--origin=-33.9,151.2,5",
                 "--out", str(out)]) == 0  # fmt: skip
    coords = np.array(json.loads(out.read_text())["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(coords[:, :2].mean(axis=0), [151.2, -33.9], atol=0.01)


# ------------------------------------------------------------- first run: README, files

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _readme_command(name: str) -> list[str]:
    import shlex

    lines = [ln for ln in (ROOT / "README.md").read_text().splitlines()
             if ln.startswith(f".venv/bin/ipp-opt {name} ")]  # fmt: skip
    assert len(lines) == 1, lines
    return shlex.split(lines[0].split("#")[0])[1:]


def test_the_readme_trajectory_line_runs_as_written(tmp_path, capsys, monkeypatch):
    argv = _readme_command("trajectory")
    assert argv[1] == "examples/data/waypoints.csv"
    out = argv.index("--out") + 1
    argv[out] = str(tmp_path / argv[out])  # everything else as written, from the root
    monkeypatch.chdir(ROOT)
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["status"] == "solved" and summary["max_speed"] <= 3.0 * (1 + 1e-6)
    assert (tmp_path / "traj.csv").read_text().startswith("t,x,y,z,")


def test_license_citation_and_changelog():
    import tomllib

    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("BSD 3-Clause License") and "the ipp-opt developers" in text
    assert "Neither the name of the copyright holder" in text
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["license"] == "BSD-3-Clause"
    assert any(d.startswith("tomli-w") for d in meta["dependencies"])
    yaml = pytest.importorskip("yaml")
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "BSD-3-Clause"
    assert cff["version"] == meta["version"] and cff["title"].startswith("ipp-opt")
    (paper,) = cff["references"]
    assert "1609.08446" in json.dumps(paper) and paper["year"] == 2016
    names = [a["family-names"] for a in paper["authors"]]
    assert names == ["Popović", "Hitz", "Nieto", "Siegwart", "Galceran"]
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert "Keep a Changelog" in changelog and "## [Unreleased]" in changelog


def test_docs_stand_alone():
    """Nothing users read cites files they do not have (the design notes, ../shared)."""
    paths = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "examples").glob("*.py"),
             *(ROOT / "ipp_opt").rglob("*.py")]  # fmt: skip
    for path in paths:
        text = path.read_text()
        assert "DESIGN.md" not in text and "../shared" not in text, path
