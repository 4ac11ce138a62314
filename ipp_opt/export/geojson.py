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
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt.export.geodesy import FieldFrame
from ipp_opt.export.path import waypoint_times
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = ["geojson", "write_geojson"]


def _ring_area(lonlat: np.ndarray) -> float:
    """Signed shoelace area of a closed ring in (lon, lat): positive counter-clockwise."""
    x, y = lonlat[:-1, 0], lonlat[:-1, 1]
    xn, yn = lonlat[1:, 0], lonlat[1:, 1]
    return float(np.sum(x * yn - xn * y) / 2.0)


def _polygon(frame: FieldFrame, vertices, name: str, properties: dict) -> dict:
    """A ``Polygon`` feature: one closed, counter-clockwise ring on the ground."""
    b = np.asarray(vertices, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 3 or not np.all(np.isfinite(b)):
        raise ValueError(f"{name} must be (P, 2) finite, P >= 3, got shape {b.shape}")
    if np.allclose(b[0], b[-1]):
        b = b[:-1]
    blat, blon, _ = frame.to_geodetic(np.column_stack([b, np.zeros(len(b))]))
    ring = np.column_stack([blon, blat])
    ring = np.vstack([ring, ring[:1]])
    if _ring_area(ring) < 0:
        ring = ring[::-1]
    return {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [ring.tolist()]},
        "properties": properties,
    }


def geojson(
    trajectory: Trajectory,
    images,
    frame: FieldFrame,
    boundary=None,
    tolerance: float = 1.0,
    knots: bool = True,
    no_fly=(),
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
    lat, lon, alt = frame.to_geodetic(trajectory(times))
    features = [
        {
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": np.column_stack([lon, lat, alt]).tolist(),
            },
            "properties": {
                "kind": "path",
                "duration_s": trajectory.duration,
                "tolerance_m": float(tolerance),
                "time_s": times.tolist(),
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
        features.append(_polygon(frame, boundary, "boundary", {"kind": "field"}))
    zones = () if no_fly is None else no_fly
    for i, zone in enumerate(zones):
        features.append(_polygon(frame, zone, f"no_fly[{i}]", {"kind": "no-fly", "index": i}))
    return {"type": "FeatureCollection", "features": features}


def write_geojson(path, collection: dict) -> Path:
    """Write a collection from :func:`geojson` as JSON, atomically; returns the path."""
    return atomic_write_text(path, json.dumps(collection, allow_nan=False) + "\n")
