"""Camera footprint and height-dependent classifier (issue 2, item 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ipp_opt import (
    Camera,
    Classifier,
    FieldSpec,
    OccupancyGrid,
    QuadraticCurve,
    Scenario,
    Sensor,
    TableCurve,
)

TP_POINTS = ((1.0, 0.96), (10.0, 0.90), (30.0, 0.60))
FP_POINTS = ((1.0, 0.05), (10.0, 0.08), (30.0, 0.35))
CURVE_TOL = 1e-12  # the quadratic through three points, in double precision
N_SIGMA = 5.0  # statistical tolerance of sampled frequencies, in standard errors
EDGE_SLACK = 1e-7  # metres: cell centres this close to a footprint edge may go either way


def lagrange(points, h):
    """The quadratic through three (h, p) points, by Lagrange's formula."""
    (h0, p0), (h1, p1), (h2, p2) = points
    return (p0 * (h - h1) * (h - h2) / ((h0 - h1) * (h0 - h2))
            + p1 * (h - h0) * (h - h2) / ((h1 - h0) * (h1 - h2))
            + p2 * (h - h0) * (h - h1) / ((h2 - h0) * (h2 - h1)))


def first_half_crossing(points):
    """Smallest altitude above the first point where the quadratic equals 0.5."""
    hs = np.array([p[0] for p in points])
    a, b, c = np.linalg.solve(np.vander(hs, 3), [p[1] for p in points])
    c -= 0.5
    disc = math.sqrt(b * b - 4 * a * c)
    roots = sorted(((-b - disc) / (2 * a), (-b + disc) / (2 * a)))
    return min(r for r in roots if r > hs[0])


def fresh_sensor(field=None, camera=None, classifier=None):
    return Sensor(field or FieldSpec(), camera or Camera(), classifier or Classifier())


# --------------------------------------------------------------------------- classifier curves


def test_default_curves_pass_through_their_defining_points():
    clf = Classifier()
    for h, p in TP_POINTS:
        assert abs(float(clf.true_positive(h)) - p) < CURVE_TOL
    for h, p in FP_POINTS:
        assert abs(float(clf.false_positive(h)) - p) < CURVE_TOL
    hs = np.linspace(1.0, 30.0, 59)
    np.testing.assert_allclose(clf.true_positive(hs), lagrange(TP_POINTS, hs), atol=CURVE_TOL)
    np.testing.assert_allclose(clf.false_positive(hs), lagrange(FP_POINTS, hs), atol=CURVE_TOL)


def test_curves_are_uninformative_from_where_they_reach_one_half():
    clf = Classifier()
    for curve, points, approx in ((clf.true_positive, TP_POINTS, 34.5),
                                  (clf.false_positive, FP_POINTS, 36.6)):
        h_sat = first_half_crossing(points)
        assert abs(h_sat - approx) < 0.05
        assert curve.saturation_height == pytest.approx(h_sat, abs=1e-9)
        sat = curve.saturation_height
        above = np.array([sat, sat + 1e-6, 40.0, 45.0, 100.0, 1e4])
        np.testing.assert_array_equal(curve(above), 0.5)
        # continuous at the switch, and on the informative side just below it
        assert float(curve(h_sat - 1e-6)) == pytest.approx(0.5, abs=1e-6)
        below = curve(np.linspace(1.0, h_sat - 1e-3, 200))
        assert np.all(below > 0.5) if points is TP_POINTS else np.all(below < 0.5)
    # tp >= fp everywhere on the altitude range; both 0.5 from 36.6 m
    hs = np.linspace(1.0, 45.0, 881)
    tp, fp = clf.likelihoods(hs)
    assert np.all(tp >= fp)
    assert np.all((tp[hs > 36.6] == 0.5) & (fp[hs > 36.6] == 0.5))


def test_quadratic_curve_coefficients_and_custom_points():
    curve = QuadraticCurve(heights=(2.0, 5.0, 8.0), values=(0.9, 0.8, 0.55))
    pts = ((2.0, 0.9), (5.0, 0.8), (8.0, 0.55))
    np.testing.assert_allclose(np.polyval(curve.coefficients, [2.0, 5.0, 8.0]), [0.9, 0.8, 0.55])
    assert curve.saturation_height == pytest.approx(first_half_crossing(pts))
    # a curve that never reaches 0.5 is not held within any altitude that matters (the
    # fit's rounding noise may put a spurious crossing at tens of thousands of km)
    flat = QuadraticCurve(heights=(1.0, 2.0, 3.0), values=(0.9, 0.9, 0.9))
    assert flat.saturation_height > 1e6
    assert float(flat(1e3)) == pytest.approx(0.9)


def test_table_curve_interpolates_linearly_and_holds_its_ends():
    curve = TableCurve((1.0, 10.0, 30.0), (0.9, 0.8, 0.5))
    h = np.array([0.0, 1.0, 5.5, 10.0, 20.0, 25.0, 30.0, 45.0])
    expected = [0.9, 0.9, 0.85, 0.8, 0.65, 0.575, 0.5, 0.5]
    np.testing.assert_allclose(curve(h), expected, atol=1e-15)
    assert float(TableCurve((3.0,), (0.7,))(100.0)) == 0.7
    # as the classifier's curves
    clf = Classifier(curve, TableCurve((1.0, 30.0), (0.1, 0.4)))
    tp, fp = clf.likelihoods(np.array([1.0, 15.5]))
    np.testing.assert_allclose(tp, [0.9, 0.7175])  # 0.8 - 0.3 * 5.5 / 20
    np.testing.assert_allclose(fp, [0.1, 0.25])  # 0.1 + 0.3 * 14.5 / 29


def test_increments_are_the_log_likelihood_ratios():
    clf = Classifier()
    hit, miss = clf.increments(10.0)  # tp = 0.90, fp = 0.08 at 10 m
    assert float(hit) == pytest.approx(2.4203681286504293, abs=1e-12)  # ln(0.90 / 0.08)
    assert float(miss) == pytest.approx(-2.2192034840549946, abs=1e-12)  # ln(0.10 / 0.92)
    hit, miss = clf.increments(np.array([1.0, 30.0, 40.0]))
    np.testing.assert_allclose(hit, [math.log(0.96 / 0.05), math.log(0.60 / 0.35), 0.0], atol=1e-12)
    np.testing.assert_allclose(miss, [math.log(0.04 / 0.95), math.log(0.40 / 0.65), 0.0],
                               atol=1e-12)
    h = np.linspace(1.0, 45.0, 50)
    l_hit, l_miss, l_star = clf.ml_model(h)
    np.testing.assert_array_equal(l_hit, clf.increments(h)[0])
    np.testing.assert_array_equal(l_miss, clf.increments(h)[1])
    np.testing.assert_array_equal(l_star, clf.ml_threshold(h))
    tp, fp, *ml = clf.model(h)  # the simulation's one call: likelihoods and ML model
    np.testing.assert_array_equal(tp, clf.likelihoods(h)[0])
    np.testing.assert_array_equal(fp, clf.likelihoods(h)[1])
    for got, want in zip(ml, (l_hit, l_miss, l_star), strict=True):
        np.testing.assert_array_equal(got, want)
    # elementwise: a subset of altitudes gets the values the whole array got
    np.testing.assert_array_equal(clf.model(h[::7])[0], tp[::7])


def ml_weed_direct(p, tp, fp):
    """The ML observation's definition: P(z = weed) = p tp + (1 - p) fp > 1/2."""
    return p * tp + (1.0 - p) * fp > 0.5


def test_ml_threshold_matches_its_definition():
    clf = Classifier()
    p = np.linspace(1e-4, 1 - 1e-4, 2001)
    logit_p = np.log(p / (1 - p))
    for h in (1.0, 2.0, 4.0, 8.66, 10.0, 20.0, 30.0, 34.0, 35.0, 40.0):
        tp, fp = (float(v) for v in clf.likelihoods(h))
        direct = ml_weed_direct(p, tp, fp)
        decided = logit_p > clf.ml_threshold(h)
        margin = np.abs(p * tp + (1 - p) * fp - 0.5)
        clear = margin > 1e-9  # leave out exact ties
        np.testing.assert_array_equal(decided[clear], direct[clear], err_msg=f"h = {h}")
    # hand-computed threshold at 10 m: p* = (0.5 - 0.08) / (0.90 - 0.08)
    p_star = 0.42 / 0.82
    assert float(clf.ml_threshold(10.0)) == pytest.approx(math.log(p_star / (1 - p_star)))
    # where tp = fp the observation changes nothing; the threshold is 0 by convention
    assert float(clf.ml_threshold(40.0)) == 0.0


@pytest.mark.parametrize(
    "tp, fp, expect_weed",
    [(0.9, 0.6, True),  # fp > 1/2: "weed" is the more likely observation for every p
     (0.4, 0.1, False)],  # tp < 1/2: never
)
def test_ml_threshold_extremes_hold_beyond_any_clamp(tp, fp, expect_weed):
    clf = Classifier(TableCurve((1.0,), (tp,)), TableCurve((1.0,), (fp,)))
    sensor = fresh_sensor(FieldSpec(2.0, 2.0, 0.5), classifier=clf)
    for level in (-60.0, -20.0, 0.0, 20.0, 60.0):  # a grid may use clamp > 20
        grid = OccupancyGrid((4, 4), clamp=100.0)
        grid.update((slice(None), slice(None)), level)
        m = sensor.observe_ml(grid.logodds, (1.0, 1.0, 5.0))
        hit, miss = (float(v) for v in clf.increments(5.0))
        np.testing.assert_array_equal(m.logodds, hit if expect_weed else miss,
                                      err_msg=f"log-odds {level}")


def test_validate_checks_range_and_order():
    Classifier().validate(1.0, 45.0)
    bad = Classifier(TableCurve((1.0, 45.0), (0.9, 0.3)), TableCurve((1.0, 45.0), (0.1, 0.4)))
    bad.validate(1.0, 20.0)  # tp(20) = 0.63 > fp(20) = 0.23
    with pytest.raises(ValueError, match="true_positive must be >= classifier.false_positive"):
        bad.validate(1.0, 45.0)
    with pytest.raises(ValueError, match=r"false_positive must lie in \(0, 1\)"):
        Classifier(false_positive=lambda h: np.zeros_like(h)).validate(1.0, 45.0)


# --------------------------------------------------------------------------- footprint


def window_cells(w):
    iy0, iy1, ix0, ix1 = (int(v) for v in w)
    return max(iy1 - iy0, 0) * max(ix1 - ix0, 0)


def test_half_extent():
    cam = Camera()
    hx, hy = cam.half_extent(8.66)
    assert float(hx) == pytest.approx(5.0, abs=2e-4)  # 8.66 tan 30 deg = 4.99985 m
    assert float(hy) == float(hx)
    hx, hy = Camera(fov_x_deg=90.0, fov_y_deg=30.0).half_extent(np.array([2.0, 10.0]))
    np.testing.assert_allclose(hx, [2.0, 10.0])
    t15 = math.tan(math.radians(15.0))
    np.testing.assert_allclose(hy, [2.0 * t15, 10.0 * t15])


# Expected windows [iy0, iy1, ix0, ix1] worked out by hand on the default field
# (cell centres at 0.25, 0.75, ..., 49.75 m; half side h tan 30 deg):
#   8.66 m: half 4.99985 -> centres 20.25..29.75 from (25, 25): cells 40..59 (20 x 20)
#   1 m:    half 0.57735 -> centres 24.75, 25.25: cells 49..50 (2 x 2)
#   20 m:   half 11.547  -> centres 13.75..36.25: cells 27..72 (46 x 46)
#   45 m:   half 25.98   -> the whole field
FOOTPRINTS = [
    ((25.0, 25.0, 8.66), (40, 60, 40, 60)),
    ((25.0, 25.0, 1.0), (49, 51, 49, 51)),
    ((25.0, 25.0, 20.0), (27, 73, 27, 73)),
    ((25.0, 25.0, 45.0), (0, 100, 0, 100)),
    # off the cell grid: x 10.1 +- 4.99985 -> centres 5.25..14.75 (cells 10..29);
    # y 30.3 -> centres 25.75..35.25 (cells 51..70)
    ((10.1, 30.3, 8.66), (51, 71, 10, 30)),
    # corners and edges: clipped to the field
    ((0.0, 0.0, 8.66), (0, 10, 0, 10)),
    ((50.0, 50.0, 8.66), (90, 100, 90, 100)),
    ((0.0, 50.0, 20.0), (77, 100, 0, 23)),  # 11.547 m reaches centres 0.25..11.25 / 38.75..49.75
    ((25.0, 0.0, 20.0), (0, 23, 27, 73)),
    ((-3.0, 25.0, 8.66), (40, 60, 0, 4)),  # outside, but the footprint overlaps 2 m
    # outside the field: empty
    ((-20.0, 25.0, 8.66), None),
    ((25.0, 80.0, 10.0), None),
    ((60.0, 60.0, 1.0), None),
]


@pytest.mark.parametrize("pose, expected", FOOTPRINTS)
def test_footprint_windows(pose, expected):
    w = Camera().windows(FieldSpec(), np.array([pose]))
    assert w.shape == (1, 4) and w.dtype.kind == "i"
    if expected is None:
        assert window_cells(w[0]) == 0
    else:
        assert tuple(int(v) for v in w[0]) == expected


def test_footprint_cell_counts_at_the_centre():
    w = Camera().windows(FieldSpec(), [[25, 25, 8.66], [25, 25, 1.0], [25, 25, 20.0]])
    assert [window_cells(r) for r in w] == [400, 4, 46 * 46]


def brute_force_cells(field, camera, pose, slack):
    """Boolean (ny, nx): cells whose centre lies in the footprint grown by ``slack``."""
    x, y, h = pose
    hx, hy = (float(v) for v in camera.half_extent(max(h, 0.0)))
    xs, ys = field.cell_centres()
    inx = np.abs(xs - x) <= hx + slack
    iny = np.abs(ys - y) <= hy + slack
    return iny[:, None] & inx[None, :]


FIELDS = [FieldSpec(), FieldSpec(20.0, 12.0, 1.0), FieldSpec(7.5, 10.0, 2.5)]


@settings(max_examples=150, deadline=None)
@given(
    field_index=st.integers(0, len(FIELDS) - 1),
    fov=st.tuples(st.floats(5.0, 170.0), st.floats(5.0, 170.0)),
    poses=st.lists(
        st.tuples(st.floats(-30.0, 80.0), st.floats(-30.0, 80.0), st.floats(0.0, 50.0)),
        min_size=1, max_size=6),
)
def test_windows_match_a_brute_force_oracle(field_index, fov, poses):
    field = FIELDS[field_index]
    cam = Camera(fov_x_deg=fov[0], fov_y_deg=fov[1])
    windows = cam.windows(field, np.array(poses))
    assert windows.shape == (len(poses), 4)
    for pose, w in zip(poses, windows, strict=True):
        seen = np.zeros(field.shape, bool)
        iy0, iy1, ix0, ix1 = w
        assert 0 <= iy0 <= iy1 <= field.shape[0] and 0 <= ix0 <= ix1 <= field.shape[1]
        seen[iy0:iy1, ix0:ix1] = True
        surely = brute_force_cells(field, cam, pose, -EDGE_SLACK)
        maybe = brute_force_cells(field, cam, pose, EDGE_SLACK)
        assert np.all(seen[surely]), f"missed cells for pose {pose}"
        assert not np.any(seen & ~maybe), f"extra cells for pose {pose}"
        # vectorised over poses = one pose at a time
        np.testing.assert_array_equal(cam.windows(field, np.array([pose]))[0], w)


def test_centre_exactly_on_the_edge_is_covered():
    # 90 deg FoV: half side = h exactly; from (25, 25, 1.25) the edge is at 23.75 and
    # 26.25, both cell centres
    w = Camera(fov_x_deg=90.0, fov_y_deg=90.0).windows(FieldSpec(), [[25.0, 25.0, 1.25]])[0]
    assert tuple(int(v) for v in w) == (47, 53, 47, 53)


def test_edges_on_cell_centres_in_decimal_are_covered_despite_rounding():
    # half sides of k * 5 cm with the left edge on the centre of column 61 (30.75 m):
    # x - hx often rounds to a hair above 30.75; the slack must still count the cell
    cam, field = Camera(), FieldSpec()
    for k in range(1, 100):
        half = k * 0.05
        h = half / math.tan(math.radians(30.0))
        x = 30.75 + half
        w = cam.windows(field, [[x, 25.0, h]])[0]
        assert w[2] == 61, (k, x, h)


# --------------------------------------------------------------------------- measurements


def test_measurement_carries_window_and_increments():
    sensor = fresh_sensor()
    truth = np.zeros((100, 100), bool)
    m = sensor.observe(truth, (25.0, 25.0, 8.66), np.random.default_rng(0))
    assert m.window == (40, 60, 40, 60)
    assert m.cells == (slice(40, 60), slice(40, 60))
    assert m.logodds.shape == (20, 20)
    assert m.altitude == 8.66
    hit, miss = (float(v) for v in Classifier().increments(8.66))
    assert set(np.unique(m.logodds).tolist()) <= {hit, miss}
    # outside the field: an empty measurement that applies cleanly
    empty = sensor.observe(truth, (-30.0, 25.0, 8.66), np.random.default_rng(0))
    assert empty.logodds.size == 0
    grid = OccupancyGrid((100, 100))
    grid.apply(empty)
    assert grid.entropy() == 10_000.0


def test_observe_is_deterministic_per_generator():
    sensor = fresh_sensor()
    truth = np.random.default_rng(1).random((100, 100)) < 0.3
    a = sensor.observe(truth, (20.0, 30.0, 12.0), np.random.default_rng(42))
    b = sensor.observe(truth, (20.0, 30.0, 12.0), np.random.default_rng(42))
    np.testing.assert_array_equal(a.logodds, b.logodds)


@pytest.mark.parametrize("h", [1.0, 5.0, 8.66, 20.0, 30.0, 34.0, 36.0])
def test_sampled_measurements_reproduce_the_likelihoods(h):
    field = FieldSpec(10.0, 10.0, 0.1)  # 100 x 100 small cells: >= 121 per image
    sensor = fresh_sensor(field)
    truth = np.indices(field.shape).sum(axis=0) % 2 == 0  # checkerboard: half weed
    rng = np.random.default_rng(int(h * 100))
    tp, fp = (float(v) for v in Classifier().likelihoods(h))
    hit = float(Classifier().increments(h)[0])
    n_target = 40_000  # observations per class
    hits = {True: 0, False: 0}
    n = {True: 0, False: 0}
    while n[True] < n_target:
        m = sensor.observe(truth, (5.0, 5.0, h), rng)
        z = m.logodds == hit  # the cells reported "weed"
        t = truth[m.cells]
        for cls in (True, False):
            hits[cls] += int(np.count_nonzero(z[t == cls]))
            n[cls] += int(np.count_nonzero(t == cls))
    for cls, p in ((True, tp), (False, fp)):
        freq = hits[cls] / n[cls]
        se = math.sqrt(p * (1 - p) / n[cls])
        assert abs(freq - p) < N_SIGMA * se, f"h={h}, weed={cls}: {freq} vs {p}"


def test_ml_measurement_against_its_definition():
    field = FieldSpec(5.0, 5.0, 0.5)  # 10 x 10
    sensor = fresh_sensor(field)
    rng = np.random.default_rng(3)
    p = rng.uniform(0.01, 0.99, size=field.shape)
    p[0, :5] = 0.5  # fresh cells
    logodds = np.log(p / (1 - p))
    for h in (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 35.0, 40.0):
        m = sensor.observe_ml(logodds, (2.5, 2.5, h))
        tp, fp = (float(v) for v in Classifier().likelihoods(h))
        hit, miss = (float(v) for v in Classifier().increments(h))
        direct = ml_weed_direct(p[m.cells], tp, fp)
        np.testing.assert_array_equal(m.logodds, np.where(direct, hit, miss), err_msg=f"h={h}")


def test_ml_measurement_hand_cases():
    # at 10 m the ML observation is "weed" iff p > 0.42 / 0.82 = 0.512
    sensor = fresh_sensor(FieldSpec(1.0, 0.5, 0.5))  # two cells side by side
    for p, weed in ((0.6, True), (0.52, True), (0.5, False), (0.4, False)):
        logodds = np.full((1, 2), math.log(p / (1 - p)))
        m = sensor.observe_ml(logodds, (0.5, 0.25, 10.0))
        expected = math.log(0.90 / 0.08) if weed else math.log(0.10 / 0.92)
        np.testing.assert_allclose(m.logodds, expected, rtol=1e-12)
    # at 2 m, tp + fp > 1, so a fresh (p = 0.5) cell is most likely seen as weed; at 5 m not
    fresh = np.zeros((1, 2))
    hit2, _ = Classifier().increments(2.0)
    _, miss5 = Classifier().increments(5.0)
    np.testing.assert_allclose(sensor.observe_ml(fresh, (0.5, 0.25, 2.0)).logodds, hit2)
    np.testing.assert_allclose(sensor.observe_ml(fresh, (0.5, 0.25, 5.0)).logodds, miss5)


@pytest.mark.parametrize("pose", [(1.0, 2.0), (1.0, np.nan, 3.0), (1.0, 2.0, np.inf)])
def test_sensor_rejects_bad_poses(pose):
    sensor = fresh_sensor()
    with pytest.raises(ValueError, match="pose"):
        sensor.observe_ml(np.zeros((100, 100)), pose)
    with pytest.raises(ValueError, match="pose"):
        sensor.observe(np.zeros((100, 100), bool), pose, np.random.default_rng(0))


def test_sensor_rejects_poses_below_ground_and_wrong_grids():
    scen = Scenario()
    sensor = scen.sensor
    truth = np.zeros(scen.field.shape, bool)
    with pytest.raises(ValueError, match="altitude must be > 0 m.*-1.0"):
        sensor.observe(truth, (10.0, 10.0, -1.0), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"truth must have the field's shape \(100, 100\)"):
        sensor.observe(np.zeros((50, 50), bool), (10.0, 10.0, 5.0), np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"logodds must have the field's shape"):
        sensor.observe_ml(np.zeros((100, 99)), (10.0, 10.0, 5.0))


def test_constant_and_linear_curves_have_no_phantom_saturation():
    assert QuadraticCurve(values=(0.9, 0.9, 0.9)).saturation_height == math.inf
    lin = QuadraticCurve(heights=(0.0, 10.0, 20.0), values=(0.9, 0.7, 0.5))  # a line
    assert lin.saturation_height == pytest.approx(20.0)
    assert float(lin(30.0)) == 0.5 and float(lin(10.0)) == pytest.approx(0.7)
