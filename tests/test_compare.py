"""Paired comparisons across sweep folders: the numbers are the paired differences of
the trial files (checked against a hand computation), and bad input is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ipp_opt.cli import main
from ipp_opt.experiments import compare, stats, sweep
from ipp_opt.scenario import Scenario

BUDGET_S = 20.0  # s: a few images, a replan or two
SCEN = dataclasses.replace(Scenario(), budget_s=BUDGET_S)


@pytest.fixture(scope="module")
def two_sweeps(tmp_path_factory):
    """Two folders of the same scenario: the baseline in one, the others in the other,
    with one seed missing from the second (so only common seeds pair)."""
    a, b = tmp_path_factory.mktemp("a"), tmp_path_factory.mktemp("b")
    local = sweep.Backend("local", 1)
    sweep.run_sweep(a, sweep.SweepSpec.create(SCEN, ["lawnmower"], (0, 1, 2)), local, False)
    spec_b = sweep.SweepSpec.create(SCEN, ["information-none"], (0, 2))
    sweep.run_sweep(b, spec_b, local, False)
    return a, b


def test_paired_differences_match_a_hand_computation(two_sweeps):
    a, b = two_sweeps
    pc = compare.paired_curves([a, b], ["lawnmower", "information-none"])
    assert pc.seeds == (0, 2)
    grid = stats.time_grid(BUDGET_S, SCEN.camera.period_s)
    by_hand = []
    for s in pc.seeds:
        ra = sweep.read_trial(a, "lawnmower", s, sweep.read_settings(a).scenario_sha256)
        rb = sweep.read_trial(b, "information-none", s, sweep.read_settings(b).scenario_sha256)
        ea = stats.resample(ra["metrics"]["t"], ra["metrics"]["entropy_bits"], grid)
        eb = stats.resample(rb["metrics"]["t"], rb["metrics"]["entropy_bits"], grid)
        by_hand.append(eb - ea)
    by_hand = np.array(by_hand)
    rows = compare.paired_table(pc, "lawnmower", [BUDGET_S])
    row = next(r for r in rows if r["formulation"] == "information-none")
    assert row["n"] == 2
    assert row["diff"] == pytest.approx(by_hand[:, -1].mean(), rel=1e-12)
    half = 12.706 * by_hand[:, -1].std(ddof=1) / np.sqrt(2)  # t(0.975, 1 dof)
    assert row["diff_high"] - row["diff"] == pytest.approx(half, rel=1e-3)
    assert [r["formulation"] for r in rows] == ["information-none"]  # not the baseline
    assert row["baseline_mean"] == pytest.approx(row["mean"] - row["diff"], rel=1e-12)


def test_never_worse_reads_the_interval(two_sweeps):
    a, b = two_sweeps
    pc = compare.paired_curves([a, b], ["lawnmower", "information-none"])
    assert compare.never_worse(pc, "lawnmower", "lawnmower")
    # a curve made worse by a constant is significantly worse wherever it is shifted
    worse = dataclasses.replace(pc, values={**pc.values, "x": pc.values["lawnmower"] + 50.0})
    assert not compare.never_worse(worse, "x", "lawnmower")
    assert compare.never_worse(worse, "lawnmower", "x")


def test_compare_cli_prints_a_table_and_refuses_bad_input(two_sweeps, capsys, tmp_path):
    a, b = two_sweeps
    out = tmp_path / "t.md"
    assert main(["compare", str(a), str(b), "--baseline", "lawnmower", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| information-none | 20 |" in text and out.read_text() == text
    assert "| lawnmower |" not in text  # the baseline is not listed against itself
    assert main(["compare", str(a), "--baseline", "nope"]) == 2
    assert main(["compare", str(a), "--baseline", "lawnmower", "--metric", "speed"]) == 2
    err = capsys.readouterr().err
    assert "--metric" in err and err.count("\n") == 2


def test_compare_plot_draws_the_paired_differences(two_sweeps, tmp_path):
    a, b = two_sweeps
    png = tmp_path / "diff.png"
    args = ["compare", str(a), str(b), "--baseline", "lawnmower", "--plot", str(png)]
    assert main(args) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_sup_t_band_is_pointwise_for_one_column_and_wider_for_many_independent_ones():
    rng = np.random.default_rng(3)
    one = rng.normal(size=(200, 1))
    same = np.repeat(one, 12, axis=1)  # twelve copies of one column: one test, not twelve
    _, lo, hi, crit = stats.sup_t_band(same, np.random.default_rng(0))
    assert 1.8 < crit < 2.2  # the normal 97.5 % point, 1.96
    _, tlo, thi, _ = stats.t_interval(same)
    np.testing.assert_allclose(hi - lo, thi - tlo, rtol=0.12)
    indep = rng.normal(size=(200, 20))
    crit20 = stats.sup_t_band(indep, np.random.default_rng(0))[3]
    assert 2.6 < crit20 < 3.4  # Bonferroni over 20 two-sided tests: 3.02


def test_sup_t_band_flags_a_null_difference_about_five_percent_of_the_time():
    """Family-wise error over 15 times, 150 null studies of 40 fields: the simultaneous
    band flags ~5 % of them, the pointwise intervals most of them (1 - 0.95^15 = 54 %)."""
    rng = np.random.default_rng(11)
    flags_sim, flags_pt = 0, 0
    for _ in range(150):
        d = rng.normal(size=(40, 15))
        _, lo, hi, _ = stats.sup_t_band(d, rng, resamples=500)
        flags_sim += bool(np.any((lo > 0) | (hi < 0)))
        _, lo, hi, _ = stats.t_interval(d)
        flags_pt += bool(np.any((lo > 0) | (hi < 0)))
    assert flags_sim / 150 < 0.12
    assert flags_pt / 150 > 0.3


def test_sup_t_band_refuses_bad_samples_and_keeps_exact_columns_exact():
    with pytest.raises(ValueError, match="samples"):
        stats.sup_t_band(np.zeros(5), np.random.default_rng(0))
    with pytest.raises(ValueError, match="samples"):
        stats.sup_t_band(np.array([[1.0, np.nan], [2.0, 3.0]]), np.random.default_rng(0))
    x = np.column_stack([np.full(30, 4.0), np.random.default_rng(1).normal(size=30)])
    mean, lo, hi, _ = stats.sup_t_band(x, np.random.default_rng(0))
    assert lo[0] == hi[0] == mean[0] == 4.0  # no spread: exact


def test_never_worse_lists_the_worse_times_with_both_bands(two_sweeps, capsys):
    a, b = two_sweeps
    pc = compare.paired_curves([a, b], ["lawnmower", "information-none"])
    worse = dataclasses.replace(pc, values={**pc.values, "x": pc.values["lawnmower"] + 50.0})
    t = compare.worse_times(worse, "x", "lawnmower", 5.0, "simultaneous")
    np.testing.assert_array_equal(t, pc.grid[pc.grid >= 5.0])  # shifted everywhere
    assert not compare.never_worse(worse, "x", "lawnmower", band="simultaneous")
    with pytest.raises(ValueError, match="band"):
        compare.never_worse(pc, "lawnmower", "lawnmower", band="bonferroni")
    text = compare.never_worse_markdown(worse, "lawnmower", 5.0)
    span = f"{pc.grid[pc.grid >= 5.0][0]:g}–{pc.grid[-1]:g}"
    assert f"| x | {span} | {span} |" in text
    assert "| information-none |" in text
    assert (
        main(["compare", str(a), str(b), "--baseline", "lawnmower", "--never-worse-from", "5"]) == 0
    )
    assert "pointwise | simultaneous" in capsys.readouterr().out


def test_flag_chance_is_the_level_for_one_time_and_grows_with_many():
    """Sign-flip null: one time flags ~2.5 % (one side of a 95 % interval), 15
    independent times ~1 - 0.975^15 = 32 % pointwise, and the simultaneous band keeps it
    near 2.5 %; identical missions (exact zeros) never flag."""
    rng = np.random.default_rng(5)
    grid = np.arange(0.0, 75.0, 5.0)

    def pc_of(d):
        return compare.PairedCurves(
            "entropy_bits", grid, tuple(range(len(d))), {"a": d, "b": 0 * d}
        )

    one = pc_of(np.repeat(rng.normal(size=(60, 1)), 15, axis=1))  # one time, 15 copies
    assert 0.005 < compare.flag_chance(one, "a", "b", flips=2000) < 0.06
    many = pc_of(rng.normal(size=(60, 15)))
    assert 0.2 < compare.flag_chance(many, "a", "b", flips=1000) < 0.45
    assert compare.flag_chance(many, "a", "b", band="simultaneous", flips=100) < 0.1
    assert compare.flag_chance(pc_of(np.zeros((60, 15))), "a", "b") == 0.0
    with pytest.raises(ValueError, match="band"):
        compare.flag_chance(many, "a", "b", band="holm")


def test_simultaneous_band_is_never_narrower_than_the_t_interval_and_one_field_has_none():
    from scipy import stats as sps

    x = np.random.default_rng(2).normal(size=(5, 1))  # 5 fields: the bootstrap alone is short
    crit = stats.sup_t_band(x, np.random.default_rng(0))[3]
    assert crit >= sps.t.ppf(0.975, 4)
    grid = np.arange(0.0, 20.0, 5.0)
    one = compare.PairedCurves(
        "entropy_bits", grid, (0,), {"a": np.ones((1, 4)), "b": np.zeros((1, 4))}
    )
    assert compare.worse_times(one, "a", "b", band="simultaneous").size == 0
    assert "| a | none | none |" in compare.never_worse_markdown(one, "b", 0.0)


def test_times_outside_the_mission_are_refused_not_clamped(two_sweeps, capsys):
    a, b = two_sweeps
    for bad in ("25", "-5", "0,100", "nan", ","):
        argv = ["compare", str(a), str(b), "--baseline", "lawnmower", "--times", bad]
        assert main(argv) == 2, bad
        err = capsys.readouterr().err
        assert "--times" in err and err.count("\n") == 1, err
    assert "25 s lies outside the mission, [0, 20] s" in _err(capsys, a, b, "--times", "25")
    with pytest.raises(ValueError, match="times: 21 s"):
        compare.paired_table(compare.paired_curves([a, b]), "lawnmower", [21.0])
    # the ends themselves are fine
    assert main(["compare", str(a), str(b), "--baseline", "lawnmower", "--times", "0,20"]) == 0
    assert "| information-none | 0 |" in capsys.readouterr().out


def _err(capsys, a, b, *extra):
    assert main(["compare", str(a), str(b), "--baseline", "lawnmower", *extra]) == 2
    return capsys.readouterr().err


def test_compare_outputs_never_overwrite_a_sweep_file(two_sweeps, tmp_path, capsys):
    a, b = two_sweeps
    before = {p: p.read_bytes() for p in a.rglob("*") if p.is_file()}
    owned = {
        "--out": ("summary.md", "summary.csv", "sweep.json", "entropy_cdf.csv", "sweep.lock",
                  "trials/lawnmower/seed-0.json", "trials/lawnmower/new.md",
                  "figures/fig3_objectives.png"),
        "--plot": ("figures/fig3_objectives.png", "figures/entropy_cdf.pdf", "trials/x.png"),
    }  # fmt: skip
    for option, names in owned.items():
        for name in names:
            err = _err(capsys, a, b, option, str(a / name))
            assert f"{option} '{a / name}'" in err and "sweep folder" in err, err
    assert "the same file" in _err(capsys, a, b, "--out", "x.pdf", "--plot", "x.pdf")
    assert "--plot must end in .png or .pdf" in _err(capsys, a, b, "--plot", "x.gif")
    # through a symlink or a .. path: the same file
    (tmp_path / "link").symlink_to(a)
    assert "summary.md" in _err(capsys, a, b, "--out", str(tmp_path / "link" / "summary.md"))
    assert "sweep.json" in _err(capsys, a, b, "--out", f"{a}/trials/../sweep.json")
    assert {p: p.read_bytes() for p in a.rglob("*") if p.is_file()} == before
    # a new name in the sweep folder is fine
    assert main(["compare", str(a), str(b), "--baseline", "lawnmower", "--out",
                 str(a / "vs-lawnmower.md")]) == 0  # fmt: skip
    assert (a / "vs-lawnmower.md").read_text() == capsys.readouterr().out
    (a / "vs-lawnmower.md").unlink()


def test_compare_refuses_a_baseline_alone(two_sweeps, capsys):
    a, b = two_sweeps
    err = _err(capsys, a, b, "--formulations", "lawnmower")
    assert "--formulations 'lawnmower'" in err and "besides" in err
    assert main(["compare", str(a), "--baseline", "lawnmower"]) == 2
    assert "no formulation besides --baseline 'lawnmower'" in capsys.readouterr().err
