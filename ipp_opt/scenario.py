"""A mission's settings: the field, its weeds, the UAV, the camera, the
classifier, the thresholds, the budget and the start.  Pure, validated data:
``Scenario()`` is the seed paper's default (see docs/architecture.md for sources).
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as _field

import numpy as np

from ipp_opt._validate import finite, positive, probability, vector3
from ipp_opt.belief import OccupancyGrid
from ipp_opt.field import FieldSpec, PoissonWeeds
from ipp_opt.geodesy import FieldFrame
from ipp_opt.raster import RasterPrior
from ipp_opt.sensor import MAX_IMAGES, Camera, Classifier, Sensor


@dataclass(frozen=True)
class UAVLimits:
    """Dynamic and altitude limits (arXiv v1: 3 m/s, 1.5 m/s^2; 1-45 m).

    Exposes ``max_speed`` and ``max_accel`` like
    :class:`ipp_opt.trajectory.DynamicLimits`, so it can be passed wherever
    dynamic limits are expected.
    """

    max_speed: float = 3.0  # m/s, Euclidean norm
    max_accel: float = 1.5  # m/s^2, Euclidean norm
    min_altitude: float = 1.0  # m
    max_altitude: float = 45.0  # m

    def __post_init__(self):
        for name in ("max_speed", "max_accel", "min_altitude", "max_altitude"):
            object.__setattr__(self, name, positive(f"limits.{name}", getattr(self, name)))
        if self.min_altitude >= self.max_altitude:
            raise ValueError(
                f"limits.min_altitude must be < limits.max_altitude, got "
                f"{self.min_altitude!r} >= {self.max_altitude!r}"
            )


@dataclass(frozen=True)
class Thresholds:
    """Classification thresholds: a cell is non-weed below ``non_weed``, weed
    above ``weed``, unclassified between (seed: 0.25, 0.75)."""

    non_weed: float = 0.25
    weed: float = 0.75

    def __post_init__(self):
        object.__setattr__(self, "non_weed", probability("thresholds.non_weed", self.non_weed))
        object.__setattr__(self, "weed", probability("thresholds.weed", self.weed))
        if self.non_weed >= self.weed:
            raise ValueError(
                "thresholds.non_weed must be < thresholds.weed, got "
                f"{self.non_weed!r} >= {self.weed!r}"
            )


@dataclass(frozen=True, eq=False)
class StartState:
    """The UAV's state when the mission starts: position (m), velocity (m/s),
    acceleration (m/s^2), each (3,)."""

    position: np.ndarray
    velocity: np.ndarray = _field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = _field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        for name in ("position", "velocity", "acceleration"):
            object.__setattr__(self, name, vector3(f"start.{name}", getattr(self, name)))


MISSION_BYTES_PER_CELL = 100
"""Bytes per map cell a mission holds whatever its length (measured: the belief, the
truth, the planner's float32 copies, objective values; peak resident memory of
``run_mission`` over fields of 160,000 to 1,000,000 cells)."""

MISSION_BYTES_PER_CELL_PER_IMAGE = 32
"""Bytes per map cell per image of the mission (``budget_s × camera.frequency_hz``): the
planner simulates each image of a candidate path, and rollouts to the end of the budget,
on float32 copies of the map and draws (about eight per image). Measured as the slope of
peak memory against the number of images for the heaviest registered formulations
(``*-global-safe-nlp``, ``*-dominant-*-nlp``: about 400, 970 and 1,860 bytes per cell at
12, 24 and 60 images); the greedy ones need a tenth of it."""

MAX_MISSION_BYTES = 4_000_000_000
"""Most memory (bytes) a scenario's missions may be estimated to need
(:func:`mission_bytes`): a field under the cell limit with a long budget can need tens of
GB, so it is refused before anything is allocated. At the default 61 images (300 s at
0.2 Hz), at most 1.95 million cells: just under 700 × 700 m at 0.5 m cells."""


def mission_bytes(n_cells: int, images: float) -> float:
    """Estimated peak memory (bytes) of a mission on ``n_cells`` map cells taking
    ``images`` images: ``n_cells × (MISSION_BYTES_PER_CELL +
    MISSION_BYTES_PER_CELL_PER_IMAGE × images)``, an upper bound for the registered
    formulations (the figure that ``ipp-opt mission`` draws afterwards is not counted)."""
    return float(n_cells) * (MISSION_BYTES_PER_CELL + MISSION_BYTES_PER_CELL_PER_IMAGE * images)


def _start_clear(field, xy) -> np.ndarray:
    """(N,) bool: points ``xy`` ((N, 2), m) that keep the field's clearances."""
    ok = field.region.signed_distance(xy) <= -field.clearance_m
    for i, zone in enumerate(field.zones):
        ok &= zone.signed_distance(xy) >= field.zone_clearance(i)
    return ok


def _default_start_xy(field) -> tuple[float, float]:
    """The field's centre, or where the centre is off the map or within the clearance of
    a zone or the boundary, the map cell centre nearest to it that keeps the clearances
    (``field.clearance_m``, a zone's own)."""
    cx, cy = (float(v) for v in field.centre)
    if field.boundary is None and not field.no_fly:
        return cx, cy

    def clear(xy):
        return _start_clear(field, xy)

    if clear(np.array([[cx, cy]]))[0]:
        return cx, cy
    xs, ys = field.cell_centres()
    gx, gy = np.meshgrid(xs, ys)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy = xy[clear(xy)]
    if len(xy) == 0:
        raise ValueError(
            f"start: no point of the field keeps field.clearance_m={field.clearance_m:g} m "
            "from field.boundary and field.no_fly; give [start] position"
        )
    best = xy[np.argmin(np.hypot(xy[:, 0] - cx, xy[:, 1] - cy))]
    return float(best[0]), float(best[1])


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything that defines a mission except the random seed.

    ``start=None`` means the seed's start: the field centre at the maximum
    altitude, at rest (on a polygon field whose centre is off the map or in a no-fly
    zone, the map point nearest the centre, 1 m clear).  ``weeds`` is a ground-truth
    generator (``sample(field, rng)``).  ``prior`` is P(weed) of every cell, or a
    :class:`~ipp_opt.raster.RasterPrior` of the field grid's shape (one per cell).
    ``geo`` is where the field frame lies on the Earth (a ``[geo]`` origin; None: not
    known, exports need ``--origin``).
    """

    field: FieldSpec = _field(default_factory=FieldSpec)
    weeds: object = _field(default_factory=PoissonWeeds)
    limits: UAVLimits = _field(default_factory=UAVLimits)
    camera: Camera = _field(default_factory=Camera)
    classifier: Classifier = _field(default_factory=Classifier)
    thresholds: Thresholds = _field(default_factory=Thresholds)
    budget_s: float = 300.0
    prior: float | RasterPrior = 0.5
    start: StartState | None = None
    geo: FieldFrame | None = None

    def __post_init__(self):
        object.__setattr__(self, "budget_s", positive("budget_s", self.budget_s))
        if isinstance(self.prior, RasterPrior):
            self.prior.check_field(self.field)
        else:
            object.__setattr__(self, "prior", probability("prior", self.prior))
        if self.geo is not None and not isinstance(self.geo, FieldFrame):
            raise ValueError(f"geo must be a FieldFrame or None, got {self.geo!r}")
        for name, kind in (
            ("field", FieldSpec),
            ("limits", UAVLimits),
            ("camera", Camera),
            ("thresholds", Thresholds),
            ("classifier", Classifier),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        if not callable(getattr(self.weeds, "sample", None)):
            raise ValueError(f"weeds must have a sample(field, rng) method, got {self.weeds!r}")
        self.classifier.validate(self.limits.min_altitude, self.limits.max_altitude)
        images = self.budget_s * self.camera.frequency_hz
        if images > MAX_IMAGES:
            raise ValueError(
                f"budget_s={self.budget_s!r} s x camera.frequency_hz="
                f"{self.camera.frequency_hz!r} Hz = {images:.3g} images, more than the "
                f"limit {MAX_IMAGES:,} per mission"
            )
        need = mission_bytes(self.field.n_cells, images + 1)
        if need > MAX_MISSION_BYTES:
            raise ValueError(
                f"a field of {self.field.n_cells:,} cells with {images + 1:.0f} images "
                f"(budget_s={self.budget_s!r} s x camera.frequency_hz="
                f"{self.camera.frequency_hz!r} Hz) needs about {need / 1e9:.1f} GB for a "
                f"mission ({MISSION_BYTES_PER_CELL} + {MISSION_BYTES_PER_CELL_PER_IMAGE} bytes "
                f"per cell per image), more than the limit {MAX_MISSION_BYTES / 1e9:g} GB; "
                "use larger cells (field.cell_size), a smaller field or a shorter budget"
            )
        if self.start is None:
            cx, cy = _default_start_xy(self.field)
            object.__setattr__(
                self, "start", StartState(np.array([cx, cy, self.limits.max_altitude]))
            )
        elif not isinstance(self.start, StartState):
            raise ValueError(f"start must be a StartState, got {self.start!r}")
        x, y, z = self.start.position
        if not (0 <= x <= self.field.size_x and 0 <= y <= self.field.size_y):
            raise ValueError(
                f"start.position must lie over the field, got {self.start.position.tolist()}"
            )
        if self.field.boundary is not None and not self.field.region.contains([[x, y]])[0]:
            raise ValueError(
                f"start.position must lie inside field.boundary, got {self.start.position.tolist()}"
            )
        for i, zone in enumerate(self.field.zones):
            if zone.contains([[x, y]])[0]:
                raise ValueError(
                    f"start.position must lie outside every no-fly zone, got "
                    f"{self.start.position.tolist()}, inside field.no_fly[{i}]"
                )
        self._check_start_clearance()
        lo, hi = self.limits.min_altitude, self.limits.max_altitude
        if not lo <= z <= hi:
            raise ValueError(
                f"start.position altitude must lie in [{lo}, {hi}] m, got {finite('z', z)!r}"
            )
        self._check_start_dynamics()

    def _check_start_clearance(self) -> None:
        """The start keeps the clearance (every flown path does, from its start on)."""
        f, xy = self.field, np.asarray(self.start.position[:2], float)[None]
        polys = [("field.boundary" if f.boundary is not None else "the field's edge",
                  f.region, f.clearance_m, "field.clearance_m")]  # fmt: skip
        for i, zone in enumerate(f.zones):
            own = f.no_fly_clearance_m and f.no_fly_clearance_m[i] is not None
            key = f"field.no_fly[{i}].clearance_m" if own else "field.clearance_m"
            polys.append((f"field.no_fly[{i}]", zone, f.zone_clearance(i), key))
        for k, (name, poly, margin, key) in enumerate(polys):
            d = float(poly.signed_distance(xy)[0]) * (-1.0 if k == 0 else 1.0)
            if d < margin - 1e-9:
                raise ValueError(
                    f"start.position {self.start.position.tolist()} is {max(d, 0.0):.3g} m "
                    f"from {name}, inside its clearance {key}={margin:g} m"
                )

    def _check_start_dynamics(self) -> None:
        """A start faster than ``limits.max_speed`` (or accelerating harder than
        ``limits.max_accel``) can never be flown: every trajectory starts there (the
        same tolerance as the trajectory checks, ``DYNAMICS_TOL``)."""
        v, a = self.start.velocity, self.start.acceleration
        if not (np.any(v) or np.any(a)):
            return
        from ipp_opt.trajectory.feasibility import DYNAMICS_TOL

        for name, vec, limit, unit in (
            ("velocity", v, "max_speed", "m/s"),
            ("acceleration", a, "max_accel", "m/s^2"),
        ):
            norm, lim = float(np.linalg.norm(vec)), getattr(self.limits, limit)
            if norm > lim * (1 + DYNAMICS_TOL):
                raise ValueError(
                    f"start.{name} {vec.tolist()} has norm {norm:.6g} {unit}, more than "
                    f"limits.{limit} = {lim!r} {unit}: no trajectory can start there"
                )

    @property
    def constraints(self) -> tuple:
        """The mission's constraints (:func:`ipp_opt.constraints.for_scenario`): speed and
        acceleration norms, the region (boundary × altitude range), the no-fly zones."""
        from ipp_opt.constraints import for_scenario

        return for_scenario(self)

    @property
    def sensor(self) -> Sensor:
        return Sensor(self.field, self.camera, self.classifier)

    def sample_truth(self, rng: np.random.Generator) -> np.ndarray:
        """(ny, nx) bool ground truth drawn from ``weeds`` with ``rng``.

        On a polygon field the generator draws over the whole rectangle and the
        weeds outside the boundary are dropped (``field.inside``): the weed density
        is the rectangle's, and cells outside the map are never weed.
        """
        truth = np.asarray(self.weeds.sample(self.field, rng), dtype=bool)
        if truth.shape != self.field.shape:
            raise ValueError(
                f"weeds.sample returned shape {truth.shape}, expected {self.field.shape}"
            )
        inside = self.field.inside
        if inside is not None:
            truth = truth & inside
        return truth

    def belief(self) -> OccupancyGrid:
        """The mission's initial belief: every map cell at ``prior`` (each at its own
        with a :class:`~ipp_opt.raster.RasterPrior`), the cells outside a polygon field's
        boundary fixed (``field.inside``)."""
        inside = self.field.inside
        if isinstance(self.prior, RasterPrior):
            return OccupancyGrid(self.field.shape, logodds=self.prior.logodds, inside=inside)
        return OccupancyGrid(self.field.shape, prior=self.prior, inside=inside)
