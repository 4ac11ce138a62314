"""Compare formulations over a few seeds: mean entropy and F1 against time.

A small-scale look at the seed paper's Figs. 3-4 (the paper averages 260 fields).
Each seed fixes the field and the noise, so every formulation flies the same fields.

    .venv/bin/python examples/compare_formulations.py --seeds 5 --out out/compare
    .venv/bin/python examples/compare_formulations.py --docs   # docs/figures/compare_5_seeds.*

``--docs`` (5 seeds, the default formulations, about 2 minutes) redraws
``docs/figures/compare_5_seeds.png`` and writes the table it is drawn from to
``compare_5_seeds.json`` (checked by ``tests/test_docs_figures.py``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from _docs import DOCS, write_numbers

import formulations
from ipp_opt import Scenario
from ipp_opt.planning.mission import run_mission

DEFAULT = (
    "lawnmower",
    "information-none",
    "information-local",
    "information-global",
    "classification-local",
    "time-varying-local",
    "time-varying-global",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--formulations", nargs="*", default=list(DEFAULT))
    ap.add_argument("--out", default="out/compare")
    ap.add_argument("--docs", action="store_true", help="redraw docs/figures/compare_5_seeds.png")
    args = ap.parse_args()
    if args.docs:
        args.seeds, args.formulations = 5, list(DEFAULT)
    scen = Scenario()
    grid_t = np.linspace(0, scen.budget_s, 61)
    rows, curves = {}, {}
    for name in args.formulations:
        ent, f1, final = [], [], []
        for seed in range(args.seeds):
            r = run_mission(scen, formulations.get(name), seed=seed)
            s = r.series()
            ent.append(np.interp(grid_t, s["t"], s["entropy_bits"]))
            f1.append(np.interp(grid_t, s["t"], s["f1"]))
            final.append((r.final.entropy_bits, r.final.classification_rate, r.final.f1, r.wall_s))
        final = np.array(final)
        rows[name] = {
            "entropy_bits": final[:, 0].mean(),
            "entropy_sd": final[:, 0].std(ddof=1) if len(final) > 1 else 0.0,
            "classification_rate": final[:, 1].mean(),
            "f1": final[:, 2].mean(),
            "wall_s": final[:, 3].mean(),
        }
        curves[name] = (np.mean(ent, axis=0), np.mean(f1, axis=0))
        r = rows[name]
        print(
            f"{name:<22} entropy {r['entropy_bits']:7.0f} ± {r['entropy_sd']:5.0f} bits   "
            f"classified {r['classification_rate']:.3f}   F1 {r['f1']:.3f}   "
            f"{r['wall_s']:.1f} s/mission",
            flush=True,
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.json").write_text(json.dumps({"seeds": args.seeds, "final": rows}, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    for name, (e, f) in curves.items():
        style = "--" if name == "lawnmower" else "-"
        a.plot(grid_t, e, style, label=name)
        b.plot(grid_t, f, style, label=name)
    a.set(xlabel="time [s]", ylabel="map entropy [bits]", title=f"mean over {args.seeds} fields")
    b.set(xlabel="time [s]", ylabel="F1 (weed cells)", ylim=(0, 1))
    for ax in (a, b):
        ax.grid(alpha=0.3)
    b.legend(fontsize=8)
    fig.savefig(out / "compare.png", dpi=110)
    print(f"wrote {out}/compare.json and compare.png")
    if args.docs:
        png = DOCS / "compare_5_seeds.png"
        fig.savefig(png, dpi=110)
        numbers = {"seeds": args.seeds, "final": rows}
        side = write_numbers(png, "examples/compare_formulations.py --docs", numbers)
        print(f"wrote {png}, {side}")


if __name__ == "__main__":
    main()
