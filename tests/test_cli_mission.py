"""``ipp-opt mission`` and ``ipp-opt formulations``: files, formats, clear errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import formulations
from ipp_opt import scenario_io
from ipp_opt.cli import main
from ipp_opt.experiments.results import METRICS_COLUMNS
from ipp_opt.trajectory.io import TRAJECTORY_COLUMNS

LIMIT_TOL = 1e-6  # relative slack on the limits in the written samples (9 significant digits)


def test_mission_writes_the_file_contract(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "mission",
            "--formulation",
            "information-none",
            "--seed",
            "2",
            "--budget",
            "40",
            "--rate",
            "10",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    for name in ("trajectory.csv", "trajectory.npz", "metrics.csv", "summary.json", "mission.png"):
        assert (out / name).stat().st_size > 0
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    data = np.array(rows[1:], dtype=float)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(40.0, abs=1e-9)
    assert np.allclose(np.diff(data[:-1, 0]), 0.1)
    assert np.linalg.norm(data[:, 4:7], axis=1).max() <= 3.0 * (1 + LIMIT_TOL)
    assert np.linalg.norm(data[:, 7:10], axis=1).max() <= 1.5 * (1 + LIMIT_TOL)
    with open(out / "metrics.csv") as fh:
        mrows = list(csv.reader(fh))
    assert tuple(mrows[0]) == METRICS_COLUMNS
    summary = json.loads((out / "summary.json").read_text())
    for key in ("formulation", "seed", "budget_s", "final", "replans"):
        assert key in summary
    assert summary["formulation"] == "information-none" and summary["seed"] == 2
    assert summary["final"]["t"] == pytest.approx(40.0)
    assert float(mrows[-1][1]) == pytest.approx(summary["final"]["entropy_bits"])
    for r in summary["replans"]:
        for key in ("t", "wall_s", "evaluations", "objective_before", "objective_after", "status"):
            assert key in r
    assert "reference" in summary  # the lawnmower on the same seed
    assert "information-none seed 2" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, words",
    [
        (["--formulation", "nonsense"], ["unknown formulation 'nonsense'"]),
        (["--budget", "-5"], ["--budget", "-5"]),
        (["--budget", "nan"], ["--budget", "nan"]),
        (["--rate", "0"], ["--rate", "0"]),
        (["--seed", "-1"], ["--seed", "-1"]),
    ],
)
def test_mission_bad_options_give_one_line_errors(tmp_path, capsys, args, words):
    code = main(["mission", "--out", str(tmp_path / "x"), "--no-progress", *args])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err
    assert not (tmp_path / "x" / "summary.json").exists()


def test_formulations_lists_every_name(capsys):
    assert main(["formulations", "--all"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == formulations.names()
    seed_names = {
        f"{o}-{p}"
        for o in ("information", "classification", "time-varying")
        for p in ("none", "local", "global")
    } | {"lawnmower"}
    assert seed_names <= set(formulations.names())


def test_mission_reads_a_scenario_file_and_records_it(tmp_path, capsys):
    """--scenario flies that scenario; summary.json records it in full and
    trajectory.npz holds the flown polynomial exactly, so the run can be redone."""
    import dataclasses

    from ipp_opt.experiments.results import scenario_of
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.scenario import Scenario, UAVLimits
    from ipp_opt.trajectory import Trajectory

    custom = dataclasses.replace(
        Scenario(), budget_s=30.0, limits=UAVLimits(max_speed=2.0, max_accel=1.0)
    )
    path = tmp_path / "s.toml"
    path.write_text(scenario_io.dumps(custom))
    out = tmp_path / "run"
    args = ["mission", "--scenario", str(path), "--formulation", "information-none"]
    assert main([*args, "--seed", "4", "--out", str(out), "--no-progress", "--no-reference"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    flown = scenario_of(summary)
    assert flown.budget_s == 30.0 and flown.limits.max_speed == 2.0
    traj = Trajectory.load(out / "trajectory.npz")
    again = run_mission(flown, formulations.get("information-none"), seed=4).trajectory
    assert np.array_equal(traj.coeffs, again.coeffs)
    assert np.array_equal(traj.segment_times, again.segment_times)
    # --budget overrides the file's
    out2 = tmp_path / "run2"
    assert main([*args, "--budget", "20", "--out", str(out2), "--no-progress"]) == 0
    assert json.loads((out2 / "summary.json").read_text())["budget_s"] == 20.0


def test_no_feasible_first_plan_is_a_one_line_error_not_an_internal_one(
    tmp_path, capsys, monkeypatch
):
    from ipp_opt.planning.flyable import PlanningError
    from ipp_opt.planning.planner import Formulation

    def plan(self, *args, **kwargs):
        raise PlanningError("no feasible plan from this state")

    monkeypatch.setattr(Formulation, "plan", plan)
    out = tmp_path / "m"
    argv = ["mission", "--formulation", "information-none", "--budget", "10", "--no-reference",
            "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error" not in err, err
    assert err.startswith("ipp-opt mission: error: information-none: no feasible plan"), err
    assert "[start]" in err and not out.exists()
