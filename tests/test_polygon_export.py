"""Exports and figures of polygon fields with no-fly zones.

The .plan geofence holds the boundary (inclusion) and every zone (exclusion); GeoJSON
has a Polygon per zone; both are converted back to the field frame with pymap3d's
``geodetic2enu`` and the heading rotation written out here (not
:meth:`FieldFrame.from_geodetic`). The rectangle's exports are unchanged. The example
``examples/polygon_field.py`` runs in its fast mode.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from ipp_opt.cli import main
from ipp_opt.export import FieldFrame, geofence, geojson, image_positions, qgc_plan, read_mission
from ipp_opt.export.mission import field_boundary, field_zones
from ipp_opt.field import FieldSpec
from ipp_opt.scenario import Scenario
from ipp_opt.trajectory import ClosedFormMinSnap

ROOT = Path(__file__).resolve().parents[1]
ROUND_TRIP_TOL_M = 0.01  # fence vertices back in the field frame, within 1 cm
L_SHAPE = ((0.0, 0.0), (50.0, 0.0), (50.0, 20.0), (20.0, 20.0), (20.0, 50.0), (0.0, 50.0))
ZONES = (
    ((28.0, 5.0), (36.0, 5.0), (36.0, 13.0), (28.0, 13.0)),
    ((5.0, 30.0), (12.0, 30.0), (8.0, 40.0)),
)
FRAMES = [
    FieldFrame(47.397742, 8.545594, 488.0, heading_deg=30.0),
    FieldFrame(-33.9, 151.2, 12.0, heading_deg=-120.0),
]
SCENARIO_TOML = """budget_s = 12.0
[field]
boundary = [[0.0, 0.0], [50.0, 0.0], [50.0, 20.0], [20.0, 20.0], [20.0, 50.0], [0.0, 50.0]]
[[field.no_fly]]
polygon = [[28.0, 5.0], [36.0, 5.0], [36.0, 13.0], [28.0, 13.0]]
[[field.no_fly]]
polygon = [[5.0, 30.0], [12.0, 30.0], [8.0, 40.0]]
[start]
position = [10.0, 10.0, 30.0]
"""


def to_field_xy(frame: FieldFrame, lat, lon) -> np.ndarray:
    """Independent inverse on the ground: pymap3d's geodetic2enu, heading undone."""
    lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    e, n, _ = pymap3d.geodetic2enu(
        lat, lon, np.full(lat.shape, frame.altitude_amsl),
        frame.latitude, frame.longitude, frame.altitude_amsl,
    )  # fmt: skip
    th = math.radians(frame.heading_deg)
    return np.column_stack([np.cos(th) * e - np.sin(th) * n, np.sin(th) * e + np.cos(th) * n])


def same_ring(got: np.ndarray, want: np.ndarray, tol: float = ROUND_TRIP_TOL_M) -> None:
    """``got`` is ``want``'s vertices in the same cyclic order (any starting vertex)."""
    assert got.shape == want.shape, (got.shape, want.shape)
    shifts = [np.abs(np.roll(got, -k, axis=0) - want).max() for k in range(len(want))]
    assert min(shifts) <= tol, f"vertices differ by {min(shifts):.3g} m"


@pytest.fixture(scope="module")
def field() -> FieldSpec:
    return FieldSpec(boundary=L_SHAPE, no_fly=ZONES)


@pytest.fixture(scope="module")
def traj():
    """A path over the L's lower arm, clear of the zones (the export does not check)."""
    wps = np.array([[10.0, 10, 30], [5, 5, 15], [22, 16, 12], [45, 16, 18], [45, 3, 10]])
    return ClosedFormMinSnap().solve(wps, np.array([10.0, 10, 10, 10])).trajectory


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory) -> Path:
    """A mission folder flown by ``ipp-opt mission --scenario`` on the L field."""
    tmp = tmp_path_factory.mktemp("lmission")
    (tmp / "l.toml").write_text(SCENARIO_TOML)
    argv = ["mission", "--scenario", str(tmp / "l.toml"), "--formulation", "information-none",
            "--out", str(tmp / "m"), "--no-reference", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    return tmp / "m"


def test_field_boundary_and_zones_are_the_polygons(field):
    same_ring(field_boundary(field), np.array(L_SHAPE), tol=0.0)
    zones = field_zones(field)
    assert len(zones) == len(ZONES)
    for got, want in zip(zones, ZONES, strict=True):
        same_ring(got, np.array(want), tol=0.0)
    rect = FieldSpec()
    np.testing.assert_array_equal(field_boundary(rect), [[0, 0], [50, 0], [50, 50], [0, 50]])
    assert field_zones(rect) == ()


@pytest.mark.parametrize("frame", FRAMES, ids=["zurich-30", "sydney-m120"])
def test_plan_geofence_round_trips_to_the_field_frame(field, traj, frame):
    images = image_positions(traj, 5.0)
    plan = qgc_plan(traj, images, frame, boundary=field_boundary(field),
                    no_fly=field_zones(field))  # fmt: skip
    fence = plan["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    polygons = fence["polygons"]
    inclusion = [p for p in polygons if p["inclusion"] is True]
    exclusion = [p for p in polygons if p["inclusion"] is False]
    assert len(inclusion) == 1 and len(exclusion) == len(ZONES)
    assert len(polygons) == 1 + len(ZONES)
    for p in polygons:
        assert set(p) == {"inclusion", "polygon", "version"} and p["version"] == 1
        assert all(len(v) == 2 for v in p["polygon"])  # [lat, lon]
    ring = np.array(inclusion[0]["polygon"])
    assert len(ring) == len(L_SHAPE)  # the boundary's vertex count, not closed
    same_ring(to_field_xy(frame, ring[:, 0], ring[:, 1]), np.array(field.region.vertices))
    for p, zone in zip(exclusion, field.zones, strict=True):
        ring = np.array(p["polygon"])
        assert len(ring) == zone.n_vertices
        same_ring(to_field_xy(frame, ring[:, 0], ring[:, 1]), np.array(zone.vertices))
    json.dumps(plan, allow_nan=False)  # writable as strict JSON


def test_geojson_has_the_field_and_one_feature_per_zone(field, traj):
    frame = FRAMES[0]
    doc = geojson(traj, image_positions(traj, 5.0), frame, field_boundary(field),
                  no_fly=field_zones(field))  # fmt: skip
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds[0] == "path" and kinds.count("field") == 1
    assert kinds[-len(ZONES) :] == ["no-fly"] * len(ZONES)
    polys = [f for f in doc["features"] if f["properties"]["kind"] in ("field", "no-fly")]
    wants = [np.array(field.region.vertices)] + [np.array(z.vertices) for z in field.zones]
    for feature, want in zip(polys, wants, strict=True):
        assert feature["geometry"]["type"] == "Polygon"
        (ring,) = feature["geometry"]["coordinates"]
        ring = np.array(ring)
        np.testing.assert_array_equal(ring[0], ring[-1])  # closed
        lon, lat = ring[:-1, 0], ring[:-1, 1]
        signed = np.sum(lon * np.roll(lat, -1) - np.roll(lon, -1) * lat)
        assert signed > 0  # counter-clockwise (RFC 7946)
        same_ring(to_field_xy(frame, lat, lon), want)
    zones = [f for f in polys if f["properties"]["kind"] == "no-fly"]
    assert [f["properties"]["index"] for f in zones] == list(range(len(ZONES)))


def test_geofence_validates_its_polygons():
    frame = FRAMES[0]
    assert geofence(frame) == {"circles": [], "polygons": [], "version": 2}
    closed = list(L_SHAPE) + [L_SHAPE[0]]
    assert len(geofence(frame, closed)["polygons"][0]["polygon"]) == len(L_SHAPE)
    with pytest.raises(ValueError, match="no_fly\\[1\\]"):
        geofence(frame, L_SHAPE, [ZONES[0], [(0, 0), (1, 1)]])
    with pytest.raises(ValueError, match="boundary"):
        geofence(frame, [[0.0, math.nan], [1, 0], [1, 1]])


def test_the_rectangle_export_is_unchanged(traj):
    frame = FRAMES[0]
    images = image_positions(traj, 5.0)
    rect = FieldSpec()
    plan = qgc_plan(traj, images, frame)
    assert plan["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert plan == qgc_plan(traj, images, frame, boundary=None, no_fly=field_zones(rect))
    doc = geojson(traj, images, frame, field_boundary(rect))
    assert doc == geojson(traj, images, frame, field_boundary(rect), no_fly=field_zones(rect))
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["path"] + ["image"] * len(images) + ["field"]
    (ring,) = doc["features"][-1]["geometry"]["coordinates"]
    assert len(ring) == 5


def test_a_rectangle_with_zones_fences_the_rectangle(tmp_path, traj):
    field = FieldSpec(no_fly=ZONES[:1])
    assert not field.is_rectangle
    plan = qgc_plan(traj, image_positions(traj, 5.0), FRAMES[0],
                    boundary=field_boundary(field), no_fly=field_zones(field))  # fmt: skip
    inclusion, exclusion = plan["geoFence"]["polygons"]
    ring = np.array(inclusion["polygon"])
    same_ring(to_field_xy(FRAMES[0], ring[:, 0], ring[:, 1]), field_boundary(field))
    assert exclusion["inclusion"] is False and len(exclusion["polygon"]) == 4


def test_read_mission_and_the_cli_export_the_fence(mission_dir, tmp_path, capsys):
    mission = read_mission(mission_dir)
    assert not mission.is_rectangle
    same_ring(mission.boundary, np.array(L_SHAPE), tol=0.0)
    assert mission.fence is mission.boundary and len(mission.zones) == len(ZONES)
    origin = "--origin=47.397742,8.545594,488"
    plan_path, gj_path = tmp_path / "l.plan", tmp_path / "l.geojson"
    base = ["export", str(mission_dir), origin, "--heading", "30"]
    assert main([*base, "--format", "qgc", "--out", str(plan_path)]) == 0
    assert "geofence: boundary and 2 no-fly zone(s)" in capsys.readouterr().out
    assert main([*base, "--format", "geojson", "--out", str(gj_path)]) == 0
    assert "2 no-fly zone(s)" in capsys.readouterr().out
    frame = FRAMES[0]
    polygons = json.loads(plan_path.read_text())["geoFence"]["polygons"]
    assert [p["inclusion"] for p in polygons] == [True, False, False]
    ring = np.array(polygons[0]["polygon"])
    same_ring(to_field_xy(frame, ring[:, 0], ring[:, 1]), np.array(L_SHAPE))
    kinds = [f["properties"]["kind"] for f in json.loads(gj_path.read_text())["features"]]
    assert kinds.count("no-fly") == len(ZONES)


def test_read_mission_of_the_default_scenario_has_no_fence(tmp_path, traj):
    traj.save(tmp_path / "trajectory.npz")
    mission = read_mission(tmp_path, scenario=Scenario())
    assert mission.is_rectangle and mission.fence is None and mission.zones == ()
    assert Scenario().field.is_rectangle


def test_without_summary_json_the_scenario_is_required_not_the_fence_dropped(
    mission_dir, tmp_path, capsys
):
    # a copy of the L mission without its summary.json: the field is unknown
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "trajectory.npz").write_bytes((mission_dir / "trajectory.npz").read_bytes())
    with pytest.raises(ValueError, match="no summary.json.*--scenario"):
        read_mission(bare)
    origin = "--origin=47.397742,8.545594,488"
    out = tmp_path / "bare.plan"
    assert main(["export", str(bare), origin, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scenario" in err and not out.exists()
    # with the mission's scenario file the fence is there, as from the full folder
    (tmp_path / "l.toml").write_text(SCENARIO_TOML)
    argv = ["export", str(bare), origin, "--scenario", str(tmp_path / "l.toml"), "--out", str(out)]
    assert main(argv) == 0
    assert "geofence: boundary and 2 no-fly zone(s)" in capsys.readouterr().out
    full = tmp_path / "full.plan"
    assert main(["export", str(mission_dir), origin, "--out", str(full)]) == 0
    assert json.loads(out.read_text())["geoFence"] == json.loads(full.read_text())["geoFence"]
    # a scenario that is not the recorded one is refused, not silently preferred
    (tmp_path / "other.toml").write_text(SCENARIO_TOML.replace("12.0", "13.0", 1))
    argv = ["export", str(mission_dir), origin, "--scenario", str(tmp_path / "other.toml"),
            "--out", str(tmp_path / "x.plan")]  # fmt: skip
    assert main(argv) == 2
    assert "differs" in capsys.readouterr().err
    assert not (tmp_path / "x.plan").exists()


def test_mission_figure_draws_a_polygon_field(mission_dir):
    from PIL import Image

    png = mission_dir / "mission.png"
    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=int)
    # the grey of the cells outside the boundary (plots.OUTSIDE_COLOUR) is drawn
    grey = np.all(np.abs(rgb - round(0.86 * 255)) <= 2, axis=-1)
    assert grey.sum() > 5_000


def test_polygon_field_example_runs_in_fast_mode(tmp_path):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    out = tmp_path / "polygon_field.png"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "polygon_field.py"), "--fast", "--out", str(out)],
        check=True,
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    lines = [ln for ln in proc.stdout.splitlines() if "entropy" in ln]
    assert len(lines) == 3 and all("constraints ok" in ln for ln in lines), proc.stdout
    from PIL import Image

    assert out.stat().st_size > 10_000
    with Image.open(out) as im:
        assert im.size[0] > 1000 and im.size[1] > 300


def _example(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_polygon_snippet_is_the_figures_scenario():
    import re

    from ipp_opt import scenario_io

    (block,) = re.findall(r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    example = _example("polygon_field")
    want = example.scenario(example.BUDGET_S)
    got = scenario_io.loads(block)
    assert scenario_io.same(got, want), "README snippet and examples/polygon_field.py differ"
    assert "docs/figures/polygon_field.png" in (ROOT / "README.md").read_text()


@pytest.mark.parametrize(
    ("name", "stem"),
    [("polygon_field", "polygon_field"), ("sensor_figure", "sensor_model"),
     ("trajectory_figure", "trajectory_limits"), ("lattice_fill_figure", "lattice_fill")],
)  # fmt: skip
def test_examples_write_to_out_unless_asked_for_the_docs(name, stem):
    example = _example(name)
    assert example.parse([]).out == Path("out") / f"{stem}.png"
    assert example.parse(["--docs"]).out == ROOT / "docs" / "figures" / f"{stem}.png"
    assert (ROOT / "docs" / "figures" / f"{stem}.png").exists()  # the figure the docs show
    assert example.parse(["--docs", "--out", "x.png"]).out == Path("x.png")
