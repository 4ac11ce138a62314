"""Closed-form minimum-derivative trajectories (Richter et al. 2013).

References: the analytic single-segment minimum-snap shape, an independent dense KKT
solve in monomial coefficients written here, and the degree independence of the true
optimum (the infinite-dimensional minimiser is piecewise degree 2r-1, so every
degree that contains it must reach the same cost; a least-squares shortcut does not).
"""

import math

import numpy as np
import pytest

from ipp_opt.trajectory import BoundaryState, ClosedFormMinSnap, Trajectory

COEFF_REL_TOL = 1e-9  # analytic coefficients, relative to the largest (round-off only)
ORACLE_REL_TOL = 1e-7  # closed form vs dense KKT: cost and positions
CONTINUITY_TOL = 1e-7  # relative jump of derivative i across interior knots


def oracle(waypoints, times, derivative, n_coeffs, end, start=None):
    """Dense KKT solve in per-segment monomial coefficients (normalised time).

    Written independently of the library: the cost Hessian by Gauss-Legendre
    quadrature, every constraint as an explicit row.
    """
    w = np.asarray(waypoints, float)
    T = np.asarray(times, float)
    S, C, r = T.size, n_coeffs, derivative
    k = C // 2
    m = max(r - 1, 2)
    start_d = (
        [np.zeros(3)] * 4
        if start is None
        else [start.position, start.velocity, start.acceleration, start.jerk]
    )

    def drow(order, tau):
        return np.array(
            [math.perm(j, order) * tau ** (j - order) if j >= order else 0.0 for j in range(C)]
        )

    x, wq = np.polynomial.legendre.leggauss(C + 2)
    tq = 0.5 * (x + 1)
    Bq = np.array([drow(r, t) for t in tq])
    Q = 0.5 * (Bq.T * wq) @ Bq
    H = np.zeros((S * C, S * C))
    for s in range(S):
        H[s * C : (s + 1) * C, s * C : (s + 1) * C] = 2 * Q * T[s] ** (1 - 2 * r)
    rows, rhs = [], []

    def add(row, val):
        rows.append(row)
        rhs.append(val)

    for s in range(S):
        a = np.zeros(S * C)
        a[s * C : (s + 1) * C] = drow(0, 0.0)
        add(a, w[s])
        b = np.zeros(S * C)
        b[s * C : (s + 1) * C] = drow(0, 1.0)
        add(b, w[s + 1])
    for s in range(S - 1):
        for i in range(1, k):
            a = np.zeros(S * C)
            a[s * C : (s + 1) * C] = drow(i, 1.0) / T[s] ** i
            a[(s + 1) * C : (s + 2) * C] = -drow(i, 0.0) / T[s + 1] ** i
            add(a, np.zeros(3))
    for i in range(1, m + 1):
        a = np.zeros(S * C)
        a[:C] = drow(i, 0.0) / T[0] ** i
        add(a, start_d[i])
        if end == "rest":
            b = np.zeros(S * C)
            b[-C:] = drow(i, 1.0) / T[-1] ** i
            add(b, np.zeros(3))
    A = np.array(rows)
    nc = A.shape[0]
    kkt = np.block([[H, A.T], [A, np.zeros((nc, nc))]])
    sol = np.linalg.solve(kkt, np.vstack([np.zeros((S * C, 3)), np.array(rhs)]))
    coeffs = sol[: S * C].reshape(S, C, 3)
    cost = sum(0.5 * sol[: S * C, d] @ H @ sol[: S * C, d] for d in range(3))
    return coeffs, cost


@pytest.mark.parametrize("n_coeffs", [8, 10, 12])
def test_single_segment_minimum_snap_shape(n_coeffs):
    sol = ClosedFormMinSnap(n_coeffs=n_coeffs).solve([[0, 0, 0], [1, 2, -3]], [1.0])
    expected = np.zeros(n_coeffs)
    expected[4:8] = [35, -84, 70, -20]
    for d, scale in enumerate((1, 2, -3)):
        want = scale * expected
        np.testing.assert_allclose(
            sol.trajectory.coeffs[0, :, d], want, atol=COEFF_REL_TOL * np.abs(want).max()
        )
    # ∫ (p'''')² dτ of 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ is 100800, times |Δp|²
    assert sol.cost == pytest.approx(100800 * 14, rel=1e-9)
    assert sol.status == "solved" and sol.solve_ms > 0


def test_single_segment_scales_with_time():
    # p(t) = A + Δ φ(t/T): cost ∝ T^-7, shape coefficients unchanged (normalised time)
    g = ClosedFormMinSnap()
    a = g.solve([[0, 0, 0], [4, 0, 0]], [1.0])
    b = g.solve([[0, 0, 0], [4, 0, 0]], [2.5])
    np.testing.assert_allclose(a.trajectory.coeffs, b.trajectory.coeffs, atol=1e-9)
    assert b.cost == pytest.approx(a.cost * 2.5**-7, rel=1e-9)


def random_problem(rng, n_wp):
    w = rng.uniform([0, 0, 1], [50, 50, 45], (n_wp, 3))
    T = rng.uniform(1.0, 12.0, n_wp - 1)
    return w, T


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "derivative, n_coeffs, end", [(4, 10, "rest"), (4, 12, "free"), (3, 8, "rest"), (2, 6, "free")]
)
def test_closed_form_matches_dense_kkt_oracle(seed, derivative, n_coeffs, end):
    rng = np.random.default_rng(seed)
    w, T = random_problem(rng, int(rng.integers(2, 9)))
    start = None
    if seed % 2:
        start = BoundaryState(
            w[0], rng.normal(size=3), 0.3 * rng.normal(size=3), 0.1 * rng.normal(size=3)
        )
    gen = ClosedFormMinSnap(derivative, n_coeffs, end)
    sol = gen.solve(w, T, start)
    ref_coeffs, ref_cost = oracle(w, T, derivative, n_coeffs, end, start)
    assert sol.cost == pytest.approx(ref_cost, rel=ORACLE_REL_TOL)
    assert sol.trajectory.derivative_cost(derivative) == pytest.approx(ref_cost, rel=ORACLE_REL_TOL)
    ref = Trajectory(ref_coeffs, T)
    tt = np.linspace(0, ref.duration, 400)
    for order in range(3):
        want = ref(tt, order)
        np.testing.assert_allclose(
            sol.trajectory(tt, order), want, atol=ORACLE_REL_TOL * max(1.0, np.abs(want).max()) * 10
        )


@pytest.mark.parametrize("seed", range(4))
def test_true_optimum_is_degree_independent(seed):
    """Minimum snap is piecewise degree 7 and C⁶: degrees 7, 9, 11, 13 all reach it."""
    rng = np.random.default_rng(100 + seed)
    w, T = random_problem(rng, 7)
    start = BoundaryState(w[0], rng.normal(size=3), 0.2 * rng.normal(size=3))
    costs = [ClosedFormMinSnap(4, c).solve(w, T, start).cost for c in (8, 10, 12, 14)]
    np.testing.assert_allclose(costs, costs[0], rtol=1e-7)
    # the optimum is C⁶ at interior knots even though only C⁴ is imposed with C = 10
    traj = ClosedFormMinSnap(4, 10).solve(w, T, start).trajectory
    k = traj.knot_times[1:-1]
    for order in (5, 6):
        left, right = traj(k - 1e-9, order), traj(k + 1e-9, order)
        scale = np.abs(traj(np.linspace(0, traj.duration, 200), order)).max()
        assert np.abs(left - right).max() <= 1e-4 * scale


@pytest.mark.parametrize("n_coeffs", [8, 10, 12])
def test_waypoints_continuity_and_boundary_conditions(n_coeffs):
    rng = np.random.default_rng(7)
    w, T = random_problem(rng, 6)
    start = BoundaryState(w[0], [1.0, -0.5, 0.2], [0.1, 0.2, -0.1], [0.01, 0.0, 0.02])
    traj = ClosedFormMinSnap(4, n_coeffs, "rest").solve(w, T, start).trajectory
    np.testing.assert_allclose(traj.waypoints, w, atol=1e-9)
    np.testing.assert_allclose(traj(traj.knot_times), w, atol=1e-9)
    for order, value in enumerate((start.position, start.velocity, start.acceleration, start.jerk)):
        np.testing.assert_allclose(traj(0.0, order), value, atol=1e-9)
    for order in (1, 2, 3):
        np.testing.assert_allclose(traj(traj.duration, order), 0.0, atol=1e-9)
    # continuity of derivatives 0 .. C/2 - 1 at interior knots (segment ends evaluated directly)
    c, t = traj.coeffs, traj.segment_times
    for i in range(n_coeffs // 2):
        fac = np.array([math.perm(j, i) for j in range(n_coeffs)], float)
        end_left = np.einsum("k,skd->sd", fac, c[:-1]) / t[:-1, None] ** i
        start_right = c[1:, i] * math.factorial(i) / t[1:, None] ** i
        scale = max(1.0, np.abs(end_left).max())
        assert np.abs(end_left - start_right).max() <= CONTINUITY_TOL * scale


def test_structure_cache_is_per_segment_count():
    g = ClosedFormMinSnap()
    rng = np.random.default_rng(8)
    w, T = random_problem(rng, 5)
    g.solve(w, T)
    g.solve(w + 1.0, T * 2)
    w2, T2 = random_problem(rng, 8)
    g.solve(w2, T2)
    assert sorted(g._structures) == [4, 7]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(derivative=5), "derivative"),
        (dict(derivative=True), "derivative"),
        (dict(n_coeffs=9), "n_coeffs"),
        (dict(n_coeffs=6), "n_coeffs"),  # snap needs >= 8
        (dict(end="hover"), "end"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ClosedFormMinSnap(**kwargs)


@pytest.mark.parametrize(
    "waypoints, times, match",
    [
        ([[0, 0, 0]], [], r"waypoints must have shape \(N, 3\) with N >= 2"),
        ([[0, 0], [1, 1]], [1.0], "waypoints must have shape"),
        ([[0, 0, 0], [np.nan, 0, 0]], [1.0], r"waypoints\[1\]"),
        ([[0, 0, 0], [1, 0, np.inf]], [1.0], r"waypoints\[1\]"),
        ([[0, 0, 0], [1, 0, 0]], [1.0, 2.0], "segment_times must have shape"),
        ([[0, 0, 0], [1, 0, 0]], [0.0], r"segment_times\[0\]"),
        ([[0, 0, 0], [1, 0, 0]], [-1.0], r"segment_times\[0\]"),
        ([[0, 0, 0], [1, 0, 0]], [np.nan], r"segment_times\[0\]"),
    ],
)
def test_bad_inputs(waypoints, times, match):
    with pytest.raises(ValueError, match=match):
        ClosedFormMinSnap().solve(waypoints, times)


def test_bad_start_state():
    g = ClosedFormMinSnap()
    with pytest.raises(ValueError, match="start.position"):
        g.solve([[0, 0, 0], [1, 0, 0]], [1.0], BoundaryState([0.5, 0, 0]))
    with pytest.raises(ValueError, match="velocity"):
        BoundaryState([0, 0, 0], velocity=[1.0, np.nan, 0])
    with pytest.raises(ValueError, match="shape"):
        BoundaryState([0, 0])
    with pytest.raises(ValueError, match="start must be"):
        g.solve([[0, 0, 0], [1, 0, 0]], [1.0], start=[0, 0, 0])


def test_boundary_state_from_trajectory():
    rng = np.random.default_rng(9)
    w, T = random_problem(rng, 4)
    traj = ClosedFormMinSnap().solve(w, T).trajectory
    st = BoundaryState.from_trajectory(traj, 3.0)
    np.testing.assert_allclose(st.velocity, traj(3.0, 1))
    np.testing.assert_allclose(st.jerk, traj(3.0, 3))
    # replanning from that state continues the trajectory smoothly (C³ at the joint)
    rest = ClosedFormMinSnap().solve(np.vstack([st.position, w[2:]]), [5.0] * (w.shape[0] - 2), st)
    for order in range(4):
        np.testing.assert_allclose(rest.trajectory(0.0, order), traj(3.0, order), atol=1e-8)
