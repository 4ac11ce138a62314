"""GeoJSON (RFC 7946) of a path, its images and the field, for GIS tools.

A ``FeatureCollection`` of

* the path: a ``LineString`` through the same points as the QGroundControl export
  (knots, images and enough points in between that straight lines stay within the
  tolerance of the polynomial);
* one ``Point`` per image, with properties ``time_s``, ``altitude_m`` (above the
  origin, i.e. home) and ``altitude_amsl_m``;
* the field boundary: a ``Polygon`` whose one ring is closed (first point repeated
  last) and counter-clockwise (RFC 7946's right-hand rule), on the ground;
* one ``Polygon`` per no-fly zone (``kind`` ``"no-fly"``, ``index``), rings as the
  field's.

Positions are ``[longitude, latitude, altitude]`` (RFC 7946 order: longitude first),
degrees WGS 84; the altitude is the origin's altitude plus the height above it (see
``docs/export.md`` on datums). Polygons are ``[longitude, latitude]``.

**The antimeridian.** A geometry that crosses ±180° longitude is cut there (RFC 7946
§3.1.9): the path becomes a ``MultiLineString`` whose parts end and start at the crossing
(``[180, lat]`` on the west side, ``[-180, lat]`` on the east, the crossing's latitude,
altitude and time interpolated along the straight leg in longitude), with ``time_s`` one
list per part; a polygon becomes a ``MultiPolygon`` of its pieces on either side (each a
closed counter-clockwise ring). **Poles and long edges.** Every edge is checked against
its straight line in longitude and latitude (:meth:`FieldFrame.check_lonlat_lines`):
within a kilometre of a pole, or where an edge is too long for its latitude, the export
is refused.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt.export.geodesy import FieldFrame, band, unwrap_longitude
from ipp_opt.export.legs import safe_waypoint_times
from ipp_opt.export.path import waypoint_times
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = ["geojson", "write_geojson"]


def _ring_area(lonlat: np.ndarray) -> float:
    """Signed shoelace area of a closed ring in (lon, lat): positive counter-clockwise."""
    x, y = lonlat[:-1, 0], lonlat[:-1, 1]
    xn, yn = lonlat[1:, 0], lonlat[1:, 1]
    return float(np.sum(x * yn - xn * y) / 2.0)


def _wrapped(unwrapped: np.ndarray, k: int) -> np.ndarray:
    """Unwrapped longitudes of band ``k`` shifted into [-180, 180]."""
    return unwrapped - 360.0 * k


def _split_line(lon: np.ndarray, lat: np.ndarray, extra: np.ndarray) -> list[np.ndarray]:
    """A polyline cut at the antimeridian: a list of (M, 2 + E) arrays ``[lon, lat,
    *extra]``, one per side, each starting and ending at ``±180`` where it was cut
    (``extra`` (N, E): altitude, time, ... interpolated linearly at the cut)."""
    u = unwrap_longitude(lon)
    k = band(u)
    if k.min() == k.max():
        return [np.column_stack([lon, lat, extra])]
    rows = np.column_stack([u, lat, extra])
    parts, current = [], [rows[0]]
    for i in range(len(u) - 1):
        if k[i + 1] != k[i]:
            if abs(int(k[i + 1]) - int(k[i])) != 1:
                raise ValueError("a path step crosses the antimeridian more than once")
            cut = 180.0 + 360.0 * min(k[i], k[i + 1])
            s = (cut - u[i]) / (u[i + 1] - u[i])
            point = rows[i] + s * (rows[i + 1] - rows[i])
            point[0] = cut
            current.append(point)
            parts.append((np.array(current), int(k[i])))
            current = [point]
        current.append(rows[i + 1])
    parts.append((np.array(current), int(k[-1])))
    out = []
    for part, kk in parts:
        part = part.copy()
        part[:, 0] = _wrapped(part[:, 0], kk)
        keep = np.ones(len(part), dtype=bool)
        keep[1:] = np.any(np.diff(part, axis=0) != 0, axis=1)  # a vertex on the cut
        if keep.sum() >= 2:
            out.append(part[keep])
    return out


def _split_ring(u: np.ndarray, lat: np.ndarray, cut: float) -> list[tuple[np.ndarray, bool]]:
    """The pieces of the simple polygon ``(u, lat)`` (unwrapped longitudes, an open ring)
    on either side of the meridian ``u = cut``: a list of ``(ring (M, 2) open, east)``.

    The ring is walked with the cut's crossings inserted; each side's boundary is made of
    the chains of the ring on that side, joined along the cut between paired crossings
    (sorted by latitude, the cut meets the polygon's inside in the intervals 1-2, 3-4,
    ...: a simple polygon's chains join at them in their own direction, so
    orientation is kept)."""
    n = len(u)
    east = u >= cut
    pts, crossing = [], []
    for i in range(n):
        j = (i + 1) % n
        pts.append((u[i], lat[i]))
        crossing.append(False)
        if east[i] != east[j]:
            s = (cut - u[i]) / (u[j] - u[i])
            pts.append((cut, lat[i] + s * (lat[j] - lat[i])))
            crossing.append(True)
    pts = np.array(pts)
    crossing = np.array(crossing)
    m = len(pts)
    side = np.where(crossing, -1, (pts[:, 0] >= cut).astype(int))  # -1: on the cut
    where = np.flatnonzero(crossing)
    order = where[np.lexsort((where, pts[where, 1]))]
    partner = {}
    for a, b in zip(order[0::2], order[1::2], strict=True):
        partner[int(a)], partner[int(b)] = int(b), int(a)
    pieces = []
    for east_side in (False, True):
        want = int(east_side)
        chains = {}  # entry crossing -> (points of the chain, exit crossing)
        for c in where:
            nxt = (c + 1) % m
            if side[nxt] != want:
                continue  # the ring leaves this side here: c is an exit
            chain, i = [int(c)], nxt
            while not crossing[i]:
                chain.append(int(i))
                i = (i + 1) % m
            chain.append(int(i))
            chains[int(c)] = (chain, int(i))
        used = set()
        for start in chains:
            if start in used:
                continue
            ring, entry = [], start
            while entry not in used:
                used.add(entry)
                chain, exit_ = chains[entry]
                ring += chain
                entry = partner[exit_]
            pieces.append((pts[ring], east_side))
    if not len(where):
        pieces.append((pts, bool(east[0])))
    out = []
    for ring, east_side in pieces:
        keep = np.ones(len(ring), dtype=bool)
        keep[1:] = np.any(np.diff(ring, axis=0) != 0, axis=1)
        ring = ring[keep]
        if len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
            ring = ring[:-1]
        if len(ring) >= 3 and abs(_ring_area(np.vstack([ring, ring[:1]]))) > 0.0:
            out.append((ring, east_side))
    return out


def _closed_ccw(ring: np.ndarray) -> list:
    ring = np.vstack([ring, ring[:1]])
    if _ring_area(ring) < 0:
        ring = ring[::-1]
    return ring.tolist()


def _polygon(frame: FieldFrame, vertices, name: str, properties: dict) -> dict:
    """A ``Polygon`` feature: one closed, counter-clockwise ring on the ground; a
    ``MultiPolygon`` of its pieces when it crosses the antimeridian."""
    b = np.asarray(vertices, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 3 or not np.all(np.isfinite(b)):
        raise ValueError(f"{name} must be (P, 2) finite, P >= 3, got shape {b.shape}")
    if np.allclose(b[0], b[-1]):
        b = b[:-1]
    frame.check_lonlat_lines(b, name, closed=True)
    blat, blon, _ = frame.to_geodetic(np.column_stack([b, np.zeros(len(b))]))
    u = unwrap_longitude(blon)
    k = band(u)
    if k.min() == k.max():
        geometry = {"type": "Polygon", "coordinates": [_closed_ccw(np.column_stack([blon, blat]))]}
    else:
        if k.max() - k.min() != 1:
            raise ValueError(f"{name} wraps around the Earth in longitude")
        lo = int(k.min())
        parts = []
        for ring, east_side in _split_ring(u, blat, 180.0 + 360.0 * lo):
            ring = ring.copy()
            ring[:, 0] = _wrapped(ring[:, 0], lo + int(east_side))
            parts.append([_closed_ccw(ring)])
        geometry = {"type": "MultiPolygon", "coordinates": parts}
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def geojson(
    trajectory: Trajectory,
    images,
    frame: FieldFrame,
    boundary=None,
    tolerance: float = 1.0,
    knots: bool = True,
    no_fly=(),
    clearance=None,
) -> dict:
    """A GeoJSON ``FeatureCollection`` (a JSON-ready dict).

    Parameters
    ----------
    trajectory : Trajectory
        The path, field frame (m).
    images : (K, 4) array
        ``[t (s), x, y, z (m)]`` of every image.
    frame : FieldFrame
        Where the field origin lies and how the field is turned.
    boundary : (P, 2) array, metres, optional
        Field boundary vertices in the field frame (either orientation; closed or
        not); ``None`` leaves the polygon out.
    tolerance : float, metres
        Largest distance between the LineString and the polynomial.
    knots : bool
        Include the trajectory's knots among the LineString's points.
    no_fly : sequence of (Q, 2) arrays, metres
        No-fly zones in the field frame (either orientation; closed or not).
    clearance : ipp_opt.export.legs.Clearance, optional
        Polygons and margins every straight piece of the LineString must keep (points
        are added where a chord would eat a margin; ``ValueError`` when they cannot);
        the field's and zones' features then carry their ``clearance_m``.

    Returns
    -------
    dict
        ``{"type": "FeatureCollection", "features": [...]}``: the path, the images,
        the field, then the no-fly zones (each feature's ``properties.kind`` says
        which: ``"path"``, ``"image"``, ``"field"``, ``"no-fly"``).
    """
    img = np.asarray(images, dtype=float).reshape(-1, 4)
    img = img[np.argsort(img[:, 0], kind="stable")]
    times = waypoint_times(
        trajectory,
        tolerance,
        required=img[:, 0],
        optional=trajectory.knot_times[1:-1] if knots else (),
    )
    if clearance is not None:
        t_img = np.clip(img[:, 0], 0.0, trajectory.duration)
        times = safe_waypoint_times(trajectory, times, clearance, 0.0, (t_img, img[:, 1:]))
    points = trajectory(times)
    frame.check_lonlat_lines(points, "the path")
    if img.size:
        frame.check_poles(img[:, 1:], "the images")
    lat, lon, alt = frame.to_geodetic(points)
    parts = _split_line(lon, lat, np.column_stack([alt, times]))
    if len(parts) == 1:
        (part,) = parts
        line = {"type": "LineString", "coordinates": part[:, :3].tolist()}
        line_times = part[:, 3].tolist()
    else:
        line = {"type": "MultiLineString", "coordinates": [p[:, :3].tolist() for p in parts]}
        line_times = [p[:, 3].tolist() for p in parts]
    features = [
        {
            "type": "Feature",
            "geometry": line,
            "properties": {
                "kind": "path",
                "duration_s": trajectory.duration,
                "tolerance_m": float(tolerance),
                "time_s": line_times,
            },
        }
    ]
    if img.size:
        ilat, ilon, ialt = frame.to_geodetic(img[:, 1:])
        for k in range(img.shape[0]):
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "Point",
                        "coordinates": [float(ilon[k]), float(ilat[k]), float(ialt[k])],
                    },
                    "properties": {
                        "kind": "image",
                        "index": k,
                        "time_s": float(img[k, 0]),
                        "altitude_m": float(ialt[k] - frame.altitude_amsl),
                        "altitude_amsl_m": float(ialt[k]),
                    },
                }
            )
    if boundary is not None:
        props = {"kind": "field"}
        if clearance is not None:
            props["clearance_m"] = clearance.boundary_m
        features.append(_polygon(frame, boundary, "boundary", props))
    zones = () if no_fly is None else no_fly
    for i, zone in enumerate(zones):
        props = {"kind": "no-fly", "index": i}
        if clearance is not None and i < len(clearance.zone_m):
            props["clearance_m"] = clearance.zone_m[i]
        features.append(_polygon(frame, zone, f"no_fly[{i}]", props))
    return {"type": "FeatureCollection", "features": features}


def write_geojson(path, collection: dict) -> Path:
    """Write a collection from :func:`geojson` as JSON, atomically; returns the path."""
    return atomic_write_text(path, json.dumps(collection, allow_nan=False) + "\n")
