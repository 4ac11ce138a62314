"""Shared pieces of :mod:`ipp_opt.geometry`: the boundary tolerance, input checks, and
point-segment and segment-segment distances (vectorised, pure numpy)."""

from __future__ import annotations

import numpy as np

from ipp_opt._validate import finite

BOUNDARY_TOL = 1e-9
"""Points within this distance (m) of a polygon's boundary are on it (inside the closed set)."""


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
