"""The field's geometry (:class:`FieldSpec`) and ground-truth weed fields.

Conventions used everywhere in ipp-opt: the field frame has its origin at the
south-west corner, x east, y north, z up from the ground, in metres.  Grids are
``(ny, nx)`` arrays indexed ``[iy, ix]``; cell ``(iy, ix)`` covers
``[ix*c, (ix+1)*c) x [iy*c, (iy+1)*c)`` and its centre is ``((ix+.5)c, (iy+.5)c)``.

A ground-truth generator is any object with ``sample(field, rng) -> (ny, nx) bool``;
three ship here: :class:`PoissonWeeds` (the seed paper's), :class:`ThomasClusters`
(clustered, harder) and :class:`MaskField` (a user's own map from ``.npy`` or PNG).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ipp_opt._validate import count, finite, positive

_GRID_TOL = 1e-9  # relative tolerance for "the cell size divides the extent"

MAX_GRID_CELLS = 10_000_000
"""Most cells a field may have (e.g. 1.58 × 1.58 km at 0.5 m): one float64 map is then
80 MB. Mask files larger than this are refused before they are decoded. A mission needs
far more than one map per cell, growing with its images: ``Scenario`` also refuses a
field and budget whose missions would need more than
:data:`ipp_opt.scenario.MAX_MISSION_BYTES`."""

MAX_WEEDS = 10_000_000
"""Most weeds a generator may draw (160 MB of positions; a field at the cell cap has as
many cells)."""


_MASK_CHUNK = 1 << 20  # cell centres tested per call when building the inside mask


@dataclass(frozen=True)
class FieldSpec:
    """A field discretised into square cells: the rectangle
    ``[0, size_x] x [0, size_y]``, or a polygon inside it, with no-fly zones.

    Parameters
    ----------
    size_x, size_y : float, metres
        Extent east and north (seed: 50 x 50 m): the grid's rectangle.
    cell_size : float, metres
        Side of a square cell (arXiv v1: 0.5 m); must divide both extents.
    boundary : tuple of (x, y) points, metres, optional
        The field's outline, a simple polygon (convex or not) with every vertex in the
        rectangle; ``None`` (the default) is the rectangle itself.  Cells whose centre
        lies outside it are not part of the map (:attr:`inside`); the UAV never leaves it.
    no_fly : tuple of polygons, optional
        No-fly zones, each a tuple of (x, y) points in the rectangle.  The UAV never
        enters them, but the camera may see into them: their cells stay in the map.
    clearance_m : float, metres, >= 0
        Least horizontal distance every flown path keeps from the boundary (the
        rectangle's edges when ``boundary`` is None) and from every no-fly zone
        (default 1 m); :meth:`zone_clearance` gives a zone's own.
    no_fly_clearance_m : tuple of (float or None), metres, optional
        Per zone (empty, or one entry per zone): that zone's clearance, ``None`` for
        ``clearance_m``.

    Lists and arrays given for ``boundary`` and ``no_fly`` are stored as tuples of
    ``(float, float)`` tuples, so a ``FieldSpec`` stays hashable and comparable.
    """

    size_x: float = 50.0
    size_y: float = 50.0
    cell_size: float = 0.5
    boundary: tuple | None = None
    no_fly: tuple = ()
    clearance_m: float = 1.0
    no_fly_clearance_m: tuple = ()

    def __post_init__(self):
        for name in ("size_x", "size_y", "cell_size"):
            object.__setattr__(self, name, positive(f"field.{name}", getattr(self, name)))
        cells = (self.size_x / self.cell_size) * (self.size_y / self.cell_size)
        if not cells <= MAX_GRID_CELLS:  # also catches inf from huge / tiny sizes
            raise ValueError(
                f"field of {self.size_x!r} x {self.size_y!r} m at field.cell_size="
                f"{self.cell_size!r} m has {cells:.3g} cells, more than the limit "
                f"{MAX_GRID_CELLS:,} (use larger cells or a smaller field)"
            )
        for name in ("size_x", "size_y"):
            size = getattr(self, name)
            if self.cell_size > size:
                raise ValueError(
                    f"field.cell_size must not exceed field.{name}, got "
                    f"cell_size={self.cell_size!r} > {name}={size!r}"
                )
            n = size / self.cell_size
            if abs(n - round(n)) > _GRID_TOL * n:
                raise ValueError(
                    f"field.cell_size must divide field.{name}, got {size!r} / "
                    f"{self.cell_size!r} = {n!r} cells"
                )
        if self.boundary is not None:
            object.__setattr__(self, "boundary", self._points("field.boundary", self.boundary))
        zones = self.no_fly
        if isinstance(zones, np.ndarray) and zones.ndim == 3:
            zones = list(zones)
        if not isinstance(zones, list | tuple):
            raise ValueError(f"field.no_fly must be a sequence of polygons, got {zones!r}")
        object.__setattr__(
            self,
            "no_fly",
            tuple(self._points(f"field.no_fly[{i}]", z) for i, z in enumerate(zones)),
        )
        self._check_clearances()
        if not self.is_rectangle:  # build the polygons now: their errors name the key
            self.region  # noqa: B018
            self.zones  # noqa: B018

    def _check_clearances(self) -> None:
        object.__setattr__(self, "clearance_m", _clearance("field.clearance_m", self.clearance_m))
        per = self.no_fly_clearance_m
        if not isinstance(per, list | tuple) or len(per) not in (0, len(self.no_fly)):
            raise ValueError(
                f"field.no_fly_clearance_m must be empty or hold one entry per zone "
                f"({len(self.no_fly)}), got {per!r}"
            )
        per = tuple(
            None if m is None else _clearance(f"field.no_fly[{i}].clearance_m", m)
            for i, m in enumerate(per)
        )
        object.__setattr__(self, "no_fly_clearance_m", per)

    def zone_clearance(self, i: int) -> float:
        """Zone ``i``'s clearance (m): its own, else :attr:`clearance_m`."""
        own = self.no_fly_clearance_m[i] if self.no_fly_clearance_m else None
        return self.clearance_m if own is None else own

    def _points(self, name: str, value) -> tuple:
        """``value`` as a tuple of ``(x, y)`` float tuples inside the rectangle."""
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a sequence of (x, y) points, got {value!r}") from None
        if isinstance(value, str | bytes) or arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"{name} must be a sequence of (x, y) points, got {value!r}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must hold finite numbers, got {arr.tolist()}")
        out = (arr < 0) | (arr > (self.size_x, self.size_y))
        if out.any():
            bad = arr[np.flatnonzero(out.any(axis=1))[0]]
            raise ValueError(
                f"{name} must lie inside the field [0, {self.size_x}] x [0, {self.size_y}] m, "
                f"got the point {bad.tolist()}"
            )
        return tuple((float(x), float(y)) for x, y in arr)

    def __getstate__(self):  # the cached polygons and mask are rebuilt, not pickled
        return {f: self.__dict__[f] for f in ("size_x", "size_y", "cell_size", "boundary",
                                              "no_fly", "clearance_m",
                                              "no_fly_clearance_m")}  # fmt: skip

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def is_rectangle(self) -> bool:
        """Whether the field is the plain rectangle: no boundary polygon, no zones."""
        return self.boundary is None and not self.no_fly

    @cached_property
    def region(self):
        """The field's outline as a :class:`ipp_opt.geometry.Polygon` (the rectangle
        when ``boundary`` is None)."""
        from ipp_opt import geometry

        if self.boundary is None:
            return geometry.rectangle(self.size_x, self.size_y, "field")
        return geometry.Polygon(np.array(self.boundary), name="field.boundary")

    @cached_property
    def zones(self) -> tuple:
        """The no-fly zones as :class:`ipp_opt.geometry.Polygon` s."""
        if not self.no_fly:
            return ()
        from ipp_opt import geometry

        return tuple(
            geometry.Polygon(np.array(z), name=f"field.no_fly[{i}]")
            for i, z in enumerate(self.no_fly)
        )

    @cached_property
    def inside(self) -> np.ndarray | None:
        """(ny, nx) read-only bool: the cells whose centre lies inside the boundary
        (on it counts as inside); ``None`` when every cell does (the rectangle)."""
        if self.boundary is None:
            return None
        xs, ys = self.cell_centres()
        ny, nx = self.shape
        mask = np.empty(ny * nx, dtype=bool)
        rows = max(1, _MASK_CHUNK // nx)
        for iy0 in range(0, ny, rows):
            gx, gy = np.meshgrid(xs, ys[iy0 : iy0 + rows])
            mask[iy0 * nx : iy0 * nx + gx.size] = self.region.contains(
                np.column_stack([gx.ravel(), gy.ravel()])
            )
        if mask.all():
            return None
        mask = mask.reshape(ny, nx)
        mask.setflags(write=False)
        return mask

    @property
    def n_inside(self) -> int:
        """How many cells are part of the map (inside the boundary)."""
        inside = self.inside
        return self.n_cells if inside is None else int(np.count_nonzero(inside))

    @property
    def shape(self) -> tuple[int, int]:
        """``(ny, nx)``: the grid's shape, rows north, columns east."""
        return (round(self.size_y / self.cell_size), round(self.size_x / self.cell_size))

    @property
    def n_cells(self) -> int:
        ny, nx = self.shape
        return ny * nx

    @property
    def centre(self) -> np.ndarray:
        """(2,) array, metres: the field's centre (x, y)."""
        return np.array([self.size_x / 2.0, self.size_y / 2.0])

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xs (nx,), ys (ny,))``, metres: the cell centres along each axis."""
        ny, nx = self.shape
        c = self.cell_size
        return (np.arange(nx) + 0.5) * c, (np.arange(ny) + 0.5) * c

    def cells_of(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """``(iy, ix)`` integer arrays of the cells holding points ``xy`` ((N, 2), metres).

        Points on the far edges belong to the last row/column; points outside the
        field raise ``ValueError``.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        inside = (
            (xy[:, 0] >= 0)
            & (xy[:, 0] <= self.size_x)
            & (xy[:, 1] >= 0)
            & (xy[:, 1] <= self.size_y)
        )
        if not np.all(inside):
            bad = xy[~inside][0]
            raise ValueError(
                f"point {bad.tolist()} lies outside the field {self.size_x} x {self.size_y} m"
            )
        ny, nx = self.shape
        ix = np.minimum((xy[:, 0] / self.cell_size).astype(int), nx - 1)
        iy = np.minimum((xy[:, 1] / self.cell_size).astype(int), ny - 1)
        return iy, ix


def _clearance(name: str, value) -> float:
    """A clearance (m): a finite number >= 0."""
    m = finite(name, value)
    if m < 0:
        raise ValueError(f"{name} must be >= 0 m, got {value!r}")
    return m


def _mask_from_points(field: FieldSpec, xy: np.ndarray) -> np.ndarray:
    mask = np.zeros(field.shape, dtype=bool)
    if len(xy):
        iy, ix = field.cells_of(xy)
        mask[iy, ix] = True
    return mask


@dataclass(frozen=True)
class PoissonWeeds:
    """Homogeneous Poisson weeds conditioned on their count: ``count`` uniform
    positions; a cell is weed when at least one weed falls in it (seed: 120)."""

    count: int = 120

    def __post_init__(self):
        object.__setattr__(self, "count", count("weeds.count", self.count, 0, MAX_WEEDS))

    def positions(self, field: FieldSpec, rng: np.random.Generator) -> np.ndarray:
        """(count, 2) array, metres: the weed positions."""
        return rng.uniform((0.0, 0.0), (field.size_x, field.size_y), size=(int(self.count), 2))

    def sample(self, field: FieldSpec, rng: np.random.Generator) -> np.ndarray:
        """(ny, nx) bool: the ground-truth weed cells."""
        return _mask_from_points(field, self.positions(field, rng))


@dataclass(frozen=True)
class ThomasClusters:
    """A Thomas cluster process conditioned on the total count: ``n_clusters``
    uniform parents, each of ``count`` weeds attached to a uniformly chosen parent
    and displaced by an isotropic normal offset of standard deviation ``spread``
    (metres).  Offsets that leave the field are redrawn, so exactly ``count``
    weeds fall inside it."""

    count: int = 120
    n_clusters: int = 6
    spread: float = 2.5

    def __post_init__(self):
        for name in ("count", "n_clusters"):
            object.__setattr__(
                self, name, count(f"weeds.{name}", getattr(self, name), 1, MAX_WEEDS)
            )
        object.__setattr__(self, "spread", positive("weeds.spread", self.spread))

    def positions(self, field: FieldSpec, rng: np.random.Generator) -> np.ndarray:
        """(count, 2) array, metres: the weed positions."""
        hi = np.array([field.size_x, field.size_y])
        parents = rng.uniform((0.0, 0.0), hi, size=(int(self.n_clusters), 2))
        owner = rng.integers(0, int(self.n_clusters), size=int(self.count))
        xy = parents[owner] + rng.normal(0.0, self.spread, size=(int(self.count), 2))
        for _ in range(1000):
            out = np.any((xy < 0) | (xy > hi), axis=1)
            if not out.any():
                return xy
            xy[out] = parents[owner[out]] + rng.normal(0.0, self.spread, size=(int(out.sum()), 2))
        xy[out] = rng.uniform((0.0, 0.0), hi, size=(int(out.sum()), 2))  # pathological spread
        return xy

    def sample(self, field: FieldSpec, rng: np.random.Generator) -> np.ndarray:
        """(ny, nx) bool: the ground-truth weed cells."""
        return _mask_from_points(field, self.positions(field, rng))


@dataclass(frozen=True, eq=False)
class MaskField:
    """A user's own weed map: a fixed ``(ny, nx)`` boolean mask, row 0 the
    southernmost row (array convention of :class:`FieldSpec`)."""

    mask: np.ndarray

    def __post_init__(self):
        m = np.asarray(self.mask)
        if m.ndim != 2:
            raise ValueError(f"mask must be a 2-D array, got shape {m.shape}")
        if not 0 < m.size <= MAX_GRID_CELLS:
            raise ValueError(f"mask must have 1 to {MAX_GRID_CELLS:,} cells, got shape {m.shape}")
        if m.dtype != bool:
            values = np.unique(m)
            if not np.all(np.isin(values, (0, 1))):
                raise ValueError(
                    f"mask must hold booleans or 0/1, got values {values[:5].tolist()}"
                )
        m = m.astype(bool)
        m.setflags(write=False)
        object.__setattr__(self, "mask", m)

    @classmethod
    def load(cls, path) -> MaskField:
        """Load a mask from ``.npy`` (bool or 0/1) or an image (PNG etc.: pixels
        brighter than half intensity are weed; the image's top row is north).

        Files with more than :data:`MAX_GRID_CELLS` cells are refused before they are
        decoded (no field could use them); every problem raises ``ValueError`` (or
        ``FileNotFoundError``) naming the file.
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"mask file {str(path)!r} does not exist")
        if path.suffix.lower() == ".npy":
            return cls(_load_npy(path))
        try:
            from PIL import Image
        except ImportError as exc:  # pragma: no cover - pillow ships with matplotlib
            raise ValueError("reading image masks needs Pillow (pip install pillow)") from exc
        import warnings

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", Image.DecompressionBombWarning)
                with Image.open(path) as im:
                    _check_cells(path, im.size[0] * im.size[1], f"{im.size[0]} x {im.size[1]}")
                    grey = np.asarray(im.convert("L"), dtype=float) / 255.0
        except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
            raise ValueError(
                f"mask file {str(path)!r} is too large an image ({exc}); at most "
                f"{MAX_GRID_CELLS:,} pixels"
            ) from None
        except (OSError, SyntaxError, ValueError) as exc:
            if isinstance(exc, ValueError) and str(path) in str(exc):
                raise
            raise ValueError(f"mask file {str(path)!r} is not a readable image: {exc}") from None
        return cls(np.flipud(grey > 0.5))

    def sample(self, field: FieldSpec, rng: np.random.Generator | None = None) -> np.ndarray:
        """The mask itself (a copy); ``rng`` is ignored.  Its shape must match the field."""
        if self.mask.shape != field.shape:
            raise ValueError(
                f"mask shape {self.mask.shape} does not match the field grid {field.shape} "
                f"({field.size_x} x {field.size_y} m at {field.cell_size} m cells)"
            )
        return self.mask.copy()


def _check_cells(path: Path, n: int, shape: str) -> None:
    if n > MAX_GRID_CELLS:
        raise ValueError(
            f"mask file {str(path)!r} has {shape} = {n:,} cells, more than the limit "
            f"{MAX_GRID_CELLS:,}"
        )
    if n == 0:
        raise ValueError(f"mask file {str(path)!r} is empty (shape {shape})")


def _load_npy(path: Path) -> np.ndarray:
    """A ``.npy`` mask: the header is read first, so huge, empty, pickled or foreign
    files fail with a message naming the file before any data is loaded."""
    fmt = np.lib.format
    readers = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}
    try:
        with path.open("rb") as fh:
            version = fmt.read_magic(fh)
            if version not in readers:
                raise ValueError(f"unsupported .npy version {version}")
            shape, _, dtype = readers[version](fh)
    except (ValueError, EOFError, OSError) as exc:  # an empty file raises EOFError
        raise ValueError(f"mask file {str(path)!r} is not a readable .npy array: {exc}") from None
    shown = " x ".join(map(str, shape)) or "scalar"
    if len(shape) != 2:
        raise ValueError(f"mask file {str(path)!r}: mask must be a 2-D array, got shape {shape}")
    _check_cells(path, math.prod(shape), shown)
    if dtype.kind not in "biuf":
        raise ValueError(f"mask file {str(path)!r}: mask must hold booleans or 0/1, got {dtype}")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, EOFError, OSError) as exc:  # e.g. truncated data
        raise ValueError(f"mask file {str(path)!r} is not a readable .npy array: {exc}") from None
