"""``ipp-opt compare``: paired differences between formulations of finished sweeps."""

from __future__ import annotations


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
        "--times", default="50,100,200,300", help="seconds to report (default %(default)s)"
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


def run(args) -> int:
    from ipp_opt._files import atomic_write_text
    from ipp_opt.experiments.compare import never_worse_markdown, paired_curves, paired_markdown
    from ipp_opt.experiments.stats import METRICS

    if args.metric not in METRICS:
        raise ValueError(f"--metric must be one of {', '.join(METRICS)}, got {args.metric!r}")
    try:
        times = [float(t) for t in args.times.split(",") if t.strip()]
    except ValueError:
        raise ValueError(f"--times must be comma-separated seconds, got {args.times!r}") from None
    names = None
    if args.formulations:
        names = [n for n in args.formulations.split(",") if n]
        if args.baseline not in names:
            names.append(args.baseline)
    pc = paired_curves(args.dirs, names, args.metric)
    text = paired_markdown(pc, args.baseline, times)
    if args.never_worse_from is not None:
        text += "\n" + never_worse_markdown(pc, args.baseline, args.never_worse_from)
    print(text, end="")
    if args.out:
        atomic_write_text(args.out, text)
    if args.plot:
        from ipp_opt.experiments.plots import paired_figure

        paired_figure(pc, args.baseline, args.plot)
    return 0
