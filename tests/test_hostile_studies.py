"""Bad and hostile inputs to the study commands (sweep, compare, figures), table-driven
through the harness of ``tests/hostile.py``: exit status 2 (or the exception), one line
naming the option and the value, and every file as it was (nothing written, no lock
file, no temporary file); the bounded-resource rows also assert the refusal comes before
the work."""

from __future__ import annotations

import dataclasses
import json
import tempfile
from pathlib import Path

import pytest
from hostile import FILES, Case, run_case

from ipp_opt.experiments import compare, stats, sweep
from ipp_opt.scenario import Scenario

BUDGET_S = 20.0  # s: the study folders' budget (grid 0, 5, ..., 20 s)
NAMES = ("lawnmower", "information-none")
SEEDS = (0, 1)
STUDY = ["--formulations", ",".join(NAMES), "--seeds", "0-1", "--budget", f"{BUDGET_S:g}"]


def _spec():
    return sweep.SweepSpec.create(dataclasses.replace(Scenario(), budget_s=BUDGET_S), NAMES, SEEDS)


def _record(spec, formulation, seed):
    """A valid ok trial of ``spec`` with made-up metrics (no mission flown)."""
    t = [0.0, 5.0, 10.0, 15.0, 20.0]
    cols = {"t": t, "distance_m": t, **{m: [0.5] * len(t) for m in stats.METRICS}}
    cols["entropy_bits"] = [10000.0 - 100.0 * k * (seed + 1 + len(formulation)) for k in t]
    return {
        "schema": sweep.TRIAL_SCHEMA,
        "formulation": formulation,
        "seed": seed,
        "scenario_sha256": spec.scenario_sha256,
        "status": "ok",
        "error": None,
        "traceback": None,
        "summary": {"replans": [], "wall_s": 0.0},
        "metrics": cols,
        "images": [],
    }


def _study_files() -> dict[str, bytes]:
    """``study/``: a finished sweep of NAMES x SEEDS (sweep.json, trial files, summaries);
    ``oldstudy/``: the same settings recorded with another numpy."""
    spec = _spec()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "study"
        sweep.prepare(out, spec)
        for f, s in spec.trials():
            sweep.write_trial(out, _record(spec, f, s))
        (out / "summary.md").write_text("# Sweep summary\n")
        (out / "summary.csv").write_text(",".join(stats.SUMMARY_COLUMNS) + "\n")
        files = {
            str(p.relative_to(tmp)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()
        }
    settings = json.loads(files["study/sweep.json"])
    settings["versions"]["numpy"] = "0.0.1"
    files["oldstudy/sweep.json"] = (json.dumps(settings, indent=2) + "\n").encode()
    return files


@pytest.fixture(scope="module")
def files():
    return {**FILES, **_study_files()}


def S(*args):  # noqa: N802 - short table rows
    return ["sweep", "--no-progress", "--jobs", "1", *args]


def C(*args):  # noqa: N802
    return ["compare", "study", "--baseline", "lawnmower", *args]


def F(*args):  # noqa: N802
    return ["figures", "study", *args]


ONE = ["--formulations", "lawnmower", "--seeds", "0"]

CLI_CASES = [
    # --- sweep: sizes refused before anything is allocated or run
    Case(
        "s-seeds-1e8",
        S("--seeds", "0-99999999", "--out", "new"),
        words=("--seeds", "0-99999999", "100,000"),
        fast=True,
    ),
    Case(
        "s-seeds-many-ranges",
        S("--seeds", "0-60000,70000-130000", "--out", "new"),
        words=("--seeds", "100,000"),
        fast=True,
    ),
    Case(
        "s-seed-2^64",
        S("--seeds", str(2**64), "--out", "new"),
        words=("--seeds", str(2**64), "2^63 - 1"),
        fast=True,
    ),
    Case(
        "s-trials-1e7",
        S("--trials", "10000000", "--out", "new"),
        words=("--trials", "10000000", "100,000"),
        fast=True,
    ),
    Case(
        "s-trials-product",
        S("--formulations", ",".join(NAMES), "--trials", "60000", "--out", "new"),
        words=("120,000 trials", "100,000"),
        fast=True,
    ),
    Case(
        "s-jobs-1e5",
        ["sweep", "--jobs", "100000", *ONE, "--out", "new"],
        words=("--jobs", "100000", "1,024"),
        fast=True,
    ),
    Case(
        "s-dask-local-5000",
        ["sweep", "--dask-local", "5000", *ONE, "--out", "new"],
        words=("--dask-local", "5000", "1,024"),
        fast=True,
    ),
    Case(
        "s-budget-1e9",
        S("--budget", "1e9", *ONE, "--out", "new"),
        words=("--budget", "1e+09", "images"),
        fast=True,
    ),
    Case(
        "s-dashboard-without-cluster",
        S("--dask-dashboard", ":8787", *ONE, "--out", "new"),
        words=("--dask-dashboard", ":8787", "--dask-local"),
    ),
    # --- sweep: the output folder
    Case(
        "s-out-not-a-sweep",
        S(*ONE, "--out", "earlier"),
        words=("--out", "earlier", "no sweep.json", "summary.json"),
    ),
    Case("s-out-is-file", S(*ONE, "--out", "out.csv"), words=("--out", "out.csv", "not a folder")),
    Case("s-out-empty", S(*ONE, "--out", ""), words=("--out", "''")),
    Case(
        "s-out-in-trials",
        S(*ONE, "--out", "study/trials/lawnmower"),
        words=("--out", "study/trials/lawnmower", "sweep folder"),
    ),
    Case(
        "s-out-is-sweep-json",
        S(*ONE, "--out", "study/sweep.json"),
        words=("--out", "study/sweep.json"),
    ),
    Case(
        "s-other-versions",
        S(*STUDY, "--out", "oldstudy"),
        words=("oldstudy", "numpy 0.0.1", "--allow-version-change", "requirements-lock.txt"),
    ),
    Case(
        "s-other-seeds",
        S(*STUDY[:2], "--seeds", "1-2", *STUDY[4:], "--out", "study"),
        words=("different settings", "seeds: 0-1 there, 1-2 asked"),
    ),
    Case(
        "s-summarise-not-a-sweep",
        ["sweep", "--summarise", "earlier"],
        words=("earlier", "no sweep.json"),
    ),
    Case(
        "s-summarise-with-jobs",
        ["sweep", "--summarise", "study", "--jobs", "2"],
        words=("--summarise", "--jobs"),
    ),
    # --- compare: outputs that belong to a sweep, checked before any work
    Case(
        "c-out-summary-md",
        C("--out", "study/summary.md"),
        words=("--out", "study/summary.md", "sweep folder"),
        fast=True,
    ),
    Case("c-out-sweep-json", C("--out", "study/sweep.json"), words=("--out", "sweep.json")),
    Case("c-out-lock", C("--out", "study/sweep.lock"), words=("--out", "sweep.lock")),
    Case("c-out-entropy-cdf", C("--out", "study/entropy_cdf.csv"), words=("--out", "entropy_cdf")),
    Case(
        "c-plot-in-trials",
        C("--plot", "study/trials/lawnmower/seed-0.png"),
        words=("--plot", "trials/lawnmower/seed-0.png"),
    ),
    Case(
        "c-plot-a-sweep-figure",
        C("--plot", "study/figures/fig4_optimisers.pdf"),
        words=("--plot", "figures/fig4_optimisers.pdf"),
    ),
    Case(
        "c-plot-through-dotdot",
        C("--plot", "study/trials/../figures/fig3_objectives.png"),
        words=("--plot", "fig3_objectives.png", "sweep folder"),
    ),
    Case(
        "c-out-is-plot", C("--out", "x.pdf", "--plot", "x.pdf"), words=("--out", "--plot", "x.pdf")
    ),
    Case("c-plot-gif", C("--plot", "x.gif"), words=("--plot", "x.gif")),
    Case(
        "c-out-no-folder",
        C("--out", "no/such/t.md"),
        words=("--out", "no/such/t.md", "does not exist"),
    ),
    Case("c-out-a-folder", C("--out", "earlier"), words=("--out", "earlier", "directory")),
    # --- compare: times and names
    Case("c-times-past-budget", C("--times", "100"), words=("--times", "100", "[0, 20]")),
    Case("c-times-negative", C("--times=-5"), words=("--times", "-5")),
    Case("c-times-nan", C("--times", "nan"), words=("--times", "'nan'")),
    Case("c-times-empty", C("--times", ""), words=("--times", "''")),
    Case("c-times-text", C("--times", "soon"), words=("--times", "'soon'")),
    Case(
        "c-never-worse-late",
        C("--never-worse-from", "1e9"),
        words=("--never-worse-from", "1e+09", "[0, 20]"),
    ),
    Case(
        "c-baseline-alone",
        C("--formulations", "lawnmower"),
        words=("--formulations", "'lawnmower'", "besides"),
    ),
    Case("c-baseline-unknown", ["compare", "study", "--baseline", "nope"], words=("nope",)),
    Case(
        "c-not-a-sweep", ["compare", "earlier", "--baseline", "x"], words=("earlier", "sweep.json")
    ),
    # --- figures: every option before any file (study has no entropy_cdf.csv: a run that
    # got past the checks would write one)
    Case(
        "f-fig1-unknown",
        F("--fig1-formulation", "nope"),
        words=("--fig1-formulation", "nope"),
        fast=True,
    ),
    Case(
        "f-fig1-lawnmower",
        F("--fig1-formulation", "lawnmower"),
        words=("--fig1-formulation", "lawnmower"),
    ),
    Case("f-fig1-seed-huge", F("--fig1-seed", str(2**64)), words=("--fig1-seed", str(2**64))),
    Case("f-fig1-seed-negative", F("--fig1-seed", "-1"), words=("--fig1-seed", "-1")),
    Case(
        "f-no-fig1-with-seed",
        F("--no-fig1", "--fig1-seed", "1"),
        words=("--fig1-seed", "--no-fig1"),
    ),
    Case("f-out-in-trials", F("--out", "study/trials"), words=("--out", "study/trials")),
    Case("f-out-is-file", F("--out", "out.csv"), words=("--out", "out.csv", "not a folder")),
    Case("f-out-empty", F("--out", ""), words=("--out", "''")),
    Case("f-not-a-sweep", ["figures", "earlier"], words=("earlier", "no sweep.json")),
]

API_CASES = [
    Case(
        "parse-seeds-1e8",
        call=lambda tmp: sweep.parse_seeds("0-99999999"),
        expect=ValueError,
        words=("--seeds", "100,000"),
        fast=True,
    ),
    Case(
        "spec-too-many-trials",
        call=lambda tmp: sweep.SweepSpec.create(Scenario(), NAMES, range(60_000)),
        expect=ValueError,
        words=("120,000 trials", "100,000"),
        fast=True,
    ),
    Case(
        "spec-seed-2^64",
        call=lambda tmp: sweep.SweepSpec.create(Scenario(), NAMES, [2**64]),
        expect=ValueError,
        words=("seeds", str(2**64)),
    ),
    Case(
        "backend-jobs",
        call=lambda tmp: sweep.Backend("local", 5000),
        expect=ValueError,
        words=("jobs", "5000", "1,024"),
    ),
    Case(
        "backend-dashboard-local",
        call=lambda tmp: sweep.Backend("local", 2, dashboard=":8787"),
        expect=ValueError,
        words=("dashboard", "dask-local"),
    ),
    Case(
        "check-out-not-a-sweep",
        call=lambda tmp: sweep.check_out(tmp / "earlier"),
        expect=ValueError,
        words=("earlier", "sweep.json"),
    ),
    Case(
        "run-sweep-not-a-sweep",
        call=lambda tmp: sweep.run_sweep(tmp / "odd", _spec(), progress=False),
        expect=ValueError,
        words=("odd", "sweep.json"),
        fast=True,
    ),
    Case(
        "run-sweep-other-versions",
        call=lambda tmp: sweep.run_sweep(tmp / "oldstudy", _spec(), progress=False),
        expect=ValueError,
        words=("numpy 0.0.1", "--allow-version-change"),
    ),
    Case(
        "paired-table-times",
        call=lambda tmp: compare.paired_table(
            compare.paired_curves([tmp / "study"]), "lawnmower", [25.0]
        ),
        expect=ValueError,
        words=("times", "25", "[0, 20]"),
    ),
]

CASES = CLI_CASES + API_CASES


def test_the_table_is_large_enough():
    assert len({c.id for c in CASES}) == len(CASES)
    assert len(CLI_CASES) >= 15 and len(API_CASES) >= 5


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_study_input(case, tmp_path, capsys, monkeypatch, files):
    run_case(case, tmp_path, capsys, monkeypatch, files)


def test_the_study_folder_is_a_valid_sweep(tmp_path, files, capsys):
    """The table's refusals are not an artefact of a broken fixture: the same folder
    compares fine and resumes (nothing to run) without a word of error."""
    from ipp_opt.cli import main

    for name, data in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    assert main(["compare", str(tmp_path / "study"), "--baseline", "lawnmower"]) == 0
    assert "| information-none | 20 |" in capsys.readouterr().out
    argv = ["sweep", "--no-progress", "--jobs", "1", *STUDY, "--out", str(tmp_path / "study")]
    assert main(argv) == 0
    assert "4 trials: 0 run, 4 already done" in capsys.readouterr().out
