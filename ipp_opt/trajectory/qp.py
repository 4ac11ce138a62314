"""Minimum-derivative trajectories with speed and acceleration limits, as an OSQP QP.

Same cost and equality constraints as :class:`~ipp_opt.trajectory.minsnap.ClosedFormMinSnap`
(see :mod:`ipp_opt.trajectory.problem`), plus Euclidean limits, solved by OSQP.

**Variables.** The equalities that fix knot values (waypoints, start state, rest end)
are substituted and continuity holds by construction, leaving the free knot
derivatives ``y_P`` per axis. They enter *whitened*, ``y_P = d ⊙ L^-T z`` with
``diag(d) K_PP diag(d) = L Lᵀ``, so the cost is ``|z|² + 2 g·z + const`` (identity
Hessian). OSQP is a first-order method and the raw snap Hessian is Hilbert-like: run
cold on the un-whitened problem OSQP stopped at "solved" (``eps = 1e-6``) with the cost
2.5 % above the optimum and coefficients off by 4.5×; whitened it converges to the
optimum (``z = −g`` when no limit is active).

**Limits at samples.** For each sample ``(segment, τ, order)`` auxiliary variables
``w = p^(order)(t) / limit`` (velocity ``order = 1``, acceleration ``2``) are tied to ``z``
by equality rows — the basis derivatives at ``τ``
(:class:`~ipp_opt.trajectory.limits.BasisRows`), composed with the Hermite map and the
whitening — and kept in the inner polytope of the unit ball,
``u_j · w <= scale (1 − QP_LIMIT_MARGIN)`` (:class:`~ipp_opt.trajectory.limits.NormPolytope`),
so ``|p^(order)| <= limit`` at every sample.

**Samples, and why the limits hold between them.** The first samples are every
segment's exact speed and acceleration maxima of the unconstrained optimum (plus
``samples_per_segment`` uniform ones): where limits bind. After each solve the exact
check (stationary points of ``|v|²`` and ``|a|²``) finds any violation between samples;
a sample is added at each violating segment's maximum and the QP re-solved, until the
exact maxima meet the limits everywhere — or the solve fails loudly.

**Workspace reuse.** Whitening makes every sample's rows dense in ``z``, so the sparsity
pattern depends only on the segment count and the number of samples. OSQP workspaces
are kept per ``(segments, samples)`` and re-used through ``update``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ipp_opt.trajectory.feasibility import DYNAMICS_TOL, TrajectoryInfeasible
from ipp_opt.trajectory.limits import GEOMETRY_TOL_M, BasisRows, NormPolytope, limit_values
from ipp_opt.trajectory.polynomial import Trajectory
from ipp_opt.trajectory.polyops import derivative_coeffs, poly_dot, rows_max
from ipp_opt.trajectory.problem import (
    BoundaryState,
    Solution,
    Structure,
    endpoint_matrix_inverse,
    hermite_hessian,
    validate_derivative,
    validate_inputs,
)

__all__ = ["QP_LIMIT_MARGIN", "QPMinSnap"]

QP_LIMIT_MARGIN = 1e-4
"""Relative margin of the sampled polytope bounds below the limits, so that OSQP's
residual (``eps``-level) never pushes a sample past the exact check."""

SAMPLE_MERGE_TOL = 1e-9
"""A new sample within this (normalised time) of an existing one of the same segment
and order means the QP is not converging on that violation: fail loudly, don't loop."""

START_TAU = 1e-9
"""Samples of the first segment at ``τ <= START_TAU`` sit on the fixed start state and
are not constrained (see :meth:`QPMinSnap.solve`)."""

WORKSPACE_CACHE_SIZE = 32
"""Most OSQP workspaces kept per generator (oldest dropped first)."""


class _Workspace:
    """Sparsity pattern of one (segments, samples) structure, and its OSQP solver."""

    def __init__(self, n_free: int, n_samples: int, n_dirs: int, n_planes: int = 0) -> None:
        nz, m = 3 * n_free, n_samples
        self.n_z, self.n_w = nz, 3 * m
        self.n_x = nz + 3 * m
        # rows 0..3m-1: w_(p,d) - Σ_f G[p,f] z_(d,f) = c_(p,d); then polytope rows
        w_col = nz + np.arange(3 * m).reshape(m, 3)
        z_col = (np.arange(3) * n_free)[None, :, None] + np.arange(n_free)[None, None, :]
        z_col = np.broadcast_to(z_col, (m, 3, n_free))
        rows_w = np.arange(3 * m).reshape(m, 3)
        r = [rows_w.ravel(), np.repeat(rows_w.ravel(), n_free)]
        c = [w_col.ravel(), z_col.ravel()]
        poly = 3 * m + np.arange(m * n_dirs).reshape(m, n_dirs)
        r.append(np.repeat(poly.ravel(), 3))
        c.append(np.broadcast_to(w_col[:, None, :], (m, n_dirs, 3)).ravel())
        # corridor rows: n · p(sample) <= c, dense in the three axes' z
        planes = 3 * m + m * n_dirs + np.arange(n_planes)
        r.append(np.repeat(planes, nz))
        c.append(np.broadcast_to(np.arange(nz)[None, :], (n_planes, nz)).ravel())
        rows, cols = np.concatenate(r), np.concatenate(c)
        self.n_rows = 3 * m + m * n_dirs + n_planes
        self.order = np.lexsort((rows, cols))
        self.indices = rows[self.order].astype(np.int64)
        self.indptr = np.concatenate(
            [[0], np.cumsum(np.bincount(cols, minlength=self.n_x))]
        ).astype(np.int64)
        diag = np.arange(nz)
        self.p = sp.csc_matrix(
            (np.ones(nz), diag, np.concatenate([np.arange(nz + 1), np.full(3 * m, nz)])),
            shape=(self.n_x, self.n_x),
        )
        self.solver = None

    def a_matrix(self, data: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n_rows, self.n_x))


@dataclass(frozen=True, eq=False)
class _Whitened:
    """A QP's fixed part (:meth:`QPMinSnap._whitened`): the structure ``st``, the segment
    ``times`` and ``scaling``, the Hermite cost matrix ``big``, the fixed knot values
    ``y_fixed``, and the whitening ``y_P = d ⊙ L^-T z`` (``linv`` = L⁻¹) under which the
    cost is ``|z|² + 2 g·z + const``."""

    st: Structure
    times: np.ndarray
    scaling: np.ndarray
    big: np.ndarray
    y_fixed: np.ndarray
    d: np.ndarray
    linv: np.ndarray
    g: np.ndarray
    a_inv: np.ndarray

    def trajectory_of(self, z: np.ndarray) -> tuple[Trajectory, np.ndarray]:
        """The trajectory of the whitened free variables ``z`` and all knot values ``y``."""
        st = self.st
        n, nf = st.n_vars, st.n_free
        y = np.empty((n, 3))
        y[:nf] = self.d[:, None] * (self.linv.T @ z)
        y[nf:] = self.y_fixed
        return Trajectory(st.coefficients(y[st.position], self.scaling, self.a_inv), self.times), y


class QPMinSnap:
    """Minimum-derivative trajectory under Euclidean speed and acceleration limits (OSQP).

    Parameters
    ----------
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
    derivative, n_coeffs, end
        As :class:`~ipp_opt.trajectory.minsnap.ClosedFormMinSnap`.
    samples_per_segment : int
        Uniform samples ``τ = 0, 1/n, ..., (n-1)/n`` per segment, for both limits,
        added to the initial samples (the unconstrained optimum's per-segment
        maxima). Default 0.
    eps : float
        OSQP's absolute and relative tolerance (default 1e-6).
    max_refinements : int
        Re-solves allowed after adding samples at violations (default 20).
    polytope : NormPolytope, optional
        Inner approximation of the norm balls (default 32 directions: ≤ 7.7 %
        conservative at a face centre, exact at a vertex).
    warm_start : bool
        Start OSQP at the unconstrained optimum (default); ``False`` starts the
        first solve at ``z = 0``.
    polish : bool
        OSQP's solution polishing (default on: exact active-set solve after ADMM).
    max_iter : int
        OSQP iteration limit per solve.

    Notes
    -----
    Failures are loud: an OSQP status other than ``"solved"``, or limits still
    violated after ``max_refinements`` re-solves, raise
    :class:`~ipp_opt.trajectory.feasibility.TrajectoryInfeasible` (``status``: OSQP's
    status string or ``"limits-violated"``). A start state beyond the limits makes the
    QP infeasible.
    """

    def __init__(
        self,
        limits,
        derivative: int = 4,
        n_coeffs: int = 10,
        end: str = "rest",
        samples_per_segment: int = 0,
        eps: float = 1e-6,
        max_refinements: int = 20,
        polytope: NormPolytope | None = None,
        warm_start: bool = True,
        polish: bool = True,
        max_iter: int = 20000,
        geometric: tuple = (),
        corridor_samples: int = 8,
    ) -> None:
        self.limits_pair = limit_values(limits)
        self.geometric = tuple(geometric)
        if not isinstance(corridor_samples, (int, np.integer)) or corridor_samples < 2:
            raise ValueError(f"corridor_samples must be an integer >= 2, got {corridor_samples!r}")
        self.corridor_samples = int(corridor_samples)
        self.derivative, self.n_coeffs, self.end = validate_derivative(derivative, n_coeffs, end)
        if not isinstance(samples_per_segment, (int, np.integer)) or samples_per_segment < 0:
            raise ValueError(
                f"samples_per_segment must be an integer >= 0, got {samples_per_segment!r}"
            )
        eps = float(eps)
        if not (np.isfinite(eps) and eps > 0):
            raise ValueError(f"eps must be positive and finite, got {eps!r}")
        if not isinstance(max_refinements, (int, np.integer)) or max_refinements < 0:
            raise ValueError(f"max_refinements must be an integer >= 0, got {max_refinements!r}")
        if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
        self.samples_per_segment = int(samples_per_segment)
        self.eps = eps
        self.max_refinements = int(max_refinements)
        self.max_iter = int(max_iter)
        self.warm_start = bool(warm_start)
        self.polish = bool(polish)
        self.polytope = polytope if polytope is not None else NormPolytope()
        self.basis = BasisRows(self.n_coeffs, max_order=2)  # orders 0 (corridor) to 2
        self.a_inv = endpoint_matrix_inverse(self.n_coeffs)
        self._hess = hermite_hessian(self.n_coeffs, self.derivative)
        self._structures: dict[int, Structure] = {}
        self._workspaces: dict[tuple[int, int], _Workspace] = {}

    def __repr__(self) -> str:
        v, a = self.limits_pair
        return (
            f"QPMinSnap(max_speed={v:g}, max_accel={a:g}, derivative={self.derivative}, "
            f"n_coeffs={self.n_coeffs}, end={self.end!r})"
        )

    @property
    def ends_at_rest(self) -> bool:
        """Whether trajectories stop at the last waypoint (``end == "rest"``)."""
        return self.end == "rest"

    @property
    def time_homogeneous(self) -> bool:
        """Limits as constraints do not scale with time: re-solve for each scale."""
        return False

    def constrained(self, limits, geometric=()) -> QPMinSnap:
        """This QP's settings with other ``limits`` and ``geometric`` constraints (kept
        by convex corridors, see :meth:`solve`)."""
        return QPMinSnap(
            limits,
            geometric=geometric,
            corridor_samples=self.corridor_samples,
            derivative=self.derivative,
            n_coeffs=self.n_coeffs,
            end=self.end,
            samples_per_segment=self.samples_per_segment,
            eps=self.eps,
            max_refinements=self.max_refinements,
            polytope=self.polytope,
            warm_start=self.warm_start,
            polish=self.polish,
            max_iter=self.max_iter,
        )

    @property
    def max_speed(self) -> float:
        """Speed limit, m/s."""
        return self.limits_pair[0]

    @property
    def max_accel(self) -> float:
        """Acceleration limit, m/s²."""
        return self.limits_pair[1]

    def _settings(self) -> dict:
        return dict(
            eps_abs=self.eps,
            eps_rel=self.eps,
            polishing=self.polish,
            warm_starting=True,
            verbose=False,
            max_iter=self.max_iter,
        )

    def _workspace(
        self, n_segments: int, n_free: int, n_samples: int, n_planes: int = 0
    ) -> _Workspace:
        key = (n_segments, n_samples, n_planes)
        ws = self._workspaces.pop(key, None)
        if ws is None:
            ws = _Workspace(n_free, n_samples, self.polytope.n_directions, n_planes)
        self._workspaces[key] = ws  # most recently used last
        while len(self._workspaces) > WORKSPACE_CACHE_SIZE:
            self._workspaces.pop(next(iter(self._workspaces)))
        return ws

    def solve(self, waypoints, segment_times, start: BoundaryState | None = None) -> Solution:
        """Minimum-derivative trajectory meeting the limits everywhere.

        Parameters
        ----------
        waypoints : (N, 3) array, m
        segment_times : (N - 1,) array, s
        start : BoundaryState, optional
            As :meth:`ClosedFormMinSnap.solve`.

        Returns
        -------
        Solution
            ``status="solved"`` (OSQP's); ``iterations`` counts QP solves. The
            trajectory passes :func:`~ipp_opt.trajectory.feasibility.check_dynamics`.

        Raises
        ------
        TrajectoryInfeasible
            OSQP did not report ``"solved"`` (e.g. ``"primal infeasible"`` when the
            times are too short for the limits), or violations remain after
            ``max_refinements`` re-solves.
        """
        t0 = time.perf_counter()
        w, times, start = validate_inputs(waypoints, segment_times, start)
        s_count = times.size
        prob = self._whitened(w, times, start)
        vmax, amax = self.limits_pair
        floors = ((vmax * (1 + DYNAMICS_TOL)) ** 2, (amax * (1 + DYNAMICS_TOL)) ** 2)
        free_traj, _ = prob.trajectory_of(-prob.g)
        samples = _merge(self._peaks(free_traj), self._uniform(s_count))[0]
        # the start's velocity and acceleration are given, not chosen: constraining them
        # to the inner polytope would make a start beyond its 92 % radius infeasible.
        # They are checked exactly like every other point (a start over a limit still
        # fails loudly, through the violation check).
        samples = samples[~((samples[:, 0] == 0) & (samples[:, 1] <= START_TAU))]
        corridor = self._corridor(w) if self.geometric else None
        if corridor is not None and not any(len(c) for c in corridor):
            corridor = None  # e.g. the plain box: checked afterwards, as it always was
        pos = self._corridor_samples(corridor)
        z_start = -prob.g if self.warm_start else np.zeros_like(prob.g)
        for it in range(1, self.max_refinements + 2):
            z, status = self._solve_qp(prob, samples, pos, corridor, z_start)
            traj, y = prob.trajectory_of(z)
            extra = self._violations(traj, floors)
            more = self._geometric_violations(traj) if corridor is not None else extra[:0, :2]
            if extra.size == 0 and more.size == 0:
                cost = float(np.einsum("id,ij,jd->", y, prob.big, y))
                ms = (time.perf_counter() - t0) * 1e3
                return Solution(traj, max(cost, 0.0), status, ms, iterations=it)
            samples, stalled = _merge(samples, extra)
            if more.size:
                pos, stalled_pos = _merge_positions(pos, more)
                stalled = stalled or stalled_pos
            if stalled:
                break
            z_start = z
        raise TrajectoryInfeasible(
            f"limits or geometric constraints still violated between samples after {it} QP "
            f"solves (limits {vmax:g} m/s, {amax:g} m/s²)",
            status="limits-violated",
        )

    def _whitened(self, w: np.ndarray, times: np.ndarray, start: BoundaryState) -> _Whitened:
        """The problem's fixed part for these waypoints, times and start: the Hermite
        cost, the fixed knot values, and the whitening of the free ones."""
        s_count = times.size
        st = self._structures.get(s_count)
        if st is None:
            st = self._structures[s_count] = Structure(
                s_count, self.derivative, self.n_coeffs, self.end
            )
        n, nf = st.n_vars, st.n_free
        h = st.knot_scales(times)
        scaling = st.segment_scaling(times, h)
        w_t = times ** (1 - 2 * self.derivative)
        hess = w_t[:, None, None] * scaling[:, :, None] * self._hess[None] * scaling[:, None, :]
        big = np.bincount(st.flat_perm, weights=hess.ravel(), minlength=n * n).reshape(n, n)
        y_fixed = st.fixed_values(w, start, h)
        # whitening: y_P = d ⊙ L^-T z, cost |z|² + 2 g·z + const; optimum z = -g
        d = 1.0 / np.sqrt(np.diag(big[:nf, :nf]))
        # L⁻¹ explicitly: n_free is small (26 for 7 segments), and scipy's triangular
        # solves cost milliseconds each here (a second BLAS thread pool on busy cores)
        linv = np.linalg.inv(np.linalg.cholesky(big[:nf, :nf] * d[:, None] * d[None, :]))
        g = linv @ (d[:, None] * (big[:nf, nf:] @ y_fixed))
        return _Whitened(st, times, scaling, big, y_fixed, d, linv, g, self.a_inv)

    def _solve_qp(self, prob: _Whitened, samples, pos, corridor, z_start):
        """One OSQP solve with the limit rows at ``samples`` and the corridor rows at
        ``pos``, warm-started at ``z_start``: ``(z, OSQP's status)``.  Raises
        :class:`TrajectoryInfeasible` unless OSQP reports "solved"."""
        import osqp

        st, times, scaling, d, linv = prob.st, prob.times, prob.scaling, prob.d, prob.linv
        nf = st.n_free
        gmat, cvec = self._sample_rows(st, samples, times, scaling, d, linv, prob.y_fixed)
        prow, pbound = self._plane_rows(st, pos, corridor, times, scaling, d, linv, prob.y_fixed)
        m = samples.shape[0]
        ws = self._workspace(times.size, nf, m, pbound.size)
        nd = self.polytope.n_directions
        ax = np.concatenate(
            [
                np.ones(3 * m),
                -np.broadcast_to(gmat[:, None, :], (m, 3, nf)).ravel(),
                np.broadcast_to(self.polytope.directions[None], (m, nd, 3)).ravel(),
                prow.ravel(),
            ]
        )[ws.order]
        bound = (1.0 - QP_LIMIT_MARGIN) * self.polytope.scale
        lo = np.concatenate([cvec.ravel(), np.full(m * nd + pbound.size, -np.inf)])
        hi = np.concatenate([cvec.ravel(), np.full(m * nd, bound), pbound])
        q = np.concatenate([prob.g.T.ravel(), np.zeros(3 * m)])
        if ws.solver is None:
            ws.solver = osqp.OSQP()
            ws.solver.setup(ws.p, q, ws.a_matrix(ax), lo, hi, **self._settings())
        else:
            ws.solver.update(q=q, l=lo, u=hi, Ax=ax)
        w_start = gmat @ z_start + cvec
        ws.solver.warm_start(
            x=np.concatenate([z_start.T.ravel(), w_start.ravel()]), y=np.zeros(ws.n_rows)
        )
        res = ws.solver.solve(raise_error=False)  # the status is checked just below
        if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            vmax, amax = self.limits_pair
            raise TrajectoryInfeasible(
                f"OSQP status '{res.info.status}' after {res.info.iter} iterations "
                f"(limits {vmax:g} m/s, {amax:g} m/s²; segment times "
                f"{np.array2string(times, precision=3)})",
                status=str(res.info.status),
            )
        return res.x[: ws.n_z].reshape(3, nf).T, str(res.info.status)

    # ------------------------------------------------------------------ corridors

    def _corridor(self, w: np.ndarray) -> list[np.ndarray]:
        """Per segment, the (H, 4) half-spaces ``n · p <= c`` (rows ``[nx, ny, nz, c]``)
        of a convex corridor around the straight line between its waypoints that
        keeps every geometric constraint (each constraint's ``halfplanes``)."""
        out = []
        for i in range(len(w) - 1):
            try:
                planes = [c.halfplanes(w[i], w[i + 1]) for c in self.geometric]
            except ValueError as exc:
                raise TrajectoryInfeasible(
                    f"no convex corridor for segment {i}: {exc}", status="corridor-infeasible"
                ) from None
            out.append(np.vstack([np.zeros((0, 4)), *planes]))
        return out

    def _corridor_samples(self, corridor) -> np.ndarray:
        """(P, 2) samples (segment, τ) inside every segment that has corridor planes."""
        if corridor is None:
            return np.zeros((0, 2))
        n = self.corridor_samples
        tau = np.arange(1, n) / n
        segs = [s for s, planes in enumerate(corridor) if len(planes)]
        return np.array([(s, t) for s in segs for t in tau], float).reshape(-1, 2)

    def _plane_rows(self, st, pos, corridor, times, scaling, d, linv, y_fixed):
        """Rows (K, 3 n_free) over the whitened variables (axis-major) and upper bounds
        (K,) of the corridor constraints at the position samples ``pos``."""
        nz = 3 * st.n_free
        if corridor is None or pos.size == 0:
            return np.zeros((0, nz)), np.zeros(0)
        g0, c0 = self._sample_rows(
            st, np.column_stack([pos, np.zeros(len(pos))]), times, scaling, d, linv, y_fixed
        )
        rows, bounds = [], []
        for j, seg in enumerate(pos[:, 0].astype(int)):
            planes = corridor[seg]
            if len(planes) == 0:
                continue
            n, c = planes[:, :3], planes[:, 3]
            rows.append((n[:, :, None] * g0[j][None, None, :]).reshape(len(planes), nz))
            bounds.append(c - n @ c0[j])
        if not rows:
            return np.zeros((0, nz)), np.zeros(0)
        return np.vstack(rows), np.concatenate(bounds)

    def _geometric_violations(self, traj: Trajectory) -> np.ndarray:
        """(M, 2) samples (segment, τ) where a geometric constraint is broken (its exact
        worst point; every segment's midpoints between samples when it gives no time)."""
        out = []
        for c in self.geometric:
            if getattr(c, "box", False):
                continue  # no corridor planes: the caller's check rejects the result
            amount, t = c.excess(traj)
            if amount <= GEOMETRY_TOL_M:
                continue
            if np.isfinite(t):
                seg = int(
                    np.clip(
                        np.searchsorted(traj.knot_times, t, "right") - 1, 0, traj.n_segments - 1
                    )
                )
                tau = float(np.clip((t - traj.knot_times[seg]) / traj.segment_times[seg], 0, 1))
                out.append((seg, tau))
            else:
                n = 2 * self.corridor_samples
                out += [(s, k / n) for s in range(traj.n_segments) for k in range(1, n, 2)]
        return np.array(out, float).reshape(-1, 2)

    # ------------------------------------------------------------------ helpers

    def _uniform(self, n_segments: int) -> np.ndarray:
        """(M, 3) uniform samples (segment, τ, order) for both orders."""
        n = self.samples_per_segment
        if n == 0:
            return np.zeros((0, 3))
        seg = np.repeat(np.arange(n_segments), n)
        tau = np.tile(np.arange(n) / n, n_segments)
        one = np.column_stack([seg, tau])
        return np.vstack([np.column_stack([one, np.full(one.shape[0], o)]) for o in (1, 2)])

    @staticmethod
    def _peaks(traj: Trajectory) -> np.ndarray:
        """(2S, 3) samples at every segment's exact speed and acceleration maximum."""
        out = []
        for order in (1, 2):
            _, t = (traj.speed_peaks if order == 1 else traj.accel_peaks)()
            seg = np.arange(traj.n_segments)
            tau = np.clip((t - traj.knot_times[:-1]) / traj.segment_times, 0.0, 1.0)
            out.append(np.column_stack([seg, tau, np.full(seg.size, order)]))
        return np.vstack(out)

    def _sample_rows(self, st, samples, times, scaling, d, linv, y_fixed):
        """Whitened rows ``G`` (M, n_free) and constants ``c`` (M, 3) with
        ``p^(order)(sample) / limit = G z_axis + c_axis`` (order 0: the position, m)."""
        seg = samples[:, 0].astype(int)
        tau = samples[:, 1]
        order = samples[:, 2].astype(int)
        coef = np.empty((samples.shape[0], 2 * st.k))
        for o in (0, 1, 2):  # 0: positions (corridor rows), in metres
            sel = order == o
            if sel.any():
                rows = self.basis.rows(o, tau[sel], cache=False) @ self.a_inv
                lim = 1.0 if o == 0 else self.limits_pair[o - 1]
                coef[sel] = rows * scaling[seg[sel]] / (times[seg[sel]] ** o * lim)[:, None]
        perm = st.position[st.segment_vars[seg]]  # (M, 2k) permuted index of each local var
        nf = st.n_free
        free = np.zeros((samples.shape[0], nf))
        fixed = np.zeros((samples.shape[0], st.n_vars - nf))
        r = np.repeat(np.arange(samples.shape[0]), perm.shape[1])
        p = perm.ravel()
        cf = coef.ravel()
        isf = p < nf
        np.add.at(free, (r[isf], p[isf]), cf[isf])
        np.add.at(fixed, (r[~isf], p[~isf] - nf), cf[~isf])
        gmat = (free * d[None, :]) @ linv.T
        return gmat, fixed @ y_fixed

    @staticmethod
    def _violations(traj: Trajectory, floors) -> np.ndarray:
        """(M, 3) samples (segment, τ, order) at each segment's exact maximum above a limit."""
        out = []
        for order, floor in ((1, floors[0]), (2, floors[1])):
            dc = derivative_coeffs(traj.coeffs, order)
            sq = poly_dot(dc, dc) / (traj.segment_times ** (2 * order))[:, None]
            val, tau, exact = rows_max(sq, floor=floor)
            bad = np.nonzero(exact & (val > floor))[0]
            out += [(s, tau[s], order) for s in bad]
        return np.array(out, dtype=float).reshape(-1, 3)


def _merge(samples: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, bool]:
    """Append ``extra`` samples (segment, τ, order) to ``samples``, skipping any within
    :data:`SAMPLE_MERGE_TOL` of one already there; ``stalled`` if any was skipped."""
    out, stalled = [samples], False
    for row in extra:
        have = np.concatenate(out)
        same = (have[:, 0] == row[0]) & (have[:, 2] == row[2])
        if np.any(np.abs(have[same, 1] - row[1]) < SAMPLE_MERGE_TOL):
            stalled = True
            continue
        out.append(row[None, :])
    return np.concatenate(out), stalled


def _merge_positions(pos: np.ndarray, extra: np.ndarray) -> tuple[np.ndarray, bool]:
    """Append corridor samples (segment, τ), skipping near-duplicates (then ``stalled``)."""
    out, stalled = [pos], False
    for row in extra:
        have = np.concatenate(out)
        same = have[:, 0] == row[0]
        if np.any(np.abs(have[same, 1] - row[1]) < SAMPLE_MERGE_TOL):
            stalled = True
            continue
        out.append(row[None, :])
    return np.concatenate(out), stalled
