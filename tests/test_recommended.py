"""The recommended formulation is the default, and its flown plans are near TOPP-RA's
minimum time (issue #19 [Parts] item 3).

TOPP-RA's minimum duration along each flown plan's path (``toppra_min_duration_s`` in
the replan record, an independent time-optimal parameterisation of the same geometry
under the same speed and acceleration limits) is the reference: the flown plans of the
default mission (the seed paper's scenario, seed 0, what ``make demo`` flies) take at
most 1.3 times it, in total and on average per plan."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import formulations
from ipp_opt import Scenario, formulation_io
from ipp_opt.cli import main
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.saturation import PaceGate

GAP = 1.3  # flown duration over TOPP-RA's minimum, at most


def test_mission_without_a_formulation_flies_the_recommended_one(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["mission", "--budget", "15", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["formulation"] == formulations.RECOMMENDED
    with pytest.raises(SystemExit):
        main(["mission", "--help"])
    assert formulations.RECOMMENDED in capsys.readouterr().out.replace("\n", " ")


def test_the_recommended_formulation_is_a_preset_with_its_parts():
    f = formulations.get(formulations.RECOMMENDED)
    assert formulations.RECOMMENDED in formulations.presets()
    assert isinstance(f.gate, PaceGate) and f.gate.threshold == 1.0
    assert f.gate.mission_threshold == 2.0 and f.gate.start_threshold == 1.0
    assert f.gate.irregular_start_threshold == 1.3  # where the field cut the lattice
    trust = formulations.get("information-local-trust-nlp").optimiser
    assert f.gate.saturated == trust  # the 2 m trust region on saturated maps ...
    assert f.gate.saturated_on == "irregular-lattice"  # ... where the field cut the grid
    assert (f.gate.open_timing, f.gate.open_timing_on) == ("both", "irregular-lattice")
    assert type(f.lattice).__name__ == "FootprintLattice"
    assert f.optimiser.scope == "global" and f.timing is not None


def _gaps(result):
    recs = [r.status for r in result.replans if "toppra_gap" in r.status]
    gap = np.array([s["toppra_gap"] for s in recs])
    low = np.array([s["toppra_min_duration_s"] for s in recs])
    return gap, low


@pytest.mark.slow
def test_the_default_missions_plans_are_within_1_3_of_toppras_minimum_time():
    result = run_mission(Scenario(), formulations.get(formulations.RECOMMENDED), seed=0)
    gap, low = _gaps(result)
    assert gap.size == len(result.replans) >= 8  # every replan was checked
    assert np.all(gap >= 1.0 - 1e-6)  # TOPP-RA's is the minimum
    assert float((gap * low).sum() / low.sum()) <= GAP  # in total
    assert float(gap.mean()) <= GAP  # per plan, on average
    assert float(gap.max()) <= 1.5  # and no plan far from it


def test_the_docs_recipe_is_the_recommended_preset():
    """docs/suite.md's TOML (information-global-nlp with the footprint lattice and the
    gate) builds the preset's parts exactly."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "suite.md").read_text()
    (text,) = [b for b in re.findall(r"```toml\n(.*?)```", doc, flags=re.S) if "my-paced" in b]
    mine = formulation_io.to_table(formulation_io.loads(text, lookup=formulations.get))
    preset = formulation_io.to_table(formulations.get(formulations.RECOMMENDED))
    assert mine.pop("name") == "my-paced"
    preset.pop("name")
    assert mine == preset


def test_the_shipped_open_gate_file_opens_on_every_lattice():
    """examples/data/paced_open.toml (the start-threshold study's "paced-open"): the
    recommended formulation with the gate open at every replan, on whole and cut
    lattices alike (both start thresholds high), otherwise the preset."""
    from pathlib import Path

    from ipp_opt.planning.context import ReplanContext

    path = Path(__file__).resolve().parents[1] / "examples" / "data" / "paced_open.toml"
    f = formulation_io.loads(path.read_text(), lookup=formulations.get)
    preset = formulations.get(formulations.RECOMMENDED)
    same = dataclasses.replace(f, name=preset.name, gate=preset.gate)
    assert formulation_io.to_table(same) == formulation_io.to_table(preset)
    sc = Scenario()
    for regular in (True, False, None):
        ctx = ReplanContext(sc, sc.belief(), None, 0.0, 1.0, lattice_regular=regular)
        assert f.gate.start_threshold_for(ctx) == float("inf")


@pytest.mark.parametrize(
    "file, part, paper",
    [("open_paper_lattice.toml", "lattice", "information-global"),
     ("open_ramp.toml", "timing", "information-global")],
)  # fmt: skip
def test_the_2x2_files_differ_from_the_open_gate_in_one_part_each(file, part, paper):
    """The lattice x timing study's two cells (docs/suite.md): each is paced-open with one
    part, and that part is the paper's global CMA-ES's (its lattice, or its ramp timing)."""
    from pathlib import Path

    data = Path(__file__).resolve().parents[1] / "examples" / "data"
    opened = formulation_io.loads((data / "paced_open.toml").read_text(), lookup=formulations.get)
    cell = formulation_io.loads((data / file).read_text(), lookup=formulations.get)
    assert getattr(cell, part) == getattr(formulations.get(paper), part)
    assert getattr(cell, part) != getattr(opened, part)
    swapped = dataclasses.replace(cell, name=opened.name, gate=opened.gate,
                                  **{part: getattr(opened, part)})  # fmt: skip
    assert formulation_io.to_table(swapped) == formulation_io.to_table(opened)
    assert cell.gate.start_threshold >= 1e6 and cell.gate.irregular_start_threshold >= 1e6


@pytest.mark.parametrize(
    "file, kind, on",
    [
        ("paced_ramp_open.toml", "ramp", "any"),
        ("paced_both_open.toml", "both", "any"),
        ("paced_both_cut.toml", "both", "irregular-lattice"),
    ],
)
def test_the_open_timing_files_differ_from_the_recommended_in_open_timing_only(file, kind, on):
    """The timing study's variants (docs/suite.md, "The timing of the replans the gate
    opens"): the recommended formulation with ``gate.open_timing`` (and
    ``open_timing_on``) set, nothing else; ``paced_both_cut.toml`` is the recommended
    formulation itself, under the study's name."""
    from pathlib import Path

    data = Path(__file__).resolve().parents[1] / "examples" / "data"
    variant = formulation_io.loads((data / file).read_text(), lookup=formulations.get)
    rec = formulations.get(formulations.RECOMMENDED)
    assert variant.gate.open_timing == kind and variant.gate.open_timing_on == on
    gate = dataclasses.replace(variant.gate, open_timing=rec.gate.open_timing,
                               open_timing_on=rec.gate.open_timing_on)  # fmt: skip
    back = dataclasses.replace(variant, name=rec.name, gate=gate)
    assert formulation_io.to_table(back) == formulation_io.to_table(rec)
