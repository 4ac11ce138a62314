"""Raster weed maps and priors: an image or GeoTIFF of any resolution, resampled to
the field's cells by area.

A raster is an array of pixels (row 0 the northern / top row) and a *placement*, the
map from field-frame points (metres) to pixel coordinates ``(u, v)`` (``u`` columns
from the left edge, ``v`` rows from the top edge; pixel ``[i, j]`` covers
``[j, j+1) x [i, i+1)``):

* a plain image (PNG and whatever Pillow reads, or a GeoTIFF without a CRS) has a
  stated ``resolution_m`` (metres per pixel) and ``origin_m``, the field-frame position
  of its south-west (bottom-left) corner (default ``(0, 0)``);
* a GeoTIFF with a CRS is placed by the scenario's ``[geo]`` origin
  (:class:`~ipp_opt.geodesy.FieldFrame`): each cell corner goes to latitude and
  longitude, then to the raster's CRS (``rasterio.warp.transform``, any CRS PROJ knows:
  WGS 84, UTM, national grids), then through the raster's affine transform to pixels.

Resampling (:func:`cell_means`) is **area-weighted and exact** for a piecewise-constant
raster: each cell is a quadrilateral in pixel space (its four corners placed; a plain
image's cells are axis-aligned rectangles, a projected raster's are turned by the grid
convergence), and its integral over the pixels is a line integral round its edges
(Green's theorem, ``∬ r du dv = ∮ G dv`` with ``G(u, v) = ∫₀ᵘ r(s, v) ds``), computed
from per-row prefix sums of ``r`` and of ``G``. Pixels marked invalid (a GeoTIFF's
nodata or mask, NaN, an image's transparent pixels) and the area off the raster count
as *not covered*: a cell's value is the mean over the part the raster covers, and a map
cell the raster does not cover at all is refused.

* Weeds (:class:`RasterWeeds`): a pixel is weed when its value exceeds one half (an
  image's grey level over 50 %; a GeoTIFF's value over 0.5, so 0/1 and 0/255 masks and
  probabilities all work); a cell is weed when its weed fraction (of its covered area)
  exceeds ``threshold`` (default 0.5; ``threshold = 0`` marks a cell weed when any weed
  pixel lies in it, the rule of the point generators).
* Priors (:class:`RasterPrior`): pixel values are probabilities (an image's grey level
  / 255, a GeoTIFF's value, which must lie in [0, 1]); a cell's prior is the mean,
  clipped to ``[PRIOR_EPS, 1 - PRIOR_EPS]`` so its log-odds are finite (the belief then
  clamps them to ``±LOGODDS_CLAMP``).

GeoTIFFs need rasterio (``pip install ipp-opt[geo]``), imported only when one is read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ipp_opt._validate import finite, positive
from ipp_opt.field import FieldSpec, MaskField

__all__ = [
    "FRACTION_TOL",
    "MAX_RASTER_PIXELS",
    "PRIOR_EPS",
    "Raster",
    "RasterPrior",
    "RasterWeeds",
    "cell_means",
    "read_raster",
]

MAX_RASTER_PIXELS = 25_000_000
"""Most pixels a raster may have (5000 x 5000: a 250 m square at 5 cm); larger files are
refused before they are decoded (downsample them first, e.g. ``gdal_translate -tr``)."""

FRACTION_TOL = 1e-9
"""A cell is weed when its weed fraction exceeds ``threshold + FRACTION_TOL``, so the
rounding of the area integrals (~1e-12) never makes a weed of an empty cell."""

PRIOR_EPS = 1e-9
"""Per-cell priors are clipped to ``[PRIOR_EPS, 1 - PRIOR_EPS]`` (finite log-odds, below
the belief's clamp of ±20, i.e. p within 2e-9 of 0 or 1)."""

_CHUNK_ROWS = 256  # raster rows whose prefix sums are held at once
_GEOTIFF = (".tif", ".tiff", ".gtiff")


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True, eq=False)
class Raster:
    """Pixels and their placement on the field frame.

    Attributes
    ----------
    values : (rows, cols) float array
        Row 0 is the top (north) row: grey level in [0, 1] for an image, the band's
        value for a GeoTIFF.
    valid : (rows, cols) bool array
        The pixels that hold data (nodata, NaN and transparent pixels are not).
    resolution_m, origin_m : float, (float, float)
        A plain image's metres per pixel and the field position of its south-west
        corner (None for a georeferenced raster).
    crs, transform : str, tuple of 6 floats
        A georeferenced raster's CRS (WKT) and affine transform ``(a, b, c, d, e, f)``:
        ``X = a u + b v + c``, ``Y = d u + e v + f`` (None for a plain image).
    frame : FieldFrame or None
        Where the field frame lies (a georeferenced raster's placement).
    """

    values: np.ndarray
    valid: np.ndarray
    resolution_m: float | None = None
    origin_m: tuple | None = None
    crs: str | None = None
    transform: tuple | None = None
    frame: object = None

    def to_pixels(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """``(u, v)`` pixel coordinates ((N,) each) of field points ``xy`` ((N, 2), m)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.crs is None:
            u = (xy[:, 0] - self.origin_m[0]) / self.resolution_m
            v = self.values.shape[0] - (xy[:, 1] - self.origin_m[1]) / self.resolution_m
            return u, v
        from rasterio.warp import transform

        lat, lon, _ = self.frame.to_geodetic(np.column_stack([xy, np.zeros(len(xy))]))
        X, Y = (np.asarray(c, dtype=float) for c in transform("EPSG:4326", self.crs, lon, lat))
        a, b, c, d, e, f = self.transform
        det = a * e - b * d
        X, Y = X - c, Y - f
        return (e * X - b * Y) / det, (a * Y - d * X) / det


def _check_pixels(path: Path, width: int, height: int) -> None:
    n = width * height
    if n == 0:
        raise ValueError(f"raster {str(path)!r} is empty ({width} x {height} pixels)")
    if n > MAX_RASTER_PIXELS:
        raise ValueError(
            f"raster {str(path)!r} has {width} x {height} = {n:,} pixels, more than the "
            f"limit {MAX_RASTER_PIXELS:,}; downsample it (e.g. gdal_translate -tr)"
        )


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Grey levels in [0, 1] and the opaque pixels of an image Pillow reads."""
    import warnings

    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                _check_pixels(path, *im.size)
                grey = np.asarray(im.convert("L"), dtype=float) / 255.0
                if "A" in im.getbands() or "transparency" in im.info:
                    valid = np.asarray(im.convert("RGBA"))[..., 3] > 0
                else:
                    valid = np.ones(grey.shape, dtype=bool)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise ValueError(f"raster {str(path)!r} is too large an image ({exc})") from None
    except (OSError, SyntaxError) as exc:
        raise ValueError(f"raster {str(path)!r} is not a readable image: {exc}") from None
    return grey, valid


def _read_geotiff(path: Path, band: int):
    """Values, valid pixels, CRS (WKT or None) and affine transform of a GeoTIFF band."""
    try:
        import rasterio
    except ImportError:
        raise ValueError(
            f"reading the GeoTIFF {str(path)!r} needs rasterio: pip install ipp-opt[geo] "
            "(or give the map as a PNG with resolution_m)"
        ) from None
    try:
        with rasterio.open(path) as ds:
            _check_pixels(path, ds.width, ds.height)
            if not 1 <= band <= ds.count:
                raise ValueError(f"raster {str(path)!r} has {ds.count} band(s), got band={band}")
            values = ds.read(band).astype(float)
            valid = ds.read_masks(band) > 0
            crs = ds.crs.to_wkt() if ds.crs else None
            t = ds.transform
    except rasterio.errors.RasterioError as exc:
        raise ValueError(f"raster {str(path)!r} is not a readable GeoTIFF: {exc}") from None
    valid &= np.isfinite(values)
    return values, valid, crs, (t.a, t.b, t.c, t.d, t.e, t.f)


def read_raster(path, resolution_m=None, origin_m=None, frame=None, band: int = 1) -> Raster:
    """Read an image or GeoTIFF and place it on the field frame.

    Parameters
    ----------
    path : str or Path
        ``.tif`` / ``.tiff``: a GeoTIFF (rasterio); anything else: an image (Pillow).
    resolution_m : float, metres per pixel
        Required for a plain image (and a GeoTIFF without a CRS); refused for a
        georeferenced GeoTIFF, which is placed by its own transform.
    origin_m : (x, y), metres
        A plain image's south-west corner in the field frame (default ``(0, 0)``).
    frame : FieldFrame, optional
        The scenario's ``[geo]`` origin: required for a georeferenced GeoTIFF.
    band : int
        The GeoTIFF band to read (1-based).

    Every problem raises ``ValueError`` naming the file (``FileNotFoundError`` for a
    missing one).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"raster file {str(path)!r} does not exist")
    crs = transform = None
    if path.suffix.lower() in _GEOTIFF:
        values, valid, crs, transform = _read_geotiff(path, int(band))
    else:
        values, valid = _read_image(path)
    if crs is not None:
        if resolution_m is not None or origin_m is not None:
            raise ValueError(
                f"raster {str(path)!r} is georeferenced, so it is placed by its own "
                "transform and the scenario's [geo] origin: leave out resolution_m and origin_m"
            )
        if frame is None:
            raise ValueError(
                f"raster {str(path)!r} is georeferenced; the scenario needs a [geo] origin "
                "(origin = [lat, lon, alt]) to place it on the field"
            )
        return Raster(values, valid, crs=crs, transform=transform, frame=frame)
    if resolution_m is None:
        raise ValueError(
            f"raster {str(path)!r} has no georeference: give its resolution_m (metres per "
            "pixel) and, unless its south-west corner is the field's, origin_m"
        )
    res = positive("resolution_m", resolution_m)
    ox, oy = (0.0, 0.0) if origin_m is None else origin_m
    origin = (finite("origin_m[0]", ox), finite("origin_m[1]", oy))
    return Raster(values, valid, resolution_m=res, origin_m=origin)


# ----------------------------------------------------------------------------- resampling


def _row_g(G, r, j, u):
    """``G_j(u) = ∫₀ᵘ r[j, s] ds`` for ``u`` in ``[0, W]`` (arrays of equal shape)."""
    W = r.shape[1]
    k = np.minimum(np.floor(u).astype(int), W - 1)
    return G[j, k] + (u - k) * r[j, k]


def _row_integral(G, H, r, j, p, q):
    """``∫ₚ^q G_j(u) du`` for ``p <= q`` (any reals: ``G_j`` is 0 left of the raster and
    its row total right of it), without cancellation when ``q - p`` is small."""
    W = r.shape[1]
    pc, qc = np.clip(p, 0, W), np.clip(q, 0, W)
    kp = np.minimum(np.floor(pc).astype(int), W - 1)
    kq = np.minimum(np.floor(qc).astype(int), W - 1)
    gp, gq = _row_g(G, r, j, pc), _row_g(G, r, j, qc)
    same = 0.5 * (qc - pc) * (gp + gq)
    kp1 = np.minimum(kp + 1, W)
    split = (
        0.5 * (kp1 - pc) * (gp + G[j, kp1])
        + (H[j, kq] - H[j, kp1])
        + 0.5 * (qc - kq) * (G[j, kq] + gq)
    )
    inner = np.where(kp == kq, same, split)
    return inner + G[j, W] * (np.maximum(q, W) - np.maximum(p, W))


def _line_integrals(r, u0, v0, u1, v1) -> np.ndarray:
    """``∫ G(u, v) dv`` along each straight segment ``(u0, v0) -> (u1, v1)`` (pixel
    coordinates, (N,) each) over the raster ``r`` (zero off it)."""
    rows = r.shape[0]
    out = np.zeros(u0.shape)
    dv = v1 - v0
    lo, hi = np.minimum(v0, v1), np.maximum(v0, v1)
    moving = dv != 0
    for r0 in range(0, rows, _CHUNK_ROWS):
        r1 = min(r0 + _CHUNK_ROWS, rows)
        sel = np.flatnonzero(moving & (hi > r0) & (lo < r1))
        if sel.size == 0:
            continue
        block = r[r0:r1]
        G = np.zeros((r1 - r0, block.shape[1] + 1))
        np.cumsum(block, axis=1, out=G[:, 1:])
        H = np.zeros_like(G)
        np.cumsum(0.5 * (G[:, :-1] + G[:, 1:]), axis=1, out=H[:, 1:])
        a, b = np.clip(lo[sel], r0, r1), np.clip(hi[sel], r0, r1)
        first = np.floor(a).astype(int)
        last = np.maximum(np.ceil(b).astype(int) - 1, first)
        su0, sv0, sdu, sdv = u0[sel], v0[sel], (u1 - u0)[sel], dv[sel]
        for k in range(int((last - first).max()) + 1):
            j = first + k
            va, vb = np.maximum(a, j), np.minimum(b, j + 1)
            keep = (j <= last) & (vb > va) & (j < r1)
            if not keep.any():
                continue
            jj, va, vb = j[keep], va[keep], vb[keep]
            ua = su0[keep] + sdu[keep] * (va - sv0[keep]) / sdv[keep]
            ub = su0[keep] + sdu[keep] * (vb - sv0[keep]) / sdv[keep]
            p, q = np.minimum(ua, ub), np.maximum(ua, ub)
            span = q - p
            integral = _row_integral(G, H, block, jj - r0, p, q)
            at_p = _row_g(G, block, jj - r0, np.clip(p, 0, block.shape[1]))
            mean = np.where(span > 0, integral / np.where(span > 0, span, 1.0), at_p)
            out[sel[keep]] += np.sign(sdv[keep]) * (vb - va) * mean
    return out


def _cell_sums(edge_h, edge_v) -> np.ndarray:
    """Counter-clockwise (in the field frame) sums of edge integrals per cell:
    bottom + right - top - left."""
    return edge_h[:-1] + edge_v[:, 1:] - edge_h[1:] - edge_v[:, :-1]


def cell_means(raster: Raster, field: FieldSpec, weights=None):
    """Area-weighted means of a raster over the field's cells.

    Parameters
    ----------
    raster : Raster
    field : FieldSpec
    weights : (rows, cols) float array, optional
        The pixel values to average (default ``raster.values``); invalid pixels are
        ignored either way.

    Returns
    -------
    mean : (ny, nx) float array
        The mean over the part of each cell the raster covers (NaN where it covers
        nothing).
    coverage : (ny, nx) float array in [0, 1]
        The fraction of each cell's area covered by valid pixels.
    """
    values = raster.values if weights is None else np.asarray(weights, dtype=float)
    valid = raster.valid.astype(float)
    ny, nx = field.shape
    c = field.cell_size
    gx, gy = np.meshgrid(np.arange(nx + 1) * c, np.arange(ny + 1) * c)
    u, v = raster.to_pixels(np.column_stack([gx.ravel(), gy.ravel()]))
    u, v = u.reshape(ny + 1, nx + 1), v.reshape(ny + 1, nx + 1)
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        raise ValueError("the raster's placement maps some cell corners to no pixel")
    h = (u[:, :-1], v[:, :-1], u[:, 1:], v[:, 1:])  # (ny+1, nx) edges west -> east
    w = (u[:-1], v[:-1], u[1:], v[1:])  # (ny, nx+1) edges south -> north
    area = _cell_sums(*(0.5 * (e[0] + e[2]) * (e[3] - e[1]) for e in (h, w)))  # shoelace

    def integral(r):
        hs = _line_integrals(r, *(a.ravel() for a in h)).reshape(ny + 1, nx)
        vs = _line_integrals(r, *(a.ravel() for a in w)).reshape(ny, nx + 1)
        return _cell_sums(hs, vs)

    covered = integral(valid)
    total = integral(np.where(raster.valid, values, 0.0))
    coverage = np.clip(covered / area, 0.0, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(coverage > FRACTION_TOL, total / covered, np.nan)
    return mean, coverage


def _check_covered(coverage: np.ndarray, field: FieldSpec, what: str) -> None:
    """Refuse a raster that covers no part of some map cell."""
    bare = coverage <= FRACTION_TOL
    if field.inside is not None:
        bare &= field.inside
    if bare.any():
        iy, ix = (int(i[0]) for i in np.nonzero(bare))
        xs, ys = field.cell_centres()
        raise ValueError(
            f"{what} covers no part of {int(bare.sum()):,} map cell(s), e.g. the cell "
            f"centred at ({xs[ix]:g}, {ys[iy]:g}) m; the raster must cover the field "
            "(check origin_m / resolution_m or the [geo] origin)"
        )


# ----------------------------------------------------------------------------- the two uses


@dataclass(frozen=True, eq=False)
class RasterWeeds(MaskField):
    """A :class:`~ipp_opt.field.MaskField` resampled from a raster weed map: a cell is
    weed when more than ``threshold`` of its covered area is weed pixels.

    ``path``, ``resolution_m``, ``origin_m``, ``band`` and ``threshold`` record where it
    came from (a scenario file writes them back); :meth:`read` makes one.
    """

    path: str = ""
    resolution_m: float | None = None
    origin_m: tuple | None = None
    band: int = 1
    threshold: float = 0.5
    weed_fraction: np.ndarray | None = None  # (ny, nx), of the covered area

    @classmethod
    def read(cls, path, field: FieldSpec, threshold: float = 0.5, resolution_m=None,
             origin_m=None, frame=None, band: int = 1) -> RasterWeeds:  # fmt: skip
        """Read the raster at ``path`` (see :func:`read_raster`) and resample it to
        ``field``'s cells; ``threshold`` in [0, 1)."""
        threshold = finite("threshold", threshold)
        if not 0.0 <= threshold < 1.0:
            raise ValueError(f"threshold must lie in [0, 1), got {threshold!r}")
        path = Path(path).resolve()
        raster = read_raster(path, resolution_m, origin_m, frame, band)
        weed = (raster.values > 0.5).astype(float)
        fraction, coverage = cell_means(raster, field, weed)
        _check_covered(coverage, field, f"raster {str(path)!r}")
        fraction = np.nan_to_num(fraction, nan=0.0)
        fraction.setflags(write=False)
        mask = fraction > threshold + FRACTION_TOL
        return cls(mask, str(path), raster.resolution_m, raster.origin_m, int(band),
                   threshold, fraction)  # fmt: skip


@dataclass(frozen=True, eq=False)
class RasterPrior:
    """A per-cell prior P(weed), the area-weighted mean of a raster of probabilities.

    Attributes
    ----------
    probabilities : (ny, nx) float array in ``[PRIOR_EPS, 1 - PRIOR_EPS]``
    path, resolution_m, origin_m, band : where it came from (``path`` empty when
        given as an array)
    """

    probabilities: np.ndarray
    path: str = ""
    resolution_m: float | None = None
    origin_m: tuple | None = None
    band: int = 1

    def __post_init__(self):
        p = np.array(self.probabilities, dtype=float)
        if p.ndim != 2 or p.size == 0:
            raise ValueError(f"prior must be a 2-D array of probabilities, got shape {p.shape}")
        if not np.all((p >= 0) & (p <= 1)):  # also refuses NaN
            bad = p[~((p >= 0) & (p <= 1))][0]
            raise ValueError(f"prior probabilities must lie in [0, 1], got {bad!r}")
        p = np.clip(p, PRIOR_EPS, 1.0 - PRIOR_EPS)
        p.setflags(write=False)
        object.__setattr__(self, "probabilities", p)

    @property
    def logodds(self) -> np.ndarray:
        """(ny, nx) float: ``log(p / (1 - p))``, finite."""
        p = self.probabilities
        return np.log(p) - np.log1p(-p)

    @classmethod
    def read(cls, path, field: FieldSpec, resolution_m=None, origin_m=None, frame=None,
             band: int = 1) -> RasterPrior:  # fmt: skip
        """Read the raster at ``path`` (see :func:`read_raster`; values in [0, 1]) and
        take its area-weighted mean over ``field``'s cells."""
        path = Path(path).resolve()
        raster = read_raster(path, resolution_m, origin_m, frame, band)
        vals = raster.values[raster.valid]
        if vals.size and not (vals.min() >= 0 and vals.max() <= 1):
            raise ValueError(
                f"raster {str(path)!r}: prior values must lie in [0, 1] (probabilities), "
                f"got {vals.min():g} to {vals.max():g}; scale it"
            )
        mean, coverage = cell_means(raster, field)
        _check_covered(coverage, field, f"raster {str(path)!r}")
        mean = np.nan_to_num(mean, nan=0.5)  # off-map cells only (fixed in the belief)
        return cls(np.clip(mean, 0.0, 1.0), str(path), raster.resolution_m, raster.origin_m,
                   int(band))  # fmt: skip

    def check_field(self, field: FieldSpec) -> None:
        """Refuse a prior whose shape is not the field grid's."""
        if self.probabilities.shape != field.shape:
            raise ValueError(
                f"prior shape {self.probabilities.shape} does not match the field grid "
                f"{field.shape} ({field.size_x} x {field.size_y} m at {field.cell_size} m cells)"
            )

