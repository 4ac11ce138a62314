"""``ipp-opt figures``: the seed paper's figures from a sweep folder."""

from __future__ import annotations

from pathlib import Path


def register(subparsers):
    p = subparsers.add_parser(
        "figures",
        help="draw the seed paper's figures from a sweep folder (Fig. 2 from a mission folder)",
        description="Draw, as PNG and PDF under --out (default DIR/figures): Fig. 3 "
        "(objectives with local CMA-ES), Fig. 4 (none/local/global CMA-ES, time-varying), "
        "all formulations, the entropy CDF over time, and Fig. 1 (lawnmower and adaptive "
        "paths and maps; re-flies the two missions of one seed with the sweep's scenario). "
        "Every option is checked before a file is written; figures whose formulations are "
        "not in the sweep are skipped, and the printed summary says which and why. With a "
        "mission folder as DIR: Fig. 2 (lattice, greedy plan and the plan after CMA-ES at "
        "one replan, --fig2-replan) from its replay.npz, under --out (default "
        "NAME-figures beside it).",
    )
    p.add_argument(
        "dir", metavar="DIR", help="a sweep folder (see `ipp-opt sweep`) or a mission folder"
    )
    p.add_argument("--out", metavar="FIGDIR", help="figure folder (default DIR/figures)")
    p.add_argument("--fig1-seed", type=int, help="seed of Fig. 1 (default: the sweep's first)")
    p.add_argument(
        "--fig1-formulation",
        help="adaptive formulation of Fig. 1 (default: time-varying-global if swept, "
        "else the first non-lawnmower one)",
    )
    p.add_argument("--no-fig1", action="store_true", help="skip Fig. 1 (it flies two missions)")
    p.add_argument(
        "--fig2-replan",
        type=int,
        metavar="K",
        help="DIR a mission folder: Fig. 2 (lattice, greedy plan, plan after CMA-ES) of "
        "replan K, from 0 (default: the first where CMA-ES changed the plan)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from ipp_opt.commands.replay import is_mission_folder, mission_figures

    if is_mission_folder(args.dir):  # a mission folder: Fig. 2 from its replay.npz
        return mission_figures(args)
    if args.fig2_replan is not None:
        raise ValueError("--fig2-replan needs a mission folder as DIR (one with replay.npz)")
    from ipp_opt._files import check_output_path, exclusive_lock
    from ipp_opt.experiments import figures as F
    from ipp_opt.experiments.stats import read_summary_csv, summarise
    from ipp_opt.experiments.sweep import LOCK_NAME, read_settings, sweep_owner

    src = Path(args.dir)
    spec = read_settings(src)  # a clear error if DIR is not a sweep folder
    names = spec.formulations
    # ---- every option, before any file is written
    if args.out is not None and not args.out.strip():
        raise ValueError(f"--out must name a folder, got {args.out!r}")
    out = Path(args.out) if args.out else src / "figures"
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    fig1 = _fig1_plan(args, spec)  # None: skipped, with the reason in skipped
    plan, skipped = [], []
    for stem, wanted in (("fig3_objectives", F.FIG3), ("fig4_optimisers", F.FIG4)):
        if any(n in names for n in wanted[:-1]):
            plan.append(stem)
        else:
            skipped.append((stem, f"none of {', '.join(wanted[:-1])} is in the sweep"))
    plan += ["all_formulations", "entropy_cdf"]
    if isinstance(fig1, str):
        skipped.append(("fig1_paths", fig1))
    else:
        plan.append("fig1_paths")
    owner = sweep_owner(out, figures=False)
    if owner is not None:
        raise ValueError(
            f"--out {str(out)!r} is the {owner[1]} of the sweep folder {str(owner[0])!r}; "
            "choose another folder"
        )
    for stem in plan:  # e.g. a folder in the way of a figure file
        for fmt in F.FORMATS:
            check_output_path(out / f"{stem}.{fmt}", "--out")
    # ---- the work
    if not (src / "summary.csv").exists() or not (src / "entropy_cdf.csv").exists():
        with exclusive_lock(src / LOCK_NAME, f"DIR {str(src)!r}"):
            summarise(src)
    summary = read_summary_csv(src / "summary.csv")
    drawn = F.in_summary(summary, names)
    written = []
    if "fig3_objectives" in plan:
        written += F.fig3_objectives(summary, out / "fig3_objectives")
    if "fig4_optimisers" in plan:
        written += F.fig4_optimisers(summary, out / "fig4_optimisers")
    if drawn:
        written += F.metric_bands(
            summary, drawn, out / "all_formulations", "All formulations: means and 95 % bands"
        )
    else:
        skipped.append(("all_formulations", "the summary holds no formulation"))
    if _has_rows(src / "entropy_cdf.csv"):
        written += F.entropy_cdf_figure(src / "entropy_cdf.csv", out / "entropy_cdf")
    else:
        skipped.append(("entropy_cdf", "no finished trial (entropy_cdf.csv holds no rows)"))
    if not isinstance(fig1, str):
        written += _fig1(spec, *fig1, out / "fig1_paths")
    print("wrote " + (", ".join(str(p) for p in written) or "no figure"))
    for stem, why in skipped:
        print(f"skipped {stem}: {why}")
    return 0


def _has_rows(csv_path) -> bool:
    with open(csv_path) as fh:
        fh.readline()  # the header
        return bool(fh.readline().strip())


def _fig1_plan(args, spec):
    """``(formulation, seed)`` of Fig. 1, or the reason it is skipped (a string);
    ``ValueError`` for a bad option."""
    from ipp_opt.experiments.figures import REFERENCE
    from ipp_opt.experiments.sweep import MAX_SEED, parse_formulations

    if args.no_fig1:
        options = (("--fig1-seed", args.fig1_seed), ("--fig1-formulation", args.fig1_formulation))
        given = [o for o, v in options if v is not None]
        if given:
            raise ValueError(f"{', '.join(given)} cannot go with --no-fig1")
        return "--no-fig1"
    if args.fig1_seed is not None and not 0 <= args.fig1_seed <= MAX_SEED:
        raise ValueError(f"--fig1-seed must lie in [0, 2^63 - 1], got {args.fig1_seed}")
    adaptive = [n for n in spec.formulations if n != REFERENCE]
    if args.fig1_formulation is not None:
        name = args.fig1_formulation
        if name not in spec.formulations:  # a label of the sweep (a file's too) is known
            try:
                (name,) = parse_formulations([name])
            except ValueError as exc:
                raise ValueError(f"--fig1-formulation: {exc}") from None
        if name == REFERENCE:
            raise ValueError(
                f"--fig1-formulation must be an adaptive planner, not {REFERENCE!r} (Fig. 1 "
                "draws it beside the lawnmower)"
            )
    elif adaptive:
        name = "time-varying-global" if "time-varying-global" in adaptive else adaptive[0]
    else:
        return f"the sweep has no formulation besides the {REFERENCE} (see --fig1-formulation)"
    seed = spec.seeds[0] if args.fig1_seed is None else args.fig1_seed
    return name, seed


def _fig1(spec, name, seed, stem):
    import formulations
    from ipp_opt.experiments.figures import REFERENCE, fig1_paths
    from ipp_opt.planning.mission import run_mission

    scenario = spec.scenario
    # a label of the sweep flies as the sweep flew it (a formulation file's too)
    planner = spec.formulation(name) if name in spec.formulations else formulations.get(name)
    results = [
        run_mission(scenario, formulations.get(REFERENCE), seed=seed),
        run_mission(scenario, planner, seed=seed),
    ]
    return fig1_paths(results, scenario, stem)
