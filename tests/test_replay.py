"""Mission replay: replay.npz keeps every replan's map, lattice and plans and every image;
``ipp-opt replay`` animates it, ``ipp-opt figures MISSION_DIR`` draws the paper's Fig. 2."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import formulations
from ipp_opt import Scenario
from ipp_opt.cli import main
from ipp_opt.experiments.replay import read_replay, replay_arrays, write_replay
from ipp_opt.experiments.results import scenario_of
from ipp_opt.planning.mission import run_mission
from ipp_opt.trajectory import Trajectory

MAP_TOL = 1e-4  # log-odds: images replayed from float32 increments against float32 maps


QUICK = """[formulation]
name = "quick-local"
base = "time-varying-local"
replan_after = 1
[formulation.optimiser]
kind = "cmaes"
scope = "local"
popsize = 6
iterations = 6
"""  # CMA-ES on short plans: several replans in a 40 s mission, in a few seconds


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    """A short mission with CMA-ES, written by ``ipp-opt mission``."""
    home = tmp_path_factory.mktemp("replay")
    out, spec = home / "m", home / "quick.toml"
    spec.write_text(QUICK)
    argv = ["mission", "--formulation-file", str(spec), "--budget", "40", "--seed", "1",
            "--no-reference", "--rate", "2", "--no-progress", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    return out


def test_replay_file_holds_every_replan_and_image(mission_dir):
    r = read_replay(mission_dir)
    summary = json.loads((mission_dir / "summary.json").read_text())
    scenario = scenario_of(summary)
    k, (ny, nx) = r.n_replans, scenario.field.shape
    assert k == len(summary["replans"]) >= 1
    assert r.belief.shape == (k, ny, nx) and r.belief.dtype == np.float32
    assert r.t.shape == (k,) and r.t[0] == 0.0 and np.all(np.diff(r.t) > 0)
    assert r.images.shape[1] == 4 and len(r.image_window) == len(r.images)
    assert r.formulation == "quick-local" and r.seed == 1
    assert k >= 3
    for j in range(k):
        assert r.lattice[j].shape[1] == 3 and r.greedy[j].shape == (7, 3)
        assert r.path[j] in ("greedy", "optimised") or r.path[j].startswith("optimised")
        if r.path[j] == "greedy":  # the flown plan's viewpoints are the greedy ones
            assert np.array_equal(r.waypoints[j], r.greedy[j])
        elif r.optimised[j] is not None:
            assert np.array_equal(r.waypoints[j], r.optimised[j])
    # the stored flown pieces, joined, are trajectory.npz's path, bit for bit
    flown = Trajectory.load(mission_dir / "trajectory.npz")
    joined = r.trajectory()
    assert np.array_equal(joined.coeffs, flown.coeffs)
    assert np.array_equal(joined.segment_times, flown.segment_times)
    assert (mission_dir / "replay.npz").stat().st_size < 1_000_000


def test_the_map_before_each_replan_is_the_images_replayed(mission_dir):
    r = read_replay(mission_dir)
    scenario = scenario_of(json.loads((mission_dir / "summary.json").read_text()))
    assert np.array_equal(r.belief[0], r.map_after(scenario.belief(), 1).logodds.astype("f4"))
    for k in range(r.n_replans):
        n = int(np.sum(r.images[:, 0] <= r.t[k] + 1e-9))  # the images taken before replan k
        grid = r.map_after(scenario.belief(), n)
        np.testing.assert_allclose(grid.logodds, r.belief[k], rtol=0, atol=MAP_TOL)
    # the maps do change between replans (not one map stored K times); images from high
    # up, where the classifier says nothing, may leave one unchanged
    assert any(not np.allclose(a, b) for a, b in zip(r.belief[1:], r.belief[:-1], strict=True))
    end = r.map_after(scenario.belief(), len(r.images)).logodds
    np.testing.assert_allclose(end, r.belief_final, rtol=0, atol=MAP_TOL)


def test_a_lawnmower_replay_keeps_its_corners_and_no_lattice(tmp_path):
    scenario = dataclasses.replace(Scenario(), budget_s=30.0)
    result = run_mission(scenario, formulations.get("lawnmower"), 0, replay=True)
    write_replay(tmp_path / "replay.npz", result, scenario.field.cell_size)
    r = read_replay(tmp_path / "replay.npz")
    assert r.n_replans == 1 and r.path == ("coverage",)
    assert r.lattice == (None,) and r.greedy == (None,) and r.optimised == (None,)
    assert r.waypoints[0].shape[1] == 3 and len(r.waypoints[0]) >= 4
    assert r.first_changed() is None
    with pytest.raises(ValueError, match="kept no replay"):
        replay_arrays(run_mission(scenario, formulations.get("lawnmower"), 0), 0.5)


def test_read_replay_refuses_other_files(tmp_path):
    with pytest.raises(ValueError, match="no replay file"):
        read_replay(tmp_path)
    (tmp_path / "replay.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a replay .npz file"):
        read_replay(tmp_path / "replay.npz")
    np.savez(tmp_path / "other.npz", format=np.array("something else"))
    with pytest.raises(ValueError, match="not a replay file"):
        read_replay(tmp_path / "other.npz")


def test_replay_command_writes_a_gif_of_the_expected_frames(mission_dir, tmp_path, capsys):
    from PIL import Image

    gif = tmp_path / "m.gif"
    n_images = len(read_replay(mission_dir).images)
    assert main(["replay", str(mission_dir), "--out", str(gif), "--every", "3", "--dpi", "30",
                 "--fps", "8"]) == 0  # fmt: skip
    frames = len(range(0, n_images, 3)) + (0 if (n_images - 1) % 3 == 0 else 1)
    with Image.open(gif) as im:
        assert im.n_frames == frames
    assert f"{frames} frames" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.gif"]  # no temporary left


@pytest.mark.parametrize(
    ("options", "words"),
    [
        (["--out", "x.avi"], "must end in .gif or .mp4"),
        (["--out", "{dir}/a.gif"], "inside the mission folder"),
        (["--out", "x.gif", "--fps", "0"], "--fps must lie in"),
        (["--out", "x.gif", "--every", "0"], "--every must be an integer >= 1"),
    ],
)
def test_replay_command_refuses_bad_options(mission_dir, options, words, capsys, tmp_path):
    options = [o.replace("{dir}", str(mission_dir)) for o in options]
    assert main(["replay", str(mission_dir), *options]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_an_mp4_without_ffmpeg_says_to_write_a_gif(mission_dir, tmp_path, capsys, monkeypatch):
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    assert main(["replay", str(mission_dir), "--out", str(tmp_path / "m.mp4")]) == 2
    assert "needs ffmpeg" in capsys.readouterr().err and not (tmp_path / "m.mp4").exists()


def test_replay_of_a_folder_without_replay(tmp_path, capsys):
    assert main(["replay", str(tmp_path), "--out", str(tmp_path.parent / "x.gif")]) == 2
    assert "holds no replay.npz" in capsys.readouterr().err


def test_figures_of_a_mission_folder_draw_fig2(mission_dir, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["figures", str(mission_dir), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fig2_replan.pdf", "fig2_replan.png"]
    r = read_replay(mission_dir)
    first = r.first_changed()
    assert f"replan {0 if first is None else first} " in capsys.readouterr().out
    assert main(["figures", str(mission_dir), "--out", str(out), "--fig2-replan", "99"]) == 2
    assert "--fig2-replan must be a replan index" in capsys.readouterr().err
    assert main(["figures", str(mission_dir), "--fig1-seed", "3"]) == 2
    assert "mission folder" in capsys.readouterr().err


def test_a_mission_whose_replay_would_pass_the_memory_limit_is_refused(tmp_path, capsys):
    from ipp_opt.commands.mission import REPLAY_BYTES_PER_CELL_PER_IMAGE, check_replay_memory
    from ipp_opt.field import FieldSpec
    from ipp_opt.scenario import MAX_MISSION_BYTES, mission_bytes

    big = Scenario(field=FieldSpec(size_x=650.0, size_y=650.0, cell_size=0.5))
    cells, images = big.field.n_cells, big.budget_s * big.camera.frequency_hz + 1
    assert mission_bytes(cells, images) <= MAX_MISSION_BYTES  # the mission alone fits
    assert mission_bytes(cells, images) + 8 * cells * images > MAX_MISSION_BYTES
    assert REPLAY_BYTES_PER_CELL_PER_IMAGE == 8
    with pytest.raises(ValueError, match="with the mission's replay"):
        check_replay_memory(big)
    check_replay_memory(Scenario())  # the default is far from it
