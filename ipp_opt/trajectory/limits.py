"""Dynamic limits: the limit pair, the derivative-norm constraints (speed, acceleration,
jerk) with the tolerances of their exact checks, the inner polyhedral approximation of a
norm ball, and the polynomial basis rows used as linear constraint rows.

This is the ground floor the constraint list (:mod:`ipp_opt.constraints`) builds on: it
imports nothing above :mod:`ipp_opt.trajectory`.

Everything here is either pure data (:class:`DynamicLimits`) or an object that
builds its tables once in ``__init__`` and caches them on itself
(:class:`BasisRows`, :class:`NormPolytope`); there is no module-level state.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ipp_opt._validate import positive

if TYPE_CHECKING:
    from ipp_opt.trajectory.polynomial import Trajectory

__all__ = [
    "DYNAMICS_TOL",
    "GEOMETRY_TOL_M",
    "AccelNorm",
    "BasisRows",
    "DerivativeNorm",
    "DynamicLimits",
    "JerkNorm",
    "NormPolytope",
    "icosphere_directions",
    "jerk_limit",
    "limit_values",
    "limits_of",
    "sphere_directions",
    "SpeedNorm",
]

DYNAMICS_TOL = 1e-6
"""Relative tolerance of :func:`check_dynamics`: pass if ``max <= limit * (1 + tol)``.

The maxima are exact up to round-off (stationary points of a polynomial, found as
companion-matrix eigenvalues; an error δ in a root moves the value by O(δ²)), so the
numerical noise is ~1e-12 relative; 1e-6 is far above it, yet physically nothing
(3 µm/s at 3 m/s). Generators that enforce limits (time scaling, the QP's
refinement, the TOPP-RA check) accept a result exactly when this test passes.
"""
GEOMETRY_TOL_M = 1e-6
"""How far (m) a flown path may stray across a geometric constraint (exact check)."""


@dataclass(frozen=True)
class DynamicLimits:
    """Euclidean speed and acceleration limits of the vehicle, and optionally jerk.

    Parameters
    ----------
    max_speed : float
        Bound on the speed norm ``|v|``, m/s, positive and finite.
    max_accel : float
        Bound on the acceleration norm ``|a|``, m/s², positive and finite.
    max_jerk : float or None
        Bound on the jerk norm, m/s³ (``None``: no jerk limit).  Only the time scaling
        steps read it (:func:`~ipp_opt.trajectory.scale_to_limits`, through
        :func:`jerk_limit`): slowing down by ``λ`` divides jerk by ``λ³``.

    Notes
    -----
    Every function of :mod:`ipp_opt.trajectory` that takes ``limits`` reads only the
    attributes ``max_speed`` and ``max_accel`` (through :func:`limit_values`), and
    ``max_jerk`` where it exists (through :func:`jerk_limit`), so any object with those
    attributes (e.g. the scenario's UAV limits) works too.
    """

    max_speed: float
    max_accel: float
    max_jerk: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_speed", positive("max_speed", self.max_speed))
        object.__setattr__(self, "max_accel", positive("max_accel", self.max_accel))
        if self.max_jerk is not None:
            object.__setattr__(self, "max_jerk", positive("max_jerk", self.max_jerk))

    def scaled(self, fraction: float) -> DynamicLimits:
        """These limits at ``fraction`` x each bound (planning headroom)."""
        jerk = None if self.max_jerk is None else self.max_jerk * fraction
        return DynamicLimits(self.max_speed * fraction, self.max_accel * fraction, jerk)


@dataclass(frozen=True)
class DerivativeNorm:
    """``|d^order p / dt^order| <= limit`` everywhere (Euclidean norm).

    ``order`` 1 is speed (m/s), 2 acceleration (m/s²), 3 jerk (m/s³).
    """

    order: int
    limit: float
    name: str = ""
    kind: str = "dynamic"

    def __post_init__(self):
        if self.order not in (1, 2, 3):
            raise ValueError(f"DerivativeNorm.order must be 1, 2 or 3, got {self.order!r}")
        lim = float(self.limit)
        if not (np.isfinite(lim) and lim > 0):
            raise ValueError(f"{self.label}.limit must be positive and finite, got {self.limit!r}")
        object.__setattr__(self, "limit", lim)
        if not self.name:
            object.__setattr__(self, "name", self.label)

    @property
    def label(self) -> str:
        return {1: "speed", 2: "accel", 3: "jerk"}[self.order]

    def peak(self, trajectory: Trajectory) -> tuple[float, float]:
        """Exact ``(max norm, time)`` (stationary points of the squared norm)."""
        if self.order == 1:
            return trajectory.peak_speed()
        if self.order == 2:
            return trajectory.peak_accel()
        return trajectory.peak_jerk()

    def excess(self, trajectory: Trajectory) -> tuple[float, float]:
        value, t = self.peak(trajectory)
        return max(value - self.limit, 0.0), t

    def ok(self, trajectory: Trajectory, tol: float = DYNAMICS_TOL) -> bool:
        return self.peak(trajectory)[0] <= self.limit * (1 + tol)

    def stretch(self, trajectory: Trajectory) -> float:
        """The uniform slow-down factor ``λ`` that brings the peak to the limit
        (``(peak / limit) ** (1 / order)``; < 1 means it could go faster)."""
        return (self.peak(trajectory)[0] / self.limit) ** (1.0 / self.order)

    def scaled(self, fraction: float) -> DerivativeNorm:
        """The same constraint at ``fraction`` x the limit (planning headroom)."""
        return DerivativeNorm(self.order, self.limit * fraction, self.name)

    def penalty(self, p, v, a) -> float:
        """Sampled stretch excess ``max(λ - 1, 0)`` (orders 1 and 2; jerk is not
        sampled by the evaluator and gives 0)."""
        d = {1: v, 2: a}.get(self.order)
        if d is None:
            return 0.0
        peak = float(np.sqrt((d * d).sum(axis=-1).max()))
        return max((peak / self.limit) ** (1.0 / self.order) - 1.0, 0.0)


def SpeedNorm(limit: float) -> DerivativeNorm:  # noqa: N802 - a constraint's name
    """``|v| <= limit`` (m/s)."""
    return DerivativeNorm(1, limit)


def AccelNorm(limit: float) -> DerivativeNorm:  # noqa: N802
    """``|a| <= limit`` (m/s²)."""
    return DerivativeNorm(2, limit)


def JerkNorm(limit: float) -> DerivativeNorm:  # noqa: N802
    """``|j| <= limit`` (m/s³); checked exactly, and met by the time scaling steps
    (:func:`~ipp_opt.trajectory.scale_to_limits`, per-segment stretching), which read
    it through :func:`limits_of` (slowing down by ``λ`` divides jerk by ``λ³``)."""
    return DerivativeNorm(3, limit)


def limits_of(constraints: Sequence) -> DynamicLimits:
    """``max_speed``, ``max_accel`` and ``max_jerk`` (``None`` without a jerk norm) of a
    constraint list: the tightest norm of each order, for the algorithms that enforce
    them by timing."""
    norms = [c for c in constraints if getattr(c, "kind", "") == "dynamic"]
    speed = [c.limit for c in norms if getattr(c, "order", None) == 1]
    accel = [c.limit for c in norms if getattr(c, "order", None) == 2]
    jerk = [c.limit for c in norms if getattr(c, "order", None) == 3]
    if not speed or not accel:
        raise ValueError("constraints must include a speed norm and an acceleration norm")
    return DynamicLimits(min(speed), min(accel), min(jerk) if jerk else None)


def jerk_limit(limits) -> float | None:
    """The jerk bound (m/s³) of a limits-like object (its ``max_jerk``; a constraint list's
    tightest jerk norm), or ``None`` when it has none."""
    if isinstance(limits, (list, tuple)):
        limits = limits_of(limits)
    jerk = getattr(limits, "max_jerk", None)
    return None if jerk is None else positive("max_jerk", jerk)


def limit_values(limits) -> tuple[float, float]:
    """Read and validate ``(max_speed, max_accel)`` from any limits-like object.

    Parameters
    ----------
    limits : object
        Anything with attributes ``max_speed`` (m/s) and ``max_accel`` (m/s²), or a
        list of constraints (:mod:`ipp_opt.constraints`) holding a speed norm and an
        acceleration norm (the tightest of each).

    Returns
    -------
    (float, float)
        Speed limit in m/s and acceleration limit in m/s².

    Raises
    ------
    ValueError
        If an attribute is missing, non-finite or not positive.
    """
    if isinstance(limits, (list, tuple)):
        limits = limits_of(limits)
    try:
        vmax, amax = limits.max_speed, limits.max_accel
    except AttributeError:
        raise ValueError(
            f"limits must have attributes max_speed and max_accel, got {type(limits).__name__}"
        ) from None
    return positive("max_speed", vmax), positive("max_accel", amax)


# --------------------------------------------------------------------------- directions


def icosphere_directions() -> np.ndarray:
    """The 32 unit directions of the icosahedron's 12 vertices and 20 face centres.

    Returns
    -------
    (32, 3) array
        Unit vectors. Their polytope ``{v : u·v <= 1}`` has its farthest vertex at
        radius ≈ 1.084, so the inner approximation of a ball loses at most ≈ 7.7 %.
    """
    phi = (1.0 + math.sqrt(5.0)) / 2.0
    verts = []
    for a, b in itertools.product((-1.0, 1.0), repeat=2):
        verts += [(0.0, a, b * phi), (a, b * phi, 0.0), (b * phi, 0.0, a)]
    verts = np.array(verts)
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    from scipy.spatial import ConvexHull

    faces = verts[ConvexHull(verts).simplices].mean(axis=1)
    dirs = np.vstack([verts, faces])
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def sphere_directions(n: int) -> np.ndarray:
    """``n`` nearly uniform unit directions (Fibonacci lattice), deterministic.

    Parameters
    ----------
    n : int
        Number of directions, at least 6.

    Returns
    -------
    (n, 3) array
        Unit vectors.
    """
    if not isinstance(n, (int, np.integer)) or n < 6:
        raise ValueError(f"n must be an integer >= 6, got {n!r}")
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    th = math.pi * (1.0 + math.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(th), r * np.sin(th), z])


class NormPolytope:
    """Inner polyhedral approximation of the Euclidean ball of radius 1 in 3-D.

    The polytope is ``P = {w : u_j · w <= scale for all j}`` with unit directions
    ``u_j``. ``scale`` is chosen exactly (from the convex hull of the directions,
    whose facets are dual to the vertices of ``P``) so that the farthest vertex of
    ``P`` lies on the unit sphere: ``P`` is inside the ball, and it touches the ball.
    A limit ``|w| <= L`` is then imposed as ``u_j · w <= scale * L`` for all ``j``.

    Parameters
    ----------
    directions : (m, 3) array, optional
        Directions (normalised here); they must surround the origin. Default:
        :func:`icosphere_directions` (32 directions, ``scale`` ≈ 0.923).
    """

    def __init__(self, directions=None) -> None:
        dirs = icosphere_directions() if directions is None else np.array(directions, float)
        if dirs.ndim != 2 or dirs.shape[1] != 3 or dirs.shape[0] < 4:
            raise ValueError(f"directions must have shape (m, 3) with m >= 4, got {dirs.shape}")
        norms = np.linalg.norm(dirs, axis=1)
        if not np.all(np.isfinite(norms)) or np.any(norms == 0.0):
            raise ValueError("directions must be finite and non-zero")
        dirs = dirs / norms[:, None]
        from scipy.spatial import ConvexHull, QhullError

        try:
            hull = ConvexHull(dirs)
        except QhullError:
            raise ValueError("directions must span 3-D space") from None
        offsets = -hull.equations[:, 3]  # facet planes n·x = b with unit n
        if offsets.min() <= 1e-9:
            raise ValueError("directions must surround the origin (origin not inside hull)")
        self.directions: np.ndarray = dirs
        self.scale: float = float(offsets.min())
        self.directions.setflags(write=False)

    @property
    def n_directions(self) -> int:
        """Number of half-spaces per limited vector."""
        return int(self.directions.shape[0])


# --------------------------------------------------------------------------- basis rows


class BasisRows:
    """Constraint rows of a normalised-time polynomial.

    For ``p(τ) = Σ_k c_k τ^k`` (``n_coeffs`` coefficients) the ``order``-th
    τ-derivative at a sample ``τ`` is a linear function of the coefficients,
    ``p^(order)(τ) = row(τ) · c`` with ``row_k = k! / (k - order)! · τ^(k - order)``
    (zero for ``k < order``). The rows for a tuple of sample times are cached on this
    instance. (They used to be generated with CasADi — the Jacobian of a symbolic
    polynomial — which gave the same rows to 1e-14 at a tenth of the speed; CasADi is
    used where it earns its place, in the NLPs: :mod:`ipp_opt.trajectory.time_allocation`
    and :mod:`ipp_opt.planning.refine`.)

    Parameters
    ----------
    n_coeffs : int
        Coefficients per segment (degree + 1), at least 1.
    max_order : int
        Highest derivative order for which rows are needed (default 2: acceleration).
    """

    def __init__(self, n_coeffs: int, max_order: int = 2) -> None:
        if not isinstance(n_coeffs, (int, np.integer)) or n_coeffs < 1:
            raise ValueError(f"n_coeffs must be a positive integer, got {n_coeffs!r}")
        if not isinstance(max_order, (int, np.integer)) or max_order < 0:
            raise ValueError(f"max_order must be a non-negative integer, got {max_order!r}")
        self.n_coeffs = int(n_coeffs)
        self.max_order = int(max_order)
        k = np.arange(self.n_coeffs)
        # falling factorials k (k-1) ... (k-order+1), and the powers left, per order
        self._factors = [
            np.array([math.perm(int(j), order) for j in k], dtype=float)
            for order in range(self.max_order + 1)
        ]
        self._powers = [np.maximum(k - order, 0) for order in range(self.max_order + 1)]
        self._cache: dict[tuple[int, bytes], np.ndarray] = {}

    def rows(self, order: int, taus, cache: bool = True) -> np.ndarray:
        """Rows ``R`` with ``p^(order)(taus[i]) = R[i] @ c``.

        Parameters
        ----------
        order : int
            Derivative order with respect to normalised time τ, ``0 <= order <= max_order``.
        taus : (n,) array
            Normalised sample times in [0, 1].
        cache : bool
            Keep the result on this instance (use for fixed sample structures).

        Returns
        -------
        (n, n_coeffs) array, read-only when cached
        """
        if not 0 <= order <= self.max_order:
            raise ValueError(f"order must be in [0, {self.max_order}], got {order!r}")
        taus = np.ascontiguousarray(taus, dtype=float).ravel()
        key = (int(order), taus.tobytes())
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        out = self._factors[order] * taus[:, None] ** self._powers[order]
        if cache:
            out.setflags(write=False)
            self._cache[key] = out
        return out
