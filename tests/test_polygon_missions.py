"""Missions on polygon fields with no-fly zones: every flown trajectory stays over the
boundary, out of every zone, within the altitude range and the dynamic limits (exact
checks, and a dense-sampling oracle that shares no code with them), and finishes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import formulations
from ipp_opt.constraints import check, for_scenario
from ipp_opt.field import FieldSpec
from ipp_opt.planning.mission import run_mission
from ipp_opt.scenario import Scenario, StartState
from ipp_opt.trajectory import check_dynamics

L_SHAPE = ((0.0, 0.0), (50.0, 0.0), (50.0, 20.0), (20.0, 20.0), (20.0, 50.0), (0.0, 50.0))
ZONES = (
    ((28.0, 5.0), (36.0, 5.0), (36.0, 13.0), (28.0, 13.0)),
    ((5.0, 30.0), (12.0, 30.0), (8.0, 40.0)),
)


def _point_in_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd ray casting (independent of ipp_opt.geometry)."""
    x, y = xy[:, 0][:, None], xy[:, 1][:, None]
    x0, y0 = poly[:, 0][None], poly[:, 1][None]
    x1, y1 = np.roll(poly[:, 0], -1)[None], np.roll(poly[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (crosses & (x < xc)).sum(axis=1) % 2 == 1


def _distance_to_edges(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly, np.roll(poly, -1, axis=0)
    d = b - a
    t = np.clip(((xy[:, None, :] - a[None]) * d[None]).sum(-1) / (d * d).sum(-1)[None], 0, 1)
    near = a[None] + t[..., None] * d[None]
    return np.linalg.norm(xy[:, None, :] - near, axis=-1).min(axis=1)


def dense_oracle(traj, scenario, n=40_000) -> None:
    """The trajectory sampled densely: inside the boundary, outside the zones (to
    1 µm), altitudes and limits within 1e-6 relative."""
    t = np.linspace(0.0, traj.duration, n)
    p = traj(t)
    xy = p[:, :2]
    lim = scenario.limits
    region = np.asarray(scenario.field.region.vertices)
    outside = ~_point_in_polygon(xy, region)
    assert not np.any(outside & (_distance_to_edges(xy, region) > 1e-6)), "left the boundary"
    for zone in scenario.field.zones:
        poly = np.asarray(zone.vertices)
        inside = _point_in_polygon(xy, poly) & (_distance_to_edges(xy, poly) > 1e-6)
        assert not inside.any(), f"entered {zone.name} at t = {t[inside][0]:.2f} s"
    assert p[:, 2].min() >= lim.min_altitude - 1e-6 and p[:, 2].max() <= lim.max_altitude + 1e-6
    v = np.linalg.norm(traj(t, order=1), axis=1).max()
    a = np.linalg.norm(traj(t, order=2), axis=1).max()
    assert v <= lim.max_speed * (1 + 1e-6) and a <= lim.max_accel * (1 + 1e-6)


def l_field_scenario(budget_s=80.0) -> Scenario:
    field = FieldSpec(boundary=L_SHAPE, no_fly=ZONES)
    return Scenario(field=field, budget_s=budget_s, start=StartState(np.array([10.0, 10.0, 30.0])))


@pytest.mark.parametrize(
    "name",
    [
        "information-none",
        pytest.param("information-global", marks=pytest.mark.slow),
        pytest.param("time-varying-local-rollout", marks=pytest.mark.slow),
    ],
)
def test_missions_on_an_l_shaped_field_with_two_zones_keep_every_constraint(name):
    sc = l_field_scenario()
    result = run_mission(sc, formulations.get(name), seed=1)
    traj = result.trajectory
    assert traj.duration == pytest.approx(sc.budget_s)
    report = check(traj, for_scenario(sc))
    assert report.ok, report.failures()
    dense_oracle(traj, sc)
    assert any("route" in r.status.get("repair", "") for r in result.replans)  # zones mattered


# ---------------------------------------------------------------- random fields


@st.composite
def polygon_fields(draw):
    """A star-shaped (often non-convex) or L-shaped boundary in the 50 x 50 m field, a
    start over it, and 0-2 small rectangular zones clear of the start."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if draw(st.booleans()):
        n = int(rng.integers(5, 10))
        ang = (np.arange(n) + rng.uniform(-0.35, 0.35, n)) * 2 * np.pi / n  # star around the centre
        r = rng.uniform(14.0, 24.0, n)
        boundary = np.column_stack([25 + r * np.cos(ang), 25 + r * np.sin(ang)])
        start = np.array([25.0, 25.0])
    else:
        cx, cy = rng.uniform(15.0, 35.0, 2)
        boundary = np.array([[0, 0], [50, 0], [50, cy], [cx, cy], [cx, 50], [0, 50]], float)
        start = np.array([cx / 2, cy / 2])
    zones = []
    for _ in range(int(rng.integers(0, 3))):
        for _try in range(20):
            c = rng.uniform(8.0, 42.0, 2)
            h = rng.uniform(1.5, 4.0, 2)
            if np.all(np.abs(c - start) > h + 3.0):
                zones.append(
                    (
                        (c[0] - h[0], c[1] - h[1]),
                        (c[0] + h[0], c[1] - h[1]),
                        (c[0] + h[0], c[1] + h[1]),
                        (c[0] - h[0], c[1] + h[1]),
                    )
                )
                break
    field = FieldSpec(boundary=tuple(map(tuple, boundary)), no_fly=tuple(zones))
    z = float(rng.uniform(8.0, 45.0))
    return Scenario(field=field, budget_s=40.0, start=StartState(np.array([*start, z])))


@pytest.mark.parametrize("examples", [1, pytest.param(4, marks=pytest.mark.slow)])
def test_random_polygon_fields_and_zones_are_never_violated(examples):
    @settings(
        max_examples=examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(scenario=polygon_fields(), seed=st.integers(0, 2**16))
    def never_violated(scenario, seed):
        for f in (
            formulations.get("information-none"),
            dataclasses.replace(formulations.get("classification-global"), name="cls-global"),
            formulations.get("information-none-nlp"),
        ):
            result = run_mission(scenario, f, seed=seed)
            traj = result.trajectory
            assert traj.duration == pytest.approx(scenario.budget_s), f.name
            assert check(traj, for_scenario(scenario)).ok, f.name
            assert check_dynamics(traj, scenario.limits).ok
            dense_oracle(traj, scenario)

    never_violated()


@pytest.mark.parametrize("gain", ["ml", "expected", "sampled"])
def test_simulated_images_never_change_or_value_cells_off_the_field(gain):
    from ipp_opt.simulate import MLSimulation

    sc = l_field_scenario()
    grid = sc.belief()
    off = ~sc.field.inside
    sim = MLSimulation(
        sc.sensor,
        grid,
        lambda lo: np.abs(lo) * 0 + 1.0 / (1 + lo * lo),
        gain,
        np.random.default_rng(0),
    )
    # an image over the notch (outside the L) and one straddling its corner
    gain_out, after = sim.run(np.array([[40.0, 40.0, 8.0]]))
    assert gain_out == 0.0
    _, after = sim.run(np.array([[40.0, 40.0, 8.0], [20.0, 20.0, 20.0]]))
    assert np.array_equal(after[off], grid.logodds[off].astype(after.dtype))
    assert not np.array_equal(after[~off], grid.logodds[~off].astype(after.dtype))


def test_the_lawnmower_skips_lanes_a_zone_cuts_off_from_the_rest_of_the_field():
    """Found by benchmarks/polygon_soak.py: a zone that meets the boundary on two sides
    encloses a pocket no clear path reaches; its lanes are skipped, the rest flown."""
    pocket_wall = ((0.0, 35.0), (15.0, 35.0), (15.0, 50.0), (13.0, 50.0), (13.0, 37.0),
                   (0.0, 37.0))  # fmt: skip
    sc = Scenario(field=FieldSpec(no_fly=(pocket_wall,)), budget_s=120.0)
    result = run_mission(sc, formulations.get("lawnmower"), seed=0)
    report = check(result.trajectory, for_scenario(sc))
    assert report.ok, report.failures()
    dense_oracle(result.trajectory, sc)
    xy = result.trajectory(np.linspace(0, result.trajectory.duration, 5000))[:, :2]
    assert not np.any((xy[:, 0] < 13.0) & (xy[:, 1] > 37.0))  # never in the pocket
