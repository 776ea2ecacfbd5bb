"""Reactive traffic: the others start from their recording and react to the ego; replay stays as it was."""

import numpy as np
import pytest

from stlkit.planner.collision import overlap
from stlkit.planner.lattice import brake_in_lane
from stlkit.planner.plan import baseline
from stlkit.planner.sim import EnvConfig, ReplayEnv, rollout
from stlkit.planner.truck_and_sign import truck_and_sign
from stlkit.testing import scenario_of
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.training import EgoStart, TrainingScenario
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH
from tests.recordings import generated

DT = 0.1


def setup(vehicles, ego_x=150.0, ego_y=1.75, speed=20.0, duration=12.0, lanes=(0.0, 3.5, 7.0)):
    """A training scenario with vehicles {id: f(t) -> channels} recorded on a straight road."""
    t = np.arange(round(duration / DT) + 1) * DT
    sc = scenario_of({i: v(t) for i, v in vehicles.items()}, DT, lanes=lanes, x_range=(0.0, 2000.0))
    return TrainingScenario(sc, EgoStart(ego_x, ego_y, 0, speed, EGO_LENGTH, EGO_WIDTH), ego_x + 500.0,
                            float("inf"), 0)


def brake_all_the_way(env, steps=30):
    """The ego brakes to a stop in its lane and stands; the infos of every step."""
    _, info = env.reset(seed=0, options={"scenario": 0})
    infos = [info]
    for _ in range(steps):
        plan = brake_in_lane(env.ego().frenet(), env.scenario.road, env.planner.config)
        _, _, terminated, truncated, info = env.step(plan)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def test_a_reactive_follower_brakes_behind_the_braking_ego_where_a_replayed_one_drives_into_it():
    # A car 20 m behind the ego (bumper to bumper) at the ego's 20 m/s; the ego brakes at 8 m/s² to a stop.
    follower = {1: lambda t: {"x": 150.0 - 20.0 - (4.5 + EGO_LENGTH) / 2 + 20.0 * t, "y": 1.75, "vx": 20.0}}
    replay = brake_all_the_way(ReplayEnv(setup(follower), config=EnvConfig(time_limit=10.0)))
    assert replay[-1]["termination"] == "collision"
    assert [(c["kind"], c["ego_at_fault"]) for c in replay[-1]["collisions"]] == [("rear_ended", False)]

    # On one lane it cannot pass: it brakes and stops behind the ego.
    env = ReplayEnv(setup(follower, lanes=(0.0, 3.5)), config=EnvConfig(time_limit=10.0, traffic="reactive"))
    reactive = brake_all_the_way(env)
    assert not any(i["collision"] for i in reactive) and reactive[-1]["termination"] == "time_limit"
    d = env.others(0, len(env.trajectory["x"]))
    assert d.present.all()
    assert d.vx[0, -1] < 0.1 and (np.diff(d.x[0]) >= -1e-9).all()  # it stopped behind the ego, never reversing
    assert env.trajectory["x"][-1] - d.x[0, -1] - (4.5 + EGO_LENGTH) / 2 > 1.0  # with room to spare
    assert d.ax[0].min() < -3.0  # it had to brake hard, not merely coast
    # With a free lane beside it, it may pass instead; it never hits the ego either way.
    env = ReplayEnv(setup(follower), config=EnvConfig(time_limit=10.0, traffic="reactive"))
    assert not any(i["collision"] for i in brake_all_the_way(env))


def test_a_reactive_vehicle_does_not_drive_through_a_standing_ego_nor_others():
    # Two cars in the ego's lane behind it and one in the left lane beside it; the ego stops.
    cars = {1: lambda t: {"x": 100.0 + 22.0 * t, "y": 1.75, "vx": 22.0},
            2: lambda t: {"x": 60.0 + 22.0 * t, "y": 1.75, "vx": 22.0},
            3: lambda t: {"x": 140.0 + 21.0 * t, "y": 5.25, "vx": 21.0}}
    env = ReplayEnv(setup(cars), config=EnvConfig(time_limit=10.0, traffic="reactive"))
    infos = brake_all_the_way(env)
    assert not any(i["collision"] for i in infos)
    n = len(env.trajectory["x"])
    d = env.others(0, n)
    for k in range(n):  # no two of the others overlap either
        p = np.flatnonzero(d.present[:, k])
        hit = overlap(d.x[p, k, None], d.y[p, k, None], d.heading[p, k, None], d.length[p, None], d.width[p, None],
                      d.x[None, p, k], d.y[None, p, k], d.heading[None, p, k], d.length[None, p], d.width[None, p])
        assert hit.sum() == len(p)  # each overlaps only itself


def test_vehicles_entering_later_enter_at_their_recorded_entry_state():
    present2 = np.arange(121) >= 13  # enters between two model instants (odd sample)
    present3 = np.arange(121) >= 40  # enters at a model instant
    cars = {1: lambda t: {"x": 300.0 + 25.0 * t, "y": 5.25, "vx": 25.0},
            2: lambda t: {"x": 0.0 + 30.0 * (t - 1.3), "y": 1.9, "vx": 30.0, "present": present2},
            3: lambda t: {"x": 0.0 + 28.0 * (t - 4.0), "y": 5.0, "vx": 28.0, "vy": 0.0, "present": present3}}
    s = setup(cars, ego_x=600.0, ego_y=1.75)
    env = ReplayEnv(s, config=EnvConfig(time_limit=8.0, traffic="reactive"))
    rollout(env, seed=0)
    n = len(env.trajectory["x"])
    d, rec = env.others(0, n), s.scenario.traffic.window(0, n)
    assert list(d.ids) == list(rec.ids) == [1, 2, 3]
    for k, first in ((1, 13), (2, 40)):
        assert not d.present[k, :first].any() and d.present[k, first]
        for c in ("x", "y", "vx", "vy", "ax", "ay", "heading"):
            assert getattr(d, c)[k, first] == getattr(rec, c)[k, first], c
    # and at the episode's start everyone is where the recording has them
    for c in ("x", "y", "vx", "vy", "ax", "ay", "heading"):
        assert getattr(d, c)[0, 0] == getattr(rec, c)[0, 0]


@pytest.fixture(scope="module")
def traffic():
    return generated(GeneratorConfig(duration=60.0, seed=5, density=20.0, slow_trucks=0.5), 1)  # as the other planner tests


def test_reactive_episodes_repeat_with_the_seed_and_write_a_valid_episode(traffic):
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=6.0, traffic="reactive"))
    first = rollout(env, seed=2)
    x, others = env.trajectory["x"], env.others(0, len(env.trajectory["x"]))
    episode = env.episode()
    again = rollout(env, seed=2)
    assert first.termination == again.termination
    np.testing.assert_array_equal(x, env.trajectory["x"])
    np.testing.assert_array_equal(others.x, env.others(0, len(x)).x)
    assert env.ego_id in episode.traffic.ids and episode.source["simulation"]["traffic"] == "reactive"
    # the planner saw a constant-velocity prediction of the reactive traffic from now on
    sit = env.situation()
    fut = sit.future()
    now = fut.present[:, 0]
    np.testing.assert_allclose(fut.x[now, 5], fut.x[now, 0] + fut.vx[now, 0] * 0.5)


# --------------------------------------------------------------------------- replay unchanged


def test_replay_is_the_default_and_its_episodes_are_unchanged():
    """The truck-and-sign episode of the baseline, as it was before reactive traffic existed."""
    assert EnvConfig().traffic == "replay"
    env = ReplayEnv(truck_and_sign(), baseline(), EnvConfig(time_limit=10.0))
    out = rollout(env, seed=0)
    ego, rho = env.trajectory, env.robustness
    assert out.termination == "time_limit" and len(ego["x"]) == 101
    got = [ego["x"][-1], ego["y"][-1], ego["v"][-1], ego["x"][50], ego["y"][50], rho["R_I6"].min(), rho["R_G1"].min()]
    np.testing.assert_allclose(got, GOLDEN, rtol=1e-12, atol=1e-12)
    assert not any(i["collisions"] for i in out.infos)


#: Computed with the closed loop of before reactive traffic (commit b205e9d); bit-identical there.
GOLDEN = [366.34946733925835, 4.755, 30.0, 216.34946733925833, 4.755, -0.009999999999999988, 0.03125]


def test_reactive_traffic_refuses_an_unknown_mode():
    with pytest.raises(ValueError, match="traffic must be"):
        EnvConfig(traffic="interactive")
