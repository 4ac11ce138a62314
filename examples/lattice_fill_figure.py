"""Ground out of the lattice's sight on polygon fields, before and after ``fill_unseen``
(the figure of docs/planning.md, "Polygon fields").

For each field (the 60 m triangle of ``examples/data/triangle_field.toml`` and the suite's
L-shaped field), two panels: the lattice's grid with its dropped points removed, and the
lattice as built (``FootprintLattice().points``, the kept points and those
``fill_unseen`` adds); the field's cells that no viewpoint's footprint sees are shaded.

Run: ``python examples/lattice_fill_figure.py [--out PATH]`` (default
``out/lattice_fill.png``; ``--docs`` writes ``docs/figures/lattice_fill.png``); prints
the share of each field left unseen.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ipp_opt import scenario_io, suite
from ipp_opt.constraints import ROUTE_SLACK_M
from ipp_opt.planning.lattice import FootprintLattice, clear, seen_by

HERE = Path(__file__).resolve().parent


def unseen_share(field, camera, points) -> tuple[np.ndarray, float]:
    """``(mask (ny, nx), share)``: the field's cells no viewpoint sees, and their share."""
    inside = np.ones(field.shape, bool) if field.inside is None else field.inside
    mask = inside & ~seen_by(field, camera, points)
    return mask, float(mask.sum() / inside.sum())


def lattice_fill_figure(path) -> dict:
    """Draw the figure to ``path``; returns its numbers: per field, the points and the
    share of the field no viewpoint sees, for the grid without its dropped points
    (``kept_*``) and for the lattice as built (``built_*``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lattice = FootprintLattice()
    colours = dict(zip(lattice.altitudes, ("tab:blue", "tab:green", "tab:orange", "tab:red"),
                       strict=False))  # fmt: skip
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 9.0))
    numbers: dict = {}
    for row, (name, sc) in zip(axes, fields().items(), strict=True):
        grid = lattice.grid(sc.field, sc.camera)
        kept = grid[clear(sc.field, grid[:, :2], ROUTE_SLACK_M)]
        built = lattice.points(sc.field, sc.camera)
        new = np.array([p for p in built if not any(np.array_equal(p, q) for q in kept)])
        for ax, pts, which in ((row[0], kept, "kept"), (row[1], built, "built")):
            mask, share = unseen_share(sc.field, sc.camera, pts)
            numbers[f"{name}: {which}_points"] = len(pts)
            numbers[f"{name}: {which}_unseen_share"] = share
            c = sc.field.cell_size
            ny, nx = sc.field.shape
            ax.imshow(np.where(mask, 1.0, np.nan), origin="lower", cmap="Greys", vmin=0,
                      vmax=1.5, extent=(0, nx * c, 0, ny * c))  # fmt: skip
            outline = np.array(sc.field.region.vertices)
            ax.plot(*np.vstack([outline, outline[:1]]).T, "k-", lw=1.2)
            for zone in sc.field.zones:
                z = np.array(zone.vertices)
                ax.fill(z[:, 0], z[:, 1], color="tab:red", alpha=0.25, lw=0)
            for h in lattice.altitudes:
                lv = pts[pts[:, 2] == h]
                ax.plot(lv[:, 0], lv[:, 1], "o", ms=5, color=colours[h], label=f"{h:g} m")
            label = "grid, dropped points removed"
            if which == "built":
                label = "as built (fill_unseen)"
                if len(new):
                    ax.plot(new[:, 0], new[:, 1], "s", ms=10, mfc="none", mec="k",
                            label="added")  # fmt: skip
            ax.set_title(f"{name}: {label}\n{len(pts)} points, {share:.1%} unseen (grey)",
                         fontsize=9)  # fmt: skip
            ax.set_aspect("equal")
            ax.set(xlabel="x (m)", ylabel="y (m)")
        row[1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return numbers


def fields() -> dict:
    """The figure's fields: ``{name: Scenario}``."""
    return {
        "60 m triangle": scenario_io.load(HERE / "data" / "triangle_field.toml"),
        "l-shaped-nofly": suite.load("l-shaped-nofly"),
    }


OUT = Path("out") / "lattice_fill.png"
DOCS_OUT = HERE.parent / "docs" / "figures" / "lattice_fill.png"


def parse(argv=None) -> argparse.Namespace:
    """The options; ``out``: ``--out``, else ``docs/figures/`` with ``--docs``, else
    ``out/lattice_fill.png``."""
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
    numbers = lattice_fill_figure(args.out)
    print(f"wrote {args.out}")
    if args.docs:  # checked by tests/test_docs_figures.py
        from _docs import write_numbers  # beside this script: run as one

        gen = "examples/lattice_fill_figure.py --docs"
        print(f"wrote {write_numbers(args.out, gen, numbers)}")
    for key, value in numbers.items():
        print(f"{key}: {value:.1%}" if isinstance(value, float) else f"{key}: {value}")


if __name__ == "__main__":
    main()
