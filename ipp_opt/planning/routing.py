"""Routing a path's knots around no-fly zones and inside a non-convex boundary.

The planner's path is the current position then the viewpoints, joined by
polynomials that stay close to the straight lines between the knots (after
densifying, very close).  Where a straight line between two knots leaves the
boundary or crosses a zone, :func:`route_knots` inserts the corners of the shortest
clear polyline (:func:`ipp_opt.geometry.route`, each polygon's clearance margin plus
:data:`~ipp_opt.constraints.ROUTE_SLACK_M` clear of it, or only its margin where the
slack leaves no route), with the altitude interpolated along it.  On the plain rectangle without
zones nothing is inserted and nothing is computed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ipp_opt.constraints import ROUTE_SLACK_M, NoFlyZone, Region


def needs_routing(constraints: Sequence) -> bool:
    """Whether straight lines between admissible knots can break a constraint."""
    for c in constraints:
        if isinstance(c, NoFlyZone):
            return True
        if isinstance(c, Region) and not (c.box or c.polygon.is_convex):
            return True
    return False


def admissible(points, constraints: Sequence) -> np.ndarray:
    """(N,) whether each point ((N, 3), m) may be a knot: over the boundary and
    outside every zone."""
    pts = np.asarray(points, float).reshape(-1, 3)
    ok = np.ones(len(pts), bool)
    for c in constraints:
        if c.kind == "geometric":
            ok &= c.admits(pts)
    return ok


def points_between(a, b, fractions, constraints: Sequence) -> np.ndarray:
    """(F, 3) points at ``fractions`` (each in (0, 1)) of the way from ``a`` to ``b``
    ((3,) m) along the shortest clear route (the straight line when it is clear, or no
    route exists), the altitude interpolated along it: intermediate viewpoints that
    keep out of zones and inside the boundary."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    f = np.asarray(fractions, float)
    line = a + (b - a) * f[:, None]
    if not needs_routing(constraints) or len(f) == 0:
        return line
    routed = route_knots(np.vstack([a, b]), constraints)
    if isinstance(routed, str):
        return line
    poly = routed[0]
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly[:, :2], axis=0), axis=1))])
    if d[-1] <= 0:
        return line
    s = f * d[-1]
    xy = np.column_stack([np.interp(s, d, poly[:, 0]), np.interp(s, d, poly[:, 1])])
    return np.column_stack([xy, a[2] + (b[2] - a[2]) * f])


def route_knots(
    knots, constraints: Sequence, slack: float = ROUTE_SLACK_M
) -> tuple[np.ndarray, np.ndarray] | str:
    """``(routed (K, 3) knots, (N,) index of each input knot in them)``, or a reason
    (str) why ``knots`` ((N, 3), m) cannot be routed: a knot within a zone's or the
    boundary's margin, or no clear route between two knots.  Routes keep each
    constraint's ``margin`` plus ``slack`` (m) from its polygon, or only the margin
    where that leaves no route."""
    knots = np.asarray(knots, float)
    index = np.arange(len(knots))
    if not needs_routing(constraints):
        return knots, index
    from ipp_opt.geometry import route

    bad = ~admissible(knots, constraints)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (
            f"knot {i} at {np.round(knots[i], 2).tolist()} is outside the boundary or in a "
            f"zone (with their margins)"
        )
    regions = [c for c in constraints if isinstance(c, Region)]
    zones = [c for c in constraints if isinstance(c, NoFlyZone)]
    region = regions[0].polygon if regions and not regions[0].box else None
    r_margin = regions[0].margin if region is not None else 0.0
    polys, z_margins = [z.polygon for z in zones], [z.margin for z in zones]
    out = [knots[:1]]
    for i in range(len(knots) - 1):
        a, b = knots[i], knots[i + 1]
        clear = all(z.clear(a, b) for z in zones) and all(r.clear(a, b) for r in regions)
        if not clear:
            for extra in (slack, 0.0):
                poly = route(
                    a[:2], b[:2], region, polys, r_margin + extra, [m + extra for m in z_margins]
                )
                if poly is not None:
                    break
            if poly is None:
                return f"no clear route from knot {i} to knot {i + 1}"
            inner = np.asarray(poly, float)[1:-1]
            if len(inner):
                step = np.linalg.norm(np.diff(poly, axis=0), axis=1)
                d = np.concatenate([[0.0], np.cumsum(step)])
                z = a[2] + (b[2] - a[2]) * d[1:-1] / d[-1]
                out.append(np.column_stack([inner, z]))
        index[i + 1] = sum(len(o) for o in out)
        out.append(knots[i + 1 : i + 2])
    return np.vstack(out), index
