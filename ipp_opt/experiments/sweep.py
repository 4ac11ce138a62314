"""Sweeps: many missions (formulations x seeds) on local processes or Dask, resumable.

A sweep folder ``DIR`` holds

- ``sweep.json``: the settings (schema, scenario as TOML text, formulations, seeds) and
  the package versions that created it.  Running into ``DIR`` with other settings is
  refused; the scenario stored there is the one every trial flies.
- ``trials/<formulation>/seed-<seed>.json``: one trial, written atomically by the
  coordinating process when it finishes (:func:`trial_record`): the mission's
  ``summary.json`` object, its metrics series, its images, and a SHA-256 checksum of
  the rest.  A file that is missing, truncated, corrupt or from another scenario is
  recomputed, never used; a finished one is never recomputed.
- ``summary.csv``, ``entropy_cdf.csv`` and ``summary.md``
  (:mod:`ipp_opt.experiments.stats`), rebuilt from the trial files alone.
- ``sweep.lock``: an empty lock file; a run holds it (``flock``) from its first check to
  its summary, so a second run into the same folder is refused at once.

``--out`` must be new, empty or a sweep folder; resuming with other package versions than
the ones recorded is refused unless asked for (``allow_version_change``), and then the mix
is recorded in ``sweep.json`` and ``summary.md``.  Sizes are bounded up front
(:data:`MAX_SEEDS`, :data:`MAX_TRIALS`, :data:`MAX_JOBS`), and the worker processes of
``--jobs N`` exit when the coordinating process dies, even by SIGKILL.

A trial is ``run_mission(scenario, formulation, seed)``, the formulation rebuilt in the
worker from its resolved TOML table (recorded with its SHA-256 in ``sweep.json``, under
``formulation_parts``; resuming with other parts under a label is refused), after the
worker imported the sweep's plugins.  Its record depends
only on (scenario, formulation, seed), never on the backend, the worker count or the
order (the timing fields ``wall_s`` vary, and stay out of ``summary.csv``).  A
mission that raises is recorded as a failed trial with its error, and the sweep goes
on.  Each trial runs with one BLAS thread in every BLAS it uses (:mod:`ipp_opt._threads`),
whatever the environment.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ipp_opt._files import atomic_write_text, exclusive_lock
from ipp_opt._threads import BLAS_THREADS, limited
from ipp_opt.experiments.trials import (  # noqa: F401 - re-exported: the sweep API
    DEFAULT_FORMULATIONS,
    DEFAULT_TRIALS,
    MAX_SEED,
    MAX_SEEDS,
    MAX_TRIALS,
    SWEEP_SCHEMA,
    TRIAL_SCHEMA,
    TRIALS_DIR,
    VERSION_PACKAGES,
    SweepSpec,
    _canonical,
    _seed_text,
    check_trial_count,
    parse_formulations,
    parse_seeds,
    read_schema_json,
    read_settings,
    read_settings_json,
    read_trial,
    read_trials,
    recorded_versions,
    trial_path,
    trial_record,
    version_changes,
    versions,
    write_trial,
)

_ABANDON_JOIN_S = 5.0  # s: how long an interrupted sweep waits for each ended worker
MAX_JOBS = 1024  # worker processes or Dask workers started by one sweep
LOCK_NAME = "sweep.lock"
# the files a sweep folder's owner writes (trials/ as a whole, figures/ by ipp-opt figures)
SWEEP_FILES = ("sweep.json", "summary.csv", "summary.md", "entropy_cdf.csv", LOCK_NAME)
FIGURES_DIR = "figures"  # ipp-opt figures' default output folder
_WATCHDOG_S = 0.5  # s between a worker's looks at whether its parent is still alive
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


# ------------------------------------------------------------------------- settings


def _out_folder(out) -> tuple[str, Path]:
    """``(text, path)`` of an ``--out`` that may name a folder: not empty, not a file."""
    text = os.fspath(out)
    if not str(text).strip():
        raise ValueError(f"--out must name a folder, got {text!r}")
    if Path(text).exists() and not Path(text).is_dir():
        raise ValueError(f"--out {text!r} exists and is not a folder")
    return text, Path(text)


def check_out(out) -> Path:
    """``out`` as a :class:`Path` if a sweep may write there, else ``ValueError``.

    It must be a new or empty folder, or a sweep folder (``sweep.json``) to resume; an
    existing file, a non-empty folder of something else and a path that belongs to
    another sweep folder (:func:`sweep_owner`) are refused.  Nothing is written.
    """
    text, out = _out_folder(out)
    owner = sweep_owner(out)
    if owner is not None:
        raise ValueError(
            f"--out {text!r} is the {owner[1]} of the sweep folder {str(owner[0])!r}; "
            "choose a folder outside it"
        )
    if out.is_dir() and not (out / "sweep.json").exists():
        entries = sorted(p.name for p in out.iterdir() if not _left_by_a_sweep(p.name))
        if entries:
            raise ValueError(
                f"--out {text!r} is not empty and holds no sweep.json (holds "
                f"{', '.join(entries[:3])}{', ...' if len(entries) > 3 else ''}); choose a new "
                "or empty folder, or a sweep folder to resume"
            )
    return out


def _left_by_a_sweep(name: str) -> bool:
    """The lock file, or a temporary file of an atomic write cut short by a kill."""
    return name == LOCK_NAME or (name.startswith(".") and name.endswith(".tmp"))


def sweep_owner(path, figures: bool = True) -> tuple[Path, str] | None:
    """``(folder, what)`` if ``path`` is a file or folder that a sweep folder owns, else
    None: ``sweep.json``, ``summary.csv``, ``summary.md``, ``entropy_cdf.csv``,
    ``sweep.lock``, anything under ``trials/``, and (with ``figures``) the figure files
    ``ipp-opt figures`` writes to ``figures/``.  Any folder holding a ``sweep.json`` is a
    sweep folder; other names in it are free."""
    from ipp_opt.experiments.figures import FORMATS, STEMS

    target = Path(path).resolve()
    for folder in target.parents:
        if not (folder / "sweep.json").is_file():
            continue
        parts = target.relative_to(folder).parts
        if len(parts) == 1 and parts[0] in SWEEP_FILES:
            return folder, parts[0]
        if parts[0] == TRIALS_DIR:
            return folder, f"{TRIALS_DIR}/ folder" if len(parts) == 1 else "/".join(parts)
        if (
            figures
            and parts[0] == FIGURES_DIR
            and len(parts) == 2
            and Path(parts[1]).stem in STEMS
            and Path(parts[1]).suffix.lstrip(".") in FORMATS
        ):
            return folder, f"figure {FIGURES_DIR}/{parts[1]}"
    return None


def _reads_as(recorded: str | None, now: str | None) -> bool:
    """Whether a recorded resolved table reads today as the resolved table ``now``: one
    written before a part's keys changed (e.g. the rollout's old keys) still resumes."""
    if recorded is None or now is None:
        return False
    from ipp_opt import formulation_io

    try:
        return formulation_io.dumps(formulation_io.loads(recorded)) == now
    except ValueError:
        return False


def _extends(stored, asked) -> bool:
    """True when the seeds ``asked`` are the ``stored`` ones followed by new ones (a sweep
    grown in sittings: 0-9 now, 0-49 later)."""
    stored, asked = list(stored), list(asked)
    return len(asked) > len(stored) and asked[: len(stored)] == stored


def check_resume(out, spec: SweepSpec, allow_version_change: bool = False) -> list:
    """Check, writing nothing, that ``spec`` may run into ``out`` (:func:`check_out`; the
    settings of a sweep already there must match, and so must its package versions
    unless ``allow_version_change``; the seeds may extend the recorded ones, the new ones
    after them).  Returns the version changes, ``(package, recorded, installed)``
    triples."""
    from ipp_opt.scenario_io import same

    out = check_out(out)
    if not (out / "sweep.json").exists():
        return []
    stored = read_settings(out)
    diffs = []
    if not same(stored.scenario, spec.scenario):
        diffs.append("scenario")
    if stored.formulations != spec.formulations:
        diffs.append(
            f"formulations: {','.join(stored.formulations)} there, "
            f"{','.join(spec.formulations)} asked"
        )
    if stored.seeds != spec.seeds and not _extends(stored.seeds, spec.seeds):
        diffs.append(f"seeds: {_seed_text(stored.seeds)} there, {_seed_text(spec.seeds)} asked")
    was, now = stored.parts(), spec.parts()
    if was is not None and now is not None and stored.formulations == spec.formulations:
        for label in spec.formulations:
            if was[label]["sha256"] != now[label]["sha256"] and not _reads_as(
                was[label]["toml"], now[label]["toml"]
            ):
                diffs.append(
                    f"formulation {label!r}: its parts differ from the ones recorded in "
                    "sweep.json (see formulation_parts there)"
                )
    if diffs:
        raise ValueError(
            f"{out} holds a sweep with different settings ({'; '.join(diffs)}); "
            "use another --out folder, or the same settings to resume"
        )
    changes = version_changes(recorded_versions(read_settings_json(out)), versions())
    if changes and not allow_version_change:
        pkg, was, now = changes[0]
        more = f" (and {len(changes) - 1} more)" if len(changes) > 1 else ""
        raise ValueError(
            f"--out {str(out)!r} was run with {pkg} {was}, this environment has {pkg} "
            f"{now}{more}; install the recorded versions (pip install -c "
            "requirements-lock.txt -e .), or pass --allow-version-change to resume with the "
            "mix recorded, or use a new --out folder"
        )
    return changes


def prepare(out, spec: SweepSpec, allow_version_change: bool = False) -> SweepSpec:
    """Create ``out/sweep.json`` for ``spec``, or check that the one there matches
    (:func:`check_resume`).

    Returns the spec to run: the stored one (its scenario text is the reference for
    every trial).  Raises ``ValueError`` naming the difference if the settings differ.
    """
    out = Path(out)
    check_resume(out, spec, allow_version_change)
    path = out / "sweep.json"
    if path.exists():
        stored = read_settings(out)
        if _extends(stored.seeds, spec.seeds):  # grow the sweep: the new seeds after
            settings = read_settings_json(out)
            settings.setdefault("extended", []).append(
                {"seeds_before": len(stored.seeds), "seeds_after": len(spec.seeds)}
            )
            settings["seeds"] = list(spec.seeds)
            atomic_write_text(path, json.dumps(settings, indent=2) + "\n")
            return read_settings(out)
        return stored
    out.mkdir(parents=True, exist_ok=True)
    settings = {
        "schema": SWEEP_SCHEMA,
        "formulations": list(spec.formulations),
        "seeds": list(spec.seeds),
        "scenario": spec.scenario_toml,
        "versions": versions(),
    }
    if spec.parts() is not None:  # each formulation's resolved table and its SHA-256
        settings["formulation_parts"] = spec.parts()
    atomic_write_text(path, json.dumps(settings, indent=2) + "\n")
    return spec


def _record_versions(out, changes, done: int, total: int) -> None:
    """Append this run's versions to ``sweep.json``'s ``resumed_with`` (a mixed sweep)."""
    settings = read_settings_json(out)
    settings.setdefault("resumed_with", []).append(
        {
            "versions": versions(),
            "changed": {k: {"recorded": a, "installed": b} for k, a, b in changes},
            "trials_done_before": done,
            "trials_total": total,
        }
    )
    atomic_write_text(Path(out) / "sweep.json", json.dumps(settings, indent=2) + "\n")


# --------------------------------------------------------------------------- trials


def run_trial(scenario_toml: str, formulation: str, seed: int, plugins=()) -> dict:
    """One trial's record (see :func:`trial_record`); a mission that raises gives a
    record with ``status = "failed"`` and the error.  ``formulation``: the formulation's
    resolved TOML text (:func:`ipp_opt.formulation_io.dumps`) or a registered name;
    ``plugins``: what :func:`formulations.plugins` lists, imported first (once per
    process), so the parts and names they register are known here too.  Top-level and
    taking plain values, so process pools and Dask can ship it."""
    label = task_label(formulation)
    with limited(BLAS_THREADS):
        try:
            import formulations
            from ipp_opt.experiments.trials import build_formulation
            from ipp_opt.planning.mission import run_mission
            from ipp_opt.scenario_io import loads

            formulations.load_plugins(plugins)
            f = build_formulation(formulation)
            label = getattr(f, "name", label)
            scenario = loads(scenario_toml, source="sweep scenario")
            result = run_mission(scenario, f, seed=seed)
        except Exception as exc:  # noqa: BLE001 - one bad trial must not end the sweep
            return trial_record(label, seed, scenario_toml, error=exc)
        return trial_record(label, seed, scenario_toml, result=result, scenario=scenario)


def task_label(formulation: str) -> str:
    """The label of a shipped formulation: its name, or the ``name`` in its TOML text."""
    if "\n" not in formulation:
        return formulation
    import tomllib

    try:
        return str(tomllib.loads(formulation)["formulation"]["name"])
    except (tomllib.TOMLDecodeError, KeyError, TypeError):
        return "formulation-" + hashlib.sha256(formulation.encode()).hexdigest()[:12]


# -------------------------------------------------------------------------- backends


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _pool_init(parent_pid: int) -> None:
    os.environ["OPENBLAS_NUM_THREADS"] = str(BLAS_THREADS)
    os.environ["OMP_NUM_THREADS"] = str(BLAS_THREADS)
    _exit_with_parent(parent_pid)


def _exit_with_parent(parent_pid: int) -> None:
    """Make this worker process exit when ``parent_pid``, its parent, dies, even by
    SIGKILL (else it would wait for tasks forever): at once through
    ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux, and on any system through a daemon
    thread that looks at ``os.getppid()`` every :data:`_WATCHDOG_S` seconds (it also
    covers a parent that died before this ran)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch():
        import time

        while os.getppid() == parent_pid:
            time.sleep(_WATCHDOG_S)
        os._exit(1)

    threading.Thread(target=watch, name="ipp-opt-parent-watchdog", daemon=True).start()


def _local(tasks, jobs: int):
    """Yield records of ``tasks`` (:func:`run_trial`'s arguments) as they finish."""
    if jobs == 1:
        for task in tasks:
            yield run_trial(*task)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: the workers are this process's children (a forkserver would be their
    # parent), so they can tell when it dies; see _exit_with_parent
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_pool_init, initargs=(os.getpid(),)
    )
    try:
        futures = [pool.submit(run_trial, *task) for task in tasks]
        for fut in as_completed(futures):
            yield fut.result()
    except BaseException:  # an interrupt, an error, or the caller stopped reading
        _abandon(pool)
        raise
    pool.shutdown(wait=True)


def _abandon(pool) -> None:
    """Stop ``pool`` now: drop the trials not started and end the running ones (their
    records were never written, so nothing is lost; a resume flies them again).  Leaving
    the ``with`` block instead waits for every trial already handed to a worker, which
    kept an interrupted sweep of long missions running for minutes."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in workers:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in workers:
        with contextlib.suppress(Exception):
            proc.join(_ABANDON_JOIN_S)


def _dask(tasks, client):
    """Submit ``tasks`` to ``client``; the scenario, the formulation tables and the plugins
    (shared by many tasks, kilobytes each) are scattered to the workers once and passed by
    reference, not copied into every task."""
    from distributed import as_completed

    shared: dict = {}

    def once(value):
        if not (isinstance(value, str) and "\n" in value) and not (
            isinstance(value, tuple) and value
        ):
            return value  # a name or no plugins: nothing to share
        if value not in shared:
            shared[value] = client.scatter([value], broadcast=True)[0]
        return shared[value]

    futures = [
        client.submit(
            run_trial,
            *(once(v) if i != 2 else v for i, v in enumerate(task)),
            key=f"ipp-opt-trial-{task_label(task[1])}-{task[2]}",
            pure=False,
        )
        for task in tasks
    ]
    try:
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.cancel(futures)


@contextlib.contextmanager
def _dask_logs(verbose: bool):
    """Dask's log records (cluster start, workers, cancelled keys: INFO) kept off stderr
    for the block unless ``verbose``; errors still show."""
    logger = logging.getLogger("distributed")
    saved = logger.level
    if not verbose:
        logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(saved)


@dataclass(frozen=True)
class Backend:
    """Where trials run: ``kind`` is ``"local"`` (``jobs`` processes; 1 = in this
    process), ``"dask-local"`` (a local Dask cluster of ``jobs`` workers) or
    ``"dask"`` (the scheduler at ``address``).  ``dashboard``: the address the local
    cluster's dashboard listens on (default: none; only a private health endpoint on
    an ephemeral localhost port); ``verbose``: let Dask's log records through."""

    kind: str = "local"
    jobs: int | None = None
    address: str | None = None
    dashboard: str | None = None
    verbose: bool = False

    def __post_init__(self):
        if self.kind not in ("local", "dask-local", "dask"):
            raise ValueError(f"backend kind must be local, dask-local or dask, got {self.kind!r}")
        if self.jobs is not None and (isinstance(self.jobs, bool) or int(self.jobs) < 1):
            raise ValueError(f"jobs must be a positive integer, got {self.jobs!r}")
        if self.jobs is not None and int(self.jobs) > MAX_JOBS:
            raise ValueError(f"jobs must be at most {MAX_JOBS:,}, got {self.jobs!r}")
        if self.kind == "dask" and not self.address:
            raise ValueError("a dask backend needs a scheduler address")
        if self.dashboard is not None and self.kind != "dask-local":
            raise ValueError("a dashboard address is for a local Dask cluster (dask-local) only")

    def describe(self) -> str:
        if self.kind == "dask":
            return f"Dask scheduler {self.address}"
        n = self.jobs or default_jobs()
        return (
            f"local Dask cluster of {n} workers"
            if self.kind == "dask-local"
            else (f"{n} local process{'es' if n > 1 else ''}")
        )

    def run(self, tasks):
        """Yield the records of ``tasks`` as they finish (any order)."""
        if not tasks:
            return
        if self.kind == "local":
            yield from _local(tasks, min(self.jobs or default_jobs(), len(tasks)))
            return
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ValueError(
                "Dask backends need dask[distributed]: pip install 'ipp-opt[distributed]'"
            ) from exc
        if self.kind == "dask":
            with _dask_logs(self.verbose), Client(self.address, timeout="30s") as client:
                yield from _dask(tasks, client)
            return
        with (
            _dask_logs(self.verbose),
            LocalCluster(
                n_workers=self.jobs or default_jobs(),
                threads_per_worker=1,
                processes=True,
                # the scheduler always serves HTTP (health, metrics): without a dashboard
                # on an ephemeral port of localhost, never the well-known 8787
                dashboard_address=self.dashboard or "127.0.0.1:0",
                scheduler_kwargs={"dashboard": self.dashboard is not None},
                silence_logs=logging.WARNING if self.verbose else logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            if self.dashboard is not None:
                print(f"sweep: Dask dashboard at {client.dashboard_link}", file=sys.stderr)
            yield from _dask(tasks, client)


# ---------------------------------------------------------------------------- sweep


@dataclass(frozen=True)
class SweepReport:
    """What :func:`run_sweep` did: trial counts and the failed trials' errors."""

    total: int
    skipped: int
    computed: int
    failed: tuple[tuple[str, int, str], ...]


class _Session:
    """One sweep folder while its trials run: checked, its lock held (from :meth:`open`
    to the end of the caller's ``ExitStack``, summary included), its unfinished trials in
    ``todo`` (:func:`run_trial`'s arguments), each finished record written by
    :meth:`record`, the folder summarised by :meth:`close`."""

    def __init__(self, out, spec, retry_failed, allow_version_change, plugins, on_record):
        self.out, self.spec, self.on_record = check_out(out), spec, on_record
        self.retry_failed, self.allow_version_change = retry_failed, allow_version_change
        self.plugins = plugins

    def open(self, stack: contextlib.ExitStack, on_start=None) -> _Session:
        """Check the folder, take its lock into ``stack``, and list what is left to do."""
        out, spec = self.out, self.spec
        check_resume(out, spec, self.allow_version_change)  # before the folder or its lock
        out.mkdir(parents=True, exist_ok=True)
        stack.enter_context(exclusive_lock(out / LOCK_NAME, f"--out {str(out)!r}"))
        changes = check_resume(out, spec, self.allow_version_change)  # under the lock
        self.spec = spec = prepare(out, spec, self.allow_version_change)
        done = read_trials(out, spec)
        if self.retry_failed:
            done = {k: r for k, r in done.items() if r["status"] == "ok"}
        plugins = self.plugins
        if plugins is None:
            import formulations

            plugins = formulations.plugins()
        plugins = tuple(plugins)
        self.todo = [
            (spec.scenario_toml, spec.shipped(f), s, plugins)
            for f, s in spec.trials()
            if (f, s) not in done
        ]
        self.failed = [(f, s, r["error"]) for (f, s), r in done.items() if r["status"] == "failed"]
        if on_start is not None:
            on_start()
        if changes and self.todo:
            _record_versions(out, changes, len(done), len(spec.trials()))
            for pkg, was, now in changes:
                logging.getLogger(__name__).warning(
                    "%s mixes versions: %s %s recorded, %s runs the %d remaining trials "
                    "(recorded in sweep.json and summary.md)",
                    out, pkg, was, now, len(self.todo),
                )  # fmt: skip
        return self

    def record(self, rec: dict) -> None:
        write_trial(self.out, rec)
        if rec["status"] == "failed":
            self.failed.append((rec["formulation"], rec["seed"], rec["error"]))
        if self.on_record is not None:
            self.on_record(rec)

    def close(self) -> SweepReport:
        """Summarise the folder (its lock still held) and say what was done."""
        from ipp_opt.experiments.stats import summarise

        summarise(self.out)
        order = {k: i for i, k in enumerate(self.spec.trials())}
        self.failed.sort(key=lambda x: order[(x[0], x[1])])
        n = len(order)
        return SweepReport(n, n - len(self.todo), len(self.todo), tuple(self.failed))


def _progress_bar(total: int, progress: bool | None):
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc="trials",
        unit="trial",
        file=sys.stderr,
        disable=not (sys.stderr.isatty() if progress is None else progress),
        dynamic_ncols=True,
    )


def run_sweep(
    out,
    spec: SweepSpec,
    backend: Backend | None = None,
    progress: bool | None = None,
    retry_failed: bool = False,
    on_record: Callable[[dict], None] | None = None,
    allow_version_change: bool = False,
    on_start: Callable[[], None] | None = None,
    plugins=None,
) -> SweepReport:
    """Run the trials of ``spec`` not yet finished in ``out``, then summarise.

    ``progress``: a tqdm bar over trials with ETA on stderr (default: if stderr is a
    terminal).  ``retry_failed``: recompute trials recorded as failed.  ``on_record``
    is called with each new record after it is written.  ``allow_version_change``:
    resume a sweep recorded with other package versions, and record the mix.
    ``on_start`` is called once every check has passed and the lock is held.
    ``plugins``: the plugins every worker imports before its trials (default: the ones
    this process loaded, :func:`formulations.plugins`).

    Everything is checked before a file is written (:func:`check_resume`); then the
    folder's ``sweep.lock`` is held to the end, summary included, so a second run into
    ``out`` is refused (``ValueError``) rather than mixed in.
    """
    backend = Backend() if backend is None else backend
    session = _Session(out, spec, retry_failed, allow_version_change, plugins, on_record)
    with contextlib.ExitStack() as stack:
        session.open(stack, on_start)
        with _progress_bar(len(session.todo), progress) as bar:
            for rec in backend.run(session.todo):
                session.record(rec)
                if rec["status"] == "failed":
                    bar.set_postfix(failed=len(session.failed))
                bar.update(1)
        return session.close()


# ------------------------------------------------------------------------ suite studies

SUITE_SCHEMA = "ipp-opt-suite/1"
SUITE_FILE = "suite.json"


def read_suite(out) -> dict:
    """``out/suite.json`` as a dict: ``schema`` and ``scenarios``, a list of ``{"name",
    "sha256"}`` (the SHA-256 of the scenario's TOML as its sweep records it)."""
    return read_schema_json(out, SUITE_FILE, SUITE_SCHEMA, "suite study folder")


def suite_specs(scenarios: dict, formulations, seeds) -> dict[str, SweepSpec]:
    """``{name: SweepSpec}``: every scenario of ``scenarios`` (name -> Scenario) with the
    same formulations and seeds; each name must be a valid folder name."""
    from ipp_opt.experiments.trials import LABEL

    specs = {}
    for name, scenario in scenarios.items():
        if not LABEL.fullmatch(name) or name == SUITE_FILE:
            raise ValueError(
                f"suite scenario name {name!r} is not a valid folder name (letters, digits "
                "and . _ + -, starting with a letter or digit; not suite.json); name a "
                "file's scenario with NAME=FILE"
            )
        specs[name] = SweepSpec.create(scenario, formulations, seeds)
    check_trial_count(len(specs) * len(next(iter(specs.values())).formulations), len(seeds))
    return specs


def _check_suite_out(out, specs: dict[str, SweepSpec], allow_version_change: bool) -> Path:
    out = check_out_suite(out)
    listed = {n: spec.scenario_sha256 for n, spec in specs.items()}
    if (out / SUITE_FILE).exists():
        recorded = {e["name"]: e["sha256"] for e in read_suite(out)["scenarios"]}
        unknown = [n for n in listed if n not in recorded]
        changed = [n for n in listed if n in recorded and recorded[n] != listed[n]]
        if unknown or changed:  # a subset of the study's scenarios may run (more seeds)
            what = (f"{', '.join(unknown)} not among them" if unknown else
                    f"{', '.join(changed)} changed since (another SHA-256)")  # fmt: skip
            raise ValueError(
                f"{out} is a suite study of other scenarios ({', '.join(recorded)}; "
                f"{what}); resume it with some or all of its --suite names and scenarios, or "
                "choose a new folder"
            )
    for name, spec in specs.items():
        check_resume(out / name, spec, allow_version_change)
    return out


def check_out_suite(out) -> Path:
    """``out`` as a :class:`Path` if a suite study may write there: new, empty or a suite
    study folder (``suite.json``); never a sweep folder or a folder inside one."""
    text, out = _out_folder(out)
    if (out / "sweep.json").exists():
        raise ValueError(f"--out {text!r} is a sweep folder, not a suite study folder")
    owner = sweep_owner(out)
    if owner is not None:
        raise ValueError(
            f"--out {text!r} is the {owner[1]} of the sweep folder {str(owner[0])!r}; "
            "choose a folder outside it"
        )
    if out.is_dir() and not (out / SUITE_FILE).exists():
        entries = sorted(p.name for p in out.iterdir() if not _left_by_a_sweep(p.name))
        if entries:
            raise ValueError(
                f"--out {text!r} is not empty and holds no {SUITE_FILE} (holds "
                f"{', '.join(entries[:3])}{', ...' if len(entries) > 3 else ''}); choose a new "
                "or empty folder, or a suite study folder to resume"
            )
    return out


def run_suite(
    out,
    specs: dict[str, SweepSpec],
    backend: Backend | None = None,
    progress: bool | None = None,
    retry_failed: bool = False,
    allow_version_change: bool = False,
    on_scenario: Callable[[str, SweepSpec], None] | None = None,
    plugins=None,
) -> dict[str, SweepReport]:
    """Run a suite study into ``out``: one sweep folder ``out/<name>/`` per scenario
    (as :func:`run_sweep` writes it, so resume, ``--summarise`` and ``ipp-opt compare``
    work on each unchanged), and ``out/suite.json`` listing the scenarios and their
    SHA-256s.  Every scenario's folder is checked before anything is written;
    rerunning resumes.

    All scenarios' unfinished trials go to ``backend`` as one batch, so the workers
    start once, keep their caches (the compiled timing NLPs) across scenarios, and no
    core waits for a scenario's last trial before the next scenario starts.  Each
    record goes to its scenario's folder as it finishes; each folder's lock is held
    from its check to its summary.  ``on_scenario(name, spec)`` is called for each
    scenario once its folder is ready, before any trial runs."""
    backend = Backend() if backend is None else backend
    out = _check_suite_out(out, specs, allow_version_change)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / SUITE_FILE).exists():
        record = {
            "schema": SUITE_SCHEMA,
            "scenarios": [{"name": n, "sha256": s.scenario_sha256} for n, s in specs.items()],
        }
        atomic_write_text(out / SUITE_FILE, json.dumps(record, indent=2) + "\n")
    sessions: dict[str, _Session] = {}
    with contextlib.ExitStack() as stack:  # every folder's lock, to the last summary
        for name, spec in specs.items():
            session = _Session(out / name, spec, retry_failed, allow_version_change, plugins, None)
            sessions[name] = session.open(stack)
            if on_scenario is not None:
                on_scenario(name, session.spec)
        by_digest: dict[str, list[_Session]] = {}
        for session in sessions.values():
            by_digest.setdefault(session.spec.scenario_sha256, []).append(session)
        todo = [task for s in sessions.values() for task in s.todo]
        # a scenario listed under two names flies each trial once, recorded in both
        todo = list(dict.fromkeys(todo))
        with _progress_bar(len(todo), progress) as bar:
            n_failed = 0
            for rec in backend.run(todo):
                for session in by_digest[rec["scenario_sha256"]]:
                    session.record(rec)
                if rec["status"] == "failed":
                    n_failed += 1
                    bar.set_postfix(failed=n_failed)
                bar.update(1)
        return {name: session.close() for name, session in sessions.items()}
