"""Segment timing as an NLP: all segment times of a minimum-snap trajectory chosen to
minimise its duration under Euclidean speed and acceleration limits.

Formulation (one symbolic CasADi model of the polynomial, :class:`MinSnapModel`):

    minimise over u   Σ_s T0_s u_s / Σ_s T0_s          T_s = T0_s u_s (T0: the uniform baseline)
    subject to        |p_s'(τ_j)|² / (v_max T_s)²   <= 1     (speed, at sample τ_j)
                      |p_s''(τ_j)|² / (a_max T_s²)² <= 1     (acceleration, at sample τ_j)
                      u_min <= u_s <= u_max

where ``p_s`` is the closed-form minimum-snap polynomial for the times ``T``
(:mod:`ipp_opt.trajectory.problem`): its reduced system ``K_PP(T) y_P = −K_PF(T) y_F(T)``
is assembled and solved *symbolically* in ``T`` (banded Cholesky, sparsity exploited),
so the coefficients, and every constraint, are exact rational functions of ``u`` with
exact CasADi derivatives. The polynomial ``Σ_k c_k τ^k`` is symbolic in ``τ`` too and its
τ-derivatives come from ``casadi.jacobian``. IPOPT (MUMPS) solves the NLP.

The NLP's times are then re-solved by the generator, checked exactly
(:func:`~ipp_opt.trajectory.feasibility.check_dynamics`: maxima from polynomial roots)
and uniformly scaled to the limits (:func:`~ipp_opt.trajectory.timing.scale_to_limits`,
exact in one step from rest), so the result never exceeds the limits between samples
either. It is never slower than the uniform scaling it starts from (velocity-ramp times
+ :func:`scale_to_limits`): otherwise that is returned, with the reason in ``status``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ipp_opt._ipopt import ipopt_options
from ipp_opt.trajectory.feasibility import TrajectoryInfeasible, check_dynamics
from ipp_opt.trajectory.limits import limit_values
from ipp_opt.trajectory.problem import (
    BoundaryState,
    Solution,
    Structure,
    endpoint_matrix_inverse,
    hermite_hessian,
    validate_derivative,
    validate_inputs,
    validate_waypoints,
)
from ipp_opt.trajectory.timing import scale_to_limits, velocity_ramp_times

__all__ = [
    "IMPROVEMENT_TOL",
    "AllocationResult",
    "MinSnapModel",
    "TimeAllocator",
]

IMPROVEMENT_TOL = 1e-9
"""The NLP's result replaces the baseline only if it is shorter by more than this
fraction (below it the two are the same up to round-off of the final scaling)."""

_STATUSES = ("nlp", "nlp-not-converged", "baseline-nlp-failed", "baseline-not-faster")

MODEL_CACHE_SIZE = 32
"""Compiled NLPs (:class:`MinSnapModel` and its IPOPT solver) kept per thread, least
recently used dropped first.  A model depends only on its structure and the solver's
settings (limits, waypoints and start are NLP parameters), so every allocator of a
process shares them: a sweep worker builds each segment count once, not once per
mission (a 20-segment model takes seconds to build, more than its solves in a mission
around no-fly zones)."""

_COMPILED = threading.local()  # .models: OrderedDict key -> (MinSnapModel, solver)


@dataclass(frozen=True, eq=False)
class AllocationResult:
    """Result of :meth:`TimeAllocator.allocate`.

    Attributes
    ----------
    solution : Solution
        The returned minimum-snap solution; its trajectory passes
        :func:`~ipp_opt.trajectory.feasibility.check_dynamics`.
    times : (S,) array, s
        Its segment times.
    status : str
        ``"nlp"`` (IPOPT converged; its times, exactly scaled, are returned),
        ``"nlp-not-converged"`` (IPOPT stopped early, but its iterate, exactly scaled,
        is faster than the baseline and is returned), ``"baseline-nlp-failed"`` (IPOPT
        failed or its times could not be scaled to the limits: the baseline is returned),
        ``"baseline-not-faster"`` (the NLP's result was not shorter: baseline returned).
    ipopt_status : str
        IPOPT's ``return_status`` (or the exception's message when it raised).
    iterations : int
        IPOPT iterations.
    solve_ms : float
        Wall time of the whole call (baseline, NLP, exact check and scaling), ms.
    nlp_ms : float
        Wall time of the IPOPT solve alone, ms.
    baseline_duration : float
        Duration of the uniform scaling (velocity-ramp times + ``scale_to_limits``), s.
    final_scale : float
        Uniform factor applied to the NLP's times by the exact final scaling (1 + the
        excess between samples; NaN when the NLP was not used).
    """

    solution: Solution
    times: np.ndarray
    status: str
    ipopt_status: str
    iterations: int
    solve_ms: float
    nlp_ms: float
    baseline_duration: float
    final_scale: float

    @property
    def duration(self) -> float:
        """Duration of the returned trajectory, s."""
        return float(self.solution.trajectory.duration)

    @property
    def used_nlp(self) -> bool:
        """Whether the returned times come from the NLP."""
        return self.status in ("nlp", "nlp-not-converged")


def _banded_cholesky_solve(a, b, nonzero=None):
    """Symbolic ``a⁻¹ b`` for a symmetric positive definite SX ``a`` ((n, n)) and
    ``b`` ((n, 3)) by Cholesky without pivoting, skipping structural zeros.

    ``nonzero``: (n, n) bool, where ``a`` may be non-zero (every other entry must be
    exactly zero); default ``a``'s sparsity (an ``SX.zeros`` matrix is dense, so pass
    the pattern it was assembled with).

    The free knot variables are in knot order, so ``a`` is banded and the factor stays
    in the band: a few thousand operations instead of a dense symbolic QR's ≈10×
    more (CasADi's ``solve`` on SX), which is what the exact Hessian costs scale with.
    The loops visit the envelope only (row ``i`` of the factor is zero left of row
    ``i``'s first non-zero in ``a``, ``first[i]``), so building costs ``O(n b²)`` in
    Python rather than ``O(n³)``; the factor's expressions are the same, term for term.
    """
    import casadi as ca

    n = a.shape[0]
    if nonzero is None:
        nz = np.zeros((n, n), dtype=bool)
        rows, cols = a.sparsity().get_triplet()
        nz[rows, cols] = True
    else:
        nz = np.asarray(nonzero, dtype=bool)
    first = [int(np.argmax(nz[i, : i + 1])) if nz[i, : i + 1].any() else i for i in range(n)]
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        acc = a[j, j]
        for k in range(first[j], j):
            if lower[j][k] is not None:
                acc = acc - lower[j][k] ** 2
        piv = ca.sqrt(acc)
        lower[j][j] = piv
        for i in range(j + 1, n):
            if first[i] > j:  # left of row i's envelope: zero
                continue
            terms = [
                lower[i][k] * lower[j][k]
                for k in range(max(first[i], first[j]), j)
                if lower[i][k] is not None and lower[j][k] is not None
            ]
            if not nz[i, j] and not terms:
                continue
            acc = a[i, j] if nz[i, j] else 0
            for t in terms:
                acc = acc - t
            lower[i][j] = acc / piv
    z = [None] * n  # forward: L z = b
    for i in range(n):
        acc = b[i, :]
        for k in range(first[i], i):
            if lower[i][k] is not None:
                acc = acc - lower[i][k] * z[k]
        z[i] = acc / lower[i][i]
    x = [None] * n  # backward: Lᵀ x = z
    for i in reversed(range(n)):
        acc = z[i]
        for k in range(i + 1, n):
            if lower[k][i] is not None:
                acc = acc - lower[k][i] * x[k]
        x[i] = acc / lower[i][i]
    return ca.vertcat(*x)


def _unpack(p, s_count: int, m: int):
    """The symbolic parameter vector's parts: reference times ``T0`` (S,), waypoints
    (S+1, 3), start derivatives 1..m (m, 3), ``v_max``, ``a_max``."""
    import casadi as ca

    t0 = p[:s_count]
    wp = ca.reshape(p[s_count : s_count + (s_count + 1) * 3], 3, s_count + 1).T
    off = s_count + (s_count + 1) * 3
    st_d = ca.reshape(p[off : off + m * 3], 3, m).T  # start derivatives 1..m
    return t0, wp, st_d, p[off + m * 3], p[off + m * 3 + 1]


def _fixed_values(st: Structure, wp, st_d, h):
    """Fixed scaled knot values, permuted order (as Structure.fixed_values), (n_fixed, 3)."""
    import casadi as ca

    fixed_rows = []
    for knot, order in zip(st.fixed_knot, st.fixed_order, strict=True):
        if order == 0:
            fixed_rows.append(wp[int(knot), :])
        elif knot == 0:
            fixed_rows.append(st_d[int(order) - 1, :] * h[0] ** int(order))
        else:
            fixed_rows.append(ca.SX.zeros(1, 3))
    return ca.vertcat(*fixed_rows)


def _reduced_hessian(st: Structure, times, h, hess: np.ndarray, r: int):
    """The cost matrix over all (permuted) knot values, assembled from the segment
    Hessians, each segment's derivative scales, and where the matrix is non-zero
    ((n, n) bool; elsewhere its entries are exact zeros)."""
    import casadi as ca

    k = st.k
    n = st.n_vars
    big = ca.SX.zeros(n, n)
    nonzero = np.zeros((n, n), dtype=bool)
    scales = []
    for s in range(st.n_segments):
        perm = st.position[st.segment_vars[s]]  # (2k,) permuted indices
        scale = ca.vertcat(
            *[(times[s] / h[s + li // k]) ** int(st.orders[li]) for li in range(2 * k)]
        )
        scales.append(scale)
        weight = times[s] ** (1 - 2 * r)
        for a_i, i in enumerate(perm):
            for b_i, j in enumerate(perm):
                if hess[a_i, b_i] != 0.0:
                    big[int(i), int(j)] += weight * scale[a_i] * hess[a_i, b_i] * scale[b_i]
                    nonzero[int(i), int(j)] = True
    return big, scales, nonzero


def _knot_values(st: Structure, big, y_fixed, nonzero):
    """All knot values (permuted order): the reduced system ``K_PP y_P = -K_PF y_F``
    solved for the free ones, then the fixed ones.  ``nonzero``: ``big``'s pattern."""
    import casadi as ca

    nf = st.n_free
    if not nf:
        return y_fixed
    kpp, kpf = big[:nf, :nf], big[:nf, nf:]
    y_free = _banded_cholesky_solve(kpp, -ca.mtimes(kpf, y_fixed), nonzero[:nf, :nf])
    return ca.vertcat(y_free, y_fixed)


def _segment_polynomials(st: Structure, y_perm, scales, times, a_inv, rows1, rows2):
    """The stacked segment coefficients (S·C, 3) and the velocity and acceleration at
    the sample taus (S·M, 3) each."""
    import casadi as ca

    coeffs, vel, acc = [], [], []
    for s in range(st.n_segments):
        perm = st.position[st.segment_vars[s]]
        d_s = ca.vertcat(*[y_perm[int(i), :] for i in perm]) * ca.repmat(scales[s], 1, 3)
        c_s = ca.mtimes(ca.DM(a_inv), d_s)  # (C, 3), metres
        coeffs.append(c_s)
        vel.append(ca.mtimes(ca.DM(rows1), c_s) / times[s])
        acc.append(ca.mtimes(ca.DM(rows2), c_s) / times[s] ** 2)
    return ca.vertcat(*coeffs), ca.vertcat(*vel), ca.vertcat(*acc)


class MinSnapModel:
    """Symbolic (CasADi SX) model of the closed-form minimum-derivative trajectory.

    Built once per (segment count, derivative, coefficient count, end, samples) and
    cached by :func:`compiled_model`. Symbols: ``u`` ((S,) factors on the reference
    times, ``T = T0 · u``) and the parameter vector ``p = [T0 (S), waypoints
    ((S+1)·3, row-major), start derivatives 1..m (m·3, row-major), v_max, a_max]``.

    Attributes (``casadi.Function`` of ``(u, p)`` unless noted)
    ----------
    coefficients
        ``(S·C, 3)`` segment coefficients, metres (segment ``s`` in rows
        ``s·C .. s·C + C − 1``), as :class:`~ipp_opt.trajectory.polynomial.Trajectory`.
    samples
        Velocity and acceleration at the sample times, ``(S·M, 3)`` each, m/s and m/s²
        (``M = samples_per_segment``, ``τ_j = j / M``, ``j = 1 .. M``).
    basis
        ``casadi.Function`` of ``(c (C,), τ)`` → ``[p, p', p'', p''']``: the one symbolic
        polynomial whose ``jacobian`` in ``τ`` gives every derivative used here.
    """

    def __init__(
        self, n_segments: int, derivative: int, n_coeffs: int, end: str, samples_per_segment: int
    ) -> None:
        import casadi as ca

        r, n_c, end = validate_derivative(derivative, n_coeffs, end)
        s_count, n_smp = int(n_segments), int(samples_per_segment)
        st = Structure(s_count, r, n_c, end)
        m = st.m
        self.structure, self.n_segments, self.samples_per_segment = st, s_count, n_smp
        self.n_p = s_count + (s_count + 1) * 3 + m * 3 + 2
        self.taus = np.arange(1, n_smp + 1) / n_smp
        a_inv = endpoint_matrix_inverse(n_c)
        hess = hermite_hessian(n_c, r)
        rows1, rows2 = self._basis_rows(n_c)

        u, p = ca.SX.sym("u", s_count), ca.SX.sym("p", self.n_p)
        t0, wp, st_d, vmax, amax = _unpack(p, s_count, m)
        times = t0 * u
        h = [times[0]] + [0.5 * (times[j - 1] + times[j]) for j in range(1, s_count)]
        h.append(times[s_count - 1])
        y_fixed = _fixed_values(st, wp, st_d, h)
        big, scales, nonzero = _reduced_hessian(st, times, h, hess, r)
        y_perm = _knot_values(st, big, y_fixed, nonzero)
        coeffs, vel, acc = _segment_polynomials(st, y_perm, scales, times, a_inv, rows1, rows2)
        self.coefficients = ca.Function("coefficients", [u, p], [coeffs])
        self.samples = ca.Function("samples", [u, p], [vel, acc])
        speed = ca.sum2(vel**2) / vmax**2
        accel = ca.sum2(acc**2) / amax**2
        self.n_ineq = 2 * s_count * n_smp
        self._nlp = {
            "x": u,
            "p": p,
            "f": ca.dot(t0, u) / ca.sum1(t0),
            "g": ca.vertcat(speed, accel),
        }

    def _basis_rows(self, n_c: int) -> tuple[np.ndarray, np.ndarray]:
        """Set :attr:`basis` (the one symbolic polynomial, derivatives by jacobian in
        τ) and return the rows of p' and p'' at the sample taus, (M, C) each."""
        import casadi as ca

        c_sym, tau = ca.SX.sym("c", n_c), ca.SX.sym("tau")
        derivs = [sum(c_sym[i] * tau**i for i in range(n_c))]
        for _ in range(3):
            derivs.append(ca.jacobian(derivs[-1], tau))
        self.basis = ca.Function("basis", [c_sym, tau], derivs)
        # rows of p' and p'' at the sample taus: jacobian of the symbolic derivative in c
        row_fn = ca.Function(
            "rows", [tau], [ca.jacobian(derivs[1], c_sym), ca.jacobian(derivs[2], c_sym)]
        )
        rows1 = np.vstack([np.array(row_fn(t)[0]) for t in self.taus])  # (M, C)
        rows2 = np.vstack([np.array(row_fn(t)[1]) for t in self.taus])
        return rows1, rows2

    def parameters(self, t0, waypoints, start: BoundaryState, limits) -> np.ndarray:
        """The parameter vector ``p`` ((n_p,)) for baseline times ``t0`` ((S,), s),
        ``waypoints`` ((S+1, 3), m), a start state and limits."""
        vmax, amax = limit_values(limits)
        st_d = np.array([start.derivative(i) for i in range(1, self.structure.m + 1)])
        return np.concatenate(
            [
                np.asarray(t0, float),
                np.asarray(waypoints, float).ravel(),
                st_d.ravel(),
                [vmax, amax],
            ]
        )

    def solver(self, options: dict):
        """``casadi.nlpsol`` (IPOPT, MUMPS) of this model's NLP."""
        import casadi as ca

        return ca.nlpsol("time_allocation", "ipopt", self._nlp, options)


class TimeAllocator:
    """Near time-optimal segment times of a minimum-snap trajectory, by IPOPT.

    Parameters
    ----------
    limits : object with ``max_speed`` (m/s) and ``max_accel`` (m/s²)
    samples_per_segment : int
        Uniform τ samples per segment where the NLP imposes the limits (default 10);
        the exact final scaling absorbs what happens between them (≈0.5 % of the
        duration at 10; 16 gains ≈0.5 % for ≈1.5× the solve time).
    min_factor, max_factor : float
        Bounds on each segment time relative to the baseline's (default 0.05 and 20).
    max_iter : int
        IPOPT's iteration limit (default 100).
    tol : float
        IPOPT's convergence tolerance (default 1e-6).
    magic_factor : float
        κ of the baseline's :func:`~ipp_opt.trajectory.timing.velocity_ramp_times`.
    exact_hessian : bool
        IPOPT with CasADi's exact Hessian of the Lagrangian (fewer iterations, each
        ≈3× dearer) instead of L-BFGS (default: faster overall, same optimum).

    Notes
    -----
    One NLP solver is built per (segment count, generator settings, solver settings)
    and shared by every allocator of the thread (:func:`compiled_model`; ≈0.1 s at 7
    segments, seconds at 20, the first time; limits, waypoints and start state are NLP
    parameters). Moving starts (non-zero velocity, acceleration, jerk) are part of the
    model; only the final scaling then needs re-solves instead of one exact step.
    """

    def __init__(
        self,
        limits,
        samples_per_segment: int = 10,
        min_factor: float = 0.05,
        max_factor: float = 20.0,
        max_iter: int = 100,
        tol: float = 1e-6,
        magic_factor: float = 6.5,
        exact_hessian: bool = False,
    ) -> None:
        self.max_speed, self.max_accel = limit_values(limits)
        self.limits = limits
        for name, val, low in (
            ("samples_per_segment", samples_per_segment, 2),
            ("max_iter", max_iter, 1),
        ):
            if not isinstance(val, (int, np.integer)) or isinstance(val, bool) or val < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {val!r}")
        self.samples_per_segment, self.max_iter = int(samples_per_segment), int(max_iter)
        self.min_factor, self.max_factor = float(min_factor), float(max_factor)
        if not (0 < self.min_factor < 1 < self.max_factor < math.inf):
            raise ValueError(
                f"min_factor and max_factor must satisfy 0 < min_factor < 1 < max_factor "
                f"< inf, got {min_factor!r}, {max_factor!r}"
            )
        self.tol = float(tol)
        if not (0 < self.tol < 1):
            raise ValueError(f"tol must be in (0, 1), got {tol!r}")
        self.magic_factor = float(magic_factor)
        if not isinstance(exact_hessian, bool):
            raise ValueError(f"exact_hessian must be a bool, got {exact_hessian!r}")
        self.exact_hessian = exact_hessian

    def __repr__(self) -> str:
        return (
            f"TimeAllocator(max_speed={self.max_speed}, max_accel={self.max_accel}, "
            f"samples_per_segment={self.samples_per_segment})"
        )

    def model(self, generator, n_segments: int) -> MinSnapModel:
        """The cached symbolic model for ``generator``'s settings and ``n_segments``."""
        return self._entry(generator, n_segments)[0]

    def _entry(self, generator, n_segments: int):
        try:
            settings = (generator.derivative, generator.n_coeffs, generator.end)
        except AttributeError:
            raise ValueError(
                "generator must be a minimum-derivative generator with derivative, n_coeffs "
                f"and end (e.g. ClosedFormMinSnap), got {type(generator).__name__}"
            ) from None
        hessian = "exact" if self.exact_hessian else "limited-memory"
        key = (
            int(n_segments),
            *settings,
            self.samples_per_segment,
            self.max_iter,
            self.tol,
            hessian,
        )
        return compiled_model(key)

    def allocate(self, generator, waypoints, start: BoundaryState | None = None):
        """Segment times minimising the duration of ``generator``'s trajectory.

        Parameters
        ----------
        generator : ClosedFormMinSnap (or any generator of the same unconstrained
            minimum-derivative problem with ``derivative``, ``n_coeffs``, ``end`` and
            ``solve(waypoints, segment_times, start)``)
        waypoints : (N, 3) array, m
            ``N >= 2`` finite points, consecutive ones distinct.
        start : BoundaryState, optional
            Default: at rest at ``waypoints[0]``. Its speed and acceleration must be
            within the limits.

        Returns
        -------
        AllocationResult
            Its trajectory passes ``check_dynamics`` and is never slower than the
            baseline (``baseline_duration``).

        Raises
        ------
        TrajectoryInfeasible
            The baseline itself cannot meet the limits (e.g. the start state exceeds
            them); then there is nothing safe to return.
        """
        t_call = time.perf_counter()
        w = validate_waypoints(waypoints)
        w, _, start = validate_inputs(w, np.ones(w.shape[0] - 1), start)
        mdl, solver = self._entry(generator, w.shape[0] - 1)
        ramp = velocity_ramp_times(w, self.limits, self.magic_factor)
        base = scale_to_limits(generator, w, ramp, self.limits, start)
        t0 = base.trajectory.segment_times
        baseline_duration = float(base.trajectory.duration)
        ipopt_status, iterations, success, u, nlp_ms = _run_nlp(
            solver, mdl, t0, w, start, self.limits, (self.min_factor, self.max_factor)
        )

        def result(sol, status, scale):
            ms = (time.perf_counter() - t_call) * 1e3
            return AllocationResult(
                sol,
                sol.trajectory.segment_times.copy(),
                status,
                ipopt_status,
                iterations,
                ms,
                nlp_ms,
                baseline_duration,
                scale,
            )

        if u is None or not np.all(np.isfinite(u)) or np.any(u <= 0):
            return result(base, "baseline-nlp-failed", math.nan)
        times = t0 * u
        try:
            # exact maxima (polynomial roots) between the samples, then one uniform scale
            sol = scale_to_limits(generator, w, times, self.limits, start)
        except TrajectoryInfeasible:
            return result(base, "baseline-nlp-failed", math.nan)
        if not check_dynamics(sol.trajectory, self.limits).ok:  # scale_to_limits guarantees it
            return result(base, "baseline-nlp-failed", math.nan)
        scale = float(sol.trajectory.duration / times.sum())
        if sol.trajectory.duration >= baseline_duration * (1 - IMPROVEMENT_TOL):
            return result(base, "baseline-not-faster", scale)
        return result(sol, "nlp" if success else "nlp-not-converged", scale)


def compiled_model(key: tuple) -> tuple[MinSnapModel, object]:
    """``(MinSnapModel, IPOPT solver)`` for ``key = (n_segments, derivative, n_coeffs,
    end, samples_per_segment, max_iter, tol, hessian)``, built on first use and kept in
    this thread's cache (:data:`MODEL_CACHE_SIZE` entries, least recently used dropped).

    Per thread, because a CasADi solver is not shared between threads here.  A solver
    keeps nothing between calls that changes a result (each IPOPT solve starts from its
    own ``x0``, its L-BFGS memory empty), so a cached one answers as a new one would.
    """
    models = getattr(_COMPILED, "models", None)
    if models is None:
        models = _COMPILED.models = OrderedDict()
    hit = models.get(key)
    if hit is not None:
        models.move_to_end(key)
        return hit
    n_segments, derivative, n_coeffs, end, samples, max_iter, tol, hessian = key
    mdl = MinSnapModel(n_segments, derivative, n_coeffs, end, samples)
    hit = (mdl, mdl.solver(ipopt_options(max_iter, tol, hessian, error_on_fail=False)))
    models[key] = hit
    while len(models) > MODEL_CACHE_SIZE:
        models.popitem(last=False)
    return hit


def _run_nlp(solver, mdl: MinSnapModel, t0, w, start, limits, bounds):
    """IPOPT on the factors ``u`` of the baseline times ``t0`` (each in ``bounds``):
    ``(IPOPT's status, iterations, success, u or None, wall ms)``."""
    t_nlp = time.perf_counter()
    try:
        out = solver(
            x0=np.ones(t0.size),
            p=mdl.parameters(t0, w, start, limits),
            lbx=np.full(t0.size, bounds[0]),
            ubx=np.full(t0.size, bounds[1]),
            lbg=np.full(mdl.n_ineq, -np.inf),
            ubg=np.ones(mdl.n_ineq),
        )
        stats = solver.stats()
        ipopt_status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", 0))
        success = bool(stats.get("success", False))
        u = np.array(out["x"]).ravel()[: t0.size]
    except RuntimeError as exc:  # CasADi raises on evaluation errors
        ipopt_status, iterations, success, u = f"error: {exc}", 0, False, None
    return ipopt_status, iterations, success, u, (time.perf_counter() - t_nlp) * 1e3
