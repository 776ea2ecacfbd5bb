"""`stlkit simulate --critic`: a trained critic's value joins the baseline's cost."""

import json

import numpy as np
import pytest
import torch

from stlkit.cli import main
from stlkit.learning.checkpoint import save_checkpoint
from stlkit.learning.critic import Critic
from stlkit.testing import scenario_of
from stlkit.traffic.plaincsv import write_plain


@pytest.fixture
def run_dir(tmp_path):
    torch.manual_seed(0)
    folder = tmp_path / "run"
    folder.mkdir()
    config = {"rule": "R_I6", "value_weight": 0.1}
    save_checkpoint(folder / "critic.pt", Critic(), step=0, config=config)
    (folder / "config.json").write_text(json.dumps(config))
    return folder


@pytest.fixture
def recording(tmp_path):
    t = np.arange(600) * 0.1  # 60 s of two cars in lane 0 and one in lane 1, 60 m apart
    sc = scenario_of({1: {"x": 20 + 22 * t, "y": 1.75, "vx": 22.0},
                      2: {"x": 80 + 22 * t, "y": 1.75, "vx": 22.0},
                      3: {"x": 50 + 25 * t, "y": 5.25, "vx": 25.0}}, 0.1, x_range=(0.0, 1500.0))
    path = tmp_path / "scene.csv"
    write_plain(sc, path)
    return path


@pytest.mark.slow  # end to end
def test_simulate_with_a_critic_writes_the_episode(capsys, run_dir, recording, tmp_path):
    out = tmp_path / "sim"
    code = main(["simulate", str(recording), "--critic", f"{run_dir}:0.5", "--out", str(out), "--seed", "1",
                 "--time-limit", "6"])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert {"goal_reached", "collisions", "rules"} <= set(summary)
    assert set(summary["rules"]) == {"R_G1", "R_I6", "R_I2"}
    assert (out / "episode.csv").is_file()


@pytest.mark.parametrize("spec, message", [("nowhere", "no training run or checkpoint"),
                                           ("RUN:lots", "the weight 'lots' is not a number"),
                                           ("RUN:nan", "the weight must be a finite number of 0 or more"),
                                           ("RUN:-inf", "the weight must be a finite number of 0 or more")])
def test_bad_critic_is_one_line_and_exit_2(capsys, run_dir, recording, tmp_path, spec, message):
    code = main(["simulate", str(recording), "--critic", spec.replace("RUN", str(run_dir)), "--out",
                 str(tmp_path / "sim")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("budget", ["-1", "nan", "inf"])
def test_a_bad_value_budget_is_one_line_and_exit_2(capsys, run_dir, recording, tmp_path, budget):
    code = main(["simulate", str(recording), "--critic", str(run_dir), "--value-budget", budget, "--out",
                 str(tmp_path / "sim")])
    err = capsys.readouterr().err
    assert code == 2 and "--value-budget must be a finite cost of 0 or more" in err
    assert len(err.strip().splitlines()) == 1


def test_the_shipped_planner_names_its_value_budget(tmp_path, monkeypatch):
    """Critics shipped before the budget existed drive unbounded; those shipped with it, with it."""
    from stlkit.learning import experiment
    from stlkit.learning.commands import simulate

    monkeypatch.setattr(experiment, "SHIPPED", tmp_path)
    (tmp_path / "experiment.json").write_text(json.dumps({"planner": {"rulebook": True, "horizon": 3.0}}))
    assert simulate._shipped_planner() == {"rulebook": True, "horizon": 3.0, "value_budget": None}
    (tmp_path / "experiment.json").write_text(json.dumps({"planner": {"rulebook": True, "horizon": 3.0,
                                                                      "value_budget": 300.0}}))
    assert simulate._shipped_planner()["value_budget"] == 300.0
