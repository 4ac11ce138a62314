"""The shipped scenario suite: named scenarios as package data (``NAME.toml`` in this
folder, listed with a one-line reason in ``index.toml``; see docs/suite.md).

:func:`resolve` is the one place a ``--scenario`` value (a file or a suite name) turns
into a scenario file's path, for every command that takes one.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

__all__ = ["FOLDER", "entries", "load", "load_entries", "names", "parse_entries", "path", "resolve"]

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


def parse_entries(text: str | None) -> dict[str, Path]:
    """``--suite``'s value as ``{scenario name: scenario file}``: None or empty for the
    whole shipped suite, else ``A,B,...``, each a shipped scenario's name, a scenario file
    (named after its stem: ``fields/pentagon.toml`` is ``pentagon``) or ``NAME=FILE``
    (a path may not hold a comma). A name may come once. ``ValueError`` naming the entry
    otherwise."""
    if text is None or not text.strip():
        return {n: path(n) for n in names()}
    out: dict[str, Path] = {}
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        name, file = _entry(item)
        if name in out:
            raise ValueError(f"--suite names the scenario {name!r} twice: {text!r}")
        out[name] = file
    return out


def _entry(item: str) -> tuple[str, Path]:
    from ipp_opt._files import split_named

    name, p = split_named(item)
    if name is None and p.is_file():
        return p.stem, p
    if name is not None:
        if not name.strip():
            raise ValueError(f"--suite {item!r}: the name before '=' is empty")
        if not p.is_file():
            raise ValueError(f"--suite {item!r}: {p} is not a scenario file")
        return name.strip(), p
    if item not in names() and (p.suffix or len(p.parts) > 1):
        raise ValueError(f"--suite {item!r}: no such scenario file")
    return item, path(item)  # a shipped name, or path()'s error listing the shipped ones


def load_entries(entries: dict[str, Path]) -> dict:
    """``{name: Scenario}`` of :func:`parse_entries`' result."""
    from ipp_opt import scenario_io

    return {n: scenario_io.load(f) for n, f in entries.items()}
