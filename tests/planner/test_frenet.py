"""The polynomials meet their boundary conditions and are continued along their tangent."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from stlkit.planner.frenet import evaluate, quartic_velocity_keeping, quintic

speeds = st.floats(0.0, 40.0)
accels = st.floats(-8.0, 8.0)
offsets = st.floats(-10.0, 10.0)
end_times = st.integers(4, 20).map(lambda k: k * 0.1)


@given(st.floats(-100, 100), speeds, accels, speeds, end_times)
def test_quartic_meets_velocity_keeping_conditions(s0, v0, a0, v1, T):
    c = quartic_velocity_keeping(s0, v0, a0, v1, T)
    at_0 = [P.polyval(0.0, P.polyder(c, m)) for m in range(3)]
    at_T = [P.polyval(T, P.polyder(c, m)) for m in (1, 2)]
    np.testing.assert_allclose(at_0, [s0, v0, a0], atol=1e-9)
    np.testing.assert_allclose(at_T, [v1, 0.0], atol=1e-8 * (1 + abs(v1) + abs(a0)))


@given(offsets, st.floats(-3, 3), st.floats(-3, 3), offsets, end_times)
def test_quintic_meets_rest_to_rest_conditions(d0, dv0, da0, d1, T):
    c = quintic(d0, dv0, da0, d1, T)
    at_0 = [P.polyval(0.0, P.polyder(c, m)) for m in range(3)]
    at_T = [P.polyval(T, P.polyder(c, m)) for m in range(3)]
    np.testing.assert_allclose(at_0, [d0, dv0, da0], atol=1e-9)
    np.testing.assert_allclose(at_T, [d1, 0.0, 0.0], atol=1e-8)


def test_coefficients_broadcast_over_batches():
    c = quintic(0.0, 0.0, 0.0, np.array([[1.0, 2.0, 3.0]]), np.array([[1.0], [2.0]]))
    assert c.shape == (2, 3, 6)
    assert np.allclose(c[1, 2], quintic(0.0, 0.0, 0.0, 3.0, 2.0))


@given(st.floats(-100, 100), speeds, accels, speeds, end_times)
def test_evaluate_matches_polynomial_and_continues_at_constant_speed(s0, v0, a0, v1, T):
    c = quartic_velocity_keeping(s0, v0, a0, v1, T)
    t = np.arange(21) * 0.1
    out = evaluate(c[None], np.array([T]), t)[:, 0]  # (4, K)
    before = t <= T
    for m in range(4):
        np.testing.assert_allclose(out[m, before], P.polyval(t[before], P.polyder(c, m)), atol=1e-7)
    s_T = P.polyval(T, c)
    np.testing.assert_allclose(out[0, ~before], s_T + v1 * (t[~before] - T), atol=1e-6)
    np.testing.assert_allclose(out[1, ~before], v1, atol=1e-7)
    assert np.all(out[2:, ~before] == 0.0)


def test_lateral_extension_holds_the_target():
    c = quintic(1.0, 0.5, -0.2, 4.0, 1.2)
    t = np.arange(21) * 0.1
    d, d_d, d_dd, d_ddd = evaluate(c[None], np.array([1.2]), t)[:, 0]
    after = t > 1.2 + 1e-12
    np.testing.assert_allclose(d[after], 4.0, atol=1e-9)
    np.testing.assert_allclose(d_d[after], 0.0, atol=1e-9)
    assert np.all(d_dd[after] == 0) and np.all(d_ddd[after] == 0)
