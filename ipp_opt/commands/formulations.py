"""``ipp-opt formulations``: list the named formulations, one line each."""

from __future__ import annotations


def register(subparsers):
    p = subparsers.add_parser("formulations", help="list the named formulations")
    p.set_defaults(func=run)


def run(args) -> int:
    import formulations

    width = max(len(n) for n in formulations.names())
    for name in formulations.names():
        print(f"{name:<{width}}  {formulations.describe(name)}")
    return 0
