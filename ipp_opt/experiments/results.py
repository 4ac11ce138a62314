"""Writing a mission's results: the file contracts of docs/cli.md.

``trajectory.csv``: ``t,x,y,z,vx,vy,vz,ax,ay,az`` (SI) sampled at a rate;
``metrics.csv``: ``t,entropy_bits,classification_rate,precision,recall,f1,f2,distance_m``;
``summary.json``: formulation, seed, budget_s, final metrics row, replans.
Each file is written to a temporary name and renamed, so a file that exists is
complete, and files already written stay valid if a later step fails.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

TRAJECTORY_HEADER = "t,x,y,z,vx,vy,vz,ax,ay,az"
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


def _atomic_write(path: Path, text: str) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def trajectory_table(trajectory, rate_hz: float) -> np.ndarray:
    """(N, 10) array ``t, x, y, z, vx, vy, vz, ax, ay, az`` sampled at ``rate_hz``."""
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    t, p, v, a = trajectory.sample(rate_hz)
    return np.column_stack([t, p, v, a])


def write_trajectory_csv(path, trajectory, rate_hz: float = 50.0) -> Path:
    """Write ``trajectory`` sampled at ``rate_hz`` as ``t,x,y,z,vx,vy,vz,ax,ay,az``."""
    table = trajectory_table(trajectory, rate_hz)
    lines = [TRAJECTORY_HEADER] + [",".join(f"{v:.9g}" for v in row) for row in table]
    _atomic_write(Path(path), "\n".join(lines) + "\n")
    return Path(path)


def write_metrics_csv(path, result) -> Path:
    cols = result.series()
    table = np.column_stack([cols[c] for c in METRICS_COLUMNS])
    lines = [",".join(METRICS_COLUMNS)] + [",".join(f"{v:.9g}" for v in row) for row in table]
    _atomic_write(Path(path), "\n".join(lines) + "\n")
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
    _atomic_write(Path(path), json.dumps(summary(result, reference), indent=2) + "\n")
    return Path(path)
