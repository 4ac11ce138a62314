"""The multiresolution lattice of candidate viewpoints (seed Fig. 2a)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ipp_opt.constraints import ROUTE_SLACK_M
from ipp_opt.field import FieldSpec
from ipp_opt.planning.routing import points_between
from ipp_opt.sensor import Camera


@dataclass(frozen=True)
class Lattice:
    """Levels of regular grids of viewpoints, from low to high altitude.

    Level ``i`` holds ``counts[i]`` points (a perfect square, ``k x k``; before points
    are dropped for the clearance and added by :func:`fill_unseen`) at
    ``altitudes[i]`` metres, spread evenly over the field inset by half the
    footprint at that altitude (the centre only where the footprint is wider
    than the field).  Most points sit low, where images are sharp; one sits on
    top, where one image sees much of the field.

    On a polygon field the levels spread over the boundary's bounding box.  On every
    field, viewpoints whose (x, y) does not keep the field's clearance
    (``field.clearance_m``, a zone's own) plus
    :data:`~ipp_opt.constraints.ROUTE_SLACK_M` from the boundary and every no-fly zone
    are dropped (a level may lose every point; the lattice may not).  On the seed's
    rectangle with the default 1 m clearance every point is kept (the lowest level sits
    half a footprint, 4.6 m, inside the edges).

    The default altitudes bracket where one image brings most information on a
    fresh map (about 18-20 m with the default classifier, docs/sensor_model.md)
    and stay below the altitude where the classifier stops discriminating
    (about 34.5 m).
    """

    altitudes: tuple[float, ...] = (8.0, 14.0, 20.0, 26.0)
    counts: tuple[int, ...] = (16, 9, 4, 1)

    def __post_init__(self):
        alts = tuple(float(a) for a in self.altitudes)
        counts = tuple(self.counts)
        if len(alts) == 0 or len(alts) != len(counts):
            raise ValueError(
                f"lattice.altitudes and lattice.counts must be non-empty and of equal length, "
                f"got {len(alts)} and {len(counts)}"
            )
        for i, a in enumerate(alts):
            if not math.isfinite(a) or a <= 0:
                raise ValueError(f"lattice.altitudes[{i}] must be a positive number, got {a!r}")
        if any(b <= a for a, b in zip(alts, alts[1:], strict=False)):
            raise ValueError(f"lattice.altitudes must increase, got {alts}")
        for i, n in enumerate(counts):
            k = math.isqrt(int(n)) if isinstance(n, int | np.integer) and n > 0 else -1
            if k < 1 or k * k != n:
                raise ValueError(f"lattice.counts[{i}] must be a perfect square >= 1, got {n!r}")
        object.__setattr__(self, "altitudes", alts)
        object.__setattr__(self, "counts", tuple(int(n) for n in counts))

    def points(self, field: FieldSpec, camera: Camera) -> np.ndarray:
        """(M, 3) array of viewpoints, metres (x, y, altitude), level by level: the
        :meth:`grid` without the points that miss the clearance, with
        :func:`fill_unseen`'s."""
        grid = self.grid(field, camera)
        kept = _kept(
            field, grid, f"altitudes {self.altitudes}, counts {self.counts}",
            "use more points per level",
        )  # fmt: skip
        return fill_unseen(field, camera, grid, kept, self.altitudes)

    def grid(self, field: FieldSpec, camera: Camera) -> np.ndarray:
        """(N, 3) m: the levels' grids over the field (its boundary's bounding box),
        before any point is dropped or added."""
        if field.boundary is None:
            x0, y0, x1, y1 = 0.0, 0.0, field.size_x, field.size_y
        else:
            x0, y0, x1, y1 = (float(v) for v in field.region.bounds)
        out = []
        for h, n in zip(self.altitudes, self.counts, strict=True):
            k = math.isqrt(n)
            hx, hy = (float(v) for v in camera.half_extent(h))
            if field.boundary is None:  # the rectangle's arithmetic, exactly as it was
                xs = _spread(k, hx, field.size_x - hx)
                ys = _spread(k, hy, field.size_y - hy)
            else:
                xs = _spread(k, x0 + hx, x1 - hx)
                ys = _spread(k, y0 + hy, y1 - hy)
            gx, gy = np.meshgrid(xs, ys)
            out.append(np.column_stack([gx.ravel(), gy.ravel(), np.full(n, h)]))
        return np.concatenate(out)


TOP_LEVELS = ("centre", "grid")  # FootprintLattice.top: one overview point, or a grid


@dataclass(frozen=True)
class FootprintLattice:
    """Levels of viewpoint grids spaced in camera footprints, so a larger field gets more.

    Level ``i`` at ``altitudes[i]`` metres spreads ``kx × ky`` points evenly over the
    field inset by half the footprint (as :class:`Lattice` does), with
    ``k = 1 + round(L / (spacing · w))`` along each axis: ``w`` the footprint's width
    there (m, :meth:`~ipp_opt.sensor.Camera.half_extent` × 2) and ``L`` the inset
    extent (m; ``k = 1``, the middle, where the footprint is wider than the field).

    With ``spacing = 1.35`` the seed paper's 50 × 50 m field gets exactly the paper's
    lattice (4 × 4, 3 × 3, 2 × 2, 1 point: :class:`Lattice`'s defaults, and the same
    points); on a larger field the points keep the paper's density in footprints
    instead of spreading 16 points ever further apart, which leaves most of a 1 ha
    field unreachable to greedy selection.  The window of ``spacing`` that gives the
    paper's counts on its field is (1.333, 1.394].

    ``top``: the highest level's points. ``"centre"`` (the default) keeps the paper's one
    overview point there, the middle of the field's bounding box, whatever its size
    (where that middle is dropped, :func:`fill_unseen` may give the level points
    elsewhere); ``"grid"`` spreads
    that level like the others. Images from the top level are the weakest the lattice
    offers (at 26 m the default classifier's true-positive rate is 0.66 and its
    false-positive rate 0.30), and on a fresh map a grid of them looks best to a
    per-second score: it covers the field in a few images, which then count for little
    once sharper ones come, and the camera's images are what the budget runs out of.
    Flown by ``information-paced-nlp`` over 50 fields each, the one point ended 2.1–3.5 %
    lower in entropy at the budget than the grid on the suite's 1 ha fields and its wide
    camera, and level on the others (docs/suite.md, "The top level"). With one level,
    ``top`` changes nothing.

    ``max_points`` bounds the lattice (the planner's cost grows with it): a field that
    would need more gets its spacing widened evenly until it fits.  Points that do not
    keep the field's clearance (plus :data:`~ipp_opt.constraints.ROUTE_SLACK_M`) from
    its boundary and zones are dropped, as :class:`Lattice` drops them.
    """

    altitudes: tuple[float, ...] = (8.0, 14.0, 20.0, 26.0)
    spacing: float = 1.35
    max_points: int = 1500
    top: str = "centre"

    def __post_init__(self):
        Lattice(self.altitudes, (1,) * max(len(tuple(self.altitudes)), 1))  # same checks
        object.__setattr__(self, "altitudes", tuple(float(a) for a in self.altitudes))
        s = self.spacing
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s <= 0:
            raise ValueError(f"lattice.spacing must be a positive number, got {s!r}")
        n = self.max_points
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < len(self.altitudes):
            raise ValueError(
                f"lattice.max_points must be an integer >= the number of levels "
                f"({len(self.altitudes)}), got {n!r}"
            )
        object.__setattr__(self, "spacing", float(s))
        object.__setattr__(self, "max_points", int(n))
        if self.top not in TOP_LEVELS:
            raise ValueError(f"lattice.top must be one of {TOP_LEVELS}, got {self.top!r}")

    def counts(self, field: FieldSpec, camera: Camera) -> list[tuple[int, int]]:
        """``(kx, ky)`` per level on ``field`` (after any widening for ``max_points``; the
        top level's is ``(1, 1)`` with ``top = "centre"`` and more than one level)."""
        if field.boundary is None:
            ex, ey = float(field.size_x), float(field.size_y)
        else:
            x0, y0, x1, y1 = (float(v) for v in field.region.bounds)
            ex, ey = x1 - x0, y1 - y0
        spacing = self.spacing
        while True:
            out = []
            for h in self.altitudes:
                wx, wy = (2.0 * float(v) for v in camera.half_extent(h))
                out.append((_count(ex - wx, spacing * wx), _count(ey - wy, spacing * wy)))
            if self.top == "centre" and len(out) > 1:
                out[-1] = (1, 1)
            if sum(kx * ky for kx, ky in out) <= self.max_points:
                return out
            spacing *= 1.05

    def points(self, field: FieldSpec, camera: Camera) -> np.ndarray:
        """(M, 3) array of viewpoints, metres (x, y, altitude), level by level: the
        :meth:`grid` without the points that miss the clearance, with
        :func:`fill_unseen`'s (within ``max_points``)."""
        grid = self.grid(field, camera)
        kept = _kept(
            field, grid, f"altitudes {self.altitudes}, spacing {self.spacing}",
            "use a smaller lattice.spacing",
        )  # fmt: skip
        return fill_unseen(field, camera, grid, kept, self.altitudes, self.max_points)

    def grid(self, field: FieldSpec, camera: Camera) -> np.ndarray:
        """(N, 3) m: the levels' grids over the field (its boundary's bounding box),
        :meth:`counts` points each, before any point is dropped or added."""
        if field.boundary is None:
            x0, y0, x1, y1 = 0.0, 0.0, float(field.size_x), float(field.size_y)
        else:
            x0, y0, x1, y1 = (float(v) for v in field.region.bounds)
        out = []
        for h, (kx, ky) in zip(self.altitudes, self.counts(field, camera), strict=True):
            hx, hy = (float(v) for v in camera.half_extent(h))
            gx, gy = np.meshgrid(_spread(kx, x0 + hx, x1 - hx), _spread(ky, y0 + hy, y1 - hy))
            out.append(np.column_stack([gx.ravel(), gy.ravel(), np.full(kx * ky, h)]))
        return np.concatenate(out)


def _count(extent: float, spacing: float) -> int:
    """Points along an inset extent (m) at about ``spacing`` (m) apart: at least 1."""
    if extent <= 0.0:
        return 1
    return 1 + int(math.floor(extent / spacing + 0.5))


@dataclass(frozen=True, eq=False)
class LatticeDecoder:
    """Maps a plan's viewpoints onto the lattice, the kind of path greedy flies.

    Each global viewpoint (``is_global``) moves to its nearest point of ``points``
    ((M, 3), m, Euclidean); the intermediate ones before it are placed evenly on the
    clear route from the previous global viewpoint (or ``start``, (3,) m) to it, as
    :func:`~ipp_opt.planning.viewpoints.select_viewpoints` places them.  ``geometric``:
    the scenario's geometric constraints (routing around no-fly zones).
    """

    points: np.ndarray
    is_global: np.ndarray
    start: np.ndarray
    geometric: tuple = ()

    def __call__(self, x) -> np.ndarray:
        """(H, 3) decoded copy of the viewpoints ``x`` ((H, 3), m)."""
        x = np.array(x, dtype=float).reshape(-1, 3)
        pts = np.asarray(self.points, float)
        prev = np.asarray(self.start, float)
        pending: list[int] = []
        for i, g in enumerate(np.asarray(self.is_global, bool)):
            if not g:
                pending.append(i)
                continue
            x[i] = pts[int(np.argmin(((pts - x[i]) ** 2).sum(axis=1)))]
            if pending:
                k = len(pending)
                x[pending] = points_between(
                    prev, x[i], np.arange(1, k + 1) / (k + 1), self.geometric
                )
                pending = []
            prev = x[i]
        return x


def _kept(field: FieldSpec, points: np.ndarray, settings: str, remedy: str) -> np.ndarray:
    """The viewpoints of ``points`` ((M, 3) m) that keep the field's clearance plus
    :data:`~ipp_opt.constraints.ROUTE_SLACK_M`; ``ValueError`` naming the lattice's
    ``settings`` and a ``remedy`` when none does."""
    keep = clear(field, points[:, :2], ROUTE_SLACK_M)
    if not keep.any():
        raise ValueError(
            f"no lattice viewpoint lies field.clearance_m={field.clearance_m:g} m + "
            f"{ROUTE_SLACK_M:g} m inside the field's boundary and away from field.no_fly "
            f"({settings}): {remedy} or a smaller clearance"
        )
    return points[keep]


FILL_MIN_FRACTION = 0.1
"""A viewpoint :func:`fill_unseen` adds must see at least this fraction of a footprint's
cells that no other viewpoint sees (smaller slivers stay to the images taken on the way)."""


FILL_MAX_CANDIDATES = 40_000
"""At most about this many cell centres are tried as added viewpoints (every ``k``-th cell
along each axis on a finer grid), so the fill's memory and time stay bounded."""


def seen_by(field: FieldSpec, camera: Camera, points: np.ndarray) -> np.ndarray:
    """(ny, nx) bool: the cells some viewpoint of ``points`` ((M, 3), m) sees."""
    seen = np.zeros(field.shape, dtype=bool)
    for iy0, iy1, ix0, ix1 in camera.windows(field, points).tolist():
        seen[iy0:iy1, ix0:ix1] = True
    return seen


def fill_unseen(
    field: FieldSpec,
    camera: Camera,
    grid: np.ndarray,
    points: np.ndarray,
    altitudes,
    max_points: int | None = None,
) -> np.ndarray:
    """``points`` ((M, 3), m), the kept part of a lattice's ``grid`` ((N, 3), m), with
    viewpoints added for the ground that only dropped points saw.

    A lattice spreads its levels over the field's bounding box and drops the points that
    do not keep the clearance, so on a polygon field, or around a no-fly zone, some of
    the field that the grid meant to see can lie in no kept viewpoint's footprint at any
    level (on the suite's L-shaped field, two 4 x 4 m squares by the inner corner, seen
    only from the dropped centre of the bounding box).  Greedy selection never aims at
    such ground: it is seen only by images taken on the way, or not at all.

    Here each level in ``altitudes`` (m) covers those cells again on its own, by greedy
    set cover: the admissible cell centre (clearance plus
    :data:`~ipp_opt.constraints.ROUTE_SLACK_M`, as :func:`_kept`; at most
    :data:`FILL_MAX_CANDIDATES` of them) whose footprint sees most of what is still
    unseen at that level, ties to the one nearest those cells' centroid, until the best
    would see less than :data:`FILL_MIN_FRACTION` of a footprint (so a level whose tenth
    of a footprint is more than the unseen ground adds nothing: on the L, the 20 m and
    26 m levels).  Under ``max_points`` the levels' additions are taken in turn (each
    level's first, then each one's second, ...) until the lattice is full.

    Ground the grid itself leaves between its footprints is the lattice's design and
    stays as it is; where no point was dropped (every rectangle without zones and with
    the clearance inside the lowest level's inset, e.g. the seed paper's field)
    ``points`` is returned unchanged.  The result is level by level, each level's given
    points first, then its added ones in the order they were chosen.
    """
    if len(points) == len(grid):
        return points
    unseen = seen_by(field, camera, grid) & ~seen_by(field, camera, points)
    if field.inside is not None:
        unseen &= field.inside
    if not unseen.any():
        return points
    xs, ys = field.cell_centres()
    step = max(1, math.ceil(math.sqrt(xs.size * ys.size / FILL_MAX_CANDIDATES)))
    gx, gy = np.meshgrid(xs[step // 2 :: step], ys[step // 2 :: step])
    cand = np.column_stack([gx.ravel(), gy.ravel()])
    cand = cand[clear(field, cand, ROUTE_SLACK_M)]
    if len(cand) == 0:
        return points
    per_level = []
    for h in altitudes:
        poses = np.column_stack([cand, np.full(len(cand), float(h))])
        per_level.append(poses[_set_cover(camera.windows(field, poses), unseen, cand, xs, ys)])
    # round robin over the levels, so that under a cap each keeps its first additions
    # (those that see most)
    ranks = range(max(map(len, per_level), default=0))
    added = [level[r] for r in ranks for level in per_level if r < len(level)]
    if max_points is not None:
        added = added[: max(max_points - len(points), 0)]
    if not added:
        return points
    out = np.concatenate([points, np.array(added)])
    return out[np.argsort(out[:, 2], kind="stable")]


def _set_cover(win: np.ndarray, unseen: np.ndarray, cand: np.ndarray, xs, ys) -> list[int]:
    """Greedy set cover of the ``unseen`` cells ((ny, nx) bool) by the candidate windows
    ``win`` ((C, 4), of the centres ``cand`` (C, 2) m; ``xs``, ``ys`` the cell centres):
    the indices chosen in order, each the window holding most of what is left (counted
    exactly with a summed-area table; ties to the centre nearest those cells' centroid),
    until the best would hold less than :data:`FILL_MIN_FRACTION` of a full window."""
    area = (win[:, 1] - win[:, 0]) * (win[:, 3] - win[:, 2])
    least = max(FILL_MIN_FRACTION * float(area.max()), 1.0)
    todo = unseen.copy()
    chosen: list[int] = []
    while todo.any():
        sat = np.zeros((todo.shape[0] + 1, todo.shape[1] + 1))
        sat[1:, 1:] = todo.cumsum(0).cumsum(1)
        count = (
            sat[win[:, 1], win[:, 3]] - sat[win[:, 0], win[:, 3]]
            - sat[win[:, 1], win[:, 2]] + sat[win[:, 0], win[:, 2]]
        )  # fmt: skip
        best = count.max()
        if best < least:
            break
        iy, ix = np.nonzero(todo)
        centroid = np.array([xs[ix].mean(), ys[iy].mean()])
        tied = np.flatnonzero(count == best)
        i = int(tied[np.argmin(((cand[tied] - centroid) ** 2).sum(axis=1))])
        iy0, iy1, ix0, ix1 = win[i].tolist()
        if not todo[iy0:iy1, ix0:ix1].any():  # cannot happen with exact counts
            raise RuntimeError("fill_unseen: a chosen viewpoint sees no unseen cell")
        chosen.append(i)
        todo[iy0:iy1, ix0:ix1] = False
    return chosen


def clear(field: FieldSpec, xy, slack: float = 0.0) -> np.ndarray:
    """(N,) bool: whether the points ``xy`` ((N, 2), m) keep the field's clearance
    (``field.clearance_m`` from the boundary, :meth:`FieldSpec.zone_clearance` from each
    zone) plus ``slack`` metres."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    keep = np.asarray(field.region.signed_distance(xy)) <= -(field.clearance_m + slack)
    for i, zone in enumerate(field.zones):
        keep &= np.asarray(zone.signed_distance(xy)) >= field.zone_clearance(i) + slack
    return keep


def _spread(k: int, lo: float, hi: float) -> np.ndarray:
    """``k`` evenly spread values in ``[lo, hi]``; the middle when ``k == 1`` or
    the interval is empty (footprint wider than the field)."""
    if k == 1 or hi <= lo:
        return np.full(k, 0.5 * (lo + hi))
    return np.linspace(lo, hi, k)
