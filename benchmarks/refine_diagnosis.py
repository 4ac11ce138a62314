"""Why the surrogate refinement rarely pays: the surrogate's predicted improvement
against the discrete objective's, replan by replan.

    python benchmarks/refine_diagnosis.py --seeds 10 [--after greedy|cmaes]

Flies ``information-none`` (refinement after greedy) or ``information-global`` (after
CMA-ES) with ``refine=SurrogateRefinement()`` on the default scenario and prints, over
every information replan: how often IPOPT raised the surrogate, how often the discrete
utility (sampled gain ÷ duration on the replan's draws, the path re-timed) rose too, the
correlation of the two relative changes, and the refinement's wall time.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import formulations
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.refine import SurrogateRefinement
from ipp_opt.scenario import Scenario


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=2000)
    p.add_argument("--after", choices=("greedy", "cmaes"), default="cmaes")
    p.add_argument("--budget", type=float, default=300.0)
    a = p.parse_args(argv)
    base = "information-none" if a.after == "greedy" else "information-global"
    f = dataclasses.replace(formulations.get(base), refine=SurrogateRefinement())
    sc = dataclasses.replace(Scenario(), budget_s=a.budget)
    rows = []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        for r in run_mission(sc, f, seed=seed).replans:
            st = r.status
            if "refine_surrogate_before" not in st or not np.isfinite(
                st["refine_surrogate_before"]
            ):
                continue
            rows.append(
                (
                    st["refine_surrogate_after"] / st["refine_surrogate_before"] - 1,
                    st["refine_after"] / st["refine_before"] - 1,
                    st["refine_ms"],
                    st["refine_accepted"],
                )
            )
    d = np.array(rows, float)
    sur, true, ms, acc = d.T
    print(f"refinement after {a.after}, {len(d)} information replans on {a.seeds} fields")
    print(f"surrogate raised:       {np.mean(sur > 1e-9):.0%} (median {np.median(sur):+.2%})")
    print(
        f"discrete utility raised: {np.mean(true > 0):.0%} (median {np.median(true):+.2%}); "
        f"accepted {acc.mean():.0%}"
    )
    print(f"correlation of the two relative changes: {np.corrcoef(sur, true)[0, 1]:+.2f}")
    print(
        f"refinement wall time: median {np.median(ms):.0f} ms, p90 {np.percentile(ms, 90):.0f} ms"
    )


if __name__ == "__main__":
    main()
