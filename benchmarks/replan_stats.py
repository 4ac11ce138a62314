"""Per-replan statistics of sweep folders: wall time, TOPP-RA gap, timing and repair
counts, and (for refined formulations) how often the refinement was accepted.

    python benchmarks/replan_stats.py SWEEP_DIR [SWEEP_DIR ...]

Reads the trial files (``trials/<formulation>/seed-*.json``) a sweep wrote; prints one
Markdown table row per formulation.  Medians are over every replan of every mission.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np


def replans(folder: Path):
    """``{formulation: [replan dicts]}`` from one sweep folder."""
    out: dict[str, list] = {}
    for f in sorted(folder.glob("trials/*/seed-*.json")):
        d = json.loads(f.read_text())
        if d.get("status") != "ok":
            continue
        out.setdefault(d["formulation"], []).extend(d["summary"]["replans"])
    return out


def row(name: str, reps: list) -> str:
    wall = np.array([r["wall_s"] for r in reps])
    gap = np.array([r["status"].get("toppra_gap") or np.nan for r in reps], float)
    timing = Counter(r["status"].get("timing", "?") for r in reps)
    acc = [r["status"]["refine_accepted"] for r in reps if "refine_accepted" in r["status"]]
    ref_ms = [r["status"]["refine_ms"] for r in reps if "refine_ms" in r["status"]]
    ran = [r for r in reps if r["status"].get("refine", "").startswith(("Solve", "ok"))]
    gain = [
        r["status"]["refine_after"] - r["status"]["refine_before"]
        for r in reps
        if r["status"].get("refine_accepted")
    ]
    refine = (
        f"{np.mean(acc):.1%} of {len(acc)} ({len(ran)} solved); "
        f"+{np.mean(gain) if gain else 0:.2f} bits/s when accepted; "
        f"{np.median(ref_ms):.0f} ms median"
        if acc
        else "-"
    )
    shares = ", ".join(f"{k} {v / len(reps):.0%}" for k, v in timing.most_common())
    return (
        f"| {name} | {len(reps)} | {np.median(wall):.2f} | {np.percentile(wall, 90):.2f} | "
        f"{np.nanmedian(gap):.3f} | {shares} | {refine} |"
    )


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folders", nargs="+", type=Path)
    a = p.parse_args(argv)
    print(
        "| formulation | replans | wall median (s) | wall p90 (s) | TOPP-RA gap median "
        "| timing | refinement |"
    )
    print("|---|---|---|---|---|---|---|")
    for folder in a.folders:
        for name, reps in replans(folder).items():
            print(row(name, reps))


if __name__ == "__main__":
    main()
