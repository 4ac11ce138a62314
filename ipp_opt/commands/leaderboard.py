"""``ipp-opt leaderboard``: rank the formulations of a suite study (or one sweep)."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser(
        "leaderboard",
        help="rank formulations over a suite study (or sweeps)",
        description="Read suite study folders (`ipp-opt sweep --suite --out DIR`) or sweep "
        "folders and write leaderboard.md, leaderboard.csv and leaderboard.png: per scenario "
        "and formulation the entropy ratio to the lawnmower at B/3, 2B/3 and B, the paired "
        "difference of entropy to the scenario's best formulation with 95 % bands "
        "simultaneous over those times, F1 at B, the median replan time and the rank; and "
        "the mean rank over the suite. Sweeps of one scenario (in separate folders) are "
        "merged into one scenario, so formulations flown apart are paired. See docs/suite.md.",
    )
    p.add_argument("dir", metavar="DIR", nargs="+",
                   help="a suite study folder, a sweep folder, or NAME=FOLDER (a sweep folder "
                   "whose scenario is called NAME; default: the folder's name)")  # fmt: skip
    p.add_argument("--out", metavar="FOLDER",
                   help="where to write (default: DIR; needed with several)")  # fmt: skip
    p.add_argument(
        "--check",
        metavar="NAME",
        help="also check that formulation NAME is within --tolerance %% of the best at B/3, "
        "2B/3 and B on every scenario (upper end of the paired simultaneous 95 %% band) with "
        "F1 at B not shown worse than --greedy's; writes check.csv and a section of "
        "leaderboard.md, and prints the verdict per scenario",
    )
    p.add_argument("--formulations", metavar="A,B,...",
                   help="rank only these formulations (default: every one in the folders)")
    p.add_argument("--tolerance", type=float, default=2.0, metavar="PCT",
                   help="the check's tolerance in %% (default 2)")  # fmt: skip
    p.add_argument("--greedy", default="information-none-nlp", metavar="NAME",
                   help="the check's F1 reference (default information-none-nlp)")  # fmt: skip
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt.experiments import leaderboard

    only = None
    if args.formulations is not None:
        only = [f.strip() for f in args.formulations.split(",") if f.strip()]
        if not only:
            raise ValueError(f"--formulations names no formulation: {args.formulations!r}")
    paths, checks = leaderboard.write(args.dir, args.out, args.check, args.tolerance,
                                      args.greedy, only)  # fmt: skip
    print("wrote " + ", ".join(str(p) for p in paths))
    for c in checks:
        print(leaderboard.verdict(c, args.tolerance))
    return 0
