"""Writing a mission's results: the file contracts of docs/cli.md.

``trajectory.csv``: ``t,x,y,z,vx,vy,vz,ax,ay,az`` (SI) sampled at a rate;
``metrics.csv``: ``t,entropy_bits,classification_rate,precision,recall,f1,f2,distance_m``;
``summary.json``: formulation, seed, budget_s, final metrics row, replans.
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


def summary(result, reference=None) -> dict:
    """The ``summary.json`` object of a :class:`MissionResult`."""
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
    return out


def write_summary_json(path, result, reference=None) -> Path:
    atomic_write_text(path, json.dumps(summary(result, reference), indent=2) + "\n")
    return Path(path)
