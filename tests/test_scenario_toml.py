"""Scenario files: TOML round trips every part; bad files give one-line errors naming the key."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from ipp_opt import scenario_io
from ipp_opt.cli import main
from ipp_opt.field import FieldSpec, MaskField, PoissonWeeds, ThomasClusters
from ipp_opt.scenario import Scenario, StartState, Thresholds, UAVLimits
from ipp_opt.sensor import Camera, Classifier, QuadraticCurve, TableCurve


def _fields_equal(a: Scenario, b: Scenario) -> None:
    """Field-by-field equality, independent of scenario_io.same (the oracle under test)."""
    assert a.field == b.field
    assert a.limits == b.limits
    assert a.camera == b.camera
    assert a.classifier == b.classifier
    assert a.thresholds == b.thresholds
    assert a.budget_s == b.budget_s and a.prior == b.prior
    for k in ("position", "velocity", "acceleration"):
        np.testing.assert_array_equal(getattr(a.start, k), getattr(b.start, k))
    if isinstance(a.weeds, MaskField):
        assert isinstance(b.weeds, MaskField)
        np.testing.assert_array_equal(a.weeds.mask, b.weeds.mask)
    else:
        assert type(a.weeds) is type(b.weeds) and a.weeds == b.weeds


def _odd_scenario() -> Scenario:
    """Every part away from its default, with awkward floats."""
    return Scenario(
        field=FieldSpec(size_x=30.0, size_y=20.0, cell_size=0.25),
        weeds=ThomasClusters(count=77, n_clusters=3, spread=1.0 / 3.0),
        limits=UAVLimits(max_speed=2.2, max_accel=0.1 + 0.2, min_altitude=2.0, max_altitude=33.3),
        camera=Camera(fov_x_deg=45.5, fov_y_deg=70.0, frequency_hz=1.0 / 3.0),
        classifier=Classifier(
            true_positive=TableCurve(heights=(2.0, 12.0, 33.3), values=(0.97, 0.9, 0.7)),
            false_positive=QuadraticCurve(values=(0.04, 0.1, 0.3)),
        ),
        thresholds=Thresholds(non_weed=0.2, weed=0.8),
        budget_s=123.456,
        prior=0.3,
        start=StartState(
            np.array([1.5, 2.5, 10.0]), np.array([0.1, -0.2, 0.0]), np.array([0.0, 0.0, 1e-3])
        ),
    )


def test_default_round_trips():
    s = Scenario()
    back = scenario_io.loads(scenario_io.dumps(s))
    _fields_equal(s, back)
    assert scenario_io.same(s, back)


def test_non_default_values_round_trip(tmp_path):
    s = _odd_scenario()
    path = tmp_path / "s.toml"
    path.write_text(scenario_io.dumps(s))
    back = scenario_io.load(path)
    _fields_equal(s, back)
    assert scenario_io.dumps(back) == scenario_io.dumps(s)  # a fixed point


def test_same_detects_a_difference():
    a = _odd_scenario()
    assert not scenario_io.same(a, dataclasses.replace(a, budget_s=100.0))
    assert not scenario_io.same(a, dataclasses.replace(a, weeds=PoissonWeeds(77)))


def test_poisson_weeds_and_omitted_start(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[weeds]\nkind = "poisson"\ncount = 40\n[field]\nsize_x = 20\nsize_y = 30\n')
    s = scenario_io.load(path)
    assert s.weeds == PoissonWeeds(40)
    np.testing.assert_array_equal(s.start.position, [10.0, 15.0, 45.0])  # centre, max altitude


def test_mask_path_is_relative_to_the_file_and_round_trips(tmp_path):
    field = FieldSpec(size_x=5.0, size_y=4.0, cell_size=0.5)
    mask = np.random.default_rng(0).random(field.shape) < 0.3
    (tmp_path / "maps").mkdir()
    np.save(tmp_path / "maps" / "m.npy", mask)
    path = tmp_path / "s.toml"
    path.write_text(
        "[field]\nsize_x = 5.0\nsize_y = 4.0\ncell_size = 0.5\n"
        '[weeds]\nkind = "mask"\npath = "maps/m.npy"\n'
    )
    s = scenario_io.load(path)
    np.testing.assert_array_equal(s.weeds.mask, mask)
    # written back as a path (absolute) and read from anywhere
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "t.toml").write_text(scenario_io.dumps(s))
    _fields_equal(s, scenario_io.load(other / "t.toml"))
    # inline: self-contained, the cells themselves
    text = scenario_io.dumps(s, inline_mask=True)
    assert tomllib.loads(text)["weeds"]["rows"][0].strip("01") == ""
    (tmp_path / "maps" / "m.npy").unlink()
    _fields_equal(s, scenario_io.loads(text))


def test_default_command_prints_a_readable_default(capsys):
    assert main(["scenario", "--default"]) == 0
    text = capsys.readouterr().out
    data = tomllib.loads(text)
    assert data["limits"]["max_speed"] == 3.0 and data["weeds"]["count"] == 120
    _fields_equal(Scenario(), scenario_io.loads(text))


BAD = [
    ("[limits]\nmax_sped = 3.0\n", "limits.max_sped"),
    ("budgett_s = 3.0\n", "budgett_s"),
    ('[limits]\nmax_speed = "fast"\n', "limits.max_speed"),
    ("[limits]\nmax_speed = -1.0\n", "limits.max_speed"),
    ("[camera]\nfrequency_hz = true\n", "camera.frequency_hz"),
    ('[weeds]\nkind = "thomas"\nn_clusters = 2.5\n', "weeds.n_clusters"),
    ('[weeds]\nkind = "clumps"\n', "weeds.kind"),
    ('[weeds]\nkind = "mask"\npath = "nope.npy"\n', "weeds.path"),
    ('[weeds]\nkind = "poisson"\nspread = 2.0\n', "weeds.spread"),
    ("[start]\nposition = [1.0, 2.0]\n", "start.position"),
    ("[start]\nposition = [25.0, 25.0, 100.0]\n", "start.position"),
    ("[classifier.true_positive]\nvalues = [0.9, 0.8, 1.2]\n", "classifier.true_positive"),
    ("[classifier]\nfalse_pos = 1\n", "classifier.false_pos"),
    ("field = 3\n", "field"),
    ("[limits\nmax_speed = 3\n", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "key"), BAD)
def test_bad_files_give_one_line_errors_naming_the_key(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=key.replace(".", r"\.").replace("[", r"\[")):
        scenario_io.load(path)
    assert main(["scenario", str(path)]) == 2
    err = capsys.readouterr().err
    assert key in err and err.count("\n") == 1


def test_missing_and_unreadable_files(tmp_path, capsys):
    with pytest.raises(ValueError, match="does not exist"):
        scenario_io.load(tmp_path / "nope.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    assert main(["scenario", str(tmp_path / "bin.toml")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_unwritable_parts_are_clear_errors():
    class Odd:
        def sample(self, field, rng):
            return np.zeros(field.shape, bool)

    with pytest.raises(ValueError, match="weeds of type Odd"):
        scenario_io.dumps(Scenario(weeds=Odd()))


@dataclasses.dataclass(frozen=True)
class _Polygonal:
    size: float = 1.0
    boundary: tuple[tuple[float, float], ...] | None = None


def test_parts_with_polygon_and_optional_fields_read_and_write():
    """A part that gains array-of-points or optional fields (e.g. a field boundary)
    reads and writes without changes to scenario_io."""
    part = scenario_io._flat(_Polygonal, {"boundary": [[0, 0], [4, 0], [2, 3.5]]}, "field")
    assert part.boundary == ((0.0, 0.0), (4.0, 0.0), (2.0, 3.5))
    text = "\n".join(scenario_io._lines(dataclasses.asdict(part)))
    assert scenario_io._flat(_Polygonal, tomllib.loads(text), "field") == part
    assert scenario_io._lines(dataclasses.asdict(_Polygonal())) == ["size = 1.0"]  # None left out
    with pytest.raises(ValueError, match=r"field\.boundary\[1\]\[0\] must be a number"):
        scenario_io._flat(_Polygonal, {"boundary": [[0, 0], ["x", 0]]}, "field")


TRICKY = ["Feld-Ü/maske ß.npy", "🌱 weeds", 'quote " and \\ backslash', "tab\tnew\nline", "del\x7f"]


@pytest.mark.parametrize("text", TRICKY, ids=["latin", "astral", "quotes", "controls", "del"])
def test_strings_are_written_as_toml_reads_them(text):
    # JSON's escapes (the old writer) break the astral one: TOML has no surrogate pairs
    line = "\n".join(scenario_io._lines({"v": text}))
    assert tomllib.loads(line)["v"] == text


def test_a_non_ascii_mask_path_round_trips(tmp_path, capsys):
    field = FieldSpec(size_x=5.0, size_y=4.0, cell_size=0.5)
    mask = np.random.default_rng(1).random(field.shape) < 0.4
    folder = tmp_path / "Äcker 🌱" / "Feld-Ü"
    folder.mkdir(parents=True)
    np.save(folder / "maske-ß.npy", mask)
    path = tmp_path / "szenario-é.toml"
    path.write_text(
        "[field]\nsize_x = 5.0\nsize_y = 4.0\ncell_size = 0.5\n"
        '[weeds]\nkind = "mask"\npath = "Äcker 🌱/Feld-Ü/maske-ß.npy"\n',
        encoding="utf-8",
    )
    s = scenario_io.load(path)
    text = scenario_io.dumps(s)
    assert tomllib.loads(text)["weeds"]["path"] == str(folder / "maske-ß.npy")
    back = tmp_path / "back.toml"
    back.write_text(text, encoding="utf-8")
    _fields_equal(s, scenario_io.load(back))
    assert scenario_io.dumps(scenario_io.load(back)) == text  # a fixed point
    # the command prints it the same, and its output reads back
    assert main(["scenario", str(path)]) == 0
    printed = capsys.readouterr().out
    assert printed == text
    _fields_equal(s, scenario_io.loads(printed))
    # relative to an ancestor folder, the path stays relative (and non-ASCII)
    rel = scenario_io.dumps(s, relative_to=tmp_path)
    assert tomllib.loads(rel)["weeds"]["path"] == "Äcker 🌱/Feld-Ü/maske-ß.npy"
    _fields_equal(s, scenario_io.loads(rel, base_dir=tmp_path))


def test_the_scenario_command_checks_what_missions_check(tmp_path, capsys):
    np.save(tmp_path / "small.npy", np.zeros((4, 4), bool))
    bad = {
        "mask.toml": ('[weeds]\nkind = "mask"\npath = "small.npy"\n', "mask shape (4, 4)"),
        "fast.toml": (
            "[start]\nposition = [25.0, 25.0, 30.0]\nvelocity = [4.0, 0.0, 0.0]\n",
            "start.velocity",
        ),  # fmt: skip
        "zone.toml": (
            "[[field.no_fly]]\npolygon = [[20.0, 20.0], [30.0, 20.0], [30.0, 30.0], [20.0, 30.0]]\n"
            "[start]\nposition = [25.0, 25.0, 30.0]\n",
            "field.no_fly[0]",
        ),
    }
    for name, (text, needle) in bad.items():
        (tmp_path / name).write_text(text)
        assert main(["scenario", str(tmp_path / name)]) == 2, name
        captured = capsys.readouterr()
        assert captured.out == "" and needle in captured.err and captured.err.count("\n") == 1
