"""``ipp-opt replay DIR --out replay.gif``: animate what the planner did in a mission
folder (its ``replay.npz``): the belief, the image footprints, the plans and the path over
time.  The animation is written atomically, never inside the mission folder (which holds
only what ``ipp-opt mission`` wrote)."""

from __future__ import annotations

import json
import math
from pathlib import Path

MAX_FPS = 60.0
MAX_DPI = 300


def register(subparsers):
    p = subparsers.add_parser(
        "replay",
        help="animate a mission folder's replans (belief, footprints, plans) as .gif or .mp4",
        description="Animate the mission in DIR (a folder written by `ipp-opt mission`, "
        "with its replay.npz): the map's P(weed), each image's footprint, the path flown "
        "and each replan's lattice, greedy and optimised plans, one frame after every "
        "--every-th image. A .gif needs only Pillow; an .mp4 needs ffmpeg.",
    )
    p.add_argument("dir", metavar="DIR", help="a mission folder (see `ipp-opt mission`)")
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.gif|FILE.mp4",
        help="the animation to write (outside DIR); its suffix picks the format",
    )
    p.add_argument("--fps", type=float, default=4.0, help="frames per second (default 4)")
    p.add_argument(
        "--every", type=int, default=1, help="a frame after every N-th image (default 1)"
    )
    p.add_argument("--dpi", type=int, default=72, help="frame resolution (default 72)")
    p.set_defaults(func=run)


def check_options(args) -> None:
    if not (math.isfinite(args.fps) and 0 < args.fps <= MAX_FPS):
        raise ValueError(f"--fps must lie in (0, {MAX_FPS:g}], got {args.fps:g}")
    if args.every < 1:
        raise ValueError(f"--every must be an integer >= 1, got {args.every}")
    if not 10 <= args.dpi <= MAX_DPI:
        raise ValueError(f"--dpi must lie in [10, {MAX_DPI}], got {args.dpi}")


def read_mission(folder_text: str, option: str = "DIR"):
    """``(replay, scenario)`` of the mission folder ``folder_text``; ``ValueError`` naming
    ``option`` if it is not one with a replay and a scenario record."""
    from ipp_opt.experiments.replay import REPLAY_FILE, read_replay
    from ipp_opt.experiments.results import scenario_of

    folder = Path(folder_text)
    if not folder.is_dir():
        raise ValueError(f"{option} {folder_text!r} is not a folder")
    if not (folder / REPLAY_FILE).is_file():
        raise ValueError(
            f"{option} {folder_text!r} holds no {REPLAY_FILE}: not a mission folder of this "
            "version of ipp-opt mission (fly the mission again)"
        )
    replay = read_replay(folder / REPLAY_FILE)
    try:
        with open(folder / "summary.json", encoding="utf-8") as fh:
            scenario = scenario_of(json.load(fh))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{option} {folder_text!r}: summary.json: {exc}") from None
    if scenario.field.shape != replay.belief.shape[1:]:
        raise ValueError(
            f"{option} {folder_text!r}: replay.npz's maps {replay.belief.shape[1:]} do not "
            f"match summary.json's field {scenario.field.shape}"
        )
    return replay, scenario


def outside(folder_text: str, out: Path, option: str = "--out") -> None:
    """Refuse an output inside the mission folder (its files are only the mission's)."""
    folder = Path(folder_text).resolve()
    target = out.resolve()
    if target == folder or folder in target.parents:
        raise ValueError(
            f"{option} {str(out)!r} lies inside the mission folder {folder_text!r}, which "
            "holds only what ipp-opt mission wrote; write it elsewhere"
        )


def run(args) -> int:
    from ipp_opt.experiments.replay_plots import animate, check_animation_path

    check_options(args)
    out = check_animation_path(args.out)
    outside(args.dir, out)
    replay, scenario = read_mission(args.dir)
    if len(replay.images) == 0:
        raise ValueError(f"DIR {args.dir!r}: the mission took no image; nothing to animate")
    frames = animate(replay, scenario, out, fps=args.fps, every=args.every, dpi=args.dpi)
    print(
        f"wrote {out}: {frames} frames at {args.fps:g} fps, {replay.n_replans} replans of "
        f"{replay.formulation} seed {replay.seed}"
    )
    return 0


def is_mission_folder(folder_text: str) -> bool:
    """Whether ``folder_text`` is a mission folder with a replay (``ipp-opt figures``
    then draws Fig. 2 from it)."""
    from ipp_opt.experiments.replay import REPLAY_FILE

    return (Path(folder_text) / REPLAY_FILE).is_file()


def mission_figures(args) -> int:
    """``ipp-opt figures MISSION_DIR``: the seed paper's Fig. 2 (the lattice, the greedy
    plan and the plan after CMA-ES at one replan, ``--fig2-replan``, default the first
    where CMA-ES changed the plan) as ``fig2_replan.png`` and ``.pdf`` under ``--out``
    (default: ``NAME-figures`` beside the mission folder)."""
    from ipp_opt._files import check_output_path
    from ipp_opt.experiments.figures import FORMATS
    from ipp_opt.experiments.replay_plots import fig2_replan, pick_replan

    sweep_only = ("fig1_seed", "fig1_formulation")
    given = [f"--{o.replace('_', '-')}" for o in sweep_only if getattr(args, o, None) is not None]
    if given or getattr(args, "no_fig1", False):
        raise ValueError(
            f"{', '.join(given) or '--no-fig1'}: Fig. 1 is drawn from a sweep folder; "
            f"DIR {args.dir!r} is a mission folder (Fig. 2 only)"
        )
    if args.out is not None and not args.out.strip():
        raise ValueError(f"--out must name a folder, got {args.out!r}")
    folder = Path(args.dir)
    out = (
        Path(args.out)
        if args.out
        else folder.resolve().with_name(f"{folder.resolve().name}-figures")
    )
    outside(args.dir, out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    replay, scenario = read_mission(args.dir)
    k = pick_replan(replay, getattr(args, "fig2_replan", None), "--fig2-replan")
    for fmt in FORMATS:
        check_output_path(out / f"fig2_replan.{fmt}", "--out")
    written = fig2_replan(replay, scenario, out / "fig2_replan", k)
    print(f"wrote {', '.join(str(p) for p in written)} (replan {k} at t = {replay.t[k]:.1f} s)")
    return 0
