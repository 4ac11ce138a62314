"""Figures: ipp-opt figures draws the seed's figures from a sweep as PNG and PDF;
the example scripts run in their fast modes; matplotlib stays out of imports."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ipp_opt.cli import main
from ipp_opt.experiments import sweep
from ipp_opt.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]
BUDGET_S = 15.0  # s: three images after the first; figures need curves, not results
NAMES = ("information-local", "time-varying-none", "lawnmower")  # one of Fig. 3, one of Fig. 4
MIN_PNG_BYTES = 10_000  # a drawn figure, not an empty canvas


def _check_pair(stem: Path) -> None:
    from PIL import Image

    png, pdf = stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".pdf")
    assert png.stat().st_size > MIN_PNG_BYTES, png
    with Image.open(png) as im:
        assert im.size[0] > 400 and im.size[1] > 200
    assert pdf.read_bytes()[:5] == b"%PDF-", pdf


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("figsweep")
    scenario = dataclasses.replace(Scenario(), budget_s=BUDGET_S)
    spec = sweep.SweepSpec.create(scenario, NAMES, (0, 1))
    sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    return out


def test_figures_command_writes_png_and_pdf(small_sweep, tmp_path, capsys):
    figdir = tmp_path / "figs"
    assert main(["figures", str(small_sweep), "--out", str(figdir)]) == 0
    for stem in ("fig3_objectives", "fig4_optimisers", "all_formulations", "entropy_cdf",
                 "fig1_paths"):  # fmt: skip
        _check_pair(figdir / stem)
    assert not [p for p in figdir.iterdir() if p.name.startswith(".")]  # no temp files left
    assert "fig1_paths.pdf" in capsys.readouterr().out


def test_figures_rebuilds_a_missing_summary(small_sweep, tmp_path):
    import shutil

    src = tmp_path / "copy"
    shutil.copytree(small_sweep, src)
    (src / "summary.csv").unlink()
    assert main(["figures", str(src), "--no-fig1"]) == 0
    _check_pair(src / "figures" / "fig3_objectives")
    assert not (src / "figures" / "fig1_paths.png").exists()


def test_figures_errors_are_one_line(tmp_path, capsys, small_sweep):
    assert main(["figures", str(tmp_path)]) == 2
    assert "no sweep.json" in capsys.readouterr().err
    argv = ["figures", str(small_sweep), "--out", str(tmp_path), "--fig1-formulation", "nope"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "unknown formulation 'nope'" in err and err.count("\n") == 1


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_every_option_is_checked_before_a_file_is_written(small_sweep, tmp_path, capsys):
    import shutil

    src = tmp_path / "copy"
    shutil.copytree(small_sweep, src)
    (src / "summary.csv").unlink()  # would be rebuilt by a run that got that far
    before = _files(tmp_path)
    for extra, words in (
        (["--fig1-formulation", "nope"], "--fig1-formulation: unknown formulation 'nope'"),
        (["--fig1-formulation", "lawnmower"], "--fig1-formulation must be an adaptive"),
        (["--fig1-seed", "-1"], "--fig1-seed must lie in [0, 2^63 - 1], got -1"),
        (["--fig1-seed", str(2**64)], f"--fig1-seed must lie in [0, 2^63 - 1], got {2**64}"),
        (["--no-fig1", "--fig1-seed", "1"], "--fig1-seed cannot go with --no-fig1"),
        (["--out", str(src / "trials")], "trials/ folder of the sweep folder"),
        (["--out", str(src / "trials" / "lawnmower")], "sweep folder"),
        (["--out", str(src / "sweep.json")], "exists and is not a folder"),
        (["--out", ""], "--out must name a folder, got ''"),
    ):
        assert main(["figures", str(src), *extra]) == 2, extra
        err = capsys.readouterr().err
        assert words in err and err.count("\n") == 1, err
    (src / "figs" / "fig3_objectives.png").mkdir(parents=True)  # in the way of a figure
    assert main(["figures", str(src), "--out", str(src / "figs"), "--no-fig1"]) == 2
    assert "directory" in capsys.readouterr().err
    (src / "figs" / "fig3_objectives.png").rmdir()
    (src / "figs").rmdir()
    assert _files(tmp_path) == before


def test_skipped_figures_are_named_with_the_reason(tmp_path, capsys):
    out = tmp_path / "tvonly"
    scenario = dataclasses.replace(Scenario(), budget_s=10.0)
    spec = sweep.SweepSpec.create(scenario, ("time-varying-none", "lawnmower"), (0,))
    sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    assert main(["figures", str(out), "--no-fig1"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert "skipped fig3_objectives: none of information-local, classification-local, " \
        "time-varying-local is in the sweep" in text  # fmt: skip
    assert "skipped fig1_paths: --no-fig1" in text
    assert not (out / "figures" / "fig3_objectives.png").exists()
    _check_pair(out / "figures" / "fig4_optimisers")


def test_fig4_title_names_only_the_configurations_in_the_sweep(monkeypatch, tmp_path):
    from ipp_opt.experiments import figures as F

    assert F.fig4_title(["time-varying-none", "lawnmower"]) == (
        "Time-varying objective: no CMA-ES and the lawnmower (95 % bands)"
    )
    assert F.fig4_title(F.FIG4).startswith("Time-varying objective: no, local and global CMA-ES")
    assert F.fig3_title(["information-local", "time-varying-local"]).startswith(
        "Information and time-varying objectives with local CMA-ES:"
    )
    with pytest.raises(ValueError, match="none of"):
        F.fig4_title(["lawnmower"])
    titles = []
    monkeypatch.setattr(F, "save", lambda fig, stem: titles.append(fig._suptitle.get_text()))
    t = np.array([0.0, 5.0])
    row = {"t": t, "mean": t, "ci_low": t, "ci_high": t, "n": np.array([2.0, 2.0])}
    summary = {(n, m): row for n in ("time-varying-global", "lawnmower") for m, _ in F.PANELS}
    F.fig4_optimisers(summary, tmp_path / "f4")
    assert titles == ["Time-varying objective: global CMA-ES and the lawnmower (95 % bands)"]


def test_importing_the_figure_module_does_not_import_matplotlib():
    code = (
        "import sys, ipp_opt.experiments.figures, ipp_opt.commands.figures, "
        "ipp_opt.experiments.stats, ipp_opt.experiments.sweep\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


EXAMPLES = [  # each a small study in a subprocess: Figs. 3 and 4 run in the slow tier
    ("fig1_paths.py", ["fig1_paths"]),
    pytest.param("fig3_objectives.py", ["fig3_objectives"], marks=pytest.mark.slow),
    pytest.param("fig4_optimisers.py", ["fig4_optimisers"], marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("script", "stems"), EXAMPLES)
def test_examples_run_in_fast_mode(tmp_path, script, stems):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), "--fast", "--out", str(tmp_path)],
        check=True,
        env=env,
        cwd=tmp_path,
        capture_output=True,
    )
    for stem in stems:
        _check_pair(tmp_path / stem)
