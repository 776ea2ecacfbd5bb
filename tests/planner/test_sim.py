"""The closed loop: resampling, the ego's insertion, the Gymnasium API, the episode file and `stlkit check`."""

import json

import numpy as np
import pytest

from stlkit.cli import main as stlkit
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import Planner, baseline
from stlkit.planner.sim import EnvConfig, Observation, ReplayEnv, is_clear, resample, rollout
from stlkit.planner.truck_and_sign import truck_and_sign
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.world import Traffic
from tests.recordings import generated


@pytest.fixture(scope="module")
def traffic():
    """A minute of dense generated 25 Hz traffic, both directions."""
    return generated(GeneratorConfig(duration=60.0, seed=5, density=20.0, slow_trucks=0.5), 1)


@pytest.fixture(scope="module")
def env(traffic):
    return ReplayEnv(traffic, baseline(), EnvConfig(time_limit=15.0))


def test_resampling_interpolates_between_the_recorded_samples():
    dt = 0.04
    T = 26  # one second at 25 Hz
    t = np.arange(T) * dt
    present = np.ones((3, T), dtype=bool)
    present[1, :3] = False  # starts at 0.12 s
    present[2] = np.arange(T) == 1  # only at 0.04 s: no 10 Hz sample falls on it
    x = np.vstack([10.0 + 20.0 * t + t**2, 50.0 + 25.0 * t, np.zeros(T)])
    heading = np.vstack([np.full(T, 0.1), np.linspace(-0.2, 0.2, T), np.zeros(T)])
    zeros = np.zeros((3, T))
    tr = Traffic.from_dense(dt, np.array([1, 2, 3]), present, np.full(3, 4.5), np.full(3, 1.8),
                            x=x, y=zeros + 2.0, vx=zeros, vy=zeros, ax=zeros, ay=zeros, heading=heading)
    out = resample(tr, 0.1)
    assert out.dt == 0.1 and list(out.ids) == [1, 2]
    assert list(out.start) == [0, 2] and list(out.count) == [11, 9]  # 0.2 s .. 1.0 s for vehicle 2
    t10 = np.arange(11) * 0.1
    x_lin = np.interp(t10, t, x[0])  # linear between the 25 Hz samples
    np.testing.assert_allclose(out.x[:11], x_lin, atol=1e-12)
    np.testing.assert_allclose(out.x[11:], 50.0 + 25.0 * t10[2:], atol=1e-12)
    np.testing.assert_allclose(out.heading[:11], 0.1, atol=1e-12)
    assert resample(out, 0.1) is out


def test_each_reset_cuts_a_window_with_the_ego_at_15_mps_in_a_gap_before_its_goal(env):
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        assert isinstance(obs, Observation)
        setup, road = env.setup, env.scenario.road
        assert env.scenario.traffic.dt == 0.1 and obs.time == 0.0
        assert (obs.ego.x, obs.ego.y, obs.ego.vx) == (setup.ego.x, setup.ego.y, 15.0) and obs.ego.y in road.centres
        assert 150.0 <= setup.goal_x - setup.ego.x <= 350.0 and obs.goal_x == setup.goal_x
        signs = [s.x for s in road.signs if s.kind == "no_overtaking"]
        assert signs == [setup.sign_x] and 100.0 <= setup.sign_x <= 350.0
        d = env.scenario.traffic.window(0, 1)
        here = d.present[:, 0]
        pc = env.planner.config
        gx = np.maximum(np.abs(d.x[here, 0] - setup.ego.x) - (d.length[here] + pc.length) / 2, 0.0)
        gy = np.maximum(np.abs(d.y[here, 0] - setup.ego.y) - (d.width[here] + pc.width) / 2, 0.0)
        assert np.hypot(gx, gy).min() >= 3.0
        assert is_clear(setup, env.config.clear_time)
        assert env.ego_id not in set(env.scenario.traffic.ids)
        dist = np.hypot(obs.others.x - obs.ego.x, obs.others.y - obs.ego.y)
        assert (dist <= 100.0).all() and (np.diff(dist) >= 0).all()  # within the sensor range, nearest first
        assert info["robustness"].keys() == {"R_G1", "R_I6", "R_I2"} and len(info["t"]) == 1


def test_reset_with_the_same_seed_repeats_the_episode(env):
    def episode(seed):
        result = rollout(env, seed=seed)
        s = env.setup
        return (s.t0, s.ego, s.goal_x, s.sign_x), env.trajectory, result.termination

    a, b, c = episode(11), episode(11), episode(12)
    assert a[0] == b[0] and a[2] == b[2]
    for name in a[1]:
        np.testing.assert_array_equal(a[1][name], b[1][name])
    assert a[0] != c[0]


@pytest.mark.slow  # end to end: eight closed-loop episodes of 20 s
def test_closed_loop_episodes_never_collide_while_a_collision_free_candidate_exists(traffic):
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=20.0))
    endings = []
    for seed in range(8):
        result = rollout(env, seed=seed)
        for info in result.infos[1:]:
            assert not info["collision"] or info["fallback"]  # only the emergency manoeuvre may end in a crash
            assert not info["off_road"]
        endings.append(result.termination)
    assert endings.count("goal") >= len(endings) // 2


def test_steps_report_states_robustness_and_reward(traffic):
    seen = []

    def reward(info):
        seen.append(info)
        return float(sum(r.sum() for r in info["robustness"].values()))

    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=3.0), reward=reward)
    env.reset(seed=3)
    total, done = 0.0, False
    while not done:
        obs, r, terminated, truncated, info = env.step(None)
        total += r
        done = terminated or truncated
        n = len(info["t"])
        assert 1 <= n <= 5 and all(len(v) == n for v in info["ego"].values())
        assert all(len(v) == n for v in info["robustness"].values())
        assert info["plan"] is not None and obs.time == pytest.approx(info["t"][-1])
    assert info["termination"] == "time_limit" and truncated and not terminated
    assert len(env.trajectory["x"]) == 31  # 3 s at 0.1 s and the start
    assert total == pytest.approx(sum(env.robustness[r][1:].sum() for r in env.robustness))
    with pytest.raises(RuntimeError):
        env.step(None)


def test_the_action_must_start_where_the_ego_is(env):
    env.reset(seed=0)
    plan = env.plan()
    later = plan.candidates.take(plan.selection.index)
    env.step(plan.trajectory)
    with pytest.raises(ValueError, match="starts at"):
        env.step(later)
    with pytest.raises(TypeError):
        env.step(plan.candidates)


def check_json(csv, ego: int) -> tuple[int, dict]:
    """`stlkit check` on an episode file: exit status and the verdicts by rule."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = stlkit(["check", str(csv), "--ego", str(ego), "--format", "json", "--trace"])
    return status, {r["rule"]: r for r in json.loads(out.getvalue())["results"]}


def test_the_episode_file_passes_stlkit_check_with_the_sims_verdicts(traffic, tmp_path):
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=15.0))
    rollout(env, seed=4)
    csv = tmp_path / "episode.csv"
    write_plain(env.episode(), csv)
    back = read_plain(csv)
    assert env.ego_id in set(back.traffic.ids) and back.road.signs == env.scenario.road.signs
    status, verdicts = check_json(csv, env.ego_id)
    for rule, rho in env.robustness.items():
        np.testing.assert_allclose(verdicts[rule]["trace"], rho, atol=1e-6)
        assert verdicts[rule]["satisfied"] == (rho.min() >= 0)
    assert status == (0 if all(v["satisfied"] for v in verdicts.values()) else 1)


def test_stlkit_check_gives_the_truck_episode_the_sims_R_I6_verdict(tmp_path):
    env = ReplayEnv(truck_and_sign(), baseline(), EnvConfig(time_limit=20.0))
    rollout(env, seed=0)
    write_plain(env.episode(), tmp_path / "truck.csv")
    _, verdicts = check_json(tmp_path / "truck.csv", env.ego_id)
    rho = env.robustness["R_I6"]
    assert verdicts["R_I6"]["satisfied"] is False and rho.min() < 0
    bad = np.flatnonzero(rho < 0)
    assert verdicts["R_I6"]["first_violation_frame"] == pytest.approx(bad[0], abs=1)


def test_the_planner_can_see_a_constant_velocity_prediction_instead_of_the_recording(traffic):
    env = ReplayEnv(traffic, Planner(PlannerConfig(level=0)), EnvConfig(time_limit=5.0, prediction="constant_velocity"))
    env.reset(seed=2)
    s = env.situation()
    future = s.future()
    here = future.present[:, 0]
    np.testing.assert_allclose(future.x[here, -1], future.x[here, 0] + future.vx[here, 0] * 2.0)
    result = rollout(env, seed=2)
    assert result.termination in ("time_limit", "goal", "collision")


@pytest.mark.slow  # end to end
def test_stlkit_simulate_writes_the_episode_a_summary_and_a_picture(traffic, tmp_path, capsys):
    from stlkit.traffic.highd import write_recording

    write_recording(traffic, tmp_path / "01_tracks.csv")
    out = tmp_path / "run"
    assert stlkit(["simulate", str(tmp_path / "01_tracks.csv"), "--seed", "1", "--out", str(out),
                   "--time-limit", "10"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rules"].keys() == {"R_G1", "R_I6", "R_I2"} and summary["collisions"] == 0
    assert (out / "episode.png").stat().st_size > 0 and "R_I6" in capsys.readouterr().out
    status, verdicts = check_json(out / "episode.csv", summary["ego_id"])
    assert verdicts["R_G1"]["satisfied"] == summary["rules"]["R_G1"]["satisfied"]
    assert stlkit(["simulate", str(tmp_path / "01_tracks.csv"), "--critic", str(out)]) == 2
    assert "no such checkpoint file" in capsys.readouterr().err  # a folder that is no training run
