"""Subcommands of the ``ipp-opt`` command line, one module each.

Each module defines ``register(subparsers)``; :data:`SUBCOMMANDS` lists them in the
order ``ipp-opt --help`` shows them.
"""

from ipp_opt.commands import (
    compare,
    export,
    figures,
    formulations,
    leaderboard,
    mission,
    replay,
    scenario,
    sweep,
    trajectory,
)

SUBCOMMANDS = (
    mission,
    trajectory,
    formulations,
    scenario,
    sweep,
    compare,
    leaderboard,
    figures,
    replay,
    export,
)
