"""RuleMonitor on highway-env: info, rewards, the bounded history, and agreement with `stlkit check`."""

import json

import numpy as np
import pytest

from stlkit.cli import main as stlkit
from stlkit.traffic.monitor import check
from stlkit.traffic.plaincsv import read_plain
from tests.envs.conftest import highway

RULES = ["R_G1", "R_I2", "R_I6", "R_G3"]
# highway-env's DiscreteMetaAction: 0 lane left, 1 idle, 2 lane right, 3 faster, 4 slower.
TAILGATE_LEFT_SLOW = [3, 3, 3, 3, 0, 1, 1, 0, 1, 4, 4, 4, 2, 1, 1]


def drive(env, actions, seed=0):
    """Run the actions (stopping at the end of the episode); the infos, reset's first."""
    _, info = env.reset(seed=seed)
    infos = [info]
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        infos.append(info)
        if terminated or truncated:
            break
    return infos


def monitor(**config):
    from stlkit.envs import RuleMonitor

    return RuleMonitor(highway("highway-fast-v0", **config), rules=RULES, no_overtaking=(350.0, 700.0),
                       speed_limit=27.0)


def agree_with_check(env, infos, tmp_path):
    """Export the episode, check it, and compare every frame's robustness with the step's info."""
    from stlkit.envs import export_episode

    path = export_episode(env, tmp_path / "episode.csv")
    scenario = read_plain(path)
    assert scenario.traffic.dt == pytest.approx(env.dt)
    rho = {r: np.array([i["robustness"][r] for i in infos]) for r in RULES}
    verdicts = check(scenario, ego=[1], rule_names=RULES, params={"speed_limit": 27.0})
    for v in verdicts:
        np.testing.assert_array_equal(v.frames, np.arange(len(infos)))
        np.testing.assert_allclose(v.trace, rho[v.rule], rtol=0, atol=1e-12, err_msg=v.rule)
        np.testing.assert_array_equal(v.trace < 0, rho[v.rule] < 0)
    return rho


def test_per_step_robustness_equals_stlkit_check_on_the_exported_csv(tmp_path, capsys):
    env = monitor()
    infos = drive(env, TAILGATE_LEFT_SLOW)
    rho = agree_with_check(env, infos, tmp_path)
    assert min(rho["R_I6"]) < 0 < max(rho["R_I6"])  # the lane changes to the left in the zone break R_I6
    assert min(rho["R_G3"]) < 0  # faster than 27 m/s
    # The command line reads the speed limit from the sidecar, as a recording's speedLimit.
    status = stlkit(["check", str(tmp_path / "episode.csv"), "--ego", "1", "--trace", "--format", "json",
                     *sum((["--rule", r] for r in RULES), [])])
    report = json.loads(capsys.readouterr().out)
    assert status == (1 if any((v < 0).any() for v in rho.values()) else 0)
    for item in report["results"]:
        trace = np.array([np.nan if v is None else v for v in item["trace"]])
        np.testing.assert_allclose(trace, rho[item["rule"]], rtol=0, atol=1e-12, err_msg=item["rule"])
        assert item["verdict"] == ("violated" if (rho[item["rule"]] < 0).any() else "satisfied")


def test_a_finer_policy_step_and_a_stop_with_continuous_actions_agree_too(tmp_path):
    env = monitor(policy_frequency=2, action={"type": "ContinuousAction"}, vehicles_count=8)
    stop = [np.array([-1.0, 0.0])] * 12 + [np.array([-0.2, 0.0])] * 2 + [np.array([0.0, 0.0])] * 3  # -4, -1 m/s², 0
    infos = drive(env, stop)
    assert env.dt == 0.5 and env.rules.capacity == 3 / 0.5 + 2  # R_G1: t_c = 3 s of O, one more for P
    speeds = [i["speed"] for i in infos]
    assert speeds[0] > 20.0 and min(np.abs(speeds)) < 1.0  # it came to a stop
    agree_with_check(env, infos, tmp_path)
    assert env.export(tmp_path / "again.csv").read_text() == (tmp_path / "episode.csv").read_text()


def test_info_carries_robustness_rulebook_scores_reward_cost_and_collision():
    from stlkit.envs import RuleMonitor

    env = RuleMonitor(highway(), rules=["R_G1", "R_I2", "R_I6"], reward="add", weight=0.5, no_overtaking=200.0)
    _, info = env.reset(seed=1)
    for key in ("robustness", "violated", "rulebook_scores", "rule_reward", "cost", "collision", "collision_with",
                "frame", "ego_id", "speed", "crashed"):  # ours and highway-env's
        assert key in info
    assert info["frame"] == 0 and info["ego_id"] == 1
    base = RuleMonitor(highway(), rules=["R_G1", "R_I2", "R_I6"], no_overtaking=200.0)
    base.reset(seed=1)
    for a in (0, 0, 3, 3):
        _, r, *_, info = env.step(a)
        _, r0, *_, info0 = base.step(a)
        assert info["robustness"] == info0["robustness"]
        rho = info["robustness"]
        scores = np.maximum(0.0, -np.array([rho["R_G1"], rho["R_I6"], rho["R_I2"]]))  # the book: G1 > I6 > I2
        np.testing.assert_allclose(info["rulebook_scores"], scores)
        assert info["rule_reward"] == pytest.approx(-(100 * scores[0] + 10 * scores[1] + scores[2]))
        assert info["cost"] == pytest.approx(-0.5 * info["rule_reward"]) and info["cost"] >= 0
        assert r == pytest.approx(r0 + 0.5 * info["rule_reward"])
        assert info["violated"] == {k: v < 0 for k, v in rho.items()}
    assert len(env.history) == env.rules.capacity == 5  # one step is 1 s: R_G1 looks back 3 s + 1 sample


def test_replace_puts_the_rule_reward_in_place_of_highway_envs():
    from stlkit.envs import RuleMonitor

    env = RuleMonitor(highway(), reward="replace", weight=2.0, no_overtaking=180.0)
    env.reset(seed=2)
    for a in (0, 0, 1):
        _, r, *_, info = env.step(a)
        assert r == pytest.approx(2.0 * info["rule_reward"])
    with pytest.raises(ValueError, match="reward must be"):
        RuleMonitor(highway(), reward="sum")


def test_a_collision_is_reported_with_the_vehicle_it_was_with():
    from stlkit.envs import RuleMonitor

    env = RuleMonitor(highway(vehicles_count=30, vehicles_density=3.0))
    for seed in range(6):  # full speed ahead until something is hit
        infos = drive(env, [3] * 30, seed=seed)
        if infos[-1]["collision"]:
            break
    info = infos[-1]
    assert info["collision"] and info["crashed"]
    assert info["collision_with"] and all(c["where"] in ("front", "rear", "side") for c in info["collision_with"])
    assert all(i["collision_with"] == [] for i in infos[:-1])


def test_check_env_passes_for_the_monitored_highway():
    from gymnasium.utils.env_checker import check_env

    from stlkit.envs import RuleMonitor

    check_env(RuleMonitor(highway(), reward="add", no_overtaking=(300.0, 600.0)), skip_render_check=True)
