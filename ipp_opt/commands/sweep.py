"""``ipp-opt sweep``: run formulations x seeds, resumably, on local processes or Dask."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ipp_opt.experiments.sweep import MAX_JOBS, MAX_SEEDS, MAX_TRIALS


def register(subparsers):
    p = subparsers.add_parser(
        "sweep",
        help="run many missions (formulations x seeds) and summarise them",
        description="Run every (formulation, seed) trial of a study into --out: one file per "
        "trial under trials/, written when it finishes; rerunning resumes, skipping finished "
        "trials. Then writes summary.csv (formulation,t,metric,mean,ci_low,ci_high,n), "
        "entropy_cdf.csv and summary.md. With --summarise DIR, only rebuilds those from the "
        "trial files. --out must be new, empty or a sweep folder; one run at a time holds it. "
        f"Limits: {MAX_SEEDS:,} seeds, {MAX_TRIALS:,} trials (formulations x seeds), "
        f"{MAX_JOBS:,} workers. See docs/experiments.md.",
    )
    scen = p.add_mutually_exclusive_group()
    scen.add_argument(
        "--scenario",
        metavar="FILE|NAME",
        help="scenario TOML or a suite scenario's NAME (default: the seed's)",
    )
    scen.add_argument(
        "--suite",
        nargs="?",
        const="",
        metavar="A,B,...",
        help="run the shipped suite's scenarios (all, or the names given; `ipp-opt scenario "
        "--list`; an entry may also be a scenario FILE, named after its stem, or NAME=FILE): "
        "one sweep folder per scenario under --out, each with its own budget, and "
        "--out/suite.json (docs/suite.md)",
    )
    p.add_argument(
        "--formulations",
        metavar="A,B,...",
        help="comma-separated names (default: the seed's study, "
        "information-local,classification-local,time-varying-{none,local,global},lawnmower)",
    )
    p.add_argument(
        "--formulation-file",
        action="append",
        metavar="FILE.toml",
        help="also run the formulation in FILE's [formulation] table (repeatable; after the "
        "--formulations names; without --formulations, only the files)",
    )
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", metavar="RANGE", help="seeds, e.g. 0-259 or 0,4,10-19")
    seeds.add_argument(
        "--trials", type=int, metavar="N", help="seeds 0..N-1 (default 260, the seed paper's)"
    )
    p.add_argument("--budget", type=float, metavar="S", help="override the scenario's budget_s")
    workers = p.add_mutually_exclusive_group()
    workers.add_argument(
        "--jobs", type=int, metavar="N", help="local processes (default: all cores)"
    )
    workers.add_argument(
        "--dask-local", type=int, metavar="N", help="start a local Dask cluster of N workers"
    )
    workers.add_argument("--scheduler", metavar="ADDRESS", help="use a running Dask scheduler")
    p.add_argument(
        "--dask-dashboard",
        metavar="ADDRESS",
        help="with --dask-local: serve the Dask dashboard there, e.g. localhost:8787 "
        "(default: no dashboard; Dask's log lines only with -v)",
    )
    p.add_argument(
        "--allow-version-change",
        action="store_true",
        help="resume a sweep recorded with other package versions (the mix is recorded in "
        "sweep.json and summary.md); default: refused",
    )
    p.add_argument("--out", metavar="DIR", help="sweep folder (required unless --summarise)")
    p.add_argument(
        "--summarise",
        metavar="DIR",
        help="only rebuild DIR's summary.csv, entropy_cdf.csv, summary.md from its trial files",
    )
    p.add_argument("--retry-failed", action="store_true", help="recompute failed trials")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="progress bar on stderr (default: if stderr is a terminal)")  # fmt: skip
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    p.set_defaults(func=run)


def _positive_int(name: str, value, limit: int | None = None) -> int:
    if value is None:
        return None
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    if limit is not None and value > limit:
        raise ValueError(f"{name} must be at most {limit:,}, got {value}")
    return value


def run(args) -> int:
    import logging

    from ipp_opt._files import exclusive_lock
    from ipp_opt.experiments import sweep
    from ipp_opt.experiments.stats import problems_text, summarise_report

    if args.summarise:
        conflicting = [
            flag
            for flag, v in (
                ("--out", args.out),
                ("--scenario", args.scenario),
                ("--suite", args.suite),
                ("--formulations", args.formulations),
                ("--formulation-file", args.formulation_file),
                ("--seeds", args.seeds),
                ("--trials", args.trials),
                ("--budget", args.budget),
                ("--jobs", args.jobs),
                ("--dask-local", args.dask_local),
                ("--scheduler", args.scheduler),
                ("--dask-dashboard", args.dask_dashboard),
                ("--retry-failed", args.retry_failed or None),
                ("--allow-version-change", args.allow_version_change or None),
            )
            if v is not None
        ]
        if conflicting:
            raise ValueError(f"--summarise takes only DIR, not {', '.join(conflicting)}")
        src = args.summarise
        if (Path(src) / sweep.SUITE_FILE).is_file():  # a suite study: each scenario's sweep
            for entry in sweep.read_suite(src)["scenarios"]:
                sub = Path(src) / entry["name"]
                sweep.read_settings(sub)
                with exclusive_lock(sub / sweep.LOCK_NAME, f"--summarise {str(sub)!r}"):
                    path, corrupt, missing = summarise_report(sub)
                note = problems_text(corrupt, missing)
                if note:
                    logging.getLogger("ipp_opt.experiments.sweep").warning("%s: %s", sub, note)
                print(
                    f"wrote {path}, {path.parent / 'entropy_cdf.csv'}, {path.parent / 'summary.md'}"
                )
            return 0
        sweep.read_settings(src)  # a clear error, and no lock file, if DIR is not a sweep
        with exclusive_lock(f"{src}/{sweep.LOCK_NAME}", f"--summarise {src!r}"):
            path, corrupt, missing = summarise_report(src)
        note = problems_text(corrupt, missing)
        if note:
            logging.getLogger("ipp_opt.experiments.sweep").warning(
                "%s; summary.md says n per formulation (rerun the sweep to compute them)", note
            )
        print(f"wrote {path}, {path.parent / 'entropy_cdf.csv'}, {path.parent / 'summary.md'}")
        return 0
    if args.out is None:
        raise ValueError("--out DIR is required (or --summarise DIR)")
    if args.suite is not None and args.budget is not None:
        raise ValueError(
            "--budget cannot be used with --suite: each suite scenario flies its own budget"
        )
    if args.dask_dashboard is not None and args.dask_local is None:
        raise ValueError(
            f"--dask-dashboard {args.dask_dashboard!r} needs --dask-local (a cluster this run "
            "starts)"
        )
    if args.dask_dashboard is not None and not args.dask_dashboard.strip():
        raise ValueError("--dask-dashboard must be an address like localhost:8787, got ''")
    import dataclasses

    import formulations
    from ipp_opt.scenario import Scenario

    if args.formulations is None and args.formulation_file:
        names = ()
    else:
        names = sweep.parse_formulations(args.formulations or ",".join(sweep.DEFAULT_FORMULATIONS))
    studied = [*names, *(formulations.from_file(p) for p in args.formulation_file or ())]
    if args.seeds is not None:
        seeds = sweep.parse_seeds(args.seeds)
    else:
        n = _positive_int("--trials", args.trials, MAX_SEEDS) or sweep.DEFAULT_TRIALS
        seeds = range(n)
    sweep.check_trial_count(len(studied), len(seeds))
    if args.scheduler:
        backend = sweep.Backend("dask", address=args.scheduler, verbose=args.verbose > 0)
    elif args.dask_local is not None:
        backend = sweep.Backend(
            "dask-local",
            _positive_int("--dask-local", args.dask_local, MAX_JOBS),
            dashboard=args.dask_dashboard,
            verbose=args.verbose > 0,
        )
    else:
        backend = sweep.Backend("local", _positive_int("--jobs", args.jobs, MAX_JOBS))
    if args.suite is not None:
        return _run_suite(args, studied, seeds, backend)
    from ipp_opt import suite
    from ipp_opt.formulation_io import load_scenario

    scenario = load_scenario(suite.resolve(args.scenario)) if args.scenario else Scenario()
    if args.budget is not None:
        if not math.isfinite(args.budget) or args.budget <= 0:
            raise ValueError(f"--budget must be a positive number of seconds, got {args.budget}")
        try:
            scenario = dataclasses.replace(scenario, budget_s=args.budget)
        except ValueError as exc:
            raise ValueError(f"--budget {args.budget:g}: {exc}") from None
    spec = sweep.SweepSpec.create(scenario, studied, seeds)

    def started():  # every check passed, the folder's lock held: nothing more to refuse
        if not getattr(args, "quiet", False):
            print(
                f"sweep: {len(studied)} formulations x {len(seeds)} seeds, budget "
                f"{scenario.budget_s:g} s, on {backend.describe()} -> {args.out}",
                file=sys.stderr,
            )

    report = sweep.run_sweep(
        args.out,
        spec,
        backend,
        progress=args.progress,
        retry_failed=args.retry_failed,
        allow_version_change=args.allow_version_change,
        on_start=started,
    )
    print(
        f"{report.total} trials: {report.computed} run, {report.skipped} already done, "
        f"{len(report.failed)} failed; wrote {args.out}/summary.csv, summary.md"
    )
    for f, s, err in report.failed[:10]:
        print(f"  failed: {f} seed {s}: {err}")
    if len(report.failed) > 10:
        print(f"  ... and {len(report.failed) - 10} more (see {args.out}/summary.md)")
    return 0


def _run_suite(args, studied, seeds, backend) -> int:
    from ipp_opt import suite
    from ipp_opt.experiments import sweep

    specs = sweep.suite_specs(suite.load_entries(suite.parse_entries(args.suite)), studied, seeds)

    def started(name, spec):
        if not getattr(args, "quiet", False):
            print(
                f"sweep --suite: {name}: {len(spec.formulations)} formulations x "
                f"{len(seeds)} seeds, budget {spec.scenario.budget_s:g} s, on "
                f"{backend.describe()} -> {args.out}/{name}",
                file=sys.stderr,
            )

    reports = sweep.run_suite(
        args.out,
        specs,
        backend,
        progress=args.progress,
        retry_failed=args.retry_failed,
        allow_version_change=args.allow_version_change,
        on_scenario=started,
    )
    for name, report in reports.items():
        print(
            f"{name}: {report.total} trials: {report.computed} run, {report.skipped} already "
            f"done, {len(report.failed)} failed; wrote {args.out}/{name}/summary.csv, summary.md"
        )
        for f, s, err in report.failed[:3]:
            print(f"  failed: {f} seed {s}: {err}")
    print(f"wrote {args.out}/suite.json ({len(reports)} scenarios)")
    return 0
