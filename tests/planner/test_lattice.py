"""The fan: its size per level, its start and end states, and the planar quantities."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.planner.lattice import (
    FALLBACK_SLOPE,
    SAMPLES_PER_LEVEL,
    FrenetState,
    PlannerConfig,
    brake_in_lane,
    end_times,
    lateral_targets,
    planar_kinematics,
    sample,
    target_speeds,
)
from stlkit.traffic.world import Road
from tests.examples import examples

THREE_LANES = Road((0.0, 3.75, 7.5, 11.25), 0.0, 1000.0)
TWO_LANES = Road((0.0, 3.75, 7.5), 0.0, 1000.0)


@pytest.mark.parametrize("level, n_times, three, two", [(0, 3, 81, 54), (1, 5, 375, 250), (2, 7, 1701, 1134),
                                                         (3, 9, 7803, 5202)])
def test_candidate_count_per_level(level, n_times, three, two):
    cfg = PlannerConfig(level=level)
    n = SAMPLES_PER_LEVEL[level]
    assert len(end_times(cfg)) == n_times
    state = FrenetState(0.0, 25.0, 0.0, 5.625)
    assert len(sample(state, THREE_LANES, cfg)) == three == n_times * n * 3 * n
    assert len(sample(state, TWO_LANES, cfg)) == two


def test_end_times_run_from_t_min_to_the_horizon():
    np.testing.assert_allclose(end_times(PlannerConfig(level=1)), [0.4, 0.9, 1.4, 1.9, 2.0])
    np.testing.assert_allclose(end_times(PlannerConfig(level=3)), np.arange(4, 21, 2) * 0.1)


def test_target_speeds_stay_within_reach_and_include_the_desired_speed():
    cfg = PlannerConfig(level=1)
    slow = target_speeds(FrenetState(0.0, 5.0, 0.0, 0.0), cfg)
    np.testing.assert_allclose(slow, [0.0, 1.0, 5.0, 9.0, 13.0])  # ± speed_range, raised to standstill
    fast = target_speeds(FrenetState(0.0, 25.0, 0.0, 0.0), cfg, desired=27.0)
    span = cfg.a_max * cfg.v_switch / 25.0 * cfg.horizon / 1.5  # what the acceleration limit lets a quartic reach
    np.testing.assert_allclose(fast, [25.0 - span, 25.0 - span / 2, 25.0, 27.0, 25.0 + span])
    assert 30.0 not in target_speeds(FrenetState(0.0, 25.0, 0.0, 0.0), cfg, desired=30.0)  # out of reach
    c = sample(FrenetState(0.0, 25.0, 0.0, 1.875), THREE_LANES, cfg, desired_speed=27.0)
    assert set(np.unique(c.target_speed)) == set(fast)


def test_lateral_targets_cover_every_lane_and_keep_the_ego_inside_it():
    cfg = PlannerConfig(level=2)
    d = lateral_targets(THREE_LANES, cfg).reshape(3, -1)
    np.testing.assert_allclose(d[:, d.shape[1] // 2], THREE_LANES.centres)
    lo, hi = THREE_LANES.bounds[:-1, None], THREE_LANES.bounds[1:, None]
    assert np.all(d - cfg.width / 2 >= lo + cfg.lane_margin - 1e-12)
    assert np.all(d + cfg.width / 2 <= hi - cfg.lane_margin + 1e-12)


states = st.builds(FrenetState, st.floats(0, 500), st.floats(0, 40), st.floats(-3, 3), st.floats(0.5, 10.5),
                   st.floats(-1.5, 1.5), st.floats(-2, 2))


@given(states, st.integers(0, 2))
def test_candidates_start_at_the_state_and_reach_their_targets(state, level):
    cfg = PlannerConfig(level=level)
    c = sample(state, THREE_LANES, cfg)
    start = np.array([state.s, state.s_d, state.s_dd, state.d, state.d_d, state.d_dd])
    got = np.stack([c.s[:, 0], c.s_d[:, 0], c.s_dd[:, 0], c.d[:, 0], c.d_d[:, 0], c.d_dd[:, 0]], axis=1)
    np.testing.assert_allclose(got, np.broadcast_to(start, got.shape), atol=1e-9)
    end = np.round(c.end_time / cfg.dt).astype(int)
    rows = np.arange(len(c))
    np.testing.assert_allclose(c.s_d[rows, end], c.target_speed, atol=1e-7)
    np.testing.assert_allclose(c.d[rows, end], c.target_d, atol=1e-7)
    np.testing.assert_allclose(c.d[:, -1], c.target_d, atol=1e-7)
    np.testing.assert_allclose(c.s_d[:, -1], c.target_speed, atol=1e-7)
    assert np.all(c.target_speed >= 0)
    np.testing.assert_allclose(c.t[0], cfg.times)
    assert c.x is c.s and c.y is c.d


@settings(max_examples=examples(25))
@given(states)
def test_planar_quantities_agree_with_their_definitions(state):
    c = sample(state, THREE_LANES, PlannerConfig(level=0))
    forward = c.s_d > 1e-3
    np.testing.assert_allclose(np.abs(c.v[forward]), np.hypot(c.s_d, c.d_d)[forward])
    np.testing.assert_allclose(c.heading[forward], np.arctan2(c.d_d, c.s_d)[forward], atol=1e-12)
    np.testing.assert_allclose(c.yaw_rate[forward], (c.v * c.curvature)[forward], atol=1e-9)
    # Yaw rate is the heading's time derivative: compare with a finite difference on a fine grid.
    fine = sample(state, THREE_LANES, PlannerConfig(level=0, dt=0.001))
    moving = fine.s_d[:, 1:-1] > 1.0  # driving forwards: the heading is a smooth function of time
    moving &= np.abs(fine.t[:, 1:-1] - fine.end_time[:, None]) > 0.0015  # ... except across the end time
    dh = (fine.heading[:, 2:] - fine.heading[:, :-2]) / 0.002
    np.testing.assert_allclose(dh[moving], fine.yaw_rate[:, 1:-1][moving], atol=1e-2, rtol=1e-2)


def test_planar_kinematics_at_standstill_and_reversing():
    heading, v, a, kappa, yaw = planar_kinematics(np.array([0.0, -2.0]), np.array([1.0, 0.0]),
                                                  np.array([0.0, 0.0]), np.array([0.0, 0.0]))
    np.testing.assert_allclose(heading, [0.0, 0.0])
    np.testing.assert_allclose(v, [0.0, -2.0])
    np.testing.assert_allclose(a, [1.0, 0.0])
    assert np.all(kappa == 0) and np.all(yaw == 0)


def test_take_and_state_at():
    c = sample(FrenetState(10.0, 20.0, 0.0, 2.0), THREE_LANES)
    sub = c.take(np.array([3, 7]))
    assert len(sub) == 2 and np.array_equal(sub.d, c.d[[3, 7]])
    assert len(c.take(5)) == 1
    s = c.state_at(7, 5)
    assert (s.s, s.d_d) == (c.s[7, 5], c.d_d[7, 5])


@pytest.mark.parametrize("v0, d0", [(25.0, 4.4), (3.0, 1.0), (0.2, 5.63), (0.0, 6.0)])
def test_brake_in_lane_stops_and_returns_to_the_lane_centre(v0, d0):
    cfg = PlannerConfig()
    c = brake_in_lane(FrenetState(0.0, v0, 0.0, d0, 0.3, 0.0), THREE_LANES, cfg)
    assert len(c) == 1
    assert np.all(np.diff(c.s_d[0]) <= 1e-12) and np.all(c.s_d >= 0)
    np.testing.assert_allclose(c.s_d[0, 0], v0)
    decel = -np.diff(c.s_d[0]) / cfg.dt
    assert np.all(decel <= cfg.fallback_deceleration + 1e-9)
    t_stop = v0 / cfg.fallback_deceleration
    centre = THREE_LANES.centres[THREE_LANES.lane_of(d0)]
    rolled = c.s[0, -1] - c.s[0, 0]
    if abs(centre - d0) <= FALLBACK_SLOPE * rolled:  # rolling far enough to steer back to the centre
        np.testing.assert_allclose(c.d[0, -1], centre, atol=1e-9)
    else:  # as far towards it as FALLBACK_SLOPE lets it
        np.testing.assert_allclose(c.d[0, -1], d0 + np.sign(centre - d0) * FALLBACK_SLOPE * rolled, atol=1e-9)
    standing = c.t[0] >= np.ceil(t_stop / cfg.dt - 1e-9) * cfg.dt - 1e-9  # (K,) from the sample it stands at on
    np.testing.assert_allclose(c.d_d[0, standing][1:] if v0 == 0 else c.d_d[0, standing], 0.0, atol=1e-9)
    assert np.all(np.abs(c.heading[0, 1:]) < 0.5)  # never turned across the road
    if v0 / cfg.fallback_deceleration < cfg.horizon:
        stop = c.s_d[0] <= 1e-12
        np.testing.assert_allclose(c.s[0, stop], v0**2 / (2 * cfg.fallback_deceleration))


def test_config_rejects_off_grid_times_and_unknown_levels():
    with pytest.raises(ValueError, match="multiple"):
        PlannerConfig(horizon=2.05)
    with pytest.raises(ValueError, match="level"):
        PlannerConfig(level=4)
