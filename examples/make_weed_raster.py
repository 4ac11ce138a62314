"""Make the georeferenced example field of ``examples/data/``: a field drawn in WGS 84,
a weed-map GeoTIFF and a prior image, and the scenario that reads them.

* ``field.geojson``: an 85 x 60 m field near Zürich (WGS 84) with a pond (a hole of the
  field polygon, a no-fly zone) and a pylon's keep-out square (``"ipp_opt": "no-fly"``),
  as QGIS would export it;
* ``weed_map.tif``: the weed map a segmentation of a drone orthomosaic would give, a
  GeoTIFF in UTM zone 32N (EPSG:32632) at 0.2 m/px, 0/1 (deterministic, fixed seed):
  crop rows running north-south every 1.5 m, weeds between them, denser in a few patches;
* ``weed_prior.png``: last season's weed density at 4 m/px (grey level = P(weed)),
  placed in the field frame by ``resolution_m`` and ``origin_m``;
* ``raster_field.toml``: the scenario (``ipp-opt scenario --field`` on the field, then
  ``[weeds] kind = "raster"`` and ``[prior] raster``).

Run from the repository root (needs rasterio: ``pip install ipp-opt[geo]``)::

    python examples/make_weed_raster.py

and commit what it writes (about 30 kB together).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
SEED = 21
FIELD = [[8.54530, 47.39740], [8.54630, 47.39735], [8.54640, 47.39775], [8.54600, 47.39790],
         [8.54525, 47.39785]]  # fmt: skip
POND = [[8.54560, 47.39760], [8.54570, 47.39758], [8.54566, 47.39768]]
PYLON = [[8.54600, 47.39750], [8.54608, 47.39750], [8.54608, 47.39756], [8.54600, 47.39756]]
PIXEL_M = 0.2
PRIOR_PIXEL_M = 4.0
UTM = "EPSG:32632"


def closed(ring):
    return [*ring, ring[0]]


def write_geojson(path: Path) -> None:
    features = [
        {"type": "Feature", "properties": {"name": "Chlosterfeld"},
         "geometry": {"type": "Polygon", "coordinates": [closed(FIELD), closed(POND)]}},
        {"type": "Feature", "properties": {"name": "pylon", "ipp_opt": "no-fly"},
         "geometry": {"type": "Polygon", "coordinates": [closed(PYLON)]}},
    ]  # fmt: skip
    doc = {"type": "FeatureCollection", "name": "field", "features": features}
    path.write_text(json.dumps(doc, indent=1) + "\n")


def weed_map(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """(height, width) uint8 0/1, row 0 north: weeds between north-south crop rows."""
    y, x = np.mgrid[0:height, 0:width] * PIXEL_M
    density = np.full((height, width), 0.0015)
    for _ in range(4):
        cx, cy = rng.uniform(10, width * PIXEL_M - 10), rng.uniform(10, height * PIXEL_M - 10)
        ax, ay = rng.uniform(4, 9), rng.uniform(8, 16)
        density[((x - cx) / ax) ** 2 + ((y - cy) / ay) ** 2 <= 1] = 0.03
    on_row = np.abs((x % 1.5) - 0.75) > 0.6
    density[on_row] *= 0.2
    seeds = rng.random((height, width)) < density
    weeds = seeds.copy()  # each weed a plus of 5 pixels (~0.4 m across)
    weeds[1:] |= seeds[:-1]
    weeds[:-1] |= seeds[1:]
    weeds[:, 1:] |= seeds[:, :-1]
    weeds[:, :-1] |= seeds[:, 1:]
    return weeds.astype(np.uint8)


def write_geotiff(path: Path, rng: np.random.Generator) -> None:
    import rasterio
    from rasterio.transform import from_origin
    from rasterio.warp import transform

    lon, lat = np.array(FIELD).T
    xs, ys = transform("EPSG:4326", UTM, lon, lat)
    west, north = np.floor(min(xs)) - 2.0, np.ceil(max(ys)) + 2.0
    width = int(np.ceil((max(xs) + 2.0 - west) / PIXEL_M))
    height = int(np.ceil((north - (min(ys) - 2.0)) / PIXEL_M))
    data = weed_map(width, height, rng)
    profile = dict(driver="GTiff", width=width, height=height, count=1, dtype="uint8",
                   crs=UTM, transform=from_origin(west, north, PIXEL_M, PIXEL_M),
                   compress="deflate", predictor=2, nodata=255)  # fmt: skip
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data, 1)


def write_prior(path: Path, field, rng: np.random.Generator) -> None:
    from PIL import Image

    nx = int(np.ceil(field.size_x / PRIOR_PIXEL_M))
    ny = int(np.ceil(field.size_y / PRIOR_PIXEL_M))
    y, x = np.mgrid[0:ny, 0:nx]
    p = 0.35 + 0.25 * np.sin(x / 3.0 + rng.uniform(0, 6)) * np.cos(y / 4.0)
    Image.fromarray(np.round(255 * np.clip(p, 0.05, 0.95)).astype(np.uint8)).save(path)


def main() -> None:
    from ipp_opt.geo_input import local_field, read_field

    rng = np.random.default_rng(SEED)
    write_geojson(DATA / "field.geojson")
    field, frame = local_field(read_field(DATA / "field.geojson"))
    write_geotiff(DATA / "weed_map.tif", rng)
    write_prior(DATA / "weed_prior.png", field, rng)
    zones = "".join(f"\n[[field.no_fly]]\npolygon = {[list(p) for p in z]}\n" for z in field.no_fly)
    text = f"""# the example field of examples/make_weed_raster.py: drawn in WGS 84 (field.geojson,
# `ipp-opt scenario --field`), weeds from a UTM GeoTIFF, the prior from an image
budget_s = 120.0

[field]
size_x = {field.size_x}
size_y = {field.size_y}
cell_size = {field.cell_size}
boundary = {[list(p) for p in field.boundary]}
{zones}
[geo]
origin = [{frame.latitude!r}, {frame.longitude!r}, 0.0]

[weeds]
kind = "raster"
path = "weed_map.tif"   # georeferenced: placed by [geo] origin
threshold = 0.25        # weed when more than a quarter of the cell is weed pixels

[prior]
raster = "weed_prior.png"
resolution_m = {PRIOR_PIXEL_M}
origin_m = [0.0, 0.0]
"""
    (DATA / "raster_field.toml").write_text(text)
    for name in ("field.geojson", "weed_map.tif", "weed_prior.png", "raster_field.toml"):
        print(f"wrote {DATA / name} ({(DATA / name).stat().st_size:,} bytes)")


if __name__ == "__main__":
    main()
