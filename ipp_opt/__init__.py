"""ipp-opt: online informative path planning for active classification on UAVs."""

import logging

from ipp_opt._version import __version__  # noqa: F401 - the package version
from ipp_opt.belief import OccupancyGrid, entropy_bits
from ipp_opt.field import FieldSpec, MaskField, PoissonWeeds, ThomasClusters
from ipp_opt.metrics import MapMetrics, map_metrics
from ipp_opt.scenario import Scenario, StartState, Thresholds, UAVLimits
from ipp_opt.sensor import Camera, Classifier, Measurement, QuadraticCurve, Sensor, TableCurve

logging.getLogger("ipp_opt").addHandler(logging.NullHandler())  # records go nowhere by default

__all__ = [
    "Camera",
    "Classifier",
    "FieldSpec",
    "MapMetrics",
    "MaskField",
    "Measurement",
    "OccupancyGrid",
    "PoissonWeeds",
    "QuadraticCurve",
    "Scenario",
    "Sensor",
    "StartState",
    "TableCurve",
    "ThomasClusters",
    "Thresholds",
    "UAVLimits",
    "entropy_bits",
    "map_metrics",
]
