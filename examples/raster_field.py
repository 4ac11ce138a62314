"""A mission on a field drawn in GIS, with a weed map and a prior from rasters.

Reads ``examples/data/raster_field.toml`` (made by ``examples/make_weed_raster.py``:
the field of ``field.geojson`` in local metres with its ``[geo]`` origin, weeds from the
UTM GeoTIFF ``weed_map.tif`` resampled by area to the 0.5 m cells, the prior from
``weed_prior.png``), flies ``information-none`` on it with ``ipp-opt mission`` (which
checks every flown piece against the field, the zones and the limits) and exports a
QGroundControl plan placed by the scenario's origin (no ``--origin`` needed)::

    .venv/bin/python examples/raster_field.py            # 120 s budget: out/raster_field/
    .venv/bin/python examples/raster_field.py --fast     # 20 s budget (the test suite)

The same from the command line::

    ipp-opt mission --scenario examples/data/raster_field.toml --out out/raster_field
    ipp-opt export out/raster_field --format qgc --out out/raster_field.plan
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "data" / "raster_field.toml"
FAST_BUDGET_S = 20.0


def main(argv=None) -> int:
    from ipp_opt.cli import main as cli
    from ipp_opt.scenario_io import load

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fast", action="store_true", help=f"{FAST_BUDGET_S:g} s budget")
    parser.add_argument("--out", default="out", help="folder for the results (default out/)")
    args = parser.parse_args(argv)
    scenario = load(SCENARIO)
    f = scenario.field
    print(f"field {f.size_x:g} x {f.size_y:g} m, {f.n_inside:,} map cells, "
          f"{int(scenario.weeds.mask.sum()):,} weed cells; origin "
          f"{scenario.geo.latitude:.6f}, {scenario.geo.longitude:.6f}")  # fmt: skip
    out = Path(args.out) / "raster_field"
    budget = FAST_BUDGET_S if args.fast else scenario.budget_s
    mission = ["mission", "--scenario", str(SCENARIO), "--formulation", "information-none"]
    code = cli([*mission, "--budget", f"{budget:g}", "--out", str(out), "--force", "--no-progress"])
    if code:
        return code
    return cli(["export", str(out), "--format", "qgc", "--out", str(out) + ".plan"])


if __name__ == "__main__":
    sys.exit(main())
