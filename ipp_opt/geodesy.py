"""Where the field frame lies on the Earth: field metres to latitude, longitude, altitude.

The field frame (x, y, z; metres) has its origin at the field's south-west corner on
the ground, z up. :class:`FieldFrame` places that origin at a geodetic point and
turns the field by a heading:

* ``heading_deg = 0``: x points east and y north (the field frame *is* east-north-up
  at the origin);
* ``heading_deg = θ``: the field is turned **clockwise, seen from above, by θ degrees**
  about the origin, so its y axis points θ° clockwise from true north (a compass
  bearing) and its x axis θ + 90°. ``θ = 90`` puts y east and x south.

East-north-up metres go to geodetic coordinates with ``pymap3d`` (WGS 84 ellipsoid),
using the origin's altitude as the ENU origin's height. Altitudes out are that height
plus the ENU "up" with the Earth's curvature (0.2 mm at 50 m from the origin), so an
origin altitude given above mean sea level gives altitudes above mean sea level to
within the geoid's change over the field (millimetres over a field this size).

Where the Earth's coordinates misbehave, exports are refused or cut, not silently wrong:

* near a pole (:data:`POLE_MIN_DISTANCE_M`) north and east turn quickly and longitude
  means nothing at the pole itself: :meth:`FieldFrame.check_poles` refuses;
* GeoJSON viewers and PX4's geofence join vertices by straight lines in longitude and
  latitude; :meth:`FieldFrame.check_lonlat_lines` refuses an edge whose such line strays
  more than :data:`LONLAT_LINE_TOL_M` from the straight edge on the ground (long edges
  at high latitude, anything near a pole);
* across the antimeridian (±180° longitude) longitudes jump by 360°:
  :func:`unwrap_longitude` and :func:`band` say where a geometry crosses it (GeoJSON cuts
  geometries there, RFC 7946 §3.1.9; the QGroundControl plan refuses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from ipp_opt._validate import finite

__all__ = [
    "LONLAT_LINE_TOL_M",
    "POLE_MIN_DISTANCE_M",
    "FieldFrame",
    "band",
    "compass_bearing",
    "unwrap_longitude",
]

POLE_MIN_DISTANCE_M = 1_000.0
"""Exports refuse points closer than this (m) to a pole: within it north and east turn
by more than a degree every 20 m of travel (the origin's north is not the vehicle's),
polygons around the pole have no ring in longitude and latitude, and at the pole
longitude is undefined. Nobody farms there."""

LONLAT_LINE_TOL_M = 0.1
"""Largest distance (m, at the middle of an edge) between the straight line in longitude
and latitude joining two exported points and the straight line on the ground between
them. GeoJSON viewers and PX4's geofence test read edges the first way; the planner flew
(and fenced) the second. A 50 m edge strays 0.03 mm at 47° latitude and 0.1 m 3 km from a
pole; a 1.6 km edge (the largest 0.5 m-cell field) 0.05 m at 47° and 0.1 m at 63°."""

_POLAR_RADIUS_OF_CURVATURE_M = 6_399_593.626  # WGS 84: a / sqrt(1 - e^2), at the poles


def unwrap_longitude(lon) -> np.ndarray:
    """(N,) longitudes (degrees) made continuous: each step between neighbours is the
    shorter way round (within ±180°), so a path across ±180° runs past 180 (or below
    -180) instead of jumping by 360."""
    lon = np.asarray(lon, dtype=float).reshape(-1)
    if lon.size == 0:
        return lon
    step = (np.diff(lon) + 180.0) % 360.0 - 180.0
    return lon[0] + np.concatenate([[0.0], np.cumsum(step)])


def band(unwrapped) -> np.ndarray:
    """(N,) int: which copy of [-180, 180) each unwrapped longitude lies in (0 for the
    ordinary range; 1 past 180°, -1 below -180°). A geometry whose points lie in two
    bands crosses the antimeridian."""
    return np.floor((np.asarray(unwrapped, dtype=float) + 180.0) / 360.0).astype(int)


@dataclass(frozen=True)
class FieldFrame:
    """The geodetic placement of the field frame.

    Parameters
    ----------
    latitude, longitude : float, degrees
        WGS 84 position of the field origin (the south-west corner, on the ground);
        latitude in (-90, 90) (the poles have no north), longitude in [-180, 180].
    altitude_amsl : float, metres
        Ground altitude at the origin, above mean sea level (the home altitude that
        relative altitudes refer to).
    heading_deg : float, degrees
        Compass bearing of the field's +y axis, clockwise from true north, in
        [-360, 360] (default 0: x east, y north).
    """

    latitude: float
    longitude: float
    altitude_amsl: float = 0.0
    heading_deg: float = 0.0

    def __post_init__(self):
        lat = finite("latitude", self.latitude)
        lon = finite("longitude", self.longitude)
        alt = finite("altitude_amsl", self.altitude_amsl)
        heading = finite("heading_deg", self.heading_deg)
        if not -90.0 < lat < 90.0:
            raise ValueError(f"latitude must lie in (-90, 90) degrees, got {self.latitude!r}")
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"longitude must lie in [-180, 180] degrees, got {self.longitude!r}")
        if not -360.0 <= heading <= 360.0:
            raise ValueError(f"heading_deg must lie in [-360, 360], got {self.heading_deg!r}")
        object.__setattr__(self, "latitude", lat)
        object.__setattr__(self, "longitude", lon)
        object.__setattr__(self, "altitude_amsl", alt)
        object.__setattr__(self, "heading_deg", heading)

    @classmethod
    def parse(cls, origin: str, heading_deg: float = 0.0) -> FieldFrame:
        """A frame from ``"LAT,LON"`` or ``"LAT,LON,ALT_AMSL"`` (degrees, degrees, metres).

        Raises ``ValueError`` naming ``--origin`` and the text when it is malformed.
        """
        parts = [p.strip() for p in str(origin).split(",")]
        if len(parts) not in (2, 3):
            raise ValueError(
                f"--origin must be LAT,LON or LAT,LON,ALT_AMSL (degrees, degrees, metres), "
                f"got {origin!r}"
            )
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--origin must hold numbers, got {origin!r}") from None
        try:
            return cls(*values, heading_deg=heading_deg)
        except ValueError as exc:
            raise ValueError(f"--origin {origin!r}: {exc}") from None

    # ------------------------------------------------------------------ rotations

    def _rotation(self) -> np.ndarray:
        """(2, 2): field (x, y) -> (east, north)."""
        th = math.radians(self.heading_deg)
        c, s = math.cos(th), math.sin(th)
        # y axis -> bearing θ: (sin θ, cos θ); x axis -> bearing θ + 90°: (cos θ, -sin θ)
        return np.array([[c, s], [-s, c]])

    def field_to_enu(self, xyz) -> np.ndarray:
        """(N, 3) east, north, up (m) at the origin of field points or vectors ``xyz`` (N, 3)."""
        a = np.asarray(xyz, dtype=float).reshape(-1, 3)
        out = np.empty_like(a)
        out[:, :2] = a[:, :2] @ self._rotation().T
        out[:, 2] = a[:, 2]
        return out

    def enu_to_field(self, enu) -> np.ndarray:
        """Inverse of :meth:`field_to_enu`, (N, 3) in, (N, 3) out."""
        a = np.asarray(enu, dtype=float).reshape(-1, 3)
        out = np.empty_like(a)
        out[:, :2] = a[:, :2] @ self._rotation()
        out[:, 2] = a[:, 2]
        return out

    # ------------------------------------------------------------------ geodetic

    def to_geodetic(self, xyz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Field points to geodetic coordinates.

        Parameters
        ----------
        xyz : (N, 3) array, metres, field frame

        Returns
        -------
        latitude, longitude : (N,) arrays, degrees (WGS 84)
        altitude : (N,) array, metres, on the origin's altitude datum (AMSL when
            ``altitude_amsl`` is); ``altitude - altitude_amsl`` is the height above
            home.
        """
        enu = self.field_to_enu(xyz)
        lat, lon, alt = pymap3d.enu2geodetic(
            enu[:, 0], enu[:, 1], enu[:, 2], self.latitude, self.longitude, self.altitude_amsl
        )
        return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)

    def from_geodetic(self, latitude, longitude, altitude) -> np.ndarray:
        """Inverse of :meth:`to_geodetic`: (N,) degrees, degrees, metres -> (N, 3) field m."""
        e, n, u = pymap3d.geodetic2enu(
            np.asarray(latitude, float),
            np.asarray(longitude, float),
            np.asarray(altitude, float),
            self.latitude,
            self.longitude,
            self.altitude_amsl,
        )
        return self.enu_to_field(np.column_stack([np.ravel(e), np.ravel(n), np.ravel(u)]))

    def velocity_ned(self, velocity, latitude=None, longitude=None) -> np.ndarray:
        """(N, 3) north, east, down (m/s) of field-frame velocities (N, 3).

        Without ``latitude`` and ``longitude`` (degrees, (N,) each) the directions are
        the origin's north, east and down; with them, those of each point (the vector
        turned from the origin's east-north-up to the point's through Earth-centred
        coordinates, ``pymap3d.enu2uvw`` and ``uvw2enu``). They differ by about
        ``d tan|latitude| / 6371 km`` radians at ``d`` metres from the origin (0.001° at
        100 m and 47°, but a degree 20 m from a point 1 km from a pole).
        """
        enu = self.field_to_enu(velocity)
        if latitude is not None or longitude is not None:
            u, v, w = pymap3d.enu2uvw(
                enu[:, 0], enu[:, 1], enu[:, 2], self.latitude, self.longitude
            )
            lat = np.asarray(latitude, dtype=float).reshape(-1)
            lon = np.asarray(longitude, dtype=float).reshape(-1)
            e, n, up = pymap3d.uvw2enu(u, v, w, lat, lon)
            enu = np.column_stack([np.ravel(e), np.ravel(n), np.ravel(up)])
        return np.column_stack([enu[:, 1], enu[:, 0], -enu[:, 2]])

    # ------------------------------------------------------------------ where it breaks

    def check_poles(self, xyz, what: str) -> None:
        """Refuse (``ValueError`` naming ``what``) field points ``xyz`` (N, 3) of which one
        lies within :data:`POLE_MIN_DISTANCE_M` of a pole."""
        lat, _, _ = self.to_geodetic(np.asarray(xyz, dtype=float).reshape(-1, 3))
        if lat.size == 0:
            return
        k = int(np.argmax(np.abs(lat)))
        dist = math.radians(90.0 - abs(float(lat[k]))) * _POLAR_RADIUS_OF_CURVATURE_M
        if dist < POLE_MIN_DISTANCE_M:
            pole = "north" if lat[k] > 0 else "south"
            raise ValueError(
                f"{what} comes within {dist:.0f} m of the {pole} pole (latitude "
                f"{float(lat[k]):.6f}); exports are refused within {POLE_MIN_DISTANCE_M:g} m "
                "of a pole, where north and east turn quickly and longitude is undefined"
            )

    def lonlat_line_error(self, a, b) -> np.ndarray:
        """(N,) metres between the middles of the straight segments ``a`` -> ``b`` ((N, 3)
        field points each) and the middles of the straight lines in longitude and
        latitude between their ends (the shorter way round in longitude), compared
        horizontally in the field frame."""
        a = np.asarray(a, dtype=float).reshape(-1, 3)
        b = np.asarray(b, dtype=float).reshape(-1, 3)
        lat_a, lon_a, alt_a = self.to_geodetic(a)
        lat_b, lon_b, alt_b = self.to_geodetic(b)
        step = (lon_b - lon_a + 180.0) % 360.0 - 180.0
        back = self.from_geodetic(0.5 * (lat_a + lat_b), lon_a + 0.5 * step, 0.5 * (alt_a + alt_b))
        return np.linalg.norm(back[:, :2] - 0.5 * (a[:, :2] + b[:, :2]), axis=1)

    def check_lonlat_lines(self, points, what: str, closed: bool = False) -> None:
        """Refuse (``ValueError`` naming ``what``) a chain of field points ``points``
        ((N, 2) on the ground or (N, 3)), closed into a ring when ``closed``, one of whose
        edges strays more than :data:`LONLAT_LINE_TOL_M` from its straight line in
        longitude and latitude (:meth:`lonlat_line_error`); points within
        :data:`POLE_MIN_DISTANCE_M` of a pole are refused first (:meth:`check_poles`)."""
        p = np.asarray(points, dtype=float)
        if p.ndim == 2 and p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        p = p.reshape(-1, 3)
        self.check_poles(p, what)
        if len(p) < 2:
            return
        q = np.vstack([p, p[:1]]) if closed else p
        a, b = q[:-1], q[1:]
        err = self.lonlat_line_error(a, b)
        k = int(np.argmax(err))
        if err[k] > LONLAT_LINE_TOL_M:
            lat, _, _ = self.to_geodetic(a[k : k + 1])
            raise ValueError(
                f"{what}: the edge from {np.round(a[k, :2], 2).tolist()} to "
                f"{np.round(b[k, :2], 2).tolist()} m (latitude {float(lat[0]):.4f}) is "
                f"{float(err[k]):.3g} m off its straight line in longitude and latitude, "
                f"more than {LONLAT_LINE_TOL_M:g} m, so GIS tools and autopilot geofences "
                "would read it wrongly (an edge too long for its latitude, or near a pole)"
            )


def compass_bearing(north, east) -> np.ndarray:
    """Bearing (degrees in [0, 360), clockwise from north) of ``(north, east)`` directions."""
    b = np.mod(np.degrees(np.arctan2(np.asarray(east, float), np.asarray(north, float))), 360.0)
    return np.where(b >= 360.0, 0.0, b)  # -1e-17 rounds to 360.0 in np.mod
