"""Exact path checks: how far a piecewise-polynomial trajectory's horizontal path goes to
the wrong side of a polygon, or into a clearance band around it (:func:`path_excursion`:
crossings of the band's edge from the real roots of the offset edge-line and vertex-circle
polynomials, depth certified by branch and bound)."""

from __future__ import annotations

import math

import numpy as np

from ipp_opt._validate import finite, positive
from ipp_opt.geometry._base import BOUNDARY_TOL
from ipp_opt.geometry.polygon import Polygon
from ipp_opt.trajectory.polyops import bernstein_matrix, eval_rows, unit_interval_candidates

EXCURSION_TOL = BOUNDARY_TOL
""":func:`path_excursion` reports depths above this (m) only: a path within it of the
boundary touches the closed set, it does not leave it."""


def path_excursion(
    trajectory, polygon: Polygon, keep: str, tol_m: float = 1e-3, margin_m: float = 0.0
):
    """How far a trajectory's horizontal path goes to the wrong side of a polygon, or
    closer than ``margin_m`` to its boundary from the right side.

    Parameters
    ----------
    trajectory : ipp_opt.trajectory.Trajectory
        Piecewise polynomial in 3-D; only x and y are checked.
    polygon : Polygon
    keep : {"inside", "outside"}
        ``"inside"`` for a field boundary, ``"outside"`` for a no-fly zone.
    tol_m : float, metres, > 0
        Accuracy of the returned depth.
    margin_m : float, metres, >= 0
        Clearance: the path must keep at least this Euclidean distance from the
        boundary, on the ``keep`` side. Exact, not an offset polygon: the check is on
        ``g(p) = ±signed_distance(p) + margin_m`` itself (see Notes), so the band is
        the true distance set (rounded at convex corners), not a miter approximation.

    Returns
    -------
    depth_m : float
        The largest ``g`` along the path: the distance by which the xy path leaves the
        closed polygon (``keep="inside"``) or enters its interior (``"outside"``), plus
        ``margin_m`` (so with a margin, how deep it goes into the band); 0.0 if it never does
        by more than :data:`EXCURSION_TOL`. Certified: ``true - tol_m <= depth_m <=
        true`` (``depth_m`` is the distance at a point of the path). Every wrong-side
        interval is found exactly, and one deeper than :data:`EXCURSION_TOL` at its
        midpoint is always reported; so 0.0 means the true depth is at most
        ``EXCURSION_TOL``, except for an excursion that is within it of the boundary at
        its midpoint and nowhere deeper than ``tol_m`` (then at most ``tol_m``).
    t_s : float
        A time (s) where that depth is reached; ``nan`` when ``depth_m == 0``.

    Notes
    -----
    Detection is exact, not sampled. Per segment and edge, ``n_e . p(τ) - c_e`` (the
    signed distance to the edge's line) is a polynomial in the segment's normalised time
    τ. Pairs whose Bernstein coefficients have one strict sign, or whose Bernstein hull
    misses the edge's extent, cannot cross that edge; the others' roots in [0, 1] are
    companion-matrix eigenvalues (batched; the real parts of complex pairs are kept, so a
    tangential double root that round-off turns complex is not lost), kept when their
    point projects onto the edge. They cut each segment into intervals that meet the
    boundary only at their ends, so each lies wholly on one side, judged at its midpoint;
    a path that only touches the boundary has no wrong-side interval. With a margin the
    same holds for the level set ``distance = margin_m`` on the ``keep`` side: a point
    of it is nearest to an edge's interior (then it lies on that edge's line offset by
    ``margin_m`` and projects onto the edge) or to a vertex (then it lies on the circle
    of radius ``margin_m`` around it), so the cuts are the real roots of the offset
    edge-line polynomials (projecting onto their edge) and of ``|p(τ) - v|² - margin²``
    for every vertex (every root in [0, 1] is kept: a spare cut is harmless). On wrong-side
    intervals the depth is sampled with step ``dτ`` such that ``v_max T dτ / 2 <= tol_m``
    (``v_max`` the segment's exact maximum speed, :meth:`Trajectory.max_speed`, a
    Lipschitz bound of the distance) wherever the maximum can be (branch and bound:
    cells that provably cannot beat the best sample by ``tol_m`` are not subdivided),
    and the best sample is refined by a bounded scalar maximisation.
    """
    from ipp_opt.trajectory.polynomial import Trajectory

    if not isinstance(trajectory, Trajectory):
        raise ValueError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if not isinstance(polygon, Polygon):
        raise ValueError(f"polygon must be a Polygon, got {type(polygon).__name__}")
    if keep not in ("inside", "outside"):
        raise ValueError(f"keep must be 'inside' or 'outside', got {keep!r}")
    tol = positive("tol_m", tol_m)
    margin = finite("margin_m", margin_m)
    if margin < 0:
        raise ValueError(f"margin_m must be >= 0, got {margin_m!r}")
    sgn = 1.0 if keep == "inside" else -1.0  # wrong-side depth = sgn * sd + margin
    c = np.ascontiguousarray(trajectory.coeffs[:, :, :2])  # (S, C, 2)
    s_iv, t0, t1 = _wrong_side_intervals(c, polygon, sgn, margin)
    if s_iv.size == 0:
        return 0.0, math.nan
    speed = trajectory.max_speed() * trajectory.segment_times  # max |dp/dτ| bound, m
    best, best_s, best_tau = -math.inf, -1, math.nan
    for s, a, b in zip(s_iv.tolist(), t0.tolist(), t1.tolist(), strict=True):
        depth, where = _interval_depth(c[s], a, b, float(speed[s]), tol, sgn, polygon, margin)
        if depth > best:
            best, best_s, best_tau = depth, s, where
    if best <= EXCURSION_TOL:
        return 0.0, math.nan
    t = float(trajectory.knot_times[best_s] + best_tau * trajectory.segment_times[best_s])
    return float(best), t


def _boundary_cuts(
    c: np.ndarray, polygon: Polygon, shift: float = 0.0, margin: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``(segment, τ)`` (K,) each, sorted: every segment's ends and every τ in [0, 1]
    where segment ``c`` ((S, C, 2) xy coefficients) meets an edge of ``polygon`` moved
    ``shift`` metres along its outward normal (real roots of the edge-line polynomial
    that project onto the edge; pairs whose Bernstein hull cannot meet the edge are
    skipped), and with ``margin > 0`` where it meets a circle of radius ``margin``
    around a vertex."""
    n_seg, n_c, _ = c.shape
    tdir, nrm, cline, length = polygon._lines
    cline = cline + shift
    v0 = polygon._edges[0]
    cuts_s = [np.arange(n_seg), np.arange(n_seg)]
    cuts_t = [np.zeros(n_seg), np.ones(n_seg)]
    if n_c >= 2:
        ctrl = np.einsum("jk,skd->sjd", bernstein_matrix(n_c - 1), c)  # Bernstein hull
        fb = np.einsum("sjd,ed->sej", ctrl, nrm) - cline[None, :, None]  # (S, E, C)
        gb = np.einsum("sjd,ed->sej", ctrl, tdir) - np.sum(tdir * v0, axis=1)[None, :, None]
        slack = BOUNDARY_TOL + 1e-12 * (np.max(np.abs(c)) + 1.0)
        cand = (fb.min(axis=2) <= slack) & (fb.max(axis=2) >= -slack)
        cand &= (gb.min(axis=2) <= length[None] + slack) & (gb.max(axis=2) >= -slack)
        si, ei = np.nonzero(cand)
        if si.size:
            f = np.einsum("skd,sd->sk", c[si], nrm[ei])
            f[:, 0] -= cline[ei]
            roots = unit_interval_candidates(f)  # (K, C-1), real parts clipped to [0, 1]
            xy = eval_rows(c[si], roots)  # (K, C-1, 2)
            along = np.einsum("krd,kd->kr", xy - v0[ei][:, None, :], tdir[ei])
            ptol = 1e-6 + 1e-9 * length[ei][:, None]
            on_edge = (along >= -ptol) & (along <= length[ei][:, None] + ptol)
            kk, rr = np.nonzero(on_edge)
            cuts_s.append(si[kk])
            cuts_t.append(roots[kk, rr])
        if margin > 0:
            cs, ct = _circle_cuts(c, ctrl, polygon.vertices, margin)
            cuts_s.append(cs)
            cuts_t.append(ct)
    seg = np.concatenate(cuts_s)
    tau = np.concatenate(cuts_t)
    order = np.lexsort((tau, seg))
    return seg[order], tau[order]


def _circle_cuts(c, ctrl, verts, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """``(segment, τ)`` of every root in [0, 1] (real parts, complex ones included) of
    ``|p_s(τ) - v|² - margin²`` for the pairs (segment, vertex) whose Bernstein hull's
    bounding box reaches the circle around ``v`` (``ctrl``: (S, C, 2) control points)."""
    lo, hi = ctrl.min(axis=1), ctrl.max(axis=1)  # (S, 2)
    near = np.maximum(np.maximum(lo[:, None] - verts[None], verts[None] - hi[:, None]), 0.0)
    far = np.maximum(np.abs(lo[:, None] - verts[None]), np.abs(hi[:, None] - verts[None]))
    dmin = np.hypot(near[..., 0], near[..., 1])  # (S, V)
    dmax = np.hypot(far[..., 0], far[..., 1])
    slack = BOUNDARY_TOL + 1e-9 * (margin + 1.0)
    si, vi = np.nonzero((dmin <= margin + slack) & (dmax >= margin - slack))
    if si.size == 0:
        return np.zeros(0, int), np.zeros(0)
    a = c[si].copy()  # (K, C, 2)
    a[:, 0, :] -= verts[vi]
    n_c = a.shape[1]
    sq = np.zeros((si.size, 2 * n_c - 1))
    for i in range(n_c):  # the square of each coordinate polynomial, summed
        sq[:, i : i + n_c] += np.einsum("kd,kjd->kj", a[:, i, :], a)
    sq[:, 0] -= margin * margin
    roots = unit_interval_candidates(sq)  # (K, 2C - 2)
    return np.repeat(si, roots.shape[1]), roots.ravel()


def _wrong_side_intervals(c: np.ndarray, polygon: Polygon, sgn: float, margin: float = 0.0):
    """``(segment, τ0, τ1)`` of the intervals between consecutive cuts that lie on the
    wrong side (``sgn * signed distance + margin > -BOUNDARY_TOL`` at their midpoint)."""
    seg, tau = _boundary_cuts(c, polygon, -sgn * margin, margin)
    same = seg[1:] == seg[:-1]
    t0, t1, s_iv = tau[:-1][same], tau[1:][same], seg[:-1][same]
    nonzero = t1 - t0 > 1e-14
    t0, t1, s_iv = t0[nonzero], t1[nonzero], s_iv[nonzero]
    mid = 0.5 * (t0 + t1)
    pm = _eval_segments(c, s_iv, mid)
    wrong = sgn * polygon.signed_distance(pm) + margin > -BOUNDARY_TOL
    return s_iv[wrong], t0[wrong], t1[wrong]


def _eval_segments(c: np.ndarray, seg: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Points ``p_seg[i](tau[i])``, (N, 2), for coefficients ``c`` (S, C, 2)."""
    g = c[seg]
    out = g[:, -1, :].copy()
    for k in range(g.shape[1] - 2, -1, -1):
        out *= tau[:, None]
        out += g[:, k, :]
    return out


def _eval_one(cs: np.ndarray, tau: np.ndarray) -> np.ndarray:
    out = np.repeat(cs[-1][None, :], tau.size, axis=0)
    for k in range(cs.shape[0] - 2, -1, -1):
        out *= tau[:, None]
        out += cs[k][None, :]
    return out


def _interval_depth(cs, a, b, lip, tol, sgn, polygon, margin=0.0) -> tuple[float, float]:
    """Certified maximum of ``g(τ) = sgn * signed_distance(p(τ)) + margin`` on ``[a, b]``.

    ``lip`` bounds ``|dp/dτ|`` (m per unit τ), hence ``g``'s slope. Branch and bound on
    a grid: a cell of width ``h`` between samples ``g0, g1`` holds no value above
    ``(g0 + g1) / 2 + lip h / 2``; cells that could beat the best sample by more than
    ``tol`` are split (8 ways) until ``lip h / 2 <= tol``, so the best sample is within
    ``tol`` of the maximum: the same guarantee as uniform sampling at that step, with
    samples only where the maximum can be. The best sample is then refined by a bounded
    scalar maximisation (which can only raise it). Returns ``(value, τ)``.
    """
    from scipy.optimize import minimize_scalar

    def g(taus: np.ndarray) -> np.ndarray:
        return sgn * polygon.signed_distance(_eval_one(cs, taus)) + margin

    n0 = 65
    taus = np.linspace(a, b, n0)
    vals = g(taus)
    k = int(np.argmax(vals))
    best, best_tau = float(vals[k]), float(taus[k])
    h = (b - a) / (n0 - 1)
    left, g0, g1 = taus[:-1], vals[:-1], vals[1:]
    while True:
        ub = 0.5 * (g0 + g1) + 0.5 * lip * h
        live = ub > best + tol
        if not live.any() or 0.5 * lip * h <= tol:
            break
        left, g0, g1 = left[live], g0[live], g1[live]
        sub = h / 8.0
        inner = left[:, None] + sub * np.arange(1, 8)[None, :]  # (L, 7)
        iv = g(inner.ravel()).reshape(inner.shape)
        k = int(np.argmax(iv))
        if iv.flat[k] > best:
            best, best_tau = float(iv.flat[k]), float(inner.flat[k])
        grid_v = np.concatenate([g0[:, None], iv, g1[:, None]], axis=1)  # (L, 9)
        grid_t = np.concatenate([left[:, None], inner], axis=1)  # (L, 8) cell starts
        left = grid_t.ravel()
        g0 = grid_v[:, :-1].ravel()
        g1 = grid_v[:, 1:].ravel()
        h = sub
    lo_t, hi_t = max(a, best_tau - h), min(b, best_tau + h)
    if hi_t > lo_t:
        res = minimize_scalar(
            lambda x: -float(g(np.array([x]))[0]),
            bounds=(lo_t, hi_t),
            method="bounded",
            options={"xatol": 1e-12 + 1e-9 * (hi_t - lo_t)},
        )
        if np.isfinite(res.fun) and -res.fun > best:
            best, best_tau = float(-res.fun), float(res.x)
    return best, best_tau
