"""Segment timing as an NLP (ipp_opt.trajectory.time_allocation)."""

import logging
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ipp_opt.trajectory import (
    BoundaryState,
    ClosedFormMinSnap,
    DynamicLimits,
    TimeOptimal,
    TrajectoryInfeasible,
    check_dynamics,
    scale_to_limits,
    velocity_ramp_times,
)
from ipp_opt.trajectory.time_allocation import TimeAllocator

LIMITS = DynamicLimits(3.0, 1.5)
DENSE_RATE_HZ = 200.0  # dense-sampling oracle, independent of the exact root-based maxima
DENSE_TOL = 1e-6  # relative slack of the dense oracle (= DYNAMICS_TOL)
MODEL_COEFF_TOL = 1e-9  # m; CasADi's symbolic solve vs numpy's LAPACK solve, round-off only
MODEL_DERIV_RTOL = 1e-9  # relative; sample velocities/accelerations, round-off only
TOPP_TARGET = 1.4  # issue 10: <= 1.4x TOPP-RA on the canonical problem
OWN_PATH_GAIN = 0.85  # NLP's own-path TOPP-RA ratio at most 85 % of the uniform one (measured 82 %)
CANONICAL_SEED = 2016  # benchmarks/bench_trajectory.py's problem


@pytest.fixture(scope="module")
def allocator():
    return TimeAllocator(LIMITS)  # one instance: the NLP is built once per segment count


@pytest.fixture(scope="module")
def gen():
    return ClosedFormMinSnap()


def canonical_waypoints():
    return np.random.default_rng(CANONICAL_SEED).uniform([0, 0, 1], [50, 50, 45], (8, 3))


def assert_within_limits(traj, limits=LIMITS):
    _, _, v, a = traj.sample(DENSE_RATE_HZ)
    assert np.linalg.norm(v, axis=1).max() <= limits.max_speed * (1 + DENSE_TOL)
    assert np.linalg.norm(a, axis=1).max() <= limits.max_accel * (1 + DENSE_TOL)
    assert check_dynamics(traj, limits).ok


def baseline(gen, w, start=None):
    return scale_to_limits(gen, w, velocity_ramp_times(w, LIMITS), LIMITS, start).trajectory


@pytest.mark.parametrize("moving", [False, True])
def test_model_agrees_with_closed_form(allocator, gen, moving):
    """CasADi's symbolic polynomial (coefficients and τ-derivatives) equals numpy's."""
    w = canonical_waypoints()
    start = (
        BoundaryState(w[0], [1.0, -0.5, 0.3], [0.2, 0.1, -0.1], [0.05, 0.0, 0.02])
        if moving
        else BoundaryState(w[0])
    )
    mdl = allocator.model(gen, 7)
    t0 = velocity_ramp_times(w, LIMITS)
    p = mdl.parameters(t0, w, start, LIMITS)
    u = np.linspace(0.6, 1.3, 7)  # unequal factors: not a uniform scaling
    ref = gen.solve(w, t0 * u, start).trajectory
    coeffs = np.array(mdl.coefficients(u, p)).reshape(7, gen.n_coeffs, 3)
    np.testing.assert_allclose(coeffs, ref.coeffs, rtol=0, atol=MODEL_COEFF_TOL)
    vel, acc = (np.array(x) for x in mdl.samples(u, p))
    t = (ref.knot_times[:-1, None] + ref.segment_times[:, None] * mdl.taus[None, :]).ravel()
    v_ref, a_ref = ref(t, 1), ref(t, 2)
    np.testing.assert_allclose(vel, v_ref, rtol=0, atol=MODEL_DERIV_RTOL * np.abs(v_ref).max())
    np.testing.assert_allclose(acc, a_ref, rtol=0, atol=MODEL_DERIV_RTOL * np.abs(a_ref).max())


def test_basis_derivatives_match_numpy(allocator, gen):
    """The one symbolic polynomial: jacobian-in-τ derivatives equal numpy's polyder."""
    mdl = allocator.model(gen, 7)
    c = np.random.default_rng(0).normal(size=gen.n_coeffs)
    for tau in (0.0, 0.3, 1.0):
        got = [float(x) for x in mdl.basis(c, tau)]
        ref = [
            np.polynomial.polynomial.polyval(tau, np.polynomial.polynomial.polyder(c, k))
            for k in range(4)
        ]
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13)


def test_canonical_problem(allocator, gen, caplog):
    caplog.set_level(logging.ERROR, logger="toppra")  # toppra logs failed attempts (restored)
    w = canonical_waypoints()
    res = allocator.allocate(gen, w)
    assert res.status == "nlp", res.ipopt_status
    traj = res.solution.trajectory
    assert_within_limits(traj)
    base = baseline(gen, w)
    assert res.baseline_duration == pytest.approx(base.duration, rel=1e-12)
    assert traj.duration < base.duration
    np.testing.assert_allclose(traj.waypoints, w, atol=1e-9)
    np.testing.assert_allclose(res.times, traj.segment_times)
    topp = TimeOptimal(LIMITS)
    base_min = topp.retime(base).min_duration
    # issue 10's target, against TOPP-RA's time on the path the planner flies today
    assert traj.duration / base_min <= TOPP_TARGET
    # on its own (smoother, faster) path the gap shrinks clearly too
    own = traj.duration / topp.retime(traj).min_duration
    assert own <= OWN_PATH_GAIN * (base.duration / base_min)


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 8),
    moving=st.booleans(),
)
def test_never_slower_than_uniform_and_within_limits(allocator, gen, seed, n, moving):
    rng = np.random.default_rng(seed)
    w = rng.uniform([0, 0, 1], [50, 50, 45], (n, 3))
    if np.min(np.linalg.norm(np.diff(w, axis=0), axis=1)) < 1.0:
        w[1:] += np.arange(1, n)[:, None] * 1.0  # keep consecutive waypoints apart
    start = None
    if moving:
        v0 = rng.uniform(-1, 1, 3)
        a0 = rng.uniform(-0.5, 0.5, 3)
        start = BoundaryState(w[0], v0, a0)
    try:
        base = baseline(gen, w, start)
    except TrajectoryInfeasible:  # no safe baseline (fast start away from w[1]): raise too
        with pytest.raises(TrajectoryInfeasible):
            allocator.allocate(gen, w, start)
        return
    res = allocator.allocate(gen, w, start)
    traj = res.solution.trajectory
    assert_within_limits(traj)
    assert traj.duration <= base.duration * (1 + 1e-12)
    assert res.baseline_duration == pytest.approx(base.duration, rel=1e-12)
    if start is not None:  # the moving start is kept
        np.testing.assert_allclose(traj(0.0, 1), start.velocity, atol=1e-9)
        np.testing.assert_allclose(traj(0.0, 2), start.acceleration, atol=1e-9)
    if res.used_nlp:
        assert traj.duration < base.duration


def test_single_segment_falls_back(allocator, gen):
    """One rest-to-rest segment: the uniform scale is already optimal."""
    w = np.array([[0.0, 0.0, 10.0], [30.0, 10.0, 20.0]])
    res = allocator.allocate(gen, w)
    assert res.status == "baseline-not-faster"
    assert not res.used_nlp
    assert res.duration == res.baseline_duration
    assert_within_limits(res.solution.trajectory)


def test_unconverged_nlp_is_still_safe(gen):
    w = canonical_waypoints()
    res = TimeAllocator(LIMITS, max_iter=1).allocate(gen, w)
    assert res.iterations <= 1
    assert res.status in ("nlp-not-converged", "baseline-not-faster", "baseline-nlp-failed")
    assert res.duration <= res.baseline_duration
    assert_within_limits(res.solution.trajectory)


def test_exact_hessian_same_optimum(allocator, gen):
    w = canonical_waypoints()[:5]
    a = allocator.allocate(gen, w)
    b = TimeAllocator(LIMITS, exact_hessian=True).allocate(gen, w)
    assert a.status == b.status == "nlp"
    assert b.duration == pytest.approx(a.duration, rel=1e-3)  # IPOPT tol 1e-6 on u


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"samples_per_segment": 1}, "samples_per_segment"),
        ({"max_iter": 0}, "max_iter"),
        ({"min_factor": 1.5}, "min_factor"),
        ({"tol": 0.0}, "tol"),
        ({"exact_hessian": 1}, "exact_hessian"),
    ],
)
def test_bad_settings(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TimeAllocator(LIMITS, **kwargs)


def test_bad_inputs(allocator, gen):
    with pytest.raises(ValueError, match="max_speed"):
        TimeAllocator(DynamicLimits.__new__(DynamicLimits))
    with pytest.raises(ValueError, match="generator"):
        allocator.allocate(object(), canonical_waypoints())
    with pytest.raises(ValueError, match="waypoints"):
        allocator.allocate(gen, np.zeros((1, 3)))
    w = canonical_waypoints()
    with pytest.raises(ValueError, match="start"):
        allocator.allocate(gen, w, BoundaryState(w[1]))


def _fields(res):
    """An allocation's decisions and numbers, without its wall times."""
    t = res.solution.trajectory
    return (res.status, res.ipopt_status, res.iterations, res.times.tobytes(), t.coeffs.tobytes())


def test_compiled_models_are_shared_and_answer_as_new_ones(gen, monkeypatch):
    """Every allocator of a thread shares the compiled NLP of a structure, whatever its
    limits (they are NLP parameters), and a used solver answers bit for bit as a fresh
    one: the cache cannot change a mission's flight."""
    from ipp_opt.trajectory import time_allocation as ta

    monkeypatch.setattr(ta, "_COMPILED", threading.local())  # an empty cache
    w = canonical_waypoints()
    other = np.random.default_rng(1).uniform([0, 0, 1], [50, 50, 45], (8, 3))
    moving = BoundaryState(other[0], [1.0, -0.5, 0.3], [0.2, 0.1, -0.1])
    fresh = _fields(TimeAllocator(LIMITS).allocate(gen, w))
    slow, fast = TimeAllocator(DynamicLimits(2.0, 1.0)), TimeAllocator(LIMITS)
    assert slow.model(gen, 7) is fast.model(gen, 7)
    slow.allocate(gen, other)  # the solver sees other problems first
    fast.allocate(gen, other, moving)
    assert _fields(fast.allocate(gen, w)) == fresh
    assert TimeAllocator(LIMITS, tol=1e-5).model(gen, 7) is not fast.model(gen, 7)


def test_compiled_model_cache_is_bounded_and_per_thread(gen, monkeypatch):
    from ipp_opt.trajectory import time_allocation as ta

    monkeypatch.setattr(ta, "_COMPILED", threading.local())
    monkeypatch.setattr(ta, "MODEL_CACHE_SIZE", 2)
    alloc = TimeAllocator(LIMITS)
    one, two = alloc.model(gen, 1), alloc.model(gen, 2)
    assert alloc.model(gen, 1) is one  # a hit moves 1 to the back: 2 goes first
    alloc.model(gen, 3)
    assert alloc.model(gen, 1) is one
    assert alloc.model(gen, 2) is not two  # dropped and built again
    seen = []
    thread = threading.Thread(target=lambda: seen.append(alloc.model(gen, 1)))
    thread.start()
    thread.join()
    assert seen[0] is not one  # another thread builds its own


@pytest.mark.parametrize(
    "n_segments, derivative, end", [(1, 4, "rest"), (9, 4, "rest"), (6, 3, "free")]
)
def test_envelope_cholesky_builds_the_same_expressions(n_segments, derivative, end):
    """The symbolic solve restricted to the assembled pattern's envelope gives the same
    expressions as the one that visits every entry of the (dense, SX.zeros) matrix: the
    same instruction count and bit-identical values, and the pattern is exact (every
    entry outside it is an exact zero)."""
    import casadi as ca

    from ipp_opt.trajectory import time_allocation as ta
    from ipp_opt.trajectory.problem import Structure, hermite_hessian

    n_coeffs = 10 if derivative == 4 else 8
    st = Structure(n_segments, derivative, n_coeffs, end)
    times = ca.SX.sym("t", n_segments)
    h = [times[0]] + [0.5 * (times[j - 1] + times[j]) for j in range(1, n_segments)]
    h.append(times[n_segments - 1])
    big, _, nonzero = ta._reduced_hessian(
        st, times, h, hermite_hessian(n_coeffs, derivative), derivative
    )
    outside = np.argwhere(~nonzero)
    assert all(big[int(i), int(j)].is_zero() for i, j in outside)
    nf = st.n_free
    rhs = ca.SX.sym("b", nf, 3)
    args = [times, ca.vec(rhs)]
    dense = ca.Function("d", args, [ta._banded_cholesky_solve(big[:nf, :nf], rhs)])
    banded = ca.Function(
        "b", args, [ta._banded_cholesky_solve(big[:nf, :nf], rhs, nonzero[:nf, :nf])]
    )
    assert banded.n_instructions() == dense.n_instructions()
    rng = np.random.default_rng(n_segments)
    for _ in range(3):
        x = [rng.uniform(0.5, 3.0, n_segments), rng.normal(size=3 * nf)]
        assert np.array(banded(*x)).tobytes() == np.array(dense(*x)).tobytes()
