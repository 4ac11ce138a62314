"""The sensor model at a glance (the figure of docs/sensor_model.md).

Four panels against altitude, for the default scenario (or any ``Scenario``):

1. the classifier's P(z = weed | weed, h) and P(z = weed | non-weed, h), with the
   points the default quadratics are fitted through;
2. the footprint's side and the number of cells one image sees;
3. the log-odds one image adds (hit / miss) and the ML threshold l*(h);
4. the information one image brings on a fresh (p = 0.5) map: footprint cells x
   expected entropy drop per cell, for a noisy image (the mutual information) and
   for the maximum-likelihood image the planner simulates.

Run: ``python examples/sensor_figure.py [--out PATH]`` (default
``out/sensor_model.png``; ``--docs`` regenerates ``docs/figures/sensor_model.png`` and
the peaks it prints, ``sensor_model.json``);
prints the peaks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ipp_opt import Scenario


def _h2(p):
    """Binary entropy in bits."""
    p = np.clip(np.asarray(p, dtype=float), 1e-300, 1 - 1e-16)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def information_per_image(scenario: Scenario, altitudes):
    """Per-image information on a fresh map, from the field's centre.

    Parameters
    ----------
    scenario : Scenario
    altitudes : (N,) array, metres

    Returns
    -------
    dict of (N,) arrays: ``side`` (m, unclipped footprint side along x), ``cells``
    (cells seen from the field centre, clipped), ``expected_drop`` and ``ml_drop``
    (bits per fresh cell for a noisy / the ML image), ``expected_bits`` and
    ``ml_bits`` (bits per image: cells x drop) and ``smooth_bits`` (the footprint's
    clipped area in cells x expected drop: the trend without the cell steps).
    """
    h = np.asarray(altitudes, dtype=float)
    cam, field, clf = scenario.camera, scenario.field, scenario.classifier
    hx, hy = cam.half_extent(h)
    cx, cy = field.centre
    w = cam.windows(field, np.column_stack([np.full_like(h, cx), np.full_like(h, cy), h]))
    cells = (w[:, 1] - w[:, 0]) * (w[:, 3] - w[:, 2])
    tp, fp = clf.likelihoods(h)
    p_weed_seen = 0.5 * (tp + fp)  # P(z = weed) for a p = 0.5 cell
    post_hit = tp / (tp + fp)  # Bayes from 0.5
    post_miss = (1 - tp) / (2 - tp - fp)
    expected = 1.0 - (p_weed_seen * _h2(post_hit) + (1 - p_weed_seen) * _h2(post_miss))
    ml = 1.0 - np.where(p_weed_seen > 0.5, _h2(post_hit), _h2(post_miss))
    area_cells = (
        np.minimum(2 * hx, field.size_x) * np.minimum(2 * hy, field.size_y) / field.cell_size**2
    )
    return {
        "side": 2 * hx,
        "cells": cells,
        "expected_drop": expected,
        "ml_drop": ml,
        "expected_bits": cells * expected,
        "ml_bits": cells * ml,
        "smooth_bits": area_cells * expected,
    }


def sensor_figure(path, scenario: Scenario | None = None) -> dict:
    """Draw the four panels to ``path`` (PNG); return the peaks found."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenario = scenario or Scenario()
    clf, lim = scenario.classifier, scenario.limits
    h = np.linspace(lim.min_altitude, lim.max_altitude, 4401)  # 1 cm steps by default
    tp, fp = clf.likelihoods(h)
    hit, miss, thr = clf.ml_model(h)
    info = information_per_image(scenario, h)
    i_exp = int(np.argmax(info["expected_bits"]))
    i_ml = int(np.argmax(info["ml_bits"]))

    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    ax = axes[0, 0]
    ax.plot(h, tp, color="C2", label="P(z = weed | weed, h)  (true positive)")
    ax.plot(h, fp, color="C3", label="P(z = weed | non-weed, h)  (false positive)")
    for curve, colour, text_y in (
        (clf.true_positive, "C2", 0.72),
        (clf.false_positive, "C3", 0.28),
    ):
        if hasattr(curve, "heights"):
            ax.plot(curve.heights, curve.values, "o", color=colour, ms=5)
        sat = getattr(curve, "saturation_height", np.inf)
        if np.isfinite(sat) and sat <= lim.max_altitude:
            ax.axvline(sat, color=colour, ls=":", lw=1)
            ax.text(sat + 0.6, text_y, f"0.5 from\n{sat:.1f} m", color=colour, fontsize=8)
    ax.set(
        xlabel="altitude h (m)",
        ylabel="probability",
        ylim=(0, 1),
        title="classifier (dots: fitted points of the authors' code)",
    )
    ax.legend(loc="center left", fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    ax.plot(h, info["side"], color="C0", label="footprint side 2 h tan(FoV/2)")
    ax.axhline(scenario.field.size_x, color="C0", ls=":", lw=1)
    ax.text(2, scenario.field.size_x + 1, "field side", color="C0", fontsize=8)
    ax.plot([8.66], [float(info["side"][np.argmin(abs(h - 8.66))])], "o", color="C0")
    ax.annotate(
        "8.66 m -> 10 m", (8.66, 10), xytext=(10, -18), textcoords="offset points", fontsize=8
    )
    ax.set(xlabel="altitude h (m)", ylabel="side (m)", title="footprint")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(h, info["cells"], color="C1", lw=1, label="cells seen (field centre, clipped)")
    ax2.set_ylabel("cells per image", color="C1")
    lines = ax.get_lines()[:1] + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="lower right", fontsize=8)

    ax = axes[1, 0]
    ax.plot(h, hit, color="C2", label="l_hit = log(tp / fp)")
    ax.plot(h, miss, color="C3", label="l_miss = log((1 - tp) / (1 - fp))")
    ax.plot(
        h,
        np.clip(thr, -4, 4),
        color="k",
        ls="--",
        lw=1,
        label="ML threshold l*(h) (clipped to the plot)",
    )
    ax.axhline(0, color="grey", lw=0.5)
    ax.set(
        xlabel="altitude h (m)",
        ylabel="log-odds",
        ylim=(-4, 4),
        title="inverse sensor model (uniform prior)",
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    ax.plot(
        h,
        info["expected_bits"],
        color="C4",
        lw=1,
        label="noisy image (expected), cells seen from the centre",
    )
    ax.plot(h, info["ml_bits"], color="C5", lw=1, label="ML image (planner's simulation)")
    ax.plot(
        h,
        info["smooth_bits"],
        color="k",
        ls="--",
        lw=1,
        label="noisy image, footprint area / cell area",
    )
    ax.plot(h[i_exp], info["expected_bits"][i_exp], "o", color="C4")
    ax.plot(h[i_ml], info["ml_bits"][i_ml], "o", color="C5")
    arrow = {"arrowstyle": "-", "lw": 0.6}
    top = info["expected_bits"][i_exp]
    ax.annotate(
        f"peak {top:.0f} bits at {h[i_exp]:.1f} m",
        (h[i_exp], top),
        xytext=(h[i_exp] + 8, 0.98 * top),
        fontsize=8,
        color="C4",
        arrowprops={**arrow, "color": "C4"},
    )
    ax.annotate(
        f"peak {info['ml_bits'][i_ml]:.0f} bits at {h[i_ml]:.1f} m",
        (h[i_ml], info["ml_bits"][i_ml]),
        xytext=(h[i_ml] + 8, 0.86 * top),
        fontsize=8,
        color="C5",
        arrowprops={**arrow, "color": "C5"},
    )
    j = int(np.argmin(abs(h - 8.66)))
    ax.plot(h[j], info["expected_bits"][j], "s", color="grey", ms=4)
    ax.annotate(
        f"lawnmower 8.66 m: {info['expected_bits'][j]:.0f}",
        (h[j], info["expected_bits"][j]),
        xytext=(6, -12),
        textcoords="offset points",
        fontsize=8,
        color="grey",
    )
    ax.set(
        xlabel="altitude h (m)",
        ylabel="bits per image",
        title="information per image on a fresh map (cells x entropy drop)",
    )
    ax.legend(loc="upper left", fontsize=8)
    ax.set_ylim(0, 1.4 * info["expected_bits"][i_exp])
    ax.grid(alpha=0.3)

    fig.suptitle(
        f"ipp-opt sensor model: {scenario.camera.fov_x_deg:g} deg FoV, "
        f"{scenario.field.cell_size:g} m cells, "
        f"{scenario.field.size_x:g} x {scenario.field.size_y:g} m field"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    i_smooth = int(np.argmax(info["smooth_bits"]))
    return {
        "expected_peak_m": float(h[i_exp]),
        "expected_peak_bits": float(info["expected_bits"][i_exp]),
        "ml_peak_m": float(h[i_ml]),
        "ml_peak_bits": float(info["ml_bits"][i_ml]),
        "smooth_peak_m": float(h[i_smooth]),
        "smooth_peak_bits": float(info["smooth_bits"][i_smooth]),
        "lawnmower_bits": float(info["expected_bits"][j]),
    }


OUT = Path("out") / "sensor_model.png"
DOCS_OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sensor_model.png"


def parse(argv=None) -> argparse.Namespace:
    """The options; ``out``: ``--out``, else ``docs/figures/`` with ``--docs``, else
    ``out/sensor_model.png``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help=f"PNG to write (default {OUT})")
    parser.add_argument(
        "--docs", action="store_true", help=f"regenerate the docs' figure ({DOCS_OUT})"
    )
    args = parser.parse_args(argv)
    args.out = args.out or (DOCS_OUT if args.docs else OUT)
    return args


def main(argv=None) -> None:
    args = parse(argv)
    peaks = sensor_figure(args.out)
    print(f"wrote {args.out}")
    if args.docs:  # the peaks it prints, checked by tests/test_docs_figures.py
        from _docs import write_numbers  # beside this script: run as one

        print(f"wrote {write_numbers(args.out, 'examples/sensor_figure.py --docs', peaks)}")
    print(
        f"noisy image: peak {peaks['expected_peak_bits']:.1f} bits at "
        f"{peaks['expected_peak_m']:.2f} m (8.66 m: {peaks['lawnmower_bits']:.1f} bits)"
    )
    print(f"ML image:    peak {peaks['ml_peak_bits']:.1f} bits at {peaks['ml_peak_m']:.2f} m")
    print(
        f"noisy image, area / cell area: peak {peaks['smooth_peak_bits']:.1f} bits at "
        f"{peaks['smooth_peak_m']:.2f} m"
    )


if __name__ == "__main__":
    main()
