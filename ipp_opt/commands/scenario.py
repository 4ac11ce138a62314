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
        "scenario on it, in local metres with its [geo] origin (docs/field_input.md). --regime "
        "prints instead where a formulation's missions of the scenario start: its start pace, "
        "its lattice and what the pace gate does there.",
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
    p.add_argument(
        "--regime",
        action="store_true",
        help="instead of the TOML, print the scenario's start regime for the formulation: "
        "its start pace (greedy's expected rate x budget / the prior's value), whether the "
        "field cut the lattice, and whether the pace gate optimises at every replan "
        "(docs/suite.md, 'The start threshold')",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--formulation",
        default=None,
        help="with --regime: a named formulation (default: the recommended one)",
    )
    which.add_argument(
        "--formulation-file",
        metavar="FILE.toml",
        help="with --regime: the formulation in FILE's [formulation] table",
    )
    p.set_defaults(func=run)


def regime_text(formulation, scenario) -> str:
    """Lines saying ``formulation``'s start regime on ``scenario``."""
    from ipp_opt.planning.regime import NotAPlanner, start_regime

    try:
        r = start_regime(formulation, scenario)
    except NotAPlanner:
        raise ValueError(
            f"--regime needs a planner formulation (one with a gate); {formulation.name} is not one"
        ) from None
    lattice = {True: "the whole grid", False: "cut by the field's boundary or zones"}
    if formulation.gate is None:
        gate = "none: the formulation's optimiser (if any) runs at every replan"
    elif r.threshold is None:
        gate = "no start threshold: the gate decides at each replan"
    elif r.optimises_throughout:
        gate = f"start threshold {r.threshold:g} here: optimises at every replan"
    else:
        gate = f"start threshold {r.threshold:g} here: the per-replan rule decides"
    return (
        f"formulation  {formulation.name}\n"
        f"start pace   {r.pace:.3f} (1: the whole budget clears the prior at greedy's pace)\n"
        f"lattice      {lattice.get(r.lattice_regular, 'of unknown regularity')}\n"
        f"gate         {gate}\n"
    )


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
    if not args.regime and (args.formulation is not None or args.formulation_file is not None):
        raise ValueError("--formulation and --formulation-file go with --regime")
    if args.regime and args.list:
        raise ValueError("--regime needs a scenario: FILE, NAME, --default or --field")
    if args.list:
        listed = suite.entries()
        width = max(len(n) for n, _ in listed)
        for name, why in listed:
            print(f"{name:<{width}}  {why}")
        return 0
    if args.regime:  # the formulation first: a bad one fails before the scenario is read
        from ipp_opt.commands.mission import read_formulation

        formulation = read_formulation(args)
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
    if args.regime:
        print(regime_text(formulation, scenario), end="")
        return 0
    print(scenario_io.dumps(scenario), end="")
    return 0
