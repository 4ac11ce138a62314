"""Trajectory type: evaluation, sampling, exact maxima, cutting and joining, costs."""

import math

import numpy as np
import pytest

from ipp_opt.trajectory import DynamicLimits, Trajectory, check_dynamics, concatenate
from ipp_opt.trajectory.polyops import rows_max, unit_poly_max

EVAL_TOL = 1e-10  # relative, evaluation against an explicit power sum
DENSE_SAMPLES = 20001  # per trajectory, for the dense cross-check of exact maxima
PEAK_REL_TOL = 1e-9  # exact maximum vs dense sampling: dense may only fall short
CUT_TOL = 1e-9  # m, truncated/concatenated curves vs the original


def random_trajectory(rng, n_segments=4, n_coeffs=10):
    coeffs = rng.normal(size=(n_segments, n_coeffs, 3)) * 10.0 ** rng.uniform(
        -1, 1, (1, n_coeffs, 1)
    )
    times = rng.uniform(0.3, 5.0, n_segments)
    return Trajectory(coeffs, times)


def explicit(traj, t, order):
    """Independent evaluation: locate the segment by a loop, differentiate by hand."""
    out = []
    for ti in np.atleast_1d(t):
        ti = min(max(ti, 0.0), traj.duration)
        s = min(int(np.searchsorted(traj.knot_times, ti, side="right") - 1), traj.n_segments - 1)
        T = traj.segment_times[s]
        tau = (ti - traj.knot_times[s]) / T
        val = np.zeros(3)
        for k in range(order, traj.n_coeffs):
            val += traj.coeffs[s, k] * math.perm(k, order) * tau ** (k - order)
        out.append(val / T**order)
    return np.array(out)


def test_evaluation_matches_explicit_power_sums():
    rng = np.random.default_rng(0)
    traj = random_trajectory(rng)
    t = np.concatenate([rng.uniform(0, traj.duration, 50), traj.knot_times, [-1.0, 99.0]])
    for order in range(6):
        got = traj(t, order)
        ref = explicit(traj, t, order)
        assert got.shape == (t.size, 3)
        np.testing.assert_allclose(got, ref, rtol=EVAL_TOL, atol=EVAL_TOL * np.abs(ref).max())


def test_shapes_scalar_state_and_properties():
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng, n_segments=3)
    assert traj(0.5).shape == (3,)
    assert traj([0.5]).shape == (1, 3)
    assert traj(np.zeros((2, 4))).shape == (2, 4, 3)
    p, v, a = traj.state(1.0)
    np.testing.assert_allclose(p, traj(1.0))
    np.testing.assert_allclose(v, traj(1.0, 1))
    np.testing.assert_allclose(a, traj(1.0, 2))
    assert traj.n_segments == 3 and traj.n_coeffs == 10
    assert traj.knot_times.shape == (4,) and traj.knot_times[0] == 0.0
    assert math.isclose(traj.duration, float(np.sum(traj.segment_times)))
    np.testing.assert_allclose(traj.waypoints[0], traj.coeffs[0, 0])
    np.testing.assert_allclose(traj.waypoints[-1], traj.coeffs[-1].sum(axis=0))
    with pytest.raises(ValueError):
        traj.coeffs[0, 0, 0] = 1.0  # read-only


def test_sample_includes_both_ends():
    traj = Trajectory(np.zeros((2, 4, 3)), [1.0, 0.55])
    t, pos, vel, acc = traj.sample(10)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.55)
    assert np.all(np.diff(t) > 0) and pos.shape == vel.shape == acc.shape == (t.size, 3)
    np.testing.assert_allclose(np.diff(t)[:-1], 0.1)
    t2, *_ = Trajectory(np.zeros((1, 4, 3)), [1.0]).sample(4)
    np.testing.assert_allclose(t2, [0, 0.25, 0.5, 0.75, 1.0])


@pytest.mark.parametrize("seed", range(5))
def test_exact_maxima_against_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    n_seg, n_c = int(rng.integers(1, 6)), int(rng.integers(3, 14))
    traj = random_trajectory(rng, n_segments=n_seg, n_coeffs=n_c)
    for order, per_seg, peak in (
        (1, traj.speed_peaks, traj.peak_speed),
        (2, traj.accel_peaks, traj.peak_accel),
    ):
        vals, times = per_seg()
        for s in range(traj.n_segments):
            # each segment on its own closed interval (segments need not be continuous)
            one = Trajectory(traj.coeffs[s : s + 1], traj.segment_times[s : s + 1])
            dense = np.linalg.norm(one(np.linspace(0, one.duration, DENSE_SAMPLES), order), axis=1)
            assert dense.max() <= vals[s] * (1 + PEAK_REL_TOL)
            assert dense.max() >= vals[s] * (1 - 1e-6)
            assert traj.knot_times[s] <= times[s] <= traj.knot_times[s + 1]
            tau = (times[s] - traj.knot_times[s]) / traj.segment_times[s]
            at = np.linalg.norm(one(tau * one.duration, order))
            assert at == pytest.approx(vals[s], rel=PEAK_REL_TOL)
        g, _ = peak()
        assert g == pytest.approx(float(vals.max()), rel=PEAK_REL_TOL)


def test_unit_poly_max_and_bounds():
    P = np.polynomial.polynomial
    # interior maximum: 0.1 - (τ - 0.4)²
    v, t = unit_poly_max(P.polyadd([0.1], -P.polyfromroots([0.4, 0.4]))[None, :])
    assert t[0] == pytest.approx(0.4) and v[0] == pytest.approx(0.1)
    # a triple root of the derivative: -(τ - 0.5)^4 peaks at 0 (companion roots split)
    v, t = unit_poly_max(-P.polyfromroots([0.5] * 4)[None, :])
    assert t[0] == pytest.approx(0.5, abs=1e-4) and v[0] == pytest.approx(0.0, abs=1e-14)
    # maximum at an end: τ³ on [0, 1]
    v, t = unit_poly_max(np.array([[0.0, 0.0, 0.0, 1.0]]))
    assert t[0] == 1.0 and v[0] == 1.0
    poly = P.polyfromroots([0.3, 0.3, 0.9])[None, :]
    val, _, exact = rows_max(poly, floor=1.0)  # Bernstein bound below the floor: pruned
    assert not exact[0] and val[0] <= 1.0 and val[0] >= 0.049
    val, _, exact = rows_max(poly, floor=0.0)
    assert exact[0] and val[0] == pytest.approx(0.49 * 0.1)


def test_between_and_truncate_are_exact():
    rng = np.random.default_rng(3)
    traj = random_trajectory(rng)
    t0, t1 = 0.37 * traj.duration, 0.81 * traj.duration
    part = traj.between(t0, t1)
    assert part.duration == pytest.approx(t1 - t0, abs=1e-12)
    tt = np.linspace(0, part.duration, 301)
    for order in range(4):
        ref = traj(tt + t0, order)
        np.testing.assert_allclose(part(tt, order), ref, atol=CUT_TOL * max(1.0, np.abs(ref).max()))
    head = traj.truncate(traj.knot_times[2])  # at a knot: exactly two segments
    assert head.n_segments == 2
    np.testing.assert_allclose(head.coeffs, traj.coeffs[:2], atol=1e-12)
    whole = traj.truncate(traj.duration)
    np.testing.assert_allclose(whole.coeffs, traj.coeffs, atol=1e-12)
    for bad in (0.0, -1.0, traj.duration * 2, float("nan")):
        with pytest.raises(ValueError, match="t_"):
            traj.truncate(bad)


def test_concatenate_pads_and_checks_continuity():
    rng = np.random.default_rng(4)
    traj = random_trajectory(rng, n_segments=3, n_coeffs=10)
    cut = traj.knot_times[1] + 0.3
    a, b = traj.truncate(cut), traj.between(cut, traj.duration)
    b8 = Trajectory(np.pad(b.coeffs[:, :8], ((0, 0), (0, 0), (0, 0))), b.segment_times)
    joined = Trajectory.concatenate([a, b])
    assert joined.duration == pytest.approx(traj.duration)
    tt = np.linspace(0, traj.duration, 500)
    np.testing.assert_allclose(joined(tt), traj(tt), atol=1e-8 * np.abs(traj(tt)).max())
    short = Trajectory(np.zeros((1, 4, 3)) + b8.waypoints[-1], [1.0])
    mixed = concatenate([b8, short])
    assert mixed.n_coeffs == 8 and mixed.n_segments == b8.n_segments + 1
    with pytest.raises(ValueError, match="ends"):
        concatenate([a, Trajectory(np.ones((1, 4, 3)) * 1e3, [1.0])])
    with pytest.raises(ValueError, match="at least one"):
        concatenate([])


def test_derivative_cost_matches_quadrature():
    rng = np.random.default_rng(5)
    traj = random_trajectory(rng, n_segments=3)
    x, w = np.polynomial.legendre.leggauss(20)
    for order in (2, 3, 4):
        total = 0.0
        for s in range(traj.n_segments):
            a, b = traj.knot_times[s], traj.knot_times[s + 1]
            tt = 0.5 * (a + b) + 0.5 * (b - a) * x
            tt = np.clip(tt, a + 1e-12, b - 1e-12)
            total += 0.5 * (b - a) * np.sum(w * np.sum(traj(tt, order) ** 2, axis=1))
        assert traj.derivative_cost(order) == pytest.approx(total, rel=1e-10)


def test_check_dynamics_report():
    # straight line x = t² / 2 on [0, 2]: speed 2, accel 1 at the end
    coeffs = np.zeros((1, 3, 3))
    coeffs[0, 2, 0] = 2.0  # x(τ) = 2 τ², T = 2 -> x(t) = t²/2
    traj = Trajectory(coeffs, [2.0])
    rep = check_dynamics(traj, DynamicLimits(2.0, 1.0))
    assert rep.ok and rep.max_speed == pytest.approx(2.0) and rep.t_max_speed == pytest.approx(2.0)
    assert rep.max_accel == pytest.approx(1.0)
    assert not check_dynamics(traj, DynamicLimits(1.99, 1.0)).ok
    assert not check_dynamics(traj, DynamicLimits(2.0, 0.99)).ok
    assert rep.speed_ratio == pytest.approx(1.0)


@pytest.mark.parametrize(
    "coeffs, times, match",
    [
        (np.zeros((2, 4)), [1.0, 1.0], "coeffs"),
        (np.zeros((2, 4, 2)), [1.0, 1.0], "coeffs"),
        (np.zeros((2, 4, 3)), [1.0], "segment_times"),
        (np.zeros((2, 4, 3)), [1.0, 0.0], r"segment_times\[1\]"),
        (np.zeros((2, 4, 3)), [1.0, np.nan], r"segment_times\[1\]"),
        (np.full((1, 4, 3), np.nan), [1.0], "finite"),
    ],
)
def test_bad_trajectories(coeffs, times, match):
    with pytest.raises(ValueError, match=match):
        Trajectory(coeffs, times)


def test_bad_evaluation_arguments():
    traj = Trajectory(np.zeros((1, 4, 3)), [1.0])
    with pytest.raises(ValueError, match="order"):
        traj(0.5, order=-1)
    with pytest.raises(ValueError, match="finite"):
        traj([0.1, np.nan])
    with pytest.raises(ValueError, match="rate_hz"):
        traj.sample(0)
    with pytest.raises(ValueError, match="rate_hz"):
        traj.sample("fast")
