"""Gradient refinement of a planned path on the smooth information surrogate.

After greedy selection (and CMA-ES), :class:`SurrogateRefinement` moves the
viewpoints to maximise :class:`~ipp_opt.planning.surrogate.InformationSurrogate`
with IPOPT (``casadi.nlpsol``, MUMPS, L-BFGS Hessian):

    maximise over w    G(P(w))                 surrogate gain of the images, bits
    subject to         |v(t_i)|² <= v̄²,  |a(t_i)|² <= ā²   at the check samples t_i
                       lower <= p(t_i), P_k(w) <= upper      (field x altitude box)
                       |w - w0|_∞ <= max_step_m, lower <= w <= upper

with the **segment times fixed** at those the evaluator gives the start
waypoints ``w0`` (velocity ramp, one scaling to the planning limits).  For fixed
times the minimum-snap coefficients are linear in the waypoints, so positions,
velocities and accelerations at fixed times are affine, ``X = G w + g0``
(:func:`affine_maps`, built from ``H + 1`` closed-form solves); the image
poses ``P_k`` at the camera's times are then affine too.  The duration is fixed,
so maximising the gain is maximising the gain per second.  ``v̄, ā`` are the
planning limits, or the start path's own sampled maxima where those are higher
(the evaluator accepts 2 % over), so ``w0`` is always feasible.

The planner's discrete objective is the judge: the refined waypoints are
returned only if ``true_utility`` (the evaluator's utility, re-timed from the
new waypoints) is higher than that of ``w0``; otherwise ``w0`` comes back
(``accepted=False``).  The planner then times and checks the flown plan exactly
as for any other path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ipp_opt._ipopt import ipopt_options
from ipp_opt.planning.context import ReplanContext
from ipp_opt.planning.evaluation import PathEvaluator, path_points
from ipp_opt.planning.objectives import Information, TimeVarying
from ipp_opt.planning.surrogate import DEFAULT_SHARPNESS, InformationSurrogate

SIGMOID_TAIL = 8.0  # footprint sigmoids are below e^-8 beyond this many 1/sharpness outside
UNIT_STEP_M = 1.0  # waypoint perturbation of the affine map (exact: the map is linear)
LIMIT_SLACK = 1e-9  # relative slack on the start path's own maxima used as bounds


@dataclass(frozen=True, eq=False)
class RefineResult:
    """Outcome of one refinement.

    ``waypoints`` (H, 3) m: the refined ones if ``accepted``, else the input.
    ``surrogate_before/after`` (bits): surrogate gain of the input and of IPOPT's
    result; ``true_before/after``: ``true_utility`` of both (``true_after`` of
    IPOPT's result even when rejected).  ``status``: IPOPT's return status, or
    ``"skipped: ..."``.  ``iterations``: IPOPT iterations.  ``wall_ms``: the
    whole call; ``build_ms``/``solve_ms``: maps + surrogate + solver
    construction, and IPOPT.  ``n_images``, ``n_cells``: the NLP's size.
    """

    waypoints: np.ndarray
    surrogate_before: float
    surrogate_after: float
    true_before: float
    true_after: float
    status: str
    iterations: int
    wall_ms: float
    accepted: bool
    build_ms: float = float("nan")
    solve_ms: float = float("nan")
    n_images: int = 0
    n_cells: int = 0


def affine_maps(generator, start, points, segment_times, times, orders=(0, 1, 2)):
    """Affine maps from the waypoints to the trajectory at fixed ``times``.

    For fixed segment times the generator's coefficients are linear in the
    waypoints (and the start state), so derivative ``order`` of the trajectory
    at ``times`` is ``G @ w + g0`` per axis, the same ``G`` for x, y and z.

    Parameters
    ----------
    generator : with ``solve(points, segment_times, start)`` (linear in points)
    start : BoundaryState — ``start.position == points[0]``.
    points : (H + 1, 3) m — the start position then the H waypoints.
    segment_times : (H,) s
    times : (N,) s after the start.
    orders : derivative orders (0 position, 1 velocity, 2 acceleration).

    Returns
    -------
    dict order -> ``(G, g0)``: (N, H) and (N, 3), in m, m/s or m/s² per m.
    """
    pts = np.asarray(points, dtype=float)
    t = np.asarray(times, dtype=float)
    base = generator.solve(pts, segment_times, start).trajectory
    H = pts.shape[0] - 1
    out = {o: (np.empty((t.size, H)), base(t, o)) for o in orders}
    for j in range(H):
        moved = pts.copy()
        moved[j + 1] += UNIT_STEP_M
        traj = generator.solve(moved, segment_times, start).trajectory
        for o in orders:
            out[o][0][:, j] = (traj(t, o) - out[o][1]).mean(axis=1) / UNIT_STEP_M
    return {o: (G, b - G @ pts[1:]) for o, (G, b) in out.items()}


def _integer(name: str, value, lo: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return int(value)


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not (float(value) > 0 and math.isfinite(float(value))):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SurrogateRefinement:
    """IPOPT on the smooth surrogate, accepted only if the true utility improves.

    Parameters
    ----------
    sharpness : float, 1/m — footprint-edge sigmoid slope of the surrogate.
    max_iter : int — IPOPT iterations.
    max_step_m : float, m — trust region: no waypoint coordinate moves further.
    samples_per_segment : int — check samples of the limits and the box.
    tol : float — IPOPT's tolerance on the scaled objective (gain / start gain).
    max_wall_s : float, s — IPOPT's wall-time limit (its best iterate is used).
    """

    sharpness: float = DEFAULT_SHARPNESS
    max_iter: int = 20
    max_step_m: float = 4.0
    samples_per_segment: int = 12
    tol: float = 1e-4
    max_wall_s: float = 0.25

    def __post_init__(self):
        _positive("sharpness", self.sharpness)
        _integer("max_iter", self.max_iter, 1)
        _positive("max_step_m", self.max_step_m)
        _integer("samples_per_segment", self.samples_per_segment, 2)
        _positive("tol", self.tol)
        _positive("max_wall_s", self.max_wall_s)

    def refines(self, objective) -> bool:
        """Whether it refines any replan scored with ``objective``: an
        :class:`~ipp_opt.planning.objectives.Information` one, or a
        :class:`~ipp_opt.planning.objectives.TimeVarying` one with an information part
        (then only the replans whose draw is information are refined; the others are
        recorded ``refine = "skipped: ..."``)."""
        if isinstance(objective, TimeVarying):
            return any(
                isinstance(o, Information)
                for o in (objective.information, objective.classification)
            )
        return isinstance(objective, Information)

    def refine(
        self,
        context: ReplanContext,
        waypoints: np.ndarray,
        true_utility: Callable[[np.ndarray], float],
    ) -> RefineResult:
        """Refine ``waypoints`` ((H, 3) m, after greedy / CMA-ES) in the replan
        ``context`` (its scenario, belief ``grid``, scoring ``objective`` — only
        :class:`~ipp_opt.planning.objectives.Information` has a surrogate — ``state``,
        camera clock, ``remaining_s``, ``generator``, ``limit_fraction`` and
        ``constraints``); ``true_utility`` ((H, 3) -> float) is the planner's discrete
        objective (``PathEvaluator.evaluate(w).utility``).  See the module docstring."""
        wall0 = time.perf_counter()
        w0 = np.asarray(waypoints, dtype=float)
        if w0.ndim != 2 or w0.shape[1] != 3 or w0.shape[0] < 1 or not np.all(np.isfinite(w0)):
            raise ValueError(f"waypoints must be a finite (H, 3) array, got shape {w0.shape}")
        true_before = float(true_utility(w0))

        def skipped(why: str) -> RefineResult:
            ms = (time.perf_counter() - wall0) * 1e3
            nan = float("nan")
            return RefineResult(
                w0, nan, nan, true_before, true_before, f"skipped: {why}", 0, ms, False
            )

        if not isinstance(context.objective, Information):
            return skipped(f"objective {context.objective.name!r} has no smooth surrogate")
        sc = context.scenario
        ev = PathEvaluator(context, None)  # times w0 by the velocity ramp (no NLP time shape)
        traj, _ = ev.trajectory(w0)
        t_img = ev.image_times(min(traj.duration, ev.remaining_s))
        if t_img.size == 0:
            return skipped("no image on the path")
        pts = path_points(context.state.position, w0, ev.upper[2])
        times = traj.segment_times
        tau = np.linspace(0.0, 1.0, self.samples_per_segment)
        t_chk = (traj.knot_times[:-1, None] + times[:, None] * tau[None]).ravel()
        maps = affine_maps(context.generator, context.state, pts, times, t_chk)
        G_img, g_img = affine_maps(context.generator, context.state, pts, times, t_img, (0,))[0]
        P0 = G_img @ pts[1:] + g_img
        lo_x = np.minimum(np.maximum(ev.lower, pts[1:] - self.max_step_m), pts[1:])
        hi_x = np.maximum(np.minimum(ev.upper, pts[1:] + self.max_step_m), pts[1:])
        sur = InformationSurrogate(
            sc, context.grid.logodds, self.sharpness, window=self._window(sc, G_img, P0)
        )
        solver, fn, lbg, ubg = self._solver(sur, maps, (G_img, g_img), ev, pts[1:])
        build_ms = (time.perf_counter() - wall0) * 1e3
        x0 = pts[1:].ravel(order="F")
        s0 = time.perf_counter()
        sol = solver(x0=x0, lbx=lo_x.ravel(order="F"), ubx=hi_x.ravel(order="F"), lbg=lbg, ubg=ubg)
        solve_ms = (time.perf_counter() - s0) * 1e3
        stats = solver.stats()
        w1 = np.clip(np.asarray(sol["x"]).reshape(-1, 3, order="F"), lo_x, hi_x)
        sur_before = float(fn(x0))
        sur_after = float(fn(w1.ravel(order="F")))
        true_after = float(true_utility(w1))
        accepted = bool(true_after > true_before)
        return RefineResult(
            waypoints=w1 if accepted else w0,
            surrogate_before=sur_before,
            surrogate_after=sur_after,
            true_before=true_before,
            true_after=true_after,
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", 0)),
            wall_ms=(time.perf_counter() - wall0) * 1e3,
            accepted=accepted,
            build_ms=build_ms,
            solve_ms=solve_ms,
            n_images=int(t_img.size),
            n_cells=sur.n_cells,
        )

    def _window(self, scenario, G_img, P0):
        """Cells any image's footprint can reach within the trust region:
        ``(iy0, iy1, ix0, ix1)`` of the bounding box of the reachable rectangles."""
        reach = self.max_step_m * np.abs(G_img).sum(axis=1)  # (K,) m per axis
        lim = scenario.limits
        h = np.minimum(P0[:, 2] + reach, lim.max_altitude)
        hx, hy = scenario.camera.half_extent(h)
        tail = SIGMOID_TAIL / self.sharpness
        x0 = (P0[:, 0] - reach - hx - tail).min()
        x1 = (P0[:, 0] + reach + hx + tail).max()
        y0 = (P0[:, 1] - reach - hy - tail).min()
        y1 = (P0[:, 1] + reach + hy + tail).max()
        c = scenario.field.cell_size
        ny, nx = scenario.field.shape
        ix0, ix1 = int(np.clip(np.floor(x0 / c), 0, nx)), int(np.clip(np.ceil(x1 / c), 0, nx))
        iy0, iy1 = int(np.clip(np.floor(y0 / c), 0, ny)), int(np.clip(np.ceil(y1 / c), 0, ny))
        return (iy0, iy1, ix0, ix1)

    def _solver(self, sur, maps, img_map, ev, w0):
        """IPOPT solver of the NLP and the surrogate as a function of ``x``
        (the waypoints, column-major (3H,)), and the constraint bounds."""
        import casadi as ca

        H = w0.shape[0]
        x = ca.MX.sym("w", 3 * H)
        W = ca.reshape(x, H, 3)

        def affine(G, g0):
            return ca.mtimes(ca.DM(G), W) + ca.DM(g0)

        P_img = affine(*img_map)
        gain = sur.expression(P_img)
        fn = ca.Function("surrogate_of_waypoints", [x], [gain])
        scale = max(abs(float(fn(w0.ravel(order="F")))), 1.0)
        (Gp, gp), (Gv, gv), (Ga, ga) = maps[0], maps[1], maps[2]
        v_start = np.sum((Gv @ w0 + gv) ** 2, axis=1)
        a_start = np.sum((Ga @ w0 + ga) ** 2, axis=1)
        v_cap = max(ev.target.max_speed**2, v_start.max() * (1 + LIMIT_SLACK))
        a_cap = max(ev.target.max_accel**2, a_start.max() * (1 + LIMIT_SLACK))
        # rows the trust region cannot make active are left out: a sample moves by at
        # most max_step_m * sum_j |G_ij| per axis (IPOPT's cost grows with the rows)
        step = self.max_step_m

        def reachable_norm(G, value2):
            return (np.sqrt(value2) + math.sqrt(3.0) * step * np.abs(G).sum(axis=1)) ** 2

        rows_v = np.flatnonzero(reachable_norm(Gv, v_start) > v_cap)
        rows_a = np.flatnonzero(reachable_norm(Ga, a_start) > a_cap)
        P_chk = Gp @ w0 + gp
        P_im = img_map[0] @ w0 + img_map[1]
        g_parts, lbg, ubg = [], [], []
        if rows_v.size:
            vel = affine(Gv[rows_v], gv[rows_v])
            g_parts.append(ca.sum2(vel * vel))
            lbg.append(np.full(rows_v.size, -np.inf))
            ubg.append(np.full(rows_v.size, v_cap))
        if rows_a.size:
            acc = affine(Ga[rows_a], ga[rows_a])
            g_parts.append(ca.sum2(acc * acc))
            lbg.append(np.full(rows_a.size, -np.inf))
            ubg.append(np.full(rows_a.size, a_cap))
        for G, g0, P in ((Gp, gp, P_chk), (*img_map, P_im)):
            reach = step * np.abs(G).sum(axis=1)[:, None]  # (N, 1) m
            near = (P - reach < ev.lower) | (P + reach > ev.upper)  # (N, 3)
            for axis in range(3):
                rows = np.flatnonzero(near[:, axis])
                if rows.size:
                    g_parts.append(ca.mtimes(ca.DM(G[rows]), W[:, axis]) + ca.DM(g0[rows, axis]))
                    lbg.append(np.full(rows.size, ev.lower[axis]))
                    ubg.append(np.full(rows.size, ev.upper[axis]))
        g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)
        lbg = np.concatenate(lbg) if lbg else np.zeros(0)
        ubg = np.concatenate(ubg) if ubg else np.zeros(0)
        opts = ipopt_options(
            self.max_iter,
            self.tol,
            **{"ipopt.acceptable_tol": 10 * self.tol, "ipopt.max_wall_time": self.max_wall_s},
        )
        solver = ca.nlpsol("surrogate_refine", "ipopt", {"x": x, "f": -gain / scale, "g": g}, opts)
        return solver, fn, lbg, ubg
