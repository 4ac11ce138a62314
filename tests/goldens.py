"""Golden missions that hold on any machine: the *decisions* exactly, the numbers within
a stated tolerance.

A golden pinned to the last bit fails on the next CPU or BLAS kernel: a dot product summed
in another order (AVX2 against AVX-512, one OpenBLAS thread against two) moves the last
bits of every float, and through thousands of simulated images the final entropy by a few
1e-12 relative. What a golden is for is that the planner *decides* the same: the same
number of replans, each with the same optimiser exit, path choice, repair, timing and
dynamics verdicts and the same number of fitness evaluations, and the same number of
images. Those are compared exactly; the numbers (final metrics, replan times) within
:data:`METRIC_RTOL`.

Recording (after a change that is meant to alter the missions, with the reason in the
commit): ``python tests/goldens.py`` rewrites ``tests/data/goldens.json`` from the cases
listed in the test modules that use it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

GOLDENS = Path(__file__).with_name("data") / "goldens.json"
# Relative tolerance on recorded metrics. Seen across machines: 1e-12 (reordered sums) up
# to 9e-8 (a CMA-ES sample that moved in its 8th digit and took the same decisions); a
# real change of behaviour moves the entropy by bits (>= 1e-4 relative) and changes
# decisions. 1e-6 sits between the two.
METRIC_RTOL = 1e-6
METRICS = ("entropy_bits", "classification_rate", "f1")


def decisions(result) -> dict:
    """The exact part of a mission: per replan its integer and string outcomes."""
    replans = []
    for r in result.replans:
        status = {
            k: v
            for k, v in sorted(r.status.items())
            if isinstance(v, str | bool | int) and not isinstance(v, float)
        }
        replans.append({"evaluations": int(r.evaluations), "status": status})
    return {"replans": replans, "images": int(len(result.images))}


def numbers(result) -> dict:
    """The float part of a mission, compared within :data:`METRIC_RTOL`."""
    out = {k: float(getattr(result.final, k)) for k in METRICS}
    out["replan_t"] = [float(r.t) for r in result.replans]
    return out


def fingerprint(result) -> dict:
    return {"decisions": decisions(result), "numbers": numbers(result)}


def load(key: str) -> dict:
    table = json.loads(GOLDENS.read_text())
    if key not in table:
        pytest.fail(f"no golden recorded for {key!r}: run python tests/goldens.py")
    return table[key]


def assert_matches(result, key: str) -> None:
    """``result`` takes the recorded decisions exactly and gives the recorded numbers
    within :data:`METRIC_RTOL`."""
    golden = load(key)
    assert decisions(result) == golden["decisions"], key
    got = numbers(result)
    for name, want in golden["numbers"].items():
        have = got[name]
        if isinstance(want, list):
            assert len(have) == len(want), (key, name)
            pairs = zip(have, want, strict=True)
        else:
            pairs = [(have, want)]
        for h, w in pairs:
            assert math.isclose(h, w, rel_tol=METRIC_RTOL, abs_tol=METRIC_RTOL), (key, name, h, w)


def _record() -> None:
    import dataclasses
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import formulations
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.scenario import Scenario

    table = {}
    for key, (name, seed, budget) in CASES.items():
        scenario = dataclasses.replace(Scenario(), budget_s=budget)
        result = run_mission(scenario, formulations.get(name), seed)
        table[key] = fingerprint(result)
        print(key, table[key]["numbers"]["entropy_bits"])
    GOLDENS.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")


# The golden missions on the default rectangle: key -> (formulation, seed, budget_s).
CASES = {
    "information-none/3/60": ("information-none", 3, 60.0),
    "information-global/5/60": ("information-global", 5, 60.0),
    "classification-local/7/60": ("classification-local", 7, 60.0),
    "time-varying-global-rollout/11/60": ("time-varying-global-rollout", 11, 60.0),
    "information-global-nlp/2/60": ("information-global-nlp", 2, 60.0),
    "lawnmower/4/60": ("lawnmower", 4, 60.0),
    "information-none/8/150": ("information-none", 8, 150.0),
    "time-varying-none-nlp/9/150": ("time-varying-none-nlp", 9, 150.0),
    "lawnmower/0/300": ("lawnmower", 0, 300.0),
}

if __name__ == "__main__":
    _record()
