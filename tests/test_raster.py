"""Raster weed maps and priors (``ipp_opt.raster``; ``[weeds] kind = "raster"``,
``[prior] raster``): area-weighted resampling against hand-computed weights, against
brute-force supersampling on a turned raster, mass conservation; GeoTIFFs in UTM and
WGS 84 placed by the ``[geo]`` origin (checked with pymap3d and rasterio's inverse
transform, not the forward path); the per-cell prior; hostile files; a mission."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from PIL import Image

from ipp_opt import raster as raster_mod
from ipp_opt import scenario_io
from ipp_opt.belief import LOGODDS_CLAMP, OccupancyGrid
from ipp_opt.field import FieldSpec
from ipp_opt.raster import PRIOR_EPS, Raster, RasterPrior, cell_means
from ipp_opt.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (47.3977, 8.5456, 400.0)
PATTERN = [[1, 1, 0, 0],  # image rows, north first
           [1, 0, 0, 0],
           [0, 0, 1, 1],
           [0, 0, 1, 1]]  # fmt: skip


def png(path: Path, grey) -> Path:
    Image.fromarray(np.asarray(grey, dtype=np.uint8)).save(path)
    return path


def scenario(tmp_path: Path, body: str, field="size_x = 2.0\nsize_y = 2.0\ncell_size = 1.0"):
    text = f"budget_s = 10.0\n[field]\n{field}\n{body}"
    return scenario_io.loads(text, base_dir=tmp_path, source="s.toml")


# ----------------------------------------------------------------------------- hand-computed


def test_aligned_4x4_raster_onto_2x2_cells(tmp_path):
    png(tmp_path / "w.png", 255 * np.array(PATTERN))
    body = '[weeds]\nkind = "raster"\npath = "w.png"\nresolution_m = 0.5\nthreshold = {}\n'
    s = scenario(tmp_path, body.format(0.5))
    # cells, row 0 south: SW = image rows 2-3 cols 0-1 (0 of 4 pixels weed), SE = 4 of 4,
    # NW = 3 of 4, NE = 0 of 4
    np.testing.assert_array_equal(s.weeds.weed_fraction, [[0.0, 1.0], [0.75, 0.0]])
    np.testing.assert_array_equal(s.weeds.mask, [[False, True], [True, False]])
    np.testing.assert_array_equal(s.sample_truth(np.random.default_rng(0)), s.weeds.mask)
    assert not scenario(tmp_path, body.format(0.75)).weeds.mask[1, 0]  # 0.75 does not exceed
    assert scenario(tmp_path, body.format(0.7)).weeds.mask[1, 0]
    assert scenario(tmp_path, body.format(0.0)).weeds.mask.sum() == 2  # any weed pixel


# A 4 x 4 raster at 0.6 m/px with its south-west corner at (-0.2, 0.1) m over 1 m cells.
# Column edges -0.2, 0.4, 1.0, 1.6, 2.2: cell column 0 = 0.4 m of pixel column 0 and
# 0.6 m of column 1; cell column 1 = 0.6 m of column 2 and 0.4 m of column 3.
# Row edges (south up) 0.1, 0.7, 1.3, 1.9, 2.5 = image rows 3, 2, 1, 0: cell row 0 =
# 0.6 m of image row 3 and 0.3 m of row 2 (0.1 m uncovered); cell row 1 = 0.3 m of row
# 2, 0.6 m of row 1 and 0.1 m of row 0.
WX = [{0: 0.4, 1: 0.6}, {2: 0.6, 3: 0.4}]
WY = [{3: 0.6, 2: 0.3}, {2: 0.3, 1: 0.6, 0: 0.1}]


def hand_mean(values, iy, ix):
    num = sum(wr * wc * values[r][c] for r, wr in WY[iy].items() for c, wc in WX[ix].items())
    return num / (sum(WY[iy].values()) * sum(WX[ix].values()))


def test_offset_raster_area_weights_by_hand(tmp_path):
    grey = [[17 * (4 * i + j) for j in range(4)] for i in range(4)]  # grey / 255 = (4i+j)/15
    png(tmp_path / "p.png", grey)
    place = "resolution_m = 0.6\norigin_m = [-0.2, 0.1]\n"
    s = scenario(tmp_path, '[prior]\nraster = "p.png"\n' + place)
    want = [[hand_mean([[(4 * i + j) / 15 for j in range(4)] for i in range(4)], iy, ix)
             for ix in range(2)] for iy in range(2)]  # fmt: skip
    np.testing.assert_allclose(s.prior.probabilities, want, rtol=0, atol=1e-12)
    r = raster_mod.read_raster(tmp_path / "p.png", 0.6, (-0.2, 0.1))
    _, coverage = cell_means(r, s.field)
    np.testing.assert_allclose(coverage, [[0.9, 0.9], [1.0, 1.0]], atol=1e-12)
    png(tmp_path / "w.png", 255 * np.array(PATTERN))
    w = scenario(tmp_path, '[weeds]\nkind = "raster"\npath = "w.png"\n' + place
                 + "threshold = 0.3\n").weeds  # fmt: skip
    want = [[hand_mean(PATTERN, iy, ix) for ix in range(2)] for iy in range(2)]
    # SW: no weed pixel; SE: (0.6 + 0.3) * 1.0 / 0.9 = 1; NW: 0.6 * 0.4 (image row 1,
    # column 0) + 0.1 * 1.0 (row 0) = 0.34; NE: 0.3 * 1.0 (row 2) = 0.3, not above 0.3
    np.testing.assert_allclose(want, [[0.0, 1.0], [0.34, 0.3]], atol=1e-12)
    np.testing.assert_allclose(w.weed_fraction, want, atol=1e-12)
    np.testing.assert_array_equal(w.mask, [[False, True], [True, False]])


class Turned(Raster):
    """A raster turned by ``0.3`` rad about (1, 0.5) m, at 0.11 m/px."""

    def to_pixels(self, xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        c, s = np.cos(0.3), np.sin(0.3)
        x, y = xy[:, 0] - 1.0, xy[:, 1] - 0.5
        return (c * x + s * y) / 0.11, self.values.shape[0] - (-s * x + c * y) / 0.11


def test_turned_raster_matches_brute_force_supersampling():
    rng = np.random.default_rng(1)
    values, valid = rng.random((30, 26)), rng.random((30, 26)) > 0.1
    r = Turned(values, valid, resolution_m=1.0, origin_m=(0.0, 0.0))
    field = FieldSpec(3.0, 2.5, 0.5)
    mean, coverage = cell_means(r, field)
    k = 100  # k x k midpoints per cell, each takes the pixel it falls in
    offs = (np.arange(k) + 0.5) / k * field.cell_size
    for iy in range(field.shape[0]):
        for ix in range(field.shape[1]):
            X, Y = np.meshgrid(ix * 0.5 + offs, iy * 0.5 + offs)
            u, v = r.to_pixels(np.column_stack([X.ravel(), Y.ravel()]))
            iu, iv = np.floor(u).astype(int), np.floor(v).astype(int)
            ok = (iu >= 0) & (iu < 26) & (iv >= 0) & (iv < 30)
            ok[ok] = valid[iv[ok], iu[ok]]
            assert coverage[iy, ix] == pytest.approx(ok.mean(), abs=5e-3)
            if ok.mean() > 0.05:
                assert mean[iy, ix] == pytest.approx(values[iv[ok], iu[ok]].mean(), abs=5e-3)


def test_area_integrals_conserve_mass():
    """A raster wholly inside the grid: cell means x covered areas sum to its total."""
    rng = np.random.default_rng(2)
    values = rng.random((17, 23))
    r = Turned(values, np.ones(values.shape, dtype=bool), resolution_m=1.0, origin_m=(0, 0))
    field = FieldSpec(5.0, 5.0, 0.5)
    mean, coverage = cell_means(dataclasses.replace(r), field)
    px_area = 0.11**2
    covered = coverage * field.cell_size**2
    assert covered.sum() == pytest.approx(values.size * px_area, rel=1e-12)
    assert np.nansum(mean * covered) == pytest.approx(values.sum() * px_area, rel=1e-12)


# ----------------------------------------------------------------------------- GeoTIFF


def geotiff(path: Path, crs: str, res, weed_rect, nodata_rect=None) -> Path:
    """A GeoTIFF over the 30 x 20 m field at ORIGIN in ``crs``, weed where a pixel's
    centre lies in ``weed_rect`` (field metres), placed by pymap3d's geodetic2enu of
    rasterio's inverse transform (not the code under test)."""
    import rasterio
    from rasterio.transform import Affine
    from rasterio.warp import transform

    lat, lon, _ = pymap3d.enu2geodetic(np.array([-3.0, 33.0]), np.array([-3.0, 23.0]),
                                       0.0, *ORIGIN)  # fmt: skip
    xs, ys = transform("EPSG:4326", crs, list(lon), list(lat))
    west, north = min(xs), max(ys)
    w, h = int((max(xs) - west) / res) + 1, int((north - min(ys)) / res) + 1
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    X, Y = west + cols * res, north - rows * res
    plon, plat = transform(crs, "EPSG:4326", X.ravel().tolist(), Y.ravel().tolist())
    e, n, _ = pymap3d.geodetic2enu(np.array(plat), np.array(plon), ORIGIN[2], *ORIGIN)
    e, n = e.reshape(h, w), n.reshape(h, w)

    def inside(rect):
        x0, x1, y0, y1 = rect
        return (e >= x0) & (e < x1) & (n >= y0) & (n < y1)

    data = inside(weed_rect).astype(np.uint8)
    if nodata_rect is not None:
        data[inside(nodata_rect)] = 255
    with rasterio.open(path, "w", driver="GTiff", width=w, height=h, count=1, dtype="uint8",
                       crs=crs, transform=Affine(res, 0, west, 0, -res, north),
                       nodata=255) as ds:  # fmt: skip
        ds.write(data, 1)
    return path


GEO = f"[geo]\norigin = {list(ORIGIN)}\n"
FIELD_30x20 = "size_x = 30.0\nsize_y = 20.0\ncell_size = 1.0"


@pytest.mark.parametrize("crs,res", [("EPSG:32632", 0.1), ("EPSG:4326", 1.2e-6)],
                         ids=["utm32n", "wgs84"])  # fmt: skip
def test_geotiff_is_placed_by_the_geo_origin(tmp_path, crs, res):
    geotiff(tmp_path / "w.tif", crs, res, (10, 20, 5, 12))
    s = scenario(tmp_path, GEO + '[weeds]\nkind = "raster"\npath = "w.tif"\n', FIELD_30x20)
    want = np.zeros((20, 30), dtype=bool)
    want[5:12, 10:20] = True  # the rectangle's edges are cell edges
    np.testing.assert_array_equal(s.weeds.mask, want)
    frac = s.weeds.weed_fraction
    assert np.abs(frac - want).max() < 0.2  # only partial pixels along the edges


def test_geotiff_nodata_is_not_covered(tmp_path):
    geotiff(tmp_path / "w.tif", "EPSG:32632", 0.1, (10, 20, 5, 12), nodata_rect=(-5, 40, 14.5, 40))
    body = GEO + '[weeds]\nkind = "raster"\npath = "w.tif"\n'
    with pytest.raises(ValueError, match=r"s\.toml: weeds\.path: raster .*w\.tif' covers no "
                                         r"part of 150 map cell"):  # fmt: skip
        scenario(tmp_path, body, FIELD_30x20)
    field = "boundary = [[0, 0], [30, 0], [30, 14], [0, 14]]\n" + FIELD_30x20
    s = scenario(tmp_path, body, field)  # the map stops short of the nodata rows
    assert s.weeds.mask.sum() == 70


# ----------------------------------------------------------------------------- priors


def test_prior_mean_is_clipped_and_feeds_the_belief(tmp_path):
    png(tmp_path / "p.png", [[0, 255], [255, 0]])
    s = scenario(tmp_path, '[prior]\nraster = "p.png"\nresolution_m = 1.0\n')
    hi, lo = 1 - PRIOR_EPS, PRIOR_EPS
    np.testing.assert_array_equal(s.prior.probabilities, [[hi, lo], [lo, hi]])
    np.testing.assert_array_equal(s.belief().logodds, [[20.0, -20.0], [-20.0, 20.0]])
    assert LOGODDS_CLAMP == 20.0
    const = RasterPrior(np.full((2, 2), 0.3))
    grid = dataclasses.replace(s, prior=const).belief()
    np.testing.assert_allclose(grid.logodds, np.log(0.3 / 0.7), rtol=0, atol=1e-12)
    scalar = dataclasses.replace(s, prior=0.3).belief()  # the scalar path, unchanged
    np.testing.assert_array_equal(scalar.logodds, OccupancyGrid((2, 2), prior=0.3).logodds)


def test_prior_cells_outside_a_polygon_stay_fixed(tmp_path):
    png(tmp_path / "p.png", np.full((6, 6), 51))
    field = "size_x = 6.0\nsize_y = 6.0\ncell_size = 1.0\nboundary = [[0, 0], [6, 0], [0, 6]]"
    s = scenario(tmp_path, '[prior]\nraster = "p.png"\nresolution_m = 1.0\n', field)
    belief = s.belief()
    assert belief.logodds[5, 5] == -LOGODDS_CLAMP
    assert belief.logodds[0, 0] == pytest.approx(np.log(0.2 / 0.8), abs=1e-12)


# ----------------------------------------------------------------------------- files


def test_toml_round_trips(tmp_path):
    png(tmp_path / "w.png", 255 * np.array(PATTERN))
    png(tmp_path / "p.png", [[40, 80], [120, 160]])
    body = (GEO + '[prior]\nraster = "p.png"\nresolution_m = 1.0\n[weeds]\nkind = "raster"\n'
            'path = "w.png"\nresolution_m = 0.5\nthreshold = 0.6\n')  # fmt: skip
    s = scenario(tmp_path, body)
    text = scenario_io.dumps(s, relative_to=tmp_path)
    assert 'path = "w.png"' in text and 'raster = "p.png"' in text and "[geo]" in text
    again = scenario_io.loads(text, base_dir=tmp_path)
    assert scenario_io.same(s, again) and again.geo == s.geo
    assert again.weeds.threshold == 0.6
    record = scenario_io.loads(scenario_io.dumps(s, inline_mask=True))  # self-contained
    assert scenario_io.same(s, record) and "cells" in scenario_io.dumps(s, inline_mask=True)
    assert not scenario_io.same(s, dataclasses.replace(s, prior=0.5))


@pytest.fixture
def files(tmp_path):
    png(tmp_path / "w.png", 255 * np.array(PATTERN))
    (tmp_path / "junk.png").write_bytes(b"not an image")
    geotiff(tmp_path / "g.tif", "EPSG:32632", 0.5, (0, 1, 0, 1))
    import rasterio

    with rasterio.open(tmp_path / "big.tif", "w", driver="GTiff", width=2, height=2, count=1,
                       dtype="float32", crs="EPSG:32632",
                       transform=rasterio.Affine(1, 0, 5e5, 0, -1, 5e6)) as ds:  # fmt: skip
        ds.write(np.full((1, 2, 2), 3.0, dtype=np.float32))
    return tmp_path


W = '[weeds]\nkind = "raster"\n'
HOSTILE = {
    "missing": (W + 'path = "nope.png"\nresolution_m = 1.0\n', r"weeds\.path: raster file .*nope"),
    "junk": (W + 'path = "junk.png"\nresolution_m = 1.0\n', r"weeds\.path: raster .*junk\.png"
             r".* not a readable image"),
    "no-resolution": (W + 'path = "w.png"\n', r"weeds\.path: .*no georeference: give its "
                      r"resolution_m"),
    "bad-resolution": (W + 'path = "w.png"\nresolution_m = -1\n', r"resolution_m must be > 0"),
    "georef-with-resolution": (GEO + W + 'path = "g.tif"\nresolution_m = 1.0\n',
                               "is georeferenced, so .* leave out resolution_m"),
    "georef-without-geo": (W + 'path = "g.tif"\n', r"needs a \[geo\] origin"),
    "not-covering": (W + 'path = "w.png"\nresolution_m = 0.1\n', r"covers no part of"),
    "threshold": (W + 'path = "w.png"\nresolution_m = 0.5\nthreshold = 1.0\n',
                  r"threshold must lie in \[0, 1\)"),
    "unknown-key": (W + 'path = "w.png"\nresolution = 0.5\n', "unknown key weeds.resolution"),
    "no-path": (W + "resolution_m = 0.5\n", r"weeds\.path \(the raster file\) is required"),
    "prior-range": ('[prior]\nraster = "big.tif"\n' + GEO, r"prior\.raster: .*prior values must "
                    r"lie in \[0, 1\]"),
    "prior-cells": ("[prior]\ncells = [[0.5]]\n", r"prior\.cells: prior shape \(1, 1\) does "
                    "not match"),
    "band": (GEO + W + 'path = "g.tif"\nband = 2\n', r"has 1 band\(s\), got band=2"),
    "geo-origin": ('[geo]\norigin = [95.0, 8.0]\n', r"geo\.latitude must lie in \(-90, 90\)"),
}  # fmt: skip


@pytest.mark.parametrize("case", HOSTILE, ids=list(HOSTILE))
def test_hostile_rasters_are_one_line_errors(files, case):
    body, pattern = HOSTILE[case]
    with pytest.raises(ValueError, match=r"^s\.toml: ") as info:
        scenario(files, body)
    assert "\n" not in str(info.value)
    assert __import__("re").search(pattern, str(info.value)), str(info.value)


def test_too_many_pixels_and_no_rasterio(files, monkeypatch):
    monkeypatch.setattr(raster_mod, "MAX_RASTER_PIXELS", 15)
    with pytest.raises(ValueError, match=r"weeds\.path: raster .*w\.png' has 4 x 4 = 16 pixels"):
        scenario(files, W + 'path = "w.png"\nresolution_m = 0.5\n')
    monkeypatch.setitem(sys.modules, "rasterio", None)
    with pytest.raises(ValueError, match=r"needs rasterio: pip install ipp-opt\[geo\]"):
        scenario(files, GEO + W + 'path = "g.tif"\n')


# ----------------------------------------------------------------------------- missions


def test_a_short_mission_on_the_example_raster_scenario():
    import formulations
    from ipp_opt.planning.mission import run_mission

    s = scenario_io.load(ROOT / "examples" / "data" / "raster_field.toml")
    assert s.geo is not None and isinstance(s.prior, RasterPrior)
    assert 0 < s.weeds.mask[s.field.inside].mean() < 0.2
    s = dataclasses.replace(s, budget_s=10.0)
    result = run_mission(s, formulations.get("information-none"), seed=0)
    np.testing.assert_array_equal(result.truth, s.weeds.mask & s.field.inside)
    assert result.final.entropy_bits < s.belief().entropy()


def test_scenario_default_prior_is_unchanged():
    assert Scenario().prior == 0.5 and Scenario().geo is None
    assert "[geo]" not in scenario_io.dumps(Scenario()) and "[prior]" not in scenario_io.dumps(
        Scenario()
    )
