"""Where optimising from the start pays: the paired entropy difference between a
formulation whose pace gate is open at every replan and the same formulation with the
gate as it is, per field, against the field's start pace (docs/suite.md, "The start
threshold").

Each field is a scenario of sweep folders that fly both formulations (suite studies,
sweep folders or ``NAME=FOLDER``, grouped as ``ipp-opt leaderboard`` groups them). Per
field: the mean paired difference of entropy, open minus as-is, in % of the as-is mean
at B/3, 2B/3 and B, with 95 % t-intervals; and the start pace of the recommended
formulation on the scenario (:func:`ipp_opt.planning.regime.start_regime`;
``ipp-opt scenario FILE --regime`` prints it).

Run: ``python examples/start_pace_figure.py --open paced-open DIR [DIR ...] [--as-is
information-paced-nlp[,LABEL...]] [--thresholds RECT,CUT] [--out PATH | --docs]`` (default
``out/start_pace.png``); prints the table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import formulations
from ipp_opt.experiments import leaderboard
from ipp_opt.experiments.compare import paired_curves
from ipp_opt.experiments.trials import read_settings, read_settings_json
from ipp_opt.planning.regime import start_regime

HERE = Path(__file__).resolve().parent

TAGS = ("B/3", "2B/3", "B")


def pace_and_lattice(scenario, formulation=None) -> tuple[float, bool | None]:
    """``(start pace, lattice regular?)`` of ``formulation`` (default: the recommended
    one) on ``scenario`` (:func:`ipp_opt.planning.regime.start_regime`)."""
    r = start_regime(formulation or formulations.get(formulations.RECOMMENDED), scenario)
    return r.pace, r.lattice_regular


def field_rows(dirs, as_is, opened: str) -> list[dict]:
    """Per field (scenario of ``dirs``): name, start pace, whether the field cut the
    lattice, n, the open − as-is paired % of as-is's mean entropy at B/3, 2B/3, B with
    95 % t half-widths, the as-is label used, and the scenario's TOML (as the sweep
    recorded it). ``as_is``: a label, or labels of which each field's folders must hold
    exactly one (the same formulation flown under another name on some fields)."""
    from scipy import stats

    labels = [as_is] if isinstance(as_is, str) else list(as_is)
    rows = []
    for name, folders in leaderboard.study_folders(dirs).items():
        held = leaderboard._finished(folders)[1]
        refs = [a for a in labels if a in held]
        if len(refs) != 1 or opened not in held:
            raise ValueError(f"{name}: its folders hold {', '.join(held) or 'no finished trial'}"
                             f"; need {opened} and exactly one of {', '.join(labels)}")  # fmt: skip
        ref_label = refs[0]
        pc = paired_curves(folders, [ref_label, opened], "entropy_bits")
        idx = leaderboard._checked_times(pc)
        ref, new = pc.values[ref_label][:, idx], pc.values[opened][:, idx]
        d = 100.0 * (new - ref) / ref.mean(axis=0)
        n = d.shape[0]
        half = stats.t.ppf(0.975, n - 1) * d.std(axis=0, ddof=1) / np.sqrt(n)
        pace, regular = pace_and_lattice(read_settings(folders[0]).scenario)
        rows.append({
            "field": name,
            "start_pace": pace,
            "cut": regular is False,
            "n": int(n),
            "pct": [float(x) for x in d.mean(axis=0)],
            "half": [float(x) for x in half],
            "as_is": ref_label,
            "scenario_toml": read_settings_json(folders[0])["scenario"],
        })  # fmt: skip
    return sorted(rows, key=lambda r: r["start_pace"])


def table(rows) -> str:
    """The rows as the Markdown table of docs/suite.md ("The start threshold")."""
    lines = ["| field | lattice | start pace | n | B/3 | 2B/3 | B |",
             "|---|---|---:|---:|---|---|---|"]  # fmt: skip
    for r in rows:
        cells = [f"{r['pct'][k]:+.1f} ± {r['half'][k]:.1f} %" for k in range(3)]
        lines.append(f"| `{r['field']}` | {'cut' if r['cut'] else 'whole grid'} | "
                     f"{r['start_pace']:.2f} | {r['n']} | " + " | ".join(cells) + " |")  # fmt: skip
    return "\n".join(lines)


def draw(rows, path, thresholds=()) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.2))
    axes = fig.subplots(1, 3, sharey=True)
    for k, ax in enumerate(axes):
        for i, r in enumerate(rows):
            ax.errorbar(r["start_pace"], r["pct"][k], yerr=r["half"][k], fmt="s" if r["cut"]
                        else "o", color="C1" if r["cut"] else "C0", capsize=3)  # fmt: skip
            ax.annotate(r["field"].removesuffix("_field"), (r["start_pace"], r["pct"][k]),
                        fontsize=7, xytext=(4, 4 if i % 2 else -10),
                        textcoords="offset points")  # fmt: skip
        ax.axhline(0.0, color="k", lw=0.8)
        for t, colour in thresholds:
            ax.axvline(t, color=colour, ls="--", lw=0.8)
        ax.set_title(f"at {TAGS[k]}")
        ax.set_xlabel("start pace")
    axes[0].set_ylabel("entropy, gate open throughout − as is (% of as is)")
    fig.suptitle("circles: the lattice is the whole grid; squares: the field cut it "
                 "(dashed: their start thresholds); bars: 95 % t-intervals")  # fmt: skip
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("dirs", nargs="+", metavar="DIR")
    p.add_argument("--open", required=True, help="the label of the gate-open formulation")
    p.add_argument("--as-is", default=formulations.RECOMMENDED, metavar="LABEL[,LABEL...]",
                   help="the formulation as it is; each field's folders hold exactly one of "
                   "the labels (default: the recommended formulation)")  # fmt: skip
    gate = formulations.get(formulations.RECOMMENDED).gate
    p.add_argument("--thresholds", metavar="RECT,CUT",
                   default=f"{gate.start_threshold},{gate.irregular_start_threshold}",
                   help="the start thresholds drawn: whole grids' and cut lattices' (default: "
                   "the recommended formulation's)")  # fmt: skip
    p.add_argument("--out", default="out/start_pace.png")
    p.add_argument("--docs", action="store_true", help="write docs/figures/start_pace.png")
    args = p.parse_args(argv)
    rows = field_rows(args.dirs, args.as_is.split(","), args.open)
    out = Path(HERE.parent / "docs" / "figures" / "start_pace.png" if args.docs else args.out)
    rect, poly = (float(x) for x in args.thresholds.split(","))
    draw(rows, out, ((rect, "C0"), (poly, "C1")))
    if args.docs:
        from _docs import write_numbers

        fields = " ".join(f"{r['field']}=SWEEP" for r in rows)
        write_numbers(out, f"python examples/start_pace_figure.py --docs --open {args.open} "
                      f"--as-is {args.as_is} {fields} (sweeps of both formulations, seeds 0-49)",
                      {"fields": rows, "as_is": args.as_is, "open": args.open})  # fmt: skip
    print(table(rows))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
