"""``ipp-opt mission``: fly one mission (the default scenario, or ``--scenario FILE``)
and write its results.

The output folder is all-or-nothing: the files are written into a temporary sibling
(``.NAME.*.tmp``) that is renamed to ``--out`` only once all of them are complete. An
existing non-empty ``--out`` is refused unless ``--force`` is given, and ``--force``
replaces only a folder that holds a mission result (a ``summary.json`` and plain files).
A failure or an interrupt removes the temporary folder and leaves ``--out`` as it was.
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import shutil
import signal
import sys
from dataclasses import replace
from pathlib import Path

RESULT_FILES = ("trajectory.csv", "trajectory.npz", "metrics.csv", "summary.json", "mission.png")
RATE_RANGE = (1e-3, 1e3)  # Hz: trajectory.csv sampling; the row cap bounds rate x budget
BAR_FORMAT = "{l_bar}{bar}| {n:.0f}/{total:.0f} s mission time [{elapsed}<{remaining}]"
MAX_SEED = 2**63 - 1  # seeds are SeedSequence entropy; a 64-bit bound keeps them portable


def register(subparsers):
    p = subparsers.add_parser(
        "mission",
        help="run one mission of the default scenario",
        description="Run one mission of the default scenario (seed paper: 50 x 50 m field, "
        "120 weeds, start at the centre at 45 m, 300 s budget) and write trajectory.csv, "
        "metrics.csv, summary.json and mission.png under --out, all or nothing (see "
        "docs/cli.md).",
    )
    p.add_argument(
        "--formulation",
        default="time-varying-global",
        help="named formulation (see `ipp-opt formulations`; default %(default)s)",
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
        metavar="FILE.toml",
        help="scenario file (keys: the Scenario fields, see `ipp-opt scenario --default`); "
        "default: the seed paper's scenario",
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
        help="output folder; must be new or empty unless --force (default %(default)s)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing result folder at --out (one holding summary.json)",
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

    scenario = Scenario.from_toml(args.scenario) if args.scenario else Scenario()
    if args.budget is not None:
        try:
            scenario = replace(scenario, budget_s=args.budget)
        except ValueError as exc:
            raise ValueError(f"--budget {args.budget:g}: {exc}") from None
    check_rows(scenario.budget_s, args.rate, "--budget" if args.budget else "budget_s")
    return scenario


def check_out(out_text: str, force: bool) -> Path:
    """The ``--out`` folder, refused if it exists as a file, or holds files without
    ``--force``, or (with ``--force``) holds something other than a mission result."""
    if not out_text.strip():
        raise ValueError(f"--out must name a folder, got {out_text!r}")
    out = Path(out_text)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out_text!r} exists and is not a folder")
    if out.is_dir():
        entries = sorted(p.name for p in out.iterdir())
        if entries and not force:
            raise ValueError(
                f"--out {out_text!r} is not empty (holds {', '.join(entries[:3])}"
                f"{', ...' if len(entries) > 3 else ''}); pass --force to replace an earlier "
                "result, or choose a new folder"
            )
        if entries and force:
            odd = [p.name for p in out.iterdir() if not p.is_file() or p.is_symlink()]
            if "summary.json" not in entries or odd:
                raise ValueError(
                    f"--force replaces only a mission result folder (summary.json and plain "
                    f"files); --out {out_text!r} holds "
                    + (f"{odd[0]!r}, which is not a plain file" if odd else "no summary.json")
                )
    return out


@contextlib.contextmanager
def staging(out: Path):
    """A temporary sibling of ``out`` to write into; removed unless :func:`publish`
    moved it into place."""
    parent = out.parent if str(out.parent) else Path(".")
    tmp = parent / f".{out.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(tmp, 0o777)  # the umask applies, as to the folder made by hand
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(out)) from None
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def publish(tmp: Path, out: Path) -> None:
    """Rename the complete folder ``tmp`` to ``out``, replacing an earlier ``out``.

    SIGINT, SIGTERM and SIGHUP are held until the renames are done, so an interrupt cannot
    leave the old result moved aside and the new one not yet in place.
    """
    blocked = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
    old = None
    try:
        if out.exists():
            old = out.with_name(f"{tmp.name[:-4]}.old")
            os.rename(out, old)
        try:
            os.rename(tmp, out)
        except OSError:
            if old is not None:
                os.rename(old, out)  # put the earlier result back
                old = None
            raise
        with contextlib.suppress(OSError):  # make the renames durable
            fd = os.open(out.parent if str(out.parent) else ".", os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def run(args) -> int:
    check_options(args)
    import formulations

    formulation = formulations.get(args.formulation)
    scenario = build_scenario(args)
    out = check_out(args.out, args.force)

    from ipp_opt.experiments.plots import mission_figure
    from ipp_opt.experiments.results import (
        summary,
        write_metrics_csv,
        write_summary_json,
        write_trajectory_csv,
    )
    from ipp_opt.planning.mission import run_mission

    show_bar = sys.stderr.isatty() if args.progress is None else args.progress

    def mission(f, label):
        if not show_bar:
            return run_mission(scenario, f, seed=args.seed)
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
                bar.update(round(t, 1) - bar.n)

            return run_mission(scenario, f, seed=args.seed, progress=progress)

    with staging(out) as tmp:
        result = mission(formulation, formulation.name)
        reference = None
        if not args.no_reference and formulation.name != "lawnmower":
            reference = mission(formulations.get("lawnmower"), "lawnmower (reference)")
        writers = (
            lambda p: write_trajectory_csv(p, result.trajectory, args.rate),
            lambda p: result.trajectory.save(p),
            lambda p: write_metrics_csv(p, result),
            lambda p: write_summary_json(p, result, reference, scenario),
            lambda p: mission_figure(result, scenario, p, reference),
        )
        for name, write in zip(RESULT_FILES, writers, strict=True):
            try:
                write(tmp / name)
            except OSError as exc:  # name the file the user asked for, not the staging one
                raise OSError(exc.errno, exc.strerror, str(out / name)) from None
        publish(tmp, out)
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
    print(f"wrote {out}/{', '.join(RESULT_FILES)}")
    return 0
