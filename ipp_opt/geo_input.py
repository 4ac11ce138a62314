"""Georeferenced field input: a field drawn in QGIS or Google Earth (GeoJSON or KML,
WGS 84 longitude and latitude) as a :class:`~ipp_opt.field.FieldSpec` in the field
frame's metres, with the :class:`~ipp_opt.geodesy.FieldFrame` that places it.

What is read (docs/field_input.md):

* **Polygons only.** Each Polygon (a GeoJSON Feature's geometry, a bare Polygon, a
  MultiPolygon of exactly one polygon; a KML Placemark's Polygon) is the field or a
  no-fly zone. Points and lines (markers, paths: e.g. the path and images of an
  ``ipp-opt export --format geojson``) are ignored; a MultiPolygon of several polygons,
  a GeometryCollection or a KML Placemark with several Polygons is refused.
* **Roles.** A polygon is a no-fly zone when marked so, the field when marked so or
  when it is the only polygon not marked. Marks (case, spaces, ``-`` and ``_`` do not
  matter): a property (GeoJSON) or ExtendedData ``Data`` / ``SimpleData`` (KML) named
  ``ipp_opt``, ``role``, ``zone``, ``kind`` or ``type`` whose value is ``no-fly``
  (also ``nofly``, ``no fly zone``, ``exclusion``, ``exclude``, ``keep out``) or ``field``
  (also ``boundary``, ``inclusion``); a boolean ``no_fly = true``; or a name
  (``name`` property, KML ``<name>``) that starts with ``no-fly``, ``exclusion`` or
  ``keep out``. An unknown value under ``ipp_opt`` or ``role`` is refused; under the
  other keys it is not a mark. Two fields, or a polygon that is neither the field nor
  marked as a zone, are refused.
* **Holes** of the field polygon become no-fly zones (the UAV keeps out; the camera
  still maps them); a zone with a hole is refused.
* **Coordinates** are WGS 84 ``longitude, latitude[, altitude]`` (RFC 7946; KML's
  order too); a GeoJSON ``crs`` member other than WGS 84 (CRS84, EPSG:4326) is
  refused, and so is a latitude outside [-90, 90] (longitude and latitude swapped?).
* **The field frame.** Points go to east-north-up metres about an origin (pymap3d, WGS
  84). Given an origin, every point must lie east and north of it (the field frame has
  its origin at the south-west corner, coordinates >= 0). Without one, the origin is the
  south-west corner of the polygons' east-north bounding box (on the ground, altitude
  0 unless given), so the grid is as small as the field allows. Vertices are rounded to
  the millimetre; the grid (``size_x``, ``size_y``) is the bounding box rounded up to
  whole cells.
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ipp_opt.field import FieldSpec
from ipp_opt.geodesy import FieldFrame

__all__ = ["MAX_FIELD_FILE_BYTES", "GeoField", "local_field", "read_field"]

MAX_FIELD_FILE_BYTES = 50_000_000
"""Largest GeoJSON or KML file read (a field's outline is a few kB)."""

_NO_FLY = {"nofly", "noflyzone", "noflyarea", "exclusion", "exclusionzone", "exclude", "keepout"}
_FIELD = {"field", "boundary", "inclusion", "include"}
_STRICT_KEYS = ("ipp_opt", "ippopt", "role")
_LOOSE_KEYS = ("zone", "kind", "type")
_NAME_PREFIXES = ("nofly", "exclusion", "keepout")
_WGS84_CRS = {"urn:ogc:def:crs:ogc:1.3:crs84", "urn:ogc:def:crs:ogc::crs84", "ogc:crs84",
              "crs84", "epsg:4326", "urn:ogc:def:crs:epsg::4326"}  # fmt: skip
_SNAP_DIGITS = 3  # vertices rounded to the millimetre
_ORIGIN_TOL_M = 1e-3  # a given origin may lie this far inside the field's west/south edge


@dataclass(frozen=True, eq=False)
class GeoField:
    """A field and its no-fly zones in WGS 84.

    Attributes
    ----------
    boundary : (P, 2) array
        The field's outer ring, ``[longitude, latitude]`` degrees, not closed.
    zones : tuple of (Q, 2) arrays
        No-fly zones (marked polygons, then the field's holes), the same way.
    source : str
        The file (for messages).
    """

    boundary: np.ndarray
    zones: tuple
    source: str


def _norm(text) -> str:
    return re.sub(r"[^a-z0-9]", "", str(text).lower())


def _role(props: dict, where: str) -> str | None:
    """``"field"``, ``"no_fly"`` or None (unmarked) from a feature's properties."""
    lowered = {_norm(k): v for k, v in props.items()}
    for key in ("nofly", "noflyzone"):
        if lowered.get(key) is True:
            return "no_fly"
    for key in _STRICT_KEYS + _LOOSE_KEYS:
        if key not in lowered or lowered[key] is None:
            continue
        value = _norm(lowered[key])
        if value in _NO_FLY:
            return "no_fly"
        if value in _FIELD:
            return "field"
        if key in _STRICT_KEYS:
            raise ValueError(
                f"{where}: {key} = {lowered[key]!r} is not a role; expected 'field' or 'no-fly'"
            )
    name = lowered.get("name")
    if isinstance(name, str) and _norm(name).startswith(_NAME_PREFIXES):
        return "no_fly"
    return None


def _ring(coords, where: str) -> np.ndarray:
    """(N, 2) ``[lon, lat]`` of a ring's positions, not closed, checked."""
    if not isinstance(coords, list) or not all(isinstance(p, list) for p in coords):
        raise ValueError(f"{where} must be an array of [longitude, latitude] positions")
    pts = []
    for i, p in enumerate(coords):
        if len(p) not in (2, 3) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in p
        ):
            raise ValueError(f"{where}[{i}] must be [longitude, latitude(, altitude)], got {p!r}")
        lon, lat = float(p[0]), float(p[1])
        if not (math.isfinite(lon) and math.isfinite(lat)):
            raise ValueError(f"{where}[{i}] must be finite, got {p!r}")
        if not -90.0 <= lat <= 90.0:
            raise ValueError(
                f"{where}[{i}]: latitude {lat!r} lies outside [-90, 90]; positions are "
                "[longitude, latitude] (are they swapped?)"
            )
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"{where}[{i}]: longitude {lon!r} lies outside [-180, 180]")
        pts.append((lon, lat))
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    if len(pts) < 3:
        raise ValueError(f"{where} must have at least 3 distinct positions, got {len(pts)}")
    return np.array(pts)


def _assign(polygons: list, source: str) -> GeoField:
    """The field and the zones from ``(where, role, rings)`` triples."""
    if not polygons:
        raise ValueError(f"{source}: no polygon found (the field must be a Polygon)")
    fields = [p for p in polygons if p[1] == "field"]
    unmarked = [p for p in polygons if p[1] is None]
    if len(fields) > 1:
        raise ValueError(
            f"{source}: two fields ({fields[0][0]} and {fields[1][0]} are marked 'field'); "
            "one file holds one field"
        )
    if not fields:
        fields, unmarked = unmarked[:1], unmarked[1:]
    if not fields:
        raise ValueError(
            f"{source}: every polygon is marked as a no-fly zone; mark the field's "
            "(or leave it unmarked)"
        )
    if unmarked:
        raise ValueError(
            f"{source}: two fields ({fields[0][0]} and {unmarked[0][0]} are not marked as "
            'no-fly zones); mark zones with "ipp_opt": "no-fly" (KML: a name starting with '
            "'no-fly' or ExtendedData ipp_opt = no-fly)"
        )
    where, _, rings = fields[0]
    zones = []
    for zwhere, role, zrings in polygons:
        if role == "no_fly":
            if len(zrings) > 1:
                raise ValueError(f"{source}: {zwhere}: a no-fly zone with a hole is not supported")
            zones.append(zrings[0])
    return GeoField(rings[0], tuple(zones) + tuple(rings[1:]), source)


# ----------------------------------------------------------------------------- GeoJSON


def _check_crs(doc: dict, source: str) -> None:
    crs = doc.get("crs")
    if crs is None:
        return
    name = crs.get("properties", {}).get("name") if isinstance(crs, dict) else None
    if not isinstance(name, str) or name.strip().lower() not in _WGS84_CRS:
        shown = name if isinstance(name, str) else crs
        raise ValueError(
            f"{source}: crs is {shown!r}; only WGS 84 longitude and latitude (RFC 7946, "
            "CRS84 / EPSG:4326) is read: reproject the file to EPSG:4326"
        )


def _geojson_polygon(geom, where: str) -> list | None:
    """The rings of a Polygon (or one-polygon MultiPolygon); None for points and lines."""
    if not isinstance(geom, dict) or "type" not in geom:
        raise ValueError(f"{where} must be a GeoJSON geometry object, got {geom!r:.60}")
    kind, coords = geom["type"], geom.get("coordinates")
    if kind in ("Point", "MultiPoint", "LineString", "MultiLineString"):
        return None
    if kind == "MultiPolygon":
        if not isinstance(coords, list) or len(coords) != 1:
            n = len(coords) if isinstance(coords, list) else coords
            raise ValueError(
                f"{where}: a MultiPolygon of {n} polygons; give one feature per polygon "
                "(the field and each no-fly zone)"
            )
        kind, coords, where = "Polygon", coords[0], f"{where}.coordinates[0]"
    else:
        where = f"{where}.coordinates"
    if kind != "Polygon":
        raise ValueError(f"{where}: a {kind}; only Polygons are read (points and lines ignored)")
    if not isinstance(coords, list) or not coords:
        raise ValueError(f"{where} must be an array of rings")
    return [_ring(r, f"{where}[{i}]") for i, r in enumerate(coords)]


def _geojson(text: str, source: str) -> GeoField:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or "type" not in doc:
        raise ValueError(f"{source}: not a GeoJSON object (no 'type')")
    _check_crs(doc, source)
    if doc["type"] == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise ValueError(f"{source}: features must be an array")
        items = [(f"features[{i}]", f) for i, f in enumerate(features)]
    elif doc["type"] == "Feature":
        items = [("feature", doc)]
    else:
        items = [("geometry", {"type": "Feature", "geometry": doc, "properties": {}})]
    polygons = []
    for where, feature in items:
        if not isinstance(feature, dict) or feature.get("type") != "Feature":
            raise ValueError(f"{source}: {where} is not a GeoJSON Feature")
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise ValueError(f"{source}: {where}.properties must be an object")
        rings = _geojson_polygon(feature.get("geometry"), f"{where}.geometry")
        if rings is not None:
            polygons.append((where, _role(props, f"{where}.properties"), rings))
    return _assign(polygons, source)


# ----------------------------------------------------------------------------- KML


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _children(el, name: str) -> list:
    return [c for c in el if _local(c.tag) == name]


def _descendants(el, name: str) -> list:
    return [c for c in el.iter() if _local(c.tag) == name]


def _kml_ring(boundary, where: str) -> np.ndarray:
    coords = _descendants(boundary, "coordinates")
    if len(coords) != 1:
        raise ValueError(f"{where} must hold one LinearRing with coordinates")
    pts = []
    for i, tup in enumerate((coords[0].text or "").split()):
        try:
            pts.append([float(v) for v in tup.split(",")])
        except ValueError:
            raise ValueError(f"{where}: coordinate {i} {tup!r} is not lon,lat[,alt]") from None
    return _ring(pts, where)


def _kml_props(placemark) -> dict:
    props = {}
    for name in _children(placemark, "name"):
        props["name"] = (name.text or "").strip()
    for data in _descendants(placemark, "Data"):
        values = _children(data, "value")
        if data.get("name") and values:
            props[data.get("name")] = (values[0].text or "").strip()
    for data in _descendants(placemark, "SimpleData"):
        if data.get("name"):
            props[data.get("name")] = (data.text or "").strip()
    return props


def _kml(text: str, source: str) -> GeoField:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"{source}: not valid XML (KML): {exc}") from None
    if _local(root.tag) != "kml":
        raise ValueError(f"{source}: not KML (root element <{_local(root.tag)}>)")
    polygons = []
    for i, placemark in enumerate(_descendants(root, "Placemark")):
        props = _kml_props(placemark)
        where = f"Placemark[{i}]" + (f" {props['name']!r}" if props.get("name") else "")
        shapes = _descendants(placemark, "Polygon")
        if not shapes:
            continue  # a Point (marker) or a path
        if len(shapes) > 1:
            raise ValueError(
                f"{source}: {where} holds {len(shapes)} Polygons; give one Placemark per "
                "polygon (the field and each no-fly zone)"
            )
        outer = _children(shapes[0], "outerBoundaryIs")
        if len(outer) != 1:
            raise ValueError(f"{source}: {where}: a Polygon needs one outerBoundaryIs")
        rings = [_kml_ring(outer[0], f"{where} outerBoundaryIs")]
        for k, inner in enumerate(_children(shapes[0], "innerBoundaryIs")):
            rings.append(_kml_ring(inner, f"{where} innerBoundaryIs[{k}]"))
        polygons.append((where, _role(props, where), rings))
    return _assign(polygons, source)


def read_field(path) -> GeoField:
    """The field and no-fly zones of a GeoJSON (``.geojson``, ``.json``) or KML
    (``.kml``) file; every problem raises one ``ValueError`` naming the file."""
    path = Path(path)
    source = str(path)
    suffix = path.suffix.lower()
    if suffix == ".kmz":
        raise ValueError(f"{source}: a KMZ archive; unzip it and give the .kml inside")
    if suffix not in (".geojson", ".json", ".kml"):
        raise ValueError(f"{source}: expected a .geojson, .json or .kml file")
    try:
        if path.stat().st_size > MAX_FIELD_FILE_BYTES:
            raise ValueError(f"{source}: larger than {MAX_FIELD_FILE_BYTES:,} bytes")
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValueError(f"field file {source!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"field file {source!r} cannot be read: {exc}") from None
    try:
        return _kml(text, source) if suffix == ".kml" else _geojson(text, source)
    except ValueError as exc:
        if str(exc).startswith(source):
            raise
        raise ValueError(f"{source}: {exc}") from None


# ----------------------------------------------------------------------------- local metres


def _enu(frame: FieldFrame, lonlat: np.ndarray) -> np.ndarray:
    """(N, 2) east, north (m) about ``frame``'s origin of ``[lon, lat]`` points (on the
    origin's height)."""
    alt = np.full(len(lonlat), frame.altitude_amsl)
    return frame.from_geodetic(lonlat[:, 1], lonlat[:, 0], alt)[:, :2]


def _south_west_origin(points: np.ndarray, altitude: float) -> FieldFrame:
    """The frame whose origin is the south-west corner of ``points``' (lon, lat) bounding
    box in its own east-north coordinates (a few fixed-point steps: the axes turn with
    the origin by the meridians' convergence)."""
    frame = FieldFrame(float(points[0, 1]), float(points[0, 0]), altitude)
    for _ in range(10):
        lo = _enu(frame, points).min(axis=0)
        if lo.min() >= -1e-9 and lo.max() <= 1e-6:
            break
        lat, lon, _ = frame.to_geodetic([[lo[0], lo[1], 0.0]])
        frame = FieldFrame(float(lat[0]), float(lon[0]), altitude)
    return frame


def local_field(geo: GeoField, origin: FieldFrame | None = None, cell_size: float = 0.5,
                altitude: float = 0.0) -> tuple[FieldSpec, FieldFrame]:  # fmt: skip
    """The field in the field frame and the frame that places it.

    Parameters
    ----------
    geo : GeoField
    origin : FieldFrame, optional
        The field frame's origin (heading 0: x east, y north); every point must lie
        east and north of it. None: the south-west corner of the field's east-north
        bounding box, at ``altitude`` (m AMSL).
    cell_size : float, metres
        The grid's cell; ``size_x`` and ``size_y`` are the bounding box rounded up to it.

    Returns
    -------
    field : FieldSpec
        Boundary and zones in metres (rounded to the millimetre), on a grid covering them.
    frame : FieldFrame
    """
    points = np.vstack([geo.boundary, *geo.zones])
    if origin is None:
        frame = _south_west_origin(points, altitude)
    elif origin.heading_deg != 0.0:
        raise ValueError(f"{geo.source}: the origin's heading must be 0 (x east, y north)")
    else:
        frame = origin
    rings = [_enu(frame, r) for r in (geo.boundary, *geo.zones)]
    lo = np.vstack(rings).min(axis=0)
    if lo.min() < -_ORIGIN_TOL_M:
        side = "west" if lo[0] < -_ORIGIN_TOL_M else "south"
        raise ValueError(
            f"{geo.source}: the field reaches {-lo.min():.3f} m {side} of the origin "
            f"({frame.latitude}, {frame.longitude}); the field frame's origin is its "
            "south-west corner: give an origin south-west of the field, or none"
        )
    rings = [np.maximum(np.round(r, _SNAP_DIGITS), 0.0) for r in rings]
    hi = np.vstack(rings).max(axis=0)
    c = float(cell_size)
    sizes = [max(1, math.ceil(h / c - 1e-9)) * c for h in hi]
    try:
        field = FieldSpec(sizes[0], sizes[1], c, boundary=rings[0], no_fly=tuple(rings[1:]))
    except ValueError as exc:
        raise ValueError(f"{geo.source}: {exc}") from None
    for i, r in enumerate(rings):  # the file's edges are straight in lon/lat, ours in metres
        what = f"{geo.source}: " + ("the field" if i == 0 else f"no-fly zone {i - 1}")
        frame.check_lonlat_lines(r, what, closed=True)
    return field, frame
