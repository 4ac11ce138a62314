"""Hostile output paths, folders and numbers (issue #18): the table of refusals, run
through ``tests/hostile.py`` (exit status, one-line message naming the option and the
value, every file as it was), and the cases a table row cannot express (devices, FIFOs,
symbolic links followed, folders that change during a flight, stale temporary files).

Processes and signals (a second run on the same folder, SIGHUP, kill -9) are in
``tests/test_interrupts.py``.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import stat
import threading
from pathlib import Path

import pytest
from hostile import FILES, Case, M, T, run_case

from ipp_opt.cli import build_parser, main
from ipp_opt.commands.mission import MARKER, RESULT_FILES, clean_stale, discard, marker_text

MARKED = marker_text().encode()
MORE_FILES: dict[str, bytes] = {
    # minimum snap overshoots between these waypoints: z from -5.29 m, up to 16.29 m
    "dip.csv": b"x,y,z\n0,0,10\n1,0,1\n20,0,1\n",
    "rise.csv": b"x,y,z\n0,0,1\n1,0,10\n20,0,10\n",
    "marked-extra/" + MARKER: MARKED,
    "marked-extra/summary.json": b"{}\n",
    "marked-extra/notes.txt": b"the user's notes\n",
    "marked-sub/" + MARKER: MARKED,
    "marked-sub/summary.json": b"{}\n",
    "marked-sub/mission.png/data.bin": b"\x00\x01",  # a folder where a file belongs
    "fake-marker/" + MARKER: b"{}\n",
    "fake-marker/summary.json": b"{}\n",
    "junk-marker/" + MARKER: b"\xff\xfe not json",
    "junk-marker/summary.json": b"{}\n",
}
TABLE_FILES = {**FILES, **MORE_FILES}
DIP_Z, RISE_Z = "-5.28948", "16.2895"  # the extremes of dip.csv and rise.csv, as printed


def _device(tmp: Path, name: str, kind: int, major: int, minor: int, fallback: str | None):
    """A device node ``name`` in ``tmp`` (as root), else the path ``fallback``."""
    try:
        os.mknod(tmp / name, kind | 0o666, os.makedev(major, minor))
        return str(tmp / name)
    except (PermissionError, OSError):
        if fallback is None:
            pytest.skip("cannot create a device node here")
        return fallback


def _symlink(name, target):
    return lambda tmp, stack: os.symlink(target, tmp / name)


def _fifo(name):
    return lambda tmp, stack: os.mkfifo(tmp / name)


def _socket(name):
    def setup(tmp, stack):
        s = stack.enter_context(socket.socket(socket.AF_UNIX))
        s.bind(str(tmp / name))

    return setup


def _block_device(tmp, stack):
    # a block node of a device number no disk has: even a bug could not reach a disk
    _device(tmp, "disk", stat.S_IFBLK, 7, 250, None)


def _dev_full(tmp, stack):
    os.symlink(_device(tmp, "full-node", stat.S_IFCHR, 1, 7, "/dev/full"), tmp / "full")


def _lock_held(name):
    def setup(tmp, stack):
        from ipp_opt._files import exclusive_lock

        stack.enter_context(exclusive_lock(tmp / f".{name}.lock", "another run"))

    return setup


CASES = [
    # --- trajectory --out: special files, links (refused before any work)
    Case(
        "t-out-block-device",
        T("wps.csv", "--out", "disk"),
        words=("--out", "disk", "block device"),
        fast=True,
        extra={"setup": _block_device},
    ),
    Case(
        "t-out-socket",
        T("wps.csv", "--out", "sock"),
        words=("--out", "sock", "socket"),
        fast=True,
        extra={"setup": _socket("sock")},
    ),
    Case(
        "t-out-link-loop",
        T("wps.csv", "--out", "loop.csv"),
        words=("--out", "loop.csv", "symbolic links"),
        fast=True,
        extra={"setup": _symlink("loop.csv", "loop.csv")},
    ),
    Case(
        "t-out-link-to-folder",
        T("wps.csv", "--out", "dirlink"),
        words=("--out", "dirlink", "directory"),
        fast=True,
        extra={"setup": _symlink("dirlink", "earlier")},
    ),
    Case(
        "t-out-link-to-input",
        T("wps.csv", "--out", "wlink.csv"),
        words=("--out", "wlink.csv", "input"),
        fast=True,
        extra={"setup": _symlink("wlink.csv", "wps.csv")},
    ),
    Case(
        "t-out-fifo-no-reader",
        T("wps.csv", "--out", "pipe"),
        words=("--out", "pipe", "FIFO", "no reader"),
        extra={"setup": _fifo("pipe")},
    ),
    Case(
        "t-out-dev-full",  # written through the device (replaced, it would "succeed")
        T("wps.csv", "--out", "full"),
        words=("full", "No space left"),
        extra={"setup": _dev_full},
    ),
    Case(
        "t-out-dangling-link-no-folder",
        T("wps.csv", "--out", "dangle.csv"),
        words=("dangle.csv", "No such file"),
        extra={"setup": _symlink("dangle.csv", "no/such/dir/x.csv")},
    ),
    # --- trajectory: leaving the altitude range between waypoints (nothing written)
    Case(
        "t-dips-below-min-altitude",
        T("dip.csv", "--out", "new.csv"),
        words=("--min-altitude", DIP_Z, "--allow-infeasible"),
    ),
    Case(
        "t-rises-above-max-altitude",
        T("rise.csv", "--max-altitude", "12", "--out", "new.csv"),
        words=("--max-altitude", RISE_Z, "12", "--allow-infeasible"),
    ),
    Case(
        "t-dips-keeps-the-earlier-file",
        T("dip.csv", "--min-altitude", "0.5", "--out", "out.csv"),
        words=("--min-altitude", "0.5", DIP_Z),
    ),
    # --- numbers that start with "-" are values; real options stay options
    Case(
        "t-min-altitude-negative-exponent",
        T("wps.csv", "--min-altitude", "-1e3", "--out", "new.csv"),
        words=("--min-altitude", "'-1e3'"),
        fast=True,
    ),
    Case(
        "t-vmax-negative-list",
        T("wps.csv", "--vmax", "-3,4", "--out", "new.csv"),
        words=("--vmax", "'-3,4'", "number"),
        fast=True,
    ),
    Case(
        "t-dash-word-is-no-value",
        T("wps.csv", "--vmax", "-fast", "--out", "new.csv"),
        words=("--vmax", "expected one argument"),
    ),
    Case(
        "t-option-is-never-a-value",
        T("wps.csv", "--out", "--vmax", "3"),
        words=("--out", "expected one argument"),
    ),
    Case("t-unknown-option", T("wps.csv", "--oops", "-5", "--out", "new.csv"), words=("--oops",)),
    Case(
        "m-budget-negative-exponent",
        M("--budget", "-1e3", "--out", "run"),
        words=("--budget", "-1000"),
        fast=True,
    ),
    Case(
        "x-origin-negative-latitude-out-of-range",
        ["export", "earlier", "--origin", "-95.5,151.2", "--out", "x.plan"],
        words=("--origin", "-95.5,151.2"),
    ),
    Case(
        "x-origin-is-not-swallowing-an-option",
        ["export", "earlier", "--origin", "--heading", "-90", "--out", "x.plan"],
        words=("--origin", "expected one argument"),
    ),
    # --- mission --out: --force needs the marker, links followed, locks
    Case(
        "m-force-no-marker",
        M("--budget", "5", "--out", "earlier", "--force"),
        words=("--out", "earlier", MARKER, "--force", "by hand"),
    ),
    Case(
        "m-force-marker-and-a-user-file",
        M("--budget", "5", "--out", "marked-extra", "--force"),
        words=("--out", "marked-extra", "notes.txt", "did not write"),
    ),
    Case(
        "m-force-marker-and-a-subfolder",
        M("--budget", "5", "--out", "marked-sub", "--force"),
        words=("--out", "marked-sub", "mission.png", "not a plain file"),
    ),
    Case(
        "m-force-marker-not-ours",
        M("--budget", "5", "--out", "fake-marker", "--force"),
        words=("--out", "fake-marker", MARKER),
    ),
    Case(
        "m-force-marker-not-json",
        M("--budget", "5", "--out", "junk-marker", "--force"),
        words=("--out", "junk-marker", MARKER),
    ),
    Case(
        "m-out-link-to-a-file",
        M("--budget", "5", "--out", "mlink"),
        words=("--out", "mlink", "not a folder"),
        extra={"setup": _symlink("mlink", "out.csv")},
    ),
    Case(
        "m-out-link-to-a-result-without-force",
        M("--budget", "5", "--out", "elink"),
        words=("--out", "elink", "not empty", "--force"),
        extra={"setup": _symlink("elink", "earlier")},
    ),
    Case(
        "m-out-link-loop",
        M("--budget", "5", "--out", "mloop"),
        words=("--out", "mloop", "symbolic links"),
        extra={"setup": _symlink("mloop", "mloop")},
    ),
    Case(
        "m-out-fifo",
        M("--budget", "5", "--out", "mpipe"),
        words=("--out", "mpipe", "not a folder"),
        extra={"setup": _fifo("mpipe")},
    ),
    Case(
        "m-out-current-folder",
        M("--budget", "5", "--out", ".", "--force"),
        words=("--out", "'.'", "current folder"),
    ),
    Case(
        "m-out-locked-by-another-run",
        M("--budget", "5", "--out", "run"),
        words=("--out", "'run'", "in use by another ipp-opt run"),
        extra={"setup": _lock_held("run")},
    ),
]


def test_the_table_is_large_enough():
    assert len(CASES) >= 15 and len({c.id for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_output(case, tmp_path, capsys, monkeypatch):
    with contextlib.ExitStack() as stack:
        if "setup" in case.extra:
            case.extra["setup"](tmp_path, stack)
        run_case(case, tmp_path, capsys, monkeypatch, files=TABLE_FILES)


# ------------------------------------------------------------ trajectory --out, written


WPS = FILES["wps.csv"]


def _trajectory(tmp: Path, out, *extra) -> int:
    (tmp / "wps.csv").write_bytes(WPS)
    return main(["trajectory", str(tmp / "wps.csv"), "--rate", "5", *extra, "--out", str(out)])


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_character_device_is_written_through_not_replaced(tmp_path, capsys):
    node = Path(_device(tmp_path, "null", stat.S_IFCHR, 1, 3, "/dev/null"))
    assert _trajectory(tmp_path, node) == 0
    assert json.loads(capsys.readouterr().out)["n_waypoints"] == 4
    assert stat.S_ISCHR(os.lstat(node).st_mode)  # still the device
    assert _hidden(node.parent) == [] or node.parent == Path("/dev")


def test_a_fifo_with_a_reader_receives_the_whole_file(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []

    def read():
        with open(fifo, "rb") as fh:
            got.append(fh.read())

    reader = threading.Thread(target=read)
    reader.start()
    try:
        code = _trajectory(tmp_path, fifo)
    finally:
        if not got:  # unblock the reader if the run failed before opening the FIFO
            with contextlib.suppress(OSError):
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(10)
    assert code == 0, capsys.readouterr().err
    text = got[0].decode()
    assert text.startswith("t,x,y,z,") and text.endswith("\n")
    duration = json.loads(capsys.readouterr().out)["duration_s"]
    assert float(text.splitlines()[-1].split(",")[0]) == pytest.approx(duration)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and _hidden(tmp_path) == []


def test_dev_stdout_writes_the_file_before_the_summary(tmp_path, capfd):
    assert _trajectory(tmp_path, "/dev/stdout") == 0
    lines = capfd.readouterr().out.splitlines()
    assert lines[0].startswith("t,x,y,z,") and json.loads(lines[-1])["n_waypoints"] == 4
    assert len(lines) > 10


def test_a_symlink_chain_is_followed_and_its_target_replaced(tmp_path, capsys):
    real = tmp_path / "data" / "t.csv"
    real.parent.mkdir()
    real.write_bytes(b"an earlier trajectory\n")
    (tmp_path / "links").mkdir()
    os.symlink("../data/t.csv", tmp_path / "links" / "first")  # relative to its folder
    os.symlink(tmp_path / "links" / "first", tmp_path / "second")
    assert _trajectory(tmp_path, tmp_path / "second") == 0
    assert real.read_text().startswith("t,x,y,z,")  # the target got the new file
    assert os.readlink(tmp_path / "second") == str(tmp_path / "links" / "first")
    assert os.readlink(tmp_path / "links" / "first") == "../data/t.csv"
    assert sorted(p.name for p in real.parent.iterdir()) == ["t.csv"]  # no temp left


def test_a_dangling_symlink_creates_its_target(tmp_path, capsys):
    os.symlink("made.csv", tmp_path / "link.csv")
    assert _trajectory(tmp_path, tmp_path / "link.csv") == 0
    assert (tmp_path / "link.csv").is_symlink()
    assert (tmp_path / "made.csv").read_text().startswith("t,x,y,z,")


def test_allow_infeasible_writes_and_warns(tmp_path, capsys):
    (tmp_path / "dip.csv").write_bytes(MORE_FILES["dip.csv"])
    out = tmp_path / "t.csv"
    argv = ["trajectory", str(tmp_path / "dip.csv"), "--out", str(out), "--allow-infeasible"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["min_z"] == pytest.approx(float(DIP_Z), abs=1e-4)
    warning = cap.err.strip()
    assert len(warning.splitlines()) == 1 and warning.startswith("ipp-opt trajectory: warning:")
    assert "--min-altitude" in warning and DIP_Z in warning and out.is_file()


def test_the_ceiling_itself_is_not_an_excursion(tmp_path, capsys):
    # a waypoint at exactly --max-altitude: the polynomial's maximum is 10 m + rounding
    (tmp_path / "w.csv").write_text("x,y,z\n0,0,1\n20,0,1\n21,0,10\n")
    argv = ["trajectory", str(tmp_path / "w.csv"), "--min-altitude", "0", "--max-altitude"]
    out = ["--out", str(tmp_path / "t.csv")]
    assert main([*argv, "10", *out, "--allow-infeasible"]) == 0
    cap = capsys.readouterr()
    assert "--max-altitude" not in cap.err  # only the dip below the ground is reported


def test_stale_temporary_files_of_dead_writers_are_removed(tmp_path, capsys):
    dead = tmp_path / ".t.csv.999999999.deadbeef.tmp"  # above any pid_max: never alive
    alive = tmp_path / ".t.csv.1.deadbeef.tmp"  # pid 1 is always alive
    other = tmp_path / ".other.csv.999999999.deadbeef.tmp"  # another target's
    for p in (dead, alive, other):
        p.write_bytes(b"partial")
    assert _trajectory(tmp_path, tmp_path / "t.csv") == 0
    assert not dead.exists() and alive.exists() and other.exists()


def test_atomic_writes_through_the_api_follow_links_and_devices(tmp_path):
    from ipp_opt._files import atomic_write_text

    node = Path(_device(tmp_path, "null", stat.S_IFCHR, 1, 3, "/dev/null"))
    atomic_write_text(node, "into the device\n")
    assert stat.S_ISCHR(os.lstat(node).st_mode)
    (tmp_path / "real.md").write_text("old\n")
    os.symlink("real.md", tmp_path / "table.md")
    atomic_write_text(tmp_path / "table.md", "new\n")
    assert (tmp_path / "table.md").is_symlink() and (tmp_path / "real.md").read_text() == "new\n"
    with pytest.raises(ValueError, match="no reader"):
        os.mkfifo(tmp_path / "fifo")
        atomic_write_text(tmp_path / "fifo", "x")


# ------------------------------------------------------------------ mission --out


def _fly(out, *extra) -> int:
    return main(
        ["mission", "--formulation", "information-none", "--budget", "5", "--rate", "2",
         "--no-progress", "--no-reference", "--out", str(out), *extra]
    )  # fmt: skip


def _adding_during_flight(monkeypatch, action):
    """Patch the mission so that ``action()`` runs right after the flight."""
    import ipp_opt.planning.mission as planning

    real = planning.run_mission

    def run_mission(*args, **kwargs):
        result = real(*args, **kwargs)
        action()
        return result

    monkeypatch.setattr(planning, "run_mission", run_mission)


def _kept(tmp: Path, name: str) -> list[Path]:
    return [p for p in tmp.iterdir() if p.name.startswith(f"{name}.result-")]


def test_a_file_that_appears_during_the_flight_is_kept_and_so_is_the_result(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "run"
    notes = out / "notes.txt"

    def add():
        out.mkdir()
        notes.write_text("written while the mission flew\n")

    _adding_during_flight(monkeypatch, add)
    assert _fly(out) == 2
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert cap.out == "" and len(err.splitlines()) == 1
    assert "changed during the flight" in err and "notes.txt" in err
    assert sorted(os.listdir(out)) == ["notes.txt"]
    assert notes.read_text() == "written while the mission flew\n"
    (kept,) = _kept(tmp_path, "run")
    assert str(kept) in err
    assert sorted(os.listdir(kept)) == sorted((*RESULT_FILES, MARKER))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", kept.name]  # no lock, no temp


def test_force_refuses_at_the_end_if_the_marker_went_during_the_flight(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "run"
    assert _fly(out) == 0
    capsys.readouterr()
    _adding_during_flight(monkeypatch, lambda: (out / MARKER).unlink())
    assert _fly(out, "--force") == 2
    err = capsys.readouterr().err
    assert "changed during the flight" in err and MARKER in err
    assert sorted(os.listdir(out)) == sorted(RESULT_FILES)  # untouched
    assert len(_kept(tmp_path, "run")) == 1


def test_force_replaces_a_marked_result_through_a_symlink(tmp_path, capsys):
    real = tmp_path / "results" / "run"
    real.parent.mkdir()
    link = tmp_path / "latest"
    os.symlink(real, link)  # dangling: the first run creates the folder
    assert _fly(link) == 0
    assert link.is_symlink() and (real / MARKER).is_file()
    first = (real / "summary.json").read_bytes()
    assert _fly(link, "--force", "--seed", "3") == 0
    capsys.readouterr()
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert (real / "summary.json").read_bytes() != first
    assert sorted(os.listdir(real.parent)) == ["run"]  # no lock, no temp, no .old


def test_a_symlink_to_an_empty_folder_is_followed(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    os.symlink("empty", tmp_path / "link")
    assert _fly(tmp_path / "link") == 0
    assert "wrote " + str(tmp_path / "link") in capsys.readouterr().out
    assert (tmp_path / "link").is_symlink()
    assert sorted(os.listdir(tmp_path / "empty")) == sorted((*RESULT_FILES, MARKER))


def test_a_replaced_result_keeps_what_it_did_not_write(tmp_path, caplog):
    out = tmp_path / "run"
    old = tmp_path / ".run.999999999.deadbeef.old"
    old.mkdir()
    (old / MARKER).write_bytes(MARKED)
    for name in RESULT_FILES:
        (old / name).write_bytes(b"old")
    (old / "notes.txt").write_text("appeared in the swap\n")
    out.mkdir()
    discard(old, out)
    (kept,) = [p for p in tmp_path.iterdir() if p.name.startswith("run.kept-")]
    assert sorted(os.listdir(kept)) == ["notes.txt"] and "kept" in caplog.text


def test_stale_folders_of_killed_runs_are_cleaned_and_an_earlier_result_put_back(tmp_path):
    out = tmp_path / "run"
    dead_tmp = tmp_path / ".run.999999999.0badf00d.tmp"
    live_tmp = tmp_path / ".run.1.0badf00d.tmp"
    moved = tmp_path / ".run.999999999.0badf00d.old"
    for p in (dead_tmp, live_tmp, moved):
        p.mkdir()
    (dead_tmp / "trajectory.csv").write_bytes(b"partial")
    (moved / MARKER).write_bytes(MARKED)
    (moved / "summary.json").write_bytes(b'{"earlier": true}\n')
    clean_stale(out)  # killed between moving the earlier result aside and the new one in
    assert not dead_tmp.exists() and live_tmp.is_dir() and not moved.exists()
    assert (out / "summary.json").read_bytes() == b'{"earlier": true}\n'
    moved.mkdir()  # killed after the new result took its place: the old one is discarded
    (moved / MARKER).write_bytes(MARKED)
    (moved / "summary.json").write_bytes(b"{}\n")
    clean_stale(out)
    assert not moved.exists() and (out / "summary.json").read_bytes() == b'{"earlier": true}\n'


# ----------------------------------------------------- numbers that start with "-"


@pytest.mark.parametrize(
    "argv, attr, value",
    [
        (["export", "m", "--origin", "-33.87,151.21,40", "--out", "x"], "origin",
         "-33.87,151.21,40"),
        (["export", "m", "--origin", "47,8", "--heading", "-90", "--out", "x"], "heading", "-90"),
        (["export", "m", "--origin", "47,8", "--yaw", "-1.5e1", "--out", "x"], "yaw", "-1.5e1"),
        (["export", "m", "--origin", "-.5,-8", "--out", "x"], "origin", "-.5,-8"),
        (["mission", "--budget", "-1e3"], "budget", -1000.0),
        (["mission", "--budget", "-inf"], "budget", float("-inf")),
        (["compare", "d", "--baseline", "b", "--times", "-5,10"], "times", "-5,10"),
        (["compare", "d", "--baseline", "b", "--never-worse-from", "-2.5"], "never_worse_from",
         -2.5),
        (["trajectory", "w.csv", "--min-altitude", "-1E-3", "--out", "x"], "min_altitude",
         "-1E-3"),
    ],
)  # fmt: skip
def test_negative_numbers_are_values_in_every_subcommand(argv, attr, value):
    assert getattr(build_parser().parse_args(argv), attr) == value


def test_options_stay_options_next_to_negative_numbers(capsys):
    args = build_parser().parse_args(["mission", "--budget", "-5", "--force", "-v"])
    assert args.budget == -5.0 and args.force and args.verbose_after == 1
    for argv in (
        ["mission", "--oops"],
        ["mission", "--budget", "--force"],
        ["export", "m", "--origin", "-v", "--out", "x"],
    ):
        with pytest.raises(SystemExit) as info:
            build_parser().parse_args(argv)
        assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--oops" in err and "argument --budget: expected one argument" in err
    assert "argument --origin: expected one argument" in err
