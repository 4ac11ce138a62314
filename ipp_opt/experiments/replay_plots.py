"""Figures of a mission's replay (``replay.npz``, :mod:`ipp_opt.experiments.replay`): the
seed paper's Fig. 2 for one replan — the lattice, the greedy plan before and the plan after
optimisation — and an animation of the whole mission (the belief, the image footprints,
the plans and the path over time).

matplotlib is imported inside the functions only (object-oriented API, no pyplot).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_target
from ipp_opt.experiments.plots import draw_field, map_cmap, masked_map, probability

STYLE = {
    "lattice": {
        "color": "0.8",
        "edgecolors": "0.3",
        "linewidths": 0.4,
        "s": 9,
        "label": "lattice viewpoints",
    },
    "greedy": {"color": "tab:orange", "ls": "--", "marker": "o", "ms": 4, "lw": 1.4},
    "optimised": {"color": "tab:red", "ls": "-", "marker": "s", "ms": 4, "lw": 1.6},
    "flown": {"color": "black", "lw": 1.0},
}
ANIMATION_FORMATS = (".gif", ".mp4")
FIG2_DPI = 150


def pick_replan(replay, replan: int | None, option: str = "replan") -> int:
    """The replan Fig. 2 draws: ``replan`` (0-based, checked), or by default the first
    where CMA-ES changed the plan (the first replan if none did)."""
    k = replay.n_replans
    if replan is None:
        first = replay.first_changed()
        return 0 if first is None else first
    if isinstance(replan, bool) or int(replan) != replan or not 0 <= replan < k:
        raise ValueError(f"{option} must be a replan index from 0 to {k - 1}, got {replan!r}")
    return int(replan)


def fig2_figure(replay, scenario, k: int):
    """Fig. 2 for replan ``k`` as a :class:`matplotlib.figure.Figure`: left, in 3-D,
    the lattice, the greedy and the optimised viewpoints and the piece flown; right, the
    same from above over the map (P(weed)) before the replan."""
    from matplotlib.figure import Figure

    f = scenario.field
    start = replay.pieces[k](0.0)
    fig = Figure(figsize=(12.0, 5.4), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax = fig.add_subplot(1, 2, 2)
    ax.imshow(
        masked_map(probability(replay.belief[k]), f),
        origin="lower",
        extent=(0, f.size_x, 0, f.size_y),
        cmap=map_cmap("viridis"),
        vmin=0.0,
        vmax=1.0,
    )
    draw_field(ax, f, legend=False)
    lat = replay.lattice[k]
    if lat is not None:
        ax3.scatter(lat[:, 0], lat[:, 1], lat[:, 2], depthshade=False, **STYLE["lattice"])
        ax.scatter(lat[:, 0], lat[:, 1], **STYLE["lattice"])
    for name, label in (("greedy", "greedy (before CMA-ES)"), ("optimised", "after CMA-ES")):
        w = getattr(replay, name)[k]
        if w is None:
            continue
        pts = np.vstack([start, w])
        ax3.plot(pts[:, 0], pts[:, 1], pts[:, 2], label=label, **STYLE[name])
        ax.plot(pts[:, 0], pts[:, 1], label=label, **STYLE[name])
    _, p, _, _ = replay.pieces[k].sample(5.0)
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], label="flown", **STYLE["flown"])
    ax.plot(p[:, 0], p[:, 1], **STYLE["flown"])
    for a in (ax3, ax):
        a.plot(*(start[:3] if a is ax3 else start[:2]), "k^", ms=8)
    ax3.set(xlim=(0, f.size_x), ylim=(0, f.size_y), xlabel="x (m)", ylabel="y (m)")
    ax3.set_zlabel("altitude (m)")
    ax.set(xlim=(0, f.size_x), ylim=(0, f.size_y), xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax3.legend(loc="upper left", fontsize=8)
    fig.suptitle(
        f"{replay.formulation}, replan {k} at t = {replay.t[k]:.1f} s: flew {replay.path[k]} "
        "(map: P(weed) before the replan)"
    )
    return fig


def fig2_replan(replay, scenario, stem, replan: int | None = None) -> list[Path]:
    """Write Fig. 2 for ``replan`` (default :func:`pick_replan`) as ``stem.png`` and
    ``stem.pdf``; returns the paths."""
    from ipp_opt.experiments.figures import save

    return save(fig2_figure(replay, scenario, pick_replan(replay, replan)), stem)


def check_animation_path(out) -> Path:
    """``out`` if its suffix is one :func:`animate` writes and its writer is here
    (mp4 needs ffmpeg); ``ValueError`` naming ``--out`` otherwise."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise ValueError(
            f"--out {str(out)!r} must end in .gif or .mp4 (the format), got {suffix or 'none'!r}"
        )
    if suffix == ".mp4":
        from matplotlib import animation

        if not animation.writers.is_available("ffmpeg"):
            raise ValueError(
                f"--out {str(out)!r}: an .mp4 needs ffmpeg, which is not installed here; "
                "write a .gif instead (--out replay.gif)"
            )
    return out


def frame_images(replay, every: int) -> np.ndarray:
    """The image indices the animation draws a frame after: every ``every``-th image,
    and the last one."""
    n = len(replay.images)
    idx = np.arange(0, n, every)
    return idx if n == 0 or idx[-1] == n - 1 else np.append(idx, n - 1)


def animate(replay, scenario, out, fps: float = 4.0, every: int = 1, dpi: int = 72) -> int:
    """Write the mission as an animation to ``out`` (.gif with Pillow, .mp4 with ffmpeg),
    atomically: a frame after every ``every``-th image (and the last), showing the map
    (P(weed), replaying the images' increments on the scenario's prior), the footprint of
    the image, the path flown so far, and the current replan's lattice, greedy and
    optimised plans. Returns the number of frames."""
    from matplotlib import animation

    out = check_animation_path(out)
    frames = frame_images(replay, every)
    fig, draw = _animation_figure(replay, scenario)
    writer = (
        animation.PillowWriter(fps=fps)
        if out.suffix.lower() == ".gif"
        else animation.FFMpegWriter(fps=fps)
    )
    anim = animation.FuncAnimation(fig, draw, frames=list(frames), blit=False, repeat=False)
    with atomic_target(out, "--out") as tmp:
        named = tmp.with_name(tmp.name + out.suffix)  # the writers pick the format by suffix
        try:
            anim.save(named, writer=writer, dpi=dpi)
            os.replace(named, tmp)
        finally:
            with contextlib.suppress(OSError):
                named.unlink()
    return len(frames)


def _animation_figure(replay, scenario):
    """The animation's figure and its ``draw(image_index)`` function."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    f = scenario.field
    grid = scenario.belief()
    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    shown = ax.imshow(
        masked_map(probability(grid.logodds), f),
        origin="lower",
        extent=(0, f.size_x, 0, f.size_y),
        cmap=map_cmap("viridis"),
        vmin=0.0,
        vmax=1.0,
    )
    fig.colorbar(shown, ax=ax, shrink=0.8, label="P(weed)")
    draw_field(ax, f, legend=False)
    ax.set(xlim=(0, f.size_x), ylim=(0, f.size_y), xlabel="x (m)", ylabel="y (m)", aspect="equal")
    lattice = ax.scatter([], [], **STYLE["lattice"])
    greedy = ax.plot([], [], label="greedy", **STYLE["greedy"])[0]
    optimised = ax.plot([], [], label="after CMA-ES", **STYLE["optimised"])[0]
    path = ax.plot([], [], label="flown", **STYLE["flown"])[0]
    uav = ax.plot([], [], "w^", mec="black", ms=9)[0]
    footprint = Rectangle((0, 0), 0, 0, fill=False, ec="white", lw=1.5)
    ax.add_patch(footprint)
    ax.legend(loc="upper right", fontsize=7)
    traj = replay.trajectory()
    state = {"applied": 0}

    def draw(i: int):
        t = float(replay.images[i, 0])
        replay_images(replay, grid, state, i + 1)
        shown.set_data(masked_map(probability(grid.logodds), f))
        k = max(int(np.searchsorted(replay.t, t + 1e-9, side="right")) - 1, 0)
        start = replay.pieces[k](0.0)
        lat = replay.lattice[k]
        lattice.set_offsets(np.zeros((0, 2)) if lat is None else lat[:, :2])
        for line, name in ((greedy, "greedy"), (optimised, "optimised")):
            w = getattr(replay, name)[k]
            pts = np.zeros((0, 3)) if w is None else np.vstack([start, w])
            line.set_data(pts[:, 0], pts[:, 1])
        ts = np.linspace(0.0, min(t, traj.duration), max(2, int(t * 2) + 2))
        p = traj(ts)
        path.set_data(p[:, 0], p[:, 1])
        uav.set_data([p[-1, 0]], [p[-1, 1]])
        iy0, iy1, ix0, ix1 = (int(v) for v in replay.image_window[i])
        c = replay.cell_size_m
        footprint.set_bounds(ix0 * c, iy0 * c, (ix1 - ix0) * c, (iy1 - iy0) * c)
        ax.set_title(
            f"{replay.formulation}: t = {t:.0f} s, image {i + 1}, replan {k} ({replay.path[k]})"
        )
        return ()

    return fig, draw


def replay_images(replay, grid, state: dict, n: int) -> None:
    """Bring ``grid`` to the map after the first ``n`` images (``state["applied"]``
    counts those applied so far)."""
    from ipp_opt.sensor import Measurement

    for j in range(state["applied"], n):
        w = tuple(int(v) for v in replay.image_window[j])
        grid.apply(Measurement(w, replay.image_logodds[j], 1.0))
    state["applied"] = max(state["applied"], n)
