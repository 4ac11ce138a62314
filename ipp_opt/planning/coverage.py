"""The lawnmower baseline: boustrophedon coverage at a fixed altitude.

Lanes run east-west, one footprint apart (so their footprints tile the field
north-south), inset by half a footprint at each end (by ``field.clearance_m`` where
that is more, a narrow camera's footprint: then a strip along the edges, the clearance
less half a footprint wide, is outside every footprint).  The UAV descends from its
start to the south-west lane end, then flies the lanes alternately east and
west.  Every leg is a rest-to-rest minimum-snap segment (a straight line), made
by the same trajectory generator as the adaptive plans, and lasts a whole number
of camera periods, so an image is taken at every lane end; each leg gets the
fewest periods that keep it within the speed and acceleration limits and keep
consecutive images along a lane at most one footprint apart.  Every cell is
therefore seen, but for that strip (tests/test_mission.py checks it).  Periods left in
the budget are then given to the lanes in turn, so coverage finishes within the budget at
the slowest speed that does (seed: fixed 8.66 m, lanes one footprint apart,
the speed that completes coverage within B).

On a polygon field (``field.boundary``, ``field.no_fly``) the lanes keep the same
spacing over the boundary's bounding box and are clipped to the boundary
(:func:`ipp_opt.geometry.horizontal_chords`); a lane end on the boundary is inset by
up to half a footprint (less where the boundary slants outward within the lane's
band, never closer than the field's clearance plus :data:`ZONE_MARGIN_M` to it), and a
lane is cut where a no-fly zone crosses it, the zone's clearance (``field.clearance_m``
or its own) plus :data:`ZONE_MARGIN_M` clear of the zone (no inset there: the
camera sees into the zone).  The pieces are flown boustrophedon: on along the same
lane past a zone, else the nearest end of a piece on the next lane, else the nearest
piece left.  A connection whose straight line would leave the boundary or come
within that of a zone is routed (:func:`ipp_opt.geometry.route`, with the clearances
plus :data:`ZONE_MARGIN_M`, else the clearances alone), each route point one more
rest-to-rest leg.  Rest-to-rest legs are straight, so the
first leg, from the mission's start state, is the only curved one: it is checked
exactly, and when it would leave the boundary or enter a zone the UAV first brakes
to rest along its velocity.  The whole plan is then checked exactly
(:func:`ipp_opt.geometry.path_excursion`, with the clearances).  The plain rectangle
flies the plan it always did (its lanes sit half a footprint inside the edges, more than
the default clearance, or at the clearance where a narrow camera's half footprint is
less; the first leg is checked against the rectangle shrunk by it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ipp_opt.constraints import DerivativeNorm, NoFlyZone, Region, limits_of
from ipp_opt.planning.flyable import BOX_TOL_M, flight_box
from ipp_opt.planning.planner import PlanResult
from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    Trajectory,
    box_excursion,
    check_dynamics,
    meets_limits,
)

MAX_PERIODS = 1_000  # per leg; a leg that needs more is a configuration error
COVER_TOL_M = 1e-9  # slack when comparing image spacing with the footprint side
ZONE_MARGIN_M = 0.5
"""Distance (m) beyond the clearances (``field.clearance_m``, a zone's own) that lanes
and turns keep from no-fly zones, and lane ends from a polygon field's boundary."""
_CUT_SLACK_M = 0.01  # lane cuts sit this much beyond their margin, so routes accept them
_BAND_SAMPLES = 9  # rows sampled across a lane's band for the boundary's reach
EXCURSION_TOL_M = 1e-6  # the exact check of the flown plan against boundary and zones


@dataclass(frozen=True)
class Lawnmower:
    """Coverage formulation; ``plan`` returns the whole mission at once."""

    name: str = "lawnmower"
    altitude: float = 8.66
    generator: object = field(default_factory=ClosedFormMinSnap)

    def corners(self, scenario) -> np.ndarray:
        """(N, 3) lane ends in flight order, metres (on a polygon field: the ends of
        the lane pieces, without the route points between them)."""
        if not scenario.field.is_rectangle:
            return np.array([p for piece in self._pieces(scenario) for p in piece])
        f = scenario.field
        h = self._altitude(scenario)
        hx, hy = (float(v) for v in scenario.camera.half_extent(h))
        # lane ends half a footprint inside the edges, or at the clearance where that is
        # more (a narrow camera's footprint): never outside the flight box
        c = float(getattr(f, "clearance_m", 0.0))
        iy, ix = max(hy, c), max(hx, c)
        if c <= hy:  # footprints must cover the cell *centres* c/2 .. size - c/2
            span = f.size_y - f.cell_size - 2 * hy
        else:  # lanes from the clearance to the clearance, one footprint apart at most
            span = f.size_y - 2 * c
        n_lanes = 1 + max(0, math.ceil(span / (2 * hy) - 1e-12))
        if n_lanes == 1:
            ys = np.array([f.size_y / 2])
        else:
            ys = np.linspace(iy, f.size_y - iy, n_lanes)
        x0, x1 = (ix, f.size_x - ix) if f.size_x > 2 * ix else (f.size_x / 2, f.size_x / 2)
        pts = []
        for j, y in enumerate(ys):
            a, b = (x0, x1) if j % 2 == 0 else (x1, x0)
            pts.append((a, y, h))
            if b != a:
                pts.append((b, y, h))
        return np.array(pts)

    def _altitude(self, scenario) -> float:
        lim = scenario.limits
        h = float(self.altitude)
        if not lim.min_altitude <= h <= lim.max_altitude:
            raise ValueError(
                f"lawnmower altitude must lie in [{lim.min_altitude}, {lim.max_altitude}] m, "
                f"got {h!r}"
            )
        return h

    def _pieces(self, scenario) -> list[list[np.ndarray]]:
        """The lane pieces of a polygon field in flight order, each one or two
        (3,) points (a single point where the piece is narrower than its insets)."""
        from ipp_opt.geometry import Polygon

        f = scenario.field
        h = self._altitude(scenario)
        hx, hy = (float(v) for v in scenario.camera.half_extent(h))
        region = f.region
        bx0, by0, bx1, by1 = (float(v) for v in region.bounds)
        span = (by1 - by0) - f.cell_size - 2 * hy
        n_lanes = 1 + max(0, math.ceil(span / (2 * hy) - 1e-12))
        ys = [0.5 * (by0 + by1)] if n_lanes == 1 else np.linspace(by0 + hy, by1 - hy, n_lanes)
        blocked = []
        for i, z in enumerate(f.zones):
            cut = f.zone_clearance(i) + ZONE_MARGIN_M + _CUT_SLACK_M
            try:
                blocked.append(Polygon(np.asarray(z.offset_vertices(cut)), name="zone margin"))
            except ValueError:  # a non-convex zone whose offset folds: sample its chords
                blocked.append(z)
        pieces = [p for y in ys for p in self._lane(f, float(y), hx, hy, blocked)]
        pieces += self._fill(f, pieces, hx, hy, blocked)
        if not pieces:
            raise ValueError(
                f"no lawnmower lane at {h} m fits field.clearance_m={f.clearance_m:g} m + "
                f"{ZONE_MARGIN_M} m inside field.boundary and away from field.no_fly"
            )
        lanes = {y: j for j, y in enumerate(sorted({y for y, _, _ in pieces}))}
        order = _boustrophedon([(lanes[y], y, lo, hi) for y, lo, hi in pieces])
        return [[np.array([x, y, h]) for x in xs] for xs, y in order]

    def _lane(self, f, y: float, hx: float, hy: float, blocked) -> list[tuple]:
        """The pieces ``(y, x_west, x_east)`` of the lane at ``y``: the boundary's
        chords minus the zones' (with their margin), ends inset."""
        from ipp_opt.geometry import horizontal_chords

        region = f.region
        free = [[float(a), float(b), "edge", "edge"] for a, b in horizontal_chords(region, y)]
        for i, (z, bz) in enumerate(zip(f.zones, blocked, strict=True)):
            cut = f.zone_clearance(i) + ZONE_MARGIN_M + _CUT_SLACK_M
            for za, zb in _zone_chords(z, bz, y, cut):
                free = _subtract(free, za, zb)
        edge = f.clearance_m + ZONE_MARGIN_M
        out = []
        for a, b, ka, kb in free:
            lo = self._inset(region, y, hy, hx, a, b, +1) if ka == "edge" else a
            hi = self._inset(region, y, hy, hx, a, b, -1) if kb == "edge" else b
            if lo > hi:
                lo = hi = min(max(0.5 * (lo + hi), a), b)
            lo = _clear_end(region, y, lo, hi, +1, edge)
            hi = _clear_end(region, y, lo, hi, -1, edge)
            if lo > hi:
                continue
            a2, b2 = np.array([lo, y]), np.array([hi, y])
            if region.segment_inside(a2, b2, f.clearance_m) and all(
                z.segment_outside(a2, b2, f.zone_clearance(i) + ZONE_MARGIN_M)
                for i, z in enumerate(f.zones)
            ):  # holds by construction; a piece that does not is dropped
                out.append((y, lo, hi))
        return out

    def _fill(self, f, pieces, hx: float, hy: float, blocked) -> list[tuple]:
        """Extra lane pieces for the map cells (not under a zone) that no piece's
        swept footprint reaches, e.g. under a notch of a non-convex boundary: for the
        lowest such row, the lane within half a footprint of it (half-cell steps, north
        first) whose pieces reaching that row see the most cells left."""
        c = f.cell_size
        xs, ys = f.cell_centres()
        need = np.ones(f.shape, bool) if f.inside is None else f.inside.copy()
        for z in f.zones:
            zx0, zy0, zx1, zy1 = (float(v) for v in z.bounds)
            cols = np.flatnonzero((xs >= zx0) & (xs <= zx1))
            rows = np.flatnonzero((ys >= zy0) & (ys <= zy1))
            if cols.size and rows.size:
                gx, gy = np.meshgrid(xs[cols], ys[rows])
                under = z.contains(np.column_stack([gx.ravel(), gy.ravel()]))
                block = need[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
                block &= ~under.reshape(block.shape)
        eps = 1e-9

        def swept(piece):
            y, lo, hi = piece
            r = (ys >= y - hy - eps) & (ys <= y + hy + eps)
            k = (xs >= lo - hx - eps) & (xs <= hi + hx + eps)
            return np.ix_(r, k)

        for piece in pieces:
            need[swept(piece)] = False
        extra = []
        for _ in range(4 * len(ys)):
            rows = np.flatnonzero(need.any(axis=1))
            if not rows.size:
                break
            iy = rows[0]
            best, best_n = None, 0
            for y in np.arange(ys[iy] + hy, ys[iy] - hy - eps, -0.5 * c):
                got = self._lane(f, float(y), hx, hy, blocked)
                reach = [p for p in got if need[iy][swept(p)[1].ravel()].any()]
                n = sum(int(np.count_nonzero(need[swept(p)])) for p in reach)
                if n > best_n:  # the lane that reaches most of what is left
                    best, best_n = reach, n
            if best is None:  # unreachable from any lane: give up on this row
                need[iy] = False
                continue
            for piece in best:
                need[swept(piece)] = False
                extra.append(piece)
        return extra

    @staticmethod
    def _inset(region, y, hy, hx, a, b, side) -> float:
        """The end of the chord ``[a, b]`` at ``y`` on its west (``side=+1``) or east
        (``-1``) side: half a footprint in from the boundary, less where the boundary
        reaches further out within the lane's band (so the footprint still gets
        there), and at least :data:`ZONE_MARGIN_M` from it."""
        from ipp_opt.geometry import horizontal_chords

        end = a if side > 0 else b
        reach = end
        for yy in y + hy * np.linspace(-1.0, 1.0, _BAND_SAMPLES):
            for ca, cb in horizontal_chords(region, float(yy)):
                if ca <= b and cb >= a:  # overlaps this chord
                    reach = min(reach, float(ca)) if side > 0 else max(reach, float(cb))
        x = reach + side * hx  # the footprint's edge reaches the band's far end
        x = max(x, end + side * ZONE_MARGIN_M) if side > 0 else min(x, end + side * ZONE_MARGIN_M)
        return min(x, end + hx) if side > 0 else max(x, end - hx)

    def _points(self, scenario, state: BoundaryState) -> tuple[np.ndarray, list, np.ndarray]:
        """Polygon field: ``(points (N+1, 3), is_lane per leg, corners)``: the start,
        then every rest point (route points included) in flight order."""
        f = scenario.field
        pts, lanes, flown = [np.asarray(state.position, float)], [], []
        for piece in self._pieces(scenario):
            try:
                via = _connect(f, pts[-1], piece[0])
            except ValueError:
                # cut off from the UAV (a zone meets the boundary around it): skip the lane
                continue
            for q in via:
                pts.append(np.array([q[0], q[1], piece[0][2]]))
                lanes.append(False)
            for k, p in enumerate(piece):
                pts.append(p)
                lanes.append(k > 0)
            flown.append(piece)
        if not flown:
            raise ValueError(
                "no lawnmower lane can be reached from the start inside field.boundary and "
                "outside field.no_fly"
            )
        corners = np.array([p for piece in flown for p in piece])
        return np.array(pts), lanes, corners

    def plan(
        self,
        scenario,
        grid,
        state: BoundaryState,
        t: float,
        first_image_s: float,
        rng: np.random.Generator,
        objective_rng: np.random.Generator | None = None,
        constraints=None,
        workspace=None,
    ) -> PlanResult:
        """The whole coverage mission from ``state`` at mission time ``t`` (s).
        ``constraints``: the mission's list (``None``: the scenario's own); each leg
        gets the fewest camera periods that meet its speed, acceleration and jerk
        norms (:meth:`unenforceable` says which constraints it cannot take).
        ``workspace``: the mission's caches (unused: the lawnmower keeps none)."""
        wall0 = time.perf_counter()
        constraints = scenario.constraints if constraints is None else tuple(constraints)
        lim = limits_of(constraints)
        period = scenario.camera.period_s
        side_x = 2 * float(scenario.camera.half_extent(self.altitude)[0])
        box = flight_box(scenario)
        polygonal = not scenario.field.is_rectangle
        if polygonal:
            pts, lane_flags, corners = self._points(scenario, state)
        else:
            corners = self.corners(scenario)
            pts = np.vstack([state.position, corners])
            lane_flags = [
                k > 0 and abs(a[1] - b[1]) < 1e-9 and abs(a[0] - b[0]) > 1e-9
                for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True))
            ]
        legs = []  # [a, b, lead, n_periods, is_lane]
        start = "direct"
        if polygonal:  # the first leg, from the start state, is checked exactly
            try:
                n = self._min_periods(
                    pts[0], pts[1], first_image_s, period, lim, side_x, lane_flags[0], state,
                    box, scenario.field,
                )  # fmt: skip
            except ValueError:
                if _at_rest(state):
                    raise
                # brake to rest along the velocity, then fly the plan from there
                stop, n = self._brake(scenario, state, first_image_s, period, box, lim)
                start = "brake"
                legs.append([pts[0], stop, first_image_s, n, False])
                pts, lane_flags, _ = self._points(scenario, BoundaryState(stop))
            else:
                legs.append([pts[0], pts[1], first_image_s, n, lane_flags[0]])
                pts, lane_flags = pts[1:], lane_flags[1:]
        for k in range(len(pts) - 1):
            a, b = pts[k], pts[k + 1]
            first = not legs and k == 0
            lead = first_image_s if first else 0.0
            n = self._min_periods(
                a, b, lead, period, lim, side_x, lane_flags[k], state if first else None, box
            )
            legs.append([a, b, lead, n, lane_flags[k]])
        return self._finish(scenario, state, t, first_image_s, wall0, corners, legs, start, lim)

    def unenforceable(self, scenario, constraints) -> tuple[str, ...]:
        """The constraints the lawnmower does not enforce, each as ``"<name>: <why>"``:
        it meets any speed, acceleration or jerk norm (by the periods per leg), and the
        field's own boundary and zones (its lanes are laid from them); another region or
        zone, or anything else, is refused."""
        f = scenario.field
        own = [getattr(f, "region", None), *getattr(f, "zones", ())]
        out = []
        for c in constraints:
            if isinstance(c, DerivativeNorm):
                continue
            if isinstance(c, Region | NoFlyZone):
                if not any(c.polygon is p for p in own):
                    out.append(
                        f"{c.name}: the lawnmower lays its lanes from the field's own boundary "
                        f"and no-fly zones"
                    )
                continue
            out.append(f"{getattr(c, 'name', c)!s}: the lawnmower does not enforce it")
        return tuple(out)

    def _brake(self, scenario, state, lead, period, box, lim) -> tuple[np.ndarray, int]:
        """A stop point along the velocity that the first leg reaches inside the
        boundary and outside the zones, and its periods; ``ValueError`` if none."""
        from ipp_opt.planning.lattice import clear

        f = scenario.field
        pos = np.asarray(state.position, float)
        speed = float(np.linalg.norm(state.velocity))
        ahead = state.velocity / max(speed, 1e-12)
        stop_m = max(speed**2 / lim.max_accel, 1e-3)
        lo, hi = box
        for factor in (1.0, 1.5, 0.75, 2.0, 0.5, 3.0):
            p = np.clip(pos + ahead * stop_m * factor, lo, hi)
            if not clear(f, p[None, :2], 0.0)[0]:
                continue
            try:
                n = self._min_periods(pos, p, lead, period, lim, 0.0, False, state, box, f)
            except ValueError:
                continue
            return p, n
        raise ValueError(
            f"lawnmower cannot brake from {np.round(pos, 2).tolist()} at "
            f"{np.round(state.velocity, 2).tolist()} m/s inside field.boundary and outside "
            f"field.no_fly within the limits"
        )

    def _finish(
        self, scenario, state, t, first_image_s, wall0, corners, legs, start, lim
    ) -> PlanResult:
        period = scenario.camera.period_s
        need = sum(lead + n * period for _, _, lead, n, _ in legs)
        remaining = scenario.budget_s - t
        lanes = [i for i, leg in enumerate(legs) if leg[4]] or list(range(len(legs)))
        i = 0
        while need + period <= remaining + 1e-9:  # spend what is left on slower lanes
            legs[lanes[i % len(lanes)]][3] += 1
            need += period
            i += 1
        pieces = [
            self._leg(a, b, lead + n * period, state if k == 0 else None)
            for k, (a, b, lead, n, _) in enumerate(legs)
        ]
        traj = Trajectory.concatenate(pieces)
        if not meets_limits(traj, lim):  # cannot happen by construction; say so loudly
            raise RuntimeError(f"lawnmower plan breaks the limits: {check_dynamics(traj, lim)}")
        if not scenario.field.is_rectangle:
            depth, when = _excursion(traj, scenario.field)
            if depth > EXCURSION_TOL_M:  # cannot happen by construction either
                raise RuntimeError(
                    f"lawnmower plan leaves field.boundary or enters field.no_fly by "
                    f"{depth:.3g} m at t = {when:.3g} s"
                )
        status = {
            "optimiser": "none",
            "dynamics": "ok",
            "path": "coverage",
            "timing": "coverage",
            "repair": "none",
            "coverage_s": float(need),
            "complete_within_budget": bool(need <= remaining + 1e-9),
        }
        if start != "direct":  # a polygon field's moving start: braked first
            status["start"] = start
        return PlanResult(
            trajectory=traj,
            execute_s=traj.duration,
            waypoints=corners,
            is_global=np.ones(len(corners), bool),
            objective="coverage",
            objective_before=float("nan"),
            objective_after=float("nan"),
            evaluations=0,
            wall_s=time.perf_counter() - wall0,
            status=status,
            final=True,
        )

    def _leg(self, a, b, duration, start):
        start = start if start is not None else BoundaryState(np.asarray(a, float))
        return self.generator.solve(np.vstack([a, b]), np.array([duration]), start).trajectory

    def _min_periods(self, a, b, lead, period, lim, side_x, is_lane, start, box, field=None) -> int:
        """Fewest periods for the leg; with ``field`` (a polygon field's first leg,
        from the start state) its path must also stay inside the boundary and out of
        the zones, checked exactly."""
        for n in range(0 if lead > 0 else 1, MAX_PERIODS):
            duration = lead + n * period
            if duration <= 0:
                continue
            traj = self._leg(a, b, duration, start)
            if not meets_limits(traj, lim) or box_excursion(traj, *box) > BOX_TOL_M:
                continue
            if field is not None and _excursion(traj, field)[0] > EXCURSION_TOL_M:
                continue
            if is_lane:
                xs = traj(np.arange(n + 1) * period + lead)[:, 0]
                if np.max(np.abs(np.diff(xs))) > side_x + COVER_TOL_M:
                    continue
            return n
        raise ValueError(
            f"lawnmower leg {np.round(a, 2).tolist()} -> {np.round(b, 2).tolist()} "
            f"cannot be flown within the limits and the field/altitude box in up to "
            f"{MAX_PERIODS} camera periods"
        )


def _at_rest(state: BoundaryState) -> bool:
    return all(float(np.linalg.norm(state.derivative(k))) <= 1e-9 for k in (1, 2, 3))


def _excursion(traj: Trajectory, field) -> tuple[float, float]:
    """Deepest exact excursion (m) of ``traj`` into the clearance of the boundary or of a
    zone (``field.clearance_m``, a zone's own)."""
    from ipp_opt.geometry import path_excursion

    worst = path_excursion(
        traj, field.region, keep="inside", tol_m=EXCURSION_TOL_M, margin_m=field.clearance_m
    )
    for i, zone in enumerate(field.zones):
        got = path_excursion(
            traj, zone, keep="outside", tol_m=EXCURSION_TOL_M, margin_m=field.zone_clearance(i)
        )
        if got[0] > worst[0]:
            worst = got
    return float(worst[0]), float(worst[1])


def _zone_chords(zone, blocked, y: float, margin: float) -> list[tuple[float, float]]:
    """x-intervals of the line at ``y`` within ``margin`` of ``zone``: the chords of its
    offset polygon ``blocked``; for a zone whose offset is not a valid polygon (it is
    ``zone`` itself), the chords of rows across the band ``y ± margin`` widened by
    ``margin``."""
    from ipp_opt.geometry import horizontal_chords

    if blocked is not zone:
        return [(float(a), float(b)) for a, b in horizontal_chords(blocked, y)]
    x0, y0, x1, y1 = (float(v) for v in zone.bounds)
    if y < y0 - margin or y > y1 + margin:
        return []
    out = []
    rows = np.clip(y + margin * np.linspace(-1.0, 1.0, 21), y0, y1)
    for yy in rows:
        out += [(float(a) - margin, float(b) + margin) for a, b in horizontal_chords(zone, yy)]
    return out


def _clear_end(region, y: float, lo: float, hi: float, side: int, margin: float) -> float:
    """The west (``side=+1``) or east (``-1``) end of the piece ``[lo, hi]`` at ``y``,
    stepped in until it is ``margin`` (m) inside the boundary (past the other end when
    it cannot be: the piece is then dropped)."""
    x = lo if side > 0 else hi
    step = max(0.05, 0.01 * (hi - lo))
    while lo <= x <= hi:
        if float(region.signed_distance([[x, y]])[0]) <= -margin + 1e-9:
            return x
        x += side * step
    return hi + 1.0 if side > 0 else lo - 1.0


def _subtract(free: list, za: float, zb: float) -> list:
    """``free`` intervals ``[a, b, kind_a, kind_b]`` minus ``(za, zb)``; cut ends are
    of kind ``"zone"``."""
    out = []
    for a, b, ka, kb in free:
        if zb <= a or za >= b:
            out.append([a, b, ka, kb])
            continue
        if za > a:
            out.append([a, za, ka, "zone"])
        if zb < b:
            out.append([zb, b, "zone", kb])
    return out


def _boustrophedon(pieces: list) -> list:
    """Flight order of lane pieces ``(lane, y, x_west, x_east)``: ``[(xs, y), ...]``
    with ``xs`` the piece's ends in flight direction (one when the piece is a point).
    Starts at the south-west end; after a piece, on along the same lane in the same
    direction, else the piece of the next lane with the nearest end, else the
    nearest piece left."""
    left = set(range(len(pieces)))
    cur = min(left, key=lambda i: (pieces[i][0], pieces[i][2]))
    direction = +1
    out = []
    while True:
        j, y, lo, hi = pieces[cur]
        left.discard(cur)
        xs = [lo, hi] if direction > 0 else [hi, lo]
        out.append((xs if hi != lo else [lo], y))
        if not left:
            return out
        x_end = xs[-1]
        if direction > 0:
            ahead = [i for i in left if pieces[i][0] == j and pieces[i][2] > hi]
            nearest = min(ahead, key=lambda i: pieces[i][2], default=None)
        else:
            ahead = [i for i in left if pieces[i][0] == j and pieces[i][3] < lo]
            nearest = max(ahead, key=lambda i: pieces[i][3], default=None)
        if nearest is not None:  # on along the lane, past the zone
            cur = nearest
            continue
        candidates = [i for i in left if pieces[i][0] == j + 1] or sorted(left)

        def gap(i, x_end=x_end, y=y):
            jj, yy, a, b = pieces[i]
            return (min(math.hypot(a - x_end, yy - y), math.hypot(b - x_end, yy - y)), jj, a)

        cur = min(candidates, key=gap)
        _, yy, a, b = pieces[cur]
        if a == b:
            direction = -direction
        else:
            west_first = math.hypot(a - x_end, yy - y) <= math.hypot(b - x_end, yy - y)
            direction = +1 if west_first else -1


def _connect(field, a, b) -> list:
    """Route points (x, y) between the rest points ``a`` and ``b`` ((3,), m): none when
    the straight line keeps the clearances plus :data:`ZONE_MARGIN_M` from the zones and
    the clearance from the boundary, else the inner points of
    :func:`ipp_opt.geometry.route` (with the clearances plus :data:`ZONE_MARGIN_M`, else
    the clearances alone)."""
    from ipp_opt.geometry import route

    a2, b2 = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    if np.allclose(a2, b2):
        return []
    zones, edge = field.zones, field.clearance_m
    margins = [field.zone_clearance(i) for i in range(len(zones))]

    def straight(extra: float) -> bool:
        return field.region.segment_inside(a2, b2, edge) and all(
            z.segment_outside(a2, b2, m + extra) for z, m in zip(zones, margins, strict=True)
        )

    if straight(ZONE_MARGIN_M):
        return []
    for extra in (ZONE_MARGIN_M, 0.0):
        path = route(a2, b2, field.region, zones, edge + extra, [m + extra for m in margins])
        if path is not None:
            path = np.asarray(path, float).reshape(-1, 2)
            inner = [p for p in path if not (np.allclose(p, a2) or np.allclose(p, b2))]
            return inner
    if straight(0.0):
        return []
    raise ValueError(
        f"lawnmower cannot connect {np.round(a2, 2).tolist()} to {np.round(b2, 2).tolist()} "
        f"inside field.boundary and outside field.no_fly"
    )
