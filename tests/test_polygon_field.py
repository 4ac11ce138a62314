"""Polygon fields and no-fly zones (issue #11): validation, scenario files, the map's
inside mask, weeds and metrics only inside, lattice viewpoints clear of the zones, and
the lawnmower covering an L-shaped field around two zones; the rectangle unchanged."""

from __future__ import annotations

import dataclasses
import pickle

import goldens
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import scenario_io
from ipp_opt.belief import LOGODDS_CLAMP, OccupancyGrid
from ipp_opt.field import FieldSpec, PoissonWeeds
from ipp_opt.geometry import path_excursion
from ipp_opt.metrics import classification_rate, map_metrics
from ipp_opt.planning.lattice import Lattice
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario, StartState
from ipp_opt.trajectory import BoundaryState, check_dynamics

L_SHAPE = ((0.0, 0.0), (50.0, 0.0), (50.0, 25.0), (25.0, 25.0), (25.0, 50.0), (0.0, 50.0))
ZONES = (
    ((30.0, 5.0), (38.0, 5.0), (38.0, 12.0), (30.0, 12.0)),  # a square in the south arm
    ((8.0, 30.0), (16.0, 30.0), (12.0, 38.0)),  # a triangle in the north arm
)


def _even_odd(vertices, xy) -> np.ndarray:
    """Independent point-in-polygon oracle: crossings of a ray towards +x."""
    v = np.asarray(vertices, float)
    w = np.roll(v, -1, axis=0)
    x, y = xy[:, :1], xy[:, 1:]
    crosses = (v[:, 1] > y) != (w[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = v[:, 0] + (y - v[:, 1]) * (w[:, 0] - v[:, 0]) / (w[:, 1] - v[:, 1])
    return (crosses & (x < xi)).sum(axis=1) % 2 == 1


def _centres(field: FieldSpec) -> np.ndarray:
    xs, ys = field.cell_centres()
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


# ------------------------------------------------------------------------ validation


def test_boundary_and_zones_are_normalised_hashable_and_comparable():
    f = FieldSpec(boundary=[list(p) for p in L_SHAPE], no_fly=np.array([ZONES[0]]))
    assert f.boundary == L_SHAPE and f.no_fly == (ZONES[0],)
    assert all(type(c) is float for p in f.boundary for c in p)
    assert f == FieldSpec(boundary=L_SHAPE, no_fly=(ZONES[0],)) and hash(f) == hash(
        FieldSpec(boundary=L_SHAPE, no_fly=(ZONES[0],))
    )
    assert f != FieldSpec(boundary=L_SHAPE)
    assert f.region.area == pytest.approx(50 * 50 - 25 * 25)
    assert len(f.zones) == 1 and not f.region.is_convex
    assert f.n_inside == int(f.inside.sum()) == 3 * 50 * 50  # three quarters of 100 x 100
    g = pickle.loads(pickle.dumps(f))
    assert g == f and np.array_equal(g.inside, f.inside)


def test_the_rectangle_has_no_mask_and_is_still_the_rectangle():
    f = FieldSpec()
    assert f.boundary is None and f.no_fly == () and f.is_rectangle
    assert f.inside is None and f.n_inside == f.n_cells
    assert f.region.bounds == (0.0, 0.0, 50.0, 50.0)
    full = FieldSpec(boundary=((0, 0), (50, 0), (50, 50), (0, 50)))
    assert full.inside is None and not full.is_rectangle  # every centre inside


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"boundary": ((0, 0), (60, 0), (0, 50))}, r"field\.boundary must lie inside .*60"),
        ({"boundary": ((0, 0), (10, 10), (10, 0), (0, 10))}, r"field\.boundary"),  # a bow tie
        ({"boundary": ((0, 0), (10, 10))}, r"field\.boundary"),
        ({"boundary": "square"}, r"field\.boundary must be a sequence"),
        ({"boundary": ((0, 0), (np.nan, 1), (1, 0))}, r"field\.boundary must hold finite"),
        ({"no_fly": (ZONES[0], ((1, 1), (2, 2), (3, 3)))}, r"field\.no_fly\[1\]"),
        ({"no_fly": (((-1, 0), (5, 0), (5, 5)),)}, r"field\.no_fly\[0\] must lie inside"),
        ({"no_fly": 3}, r"field\.no_fly must be a sequence"),
    ],
)
def test_bad_polygons_name_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FieldSpec(**kwargs)


def test_the_start_must_be_inside_the_boundary_and_outside_the_zones():
    f = FieldSpec(boundary=L_SHAPE, no_fly=ZONES)
    Scenario(field=f)  # the default start, the field centre, is the notch's corner: inside
    with pytest.raises(ValueError, match=r"start\.position .*\[34\.0, 8\.0, 20\.0\].*no_fly\[0\]"):
        Scenario(field=f, start=StartState(np.array([34.0, 8.0, 20.0])))
    with pytest.raises(ValueError, match=r"start\.position must lie inside field\.boundary"):
        Scenario(field=f, start=StartState(np.array([40.0, 40.0, 20.0])))
    Scenario(field=f, start=StartState(np.array([10.0, 10.0, 20.0])))  # fine


# ---------------------------------------------------------------------- scenario files


def _polygon_scenario() -> Scenario:
    return Scenario(
        field=FieldSpec(boundary=L_SHAPE, no_fly=ZONES),
        start=StartState(np.array([10.0, 10.0, 45.0])),
        budget_s=120.0,
    )


def test_polygons_round_trip_through_toml():
    scen = _polygon_scenario()
    text = scenario_io.dumps(scen)
    assert "boundary = [[0.0, 0.0], [50.0, 0.0]" in text
    assert text.count("[[field.no_fly]]") == 2 and "polygon = [[8.0, 30.0]" in text
    back = scenario_io.loads(text)
    assert back.field == scen.field and scenario_io.same(back, scen)
    assert scenario_io.dumps(back) == text
    odd = dataclasses.replace(
        scen, field=FieldSpec(boundary=((0.1, 0.2), (49.9, 1 / 3), (20.0, 49.7)), no_fly=())
    )
    odd = dataclasses.replace(odd, start=StartState(np.array([20.0, 20.0, 45.0])))
    assert scenario_io.loads(scenario_io.dumps(odd)).field == odd.field


def test_the_default_file_has_no_polygon_keys():
    text = scenario_io.dumps(Scenario())
    assert "boundary" not in text and "no_fly" not in text
    field = "[field]\nsize_x = 50.0\nsize_y = 50.0\ncell_size = 0.5\nclearance_m = 1.0\n\n[weeds]"
    assert field in text


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ("[field]\nboundary = 3", r"field\.boundary must be an array of \[x, y\] points"),
        ("[field]\nboundary = [[0, 0], [1, 'a'], [1, 1]]", r"field\.boundary\[1\]\[1\]"),
        ("[field]\nboundary = [[0, 0], [1], [1, 1]]", r"field\.boundary\[1\] must have 2"),
        ("[field]\nboundary = [[0, 0], [60, 0], [0, 9]]", r"field\.boundary must lie inside"),
        ("[field]\nno_fly = [[[1, 1], [2, 1], [2, 2]]]", r"field\.no_fly must be an array of tab"),
        ("[[field.no_fly]]\nshape = [[1, 1], [2, 1], [2, 2]]", r"unknown key field\.no_fly\[0\]"),
        ("[[field.no_fly]]\n", r"field\.no_fly\[0\]\.polygon is required"),
        (
            "[[field.no_fly]]\npolygon = [[1, 1], [2, 1], [2, 2]]\n"
            "[[field.no_fly]]\npolygon = [[1, 1], [2, 2], [3, 3]]",
            r"field\.no_fly\[1\]",
        ),
        ("[field]\nholes = 1", r"unknown key field\.holes"),
    ],
)
def test_bad_polygon_keys_name_the_key(toml, message):
    with pytest.raises(ValueError, match=message):
        scenario_io.loads(toml)


# ------------------------------------------------------------------------------ map


def test_inside_mask_matches_an_independent_point_in_polygon_oracle():
    rng = np.random.default_rng(11)
    f = FieldSpec(boundary=L_SHAPE)
    assert np.array_equal(f.inside.ravel(), _even_odd(L_SHAPE, _centres(f)))
    for _ in range(5):  # random star-shaped polygons (simple, mostly non-convex)
        k = int(rng.integers(3, 12))
        angles = 2 * np.pi * (np.arange(k) + rng.uniform(0.0, 0.8, k)) / k
        radii = rng.uniform(5.0, 24.0, k)
        pts = np.column_stack([25 + radii * np.cos(angles), 25 + radii * np.sin(angles)])
        f = FieldSpec(boundary=pts)
        assert f.inside is not None
        assert np.array_equal(f.inside.ravel(), _even_odd(pts, _centres(f)))


def test_weeds_are_drawn_only_inside_with_the_rectangle_s_draws():
    poly = Scenario(
        field=FieldSpec(boundary=L_SHAPE), weeds=PoissonWeeds(count=2000),
        start=StartState(np.array([10.0, 10.0, 45.0])),
    )  # fmt: skip
    rect = dataclasses.replace(poly, field=FieldSpec())
    truth = poly.sample_truth(np.random.default_rng(3))
    assert truth.any() and not (truth & ~poly.field.inside).any()
    assert np.array_equal(truth, rect.sample_truth(np.random.default_rng(3)) & poly.field.inside)


def test_the_belief_and_metrics_count_only_inside_cells():
    scen = _polygon_scenario()
    inside = scen.field.inside
    grid = scen.belief()
    assert grid.n_cells == scen.field.n_cells and grid.n_map_cells == scen.field.n_inside
    assert np.all(grid.logodds[~inside] == -LOGODDS_CLAMP)
    assert grid.entropy() == pytest.approx(scen.field.n_inside)  # 1 bit per map cell
    assert classification_rate(grid) == 0.0
    before = grid.logodds.copy()
    grid.update((slice(None), slice(None)), 3.0)  # an image over the whole field
    assert np.array_equal(grid.logodds[~inside], before[~inside])
    assert np.all(grid.logodds[inside] == 3.0)
    grid.update(np.nonzero(~inside), 5.0)  # integer indices, all outside: nothing moves
    grid.update(~inside, 5.0)  # a boolean mask
    assert np.array_equal(grid.logodds[~inside], before[~inside])
    copy = grid.copy()
    assert copy.inside is grid.inside and copy.n_map_cells == grid.n_map_cells

    # a constructed 2 x 3 map: the right column is outside
    mask = np.array([[True, True, False], [True, True, False]])
    g = OccupancyGrid((2, 3), inside=mask, logodds=[[5.0, -5.0, 0.0], [0.0, 5.0, 9.0]])
    assert g.logodds[0, 2] == g.logodds[1, 2] == -LOGODDS_CLAMP
    assert g.unclassified().tolist() == [[False, False, False], [True, False, False]]
    assert classification_rate(g) == pytest.approx(3 / 4)
    truth = np.array([[True, False, True], [False, False, True]])  # outside weeds ignored
    m = map_metrics(g, truth)
    assert (m.precision, m.recall) == (0.5, 1.0)  # predicted (0,0), (1,1); true (0,0)
    assert m.f1 == pytest.approx(2 / 3)
    assert m.entropy_bits == pytest.approx(1.0 + 3 * float(g.cell_entropy()[0, 0]))
    assert np.all(g.cell_entropy()[:, 2] == 0.0)
    plain = OccupancyGrid((2, 3), logodds=g.logodds)  # no mask: every cell counts
    assert plain.n_map_cells == 6 and plain.entropy() > m.entropy_bits


# -------------------------------------------------------------------------- lattice


@st.composite
def _fields(draw):
    kind = draw(st.sampled_from(["convex", "L"]))
    if kind == "convex":
        k = draw(st.integers(3, 9))
        start = draw(st.floats(0, 2 * np.pi))
        gaps = draw(st.lists(st.floats(0.3, 1.0), min_size=k, max_size=k))
        angles = start + np.cumsum(gaps) / np.sum(gaps) * 2 * np.pi
        r = draw(st.floats(12.0, 24.0))
        boundary = np.column_stack([25 + r * np.cos(angles), 25 + r * np.sin(angles)])
    else:
        cx = draw(st.floats(15.0, 40.0))
        cy = draw(st.floats(15.0, 40.0))
        boundary = np.array([[0, 0], [50, 0], [50, cy], [cx, cy], [cx, 50], [0, 50]], float)
    zones = []
    for _ in range(draw(st.integers(0, 3))):
        x, y = draw(st.floats(3.0, 40.0)), draw(st.floats(3.0, 40.0))
        w, h = draw(st.floats(1.0, 9.0)), draw(st.floats(1.0, 9.0))
        zones.append(((x, y), (x + w, y), (x + w, y + h), (x, y + h)))
    return FieldSpec(boundary=boundary, no_fly=tuple(zones))


@settings(max_examples=40, deadline=None)
@given(_fields(), st.sampled_from([(16, 9, 4, 1), (36, 25, 9, 4)]))
def test_lattice_points_are_inside_and_clear_of_the_zones(field, counts):
    lattice = Lattice(counts=counts)
    try:
        pts = lattice.points(field, Scenario().camera)
    except ValueError as exc:
        assert "no lattice viewpoint" in str(exc)
        return
    xy = pts[:, :2]
    assert np.all(field.region.signed_distance(xy) <= -0.5 + 1e-9)
    assert np.all(_even_odd(field.region.vertices, xy))
    for z in field.zones:
        assert np.all(z.signed_distance(xy) >= 0.5 - 1e-9)
        assert not np.any(_even_odd(z.vertices, xy))


def test_lattice_on_the_rectangle_as_a_boundary_is_the_rectangle_s():
    camera = Scenario().camera
    rect = Lattice().points(FieldSpec(), camera)
    same = Lattice().points(FieldSpec(boundary=((0, 0), (50, 0), (50, 50), (0, 50))), camera)
    assert np.array_equal(rect, same) and len(rect) == 30


def test_a_lattice_with_no_clear_point_says_so():
    f = FieldSpec(no_fly=(((20.0, 20.0), (30.0, 20.0), (30.0, 30.0), (20.0, 30.0)),))
    with pytest.raises(ValueError, match="no lattice viewpoint"):
        Lattice(altitudes=(20.0,), counts=(1,)).points(f, Scenario().camera)


# ------------------------------------------------------------------------ lawnmower


def _flown(scen: Scenario, state: BoundaryState | None = None):
    lm = formulations.get("lawnmower")
    if state is None:
        state = BoundaryState(scen.start.position, scen.start.velocity, scen.start.acceleration)
    plan = lm.plan(scen, None, state, 0.0, 0.0, np.random.default_rng(0))
    return plan


def _assert_clear(traj, field):
    assert path_excursion(traj, field.region, keep="inside", tol_m=1e-6)[0] == 0.0
    for zone in field.zones:
        assert path_excursion(traj, zone, keep="outside", tol_m=1e-6)[0] == 0.0


def test_lawnmower_covers_an_l_shaped_field_around_two_zones():
    scen = Scenario(  # 335 s with the 1 m clearance (300 s without: fewer cut lanes)
        field=FieldSpec(boundary=L_SHAPE, no_fly=ZONES),
        start=StartState(np.array([10.0, 10.0, 45.0])),
        budget_s=360.0,
    )
    plan = _flown(scen)
    traj = plan.trajectory
    _assert_clear(traj, scen.field)
    assert check_dynamics(traj, scen.limits).ok
    assert plan.status["complete_within_budget"] and traj.duration <= scen.budget_s + 1e-9
    # the images (one per camera period from t = 0) see every map cell not under a zone
    poses = traj(np.arange(0.0, traj.duration + 1e-9, scen.camera.period_s))
    seen = np.zeros(scen.field.shape, bool)
    for iy0, iy1, ix0, ix1 in scen.camera.windows(scen.field, poses):
        seen[iy0:iy1, ix0:ix1] = True
    centres = _centres(scen.field)
    need = scen.field.inside.ravel().copy()
    for z in ZONES:
        need &= ~_even_odd(z, centres)
    assert seen.ravel()[need].all(), f"{int((need & ~seen.ravel()).sum())} cells never seen"
    # the lanes are cut at the square zone, its 1 m clearance + 0.5 m (+ slack) clear
    corners = formulations.get("lawnmower").corners(scen)
    first_lane = corners[np.isclose(corners[:, 1], 5.0, atol=0.01)]  # the lane over it
    assert np.any(np.isclose(first_lane[:, 0], 28.49))
    assert np.any(np.isclose(first_lane[:, 0], 39.51))


def test_lawnmower_from_a_moving_start_towards_a_zone_brakes_or_routes_clear():
    zone = ((20.0, 0.0), (30.0, 0.0), (30.0, 30.0), (20.0, 30.0))
    scen = Scenario(
        field=FieldSpec(no_fly=(zone,)),
        start=StartState(np.array([26.0, 36.0, 40.0]), np.array([0.0, -2.5, 0.0])),
    )
    plan = _flown(scen)
    assert plan.status["start"] == "brake"  # straight on would cross the zone's north edge
    _assert_clear(plan.trajectory, scen.field)
    assert check_dynamics(plan.trajectory, scen.limits).ok
    np.testing.assert_allclose(plan.trajectory(0.0), scen.start.position)


def test_lawnmower_on_the_rectangle_is_unchanged():
    corners = formulations.get("lawnmower").corners(Scenario())
    lo, hi = 4.999853331182159, 45.00014666881784
    lanes = [lo, 14.99992666559108, 25.0, 35.000073334408924, hi]
    old = []
    for j, y in enumerate(lanes):
        old += [(lo, y, 8.66), (hi, y, 8.66)] if j % 2 == 0 else [(hi, y, 8.66), (lo, y, 8.66)]
    # the same corners up to the last bits of a tangent (SIMD libm differ by an ulp)
    np.testing.assert_allclose(corners, old, rtol=0, atol=1e-9)
    result = run_mission(Scenario(), formulations.get("lawnmower"), seed=0)
    goldens.assert_matches(result, "lawnmower/0/300")
