"""The minimum-derivative problem shared by the closed-form and the OSQP generators.

Problem (per axis; the three axes share only the speed/acceleration limits):

    minimise   Σ_s ∫_0^{T_s} |p_s^(r)(t)|² dt            r = ``derivative`` (2, 3 or 4)
    subject to p_s(0) = w_s, p_s(T_s) = w_{s+1}              (waypoints)
               p_s^(i)(T_s) = p_{s+1}^(i)(0), i < C/2        (continuity, interior knots)
               p_0^(i)(0) = start derivative i, 1 <= i <= m  (start state)
               p_S^(i)(T_S) = 0, 1 <= i <= m                 (only for ``end="rest"``)

with ``C`` coefficients per segment (``C`` even, degree ``C - 1``) and
``m = max(r - 1, 2)`` boundary derivatives (velocity, acceleration and, for snap,
jerk). The unknowns are parametrised as in Richter et al. (2013): the physical
derivatives ``0 .. C/2 - 1`` at every knot. A degree ``C - 1`` polynomial is fixed
uniquely by ``C/2`` derivatives at each end, so each segment's coefficients are a
linear image ``c_s = A⁻¹ diag(T_s^i) d_s`` of its two knots' derivatives, and
continuity of derivatives ``0 .. C/2 - 1`` holds by construction. That is the
continuity the degree allows: the map is square and invertible only for exactly
``C/2`` shared derivatives per knot (fewer makes it non-square and a pseudo-inverse
"solution" is not the optimum; more over-determines the segments).

Knot derivatives are stored scaled, ``ỹ_{j,i} = D_{j,i} h_j^i`` with a knot time
scale ``h_j`` (mean of the adjacent segment times), which keeps the matrices well
conditioned for any segment durations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ipp_opt.trajectory.polynomial import Trajectory
from ipp_opt.trajectory.polyops import falling_factorial

__all__ = ["START_POSITION_TOL", "BoundaryState", "Solution"]

START_POSITION_TOL = 1e-6
"""Largest accepted distance (m) between ``start.position`` and ``waypoints[0]``."""

_DERIVATIVES = (2, 3, 4)
_ENDS = ("rest", "free")


def _vec3(name: str, value) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1) if value is not None else np.zeros(3)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {np.shape(value)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BoundaryState:
    """Start state of a trajectory (replanning starts from a moving UAV).

    Parameters
    ----------
    position : (3,) array, m
        Must equal ``waypoints[0]`` of the solve (within :data:`START_POSITION_TOL`).
    velocity : (3,) array, m/s, default 0
    acceleration : (3,) array, m/s², default 0
    jerk : (3,) array, m/s³, default 0
        Used only when minimising snap (the boundary derivatives fixed are
        ``1 .. max(derivative - 1, 2)``).
    """

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    jerk: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory, t: float) -> BoundaryState:
        """The state of ``trajectory`` at time ``t`` (s): position to jerk."""
        return cls(*(trajectory(float(t), order) for order in range(4)))

    def derivative(self, order: int) -> np.ndarray:
        """Derivative ``order`` (0 position ... 3 jerk), (3,)."""
        return (self.position, self.velocity, self.acceleration, self.jerk)[order]


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of a trajectory generator.

    Attributes
    ----------
    trajectory : Trajectory
        Never ``None``: failures raise
        :class:`~ipp_opt.trajectory.feasibility.TrajectoryInfeasible`.
    cost : float
        ``Σ ∫ |p^(r)|² dt`` of the returned trajectory, m²/s^(2r−1).
    status : str
        ``"solved"`` (OSQP's status string for the QP).
    solve_ms : float
        Wall time of the call, ms.
    iterations : int
        Number of solves behind the result (QP refinements, time-scaling steps).
    """

    trajectory: Trajectory
    cost: float
    status: str
    solve_ms: float
    iterations: int = 1


def validate_derivative(derivative, n_coeffs, end) -> tuple[int, int, str]:
    """Validate generator settings; returns ``(r, C, end)``."""
    if derivative not in _DERIVATIVES or isinstance(derivative, bool):
        raise ValueError(f"derivative must be one of {_DERIVATIVES}, got {derivative!r}")
    if end not in _ENDS:
        raise ValueError(f"end must be one of {_ENDS}, got {end!r}")
    m = max(int(derivative) - 1, 2)
    need = 2 * (m + 1)
    if (
        not isinstance(n_coeffs, (int, np.integer))
        or isinstance(n_coeffs, bool)
        or n_coeffs < need
        or n_coeffs % 2
    ):
        raise ValueError(
            f"n_coeffs must be an even integer >= {need} for derivative={derivative}, "
            f"got {n_coeffs!r}"
        )
    return int(derivative), int(n_coeffs), end


def validate_waypoints(waypoints) -> np.ndarray:
    """``(N, 3)`` finite float array with ``N >= 2``, or ``ValueError`` naming the row."""
    w = np.asarray(waypoints, dtype=float)
    if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
        raise ValueError(f"waypoints must have shape (N, 3) with N >= 2, got {np.shape(waypoints)}")
    if not np.isfinite(w).all():
        row = int(np.argmax(~np.all(np.isfinite(w), axis=1)))
        raise ValueError(f"waypoints[{row}] = {w[row].tolist()} is not finite")
    return w


def validate_inputs(
    waypoints, segment_times, start
) -> tuple[np.ndarray, np.ndarray, BoundaryState]:
    """Check shapes and values of a solve's inputs; returns float arrays and the start."""
    w = validate_waypoints(waypoints)
    t = np.asarray(segment_times, dtype=float)
    if t.shape != (w.shape[0] - 1,):
        raise ValueError(
            f"segment_times must have shape ({w.shape[0] - 1},) for {w.shape[0]} waypoints, "
            f"got {np.shape(segment_times)}"
        )
    if not (np.isfinite(t).all() and (t > 0).all()):
        bad = int(np.argmax(~(np.isfinite(t) & (t > 0))))
        raise ValueError(f"segment_times[{bad}] = {t[bad]!r} must be positive and finite")
    if start is None:
        start = BoundaryState(w[0])
    elif not isinstance(start, BoundaryState):
        raise ValueError(f"start must be a BoundaryState or None, got {type(start).__name__}")
    elif not (start.position == w[0]).all():  # the planner's starts are exact: no norm
        gap = float(np.linalg.norm(start.position - w[0]))
        if gap > START_POSITION_TOL:
            raise ValueError(
                f"start.position {start.position.tolist()} must equal waypoints[0] "
                f"{w[0].tolist()} (off by {gap:.3g} m)"
            )
    return w, t, start


def endpoint_matrix(n_coeffs: int) -> np.ndarray:
    """``A`` with ``A c = [p^(i)(0) for i < C/2] + [p^(i)(1) for i < C/2]`` (τ-derivatives)."""
    k = n_coeffs // 2
    a = np.zeros((n_coeffs, n_coeffs))
    for i in range(k):
        a[i, i] = math.factorial(i)
        a[k + i, :] = falling_factorial(np.arange(n_coeffs), i)
    return a


def _exact_endpoint_inverse(n: int):
    """``A⁻¹`` of :func:`endpoint_matrix` as a list of rows of ``Fraction``."""
    from fractions import Fraction

    a = endpoint_matrix(n)
    m = [
        [Fraction(int(round(a[i, j]))) for j in range(n)]
        + [Fraction(int(i == j)) for j in range(n)]
        for i in range(n)
    ]
    for col in range(n):
        piv = next(r for r in range(col, n) if m[r][col] != 0)
        m[col], m[piv] = m[piv], m[col]
        p = m[col][col]
        m[col] = [x / p for x in m[col]]
        for r in range(n):
            if r != col and m[r][col] != 0:
                f = m[r][col]
                m[r] = [x - f * y for x, y in zip(m[r], m[col], strict=True)]
    return [row[n:] for row in m]


def endpoint_matrix_inverse(n_coeffs: int) -> np.ndarray:
    """``A⁻¹`` of :func:`endpoint_matrix`, computed exactly in rationals, rounded once."""
    return np.array([[float(x) for x in row] for row in _exact_endpoint_inverse(n_coeffs)])


def hermite_hessian(n_coeffs: int, derivative: int) -> np.ndarray:
    """``H = A⁻ᵀ Q A⁻¹``: the cost of one normalised segment in its endpoint derivatives.

    Computed exactly in rationals and rounded once: in floating point the product
    loses the small entries to cancellation (≈1e-9 relative error in the solution
    for 12 coefficients).
    """
    from fractions import Fraction

    n, r = n_coeffs, derivative
    inv = _exact_endpoint_inverse(n)
    ff = [math.perm(k, r) if k >= r else 0 for k in range(n)]
    q = [
        [
            Fraction(ff[i] * ff[j], i + j - 2 * r + 1) if ff[i] and ff[j] else Fraction(0)
            for j in range(n)
        ]
        for i in range(n)
    ]
    qa = [[sum(q[i][k] * inv[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    h = [[sum(inv[k][i] * qa[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    return np.array([[float(x) for x in row] for row in h])


class Structure:
    """Per-(settings, segment count) index tables of the knot-derivative parametrisation.

    Built once per segment count and cached by the generators. Variables per axis
    are the scaled knot derivatives ``ỹ`` (``(S + 1) · k`` of them, ``k = C/2``),
    natural index ``j·k + i`` for knot ``j`` and order ``i``; ``order`` lists them
    free first, then fixed.
    """

    def __init__(self, n_segments: int, derivative: int, n_coeffs: int, end: str) -> None:
        s, k = n_segments, n_coeffs // 2
        m = max(derivative - 1, 2)
        self.n_segments, self.k, self.m = s, k, m
        self.n_vars = (s + 1) * k
        fixed = []  # (natural index, knot, order)
        for j in range(s + 1):
            fixed.append((j * k, j, 0))
        fixed += [(i, 0, i) for i in range(1, m + 1)]
        if end == "rest":
            fixed += [(s * k + i, s, i) for i in range(1, m + 1)]
        fixed.sort()
        fixed_idx = np.array([f[0] for f in fixed])
        self.fixed_knot = np.array([f[1] for f in fixed])
        self.fixed_order = np.array([f[2] for f in fixed])
        free_idx = np.setdiff1d(np.arange(self.n_vars), fixed_idx)
        self.n_free = int(free_idx.size)
        self.order = np.concatenate([free_idx, fixed_idx])  # permuted -> natural
        self.position = np.empty(self.n_vars, dtype=int)  # natural -> permuted
        self.position[self.order] = np.arange(self.n_vars)
        # natural indices of each segment's 2k endpoint derivatives
        local = np.arange(2 * k)
        self.segment_vars = (np.arange(s)[:, None] + local[None, :] // k) * k + local[None, :] % k
        seg_perm = self.position[self.segment_vars]  # (S, 2k)
        self.flat_perm = (seg_perm[:, :, None] * self.n_vars + seg_perm[:, None, :]).ravel()
        self.orders = np.tile(np.arange(k), 2)  # derivative order of each local endpoint var
        # fixed_values' index tables: rows fixed to waypoints, rows fixed by the start
        pos = self.fixed_order == 0
        self._waypoint_rows, self._waypoint_knots = np.flatnonzero(pos), self.fixed_knot[pos]
        first = np.flatnonzero((self.fixed_knot == 0) & (self.fixed_order > 0))
        self._start_rows = [(int(r), int(self.fixed_order[r])) for r in first]

    def knot_scales(self, times: np.ndarray) -> np.ndarray:
        """(S + 1,) knot time scales ``h_j``, s."""
        h = np.empty(self.n_segments + 1)
        h[0], h[-1] = times[0], times[-1]
        h[1:-1] = 0.5 * (times[:-1] + times[1:])
        return h

    def segment_scaling(self, times: np.ndarray, h: np.ndarray) -> np.ndarray:
        """(S, 2k) factors mapping scaled knot variables to τ-derivatives."""
        k = self.k
        ratio = np.empty((self.n_segments, 2 * k))
        ratio[:, :k] = (times / h[:-1])[:, None]
        ratio[:, k:] = (times / h[1:])[:, None]
        return ratio ** self.orders[None, :]

    def fixed_values(
        self, waypoints: np.ndarray, start: BoundaryState, h: np.ndarray
    ) -> np.ndarray:
        """(n_fixed, 3) values of the fixed scaled variables, in permuted order."""
        vals = np.zeros((self.fixed_knot.size, 3))
        vals[self._waypoint_rows] = waypoints[self._waypoint_knots]
        for row, i in self._start_rows:
            vals[row] = start.derivative(i) * h[0] ** i
        return vals

    def coefficients(self, y: np.ndarray, scaling: np.ndarray, a_inv: np.ndarray) -> np.ndarray:
        """Segment coefficients (S, C, 3) from natural-order scaled knot variables (n_vars, 3)."""
        d = y[self.segment_vars] * scaling[:, :, None]  # (S, 2k, 3) τ-derivatives
        return np.matmul(a_inv, d)
