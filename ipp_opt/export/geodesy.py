"""The field frame's place on the Earth: moved to :mod:`ipp_opt.geodesy` (scenarios hold
their ``[geo]`` origin as a :class:`FieldFrame`, below the exports); this name keeps the
old import path working."""

from ipp_opt.geodesy import (  # noqa: F401
    LONLAT_LINE_TOL_M,
    POLE_MIN_DISTANCE_M,
    FieldFrame,
    band,
    compass_bearing,
    unwrap_longitude,
)

__all__ = [
    "LONLAT_LINE_TOL_M",
    "POLE_MIN_DISTANCE_M",
    "FieldFrame",
    "band",
    "compass_bearing",
    "unwrap_longitude",
]
