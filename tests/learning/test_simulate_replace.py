"""`stlkit simulate --replace ID --horizon SEC --reactive --critic shipped`: given situations, driven as they are."""

import json

import numpy as np
import pytest

from stlkit.cli import main
from stlkit.planner.plan import baseline
from stlkit.planner.replace import replaced
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.io import read_plain, read_scenarios, write_recording
from stlkit.traffic.world import CHANNELS, EGO_LENGTH, EGO_WIDTH
from tests.recordings import SHORT_WARM_UP, generated


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A generated highD recording (15 s), and the vehicle of direction 1 recorded longest (not the largest id)."""
    folder = tmp_path_factory.mktemp("rec")
    write_recording(generated(GeneratorConfig(duration=15.0, seed=3, warm_up=SHORT_WARM_UP), 1), folder / "01_tracks.csv")
    path = folder / "01_tracks.csv"
    tr = read_scenarios(path)[0].traffic
    k = int(np.argmax(np.where(tr.ids < tr.ids.max(), tr.count, 0)))
    short = int(tr.ids[np.argmin(tr.count)])
    return path, int(tr.ids[k]), short


def test_the_ego_starts_in_the_replaced_vehicles_state_and_the_vehicle_leaves_the_traffic(recording):
    path, vid, _ = recording
    sc = read_scenarios(path)[0]
    tr = sc.traffic
    k = tr.index_of(vid)
    first, last = tr.offsets[k], tr.offsets[k + 1] - 1
    setup = replaced(sc, vid, 6.0, 2.5, EGO_LENGTH, EGO_WIDTH)
    env = ReplayEnv(setup, baseline(), EnvConfig(time_limit=4.0))
    env.reset(seed=0, options={"scenario": 0})
    start = env.trajectory
    for c in ("x", "y", "vx", "vy", "ax", "ay"):
        assert start[c][0] == getattr(tr, c)[first], c
    assert abs(start["heading"][0] - tr.heading[first]) < 1e-9
    assert setup.goal_x == tr.x[last] and setup.t0 == tr.start[k]
    assert vid not in set(env.scenario.traffic.ids.tolist()) and env.ego_id != vid


@pytest.mark.slow  # end to end
def test_simulate_replace_writes_the_episode_of_the_replaced_vehicle(recording, tmp_path, capsys):
    path, vid, _ = recording
    out = tmp_path / "sim"
    code = main(["simulate", str(path), "--replace", str(vid), "--out", str(out), "--time-limit", "3",
                 "--horizon", "3", "--reactive", "--rulebook"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["replaced"] == vid and summary["traffic"] == "reactive" and summary["horizon_s"] == 3.0
    assert {"ego_at_fault_collisions", "collision_details"} <= set(summary)
    tr = read_scenarios(path)[0].traffic
    k = tr.index_of(vid)
    assert summary["goal_x"] == round(float(tr.x[tr.offsets[k + 1] - 1]), 3)
    episode = read_plain(out / "episode.csv").traffic
    ego = episode.index_of(summary["ego_id"])
    assert vid not in set(episode.ids.tolist())
    row, rec = episode.offsets[ego], tr.offsets[k]
    for c in ("x", "y", "vx", "vy", "ax", "ay"):
        assert getattr(episode, c)[row] == pytest.approx(getattr(tr, c)[rec], abs=1e-9), c
    assert episode.start[ego] == 0


@pytest.mark.parametrize("args, message", [
    (["--replace", "99999"], "no vehicle 99999 in the recording"),
    (["--replace", "seven"], "--replace takes a vehicle id"),
    (["--replace", "SHORT"], "the planner needs at least 2.5 s of it"),
    (["--horizon", "0.2"], "--horizon must be a multiple of 0.1 s in [0.5, 10] s"),
    (["--horizon", "2.05"], "--horizon must be a multiple of 0.1 s"),
    (["--horizon", "inf"], "--horizon must be a multiple of 0.1 s"),
    (["--horizon", "soon"], "--horizon must be a multiple of 0.1 s"),
    (["--critic", "shipped", "--horizon", "1"], "give --horizon 2 or more"),
    (["--critic", "shipped:lots"], "the weight 'lots' is not a number"),
])
def test_bad_options_are_one_located_line_and_exit_2(recording, tmp_path, capsys, args, message):
    path, _, short = recording
    args = [a.replace("SHORT", str(short)) for a in args]
    code = main(["simulate", str(path), *args, "--out", str(tmp_path / "sim")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    if "--replace" in args and args[1] != "seven":
        assert str(path) in err  # located: the recording it is about


@pytest.mark.slow  # end to end: `stlkit simulate --critic shipped` twice
def test_critic_shipped_is_the_experiments_learned_planner(recording, tmp_path, capsys):
    from stlkit.learning.experiment import SHIPPED

    meta = json.loads((SHIPPED / "experiment.json").read_text())
    from stlkit.learning.commands.simulate import _critics

    critics = _critics("shipped")
    assert [c.name for c, _ in critics] == ["value_R_I2", "value_R_I6", "value_R_G1"]
    assert all(w == meta["critic_weight"] for _, w in critics)
    assert all(w == 0.5 for _, w in _critics("shipped:0.5"))
    path, vid, _ = recording
    code = main(["simulate", str(path), "--replace", str(vid), "--critic", "shipped", "--out", str(tmp_path / "c"),
                 "--time-limit", "1"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert set(summary["rules"]) == {"R_G1", "R_I6", "R_I2"}
    # the learned planner as the experiment built it: its base planner's rule book and horizon
    assert summary["rulebook"] is meta["planner"]["rulebook"] and summary["horizon_s"] == meta["planner"]["horizon"]
    code = main(["simulate", str(path), "--replace", str(vid), "--critic", "shipped", "--horizon", "2",
                 "--out", str(tmp_path / "d"), "--time-limit", "1"])
    assert code == 0 and json.loads((tmp_path / "d" / "summary.json").read_text())["horizon_s"] == 2.0


def test_replaced_keeps_every_channel_of_the_others(recording):
    path, vid, _ = recording
    sc = read_scenarios(path)[0]
    setup = replaced(sc, vid, 5.0, 2.5, EGO_LENGTH, EGO_WIDTH)
    tr, win = sc.traffic, setup.scenario.traffic
    j = win.index_of(int(win.ids[-1]))
    k = tr.index_of(int(win.ids[-1]))
    at = setup.t0 + win.start[j] - tr.start[k]  # row of the recording at the window's first sample of it
    for c in CHANNELS:
        assert getattr(win, c)[win.offsets[j]] == getattr(tr, c)[tr.offsets[k] + at]
