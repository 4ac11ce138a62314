"""Georeferenced field input (``ipp_opt.geo_input``, ``ipp-opt scenario --field``) and the
export's use of the scenario's ``[geo]`` origin.

The round trip is checked independently of :class:`FieldFrame`: the file's longitudes
and latitudes and the exported ones all go to east-north metres about one fixed point
with pymap3d's ``geodetic2enu``, and are compared there (within 0.1 m).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from ipp_opt import scenario_io
from ipp_opt.cli import main
from ipp_opt.geo_input import local_field, read_field
from ipp_opt.geodesy import FieldFrame

ROUND_TRIP_TOL_M = 0.1
REF = (47.3977, 8.5456)  # the fixed point the comparisons are made about
FIELD = [[8.5450, 47.3970], [8.5462, 47.3969], [8.5463, 47.3976], [8.5455, 47.3979],
         [8.5449, 47.3975]]  # fmt: skip  lon, lat: ~105 x 110 m
POND = [[8.5454, 47.3973], [8.5456, 47.3973], [8.5455, 47.3974]]  # a hole: a zone
PYLON = [[8.5458, 47.3971], [8.5459, 47.3971], [8.5459, 47.3972], [8.5458, 47.3972]]


def closed(ring):
    return [*ring, ring[0]]


def feature(rings, **props):
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "Polygon", "coordinates": [closed(r) for r in rings]}}  # fmt: skip


def collection(*features, **extra):
    return {"type": "FeatureCollection", "features": list(features), **extra}


def write(path: Path, doc) -> Path:
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def enu(lonlat) -> np.ndarray:
    """(N, 2) east, north metres about REF of (N, 2) [lon, lat] (pymap3d directly)."""
    a = np.asarray(lonlat, dtype=float)
    e, n, _ = pymap3d.geodetic2enu(a[:, 1], a[:, 0], 0.0 * a[:, 0], *REF, 0.0)
    return np.column_stack([e, n])


def same_ring(got, want, tol=ROUND_TRIP_TOL_M):
    """The same vertices in the same cyclic order, either direction, any start."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, (got.shape, want.shape)
    errs = [np.abs(np.roll(g, -k, axis=0) - want).max()
            for g in (got, got[::-1]) for k in range(len(want))]  # fmt: skip
    assert min(errs) <= tol, f"vertices differ by {min(errs):.3g} m"


@pytest.fixture(scope="module")
def field_file(tmp_path_factory) -> Path:
    doc = collection(feature([FIELD, POND], name="Chlosterfeld"),
                     feature([PYLON], ipp_opt="no-fly"))  # fmt: skip
    return write(tmp_path_factory.mktemp("geo") / "field.geojson", doc)


def test_local_field_is_east_north_metres_from_the_south_west_corner(field_file):
    field, frame = local_field(read_field(field_file), cell_size=0.5)
    assert frame.heading_deg == 0.0
    pts = np.vstack([field.boundary, *field.no_fly])
    assert pts.min(axis=0) == pytest.approx([0.0, 0.0], abs=1e-3)  # the SW corner
    assert pts.max(axis=0)[0] <= field.size_x < pts.max(axis=0)[0] + 0.5
    assert pts.max(axis=0)[1] <= field.size_y < pts.max(axis=0)[1] + 0.5
    assert len(field.no_fly) == 2  # the pylon, then the field's hole
    # back to geodetic with the frame, then to ENU about REF with pymap3d: the file's points
    for ring, want in zip((field.boundary, *field.no_fly), (FIELD, PYLON, POND), strict=True):
        xyz = np.column_stack([np.array(ring), np.zeros(len(ring))])
        lat, lon, _ = frame.to_geodetic(xyz)
        same_ring(enu(np.column_stack([lon, lat])), enu(want), tol=0.005)


def test_given_origin_shifts_the_field(field_file):
    auto, frame = local_field(read_field(field_file))
    lat, lon, _ = frame.to_geodetic([[-10.0, -20.0, 0.0]])  # 10 m west, 20 m south
    given, g = local_field(read_field(field_file), FieldFrame(lat[0], lon[0]))
    assert (g.latitude, g.longitude) == (lat[0], lon[0])
    np.testing.assert_allclose(np.array(given.boundary), np.array(auto.boundary) + [10, 20],
                               atol=0.01)  # fmt: skip
    lat, lon, _ = frame.to_geodetic([[30.0, -5.0, 0.0]])  # east of the field's west edge
    with pytest.raises(ValueError, match=r"field\.geojson: the field reaches .* m west"):
        local_field(read_field(field_file), FieldFrame(lat[0], lon[0]))


def test_kml_reads_the_same_field(field_file, tmp_path):
    def coords(ring):
        return " ".join(f"{lon},{lat},0" for lon, lat in closed(ring))

    kml = f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2"><Document>
 <Placemark><name>home</name><Point><coordinates>8.5455,47.3972,0</coordinates></Point></Placemark>
 <Placemark><name>Chlosterfeld</name><Polygon>
  <outerBoundaryIs><LinearRing><coordinates>{coords(FIELD)}</coordinates></LinearRing></outerBoundaryIs>
  <innerBoundaryIs><LinearRing><coordinates>{coords(POND)}</coordinates></LinearRing></innerBoundaryIs>
 </Polygon></Placemark>
 <Placemark><name>pylon</name><ExtendedData><Data name="role"><value>No Fly</value></Data>
  </ExtendedData><Polygon><outerBoundaryIs><LinearRing><coordinates>{coords(PYLON)}
  </coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>
</Document></kml>"""
    a, fa = local_field(read_field(field_file))
    b, fb = local_field(read_field(write(tmp_path / "f.kml", kml)))
    assert a == b and fa == fb


@pytest.mark.parametrize(
    "props",
    [{"ipp_opt": "no-fly"}, {"role": "no_fly"}, {"ipp_opt": "NoFly"}, {"no_fly": True},
     {"name": "No-fly: pylon"}, {"type": "exclusion"}, {"kind": "no-fly"},
     {"ROLE": "keep out"}],
    ids=lambda p: json.dumps(p),
)  # fmt: skip
def test_zone_marks(tmp_path, props):
    doc = collection(feature([FIELD]), feature([PYLON], **props))
    geo = read_field(write(tmp_path / "f.geojson", doc))
    assert len(geo.zones) == 1
    same_ring(enu(geo.zones[0]), enu(PYLON), tol=0.0)


def test_the_field_may_be_marked_and_points_and_lines_are_ignored(tmp_path):
    line = {"type": "Feature", "properties": {},
            "geometry": {"type": "LineString", "coordinates": FIELD[:2]}}  # fmt: skip
    doc = collection(feature([PYLON], ipp_opt="no-fly"), line, feature([FIELD], role="field"))
    geo = read_field(write(tmp_path / "f.geojson", doc))
    same_ring(enu(geo.boundary), enu(FIELD), tol=0.0)
    bare = read_field(write(tmp_path / "g.json", feature([FIELD])["geometry"]))
    same_ring(enu(bare.boundary), enu(FIELD), tol=0.0)


def fly(folder: Path, scenario_text: str) -> Path:
    """A short mission folder (``ipp-opt mission``, no lawnmower reference)."""
    (folder / "s.toml").write_text(scenario_text)
    argv = ["mission", "--scenario", str(folder / "s.toml"), "--formulation",
            "information-none", "--out", str(folder / "m"), "--no-reference", "--quiet"]
    assert main(argv) == 0
    return folder / "m"


@pytest.fixture(scope="module")
def geo_mission(field_file, tmp_path_factory):
    """GeoJSON in -> ``ipp-opt scenario --field`` -> a 5 s mission on it."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["scenario", "--field", str(field_file), "--cell-size", "1"]) == 0
    text = out.getvalue().replace("budget_s = 300.0", "budget_s = 5.0")
    return fly(tmp_path_factory.mktemp("geomission"), text)


def test_geojson_field_to_mission_to_exports_round_trip(geo_mission, tmp_path):
    """GeoJSON in -> scenario -> mission -> .plan and GeoJSON out: the same polygons."""
    scenario = scenario_io.load(geo_mission.parent / "s.toml")
    assert scenario.geo is not None and scenario.field.boundary is not None
    for fmt in ("qgc", "geojson"):  # no --origin: the scenario's [geo] origin
        assert main(["export", str(geo_mission), "--format", fmt,
                     "--out", str(tmp_path / f"out.{fmt}")]) == 0  # fmt: skip
    fence = json.loads((tmp_path / "out.qgc").read_text())["geoFence"]["polygons"]
    rings = [np.array(p["polygon"])[:, ::-1] for p in fence]  # [lat, lon] -> [lon, lat]
    assert [p["inclusion"] for p in fence] == [True, False, False]
    for got, want in zip(rings, (FIELD, PYLON, POND), strict=True):
        same_ring(enu(got), enu(want))
    doc = json.loads((tmp_path / "out.geojson").read_text())
    polys = [f["geometry"]["coordinates"][0][:-1] for f in doc["features"]
             if f["geometry"]["type"] == "Polygon"]  # fmt: skip
    for got, want in zip(polys, (FIELD, PYLON, POND), strict=True):
        same_ring(enu(got), enu(want))
    # the exported GeoJSON (path, images, field, zones) reads back as the same field
    again, _ = local_field(read_field(tmp_path / "out.geojson"))
    same_ring(again.boundary, scenario.field.boundary, tol=0.01)


def test_export_origin_precedence(geo_mission, tmp_path, capsys):
    geo = scenario_io.load(geo_mission.parent / "s.toml").geo
    same = f"--origin={geo.latitude!r},{geo.longitude!r},{geo.altitude_amsl!r}"
    export = ["export", str(geo_mission), "--format", "csv"]
    assert main([*export, same, "--out", str(tmp_path / "a.csv")]) == 0
    capsys.readouterr()
    assert main([*export, "--origin=47.0,8.0", "--out", str(tmp_path / "b.csv")]) == 2
    err = capsys.readouterr().err
    assert "differs from the [geo] origin" in err and len(err.strip().splitlines()) == 1
    assert main([*export, "--heading", "10", "--out", str(tmp_path / "c.csv")]) == 2
    assert "--heading 10 differs" in capsys.readouterr().err
    assert not (tmp_path / "b.csv").exists() and not (tmp_path / "c.csv").exists()


def test_export_without_any_origin_is_refused(tmp_path, capsys):
    mission = fly(tmp_path, "budget_s = 5.0\n")
    capsys.readouterr()
    assert main(["export", str(mission), "--out", str(tmp_path / "x.plan")]) == 2
    assert "--origin is required" in capsys.readouterr().err


# ----------------------------------------------------------------------------- hostile files

HOSTILE = {
    "bad-json": ("f.geojson", '{"type": "FeatureCollection", "features": [', "not valid JSON"),
    "no-polygon": ("f.geojson", collection(), "no polygon found"),
    "two-fields": ("f.geojson", collection(feature([FIELD]), feature([PYLON])), "two fields"),
    "two-marked": ("f.geojson", collection(feature([FIELD], role="field"),
                                           feature([PYLON], role="field")), "two fields"),
    "wrong-crs": ("f.geojson", collection(feature([FIELD]), crs={"type": "name", "properties": {
        "name": "urn:ogc:def:crs:EPSG::2056"}}), "crs is 'urn:ogc:def:crs:EPSG::2056'"),
    "swapped": ("f.geojson", collection(feature([[[30.5, 120.1], [30.5, 120.2], [30.6, 120.2]]])),
                "latitude 120.1 lies outside [-90, 90]; positions are [longitude, latitude]"),
    "multipolygon": ("f.geojson", collection({"type": "Feature", "properties": {}, "geometry": {
        "type": "MultiPolygon", "coordinates": [[closed(FIELD)], [closed(PYLON)]]}}),
        "MultiPolygon of 2 polygons"),
    "zone-with-hole": ("f.geojson", collection(feature([FIELD]), feature([FIELD, POND],
                                               ipp_opt="no-fly")), "no-fly zone with a hole"),
    "bad-role": ("f.geojson", collection(feature([FIELD], ipp_opt="maybe")), "is not a role"),
    "all-zones": ("f.geojson", collection(feature([FIELD], ipp_opt="no-fly")),
                  "every polygon is marked"),
    "short-ring": ("f.geojson", collection(feature([FIELD[:2]])), "at least 3 distinct"),
    "self-intersecting": ("f.geojson", collection(feature([[FIELD[0], FIELD[2], FIELD[1],
                                                            FIELD[3]]])), "field.boundary"),
    "too-large": ("f.geojson", collection(feature([[[8.50, 47.30], [8.56, 47.30],
                                                    [8.56, 47.35], [8.50, 47.35]]])), "cells"),
    "too-heavy": ("f.geojson", collection(feature([[[8.50, 47.30], [8.515, 47.30],
                                                    [8.515, 47.31], [8.50, 47.31]]])), "GB"),
    "bad-xml": ("f.kml", "<kml><Document>", "not valid XML"),
    "not-kml": ("f.kml", "<gpx></gpx>", "not KML"),
    "kml-two-polygons": ("f.kml", """<kml><Placemark><MultiGeometry>
        <Polygon><outerBoundaryIs><LinearRing><coordinates>0,0 1,0 1,1 0,0</coordinates>
        </LinearRing></outerBoundaryIs></Polygon><Polygon><outerBoundaryIs><LinearRing>
        <coordinates>0,0 1,0 1,1 0,0</coordinates></LinearRing></outerBoundaryIs></Polygon>
        </MultiGeometry></Placemark></kml>""", "holds 2 Polygons"),
    "kml-bad-coordinate": ("f.kml", """<kml><Placemark><Polygon><outerBoundaryIs><LinearRing>
        <coordinates>0,0 1,x 1,1 0,0</coordinates></LinearRing></outerBoundaryIs></Polygon>
        </Placemark></kml>""", "is not lon,lat"),
    "kmz": ("f.kmz", "PK", "unzip it"),
    "wrong-suffix": ("f.shp", "", "expected a .geojson"),
}  # fmt: skip


@pytest.mark.parametrize("case", HOSTILE, ids=list(HOSTILE))
def test_hostile_field_files_are_one_line_errors(tmp_path, capsys, case):
    name, doc, needle = HOSTILE[case]
    path = write(tmp_path / name, doc)
    assert main(["scenario", "--field", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and needle in err, err


def test_missing_file_and_misplaced_options(tmp_path, capsys):
    assert main(["scenario", "--field", str(tmp_path / "nope.geojson")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["scenario", "--default", "--origin", "47,8"]) == 2
    assert "--origin and --cell-size go with --field" in capsys.readouterr().err


def test_from_a_gis_polygon_one_command_each_to_a_plan_that_keeps_its_margin(
    field_file, tmp_path
):
    """The issue's "done": a field drawn in a GIS -> ``scenario --field`` -> ``mission`` ->
    ``export --format qgc``, and every leg of the plan, as an autopilot flies it (straight
    lines between waypoints), keeps the 1 m clearance inside the field and off both zones
    — measured by shapely on the waypoints brought back to metres by pymap3d, not by the
    project's own geometry or frame code."""
    import contextlib
    import io

    from shapely.geometry import LineString
    from shapely.geometry import Polygon as ShapelyPolygon

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["scenario", "--field", str(field_file), "--cell-size", "1"]) == 0
    text = out.getvalue().replace("budget_s = 300.0", "budget_s = 40.0")
    (tmp_path / "s.toml").write_text(text)
    assert main(["mission", "--scenario", str(tmp_path / "s.toml"), "--formulation",
                 "information-none", "--out", str(tmp_path / "m"), "--no-reference",
                 "--quiet"]) == 0  # fmt: skip
    assert main(["export", str(tmp_path / "m"), "--format", "qgc", "--acceptance-radius",
                 "0.5", "--out", str(tmp_path / "m.plan")]) == 0  # fmt: skip
    scenario = scenario_io.load(tmp_path / "s.toml")
    origin = scenario.geo
    items = json.loads((tmp_path / "m.plan").read_text())["mission"]["items"]
    wps = np.array([i["params"][4:6] for i in items if i["command"] == 16])  # lat, lon
    e, n, _ = pymap3d.geodetic2enu(wps[:, 0], wps[:, 1], 0.0 * wps[:, 0], origin.latitude,
                                   origin.longitude, 0.0)  # fmt: skip
    assert len(wps) >= 3
    legs = LineString(np.column_stack([e, n]))
    outline = ShapelyPolygon(scenario.field.boundary)
    margin = scenario.field.clearance_m
    assert margin == 1.0
    assert outline.contains(legs)
    assert legs.distance(outline.exterior) >= margin - 1e-3  # mm: the lat/lon round trip
    for zone in scenario.field.no_fly:
        assert legs.distance(ShapelyPolygon(zone)) >= margin - 1e-3
