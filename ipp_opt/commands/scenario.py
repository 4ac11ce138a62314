"""``ipp-opt scenario``: print the default scenario as TOML, check a scenario file, or
make one from a field drawn in GIS (GeoJSON or KML)."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser(
        "scenario",
        help="print the default scenario as TOML, check a scenario file, list the suite, "
        "or make a scenario from a GeoJSON/KML field",
        description="Print the seed paper's default scenario as TOML (--default), a starting "
        "point for your own (`ipp-opt scenario --default > s.toml`), or read FILE, check it "
        "and print it with every key explicit. The check is the one missions make as they "
        "start: the start against the field, the zones and the limits, the weed map "
        "against the grid, the lawnmower reference's plan and, from a moving start, a way "
        "to stop inside the field; a file that passes can start every mission. --field "
        "reads a field polygon (and no-fly zones) drawn in WGS 84 and prints the default "
        "scenario on it, in local metres with its [geo] origin (docs/field_input.md).",
    )
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument(
        "file",
        nargs="?",
        help="a scenario TOML file, or a suite scenario's NAME, to check and print",
    )
    group.add_argument("--default", action="store_true", help="print the default scenario")
    group.add_argument(
        "--list", action="store_true", help="list the shipped suite's scenarios (docs/suite.md)"
    )
    group.add_argument(
        "--field",
        metavar="GEOFILE",
        help="a GeoJSON or KML file (WGS 84) with the field polygon and optional no-fly "
        'zones (marked "ipp_opt": "no-fly"): print the default scenario on that field',
    )
    p.add_argument(
        "--origin",
        metavar="LAT,LON[,ALT_AMSL]",
        help="with --field: the field frame's origin, south-west of every point (default: "
        "the south-west corner of the field's east-north bounding box, altitude 0)",
    )
    p.add_argument(
        "--cell-size",
        default="0.5",
        metavar="M",
        help="with --field: the grid's cell side in metres (default 0.5)",
    )
    p.set_defaults(func=run)


def _from_field(args):
    """The default scenario on the field of ``args.field``."""
    import dataclasses

    from ipp_opt.geo_input import local_field, read_field
    from ipp_opt.geodesy import FieldFrame
    from ipp_opt.scenario import Scenario

    try:
        cell = float(args.cell_size)
    except ValueError:
        raise ValueError(f"--cell-size must be a number, got {args.cell_size!r}") from None
    if not cell > 0 or cell == float("inf"):
        raise ValueError(f"--cell-size must be positive and finite, got {args.cell_size!r}")
    origin = None if args.origin is None else FieldFrame.parse(args.origin)
    field, frame = local_field(read_field(args.field), origin, cell)
    try:
        return dataclasses.replace(Scenario(), field=field, geo=frame)
    except ValueError as exc:
        raise ValueError(f"{args.field}: {exc}") from None


def run(args) -> int:
    from ipp_opt import scenario_io, suite
    from ipp_opt.planning.start import check_mission_start
    from ipp_opt.scenario import Scenario

    if args.field is None and (args.origin is not None or args.cell_size != "0.5"):
        raise ValueError("--origin and --cell-size go with --field")
    if args.list:
        listed = suite.entries()
        width = max(len(n) for n, _ in listed)
        for name, why in listed:
            print(f"{name:<{width}}  {why}")
        return 0
    if args.field is not None:
        scenario, name = _from_field(args), args.field
    elif args.default:
        scenario, name = Scenario(), None
    else:
        scenario, name = scenario_io.load(suite.resolve(args.file)), args.file
    if name is not None:
        try:
            check_mission_start(scenario)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    print(scenario_io.dumps(scenario), end="")
    return 0
