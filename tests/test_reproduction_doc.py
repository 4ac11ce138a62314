"""docs/reproduction.md, "Where the seed presets differ from the paper": the table covers
every seed preset and every setting it must, and the values it quotes for our side are
the code's (``Scenario()`` and the seven presets' resolved tables), so the page goes stale
loudly when a default changes.  The paper's values for the settings the table calls equal
are written here from the seed paper (Popović et al., ISER 2016, Sec. 5), independently
of the code, and compared with the defaults."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import formulations
from ipp_opt import Scenario, formulation_io
from ipp_opt.planning.coverage import Lawnmower
from ipp_opt.planning.viewpoints import select_viewpoints
from ipp_opt.trajectory.timing import velocity_ramp_times

DOC = Path(__file__).resolve().parents[1] / "docs" / "reproduction.md"
HEADING = "## Where the seed presets differ from the paper"

# the settings the table must have a row for (the first cell of the row starts with it)
SETTINGS = (
    "fields per configuration",
    "gain model",
    "polynomial degree",
    "lattice",
    "CMA-ES settings",
    "what CMA-ES moves",
    "horizon",
    "objective of a path",
    "which plan is flown",
    "replanning rule",
    "time-varying schedule",
    "camera",
    "classifier",
    "map",
    "field and weeds",
    "thresholds",
    "start state",
    "budget",
    "speed and acceleration limits",
    "segment timing",
    "clearance margin",
    "lawnmower reference",
    "metrics",
)


def g(x) -> str:
    return f"{float(x):g}"


def section() -> str:
    text = DOC.read_text()
    assert HEADING in text
    rest = text.split(HEADING, 1)[1]
    return rest.split("\n## ", 1)[0]


def table() -> str:
    """The section's first table (its subsections hold other tables)."""
    return section().split("\n### ", 1)[0]


def rows() -> dict[str, list[str]]:
    """{setting: [paper, ours, why, effect]} from the section's table."""
    out = {}
    for line in table().splitlines():
        if not line.startswith("| ") or line.startswith("| setting") or line.startswith("|---"):
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        assert len(cells) == 5, line
        assert all(cells), f"empty cell in: {line}"
        out[cells[0]] = cells[1:]
    return out


def row(setting: str) -> list[str]:
    (key,) = [k for k in rows() if k.startswith(setting)]
    return rows()[key]


def seed_presets() -> list[str]:
    return [n for n in formulations.presets() if formulations.describe(n).startswith("seed:")]


def tables() -> dict[str, dict]:
    return {n: formulation_io.to_table(formulations.get(n)) for n in seed_presets()}


def shared(key_path: tuple[str, ...]):
    """The value at ``key_path`` in every seed preset's table, asserted to be one value
    (the table gives one "ours" per setting)."""
    values = []
    for name, t in tables().items():
        v = t
        for k in key_path:
            v = v[k]
        values.append((name, v))
    assert all(v == values[0][1] for _, v in values), values
    return values[0][1]


def test_the_section_names_every_seed_preset_and_setting():
    names = seed_presets()
    assert len(names) == 7
    text = section()
    for name in names:
        assert f"`{name}`" in text, name
    found = rows()
    for setting in SETTINGS:
        assert [k for k in found if k.startswith(setting)], f"no row for {setting!r}"


def test_gain_polynomial_and_timing_rows_quote_the_presets():
    gain = shared(("gain",))
    assert f'`gain = "{gain}"`' in row("gain model")[1]
    gen = {k: shared(("generator", k)) for k in ("n_coeffs", "derivative", "end")}
    ours = row("polynomial degree")[1]
    assert f"degree {gen['n_coeffs'] - 1}:" in ours
    assert f"n_coeffs = {gen['n_coeffs']}`" in ours
    assert f"`derivative = {gen['derivative']}`" in ours
    assert f'end = "{gen["end"]}"' in row("replanning rule")[1]
    assert shared(("replan_after",)) == "none"
    assert '`replan_after = "none"`' in row("replanning rule")[1]
    assert shared(("acceptance", "kind")) == "replan-draws"
    assert 'kind = "replan-draws"' in row("which plan is flown")[1]
    timing = shared(("timing", "kind"))
    assert f'kind = "{timing}"' in row("segment timing")[1]
    kappa = inspect.signature(velocity_ramp_times).parameters["magic_factor"].default
    assert f"κ = {g(kappa)}" in row("segment timing")[1]


def test_lattice_cmaes_and_horizon_rows_quote_the_presets():
    alts = shared(("lattice", "altitudes"))
    counts = shared(("lattice", "counts"))
    assert shared(("lattice", "kind")) == "multiresolution"
    text = ", ".join(str(c) for c in counts) + " points at " + ", ".join(g(a) for a in alts)
    assert text + " m" in row("lattice")[1]
    cmaes = [t["optimiser"] for t in tables().values() if t["optimiser"]["kind"] == "cmaes"]
    assert len(cmaes) == 5  # the none presets have no CMA-ES
    for key in ("sigma", "popsize", "iterations", "axes", "radius", "lattice"):
        assert len({str(o[key]) for o in cmaes}) == 1, key
    o = cmaes[0]
    ours = row("CMA-ES settings")[1]
    assert "σ = (" + ", ".join(g(s) for s in o["sigma"]) + ") m" in ours
    assert f"population {o['popsize']}," in ours
    assert f"{o['iterations']} iterations" in ours
    assert o["radius"] == "none" and o["axes"] == "xyz" and o["lattice"] is False
    lim = Scenario().limits
    assert f"× [{g(lim.min_altitude)}, {g(lim.max_altitude)}] m" in ours
    assert {o["scope"] for o in cmaes} == {"local", "global"}


def test_horizon_row_counts_the_greedy_plans_viewpoints():
    horizon, n_int = shared(("horizon",)), shared(("n_intermediate",))
    ours = row("horizon")[1]
    assert f"`horizon = {horizon}`" in ours and f"`n_intermediate = {n_int}`" in ours
    # the split into global and intermediate points, from a real greedy plan
    scenario = Scenario()
    f = formulations.get("information-none")
    vps = select_viewpoints(
        scenario,
        scenario.belief(),
        f.lattice.points(scenario.field, scenario.camera),
        f.objective,
        scenario.start.position,
        0.0,
        np.random.default_rng(0),
        horizon,
        n_int,
        "expected",
    )
    n_global = int(vps.is_global.sum())
    assert len(vps.waypoints) == horizon
    assert f"{n_global} global and {horizon - n_global} intermediate viewpoints" in ours


def test_scenario_rows_quote_the_defaults():
    s = Scenario()
    cam = row("camera")[1]
    c = s.camera
    assert f"{g(c.fov_x_deg)}° × {g(c.fov_y_deg)}°, {g(c.frequency_hz)} Hz" in cam
    period = 1.0 / s.camera.frequency_hz
    assert f"(0, {g(period)}, {g(2 * period)} s, …)" in cam
    cls = row("classifier")[1]
    tp, fp = s.classifier.true_positive, s.classifier.false_positive
    assert tp.heights == fp.heights
    assert "quadratics through (" + ", ".join(g(h) for h in tp.heights) + " m)" in cls
    assert "true positive " + ", ".join(f"{v:.2f}" for v in tp.values) in cls
    assert "false positive " + ", ".join(f"{v:.2f}" for v in fp.values) in cls
    assert f"{g(s.field.cell_size)} m cells, prior {g(s.prior)}" in row("map")[1]
    lim = s.limits
    ours = row("speed and acceleration limits")[1]
    assert f"{g(lim.max_speed)} m/s and {g(lim.max_accel)} m/s²" in ours
    assert f"altitude {g(lim.min_altitude)}–{g(lim.max_altitude)} m" in ours
    assert f"{g(s.field.clearance_m)} m from the field's edges" in row("clearance margin")[1]


# the seed paper's values (ISER 2016, Sec. 5), written down here, not read from the code
PAPER = {
    "field_m": (50.0, 50.0),
    "weeds": 120,
    "thresholds": (0.25, 0.75),
    "max_altitude_m": 45.0,
    "budget_s": 300.0,
    "lawnmower_m": 8.66,
    "horizon": 7,
    "fields": 260,
}


@pytest.mark.parametrize(
    ("setting", "paper_text", "ours_text"),
    [
        ("field and weeds", "50 × 50 m, 120 Poisson", "50 × 50 m, 120 uniform"),
        ("thresholds", "δnw = 0.25, δw = 0.75", "0.25, 0.75"),
        ("start state", "maximum altitude, 45 m", "(25, 25, 45) m at rest"),
        ("budget", "B = 300 s", "300 s"),
        ("lawnmower reference", "8.66 m", "8.66 m"),
        ("horizon", "H = 7", "`horizon = 7`"),
        ("fields per configuration", "260", "default 260"),
    ],
)
def test_paper_values_called_equal_are_the_code_defaults(setting, paper_text, ours_text):
    paper, ours = row(setting)[:2]
    assert paper_text in paper and ours_text in ours
    s = Scenario()
    assert (s.field.size_x, s.field.size_y) == PAPER["field_m"]
    assert s.weeds.count == PAPER["weeds"]
    assert (s.thresholds.non_weed, s.thresholds.weed) == PAPER["thresholds"]
    assert s.limits.max_altitude == PAPER["max_altitude_m"]
    centre = (s.field.size_x / 2, s.field.size_y / 2, PAPER["max_altitude_m"])
    assert tuple(s.start.position) == centre
    assert not np.any(s.start.velocity) and not np.any(s.start.acceleration)
    assert s.budget_s == PAPER["budget_s"]
    assert Lawnmower().altitude == PAPER["lawnmower_m"]
    assert shared(("horizon",)) == PAPER["horizon"]
    from ipp_opt.commands import sweep

    assert f"default {PAPER['fields']}" in inspect.getsource(sweep)
