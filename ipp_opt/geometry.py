"""Planar geometry for fields and no-fly zones: simple polygons, routing, exact path checks.

Everything is in metres, in the field frame's horizontal plane (x east, y north), pure
numpy (no shapely). A :class:`Polygon` is a *closed* set: points within
:data:`BOUNDARY_TOL` of its boundary count as inside.

* :class:`Polygon` -- validated simple polygon (counter-clockwise), point containment,
  signed distance, segment clearance tests, ear-clipping triangulation, miter offsets.
* :func:`rectangle`, :func:`horizontal_chords` -- field outlines and boustrophedon lanes.
* :func:`route` -- shortest clear polyline through a region around no-fly zones
  (visibility graph over offset vertices, Dijkstra).
* :func:`separating_halfplane` -- max-margin line between a segment and a convex piece.
* :func:`path_excursion` -- exact check that a piecewise-polynomial trajectory's
  horizontal path stays inside (or outside) a polygon: boundary crossings from the real
  roots of the edge-line polynomials, depth certified to ``tol_m``.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ipp_opt._validate import finite, positive
from ipp_opt.trajectory.polyops import bernstein_matrix, eval_rows, unit_interval_candidates

__all__ = [
    "BOUNDARY_TOL",
    "EXCURSION_TOL",
    "ROUTE_EPS",
    "Polygon",
    "horizontal_chords",
    "path_excursion",
    "rectangle",
    "route",
    "separating_halfplane",
]

BOUNDARY_TOL = 1e-9
"""Points within this distance (m) of a polygon's boundary are on it (inside the closed set)."""

EXCURSION_TOL = BOUNDARY_TOL
""":func:`path_excursion` reports depths above this (m) only: a path within it of the
boundary touches the closed set, it does not leave it."""

ROUTE_EPS = 1e-6
"""Extra offset (m) of :func:`route`'s graph nodes beyond ``1.01 * margin``, so that
pieces between nodes pass strictly clear of the vertices they turn around."""

_CHUNK = 200_000  # (points x edges) elements per vectorised block


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _points(name: str, xy) -> np.ndarray:
    """``xy`` as a finite (N, 2) float array ((2,) becomes (1, 2))."""
    try:
        p = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers of shape (N, 2) or (2,), got {xy!r}") from None
    if p.shape == (2,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2) or (2,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {p.tolist() if p.size <= 8 else 'NaN/inf'}")
    return p


def _point(name: str, xy) -> np.ndarray:
    """``xy`` as a finite (2,) float array."""
    try:
        p = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 2 numbers, got {xy!r}") from None
    if p.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {p.tolist()}")
    return p


def _margin(value, name: str = "margin") -> float:
    m = finite(name, value)
    if m < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return m


def _point_seg_dist(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to segments ``q0 -> q1`` (broadcast, (..., 2) -> (...))."""
    v = q1 - q0
    w = p - q0
    vv = np.sum(v * v, axis=-1)
    u = np.sum(w * v, axis=-1) / np.where(vv > 0, vv, 1.0)
    u = np.clip(np.where(vv > 0, u, 0.0), 0.0, 1.0)
    r = w - u[..., None] * v
    return np.sqrt(np.sum(r * r, axis=-1))


def _seg_seg_dist(a, b, e0, e1) -> np.ndarray:
    """Distance between segments ``a -> b`` and ``e0 -> e1`` (broadcast, (..., 2) -> (...))."""
    d = np.minimum(
        np.minimum(_point_seg_dist(a, e0, e1), _point_seg_dist(b, e0, e1)),
        np.minimum(_point_seg_dist(e0, a, b), _point_seg_dist(e1, a, b)),
    )
    o1 = _cross(b - a, e0 - a)
    o2 = _cross(b - a, e1 - a)
    o3 = _cross(e1 - e0, a - e0)
    o4 = _cross(e1 - e0, b - e0)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    return np.where(proper, 0.0, d)


@dataclass(frozen=True, eq=False)
class Polygon:
    """A simple polygon in the horizontal plane, a closed set.

    Parameters
    ----------
    vertices : array-like of shape (P, 2), metres
        ``P >= 3`` finite vertices in order (either orientation, not closed: a repeated
        closing vertex and consecutive duplicates are dropped). Stored as a read-only
        (P, 2) float copy, counter-clockwise.
    name : str
        Used in error messages, e.g. ``"field.boundary"``, ``"field.no_fly[1]"``.

    Raises
    ------
    ValueError
        Naming ``name``: wrong shape, fewer than 3 distinct vertices, non-finite
        values, zero or near-zero area (collinear or coincident vertices), or a
        self-intersecting (non-simple) outline.
    """

    vertices: np.ndarray
    name: str = "polygon"

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str):
            raise ValueError(f"Polygon name must be a string, got {name!r}")
        raw = self.vertices
        if isinstance(raw, Polygon):
            raw = raw.vertices
        try:
            v = np.array(raw, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name}: vertices must be numbers of shape (P, 2), got {raw!r}"
            ) from None
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"{name}: vertices must have shape (P, 2), got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            bad = int(np.argmax(~np.all(np.isfinite(v), axis=1)))
            raise ValueError(f"{name}: vertices must be finite, vertex {bad} is {v[bad].tolist()}")
        if v.shape[0] >= 1:
            scale = float(np.max(np.abs(v))) + 1.0
            dup = 1e-12 * scale
            keep = [0]
            for i in range(1, v.shape[0]):
                if np.hypot(*(v[i] - v[keep[-1]])) > dup:
                    keep.append(i)
            if len(keep) > 1 and np.hypot(*(v[keep[-1]] - v[0])) <= dup:
                keep.pop()
            v = v[keep]
        p = v.shape[0]
        if p < 3:
            raise ValueError(
                f"{name}: a polygon needs at least 3 distinct vertices, got {p} ({v.tolist()})"
            )
        nxt = np.roll(v, -1, axis=0)
        signed = 0.5 * float(np.sum(_cross(v, nxt)))
        span = v.max(axis=0) - v.min(axis=0)
        diag2 = float(span @ span)
        sv = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
        if sv[1] <= 1e-12 * sv[0]:
            raise ValueError(
                f"{name}: polygon has zero area (all {p} vertices are collinear: {v.tolist()})"
            )
        _check_simple(v, name)
        if abs(signed) <= 1e-12 * diag2:
            raise ValueError(f"{name}: polygon has near-zero area ({abs(signed):.3g} m^2)")
        if signed < 0:
            v = v[::-1].copy()
        v = np.ascontiguousarray(v)
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)

    # ------------------------------------------------------------------ properties

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``P``."""
        return int(self.vertices.shape[0])

    @cached_property
    def area(self) -> float:
        """Area, m² (positive)."""
        v = self.vertices
        return 0.5 * float(np.sum(_cross(v, np.roll(v, -1, axis=0))))

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)``, metres."""
        lo = self.vertices.min(axis=0)
        hi = self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    @cached_property
    def _turns(self) -> np.ndarray:
        """(P,) cross products of incoming and outgoing edge at each vertex (> 0 convex)."""
        v = self.vertices
        return _cross(v - np.roll(v, 1, axis=0), np.roll(v, -1, axis=0) - v)

    @cached_property
    def is_convex(self) -> bool:
        """No reflex vertex (collinear vertices allowed)."""
        t = self._turns
        return bool(np.all(t >= -1e-12 * (np.max(np.abs(t)) + 1e-300)))

    @cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Edge starts and ends, (P, 2) each: edge ``i`` runs from vertex ``i`` to ``i + 1``."""
        v = self.vertices
        return v, np.roll(v, -1, axis=0)

    @cached_property
    def _lines(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per edge: unit direction (P, 2), outward unit normal (P, 2), ``n . v0`` (P,),
        length (P,)."""
        v0, v1 = self._edges
        d = v1 - v0
        length = np.hypot(d[:, 0], d[:, 1])
        t = d / length[:, None]
        n = np.stack([t[:, 1], -t[:, 0]], axis=1)  # right of a CCW edge is outside
        return t, n, np.sum(n * v0, axis=1), length

    # ------------------------------------------------------------------ points

    def _dist_inside(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the boundary and strict (crossing-number) inside, (N,) each."""
        v0, v1 = self._edges
        n = p.shape[0]
        dist = np.empty(n)
        inside = np.empty(n, dtype=bool)
        dy = v1[:, 1] - v0[:, 1]
        slope = (v1[:, 0] - v0[:, 0]) / np.where(dy != 0, dy, 1.0)
        step = max(1, _CHUNK // v0.shape[0])
        for lo in range(0, n, step):
            q = p[lo : lo + step]
            dist[lo : lo + step] = np.min(_point_seg_dist(q[:, None, :], v0, v1), axis=1)
            y = q[:, 1:2]
            straddle = (v0[None, :, 1] > y) != (v1[None, :, 1] > y)
            xint = v0[None, :, 0] + (y - v0[None, :, 1]) * slope[None, :]
            crosses = straddle & (q[:, 0:1] < xint)
            inside[lo : lo + step] = (np.count_nonzero(crosses, axis=1) % 2) == 1
        return dist, inside

    def _inside_strict(self, p: np.ndarray) -> np.ndarray:
        """(N,) bool: crossing-number (even-odd) inside test, no boundary tolerance."""
        v0, v1 = self._edges
        dy = v1[:, 1] - v0[:, 1]
        slope = (v1[:, 0] - v0[:, 0]) / np.where(dy != 0, dy, 1.0)
        out = np.empty(p.shape[0], dtype=bool)
        step = max(1, _CHUNK // v0.shape[0])
        for lo in range(0, p.shape[0], step):
            q = p[lo : lo + step]
            y = q[:, 1:2]
            straddle = (v0[None, :, 1] > y) != (v1[None, :, 1] > y)
            xint = v0[None, :, 0] + (y - v0[None, :, 1]) * slope[None, :]
            out[lo : lo + step] = (np.count_nonzero(straddle & (q[:, 0:1] < xint), axis=1) % 2) == 1
        return out

    def contains(self, xy) -> np.ndarray:
        """Which points lie in the closed polygon.

        Parameters
        ----------
        xy : (N, 2) or (2,) array-like, metres

        Returns
        -------
        (N,) bool array
            True inside or within :data:`BOUNDARY_TOL` of the boundary; ``(1,)`` for a
            single (2,) point.
        """
        p = _points("xy", xy)
        dist, inside = self._dist_inside(p)
        return inside | (dist <= BOUNDARY_TOL)

    def signed_distance(self, xy) -> np.ndarray:
        """Signed distance to the boundary.

        Parameters
        ----------
        xy : (N, 2) or (2,) array-like, metres

        Returns
        -------
        (N,) array, metres
            Negative inside, positive outside, 0 on the boundary.
        """
        p = _points("xy", xy)
        dist, inside = self._dist_inside(p)
        return np.where(inside, -dist, dist)

    # ------------------------------------------------------------------ segments

    def _segments_clear(self, a: np.ndarray, b: np.ndarray, inside: bool, margin: float):
        """Which segments ``a[i] -> b[i]`` ((M, 2) each) lie inside (``inside=True``) or
        outside the polygon, at least ``margin`` (m, within :data:`BOUNDARY_TOL`) from its
        boundary everywhere. Vectorised over segments; (M,) bool."""
        m = a.shape[0]
        out = np.zeros(m, dtype=bool)
        if m == 0:
            return out
        v0, v1 = self._edges
        xmin, ymin, xmax, ymax = self.bounds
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
            out[rows] = self._clear_rows(a[rows], b[rows], inside, margin)
        return out

    def _clear_rows(self, a, b, inside: bool, margin: float) -> np.ndarray:
        v0, v1 = self._edges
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
                ok[ok] = self._inside_strict(a[ok]) == inside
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
            transversal
            & (t * dl > tol)
            & ((1 - t) * dl > tol)
            & (u * el > tol)
            & ((1 - u) * el > tol)
        )
        ok = np.ones(m, dtype=bool)
        ok[r[proper]] = False  # crosses an edge's interior: points on both sides
        touching = np.zeros(m, dtype=bool)
        rest = ~proper & ok[r]
        touching[r[rest][_seg_seg_dist(pa[rest], pb[rest], e0[rest], e1[rest]) <= tol]] = True
        touching &= ok
        free = np.nonzero(ok & ~touching)[0]
        if free.size:  # never meets the boundary: one side, decided at the midpoint
            ok[free] = self._inside_strict(0.5 * (a[free] + b[free])) == inside
        for row in np.nonzero(touching)[0]:
            ok[row] = self._clear_touching(a[row], b[row], inside)
        return ok

    def _clear_touching(self, a: np.ndarray, b: np.ndarray, inside: bool) -> bool:
        """Exact side test of one segment that meets the boundary: split it where it
        meets the boundary, test each piece's midpoint."""
        v0, v1 = self._edges
        d = b - a
        dl = float(np.hypot(*d))
        if dl <= BOUNDARY_TOL:
            dist, ins = self._dist_inside(a[None])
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
        dist, ins = self._dist_inside(pts)
        on = dist <= BOUNDARY_TOL
        return bool(np.all(on | (ins == inside)))

    def segment_inside(self, a, b, margin: float = 0.0) -> bool:
        """Whether the straight segment ``a -> b`` ((2,) each, metres) lies in the closed
        polygon, at least ``margin`` (m, >= 0) from its boundary everywhere.

        With ``margin = 0`` the segment may touch or run along the boundary (closed set).
        Distances are compared with :data:`BOUNDARY_TOL` slack.
        """
        a, b = _point("a", a), _point("b", b)
        return bool(self._segments_clear(a[None], b[None], True, _margin(margin))[0])

    def segment_outside(self, a, b, margin: float = 0.0) -> bool:
        """Whether the straight segment ``a -> b`` ((2,) each, metres) lies in the closed
        complement of the polygon's interior, at least ``margin`` (m, >= 0) from the
        polygon everywhere (with :data:`BOUNDARY_TOL` slack)."""
        a, b = _point("a", a), _point("b", b)
        return bool(self._segments_clear(a[None], b[None], False, _margin(margin))[0])

    # ------------------------------------------------------------------ construction helpers

    def triangles(self) -> np.ndarray:
        """Ear-clipping triangulation, valid for non-convex simple polygons.

        Returns
        -------
        (P - 2, 3, 2) array, metres
            Counter-clockwise triangles whose areas sum to :attr:`area` (a triangle
            may be degenerate, of zero area, where vertices are collinear).
        """
        v = self.vertices
        idx = list(range(v.shape[0]))
        scale = float(np.max(np.abs(v))) + 1.0
        eps = 1e-12 * scale * scale
        tris = []
        start = 0
        while len(idx) > 3:
            n = len(idx)
            pts = v[idx]
            prev = np.roll(pts, 1, axis=0)
            nxt = np.roll(pts, -1, axis=0)
            turn = _cross(pts - prev, nxt - pts)
            blockers = np.nonzero(turn <= eps)[0]
            ear = -1
            for j in range(n):
                k = (start + j) % n
                if turn[k] <= eps:
                    continue
                own = (blockers == (k - 1) % n) | (blockers == k) | (blockers == (k + 1) % n)
                cand = blockers[~own]
                if cand.size:
                    q = pts[cand]
                    a, b, c = prev[k], pts[k], nxt[k]
                    inside = (
                        (_cross(b - a, q - a) >= -eps)
                        & (_cross(c - b, q - b) >= -eps)
                        & (_cross(a - c, q - c) >= -eps)
                    )
                    if inside.any():
                        continue
                ear = k
                break
            if ear < 0:  # only degenerate (collinear) vertices left to clip
                ear = int(np.argmin(np.abs(turn)))
            tris.append([prev[ear], pts[ear], nxt[ear]])
            del idx[ear]
            start = ear % len(idx)
        tris.append(v[idx])
        return np.array(tris, dtype=float).reshape(-1, 3, 2)

    def offset_vertices(self, margin: float) -> np.ndarray:
        """Vertices moved along their angle bisectors (miter offset).

        Parameters
        ----------
        margin : float, metres
            Outward if positive, inward if negative.

        Returns
        -------
        (P, 2) array, metres
            Vertex ``i`` moved to the point at signed distance ``margin`` from the lines
            of both adjacent edges (``|margin| / sin(angle / 2)`` from the vertex, so far
            away at sharp vertices). Meant for routing waypoints, not as an offset polygon
            (which may self-intersect).
        """
        m = finite("margin", margin)
        _, n, _, _ = self._lines
        n_in = np.roll(n, 1, axis=0)  # normal of the edge ending at vertex i
        s = n_in + n
        denom = 1.0 + np.sum(n_in * n, axis=1)
        return self.vertices + m * s / denom[:, None]


def _check_simple(v: np.ndarray, name: str) -> None:
    """Raise unless the closed outline through ``v`` ((P, 2), no duplicates) is simple."""
    p = v.shape[0]
    v1 = np.roll(v, -1, axis=0)
    span = v.max(axis=0) - v.min(axis=0)
    tol = 1e-12 * float(np.hypot(*span))
    # adjacent edges i-1, i fold back onto each other (a spike)
    ein = v - np.roll(v, 1, axis=0)
    eout = v1 - v
    turn = _cross(ein, eout)
    fold = (np.abs(turn) <= tol * np.hypot(ein[:, 0], ein[:, 1])) & (np.sum(ein * eout, axis=1) < 0)
    if fold.any():
        i = int(np.argmax(fold))
        raise ValueError(
            f"{name}: polygon is not simple: the outline folds back on itself at vertex {i} "
            f"{v[i].tolist()}"
        )
    if p <= 3:
        return
    i, j = np.triu_indices(p, k=2)
    keep = ~((i == 0) & (j == p - 1))  # edges 0 and P-1 are adjacent
    i, j = i[keep], j[keep]
    step = max(1, _CHUNK)
    for lo in range(0, i.size, step):
        ii, jj = i[lo : lo + step], j[lo : lo + step]
        d = _seg_seg_dist(v[ii], v1[ii], v[jj], v1[jj])
        bad = d <= tol
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(
                f"{name}: polygon is self-intersecting (not simple): edge {ii[k]} "
                f"{v[ii[k]].tolist()}->{v1[ii[k]].tolist()} meets edge {jj[k]} "
                f"{v[jj[k]].tolist()}->{v1[jj[k]].tolist()}"
            )


def rectangle(size_x, size_y, name: str = "field.boundary") -> Polygon:
    """The rectangle ``[0, size_x] x [0, size_y]`` (metres, both > 0) as a :class:`Polygon`."""
    sx = positive("size_x", size_x)
    sy = positive("size_y", size_y)
    return Polygon(np.array([[0.0, 0.0], [sx, 0.0], [sx, sy], [0.0, sy]]), name=name)


def horizontal_chords(polygon: Polygon, y) -> np.ndarray:
    """Where the horizontal line at height ``y`` lies in the closed polygon.

    Parameters
    ----------
    polygon : Polygon
    y : float, metres

    Returns
    -------
    (K, 2) array, metres
        Sorted, disjoint ``[x0, x1]`` intervals of positive length (isolated touching
        points are dropped; stretches along horizontal edges are included, the set being
        closed). ``(0, 2)`` when the line misses the polygon.
    """
    if not isinstance(polygon, Polygon):
        raise ValueError(f"polygon must be a Polygon, got {type(polygon).__name__}")
    yv = finite("y", y)
    v0, v1 = polygon._edges
    y0, y1 = v0[:, 1], v1[:, 1]
    ylo, yhi = np.minimum(y0, y1), np.maximum(y0, y1)
    meets = (ylo <= yv) & (yhi >= yv)
    if not meets.any():
        return np.zeros((0, 2))
    flat = meets & (y0 == y1)
    slant = meets & (y0 != y1)
    dy = np.where(slant, y1 - y0, 1.0)
    xs = v0[:, 0] + (yv - y0) * (v1[:, 0] - v0[:, 0]) / dy
    xs = np.concatenate([xs[slant], v0[flat, 0], v1[flat, 0]])
    xs = np.unique(xs)
    if xs.size < 2:
        return np.zeros((0, 2))
    mids = 0.5 * (xs[:-1] + xs[1:])
    inside = polygon.contains(np.stack([mids, np.full_like(mids, yv)], axis=1))
    inside &= np.diff(xs) > 0
    chords = []
    for k in np.nonzero(inside)[0]:
        if chords and chords[-1][1] == xs[k]:
            chords[-1][1] = xs[k + 1]
        else:
            chords.append([xs[k], xs[k + 1]])
    return np.array(chords, dtype=float).reshape(-1, 2)


# ---------------------------------------------------------------------- routing


def _free_points(p: np.ndarray, region: Polygon | None, zones, margin: float) -> np.ndarray:
    """(N,) bool: points inside ``region`` and outside every zone, each by >= ``margin``."""
    ok = np.ones(p.shape[0], dtype=bool)
    if region is not None:
        ok &= region.signed_distance(p) <= -margin + BOUNDARY_TOL
    for z in zones:
        ok &= z.signed_distance(p) >= margin - BOUNDARY_TOL
    return ok


def route(a, b, region: Polygon | None, zones: Sequence[Polygon], margin: float = 0.0):
    """Shortest clear polyline from ``a`` to ``b`` through ``region`` around ``zones``.

    Parameters
    ----------
    a, b : (2,) array-like, metres
        Start and end.
    region : Polygon or None
        Where the path must stay (``None``: unbounded).
    zones : sequence of Polygon
        Where it must not go (no-fly zones).
    margin : float, metres, >= 0
        Clearance from the region's boundary and from every zone.

    Returns
    -------
    (K, 2) array or None
        ``K >= 2`` points, ``a`` first and ``b`` last, every straight piece passing
        :meth:`Polygon.segment_inside` (region) and :meth:`Polygon.segment_outside`
        (zones) with ``margin`` (the same tests, batched). ``[a, b]`` when the straight
        segment is clear; ``None`` when no route exists (``a`` or ``b`` not in the free
        space, or no connection).

    Notes
    -----
    Visibility graph over ``a``, ``b``, the region's reflex vertices offset inward and
    the zones' convex vertices offset outward (miter, by ``1.01 * margin +``
    :data:`ROUTE_EPS`), Dijkstra on Euclidean lengths. Shortest among polylines through
    those nodes: exactly shortest for ``margin = 0`` up to ``ROUTE_EPS``; with a margin
    the true optimum rounds the corners, this one cuts them at the miter points.
    """
    pa, pb = _point("a", a), _point("b", b)
    if region is not None and not isinstance(region, Polygon):
        raise ValueError(f"region must be a Polygon or None, got {type(region).__name__}")
    zones = list(zones)
    for i, z in enumerate(zones):
        if not isinstance(z, Polygon):
            raise ValueError(f"zones[{i}] must be a Polygon, got {type(z).__name__}")
    m = _margin(margin)
    ends = np.stack([pa, pb])
    if not np.all(_free_points(ends, region, zones, m)):
        return None

    def clear(p, q):
        ok = np.ones(p.shape[0], dtype=bool)
        if region is not None:
            ok &= region._segments_clear(p, q, True, m)
        for z in zones:
            rows = np.nonzero(ok)[0]
            if rows.size == 0:
                break
            ok[rows] = z._segments_clear(p[rows], q[rows], False, m)
        return ok

    if np.hypot(*(pb - pa)) <= BOUNDARY_TOL or clear(pa[None], pb[None])[0]:
        return np.stack([pa, pb])
    off = 1.01 * m + ROUTE_EPS
    nodes = [ends]
    if region is not None:
        reflex = region._turns < 0
        nodes.append(region.offset_vertices(-off)[reflex])
    for z in zones:
        convex = z._turns > 0
        nodes.append(z.offset_vertices(off)[convex])
    pts = np.concatenate(nodes)
    extra = _free_points(pts[2:], region, zones, m)
    pts = np.concatenate([ends, pts[2:][extra]])
    n = pts.shape[0]
    if n == 2:
        return None
    i, j = np.triu_indices(n, k=1)
    keep = ~((i == 0) & (j == 1))
    i, j = i[keep], j[keep]
    ok = clear(pts[i], pts[j])
    i, j = i[ok], j[ok]
    w = np.hypot(*(pts[j] - pts[i]).T)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for u, v_, c in zip(i.tolist(), j.tolist(), w.tolist(), strict=True):
        adj[u].append((v_, c))
        adj[v_].append((u, c))
    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    done = np.zeros(n, dtype=bool)
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == 1:
            break
        for v_, c in adj[u]:
            nd = d + c
            if nd < dist[v_]:
                dist[v_] = nd
                prev[v_] = u
                heapq.heappush(heap, (nd, v_))
    if not np.isfinite(dist[1]):
        return None
    path = [1]
    while path[-1] != 0:
        path.append(int(prev[path[-1]]))
    out = pts[path[::-1]].copy()
    out[0], out[-1] = pa, pb
    return out


# ---------------------------------------------------------------------- separation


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


# ---------------------------------------------------------------------- trajectory checks


def path_excursion(trajectory, polygon: Polygon, keep: str, tol_m: float = 1e-3):
    """How far a trajectory's horizontal path goes to the wrong side of a polygon.

    Parameters
    ----------
    trajectory : ipp_opt.trajectory.Trajectory
        Piecewise polynomial in 3-D; only x and y are checked.
    polygon : Polygon
    keep : {"inside", "outside"}
        ``"inside"`` for a field boundary, ``"outside"`` for a no-fly zone.
    tol_m : float, metres, > 0
        Accuracy of the returned depth.

    Returns
    -------
    depth_m : float
        The largest distance by which the xy path leaves the closed polygon
        (``keep="inside"``) or enters its interior (``"outside"``); 0.0 if it never does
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
    a path that only touches the boundary has no wrong-side interval. On wrong-side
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
    sgn = 1.0 if keep == "inside" else -1.0  # wrong-side depth = sgn * signed distance
    c = np.ascontiguousarray(trajectory.coeffs[:, :, :2])  # (S, C, 2)
    n_seg, n_c, _ = c.shape
    tdir, nrm, cline, length = polygon._lines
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
    seg = np.concatenate(cuts_s)
    tau = np.concatenate(cuts_t)
    order = np.lexsort((tau, seg))
    seg, tau = seg[order], tau[order]
    same = seg[1:] == seg[:-1]
    t0, t1, s_iv = tau[:-1][same], tau[1:][same], seg[:-1][same]
    nonzero = t1 - t0 > 1e-14
    t0, t1, s_iv = t0[nonzero], t1[nonzero], s_iv[nonzero]
    mid = 0.5 * (t0 + t1)
    pm = _eval_segments(c, s_iv, mid)
    wrong = sgn * polygon.signed_distance(pm) > -BOUNDARY_TOL
    if not wrong.any():
        return 0.0, math.nan
    speed = trajectory.max_speed() * trajectory.segment_times  # max |dp/dτ| bound, m
    best, best_s, best_tau = -math.inf, -1, math.nan
    for s, a, b in zip(s_iv[wrong].tolist(), t0[wrong].tolist(), t1[wrong].tolist(), strict=True):
        depth, where = _interval_depth(c[s], a, b, float(speed[s]), tol, sgn, polygon)
        if depth > best:
            best, best_s, best_tau = depth, s, where
    if best <= EXCURSION_TOL:
        return 0.0, math.nan
    t = float(trajectory.knot_times[best_s] + best_tau * trajectory.segment_times[best_s])
    return float(best), t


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


def _interval_depth(cs, a, b, lip, tol, sgn, polygon) -> tuple[float, float]:
    """Certified maximum of ``g(τ) = sgn * signed_distance(p(τ))`` on ``[a, b]``.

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
        return sgn * polygon.signed_distance(_eval_one(cs, taus))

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
