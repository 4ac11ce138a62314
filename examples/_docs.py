"""Shared by the figure scripts: the numbers a docs figure prints, beside it.

Not a script itself.  Each ``--docs`` run writes its PNG under ``docs/figures/`` and,
next to it, ``<name>.json``: the numbers drawn in the figure (entropies, F1, durations,
peaks) and what drew them.  ``tests/test_docs_figures.py`` recomputes those numbers with
the code and compares them within stated tolerances, so a shipped figure whose numbers
the code no longer gives fails a test; ``make figures`` redraws them all.
"""

from __future__ import annotations

import json
from pathlib import Path

from ipp_opt._files import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "figures"


def sidecar(png) -> Path:
    """The numbers file of the figure ``png``: ``<stem>.json`` beside it."""
    return Path(png).with_suffix(".json")


def write_numbers(png, generator: str, numbers: dict) -> Path:
    """Write ``numbers`` (JSON-ready) beside ``png`` with the command that drew it
    (``generator``); returns the path."""
    path = sidecar(png)
    data = {"figure": Path(png).name, "generator": generator, **numbers}
    atomic_write_text(path, json.dumps(data, indent=1, sort_keys=True) + "\n")
    return path
