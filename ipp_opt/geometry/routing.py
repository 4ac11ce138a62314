"""Shortest clear routes through a region around no-fly zones: a visibility graph over
offset polygon vertices, Dijkstra on Euclidean lengths (:func:`route`)."""

from __future__ import annotations

import heapq
from collections.abc import Sequence

import numpy as np

from ipp_opt.geometry._base import BOUNDARY_TOL, _margin, _point
from ipp_opt.geometry.clearance import segments_clear
from ipp_opt.geometry.polygon import Polygon

ROUTE_EPS = 1e-6
"""Extra offset (m) of :func:`route`'s graph nodes beyond ``1.01 * margin``, so that
pieces between nodes pass strictly clear of the vertices they turn around."""


def _free_points(p: np.ndarray, region: Polygon | None, zones, margin) -> np.ndarray:
    """(N,) bool: points inside ``region`` by >= ``margin[0]`` and outside zone ``i`` by
    >= ``margin[1][i]``."""
    ok = np.ones(p.shape[0], dtype=bool)
    if region is not None:
        ok &= region.signed_distance(p) <= -margin[0] + BOUNDARY_TOL
    for z, m in zip(zones, margin[1], strict=True):
        ok &= z.signed_distance(p) >= m - BOUNDARY_TOL
    return ok


def route(
    a,
    b,
    region: Polygon | None,
    zones: Sequence[Polygon],
    margin: float = 0.0,
    zone_margins: Sequence[float] | None = None,
):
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
    zone_margins : sequence of float, metres, >= 0, optional
        Per zone, its own clearance instead of ``margin``.

    Returns
    -------
    (K, 2) array or None
        ``K >= 2`` points, ``a`` first and ``b`` last, every straight piece passing
        :meth:`Polygon.segment_inside` (region) and :meth:`Polygon.segment_outside`
        (zones) with their margins (the same tests, batched). ``[a, b]`` when the straight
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
    if zone_margins is None:
        zone_margins = [margin] * len(zones)
    if len(zone_margins) != len(zones):
        raise ValueError(
            f"zone_margins must hold one margin per zone ({len(zones)}), got {len(zone_margins)}"
        )
    m = (_margin(margin), [_margin(x) for x in zone_margins])
    ends = np.stack([pa, pb])
    if not np.all(_free_points(ends, region, zones, m)):
        return None
    if np.hypot(*(pb - pa)) <= BOUNDARY_TOL or _clear(pa[None], pb[None], region, zones, m)[0]:
        return np.stack([pa, pb])
    pts = _graph_nodes(ends, region, zones, m)
    if pts.shape[0] == 2:
        return None
    path = _shortest_path(pts, _visibility_edges(pts, region, zones, m))
    if path is None:
        return None
    out = pts[path].copy()
    out[0], out[-1] = pa, pb
    return out


def _clear(p, q, region: Polygon | None, zones, m) -> np.ndarray:
    """(M,) bool: which segments ``p[i] -> q[i]`` stay in ``region`` and out of every
    zone, clear of them by ``m = (region margin, [zone margins])`` (the region first,
    each zone only on the rows still clear)."""
    ok = np.ones(p.shape[0], dtype=bool)
    if region is not None:
        ok &= segments_clear(region, p, q, True, m[0])
    for z, mz in zip(zones, m[1], strict=True):
        rows = np.nonzero(ok)[0]
        if rows.size == 0:
            break
        ok[rows] = segments_clear(z, p[rows], q[rows], False, mz)
    return ok


def _graph_nodes(ends: np.ndarray, region: Polygon | None, zones, m) -> np.ndarray:
    """(N, 2) nodes of the visibility graph: the two ``ends`` first, then the region's
    reflex vertices offset inward and the zones' convex vertices offset outward (by
    ``1.01 * margin +`` :data:`ROUTE_EPS`, each polygon its own margin), those in the
    free space only."""
    nodes = [ends]
    if region is not None:
        reflex = region._turns < 0
        nodes.append(region.offset_vertices(-(1.01 * m[0] + ROUTE_EPS))[reflex])
    for z, mz in zip(zones, m[1], strict=True):
        convex = z._turns > 0
        nodes.append(z.offset_vertices(1.01 * mz + ROUTE_EPS)[convex])
    pts = np.concatenate(nodes)
    extra = _free_points(pts[2:], region, zones, m)
    return np.concatenate([ends, pts[2:][extra]])


def _visibility_edges(pts: np.ndarray, region: Polygon | None, zones, m) -> list:
    """Adjacency lists ``[(neighbour, length), ...]`` per node: every pair of nodes joined
    by a clear straight piece, except the two ends (already known not to be)."""
    n = pts.shape[0]
    i, j = np.triu_indices(n, k=1)
    keep = ~((i == 0) & (j == 1))
    i, j = i[keep], j[keep]
    ok = _clear(pts[i], pts[j], region, zones, m)
    i, j = i[ok], j[ok]
    w = np.hypot(*(pts[j] - pts[i]).T)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for u, v_, c in zip(i.tolist(), j.tolist(), w.tolist(), strict=True):
        adj[u].append((v_, c))
        adj[v_].append((u, c))
    return adj


def _shortest_path(pts: np.ndarray, adj: list) -> list[int] | None:
    """Node indices of the shortest path from node 0 to node 1 (Dijkstra), or ``None``
    when node 1 cannot be reached."""
    n = pts.shape[0]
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
    return path[::-1]
