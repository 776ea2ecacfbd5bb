"""The registered closed-loop environments: spaces, check_env, determinism, render, info, safety."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("torch")

import stlkit.envs  # noqa: E402  registers the environments
from stlkit.traffic.generator import GeneratorConfig  # noqa: E402
from tests.recordings import SHORT_WARM_UP, generated  # noqa: E402


@pytest.fixture(scope="module")
def recording():
    """Half a minute of dense generated traffic with slow trucks, one driving direction."""
    return generated(GeneratorConfig(duration=30.0, seed=3, density=20.0, slow_trucks=0.5, warm_up=SHORT_WARM_UP), 1)[0]


@pytest.mark.parametrize("env_id", list(stlkit.envs.ENV_IDS))
def test_check_env_passes_for_every_registered_environment(env_id, recording):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(env_id, recording=recording, render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("env_id", list(stlkit.envs.ENV_IDS))
def test_reset_with_a_seed_repeats_the_episode(env_id, recording):
    env = gymnasium.make(env_id, recording=recording, graph=False)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        env.action_space.seed(7)
        seq = [obs]
        for _ in range(4):
            obs, r, *_ = env.step(env.action_space.sample())
            seq.append((obs, r))
        runs.append(seq)
    a, b = runs
    np.testing.assert_array_equal(a[0]["ego"], b[0]["ego"])
    for (oa, ra), (ob, rb) in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(oa["neighbours"], ob["neighbours"])
        assert ra == rb
    other, _ = env.reset(seed=8)
    assert not np.array_equal(other["ego"], a[0]["ego"]) or not np.array_equal(other["neighbours"],
                                                                               a[0]["neighbours"])


def test_observation_layout_and_render(recording):
    from stlkit.envs.replay_obs import EGO_FEATURES, NEIGHBOUR_FEATURES

    env = gymnasium.make("stlkit/Replay-v0", recording=recording, neighbours=5, render_mode="rgb_array")
    obs, info = env.reset(seed=1)
    assert obs["ego"].shape == (len(EGO_FEATURES),) and obs["neighbours"].shape == (5, len(NEIGHBOUR_FEATURES))
    assert obs in env.observation_space
    ego = dict(zip(EGO_FEATURES, obs["ego"]))
    assert ego["speed"] == 15.0 and ego["lane_offset"] == 0.0  # the start: 15 m/s on a lane centre
    u = env.unwrapped.replay
    assert ego["goal_dx"] == pytest.approx(u.setup.goal_x - u.setup.ego.x)
    rows = obs["neighbours"][obs["neighbours"][:, 0] == 1]
    d = np.hypot(rows[:, 1], rows[:, 2])
    assert (np.diff(d) >= -1e-4).all()  # nearest first
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.std() > 0


def test_a_discrete_lane_change_reaches_the_lane_and_the_speed_level():
    light = generated(GeneratorConfig(duration=30.0, seed=1, density=6.0, warm_up=SHORT_WARM_UP), 1)[0]
    env = gymnasium.make("stlkit/Replay-v0", recording=light, speed_levels=(10.0, 20.0), graph=False)
    man = env.unwrapped.maneuvers
    assert env.action_space.n == 6 and man.describe(3) == "left @ 20 m/s" and man.describe(4) == "right @ 10 m/s"
    for seed in range(10):  # a start with a lane to the left that is free
        obs, _ = env.reset(seed=seed)
        road = env.unwrapped.replay.scenario.road
        lane0 = int(obs["ego"][5])
        if lane0 < road.num_lanes - 1:
            break
    lanes = []
    for k in range(8):  # left @ 20 m/s, then keep @ 20 m/s
        obs, r, terminated, truncated, info = env.step(3 if k == 0 else 1)
        lanes.append(int(obs["ego"][5]))
        if terminated or truncated:
            break
    assert lanes[-1] == lane0 + 1 and abs(obs["ego"][6]) < 0.5  # in the next lane, near its centre
    assert info["target"]["speed"] == 20.0 and obs["ego"][0] > 19.0 and not info["collision"]


def test_info_carries_each_rules_robustness_scores_reward_and_the_graph(recording):
    from stlkit.envs import to_graph

    env = gymnasium.make("stlkit/Replay-v0", recording=recording)
    env.reset(seed=2)
    _, r, _, _, info = env.step(env.action_space.sample())
    assert set(info["robustness"]) == {"R_G1", "R_I6", "R_I2"}
    for rule, samples in info["robustness_samples"].items():
        assert samples.shape == (5,) and info["robustness"][rule] == samples.min()  # the step's verdict
    rho = info["robustness"]
    scores = np.maximum(0.0, -np.array([rho["R_G1"], rho["R_I6"], rho["R_I2"]]))
    np.testing.assert_allclose(info["rulebook_scores"], scores)
    assert info["cost"] == pytest.approx(-info["rule_reward"])
    assert r == pytest.approx(np.clip(info["ego"]["vx"].mean() / 30, 0, 1) + info["rule_reward"])
    g = to_graph(info["graph"])
    assert g.num_graphs == 1 and g.ego_attr.shape == (1, 12) and g.x.shape[1] == 5


def test_the_planner_stays_the_safety_layer_whatever_the_agent_asks(recording):
    """Random targets never make the ego drive into anyone: a collision happens only when the
    planner found no collision-free candidate left and braked (the replayed traffic does not react,
    so a car behind can still run into an ego that the agent has slowed down)."""
    env = gymnasium.make("stlkit/ReplayContinuous-v0", recording=recording, graph=False)
    rng = np.random.default_rng(0)
    collisions, steps = [], 0
    for seed in range(3):
        env.reset(seed=seed)
        env.action_space.seed(seed)
        done = False
        while not done and steps < 60:
            _, _, terminated, truncated, info = env.step(env.action_space.sample() * rng.uniform(0.5, 1.0))
            if info["collision"]:
                collisions.append(info)
            steps += 1
            done = terminated or truncated
    assert all(i["fallback"] and all(c["where"] != "front" for c in i["collision_with"]) for i in collisions)
