"""Hostile inputs of ``ipp-opt export`` and ``ipp-opt scenario`` (the table's harness is
``tests/hostile.py``): outputs that would overwrite a mission's or a sweep's files, a
mission folder without its record, row caps, the antimeridian and the poles, scenario
files that no mission could start.

Every case asserts the exit status (CLI) or the exception type (API), a one-line message
naming the parameter or file and the value, and that no file changed or was added.
Dedicated tests below check what a row cannot: the antimeridian cut against an
independent expectation (areas and crossing points in the field frame via pymap3d).
"""

from __future__ import annotations

import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from hostile import FILES, Case, run_case

from ipp_opt import scenario_io
from ipp_opt.export import FieldFrame, geo_csv, geofence, geojson, image_positions, qgc_plan
from ipp_opt.export.geodesy import LONLAT_LINE_TOL_M, POLE_MIN_DISTANCE_M
from ipp_opt.scenario import Scenario
from ipp_opt.trajectory import ClosedFormMinSnap

# inside the default field and its 1 m clearance (x 12..43.4, y 11.1..35.1)
WPS = np.array([[12.0, 12, 20], [34, 14, 20], [33, 33, 15], [14, 35, 20]])
TRAJ = ClosedFormMinSnap().solve(WPS, np.array([20.0, 15, 15])).trajectory
BUDGET_S = float(TRAJ.duration)
L_SHAPE = ((0.0, 0.0), (50.0, 0.0), (50.0, 20.0), (20.0, 20.0), (20.0, 50.0), (0.0, 50.0))
L_TOML = (
    f"budget_s = {BUDGET_S!r}\n[field]\n"
    "boundary = [[0.0, 0.0], [50.0, 0.0], [50.0, 20.0], [20.0, 20.0], [20.0, 50.0], [0.0, 50.0]]\n"
)


def _npz(traj) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.npz"
        traj.save(path)
        return path.read_bytes()


def _npy(array) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _summary(scenario: Scenario) -> bytes:
    record = {
        "formulation": "test",
        "seed": 0,
        "budget_s": BUDGET_S,
        "images": len(image_positions(TRAJ, scenario.camera.period_s, BUDGET_S)),
        "scenario": scenario_io.dumps(scenario, inline_mask=True),
    }
    return json.dumps(record).encode()


NPZ = _npz(TRAJ)
EXPORT_FILES = {
    **FILES,
    "m/trajectory.npz": NPZ,
    "m/summary.json": _summary(Scenario(budget_s=BUDGET_S)),
    "bare/trajectory.npz": NPZ,  # a polygon mission's path without its summary.json
    "l.toml": L_TOML.encode(),
    "study/sweep.json": b'{"schema": "ipp-opt.sweep/1"}\n',
    "study/summary.csv": b"formulation,t,metric,mean,ci_low,ci_high,n\n",
    "study/trials/lawnmower/seed-0.json": b"{}\n",
    "small.npy": _npy(np.zeros((4, 4), bool)),
    "mask.toml": b'[weeds]\nkind = "mask"\npath = "small.npy"\n',
    "fast.toml": b"[start]\nposition = [25.0, 25.0, 30.0]\nvelocity = [4.0, 0.0, 0.0]\n",
    "edge.toml": b"[start]\nposition = [1.0, 25.0, 30.0]\nvelocity = [-3.0, 0.0, 0.0]\n",
    "zone.toml": b"[[field.no_fly]]\npolygon = [[20.0, 20.0], [30.0, 20.0], [30.0, 30.0], "
    b"[20.0, 30.0]]\n[start]\nposition = [25.0, 25.0, 30.0]\n",
    "huge.toml": b"[field]\nsize_x = 1500.0\nsize_y = 1500.0\n",
}

ZURICH = "--origin=47.397742,8.545594,488"


def E(*args, origin=ZURICH):  # noqa: N802 - short table rows
    return ["export", *args[:1], origin, *args[1:]]


CLI_CASES = [
    # --- --out inside a mission folder: its own files, present or not yet
    Case("out-summary", E("m", "--out", "m/summary.json"), words=("--out", "summary.json")),
    Case("out-npz", E("m", "--out", "m/trajectory.npz"), words=("trajectory.npz", "mission")),
    Case("out-csv", E("m", "--out", "m/trajectory.csv"), words=("trajectory.csv",)),
    Case("out-metrics", E("m", "--out", "m/metrics.csv"), words=("metrics.csv", "mission")),
    Case("out-figure", E("m", "--out", "m/mission.png"), words=("mission.png",)),
    Case("out-dotdot", E("m", "--out", "m/../m/summary.json"), words=("m/../m/summary.json",)),
    Case(
        "out-other-mission",
        E("m", "--out", "earlier/metrics.csv"),
        words=("earlier/metrics.csv", "mission folder"),
    ),
    # --- --out inside a sweep folder
    Case("out-sweep-json", E("m", "--out", "study/sweep.json"), words=("sweep.json", "sweep")),
    Case("out-sweep-summary", E("m", "--out", "study/summary.csv"), words=("summary.csv", "sweep")),
    Case(
        "out-sweep-trial",
        E("m", "--out", "study/trials/lawnmower/seed-0.json"),
        words=("trials", "sweep folder"),
    ),
    Case("out-sweep-trials-new", E("m", "--out", "study/trials/x.plan"), words=("'trials'",)),
    Case("out-empty", E("m", "--out", ""), words=("--out", "''")),
    # --- a mission folder without its record; a scenario that is not the record
    Case("no-summary", E("bare", "--out", "b.plan"), words=("bare", "summary.json", "--scenario")),
    Case(
        "scenario-differs",
        E("m", "--scenario", "l.toml", "--out", "x.plan"),
        words=("--scenario", "differs", "summary.json"),
    ),
    Case(
        "scenario-missing",
        E("bare", "--scenario", "nope.toml", "--out", "x.plan"),
        words=("nope.toml", "does not exist"),
    ),
    # --- sizes
    Case(
        "csv-rate-rows",
        E("m", "--format", "csv", "--rate", "1e6", "--out", "x.csv"),
        words=("--rate", "1e+06", "rows", "2,000,000"),
        fast=True,
    ),
    # --- where longitude and latitude break
    Case(
        "qgc-antimeridian",
        E("m", "--out", "x.plan", origin="--origin=0,179.9999"),
        words=("antimeridian",),
    ),
    Case(
        "qgc-fence-antimeridian",
        E("bare", "--scenario", "l.toml", "--out", "x.plan", origin="--origin=0,179.9999"),
        words=("geofence", "antimeridian"),
    ),
    Case("qgc-pole", E("m", "--out", "x.plan", origin="--origin=89.9999,0"), words=("pole",)),
    Case(
        "geojson-pole",
        E("m", "--format", "geojson", "--out", "x.geojson", origin="--origin=-89.9999,0"),
        words=("south pole",),
    ),
    Case(
        "csv-pole",
        E("m", "--format", "csv", "--out", "x.csv", origin="--origin=89.995,0"),
        words=("north pole", "1000 m"),
    ),
    # --- scenario files that no mission could start
    Case("scenario-mask-shape", ["scenario", "mask.toml"], words=("mask.toml", "(4, 4)")),
    Case("scenario-too-fast", ["scenario", "fast.toml"], words=("start.velocity", "4")),
    Case("scenario-cannot-stop", ["scenario", "edge.toml"], words=("edge.toml", "rest")),
    Case("scenario-start-in-zone", ["scenario", "zone.toml"], words=("field.no_fly[0]",)),
    Case("scenario-memory", ["scenario", "huge.toml"], words=("9,000,000", "GB"), fast=True),
]


def _plan_across_the_antimeridian(tmp):
    frame = FieldFrame(0.0, 179.9999)
    return geofence(frame, np.array(L_SHAPE))


def _long_edge(tmp):
    # a 30 km field edge at 60 degrees: its lon/lat line is metres off the ground line
    frame = FieldFrame(60.0, 10.0)
    return geofence(frame, np.array([[0.0, 0.0], [30_000.0, 0.0], [30_000.0, 100.0]]))


API_CASES = [
    Case(
        "geo-csv-rows",
        call=lambda tmp: geo_csv(TRAJ, FieldFrame(47.0, 8.0), rate_hz=1e7),
        expect=ValueError,
        words=("rate_hz", "10000000", "2,000,000"),
        fast=True,
    ),
    Case(
        "read-mission-bare",
        call=lambda tmp: __import__("ipp_opt.export", fromlist=["x"]).read_mission(tmp / "bare"),
        expect=ValueError,
        words=("bare", "--scenario"),
    ),
    Case(
        "fence-antimeridian",
        call=_plan_across_the_antimeridian,
        expect=ValueError,
        words=("boundary", "antimeridian"),
    ),
    Case(
        "fence-long-edge",
        call=_long_edge,
        expect=ValueError,
        words=("boundary", f"{LONLAT_LINE_TOL_M:g} m", "latitude 59.9"),
    ),
    Case(
        "poles",
        call=lambda tmp: FieldFrame(89.99999, 0.0).check_poles([[0.0, 0.0, 0.0]], "the origin"),
        expect=ValueError,
        words=("the origin", "north pole"),
    ),
]

CASES = CLI_CASES + API_CASES


def test_the_table_is_large_enough():
    assert len(CASES) >= 15 and len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path, capsys, monkeypatch):
    run_case(case, tmp_path, capsys, monkeypatch, files=EXPORT_FILES)


# ------------------------------------------------------------- what a row cannot say


def test_a_new_name_in_a_mission_or_sweep_folder_is_fine(tmp_path, capsys, monkeypatch):
    from ipp_opt.cli import main

    for name, data in EXPORT_FILES.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    monkeypatch.chdir(tmp_path)
    for out in ("m/m.plan", "study/m.geojson", "study/figures/m.plan"):
        fmt = "geojson" if out.endswith("geojson") else "qgc"
        assert main(E("m", "--format", fmt, "--out", out)) == 0, capsys.readouterr().err
        assert (tmp_path / out).stat().st_size > 100
    assert "wrote" in capsys.readouterr().out


def field_xy(frame: FieldFrame, lonlat) -> np.ndarray:
    """Independent inverse: pymap3d's geodetic2enu (longitudes either side of ±180 are the
    same Earth-centred points), then the heading undone."""
    ll = np.asarray(lonlat, dtype=float)
    e, n, _ = pymap3d.geodetic2enu(
        ll[:, 1], ll[:, 0], np.zeros(len(ll)), frame.latitude, frame.longitude, 0.0
    )
    th = math.radians(frame.heading_deg)
    return np.column_stack([np.cos(th) * e - np.sin(th) * n, np.sin(th) * e + np.cos(th) * n])


def shoelace(xy) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def frame_with_antimeridian_at(east_m: float, heading: float, lat: float = 10.0) -> FieldFrame:
    """A frame whose antimeridian passes ``east_m`` metres east of the origin."""
    lon0 = 180.0 - 0.0003
    for _ in range(6):
        _, lon, _ = pymap3d.enu2geodetic(east_m, 0.0, 0.0, lat, lon0, 0.0)
        lon0 -= (float(lon) - 180.0 + 180.0) % 360.0 - 180.0
        lon0 = (lon0 + 180.0) % 360.0 - 180.0
    return FieldFrame(lat, lon0, 0.0, heading_deg=heading)


def test_geojson_cuts_the_l_field_at_the_antimeridian_into_its_three_pieces():
    # heading 45: a meridian is a line x + y = const; x + y = 45 crosses the L's two arms
    # apart, so the east side has two pieces: the tips of both arms, 300 m² each
    # (the integral of 5 + y over 0..20), the west side the rest, 1600 - 600 m²
    frame = frame_with_antimeridian_at(45.0 / math.sqrt(2.0), heading=45.0)
    doc = geojson(TRAJ, image_positions(TRAJ, 5.0), frame, np.array(L_SHAPE))
    (field,) = [f for f in doc["features"] if f["properties"]["kind"] == "field"]
    assert field["geometry"]["type"] == "MultiPolygon"
    pieces = field["geometry"]["coordinates"]
    areas = []
    for (ring,) in pieces:
        ring = np.array(ring)
        assert np.array_equal(ring[0], ring[-1])  # closed
        lon = ring[:, 0]
        assert np.all(lon <= 180.0) and np.all(lon >= -180.0)
        assert np.all(lon >= 179.0) or np.all(lon <= -179.0)  # one side of ±180 each
        assert np.sum(np.abs(np.abs(lon) - 180.0) < 1e-12) >= 2  # it was cut on the line
        xy = field_xy(frame, ring[:-1])
        area = shoelace(xy)
        assert area > 0  # counter-clockwise in the field frame
        # the cut vertices lie on x + y = 45 (the meridian), the rest on the L
        on_cut = np.abs(np.abs(lon[:-1]) - 180.0) < 1e-12
        np.testing.assert_allclose(xy[on_cut].sum(axis=1), 45.0, atol=0.01)
        areas.append(area)
    np.testing.assert_allclose(sorted(areas), [300.0, 300.0, 1000.0], atol=0.05)


def test_geojson_cuts_the_path_and_keeps_its_times():
    frame = frame_with_antimeridian_at(20.0, heading=0.0)
    doc = geojson(TRAJ, image_positions(TRAJ, 5.0), frame)
    line = doc["features"][0]
    assert line["geometry"]["type"] == "MultiLineString"
    parts = [np.array(p) for p in line["geometry"]["coordinates"]]
    times = line["properties"]["time_s"]
    assert len(parts) == len(times) >= 2
    for a, b, ta, tb in zip(parts[:-1], parts[1:], times[:-1], times[1:], strict=True):
        # a part ends on one side of the line where the next begins on the other
        assert abs(a[-1, 0]) == 180.0 and a[-1, 0] == -b[0, 0]
        np.testing.assert_allclose(a[-1, 1:], b[0, 1:])  # same latitude and altitude
        assert ta[-2] < ta[-1] == tb[0] < tb[1]
        # the cut lies on the meridian (x = 20 m here) on the straight leg between its
        # neighbours, so within the export's tolerance of the polynomial
        cut = field_xy(frame, b[:1, :2])[0]
        assert abs(cut[0] - 20.0) < 0.01
        dense = TRAJ(np.linspace(ta[-2], tb[1], 2001))[:, :2]
        tol = line["properties"]["tolerance_m"]
        assert np.min(np.linalg.norm(dense - cut, axis=1)) <= tol
    flat = np.concatenate(times)
    assert np.all(np.diff(flat) >= 0) and flat[0] == 0.0 and flat[-1] == TRAJ.duration
    # images are points: not cut, each on its own side
    images = [f for f in doc["features"] if f["properties"]["kind"] == "image"]
    assert all(-180.0 <= f["geometry"]["coordinates"][0] <= 180.0 for f in images)


def test_the_same_export_away_from_the_antimeridian_is_one_linestring():
    frame = FieldFrame(10.0, 100.0)
    doc = geojson(TRAJ, image_positions(TRAJ, 5.0), frame, np.array(L_SHAPE))
    assert doc["features"][0]["geometry"]["type"] == "LineString"
    assert isinstance(doc["features"][0]["properties"]["time_s"][0], float)
    (field,) = [f for f in doc["features"] if f["properties"]["kind"] == "field"]
    assert field["geometry"]["type"] == "Polygon"


def test_pole_limit_and_the_qgc_plan_near_it():
    # 2 km from the pole: allowed, and the fence edges are straight enough in lon/lat
    lat = 90.0 - math.degrees(2 * POLE_MIN_DISTANCE_M / 6_399_594.0)
    plan = qgc_plan(TRAJ, image_positions(TRAJ, 5.0), FieldFrame(lat, 0.0), boundary=None)
    assert plan["mission"]["items"]
    with pytest.raises(ValueError, match="pole"):
        qgc_plan(TRAJ, image_positions(TRAJ, 5.0), FieldFrame(89.9999, 0.0))


def test_the_cut_keeps_the_area_wherever_the_antimeridian_falls():
    # random headings, latitudes and places of the line across (or beside) the L: the
    # pieces, mapped back to the field frame, are counter-clockwise and add up to it
    from ipp_opt.export.geojson import _polygon

    rng = np.random.default_rng(7)
    for _ in range(40):
        heading, east, lat = rng.uniform(-180, 180), rng.uniform(-60, 60), rng.uniform(-70, 70)
        frame = frame_with_antimeridian_at(east, heading, lat)
        geometry = _polygon(frame, np.array(L_SHAPE), "boundary", {})["geometry"]
        pieces = (
            [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
        )
        areas = [shoelace(field_xy(frame, np.array(ring)[:-1])) for (ring,) in pieces]
        assert min(areas) > 0 and sum(areas) == pytest.approx(1600.0, abs=0.05)
