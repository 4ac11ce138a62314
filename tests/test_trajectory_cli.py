"""``ipp-opt trajectory``: output files, JSON summary, and one-line errors."""

import json
import re

import numpy as np
import pytest

from ipp_opt.cli import main
from ipp_opt.trajectory.io import TRAJECTORY_COLUMNS

WAYPOINTS = "x,y,z\n25,25,45\n10,10,20\n40,15,10\n30,40,15\n"
SUMMARY_KEYS = {
    "duration_s",
    "toppra_min_duration_s",
    "max_speed",
    "max_accel",
    "cost",
    "method",
    "status",
    "solve_ms",
}


def write(tmp_path, text, name="wp.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("method", ["closed-form", "qp", "toppra"])
def test_cli_writes_trajectory_and_summary(tmp_path, capsys, method):
    out = tmp_path / "traj.csv"
    rc = main(
        [
            "trajectory",
            write(tmp_path, WAYPOINTS),
            "--vmax",
            "3",
            "--amax",
            "1.5",
            "--method",
            method,
            "--rate",
            "20",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert SUMMARY_KEYS <= set(summary) and summary["method"] == method
    assert summary["max_speed"] <= 3 * (1 + 1e-6) and summary["max_accel"] <= 1.5 * (1 + 1e-6)
    assert summary["toppra_min_duration_s"] <= summary["duration_s"] * (1 + 1e-9)
    header = out.read_text().splitlines()[0]
    assert header == ",".join(TRAJECTORY_COLUMNS)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(summary["duration_s"], abs=1e-6)
    np.testing.assert_allclose(data[0, 1:4], [25, 25, 45], atol=1e-6)
    np.testing.assert_allclose(data[-1, 1:4], [30, 40, 15], atol=1e-6)
    assert np.linalg.norm(data[:, 4:7], axis=1).max() <= 3 * (1 + 1e-6)
    assert np.linalg.norm(data[:, 7:10], axis=1).max() <= 1.5 * (1 + 1e-6)
    assert np.allclose(np.diff(data[:-1, 0]), 0.05)


BAD_FILES = {
    "one waypoint": ("x,y,z\n1,2,3\n", "at least 2 waypoints"),
    "no waypoints": ("x,y,z\n", "at least 2 waypoints"),
    "duplicate": ("x,y,z\n0,0,0\n1,1,1\n1,1,1\n", r"waypoints\[1\] and waypoints\[2\] coincide"),
    "nan": ("x,y,z\n0,0,0\nnan,1,1\n", "finite"),
    "inf": ("x,y,z\n0,0,0\n1,inf,1\n", "finite"),
    "header": ("a,b,c\n0,0,0\n1,1,1\n", "header must be 'x,y,z'"),
    "no header": ("0,0,0\n1,1,1\n", "header must be 'x,y,z'"),
    "fields": ("x,y,z\n0,0,0\n1,1\n", "expected 3 fields"),
    "text": ("x,y,z\n0,0,0\n1,one,1\n", "not a number"),
    "empty": ("", "empty file"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_cli_bad_waypoint_files(tmp_path, capsys, case):
    text, match = BAD_FILES[case]
    rc = main(["trajectory", write(tmp_path, text), "--out", str(tmp_path / "o.csv")])
    assert rc != 0
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("ipp-opt trajectory: error:")
    assert re.search(match, err)
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize(
    "option, value",
    [
        ("--vmax", "0"),
        ("--vmax", "-3"),
        ("--vmax", "nan"),
        ("--amax", "0"),
        ("--amax", "inf"),
        ("--amax", "fast"),
        ("--rate", "0"),
        ("--rate", "-50"),
    ],
)
def test_cli_bad_limits(tmp_path, capsys, option, value):
    rc = main(
        ["trajectory", write(tmp_path, WAYPOINTS), option, value, "--out", str(tmp_path / "o.csv")]
    )
    assert rc != 0
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and option in err


def test_cli_missing_file(tmp_path, capsys):
    rc = main(["trajectory", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o.csv")])
    assert rc != 0
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nope.csv" in err
