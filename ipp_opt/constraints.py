"""Constraints as objects: what a flown trajectory must satisfy, each stated once.

Following toppra (constraints are objects in a list, every algorithm takes the list),
a mission's constraints are one tuple, built once by
:func:`~ipp_opt.planning.mission.run_mission` — the scenario's own (:func:`for_scenario`)
plus any the caller adds — and handed to every part that plans, repairs or checks; a
constraint the formulation cannot enforce is refused before the mission starts.  Two kinds:

``dynamic`` — :class:`DerivativeNorm` (:func:`SpeedNorm`, :func:`AccelNorm`,
    :func:`JerkNorm`): a bound on the Euclidean norm of the ``order``-th time
    derivative.  Slowing a trajectory down by ``λ`` divides it by ``λ^order``, so
    timing alone can meet it; time scaling and stretching read all three from these
    (:func:`limits_of`: the tightest of each order), the timing NLP, the QP and TOPP-RA
    the speed and acceleration norms (their results are checked against a jerk norm).
``geometric`` — :class:`Region` (the field boundary polygon × the altitude range) and
    :class:`NoFlyZone` (a polygon prism of full height): a bound on where the path
    goes, unchanged by timing; the planner routes, densifies or rejects.  Each has a
    horizontal ``margin`` (m, the scenario's ``field.clearance_m`` or a zone's own):
    the path keeps at least that Euclidean distance from the polygon's boundary,
    checked exactly as a distance (not against a mitred offset polygon).

Each constraint knows, in one place,

- ``excess(trajectory) -> (amount, t)``: its exact worst violation (m/s, m/s² or m;
  0 when it holds) from polynomial roots, not samples;
- ``penalty(p, v, a)``: a graded penalty from sampled positions, velocities and
  accelerations (the evaluator's inner loop; 0 when the samples satisfy it);
- geometric ones: ``clear(a, b)``, whether the straight segment between two knots
  satisfies it, and ``admits(points)``, whether points may be viewpoints.

:func:`check` applies a list to a trajectory and returns a :class:`Report`.
On the plain rectangle with no zones the region's checks are the axis-aligned box
checks the planner used before (same numbers).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ipp_opt.geometry._base import BOUNDARY_TOL
from ipp_opt.trajectory.feasibility import box_excursion
from ipp_opt.trajectory.limits import (
    DYNAMICS_TOL,
    GEOMETRY_TOL_M,
    AccelNorm,
    DerivativeNorm,
    JerkNorm,
    SpeedNorm,
    limits_of,
)
from ipp_opt.trajectory.polynomial import Trajectory

__all__ = [
    "GEOMETRY_TOL_M",
    "ROUTE_SLACK_M",
    "AccelNorm",
    "Constraint",
    "DerivativeNorm",
    "NoFlyZone",
    "Region",
    "Report",
    "JerkNorm",
    "SpeedNorm",
    "check",
    "for_scenario",
    "geometric",
    "limits_of",
]

ROUTE_SLACK_M = 0.5
"""Extra clearance (m), beyond each constraint's ``margin``, that routes keep from no-fly
zones and a non-convex boundary (room for the polynomial to curve)."""
EXCURSION_TOL_M = 1e-3  # certified resolution of a polygon excursion's depth (m)


@runtime_checkable
class Constraint(Protocol):
    """What every constraint provides (see the module docstring)."""

    name: str
    kind: str  # "dynamic" or "geometric"

    def excess(self, trajectory: Trajectory) -> tuple[float, float]: ...

    def penalty(self, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> float: ...


# ----------------------------------------------------------------------------- dynamic


# --------------------------------------------------------------------------- geometric


@dataclass(frozen=True, eq=False)
class Region:
    """The path stays over ``polygon`` (the field boundary, x-y, m), at least
    ``margin`` (m, >= 0) inside its boundary, and between ``z_min`` and ``z_max`` (m).
    ``box`` (default: when the polygon is the field's rectangle) uses the exact
    axis-aligned box checks (the rectangle shrunk by ``margin``: exactly the points at
    least ``margin`` inside it)."""

    polygon: object  # ipp_opt.geometry.Polygon
    z_min: float
    z_max: float
    box: bool = False
    name: str = "region"
    kind: str = "geometric"
    margin: float = 0.0

    @property
    def lower(self) -> np.ndarray:
        """(3,) lower corner of the bounding box shrunk by ``margin`` in x-y, m."""
        x0, y0, _, _ = self.polygon.bounds
        return np.array([x0 + self.margin, y0 + self.margin, self.z_min])

    @property
    def upper(self) -> np.ndarray:
        """(3,) upper corner of the bounding box shrunk by ``margin`` in x-y, m."""
        _, _, x1, y1 = self.polygon.bounds
        return np.array([x1 - self.margin, y1 - self.margin, self.z_max])

    def excess(self, trajectory: Trajectory) -> tuple[float, float]:
        """Exact largest excursion (m) out of the prism less the margin (how far the
        path comes closer than ``margin`` to the boundary, or leaves it plus
        ``margin``), and a time where it occurs (NaN for the box check, which reports
        no time)."""
        if self.box:
            return box_excursion(trajectory, self.lower, self.upper), float("nan")
        from ipp_opt.geometry import path_excursion

        lo, hi = trajectory.extent()
        z_out = float(max(self.z_min - lo[2], hi[2] - self.z_max, 0.0))
        xy_out, t = path_excursion(
            trajectory, self.polygon, "inside", EXCURSION_TOL_M, margin_m=self.margin
        )
        return (xy_out, t) if xy_out >= z_out else (z_out, float("nan"))

    def penalty(self, p, v, a) -> float:
        """Summed excursion (m) of the sampled positions ``p`` (..., 3) out of the
        prism less the margin."""
        out = np.maximum(self.lower - p, 0.0).sum() + np.maximum(p - self.upper, 0.0).sum()
        if not self.box:
            d = self.polygon.signed_distance(p.reshape(-1, 3)[:, :2]) + self.margin
            out += np.maximum(d, 0.0).sum()
        return float(out)

    def halfplanes(self, a, b) -> np.ndarray:
        """(H, 4) half-spaces ``[nx, ny, nz, c]`` (``n · p <= c``, m) of a convex corridor
        around the straight segment ``a`` → ``b`` ((3,) m, both inside) that stays in the
        region, ``margin`` inside its boundary: the altitude range, and the polygon's
        edges moved in by ``margin`` (convex) or per edge a separating line moved
        ``margin`` off the edge (non-convex; every corridor point is then at least
        ``margin`` from every edge).  Empty for the box: its checks stay as they were.
        Raises ``ValueError`` when the segment comes closer than ``margin`` to an edge."""
        from ipp_opt.geometry import separating_halfplane

        if self.box:
            return np.zeros((0, 4))
        out = [[0.0, 0.0, 1.0, self.z_max], [0.0, 0.0, -1.0, -self.z_min]]
        v = self.polygon.vertices
        seg = np.array([a[:2], b[:2]], float)
        for i in range(len(v)):
            e = np.array([v[i], v[(i + 1) % len(v)]])
            if self.polygon.is_convex:
                d = e[1] - e[0]
                n = np.array([d[1], -d[0]]) / np.hypot(*d)  # outward for a CCW polygon
                out.append([n[0], n[1], 0.0, float(n @ e[0]) - self.margin])
                continue
            out.append(_plane_clear_of(seg, e, self.margin, self.name, separating_halfplane))
        return np.array(out, float)

    def clear(self, a, b) -> bool:
        """Whether the straight segment ``a`` → ``b`` ((3,) m) stays ``margin`` inside."""
        if self.box or self.polygon.is_convex:
            return True  # knots margin inside a convex set: so is the segment
        return bool(self.polygon.segment_inside(a[:2], b[:2], self.margin))

    def admits(self, points) -> np.ndarray:
        """(N,) whether each point ((N, 3) or (N, 2), m) lies over the boundary, at
        least ``margin`` inside it."""
        pts = _xy(points)
        if not len(pts):
            return np.zeros(0, bool)
        if self.margin == 0:
            return self.polygon.contains(pts)
        return self.polygon.signed_distance(pts) <= -self.margin + BOUNDARY_TOL


@dataclass(frozen=True, eq=False)
class NoFlyZone:
    """The path never comes closer than ``margin`` (m, >= 0, horizontal) to ``polygon``
    (x-y, m), at any altitude (``margin = 0``: never enters it)."""

    polygon: object  # ipp_opt.geometry.Polygon
    name: str = "no-fly zone"
    kind: str = "geometric"
    margin: float = 0.0

    def excess(self, trajectory: Trajectory) -> tuple[float, float]:
        """Exact deepest incursion (m) into the zone grown by the margin (``margin``
        minus the path's least distance from the zone) and a time where it occurs."""
        from ipp_opt.geometry import path_excursion

        return path_excursion(
            trajectory, self.polygon, "outside", EXCURSION_TOL_M, margin_m=self.margin
        )

    def penalty(self, p, v, a) -> float:
        """Summed depth (m) of the sampled positions inside the zone grown by the margin,
        plus 1 m per such sample so even a grazing incursion costs."""
        d = self.margin - self.polygon.signed_distance(np.asarray(p).reshape(-1, 3)[:, :2])
        inside = d > 0
        return float(d[inside].sum() + inside.sum())

    def clear(self, a, b, margin: float = 0.0) -> bool:
        """Whether the straight segment ``a`` → ``b`` keeps ``self.margin + margin`` (m)
        from the zone."""
        return bool(self.polygon.segment_outside(a[:2], b[:2], self.margin + margin))

    def halfplanes(self, a, b) -> np.ndarray:
        """(H, 4) half-spaces ``[nx, ny, 0, c]`` (``n · p <= c``, m): per triangle of the
        zone one line separating it from the straight segment ``a`` → ``b``, moved
        ``margin`` off the triangle (every corridor point is at least ``margin`` from
        the zone).  Raises ``ValueError`` if the segment comes closer than ``margin``."""
        from ipp_opt.geometry import separating_halfplane

        seg = np.array([a[:2], b[:2]], float)
        out = [
            _plane_clear_of(seg, tri, self.margin, self.name, separating_halfplane)
            for tri in self.polygon.triangles()
        ]
        return np.array(out, float).reshape(-1, 4)

    def admits(self, points) -> np.ndarray:
        """(N,) whether each point keeps ``margin`` from the zone."""
        pts = _xy(points)
        if not len(pts):
            return np.zeros(0, bool)
        slack = BOUNDARY_TOL if self.margin else 0.0
        return self.polygon.signed_distance(pts) >= self.margin - slack


def _plane_clear_of(seg, piece, margin: float, name: str, separating_halfplane) -> list:
    """``[nx, ny, 0, c]``: the max-margin line between the segment ``seg`` ((2, 2), m)
    and the convex ``piece`` ((M, 2), m), moved to ``margin`` (m) from the piece
    (``c = min over the piece of n · x - margin``).  The segment satisfies it when it
    keeps ``margin`` from the piece (the max-margin normal is the closest-points
    direction, so the segment lies at the pieces' distance along it)."""
    plane = separating_halfplane(seg[0], seg[1], piece)
    if plane is None:
        raise ValueError(f"the segment {seg.tolist()} enters {name}")
    n = plane[0]
    c = float(np.min(np.asarray(piece, float) @ n)) - margin
    if margin > 0 and float(np.max(seg @ n)) > c + BOUNDARY_TOL:
        raise ValueError(f"the segment {seg.tolist()} comes within {margin:g} m of {name}")
    return [n[0], n[1], 0.0, c if margin > 0 else plane[1]]


def _xy(points) -> np.ndarray:
    """(N, 2) x-y of points given as (N, 2) or (N, 3) (N may be 0)."""
    pts = np.asarray(points, float)
    if pts.size == 0:
        return np.zeros((0, 2))
    return pts.reshape(-1, pts.shape[-1])[:, :2]


def geometric(constraints: Sequence) -> tuple:
    """The geometric constraints of a list."""
    return tuple(c for c in constraints if c.kind == "geometric")


def for_scenario(scenario) -> tuple:
    """The scenario's constraints: speed and acceleration norms, the region (field
    boundary × altitude range) and one :class:`NoFlyZone` per zone."""
    f, lim = scenario.field, scenario.limits
    region = getattr(f, "region", None)
    if region is None:  # a field without polygon support: the rectangle
        from ipp_opt.geometry import rectangle

        region = rectangle(f.size_x, f.size_y)
    box = getattr(f, "boundary", None) is None
    margin = float(getattr(f, "clearance_m", 0.0))
    out = [
        SpeedNorm(lim.max_speed),
        AccelNorm(lim.max_accel),
        Region(
            region, lim.min_altitude, lim.max_altitude, box=box, name="field boundary",
            margin=margin,
        ),
    ]
    for i, zone in enumerate(getattr(f, "zones", ())):
        own = f.zone_clearance(i) if hasattr(f, "zone_clearance") else margin
        out.append(NoFlyZone(zone, name=f"no-fly zone {i}", margin=own))
    return tuple(out)


# ------------------------------------------------------------------------------ check


@dataclass(frozen=True)
class Violation:
    """One constraint's worst excess over a trajectory."""

    name: str
    kind: str  # "dynamic" or "geometric"
    excess: float  # m/s, m/s^2, m/s^3 or m
    t: float  # s (NaN when the check reports no time)
    ok: bool


@dataclass(frozen=True)
class Report:
    """:func:`check`'s result: one :class:`Violation` per constraint."""

    items: tuple[Violation, ...]

    @property
    def ok(self) -> bool:
        return all(v.ok for v in self.items)

    def failures(self) -> str:
        """One line naming every violated constraint."""
        return "; ".join(
            f"{v.name} exceeded by {v.excess:.3g}" + ("" if np.isnan(v.t) else f" at t={v.t:.2f} s")
            for v in self.items
            if not v.ok
        )


def check(
    trajectory: Trajectory,
    constraints: Sequence,
    tol: float = DYNAMICS_TOL,
    geometry_tol_m: float = GEOMETRY_TOL_M,
) -> Report:
    """Apply every constraint to ``trajectory`` exactly.  Dynamic ones pass within
    ``limit * (1 + tol)`` (as :func:`~ipp_opt.trajectory.check_dynamics`), geometric
    ones within ``geometry_tol_m`` metres."""
    items = []
    for c in constraints:
        amount, t = c.excess(trajectory)
        limit = c.limit * tol if c.kind == "dynamic" else geometry_tol_m
        items.append(Violation(c.name, c.kind, float(amount), float(t), bool(amount <= limit)))
    return Report(tuple(items))
