"""Safe straight legs: every leg an autopilot flies keeps the field's clearance.

An autopilot flies straight lines between mission items, and with an acceptance radius
``r`` it turns towards the next item once it is within ``r`` of the current one, so it
cuts each corner. A polynomial path that keeps ``clearance_m`` from the boundary and the
zones does not make its chords keep it: a chord of a curve bending round a zone's corner
runs closer to the zone than the curve. Here

* :class:`Clearance` holds the polygons and their margins (the scenario's
  ``field.clearance_m``, a zone's own; the rectangle's edges are a boundary too);
* :func:`leg_problems` checks straight legs exactly — each leg ``a → b`` must lie
  inside the boundary at least its margin from it and at least each zone's margin from
  the zone (:meth:`~ipp_opt.geometry.Polygon.segment_inside` / ``segment_outside``:
  exact distances, not samples) — and, with ``acceptance_radius > 0``, each corner's cut:
  the triangle ``(p_in, w, p_out)`` with ``p_in`` and ``p_out`` at ``r`` from the
  corner ``w`` along its two legs (clipped to the legs), which holds the autopilot's
  path round the corner. The triangle keeps a margin from a polygon when its three
  sides do and no zone vertex lies inside it (its sides are legs, pieces of legs and the
  cut ``p_in → p_out``);
* :func:`safe_waypoint_times` adds waypoints (at the middle time of a leg that fails, or
  of both legs of a corner that fails) until every leg and corner passes, and raises
  ``ValueError`` (one line: the leg, its clearance, the polygon and its margin) when it
  cannot: a path that itself comes within the margin, or bends round a corner exactly
  at it, cannot be flown as straight legs that keep it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ipp_opt._validate import finite
from ipp_opt.geometry import Polygon, rectangle
from ipp_opt.geometry._base import _cross, _seg_seg_dist
from ipp_opt.geometry.clearance import segments_clear
from ipp_opt.trajectory.limits import GEOMETRY_TOL_M

__all__ = ["LEG_TOL_M", "MIN_LEG_S", "Clearance", "leg_problems", "safe_waypoint_times"]

LEG_TOL_M = GEOMETRY_TOL_M
"""Legs may come this much (m) inside a margin: the slack the flown path's own exact check
allows (:data:`~ipp_opt.trajectory.limits.GEOMETRY_TOL_M`, 1 µm), so a waypoint on a path
that touches the margin passes."""

MIN_LEG_S = 0.05
"""Shortest leg (s) :func:`safe_waypoint_times` makes by splitting; a leg that still
fails then is refused (15 cm at 3 m/s: finer items would not change what the vehicle
does)."""

MAX_ROUNDS = 40
"""Rounds of splitting before :func:`safe_waypoint_times` gives up."""


@dataclass(frozen=True, eq=False)
class Clearance:
    """The polygons every leg must keep clear of, with their margins (metres).

    ``boundary``: the field's outline (legs stay inside it, ``boundary_m`` from it);
    ``zones``: the no-fly zones (legs stay ``zone_m[i]`` from zone ``i``).
    """

    boundary: Polygon
    boundary_m: float = 0.0
    zones: tuple = ()
    zone_m: tuple = ()

    def __post_init__(self):
        if not isinstance(self.boundary, Polygon):
            raise ValueError(f"boundary must be a Polygon, got {type(self.boundary).__name__}")
        zones = tuple(self.zones)
        margins = tuple(self.zone_m) if self.zone_m else (0.0,) * len(zones)
        if len(margins) != len(zones):
            raise ValueError(f"zone_m must hold one margin per zone ({len(zones)}), got {margins}")
        object.__setattr__(self, "zones", zones)
        object.__setattr__(
            self, "zone_m", tuple(_margin(f"zone_m[{i}]", m) for i, m in enumerate(margins))
        )
        object.__setattr__(self, "boundary_m", _margin("boundary_m", self.boundary_m))

    @classmethod
    def of_field(cls, field) -> Clearance:
        """The field's boundary (its polygon, or the rectangle) and zones, with
        ``field.clearance_m`` and each zone's own clearance."""
        if getattr(field, "boundary", None) is not None:
            boundary = field.region
        else:
            boundary = rectangle(field.size_x, field.size_y, "the field's edge")
        zones = tuple(getattr(field, "zones", ()))
        margins = tuple(field.zone_clearance(i) for i in range(len(zones)))
        return cls(boundary, float(getattr(field, "clearance_m", 0.0)), zones, margins)

    def polygons(self) -> list[tuple[Polygon, float, bool]]:
        """``(polygon, margin, inside)`` for the boundary, then each zone."""
        out = [(self.boundary, self.boundary_m, True)]
        return out + [(z, m, False) for z, m in zip(self.zones, self.zone_m, strict=True)]

    def checked(self) -> list[tuple[Polygon, float, float, bool]]:
        """``(polygon, margin, margin tested, inside)``: the margin less :data:`LEG_TOL_M`."""
        return [(p, m, max(m - LEG_TOL_M, 0.0), inside) for p, m, inside in self.polygons()]


def _margin(name: str, value) -> float:
    m = finite(name, value)
    if m < 0:
        raise ValueError(f"{name} must be >= 0 m, got {value!r}")
    return m


def segment_clearance(polygon: Polygon, a, b) -> float:
    """Least distance (m) between the segment ``a → b`` ((2,) each) and the polygon's
    boundary (0 when it crosses or touches it)."""
    v0, v1 = polygon._edges
    a = np.asarray(a, float)[None].repeat(len(v0), 0)
    b = np.asarray(b, float)[None].repeat(len(v0), 0)
    return float(np.min(_seg_seg_dist(a, b, v0, v1)))


def leg_problems(points, clearance: Clearance, acceptance_radius: float = 0.0) -> list:
    """Legs and corners of the polyline ``points`` ((N, 2) or (N, 3), m) that do not keep
    the clearance, exactly.

    Returns
    -------
    list of (kind, i, message)
        ``kind`` ``"leg"`` (leg ``i``: ``points[i] → points[i + 1]``) or ``"corner"``
        (the cut at ``points[i]`` with ``acceptance_radius`` m); ``message`` one line
        naming it, the clearance it keeps and the polygon's margin. Empty when all pass.
    """
    p = np.asarray(points, float)[:, :2]
    r = _margin("acceptance_radius", acceptance_radius)
    out = []
    a, b = p[:-1], p[1:]
    bad = np.zeros(len(a), bool)
    for poly, m, m_test, inside in clearance.checked():
        ok = segments_clear(poly, a, b, inside, m_test) if len(a) else np.zeros(0, bool)
        for i in np.flatnonzero(~ok & ~bad):
            bad[i] = True
            out.append(("leg", int(i), _message(f"leg {i}", poly, m, inside, a[i], b[i])))
    if r > 0:
        for i in range(1, len(p) - 1):
            if bad[i - 1] or bad[i]:
                continue
            why = _corner(p[i - 1], p[i], p[i + 1], r, clearance)
            if why is not None:
                out.append(("corner", i, f"the turn at point {i} {np.round(p[i], 2).tolist()} "
                            f"(acceptance radius {r:g} m) {why}"))  # fmt: skip
    return out


def _message(what, poly, m, inside, a, b) -> str:
    d = segment_clearance(poly, a, b)
    side = "inside" if inside else "outside"
    crossed = not bool(segments_clear(poly, a[None], b[None], inside, 0.0)[0])
    how = "crosses" if crossed else f"comes within {d:.3g} m of"
    return (
        f"{what} {np.round(a, 2).tolist()} -> {np.round(b, 2).tolist()} {how} {poly.name} "
        f"(it must stay {side}, {m:g} m clear)"
    )


def _corner(w0, w, w1, r, clearance: Clearance) -> str | None:
    """Why the cut triangle at corner ``w`` fails the clearance, or None."""
    u0, u1 = w0 - w, w1 - w
    l0, l1 = float(np.hypot(*u0)), float(np.hypot(*u1))
    if l0 == 0 or l1 == 0:
        return None
    p_in = w + u0 * min(1.0, r / l0)
    p_out = w + u1 * min(1.0, r / l1)
    tri = np.array([p_in, w, p_out])
    area2 = abs(float(_cross(tri[1] - tri[0], tri[2] - tri[0])))
    for poly, m, m_test, inside in clearance.checked():
        if not segments_clear(poly, p_in[None], p_out[None], inside, m_test)[0]:
            d = segment_clearance(poly, p_in, p_out)
            return f"cuts to within {d:.3g} m of {poly.name} ({m:g} m clear)"
        if not inside and area2 > 0 and _any_inside(tri, poly.vertices):
            return f"cuts over a vertex of {poly.name}"
    return None


def _any_inside(tri: np.ndarray, q: np.ndarray) -> bool:
    """Whether any of the points ``q`` (K, 2) lies inside the triangle ``tri`` (3, 2)."""
    s = np.array([_cross(tri[(k + 1) % 3] - tri[k], q - tri[k]) for k in range(3)])
    return bool(np.any(np.all(s >= 0, axis=0) | np.all(s <= 0, axis=0)))


def safe_waypoint_times(
    trajectory,
    times,
    clearance: Clearance,
    acceptance_radius: float = 0.0,
    fixed=None,
) -> np.ndarray:
    """``times`` ((P,) s, increasing, e.g. from
    :func:`~ipp_opt.export.path.waypoint_times`) with times added until every straight
    leg between ``trajectory(times)`` (and each corner's cut with ``acceptance_radius``,
    m) keeps ``clearance`` (:func:`leg_problems`).

    ``fixed``: ``(times (K,), positions (K, 3))`` of points written where given rather
    than at ``trajectory(t)`` (the images' recorded positions). Raises ``ValueError``
    (one line) when a leg still fails after :data:`MAX_ROUNDS` rounds of splitting or
    at :data:`MIN_LEG_S`.
    """
    t = np.asarray(times, float).copy()
    for _ in range(MAX_ROUNDS + 1):
        pos = positions(trajectory, t, fixed)
        problems = leg_problems(pos, clearance, acceptance_radius)
        if not problems:
            return t
        legs = set()
        for kind, i, _msg in problems:
            legs.update((i,) if kind == "leg" else (i - 1, i))
        mids = [0.5 * (t[i] + t[i + 1]) for i in sorted(legs) if t[i + 1] - t[i] > MIN_LEG_S]
        if not mids:
            break
        t = np.unique(np.concatenate([t, mids]))
    raise ValueError(
        f"cannot export straight legs that keep the clearance: {problems[0][2]}"
        f"{f' (and {len(problems) - 1} more)' if len(problems) > 1 else ''}; the flown path "
        "itself comes too close there (a mission flown before clearances, or the margin "
        "changed)"
    )


def positions(trajectory, times, fixed=None) -> np.ndarray:
    """(P, 3) points at ``times``: ``trajectory(times)``, with ``fixed`` ``(t, p)`` rows
    replacing the points at exactly those times."""
    pos = trajectory(np.asarray(times, float))
    if fixed is not None:
        ft, fp = fixed
        ft = np.asarray(ft, float).reshape(-1)
        if ft.size:
            k = np.searchsorted(times, ft)
            k = np.clip(k, 0, len(times) - 1)
            hit = times[k] == ft
            pos[k[hit]] = np.asarray(fp, float).reshape(-1, 3)[hit]
    return pos
