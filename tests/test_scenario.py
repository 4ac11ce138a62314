"""Scenario defaults and validation (issue 2, item 2).

Every invalid input must raise ``ValueError`` whose message names the parameter
and shows the offending value.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ipp_opt import (
    Camera,
    Classifier,
    FieldSpec,
    MaskField,
    PoissonWeeds,
    QuadraticCurve,
    Scenario,
    StartState,
    TableCurve,
    ThomasClusters,
    Thresholds,
    UAVLimits,
)

NAN = float("nan")


# --------------------------------------------------------------------------- defaults


def test_defaults_are_the_seed_papers():
    s = Scenario()
    assert (s.field.size_x, s.field.size_y, s.field.cell_size) == (50.0, 50.0, 0.5)
    assert s.field.shape == (100, 100)
    assert s.field.n_cells == 10_000
    assert isinstance(s.weeds, PoissonWeeds) and s.weeds.count == 120
    assert (s.limits.max_speed, s.limits.max_accel) == (3.0, 1.5)
    assert (s.limits.min_altitude, s.limits.max_altitude) == (1.0, 45.0)
    assert (s.camera.fov_x_deg, s.camera.fov_y_deg, s.camera.frequency_hz) == (60.0, 60.0, 0.2)
    assert s.camera.period_s == pytest.approx(5.0)
    assert (s.thresholds.non_weed, s.thresholds.weed) == (0.25, 0.75)
    assert s.budget_s == 300.0
    assert s.prior == 0.5
    # start: field centre, maximum altitude, at rest
    np.testing.assert_array_equal(s.start.position, [25.0, 25.0, 45.0])
    np.testing.assert_array_equal(s.start.velocity, np.zeros(3))
    np.testing.assert_array_equal(s.start.acceleration, np.zeros(3))


def test_default_start_follows_field_and_altitude_range():
    s = Scenario(field=FieldSpec(20.0, 30.0, 1.0), limits=UAVLimits(max_altitude=25.0))
    np.testing.assert_array_equal(s.start.position, [10.0, 15.0, 25.0])


def test_scenario_parts_are_frozen_and_start_arrays_read_only():
    s = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.budget_s = 10.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.field.cell_size = 1.0
    with pytest.raises(ValueError):
        s.start.position[0] = 3.0  # read-only array


def test_start_state_copies_its_input():
    p = np.array([1.0, 2.0, 3.0])
    st = StartState(p)
    p[0] = 99.0
    assert st.position[0] == 1.0


def test_sensor_and_truth():
    s = Scenario()
    sensor = s.sensor
    assert sensor.field is s.field and sensor.camera is s.camera
    assert sensor.classifier is s.classifier
    a = s.sample_truth(np.random.default_rng(7))
    b = s.sample_truth(np.random.default_rng(7))
    assert a.shape == (100, 100) and a.dtype == bool
    np.testing.assert_array_equal(a, b)


def test_sample_truth_checks_the_generators_shape():
    s = Scenario(weeds=MaskField(np.zeros((4, 4), bool)))
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        s.sample_truth(np.random.default_rng(0))


# --------------------------------------------------------------------------- invalid input

# (label, constructor, substrings the message must contain: the parameter and the value)
INVALID = [
    # field: non-positive sizes, NaN, cell size larger than / not dividing the field
    ("size_x zero", lambda: FieldSpec(size_x=0.0), ["field.size_x", "0.0"]),
    ("size_y negative", lambda: FieldSpec(size_y=-5.0), ["field.size_y", "-5.0"]),
    ("cell zero", lambda: FieldSpec(cell_size=0.0), ["field.cell_size", "0.0"]),
    ("cell negative", lambda: FieldSpec(cell_size=-0.5), ["field.cell_size", "-0.5"]),
    ("size_x nan", lambda: FieldSpec(size_x=NAN), ["field.size_x", "nan"]),
    ("cell nan", lambda: FieldSpec(cell_size=NAN), ["field.cell_size", "nan"]),
    ("size_y inf", lambda: FieldSpec(size_y=math.inf), ["field.size_y", "inf"]),
    ("size_x text", lambda: FieldSpec(size_x="wide"), ["field.size_x", "'wide'"]),
    ("cell > field", lambda: FieldSpec(cell_size=60.0), ["field.cell_size", "60.0"]),
    ("cell > size_y", lambda: FieldSpec(48.0, 2.0, 4.0), ["field.cell_size", "4.0", "size_y"]),
    ("cell not dividing", lambda: FieldSpec(cell_size=0.3), ["field.cell_size", "0.3"]),
    ("cell not dividing y", lambda: FieldSpec(50.0, 10.5, 1.0), ["field.size_y", "10.5"]),
    # UAV limits
    ("speed zero", lambda: UAVLimits(max_speed=0.0), ["limits.max_speed", "0.0"]),
    ("accel negative", lambda: UAVLimits(max_accel=-1.5), ["limits.max_accel", "-1.5"]),
    ("speed nan", lambda: UAVLimits(max_speed=NAN), ["limits.max_speed", "nan"]),
    ("min alt zero", lambda: UAVLimits(min_altitude=0.0), ["limits.min_altitude", "0.0"]),
    ("max alt nan", lambda: UAVLimits(max_altitude=NAN), ["limits.max_altitude", "nan"]),
    (
        "min alt == max",
        lambda: UAVLimits(min_altitude=45.0, max_altitude=45.0),
        ["limits.min_altitude", "45.0"],
    ),
    (
        "min alt > max",
        lambda: UAVLimits(min_altitude=30.0, max_altitude=20.0),
        ["limits.min_altitude", "30.0", "20.0"],
    ),
    # camera
    ("fov zero", lambda: Camera(fov_x_deg=0.0), ["camera.fov_x_deg", "0.0"]),
    ("fov 180", lambda: Camera(fov_y_deg=180.0), ["camera.fov_y_deg", "180.0"]),
    ("fov negative", lambda: Camera(fov_x_deg=-30.0), ["camera.fov_x_deg", "-30.0"]),
    ("fov 200", lambda: Camera(fov_y_deg=200.0), ["camera.fov_y_deg", "200.0"]),
    ("fov nan", lambda: Camera(fov_x_deg=NAN), ["camera.fov_x_deg", "nan"]),
    ("frequency zero", lambda: Camera(frequency_hz=0.0), ["camera.frequency_hz", "0.0"]),
    ("frequency nan", lambda: Camera(frequency_hz=NAN), ["camera.frequency_hz", "nan"]),
    # thresholds: probabilities outside (0, 1), NaN, order
    ("non_weed zero", lambda: Thresholds(non_weed=0.0), ["thresholds.non_weed", "0.0"]),
    ("weed one", lambda: Thresholds(weed=1.0), ["thresholds.weed", "1.0"]),
    ("weed 1.5", lambda: Thresholds(weed=1.5), ["thresholds.weed", "1.5"]),
    ("non_weed nan", lambda: Thresholds(non_weed=NAN), ["thresholds.non_weed", "nan"]),
    (
        "non_weed >= weed",
        lambda: Thresholds(non_weed=0.8, weed=0.7),
        ["thresholds.non_weed", "0.8", "0.7"],
    ),
    # scenario scalars
    ("budget zero", lambda: Scenario(budget_s=0.0), ["budget_s", "0.0"]),
    ("budget negative", lambda: Scenario(budget_s=-300.0), ["budget_s", "-300.0"]),
    ("budget nan", lambda: Scenario(budget_s=NAN), ["budget_s", "nan"]),
    ("prior zero", lambda: Scenario(prior=0.0), ["prior", "0.0"]),
    ("prior one", lambda: Scenario(prior=1.0), ["prior", "1.0"]),
    ("prior nan", lambda: Scenario(prior=NAN), ["prior", "nan"]),
    # classifier curves: probabilities outside (0, 1), NaN, malformed tables
    ("quad value > 1", lambda: QuadraticCurve(values=(0.96, 0.9, 1.2)), ["curve.values[2]", "1.2"]),
    ("quad value 0", lambda: QuadraticCurve(values=(0.0, 0.9, 0.6)), ["curve.values[0]", "0.0"]),
    ("quad value nan", lambda: QuadraticCurve(values=(0.96, NAN, 0.6)), ["curve.values[1]", "nan"]),
    (
        "quad height nan",
        lambda: QuadraticCurve(heights=(1.0, NAN, 30.0)),
        ["curve.heights[1]", "nan"],
    ),
    ("quad repeated", lambda: QuadraticCurve(heights=(1.0, 1.0, 30.0)), ["curve.heights", "1.0"]),
    ("table value 1", lambda: TableCurve((1.0, 10.0), (0.9, 1.0)), ["curve.values[1]", "1.0"]),
    ("table value nan", lambda: TableCurve((1.0, 10.0), (NAN, 0.5)), ["curve.values[0]", "nan"]),
    ("table height nan", lambda: TableCurve((1.0, NAN), (0.9, 0.5)), ["curve.heights[1]", "nan"]),
    ("table unsorted", lambda: TableCurve((10.0, 1.0), (0.9, 0.5)), ["curve.heights", "10.0"]),
    ("table lengths", lambda: TableCurve((1.0, 10.0), (0.9,)), ["curve.heights", "2", "1"]),
    # classifier: tp < fp at some altitude (swapped defaults: everywhere)
    (
        "tp < fp swapped",
        lambda: Scenario(
            classifier=Classifier(QuadraticCurve(values=(0.05, 0.08, 0.35)), QuadraticCurve())
        ),
        ["classifier.true_positive", "classifier.false_positive", "h = 1 m"],
    ),
    # only within 0.08 m of 20 m, between the altitudes of the validation grid: the
    # table's breakpoint must be checked too (fp = 0.62 > tp there)
    (
        "tp < fp near 20 m",
        lambda: Scenario(
            classifier=Classifier(
                TableCurve((1.0, 19.9, 20.0, 20.1, 45.0), (0.9, 0.65, 0.6, 0.65, 0.65)),
                TableCurve((1.0,), (0.62,)),
            )
        ),
        ["classifier.true_positive", "< 0.62", "h = 20 m"],
    ),
    # user callables: NaN and out-of-range probabilities are caught when validated
    (
        "callable nan",
        lambda: Scenario(classifier=Classifier(lambda h: np.full_like(h, NAN))),
        ["classifier.true_positive", "nan"],
    ),
    (
        "callable > 1",
        lambda: Scenario(classifier=Classifier(QuadraticCurve(), lambda h: np.full_like(h, 1.25))),
        ["classifier.false_positive", "1.25"],
    ),
    # start state: NaN, wrong shape, outside the field / altitude range
    ("start nan", lambda: StartState(np.array([1.0, NAN, 3.0])), ["start.position", "nan"]),
    (
        "velocity nan",
        lambda: StartState(np.zeros(3), velocity=[0.0, 0.0, NAN]),
        ["start.velocity", "nan"],
    ),
    (
        "accel shape",
        lambda: StartState(np.zeros(3), acceleration=np.zeros(2)),
        ["start.acceleration", "(2,)"],
    ),
    (
        "start outside x",
        lambda: Scenario(start=StartState(np.array([60.0, 25.0, 10.0]))),
        ["start.position", "60.0"],
    ),
    (
        "start outside y",
        lambda: Scenario(start=StartState(np.array([25.0, -0.5, 10.0]))),
        ["start.position", "-0.5"],
    ),
    (
        "start too high",
        lambda: Scenario(start=StartState(np.array([25.0, 25.0, 50.0]))),
        ["start.position", "50.0"],
    ),
    (
        "start too low",
        lambda: Scenario(start=StartState(np.array([25.0, 25.0, 0.5]))),
        ["start.position", "0.5"],
    ),
    # weed generators
    ("count negative", lambda: PoissonWeeds(count=-1), ["weeds.count", "-1"]),
    ("count fractional", lambda: PoissonWeeds(count=2.5), ["weeds.count", "2.5"]),
    ("count bool", lambda: PoissonWeeds(count=True), ["weeds.count", "True"]),
    ("clusters zero", lambda: ThomasClusters(n_clusters=0), ["weeds.n_clusters", "0"]),
    ("spread zero", lambda: ThomasClusters(spread=0.0), ["weeds.spread", "0.0"]),
    ("spread nan", lambda: ThomasClusters(spread=NAN), ["weeds.spread", "nan"]),
    # wrong component types
    ("field type", lambda: Scenario(field=(50, 50, 0.5)), ["field", "(50, 50, 0.5)"]),
    ("weeds type", lambda: Scenario(weeds=120), ["weeds", "120"]),
    ("start type", lambda: Scenario(start=(25, 25, 45)), ["start", "(25, 25, 45)"]),
]


@pytest.mark.parametrize("make, needles", [c[1:] for c in INVALID], ids=[c[0] for c in INVALID])
def test_invalid_input_raises_value_error_naming_parameter_and_value(make, needles):
    with pytest.raises(ValueError) as info:
        make()
    message = str(info.value)
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"


def test_valid_edge_values_are_accepted():
    # the limits of the open/closed ranges that are allowed
    FieldSpec(0.5, 0.5, 0.5)  # a single cell
    FieldSpec(10.0, 0.3, 0.1)  # 0.3 / 0.1 is not exactly 3 in floating point
    Camera(fov_x_deg=179.9, fov_y_deg=0.1)
    edge = FieldSpec(clearance_m=0.0)  # without a clearance the edges are allowed
    Scenario(field=edge, start=StartState(np.array([0.0, 50.0, 1.0])))  # corner, lowest
    Scenario(field=edge, start=StartState(np.array([50.0, 0.0, 45.0])))
    Scenario(start=StartState(np.array([1.0, 49.0, 1.0])))  # on the default 1 m clearance
    # tp == fp (uninformative) is allowed; tp < fp is not
    Scenario(classifier=Classifier(TableCurve((1.0,), (0.5,)), TableCurve((1.0,), (0.5,))))


def test_classifier_validated_only_within_the_altitude_range():
    # tp < fp only above 30 m: fine for a UAV limited to 25 m, an error up to 45 m
    clf = Classifier(
        TableCurve((1.0, 30.0, 40.0), (0.9, 0.6, 0.3)),
        TableCurve((1.0, 30.0, 40.0), (0.1, 0.4, 0.45)),
    )
    Scenario(classifier=clf, limits=UAVLimits(max_altitude=25.0))
    with pytest.raises(ValueError, match="classifier.true_positive"):
        Scenario(classifier=clf)


# ------------------------------------------------------- what every mission checks at start


def _moving(position, velocity, **kw) -> Scenario:
    return Scenario(
        budget_s=10.0, start=StartState(np.array(position, float), np.array(velocity, float)), **kw
    )


@pytest.mark.parametrize(
    ("kwargs", "needles"),
    [
        ({"velocity": [3.5, 0.0, 0.0]}, ["start.velocity", "3.5", "limits.max_speed"]),
        ({"acceleration": [0.0, 2.0, 0.0]}, ["start.acceleration", "2.0", "limits.max_accel"]),
    ],
)
def test_a_start_beyond_the_limits_is_refused_at_construction(kwargs, needles):
    with pytest.raises(ValueError) as info:
        Scenario(start=StartState(np.array([25.0, 25.0, 30.0]), **kwargs))
    for needle in needles:
        assert needle in str(info.value)
    # at the limit itself: fine
    Scenario(start=StartState(np.array([25.0, 25.0, 30.0]), np.array([3.0, 0.0, 0.0])))


def _mission_fails(scenario, name) -> str:
    import formulations
    from ipp_opt.planning.mission import run_mission

    with pytest.raises((ValueError, RuntimeError)) as info:
        run_mission(scenario, formulations.get(name), seed=0)
    return str(info.value)


@pytest.mark.parametrize(
    ("make", "needle", "formulations"),
    [
        # a mask of another shape than the field's grid: every mission fails drawing it
        (
            lambda: Scenario(budget_s=10.0, weeds=MaskField(np.zeros((10, 10), bool))),
            "mask shape (10, 10)",
            ("information-none", "lawnmower"),
        ),
        # 1 m from the west edge at 3 m/s westwards: no stop inside (3 m needed)
        (
            lambda: _moving([1.0, 25.0, 30.0], [-3.0, 0.0, 0.0]),
            "cannot be brought to rest",
            ("lawnmower",),  # the planner's failure takes 20 s of failed repairs
        ),
        # towards the east edge: the lawnmower's first leg (every mission's reference)
        (
            lambda: _moving([45.0, 25.0, 30.0], [2.0, 0.0, 0.5]),
            "the lawnmower",
            ("lawnmower",),
        ),
    ],
    ids=["mask-shape", "cannot-stop", "lawnmower-start"],
)
def test_check_mission_start_refuses_what_the_missions_refuse(make, needle, formulations):
    from ipp_opt.planning.start import check_mission_start

    scenario = make()
    with pytest.raises(ValueError) as info:
        check_mission_start(scenario)
    assert needle in str(info.value) and len(str(info.value).splitlines()) == 1
    for name in formulations:  # and the missions do fail there
        _mission_fails(scenario, name)


def test_a_scenario_that_passes_the_check_starts_its_missions():
    import formulations
    from ipp_opt.planning.mission import run_mission
    from ipp_opt.planning.start import check_mission_start

    scenario = _moving([25.0, 25.0, 30.0], [2.5, 0.0, 0.0])
    check_mission_start(scenario)
    for name in ("information-none", "lawnmower"):
        result = run_mission(scenario, formulations.get(name), seed=0)
        assert result.trajectory.duration == pytest.approx(10.0)
    check_mission_start(Scenario())  # the default, at rest: nothing to plan


def test_a_field_whose_missions_need_gigabytes_is_refused_up_front():
    import time

    from ipp_opt.field import MAX_GRID_CELLS
    from ipp_opt.scenario import MAX_MISSION_BYTES, mission_bytes

    field = FieldSpec(size_x=1500.0, size_y=1500.0)  # 9 million cells: under the cell cap
    assert field.n_cells < MAX_GRID_CELLS
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        Scenario(field=field)
    assert time.perf_counter() - t0 < 1.0  # before anything is allocated
    msg = str(info.value)
    assert "9,000,000 cells" in msg and "4 GB" in msg and "budget_s=300.0" in msg
    # the same field with a few images fits, and a smaller one with the default budget
    assert mission_bytes(field.n_cells, 1 + 10 * 0.2) < MAX_MISSION_BYTES
    Scenario(field=field, budget_s=10.0)
    Scenario(field=FieldSpec(size_x=690.0, size_y=690.0))
