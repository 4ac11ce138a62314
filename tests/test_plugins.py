"""User parts from the command line: the plugin example of docs/formulations.md runs as
written (mission, formulations show, a sweep on spawned local processes and on Dask);
--plugin takes files and modules, before or after the command name, once each; installed
``ipp_opt.plugins`` entry points are loaded at start; failures are one line."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import formulations
from ipp_opt import formulation_io
from ipp_opt.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "formulations.md").read_text()
SECTION = DOC.split("## Plugins", 1)[1].split("\n## ", 1)[0]
BUDGET_S = "10"  # the docs' commands fly 60 s; the test a few images
TIMEOUT_S = 600


def _cli(args, cwd, env=None):
    """``ipp-opt ARGS`` in a fresh process (its own registry), from ``cwd``."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg", **(env or {})}
    proc = subprocess.run(
        [sys.executable, "-m", "ipp_opt.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


def _docs_commands():
    (console,) = re.findall(r"```console\n(.*?)```", SECTION, flags=re.S)
    lines = console.replace("\\\n", " ").splitlines()
    return [shlex.split(ln[2:]) for ln in lines if ln.startswith("$ ")]


@pytest.mark.parametrize("sweeps", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_the_docs_plugin_example_runs_in_mission_show_and_sweeps(tmp_path, sweeps):
    files = dict(re.findall(r"```(?:python|toml) title=([\w.-]+)\n(.*?)```", SECTION, re.S))
    assert set(files) == {"weed_plugin.py", "weed-squared.toml"}
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    show, mission, study = _docs_commands()
    assert show[:3] == ["ipp-opt", "--plugin", "weed_plugin.py"]

    out = _cli(show[1:], tmp_path).stdout
    assert (
        '[formulation.objective]\nkind = "weed-weighted"\nname = "weed-weighted"\npower = 1.0\n'
        in out
    )
    (tmp_path / "shown.toml").write_text(out)  # the table reads back, with the plugin

    def short(argv):
        return [BUDGET_S if argv[i - 1] == "--budget" else a for i, a in enumerate(argv)][1:]

    _cli(short(mission), tmp_path)
    summary = json.loads((tmp_path / "out" / "weed" / "summary.json").read_text())
    assert summary["formulation"] == "weed-weighted-local" and summary["budget_s"] == 10.0

    # the table show printed reads back, with the plugin
    _cli(["--plugin", "weed_plugin.py", "formulations", "show", "shown.toml"], tmp_path)
    if not sweeps:  # the sweeps (spawned processes, Dask) are the slow tier's
        return
    assert "--jobs" in study  # spawned local processes import the plugin themselves
    _cli(short(study), tmp_path)
    local = tmp_path / "out" / "weed-study"
    settings = json.loads((local / "sweep.json").read_text())
    assert settings["formulations"] == ["weed-weighted-local", "lawnmower", "weed-squared-global"]
    assert "power = 2.0" in settings["formulation_parts"]["weed-squared-global"]["toml"]
    for f in settings["formulations"]:
        for seed in (0, 1):
            rec = json.loads((local / "trials" / f / f"seed-{seed}.json").read_text())
            assert rec["status"] == "ok", rec["error"]
    pytest.importorskip("distributed")
    i = study.index("--jobs")
    on_dask = [*study[:i], "--dask-local", "1", *study[i + 2 :]]
    on_dask[on_dask.index("--out") + 1] = "out/weed-dask"
    _cli(short(on_dask), tmp_path)
    dask = tmp_path / "out" / "weed-dask"
    assert (dask / "summary.csv").read_text() == (local / "summary.csv").read_text()


@pytest.fixture
def isolated():
    """The registries, the loaded plugins and the imported modules as they were."""
    saved = (
        dict(formulations._REGISTRY),
        list(formulations._PRESETS),
        list(formulations._PLUGINS),
        set(formulations._LOADED),
        {g: dict(k) for g, k in formulation_io._KINDS.items()},
        dict(formulation_io._SLOTS),
        set(sys.modules),
    )
    yield
    registry, presets, plugins, loaded, kinds, slots, modules = saved
    formulations._REGISTRY.clear()
    formulations._REGISTRY.update(registry)
    formulations._PRESETS[:] = presets
    formulations._PLUGINS[:] = plugins
    formulations._LOADED.clear()
    formulations._LOADED.update(loaded)
    formulation_io._KINDS.clear()
    formulation_io._KINDS.update(kinds)
    formulation_io._SLOTS.clear()
    formulation_io._SLOTS.update(slots)
    for name in set(sys.modules) - modules:
        del sys.modules[name]


PLUGIN = """
import dataclasses
import formulations
from ipp_opt.planning.planner import Formulation
from ipp_opt.planning.objectives import Information

@dataclasses.dataclass(frozen=True)
class Sharp(Information):
    name: str = "sharp"
    edge: float = 0.5

formulations.register_part("objective", "sharp", Sharp)
formulations.register(
    "NAME", lambda: Formulation(name="NAME", objective=Sharp(), optimiser=None), "a test plugin"
)
"""


def test_a_plugin_file_registers_parts_and_names_once(tmp_path, capsys, isolated):
    path = tmp_path / "my_parts.py"
    path.write_text(PLUGIN.replace("NAME", "plugin-file-greedy"))
    # after the command name too, and twice: loaded once
    argv = ["--plugin", str(path), "formulations", "--plugin", str(path)]
    assert main(argv) == 0
    listed = capsys.readouterr().out
    assert re.search(r"^plugin-file-greedy +a test plugin$", listed, re.M), listed
    assert [p[0] for p in formulations.plugins()] == ["file"]
    assert main(["--plugin", str(path), "formulations", "show", "plugin-file-greedy"]) == 0
    shown = capsys.readouterr().out
    assert '[formulation.objective]\nkind = "sharp"\nname = "sharp"\nedge = 0.5\n' in shown
    assert main(["--plugin", str(path), "formulations", "kinds"]) == 0
    assert re.search(r"^objective +sharp +name, edge$", capsys.readouterr().out, re.M)
    # the shipped record loads again elsewhere (a worker): nothing runs twice here
    (record,) = formulations.plugins()
    assert formulations.load_plugin(record) == record
    assert formulations.plugins() == (record,)


def test_a_plugin_module_by_name(tmp_path, monkeypatch, capsys, isolated):
    (tmp_path / "my_module_parts.py").write_text(PLUGIN.replace("NAME", "plugin-module-greedy"))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["--plugin", "my_module_parts", "formulations"]) == 0
    assert "plugin-module-greedy" in capsys.readouterr().out
    assert formulations.plugins()[-1] == ("module", "my_module_parts")


@pytest.mark.parametrize(
    ("plugin", "message"),
    [
        ("missing.py", "--plugin 'missing.py': no such file"),
        ("BAD", "--plugin 'BAD': RuntimeError: boom"),
        ("no_such_module_here", "--plugin 'no_such_module_here': ModuleNotFoundError: No module"),
        ("CLASH", "ValueError: formulation 'lawnmower' is already registered"),
    ],
)
def test_plugin_failures_are_one_line(plugin, message, tmp_path, monkeypatch, capsys, isolated):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.py").write_text("raise RuntimeError('boom\\nsecond line')\n")
    (tmp_path / "clash.py").write_text(
        "import formulations\nformulations.register('lawnmower', object, 'again')\n"
    )
    plugin = {"BAD": str(tmp_path / "bad.py"), "CLASH": "./clash.py"}.get(plugin, plugin)
    message = message.replace("BAD", str(tmp_path / "bad.py"))
    assert main(["--plugin", plugin, "formulations"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert formulations.plugins() == ()
    assert not [m for m in sys.modules if m.startswith("ipp_opt_plugin_bad")]


def test_installed_entry_points_are_loaded_at_start(tmp_path):
    site = tmp_path / "site"
    info = site / "fakeparts-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakeparts\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[ipp_opt.plugins]\nparts = fakeparts\nhook = fakeparts_hook:setup\n"
    )
    (site / "fakeparts.py").write_text(PLUGIN.replace("NAME", "entry-point-greedy"))
    (site / "fakeparts_hook.py").write_text(
        "import formulations\n\ndef setup():\n    formulations.register('entry-point-hook', "
        "lambda: formulations.get('lawnmower'), 'registered by a hook')\n"
    )
    env = {"PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    out = _cli(["formulations"], tmp_path, env).stdout
    assert "entry-point-greedy" in out and "entry-point-hook" in out
    shown = _cli(["formulations", "show", "entry-point-greedy"], tmp_path, env).stdout
    assert 'kind = "sharp"' in shown
