"""Separating half-planes: the max-margin line between a segment and a convex piece
(the corridors of the constrained QP)."""

from __future__ import annotations

import numpy as np

from ipp_opt.geometry._base import BOUNDARY_TOL, _cross, _point, _points, _seg_seg_dist
from ipp_opt.geometry.polygon import Polygon


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, monotone chain; collinear points dropped)."""
    p = np.unique(points, axis=0)
    if p.shape[0] <= 2:
        return p

    def half(seq):
        out: list[np.ndarray] = []
        for q in seq:
            while len(out) >= 2 and _cross(out[-1] - out[-2], q - out[-2]) <= 0:
                out.pop()
            out.append(q)
        return out

    lower = half(p)
    upper = half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def separating_halfplane(p, q, piece):
    """Max-margin line between a segment and a convex polygon that do not intersect.

    Parameters
    ----------
    p, q : (2,) array-like, metres
        The segment ``p -> q``.
    piece : (M, 2) array-like or Polygon, metres
        A convex polygon's vertices in order (``M >= 1``; fewer than 3, or collinear,
        describe a point or a segment).

    Returns
    -------
    (n, c) or None
        ``n`` (2,) unit normal and ``c`` (m) with ``n @ x <= c`` for every point of the
        segment and ``n @ x >= c`` for every point of the piece; the line lies midway
        between the two sets' closest points (the largest margin). ``None`` if they
        intersect (touching included, within :data:`BOUNDARY_TOL`).

    Raises
    ------
    ValueError
        ``piece`` is not convex (with 3 or more vertices in order).
    """
    pp, qq = _point("p", p), _point("q", q)
    verts = piece.vertices if isinstance(piece, Polygon) else _points("piece", piece)
    if verts.shape[0] >= 3 and not isinstance(piece, Polygon):
        e = np.roll(verts, -1, axis=0) - verts
        t = _cross(e, np.roll(e, -1, axis=0))
        big = np.max(np.abs(t)) if t.size else 0.0
        if np.any(t > 1e-12 * big) and np.any(t < -1e-12 * big):
            raise ValueError("piece must be a convex polygon (vertices in order), it is not")
    elif isinstance(piece, Polygon) and not piece.is_convex:
        raise ValueError(f"piece ({piece.name}) must be a convex polygon, it is not")
    h = _hull(verts)
    m = h.shape[0]
    # the piece contains an end of the segment?
    if m >= 3:
        e = np.roll(h, -1, axis=0) - h
        for x in (pp, qq):
            if np.all(_cross(e, x - h) >= -BOUNDARY_TOL * np.hypot(e[:, 0], e[:, 1])):
                return None
    # closest pair between disjoint convex sets: a vertex of one and an edge of the other
    h1 = np.roll(h, -1, axis=0) if m >= 2 else h
    cands = []
    for x in (pp, qq):  # segment ends against the piece's edges
        v = h1 - h
        vv = np.sum(v * v, axis=1)
        u = np.clip(((x - h) * v).sum(axis=1) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
        y = h + u[:, None] * v
        k = int(np.argmin(np.sum((y - x) ** 2, axis=1)))
        cands.append((x, y[k]))
    d = qq - pp
    dd = float(d @ d)
    u = np.clip(((h - pp) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(m)
    xs = pp[None] + u[:, None] * d[None]
    k = int(np.argmin(np.sum((xs - h) ** 2, axis=1)))
    cands.append((xs[k], h[k]))
    dists = [float(np.hypot(*(y - x))) for x, y in cands]
    best = int(np.argmin(dists))
    if m >= 2 and np.any(_seg_seg_dist(pp, qq, h, h1) <= BOUNDARY_TOL):
        return None
    if dists[best] <= BOUNDARY_TOL:
        return None
    x, y = cands[best]
    n = (y - x) / dists[best]
    c = float(n @ (0.5 * (x + y)))
    return n, c
