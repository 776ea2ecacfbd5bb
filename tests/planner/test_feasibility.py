"""Feasibility agrees with a direct, one sample at a time evaluation of every limit."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from stlkit.planner import feasibility
from stlkit.planner.frenet import quartic_velocity_keeping, quintic
from stlkit.planner.lattice import FrenetState, PlannerConfig, sample
from stlkit.traffic.world import Road
from tests.examples import examples

ROAD = Road((0.0, 3.5, 7.0, 10.5), 0.0, 1000.0)
CFG = PlannerConfig(level=0)
TOL = 1e-9


def direct(c, b, road, cfg):
    """The set of constraints candidate b breaks, sample by sample in scalar arithmetic."""
    broken = set()
    for k in range(c.s.shape[1]):
        vx, vy, ax, ay = c.s_d[b, k], c.d_d[b, k], c.s_dd[b, k], c.d_dd[b, k]
        jx, jy = c.s_ddd[b, k], c.d_ddd[b, k]
        speed = math.hypot(vx, vy)
        v = speed if vx >= 0 else -speed
        if v < -TOL:
            broken.add("speed")
        if speed > 1e-9:
            a = (vx * ax + vy * ay) / v
            num = vx * ay - vy * ax  # κ = num / v³, so κ̇ = (num' v³ - num · 3v² a) / v⁶
            kappa = num / v**3
            kappa_dot = ((vx * jy - vy * jx) * v**3 - num * 3 * v**2 * a) / v**6
            yaw_rate = kappa * v
        else:
            a, kappa, kappa_dot, yaw_rate = ax, 0.0, 0.0, 0.0
        a_lim = cfg.a_max if abs(v) <= cfg.v_switch else cfg.a_max * cfg.v_switch / abs(v)
        if abs(a) > a_lim + TOL:
            broken.add("acceleration")
        if abs(kappa) > cfg.kappa_max + TOL:
            broken.add("curvature")
        if abs(yaw_rate) > cfg.kappa_max * abs(v) + TOL:
            broken.add("yaw_rate")
        delta = math.atan(cfg.wheelbase * kappa)  # steering angle of the single-track model
        if abs(kappa_dot) > cfg.steering_rate_max / (cfg.wheelbase * math.cos(delta) ** 2) + TOL:
            broken.add("curvature_rate")
        h = 0.0 if vx * vx + vy * vy <= 1e-18 else math.atan2(vy, vx) if vx >= 0 else math.atan2(-vy, -vx)  # standstill: 0
        corners_y = [c.y[b, k] + sx * 0.5 * cfg.length * math.sin(h) + sy * 0.5 * cfg.width * math.cos(h)
                     for sx in (-1, 1) for sy in (-1, 1)]
        if min(corners_y) < road.bounds[0] - TOL or max(corners_y) > road.bounds[-1] + TOL:
            broken.add("road")
    return broken


states = st.builds(FrenetState, st.floats(0, 100), st.floats(0, 35), st.floats(-4, 4), st.floats(0.5, 10.0),
                   st.floats(-2, 2), st.floats(-3, 3))


@settings(max_examples=examples(40))
@given(states)
def test_feasibility_agrees_with_direct_computation(state):
    c = sample(state, ROAD, CFG)
    result = feasibility.check(c, ROAD, CFG)
    for b in range(len(c)):
        expected = direct(c, b, ROAD, CFG)
        got = {name for name, mask in result.failed.items() if mask[b]}
        assert got == expected, (b, got, expected)
        assert result.feasible[b] == (not expected)


def test_every_constraint_is_reached_by_some_fan():
    seen = set()
    for state in [FrenetState(0, 25, 0, 1.75), FrenetState(0, 1.0, -4.0, 5.25, 1.5, 0.0),
                  FrenetState(0, 2.0, 0, 1.75, 0.0, 0.0), FrenetState(0, 30, 0, 9.0, 1.5, 0)]:
        result = feasibility.check(sample(state, ROAD, PlannerConfig(level=1)), ROAD)
        seen |= {name for name, n in result.counts().items() if n}
    assert seen == set(feasibility.CONSTRAINTS)


def test_keeping_lane_and_speed_is_feasible():
    state = FrenetState(0.0, 25.0, 0.0, ROAD.centres[1])
    c = sample(state, ROAD, PlannerConfig(level=1))
    keep = np.flatnonzero((c.target_speed == 25.0) & (c.target_d == ROAD.centres[1]))
    assert feasibility.check(c, ROAD).feasible[keep].all()


@given(states)
def test_curvature_rate_is_the_time_derivative_of_curvature(state):
    c = sample(state, ROAD, CFG)
    rate = feasibility.curvature_rate(c)
    h = 1e-5
    for b in range(0, len(c), 7):
        T = c.end_time[b]
        cs = quartic_velocity_keeping(state.s, state.s_d, state.s_dd, c.target_speed[b], T)
        cd = quintic(state.d, state.d_d, state.d_dd, c.target_d[b], T)

        def kappa(t):
            vx, vy = P.polyval(t, P.polyder(cs)), P.polyval(t, P.polyder(cd))
            ax, ay = P.polyval(t, P.polyder(cs, 2)), P.polyval(t, P.polyder(cd, 2))
            return (vx * ay - vy * ax) / np.hypot(vx, vy) ** 3

        t = c.t[b][(c.t[b] > 2 * h) & (c.t[b] <= T) & (c.s_d[b] > 1.0)]
        # Second-order backward difference: at the end time κ̇ is the left limit.
        numeric = (3 * kappa(t) - 4 * kappa(t - h) + kappa(t - 2 * h)) / (2 * h)
        k = np.round(t / CFG.dt).astype(int)
        np.testing.assert_allclose(rate[b, k], numeric, rtol=1e-3, atol=1e-4)


def test_acceleration_limit_falls_above_the_switching_speed():
    cfg = PlannerConfig()
    np.testing.assert_allclose(cfg.acceleration_limit(np.array([0.0, 7.32, 14.64, 29.28])),
                               [11.5, 11.5, 5.75, 2.875])
    np.testing.assert_allclose(feasibility.curvature_rate_limit(np.array([0.0]), cfg), 0.4 / 2.579)
