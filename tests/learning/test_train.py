"""The trainer on real environment steps: the run folder, resume, refusals, a toy value it learns, the CLI."""

import csv
import json

import numpy as np
import pytest
import torch

import stlkit.learning.train as trainer
from stlkit.cli import main as stlkit
from stlkit.errors import DataError, UsageError
from stlkit.learning.agent import load_critic_cost
from stlkit.learning.train import METRICS, Args, read_metrics, train
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.highd import write_recording
from tests.recordings import generated

# Small runs: rollouts of 32 steps (six or seven planning cycles), two epochs.
SMALL = dict(rule="R_I6", rollout=32, epochs=2, checkpoint_every=2, seed=3)


@pytest.fixture(scope="module")
def traffic():
    """A minute of dense generated traffic, both directions."""
    return generated(GeneratorConfig(duration=60.0, seed=5, density=20.0, slow_trucks=0.5), 1)


def metrics(run):
    """The rows of metrics.csv without the wall-time column."""
    return [{k: v for k, v in r.items() if k != "steps_per_second"} for r in read_metrics(run / "metrics.csv")]


@pytest.mark.slow  # a training run
def test_a_tiny_run_writes_the_run_folder(traffic, tmp_path):
    run = train(Args(steps=64, out=tmp_path / "run", **SMALL), traffic, progress=False)
    assert run == tmp_path / "run"
    assert {p.name for p in run.iterdir()} >= {"config.json", "metrics.csv", "checkpoint.pt", "critic.pt", "curves.png"}
    with (run / "metrics.csv").open() as f:
        assert next(csv.reader(f)) == list(METRICS)
    rows = read_metrics(run / "metrics.csv")
    assert [int(r["step"]) for r in rows] == [32, 64]
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("explained_variance", "value_loss", "steps_per_second"))
    config = json.loads((run / "config.json").read_text())
    assert config["rule"] == "R_I6" and config["rollout"] == 32 and config["scenarios"] == "2 given"
    cost = load_critic_cost(run)
    assert cost.name == "value_R_I6" and cost.points.tolist() == [5, 10, 15, 20]


@pytest.mark.slow  # end to end
@pytest.mark.parametrize("backup", [{}, dict(backup="best", target="boolean")], ids=["policy", "best"])
def test_resuming_an_interrupted_run_gives_the_metrics_of_an_uninterrupted_one(traffic, tmp_path, monkeypatch, backup):
    options = {**SMALL, **backup}
    whole = train(Args(steps=128, out=tmp_path / "whole", **options), traffic, progress=False)

    fit, calls = trainer.fit_value, []

    def killed_at_the_fourth_update(*a, **k):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return fit(*a, **k)

    monkeypatch.setattr(trainer, "fit_value", killed_at_the_fourth_update)
    with pytest.raises(KeyboardInterrupt):
        train(Args(steps=128, out=tmp_path / "killed", **options), traffic, progress=False)
    monkeypatch.setattr(trainer, "fit_value", fit)
    # Three updates logged, the checkpoint of the second one on disk (at 64 steps, or the planning cycle
    # that passes them with --backup best): the third is done again.
    logged = metrics(tmp_path / "killed")
    assert len(logged) == 3 and torch.load(tmp_path / "killed" / "checkpoint.pt")["step"] == int(logged[1]["step"]) >= 64
    resumed = train(Args(steps=128, out=tmp_path / "killed", resume=True, **options), traffic, progress=False)
    assert metrics(resumed) == metrics(whole) and len(metrics(whole)) == 4
    a, b = torch.load(whole / "critic.pt"), torch.load(resumed / "critic.pt")
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])


@pytest.mark.slow  # a training run
def test_a_checkpoint_from_before_an_option_existed_resumes_at_its_default(traffic, tmp_path):
    run = train(Args(steps=32, out=tmp_path / "run", **SMALL), traffic, progress=False)
    from stlkit.learning.checkpoint import _digest

    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    del ck["config"]["backup"]  # written before --backup existed, with its digest
    ck["digest"] = _digest({k: v for k, v in ck.items() if k != "digest"})
    torch.save(ck, run / "checkpoint.pt")
    with pytest.raises(DataError, match="backup: 'policy' there, 'best' here"):
        train(Args(steps=64, out=run, resume=True, backup="best", target="boolean", **SMALL), traffic, progress=False)
    with pytest.raises(DataError, match="target"):
        train(Args(steps=64, out=run, resume=True, target="boolean", **SMALL), traffic, progress=False)
    train(Args(steps=64, out=run, resume=True, **SMALL), traffic, progress=False)  # the default: it resumes
    assert [r["step"] for r in metrics(run)] == ["32", "64"]


@pytest.mark.slow  # a training run
def test_a_resumed_run_can_be_extended(traffic, tmp_path):
    run = train(Args(steps=32, out=tmp_path / "run", **SMALL), traffic, progress=False)
    train(Args(steps=64, out=run, resume=True, **SMALL), traffic, progress=False)
    assert [r["step"] for r in metrics(run)] == ["32", "64"]


@pytest.mark.slow  # a training run
def test_corrupt_foreign_and_missing_checkpoints_are_refused(traffic, tmp_path):
    run = train(Args(steps=32, out=tmp_path / "run", **SMALL), traffic, progress=False)
    with pytest.raises(UsageError, match="already holds a run"):
        train(Args(steps=32, out=run, **SMALL), traffic, progress=False)
    with pytest.raises(DataError, match="another run.*rule: 'R_I6' there, 'R_G1' here"):
        train(Args(steps=64, out=run, resume=True, **{**SMALL, "rule": "R_G1"}), traffic, progress=False)
    data = bytearray((run / "checkpoint.pt").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (run / "checkpoint.pt").write_bytes(bytes(data))
    with pytest.raises(DataError, match="checkpoint.pt.*corrupt"):
        train(Args(steps=64, out=run, resume=True, **SMALL), traffic, progress=False)
    torch.save({"state_dict": {}}, run / "checkpoint.pt")
    with pytest.raises(DataError, match="not an stlkit critic checkpoint"):
        train(Args(steps=64, out=run, resume=True, **SMALL), traffic, progress=False)


@pytest.mark.slow  # a training run
def test_a_run_that_never_reached_a_checkpoint_starts_afresh(traffic, tmp_path):
    # Killed before its first checkpoint: metrics.csv, config.json and a half-written checkpoint.
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("step\n")
    (run / ".checkpoint.pt.123.tmp").write_bytes(b"half")
    for resume in (True, False):
        train(Args(steps=32, out=run, resume=resume, **SMALL), traffic, progress=False)
        assert [r["step"] for r in metrics(run)] == ["32"]
        assert not list(run.glob(".*.tmp*"))
        (run / "checkpoint.pt").unlink()


def test_bad_scenarios_make_no_run_folder(tmp_path):
    with pytest.raises(UsageError):
        train(Args(steps=32, out=tmp_path / "run", scenarios=tmp_path, **SMALL), progress=False)
    assert not (tmp_path / "run").exists()


def test_a_run_folder_is_written_by_one_trainer_at_a_time(tmp_path):
    from stlkit.learning.train import lock_run

    held = lock_run(tmp_path)
    with pytest.raises(UsageError, match="another stlkit train is writing this run"):
        lock_run(tmp_path)
    held.close()
    lock_run(tmp_path).close()  # free again


@pytest.mark.slow
def test_a_toy_value_that_the_state_explains_is_learnt_quickly(tmp_path):
    # Paid 1 per 10 m of advance and undiscounted, the return is the distance still to go to the
    # goal / 10 m, which the critic reads off the goal-distance feature. Light traffic, so that no
    # collision cuts an episode short of its goal.
    light = generated(GeneratorConfig(duration=60.0, seed=5, density=8.0), 1)

    def advance(info, goal_x):
        return np.asarray(info["ego"]["vx"]) * 0.1 / 10.0

    args = Args(steps=1792, out=tmp_path / "toy", rollout=128, gamma=1.0, value_scale=10.0, value_weight=0.0,
                checkpoint_every=100, seed=2)
    ev = [float(r["explained_variance"]) for r in read_metrics(train(args, light, False, advance) / "metrics.csv")]
    assert ev[0] < 0.5 and np.mean(ev[-4:]) > 0.85, ev  # one update's figure swings by ±0.05


@pytest.mark.slow  # a training run
def test_a_teacher_drives_after_a_roll_in_and_only_its_part_is_learnt(traffic, tmp_path, monkeypatch):
    """With --teacher-horizon the actor (here the rule-book planner with 3 s) rolls each episode in and
    the 8 s rule-book planner drives on; the transitions of a rollout all follow the roll-in."""
    from stlkit.planner.plan import Planner

    horizons = []  # (horizon of each planner that planned, whether its plan was executed)
    plan = Planner.plan

    def spy(self, situation):
        horizons.append(self.config.horizon)
        assert situation.others.x.shape[1] == situation.now + self.config.steps + 1  # cut to its own horizon
        return plan(self, situation)

    monkeypatch.setattr(Planner, "plan", spy)
    run = train(Args(steps=64, out=tmp_path / "t", rulebook=True, horizon=3.0, teacher_horizon=8.0, roll_in=10.0,
                     value_weight=0.0, target="boolean", **SMALL), traffic, progress=False)
    config = json.loads((run / "config.json").read_text())
    assert (config["teacher_horizon"], config["horizon"], config["rulebook"]) == (8.0, 3.0, True)
    assert config["value_scale"] == 10.0  # the boolean target's scale
    assert set(horizons) == {3.0, 8.0}
    assert len(read_metrics(run / "metrics.csv")) == 2


@pytest.mark.slow  # a training run
def test_exploration_follows_valid_candidates_and_the_seed(traffic, tmp_path):
    a = train(Args(steps=64, out=tmp_path / "a", explore=0.5, **SMALL), traffic, progress=False)
    b = train(Args(steps=64, out=tmp_path / "b", explore=0.5, **SMALL), traffic, progress=False)
    c = train(Args(steps=64, out=tmp_path / "c", **SMALL), traffic, progress=False)
    assert metrics(a) == metrics(b) and metrics(a) != metrics(c)


@pytest.mark.slow  # a training run
def test_the_best_continuation_learns_each_planning_instant_from_its_candidates(traffic, tmp_path, monkeypatch):
    """With --backup best, each update fits the planning instants since the last checkpoint to the backed-up
    targets they were given when they were driven."""
    targets, fitted = [], []
    backup, fit = trainer.best_continuation, trainer.fit_value

    def spy_backup(*a, **k):
        targets.append(backup(*a, **k))
        return targets[-1]

    def spy_fit(critic, graph, returns, *a, **k):
        fitted.append((graph.num_graphs, np.asarray(returns).copy()))
        return fit(critic, graph, returns, *a, **k)

    monkeypatch.setattr(trainer, "best_continuation", spy_backup)
    monkeypatch.setattr(trainer, "fit_value", spy_fit)
    run = train(Args(steps=64, out=tmp_path / "b", backup="best", target="boolean", rulebook=True, horizon=3.0,
                     **SMALL), traffic, progress=False)
    assert json.loads((run / "config.json").read_text())["backup"] == "best"
    rows = read_metrics(run / "metrics.csv")
    assert len(rows) == len(fitted) == 2 and int(rows[-1]["step"]) >= 64
    # One state per planning cycle (5 steps each); the second update, the checkpoint's, fits both rollouts.
    first, second = fitted
    assert 32 / 5 <= first[0] <= 32 / 5 + 1 and second[0] == len(targets) == len(second[1])
    assert first[1].tolist() == targets[:first[0]] and second[1].tolist() == targets
    assert all(-1 / (1 - 0.99) <= t <= 0 for t in targets)  # minus a discounted time broken, whatever V


def test_bad_options_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="--steps must be a positive integer"):
        Args(steps=0)
    with pytest.raises(UsageError, match="R_X9.*R_G1"):
        Args(rule="R_X9")
    with pytest.raises(UsageError, match="--gamma"):
        Args(gamma=1.5)
    with pytest.raises(UsageError, match="not a folder"):
        Args(scenarios=tmp_path / "nowhere")
    with pytest.raises(UsageError, match="--target must be 'robustness' or 'violation' or 'boolean'"):
        Args(target="sometimes")
    with pytest.raises(UsageError, match="--horizon must be a multiple of 0.1 in \\[2, 10\\]"):
        Args(horizon=1.5)
    with pytest.raises(UsageError, match="--teacher-horizon"):
        Args(teacher_horizon=12.0)
    with pytest.raises(UsageError, match="--explore must be in \\[0, 1\\]"):
        Args(explore=1.5)
    with pytest.raises(UsageError, match="--backup must be 'policy' or 'best'"):
        Args(backup="greedy")
    with pytest.raises(UsageError, match="--backup best needs a target that pays only violations"):
        Args(backup="best", target="robustness")
    with pytest.raises(UsageError, match="takes no --teacher-horizon"):
        Args(backup="best", target="boolean", teacher_horizon=8.0)
    assert Args(target="robustness").value_scale == 100.0 and Args(target="boolean", value_scale=3.0).value_scale == 3.0


@pytest.mark.slow  # end to end
def test_the_command_trains_on_a_folder_of_recordings(tmp_path, capsys):
    (tmp_path / "data").mkdir()
    write_recording(generated(GeneratorConfig(duration=50.0, seed=2, density=15.0), 1),
                    tmp_path / "data" / "01_tracks.csv")
    out = tmp_path / "run"
    assert stlkit(["train", "--rule", "R_G1", "--steps", "32", "--rollout", "32", "--epochs", "1",
                   "--scenarios", str(tmp_path / "data"), "--out", str(out), "--seed", "4"]) == 0
    assert "32 steps; explained variance" in capsys.readouterr().out
    assert json.loads((out / "config.json").read_text())["scenarios"] == str(tmp_path / "data")
    assert stlkit(["train", "--rule", "R_G1", "--steps", "32", "--out", str(out)]) == 2  # a run is there
    assert "--resume continues it" in capsys.readouterr().err
    assert stlkit(["train", "--steps", "-5"]) == 2
    assert stlkit(["train", "--rule", "R_X9"]) == 2
    assert "is not a rule" in capsys.readouterr().err
