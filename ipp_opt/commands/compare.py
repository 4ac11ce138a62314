"""``ipp-opt compare``: paired differences between formulations of finished sweeps."""

from __future__ import annotations

DEFAULT_TIMES = (50.0, 100.0, 200.0, 300.0)  # s: the seed paper's 300 s mission


def register(subparsers):
    p = subparsers.add_parser(
        "compare",
        help="compare formulations paired by seed across sweep folders",
        description="Read the trial files of one or more sweep folders (same scenario), keep "
        "the seeds every compared formulation finished, and print per time the mean "
        "difference to --baseline of a metric with its 95 %% t-interval, the mean ratio and "
        "the share of fields where each formulation is better.",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep folders")
    p.add_argument("--baseline", required=True, help="the formulation to compare against")
    p.add_argument(
        "--formulations", default=None, help="comma-separated names (default: all found)"
    )
    p.add_argument(
        "--metric",
        default="entropy_bits",
        help="entropy_bits, classification_rate, precision, recall, f1 or f2 (default %(default)s)",
    )
    p.add_argument(
        "--times",
        default=None,
        help="seconds to report, each in [0, budget] (default: those of "
        f"{','.join(f'{t:g}' for t in DEFAULT_TIMES)} within the budget, and the budget)",
    )
    p.add_argument(
        "--never-worse-from",
        type=float,
        default=None,
        metavar="SECONDS",
        help="also list, per formulation, the times from SECONDS at which it is "
        "significantly worse than --baseline, with pointwise and with simultaneous "
        "(sup-t bootstrap) 95 %% bands",
    )
    p.add_argument("--out", default=None, help="also write the table to this markdown file")
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE",
        help="also draw the differences over time with 95 %% bands (PNG or PDF)",
    )
    p.set_defaults(func=run)


PLOT_FORMATS = ("png", "pdf")


def check_output(text, option: str):
    """``text`` as a :class:`Path` to write, or ``ValueError`` naming ``option``: a file
    name (not a folder), in a folder that exists, and no file a sweep folder owns
    (:func:`ipp_opt.experiments.sweep.sweep_owner`)."""
    from ipp_opt._files import check_output_path
    from ipp_opt.experiments.sweep import sweep_owner

    path = check_output_path(text, option)
    owner = sweep_owner(path)
    if owner is not None:
        raise ValueError(
            f"{option} {text!r} is the {owner[1]} of the sweep folder {str(owner[0])!r}; "
            "write elsewhere (a new name in that folder is fine)"
        )
    if not path.parent.is_dir():
        raise ValueError(f"{option} {text!r}: the folder {str(path.parent)!r} does not exist")
    return path


def parse_times(text: str) -> list[float]:
    """``--times``: comma-separated finite seconds, at least one."""
    import math

    try:
        times = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"--times must be comma-separated seconds, got {text!r}") from None
    if not times or not all(math.isfinite(t) for t in times):
        raise ValueError(f"--times must be comma-separated finite seconds, got {text!r}")
    return times


def run(args) -> int:
    import math

    from ipp_opt._files import atomic_target, atomic_write_text
    from ipp_opt.experiments.compare import never_worse_markdown, paired_curves, paired_markdown
    from ipp_opt.experiments.stats import METRICS

    # every option before any work or file
    if args.metric not in METRICS:
        raise ValueError(f"--metric must be one of {', '.join(METRICS)}, got {args.metric!r}")
    times = parse_times(args.times) if args.times is not None else None
    if args.never_worse_from is not None and not math.isfinite(args.never_worse_from):
        raise ValueError(f"--never-worse-from must be finite seconds, got {args.never_worse_from}")
    out = check_output(args.out, "--out") if args.out is not None else None
    plot = check_output(args.plot, "--plot") if args.plot is not None else None
    if plot is not None and plot.suffix.lower().lstrip(".") not in PLOT_FORMATS:
        raise ValueError(f"--plot must end in .png or .pdf, got {args.plot!r}")
    if out is not None and plot is not None and out.resolve() == plot.resolve():
        raise ValueError(f"--out and --plot name the same file {args.out!r}")
    names = None
    if args.formulations:
        names = [n for n in args.formulations.split(",") if n]
        if args.baseline not in names:
            names.append(args.baseline)
        if len(names) < 2:
            raise ValueError(
                f"--formulations {args.formulations!r} names no formulation besides "
                f"--baseline {args.baseline!r}"
            )
    pc = paired_curves(args.dirs, names, args.metric)
    budget = float(pc.grid[-1])
    if times is None:
        times = [t for t in DEFAULT_TIMES if t <= budget]
        times += [budget] if not times or times[-1] < budget else []
    for t in times:
        if not 0.0 <= t <= budget:
            raise ValueError(f"--times {t:g} s lies outside the mission, [0, {budget:g}] s")
    if args.never_worse_from is not None and not 0.0 <= args.never_worse_from <= budget:
        raise ValueError(
            f"--never-worse-from {args.never_worse_from:g} s lies outside the mission, "
            f"[0, {budget:g}] s"
        )
    if args.baseline in pc.values and len(pc.values) < 2:
        raise ValueError(
            f"{', '.join(map(str, args.dirs))} hold no formulation besides --baseline "
            f"{args.baseline!r} to compare"
        )
    text = paired_markdown(pc, args.baseline, times)
    if args.never_worse_from is not None:
        text += "\n" + never_worse_markdown(pc, args.baseline, args.never_worse_from)
    print(text, end="")
    if out is not None:
        atomic_write_text(out, text)
    if plot is not None:
        from matplotlib import rc_context

        from ipp_opt.experiments.plots import paired_figure

        fmt = plot.suffix.lower().lstrip(".")
        with atomic_target(plot) as tmp, open(tmp, "wb") as fh, rc_context({"savefig.format": fmt}):
            paired_figure(pc, args.baseline, fh)  # written whole, or not at all
    return 0
