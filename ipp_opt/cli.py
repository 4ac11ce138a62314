"""The ``ipp-opt`` command: a thin dispatcher over :mod:`ipp_opt.commands`.

Each subcommand lives in its own module under ``ipp_opt/commands/`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Errors a user can fix (bad options, malformed files) are raised as
:class:`UsageError` or ``ValueError`` and printed as one line, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from ipp_opt.commands import SUBCOMMANDS


class UsageError(Exception):
    """A problem with the command line or an input file, reported in one line."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ipp-opt",
        description="Online informative path planning for active classification on UAVs.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in SUBCOMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError, FileNotFoundError, OSError) as exc:
        print(f"ipp-opt {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
