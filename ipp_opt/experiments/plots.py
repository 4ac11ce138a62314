"""The mission figure, and how every figure draws a field.

:func:`masked_map` greys out the cells outside a polygon field's boundary (they are not
part of the map); :func:`draw_field` outlines the boundary and hatches the no-fly zones
(red) on a map axes, :func:`draw_field_3d` on the ground of a 3-D axes.  For the plain
rectangle they draw nothing, so its figures are as before.

matplotlib is imported inside the function, never at module level, and only through the
object-oriented :class:`matplotlib.figure.Figure` API: no pyplot, no global figure
registry, no ``matplotlib.use`` (a notebook's backend is left alone), and the figure is
returned for the caller to show, change or save.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ipp_opt._files import atomic_target

DPI = 100  # 1650 x 520 pixels at the figure's size
OUTSIDE_COLOUR = (0.86, 0.86, 0.86, 1.0)  # cells outside the boundary: light grey
BOUNDARY_STYLE = {"edgecolor": "black", "linewidth": 1.4}
ZONE_STYLE = {"facecolor": (0.84, 0.15, 0.16, 0.18), "edgecolor": "tab:red", "hatch": "///",
              "linewidth": 1.2}  # fmt: skip


def probability(logodds) -> np.ndarray:
    """P(weed) of a log-odds map."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(logodds, dtype=float)))


def masked_map(values, field):
    """``values`` ((ny, nx)) as a masked array hiding the cells outside the field's
    boundary (``field.inside``), for ``imshow`` with a colour map whose "bad" colour is
    :data:`OUTSIDE_COLOUR` (:func:`map_cmap`); unmasked for the rectangle."""
    inside = getattr(field, "inside", None)
    values = np.asarray(values)
    if inside is None:
        return np.ma.asarray(values)
    return np.ma.masked_array(values, mask=~inside)


def map_cmap(name: str):
    """The colour map ``name`` drawing masked cells (outside the boundary) grey."""
    from matplotlib import colormaps

    return colormaps[name].with_extremes(bad=OUTSIDE_COLOUR)


def draw_field(ax, field, legend: bool = True, zorder: float = 3.0) -> list:
    """Outline ``field``'s boundary polygon (when it has one) and hatch its no-fly zones
    on the 2-D axes ``ax``; returns the patches added (none for the plain rectangle).

    ``legend``: label the first zone "no-fly zone" and the outline "field boundary" so
    that ``ax.legend()`` lists them."""
    from matplotlib.patches import Polygon as PolygonPatch

    patches = []
    if getattr(field, "boundary", None) is not None:
        patches.append(
            PolygonPatch(
                np.asarray(field.region.vertices),
                closed=True,
                fill=False,
                zorder=zorder,
                label="field boundary" if legend else None,
                **BOUNDARY_STYLE,
            )
        )
    for i, zone in enumerate(getattr(field, "zones", ())):
        patches.append(
            PolygonPatch(
                np.asarray(zone.vertices),
                closed=True,
                zorder=zorder,
                label="no-fly zone" if legend and i == 0 else None,
                **ZONE_STYLE,
            )
        )
    for patch in patches:
        ax.add_patch(patch)
    return patches


def draw_field_3d(ax, field, z: float = 0.0) -> None:
    """The boundary (black) and zones (red, filled) of ``field`` on the plane ``z`` of
    the 3-D axes ``ax``; nothing for the plain rectangle.  When something is drawn the
    axes' depth sorting is turned off (``computed_zorder``), so artists stack by their
    ``zorder``: the map's surface would otherwise hide what lies in its plane."""
    if field.is_rectangle:
        return
    ax.computed_zorder = False
    if getattr(field, "boundary", None) is not None:
        v = np.asarray(field.region.vertices)
        v = np.vstack([v, v[:1]])
        ax.plot(v[:, 0], v[:, 1], np.full(len(v), z), color="black", lw=1.2, zorder=4)
    if field.zones:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        verts = [
            np.column_stack([zone.vertices, np.full(zone.n_vertices, z)]) for zone in field.zones
        ]
        ax.add_collection3d(
            Poly3DCollection(
                verts,
                facecolors=ZONE_STYLE["facecolor"][:3] + (0.45,),
                edgecolors=ZONE_STYLE["edgecolor"],
                linewidths=1.0,
                zorder=3,
            )
        )


def mission_figure(result, scenario, path=None, reference=None):
    """One mission at a glance, as a :class:`matplotlib.figure.Figure` (returned).

    If ``path`` is given the figure is also written there as PNG, atomically (a temporary
    sibling renamed into place, so an existing file is always a complete figure).

    Left: the flown 3-D path and its images over the final weed-probability map.
    Middle: the same map from above, with the true weeds circled and the path.
    Right: entropy and F1 against time, with ``reference`` (e.g. the lawnmower on
    the same seed) dashed.
    """
    from matplotlib.figure import Figure

    f = scenario.field
    prob = probability(result.logodds)
    xs, ys = f.cell_centres()
    _, p, _, _ = result.trajectory.sample(5.0)
    im = result.images
    wy, wx = np.nonzero(result.truth)
    extent = (0, f.size_x, 0, f.size_y)

    fig = Figure(figsize=(16.5, 5.2), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)  # the 3-D axes' labels are not laid out
    gs = fig.add_gridspec(2, 3, width_ratios=(1.15, 1.0, 1.0))
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    X, Y = np.meshgrid(xs, ys)
    ax3.plot_surface(
        X,
        Y,
        np.zeros_like(X),
        facecolors=map_cmap("viridis")(masked_map(prob, f)),
        rstride=2,
        cstride=2,
        shade=False,
        linewidth=0,
        antialiased=False,
        zorder=0,
    )
    draw_field_3d(ax3, f)
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:red", lw=1.6, label="flown path", zorder=5)
    ax3.scatter(im[:, 1], im[:, 2], im[:, 3], color="k", s=8, label="images", zorder=6)
    ax3.set(
        xlabel="x [m]",
        ylabel="y [m]",
        zlabel="altitude [m]",
        xlim=(0, f.size_x),
        ylim=(0, f.size_y),
        zlim=(0, scenario.limits.max_altitude),
        title=f"{result.formulation}, seed {result.seed}",
    )
    ax3.legend(loc="upper left", fontsize=8)

    top = fig.add_subplot(gs[:, 1])
    mesh = top.imshow(
        masked_map(prob, f), origin="lower", extent=extent, cmap=map_cmap("viridis"), vmin=0,
        vmax=1,
    )  # fmt: skip
    draw_field(top, f)
    top.scatter(
        xs[wx],
        ys[wy],
        s=28,
        facecolors="none",
        edgecolors="white",
        linewidths=0.7,
        label="true weed cells",
    )
    top.plot(p[:, 0], p[:, 1], color="tab:red", lw=1.0, alpha=0.9, label="path (from above)")
    top.scatter(
        im[:, 1],
        im[:, 2],
        c=im[:, 3],
        cmap="autumn",
        s=14,
        vmin=0,
        vmax=scenario.limits.max_altitude,
        edgecolors="k",
        linewidths=0.3,
        label="images (colour: altitude)",
    )
    top.set(xlabel="x [m]", ylabel="y [m]", title="final P(weed) and true weeds")
    top.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.colorbar(mesh, ax=top, shrink=0.8, label="P(weed)")

    series = [(result, "-")] + ([(reference, "--")] if reference is not None else [])
    axe = fig.add_subplot(gs[0, 2])
    axf = fig.add_subplot(gs[1, 2], sharex=axe)
    for r, style in series:
        s = r.series()
        axe.plot(s["t"], s["entropy_bits"], style, label=r.formulation)
        axf.plot(s["t"], s["f1"], style, label=r.formulation)
    axe.set(ylabel="map entropy [bits]", title="entropy and F1 against time")
    axf.set(xlabel="time [s]", ylabel="F1 (weed cells)", ylim=(0, 1))
    for a in (axe, axf):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    if path is not None:
        with atomic_target(Path(path)) as tmp:
            fig.savefig(tmp, dpi=DPI, format="png")
    return fig


def paired_figure(pc, baseline: str, path, title: str | None = None):
    """Mean difference of ``pc.metric`` to ``baseline`` over time, per formulation, with
    its pointwise 95 % t-band (shaded) and its simultaneous 95 % band over the whole
    curve (dashed, :func:`~ipp_opt.experiments.stats.sup_t_band` from
    ``default_rng(0)``), paired by seed
    (:class:`~ipp_opt.experiments.compare.PairedCurves`); written to ``path`` (PNG/PDF
    by suffix).  Returns the figure."""
    import numpy as np
    from matplotlib.figure import Figure

    from ipp_opt.experiments.stats import sup_t_band, t_interval

    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.axhline(0.0, color="0.3", lw=1.0)
    for name, vals in pc.values.items():
        if name == baseline:
            continue
        d = vals - pc.values[baseline]
        mean, lo, hi, _ = t_interval(d, axis=0)
        (line,) = ax.plot(pc.grid, mean, lw=1.6, label=name)
        ax.fill_between(pc.grid, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
        if d.shape[0] >= 2:
            _, slo, shi, _ = sup_t_band(d, np.random.default_rng(0))
            for edge in (slo, shi):
                ax.plot(pc.grid, edge, color=line.get_color(), lw=0.8, ls="--")
    unit = " [bits]" if pc.metric == "entropy_bits" else ""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{pc.metric} − {baseline}{unit}")
    ax.set_title(
        title
        or f"paired by seed, {len(pc.seeds)} fields: 95 % bands, pointwise (shaded) and "
        "simultaneous (dashed)",
        fontsize=10,
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=130)
    return fig
