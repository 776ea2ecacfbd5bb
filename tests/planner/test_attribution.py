"""Who is at fault in a collision of the ego: each kind on a hand-built situation, and in the closed loop."""

import numpy as np
import pytest

from stlkit.planner.attribution import attribute, count
from stlkit.planner.lattice import Candidates, brake_in_lane
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.testing import scenario_of
from stlkit.traffic.training import EgoStart, TrainingScenario
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Dense

DT = 0.1
W = 31  # 3 s of history and the collision's sample
T = np.arange(W) * DT  # (W,) [s]


def ego_track(x, y):
    x, y = np.broadcast_to(x, (W,)).astype(float), np.broadcast_to(y, (W,)).astype(float)
    return {"x": x, "y": y, "heading": np.arctan2(np.gradient(y, DT), np.gradient(x, DT))}


def other(x, y, length=4.5, width=1.8, vid=7):
    """One vehicle over the window as a Dense (1, W)."""
    x, y = np.broadcast_to(x, (W,)).astype(float)[None], np.broadcast_to(y, (W,)).astype(float)[None]
    vx, vy = np.gradient(x, DT, axis=1), np.gradient(y, DT, axis=1)
    zeros = np.zeros_like(x)
    return Dense(np.array([vid]), 0, x, y, vx, vy, zeros, zeros, np.arctan2(vy, vx), np.array([length]),
                 np.array([width]), np.ones((1, W), dtype=bool))


def lane_change(y0, y1, t0, duration):
    """A quintic from y0 to y1 [m] that starts at t0 [s] of the window."""
    u = np.clip((T - t0) / duration, 0.0, 1.0)
    return y0 + (y1 - y0) * u**3 * (10 - 15 * u + 6 * u**2)


def judge(ego, others):
    (c,) = attribute(ego, EGO_LENGTH, EGO_WIDTH, others, DT, frame=100)
    assert c.other == 7 and c.frame == 100
    return c.kind, c.ego_at_fault


def test_the_ego_driving_into_a_slower_vehicle_ahead_is_its_fault():
    # The ego at 20 m/s reaches a car at 10 m/s in its lane: their boxes meet at the last sample.
    ego = ego_track(20.0 * T, 1.75)
    front = 20.0 * T[-1] + (4.5 + EGO_LENGTH) / 2 - 0.5 - 10.0 * (T[-1] - T)  # touches 0.5 m deep at the end
    assert judge(ego, other(front, 1.75)) == ("ego_drove_into", True)


def test_a_follower_driving_into_the_braking_ego_is_not_its_fault():
    x_e = 100 + 20 * T - 4.0 * T**2  # braking at 8 m/s²
    behind = x_e[-1] - (4.5 + EGO_LENGTH) / 2 + 0.3 - 20.0 * (T[-1] - T)
    assert judge(ego_track(x_e, 1.75), other(behind, 1.75)) == ("rear_ended", False)


def test_a_side_swipe_is_the_fault_of_the_one_changing_lanes():
    x = 50 + 25 * T
    y_ego = lane_change(1.75, 5.25, 1.0, 3.0)  # the ego moves left into a car beside it
    beside = y_ego[-1] + (EGO_WIDTH + 1.8) / 2 - 0.05
    assert judge(ego_track(x, y_ego), other(x + 1.0, beside)) == ("side_swipe", True)
    y_other = lane_change(5.25, 1.75, 1.0, 3.0)  # a car beside the ego moves right into it
    y_other = y_other - y_other[-1] + 1.75 + (EGO_WIDTH + 1.8) / 2 - 0.05
    assert judge(ego_track(x, 1.75), other(x + 1.0, y_other)) == ("side_swipe", False)


def test_a_rear_end_just_after_a_cut_in_is_the_fault_of_the_one_cutting_in():
    # A car changes into the ego's lane 2 s before the end, close and slower: the ego drives into it.
    x_e = 20.0 * T
    gap = (4.5 + EGO_LENGTH) / 2 - 0.4
    y = lane_change(5.25, 1.75, 1.0, 1.5)
    assert judge(ego_track(x_e, 1.75), other(x_e[-1] + gap - 15.0 * (T[-1] - T), y)) == ("cut_in", False)
    # The ego cuts in just in front of a faster car, which runs into it.
    y_ego = lane_change(5.25, 1.75, 1.0, 1.5)
    assert judge(ego_track(x_e, y_ego), other(x_e[-1] - gap - 25.0 * (T[-1] - T), 1.75)) == ("cut_in", True)
    # The same cut-in more than 3 s before the contact is an ordinary rear-end.
    assert judge(ego_track(x_e, 1.75), other(x_e[-1] + gap - 15.0 * (T[-1] - T), 1.75)) == ("ego_drove_into", True)


def test_count_tallies_fault_and_kinds():
    rows = [{"kind": "rear_ended", "ego_at_fault": False}, {"kind": "side_swipe", "ego_at_fault": True}]
    c = count(rows)
    assert (c["ego_at_fault"], c["not_ego_at_fault"], c["rear_ended"], c["side_swipe"], c["cut_in"]) == (1, 1, 1, 1, 0)
    nobody = Dense(np.zeros(0, np.int64), 0, *(np.zeros((0, W)),) * 7, np.zeros(0), np.zeros(0), np.zeros((0, W), bool))
    assert attribute(ego_track(0.0, 0.0), EGO_LENGTH, EGO_WIDTH, nobody, DT, 0) == []


# --------------------------------------------------------------------------- in the closed loop


def setup(vehicles, ego_x, ego_y, speed, duration=12.0):
    """A training scenario on a two-lane road (3.5 m lanes) with the given recorded vehicles."""
    t = np.arange(round(duration / DT) + 1) * DT
    sc = scenario_of({i: v(t) for i, v in vehicles.items()}, DT, lanes=(0.0, 3.5, 7.0), x_range=(0.0, 2000.0))
    lane = int(ego_y > 3.5)
    return TrainingScenario(sc, EgoStart(ego_x, ego_y, lane, speed, EGO_LENGTH, EGO_WIDTH), ego_x + 500.0,
                            float("inf"), 0)


def drive(env, trajectory, steps=40):
    """Follow trajectory(state) until the episode ends; the last info."""
    _, info = env.reset(seed=0, options={"scenario": 0})
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(trajectory(env))
        if terminated or truncated:
            break
    return info


def braking(env):
    return brake_in_lane(env.ego().frenet(), env.scenario.road, env.planner.config)


def constant(vy=0.0):
    """Keep the speed, moving sideways at vy [m/s]."""
    def follow(env):
        e, pc = env.ego(), env.planner.config
        t = pc.times[None]  # (1, K)
        one = np.ones_like(t)
        x, y = e.x + e.vx * t, e.y + vy * t
        return Candidates(t=t, s=x, s_d=e.vx * one, s_dd=0 * one, s_ddd=0 * one, d=y, d_d=vy * one, d_dd=0 * one,
                          d_ddd=0 * one, x=x, y=y, heading=np.arctan2(vy, e.vx) * one, v=np.hypot(e.vx, vy) * one,
                          a=0 * one, curvature=0 * one, yaw_rate=0 * one, end_time=np.array([pc.horizon]),
                          target_speed=np.array([e.vx]), target_d=np.array([y[0, -1]]))
    return follow


@pytest.mark.parametrize("traffic", ["replay", "reactive"])
def test_the_closed_loop_reports_an_ego_driving_into_a_standing_car(traffic):
    s = setup({1: lambda t: {"x": 200.0 + 0 * t, "y": 1.75, "vx": 0.0}}, 150.0, 1.75, 20.0)
    env = ReplayEnv(s, config=EnvConfig(time_limit=10.0, traffic=traffic))
    info = drive(env, constant())
    assert info["termination"] == "collision" and info["ego_at_fault"]
    assert [(c["other"], c["kind"], c["ego_at_fault"]) for c in info["collisions"]] == [(1, "ego_drove_into", True)]


def test_the_closed_loop_reports_a_side_swipe_by_the_ego():
    s = setup({1: lambda t: {"x": 150.0 + 20 * t, "y": 5.25, "vx": 20.0}}, 150.0, 1.75, 20.0)
    info = drive(ReplayEnv(s, config=EnvConfig(time_limit=10.0)), constant(vy=1.0))
    assert [(c["kind"], c["ego_at_fault"]) for c in info["collisions"]] == [("side_swipe", True)]


def test_a_replayed_follower_driving_into_the_braking_ego_is_not_its_fault():
    s = setup({1: lambda t: {"x": 125.0 + 20 * t, "y": 1.75, "vx": 20.0}}, 150.0, 1.75, 20.0)
    info = drive(ReplayEnv(s, config=EnvConfig(time_limit=10.0)), braking)
    assert info["termination"] == "collision" and not info["ego_at_fault"]
    assert [(c["kind"], c["ego_at_fault"]) for c in info["collisions"]] == [("rear_ended", False)]
