"""The footprint lattice: the seed paper's lattice on the paper's field, the paper's density
in footprints on any other (a property over random fields and cameras), bounded in size,
its settings checked, and readable from a formulation file."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt import formulation_io, scenario_io, suite
from ipp_opt.constraints import ROUTE_SLACK_M
from ipp_opt.field import FieldSpec
from ipp_opt.planning.lattice import (
    FILL_MIN_FRACTION,
    FootprintLattice,
    Lattice,
    clear,
    fill_unseen,
    seen_by,
)
from ipp_opt.planning.mission import run_mission
from ipp_opt.planning.parts import CandidateLattice
from ipp_opt.scenario import Scenario
from ipp_opt.sensor import Camera

ROOT = Path(__file__).resolve().parents[1]


def test_on_the_seed_field_it_is_the_papers_lattice_point_for_point():
    s = Scenario()
    assert np.array_equal(
        FootprintLattice().points(s.field, s.camera), Lattice().points(s.field, s.camera)
    )
    # and so on every suite scenario flown on the seed field with the seed camera
    for name in suite.names():
        sc = suite.load(name)
        if (sc.field.size_x, sc.field.size_y, sc.camera) == (50.0, 50.0, s.camera):
            pts = FootprintLattice().points(sc.field, sc.camera)
            assert np.array_equal(pts, Lattice().points(sc.field, sc.camera)), name


def test_it_is_a_candidate_lattice_and_both_kinds_read_from_a_file(tmp_path):
    assert isinstance(FootprintLattice(), CandidateLattice)
    assert isinstance(Lattice(), CandidateLattice)
    f = tmp_path / "f.toml"
    f.write_text(
        '[formulation]\nname = "fp"\nbase = "information-none-nlp"\n'
        '[formulation.lattice]\nkind = "footprint"\nspacing = 1.2\n'
    )
    form = formulations.from_file(f)
    assert form.lattice == FootprintLattice(spacing=1.2)
    again = tmp_path / "again.toml"
    again.write_text(formulation_io.dumps(form))
    assert formulation_io.same(formulations.from_file(again), form)


@settings(max_examples=60, deadline=None)
@given(
    sx=st.integers(10, 400).map(float),
    sy=st.integers(10, 400).map(float),
    fov_x=st.floats(20.0, 100.0),
    fov_y=st.floats(20.0, 100.0),
    spacing=st.floats(0.5, 3.0),
)
def test_points_keep_the_stated_spacing_in_footprints(sx, sy, fov_x, fov_y, spacing):
    field = FieldSpec(size_x=sx, size_y=sy, cell_size=1.0, clearance_m=0.0)
    camera = Camera(fov_x_deg=fov_x, fov_y_deg=fov_y)
    lat = FootprintLattice(spacing=spacing, max_points=10**6, top="grid")
    pts = lat.points(field, camera)
    counts = lat.counts(field, camera)
    assert len(pts) == sum(kx * ky for kx, ky in counts)
    assert np.all(pts[:, 0] >= -1e-9) and np.all(pts[:, 0] <= sx + 1e-9)
    assert np.all(pts[:, 1] >= -1e-9) and np.all(pts[:, 1] <= sy + 1e-9)
    for h, (kx, ky) in zip(lat.altitudes, counts, strict=True):
        level = pts[pts[:, 2] == h]
        for axis, k, size in ((0, kx, sx), (1, ky, sy)):
            w = 2.0 * float(camera.half_extent(h)[axis])
            inset = size - w
            values = np.unique(np.round(level[:, axis], 9))
            assert len(values) == k
            if k == 1:  # one point: the inset is under half a spacing (or negative)
                assert inset < 0.5 * spacing * w + 1e-9
                assert math.isclose(values[0], size / 2, abs_tol=1e-9)
            else:  # rounding keeps every gap within [1/2, 3/2) of the stated spacing
                gaps = np.diff(values)
                assert np.allclose(gaps, gaps[0], atol=1e-9)
                assert 0.5 * spacing * w - 1e-9 <= gaps[0] < 1.5 * spacing * w + 1e-9
                assert math.isclose(values[0], w / 2, abs_tol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    sx=st.integers(10, 400).map(float),
    sy=st.integers(10, 400).map(float),
    fov=st.floats(20.0, 100.0),
    levels=st.integers(1, 4),
)
def test_the_top_level_is_one_overview_point_and_the_others_are_the_grids(sx, sy, fov, levels):
    field = FieldSpec(size_x=sx, size_y=sy, cell_size=1.0, clearance_m=0.0)
    camera = Camera(fov_x_deg=fov, fov_y_deg=fov)
    altitudes = (8.0, 14.0, 20.0, 26.0)[:levels]
    centre = FootprintLattice(altitudes, max_points=10**6)
    grid = FootprintLattice(altitudes, max_points=10**6, top="grid")
    a, b = centre.points(field, camera), grid.points(field, camera)
    if levels == 1:  # nothing above the only level: top changes nothing
        assert np.array_equal(a, b)
        return
    top = altitudes[-1]
    assert np.array_equal(a[a[:, 2] < top], b[b[:, 2] < top])  # the lower levels: the grid's
    assert np.array_equal(a[a[:, 2] == top], [[sx / 2, sy / 2, top]])  # one point, the middle
    assert centre.counts(field, camera)[-1] == (1, 1)
    assert centre.counts(field, camera)[:-1] == grid.counts(field, camera)[:-1]


@settings(max_examples=30, deadline=None)
@given(small=st.integers(10, 200), grow=st.integers(1, 3), n=st.integers(4, 400))
def test_a_larger_field_never_gets_fewer_points_and_the_cap_holds(small, grow, n):
    camera = Camera()
    lat = FootprintLattice(max_points=10**6)
    a = FieldSpec(size_x=float(small), size_y=float(small), cell_size=1.0)
    b = FieldSpec(size_x=float(small * grow), size_y=float(small * grow), cell_size=1.0)
    assert len(lat.points(b, camera)) >= len(lat.points(a, camera))
    capped = FootprintLattice(max_points=n).points(b, camera)
    assert len(lat.altitudes) <= len(capped) <= n


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"spacing": 0.0}, "lattice.spacing must be a positive number, got 0.0"),
        ({"spacing": -1.0}, "lattice.spacing must be a positive number, got -1.0"),
        ({"spacing": float("nan")}, "lattice.spacing must be a positive number, got nan"),
        ({"spacing": True}, "lattice.spacing must be a positive number, got True"),
        ({"max_points": 2}, "lattice.max_points must be an integer >= the number of levels"),
        ({"max_points": 10.5}, "lattice.max_points must be an integer"),
        ({"altitudes": (8.0, 4.0)}, "lattice.altitudes must increase"),
        ({"altitudes": ()}, "lattice.altitudes and lattice.counts must be non-empty"),
        ({"top": "edge"}, "lattice.top must be one of ('centre', 'grid'), got 'edge'"),
    ],
)
def test_bad_settings_name_the_key(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        FootprintLattice(**kwargs)


# ---- ground only dropped points saw: fill_unseen ---------------------------------------


def _unseen(field, camera, points):
    """Cells inside ``field`` that no viewpoint of ``points`` sees (count)."""
    seen = seen_by(field, camera, points)
    inside = np.ones(field.shape, bool) if field.inside is None else field.inside
    return int((inside & ~seen).sum())


def test_on_the_l_shaped_field_no_cell_is_left_to_chance():
    """The suite's L-shaped field: its bounding box's centre (26 m) and the 14 m points
    off the L are dropped, and before the fill two 4 x 4 m squares by the inner corner
    (128 cells) lay in no viewpoint's footprint; now every cell does, from admissible
    points, with the lattice's own points first and unchanged."""
    sc = suite.load("l-shaped-nofly")
    for lat in (Lattice(), FootprintLattice()):
        pts = lat.points(sc.field, sc.camera)
        assert _unseen(sc.field, sc.camera, pts) == 0, lat
        assert clear(sc.field, pts[:, :2], ROUTE_SLACK_M).all()
        assert np.all(np.diff(pts[:, 2]) >= 0)  # level by level
        grid = lat.grid(sc.field, sc.camera)
        kept = grid[clear(sc.field, grid[:, :2], ROUTE_SLACK_M)]
        assert _unseen(sc.field, sc.camera, kept) == 128  # what the fill is for
        for h in lat.altitudes:  # each level: its kept points first, as they were
            mine, was = pts[pts[:, 2] == h], kept[kept[:, 2] == h]
            assert np.array_equal(mine[: len(was)], was)
        assert len(pts) > len(kept)


def test_where_nothing_is_dropped_the_lattice_is_as_designed():
    """Every rectangle of the suite (no zones, clearance inside the lowest inset): the
    points are the grid's, with the ground between footprints left as designed."""
    for name in suite.names():
        sc = suite.load(name)
        if sc.field.boundary is not None or sc.field.no_fly:
            continue
        for lat in (Lattice(), FootprintLattice()):
            pts, grid = lat.points(sc.field, sc.camera), lat.grid(sc.field, sc.camera)
            assert np.array_equal(pts, grid), (name, lat)


def _added_by_level(lat, field, camera, kept, pts):
    """``{altitude: (K, 3) added points in the order chosen}``: each level's points
    after its kept ones."""
    return {h: pts[pts[:, 2] == h][int((kept[:, 2] == h).sum()) :] for h in lat.altitudes}


def _brute_best(field, camera, cand, h, left):
    """(best count, full footprint cells) over every candidate centre at altitude ``h``,
    counting the cells of ``left`` each window holds, one window at a time."""
    w = camera.windows(field, np.column_stack([cand, np.full(len(cand), h)]))
    full = int(((w[:, 1] - w[:, 0]) * (w[:, 3] - w[:, 2])).max())
    return max(int(left[a:b, c:d].sum()) for a, b, c, d in w.tolist()), full


@settings(max_examples=25, deadline=None)
@given(
    size=st.integers(30, 90).map(float),
    zx=st.floats(0.2, 0.8),
    zy=st.floats(0.2, 0.8),
    zw=st.floats(3.0, 15.0),
)
def test_a_zone_hides_no_ground_the_grid_saw_in_pieces_of_a_footprint(size, zx, zy, zw):
    """A square no-fly zone anywhere on a rectangle, replayed against brute force over
    every admissible cell centre: level by level, each added point sees as many of the
    cells still unseen as the best centre would (greedy set cover, counted window by
    window) and at least a tenth of a footprint; when a level stops, no centre would see
    a tenth of a footprint more; every point keeps the clearance."""
    x, y = zx * size, zy * size
    zone = ((x - zw / 2, y - zw / 2), (x + zw / 2, y - zw / 2), (x + zw / 2, y + zw / 2),
            (x - zw / 2, y + zw / 2))  # fmt: skip
    field = FieldSpec(size_x=size, size_y=size, cell_size=1.0, no_fly=(zone,))
    camera = Camera()
    lat = FootprintLattice(max_points=10**6)
    grid = lat.grid(field, camera)
    kept = grid[clear(field, grid[:, :2], ROUTE_SLACK_M)]
    if len(kept) == 0:
        return
    pts = lat.points(field, camera)
    assert clear(field, pts[:, :2], ROUTE_SLACK_M).all()
    before = seen_by(field, camera, grid) & ~seen_by(field, camera, kept)
    xs, ys = field.cell_centres()
    gx, gy = np.meshgrid(xs, ys)
    cand = np.column_stack([gx.ravel(), gy.ravel()])
    cand = cand[clear(field, cand, ROUTE_SLACK_M)]
    for h, added in _added_by_level(lat, field, camera, kept, pts).items():
        left = before.copy()
        for p in added:
            best, full = _brute_best(field, camera, cand, h, left)
            a, b, c, d = camera.windows(field, p[None])[0].tolist()
            gain = int(left[a:b, c:d].sum())
            assert gain == best and gain >= max(FILL_MIN_FRACTION * full, 1.0)
            left[a:b, c:d] = False
        best, full = _brute_best(field, camera, cand, h, left)
        assert best < max(FILL_MIN_FRACTION * full, 1.0)


def test_the_fill_keeps_the_cap_and_the_planner_builds_the_lattice_once(monkeypatch):
    """Under ``max_points`` the levels' first additions are taken in turn: with room for
    one more point per level that adds any, each of those levels gets its first."""
    sc = scenario_io.load(ROOT / "examples" / "data" / "triangle_field.toml")
    lat = FootprintLattice()
    grid = lat.grid(sc.field, sc.camera)
    kept = grid[clear(sc.field, grid[:, :2], ROUTE_SLACK_M)]
    added = _added_by_level(lat, sc.field, sc.camera, kept, lat.points(sc.field, sc.camera))
    filling = [h for h, a in added.items() if len(a)]
    assert len(filling) >= 3 and sum(map(len, added.values())) > len(filling)
    n = len(kept) + len(filling)
    # (FootprintLattice widens its grid before a cap this small could bind: the function)
    capped = fill_unseen(sc.field, sc.camera, grid, kept, lat.altitudes, max_points=n)
    assert len(capped) == n
    for h, got in _added_by_level(lat, sc.field, sc.camera, kept, capped).items():
        assert np.array_equal(got, added[h][:1]), h  # each level's first, and only that
    calls = []
    real = Lattice.points

    def counted(self, field, camera):
        calls.append(1)
        return real(self, field, camera)

    monkeypatch.setattr(Lattice, "points", counted)
    short = dataclasses.replace(sc, budget_s=60.0)
    r = run_mission(short, formulations.get("information-none-nlp"), seed=0)
    assert len(r.replans) > 1 and len(calls) == 1
