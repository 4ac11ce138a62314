"""``ipp-opt scenario``: print the default scenario as TOML, or check a scenario file."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser(
        "scenario",
        help="print the default scenario as TOML, check a scenario file, list the suite",
        description="Print the seed paper's default scenario as TOML (--default), a starting "
        "point for your own (`ipp-opt scenario --default > s.toml`), or read FILE, check it "
        "and print it with every key explicit. The check is the one missions make as they "
        "start: the start against the field, the zones and the limits, the weed map "
        "against the grid, the lawnmower reference's plan and, from a moving start, a way "
        "to stop inside the field; a file that passes can start every mission.",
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
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt import scenario_io, suite
    from ipp_opt.planning.start import check_mission_start
    from ipp_opt.scenario import Scenario

    if args.list:
        listed = suite.entries()
        width = max(len(n) for n, _ in listed)
        for name, why in listed:
            print(f"{name:<{width}}  {why}")
        return 0
    scenario = Scenario() if args.default else scenario_io.load(suite.resolve(args.file))
    if not args.default:
        try:
            check_mission_start(scenario)
        except ValueError as exc:
            raise ValueError(f"{args.file}: {exc}") from None
    print(scenario_io.dumps(scenario), end="")
    return 0
