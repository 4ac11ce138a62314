"""Segment clearance: whether straight segments stay inside (or outside) a polygon, at a
margin from its boundary everywhere -- exact, vectorised over segments (the tests behind
:meth:`~ipp_opt.geometry.Polygon.segment_inside`, :meth:`~ipp_opt.geometry.Polygon.segment_outside`
and :func:`~ipp_opt.geometry.route`)."""

from __future__ import annotations

import numpy as np

from ipp_opt.geometry._base import (
    _CHUNK,
    BOUNDARY_TOL,
    _cross,
    _point_seg_dist,
    _seg_seg_dist,
)


def segments_clear(polygon, a: np.ndarray, b: np.ndarray, inside: bool, margin: float):
    """Which segments ``a[i] -> b[i]`` ((M, 2) each) lie inside (``inside=True``) or
    outside the polygon, at least ``margin`` (m, within :data:`BOUNDARY_TOL`) from its
    boundary everywhere. Vectorised over segments; (M,) bool."""
    m = a.shape[0]
    out = np.zeros(m, dtype=bool)
    if m == 0:
        return out
    v0, v1 = polygon._edges
    xmin, ymin, xmax, ymax = polygon.bounds
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    pad = margin + BOUNDARY_TOL
    far = (
        (lo[:, 0] > xmax + pad)
        | (hi[:, 0] < xmin - pad)
        | (lo[:, 1] > ymax + pad)
        | (hi[:, 1] < ymin - pad)
    )
    if not inside:  # clear of the bounding box (by >= margin on an axis) is clear
        out[far] = True
    # else: a segment outside the box is not inside (out stays False)
    todo = np.nonzero(~far)[0]
    step = max(1, _CHUNK // v0.shape[0])
    for s in range(0, todo.size, step):
        rows = todo[s : s + step]
        out[rows] = _clear_rows(polygon, a[rows], b[rows], inside, margin)
    return out


def _clear_rows(polygon, a, b, inside: bool, margin: float) -> np.ndarray:
    v0, v1 = polygon._edges
    m = a.shape[0]
    tol = BOUNDARY_TOL
    pad = max(margin, tol) + tol
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    elo, ehi = np.minimum(v0, v1), np.maximum(v0, v1)
    near = (
        (lo[:, None, 0] <= ehi[None, :, 0] + pad)
        & (hi[:, None, 0] >= elo[None, :, 0] - pad)
        & (lo[:, None, 1] <= ehi[None, :, 1] + pad)
        & (hi[:, None, 1] >= elo[None, :, 1] - pad)
    )
    r, k = np.nonzero(near)  # (segment, edge) pairs that may come within pad
    pa, pb, e0, e1 = a[r], b[r], v0[k], v1[k]
    if margin > tol:
        dmin = np.full(m, np.inf)
        np.minimum.at(dmin, r, _seg_seg_dist(pa, pb, e0, e1))
        ok = dmin >= margin - tol
        if ok.any():  # clear of the boundary: the whole segment is on a's side
            ok[ok] = polygon._inside_strict(a[ok]) == inside
        return ok
    d = pb - pa
    e = e1 - e0
    den = _cross(d, e)
    w = e0 - pa
    safe = np.where(den != 0, den, 1.0)
    t = _cross(w, e) / safe
    u = _cross(w, d) / safe
    dl = np.hypot(d[:, 0], d[:, 1])
    el = np.hypot(e[:, 0], e[:, 1])
    transversal = np.abs(den) > 1e-12 * dl * el
    proper = (
        transversal & (t * dl > tol) & ((1 - t) * dl > tol) & (u * el > tol) & ((1 - u) * el > tol)
    )
    ok = np.ones(m, dtype=bool)
    ok[r[proper]] = False  # crosses an edge's interior: points on both sides
    touching = np.zeros(m, dtype=bool)
    rest = ~proper & ok[r]
    touching[r[rest][_seg_seg_dist(pa[rest], pb[rest], e0[rest], e1[rest]) <= tol]] = True
    touching &= ok
    free = np.nonzero(ok & ~touching)[0]
    if free.size:  # never meets the boundary: one side, decided at the midpoint
        ok[free] = polygon._inside_strict(0.5 * (a[free] + b[free])) == inside
    for row in np.nonzero(touching)[0]:
        ok[row] = _clear_touching(polygon, a[row], b[row], inside)
    return ok


def _clear_touching(polygon, a: np.ndarray, b: np.ndarray, inside: bool) -> bool:
    """Exact side test of one segment that meets the boundary: split it where it
    meets the boundary, test each piece's midpoint."""
    v0, v1 = polygon._edges
    d = b - a
    dl = float(np.hypot(*d))
    if dl <= BOUNDARY_TOL:
        dist, ins = polygon._dist_inside(a[None])
        return bool(ins[0] == inside or dist[0] <= BOUNDARY_TOL)
    e = v1 - v0
    den = _cross(d[None], e)
    w = v0 - a
    safe = np.where(den != 0, den, 1.0)
    t = _cross(w, e) / safe
    u = _cross(w, d[None]) / safe
    el = np.hypot(e[:, 0], e[:, 1])
    slack = BOUNDARY_TOL / dl
    hit = (den != 0) & (t >= -slack) & (t <= 1 + slack)
    hit &= (u * el >= -BOUNDARY_TOL) & ((u - 1) * el <= BOUNDARY_TOL)
    ts = [0.0, 1.0, *t[hit].tolist()]
    # vertices on (or within tolerance of) the segment, e.g. collinear overlaps
    tv = ((v0 - a) @ d) / (dl * dl)
    near = _point_seg_dist(v0, a, b) <= BOUNDARY_TOL
    ts += tv[near].tolist()
    ts = np.unique(np.clip(ts, 0.0, 1.0))
    mids = 0.5 * (ts[:-1] + ts[1:])
    mids = mids[np.diff(ts) * dl > 1e-12]
    if mids.size == 0:
        mids = np.array([0.5])
    pts = a[None] + mids[:, None] * d[None]
    dist, ins = polygon._dist_inside(pts)
    on = dist <= BOUNDARY_TOL
    return bool(np.all(on | (ins == inside)))
