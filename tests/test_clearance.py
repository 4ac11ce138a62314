"""Clearance margins (``field.clearance_m``, per zone ``[[field.no_fly]] clearance_m``) in
planning and in exports, checked against an independent oracle: shapely (GEOS) distances
to the polygons, on dense samples of the polynomial and on the exported straight legs,
with none of the project's geometry code."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import shapely
from hostile import Case, run_case
from shapely.geometry import LineString
from shapely.geometry import Polygon as ShapelyPolygon

import formulations
from ipp_opt import scenario_io
from ipp_opt.constraints import NoFlyZone, Region, check, for_scenario
from ipp_opt.export import FieldFrame, geojson, image_positions, qgc_plan
from ipp_opt.export.legs import Clearance, leg_problems
from ipp_opt.field import FieldSpec
from ipp_opt.geometry import Polygon, path_excursion
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario, StartState
from ipp_opt.trajectory import ClosedFormMinSnap

DENSE = 20_001  # samples of a path for the shapely oracle
SAMPLE_TOL_M = 1e-6  # dense samples may sit this close inside the margin (round-off)
L_SHAPE = ((0.0, 0.0), (50.0, 0.0), (50.0, 20.0), (20.0, 20.0), (20.0, 50.0), (0.0, 50.0))
SQUARE = ((28.0, 5.0), (36.0, 5.0), (36.0, 13.0), (28.0, 13.0))
TRIANGLE = ((5.0, 30.0), (12.0, 30.0), (8.0, 40.0))
ZURICH = FieldFrame(47.397742, 8.545594, 488.0)


def _clearances(traj, field, n=DENSE):
    """Shapely's least distance of dense path samples to the boundary (all inside) and
    to each zone: the independent oracle."""
    t = np.linspace(0.0, traj.duration, n)
    pts = shapely.points(traj(t)[:, :2])
    outline = ShapelyPolygon(field.boundary or field.region.vertices)
    assert shapely.contains(outline.buffer(1e-9), pts).all()
    edge = float(shapely.distance(pts, outline.exterior).min())
    zones = [float(shapely.distance(pts, ShapelyPolygon(z)).min()) for z in field.no_fly]
    return edge, zones


def _legs_clearance(xy, field):
    """Shapely's least distance of the polyline ``xy`` to the boundary (inside) and zones."""
    line = LineString(xy)
    outline = ShapelyPolygon(field.boundary or field.region.vertices)
    assert outline.buffer(1e-9).contains(line)
    return line.distance(outline.exterior), [line.distance(ShapelyPolygon(z)) for z in field.no_fly]


# ------------------------------------------------------------ the exact check, exactly


def _star(rng, centre, n, r0, r1):
    """A simple polygon: ``n`` vertices at jittered even angles round ``centre``."""
    ang = rng.uniform(0, 2 * np.pi) + 2 * np.pi * (np.arange(n) + rng.uniform(-0.3, 0.3, n)) / n
    rad = rng.uniform(r0, r1, n)
    return centre + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])


@pytest.mark.parametrize(
    "seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in range(1, 6))]
)
def test_path_excursion_with_a_margin_agrees_with_shapely_distances(seed):
    # random star-shaped (mostly non-convex) polygons and random degree-7 paths: the exact
    # depth into the margin band never misses what dense samples see, and never reports
    # more than the path reaches (the samples' best plus the Lipschitz step)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        poly = Polygon(_star(rng, np.array([25.0, 25.0]), int(rng.integers(3, 9)), 4.0, 12.0))
        shp = ShapelyPolygon(poly.vertices)
        w = rng.uniform(10, 40, (3, 3))
        traj = ClosedFormMinSnap().solve(w, rng.uniform(4.0, 6.0, 2)).trajectory
        t = np.linspace(0, traj.duration, 100_001)
        pts = shapely.points(traj(t)[:, :2])
        dist = shapely.distance(pts, shp)  # 0 inside
        depth_in = shapely.distance(pts, shp.exterior) * shapely.contains(shp, pts)
        step = float(np.max(np.linalg.norm(traj(t, 1), axis=1))) * (t[1] - t[0])
        for m in (0.5, 2.0):
            got, _ = path_excursion(traj, poly, "outside", 1e-3, margin_m=m)
            seen = float(max(np.max(m - dist + depth_in), 0.0))  # margin minus clearance
            assert seen - 1e-3 <= got <= seen + step + 1e-9
            got_in, _ = path_excursion(traj, poly, "inside", 1e-3, margin_m=m)
            signed = np.where(shapely.contains(shp, pts), -depth_in, dist)  # < 0 inside
            seen_in = float(max(np.max(signed + m), 0.0))
            assert seen_in - 1e-3 <= got_in <= seen_in + step + 1e-9


def test_the_margin_is_the_distance_not_a_mitred_offset():
    # a straight pass 1.2 m from a square's corner, diagonally: outside the true 1 m buffer,
    # inside the mitred offset (whose corner is sqrt(2) m out); the exact check passes it
    zone = Polygon(np.array(SQUARE))
    d = 1.2 / np.sqrt(2.0)
    a, b = np.array([36 + d - 5, 13 + d + 5, 10.0]), np.array([36 + d + 5, 13 + d - 5, 10.0])
    traj = ClosedFormMinSnap().solve(np.vstack([a, b]), np.array([10.0])).trajectory
    assert path_excursion(traj, zone, "outside", 1e-6, margin_m=1.0)[0] == 0.0
    got, _ = path_excursion(traj, zone, "outside", 1e-6, margin_m=1.5)
    assert got == pytest.approx(0.3, abs=1e-5)  # 1.5 m margin minus the 1.2 m pass
    mitred = ShapelyPolygon(zone.offset_vertices(1.0))
    assert LineString([a[:2], b[:2]]).intersects(mitred)  # the offset would refuse it
    assert LineString([a[:2], b[:2]]).distance(ShapelyPolygon(SQUARE)) == pytest.approx(1.2)


def test_the_constraints_carry_the_field_and_per_zone_clearances():
    f = FieldSpec(boundary=L_SHAPE, no_fly=(SQUARE, TRIANGLE), clearance_m=1.5,
                  no_fly_clearance_m=(3.0, None))  # fmt: skip
    cons = for_scenario(Scenario(field=f, start=StartState(np.array([10.0, 10.0, 30.0]))))
    region = next(c for c in cons if isinstance(c, Region))
    zones = [c for c in cons if isinstance(c, NoFlyZone)]
    assert region.margin == 1.5 and [z.margin for z in zones] == [3.0, 1.5]
    assert f.zone_clearance(0) == 3.0 and f.zone_clearance(1) == 1.5
    # the rectangle's box check shrinks by the margin, exactly
    rect = for_scenario(Scenario())[2]
    assert rect.box and rect.lower[:2].tolist() == [1.0, 1.0]
    assert rect.upper[:2].tolist() == [49.0, 49.0]


def test_per_zone_clearances_round_trip_through_toml():
    text = (
        "[field]\nclearance_m = 0.5\n"
        f"boundary = {[list(p) for p in L_SHAPE]}\n"
        f"[[field.no_fly]]\npolygon = {[list(p) for p in SQUARE]}\nclearance_m = 3\n"
        f"[[field.no_fly]]\npolygon = {[list(p) for p in TRIANGLE]}\n"
        "[start]\nposition = [10.0, 10.0, 30.0]\n"
    )
    scen = scenario_io.loads(text)
    assert scen.field.clearance_m == 0.5 and scen.field.no_fly_clearance_m == (3.0, None)
    out = scenario_io.dumps(scen)
    assert out.count("clearance_m = ") == 2  # the field's and zone 0's, not zone 1's
    back = scenario_io.loads(out)
    assert back.field == scen.field and scenario_io.dumps(back) == out


# ------------------------------------------------------------------- flown missions


def _random_field(rng) -> tuple[FieldSpec, np.ndarray]:
    """An L or a pentagon with one or two zones, random clearances, and a start."""
    w, h = rng.uniform(35, 50), rng.uniform(35, 50)
    cx, cy = rng.uniform(0.4, 0.6) * w, rng.uniform(0.35, 0.55) * h
    boundary = ((0, 0), (w, 0), (w, cy), (cx, cy), (cx, h), (0, h))
    zone = tuple(map(tuple, _star(rng, np.array([0.75 * w, 0.2 * h]), 4, 2.0, 4.0)))
    tri = tuple(map(tuple, _star(rng, np.array([0.2 * w, 0.75 * h]), 3, 2.0, 4.0)))
    m = float(rng.choice([0.5, 1.0, 2.0]))
    f = FieldSpec(50.0, 50.0, 0.5, boundary=boundary, no_fly=(zone, tri), clearance_m=m,
                  no_fly_clearance_m=(float(rng.choice([1.0, 3.0])), None))  # fmt: skip
    return f, np.array([0.25 * cx, 0.25 * cy, 25.0])


def _assert_mission_keeps_its_clearances(field, start, name, budget, seed):
    scen = Scenario(field=field, start=StartState(start), budget_s=budget)
    result = run_mission(scen, formulations.get(name), seed=seed)
    traj = result.trajectory
    assert check(traj, for_scenario(scen)).ok  # the project's exact check
    edge, zones = _clearances(traj, field)  # and shapely's
    assert edge >= field.clearance_m - SAMPLE_TOL_M
    for i, d in enumerate(zones):
        assert d >= field.zone_clearance(i) - SAMPLE_TOL_M, (i, d)
    return scen, result


@pytest.mark.parametrize(
    "seed, name, budget",
    [
        (0, "information-none", 15.0),
        pytest.param(1, "information-global", 40.0, marks=pytest.mark.slow),
        pytest.param(2, "time-varying-local", 40.0, marks=pytest.mark.slow),
        pytest.param(3, "information-none", 60.0, marks=pytest.mark.slow),
        pytest.param(4, "lawnmower", 120.0, marks=pytest.mark.slow),
    ],
)
def test_random_polygon_missions_keep_every_clearance(seed, name, budget):
    field, start = _random_field(np.random.default_rng(seed))
    _assert_mission_keeps_its_clearances(field, start, name, budget, seed)


def test_a_zone_with_its_own_3_m_clearance_is_kept_by_the_lawnmower():
    f = FieldSpec(boundary=L_SHAPE, no_fly=(SQUARE, TRIANGLE), no_fly_clearance_m=(3.0, None))
    scen = Scenario(field=f, start=StartState(np.array([10.0, 10.0, 30.0])), budget_s=400.0)
    plan = formulations.get("lawnmower").plan(
        scen, None, __import__("ipp_opt.trajectory").trajectory.BoundaryState(
            scen.start.position), 0.0, 0.0, np.random.default_rng(0)
    )  # fmt: skip
    edge, (square, triangle) = _clearances(plan.trajectory, f)
    assert edge >= 1.0 - SAMPLE_TOL_M and triangle >= 1.0 - SAMPLE_TOL_M
    assert square >= 3.0 - SAMPLE_TOL_M
    assert square < 3.0 + 0.5 + 0.1  # the lanes are cut at 3 m + 0.5 m, not further


def test_the_seed_rectangle_keeps_the_default_clearance_from_its_edges():
    scen = dataclasses.replace(Scenario(), budget_s=30.0)
    result = run_mission(scen, formulations.get("information-global"), seed=5)
    t = np.linspace(0, result.trajectory.duration, DENSE)
    xy = result.trajectory(t)[:, :2]
    assert xy.min() >= 1.0 - SAMPLE_TOL_M and xy.max() <= 49.0 + SAMPLE_TOL_M


# ------------------------------------------------------------------------- the start


START_CASES = [
    Case(
        "start-in-zone-margin",
        call=lambda tmp: Scenario(
            field=FieldSpec(boundary=L_SHAPE, no_fly=(SQUARE,)),
            start=StartState(np.array([27.5, 8.0, 20.0])),
        ),
        expect=ValueError,
        words=("start.position", "field.no_fly[0]", "field.clearance_m=1 m", "0.5 m"),
    ),
    Case(
        "start-in-own-zone-margin",
        call=lambda tmp: Scenario(
            field=FieldSpec(no_fly=(SQUARE,), no_fly_clearance_m=(3.0,)),
            start=StartState(np.array([26.0, 8.0, 20.0])),
        ),
        expect=ValueError,
        words=("start.position", "field.no_fly[0]", "field.no_fly[0].clearance_m=3 m"),
    ),
    Case(
        "start-at-rectangle-edge",
        call=lambda tmp: Scenario(start=StartState(np.array([0.5, 25.0, 20.0]))),
        expect=ValueError,
        words=("start.position", "the field's edge", "field.clearance_m=1 m"),
    ),
    Case(
        "start-at-boundary-margin",
        call=lambda tmp: Scenario(
            field=FieldSpec(boundary=L_SHAPE, clearance_m=2.0),
            start=StartState(np.array([48.5, 10.0, 20.0])),  # 1.5 m from x = 50
        ),
        expect=ValueError,
        words=("start.position", "field.boundary", "field.clearance_m=2 m"),
    ),
    Case(
        "clearance-negative",
        call=lambda tmp: FieldSpec(clearance_m=-1),
        expect=ValueError,
        words=("field.clearance_m", "-1"),
    ),
    Case(
        "clearance-nan",
        call=lambda tmp: FieldSpec(clearance_m=float("nan")),
        expect=ValueError,
        words=("field.clearance_m", "nan"),
    ),
    Case(
        "zone-clearance-count",
        call=lambda tmp: FieldSpec(no_fly=(SQUARE,), no_fly_clearance_m=(1.0, 2.0)),
        expect=ValueError,
        words=("field.no_fly_clearance_m", "(1.0, 2.0)"),
    ),
    Case(
        "zone-clearance-toml",
        ["scenario", "zc.toml"],
        words=("field.no_fly[0].clearance_m", "wide"),
    ),
    Case(
        "start-margin-toml",
        ["scenario", "sm.toml"],
        words=("start.position", "field.no_fly[0]", "clearance"),
    ),
]
START_FILES = {
    "zc.toml": b'[[field.no_fly]]\npolygon = [[20.0, 20.0], [30.0, 20.0], [30.0, 30.0]]\n'
    b'clearance_m = "wide"\n',
    "sm.toml": b"[[field.no_fly]]\npolygon = [[20.0, 20.0], [30.0, 20.0], [30.0, 30.0]]\n"
    b"clearance_m = 4.0\n[start]\nposition = [25.0, 17.0, 30.0]\n",
}


@pytest.mark.parametrize("case", START_CASES, ids=[c.id for c in START_CASES])
def test_bad_clearance_input(case, tmp_path, capsys, monkeypatch):
    run_case(case, tmp_path, capsys, monkeypatch, files=START_FILES)


# ------------------------------------------------------------------------------ export


def _corner_hugging_path():
    """A path round the square zone's north-east corner, 1.56 m from it at the closest
    (the curve keeps the 1 m clearance; its 1 m-tolerance chords between images 6 s
    apart would not: 0.84 m)."""
    wps = np.array([[26.0, 14.1, 10.0], [37.1, 14.1, 10.0], [37.1, 3.0, 10.0]])
    traj = ClosedFormMinSnap().solve(wps, np.array([8.0, 8.0])).trajectory
    zone = Polygon(np.array(SQUARE))
    assert path_excursion(traj, zone, "outside", 1e-6, margin_m=1.0)[0] == 0.0
    return traj


def _waypoints(plan) -> np.ndarray:
    items = [i for i in plan["mission"]["items"] if i["command"] == 16]
    lat, lon = np.array([[i["params"][4], i["params"][5]] for i in items]).T
    alt = np.array([i["params"][6] for i in items]) + ZURICH.altitude_amsl
    return ZURICH.from_geodetic(lat, lon, alt)[:, :2]


def test_exported_legs_keep_the_clearance_where_plain_chords_would_not():
    field = FieldSpec(boundary=L_SHAPE, no_fly=(SQUARE, TRIANGLE))
    traj = _corner_hugging_path()
    images = image_positions(traj, 6.0)
    clearance = Clearance.of_field(field)
    plain = qgc_plan(traj, images, ZURICH, tolerance=1.0, knots=False)
    _, (square, _) = _legs_clearance(_waypoints(plain), field)
    assert square < 0.9  # the case is real: the chords eat the margin
    safe = qgc_plan(traj, images, ZURICH, tolerance=1.0, knots=False, clearance=clearance)
    xy = _waypoints(safe)
    edge, zones = _legs_clearance(xy, field)
    assert edge >= 1.0 - 1e-6 and min(zones) >= 1.0 - 1e-6
    assert len(xy) > len(_waypoints(plain))
    # the GeoJSON line too, and its polygons say their clearance
    doc = geojson(traj, images, ZURICH, np.array(L_SHAPE), 1.0, knots=False,
                  no_fly=(SQUARE, TRIANGLE), clearance=clearance)  # fmt: skip
    lonlat = np.array(doc["features"][0]["geometry"]["coordinates"])
    line = ZURICH.from_geodetic(lonlat[:, 1], lonlat[:, 0], lonlat[:, 2])[:, :2]
    assert min(_legs_clearance(line, field)[1]) >= 1.0 - 1e-6
    kinds = {f["properties"]["kind"]: f["properties"] for f in doc["features"][-3:]}
    assert kinds["field"]["clearance_m"] == 1.0 and kinds["no-fly"]["clearance_m"] == 1.0


@pytest.mark.slow
def test_the_readme_field_flies_and_exports_clear_of_its_zones(tmp_path):
    # the README's L-shaped field with two zones (suite "l-shaped-nofly"), where a flown
    # path once passed 1.4 mm from zone 0 and an exported leg entered zone 1 by 7 cm
    from ipp_opt import suite

    scen = dataclasses.replace(suite.load("l-shaped-nofly"), budget_s=90.0)
    field = scen.field
    result = run_mission(scen, formulations.get("information-global"), seed=0)
    edge, zones = _clearances(result.trajectory, field)
    assert edge >= 1.0 - SAMPLE_TOL_M and min(zones) >= 1.0 - SAMPLE_TOL_M
    for radius in (0.0, 0.5):
        plan = qgc_plan(result.trajectory, result.images, ZURICH, 1.0, boundary=field.boundary,
                        no_fly=field.no_fly, clearance=Clearance.of_field(field),
                        acceptance_radius=radius)  # fmt: skip
        edge, zones = _legs_clearance(_waypoints(plan), field)
        assert edge >= 1.0 - 1e-6 and min(zones) >= 1.0 - 1e-6


def test_an_acceptance_radius_checks_the_corner_cut():
    # a right-angle turn whose corner is 1.5 m (diagonally) off the square's corner: the
    # legs keep 1 m, a cut within 2 m of the turn comes within 1 m (shapely agrees)
    field = FieldSpec(no_fly=(SQUARE,))
    d = 1.5 / np.sqrt(2.0)
    pts = np.array([[36 + d, 2.0], [36 + d, 13 + d], [20.0, 13 + d]])
    c = Clearance.of_field(field)
    assert leg_problems(pts, c, 0.0) == []
    problems = leg_problems(pts, c, 2.0)
    assert [p[:2] for p in problems] == [("corner", 1)] and "acceptance radius 2" in problems[0][2]
    cut = LineString([pts[1] + [0, -2.0], pts[1] + [-2.0, 0]])
    assert cut.distance(ShapelyPolygon(SQUARE)) < 1.0  # the oracle sees the same
    assert leg_problems(pts, c, 0.2) == []  # a small radius cuts little
    assert LineString([pts[1] + [0, -0.2], pts[1] + [-0.2, 0]]).distance(
        ShapelyPolygon(SQUARE)) >= 1.0  # fmt: skip


def test_a_leg_exactly_at_the_margin_passes_and_one_a_millimetre_inside_does_not():
    c = Clearance.of_field(FieldSpec(no_fly=(SQUARE,)))  # the square's top edge at y = 13
    assert leg_problems(np.array([[20.0, 14.0], [45.0, 14.0]]), c) == []
    (kind, i, msg), = leg_problems(np.array([[20.0, 13.999], [45.0, 13.999]]), c)
    assert (kind, i) == ("leg", 0) and "0.999 m of field.no_fly[0]" in msg
    # the oracle agrees on both
    assert LineString([(20, 14), (45, 14)]).distance(ShapelyPolygon(SQUARE)) == 1.0


def _too_close_mission(tmp_path):
    """A mission folder whose path passes 0.6 m from the square zone (inside its 1 m)."""
    wps = np.array([[30.0, 14.0, 10.0], [36.6, 9.0, 10.0], [30.0, 4.0, 10.0]])
    traj = ClosedFormMinSnap().solve(wps, np.array([8.0, 8.0])).trajectory
    scen = Scenario(field=FieldSpec(boundary=L_SHAPE, no_fly=(SQUARE,)),
                    start=StartState(traj(np.array([0.0]))[0]), budget_s=traj.duration)  # fmt: skip
    folder = tmp_path / "m"
    folder.mkdir()
    traj.save(folder / "trajectory.npz")
    summary = {"formulation": "test", "seed": 0, "budget_s": traj.duration,
               "images": len(image_positions(traj, scen.camera.period_s, traj.duration)),
               "scenario": scenario_io.dumps(scen)}  # fmt: skip
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


@pytest.mark.parametrize("fmt", ["qgc", "geojson"])
def test_an_export_that_cannot_keep_the_clearance_is_refused(tmp_path, capsys, monkeypatch, fmt):
    folder = _too_close_mission(tmp_path)
    files = {str(p.relative_to(tmp_path)): p.read_bytes() for p in folder.iterdir()}
    case = Case(
        f"export-too-close-{fmt}",
        ["export", "m", "--format", fmt, "--origin=47.397742,8.545594,488", "--out", "m.out"],
        words=("clearance", "field.no_fly[0]", "1 m clear"),
    )
    run_case(case, tmp_path, capsys, monkeypatch, files=files)


def test_export_acceptance_radius_is_validated(tmp_path, capsys, monkeypatch):
    folder = _too_close_mission(tmp_path)
    files = {str(p.relative_to(tmp_path)): p.read_bytes() for p in folder.iterdir()}
    case = Case(
        "export-radius-negative",
        ["export", "m", "--origin=47.4,8.5", "--acceptance-radius", "-1", "--out", "m.plan"],
        words=("--acceptance-radius", "-1"),
    )
    run_case(case, tmp_path, capsys, monkeypatch, files=files)


def test_a_narrow_cameras_lawnmower_keeps_a_clearance_wider_than_half_its_footprint():
    """A 30° camera at the lawnmower's 8.66 m sees 2.32 m either side, less than a 2.5 m
    clearance: the lanes start at the clearance, not half a footprint in (which lay
    outside the flight box, and the mission could not be planned: found by the slow
    tier's random scenarios), are at most a footprint apart, and the flight keeps the
    clearance on dense sampling."""
    from ipp_opt import Camera
    from ipp_opt.planning.flyable import flight_box

    f = FieldSpec(size_x=15.0, size_y=15.0, clearance_m=2.5)
    scen = Scenario(field=f, camera=Camera(fov_x_deg=30.0, fov_y_deg=30.0), budget_s=60.0,
                    start=StartState(np.array([2.5, 2.5, 5.0])))  # fmt: skip
    mower = formulations.get("lawnmower")
    corners = mower.corners(scen)
    half = float(scen.camera.half_extent(mower.altitude)[1])
    assert half < 2.5
    assert corners[:, :2].min() == pytest.approx(2.5)
    assert corners[:, :2].max() == pytest.approx(12.5)
    ys = np.unique(np.round(corners[:, 1], 9))
    assert np.all(np.diff(ys) <= 2 * half + 1e-9)
    result = run_mission(scen, mower, seed=0)
    lo, hi = flight_box(scen)
    p = result.trajectory(np.linspace(0, result.trajectory.duration, DENSE))
    assert np.all(p >= lo - SAMPLE_TOL_M) and np.all(p <= hi + SAMPLE_TOL_M)
    # the default clearance, less than half a footprint, leaves the seed's lanes as they were
    seed = Scenario()
    h = float(seed.camera.half_extent(mower.altitude)[0])
    assert mower.corners(seed)[0, :2] == pytest.approx([h, h])
