"""Interrupts and output folders: SIGINT / SIGTERM / SIGHUP exit 130 / 143 / 129 with one
line and no traceback, and a mission's ``--out`` is all-or-nothing (an earlier result
survives an interrupt or a failure byte for byte; no temporary folder or lock file is
left behind), locked against a second run, and cleaned up after a killed run."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ipp_opt.cli import main
from ipp_opt.commands.mission import MARKER, RESULT_FILES, marker_text

EXE = str(Path(sys.executable).with_name("ipp-opt"))
START_TIMEOUT_S = 120.0  # imports and scenario set-up on a loaded 2-core machine
EXIT_TIMEOUT_S = 60.0  # from the signal to the exit (cleanup only)
EARLIER = {
    "summary.json": b'{"formulation": "earlier", "seed": 7}\n',
    "metrics.csv": b"t,entropy_bits\n0,10000\n",
    "mission.png": b"\x89PNG earlier figure",
    MARKER: marker_text().encode(),  # written by ipp-opt mission: --force may replace it
}


def _env():
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def _default_sigint():
    # a shell without job control starts background jobs with SIGINT ignored, and nohup
    # ignores SIGHUP; undo both, so the child sees Ctrl-C and a closing terminal as a
    # terminal would deliver them (the nohup case has a test of its own)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def _staging(parent: Path, name: str) -> list[Path]:
    if not parent.is_dir():  # not created yet
        return []
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


def _start_mission(out: Path, *extra):
    return subprocess.Popen(
        # CMA-ES: several seconds of flight (greedy now flies 300 s in under one)
        [EXE, "mission", "--formulation", "information-global", "--budget", "300",
         "--out", str(out), "--no-progress", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        preexec_fn=_default_sigint,
    )  # fmt: skip


def _wait_for_staging(proc, parent: Path, name: str) -> None:
    """Wait until the mission is running: its staging folder exists (imports, options and
    folder checks are done, the mission is being flown)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while not _staging(parent, name):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "mission did not start"
        time.sleep(0.05)
    time.sleep(0.5)  # well inside the flight (a 300 s mission takes far longer)


@pytest.mark.parametrize(
    "sig, code, word",
    [
        (signal.SIGINT, 130, "SIGINT"),
        (signal.SIGTERM, 143, "SIGTERM"),
        (signal.SIGHUP, 129, "SIGHUP"),
    ],
)
def test_interrupted_mission_keeps_the_earlier_result(tmp_path, sig, code, word):
    out = tmp_path / "run"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    proc = _start_mission(out, "--force")
    _wait_for_staging(proc, tmp_path, "run")
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == code, stderr
    assert (
        stderr.strip()
        == f"ipp-opt mission: {'interrupted' if sig == signal.SIGINT else 'terminated'} ({word})"
    )
    assert "Traceback" not in stderr and stdout == ""
    assert _snapshot(out) == EARLIER  # byte-identical, nothing added
    assert _staging(tmp_path, "run") == []  # the temporary folder and the lock are gone


def test_interrupted_mission_into_a_new_folder_leaves_nothing(tmp_path):
    out = tmp_path / "new" / "run"
    proc = _start_mission(out)
    _wait_for_staging(proc, out.parent, "run")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == 130 and len(stderr.strip().splitlines()) == 1, stderr
    assert not out.exists() and list(out.parent.iterdir()) == []


def test_interrupted_trajectory_keeps_the_earlier_file(tmp_path):
    import numpy as np

    rng = np.random.default_rng(1)
    w = np.column_stack([rng.uniform(0, 50, (1000, 2)), rng.uniform(5, 40, 1000)])
    src = tmp_path / "w.csv"
    np.savetxt(src, w, delimiter=",", header="x,y,z", comments="", fmt="%.4f")
    out = tmp_path / "t.csv"
    out.write_bytes(b"an earlier trajectory\n")
    proc = subprocess.Popen(
        # --allow-infeasible: the random path dips below the ground, and the run must get
        # as far as TOPP-RA (refused at the altitude check, it would end before the signal)
        [EXE, "trajectory", str(src), "--method", "toppra", "--allow-infeasible", "--out",
         str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        preexec_fn=_default_sigint,
    )
    time.sleep(3.0)  # past the imports; TOPP-RA on 1,000 waypoints takes longer than this
    if proc.poll() is not None:
        pytest.skip("the trajectory finished before it could be interrupted")
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == 143, stderr
    assert stderr.strip() == "ipp-opt trajectory: terminated (SIGTERM)"
    assert out.read_bytes() == b"an earlier trajectory\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "w.csv"]


def _fly(out: Path, *extra) -> int:
    return main(
        ["mission", "--formulation", "information-none", "--budget", "20", "--rate", "5",
         "--no-progress", "--no-reference", "--out", str(out), *extra]
    )  # fmt: skip


def test_full_disk_names_the_file_and_keeps_the_earlier_result(tmp_path, capsys, monkeypatch):
    import ipp_opt._files as files

    out = tmp_path / "run"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    real = files.os.replace

    def replace(src, dst):  # the disk fills up when the figure is written
        if Path(dst).name == "mission.png":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(files.os, "replace", replace)
    assert _fly(out, "--force") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "No space left on device" in err
    assert str(out / "mission.png") in err  # the file the user asked for, not a temp name
    assert _snapshot(out) == EARLIER
    assert _staging(tmp_path, "run") == []


def test_force_replaces_an_earlier_result_whole(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    for name, data in EARLIER.items():
        (out / name).write_bytes(data)
    assert _fly(out) == 2  # without --force: refused, untouched
    assert "--force" in capsys.readouterr().err and _snapshot(out) == EARLIER
    assert _fly(out, "--force") == 0
    capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == sorted((*RESULT_FILES, MARKER))
    assert json.loads((out / "summary.json").read_text())["formulation"] == "information-none"
    assert _staging(tmp_path, "run") == []


def test_a_signal_python_wrapped_in_another_error_still_exits_as_a_signal():
    """Ctrl-C while a class is being built (an import) reaches the CLI as a RuntimeError
    from ``__set_name__``; it is an interruption, not an internal error."""
    from ipp_opt._signals import Terminated
    from ipp_opt.cli import _signal_inside

    class Wrapper:
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt

    with pytest.raises(RuntimeError) as info:
        type("Built", (), {"x": Wrapper()})
    assert isinstance(_signal_inside(info.value), KeyboardInterrupt)
    try:
        raise ValueError("outer") from Terminated()
    except ValueError as exc:
        assert isinstance(_signal_inside(exc), Terminated)
    assert _signal_inside(RuntimeError("a bug")) is None


def test_a_second_run_on_the_same_folder_is_refused_while_the_first_flies(tmp_path, capsys):
    out = tmp_path / "run"
    proc = _start_mission(out)
    try:
        _wait_for_staging(proc, tmp_path, "run")
        t0 = time.monotonic()
        assert _fly(out) == 2  # the same folder: refused at once, before flying
        err = capsys.readouterr().err.strip()
        assert time.monotonic() - t0 < 5.0
        assert len(err.splitlines()) == 1 and "in use by another ipp-opt run" in err, err
        os.symlink(out, tmp_path / "alias")  # another name for the same folder: the same lock
        assert _fly(tmp_path / "alias") == 2 and "in use" in capsys.readouterr().err
        os.unlink(tmp_path / "alias")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert proc.returncode == 143
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no lock file left


def test_sighup_is_ignored_under_nohup(tmp_path):
    def ignore_hup():
        _default_sigint()
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # what nohup does

    out = tmp_path / "run"
    proc = subprocess.Popen(
        [EXE, "mission", "--formulation", "information-global", "--budget", "300",
         "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
        preexec_fn=ignore_hup,
    )  # fmt: skip
    _wait_for_staging(proc, tmp_path, "run")
    proc.send_signal(signal.SIGHUP)
    time.sleep(1.0)
    still_running = proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    assert still_running, stderr
    assert proc.returncode == 143 and _staging(tmp_path, "run") == []


def test_after_kill_9_the_next_run_cleans_up_and_succeeds(tmp_path, capsys):
    out = tmp_path / "run"
    proc = _start_mission(out)
    _wait_for_staging(proc, tmp_path, "run")
    proc.kill()  # SIGKILL: no cleanup at all
    proc.communicate(timeout=EXIT_TIMEOUT_S)
    left = _staging(tmp_path, "run")
    assert proc.returncode == -signal.SIGKILL
    assert sorted(p.name.rsplit(".", 1)[-1] for p in left) == ["lock", "tmp"]
    assert _fly(out) == 0, capsys.readouterr().err  # the dead run's lock is not held
    assert sorted(os.listdir(out)) == sorted((*RESULT_FILES, MARKER))
    assert _staging(tmp_path, "run") == []  # its temporary folder removed, no lock file


SIGNAL_LINES = [
    (signal.SIGTERM, 143, "ipp-opt mission: terminated (SIGTERM)"),
    (signal.SIGINT, 130, "ipp-opt mission: interrupted (SIGINT)"),
]


@pytest.fixture
def deliverable_sigint():
    """SIGINT as an interactive Python process has it, for the tests that signal their own
    process: a shell without job control (a CI runner, a background job) starts the tests
    with SIGINT ignored, and the CLI rightly leaves an ignored SIGINT alone."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@pytest.mark.usefixtures("deliverable_sigint")
@pytest.mark.parametrize("sig, code, line", SIGNAL_LINES)
def test_a_signal_a_library_swallows_still_ends_the_mission(
    tmp_path, capsys, monkeypatch, sig, code, line
):
    """A signal's exception raised where a library catches it (an extension's import, say):
    the mission loop's next checkpoint ends the run as that signal, and --out is as it was."""
    import os

    from ipp_opt.planning.planner import Formulation

    real = Formulation.plan
    calls = []

    def plan(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            try:
                os.kill(os.getpid(), sig)
                time.sleep(1.0)  # the handler runs here and raises
            except BaseException:  # noqa: BLE001 - the swallowing library
                pass
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Formulation, "plan", plan)
    out = tmp_path / "run"
    assert _fly(out) == code
    assert capsys.readouterr().err.strip() == line
    assert len(calls) == 1  # ended after the first flown piece, not at the end
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.usefixtures("deliverable_sigint")
@pytest.mark.parametrize("sig, code, line", SIGNAL_LINES)
def test_a_signal_that_surfaces_as_another_error_still_exits_as_the_signal(
    tmp_path, capsys, monkeypatch, sig, code, line
):
    """Ctrl-C (or SIGTERM) inside a pybind11 extension's import leaves it half-registered,
    and the library's retry raises ``ImportError: generic_type: type ... is already
    registered!`` with no trace of the signal: the run still ends as the signal it
    received, not as an internal error."""
    import os

    from ipp_opt.planning.planner import Formulation

    def plan(self, *args, **kwargs):
        try:
            os.kill(os.getpid(), sig)
            time.sleep(1.0)  # the handler runs here and raises
        except BaseException:  # noqa: BLE001 - the import that swallows it
            pass
        raise ImportError('generic_type: type "ObjSense" is already registered!')

    monkeypatch.setattr(Formulation, "plan", plan)
    out = tmp_path / "run"
    assert _fly(out) == code
    assert capsys.readouterr().err.strip() == line
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupted_sweep_ends_its_running_trials_at_once(tmp_path, sig, code):
    # missions far longer than EXIT_TIMEOUT_S: leaving the process pool's with-block used
    # to wait for every trial already handed to a worker, minutes after the signal
    out = tmp_path / "study"
    proc = subprocess.Popen(
        [EXE, "sweep", "--formulations", "information-global", "--seeds", "0-3",
         "--jobs", "2", "--budget", "20000", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        preexec_fn=_default_sigint,
        start_new_session=True,  # the sweep and its workers: one process group
    )  # fmt: skip
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (out / "sweep.json").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "sweep did not start"
            time.sleep(0.05)
        time.sleep(3.0)  # the workers have started their first, long missions
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == code, stderr
    word = signal.Signals(sig).name
    assert (
        stderr.strip().splitlines()[-1]
        == f"ipp-opt sweep: {'interrupted' if code == 130 else 'terminated'} ({word})"
    ), stderr
    assert "Traceback" not in stderr
    deadline = time.monotonic() + EXIT_TIMEOUT_S
    while True:  # no worker outlives the sweep
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, "a sweep worker is still running"
        time.sleep(0.1)
    assert not list((out / "trials").rglob("*.json"))  # nothing finished, nothing written
