"""Simple polygons (:class:`Polygon`): validation, containment, signed distance,
segment clearance, ear-clipping triangulation, miter offsets; :func:`rectangle`."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ipp_opt._validate import finite, positive
from ipp_opt.geometry._base import (
    _CHUNK,
    BOUNDARY_TOL,
    _cross,
    _margin,
    _point,
    _point_seg_dist,
    _points,
    _seg_seg_dist,
)
from ipp_opt.geometry.clearance import segments_clear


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

    def segment_inside(self, a, b, margin: float = 0.0) -> bool:
        """Whether the straight segment ``a -> b`` ((2,) each, metres) lies in the closed
        polygon, at least ``margin`` (m, >= 0) from its boundary everywhere.

        With ``margin = 0`` the segment may touch or run along the boundary (closed set).
        Distances are compared with :data:`BOUNDARY_TOL` slack.
        """
        a, b = _point("a", a), _point("b", b)
        return bool(segments_clear(self, a[None], b[None], True, _margin(margin))[0])

    def segment_outside(self, a, b, margin: float = 0.0) -> bool:
        """Whether the straight segment ``a -> b`` ((2,) each, metres) lies in the closed
        complement of the polygon's interior, at least ``margin`` (m, >= 0) from the
        polygon everywhere (with :data:`BOUNDARY_TOL` slack)."""
        a, b = _point("a", a), _point("b", b)
        return bool(segments_clear(self, a[None], b[None], False, _margin(margin))[0])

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
            (which may self-intersect). It is not the distance set: outward at a convex
            vertex the true set at ``margin`` is rounded and lies inside the mitre, so the
            exact clearance checks (:func:`~ipp_opt.geometry.path_excursion` with
            ``margin_m``, ``segment_inside`` / ``segment_outside`` with ``margin``) test the
            distance itself, never this offset.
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
