"""The seed paper's figures from a sweep (and Fig. 1 from two missions).

- :func:`fig1_paths`: lawnmower and adaptive paths over their final maps side by side,
  with entropy against time (seed Fig. 1); on a polygon field the cells outside the
  boundary are grey and the boundary and no-fly zones are drawn
  (:func:`ipp_opt.experiments.plots.draw_field`).
- :func:`fig3_objectives`: the objectives with local CMA-ES — entropy,
  classification rate and F1 against time, means with 95 % bands (seed Fig. 3).
- :func:`fig4_optimisers`: none / local / global CMA-ES for the time-varying objective
  (seed Fig. 4).
- :func:`entropy_cdf_figure`: the CDF of entropy over a time histogram per formulation.
- :func:`paths_figure`: Fig. 1's figure, returned rather than saved (for other uses,
  e.g. ``examples/polygon_field.py``).

Each writes ``<stem>.png`` and ``<stem>.pdf`` atomically (a temporary name in the same
folder, then ``os.replace``) and returns the paths.  matplotlib is imported inside the
functions only, through the object-oriented :class:`matplotlib.figure.Figure` API (no
pyplot state, no backend switch).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_target

FORMATS = ("png", "pdf")
DPI = 150  # raster resolution of the PNGs: sharp on screen, small files
REFERENCE = "lawnmower"
FIG3 = ("information-local", "classification-local", "time-varying-local", REFERENCE)
FIG4 = ("time-varying-none", "time-varying-local", "time-varying-global", REFERENCE)
# the files ``ipp-opt figures`` writes, each as every one of FORMATS
STEMS = ("fig1_paths", "fig3_objectives", "fig4_optimisers", "all_formulations", "entropy_cdf")
PANELS = (
    ("entropy_bits", "map entropy [bits]"),
    ("classification_rate", "classification rate"),
    ("f1", "mean F1"),
)
# the seed paper's colours: information blue, classification red, time-varying yellow
COLOURS = {
    "information-local": "tab:blue",
    "classification-local": "tab:red",
    "time-varying-local": "goldenrod",
    "time-varying-none": "tab:purple",
    "time-varying-global": "tab:green",
    REFERENCE: "0.35",
}
BAND_ALPHA = 0.2  # the paper's "thin shaded regions"


def _figure(**kwargs):
    from matplotlib.figure import Figure

    return Figure(layout="constrained", **kwargs)


def save(fig, stem) -> list[Path]:
    """Write ``fig`` as ``stem.png`` and ``stem.pdf`` atomically; returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in FORMATS:
        path = stem.with_name(f"{stem.name}.{fmt}")
        with atomic_target(path) as tmp:  # a temporary sibling, renamed over the target
            fig.savefig(tmp, format=fmt, dpi=DPI)
        paths.append(path)
    return paths


def _colour(name: str, i: int) -> str:
    return COLOURS.get(name, f"C{i % 10}")


def metric_bands(summary: dict, names, stem, title: str, panels=PANELS) -> list[Path]:
    """Means and 95 % bands against time of ``names`` for each of ``panels``.

    ``summary``: :func:`ipp_opt.experiments.stats.read_summary_csv`'s mapping
    (formulation, metric) -> columns ``t`` (s), ``mean``, ``ci_low``, ``ci_high``, ``n``.
    """
    asked = list(names)
    names = [n for n in asked if (n, panels[0][0]) in summary]
    if not names:
        raise ValueError(f"none of the formulations {', '.join(asked)} is in the summary")
    fig = _figure(figsize=(4.2 * len(panels), 3.6))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (metric, label) in zip(axes, panels, strict=True):
        for i, name in enumerate(names):
            d = summary.get((name, metric))
            if d is None:
                continue
            style = "--" if name == REFERENCE else "-"
            colour = _colour(name, i)
            n = int(d["n"].min()) if len(d["n"]) else 0
            ax.plot(d["t"], d["mean"], style, color=colour, lw=1.6, label=f"{name} (n={n})")
            ax.fill_between(d["t"], d["ci_low"], d["ci_high"], color=colour, alpha=BAND_ALPHA, lw=0)
        ax.set(xlabel="time [s]", ylabel=label)
        if metric != "entropy_bits":
            ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    return save(fig, stem)


# how the figures' titles name each configuration
OBJECTIVE_WORDS = {
    "information-local": "information",
    "classification-local": "classification",
    "time-varying-local": "time-varying",
}
OPTIMISER_WORDS = {
    "time-varying-none": "no",
    "time-varying-local": "local",
    "time-varying-global": "global",
}


def _joined(words) -> str:
    """``"a"``, ``"a and b"``, ``"a, b and c"``."""
    words = list(words)
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def in_summary(summary: dict, names) -> list[str]:
    """The ``names`` that have rows in ``summary`` (in that order)."""
    return [n for n in names if (n, PANELS[0][0]) in summary]


def fig3_title(present) -> str:
    """Fig. 3's title, naming only the configurations in ``present``."""
    words = [OBJECTIVE_WORDS[n] for n in FIG3 if n in present and n in OBJECTIVE_WORDS]
    if not words:
        raise ValueError(f"none of {', '.join(FIG3[:-1])} is in the sweep")
    title = f"{_joined(words).capitalize()} objective{'s' if len(words) > 1 else ''}"
    title += " with local CMA-ES"
    if REFERENCE in present:
        title += f" and the {REFERENCE}"
    return title + ": means and 95 % confidence bands"


def fig4_title(present) -> str:
    """Fig. 4's title, naming only the configurations in ``present``."""
    words = [OPTIMISER_WORDS[n] for n in FIG4 if n in present and n in OPTIMISER_WORDS]
    if not words:
        raise ValueError(f"none of {', '.join(FIG4[:-1])} is in the sweep")
    title = f"Time-varying objective: {_joined(words)} CMA-ES"
    if REFERENCE in present:
        title += f" and the {REFERENCE}"
    return title + " (95 % bands)"


def fig3_objectives(summary: dict, stem) -> list[Path]:
    """Seed Fig. 3: the viewpoint objectives with local CMA-ES (and the lawnmower); the
    title names only those in ``summary``."""
    return metric_bands(summary, FIG3, stem, fig3_title(in_summary(summary, FIG3)))


def fig4_optimisers(summary: dict, stem) -> list[Path]:
    """Seed Fig. 4: no / local / global CMA-ES with the time-varying objective; the
    title names only those in ``summary``."""
    return metric_bands(summary, FIG4, stem, fig4_title(in_summary(summary, FIG4)))


def entropy_cdf_figure(cdf_csv, stem) -> list[Path]:
    """Per formulation, the CDF of entropy over a time histogram: the colour at
    (t, e) is the fraction of trials whose map entropy at time t is at most e; the
    contours mark 5 %, 50 % and 95 %.  ``cdf_csv``: a sweep's ``entropy_cdf.csv``."""
    import csv

    data: dict[str, list] = {}
    with open(cdf_csv, newline="") as fh:
        for row in csv.DictReader(fh):
            data.setdefault(row["formulation"], []).append(
                (float(row["t"]), float(row["entropy_bits"]), float(row["cdf"]))
            )
    if not data:
        raise ValueError(f"{cdf_csv} holds no rows")
    n = len(data)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig = _figure(figsize=(4.0 * cols, 3.3 * rows))
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True).ravel()
    mesh = None
    for ax, (name, values) in zip(axes, data.items(), strict=False):
        a = np.array(values)
        ts, es = np.unique(a[:, 0]), np.unique(a[:, 1])
        cdf = a[np.lexsort((a[:, 1], a[:, 0])), 2].reshape(len(ts), len(es)).T  # (E, T)
        mesh = ax.pcolormesh(ts, es, cdf, cmap="magma", vmin=0, vmax=1, shading="nearest")
        ax.contour(ts, es, cdf, levels=(0.05, 0.5, 0.95), colors="w", linewidths=0.8)
        ax.set(title=name, xlabel="time [s]", ylabel="map entropy [bits]")
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.colorbar(mesh, ax=list(axes[:n]), label="fraction of trials at or below")
    fig.suptitle("CDF of map entropy over time (contours: 5 %, 50 %, 95 %)")
    return save(fig, stem)


def fig1_paths(results, scenario, stem) -> list[Path]:
    """Seed Fig. 1: each mission's path and images (colour: altitude) over its final
    P(weed) map, side by side, and entropy against time.

    ``results``: :class:`~ipp_opt.planning.mission.MissionResult` s on the same seed
    (e.g. the lawnmower and an adaptive planner); ``scenario``: the one they flew.
    """
    return save(paths_figure(results, scenario), stem)


def paths_numbers(results, f1: bool = False) -> dict:
    """The numbers :func:`paths_figure` prints, as plain JSON-ready values: the seed and,
    per mission (in order), its formulation, final map entropy (bits) and, with ``f1``,
    final F1.  The figure's titles are formatted from this (:func:`panel_title`), so a
    test can recompute the numbers of a drawn figure with the code."""
    missions = []
    for r in results:
        m = {"formulation": r.formulation, "entropy_bits": float(r.final.entropy_bits)}
        if f1:
            m["f1"] = float(r.final.f1)
        missions.append(m)
    return {"seed": int(results[0].seed), "missions": missions}


def panel_title(mission: dict) -> str:
    """A path panel's title from one entry of :func:`paths_numbers`' ``missions``."""
    title = f"{mission['formulation']}: {mission['entropy_bits']:.0f} bits"
    if "f1" in mission:
        title += f", F1 {mission['f1']:.2f}"
    return title


def _path_panel(ax, r, scenario, norm, title: str):
    """One mission over its final map: P(weed), the true weed cells, the path and the
    images coloured by altitude (``norm``); returns the path's LineCollection."""
    from matplotlib.collections import LineCollection

    from ipp_opt.experiments.plots import (
        ALTITUDE_CMAP,
        draw_field,
        map_cmap,
        masked_map,
        probability,
    )

    f = scenario.field
    xs, ys = f.cell_centres()
    prob = masked_map(probability(r.logodds), f)
    ax.imshow(prob, origin="lower", extent=(0, f.size_x, 0, f.size_y), cmap=map_cmap("Greens"),
              vmin=0, vmax=1)  # fmt: skip
    draw_field(ax, f)
    wy, wx = np.nonzero(r.truth)
    ax.scatter(xs[wx], ys[wy], s=6, marker="s", facecolors="none", edgecolors="k",
               linewidths=0.4, label="true weed cells")  # fmt: skip
    _, p, _, _ = r.trajectory.sample(5.0)
    seg = np.stack([p[:-1, :2], p[1:, :2]], axis=1)
    line = LineCollection(seg, cmap=ALTITUDE_CMAP, norm=norm, linewidths=1.6, zorder=4)
    line.set_array(0.5 * (p[:-1, 2] + p[1:, 2]))
    ax.add_collection(line)
    im = r.images
    ax.scatter(im[:, 1], im[:, 2], c=im[:, 3], cmap=ALTITUDE_CMAP, norm=norm, s=16, edgecolors="k",
               linewidths=0.5, label="images (colour: altitude)", zorder=5)  # fmt: skip
    ax.set(xlim=(0, f.size_x), ylim=(0, f.size_y), xlabel="x [m]", ylabel="y [m]", title=title,
           aspect="equal")  # fmt: skip
    return line


def paths_figure(results, scenario, f1: bool = False):
    """The figure of :func:`fig1_paths`, returned (not saved): one panel per mission
    (path and images coloured by altitude on one scale with one colour bar, final
    P(weed); on a polygon field the cells outside the boundary grey, the boundary
    outlined and the no-fly zones hatched red) and entropy against time as steps (it
    changes only at images).  The legend sits below the panels.  ``f1``: put the final F1
    in each panel's title too.  The titles' numbers are :func:`paths_numbers`'.
    """
    from ipp_opt.experiments.plots import STEP, altitude_norm

    k = len(results)
    fig = _figure(figsize=(4.3 * k + 4.6, 4.6))
    axes = fig.subplots(1, k + 1, gridspec_kw={"width_ratios": [1.0] * k + [1.15]})
    norm = altitude_norm(scenario)
    numbers = paths_numbers(results, f1=f1)["missions"]
    line = None
    for ax, r, m in zip(axes[:k], results, numbers, strict=True):
        line = _path_panel(ax, r, scenario, norm, panel_title(m))
    fig.colorbar(line, ax=list(axes[:k]), shrink=0.8, label="altitude [m] (path and images)")
    ax = axes[k]
    for i, r in enumerate(results):
        s = r.series()
        style = "--" if r.formulation == REFERENCE else "-"
        ax.plot(s["t"], s["entropy_bits"], style, color=_colour(r.formulation, i),
                label=r.formulation, **STEP)  # fmt: skip
    ax.set(xlabel="time [s]", ylabel="map entropy [bits]", title=f"seed {results[0].seed}")
    ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    curves, names = ax.get_legend_handles_labels()
    fig.legend(handles + curves, labels + names, loc="outside lower center",
               ncol=len(labels) + len(names), fontsize=8, frameon=False)  # fmt: skip
    return fig
