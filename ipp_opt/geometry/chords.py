"""Horizontal chords of a polygon: the lanes of boustrophedon coverage."""

from __future__ import annotations

import numpy as np

from ipp_opt._validate import finite
from ipp_opt.geometry.polygon import Polygon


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
