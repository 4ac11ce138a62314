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

DPI = 100  # 1650 x 560 pixels at the figure's size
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


ALTITUDE_CMAP = "plasma"  # image and path altitude, in every mission figure
MISSION_COLOUR = "tab:red"  # the mission's path and curves
REFERENCE_COLOUR = "0.35"  # the reference's (the lawnmower's), dashed
MAP_CMAP = "Greens"  # P(weed): light where clear, so paths, images and footprints show
STEP = {"drawstyle": "steps-post"}  # the metrics change only at images: hold until the next


def altitude_norm(scenario):
    """The one altitude colour scale of a figure, ``0 .. limits.max_altitude`` (m): every
    panel that colours by altitude shares it, so one colour bar reads them all."""
    from matplotlib.colors import Normalize

    return Normalize(vmin=0.0, vmax=float(scenario.limits.max_altitude))


def footprints(camera, field, images) -> np.ndarray:
    """The ground rectangle each image sees, clipped to the field's box.

    ``images``: (K, 4) ``[t, x, y, z]`` (s, m); returns (K, 4) ``[x0, x1, y0, y1]`` (m):
    the camera's footprint ``x ± hx, y ± hy`` with ``(hx, hy) = camera.half_extent(z)``
    (:class:`ipp_opt.sensor.Camera`), cut to ``[0, size_x] × [0, size_y]``."""
    im = np.asarray(images, dtype=float).reshape(-1, 4)
    hx, hy = camera.half_extent(im[:, 3])
    x, y = im[:, 1], im[:, 2]
    return np.column_stack(
        [
            np.clip(x - hx, 0.0, field.size_x),
            np.clip(x + hx, 0.0, field.size_x),
            np.clip(y - hy, 0.0, field.size_y),
            np.clip(y + hy, 0.0, field.size_y),
        ]
    )


def draw_footprints_3d(ax, rects, altitudes, norm, z: float = 0.05):
    """``rects`` ((K, 4) ``[x0, x1, y0, y1]``, m) as outlines on the plane ``z`` of the
    3-D axes ``ax``, each edged in its image's altitude colour (``norm``); returns the
    collection."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    x0, x1, y0, y1 = (rects[:, i] for i in range(4))
    corners = np.stack(
        [np.column_stack(c) for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0))], axis=1
    )  # (K, 5, 2)
    verts = np.concatenate([corners, np.full(corners.shape[:2] + (1,), z)], axis=2)
    lines = Line3DCollection(
        list(verts), cmap=ALTITUDE_CMAP, norm=norm, linewidths=0.6, alpha=0.7, zorder=4
    )
    lines.set_array(np.asarray(altitudes, dtype=float))
    ax.add_collection3d(lines)
    return lines


def _map_3d(fig, cell, result, scenario, reference, norm):
    """The 3-D panel: the final map on the ground, the image footprints, the flown path
    and its images (colour: altitude) and the reference's path (dashed)."""
    f = scenario.field
    xs, ys = f.cell_centres()
    X, Y = np.meshgrid(xs, ys)
    ax = fig.add_subplot(cell, projection="3d", computed_zorder=False)
    ax.plot_surface(
        X,
        Y,
        np.zeros_like(X),
        facecolors=map_cmap(MAP_CMAP)(masked_map(probability(result.logodds), f)),
        rstride=2,
        cstride=2,
        shade=False,
        linewidth=0,
        antialiased=False,
        zorder=0,
    )
    draw_field_3d(ax, f)
    im = result.images
    draw_footprints_3d(ax, footprints(scenario.camera, f, im), im[:, 3], norm)
    if reference is not None:
        _, q, _, _ = reference.trajectory.sample(5.0)
        ax.plot(*q.T, "--", color=REFERENCE_COLOUR, lw=1.0, zorder=5)
    _, p, _, _ = result.trajectory.sample(5.0)
    ax.plot(*p.T, color=MISSION_COLOUR, lw=1.6, zorder=6)
    ax.scatter(*im[:, 1:].T, c=im[:, 3], cmap=ALTITUDE_CMAP, norm=norm, s=14, edgecolors="k",
               linewidths=0.3, depthshade=False, zorder=7)  # fmt: skip
    ax.set(
        xlabel="x [m]",
        ylabel="y [m]",
        zlabel="altitude [m]",
        xlim=(0, f.size_x),
        ylim=(0, f.size_y),
        zlim=(0, scenario.limits.max_altitude),
        title=f"{result.formulation}, seed {result.seed}: path, images and footprints",
    )
    return ax


def _map_top(fig, cell, result, scenario, norm):
    """The map from above: final P(weed) (its colour bar), the true weed cells, the
    path and its images (colour: altitude)."""
    f = scenario.field
    xs, ys = f.cell_centres()
    ax = fig.add_subplot(cell)
    mesh = ax.imshow(
        masked_map(probability(result.logodds), f),
        origin="lower",
        extent=(0, f.size_x, 0, f.size_y),
        cmap=map_cmap(MAP_CMAP),
        vmin=0,
        vmax=1,
    )
    draw_field(ax, f)
    wy, wx = np.nonzero(result.truth)
    ax.scatter(xs[wx], ys[wy], s=10, marker="s", facecolors="none", edgecolors="k",
               linewidths=0.5)  # fmt: skip
    _, p, _, _ = result.trajectory.sample(5.0)
    ax.plot(p[:, 0], p[:, 1], color=MISSION_COLOUR, lw=1.0, alpha=0.9)
    im = result.images
    ax.scatter(im[:, 1], im[:, 2], c=im[:, 3], cmap=ALTITUDE_CMAP, norm=norm, s=16,
               edgecolors="k", linewidths=0.4, zorder=4)  # fmt: skip
    ax.set(xlabel="x [m]", ylabel="y [m]", title="final P(weed), true weeds, images")
    fig.colorbar(mesh, ax=ax, shrink=0.8, label="P(weed)")
    return ax


def _metrics(fig, cells, series):
    """Entropy and F1 against time as steps (constant between images) for each
    ``(result, colour, linestyle)`` of ``series``."""
    axe = fig.add_subplot(cells[0])
    axf = fig.add_subplot(cells[1], sharex=axe)
    for r, colour, ls in series:
        s = r.series()
        axe.plot(s["t"], s["entropy_bits"], ls, color=colour, **STEP)
        axf.plot(s["t"], s["f1"], ls, color=colour, **STEP)
    axe.set(ylabel="map entropy [bits]", title="entropy and F1 against time")
    axf.set(xlabel="time [s]", ylabel="F1 (weed cells)", ylim=(0, 1))
    for a in (axe, axf):
        a.grid(alpha=0.3)
    return axe, axf


def _mission_legend(fig, result, reference):
    """One legend for the whole figure, below every panel (it covers no data)."""
    from matplotlib.lines import Line2D

    def marker(**kw):
        return Line2D([], [], ls="none", **kw)

    handles = [Line2D([], [], color=MISSION_COLOUR, lw=1.6, label=f"{result.formulation}: "
                      "path and curves")]  # fmt: skip
    if reference is not None:
        label = f"{reference.formulation} (reference): path and curves"
        handles.append(Line2D([], [], ls="--", color=REFERENCE_COLOUR, lw=1.2, label=label))
    handles += [
        marker(marker="o", mfc="tab:purple", mec="k", mew=0.4, label="images (colour: altitude)"),
        Line2D([], [], color="tab:purple", lw=0.7, label="image footprints (colour: altitude)"),
        marker(marker="s", mfc="none", mec="k", mew=0.5, ms=4, label="true weed cells"),
    ]
    return fig.legend(handles=handles, loc="outside lower center", ncol=len(handles),
                      fontsize=8, frameon=False)  # fmt: skip


def mission_figure(result, scenario, path=None, reference=None):
    """One mission at a glance, as a :class:`matplotlib.figure.Figure` (returned).

    If ``path`` is given the figure is also written there as PNG, atomically (a temporary
    sibling renamed into place, so an existing file is always a complete figure).

    Left: the flown 3-D path, its images and their footprints on the ground (the
    camera's rectangle at each image's altitude, :func:`footprints`) over the final
    weed-probability map, with ``reference``'s path (e.g. the lawnmower on the same seed)
    dashed.  Middle: the same map from above, with the true weeds circled, the path and
    the images.  Images and footprints are coloured by altitude on one scale
    (:func:`altitude_norm`, its colour bar left of the 3-D panel).  Right: entropy and F1
    against time as steps (they change only at images), ``reference`` dashed.  One
    legend, below the panels.
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.figure import Figure

    fig = Figure(figsize=(16.5, 5.6), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)  # the 3-D axes' labels are not laid out
    gs = fig.add_gridspec(2, 3, width_ratios=(1.15, 1.0, 1.0))
    norm = altitude_norm(scenario)
    ax3 = _map_3d(fig, gs[:, 0], result, scenario, reference, norm)
    fig.colorbar(ScalarMappable(norm=norm, cmap=ALTITUDE_CMAP), ax=ax3, location="left",
                 shrink=0.7, pad=0.0, label="image altitude [m]")  # fmt: skip
    _map_top(fig, gs[:, 1], result, scenario, norm)
    series = [(result, MISSION_COLOUR, "-")]
    if reference is not None:
        series.append((reference, REFERENCE_COLOUR, "--"))
    _metrics(fig, (gs[0, 2], gs[1, 2]), series)
    _mission_legend(fig, result, reference)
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
