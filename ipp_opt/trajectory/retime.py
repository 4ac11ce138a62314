"""Time-optimal retiming of a trajectory's path with TOPP-RA (toppra).

**Path parameter.** TOPP-RA is run on the path parametrised by *arc length* ``r``:
``p'(r)`` is the unit tangent and ``p''(r)`` the curvature vector. The polynomial's
own time is a poor path parameter: at a rest end ``|dp/dt| → 0`` like ``t³`` while
the time-optimal ``dt/dτ`` is unbounded there, which toppra (``ṡ = 0`` at the end,
``ṡ²`` linear between gridpoints) cannot represent; on a straight line that costs
≈ 6 % of the optimal time. In arc length the speed limit is the exact bound
``ṙ² <= v_max²``, and since the tangent ``T`` and the curvature vector ``κ`` are
orthogonal the acceleration ``T r̈ + κ ṙ²`` has norm ``sqrt(r̈² + |κ|² ṙ⁴)``: the
Euclidean limit is a disc in the plane ``(r̈, |κ| ṙ²)``, imposed through an
inscribed 64-gon with a vertex on the ``r̈`` axis (at most 0.12 % conservative,
exact on straight lines), with toppra's interpolation discretisation (each stage's
``r̈`` checked at both of its gridpoints).

**Gridpoints.** At least ``gridpoints`` intervals and ``per_segment`` per polynomial
segment (a long path needs them where it turns: with a fixed 100 on 1,000 waypoints
TOPP-RA's "minimum" was 21× the polynomial's own duration), placed by arc length and
turning angle. The polynomial's timing is itself feasible when it meets the limits, so
a "minimum" duration longer than it (beyond the limit margins,
:data:`MIN_DURATION_SLACK`) means the grid is too coarse: the grid is then doubled,
up to ``max_gridpoints``, and if that is not enough the call raises rather than report
a wrong minimum. Intervals of equal monitor step; the polynomial times
of the gridpoints come from an approximate inversion, and their arc lengths are
then integrated accurately (Gauss–Legendre), so the path data at every gridpoint is
exact.

**Retimed trajectory.** ``ParametrizeConstAccel`` (constant ``r̈`` per interval)
fixes the time of every gridpoint and, at each, the position, velocity
``T ṙ`` and the one-sided accelerations ``T r̈ + κ ṙ²``. The returned
:class:`~ipp_opt.trajectory.polynomial.Trajectory` is the quintic Hermite
interpolant of those (one segment per interval): positions and velocities are
continuous, accelerations jump at gridpoints as in every time-optimal (bang-bang)
profile, and the curve deviates from the polynomial's path by ``path_error``
(reported; sub-millimetre with 100 gridpoints). toppra enforces the limits only at
gridpoints, so the refit is checked *exactly* (:func:`check_dynamics`-grade maxima
per interval); where an interval overshoots, the limits given to toppra at its two
gridpoints (and their neighbours) are tightened by the overshoot and the retiming
repeated (typically one repeat).

Boundary speeds are preserved: ``ṙ = |v|`` of the polynomial at both ends (zero at
a rest end; a replan from a moving UAV starts at the UAV's velocity).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ipp_opt.trajectory.feasibility import DYNAMICS_TOL, TrajectoryInfeasible
from ipp_opt.trajectory.limits import limit_values
from ipp_opt.trajectory.polynomial import Trajectory
from ipp_opt.trajectory.polyops import (
    derivative_coeffs,
    eval_rows,
    poly_dot,
    rows_max,
    stationary_candidates,
)
from ipp_opt.trajectory.problem import endpoint_matrix_inverse

__all__ = [
    "ARC_QUADRATURE_NODES",
    "GRID_PER_SEGMENT",
    "MAX_GRIDPOINTS",
    "MIN_DURATION_SLACK",
    "MOVING_SPEED",
    "TOPP_MARGIN",
    "TOPP_MAX_ATTEMPTS",
    "TimeOptimal",
    "TimingResult",
]

MOVING_SPEED = 1e-6
"""Speeds (m/s) at or below this count as rest (tangent then taken just inside)."""

REST_DERIVATIVE_REL = 1e-6
"""A derivative ``p^(m)`` at a rest end counts as non-vanishing above this fraction of
``extent / duration^m`` (round-off in the vanishing ones reaches ≈1e-8 of it)."""

STOP_SEPARATION = 1e-6
"""Pieces between stops (or a stop and an end) shorter than this fraction of the path's
length are merged: near a rest end the speed creeps like (t − T)³."""

STOP_SPEED_REL = 1e-9
"""An interior point slower than this fraction of the peak speed is a stop: the path
reverses there and is retimed piecewise, rest to rest."""

TOPP_MAX_ATTEMPTS = 8
"""Most TOPP-RA runs (each with limits tightened locally where the previous overshot)."""

TOPP_START_MARGIN = (1e-4, 2e-3)
"""Relative margins (speed, acceleration) of the limits given to toppra's first run:
they absorb most between-gridpoint overshoot (≈1e-5 in speed, ≈1e-3 in acceleration
with 100 gridpoints) for ≈0.1 % of flight time, saving a second run."""

TOPP_MARGIN = 5e-3
"""Extra relative tightening where a run overshot, so that retries converge fast."""

ARC_QUADRATURE_NODES = 16
"""Gauss–Legendre nodes per grid interval for the arc lengths of the gridpoints."""

TURN_WEIGHT = 0.5
"""Share of gridpoints placed by turning angle (the rest by arc length): toppra sees
the curvature only at gridpoints, so turns need them."""

TURN_MIN = 1e-3
"""Total turning (rad) below which the gridpoints follow arc length only."""

PATH_ERROR_TABLE = 16
"""Sub-intervals per grid interval of the arc-length table used for ``path_error``."""

PATH_ERROR_ITER = 3
"""Newton steps (from the table) used to locate path points for ``path_error``."""

GRID_PER_SEGMENT = 16
"""Default least number of grid intervals per polynomial segment: each segment turns,
and TOPP-RA sees the curvature only at gridpoints (16 brings the minimum duration of
100 random waypoints within 0.2 % of its 32-per-segment value)."""

MAX_GRIDPOINTS = 20_000
"""Default cap on grid intervals (1,250 segments at the default density): toppra's
memory and time grow linearly, ≈ 45 kB and ≈ 0.3 ms per interval and run (≈ 0.9 GB
at the cap)."""

MIN_DURATION_SLACK = 5e-3
"""Relative excess of the TOPP-RA duration over a feasible polynomial's that the limit
margins explain (speed and acceleration tightened by up to 0.2 %, the 64-gon 0.12 %);
above it the grid is refined."""

_COARSE_PER_INTERVAL = 4  # coarse arc-length table density, for placing gridpoints


@dataclass(frozen=True, eq=False)
class TimingResult:
    """Result of :meth:`TimeOptimal.retime`.

    Attributes
    ----------
    min_duration : float
        Time-optimal traversal time of the path under the limits, s (the duration
        of ``trajectory``).
    trajectory : Trajectory
        The retimed path (quintic Hermite refit, see the module notes); passes
        :func:`~ipp_opt.trajectory.feasibility.check_dynamics`.
    gap : float
        Polynomial duration ÷ ``min_duration`` (the polynomial's optimality gap).
    return_code : str
        toppra's ``ParameterizationReturnCode`` name (``"Ok"``).
    attempts : int
        TOPP-RA runs needed (more than 1 where limits overshot between gridpoints).
    n_gridpoints : int
        Gridpoints used.
    path_error : float
        Largest distance (m) between the refit and the polynomial's path, measured
        at the middle of every interval.
    solve_ms : float
        Wall time, ms.
    """

    min_duration: float
    trajectory: Trajectory
    gap: float
    return_code: str
    attempts: int
    n_gridpoints: int
    path_error: float
    solve_ms: float

    def fits(self, budget_s: float) -> bool:
        """Whether the time-optimal traversal fits in ``budget_s`` seconds."""
        b = float(budget_s)
        if math.isnan(b):
            raise ValueError(f"budget_s must be a number, got {budget_s!r}")
        return self.min_duration <= b


def _toppra_classes():
    """Path and constraint classes deriving from toppra's (imported lazily)."""
    return _grid_path_class(), _speed_norm_class(), _accel_norm_class()


def _grid_path_class():
    """``GridPath``: a toppra geometric path tabulated at the gridpoints."""
    from toppra.interpolator import AbstractGeometricPath

    class GridPath(AbstractGeometricPath):
        """The arc-length path, tabulated at the gridpoints (all TOPP-RA reads)."""

        def __init__(self, r: np.ndarray, pos: np.ndarray, tangent, curvature) -> None:
            self._r, self._tab = r, (pos, tangent, curvature)

        def __call__(self, path_positions, order: int = 0):
            s = np.asarray(path_positions, dtype=float)
            idx = np.searchsorted(self._r, s)
            if order > 2 or np.any(idx >= self._r.size) or np.any(self._r[idx] != s):
                raise ValueError("GridPath is known only at its gridpoints, orders 0-2")
            return self._tab[order][idx]

        @property
        def dof(self) -> int:
            return 3

        @property
        def path_interval(self):
            return np.array([self._r[0], self._r[-1]])

        @property
        def waypoints(self):
            return self._r, self._tab[0]

    return GridPath


def _speed_norm_class():
    """``SpeedNorm``: toppra's linear constraint form of the Euclidean speed limit."""
    from toppra.constraint import LinearConstraint

    class SpeedNorm(LinearConstraint):
        """``ṙ² <= vlim²`` per gridpoint (unit tangent: the exact Euclidean limit)."""

        def __init__(self, vlim: np.ndarray) -> None:
            super().__init__()
            self.vlim, self.dof = vlim, 3
            self._format_string = "    Euclidean speed limit\n"

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            xb = np.zeros((gridpoints.size, 2))
            xb[:, 1] = self.vlim**2
            return None, None, None, None, None, None, xb

    return SpeedNorm


def _accel_norm_class():
    """``AccelNorm``: toppra's linear constraint form of the Euclidean acceleration limit
    (an inner polygon of the disc)."""
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

    class AccelNorm(LinearConstraint):
        """``|T u + κ x| <= alim`` per gridpoint, as a polygon in the (u, |κ| x) plane.

        ``T ⊥ κ`` in arc length, so ``|a|² = u² + |κ|² x²``: the ball is a disc in
        two variables, approximated from inside by a regular polygon with a vertex
        on the ``u`` axis (exact for straight motion); gridpoint ``i``'s limit
        ``alim_i = f_i a_max`` divides its rows by ``f_i``.
        """

        def __init__(self, alim: np.ndarray, amax: float, n_sides: int) -> None:
            super().__init__()
            self.factor, self.amax, self.dof, self.identical = alim / amax, amax, 3, True
            phi = math.pi / n_sides + 2.0 * math.pi * np.arange(n_sides) / n_sides
            self.normals = np.column_stack([np.cos(phi), np.sin(phi)])
            self.g = np.full(n_sides, amax * math.cos(math.pi / n_sides))
            self.set_discretization_type(DiscretizationType.Interpolation)
            self._format_string = "    Euclidean acceleration limit\n"

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            kappa = np.linalg.norm(path(gridpoints, 2), axis=1)
            inv = 1.0 / self.factor
            a = np.zeros((gridpoints.size, 2))  # v = (u, |κ| x) / f
            b = np.zeros((gridpoints.size, 2))
            a[:, 0] = inv
            b[:, 1] = kappa * inv
            return canlinear_colloc_to_interpolate(
                a,
                b,
                np.zeros_like(a),
                self.normals,
                self.g,
                None,
                None,
                gridpoints,
                identical=True,
            )

    return AccelNorm


def _arc_between(traj: Trajectory, a: np.ndarray, b: np.ndarray, rule) -> np.ndarray:
    """∫_a^b |v| dt elementwise with the Gauss–Legendre ``rule = (nodes, weights)``, m."""
    x, w = rule
    half = 0.5 * (b - a)
    tt = (0.5 * (a + b))[:, None] + half[:, None] * x[None, :]
    sp = np.linalg.norm(traj(tt.ravel(), 1), axis=1).reshape(tt.shape)
    return (sp * w[None, :]).sum(axis=1) * half


def _rest_tangent(traj: Trajectory, at_start: bool) -> np.ndarray:
    """Direction of motion leaving (or reaching) a rest end: the lowest-order
    non-vanishing time derivative there, signed (``v(T − ε) ∝ (−ε)^(m−1) p^(m)(T)``)."""
    t = 0.0 if at_start else traj.duration
    size = max(float(np.ptp(traj.waypoints, axis=0).max()), 1e-12)
    for m in range(1, traj.n_coeffs):
        d = traj(t, m)
        n = float(np.linalg.norm(d))
        if n > REST_DERIVATIVE_REL * size / traj.duration**m:
            return d / n if (at_start or (m - 1) % 2 == 0) else -d / n
    raise ValueError("trajectory does not move: its path cannot be retimed")


def _interior_stops(traj: Trajectory) -> np.ndarray:
    """Times (s) strictly inside where the speed vanishes (the path reverses there).

    Candidates are the stationary points of ``|v|²`` (and the knots); a stop is one
    with speed at most :data:`STOP_SPEED_REL` times the peak speed, or
    :data:`MOVING_SPEED`.
    """
    dc = derivative_coeffs(traj.coeffs, 1)
    if dc.shape[1] < 2:
        return np.zeros(0)
    cands = stationary_candidates(poly_dot(dc, dc))
    speed = np.linalg.norm(eval_rows(dc, cands), axis=2) / traj.segment_times[:, None]
    times = traj.knot_times[:-1, None] + cands * traj.segment_times[:, None]
    floor = max(STOP_SPEED_REL * float(speed.max()), MOVING_SPEED)
    stops = np.unique(times[speed <= floor])
    if stops.size == 0:
        return stops
    # a stop splits the path only where both sides move (not the creeping ends of a rest
    # end): compare arc lengths, from a coarse table (positions repeat on out-and-back paths)
    grid = np.linspace(0.0, traj.duration, 64 * traj.n_segments + 1)
    sp = np.linalg.norm(traj(grid, 1), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(grid))])
    at = np.interp(stops, grid, arc)
    gap = STOP_SEPARATION * arc[-1]
    keep, last = [], 0.0
    for t, r in zip(stops, at, strict=True):
        if r - last > gap and arc[-1] - r > gap:
            keep.append(t)
            last = r
    return np.array(keep)


def _tangent_curvature(traj: Trajectory, t: np.ndarray):
    """Unit tangent and curvature vector ``(a − (a·T)T)/|v|²`` at gridpoint times ``t``.

    At a rest end (speed at most :data:`MOVING_SPEED`) the tangent is the direction
    of motion from the lowest non-vanishing derivative and the curvature is set to
    0 (it multiplies ``ṙ² = 0`` there).
    """
    v, a = traj(t, 1), traj(t, 2)
    sp = np.linalg.norm(v, axis=1)
    rest = sp <= MOVING_SPEED
    if np.any(rest[1:-1]):
        raise TrajectoryInfeasible(  # a ValueError too
            "trajectory stands still inside its path: it cannot be retimed",
            status="stands-still",
        )
    tan = v / np.where(rest, 1.0, sp)[:, None]
    if rest[0]:
        tan[0] = _rest_tangent(traj, True)
    if rest[-1]:
        tan[-1] = _rest_tangent(traj, False)
    curv = (a - np.einsum("ij,ij->i", a, tan)[:, None] * tan) / np.where(rest, 1.0, sp**2)[:, None]
    curv[rest] = 0.0
    return tan, curv


class TimeOptimal:
    """Time-optimal retiming under Euclidean speed and acceleration limits (TOPP-RA).

    Parameters
    ----------
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
    gridpoints : int
        Least number of grid intervals (default 100).
    per_segment : int
        Least number of grid intervals per polynomial segment (default
        :data:`GRID_PER_SEGMENT`); the count used is the larger of the two.
    max_gridpoints : int
        Most grid intervals (default :data:`MAX_GRIDPOINTS`): a path that needs more
        raises :class:`TrajectoryInfeasible` (``status="grid-limit"``).
    accel_sides : int
        Sides of the inner polygon of the acceleration disc (default 64: at most
        0.12 % conservative, exact for straight motion).
    max_attempts : int
        See :data:`TOPP_MAX_ATTEMPTS`.
    """

    def __init__(
        self,
        limits,
        gridpoints: int = 100,
        accel_sides: int = 64,
        max_attempts: int = TOPP_MAX_ATTEMPTS,
        *,
        per_segment: int = GRID_PER_SEGMENT,
        max_gridpoints: int = MAX_GRIDPOINTS,
    ) -> None:
        self.max_speed, self.max_accel = limit_values(limits)
        for name, value, least in (
            ("gridpoints", gridpoints, 2),
            ("per_segment", per_segment, 1),
            ("max_gridpoints", max_gridpoints, 2),
        ):
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < least:
                raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
        if max_gridpoints < gridpoints:
            raise ValueError(
                f"max_gridpoints must be >= gridpoints, got {max_gridpoints!r} < {gridpoints!r}"
            )
        self.per_segment, self.max_gridpoints = int(per_segment), int(max_gridpoints)
        if not isinstance(max_attempts, (int, np.integer)) or max_attempts < 1:
            raise ValueError(f"max_attempts must be a positive integer, got {max_attempts!r}")
        self.gridpoints = int(gridpoints)
        self.max_attempts = int(max_attempts)
        if not isinstance(accel_sides, (int, np.integer)) or accel_sides < 4:
            raise ValueError(f"accel_sides must be an integer >= 4, got {accel_sides!r}")
        self.accel_sides = int(accel_sides)
        self._classes = _toppra_classes()
        self._hermite = endpoint_matrix_inverse(6)
        leg = np.polynomial.legendre.leggauss
        self._gauss = (leg(4), leg(8), leg(ARC_QUADRATURE_NODES))

    def n_intervals(self, trajectory: Trajectory) -> int:
        """Grid intervals for ``trajectory`` before any refinement: the larger of
        ``gridpoints`` and ``per_segment`` × its segment count."""
        return max(self.gridpoints, self.per_segment * trajectory.n_segments)

    def grid(self, trajectory: Trajectory, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Gridpoints: polynomial times ``t`` (s) and arc lengths ``r`` (m), (G + 1,) each.

        ``n`` intervals (default :meth:`n_intervals`), placed at equal steps of a
        monitor that mixes arc length and turning angle (:data:`TURN_WEIGHT`), from a
        coarse table; each ``r_i`` is then integrated accurately at its ``t_i``.
        """
        n = self.n_intervals(trajectory) if n is None else int(n)
        coarse_t = np.linspace(0.0, trajectory.duration, _COARSE_PER_INTERVAL * n + 1)
        length = np.concatenate(
            [
                [0.0],
                np.cumsum(_arc_between(trajectory, coarse_t[:-1], coarse_t[1:], self._gauss[0])),
            ]
        )
        if length[-1] <= 0.0:
            raise ValueError("trajectory does not move: its path cannot be retimed")
        v, a = trajectory(coarse_t, 1), trajectory(coarse_t, 2)
        sp2 = np.einsum("ij,ij->i", v, v)
        rate = np.linalg.norm(np.cross(v, a), axis=1) / np.maximum(sp2, MOVING_SPEED)
        turn = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(coarse_t))])
        monitor = length / length[-1]
        if turn[-1] > TURN_MIN:
            monitor = (1 - TURN_WEIGHT) * monitor + TURN_WEIGHT * turn / turn[-1]
        t = np.interp(np.linspace(0.0, 1.0, n + 1), monitor, coarse_t)
        t[0], t[-1] = 0.0, trajectory.duration
        t = np.unique(t)
        r = np.concatenate(
            [[0.0], np.cumsum(_arc_between(trajectory, t[:-1], t[1:], self._gauss[2]))]
        )
        keep = np.concatenate([[True], np.diff(r) > 1e-12 * r[-1]])
        keep[-1] = True
        return t[keep], r[keep]

    def retime(self, trajectory: Trajectory) -> TimingResult:
        """Time-optimal parametrisation of ``trajectory``'s path.

        Parameters
        ----------
        trajectory : Trajectory
            The path (its shape; its timing is replaced). Its boundary speeds are
            kept.

        Returns
        -------
        TimingResult

        Raises
        ------
        TrajectoryInfeasible
            toppra fails (``compute_trajectory`` returns ``None``, e.g. a moving start
            faster than the limits allow) or the limits still overshoot after
            ``max_attempts`` runs, or the path needs more than ``max_gridpoints``
            intervals (``"grid-limit"``); ``status`` holds toppra's return code or
            reason.
        ValueError
            The trajectory does not move.
        """
        if not isinstance(trajectory, Trajectory):
            raise ValueError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
        t0 = time.perf_counter()
        stops = _interior_stops(trajectory)
        cuts = np.concatenate([[0.0], stops, [trajectory.duration]])
        pieces = (
            [trajectory]
            if stops.size == 0
            else [trajectory.between(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        )
        # the path reverses at a stop (a cusp): each piece is retimed from rest to rest
        feasible = trajectory.peak_speed()[0] <= self.max_speed * (
            1 + DYNAMICS_TOL
        ) and trajectory.peak_accel()[0] <= self.max_accel * (1 + DYNAMICS_TOL)
        scale = 1
        while True:
            counts = [scale * self.n_intervals(p) for p in pieces]
            if sum(counts) > self.max_gridpoints:
                raise TrajectoryInfeasible(
                    f"TOPP-RA needs more than max_gridpoints={self.max_gridpoints} grid "
                    f"intervals for this path ({trajectory.n_segments} segments; "
                    f"{sum(counts)} at {scale}x the base density)",
                    status="grid-limit",
                )
            parts = [self._retime_piece(p, t0, n) for p, n in zip(pieces, counts, strict=True)]
            total = sum(p.min_duration for p in parts)
            # a feasible polynomial bounds the optimum: a longer "minimum" is a coarse grid
            if not feasible or total <= trajectory.duration * (1 + MIN_DURATION_SLACK):
                break
            scale *= 2
        if len(parts) == 1:
            return parts[0]
        joined = Trajectory.concatenate([p.trajectory for p in parts])
        return TimingResult(
            min_duration=joined.duration,
            trajectory=joined,
            gap=trajectory.duration / joined.duration,
            return_code=parts[-1].return_code,
            attempts=max(p.attempts for p in parts),
            n_gridpoints=sum(p.n_gridpoints for p in parts),
            path_error=max(p.path_error for p in parts),
            solve_ms=(time.perf_counter() - t0) * 1e3,
        )

    def _retime_piece(self, trajectory: Trajectory, t0: float, n: int) -> TimingResult:
        """:meth:`retime` for a path without interior stops, on ``n`` grid intervals."""
        from toppra.algorithm import TOPPRA

        path_cls, speed_cls, accel_cls = self._classes
        t_grid, r = self.grid(trajectory, n)
        dr = np.diff(r)
        pos = trajectory(t_grid, 0)
        tan, curv = _tangent_curvature(trajectory, t_grid)
        path = path_cls(r, pos, tan, curv)
        ends = np.linalg.norm(trajectory([0.0, trajectory.duration], 1), axis=1)
        sd_start = float(ends[0]) if ends[0] > MOVING_SPEED else 0.0
        sd_end = float(ends[1]) if ends[1] > MOVING_SPEED else 0.0

        vlim = np.full(r.size, self.max_speed * (1 - TOPP_START_MARGIN[0]))
        alim = np.full(r.size, self.max_accel * (1 - TOPP_START_MARGIN[1]))
        v_floor = (self.max_speed * (1 + DYNAMICS_TOL)) ** 2
        a_floor = (self.max_accel * (1 + DYNAMICS_TOL)) ** 2
        code = "ErrUnknown"
        for attempt in range(1, self.max_attempts + 1):
            n_runs = attempt
            instance = TOPPRA(
                [speed_cls(vlim), accel_cls(alim, self.max_accel, self.accel_sides)],
                path,
                gridpoints=r,
                solver_wrapper="seidel",
                parametrizer="ParametrizeConstAccel",
            )
            out = instance.compute_trajectory(sd_start, sd_end)
            code = instance.problem_data.return_code.name
            if out is None or code != "Ok":
                raise TrajectoryInfeasible(
                    f"TOPP-RA failed ({code}); boundary speeds {ends[0]:.6g}, {ends[1]:.6g} m/s, "
                    f"limits {self.max_speed:g} m/s, {self.max_accel:g} m/s²",
                    status=str(code),
                )
            sd = np.asarray(instance.problem_data.sd_vec, dtype=float)
            x = sd**2
            u = 0.5 * np.diff(x) / dr
            dt = 2.0 * dr / (sd[:-1] + sd[1:])
            if not np.all(np.isfinite(dt)):
                raise TrajectoryInfeasible("TOPP-RA profile stops inside the path", status=code)
            refit = self._hermite_refit(pos, tan, curv, sd, x, u, dt)
            bad_v, over_v = self._overshoot(refit, 1, v_floor, self.max_speed)
            bad_a, over_a = self._overshoot(refit, 2, a_floor, self.max_accel)
            if not (bad_v.size or bad_a.size):
                break
            # Limits hold only at gridpoints: tighten them locally, at the gridpoints of
            # each interval that overshoots and their neighbours, by the overshoot, and
            # run again.
            last = r.size - 1
            for lim, bad, over in ((vlim, bad_v, over_v), (alim, bad_a, over_a)):
                for idx in (np.maximum(bad - 1, 0), bad, bad + 1, np.minimum(bad + 2, last)):
                    lim[idx] = np.minimum(lim[idx], lim[idx] / over * (1 - TOPP_MARGIN))
        else:
            raise TrajectoryInfeasible(
                f"TOPP-RA result still exceeds the limits after {self.max_attempts} runs",
                status="limits-violated",
            )
        err = self._path_error(trajectory, refit, t_grid, r, sd, u, dt, self._gauss[1])
        dur = refit.duration
        ms = (time.perf_counter() - t0) * 1e3
        return TimingResult(
            min_duration=dur,
            trajectory=refit,
            gap=trajectory.duration / dur,
            return_code=str(code),
            attempts=n_runs,
            n_gridpoints=int(r.size),
            path_error=err,
            solve_ms=ms,
        )

    def _hermite_refit(self, pos, tan, curv, sd, x, u, dt) -> Trajectory:
        """Quintic Hermite segments through the TOPP-RA states at the gridpoints."""
        vel = tan * sd[:, None]
        acc0 = tan[:-1] * u[:, None] + curv[:-1] * x[:-1, None]  # start of each interval
        acc1 = tan[1:] * u[:, None] + curv[1:] * x[1:, None]  # end of each interval
        h = dt[:, None]
        ends = np.stack(
            [pos[:-1], vel[:-1] * h, acc0 * h**2, pos[1:], vel[1:] * h, acc1 * h**2], axis=1
        )  # (G, 6, 3) τ-derivatives, Hermite order
        return Trajectory(np.matmul(self._hermite, ends), dt)

    @staticmethod
    def _overshoot(refit: Trajectory, order: int, floor: float, limit: float):
        """Intervals whose exact maximum norm of derivative ``order`` exceeds the limit."""
        dc = derivative_coeffs(refit.coeffs, order)
        sq = poly_dot(dc, dc) / (refit.segment_times ** (2 * order))[:, None]
        val, _, exact = rows_max(sq, floor=floor)
        bad = np.nonzero(exact & (val > floor))[0]
        return bad, np.sqrt(val[bad]) / limit

    @staticmethod
    def _path_error(traj: Trajectory, refit: Trajectory, t_grid, r, sd, u, dt, rule) -> float:
        """Distance between refit and path at interval midpoints.

        The path point is found by inverting the arc length inside each interval
        (a table of :data:`PATH_ERROR_TABLE` sub-intervals, then Newton steps).
        """
        h = 0.5 * dt
        target = sd[:-1] * h + 0.5 * u * h**2  # arc length from r_i to the midpoint
        # per-interval table of arc length at PATH_ERROR_TABLE sub-points, then Newton
        frac = np.linspace(0.0, 1.0, PATH_ERROR_TABLE + 1)
        span = np.diff(t_grid)
        sub = t_grid[:-1, None] + span[:, None] * frac[None, :]
        pieces = _arc_between(traj, sub[:, :-1].ravel(), sub[:, 1:].ravel(), rule)
        table = np.concatenate(
            [np.zeros((span.size, 1)), np.cumsum(pieces.reshape(span.size, -1), axis=1)], axis=1
        )
        j = np.clip((table < target[:, None]).sum(axis=1) - 1, 0, PATH_ERROR_TABLE - 1)
        rows = np.arange(span.size)
        t0, c0 = sub[rows, j], table[rows, j]
        w = (target - c0) / np.maximum(table[rows, j + 1] - c0, 1e-300)
        t = t0 + np.clip(w, 0.0, 1.0) * (sub[rows, j + 1] - t0)
        for _ in range(PATH_ERROR_ITER):
            f = c0 + _arc_between(traj, t0, t, rule) - target
            sp = np.linalg.norm(traj(t, 1), axis=1)
            t = np.clip(t - f / np.maximum(sp, MOVING_SPEED), sub[rows, j], sub[rows, j + 1])
        mids = refit.knot_times[:-1] + h
        return float(np.max(np.linalg.norm(refit(mids) - traj(t), axis=1)))
