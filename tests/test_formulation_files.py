"""Formulations as TOML tables: every preset and catalogue entry reads back as itself and
is the formulation the registry built before (tests/data/formulations_before_parts.json,
recorded at 2b62cef; its old Rollout reprs read by Rollout.from_flags); files with the
rollout's old keys read as the same formulations; missions fly as before; file errors
are one line naming the key; mission and sweep take formulation files; a sweep records
each formulation's parts and refuses a resume when they changed (a table recorded in old
keys that reads as the same parts resumes); the docs' table of kinds is the registry's."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import formulations
from ipp_opt import formulation_io
from ipp_opt.cli import main
from ipp_opt.experiments import sweep
from ipp_opt.planning.acceptance import (  # noqa: F401 - eval
    Dominance,
    EveryImage,
    HoldOut,
    PlanContinuation,
    ReplanDraws,
    Rollout,
    Shrink,
)
from ipp_opt.planning.cmaes import CMAES
from ipp_opt.planning.coverage import Lawnmower  # noqa: F401 - eval
from ipp_opt.planning.flyable import NLPTiming, Repairs  # noqa: F401 - eval
from ipp_opt.planning.lattice import Lattice  # noqa: F401 - eval
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.objectives import Classification, Information, TimeVarying
from ipp_opt.planning.planner import Formulation, ToppraCheck  # noqa: F401 - eval
from ipp_opt.planning.refine import SurrogateRefinement  # noqa: F401 - eval
from ipp_opt.scenario import Scenario
from ipp_opt.trajectory import ClosedFormMinSnap  # noqa: F401 - eval

ROOT = Path(__file__).resolve().parents[1]
BEFORE = json.loads((ROOT / "tests" / "data" / "formulations_before_parts.json").read_text())
OLD = BEFORE["formulations"]  # name -> {"repr", "description"} of the old registry's 42
RECOMMENDED = ("information-none-nlp", "information-local-trust-nlp",
               "information-global-dominant-every-nlp", formulations.RECOMMENDED)  # fmt: skip
NEW = {formulations.RECOMMENDED}  # presets added since the old registry's 42
SEED_STUDY = ("information-local", "classification-local", "time-varying-none",
              "time-varying-local", "time-varying-global", "lawnmower")  # fmt: skip
LINE = 100  # characters of a listing line


def old(name):
    """The old registry's formulation ``name``, rebuilt from its recorded repr: the old
    keyword form ``Rollout(draws, confidence, continuation, dominance, value, shrink,
    checks)`` is read by :meth:`Rollout.from_flags`, so an old repr maps to the composed
    rule it meant (test_every_old_rollout_maps_to_its_composed_parts checks the mapping)."""
    return eval(OLD[name]["repr"], {**globals(), "Rollout": Rollout.from_flags})  # noqa: S307


# ------------------------------------------------------------------- the 42, as before


def test_the_names_are_the_old_registrys():
    # (other tests in this process may have registered names of their own)
    plugins = set(formulations.registered()) - set(formulations.presets())
    assert set(formulations.names()) - plugins == set(OLD) | NEW
    assert len(formulations.presets()) <= 12
    assert set(formulations.presets()) >= {*SEED_STUDY, *RECOMMENDED}
    assert set(formulations.catalogue()) == set(OLD) - set(formulations.presets())
    assert formulations.RECOMMENDED in formulations.presets()
    assert formulations.names()[: len(formulations.presets())] == formulations.presets()


@pytest.mark.parametrize("name", sorted(OLD))
def test_every_formulation_is_the_old_one_and_reads_back_as_itself(name):
    f = formulations.get(name)
    assert repr(f) == repr(old(name))  # the old spellings read as the new (checks="plans")
    assert formulation_io.same(f, old(name))
    text = formulation_io.dumps(f)
    back = formulation_io.loads(text)
    assert repr(back) == repr(f)
    assert formulation_io.to_table(back) == formulation_io.to_table(f)
    assert formulation_io.dumps(back) == text  # resolved: nothing left to resolve
    for field in dataclasses.fields(f):  # parts with an __eq__ are equal, the others' reprs
        a, b = getattr(back, field.name), getattr(f, field.name)
        if type(b).__eq__ is object.__eq__:
            assert type(a) is type(b) and repr(a) == repr(b), field.name
        else:
            assert a == b, field.name


@pytest.mark.parametrize("name", sorted(OLD))
def test_show_prints_a_table_that_runs_as_the_same_formulation(name, tmp_path, capsys):
    assert main(["formulations", "show", name]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"# {formulations.describe(name)}\n")
    path = tmp_path / "f.toml"
    path.write_text(out)
    assert repr(formulations.from_file(path)) == repr(old(name))


@pytest.mark.parametrize("name", sorted(NEW))
def test_a_new_preset_reads_back_as_itself(name, tmp_path, capsys):
    f = formulations.get(name)
    text = formulation_io.dumps(f)
    assert repr(formulation_io.loads(text)) == repr(f)
    assert main(["formulations", "show", name]) == 0
    path = tmp_path / "f.toml"
    path.write_text(capsys.readouterr().out)
    back = formulations.from_file(path)
    assert repr(back) == repr(f) and formulation_io.to_table(back) == formulation_io.to_table(f)


def test_the_catalogue_files_are_short_and_named_by_their_file():
    folder = ROOT / "formulations" / "catalogue"
    files = sorted(folder.glob("*.toml"))
    assert [p.stem for p in files] == formulations.catalogue()
    for p in files:
        text = p.read_text()
        assert f'name = "{p.stem}"' in text and "base = " in text, p.name
        assert len(text.splitlines()) <= 20, p.name
        assert len(formulations.describe(p.stem)) <= LINE


@pytest.mark.parametrize("flag", [[], ["--all"]])
def test_listings_are_one_short_line_each(flag, capsys):
    assert main(["formulations", *flag]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert all(len(ln) <= LINE for ln in lines), max(lines, key=len)
    shown = formulations.names() if flag else formulations.registered()
    names = [ln.split()[0] for ln in lines if not ln.startswith("(")]
    assert names == shown
    if not flag:
        assert len(formulations.presets()) <= 12 and "--all" in lines[-1]


# Short missions recorded before the catalogue existed, flown again from the tables (the
# golden levels of tests/goldens.py: smooth ones to 1e-6, chaotic ones at a coarser level;
# information-global-rollout re-recorded with the 1 m field.clearance_m and again with the
# per-part random streams, see "rerecorded")
SMOOTH = {"information-global-rollout"}


# information-global-refined was recorded too, but IPOPT's wall-time limit
# (SurrogateRefinement.max_wall_s = 0.25 s) makes its missions depend on the machine's load
FLY_FAST = {"information-global-rollout", "classification-global"}  # the rest: slow tier


@pytest.mark.parametrize(
    "name",
    [
        n if n in FLY_FAST else pytest.param(n, marks=pytest.mark.slow)
        for n in sorted(set(BEFORE["fingerprints"]) - {"information-global-refined"})
    ],
)
def test_missions_fly_as_before(name):
    from goldens import COARSE, METRIC_RTOL, METRICS, decisions, numbers

    scenario = dataclasses.replace(Scenario(), budget_s=BEFORE["budget_s"])
    result = run_mission(scenario, formulations.get(name), seed=BEFORE["seed"])
    want = BEFORE["fingerprints"][name]
    have, got = decisions(result), numbers(result)
    if name in SMOOTH:
        assert have == want["decisions"]
        for m in METRICS:
            assert math.isclose(got[m], want["numbers"][m], rel_tol=METRIC_RTOL), m
        return
    assert have["images"] == want["decisions"]["images"]
    assert abs(len(have["replans"]) - len(want["decisions"]["replans"])) <= 1
    for m, (rtol, atol) in COARSE.items():
        assert math.isclose(got[m], want["numbers"][m], rel_tol=rtol, abs_tol=atol), m


@pytest.mark.parametrize("name", ["information-global-safe-nlp", "time-varying-lattice-nlp"])
def test_catalogue_entries_fly_bit_for_bit_as_the_old_objects(name):
    scenario = dataclasses.replace(Scenario(), budget_s=30.0)
    a = run_mission(scenario, formulations.get(name), seed=3)
    b = run_mission(scenario, old(name), seed=3)
    assert np.array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
    assert np.array_equal(a.logodds, b.logodds)


# the catalogue files that used the rollout's old keys, as they were written before it was
# composed of parts (the shipped files are in the new form)
OLD_FORM = {
    "information-global-safe-nlp": 'base = "information-global"\n[formulation.acceptance]\n'
    'kind = "rollout"\ndraws = 4\nconfidence = 0.95\n[formulation.timing]\nkind = "nlp"\n',
    "information-global-dominant-nlp": 'base = "information-global-trust-nlp"\n'
    '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "plans"\ndominance = true\n'
    'value = "information"\n',
    "information-local-dominant-nlp": 'base = "information-local-trust-nlp"\n'
    '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "plans"\ndominance = true\n'
    'value = "information"\n',
    "information-global-dominant-safe-nlp": 'base = "information-global-dominant-nlp"\n'
    "[formulation.acceptance]\ndraws = 4\nconfidence = 0.95\n",
    "information-local-dominant-safe-nlp": 'base = "information-local-dominant-nlp"\n'
    "[formulation.acceptance]\ndraws = 4\nconfidence = 0.95\n",
    # the preset, as a file of the old keys
    "information-global-dominant-every-nlp": 'base = "information-global-trust-nlp"\n'
    '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "plans"\ndominance = true\n'
    'value = "information"\nshrink = [0.5, 0.25]\nchecks = "every-image"\n',
}


@pytest.mark.parametrize("name", sorted(OLD_FORM))
def test_old_form_files_read_as_the_same_formulation(name, tmp_path):
    text = f'[formulation]\nname = "{name}"\n' + OLD_FORM[name]
    path = tmp_path / "old.toml"
    path.write_text(text)
    f = formulations.from_file(path)
    assert repr(f) == repr(formulations.get(name)) == repr(old(name))
    assert formulation_io.same(f, formulations.get(name))
    if name in formulations.catalogue():  # the shipped file no longer has the old keys
        shipped = (ROOT / "formulations" / "catalogue" / f"{name}.toml").read_text()
        assert not re.search(r"^(confidence|dominance|shrink|checks) =", shipped, flags=re.M)


def test_the_composed_rollout_reads_from_its_part_tables(tmp_path):
    text = (
        '[formulation]\nname = "x"\nbase = "information-global-trust-nlp"\n'
        '[formulation.acceptance]\nkind = "rollout"\nvalue = "information"\n'
        '[formulation.acceptance.continuation]\nkind = "plans"\n'
        '[formulation.acceptance.verdict]\nkind = "dominance"\nchecks = "every-image"\n'
        '[formulation.acceptance.candidates]\nkind = "shrink"\nfractions = [0.5, 0.25]\n'
    )
    want = formulations.get("information-global-dominant-every-nlp").acceptance
    assert _load(text, tmp_path).acceptance == want
    assert want == Rollout(
        continuation=PlanContinuation(),
        verdict=Dominance(checks=EveryImage()),
        candidates=Shrink(fractions=(0.5, 0.25)),
        value=Information(),
    )


# ------------------------------------------------------------------- the table format


def _load(text, tmp_path, name="f.toml"):
    path = tmp_path / name
    path.write_text(text)
    return formulations.from_file(path)


CONTRACT = """
[formulation]
name = "my-global"
base = "information-global"
objective = "information"
gain = "sampled"
horizon = 7
[formulation.optimiser]
kind = "cmaes"
scope = "global"
popsize = 12
iterations = 45
sigma = [3.0, 3.0, 4.0]
[formulation.timing]
kind = "nlp"
[formulation.acceptance]
kind = "rollout"
"""


def test_the_contract_example_reads_as_those_parts(tmp_path):
    f = _load(CONTRACT, tmp_path)
    want = Formulation(
        name="my-global",
        objective=Information(),
        optimiser=CMAES(scope="global"),
        timing=NLPTiming(),
        acceptance=Rollout(),
    )
    assert repr(f) == repr(want)


def test_base_merges_parts_of_the_same_kind_and_resets_others(tmp_path):
    f = _load(
        '[formulation]\nname = "x"\nbase = "information-local-trust-nlp"\n'
        "[formulation.optimiser]\npopsize = 24\n"  # same kind: only popsize changes
        '[formulation.acceptance]\nkind = "hold-out"\n',
        tmp_path,
    )
    assert f.optimiser == CMAES(scope="local", **{**formulations.TRUST, "popsize": 24})
    assert f.acceptance == HoldOut() and isinstance(f.timing, NLPTiming)
    g = _load('[formulation]\nname = "y"\nbase = "time-varying-global"\nobjective = '
              '"classification"\noptimiser = "none"\nreplan_after = 3\n', tmp_path)  # fmt: skip
    assert g.objective == Classification() and g.optimiser is None and g.replan_after == 3
    # no base: the classes' defaults
    h = _load('[formulation]\nname = "z"\n[formulation.objective.classification]\n'
              'kind = "information"\n', tmp_path)  # fmt: skip
    assert h.objective == TimeVarying(classification=Information())
    assert h.optimiser == CMAES() and h.acceptance == ReplanDraws()
    lm = _load('[formulation]\nkind = "lawnmower"\nname = "low"\naltitude = 6\n', tmp_path)
    assert repr(lm) == repr(Lawnmower(name="low", altitude=6.0))


BAD = [
    (
        "[formulation.optimiser]\npopsize = -3",
        "formulation.optimiser.popsize: must be an integer >= 2, got -3",
    ),
    (
        "[formulation.optimiser]\npopsiz = 3",
        "formulation.optimiser.popsiz: unknown key; expected one of: kind, scope, sigma, "
        "popsize, iterations, axes, lattice, radius",
    ),
    ("horizon = 0", "formulation.horizon: must be an integer >= 1, got 0"),
    ('horizon = "7"', "formulation.horizon: must be an integer, got '7' (str)"),
    ("horizon = 7.0", "formulation.horizon: must be an integer, got 7.0 (float)"),
    ('gain = "x"', "formulation.gain: must be one of ('ml', 'expected', 'sampled'), got 'x'"),
    ('colour = "red"', "formulation.colour: unknown key; expected one of: kind, name,"),
    (
        '[formulation.timing]\nkind = "nl"',
        "formulation.timing.kind: unknown timing kind 'nl'; choose one of: nlp, ramp",
    ),
    ('objective = "none"', "formulation.objective.kind: 'none' is not allowed here"),
    ("objective = 3", "formulation.objective: must be a table or a objective kind"),
    (
        "[formulation.optimiser]\nsigma = [1, 2]",
        "formulation.optimiser.sigma: must be 3 positive numbers (m), got (1, 2)",
    ),
    (
        '[formulation.optimiser]\nscope = "local"\nlattice = true',
        "formulation.optimiser: cmaes.lattice=True needs cmaes.scope='global', got 'local'",
    ),
    (  # an old key of the rollout, named as written
        '[formulation.acceptance]\nkind = "rollout"\nconfidence = 2',
        "formulation.acceptance.confidence: must be None or in [0.5, 1), got 2",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\nshrink = [0.5, 1.5]\ndominance = true\n'
        'continuation = "plans"',
        "formulation.acceptance.shrink: must be one or more numbers in (0, 1), got (0.5, 1.5)",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\nchecks = "every-image"',
        "formulation.acceptance.checks: 'every-image' needs formulation.acceptance.dominance = "
        "true",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\ndominance = true\nverdict = "dominance"',
        "formulation.acceptance.dominance: an old key of the rollout, not allowed with "
        "formulation.acceptance.verdict",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\nverdict = {kind = "best-total", '
        "confidence = 2}",
        "formulation.acceptance.verdict.confidence: must be None or in [0.5, 1), got 2.0",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\nverdict = "dominance"',
        "formulation.acceptance.verdict: Dominance(checks=PlanEnds(), confidence=None) needs "
        "the plan continuation's curves: acceptance.continuation=PlanContinuation(), got "
        "HopsContinuation()",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "plans"\ncandidates = "shrink"',
        "formulation.acceptance.candidates: Shrink(fractions=(0.5, 0.25)) needs "
        "acceptance.verdict=Dominance(...)",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\ndraws = 1\nverdict = {confidence = 0.9}',
        "formulation.acceptance: acceptance.draws must be >= 2 with a verdict confidence, got "
        "draws=1, confidence=0.9",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "plans"\n'
        '[formulation.acceptance.verdict]\nkind = "dominance"\nchecks = "images"',
        "formulation.acceptance.verdict.checks.kind: unknown checks kind 'images'; choose one "
        "of: plan-ends, every-image",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\ncontinuation = "teleport"',
        "formulation.acceptance.continuation.kind: unknown continuation kind 'teleport'; "
        "choose one of: hops, plans",
    ),
    (
        '[formulation.acceptance]\nkind = "rollout"\nvalue = "time-varying"',
        "formulation.acceptance.value: must be None or an objective with a fixed cell value",
    ),
    (
        "[formulation.lattice]\ncounts = [16, 9, 4, 2]",
        "formulation.lattice.counts[3]: must be a perfect square >= 1, got 2",
    ),
    (
        'terminal = {kind = "next-image", x = 1}',
        "formulation.terminal.x: unknown key; the terminal 'next-image' has none",
    ),
    (
        '[formulation.refine]\nkind = "surrogate"\ntol = -1',
        "formulation.refine.tol: must be positive and finite, got -1.0",
    ),
    ('base = "nope"', "formulation.base: unknown formulation 'nope'"),
    (
        'name = "information-global"',
        "formulation.name: 'information-global' is already a formulation with other parts",
    ),
]


@pytest.mark.parametrize(("body", "message"), BAD)
def test_bad_tables_are_one_line_naming_the_key(body, message, tmp_path, capsys):
    head = '[formulation]\nname = "mine"\n' if not body.startswith("name") else "[formulation]\n"
    if body.startswith("["):
        text = head + "\n" + body + "\n"
    else:
        text = head + body + "\n"
    (tmp_path / "f.toml").write_text(text)
    code = main(["mission", "--formulation-file", str(tmp_path / "f.toml"), "--out",
                 str(tmp_path / "o"), "--no-progress"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"error: {tmp_path / 'f.toml'}: {message}" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[formulaton]\nname = 'x'\n", "no [formulation] table"),
        ("[formulation\n", "not valid TOML"),
        ("[formulation]\nhorizon = 3\n", "formulation.name: missing"),
    ],
)
def test_files_that_are_not_formulations(text, message, tmp_path, capsys):
    (tmp_path / "f.toml").write_text(text)
    assert main(["formulations", "show", str(tmp_path / "f.toml")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert main(["mission", "--formulation-file", str(tmp_path / "nope.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_a_catalogue_name_is_no_name_for_other_parts_but_the_same_parts_are_fine(tmp_path):
    text = formulation_io.dumps(formulations.get("classification-none"))
    assert repr(_load(text, tmp_path)) == repr(old("classification-none"))
    with pytest.raises(ValueError, match="already a formulation with other parts"):
        _load(text.replace("horizon = 7", "horizon = 6"), tmp_path)


# a part class of every kind of field, and one that is not a dataclass: the format
# follows the fields, whatever they are
@dataclasses.dataclass(frozen=True)
class Knobs:
    name: str = "knobs"
    scale: float = 1.0
    count: int = 3
    flag: bool = False
    levels: tuple[float, ...] = (1.0, 2.0)
    cap: float | None = None
    inner: object = dataclasses.field(default_factory=Information)

    def cell_value(self, scenario):
        return Information().cell_value(scenario)

    def at(self, t, budget_s, rng):
        return self


class Plain:
    def __init__(self, width: float = 2.0, label: str = "p"):
        self.width, self.label = float(width), label

    def __repr__(self):
        return f"Plain(width={self.width}, label={self.label!r})"


@pytest.fixture
def registry():
    """The part registry as it was, after the test."""
    kinds = {g: dict(k) for g, k in formulation_io._KINDS.items()}
    slots = dict(formulation_io._SLOTS)
    yield
    formulation_io._KINDS.clear()
    formulation_io._KINDS.update(kinds)
    formulation_io._SLOTS.clear()
    formulation_io._SLOTS.update(slots)


def test_registered_parts_of_any_fields_round_trip(registry, tmp_path):
    formulations.register_part("objective", "knobs", Knobs)
    formulations.register_part("lattice", "plain", Plain)
    formulations.register_part("objective", "knobs", Knobs)  # again: nothing happens
    with pytest.raises(ValueError, match="already registered"):
        formulations.register_part("objective", "knobs", Information)
    with pytest.raises(ValueError, match="reserved"):
        formulations.register_part("optimiser", "none", Plain)
    f = Knobs(scale=2.5, cap=4.0, levels=(3.0,), inner=Classification())
    table = formulation_io.to_table(f)
    assert table == {"kind": "knobs", "name": "knobs", "scale": 2.5, "count": 3,
                     "flag": False, "levels": [3.0], "cap": 4.0,
                     "inner": {"kind": "classification", "name": "classification"}}  # fmt: skip
    g = dataclasses.replace(formulations.get("information-none"), name="k", objective=f)
    back = formulation_io.loads(formulation_io.dumps(g))
    assert back.objective == f
    text = '[formulation]\nname = "k"\n[formulation.objective]\nkind = "knobs"\ncap = "none"\n'
    assert _load(text + "count = 5\n", tmp_path).objective == Knobs(count=5)
    with pytest.raises(ValueError, match=r"formulation.objective.count: must be an integer"):
        _load(text + "count = 5.5\n", tmp_path)
    h = _load('[formulation]\nname = "p"\nlattice = {kind = "plain", width = 3}\n', tmp_path)
    assert repr(h.lattice) == "Plain(width=3.0, label='p')"
    assert formulation_io.to_table(h)["lattice"] == {"kind": "plain", "width": 3.0, "label": "p"}


def test_an_unregistered_part_cannot_be_written():
    f = dataclasses.replace(formulations.get("information-none"), objective=Knobs())
    with pytest.raises(ValueError, match=r"formulation.objective: .*Knobs is not a registered"):
        formulation_io.dumps(f)


# --------------------------------------------------------------------- mission, sweep

STUDY = """budget_s = 10.0
[limits]
max_speed = 4.0

[formulation]
name = "quick-local"
base = "information-local"
[formulation.optimiser]
popsize = 4
iterations = 2
"""


def test_mission_flies_a_formulation_file_kept_in_the_scenario_file(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    out = tmp_path / "m"
    argv = ["mission", "--scenario", str(study), "--formulation-file", str(study),
            "--out", str(out), "--no-progress", "--no-reference"]  # fmt: skip
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith("quick-local seed 0: ")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["formulation"] == "quick-local" and summary["budget_s"] == 10.0
    with pytest.raises(SystemExit) as exc:
        main(["mission", "--formulation", "lawnmower", "--formulation-file", str(study),
              "--out", str(tmp_path / "n")])  # fmt: skip
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err


def _sweep(tmp_path, out, *extra):
    return main(["sweep", "--seeds", "0-1", "--budget", "10", "--jobs", "1", "--no-progress",
                 "--out", str(out), *extra])  # fmt: skip


def test_a_sweep_records_the_parts_and_refuses_a_resume_when_they_changed(tmp_path, capsys):
    f = tmp_path / "quick.toml"
    f.write_text(STUDY.split("\n\n", 1)[1])
    out = tmp_path / "s"
    assert _sweep(tmp_path, out, "--formulations", "lawnmower", "--formulation-file", str(f)) == 0
    settings = json.loads((out / "sweep.json").read_text())
    assert settings["formulations"] == ["lawnmower", "quick-local"]
    parts = settings["formulation_parts"]
    for label, rec in parts.items():
        assert formulation_io.digest(formulation_io.loads(rec["toml"])) == rec["sha256"]
        assert rec["toml"] == formulation_io.dumps(sweep.read_settings(out).formulation(label))
    assert formulation_io.loads(parts["quick-local"]["toml"]).optimiser.popsize == 4
    assert (out / "trials" / "quick-local" / "seed-1.json").exists()
    capsys.readouterr()
    # the same parts resume (nothing to do); other parts under the label are refused
    assert _sweep(tmp_path, out, "--formulations", "lawnmower", "--formulation-file", str(f)) == 0
    assert "0 run, 4 already done" in capsys.readouterr().out
    f.write_text(f.read_text().replace("popsize = 4", "popsize = 5"))
    assert _sweep(tmp_path, out, "--formulations", "lawnmower", "--formulation-file", str(f)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "formulation 'quick-local': its parts differ" in err, err
    # Fig. 1 of a label that only the formulation file defines flies as the sweep flew it
    f.write_text(f.read_text().replace("popsize = 5", "popsize = 4"))
    assert main(["figures", str(out), "--fig1-formulation", "quick-local"]) == 0
    assert (out / "figures" / "fig1_paths.png").exists()
    # only files, no --formulations: only the files are run
    assert _sweep(tmp_path, tmp_path / "t", "--formulation-file", str(f)) == 0
    assert json.loads((tmp_path / "t" / "sweep.json").read_text())["formulations"] == [
        "quick-local"
    ]


def test_a_sweep_recorded_with_the_old_rollout_keys_resumes(tmp_path, capsys):
    """sweep.json of a sweep run before the rollout was composed of parts records its
    table in the old keys: it reads as the same parts, so the sweep resumes."""
    f = tmp_path / "quick.toml"
    f.write_text(STUDY.split("\n\n", 1)[1].replace("quick-local", "quick-rollout")
                 + '[formulation.acceptance]\nkind = "rollout"\n')  # fmt: skip
    out = tmp_path / "s"
    assert main(["sweep", "--seeds", "0", "--budget", "10", "--jobs", "1", "--no-progress",
                 "--out", str(out), "--formulation-file", str(f)]) == 0  # fmt: skip
    settings = json.loads((out / "sweep.json").read_text())
    rec = settings["formulation_parts"]["quick-rollout"]
    new_keys = (
        '[formulation.acceptance.continuation]\nkind = "hops"\n\n'
        '[formulation.acceptance.verdict]\nkind = "best-total"\nconfidence = "none"\n\n'
        '[formulation.acceptance.candidates]\nkind = "none"\n\n'
    )
    assert new_keys in rec["toml"]
    old = (
        rec["toml"]
        .replace(new_keys, "")
        .replace(
            'kind = "rollout"\ndraws = 2\n',
            'kind = "rollout"\ndraws = 2\nconfidence = "none"\ncontinuation = "hops"\n'
            'dominance = false\nshrink = []\nchecks = "plans"\n',
        )
    )
    assert "verdict" not in old and old != rec["toml"]
    rec.update(toml=old, sha256=formulation_io.hashlib.sha256(old.encode()).hexdigest())
    (out / "sweep.json").write_text(json.dumps(settings, indent=2) + "\n")
    capsys.readouterr()
    assert main(["sweep", "--seeds", "0", "--budget", "10", "--jobs", "1", "--no-progress",
                 "--out", str(out), "--formulation-file", str(f)]) == 0  # fmt: skip
    assert "0 run, 1 already done" in capsys.readouterr().out
    # other parts under the label are still refused
    f.write_text(f.read_text().replace("popsize = 4", "popsize = 5"))
    assert main(["sweep", "--seeds", "0", "--budget", "10", "--jobs", "1", "--no-progress",
                 "--out", str(out), "--formulation-file", str(f)]) == 2  # fmt: skip
    assert "its parts differ" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('name = "a/b"\nbase = "lawnmower"\n', "cannot label a sweep's trials"),
        ('name = "information-local"\nbase = "information-local"\n', "listed twice"),
    ],
)
def test_sweep_labels_are_folder_names_and_distinct(body, message, tmp_path, capsys):
    f = tmp_path / "f.toml"
    f.write_text("[formulation]\n" + body)
    assert _sweep(tmp_path, tmp_path / "o", "--formulations", "information-local",
                  "--formulation-file", str(f)) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_old_sweep_folders_without_parts_still_resume(tmp_path):
    scenario = dataclasses.replace(Scenario(), budget_s=10.0)
    spec = sweep.SweepSpec.create(scenario, ["lawnmower"], (0,))
    out = tmp_path / "old"
    sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    settings = json.loads((out / "sweep.json").read_text())
    del settings["formulation_parts"]  # as sweeps wrote it before formulations were tables
    (out / "sweep.json").write_text(json.dumps(settings))
    assert sweep.read_settings(out).formulation_toml == ()
    (out / "trials" / "lawnmower" / "seed-0.json").unlink()
    report = sweep.run_sweep(out, spec, sweep.Backend("local", 1), progress=False)
    assert report.computed == 1 and not report.failed


# ---------------------------------------------------------------------------- the docs

DOC = (ROOT / "docs" / "formulations.md").read_text()


def _toml_default(cls, f):
    slot = formulation_io._slot(cls, f)
    if slot is not None:
        table = formulation_io._part_out(f.default, slot[0], "x", slot[1])
        return f'"{table["kind"]}"'
    return formulation_io._value(formulation_io._plain_out(f.default, "x"))


def test_the_docs_table_of_kinds_is_the_registry():
    section = DOC.split("### Every kind and its keys", 1)[1].split("\n#", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \| `([\w.+-]+)` \| (.*) \|$", section, flags=re.M)
    documented = {(g, k): keys for g, k, keys in rows}
    shipped = {(g, k.kind): k for g, ks in formulation_io.kinds().items() for k in ks.values()}
    assert set(documented) == set(shipped)
    for (group, kind), part in shipped.items():
        want = []
        for f in [] if part.factory else formulation_io.part_keys(part.cls):
            if group == "formulation" and f.name == "name":
                want.append("`name` (required)")
            else:
                want.append(f"`{f.name} = {_toml_default(part.cls, f)}`")
        assert documented[(group, kind)] == (", ".join(want) or "—"), (group, kind)


def test_the_docs_toml_examples_read(tmp_path):
    blocks = re.findall(r"```toml title=([\w.-]+)\n(.*?)```", DOC, flags=re.S)
    assert {name for name, _ in blocks} >= {"my-global.toml", "parts.toml"}
    for name, text in blocks:
        if name == "weed-squared.toml":
            continue  # needs the plugin: tests/test_plugins.py
        f = _load(text, tmp_path, name)
        assert formulation_io.loads(formulation_io.dumps(f)) is not None
    shown = re.search(r"```toml\n(\[formulation\]\nname = \"information-global-safe-nlp\".*?)```",
                      DOC, flags=re.S).group(1)  # fmt: skip
    shipped = ROOT / "formulations" / "catalogue" / "information-global-safe-nlp.toml"
    assert shown in shipped.read_text()


def _signature(func) -> str:
    import inspect

    out, star = [], False
    for p in inspect.signature(func).parameters.values():
        if p.kind is p.KEYWORD_ONLY and not star:
            out.append("*")
            star = True
        out.append(p.name if p.default is p.empty else f"{p.name}={p.default!r}")
    return ", ".join(out)


def test_the_docs_signatures_are_the_codes():
    calls = re.findall(r"`(formulations|formulation_io)\.(\w+)\(([^`]*)\)`", DOC)
    calls += [("formulation_io", n, a) for n, a in re.findall(
        r"`(to_table|from_table|dumps|loads|load|digest|same)\(([^`]*)\)`", DOC)]  # fmt: skip
    assert len(calls) >= 10
    for module, name, args in calls:
        func = getattr(formulations if module == "formulations" else formulation_io, name)
        assert args == _signature(func), (module, name)
