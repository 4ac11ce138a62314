"""``ipp-opt mission``: fly one mission (the default scenario, or ``--scenario FILE``)
and write its results.

The output folder is all-or-nothing, and nothing a user put in it is ever deleted:

* the files are written into a temporary sibling (``.NAME.<pid>.<hex>.tmp``) that is
  renamed to ``--out`` only once all of them are complete, the marker file
  :data:`MARKER` (listing them) last;
* ``--out`` is locked for the whole run (the file ``.NAME.lock`` beside it, removed at
  the end), so a second run on the same folder is refused at once;
* an existing non-empty ``--out`` is refused unless ``--force`` is given, and ``--force``
  replaces only a folder this command wrote: it holds the marker, and only plain files
  the marker lists (an older result without a marker is refused);
* just before the rename ``--out`` is checked again: if it changed during the flight
  (a file appeared in it, its marker went), it is left as it is, the finished result is
  kept beside it under a visible name (``NAME.result-<pid>``) and the error says where;
* a symbolic link at ``--out`` is followed: its target is written, the link stays;
* what killed runs left beside ``--out`` (their pid is dead) is cleaned up by the next
  run: temporary folders are removed, an earlier result moved aside (``.old``) is put
  back if no new result took its place.

A failure or an interrupt removes the temporary folder and leaves ``--out`` as it was.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import math
import os
import secrets
import shutil
import signal
import stat
import sys
from dataclasses import replace
from pathlib import Path

from ipp_opt._files import (
    atomic_write_text,
    exclusive_lock,
    follow_symlinks,
    stale_siblings,
    temporary_sibling,
)

RESULT_FILES = (
    "trajectory.csv",
    "trajectory.npz",
    "metrics.csv",
    "summary.json",
    "mission.png",
    "replay.npz",  # every replan's map, lattice, plans and flown piece (ipp-opt replay)
)
RATE_RANGE = (1e-3, 1e3)  # Hz: trajectory.csv sampling; the row cap bounds rate x budget
BAR_FORMAT = "{l_bar}{bar}| {n:.0f}/{total:.0f} s mission time [{elapsed}<{remaining}]"
REPLAY_BYTES_PER_CELL_PER_IMAGE = 8  # the replay's maps and images, float32, at most
MAX_SEED = 2**63 - 1  # seeds are SeedSequence entropy; a 64-bit bound keeps them portable
MARKER = ".ipp-opt-mission"  # in every result folder: JSON listing the files written
MARKER_WRITER = "ipp-opt mission"  # its "written_by"
MAX_MARKER_BYTES = 65_536  # a larger "marker" is not one of ours

log = logging.getLogger(__name__)


def register(subparsers):
    p = subparsers.add_parser(
        "mission",
        help="run one mission of the default scenario",
        description="Run one mission of the default scenario (seed paper: 50 x 50 m field, "
        "120 weeds, start at the centre at 45 m, 300 s budget) and write trajectory.csv, "
        "trajectory.npz, metrics.csv, summary.json, mission.png and replay.npz (every "
        "replan's map and plans, for `ipp-opt replay`) under --out, all or nothing (see "
        "docs/cli.md).",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument(
        "--formulation",
        default=None,
        help="named formulation (see `ipp-opt formulations`; default: the recommended "
        "information-paced-nlp, docs/suite.md)",
    )
    which.add_argument(
        "--formulation-file",
        metavar="FILE.toml",
        help="the formulation in FILE's [formulation] table (a file of its own or a scenario "
        "file; see docs/formulations.md), instead of --formulation",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="random seed, an integer from 0 to 2^63 - 1 (default %(default)s)",
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE.toml|NAME",
        help="scenario file (keys: the Scenario fields, see `ipp-opt scenario --default`) or "
        "a suite scenario's NAME (`ipp-opt scenario --list`); default: the seed paper's "
        "scenario",
    )
    p.add_argument(
        "--budget",
        type=float,
        default=None,
        help="flight-time budget in seconds, > 0, overriding the scenario's (default: the "
        "scenario's, 300 s for the default); budget x camera rate (0.2 Hz) is at most "
        "20,000 images and budget x --rate at most 2,000,000 rows",
    )
    p.add_argument(
        "--out",
        default="out/mission",
        help="output folder, new or empty unless --force; a symbolic link is followed; "
        "locked while the mission runs (default %(default)s)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an earlier result of this command at --out (a folder holding its "
        f"{MARKER} marker and only the files that lists)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=50.0,
        help=f"trajectory.csv sampling rate in Hz, {RATE_RANGE[0]:g} to {RATE_RANGE[1]:g} "
        "(default %(default)s)",
    )
    p.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the lawnmower reference run drawn in the figure",
    )
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="progress bar on stderr (default: if stderr is a terminal; "
                     "never with --quiet)")  # fmt: skip
    bar.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    p.set_defaults(func=run)


def check_options(args) -> None:
    """Seed, budget and rate, and the rows they imply (before anything runs)."""

    if not 0 <= args.seed <= MAX_SEED:
        raise ValueError(f"--seed must lie in [0, 2^63 - 1], got {args.seed}")
    if args.budget is not None and (not math.isfinite(args.budget) or args.budget <= 0):
        raise ValueError(f"--budget must be a positive number of seconds, got {args.budget:g}")
    lo, hi = RATE_RANGE
    if not lo <= args.rate <= hi:
        raise ValueError(f"--rate must lie in [{lo:g}, {hi:g}] Hz, got {args.rate:g}")
    if args.budget is not None:  # the scenario's own budget is checked once it is read
        check_rows(args.budget, args.rate)


def check_rows(budget_s: float, rate_hz: float, budget_name: str = "--budget") -> None:
    """Refuse a trajectory.csv of more than the row limit (budget x rate);
    ``budget_name`` says where the budget came from."""
    from ipp_opt.trajectory.io import MAX_TRAJECTORY_ROWS, trajectory_rows

    rows = trajectory_rows(budget_s, rate_hz)
    if rows > MAX_TRAJECTORY_ROWS:
        raise ValueError(
            f"--rate {rate_hz:g} Hz x {budget_name} {budget_s:g} s = {rows:.3g} trajectory rows, "
            f"more than the limit {MAX_TRAJECTORY_ROWS:,}; lower --rate"
        )


def build_scenario(args):
    """The mission's :class:`~ipp_opt.scenario.Scenario`: ``--scenario`` (or the
    default) with ``--budget`` if given."""
    from ipp_opt.scenario import Scenario

    scenario = read_scenario(args.scenario) if args.scenario else Scenario()
    if args.budget is not None:
        try:
            scenario = replace(scenario, budget_s=args.budget)
        except ValueError as exc:
            raise ValueError(f"--budget {args.budget:g}: {exc}") from None
    check_rows(scenario.budget_s, args.rate, "--budget" if args.budget else "budget_s")
    check_replay_memory(scenario)
    return scenario


def check_replay_memory(scenario) -> None:
    """Refuse a mission whose replay (kept in memory until replay.npz is written: 4 bytes
    per map cell per replan and per seen cell per image, at most
    :data:`REPLAY_BYTES_PER_CELL_PER_IMAGE`) would take it past ``MAX_MISSION_BYTES``."""
    from ipp_opt.scenario import MAX_MISSION_BYTES, mission_bytes

    cells = scenario.field.n_cells
    images = scenario.budget_s * scenario.camera.frequency_hz + 1
    need = mission_bytes(cells, images) + REPLAY_BYTES_PER_CELL_PER_IMAGE * cells * images
    if need > MAX_MISSION_BYTES:
        raise ValueError(
            f"a field of {cells:,} cells with {images:.0f} images needs about {need / 1e9:.1f} "
            f"GB with the mission's replay ({REPLAY_BYTES_PER_CELL_PER_IMAGE} bytes per cell "
            f"per image more), more than the limit {MAX_MISSION_BYTES / 1e9:g} GB; use larger "
            "cells (field.cell_size), a smaller field or a shorter budget"
        )


def read_scenario(path):
    """The scenario in the TOML file ``path``; a ``[formulation]`` table in it is left to
    ``--formulation-file`` (a study may keep both in one file)."""
    from ipp_opt import suite
    from ipp_opt.formulation_io import load_scenario

    return load_scenario(suite.resolve(path))


def read_formulation(args):
    """The formulation ``--formulation-file`` or ``--formulation`` names."""
    import formulations

    if getattr(args, "formulation_file", None):
        return formulations.from_file(args.formulation_file)
    return formulations.get(args.formulation or formulations.RECOMMENDED)


def marker_text() -> str:
    """The marker file's text: JSON naming this command, its version and the files it
    wrote."""
    from ipp_opt._version import version

    data = {"written_by": MARKER_WRITER, "version": version(), "files": list(RESULT_FILES)}
    return json.dumps(data, indent=2) + "\n"


def marker_files(folder: Path) -> list[str] | None:
    """The file names listed by the marker in ``folder``, or None when it has no valid
    marker (none, not a plain file, over 64 kB, not JSON, or not written by this
    command)."""
    try:
        if not stat.S_ISREG(os.lstat(folder / MARKER).st_mode):
            return None
        with open(folder / MARKER, "rb") as fh:
            raw = fh.read(MAX_MARKER_BYTES + 1)
        data = json.loads(raw.decode("utf-8"))
    except (OSError, ValueError):  # also a UnicodeDecodeError or a JSONDecodeError
        return None
    if len(raw) > MAX_MARKER_BYTES or not isinstance(data, dict):
        return None
    files = data.get("files") if data.get("written_by") == MARKER_WRITER else None
    if not isinstance(files, list) or not all(
        isinstance(f, str) and f not in ("", ".", "..") and "/" not in f for f in files
    ):
        return None
    return files


def _listing(names: list[str]) -> str:
    """At most three of ``names``, hidden ones (the marker) last."""
    names = sorted(names, key=lambda n: (n.startswith("."), n))
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def out_problem(out: Path, force: bool) -> tuple[str, str] | None:
    """Why the folder ``out`` cannot take a new result now, as (what is wrong, what to
    do), or None: it is missing or empty, or (with ``force``) an earlier result of this
    command and nothing else."""
    try:
        if not stat.S_ISDIR(os.stat(out).st_mode):
            return "exists and is not a folder", "choose a folder name"
        entries = sorted(os.listdir(out))
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"cannot be read ({exc.strerror})", "choose another folder"
    if not entries:
        return None
    if not force:
        return (
            f"is not empty (holds {_listing(entries)})",
            "choose a new or empty folder, or pass --force to replace an earlier result "
            "of ipp-opt mission",
        )
    listed = marker_files(out)
    if listed is None and MARKER in entries:
        return (
            f"holds a {MARKER} file that is not a marker written by ipp-opt mission",
            "--force replaces only a folder that ipp-opt mission wrote",
        )
    if listed is None:
        return (
            f"holds {_listing(entries)} but no {MARKER} marker",
            "--force replaces only a folder written by ipp-opt mission"
            + (
                " (older versions wrote no marker: move or delete that result by hand)"
                if "summary.json" in entries
                else ""
            ),
        )
    ours = {*listed, MARKER}
    for name in entries:
        if name not in ours:
            return (
                f"holds {name!r}, which ipp-opt mission did not write",
                f"--force replaces only what it wrote: move {name!r} out first, or choose "
                "another folder",
            )
        if not stat.S_ISREG(os.lstat(out / name).st_mode):
            return (
                f"holds {name!r}, which is not a plain file",
                "--force replaces only the plain files ipp-opt mission wrote",
            )
    return None


def check_out(out_text: str, force: bool) -> Path:
    """The folder ``--out`` names, symbolic links followed (an absolute path); a
    ``ValueError`` if it cannot take this run's result: see :func:`out_problem`, and
    the root, the current folder or one above it are refused too."""
    if not out_text.strip():
        raise ValueError(f"--out must name a folder, got {out_text!r}")
    try:
        out = follow_symlinks(out_text)
    except OSError as exc:
        raise ValueError(f"--out {out_text!r}: {exc.strerror}") from None
    if not out.name:
        raise ValueError(f"--out {out_text!r} is the root folder; name a folder below it")
    with contextlib.suppress(OSError):  # the current folder may be gone
        here = Path.cwd().resolve()
        if out == here or out in here.parents:
            raise ValueError(
                f"--out {out_text!r} is the current folder or holds it; name a folder below it"
            )
    problem = out_problem(out, force)
    if problem is not None:
        raise ValueError(f"--out {out_text!r} {problem[0]}; {problem[1]}")
    return out


@contextlib.contextmanager
def locked(out: Path, out_text: str):
    """Hold the lock of the folder ``out`` (``.NAME.lock`` beside it, created with the
    folders above ``out`` and removed at the end); a second holder is refused with a
    ``ValueError`` naming ``--out``."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, out_text) from None
    with exclusive_lock(out.with_name(f".{out.name}.lock"), f"--out {out_text!r}", remove=True):
        yield


def _free_name(out: Path, label: str) -> Path:
    """A visible sibling ``NAME.LABEL-<pid>`` of ``out`` that does not exist yet."""
    name = out.with_name(f"{out.name}.{label}-{os.getpid()}")
    while os.path.lexists(name):
        name = out.with_name(f"{out.name}.{label}-{os.getpid()}-{secrets.token_hex(2)}")
    return name


def discard(old: Path, out: Path) -> None:
    """Delete ``old``, the earlier result of ``out`` that a new one replaced: the plain
    files its marker lists, the marker (last), then the folder. Anything else in it is
    kept, and so is the folder, renamed to a visible ``NAME.kept-<pid>`` beside ``out``,
    with a warning."""
    listed = marker_files(old)
    if listed is not None:
        for name in listed:
            with contextlib.suppress(OSError):
                if stat.S_ISREG(os.lstat(old / name).st_mode):
                    os.unlink(old / name)
        with contextlib.suppress(OSError):
            os.unlink(old / MARKER)
    try:
        os.rmdir(old)
    except OSError:
        keep = _free_name(out, "kept")
        with contextlib.suppress(OSError):
            os.rename(old, keep)
            old = keep
        log.warning(
            "the replaced result %s held files ipp-opt mission did not write; kept them there",
            old,
        )


def clean_stale(out: Path) -> None:
    """Clean up what killed runs left beside ``out`` (call it with the lock held):
    their temporary folders are removed; an earlier result one had moved aside
    (``.old``) is discarded if a new result took its place, else put back at ``out``."""
    for p in stale_siblings(out):
        try:
            if not stat.S_ISDIR(os.lstat(p).st_mode):
                continue
            if p.name.endswith(".tmp"):
                shutil.rmtree(p)
                log.info("removed %s, left by a killed run", p)
            elif os.path.lexists(out):
                discard(p, out)
            else:
                os.rename(p, out)
                log.warning("put back the earlier result %s that a killed run had moved aside", out)
        except OSError as exc:
            log.warning("could not clean up %s, left by a killed run: %s", p, exc)


@contextlib.contextmanager
def staging(out: Path, out_text: str | None = None):
    """A temporary sibling of ``out`` to write into; removed unless :func:`publish`
    moved it away (into place, or aside to keep it)."""
    tmp = temporary_sibling(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(tmp, 0o777)  # the umask applies, as to the folder made by hand
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, out_text or str(out)) from None
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def publish(tmp: Path, out: Path, out_text: str | None = None, force: bool = True) -> None:
    """Rename the complete folder ``tmp`` to ``out`` if ``out`` can still take it
    (:func:`out_problem`, checked again now): onto nothing or an empty folder in one
    rename, which the system refuses if a file appeared in the meantime; with ``force``,
    an earlier result is moved aside first and discarded after (:func:`discard`).

    If ``out`` changed during the flight it is left as it is, ``tmp`` is renamed to a
    visible ``NAME.result-<pid>`` beside it and a ``ValueError`` names both. SIGINT,
    SIGTERM and SIGHUP are held until the renames are done, so an interrupt cannot leave
    the old result moved aside and the new one not yet in place.
    """
    out_text = str(out) if out_text is None else out_text
    blocked = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
    old = kept = None
    try:
        problem = out_problem(out, force)
        if problem is None:
            if force and os.path.isdir(out) and os.listdir(out):
                old = temporary_sibling(out, "old")
                os.rename(out, old)
            try:
                os.rename(tmp, out)
            except OSError as exc:
                if old is not None:
                    os.rename(old, out)  # put the earlier result back
                    old = None
                if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR):
                    raise
                problem = out_problem(out, force) or ("is in the way", "")
        if problem is not None:
            kept = _free_name(out, "result")
            os.rename(tmp, kept)
        with contextlib.suppress(OSError):  # make the renames durable
            fd = os.open(out.parent if str(out.parent) else ".", os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    if kept is not None:
        raise ValueError(
            f"--out {out_text!r} changed during the flight: it {problem[0]}. It was left as "
            f"it is; the finished result is in {str(kept)!r} (move it where you want it)"
        )
    if old is not None:
        discard(old, out)


def run(args) -> int:
    check_options(args)
    import formulations

    formulation = read_formulation(args)
    scenario = build_scenario(args)
    out = check_out(args.out, args.force)

    from ipp_opt.experiments.plots import mission_figure
    from ipp_opt.experiments.replay import write_replay
    from ipp_opt.experiments.results import (
        summary,
        write_metrics_csv,
        write_summary_json,
        write_trajectory_csv,
    )
    from ipp_opt.planning.flyable import PlanningError
    from ipp_opt.planning.mission import run_mission

    show_bar = sys.stderr.isatty() if args.progress is None else args.progress

    received = getattr(args, "received", None)  # set by ipp_opt.cli.main

    def checkpoint(t):
        if received is not None:
            received.check()  # a signal whose exception a library swallowed ends it here

    def mission(f, label, replay=False):
        try:
            return fly(f, label, replay)
        except PlanningError as exc:  # no feasible first plan: the scenario's start is at fault
            raise ValueError(f"{label}: {exc} (check the scenario's [start])") from None

    def fly(f, label, replay):
        if not show_bar:
            return run_mission(scenario, f, seed=args.seed, progress=checkpoint, replay=replay)
        from tqdm import tqdm
        from tqdm.contrib.logging import logging_redirect_tqdm

        with (
            logging_redirect_tqdm(),
            tqdm(
                total=round(scenario.budget_s, 1),
                desc=label,
                unit="s",
                file=sys.stderr,
                bar_format=BAR_FORMAT,
            ) as bar,
        ):

            def progress(t):
                checkpoint(t)
                bar.update(round(t, 1) - bar.n)

            return run_mission(scenario, f, seed=args.seed, progress=progress, replay=replay)

    shown = Path(args.out)  # name files as the user did, not by the followed path
    with locked(out, args.out):
        clean_stale(out)
        check_out(args.out, args.force)  # again, now that no other run can change it
        with staging(out, args.out) as tmp:
            result = mission(formulation, formulation.name, replay=True)
            reference = None
            if not args.no_reference and formulation.name != "lawnmower":
                reference = mission(formulations.get("lawnmower"), "lawnmower (reference)")
            writers = (
                lambda p: write_trajectory_csv(p, result.trajectory, args.rate),
                lambda p: result.trajectory.save(p),
                lambda p: write_metrics_csv(p, result),
                lambda p: write_summary_json(p, result, reference, scenario),
                lambda p: mission_figure(result, scenario, p, reference),
                lambda p: write_replay(p, result, scenario.field.cell_size),
                lambda p: atomic_write_text(p, marker_text()),  # last: the folder is complete
            )
            for name, write in zip((*RESULT_FILES, MARKER), writers, strict=True):
                try:
                    write(tmp / name)
                except OSError as exc:  # name the file the user asked for, not the staging one
                    raise OSError(exc.errno, exc.strerror, str(shown / name)) from None
            publish(tmp, out, args.out, args.force)
    s = summary(result, reference, scenario)
    fin = s["final"]
    print(
        f"{result.formulation} seed {result.seed}: {len(result.replans)} replans, "
        f"{s['duration_s']:.1f} s flown, entropy {fin['entropy_bits']:.0f} bits, "
        f"classified {fin['classification_rate']:.1%}, F1 {fin['f1']:.3f}"
        + (
            f" (lawnmower: entropy {reference.final.entropy_bits:.0f} bits, F1 "
            f"{reference.final.f1:.3f})"
            if reference is not None
            else ""
        )
    )
    print(f"wrote {shown}/{', '.join(RESULT_FILES)}")
    return 0
