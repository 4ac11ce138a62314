"""Property tests: random waypoint sets in the 50 × 50 × 45 m field box.

After limits are enforced — by time scaling of the closed form (issue item 3), by the
OSQP QP (item 2b) and by TOPP-RA retiming (item 4) — the speed and acceleration norms
stay within the limits on dense sampling (and by the exact check).
"""

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from ipp_opt.trajectory import (
    ClosedFormMinSnap,
    DynamicLimits,
    QPMinSnap,
    TimeOptimal,
    check_dynamics,
    scale_to_limits,
    velocity_ramp_times,
)

LIMITS = DynamicLimits(3.0, 1.5)
BOX = (50.0, 50.0, 45.0)  # m, the seed paper's field and start altitude
MIN_SPACING = 0.5  # m, consecutive waypoints closer than this are not generated
DENSE_RATE_HZ = 100.0
DENSE_TOL = 1e-6  # relative, = DYNAMICS_TOL
PROPERTY = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

coordinate = st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coordinate, coordinate, coordinate).map(lambda p: np.multiply(p, BOX))
waypoint_sets = st.lists(point, min_size=2, max_size=8).map(np.array)


def spaced(w):
    return bool(np.all(np.linalg.norm(np.diff(w, axis=0), axis=1) >= MIN_SPACING))


def assert_within_limits(traj):
    _, _, v, a = traj.sample(DENSE_RATE_HZ)
    assert np.linalg.norm(v, axis=1).max() <= LIMITS.max_speed * (1 + DENSE_TOL)
    assert np.linalg.norm(a, axis=1).max() <= LIMITS.max_accel * (1 + DENSE_TOL)
    assert check_dynamics(traj, LIMITS).ok


@PROPERTY
@given(waypoint_sets)
def test_scaled_closed_form_meets_limits(w):
    assume(spaced(w))
    sol = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), LIMITS)
    assert_within_limits(sol.trajectory)
    np.testing.assert_allclose(sol.trajectory.waypoints, w, atol=1e-8)


QP = QPMinSnap(LIMITS)  # shared: workspaces are reused across examples
QP_TIME_SLACK = 1.3  # the 6.5-factor times can be ≈10 % short for a polynomial; give room


@settings(PROPERTY, max_examples=30)
@given(waypoint_sets)
def test_qp_meets_limits(w):
    assume(spaced(w))
    sol = QP.solve(w, QP_TIME_SLACK * velocity_ramp_times(w, LIMITS))
    assert_within_limits(sol.trajectory)
    np.testing.assert_allclose(sol.trajectory.waypoints, w, atol=1e-6)


TOPP = TimeOptimal(LIMITS, gridpoints=100)


OUT_AND_BACK = np.array([[0, 0, 0], [50, 0, 0], [0, 0, 0], [50, 0, 0], [0, 0, 0]], float)
REVERSAL = np.array([[0, 0, 0], [0, 0, 45], [0, 0, 22.5]], float)


@settings(PROPERTY, max_examples=30)
@given(waypoint_sets)
@example(OUT_AND_BACK)  # the path stops and reverses inside: retimed piecewise
@example(REVERSAL)
def test_toppra_retiming_meets_limits(w):
    assume(spaced(w))
    poly = scale_to_limits(ClosedFormMinSnap(), w, velocity_ramp_times(w, LIMITS), LIMITS)
    res = TOPP.retime(poly.trajectory)
    assert res.min_duration <= poly.trajectory.duration * (1 + 1e-9)
    assert_within_limits(res.trajectory)
