"""Bad and hostile inputs, table-driven: the command line, the Python API and files
(the harness is ``tests/hostile.py``).

Every case asserts the exit status (CLI) or the exception type (API), that the message
is one line naming the parameter or file and the value, and that every file that
existed before is byte-identical afterwards (and no file was added: no partial output,
no temporary file left behind). The bounded-resource cases also assert that the
refusal comes before the work (a time bound far below what the work would take).
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from hostile import WAYPOINTS, Case, M, T, _full_disk_for, run_case

from ipp_opt.cli import main

CLI_CASES = [
    # --- trajectory: numbers (ranges, overflow, nonsense)
    Case(
        "rate-1e7",
        T("wps.csv", "--rate", "1e7", "--out", "new.csv"),
        words=("--rate", "1e7"),
        fast=True,
    ),
    Case(
        "rate-1e300", T("wps.csv", "--rate", "1e300", "--out", "new.csv"), words=("--rate", "1e300")
    ),
    Case("rate-zero", T("wps.csv", "--rate", "0", "--out", "new.csv"), words=("--rate", "'0'")),
    Case("rate-nan", T("wps.csv", "--rate", "nan", "--out", "new.csv"), words=("--rate", "nan")),
    Case(
        "vmax-1e200", T("wps.csv", "--vmax", "1e200", "--out", "new.csv"), words=("--vmax", "1e200")
    ),
    Case(
        "vmax-1e-300",
        T("wps.csv", "--vmax", "1e-300", "--out", "new.csv"),
        words=("--vmax", "1e-300"),
    ),
    Case("vmax-1e-6", T("wps.csv", "--vmax", "1e-6", "--out", "new.csv"), words=("--vmax", "1e-6")),
    Case(
        "vmax-1e6",
        T("wps.csv", "--vmax", "1e6", "--amax", "1e6", "--out", "new.csv"),
        words=("--vmax", "1e6"),
    ),
    Case("amax-1e-9", T("wps.csv", "--amax", "1e-9", "--out", "new.csv"), words=("--amax", "1e-9")),
    Case("amax-text", T("wps.csv", "--amax", "fast", "--out", "new.csv"), words=("--amax", "fast")),
    Case("vmax-empty", T("wps.csv", "--vmax", "", "--out", "new.csv"), words=("--vmax", "''")),
    Case(
        "altitude-order",
        T("wps.csv", "--min-altitude", "50", "--max-altitude", "20", "--out", "new.csv"),
        words=("--min-altitude", "50"),
    ),
    Case(
        "max-altitude-1e9",
        T("wps.csv", "--max-altitude", "1e9", "--out", "new.csv"),
        words=("--max-altitude", "1e9"),
    ),
    Case(
        "method-bogus",
        T("wps.csv", "--method", "fastest", "--out", "new.csv"),
        words=("--method", "fastest"),
    ),
    Case("unknown-option", T("wps.csv", "--speed", "3", "--out", "new.csv"), words=("--speed",)),
    # --- trajectory: waypoint files
    Case("far-apart", T("far.csv", "--out", "new.csv"), words=("far.csv", "1e+09")),
    Case(
        "below-ground", T("below.csv", "--out", "new.csv"), words=("below.csv", "z = -1", "ground")
    ),
    Case(
        "at-1000m", T("high.csv", "--out", "new.csv"), words=("high.csv", "1000", "--max-altitude")
    ),
    Case("utf-16", T("utf16.csv", "--out", "new.csv"), words=("utf16.csv", "UTF-8")),
    Case("binary", T("binary.csv", "--out", "new.csv"), words=("binary.csv", "UTF-8")),
    Case("nul-byte", T("nul.csv", "--out", "new.csv"), words=("nul.csv:3", "not a number")),
    Case(
        "field-200kB",
        T("hugefield.csv", "--out", "new.csv"),
        words=("hugefield.csv:2", "field limit"),
    ),
    Case("duplicates", T("dup.csv", "--out", "new.csv"), words=("waypoints[1]", "coincide")),
    Case("bad-header", T("header.csv", "--out", "new.csv"), words=("header.csv:1", "a,b,c")),
    Case(
        "qp-101", T("qp101.csv", "--method", "qp", "--out", "new.csv"), words=("qp101.csv", "100")
    ),
    Case("missing-file", T("nope.csv", "--out", "new.csv"), words=("nope.csv",)),
    Case("input-is-folder", T("earlier", "--out", "new.csv"), words=("earlier", "directory")),
    Case(
        "rows-long-path",
        T("long.csv", "--rate", "1000", "--out", "new.csv"),
        words=("--rate", "1000", "rows"),
        fast=True,
    ),
    # --- trajectory: outputs
    Case("out-is-input", T("wps.csv", "--out", "wps.csv"), words=("--out", "wps.csv", "input")),
    Case("out-empty", T("wps.csv", "--out", ""), words=("--out", "''")),
    Case("out-folder", T("wps.csv", "--out", "earlier"), words=("--out", "earlier")),
    Case("out-no-parent", T("wps.csv", "--out", "no/such/dir/t.csv"), words=("no/such/dir/t.csv",)),
    Case(
        "out-full-disk",
        T("wps.csv", "--out", "out.csv"),
        words=("out.csv", "No space left"),
        patch=_full_disk_for("out.csv"),
    ),
    # --- mission: options, sizes, folders (all refused before anything is flown)
    Case("m-rate-1e7", M("--rate", "1e7", "--out", "run"), words=("--rate", "1e+07"), fast=True),
    Case(
        "m-rows",
        M("--budget", "1e6", "--out", "run"),
        words=("--budget", "--rate", "rows"),
        fast=True,
    ),
    Case(
        "m-images",
        M("--budget", "2e5", "--rate", "0.001", "--out", "run"),
        words=("--budget", "images"),
        fast=True,
    ),
    Case("m-budget-nan", M("--budget", "nan", "--out", "run"), words=("--budget", "nan")),
    Case("m-budget-negative", M("--budget", "-5", "--out", "run"), words=("--budget", "-5")),
    Case("m-seed-negative", M("--seed", "-1", "--out", "run"), words=("--seed", "-1")),
    Case("m-seed-huge", M("--seed", str(2**64), "--out", "run"), words=("--seed", str(2**64))),
    Case("m-seed-float", M("--seed", "1.5", "--out", "run"), words=("--seed", "1.5")),
    Case("m-formulation", M("--formulation", "nonsense", "--out", "run"), words=("nonsense",)),
    Case(
        "m-out-not-empty",
        M("--budget", "20", "--out", "earlier"),
        words=("--out", "earlier", "--force"),
    ),
    Case(
        "m-force-odd-folder",
        M("--budget", "20", "--out", "odd", "--force"),
        words=("--force", "odd", "sub"),
    ),
    Case("m-out-is-file", M("--budget", "20", "--out", "out.csv"), words=("--out", "out.csv")),
    Case("m-out-empty", M("--budget", "20", "--out", ""), words=("--out", "''")),
]


def _load_mask(name):
    from ipp_opt.field import MaskField

    return lambda tmp: MaskField.load(tmp / name)


def _scenario(**kw):
    from ipp_opt import Scenario

    return lambda tmp: Scenario(**kw)


API_CASES = [
    Case(
        "limits-bool",
        call=lambda tmp: __import__("ipp_opt").UAVLimits(max_speed=True),
        expect=ValueError,
        words=("limits.max_speed", "True"),
    ),
    Case(
        "limits-string",
        call=lambda tmp: __import__("ipp_opt").UAVLimits(max_accel="3"),
        expect=ValueError,
        words=("limits.max_accel", "'3'"),
    ),
    Case(
        "dynamic-limits-numpy-bool",
        call=lambda tmp: __import__("ipp_opt.trajectory", fromlist=["x"]).DynamicLimits(
            np.True_, 1.5
        ),
        expect=ValueError,
        words=("max_speed", "True"),
    ),
    Case(
        "weeds-count-nan",
        call=lambda tmp: __import__("ipp_opt").PoissonWeeds(count=math.nan),
        expect=ValueError,
        words=("weeds.count", "nan"),
    ),
    Case(
        "weeds-count-1e12",
        call=lambda tmp: __import__("ipp_opt").PoissonWeeds(count=1e12),
        expect=ValueError,
        words=("weeds.count", "1000000000000"),
    ),
    Case(
        "clusters-inf",
        call=lambda tmp: __import__("ipp_opt").ThomasClusters(n_clusters=math.inf),
        expect=ValueError,
        words=("weeds.n_clusters", "inf"),
    ),
    Case(
        "grid-cells",
        call=lambda tmp: __import__("ipp_opt").FieldSpec(cell_size=1e-3),
        expect=ValueError,
        words=("field.cell_size", "0.001", "cells"),
    ),
    Case(
        "start-bool",
        call=lambda tmp: __import__("ipp_opt").StartState(position=[True, 1, 2]),
        expect=ValueError,
        words=("start.position", "True"),
    ),
    Case(
        "budget-bool", call=_scenario(budget_s=True), expect=ValueError, words=("budget_s", "True")
    ),
    Case(
        "camera-1MHz",
        call=lambda tmp: __import__("ipp_opt").Scenario(
            camera=__import__("ipp_opt").Camera(frequency_hz=1e6)
        ),
        expect=ValueError,
        words=("camera.frequency_hz", "1000000.0", "images"),
    ),
    Case("mask-empty-npy", call=_load_mask("empty.npy"), expect=ValueError, words=("empty.npy",)),
    Case(
        "mask-huge-npy",
        call=_load_mask("huge.npy"),
        expect=ValueError,
        words=("huge.npy", "400,000,000"),
    ),
    Case(
        "mask-object-npy",
        call=_load_mask("objects.npy"),
        expect=ValueError,
        words=("objects.npy", "object"),
    ),
    Case(
        "mask-bomb-png",
        call=_load_mask("bomb.png"),
        expect=ValueError,
        words=("bomb.png", "225000000"),
        fast=True,
    ),
    Case(
        "mask-big-png",
        call=_load_mask("bigimage.png"),
        expect=ValueError,
        words=("bigimage.png", "25,000,000"),
        fast=True,
    ),
    Case("mask-junk-png", call=_load_mask("junk.png"), expect=ValueError, words=("junk.png",)),
    Case(
        "mask-missing", call=_load_mask("gone.npy"), expect=FileNotFoundError, words=("gone.npy",)
    ),
    Case(
        "read-utf16",
        call=lambda tmp: __import__("ipp_opt.trajectory", fromlist=["x"]).read_waypoints_csv(
            tmp / "utf16.csv"
        ),
        expect=ValueError,
        words=("utf16.csv", "UTF-8"),
    ),
    Case(
        "toppra-gridpoints-bool",
        call=lambda tmp: __import__("ipp_opt.trajectory", fromlist=["x"]).TimeOptimal(
            __import__("ipp_opt").UAVLimits(), gridpoints=True
        ),
        expect=ValueError,
        words=("gridpoints", "True"),
    ),
]


def _write_rows(tmp, rate):
    from ipp_opt.trajectory import ClosedFormMinSnap, write_trajectory_csv

    w = np.array([[0.0, 0, 10], [5, 0, 10]])
    traj = ClosedFormMinSnap().solve(w, [3.0]).trajectory
    return write_trajectory_csv(tmp / "out.csv", traj, rate)


API_CASES += [
    Case(
        "write-rate-1e9",
        call=lambda tmp: _write_rows(tmp, 1e9),
        expect=ValueError,
        words=("rate", "1000000000"),
        fast=True,
    ),
    Case(
        "write-rate-bool",
        call=lambda tmp: _write_rows(tmp, True),
        expect=ValueError,
        words=("rate", "True"),
    ),
]

CASES = CLI_CASES + API_CASES


def test_the_table_is_large_enough():
    assert len(CASES) >= 40 and len({c.id for c in CASES}) == len(CASES)
    assert len(CLI_CASES) >= 30 and len(API_CASES) >= 15


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path, capsys, monkeypatch):
    run_case(case, tmp_path, capsys, monkeypatch)


# ----------------------------------------------------------------- resources, honestly


def test_closed_form_solves_10000_waypoints_quickly_and_like_the_dense_solve():
    from ipp_opt.trajectory import ClosedFormMinSnap, DynamicLimits, minsnap, velocity_ramp_times

    rng = np.random.default_rng(3)
    limits = DynamicLimits(3.0, 1.5)
    w = rng.uniform(0, 50, (200, 3))
    t = velocity_ramp_times(w, limits)
    sparse = ClosedFormMinSnap().solve(w, t)
    dense_gen = ClosedFormMinSnap()
    # the dense path on the same problem: an independent solve of the same system
    orig = minsnap.DENSE_MAX_SEGMENTS
    try:
        minsnap.DENSE_MAX_SEGMENTS = 10**9
        dense = dense_gen.solve(w, t)
    finally:
        minsnap.DENSE_MAX_SEGMENTS = orig
    SOLVE_AGREEMENT = 1e-8  # two factorisations of one SPD system (cond ~1e6 after scaling)
    scale = np.abs(dense.trajectory.coeffs).max()
    assert (
        np.abs(sparse.trajectory.coeffs - dense.trajectory.coeffs).max() <= SOLVE_AGREEMENT * scale
    )
    assert sparse.cost == pytest.approx(dense.cost, rel=SOLVE_AGREEMENT)

    w = rng.uniform(0, 50, (10_000, 3))
    t0 = time.perf_counter()
    sol = ClosedFormMinSnap().solve(w, velocity_ramp_times(w, limits))
    assert time.perf_counter() - t0 < 10.0  # dense: an 18 GiB matrix, MemoryError
    np.testing.assert_allclose(sol.trajectory(sol.trajectory.knot_times), w, atol=1e-6)


@pytest.mark.parametrize("n", [60, 300])
def test_toppra_minimum_never_exceeds_a_feasible_polynomial_on_long_paths(n):
    from ipp_opt.trajectory import (
        ClosedFormMinSnap,
        DynamicLimits,
        TimeOptimal,
        TrajectoryInfeasible,
        check_dynamics,
        scale_to_limits,
        velocity_ramp_times,
    )
    from ipp_opt.trajectory.retime import MIN_DURATION_SLACK

    rng = np.random.default_rng(n)
    limits = DynamicLimits(3.0, 1.5)
    w = np.column_stack([rng.uniform(0, 50, (n, 2)), rng.uniform(5, 40, n)])
    poly = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, limits), limits)
    assert check_dynamics(poly.trajectory, limits).ok
    res = TimeOptimal(limits).retime(poly.trajectory)
    assert res.min_duration <= poly.trajectory.duration * (1 + MIN_DURATION_SLACK)
    assert res.n_gridpoints > 100  # scaled with the segments, not the fixed default
    assert check_dynamics(res.trajectory, limits).ok
    if n >= 300:  # a fixed 100 gridpoints (the old default) is dishonest on this path
        coarse = TimeOptimal(limits, gridpoints=100, per_segment=1, max_gridpoints=100)
        with pytest.raises(TrajectoryInfeasible) as info:  # refuses to report it
            coarse.retime(poly.trajectory)
        assert info.value.status == "grid-limit"


def test_toppra_report_failure_is_null_and_the_run_succeeds(tmp_path, capsys):
    # 1,500 waypoints: the closed form is fine, TOPP-RA's grid would exceed its cap
    rng = np.random.default_rng(0)
    w = np.column_stack([rng.uniform(0, 50, (1500, 2)), rng.uniform(5, 40, 1500)])
    src = tmp_path / "w.csv"
    np.savetxt(src, w, delimiter=",", header="x,y,z", comments="", fmt="%.4f")
    out = tmp_path / "t.csv"
    code = main(["trajectory", str(src), "--rate", "1", "--allow-infeasible", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    summary = json.loads(cap.out)
    assert summary["toppra_min_duration_s"] is None and "max_gridpoints" in summary["toppra_error"]
    rows = out.read_text().count("\n") - 1
    assert rows == math.ceil(summary["duration_s"] - 1e-9) + 1  # 1 Hz and the final time
    assert summary["max_speed"] <= 3.0 * (1 + 1e-6)
    # a dip below the ground between waypoints is flagged, not hidden
    if summary["min_z"] < 0:
        assert "warning" in cap.err and "--min-altitude" in cap.err


def test_debug_shows_the_traceback_and_bugs_are_one_line(tmp_path, capsys, monkeypatch):
    import ipp_opt.commands.formulations as cmd

    def boom(args):
        raise KeyError("unexpected")

    monkeypatch.setattr(cmd, "run", boom)
    assert main(["formulations"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error: KeyError" in err and "--debug" in err
    assert main(["--debug", "formulations"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("ipp-opt formulations:")


def test_bom_is_accepted(tmp_path, capsys):
    src = tmp_path / "bom.csv"
    src.write_bytes(b"\xef\xbb\xbf" + WAYPOINTS.encode())
    assert main(["trajectory", str(src), "--out", str(tmp_path / "t.csv")]) == 0
    assert json.loads(capsys.readouterr().out)["n_waypoints"] == 4


def test_help_states_the_ranges_and_the_limits_in_force(capsys):
    from ipp_opt.commands.trajectory import RANGES
    from ipp_opt.sensor import MAX_IMAGES
    from ipp_opt.trajectory.io import MAX_TRAJECTORY_ROWS

    for command in ("trajectory", "mission"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert f"{MAX_TRAJECTORY_ROWS:,}" in text
        if command == "mission":
            assert f"{MAX_IMAGES:,} images" in text
        else:
            for option, (lo, hi, unit) in RANGES.items():
                assert f"{lo:g} to {hi:g} {unit}" in text, option
