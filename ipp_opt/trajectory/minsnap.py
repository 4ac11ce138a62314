"""Minimum-derivative (default: minimum-snap) polynomial trajectories through waypoints.

Two generators solve the same problem (see :mod:`ipp_opt.trajectory.problem`):

* :class:`ClosedFormMinSnap` — unconstrained, Richter et al. (2013): the fixed knot
  derivatives are eliminated and the free ones solve one SPD linear system (all three
  axes at once). It is the exact optimum of the QP; the planner's inner loop.
* :class:`QPMinSnap` (in :mod:`ipp_opt.trajectory.qp`, re-exported here) — the same
  cost and equalities as a sparse OSQP QP plus speed and acceleration limits.
"""

from __future__ import annotations

import time

import numpy as np

from ipp_opt.trajectory.polynomial import Trajectory
from ipp_opt.trajectory.problem import (
    BoundaryState,
    Solution,
    Structure,
    endpoint_matrix_inverse,
    hermite_hessian,
    validate_derivative,
    validate_inputs,
)
from ipp_opt.trajectory.qp import QPMinSnap

__all__ = ["DENSE_MAX_SEGMENTS", "BoundaryState", "ClosedFormMinSnap", "QPMinSnap", "Solution"]

DENSE_MAX_SEGMENTS = 64
"""Up to this many segments the reduced system is solved dense (LAPACK; the planner's
inner loop, ≈7 segments); above it, sparse (the system is banded, bandwidth ≈ C, so
memory and time grow linearly: 10,000 waypoints take ≈0.1 s instead of an 18 GiB matrix)."""


class ClosedFormMinSnap:
    """Closed-form minimum-derivative trajectory (Richter et al. 2013).

    Parameters
    ----------
    derivative : int
        Derivative whose squared norm is integrated: 2 acceleration, 3 jerk,
        4 snap (default).
    n_coeffs : int
        Coefficients per segment, even (default 10, degree 9); at least
        ``2 (max(derivative - 1, 2) + 1)``.
    end : {"rest", "free"}
        ``"rest"``: velocity, acceleration (and jerk for snap) zero at the last
        waypoint; ``"free"``: only the final position is fixed.

    Notes
    -----
    Per-segment-count index tables are cached on the instance (``dict`` keyed by the
    segment count), so repeated solves with the same count only assemble and solve a
    ``(n_free × n_free)`` system. With the defaults and 7 segments that is 26 × 26.
    """

    def __init__(self, derivative: int = 4, n_coeffs: int = 10, end: str = "rest") -> None:
        self.derivative, self.n_coeffs, self.end = validate_derivative(derivative, n_coeffs, end)
        self._a_inv = endpoint_matrix_inverse(self.n_coeffs)
        self._hess = hermite_hessian(self.n_coeffs, self.derivative)
        self._structures: dict[int, Structure] = {}

    def __repr__(self) -> str:
        return (
            f"ClosedFormMinSnap(derivative={self.derivative}, n_coeffs={self.n_coeffs}, "
            f"end={self.end!r})"
        )

    @property
    def ends_at_rest(self) -> bool:
        """Whether trajectories stop at the last waypoint (``end == "rest"``)."""
        return self.end == "rest"

    @property
    def time_homogeneous(self) -> bool:
        """From rest, the optimum for ``λ T`` is ``p(t / λ)``: an unconstrained
        minimum-derivative problem scales exactly."""
        return True

    def constrained(self, limits, geometric=()):
        """The OSQP QP with the same cost and structure, enforcing ``limits`` and the
        ``geometric`` constraints (convex corridors)."""
        from ipp_opt.trajectory.qp import QPMinSnap

        return QPMinSnap(
            limits,
            derivative=self.derivative,
            n_coeffs=self.n_coeffs,
            end=self.end,
            geometric=geometric,
        )

    def _structure(self, n_segments: int) -> Structure:
        st = self._structures.get(n_segments)
        if st is None:
            st = Structure(n_segments, self.derivative, self.n_coeffs, self.end)
            self._structures[n_segments] = st
        return st

    def segment_hessians(self, st: Structure, times: np.ndarray, scaling: np.ndarray):
        """(S, 2k, 2k) cost Hessians of each segment in scaled knot variables."""
        w = times ** (1 - 2 * self.derivative)
        return w[:, None, None] * scaling[:, :, None] * self._hess[None] * scaling[:, None, :]

    def solve(self, waypoints, segment_times, start: BoundaryState | None = None) -> Solution:
        """Minimum-derivative trajectory through ``waypoints``.

        Parameters
        ----------
        waypoints : (N, 3) array, m
            ``N >= 2`` finite points, field frame. Consecutive duplicates are allowed
            here (the segment then loops back), but not by the time allocators.
        segment_times : (N - 1,) array, s
            Positive durations.
        start : BoundaryState, optional
            Start state; ``start.position`` must equal ``waypoints[0]``. Default: at
            rest at ``waypoints[0]``.

        Returns
        -------
        Solution
            ``status="solved"``; ``cost`` is ``Σ ∫ |p^(r)|² dt``.
        """
        t_start = time.perf_counter()
        w, times, start = validate_inputs(waypoints, segment_times, start)
        st = self._structure(times.size)
        h = st.knot_scales(times)
        scaling = st.segment_scaling(times, h)
        hess = self.segment_hessians(st, times, scaling)
        n, nf = st.n_vars, st.n_free
        y_fixed = st.fixed_values(w, start, h)
        y = np.empty((n, 3))
        y[nf:] = y_fixed
        if times.size <= DENSE_MAX_SEGMENTS:
            big = np.bincount(st.flat_perm, weights=hess.ravel(), minlength=n * n).reshape(n, n)
            if nf:
                kpp = big[:nf, :nf]
                rhs = -(big[:nf, nf:] @ y_fixed)
                d = 1.0 / np.sqrt(np.diag(kpp))  # Jacobi scaling: SPD system, any time ratios
                y[:nf] = d[:, None] * np.linalg.solve(
                    kpp * d[:, None] * d[None, :], rhs * d[:, None]
                )
            cost = float(np.vdot(y, big @ y))  # yᵀ K y summed over the axes (einsum: 10× slower)
        else:
            cost = self._solve_sparse(st, hess, y)
        coeffs = st.coefficients(y[st.position], scaling, self._a_inv)
        traj = Trajectory(coeffs, times)
        ms = (time.perf_counter() - t_start) * 1e3
        return Solution(traj, max(cost, 0.0), "solved", ms)

    @staticmethod
    def _solve_sparse(st: Structure, hess: np.ndarray, y: np.ndarray) -> float:
        """Solve the reduced system for the free rows of ``y`` ((n_vars, 3), permuted
        order, fixed rows set) with sparse matrices; returns the cost ``yᵀ K y``.

        Free variables keep their natural (knot) order, so the reduced matrix is banded
        and SuperLU's fill stays linear in the segment count.
        """
        from scipy.sparse import csr_matrix
        from scipy.sparse.linalg import spsolve

        n, nf = st.n_vars, st.n_free
        rows, cols = np.divmod(st.flat_perm, n)
        big = csr_matrix((hess.ravel(), (rows, cols)), shape=(n, n))  # sums duplicates
        if nf:
            kpp = big[:nf, :nf]
            rhs = -(big[:nf, nf:] @ y[nf:])
            d = 1.0 / np.sqrt(kpp.diagonal())  # Jacobi scaling, as in the dense solve
            scaled = kpp.multiply(d[:, None]).multiply(d[None, :]).tocsc()
            y[:nf] = d[:, None] * spsolve(scaled, rhs * d[:, None], permc_spec="NATURAL")
        return float(np.sum(y * (big @ y)))
