"""The shipped scenario suite: named scenarios as package data (``NAME.toml`` in this
folder, listed with a one-line reason in ``index.toml``; see docs/suite.md).

:func:`resolve` is the one place a ``--scenario`` value (a file or a suite name) turns
into a scenario file's path, for every command that takes one.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

__all__ = ["FOLDER", "entries", "load", "names", "parse_names", "path", "resolve"]

FOLDER = Path(__file__).resolve().parent
"""The suite's folder (scenario files, the index, the mask files they reference)."""


def entries() -> list[tuple[str, str]]:
    """``(name, why)`` of every suite scenario, in the index's order."""
    data = tomllib.loads((FOLDER / "index.toml").read_text())
    return [(e["name"], e["why"]) for e in data["scenario"]]


def names() -> tuple[str, ...]:
    return tuple(name for name, _ in entries())


def path(name: str) -> Path:
    """The file of suite scenario ``name`` (``ValueError`` naming the suite if unknown)."""
    if name not in names():
        raise ValueError(
            f"no suite scenario named {name!r}; the suite has: {', '.join(names())} "
            "(`ipp-opt scenario --list`)"
        )
    return FOLDER / f"{name}.toml"


def load(name: str):
    """The :class:`~ipp_opt.scenario.Scenario` of suite scenario ``name``."""
    from ipp_opt import scenario_io

    return scenario_io.load(path(name))


def resolve(value) -> Path:
    """The scenario file a ``--scenario`` value names: an existing file, else a suite
    scenario's name; a value that looks like a path (a suffix or a folder) is returned
    as it is, for the reader's own error; anything else is a one-line ``ValueError``."""
    p = Path(value)
    if p.is_file():
        return p
    if str(value) in names():
        return path(str(value))
    if p.suffix or len(p.parts) > 1:
        return p
    raise ValueError(
        f"--scenario {str(value)!r} is neither a scenario file nor a suite scenario "
        f"({', '.join(names())}; `ipp-opt scenario --list`)"
    )


def parse_names(text: str | None) -> tuple[str, ...]:
    """Suite names from ``--suite``'s value: None or empty for all, else ``A,B,...``
    (each known, no repeats)."""
    if text is None or not text.strip():
        return names()
    picked = tuple(n.strip() for n in text.split(",") if n.strip())
    for n in picked:
        path(n)
    if len(set(picked)) != len(picked):
        raise ValueError(f"--suite names a scenario twice: {text!r}")
    return picked
