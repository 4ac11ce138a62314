"""Array-level polynomial operations on batches of ascending coefficients.

Used by :class:`~ipp_opt.trajectory.polynomial.Trajectory` and the generators: batched
evaluation, derivatives, products, exact re-parametrisation, and exact maxima on
[0, 1] (companion-matrix roots of the derivative, Bernstein bounds to skip rows).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "affine_reparametrize",
    "bernstein_matrix",
    "derivative_coeffs",
    "eval_rows",
    "falling_factorial",
    "poly_dot",
    "rows_max",
    "stationary_candidates",
    "unit_interval_candidates",
    "unit_poly_max",
]

ROOT_COEFF_TOL = 1e-13
"""Leading coefficients below this fraction of a polynomial's largest are raised to it
when finding its roots (see :func:`unit_interval_candidates`)."""

BOUND_SLACK = 1e-12
"""Relative round-off allowance on Bernstein upper bounds before a row is pruned."""


def falling_factorial(k: np.ndarray, r: int) -> np.ndarray:
    """``k (k-1) ... (k-r+1)`` elementwise (0 where ``k < r``), as floats."""
    k = np.asarray(k, dtype=float)
    out = np.ones_like(k)
    for j in range(r):
        out = out * (k - j)
    return np.where(k >= r, out, 0.0)


def derivative_coeffs(coeffs: np.ndarray, order: int) -> np.ndarray:
    """Coefficients of the ``order``-th τ-derivative.

    Parameters
    ----------
    coeffs : (S, C, D) array
    order : int, >= 0

    Returns
    -------
    (S, max(C - order, 1), D) array
        A single zero coefficient when ``order >= C``.
    """
    s, c, d = coeffs.shape
    if order == 0:
        return coeffs
    if order >= c:
        return np.zeros((s, 1, d))
    fac = falling_factorial(np.arange(order, c), order)
    return coeffs[:, order:, :] * fac[None, :, None]


def eval_rows(coeffs: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """Evaluate row ``s``'s polynomial at ``taus[s, :]``.

    coeffs (S, C) or (S, C, D), taus (S, M) -> (S, M) or (S, M, D).
    """
    vec = coeffs.ndim == 3
    c = coeffs if vec else coeffs[:, :, None]
    t = taus[:, :, None]
    out = np.repeat(c[:, -1:, :], taus.shape[1], axis=1)
    for k in range(c.shape[1] - 2, -1, -1):
        out *= t
        out += c[:, k : k + 1, :]
    return out if vec else out[:, :, 0]


def poly_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients of Σ_d a_d(τ) b_d(τ): a (S, Ca, D), b (S, Cb, D) -> (S, Ca + Cb - 1)."""
    s, ca, _ = a.shape
    cb = b.shape[1]
    out = np.zeros((s, ca + cb - 1))
    for i in range(ca):
        out[:, i : i + cb] += np.einsum("sd,skd->sk", a[:, i, :], b)
    return out


def affine_reparametrize(coeffs: np.ndarray, a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Coefficients of ``q_s(τ') = p_s(a_s + w_s τ')``, exactly.

    Parameters
    ----------
    coeffs : (S, C, D) array
    a, w : (S,) arrays
        Offset and width in the old normalised time.

    Returns
    -------
    (S, C, D) array
        ``c'_j = Σ_{k >= j} C(k, j) a^(k-j) w^j c_k``.
    """
    c = coeffs.shape[1]
    k = np.arange(c)
    binom = np.array([[math.comb(int(kk), int(j)) for kk in k] for j in k], dtype=float)
    expo = k[None, :] - k[:, None]  # k - j
    apow = np.where(expo[None] >= 0, a[:, None, None] ** np.maximum(expo, 0)[None], 0.0)
    m = binom[None] * apow * (w[:, None, None] ** k[None, :, None])
    return np.einsum("sjk,skd->sjd", m, coeffs)


def unit_poly_max(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact maximum over [0, 1] of each row's polynomial and where it occurs.

    Parameters
    ----------
    poly : (S, n) array
        Ascending coefficients.

    Returns
    -------
    value : (S,) array
    tau : (S,) array, in [0, 1]
        The maximum is at an end or at a real root of the derivative; the roots are
        companion-matrix eigenvalues, batched over rows.
    """
    cands = stationary_candidates(poly)
    vals = eval_rows(poly, cands)
    j = np.argmax(vals, axis=1)
    rows = np.arange(poly.shape[0])
    return vals[rows, j], cands[rows, j]


def stationary_candidates(poly: np.ndarray) -> np.ndarray:
    """(S, M) points of [0, 1] containing every row polynomial's maximiser: the two
    ends and (the real parts of) the roots of its derivative."""
    s, n = poly.shape
    if n > 1:
        roots = unit_interval_candidates(poly[:, 1:] * np.arange(1, n)[None, :])
    else:
        roots = np.zeros((s, 0))
    return np.concatenate([np.zeros((s, 1)), np.ones((s, 1)), roots], axis=1)


def unit_interval_candidates(poly: np.ndarray) -> np.ndarray:
    """Candidate stationary points in [0, 1] of each row's polynomial.

    Parameters
    ----------
    poly : (S, n) array
        Ascending coefficients, one polynomial per row.

    Returns
    -------
    (S, max(n - 1, 0)) array
        Real parts of all roots (complex ones included: a spurious candidate only
        costs an evaluation, a missed real root would lose a maximum), clipped to
        [0, 1]. All rows in one batched companion-matrix eigenvalue call.
    """
    s, n = poly.shape
    d = n - 1
    if d < 1 or s == 0:
        return np.zeros((s, max(d, 0)))
    scale = np.abs(poly).max(axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    lead = poly[:, d]
    # A (near-)zero leading coefficient is replaced by a tiny one: the polynomial
    # changes by < ROOT_COEFF_TOL relative on [0, 1], its roots there move by O(that)
    # (a maximiser's value by its square), and the extra roots land far outside.
    tiny = np.abs(lead) < ROOT_COEFF_TOL * scale
    lead = np.where(tiny, ROOT_COEFF_TOL * scale, lead)
    comp = np.zeros((s, d, d))
    if d > 1:
        comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
    comp[:, :, -1] = -poly[:, :d] / lead[:, None]
    roots = np.linalg.eigvals(comp)
    return np.clip(roots.real, 0.0, 1.0)


def bernstein_matrix(degree: int) -> np.ndarray:
    """``M`` mapping ascending monomial coefficients on [0, 1] to Bernstein coefficients.

    ``b_j = Σ_{k <= j} C(j, k) / C(degree, k) a_k``; by the convex-hull property
    ``min_j b_j <= p(τ) <= max_j b_j`` on [0, 1].
    """
    j = np.arange(degree + 1)
    logfact = np.concatenate([[0.0], np.cumsum(np.log(np.arange(1, degree + 1)))])
    diff = j[:, None] - j[None, :]
    logc = logfact[j][:, None] - logfact[j][None, :] - logfact[np.maximum(diff, 0)]
    m = np.where(diff >= 0, np.exp(logc - (logfact[degree] - logfact[j] - logfact[degree - j])), 0)
    return np.tril(m)


def rows_max(poly: np.ndarray, floor: float | None = None):
    """Maximum over [0, 1] of each row's polynomial, exact where it matters.

    Parameters
    ----------
    poly : (S, n) array
        Ascending coefficients.
    floor : float, optional
        Rows whose Bernstein upper bound is at most ``floor`` are not solved: their
        maximum is certified ``<= floor`` and their bound is returned instead.
        ``None`` solves every row exactly.

    Returns
    -------
    value : (S,) array
        Exact maxima (rows with ``exact``) or certified upper bounds.
    tau : (S,) array
        Location of the maximum (of the largest Bernstein coefficient if not exact).
    exact : (S,) bool array
    """
    s, n = poly.shape
    if floor is None:
        v, t = unit_poly_max(poly)
        return v, t, np.ones(s, dtype=bool)
    b = poly @ bernstein_matrix(n - 1).T
    ub = b.max(axis=1)
    need = ub + BOUND_SLACK * np.abs(b).max(axis=1) > floor
    value = ub.copy()
    tau = np.argmax(b, axis=1) / max(n - 1, 1)
    if need.any():
        value[need], tau[need] = unit_poly_max(poly[need])
    return value, tau, need
