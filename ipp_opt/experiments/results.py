"""Writing a mission's results: the file contracts of docs/cli.md.

``trajectory.csv``: ``t,x,y,z,vx,vy,vz,ax,ay,az`` (SI) sampled at a rate;
``metrics.csv``: ``t,entropy_bits,classification_rate,precision,recall,f1,f2,distance_m``;
``summary.json``: formulation, seed, budget_s, final metrics row, replans, and the
scenario flown as TOML text (``scenario``; :func:`scenario_of` reads it back), so a
result can be rerun from its own files.
Each file is written to a temporary name and renamed, so a file that exists is
complete, and files already written stay valid if a later step fails.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_write_text
from ipp_opt.trajectory.io import write_trajectory_csv

__all__ = [
    "METRICS_COLUMNS",
    "scenario_of",
    "summary",
    "write_metrics_csv",
    "write_summary_json",
    "write_trajectory_csv",
]

METRICS_COLUMNS = (
    "t",
    "entropy_bits",
    "classification_rate",
    "precision",
    "recall",
    "f1",
    "f2",
    "distance_m",
)


def write_metrics_csv(path, result) -> Path:
    cols = result.series()
    table = np.column_stack([cols[c] for c in METRICS_COLUMNS])
    lines = [",".join(METRICS_COLUMNS)] + [",".join(f"{v:.9g}" for v in row) for row in table]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)


def summary(result, reference=None, scenario=None) -> dict:
    """The ``summary.json`` object of a :class:`MissionResult`.

    ``scenario``: the :class:`~ipp_opt.scenario.Scenario` flown; recorded in full as
    TOML text under ``scenario`` (masks inline, so the record is self-contained).
    """
    out = {
        "formulation": result.formulation,
        "seed": result.seed,
        "budget_s": result.budget_s,
        "duration_s": result.trajectory.duration,
        "distance_m": float(result.distance_m[-1]),
        "images": int(len(result.images)),
        "wall_s": result.wall_s,
        "final": {**result.final.as_dict(), "distance_m": float(result.distance_m[-1])},
        "replans": [r.as_dict() for r in result.replans],
    }
    if reference is not None:
        out["reference"] = {
            "formulation": reference.formulation,
            "final": reference.final.as_dict(),
        }
    if scenario is not None:
        from ipp_opt import scenario_io

        out["scenario"] = scenario_io.dumps(scenario, inline_mask=True)
    return out


def scenario_of(summary_dict: dict):
    """The :class:`~ipp_opt.scenario.Scenario` recorded in a ``summary.json`` object."""
    from ipp_opt.scenario_io import loads

    text = summary_dict.get("scenario")
    if not isinstance(text, str):
        raise ValueError("summary has no 'scenario' record (written before scenarios were kept)")
    return loads(text, source="summary.json scenario")


def write_summary_json(path, result, reference=None, scenario=None) -> Path:
    atomic_write_text(path, json.dumps(summary(result, reference, scenario), indent=2) + "\n")
    return Path(path)
