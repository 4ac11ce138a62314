"""Golden missions that hold on any machine: decisions exactly, numbers within a stated
tolerance.

A golden pinned to the last bit fails on the next CPU or BLAS kernel: a dot product summed
in another order (AVX2 against AVX-512, another OpenBLAS kernel) moves the last bits of a
float. How far that travels depends on the formulation, measured under four numerical
setups (docs/robustness.md, "Tests on other machines"):

- **smooth** formulations (the information objective with the velocity-ramp timing, and the
  lawnmower) stay within 1e-11 relative: their decisions (per replan: optimiser exit, path
  chosen, repair, timing and dynamics verdicts, fitness evaluations) are compared exactly
  and their numbers within :data:`METRIC_RTOL`;
- **chaotic** formulations (a classification term, whose cell counts jump when a log-odds
  crosses a threshold, or IPOPT's iterative segment timing) can take another viewpoint
  once the last bits differ and then fly a different but equally good mission: 0.4-0.6 %
  of the final entropy on one setup each for the goldens here, 2.1 % for a 40 s
  ``time-varying-global-trust-nlp`` mission whose first replan flew greedy's plan instead
  of the optimised one. For them the golden compares at a coarser level: the number of
  images exactly, the number of replans within one, and the numbers within :data:`COARSE`.

Recording (after a change that is meant to alter the missions, with the reason in the
commit): ``python tests/goldens.py`` rewrites ``tests/data/goldens.json``.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import pytest

GOLDENS = Path(__file__).with_name("data") / "goldens.json"
# Relative tolerance on a smooth golden's metrics: seen across setups 1e-16 to 1e-11
# (reordered sums); a change of behaviour moves the entropy by bits (>= 1e-4 relative).
METRIC_RTOL = 1e-6
# A chaotic golden's tolerances, (relative, absolute) per metric: about 4x the largest
# deviation seen across setups (entropy 2.1 %, classification rate 0.014, F1 0.016).
COARSE = {"entropy_bits": (0.08, 0.0), "classification_rate": (0.0, 0.06), "f1": (0.0, 0.06)}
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
    """The float part of a mission."""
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


def _close(have: float, want: float, rtol: float, atol: float) -> bool:
    return math.isclose(have, want, rel_tol=rtol, abs_tol=atol)


def assert_matches(result, key: str) -> None:
    """``result`` takes the recorded decisions and gives the recorded numbers, at the
    level of its case (smooth or chaotic, see the module docstring)."""
    golden, (_, _, _, kind) = load(key), CASES[key]
    want, have = golden["decisions"], decisions(result)
    got = numbers(result)
    if kind == "smooth":
        assert have == want, key
        for name in METRICS:
            assert _close(got[name], golden["numbers"][name], METRIC_RTOL, 0.0), (key, name)
        for h, w in zip(got["replan_t"], golden["numbers"]["replan_t"], strict=True):
            assert _close(h, w, METRIC_RTOL, METRIC_RTOL), (key, "replan_t", h, w)
        return
    assert have["images"] == want["images"], key
    assert abs(len(have["replans"]) - len(want["replans"])) <= 1, key
    for name, (rtol, atol) in COARSE.items():
        assert _close(got[name], golden["numbers"][name], rtol, atol), (key, name, got[name])
    if have != want or any(
        not _close(got[n], golden["numbers"][n], METRIC_RTOL, 0.0) for n in METRICS
    ):
        warnings.warn(f"golden {key}: a different but close mission on this machine", stacklevel=2)


def _record() -> None:
    import dataclasses
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import formulations
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.scenario import Scenario

    table = {}
    for key, (name, seed, budget, _kind) in CASES.items():
        scenario = dataclasses.replace(Scenario(), budget_s=budget)
        result = run_mission(scenario, formulations.get(name), seed)
        table[key] = fingerprint(result)
        print(key, table[key]["numbers"]["entropy_bits"])
    GOLDENS.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")


# The golden missions on the default rectangle: key -> (formulation, seed, budget_s, kind).
CASES = {
    "information-none/3/60": ("information-none", 3, 60.0, "smooth"),
    "information-global/5/60": ("information-global", 5, 60.0, "smooth"),
    "classification-local/7/60": ("classification-local", 7, 60.0, "chaotic"),
    "time-varying-global-rollout/11/60": ("time-varying-global-rollout", 11, 60.0, "chaotic"),
    "information-global-nlp/2/60": ("information-global-nlp", 2, 60.0, "chaotic"),
    "lawnmower/4/60": ("lawnmower", 4, 60.0, "smooth"),
    "information-none/8/150": ("information-none", 8, 150.0, "smooth"),
    "time-varying-none-nlp/9/150": ("time-varying-none-nlp", 9, 150.0, "chaotic"),
    "lawnmower/0/300": ("lawnmower", 0, 300.0, "smooth"),
}

if __name__ == "__main__":
    _record()
