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


# ---- the mission figure and Fig. 1 on a short mission: colour by altitude, footprints,
# steps, legends outside the data
SHORT_S = 20.0  # s: four images, a replan or two


@pytest.fixture(scope="module")
def short_missions():
    import formulations
    from ipp_opt.planning.mission import run_mission

    scenario = dataclasses.replace(Scenario(), budget_s=SHORT_S)
    result = run_mission(scenario, formulations.get("information-none"), seed=1)
    reference = run_mission(scenario, formulations.get("lawnmower"), seed=1)
    return scenario, result, reference


def _renderer(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _legend_covers_no_axes(fig) -> None:
    r = _renderer(fig)
    (legend,) = fig.legends
    box = legend.get_window_extent(r)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(r)), ax.get_label() or ax.get_title()
    assert not any(ax.get_legend() for ax in fig.axes)  # no legend inside any panel


def _altitude_mappables(fig):
    """The scatters and line collections coloured through a norm (not the map image)."""
    from matplotlib.collections import LineCollection, PathCollection

    return [
        c
        for ax in fig.axes
        for c in ax.collections
        if isinstance(c, PathCollection | LineCollection) and c.get_array() is not None
    ]


def test_footprints_are_the_cameras_rectangles_clipped_to_the_field():
    from ipp_opt.experiments.plots import footprints

    sc = Scenario()
    h = 5.0 / np.tan(np.radians(30.0))  # a 10 m square at the default 60-degree FoV
    images = np.array([[0.0, 25.0, 25.0, h], [5.0, 2.0, 48.0, h], [10.0, 25.0, 25.0, 2 * h]])
    rects = footprints(sc.camera, sc.field, images)
    np.testing.assert_allclose(
        rects, [[20, 30, 20, 30], [0, 7, 43, 50], [15, 35, 15, 35]], atol=1e-12
    )
    # a second formulation: the camera's cell windows cover the same ground to a cell
    cell = sc.field.cell_size
    for (x0, x1, y0, y1), (iy0, iy1, ix0, ix1) in zip(
        rects, sc.camera.windows(sc.field, images[:, 1:]), strict=True
    ):
        assert abs(ix0 * cell - x0) <= cell and abs(ix1 * cell - x1) <= cell
        assert abs(iy0 * cell - y0) <= cell and abs(iy1 * cell - y1) <= cell


def test_mission_figure_colours_images_by_altitude_with_one_colour_bar(short_missions):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    from ipp_opt.experiments.plots import mission_figure

    scenario, result, reference = short_missions
    fig = mission_figure(result, scenario, reference=reference)
    _renderer(fig)  # a 3-D collection holds its (projected) segments once drawn
    bars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(fig.axes) == 6 and len(bars) == 2  # 3-D, map, entropy, F1 + two colour bars
    assert sorted(b.get_ylabel() for b in bars) == ["P(weed)", "image altitude [m]"]
    coloured = _altitude_mappables(fig)
    # the images in 3-D and from above, and the footprints: one norm, 0 .. max altitude
    assert len(coloured) == 3
    assert {(c.norm.vmin, c.norm.vmax) for c in coloured} == {(0.0, 45.0)}
    assert {c.get_cmap().name for c in coloured} == {"plasma"}
    (lines,) = [c for c in fig.axes[0].collections if isinstance(c, Line3DCollection)]
    assert len(lines.get_segments()) == len(result.images)  # one footprint per image
    np.testing.assert_allclose(lines.get_array(), result.images[:, 3])
    altitudes = [c.get_array() for c in coloured if c is not lines]
    for a in altitudes:
        np.testing.assert_allclose(a, result.images[:, 3])
    assert len({len(a) for a in altitudes}) == 1 and len(altitudes[0]) >= 2
    # the reference's path in 3-D, dashed
    dashed = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == 1


def test_mission_figure_draws_metrics_as_steps_and_its_legend_outside(short_missions):
    from ipp_opt.experiments.plots import mission_figure

    scenario, result, reference = short_missions
    fig = mission_figure(result, scenario, reference=reference)
    panels = [ax for ax in fig.axes if ax.get_ylabel().startswith(("map entropy", "F1"))]
    curves = [ln for ax in panels for ln in ax.get_lines()]  # entropy, F1: mission, reference
    assert len(curves) == 4
    assert {ln.get_drawstyle() for ln in curves} == {"steps-post"}
    _legend_covers_no_axes(fig)


def test_paths_figure_shares_the_altitude_scale_and_titles_its_numbers(short_missions):
    from ipp_opt.experiments.figures import panel_title, paths_figure, paths_numbers

    scenario, result, reference = short_missions
    results = [reference, result]
    fig = paths_figure(results, scenario, f1=True)
    coloured = _altitude_mappables(fig)
    assert len(coloured) == 4  # per panel: the path and the images
    assert {(c.norm.vmin, c.norm.vmax) for c in coloured} == {(0.0, 45.0)}
    assert [ax.get_label() for ax in fig.axes].count("<colorbar>") == 1
    assert [ax.get_title() for ax in fig.axes[:2]] == [
        panel_title(m) for m in paths_numbers(results, f1=True)["missions"]
    ]
    assert panel_title({"formulation": "x", "entropy_bits": 698.6, "f1": 0.6949}) == (
        "x: 699 bits, F1 0.69"
    )
    assert {ln.get_drawstyle() for ln in fig.axes[2].get_lines()} == {"steps-post"}
    _legend_covers_no_axes(fig)
