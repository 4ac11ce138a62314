"""Sweeps: same summary on every backend, nothing lost on a kill, corrupt files
recomputed, failed missions recorded, clear errors; statistics checked by hand."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import formulations
from ipp_opt import scenario_io
from ipp_opt.cli import main
from ipp_opt.experiments import stats, sweep
from ipp_opt.experiments.results import scenario_of
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario
from ipp_opt.scenario_io import same

BUDGET_S = 20.0  # s: four images after the first, enough for replans and CMA-ES
NAMES = ("information-local", "lawnmower")
SEEDS = (0, 1, 2)
KILL_POLL_S = 0.02  # s between looks for the first trial file of the sweep to be killed
KILL_TIMEOUT_S = 120.0  # s: the killed sweep must have written a trial file by then


def _spec(seeds=SEEDS, names=NAMES):
    scenario = dataclasses.replace(Scenario(), budget_s=BUDGET_S)
    return sweep.SweepSpec.create(scenario, names, seeds)


def _trial_files(out) -> dict[Path, tuple[int, int]]:
    """trial file -> (inode, mtime in ns): a rewritten file changes both."""
    return {
        p: (p.stat().st_ino, p.stat().st_mtime_ns)
        for p in sorted((Path(out) / "trials").rglob("seed-*.json"))
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted sweep on one process (in this process)."""
    out = tmp_path_factory.mktemp("ref")
    report = sweep.run_sweep(out, _spec(), sweep.Backend("local", 1), progress=False)
    assert report.computed == 6 and report.skipped == 0 and not report.failed
    return out


def test_trial_files_hold_summary_metrics_and_scenario(reference):
    spec = sweep.read_settings(reference)
    rec = json.loads(sweep.trial_path(reference, "information-local", 1).read_text())
    assert rec["status"] == "ok" and rec["seed"] == 1 and len(rec["checksum"]) == 64
    assert set(rec["metrics"]) >= {"t", *stats.METRICS}
    assert rec["summary"]["final"]["t"] == pytest.approx(BUDGET_S)
    assert rec["metrics"]["entropy_bits"][-1] == rec["summary"]["final"]["entropy_bits"]
    # rerun from the trial's own record: the same mission
    scenario = scenario_of(rec["summary"])
    assert same(scenario, spec.scenario)
    again = run_mission(scenario, formulations.get("information-local"), seed=1)
    assert again.series()["entropy_bits"].tolist() == rec["metrics"]["entropy_bits"]
    settings = json.loads((reference / "sweep.json").read_text())
    assert settings["formulations"] == list(NAMES) and settings["seeds"] == list(SEEDS)
    assert "numpy" in settings["versions"] and "ipp-opt" in settings["versions"]


def test_summary_csv_columns_and_content(reference):
    lines = (reference / "summary.csv").read_text().splitlines()
    assert lines[0] == "formulation,t,metric,mean,ci_low,ci_high,n"
    metrics = {ln.split(",")[2] for ln in lines[1:]}
    assert metrics >= set(stats.METRICS) | {"entropy_bits_ratio_lawnmower"}
    assert "wall_s" not in (reference / "summary.csv").read_text()
    times = sorted({float(ln.split(",")[1]) for ln in lines[1:]})
    assert times == [0.0, 5.0, 10.0, 15.0, 20.0]
    md = (reference / "summary.md").read_text()
    assert "## Replans and failures" in md and "| lawnmower | 3 | 0 |" in md


@pytest.mark.parametrize(
    "kind", ["local", pytest.param("dask-local", marks=pytest.mark.slow)]
)  # a local Dask cluster takes 10 s to start: the slow tier
def test_one_process_two_processes_and_dask_agree(reference, tmp_path, kind):
    if kind == "dask-local":
        pytest.importorskip("distributed")
    expected = (reference / "summary.csv").read_text()
    out = tmp_path / kind
    report = sweep.run_sweep(out, _spec(), sweep.Backend(kind, 2), progress=False)
    assert report.computed == 6, kind
    assert (out / "summary.csv").read_text() == expected, kind


def test_killed_sweep_resumes_without_recomputing(reference, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "ipp_opt.cli", "sweep", "--formulations", ",".join(NAMES),
           "--seeds", "0-2", "--budget", str(BUDGET_S), "--jobs", "1", "--no-progress",
           "--out", str(out)]  # fmt: skip
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + KILL_TIMEOUT_S
    try:
        while not _trial_files(out):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no trial file written"
            time.sleep(KILL_POLL_S)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    before = _trial_files(out)
    assert 1 <= len(before) < 6, f"kill came too late to test anything ({len(before)} files)"
    assert not (out / "summary.csv").exists()
    seen = []
    report = sweep.run_sweep(
        out, _spec(), sweep.Backend("local", 1), progress=False, on_record=seen.append
    )
    assert report.skipped == len(before) and report.computed == 6 - len(before)
    assert len(seen) == 6 - len(before)
    after = _trial_files(out)
    for p, stamp in before.items():
        assert after[p] == stamp, f"{p.name} was recomputed"
    assert (out / "summary.csv").read_text() == (reference / "summary.csv").read_text()


def test_corrupt_truncated_and_foreign_trial_files_are_recomputed(reference, tmp_path):
    out = tmp_path / "corrupt"
    shutil.copytree(reference, out)
    a = sweep.trial_path(out, "information-local", 0)
    b = sweep.trial_path(out, "lawnmower", 1)
    c = sweep.trial_path(out, "information-local", 2)
    a.write_text(a.read_text()[: len(a.read_text()) // 2])  # truncated
    rec = json.loads(b.read_text())
    rec["metrics"]["entropy_bits"][-1] += 1.0  # valid JSON, wrong checksum
    b.write_text(json.dumps(rec))
    rec = json.loads(c.read_text())
    rec["seed"] = 1  # another trial's file
    c.write_text(json.dumps(rec))
    digest = _spec().scenario_sha256
    for p in (a, b, c):
        assert sweep.read_trial(out, p.parent.name, int(p.stem[5:]), digest) is None
    assert sweep.read_trial(out, "lawnmower", 0, digest) is not None
    untouched = {p: s for p, s in _trial_files(out).items() if p not in (a, b, c)}
    (out / "summary.csv").unlink()
    report = sweep.run_sweep(out, _spec(), sweep.Backend("local", 1), progress=False)
    assert report.computed == 3 and report.skipped == 3
    after = _trial_files(out)
    assert all(after[p] == s for p, s in untouched.items())
    assert (out / "summary.csv").read_text() == (reference / "summary.csv").read_text()


def test_summarise_rebuilds_from_trial_files_alone(reference, tmp_path, capsys):
    out = tmp_path / "again"
    shutil.copytree(reference, out)
    for name in ("summary.csv", "summary.md", "entropy_cdf.csv"):
        (out / name).unlink()
    assert main(["sweep", "--summarise", str(out)]) == 0
    assert (out / "summary.csv").read_text() == (reference / "summary.csv").read_text()
    assert (out / "summary.md").exists() and (out / "entropy_cdf.csv").exists()


def test_a_mission_that_raises_is_a_failed_trial(tmp_path, monkeypatch):
    class Broken:
        name = "broken"

        def plan(self, *args, **kwargs):
            raise RuntimeError("boom\nsecond line")

    monkeypatch.setitem(formulations._REGISTRY, "broken", (Broken, "always raises"))
    out = tmp_path / "fail"
    spec = _spec(seeds=(0, 1), names=("broken", "lawnmower"))
    report = sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    assert report.computed == 4
    assert [(f, s) for f, s, _ in report.failed] == [("broken", 0), ("broken", 1)]
    assert report.failed[0][2] == "RuntimeError: boom"
    rec = json.loads(sweep.trial_path(out, "broken", 0).read_text())
    assert rec["status"] == "failed" and "Traceback" in rec["traceback"]
    md = (out / "summary.md").read_text()
    assert "broken seed 1: RuntimeError: boom" in md
    # failed trials count as finished; --retry-failed recomputes them
    again = sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    assert again.computed == 0 and len(again.failed) == 2
    retry = sweep.run_sweep(out, spec, sweep.Backend("local", 1), retry_failed=True, progress=False)
    assert retry.computed == 2


def test_different_settings_are_refused(reference, capsys):
    argv = ["sweep", "--formulations", "information-local", "--seeds", "0-2",
            "--budget", str(BUDGET_S), "--out", str(reference)]  # fmt: skip
    assert main(argv) == 2
    assert "different settings" in capsys.readouterr().err
    with pytest.raises(ValueError, match="scenario"):
        other = dataclasses.replace(_spec(), scenario_toml=scenario_io.dumps(Scenario()))
        sweep.prepare(reference, other)
    with pytest.raises(ValueError, match="seeds: 0-2 there, 1-3 asked"):
        sweep.prepare(reference, _spec(seeds=(1, 2, 3)))
    with pytest.raises(ValueError, match="seeds: 0-2 there, 0-1 asked"):
        sweep.prepare(reference, _spec(seeds=(0, 1)))


def test_a_sweep_grows_by_seeds_after_the_recorded_ones(reference, tmp_path):
    """0-2 now, 0-4 later: the finished trials are kept, only the new seeds run, and
    the sweep records that it was extended."""
    out = tmp_path / "grown"
    shutil.copytree(reference, out)
    before = _trial_files(out)
    report = sweep.run_sweep(out, _spec(seeds=(0, 1, 2, 3, 4)), sweep.Backend("local", 1),
                             progress=False)  # fmt: skip
    assert report.computed == 2 * len(NAMES) and report.skipped == len(before)
    after = _trial_files(out)
    assert {p: after[p] for p in before} == before  # not rewritten
    settings = json.loads((out / "sweep.json").read_text())
    assert settings["seeds"] == [0, 1, 2, 3, 4]
    assert settings["extended"] == [{"seeds_before": 3, "seeds_after": 5}]
    assert sweep.read_settings(out).seeds == (0, 1, 2, 3, 4)


BAD_OPTIONS = [
    (["--formulations", "information-local,nope"], "unknown formulation 'nope'"),
    (["--formulations", "lawnmower,lawnmower"], "twice"),
    (["--trials", "0"], "--trials must be >= 1"),
    (["--seeds", "5-3"], "--seeds range '5-3'"),
    (["--seeds", "a-b"], "--seeds must be like"),
    (["--seeds", "1,1"], "twice"),
    (["--seeds", "-3"], "--seeds"),
    (["--jobs", "0"], "--jobs must be >= 1"),
    (["--budget", "-5"], "--budget must be a positive"),
    (["--scenario", "MISSING"], "does not exist"),
    (["--scenario", "INVALID"], "not valid TOML"),
    (["--scenario", "BADKEY"], "limits.max_sped"),
]


@pytest.mark.parametrize(("extra", "message"), BAD_OPTIONS)
def test_bad_options_give_one_line_errors(tmp_path, capsys, extra, message):
    (tmp_path / "invalid.toml").write_text("[limits\n")
    (tmp_path / "badkey.toml").write_text("[limits]\nmax_sped = 2.0\n")
    subs = {
        "MISSING": str(tmp_path / "missing.toml"),
        "INVALID": str(tmp_path / "invalid.toml"),
        "BADKEY": str(tmp_path / "badkey.toml"),
    }
    argv = ["sweep", *[subs.get(a, a) for a in extra], "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o" / "trials").exists()


def test_summarise_needs_a_sweep_folder(tmp_path, capsys):
    assert main(["sweep", "--summarise", str(tmp_path)]) == 2
    assert "no sweep.json" in capsys.readouterr().err


# --------------------------------------------------------------------- statistics


def test_resample_holds_the_last_value():
    t_rows = [0.0, 5.0, 10.0, 12.5]
    values = [1.0, 2.0, 3.0, 4.0]
    grid = stats.time_grid(20.0, 5.0)
    assert grid.tolist() == [0.0, 5.0, 10.0, 15.0, 20.0]
    assert stats.resample(t_rows, values, grid).tolist() == [1.0, 2.0, 3.0, 4.0, 4.0]
    # float noise just after a grid time still counts as at it
    assert stats.resample([0.0, 5.0 + 1e-9], [1.0, 2.0], [5.0]).tolist() == [2.0]
    assert stats.time_grid(12.0, 5.0).tolist() == [0.0, 5.0, 10.0, 12.0]


def _fake(formulation, seed, entropy):
    t = [0.0, 5.0, 10.0, 15.0, 20.0]
    cols = {"t": t, **{m: [0.5] * 5 for m in stats.METRICS}}
    cols["entropy_bits"] = [float(entropy)] * 5
    return {"status": "ok", "formulation": formulation, "seed": seed, "metrics": cols}


# The intervals use scipy's t quantile, whose last digits differ between scipy releases
# (1.11 against 1.17: 4e-11 relative at 2 degrees of freedom); the literals are the
# quantiles to 16 digits. A wrong interval (another quantile, n for n - 1) is off by >1 %.
T_QUANTILE_RTOL = 1e-9


def test_means_intervals_and_paired_ratios_by_hand():
    spec = _spec(seeds=(0, 1, 2, 3), names=("information-none", "lawnmower"))
    trials = {("information-none", s): _fake("information-none", s, 50 * (s + 1)) for s in range(4)}
    trials |= {("lawnmower", s): _fake("lawnmower", s, 100.0) for s in range(3)}  # no seed 3
    _, rows = stats.summary_rows(spec, trials)
    at = {(f, m): (mean, lo, hi, n) for f, t, m, mean, lo, hi, n in rows if t == 10.0}
    mean, lo, hi, n = at[("information-none", "entropy_bits")]
    assert (mean, n) == (125.0, 4)
    sd = np.std([50, 100, 150, 200], ddof=1)
    half = 3.1824463052837078 * sd / 2  # t(0.975, 3) * sd / sqrt(4)
    assert (lo, hi) == pytest.approx((125 - half, 125 + half), rel=T_QUANTILE_RTOL)
    # ratios only on seeds both flew: 0.5, 1.0, 1.5
    mean, lo, hi, n = at[("information-none", "entropy_bits_ratio_lawnmower")]
    assert n == 3 and mean == pytest.approx(1.0)
    assert hi - mean == pytest.approx(4.302652729749462 * 0.5 / math.sqrt(3), rel=T_QUANTILE_RTOL)
    assert ("lawnmower", "entropy_bits_ratio_lawnmower") not in at
    mean, lo, hi, n = at[("lawnmower", "f1")]
    assert (mean, lo, hi, n) == (0.5, 0.5, 0.5, 3)


def test_entropy_cdf_by_hand():
    spec = _spec(seeds=(0, 1), names=("lawnmower",))
    trials = {("lawnmower", 0): _fake("lawnmower", 0, 0.0)}
    trials[("lawnmower", 1)] = _fake("lawnmower", 1, 10000.0)  # the prior's entropy
    rows = stats.entropy_cdf(spec, trials, levels=3)
    at10 = [(e, c) for f, t, e, c in rows if t == 10.0]
    assert at10 == [(0.0, 0.5), (5000.0, 0.5), (10000.0, 1.0)]


# ------------------------------------------------------- reproducibility and safety

ROOT = Path(__file__).resolve().parents[1]
ORPHAN_TIMEOUT_S = 15.0  # s: workers look at their parent every 0.5 s (or die at once)
WORKERS_UP_TIMEOUT_S = 120.0  # s: two spawned workers import numpy, scipy, casadi


def _copy(reference, tmp_path, name="copy"):
    out = tmp_path / name
    shutil.copytree(reference, out)
    return out


def _argv(out, *extra):
    return ["sweep", "--formulations", ",".join(NAMES), "--seeds", "0-2", "--budget",
            str(BUDGET_S), "--jobs", "1", "--no-progress", "--out", str(out), *extra]  # fmt: skip


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_the_lock_file_pins_every_runtime_dependency_and_no_dev_tool():
    import tomllib

    from packaging.requirements import Requirement

    pins = {}
    for line in (ROOT / "requirements-lock.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[name.lower()] = version
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for text in project["dependencies"]:
        req = Requirement(text)
        assert req.name.lower() in pins, req.name
        assert req.specifier.contains(pins[req.name.lower()]), (req, pins[req.name.lower()])
    for dev in ("pytest", "hypothesis", "ruff", "dask", "distributed", "minsnap-trajectories"):
        assert dev not in pins, dev
    # the packages a sweep records are all pinned (at versions pyproject allows, above);
    # not compared with what is installed: a fresh machine may resolve newer releases
    for name in sweep.VERSION_PACKAGES:
        if name != "ipp-opt":
            assert name in pins, name


def test_resuming_with_other_versions_is_refused_unless_asked(reference, tmp_path, capsys):
    out = _copy(reference, tmp_path)
    settings = json.loads((out / "sweep.json").read_text())
    settings["versions"]["numpy"] = "0.0.1"
    (out / "sweep.json").write_text(json.dumps(settings))
    sweep.trial_path(out, "lawnmower", 2).unlink()  # one trial left to run
    before = _files(out)
    assert main(_argv(out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ipp-opt sweep: error:"), err
    installed = sweep.versions()["numpy"]
    for word in ("numpy 0.0.1", f"numpy {installed}", "--allow-version-change",
                 "requirements-lock.txt", "new --out"):  # fmt: skip
        assert word in err, word
    assert _files(out) == before
    # asked for: resumed, and the mix is recorded (sweep.json, summary.md, stderr)
    assert main(_argv(out, "--allow-version-change")) == 0
    err = capsys.readouterr().err
    assert f"numpy 0.0.1 recorded, {installed} runs the 1 remaining trials" in err
    resumed = json.loads((out / "sweep.json").read_text())["resumed_with"]
    assert len(resumed) == 1 and resumed[0]["trials_done_before"] == 5
    assert resumed[0]["changed"] == {"numpy": {"recorded": "0.0.1", "installed": installed}}
    assert (
        f"**Mixed versions**: resumed after 5 of 6 trials with numpy 0.0.1 → {installed}"
        in (out / "summary.md").read_text()
    )
    # the latest run's versions are the reference now: no flag needed to rerun
    assert main(_argv(out)) == 0


def test_a_second_sweep_into_the_same_folder_is_refused(reference, tmp_path, capsys):
    from ipp_opt._files import exclusive_lock

    out = _copy(reference, tmp_path)
    sweep.trial_path(out, "lawnmower", 2).unlink()
    before = _files(out)
    with exclusive_lock(out / sweep.LOCK_NAME, "the first sweep"):  # another run holds it
        assert main(_argv(out)) == 2
        err = capsys.readouterr().err
        assert "in use by another ipp-opt run" in err and err.count("\n") == 1, err
        assert main(["sweep", "--summarise", str(out)]) == 2
        assert "in use" in capsys.readouterr().err
        with pytest.raises(ValueError, match="in use"):
            sweep.run_sweep(out, _spec(), sweep.Backend("local", 1), progress=False)
    assert _files(out) == before
    assert main(_argv(out)) == 0  # once it is free


def test_a_sweep_holds_its_lock_while_it_runs_and_summarises(tmp_path, monkeypatch):
    from ipp_opt._files import exclusive_lock

    out = tmp_path / "held"
    seen = []

    def held(what):
        with pytest.raises(ValueError, match="in use"), exclusive_lock(out / "sweep.lock", "x"):
            pass
        seen.append(what)

    real = stats.summarise
    monkeypatch.setattr(stats, "summarise", lambda d: (held("summarise"), real(d))[1])
    spec = _spec(seeds=(0,), names=("lawnmower",))
    backend = sweep.Backend("local", 1)
    sweep.run_sweep(out, spec, backend, progress=False, on_record=lambda r: held("record"))
    assert seen == ["record", "summarise"]
    with exclusive_lock(out / "sweep.lock", "x"):  # released at the end
        pass


def test_out_must_be_new_empty_or_a_sweep(tmp_path, capsys):
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"mine")
    assert main(_argv(tmp_path / "photos")) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "holds no sweep.json (holds a.jpg)" in err, err
    assert _files(tmp_path) == {"photos/a.jpg": b"mine"}
    # an empty folder, or one with only a lock file or a killed write's temp file, is fine
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / ".sweep.json.123.abcd.tmp").write_text("{")
    spec = _spec(seeds=(0,), names=("lawnmower",))
    assert sweep.check_out(tmp_path / "empty") == tmp_path / "empty"
    sweep.run_sweep(tmp_path / "empty", spec, sweep.Backend("local", 1), progress=False)
    with pytest.raises(ValueError, match="trials/lawnmower of the sweep folder"):
        sweep.check_out(tmp_path / "empty" / "trials" / "lawnmower")


def test_summarise_names_the_corrupt_and_missing_trials(reference, tmp_path, capsys):
    out = _copy(reference, tmp_path)
    sweep.trial_path(out, "information-local", 0).write_text("{truncated")
    sweep.trial_path(out, "lawnmower", 2).unlink()
    assert main(["sweep", "--summarise", str(out)]) == 0
    cap = capsys.readouterr()
    assert cap.err.count("\n") == 1 and cap.err.startswith("ipp-opt sweep: warning:"), cap.err
    assert (
        "2 trials left out: 1 corrupt (information-local seed 0) and 1 missing (lawnmower seed 2)"
        in cap.err
    )
    md = (out / "summary.md").read_text()
    assert "| formulation | seeds | n (used) | failed | corrupt | missing |" in md
    assert "| information-local | 3 | 2 | 0 | 1 | 0 |" in md
    assert "| lawnmower | 3 | 2 | 0 | 0 | 1 |" in md
    assert "2 trials left out" in md
    assert (
        ",entropy_bits,".join(["", ""])
        and "information-local,20," in (out / "summary.csv").read_text()
    )
    n_used = {
        (ln.split(",")[0], ln.split(",")[-1])
        for ln in (out / "summary.csv").read_text().splitlines()[1:]
        if ",entropy_bits," in ln and ln.split(",")[1] == "20"
    }
    assert n_used == {("information-local", "2"), ("lawnmower", "2")}
    # many: the first few names, then "..."
    assert stats.problems_text([], [("a", s) for s in range(5)]) == (
        "5 trials left out: 5 missing (a seed 0, a seed 1, a seed 2, ...)"
    )


def test_sizes_are_refused_before_anything_is_allocated():
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="more than 100,000 seeds"):
        sweep.parse_seeds("0-99999999")
    with pytest.raises(ValueError, match="more than 100,000 seeds"):
        sweep.parse_seeds("0-60000,70000-130000")
    with pytest.raises(ValueError, match=r"2\^63 - 1"):
        sweep.parse_seeds(str(2**64))
    with pytest.raises(ValueError, match="= 120,000 trials, more than the limit 100,000"):
        sweep.SweepSpec.create(Scenario(), ("lawnmower", "information-none"), range(60_000))
    with pytest.raises(ValueError, match="jobs must be at most 1,024"):
        sweep.Backend("local", 5000)
    assert time.perf_counter() - t0 < 1.0
    assert len(sweep.parse_seeds("0-99999")) == sweep.MAX_SEEDS  # the limit itself is fine


def _live_in_group(pgid: int) -> list[int]:
    """Pids of the processes of process group ``pgid`` that are not zombies (/proc)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        state, _ppid, pgrp = stat[stat.rindex(")") + 2 :].split()[:3]
        if int(pgrp) == pgid and state != "Z":
            pids.append(int(d.name))
    return pids


def _threads(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return 0


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_kill_9_of_the_parent_leaves_no_worker_behind(tmp_path):
    cmd = [sys.executable, "-m", "ipp_opt.cli", "sweep", "--formulations", "information-local",
           "--seeds", "0-39", "--budget", "60", "--jobs", "2", "--no-progress",
           "--out", str(tmp_path / "o")]  # fmt: skip
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    pgid = proc.pid  # its own session and process group: every child is in it
    try:
        deadline = time.monotonic() + WORKERS_UP_TIMEOUT_S
        while True:  # both workers past their initializer (main thread + the watchdog)
            workers = [
                p
                for p in _live_in_group(pgid)
                if p != proc.pid and b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()
            ]
            if len(workers) == 2 and all(_threads(p) >= 2 for p in workers):
                break
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.05)
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + ORPHAN_TIMEOUT_S
        while left := _live_in_group(pgid):
            assert time.monotonic() < deadline, f"left behind: {left}"
            time.sleep(0.1)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pgid, signal.SIGKILL)  # this test's own processes only
        proc.wait()


def test_dask_local_is_quiet_and_binds_no_dashboard(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    cmd = [sys.executable, "-m", "ipp_opt.cli", "sweep", "--formulations", "lawnmower",
           "--seeds", "0", "--budget", "5", "--dask-local", "1", "--no-progress",
           "--out", str(out)]  # fmt: skip
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sweep: 1 formulations x 1 seeds"), lines
    # the cluster's arguments: no dashboard, no well-known port, unless asked
    import distributed

    seen = []

    class Stop(Exception):
        pass

    def fake(**kwargs):
        seen.append(kwargs)
        raise Stop

    monkeypatch.setattr(distributed, "LocalCluster", fake)
    task = [(_spec().scenario_toml, "lawnmower", 0)]
    for dashboard in (None, "localhost:8799"):
        with pytest.raises(Stop):
            list(sweep.Backend("dask-local", 1, dashboard=dashboard).run(task))
    assert seen[0]["dashboard_address"] == "127.0.0.1:0"
    assert seen[0]["scheduler_kwargs"] == {"dashboard": False}
    assert seen[1]["dashboard_address"] == "localhost:8799"
    assert seen[1]["scheduler_kwargs"] == {"dashboard": True}
    assert main(["sweep", "--dask-dashboard", ":8787", "--out", str(tmp_path / "x")]) == 2
