"""The shipped docs figures' numbers, recomputed with the code.

Each figure ``make figures`` draws writes its printed numbers beside it
(``docs/figures/<name>.json``, examples/_docs.py).  These tests recompute them:

- the lawnmower and the information objective with the velocity-ramp timing are smooth
  (tests/goldens.py): their entropies and F1 must match within ``SMOOTH_RTOL``;
- a chaotic formulation (the time-varying objective has a classification term) can fly
  another, equally good mission on another CPU or BLAS: it is compared within the
  goldens' coarse tolerances (``goldens.COARSE``), and exactly on this machine's numbers
  is not promised;
- the sensor peaks and the trajectory durations are deterministic arithmetic: within
  ``ARITH_RTOL``.

Fast: the lawnmower, the sensor and the trajectory figures (about 3 s).  Slow: the
adaptive missions (fig1's time-varying-global, the polygon field's three).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import sys
from pathlib import Path

import pytest

import formulations
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "figures"
SMOOTH_RTOL = 1e-6  # goldens.METRIC_RTOL: reordered sums move 1e-16 .. 1e-11
ARITH_RTOL = 1e-9
SMOOTH = ("lawnmower", "information-none", "information-global")
# every figure `make figures` draws, and the sidecar that holds its numbers
SIDECARS = ("study100/fig1_paths", "polygon_field", "sensor_model", "trajectory_limits",
            "compare_5_seeds", "lattice_fill")  # fmt: skip


def _numbers(name: str) -> dict:
    return json.loads((DOCS / f"{name}.json").read_text())


def _example(name: str):
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(ROOT / "examples"))


def _check_mission(recorded: dict, result) -> None:
    from goldens import COARSE

    assert result.formulation == recorded["formulation"]
    name = recorded["formulation"]
    for key in ("entropy_bits", "f1"):
        if key not in recorded:
            continue
        got, want = float(getattr(result.final, key)), recorded[key]
        if name in SMOOTH:
            assert got == pytest.approx(want, rel=SMOOTH_RTOL), (name, key)
        else:
            rel, ab = COARSE[key]
            assert got == pytest.approx(want, rel=rel, abs=ab), (name, key)


@pytest.mark.parametrize("name", SIDECARS)
def test_every_docs_figure_has_its_numbers_beside_it(name):
    data = _numbers(name)
    png = DOCS / f"{name}.png"
    assert png.exists() and data["figure"] == png.name
    assert data["generator"].startswith("examples/") and data["generator"].endswith("--docs")


def test_fig1_lawnmower_numbers_match_the_code():
    data = _numbers("study100/fig1_paths")
    scenario = dataclasses.replace(Scenario(), budget_s=data["budget_s"])
    recorded = data["missions"][0]
    assert recorded["formulation"] == "lawnmower"
    _check_mission(recorded, run_mission(scenario, formulations.get("lawnmower"), data["seed"]))


@pytest.mark.slow
def test_fig1_adaptive_numbers_match_the_code():
    from ipp_opt.experiments.figures import panel_title, paths_figure, paths_numbers

    data = _numbers("study100/fig1_paths")
    scenario = dataclasses.replace(Scenario(), budget_s=data["budget_s"])
    results = _example("fig1_paths").missions(scenario, data["missions"][1]["formulation"],
                                               data["seed"])  # fmt: skip
    for recorded, r in zip(data["missions"], results, strict=True):
        _check_mission(recorded, r)
    # the titles drawn are the numbers recomputed
    fig = paths_figure(results, scenario)
    titles = [ax.get_title() for ax in fig.axes[: len(results)]]
    assert titles == [panel_title(m) for m in paths_numbers(results)["missions"]]


@pytest.mark.slow
def test_polygon_field_numbers_match_the_code():
    data = _numbers("polygon_field")
    ex = _example("polygon_field")
    scenario = ex.scenario(data["budget_s"])
    assert data["constraints_ok"] is True
    for recorded in data["missions"]:
        r = run_mission(scenario, formulations.get(recorded["formulation"]), seed=data["seed"])
        _check_mission(recorded, r)


def test_sensor_peaks_match_the_code(tmp_path):
    data = _numbers("sensor_model")
    peaks = _example("sensor_figure").sensor_figure(tmp_path / "s.png")
    assert set(peaks) <= set(data)
    for key, value in peaks.items():
        assert value == pytest.approx(data[key], rel=ARITH_RTOL), key


def test_lattice_fill_numbers_match_the_code(tmp_path):
    """Points and unseen shares are decisions and counts: equal, not close."""
    data = _numbers("lattice_fill")
    got = _example("lattice_fill_figure").lattice_fill_figure(tmp_path / "f.png")
    assert set(got) <= set(data)
    for key, value in got.items():
        assert value == data[key], key


def test_trajectory_durations_match_the_code():
    data = _numbers("trajectory_limits")
    ex = _example("trajectory_figure")
    got = ex.numbers(ex.trajectories())["duration_s"]
    assert set(got) == set(data["duration_s"])  # the labels, with TOPP-RA's gap
    for label, duration in got.items():
        assert duration == pytest.approx(data["duration_s"][label], rel=ARITH_RTOL), label


@pytest.mark.slow
def test_compare_numbers_match_the_code_for_the_smooth_formulations():
    import numpy as np

    data = _numbers("compare_5_seeds")
    for name in ("lawnmower", "information-none"):
        finals = [run_mission(Scenario(), formulations.get(name), seed=s).final
                  for s in range(data["seeds"])]  # fmt: skip
        for key in ("entropy_bits", "f1"):
            got = float(np.mean([getattr(m, key) for m in finals]))
            assert got == pytest.approx(data["final"][name][key], rel=SMOOTH_RTOL), (name, key)


def test_the_planning_page_table_is_the_5_seed_figures_numbers():
    """docs/planning.md's 5-field table states compare_5_seeds.json's numbers (rounded as
    printed), so redrawing the figure without the table (or the reverse) fails here."""
    import re

    numbers = json.loads((DOCS / "compare_5_seeds.json").read_text())["final"]
    page = (ROOT / "docs" / "planning.md").read_text()
    rows = re.findall(
        r"^\| ([\w-]+) \| (\d+) ± (\d+) \| ([\d.]+) \| ([\d.]+) \| [\d.]+ s \|$", page, re.M
    )
    assert {r[0] for r in rows} == set(numbers)
    for name, mean, sd, rate, f1 in rows:
        got = numbers[name]
        assert (int(mean), int(sd)) == (round(got["entropy_bits"]), round(got["entropy_sd"]))
        assert (float(rate), float(f1)) == (
            round(got["classification_rate"], 3),
            round(got["f1"], 3),
        )


@pytest.mark.parametrize(
    "study, scenarios",
    [("suite50", 9), ("polygons50", 4), ("hexagon50", 1), ("t50", 1), ("cut50", 7), ("l50", 1)],
)
def test_the_suite_pages_check_tables_are_the_studys(study, scenarios):
    """docs/suite.md's check tables are the shipped studies' leaderboards' (figures/suite50
    and figures/polygons50: leaderboard.md's check section, written from the same rows as
    check.csv), and their percentages are check.csv's, rounded as printed."""
    import csv
    import re

    page = (ROOT / "docs" / "suite.md").read_text()
    board = (DOCS / study / "leaderboard.md").read_text().split("## Check:", 1)[1]
    rows = [line for line in board.splitlines() if line.startswith("| ") and " vs " in line]
    assert len(rows) == scenarios
    for line in rows:
        assert line in page, line
    with open(DOCS / study / "check.csv", newline="") as fh:
        checks = {c["scenario"]: c for c in csv.DictReader(fh)}
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        c = checks[cells[0]]
        assert cells[1] == c["n"]
        for cell, key in zip(cells[2:5], ("B3", "2B3", "B"), strict=True):
            cell_re = r"([+-][\d.]+) % \[([+-][\d.]+)\] vs (\S+)"
            mean, high, best = re.fullmatch(cell_re, cell).groups()
            assert best == c[f"best_{key}"]
            assert float(mean) == round(float(c[f"pct_{key}"]), 1)
            assert float(high) == round(float(c[f"pct_{key}_high"]), 1)
        assert (cells[-1] == "yes") == (c["within"] == "True")


def test_the_start_pace_figures_fields_are_what_the_code_says_and_the_page_shows():
    """docs/figures/start_pace.json (drawn from sweeps not shipped): each field's start
    pace and whether the field cut its lattice, recomputed from the scenario the sweeps
    recorded (the pace within 1e-6: arithmetic over one planned trajectory; which side of
    the recommended formulation's thresholds, and the lattice, exactly); docs/suite.md's
    table is the figure's rows."""
    from ipp_opt import scenario_io

    mod = _example("start_pace_figure")
    data = _numbers("start_pace")
    gate = formulations.get(formulations.RECOMMENDED).gate
    assert len(data["fields"]) >= 5
    for r in data["fields"]:
        pace, regular = mod.pace_and_lattice(scenario_io.loads(r["scenario_toml"]))
        assert pace == pytest.approx(r["start_pace"], rel=1e-6), r["field"]
        assert (regular is False) == r["cut"], r["field"]
        threshold = gate.irregular_start_threshold if r["cut"] else gate.start_threshold
        assert (pace < threshold) == (r["start_pace"] < threshold), r["field"]
    assert mod.table(data["fields"]) in (ROOT / "docs" / "suite.md").read_text()
