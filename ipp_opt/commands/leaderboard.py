"""``ipp-opt leaderboard``: rank the formulations of a suite study (or one sweep)."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser(
        "leaderboard",
        help="rank formulations over a suite study (or one sweep)",
        description="Read a suite study folder (`ipp-opt sweep --suite --out DIR`) or one sweep "
        "folder and write leaderboard.md, leaderboard.csv and leaderboard.png: per scenario "
        "and formulation the entropy ratio to the lawnmower at B/3, 2B/3 and B, the paired "
        "difference of entropy to the scenario's best formulation with 95 % bands "
        "simultaneous over those times, F1 at B, the median replan time and the rank; and "
        "the mean rank over the suite. See docs/suite.md.",
    )
    p.add_argument("dir", metavar="DIR", help="a suite study folder or a sweep folder")
    p.add_argument("--out", metavar="FOLDER", help="where to write (default: DIR)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt.experiments import leaderboard

    paths = leaderboard.write(args.dir, args.out)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
