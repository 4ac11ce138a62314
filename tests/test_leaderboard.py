"""The leaderboard on a synthetic suite study with a known answer (trial files written
by hand: formulation A's entropy is 70 % of the lawnmower's, B's 90 %, plus noise), and
its errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from ipp_opt.cli import main
from ipp_opt.experiments import leaderboard, sweep
from ipp_opt.experiments.stats import METRICS
from ipp_opt.scenario import Scenario

BUDGET_S = 30.0  # s: the grid is 0, 5, ..., 30; B/3, 2B/3, B = 10, 20, 30 s
A, B, L = "information-local", "information-none", "lawnmower"
C = "information-global"  # the check's study: 1 % above A's entropy
SEEDS = tuple(range(8))
NOISE = 5.0  # bits, sd of each formulation's own noise
F1 = {A: 0.8, B: 0.6, L: 0.4, C: 0.8}
WALLS = (0.1, 0.2, 0.3)  # s, every trial's replans: the median is 0.2


def _lawnmower(t):
    return 1000.0 - 10.0 * np.asarray(t)


def _fake_sweep(out, factors, rng, noise_sd=NOISE):
    """A sweep folder whose formulation f has entropy factors[f] * lawnmower + noise."""
    spec = sweep.SweepSpec.create(
        dataclasses.replace(Scenario(), budget_s=BUDGET_S), list(factors), SEEDS
    )
    sweep.prepare(out, spec)
    t = np.arange(0.0, BUDGET_S + 1, 5.0)
    for s in SEEDS:
        for f, k in factors.items():
            metrics = {m: [0.5] * len(t) for m in METRICS}
            metrics["t"] = t.tolist()
            noise = 0.0 if f == L else rng.normal(0.0, noise_sd, len(t))
            metrics["entropy_bits"] = (k * _lawnmower(t) + noise).tolist()
            metrics["f1"] = [F1[f]] * len(t)
            rec = {
                "schema": sweep.TRIAL_SCHEMA,
                "formulation": f,
                "seed": s,
                "scenario_sha256": spec.scenario_sha256,
                "status": "ok",
                "error": None,
                "traceback": None,
                "summary": {"replans": [{"wall_s": w} for w in WALLS]},
                "metrics": metrics,
                "images": [],
            }
            sweep.write_trial(out, rec)
    return spec


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    rng = np.random.default_rng(7)
    one = _fake_sweep(out / "one", {A: 0.7, B: 0.9, L: 1.0}, rng)
    two = _fake_sweep(out / "two", {A: 0.9, B: 0.7, L: 1.0}, rng)
    record = {
        "schema": sweep.SUITE_SCHEMA,
        "scenarios": [
            {"name": "one", "sha256": one.scenario_sha256},
            {"name": "two", "sha256": two.scenario_sha256},
        ],
    }
    (out / sweep.SUITE_FILE).write_text(json.dumps(record))
    return out


def test_rows_hold_the_known_ratios_differences_f1_replans_and_ranks(study):
    rows = leaderboard.scenario_rows(study / "one", "one")
    assert [r["formulation"] for r in rows] == [A, B, L]
    assert [r["rank"] for r in rows] == [1.0, 2.0, 3.0]
    times = np.array([10.0, 20.0, 30.0])
    se_bound = NOISE * np.sqrt(2) / np.sqrt(len(SEEDS))  # sd of a paired difference / sqrt n
    for r, k in zip(rows, (0.7, 0.9, 1.0), strict=True):
        assert r["n"] == len(SEEDS)
        ratios = [r["ratio_B3"], r["ratio_2B3"], r["ratio_B"]]
        np.testing.assert_allclose(ratios, k, atol=4 * NOISE / np.sqrt(len(SEEDS)) / 700)
        truth = (k - 0.7) * _lawnmower(times)  # the difference to the best, A
        for key, want in zip(("B3", "2B3", "B"), truth, strict=True):
            lo, mid, hi = r[f"diff_{key}_low"], r[f"diff_{key}"], r[f"diff_{key}_high"]
            assert lo <= want <= hi and lo <= mid <= hi
            if r["formulation"] == A:
                assert lo == mid == hi == 0.0
            else:  # simultaneous: at least the pointwise t-interval, and not absurdly wide
                half = (hi - lo) / 2
                assert half < 6 * se_bound
        assert r["f1_B"] == pytest.approx(F1[r["formulation"]])
        assert r["replan_median_s"] == pytest.approx(0.2)


def test_the_simultaneous_band_is_at_least_the_pointwise_interval(study):
    rows = {r["formulation"]: r for r in leaderboard.scenario_rows(study / "one")}
    spec = sweep.read_settings(study / "one")
    trials = sweep.read_trials(study / "one", spec)
    d = np.array(
        [
            trials[(B, s)]["metrics"]["entropy_bits"][-1]
            - trials[(A, s)]["metrics"]["entropy_bits"][-1]
            for s in SEEDS
        ]
    )
    half_t = sps.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / np.sqrt(len(d))
    r = rows[B]
    assert r["diff_B"] == pytest.approx(d.mean())
    assert (r["diff_B_high"] - r["diff_B_low"]) / 2 >= half_t * (1 - 1e-12)


def test_mean_ranks_over_the_suite_and_the_files(study, tmp_path, capsys):
    assert main(["leaderboard", str(study), "--out", str(tmp_path)]) == 0
    assert "leaderboard.png" in capsys.readouterr().out
    with open(tmp_path / "leaderboard.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and tuple(rows[0]) == leaderboard.COLUMNS
    ranks = leaderboard.mean_ranks(
        [{"formulation": r["formulation"], "rank": float(r["rank"])} for r in rows]
    )
    assert ranks == [(B, 1.5, 2), (A, 1.5, 2), (L, 3.0, 2)] or ranks == [
        (A, 1.5, 2),
        (B, 1.5, 2),
        (L, 3.0, 2),
    ]
    md = (tmp_path / "leaderboard.md").read_text()
    assert "## one" in md and "## two" in md and "Mean rank" in md
    assert (tmp_path / "leaderboard.png").stat().st_size > 1000


def test_a_single_sweep_folder_is_a_one_scenario_leaderboard(study, capsys):
    assert main(["leaderboard", str(study / "two")]) == 0
    with open(study / "two" / "leaderboard.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["formulation"] for r in rows] == [B, A, L] and {r["scenario"] for r in rows} == {
        "two"
    }


def test_a_folder_that_is_neither_is_a_one_line_error(tmp_path, capsys):
    assert main(["leaderboard", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "neither a suite study folder" in err
    assert main(["leaderboard", str(tmp_path / "nope")]) == 2
    assert "not a folder" in capsys.readouterr().err


def _split(study, out, parts):
    """Sweep folders under ``out`` holding the formulations of ``study/one`` in the groups
    ``parts`` (name -> labels): the same scenario, the same trial files."""
    spec = sweep.read_settings(study / "one")
    trials = sweep.read_trials(study / "one", spec)
    scenario = dataclasses.replace(Scenario(), budget_s=BUDGET_S)
    for name, labels in parts.items():
        sweep.prepare(out / name, sweep.SweepSpec.create(scenario, labels, SEEDS))
        for (f, _), rec in trials.items():
            if f in labels:
                sweep.write_trial(out / name, rec)
    return [out / name for name in parts]


def test_sweeps_of_one_scenario_in_separate_folders_are_one_scenario(study, tmp_path):
    """Split into three sweep folders, the formulations of one sweep rank, pair and
    check exactly as in the one folder: a second way to the same numbers."""
    folders = _split(study, tmp_path, {"a": [A], "b": [B], "c": [L]})
    assert leaderboard.study_folders([str(f) for f in folders]) == {"a": folders}  # nameless
    assert leaderboard.study_folders([folders[2], f"x={folders[0]}", folders[1]]) == {
        "x": [folders[0], folders[2], folders[1]]  # named after x, in the order of the first
    }
    whole = leaderboard.scenario_rows(study / "one", "one")
    assert leaderboard.scenario_rows(folders, "one") == whole
    assert leaderboard.check_rows(folders, B, "one") == leaderboard.check_rows(
        study / "one", B, "one"
    )
    assert main(["leaderboard", *(f"one={f}" for f in folders), "--out", str(tmp_path / "lb")]) == 0
    with open(tmp_path / "lb" / "leaderboard.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["formulation"] for r in rows] == [A, B, L] and {r["scenario"] for r in rows} == {
        "one"
    }


def test_a_sweep_joins_the_suite_scenario_it_flies_and_names_decide(study, tmp_path):
    """A sweep folder beside a suite study joins the scenario it flies; here the suite's
    two scenarios fly one TOML, so a nameless folder is ambiguous and a name decides."""
    (extra,) = _split(study, tmp_path, {"extra": [C]})
    for rec in sweep.read_trials(study / "one", sweep.read_settings(study / "one")).values():
        if rec["formulation"] == A:
            sweep.write_trial(extra, {**rec, "formulation": C})
    with pytest.raises(ValueError, match="flies the scenario of one, two; say which"):
        leaderboard.study_folders([study, extra])
    got = leaderboard.study_folders([study, f"two={extra}"])
    assert got == {"one": [study / "one"], "two": [study / "two", extra]}
    rows = {r["formulation"]: r for r in leaderboard.scenario_rows(got["two"], "two")}
    assert set(rows) == {A, B, L, C} and rows[C]["entropy_B"] == pytest.approx(
        leaderboard.scenario_rows(study / "one", "one")[0]["entropy_B"]
    )


def test_folders_that_cannot_be_one_leaderboard_are_refused(study, tmp_path, capsys):
    a, b = _split(study, tmp_path, {"a": [A, L], "b": [A]})
    with pytest.raises(ValueError, match=r"formulation 'information-local' is in both .*a and .*b"):
        leaderboard.study_folders([a, b])
    other = tmp_path / "other"
    spec = sweep.SweepSpec.create(dataclasses.replace(Scenario(), budget_s=60.0), [B], SEEDS)
    sweep.prepare(other, spec)
    with pytest.raises(ValueError, match="the name 'x' is given to two different scenarios"):
        leaderboard.study_folders([f"x={a}", f"x={other}"])
    for bad in ("", "a,b", "my field"):
        with pytest.raises(ValueError, match=f"the name '{bad}' must be letters"):
            leaderboard.study_folders([f"{bad}={a}"])
    with pytest.raises(ValueError, match=r"'x=.*nope': .*nope is not a folder"):
        leaderboard.study_folders([f"x={tmp_path / 'nope'}"])
    with pytest.raises(ValueError, match=r"b is given twice \(also as .*b\)"):
        leaderboard.study_folders([b, tmp_path / "." / "b"])
    with pytest.raises(ValueError, match="have their names already"):
        leaderboard.study_folders([f"s={study}"])
    assert main(["leaderboard", str(a), str(other)]) == 2  # nothing written without --out
    assert "out (--out) is needed when reading 2 folders" in capsys.readouterr().err
    assert not (a / "leaderboard.md").exists() and not (other / "leaderboard.md").exists()


def test_formulations_picks_whom_to_rank(study, tmp_path, capsys):
    out = tmp_path / "lb"
    assert main(["leaderboard", str(study), "--formulations", f"{A},{L}", "--out", str(out)]) == 0
    with open(out / "leaderboard.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["formulation"] for r in rows} == {A, L}
    one = [r for r in rows if r["scenario"] == "one"]
    assert float(one[0]["diff_B"]) == 0.0 and one[0]["formulation"] == A
    assert main(["leaderboard", str(study), "--formulations", f"{A},nope", "--out",
                 str(tmp_path / "x")]) == 2  # fmt: skip
    assert "formulations: nope finished no trial" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_one_named_folder_writes_into_that_folder(study, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["leaderboard", f"mine={study / 'one'}"]) == 0
    assert (study / "one" / "leaderboard.md").is_file() and list(tmp_path.iterdir()) == []
    assert "## mine (n = 8 seeds)" in (study / "one" / "leaderboard.md").read_text()


# ------------------------------------------------------------------------- the check

CLOSE_SD = 1.0  # bits: the check's study is quieter (a paired % difference's sd ≈ 0.3 %)


@pytest.fixture(scope="module")
def close(tmp_path_factory):
    out = tmp_path_factory.mktemp("close")
    _fake_sweep(out, {A: 0.7, C: 0.707, B: 0.9, L: 1.0}, np.random.default_rng(11), CLOSE_SD)
    return out


def test_the_check_finds_the_known_best_and_percentages(close):
    row = leaderboard.check_rows(close, C, greedy=B)
    times = np.array([10.0, 20.0, 30.0])
    assert [row[f"best_{k}"] for k in ("B3", "2B3", "B")] == [A, A, A]
    sd_pct = 100 * CLOSE_SD * np.sqrt(2) / (0.7 * _lawnmower(times))  # of one paired difference
    for k, key in enumerate(("B3", "2B3", "B")):
        half = row[f"pct_{key}_high"] - row[f"pct_{key}"]
        assert row[f"pct_{key}"] == pytest.approx(1.0, abs=4 * sd_pct[k] / np.sqrt(len(SEEDS)))
        # simultaneous: at least the pointwise t half-width of these 8 paired differences
        assert half >= sps.t.ppf(0.975, len(SEEDS) - 1) * 0.5 * sd_pct[k] / np.sqrt(len(SEEDS))
    assert row["f1_diff"] == pytest.approx(0.2) and row["within"]
    assert not leaderboard.check_rows(close, C, tolerance=0.5, greedy=B)["within"]
    # the best of the others is the candidate's bar: A against C is 1 % ahead
    a = leaderboard.check_rows(close, A, greedy=B)
    assert a["best_B"] == C and a["pct_B"] < 0 and a["within"]
    # B is 29 % behind A, and a worse F1 than greedy's fails the check too
    assert not leaderboard.check_rows(close, B, greedy=A)["within"]
    low_f1 = leaderboard.check_rows(close, C, greedy=A)  # same F1: not shown worse
    assert low_f1["f1_diff"] == pytest.approx(0.0) and low_f1["within"]


def test_the_check_from_the_command_line(close, tmp_path, capsys):
    args = ["leaderboard", str(close), "--out", str(tmp_path), "--check", C, "--greedy", B]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert f"{C} within 2 % of the best" in out and "check.csv" in out
    with open(tmp_path / "check.csv") as fh:
        (row,) = list(csv.DictReader(fh))
    assert tuple(row) == leaderboard.CHECK_COLUMNS and row["within"] == "True"
    assert f"## Check: {C} within 2 % of the best" in (tmp_path / "leaderboard.md").read_text()
    assert main([*args, "--tolerance", "0.5"]) == 0
    assert "NOT within 0.5 %" in capsys.readouterr().out
    assert main(["leaderboard", str(close), "--out", str(tmp_path), "--check", "nope"]) == 2
    assert "no finished trials of the candidate 'nope'" in capsys.readouterr().err
    assert main([*args, "--tolerance", "-1"]) == 2
    assert "tolerance" in capsys.readouterr().err


def test_fields_needed_is_the_least_n_whose_band_would_pass():
    # by hand: (crit · sd / (tol − mean))² = (2 · 2 / 0.5)² = 64 at the last time
    assert leaderboard.fields_needed([0.5, 1.0, 1.5], [2.0, 2.0, 2.0], 2.0, 10, 2.0) == 64
    assert leaderboard.fields_needed([0.5, 1.0, 1.5], [0.1, 0.1, 0.1], 2.0, 10, 2.0) == 10
    assert math.isinf(leaderboard.fields_needed([0.5, 2.0, 1.5], [2.0, 2.0, 2.0], 2.0, 10))


@settings(max_examples=200, deadline=None)
@given(
    mean=st.lists(st.floats(-5.0, 1.99), min_size=3, max_size=3),
    sd=st.lists(st.floats(0.0, 20.0), min_size=3, max_size=3),
    crit=st.floats(1.9, 3.0),
    n=st.integers(2, 400),
)
def test_at_the_fields_needed_the_band_passes_and_one_fewer_it_does_not(mean, sd, crit, n):
    mean, sd = np.array(mean), np.array(sd)
    need = leaderboard.fields_needed(mean, sd, crit, n)
    upper = lambda m: np.max(mean + crit * sd / math.sqrt(m))  # noqa: E731
    assert need >= n and upper(need) <= 2.0 + 1e-9
    if need > n:
        assert upper(need - 1) > 2.0 - 1e-9


def test_the_check_says_how_many_fields_a_missing_band_would_need(close, tmp_path, capsys):
    within = leaderboard.check_rows(close, C, greedy=B)
    assert within["within"] and within["fields_needed"] == len(SEEDS)
    # C is 1 % behind A: no number of fields puts it within 0.5 %
    never = leaderboard.check_rows(close, C, tolerance=0.5, greedy=B)
    assert math.isinf(never["fields_needed"])
    # within 1.3 %: every mean is inside (about 1 %), the bands of 8 fields reach past it
    near = leaderboard.check_rows(close, C, tolerance=1.3, greedy=B)
    assert all(near[f"pct_{k}"] < 1.3 for k in ("B3", "2B3", "B")) and not near["within"]
    assert len(SEEDS) < near["fields_needed"] < math.inf
    args = ["leaderboard", str(close), "--out", str(tmp_path), "--check", C, "--greedy", B]
    assert main([*args, "--tolerance", "0.5"]) == 0
    assert "a mean is above 0.5 %, so more fields would not pass" in capsys.readouterr().out
    board = (tmp_path / "leaderboard.md").read_text()
    assert "| fields to pass |" in board and "| never | **no** |" in board


def test_a_folder_whose_name_holds_an_equals_sign_is_a_path(study, tmp_path):
    """split_named: an existing path is a path even with '=' in it; otherwise NAME=PATH."""
    from ipp_opt._files import split_named

    (a,) = _split(study, tmp_path, {"k=1": [A, L]})
    assert split_named(str(a)) == (None, a)
    assert split_named(f"x={a}") == ("x", a)
    assert list(leaderboard.study_folders([str(a)])) == ["k=1"]
