"""Exports of a flown or planned path for flight and GIS tools.

* :mod:`~ipp_opt.export.geodesy`: :class:`FieldFrame`, the field frame's place on the
  Earth (origin, heading) and conversions with ``pymap3d``;
* :mod:`~ipp_opt.export.path`: straight-leg approximations within a tolerance;
* :mod:`~ipp_opt.export.qgc`: QGroundControl ``.plan`` files;
* :mod:`~ipp_opt.export.geojson`: GeoJSON (RFC 7946) feature collections;
* :mod:`~ipp_opt.export.geocsv`: sampled geodetic CSV (latitude, longitude, altitude,
  velocity, yaw);
* :mod:`~ipp_opt.export.mission`: reading a mission folder (trajectory, images, field
  boundary and no-fly zones).

Every function takes a :class:`~ipp_opt.trajectory.Trajectory`, image positions and a
:class:`FieldFrame`, and returns the document; ``write_*`` write it atomically.
See ``docs/export.md``.
"""

from ipp_opt.export.geocsv import GEO_CSV_COLUMNS, geo_csv, write_geo_csv
from ipp_opt.export.geodesy import FieldFrame, compass_bearing
from ipp_opt.export.geojson import geojson, write_geojson
from ipp_opt.export.mission import MissionPath, image_positions, read_mission
from ipp_opt.export.path import chord_deviation, waypoint_times
from ipp_opt.export.qgc import geofence, qgc_plan, write_qgc_plan

__all__ = [
    "GEO_CSV_COLUMNS",
    "FieldFrame",
    "MissionPath",
    "chord_deviation",
    "compass_bearing",
    "geo_csv",
    "geofence",
    "geojson",
    "image_positions",
    "qgc_plan",
    "read_mission",
    "waypoint_times",
    "write_geo_csv",
    "write_geojson",
    "write_qgc_plan",
]
