"""Planar geometry for fields and no-fly zones: simple polygons, routing, exact path checks.

Everything is in metres, in the field frame's horizontal plane (x east, y north), pure
numpy (no shapely). A :class:`Polygon` is a *closed* set: points within
:data:`BOUNDARY_TOL` of its boundary count as inside.  One module per concern:

* :mod:`~ipp_opt.geometry.polygon` -- :class:`Polygon` (validated simple polygon,
  counter-clockwise: point containment, signed distance, segment clearance tests,
  ear-clipping triangulation, miter offsets) and :func:`rectangle`;
* :mod:`~ipp_opt.geometry.clearance` -- the exact, vectorised segment clearance tests
  behind :meth:`Polygon.segment_inside` / :meth:`Polygon.segment_outside`;
* :mod:`~ipp_opt.geometry.chords` -- :func:`horizontal_chords` (boustrophedon lanes);
* :mod:`~ipp_opt.geometry.routing` -- :func:`route`, the shortest clear polyline through a
  region around no-fly zones (visibility graph over offset vertices, Dijkstra);
* :mod:`~ipp_opt.geometry.separation` -- :func:`separating_halfplane`, the max-margin line
  between a segment and a convex piece;
* :mod:`~ipp_opt.geometry.excursion` -- :func:`path_excursion`, the exact check that a
  piecewise-polynomial trajectory's horizontal path stays inside (or outside) a polygon:
  boundary crossings from the real roots of the edge-line polynomials, depth certified
  to ``tol_m``.

The names below are re-exported here, so ``from ipp_opt.geometry import Polygon`` keeps
working.  Layering: geometry builds on :mod:`ipp_opt.trajectory.polyops` only, never on
planning.
"""

from ipp_opt.geometry._base import BOUNDARY_TOL
from ipp_opt.geometry.chords import horizontal_chords
from ipp_opt.geometry.excursion import EXCURSION_TOL, path_excursion
from ipp_opt.geometry.polygon import Polygon, rectangle
from ipp_opt.geometry.routing import ROUTE_EPS, route
from ipp_opt.geometry.separation import separating_halfplane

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
