"""The shipped scenario suite: every scenario loads, validates, can start a mission and
flies a short one; --scenario NAME in mission and sweep; sweep --suite and its resume."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest

import formulations
from ipp_opt import scenario_io, suite
from ipp_opt.cli import main
from ipp_opt.experiments import sweep
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.start import check_mission_start
from ipp_opt.scenario import Scenario
from ipp_opt.scenario_io import same

SHORT_S = 10.0  # s: a mission long enough to take a few images and replan


def test_suite_lists_at_least_eight_scenarios_each_with_a_file_and_a_reason():
    listed = suite.entries()
    assert len(listed) >= 8 and len(set(suite.names())) == len(listed)
    for name, why in listed:
        assert suite.path(name).is_file() and why.strip() and "\n" not in why
    assert same(suite.load("seed"), Scenario())


def test_suite_spans_what_the_suite_promises():
    s = {n: suite.load(n) for n in suite.names()}
    areas = [x.field.size_x * x.field.size_y for x in s.values()]
    assert 10_000 in areas and max(areas) >= 40_000
    weeds = {type(x.weeds).__name__ for x in s.values()}
    assert {"PoissonWeeds", "ThomasClusters", "MaskFile"} <= weeds
    speeds = {x.limits.max_speed for x in s.values()}
    assert 3.0 in speeds and max(speeds) >= 5.0
    assert len({x.camera.frequency_hz for x in s.values()}) >= 3
    assert len({x.camera.fov_x_deg for x in s.values()}) >= 3
    budgets = [x.budget_s for x in s.values()]
    assert min(budgets) == 300.0 and max(budgets) >= 1200.0
    assert any(x.field.boundary is not None and x.field.no_fly for x in s.values())


@pytest.mark.parametrize("name", suite.names())
def test_every_suite_scenario_validates_and_can_start(name):
    scenario = suite.load(name)
    check_mission_start(scenario)
    again = scenario_io.loads(scenario_io.dumps(scenario, inline_mask=True))
    assert same(again, scenario)


HELD_OUT = ("triangle_field", "pentagon_field", "u_field",  # examples/data: polygon study
            "hexagon_field", "trapezoid_zone_field", "parallelogram_fast_field",
            "t_field")  # fmt: skip
HELD_OUT_RECTANGLES = ("rect_thomas_field", "rect_wide_field")  # the start-threshold study


@pytest.mark.parametrize("name", HELD_OUT)
def test_the_held_out_polygon_fields_validate_and_cut_the_lattice(name):
    """The polygon study's fields outside the suite (docs/suite.md) can start a mission,
    and each cuts the footprint lattice's grid (points off the polygon dropped), which is
    what the recommended formulation's saturated-map rule looks at."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "data" / f"{name}.toml"
    scenario = scenario_io.load(path)
    check_mission_start(scenario)
    lattice = formulations.get(formulations.RECOMMENDED).lattice
    grid = lattice.grid(scenario.field, scenario.camera)
    points = lattice.points(scenario.field, scenario.camera)
    assert not np.array_equal(grid, points)


@pytest.mark.parametrize("name", HELD_OUT_RECTANGLES)
def test_the_held_out_rectangles_validate_and_keep_the_whole_grid(name):
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "data" / f"{name}.toml"
    scenario = scenario_io.load(path)
    check_mission_start(scenario)
    lattice = formulations.get(formulations.RECOMMENDED).lattice
    grid = lattice.grid(scenario.field, scenario.camera)
    assert np.array_equal(grid, lattice.points(scenario.field, scenario.camera))


def test_every_suite_scenario_flies_a_short_mission():
    start = time.perf_counter()
    for name in suite.names():
        scenario = dataclasses.replace(suite.load(name), budget_s=SHORT_S)
        result = run_mission(scenario, formulations.get("information-none"), seed=0)
        assert len(result.images) >= 2, name
    assert time.perf_counter() - start < 60.0


def test_scenario_list_and_name(capsys):
    assert main(["scenario", "--list"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == list(suite.names())
    assert main(["scenario", "crop-rows-mask"]) == 0
    out = capsys.readouterr().out
    assert 'kind = "mask"' in out and "crop_rows_mask.npy" in out


def test_scenario_regime_says_where_the_recommended_formulation_optimises(capsys):
    """`scenario --regime` prints the start regime instead of the TOML: the crop rows
    (start pace 0.80, whole grid) optimise throughout, the L (1.96, cut) does not, and a
    formulation without a gate says so; the pace printed is start_regime's."""
    from pathlib import Path

    from ipp_opt.commands.scenario import regime_text
    from ipp_opt.planning.regime import start_regime

    assert main(["scenario", "crop-rows-mask", "--regime"]) == 0
    out = capsys.readouterr().out
    assert "information-paced-nlp" in out and "the whole grid" in out
    assert "optimises at every replan" in out and "[field]" not in out
    pace = start_regime(formulations.get(formulations.RECOMMENDED), suite.load("crop-rows-mask"))
    assert f"{pace.pace:.3f}" in out
    assert main(["scenario", "l-shaped-nofly", "--regime"]) == 0
    out = capsys.readouterr().out
    assert "cut by the field" in out and "per-replan rule" in out
    assert main(["scenario", "seed", "--regime", "--formulation", "information-global"]) == 0
    assert "gate         none" in capsys.readouterr().out
    # the default scenario, and a formulation file: the gate open on every lattice
    opened = Path(__file__).resolve().parents[1] / "examples" / "data" / "paced_open.toml"
    assert main(["scenario", "--default", "--regime", "--formulation-file", str(opened)]) == 0
    out = capsys.readouterr().out
    assert "paced-open" in out and "start threshold inf here: optimises at every replan" in out
    preset = formulations.get(formulations.RECOMMENDED)
    f = dataclasses.replace(preset, gate=dataclasses.replace(preset.gate, start_threshold=None))
    assert "no start threshold: the gate decides at each replan" in regime_text(f, Scenario())


@pytest.mark.parametrize(
    "argv, says",
    [
        (["seed", "--regime", "--formulation", "lawnmower"], "lawnmower"),
        (["seed", "--formulation", "information-global"], "--regime"),
        (["--list", "--regime"], "--regime needs a scenario"),
    ],
)
def test_scenario_regime_errors_are_one_line(argv, says, capsys):
    assert main(["scenario", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err


def test_an_unknown_name_is_a_one_line_error(capsys):
    assert main(["scenario", "no-such-scenario"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no-such-scenario" in err and "--list" in err


def test_mission_takes_a_suite_name(tmp_path):
    out = tmp_path / "m"
    code = main(["mission", "--scenario", "l-shaped-nofly", "--budget", "10",
                 "--formulation", "information-none", "--no-reference", "--out", str(out),
                 "--no-progress"])  # fmt: skip
    assert code == 0
    recorded = json.loads((out / "summary.json").read_text())
    assert "boundary" in json.dumps(recorded["scenario"])
    (out / "summary.json").unlink()  # export then needs the scenario: by its suite name
    plan = out / "plan.plan"
    assert main(["export", str(out), "--origin", "47.0,8.0", "--scenario", "l-shaped-nofly",
                 "--out", str(plan)]) == 0  # fmt: skip
    fence = json.loads(plan.read_text())["geoFence"]["polygons"]
    assert [p["inclusion"] for p in fence] == [True, False, False]  # the L and its 2 zones


def test_sweep_takes_a_suite_name(tmp_path):
    out = tmp_path / "s"
    code = main(["sweep", "--scenario", "fast-uav-dense", "--budget", "10", "--formulations",
                 "lawnmower", "--seeds", "0", "--jobs", "1", "--out", str(out),
                 "--no-progress"])  # fmt: skip
    assert code == 0
    spec = sweep.read_settings(out)
    assert spec.scenario.limits.max_speed == 5.0 and spec.scenario.budget_s == 10.0


def test_sweep_suite_refuses_budget_and_scenario(tmp_path, capsys):
    assert main(["sweep", "--suite", "--budget", "10", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--budget" in err and "own budget" in err
    assert not (tmp_path / "x").exists()
    assert main(["sweep", "--suite", "seed,nope", "--out", str(tmp_path / "y")]) == 2
    assert "nope" in capsys.readouterr().err


def _tiny_specs(names=("seed", "l-shaped-nofly"), seeds=(0, 1), budget=SHORT_S):
    scenarios = {n: dataclasses.replace(suite.load(n), budget_s=budget) for n in names}
    return sweep.suite_specs(scenarios, ("information-none", "lawnmower"), seeds)


def test_suite_study_runs_and_resumes(tmp_path):
    out = tmp_path / "study"
    specs = _tiny_specs()
    reports = sweep.run_suite(out, specs, sweep.Backend("local", 1), progress=False)
    assert {n: (r.total, r.computed, len(r.failed)) for n, r in reports.items()} == {
        "seed": (4, 4, 0),
        "l-shaped-nofly": (4, 4, 0),
    }
    listed = sweep.read_suite(out)["scenarios"]
    assert [e["name"] for e in listed] == ["seed", "l-shaped-nofly"]
    for e in listed:
        sub = out / e["name"]
        assert (sub / "summary.csv").is_file() and (sub / "summary.md").is_file()
        assert sweep.read_settings(sub).scenario_sha256 == e["sha256"]
    (out / "seed" / "trials" / "lawnmower" / "seed-1.json").unlink()
    again = sweep.run_suite(out, specs, sweep.Backend("local", 1), progress=False)
    assert (again["seed"].computed, again["seed"].skipped) == (1, 3)
    assert (again["l-shaped-nofly"].computed, again["l-shaped-nofly"].skipped) == (0, 4)
    # some of its scenarios resume alone, here with more seeds; suite.json is unchanged
    before = (out / sweep.SUITE_FILE).read_text()
    more = _tiny_specs(names=("seed",), seeds=(0, 1, 2))
    grown = sweep.run_suite(out, more, sweep.Backend("local", 1), progress=False)
    assert (grown["seed"].total, grown["seed"].computed, grown["seed"].skipped) == (6, 2, 4)
    assert set(grown) == {"seed"} and (out / sweep.SUITE_FILE).read_text() == before
    assert sweep.read_settings(out / "seed").seeds == (0, 1, 2)
    assert sweep.read_settings(out / "l-shaped-nofly").seeds == (0, 1)
    # a scenario not in the study, or one changed since, is refused, nothing written
    files = sorted(p for p in out.rglob("*") if p.is_file())
    stamps = [p.stat().st_mtime_ns for p in files]
    other = _tiny_specs(names=("seed", "fast-uav-dense"))
    with pytest.raises(ValueError, match=r"other scenarios .*fast-uav-dense not among them"):
        sweep.run_suite(out, other, sweep.Backend("local", 1), progress=False)
    changed = _tiny_specs(names=("seed",), budget=SHORT_S + 1.0)
    with pytest.raises(ValueError, match=r"seed changed since"):
        sweep.run_suite(out, changed, sweep.Backend("local", 1), progress=False)
    assert sorted(p for p in out.rglob("*") if p.is_file()) == files
    assert [p.stat().st_mtime_ns for p in files] == stamps


class _Recording:
    """A backend that runs its tasks in this process and remembers each batch."""

    def __init__(self):
        self.batches = []
        self.inner = sweep.Backend("local", 1)

    def run(self, tasks):
        self.batches.append(list(tasks))
        yield from self.inner.run(tasks)


def test_suite_study_runs_every_scenario_in_one_batch(tmp_path):
    """All scenarios' unfinished trials reach the backend as one batch (workers start
    once and no core idles at a scenario's end), each record lands in its own
    scenario's folder, and the records equal those of one sweep per scenario."""
    specs = _tiny_specs(seeds=(0,))
    rec = _Recording()
    reports = sweep.run_suite(tmp_path / "one", specs, rec, progress=False)
    assert [len(b) for b in rec.batches] == [4]
    assert {n: r.computed for n, r in reports.items()} == {"seed": 2, "l-shaped-nofly": 2}
    for name, spec in specs.items():
        alone = sweep.run_sweep(tmp_path / name, spec, sweep.Backend("local", 1), progress=False)
        assert alone.computed == 2
        got = sweep.read_trials(tmp_path / "one" / name, spec)
        ref = sweep.read_trials(tmp_path / name, spec)
        assert got.keys() == ref.keys()
        for key in ref:  # the same missions, up to their wall times
            assert got[key]["metrics"] == ref[key]["metrics"], (name, key)
            assert got[key]["images"] == ref[key]["images"], (name, key)
    rec.batches.clear()
    again = sweep.run_suite(tmp_path / "one", specs, rec, progress=False)
    assert sum(len(b) for b in rec.batches) == 0
    assert all(r.computed == 0 and r.skipped == 2 for r in again.values())


def test_suite_study_interrupted_keeps_what_finished_and_frees_every_folder(tmp_path):
    """An interrupt in the middle of the batch leaves the finished records valid, every
    scenario's lock released (a rerun resumes at once) and no summary written."""
    specs = _tiny_specs(seeds=(0,))

    class Interrupting(_Recording):
        def run(self, tasks):
            for i, r in enumerate(self.inner.run(tasks)):
                if i == 2:
                    raise KeyboardInterrupt
                yield r

    with pytest.raises(KeyboardInterrupt):
        sweep.run_suite(tmp_path / "s", specs, Interrupting(), progress=False)
    kept = sum(len(sweep.read_trials(tmp_path / "s" / n, spec)) for n, spec in specs.items())
    assert kept == 2
    assert not (tmp_path / "s" / "seed" / "summary.csv").exists()
    reports = sweep.run_suite(tmp_path / "s", specs, sweep.Backend("local", 1), progress=False)
    assert sum(r.computed for r in reports.values()) == 2
    assert sum(r.skipped for r in reports.values()) == 2


def test_suite_study_refuses_a_sweep_folder_and_a_busy_folder(tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="not empty"):
        sweep.check_out_suite(tmp_path / "busy")
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / "sweep.json").write_text("{}")
    with pytest.raises(ValueError, match="sweep folder"):
        sweep.check_out_suite(tmp_path / "sw")


def test_sweep_suite_on_the_command_line_runs_resumes_and_summarises(tmp_path, monkeypatch, capsys):
    real = scenario_io.load
    monkeypatch.setattr(scenario_io, "load",
                        lambda p: dataclasses.replace(real(p), budget_s=SHORT_S))  # fmt: skip
    out = tmp_path / "study"
    argv = ["sweep", "--suite", "seed,crop-rows-mask", "--formulations",
            "information-none,lawnmower", "--seeds", "0,1", "--jobs", "1", "--out", str(out),
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "seed: 4 trials: 4 run" in text and "crop-rows-mask: 4 trials: 4 run" in text
    assert [e["name"] for e in sweep.read_suite(out)["scenarios"]] == ["seed", "crop-rows-mask"]
    assert main(argv) == 0
    assert "crop-rows-mask: 4 trials: 0 run, 4 already done" in capsys.readouterr().out
    (out / "seed" / "summary.md").unlink()
    assert main(["sweep", "--summarise", str(out)]) == 0
    assert (out / "seed" / "summary.md").is_file()
    assert main(["leaderboard", str(out)]) == 0
    assert (out / "leaderboard.csv").read_text().count("\n") == 1 + 4


def test_a_suite_study_of_the_users_own_scenario_files(tmp_path, capsys):
    """--suite entries may be scenario files (named after the stem) or NAME=FILE, beside
    shipped names; the study resumes and ranks like the shipped suite's."""
    text = suite.path("seed").read_text()
    short = text.replace("budget_s = 300.0", f"budget_s = {SHORT_S}")
    assert short != text
    (tmp_path / "mine.toml").write_text(short)
    (tmp_path / "other.toml").write_text(short.replace("count = 120", "count = 30"))
    assert suite.parse_entries(f"{tmp_path / 'mine.toml'}, b={tmp_path / 'other.toml'}") == {
        "mine": tmp_path / "mine.toml",
        "b": tmp_path / "other.toml",
    }
    out = tmp_path / "study"
    argv = ["sweep", "--suite", f"{tmp_path / 'mine.toml'},b={tmp_path / 'other.toml'}",
            "--formulations", "information-none,lawnmower", "--seeds", "0", "--jobs", "1",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    assert "mine: 2 trials: 2 run" in capsys.readouterr().out
    assert [e["name"] for e in sweep.read_suite(out)["scenarios"]] == ["mine", "b"]
    assert sweep.read_settings(out / "b").scenario.weeds.count == 30
    assert main(argv) == 0 and "b: 2 trials: 0 run, 2 already done" in capsys.readouterr().out
    assert main(["leaderboard", str(out)]) == 0


@pytest.mark.parametrize(
    ("value", "says"),
    [
        ("seed,nope", "no suite scenario named 'nope'"),
        ("nope.toml", "no such scenario file"),
        ("x=nope.toml", "nope.toml is not a scenario file"),
        ("=seed", "the name before '=' is empty"),
        ("seed,seed", "names the scenario 'seed' twice"),
    ],
)
def test_bad_suite_entries_are_named(value, says):
    with pytest.raises(ValueError, match=says):
        suite.parse_entries(value)


@pytest.mark.parametrize("stem", ["my field", "suite.json", "_x"])
def test_a_file_whose_stem_cannot_name_a_folder_is_refused_before_anything_is_written(
    stem, tmp_path, capsys
):
    (tmp_path / f"{stem}.toml").write_text(suite.path("seed").read_text())
    out = tmp_path / "study"
    assert main(["sweep", "--suite", str(tmp_path / f"{stem}.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"suite scenario name {stem!r} is not a valid folder name" in err and "NAME=FILE" in err
    assert not out.exists()


def test_the_crop_row_mask_is_what_its_script_makes():
    import runpy
    from pathlib import Path

    import numpy as np

    script = Path(__file__).resolve().parents[1] / "examples" / "make_crop_rows_mask.py"
    made = runpy.run_path(str(script))["make_mask"]()
    shipped = np.load(suite.FOLDER / "crop_rows_mask.npy")
    assert shipped.dtype == bool and np.array_equal(made, shipped)
    scenario = suite.load("crop-rows-mask")
    assert shipped.shape == scenario.field.shape
